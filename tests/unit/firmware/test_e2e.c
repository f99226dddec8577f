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
        assert_int_equal(e2e_check(&rx, &f, (uint8_t)(f.data[4] & 0x0F), 2), E2E_ERR_CRC);
        assert_int_equal(rx.last, 2); /* the reference stays */
    }
    e2e_rx_t rx = { .last = 2, .seen = true };
    assert_int_equal(e2e_check(&rx, &good, 3, 2), E2E_OK);
}

static void test_e2e_check_repeated_and_jumps_rejected(void **state)
{
    (void)state;
    e2e_rx_t rx = { 0 };
    hal_can_frame_t f = velocity(100, 14);
    assert_int_equal(e2e_check(&rx, &f, 14, 2), E2E_OK);        /* first: any counter */
    assert_int_equal(e2e_check(&rx, &f, 14, 2), E2E_ERR_REPEATED);
    f = velocity(100, 0);                                         /* 14 -> 0: delta 2, wraps */
    assert_int_equal(e2e_check(&rx, &f, 0, 2), E2E_OK);
    f = velocity(100, 3);                                         /* delta 3 > 2 */
    assert_int_equal(e2e_check(&rx, &f, 3, 2), E2E_ERR_JUMP);
    f = velocity(100, 4);                                         /* resynchronised on 3 */
    assert_int_equal(e2e_check(&rx, &f, 4, 2), E2E_OK);
    for (uint8_t d = 1; d <= 14; d++) { /* the limit is the parameter */
        e2e_rx_t r2 = { .last = 5, .seen = true };
        f = velocity(100, (uint8_t)(5 + d));
        assert_int_equal(e2e_check(&r2, &f, (uint8_t)((5 + d) & 0x0F), 7),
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

/* With CHECK a CMD_GOTO counts only when its identical twin follows within 100 ms
 * (docs/protocol.md §9): a lone frame, or a twin that is late or differs, changes
 * nothing. */
static void test_fw_step_e2e_check_goto_needs_two_identical_frames(void **state)
{
    rig_t *r = *state;
    hal_can_frame_t en = set_state(1, 0);
    rx(r, &en);
    step(r, 1);
    assert_int_equal(safety_state(&r->fw.safety), SAFETY_STATE_ACTIVE);
    /* goal 7 to (1 m, 0), any heading */
    hal_can_frame_t g = { .id = ID(MSG_CMD_GOTO), .dlc = 8, .data = { 0xE8, 0x03, 0, 0, 0, 0, 7, 2 } };
    rx(r, &g);
    step(r, 1);
    assert_false(goto_engaged(&r->fw.go)); /* alone: not yet */
    step(r, 150);                          /* the twin comes too late */
    rx(r, &g);
    step(r, 1);
    assert_false(goto_engaged(&r->fw.go));
    hal_can_frame_t other = g;
    other.data[0] = 0xE9; /* 1.001 m: not the same frame */
    rx(r, &other);
    step(r, 1);
    assert_false(goto_engaged(&r->fw.go));
    rx(r, &other); /* its twin, 1 ms later */
    step(r, 1);
    assert_true(goto_engaged(&r->fw.go));
    assert_int_equal(r->fw.rx_errors, 0);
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
        cmocka_unit_test_setup(test_fw_step_e2e_check_goto_needs_two_identical_frames, setup),
        cmocka_unit_test_setup(test_fw_step_bus_off_motors_off_same_step_then_recovers, setup),
        cmocka_unit_test_setup(test_fw_step_error_passive_warns_keeps_driving, setup),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
