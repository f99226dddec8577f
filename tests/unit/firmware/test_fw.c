/*
 * test_fw.c - the firmware as a whole (firmware/src/fw.c) on the fake HAL:
 * the order inside a step, dispatch of every command, rx_errors, telemetry,
 * the watchdog's STOP and COAST, standstill, parameters through NVM.
 */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include <cmocka.h>

#include "e2e.h"
#include "fake_hal.h"
#include "fw.h"
#include "proof.h"
#include "proto.h"

#define NODE 1u
#define ID(msg) ((uint16_t)((NODE << 5) | (msg)))

typedef struct {
    hal_t hal;
    fw_t fw;
    uint32_t now_us;
    double pos_counts[HAL_SIDE_COUNT];   /* a crude wheel: first order from duty, */
    double speed_rad_s[HAL_SIDE_COUNT];  /* so the encoder-fault check sees motion */
    uint8_t e2e_counter[64];             /* the host's alive counter per msg */
    bool dead_encoder[HAL_SIDE_COUNT];   /* the wheel turns, its counter register does not */
    bool model_current;                  /* currents from the motor model, not left at 0 */
    double travel_m[HAL_SIDE_COUNT];     /* rim travel, summed |ds|, m */
    int32_t short_ma[HAL_SIDE_COUNT];    /* non-zero: a shorted motor, this current whenever driven */
} rig_t;

static int setup(void **state)
{
    static rig_t rig;
    memset(&rig, 0, sizeof rig);
    fake_hal_init(&rig.hal);
    rig.now_us = 0;
    fw_init(&rig.fw, &rig.hal, rig.now_us, 0);
    *state = &rig;
    return 0;
}

/* One wheel per side: 2.88 rad/s per V, tau 0.18 s, 12 V battery, 1920 counts
 * per wheel revolution (the default robot, docs/model.md §7.2). */
static void wheels_advance(rig_t *r)
{
    for (int s = 0; s < HAL_SIDE_COUNT; s++) {
        double target = r->hal.pwm_duty_q15[s] / 32767.0 * 12.0 * 2.88;
        r->speed_rad_s[s] += (target - r->speed_rad_s[s]) * 0.001 / 0.18;
        r->pos_counts[s] += r->speed_rad_s[s] * 0.001 * 1920.0 / 6.283185307179586;
        r->travel_m[s] += fabs(r->speed_rad_s[s]) * 0.001 * 0.05;
        if (!r->dead_encoder[s])
            r->hal.encoder[s] = (uint16_t)(uint32_t)(int64_t)(r->pos_counts[s] + 1e6);
        /* i = (V - K_e w) / R: the default motor, 0.3346 V s/rad, 2.18 ohm */
        if (r->model_current)
            r->hal.current_ma[s] = (int32_t)((r->hal.pwm_duty_q15[s] / 32767.0 * 12.0 -
                                              0.3346 * r->speed_rad_s[s]) / 2.1818 * 1000.0);
        if (r->short_ma[s] != 0)
            r->hal.current_ma[s] = r->hal.pwm_duty_q15[s] != 0 ? r->short_ma[s] : 0;
    }
}

static void step(rig_t *r, int n)
{
    for (int i = 0; i < n; i++) {
        wheels_advance(r);
        r->now_us += FW_STEP_PERIOD_US;
        fw_step(&r->fw, r->now_us);
    }
}

static void rx(rig_t *r, uint16_t id, uint8_t dlc, const uint8_t *data)
{
    hal_can_frame_t f = { .id = id, .dlc = dlc };
    if (dlc)
        memcpy(f.data, data, dlc);
    /* the filter bank fw_init set up: ESTOP ids to their own FIFO's interrupt */
    if (fake_hal_can_is_estop(&r->hal, id))
        fw_can_estop_isr(&r->fw);
    else
        fw_can_rx_isr(&r->fw, &f);
}

/* A protected frame as the host tool sends it: payload d[0 .. dlc-3], then the
 * next alive counter and the E2E CRC (e2e.h). */
static void rx_e2e(rig_t *r, uint8_t msg, uint8_t dlc, uint8_t *d)
{
    d[dlc - 2] = (uint8_t)(r->e2e_counter[msg]++ & E2E_COUNTER_MASK);
    d[dlc - 1] = e2e_crc(ID(msg), d, dlc - 1u);
    rx(r, ID(msg), dlc, d);
}

static void enable(rig_t *r)
{
    uint8_t en[3] = { 1 };
    rx_e2e(r, 0x02, 3, en);
    step(r, 1);
}

static void velocity(rig_t *r, int16_t mm_s, int16_t mrad_s)
{
    uint8_t d[6] = { (uint8_t)mm_s, (uint8_t)((uint16_t)mm_s >> 8), (uint8_t)mrad_s,
                     (uint8_t)((uint16_t)mrad_s >> 8) };
    rx_e2e(r, 0x04, 6, d);
}

/* The last HEARTBEAT the firmware sent, decoded; fails if none. */
static proto_heartbeat_t last_heartbeat(const rig_t *r)
{
    for (uint32_t i = r->hal.can_log_count; i-- > 0;) {
        const hal_can_frame_t *f = &r->hal.can_log[i];
        if (f->id == ID(0x01)) {
            struct ddrive_can_heartbeat_t hb;
            assert_int_equal(ddrive_can_heartbeat_unpack(&hb, f->data, f->dlc), 0);
            return (proto_heartbeat_t){ hb.state, hb.faults, hb.warnings, hb.rx_errors, hb.counter };
        }
    }
    fail_msg("no heartbeat sent");
    return (proto_heartbeat_t){ 0 };
}

static fw_status_t status(const rig_t *r)
{
    fw_status_t st;
    fw_get_status(&r->fw, &st);
    return st;
}

static void test_fw_init_empty_store_idle_with_nvm_defaults(void **state)
{
    rig_t *r = *state;
    step(r, 1);
    fw_status_t st = status(r);
    assert_int_equal(st.state, 1);
    assert_int_equal(st.node_id, 1);
    assert_true(st.warnings & 0x02);
    assert_int_equal(r->hal.pwm_duty_q15[0], 0);
    assert_int_equal(last_heartbeat(r).state, 1);
}

/* ACTIVE and 50 ms into a 0.5 m/s CMD_VELOCITY: the wheels are driven. */
static void drive_forward(rig_t *r)
{
    enable(r);
    velocity(r, 500, 0);
    step(r, 50);
    assert_true(r->hal.pwm_duty_q15[0] != 0);
}

static void test_fw_step_motion_while_idle_not_obeyed_counts_rx_error(void **state)
{
    rig_t *r = *state;
    velocity(r, 500, 0);
    step(r, 200);
    assert_int_equal(r->hal.pwm_duty_q15[0], 0);
    assert_int_equal(r->hal.pwm_duty_q15[1], 0);
    step(r, 100);
    assert_int_equal(last_heartbeat(r).rx_errors, 1);
}

static void test_fw_step_velocity_drives_both_wheels_forward(void **state)
{
    rig_t *r = *state;
    enable(r);
    assert_int_equal(status(r).state, 2);
    for (int i = 0; i < 10; i++) {
        velocity(r, 300, 0);
        step(r, 20);
    }
    /* wheels not turning (fake encoders still): the PI pushes forward on both */
    assert_true(r->hal.pwm_duty_q15[0] > 0);
    assert_true(r->hal.pwm_duty_q15[1] > 0);
}

static void test_fw_step_estop_zeroes_duty_in_the_same_step(void **state)
{
    rig_t *r = *state;
    drive_forward(r);
    rx(r, 0x000, 0, NULL); /* broadcast ESTOP, no data */
    step(r, 1);
    assert_int_equal(r->hal.pwm_duty_q15[0], 0);
    assert_int_equal(r->hal.pwm_duty_q15[1], 0);
    assert_int_equal(status(r).state, 4);
    velocity(r, 500, 0); /* ignored in ESTOP */
    step(r, 10);
    assert_int_equal(r->hal.pwm_duty_q15[0], 0);
    rx(r, ID(0x03), 0, NULL); /* CLEAR_FAULTS */
    step(r, 1);
    assert_int_equal(status(r).state, 1);
}

/* Drive with the left encoder dead until ENCODER_LEFT latches (FAULT). */
static void latch_dead_left_encoder(rig_t *r)
{
    r->model_current = true;
    r->dead_encoder[HAL_SIDE_LEFT] = true;
    enable(r);
    for (int i = 0; i < 100 && status(r).state != 3; i++) {
        velocity(r, 300, 0);
        step(r, 20);
    }
    assert_int_equal(status(r).state, 3);
    assert_true(status(r).faults & 0x08);
    step(r, 3000); /* the robot coasts to rest */
}

/* Defect 2 (issue 22): CLEAR_FAULTS every 20 ms for 5 s with a dead encoder.
 * A running pulse test is not restarted, and each side has a budget of
 * PROOF_MAX_FAILS failed tests (proof.h): the rims travel at most that many
 * tests' worth (docs/protocol.md §10: each well under 10 mm of rim). */
static void test_fw_clear_faults_storm_dead_encoder_stays_within_proof_budget(void **state)
{
    rig_t *r = *state;
    latch_dead_left_encoder(r);
    r->travel_m[0] = r->travel_m[1] = 0;
    for (int i = 0; i < 250; i++) {
        rx(r, ID(0x03), 0, NULL); /* CLEAR_FAULTS */
        step(r, 20);
    }
    fake_hal_can_clear(&r->hal); /* the log holds the last 256 frames sent */
    step(r, 1000);
    print_message("storm: rim travel left %.2f mm, right %.2f mm\n", r->travel_m[0] * 1e3,
                  r->travel_m[1] * 1e3);
    assert_int_equal(status(r).state, 3);
    assert_true(status(r).faults & 0x08);
    assert_true(last_heartbeat(r).warnings & 0x40); /* CLEAR_REFUSED */
    assert_true(r->travel_m[0] < PROOF_MAX_FAILS * 0.010);
    assert_true(r->travel_m[1] < 1e-6);
}

/* Drive until OVERCURRENT_LEFT latches (7 A read on the left, over the 6 A trip
 * of the default 4 A limit), then the current reads 0 with the motors off. */
static void latch_left_overcurrent(rig_t *r)
{
    drive_forward(r);
    r->hal.current_ma[HAL_SIDE_LEFT] = 7000;
    for (int i = 0; i < 50 && status(r).state != 3; i++)
        step(r, 1);
    assert_int_equal(status(r).state, 3);
    assert_int_equal(status(r).faults, 0x01);
    r->hal.current_ma[HAL_SIDE_LEFT] = 0;
    step(r, 3000); /* the robot coasts to rest */
    assert_int_equal(r->hal.pwm_duty_q15[0], 0);
}

/* Defect 15 (issue 22): with the motors off the current reads 0, which proves
 * nothing about an over-current; CLEAR_FAULTS clears it only through the pulse
 * test of its wheel (docs/firmware.md §6): a healthy drive passes it. */
static void test_fw_clear_faults_overcurrent_cleared_only_by_a_pulse_test(void **state)
{
    rig_t *r = *state;
    latch_left_overcurrent(r);
    r->model_current = true;
    rx(r, ID(0x03), 0, NULL); /* CLEAR_FAULTS */
    step(r, 1);
    assert_int_equal(status(r).state, 3);   /* not proven yet: FAULT, latched */
    assert_int_equal(status(r).faults, 0x01);
    assert_true(proof_running(&r->fw.proof));
    assert_true(r->hal.pwm_duty_q15[0] > 0); /* the left wheel's pulse */
    assert_int_equal(r->hal.pwm_duty_q15[1], 0);
    for (int i = 0; i < 1000 && proof_running(&r->fw.proof); i++)
        step(r, 1);
    assert_false(proof_running(&r->fw.proof));
    assert_int_equal(status(r).faults, 0);
    assert_int_equal(status(r).state, 1);
    assert_int_equal(r->hal.pwm_duty_q15[0], 0);
    step(r, 100);
    assert_false(last_heartbeat(r).warnings & 0x40); /* no CLEAR_REFUSED */
}

/* ... and a motor whose cause is still there (a short: 20 A whenever driven)
 * fails its test in the step the current reads above the trip, without a brake
 * pulse; a storm of CLEAR_FAULTS drives it for at most one step per test of the
 * proof budget, and the fault stays latched with CLEAR_REFUSED. */
static void test_fw_clear_faults_storm_shorted_motor_one_step_per_test_of_budget(void **state)
{
    rig_t *r = *state;
    latch_left_overcurrent(r);
    r->short_ma[HAL_SIDE_LEFT] = 20000;
    unsigned driven_steps = 0;
    for (int i = 0; i < 100; i++) {
        rx(r, ID(0x03), 0, NULL); /* CLEAR_FAULTS */
        for (int k = 0; k < 20; k++) {
            step(r, 1);
            driven_steps += r->hal.pwm_duty_q15[0] != 0;
            assert_int_equal(r->hal.pwm_duty_q15[1], 0);
        }
    }
    fake_hal_can_clear(&r->hal);
    step(r, 200);
    print_message("shorted motor: driven %u steps\n", driven_steps);
    assert_true(driven_steps >= 1u && driven_steps <= PROOF_MAX_FAILS);
    assert_int_equal(status(r).state, 3);
    assert_true(status(r).faults & 0x01);
    assert_true(last_heartbeat(r).warnings & 0x40); /* CLEAR_REFUSED */
}

/* An over-current still read with the motors off (a current sense at the end of
 * its range) is a cause present: no test, the fault stays latched. */
static void test_fw_clear_faults_overcurrent_read_at_rest_stays_untested(void **state)
{
    rig_t *r = *state;
    latch_left_overcurrent(r);
    r->hal.current_ma[HAL_SIDE_LEFT] = 20000;
    step(r, 1);
    rx(r, ID(0x03), 0, NULL); /* CLEAR_FAULTS */
    step(r, 1);
    assert_false(proof_running(&r->fw.proof));
    assert_int_equal(r->hal.pwm_duty_q15[0], 0);
    assert_int_equal(status(r).state, 3);
    assert_int_equal(status(r).faults, 0x01);
}

static void rx_goto(rig_t *r, int16_t x_mm, int16_t y_mm, uint8_t id, uint8_t flags)
{
    uint8_t d[8] = { (uint8_t)x_mm, (uint8_t)((uint16_t)x_mm >> 8), (uint8_t)y_mm,
                     (uint8_t)((uint16_t)y_mm >> 8), 0, 0, id, flags };
    rx(r, ID(0x06), 8, d);
}

/* Defect 9 (issue 22): a goal accepted before DISABLE or ESTOP never drives
 * after it, even when ENABLE lands in the same step. */
static void test_fw_step_disable_enable_same_step_drops_goal(void **state)
{
    rig_t *r = *state;
    uint8_t dis[3] = { 0 }, en[3] = { 1 };
    enable(r);
    rx_goto(r, 1000, 0, 7, 0);
    step(r, 5);
    assert_true(goto_engaged(&r->fw.go));
    rx_e2e(r, 0x02, 3, dis);
    rx_e2e(r, 0x02, 3, en);
    step(r, 1);
    assert_int_equal(status(r).state, 2);
    assert_false(goto_engaged(&r->fw.go));
    assert_int_equal(r->fw.go.status, GOTO_STATUS_ABORTED);
    /* the host repeating the old goal does not restart it */
    rx_goto(r, 1000, 0, 7, 0);
    step(r, 1);
    assert_false(goto_engaged(&r->fw.go));
}

static void test_fw_step_estop_clear_enable_same_step_drops_goal(void **state)
{
    rig_t *r = *state;
    uint8_t en[3] = { 1 };
    enable(r);
    rx_goto(r, 1000, 0, 7, 0);
    step(r, 5);
    assert_true(goto_engaged(&r->fw.go));
    rx(r, ID(0x00), 0, NULL); /* ESTOP, then CLEAR_FAULTS and ENABLE after it */
    rx(r, ID(0x03), 0, NULL);
    rx_e2e(r, 0x02, 3, en);
    step(r, 1);
    assert_int_equal(status(r).state, 2);
    assert_false(goto_engaged(&r->fw.go));
    step(r, 100);
    assert_int_equal(r->hal.pwm_duty_q15[0], 0);
    assert_int_equal(r->hal.pwm_duty_q15[1], 0);
}

/* ENCODER_LEFT latched by a dead encoder, then CLEAR_FAULTS: its pulse test runs. */
static void start_dead_left_proof(rig_t *r)
{
    latch_dead_left_encoder(r);
    rx(r, ID(0x03), 0, NULL);
    step(r, 3);
    assert_true(proof_running(&r->fw.proof));
}

/* Defect 8 (issue 22): a new fault during the pulse test ends it, and its
 * PWM, in the step it latches. */
static void test_fw_step_new_fault_during_proof_ends_pulse_in_that_step(void **state)
{
    rig_t *r = *state;
    start_dead_left_proof(r);
    assert_true(r->hal.pwm_duty_q15[0] != 0);
    r->model_current = false;
    r->hal.current_ma[0] = 20000; /* over-current */
    int n = 0;
    while (!(status(r).faults & 0x01) && n++ < 50) {
        assert_true(r->hal.pwm_duty_q15[0] != 0 || !proof_running(&r->fw.proof));
        step(r, 1);
    }
    assert_true(status(r).faults & 0x01);
    assert_false(proof_running(&r->fw.proof));
    assert_int_equal(r->hal.pwm_duty_q15[0], 0);
    assert_int_equal(r->hal.pwm_duty_q15[1], 0);
}

/* Defect 17 (issue 22): bus-off stops the calibration and the pulse test too. */
static void test_fw_step_bus_off_stops_calibration(void **state)
{
    rig_t *r = *state;
    uint8_t cal[3] = { 2 };
    r->model_current = true;
    rx_e2e(r, 0x02, 3, cal);
    step(r, 600);
    assert_int_equal(status(r).state, 5);
    assert_true(r->hal.pwm_duty_q15[0] != 0);
    r->hal.can_error_state = HAL_CAN_BUS_OFF;
    step(r, 1);
    assert_int_equal(status(r).state, 1);
    assert_int_equal(r->hal.pwm_duty_q15[0], 0);
    assert_int_equal(r->hal.pwm_duty_q15[1], 0);
    assert_false(calib_running(&r->fw.calib));
}

static void test_fw_step_bus_off_stops_proof(void **state)
{
    rig_t *r = *state;
    start_dead_left_proof(r);
    r->hal.can_error_state = HAL_CAN_BUS_OFF;
    step(r, 1);
    assert_false(proof_running(&r->fw.proof));
    assert_int_equal(r->hal.pwm_duty_q15[0], 0);
    assert_int_equal(status(r).state, 3);
}

static void test_fw_init_routes_broadcast_and_own_estop_to_their_fifo(void **state)
{
    rig_t *r = *state;
    assert_int_equal(r->hal.estop_filter_calls, 1);
    assert_true(fake_hal_can_is_estop(&r->hal, 0x000));
    assert_true(fake_hal_can_is_estop(&r->hal, ID(0x00)));
    assert_false(fake_hal_can_is_estop(&r->hal, ID(0x04)));
    assert_false(fake_hal_can_is_estop(&r->hal, (uint16_t)(2u << 5)));
    fw_init(&r->fw, &r->hal, r->now_us, 5); /* a new node id: the filter follows */
    assert_true(fake_hal_can_is_estop(&r->hal, 0x000));
    assert_true(fake_hal_can_is_estop(&r->hal, (uint16_t)(5u << 5)));
    assert_false(fake_hal_can_is_estop(&r->hal, ID(0x00)));
}

/* A flood fills the ordinary queue and overruns it; the ESTOP arriving in the
 * middle is obeyed in the very next step, motors at zero. */
static void test_fw_step_estop_under_overrun_obeyed_in_the_next_step(void **state)
{
    rig_t *r = *state;
    drive_forward(r);
    for (unsigned i = 0; i < 2u * CANQ_CAPACITY; i++)
        velocity(r, 500, 0);
    rx(r, 0x000, 0, NULL);
    for (unsigned i = 0; i < 2u * CANQ_CAPACITY; i++)
        velocity(r, 500, 0);
    assert_true(canq_drop_count(&r->fw.rxq) > 0); /* the queue did overrun */
    step(r, 1);
    assert_int_equal(status(r).state, 4);
    assert_int_equal(r->hal.pwm_duty_q15[0], 0);
    assert_int_equal(r->hal.pwm_duty_q15[1], 0);
    step(r, 100);
    assert_int_equal(status(r).state, 4);
    assert_true(last_heartbeat(r).warnings & 0x04); /* RX_OVERRUN, as before */
}

/* The latched ESTOP keeps its place in arrival order: what was received before
 * it cannot undo it, what came after it is obeyed after it. */
static void test_fw_step_estop_keeps_arrival_order_with_queued_frames(void **state)
{
    rig_t *r = *state;
    uint8_t en[3] = { 1 };
    rx(r, 0x000, 0, NULL);
    step(r, 1);
    assert_int_equal(status(r).state, 4);
    rx(r, ID(0x03), 0, NULL); /* CLEAR_FAULTS */
    rx_e2e(r, 0x02, 3, en);   /* ENABLE */
    rx(r, ID(0x00), 0, NULL); /* this node's ESTOP, after them */
    step(r, 1);
    assert_int_equal(status(r).state, 4);
    rx(r, ID(0x00), 0, NULL); /* and before them */
    rx(r, ID(0x03), 0, NULL);
    rx_e2e(r, 0x02, 3, en);
    step(r, 1);
    assert_int_equal(status(r).state, 2);
    for (unsigned i = 0; i < CANQ_CAPACITY; i++) /* a full queue before it */
        velocity(r, 500, 0);
    rx(r, 0x000, 0, NULL);
    step(r, 1);
    assert_int_equal(status(r).state, 4);
    assert_int_equal(r->hal.pwm_duty_q15[0], 0);
    step(r, 100);
    assert_int_equal(last_heartbeat(r).rx_errors, 0); /* the velocities came before it */
}

/* A HAL without the filter hands ESTOP to the ordinary queue: still obeyed. */
static void test_fw_step_estop_through_the_queue_obeyed(void **state)
{
    rig_t *r = *state;
    enable(r);
    hal_can_frame_t f = { .id = 0x000, .dlc = 0 };
    fw_can_rx_isr(&r->fw, &f);
    step(r, 1);
    assert_int_equal(status(r).state, 4);
}

static void test_fw_step_bad_frames_count_and_change_nothing(void **state)
{
    rig_t *r = *state;
    const uint8_t en[2] = { 1, 0 };
    rx(r, ID(0x02), 2, en);         /* SET_STATE with DLC 2 */
    rx(r, ID(0x06), 0, NULL);       /* unknown msg */
    rx(r, ID(0x01), 6, (const uint8_t[6]){ 0 }); /* HEARTBEAT is robot->host */
    const uint8_t bad[3] = { 7 };
    rx(r, ID(0x02), 3, bad);        /* request out of range */
    rx(r, (uint16_t)((2u << 5) | 0x02), 1, en); /* another node: ignored, not an error */
    step(r, 101);
    assert_int_equal(status(r).state, 1);
    assert_int_equal(last_heartbeat(r).rx_errors, 4);
}

static void test_fw_step_heartbeat_every_100_ms_counter_increments(void **state)
{
    rig_t *r = *state;
    int beats = 0, odoms = 0;
    int last = -1;
    for (int k = 0; k < 999; k++) { /* t = 1 .. 999 ms; init (t = 0) made the first due */
        fake_hal_can_clear(&r->hal);
        step(r, 1);
        for (uint32_t i = 0; i < r->hal.can_log_count; i++) {
            const hal_can_frame_t *f = &r->hal.can_log[i];
            if (f->id == ID(0x0A))
                odoms++;
            if (f->id != ID(0x01))
                continue;
            struct ddrive_can_heartbeat_t hb;
            assert_int_equal(ddrive_can_heartbeat_unpack(&hb, f->data, f->dlc), 0);
            if (last >= 0)
                assert_int_equal(hb.counter, (uint8_t)(last + 1));
            last = hb.counter;
            beats++;
        }
    }
    assert_int_equal(beats, 10); /* t = 1 (late by a step), 100, ..., 900 ms */
    assert_int_equal(odoms, 50); /* t = 10, 30, ..., 990 ms */
}

static void test_fw_step_watchdog_stop_ramps_then_standstill_releases(void **state)
{
    rig_t *r = *state;
    enable(r);
    velocity(r, 400, 0);
    step(r, 249);
    assert_false(status(r).warnings & 0x01);
    step(r, 2);
    assert_true(status(r).warnings & 0x01); /* CMD_TIMEOUT at 250 ms */
    assert_int_equal(status(r).state, 2);   /* STOP keeps ACTIVE */
    step(r, 1000);                          /* ramped to zero, wheels at rest */
    assert_int_equal(r->hal.pwm_duty_q15[0], 0);
    assert_int_equal(r->hal.pwm_duty_q15[1], 0);
    assert_int_equal(status(r).voltage_mv[0], 0);
}

static void test_fw_step_watchdog_coast_zeroes_voltage_at_expiry(void **state)
{
    rig_t *r = *state;
    /* timeout_action = COAST (index 12, value 1) */
    const uint8_t w[8] = { 1, 12, 0, 0, 1, 0, 0, 0 };
    rx(r, ID(0x08), 8, w);
    enable(r);
    velocity(r, 400, 0);
    step(r, 100);
    assert_true(r->hal.pwm_duty_q15[0] != 0);
    step(r, 151);
    assert_int_equal(r->hal.pwm_duty_q15[0], 0);
    assert_int_equal(r->hal.pwm_duty_q15[1], 0);
}

/* PARAM_RESPONSEs in the send log, each checked to be status OK. */
static int param_responses(const rig_t *r)
{
    int n = 0;
    for (uint32_t i = 0; i < r->hal.can_log_count; i++) {
        const hal_can_frame_t *f = &r->hal.can_log[i];
        if (f->id != ID(0x09))
            continue;
        struct ddrive_can_param_response_t pr;
        assert_int_equal(ddrive_can_param_response_unpack(&pr, f->data, f->dlc), 0);
        assert_int_equal(pr.status, 0);
        n++;
    }
    return n;
}

/* Defect 12 (issue 22): SAVE only in IDLE or FAULT (not while driving). */
static void test_fw_param_save_while_active_refused(void **state)
{
    rig_t *r = *state;
    enable(r);
    const uint8_t s[8] = { 2, 0, 0, 0, 0, 0, 0, 0 };
    rx(r, ID(0x08), 8, s);
    const uint32_t written = r->hal.nvm_write_calls;
    fake_hal_can_clear(&r->hal);
    step(r, 1);
    fw_background(&r->fw);
    assert_int_equal(r->hal.nvm_write_calls, written);
    const hal_can_frame_t *f = fake_hal_can_last(&r->hal);
    for (uint32_t i = 0; i < r->hal.can_log_count; i++)
        if (r->hal.can_log[i].id == ID(0x09))
            f = &r->hal.can_log[i];
    assert_int_equal(f->id, ID(0x09));
    assert_int_equal(f->data[2], 4); /* NOT_IN_THIS_STATE */
}

static void test_fw_param_write_save_survives_restart(void **state)
{
    rig_t *r = *state;
    /* WRITE cmd_timeout (11) = 500 ms, then SAVE */
    const uint8_t w[8] = { 1, 11, 0, 0, 0xF4, 0x01, 0, 0 };
    rx(r, ID(0x08), 8, w);
    const uint8_t s[8] = { 2, 0, 0, 0, 0, 0, 0, 0 };
    rx(r, ID(0x08), 8, s);
    fake_hal_can_clear(&r->hal);
    const uint32_t written = r->hal.nvm_write_calls;
    step(r, 1);
    /* defect 12 (issue 22): the step does not write the store; the background job does */
    assert_int_equal(r->hal.nvm_write_calls, written);
    assert_int_equal(param_responses(r), 1); /* the WRITE's */
    fw_background(&r->fw);
    assert_true(r->hal.nvm_write_calls > written);
    step(r, 1);
    assert_int_equal(param_responses(r), 2); /* the SAVE's, OK, after the job ran */
    /* restart on the same NVM */
    fw_init(&r->fw, &r->hal, r->now_us, 0);
    step(r, 1);
    assert_false(status(r).warnings & 0x02); /* not NVM_DEFAULTS any more */
    enable(r);
    velocity(r, 300, 0);
    step(r, 499);
    assert_false(status(r).warnings & 0x01);
    step(r, 2);
    assert_true(status(r).warnings & 0x01); /* the saved 500 ms timeout */
}

static void test_fw_param_write_in_wrong_state_refused(void **state)
{
    rig_t *r = *state;
    enable(r);
    /* WRITE wheel_radius (1) in ACTIVE */
    const uint8_t w[8] = { 1, 1, 0, 0, 0x60, 0xEA, 0, 0 };
    rx(r, ID(0x08), 8, w);
    fake_hal_can_clear(&r->hal);
    step(r, 1);
    const hal_can_frame_t *f = fake_hal_can_last(&r->hal);
    assert_non_null(f);
    assert_int_equal(f->id, ID(0x09));
    struct ddrive_can_param_response_t pr;
    assert_int_equal(ddrive_can_param_response_unpack(&pr, f->data, f->dlc), 0);
    assert_int_equal(pr.status, 4);                 /* NOT_IN_THIS_STATE */
    assert_int_equal(pr.value, PARAM_WHEEL_RADIUS_DEFAULT_RAW); /* the old value stays */
}

static void test_fw_set_pose_resets_odometry(void **state)
{
    rig_t *r = *state;
    /* x = 1.2345 m, y = -0.5 m, theta = 1.5 rad */
    struct ddrive_can_set_pose_t p = { .x = 12345, .y = -5000, .theta = 15000 };
    uint8_t d[8];
    assert_int_equal(ddrive_can_set_pose_pack(d, &p, sizeof d), 8);
    rx(r, ID(0x07), 8, d);
    step(r, 1);
    fw_status_t st = status(r);
    assert_true(st.x_um > 1234400 && st.x_um < 1234600);
    assert_true(st.y_um > -500100 && st.y_um < -499900);
    assert_true(st.theta_urad > 1499900 && st.theta_urad < 1500100);
}

static void test_fw_step_encoder_counts_move_odometry_across_register_wrap(void **state)
{
    rig_t *r = *state;
    r->hal.encoder[0] = r->hal.encoder[1] = 65500;
    fw_init(&r->fw, &r->hal, r->now_us, 0);
    /* 1920 counts per wheel rev at r = 0.05 m: 1920 counts = 0.314159 m */
    for (int i = 0; i < 1920; i++) {
        r->hal.encoder[0]++;
        r->hal.encoder[1]++;
        r->now_us += FW_STEP_PERIOD_US;
        fw_step(&r->fw, r->now_us);
    }
    fw_status_t st = status(r);
    assert_true(st.x_um > 314100 && st.x_um < 314220);
    assert_true(st.y_um > -50 && st.y_um < 50);
}

static void test_fw_init_node_override_changes_ids(void **state)
{
    rig_t *r = *state;
    fw_init(&r->fw, &r->hal, r->now_us, 5);
    fake_hal_can_clear(&r->hal);
    step(r, 1);
    assert_int_equal(status(r).node_id, 5);
    const hal_can_frame_t *f = fake_hal_can_last(&r->hal);
    assert_non_null(f);
    assert_int_equal(f->id >> 5, 5);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test_setup(test_fw_init_empty_store_idle_with_nvm_defaults, setup),
        cmocka_unit_test_setup(test_fw_step_motion_while_idle_not_obeyed_counts_rx_error, setup),
        cmocka_unit_test_setup(test_fw_step_velocity_drives_both_wheels_forward, setup),
        cmocka_unit_test_setup(test_fw_step_estop_zeroes_duty_in_the_same_step, setup),
        cmocka_unit_test_setup(test_fw_init_routes_broadcast_and_own_estop_to_their_fifo, setup),
        cmocka_unit_test_setup(test_fw_clear_faults_storm_dead_encoder_stays_within_proof_budget, setup),
        cmocka_unit_test_setup(test_fw_clear_faults_overcurrent_cleared_only_by_a_pulse_test, setup),
        cmocka_unit_test_setup(test_fw_clear_faults_storm_shorted_motor_one_step_per_test_of_budget, setup),
        cmocka_unit_test_setup(test_fw_clear_faults_overcurrent_read_at_rest_stays_untested, setup),
        cmocka_unit_test_setup(test_fw_step_disable_enable_same_step_drops_goal, setup),
        cmocka_unit_test_setup(test_fw_step_estop_clear_enable_same_step_drops_goal, setup),
        cmocka_unit_test_setup(test_fw_step_new_fault_during_proof_ends_pulse_in_that_step, setup),
        cmocka_unit_test_setup(test_fw_step_bus_off_stops_calibration, setup),
        cmocka_unit_test_setup(test_fw_step_bus_off_stops_proof, setup),
        cmocka_unit_test_setup(test_fw_step_estop_under_overrun_obeyed_in_the_next_step, setup),
        cmocka_unit_test_setup(test_fw_step_estop_keeps_arrival_order_with_queued_frames, setup),
        cmocka_unit_test_setup(test_fw_step_estop_through_the_queue_obeyed, setup),
        cmocka_unit_test_setup(test_fw_step_bad_frames_count_and_change_nothing, setup),
        cmocka_unit_test_setup(test_fw_step_heartbeat_every_100_ms_counter_increments, setup),
        cmocka_unit_test_setup(test_fw_step_watchdog_stop_ramps_then_standstill_releases, setup),
        cmocka_unit_test_setup(test_fw_step_watchdog_coast_zeroes_voltage_at_expiry, setup),
        cmocka_unit_test_setup(test_fw_param_write_save_survives_restart, setup),
        cmocka_unit_test_setup(test_fw_param_save_while_active_refused, setup),
        cmocka_unit_test_setup(test_fw_param_write_in_wrong_state_refused, setup),
        cmocka_unit_test_setup(test_fw_set_pose_resets_odometry, setup),
        cmocka_unit_test_setup(test_fw_step_encoder_counts_move_odometry_across_register_wrap, setup),
        cmocka_unit_test_setup(test_fw_init_node_override_changes_ids, setup),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
