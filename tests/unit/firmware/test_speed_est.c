/*
 * test_speed_est.c - the encoder tracking loop fed with counts generated from
 * an exact double wheel angle (floor quantization, 16-bit register, wrap-safe
 * int16 deltas), against the true speed and the analytic loop response.
 */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>

#include <cmocka.h>

#include "speed_est.h"

#define CPR 1920
#define DT_US 1000u
#define DT 0.001
#define Q16 65536.0

/* The same loop in double precision (ODrive's update order), independent of
 * the fixed-point code: pos_est += dt vel; d = meas - pos_est;
 * pos_est += dt kp d; vel += dt ki d. Counts, counts/s. */
typedef struct {
    double pos_est, vel, meas;
} ref_pll_t;
static double ref_pll_step(ref_pll_t *p, int64_t meas_counts)
{
    const double bw = SPEED_EST_DEFAULT_BANDWIDTH_RAD_S;
    p->meas = (double)meas_counts;
    p->pos_est += DT * p->vel;
    double d = p->meas - p->pos_est;
    p->pos_est += DT * 2.0 * bw * d;
    p->vel += DT * bw * bw * d;
    return p->vel * 2.0 * M_PI / CPR;
}

typedef struct {
    ref_pll_t ref;
    double ref_speed;
    speed_est_cfg_t cfg;
    speed_est_t se;
    uint16_t reg;     /* the simulated 16-bit counter register */
    double angle_rad; /* exact wheel angle */
    int64_t counts;   /* floor(angle * cpr / 2pi) */
} rig_t;

static int setup(void **state)
{
    static rig_t rig;
    rig = (rig_t){0};
    assert_true(speed_est_cfg_init(&rig.cfg, CPR, SPEED_EST_DEFAULT_BANDWIDTH_RAD_S));
    speed_est_init(&rig.se);
    *state = &rig;
    return 0;
}

/* Advance the wheel to angle a, read the register, feed the estimator. */
static double rig_step(rig_t *r, double a)
{
    r->angle_rad = a;
    r->counts = (int64_t)floor(a * CPR / (2.0 * M_PI));
    uint16_t now = (uint16_t)(uint64_t)r->counts; /* modulo 2^16 */
    int16_t delta = (int16_t)(uint16_t)(now - r->reg);
    r->reg = now;
    r->ref_speed = ref_pll_step(&r->ref, r->counts);
    return speed_est_update(&r->se, &r->cfg, delta, DT_US) / Q16;
}

/* Run at constant speed w: 1 s settling, then ten 0.1 s windows; returns the
 * worst window-mean relative error. */
static double run_steady(rig_t *r, double w)
{
    double t = 0.0, worst = 0.0;
    for (int k = 0; k < 1000; k++) {
        t += DT;
        rig_step(r, w * t + 0.123);
    }
    for (int win = 0; win < 10; win++) {
        double sum = 0.0;
        for (int k = 0; k < 100; k++) {
            t += DT;
            sum += rig_step(r, w * t + 0.123);
        }
        double err = fabs(sum / 100.0 - w) / fabs(w);
        if (err > worst)
            worst = err;
    }
    return worst;
}

static void test_speed_est_cfg_init_out_of_range_rejected(void **state)
{
    (void)state;
    speed_est_cfg_t c;
    assert_false(speed_est_cfg_init(&c, 15, 100));
    assert_false(speed_est_cfg_init(&c, 1000001, 100));
    assert_false(speed_est_cfg_init(&c, 1920, 0));
    assert_false(speed_est_cfg_init(&c, 1920, SPEED_EST_MAX_BANDWIDTH_RAD_S + 1));
    assert_true(speed_est_cfg_init(&c, 16, 1));
    assert_true(speed_est_cfg_init(&c, 1000000, SPEED_EST_MAX_BANDWIDTH_RAD_S));
}

/* docs/firmware.md §3: a steady 1 rad/s reads within 2 % averaged over 0.1 s. */
static void test_speed_est_update_steady_1rad_s_within_2pct(void **state)
{
    rig_t *r = *state;
    double e = run_steady(r, 1.0);
    printf("      1 rad/s: worst 0.1 s window error %.3f %%\n", e * 100.0);
    assert_true(e <= 0.02);
}

static void test_speed_est_update_steady_negative_1rad_s_within_2pct(void **state)
{
    rig_t *r = *state;
    assert_true(run_steady(r, -1.0) <= 0.02);
}

/* At 0.2 rad/s a count comes every 16 ms: the stated bound is 5 %. */
static void test_speed_est_update_steady_0p2rad_s_within_5pct(void **state)
{
    rig_t *r = *state;
    double e = run_steady(r, 0.2);
    printf("      0.2 rad/s: worst 0.1 s window error %.3f %%\n", e * 100.0);
    assert_true(e <= 0.05);
    assert_true(run_steady(r, -0.2) <= 0.05);
}

static void test_speed_est_update_steady_10_and_30rad_s_within_0p5pct(void **state)
{
    rig_t *r = *state;
    double e10 = run_steady(r, 10.0), e30 = run_steady(r, 30.0), en = run_steady(r, -30.0);
    printf("      10 / 30 / -30 rad/s: worst window error %.3f / %.3f / %.3f %%\n", e10 * 100,
           e30 * 100, en * 100);
    assert_true(e10 <= 0.005);
    assert_true(e30 <= 0.005);
    assert_true(en <= 0.005);
}

/* Velocity step 0 -> 10 rad/s: the loop's analytic response (the velocity
 * integrator of a critically damped loop: vel/pos = b^2 s / (s + b)^2)
 * v(t) = w (1 - e^-bt (1 + b t)) within 1.2 rad/s (quantization, and the
 * discrete loop lagging about one 1 ms step on a slope of up to w b / e = 920
 * rad/s^2); the double-precision discrete loop on the same counts within
 * 1e-3 rad/s; from 50 ms on, every sample within 0.3 rad/s of 10 rad/s and the
 * mean within 0.5 %. */
static void test_speed_est_update_step_follows_analytic_response(void **state)
{
    rig_t *r = *state;
    const double b = SPEED_EST_DEFAULT_BANDWIDTH_RAD_S, w = 10.0;
    for (int k = 0; k < 100; k++)
        rig_step(r, 0.5);
    double worst = 0.0, worst_late = 0.0, worst_ref = 0.0, sum = 0.0, t = 0.0;
    int n = 0;
    for (int k = 1; k <= 300; k++) {
        t = k * DT;
        double got = rig_step(r, 0.5 + w * t);
        double want = w * (1.0 - exp(-b * t) * (1.0 + b * t));
        worst = fmax(worst, fabs(got - want));
        worst_ref = fmax(worst_ref, fabs(got - r->ref_speed));
        if (k >= 50) {
            worst_late = fmax(worst_late, fabs(got - w));
            sum += got;
            n++;
        }
    }
    printf("      step: worst deviation from the analytic response %.3f rad/s, from the double "
           "loop %.2g rad/s, after 50 ms %.3f rad/s\n", worst, worst_ref, worst_late);
    assert_true(worst <= 1.2);
    assert_true(worst_ref <= 1e-3);
    assert_true(worst_late <= 0.3);
    assert_true(fabs(sum / n - w) <= 0.005 * w);
}

/* Constant acceleration a = 100 rad/s^2: the velocity integrator lags the
 * ramp by the analytic 2 a / b (b^2 s / (s + b)^2 at s -> 0), +-0.4 rad/s. */
static void test_speed_est_update_ramp_lags_by_2a_over_b(void **state)
{
    rig_t *r = *state;
    double t = 0.0;
    for (int k = 1; k <= 300; k++) {
        t = k * DT;
        double got = rig_step(r, 0.5 * 100.0 * t * t);
        if (t > 0.1)
            assert_true(fabs(got - (100.0 * t - 200.0 / SPEED_EST_DEFAULT_BANDWIDTH_RAD_S)) <= 0.4);
    }
}

/* 20 s at +30 rad/s then -30 rad/s: the 16-bit register wraps 2.8 times each
 * way; the accumulated position is exact and the speed is unaffected. */
static void test_speed_est_update_counter_wraps_position_exact(void **state)
{
    rig_t *r = *state;
    double t = 0.0, a = 0.0;
    int wraps = 0;
    uint16_t prev = r->reg;
    for (int k = 0; k < 40000; k++) {
        t += DT;
        double w = (k < 20000) ? 30.0 : -30.0;
        a += w * DT;
        double got = rig_step(r, a);
        if (r->reg < 1000 && prev > 64000)
            wraps++;
        if (r->reg > 64000 && prev < 1000)
            wraps++;
        prev = r->reg;
        if ((k % 20000) > 200)
            assert_true(fabs(got - w) <= 0.35);
        assert_true(r->se.pos_counts == r->counts);
    }
    assert_true(wraps >= 4);
}

/* dt = 0 accumulates the position only; dt above the maximum is clamped. */
static void test_speed_est_update_zero_dt_keeps_estimate(void **state)
{
    rig_t *r = *state;
    q16_t s0 = speed_est_update(&r->se, &r->cfg, 0, DT_US);
    q16_t s1 = speed_est_update(&r->se, &r->cfg, 5, 0u);
    assert_int_equal(s0, s1);
    assert_true(r->se.pos_counts == 5);
    for (int k = 0; k < 100; k++)
        speed_est_update(&r->se, &r->cfg, 0, 1000000u); /* long pauses: stays finite */
    assert_true(llabs(r->se.err_q24) <= ((int64_t)SPEED_EST_MAX_ERROR_COUNTS << 24));
}

/* Garbage at full scale (+-32767 counts every step) saturates, never overflows. */
static void test_speed_est_update_full_scale_input_saturates(void **state)
{
    rig_t *r = *state;
    q16_t s = 0;
    for (int k = 0; k < 5000; k++)
        s = speed_est_update(&r->se, &r->cfg, 32767, DT_US);
    assert_true(s / Q16 > 1000.0 && s / Q16 < 32001.0);
    for (int k = 0; k < 5000; k++)
        s = speed_est_update(&r->se, &r->cfg, -32768, DT_US);
    assert_true(s / Q16 < -1000.0 && s / Q16 > -32001.0);
    speed_est_reset(&r->se);
    assert_int_equal(r->se.speed_rad_s, 0);
    /* after a reset at rest it reads zero */
    for (int k = 0; k < 100; k++)
        s = speed_est_update(&r->se, &r->cfg, 0, DT_US);
    assert_int_equal(s, 0);
}

/* The smallest and largest encoders still read a steady speed. */
static void test_speed_est_update_extreme_cpr_steady(void **state)
{
    (void)state;
    const int32_t cprs[] = {16, 1000000};
    const double ws[] = {30.0, 30.0};
    for (int i = 0; i < 2; i++) {
        speed_est_cfg_t c;
        speed_est_t se;
        assert_true(speed_est_cfg_init(&c, cprs[i], SPEED_EST_DEFAULT_BANDWIDTH_RAD_S));
        speed_est_init(&se);
        int64_t prev = 0;
        double sum = 0.0;
        for (int k = 1; k <= 2000; k++) {
            int64_t n = (int64_t)floor(ws[i] * k * DT * cprs[i] / (2.0 * M_PI));
            double s = speed_est_update(&se, &c, (int32_t)(n - prev), DT_US) / Q16;
            prev = n;
            if (k > 1000)
                sum += s;
        }
        assert_true(fabs(sum / 1000.0 - ws[i]) <= 0.01 * ws[i]);
    }
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_speed_est_cfg_init_out_of_range_rejected),
        cmocka_unit_test_setup(test_speed_est_update_steady_1rad_s_within_2pct, setup),
        cmocka_unit_test_setup(test_speed_est_update_steady_negative_1rad_s_within_2pct, setup),
        cmocka_unit_test_setup(test_speed_est_update_steady_0p2rad_s_within_5pct, setup),
        cmocka_unit_test_setup(test_speed_est_update_steady_10_and_30rad_s_within_0p5pct, setup),
        cmocka_unit_test_setup(test_speed_est_update_step_follows_analytic_response, setup),
        cmocka_unit_test_setup(test_speed_est_update_ramp_lags_by_2a_over_b, setup),
        cmocka_unit_test_setup(test_speed_est_update_counter_wraps_position_exact, setup),
        cmocka_unit_test_setup(test_speed_est_update_zero_dt_keeps_estimate, setup),
        cmocka_unit_test_setup(test_speed_est_update_full_scale_input_saturates, setup),
        cmocka_unit_test(test_speed_est_update_extreme_cpr_steady),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
