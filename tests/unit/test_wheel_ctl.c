/*
 * test_wheel_ctl.c - the wheel speed controller in fixed point, closed around
 * a double-precision model of one default-robot wheel (MODEL.md §5/§6):
 *
 *   J_eq dw/dt = K_tau i - B_v w,   L di/dt = E - R i - K_e w
 *   K_tau = eta N K_t, K_e = N K_w, B_v = eta N^2 b_m, J_eq from tau_v = 0.1797 s
 *
 * through a quantized encoder (floor of the exact angle, 16-bit register,
 * int16 deltas) and speed_est, a current reading in whole mA, and the duty
 * applied as duty * V_bat for the next 1 ms (zero-order hold). The SPEC §6
 * step targets are asserted on the plant's true speed.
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
#include "ddrive_params.h"
#include "wheel_ctl.h"
#include "robot.h"

#define Q16 65536.0

/* The robot: robots/default.ini unless a test loads another (sim/robot.c);
 * the model's constants (docs/model.md §4) come from its file alone. */
static robot_t rb;
static double R_OHM, L_H, NGEAR, K_TAU, K_E, B_V, J_EQ, VBAT;
static int32_t CPR;
static wheel_ctl_motor_t MOTOR; /* the firmware's parameters for it */
static double j_scale = 1.0; /* robustness runs scale the inertia */

static void use_robot(const char *path)
{
    robot_defaults(&rb);
    char err[256];
    if (path != NULL && !robot_load(&rb, path, err, sizeof err))
        fail_msg("%s", err);
    robot_figures_t f;
    robot_figures(&rb, 1.0, &f);
    R_OHM = rb.resistance_ohm;
    L_H = rb.inductance_h;
    if (!(L_H > 0.0))
        fail_msg("%s: this rig integrates the armature: it needs inductance_h > 0", path);
    NGEAR = rb.gear_ratio;
    K_TAU = rb.gear_efficiency * NGEAR * rb.torque_constant_nm_per_a;
    K_E = NGEAR * rb.back_emf_v_s_per_rad;
    B_V = rb.gear_efficiency * NGEAR * NGEAR * rb.viscous_friction_nm_s_per_rad;
    J_EQ = f.wheel_inertia_straight_kg_m2; /* straight line: m_eff r^2 / 2 per wheel */
    VBAT = rb.battery_voltage_v;
    CPR = (int32_t)lround(rb.counts_per_motor_rev * NGEAR);
    MOTOR = (wheel_ctl_motor_t){ (int32_t)lround(NGEAR * 1000.0), (int32_t)lround(rb.back_emf_v_s_per_rad * 1e7),
                                 (int32_t)lround(R_OHM * 1e4) };
}

static double j_eq(void)
{
    return j_scale * J_EQ;
}

typedef struct {
    double w, i, phi;    /* wheel speed, current, angle */
    double load_nm;      /* external load torque (opposes +w) */
    double vbat;         /* battery voltage, V */
    uint16_t reg;
    speed_est_cfg_t se_cfg;
    speed_est_t se;
    wheel_ctl_cfg_t cfg;
    wheel_ctl_t ctl;
    double v_applied;
    double imax;         /* largest |i| seen */
} wheel_rig_t;

static void plant_deriv(const wheel_rig_t *r, double w, double i, double v, double *dw, double *di)
{
    *dw = (K_TAU * i - B_V * w - r->load_nm) / j_eq();
    *di = (v - R_OHM * i - K_E * w) / L_H;
}

static void plant_advance(wheel_rig_t *r, double v, double dt)
{
    const int n = 20;
    const double h = dt / n;
    for (int k = 0; k < n; k++) { /* RK4 */
        double w = r->w, i = r->i;
        double k1w, k1i, k2w, k2i, k3w, k3i, k4w, k4i;
        plant_deriv(r, w, i, v, &k1w, &k1i);
        plant_deriv(r, w + h / 2 * k1w, i + h / 2 * k1i, v, &k2w, &k2i);
        plant_deriv(r, w + h / 2 * k2w, i + h / 2 * k2i, v, &k3w, &k3i);
        plant_deriv(r, w + h * k3w, i + h * k3i, v, &k4w, &k4i);
        r->w += h / 6 * (k1w + 2 * k2w + 2 * k3w + k4w);
        r->i += h / 6 * (k1i + 2 * k2i + 2 * k3i + k4i);
        r->phi += h / 6 * (w + 2 * (w + h / 2 * k1w) + 2 * (w + h / 2 * k2w) + (w + h * k3w));
        if (fabs(r->i) > r->imax)
            r->imax = fabs(r->i);
    }
}

static void rig_init(wheel_rig_t *r, int32_t kp_raw, int32_t ki_raw, int32_t bw, int32_t ilim_ma)
{
    *r = (wheel_rig_t){0};
    r->vbat = VBAT;
    assert_true(speed_est_cfg_init(&r->se_cfg, CPR, bw));
    speed_est_init(&r->se);
    wheel_ctl_cfg_from_params(&r->cfg, kp_raw, ki_raw, ilim_ma, &MOTOR);
    wheel_ctl_init(&r->ctl);
}

/* One 1 ms control period: sample, control, apply for the next 1 ms. */
static void rig_step(wheel_rig_t *r, double target)
{
    int64_t counts = (int64_t)floor(r->phi * CPR / (2.0 * M_PI));
    uint16_t now = (uint16_t)(uint64_t)counts;
    int16_t delta = (int16_t)(uint16_t)(now - r->reg);
    r->reg = now;
    q16_t w_est = speed_est_update(&r->se, &r->se_cfg, delta, 1000u);
    int32_t i_ma = (int32_t)lround(r->i * 1000.0);
    uint32_t vbat_mv = (uint32_t)lround(r->vbat * 1000.0);
    int16_t duty = wheel_ctl_step(&r->ctl, &r->cfg, (q16_t)lround(target * Q16), w_est, i_ma,
                                  vbat_mv, 1000u);
    r->v_applied = duty / 32767.0 * r->vbat;
    plant_advance(r, r->v_applied, 0.001);
}

typedef struct {
    double rise_s, overshoot, mean_err, imax;
} step_result_t;

/* Step 0 -> w_target at t = 0, 1.2 s; metrics on the true plant speed. */
static step_result_t run_step(int32_t kp_raw, int32_t ki_raw, int32_t bw, int32_t ilim_ma,
                              double w_target)
{
    static wheel_rig_t r;
    rig_init(&r, kp_raw, ki_raw, bw, ilim_ma);
    double t10 = -1, t90 = -1, wmax = 0, sum = 0, prev = 0;
    const double sgn = w_target < 0 ? -1.0 : 1.0; /* metrics on |w| in the target's direction */
    int nsum = 0;
    const double w_cmd = w_target;
    w_target *= sgn;
    for (int k = 1; k <= 1200; k++) {
        rig_step(&r, w_cmd);
        double t = k * 0.001, w = sgn * r.w;
        if (t10 < 0 && w >= 0.1 * w_target)
            t10 = t - 0.001 * (w - 0.1 * w_target) / (w - prev);
        if (t90 < 0 && w >= 0.9 * w_target)
            t90 = t - 0.001 * (w - 0.9 * w_target) / (w - prev);
        if (w > wmax)
            wmax = w;
        if (t > 0.5 && t <= 1.0) {
            sum += w;
            nsum++;
        }
        prev = w;
    }
    step_result_t res = {t90 - t10, wmax / w_target - 1.0,
                         fabs(sum / nsum - w_target) / w_target, r.imax};
    return res;
}

#ifndef WHEEL_TUNE
/* SPEC §6: 0 -> 10 rad/s, rise (10-90 %) <= 75 ms, overshoot <= 5 %, mean
 * error over 0.5-1.0 s <= 1 %, with the default gains and the 4 A limit. */
static void test_wheel_ctl_step_default_gains_meets_spec_step_targets(void **state)
{
    (void)state;
    j_scale = 1.0;
    step_result_t s = run_step(PARAM_SPEED_KP_DEFAULT_RAW, PARAM_SPEED_KI_DEFAULT_RAW,
                               SPEED_EST_DEFAULT_BANDWIDTH_RAD_S, 4000, 10.0);
    printf("      0->10 rad/s: rise %.1f ms, overshoot %.2f %%, mean error %.3f %%, peak %.2f A\n",
           s.rise_s * 1e3, s.overshoot * 100, s.mean_err * 100, s.imax);
    assert_true(s.rise_s <= 0.075);
    assert_true(s.overshoot <= 0.05);
    assert_true(s.mean_err <= 0.01);
    /* the 4 A limit holds within 10 % (one sample of lag) */
    assert_true(s.imax <= 4.4);
    /* and the rise is close to the current-limited bound: 8 rad/s at
     * K_tau 4 A / J_eq = 140 rad/s^2 is 57 ms */
    assert_true(s.rise_s >= 0.055);
}

static void test_wheel_ctl_step_negative_step_symmetric(void **state)
{
    (void)state;
    j_scale = 1.0;
    step_result_t s = run_step(PARAM_SPEED_KP_DEFAULT_RAW, PARAM_SPEED_KI_DEFAULT_RAW,
                               SPEED_EST_DEFAULT_BANDWIDTH_RAD_S, 4000, -10.0);
    assert_true(s.rise_s <= 0.075);
    assert_true(s.overshoot <= 0.05);
    assert_true(s.mean_err <= 0.01);
}

/* Robustness: inertia 0.8x .. 1.25x of nominal keeps overshoot <= 5 % and the
 * mean error <= 1 % (the rise time scales with the inertia under the limit). */
static void test_wheel_ctl_step_inertia_mismatch_still_within_overshoot(void **state)
{
    (void)state;
    const double js[] = {0.8, 1.25};
    for (int k = 0; k < 2; k++) {
        j_scale = js[k];
        step_result_t s = run_step(PARAM_SPEED_KP_DEFAULT_RAW, PARAM_SPEED_KI_DEFAULT_RAW,
                                   SPEED_EST_DEFAULT_BANDWIDTH_RAD_S, 4000, 10.0);
        printf("      J x%.2f: rise %.1f ms, overshoot %.2f %%, mean error %.3f %%\n", js[k],
               s.rise_s * 1e3, s.overshoot * 100, s.mean_err * 100);
        assert_true(s.overshoot <= 0.05);
        assert_true(s.mean_err <= 0.01);
    }
    j_scale = 1.0;
}

/* current_limit 0 = off: the battery alone limits (E/R = 5.5 A at 12 V); a 2 A
 * limit holds within 10 %. */
static void test_wheel_ctl_step_current_limit_off_and_lower(void **state)
{
    (void)state;
    j_scale = 1.0;
    step_result_t off = run_step(PARAM_SPEED_KP_DEFAULT_RAW, PARAM_SPEED_KI_DEFAULT_RAW,
                                 SPEED_EST_DEFAULT_BANDWIDTH_RAD_S, 0, 10.0);
    assert_true(off.imax > 5.0);
    step_result_t two = run_step(PARAM_SPEED_KP_DEFAULT_RAW, PARAM_SPEED_KI_DEFAULT_RAW,
                                 SPEED_EST_DEFAULT_BANDWIDTH_RAD_S, 2000, 10.0);
    printf("      limit off: peak %.2f A; 2 A limit: peak %.2f A, rise %.1f ms\n", off.imax,
           two.imax, two.rise_s * 1e3);
    assert_true(two.imax <= 2.2);
    assert_true(two.overshoot <= 0.05);
}

/* The model's gain is off by 20 % (kff too small): the integral removes the
 * steady error; mean error over 1.0-1.5 s <= 1 %. */
static void test_wheel_ctl_step_feedforward_mismatch_integral_removes_error(void **state)
{
    (void)state;
    static wheel_rig_t r;
    j_scale = 1.0;
    rig_init(&r, PARAM_SPEED_KP_DEFAULT_RAW, PARAM_SPEED_KI_DEFAULT_RAW,
             SPEED_EST_DEFAULT_BANDWIDTH_RAD_S, 4000);
    r.cfg.kff_v_per_rad_s = (q16_t)(r.cfg.kff_v_per_rad_s * 8 / 10);
    double sum = 0;
    int n = 0;
    for (int k = 1; k <= 1500; k++) {
        rig_step(&r, 5.0);
        if (k > 1000) {
            sum += r.w;
            n++;
        }
    }
    assert_true(fabs(sum / n - 5.0) <= 0.05);
    /* and without the integral a P-only loop keeps a visible error */
    rig_init(&r, PARAM_SPEED_KP_DEFAULT_RAW, 0, SPEED_EST_DEFAULT_BANDWIDTH_RAD_S, 4000);
    r.cfg.kff_v_per_rad_s = (q16_t)(r.cfg.kff_v_per_rad_s * 8 / 10);
    sum = 0;
    n = 0;
    for (int k = 1; k <= 1500; k++) {
        rig_step(&r, 5.0);
        if (k > 1000) {
            sum += r.w;
            n++;
        }
    }
    assert_true(fabs(sum / n - 5.0) > 0.05);
}

/* Anti-windup: 3 s of hard saturation (30 rad/s asked of a 3 V battery, which
 * reaches 8.6 rad/s), then the battery is back at 12 V and the target is
 * either 10 rad/s (same direction) or -5 rad/s (reversal). The stored integral
 * must not overshoot: the peak beyond the new target stays within 5 %, no
 * worse than a controller reset at the switch (+0.5 %), and the integral never
 * exceeded the battery voltage. (Without conditional integration the reversal
 * reaches -8.5 rad/s.) */
static void saturate_then(double target, double *peak_a, double *peak_b, double *final)
{
    static wheel_rig_t a, b;
    j_scale = 1.0;
    rig_init(&a, PARAM_SPEED_KP_DEFAULT_RAW, PARAM_SPEED_KI_DEFAULT_RAW,
             SPEED_EST_DEFAULT_BANDWIDTH_RAD_S, 4000);
    a.vbat = 3.0;
    for (int k = 0; k < 3000; k++) {
        rig_step(&a, 30.0);
        assert_true(llabs(a.ctl.integral_q32) <= (int64_t)(3.0 * 4294967296.0) + 4294967296LL / 100);
    }
    assert_true(a.ctl.saturated);
    b = a;
    wheel_ctl_reset(&b.ctl);
    a.vbat = b.vbat = 12.0;
    const double sgn = target < 0 ? -1.0 : 1.0;
    *peak_a = *peak_b = -1e9;
    for (int k = 0; k < 1500; k++) {
        rig_step(&a, target);
        rig_step(&b, target);
        *peak_a = fmax(*peak_a, sgn * a.w);
        *peak_b = fmax(*peak_b, sgn * b.w);
    }
    *final = a.w;
}

static void test_wheel_ctl_step_long_saturation_then_recovery_no_windup(void **state)
{
    (void)state;
    double pa, pb, fin;
    saturate_then(10.0, &pa, &pb, &fin);
    printf("      after saturation, 10 rad/s: peak %.3f (reset controller %.3f)\n", pa, pb);
    assert_true(pa <= 10.5);
    assert_true(pa <= pb + 0.05);
    assert_true(fabs(fin - 10.0) < 0.1);
}

static void test_wheel_ctl_step_long_saturation_then_reversal_no_windup(void **state)
{
    (void)state;
    double pa, pb, fin;
    saturate_then(-5.0, &pa, &pb, &fin);
    printf("      after saturation, -5 rad/s: peak %.3f (reset controller %.3f)\n", -pa, -pb);
    assert_true(pa <= 5.25);
    assert_true(pa <= pb + 0.025);
    assert_true(fabs(fin + 5.0) < 0.1);
}

/* Open-loop arithmetic against a double reference: V = kff w* + kp e (first
 * step, integral ki e dt), duty = V / V_bat in Q0.15, saturation at V_bat. */
static void test_wheel_ctl_step_voltage_and_duty_match_reference(void **state)
{
    (void)state;
    wheel_ctl_cfg_t c;
    wheel_ctl_t w;
    const double kps[] = {0.0, 0.5, 1.0, 3.0};
    const double kis[] = {0.0, 10.0, 100.0};
    const double tgts[] = {-20.0, -1.0, 0.0, 0.7, 5.0};
    const double spds[] = {-3.0, 0.0, 2.5};
    const uint32_t bats[] = {6000u, 12000u, 24000u, 60000u};
    for (int ia = 0; ia < 4; ia++)
        for (int ib = 0; ib < 3; ib++)
            for (int ic = 0; ic < 5; ic++)
                for (int id = 0; id < 3; id++)
                    for (int ie = 0; ie < 4; ie++) {
                        wheel_ctl_cfg_from_params(&c, (int32_t)lround(kps[ia] * 1000),
                                                  (int32_t)lround(kis[ib] * 1000), 0, &MOTOR);
                        wheel_ctl_init(&w);
                        double vb = bats[ie] / 1000.0;
                        double e = tgts[ic] - spds[id];
                        double v = c.kff_v_per_rad_s / Q16 * tgts[ic] + kps[ia] * e +
                                   kis[ib] * e * 0.001;
                        v = fmax(-vb, fmin(vb, v));
                        double duty = fmax(-32767, fmin(32767, v / vb * 32768.0));
                        int16_t d = wheel_ctl_step(&w, &c, (q16_t)lround(tgts[ic] * Q16),
                                                   (q16_t)lround(spds[id] * Q16), 0, bats[ie],
                                                   1000u);
                        if (fabs(w.voltage_v / Q16 - v) > 1e-4)
                            fail_msg("kp %g ki %g tgt %g spd %g bat %u: V %g want %g", kps[ia],
                                     kis[ib], tgts[ic], spds[id], bats[ie], w.voltage_v / Q16, v);
                        assert_true(fabs(d - duty) <= 1.0);
                    }
    /* full saturation: exactly +-32767 and +-V_bat */
    wheel_ctl_cfg_from_params(&c, 3000, 15000, 0, &MOTOR);
    wheel_ctl_init(&w);
    assert_int_equal(wheel_ctl_step(&w, &c, 100 << 16, 0, 0, 12000u, 1000u), 32767);
    assert_true(fabs(w.voltage_v / Q16 - 12.0) < 1e-4);
    assert_true(w.saturated);
    assert_int_equal(wheel_ctl_step(&w, &c, -(100 << 16), 0, 0, 12000u, 1000u), -32767);
}

/* A battery below 1 V gives duty 0; reset zeroes the integral. */
static void test_wheel_ctl_reset_and_dead_battery_zero_output(void **state)
{
    (void)state;
    wheel_ctl_cfg_t c;
    wheel_ctl_t w;
    wheel_ctl_cfg_from_params(&c, 3000, 15000, 4000, &MOTOR);
    wheel_ctl_init(&w);
    for (int k = 0; k < 100; k++)
        wheel_ctl_step(&w, &c, 1 << 16, 0, 0, 12000u, 1000u);
    assert_true(w.integral_q32 > 0);
    wheel_ctl_reset(&w);
    assert_true(w.integral_q32 == 0);
    assert_int_equal(w.voltage_v, 0);
    assert_int_equal(wheel_ctl_step(&w, &c, 10 << 16, 0, 0, 999u, 1000u), 0);
    assert_int_equal(w.voltage_v, 0);
    assert_true(w.integral_q32 == 0);
}

/* Garbage inputs at full scale: no UB (UBSan), |duty| <= 32767, |V| <= V_bat. */
static void test_wheel_ctl_step_extreme_inputs_bounded(void **state)
{
    (void)state;
    wheel_ctl_cfg_t c;
    wheel_ctl_t w;
    uint64_t x = 88172645463325252u;
    wheel_ctl_cfg_from_params(&c, 100000, 1000000, 30000, &MOTOR);
    wheel_ctl_init(&w);
    for (int k = 0; k < 200000; k++) {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        q16_t tgt = (q16_t)(uint32_t)x, spd = (q16_t)(uint32_t)(x >> 32);
        int32_t ima = (int32_t)(uint32_t)(x >> 16);
        uint32_t mv = (uint32_t)(x >> 24);
        uint32_t dt = (uint32_t)(x >> 40);
        if (k % 3 == 0)
            mv %= 70000u;
        int16_t d = wheel_ctl_step(&w, &c, tgt, spd, ima, mv, dt);
        assert_true(d != INT16_MIN); /* int16 range otherwise: |d| <= 32767 */
        double vb = (mv > 65535u ? 65535u : mv) / 1000.0;
        assert_true(fabs(w.voltage_v / Q16) <= vb + 1e-4);
    }
}

/* Every robot of robots/ with the factory configuration its file derives
 * (docs/robots.md §2: gains placing control_bandwidth, its current limit): a
 * step to 60 % of its top wheel speed rises within 1.3 times what its current
 * limit allows at best, overshoots at most 5 %, settles within 1 %, and the
 * current stays below the over-current trip (1.5 x the limit, safety.h): the
 * window holds the limit within a few percent where L/R is well below the
 * 1 ms step, less tightly where it is not (heavy.ini: L/R = 1 ms). */
static void test_wheel_ctl_step_every_robot_with_derived_gains(void **state)
{
    (void)state;
    static const char *const files[] = { "robots/default.ini", "robots/heavy.ini", "robots/small.ini" };
    const robot_fw_limits_t caps = { 1e9, 1e9, 1e9, 1e9 }; /* limits do not matter here */
    for (size_t k = 0; k < sizeof files / sizeof files[0]; k++) {
        use_robot(files[k]);
        robot_fw_t fw;
        robot_fw_derive(&rb, &caps, &fw);
        robot_figures_t f;
        robot_figures(&rb, fw.current_limit_a, &f);
        const double target = 0.6 * f.top_wheel_speed_rad_s;
        const double bound = robot_min_rise_s(&rb, fw.current_limit_a, target);
        j_scale = 1.0;
        step_result_t st = run_step((int32_t)lround(fw.speed_kp_v_per_rad_s * 1000.0),
                                    (int32_t)lround(fw.speed_ki_v_per_rad * 1000.0),
                                    SPEED_EST_DEFAULT_BANDWIDTH_RAD_S,
                                    (int32_t)lround(fw.current_limit_a * 1000.0), target);
        printf("      %s: 0->%.1f rad/s: rise %.1f ms (bound %.1f ms, x%.2f), overshoot %.2f %%, "
               "mean error %.3f %%, peak %.2f A (limit %.2f A)\n", files[k], target, st.rise_s * 1e3,
               bound * 1e3, st.rise_s / bound, st.overshoot * 100, st.mean_err * 100, st.imax,
               fw.current_limit_a);
        assert_true(st.rise_s <= 1.3 * bound);
        assert_true(st.overshoot <= 0.05);
        assert_true(st.mean_err <= 0.01);
        assert_true(st.imax < 1.5 * fw.current_limit_a);
    }
}

static int setup_default_robot(void **state)
{
    (void)state;
    use_robot(NULL);
    j_scale = 1.0;
    return 0;
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test_setup(test_wheel_ctl_step_default_gains_meets_spec_step_targets, setup_default_robot),
        cmocka_unit_test_setup(test_wheel_ctl_step_every_robot_with_derived_gains, setup_default_robot),
        cmocka_unit_test_setup(test_wheel_ctl_step_negative_step_symmetric, setup_default_robot),
        cmocka_unit_test_setup(test_wheel_ctl_step_inertia_mismatch_still_within_overshoot, setup_default_robot),
        cmocka_unit_test_setup(test_wheel_ctl_step_current_limit_off_and_lower, setup_default_robot),
        cmocka_unit_test_setup(test_wheel_ctl_step_feedforward_mismatch_integral_removes_error, setup_default_robot),
        cmocka_unit_test_setup(test_wheel_ctl_step_long_saturation_then_recovery_no_windup, setup_default_robot),
        cmocka_unit_test_setup(test_wheel_ctl_step_long_saturation_then_reversal_no_windup, setup_default_robot),
        cmocka_unit_test_setup(test_wheel_ctl_step_voltage_and_duty_match_reference, setup_default_robot),
        cmocka_unit_test_setup(test_wheel_ctl_reset_and_dead_battery_zero_output, setup_default_robot),
        cmocka_unit_test_setup(test_wheel_ctl_step_extreme_inputs_bounded, setup_default_robot),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
#endif
