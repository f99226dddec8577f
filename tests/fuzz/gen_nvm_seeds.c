/*
 * gen_nvm_seeds.c - writes the seed corpus of fuzz_nvm (input format at the
 * top of fuzz_nvm.c) into the directory given as its only argument.
 *
 * The store images are made by the firmware's own nvm_save() on the fake HAL,
 * so a seed is always a store this build writes, whatever its layout: one
 * slot, both slots, slots torn at several bytes, and, re-stamped here with
 * this build's crc32_compute(), sequence numbers around both wraps and a slot
 * with a good CRC over an out-of-range value. With a valid image to start
 * from, libFuzzer's comparison tracing takes care of the CRC for the images
 * it mutates (it patches the stored CRC with the one the loader computed).
 *
 * Usage: gen_nvm_seeds DIR   (exit 0, or 1 with a message on stderr)
 */
#include <stdbool.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include "crc.h"
#include "fake_hal.h"
#include "nvm.h"
#include "params.h"

#define STORE_BYTES (NVM_SLOT_B_ADDR + NVM_SLOT_SIZE) /* the part of the store a seed carries */
#define NO_TEAR 0xFFu

static const char *out_dir;
static unsigned seeds_written;
static bool failed;

static void wr32(uint8_t *b, uint32_t v)
{
    for (unsigned i = 0; i < 4u; i++) {
        b[i] = (uint8_t)(v >> (8u * i));
    }
}

/* A set whose values are each the minimum, maximum or default of the table. */
typedef enum { SET_DEFAULTS, SET_MIN, SET_MAX, SET_MIXED } set_kind_t;

static void make_set(set_kind_t kind, params_t *p)
{
    params_defaults(p);
    for (uint32_t i = 0; i < (uint32_t)PARAM_COUNT; i++) {
        const param_desc_t *d = params_desc(i);
        switch (kind) {
        case SET_MIN: p->raw[i] = d->min_raw; break;
        case SET_MAX: p->raw[i] = d->max_raw; break;
        case SET_MIXED: p->raw[i] = (i & 1u) ? d->max_raw : d->min_raw + 1; break;
        default: break;
        }
        if (params_access(i) == PARAM_ACCESS_READ_ONLY) {
            p->raw[i] = d->default_raw;
        }
    }
}

/* Write one fuzz_nvm input: flags, tear, the index of the invalid save, the
 * set q (unfolded: q - min), the store. */
static void emit(const char *name, uint8_t flags, uint8_t tear, const params_t *q, const hal_t *hal)
{
    uint8_t buf[3 + 4 * PARAM_COUNT + STORE_BYTES];
    char path[4096];

    buf[0] = flags;
    buf[1] = tear;
    buf[2] = (uint8_t)(seeds_written % (unsigned)PARAM_COUNT);
    for (uint32_t i = 0; i < (uint32_t)PARAM_COUNT; i++) {
        uint32_t u = (uint32_t)((int64_t)q->raw[i] - (int64_t)params_desc(i)->min_raw);
        wr32(&buf[3 + 4 * i], u);
    }
    memcpy(&buf[3 + 4 * PARAM_COUNT], hal->nvm, STORE_BYTES);
    snprintf(path, sizeof path, "%s/nvm-%s", out_dir, name);
    FILE *f = fopen(path, "wb");
    if (f == NULL || fwrite(buf, 1, sizeof buf, f) != sizeof buf || fclose(f) != 0) {
        perror(path);
        failed = true;
        return;
    }
    seeds_written++;
}

static void save(hal_t *hal, set_kind_t kind)
{
    params_t p;
    make_set(kind, &p);
    if (nvm_save(hal, &p) != NVM_OK) {
        fprintf(stderr, "gen_nvm_seeds: nvm_save failed\n");
        failed = true;
    }
}

/* Re-stamp the slot at addr: new sequence number (and optionally one value),
 * CRC recomputed. */
static void restamp(hal_t *hal, uint32_t addr, uint32_t seq, int idx, int32_t value)
{
    uint8_t *img = &hal->nvm[addr];
    wr32(&img[8], seq);
    if (idx >= 0) {
        wr32(&img[NVM_SLOT_HEADER_SIZE + 4u * (uint32_t)idx], (uint32_t)value);
    }
    wr32(&img[NVM_SLOT_SIZE - 4u], crc32_compute(img, NVM_SLOT_SIZE - 4u));
}

int main(int argc, char **argv)
{
    static hal_t hal;
    params_t dflt, pmin, pmax, pmix;

    if (argc != 2) {
        fprintf(stderr, "usage: gen_nvm_seeds DIR\n");
        return 1;
    }
    out_dir = argv[1];
    make_set(SET_DEFAULTS, &dflt);
    make_set(SET_MIN, &pmin);
    make_set(SET_MAX, &pmax);
    make_set(SET_MIXED, &pmix);

    fake_hal_init(&hal);
    emit("erased", 0, NO_TEAR, &dflt, &hal);
    emit("erased-readfail", 8u, NO_TEAR, &pmax, &hal);
    emit("erased-sizemin", 6u, NO_TEAR, &pmin, &hal);
    emit("erased-toosmall", 7u, NO_TEAR, &dflt, &hal);

    save(&hal, SET_DEFAULTS); /* slot A, seq 1 */
    emit("a1", 0x30u, NO_TEAR, &pmix, &hal);
    emit("a1-torn0", 0x10u, 0, &pmax, &hal);
    emit("a1-torn12", 0x20u, 12, &pmin, &hal);
    emit("a1-torn79", 0x30u, NVM_SLOT_SIZE - 1u, &pmix, &hal);

    save(&hal, SET_MAX); /* slot B, seq 2 */
    emit("a1-b2", 0x30u, NO_TEAR, &pmin, &hal);
    emit("a1-b2-torn40", 0x30u, 40, &dflt, &hal);
    save(&hal, SET_MIN); /* slot A, seq 3 */
    emit("a3-b2", 0x30u, NO_TEAR, &pmax, &hal);
    emit("a3-b2-sizemin", 0x36u, NO_TEAR, &pmix, &hal);

    /* sequence numbers around the wraps */
    restamp(&hal, NVM_SLOT_A_ADDR, 0u, -1, 0);
    restamp(&hal, NVM_SLOT_B_ADDR, 0xFFFFFFFFu, -1, 0);
    emit("a0-bmax", 0x30u, NO_TEAR, &pmix, &hal);
    restamp(&hal, NVM_SLOT_A_ADDR, 0x80000000u, -1, 0);
    restamp(&hal, NVM_SLOT_B_ADDR, 0u, -1, 0);
    emit("a2p31-b0", 0, 5, &dflt, &hal);
    restamp(&hal, NVM_SLOT_A_ADDR, 0x7FFFFFFFu, -1, 0);
    emit("a2p31m1-b0", 0x30u, NO_TEAR, &pmax, &hal);

    /* good CRC over an out-of-range value, and over a foreign firmware_version */
    restamp(&hal, NVM_SLOT_B_ADDR, 0x80000000u, PARAM_NODE_ID, 0);
    emit("a-bbadvalue", 0x20u, NO_TEAR, &pmin, &hal);
    restamp(&hal, NVM_SLOT_B_ADDR, 0x80000000u, PARAM_NODE_ID, 1);
    restamp(&hal, NVM_SLOT_B_ADDR, 0x80000000u, PARAM_FIRMWARE_VERSION, -1);
    emit("a-bforeignversion", 0, NO_TEAR, &dflt, &hal);

    if (failed) {
        return 1;
    }
    printf("gen_nvm_seeds: %u seeds in %s\n", seeds_written, out_dir);
    return 0;
}
