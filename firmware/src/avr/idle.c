/* Sleep until the next interrupt unless work is waiting: the event bits the ISRs of clock.c and
 * uart.c set in GPIOR0 (hal.h), so neither of them needs the other. */
#include <avr/interrupt.h>
#include <avr/sleep.h>

#include "hal.h"

void clock_idle(uint8_t mask)
{
    cli();
    if (!(GPIOR0 & mask)) {
        sleep_enable();
        sei(); /* the instruction after SEI runs first: no wake-up is lost in between */
        sleep_cpu();
        sleep_disable();
    }
    sei();
}
