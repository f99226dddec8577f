/*
 * test_e2e.c - E2E protection (firmware/src/e2e.c, crc8 of crc.c) and its use
 * by the firmware (fw.c with e2e_mode CHECK) on the fake HAL.
 */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include <cmocka.h>

#include "crc.h"
#include "e2e.h"
#include "fake_hal.h"
#include "fw.h"

#define NODE 1u
#define ID(msg) ((uint16_t)((NODE << 5) | (msg)))
#define MSG_SET_STATE 0x02u
#define MSG_CMD_VELOCITY 0x04u
#define MSG_CMD_GOTO 0x06u

/* A CMD_VELOCITY frame, sealed: linear mm/s, angular 0, the counter, the CRC. */
static hal_can_frame_t velocity(int16_t mm_s, uint8_t counter)
{
    hal_can_frame_t f = { .id = ID(MSG_CMD_VELOCITY), .dlc = 6 };
    memset(f.data, 0, sizeof f.data);
    f.data[0] = (uint8_t)mm_s;
    f.data[1] = (uint8_t)((uint16_t)mm_s >> 8);
    f.data[4] = (uint8_t)(counter & E2E_COUNTER_MASK);
    f.data[5] = e2e_crc(f.id, f.data, 5);
    return f;
}

static void test_crc8_update_check_string_4b(void **state)
{
    (void)state;
    assert_int_equal(crc8_update(0, "123456789", 9), 0x4B);
    assert_int_equal(crc8_update(crc8_update(0, "1234", 4), "56789", 5), 0x4B);
}

/* docs/protocol.md's worked example: cansend vcan0 024#F401000001AA */
static void test_e2e_crc_docs_worked_example_aa(void **state)
{
    (void)state;
    const uint8_t d[5] = { 0xF4, 0x01, 0x00, 0x00, 0x01 };
    assert_int_equal(e2e_crc(0x024, d, 5), 0xAA);
}

/* Every single-bit error of the frame (payload and CRC byte: 48 bits) is caught. */
static void test_e2e_check_every_single_bit_error_rejected(void **state)
{
    (void)state;
    const hal_can_frame_t good = velocity(500, 3);
    for (unsigned bit = 0; bit < 8u * good.dlc; bit++) {
        e2e_rx_t rx = { .last = 2, .seen = true };
        hal_can_frame_t f = good;
        f.data[bit / 8] ^= (uint8_t)(1u << (bit % 8));
        assert_int_equal(e2e_check(&rx, &f, (uint8_t)(f.data[4] & 0x0F), 2, true), E2E_ERR_CRC);
        assert_int_equal(rx.last, 2); /* the reference stays */
    }
    e2e_rx_t rx = { .last = 2, .seen = true };
    assert_int_equal(e2e_check(&rx, &good, 3, 2, true), E2E_OK);
}

static void test_e2e_check_repeated_and_jumps_rejected(void **state)
{
    (void)state;
    e2e_rx_t rx = { 0 };
    hal_can_frame_t f = velocity(100, 14);
    assert_int_equal(e2e_check(&rx, &f, 14, 2, true), E2E_OK);        /* first: any counter */
    assert_int_equal(e2e_check(&rx, &f, 14, 2, true), E2E_ERR_REPEATED);
    f = velocity(100, 0);                                         /* 14 -> 0: delta 2, wraps */
    assert_int_equal(e2e_check(&rx, &f, 0, 2, true), E2E_OK);
    f = velocity(100, 3);                                         /* delta 3 > 2 */
    assert_int_equal(e2e_check(&rx, &f, 3, 2, true), E2E_ERR_JUMP);
    /* defect 6 (issue 22): after a loss, E2E_SYNC_FRAMES in-window frames
     * re-establish the sequence; only the last of them passes */
    f = velocity(100, 4);
    assert_int_equal(e2e_check(&rx, &f, 4, 2, true), E2E_ERR_SYNC);
    f = velocity(100, 4);
    assert_int_equal(e2e_check(&rx, &f, 4, 2, true), E2E_ERR_REPEATED);
    f = velocity(100, 5);
    assert_int_equal(e2e_check(&rx, &f, 5, 2, true), E2E_OK);
    f = velocity(100, 6);
    assert_int_equal(e2e_check(&rx, &f, 6, 2, true), E2E_OK);
    /* a replayed old frame (out of window) never resynchronises by itself */
    f = velocity(-900, 1);
    assert_int_equal(e2e_check(&rx, &f, 1, 2, true), E2E_ERR_JUMP);
    f = velocity(100, 7);
    assert_int_equal(e2e_check(&rx, &f, 7, 2, true), E2E_ERR_JUMP);
    f = velocity(100, 8);
    assert_int_equal(e2e_check(&rx, &f, 8, 2, true), E2E_ERR_SYNC);
    f = velocity(100, 9);
    assert_int_equal(e2e_check(&rx, &f, 9, 2, true), E2E_OK);
    /* COUNTER only (CMD_GOTO): no CRC to check */
    e2e_rx_t g = { 0 };
    f.data[5] ^= 0xFF;
    assert_int_equal(e2e_check(&g, &f, 9, 2, false), E2E_OK);
    assert_int_equal(e2e_check(&g, &f, 9, 2, false), E2E_ERR_REPEATED);
    for (uint8_t d = 1; d <= 14; d++) { /* the limit is the parameter */
        e2e_rx_t r2 = { .last = 5, .seen = true };
        f = velocity(100, (uint8_t)(5 + d));
        assert_int_equal(e2e_check(&r2, &f, (uint8_t)((5 + d) & 0x0F), 7, true),
                         d <= 7 ? E2E_OK : E2E_ERR_JUMP);
    }
}

/* ---------------------------------------------------------------- fw with CHECK */

typedef struct {
    hal_t hal;
    fw_t fw;
    uint32_t now_us;
} rig_t;

static int setup(void **state)
{
    static rig_t rig;
    memset(&rig, 0, sizeof rig);
    fake_hal_init(&rig.hal);
    fw_init(&rig.fw, &rig.hal, 0, 0);
    assert_int_equal(params_set(&rig.fw.params, PARAM_E2E_MODE, PARAM_E2E_MODE_CHECK,
                                SAFETY_STATE_IDLE), PARAM_STATUS_OK);
    *state = &rig;
    return 0;
}

static void step(rig_t *r, int n)
{
    for (int i = 0; i < n; i++) {
        r->now_us += FW_STEP_PERIOD_US;
        fw_step(&r->fw, r->now_us);
    }
}

static void rx(rig_t *r, const hal_can_frame_t *f)
{
    fw_can_rx_isr(&r->fw, f);
}

static hal_can_frame_t set_state(uint8_t request, uint8_t counter)
{
    hal_can_frame_t f = { .id = ID(MSG_SET_STATE), .dlc = 3, .data = { request, counter } };
    f.data[2] = e2e_crc(f.id, f.data, 2);
    return f;
}

static void test_fw_step_e2e_check_bad_frames_change_nothing(void **state)
{
    rig_t *r = *state;
    hal_can_frame_t en = set_state(1, 0);
    en.data[1] ^= 0x20; /* a reserved bit flipped: the CRC no longer matches */
    rx(r, &en);
    step(r, 1);
    assert_int_equal(safety_state(&r->fw.safety), SAFETY_STATE_IDLE);
    assert_true(safety_warnings(&r->fw.safety) & SAFETY_WARN_E2E_ERROR);
    assert_int_equal(r->fw.rx_errors, 1);
    en = set_state(1, 1);
    rx(r, &en);
    step(r, 1);
    assert_int_equal(safety_state(&r->fw.safety), SAFETY_STATE_ACTIVE);
    assert_false(safety_warnings(&r->fw.safety) & SAFETY_WARN_E2E_ERROR);

    hal_can_frame_t v = velocity(500, 9);
    rx(r, &v);
    step(r, 1);
    uint32_t fed = r->fw.safety.wd_last_feed_us;
    assert_int_equal(r->fw.target.v_m_s, FX_Q16(1, 2));
    /* repeated, jump, bad CRC: none moves the target or feeds the watchdog */
    hal_can_frame_t bad[3] = { velocity(-500, 9), velocity(-500, 13), velocity(-500, 10) };
    bad[2].data[1] ^= 0x40;
    for (int k = 0; k < 3; k++) {
        rx(r, &bad[k]);
        step(r, 1);
        assert_int_equal(r->fw.target.v_m_s, FX_Q16(1, 2));
        assert_int_equal(r->fw.safety.wd_last_feed_us, fed);
        assert_true(safety_warnings(&r->fw.safety) & SAFETY_WARN_E2E_ERROR);
    }
    assert_int_equal(r->fw.rx_errors, 4);
}

static void test_fw_step_e2e_off_unsealed_frames_obeyed(void **state)
{
    rig_t *r = *state;
    assert_int_equal(params_set(&r->fw.params, PARAM_E2E_MODE, PARAM_E2E_MODE_OFF,
                                SAFETY_STATE_IDLE), PARAM_STATUS_OK);
    hal_can_frame_t en = { .id = ID(MSG_SET_STATE), .dlc = 3, .data = { 1 } }; /* cansend 022#010000 */
    rx(r, &en);
    rx(r, &en);
    step(r, 1);
    assert_int_equal(safety_state(&r->fw.safety), SAFETY_STATE_ACTIVE);
    assert_int_equal(r->fw.rx_errors, 1); /* the second ENABLE: ACTIVE already */
}

static hal_can_frame_t goal(int16_t x_mm, uint8_t id, uint8_t flags, uint8_t counter)
{
    hal_can_frame_t f = { .id = ID(MSG_CMD_GOTO), .dlc = 8,
                          .data = { (uint8_t)x_mm, (uint8_t)((uint16_t)x_mm >> 8), 0, 0, 0, 0, id,
                                    (uint8_t)(flags | (counter & E2E_COUNTER_MASK) << 4) } };
    return f;
}

static void enable_checked(rig_t *r)
{
    hal_can_frame_t en = set_state(1, 0);
    rx(r, &en);
    step(r, 1);
    assert_int_equal(safety_state(&r->fw.safety), SAFETY_STATE_ACTIVE);
}

/* Defect 3 (issue 22): with CHECK, a path (each goal sent once, its own
 * counter) keeps every goal. */
static void test_fw_step_e2e_check_multi_goal_path_keeps_every_goal(void **state)
{
    rig_t *r = *state;
    enable_checked(r);
    for (uint8_t k = 0; k < 4; k++) {
        hal_can_frame_t g = goal((int16_t)(500 * (k + 1)), (uint8_t)(10 + k), k ? 1u : 0u, k);
        rx(r, &g);
    }
    step(r, 1);
    assert_int_equal(r->fw.go.count, 4);
    assert_int_equal(r->fw.rx_errors, 0);
}

/* Defect 4 (issue 22): with CHECK, a frozen CMD_GOTO frame (the same counter)
 * repeated forever is never fresh: it feeds nothing and the watchdog stops
 * the robot cmd_timeout after the last fresh frame. */
static void test_fw_step_e2e_check_frozen_goto_never_feeds_watchdog(void **state)
{
    rig_t *r = *state;
    /* 100 ms: the watchdog acts before the still wheels (no plant here) latch ENCODER_* */
    assert_int_equal(params_set(&r->fw.params, PARAM_CMD_TIMEOUT, 100, SAFETY_STATE_IDLE), PARAM_STATUS_OK);
    params_safety_cfg(&r->fw.params, &r->fw.safety_cfg);
    enable_checked(r);
    hal_can_frame_t g = goal(3000, 7, 0, 5);
    rx(r, &g);
    step(r, 1);
    assert_true(goto_engaged(&r->fw.go));
    uint32_t fed = r->fw.safety.wd_last_feed_us;
    for (int i = 0; i < 300; i++) { /* 50 Hz for 3 s */
        rx(r, &g);
        step(r, 20);
        assert_int_equal(r->fw.safety.wd_last_feed_us, fed);
    }
    assert_true(safety_warnings(&r->fw.safety) & SAFETY_WARN_CMD_TIMEOUT);
    assert_int_equal(r->fw.target.v_m_s, 0);
    /* the live host's repeat (a new counter) feeds again */
    g = goal(3000, 7, 0, 6);
    rx(r, &g);
    step(r, 1);
    assert_false(safety_warnings(&r->fw.safety) & SAFETY_WARN_CMD_TIMEOUT);
}

/* Defect 5 (issue 22): a safe-direction command (DISABLE, ESTOP) is never
 * refused for freshness: a second sender's DISABLE with a stale counter, or
 * even a bad CRC, takes effect. ENABLE with a stale counter does not. */
static void test_fw_step_e2e_check_disable_from_new_sender_obeyed(void **state)
{
    rig_t *r = *state;
    enable_checked(r); /* counter 0 taken */
    hal_can_frame_t dis = set_state(0, 0); /* a new sender, also starting at 0 */
    rx(r, &dis);
    step(r, 1);
    assert_int_equal(safety_state(&r->fw.safety), SAFETY_STATE_IDLE);
    hal_can_frame_t en = set_state(1, 0); /* ENABLE repeated: refused */
    rx(r, &en);
    step(r, 1);
    assert_int_equal(safety_state(&r->fw.safety), SAFETY_STATE_IDLE);
    en = set_state(1, 1);
    rx(r, &en);
    step(r, 1);
    assert_int_equal(safety_state(&r->fw.safety), SAFETY_STATE_ACTIVE);
    dis = set_state(0, 9);
    dis.data[2] ^= 0x5A; /* bad CRC: still a well-formed DISABLE */
    rx(r, &dis);
    step(r, 1);
    assert_int_equal(safety_state(&r->fw.safety), SAFETY_STATE_IDLE);
}

/* The ALIVE_COUNTERS frame reports where each sequence stands, so a new
 * sender starts one above it and is obeyed at once. */
static void test_fw_step_alive_counters_report_last_accepted(void **state)
{
    rig_t *r = *state;
    enable_checked(r);
    hal_can_frame_t v = velocity(100, 9);
    rx(r, &v);
    step(r, 200);
    const hal_can_frame_t *last = NULL;
    for (uint32_t i = 0; i < r->hal.can_log_count; i++)
        if (r->hal.can_log[i].id == ID(DDRIVE_CAN_ALIVE_COUNTERS_FRAME_ID & 0x1Fu))
            last = &r->hal.can_log[i];
    assert_non_null(last);
    struct ddrive_can_alive_counters_t m;
    assert_int_equal(ddrive_can_alive_counters_unpack(&m, last->data, last->dlc), 0);
    assert_int_equal(m.e2e_set_state, 0);
    assert_int_equal(m.e2e_cmd_velocity, 9);
    v = velocity(200, (uint8_t)(m.e2e_cmd_velocity + 1));
    rx(r, &v);
    step(r, 1);
    assert_int_equal(r->fw.target.v_m_s, FX_Q16(1, 5));
}

/* Defect 7 (issue 22): the protection parameters cannot change while ACTIVE,
 * and SET_POSE applies only with the motors off (the DBC's rules). */
static void test_fw_step_protection_params_and_set_pose_refused_while_active(void **state)
{
    rig_t *r = *state;
    enable_checked(r);
    const param_index_t locked[] = { PARAM_E2E_MODE, PARAM_E2E_MAX_DELTA, PARAM_CMD_TIMEOUT,
                                     PARAM_TIMEOUT_ACTION, PARAM_CURRENT_LIMIT, PARAM_UNDERVOLTAGE_TRIP };
    for (unsigned k = 0; k < sizeof locked / sizeof locked[0]; k++) {
        hal_can_frame_t w = { .id = ID(0x08), .dlc = 8, .data = { 1, (uint8_t)locked[k], 0, 0, 0, 0, 0, 0 } };
        rx(r, &w);
    }
    step(r, 1);
    assert_int_equal(r->fw.rx_errors, 6);
    assert_int_equal(params_get(&r->fw.params, PARAM_E2E_MODE), PARAM_E2E_MODE_CHECK);
    assert_int_equal(params_get(&r->fw.params, PARAM_CMD_TIMEOUT), PARAM_CMD_TIMEOUT_DEFAULT_RAW);
    hal_can_frame_t pose = { .id = ID(0x07), .dlc = 8, .data = { 0x10, 0x27, 0, 0, 0, 0, 0, 0 } };
    rx(r, &pose);
    step(r, 1);
    assert_int_equal(r->fw.rx_errors, 7);
    assert_int_equal(odom_get_pose(&r->fw.odom).x_m, 0);
    hal_can_frame_t dis = set_state(0, 1);
    rx(r, &dis);
    rx(r, &pose);
    step(r, 1);
    assert_int_equal(odom_get_pose(&r->fw.odom).x_m, FX_Q16(1, 1));
}

/* ---------------------------------------------------------------- CAN error states */

static void test_fw_step_bus_off_motors_off_same_step_then_recovers(void **state)
{
    rig_t *r = *state;
    hal_can_frame_t en = set_state(1, 0);
    rx(r, &en);
    step(r, 1);
    hal_can_frame_t v = velocity(500, 1);
    rx(r, &v);
    step(r, 5);
    assert_int_not_equal(r->hal.pwm_duty_q15[0], 0);
    r->hal.can_error_state = HAL_CAN_BUS_OFF;
    step(r, 1);
    assert_int_equal(r->hal.pwm_duty_q15[0], 0);
    assert_int_equal(r->hal.pwm_duty_q15[1], 0);
    assert_int_equal(safety_state(&r->fw.safety), SAFETY_STATE_IDLE);
    assert_true(safety_warnings(&r->fw.safety) & SAFETY_WARN_CAN_ERROR);
    step(r, 200);
    assert_true(r->fw.tx_dropped > 0); /* the heartbeats it could not send */
    r->hal.can_error_state = HAL_CAN_ERROR_ACTIVE;
    step(r, 101); /* a heartbeat went out: the warning drops */
    assert_false(safety_warnings(&r->fw.safety) & SAFETY_WARN_CAN_ERROR);
    en = set_state(1, 1);
    rx(r, &en);
    v = velocity(500, 2);
    rx(r, &v);
    step(r, 5);
    assert_int_equal(safety_state(&r->fw.safety), SAFETY_STATE_ACTIVE);
    assert_int_not_equal(r->hal.pwm_duty_q15[0], 0);
}

static void test_fw_step_error_passive_warns_keeps_driving(void **state)
{
    rig_t *r = *state;
    hal_can_frame_t en = set_state(1, 0);
    rx(r, &en);
    step(r, 1);
    r->hal.can_error_state = HAL_CAN_ERROR_PASSIVE;
    step(r, 1);
    assert_int_equal(safety_state(&r->fw.safety), SAFETY_STATE_ACTIVE);
    assert_true(safety_warnings(&r->fw.safety) & SAFETY_WARN_CAN_ERROR);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_crc8_update_check_string_4b),
        cmocka_unit_test(test_e2e_crc_docs_worked_example_aa),
        cmocka_unit_test(test_e2e_check_every_single_bit_error_rejected),
        cmocka_unit_test(test_e2e_check_repeated_and_jumps_rejected),
        cmocka_unit_test_setup(test_fw_step_e2e_check_bad_frames_change_nothing, setup),
        cmocka_unit_test_setup(test_fw_step_e2e_off_unsealed_frames_obeyed, setup),
        cmocka_unit_test_setup(test_fw_step_e2e_check_multi_goal_path_keeps_every_goal, setup),
        cmocka_unit_test_setup(test_fw_step_e2e_check_frozen_goto_never_feeds_watchdog, setup),
        cmocka_unit_test_setup(test_fw_step_e2e_check_disable_from_new_sender_obeyed, setup),
        cmocka_unit_test_setup(test_fw_step_alive_counters_report_last_accepted, setup),
        cmocka_unit_test_setup(test_fw_step_protection_params_and_set_pose_refused_while_active, setup),
        cmocka_unit_test_setup(test_fw_step_bus_off_motors_off_same_step_then_recovers, setup),
        cmocka_unit_test_setup(test_fw_step_error_passive_warns_keeps_driving, setup),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
