/*
 * crc.c - CRC-32 (IEEE, reflected) and CRC-8 (SAE J1850), nibble-table implementations.
 */
#include "crc.h"

#include <stddef.h>

/* CRC of each 4-bit value under the reflected polynomial 0xEDB88320:
 * crc32_nibble_table[n] = n shifted through 4 rounds of the bitwise CRC. */
static const uint32_t crc32_nibble_table[16] = {
    0x00000000u, 0x1DB71064u, 0x3B6E20C8u, 0x26D930ACu,
    0x76DC4190u, 0x6B6B51F4u, 0x4DB26158u, 0x5005713Cu,
    0xEDB88320u, 0xF00F9344u, 0xD6D6A3E8u, 0xCB61B38Cu,
    0x9B64C2B0u, 0x86D3D2D4u, 0xA00AE278u, 0xBDBDF21Cu,
};

uint32_t crc32_update(uint32_t crc, const void *data, uint32_t len)
{
    const uint8_t *p = (const uint8_t *)data;
    uint32_t c = ~crc; /* undo the previous final XOR to resume the register */

    for (uint32_t i = 0; i < len; i++) {
        c ^= p[i];
        c = (c >> 4) ^ crc32_nibble_table[c & 0x0Fu];
        c = (c >> 4) ^ crc32_nibble_table[c & 0x0Fu];
    }
    return ~c;
}

uint32_t crc32_compute(const void *data, uint32_t len)
{
    return crc32_update(0u, data, len);
}

/* CRC-8 of each 4-bit value n under the polynomial 0x1D (MSB first):
 * crc8_nibble_table[n] = n << 4 shifted through 4 rounds of the bitwise CRC. */
static const uint8_t crc8_nibble_table[16] = {
    0x00u, 0x1Du, 0x3Au, 0x27u, 0x74u, 0x69u, 0x4Eu, 0x53u,
    0xE8u, 0xF5u, 0xD2u, 0xCFu, 0x9Cu, 0x81u, 0xA6u, 0xBBu,
};

uint8_t crc8_update(uint8_t crc, const void *data, uint32_t len)
{
    const uint8_t *p = (const uint8_t *)data;
    uint32_t c = (uint32_t)crc ^ 0xFFu; /* undo the final XOR to resume the register */

    for (uint32_t i = 0; i < len; i++) {
        c ^= p[i];
        c = ((c << 4) & 0xF0u) ^ crc8_nibble_table[c >> 4];
        c = ((c << 4) & 0xF0u) ^ crc8_nibble_table[c >> 4];
    }
    return (uint8_t)(c ^ 0xFFu);
}
