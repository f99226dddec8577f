/* ref_crc32.h - the reference CRC-32 the tests check firmware/src/crc.c and
 * the NVM images against: bitwise, reflected, straight from the definition
 * (poly 0xEDB88320, init and final xor all ones; docs/firmware.md). Kept apart
 * from the table-driven firmware code on purpose, so the two can disagree. */
#ifndef DDRIVE_TESTS_REF_CRC32_H
#define DDRIVE_TESTS_REF_CRC32_H

#include <stddef.h>
#include <stdint.h>

static inline uint32_t ref_crc32(const uint8_t *p, size_t n)
{
    uint32_t c = 0xFFFFFFFFu;
    for (size_t i = 0; i < n; i++) {
        c ^= p[i];
        for (int k = 0; k < 8; k++) {
            c = (c & 1u) ? (c >> 1) ^ 0xEDB88320u : c >> 1;
        }
    }
    return ~c;
}

#endif /* DDRIVE_TESTS_REF_CRC32_H */
