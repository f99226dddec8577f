/*
 * e2e.h - end-to-end protection of received commands (AUTOSAR E2E profile 1
 * style; docs/protocol.md "End-to-end protection").
 *
 * CMD_VELOCITY, CMD_WHEELS and SET_STATE carry two DBC signals, e2e_counter
 * (4-bit alive counter, +1 mod 16 per frame of that message the sender sends)
 * and e2e_crc (the frame's last byte): CRC-8 SAE J1850 (crc.h: polynomial
 * 0x1D, init 0xFF, final XOR 0xFF) over the 11-bit id as two bytes,
 * little-endian (id & 0xFF, id >> 8), then the payload bytes 0 .. DLC-2 (all
 * but the CRC byte). With parameter e2e_mode CHECK a frame passes only if
 *   - its CRC matches, and
 *   - its counter moved on by 1 .. e2e_max_delta (mod 16) from the last
 *     frame of that message that passed (any counter passes as the first
 *     frame, after boot or after e2e_mode was OFF).
 * A repeated counter (delta 0) or a bad CRC leaves the reference where it
 * was; a jump (delta > e2e_max_delta) is rejected but becomes the reference,
 * so a sender that restarted its counter is back after one lost frame.
 *
 * CMD_GOTO has no room for either field. Its rule with CHECK (fw.c,
 * fw_goto_confirmed): a goal becomes active only when two identical
 * CMD_GOTO frames (all 8 bytes, so the same goal_id and target) arrive within
 * E2E_GOTO_CONFIRM_US of each other; a lone frame changes nothing.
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
#define E2E_GOTO_CONFIRM_US 100000u     /* CMD_GOTO: the second identical frame within 100 ms */

/* Receive state of one protected message. */
typedef struct {
    uint8_t last;   /* counter of the last frame that passed or jumped */
    bool seen;      /* last is valid */
} e2e_rx_t;

typedef enum {
    E2E_OK = 0,            /* passed: obey the frame */
    E2E_ERR_CRC = -1,      /* CRC mismatch */
    E2E_ERR_REPEATED = -2, /* the same counter as the last frame */
    E2E_ERR_JUMP = -3      /* counter moved on by more than max_delta */
} e2e_result_t;

/* The E2E CRC of a frame: CRC-8 SAE J1850 over id (2 bytes, little-endian)
 * and data[0 .. len-1] (len = DLC - 1: every payload byte but the CRC). */
uint8_t e2e_crc(uint16_t id, const uint8_t *data, uint32_t len);

/* Check frame f (its DLC already checked against the DBC, its CRC in its
 * last byte) whose decoded e2e_counter is counter; max_delta is parameter
 * e2e_max_delta (1..14). Updates *rx as described above. */
__attribute__((warn_unused_result))
e2e_result_t e2e_check(e2e_rx_t *rx, const hal_can_frame_t *f, uint8_t counter, uint32_t max_delta);

#endif /* DDRIVE_E2E_H */
