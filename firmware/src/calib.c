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

/* Step durations, us (docs/calibration.md §4). */
#define CALIB_SETTLE_US 300000u        /* motors off before the run */
#define CALIB_OFFSET_FROM_US 100000u   /* ... current offset averaged from here on */
#define CALIB_OFFSET_N 128             /* ... over this many steps */
#define CALIB_RAMP_MAX_US 6000000u     /* the ramp gives up after this */
#define CALIB_HOLD_SETTLE_US 1500000u  /* steady after the ramp ... */
#define CALIB_WINDOW_US 500000u        /* ... then the window B1 (and B2) */
#define CALIB_TRANSIENT_US 1500000u    /* window T: the reversal, at least 4 tau */
#define CALIB_STOP_MAX_US 1500000u     /* wait for standstill at most this long */
#define CALIB_NOMINAL_MS 6800u         /* a run's usual length, for the progress */
#define CALIB_TAU_PER_TRANSIENT 4      /* tau above T / 4: not settled, IMPLAUSIBLE */

/* A wheel is at rest below 0.3 rad/s (safety.h's encoder threshold). */
#define CALIB_STILL_Q16 FX_Q16(3, 10)
/* 2 pi in Q16; the duty's full scale */
#define CALIB_TWO_PI_Q16 INT64_C(411775)
#define CALIB_DUTY_FULL 32767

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
        /* a shift of 63 or more would be undefined (defect 18): at most 62 */
        const uint32_t sh = need - 62u > 62u ? 62u : need - 62u;
        a /= (INT64_C(1) << sh);
        c /= (INT64_C(1) << sh);
    }
    return c != 0 ? a * b / c : 0;
}

/* |a - b| > (a + b) / 20, in 64 bits: the int32 difference, its x20 and the
 * sum could overflow (defect 18). */
static bool apart_10_percent(int32_t a, int32_t b)
{
    int64_t d = (int64_t)a - b;
    return (d < 0 ? -d : d) * 20 > (int64_t)a + b;
}

void calib_start(calib_t *c, const params_t *p, uint32_t now_us)
{
    memset(c, 0, sizeof *c);
    c->step = CALIB_STEP_SETTLE;
    c->step_start_us = c->run_start_us = now_us;
    /* wheel speed b w / r of the spin, mrad/s (um / um) */
    c->spin_mrad_s = (int32_t)((uint32_t)(CALIB_SPIN_MRAD_S / 2) * (uint32_t)params_get(p, PARAM_WHEEL_SEPARATION) /
                               (uint32_t)params_get(p, PARAM_WHEEL_RADIUS));
    /* the old N K_w's voltage for that speed, mV: N_milli K_w(1e-7) w_mrad / 1e13;
     * the ramp reaches it in 1 s */
    int64_t v_mv = (int64_t)params_get(p, PARAM_GEAR_RATIO) * params_get(p, PARAM_MOTOR_BACK_EMF) / 1000 *
                   c->spin_mrad_s / 10000000;
    c->ramp_mv_per_s = v_mv > 10 ? (int32_t)v_mv : 10;
    const int32_t trip_mv = PARAMS_TO_UNIT(UNDERVOLTAGE_TRIP, params_get(p, PARAM_UNDERVOLTAGE_TRIP), 1000);
    c->battery_min_mv = (uint32_t)trip_mv / CALIB_BATTERY_MIN_DEN * CALIB_BATTERY_MIN_NUM;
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
}

bool calib_running(const calib_t *c)
{
    return c->step != CALIB_STEP_NONE;
}

static calib_result_t calib_end(calib_t *c, calib_result_t r, uint8_t side)
{
    c->step = CALIB_STEP_NONE;
    c->result = r;
    c->side = side;
    return r;
}

/* R and K_e of both sides from windows B (= B1 - B2) and T; then c/a, tau and
 * the gains from the spin mode (docs/calibration.md §2). Units: S_V 1/8 mV
 * and S_i mA per sample of CALIB_STEP_US (1 ms). Index 0 left, 1 right, 2 the
 * spin mode right - left (twice the mode: the factors cancel). */
static calib_result_t calib_solve(calib_t *c)
{
    const calib_sums_t *b1 = &c->win[CALIB_WIN_B1], *t = &c->win[CALIB_WIN_T], *b2 = &c->win[CALIB_WIN_B2];
    calib_out_t *o = &c->out;
    int32_t vb[3], ib[3], cb[3], vt[3], it[3], ct[3];
    for (int s = 0; s < 2; s++) {
        vb[s] = b1->v[s] - b2->v[s];
        ib[s] = b1->i[s] - b2->i[s];
        cb[s] = b1->c[s] - b2->c[s];
        vt[s] = t->v[s];
        it[s] = t->i[s];
        ct[s] = t->c[s];
    }
    vb[2] = vb[1] - vb[0];
    cb[2] = cb[1] - cb[0];
    vt[2] = vt[1] - vt[0];
    ct[2] = ct[1] - ct[0];
    int32_t r[2], ke[2];
    for (int s = 0; s < 2; s++) {
        /* R = (S_V,B dc_T - S_V,T dc_B) / (S_i,B dc_T - S_i,T dc_B) x 1/8 ohm: raw x 1250 */
        const int64_t rr = muldiv((int64_t)vb[s] * ct[s] - (int64_t)vt[s] * cb[s], 1250,
                                  (int64_t)ib[s] * ct[s] - (int64_t)it[s] * cb[s]);
        /* k = (S_V,B - R S_i,B) / dc_B; K_w raw = k cpr 1250 / (2 pi N_milli) */
        const int64_t num_k = vb[s] - muldiv(rr, ib[s], 1250);
        const int64_t kr = muldiv(num_k, (int64_t)c->encoder_cpr * 1250 * 65536,
                                  (int64_t)cb[s] * CALIB_TWO_PI_Q16 * c->gear_ratio_milli);
        r[s] = (int32_t)(rr > INT32_MAX ? INT32_MAX : rr < 0 ? -1 : rr);
        ke[s] = (int32_t)(kr > INT32_MAX ? INT32_MAX : kr < 0 ? -1 : kr);
    }
    if (apart_10_percent(r[0], r[1]) || apart_10_percent(ke[0], ke[1]))
        return calib_end(c, CALIB_RESULT_DISAGREE, 0);
    /* tau = n_B (dc_T S_V,B - S_V,T dc_B) / (dc_B S_V,B) samples   (eq. 5) */
    const int64_t tau_us = muldiv((int64_t)ct[2] * vb[2] - (int64_t)vt[2] * cb[2], (int64_t)b1->n * CALIB_STEP_US,
                                  (int64_t)cb[2] * vb[2]);
    /* ki = 2 pi f_c c/a: raw = bw_raw cpr S_V,B / (dc_B 8 10^6) */
    const int64_t ki = muldiv(vb[2], (int64_t)c->bandwidth_raw * c->encoder_cpr, (int64_t)cb[2] * 8000000);
    const int64_t val[4] = { ((int64_t)r[0] + r[1] + 1) / 2, ((int64_t)ke[0] + ke[1] + 1) / 2,
                             ki * tau_us / 1000000, ki };
    static const param_index_t idx[4] = { PARAM_MOTOR_RESISTANCE, PARAM_MOTOR_BACK_EMF, PARAM_SPEED_KP,
                                          PARAM_SPEED_KI };
    for (int k = 0; k < 4; k++)
        if (val[k] > INT32_MAX || !params_value_in_range(idx[k], (int32_t)val[k]))
            return calib_end(c, CALIB_RESULT_IMPLAUSIBLE, 0);
    if (tau_us <= 0 || tau_us * CALIB_TAU_PER_TRANSIENT > (int64_t)CALIB_TRANSIENT_US)
        return calib_end(c, CALIB_RESULT_IMPLAUSIBLE, 0);
    o->side_r_raw[0] = r[0];
    o->side_r_raw[1] = r[1];
    o->side_ke_raw[0] = ke[0];
    o->side_ke_raw[1] = ke[1];
    o->resistance_raw = (int32_t)val[0];
    o->back_emf_raw = (int32_t)val[1];
    o->kp_raw = (int32_t)val[2];
    o->ki_raw = (int32_t)val[3];
    o->tau_us = (int32_t)tau_us;
    return calib_end(c, CALIB_RESULT_OK, 0);
}

calib_result_t calib_step(calib_t *c, const calib_inputs_t *in, uint32_t now_us, int16_t duty_q15[2])
{
    const uint32_t bat = in->battery_mv > 65535u ? 65535u : in->battery_mv;
    const uint32_t el = now_us - c->step_start_us; /* unsigned: wrap-safe */
    duty_q15[0] = duty_q15[1] = 0;
    if (c->step == CALIB_STEP_NONE)
        return c->result;
    if (bat < c->battery_min_mv || bat == 0u)
        return calib_end(c, CALIB_RESULT_BATTERY, 0);

    /* 1. what the last step's duties did: the window it belongs to */
    calib_sums_t *w = NULL;
    if (c->step == CALIB_STEP_HOLD && el > CALIB_HOLD_SETTLE_US)
        w = &c->win[CALIB_WIN_B1];
    else if (c->step == CALIB_STEP_REVERSE)
        w = &c->win[el <= CALIB_TRANSIENT_US ? CALIB_WIN_T : CALIB_WIN_B2];
    if (w != NULL) {
        for (int s = 0; s < 2; s++) {
            w->v[s] += (int32_t)c->duty_q15[s] * (int32_t)bat / 4096; /* 1/8 mV */
            w->i[s] += in->current_ma[s] - c->offset_ma[s];
            w->c[s] += in->delta_counts[s];
        }
        w->n++;
    }

    /* 2. the next duties */
    const q16_t spin = fx_q16_from_scaled(c->spin_mrad_s, 1000);
    const q16_t wl = in->speed_rad_s[0] < 0 ? -in->speed_rad_s[0] : in->speed_rad_s[0];
    const q16_t wr = in->speed_rad_s[1] < 0 ? -in->speed_rad_s[1] : in->speed_rad_s[1];
    const uint8_t slow = wl < wr ? 1u : 2u;
    uint32_t v_mv = c->hold_mv;
    bool fwd = true;
    calib_step_t next = c->step;
    switch (c->step) {
    case CALIB_STEP_SETTLE:
        v_mv = 0;
        if (el >= CALIB_OFFSET_FROM_US && c->offset_n < CALIB_OFFSET_N) {
            c->offset_sum[0] += in->current_ma[0];
            c->offset_sum[1] += in->current_ma[1];
            c->offset_n++;
        }
        if (el >= CALIB_SETTLE_US) {
            if (wl >= CALIB_STILL_Q16 || wr >= CALIB_STILL_Q16)
                return calib_end(c, CALIB_RESULT_NOT_STILL, 0);
            c->offset_ma[0] = c->offset_sum[0] / CALIB_OFFSET_N;
            c->offset_ma[1] = c->offset_sum[1] / CALIB_OFFSET_N;
            next = CALIB_STEP_RAMP;
        }
        break;
    case CALIB_STEP_RAMP:
        c->ramp_uv += (uint32_t)c->ramp_mv_per_s; /* mV/s over one 1 ms step: uV */
        v_mv = c->ramp_uv / 1000u;
        if ((wl >= 2 * spin && wr < spin / 2) || (wr >= 2 * spin && wl < spin / 2))
            return calib_end(c, CALIB_RESULT_NO_TURN, slow);
        if (wl >= spin && wr >= spin) {
            c->hold_mv = v_mv;
            next = CALIB_STEP_HOLD;
        } else if (v_mv > bat / 2u || el >= CALIB_RAMP_MAX_US) {
            return calib_end(c, CALIB_RESULT_NO_TURN, slow);
        }
        break;
    case CALIB_STEP_HOLD:
        if (el >= CALIB_HOLD_SETTLE_US + CALIB_WINDOW_US) {
            next = CALIB_STEP_REVERSE;
            fwd = false;
        }
        break;
    case CALIB_STEP_REVERSE:
        fwd = false;
        if (el >= CALIB_TRANSIENT_US + CALIB_WINDOW_US) {
            next = CALIB_STEP_STOP;
            v_mv = 0;
        }
        break;
    default: /* STOP */
        v_mv = 0;
        if ((wl < CALIB_STILL_Q16 && wr < CALIB_STILL_Q16) || el >= CALIB_STOP_MAX_US) {
            c->duty_q15[0] = c->duty_q15[1] = 0;
            return calib_solve(c);
        }
        break;
    }
    if (next != c->step) {
        c->step = next;
        c->step_start_us = now_us;
    }
    /* spin: right forwards, left backwards (fwd), or the other way */
    uint32_t d = v_mv * (uint32_t)CALIB_DUTY_FULL / bat; /* v_mv <= bat / 2 + 1 */
    if (d > (uint32_t)CALIB_DUTY_FULL)
        d = (uint32_t)CALIB_DUTY_FULL;
    const int16_t dr = (int16_t)(fwd ? (int32_t)d : -(int32_t)d);
    c->duty_q15[0] = duty_q15[0] = (int16_t)-dr;
    c->duty_q15[1] = duty_q15[1] = dr;
    return CALIB_RESULT_RUNNING;
}

uint8_t calib_progress(const calib_t *c, uint32_t now_us)
{
    if (c->step == CALIB_STEP_NONE)
        return c->result == CALIB_RESULT_RUNNING ? 0u : 100u;
    uint32_t pct = (now_us - c->run_start_us) / (CALIB_NOMINAL_MS * 10u);
    return (uint8_t)(pct > 99u ? 99u : pct);
}
