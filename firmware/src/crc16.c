#include "crc16.h"

/* Byte-at-a-time form of the 0x1021 polynomial without a table: the byte is folded into the
 * high half, then the three taps (x^12, x^5, x^0) are applied to the top nibble twice. */
uint16_t crc16_update(uint16_t crc, uint8_t byte)
{
    /* unsigned arithmetic throughout: on the AVR a promoted uint16_t is a 16-bit signed int,
     * whose left shifts could overflow. */
    unsigned c = (unsigned)((crc >> 8) | ((unsigned)crc << 8)) & 0xFFFFu;
    c ^= byte;
    c ^= (c & 0xFFu) >> 4;
    c ^= (c << 12) & 0xFFFFu;
    c ^= ((c & 0xFFu) << 5) & 0xFFFFu;
    return (uint16_t)c;
}

uint16_t crc16(const uint8_t *data, size_t n)
{
    uint16_t crc = CRC16_INIT;
    while (n--)
        crc = crc16_update(crc, *data++);
    return crc;
}
