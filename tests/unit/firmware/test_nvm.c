/*
 * test_nvm.c - the two-slot parameter store through the fake HAL: round trip,
 * slot alternation, wrap-safe sequence numbers, corrupt and torn stores
 * (every possible byte count of a torn save), and the format documented in
 * nvm.h (images built here independently, with a bitwise CRC-32).
 */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include <cmocka.h>

#include "fake_hal.h"
#include "nvm.h"
#include "params.h"
#include "ref_crc32.h"

static hal_t hal;

static int setup(void **state)
{
    (void)state;
    fake_hal_init(&hal);
    return 0;
}

/* ---------------------------------------------------------------- helpers */

static void le32(uint8_t *b, uint32_t v)
{
    for (int i = 0; i < 4; i++) {
        b[i] = (uint8_t)(v >> (8 * i));
    }
}

static uint32_t rd32(const uint8_t *b)
{
    return (uint32_t)b[0] | (uint32_t)b[1] << 8 | (uint32_t)b[2] << 16 | (uint32_t)b[3] << 24;
}

/* Write a slot image straight into the fake's NVM, as nvm.h documents it. */
static void put_slot(uint32_t addr, uint32_t magic, uint32_t version, uint32_t count,
                     uint32_t seq, const int32_t *raw)
{
    uint8_t img[12 + 4 * PARAM_COUNT + 4];
    le32(&img[0], magic);
    img[4] = (uint8_t)version;
    img[5] = (uint8_t)(version >> 8);
    img[6] = (uint8_t)count;
    img[7] = (uint8_t)(count >> 8);
    le32(&img[8], seq);
    for (int i = 0; i < PARAM_COUNT; i++) {
        le32(&img[12 + 4 * i], (uint32_t)raw[i]);
    }
    le32(&img[12 + 4 * PARAM_COUNT], ref_crc32(img, 12 + 4 * PARAM_COUNT));
    memcpy(&hal.nvm[addr], img, sizeof img);
}

static void put_good_slot(uint32_t addr, uint32_t seq, const params_t *p)
{
    put_slot(addr, 0x564E4444u, 1, PARAM_COUNT, seq, p->raw);
}

/* A non-default set, every value in range, distinct per tag. */
static void make_set(params_t *p, int tag)
{
    params_defaults(p);
    p->raw[PARAM_NODE_ID] = 10 + tag;
    p->raw[PARAM_WHEEL_RADIUS] = 40000 + tag;
    p->raw[PARAM_ENCODER_CPR] = 1000 + tag;
    p->raw[PARAM_MAX_LINEAR_SPEED] = 1000 + tag;
    p->raw[PARAM_SPEED_KP] = 700 + tag;
    p->raw[PARAM_CMD_TIMEOUT] = 500 + tag;
    p->raw[PARAM_HEARTBEAT_PERIOD] = 200 + tag;
}

static void assert_params_equal(const params_t *a, const params_t *b)
{
    for (int i = 0; i < PARAM_COUNT; i++) {
        assert_int_equal(a->raw[i], b->raw[i]);
    }
}

static void assert_loads(const params_t *want)
{
    params_t got;
    memset(&got, 0, sizeof got);
    assert_int_equal(nvm_load(&hal, &got), NVM_OK);
    assert_params_equal(&got, want);
}

static void assert_loads_defaults(void)
{
    params_t got, def;
    params_defaults(&def);
    memset(&got, 0, sizeof got);
    assert_int_equal(nvm_load(&hal, &got), NVM_DEFAULTS);
    assert_params_equal(&got, &def);
}

/* ---------------------------------------------------------------- tests */

/* The fault injection the torn-save tests rely on: exactly the first n bytes
 * land, the crossing write fails, later writes fail and write nothing. */
static void test_hal_nvm_write_fail_after_n_prefix_lands(void **state)
{
    (void)state;
    const uint8_t src[8] = {1, 2, 3, 4, 5, 6, 7, 8};
    fake_hal_nvm_fail_after(&hal, 5);
    assert_true(hal_nvm_write(&hal, 100, src, 2));   /* 2 of 5 */
    assert_false(hal_nvm_write(&hal, 200, src, 8));  /* 3 more land, then torn */
    assert_memory_equal(&hal.nvm[100], src, 2);
    assert_memory_equal(&hal.nvm[200], src, 3);
    for (int i = 3; i < 8; i++) {
        assert_int_equal(hal.nvm[200 + i], FAKE_HAL_NVM_ERASED);
    }
    assert_false(hal_nvm_write(&hal, 300, src, 1));  /* power gone */
    assert_int_equal(hal.nvm[300], FAKE_HAL_NVM_ERASED);
    assert_int_equal(hal.nvm_bytes_written, 5);
    fake_hal_nvm_fail_never(&hal);
    assert_true(hal_nvm_write(&hal, 300, src, 8));
    assert_memory_equal(&hal.nvm[300], src, 8);
    /* out of range: refused, nothing written */
    assert_false(hal_nvm_write(&hal, FAKE_HAL_NVM_SIZE - 4, src, 8));
    assert_int_equal(hal.nvm[FAKE_HAL_NVM_SIZE - 4], FAKE_HAL_NVM_ERASED);
    uint8_t buf[8];
    assert_false(hal_nvm_read(&hal, FAKE_HAL_NVM_SIZE - 4, buf, 8));
    assert_true(hal_nvm_read(&hal, FAKE_HAL_NVM_SIZE - 8, buf, 8));
}

static void test_nvm_load_empty_store_defaults(void **state)
{
    (void)state;
    assert_loads_defaults();
    memset(hal.nvm, 0x00, sizeof hal.nvm); /* a zeroed store is empty too */
    assert_loads_defaults();
}

static void test_nvm_save_then_load_round_trip(void **state)
{
    (void)state;
    params_t a;
    make_set(&a, 1);
    assert_int_equal(nvm_save(&hal, &a), NVM_OK);
    assert_loads(&a);
}

static void test_nvm_save_format_matches_header(void **state)
{
    (void)state;
    params_t a;
    make_set(&a, 2);
    assert_int_equal(nvm_save(&hal, &a), NVM_OK);
    assert_int_equal(NVM_SLOT_SIZE, 12 + 4 * PARAM_COUNT + 4);
    const uint8_t *s = &hal.nvm[NVM_SLOT_A_ADDR];
    assert_memory_equal(s, "DDNV", 4);
    assert_int_equal(s[4] | s[5] << 8, 1);
    assert_int_equal(s[6] | s[7] << 8, PARAM_COUNT);
    assert_int_equal(rd32(&s[8]), 1);
    for (int i = 0; i < 16; i++) {
        assert_int_equal((int32_t)rd32(&s[12 + 4 * i]), a.raw[i]);
    }
    assert_int_equal(rd32(&s[12 + 4 * PARAM_COUNT]), ref_crc32(s, 12 + 4 * PARAM_COUNT));
    /* slot B untouched */
    for (uint32_t i = 0; i < NVM_SLOT_SIZE; i++) {
        assert_int_equal(hal.nvm[NVM_SLOT_B_ADDR + i], FAKE_HAL_NVM_ERASED);
    }
}

static void test_nvm_save_alternates_slots_seq_increments(void **state)
{
    (void)state;
    params_t p;
    for (int k = 1; k <= 5; k++) {
        make_set(&p, k);
        assert_int_equal(nvm_save(&hal, &p), NVM_OK);
        uint32_t addr = (k % 2 == 1) ? NVM_SLOT_A_ADDR : NVM_SLOT_B_ADDR;
        assert_int_equal(rd32(&hal.nvm[addr + 8]), (uint32_t)k);
        assert_loads(&p);
    }
}

static void test_nvm_load_higher_seq_wins(void **state)
{
    (void)state;
    params_t a, b;
    make_set(&a, 1);
    make_set(&b, 2);
    put_good_slot(NVM_SLOT_A_ADDR, 7, &a);
    put_good_slot(NVM_SLOT_B_ADDR, 8, &b);
    assert_loads(&b);
    put_good_slot(NVM_SLOT_A_ADDR, 9, &a);
    assert_loads(&a);
}

static void test_nvm_load_seq_wrap_newer_wins(void **state)
{
    (void)state;
    params_t a, b;
    make_set(&a, 1);
    make_set(&b, 2);
    /* 0 follows 0xFFFFFFFF */
    put_good_slot(NVM_SLOT_A_ADDR, 0xFFFFFFFFu, &a);
    put_good_slot(NVM_SLOT_B_ADDR, 0u, &b);
    assert_loads(&b);
    /* and the next save goes to A with seq 1 */
    params_t c;
    make_set(&c, 3);
    assert_int_equal(nvm_save(&hal, &c), NVM_OK);
    assert_int_equal(rd32(&hal.nvm[NVM_SLOT_A_ADDR + 8]), 1u);
    assert_loads(&c);
    /* 0x80000001 is newer than 2 only across the wrap the other way round:
     * (2 - 0x80000001) mod 2^32 = 0x80000001 >= 2^31, so 0x80000001 wins */
    put_good_slot(NVM_SLOT_A_ADDR, 2u, &a);
    put_good_slot(NVM_SLOT_B_ADDR, 0x80000001u, &b);
    assert_loads(&b);
    put_good_slot(NVM_SLOT_B_ADDR, 0x80000003u, &b);
    assert_loads(&a);
}

static void test_nvm_save_on_wrap_seq_wraps_to_zero(void **state)
{
    (void)state;
    params_t a, b;
    make_set(&a, 1);
    put_good_slot(NVM_SLOT_B_ADDR, 0xFFFFFFFFu, &a);
    make_set(&b, 2);
    assert_int_equal(nvm_save(&hal, &b), NVM_OK);
    assert_int_equal(rd32(&hal.nvm[NVM_SLOT_A_ADDR + 8]), 0u);
    assert_loads(&b);
}

static void test_nvm_load_bit_flip_in_newest_loads_older(void **state)
{
    (void)state;
    params_t a, b;
    make_set(&a, 1);
    make_set(&b, 2);
    for (uint32_t byte = 0; byte < NVM_SLOT_SIZE; byte++) {
        put_good_slot(NVM_SLOT_A_ADDR, 1, &a);
        put_good_slot(NVM_SLOT_B_ADDR, 2, &b);
        hal.nvm[NVM_SLOT_B_ADDR + byte] ^= (uint8_t)(1u << (byte % 8));
        assert_loads(&a);
        /* both corrupt: defaults */
        hal.nvm[NVM_SLOT_A_ADDR + byte] ^= 0x80u;
        assert_loads_defaults();
    }
}

static void test_nvm_load_good_crc_value_out_of_range_slot_invalid(void **state)
{
    (void)state;
    params_t a, b;
    make_set(&a, 1);
    make_set(&b, 2);
    for (int i = 0; i < 15; i++) {
        const param_desc_t *d = params_desc((uint32_t)i);
        const int32_t bad[] = {d->min_raw - 1, d->max_raw + 1};
        for (int k = 0; k < 2; k++) {
            params_t c = b;
            c.raw[i] = bad[k];
            put_good_slot(NVM_SLOT_A_ADDR, 1, &a);
            put_good_slot(NVM_SLOT_B_ADDR, 2, &c);
            assert_loads(&a);
            /* alone: defaults */
            memset(&hal.nvm[NVM_SLOT_A_ADDR], 0xFF, NVM_SLOT_SIZE);
            assert_loads_defaults();
        }
    }
}

static void test_nvm_load_wrong_header_good_crc_invalid(void **state)
{
    (void)state;
    params_t a;
    make_set(&a, 1);
    put_slot(NVM_SLOT_A_ADDR, 0x564E4445u, 1, PARAM_COUNT, 1, a.raw); /* magic */
    assert_loads_defaults();
    put_slot(NVM_SLOT_A_ADDR, 0x564E4444u, 2, PARAM_COUNT, 1, a.raw); /* format version */
    assert_loads_defaults();
    put_slot(NVM_SLOT_A_ADDR, 0x564E4444u, 1, PARAM_COUNT - 1, 1, a.raw); /* count */
    assert_loads_defaults();
    put_slot(NVM_SLOT_A_ADDR, 0x564E4444u, 1, PARAM_COUNT, 1, a.raw);
    assert_loads(&a);
}

static void test_nvm_load_read_only_from_build_not_store(void **state)
{
    (void)state;
    params_t a;
    make_set(&a, 1);
    params_t stored = a;
    stored.raw[PARAM_FIRMWARE_VERSION] = 0x000903; /* an older build's version */
    put_good_slot(NVM_SLOT_A_ADDR, 1, &stored);
    assert_loads(&a); /* a holds this build's 0x000100 */
    stored.raw[PARAM_FIRMWARE_VERSION] = -5;         /* even out of its range */
    put_good_slot(NVM_SLOT_A_ADDR, 1, &stored);
    assert_loads(&a);
}

static void test_nvm_load_read_error_defaults(void **state)
{
    (void)state;
    params_t a;
    make_set(&a, 1);
    assert_int_equal(nvm_save(&hal, &a), NVM_OK);
    hal.nvm_read_fail = true;
    assert_loads_defaults();
    hal.nvm_read_fail = false;
    assert_loads(&a);
}

static void test_nvm_save_read_back_fails_io_error(void **state)
{
    (void)state;
    params_t a;
    make_set(&a, 1);
    hal.nvm_read_fail = true;
    assert_int_equal(nvm_save(&hal, &a), NVM_ERR_IO);
}

static void test_nvm_save_invalid_params_nothing_written(void **state)
{
    (void)state;
    params_t a;
    make_set(&a, 1);
    a.raw[PARAM_ODOM_PERIOD] = 0; /* below min 1 */
    assert_int_equal(nvm_save(&hal, &a), NVM_ERR_INVALID);
    assert_int_equal(hal.nvm_bytes_written, 0);
    assert_int_equal(hal.nvm_write_calls, 0);
}

static void test_nvm_small_store_size_error_and_defaults(void **state)
{
    (void)state;
    params_t a;
    make_set(&a, 1);
    hal.nvm_size = NVM_SIZE_MIN - 1;
    assert_int_equal(nvm_save(&hal, &a), NVM_ERR_SIZE);
    assert_loads_defaults();
    hal.nvm_size = NVM_SIZE_MIN;
    assert_int_equal(nvm_save(&hal, &a), NVM_OK);
    assert_int_equal(nvm_save(&hal, &a), NVM_OK); /* slot B, the last byte of the store */
    assert_loads(&a);
}

/*
 * A save torn after every possible byte count n, from a given store image:
 * the save fails (n < the bytes a save writes) and the old set loads, exactly;
 * n >= those: the save succeeds and the new set loads. Either way the next
 * untorn save repairs the store and loads.
 */
static void torn_save_every_byte(const uint8_t *base, const params_t *old_set,
                                 const params_t *new_set)
{
    for (uint32_t n = 0; n <= NVM_SAVE_WRITE_BYTES + 4; n++) {
        memcpy(hal.nvm, base, FAKE_HAL_NVM_SIZE);
        fake_hal_nvm_fail_after(&hal, n);
        nvm_result_t r = nvm_save(&hal, new_set);
        fake_hal_nvm_fail_never(&hal);
        if (n < NVM_SAVE_WRITE_BYTES) {
            assert_int_equal(r, NVM_ERR_IO);
            if (old_set != NULL) {
                assert_loads(old_set);
            } else {
                assert_loads_defaults();
            }
        } else {
            assert_int_equal(r, NVM_OK);
            assert_loads(new_set);
        }
        /* repair */
        params_t third;
        make_set(&third, 9);
        assert_int_equal(nvm_save(&hal, &third), NVM_OK);
        assert_loads(&third);
        /* and a torn save after the repair still keeps the repaired set */
        fake_hal_nvm_fail_after(&hal, n % NVM_SAVE_WRITE_BYTES);
        assert_int_equal(nvm_save(&hal, new_set), NVM_ERR_IO);
        fake_hal_nvm_fail_never(&hal);
        assert_loads(&third);
    }
}

static void test_nvm_save_torn_every_byte_empty_store_defaults(void **state)
{
    (void)state;
    static uint8_t base[FAKE_HAL_NVM_SIZE];
    params_t b;
    make_set(&b, 2);
    memcpy(base, hal.nvm, sizeof base);
    torn_save_every_byte(base, NULL, &b);
}

static void test_nvm_save_torn_every_byte_one_slot_old_set(void **state)
{
    (void)state;
    static uint8_t base[FAKE_HAL_NVM_SIZE];
    params_t a, b;
    make_set(&a, 1);
    make_set(&b, 2);
    assert_int_equal(nvm_save(&hal, &a), NVM_OK); /* A, seq 1; the save goes to B */
    memcpy(base, hal.nvm, sizeof base);
    torn_save_every_byte(base, &a, &b);
}

static void test_nvm_save_torn_every_byte_two_slots_old_set(void **state)
{
    (void)state;
    static uint8_t base[FAKE_HAL_NVM_SIZE];
    params_t a, b, c;
    make_set(&a, 1);
    make_set(&b, 2);
    make_set(&c, 3);
    /* both slots hold sets; the save overwrites the older (A) */
    assert_int_equal(nvm_save(&hal, &a), NVM_OK);
    assert_int_equal(nvm_save(&hal, &b), NVM_OK);
    memcpy(base, hal.nvm, sizeof base);
    torn_save_every_byte(base, &b, &c);
    /* and with B the older */
    memcpy(hal.nvm, base, sizeof base);
    assert_int_equal(nvm_save(&hal, &c), NVM_OK); /* A seq 3 */
    memcpy(base, hal.nvm, sizeof base);
    torn_save_every_byte(base, &c, &a);
}

static void test_nvm_save_torn_same_values_old_or_new(void **state)
{
    (void)state;
    /* Saving a set equal to the one in the target slot: a torn save leaves a
     * slot that differs from both images only in sequence number and CRC. */
    static uint8_t base[FAKE_HAL_NVM_SIZE];
    params_t a, b;
    make_set(&a, 1);
    make_set(&b, 2);
    assert_int_equal(nvm_save(&hal, &a), NVM_OK); /* A seq 1 */
    assert_int_equal(nvm_save(&hal, &b), NVM_OK); /* B seq 2 */
    memcpy(base, hal.nvm, sizeof base);
    for (uint32_t n = 0; n < NVM_SLOT_SIZE; n++) {
        memcpy(hal.nvm, base, sizeof base);
        fake_hal_nvm_fail_after(&hal, n);
        assert_int_equal(nvm_save(&hal, &a), NVM_ERR_IO); /* into A, same values, seq 3 */
        fake_hal_nvm_fail_never(&hal);
        assert_loads(&b);
    }
}

int main(void)
{
#define T(f) cmocka_unit_test_setup_teardown(f, setup, NULL)
    const struct CMUnitTest tests[] = {
        T(test_hal_nvm_write_fail_after_n_prefix_lands),
        T(test_nvm_load_empty_store_defaults),
        T(test_nvm_save_then_load_round_trip),
        T(test_nvm_save_format_matches_header),
        T(test_nvm_save_alternates_slots_seq_increments),
        T(test_nvm_load_higher_seq_wins),
        T(test_nvm_load_seq_wrap_newer_wins),
        T(test_nvm_save_on_wrap_seq_wraps_to_zero),
        T(test_nvm_load_bit_flip_in_newest_loads_older),
        T(test_nvm_load_good_crc_value_out_of_range_slot_invalid),
        T(test_nvm_load_wrong_header_good_crc_invalid),
        T(test_nvm_load_read_only_from_build_not_store),
        T(test_nvm_load_read_error_defaults),
        T(test_nvm_save_read_back_fails_io_error),
        T(test_nvm_save_invalid_params_nothing_written),
        T(test_nvm_small_store_size_error_and_defaults),
        T(test_nvm_save_torn_every_byte_empty_store_defaults),
        T(test_nvm_save_torn_every_byte_one_slot_old_set),
        T(test_nvm_save_torn_every_byte_two_slots_old_set),
        T(test_nvm_save_torn_same_values_old_or_new),
    };
#undef T
    return cmocka_run_group_tests(tests, NULL, NULL);
}
