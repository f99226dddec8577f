/*
 * diffdrive.h - differential-drive kinematics and command limits, after
 * ros2_control's diff_drive_controller (speed_limiter.cpp), in (v, w) space:
 *
 *   each axis: clamp the velocity to +-max, then limit its change to
 *   +-max_accel * dt from the previous command (jerk limiting omitted).
 *
 * Order: ros2's SpeedLimiter::limit() applies jerk, acceleration, then
 * velocity; here the velocity clamp comes first (as the team's brief says) so a
 * speed limit lowered while moving is approached at the deceleration limit, not
 * by a step. With the previous command inside the limits the two orders agree.
 * A STOP is diffdrive_limit() with a zero target: it ramps down at the
 * acceleration limits (immediately when they are 0 = no limit).
 *
 * Kinematics (docs/model.md §2) with a radius per side (docs/imperfections.md
 * §10: r_l = r 2 / (E_d + 1), r_r = r 2 / (1/E_d + 1), E_d = D_R / D_L, mean r):
 * v = (r_r w_r + r_l w_l) / 2, w = (r_r w_r - r_l w_l) / (2 b), inversely
 * w_r = (v + b w) / r_r, w_l = (v - b w) / r_l, b = separation / 2.
 *
 * Pure: no HAL, no globals, dt passed in; reentrant.
 */
#ifndef DDRIVE_DIFFDRIVE_H
#define DDRIVE_DIFFDRIVE_H

#include <stdbool.h>
#include <stdint.h>

#include "fx.h"

#define DIFFDRIVE_MAX_DT_US 100000u /* a longer dt is treated as 100 ms */

typedef struct {
    q16_t v_m_s;   /* forward speed of the axle midpoint A, m/s, Q15.16 */
    q16_t w_rad_s; /* yaw rate, rad/s, Q15.16 (positive = counter-clockwise) */
} diffdrive_twist_t;

typedef struct {
    q16_t left_rad_s;  /* left wheel speed, rad/s, Q15.16, positive = forward */
    q16_t right_rad_s; /* right wheel speed, rad/s, Q15.16 */
} diffdrive_wheels_t;

/* Index of a side in the per-side arrays below (as hal.h's HAL_SIDE_*). */
#define DIFFDRIVE_LEFT 0
#define DIFFDRIVE_RIGHT 1

typedef struct {
    /* geometry (diffdrive_cfg_set_geometry), per side [DIFFDRIVE_LEFT/RIGHT] */
    int64_t inv_r_q20[2];     /* 1 / r_k, 1/m, Q.20 */
    int64_t b_over_r_q20[2];  /* b / r_k, Q.20 */
    int64_t r_half_q32[2];    /* r_k / 2, m, Q.32 */
    int64_t r_over_2b_q24[2]; /* r_k / (2 b), Q.24 */
    /* limits (diffdrive_cfg_set_limits) */
    q16_t max_v_m_s;         /* |v| limit, m/s, Q15.16, >= 0 */
    q16_t max_w_rad_s;       /* |w| limit, rad/s, Q15.16, >= 0 */
    q16_t max_accel_m_s2;    /* |dv/dt| limit, m/s^2, Q15.16; 0 = no limit */
    q16_t max_alpha_rad_s2;  /* |dw/dt| limit, rad/s^2, Q15.16; 0 = no limit */
} diffdrive_cfg_t;

/* The radius of each side over the mean radius, from wheel_diameter_ratio E_d
 * = D_R / D_L in ppm (the parameter's raw value and range, PARAM_WHEEL_DIAMETER_
 * RATIO_MIN_RAW..MAX_RAW): k_l = 2 / (E_d + 1), k_r = 2 E_d / (E_d + 1), Q1.30,
 * k_l rounded, k_r = 2 - k_l (the mean radius exactly). Returns false (k
 * untouched) out of range. */
__attribute__((warn_unused_result))
bool diffdrive_side_scale(int32_t diameter_ratio_ppm, q30_t k_q30[2]);

/* True when wheel_radius (um), wheel_separation (um) and wheel_diameter_ratio
 * (ppm) are within the DBC's parameter ranges (ddrive_params.h), which the
 * fixed-point bounds of diffdrive and odom assume (checked at build time). */
bool diffdrive_geometry_ok(int32_t wheel_radius_um, int32_t wheel_separation_um,
                           int32_t diameter_ratio_ppm);

/* Geometry from the raw parameters: wheel_radius (the mean radius) and
 * wheel_separation in um (the DBC's parameter ranges 5000..500000 and
 * 20000..2000000), wheel_diameter_ratio in ppm (diffdrive_side_scale). Returns
 * false (cfg untouched) when out of range. */
__attribute__((warn_unused_result))
bool diffdrive_cfg_set_geometry(diffdrive_cfg_t *cfg, int32_t wheel_radius_um,
                                int32_t wheel_separation_um, int32_t diameter_ratio_ppm);

/* Limits from the raw parameters: max_linear_speed 0.001 m/s, max_angular_speed
 * 0.001 rad/s, max_linear_accel 0.001 m/s^2, max_angular_accel 0.001 rad/s^2
 * (0 = no limit for the accelerations). Negative raws are taken as 0. */
void diffdrive_cfg_set_limits(diffdrive_cfg_t *cfg, int32_t max_linear_speed_raw,
                              int32_t max_angular_speed_raw, int32_t max_linear_accel_raw,
                              int32_t max_angular_accel_raw);

/* The limited command for this step: target clamped to the speed limits, then
 * moved from prev (the previous limited command) by at most max_accel * dt per
 * axis. dt_us since the previous command (clamped to DIFFDRIVE_MAX_DT_US; 0 =
 * no change allowed where an acceleration limit is set). A nonzero
 * acceleration limit always allows at least 1 LSB (1.5e-5) per step, so tiny
 * limits still ramp. */
diffdrive_twist_t diffdrive_limit(const diffdrive_cfg_t *cfg, diffdrive_twist_t target,
                                  diffdrive_twist_t prev, uint32_t dt_us);

/* Inverse kinematics: body twist -> wheel speeds (rad/s), saturating. */
diffdrive_wheels_t diffdrive_to_wheels(const diffdrive_cfg_t *cfg, diffdrive_twist_t twist);

/* Forward kinematics: wheel speeds -> body twist, saturating. */
diffdrive_twist_t diffdrive_from_wheels(const diffdrive_cfg_t *cfg, diffdrive_wheels_t wheels);

/* CMD_WHEELS clamp: scale both wheel targets by one common factor s in [0, 1]
 * (preserving their ratio, hence the path's curvature) so that each wheel's
 * rim speed r_k |w_k| <= max_linear_speed and the implied |w| = |r_r w_r -
 * r_l w_l| / (2 b) <= max_angular_speed. Targets already inside are returned unchanged. */
diffdrive_wheels_t diffdrive_clamp_wheels(const diffdrive_cfg_t *cfg, diffdrive_wheels_t wheels);

#endif /* DDRIVE_DIFFDRIVE_H */
