/*
 * lockstep.h - ddrive-sim --lockstep: simulated time advances only when the host
 * grants it (SIM_STEP), and each grant ends with a SIM_CLOCK (docs/lockstep.md).
 *
 * The socket is the grant queue. At a grant boundary the simulator reads frames
 * in arrival order into a pending queue until it reads a SIM_STEP for itself (or
 * for node 0); frames behind that SIM_STEP stay in the socket for the next
 * boundary. While a grant runs the socket is not read at all. So every frame the
 * host sends before a SIM_STEP reaches the firmware at the first step of that
 * grant (at most CANQ_CAPACITY a step, the firmware's queue; the rest the next
 * steps, never dropped), whatever the wall clock did. ESTOPs keep their places
 * among them: the frames before one all reach the firmware in the step that
 * obeys it (sim/rxorder.h).
 */
#ifndef DDRIVE_SIM_LOCKSTEP_H
#define DDRIVE_SIM_LOCKSTEP_H

#include <signal.h>
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "canlink.h"
#include "hal.h"

/* Frames held between grants at most; past this they are dropped and counted. */
#define LOCKSTEP_PENDING_MAX 65536u
/* Wall time without a grant after which the simulator says, once, that it waits. */
#define LOCKSTEP_IDLE_NOTICE_MS 10000

typedef struct {
    bool enabled;              /* --lockstep */
    int wake_fd;               /* raw CAN socket that receives only SIM_STEP (this node's
                                  and node 0's): what the wait blocks on, -1 = none */
    uint32_t remaining;        /* steps left in the grant being run */
    hal_can_frame_t *pending;  /* ring of frames read at a boundary, not yet delivered */
    uint32_t pending_cap;      /* slots allocated (a power of two), grows to LOCKSTEP_PENDING_MAX */
    uint32_t pending_head;     /* oldest frame */
    uint32_t pending_count;    /* frames waiting */
    uint64_t grants;           /* SIM_STEPs run */
    uint8_t last_seq;          /* seq of the latest SIM_STEP taken */
    uint32_t ignored_zero;     /* SIM_STEP with steps = 0 (or a DLC other than 3): ignored */
    uint32_t ignored_off;      /* SIM_STEP to a simulator without --lockstep: ignored */
    uint32_t pending_dropped;  /* frames dropped because the pending queue was full */
    bool signals_blocked;      /* SIGINT/SIGTERM blocked outside ppoll since the first wait */
    sigset_t signals_old;      /* the mask before: restored by lockstep_free */
} lockstep_t;

/* Start with no grant and nothing pending. */
void lockstep_init(lockstep_t *ls, bool enabled);

/* Open the wake socket on ifname: a second raw socket with a kernel filter that
 * passes only SIM_STEP for node_id and node 0. The wait sleeps on it, so frames
 * the host sends before its grant, and the host's own wake-ups, cost no context
 * switch each. Returns false with a message in err. */
__attribute__((warn_unused_result))
bool lockstep_open(lockstep_t *ls, const char *ifname, uint8_t node_id, char *err, size_t err_len);

/* Free the pending queue, close the wake socket. */
void lockstep_free(lockstep_t *ls);

/* True if f is a SIM_STEP for node_id or for node 0: such a frame never reaches
 * the firmware. With --lockstep a valid one becomes the grant being run; one
 * with 0 steps (or the wrong DLC), or any SIM_STEP without --lockstep, is
 * ignored and counted (a line on stderr the first time, a summary at exit). */
bool lockstep_take(lockstep_t *ls, const hal_can_frame_t *f, uint8_t node_id);

/* At a grant boundary (remaining == 0): read frames into the pending queue until
 * a grant is taken, blocking in ppoll (no CPU) on the wake socket while no
 * SIM_STEP has come. SIGINT and SIGTERM (which set *stop) end the wait: from the
 * first wait on they are blocked except inside ppoll, so one that comes while a
 * grant runs ends the run at the next boundary, and a wait costs no sigprocmask
 * calls (system calls are dear in a guest kernel). Prints one line after
 * LOCKSTEP_IDLE_NOTICE_MS of wall time with no grant. Returns 1 when a grant is
 * there, 0 when *stop was set, -1 on a socket error (errno set). */
__attribute__((warn_unused_result))
int lockstep_wait_grant(lockstep_t *ls, canlink_t *link, uint8_t node_id, uint64_t t_us,
                        volatile sig_atomic_t *stop);

/* The next frame to hand to the firmware this step: true with *f, in arrival
 * order, at most CANQ_CAPACITY per step (the caller counts). */
bool lockstep_pop(lockstep_t *ls, hal_can_frame_t *f);

/* One granted step has run: true when that was the grant's last, i.e. a
 * SIM_CLOCK is due now (after the step's telemetry). */
bool lockstep_step_done(lockstep_t *ls);

/* The SIM_CLOCK frame of node_id saying simulated time is now time_us. */
void lockstep_encode_clock(uint8_t node_id, uint64_t time_us, hal_can_frame_t *f);

/* The counters on stderr, if any SIM_STEP was ignored or any frame dropped. */
void lockstep_report(const lockstep_t *ls, const char *ifname);

#endif /* DDRIVE_SIM_LOCKSTEP_H */
