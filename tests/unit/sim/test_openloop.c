/*
 * test_openloop.c - `ddrive-sim --open-loop`: CSV in, CSV out, against docs/model.md §7's
 * first-order straight-line response (L = 0); every bad-CSV path with its exit
 * code and message; and the command-line parser (sim_opts_parse) that feeds it.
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

#include "openloop.h"
#include "opts.h"
#include "robot.h"

typedef struct {
    char dir[64];
    char in[128];
    char out[128];
} tmp_t;

static int setup(void **state)
{
    tmp_t *t = calloc(1, sizeof *t);
    if (t == NULL)
        return -1;
    strcpy(t->dir, "/tmp/test_openloop.XXXXXX");
    if (mkdtemp(t->dir) == NULL)
        return -1;
    snprintf(t->in, sizeof t->in, "%s/volts.csv", t->dir);
    snprintf(t->out, sizeof t->out, "%s/state.csv", t->dir);
    *state = t;
    return 0;
}

static int teardown(void **state)
{
    tmp_t *t = *state;
    unlink(t->in);
    unlink(t->out);
    rmdir(t->dir);
    free(t);
    return 0;
}

static void write_file(const char *path, const char *text)
{
    FILE *f = fopen(path, "w");
    assert_non_null(f);
    fputs(text, f);
    fclose(f);
}

typedef struct {
    double t, x, y, theta, v, omega, ls, rs, lc, rc;
} out_row_t;

/* Read the output CSV: check its header, return the rows (caller frees). */
static out_row_t *read_out(const char *path, size_t *n)
{
    FILE *f = fopen(path, "r");
    assert_non_null(f);
    char line[512];
    assert_non_null(fgets(line, sizeof line, f));
    assert_string_equal(line, "t,x,y,theta,v,omega,left_speed,right_speed,left_current,right_current\n");
    size_t cap = 1024, k = 0;
    out_row_t *rows = malloc(cap * sizeof *rows);
    assert_non_null(rows);
    while (fgets(line, sizeof line, f) != NULL) {
        if (k == cap) {
            cap *= 2;
            rows = realloc(rows, cap * sizeof *rows);
            assert_non_null(rows);
        }
        out_row_t *r = &rows[k++];
        int got = sscanf(line, "%lf,%lf,%lf,%lf,%lf,%lf,%lf,%lf,%lf,%lf", &r->t, &r->x, &r->y, &r->theta,
                         &r->v, &r->omega, &r->ls, &r->rs, &r->lc, &r->rc);
        assert_int_equal(got, 10);
    }
    fclose(f);
    *n = k;
    return rows;
}

static robot_t reduced_robot(void)
{
    robot_t r;
    robot_defaults(&r);
    r.inductance_h = 0.0;
    return r;
}

/* docs/model.md §7 (L = 0): tau_v and v_ss from the parameters, computed here. */
static void first_order(const robot_t *r, double e, double *tau_v, double *v_ss)
{
    const double n = r->gear_ratio, eta = r->gear_efficiency;
    const double jw = r->wheel_inertia_kg_m2 + eta * n * n * r->rotor_inertia_kg_m2;
    const double c = eta * n * n * (r->torque_constant_nm_per_a * r->back_emf_v_s_per_rad / r->resistance_ohm +
                                    r->viscous_friction_nm_s_per_rad);
    *tau_v = (r->mass_kg * r->wheel_radius_m * r->wheel_radius_m / 2 + jw) / c;
    const double kt = r->torque_constant_nm_per_a, kw = r->back_emf_v_s_per_rad;
    *v_ss = r->wheel_radius_m * kt * e / (n * (kt * kw + r->resistance_ohm * r->viscous_friction_nm_s_per_rad));
}

static void test_openloop_run_files_step_then_off_matches_first_order(void **state)
{
    tmp_t *t = *state;
    /* 12 V on both from 0, off at 0.3105 s (between samples), end at 0.8 s */
    write_file(t->in, "t,left_voltage,right_voltage\n0,12,12\n0.3105,0,0\n0.8,0,0\n");
    robot_t r = reduced_robot();
    char err[256];
    assert_int_equal(openloop_run_files(t->in, t->out, 0.001, &r, err, sizeof err), 0);
    size_t n;
    out_row_t *rows = read_out(t->out, &n);
    assert_int_equal(n, 801); /* t = 0, 0.001, ..., 0.8 */
    double tau, vss;
    first_order(&r, 12.0, &tau, &vss);
    const double t1 = 0.3105, v1 = vss * (1 - exp(-t1 / tau));
    for (size_t k = 0; k < n; k++) {
        assert_true(fabs(rows[k].t - (double)k * 0.001) < 1e-12);
        const double tk = (double)k * 0.001;
        const double want = tk <= t1 ? vss * (1 - exp(-tk / tau)) : v1 * exp(-(tk - t1) / tau);
        assert_true(fabs(rows[k].v - want) <= 1e-6 * vss);
        assert_true(fabs(rows[k].ls - want / r.wheel_radius_m) <= 1e-5);
        assert_true(fabs(rows[k].y) < 1e-12 && fabs(rows[k].omega) < 1e-12);
    }
    assert_true(rows[0].x == 0.0 && rows[0].v == 0.0 && rows[0].lc == 0.0);
    free(rows);
}

static void test_openloop_run_files_left_right_columns_not_swapped(void **state)
{
    tmp_t *t = *state;
    /* left 4 V, right 8 V: the right wheel is faster, the robot turns left (omega > 0) */
    write_file(t->in, "t,left_voltage,right_voltage\r\n0, 4 ,8\r\n\r\n2.0,4,8\r\n");
    robot_t r;
    robot_defaults(&r);
    char err[256];
    assert_int_equal(openloop_run_files(t->in, t->out, 0.01, &r, err, sizeof err), 0);
    size_t n;
    out_row_t *rows = read_out(t->out, &n);
    assert_int_equal(n, 201);
    const out_row_t *last = &rows[n - 1];
    assert_true(fabs(last->t - 2.0) < 1e-12);
    assert_true(last->omega > 2.0 && last->omega < 2.3); /* docs/model.md §7: 2.1606 rad/s at steady state */
    assert_true(last->rs > last->ls);
    assert_true(last->rc > last->lc);
    assert_true(last->y > 0.0);
    free(rows);
}

static void test_openloop_run_files_single_row_writes_initial_state(void **state)
{
    tmp_t *t = *state;
    write_file(t->in, "t,left_voltage,right_voltage\n0,1,1\n");
    robot_t r;
    robot_defaults(&r);
    char err[256];
    assert_int_equal(openloop_run_files(t->in, t->out, 0.001, &r, err, sizeof err), 0);
    size_t n;
    out_row_t *rows = read_out(t->out, &n);
    assert_int_equal(n, 1);
    assert_true(rows[0].t == 0.0 && rows[0].x == 0.0);
    free(rows);
}

static void expect_bad(const tmp_t *t, const char *text, int code, const char *suffix)
{
    write_file(t->in, text);
    robot_t r;
    robot_defaults(&r);
    char err[256], want[384];
    assert_int_equal(openloop_run_files(t->in, t->out, 0.001, &r, err, sizeof err), code);
    snprintf(want, sizeof want, "%s:%s", t->in, suffix);
    assert_string_equal(err, want);
}

static void test_openloop_run_files_bad_csv_exit_2_with_line(void **state)
{
    tmp_t *t = *state;
    expect_bad(t, "", 2, "1: empty file, expected the header 't,left_voltage,right_voltage'");
    expect_bad(t, "t,right_voltage,left_voltage\n0,1,1\n", 2,
               "1: bad header, expected 't,left_voltage,right_voltage'");
    expect_bad(t, "t,left_voltage,right_voltage\n", 2, "2: no data rows after the header");
    expect_bad(t, "t,left_voltage,right_voltage\n0,1,1\n0.5,abc,1\n", 2, "3: left_voltage: not a number: 'abc'");
    expect_bad(t, "t,left_voltage,right_voltage\n0,1,1\n0.5,1,\n", 2, "3: right_voltage: not a number: ''");
    expect_bad(t, "t,left_voltage,right_voltage\nzero,1,1\n", 2, "2: t: not a number: 'zero'");
    expect_bad(t, "t,left_voltage,right_voltage\n0,1,nan\n", 2, "2: right_voltage: not a number: 'nan'");
    expect_bad(t, "t,left_voltage,right_voltage\n0,1\n", 2,
               "2: expected 3 columns (t,left_voltage,right_voltage), got 2");
    expect_bad(t, "t,left_voltage,right_voltage\n0,1,1,1\n", 2,
               "2: expected 3 columns (t,left_voltage,right_voltage), got more");
    expect_bad(t, "t,left_voltage,right_voltage\n0.1,1,1\n", 2, "2: t: the first row must be at t = 0, got 0.1");
    expect_bad(t, "t,left_voltage,right_voltage\n-1,1,1\n", 2, "2: t: must be >= 0, got -1");
    expect_bad(t, "t,left_voltage,right_voltage\n0,1,1\n0.5,1,1\n0.5,2,2\n", 2,
               "4: t: must increase (by >= 1 ns), got 0.5 after 0.5");
    expect_bad(t, "t,left_voltage,right_voltage\n0,1,1\n0.5,1,1\n0.4,2,2\n", 2,
               "4: t: must increase (by >= 1 ns), got 0.4 after 0.5");
}

/* A file named on the command line that cannot be opened is a bad argument
 * (exit 2, as --replay, --robot, --log); 1 is for I/O errors while running. */
static void test_openloop_run_files_unopenable_files_exit_2_naming_the_option(void **state)
{
    tmp_t *t = *state;
    robot_t r;
    robot_defaults(&r);
    char err[256], want[384];
    assert_int_equal(openloop_run_files(t->in, t->out, 0.001, &r, err, sizeof err), 2);
    snprintf(want, sizeof want, "--open-loop %s: cannot open: No such file or directory", t->in);
    assert_string_equal(err, want);
    write_file(t->in, "t,left_voltage,right_voltage\n0,1,1\n");
    char bad_out[192];
    snprintf(bad_out, sizeof bad_out, "%s/no/such/dir.csv", t->dir);
    assert_int_equal(openloop_run_files(t->in, bad_out, 0.001, &r, err, sizeof err), 2);
    snprintf(want, sizeof want, "--out %s: cannot open for writing: No such file or directory", bad_out);
    assert_string_equal(err, want);
}

/* ------------------------------------------------------------------ command line */

static bool parse(sim_opts_t *o, char *err, size_t len, int argc, const char **argv)
{
    return sim_opts_parse(o, argc, (char **)argv, err, len);
}

#define ARGV(...) ((const char *[]){ "ddrive-sim", __VA_ARGS__, NULL })
#define NARGS(...) ((int)(sizeof((const char *[]){ "ddrive-sim", __VA_ARGS__ }) / sizeof(const char *)))
#define PARSE(o, err, ...) parse(o, err, sizeof err, NARGS(__VA_ARGS__), ARGV(__VA_ARGS__))

/* --seed N overrides the robot file's [imperfections] seed (docs/imperfections.md §8). */
static void test_sim_opts_parse_seed_integer_only(void **state)
{
    (void)state;
    sim_opts_t o;
    char err[256];
    assert_true(PARSE(&o, err, "--truth"));
    assert_false(o.seed_given);
    assert_true(PARSE(&o, err, "--seed", "18446744073709551615"));
    assert_true(o.seed_given && o.seed == UINT64_MAX);
    assert_true(PARSE(&o, err, "--open-loop", "in.csv", "--out", "out.csv", "--seed", "7"));
    assert_true(o.seed == 7);
    assert_false(PARSE(&o, err, "--seed", "x1"));
    assert_string_equal(err, "--seed: must be an integer in 0..18446744073709551615, got 'x1'");
    assert_false(PARSE(&o, err, "--seed", "-1"));
    assert_false(PARSE(&o, err, "--seed", "18446744073709551616"));
    assert_false(PARSE(&o, err, "--seed", "3.5"));
}

static void test_sim_opts_parse_open_loop_and_defaults(void **state)
{
    (void)state;
    sim_opts_t o;
    char err[256];
    assert_true(PARSE(&o, err, "--open-loop", "in.csv", "--out", "out.csv", "--robot", "r.ini",
                      "--sample-period", "0.01"));
    assert_string_equal(o.open_loop_in, "in.csv");
    assert_string_equal(o.open_loop_out, "out.csv");
    assert_string_equal(o.robot_path, "r.ini");
    assert_true(o.sample_period_s == 0.01);
    assert_true(PARSE(&o, err, "--truth"));
    assert_string_equal(o.channel, "vcan0");
    assert_false(o.channel_given);
    assert_int_equal(o.node, 1);
    assert_true(o.speed == 1.0 && o.duration_s == 0.0 && o.truth);
    assert_null(o.robot_path);
    assert_null(o.open_loop_in);
    assert_true(o.sample_period_s == 0.001);
    assert_true(PARSE(&o, err, "--channel", "can1", "--node", "62", "--speed", "0", "--duration", "2.5",
                      "--nvm", "n.bin", "--log", "l.csv", "--replay", "r.log", "--fault", "wheel_stall@1.5:left",
                      "--fault", "battery_sag@2:9.5"));
    assert_string_equal(o.channel, "can1");
    assert_true(o.channel_given && o.node_given);
    assert_int_equal(o.node, 62);
    assert_true(o.speed == 0.0 && o.duration_s == 2.5);
    assert_int_equal(o.fault_count, 2);
    assert_string_equal(o.faults[0], "wheel_stall@1.5:left");
    assert_string_equal(o.faults[1], "battery_sag@2:9.5");
    assert_true(PARSE(&o, err, "--help"));
    assert_true(o.help);
}

static void expect_opt_error(const char *want, int argc, const char **argv)
{
    sim_opts_t o;
    char err[256];
    assert_false(parse(&o, err, sizeof err, argc, argv));
    assert_string_equal(err, want);
}
#define EXPECT_OPT_ERROR(want, ...) expect_opt_error(want, NARGS(__VA_ARGS__), ARGV(__VA_ARGS__))

static void test_sim_opts_parse_bad_arguments_name_the_option(void **state)
{
    (void)state;
    EXPECT_OPT_ERROR("--node: must be an integer in 1..62, got '0'", "--node", "0");
    EXPECT_OPT_ERROR("--node: must be an integer in 1..62, got '63'", "--node", "63");
    EXPECT_OPT_ERROR("--node: must be an integer in 1..62, got '1x'", "--node", "1x");
    EXPECT_OPT_ERROR("--speed: must be a number >= 0, got '-1'", "--speed", "-1");
    EXPECT_OPT_ERROR("--duration: must be a number of seconds > 0, got '0'", "--duration", "0");
    EXPECT_OPT_ERROR("--fault: expected KIND@T[+DURATION][:ARG] with T >= 0 seconds, got 'stall'", "--fault",
                     "stall");
    EXPECT_OPT_ERROR("--fault: expected KIND@T[+DURATION][:ARG] with T >= 0 seconds, got 'stall@-1'",
                     "--fault", "stall@-1");
    EXPECT_OPT_ERROR("--fault: expected KIND@T[+DURATION][:ARG] with T >= 0 seconds, got '@1'", "--fault",
                     "@1");
    EXPECT_OPT_ERROR("--sample-period: must be a number of seconds > 0, got '0'", "--open-loop", "a", "--out",
                     "b", "--sample-period", "0");
    EXPECT_OPT_ERROR("--open-loop: needs --out STATE.csv", "--open-loop", "a");
    EXPECT_OPT_ERROR("--out: only with --open-loop", "--out", "b");
    EXPECT_OPT_ERROR("--sample-period: only with --open-loop", "--sample-period", "0.1");
    EXPECT_OPT_ERROR("--truth: not used with --open-loop", "--open-loop", "a", "--out", "b", "--truth");
    EXPECT_OPT_ERROR("--bogus: unknown option", "--bogus");
    EXPECT_OPT_ERROR("--robot: needs an argument", "--robot");
    EXPECT_OPT_ERROR("extra: unexpected argument", "extra");
    const char *many[2 + 2 * 17];
    many[0] = "ddrive-sim";
    for (int k = 0; k < 17; k++) {
        many[1 + 2 * k] = "--fault";
        many[2 + 2 * k] = "motor_open@1:right";
    }
    many[1 + 2 * 17] = NULL;
    expect_opt_error("--fault: at most 16 faults, got 'motor_open@1:right'", 1 + 2 * 17, many);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test_setup_teardown(test_openloop_run_files_step_then_off_matches_first_order, setup, teardown),
        cmocka_unit_test_setup_teardown(test_openloop_run_files_left_right_columns_not_swapped, setup, teardown),
        cmocka_unit_test_setup_teardown(test_openloop_run_files_single_row_writes_initial_state, setup, teardown),
        cmocka_unit_test_setup_teardown(test_openloop_run_files_bad_csv_exit_2_with_line, setup, teardown),
        cmocka_unit_test_setup_teardown(test_openloop_run_files_unopenable_files_exit_2_naming_the_option, setup, teardown),
        cmocka_unit_test(test_sim_opts_parse_open_loop_and_defaults),
        cmocka_unit_test(test_sim_opts_parse_seed_integer_only),
        cmocka_unit_test(test_sim_opts_parse_bad_arguments_name_the_option),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
