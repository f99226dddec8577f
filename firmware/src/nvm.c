/*
 * nvm.c - two-slot (A/B) parameter store with sequence numbers and CRC-32.
 */
#include "nvm.h"

#include <stdbool.h>
#include <string.h>

#include "crc.h"

#define NVM_CRC_OFFSET (NVM_SLOT_SIZE - 4u)

/* A slot as read from the store. */
typedef struct {
    bool valid;                 /* passed every check */
    uint32_t seq;               /* its sequence number (valid only) */
    int32_t raw[PARAM_COUNT];   /* its values (valid only) */
} nvm_slot_t;

static void put_u16(uint8_t *b, uint32_t v)
{
    b[0] = (uint8_t)v;
    b[1] = (uint8_t)(v >> 8);
}

static void put_u32(uint8_t *b, uint32_t v)
{
    b[0] = (uint8_t)v;
    b[1] = (uint8_t)(v >> 8);
    b[2] = (uint8_t)(v >> 16);
    b[3] = (uint8_t)(v >> 24);
}

static uint32_t get_u16(const uint8_t *b)
{
    return (uint32_t)b[0] | ((uint32_t)b[1] << 8);
}

static uint32_t get_u32(const uint8_t *b)
{
    return (uint32_t)b[0] | ((uint32_t)b[1] << 8) | ((uint32_t)b[2] << 16) |
           ((uint32_t)b[3] << 24);
}

/* int32 from its two's-complement bit pattern without an implementation-
 * defined conversion of values above INT32_MAX. */
static int32_t i32_from_u32(uint32_t u)
{
    if (u <= (uint32_t)INT32_MAX) {
        return (int32_t)u;
    }
    return -(int32_t)(~u) - 1;
}

static uint32_t slot_addr(unsigned slot)
{
    return slot == 0u ? NVM_SLOT_A_ADDR : NVM_SLOT_B_ADDR;
}

/* a is a newer sequence number than b. */
static bool seq_newer(uint32_t a, uint32_t b)
{
    uint32_t d = a - b;
    return d != 0u && d < 0x80000000u;
}

static void slot_read(hal_t *hal, unsigned slot, nvm_slot_t *out)
{
    uint8_t img[NVM_SLOT_SIZE];

    out->valid = false;
    if (!hal_nvm_read(hal, slot_addr(slot), img, NVM_SLOT_SIZE)) {
        return;
    }
    if (get_u32(&img[0]) != NVM_MAGIC || get_u16(&img[4]) != NVM_FORMAT_VERSION ||
        get_u16(&img[6]) != (uint32_t)PARAM_COUNT ||
        get_u32(&img[NVM_CRC_OFFSET]) != crc32_compute(img, NVM_CRC_OFFSET)) {
        return;
    }
    for (uint32_t i = 0; i < (uint32_t)PARAM_COUNT; i++) {
        int32_t v = i32_from_u32(get_u32(&img[NVM_SLOT_HEADER_SIZE + 4u * i]));
        const param_desc_t *d = params_desc(i);
        if (params_read_only(i)) {
            /* Not the store's to say: this build's value wins. */
            v = d->default_raw;
        } else if (!params_value_in_range(i, v)) {
            /* A good CRC over a bad value: written by another build or by
             * hand. Distrust the whole slot. */
            return;
        }
        out->raw[i] = v;
    }
    out->seq = get_u32(&img[8]);
    out->valid = true;
}

/* Index (0 = A, 1 = B) of the newest valid slot, or -1 if neither is valid. */
static int newest_slot(const nvm_slot_t slots[2])
{
    if (slots[0].valid && slots[1].valid) {
        return seq_newer(slots[1].seq, slots[0].seq) ? 1 : 0;
    }
    if (slots[0].valid) {
        return 0;
    }
    return slots[1].valid ? 1 : -1;
}

nvm_result_t nvm_load(hal_t *hal, params_t *p)
{
    nvm_slot_t slots[2];

    if (hal_nvm_size(hal) < NVM_SIZE_MIN) {
        params_defaults(p);
        return NVM_DEFAULTS;
    }
    slot_read(hal, 0u, &slots[0]);
    slot_read(hal, 1u, &slots[1]);
    int newest = newest_slot(slots);
    if (newest < 0) {
        params_defaults(p);
        return NVM_DEFAULTS;
    }
    memcpy(p->raw, slots[newest].raw, sizeof p->raw);
    return NVM_OK;
}

nvm_result_t nvm_save(hal_t *hal, const params_t *p)
{
    nvm_slot_t slots[2];
    uint8_t img[NVM_SLOT_SIZE];

    if (hal_nvm_size(hal) < NVM_SIZE_MIN) {
        return NVM_ERR_SIZE;
    }
    for (uint32_t i = 0; i < (uint32_t)PARAM_COUNT; i++) {
        if (!params_value_in_range(i, p->raw[i])) {
            return NVM_ERR_INVALID;
        }
    }
    slot_read(hal, 0u, &slots[0]);
    slot_read(hal, 1u, &slots[1]);
    int newest = newest_slot(slots);
    unsigned target = newest == 0 ? 1u : 0u;
    uint32_t seq = newest < 0 ? 1u : slots[newest].seq + 1u;

    put_u32(&img[0], NVM_MAGIC);
    put_u16(&img[4], NVM_FORMAT_VERSION);
    put_u16(&img[6], (uint32_t)PARAM_COUNT);
    put_u32(&img[8], seq);
    for (uint32_t i = 0; i < (uint32_t)PARAM_COUNT; i++) {
        put_u32(&img[NVM_SLOT_HEADER_SIZE + 4u * i], (uint32_t)p->raw[i]);
    }
    put_u32(&img[NVM_CRC_OFFSET], crc32_compute(img, NVM_CRC_OFFSET));

    /* Magic last, and invalidated first: until the final 4 bytes land the slot
     * has no valid magic, so a save torn anywhere can never load as a slot,
     * not even by a CRC-32 coincidence over half-old, half-new bytes. */
    static const uint8_t no_magic[4] = { 0, 0, 0, 0 };
    if (!hal_nvm_write(hal, slot_addr(target), no_magic, 4u) ||
        !hal_nvm_write(hal, slot_addr(target) + 4u, &img[4], NVM_SLOT_SIZE - 4u) ||
        !hal_nvm_write(hal, slot_addr(target), img, 4u)) {
        return NVM_ERR_IO;
    }
    /* Read back: a write the HAL reported done but that did not stick must
     * not be reported as saved. */
    slot_read(hal, target, &slots[target]);
    if (!slots[target].valid || slots[target].seq != seq) {
        return NVM_ERR_IO;
    }
    return NVM_OK;
}
