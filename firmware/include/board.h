/* The board's protocol state machine (docs/serial-protocol.md §6) and its per-wheel velocity
 * loops, as pure C99 on one state struct. Every input carries its time (board microseconds, a
 * wrapping u32); output frames go through the tx callbacks. The AVR layer (src/avr) feeds it
 * received bytes, the 250 Hz control tick with the counters latched at the tick, and a poll from
 * the main loop with the counters latched together with the time. */
#ifndef OMNI_BOARD_H
#define OMNI_BOARD_H

#include <stdbool.h>
#include <stdint.h>

#include "config.h"
#include "frame.h"
#include "messages.h"
#include "velocity_loop.h"

/* Queue a whole frame for sending; false if it does not fit (it is then not sent at all). */
typedef bool (*board_tx_t)(void *ctx, const uint8_t *frame, uint8_t length);
/* Bytes the transmit queue can take now. */
typedef uint16_t (*board_tx_room_t)(void *ctx);

typedef struct {
    float duty[3]; /* signed PWM fraction, -1 ... 1, positive = motor's positive direction */
    bool enable;   /* motor driver enable (STBY / EN) */
    /* Supply compensation: the PWM duty applied is duty x duty_scale (nominal / measured
     * supply), clamped to +-1; 1 without a measurement. */
    float duty_scale;
} board_drive_t;

/* Diagnostics the protocol does not carry (read by the simavr harness and the host tests). */
typedef struct {
    uint32_t reports_sent;
    uint32_t reports_dropped; /* report due but the line busy with replies or a backlog, or late */
    uint32_t status_sent;
    uint32_t frames_dropped; /* replies refused: the reply queue was full (also an rx error) */
    uint32_t control_ticks;
} board_diag_t;

/* A reply the protocol promises (HELLO_ACK, GAINS, a STATUS answering HEARTBEAT, STOP or an
 * ignored velocity command), waiting for room in the transmit queue. Replies go out in the order
 * of their requests and before any report or unrequested STATUS. HELLO_ACK and GAINS are
 * encoded when the request is handled; a STATUS when it is sent (it carries the state then). */
typedef struct {
    uint8_t type;
    uint8_t length;
    uint8_t payload[HELLO_ACK_V1_3_SIZE];
} board_reply_t;

typedef struct {
    /* identity and transport */
    uint32_t boot_id;
    board_tx_t tx;
    board_tx_room_t tx_room;
    void *tx_ctx;
    uint8_t tx_seq;
    frame_parser_t parser;
    uint32_t decode_errors;   /* good-CRC frames rejected: type, length, direction, minor */
    uint32_t lost_errors;     /* runs of received bytes lost (full buffer) and refused replies */
    uint16_t tx_capacity;     /* the transmit queue's room when empty (read at board_init) */
    uint32_t errors_reported; /* rx error total carried by the last STATUS sent */
    uint32_t rx_errors_polled; /* board_rx_errors() as the last board_poll saw it */
    uint32_t now_us;          /* time of the input being handled */

    /* handshake */
    bool configured;
    uint8_t minor; /* minor version in effect: 0 (v1.0) or 1 (v1.1) */
    uint16_t watchdog_ms;
    uint16_t report_period_ms;

    /* motion */
    int32_t target_mrad_s[3]; /* applied: after clamping and the watchdog */
    bool any_target;          /* a target_mrad_s is not 0 (kept with it: the polls ask often) */
    bool motors_enabled;      /* driver enable: first velocity command after HELLO on */
    uint8_t last_command_seq;
    uint32_t last_command_us;
    uint16_t faults;
    uint16_t faults_sent; /* faults as left by the last STATUS */
    bool estop_open;           /* the e-stop loop as last read: open (board_estop_input) */
    uint8_t driver_ok_ticks;   /* consecutive ticks the driver fault output read "no fault" */

    /* supply (board_supply_input) */
    uint32_t supply_mv_q4;     /* filtered supply, mV x 16 */
    uint16_t supply_mv;        /* the same in mV; 0 until SUPPLY_SETTLE_TICKS readings */
    uint8_t supply_readings;   /* readings taken, up to SUPPLY_SETTLE_TICKS */
    uint8_t undervoltage_ticks; /* consecutive ticks on the other side of the threshold */
    uint16_t scale_mv;         /* the supply duty_scale was computed for */
    float duty_scale;          /* nominal / measured supply, in [SUPPLY_SCALE_MIN, _MAX] */

    /* schedule */
    uint32_t next_report_us;
    uint32_t next_status_us;
    bool status_pending; /* an unrequested STATUS (periodic, fault change) waiting for the line */
    uint8_t reply_head, reply_count;
    bool not_configured_reply_sent;
    uint32_t not_configured_reply_us;

    /* velocity loops */
    msg_gains_t gains_wire;
    vl_gains_t gains;
    vl_state_t loop[3];
    uint32_t count_history[SPEED_WINDOW_TICKS][3];
    uint8_t history_index;
    uint8_t history_fill;
    float measured_rad_s[3];
    bool saturated[3];
    uint8_t saturated_ticks;   /* consecutive ticks with a wheel saturated */
    uint8_t unsaturated_ticks; /* consecutive ticks with none */
    uint8_t stall_ticks[3];
    /* The targets as the tick last saw them, in rad/s, and the stall threshold (10 % of the
     * target, in counts per speed window), recomputed only when a target changes. */
    int32_t tick_target_mrad_s[3];
    float tick_target_rad_s[3];
    int32_t stall_below_counts[3];

    board_diag_t diag;
#ifdef DEBUG_HANG_TYPE
    bool debug_hang; /* test builds only: a frame of this type hangs the main loop (WDT test) */
#endif
    /* IMU (board_imu.c, v1.3): the part found at power-up and the z rate summed per tick */
    uint8_t imu_part;      /* 0: none (no IMU_REPORT, HELLO_ACK says so) */
    bool imu_has_data;     /* a reading arrived since power-up */
    int32_t yaw_sum;       /* z-rate readings summed, raw LSB, one per tick (wraps) */
    uint16_t imu_ticks;    /* ticks summed (wraps) */
    int16_t gyro[3], accel[3]; /* the latest reading */
    int32_t accel_sum[3];  /* the readings since the last IMU_REPORT, summed ... */
    uint8_t accel_count;   /* ... and counted */
    uint32_t imu_time_us;  /* the tick of the latest reading */
    uint8_t imu_flags;     /* IMU_FLAG_* since the last IMU_REPORT */
    uint32_t next_imu_us;

    /* Last: the replies' buffers (42 bytes each since v1.3) behind the fields the loop reads
     * every pass, whose offsets stay small (short AVR addressing). */
    board_reply_t replies[REPLY_QUEUE_LEN];
} board_t;

void board_init(board_t *b, uint32_t boot_id, uint32_t now_us, board_tx_t tx,
                board_tx_room_t tx_room, void *tx_ctx);
/* One received byte and its arrival time (it may be a little older than the last poll). Feed a
 * byte only while board_rx_ready(): a request is taken only when its replies can be queued. */
void board_rx_byte(board_t *b, uint8_t byte, uint32_t arrival_us);
/* Received bytes in order with their arrivals, as board_rx_byte one after the other, while
 * board_rx_ready(): returns how many were taken (the rest stay with the caller). The main loop's
 * form: one call per pass, the bytes inside a frame stored without a call each. */
uint8_t board_rx_bytes(board_t *b, const uint8_t *bytes, const uint32_t *arrival_us, uint8_t n);
/* False while replies wait for room in the transmit queue: leave received bytes where they are
 * (the receive buffer) until then. */
static inline bool board_rx_ready(const board_t *b)
{
    return b->reply_count == 0; /* inline: asked per received byte */
}
/* `runs` runs of received bytes were lost before the next byte (receive buffer full): each is an
 * rx error (docs/serial-protocol.md §2.1). */
void board_rx_lost(board_t *b, uint8_t runs);
/* Main-loop work at now_us: inter-byte timeout, command watchdog, encoder report (counts latched
 * at now_us), periodic and pending STATUS. */
void board_poll(board_t *b, uint32_t now_us, const uint32_t counts[3]);
/* The 250 Hz control tick with the counters latched at the tick (board_control.c): speeds, loops,
 * saturation and stall faults. Writes what the motor drivers get. */
void board_control_tick(board_t *b, const uint32_t counts[3], board_drive_t *out);

/* The wired e-stop: `tripped` when the loop opened since the last call (the pin-change ISR has
 * already cut the drive), `loop_open` its level now. Opening latches ESTOP (targets zero, drivers
 * off, velocity commands ignored); closing only clears ESTOP_OPEN: ESTOP stays until a HELLO
 * arrives with the loop closed (docs/serial-protocol.md §6.10). */
void board_estop_input(board_t *b, bool tripped, bool loop_open);
/* The motor drivers' fault output at a control tick (before board_control_tick): a fault sets
 * DRIVER and stops the motors; DRIVER clears after DRIVER_RECOVER_TICKS ticks without one. */
void board_driver_fault_input(board_t *b, bool fault);

/* One supply reading (mV) at a control tick, before board_control_tick: filtered (first order,
 * 8 ticks), it sets the duty scale (nominal / filtered) and UNDERVOLTAGE (below UNDERVOLTAGE_MV
 * for 0.1 s; cleared above it + the hysteresis for 0.1 s). */
void board_supply_input(board_t *b, uint16_t supply_mv);

/* The IMU (v1.3, board_imu.c). At start-up, after the probe: `part` 0 = none. */
void board_imu_present(board_t *b, uint8_t part);
/* One reading at a control tick (`ok` false: the read failed, the last reading is summed
 * again and the next IMU_REPORT says so). The z rate is summed into yaw_sum here, so the yaw
 * survives any report lost on the link. */
void board_imu_input(board_t *b, bool ok, const int16_t gyro[3], const int16_t accel[3],
                     uint32_t tick_us);
/* For board.c: the IMU fields of a HELLO_ACK, and the IMU_REPORT's payload when one is due
 * (its length; 0: none due; the schedule moves on either way: a report the line has no room
 * for is not sent, the next carries the sum). */
void board_imu_ack(const board_t *b, msg_hello_ack_t *a);
uint8_t board_imu_report_due(board_t *b, uint8_t *payload);

/* rx_error_count of §2 and §5 (all receive errors since boot, not saturated). */
uint32_t board_rx_errors(const board_t *b);
uint8_t board_state(const board_t *b);
/* For board.c and board_control.c: a fault flag set (on) or cleared. */
static inline void board_set_fault(board_t *b, uint16_t mask, bool on)
{
    b->faults = on ? (uint16_t)(b->faults | mask) : (uint16_t)(b->faults & ~mask);
}

/* Counts per wheel revolution and the speed conversion the loops use. */
#define COUNTS_PER_WHEEL_REV \
    ((float)ENCODER_PPR * (float)DECODING_FACTOR * (float)GEAR_RATIO_MILLI / 1000.0f)
#define CONTROL_DT_S (1.0f / (float)CONTROL_RATE_HZ)


#endif
