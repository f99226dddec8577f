/*
 * diffdrive.c - kinematics and command limits (see diffdrive.h).
 */
#include "diffdrive.h"

#include "ddrive_params.h"

/* round(num * 2^shift / den) for num >= 0, den > 0 with num * 2^shift < 2^63 */
static int64_t ratio_q(int64_t num, int64_t den, unsigned shift)
{
    return ((num << shift) + den / 2) / den;
}

/* The inverses below divide by the ratio: the DBC's range must stay positive. */
typedef char diffdrive_ratio_range_positive[(PARAM_WHEEL_DIAMETER_RATIO_MIN_RAW > 0) ? 1 : -1];
/* The overflow bounds in the comments here and in odom.c assume these ranges at most. */
typedef char diffdrive_geometry_ranges[(PARAM_WHEEL_RADIUS_MIN_RAW > 0 &&
                                        PARAM_WHEEL_RADIUS_MAX_RAW <= 500000 &&
                                        PARAM_WHEEL_SEPARATION_MIN_RAW > 0 &&
                                        PARAM_WHEEL_SEPARATION_MAX_RAW <= 2000000) ? 1 : -1];

bool diffdrive_geometry_ok(int32_t wheel_radius_um, int32_t wheel_separation_um,
                           int32_t diameter_ratio_ppm)
{
    return wheel_radius_um >= PARAM_WHEEL_RADIUS_MIN_RAW &&
           wheel_radius_um <= PARAM_WHEEL_RADIUS_MAX_RAW &&
           wheel_separation_um >= PARAM_WHEEL_SEPARATION_MIN_RAW &&
           wheel_separation_um <= PARAM_WHEEL_SEPARATION_MAX_RAW &&
           diameter_ratio_ppm >= PARAM_WHEEL_DIAMETER_RATIO_MIN_RAW &&
           diameter_ratio_ppm <= PARAM_WHEEL_DIAMETER_RATIO_MAX_RAW;
}

bool diffdrive_side_scale(int32_t diameter_ratio_ppm, q30_t k_q30[2])
{
    if (diameter_ratio_ppm < PARAM_WHEEL_DIAMETER_RATIO_MIN_RAW ||
        diameter_ratio_ppm > PARAM_WHEEL_DIAMETER_RATIO_MAX_RAW)
        return false;
    /* 2 / (E_d + 1) = 2e6 / (ppm + 1e6): 2e6 2^30 < 2^51 */
    const int64_t den = (int64_t)diameter_ratio_ppm + 1000000;
    k_q30[DIFFDRIVE_LEFT] = (q30_t)ratio_q(2000000, den, 30u);
    k_q30[DIFFDRIVE_RIGHT] = (q30_t)((int64_t)2 * FX_Q30_ONE - k_q30[DIFFDRIVE_LEFT]); /* sum 2 */
    return true;
}

bool diffdrive_cfg_set_geometry(diffdrive_cfg_t *cfg, int32_t wheel_radius_um,
                                int32_t wheel_separation_um, int32_t diameter_ratio_ppm)
{
    q30_t k[2];
    if (!diffdrive_geometry_ok(wheel_radius_um, wheel_separation_um, diameter_ratio_ppm) ||
        !diffdrive_side_scale(diameter_ratio_ppm, k))
        return false;
    /* r_k = 2 r n_k / (ppm + 1e6), n_l = 1e6, n_r = ppm: the inverses as exact
     * ratios (1e6 (ppm + 1e6) 2^20 < 2^62, sep (ppm + 1e6) 2^20 < 2^63) */
    const int64_t r = wheel_radius_um, sep = wheel_separation_um;
    const int64_t den = (int64_t)diameter_ratio_ppm + 1000000;
    const int64_t n[2] = { 1000000, diameter_ratio_ppm };
    const int64_t r_half = ratio_q(r, 2000000, 32u), r_over_2b = ratio_q(r, sep, 24u);
    for (int s = 0; s < 2; s++) {
        cfg->inv_r_q20[s] = ratio_q(1000000 * den, 2 * r * n[s], 20u);
        cfg->b_over_r_q20[s] = ratio_q(sep * den, 4 * r * n[s], 20u);
        cfg->r_half_q32[s] = fx_rshift_round64(r_half * k[s], 30u);       /* < 2^61 */
        cfg->r_over_2b_q24[s] = fx_rshift_round64(r_over_2b * k[s], 30u); /* < 2^60 */
    }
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
    const int64_t v = twist.v_m_s, w = twist.w_rad_s;
    diffdrive_wheels_t out;
    out.left_rad_s = fx_sat32(fx_rshift_round64(
        v * cfg->inv_r_q20[DIFFDRIVE_LEFT] - w * cfg->b_over_r_q20[DIFFDRIVE_LEFT], 20u));
    out.right_rad_s = fx_sat32(fx_rshift_round64(
        v * cfg->inv_r_q20[DIFFDRIVE_RIGHT] + w * cfg->b_over_r_q20[DIFFDRIVE_RIGHT], 20u));
    return out;
}

diffdrive_twist_t diffdrive_from_wheels(const diffdrive_cfg_t *cfg, diffdrive_wheels_t wheels)
{
    const int64_t l = wheels.left_rad_s, r = wheels.right_rad_s;
    diffdrive_twist_t out; /* products < 2^61.1 and < 2^59.7: their sums fit */
    out.v_m_s = fx_sat32(fx_rshift_round64(
        r * cfg->r_half_q32[DIFFDRIVE_RIGHT] + l * cfg->r_half_q32[DIFFDRIVE_LEFT], 32u));
    out.w_rad_s = fx_sat32(fx_rshift_round64(
        r * cfg->r_over_2b_q24[DIFFDRIVE_RIGHT] - l * cfg->r_over_2b_q24[DIFFDRIVE_LEFT], 24u));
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
    /* each wheel's speed allowed by max_linear_speed, vmax / r_k (rad/s Q.16,
     * < 2^31 * 220, capped); the common factor num / den is the smallest
     * wmax_k / |w_k| below 1 (cross-multiplied: < 2^62) */
    const int64_t a[2] = { wheels.left_rad_s < 0 ? -(int64_t)wheels.left_rad_s : wheels.left_rad_s,
                           wheels.right_rad_s < 0 ? -(int64_t)wheels.right_rad_s : wheels.right_rad_s };
    int64_t num = 1, den = 1;
    for (int s = 0; s < 2; s++) {
        int64_t wmax = fx_rshift_round64((int64_t)cfg->max_v_m_s * cfg->inv_r_q20[s], 20u);
        if (wmax > INT32_MAX)
            wmax = INT32_MAX;
        if (a[s] > wmax && wmax * den < num * a[s]) {
            num = wmax;
            den = a[s];
        }
    }
    if (num != den) {
        wheels.left_rad_s = scale(wheels.left_rad_s, num, den);
        wheels.right_rad_s = scale(wheels.right_rad_s, num, den);
    }
    /* then the implied yaw rate (scaling is linear, so the first clamp holds) */
    int64_t diff = (int64_t)wheels.right_rad_s * cfg->r_over_2b_q24[DIFFDRIVE_RIGHT] -
                   (int64_t)wheels.left_rad_s * cfg->r_over_2b_q24[DIFFDRIVE_LEFT]; /* Q.40 */
    int64_t w = diff < 0 ? -diff : diff;
    int64_t wlim = (int64_t)cfg->max_w_rad_s << 24;             /* Q.40 */
    if (w > wlim) {
        /* s = wlim / w, with w rounded up so the result never exceeds the limit */
        num = cfg->max_w_rad_s;
        den = (w + ((int64_t)1 << 24) - 1) >> 24;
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
