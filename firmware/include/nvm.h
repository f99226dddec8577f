/*
 * nvm.h - the parameter store: the parameters survive a restart, and a save
 * torn at any byte (power lost mid-write) loses at most that save.
 *
 * Two slots, A and B, in the HAL's NVM. Each holds one complete parameter set:
 *
 *   offset  size  field (all little-endian)
 *   0       4     magic NVM_MAGIC ("DDNV")
 *   4       2     format version NVM_FORMAT_VERSION
 *   6       2     number of values (PARAM_COUNT)
 *   8       4     sequence number (uint32, wraps)
 *   12      4xN   the raw values, int32, by index
 *   12+4N   4     CRC-32 (crc.h) of bytes 0 .. 11+4N
 *
 * A slot is valid when the magic, version, count and CRC match and every
 * value is within its table range (params_value_in_range; firmware_version is
 * not checked: it always loads as this build's). A save writes, into the slot
 * that does NOT hold
 * the newest valid set, with that set's sequence number + 1 (slot A, number 1
 * on an empty store), first a zero magic, then bytes 4.. (CRC last), then the
 * magic: a torn save leaves that slot without a valid magic, so it damages
 * only the older slot, can never load half-written, and the
 * newest complete set still loads. A load takes the valid slot with the newer
 * sequence number (wrap-safe: a is newer than b when a - b, in unsigned
 * arithmetic, is in 1 .. 2^31 - 1).
 *
 * Stateless: every call reads the slots afresh through the HAL. Thread
 * context only (the HAL's NVM functions are not for interrupts).
 */
#ifndef DDRIVE_NVM_H
#define DDRIVE_NVM_H

#include <stdint.h>

#include "hal.h"
#include "params.h"

#define NVM_MAGIC 0x564E4444u          /* bytes 'D' 'D' 'N' 'V' in store order */
#define NVM_FORMAT_VERSION 1u          /* bump when the layout or the table's meaning changes */
#define NVM_SLOT_HEADER_SIZE 12u       /* magic, version, count, sequence */
#define NVM_SLOT_SIZE (NVM_SLOT_HEADER_SIZE + 4u * (uint32_t)PARAM_COUNT + 4u) /* 80 bytes */
#define NVM_SLOT_A_ADDR 0u             /* byte address of slot A */
#define NVM_SLOT_B_ADDR 128u           /* byte address of slot B (room for more parameters) */
#define NVM_SAVE_WRITE_BYTES (NVM_SLOT_SIZE + 4u) /* bytes one save writes: zero magic, body, magic */
#define NVM_SIZE_MIN (NVM_SLOT_B_ADDR + NVM_SLOT_SIZE) /* smallest hal_nvm_size() that works */

typedef enum {
    NVM_OK = 0,          /* load: the newest valid set is in force; save: written and verified */
    NVM_DEFAULTS = 1,    /* load: no valid slot (empty, torn, corrupt, or unreadable): defaults in force */
    NVM_ERR_IO = -1,     /* save: a write or the read-back failed (the previous set still loads) */
    NVM_ERR_SIZE = -2,   /* save: hal_nvm_size() < NVM_SIZE_MIN */
    NVM_ERR_INVALID = -3 /* save: a value of *p is outside its table range; nothing written */
} nvm_result_t;

/* Load the parameter set of the newest valid slot into *p. Read-only
 * parameters (firmware_version) always take this build's defaults, whatever
 * the slot says. Returns NVM_OK, or NVM_DEFAULTS with *p = params_defaults()
 * (the caller raises the NVM_DEFAULTS warning). Never anything else. */
__attribute__((warn_unused_result))
nvm_result_t nvm_load(hal_t *hal, params_t *p);

/* SAVE: store *p in the slot not holding the newest valid set, with its
 * sequence number + 1, then read it back and check it. Returns NVM_OK, or
 * NVM_ERR_IO / NVM_ERR_SIZE / NVM_ERR_INVALID (PARAM_STATUS_NVM_ERROR); after a
 * failure nvm_load() still returns the previous newest set, and the next
 * successful save repairs the store. */
__attribute__((warn_unused_result))
nvm_result_t nvm_save(hal_t *hal, const params_t *p);

#endif /* DDRIVE_NVM_H */
