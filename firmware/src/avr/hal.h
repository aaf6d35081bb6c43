/* The AVR hardware layer under the portable board state machine. */
#ifndef OMNI_HAL_H
#define OMNI_HAL_H

#include <avr/interrupt.h>
#include <avr/io.h>
#include <avr/sleep.h>
#include <stdbool.h>
#include <stdint.h>

#include "board.h"

/* Diagnostics for the simavr harness and a debugger: a global with a fixed layout, found by its
 * symbol `omni_diag` in the ELF. Updated by the main loop (and the ISRs for their counters). */
#define OMNI_DIAG_MAGIC 0x4F4D4E49u /* "OMNI" */
typedef struct {
    uint32_t magic;
    uint32_t control_ticks;    /* control ticks run */
    uint32_t tick_overruns;    /* ticks whose sample was overwritten before the loop ran it */
    uint32_t encoder_errors[3];/* impossible quadrature transitions, per wheel */
    uint32_t reports_sent;
    uint32_t reports_dropped;
    uint32_t status_sent;
    uint32_t frames_dropped;
    uint32_t rx_overflows;     /* bytes lost: receive ring full or USART data overrun */
    uint32_t rx_errors;        /* the protocol's rx_error_count, unsaturated */
    uint16_t max_loop_us;      /* longest main-loop iteration seen */
    uint8_t reset_flags;       /* MCUSR at this boot: 1 power-on, 2 external, 4 brown-out, 8 WDT */
    uint8_t state;
    uint32_t boot_id;
    uint32_t reset_counter;
    uint16_t max_tick_us; /* longest control tick (loops, faults, PWM update) */
    uint16_t max_poll_us; /* longest board_poll (watchdog, report, STATUS) */
    int32_t target_mrad_s[3]; /* the targets applied now (after clamp, watchdog, STOP) */
    uint16_t faults;          /* fault_flags as STATUS would send them now */
    uint8_t configured;       /* 1 after an accepted HELLO */
    uint16_t supply_mv;       /* the filtered supply (0: not measured yet) */
} omni_diag_t;
extern volatile omni_diag_t omni_diag; /* diag.c */

/* Work for the main loop, one bit each in GPIOR0 (an I/O register: SBI/CBI set and clear a bit
 * atomically, and the idle test is one IN): the ISRs set them, the main loop clears them. An
 * encoder edge sets none, so the many wake-ups it causes cost the loop one look. */
#define EV_TICK _BV(0) /* clock.c: a control tick latched the counters */
#define EV_MS _BV(1)   /* clock.c: the 1 kHz wake-up */
#define EV_RX _BV(2)   /* uart.c: RX_WAKE_BYTES wait in the ring (cleared once emptied) */
#define EV_ESTOP _BV(3) /* estop.c: the e-stop loop opened (the drive is already cut) */
#define EV_ALL (EV_TICK | EV_MS | EV_RX | EV_ESTOP)

/* clock.c: free-running microsecond clock (Timer5) and the 250 Hz control tick (Timer1). */
void clock_init(void);
uint32_t clock_us(void);        /* with interrupts enabled or disabled */
uint32_t clock_us_locked(void); /* interrupts already disabled */
/* Board time in 4 us steps, low 16 bits (= clock_us_locked() >> 2), interrupts disabled. Inline
 * and 16-bit: the receive ISR stamps every byte with it, and a call from an ISR costs the saving
 * of every call-clobbered register. */
extern volatile uint16_t clock_high_4us; /* clock.c: 8192 per Timer5 overflow */
static inline uint16_t clock_4us_locked(void)
{
    uint16_t t = TCNT5;
    uint16_t high = clock_high_4us;
    /* An overflow not yet serviced: count it if TCNT5 was read after it. */
    if ((TIFR5 & _BV(TOV5)) && t < 0x8000u)
        high = (uint16_t)(high + 8192u);
    return (uint16_t)(high + (t >> 3));
}

/* encoders.c: any-edge external interrupts INT0-5, x4 decoding. */
void encoders_init(void);
void encoders_read_locked(uint32_t counts[3]); /* interrupts disabled */

/* The control tick latches the counters in its ISR; the main loop takes the sample. */
bool control_tick_take(uint32_t counts[3]);
bool control_tick_pending_locked(void);
/* True once per millisecond (Timer0), then false until the next one. */
bool wake_ms_take(void);
bool wake_ms_pending_locked(void);

/* Idle until the next interrupt (at the latest the 1 kHz wake-up) unless one of the events in
 * `mask` is set (EV_RX is left out while the board holds received bytes back). Inline, and the
 * sleep enable bit left set (clock_init; this is the only SLEEP): most wake-ups are encoder
 * edges, and each costs the loop only this. */
static inline void clock_idle(uint8_t mask)
{
    cli();
    if (!(GPIOR0 & mask)) {
        sei(); /* the instruction after SEI runs first: no wake-up is lost in between */
        sleep_cpu();
    }
    sei();
}

/* estop.c: the wired e-stop on its pin-change interrupt, and the drivers' fault output. */
extern volatile uint8_t estop_tripped; /* set by the ISR, cleared by estop_take_trip */
void estop_init(void);
bool estop_take_trip(void); /* the loop opened since the last call (clears the latch) */
bool estop_loop_open(void);
bool driver_fault_active(void);

/* supply.c: the supply through its divider on ADC0, one conversion per control tick. */
void supply_init(void);
bool supply_take_mv(uint16_t *mv); /* false while the first conversion runs */

/* spi.c: the SPI master and the IMU's chip select (a transfer for lsm6dso.c). */
void spi_init(void);
void spi_xfer(uint8_t *buf, uint8_t n);

/* motors.c: Timer4 PWM, DIR and EN. */
void motors_init(void);
void motors_apply(const board_drive_t *drive);

/* uart.c: USART0 with interrupt-driven rings. */
void uart_init(void);
/* Up to `max` received bytes and their arrivals (board time, 4 us steps), oldest first, left in
 * the ring until uart_consume(); `now` is a recent clock_us() (within 131 ms). */
uint8_t uart_peek(uint8_t *bytes, uint32_t *arrival_us, uint8_t max, uint32_t now);
void uart_consume(uint8_t n); /* drops the n oldest bytes (at most what uart_peek returned) */
bool uart_rx_pending_locked(void);
/* Runs of received bytes lost (receive ring full, or a USART data overrun) since the last call;
 * also adds the bytes lost to omni_diag.rx_overflows. */
uint8_t uart_take_lost_runs(void);
bool uart_send_frame(void *ctx, const uint8_t *frame, uint8_t length);
uint16_t uart_tx_room(void *ctx);

/* boot.c */
uint8_t boot_reset_flags(void);
uint32_t boot_make_id(uint32_t *reset_counter);

#endif
