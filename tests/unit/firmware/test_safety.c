/*
 * test_safety.c - state machine, watchdog, faults and warnings (docs/firmware.md §2, §4,
 * §6): every transition, every fault's debounce, latch and clear, the
 * watchdog at exactly cmd_timeout across a 32-bit microsecond wrap.
 */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include <cmocka.h>

#include "safety.h"

#define STEP_US 1000u

static safety_t s;
static safety_cfg_t cfg;
static safety_inputs_t in;

/* Nominal: defaults of the parameters (4 A, 250 ms, STOP), a healthy 12 V
 * robot at rest. */
static int setup(void **state)
{
    (void)state;
    memset(&s, 0xA5, sizeof s);
    cfg.current_limit_ma = 4000;
    cfg.cmd_timeout_ms = 250;
    cfg.timeout_action = SAFETY_TIMEOUT_ACTION_STOP;
    /* the thresholds params_safety_cfg derives for a 9 V trip and a 2 ohm motor
     * (test_params checks the derivation) */
    cfg.undervoltage_trip_mv = 9000;
    cfg.undervoltage_clear_mv = 9500;
    cfg.drive_check_ma = 1500;
    cfg.drive_check_mv = 3000;
    memset(&in, 0, sizeof in);
    in.battery_mv = 12000;
    safety_init(&s, 0);
    return 0;
}

/* Step every STEP_US from t (inclusive) to t_end (exclusive); return t_end. */
static uint32_t run(uint32_t t, uint32_t duration_us)
{
    for (uint32_t k = 0; k < duration_us / STEP_US; k++) {
        safety_step(&s, &cfg, &in, t);
        t += STEP_US;
    }
    return t;
}

static void enable(uint32_t now)
{
    assert_true(safety_request_state(&s, SAFETY_REQUEST_ENABLE, now));
    assert_int_equal(safety_state(&s), SAFETY_STATE_ACTIVE);
}

/* ---------------------------------------------------------------- constants */

static void test_safety_constants_match_dbc(void **state)
{
    (void)state;
    assert_int_equal(SAFETY_STATE_BOOT, 0);
    assert_int_equal(SAFETY_STATE_IDLE, 1);
    assert_int_equal(SAFETY_STATE_ACTIVE, 2);
    assert_int_equal(SAFETY_STATE_FAULT, 3);
    assert_int_equal(SAFETY_STATE_ESTOP, 4);
    assert_int_equal(SAFETY_FAULT_OVERCURRENT_LEFT, 1);
    assert_int_equal(SAFETY_FAULT_OVERCURRENT_RIGHT, 2);
    assert_int_equal(SAFETY_FAULT_UNDERVOLTAGE, 4);
    assert_int_equal(SAFETY_FAULT_ENCODER_LEFT, 8);
    assert_int_equal(SAFETY_FAULT_ENCODER_RIGHT, 16);
    assert_int_equal(SAFETY_WARN_CMD_TIMEOUT, 1);
    assert_int_equal(SAFETY_WARN_NVM_DEFAULTS, 2);
    assert_int_equal(SAFETY_WARN_RX_OVERRUN, 4);
    assert_int_equal(SAFETY_REQUEST_DISABLE, 0);
    assert_int_equal(SAFETY_REQUEST_ENABLE, 1);
}

/* ---------------------------------------------------------------- transitions */

static void test_safety_init_idle_clean(void **state)
{
    (void)state;
    assert_int_equal(safety_state(&s), SAFETY_STATE_IDLE);
    assert_false(safety_motors_enabled(&s));
    assert_int_equal(safety_faults(&s), 0);
    assert_int_equal(safety_warnings(&s), 0);
    assert_int_equal(safety_watchdog_action(&s), SAFETY_WATCHDOG_NONE);
}

static void test_safety_request_state_enable_idle_active(void **state)
{
    (void)state;
    assert_true(safety_request_state(&s, SAFETY_REQUEST_ENABLE, 0));
    assert_int_equal(safety_state(&s), SAFETY_STATE_ACTIVE);
    assert_true(safety_motors_enabled(&s));
}

static void test_safety_request_state_disable_active_idle(void **state)
{
    (void)state;
    enable(0);
    assert_true(safety_request_state(&s, SAFETY_REQUEST_DISABLE, 5));
    assert_int_equal(safety_state(&s), SAFETY_STATE_IDLE);
    assert_false(safety_motors_enabled(&s));
}

static void test_safety_request_state_not_applicable_false_unchanged(void **state)
{
    (void)state;
    /* IDLE: DISABLE and unknown requests do not apply */
    assert_false(safety_request_state(&s, SAFETY_REQUEST_DISABLE, 0));
    assert_false(safety_request_state(&s, 3, 0));
    assert_false(safety_request_state(&s, 255, 0));
    assert_int_equal(safety_state(&s), SAFETY_STATE_IDLE);
    /* ACTIVE: ENABLE again does not apply */
    enable(0);
    assert_false(safety_request_state(&s, SAFETY_REQUEST_ENABLE, 0));
    assert_false(safety_request_state(&s, 2, 0));
    assert_int_equal(safety_state(&s), SAFETY_STATE_ACTIVE);
    /* ESTOP: neither leaves it */
    safety_estop(&s);
    assert_false(safety_request_state(&s, SAFETY_REQUEST_ENABLE, 0));
    assert_false(safety_request_state(&s, SAFETY_REQUEST_DISABLE, 0));
    assert_int_equal(safety_state(&s), SAFETY_STATE_ESTOP);
}

static void test_safety_request_state_calibrate_idle_only_then_done_idle(void **state)
{
    (void)state;
    assert_true(safety_request_state(&s, SAFETY_REQUEST_CALIBRATE, 0));
    assert_int_equal(safety_state(&s), SAFETY_STATE_CALIBRATING);
    assert_false(safety_motors_enabled(&s)); /* the calibration drives them, not the speed loop */
    assert_false(safety_request_state(&s, SAFETY_REQUEST_ENABLE, 0));
    assert_false(safety_request_state(&s, SAFETY_REQUEST_CALIBRATE, 0));
    safety_calibration_done(&s, true);
    assert_int_equal(safety_state(&s), SAFETY_STATE_IDLE);
    assert_true((safety_warnings(&s) & SAFETY_WARN_CALIBRATION_FAILED) != 0u);
    /* a new run drops the warning; DISABLE aborts it */
    assert_true(safety_request_state(&s, SAFETY_REQUEST_CALIBRATE, 0));
    assert_true((safety_warnings(&s) & SAFETY_WARN_CALIBRATION_FAILED) == 0u);
    assert_true(safety_request_state(&s, SAFETY_REQUEST_DISABLE, 0));
    assert_int_equal(safety_state(&s), SAFETY_STATE_IDLE);
    /* not from ACTIVE */
    enable(0);
    assert_false(safety_request_state(&s, SAFETY_REQUEST_CALIBRATE, 0));
    assert_int_equal(safety_state(&s), SAFETY_STATE_ACTIVE);
}

static void test_safety_step_fault_while_calibrating_goes_fault(void **state)
{
    (void)state;
    assert_true(safety_request_state(&s, SAFETY_REQUEST_CALIBRATE, 0));
    in.battery_mv = 8000;
    run(0, 60000);
    assert_int_equal(safety_state(&s), SAFETY_STATE_FAULT);
    safety_calibration_done(&s, false); /* the caller's abort: stays FAULT */
    assert_int_equal(safety_state(&s), SAFETY_STATE_FAULT);
}

static void test_safety_request_state_in_fault_false_unchanged(void **state)
{
    (void)state;
    in.battery_mv = 8000;
    run(0, 60000);
    assert_int_equal(safety_state(&s), SAFETY_STATE_FAULT);
    assert_false(safety_request_state(&s, SAFETY_REQUEST_ENABLE, 60000));
    assert_false(safety_request_state(&s, SAFETY_REQUEST_DISABLE, 60000));
    assert_int_equal(safety_state(&s), SAFETY_STATE_FAULT);
}

static void test_safety_estop_any_state_estop_motors_off(void **state)
{
    (void)state;
    /* from IDLE */
    safety_estop(&s);
    assert_int_equal(safety_state(&s), SAFETY_STATE_ESTOP);
    assert_false(safety_motors_enabled(&s));
    /* from ACTIVE: motors off at once, before any step */
    assert_true(safety_clear_faults(&s));
    enable(0);
    assert_true(safety_motors_enabled(&s));
    safety_estop(&s);
    assert_false(safety_motors_enabled(&s));
    assert_int_equal(safety_state(&s), SAFETY_STATE_ESTOP);
    /* from ESTOP */
    safety_estop(&s);
    assert_int_equal(safety_state(&s), SAFETY_STATE_ESTOP);
    /* from FAULT */
    assert_true(safety_clear_faults(&s));
    in.battery_mv = 8000;
    uint32_t t = run(0, 60000);
    assert_int_equal(safety_state(&s), SAFETY_STATE_FAULT);
    safety_estop(&s);
    assert_int_equal(safety_state(&s), SAFETY_STATE_ESTOP);
    /* the fault stays latched under the ESTOP */
    assert_int_equal(safety_faults(&s), SAFETY_FAULT_UNDERVOLTAGE);
    run(t, 10000);
    assert_int_equal(safety_state(&s), SAFETY_STATE_ESTOP);
}

static void test_safety_clear_faults_estop_no_fault_idle(void **state)
{
    (void)state;
    safety_estop(&s);
    run(0, 5000); /* ESTOP holds across steps */
    assert_int_equal(safety_state(&s), SAFETY_STATE_ESTOP);
    assert_true(safety_clear_faults(&s));
    assert_int_equal(safety_state(&s), SAFETY_STATE_IDLE);
}

static void test_safety_clear_faults_idle_active_false_unchanged(void **state)
{
    (void)state;
    assert_false(safety_clear_faults(&s));
    assert_int_equal(safety_state(&s), SAFETY_STATE_IDLE);
    enable(0);
    assert_false(safety_clear_faults(&s));
    assert_int_equal(safety_state(&s), SAFETY_STATE_ACTIVE);
}

static void test_safety_estop_with_fault_cause_present_clear_to_fault(void **state)
{
    (void)state;
    in.battery_mv = 8000;
    uint32_t t = run(0, 60000);
    safety_estop(&s);
    /* battery still low: the ESTOP is cleared, the fault is not */
    assert_true(safety_clear_faults(&s));
    assert_int_equal(safety_state(&s), SAFETY_STATE_FAULT);
    assert_int_equal(safety_faults(&s), SAFETY_FAULT_UNDERVOLTAGE);
    in.battery_mv = 12000;
    run(t, STEP_US);
    assert_true(safety_clear_faults(&s));
    assert_int_equal(safety_state(&s), SAFETY_STATE_IDLE);
    assert_int_equal(safety_faults(&s), 0);
}

static void test_safety_step_fault_in_estop_latches_stays_estop(void **state)
{
    (void)state;
    safety_estop(&s);
    in.current_ma[1] = 7000;
    uint32_t t = run(0, 20000);
    assert_int_equal(safety_state(&s), SAFETY_STATE_ESTOP);
    assert_int_equal(safety_faults(&s), SAFETY_FAULT_OVERCURRENT_RIGHT);
    in.current_ma[1] = 0;
    run(t, STEP_US);
    assert_true(safety_clear_faults(&s));
    assert_int_equal(safety_state(&s), SAFETY_STATE_FAULT); /* the ESTOP left; the test next */
    assert_int_equal(safety_proof_wanted(&s), SAFETY_FAULT_OVERCURRENT_RIGHT);
    safety_proof_done(&s, SAFETY_FAULT_OVERCURRENT_RIGHT, 0);
    assert_int_equal(safety_state(&s), SAFETY_STATE_IDLE);
}

/* ---------------------------------------------------------------- over-current */

/* The condition starts at t0 and holds: the fault latches at the step at
 * t0 + debounce, not at the step before. Returns the latch time. */
static uint32_t latch_at_debounce(uint32_t t0, uint32_t debounce_us, uint8_t bit)
{
    uint32_t t = run(t0, debounce_us); /* steps t0 .. t0 + debounce - 1 ms */
    assert_int_equal(safety_faults(&s) & bit, 0);
    safety_step(&s, &cfg, &in, t);     /* t0 + debounce */
    assert_int_equal(safety_faults(&s), bit);
    assert_int_equal(safety_state(&s), SAFETY_STATE_FAULT);
    assert_false(safety_motors_enabled(&s));
    return t;
}

static void overcurrent_side(int side, int32_t current_ma, uint8_t bit)
{
    enable(0);
    in.current_ma[side] = current_ma;
    uint32_t t = latch_at_debounce(1000, SAFETY_OVERCURRENT_DEBOUNCE_US, bit);
    /* still over: no clear */
    t += STEP_US;
    safety_step(&s, &cfg, &in, t);
    assert_true(safety_clear_faults(&s));
    assert_int_equal(safety_faults(&s), bit);
    assert_int_equal(safety_state(&s), SAFETY_STATE_FAULT);
    assert_int_equal(safety_proof_wanted(&s), 0); /* a cause read at rest: no test */
    /* still latched after the current is gone */
    in.current_ma[side] = 0;
    t = run(t + STEP_US, 100000);
    assert_int_equal(safety_faults(&s), bit);
    assert_int_equal(safety_state(&s), SAFETY_STATE_FAULT);
    /* defect 15 (issue 22): 0 A with the motors off proves nothing; CLEAR_FAULTS
     * asks for the pulse test, whose verdict decides */
    assert_true(safety_clear_faults(&s));
    assert_int_equal(safety_faults(&s), bit);
    assert_int_equal(safety_state(&s), SAFETY_STATE_FAULT);
    assert_int_equal(safety_proof_wanted(&s), bit);
    safety_proof_done(&s, 0, bit);
    assert_int_equal(safety_faults(&s), bit);
    assert_true(safety_warnings(&s) & SAFETY_WARN_CLEAR_REFUSED);
    assert_true(safety_clear_faults(&s));
    safety_proof_done(&s, safety_proof_wanted(&s), 0);
    assert_int_equal(safety_faults(&s), 0);
    assert_int_equal(safety_state(&s), SAFETY_STATE_IDLE);
    (void)t;
}

static void test_safety_step_overcurrent_left_latch_clear(void **state)
{
    (void)state;
    overcurrent_side(0, 6001, SAFETY_FAULT_OVERCURRENT_LEFT);
}

static void test_safety_step_overcurrent_right_negative_latch_clear(void **state)
{
    (void)state;
    overcurrent_side(1, -6001, SAFETY_FAULT_OVERCURRENT_RIGHT);
}

static void test_safety_step_overcurrent_at_trip_no_fault(void **state)
{
    (void)state;
    /* trip is 1.5 x 4 A = 6 A, strictly above */
    enable(0);
    in.current_ma[0] = 6000;
    in.current_ma[1] = -6000;
    run(0, 1000000);
    assert_int_equal(safety_faults(&s), 0);
    assert_int_equal(safety_state(&s), SAFETY_STATE_ACTIVE);
}

static void test_safety_step_overcurrent_interrupted_restarts_debounce(void **state)
{
    (void)state;
    enable(0);
    in.current_ma[0] = 8000;
    uint32_t t = run(0, SAFETY_OVERCURRENT_DEBOUNCE_US - STEP_US); /* 9 steps */
    in.current_ma[0] = 100; /* one sample below */
    safety_step(&s, &cfg, &in, t);
    t += STEP_US;
    in.current_ma[0] = 8000;
    t = latch_at_debounce(t, SAFETY_OVERCURRENT_DEBOUNCE_US, SAFETY_FAULT_OVERCURRENT_LEFT);
    (void)t;
}

static void test_safety_step_overcurrent_limit_scales_trip(void **state)
{
    (void)state;
    cfg.current_limit_ma = 2000; /* trip 3 A */
    in.current_ma[1] = 3000;
    run(0, 100000);
    assert_int_equal(safety_faults(&s), 0);
    in.current_ma[1] = 3001;
    latch_at_debounce(100000, SAFETY_OVERCURRENT_DEBOUNCE_US, SAFETY_FAULT_OVERCURRENT_RIGHT);
}

static void test_safety_step_overcurrent_limit_off_fixed_trip(void **state)
{
    (void)state;
    cfg.current_limit_ma = 0; /* limiter off: the absolute trip */
    in.current_ma[0] = SAFETY_OVERCURRENT_TRIP_MAX_MA;
    run(0, 100000);
    assert_int_equal(safety_faults(&s), 0);
    in.current_ma[0] = INT32_MIN; /* no overflow taking |i| */
    latch_at_debounce(100000, SAFETY_OVERCURRENT_DEBOUNCE_US, SAFETY_FAULT_OVERCURRENT_LEFT);
}

static void test_safety_step_overcurrent_high_limit_capped_trip(void **state)
{
    (void)state;
    cfg.current_limit_ma = 150000; /* 1.5 x = 225 A, capped at the absolute trip */
    in.current_ma[0] = SAFETY_OVERCURRENT_TRIP_MAX_MA + 1;
    latch_at_debounce(0, SAFETY_OVERCURRENT_DEBOUNCE_US, SAFETY_FAULT_OVERCURRENT_LEFT);
}

static void test_safety_step_overcurrent_across_time_wrap_exact(void **state)
{
    (void)state;
    uint32_t t0 = 0xFFFFFFFFu - 4500u; /* the debounce spans the wrap */
    safety_init(&s, t0);
    in.current_ma[0] = 9000;
    latch_at_debounce(t0, SAFETY_OVERCURRENT_DEBOUNCE_US, SAFETY_FAULT_OVERCURRENT_LEFT);
}

/* ---------------------------------------------------------------- under-voltage */

static void test_safety_step_undervoltage_latch_clear_hysteresis(void **state)
{
    (void)state;
    enable(0);
    in.battery_mv = 9000; /* at the threshold: fine */
    uint32_t t = run(0, 200000);
    assert_int_equal(safety_faults(&s), 0);
    in.battery_mv = 8999;
    t = latch_at_debounce(t, SAFETY_UNDERVOLTAGE_DEBOUNCE_US, SAFETY_FAULT_UNDERVOLTAGE);
    /* back above the trip but below 9.5 V: the cause is not gone */
    in.battery_mv = 9499;
    t = run(t + STEP_US, 10000);
    assert_true(safety_clear_faults(&s));
    assert_int_equal(safety_faults(&s), SAFETY_FAULT_UNDERVOLTAGE);
    assert_int_equal(safety_state(&s), SAFETY_STATE_FAULT);
    in.battery_mv = 9500;
    run(t, STEP_US);
    assert_true(safety_clear_faults(&s));
    assert_int_equal(safety_faults(&s), 0);
    assert_int_equal(safety_state(&s), SAFETY_STATE_IDLE);
}

static void test_safety_step_undervoltage_short_dip_no_fault(void **state)
{
    (void)state;
    in.battery_mv = 5000;
    uint32_t t = run(0, SAFETY_UNDERVOLTAGE_DEBOUNCE_US); /* 50 steps: t0 .. t0+49 ms */
    in.battery_mv = 12000;
    run(t, 100000);
    assert_int_equal(safety_faults(&s), 0);
    assert_int_equal(safety_state(&s), SAFETY_STATE_IDLE);
}

static void test_safety_step_undervoltage_in_idle_latches(void **state)
{
    (void)state;
    in.battery_mv = 0;
    latch_at_debounce(0, SAFETY_UNDERVOLTAGE_DEBOUNCE_US, SAFETY_FAULT_UNDERVOLTAGE);
}

/* ---------------------------------------------------------------- encoder */

static void encoder_side(int side, int32_t mv, int32_t speed, uint8_t bit)
{
    enable(0);
    in.voltage_mv[side] = mv;
    in.speed_mrad_s[side] = speed;
    uint32_t t = latch_at_debounce(0, SAFETY_ENCODER_DEBOUNCE_US, bit);
    /* still driven and still (as the inputs say): no clear */
    t += STEP_US;
    safety_step(&s, &cfg, &in, t);
    assert_true(safety_clear_faults(&s));
    assert_int_equal(safety_faults(&s), bit);
    assert_int_equal(safety_proof_wanted(&s), bit);
    /* motors off: the cause cannot be seen; CLEAR_FAULTS alone keeps it latched */
    in.voltage_mv[side] = 0;
    safety_step(&s, &cfg, &in, t + STEP_US);
    assert_true(safety_clear_faults(&s));
    assert_int_equal(safety_faults(&s), bit);
    assert_int_equal(safety_state(&s), SAFETY_STATE_FAULT);
    assert_int_equal(safety_proof_wanted(&s), bit);
    assert_int_equal(safety_proof_wanted(&s), 0); /* taken once */
    /* the test failed: latched, and the heartbeat says why */
    safety_proof_done(&s, 0, bit);
    assert_int_equal(safety_faults(&s), bit);
    assert_int_equal(safety_state(&s), SAFETY_STATE_FAULT);
    assert_true(safety_warnings(&s) & SAFETY_WARN_CLEAR_REFUSED);
    /* again, and it passes: cleared, IDLE, the warning gone */
    assert_true(safety_clear_faults(&s));
    assert_false(safety_warnings(&s) & SAFETY_WARN_CLEAR_REFUSED);
    safety_proof_done(&s, safety_proof_wanted(&s), 0);
    assert_int_equal(safety_faults(&s), 0);
    assert_int_equal(safety_state(&s), SAFETY_STATE_IDLE);
}

static void test_safety_step_encoder_left_stalled_latch_clear(void **state)
{
    (void)state;
    encoder_side(0, 3001, 0, SAFETY_FAULT_ENCODER_LEFT);
}

static void test_safety_step_encoder_right_reverse_latch_clear(void **state)
{
    (void)state;
    encoder_side(1, -12000, -299, SAFETY_FAULT_ENCODER_RIGHT);
}

static void test_safety_step_encoder_below_thresholds_no_fault(void **state)
{
    (void)state;
    enable(0);
    in.voltage_mv[0] = 3000;   /* not above 3 V */
    in.speed_mrad_s[0] = 0;
    in.voltage_mv[1] = 12000;  /* driven, but turning at 0.3 rad/s */
    in.speed_mrad_s[1] = -300;
    run(0, 1000000);
    assert_int_equal(safety_faults(&s), 0);
    assert_int_equal(safety_state(&s), SAFETY_STATE_ACTIVE);
}

static void test_safety_step_open_circuit_while_turning_latches_encoder(void **state)
{
    (void)state;
    /* turning fast (no "still"), 4 A expected, 0.1 A flowing: an open lead */
    enable(0);
    in.voltage_mv[1] = 12000;
    in.speed_mrad_s[1] = 20000;
    in.expected_ma[1] = 4000;
    in.current_ma[1] = 100;
    uint32_t t = latch_at_debounce(0, SAFETY_ENCODER_DEBOUNCE_US, SAFETY_FAULT_ENCODER_RIGHT);
    /* motors off: nothing expected any more, the cause is gone */
    in.voltage_mv[1] = 0;
    in.expected_ma[1] = 0;
    safety_step(&s, &cfg, &in, t + STEP_US);
    assert_true(safety_clear_faults(&s));
    assert_int_equal(safety_faults(&s), SAFETY_FAULT_ENCODER_RIGHT); /* only a test clears it */
    safety_proof_done(&s, safety_proof_wanted(&s), 0);
    assert_int_equal(safety_faults(&s), 0);
}

static void test_safety_step_open_circuit_current_flowing_or_little_expected_no_fault(void **state)
{
    (void)state;
    enable(0);
    in.voltage_mv[0] = in.voltage_mv[1] = 12000;
    in.speed_mrad_s[0] = in.speed_mrad_s[1] = 20000;
    in.expected_ma[0] = 4000;  /* a tenth of it flows: healthy enough */
    in.current_ma[0] = 400;
    in.expected_ma[1] = (int32_t)cfg.drive_check_ma; /* not above the threshold */
    in.current_ma[1] = 0;
    run(0, 1000000);
    assert_int_equal(safety_faults(&s), 0);
}

static void test_safety_clear_faults_relatch_needs_full_debounce(void **state)
{
    (void)state;
    enable(0);
    in.current_ma[0] = 7000;
    uint32_t t = latch_at_debounce(0, SAFETY_OVERCURRENT_DEBOUNCE_US,
                                   SAFETY_FAULT_OVERCURRENT_LEFT);
    in.current_ma[0] = 0;
    t = run(t + STEP_US, STEP_US);
    assert_true(safety_clear_faults(&s));
    safety_proof_done(&s, safety_proof_wanted(&s), 0);
    enable(t);
    in.current_ma[0] = 7000;
    latch_at_debounce(t, SAFETY_OVERCURRENT_DEBOUNCE_US, SAFETY_FAULT_OVERCURRENT_LEFT);
}

static void test_safety_clear_faults_clears_only_gone_causes(void **state)
{
    (void)state;
    enable(0);
    in.current_ma[0] = 7000;
    in.battery_mv = 8000;
    uint32_t t = run(0, 60000);
    assert_int_equal(safety_faults(&s),
                     SAFETY_FAULT_OVERCURRENT_LEFT | SAFETY_FAULT_UNDERVOLTAGE);
    in.current_ma[0] = 0;
    t = run(t, STEP_US);
    assert_true(safety_clear_faults(&s));
    /* the battery is still low; the over-current waits for its test */
    assert_int_equal(safety_faults(&s), SAFETY_FAULT_OVERCURRENT_LEFT | SAFETY_FAULT_UNDERVOLTAGE);
    assert_int_equal(safety_proof_wanted(&s), SAFETY_FAULT_OVERCURRENT_LEFT);
    safety_proof_done(&s, SAFETY_FAULT_OVERCURRENT_LEFT, 0);
    assert_int_equal(safety_faults(&s), SAFETY_FAULT_UNDERVOLTAGE);
    assert_int_equal(safety_state(&s), SAFETY_STATE_FAULT);
    in.battery_mv = 12000;
    run(t, STEP_US);
    assert_true(safety_clear_faults(&s));
    assert_int_equal(safety_state(&s), SAFETY_STATE_IDLE);
}

/* ---------------------------------------------------------------- watchdog */

/* ENABLE (or the last feed) at t0: no expiry at t0 + timeout - 1 us or at the
 * last 1 ms step before, expiry exactly at t0 + timeout. */
static void watchdog_fires_exactly(uint32_t t0, uint32_t timeout_ms)
{
    uint32_t timeout_us = timeout_ms * 1000u;
    uint32_t t = run(t0, timeout_us); /* steps t0 .. t0 + timeout - 1 ms */
    safety_step(&s, &cfg, &in, t0 + timeout_us - 1u);
    assert_int_equal(safety_watchdog_action(&s), SAFETY_WATCHDOG_NONE);
    assert_int_equal(safety_warnings(&s) & SAFETY_WARN_CMD_TIMEOUT, 0);
    safety_step(&s, &cfg, &in, t);
    assert_int_equal(t, (uint32_t)(t0 + timeout_us));
    assert_int_not_equal(safety_watchdog_action(&s), SAFETY_WATCHDOG_NONE);
    assert_int_equal(safety_warnings(&s) & SAFETY_WARN_CMD_TIMEOUT, SAFETY_WARN_CMD_TIMEOUT);
}

static void test_safety_step_watchdog_exact_timeout_stop(void **state)
{
    (void)state;
    enable(0);
    watchdog_fires_exactly(0, 250);
    assert_int_equal(safety_watchdog_action(&s), SAFETY_WATCHDOG_STOP);
    /* a timeout is not a fault */
    assert_int_equal(safety_state(&s), SAFETY_STATE_ACTIVE);
    assert_int_equal(safety_faults(&s), 0);
}

static void test_safety_step_watchdog_across_time_wrap_exact(void **state)
{
    (void)state;
    uint32_t t0 = 0xFFFFFFFFu - 100000u; /* wraps 100.001 ms in */
    safety_init(&s, t0);
    enable(t0);
    watchdog_fires_exactly(t0, 250);
}

static void test_safety_feed_across_wrap_restarts_period(void **state)
{
    (void)state;
    uint32_t t0 = 0xFFFFFFFFu - 200000u;
    safety_init(&s, t0);
    enable(t0);
    uint32_t t = run(t0, 240000);
    safety_feed(&s, t); /* just past the wrap */
    watchdog_fires_exactly(t, 250);
    /* the next motion command clears it */
    safety_feed(&s, t + 250000u);
    assert_int_equal(safety_watchdog_action(&s), SAFETY_WATCHDOG_NONE);
    assert_int_equal(safety_warnings(&s) & SAFETY_WARN_CMD_TIMEOUT, 0);
    watchdog_fires_exactly(t + 250000u, 250);
}

static void test_safety_step_watchdog_coast_action(void **state)
{
    (void)state;
    cfg.timeout_action = SAFETY_TIMEOUT_ACTION_COAST;
    enable(1000);
    watchdog_fires_exactly(1000, 250);
    assert_int_equal(safety_watchdog_action(&s), SAFETY_WATCHDOG_COAST);
    /* a parameter write takes effect at the next step */
    cfg.timeout_action = SAFETY_TIMEOUT_ACTION_STOP;
    safety_step(&s, &cfg, &in, 252000);
    assert_int_equal(safety_watchdog_action(&s), SAFETY_WATCHDOG_STOP);
}

static void test_safety_step_watchdog_fed_no_timeout(void **state)
{
    (void)state;
    enable(0);
    uint32_t t = 0;
    for (int k = 0; k < 40; k++) {
        t = run(t, 200000);
        safety_feed(&s, t);
    }
    assert_int_equal(safety_watchdog_action(&s), SAFETY_WATCHDOG_NONE);
    assert_int_equal(safety_warnings(&s), 0);
}

static void test_safety_step_watchdog_zero_timeout_off(void **state)
{
    (void)state;
    cfg.cmd_timeout_ms = 0;
    enable(0);
    uint32_t t = run(0, 120000000u); /* two minutes, no motion command */
    assert_int_equal(safety_watchdog_action(&s), SAFETY_WATCHDOG_NONE);
    assert_int_equal(safety_warnings(&s), 0);
    /* switched on: a full period from the switch, not expired at once */
    cfg.cmd_timeout_ms = 100;
    watchdog_fires_exactly(t, 100);
}

static void test_safety_step_watchdog_max_timeout_exact(void **state)
{
    (void)state;
    cfg.cmd_timeout_ms = 60000;
    uint32_t t0 = 0xFFFFFFFFu - 30000000u;
    safety_init(&s, t0);
    enable(t0);
    watchdog_fires_exactly(t0, 60000);
}

static void test_safety_step_watchdog_idle_never_fires(void **state)
{
    (void)state;
    run(0, 2000000);
    assert_int_equal(safety_warnings(&s), 0);
    assert_int_equal(safety_watchdog_action(&s), SAFETY_WATCHDOG_NONE);
}

static void test_safety_step_watchdog_warning_until_motion_or_enable(void **state)
{
    (void)state;
    enable(0);
    watchdog_fires_exactly(0, 250);
    /* DISABLE: motors off, the warning says why the robot stopped */
    assert_true(safety_request_state(&s, SAFETY_REQUEST_DISABLE, 260000));
    run(261000, 10000);
    assert_int_equal(safety_warnings(&s), SAFETY_WARN_CMD_TIMEOUT);
    assert_int_equal(safety_watchdog_action(&s), SAFETY_WATCHDOG_NONE);
    /* a new ACTIVE session starts with a fresh period */
    enable(300000);
    assert_int_equal(safety_warnings(&s), 0);
    watchdog_fires_exactly(300000, 250);
}

static void test_safety_request_state_enable_rearms_watchdog(void **state)
{
    (void)state;
    /* a long IDLE does not count against the first ACTIVE period */
    uint32_t t = run(0, 5000000);
    enable(t);
    watchdog_fires_exactly(t, 250);
}

/* ---------------------------------------------------------------- warnings */

static void test_safety_note_rx_overrun_until_heartbeat(void **state)
{
    (void)state;
    safety_note_rx_overrun(&s);
    run(0, 5000);
    assert_int_equal(safety_warnings(&s), SAFETY_WARN_RX_OVERRUN);
    safety_heartbeat_sent(&s);
    assert_int_equal(safety_warnings(&s), 0);
}

static void test_safety_set_nvm_defaults_live(void **state)
{
    (void)state;
    safety_set_nvm_defaults(&s, true);
    assert_int_equal(safety_warnings(&s), SAFETY_WARN_NVM_DEFAULTS);
    safety_heartbeat_sent(&s); /* not cleared by a heartbeat */
    assert_int_equal(safety_warnings(&s), SAFETY_WARN_NVM_DEFAULTS);
    safety_note_rx_overrun(&s);
    assert_int_equal(safety_warnings(&s), SAFETY_WARN_NVM_DEFAULTS | SAFETY_WARN_RX_OVERRUN);
    safety_set_nvm_defaults(&s, false);
    assert_int_equal(safety_warnings(&s), SAFETY_WARN_RX_OVERRUN);
}

int main(void)
{
#define T(f) cmocka_unit_test_setup_teardown(f, setup, NULL)
    const struct CMUnitTest tests[] = {
        T(test_safety_constants_match_dbc),
        T(test_safety_init_idle_clean),
        T(test_safety_request_state_enable_idle_active),
        T(test_safety_request_state_disable_active_idle),
        T(test_safety_request_state_not_applicable_false_unchanged),
        T(test_safety_request_state_in_fault_false_unchanged),
        T(test_safety_request_state_calibrate_idle_only_then_done_idle),
        T(test_safety_step_fault_while_calibrating_goes_fault),
        T(test_safety_estop_any_state_estop_motors_off),
        T(test_safety_clear_faults_estop_no_fault_idle),
        T(test_safety_clear_faults_idle_active_false_unchanged),
        T(test_safety_estop_with_fault_cause_present_clear_to_fault),
        T(test_safety_step_fault_in_estop_latches_stays_estop),
        T(test_safety_step_overcurrent_left_latch_clear),
        T(test_safety_step_overcurrent_right_negative_latch_clear),
        T(test_safety_step_overcurrent_at_trip_no_fault),
        T(test_safety_step_overcurrent_interrupted_restarts_debounce),
        T(test_safety_step_overcurrent_limit_scales_trip),
        T(test_safety_step_overcurrent_limit_off_fixed_trip),
        T(test_safety_step_overcurrent_high_limit_capped_trip),
        T(test_safety_step_overcurrent_across_time_wrap_exact),
        T(test_safety_step_undervoltage_latch_clear_hysteresis),
        T(test_safety_step_undervoltage_short_dip_no_fault),
        T(test_safety_step_undervoltage_in_idle_latches),
        T(test_safety_step_encoder_left_stalled_latch_clear),
        T(test_safety_step_encoder_right_reverse_latch_clear),
        T(test_safety_step_encoder_below_thresholds_no_fault),
        T(test_safety_step_open_circuit_while_turning_latches_encoder),
        T(test_safety_step_open_circuit_current_flowing_or_little_expected_no_fault),
        T(test_safety_clear_faults_relatch_needs_full_debounce),
        T(test_safety_clear_faults_clears_only_gone_causes),
        T(test_safety_step_watchdog_exact_timeout_stop),
        T(test_safety_step_watchdog_across_time_wrap_exact),
        T(test_safety_feed_across_wrap_restarts_period),
        T(test_safety_step_watchdog_coast_action),
        T(test_safety_step_watchdog_fed_no_timeout),
        T(test_safety_step_watchdog_zero_timeout_off),
        T(test_safety_step_watchdog_max_timeout_exact),
        T(test_safety_step_watchdog_idle_never_fires),
        T(test_safety_step_watchdog_warning_until_motion_or_enable),
        T(test_safety_request_state_enable_rearms_watchdog),
        T(test_safety_note_rx_overrun_until_heartbeat),
        T(test_safety_set_nvm_defaults_live),
    };
#undef T
    return cmocka_run_group_tests(tests, NULL, NULL);
}
