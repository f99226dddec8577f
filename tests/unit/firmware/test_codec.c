/* test_codec.c - the C protocol layer against cantools' golden vectors.
 *
 * build/gen/golden.h is written by proto/gen_golden.py with cantools from
 * proto/ddrive.dbc (ids, DLCs, bytes and raw signal values). Both ways:
 *   host->robot: proto_decode_frame(golden bytes) gives cantools' raw values,
 *                and the generated pack of those raw values gives its bytes;
 *   robot->host: proto_encode_*(raw values) gives cantools' id, DLC and bytes,
 *                and the generated unpack of its bytes gives the raw values;
 * plus saturation: inputs beyond a signal's width give the bytes cantools
 * produces for the clamped value. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include <cmocka.h>

#include "ddrive_params.h"
#include "golden.h"
#include "proto.h"

static hal_can_frame_t frame_of(uint16_t id, uint8_t dlc, const uint8_t data[8])
{
    hal_can_frame_t f;
    f.id = id;
    f.dlc = dlc;
    memcpy(f.data, data, 8);
    return f;
}

static void assert_frame(const hal_can_frame_t *f, uint16_t id, uint8_t dlc,
                         const uint8_t data[8], const char *what)
{
    if (f->id != id || f->dlc != dlc || memcmp(f->data, data, 8) != 0) {
        print_error("vector '%s': got id 0x%03x dlc %u\n", what, f->id, f->dlc);
    }
    assert_int_equal(f->id, id);
    assert_int_equal(f->dlc, dlc);
    assert_memory_equal(f->data, data, 8); /* bytes past the DLC are zero */
}

/* Decoding a golden host->robot frame must succeed with the expected kind. */
static proto_cmd_t decode_ok(uint8_t node, uint16_t id, uint8_t dlc, const uint8_t data[8],
                             proto_cmd_kind_t kind)
{
    const hal_can_frame_t f = frame_of(id, dlc, data);
    proto_cmd_t cmd;
    memset(&cmd, 0x5A, sizeof cmd);
    assert_int_equal(proto_decode_frame(node, &f, &cmd), PROTO_OK);
    assert_int_equal(cmd.kind, kind);
    return cmd;
}

/* ---------------------------------------------------------------- host->robot */

static void test_proto_decode_frame_golden_estop_matches_cantools(void **state)
{
    (void)state;
    assert_true(GOLDEN_ESTOP_N >= 1u);
    for (size_t i = 0; i < GOLDEN_ESTOP_N; i++) {
        const golden_estop_t *g = &golden_estop[i];
        (void)decode_ok(g->node_id, g->id, g->dlc, g->data, PROTO_CMD_ESTOP);
    }
}

/* ESTOP_BROADCAST (id 0x000, node 0): every node obeys it. */
static void test_proto_decode_frame_golden_estop_broadcast_every_node(void **state)
{
    (void)state;
    assert_true(GOLDEN_ESTOP_BROADCAST_N >= 1u);
    for (size_t i = 0; i < GOLDEN_ESTOP_BROADCAST_N; i++) {
        const golden_estop_broadcast_t *g = &golden_estop_broadcast[i];
        assert_int_equal(g->id, DDRIVE_CAN_ESTOP_BROADCAST_FRAME_ID);
        for (uint8_t node = 1; node <= PROTO_NODE_ID_MAX; node++) {
            (void)decode_ok(node, g->id, g->dlc, g->data, PROTO_CMD_ESTOP);
        }
    }
}

static void test_proto_decode_frame_golden_clear_faults_matches_cantools(void **state)
{
    (void)state;
    for (size_t i = 0; i < GOLDEN_CLEAR_FAULTS_N; i++) {
        const golden_clear_faults_t *g = &golden_clear_faults[i];
        (void)decode_ok(g->node_id, g->id, g->dlc, g->data, PROTO_CMD_CLEAR_FAULTS);
    }
}

static void test_proto_decode_frame_golden_set_state_matches_cantools(void **state)
{
    (void)state;
    for (size_t i = 0; i < GOLDEN_SET_STATE_N; i++) {
        const golden_set_state_t *g = &golden_set_state[i];
        const proto_cmd_t c = decode_ok(g->node_id, g->id, g->dlc, g->data, PROTO_CMD_SET_STATE);
        assert_int_equal(c.u.set_state.request, g->request);
        assert_int_equal(c.e2e_counter, g->e2e_counter);

        struct ddrive_can_set_state_t m = {.request = (uint8_t)g->request,
                                           .e2e_counter = (uint8_t)g->e2e_counter,
                                           .e2e_crc = (uint8_t)g->e2e_crc};
        uint8_t buf[8] = {0};
        assert_int_equal(ddrive_can_set_state_pack(buf, &m, sizeof buf), g->dlc);
        assert_memory_equal(buf, g->data, 8);
    }
}

static void test_proto_decode_frame_golden_cmd_velocity_matches_cantools(void **state)
{
    (void)state;
    for (size_t i = 0; i < GOLDEN_CMD_VELOCITY_N; i++) {
        const golden_cmd_velocity_t *g = &golden_cmd_velocity[i];
        const proto_cmd_t c = decode_ok(g->node_id, g->id, g->dlc, g->data, PROTO_CMD_VELOCITY);
        assert_int_equal(c.u.velocity.linear_mm_s, g->linear);
        assert_int_equal(c.u.velocity.angular_mrad_s, g->angular);

        assert_int_equal(c.e2e_counter, g->e2e_counter);
        struct ddrive_can_cmd_velocity_t m = {.linear = (int16_t)g->linear,
                                              .angular = (int16_t)g->angular,
                                              .e2e_counter = (uint8_t)g->e2e_counter,
                                              .e2e_crc = (uint8_t)g->e2e_crc};
        uint8_t buf[8] = {0};
        assert_int_equal(ddrive_can_cmd_velocity_pack(buf, &m, sizeof buf), g->dlc);
        assert_memory_equal(buf, g->data, 8);
    }
}

static void test_proto_decode_frame_golden_cmd_wheels_matches_cantools(void **state)
{
    (void)state;
    for (size_t i = 0; i < GOLDEN_CMD_WHEELS_N; i++) {
        const golden_cmd_wheels_t *g = &golden_cmd_wheels[i];
        const proto_cmd_t c = decode_ok(g->node_id, g->id, g->dlc, g->data, PROTO_CMD_WHEELS);
        assert_int_equal(c.u.wheels.left_mrad_s, g->left);
        assert_int_equal(c.u.wheels.right_mrad_s, g->right);

        assert_int_equal(c.e2e_counter, g->e2e_counter);
        struct ddrive_can_cmd_wheels_t m = {.left = (int32_t)g->left, .right = (int32_t)g->right,
                                            .e2e_counter = (uint8_t)g->e2e_counter,
                                            .e2e_crc = (uint8_t)g->e2e_crc};
        uint8_t buf[8] = {0};
        assert_int_equal(ddrive_can_cmd_wheels_pack(buf, &m, sizeof buf), g->dlc);
        assert_memory_equal(buf, g->data, 8);
    }
}

static void test_proto_decode_frame_golden_set_pose_matches_cantools(void **state)
{
    (void)state;
    for (size_t i = 0; i < GOLDEN_SET_POSE_N; i++) {
        const golden_set_pose_t *g = &golden_set_pose[i];
        const proto_cmd_t c = decode_ok(g->node_id, g->id, g->dlc, g->data, PROTO_CMD_SET_POSE);
        assert_int_equal(c.u.pose.x_100um, g->x);
        assert_int_equal(c.u.pose.y_100um, g->y);
        assert_int_equal(c.u.pose.theta_100urad, g->theta);

        struct ddrive_can_set_pose_t m = {.x = (int32_t)g->x, .y = (int32_t)g->y,
                                          .theta = (int16_t)g->theta};
        uint8_t buf[8] = {0};
        assert_int_equal(ddrive_can_set_pose_pack(buf, &m, sizeof buf), g->dlc);
        assert_memory_equal(buf, g->data, 8);
    }
}

static void test_proto_decode_frame_golden_param_request_matches_cantools(void **state)
{
    (void)state;
    uint64_t seen_index = 0u; /* bit per parameter index covered */
    for (size_t i = 0; i < GOLDEN_PARAM_REQUEST_N; i++) {
        const golden_param_request_t *g = &golden_param_request[i];
        const proto_cmd_t c =
            decode_ok(g->node_id, g->id, g->dlc, g->data, PROTO_CMD_PARAM_REQUEST);
        assert_int_equal(c.u.param.op, g->op);
        assert_int_equal(c.u.param.index, g->index);
        assert_int_equal(c.u.param.value, g->value);
        if (g->index < PARAM_COUNT) {
            seen_index |= UINT64_C(1) << g->index;
        }
    }
    assert_int_equal(seen_index, (UINT64_C(1) << PARAM_COUNT) - 1u); /* every DBC index exercised */
}

/* ---------------------------------------------------------------- robot->host */

/* A robot->host id addressed to this node is not a command. */
static void assert_rejected_as_unknown(uint8_t node, uint16_t id, uint8_t dlc,
                                       const uint8_t data[8])
{
    const hal_can_frame_t f = frame_of(id, dlc, data);
    proto_cmd_t cmd;
    assert_int_equal(proto_decode_frame(node, &f, &cmd), PROTO_ERR_UNKNOWN);
}

static void test_proto_encode_heartbeat_golden_matches_cantools(void **state)
{
    (void)state;
    for (size_t i = 0; i < GOLDEN_HEARTBEAT_N; i++) {
        const golden_heartbeat_t *g = &golden_heartbeat[i];
        const proto_heartbeat_t hb = {.state = (uint8_t)g->state, .faults = (uint8_t)g->faults,
                                      .warnings = (uint8_t)g->warnings,
                                      .rx_errors = (uint16_t)g->rx_errors,
                                      .counter = (uint8_t)g->counter};
        hal_can_frame_t f;
        memset(&f, 0xEE, sizeof f);
        proto_encode_heartbeat(g->node_id, &hb, &f);
        assert_frame(&f, g->id, g->dlc, g->data, g->what);

        struct ddrive_can_heartbeat_t m;
        assert_int_equal(ddrive_can_heartbeat_unpack(&m, g->data, g->dlc), 0);
        assert_int_equal(m.state, g->state);
        assert_int_equal(m.faults, g->faults);
        assert_int_equal(m.warnings, g->warnings);
        assert_int_equal(m.rx_errors, g->rx_errors);
        assert_int_equal(m.counter, g->counter);
        assert_rejected_as_unknown(g->node_id, g->id, g->dlc, g->data);
    }
}

static void test_proto_encode_param_response_golden_matches_cantools(void **state)
{
    (void)state;
    for (size_t i = 0; i < GOLDEN_PARAM_RESPONSE_N; i++) {
        const golden_param_response_t *g = &golden_param_response[i];
        const proto_param_response_t r = {.op = (uint8_t)g->op, .index = (uint8_t)g->index,
                                          .status = (uint8_t)g->status,
                                          .value = (int32_t)g->value};
        hal_can_frame_t f;
        memset(&f, 0xEE, sizeof f);
        proto_encode_param_response(g->node_id, &r, &f);
        assert_frame(&f, g->id, g->dlc, g->data, g->what);

        struct ddrive_can_param_response_t m;
        assert_int_equal(ddrive_can_param_response_unpack(&m, g->data, g->dlc), 0);
        assert_int_equal(m.op, g->op);
        assert_int_equal(m.index, g->index);
        assert_int_equal(m.status, g->status);
        assert_int_equal(m.value, g->value); /* one raw field: gen_codec.py */
        assert_rejected_as_unknown(g->node_id, g->id, g->dlc, g->data);
    }
}

static void test_proto_encode_odom_pose_golden_matches_cantools(void **state)
{
    (void)state;
    for (size_t i = 0; i < GOLDEN_ODOM_POSE_N; i++) {
        const golden_odom_pose_t *g = &golden_odom_pose[i];
        const proto_pose_t p = {.x_100um = (int32_t)g->x, .y_100um = (int32_t)g->y,
                                .theta_100urad = (int32_t)g->theta};
        hal_can_frame_t f;
        memset(&f, 0xEE, sizeof f);
        proto_encode_odom_pose(g->node_id, &p, &f);
        assert_frame(&f, g->id, g->dlc, g->data, g->what);

        struct ddrive_can_odom_pose_t m;
        assert_int_equal(ddrive_can_odom_pose_unpack(&m, g->data, g->dlc), 0);
        assert_int_equal(m.x, g->x);
        assert_int_equal(m.y, g->y);
        assert_int_equal(m.theta, g->theta);
        assert_rejected_as_unknown(g->node_id, g->id, g->dlc, g->data);
    }
}

static void test_proto_encode_sim_truth_golden_matches_cantools(void **state)
{
    (void)state;
    for (size_t i = 0; i < GOLDEN_SIM_TRUTH_N; i++) {
        const golden_sim_truth_t *g = &golden_sim_truth[i];
        const proto_pose_t p = {.x_100um = (int32_t)g->x, .y_100um = (int32_t)g->y,
                                .theta_100urad = (int32_t)g->theta};
        hal_can_frame_t f;
        memset(&f, 0xEE, sizeof f);
        proto_encode_sim_truth(g->node_id, &p, &f);
        assert_frame(&f, g->id, g->dlc, g->data, g->what);

        struct ddrive_can_sim_truth_t m;
        assert_int_equal(ddrive_can_sim_truth_unpack(&m, g->data, g->dlc), 0);
        assert_int_equal(m.x, g->x);
        assert_int_equal(m.y, g->y);
        assert_int_equal(m.theta, g->theta);
        assert_rejected_as_unknown(g->node_id, g->id, g->dlc, g->data);
    }
}

static void test_proto_encode_odom_twist_golden_matches_cantools(void **state)
{
    (void)state;
    for (size_t i = 0; i < GOLDEN_ODOM_TWIST_N; i++) {
        const golden_odom_twist_t *g = &golden_odom_twist[i];
        const proto_twist_t t = {.linear_mm_s = (int32_t)g->linear,
                                 .angular_mrad_s = (int32_t)g->angular};
        hal_can_frame_t f;
        memset(&f, 0xEE, sizeof f);
        proto_encode_odom_twist(g->node_id, &t, &f);
        assert_frame(&f, g->id, g->dlc, g->data, g->what);

        struct ddrive_can_odom_twist_t m;
        assert_int_equal(ddrive_can_odom_twist_unpack(&m, g->data, g->dlc), 0);
        assert_int_equal(m.linear, g->linear);
        assert_int_equal(m.angular, g->angular);
        assert_rejected_as_unknown(g->node_id, g->id, g->dlc, g->data);
    }
}

static void test_proto_encode_wheel_state_golden_matches_cantools(void **state)
{
    (void)state;
    for (size_t i = 0; i < GOLDEN_WHEEL_STATE_N; i++) {
        const golden_wheel_state_t *g = &golden_wheel_state[i];
        const proto_wheel_state_t w = {.left_speed_crad_s = (int32_t)g->left_speed,
                                       .right_speed_crad_s = (int32_t)g->right_speed,
                                       .left_voltage_10mv = (int32_t)g->left_voltage,
                                       .right_voltage_10mv = (int32_t)g->right_voltage};
        hal_can_frame_t f;
        memset(&f, 0xEE, sizeof f);
        proto_encode_wheel_state(g->node_id, &w, &f);
        assert_frame(&f, g->id, g->dlc, g->data, g->what);

        struct ddrive_can_wheel_state_t m;
        assert_int_equal(ddrive_can_wheel_state_unpack(&m, g->data, g->dlc), 0);
        assert_int_equal(m.left_speed, g->left_speed);
        assert_int_equal(m.right_speed, g->right_speed);
        assert_int_equal(m.left_voltage, g->left_voltage);
        assert_int_equal(m.right_voltage, g->right_voltage);
        assert_rejected_as_unknown(g->node_id, g->id, g->dlc, g->data);
    }
}

static void test_proto_encode_power_state_golden_matches_cantools(void **state)
{
    (void)state;
    for (size_t i = 0; i < GOLDEN_POWER_STATE_N; i++) {
        const golden_power_state_t *g = &golden_power_state[i];
        const proto_power_state_t p = {.left_current_ma = (int32_t)g->left_current,
                                       .right_current_ma = (int32_t)g->right_current,
                                       .battery_voltage_10mv = (uint32_t)g->battery_voltage};
        hal_can_frame_t f;
        memset(&f, 0xEE, sizeof f);
        proto_encode_power_state(g->node_id, &p, &f);
        assert_frame(&f, g->id, g->dlc, g->data, g->what);

        struct ddrive_can_power_state_t m;
        assert_int_equal(ddrive_can_power_state_unpack(&m, g->data, g->dlc), 0);
        assert_int_equal(m.left_current, g->left_current);
        assert_int_equal(m.right_current, g->right_current);
        assert_int_equal(m.battery_voltage, g->battery_voltage);
        assert_rejected_as_unknown(g->node_id, g->id, g->dlc, g->data);
    }
}

static void test_proto_encode_calib_status_golden_matches_cantools(void **state)
{
    (void)state;
    for (size_t i = 0; i < GOLDEN_CALIB_STATUS_N; i++) {
        const golden_calib_status_t *g = &golden_calib_status[i];
        const proto_calib_status_t p = {.step = (uint8_t)g->step, .side = (uint8_t)g->side,
                                        .progress = (uint8_t)g->progress, .result = (uint8_t)g->result};
        hal_can_frame_t f;
        memset(&f, 0xEE, sizeof f);
        proto_encode_calib_status(g->node_id, &p, &f);
        assert_frame(&f, g->id, g->dlc, g->data, g->what);
        assert_rejected_as_unknown(g->node_id, g->id, g->dlc, g->data);
    }
}

static void test_proto_encode_alive_counters_golden_matches_cantools(void **state)
{
    (void)state;
    for (size_t i = 0; i < GOLDEN_ALIVE_COUNTERS_N; i++) {
        const golden_alive_counters_t *g = &golden_alive_counters[i];
        e2e_rx_t last[DDRIVE_E2E_SLOTS];
        memset(last, 0, sizeof last);
        last[DDRIVE_E2E_SLOT_SET_STATE].last = (uint8_t)g->e2e_set_state;
        last[DDRIVE_E2E_SLOT_CMD_VELOCITY].last = (uint8_t)g->e2e_cmd_velocity;
        last[DDRIVE_E2E_SLOT_CMD_WHEELS].last = (uint8_t)g->e2e_cmd_wheels;
        last[DDRIVE_E2E_SLOT_CMD_GOTO].last = (uint8_t)g->e2e_cmd_goto;
        hal_can_frame_t f;
        memset(&f, 0xEE, sizeof f);
        proto_encode_alive_counters(g->node_id, last, &f);
        assert_frame(&f, g->id, g->dlc, g->data, g->what);
        assert_rejected_as_unknown(g->node_id, g->id, g->dlc, g->data);
    }
}

/* ---------------------------------------------------------------- saturation */

static void test_proto_encode_odom_pose_beyond_width_saturates_like_cantools(void **state)
{
    (void)state;
    for (size_t i = 0; i < GOLDEN_SAT_ODOM_POSE_N; i++) {
        const golden_sat_odom_pose_t *g = &golden_sat_odom_pose[i];
        const proto_pose_t p = {.x_100um = (int32_t)g->in_x, .y_100um = (int32_t)g->in_y,
                                .theta_100urad = (int32_t)g->in_theta};
        hal_can_frame_t f;
        proto_encode_odom_pose(1u, &p, &f);
        assert_memory_equal(f.data, g->data, 8);
    }
}

static void test_proto_encode_sim_truth_beyond_width_saturates_like_cantools(void **state)
{
    (void)state;
    for (size_t i = 0; i < GOLDEN_SAT_SIM_TRUTH_N; i++) {
        const golden_sat_sim_truth_t *g = &golden_sat_sim_truth[i];
        const proto_pose_t p = {.x_100um = (int32_t)g->in_x, .y_100um = (int32_t)g->in_y,
                                .theta_100urad = (int32_t)g->in_theta};
        hal_can_frame_t f;
        proto_encode_sim_truth(1u, &p, &f);
        assert_memory_equal(f.data, g->data, 8);
    }
}

static void test_proto_encode_odom_twist_beyond_width_saturates_like_cantools(void **state)
{
    (void)state;
    for (size_t i = 0; i < GOLDEN_SAT_ODOM_TWIST_N; i++) {
        const golden_sat_odom_twist_t *g = &golden_sat_odom_twist[i];
        const proto_twist_t t = {.linear_mm_s = (int32_t)g->in_linear,
                                 .angular_mrad_s = (int32_t)g->in_angular};
        hal_can_frame_t f;
        proto_encode_odom_twist(1u, &t, &f);
        assert_memory_equal(f.data, g->data, 8);
    }
}

static void test_proto_encode_wheel_state_beyond_width_saturates_like_cantools(void **state)
{
    (void)state;
    for (size_t i = 0; i < GOLDEN_SAT_WHEEL_STATE_N; i++) {
        const golden_sat_wheel_state_t *g = &golden_sat_wheel_state[i];
        const proto_wheel_state_t w = {.left_speed_crad_s = (int32_t)g->in_left_speed,
                                       .right_speed_crad_s = (int32_t)g->in_right_speed,
                                       .left_voltage_10mv = (int32_t)g->in_left_voltage,
                                       .right_voltage_10mv = (int32_t)g->in_right_voltage};
        hal_can_frame_t f;
        proto_encode_wheel_state(1u, &w, &f);
        assert_memory_equal(f.data, g->data, 8);
    }
}

static void test_proto_encode_power_state_beyond_width_saturates_like_cantools(void **state)
{
    (void)state;
    for (size_t i = 0; i < GOLDEN_SAT_POWER_STATE_N; i++) {
        const golden_sat_power_state_t *g = &golden_sat_power_state[i];
        const proto_power_state_t p = {.left_current_ma = (int32_t)g->in_left_current,
                                       .right_current_ma = (int32_t)g->in_right_current,
                                       .battery_voltage_10mv = (uint32_t)g->in_battery_voltage};
        hal_can_frame_t f;
        proto_encode_power_state(1u, &p, &f);
        assert_memory_equal(f.data, g->data, 8);
    }
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_proto_decode_frame_golden_estop_matches_cantools),
        cmocka_unit_test(test_proto_decode_frame_golden_estop_broadcast_every_node),
        cmocka_unit_test(test_proto_decode_frame_golden_clear_faults_matches_cantools),
        cmocka_unit_test(test_proto_decode_frame_golden_set_state_matches_cantools),
        cmocka_unit_test(test_proto_decode_frame_golden_cmd_velocity_matches_cantools),
        cmocka_unit_test(test_proto_decode_frame_golden_cmd_wheels_matches_cantools),
        cmocka_unit_test(test_proto_decode_frame_golden_set_pose_matches_cantools),
        cmocka_unit_test(test_proto_decode_frame_golden_param_request_matches_cantools),
        cmocka_unit_test(test_proto_encode_heartbeat_golden_matches_cantools),
        cmocka_unit_test(test_proto_encode_param_response_golden_matches_cantools),
        cmocka_unit_test(test_proto_encode_odom_pose_golden_matches_cantools),
        cmocka_unit_test(test_proto_encode_sim_truth_golden_matches_cantools),
        cmocka_unit_test(test_proto_encode_odom_twist_golden_matches_cantools),
        cmocka_unit_test(test_proto_encode_wheel_state_golden_matches_cantools),
        cmocka_unit_test(test_proto_encode_power_state_golden_matches_cantools),
        cmocka_unit_test(test_proto_encode_calib_status_golden_matches_cantools),
        cmocka_unit_test(test_proto_encode_alive_counters_golden_matches_cantools),
        cmocka_unit_test(test_proto_encode_odom_pose_beyond_width_saturates_like_cantools),
        cmocka_unit_test(test_proto_encode_sim_truth_beyond_width_saturates_like_cantools),
        cmocka_unit_test(test_proto_encode_odom_twist_beyond_width_saturates_like_cantools),
        cmocka_unit_test(test_proto_encode_wheel_state_beyond_width_saturates_like_cantools),
        cmocka_unit_test(test_proto_encode_power_state_beyond_width_saturates_like_cantools),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
