/*
 * test_crc.c - CRC-32 against published check values and an independent
 * bit-by-bit reference.
 */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include <cmocka.h>

#include "crc.h"
#include "ref_crc32.h"

static void test_crc32_compute_check_string_cbf43926(void **state)
{
    (void)state;
    assert_int_equal(crc32_compute("123456789", 9), 0xCBF43926u);
}

static void test_crc32_compute_known_vectors_match(void **state)
{
    (void)state;
    /* zlib / PNG / Ethernet published values */
    assert_int_equal(crc32_compute("", 0), 0x00000000u);
    assert_int_equal(crc32_compute(NULL, 0), 0x00000000u);
    assert_int_equal(crc32_compute("a", 1), 0xE8B7BE43u);
    assert_int_equal(crc32_compute("abc", 3), 0x352441C2u);
    const char *fox = "The quick brown fox jumps over the lazy dog";
    assert_int_equal(crc32_compute(fox, (uint32_t)strlen(fox)), 0x414FA339u);
    uint8_t zeros[32] = {0};
    assert_int_equal(crc32_compute(zeros, sizeof zeros), 0x190A55ADu);
    uint8_t ones[32];
    memset(ones, 0xFF, sizeof ones);
    assert_int_equal(crc32_compute(ones, sizeof ones), 0xFF6CAB0Bu);
}

static void test_crc32_compute_every_byte_matches_reference(void **state)
{
    (void)state;
    for (unsigned b = 0; b < 256; b++) {
        uint8_t x = (uint8_t)b;
        assert_int_equal(crc32_compute(&x, 1), ref_crc32(&x, 1));
    }
}

static void test_crc32_update_chained_equals_whole(void **state)
{
    (void)state;
    uint8_t buf[300];
    uint32_t lcg = 12345u;
    for (size_t i = 0; i < sizeof buf; i++) {
        lcg = lcg * 1103515245u + 12345u;
        buf[i] = (uint8_t)(lcg >> 16);
    }
    uint32_t whole = crc32_compute(buf, sizeof buf);
    assert_int_equal(whole, ref_crc32(buf, sizeof buf));
    for (uint32_t split = 0; split <= sizeof buf; split += 7) {
        uint32_t c = crc32_update(0, buf, split);
        c = crc32_update(c, buf + split, (uint32_t)sizeof buf - split);
        assert_int_equal(c, whole);
    }
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_crc32_compute_check_string_cbf43926),
        cmocka_unit_test(test_crc32_compute_known_vectors_match),
        cmocka_unit_test(test_crc32_compute_every_byte_matches_reference),
        cmocka_unit_test(test_crc32_update_chained_equals_whole),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
