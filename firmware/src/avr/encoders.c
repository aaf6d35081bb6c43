/* Three quadrature encoders on the six external interrupts, any edge. Each ISR reads both
 * channels of its wheel, looks the (old, new) pair up in the x4 table and adds; an impossible
 * transition (both channels changed) is counted and adds nothing. */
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
static uint8_t states[3];

#define AB(pin, a_bit, b_bit) \
    (uint8_t)((((pin) >> (a_bit)) & 1u) << 1 | (((pin) >> (b_bit)) & 1u))

/* Invert: the encoder counts the wrong way for its motor (ENCODER_INVERT_MASK). */
#define ENCODER_ISR(index, PINREG, A_BIT, B_BIT)                                  \
    static inline void encoder_##index(void)                                      \
    {                                                                             \
        uint8_t pin = PINREG;                                                     \
        int8_t d = quad_step(&states[index], AB(pin, A_BIT, B_BIT));              \
        if (d == QUAD_ERROR)                                                      \
            omni_diag.encoder_errors[index]++;                                    \
        else if (ENCODER_INVERT_MASK & (1u << (index)))                           \
            counts[index] = (counter_t)(counts[index] - (counter_t)(int16_t)d);   \
        else                                                                      \
            counts[index] = (counter_t)(counts[index] + (counter_t)(int16_t)d);   \
    }

ENCODER_ISR(0, ENC1_PIN, ENC1_A_BIT, ENC1_B_BIT)
ENCODER_ISR(1, ENC2_PIN, ENC2_A_BIT, ENC2_B_BIT)
ENCODER_ISR(2, ENC3_PIN, ENC3_A_BIT, ENC3_B_BIT)

/* Both channels of a wheel share one vector (ISR_ALIASOF): no duplicate ISR body that gcc's
 * identical-code folding could turn into one ISR calling another (whose RETI would re-enable
 * interrupts inside the first). */
ISR(INT4_vect) { encoder_0(); }
ISR(INT5_vect, ISR_ALIASOF(INT4_vect));
ISR(INT0_vect) { encoder_1(); }
ISR(INT1_vect, ISR_ALIASOF(INT0_vect));
ISR(INT2_vect) { encoder_2(); }
ISR(INT3_vect, ISR_ALIASOF(INT2_vect));

void encoders_init(void)
{
    /* Inputs with the internal pull-ups (open-collector encoders need them; push-pull ones
     * do not mind). */
    DDRE &= (uint8_t) ~(_BV(ENC1_A_BIT) | _BV(ENC1_B_BIT));
    PORTE |= _BV(ENC1_A_BIT) | _BV(ENC1_B_BIT);
    DDRD &= (uint8_t) ~(_BV(ENC2_A_BIT) | _BV(ENC2_B_BIT) | _BV(ENC3_A_BIT) | _BV(ENC3_B_BIT));
    PORTD |= _BV(ENC2_A_BIT) | _BV(ENC2_B_BIT) | _BV(ENC3_A_BIT) | _BV(ENC3_B_BIT);
    states[0] = AB(ENC1_PIN, ENC1_A_BIT, ENC1_B_BIT);
    states[1] = AB(ENC2_PIN, ENC2_A_BIT, ENC2_B_BIT);
    states[2] = AB(ENC3_PIN, ENC3_A_BIT, ENC3_B_BIT);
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
