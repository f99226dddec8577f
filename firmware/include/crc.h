/*
 * crc.h - CRC-8 SAE J1850 (E2E protection, below) and CRC-32 (IEEE 802.3: polynomial 0x04C11DB7, reflected 0xEDB88320,
 * initial value and final XOR 0xFFFFFFFF), as zlib's crc32(), Ethernet and
 * PNG compute it. Check value: "123456789" -> 0xCBF43926.
 *
 * Implemented with a 16-entry (64-byte) nibble table: small enough for a
 * Cortex-M0+, about 8x faster than bit-by-bit.
 */
#ifndef DDRIVE_CRC_H
#define DDRIVE_CRC_H

#include <stdint.h>

/* Extend a finished CRC-32 `crc` over len more bytes at data and return the
 * finished CRC-32 of the whole: start with crc = 0 (the CRC of no bytes), so
 * crc32_update(crc32_update(0, a, n), b, m) equals the CRC of a followed by b.
 * data may be NULL when len is 0. Pure; safe in interrupt context. */
uint32_t crc32_update(uint32_t crc, const void *data, uint32_t len);

/* CRC-32 of len bytes at data: crc32_update(0, data, len). */
uint32_t crc32_compute(const void *data, uint32_t len);

/* CRC-8 SAE J1850 (as AUTOSAR's Crc_CalculateCRC8): polynomial 0x1D, not
 * reflected, initial value 0xFF, final XOR 0xFF. Check value: "123456789" ->
 * 0x4B. Extend a finished CRC over len more bytes: start with crc = 0x00 (the
 * CRC of no bytes), so crc8_update(crc8_update(0, a, n), b, m) is the CRC of a
 * followed by b. 16-byte nibble table. Pure; safe in interrupt context. */
uint8_t crc8_update(uint8_t crc, const void *data, uint32_t len);

#endif /* DDRIVE_CRC_H */
