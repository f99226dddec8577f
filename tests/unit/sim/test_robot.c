/*
 * test_robot.c - default robot and the robot-file loader: every error path,
 * with its message.
 */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <errno.h>
#include <math.h>
#include <unistd.h>

#include "factory.h"
#include "robot.h"

static void assert_near(double got, double want, double tol)
{
    if (!(fabs(got - want) <= tol))
        fail_msg("got %.9g, want %.9g (tolerance %.3g)", got, want, tol);
}

typedef struct {
    char dir[64];
    char path[128];
} tmp_t;

static int setup(void **state)
{
    tmp_t *t = calloc(1, sizeof *t);
    if (t == NULL)
        return -1;
    strcpy(t->dir, "/tmp/test_robot.XXXXXX");
    if (mkdtemp(t->dir) == NULL)
        return -1;
    snprintf(t->path, sizeof t->path, "%s/x.ini", t->dir);
    *state = t;
    return 0;
}

static int teardown(void **state)
{
    tmp_t *t = *state;
    unlink(t->path);
    rmdir(t->dir);
    free(t);
    return 0;
}

static void write_file(const tmp_t *t, const char *text)
{
    FILE *f = fopen(t->path, "w");
    assert_non_null(f);
    fputs(text, f);
    fclose(f);
}

/* Field by field (memcmp would compare padding). */
static void assert_robot_equal(const robot_t *a, const robot_t *b)
{
    assert_true(a->mass_kg == b->mass_kg);
    assert_true(a->yaw_inertia_kg_m2 == b->yaw_inertia_kg_m2);
    assert_true(a->com_offset_m == b->com_offset_m);
    assert_true(a->wheel_separation_m == b->wheel_separation_m);
    assert_true(a->wheel_radius_m == b->wheel_radius_m);
    assert_true(a->wheel_inertia_kg_m2 == b->wheel_inertia_kg_m2);
    assert_true(a->resistance_ohm == b->resistance_ohm);
    assert_true(a->inductance_h == b->inductance_h);
    assert_true(a->torque_constant_nm_per_a == b->torque_constant_nm_per_a);
    assert_true(a->back_emf_v_s_per_rad == b->back_emf_v_s_per_rad);
    assert_true(a->rotor_inertia_kg_m2 == b->rotor_inertia_kg_m2);
    assert_true(a->viscous_friction_nm_s_per_rad == b->viscous_friction_nm_s_per_rad);
    assert_true(a->gear_ratio == b->gear_ratio);
    assert_true(a->gear_efficiency == b->gear_efficiency);
    assert_int_equal(a->counts_per_motor_rev, b->counts_per_motor_rev);
    assert_true(a->battery_voltage_v == b->battery_voltage_v);
}

/* Load text; expect failure with message "PATH:<suffix>" and *r unchanged. */
static void expect_error(const tmp_t *t, const char *text, const char *suffix)
{
    write_file(t, text);
    robot_t r, before;
    robot_defaults(&r);
    before = r;
    char err[256], want[384];
    assert_false(robot_load(&r, t->path, err, sizeof err));
    snprintf(want, sizeof want, "%s:%s", t->path, suffix);
    assert_string_equal(err, want);
    assert_robot_equal(&r, &before);
}

static void test_robot_defaults_have_the_documented_figures(void **state)
{
    (void)state;
    /* The built-in robot is robots/default.ini; its figures are docs/model.md §6's. */
    robot_t r;
    robot_defaults(&r);
    char err[256];
    assert_true(robot_validate(&r, err, sizeof err));
    robot_figures_t f;
    robot_figures(&r, 4.0, &f);
    assert_near(f.top_speed_m_s, 1.728, 5e-4);
    assert_near(f.tau_v_s, 0.1797, 5e-4);
    assert_near(f.stall_current_a, 5.5, 1e-3);
    assert_true(isnan(r.fw.undervoltage_trip_v) && isnan(r.fw.control_bandwidth_hz));
}

static void test_robot_load_default_ini_equals_defaults(void **state)
{
    (void)state;
    robot_t want, got;
    robot_defaults(&want);
    memset(&got, 0, sizeof got);
    robot_defaults(&got);
    got.mass_kg = 99.0; /* every key must be in the file to restore this */
    got.counts_per_motor_rev = 7;
    got.battery_voltage_v = 1.0;
    char err[256];
    assert_true(robot_load(&got, "robots/default.ini", err, sizeof err));
    assert_robot_equal(&got, &want);
}

static void test_robot_load_partial_file_overrides_given_keys_only(void **state)
{
    tmp_t *t = *state;
    write_file(t, "; comment\n# another\n\n[motor]\ninductance_h = 0\n  gear_efficiency=1\n"
                  "[body]\nmass_kg = 5.5 ; inline comment\ncom_offset_m = -0.01\n"
                  "[encoder]\ncounts_per_motor_rev = 48\n");
    robot_t r, d;
    robot_defaults(&r);
    robot_defaults(&d);
    char err[256];
    assert_true(robot_load(&r, t->path, err, sizeof err));
    assert_true(r.inductance_h == 0.0);
    assert_true(r.gear_efficiency == 1.0);
    assert_true(r.mass_kg == 5.5);
    assert_true(r.com_offset_m == -0.01);
    assert_int_equal(r.counts_per_motor_rev, 48);
    assert_true(r.resistance_ohm == d.resistance_ohm);
    assert_true(r.yaw_inertia_kg_m2 == d.yaw_inertia_kg_m2);
}

/* Issue 23 defect 15: a binary file is no robot (it was read as the default
 * robot: inih stops a line at its NUL), and a directory says so. */
static void test_robot_load_binary_file_rejected(void **state)
{
    tmp_t *t = *state;
    FILE *f = fopen(t->path, "wb");
    assert_non_null(f);
    const char bytes[] = { 0, 0, 0, '\n', 0x7F, 'E', 'L', 'F', '\n' };
    fwrite(bytes, 1, sizeof bytes, f);
    fclose(f);
    robot_t r;
    robot_defaults(&r);
    char err[256], want[384];
    assert_false(robot_load(&r, t->path, err, sizeof err));
    snprintf(want, sizeof want, "%s:1: not a text file (a control byte such as NUL): not a robot file", t->path);
    assert_string_equal(err, want);
}

static void test_robot_load_directory_rejected(void **state)
{
    tmp_t *t = *state;
    robot_t r;
    robot_defaults(&r);
    char err[256], want[384];
    assert_false(robot_load(&r, t->dir, err, sizeof err));
    snprintf(want, sizeof want, "%s: cannot read: %s", t->dir, strerror(EISDIR));
    assert_string_equal(err, want);
}

static void test_robot_load_missing_file_fails(void **state)
{
    tmp_t *t = *state;
    robot_t r;
    robot_defaults(&r);
    char err[256], want[256];
    assert_false(robot_load(&r, t->path, err, sizeof err));
    snprintf(want, sizeof want, "%s: cannot open: No such file or directory", t->path);
    assert_string_equal(err, want);
}

static void test_robot_load_nonpositive_resistance_names_file_line_key(void **state)
{
    expect_error(*state, "[body]\nmass_kg = 4\n\n; the motor\n[motor]\ngear_ratio = 30\nresistance_ohm = 0\n",
                 "7: [motor] resistance_ohm: must be > 0");
}

static void test_robot_load_bad_values_each_rejected(void **state)
{
    tmp_t *t = *state;
    expect_error(t, "[body]\nmass_kg = -4\n", "2: [body] mass_kg: must be > 0");
    expect_error(t, "[body]\nyaw_inertia_kg_m2 = 0\n", "2: [body] yaw_inertia_kg_m2: must be > 0");
    expect_error(t, "[body]\nwheel_separation_m = 0\n", "2: [body] wheel_separation_m: must be > 0");
    expect_error(t, "[wheel]\nradius_m = 0\n", "2: [wheel] radius_m: must be > 0");
    expect_error(t, "[wheel]\ninertia_kg_m2 = -1e-6\n", "2: [wheel] inertia_kg_m2: must be >= 0");
    expect_error(t, "[motor]\ninductance_h = -0.001\n", "2: [motor] inductance_h: must be >= 0");
    expect_error(t, "[motor]\ntorque_constant_nm_per_a = 0\n", "2: [motor] torque_constant_nm_per_a: must be > 0");
    expect_error(t, "[motor]\nback_emf_v_s_per_rad = -1\n", "2: [motor] back_emf_v_s_per_rad: must be > 0");
    expect_error(t, "[motor]\nrotor_inertia_kg_m2 = -1\n", "2: [motor] rotor_inertia_kg_m2: must be >= 0");
    expect_error(t, "[motor]\nviscous_friction_nm_s_per_rad = -1\n",
                 "2: [motor] viscous_friction_nm_s_per_rad: must be >= 0");
    expect_error(t, "[motor]\ngear_ratio = 0\n", "2: [motor] gear_ratio: must be > 0");
    expect_error(t, "[motor]\ngear_efficiency = 0\n", "2: [motor] gear_efficiency: must be in (0, 1]");
    expect_error(t, "[motor]\ngear_efficiency = 1.01\n", "2: [motor] gear_efficiency: must be in (0, 1]");
    expect_error(t, "[encoder]\ncounts_per_motor_rev = 0\n", "2: [encoder] counts_per_motor_rev: must be an integer >= 1");
    expect_error(t, "[encoder]\ncounts_per_motor_rev = 64.5\n", "2: [encoder] counts_per_motor_rev: must be an integer");
    expect_error(t, "[battery]\nvoltage_v = 0\n", "2: [battery] voltage_v: must be > 0");
    expect_error(t, "[body]\nmass_kg = nan\n", "2: [body] mass_kg: not a finite number");
    expect_error(t, "[body]\nmass_kg = inf\n", "2: [body] mass_kg: not a finite number");
    expect_error(t, "[body]\nmass_kg = 1e999\n", "2: [body] mass_kg: not a number: '1e999'");
    /* docs/robots.md §3: the centre of mass within +-wheel_separation_m of the axle */
    expect_error(t, "[body]\ncom_offset_m = 1e30\n",
                 "2: [body] com_offset_m: must be within +-wheel_separation_m of the axle");
    expect_error(t, "[body]\nwheel_separation_m = 0.1\ncom_offset_m = -0.11\n",
                 "3: [body] com_offset_m: must be within +-wheel_separation_m of the axle");
}

static void test_robot_load_non_number_rejected(void **state)
{
    tmp_t *t = *state;
    expect_error(t, "[motor]\n\nresistance_ohm = abc\n", "3: [motor] resistance_ohm: not a number: 'abc'");
    expect_error(t, "[motor]\nresistance_ohm = 2.0x\n", "2: [motor] resistance_ohm: not a number: '2.0x'");
    expect_error(t, "[motor]\nresistance_ohm =\n", "2: [motor] resistance_ohm: not a number: ''");
}

static void test_robot_load_unknown_section_or_key_rejected(void **state)
{
    tmp_t *t = *state;
    expect_error(t, "[body]\nmass_kg = 4\n[chassis]\nmass_kg = 4\n", "3: [chassis]: unknown section");
    expect_error(t, "[body]\nmass_kg = 4\n[chassis]\n", "3: [chassis]: unknown section");
    expect_error(t, "[motor]\nmass_kg = 4\n", "2: [motor] mass_kg: unknown key");
    expect_error(t, "[body]\nmass = 4\n", "2: [body] mass: unknown key");
    expect_error(t, "mass_kg = 4\n", "1: key outside any section");
}

static void test_robot_load_syntax_errors_rejected(void **state)
{
    tmp_t *t = *state;
    expect_error(t, "[body]\nmass_kg 4\n", "2: syntax error (expected [section] or key = value)");
    expect_error(t, "[body\nmass_kg = 4\n", "1: syntax error (expected [section] or key = value)");
    expect_error(t, "[body]\nmass_kg = 4\nmass_kg = 5\n", "3: [body] mass_kg: duplicate key");
    char longline[400];
    memset(longline, ' ', sizeof longline);
    memcpy(longline, "[body]\nmass_kg = 4", 18);
    longline[sizeof longline - 2] = '\n';
    longline[sizeof longline - 1] = '\0';
    /* the blanks after the value make line 2 longer than inih's 200 bytes */
    expect_error(t, longline, "2: line too long");
}

static void test_robot_load_imperfections_section_parsed(void **state)
{
    tmp_t *t = *state;
    write_file(t, "[imperfections]\nseed = 18446744073709551615\nwheel_radius_left_m = 0.0499\n"
                  "mu = 0.5\ncaster_offset_m = 0.1\nbacklash_rad = 0.01\nresistance_scale_right = 1.1\n");
    robot_t r, d;
    robot_defaults(&r);
    robot_defaults(&d);
    assert_false(robot_imp_dynamic(&d));
    char err[256];
    assert_true(robot_load(&r, t->path, err, sizeof err));
    assert_true(r.imp.seed == UINT64_MAX);
    assert_true(r.imp.wheel_radius_m[0] == 0.0499 && r.imp.wheel_radius_m[1] == 0.0);
    assert_true(r.imp.mu == 0.5 && r.imp.caster_offset_m == 0.1 && r.imp.backlash_rad == 0.01);
    assert_true(r.imp.resistance_scale[1] == 1.1 && r.imp.resistance_scale[0] == 1.0);
    assert_true(robot_imp_dynamic(&r));
    assert_true(robot_validate(&r, err, sizeof err));
    robot_defaults(&r);
    assert_true(robot_load(&r, "robots/realistic.ini", err, sizeof err));
    assert_true(robot_imp_dynamic(&r));
}

static void test_robot_load_bad_imperfections_name_file_line_key(void **state)
{
    tmp_t *t = *state;
    expect_error(t, "[imperfections]\nmu = 0\n", "2: [imperfections] mu: must be > 0");
    expect_error(t, "[imperfections]\nmu = -0.5\n", "2: [imperfections] mu: must be > 0");
    expect_error(t, "[imperfections]\nbacklash_rad = -0.01\n", "2: [imperfections] backlash_rad: must be >= 0");
    expect_error(t, "[imperfections]\nseed = abc\n", "2: [imperfections] seed: not an integer seed: 'abc'");
    expect_error(t, "[imperfections]\nseed = -1\n", "2: [imperfections] seed: not an integer seed: '-1'");
    expect_error(t, "[imperfections]\nseed = 1.5\n", "2: [imperfections] seed: not an integer seed: '1.5'");
    expect_error(t, "[imperfections]\nseed = 18446744073709551616\n",
                 "2: [imperfections] seed: not an integer seed: '18446744073709551616'");
    expect_error(t, "[imperfections]\nwheel_radius_right_m = 0\n",
                 "2: [imperfections] wheel_radius_right_m: must be > 0");
    expect_error(t, "[imperfections]\neffective_track_m = -0.2\n", "2: [imperfections] effective_track_m: must be > 0");
    expect_error(t, "[imperfections]\nmotor_constant_scale_left = 0\n",
                 "2: [imperfections] motor_constant_scale_left: must be > 0");
    expect_error(t, "[imperfections]\nencoder_miss_probability = 1\n",
                 "2: [imperfections] encoder_miss_probability: must be in [0, 1)");
    expect_error(t, "[imperfections]\ncurrent_noise_a = -1\n", "2: [imperfections] current_noise_a: must be >= 0");
    expect_error(t, "[imperfections]\nslip_speed_m_s = 0\n", "2: [imperfections] slip_speed_m_s: must be > 0");
    /* across keys: the line of the key blamed */
    expect_error(t, "[imperfections]\ncoulomb_friction_nm = 0.002\n\nstatic_friction_nm = 0.001\n",
                 "4: [imperfections] static_friction_nm: must be >= coulomb_friction_nm");
    expect_error(t, "[imperfections]\nmu = 0.5\n",
                 "2: [imperfections] mu: needs caster_offset_m (the normal load comes from the CoM and caster positions)");
    expect_error(t, "[imperfections]\nmu = 0.5\ncaster_offset_m = -0.1\n",
                 "3: [imperfections] caster_offset_m: the CoM must lie between the axle and the caster "
                 "(0 <= d / caster_offset_m < 1)");
    expect_error(t, "[imperfections]\ndead_time_s = 5e-5\n",
                 "2: [imperfections] dead_time_s: must be shorter than the PWM period");
    expect_error(t, "[imperfections]\nfriction = 1\n", "2: [imperfections] friction: unknown key");
}

/* robot_fw_derive with the DBC's defaults for the limits a robot file may leave out */
static robot_fw_t fw_derive(const robot_t *r)
{
    const robot_fw_limits_t defaults = factory_fw_limit_defaults();
    robot_fw_t fw;
    robot_fw_derive(r, &defaults, &fw);
    return fw;
}

static void test_robot_fw_derive_default_robot_follows_the_rules(void **state)
{
    (void)state;
    robot_t r;
    robot_defaults(&r);
    const robot_fw_t fw = fw_derive(&r);
    const robot_fw_limits_t dbc = factory_fw_limit_defaults();
    robot_figures_t f;
    robot_figures(&r, fw.current_limit_a, &f);
    assert_true(fw.encoder_cpr == 1920.0); /* 64 x 30 */
    assert_true(fw.current_limit_a == 4.0); /* given in the file */
    assert_near(fw.undervoltage_trip_v, 0.75 * r.battery_voltage_v, 1e-12);
    assert_near(fw.control_bandwidth_hz, 7.0, 1e-12);
    const double w_c = 2.0 * M_PI * 7.0;
    assert_near(fw.speed_ki_v_per_rad, w_c * f.volts_per_wheel_rad_s, 1e-9);
    assert_near(fw.speed_kp_v_per_rad_s, fw.speed_ki_v_per_rad * f.tau_v_s, 1e-9);
    /* the default robot's limits are the firmware defaults: its motors allow more */
    assert_true(fw.max_linear_speed_m_s == dbc.max_linear_speed_m_s);
    assert_true(fw.max_angular_speed_rad_s == dbc.max_angular_speed_rad_s);
    assert_true(fw.max_linear_accel_m_s2 == dbc.max_linear_accel_m_s2);
    assert_true(fw.max_angular_accel_rad_s2 == dbc.max_angular_accel_rad_s2);
}

static void test_robot_fw_derive_caps_limits_and_takes_keys(void **state)
{
    tmp_t *t = *state;
    /* a slow motor: 6 V battery halves the top speed to 0.864 m/s */
    write_file(t, "[battery]\nvoltage_v = 6\n[firmware]\nundervoltage_trip_v = 5\n"
                  "speed_kp_v_per_rad_s = 1.5\nspeed_ki_v_per_rad = 7\n");
    robot_t r;
    robot_defaults(&r);
    char err[256];
    assert_true(robot_load(&r, t->path, err, sizeof err));
    const robot_fw_t fw = fw_derive(&r);
    robot_figures_t f;
    robot_figures(&r, fw.current_limit_a, &f);
    assert_near(fw.max_linear_speed_m_s, 0.9 * f.top_speed_m_s, 1e-12);
    assert_true(fw.undervoltage_trip_v == 5.0);
    assert_true(fw.speed_kp_v_per_rad_s == 1.5 && fw.speed_ki_v_per_rad == 7.0);
    /* [firmware] keys are not inherited: the 70 % rule on this robot's 2.75 A stall */
    assert_near(fw.current_limit_a, 0.7 * f.stall_current_a, 1e-12);
}

static void test_robot_load_impossible_firmware_values_name_file_line_key(void **state)
{
    tmp_t *t = *state;
    expect_error(t, "[body]\nmass_kg = 4\n[firmware]\ncurrent_limit_a = 6\n",
                 "4: [firmware] current_limit_a: 6 A is above the stall current ([battery] voltage_v / "
                 "[motor] resistance_ohm = 5.50005 A)");
    expect_error(t, "[firmware]\nundervoltage_trip_v = 11.8\n",
                 "2: [firmware] undervoltage_trip_v: 11.8 V is not below [battery] voltage_v (12 V) by "
                 "the 0.5 V the fault needs to clear");
    expect_error(t, "[encoder]\ncounts_per_motor_rev = 40000\n",
                 "2: [encoder] counts_per_motor_rev: x [motor] gear_ratio = 1.2e+06 counts per wheel "
                 "revolution, outside the firmware's encoder_cpr range 16..1000000");
    expect_error(t, "[firmware]\nspeed_ki_v_per_rad = 7\n",
                 "2: [firmware] speed_ki_v_per_rad: give speed_kp_v_per_rad_s and speed_ki_v_per_rad "
                 "together, or neither");
    expect_error(t, "[firmware]\ncontrol_bandwidth_hz = 0\n", "2: [firmware] control_bandwidth_hz: must be > 0");
    /* the check is across sections: the key given later is named */
    write_file(t, "[battery]\nvoltage_v = 4\n[firmware]\ncurrent_limit_a = 4\n");
    robot_t r;
    robot_defaults(&r);
    char err[256], want[384];
    assert_false(robot_load(&r, t->path, err, sizeof err));
    snprintf(want, sizeof want, "%s:4: [firmware] current_limit_a: 4 A is above "
             "the stall current ([battery] voltage_v / [motor] resistance_ohm = 1.83335 A)", t->path);
    assert_string_equal(err, want);
}

static void test_robot_shipped_robots_load_and_configure(void **state)
{
    (void)state;
    static const char *const files[] = { "robots/default.ini", "robots/heavy.ini", "robots/small.ini",
                                           "robots/realistic.ini" };
    for (size_t i = 0; i < sizeof files / sizeof files[0]; i++) {
        robot_t r;
        robot_defaults(&r);
        char err[256];
        if (!robot_load(&r, files[i], err, sizeof err))
            fail_msg("%s", err);
        const robot_fw_t fw = fw_derive(&r);
        robot_figures_t f;
        robot_figures(&r, fw.current_limit_a, &f);
        assert_true(fw.current_limit_a <= f.stall_current_a);
        assert_true(fw.max_linear_speed_m_s <= f.top_speed_m_s);
        assert_true(fw.speed_kp_v_per_rad_s > 0.0 && fw.speed_ki_v_per_rad > 0.0);
    }
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_robot_defaults_have_the_documented_figures),
        cmocka_unit_test(test_robot_fw_derive_default_robot_follows_the_rules),
        cmocka_unit_test_setup_teardown(test_robot_fw_derive_caps_limits_and_takes_keys, setup, teardown),
        cmocka_unit_test_setup_teardown(test_robot_load_impossible_firmware_values_name_file_line_key, setup, teardown),
        cmocka_unit_test(test_robot_shipped_robots_load_and_configure),
        cmocka_unit_test(test_robot_load_default_ini_equals_defaults),
        cmocka_unit_test_setup_teardown(test_robot_load_partial_file_overrides_given_keys_only, setup, teardown),
        cmocka_unit_test_setup_teardown(test_robot_load_missing_file_fails, setup, teardown),
        cmocka_unit_test_setup_teardown(test_robot_load_binary_file_rejected, setup, teardown),
        cmocka_unit_test_setup_teardown(test_robot_load_directory_rejected, setup, teardown),
        cmocka_unit_test_setup_teardown(test_robot_load_nonpositive_resistance_names_file_line_key, setup, teardown),
        cmocka_unit_test_setup_teardown(test_robot_load_bad_values_each_rejected, setup, teardown),
        cmocka_unit_test_setup_teardown(test_robot_load_non_number_rejected, setup, teardown),
        cmocka_unit_test_setup_teardown(test_robot_load_unknown_section_or_key_rejected, setup, teardown),
        cmocka_unit_test_setup_teardown(test_robot_load_syntax_errors_rejected, setup, teardown),
        cmocka_unit_test_setup_teardown(test_robot_load_imperfections_section_parsed, setup, teardown),
        cmocka_unit_test_setup_teardown(test_robot_load_bad_imperfections_name_file_line_key, setup, teardown),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
