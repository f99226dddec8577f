/*
 * odom.h - wheel odometry of the axle midpoint A by exact arc integration of
 * encoder counts, in fixed point (docs/model.md §1-2; docs/firmware.md §5).
 *
 * Per update with count deltas dl, dr (dn = dr + dl, dd = dr - dl):
 *   ds      = r (dphi_r + dphi_l) / 2 = (r pi / cpr) dn           travel of A
 *   dtheta  = r (dphi_r - dphi_l) / (2 b) = (2 pi r / (cpr 2b)) dd
 *   theta_mid = theta + dtheta / 2,  h = dtheta / 2
 *   x += ds cos(theta_mid) sin(h)/h,  y += ds sin(theta_mid) sin(h)/h
 * which is exact for a constant-curvature arc. The heading is a function of
 * the cumulative count difference D only, theta = theta0 + (2 pi r / (cpr 2b)) D,
 * held as a 64-bit binary angle (2^64 = one turn, advanced by dd times a
 * 64-bit constant, wrapping modulo whole turns), so heading error does not
 * grow with distance (5e-20 turn per count). Position: int64 Q23.40 m.
 * Measured: 1 km of mixed driving stays within 1 mm (in fact ~1e-8 m) of the
 * same algorithm in IEEE binary64 on the same counts (test_odom).
 *
 * Twist: v, w come from the wheel speeds the caller already has (speed_est,
 * rad/s), through odom_get_twist(): smoother than counts over the odometry
 * period and free.
 *
 * Pure: no HAL, no globals. Not for interrupt context.
 */
#ifndef DDRIVE_ODOM_H
#define DDRIVE_ODOM_H

#include <stdbool.h>
#include <stdint.h>

#include "fx.h"

#define ODOM_MAX_DELTA_COUNTS 1048576 /* |dl|, |dr| per update: larger deltas are clamped */

/* Derived constants; fill with odom_cfg_init(). Read-only afterwards. */
typedef struct {
    int64_t ds_per_count_q44;    /* r pi / cpr: m of A per count of dn, Q.44 */
    uint64_t half_turn_per_count_q64; /* r / (2 cpr 2b): turns of dtheta/2 per count of dd, 2^-64 turn */
    int64_t half_rad_per_count_q36;   /* pi r / (cpr 2b): rad of dtheta/2 per count of dd, Q.36 */
    int64_t r_half_q32;          /* r / 2, m, Q.32 (twist) */
    int64_t r_over_2b_q24;       /* r / 2b, Q.24 (twist) */
} odom_cfg_t;

typedef struct {
    q40_t x_q40;                 /* x of A, m, Q23.40 */
    q40_t y_q40;                 /* y of A, m, Q23.40 */
    uint64_t heading_bam64;      /* theta, 2^64 = one turn */
} odom_t;

typedef struct {
    q16_t x_m;                   /* m, Q15.16 (saturates at +-32768 m) */
    q16_t y_m;                   /* m, Q15.16 */
    q29_t theta_rad;             /* rad, Q2.29, wrapped to (-pi, pi] */
} odom_pose_t;

/* From the raw parameters: wheel_radius um (5000..500000), wheel_separation um
 * (20000..2000000, = 2b), encoder_cpr counts per wheel rev (16..1000000).
 * Returns false (cfg untouched) when out of range. */
__attribute__((warn_unused_result))
bool odom_cfg_init(odom_cfg_t *cfg, int32_t wheel_radius_um, int32_t wheel_separation_um,
                   int32_t encoder_cpr);

/* Pose (0, 0, 0). */
void odom_init(odom_t *o);

/* SET_POSE: x, y in m (Q15.16), theta in rad (Q2.29, any value; wrapped). */
void odom_reset(odom_t *o, q16_t x_m, q16_t y_m, q29_t theta_rad);

/* Integrate one update: count deltas of the left and right wheel since the
 * previous update (wrap-safe (int16_t)(now - prev) of the registers, or sums
 * of them), |d| <= ODOM_MAX_DELTA_COUNTS (clamped beyond). Call it every
 * control step for the best arc accuracy. */
void odom_update(odom_t *o, const odom_cfg_t *cfg, int32_t d_left, int32_t d_right);

/* Current pose, for ODOM_POSE. */
odom_pose_t odom_get_pose(const odom_t *o);

/* Body twist from the wheel speeds (rad/s, Q15.16, e.g. speed_est's):
 * v = r (w_r + w_l) / 2 (m/s), w = r (w_r - w_l) / 2b (rad/s), Q15.16, saturating. */
void odom_get_twist(const odom_cfg_t *cfg, q16_t left_rad_s, q16_t right_rad_s, q16_t *v_m_s,
                    q16_t *w_rad_s);

#endif /* DDRIVE_ODOM_H */
