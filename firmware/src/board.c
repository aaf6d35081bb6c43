#include "board.h"

#include <string.h>

/* 32-bit on purpose: on the AVR an int (and an unsigned) is 16 bits, and 100 ms in us is not. */
#define US_PER_MS ((uint32_t)1000u)

/* Compile-time checks (C99 has no _Static_assert): a negative array size fails the build. */
typedef char check_status_period_fits[(STATUS_PERIOD_MS * US_PER_MS == 100000uL) ? 1 : -1];
typedef char check_interval_fits[(NOT_CONFIGURED_STATUS_INTERVAL_MS * US_PER_MS == 100000uL) ? 1
                                                                                              : -1];

/* --- small helpers ------------------------------------------------------------------------ */
static bool due(uint32_t now_us, uint32_t at_us)
{
    /* Wrap-safe "now >= at" for instants less than 2^31 us (35 min) apart. */
    return (int32_t)(now_us - at_us) >= 0;
}

static uint16_t clamp_u16(uint16_t v, uint16_t lo, uint16_t hi)
{
    return v < lo ? lo : (v > hi ? hi : v);
}

static bool speeds_nonzero(const int32_t v[3])
{
    return v[0] != 0 || v[1] != 0 || v[2] != 0;
}

static bool any_target(const board_t *b)
{
    return b->any_target;
}

static void stop_targets(board_t *b)
{
    for (uint8_t i = 0; i < 3; i++)
        b->target_mrad_s[i] = 0;
    b->any_target = false;
}

uint32_t board_rx_errors(const board_t *b)
{
    return frame_parser_errors(&b->parser) + b->decode_errors + b->lost_errors;
}

uint8_t board_state(const board_t *b)
{
    if (!b->configured)
        return STATE_BOOTED;
    return any_target(b) ? STATE_RUNNING : STATE_IDLE;
}

/* A stopping fault (e-stop, driver, supply): targets zero and the drivers off now; the targets
 * stay zero after it clears, so nothing moves until the host commands again. */
static void fault_stop(board_t *b, uint16_t mask)
{
    board_set_fault(b, mask, true);
    stop_targets(b);
    b->motors_enabled = false;
}

/* --- sending ------------------------------------------------------------------------------ */
static bool send(board_t *b, uint8_t type, const uint8_t *payload, uint8_t length)
{
    uint8_t frame[FRAME_MAX_SIZE];
    uint8_t n = frame_encode(frame, type, b->tx_seq, payload, length);
    if (!b->tx(b->tx_ctx, frame, n))
        return false;
    b->tx_seq++; /* only frames that left count: the host sees no false gap */
    return true;
}

static bool room_for(board_t *b, uint16_t bytes)
{
    return b->tx_room(b->tx_ctx) >= bytes;
}

#define REPORT_FRAME_SIZE (ENCODER_REPORT_SIZE + FRAME_OVERHEAD)
#define STATUS_FRAME_SIZE (STATUS_SIZE + FRAME_OVERHEAD)

/* Bytes waiting in the transmit queue. */
static uint16_t tx_backlog(board_t *b)
{
    uint16_t room = b->tx_room(b->tx_ctx);
    return room >= b->tx_capacity ? 0u : (uint16_t)(b->tx_capacity - room);
}

/* Replies first: a report or an unrequested STATUS goes only when no reply waits and the
 * transmit queue holds at most about one frame, so a reply is never queued behind more. */
static bool background_may_send(board_t *b, uint16_t bytes)
{
    return b->reply_count == 0 && tx_backlog(b) <= TX_BACKLOG_MAX_BYTES && room_for(b, bytes);
}

/* A STATUS with the state of now, if the transmit queue takes it. */
static bool status_now(board_t *b)
{
    uint32_t errors = board_rx_errors(b);
    if (errors > b->errors_reported)
        board_set_fault(b, FAULT_RX_ERRORS, true);
    msg_status_t m;
    m.boot_id = b->boot_id;
    m.board_time_us = b->now_us;
    m.fault_flags = b->faults;
    m.state = board_state(b);
    m.last_command_seq = b->last_command_seq;
    m.rx_error_count = errors > 0xFFFFu ? 0xFFFFu : (uint16_t)errors;
    for (uint8_t i = 0; i < 3; i++)
        m.speeds_mrad_s[i] = b->target_mrad_s[i];
    m.with_supply = b->configured && b->minor >= 2; /* the v1.2 STATUS */
    m.supply_mv = b->supply_mv;
    uint8_t payload[STATUS_V1_2_SIZE];
    uint8_t length = msg_encode_status(payload, &m);
    if (!send(b, MSG_STATUS, payload, length))
        return false;
    b->diag.status_sent++;
    b->status_pending = false; /* any STATUS carries what an unrequested one would have */
    b->errors_reported = errors;
    board_set_fault(b, FAULT_RX_ERRORS, false); /* carried once: cleared after this STATUS */
    b->faults_sent = b->faults;
    b->next_status_us = b->now_us + STATUS_PERIOD_MS * US_PER_MS;
    return true;
}

/* An unrequested STATUS (periodic, fault change, watchdog): now if the line is free of replies
 * and backlog, otherwise it stays pending and goes out from a later poll. */
static void send_status(board_t *b)
{
    if (!background_may_send(b, STATUS_FRAME_SIZE) || !status_now(b))
        b->status_pending = true;
}

/* Queued replies into the transmit queue, in order, as far as it has room. */
static void flush_replies(board_t *b)
{
    while (b->reply_count > 0) {
        const board_reply_t *r = &b->replies[b->reply_head];
        bool sent = r->type == MSG_STATUS ? status_now(b) : send(b, r->type, r->payload, r->length);
        if (!sent)
            return;
        b->reply_head = (uint8_t)((b->reply_head + 1u) % REPLY_QUEUE_LEN);
        b->reply_count--;
    }
}

/* A reply the protocol promises: sent now if it can be, else queued. A full queue (only when one
 * byte released several frames at once) refuses it visibly: an rx error. */
static void reply(board_t *b, uint8_t type, const uint8_t *payload, uint8_t length)
{
    flush_replies(b);
    if (b->reply_count >= REPLY_QUEUE_LEN) {
        b->diag.frames_dropped++;
        b->lost_errors++;
        return;
    }
    board_reply_t *r = &b->replies[(b->reply_head + b->reply_count) % REPLY_QUEUE_LEN];
    r->type = type;
    r->length = length;
    if (length)
        memcpy(r->payload, payload, length);
    b->reply_count++;
    flush_replies(b);
}

static void reply_status(board_t *b)
{
    reply(b, MSG_STATUS, NULL, 0);
}

static void send_gains(board_t *b)
{
    uint8_t payload[GAINS_SIZE];
    msg_encode_gains(payload, &b->gains_wire);
    reply(b, MSG_GAINS, payload, GAINS_SIZE);
}

/* --- receiving ---------------------------------------------------------------------------- */
static void on_hello(board_t *b, const msg_hello_t *h)
{
    bool accepted = h->protocol_version == PROTOCOL_VERSION;
    if (accepted) {
        uint16_t wd = h->watchdog_ms ? h->watchdog_ms : DEFAULT_WATCHDOG_MS;
        uint16_t rp = h->report_period_ms ? h->report_period_ms : DEFAULT_REPORT_PERIOD_MS;
        b->minor = (h->has_minor && h->minor >= PROTOCOL_MINOR) ? PROTOCOL_MINOR : h->minor;
        /* With the IMU reports beside (v1.3 and a part), the link carries fewer reports. */
        uint16_t rp_min = (b->minor >= 3 && b->imu_part) ? (uint16_t)REPORT_PERIOD_MS_MIN_IMU
                                                         : (uint16_t)REPORT_PERIOD_MS_MIN;
        b->watchdog_ms = clamp_u16(wd, WATCHDOG_MS_MIN, WATCHDOG_MS_MAX);
        b->report_period_ms = clamp_u16(rp, rp_min, (uint16_t)REPORT_PERIOD_MS_MAX);
        uint32_t latest = b->now_us + (uint32_t)b->report_period_ms * US_PER_MS;
        if (!due(latest, b->next_report_us))
            b->next_report_us = latest; /* a shorter period takes effect now */
        /* Half a report period after the reports: the two never load one tick together. */
        b->next_imu_us = b->next_report_us + (uint32_t)b->report_period_ms * (US_PER_MS / 2u);
        b->configured = true;
        stop_targets(b);
        b->motors_enabled = false; /* until the first velocity command after this HELLO */
        for (uint8_t i = 0; i < 3; i++)
            vl_reset(&b->loop[i]);
        board_set_fault(b, FAULT_NOT_CONFIGURED | FAULT_WATCHDOG | FAULT_SPEED_CLAMPED, false);
        /* The host's clear of a wired e-stop: only with the loop closed (§6.10). */
        if (!b->estop_open)
            board_set_fault(b, FAULT_ESTOP, false);
    }
    msg_hello_ack_t a;
    a.protocol_version = PROTOCOL_VERSION;
    a.firmware_major = FIRMWARE_MAJOR;
    a.firmware_minor = FIRMWARE_MINOR;
    a.n_wheels = N_WHEELS;
    a.counter_bits = COUNTER_BITS;
    a.accepted = accepted ? 1 : 0;
    a.watchdog_ms = b->watchdog_ms;
    a.report_period_ms = b->report_period_ms;
    a.encoder_ppr = ENCODER_PPR;
    a.boot_id = b->boot_id;
    /* A 6-byte HELLO gets the 24-byte answer, refused or not, with the minor in effect (the
     * previous one when refused: nothing changes then). */
    a.extended = h->has_minor;
    a.minor = b->minor;
    a.decoding_factor = DECODING_FACTOR;
    a.gear_ratio_milli = GEAR_RATIO_MILLI;
    a.max_wheel_speed_mrad_s = MAX_WHEEL_SPEED_MRAD_S;
    a.supply_nominal_mv = SUPPLY_SENSE ? SUPPLY_NOMINAL_MV : 0;
    a.undervoltage_mv = SUPPLY_SENSE ? UNDERVOLTAGE_MV : 0;
    board_imu_ack(b, &a);
    uint8_t payload[HELLO_ACK_V1_3_SIZE];
    uint8_t n = msg_encode_hello_ack(payload, &a);
    reply(b, MSG_HELLO_ACK, payload, n);
    if (accepted && a.extended && b->minor >= 1)
        send_gains(b);
}

static void on_set_wheel_velocities(board_t *b, const frame_t *f, const int32_t speeds[3])
{
    if (!b->configured) {
        /* Ignored before HELLO; NOT_CONFIGURED is already set. Say so, at most 10 times/s. */
        if (!b->not_configured_reply_sent ||
            due(b->now_us,
                b->not_configured_reply_us + NOT_CONFIGURED_STATUS_INTERVAL_MS * US_PER_MS)) {
            b->not_configured_reply_sent = true;
            b->not_configured_reply_us = b->now_us;
            reply_status(b);
        }
        return;
    }
    if (b->faults & FAULTS_STOPPING)
        return; /* e-stop, driver fault or undervoltage: ignored until it clears (§6.10) */
    bool clamped = false;
    for (uint8_t i = 0; i < 3; i++) {
        int32_t v = speeds[i];
        if (v > MAX_WHEEL_SPEED_MRAD_S) {
            v = MAX_WHEEL_SPEED_MRAD_S;
            clamped = true;
        } else if (v < -MAX_WHEEL_SPEED_MRAD_S) {
            v = -MAX_WHEEL_SPEED_MRAD_S;
            clamped = true;
        }
        b->target_mrad_s[i] = v;
    }
    b->any_target = speeds_nonzero(b->target_mrad_s);
    board_set_fault(b, FAULT_SPEED_CLAMPED, clamped);
    board_set_fault(b, FAULT_WATCHDOG, false);
    b->last_command_seq = f->seq;
    b->last_command_us = b->now_us;
    b->motors_enabled = true;
}

static void on_stop(board_t *b, const frame_t *f)
{
    stop_targets(b);
    b->last_command_seq = f->seq;
    reply_status(b);
}

static void on_set_gains(board_t *b, const msg_gains_t *g)
{
    b->gains_wire = *g;
    b->gains = vl_gains_from_wire(g->kff_e4, g->kp_e4, g->ki_e4);
    send_gains(b);
}

static void on_frame(void *ctx, const frame_t *f)
{
    board_t *b = (board_t *)ctx;
    bool ok = false;
    switch (f->type) {
    case MSG_HELLO: {
        msg_hello_t h;
        ok = msg_decode_hello(f, &h);
        if (ok)
            on_hello(b, &h);
        break;
    }
    case MSG_SET_WHEEL_VELOCITIES: {
        int32_t speeds[3];
        ok = msg_decode_set_wheel_velocities(f, speeds);
        if (ok)
            on_set_wheel_velocities(b, f, speeds);
        break;
    }
    case MSG_STOP:
        ok = f->length == 0;
        if (ok)
            on_stop(b, f);
        break;
    case MSG_HEARTBEAT: {
        uint32_t host_time_ms;
        ok = msg_decode_heartbeat(f, &host_time_ms);
        if (ok)
            reply_status(b);
        break;
    }
    case MSG_SET_GAINS: {
        msg_gains_t g;
        /* v1.1 only: before a v1.1 handshake it is an error, and ignored. */
        ok = b->configured && b->minor >= 1 && msg_decode_gains(f, &g);
        if (ok)
            on_set_gains(b, &g);
        break;
    }
    default: /* unknown, or a board -> host type */
#ifdef DEBUG_HANG_TYPE
        if (f->type == DEBUG_HANG_TYPE)
            b->debug_hang = true;
#endif
        break;
    }
    if (!ok)
        b->decode_errors++;
}

/* --- public ------------------------------------------------------------------------------- */
void board_init(board_t *b, uint32_t boot_id, uint32_t now_us, board_tx_t tx,
                board_tx_room_t tx_room, void *tx_ctx)
{
    memset(b, 0, sizeof *b);
    b->boot_id = boot_id;
    b->tx = tx;
    b->tx_room = tx_room;
    b->tx_ctx = tx_ctx;
    frame_parser_init(&b->parser);
    b->now_us = now_us;
    b->watchdog_ms = DEFAULT_WATCHDOG_MS;
    b->report_period_ms = DEFAULT_REPORT_PERIOD_MS;
    b->faults = FAULT_NOT_CONFIGURED;
    b->faults_sent = 0;
    b->next_report_us = now_us;
    b->next_status_us = now_us;
    b->last_command_us = now_us;
    b->gains_wire.kff_e4 = DEFAULT_KFF_E4;
    b->gains_wire.kp_e4 = DEFAULT_KP_E4;
    b->gains_wire.ki_e4 = DEFAULT_KI_E4;
    b->gains = vl_gains_from_wire(DEFAULT_KFF_E4, DEFAULT_KP_E4, DEFAULT_KI_E4);
    b->tx_capacity = tx_room(tx_ctx); /* the queue is empty now */
    b->duty_scale = 1.0f; /* no supply reading yet: the duty as the loop computes it */
}

void board_estop_input(board_t *b, bool tripped, bool loop_open)
{
    b->estop_open = loop_open;
    board_set_fault(b, FAULT_ESTOP_OPEN, loop_open);
    if (tripped || loop_open)
        fault_stop(b, FAULT_ESTOP);
}

void board_driver_fault_input(board_t *b, bool fault)
{
    if (fault) {
        b->driver_ok_ticks = 0;
        fault_stop(b, FAULT_DRIVER);
    } else if (b->faults & FAULT_DRIVER) {
        if (++b->driver_ok_ticks >= DRIVER_RECOVER_TICKS)
            board_set_fault(b, FAULT_DRIVER, false);
    }
}

void board_supply_input(board_t *b, uint16_t supply_mv)
{
    uint32_t q4 = (uint32_t)supply_mv << 4;
    if (b->supply_readings == 0)
        b->supply_mv_q4 = q4;
    else if (q4 >= b->supply_mv_q4)
        b->supply_mv_q4 += (q4 - b->supply_mv_q4) >> 3;
    else
        b->supply_mv_q4 -= (b->supply_mv_q4 - q4) >> 3;
    if (b->supply_readings < SUPPLY_SETTLE_TICKS) {
        b->supply_readings++;
        return;
    }
    uint16_t mv = (uint16_t)(b->supply_mv_q4 >> 4);
    b->supply_mv = mv;
    /* The scale again once the supply moved by a count (19.5 mV): a float division (~30 us on
     * the AVR) only when it matters. */
    uint16_t moved = mv > b->scale_mv ? (uint16_t)(mv - b->scale_mv) : (uint16_t)(b->scale_mv - mv);
    if (moved >= 16u && mv > 0u) {
        /* Within half a count (10 mV) of the nominal the reading cannot tell them apart: the
         * duty is left as the loop computed it (a twin at exactly 12 V then equals the
         * reference model's board, whose duty is unscaled). */
        uint16_t off = mv > SUPPLY_NOMINAL_MV ? (uint16_t)(mv - SUPPLY_NOMINAL_MV)
                                              : (uint16_t)(SUPPLY_NOMINAL_MV - mv);
        float scale = off <= 10u ? 1.0f : (float)SUPPLY_NOMINAL_MV / (float)mv;
        if (scale < SUPPLY_SCALE_MIN)
            scale = SUPPLY_SCALE_MIN;
        if (scale > SUPPLY_SCALE_MAX)
            scale = SUPPLY_SCALE_MAX;
        b->duty_scale = scale;
        b->scale_mv = mv;
    }
    /* UNDERVOLTAGE with a hysteresis and 0.1 s on both edges: the supply sags under a start. */
    bool low = (b->faults & FAULT_UNDERVOLTAGE) != 0;
    bool other_side = low ? mv >= (uint16_t)(UNDERVOLTAGE_MV + UNDERVOLTAGE_HYSTERESIS_MV)
                          : mv < (uint16_t)UNDERVOLTAGE_MV;
    if (!other_side) {
        b->undervoltage_ticks = 0;
    } else if (++b->undervoltage_ticks >= UNDERVOLTAGE_TICKS) {
        b->undervoltage_ticks = 0;
        if (low)
            board_set_fault(b, FAULT_UNDERVOLTAGE, false);
        else
            fault_stop(b, FAULT_UNDERVOLTAGE);
    }
}

void board_rx_lost(board_t *b, uint8_t runs)
{
    b->lost_errors += runs;
}

void board_rx_byte(board_t *b, uint8_t byte, uint32_t arrival_us)
{
    /* The parser measures the inter-byte timeout between arrivals; what the frame causes is
     * stamped no earlier than the board's latest time, so board time never runs backwards. */
    if (due(arrival_us, b->now_us))
        b->now_us = arrival_us;
    frame_parser_feed(&b->parser, byte, arrival_us, on_frame, b);
}

uint8_t board_rx_bytes(board_t *b, const uint8_t *bytes, const uint32_t *arrival_us, uint8_t n)
{
    uint8_t i = 0;
    while (i < n && board_rx_ready(b)) {
        /* The fast path leaves now_us behind: it is only read by what a frame or a poll causes,
         * and the next board_rx_byte (arrivals only grow) or poll brings it up to date. */
        if (!frame_parser_feed_fast(&b->parser, bytes[i], arrival_us[i]))
            board_rx_byte(b, bytes[i], arrival_us[i]);
        i++;
    }
    return i;
}

void board_poll(board_t *b, uint32_t now_us, const uint32_t counts[3])
{
    b->now_us = now_us;
    flush_replies(b);
    frame_parser_expire(&b->parser, now_us, on_frame, b);

    /* Command watchdog: only a velocity command keeps non-zero targets alive. */
    if (any_target(b) &&
        (uint32_t)(now_us - b->last_command_us) > (uint32_t)b->watchdog_ms * US_PER_MS) {
        stop_targets(b);
        b->motors_enabled = false;
        board_set_fault(b, FAULT_WATCHDOG, true);
        send_status(b);
    }

    if (due(now_us, b->next_report_us)) {
        if (background_may_send(b, REPORT_FRAME_SIZE)) {
            msg_encoder_report_t r;
            r.boot_id = b->boot_id;
            r.board_time_us = now_us;
            for (uint8_t i = 0; i < 3; i++)
                r.counts[i] = COUNTER_BITS == 16 ? (counts[i] & 0xFFFFu) : counts[i];
            uint8_t payload[ENCODER_REPORT_SIZE];
            msg_encode_encoder_report(payload, &r);
            if (send(b, MSG_ENCODER_REPORT, payload, ENCODER_REPORT_SIZE))
                b->diag.reports_sent++;
            else
                b->diag.reports_dropped++;
        } else {
            b->diag.reports_dropped++;
        }
        uint32_t period_us = (uint32_t)b->report_period_ms * US_PER_MS;
        b->next_report_us += period_us;
        if (due(now_us, b->next_report_us)) { /* more than a period late: restart the grid */
            b->diag.reports_dropped++;
            b->next_report_us = now_us + period_us;
        }
    }

    if (b->imu_part && due(now_us, b->next_imu_us)) {
        uint8_t imu_payload[IMU_REPORT_SIZE];
        uint8_t imu_length = board_imu_report_due(b, imu_payload);
        if (imu_length && background_may_send(b, (uint16_t)(imu_length + FRAME_OVERHEAD)) &&
            send(b, MSG_IMU_REPORT, imu_payload, imu_length))
            b->imu_flags = 0u; /* carried once */
    }

    b->rx_errors_polled = board_rx_errors(b);
    if (b->rx_errors_polled > b->errors_reported)
        board_set_fault(b, FAULT_RX_ERRORS, true);
    /* A fault change sends STATUS at once, except RX_ERRORS alone (it rides on the next one:
     * line noise must not multiply the board's own traffic). */
    uint16_t changed = (uint16_t)((b->faults ^ b->faults_sent) & ~FAULT_RX_ERRORS);
    if (b->status_pending || changed || due(now_us, b->next_status_us))
        send_status(b);
}
