/*
 * test_goto.c - the goal queue and the posture-regulation law (goto.h) on an
 * ideal unicycle integrated in double precision at 1 kHz, through the real
 * limiter (diffdrive_limit) as fw.c applies it.
 */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>

#include <cmocka.h>

#include "goto.h"

#include "ddrive_params.h"

#define RATIO_1 PARAM_WHEEL_DIAMETER_RATIO_DEFAULT_RAW /* E_d = 1 */

#define Q16 65536.0
#define Q29 536870912.0
#define DT_US 1000u
#define POS_TOL_M 0.005
#define HEAD_TOL_RAD 0.008726
#define VMAX 1.5
#define WMAX 6.0
#define AMAX 2.0
#define ALPHA 10.0

typedef struct {
    goto_t g;
    goto_cfg_t cfg;
    diffdrive_cfg_t dd;
    double x, y, th;           /* true pose (= odometry here) */
    diffdrive_twist_t cmd;     /* limited command */
    double max_v, max_w;       /* largest |v|, |w| commanded */
    double max_dv, max_dw;     /* largest change per step */
    double min_v;              /* most negative v */
    uint32_t steps;
} sim_t;

static double wrap(double a)
{
    while (a > M_PI)
        a -= 2 * M_PI;
    while (a <= -M_PI)
        a += 2 * M_PI;
    return a;
}

static int setup(void **state)
{
    static sim_t s;
    s = (sim_t){ 0 };
    goto_init(&s.g);
    goto_cfg_set(&s.cfg, 5000, 8726, 50000);
    assert_true(diffdrive_cfg_set_geometry(&s.dd, 50000, 200000, RATIO_1));
    diffdrive_cfg_set_limits(&s.dd, 1500, 6000, 2000, 10000);
    *state = &s;
    return 0;
}

static void place(sim_t *s, double x, double y, double th)
{
    s->x = x;
    s->y = y;
    s->th = th;
}

static odom_pose_t pose_of(const sim_t *s)
{
    odom_pose_t p = { (q16_t)lround(s->x * Q16), (q16_t)lround(s->y * Q16),
                      (q29_t)lround(wrap(s->th) * Q29) };
    return p;
}

static void step(sim_t *s)
{
    diffdrive_twist_t t = goto_engaged(&s->g)
                              ? goto_step(&s->g, &s->cfg, &s->dd, pose_of(s), s->cmd, s->cmd)
                              : (diffdrive_twist_t){ 0, 0 };
    diffdrive_twist_t prev = s->cmd;
    s->cmd = diffdrive_limit(&s->dd, t, prev, DT_US);
    double v = s->cmd.v_m_s / Q16, w = s->cmd.w_rad_s / Q16;
    s->max_v = fmax(s->max_v, fabs(v));
    s->max_w = fmax(s->max_w, fabs(w));
    s->min_v = fmin(s->min_v, v);
    s->max_dv = fmax(s->max_dv, fabs(v - prev.v_m_s / Q16));
    s->max_dw = fmax(s->max_dw, fabs(w - prev.w_rad_s / Q16));
    double dt = DT_US * 1e-6;
    s->x += v * cos(s->th + w * dt / 2) * dt;
    s->y += v * sin(s->th + w * dt / 2) * dt;
    s->th = wrap(s->th + w * dt);
    s->steps++;
}

/* Run until the goal is reached and the robot is at rest, or max_s. */
static bool run(sim_t *s, double max_s)
{
    for (uint32_t n = 0; n < (uint32_t)(max_s * 1000); n++) {
        step(s);
        if (s->g.status == GOTO_STATUS_REACHED && s->cmd.v_m_s == 0 && s->cmd.w_rad_s == 0)
            return true;
    }
    return false;
}

static goto_goal_t goal(double x, double y, double th, uint8_t id, uint8_t flags)
{
    goto_goal_t g = { (int16_t)lround(x * 1000), (int16_t)lround(y * 1000),
                      (int16_t)lround(th * 10000), id, flags };
    return g;
}

static void send(sim_t *s, goto_goal_t g, goto_cmd_result_t want)
{
    assert_int_equal(goto_command(&s->g, &g), want);
}

static void assert_at(const sim_t *s, double x, double y, double th, bool heading)
{
    double d = hypot(s->x - x, s->y - y);
    double e = fabs(wrap(s->th - th));
    if (d > POS_TOL_M * 1.2 || (heading && e > HEAD_TOL_RAD * 1.2))
        fail_msg("ended at (%.4f, %.4f, %.4f): %.2f mm, %.3f deg off", s->x, s->y, s->th, d * 1e3,
                 e * 180 / M_PI);
}

static void test_goto_step_from_all_around_converges(void **state)
{
    sim_t *s = *state;
    const double gx = 1.0, gy = 0.5, gth = M_PI / 2;
    for (int i = 0; i < 16; i++) {     /* bearing of the start around the goal */
        for (int j = 0; j < 8; j++) {  /* start heading */
            for (int r = 0; r < 2; r++) {
                double a = i * M_PI / 8, dist = r ? 2.0 : 0.3;
                setup(state);
                s = *state;
                place(s, gx + dist * cos(a), gy + dist * sin(a), wrap(j * M_PI / 4));
                send(s, goal(gx, gy, gth, 1, 0), GOTO_CMD_ACCEPTED);
                if (!run(s, 30))
                    fail_msg("start %d/%d/%d not reached: at (%.3f, %.3f, %.3f) rho %d", i, j, r,
                             s->x, s->y, s->th, s->g.rho_m);
                assert_at(s, gx, gy, gth, true);
                assert_true(s->max_v <= VMAX + 1e-4);
                assert_true(s->max_w <= WMAX + 1e-4);
                assert_true(s->min_v >= 0.0); /* no REVERSE_OK: never backs up */
                assert_true(s->max_dv <= AMAX * 1e-3 + 1e-4);
                assert_true(s->max_dw <= ALPHA * 1e-3 + 1e-4);
            }
        }
    }
}

static void test_goto_step_behind_and_beside_converges(void **state)
{
    sim_t *s = *state;
    /* right behind the goal, facing it; then a pure sideways offset */
    const double starts[][3] = { { -1.0, 0, 0 }, { 0, 0.3, 0 }, { 0, -0.01, 0 }, { 0.02, 0, M_PI } };
    for (size_t k = 0; k < sizeof starts / sizeof starts[0]; k++) {
        setup(state);
        s = *state;
        place(s, starts[k][0], starts[k][1], starts[k][2]);
        send(s, goal(0, 0, 0, 7, 0), GOTO_CMD_ACCEPTED);
        assert_true(run(s, 30));
        assert_at(s, 0, 0, 0, true);
    }
}

static void test_goto_step_exactly_on_goal_reaches_without_moving(void **state)
{
    sim_t *s = *state;
    place(s, 0.25, -0.125, 0.5);
    send(s, goal(0.25, -0.125, 0.5, 3, 0), GOTO_CMD_ACCEPTED);
    step(s);
    assert_int_equal(s->g.status, GOTO_STATUS_REACHED);
    assert_true(fabs(s->x - 0.25) < 1e-9);
    /* on the position, wrong heading: turns in place only */
    send(s, goal(0.25, -0.125, -2.5, 4, 0), GOTO_CMD_ACCEPTED);
    assert_true(run(s, 10));
    assert_at(s, 0.25, -0.125, -2.5, true);
    assert_true(hypot(s->x - 0.25, s->y + 0.125) < 1e-4);
}

static void test_goto_atan2_q29_matches_libm(void **state)
{
    (void)state;
    double worst = 0;
    for (int i = 0; i < 20000; i++) {
        double a = -M_PI + 2 * M_PI * i / 20000.0;
        for (int k = 0; k < 3; k++) {
            double r = k == 0 ? 3.0 : k == 1 ? 1e-4 : 30000.0;
            int32_t x = (int32_t)lround(r * cos(a) * Q16), y = (int32_t)lround(r * sin(a) * Q16);
            double ref = atan2((double)y, (double)x), got = goto_atan2_q29(y, x) / Q29;
            worst = fmax(worst, fabs(wrap(got - ref)));
        }
    }
    assert_true(worst < 2e-5);
    assert_int_equal(goto_atan2_q29(0, 0), 0);
    assert_int_equal(goto_atan2_q29(0, -5), FX_PI_Q29);
    assert_int_equal(goto_atan2_q29(INT32_MIN, INT32_MIN) < 0, 1);
}

static void test_goto_step_reverse_ok_backs_up_to_goal_behind(void **state)
{
    sim_t *s = *state;
    place(s, 1.0, 0, 0);
    send(s, goal(0, 0, 0, 9, GOTO_FLAG_REVERSE_OK), GOTO_CMD_ACCEPTED);
    assert_true(run(s, 20));
    assert_at(s, 0, 0, 0, true);
    assert_true(s->g.reverse);
    assert_true(s->min_v < -0.5);
    assert_true(s->max_w < 0.5); /* straight back, no turn */
    /* goal in front: forward, even with REVERSE_OK */
    setup(state);
    s = *state;
    send(s, goal(1.0, 0.2, 0, 10, GOTO_FLAG_REVERSE_OK), GOTO_CMD_ACCEPTED);
    assert_true(run(s, 20));
    assert_false(s->g.reverse);
    assert_true(s->min_v >= 0.0);
}

/* Defect 1 (issue 22): a path (a goal, then APPENDs in the same step) sent
 * right after a REVERSE_OK goal that was backing up chooses its own direction:
 * the APPEND must not overwrite the new goal's pending direction choice. */
static void test_goto_command_path_after_reverse_goal_drives_forward(void **state)
{
    sim_t *s = *state;
    place(s, 1.0, 0, 0);
    send(s, goal(0, 0, 0, 9, GOTO_FLAG_REVERSE_OK), GOTO_CMD_ACCEPTED);
    for (int i = 0; i < 300; i++)
        step(s);
    assert_true(s->g.reverse);
    assert_true(s->cmd.v_m_s < 0);
    /* the path ahead of the robot, no REVERSE_OK */
    double x0 = s->x;
    send(s, goal(x0 + 1.0, 0, 0, 20, 0), GOTO_CMD_ACCEPTED);
    send(s, goal(x0 + 2.0, 0, 0, 21, GOTO_FLAG_APPEND), GOTO_CMD_ACCEPTED);
    s->min_v = 0;
    for (int i = 0; i < 4000 && s->g.status != GOTO_STATUS_REACHED; i++) {
        step(s);
        /* the limiter needs a few steps to ramp the old reverse speed out */
        if (i > 1000)
            assert_true(s->cmd.v_m_s >= 0);
    }
    assert_false(s->g.reverse);
    assert_true(s->x > x0 + 1.5);
}

static void test_goto_step_any_heading_ignores_theta(void **state)
{
    sim_t *s = *state;
    send(s, goal(0.5, 0.5, 3.0, 1, GOTO_FLAG_ANY_HEADING), GOTO_CMD_ACCEPTED);
    assert_true(run(s, 20));
    assert_at(s, 0.5, 0.5, 0, false);
    assert_true(fabs(wrap(s->th - 3.0)) > 0.5);
}

/* Defect 11 (issue 22): an ANY_HEADING goal captured (within the position
 * tolerance) while a turn is still under way, as at low angular acceleration
 * limits, only stops that turn: it never turns toward the theta it ignores. */
static void test_goto_step_any_heading_captured_mid_turn_never_turns_to_theta(void **state)
{
    sim_t *s = *state;
    diffdrive_cfg_set_limits(&s->dd, 1500, 6000, 200, 500); /* 0.2 m/s^2, 0.5 rad/s^2 */
    place(s, 0.5, 0.0, 0.0);
    s->cmd.w_rad_s = -FX_Q16(1, 2); /* turning away from theta at 0.5 rad/s */
    send(s, goal(0.5, 0.0, 3.0, 1, GOTO_FLAG_ANY_HEADING), GOTO_CMD_ACCEPTED);
    assert_true(run(s, 20));
    /* the turn under way stops within 0.5^2 / (2 x 0.5) = 0.25 rad; toward theta would be ~3 rad */
    print_message("ANY_HEADING captured mid-turn: ended at %.3f rad\n", s->th);
    assert_true(s->th < 0.0 && s->th > -0.3);
}

/* Defect 21 (issue 22): a reached goal holds still (zero, goto_holding) while
 * the pose stays within the tolerances, is reported REACHED once, and is
 * re-engaged only when the pose leaves a tolerance. REACHED needs the measured
 * twist at rest too, so the pose it reports is where the robot stays. */
static void test_goto_step_reached_goal_held_still_reengaged_beyond_tolerance(void **state)
{
    sim_t *s = *state;
    send(s, goal(0.5, 0.0, 0.0, 1, 0), GOTO_CMD_ACCEPTED);
    /* at the goal, commanded at rest, but still rolling: not yet REACHED */
    place(s, 0.5, 0.0, 0.0);
    const diffdrive_twist_t rest = { 0, 0 }, rolling = { FX_Q16(5, 100), 0 };
    (void)goto_step(&s->g, &s->cfg, &s->dd, pose_of(s), rest, rolling);
    assert_int_equal(s->g.status, GOTO_STATUS_ACTIVE);
    (void)goto_step(&s->g, &s->cfg, &s->dd, pose_of(s), rest, rest);
    assert_int_equal(s->g.status, GOTO_STATUS_REACHED);
    assert_true(goto_holding(&s->g) && goto_engaged(&s->g));
    goto_report_t r;
    assert_true(goto_take_report(&s->g, 0, &r));
    /* a drift within the tolerance: held, zero, no new report */
    place(s, 0.5 + 0.6 * POS_TOL_M, 0.0, 0.0);
    for (int i = 0; i < 100; i++) {
        diffdrive_twist_t t = goto_step(&s->g, &s->cfg, &s->dd, pose_of(s), rest, rest);
        assert_true(t.v_m_s == 0 && t.w_rad_s == 0);
    }
    assert_true(goto_holding(&s->g));
    assert_false(goto_take_report(&s->g, 1000, &r));
    /* pushed beyond it: re-engaged, and back to the goal */
    place(s, 0.5 + 4 * POS_TOL_M, 0.0, 0.0);
    s->cmd = rest;
    step(s);
    assert_false(goto_holding(&s->g));
    assert_int_equal(s->g.status, GOTO_STATUS_ACTIVE);
    assert_true(run(s, 20));
    assert_at(s, 0.5, 0.0, 0.0, true);
    assert_true(goto_holding(&s->g));
    /* another goal, or an abort, lets the held one go */
    assert_true(!goto_abort(&s->g, GOTO_REASON_MOTION) && !goto_engaged(&s->g));
}

static void test_goto_step_path_blends_without_stopping(void **state)
{
    sim_t *s = *state;
    /* a 1 m square: three corners passed, the last reached with its heading */
    send(s, goal(1, 0, 0, 1, 0), GOTO_CMD_ACCEPTED);
    send(s, goal(1, 1, 0, 2, GOTO_FLAG_APPEND), GOTO_CMD_ACCEPTED);
    send(s, goal(0, 1, 0, 3, GOTO_FLAG_APPEND), GOTO_CMD_ACCEPTED);
    send(s, goal(0, 0, -M_PI / 2, 4, GOTO_FLAG_APPEND), GOTO_CMD_ACCEPTED);
    assert_int_equal(s->g.count, 4);
    double min_v_after_start = 10;
    int passed = 0;
    uint8_t id = 1;
    for (uint32_t n = 0; n < 30000 && s->g.status != GOTO_STATUS_REACHED; n++) {
        step(s);
        if (s->g.count && s->g.q[s->g.head].id != id) {
            id = s->g.q[s->g.head].id;
            passed++;
            min_v_after_start = fmin(min_v_after_start, s->cmd.v_m_s / Q16);
        }
    }
    assert_int_equal(s->g.status, GOTO_STATUS_REACHED);
    assert_int_equal(passed, 3);
    /* no stop at the corners: a 90 deg corner at blend 50 mm and 10 rad/s^2 is
     * passed at 0.05 sqrt(7.5 / (pi/2)) = 0.109 m/s (docs/goto.md, Paths) */
    assert_true(min_v_after_start > 0.09);
    assert_true(run(s, 5));
    assert_at(s, 0, 0, -M_PI / 2, true);
}

static void test_goto_step_circle_of_16_goals_passes_each_once(void **state)
{
    sim_t *s = *state;
    /* 16 goals 0.23 m apart on a 0.6 m circle, at the full 1.5 m/s: each passed in
     * turn (not orbited: the angular acceleration limit bounds the corner speed) */
    for (int k = 1; k <= 16; k++) {
        double a = 2 * M_PI * k / 16;
        send(s, goal(0.6 * sin(a), 0.6 - 0.6 * cos(a), 0, (uint8_t)k,
                     (k > 1 ? GOTO_FLAG_APPEND : 0) | (k < 16 ? GOTO_FLAG_ANY_HEADING : 0)),
             GOTO_CMD_ACCEPTED);
    }
    uint8_t id = 1;
    uint32_t n;
    for (n = 0; n < 20000 && s->g.status != GOTO_STATUS_REACHED; n++) {
        step(s);
        if (s->g.count && s->g.q[s->g.head].id != id) {
            assert_int_equal(s->g.q[s->g.head].id, id + 1); /* in order */
            id = s->g.q[s->g.head].id;
        }
    }
    assert_int_equal(s->g.status, GOTO_STATUS_REACHED);
    assert_int_equal(id, 16);
    assert_true(n < 12000); /* 3.8 m of circle in < 12 s */
    assert_at(s, 0, 0, 0, true);
}

static void test_goto_step_fast_turn_through_tolerance_not_reached_until_rest(void **state)
{
    sim_t *s = *state;
    /* on the goal position, the heading within the tolerance, but still turning
     * at 2.8 rad/s (the simulator's bench start 7, fig11: stopping there let the
     * limiter's ramp carry the turn on by 67 deg) */
    place(s, 0.5, 0.5, 1.0 - HEAD_TOL_RAD / 2);
    send(s, goal(0.5, 0.5, 1.0, 1, 0), GOTO_CMD_ACCEPTED);
    const diffdrive_twist_t turning = { 0, (q16_t)lround(2.8 * Q16) };
    diffdrive_twist_t t = goto_step(&s->g, &s->cfg, &s->dd, pose_of(s), turning, turning);
    assert_int_equal(s->g.status, GOTO_STATUS_ACTIVE);
    assert_true(t.w_rad_s < turning.w_rad_s); /* the in-place law brakes it */
    const diffdrive_twist_t rest = { 0, 0 };
    (void)goto_step(&s->g, &s->cfg, &s->dd, pose_of(s), rest, rest);
    assert_int_equal(s->g.status, GOTO_STATUS_REACHED);
}

static void test_goto_command_bad_input_changes_nothing(void **state)
{
    sim_t *s = *state;
    send(s, goal(1, 0, 0, 0, 0), GOTO_CMD_REJECTED);         /* goal_id 0 */
    send(s, goal(1, 0, 0, 1, 0x08), GOTO_CMD_REJECTED);      /* unknown flag */
    goto_goal_t g = goal(1, 0, 0, 1, 0);
    g.theta_100urad = 31417;                                 /* beyond pi */
    send(s, g, GOTO_CMD_REJECTED);
    assert_int_equal(s->g.status, GOTO_STATUS_NONE);
    assert_int_equal(s->g.count, 0);
    goto_report_t r;
    assert_false(goto_take_report(&s->g, 0, &r));
}

static void test_goto_command_full_queue_rejected_and_reported(void **state)
{
    sim_t *s = *state;
    for (unsigned i = 0; i < GOTO_QUEUE_LEN; i++)
        send(s, goal(0.1 * i, 0, 0, (uint8_t)(i + 1), i ? GOTO_FLAG_APPEND : 0), GOTO_CMD_ACCEPTED);
    goto_report_t r;
    assert_true(goto_take_report(&s->g, 0, &r));
    assert_int_equal(r.queued, GOTO_QUEUE_LEN - 1);
    send(s, goal(5, 0, 0, 99, GOTO_FLAG_APPEND), GOTO_CMD_REJECTED);
    assert_int_equal(s->g.count, GOTO_QUEUE_LEN);
    assert_true(goto_take_report(&s->g, 1000, &r));
    assert_int_equal(r.reason, GOTO_REASON_QUEUE_FULL);
    assert_int_equal(r.status, GOTO_STATUS_ACTIVE);
    assert_int_equal(r.goal_id, 1);
    /* defect 19 (issue 22): the reason resets with the next goal accepted */
    while (s->g.count == GOTO_QUEUE_LEN)
        step(s);
    send(s, goal(5, 0, 0, 99, GOTO_FLAG_APPEND), GOTO_CMD_ACCEPTED);
    assert_true(goto_take_report(&s->g, 2000, &r));
    assert_int_equal(r.reason, GOTO_REASON_NONE);
}

static void test_goto_command_repeat_only_feeds(void **state)
{
    sim_t *s = *state;
    send(s, goal(1, 0, 0, 5, 0), GOTO_CMD_ACCEPTED);
    send(s, goal(2, 0, 0, 6, GOTO_FLAG_APPEND), GOTO_CMD_ACCEPTED);
    goto_report_t r;
    assert_true(goto_take_report(&s->g, 0, &r));
    for (int i = 0; i < 50; i++)
        step(s);
    send(s, goal(1, 0, 0, 5, 0), GOTO_CMD_REPEAT);
    send(s, goal(2, 0, 0, 6, GOTO_FLAG_APPEND), GOTO_CMD_REPEAT);
    assert_int_equal(s->g.count, 2);
    assert_false(s->g.changed);
    /* same id, another target: a new goal */
    send(s, goal(1, 1, 0, 5, 0), GOTO_CMD_ACCEPTED);
    assert_int_equal(s->g.count, 1);
}

static void test_goto_abort_reports_aborted_and_stops(void **state)
{
    sim_t *s = *state;
    assert_false(goto_abort(&s->g, GOTO_REASON_STOPPED)); /* nothing to abort */
    send(s, goal(1, 0, 0, 5, 0), GOTO_CMD_ACCEPTED);
    send(s, goal(2, 0, 0, 6, GOTO_FLAG_APPEND), GOTO_CMD_ACCEPTED);
    for (int i = 0; i < 300; i++)
        step(s);
    assert_true(goto_abort(&s->g, GOTO_REASON_MOTION));
    assert_false(goto_engaged(&s->g));
    /* the newest goal, still repeated by its host: only feeds, never restarts */
    send(s, goal(2, 0, 0, 6, GOTO_FLAG_APPEND), GOTO_CMD_REPEAT);
    assert_false(goto_engaged(&s->g));
    goto_report_t r;
    assert_true(goto_take_report(&s->g, 5000, &r));
    assert_int_equal(r.status, GOTO_STATUS_ABORTED);
    assert_int_equal(r.reason, GOTO_REASON_MOTION);
    assert_int_equal(r.queued, 0);
    assert_false(goto_take_report(&s->g, 500000, &r)); /* no periodic report when not active */
    diffdrive_twist_t t = goto_step(&s->g, &s->cfg, &s->dd, pose_of(s), s->cmd, s->cmd);
    assert_int_equal(t.v_m_s, 0);
    assert_int_equal(t.w_rad_s, 0);
}

static void test_goto_take_report_periodic_while_active(void **state)
{
    sim_t *s = *state;
    send(s, goal(2, 0, 0, 5, 0), GOTO_CMD_ACCEPTED);
    goto_report_t r;
    assert_true(goto_take_report(&s->g, 1000, &r));
    step(s);
    assert_false(goto_take_report(&s->g, 1000 + GOTO_REPORT_PERIOD_US - 1, &r));
    assert_true(goto_take_report(&s->g, 1000 + GOTO_REPORT_PERIOD_US, &r));
    assert_int_equal(r.status, GOTO_STATUS_ACTIVE);
    assert_true(abs((int)r.distance_mm - 2000) <= 1);
    /* wrap-safe across the 32-bit rollover */
    s->g.last_report_us = UINT32_MAX - 10;
    assert_true(goto_take_report(&s->g, GOTO_REPORT_PERIOD_US, &r));
}

static void test_goto_step_zero_tolerance_never_divides_by_zero(void **state)
{
    sim_t *s = *state;
    s->cfg.pos_tol_m = 0;
    s->cfg.heading_tol_rad = 0;
    s->cfg.blend_m = 0;
    send(s, goal(0, 0, 0, 5, 0), GOTO_CMD_ACCEPTED); /* robot exactly on it */
    step(s);                                         /* rho = 0: no division (UBSan) */
    assert_int_equal(s->g.status, GOTO_STATUS_REACHED);
    send(s, goal(0, 0, 1, 6, 0), GOTO_CMD_ACCEPTED);
    for (int i = 0; i < 3000; i++)
        step(s);
    assert_true(fabs(s->th - 1.0) < 1e-3);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_goto_atan2_q29_matches_libm),
        cmocka_unit_test_setup(test_goto_step_from_all_around_converges, setup),
        cmocka_unit_test_setup(test_goto_step_behind_and_beside_converges, setup),
        cmocka_unit_test_setup(test_goto_step_exactly_on_goal_reaches_without_moving, setup),
        cmocka_unit_test_setup(test_goto_step_reverse_ok_backs_up_to_goal_behind, setup),
        cmocka_unit_test_setup(test_goto_command_path_after_reverse_goal_drives_forward, setup),
        cmocka_unit_test_setup(test_goto_step_any_heading_ignores_theta, setup),
        cmocka_unit_test_setup(test_goto_step_any_heading_captured_mid_turn_never_turns_to_theta, setup),
        cmocka_unit_test_setup(test_goto_step_reached_goal_held_still_reengaged_beyond_tolerance, setup),
        cmocka_unit_test_setup(test_goto_step_path_blends_without_stopping, setup),
        cmocka_unit_test_setup(test_goto_step_circle_of_16_goals_passes_each_once, setup),
        cmocka_unit_test_setup(test_goto_step_fast_turn_through_tolerance_not_reached_until_rest, setup),
        cmocka_unit_test_setup(test_goto_command_bad_input_changes_nothing, setup),
        cmocka_unit_test_setup(test_goto_command_full_queue_rejected_and_reported, setup),
        cmocka_unit_test_setup(test_goto_command_repeat_only_feeds, setup),
        cmocka_unit_test_setup(test_goto_abort_reports_aborted_and_stops, setup),
        cmocka_unit_test_setup(test_goto_take_report_periodic_while_active, setup),
        cmocka_unit_test_setup(test_goto_step_zero_tolerance_never_divides_by_zero, setup),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
