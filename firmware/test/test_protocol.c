/* CRC, framing and messages against the shared vectors (test/vectors/protocol_v1.json). */
#include <string.h>

#include "board.h"
#include "check.h"
#include "crc16.h"
#include "frame.h"
#include "messages.h"
#include "vectors.h"

/* --- frame capture ---------------------------------------------------------------------- */
typedef struct {
    uint8_t type, seq, length;
    uint8_t payload[FRAME_MAX_PAYLOAD];
} got_frame_t;

typedef struct {
    got_frame_t frames[32];
    unsigned n;
} got_t;

static void collect(void *ctx, const frame_t *f)
{
    got_t *got = (got_t *)ctx;
    if (got->n >= sizeof got->frames / sizeof got->frames[0])
        return;
    got_frame_t *g = &got->frames[got->n++];
    g->type = f->type;
    g->seq = f->seq;
    g->length = f->length;
    memcpy(g->payload, f->payload, f->length);
}

static void feed(frame_parser_t *p, const uint8_t *bytes, size_t n, uint32_t now_us, got_t *got)
{
    for (size_t i = 0; i < n; i++)
        frame_parser_feed(p, bytes[i], now_us, collect, got);
}

static const vec_frame_t *vector(const char *name)
{
    for (unsigned i = 0; i < VEC_N_FRAMES; i++)
        if (strcmp(vec_frames[i].name, name) == 0)
            return &vec_frames[i];
    fprintf(stderr, "no vector %s\n", name);
    return NULL;
}

static frame_t frame_of(const vec_frame_t *v)
{
    frame_t f = {v->type, v->seq, v->payload_len, v->payload};
    return f;
}

/* --- CRC and example frames -------------------------------------------------------------- */
void test_crc_check_value(void)
{
    const char *input = VEC_CRC_CHECK_INPUT;
    CHECK_EQ(crc16((const uint8_t *)input, strlen(input)), VEC_CRC_CHECK);
    CHECK_EQ(crc16((const uint8_t *)input, strlen(input)), 0x29B1);
    CHECK_EQ(crc16(NULL, 0), 0xFFFF);
    /* Byte-at-a-time equals the document's bitwise definition for every byte value. */
    for (unsigned b = 0; b < 256; b++) {
        uint16_t crc = 0x1D0F;
        uint16_t ref = crc;
        ref ^= (uint16_t)(b << 8);
        for (int i = 0; i < 8; i++)
            ref = (uint16_t)((ref & 0x8000u) ? (((unsigned)ref << 1) ^ 0x1021u)
                                             : ((unsigned)ref << 1));
        CHECK_EQ(crc16_update(crc, (uint8_t)b), ref);
    }
}

void test_example_frames_crc_and_encode(void)
{
    for (unsigned i = 0; i < VEC_N_FRAMES; i++) {
        const vec_frame_t *v = &vec_frames[i];
        check_context = v->name;
        CHECK_EQ(v->len, v->payload_len + FRAME_OVERHEAD);
        CHECK_EQ(crc16(v->bytes + 2, (size_t)v->len - 4u), v->crc);
        CHECK_EQ(v->bytes[v->len - 2] | (v->bytes[v->len - 1] << 8), v->crc);
        uint8_t out[FRAME_MAX_SIZE];
        uint8_t n = frame_encode(out, v->type, v->seq, v->payload, v->payload_len);
        CHECK_EQ(n, v->len);
        CHECK(memcmp(out, v->bytes, v->len) == 0);
    }
    uint8_t big[FRAME_MAX_PAYLOAD + 1] = {0};
    uint8_t out[FRAME_MAX_SIZE + 1];
    CHECK_EQ(frame_encode(out, 1, 0, big, FRAME_MAX_PAYLOAD + 1), 0);
    CHECK_EQ(frame_encode(out, 1, 0, big, FRAME_MAX_PAYLOAD), FRAME_MAX_SIZE);
}

void test_example_frames_parse(void)
{
    /* All example frames back to back, at one instant: each comes out once, no errors. */
    frame_parser_t p;
    frame_parser_init(&p);
    got_t got = {0};
    for (unsigned i = 0; i < VEC_N_FRAMES; i++)
        feed(&p, vec_frames[i].bytes, vec_frames[i].len, 0, &got);
    CHECK_EQ(got.n, VEC_N_FRAMES);
    for (unsigned i = 0; i < got.n && i < VEC_N_FRAMES; i++) {
        const vec_frame_t *v = &vec_frames[i];
        check_context = v->name;
        CHECK_EQ(got.frames[i].type, v->type);
        CHECK_EQ(got.frames[i].seq, v->seq);
        CHECK_EQ(got.frames[i].length, v->payload_len);
        CHECK(memcmp(got.frames[i].payload, v->payload, v->payload_len) == 0);
    }
    CHECK_EQ(frame_parser_errors(&p), 0);
    CHECK_EQ(p.n, 0);
}

void test_host_to_board_frames_decode(void)
{
    unsigned decoded = 0;
    for (unsigned i = 0; i < VEC_N_FRAMES; i++) {
        const vec_frame_t *v = &vec_frames[i];
        frame_t f = frame_of(v);
        check_context = v->name;
        switch (v->type) {
        case MSG_HELLO: {
            msg_hello_t h;
            CHECK(msg_decode_hello(&f, &h));
            CHECK_EQ(h.protocol_version, v->protocol_version);
            CHECK_EQ(h.watchdog_ms, v->watchdog_ms);
            CHECK_EQ(h.report_period_ms, v->report_period_ms);
            CHECK_EQ(h.has_minor, v->has_minor_version);
            if (v->has_minor_version)
                CHECK_EQ(h.minor, v->minor_version);
            decoded++;
            break;
        }
        case MSG_SET_WHEEL_VELOCITIES: {
            int32_t s[3];
            CHECK(msg_decode_set_wheel_velocities(&f, s));
            for (int k = 0; k < 3; k++)
                CHECK_EQ(s[k], v->wheel_speeds_mrad_s[k]);
            decoded++;
            break;
        }
        case MSG_HEARTBEAT: {
            uint32_t t;
            CHECK(msg_decode_heartbeat(&f, &t));
            CHECK_EQ(t, v->host_time_ms);
            decoded++;
            break;
        }
        case MSG_SET_GAINS: {
            msg_gains_t g;
            CHECK(msg_decode_gains(&f, &g));
            CHECK_EQ(g.kff_e4, v->kff_e4);
            CHECK_EQ(g.kp_e4, v->kp_e4);
            CHECK_EQ(g.ki_e4, v->ki_e4);
            decoded++;
            break;
        }
        case MSG_STOP:
            CHECK_EQ(v->payload_len, 0);
            decoded++;
            break;
        default:
            break;
        }
    }
    CHECK(decoded >= 7);
    /* Wrong lengths are refused. */
    uint8_t buf[16] = {0};
    frame_t f = {MSG_HELLO, 0, 7, buf};
    msg_hello_t h;
    CHECK(!msg_decode_hello(&f, &h));
    f.length = 4;
    CHECK(!msg_decode_hello(&f, &h));
    int32_t s[3];
    f.length = 11;
    CHECK(!msg_decode_set_wheel_velocities(&f, s));
    uint32_t t;
    f.length = 5;
    CHECK(!msg_decode_heartbeat(&f, &t));
    msg_gains_t g;
    f.length = 5;
    CHECK(!msg_decode_gains(&f, &g));
    /* int32 extremes. */
    put_i32(buf, INT32_MIN);
    CHECK_EQ(get_i32(buf), INT32_MIN);
    put_i32(buf, -1);
    CHECK_EQ(get_u32(buf), 0xFFFFFFFFu);
}

void test_board_to_host_frames_encode(void)
{
    unsigned encoded = 0;
    for (unsigned i = 0; i < VEC_N_FRAMES; i++) {
        const vec_frame_t *v = &vec_frames[i];
        uint8_t out[FRAME_MAX_PAYLOAD];
        uint8_t n = 0;
        check_context = v->name;
        if (v->type == MSG_HELLO_ACK) {
            msg_hello_ack_t a;
            memset(&a, 0, sizeof a);
            a.protocol_version = (uint8_t)v->protocol_version;
            a.firmware_major = (uint8_t)v->firmware_major;
            a.firmware_minor = (uint8_t)v->firmware_minor;
            a.n_wheels = (uint8_t)v->n_wheels;
            a.counter_bits = (uint8_t)v->counter_bits;
            a.accepted = (uint8_t)v->accepted;
            a.watchdog_ms = (uint16_t)v->watchdog_ms;
            a.report_period_ms = (uint16_t)v->report_period_ms;
            a.encoder_ppr = (uint16_t)v->encoder_ppr;
            a.boot_id = (uint32_t)v->boot_id;
            a.extended = v->has_minor_version;
            a.minor = (uint8_t)v->minor_version;
            a.decoding_factor = (uint8_t)v->decoding_factor;
            a.gear_ratio_milli = (uint16_t)v->gear_ratio_milli;
            a.max_wheel_speed_mrad_s = (int32_t)v->max_wheel_speed_mrad_s;
            a.supply_nominal_mv = (uint16_t)v->supply_nominal_mv;
            a.undervoltage_mv = (uint16_t)v->undervoltage_mv;
            a.imu_part = (uint8_t)v->imu_part;
            a.imu_period_ms = (uint16_t)v->imu_period_ms;
            a.gyro_lsb_nrad_s = (uint32_t)v->gyro_lsb_nrad_s;
            a.accel_lsb_um_s2 = (uint32_t)v->accel_lsb_um_s2;
            a.imu_tick_us = (uint16_t)v->imu_tick_us;
            n = msg_encode_hello_ack(out, &a);
        } else if (v->type == MSG_IMU_REPORT) {
            msg_imu_report_t r;
            r.boot_id = (uint32_t)v->boot_id;
            r.board_time_us = (uint32_t)v->board_time_us;
            r.yaw_sum = (int32_t)v->yaw_sum;
            r.ticks = (uint16_t)v->ticks;
            for (int k = 0; k < 3; k++) {
                r.gyro[k] = (int16_t)v->gyro_raw[k];
                r.accel[k] = (int16_t)v->accel_raw[k];
            }
            r.flags = (uint8_t)v->flags;
            n = msg_encode_imu_report(out, &r);
        } else if (v->type == MSG_GAINS) {
            msg_gains_t g = {(uint16_t)v->kff_e4, (uint16_t)v->kp_e4, (uint16_t)v->ki_e4};
            n = msg_encode_gains(out, &g);
        } else if (v->type == MSG_ENCODER_REPORT) {
            msg_encoder_report_t r;
            r.boot_id = (uint32_t)v->boot_id;
            r.board_time_us = (uint32_t)v->board_time_us;
            for (int k = 0; k < 3; k++)
                r.counts[k] = (uint32_t)v->counts[k];
            n = msg_encode_encoder_report(out, &r);
        } else if (v->type == MSG_STATUS) {
            msg_status_t m;
            m.boot_id = (uint32_t)v->boot_id;
            m.board_time_us = (uint32_t)v->board_time_us;
            m.fault_flags = (uint16_t)v->fault_flags;
            m.state = (uint8_t)v->state;
            m.last_command_seq = (uint8_t)v->last_command_seq;
            m.rx_error_count = (uint16_t)v->rx_error_count;
            for (int k = 0; k < 3; k++)
                m.speeds_mrad_s[k] = (int32_t)v->applied_speeds_mrad_s[k];
            m.with_supply = v->has_supply_mv;
            m.supply_mv = (uint16_t)v->supply_mv;
            n = msg_encode_status(out, &m);
        } else {
            continue;
        }
        encoded++;
        CHECK_EQ(n, v->payload_len);
        CHECK(memcmp(out, v->payload, v->payload_len) == 0);
    }
    CHECK(encoded >= 7);
}

/* --- resynchronization streams ------------------------------------------------------------ */
void test_resync_streams(void)
{
    for (unsigned s = 0; s < VEC_N_STREAMS; s++) {
        const vec_stream_t *st = &vec_streams[s];
        check_context = st->name;
        frame_parser_t p;
        frame_parser_init(&p);
        for (unsigned k = 0; k < st->n_steps; k++) {
            const vec_step_t *step = &st->steps[k];
            got_t got = {0};
            uint32_t now_us = step->at_ms * 1000u;
            if (step->len == 0)
                frame_parser_expire(&p, now_us, collect, &got);
            else
                feed(&p, step->bytes, step->len, now_us, &got);
            CHECK_EQ(got.n, step->n_frames);
            for (unsigned j = 0; j < got.n && j < step->n_frames; j++) {
                CHECK_EQ(got.frames[j].type, step->frames[j].type);
                CHECK_EQ(got.frames[j].seq, step->frames[j].seq);
                CHECK_EQ(got.frames[j].length, step->frames[j].payload_len);
                CHECK(memcmp(got.frames[j].payload, step->frames[j].payload,
                             step->frames[j].payload_len) == 0);
            }
            CHECK_EQ(p.n, step->holding);
        }
        CHECK_EQ(frame_parser_errors(&p), st->rx_errors);
    }
}

static bool tx_sink(void *ctx, const uint8_t *frame, uint8_t length)
{
    (void)ctx;
    (void)frame;
    (void)length;
    return true;
}

static uint16_t tx_room_large(void *ctx)
{
    (void)ctx;
    return 1000;
}

void test_board_rx_error_streams(void)
{
    /* The board counts the framing errors plus its decode errors (type, length, direction). */
    for (unsigned s = 0; s < VEC_N_STREAMS; s++) {
        const vec_stream_t *st = &vec_streams[s];
        check_context = st->name;
        static board_t b;
        board_init(&b, 0x12345678u, 0, tx_sink, tx_room_large, NULL);
        uint32_t counts[3] = {0, 0, 0};
        for (unsigned k = 0; k < st->n_steps; k++) {
            const vec_step_t *step = &st->steps[k];
            uint32_t now_us = step->at_ms * 1000u;
            for (unsigned i = 0; i < step->len; i++)
                board_rx_byte(&b, step->bytes[i], now_us);
            board_poll(&b, now_us, counts);
        }
        CHECK_EQ(board_rx_errors(&b), st->board_rx_errors);
        /* The same through board_rx_bytes (the main loop's batch form). */
        board_init(&b, 0x12345678u, 0, tx_sink, tx_room_large, NULL);
        for (unsigned k = 0; k < st->n_steps; k++) {
            const vec_step_t *step = &st->steps[k];
            uint32_t now_us = step->at_ms * 1000u;
            uint32_t arrivals[256];
            for (unsigned i = 0; i < step->len && i < 256u; i++)
                arrivals[i] = now_us;
            CHECK(step->len <= 255u);
            CHECK_EQ(board_rx_bytes(&b, step->bytes, arrivals, (uint8_t)step->len), step->len);
            board_poll(&b, now_us, counts);
        }
        CHECK_EQ(board_rx_errors(&b), st->board_rx_errors);
    }
}

/* --- parser properties beyond the vectors ------------------------------------------------- */
void test_parser_split_at_every_byte(void)
{
    /* One frame, bytes 1 ms apart (inside the timeout): found once, whatever the split. */
    const vec_frame_t *v = vector("set_wheel_velocities");
    CHECK(v != NULL);
    if (!v)
        return;
    frame_parser_t p;
    frame_parser_init(&p);
    got_t got = {0};
    for (unsigned i = 0; i < v->len; i++)
        frame_parser_feed(&p, v->bytes[i], 1000u * i, collect, &got);
    CHECK_EQ(got.n, 1);
    CHECK_EQ(frame_parser_errors(&p), 0);
    /* The largest frame: 64 payload bytes. */
    uint8_t payload[FRAME_MAX_PAYLOAD];
    for (unsigned i = 0; i < sizeof payload; i++)
        payload[i] = (uint8_t)(0xA5u ^ i);
    uint8_t big[FRAME_MAX_SIZE];
    uint8_t n = frame_encode(big, 0x42, 3, payload, FRAME_MAX_PAYLOAD);
    got.n = 0;
    feed(&p, big, n, 50000, &got);
    CHECK_EQ(got.n, 1);
    CHECK_EQ(got.frames[0].length, FRAME_MAX_PAYLOAD);
    CHECK(memcmp(got.frames[0].payload, payload, FRAME_MAX_PAYLOAD) == 0);
    CHECK_EQ(frame_parser_errors(&p), 0);
}

void test_parser_resync_cases(void)
{
    const vec_frame_t *stop = vector("stop");
    const vec_frame_t *hb = vector("heartbeat");
    CHECK(stop && hb);
    if (!stop || !hb)
        return;
    frame_parser_t p;
    got_t got;

    /* A5 A5 5A ...: the first A5 is noise, the frame starts at the second. */
    frame_parser_init(&p);
    memset(&got, 0, sizeof got);
    uint8_t a5 = 0xA5;
    feed(&p, &a5, 1, 0, &got);
    feed(&p, stop->bytes, stop->len, 0, &got);
    CHECK_EQ(got.n, 1);
    CHECK_EQ(frame_parser_errors(&p), 1);

    /* Length 65 after a sync: bad header; the real frame right behind is found. */
    frame_parser_init(&p);
    memset(&got, 0, sizeof got);
    uint8_t bad[] = {0xA5, 0x5A, 0x01, 65, 0x03, 0x00};
    feed(&p, bad, sizeof bad, 0, &got);
    feed(&p, hb->bytes, hb->len, 0, &got);
    CHECK_EQ(got.n, 1);
    CHECK_EQ(got.frames[0].type, MSG_HEARTBEAT);
    CHECK_EQ(p.stats.bad_headers, 1);
    CHECK_EQ(frame_parser_errors(&p), 1);

    /* A real frame inside a corrupted one (claims 12 bytes, a STOP starts at its payload):
     * the CRC fails at the claimed end and the search resumes after the false A5. */
    frame_parser_init(&p);
    memset(&got, 0, sizeof got);
    uint8_t false_head[] = {0xA5, 0x5A, 0x01, 0x0C, 0x02, 0x07};
    feed(&p, false_head, sizeof false_head, 0, &got);
    feed(&p, stop->bytes, stop->len, 0, &got);
    feed(&p, hb->bytes, hb->len, 0, &got);
    CHECK_EQ(got.n, 2);
    CHECK_EQ(got.frames[0].type, MSG_STOP);
    CHECK_EQ(got.frames[1].type, MSG_HEARTBEAT);
    CHECK_EQ(p.stats.crc_errors, 1);
    CHECK_EQ(frame_parser_errors(&p), 1);

    /* Every single-bit flip of a frame is rejected, and the next good frame still comes. */
    for (unsigned bit = 0; bit < 8u * hb->len; bit++) {
        uint8_t copy[FRAME_MAX_SIZE];
        memcpy(copy, hb->bytes, hb->len);
        copy[bit / 8] ^= (uint8_t)(1u << (bit % 8));
        frame_parser_init(&p);
        memset(&got, 0, sizeof got);
        feed(&p, copy, hb->len, 0, &got);
        feed(&p, stop->bytes, stop->len, 1000, &got);
        /* A flipped length can hold the STOP inside a longer false frame until the timeout. */
        frame_parser_expire(&p, 100000, collect, &got);
        CHECK(got.n >= 1);
        CHECK_EQ(got.frames[got.n - 1].type, MSG_STOP);
        for (unsigned j = 0; j + 1 < got.n; j++)
            CHECK(got.frames[j].type != MSG_HEARTBEAT);
        CHECK(frame_parser_errors(&p) >= 1);
    }
}

static void check_same_parser(const frame_parser_t *a, const frame_parser_t *b)
{
    CHECK_EQ(a->n, b->n);
    CHECK_EQ(a->need, b->need);
    CHECK_EQ(a->in_error, b->in_error);
    CHECK_EQ(a->have_last_byte, b->have_last_byte);
    if (a->have_last_byte)
        CHECK_EQ(a->last_byte_us, b->last_byte_us);
    CHECK(memcmp(a->buf, b->buf, a->n) == 0);
    CHECK(memcmp(&a->stats, &b->stats, sizeof a->stats) == 0);
}

static void feed_both(frame_parser_t *slow, frame_parser_t *fast, uint8_t byte, uint32_t now_us,
                      got_t *got_slow, got_t *got_fast)
{
    frame_parser_feed(slow, byte, now_us, collect, got_slow);
    if (!frame_parser_feed_fast(fast, byte, now_us))
        frame_parser_feed(fast, byte, now_us, collect, got_fast);
    check_same_parser(slow, fast);
    CHECK_EQ(got_slow->n, got_fast->n);
}

void test_parser_fast_path_is_feed(void)
{
    /* frame_parser_feed_fast (the board's inline path) leaves the parser exactly as the full
     * feed does, byte after byte: on the stream vectors and on a long pseudo-random mix of good
     * frames, corrupted ones, stray sync bytes and pauses across the timeout. */
    frame_parser_t slow, fast;
    static got_t got_slow, got_fast;
    for (unsigned s = 0; s < VEC_N_STREAMS; s++) {
        const vec_stream_t *st = &vec_streams[s];
        check_context = st->name;
        frame_parser_init(&slow);
        frame_parser_init(&fast);
        for (unsigned k = 0; k < st->n_steps; k++) {
            const vec_step_t *step = &st->steps[k];
            got_slow.n = got_fast.n = 0;
            for (unsigned i = 0; i < step->len; i++)
                feed_both(&slow, &fast, step->bytes[i], step->at_ms * 1000u, &got_slow,
                          &got_fast);
        }
    }
    check_context = "random mix";
    frame_parser_init(&slow);
    frame_parser_init(&fast);
    uint32_t x = 12345u, now_us = 0xFFF00000u; /* crosses the 32-bit wrap */
    for (unsigned round = 0; round < 3000; round++) {
        got_slow.n = got_fast.n = 0;
        x = x * 1103515245u + 12345u;
        uint8_t payload[FRAME_MAX_PAYLOAD];
        uint8_t length = (uint8_t)((x >> 16) % (FRAME_MAX_PAYLOAD + 1u));
        for (unsigned i = 0; i < length; i++)
            payload[i] = (uint8_t)((x >> (i % 24u)) ^ (i * 37u));
        uint8_t frame[FRAME_MAX_SIZE + 4];
        uint8_t n = frame_encode(frame, (uint8_t)(x >> 8), (uint8_t)round, payload, length);
        switch ((x >> 28) & 7u) {
        case 0: frame[(x >> 4) % n] ^= (uint8_t)(1u << ((x >> 9) & 7u)); break; /* a bit error */
        case 1: frame[2] = 2; break;                                           /* bad version */
        case 2: frame[3] = 65; break;                                          /* bad length */
        case 3: n = (uint8_t)((x >> 4) % n); break;                            /* cut short */
        case 4: frame[n++] = FRAME_SYNC0; break;                               /* stray A5 */
        default: break;
        }
        for (unsigned i = 0; i < n; i++) {
            feed_both(&slow, &fast, frame[i], now_us, &got_slow, &got_fast);
            now_us += 87u;
        }
        if (((x >> 12) & 15u) == 0)
            now_us += FRAME_INTER_BYTE_TIMEOUT_US; /* a pause: the held bytes time out */
    }
    CHECK(slow.stats.frames > 1000);
    CHECK(slow.stats.crc_errors > 0 && slow.stats.bad_headers > 0 && slow.stats.timeouts > 0);
}

void test_parser_timeout_boundary_and_wrap(void)
{
    const vec_frame_t *stop = vector("stop");
    CHECK(stop != NULL);
    if (!stop)
        return;
    frame_parser_t p;
    got_t got;
    /* Just under 20 ms between bytes: still one frame. At 20 ms: dropped. */
    uint32_t timeout = VEC_INTER_BYTE_TIMEOUT_MS * 1000u;
    CHECK_EQ(timeout, FRAME_INTER_BYTE_TIMEOUT_US);
    frame_parser_init(&p);
    memset(&got, 0, sizeof got);
    feed(&p, stop->bytes, 4, 0, &got);
    feed(&p, stop->bytes + 4, stop->len - 4u, timeout - 1u, &got);
    CHECK_EQ(got.n, 1);
    CHECK_EQ(frame_parser_errors(&p), 0);

    frame_parser_init(&p);
    memset(&got, 0, sizeof got);
    feed(&p, stop->bytes, 4, 0, &got);
    feed(&p, stop->bytes + 4, stop->len - 4u, timeout, &got);
    CHECK_EQ(got.n, 0);
    CHECK_EQ(p.stats.timeouts, 1);

    /* Across the wrap of the 32-bit microsecond clock. */
    uint32_t t0 = 0xFFFFFFFFu - 5000u;
    frame_parser_init(&p);
    memset(&got, 0, sizeof got);
    feed(&p, stop->bytes, 4, t0, &got);
    frame_parser_expire(&p, t0 + 10000u, collect, &got); /* 10 ms later, wrapped */
    CHECK_EQ(p.n, 4);
    feed(&p, stop->bytes + 4, stop->len - 4u, t0 + 15000u, &got);
    CHECK_EQ(got.n, 1);
    feed(&p, stop->bytes, 4, t0 + 16000u, &got);
    frame_parser_expire(&p, t0 + 36000u, collect, &got);
    CHECK_EQ(p.n, 0);
    CHECK_EQ(p.stats.timeouts, 1);

    /* A lone A5 that times out is a skipped run. */
    frame_parser_init(&p);
    uint8_t a5 = 0xA5;
    feed(&p, &a5, 1, 0, &got);
    CHECK_EQ(p.n, 1);
    frame_parser_expire(&p, timeout, collect, &got);
    CHECK_EQ(p.n, 0);
    CHECK_EQ(p.stats.skipped_runs, 1);
}
