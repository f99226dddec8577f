/* test_telem.c - CMocka tests of the telemetry scheduler (firmware/src/telem.c).
 * Expected send times are written from the schedule's definition (absolute
 * deadlines t0 + k * period), never from the code's output. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>

#include <cmocka.h>

#include "telem.h"

#define STEP_US 1000u

/* Step every STEP_US from t0 for n steps; check every send of both groups
 * against t0 + phase + k * period (mod 2^32); return counts. */
static void run_and_check(telem_t *t, uint32_t t0, uint32_t n_steps,
                          uint32_t hb_period_us, uint32_t odom_period_us,
                          uint32_t odom_phase_us, uint32_t *n_hb, uint32_t *n_odom)
{
    *n_hb = 0u;
    *n_odom = 0u;
    for (uint32_t i = 0; i < n_steps; i++) {
        const uint32_t now = t0 + i * STEP_US;
        const uint32_t due = telem_due(t, now);
        const uint32_t since = i * STEP_US; /* exact elapsed, independent of wrap */
        const int want_hb = (since % hb_period_us) == 0u;
        const int want_odom = since >= odom_phase_us && ((since - odom_phase_us) % odom_period_us) == 0u;
        assert_int_equal((due & TELEM_GROUP_HEARTBEAT) == TELEM_GROUP_HEARTBEAT, want_hb);
        assert_int_equal((due & TELEM_GROUP_HEARTBEAT) == 0u, !want_hb);
        assert_int_equal((due & TELEM_GROUP_ODOM) == TELEM_GROUP_ODOM, want_odom);
        assert_int_equal((due & TELEM_GROUP_ODOM) == 0u, !want_odom);
        assert_int_equal(due & ~(TELEM_GROUP_HEARTBEAT | TELEM_GROUP_ODOM), 0u);
        *n_hb += (uint32_t)want_hb;
        *n_odom += (uint32_t)want_odom;
    }
}

static void test_telem_due_default_periods_exact_over_long_run(void **state)
{
    (void)state;
    telem_t t;
    const uint32_t t0 = 123456789u;
    uint32_t n_hb, n_odom;
    telem_init(&t, t0, 20u, 100u);
    /* 600 s of 1 kHz steps. */
    run_and_check(&t, t0, 600000u, 100000u, 20000u, 10000u, &n_hb, &n_odom);
    assert_int_equal(n_hb, 6000u);   /* 10 Hz for 600 s */
    assert_int_equal(n_odom, 30000u); /* 50 Hz for 600 s, first at 10 ms */
}

static void test_telem_due_default_periods_never_share_a_step(void **state)
{
    (void)state;
    telem_t t;
    telem_init(&t, 0u, 20u, 100u);
    for (uint32_t i = 0; i < 100000u; i++) {
        const uint32_t due = telem_due(&t, i * STEP_US);
        assert_false((due & TELEM_GROUP_HEARTBEAT) && (due & TELEM_GROUP_ODOM));
    }
}

static void test_telem_due_across_32bit_wrap_exact(void **state)
{
    (void)state;
    telem_t t;
    /* Start 250.5 ms before the counter wraps; run 2000 s, crossing it. */
    const uint32_t t0 = (uint32_t)(0u - 250500u);
    uint32_t n_hb, n_odom;
    telem_init(&t, t0, 20u, 100u);
    run_and_check(&t, t0, 2000000u, 100000u, 20000u, 10000u, &n_hb, &n_odom);
    assert_int_equal(n_hb, 20000u);
    assert_int_equal(n_odom, 100000u);
}

static void test_telem_due_odd_periods_exact(void **state)
{
    (void)state;
    telem_t t;
    uint32_t n_hb, n_odom;
    telem_init(&t, 5000u, 7u, 33u); /* odom phase = 3 ms (whole ms of 3.5) */
    run_and_check(&t, 5000u, 231000u, 33000u, 7000u, 3000u, &n_hb, &n_odom);
    assert_int_equal(n_hb, 7000u);   /* 231 s / 33 ms */
    assert_int_equal(n_odom, 33000u); /* (231 s - 3 ms) / 7 ms, rounded up */
}

static void test_telem_due_jittered_steps_keep_absolute_grid(void **state)
{
    (void)state;
    telem_t t;
    telem_init(&t, 0u, 20u, 100u);
    assert_int_equal(telem_due(&t, 0u) & TELEM_GROUP_HEARTBEAT, TELEM_GROUP_HEARTBEAT);
    /* Heartbeat due at 100 ms; arrive 0.7 ms late: sent, next stays at 200 ms. */
    assert_int_equal(telem_due(&t, 99999u) & TELEM_GROUP_HEARTBEAT, 0u);
    assert_int_equal(telem_due(&t, 100700u) & TELEM_GROUP_HEARTBEAT, TELEM_GROUP_HEARTBEAT);
    assert_int_equal(telem_due(&t, 199999u) & TELEM_GROUP_HEARTBEAT, 0u);
    assert_int_equal(telem_due(&t, 200000u) & TELEM_GROUP_HEARTBEAT, TELEM_GROUP_HEARTBEAT);
    /* 99.9 ms late (less than a period): still sent once, grid kept. */
    assert_int_equal(telem_due(&t, 399900u) & TELEM_GROUP_HEARTBEAT, TELEM_GROUP_HEARTBEAT);
    assert_int_equal(telem_due(&t, 399950u) & TELEM_GROUP_HEARTBEAT, 0u);
    assert_int_equal(telem_due(&t, 400000u) & TELEM_GROUP_HEARTBEAT, TELEM_GROUP_HEARTBEAT);
}

static void test_telem_due_late_step_sends_once_then_resyncs(void **state)
{
    (void)state;
    telem_t t;
    telem_init(&t, 0u, 20u, 100u);
    assert_int_equal(telem_due(&t, 0u), TELEM_GROUP_HEARTBEAT);
    /* Stall 350 ms: heartbeat (due at 100) is 250 ms late, odom (due at 10)
     * 340 ms late: each sent once, no catch-up burst at the next steps. */
    assert_int_equal(telem_due(&t, 350000u), TELEM_GROUP_HEARTBEAT | TELEM_GROUP_ODOM);
    for (uint32_t now = 351000u; now < 370000u; now += STEP_US) {
        assert_int_equal(telem_due(&t, now), 0u);
    }
    /* Resynchronised on the late step: odom at 370, 390; heartbeat at 450. */
    assert_int_equal(telem_due(&t, 370000u), TELEM_GROUP_ODOM);
    for (uint32_t now = 371000u; now < 450000u; now += STEP_US) {
        const uint32_t due = telem_due(&t, now);
        assert_int_equal(due, ((now - 370000u) % 20000u) == 0u ? TELEM_GROUP_ODOM : 0u);
    }
    assert_int_equal(telem_due(&t, 450000u), TELEM_GROUP_HEARTBEAT | TELEM_GROUP_ODOM);
}

static void test_telem_due_exactly_one_period_late_resyncs(void **state)
{
    (void)state;
    telem_t t;
    telem_init(&t, 0u, 20u, 100u);
    assert_int_equal(telem_due(&t, 0u), TELEM_GROUP_HEARTBEAT);
    /* Heartbeat due at 100 ms, step at 200 ms: one send, next at 300 ms
     * (not a second send at the following step). */
    assert_true(telem_due(&t, 200000u) & TELEM_GROUP_HEARTBEAT);
    assert_false(telem_due(&t, 201000u) & TELEM_GROUP_HEARTBEAT);
    assert_false(telem_due(&t, 299000u) & TELEM_GROUP_HEARTBEAT);
    assert_true(telem_due(&t, 300000u) & TELEM_GROUP_HEARTBEAT);
}

static void test_telem_set_heartbeat_period_shorter_applies_from_last_send(void **state)
{
    (void)state;
    telem_t t;
    telem_init(&t, 0u, 20u, 100u);
    uint32_t sends[8];
    uint32_t n = 0u;
    for (uint32_t now = 0u; now <= 400000u && n < 8u; now += STEP_US) {
        if (now == 130000u) {
            telem_set_heartbeat_period(&t, 50u); /* last send at 100 ms */
        }
        if (telem_due(&t, now) & TELEM_DUE_HEARTBEAT) {
            sends[n++] = now;
        }
    }
    const uint32_t want[8] = {0u, 100000u, 150000u, 200000u, 250000u, 300000u, 350000u, 400000u};
    assert_int_equal(n, 8u);
    assert_memory_equal(sends, want, sizeof want);
}

static void test_telem_set_odom_period_past_deadline_sends_now_then_new_grid(void **state)
{
    (void)state;
    telem_t t;
    telem_init(&t, 0u, 100u, 1000u); /* odom at 50, 150, ... */
    for (uint32_t now = 0u; now < 180000u; now += STEP_US) {
        (void)telem_due(&t, now);
    }
    /* Last odom send at 150 ms; at 180 ms switch to 10 ms: 150 + 10 = 160 is
     * past, so it goes out at the next step and re-grids from there. */
    telem_set_odom_period(&t, 10u);
    assert_true(telem_due(&t, 180000u) & TELEM_DUE_ODOM_POSE);
    for (uint32_t now = 181000u; now < 190000u; now += STEP_US) {
        assert_false(telem_due(&t, now) & TELEM_DUE_ODOM_POSE);
    }
    assert_true(telem_due(&t, 190000u) & TELEM_DUE_ODOM_POSE);
}

static void test_telem_set_odom_period_longer_exact(void **state)
{
    (void)state;
    telem_t t;
    telem_init(&t, 0u, 20u, 100u); /* odom at 10, 30, 50 */
    uint32_t sends[6];
    uint32_t n = 0u;
    for (uint32_t now = 0u; now <= 400000u && n < 6u; now += STEP_US) {
        if (now == 55000u) {
            telem_set_odom_period(&t, 100u); /* last send at 50 ms */
        }
        if (telem_due(&t, now) & TELEM_DUE_WHEEL_STATE) {
            sends[n++] = now;
        }
    }
    const uint32_t want[6] = {10000u, 30000u, 50000u, 150000u, 250000u, 350000u};
    assert_int_equal(n, 6u);
    assert_memory_equal(sends, want, sizeof want);
}

static void test_telem_init_zero_period_clamps_to_one_ms(void **state)
{
    (void)state;
    telem_t t;
    telem_init(&t, 0u, 0u, 0u);
    uint32_t n_odom = 0u, n_hb = 0u;
    for (uint32_t now = 0u; now < 100000u; now += 500u) { /* 2 kHz steps */
        const uint32_t due = telem_due(&t, now);
        n_odom += (due & TELEM_DUE_ODOM_TWIST) != 0u;
        n_hb += (due & TELEM_DUE_HEARTBEAT) != 0u;
    }
    assert_int_equal(n_odom, 100u);
    assert_int_equal(n_hb, 100u);
}

static void test_telem_init_huge_period_clamps_to_max(void **state)
{
    (void)state;
    telem_t t;
    telem_init(&t, 0u, UINT32_MAX, UINT32_MAX);
    assert_int_equal(t.heartbeat.period_us, TELEM_PERIOD_MAX_MS * 1000u);
    assert_int_equal(t.odom.period_us, TELEM_PERIOD_MAX_MS * 1000u);
    assert_true(telem_due(&t, 0u) & TELEM_DUE_HEARTBEAT);
    assert_false(telem_due(&t, 999999999u) & TELEM_DUE_HEARTBEAT);
    assert_true(telem_due(&t, 1000000000u) & TELEM_DUE_HEARTBEAT);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_telem_due_default_periods_exact_over_long_run),
        cmocka_unit_test(test_telem_due_default_periods_never_share_a_step),
        cmocka_unit_test(test_telem_due_across_32bit_wrap_exact),
        cmocka_unit_test(test_telem_due_odd_periods_exact),
        cmocka_unit_test(test_telem_due_jittered_steps_keep_absolute_grid),
        cmocka_unit_test(test_telem_due_late_step_sends_once_then_resyncs),
        cmocka_unit_test(test_telem_due_exactly_one_period_late_resyncs),
        cmocka_unit_test(test_telem_set_heartbeat_period_shorter_applies_from_last_send),
        cmocka_unit_test(test_telem_set_odom_period_past_deadline_sends_now_then_new_grid),
        cmocka_unit_test(test_telem_set_odom_period_longer_exact),
        cmocka_unit_test(test_telem_init_zero_period_clamps_to_one_ms),
        cmocka_unit_test(test_telem_init_huge_period_clamps_to_max),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
