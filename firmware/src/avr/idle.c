/* Sleep until the next interrupt unless work is waiting. Above both clock.c (control tick, 1 ms
 * wake-up) and uart.c (received bytes): it asks each whether something is pending, so neither of
 * them needs the other. */
#include <avr/interrupt.h>
#include <avr/sleep.h>

#include "hal.h"

void clock_idle(bool rx_wakes)
{
    cli();
    if (!control_tick_pending_locked() && !wake_ms_pending_locked() &&
        !(rx_wakes && uart_rx_pending_locked())) {
        sleep_enable();
        sei(); /* the instruction after SEI runs first: no wake-up is lost in between */
        sleep_cpu();
        sleep_disable();
    }
    sei();
}
