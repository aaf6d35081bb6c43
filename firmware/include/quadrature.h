/* x4 quadrature decoding with a 16-entry table indexed by (previous AB << 2) | new AB, where
 * AB = (A << 1) | B. Counting up: A leads B (AB 00 -> 10 -> 11 -> 01 -> 00). Both bits changing
 * at once is impossible for a sampled quadrature signal: it is an error (QUAD_ERROR), no count. */
#ifndef OMNI_QUADRATURE_H
#define OMNI_QUADRATURE_H

#include <stdint.h>

#define QUAD_ERROR 2

extern const int8_t quad_table[16];

/* Decodes one sample: returns -1, 0, +1 or QUAD_ERROR and stores `ab` as the new state. */
static inline int8_t quad_step(uint8_t *state, uint8_t ab)
{
    int8_t d = quad_table[(uint8_t)(((unsigned)*state << 2) | (ab & 3u))];
    *state = (uint8_t)(ab & 3u);
    return d;
}

#endif
