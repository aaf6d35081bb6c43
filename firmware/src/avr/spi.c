/* SPI master for the IMU (docs/firmware.md "IMU"): SCK D52 (PB1), MOSI D51 (PB2), MISO D50 (PB3),
 * chip select D53 (PB0, the SS pin: an output, so the SPI stays master). Mode 3, fosc/2 = 8 MHz
 * (the part takes up to 10 MHz): a byte is 1 us, polled (a 13-byte burst ~25 us, in the tick). */
#include <avr/io.h>

#include "hal.h"

#define IMU_CS_BIT PB0

void spi_init(void)
{
    PORTB |= _BV(IMU_CS_BIT); /* deselected before it becomes an output */
    DDRB |= _BV(IMU_CS_BIT) | _BV(PB1) | _BV(PB2);
    PORTB |= _BV(PB3); /* MISO pulled up: a missing part reads 0xFF, never floats */
    SPCR = _BV(SPE) | _BV(MSTR) | _BV(CPOL) | _BV(CPHA);
    SPSR = _BV(SPI2X);
}

void spi_xfer(uint8_t *buf, uint8_t n)
{
    PORTB &= (uint8_t)~_BV(IMU_CS_BIT);
    for (uint8_t i = 0; i < n; i++) {
        SPDR = buf[i];
        while (!(SPSR & _BV(SPIF))) {
        }
        buf[i] = SPDR;
    }
    PORTB |= _BV(IMU_CS_BIT);
}
