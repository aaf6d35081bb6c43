/* The motor board: hardware set-up, then the main loop that feeds the portable board state
 * machine and is the only place the watchdog is fed. */
#include <avr/interrupt.h>
#include <avr/io.h>
#include <avr/wdt.h>
#include <util/atomic.h>

#include "board.h"
#include "hal.h"
#include "lsm6dso.h"
#include "pins.h"

static board_t board __attribute__((section(".noinit"))); /* board_init clears it */
#if IMU_SPI
static lsm6dso_t imu;
#endif

/* The IMU at a control tick: read, and its z rate summed on the board (board_imu_input). A
 * part absent at power-up is looked for once more after IMU_RETRY_TICKS (its own boot takes
 * ~10 ms), unless a host has already been told there is none. */
#define IMU_RETRY_TICKS 5u
static void imu_tick(uint32_t tick_us)
{
#if IMU_SPI
    if (!imu.present) {
        if (board.diag.control_ticks == IMU_RETRY_TICKS && !board.configured &&
            lsm6dso_probe(&imu, spi_xfer))
            board_imu_present(&board, IMU_PART_LSM6DSO);
        return;
    }
    int16_t gyro[3], accel[3];
    bool ok = lsm6dso_read(&imu, gyro, accel);
    board_imu_input(&board, ok, gyro, accel, tick_us);
#else
    (void)tick_us;
#endif
}

/* Bytes handled per loop pass: a flood of input cannot starve the control tick. */
#define RX_BYTES_PER_PASS 32u

static void note_max(volatile uint16_t *max_us, uint32_t us)
{
    if (us > *max_us)
        *max_us = us > 0xFFFFu ? 0xFFFFu : (uint16_t)us;
}

static void update_diag(uint32_t loop_start_us)
{
    note_max(&omni_diag.max_loop_us, clock_us() - loop_start_us);
    omni_diag.control_ticks = board.diag.control_ticks;
    omni_diag.reports_sent = board.diag.reports_sent;
    omni_diag.reports_dropped = board.diag.reports_dropped;
    omni_diag.status_sent = board.diag.status_sent;
    omni_diag.frames_dropped = board.diag.frames_dropped;
    omni_diag.rx_errors = board.rx_errors_polled; /* update_diag runs after board_poll */
    omni_diag.state = board_state(&board);
    for (uint8_t i = 0; i < 3; i++)
        omni_diag.target_mrad_s[i] = board.target_mrad_s[i];
    omni_diag.faults = board.faults;
    omni_diag.configured = board.configured;
    omni_diag.supply_mv = board.supply_mv;
}

static void debug_hang_check(void)
{
#ifdef DEBUG_HANG_TYPE
    while (board.debug_hang) { /* a hung main loop, for testing the hardware watchdog */
    }
#endif
}

int main(void)
{
    /* A hung main loop resets the board after 60 ms (the loop runs in well under 5 ms). */
    wdt_enable(WDTO_60MS);

    LED_DDR |= _BV(LED_BIT);
    motors_init(); /* PWM 0, DIR low, EN input: drivers held off by their pull-down */
    encoders_init();
    estop_init(); /* after motors_init: an open loop at power-up keeps the drive cut */
    uart_init();
    clock_init();

    omni_diag.magic = OMNI_DIAG_MAGIC;
    omni_diag.reset_flags = boot_reset_flags();
    uint32_t reset_counter = 0;
    uint32_t boot_id = boot_make_id(&reset_counter);
    omni_diag.boot_id = boot_id;
    omni_diag.reset_counter = reset_counter;
    supply_init(); /* after the boot id: that borrowed the ADC */

    board_init(&board, boot_id, clock_us(), uart_send_frame, uart_tx_room, 0);
#if IMU_SPI
    spi_init();
    if (lsm6dso_probe(&imu, spi_xfer))
        board_imu_present(&board, IMU_PART_LSM6DSO);
#endif
    sei();

    uint32_t blink_us = 0;
    bool supply_due = false;
    bool imu_due = false;
    uint32_t imu_due_us = 0;
    /* The events that make a pass: received bytes only while the board takes them (replies
     * waiting for the line hold them in the ring: a request is taken only when its replies can
     * be queued, none is dropped). */
    uint8_t events = EV_ALL;
    for (;;) {
        wdt_reset();
        /* Most wake-ups are encoder edges, which need nothing from the loop (they set no
         * event): one look at GPIOR0 and back to sleep. A pass runs only for the 1 ms schedule,
         * a control tick or a filling receive ring (not for each byte: the 1 ms pass takes them),
         * and only the 1 ms one runs the schedule (replies to frames go out from the byte
         * handling itself). */
        if (!(GPIOR0 & events)) {
            clock_idle(events);
            continue;
        }
        bool ms = wake_ms_take();
        uint32_t loop_start = clock_us();

        /* The e-stop first: its ISR has cut the drive; the board latches ESTOP before it takes
         * any byte or runs the tick, so no command of this pass can switch it back on. */
        if ((GPIOR0 & EV_ESTOP) || estop_loop_open() != board.estop_open)
            board_estop_input(&board, estop_take_trip(), estop_loop_open());

        uint8_t lost = uart_take_lost_runs();
        if (lost)
            board_rx_lost(&board, lost);
        if (board_rx_ready(&board)) {
            uint8_t bytes[RX_BYTES_PER_PASS];
            uint32_t arrivals[RX_BYTES_PER_PASS];
            uint8_t n = uart_peek(bytes, arrivals, RX_BYTES_PER_PASS, loop_start);
            if (n)
                uart_consume(board_rx_bytes(&board, bytes, arrivals, n));
        }

        uint32_t counts[3];
        if ((GPIOR0 & EV_TICK) && control_tick_take(counts)) {
            uint32_t tick_start = clock_us();
            board_drive_t drive;
            board_driver_fault_input(&board, driver_fault_active());
            board_control_tick(&board, counts, &drive);
            motors_apply(&drive);
            supply_due = true; /* one supply reading per control tick (below) */
            imu_due_us = tick_start; /* and one IMU reading */
            imu_due = true;
            note_max(&omni_diag.max_tick_us, clock_us() - tick_start);
        }
        events = board_rx_ready(&board) ? EV_ALL : (uint8_t)(EV_ALL & ~EV_RX);
        if (!ms) {
            debug_hang_check();
            continue;
        }

        uint32_t now;
        ATOMIC_BLOCK(ATOMIC_FORCEON)
        {
            now = clock_us_locked();
            encoders_read_locked(counts);
        }
        board_poll(&board, now, counts);
        note_max(&omni_diag.max_poll_us, clock_us() - now);

        /* LED: slow blink waiting for HELLO, fast blink while running, on when idle. */
        uint8_t state = board_state(&board);
        uint32_t half_period_us = state == STATE_BOOTED ? 500000u : 100000u;
        if (state == STATE_IDLE) {
            LED_PORT |= _BV(LED_BIT);
        } else if ((uint32_t)(now - blink_us) >= half_period_us) {
            blink_us = now;
            LED_PORT ^= _BV(LED_BIT);
        }
        update_diag(loop_start);
        /* The supply at the very end of the 1 ms pass after a tick, after the diagnostics:
         * nothing of the pass (nor its omni_diag, which the harness reads) waits behind it.
         * The conversion the last reading started has long finished (104 us). */
        uint16_t supply_mv;
        if (supply_due && supply_take_mv(&supply_mv)) {
            supply_due = false;
            board_supply_input(&board, supply_mv); /* scales the next tick's duty */
        }
        /* The IMU likewise, once per tick (its sum does not care where in the tick). */
        if (imu_due) {
            imu_due = false;
            imu_tick(imu_due_us);
        }
        debug_hang_check();
        events = board_rx_ready(&board) ? EV_ALL : (uint8_t)(EV_ALL & ~EV_RX);
    }
}
