/* USART0, 115200 8N1: received bytes go into a ring from the RX ISR, each with its arrival time
 * (so the 20 ms inter-byte timeout is measured between arrivals, not between main-loop reads);
 * frames to send go into a ring drained by the data-register-empty ISR. Each ring index has one
 * writer, and a u8 access is atomic on the AVR. */
#include <avr/interrupt.h>
#include <avr/io.h>

#include "hal.h"
#include "pins.h"

#define RX_RING 128u /* 11 ms of input at 115200; a main-loop pass takes < 2 ms; a power of 2 */
#define RX_WAKE_BYTES 24u /* 2 ms of input: more than the 1 ms pass has to take */
static uint8_t rx_ring[RX_RING];
static uint16_t rx_time[RX_RING];          /* arrival, board time / 4 us, low 16 bits */
static volatile uint8_t rx_head, rx_tail; /* head: ISR writes; tail: main loop */
static volatile uint8_t rx_lost_runs;     /* runs of bytes lost, not yet taken (ISR counts) */
static bool rx_losing;                    /* the ISR is inside a run of lost bytes */
static volatile uint8_t rx_overflows;     /* bytes lost, not yet in omni_diag (ISR counts) */
static uint8_t tx_ring[256];
static volatile uint8_t tx_head, tx_tail; /* head: main loop; tail: ISR */

/* The receive ISR in assembly (ISR_NAKED), as the encoder ISRs: at the line's full rate it runs
 * every 87 us, and gcc's version saved 14 registers around ~40 cycles of work. This one saves
 * SREG and six registers (~85 cycles a byte instead of ~135). What it does, in C terms:
 *
 *     status = UCSR0A; byte = UDR0;
 *     if (status & DOR0) lost();                  // the USART lost a byte before this one
 *     next = (rx_head + 1) % RX_RING;
 *     if (next == rx_tail) { lost(); rx_losing = true; return; }   // ring full: this one too
 *     rx_losing = false;
 *     rx_ring[rx_head] = byte; rx_time[rx_head] = clock_4us_locked(); rx_head = next;
 *     if ((next - rx_tail) % RX_RING >= RX_WAKE_BYTES) GPIOR0 |= EV_RX;
 *
 * lost(): rx_overflows++ (saturating at 255) and, unless inside a run already (rx_losing),
 * rx_lost_runs++ (saturating): the main loop folds both into omni_diag (uart_take_lost_runs).
 * The 1 ms pass takes what arrived (about 12 bytes at most); waking the loop for each byte cost
 * it a whole pass per byte, so only a fuller ring calls it at once. */
typedef char check_rx_ring_pow2[((RX_RING & (RX_RING - 1u)) == 0 && RX_RING <= 128u) ? 1 : -1];

ISR(USART0_RX_vect, ISR_NAKED)
{
    __asm__ __volatile__(
        "push r24\n\t"
        "in r24, __SREG__\n\t"
        "push r24\n\t"
        "push r25\n\t"
        "push r26\n\t"
        "push r27\n\t"
        "push r30\n\t"
        "push r31\n\t"
        "lds r24, %[ucsra]\n\t"
        "lds r25, %[udr]\n\t" /* r25: the byte */
        "sbrc r24, %[dor]\n\t"
        "rcall 7f\n\t"
        "lds r24, %[head]\n\t" /* r24: head */
        "mov r26, r24\n\t"
        "inc r26\n\t"
        "andi r26, %[mask]\n\t" /* r26: next */
        "lds r30, %[tail]\n\t"
        "cp r26, r30\n\t"
        "brne 1f\n\t"
        "rcall 7f\n\t"
        "ldi r30, 1\n\t"
        "sts %[losing], r30\n\t"
        "rjmp 9f\n"
        "1:\n\t"
        "ldi r30, 0\n\t" /* not r1: an ISR may find it non-zero (inside a MUL sequence) */
        "sts %[losing], r30\n\t"
        "mov r30, r24\n\t"
        "ldi r31, 0\n\t"
        "subi r30, lo8(-(%[ring]))\n\t"
        "sbci r31, hi8(-(%[ring]))\n\t"
        "st Z, r25\n\t"
        /* The stamp, as clock_4us_locked(): TCNT5 (low byte first), clock_high_4us in r27:r25,
         * + 8192 for an overflow not yet serviced if TCNT5 was read after it, + TCNT5 >> 3. */
        "lds r30, %[tcntl]\n\t"
        "lds r31, %[tcnth]\n\t"
        "lds r25, %[high0]\n\t"
        "lds r27, %[high1]\n\t"
        "sbis %[tifr], %[tov]\n\t"
        "rjmp 2f\n\t"
        "sbrs r31, 7\n\t"
        "subi r27, 0xE0\n" /* + 0x20 to the high byte */
        "2:\n\t"
        "lsr r31\n\t"
        "ror r30\n\t"
        "lsr r31\n\t"
        "ror r30\n\t"
        "lsr r31\n\t"
        "ror r30\n\t"
        "add r30, r25\n\t"
        "adc r31, r27\n\t"
        "mov r26, r24\n\t"
        "lsl r26\n\t" /* 2 * head < 256 */
        "ldi r27, 0\n\t"
        "subi r26, lo8(-(%[time]))\n\t"
        "sbci r27, hi8(-(%[time]))\n\t"
        "st X+, r30\n\t"
        "st X, r31\n\t"
        "inc r24\n\t"
        "andi r24, %[mask]\n\t"
        "sts %[head], r24\n\t"
        "lds r30, %[tail]\n\t"
        "sub r24, r30\n\t"
        "andi r24, %[mask]\n\t"
        "cpi r24, %[wake]\n\t"
        "brlo 9f\n\t"
        "sbi %[gpior], %[evrx]\n"
        "9:\n\t"
        "pop r31\n\t"
        "pop r30\n\t"
        "pop r27\n\t"
        "pop r26\n\t"
        "pop r25\n\t"
        "pop r24\n\t"
        "out __SREG__, r24\n\t"
        "pop r24\n\t"
        "reti\n"
        "7:\n\t" /* lost(): uses r30 and the flags only */
        "lds r30, %[ovf]\n\t"
        "cpi r30, 0xFF\n\t"
        "breq 8f\n\t"
        "inc r30\n\t"
        "sts %[ovf], r30\n"
        "8:\n\t"
        "lds r30, %[losing]\n\t"
        "tst r30\n\t"
        "brne 6f\n\t"
        "lds r30, %[runs]\n\t"
        "cpi r30, 0xFF\n\t"
        "breq 6f\n\t"
        "inc r30\n\t"
        "sts %[runs], r30\n"
        "6:\n\t"
        "ret\n\t" ::[ucsra] "n"(_SFR_MEM_ADDR(UCSR0A)),
        [udr] "n"(_SFR_MEM_ADDR(UDR0)), [dor] "I"(DOR0), [head] "i"(&rx_head),
        [tail] "i"(&rx_tail), [mask] "M"(RX_RING - 1u), [losing] "i"(&rx_losing),
        [ring] "i"(&rx_ring[0]), [time] "i"(&rx_time[0]), [tcntl] "n"(_SFR_MEM_ADDR(TCNT5L)),
        [tcnth] "n"(_SFR_MEM_ADDR(TCNT5H)), [high0] "i"((uint8_t *)&clock_high_4us + 0),
        [high1] "i"((uint8_t *)&clock_high_4us + 1), [tifr] "I"(_SFR_IO_ADDR(TIFR5)),
        [tov] "I"(TOV5), [wake] "M"(RX_WAKE_BYTES), [gpior] "I"(_SFR_IO_ADDR(GPIOR0)),
        [evrx] "I"(2), [ovf] "i"(&rx_overflows), [runs] "i"(&rx_lost_runs));
}
typedef char check_ev_rx_bit[(EV_RX == _BV(2)) ? 1 : -1];

/* The transmit ISR in assembly too (SREG and 3 registers saved; ~30 cycles a byte where gcc's
 * took ~45), in C terms:
 *
 *     tail = tx_tail;
 *     if (tail == tx_head) { UCSR0B &= ~UDRIE0; return; }   // ring empty: stop
 *     UDR0 = tx_ring[tail]; tx_tail = tail + 1;             // 256 entries: wraps by itself */
ISR(USART0_UDRE_vect, ISR_NAKED)
{
    __asm__ __volatile__(
        "push r24\n\t"
        "in r24, __SREG__\n\t"
        "push r24\n\t"
        "push r30\n\t"
        "push r31\n\t"
        "lds r30, %[tail]\n\t"
        "lds r24, %[head]\n\t"
        "cp r30, r24\n\t"
        "breq 1f\n\t"
        "mov r24, r30\n\t"
        "inc r24\n\t"
        "sts %[tail], r24\n\t"
        "ldi r31, 0\n\t"
        "subi r30, lo8(-(%[ring]))\n\t"
        "sbci r31, hi8(-(%[ring]))\n\t"
        "ld r24, Z\n\t"
        "sts %[udr], r24\n\t"
        "rjmp 2f\n"
        "1:\n\t"
        "lds r24, %[ucsrb]\n\t"
        "andi r24, %[noudrie]\n\t"
        "sts %[ucsrb], r24\n"
        "2:\n\t"
        "pop r31\n\t"
        "pop r30\n\t"
        "pop r24\n\t"
        "out __SREG__, r24\n\t"
        "pop r24\n\t"
        "reti\n\t" ::[tail] "i"(&tx_tail),
        [head] "i"(&tx_head), [ring] "i"(&tx_ring[0]), [udr] "n"(_SFR_MEM_ADDR(UDR0)),
        [ucsrb] "n"(_SFR_MEM_ADDR(UCSR0B)), [noudrie] "M"(0xFF & ~_BV(UDRIE0)));
}
typedef char check_tx_ring_256[(sizeof tx_ring == 256u) ? 1 : -1];

void uart_init(void)
{
    /* Mode and frame format before the baud register, as the Arduino core does: on silicon the
     * order does not matter, but simavr computes the byte time when UBRR0 is written, from the
     * U2X0 and UCSZ0 it sees then (written the other way round, its link ran at half speed). */
    UCSR0A = _BV(U2X0);
    UCSR0C = _BV(UCSZ01) | _BV(UCSZ00); /* 8N1 */
    UBRR0 = UART_UBRR;
    UCSR0B = _BV(RXEN0) | _BV(TXEN0) | _BV(RXCIE0);
}

uint8_t uart_peek(uint8_t *bytes, uint32_t *arrival_us, uint8_t max, uint32_t now)
{
    uint8_t tail = rx_tail;
    uint8_t head = rx_head;
    if (tail == head) {
        /* Seen empty: clear the event, unless a byte came in just now (hence the lock). */
        uint8_t sreg = SREG;
        __asm__ __volatile__("cli" ::: "memory");
        if (rx_tail == rx_head)
            GPIOR0 &= (uint8_t)~EV_RX;
        SREG = sreg;
        return 0;
    }
    uint16_t now_4us = (uint16_t)(now >> 2);
    uint8_t n = 0;
    while (tail != head && n < max) {
        bytes[n] = rx_ring[tail];
        /* The full arrival time from a recent `now` and the 16-bit stamp, as a signed age: the
         * byte is at most a few ms old, or arrived just after `now` was read (a negative age). */
        int16_t age_4us = (int16_t)(uint16_t)(now_4us - rx_time[tail]);
        arrival_us[n] = now - (uint32_t)((int32_t)age_4us * 4);
        tail = (uint8_t)((tail + 1u) & (RX_RING - 1u));
        n++;
    }
    return n;
}

void uart_consume(uint8_t n)
{
    uint8_t tail = (uint8_t)((rx_tail + n) & (RX_RING - 1u));
    rx_tail = tail;
    if (tail != rx_head)
        return;
    /* Emptied: clear the event now rather than in one more pass (as uart_peek does). */
    uint8_t sreg = SREG;
    __asm__ __volatile__("cli" ::: "memory");
    if (tail == rx_head)
        GPIOR0 &= (uint8_t)~EV_RX;
    SREG = sreg;
}

uint8_t uart_take_lost_runs(void)
{
    if (!rx_overflows) /* a u8 read is atomic: the lock only when there is something */
        return 0;
    uint8_t sreg = SREG;
    __asm__ __volatile__("cli" ::: "memory");
    uint8_t runs = rx_lost_runs;
    rx_lost_runs = 0;
    omni_diag.rx_overflows += rx_overflows;
    rx_overflows = 0;
    SREG = sreg;
    return runs;
}

bool uart_rx_pending_locked(void)
{
    return rx_head != rx_tail;
}

uint16_t uart_tx_room(void *ctx)
{
    (void)ctx;
    return (uint16_t)(255u - (uint8_t)(tx_head - tx_tail));
}

bool uart_send_frame(void *ctx, const uint8_t *frame, uint8_t length)
{
    if (uart_tx_room(ctx) < length)
        return false;
    uint8_t head = tx_head;
    for (uint8_t i = 0; i < length; i++)
        tx_ring[head++] = frame[i];
    uint8_t sreg = SREG;
    __asm__ __volatile__("cli" ::: "memory");
    tx_head = head;
    UCSR0B |= _BV(UDRIE0); /* the ISR clears UDRIE0 when the ring is empty */
    SREG = sreg;
    return true;
}
