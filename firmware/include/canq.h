/*
 * canq.h - the CAN receive queue: a lock-free single-producer single-consumer
 * ring of hal_can_frame_t between the CAN receive interrupt (producer) and the
 * control step (consumer).
 *
 * Ownership of the indices is split, so neither side ever does a
 * read-modify-write of a word the other side writes:
 *   - head and drops are written only by the producer (canq_push);
 *   - tail and drops_seen are written only by the consumer (canq_pop,
 *     canq_take_overrun);
 *   - a slot is written by the producer only while it is free (head - tail <
 *     CANQ_CAPACITY) and read by the consumer only once it is published.
 * Indices are free-running uint32_t counters (the slot is index & CANQ_MASK);
 * the fill level is head - tail in unsigned arithmetic, so they may wrap.
 *
 * Memory-ordering assumption (Cortex-M, single core): the ISR and the step run
 * on one core, which observes its own memory accesses in program order, and an
 * aligned 32-bit load or store is a single, untearable access. The indices are
 * volatile (every access is a real load/store, done once) and a compiler
 * barrier sits between writing a slot and publishing it through head (and
 * between reading a slot and releasing it through tail), so the compiler cannot
 * move the non-volatile slot copy across the index store. No DMB is needed on a
 * single core; a multi-core or DMA producer would need __DMB() at the same
 * two places.
 */
#ifndef DDRIVE_CANQ_H
#define DDRIVE_CANQ_H

#include <stdbool.h>
#include <stdint.h>

#include "hal.h"

/* Frames; a power of two. 32 x 12-byte frames + 16 bytes = 400 bytes of RAM;
 * at 500 kbit/s at most ~10 frames arrive per 1 ms step, so 16 also holds a
 * full-rate flood for one step (build with -DCANQ_CAPACITY=16u to save RAM). */
#ifndef CANQ_CAPACITY
#define CANQ_CAPACITY 32u
#endif
#define CANQ_MASK (CANQ_CAPACITY - 1u)    /* slot = index & CANQ_MASK */

typedef struct {
    hal_can_frame_t slot[CANQ_CAPACITY]; /* the ring */
    volatile uint32_t head;               /* producer-owned: frames pushed, free-running */
    volatile uint32_t tail;               /* consumer-owned: frames popped, free-running */
    volatile uint32_t drops;              /* producer-owned: frames dropped on a full queue, free-running */
    uint32_t drops_seen;                  /* consumer-owned: drops at the last canq_take_overrun() */
} canq_t;

/* Empty the queue and clear the drop count. Call before the interrupt that
 * pushes is enabled (not concurrently with canq_push). */
void canq_init(canq_t *q);

/* Producer (interrupt context; the only producer): copy *frame into the queue.
 * Returns true when queued; false when the queue is full, in which case the
 * frame is dropped and counted (see canq_take_overrun). O(1), never blocks. */
bool canq_push(canq_t *q, const hal_can_frame_t *frame);

/* Consumer (thread context; the only consumer): move the oldest frame into
 * *frame. Returns true when a frame was taken, false (and *frame untouched)
 * when the queue is empty. Frames come out in the order they were pushed. */
__attribute__((warn_unused_result))
bool canq_pop(canq_t *q, hal_can_frame_t *frame);

/* Consumer: number of frames waiting, 0..CANQ_CAPACITY (a snapshot: the
 * producer may add more meanwhile). */
uint32_t canq_count(const canq_t *q);

/* Consumer: returns true when at least one frame has been dropped since the
 * previous call (or since canq_init), and clears that condition: the
 * RX_OVERRUN warning of the next heartbeat. */
__attribute__((warn_unused_result))
bool canq_take_overrun(canq_t *q);

/* Total frames dropped since canq_init (free-running, wraps); for diagnostics
 * and tests. Readable from either side. */
uint32_t canq_drop_count(const canq_t *q);

#endif /* DDRIVE_CANQ_H */
