#include "crc16.h"

/* Byte-at-a-time form of the 0x1021 polynomial without a table: the byte is folded into the
 * high half, then the three taps (x^12, x^5, x^0) are applied to the top nibble twice. */
uint16_t crc16_update(uint16_t crc, uint8_t byte)
{
    crc = (uint16_t)((crc >> 8) | (crc << 8));
    crc ^= byte;
    crc ^= (uint16_t)((crc & 0xFFu) >> 4);
    crc ^= (uint16_t)(crc << 12);
    crc ^= (uint16_t)((crc & 0xFFu) << 5);
    return crc;
}

uint16_t crc16(const uint8_t *data, size_t n)
{
    uint16_t crc = CRC16_INIT;
    while (n--)
        crc = crc16_update(crc, *data++);
    return crc;
}
