/* Three quadrature encoders on the six external interrupts, any edge. Each ISR reads both
 * channels of its wheel, looks the (old, new) pair up in a 16-entry table and adds; an impossible
 * transition (both channels changed) is counted and adds nothing.
 *
 * The ISRs are written in assembly (ISR_NAKED): at 3 x 5.7 k edges/s they were the largest
 * single load, and gcc's version saved 14 registers and the RAM page register for ~45 cycles
 * of work (~110 cycles an edge). This one saves SREG and four registers: ~70 cycles. The
 * counters stay the 32-bit `counts` the simavr harness reads. */
#include <avr/interrupt.h>
#include <avr/io.h>

#include "hal.h"
#include "pins.h"
#include "quadrature.h"

#if COUNTER_BITS == 16
typedef uint16_t counter_t;
#else
typedef uint32_t counter_t;
#endif

static volatile counter_t counts[3];
/* Per wheel: the previous raw pin pair << 2 (the ISR's table row), and the table for its raw
 * pairs (B << 1 | A, as the pins give them), already negated for an inverted encoder. */
static uint8_t states[3];
static int8_t raw_table[3][16];

/* The ISRs take the pair as (PIN >> A_BIT) & 3: B must be the next bit up. */
typedef char check_enc1_bits[(ENC1_B_BIT == ENC1_A_BIT + 1) ? 1 : -1];
typedef char check_enc2_bits[(ENC2_B_BIT == ENC2_A_BIT + 1) ? 1 : -1];
typedef char check_enc3_bits[(ENC3_B_BIT == ENC3_A_BIT + 1) ? 1 : -1];

#define RAW(pin, a_bit) (uint8_t)(((pin) >> (a_bit)) & 3u)
/* quad_table's AB (A << 1 | B) from a raw pair (B << 1 | A). */
#define AB_OF_RAW(r) (uint8_t)((((r) & 1u) << 1) | ((r) >> 1))

/* The pin pair down to bits 0-1: the shift for A_BIT 0, 2 or 4 (a SWAP for 4). */
#define SHIFT_0 ""
#define SHIFT_2 "lsr r25\n\tlsr r25\n\t"
#define SHIFT_4 "swap r25\n\t"
#define SHIFT_FOR(a_bit) SHIFT_FOR_(a_bit)
#define SHIFT_FOR_(a_bit) SHIFT_##a_bit

#define ERROR_BYTE(i) "lds r24, %[e" #i "]\n\tsubi r24, 0xFF\n\tsts %[e" #i "], r24\n\t"

#if COUNTER_BITS == 16
#define COUNT_ADD                                                                          \
    "lds r30, %[c0]\n\tadd r30, r24\n\tsts %[c0], r30\n\t"                                \
    "lds r30, %[c1]\n\tadc r30, r25\n\tsts %[c1], r30\n\t"
#else
#define COUNT_ADD                                                                          \
    "lds r30, %[c0]\n\tadd r30, r24\n\tsts %[c0], r30\n\t"                                \
    "lds r30, %[c1]\n\tadc r30, r25\n\tsts %[c1], r30\n\t"                                \
    "lds r30, %[c2]\n\tadc r30, r25\n\tsts %[c2], r30\n\t"                                \
    "lds r30, %[c3]\n\tadc r30, r25\n\tsts %[c3], r30\n\t"
#endif

/* r24: the table's step (-1, 0, +1 or QUAD_ERROR), r25: its sign extension; lds/sts leave the
 * carry alone, so the add runs through the counter byte by byte. The error counter's bytes are
 * incremented until one does not wrap (SUBI 0xFF adds 1; Z set when it wrapped to 0). */
#define ENCODER_ISR(vect, k, PINREG, A_BIT)                                               \
    ISR(vect, ISR_NAKED)                                                                  \
    {                                                                                     \
        __asm__ __volatile__(                                                             \
            "push r24\n\t"                                                                \
            "in r24, __SREG__\n\t"                                                        \
            "push r24\n\t"                                                                \
            "push r25\n\t"                                                                \
            "push r30\n\t"                                                                \
            "push r31\n\t"                                                                \
            "in r25, %[pin]\n\t" SHIFT_FOR(A_BIT) "andi r25, 3\n\t"                       \
            "lds r30, %[state]\n\t"                                                       \
            "or r30, r25\n\t"                                                             \
            "lsl r25\n\t"                                                                 \
            "lsl r25\n\t"                                                                 \
            "sts %[state], r25\n\t"                                                       \
            "ldi r31, 0\n\t"                                                              \
            "subi r30, lo8(-(%[table]))\n\t"                                              \
            "sbci r31, hi8(-(%[table]))\n\t"                                              \
            "ld r24, Z\n\t"                                                               \
            "cpi r24, %[err]\n\t"                                                         \
            "breq 1f\n\t"                                                                 \
            "mov r25, r24\n\t"                                                            \
            "lsl r25\n\t"                                                                 \
            "sbc r25, r25\n\t" COUNT_ADD "rjmp 2f\n"                                      \
            "1:\n\t" ERROR_BYTE(0) "brne 2f\n\t" ERROR_BYTE(1) "brne 2f\n\t" ERROR_BYTE(2) \
            "brne 2f\n\t" ERROR_BYTE(3) "2:\n\t"                                          \
            "pop r31\n\t"                                                                 \
            "pop r30\n\t"                                                                 \
            "pop r25\n\t"                                                                 \
            "pop r24\n\t"                                                                 \
            "out __SREG__, r24\n\t"                                                       \
            "pop r24\n\t"                                                                 \
            "reti\n\t" ::[pin] "I"(_SFR_IO_ADDR(PINREG)),                                 \
            [state] "i"(&states[k]), [table] "i"(&raw_table[k][0]), [err] "M"(QUAD_ERROR), \
            [c0] "i"((uint8_t *)&counts[k] + 0), [c1] "i"((uint8_t *)&counts[k] + 1),      \
            [c2] "i"((uint8_t *)&counts[k] + 2), [c3] "i"((uint8_t *)&counts[k] + 3),      \
            [e0] "i"((uint8_t *)&omni_diag.encoder_errors[k] + 0),                        \
            [e1] "i"((uint8_t *)&omni_diag.encoder_errors[k] + 1),                        \
            [e2] "i"((uint8_t *)&omni_diag.encoder_errors[k] + 2),                        \
            [e3] "i"((uint8_t *)&omni_diag.encoder_errors[k] + 3));                       \
    }

/* Both channels of a wheel share one vector (ISR_ALIASOF). */
ENCODER_ISR(INT4_vect, 0, ENC1_PIN, 4)
ISR(INT5_vect, ISR_ALIASOF(INT4_vect));
ENCODER_ISR(INT0_vect, 1, ENC2_PIN, 0)
ISR(INT1_vect, ISR_ALIASOF(INT0_vect));
ENCODER_ISR(INT2_vect, 2, ENC3_PIN, 2)
ISR(INT3_vect, ISR_ALIASOF(INT2_vect));
typedef char check_enc_shifts[(ENC1_A_BIT == 4 && ENC2_A_BIT == 0 && ENC3_A_BIT == 2) ? 1 : -1];

static void table_for(uint8_t k, uint8_t raw_now)
{
    for (uint8_t prev = 0; prev < 4; prev++)
        for (uint8_t raw = 0; raw < 4; raw++) {
            int8_t d = quad_table[(uint8_t)(AB_OF_RAW(prev) << 2 | AB_OF_RAW(raw))];
            /* Invert: the encoder counts the wrong way for its motor (ENCODER_INVERT_MASK). */
            if (d != QUAD_ERROR && (ENCODER_INVERT_MASK & (1u << k)))
                d = (int8_t)-d;
            raw_table[k][prev << 2 | raw] = d;
        }
    states[k] = (uint8_t)(raw_now << 2);
}

void encoders_init(void)
{
    /* Inputs with the internal pull-ups (open-collector encoders need them; push-pull ones
     * do not mind). */
    DDRE &= (uint8_t) ~(_BV(ENC1_A_BIT) | _BV(ENC1_B_BIT));
    PORTE |= _BV(ENC1_A_BIT) | _BV(ENC1_B_BIT);
    DDRD &= (uint8_t) ~(_BV(ENC2_A_BIT) | _BV(ENC2_B_BIT) | _BV(ENC3_A_BIT) | _BV(ENC3_B_BIT));
    PORTD |= _BV(ENC2_A_BIT) | _BV(ENC2_B_BIT) | _BV(ENC3_A_BIT) | _BV(ENC3_B_BIT);
    table_for(0, RAW(ENC1_PIN, ENC1_A_BIT));
    table_for(1, RAW(ENC2_PIN, ENC2_A_BIT));
    table_for(2, RAW(ENC3_PIN, ENC3_A_BIT));
    /* ISCn = 01: any logical change. */
    EICRA = _BV(ISC00) | _BV(ISC10) | _BV(ISC20) | _BV(ISC30);
    EICRB = _BV(ISC40) | _BV(ISC50);
    EIFR = 0x3Fu;
    EIMSK = 0x3Fu; /* INT0 ... INT5 */
}

void encoders_read_locked(uint32_t out[3])
{
    out[0] = counts[0];
    out[1] = counts[1];
    out[2] = counts[2];
}
