/* The supply voltage: a divider (config.h: R1 from the supply, R2 to GND) into ADC0, converted
 * against the internal 2.56 V reference at /128 (125 kHz: 104 us a conversion, the first 200 us).
 * One conversion runs between two control ticks; the tick takes its result and starts the next,
 * so reading the supply costs the loop a register read and a multiply, never a wait. */
#include <avr/io.h>

#include "hal.h"
#include "pins.h"

/* mV per half count, x 2^16 (19500 uV a count: 638976). */
#define SUPPLY_MV_Q16_PER_HALF_COUNT ((uint32_t)((SUPPLY_UV_PER_COUNT * 65536LL) / 2000LL))
typedef char check_supply_fits[(2047LL * SUPPLY_MV_Q16_PER_HALF_COUNT < 4294967296LL) ? 1 : -1];

void supply_init(void)
{
#if SUPPLY_SENSE
    PRR0 &= (uint8_t)~_BV(PRADC);
    DIDR0 |= (uint8_t)_BV(SUPPLY_ADC_CHANNEL); /* no digital input buffer on the analog pin */
    ADMUX = _BV(REFS1) | _BV(REFS0) | (SUPPLY_ADC_CHANNEL & 0x07u); /* 2.56 V internal */
    ADCSRB &= (uint8_t)~_BV(MUX5);
    ADCSRA = _BV(ADEN) | _BV(ADSC) | _BV(ADPS2) | _BV(ADPS1) | _BV(ADPS0);
#endif
}

bool supply_take_mv(uint16_t *mv)
{
#if SUPPLY_SENSE
    if (ADCSRA & _BV(ADSC))
        return false; /* still converting (only right after power-up) */
    uint16_t raw = ADC;
    ADCSRA |= _BV(ADSC); /* the next conversion, done by the next tick */
    /* The middle of the count's interval, (raw + 1/2) x uV per count / 1000, as one multiply
     * by a 16.16 constant: a 32-bit division costs the AVR ~600 cycles. */
    *mv = (uint16_t)((((uint32_t)raw * 2u + 1u) * SUPPLY_MV_Q16_PER_HALF_COUNT) >> 16);
    return true;
#else
    (void)mv;
    return false;
#endif
}
