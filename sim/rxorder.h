/*
 * rxorder.h - the frames of one control step handed to the firmware in bus
 * order, as a CAN controller with an ESTOP FIFO of its own hands them over.
 *
 * The simulator reads two streams of the same bus: the ordinary one (every
 * frame in arrival order, ESTOP ids included: the main socket, or the lockstep
 * pending queue) and the ESTOP FIFO (the ESTOP ids alone, on a socket of their
 * own, so a flood of ordinary frames never delays nor drops them). An ESTOP
 * reaches fw_can_estop_isr() after every frame that arrived before it and
 * before every frame after it: the FIFO's priority covers only what arrived
 * after it (docs/simulator.md §2). Each ESTOP is delivered once, from whichever
 * stream shows it first:
 *   - an ESTOP read from the FIFO makes the step read the ordinary stream on,
 *     past its per-step bound, up to that ESTOP's copy there; the frames before
 *     it go to fw_can_rx_isr() first (the firmware's queue drops what it cannot
 *     hold and raises RX_OVERRUN, as a controller would);
 *   - an ESTOP met in the ordinary stream is delivered there, and its copy in
 *     the FIFO is not delivered again;
 *   - an ESTOP whose copy the ordinary stream does not hold (a full socket
 *     buffer dropped it, or it is behind a lockstep grant) is delivered after
 *     every frame of the step.
 * Works on counters only: the two streams carry the same ESTOPs in the same
 * order (the kernel queues each frame on the ordinary socket first).
 */
#ifndef DDRIVE_SIM_RXORDER_H
#define DDRIVE_SIM_RXORDER_H

#include <stdbool.h>
#include <stdint.h>

#include "hal.h"

/* ESTOP frames read per step at most, from each stream: not a cap on what
 * matters (ESTOPs between two steps fold into one in the firmware), only a bound
 * that keeps an ESTOP flood from holding the step for ever; the rest is read in
 * the next step. */
#define RXORDER_ESTOP_PER_STEP_MAX 1024u
/* Ordinary frames read past the step's bound at most while looking for an
 * ESTOP's copy: more than a socket buffer holds. */
#define RXORDER_CATCH_UP_MAX 8192u

typedef struct {
    uint32_t seen_ordinary; /* ESTOPs met in the ordinary stream (free-running) */
    uint32_t seen_fifo;     /* ESTOPs read from the ESTOP FIFO */
    uint32_t delivered;     /* ESTOPs handed to the firmware */
} rxorder_t;

typedef struct {
    /* next frame of the ordinary stream: 1 = *f, 0 = none now, -1 = error (errno) */
    int (*recv)(void *ctx, hal_can_frame_t *f);
    /* next frame of the ESTOP FIFO, as recv; NULL when it is not read this step */
    int (*recv_estop)(void *ctx, hal_can_frame_t *f);
    /* the firmware's ESTOP filter routes id to the ESTOP FIFO */
    bool (*is_estop)(void *ctx, uint16_t id);
    /* hand f to the firmware: its ESTOP interrupt (estop) or its receive one */
    void (*deliver)(void *ctx, const hal_can_frame_t *f, bool estop);
    void *ctx;
    /* recv returning 0 means the ordinary stream holds nothing more (a socket
     * read to the end), so every ESTOP of the FIFO read before has had its copy:
     * counts that disagree then (a copy dropped by a full buffer) are set equal */
    bool empty_is_drained;
} rxorder_io_t;

void rxorder_init(rxorder_t *ro);

/* One step's receive: ESTOP FIFO, then the ordinary stream in order, at most
 * max_ordinary frames of it unless an ESTOP read from the FIFO lies further.
 * Returns 0, or -1 when a recv failed (errno set; what was read is delivered). */
int rxorder_step(rxorder_t *ro, const rxorder_io_t *io, uint32_t max_ordinary);

#endif /* DDRIVE_SIM_RXORDER_H */
