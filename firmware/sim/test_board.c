/*
 * test_board: a tiny AVR program that checks the simavr harness itself, without the firmware.
 * Same pins as the firmware (FIRMWARE-DESIGN.md): x4 quadrature decoding on INT0..INT5 (any
 * edge), Timer4 PWM mode 10 (TOP = ICR4 = 400) on OC4A/B/C, DIR on PA0..PA2, EN on PA3,
 * USART0 at 115200 (U2X0, UBRR0 = 16). Sleeps (idle) whenever it has nothing to do.
 * Line protocol on USART0, 4-byte commands:
 *   'P' d1 d2 d3   set duties, signed percent (-100..100): DIR from the sign, EN high
 *   'C' x x x      reply 'c' + three int32 little-endian counts + u16 table errors
 *   'W' x x x      hang with the watchdog on (15 ms): the chip resets itself
 *   'S' n0 n1 x    send n = n0 + 256 n1 bytes 0x55 back to back (the link's byte rate)
 * Any other command is ignored (a stream of them measures the receive rate).
 */
#include <avr/interrupt.h>
#include <avr/io.h>
#include <avr/sleep.h>
#include <avr/wdt.h>
#include <stdint.h>

static volatile int32_t counts[3];
static volatile uint16_t errors;
static volatile uint8_t last_ab[3];
static volatile uint8_t rx_buf[4];
static volatile uint8_t rx_n;
static volatile uint8_t command_ready;

/* (old AB << 2 | new AB) -> step; A leads B when counting up: 00 -> 10 -> 11 -> 01 */
static const int8_t step_table[16] = {0, -1, 1, 2, 1, 0, 2, -1, -1, 2, 0, 1, 2, 1, -1, 0};

static inline void decode(uint8_t w, uint8_t ab)
{
    int8_t s = step_table[(last_ab[w] << 2) | ab];
    last_ab[w] = ab;
    if (s == 2)
        errors++;
    else
        counts[w] += s;
}

static inline uint8_t ab_wheel0(void) { return ((PINE >> 4) & 1) << 1 | ((PINE >> 5) & 1); }
static inline uint8_t ab_wheel1(void) { return ((PIND >> 0) & 1) << 1 | ((PIND >> 1) & 1); }
static inline uint8_t ab_wheel2(void) { return ((PIND >> 2) & 1) << 1 | ((PIND >> 3) & 1); }

ISR(INT4_vect) { decode(0, ab_wheel0()); }
ISR(INT5_vect, ISR_ALIASOF(INT4_vect));
ISR(INT0_vect) { decode(1, ab_wheel1()); }
ISR(INT1_vect, ISR_ALIASOF(INT0_vect));
ISR(INT2_vect) { decode(2, ab_wheel2()); }
ISR(INT3_vect, ISR_ALIASOF(INT2_vect));

ISR(USART0_RX_vect)
{
    uint8_t b = UDR0;
    if (command_ready)
        return;
    rx_buf[rx_n++] = b;
    if (rx_n == 4) {
        rx_n = 0;
        command_ready = 1;
    }
}

static void put(uint8_t b)
{
    while (!(UCSR0A & (1 << UDRE0)))
        ;
    UDR0 = b;
}

static void set_duty(uint8_t w, int8_t percent)
{
    volatile uint16_t *ocr[3] = {&OCR4A, &OCR4B, &OCR4C};
    if (percent > 100)
        percent = 100;
    if (percent < -100)
        percent = -100;
    uint16_t mag = (uint16_t)(percent < 0 ? -percent : percent) * 4;
    *ocr[w] = mag;
    if (percent >= 0)
        PORTA |= (uint8_t)(1 << w);
    else
        PORTA &= (uint8_t)~(1 << w);
}

int main(void)
{
    MCUSR = 0; /* after a watchdog reset WDE stays on until WDRF is cleared */
    wdt_disable();
    UCSR0A = 1 << U2X0; /* before UBRR0, as the firmware does (docs/firmware-sim.md) */
    UCSR0C = (1 << UCSZ01) | (1 << UCSZ00);
    UBRR0 = 16;
    UCSR0B = (1 << RXEN0) | (1 << TXEN0) | (1 << RXCIE0);
    DDRA = 0x0F;
    PORTA = 0x08;
    DDRH = (1 << PH3) | (1 << PH4) | (1 << PH5);
    ICR4 = 400;
    TCCR4A = (1 << COM4A1) | (1 << COM4B1) | (1 << COM4C1) | (1 << WGM41);
    TCCR4B = (1 << WGM43) | (1 << CS40);
    last_ab[0] = ab_wheel0();
    last_ab[1] = ab_wheel1();
    last_ab[2] = ab_wheel2();
    EICRA = 0x55; /* INT0..3 any edge */
    EICRB = 0x05; /* INT4..5 any edge */
    EIMSK = 0x3F;
    set_sleep_mode(SLEEP_MODE_IDLE);
    sei();
    for (;;) {
        cli();
        if (!command_ready) {
            sleep_enable();
            sei();
            sleep_cpu();
            sleep_disable();
            continue;
        }
        sei();
        uint8_t c = rx_buf[0];
        if (c == 'P') {
            for (uint8_t w = 0; w < 3; w++)
                set_duty(w, (int8_t)rx_buf[1 + w]);
        } else if (c == 'W') {
            wdt_enable(WDTO_15MS);
            for (;;) {
            }
        } else if (c == 'S') {
            uint16_t n = (uint16_t)(rx_buf[1] | (uint16_t)rx_buf[2] << 8);
            while (n--)
                put(0x55);
        } else if (c == 'C') {
            int32_t snap[3];
            uint16_t err;
            cli();
            for (uint8_t w = 0; w < 3; w++)
                snap[w] = counts[w];
            err = errors;
            sei();
            put('c');
            for (uint8_t w = 0; w < 3; w++)
                for (uint8_t k = 0; k < 4; k++)
                    put((uint8_t)((uint32_t)snap[w] >> (8 * k)));
            put((uint8_t)err);
            put((uint8_t)(err >> 8));
        }
        command_ready = 0;
    }
}
