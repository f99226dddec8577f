/*
 * replay.h - a candump-format CAN log (as `candump -L` and python-can's .log
 * writer write it), loaded for --replay: each frame reaches the firmware at its
 * timestamp relative to the log's first frame, in simulated time.
 *
 * Line format: "(SECONDS.MICROS) IFACE ID#DATA", ID 3 hex digits (11-bit) or 8
 * (29-bit), DATA 0..8 bytes in hex; "ID#R" is a remote frame, "ID##F..." CAN FD.
 * Only classic 11-bit data frames are replayed; the others are skipped and counted.
 */
#ifndef DDRIVE_SIM_REPLAY_H
#define DDRIVE_SIM_REPLAY_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "hal.h"

typedef struct {
    uint64_t t_us;          /* time after the log's first frame */
    hal_can_frame_t frame;
} replay_frame_t;

typedef struct {
    replay_frame_t *frames; /* in file order, times non-decreasing */
    size_t count;
    size_t next;            /* index of the next frame to deliver */
    size_t skipped;         /* extended, remote or FD frames left out */
} replay_t;

/* Load the log at path. Returns false with "FILE:LINE: what is wrong" in err
 * for a malformed line, a timestamp going backwards, or an unreadable file. */
__attribute__((warn_unused_result))
bool replay_load(replay_t *r, const char *path, char *err, size_t err_len);

/* The next frame due at or before t_us, or NULL; advances past it. */
const hal_can_frame_t *replay_next_due(replay_t *r, uint64_t t_us);

void replay_free(replay_t *r);

#endif /* DDRIVE_SIM_REPLAY_H */
