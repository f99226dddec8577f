/*
 * test_calib.c - the calibration in fixed point against a double-precision
 * model of the two motors of a robot spinning in place (docs/calibration.md):
 *
 *   J_s dw/dt = K_tau i - B_v w,   L di/dt = E - R i - K_e w   (per side)
 *   J_s = (I_C + m d^2) r^2 / (2 b^2) + J_w   (the spin mode's inertia per wheel)
 *
 * integrated in 10 us sub-steps, read through a quantized encoder (floor of
 * the angle), speed_est and a current reading in whole mA; the duty acts as
 * duty x V_bat for the next 1 ms. The robot files of robots/ give the
 * constants; the firmware starts from the default robot's motor constants.
 */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>

#include "calib.h"
#include "params.h"
#include "robot.h"
#include "speed_est.h"

typedef struct {
    double R[2], L, Ktau[2], Ke[2], Bv, J, vbat, cpr, N;
    double w[2], i[2], phi[2];
    bool stalled[2];     /* the wheel does not turn */
    bool enc_dead[2];    /* the encoder register freezes */
    int32_t enc_prev[2];
} model_t;

static robot_t rb;
static model_t M;
static params_t P;

static void load(const char *path)
{
    char err[256];
    robot_defaults(&rb);
    if (path != NULL && !robot_load(&rb, path, err, sizeof err))
        fail_msg("%s", err);
    memset(&M, 0, sizeof M);
    const double b = rb.wheel_separation_m / 2, r = rb.wheel_radius_m, N = rb.gear_ratio;
    const double jw = rb.wheel_inertia_kg_m2 + rb.gear_efficiency * N * N * rb.rotor_inertia_kg_m2;
    M.J = (rb.yaw_inertia_kg_m2 + rb.mass_kg * rb.com_offset_m * rb.com_offset_m) * r * r / (2 * b * b) + jw;
    for (int s = 0; s < 2; s++) {
        M.R[s] = rb.resistance_ohm;
        M.Ktau[s] = rb.gear_efficiency * N * rb.torque_constant_nm_per_a;
        M.Ke[s] = N * rb.back_emf_v_s_per_rad;
    }
    M.L = rb.inductance_h;
    M.Bv = rb.gear_efficiency * N * N * rb.viscous_friction_nm_s_per_rad;
    M.vbat = rb.battery_voltage_v;
    M.N = N;
    M.cpr = round(rb.counts_per_motor_rev * N);
    /* the firmware: this robot's geometry, the default robot's motor constants */
    params_defaults(&P);
    P.raw[PARAM_WHEEL_RADIUS] = (int32_t)lround(r * 1e6);
    P.raw[PARAM_WHEEL_SEPARATION] = (int32_t)lround(2 * b * 1e6);
    P.raw[PARAM_ENCODER_CPR] = (int32_t)M.cpr;
    P.raw[PARAM_GEAR_RATIO] = (int32_t)lround(N * 1000);
    P.raw[PARAM_UNDERVOLTAGE_TRIP] = (int32_t)lround(0.75 * M.vbat * 1000);
}

/* The spin mode's gains by the rule of docs/robots.md §2 for side 0. */
static void rule(double *kp, double *ki, double *tau)
{
    const double a = M.Ktau[0] / M.R[0], c = M.Ktau[0] * M.Ke[0] / M.R[0] + M.Bv;
    *tau = M.J / c;
    *ki = 2 * M_PI * P.raw[PARAM_CONTROL_BANDWIDTH] / 1000.0 * c / a;
    *kp = *ki * *tau;
}

/* Run a calibration to its end (or abort_at_ms); returns its result. */
static calib_result_t run(calib_t *c, uint32_t battery_mv, int abort_at_ms)
{
    speed_est_cfg_t scfg;
    assert_true(speed_est_cfg_init(&scfg, (int32_t)M.cpr, SPEED_EST_DEFAULT_BANDWIDTH_RAD_S));
    speed_est_t se[2];
    speed_est_init(&se[0]);
    speed_est_init(&se[1]);
    uint32_t now = 123456789u;
    calib_start(c, &P, now);
    int16_t duty[2] = { 0, 0 };
    for (int ms = 0; ms < 30000; ms++) {
        const double v[2] = { duty[0] / 32767.0 * battery_mv / 1000.0, duty[1] / 32767.0 * battery_mv / 1000.0 };
        for (int k = 0; k < 100; k++) {
            const double h = 1e-5;
            for (int s = 0; s < 2; s++) {
                double di = M.L > 0 ? (v[s] - M.R[s] * M.i[s] - M.Ke[s] * M.w[s]) / M.L : 0;
                if (M.L > 0)
                    M.i[s] += di * h;
                else
                    M.i[s] = (v[s] - M.Ke[s] * M.w[s]) / M.R[s];
                M.w[s] = M.stalled[s] ? 0 : M.w[s] + (M.Ktau[s] * M.i[s] - M.Bv * M.w[s]) / M.J * h;
                M.phi[s] += M.w[s] * h;
            }
        }
        now += 1000u;
        calib_inputs_t in = { .battery_mv = battery_mv };
        for (int s = 0; s < 2; s++) {
            int32_t cnt = M.enc_dead[s] ? M.enc_prev[s] : (int32_t)floor(M.phi[s] * M.cpr / (2 * M_PI));
            in.delta_counts[s] = cnt - M.enc_prev[s];
            M.enc_prev[s] = cnt;
            in.current_ma[s] = (int32_t)lround(M.i[s] * 1000);
            in.speed_rad_s[s] = speed_est_update(&se[s], &scfg, in.delta_counts[s], 1000u);
        }
        if (ms == abort_at_ms) {
            calib_abort(c);
            return c->result;
        }
        calib_result_t r = calib_step(c, &in, now, duty);
        if (r != CALIB_RESULT_RUNNING)
            return r;
    }
    fail_msg("the calibration did not end in 30 s");
    return CALIB_RESULT_RUNNING;
}

static void check_robot(const char *path)
{
    load(path);
    calib_t c;
    assert_int_equal(run(&c, (uint32_t)lround(M.vbat * 1000), -1), CALIB_RESULT_OK);
    const double r = c.out.resistance_raw * 1e-4, kw = c.out.back_emf_raw * 1e-7;
    double kp, ki, tau;
    rule(&kp, &ki, &tau);
    printf("# %s: R %.4f (%.4f), K_w %.6f (%.6f), tau %.4f (%.4f), kp %.3f (%.3f), ki %.3f (%.3f)\n",
           path ? path : "default", r, rb.resistance_ohm, kw, rb.back_emf_v_s_per_rad, c.out.tau_us * 1e-6, tau,
           c.out.kp_raw * 1e-3, kp, c.out.ki_raw * 1e-3, ki);
    assert_true(fabs(r / rb.resistance_ohm - 1) < 0.03); /* the bound: 1 mA of friction current on the small robot */
    assert_true(fabs(kw / rb.back_emf_v_s_per_rad - 1) < 0.015);
    assert_true(fabs(c.out.tau_us * 1e-6 / tau - 1) < 0.03);
    assert_true(fabs(c.out.ki_raw * 1e-3 / ki - 1) < 0.02);
    assert_true(fabs(c.out.kp_raw * 1e-3 / kp - 1) < 0.04);
    assert_int_equal(c.step, CALIB_STEP_NONE);
}

static void test_calib_step_default_robot_measures_within_3_percent(void **state)
{
    (void)state;
    check_robot(NULL);
}

static void test_calib_step_heavy_robot_from_default_constants_within_3_percent(void **state)
{
    (void)state;
    check_robot("robots/heavy.ini");
}

static void test_calib_step_small_robot_from_default_constants_within_3_percent(void **state)
{
    (void)state;
    check_robot("robots/small.ini");
}

/* A calibration at 12 V fails NO_TURN, naming side (1 left, 2 right). */
static void assert_no_turn_on(uint8_t side)
{
    calib_t c;
    assert_int_equal(run(&c, 12000u, -1), CALIB_RESULT_NO_TURN);
    assert_int_equal(c.side, side);
}

static void test_calib_step_stalled_wheel_fails_no_turn(void **state)
{
    (void)state;
    load(NULL);
    M.stalled[0] = true;
    assert_no_turn_on(1u);
}

static void test_calib_step_dead_encoder_fails_no_turn(void **state)
{
    (void)state;
    load(NULL);
    M.enc_dead[1] = true;
    assert_no_turn_on(2u);
}

static void test_calib_step_low_battery_fails_battery(void **state)
{
    (void)state;
    load(NULL);
    calib_t c;
    /* trip 9 V: 9/8 of it is 10.125 V */
    assert_int_equal(run(&c, 10100u, -1), CALIB_RESULT_BATTERY);
    load(NULL);
    assert_int_equal(run(&c, 10200u, -1), CALIB_RESULT_OK);
}

static void test_calib_step_motors_11_percent_apart_fail_disagree(void **state)
{
    (void)state;
    load(NULL);
    M.R[1] *= 1.11;
    calib_t c;
    assert_int_equal(run(&c, 12000u, -1), CALIB_RESULT_DISAGREE);
    load(NULL);
    M.R[1] *= 1.08; /* 8 % apart: the mean */
    assert_int_equal(run(&c, 12000u, -1), CALIB_RESULT_OK);
    assert_true(fabs(c.out.resistance_raw * 1e-4 / (rb.resistance_ohm * 1.04) - 1) < 0.01);
}

static void test_calib_step_moving_at_start_fails_not_still(void **state)
{
    (void)state;
    load(NULL);
    M.w[0] = M.w[1] = 5.0;
    M.i[0] = M.i[1] = 0;
    M.Bv = 0; /* it keeps turning: no friction, an open circuit would still brake it, so R huge */
    M.R[0] = M.R[1] = 1e9;
    M.L = 0; /* reduced order: i = (V - K_e w) / R ~ 0 */
    calib_t c;
    assert_int_equal(run(&c, 12000u, -1), CALIB_RESULT_NOT_STILL);
}

static void test_calib_abort_mid_run_reports_aborted(void **state)
{
    (void)state;
    load(NULL);
    calib_t c;
    assert_int_equal(run(&c, 12000u, 2500), CALIB_RESULT_ABORTED);
    assert_false(calib_running(&c));
    int16_t duty[2] = { 1, 1 };
    calib_inputs_t in = { .battery_mv = 12000u };
    assert_int_equal(calib_step(&c, &in, 0u, duty), CALIB_RESULT_ABORTED);
    assert_int_equal(duty[0], 0);
    assert_int_equal(duty[1], 0);
}

static void test_calib_progress_rises_to_100(void **state)
{
    (void)state;
    load(NULL);
    calib_t c;
    calib_start(&c, &P, 0u);
    assert_int_equal(calib_progress(&c, 0u), 0);
    assert_true(calib_progress(&c, 200000u) > 0);
    assert_int_equal(run(&c, 12000u, -1), CALIB_RESULT_OK);
    assert_int_equal(calib_progress(&c, 0u), 100);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_calib_step_default_robot_measures_within_3_percent),
        cmocka_unit_test(test_calib_step_heavy_robot_from_default_constants_within_3_percent),
        cmocka_unit_test(test_calib_step_small_robot_from_default_constants_within_3_percent),
        cmocka_unit_test(test_calib_step_stalled_wheel_fails_no_turn),
        cmocka_unit_test(test_calib_step_dead_encoder_fails_no_turn),
        cmocka_unit_test(test_calib_step_low_battery_fails_battery),
        cmocka_unit_test(test_calib_step_motors_11_percent_apart_fail_disagree),
        cmocka_unit_test(test_calib_step_moving_at_start_fails_not_still),
        cmocka_unit_test(test_calib_abort_mid_run_reports_aborted),
        cmocka_unit_test(test_calib_progress_rises_to_100),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
