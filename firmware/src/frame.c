#include "frame.h"

#include <string.h>

#include "crc16.h"

void frame_parser_init(frame_parser_t *p)
{
    memset(p, 0, sizeof *p);
}

uint32_t frame_parser_errors(const frame_parser_t *p)
{
    return p->stats.errors;
}

static void skipped(frame_parser_t *p, uint8_t n)
{
    if (n == 0)
        return;
    if (!p->in_error) {
        p->stats.skipped_runs++;
        p->stats.errors++;
        p->in_error = true;
    }
}

static void drop_front(frame_parser_t *p, uint8_t k)
{
    if (k == 0)
        return;
    p->n = (uint8_t)(p->n - k);
    memmove(p->buf, p->buf + k, p->n);
}

/* Scans the buffer from `start`: hands out complete good frames, rejects bad candidates (and
 * resumes one byte after their 0xA5), and leaves the buffer holding nothing, a lone trailing
 * 0xA5, or a partial candidate that starts with the sync pattern. */
static void scan(frame_parser_t *p, uint8_t start, frame_handler_t handler, void *ctx)
{
    p->need = 0;
    for (;;) {
        uint8_t idx = start;
        while (idx + 1u < p->n && !(p->buf[idx] == FRAME_SYNC0 && p->buf[idx + 1u] == FRAME_SYNC1))
            idx++;
        if (idx + 1u >= p->n) { /* no sync pattern */
            uint8_t keep = (p->n > start && p->buf[p->n - 1u] == FRAME_SYNC0) ? 1u : 0u;
            uint8_t total = p->n;
            if (total > start)
                skipped(p, (uint8_t)(total - start - keep));
            drop_front(p, (uint8_t)(total - keep));
            return;
        }
        skipped(p, (uint8_t)(idx - start));
        if ((uint8_t)(p->n - idx) < FRAME_HEADER_SIZE) {
            drop_front(p, idx);
            return;
        }
        uint8_t version = p->buf[idx + 2u];
        uint8_t length = p->buf[idx + 3u];
        if (version != FRAME_VERSION || length > FRAME_MAX_PAYLOAD) {
            p->stats.bad_headers++;
            p->stats.errors++;
            p->in_error = true;
            start = (uint8_t)(idx + 1u);
            continue;
        }
        uint8_t end = (uint8_t)(idx + FRAME_OVERHEAD + length);
        if (p->n < end) {
            drop_front(p, idx);
            p->need = (uint8_t)(end - idx); /* nothing to decide until it is complete */
            return;
        }
        uint16_t crc = crc16(p->buf + idx + 2u, (size_t)(FRAME_HEADER_SIZE - 2u + length));
        uint16_t received =
            (uint16_t)((unsigned)p->buf[end - 2u] | ((unsigned)p->buf[end - 1u] << 8));
        if (crc != received) {
            p->stats.crc_errors++;
            p->stats.errors++;
            p->in_error = true;
            start = (uint8_t)(idx + 1u);
            continue;
        }
        frame_t frame = {p->buf[idx + 4u], p->buf[idx + 5u], length, p->buf + idx + 6u};
        p->stats.frames++;
        p->in_error = false;
        if (handler)
            handler(ctx, &frame);
        start = end;
    }
}

#if defined(__GNUC__)
#define NOINLINE __attribute__((noinline))
#else
#define NOINLINE
#endif

/* Out of line: the common case (nothing held) must not pay for scan()'s register frame. */
static NOINLINE void expire_held(frame_parser_t *p, uint32_t now_us, frame_handler_t handler,
                                 void *ctx)
{
    while (p->n > 0 && p->have_last_byte &&
           (uint32_t)(now_us - p->last_byte_us) >= FRAME_INTER_BYTE_TIMEOUT_US) {
        if (p->n >= 2) { /* a partial frame: the buffer starts at its sync pattern */
            p->stats.timeouts++;
            p->stats.errors++;
            p->in_error = true;
            scan(p, 1, handler, ctx);
        } else { /* a lone 0xA5 never followed by 0x5A */
            skipped(p, 1);
            p->n = 0;
            p->need = 0;
        }
    }
}

static bool timed_out(const frame_parser_t *p, uint32_t now_us)
{
    return p->n > 0 && p->have_last_byte &&
           (uint32_t)(now_us - p->last_byte_us) >= FRAME_INTER_BYTE_TIMEOUT_US;
}

void frame_parser_expire(frame_parser_t *p, uint32_t now_us, frame_handler_t handler, void *ctx)
{
    if (timed_out(p, now_us))
        expire_held(p, now_us, handler, ctx);
}

void frame_parser_feed(frame_parser_t *p, uint8_t byte, uint32_t now_us, frame_handler_t handler,
                       void *ctx)
{
    frame_parser_expire(p, now_us, handler, ctx);
    p->last_byte_us = now_us;
    p->have_last_byte = true;
    /* The scan leaves at most one partial frame (< FRAME_MAX_SIZE bytes), so there is room. */
    p->buf[p->n++] = byte;
    if (p->need && p->n < p->need)
        return; /* inside a candidate whose header passed: the same result as a scan */
    scan(p, 0, handler, ctx);
}

uint8_t frame_encode(uint8_t *out, uint8_t type, uint8_t seq, const uint8_t *payload,
                     uint8_t length)
{
    if (length > FRAME_MAX_PAYLOAD)
        return 0;
    out[0] = FRAME_SYNC0;
    out[1] = FRAME_SYNC1;
    out[2] = FRAME_VERSION;
    out[3] = length;
    out[4] = type;
    out[5] = seq;
    uint16_t crc = crc16(out + 2, FRAME_HEADER_SIZE - 2u);
    crc = crc16_copy(crc, out + FRAME_HEADER_SIZE, payload, length);
    out[FRAME_HEADER_SIZE + length] = (uint8_t)(crc & 0xFFu);
    out[FRAME_HEADER_SIZE + length + 1u] = (uint8_t)(crc >> 8);
    return (uint8_t)(FRAME_OVERHEAD + length);
}
