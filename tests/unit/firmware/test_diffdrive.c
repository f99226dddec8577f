/*
 * test_diffdrive.c - kinematics and the ros2-style speed limiter against
 * double references: clamps, ramps, signs, zero limits, STOP, CMD_WHEELS scaling.
 */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>

#include <cmocka.h>

#include "diffdrive.h"

#include "ddrive_params.h"

#define RATIO_1 PARAM_WHEEL_DIAMETER_RATIO_DEFAULT_RAW /* E_d = 1 */

#define Q16 65536.0

static q16_t q(double x)
{
    return (q16_t)lround(x * Q16);
}
static double d(q16_t x)
{
    return x / Q16;
}
static diffdrive_twist_t tw(double v, double w)
{
    diffdrive_twist_t t = {q(v), q(w)};
    return t;
}

static diffdrive_cfg_t default_cfg(void)
{
    diffdrive_cfg_t c;
    assert_true(diffdrive_cfg_set_geometry(&c, 50000, 200000, RATIO_1));
    diffdrive_cfg_set_limits(&c, 1500, 6000, 2000, 10000);
    return c;
}

static uint64_t rs = 0x9E3779B97F4A7C15u;
static double urand(double lo, double hi)
{
    rs ^= rs << 13;
    rs ^= rs >> 7;
    rs ^= rs << 17;
    return lo + (hi - lo) * (double)(rs >> 11) / 9007199254740992.0;
}

static void test_diffdrive_cfg_set_geometry_out_of_range_rejected(void **state)
{
    (void)state;
    diffdrive_cfg_t c = default_cfg();
    assert_false(diffdrive_cfg_set_geometry(&c, 4999, 200000, RATIO_1));
    assert_false(diffdrive_cfg_set_geometry(&c, 500001, 200000, RATIO_1));
    assert_false(diffdrive_cfg_set_geometry(&c, 50000, 19999, RATIO_1));
    assert_false(diffdrive_cfg_set_geometry(&c, 50000, 2000001, RATIO_1));
    assert_true(diffdrive_cfg_set_geometry(&c, 5000, 2000000, RATIO_1));
    assert_true(diffdrive_cfg_set_geometry(&c, 500000, 20000, RATIO_1));
}

/* wheel_diameter_ratio: the default is E_d = 1 (k = 1 exactly, the old
 * geometry), and the module takes exactly the DBC's range (the generated
 * header's, not retyped). */
static void test_diffdrive_side_scale_dbc_default_and_range(void **state)
{
    (void)state;
    assert_int_equal(PARAM_WHEEL_DIAMETER_RATIO_SCALE_NUM, 1);
    assert_int_equal(PARAM_WHEEL_DIAMETER_RATIO_SCALE_DEN, 1000000);
    assert_int_equal(PARAM_WHEEL_DIAMETER_RATIO_DEFAULT_RAW, 1000000);
    assert_int_equal(PARAM_WHEEL_DIAMETER_RATIO_ACCESS, PARAM_ACCESS_IDLE);
    q30_t k[2] = {0, 0};
    assert_true(diffdrive_side_scale(PARAM_WHEEL_DIAMETER_RATIO_DEFAULT_RAW, k));
    assert_int_equal(k[DIFFDRIVE_LEFT], FX_Q30_ONE);
    assert_int_equal(k[DIFFDRIVE_RIGHT], FX_Q30_ONE);
    assert_true(diffdrive_side_scale(PARAM_WHEEL_DIAMETER_RATIO_MIN_RAW, k));
    assert_true(diffdrive_side_scale(PARAM_WHEEL_DIAMETER_RATIO_MAX_RAW, k));
    q30_t keep[2] = {k[0], k[1]};
    assert_false(diffdrive_side_scale(PARAM_WHEEL_DIAMETER_RATIO_MIN_RAW - 1, k));
    assert_false(diffdrive_side_scale(PARAM_WHEEL_DIAMETER_RATIO_MAX_RAW + 1, k));
    assert_int_equal(k[0], keep[0]);
    assert_int_equal(k[1], keep[1]);
    diffdrive_cfg_t c;
    assert_false(diffdrive_cfg_set_geometry(&c, 50000, 200000, PARAM_WHEEL_DIAMETER_RATIO_MAX_RAW + 1));
    /* k_l = 2 / (E_d + 1), k_r = 2 E_d / (E_d + 1): the mean radius is kept */
    const int32_t ppm[] = {PARAM_WHEEL_DIAMETER_RATIO_MIN_RAW, 997000, 1003000, 1000001,
                           PARAM_WHEEL_DIAMETER_RATIO_MAX_RAW};
    for (int i = 0; i < 5; i++) {
        double e = ppm[i] * 1e-6;
        assert_true(diffdrive_side_scale(ppm[i], k));
        assert_true(fabs(k[DIFFDRIVE_LEFT] / 1073741824.0 - 2 / (e + 1)) <= 1e-9);
        assert_true(fabs(k[DIFFDRIVE_RIGHT] / 1073741824.0 - 2 * e / (e + 1)) <= 1e-9);
        assert_true((int64_t)k[0] + k[1] == 2 * (int64_t)FX_Q30_ONE);
    }
}

/* Unequal radii: w_r = (v + b w) / r_r, w_l = (v - b w) / r_l and back,
 * against double, over the ratio range and the geometry's extremes. */
static void test_diffdrive_to_wheels_unequal_radii_matches_double(void **state)
{
    (void)state;
    const int32_t rr[] = {5000, 50000, 500000};
    const int32_t ss[] = {20000, 200000, 2000000};
    const int32_t ppm[] = {PARAM_WHEEL_DIAMETER_RATIO_MIN_RAW, 996500, 1003000,
                           PARAM_WHEEL_DIAMETER_RATIO_MAX_RAW};
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++)
            for (int m = 0; m < 4; m++) {
                diffdrive_cfg_t c;
                assert_true(diffdrive_cfg_set_geometry(&c, rr[i], ss[j], ppm[m]));
                double r = rr[i] * 1e-6, b = ss[j] * 1e-6 / 2, e = ppm[m] * 1e-6;
                double rl = 2 * r / (e + 1), rrt = 2 * r / (1 / e + 1);
                for (int k = 0; k < 5000; k++) {
                    double v = d(q(urand(-10, 10))), w = d(q(urand(-30, 30)));
                    double wr = (v + b * w) / rrt, wl = (v - b * w) / rl;
                    diffdrive_wheels_t out = diffdrive_to_wheels(&c, tw(v, w));
                    if (fabs(wr) < 32000 && fabs(wl) < 32000) {
                        assert_true(fabs(d(out.right_rad_s) - wr) <= 3e-5);
                        assert_true(fabs(d(out.left_rad_s) - wl) <= 3e-5);
                    }
                    double l = d(q(urand(-100, 100))), rt = d(q(urand(-100, 100)));
                    diffdrive_twist_t t = diffdrive_from_wheels(&c, (diffdrive_wheels_t){q(l), q(rt)});
                    assert_true(fabs(d(t.v_m_s) - (rrt * rt + rl * l) / 2) <= 2e-5);
                    assert_true(fabs(d(t.w_rad_s) - (rrt * rt - rl * l) / (2 * b)) <= 2e-5 + 1e-6 * r / b * 200);
                }
            }
    /* E_d = 1.003 on the default robot: a straight twist turns the smaller
     * (left) wheel faster, by exactly the ratio; equal wheel speeds curve left */
    diffdrive_cfg_t c;
    assert_true(diffdrive_cfg_set_geometry(&c, 50000, 200000, 1003000));
    diffdrive_wheels_t f = diffdrive_to_wheels(&c, tw(0.5, 0));
    assert_true(fabs(d(f.left_rad_s) / d(f.right_rad_s) - 1.003) < 1e-5);
    diffdrive_twist_t t = diffdrive_from_wheels(&c, (diffdrive_wheels_t){q(10.0), q(10.0)});
    assert_true(fabs(d(t.w_rad_s) - 10.0 * (0.050075 - 0.049925) / 0.2) < 2e-5);
    assert_true(t.w_rad_s > 0);
}

/* w_r = (v + b w) / r, w_l = (v - b w) / r within 3e-5 rad/s, over random
 * twists and the parameter range's extremes; and back (forward kinematics). */
static void test_diffdrive_to_wheels_random_matches_double(void **state)
{
    (void)state;
    const int32_t rr[] = {5000, 50000, 123457, 500000};
    const int32_t ss[] = {20000, 200000, 777777, 2000000};
    for (int i = 0; i < 4; i++)
        for (int j = 0; j < 4; j++) {
            diffdrive_cfg_t c;
            assert_true(diffdrive_cfg_set_geometry(&c, rr[i], ss[j], RATIO_1));
            double r = rr[i] * 1e-6, b = ss[j] * 1e-6 / 2;
            for (int k = 0; k < 20000; k++) {
                double v = d(q(urand(-10, 10))), w = d(q(urand(-30, 30))); /* exact inputs */
                double wr = (v + b * w) / r, wl = (v - b * w) / r;
                diffdrive_wheels_t out = diffdrive_to_wheels(&c, tw(v, w));
                /* Q.20 factors (<= 4.8e-7 x |v| <= 10, |w| <= 30) + output rounding */
                const double tol = 3e-5;
                if (fabs(wr) < 32000 && fabs(wl) < 32000) {
                    assert_true(fabs(d(out.right_rad_s) - wr) <= tol);
                    assert_true(fabs(d(out.left_rad_s) - wl) <= tol);
                }
                /* forward kinematics on random wheel speeds */
                double l = d(q(urand(-100, 100))), rt = d(q(urand(-100, 100)));
                diffdrive_wheels_t wh = {q(l), q(rt)};
                diffdrive_twist_t t = diffdrive_from_wheels(&c, wh);
                assert_true(fabs(d(t.v_m_s) - r * (rt + l) / 2) <= 2e-5);
                assert_true(fabs(d(t.w_rad_s) - r * (rt - l) / (2 * b)) <= 2e-5 + 1e-6 * r / b * 200);
            }
        }
    /* signs: forward = both wheels forward; positive w = right wheel faster */
    diffdrive_cfg_t c = default_cfg();
    diffdrive_wheels_t f = diffdrive_to_wheels(&c, tw(0.5, 0));
    assert_int_equal(f.left_rad_s, q(10.0));
    assert_int_equal(f.right_rad_s, q(10.0));
    diffdrive_wheels_t s = diffdrive_to_wheels(&c, tw(0, 1.0));
    assert_int_equal(s.right_rad_s, q(2.0));
    assert_int_equal(s.left_rad_s, q(-2.0));
    /* saturation instead of overflow */
    diffdrive_cfg_t big;
    assert_true(diffdrive_cfg_set_geometry(&big, 5000, 2000000, RATIO_1));
    diffdrive_twist_t huge = {INT32_MAX, INT32_MAX};
    diffdrive_wheels_t h = diffdrive_to_wheels(&big, huge);
    assert_int_equal(h.right_rad_s, INT32_MAX);
}

static void test_diffdrive_limit_velocity_clamped_both_signs(void **state)
{
    (void)state;
    diffdrive_cfg_t c = default_cfg();
    diffdrive_cfg_set_limits(&c, 1500, 6000, 0, 0); /* no acceleration limits */
    diffdrive_twist_t o = diffdrive_limit(&c, tw(5.0, 20.0), tw(0, 0), 1000u);
    assert_int_equal(o.v_m_s, q(1.5));
    assert_int_equal(o.w_rad_s, q(6.0));
    o = diffdrive_limit(&c, tw(-5.0, -20.0), tw(0, 0), 1000u);
    assert_int_equal(o.v_m_s, -q(1.5));
    assert_int_equal(o.w_rad_s, -q(6.0));
    o = diffdrive_limit(&c, tw(0.3, -1.0), tw(1.0, 1.0), 1000u); /* inside: passes, no ramp */
    assert_int_equal(o.v_m_s, q(0.3));
    assert_int_equal(o.w_rad_s, q(-1.0));
    diffdrive_twist_t ext = {INT32_MIN, INT32_MAX};
    o = diffdrive_limit(&c, ext, tw(0, 0), 1000u);
    assert_int_equal(o.v_m_s, -q(1.5));
    assert_int_equal(o.w_rad_s, q(6.0));
}

/* Zero speed limits hold the robot still whatever the target. */
static void test_diffdrive_limit_zero_speed_limits_output_zero(void **state)
{
    (void)state;
    diffdrive_cfg_t c = default_cfg();
    diffdrive_cfg_set_limits(&c, 0, 0, 0, 0);
    diffdrive_twist_t o = diffdrive_limit(&c, tw(1.0, -2.0), tw(0, 0), 1000u);
    assert_int_equal(o.v_m_s, 0);
    assert_int_equal(o.w_rad_s, 0);
    diffdrive_cfg_set_limits(&c, -5, -5, -5, -5); /* negative raws = 0 */
    assert_int_equal(c.max_v_m_s, 0);
    assert_int_equal(c.max_accel_m_s2, 0);
}

/* Ramp 0 -> 1.5 m/s at 2 m/s^2 and 0 -> -6 rad/s at 10 rad/s^2, 1 ms steps:
 * every step changes by at most a dt (to the rounding of one LSB), and the
 * target is reached at 750 ms and 600 ms (+-1 step). */
static void test_diffdrive_limit_accel_ramps_at_limit(void **state)
{
    (void)state;
    diffdrive_cfg_t c = default_cfg();
    diffdrive_twist_t cmd = tw(0, 0);
    int tv = -1, tw_ = -1;
    for (int k = 1; k <= 1000; k++) {
        diffdrive_twist_t n = diffdrive_limit(&c, tw(3.0, -10.0), cmd, 1000u);
        assert_true(fabs(d(n.v_m_s) - d(cmd.v_m_s)) <= 0.002 + 1.0 / Q16);
        assert_true(fabs(d(n.w_rad_s) - d(cmd.w_rad_s)) <= 0.010 + 1.0 / Q16);
        assert_true(n.v_m_s >= cmd.v_m_s && n.w_rad_s <= cmd.w_rad_s); /* monotonic, right sign */
        cmd = n;
        if (tv < 0 && cmd.v_m_s == q(1.5))
            tv = k;
        if (tw_ < 0 && cmd.w_rad_s == q(-6.0))
            tw_ = k;
        if (k == 100) { /* halfway-ish: v = a t */
            assert_true(fabs(d(cmd.v_m_s) - 0.2) <= 1e-3);
            assert_true(fabs(d(cmd.w_rad_s) + 1.0) <= 1e-3);
        }
    }
    assert_true(abs(tv - 750) <= 1);
    assert_true(abs(tw_ - 600) <= 1);
    /* dt scales the step: one 10 ms step moves 0.02 m/s */
    diffdrive_twist_t n = diffdrive_limit(&c, tw(1.0, 0), tw(0, 0), 10000u);
    assert_true(fabs(d(n.v_m_s) - 0.02) <= 2.0 / Q16);
    /* dt = 0: no change where a limit is set */
    n = diffdrive_limit(&c, tw(1.0, 1.0), tw(0.5, 0.5), 0u);
    assert_int_equal(n.v_m_s, q(0.5));
    assert_int_equal(n.w_rad_s, q(0.5));
    /* huge dt is clamped to 100 ms: at most 0.2 m/s */
    n = diffdrive_limit(&c, tw(1.0, 0), tw(0, 0), 4000000000u);
    assert_true(fabs(d(n.v_m_s) - 0.2) <= 2.0 / Q16);
}

/* STOP falls out of the limiter: from (1.0 m/s, 3 rad/s) a zero target ramps
 * down at 2 m/s^2 and 10 rad/s^2 (500 ms and 300 ms), never crossing zero. */
static void test_diffdrive_limit_stop_ramps_to_zero_at_decel_limits(void **state)
{
    (void)state;
    diffdrive_cfg_t c = default_cfg();
    diffdrive_twist_t cmd = tw(1.0, 3.0);
    int tv = -1, tw_ = -1;
    for (int k = 1; k <= 700; k++) {
        cmd = diffdrive_limit(&c, tw(0, 0), cmd, 1000u);
        assert_true(cmd.v_m_s >= 0 && cmd.w_rad_s >= 0);
        if (tv < 0 && cmd.v_m_s == 0)
            tv = k;
        if (tw_ < 0 && cmd.w_rad_s == 0)
            tw_ = k;
    }
    assert_true(abs(tv - 500) <= 1);
    assert_true(abs(tw_ - 300) <= 1);
    /* with no acceleration limit the STOP is immediate */
    diffdrive_cfg_set_limits(&c, 1500, 6000, 0, 0);
    cmd = diffdrive_limit(&c, tw(0, 0), tw(-1.0, -3.0), 1000u);
    assert_int_equal(cmd.v_m_s, 0);
    assert_int_equal(cmd.w_rad_s, 0);
}

/* Velocity clamp first: a speed limit lowered while moving at 1.5 m/s is
 * approached at the deceleration limit (no step). */
static void test_diffdrive_limit_lowered_speed_limit_decelerates_smoothly(void **state)
{
    (void)state;
    diffdrive_cfg_t c = default_cfg();
    diffdrive_cfg_set_limits(&c, 500, 6000, 2000, 10000);
    diffdrive_twist_t cmd = tw(1.5, 0);
    for (int k = 1; k <= 600; k++) {
        diffdrive_twist_t n = diffdrive_limit(&c, tw(1.5, 0), cmd, 1000u);
        assert_true(cmd.v_m_s - n.v_m_s <= q(0.002) + 1);
        cmd = n;
    }
    assert_int_equal(cmd.v_m_s, q(0.5));
}

/* A tiny acceleration limit (0.001 m/s^2 = 0.07 LSB per 1 ms) still ramps at
 * the documented minimum of 1 LSB per step. */
static void test_diffdrive_limit_tiny_accel_still_ramps(void **state)
{
    (void)state;
    diffdrive_cfg_t c = default_cfg();
    diffdrive_cfg_set_limits(&c, 1500, 6000, 1, 1);
    diffdrive_twist_t n = diffdrive_limit(&c, tw(1.0, -1.0), tw(0, 0), 1000u);
    assert_int_equal(n.v_m_s, 1);
    assert_int_equal(n.w_rad_s, -1);
}

/* CMD_WHEELS: one common factor, ratio kept, rim speed <= max_linear_speed,
 * implied |w| <= max_angular_speed; inside targets unchanged. */
static void test_diffdrive_clamp_wheels_scales_preserving_ratio(void **state)
{
    (void)state;
    diffdrive_cfg_t c = default_cfg(); /* 1.5 m/s -> 30 rad/s per wheel; 6 rad/s -> |wr - wl| <= 24 */
    diffdrive_wheels_t in = {q(10.0), q(-5.0)};
    diffdrive_wheels_t o = diffdrive_clamp_wheels(&c, in);
    assert_int_equal(o.left_rad_s, in.left_rad_s);
    assert_int_equal(o.right_rad_s, in.right_rad_s);
    /* rim speed: 60 and 30 rad/s -> 30 and 15 */
    in = (diffdrive_wheels_t){q(60.0), q(30.0)};
    o = diffdrive_clamp_wheels(&c, in);
    assert_true(fabs(d(o.left_rad_s) - 30.0) <= 2e-5);
    assert_true(fabs(d(o.right_rad_s) - 15.0) <= 2e-5);
    /* yaw rate: 20 / -20 rad/s is w = 0.05 * 40 / 0.2 = 10 rad/s -> scale 0.6 */
    in = (diffdrive_wheels_t){q(-20.0), q(20.0)};
    o = diffdrive_clamp_wheels(&c, in);
    assert_true(fabs(d(o.left_rad_s) + 12.0) <= 2e-5);
    assert_true(fabs(d(o.right_rad_s) - 12.0) <= 2e-5);
    /* random: limits hold and the ratio is kept */
    for (int k = 0; k < 100000; k++) {
        double l = urand(-100, 100), r = urand(-100, 100);
        diffdrive_wheels_t w = {q(l), q(r)};
        diffdrive_wheels_t z = diffdrive_clamp_wheels(&c, w);
        double zl = d(z.left_rad_s), zr = d(z.right_rad_s);
        assert_true(fabs(zl) <= 30.0 + 1e-9 && fabs(zr) <= 30.0 + 1e-9);
        assert_true(0.05 * fabs(zr - zl) / 0.2 <= 6.0 + 1e-9);
        assert_true(fabs(zl * d(w.right_rad_s) - zr * d(w.left_rad_s)) <= 4e-3); /* ratio kept */
        double s = fmin(1.0, fmin(30.0 / fmax(fabs(l), fabs(r)), 6.0 / (0.05 * fabs(r - l) / 0.2)));
        assert_true(fabs(zl - s * d(w.left_rad_s)) <= 3e-4 && fabs(zr - s * d(w.right_rad_s)) <= 3e-4);
    }
    /* zero limits: everything to zero */
    diffdrive_cfg_set_limits(&c, 0, 0, 0, 0);
    o = diffdrive_clamp_wheels(&c, (diffdrive_wheels_t){q(3.0), q(-1.0)});
    assert_int_equal(o.left_rad_s, 0);
    assert_int_equal(o.right_rad_s, 0);
    /* extremes: no overflow */
    diffdrive_cfg_set_limits(&c, 10000, 30000, 0, 0);
    o = diffdrive_clamp_wheels(&c, (diffdrive_wheels_t){INT32_MIN, INT32_MAX});
    assert_true(fabs(d(o.left_rad_s)) <= 200.0 && fabs(d(o.right_rad_s)) <= 200.0);
}

/* Unequal radii: each wheel's rim speed r_k |w_k| within max_linear_speed,
 * the yaw |r_r w_r - r_l w_l| / 2b within max_angular_speed, ratio kept. */
static void test_diffdrive_clamp_wheels_unequal_radii_per_side_limits(void **state)
{
    (void)state;
    diffdrive_cfg_t c;
    assert_true(diffdrive_cfg_set_geometry(&c, 50000, 200000, PARAM_WHEEL_DIAMETER_RATIO_MAX_RAW));
    diffdrive_cfg_set_limits(&c, 1500, 6000, 0, 0);
    const double rl = 0.1 / 2.1, rr = 0.1 * 1.1 / 2.1;
    for (int k = 0; k < 20000; k++) {
        diffdrive_wheels_t w = {q(urand(-100, 100)), q(urand(-100, 100))};
        double l = d(w.left_rad_s), r = d(w.right_rad_s);
        diffdrive_wheels_t z = diffdrive_clamp_wheels(&c, w);
        double zl = d(z.left_rad_s), zr = d(z.right_rad_s);
        assert_true(rl * fabs(zl) <= 1.5 + 1e-6 && rr * fabs(zr) <= 1.5 + 1e-6);
        /* the firmware's own kinematics (diffdrive_from_wheels) keep the limit
         * exactly; the true radii within the Q.24 constants' 1e-7 */
        assert_true(fabs(d(diffdrive_from_wheels(&c, z).w_rad_s)) <= 6.0 + 1.0 / Q16);
        assert_true(fabs(rr * zr - rl * zl) / 0.2 <= 6.0 * (1 + 1e-6));
        double s = fmin(1.0, fmin(1.5 / (rl * fabs(l)), 1.5 / (rr * fabs(r))));
        s = fmin(s, 6.0 / (fabs(rr * r - rl * l) / 0.2));
        assert_true(fabs(zl - s * l) <= 3e-4 && fabs(zr - s * r) <= 3e-4);
    }
    /* the right (larger) wheel alone is over its limit: only it decides */
    diffdrive_wheels_t z = diffdrive_clamp_wheels(&c, (diffdrive_wheels_t){q(28.0), q(29.0)});
    assert_true(fabs(d(z.right_rad_s) - 1.5 / rr) <= 1e-4);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_diffdrive_cfg_set_geometry_out_of_range_rejected),
        cmocka_unit_test(test_diffdrive_side_scale_dbc_default_and_range),
        cmocka_unit_test(test_diffdrive_to_wheels_random_matches_double),
        cmocka_unit_test(test_diffdrive_to_wheels_unequal_radii_matches_double),
        cmocka_unit_test(test_diffdrive_limit_velocity_clamped_both_signs),
        cmocka_unit_test(test_diffdrive_limit_zero_speed_limits_output_zero),
        cmocka_unit_test(test_diffdrive_limit_accel_ramps_at_limit),
        cmocka_unit_test(test_diffdrive_limit_stop_ramps_to_zero_at_decel_limits),
        cmocka_unit_test(test_diffdrive_limit_lowered_speed_limit_decelerates_smoothly),
        cmocka_unit_test(test_diffdrive_limit_tiny_accel_still_ramps),
        cmocka_unit_test(test_diffdrive_clamp_wheels_scales_preserving_ratio),
        cmocka_unit_test(test_diffdrive_clamp_wheels_unequal_radii_per_side_limits),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
