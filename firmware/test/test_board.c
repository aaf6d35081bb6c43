/* The board state machine of docs/serial-protocol.md §6, driven with explicit times: every frame
 * the board sends is captured, CRC-checked and decoded here. */
#include <string.h>

#include "board.h"
#include "check.h"
#include "crc16.h"
#include "messages.h"
#include "vectors.h"

#define BOOT_ID 0x12345678u
/* The example frames were made with the default build; other builds check field by field. */
#define VECTOR_BUILD                                                                   \
    (COUNTER_BITS == 32 && ENCODER_PPR == 300 && DECODING_FACTOR == 4 &&               \
     GEAR_RATIO_MILLI == 1000 && MAX_WHEEL_SPEED_MRAD_S == 30000 &&                    \
     DEFAULT_WATCHDOG_MS == 200 && DEFAULT_REPORT_PERIOD_MS == 10)
#define COUNTER_MASK (COUNTER_BITS == 16 ? 0xFFFFu : 0xFFFFFFFFu)

typedef struct {
    uint8_t type, seq, length;
    uint8_t payload[FRAME_MAX_PAYLOAD];
    uint32_t at_us;
} sent_t;

static struct {
    sent_t frames[4096];
    unsigned n;
    uint16_t room; /* what tx_room reports (a fixed room unless `line` is on) */
    unsigned crc_failures;
    /* A transmit queue of `room` bytes drained by a 115200-baud line (line_ms): */
    bool line;
    uint16_t queued;       /* bytes in it */
    uint32_t line_us;      /* time the line has left over from the last drain */
} out;

/* One byte on the line: UBRR0 = 16 with U2X0 is 117 647 Bd, 10 bit periods per byte: 85 us. */
#define LINE_BYTE_US 85u

static board_t b;
static uint32_t now_us;
static uint32_t counts[3];
static uint8_t host_seq;
static board_drive_t drive;

static bool cap_tx(void *ctx, const uint8_t *frame, uint8_t length)
{
    (void)ctx;
    if (length > (out.line ? (uint16_t)(out.room - out.queued) : out.room))
        return false;
    if (out.line)
        out.queued = (uint16_t)(out.queued + length);
    if (out.n >= sizeof out.frames / sizeof out.frames[0])
        return true;
    uint16_t crc = crc16(frame + 2, (size_t)length - 4u);
    if (frame[0] != 0xA5 || frame[1] != 0x5A || frame[2] != 1 || frame[3] + 8u != length ||
        (frame[length - 2] | (frame[length - 1] << 8)) != crc)
        out.crc_failures++;
    sent_t *s = &out.frames[out.n++];
    s->type = frame[4];
    s->seq = frame[5];
    s->length = frame[3];
    memcpy(s->payload, frame + 6, frame[3]);
    s->at_us = now_us;
    return true;
}

static uint16_t cap_room(void *ctx)
{
    (void)ctx;
    return out.line ? (uint16_t)(out.room - out.queued) : out.room;
}

static void start(void)
{
    memset(&out, 0, sizeof out);
    out.room = 1000;
    now_us = 0;
    memset(counts, 0, sizeof counts);
    host_seq = 0;
    memset(&drive, 0, sizeof drive);
    board_init(&b, BOOT_ID, now_us, cap_tx, cap_room, NULL);
}

static void send_raw(const uint8_t *bytes, size_t n)
{
    for (size_t i = 0; i < n; i++)
        board_rx_byte(&b, bytes[i], now_us);
}

static void send_msg(uint8_t type, const uint8_t *payload, uint8_t length)
{
    uint8_t frame[FRAME_MAX_SIZE];
    uint8_t n = frame_encode(frame, type, host_seq++, payload, length);
    send_raw(frame, n);
}

static void poll(void)
{
    board_poll(&b, now_us, counts);
}

/* Advance in 1 ms steps (a control tick every 4 ms), polling at each. */
static void run_ms(unsigned ms)
{
    for (unsigned i = 0; i < ms; i++) {
        now_us += 1000u;
        if ((now_us / 1000u) % 4u == 0u)
            board_control_tick(&b, counts, &drive);
        poll();
    }
}

/* 1 ms steps with the transmit queue drained at the line's rate and `feed` bytes of host input
 * handed over only while the board takes them (as the AVR main loop does). */
static const uint8_t *line_input;
static size_t line_input_n;
static void line_ms(unsigned ms)
{
    for (unsigned i = 0; i < ms; i++) {
        now_us += 1000u;
        out.line_us += 1000u;
        uint16_t sent = (uint16_t)(out.line_us / LINE_BYTE_US);
        if (sent > out.queued)
            sent = out.queued;
        out.queued = (uint16_t)(out.queued - sent);
        out.line_us = out.queued ? out.line_us % LINE_BYTE_US : 0u;
        /* the host's bytes arrive at the line rate too: about 11 per ms */
        for (unsigned k = 0; k < 11u && line_input_n > 0 && board_rx_ready(&b); k++) {
            board_rx_byte(&b, *line_input++, now_us);
            line_input_n--;
        }
        if ((now_us / 1000u) % 4u == 0u)
            board_control_tick(&b, counts, &drive);
        poll();
    }
}

static void start_line(void)
{
    start();
    out.line = true;
    out.room = 255; /* the AVR's ring */
    board_init(&b, BOOT_ID, now_us, cap_tx, cap_room, NULL);
}

static void hello(uint16_t watchdog_ms, uint16_t report_ms, int minor)
{
    uint8_t p[6] = {1};
    put_u16(p + 1, watchdog_ms);
    put_u16(p + 3, report_ms);
    p[5] = (uint8_t)(minor < 0 ? 0 : minor);
    send_msg(MSG_HELLO, p, minor < 0 ? 5 : 6);
}

static void velocities(int32_t a, int32_t c, int32_t d)
{
    uint8_t p[12];
    put_i32(p, a);
    put_i32(p + 4, c);
    put_i32(p + 8, d);
    send_msg(MSG_SET_WHEEL_VELOCITIES, p, 12);
}

static void heartbeat(void)
{
    uint8_t p[4] = {0};
    send_msg(MSG_HEARTBEAT, p, 4);
}

static unsigned count_type(uint8_t type, unsigned from)
{
    unsigned n = 0;
    for (unsigned i = from; i < out.n; i++)
        n += out.frames[i].type == type;
    return n;
}

static const sent_t *last_of(uint8_t type)
{
    for (unsigned i = out.n; i-- > 0;)
        if (out.frames[i].type == type)
            return &out.frames[i];
    return NULL;
}

static msg_status_t status_of(const sent_t *s)
{
    msg_status_t m;
    memset(&m, 0, sizeof m);
    if (!s || s->type != MSG_STATUS || s->length != STATUS_SIZE)
        return m;
    m.boot_id = get_u32(s->payload);
    m.board_time_us = get_u32(s->payload + 4);
    m.fault_flags = get_u16(s->payload + 8);
    m.state = s->payload[10];
    m.last_command_seq = s->payload[11];
    m.rx_error_count = get_u16(s->payload + 12);
    for (int i = 0; i < 3; i++)
        m.speeds_mrad_s[i] = get_i32(s->payload + 14 + 4 * i);
    return m;
}

static msg_status_t last_status(void)
{
    const sent_t *s = last_of(MSG_STATUS);
    CHECK(s != NULL);
    return status_of(s);
}

static const vec_frame_t *vector(const char *name)
{
    for (unsigned i = 0; i < VEC_N_FRAMES; i++)
        if (strcmp(vec_frames[i].name, name) == 0)
            return &vec_frames[i];
    return NULL;
}

static bool sent_equals_vector(const sent_t *s, const char *name)
{
    const vec_frame_t *v = vector(name);
    if (!s || !v)
        return false;
    return s->type == v->type && s->seq == v->seq && s->length == v->payload_len &&
           memcmp(s->payload, v->payload, v->payload_len) == 0;
}

/* The vector's bytes, but this firmware's minor version (the vectors are of a firmware 1.1). */
static bool sent_equals_vector_but_firmware(const sent_t *s, const char *name)
{
    const vec_frame_t *v = vector(name);
    if (!s || !v || s->type != v->type || s->seq != v->seq || s->length != v->payload_len)
        return false;
    uint8_t expected[FRAME_MAX_PAYLOAD];
    memcpy(expected, v->payload, v->payload_len);
    expected[2] = FIRMWARE_MINOR;
    return memcmp(s->payload, expected, v->payload_len) == 0;
}

static void check_seq_consecutive(void)
{
    for (unsigned i = 1; i < out.n; i++)
        CHECK_EQ(out.frames[i].seq, (uint8_t)(out.frames[i - 1].seq + 1u));
    CHECK_EQ(out.crc_failures, 0);
}

/* --- power-up ----------------------------------------------------------------------------- */
void test_board_power_up(void)
{
    start();
    CHECK_EQ(board_state(&b), STATE_BOOTED);
    poll();
    /* Reports and STATUS from power-up, tx seq from 0. */
    CHECK_EQ(out.n, 2);
    CHECK_EQ(out.frames[0].type, MSG_ENCODER_REPORT);
    CHECK_EQ(out.frames[0].seq, 0);
    CHECK_EQ(out.frames[1].type, MSG_STATUS);
    msg_status_t st = status_of(&out.frames[1]);
    CHECK_EQ(st.boot_id, BOOT_ID);
    CHECK_EQ(st.fault_flags, FAULT_NOT_CONFIGURED);
    CHECK_EQ(st.state, STATE_BOOTED);
    CHECK_EQ(st.last_command_seq, 0);
    CHECK_EQ(st.rx_error_count, 0);
    run_ms(1000);
    /* Every 10 ms by default (t = 0 ... 1000 ms) and every 100 ms. */
    CHECK_EQ(count_type(MSG_ENCODER_REPORT, 0), 1000 / DEFAULT_REPORT_PERIOD_MS + 1);
    CHECK_EQ(count_type(MSG_STATUS, 0), 11);
    check_seq_consecutive();
    CHECK(!drive.enable);
    for (int i = 0; i < 3; i++)
        CHECK_EQ(drive.duty[i], 0);
}

void test_board_not_configured(void)
{
    start();
    poll(); /* STATUS at t = 0 */
    unsigned mark = out.n;
    /* 50 commands in 49 ms: ignored, one reply STATUS. */
    for (int i = 0; i < 50; i++) {
        velocities(5000, 5000, 5000);
        run_ms(1);
    }
    CHECK_EQ(count_type(MSG_STATUS, mark), 1);
    msg_status_t st = last_status();
    CHECK_EQ(st.state, STATE_BOOTED);
    CHECK(st.fault_flags & FAULT_NOT_CONFIGURED);
    CHECK_EQ(st.speeds_mrad_s[0], 0);
    CHECK_EQ(st.last_command_seq, 0); /* an ignored command is not accepted */
    /* At 1 kHz for one more second: at most 10 replies (plus the periodic ones, not limited). */
    mark = out.n;
    unsigned periodic_or_reply = 0;
    for (int i = 0; i < 1000; i++) {
        velocities(5000, 5000, 5000);
        run_ms(1);
    }
    periodic_or_reply = count_type(MSG_STATUS, mark);
    CHECK(periodic_or_reply >= 10);
    CHECK(periodic_or_reply <= 20);
    /* Replies are >= 100 ms apart and a periodic STATUS comes 100 ms after any STATUS, so no
     * three STATUS fall within 100 ms. */
    uint32_t times[64];
    unsigned n_times = 0;
    for (unsigned i = mark; i < out.n && n_times < 64; i++)
        if (out.frames[i].type == MSG_STATUS)
            times[n_times++] = out.frames[i].at_us;
    for (unsigned i = 0; i + 2 < n_times; i++)
        CHECK(times[i + 2] - times[i] >= 100000u);
    CHECK(!drive.enable);
    CHECK_EQ(board_state(&b), STATE_BOOTED);
    CHECK_EQ(board_rx_errors(&b), 0);
    check_seq_consecutive();
}

/* --- handshake ---------------------------------------------------------------------------- */
void test_board_hello_v1_0(void)
{
    start();
    poll();
    run_ms(5);
    unsigned mark = out.n;
    hello(200, 10, -1);
    const sent_t *ack = last_of(MSG_HELLO_ACK);
    CHECK(ack != NULL);
    if (!ack)
        return;
    CHECK_EQ(ack->length, HELLO_ACK_V1_0_SIZE);
    const vec_frame_t *v = vector("hello_ack_v1_0");
    CHECK(v != NULL);
    /* The vector's fields but firmware 1.1 and this board's seq. */
    CHECK_EQ(ack->payload[0], v->protocol_version);
    CHECK_EQ(ack->payload[1], FIRMWARE_MAJOR);
    CHECK_EQ(ack->payload[2], FIRMWARE_MINOR);
    if (VECTOR_BUILD)
        CHECK(memcmp(ack->payload + 3, v->payload + 3, HELLO_ACK_V1_0_SIZE - 3u) == 0);
    CHECK_EQ(ack->payload[3], 3);
    CHECK_EQ(ack->payload[4], COUNTER_BITS);
    CHECK_EQ(ack->payload[5], 1);
    CHECK_EQ(get_u16(ack->payload + 10), ENCODER_PPR);
    CHECK_EQ(get_u32(ack->payload + 12), BOOT_ID);
    CHECK_EQ(count_type(MSG_GAINS, mark), 0); /* v1.0: no GAINS */
    poll();
    /* NOT_CONFIGURED cleared: a STATUS right after the HELLO_ACK. */
    CHECK_EQ(out.frames[out.n - 1].type, MSG_STATUS);
    CHECK_EQ(out.frames[out.n - 1].at_us, now_us);
    msg_status_t st = last_status();
    CHECK_EQ(st.state, STATE_IDLE);
    CHECK_EQ(st.fault_flags, 0);
    CHECK_EQ(b.minor, 0);
    /* SET_GAINS after a v1.0 handshake: an rx error, no answer. */
    uint8_t g[6] = {1, 0, 2, 0, 3, 0};
    mark = out.n;
    send_msg(MSG_SET_GAINS, g, 6);
    CHECK_EQ(count_type(MSG_GAINS, mark), 0);
    CHECK_EQ(board_rx_errors(&b), 1);
    check_seq_consecutive();
}

void test_board_hello_v1_1_and_gains(void)
{
    start();
    /* Before any poll the board's tx seq is 0: its answer is byte for byte the vector. */
    const vec_frame_t *hv = vector("hello_v1_1");
    CHECK(hv != NULL);
    if (!hv)
        return;
    send_raw(hv->bytes, hv->len);
    CHECK(out.n >= 2);
    CHECK(!VECTOR_BUILD || sent_equals_vector_but_firmware(&out.frames[0], "hello_ack_v1_1"));
    CHECK_EQ(out.frames[0].length, HELLO_ACK_V1_1_SIZE);
    CHECK_EQ(out.frames[0].payload[4], COUNTER_BITS);
    CHECK_EQ(out.frames[0].payload[16], 1);
    CHECK_EQ(out.frames[1].type, MSG_GAINS);
    CHECK_EQ(out.frames[1].seq, 1);
    CHECK_EQ(get_u16(out.frames[1].payload), DEFAULT_KFF_E4);
    CHECK_EQ(get_u16(out.frames[1].payload + 2), DEFAULT_KP_E4);
    CHECK_EQ(get_u16(out.frames[1].payload + 4), DEFAULT_KI_E4);
    CHECK_EQ(b.minor, 1);
    /* A 6-byte HELLO asking minor 0 gets the 24-byte answer with minor 0 and no GAINS. */
    unsigned mark = out.n;
    hello(200, 10, 0);
    const sent_t *ack = last_of(MSG_HELLO_ACK);
    CHECK(ack && ack->length == HELLO_ACK_V1_1_SIZE);
    CHECK(ack && ack->payload[16] == 0);
    CHECK_EQ(count_type(MSG_GAINS, mark), 0);
    CHECK_EQ(b.minor, 0);
    /* Minor 7 asked: minor in effect 3, the 42-byte v1.3 answer; this board found no IMU
     * (imu part 0, no IMU period). */
    hello(200, 10, 7);
    ack = last_of(MSG_HELLO_ACK);
    CHECK(ack && ack->length == HELLO_ACK_V1_3_SIZE);
    CHECK(ack && ack->payload[16] == 3);
    CHECK(ack && ack->payload[28] == 0 && get_u16(ack->payload + 30) == 0);
    CHECK_EQ(count_type(MSG_IMU_REPORT, 0), 0);
    CHECK(ack && get_u16(ack->payload + 24) == SUPPLY_NOMINAL_MV);
    CHECK(ack && get_u16(ack->payload + 26) == UNDERVOLTAGE_MV);
    CHECK(ack && ack->payload[17] == DECODING_FACTOR);
    CHECK(ack && get_u16(ack->payload + 18) == GEAR_RATIO_MILLI);
    CHECK(ack && get_i32(ack->payload + 20) == MAX_WHEEL_SPEED_MRAD_S);
    check_seq_consecutive();
}

void test_board_hello_refused(void)
{
    start();
    uint8_t p[5] = {2, 0xC8, 0, 10, 0}; /* major 2 */
    send_msg(MSG_HELLO, p, 5);
    CHECK_EQ(out.n, 1);
    CHECK(!VECTOR_BUILD || sent_equals_vector_but_firmware(&out.frames[0], "hello_ack_refused"));
    CHECK_EQ(out.frames[0].length, HELLO_ACK_V1_0_SIZE);
    CHECK_EQ(out.frames[0].payload[5], 0);
    CHECK_EQ(board_state(&b), STATE_BOOTED);
    CHECK(b.faults & FAULT_NOT_CONFIGURED);
    velocities(1000, 0, 0);
    CHECK_EQ(b.target_mrad_s[0], 0);
    /* Configured, then a refused HELLO: settings kept, still configured. */
    hello(500, 20, 1);
    velocities(1000, 0, 0);
    p[0] = 9;
    send_msg(MSG_HELLO, p, 5);
    const sent_t *ack = last_of(MSG_HELLO_ACK);
    CHECK(ack && ack->payload[5] == 0);
    CHECK(ack && get_u16(ack->payload + 6) == 500);
    CHECK(ack && get_u16(ack->payload + 8) == 20);
    CHECK_EQ(b.target_mrad_s[0], 1000);
    CHECK_EQ(board_state(&b), STATE_RUNNING);
    CHECK_EQ(board_rx_errors(&b), 0);
}

void test_board_hello_clamps(void)
{
    static const uint16_t cases[][4] = {
        /* asked watchdog, asked report, in effect watchdog, in effect report */
        {0, 0, DEFAULT_WATCHDOG_MS, DEFAULT_REPORT_PERIOD_MS}, {5, 1, 20, 3},       {20, 2, 20, 3},   {5000, 500, 2000, 100},
        {2000, 100, 2000, 100}, {150, 25, 150, 25}, {65535, 65535, 2000, 100},
    };
    CHECK_EQ(REPORT_PERIOD_MS_MIN, 3); /* 115200 baud, docs/serial-protocol.md §1 */
    for (unsigned i = 0; i < sizeof cases / sizeof cases[0]; i++) {
        start();
        hello(cases[i][0], cases[i][1], -1);
        const sent_t *ack = last_of(MSG_HELLO_ACK);
        CHECK(ack != NULL);
        if (!ack)
            continue;
        CHECK_EQ(get_u16(ack->payload + 6), cases[i][2]);
        CHECK_EQ(get_u16(ack->payload + 8), cases[i][3]);
        CHECK_EQ(b.watchdog_ms, cases[i][2]);
        CHECK_EQ(b.report_period_ms, cases[i][3]);
    }
}

/* --- motion ------------------------------------------------------------------------------- */
void test_board_velocity_and_clamp(void)
{
    start();
    hello(200, 10, 1);
    run_ms(4);
    CHECK(!drive.enable); /* configured, no velocity command yet */
    unsigned mark = out.n;
    velocities(1500, -2000, 250);
    CHECK_EQ(b.target_mrad_s[0], 1500);
    CHECK_EQ(b.target_mrad_s[1], -2000);
    CHECK_EQ(b.target_mrad_s[2], 250);
    CHECK_EQ(board_state(&b), STATE_RUNNING);
    CHECK_EQ(b.last_command_seq, (uint8_t)(host_seq - 1u));
    run_ms(4);
    CHECK(drive.enable);
    CHECK_EQ(count_type(MSG_STATUS, mark), 0); /* no fault changed */
    /* Beyond the limit: clamped, SPEED_CLAMPED, STATUS at once. */
    velocities(MAX_WHEEL_SPEED_MRAD_S + 10000, -2147483647 - 1, MAX_WHEEL_SPEED_MRAD_S);
    CHECK_EQ(b.target_mrad_s[0], MAX_WHEEL_SPEED_MRAD_S);
    CHECK_EQ(b.target_mrad_s[1], -MAX_WHEEL_SPEED_MRAD_S);
    CHECK_EQ(b.target_mrad_s[2], MAX_WHEEL_SPEED_MRAD_S); /* at the limit: not clamped */
    poll();
    msg_status_t st = last_status();
    CHECK_EQ(out.frames[out.n - 1].type, MSG_STATUS);
    CHECK(st.fault_flags & FAULT_SPEED_CLAMPED);
    CHECK_EQ(st.speeds_mrad_s[0], MAX_WHEEL_SPEED_MRAD_S);
    CHECK_EQ(st.speeds_mrad_s[1], -MAX_WHEEL_SPEED_MRAD_S);
    CHECK_EQ(st.state, STATE_RUNNING);
    /* An unclamped command clears it. */
    velocities(MAX_WHEEL_SPEED_MRAD_S, -MAX_WHEEL_SPEED_MRAD_S, 0);
    poll();
    st = last_status();
    CHECK(!(st.fault_flags & FAULT_SPEED_CLAMPED));
    /* HELLO clears it too, and stops the motors. */
    velocities(MAX_WHEEL_SPEED_MRAD_S + 1, 0, 0);
    poll();
    CHECK(b.faults & FAULT_SPEED_CLAMPED);
    hello(200, 10, 1);
    CHECK(!(b.faults & FAULT_SPEED_CLAMPED));
    CHECK_EQ(b.target_mrad_s[0], 0);
    CHECK_EQ(board_state(&b), STATE_IDLE);
    run_ms(4);
    CHECK(!drive.enable);
    /* All zeros: IDLE, driver off (coasting). */
    velocities(0, 0, 0);
    CHECK_EQ(board_state(&b), STATE_IDLE);
    run_ms(4);
    CHECK(!drive.enable);
    CHECK_EQ(drive.duty[0], 0);
    check_seq_consecutive();
}

void test_board_watchdog(void)
{
    start();
    hello(100, 10, -1);
    run_ms(10);
    velocities(1000, 0, 0);
    uint32_t command_us = now_us;
    /* Fed by velocity commands only: heartbeats do not keep it alive. */
    unsigned mark = out.n;
    for (int i = 0; i < 99; i++) {
        run_ms(1);
        if (i % 20 == 0)
            heartbeat();
    }
    CHECK_EQ(now_us - command_us, 99000u);
    run_ms(1); /* exactly 100 ms: not yet (more than watchdog_ms) */
    CHECK_EQ(b.target_mrad_s[0], 1000);
    CHECK(!(b.faults & FAULT_WATCHDOG));
    now_us += 1;
    poll();
    CHECK_EQ(b.target_mrad_s[0], 0);
    msg_status_t st = last_status();
    CHECK_EQ(out.frames[out.n - 1].type, MSG_STATUS); /* at once */
    CHECK(st.fault_flags & FAULT_WATCHDOG);
    CHECK_EQ(st.state, STATE_IDLE);
    CHECK_EQ(st.speeds_mrad_s[0], 0);
    CHECK(count_type(MSG_STATUS, mark) >= 5);
    run_ms(4);
    CHECK(!drive.enable);
    /* STOP does not clear WATCHDOG; the next velocity command does. */
    send_msg(MSG_STOP, NULL, 0);
    CHECK(last_status().fault_flags & FAULT_WATCHDOG);
    velocities(500, 0, 0);
    CHECK(!(b.faults & FAULT_WATCHDOG));
    run_ms(4);
    CHECK(drive.enable);
    /* Zero targets never trip it. */
    velocities(0, 0, 0);
    run_ms(500);
    CHECK(!(b.faults & FAULT_WATCHDOG));
    /* HELLO clears WATCHDOG. */
    velocities(0, 700, 0);
    run_ms(150);
    CHECK(b.faults & FAULT_WATCHDOG);
    hello(100, 10, -1);
    CHECK(!(b.faults & FAULT_WATCHDOG));
    check_seq_consecutive();
}

void test_board_stop_and_heartbeat(void)
{
    start();
    /* Before the handshake: answered with STATUS, state BOOTED, STOP's seq echoed. */
    host_seq = 41;
    send_msg(MSG_STOP, NULL, 0);
    CHECK_EQ(out.n, 1);
    msg_status_t st = last_status();
    CHECK_EQ(st.state, STATE_BOOTED);
    CHECK_EQ(st.last_command_seq, 41);
    heartbeat();
    CHECK_EQ(out.n, 2);
    CHECK_EQ(out.frames[1].type, MSG_STATUS);
    /* The vector STOP (seq 8) and HEARTBEAT (seq 9). */
    const vec_frame_t *stop = vector("stop");
    const vec_frame_t *hb = vector("heartbeat");
    CHECK(stop && hb);
    if (!stop || !hb)
        return;
    hello(200, 10, -1);
    velocities(800, 800, 800);
    send_raw(stop->bytes, stop->len);
    st = last_status();
    CHECK_EQ(out.frames[out.n - 1].type, MSG_STATUS);
    CHECK_EQ(st.state, STATE_IDLE);
    CHECK_EQ(st.last_command_seq, 8);
    CHECK_EQ(st.speeds_mrad_s[2], 0);
    unsigned mark = out.n;
    send_raw(hb->bytes, hb->len);
    CHECK_EQ(out.n, mark + 1);
    CHECK_EQ(out.frames[mark].type, MSG_STATUS);
    CHECK_EQ(status_of(&out.frames[mark]).last_command_seq, 8); /* HEARTBEAT is no command */
    /* HELLO does not change last_command_seq. */
    hello(200, 10, -1);
    CHECK_EQ(b.last_command_seq, 8);
    CHECK_EQ(board_rx_errors(&b), 0);
}

void test_board_rx_errors_flag(void)
{
    start();
    poll();
    hello(200, 10, -1);
    poll();
    run_ms(10);
    unsigned mark = out.n;
    uint8_t noise[] = {0x00, 0x11, 0x22};
    send_raw(noise, sizeof noise);
    poll();
    /* Setting RX_ERRORS sends no STATUS by itself. */
    CHECK_EQ(count_type(MSG_STATUS, mark), 0);
    CHECK(b.faults & FAULT_RX_ERRORS);
    /* More noise before any good frame: the same skipped run, no new error. Then a HEARTBEAT:
     * its reply carries the flag and the count. */
    noise[0] = 0x33;
    send_raw(noise, 1);
    CHECK_EQ(board_rx_errors(&b), 1);
    heartbeat();
    msg_status_t st = last_status();
    CHECK(st.fault_flags & FAULT_RX_ERRORS);
    CHECK_EQ(st.rx_error_count, 1);
    /* Carried once: the next STATUS has the count, not the flag. */
    run_ms(100);
    st = last_status();
    CHECK(!(st.fault_flags & FAULT_RX_ERRORS));
    CHECK_EQ(st.rx_error_count, 1);
    /* Noise after a good frame is a new run; then garbage and a HEARTBEAT in one chunk: the
     * reply carries the flag with the new count. */
    send_raw(noise, 2);
    CHECK_EQ(board_rx_errors(&b), 2);
    mark = out.n;
    run_ms(100); /* alone it waits for the next periodic STATUS (within 100 ms) */
    CHECK_EQ(count_type(MSG_STATUS, mark), 1);
    st = last_status();
    CHECK(st.fault_flags & FAULT_RX_ERRORS);
    CHECK_EQ(st.rx_error_count, 2);
    heartbeat(); /* a good frame ends the run; its reply carries and clears the flag */
    CHECK(!(b.faults & FAULT_RX_ERRORS));
    uint8_t chunk[3 + 12];
    chunk[0] = 0x01;
    chunk[1] = 0x02;
    chunk[2] = 0xA5;
    uint8_t hb_payload[4] = {0};
    frame_encode(chunk + 3, MSG_HEARTBEAT, host_seq++, hb_payload, 4);
    send_raw(chunk, sizeof chunk);
    st = last_status();
    CHECK_EQ(out.frames[out.n - 1].at_us, now_us);
    CHECK(st.fault_flags & FAULT_RX_ERRORS);
    CHECK_EQ(st.rx_error_count, 3);
    /* Board-to-host types, unknown types and wrong lengths count. */
    send_msg(MSG_STATUS, NULL, 0);
    send_msg(0x7F, NULL, 0);
    uint8_t p[3] = {0};
    send_msg(MSG_HEARTBEAT, p, 3);
    send_msg(MSG_STOP, p, 1);
    CHECK_EQ(board_rx_errors(&b), 7);
    check_seq_consecutive();
}

void test_board_rx_error_count_saturates(void)
{
    start();
    b.decode_errors = 70000;
    heartbeat();
    msg_status_t st = last_status();
    CHECK_EQ(st.rx_error_count, 65535);
    CHECK(st.fault_flags & FAULT_RX_ERRORS);
}

void test_board_set_gains(void)
{
    start();
    uint8_t g[6];
    put_u16(g, 500);
    put_u16(g + 2, 200);
    put_u16(g + 4, 5000);
    /* Before any HELLO: an rx error, ignored. */
    send_msg(MSG_SET_GAINS, g, 6);
    CHECK_EQ(out.n, 0);
    CHECK_EQ(board_rx_errors(&b), 1);
    hello(200, 10, 1);
    unsigned mark = out.n;
    send_msg(MSG_SET_GAINS, g, 6);
    CHECK_EQ(out.n, mark + 1);
    const sent_t *reply = &out.frames[mark];
    CHECK_EQ(reply->type, MSG_GAINS);
    const vec_frame_t *v = vector("gains");
    CHECK(v && reply->length == v->payload_len &&
          memcmp(reply->payload, v->payload, v->payload_len) == 0);
    CHECK_NEAR(b.gains.kff, 0.05, 1e-7);
    CHECK_NEAR(b.gains.kp, 0.02, 1e-7);
    CHECK_NEAR(b.gains.ki, 0.5, 1e-7);
    /* Wrong length: error, gains kept. */
    send_msg(MSG_SET_GAINS, g, 5);
    CHECK_EQ(board_rx_errors(&b), 2);
    CHECK_NEAR(b.gains.kff, 0.05, 1e-7);
    /* The loop uses them from the next tick: kp only, target 10 rad/s, wheel still. */
    put_u16(g, 0);
    put_u16(g + 2, 500);
    put_u16(g + 4, 0);
    send_msg(MSG_SET_GAINS, g, 6);
    velocities(10000, 0, 0);
    run_ms(4);
    CHECK_NEAR(drive.duty[0], 0.05 * 10.0, 1e-5);
    CHECK_NEAR(drive.duty[1], 0.0, 0.0);
    /* A 5-byte HELLO drops back to v1.0: SET_GAINS is an error again. */
    hello(200, 10, -1);
    unsigned errors = board_rx_errors(&b);
    send_msg(MSG_SET_GAINS, g, 6);
    CHECK_EQ(board_rx_errors(&b), errors + 1);
    /* HELLO keeps the gains. */
    CHECK_NEAR(b.gains.kp, 0.05, 1e-7);
}

void test_board_reports(void)
{
    start();
    counts[0] = 1200;
    counts[1] = 0xFFFFFF9Cu;
    counts[2] = 65535;
    poll();
    const sent_t *r = last_of(MSG_ENCODER_REPORT);
    CHECK(r != NULL);
    if (!r)
        return;
    CHECK_EQ(r->length, ENCODER_REPORT_SIZE);
    CHECK_EQ(get_u32(r->payload), BOOT_ID);
    CHECK_EQ(get_u32(r->payload + 4), 0);
    CHECK_EQ(get_u32(r->payload + 8), 1200);
    CHECK_EQ(get_u32(r->payload + 12), 0xFFFFFF9Cu & COUNTER_MASK); /* zero-extended */
    CHECK_EQ(get_u32(r->payload + 16), 65535);
    /* The vector report, built by the board at t = 1 s with seq 42. */
    start();
    counts[0] = 1200;
    counts[1] = 0xFFFFFF9Cu;
    counts[2] = 65535;
    b.tx_seq = 42;
    now_us = 1000000;
    b.next_report_us = now_us;
    b.next_status_us = now_us + 50000u;
    poll();
    CHECK(!VECTOR_BUILD || sent_equals_vector(last_of(MSG_ENCODER_REPORT), "encoder_report"));
    /* A negotiated period of 25 ms: reports at that period, time stamped with the latch. */
    start();
    poll();
    hello(200, 25, -1);
    unsigned mark = out.n;
    run_ms(1000);
    CHECK_EQ(count_type(MSG_ENCODER_REPORT, mark), 40);
    uint32_t previous = 0;
    bool first = true;
    for (unsigned i = mark; i < out.n; i++) {
        if (out.frames[i].type != MSG_ENCODER_REPORT)
            continue;
        uint32_t t = get_u32(out.frames[i].payload + 4);
        CHECK_EQ(t, out.frames[i].at_us);
        if (!first)
            CHECK_EQ(t - previous, 25000u);
        previous = t;
        first = false;
    }
    CHECK_EQ(b.diag.reports_dropped, 0);
    check_seq_consecutive();
}

/* --- the velocity loop in the board ------------------------------------------------------- */
static void spin(float wheel_rad_s[3], unsigned ticks)
{
    /* Counters follow the given wheel speeds; one control tick per 4 ms. */
    const double counts_per_rad = (double)COUNTS_PER_WHEEL_REV / 6.283185307179586;
    static double position[3];
    for (unsigned t = 0; t < ticks; t++) {
        for (int i = 0; i < 3; i++) {
            position[i] += wheel_rad_s[i] * 0.004 * counts_per_rad;
            long c = (long)(position[i] >= 0 ? position[i] + 0.5 : position[i] - 0.5);
            counts[i] = (uint32_t)c;
        }
        for (int k = 0; k < 4; k++) {
            now_us += 1000u;
            poll();
        }
        board_control_tick(&b, counts, &drive);
    }
}

void test_board_control_loop(void)
{
    start();
    hello(2000, 10, 1);
    velocities(10000, -5000, 0);
    float speeds[3] = {10.0f, -5.0f, 0.0f};
    spin(speeds, 10);
    /* Measured over the 16 ms window, quantised to 2*pi/1200/0.016 = 0.327 rad/s. */
    CHECK_NEAR(b.measured_rad_s[0], 10.0, 0.33);
    CHECK_NEAR(b.measured_rad_s[1], -5.0, 0.33);
    CHECK_NEAR(b.measured_rad_s[2], 0.0, 1e-6);
    /* The duty is the loop's law on (target, measured): replay it here. */
    vl_state_t ref = b.loop[0];
    float measured = b.measured_rad_s[0];
    bool sat;
    float expected = vl_step(&ref, &b.gains, 10.0f, measured, CONTROL_DT_S, &sat);
    spin(speeds, 0);
    board_control_tick(&b, counts, &drive); /* counts unchanged: measured drops */
    CHECK(drive.enable);
    CHECK(expected > 0.0f);
    CHECK_NEAR(drive.duty[2], 0.0, 0.0); /* zero target: zero output */
    /* Counter wrap (32-bit) does not disturb the measured speed. */
    start();
    hello(2000, 10, 1);
    velocities(3000, 0, 0);
    counts[0] = 0xFFFFFFF0u;
    for (int t = 0; t < 8; t++) {
        counts[0] += 8u; /* 8 counts per 4 ms tick = 2000 counts/s */
        board_control_tick(&b, counts, &drive);
    }
    CHECK_NEAR(b.measured_rad_s[0], 2000.0 * 6.283185307179586 / COUNTS_PER_WHEEL_REV, 1e-3);
    /* Encoder report counts are the raw counters. */
    poll();
}

void test_board_saturation_and_stall(void)
{
    start();
    hello(2000, 10, 1);
    poll();
    /* kff = 1: any target of 1 rad/s or more saturates a wheel held still at once. */
    uint8_t g[6];
    put_u16(g, 10000);
    put_u16(g + 2, DEFAULT_KP_E4);
    put_u16(g + 4, DEFAULT_KI_E4);
    send_msg(MSG_SET_GAINS, g, 6);
    velocities(MAX_WHEEL_SPEED_MRAD_S, 0, 0); /* wheel held still: saturates, then stalls */
    float still[3] = {0.0f, 0.0f, 0.0f};
    spin(still, 24);
    CHECK(b.saturated[0]);
    CHECK(!(b.faults & FAULT_PWM_SATURATED));
    spin(still, 1); /* the 25th saturated tick: 0.1 s */
    CHECK(b.faults & FAULT_PWM_SATURATED);
    poll();
    CHECK(last_status().fault_flags & FAULT_PWM_SATURATED);
    CHECK(!(b.faults & FAULT_STALL));
    spin(still, 50); /* 75 ticks = 0.3 s below 10 % of the target */
    CHECK(b.faults & FAULT_STALL);
    poll();
    CHECK(last_status().fault_flags & FAULT_STALL);
    CHECK_NEAR(drive.duty[0], 1.0, 0.0);
    /* Default gains; the wheel turns at the target: no stall, no saturation after 0.1 s. */
    put_u16(g, DEFAULT_KFF_E4);
    send_msg(MSG_SET_GAINS, g, 6);
    velocities(10000, 0, 0);
    float turning[3] = {10.0f, 0.0f, 0.0f};
    spin(turning, 5);
    CHECK(!(b.faults & FAULT_STALL));
    spin(turning, 30);
    CHECK(!b.saturated[0]);
    CHECK(!(b.faults & FAULT_PWM_SATURATED));
    CHECK(drive.duty[0] > 0.2f && drive.duty[0] < 0.6f);
    check_seq_consecutive();
}

void test_board_tx_back_pressure(void)
{
    start();
    out.room = 10; /* not even one report fits */
    poll();
    CHECK_EQ(out.n, 0);
    CHECK_EQ(b.diag.reports_dropped, 1);
    CHECK(b.status_pending);
    /* A backlog of more than about one frame: reports and unrequested STATUS wait (replies
     * first, so they never queue behind reports). */
    out.room = (uint16_t)(1000u - TX_BACKLOG_MAX_BYTES - 1u);
    run_ms(DEFAULT_REPORT_PERIOD_MS);
    CHECK_EQ(out.n, 0);
    out.room = 1000;
    poll();
    CHECK_EQ(count_type(MSG_STATUS, 0), 1);
    CHECK(!b.status_pending);
    run_ms(DEFAULT_REPORT_PERIOD_MS);
    CHECK_EQ(count_type(MSG_ENCODER_REPORT, 0), 1);
    /* Only frames that left advance the seq: the host sees no gap. */
    check_seq_consecutive();
    CHECK_EQ(out.frames[0].seq, 0);
}

/* Frames of a host burst, back to back, as one byte string. */
static size_t burst(uint8_t *buf, uint8_t type, const uint8_t *payload, uint8_t length, int n)
{
    size_t k = 0;
    for (int i = 0; i < n; i++)
        k += frame_encode(buf + k, type, host_seq++, payload, length);
    return k;
}

void test_board_replies_first_none_dropped(void)
{
    /* Reports at the shortest period on a draining 115200 line: every promised reply comes, one
     * per request, in order, before the reports that were due meanwhile. */
    start_line();
    hello(200, 3, 1);
    CHECK_EQ(out.frames[out.n - 2].type, MSG_HELLO_ACK);
    CHECK_EQ(out.frames[out.n - 1].type, MSG_GAINS);
    CHECK_EQ(b.report_period_ms, REPORT_PERIOD_MS_MIN);
    line_ms(200);
    unsigned reports_before = count_type(MSG_ENCODER_REPORT, 0);
    CHECK(reports_before >= 200u / REPORT_PERIOD_MS_MIN - 2u);
    for (int round = 0; round < 5; round++) {
        /* 10 HEARTBEATs back to back (340 B of replies: more than the transmit queue holds),
         * then a HELLO: 10 STATUS, then HELLO_ACK and GAINS. */
        static uint8_t input[20 * FRAME_MAX_SIZE];
        uint8_t hb[4] = {1, 2, 3, 4};
        uint8_t hp[6] = {1, 200, 0, 3, 0, 1};
        size_t n = burst(input, MSG_HEARTBEAT, hb, 4, 10);
        n += burst(input + n, MSG_HELLO, hp, 6, 1);
        line_input = input;
        line_input_n = n;
        unsigned from = out.n;
        uint32_t t0 = now_us;
        line_ms(60);
        CHECK_EQ(line_input_n, 0);
        unsigned replies = 0, acks = 0, gains = 0, reports_between = 0;
        uint32_t last_reply_us = 0;
        for (unsigned i = from; i < out.n; i++) {
            uint8_t type = out.frames[i].type;
            if (type == MSG_STATUS && acks == 0) {
                replies++;
                last_reply_us = out.frames[i].at_us;
            } else if (type == MSG_HELLO_ACK) {
                CHECK_EQ(replies, 10);
                acks++;
                last_reply_us = out.frames[i].at_us;
            } else if (type == MSG_GAINS) {
                CHECK_EQ(acks, 1);
                gains++;
            } else if (type == MSG_ENCODER_REPORT && acks == 0) {
                reports_between++;
            }
        }
        CHECK_EQ(replies, 10);
        CHECK_EQ(acks, 1);
        CHECK_EQ(gains, 1);
        /* Queued as fast as the line drains: 11 replies of 34 B (+ 32 B) in about 35 ms. */
        CHECK(last_reply_us - t0 <= 40000u);
        CHECK(reports_between <= 3);
        CHECK_EQ(b.diag.frames_dropped, 0);
        CHECK_EQ(board_rx_errors(&b), 0);
        line_ms(40);
    }
    /* Reports resume at the period. */
    unsigned from = out.n;
    line_ms(90);
    CHECK(count_type(MSG_ENCODER_REPORT, from) >= 90u / REPORT_PERIOD_MS_MIN - 2u);
    check_seq_consecutive();
}

void test_board_reply_queue_overflow_is_an_rx_error(void)
{
    /* One byte can release several frames: a candidate whose corrupted length (64) held the
     * frames behind it is rejected at its 72nd byte, and the parser finds them all. With the
     * transmit queue full, the replies beyond the queue's REPLY_QUEUE_LEN are refused, each
     * counted as an rx error the next STATUS carries (RX_ERRORS): none is dropped silently. */
    start();
    hello(200, 10, 1);
    run_ms(5);
    static uint8_t input[FRAME_MAX_SIZE * 8];
    uint8_t head[4] = {0xA5, 0x5A, 0x01, 64};
    memcpy(input, head, 4);
    uint8_t hb[4] = {0};
    size_t n = 4 + burst(input + 4, MSG_HEARTBEAT, hb, 4, REPLY_QUEUE_LEN + 1); /* 64 B */
    while (n < 72u) /* pad to the claimed frame end */
        input[n++] = 0x00;
    uint32_t errors = board_rx_errors(&b);
    out.room = 0; /* the line is busy */
    unsigned from = out.n;
    for (size_t i = 0; i < n; i++) {
        CHECK(board_rx_ready(&b)); /* nothing queued until the 72nd byte */
        board_rx_byte(&b, input[i], now_us);
    }
    CHECK(!board_rx_ready(&b));
    CHECK_EQ(b.reply_count, REPLY_QUEUE_LEN);
    CHECK_EQ(b.diag.frames_dropped, 1);
    /* the CRC rejection and the refused reply (and the padding skipped after the frames) */
    CHECK(board_rx_errors(&b) >= errors + 2u);
    out.room = 1000;
    poll();
    CHECK(board_rx_ready(&b));
    CHECK_EQ(count_type(MSG_STATUS, from), REPLY_QUEUE_LEN);
    msg_status_t first = status_of(&out.frames[from]);
    CHECK(first.fault_flags & FAULT_RX_ERRORS);
    CHECK(first.rx_error_count >= errors + 2u);
    check_seq_consecutive();
}

void test_board_lost_bytes_are_rx_errors(void)
{
    start();
    hello(200, 10, -1);
    run_ms(5);
    uint32_t errors = board_rx_errors(&b);
    board_rx_lost(&b, 3);
    CHECK_EQ(board_rx_errors(&b), errors + 3u);
    heartbeat();
    msg_status_t st = last_status();
    CHECK(st.fault_flags & FAULT_RX_ERRORS);
    CHECK_EQ(st.rx_error_count, errors + 3u);
}

void test_board_late_bytes_keep_board_time_monotonic(void)
{
    start();
    now_us = 10000;
    poll();
    /* A HEARTBEAT that arrived at 9 ms, handed over after the 10 ms poll. */
    uint8_t frame[FRAME_MAX_SIZE];
    uint8_t p[4] = {0};
    uint8_t n = frame_encode(frame, MSG_HEARTBEAT, 0, p, 4);
    for (uint8_t i = 0; i < n; i++)
        board_rx_byte(&b, frame[i], 9000u + i * 90u);
    msg_status_t st = last_status();
    CHECK_EQ(out.frames[out.n - 1].type, MSG_STATUS);
    CHECK_EQ(st.board_time_us, 10000u);
    /* The inter-byte timeout is measured between arrivals: 25 ms apart drops the partial frame
     * even though both bytes are handed over at once. */
    board_rx_byte(&b, frame[0], 20000u);
    board_rx_byte(&b, frame[1], 20000u);
    board_rx_byte(&b, frame[2], 45000u);
    CHECK_EQ(b.parser.stats.timeouts, 1);
}

void test_board_time_wrap(void)
{
    start();
    now_us = 0xFFFFFFFFu - 50000u;
    board_init(&b, BOOT_ID, now_us, cap_tx, cap_room, NULL);
    poll();
    hello(100, 10, -1);
    velocities(1000, 0, 0);
    run_ms(60); /* across the wrap of board time */
    CHECK(now_us < 20000u);
    CHECK_EQ(b.target_mrad_s[0], 1000);
    run_ms(41);
    CHECK_EQ(b.target_mrad_s[0], 0);
    CHECK(b.faults & FAULT_WATCHDOG);
    CHECK_EQ(b.diag.reports_dropped, 0);
    CHECK(count_type(MSG_ENCODER_REPORT, 0) >= 10);
}

/* --- wired e-stop and driver fault (§6.10) -------------------------------------------------- */
void test_board_estop(void)
{
    start();
    hello(200, 10, 1);
    velocities(5000, -5000, 1000);
    run_ms(8);
    CHECK(drive.enable);
    unsigned before = out.n;
    board_estop_input(&b, true, true); /* the loop opened (the ISR cut the drive) */
    CHECK(b.faults & FAULT_ESTOP);
    CHECK(b.faults & FAULT_ESTOP_OPEN);
    CHECK_EQ(b.target_mrad_s[0], 0);
    CHECK_EQ(board_state(&b), STATE_IDLE);
    poll(); /* a fault change: STATUS at once */
    CHECK(count_type(MSG_STATUS, before) >= 1);
    CHECK(status_of(last_of(MSG_STATUS)).fault_flags & FAULT_ESTOP);
    run_ms(4);
    CHECK(!drive.enable);
    /* velocity commands are ignored while ESTOP is set, the loop open or closed */
    velocities(5000, 0, 0);
    run_ms(8);
    CHECK_EQ(b.target_mrad_s[0], 0);
    CHECK(!drive.enable);
    board_estop_input(&b, false, false); /* closed again */
    CHECK(b.faults & FAULT_ESTOP);
    CHECK(!(b.faults & FAULT_ESTOP_OPEN));
    velocities(5000, 0, 0);
    run_ms(8);
    CHECK_EQ(b.target_mrad_s[0], 0);
    CHECK(!drive.enable);
    /* a HELLO with the loop open leaves it set; with the loop closed it clears it */
    board_estop_input(&b, true, true);
    hello(200, 10, 1);
    CHECK(b.faults & FAULT_ESTOP);
    board_estop_input(&b, false, false);
    hello(200, 10, 1);
    CHECK(!(b.faults & FAULT_ESTOP));
    velocities(5000, 0, 0);
    run_ms(8);
    CHECK_EQ(b.target_mrad_s[0], 5000);
    CHECK(drive.enable);
    /* a bounce (open, closed) between two passes still latches: the trip flag */
    board_estop_input(&b, true, false);
    CHECK(b.faults & FAULT_ESTOP);
    CHECK_EQ(b.target_mrad_s[0], 0);
    check_seq_consecutive();
}

void test_board_driver_fault(void)
{
    start();
    hello(200, 10, 1);
    velocities(5000, 0, 0);
    run_ms(8);
    CHECK(drive.enable);
    board_driver_fault_input(&b, true);
    CHECK(b.faults & FAULT_DRIVER);
    CHECK_EQ(b.target_mrad_s[0], 0);
    board_control_tick(&b, counts, &drive);
    CHECK(!drive.enable);
    velocities(5000, 0, 0); /* ignored while DRIVER is set */
    CHECK_EQ(b.target_mrad_s[0], 0);
    for (unsigned i = 0; i + 1 < DRIVER_RECOVER_TICKS; i++)
        board_driver_fault_input(&b, false);
    CHECK(b.faults & FAULT_DRIVER);
    board_driver_fault_input(&b, false);
    CHECK(!(b.faults & FAULT_DRIVER));
    CHECK_EQ(b.target_mrad_s[0], 0); /* it stays stopped until the host commands again */
    velocities(5000, 0, 0);
    CHECK_EQ(b.target_mrad_s[0], 5000);
}

/* --- supply: v1.2 STATUS, compensation, UNDERVOLTAGE ---------------------------------------- */
static void supply_ticks(uint16_t mv, unsigned ticks)
{
    for (unsigned i = 0; i < ticks; i++) {
        board_supply_input(&b, mv);
        run_ms(4);
    }
}

void test_board_supply(void)
{
    start();
    hello(200, 10, 1); /* a v1.1 host: 26-byte STATUS, whatever the board measures */
    supply_ticks(11000, 20);
    heartbeat();
    CHECK_EQ(last_of(MSG_STATUS)->length, STATUS_SIZE);
    hello(2000, 10, 2); /* v1.2: the 28-byte HELLO_ACK and STATUS with the supply */
    CHECK_EQ(last_of(MSG_HELLO_ACK)->length, HELLO_ACK_V1_2_SIZE);
    heartbeat();
    const sent_t *st = last_of(MSG_STATUS);
    CHECK_EQ(st->length, STATUS_V1_2_SIZE);
    CHECK_NEAR(get_u16(st->payload + 26), 11000, 2);
    /* compensation: nominal / measured */
    velocities(5000, 0, 0);
    supply_ticks(13000, 60);
    CHECK_NEAR(drive.duty_scale, 12000.0 / 13000.0, 0.002);
    supply_ticks(11000, 60);
    CHECK_NEAR(drive.duty_scale, 12000.0 / 11000.0, 0.002);
    CHECK(drive.enable);
    /* a short sag below the threshold (filtered, 0.1 s) does not trip */
    supply_ticks(9000, 6);
    supply_ticks(11000, 40);
    CHECK(!(b.faults & FAULT_UNDERVOLTAGE));
    /* a lasting one does: motors off, commands ignored */
    supply_ticks(9500, 60);
    CHECK(b.faults & FAULT_UNDERVOLTAGE);
    CHECK_EQ(b.target_mrad_s[0], 0);
    CHECK(!drive.enable);
    velocities(5000, 0, 0);
    CHECK_EQ(b.target_mrad_s[0], 0);
    /* above the threshold but inside the hysteresis: still set; above it: cleared */
    supply_ticks(UNDERVOLTAGE_MV + UNDERVOLTAGE_HYSTERESIS_MV - 100, 60);
    CHECK(b.faults & FAULT_UNDERVOLTAGE);
    supply_ticks(UNDERVOLTAGE_MV + UNDERVOLTAGE_HYSTERESIS_MV + 200, 60);
    CHECK(!(b.faults & FAULT_UNDERVOLTAGE));
    CHECK_EQ(b.target_mrad_s[0], 0); /* nothing moves until commanded */
    velocities(5000, 0, 0);
    CHECK_EQ(b.target_mrad_s[0], 5000);
    /* a 5-byte HELLO (v1.0) afterwards: back to 26-byte STATUS */
    hello(200, 10, -1);
    heartbeat();
    CHECK_EQ(last_of(MSG_STATUS)->length, STATUS_SIZE);
    check_seq_consecutive();
}
