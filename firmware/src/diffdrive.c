/*
 * diffdrive.c - kinematics and command limits (see diffdrive.h).
 */
#include "diffdrive.h"

/* round(num * 2^shift / den) for num >= 0, den > 0 with num * 2^shift < 2^63 */
static int64_t ratio_q(int64_t num, int64_t den, unsigned shift)
{
    return ((num << shift) + den / 2) / den;
}

bool diffdrive_cfg_set_geometry(diffdrive_cfg_t *cfg, int32_t wheel_radius_um,
                                int32_t wheel_separation_um)
{
    if (wheel_radius_um < 5000 || wheel_radius_um > 500000)
        return false;
    if (wheel_separation_um < 20000 || wheel_separation_um > 2000000)
        return false;
    cfg->inv_r_q20 = ratio_q(1000000, wheel_radius_um, 20u);
    cfg->b_over_r_q20 = ratio_q(wheel_separation_um, 2 * (int64_t)wheel_radius_um, 20u);
    cfg->r_half_q32 = ratio_q(wheel_radius_um, 2000000, 32u);
    cfg->r_over_2b_q24 = ratio_q(wheel_radius_um, wheel_separation_um, 24u);
    return true;
}

void diffdrive_cfg_set_limits(diffdrive_cfg_t *cfg, int32_t max_linear_speed_raw,
                              int32_t max_angular_speed_raw, int32_t max_linear_accel_raw,
                              int32_t max_angular_accel_raw)
{
    cfg->max_v_m_s = fx_q16_from_scaled(max_linear_speed_raw > 0 ? max_linear_speed_raw : 0, 1000);
    cfg->max_w_rad_s = fx_q16_from_scaled(max_angular_speed_raw > 0 ? max_angular_speed_raw : 0, 1000);
    cfg->max_accel_m_s2 = fx_q16_from_scaled(max_linear_accel_raw > 0 ? max_linear_accel_raw : 0, 1000);
    cfg->max_alpha_rad_s2 =
        fx_q16_from_scaled(max_angular_accel_raw > 0 ? max_angular_accel_raw : 0, 1000);
}

/* One axis of ros2's SpeedLimiter (velocity, then acceleration). */
static q16_t limit_axis(q16_t target, q16_t prev, q16_t vmax, q16_t amax, uint32_t dt_us)
{
    int64_t v = target;
    if (v > vmax)
        v = vmax;
    if (v < -(int64_t)vmax)
        v = -(int64_t)vmax;
    if (amax > 0) {
        /* dv = amax * dt (2^40 / 1e6 = 1099511.6; amax < 2^31, dt < 2^17) */
        int64_t dv = ((int64_t)amax * dt_us * 1099512 + ((int64_t)1 << 39)) >> 40;
        if (dv < 1 && dt_us > 0u)
            dv = 1;
        int64_t d = v - prev;
        if (d > dv)
            d = dv;
        if (d < -dv)
            d = -dv;
        v = (int64_t)prev + d;
    }
    return fx_sat32(v);
}

diffdrive_twist_t diffdrive_limit(const diffdrive_cfg_t *cfg, diffdrive_twist_t target,
                                  diffdrive_twist_t prev, uint32_t dt_us)
{
    if (dt_us > DIFFDRIVE_MAX_DT_US)
        dt_us = DIFFDRIVE_MAX_DT_US;
    diffdrive_twist_t out;
    out.v_m_s = limit_axis(target.v_m_s, prev.v_m_s, cfg->max_v_m_s, cfg->max_accel_m_s2, dt_us);
    out.w_rad_s =
        limit_axis(target.w_rad_s, prev.w_rad_s, cfg->max_w_rad_s, cfg->max_alpha_rad_s2, dt_us);
    return out;
}

diffdrive_wheels_t diffdrive_to_wheels(const diffdrive_cfg_t *cfg, diffdrive_twist_t twist)
{
    /* |v|, |w| < 2^31 and factors < 2^28: products < 2^59 */
    int64_t v = (int64_t)twist.v_m_s * cfg->inv_r_q20;
    int64_t bw = (int64_t)twist.w_rad_s * cfg->b_over_r_q20;
    diffdrive_wheels_t out;
    out.left_rad_s = fx_sat32(fx_rshift_round64(v - bw, 20u));
    out.right_rad_s = fx_sat32(fx_rshift_round64(v + bw, 20u));
    return out;
}

diffdrive_twist_t diffdrive_from_wheels(const diffdrive_cfg_t *cfg, diffdrive_wheels_t wheels)
{
    int64_t sum = (int64_t)wheels.right_rad_s + wheels.left_rad_s;  /* < 2^32 */
    int64_t diff = (int64_t)wheels.right_rad_s - wheels.left_rad_s; /* < 2^32 */
    diffdrive_twist_t out;
    out.v_m_s = fx_sat32(fx_rshift_round64(sum * cfg->r_half_q32, 32u));     /* < 2^62 */
    out.w_rad_s = fx_sat32(fx_rshift_round64(diff * cfg->r_over_2b_q24, 24u)); /* < 2^61 */
    return out;
}

/* x * num / den rounded towards zero (so a scaled value never exceeds its
 * limit), 0 <= num <= den, den > 0. */
static q16_t scale(q16_t x, int64_t num, int64_t den)
{
    int64_t p = (int64_t)x * num; /* |x| <= 2^31, num <= 2^31: |p| <= 2^62 */
    return (q16_t)(p / den);
}

diffdrive_wheels_t diffdrive_clamp_wheels(const diffdrive_cfg_t *cfg, diffdrive_wheels_t wheels)
{
    /* wheel speed allowed by max_linear_speed: vmax / r, rad/s Q.16 (< 2^31 * 200) */
    int64_t wmax = fx_rshift_round64((int64_t)cfg->max_v_m_s * cfg->inv_r_q20, 20u);
    if (wmax > INT32_MAX)
        wmax = INT32_MAX;
    int64_t al = wheels.left_rad_s < 0 ? -(int64_t)wheels.left_rad_s : wheels.left_rad_s;
    int64_t ar = wheels.right_rad_s < 0 ? -(int64_t)wheels.right_rad_s : wheels.right_rad_s;
    int64_t m = al > ar ? al : ar;
    if (m > wmax) {
        wheels.left_rad_s = scale(wheels.left_rad_s, wmax, m);
        wheels.right_rad_s = scale(wheels.right_rad_s, wmax, m);
    }
    /* then the implied yaw rate (scaling is linear, so the first clamp holds) */
    int64_t diff = (int64_t)wheels.right_rad_s - wheels.left_rad_s;
    int64_t w = (diff < 0 ? -diff : diff) * cfg->r_over_2b_q24; /* Q.40 */
    int64_t wlim = (int64_t)cfg->max_w_rad_s << 24;             /* Q.40 */
    if (w > wlim) {
        /* s = wlim / w, with w rounded up so the result never exceeds the limit */
        int64_t num = cfg->max_w_rad_s, den = (w + ((int64_t)1 << 24) - 1) >> 24;
        if (den > 0) {
            wheels.left_rad_s = scale(wheels.left_rad_s, num, den);
            wheels.right_rad_s = scale(wheels.right_rad_s, num, den);
        } else {
            wheels.left_rad_s = 0;
            wheels.right_rad_s = 0;
        }
    }
    return wheels;
}
