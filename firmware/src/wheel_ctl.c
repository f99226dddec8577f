/*
 * wheel_ctl.c - wheel speed PI with back-EMF feedforward (see wheel_ctl.h).
 */
#include "wheel_ctl.h"

static int32_t nonneg(int32_t x)
{
    return x > 0 ? x : 0;
}

void wheel_ctl_cfg_from_params(wheel_ctl_cfg_t *cfg, int32_t speed_kp_raw, int32_t speed_ki_raw,
                               int32_t current_limit_raw, const wheel_ctl_motor_t *motor)
{
    cfg->kp_v_per_rad_s = fx_q16_from_scaled(nonneg(speed_kp_raw), 1000);
    cfg->ki_v_per_rad = fx_q16_from_scaled(nonneg(speed_ki_raw), 1000);
    /* kff = N K_w: (N x 1000) (K_w x 10^7) 2^16 / 10^10, rounded; at most
     * 10^6 x 10^7 x 2^16 < 2^63, and at most 10^3 V per rad/s < 2^15 */
    const uint64_t nk = (uint64_t)(uint32_t)nonneg(motor->gear_ratio_milli) *
                        (uint64_t)(uint32_t)nonneg(motor->back_emf_1e7_v_s_per_rad);
    cfg->kff_v_per_rad_s = (q16_t)((nk * 65536u + 5000000000u) / 10000000000u);
    cfg->current_limit_ma = nonneg(current_limit_raw);
    cfg->kcl_v_per_a = fx_q16_from_scaled(nonneg(motor->resistance_1e4_ohm), 10000);
}

void wheel_ctl_init(wheel_ctl_t *w)
{
    wheel_ctl_reset(w);
}

void wheel_ctl_reset(wheel_ctl_t *w)
{
    w->integral_q32 = 0;
    w->voltage_v = 0;
    w->duty_q15 = 0;
    w->saturated = false;
    w->current_limited = false;
}

int16_t wheel_ctl_step(wheel_ctl_t *w, const wheel_ctl_cfg_t *cfg, q16_t target_rad_s,
                       q16_t speed_rad_s, int32_t current_ma, uint32_t battery_mv, uint32_t dt_us)
{
    if (battery_mv < WHEEL_CTL_MIN_BATTERY_MV) {
        /* no usable supply: output nothing, and do not integrate */
        w->voltage_v = 0;
        w->duty_q15 = 0;
        w->saturated = true;
        w->current_limited = false;
        return 0;
    }
    if (battery_mv > 65535u)
        battery_mv = 65535u; /* keeps V_q16 * 500 below 2^31 */
    if (dt_us > WHEEL_CTL_MAX_DT_US)
        dt_us = WHEEL_CTL_MAX_DT_US;

    /* All intermediate values are int64 Q.16 (V or rad/s) well below 2^50. */
    const int64_t vbat = (int64_t)((battery_mv * 8192u + 62u) / 125u); /* mV -> V (x 65.536) */
    const int64_t e = (int64_t)target_rad_s - speed_rad_s;             /* |e| < 2^32 */
    const int64_t ff = fx_rshift_round64((int64_t)cfg->kff_v_per_rad_s * target_rad_s, 16u);
    const int64_t p = fx_rshift_round64((int64_t)cfg->kp_v_per_rad_s * e, 16u);

    /* output window: the battery, narrowed by the current-limit window around
     * the voltage applied last step */
    int64_t hi = vbat, lo = -vbat;
    if (cfg->current_limit_ma > 0) {
        int64_t i_q16 = ((int64_t)current_ma * 4294967 + (1 << 15)) >> 16; /* mA -> A (x 65.536) */
        int64_t lim_q16 = ((int64_t)cfg->current_limit_ma * 4294967 + (1 << 15)) >> 16;
        int64_t up = fx_rshift_round64((int64_t)cfg->kcl_v_per_a * (lim_q16 - i_q16), 16u);
        int64_t dn = fx_rshift_round64((int64_t)cfg->kcl_v_per_a * (lim_q16 + i_q16), 16u);
        /* lo <= hi: up + dn = 2 kcl I_lim >= 0, and clamping keeps the order */
        hi = fx_clamp64((int64_t)w->voltage_v + up, -vbat, vbat);
        lo = fx_clamp64((int64_t)w->voltage_v - dn, -vbat, vbat);
    }

    /* integral candidate I + ki e dt, dt in s Q.32 (2^50 / 1e6 = 1125899906.8):
     * with |e| clamped to 256 rad/s for the integral only, ki e < 2^50 (Q.32
     * V/s), so ki e 2^-16 dt_q32 < 2^34 2^28.7 fits one int64 multiply */
    const int64_t dt_q32 = ((int64_t)dt_us * 1125899907 + (1 << 17)) >> 18;
    const int64_t e_i = fx_clamp64(e, -((int64_t)1 << 24), (int64_t)1 << 24);
    const int64_t rate_q16 = fx_rshift_round64((int64_t)cfg->ki_v_per_rad * e_i, 16u); /* V/s */
    const int64_t i_new = w->integral_q32 + fx_rshift_round64(rate_q16 * dt_q32, 16u);
    const int64_t u_new = ff + p + fx_rshift_round64(i_new, 16u);

    /* conditional integration: integrate only up to the point where the output
     * reaches the clamp, never further into it (moving out is always allowed) */
    int64_t i_next = i_new;
    if (u_new > hi && e > 0) {
        int64_t room = (hi - ff - p) * 65536; /* the integral that just reaches hi, Q.32 */
        i_next = (room < i_new) ? room : i_new;
        if (i_next < w->integral_q32)
            i_next = w->integral_q32;
    } else if (u_new < lo && e < 0) {
        int64_t room = (lo - ff - p) * 65536;
        i_next = (room > i_new) ? room : i_new;
        if (i_next > w->integral_q32)
            i_next = w->integral_q32;
    }
    w->integral_q32 = fx_clamp64(i_next, -(vbat * 65536), vbat * 65536);
    const int64_t u = ff + p + fx_rshift_round64(w->integral_q32, 16u);
    const int64_t v = fx_clamp64(u, lo, hi);
    w->saturated = (u != v);
    w->current_limited = (u > hi && hi < vbat) || (u < lo && lo > -vbat);

    /* duty = V / V_bat in Q0.15 = V_q16 * 500 / mV, rounded; |V| <= V_bat <=
     * 65.535 V keeps V_q16 * 500 below 2^31 and |duty| <= 32768 */
    const int32_t vq = (int32_t)v;
    const int32_t mv = (int32_t)battery_mv;
    const int32_t num = vq * 500;
    /* magnitude in uint32: |num| + mv / 2 < 2^31 + 2^15 */
    const uint32_t mag = (num >= 0) ? (uint32_t)num : (uint32_t)(-num);
    const int32_t q = (int32_t)((mag + (uint32_t)mv / 2u) / (uint32_t)mv);
    int32_t d = (num >= 0) ? q : -q;
    if (d > WHEEL_CTL_DUTY_MAX_Q15)
        d = WHEEL_CTL_DUTY_MAX_Q15;
    else if (d < -WHEEL_CTL_DUTY_MAX_Q15)
        d = -WHEEL_CTL_DUTY_MAX_Q15;
    w->voltage_v = vq;
    w->duty_q15 = (int16_t)d;
    return w->duty_q15;
}
