/* proof.c - CLEAR_FAULTS' pulse test of a drive fault; contract in proof.h. */
#include "proof.h"

#include <stddef.h>
#include <string.h>

/* 2 pi in Q15.16, for the counts of an arc. */
#define PROOF_TWO_PI_Q16 FX_Q16(710, 113)

void proof_cfg_init(proof_cfg_t *cfg, int32_t current_limit_ma, q16_t r_ohm, q16_t ke_v_per_rad_s,
                    int32_t wheel_radius_um, int32_t encoder_cpr)
{
    const int32_t i_test_ma = current_limit_ma > 0 ? current_limit_ma / 4 : PROOF_NO_LIMIT_MA;
    const int64_t radius_um = wheel_radius_um > 0 ? wheel_radius_um : 1;
    cfg->i_test_ma = i_test_ma;
    cfg->volt_v = fx_mul_q16(fx_q16_from_scaled(i_test_ma, 1000), r_ohm);
    cfg->i_min_ma = i_test_ma / 2;
    /* q_max = theta_max K_e / R, theta_max = arc / r: mA x us = rad x (V s/rad / ohm) x 1e9 */
    int64_t theta_nrad = ((int64_t)PROOF_ARC_UM * 1000000000) / radius_um;
    if (theta_nrad > INT32_MAX)
        theta_nrad = INT32_MAX; /* a wheel under 1.4 um: keeps the product in range */
    int64_t q = r_ohm > 0 && ke_v_per_rad_s > 0 ? theta_nrad * ke_v_per_rad_s / r_ohm : 0;
    cfg->q_max_ma_us = q > (int64_t)UINT32_MAX ? UINT32_MAX : (uint32_t)q;
    /* counts of PROOF_OK_ARC_UM: arc / r x cpr / (2 pi) */
    int64_t ok = ((int64_t)PROOF_OK_ARC_UM * encoder_cpr << 16) / (radius_um * PROOF_TWO_PI_Q16);
    cfg->counts_ok = ok < PROOF_MIN_COUNTS ? PROOF_MIN_COUNTS : (int32_t)(ok > 65535 ? 65535 : ok);
}

void proof_init(proof_t *p)
{
    memset(p, 0, sizeof *p);
}

void proof_abort(proof_t *p)
{
    memset(p, 0, offsetof(proof_t, fails)); /* the budget (the last field) stays */
}

uint8_t proof_start(proof_t *p, uint8_t mask)
{
    if (proof_running(p))
        return 0u;
    proof_abort(p); /* a fresh test, the budget kept */
    for (unsigned s = 0; s < 2u; s++)
        if (p->fails[s] >= PROOF_MAX_FAILS)
            mask = (uint8_t)(mask & (uint8_t)~(1u << s));
    p->testing = (uint8_t)(mask & 3u);
    return p->testing;
}

bool proof_running(const proof_t *p)
{
    return (p->testing | p->brake_us[0] | p->brake_us[1]) != 0u;
}

/* One step of the brake after a verdict: -V_test while brake time is left. */
static q16_t proof_brake(proof_t *p, const proof_cfg_t *cfg, unsigned s, uint32_t dt_us)
{
    if (p->brake_us[s] == 0u)
        return 0;
    p->brake_us[s] = p->brake_us[s] > dt_us ? p->brake_us[s] - dt_us : 0u;
    return -cfg->volt_v;
}

q16_t proof_step_side(proof_t *p, const proof_cfg_t *cfg, unsigned s, int32_t delta_counts,
                      int32_t current_ma, bool over_trip, uint32_t dt_us)
{
    const uint8_t bit = (uint8_t)(1u << s);
    if ((p->testing & bit) == 0u)
        return proof_brake(p, cfg, s, dt_us);
    p->counts[s] += delta_counts;
    int32_t i = current_ma < 0 ? -current_ma : current_ma;
    if (i > p->i_max_ma[s])
        p->i_max_ma[s] = i;
    /* the speed the back-EMF implies, R (I_test - |i|) / K_e, as a charge */
    if (i < cfg->i_test_ma) {
        uint32_t dq = (uint32_t)(cfg->i_test_ma - i) * dt_us;
        p->q_ma_us[s] = p->q_ma_us[s] > UINT32_MAX - dq ? UINT32_MAX : p->q_ma_us[s] + dq;
    }
    int32_t moved = p->counts[s] < 0 ? -p->counts[s] : p->counts[s];
    if (!over_trip && moved >= cfg->counts_ok && p->i_max_ma[s] >= cfg->i_min_ma) {
        p->passed = (uint8_t)(p->passed | bit);
        p->fails[s] = 0u;
    } else if (!over_trip && p->q_ma_us[s] >= cfg->q_max_ma_us) {
        p->failed = (uint8_t)(p->failed | bit);
        p->fails[s]++; /* at most PROOF_MAX_FAILS: no test starts beyond it */
    } else if (over_trip || p->elapsed_us >= PROOF_TIME_US) {
        p->fails[s]++;
        /* over the trip: a brake would drive as much current again; locked:
         * the model saw the wheel gain next to no speed, so no brake (which
         * would drive a wheel that came free meanwhile backwards) */
        p->failed = (uint8_t)(p->failed | bit);
        p->pulse_us[s] = 0u;
    } else {
        p->pulse_us[s] += dt_us;
        return cfg->volt_v;
    }
    p->testing = (uint8_t)(p->testing & (uint8_t)~bit);
    p->brake_us[s] = p->pulse_us[s];
    return proof_brake(p, cfg, s, dt_us);
}

void proof_advance(proof_t *p, uint32_t dt_us)
{
    p->elapsed_us += dt_us;
}
