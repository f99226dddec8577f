/*
 * e2e.h - the E2E profile of received commands (AUTOSAR E2E profile 1 style;
 * docs/protocol.md section 9, which is the profile's definition).
 *
 * A protected message (the DBC's CmdE2E: COUNTER_CRC or COUNTER) carries
 * e2e_counter (4-bit alive counter, +1 mod 16 per frame of that message the
 * sender sends) and, with COUNTER_CRC, e2e_crc (the frame's last byte):
 * CRC-8 SAE J1850 (crc.h: polynomial 0x1D, init 0xFF, final XOR 0xFF) over
 * the 11-bit id as two bytes, little-endian (id & 0xFF, id >> 8), then the
 * payload bytes 0 .. DLC-2. With parameter e2e_mode CHECK, per message:
 *   - a bad CRC: rejected, the reference stays;
 *   - the first frame after boot or after e2e_mode was OFF: passes, any counter;
 *   - the counter of the last frame taken (delta 0, REPEATED): rejected, the
 *     reference stays; never fresh (a frozen frame feeds nothing);
 *   - delta 1 .. e2e_max_delta: passes, unless the sequence is being
 *     re-established after a loss;
 *   - delta > e2e_max_delta (a loss, a replay, a sender that restarted):
 *     rejected and taken as the new reference; from it on, E2E_SYNC_FRAMES
 *     consecutive in-window frames re-establish the sequence and the last of
 *     them is the first that passes again (AUTOSAR's SyncCounter): one
 *     out-of-window frame can never resynchronise a replay.
 *
 * One e2e_rx_t per protected message, owned by the caller. Pure, no HAL;
 * from the control step (thread context).
 */
#ifndef DDRIVE_E2E_H
#define DDRIVE_E2E_H

#include <stdbool.h>
#include <stdint.h>

#include "hal.h"

#define E2E_COUNTER_MASK 0x0Fu          /* the alive counter is 4 bits, wraps 15 -> 0 */
#define E2E_SYNC_FRAMES 2u              /* in-window frames that re-establish a sequence */

/* Receive state of one protected message. */
typedef struct {
    uint8_t last;   /* counter of the last frame that passed or became the reference */
    bool seen;      /* last is valid */
    uint8_t sync;   /* in-window frames still needed after a loss (0: in sequence) */
} e2e_rx_t;

typedef enum {
    E2E_OK = 0,            /* passed: the frame is fresh */
    E2E_ERR_CRC = -1,      /* CRC mismatch */
    E2E_ERR_REPEATED = -2, /* the same counter as the last frame */
    E2E_ERR_JUMP = -3,     /* counter moved on by more than max_delta: a loss */
    E2E_ERR_SYNC = -4      /* in window, but the sequence is still being re-established */
} e2e_result_t;

/* The E2E CRC of a frame: CRC-8 SAE J1850 over id (2 bytes, little-endian)
 * and data[0 .. len-1] (len = DLC - 1: every payload byte but the CRC). */
uint8_t e2e_crc(uint16_t id, const uint8_t *data, uint32_t len);

/* Forget the reference: the next frame passes as a first frame (e2e_mode OFF). */
void e2e_reset(e2e_rx_t *rx);

/* Check frame f (its DLC already checked against the DBC; with_crc: its CRC
 * in its last byte) whose decoded e2e_counter is counter; max_delta is
 * parameter e2e_max_delta (1..14). Updates *rx as described above. */
__attribute__((warn_unused_result))
e2e_result_t e2e_check(e2e_rx_t *rx, const hal_can_frame_t *f, uint8_t counter, uint32_t max_delta,
                       bool with_crc);

#endif /* DDRIVE_E2E_H */
