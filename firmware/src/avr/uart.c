/* USART0, 115200 8N1: received bytes go into a ring from the RX ISR, each with its arrival time
 * (so the 20 ms inter-byte timeout is measured between arrivals, not between main-loop reads);
 * frames to send go into a ring drained by the data-register-empty ISR. Each ring index has one
 * writer, and a u8 access is atomic on the AVR. */
#include <avr/interrupt.h>
#include <avr/io.h>

#include "hal.h"
#include "pins.h"

#define RX_RING 128u /* 11 ms of input at 115200; a main-loop pass takes < 2 ms */
static uint8_t rx_ring[RX_RING];
static uint16_t rx_time[RX_RING];          /* arrival, board time / 4 us, low 16 bits */
static volatile uint8_t rx_head, rx_tail; /* head: ISR writes; tail: main loop */
static volatile uint8_t rx_lost_runs;     /* runs of bytes lost, not yet taken (ISR counts) */
static bool rx_losing;                    /* the ISR is inside a run of lost bytes */
static uint8_t tx_ring[256];
static volatile uint8_t tx_head, tx_tail; /* head: main loop; tail: ISR */

ISR(USART0_RX_vect)
{
    uint8_t status = UCSR0A;
    uint8_t byte = UDR0;
    if (status & _BV(DOR0)) { /* the USART lost a byte before this one */
        omni_diag.rx_overflows++;
        if (!rx_losing && rx_lost_runs < 255u)
            rx_lost_runs++;
    }
    uint8_t head = rx_head;
    uint8_t next = (uint8_t)((head + 1u) % RX_RING);
    if (next == rx_tail) {
        omni_diag.rx_overflows++;
        if (!rx_losing && rx_lost_runs < 255u)
            rx_lost_runs++;
        rx_losing = true;
        return;
    }
    rx_losing = false;
    rx_ring[head] = byte;
    rx_time[head] = (uint16_t)(clock_us_locked() >> 2);
    rx_head = next;
    GPIOR0 |= EV_RX;
}

ISR(USART0_UDRE_vect)
{
    uint8_t tail = tx_tail;
    if (tail == tx_head) {
        UCSR0B &= (uint8_t)~_BV(UDRIE0);
        return;
    }
    UDR0 = tx_ring[tail];
    tx_tail = (uint8_t)(tail + 1u);
}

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

bool uart_getc(uint8_t *byte, uint32_t now, uint32_t *arrival_us)
{
    uint8_t tail = rx_tail;
    if (tail == rx_head) {
        /* Seen empty: clear the event, unless a byte came in just now (hence the lock). */
        uint8_t sreg = SREG;
        __asm__ __volatile__("cli" ::: "memory");
        if (rx_tail == rx_head)
            GPIOR0 &= (uint8_t)~EV_RX;
        SREG = sreg;
        return false;
    }
    *byte = rx_ring[tail];
    /* The full arrival time from a recent `now` and the 16-bit stamp, as a signed age: the byte
     * is at most a few ms old, or arrived just after `now` was read (a negative age). */
    int16_t age_4us = (int16_t)(uint16_t)((uint16_t)(now >> 2) - rx_time[tail]);
    *arrival_us = now - (uint32_t)((int32_t)age_4us * 4);
    rx_tail = (uint8_t)((tail + 1u) % RX_RING);
    return true;
}

uint8_t uart_take_lost_runs(void)
{
    uint8_t sreg = SREG;
    __asm__ __volatile__("cli" ::: "memory");
    uint8_t runs = rx_lost_runs;
    rx_lost_runs = 0;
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
