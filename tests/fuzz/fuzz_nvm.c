/*
 * fuzz_nvm.c - libFuzzer target: the parameter store (nvm.h) loaded from
 * arbitrary bytes, then saved over, torn and repaired.
 *
 * Input (all multi-byte fields little-endian; a short input leaves the rest
 * zero, and the store erased):
 *
 *   offset  size  field
 *   0       1     flags: bits 0-2 store size (0..5: FAKE_HAL_NVM_SIZE, 6:
 *                 NVM_SIZE_MIN, 7: NVM_SIZE_MIN - 1, too small); bit 3: the
 *                 first load runs with every NVM read failing; bit 4 (5):
 *                 before anything else, slot A's (B's) CRC field is set to the
 *                 CRC-32 of its bytes, so that mutated values and headers
 *                 reach the checks behind the CRC
 *   1       1     tear: < NVM_SAVE_WRITE_BYTES: a save torn after that many bytes
 *                 (power lost) precedes the complete save; else none
 *   2       1     k (mod PARAM_COUNT): the index an invalid save puts out of
 *                 range
 *   3       64    the set to save: PARAM_COUNT int32, each folded into its
 *                 table range (min + u mod (max - min + 1))
 *   67      ...   the store's contents, up to FAKE_HAL_NVM_SIZE bytes
 *
 * Invariants (abort() on a violation, after a line on stderr saying which):
 *   - nvm_load returns NVM_OK or NVM_DEFAULTS, never anything else; every
 *     value it loads is in range (params_value_in_range and the table's
 *     min/max); NVM_DEFAULTS means exactly params_defaults(); the read-only
 *     firmware_version is always the build's; a load writes nothing and
 *     leaves the store as it was; a failing read gives NVM_DEFAULTS;
 *   - the result and the set agree with a reference loader written here from
 *     nvm.h's format alone (bitwise CRC-32, its own range checks);
 *   - a save of an invalid set returns NVM_ERR_INVALID and writes nothing;
 *     with a store below NVM_SIZE_MIN every save returns NVM_ERR_SIZE;
 *   - a torn save returns NVM_ERR_IO, changes no byte outside the older slot,
 *     and the next load gives either the previous result or the new set,
 *     never a mix, unless the bytes the tear left in that slot pass CRC-32
 *     (then that slot loads, as the reference loader says): the fuzzer builds
 *     such a store in seconds (it patches CRCs from its comparison traces),
 *     a real one has a 2^-32 chance per torn save. -DFUZZ_NVM_STRICT_TEAR=1
 *     makes a mix fail even then, for a store format that rules it out;
 *   - a complete save of a valid set returns NVM_OK, changes only the older
 *     slot, and the next load returns that set (firmware_version: the build's).
 */
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fake_hal.h"
#include "nvm.h"
#include "params.h"
#include "ref_crc32.h"

#define IN_FLAGS 0u
#define IN_TEAR 1u
#define IN_BAD_INDEX 2u
#define IN_SET 3u
#define IN_STORE (IN_SET + 4u * (uint32_t)PARAM_COUNT)

/* 1: a torn save must load the old or the new set, even when the stale bytes
 * of the torn slot were made to pass CRC-32: nvm_save writes the magic last,
 * after zeroing it, so a torn slot never has a valid magic. */
#ifndef FUZZ_NVM_STRICT_TEAR
#define FUZZ_NVM_STRICT_TEAR 1
#endif

#define CHECK(cond, ...)                                          \
    do {                                                          \
        if (!(cond)) {                                            \
            fprintf(stderr, "fuzz_nvm: invariant failed: %s: ", #cond); \
            fprintf(stderr, __VA_ARGS__);                         \
            fprintf(stderr, "\n");                                \
            abort();                                              \
        }                                                         \
    } while (0)

/* ---------------------------------------------------------------- reference loader */

static uint32_t rd16(const uint8_t *b)
{
    return (uint32_t)b[0] | (uint32_t)b[1] << 8;
}

static uint32_t rd32(const uint8_t *b)
{
    return (uint32_t)b[0] | (uint32_t)b[1] << 8 | (uint32_t)b[2] << 16 | (uint32_t)b[3] << 24;
}

static int32_t i32_of(uint32_t u)
{
    int32_t v;
    memcpy(&v, &u, sizeof v); /* two's complement bit pattern */
    return v;
}

typedef struct {
    bool valid;
    uint32_t seq;
    int32_t raw[PARAM_COUNT];
} ref_slot_t;

static void ref_slot(const hal_t *hal, uint32_t addr, ref_slot_t *s)
{
    const uint8_t *img = &hal->nvm[addr];
    const uint32_t crc_off = NVM_SLOT_SIZE - 4u;

    s->valid = false;
    if (rd32(&img[0]) != NVM_MAGIC || rd16(&img[4]) != NVM_FORMAT_VERSION ||
        rd16(&img[6]) != (uint32_t)PARAM_COUNT || rd32(&img[crc_off]) != ref_crc32(img, crc_off)) {
        return;
    }
    for (uint32_t i = 0; i < (uint32_t)PARAM_COUNT; i++) {
        const param_desc_t *d = params_desc(i);
        int32_t v = i32_of(rd32(&img[NVM_SLOT_HEADER_SIZE + 4u * i]));
        if (params_access(i) == PARAM_ACCESS_READ_ONLY) {
            v = d->default_raw; /* "whatever the slot says" (nvm.h) */
        } else if (v < d->min_raw || v > d->max_raw) {
            return;
        }
        s->raw[i] = v;
    }
    s->seq = rd32(&img[8]);
    s->valid = true;
}

/* Reference load: result, set, and which slot holds the newest valid set
 * (0 A, 1 B, -1 none). */
static nvm_result_t ref_load(const hal_t *hal, params_t *p, int *newest)
{
    ref_slot_t a, b;

    *newest = -1;
    if (hal->nvm_size < NVM_SIZE_MIN) {
        params_defaults(p);
        return NVM_DEFAULTS;
    }
    ref_slot(hal, NVM_SLOT_A_ADDR, &a);
    ref_slot(hal, NVM_SLOT_B_ADDR, &b);
    if (a.valid && b.valid) {
        uint32_t d = b.seq - a.seq;
        *newest = (d != 0u && d < 0x80000000u) ? 1 : 0;
    } else if (a.valid) {
        *newest = 0;
    } else if (b.valid) {
        *newest = 1;
    }
    if (*newest < 0) {
        params_defaults(p);
        return NVM_DEFAULTS;
    }
    memcpy(p->raw, (*newest == 0 ? a.raw : b.raw), sizeof p->raw);
    return NVM_OK;
}

/* ---------------------------------------------------------------- checks */

static bool params_equal(const params_t *a, const params_t *b)
{
    return memcmp(a->raw, b->raw, sizeof a->raw) == 0;
}

/* nvm_load through the firmware, with every check that holds for any store. */
static nvm_result_t checked_load(hal_t *hal, params_t *p)
{
    static uint8_t before[FAKE_HAL_NVM_SIZE];
    params_t defaults, ref;
    int newest;

    memcpy(before, hal->nvm, sizeof before);
    uint32_t writes = hal->nvm_write_calls;
    memset(p, 0xA5, sizeof *p); /* a value nvm_load forgets to set shows */
    nvm_result_t r = nvm_load(hal, p);

    CHECK(r == NVM_OK || r == NVM_DEFAULTS, "nvm_load returned %d", (int)r);
    CHECK(hal->nvm_write_calls == writes, "nvm_load wrote the store");
    CHECK(memcmp(before, hal->nvm, sizeof before) == 0, "nvm_load changed the store");
    for (uint32_t i = 0; i < (uint32_t)PARAM_COUNT; i++) {
        const param_desc_t *d = params_desc(i);
        CHECK(params_value_in_range(i, p->raw[i]), "index %u value %ld out of range", (unsigned)i,
              (long)p->raw[i]);
        CHECK(p->raw[i] >= d->min_raw && p->raw[i] <= d->max_raw,
              "index %u value %ld outside the table's %ld..%ld", (unsigned)i, (long)p->raw[i],
              (long)d->min_raw, (long)d->max_raw);
        if (params_access(i) == PARAM_ACCESS_READ_ONLY) {
            CHECK(p->raw[i] == d->default_raw, "read-only index %u loaded as %ld", (unsigned)i,
                  (long)p->raw[i]);
        }
    }
    params_defaults(&defaults);
    if (r == NVM_DEFAULTS) {
        CHECK(params_equal(p, &defaults), "NVM_DEFAULTS but the set is not params_defaults()");
    }
    if (!hal->nvm_read_fail) {
        nvm_result_t rr = ref_load(hal, &ref, &newest);
        CHECK(r == rr, "nvm_load %d, reference loader %d", (int)r, (int)rr);
        CHECK(params_equal(p, &ref), "nvm_load's set differs from the reference loader's");
    } else {
        CHECK(r == NVM_DEFAULTS, "NVM reads fail, yet nvm_load returned %d", (int)r);
    }
    return r;
}

/* Bytes of the store outside [lo, lo + len) are unchanged against before. */
static bool unchanged_outside(const uint8_t *before, const hal_t *hal, uint32_t lo, uint32_t len)
{
    for (uint32_t i = 0; i < FAKE_HAL_NVM_SIZE; i++) {
        if ((i < lo || i >= lo + len) && before[i] != hal->nvm[i]) {
            return false;
        }
    }
    return true;
}

/* ---------------------------------------------------------------- the target */

static uint8_t in_byte(const uint8_t *data, size_t size, size_t off)
{
    return off < size ? data[off] : 0u;
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    static hal_t hal;
    static uint8_t before[FAKE_HAL_NVM_SIZE];
    params_t p0, p1, q, expect, ref;
    int newest;

    fake_hal_init(&hal);
    const uint8_t flags = in_byte(data, size, IN_FLAGS);
    const uint8_t tear = in_byte(data, size, IN_TEAR);
    switch (flags & 7u) {
    case 6u: hal.nvm_size = NVM_SIZE_MIN; break;
    case 7u: hal.nvm_size = NVM_SIZE_MIN - 1u; break;
    default: break;
    }
    if (size > IN_STORE) {
        size_t n = size - IN_STORE;
        memcpy(hal.nvm, &data[IN_STORE], n < FAKE_HAL_NVM_SIZE ? n : FAKE_HAL_NVM_SIZE);
    }
    const bool small = hal.nvm_size < NVM_SIZE_MIN;
    for (uint32_t slot = 0; slot < 2u; slot++) {
        if (flags & (0x10u << slot)) {
            uint8_t *img = &hal.nvm[slot == 0u ? NVM_SLOT_A_ADDR : NVM_SLOT_B_ADDR];
            uint32_t crc = ref_crc32(img, NVM_SLOT_SIZE - 4u);
            for (uint32_t k = 0; k < 4u; k++) {
                img[NVM_SLOT_SIZE - 4u + k] = (uint8_t)(crc >> (8u * k));
            }
        }
    }

    /* 1. loads of whatever the store holds */
    if (flags & 8u) {
        hal.nvm_read_fail = true;
        (void)checked_load(&hal, &p0);
        hal.nvm_read_fail = false;
    }
    nvm_result_t r0 = checked_load(&hal, &p0);
    CHECK(checked_load(&hal, &p1) == r0 && params_equal(&p0, &p1), "two loads differ");

    /* the set to save, folded into range */
    for (uint32_t i = 0; i < (uint32_t)PARAM_COUNT; i++) {
        const param_desc_t *d = params_desc(i);
        uint32_t u = 0;
        for (uint32_t k = 0; k < 4u; k++) {
            u |= (uint32_t)in_byte(data, size, IN_SET + 4u * i + k) << (8u * k);
        }
        uint64_t span = (uint64_t)((int64_t)d->max_raw - (int64_t)d->min_raw) + 1u;
        q.raw[i] = (int32_t)((int64_t)d->min_raw + (int64_t)(u % span));
    }
    expect = q;
    expect.raw[PARAM_FIRMWARE_VERSION] = params_desc(PARAM_FIRMWARE_VERSION)->default_raw;

    /* 2. an invalid set: rejected, nothing written */
    {
        params_t bad = q;
        uint32_t k = in_byte(data, size, IN_BAD_INDEX) % (uint32_t)PARAM_COUNT;
        const param_desc_t *d = params_desc(k);
        bad.raw[k] = d->max_raw < INT32_MAX ? d->max_raw + 1 : d->min_raw - 1;
        uint32_t writes = hal.nvm_write_calls;
        nvm_result_t r = nvm_save(&hal, &bad);
        CHECK(r == (small ? NVM_ERR_SIZE : NVM_ERR_INVALID), "invalid save returned %d", (int)r);
        CHECK(hal.nvm_write_calls == writes, "an invalid save wrote the store");
    }

    if (small) {
        memcpy(before, hal.nvm, sizeof before);
        CHECK(nvm_save(&hal, &q) == NVM_ERR_SIZE, "save to a too-small store not NVM_ERR_SIZE");
        CHECK(memcmp(before, hal.nvm, sizeof before) == 0, "save to a too-small store wrote");
        CHECK(checked_load(&hal, &p1) == NVM_DEFAULTS, "too-small store loaded");
        return 0;
    }

    /* 3. a torn save: the older slot may be damaged, nothing else */
    if (tear < NVM_SAVE_WRITE_BYTES) {
        (void)ref_load(&hal, &ref, &newest);
        uint32_t target = newest == 0 ? NVM_SLOT_B_ADDR : NVM_SLOT_A_ADDR;
        memcpy(before, hal.nvm, sizeof before);
        fake_hal_nvm_fail_after(&hal, tear);
        nvm_result_t r = nvm_save(&hal, &q);
        fake_hal_nvm_fail_never(&hal);
        CHECK(r == NVM_ERR_IO, "save torn after %u bytes returned %d", (unsigned)tear, (int)r);
        CHECK(unchanged_outside(before, &hal, target, NVM_SLOT_SIZE),
              "torn save changed bytes outside the older slot at %u", (unsigned)target);
        nvm_result_t r1 = checked_load(&hal, &p1);
        bool old_or_new =
            (r1 == r0 && params_equal(&p1, &p0)) || (r1 == NVM_OK && params_equal(&p1, &expect));
#if FUZZ_NVM_STRICT_TEAR
        CHECK(old_or_new, "after a torn save the store holds neither the old nor the new set");
#else
        if (!old_or_new) {
            /* Only possible when the stale bytes left in the torn slot pass
             * CRC-32 together with the new prefix: a 2^-32 coincidence for a
             * real store, which libFuzzer's comparison tracing builds at will.
             * It must then be that slot, and nothing else, that loads. */
            int newest_after;
            (void)ref_load(&hal, &ref, &newest_after);
            uint32_t newest_addr = newest_after == 0 ? NVM_SLOT_A_ADDR : NVM_SLOT_B_ADDR;
            CHECK(newest_after >= 0 && newest_addr == target,
                  "after a torn save the store holds neither the old nor the new set");
        }
#endif
        r0 = r1;
        p0 = p1;
    }

    /* 4. a complete save: written into the older slot, loads back exactly */
    (void)ref_load(&hal, &ref, &newest);
    uint32_t target = newest == 0 ? NVM_SLOT_B_ADDR : NVM_SLOT_A_ADDR;
    memcpy(before, hal.nvm, sizeof before);
    nvm_result_t rs = nvm_save(&hal, &q);
    CHECK(rs == NVM_OK, "save of a valid set returned %d", (int)rs);
    CHECK(unchanged_outside(before, &hal, target, NVM_SLOT_SIZE),
          "save changed bytes outside the older slot at %u", (unsigned)target);
    CHECK(checked_load(&hal, &p1) == NVM_OK, "load after a save not NVM_OK");
    CHECK(params_equal(&p1, &expect), "load after a save does not return the saved set");
    return 0;
}
