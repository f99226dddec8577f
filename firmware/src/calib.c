/*
 * calib.c - motor calibration (see calib.h; the method: docs/calibration.md).
 *
 * Per side, V = R i + K_e w holds at every instant (docs/model.md §4, the
 * armature with L di/dt ~ 0 over a window); summed over a window it reads
 *   S_V = R S_i + k dc    (S_V = sum V dt, S_i = sum i dt, dc = encoder counts,
 *                          k = K_e per count),
 * two windows with different S_i/dc give R and k (docs/calibration.md §2):
 * B = the steady spin one way minus the other (friction current only), and
 * T = the reversal transient (a large current). The spin mode of the two
 * wheels, (right - left)/2, is first order, tau w' = (a/c) V - w, so
 * c/a = S_V/dc of B and tau from T (eq. 5 of docs/calibration.md).
 */
#include "calib.h"

#include <string.h>
#ifdef CALIB_DEBUG
#include <stdio.h>
#endif

/* Step durations, us (docs/calibration.md §4). */
#define CALIB_SETTLE_US 300000u        /* motors off before the run */
#define CALIB_OFFSET_FROM_US 100000u   /* ... current offset averaged from here on */
#define CALIB_RAMP_MAX_US 6000000u     /* the ramp gives up after this */
#define CALIB_HOLD_SETTLE_US 1500000u  /* steady after the ramp ... */
#define CALIB_WINDOW_US 500000u        /* ... then the window B1 (and B2) */
#define CALIB_TRANSIENT_US 1500000u    /* window T: the reversal, at least 4 tau */
#define CALIB_STOP_MAX_US 1500000u     /* wait for standstill at most this long */
#define CALIB_TAU_PER_TRANSIENT 4      /* tau above T / 4: not settled, IMPLAUSIBLE */

/* A wheel is at rest below 0.3 rad/s (safety.h's encoder threshold). */
#define CALIB_STILL_Q16 FX_Q16(3, 10)

/* uV of one Q0.15 duty step per mV of battery, Q.32: 2^32 x 1000 / 32767. */
#define CALIB_UV_PER_DUTY_MV_Q32 INT64_C(131076000)
/* Window sums are scaled down so products of two stay below 2^62: S_V in
 * 2^16 uV us (65.5 nV s), S_i in 64 mA us. */
#define CALIB_SV_SHIFT 16u
#define CALIB_SI_SHIFT 6u
/* 2 pi in Q16 */
#define CALIB_TWO_PI_Q16 INT64_C(411775)

static uint32_t bits_u64(uint64_t x)
{
    uint32_t n = 0;
    while (x != 0u) {
        x >>= 1;
        n++;
    }
    return n;
}

static uint64_t mag64(int64_t x)
{
    return x < 0 ? 0u - (uint64_t)x : (uint64_t)x;
}

/* a b / c, truncated; a and c are halved together until a b fits 2^62 (a
 * relative error below 2^-30 for the magnitudes here). 0 when c is 0. */
static int64_t muldiv(int64_t a, int64_t b, int64_t c)
{
    uint32_t need = bits_u64(mag64(a)) + bits_u64(mag64(b));
    if (need > 62u) {
        uint32_t s = need - 62u;
        a /= (INT64_C(1) << s);
        c /= (INT64_C(1) << s);
    }
    return c != 0 ? a * b / c : 0;
}

static int32_t abs32(int32_t x)
{
    return x < 0 ? -x : x;
}

static q16_t absq(q16_t x)
{
    return x < 0 ? -x : x;
}

void calib_start(calib_t *c, const params_t *p, uint32_t now_us)
{
    memset(c, 0, sizeof *c);
    c->step = CALIB_STEP_SETTLE;
    c->result = CALIB_RESULT_RUNNING;
    c->step_start_us = now_us;
    c->last_us = now_us;
    /* wheel speed b w / r of the spin, mrad/s (um / um) */
    const int64_t sep = params_get(p, PARAM_WHEEL_SEPARATION), r = params_get(p, PARAM_WHEEL_RADIUS);
    c->spin_mrad_s = (int32_t)((CALIB_SPIN_MRAD_S * sep) / (2 * r));
    /* the old N K_w's voltage for that speed, mV: N_milli K_w(1e-7) w_mrad / 1e13 */
    int64_t v_mv = ((int64_t)params_get(p, PARAM_GEAR_RATIO) * params_get(p, PARAM_MOTOR_BACK_EMF) / 1000) *
                   c->spin_mrad_s / 10000000;
    c->ramp_mv_per_s = v_mv > 10 ? (int32_t)v_mv : 10; /* the old constants' speed in 1 s */
    const int32_t trip_mv = PARAMS_TO_UNIT(UNDERVOLTAGE_TRIP, params_get(p, PARAM_UNDERVOLTAGE_TRIP), 1000);
    c->battery_min_mv = (uint32_t)trip_mv * CALIB_BATTERY_MIN_NUM / CALIB_BATTERY_MIN_DEN;
    c->encoder_cpr = params_get(p, PARAM_ENCODER_CPR);
    c->gear_ratio_milli = params_get(p, PARAM_GEAR_RATIO);
    c->bandwidth_raw = params_get(p, PARAM_CONTROL_BANDWIDTH);
}

void calib_abort(calib_t *c)
{
    if (c->step != CALIB_STEP_NONE) {
        c->step = CALIB_STEP_NONE;
        c->result = CALIB_RESULT_ABORTED;
    }
    c->duty_q15[0] = c->duty_q15[1] = 0;
}

bool calib_running(const calib_t *c)
{
    return c->step != CALIB_STEP_NONE;
}

static void calib_next(calib_t *c, calib_step_t step, uint32_t now_us)
{
    c->step = step;
    c->step_start_us = now_us;
}

static calib_result_t calib_end(calib_t *c, calib_result_t r, uint8_t side)
{
    c->step = CALIB_STEP_NONE;
    c->result = r;
    c->side = side;
    return r;
}

/* Both sides' R and K_e from windows B (= B1 - B2) and T; then c/a, tau and
 * the gains from the spin mode (docs/calibration.md §2). */
static calib_result_t calib_solve(calib_t *c)
{
    const calib_sums_t *b1 = &c->win[CALIB_WIN_B1], *t = &c->win[CALIB_WIN_T], *b2 = &c->win[CALIB_WIN_B2];
    calib_out_t *o = &c->out;
    for (int s = 0; s < 2; s++) {
        const int64_t svb = b1->v[s] - b2->v[s], sib = b1->i[s] - b2->i[s];
        const int64_t cb = (int64_t)b1->c[s] - b2->c[s];
        const int64_t det = sib * t->c[s] - t->i[s] * cb;
        /* R = (S_V,B dc_T - S_V,T dc_B) / det, x 1.024 ohm per unit ratio: raw x 10240 */
        const int64_t r_raw = muldiv(svb * t->c[s] - t->v[s] * cb, 10240, det);
        /* k = (S_V,B - R S_i,B) / dc_B; R S_i,B in S_V units is R_raw S_i,B / 10240 */
        const int64_t num_k = svb - r_raw * sib / 10240;
        /* K_w raw = k cpr 2^32 / (100 x 2 pi(Q16) x N_milli) */
        const int64_t x = muldiv(num_k, c->encoder_cpr, cb);
        const int64_t ke_raw = muldiv(x, INT64_C(1) << 32, 100 * CALIB_TWO_PI_Q16 * c->gear_ratio_milli);
#ifdef CALIB_DEBUG
        fprintf(stderr, "side %d svb %lld sib %lld cb %lld | T v %lld i %lld c %d | det %lld r %lld ke %lld\n", s,
                (long long)svb, (long long)sib, (long long)cb, (long long)t->v[s], (long long)t->i[s], t->c[s],
                (long long)det, (long long)r_raw, (long long)ke_raw);
#endif
        if (cb == 0 || det == 0 || !params_value_in_range(PARAM_MOTOR_RESISTANCE, (int32_t)r_raw) ||
            !params_value_in_range(PARAM_MOTOR_BACK_EMF, (int32_t)ke_raw) || r_raw > INT32_MAX ||
            ke_raw > INT32_MAX)
            return calib_end(c, CALIB_RESULT_IMPLAUSIBLE, (uint8_t)(s + 1));
        o->side_r_raw[s] = (int32_t)r_raw;
        o->side_ke_raw[s] = (int32_t)ke_raw;
    }
    /* more than 10 % apart: |a - b| > 0.1 (a + b) / 2 */
    if (abs32(o->side_r_raw[0] - o->side_r_raw[1]) * 20 > o->side_r_raw[0] + o->side_r_raw[1] ||
        abs32(o->side_ke_raw[0] - o->side_ke_raw[1]) * 20 > o->side_ke_raw[0] + o->side_ke_raw[1])
        return calib_end(c, CALIB_RESULT_DISAGREE, 0);
    o->resistance_raw = (o->side_r_raw[0] + o->side_r_raw[1] + 1) / 2;
    o->back_emf_raw = (o->side_ke_raw[0] + o->side_ke_raw[1] + 1) / 2;

    /* spin mode d = right - left (twice the mode: the factors cancel) */
    const int64_t svb = (b1->v[1] - b1->v[0]) - (b2->v[1] - b2->v[0]);
    const int64_t cb = ((int64_t)b1->c[1] - b1->c[0]) - ((int64_t)b2->c[1] - b2->c[0]);
    const int64_t svt = t->v[1] - t->v[0], ct = (int64_t)t->c[1] - t->c[0];
    const int64_t tb_us = ((int64_t)b1->t_us + b2->t_us) / 2;
    /* tau = T_B (dc_T S_V,B - S_V,T dc_B) / (dc_B S_V,B)   (eq. 5) */
    const int64_t tau_us = muldiv(muldiv(ct * svb - svt * cb, tb_us, cb), 1, svb);
    /* ki = 2 pi f_c c/a: raw = bw_raw cpr S_V,B 2^16 / (dc_B 10^12) */
    const int64_t y = muldiv(svb, (int64_t)c->bandwidth_raw * c->encoder_cpr, cb);
    const int64_t ki_raw = muldiv(y, 65536, INT64_C(1000000000000));
    const int64_t kp_raw = ki_raw * tau_us / 1000000;
#ifdef CALIB_DEBUG
    fprintf(stderr, "tau %lld ki %lld kp %lld\n", (long long)tau_us, (long long)ki_raw, (long long)kp_raw);
#endif
    if (tau_us <= 0 || tau_us * CALIB_TAU_PER_TRANSIENT > (int64_t)CALIB_TRANSIENT_US ||
        !params_value_in_range(PARAM_SPEED_KI, (int32_t)ki_raw) ||
        !params_value_in_range(PARAM_SPEED_KP, (int32_t)kp_raw) || ki_raw > INT32_MAX)
        return calib_end(c, CALIB_RESULT_IMPLAUSIBLE, 0);
    o->tau_us = (int32_t)tau_us;
    o->ki_raw = (int32_t)ki_raw;
    o->kp_raw = (int32_t)kp_raw;
    return calib_end(c, CALIB_RESULT_OK, 0);
}

/* The window the interval that started at `from_us` belongs to, or NULL. */
static calib_sums_t *calib_window(calib_t *c, uint32_t from_us)
{
    uint32_t el = from_us - c->step_start_us;
    if (c->step == CALIB_STEP_HOLD && el >= CALIB_HOLD_SETTLE_US)
        return &c->win[CALIB_WIN_B1];
    if (c->step == CALIB_STEP_REVERSE)
        return &c->win[el < CALIB_TRANSIENT_US ? CALIB_WIN_T : CALIB_WIN_B2];
    return NULL;
}

static int16_t duty_for(int32_t v_mv, uint32_t battery_mv)
{
    int32_t d = (int32_t)(((int64_t)v_mv * 32767) / (int32_t)battery_mv);
    if (d > 32767)
        d = 32767;
    if (d < -32767)
        d = -32767;
    return (int16_t)d;
}

calib_result_t calib_step(calib_t *c, const calib_inputs_t *in, uint32_t now_us, int16_t duty_q15[2])
{
    duty_q15[0] = duty_q15[1] = 0;
    if (c->step == CALIB_STEP_NONE)
        return c->result;
    const uint32_t dt_us = now_us - c->last_us;
    const uint32_t from_us = c->last_us;
    c->last_us = now_us;
    const uint32_t bat = in->battery_mv > 65535u ? 65535u : in->battery_mv;
    if (in->battery_mv < c->battery_min_mv || in->battery_mv == 0u) {
        c->duty_q15[0] = c->duty_q15[1] = 0;
        return calib_end(c, CALIB_RESULT_BATTERY, 0);
    }

    /* 1. what the last step's duties did */
    calib_sums_t *w = calib_window(c, from_us);
    if (w != NULL) {
        for (int s = 0; s < 2; s++) {
            const int64_t v_uv = ((int64_t)c->duty_q15[s] * (int32_t)bat * CALIB_UV_PER_DUTY_MV_Q32) >> 32;
            w->v[s] += (v_uv * dt_us) >> CALIB_SV_SHIFT;
            w->i[s] += ((int64_t)(in->current_ma[s] - c->offset_ma[s]) * dt_us) >> CALIB_SI_SHIFT;
            w->c[s] += in->delta_counts[s];
        }
        w->t_us += dt_us;
    }

    /* 2. the next duties */
    const uint32_t el = now_us - c->step_start_us;
    const q16_t spin = fx_q16_from_scaled(c->spin_mrad_s, 1000);
    const q16_t wl = absq(in->speed_rad_s[0]), wr = absq(in->speed_rad_s[1]);
    int32_t v_mv = 0;
    switch (c->step) {
    case CALIB_STEP_SETTLE:
        if (el >= CALIB_OFFSET_FROM_US) {
            c->offset_sum[0] += in->current_ma[0];
            c->offset_sum[1] += in->current_ma[1];
            c->offset_n++;
        }
        if (el >= CALIB_SETTLE_US) {
            if (wl >= CALIB_STILL_Q16 || wr >= CALIB_STILL_Q16)
                return calib_end(c, CALIB_RESULT_NOT_STILL, 0);
            for (int s = 0; s < 2; s++)
                c->offset_ma[s] = c->offset_n > 0 ? (int32_t)(c->offset_sum[s] / c->offset_n) : 0;
            calib_next(c, CALIB_STEP_RAMP, now_us);
        }
        break;
    case CALIB_STEP_RAMP:
        c->ramp_uv += (int32_t)(((int64_t)c->ramp_mv_per_s * dt_us) / 1000);
        if ((wl >= 2 * spin && wr < spin / 2) || (wr >= 2 * spin && wl < spin / 2))
            return calib_end(c, CALIB_RESULT_NO_TURN, wl < wr ? 1 : 2);
        if (wl >= spin && wr >= spin) {
            c->hold_mv = c->ramp_uv / 1000;
            calib_next(c, CALIB_STEP_HOLD, now_us);
        } else if ((uint32_t)c->ramp_uv / 1000u > bat / 2u || el >= CALIB_RAMP_MAX_US) {
            return calib_end(c, CALIB_RESULT_NO_TURN, wl < wr ? 1 : 2);
        }
        v_mv = c->ramp_uv / 1000;
        break;
    case CALIB_STEP_HOLD:
        v_mv = c->hold_mv;
        if (el >= CALIB_HOLD_SETTLE_US + CALIB_WINDOW_US) {
            calib_next(c, CALIB_STEP_REVERSE, now_us);
            v_mv = -c->hold_mv;
        }
        break;
    case CALIB_STEP_REVERSE:
        v_mv = -c->hold_mv;
        if (el >= CALIB_TRANSIENT_US + CALIB_WINDOW_US) {
            calib_next(c, CALIB_STEP_STOP, now_us);
            v_mv = 0;
        }
        break;
    default: /* STOP */
        if ((wl < CALIB_STILL_Q16 && wr < CALIB_STILL_Q16) || el >= CALIB_STOP_MAX_US) {
            c->duty_q15[0] = c->duty_q15[1] = 0;
            return calib_solve(c);
        }
        break;
    }
    /* spin: left backwards, right forwards */
    c->duty_q15[0] = duty_for(-v_mv, bat);
    c->duty_q15[1] = duty_for(v_mv, bat);
    duty_q15[0] = c->duty_q15[0];
    duty_q15[1] = c->duty_q15[1];
    return CALIB_RESULT_RUNNING;
}

uint8_t calib_progress(const calib_t *c, uint32_t now_us)
{
    /* percent at the start of each step, and the step's nominal length */
    static const uint8_t at[] = { 100, 0, 5, 20, 55, 90 };
    static const uint32_t len_ms[] = { 1, CALIB_SETTLE_US / 1000u, 2000u,
                                       (CALIB_HOLD_SETTLE_US + CALIB_WINDOW_US) / 1000u,
                                       (CALIB_TRANSIENT_US + CALIB_WINDOW_US) / 1000u, 1000u };
    const unsigned st = (unsigned)c->step;
    if (st == 0u)
        return c->result == CALIB_RESULT_RUNNING ? 0u : 100u;
    const unsigned next = st < 5u ? at[st + 1u] : 99u;
    uint32_t el_ms = (now_us - c->step_start_us) / 1000u;
    if (el_ms > len_ms[st])
        el_ms = len_ms[st];
    return (uint8_t)(at[st] + (next - at[st]) * el_ms / len_ms[st]);
}
