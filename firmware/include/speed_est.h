/*
 * speed_est.h - wheel speed from encoder counts: a second-order tracking loop
 * (phase-locked loop), as ODrive's encoder estimator:
 *
 *   pos_est += dt * vel_est;  d = pos_meas - pos_est;
 *   pos_est += dt * kp * d;   vel_est += dt * ki * d;   kp = 2 bw, ki = bw^2
 *
 * (critically damped, bandwidth bw rad/s). It is fed the wrap-safe count delta
 * of each step (the caller takes (int16_t)(now - prev) of the 16-bit register)
 * and accumulates the position itself, so counter wraps are invisible. Only the
 * estimation error pos_est - pos_meas is stored (Q.24 counts), so nothing grows
 * with distance. At 1920 counts/rev and bw = SPEED_EST_DEFAULT_BANDWIDTH_RAD_S a
 * steady 1 rad/s reads within 0.5 % averaged over 0.1 s (test_speed_est).
 *
 * Pure: no HAL, no globals, dt passed in. Not for interrupt context (the state
 * is the caller's; one writer).
 */
#ifndef DDRIVE_SPEED_EST_H
#define DDRIVE_SPEED_EST_H

#include <stdbool.h>
#include <stdint.h>

#include "fx.h"

#define SPEED_EST_DEFAULT_BANDWIDTH_RAD_S 250 /* tuned with wheel_ctl (test_wheel_ctl) */
#define SPEED_EST_MAX_BANDWIDTH_RAD_S 250     /* kp*dt <= 1 at the longest dt */
#define SPEED_EST_MAX_DT_US 2000u             /* longer steps are treated as 2 ms */
#define SPEED_EST_MAX_ERROR_COUNTS 4096       /* |pos_est - pos_meas| clamp (re-acquires) */

/* Derived constants; fill with speed_est_cfg_init(). Read-only afterwards. */
typedef struct {
    int32_t encoder_cpr;        /* counts per wheel revolution, 16..1000000 */
    int32_t bandwidth_rad_s;    /* PLL bandwidth bw, 1..SPEED_EST_MAX_BANDWIDTH_RAD_S */
    int64_t kp_per_s_q16;       /* 2 bw, 1/s, Q.16 */
    int64_t ki_per_s2_q8;       /* bw^2, 1/s^2, Q.8 */
    int64_t rad_per_count_q32;  /* 2 pi / cpr, rad, Q.32 */
    int64_t vel_limit_q16;      /* |vel_est| clamp, counts/s Q.16 (keeps rad/s < 32000) */
} speed_est_cfg_t;

/* Estimator state, owned by the caller (one per wheel). */
typedef struct {
    int64_t pos_counts;         /* accumulated measured position, counts */
    int64_t err_q24;            /* pos_est - pos_meas, counts, Q.24 */
    int64_t vel_q16;            /* vel_est, counts/s, Q.16 */
    q16_t speed_rad_s;          /* last output: wheel speed, rad/s, Q15.16 */
    uint32_t dt_us;             /* dt the cached gains below are for (0 = none) */
    int64_t kp_per_s_q16;       /* cfg gain the cache was computed from */
    int64_t dt_q24;             /* dt, s, Q.24 */
    int64_t kp_dt_q16;          /* kp dt, Q.16 */
    int64_t ki_dt_q16;          /* ki dt, 1/s, Q.16 */
} speed_est_t;

/* Fill cfg from encoder_cpr (counts per wheel rev, the raw parameter) and the
 * bandwidth in rad/s. Returns false (cfg untouched) when either is out of range. */
__attribute__((warn_unused_result))
bool speed_est_cfg_init(speed_est_cfg_t *cfg, int32_t encoder_cpr, int32_t bandwidth_rad_s);

/* Zero the state: position 0, speed 0, estimate locked on the current position. */
void speed_est_init(speed_est_t *se);

/* Forget the speed estimate (speed 0, estimate locked on the measured
 * position); keeps the accumulated position. */
void speed_est_reset(speed_est_t *se);

/* One step: delta_counts since the previous call (wrap-safe int16 difference,
 * any int32 accepted), dt_us since the previous call (clamped to
 * 0..SPEED_EST_MAX_DT_US; 0 accumulates the position only). Returns the wheel
 * speed estimate in rad/s, Q15.16 (also kept in se->speed_rad_s). */
q16_t speed_est_update(speed_est_t *se, const speed_est_cfg_t *cfg, int32_t delta_counts,
                       uint32_t dt_us);

#endif /* DDRIVE_SPEED_EST_H */
