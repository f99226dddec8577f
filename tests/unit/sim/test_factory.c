/*
 * test_factory.c - a robot file's factory configuration as parameters, and
 * seeding the parameter store (sim/factory.c, docs/robots.md §4), on the fake
 * HAL's NVM.
 */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "factory.h"
#include "fake_hal.h"
#include "nvm.h"

static hal_t hal;

static int setup(void **state)
{
    (void)state;
    fake_hal_init(&hal);
    return 0;
}

static void load(robot_t *r, const char *path)
{
    robot_defaults(r);
    char err[256];
    if (path != NULL && !robot_load(r, path, err, sizeof err))
        fail_msg("%s", err);
}

/* The factory configuration of the robot file at path (loaded into *r), which must be valid. */
static params_t factory_of(robot_t *r, const char *path)
{
    params_t f;
    char err[256];
    load(r, path);
    if (!factory_params(r, path, &f, err, sizeof err))
        fail_msg("%s", err);
    return f;
}

#define PHYS(NAME, raw) ((double)(raw) * PARAM_##NAME##_SCALE_NUM / PARAM_##NAME##_SCALE_DEN)

/* The firmware's defaults are the default robot's factory configuration:
 * robots/default.ini through the rules of docs/robots.md §2 gives exactly the
 * DBC's defaults, so seeding the default robot changes nothing. */
static void test_factory_params_default_robot_is_the_firmware_default(void **state)
{
    (void)state;
    robot_t r;
    const params_t f = factory_of(&r, "robots/default.ini");
    params_t d;
    params_defaults(&d);
    for (int i = 0; i < PARAM_COUNT; i++)
        if (f.raw[i] != d.raw[i])
            fail_msg("parameter %d: factory %d, firmware default %d", i, f.raw[i], d.raw[i]);
}

static void test_factory_params_heavy_robot_geometry_motor_and_limits(void **state)
{
    (void)state;
    robot_t r;
    const params_t f = factory_of(&r, "robots/heavy.ini");
    assert_true(fabs(PHYS(WHEEL_RADIUS, f.raw[PARAM_WHEEL_RADIUS]) - r.wheel_radius_m) < 1e-6);
    assert_true(fabs(PHYS(WHEEL_SEPARATION, f.raw[PARAM_WHEEL_SEPARATION]) - r.wheel_separation_m) < 1e-6);
    assert_int_equal(f.raw[PARAM_ENCODER_CPR], (int32_t)lround(r.counts_per_motor_rev * r.gear_ratio));
    assert_true(fabs(PHYS(GEAR_RATIO, f.raw[PARAM_GEAR_RATIO]) - r.gear_ratio) < 1e-3);
    assert_true(fabs(PHYS(MOTOR_RESISTANCE, f.raw[PARAM_MOTOR_RESISTANCE]) - r.resistance_ohm) < 1e-4);
    assert_true(fabs(PHYS(MOTOR_BACK_EMF, f.raw[PARAM_MOTOR_BACK_EMF]) - r.back_emf_v_s_per_rad) < 1e-7);
    assert_true(fabs(PHYS(UNDERVOLTAGE_TRIP, f.raw[PARAM_UNDERVOLTAGE_TRIP]) - r.fw.undervoltage_trip_v) < 1e-3);
    /* 70 % of the 12 A stall current */
    assert_true(fabs(PHYS(CURRENT_LIMIT, f.raw[PARAM_CURRENT_LIMIT]) - 0.7 * 24.0 / 2.0) < 1e-3);
    /* not configured by a robot file: the firmware default */
    assert_int_equal(f.raw[PARAM_CMD_TIMEOUT], PARAM_CMD_TIMEOUT_DEFAULT_RAW);
}

/* The firmware is told the nominal robot: a file whose [imperfections] give the
 * wheels different radii (robots/realistic.ini) still seeds wheel_diameter_ratio
 * 1.0 and the nominal radius and track (docs/robots.md §2); UMBmark measures
 * and corrects them (docs/imperfections.md §10). */
static void test_factory_params_imperfections_seed_the_nominal_geometry(void **state)
{
    (void)state;
    robot_t r;
    load(&r, "robots/realistic.ini");
    params_t f;
    char err[256];
    assert_true(factory_params(&r, "robots/realistic.ini", &f, err, sizeof err));
    assert_int_equal(f.raw[PARAM_WHEEL_DIAMETER_RATIO], PARAM_WHEEL_DIAMETER_RATIO_DEFAULT_RAW);
    assert_true(fabs(PHYS(WHEEL_DIAMETER_RATIO, f.raw[PARAM_WHEEL_DIAMETER_RATIO]) - 1.0) < 1e-12);
    assert_true(fabs(PHYS(WHEEL_RADIUS, f.raw[PARAM_WHEEL_RADIUS]) - 0.05) < 1e-9);
    assert_true(fabs(PHYS(WHEEL_SEPARATION, f.raw[PARAM_WHEEL_SEPARATION]) - 0.20) < 1e-9);
}

static void test_factory_params_out_of_range_named(void **state)
{
    (void)state;
    robot_t r;
    load(&r, NULL);
    r.wheel_radius_m = 0.6; /* the DBC's range ends at 0.5 m */
    params_t f;
    char err[256];
    assert_false(factory_params(&r, "x.ini", &f, err, sizeof err));
    assert_string_equal(err, "x.ini: [wheel] radius_m = 0.6 is outside the firmware's range of wheel_radius, 0.005..0.5");
}

/* A robot file at a fresh temporary path: its text, the path in path. */
static void robot_file(char path[64], const char *text)
{
    strcpy(path, "/tmp/test_factory.XXXXXX");
    int fd = mkstemp(path);
    assert_true(fd >= 0);
    FILE *f = fdopen(fd, "w");
    assert_non_null(f);
    fputs(text, f);
    fclose(f);
}

/* factory_params of the robot file text: true, or false with the message in err. */
static bool factory_of_text(const char *text, char path[64], params_t *f, char *err, size_t err_len)
{
    robot_t r;
    robot_file(path, text);
    robot_defaults(&r);
    bool ok = robot_load(&r, path, err, err_len) && factory_params(&r, path, f, err, err_len);
    unlink(path);
    return ok;
}

/* The message after "PATH" for the robot file text, which must be refused. */
static void expect_refused(const char *text, const char *suffix)
{
    char path[64], err[512], want[512];
    params_t f;
    assert_false(factory_of_text(text, path, &f, err, sizeof err));
    snprintf(want, sizeof want, "%s%s", path, suffix);
    assert_string_equal(err, want);
}

/* A value the file gives, out of the firmware's range: its key and line. */
static void test_factory_params_given_key_out_of_range_names_line_and_key(void **state)
{
    (void)state;
    expect_refused("[body]\nmass_kg = 4\n[wheel]\nradius_m = 0.6\n",
                   ":4: [wheel] radius_m: 0.6 is outside the firmware's range of wheel_radius, 0.005..0.5");
    expect_refused("[motor]\nresistance_ohm = 0.1\n[firmware]\ncurrent_limit_a = 101\n",
                   ":4: [firmware] current_limit_a: 101 is outside the firmware's range of current_limit, 0..100");
}

/* Issue 28: a 24 V motor of 0.3 ohm (80 A stall) without [firmware] derives a
 * 56 A current limit, which the firmware takes (0..30 A before). */
static void test_factory_params_80_a_stall_motor_configures(void **state)
{
    (void)state;
    char path[64], err[512];
    params_t f;
    if (!factory_of_text("[motor]\nresistance_ohm = 0.3\n[battery]\nvoltage_v = 24\n", path, &f, err, sizeof err))
        fail_msg("%s", err);
    assert_int_equal(f.raw[PARAM_CURRENT_LIMIT], 56000);
}

/* A derived value out of range names the key to set, and the line of the key
 * that makes it so (issue 28 defect 14, issue 23 defect 15). */
static void test_factory_params_derived_out_of_range_names_key_to_set_and_line(void **state)
{
    (void)state;
    /* 24 V / 0.1 ohm = 240 A stall: 168 A derived */
    expect_refused("[motor]\nresistance_ohm = 0.1\n[battery]\nvoltage_v = 24\n",
                   ":2: [motor] resistance_ohm = 0.1 makes the derived current_limit 168, outside the firmware's "
                   "range of current_limit, 0..100: set [firmware] current_limit_a (docs/robots.md §2), or change "
                   "resistance_ohm");
    char path[64], err[512];
    params_t f;
    assert_false(factory_of_text("[wheel]\nradius_m = 0.05\n[body]\nmass_kg = 1e30\n", path, &f, err, sizeof err));
    assert_non_null(strstr(err, ":4: [body] mass_kg = 1e+30 makes the derived speed_kp "));
    assert_non_null(strstr(err, "set [firmware] speed_kp_v_per_rad_s and speed_ki_v_per_rad (docs"));
}

static void test_factory_seed_store_erased_store_gets_the_robot(void **state)
{
    (void)state;
    robot_t r;
    const params_t f = factory_of(&r, "robots/small.ini");
    params_t got;
    char err[256];
    FILE *warn = tmpfile();
    assert_true(factory_seed_store(&hal, &f, "robots/small.ini", "p.bin", warn, err, sizeof err));
    assert_int_equal(nvm_load(&hal, &got), NVM_OK); /* so the firmware boots without NVM_DEFAULTS */
    assert_memory_equal(got.raw, f.raw, sizeof f.raw);
    assert_int_equal(ftell(warn), 0);
    fclose(warn);
}

static void test_factory_seed_store_store_that_differs_wins_with_one_warning(void **state)
{
    (void)state;
    robot_t r;
    const params_t heavy = factory_of(&r, "robots/heavy.ini");
    params_t stored, got;
    char err[256];
    params_defaults(&stored); /* a robot that still has the default configuration */
    assert_int_equal(nvm_save(&hal, &stored), NVM_OK);
    FILE *warn = tmpfile();
    assert_true(factory_seed_store(&hal, &heavy, "robots/heavy.ini", "p.bin", warn, err, sizeof err));
    assert_int_equal(nvm_load(&hal, &got), NVM_OK);
    assert_memory_equal(got.raw, stored.raw, sizeof stored.raw); /* the store wins */
    char line[1200] = "";
    rewind(warn);
    assert_non_null(fgets(line, sizeof line, warn));
    assert_null(fgets(err, sizeof err, warn)); /* one line */
    fclose(warn);
    assert_non_null(strstr(line, "ddrive-sim: warning: the parameter store p.bin keeps"));
    assert_non_null(strstr(line, "wheel_radius 0.05 (file 0.08)"));
    assert_non_null(strstr(line, "undervoltage_trip 9 (file 21)"));
    assert_null(strstr(line, "cmd_timeout")); /* not the robot file's */
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_factory_params_default_robot_is_the_firmware_default),
        cmocka_unit_test(test_factory_params_heavy_robot_geometry_motor_and_limits),
        cmocka_unit_test(test_factory_params_imperfections_seed_the_nominal_geometry),
        cmocka_unit_test(test_factory_params_out_of_range_named),
        cmocka_unit_test(test_factory_params_given_key_out_of_range_names_line_and_key),
        cmocka_unit_test(test_factory_params_80_a_stall_motor_configures),
        cmocka_unit_test(test_factory_params_derived_out_of_range_names_key_to_set_and_line),
        cmocka_unit_test_setup(test_factory_seed_store_erased_store_gets_the_robot, setup),
        cmocka_unit_test_setup(test_factory_seed_store_store_that_differs_wins_with_one_warning, setup),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
