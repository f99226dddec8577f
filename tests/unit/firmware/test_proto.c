/* test_proto.c - CMocka tests of frame checking and the encoders' framing
 * (firmware/src/proto.c). Byte-level agreement with cantools is in
 * test_codec.c; here: addressing, DLC and range rules of docs/protocol.md §1-2, §7,
 * hand-computed little-endian bytes, saturation and padding. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include <cmocka.h>

#include "proto.h"
#include "params.h"

#define NODE 1u

/* msg numbers from docs/protocol.md §3 (written independently of the DBC on purpose) */
enum {
    MSG_ESTOP = 0x00, MSG_HEARTBEAT = 0x01, MSG_SET_STATE = 0x02, MSG_CLEAR_FAULTS = 0x03,
    MSG_CMD_VELOCITY = 0x04, MSG_CMD_WHEELS = 0x05, MSG_CMD_GOTO = 0x06, MSG_SET_POSE = 0x07,
    MSG_PARAM_REQUEST = 0x08, MSG_PARAM_RESPONSE = 0x09, MSG_ODOM_POSE = 0x0A,
    MSG_ODOM_TWIST = 0x0B, MSG_WHEEL_STATE = 0x0C, MSG_POWER_STATE = 0x0D, MSG_GOAL_STATUS = 0x0E,
    MSG_SIM_TRUTH = 0x1F
};

static hal_can_frame_t mk(uint32_t node, uint32_t msg, uint8_t dlc)
{
    hal_can_frame_t f;
    memset(&f, 0, sizeof f);
    f.id = (uint16_t)(node << 5 | msg);
    f.dlc = dlc;
    return f;
}

/* Decode, and check *cmd is untouched unless PROTO_OK. */
static proto_result_t decode(uint8_t node, const hal_can_frame_t *f, proto_cmd_t *cmd)
{
    proto_cmd_t sentinel;
    memset(&sentinel, 0xA5, sizeof sentinel);
    *cmd = sentinel;
    const proto_result_t r = proto_decode_frame(node, f, cmd);
    if (r != PROTO_OK) {
        assert_memory_equal(cmd, &sentinel, sizeof sentinel);
    }
    return r;
}

/* Host->robot messages with their DBC DLCs as docs/protocol.md §3 gives them. */
static const struct { uint32_t msg; uint8_t dlc; } host_msgs[] = {
    {MSG_SET_STATE, 3}, {MSG_CLEAR_FAULTS, 0}, {MSG_CMD_VELOCITY, 6},
    {MSG_CMD_WHEELS, 8}, {MSG_CMD_GOTO, 8}, {MSG_SET_POSE, 8}, {MSG_PARAM_REQUEST, 8},
};
#define N_HOST_MSGS (sizeof host_msgs / sizeof host_msgs[0])

static void test_proto_decode_frame_estop_any_dlc_obeyed(void **state)
{
    (void)state;
    for (uint8_t dlc = 0; dlc <= 8u; dlc++) {
        proto_cmd_t c;
        hal_can_frame_t f = mk(NODE, MSG_ESTOP, dlc);
        memset(f.data, 0xFF, sizeof f.data);
        assert_int_equal(decode(NODE, &f, &c), PROTO_OK);
        assert_int_equal(c.kind, PROTO_CMD_ESTOP);
    }
}

static void test_proto_decode_frame_broadcast_estop_any_dlc_obeyed(void **state)
{
    (void)state;
    for (uint8_t node = 1; node <= 62u; node++) {
        for (uint8_t dlc = 0; dlc <= 8u; dlc++) {
            proto_cmd_t c;
            const hal_can_frame_t f = mk(0u, MSG_ESTOP, dlc); /* id 0x000 */
            assert_int_equal(f.id, 0x000);
            assert_int_equal(decode(node, &f, &c), PROTO_OK);
            assert_int_equal(c.kind, PROTO_CMD_ESTOP);
        }
    }
}

static void test_proto_decode_frame_broadcast_other_msg_ignored(void **state)
{
    (void)state;
    for (uint32_t msg = 1; msg < 32u; msg++) {
        proto_cmd_t c;
        const hal_can_frame_t f = mk(0u, msg, 8u);
        assert_int_equal(decode(NODE, &f, &c), PROTO_IGNORED);
    }
    /* A zero-DLC CLEAR_FAULTS/SET_STATE to node 0 is not an error either. */
    proto_cmd_t c;
    const hal_can_frame_t f = mk(0u, MSG_CLEAR_FAULTS, 0u);
    assert_int_equal(decode(NODE, &f, &c), PROTO_IGNORED);
}

static void test_proto_decode_frame_other_node_ignored_even_if_bad(void **state)
{
    (void)state;
    const uint32_t others[] = {2u, 3u, 31u, 62u, 63u};
    for (size_t n = 0; n < sizeof others / sizeof others[0]; n++) {
        for (uint32_t msg = 0; msg < 32u; msg++) {
            for (uint8_t dlc = 0; dlc <= 8u; dlc += 4u) {
                proto_cmd_t c;
                hal_can_frame_t f = mk(others[n], msg, dlc);
                memset(f.data, 0xFF, sizeof f.data); /* would be out of range */
                assert_int_equal(decode(NODE, &f, &c), PROTO_IGNORED);
            }
        }
    }
}

static void test_proto_decode_frame_node62_addressed_decoded(void **state)
{
    (void)state;
    proto_cmd_t c;
    hal_can_frame_t f = mk(62u, MSG_SET_STATE, 3u);
    f.data[0] = 1u;
    assert_int_equal(f.id, 0x7C2);
    assert_int_equal(decode(62u, &f, &c), PROTO_OK);
    assert_int_equal(c.kind, PROTO_CMD_SET_STATE);
    assert_int_equal(c.u.set_state.request, DDRIVE_CAN_SET_STATE_REQUEST_ENABLE_CHOICE);
    assert_int_equal(decode(NODE, &f, &c), PROTO_IGNORED);
}

static void test_proto_decode_frame_id_beyond_11_bits_ignored(void **state)
{
    (void)state;
    proto_cmd_t c;
    hal_can_frame_t f = mk(NODE, MSG_ESTOP, 0u);
    f.id = (uint16_t)(0x800u | f.id); /* would alias node 1 / node 0 if masked */
    assert_int_equal(decode(NODE, &f, &c), PROTO_IGNORED);
    f.id = 0x800u;
    assert_int_equal(decode(NODE, &f, &c), PROTO_IGNORED);
    /* Even an out-of-contract node id (> 63) never matches a non-11-bit id. */
    f = mk(65u, MSG_ESTOP, 0u);
    assert_int_equal(f.id, 0x820);
    assert_int_equal(decode(65u, &f, &c), PROTO_IGNORED);
}

static void test_proto_decode_frame_wrong_dlc_rejected(void **state)
{
    (void)state;
    for (size_t i = 0; i < N_HOST_MSGS; i++) {
        for (uint8_t dlc = 0; dlc <= 8u; dlc++) {
            proto_cmd_t c;
            hal_can_frame_t f = mk(NODE, host_msgs[i].msg, dlc);
            const proto_result_t r = decode(NODE, &f, &c);
            if (dlc == host_msgs[i].dlc) {
                assert_int_equal(r, PROTO_OK);
            } else {
                assert_int_equal(r, PROTO_ERR_DLC);
            }
        }
        /* A DLC code above 8 (CAN FD-style or a corrupt driver value) is wrong too. */
        proto_cmd_t c;
        hal_can_frame_t f = mk(NODE, host_msgs[i].msg, 15u);
        assert_int_equal(decode(NODE, &f, &c), PROTO_ERR_DLC);
    }
}

static void test_proto_decode_frame_unknown_msg_rejected(void **state)
{
    (void)state;
    for (uint32_t msg = 0; msg < 32u; msg++) {
        int host = msg == MSG_ESTOP;
        for (size_t i = 0; i < N_HOST_MSGS; i++) {
            host |= host_msgs[i].msg == msg;
        }
        if (host) {
            continue;
        }
        for (uint8_t dlc = 0; dlc <= 8u; dlc++) {
            proto_cmd_t c;
            const hal_can_frame_t f = mk(NODE, msg, dlc);
            assert_int_equal(decode(NODE, &f, &c), PROTO_ERR_UNKNOWN);
        }
    }
}

static void test_proto_decode_frame_robot_to_host_id_rejected(void **state)
{
    (void)state;
    const struct { uint32_t msg; uint8_t dlc; } r2h[] = {
        {MSG_HEARTBEAT, 6}, {MSG_PARAM_RESPONSE, 8}, {MSG_ODOM_POSE, 8}, {MSG_ODOM_TWIST, 4},
        {MSG_WHEEL_STATE, 8}, {MSG_POWER_STATE, 8}, {MSG_GOAL_STATUS, 8}, {MSG_SIM_TRUTH, 8},
    };
    for (size_t i = 0; i < sizeof r2h / sizeof r2h[0]; i++) {
        proto_cmd_t c;
        const hal_can_frame_t f = mk(NODE, r2h[i].msg, r2h[i].dlc);
        assert_int_equal(decode(NODE, &f, &c), PROTO_ERR_UNKNOWN);
    }
}

static void test_proto_decode_frame_set_state_request_range(void **state)
{
    (void)state;
    for (uint32_t req = 0; req < 256u; req++) {
        proto_cmd_t c;
        hal_can_frame_t f = mk(NODE, MSG_SET_STATE, 3u);
        f.data[0] = (uint8_t)req;
        const proto_result_t r = decode(NODE, &f, &c);
        if (req <= 2u) { /* DISABLE, ENABLE, CALIBRATE */
            assert_int_equal(r, PROTO_OK);
            assert_int_equal(c.kind, PROTO_CMD_SET_STATE);
            assert_int_equal(c.u.set_state.request, req);
        } else {
            assert_int_equal(r, PROTO_ERR_RANGE);
        }
    }
}

static void test_proto_decode_frame_param_request_op_range(void **state)
{
    (void)state;
    for (uint32_t op = 0; op < 256u; op++) {
        proto_cmd_t c;
        hal_can_frame_t f = mk(NODE, MSG_PARAM_REQUEST, 8u);
        f.data[0] = (uint8_t)op;
        f.data[1] = 13u; /* odom_period */
        f.data[4] = 0x39; f.data[5] = 0x30; /* 12345 */
        const proto_result_t r = decode(NODE, &f, &c);
        if (op <= 3u) {
            assert_int_equal(r, PROTO_OK);
            assert_int_equal(c.u.param.op, op);
            assert_int_equal(c.u.param.index, 13);
            assert_int_equal(c.u.param.value, 12345);
        } else {
            assert_int_equal(r, PROTO_ERR_RANGE);
        }
    }
}

static void test_proto_decode_frame_param_request_unknown_index_passed_through(void **state)
{
    (void)state;
    const uint8_t indices[] = {(uint8_t)PARAM_COUNT, 99u, 255u};
    for (size_t i = 0; i < sizeof indices; i++) {
        proto_cmd_t c;
        hal_can_frame_t f = mk(NODE, MSG_PARAM_REQUEST, 8u);
        f.data[0] = 1u;
        f.data[1] = indices[i];
        f.data[4] = 0x78; f.data[5] = 0x56; f.data[6] = 0x34; f.data[7] = 0x12;
        assert_int_equal(decode(NODE, &f, &c), PROTO_OK);
        assert_int_equal(c.kind, PROTO_CMD_PARAM_REQUEST);
        assert_int_equal(c.u.param.index, indices[i]);
        assert_int_equal(c.u.param.value, 0); /* the DBC defines no value for it */
    }
}

static void test_proto_decode_frame_param_request_negative_value_passed_through(void **state)
{
    (void)state;
    proto_cmd_t c;
    hal_can_frame_t f = mk(NODE, MSG_PARAM_REQUEST, 8u);
    f.data[0] = 1u;
    f.data[1] = 4u; /* max_linear_speed: min 0, params must see -1 to reject it */
    f.data[4] = 0xFF; f.data[5] = 0xFF; f.data[6] = 0xFF; f.data[7] = 0xFF;
    assert_int_equal(decode(NODE, &f, &c), PROTO_OK);
    assert_int_equal(c.u.param.value, -1);
}

static void test_proto_decode_frame_cmd_velocity_hand_bytes(void **state)
{
    (void)state;
    proto_cmd_t c;
    hal_can_frame_t f = mk(NODE, MSG_CMD_VELOCITY, 6u);
    /* linear -1000 (0xFC18), angular +30000 (0x7530), little-endian; counter 9 */
    f.data[0] = 0x18; f.data[1] = 0xFC; f.data[2] = 0x30; f.data[3] = 0x75; f.data[4] = 0xF9;
    assert_int_equal(decode(NODE, &f, &c), PROTO_OK);
    assert_int_equal(c.e2e_counter, 9); /* the low nibble; the high one is reserved */
    assert_int_equal(c.kind, PROTO_CMD_VELOCITY);
    assert_int_equal(c.u.velocity.linear_mm_s, -1000);
    assert_int_equal(c.u.velocity.angular_mrad_s, 30000);
}

static void test_proto_decode_frame_out_of_dbc_range_motion_passed_through(void **state)
{
    (void)state;
    proto_cmd_t c;
    hal_can_frame_t f = mk(NODE, MSG_CMD_WHEELS, 8u);
    /* left = the 24-bit minimum, right = +200 rad/s (beyond the DBC's +-100): motion clamps */
    f.data[2] = 0x80;
    f.data[3] = 0x40; f.data[4] = 0x0D; f.data[5] = 0x03; /* 200000 */
    assert_int_equal(decode(NODE, &f, &c), PROTO_OK);
    assert_int_equal(c.u.wheels.left_mrad_s, -8388608);
    assert_int_equal(c.u.wheels.right_mrad_s, 200000);
}

static void test_proto_decode_frame_set_pose_negative_24bit_sign_extended(void **state)
{
    (void)state;
    proto_cmd_t c;
    hal_can_frame_t f = mk(NODE, MSG_SET_POSE, 8u);
    f.data[0] = 0xFF; f.data[1] = 0xFF; f.data[2] = 0xFF; /* x = -1 */
    f.data[3] = 0x00; f.data[4] = 0x00; f.data[5] = 0x80; /* y = -2^23 */
    f.data[6] = 0xD8; f.data[7] = 0x85;                   /* theta = -31272 */
    assert_int_equal(decode(NODE, &f, &c), PROTO_OK);
    assert_int_equal(c.u.pose.x_100um, -1);
    assert_int_equal(c.u.pose.y_100um, -8388608);
    assert_int_equal(c.u.pose.theta_100urad, -31272);
}

/* ---------------------------------------------------------------- encoders */

static void test_proto_encode_heartbeat_framing_and_padding(void **state)
{
    (void)state;
    const proto_heartbeat_t hb = {.state = 2, .faults = 0x11, .warnings = 4,
                                  .rx_errors = 0xBEEF, .counter = 0xAB};
    hal_can_frame_t f;
    memset(&f, 0xEE, sizeof f);
    proto_encode_heartbeat(NODE, &hb, &f);
    const uint8_t want[8] = {2, 0x11, 4, 0xEF, 0xBE, 0xAB, 0, 0};
    assert_int_equal(f.id, 0x021);
    assert_int_equal(f.dlc, 6);
    assert_memory_equal(f.data, want, 8);
}

static void test_proto_encode_all_ids_follow_node_rule(void **state)
{
    (void)state;
    const proto_heartbeat_t hb = {0};
    const proto_param_response_t pr = {0};
    const proto_pose_t p = {0};
    const proto_twist_t t = {0};
    const proto_wheel_state_t w = {0};
    const proto_power_state_t ps = {0};
    for (uint32_t node = 1; node <= 62u; node++) {
        hal_can_frame_t f;
        const uint8_t n = (uint8_t)node;
        proto_encode_heartbeat(n, &hb, &f);
        assert_int_equal(f.id, node << 5 | MSG_HEARTBEAT);
        assert_int_equal(f.dlc, 6);
        proto_encode_param_response(n, &pr, &f);
        assert_int_equal(f.id, node << 5 | MSG_PARAM_RESPONSE);
        assert_int_equal(f.dlc, 8);
        proto_encode_odom_pose(n, &p, &f);
        assert_int_equal(f.id, node << 5 | MSG_ODOM_POSE);
        assert_int_equal(f.dlc, 8);
        proto_encode_odom_twist(n, &t, &f);
        assert_int_equal(f.id, node << 5 | MSG_ODOM_TWIST);
        assert_int_equal(f.dlc, 4);
        proto_encode_wheel_state(n, &w, &f);
        assert_int_equal(f.id, node << 5 | MSG_WHEEL_STATE);
        assert_int_equal(f.dlc, 8);
        proto_encode_power_state(n, &ps, &f);
        assert_int_equal(f.id, node << 5 | MSG_POWER_STATE);
        assert_int_equal(f.dlc, 8);
        proto_encode_sim_truth(n, &p, &f);
        assert_int_equal(f.id, node << 5 | MSG_SIM_TRUTH);
        assert_int_equal(f.dlc, 8);
    }
}

static void test_proto_encode_heartbeat_node_beyond_6_bits_keeps_11_bit_id(void **state)
{
    (void)state;
    const proto_heartbeat_t hb = {0};
    hal_can_frame_t f;
    proto_encode_heartbeat(255u, &hb, &f);
    assert_true(f.id <= 0x7FFu);
}

static void test_proto_encode_odom_pose_beyond_24_bits_saturates(void **state)
{
    (void)state;
    /* 900 m and -900 m exceed the 24-bit signal (+-838.8607 m): they clamp. */
    const proto_pose_t p = {.x_100um = 9000000, .y_100um = -9000000, .theta_100urad = 40000};
    hal_can_frame_t f;
    proto_encode_odom_pose(NODE, &p, &f);
    const uint8_t want[8] = {0xFF, 0xFF, 0x7F, 0x00, 0x00, 0x80, 0xFF, 0x7F};
    assert_memory_equal(f.data, want, 8);

    const proto_pose_t q = {.x_100um = INT32_MIN, .y_100um = INT32_MAX, .theta_100urad = INT32_MIN};
    proto_encode_odom_pose(NODE, &q, &f);
    const uint8_t want_q[8] = {0x00, 0x00, 0x80, 0xFF, 0xFF, 0x7F, 0x00, 0x80};
    assert_memory_equal(f.data, want_q, 8);
}

static void test_proto_encode_odom_pose_just_inside_24_bits_exact(void **state)
{
    (void)state;
    const proto_pose_t p = {.x_100um = 8388607, .y_100um = -8388608, .theta_100urad = -1};
    hal_can_frame_t f;
    proto_encode_odom_pose(NODE, &p, &f);
    const uint8_t want[8] = {0xFF, 0xFF, 0x7F, 0x00, 0x00, 0x80, 0xFF, 0xFF};
    assert_memory_equal(f.data, want, 8);
}

static void test_proto_encode_power_state_saturates_and_pads(void **state)
{
    (void)state;
    const proto_power_state_t ps = {.left_current_ma = 9000000, .right_current_ma = -9000000,
                                    .battery_voltage_10mv = 70000u};
    hal_can_frame_t f;
    memset(&f, 0xEE, sizeof f);
    proto_encode_power_state(NODE, &ps, &f);
    /* 24-bit currents: 0x7FFFFF and -0x800000, then the 16-bit battery at 0xFFFF */
    const uint8_t want[8] = {0xFF, 0xFF, 0x7F, 0x00, 0x00, 0x80, 0xFF, 0xFF};
    assert_int_equal(f.dlc, 8);
    assert_memory_equal(f.data, want, 8);
}

static void test_proto_encode_odom_twist_saturates_and_pads(void **state)
{
    (void)state;
    const proto_twist_t t = {.linear_mm_s = -32769, .angular_mrad_s = 32768};
    hal_can_frame_t f;
    memset(&f, 0xEE, sizeof f);
    proto_encode_odom_twist(NODE, &t, &f);
    const uint8_t want[8] = {0x00, 0x80, 0xFF, 0x7F, 0, 0, 0, 0};
    assert_int_equal(f.dlc, 4);
    assert_memory_equal(f.data, want, 8);
}

static void test_proto_encode_param_response_unknown_index_value_zero(void **state)
{
    (void)state;
    const proto_param_response_t r = {.op = 0, .index = PARAM_COUNT, .status = 1, .value = 0x12345678};
    hal_can_frame_t f;
    proto_encode_param_response(NODE, &r, &f);
    const uint8_t want[8] = {0x00, (uint8_t)PARAM_COUNT, 0x01, 0x00, 0x00, 0x00, 0x00, 0x00};
    assert_memory_equal(f.data, want, 8);
}

static void test_proto_encode_param_response_negative_value_bytes(void **state)
{
    (void)state;
    const proto_param_response_t r = {.op = 1, .index = 9, .status = 2, .value = -2};
    hal_can_frame_t f;
    proto_encode_param_response(NODE, &r, &f);
    const uint8_t want[8] = {0x01, 0x09, 0x02, 0x00, 0xFE, 0xFF, 0xFF, 0xFF};
    assert_memory_equal(f.data, want, 8);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_proto_decode_frame_estop_any_dlc_obeyed),
        cmocka_unit_test(test_proto_decode_frame_broadcast_estop_any_dlc_obeyed),
        cmocka_unit_test(test_proto_decode_frame_broadcast_other_msg_ignored),
        cmocka_unit_test(test_proto_decode_frame_other_node_ignored_even_if_bad),
        cmocka_unit_test(test_proto_decode_frame_node62_addressed_decoded),
        cmocka_unit_test(test_proto_decode_frame_id_beyond_11_bits_ignored),
        cmocka_unit_test(test_proto_decode_frame_wrong_dlc_rejected),
        cmocka_unit_test(test_proto_decode_frame_unknown_msg_rejected),
        cmocka_unit_test(test_proto_decode_frame_robot_to_host_id_rejected),
        cmocka_unit_test(test_proto_decode_frame_set_state_request_range),
        cmocka_unit_test(test_proto_decode_frame_param_request_op_range),
        cmocka_unit_test(test_proto_decode_frame_param_request_unknown_index_passed_through),
        cmocka_unit_test(test_proto_decode_frame_param_request_negative_value_passed_through),
        cmocka_unit_test(test_proto_decode_frame_cmd_velocity_hand_bytes),
        cmocka_unit_test(test_proto_decode_frame_out_of_dbc_range_motion_passed_through),
        cmocka_unit_test(test_proto_decode_frame_set_pose_negative_24bit_sign_extended),
        cmocka_unit_test(test_proto_encode_heartbeat_framing_and_padding),
        cmocka_unit_test(test_proto_encode_all_ids_follow_node_rule),
        cmocka_unit_test(test_proto_encode_heartbeat_node_beyond_6_bits_keeps_11_bit_id),
        cmocka_unit_test(test_proto_encode_odom_pose_beyond_24_bits_saturates),
        cmocka_unit_test(test_proto_encode_odom_pose_just_inside_24_bits_exact),
        cmocka_unit_test(test_proto_encode_power_state_saturates_and_pads),
        cmocka_unit_test(test_proto_encode_odom_twist_saturates_and_pads),
        cmocka_unit_test(test_proto_encode_param_response_unknown_index_value_zero),
        cmocka_unit_test(test_proto_encode_param_response_negative_value_bytes),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
