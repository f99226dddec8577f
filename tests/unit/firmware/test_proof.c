/*
 * test_proof.c - CLEAR_FAULTS' pulse test (firmware/src/proof.c) against a
 * first-order DC motor model per side: i = (V - K_e w) / R, J w' = K_t i.
 */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <math.h>
#include <string.h>

#include <cmocka.h>

#include "proof.h"
#include "safety.h"

#define DT_US 1000u

typedef struct {
    double r_ohm, ke, inertia;   /* wheel-side: V per rad/s, N m s^2 */
    double radius_m, cpr;
    bool locked, encoder_dead, open;
    double short_ohm;            /* non-zero: a shorted winding, this resistance */
} motor_t;

typedef struct {
    bool passed, failed;
    double rim_m;                /* how far the rim moved from its start, at most */
    uint32_t steps;
} verdict_t;

static verdict_t run(const motor_t *m, int32_t current_limit_ma)
{
    proof_cfg_t cfg;
    proof_cfg_init(&cfg, current_limit_ma, FX_Q16((int64_t)(m->r_ohm * 1000), 1000),
                   FX_Q16((int64_t)(m->ke * 100000), 100000), (int32_t)(m->radius_m * 1e6),
                   (int32_t)m->cpr);
    proof_t p;
    proof_init(&p);
    assert_int_equal(proof_start(&p, 1u), 1u);
    double w = 0, angle = 0, counted = 0, v = 0, i = 0;
    verdict_t out = { 0 };
    while (proof_running(&p) && out.steps < 1000) {
        int32_t delta = 0;
        double c = m->encoder_dead ? 0 : angle * m->cpr / 6.283185307179586;
        delta = (int32_t)(c - counted);
        counted += delta;
        /* the fault detection's over-current trip (safety.h) */
        const bool over = fabs(i) * 1000 > (double)current_limit_ma * SAFETY_OVERCURRENT_TRIP_NUM /
                                               SAFETY_OVERCURRENT_TRIP_DEN;
        v = proof_step_side(&p, &cfg, 0, delta, (int32_t)(i * 1000), over, DT_US) / 65536.0;
        proof_advance(&p, DT_US);
        /* the plant over the next 1 ms */
        i = m->open ? 0 : (v - m->ke * w) / (m->short_ohm > 0 ? m->short_ohm : m->r_ohm);
        if (!m->locked)
            w += m->ke * i / m->inertia * 1e-3;
        angle += w * 1e-3;
        out.rim_m = fmax(out.rim_m, fabs(angle) * m->radius_m);
        out.steps++;
    }
    /* coast-down on 0 V (shorted winding brakes it) */
    for (int k = 0; k < 2000 && !m->locked; k++) {
        i = m->open ? 0 : -m->ke * w / m->r_ohm;
        w += m->ke * i / m->inertia * 1e-3;
        angle += w * 1e-3;
        out.rim_m = fmax(out.rim_m, fabs(angle) * m->radius_m);
    }
    out.passed = p.passed & 1u;
    out.failed = p.failed & 1u;
    return out;
}

/* the default robot's wheel: R 2.18 ohm, K_e 0.335 V s/rad, 50 mm rim, 1920 cpr */
static const motor_t deflt = { 2.1818, 0.3346, 0.02, 0.05, 1920, false, false, false, 0 };
/* very different: a heavy robot (big inertia, low R), a small one (high R, small rim, 48 cpr) */
static const motor_t heavy = { 0.3, 1.2, 2.0, 0.15, 4096, false, false, false, 0 };
static const motor_t small = { 12.0, 0.05, 0.0002, 0.02, 360, false, false, false, 0 };

static void check_all(const motor_t *base, int32_t limit_ma, bool bound_met)
{
    motor_t m = *base;
    verdict_t v = run(&m, limit_ma);
    assert_true(v.passed);
    print_message("healthy: rim %.2f mm in %u steps\n", v.rim_m * 1e3, v.steps);
    if (bound_met)
        assert_true(fabs(v.rim_m) < 0.010); /* the axle midpoint: half of it */

    m = *base;
    m.locked = true;
    v = run(&m, limit_ma);
    assert_true(v.failed);
    assert_true(v.rim_m < 1e-9);

    m = *base;
    m.encoder_dead = true;
    v = run(&m, limit_ma);
    assert_true(v.failed);

    m = *base;
    m.open = true;
    v = run(&m, limit_ma);
    assert_true(v.failed);
    assert_true(v.steps < 50); /* no current: the model angle runs out at once */

    /* defect 15 (issue 22): a tenth of the resistance draws 10 I_test, over the
     * over-current trip (1.5 x the limit, 6 I_test): fails in the step it reads
     * so, and no brake follows (it would drive as much current again) */
    m = *base;
    m.short_ohm = m.r_ohm / 10;
    v = run(&m, limit_ma);
    assert_true(v.failed);
    assert_int_equal(v.steps, 2u); /* the pulse, then the step that reads its current */
}

static void test_proof_default_robot_healthy_passes_faults_fail(void **state)
{
    (void)state;
    check_all(&deflt, 4000, true);
}

static void test_proof_heavy_robot_healthy_passes_faults_fail(void **state)
{
    (void)state;
    check_all(&heavy, 20000, true);
}

static void test_proof_small_robot_healthy_passes_faults_fail(void **state)
{
    (void)state;
    check_all(&small, 500, true);
}

/* A dead encoder on a frictionless wheel: the pulse ends at the model angle,
 * then the brake takes the speed back, so no long coast-down follows
 * (tau = J R / K_e^2 would carry the rim 20-30 mm on 0 V). The rim moves
 * under 10 mm, the axle midpoint under 5 mm, on every robot. */
static void test_proof_dead_encoder_rim_moves_under_10mm(void **state)
{
    (void)state;
    const motor_t *robots[] = { &deflt, &heavy, &small };
    const int32_t limits[] = { 4000, 20000, 500 };
    for (unsigned k = 0; k < 3; k++) {
        motor_t m = *robots[k];
        m.encoder_dead = true;
        verdict_t v = run(&m, limits[k]);
        print_message("robot %u: dead encoder, rim %.2f mm in %u steps\n", k, v.rim_m * 1e3, v.steps);
        assert_true(v.failed);
        assert_true(fabs(v.rim_m) < 0.010);
    }
}

/* Defect 2 (issue 22): a running test is never restarted, and a side that
 * failed PROOF_MAX_FAILS tests is not pulsed again; a pass restores it. */
static void test_proof_start_running_not_restarted_budget_spent_refused(void **state)
{
    (void)state;
    proof_cfg_t cfg;
    proof_cfg_init(&cfg, 4000, FX_Q16(2182, 1000), FX_Q16(3346, 10000), 50000, 1920);
    proof_t p;
    proof_init(&p);
    for (unsigned n = 0; n < PROOF_MAX_FAILS; n++) {
        assert_int_equal(proof_start(&p, 3u), 3u);
        proof_advance(&p, DT_US);
        assert_int_equal(proof_start(&p, 3u), 0u); /* running: left as it is */
        assert_true(p.elapsed_us > 0u);
        while (proof_running(&p)) { /* no current, no counts: both fail */
            (void)proof_step_side(&p, &cfg, 0, 0, 0, false, DT_US);
            (void)proof_step_side(&p, &cfg, 1, 0, 0, false, DT_US);
            proof_advance(&p, DT_US);
        }
        assert_int_equal(p.failed, 3u);
    }
    assert_int_equal(proof_start(&p, 3u), 0u); /* spent */
    assert_false(proof_running(&p));
    proof_init(&p); /* a restart */
    assert_int_equal(proof_start(&p, 1u), 1u);
    int32_t i = cfg.i_test_ma;
    while (proof_running(&p)) { /* current and counts: passes, budget back */
        (void)proof_step_side(&p, &cfg, 0, 5, i, false, DT_US);
        proof_advance(&p, DT_US);
    }
    assert_int_equal(p.passed, 1u);
    assert_int_equal(p.fails[0], 0u);
}

static void test_proof_cfg_init_thresholds_from_parameters(void **state)
{
    (void)state;
    proof_cfg_t c;
    proof_cfg_init(&c, 4000, FX_Q16(2, 1), FX_Q16(1, 3), 50000, 1920);
    assert_int_equal(c.i_min_ma, 500);              /* half of I_test = limit / 4 */
    assert_int_equal(c.volt_v, FX_Q16(2, 1));       /* 1 A x 2 ohm */
    assert_int_equal(c.counts_ok, PROOF_MIN_COUNTS); /* 0.3 mm of a 50 mm rim at 1920 cpr: 1.8 */
    proof_cfg_init(&c, 0, FX_Q16(2, 1), FX_Q16(1, 3), 50000, 16);
    assert_int_equal(c.counts_ok, PROOF_MIN_COUNTS);
    assert_int_equal(c.i_min_ma, PROOF_NO_LIMIT_MA / 2);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_proof_default_robot_healthy_passes_faults_fail),
        cmocka_unit_test(test_proof_heavy_robot_healthy_passes_faults_fail),
        cmocka_unit_test(test_proof_small_robot_healthy_passes_faults_fail),
        cmocka_unit_test(test_proof_cfg_init_thresholds_from_parameters),
        cmocka_unit_test(test_proof_dead_encoder_rim_moves_under_10mm),
        cmocka_unit_test(test_proof_start_running_not_restarted_budget_spent_refused),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
