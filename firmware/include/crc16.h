/* CRC-16/CCITT-FALSE of the protocol (poly 0x1021, init 0xFFFF, no reflection, no final xor). */
#ifndef OMNI_CRC16_H
#define OMNI_CRC16_H

#include <stddef.h>
#include <stdint.h>

#define CRC16_INIT 0xFFFFu

uint16_t crc16_update(uint16_t crc, uint8_t byte);
uint16_t crc16(const uint8_t *data, size_t n);
/* Copies n bytes from src to dst and returns the CRC carried on over them (a frame's payload
 * into the frame: one pass over the bytes, not a copy and then the CRC). */
uint16_t crc16_copy(uint16_t crc, uint8_t *dst, const uint8_t *src, uint8_t n);

#endif
