/*
 * speed_est.c - encoder tracking loop (see speed_est.h).
 */
#include "speed_est.h"

#define ERR_LIMIT_Q24 ((int64_t)SPEED_EST_MAX_ERROR_COUNTS << 24)

/* x within +-lim */
static int64_t clamp_sym64(int64_t x, int64_t lim)
{
    return fx_clamp64(x, -lim, lim);
}

bool speed_est_cfg_init(speed_est_cfg_t *cfg, int32_t encoder_cpr, int32_t bandwidth_rad_s)
{
    if (encoder_cpr < 16 || encoder_cpr > 1000000)
        return false;
    if (bandwidth_rad_s < 1 || bandwidth_rad_s > SPEED_EST_MAX_BANDWIDTH_RAD_S)
        return false;
    cfg->encoder_cpr = encoder_cpr;
    cfg->bandwidth_rad_s = bandwidth_rad_s;
    cfg->kp_per_s_q16 = (int64_t)2 * bandwidth_rad_s * 65536;
    cfg->ki_per_s2_q8 = (int64_t)bandwidth_rad_s * bandwidth_rad_s * 256;
    /* round(2 pi 2^32 / cpr) from 2 pi in Q.32 (26986075409.2) */
    const int64_t two_pi_q32 = 26986075409;
    cfg->rad_per_count_q32 = (two_pi_q32 + encoder_cpr / 2) / encoder_cpr;
    /* 32000 rad/s / (2 pi / cpr) > 5092 cpr counts/s; and below the int16
     * delta's 32767 counts/ms. */
    int64_t lim = (int64_t)5092 * encoder_cpr;
    if (lim > ((int64_t)1 << 25))
        lim = (int64_t)1 << 25;
    cfg->vel_limit_q16 = lim * 65536;
    return true;
}

void speed_est_init(speed_est_t *se)
{
    se->pos_counts = 0;
    se->dt_us = 0u; /* no cached gains: computed on the first update */
    se->kp_per_s_q16 = 0;
    se->dt_q24 = 0;
    se->kp_dt_q16 = 0;
    se->ki_dt_q16 = 0;
    speed_est_reset(se);
}

void speed_est_reset(speed_est_t *se)
{
    se->err_q24 = 0;
    se->vel_q16 = 0;
    se->speed_rad_s = 0;
}

q16_t speed_est_update(speed_est_t *se, const speed_est_cfg_t *cfg, int32_t delta_counts,
                       uint32_t dt_us)
{
    se->pos_counts += delta_counts;
    if (dt_us == 0u) {
        /* no time passed: the measurement moved, the estimate did not */
        se->err_q24 = clamp_sym64(se->err_q24 - (int64_t)delta_counts * (1 << 24), ERR_LIMIT_Q24);
        return se->speed_rad_s;
    }
    if (dt_us > SPEED_EST_MAX_DT_US)
        dt_us = SPEED_EST_MAX_DT_US;
    if (dt_us != se->dt_us || cfg->kp_per_s_q16 != se->kp_per_s_q16) {
        /* dt in s: Q.24 (2^44 / 1e6 = 17592186.04), and the gains times dt,
         * Q.16 (2^40 / 1e6 = 1099511.6; 3e-7 relative is plenty for a gain);
         * cached, as dt is nearly always the same */
        se->dt_us = dt_us;
        se->kp_per_s_q16 = cfg->kp_per_s_q16;
        se->dt_q24 = ((int64_t)dt_us * 17592186 + (1 << 19)) >> 20;
        se->kp_dt_q16 = (cfg->kp_per_s_q16 * dt_us * 1099512 + ((int64_t)1 << 39)) >> 40;
        se->ki_dt_q16 = (cfg->ki_per_s2_q8 * dt_us * 1099512 + ((int64_t)1 << 31)) >> 32;
    }
    const int64_t dt_q24 = se->dt_q24, kp_dt_q16 = se->kp_dt_q16, ki_dt_q16 = se->ki_dt_q16;

    /* predict, then take the measurement (error relative to it) */
    int64_t e = se->err_q24 + fx_rshift_round64(se->vel_q16 * dt_q24, 16u);
    e -= (int64_t)delta_counts * (1 << 24);
    e = clamp_sym64(e, ERR_LIMIT_Q24);
    /* correct with the same residual d = -e for position and velocity */
    se->err_q24 = e - fx_rshift_round64(e * kp_dt_q16, 16u);
    se->vel_q16 = clamp_sym64(se->vel_q16 - fx_rshift_round64(e * ki_dt_q16, 24u), cfg->vel_limit_q16);
    se->speed_rad_s = (q16_t)fx_rshift_round64(se->vel_q16 * cfg->rad_per_count_q32, 32u);
    return se->speed_rad_s;
}
