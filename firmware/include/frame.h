/* Protocol v1 framing (docs/serial-protocol.md §2): encoder and a streaming parser that
 * resynchronizes at the byte after a rejected 0xA5 and drops a partial frame after the
 * inter-byte timeout. Pure C99; time is an argument (microseconds, wrapping u32). */
#ifndef OMNI_FRAME_H
#define OMNI_FRAME_H

#include <stdbool.h>
#include <stdint.h>

#define FRAME_SYNC0 0xA5u
#define FRAME_SYNC1 0x5Au
#define FRAME_VERSION 1u
#define FRAME_HEADER_SIZE 6u
#define FRAME_CRC_SIZE 2u
#define FRAME_OVERHEAD (FRAME_HEADER_SIZE + FRAME_CRC_SIZE)
#define FRAME_MAX_PAYLOAD 64u
#define FRAME_MAX_SIZE (FRAME_MAX_PAYLOAD + FRAME_OVERHEAD)
#define FRAME_INTER_BYTE_TIMEOUT_US 20000u

typedef struct {
    uint8_t type;
    uint8_t seq;
    uint8_t length;
    const uint8_t *payload; /* valid only during the handler call */
} frame_t;

typedef void (*frame_handler_t)(void *ctx, const frame_t *frame);

/* Receive-error counts of §2; each only grows. */
typedef struct {
    uint32_t frames;
    uint32_t crc_errors;
    uint32_t bad_headers;  /* version != 1 or length > 64 after a sync pattern */
    uint32_t timeouts;     /* partial frames dropped by the inter-byte timeout */
    uint32_t skipped_runs; /* runs of bytes skipped while hunting for sync */
    uint32_t errors;       /* the four above summed, kept as they grow (read every poll) */
} frame_stats_t;

typedef struct {
    uint8_t buf[FRAME_MAX_SIZE];
    uint8_t n;
    uint8_t need; /* size of the held candidate once its header passed, else 0 (fast path) */
    bool have_last_byte;
    bool in_error; /* skipped bytes belong to an error already counted; a good frame ends it */
    uint32_t last_byte_us;
    frame_stats_t stats;
} frame_parser_t;

void frame_parser_init(frame_parser_t *p);
/* One received byte at now_us: applies the timeout first, then may complete frames. */
void frame_parser_feed(frame_parser_t *p, uint8_t byte, uint32_t now_us, frame_handler_t handler,
                       void *ctx);
/* The common case of frame_parser_feed, inline: a byte that extends a well-formed candidate
 * (its sync pattern, the rest of a header that passes, a payload byte) without completing it
 * or following a timeout is only stored, exactly as the full scan would leave it. True if it
 * was; false leaves the parser untouched (then call frame_parser_feed). */
static inline bool frame_parser_feed_fast(frame_parser_t *p, uint8_t byte, uint32_t now_us)
{
    uint8_t n = p->n;
    if (n == 0) {
        if (byte != FRAME_SYNC0)
            return false;
    } else {
        if ((uint32_t)(now_us - p->last_byte_us) >= FRAME_INTER_BYTE_TIMEOUT_US)
            return false; /* n > 0 means have_last_byte */
        if (p->need) { /* the header passed: payload and CRC bytes until the last one */
            if ((uint8_t)(n + 1u) >= p->need)
                return false;
        } else if (n == 1) { /* the buffer holds a lone 0xA5 */
            if (byte != FRAME_SYNC1)
                return false;
        } else if (n == FRAME_HEADER_SIZE - 1u) { /* the last header byte: version, length */
            if (p->buf[2] != FRAME_VERSION || p->buf[3] > FRAME_MAX_PAYLOAD)
                return false;
            p->need = (uint8_t)(FRAME_OVERHEAD + p->buf[3]);
        } /* else 2 ... 4 bytes after the sync pattern: any byte */
    }
    p->last_byte_us = now_us;
    p->have_last_byte = true;
    p->buf[n] = byte;
    p->n = (uint8_t)(n + 1u);
    return true;
}

/* The timeout alone, for when no byte arrived: call it from the main loop. */
void frame_parser_expire(frame_parser_t *p, uint32_t now_us, frame_handler_t handler, void *ctx);
uint32_t frame_parser_errors(const frame_parser_t *p);

/* Writes the whole frame into out (room for FRAME_OVERHEAD + length); returns its size, 0 if
 * length > 64. */
uint8_t frame_encode(uint8_t *out, uint8_t type, uint8_t seq, const uint8_t *payload,
                     uint8_t length);

#endif
