/* Board time: Timer5 counts at 16 MHz / 8 = 2 MHz, its overflow (every 32.768 ms) extends it.
 * Control tick: Timer1 CTC at 16 MHz / 64 / 1000 = 250 Hz; its ISR latches the encoder counters
 * so the loop measures speed over exact 4 ms steps, whatever the main loop's latency.
 * Wake-up: Timer0 CTC at 16 MHz / 64 / 250 = 1 kHz sets a flag, so the idle main loop (SLEEP)
 * serves its schedule (reports, timeouts, STATUS) every millisecond; the many other wake-ups
 * (each encoder edge is an interrupt) cost one look at the flags and sleep again. */
#include <avr/interrupt.h>
#include <avr/io.h>
#include <avr/sleep.h>
#include <util/atomic.h>

#include "hal.h"

static volatile uint32_t clock_high_us; /* 32768 us per Timer5 overflow, kept pre-multiplied */
volatile uint16_t clock_high_4us;        /* the same in 4 us steps, low 16 bits (hal.h) */
static volatile uint32_t tick_counts[3];
static volatile bool tick_pending;

ISR(TIMER5_OVF_vect)
{
    clock_high_us += 32768u;
    clock_high_4us += 8192u;
}

ISR(TIMER0_COMPA_vect)
{
    GPIOR0 |= EV_MS;
}

ISR(TIMER1_COMPA_vect)
{
    uint32_t c[3];
    encoders_read_locked(c);
    if (tick_pending)
        omni_diag.tick_overruns++;
    tick_counts[0] = c[0];
    tick_counts[1] = c[1];
    tick_counts[2] = c[2];
    tick_pending = true;
    GPIOR0 |= EV_TICK;
}

void clock_init(void)
{
    TCCR5A = 0;
    TCNT5 = 0;
    TIFR5 = _BV(TOV5);
    TIMSK5 = _BV(TOIE5);
    TCCR5B = _BV(CS51); /* normal mode, /8 */

    TCCR1A = 0;
    TCNT1 = 0;
    OCR1A = (uint16_t)(F_CPU / 64u / CONTROL_RATE_HZ - 1u);
    TIFR1 = _BV(OCF1A);
    TIMSK1 = _BV(OCIE1A);
    TCCR1B = _BV(WGM12) | _BV(CS11) | _BV(CS10); /* CTC on OCR1A, /64 */

    TCCR0A = _BV(WGM01); /* CTC on OCR0A */
    TCNT0 = 0;
    OCR0A = (uint8_t)(F_CPU / 64u / 1000u - 1u);
    TIFR0 = _BV(OCF0A);
    TIMSK0 = _BV(OCIE0A);
    TCCR0B = _BV(CS01) | _BV(CS00); /* /64 */
    set_sleep_mode(SLEEP_MODE_IDLE);
    sleep_enable(); /* for good: clock_idle (hal.h) is the only SLEEP */
}

bool control_tick_pending_locked(void)
{
    return tick_pending;
}

bool wake_ms_take(void)
{
    /* SBI/CBI on GPIOR0: single-bit, atomic. */
    if (!(GPIOR0 & EV_MS))
        return false;
    GPIOR0 &= (uint8_t)~EV_MS;
    return true;
}

bool wake_ms_pending_locked(void)
{
    return (GPIOR0 & EV_MS) != 0;
}

uint32_t clock_us_locked(void)
{
    uint16_t t = TCNT5;
    uint32_t high = clock_high_us;
    /* An overflow not yet serviced: count it if TCNT5 was read after it. */
    if ((TIFR5 & _BV(TOV5)) && t < 0x8000u)
        high += 32768u;
    return high + (t >> 1);
}

uint32_t clock_us(void)
{
    uint32_t now;
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE)
    {
        now = clock_us_locked();
    }
    return now;
}

bool control_tick_take(uint32_t counts[3])
{
    bool taken = false;
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE)
    {
        if (tick_pending) {
            counts[0] = tick_counts[0];
            counts[1] = tick_counts[1];
            counts[2] = tick_counts[2];
            tick_pending = false;
            GPIOR0 &= (uint8_t)~EV_TICK;
            taken = true;
        }
    }
    return taken;
}
