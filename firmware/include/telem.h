/*
 * telem.h - telemetry scheduler: which periodic robot->host messages are due
 * at a step, from the time handed in.
 *
 * Two schedules:
 *   - heartbeat_period (parameter 14, ms): HEARTBEAT and POWER_STATE. POWER_STATE runs at
 *     the heartbeat rate (docs/protocol.md §3), 10 Hz by default: it is tied to
 *     heartbeat_period so the DBC cycle times (100 ms both) stay true and a
 *     host that slows the heartbeat slows the power report with it.
 *   - odom_period (parameter 13, ms): ODOM_POSE, ODOM_TWIST, WHEEL_STATE.
 *
 * Deadlines are absolute: after a send at deadline d the next is d + period
 * (no drift from step jitter). A step that comes a full period or more late
 * sends once and resynchronises to now + period (no burst of catch-up frames).
 * Times are a free-running 32-bit microsecond counter; comparisons are
 * wrap-safe differences, so a period must stay below 2^31 us (setters clamp to
 * TELEM_PERIOD_MAX_MS).
 *
 * The heartbeat schedule starts due at init time (the host hears from the
 * robot at once); the odom schedule starts half an odom period (whole ms)
 * later, so with the defaults (20 ms / 100 ms) the two never fall in the same
 * step and at most three frames are queued per step.
 *
 * Thread context only. telem_due is a few dozen instructions.
 */
#ifndef DDRIVE_TELEM_H
#define DDRIVE_TELEM_H

#include <stdint.h>

/* Bits of telem_due()'s mask: one per message. */
#define TELEM_DUE_HEARTBEAT   (1u << 0)
#define TELEM_DUE_POWER_STATE (1u << 1)
#define TELEM_DUE_ODOM_POSE   (1u << 2)
#define TELEM_DUE_ODOM_TWIST  (1u << 3)
#define TELEM_DUE_WHEEL_STATE (1u << 4)

#define TELEM_GROUP_HEARTBEAT (TELEM_DUE_HEARTBEAT | TELEM_DUE_POWER_STATE)
#define TELEM_GROUP_ODOM (TELEM_DUE_ODOM_POSE | TELEM_DUE_ODOM_TWIST | TELEM_DUE_WHEEL_STATE)

#define TELEM_PERIOD_MIN_MS 1u       /* a period of 0 ms is taken as 1 ms */
#define TELEM_PERIOD_MAX_MS 1000000u /* 1000 s: keeps periods far below 2^31 us */

typedef struct {
    uint32_t period_us; /* current period, us */
    uint32_t next_us;   /* absolute time the group is next due, us */
} telem_sched_t;

typedef struct {
    telem_sched_t heartbeat; /* HEARTBEAT + POWER_STATE */
    telem_sched_t odom;      /* ODOM_POSE + ODOM_TWIST + WHEEL_STATE */
} telem_t;

/* Start both schedules at now_us with the given periods in ms (parameters 13
 * and 14, raw; clamped to [TELEM_PERIOD_MIN_MS, TELEM_PERIOD_MAX_MS]).
 * The heartbeat group is due at now_us, the odom group at
 * now_us + (odom_period_ms / 2) ms. */
void telem_init(telem_t *t, uint32_t now_us, uint32_t odom_period_ms,
                uint32_t heartbeat_period_ms);

/* The messages due at now_us, as a mask of TELEM_DUE_* bits (0 when none),
 * and advance the deadlines of the groups returned. Call once per step with a
 * non-decreasing now_us (modulo 2^32). */
uint32_t telem_due(telem_t *t, uint32_t now_us);

/* Change a period at run time (a parameter write; raw ms, clamped as in
 * telem_init). The next deadline becomes the previous deadline + the new
 * period; if that is already past, the message goes out at the next
 * telem_due and the schedule resynchronises from there. */
void telem_set_odom_period(telem_t *t, uint32_t odom_period_ms);
void telem_set_heartbeat_period(telem_t *t, uint32_t heartbeat_period_ms);

#endif /* DDRIVE_TELEM_H */
