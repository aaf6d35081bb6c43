/* boot_id of docs/serial-protocol.md §7: non-zero and different from the previous boot's. */
#ifndef OMNI_BOOT_ID_H
#define OMNI_BOOT_ID_H

#include <stdint.h>

/* Mixes the persistent reset counter (incremented every boot) with entropy (an uninitialised-RAM
 * hash and ADC noise); never returns 0 or previous_id. */
uint32_t boot_id_derive(uint32_t reset_counter, uint32_t entropy, uint32_t previous_id);

/* A 32-bit mixing step (good avalanche) for folding entropy bytes in. */
uint32_t boot_id_mix(uint32_t h, uint32_t v);

#endif
