/*
 * test_imperfections.c - the plant's imperfections (docs/imperfections.md),
 * each against its analytic expectation: the rough model with nothing on
 * against the ideal one, the friction dead band, Coulomb friction's steady
 * speed, slip above the traction limit only and the odometry drift it
 * explains, the backlash dead zone on reversal, a radius mismatch's curvature,
 * dead time, current-sense offset, and seeded determinism of the noise.
 */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <math.h>
#include <stdio.h>
#include <string.h>

#include "plant.h"
#include "robot.h"

#define L_ PLANT_SIDE_LEFT
#define R_ PLANT_SIDE_RIGHT
#define G_ 9.80665

static void assert_rel(double got, double want, double rel, const char *what)
{
    if (!(fabs(got - want) <= rel * fabs(want))) {
        print_error("%s: got %.9g, want %.9g (rel tol %g)\n", what, got, want, rel);
        fail();
    }
}

static void run(plant_t *p, double el, double er, double seconds)
{
    const int n = (int)lround(seconds / 1e-3);
    for (int i = 0; i < n; i++)
        plant_step(p, el, er, 1e-3);
}

/* Distance by odometry: wheel travel from the encoder counts at the nominal radius. */
static double odom_distance(const plant_t *p)
{
    const robot_t *r = &p->robot;
    const double per_count = 2.0 * M_PI * r->wheel_radius_m / (r->gear_ratio * (double)r->counts_per_motor_rev);
    return 0.5 * per_count * (double)(plant_encoder_count(p, L_) + plant_encoder_count(p, R_));
}

/* The rough model (§9) with its only "imperfection" the nominal track must
 * reproduce the validated ideal model: it is first-order, so within 0.2 %. */
static void test_rough_model_nothing_on_matches_ideal(void **state)
{
    (void)state;
    robot_t ideal, rough;
    robot_defaults(&ideal);
    rough = ideal;
    rough.imp.effective_track_m = ideal.wheel_separation_m;
    assert_true(robot_imp_dynamic(&rough));
    plant_t a, b;
    plant_init(&a, &ideal);
    plant_init(&b, &rough);
    assert_false(a.rough.on);
    assert_true(b.rough.on);
    for (int i = 0; i < 1500; i++) {
        const double el = i < 700 ? 6.0 : -3.0, er = i < 300 ? 8.0 : 2.0;
        plant_step(&a, el, er, 1e-3);
        plant_step(&b, el, er, 1e-3);
    }
    plant_state_t sa, sb;
    plant_get_state(&a, &sa);
    plant_get_state(&b, &sb);
    for (int k = 0; k < 2; k++) {
        assert_rel(sb.speed_rad_s[k], sa.speed_rad_s[k], 2e-3, "wheel speed");
        assert_rel(sb.angle_rad[k], sa.angle_rad[k], 2e-3, "wheel angle");
        assert_rel(sb.current_a[k], sa.current_a[k], 1e-2, "current");
    }
    assert_true(fabs(sb.x_m - sa.x_m) < 2e-3 && fabs(sb.y_m - sa.y_m) < 2e-3);
    assert_true(fabs(sb.theta_rad - sa.theta_rad) < 5e-3);
}

/* §2: a stalled motor breaks away when K_t E / R exceeds T_S, so the dead band
 * is |E| < R T_S / K_t, whatever the gear and the load. */
static void test_friction_dead_band_starts_at_r_ts_over_kt(void **state)
{
    (void)state;
    robot_t r;
    robot_defaults(&r);
    r.imp.coulomb_friction_nm = 0.006;
    r.imp.static_friction_nm = 0.010;
    const double e_start = r.resistance_ohm * r.imp.static_friction_nm / r.torque_constant_nm_per_a;
    plant_t p;
    plant_state_t s;
    plant_init(&p, &r);
    run(&p, 0.98 * e_start, 0.0, 1.0);
    plant_get_state(&p, &s);
    assert_true(fabs(s.angle_rad[L_]) < 1e-9 && fabs(s.angle_rad[R_]) < 1e-9);
    plant_init(&p, &r);
    run(&p, 1.02 * e_start, 0.0, 1.0);
    plant_get_state(&p, &s);
    assert_true(s.angle_rad[L_] > 0.05); /* it turns */
}

/* §2: straight at equal voltages, Coulomb friction lowers the steady speed to
 * w = (K_tau E / R - eta N T_C) / (K_tau K_e / R + B_v). */
static void test_coulomb_friction_lowers_steady_speed_as_predicted(void **state)
{
    (void)state;
    robot_t r;
    robot_defaults(&r);
    r.imp.coulomb_friction_nm = 0.008;
    plant_t p;
    plant_init(&p, &r);
    const double e = 6.0, n = r.gear_ratio, eta = r.gear_efficiency;
    const double kt = eta * n * r.torque_constant_nm_per_a, ke = n * r.back_emf_v_s_per_rad;
    const double bv = eta * n * n * r.viscous_friction_nm_s_per_rad;
    const double want = (kt * e / r.resistance_ohm - eta * n * r.imp.coulomb_friction_nm) /
                        (kt * ke / r.resistance_ohm + bv);
    run(&p, e, e, 3.0);
    plant_state_t s;
    plant_get_state(&p, &s);
    assert_rel(s.speed_rad_s[L_], want, 1e-3, "left steady speed");
    assert_rel(s.speed_rad_s[R_], want, 1e-3, "right steady speed");
}

/* §4 helper: per-wheel traction limit mu N and the rolling traction demand of
 * a straight start at voltage e (current e/R once L/R has passed):
 * F = K_tau i m / (r m_eff) per wheel (docs/model.md-style rolling balance). */
static void slip_robot(robot_t *r)
{
    robot_defaults(r);
    r->imp.mu = 0.1;
    r->imp.caster_offset_m = 0.12;
}

static double traction_limit_n(const robot_t *r)
{
    return r->imp.mu * 0.5 * r->mass_kg * G_ * (1.0 - r->com_offset_m / r->imp.caster_offset_m);
}

static double rolling_demand_n(const robot_t *r, double e)
{
    const double n = r->gear_ratio, eta = r->gear_efficiency, rad = r->wheel_radius_m;
    const double jw = r->wheel_inertia_kg_m2 + eta * n * n * r->rotor_inertia_kg_m2;
    const double m_eff = r->mass_kg + 2.0 * jw / (rad * rad);
    return eta * n * r->torque_constant_nm_per_a * (e / r->resistance_ohm) * r->mass_kg / (rad * m_eff);
}

/* Below the limit the tyre stays in its micro-slip band (|slip| < slip speed,
 * force below mu N) and odometry agrees with the truth. */
static void test_slip_below_traction_limit_stays_in_microslip(void **state)
{
    (void)state;
    robot_t r;
    slip_robot(&r);
    const double lim = traction_limit_n(&r);
    double e = 0.7 * lim / rolling_demand_n(&r, 1.0);
    assert_true(rolling_demand_n(&r, e) < 0.75 * lim);
    plant_t p;
    plant_init(&p, &r);
    double worst = 0.0;
    for (int i = 0; i < 2000; i++) {
        plant_step(&p, e, e, 1e-3);
        plant_state_t s;
        plant_get_state(&p, &s);
        const double slip = r.wheel_radius_m * s.speed_rad_s[L_] - s.v_m_s;
        if (fabs(slip) > worst)
            worst = fabs(slip);
    }
    assert_true(worst < r.imp.slip_speed_m_s);
    plant_state_t s;
    plant_get_state(&p, &s);
    assert_true(fabs(odom_distance(&p) - s.x_m) < 2e-3);
}

/* Above the limit: the wheels spin up, traction saturates at mu N so the body
 * accelerates at exactly 2 mu N / m, and odometry over-reads by the slip's
 * integral, int (r phi' - v) dt. */
static void test_slip_hard_start_saturates_traction_and_odometry_drifts_by_slip(void **state)
{
    (void)state;
    robot_t r;
    slip_robot(&r);
    const double lim = traction_limit_n(&r);
    const double e = 12.0;
    assert_true(rolling_demand_n(&r, e) > 3.0 * lim);
    plant_t p;
    plant_init(&p, &r);
    double slip_int = 0.0, v_prev = 0.0, max_slip = 0.0;
    for (int i = 0; i < 400; i++) {
        plant_step(&p, e, e, 1e-3);
        plant_state_t s;
        plant_get_state(&p, &s);
        const double slip = r.wheel_radius_m * 0.5 * (s.speed_rad_s[L_] + s.speed_rad_s[R_]) - s.v_m_s;
        slip_int += slip * 1e-3;
        if (slip > max_slip)
            max_slip = slip;
        if (i >= 50 && i < 400) /* sliding: a = 2 mu N / m (+ no yaw, so no gyro term) */
            assert_rel((s.v_m_s - v_prev) / 1e-3, 2.0 * lim / r.mass_kg, 1e-3, "sliding acceleration");
        v_prev = s.v_m_s;
    }
    assert_true(max_slip > 50.0 * r.imp.slip_speed_m_s);
    plant_state_t s;
    plant_get_state(&p, &s);
    const double drift = odom_distance(&p) - s.x_m;
    assert_true(drift > 0.05);
    /* within the encoder's resolution (2 x half a count) and the rectangle rule */
    assert_true(fabs(drift - slip_int) < 2e-3 * drift + 2.0 * M_PI * r.wheel_radius_m / 1920.0);
}

/* §3: from the centre of the play the motor turns alone (the wheel does not
 * move) until the gap reaches beta/2; on reversal the motor crosses the whole
 * play, so motor angle - wheel angle changes by beta (+ the contact
 * deflections, small at this stiffness). */
static void test_backlash_dead_zone_on_reversal(void **state)
{
    (void)state;
    robot_t r;
    robot_defaults(&r);
    r.imp.backlash_rad = 0.05;
    r.imp.gear_stiffness_nm_per_rad = 2000.0;
    plant_t p;
    plant_init(&p, &r);
    assert_true(p.rough.on && p.rough.backlash);
    bool engaged = false;
    for (int i = 0; i < 600; i++) {
        plant_step(&p, 3.0, 3.0, 1e-3);
        plant_state_t s;
        plant_get_state(&p, &s);
        if (!engaged && p.rough.gap_rad[L_] < 0.5 * r.imp.backlash_rad)
            assert_true(s.angle_rad[L_] == 0.0);
        if (p.rough.gap_rad[L_] > 0.5 * r.imp.backlash_rad)
            engaged = true;
    }
    assert_true(engaged);
    const double gap_fwd = p.rough.gap_rad[L_];
    const int64_t c0 = plant_encoder_count(&p, L_);
    assert_true(c0 > 0);
    run(&p, -3.0, -3.0, 0.3);
    const double gap_rev = p.rough.gap_rad[L_];
    const double play = gap_fwd - gap_rev;
    assert_rel(play, r.imp.backlash_rad, 0.05, "play crossed on reversal");
    assert_true(gap_rev < -0.5 * r.imp.backlash_rad);
}

/* §1: equal voltages on a robot with r_l != r_r: equal wheel speeds (equal
 * motors and, with the CoM on the axle, no load in steady turning: with d != 0
 * the yaw balance b (F_r - F_l) = m d omega v loads them unequally) give
 * curvature kappa = omega / v = (r_r - r_l) / (b (r_r + r_l)). */
static void test_radius_mismatch_curvature_open_loop(void **state)
{
    (void)state;
    robot_t r;
    robot_defaults(&r);
    r.com_offset_m = 0.0;
    r.imp.wheel_radius_m[L_] = 0.0495;
    r.imp.wheel_radius_m[R_] = 0.0505;
    plant_t p;
    plant_init(&p, &r);
    run(&p, 6.0, 6.0, 3.0);
    plant_state_t s;
    plant_get_state(&p, &s);
    const double b = 0.5 * r.wheel_separation_m;
    const double want = (0.0505 - 0.0495) / (b * (0.0505 + 0.0495));
    assert_rel(s.omega_rad_s / s.v_m_s, want, 5e-3, "curvature");
    /* and the effective track: the same wheel speeds turn it by b_nominal / b_eff */
    r.imp.effective_track_m = 0.21;
    plant_init(&p, &r);
    run(&p, 6.0, 6.0, 3.0);
    plant_get_state(&p, &s);
    assert_rel(s.omega_rad_s / s.v_m_s, want * r.wheel_separation_m / 0.21, 5e-3, "curvature, wide track");
}

/* §7: dead time costs V_bat t_d f_pwm of every command: the steady speed at E
 * equals the ideal one at E - V_bat t_d f. */
static void test_dead_time_lowers_effective_voltage(void **state)
{
    (void)state;
    robot_t ideal, r;
    robot_defaults(&ideal);
    r = ideal;
    r.imp.dead_time_s = 1e-6;
    r.imp.pwm_frequency_hz = 20000.0;
    const double loss = r.battery_voltage_v * 1e-6 * 20000.0;
    plant_t a, b;
    plant_init(&a, &ideal);
    plant_init(&b, &r);
    run(&a, 6.0 - loss, 6.0 - loss, 1.0);
    run(&b, 6.0, 6.0, 1.0);
    plant_state_t sa, sb;
    plant_get_state(&a, &sa);
    plant_get_state(&b, &sb);
    assert_true(sa.speed_rad_s[L_] == sb.speed_rad_s[L_]);
    plant_init(&b, &r);
    run(&b, 0.5 * loss, -0.5 * loss, 0.5);
    plant_get_state(&b, &sb);
    assert_true(sb.speed_rad_s[L_] == 0.0 && sb.speed_rad_s[R_] == 0.0);
}

/* §6: the offset adds to the true current; with no noise nothing else changes. */
static void test_current_sense_offset_adds(void **state)
{
    (void)state;
    robot_t r;
    robot_defaults(&r);
    r.imp.current_offset_a[L_] = 0.05;
    r.imp.current_offset_a[R_] = -0.02;
    plant_t p;
    plant_init(&p, &r);
    run(&p, 3.0, 3.0, 0.2);
    plant_state_t s;
    plant_get_state(&p, &s);
    assert_true(plant_current_a(&p, L_) == s.current_a[L_] + 0.05);
    assert_true(plant_current_a(&p, R_) == s.current_a[R_] - 0.02);
}

/* §8: the same seed gives the same sensor readings, bit for bit; another
 * seed different ones; the noise has the stated spread. */
static void noisy_run(uint64_t seed, int64_t enc[200], double cur[200])
{
    robot_t r;
    robot_defaults(&r);
    r.imp.seed = seed;
    r.imp.encoder_noise_counts = 0.5;
    r.imp.encoder_miss_probability = 0.01;
    r.imp.current_noise_a = 0.02;
    plant_t p;
    plant_init(&p, &r);
    for (int i = 0; i < 200; i++) {
        plant_step(&p, 4.0, 4.0, 1e-3);
        enc[i] = plant_encoder_count(&p, L_);
        cur[i] = plant_current_a(&p, L_);
    }
}

static void test_noise_same_seed_same_readings_other_seed_differs(void **state)
{
    (void)state;
    int64_t e1[200], e2[200], e3[200];
    double c1[200], c2[200], c3[200];
    noisy_run(42, e1, c1);
    noisy_run(42, e2, c2);
    noisy_run(43, e3, c3);
    assert_memory_equal(e1, e2, sizeof e1);
    assert_memory_equal(c1, c2, sizeof c1);
    assert_true(memcmp(e1, e3, sizeof e1) != 0);
    assert_true(memcmp(c1, c3, sizeof c1) != 0);
    /* missed counts: the noisy count falls behind the true one by about p x edges */
    robot_t r;
    robot_defaults(&r);
    plant_t ideal;
    plant_init(&ideal, &r);
    run(&ideal, 4.0, 4.0, 0.2);
    const double edges = (double)plant_encoder_count(&ideal, L_);
    const double lost = edges - (double)e1[199];
    assert_true(lost > 0.5 * 0.01 * edges && lost < 1.5 * 0.01 * edges + 3.0);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_rough_model_nothing_on_matches_ideal),
        cmocka_unit_test(test_friction_dead_band_starts_at_r_ts_over_kt),
        cmocka_unit_test(test_coulomb_friction_lowers_steady_speed_as_predicted),
        cmocka_unit_test(test_slip_below_traction_limit_stays_in_microslip),
        cmocka_unit_test(test_slip_hard_start_saturates_traction_and_odometry_drifts_by_slip),
        cmocka_unit_test(test_backlash_dead_zone_on_reversal),
        cmocka_unit_test(test_radius_mismatch_curvature_open_loop),
        cmocka_unit_test(test_dead_time_lowers_effective_voltage),
        cmocka_unit_test(test_current_sense_offset_adds),
        cmocka_unit_test(test_noise_same_seed_same_readings_other_seed_differs),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
