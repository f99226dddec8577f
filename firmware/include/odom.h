/*
 * odom.h - wheel odometry of the axle midpoint A by exact arc integration of
 * encoder counts, in fixed point (docs/model.md §1-2; docs/firmware.md §5).
 *
 * Each side k has its own radius r_k (wheel_diameter_ratio E_d = D_R / D_L
 * with the mean radius r, docs/imperfections.md §10; equal when E_d = 1).
 * Per update with count deltas dl, dr:
 *   ds      = (r_r dphi_r + r_l dphi_l) / 2 = (pi / cpr) (r_r dr + r_l dl)  travel of A
 *   dtheta  = (r_r dphi_r - r_l dphi_l) / (2 b) = (2 pi / (cpr 2b)) (r_r dr - r_l dl)
 *   theta_mid = theta + dtheta / 2,  h = dtheta / 2
 *   x += ds cos(theta_mid) sin(h)/h,  y += ds sin(theta_mid) sin(h)/h
 * which is exact for a constant-curvature arc. The heading is a function of
 * the cumulative counts N_r, N_l only, theta = theta0 + c_r N_r - c_l N_l,
 * c_k = 2 pi r_k / (cpr 2b), held as a 64-bit binary angle (2^64 = one turn,
 * advanced by dr and dl times one 64-bit constant per side, exact fractions
 * of the parameters, wrapping modulo whole turns), so heading error does not
 * grow with distance (3e-20 turn per count). Position: int64 Q23.40 m.
 * Measured: 1 km of mixed driving stays within 1 mm (in fact ~2e-8 m, for
 * E_d = 0.9, 1, 1.003 and 1.1) of the same algorithm in IEEE binary64 on the
 * same counts (test_odom).
 *
 * Twist: v, w come from the wheel speeds the caller already has (speed_est,
 * rad/s), through diffdrive_from_wheels() (the same per-side radii): smoother
 * than counts over the odometry period and free.
 *
 * Pure: no HAL, no globals. Not for interrupt context.
 */
#ifndef DDRIVE_ODOM_H
#define DDRIVE_ODOM_H

#include <stdbool.h>
#include <stdint.h>

#include "diffdrive.h"
#include "fx.h"

#define ODOM_MAX_DELTA_COUNTS 1048576 /* |dl|, |dr| per update: larger deltas are clamped */

/* Derived constants, per side [DIFFDRIVE_LEFT/RIGHT]; fill with odom_cfg_init().
 * Read-only afterwards. */
typedef struct {
    int64_t ds_per_count_q44[2];          /* r_k pi / cpr: m of A per count of side k, Q.44 */
    uint64_t half_turn_per_count_q64[2];  /* r_k / (2 cpr 2b): turns of dtheta/2 per count, 2^-64 turn */
    int64_t half_rad_per_count_q36[2];    /* pi r_k / (cpr 2b): rad of dtheta/2 per count, Q.36 */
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

/* From the raw parameters: wheel_radius um (5000..500000, the mean radius),
 * wheel_separation um (20000..2000000, = 2b), encoder_cpr counts per wheel rev
 * (16..1000000), wheel_diameter_ratio ppm (diffdrive_side_scale's range).
 * Returns false (cfg untouched) when out of range. */
__attribute__((warn_unused_result))
bool odom_cfg_init(odom_cfg_t *cfg, int32_t wheel_radius_um, int32_t wheel_separation_um,
                   int32_t encoder_cpr, int32_t diameter_ratio_ppm);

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

#endif /* DDRIVE_ODOM_H */
