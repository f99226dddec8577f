/* proto.c - CAN frames <-> commands/telemetry; contract in proto.h.
 *
 * Layout, lengths, enum ranges and the saturation to each signal's width come from
 * the generated codec (ddrive_can.h, ddrive_can_sat.h); the only fact written here
 * is the id rule (docs/protocol.md §2). tests/unit/firmware/test_codec.c checks the
 * bytes against cantools. */
#include "proto.h"

#include <string.h>

#include "ddrive_can_sat.h"
#include "ddrive_params.h"
#include "ddrive_rules.h"

#ifndef FW_WITH_GOTO
#define FW_WITH_GOTO 1 /* docs/firmware.md section 10 */
#endif

#define MSG_OF(frame_id) ((uint32_t)(frame_id) & PROTO_MSG_MASK)
#define ID_MAX 0x7FFu /* 11-bit identifiers */

static void frame_begin(hal_can_frame_t *frame, uint8_t node_id, uint32_t frame_id,
                        uint32_t dlc)
{
    frame->id = (uint16_t)((((uint32_t)node_id & 0x3Fu) << PROTO_MSG_BITS) | MSG_OF(frame_id));
    frame->dlc = (uint8_t)dlc;
    memset(frame->data, 0, sizeof frame->data);
}

static proto_result_t decode_param_request(const hal_can_frame_t *frame, proto_cmd_t *cmd)
{
    struct ddrive_can_param_request_t m;
    int32_t value;

    (void)ddrive_can_param_request_init(&m);
    (void)ddrive_can_param_request_unpack(&m, frame->data, frame->dlc);
    if (!ddrive_can_param_request_op_is_in_range(m.op)) {
        return PROTO_ERR_RANGE;
    }
    /* The multiplexer get (generated): the raw value, 0 for an index without a parameter. */
    value = ddrive_param_value_get(m.index, m.value);
    cmd->kind = PROTO_CMD_PARAM_REQUEST;
    cmd->u.param.op = m.op;
    cmd->u.param.index = m.index;
    cmd->u.param.value = value;
    return PROTO_OK;
}

proto_result_t proto_decode_frame(uint8_t node_id, const hal_can_frame_t *frame,
                                  proto_cmd_t *cmd)
{
    const uint32_t id = frame->id;
    const uint32_t node = id >> PROTO_MSG_BITS;
    const uint32_t msg = id & PROTO_MSG_MASK;
    const uint32_t dlc = frame->dlc;

    if (id > ID_MAX) {
        return PROTO_IGNORED; /* not a classic 11-bit id: not ours */
    }
    if (node == PROTO_NODE_BROADCAST) {
        if (msg == MSG_OF(DDRIVE_CAN_ESTOP_FRAME_ID)) {
            cmd->kind = PROTO_CMD_ESTOP;
            return PROTO_OK;
        }
        return PROTO_IGNORED;
    }
    if (node != node_id) {
        return PROTO_IGNORED;
    }

    /* The codec's unpack needs at least the message's length; each case
     * checks the exact DLC first, so its return value cannot be an error. */
    switch (msg) {
    case MSG_OF(DDRIVE_CAN_ESTOP_FRAME_ID):
        cmd->kind = PROTO_CMD_ESTOP; /* obeyed whatever its DLC (docs/protocol.md §1) */
        return PROTO_OK;

    case MSG_OF(DDRIVE_CAN_SET_STATE_FRAME_ID): {
        struct ddrive_can_set_state_t m;
        if (dlc != DDRIVE_CAN_SET_STATE_LENGTH) {
            return PROTO_ERR_DLC;
        }
        (void)ddrive_can_set_state_unpack(&m, frame->data, dlc);
        if (!ddrive_can_set_state_request_is_in_range(m.request)) {
            return PROTO_ERR_RANGE;
        }
        cmd->kind = PROTO_CMD_SET_STATE;
        cmd->e2e_counter = m.e2e_counter;
        cmd->u.set_state.request = m.request;
        return PROTO_OK;
    }

    case MSG_OF(DDRIVE_CAN_CLEAR_FAULTS_FRAME_ID):
        if (dlc != DDRIVE_CAN_CLEAR_FAULTS_LENGTH) {
            return PROTO_ERR_DLC;
        }
        cmd->kind = PROTO_CMD_CLEAR_FAULTS;
        return PROTO_OK;

    case MSG_OF(DDRIVE_CAN_CMD_VELOCITY_FRAME_ID): {
        struct ddrive_can_cmd_velocity_t m;
        if (dlc != DDRIVE_CAN_CMD_VELOCITY_LENGTH) {
            return PROTO_ERR_DLC;
        }
        (void)ddrive_can_cmd_velocity_unpack(&m, frame->data, dlc);
        cmd->kind = PROTO_CMD_VELOCITY;
        cmd->e2e_counter = m.e2e_counter;
        cmd->u.velocity.linear_mm_s = m.linear;
        cmd->u.velocity.angular_mrad_s = m.angular;
        return PROTO_OK;
    }

    case MSG_OF(DDRIVE_CAN_CMD_WHEELS_FRAME_ID): {
        struct ddrive_can_cmd_wheels_t m;
        if (dlc != DDRIVE_CAN_CMD_WHEELS_LENGTH) {
            return PROTO_ERR_DLC;
        }
        (void)ddrive_can_cmd_wheels_unpack(&m, frame->data, dlc);
        cmd->kind = PROTO_CMD_WHEELS;
        cmd->e2e_counter = m.e2e_counter;
        cmd->u.wheels.left_mrad_s = m.left;
        cmd->u.wheels.right_mrad_s = m.right;
        return PROTO_OK;
    }

    case MSG_OF(DDRIVE_CAN_SET_POSE_FRAME_ID): {
        struct ddrive_can_set_pose_t m;
        if (dlc != DDRIVE_CAN_SET_POSE_LENGTH) {
            return PROTO_ERR_DLC;
        }
        (void)ddrive_can_set_pose_unpack(&m, frame->data, dlc);
        cmd->kind = PROTO_CMD_SET_POSE;
        cmd->u.pose.x_100um = m.x;
        cmd->u.pose.y_100um = m.y;
        cmd->u.pose.theta_100urad = m.theta;
        return PROTO_OK;
    }

#if FW_WITH_GOTO /* a board without goto: CMD_GOTO is a msg it does not know (rx_errors) */
    case MSG_OF(DDRIVE_CAN_CMD_GOTO_FRAME_ID): {
        struct ddrive_can_cmd_goto_t m;
        if (dlc != DDRIVE_CAN_CMD_GOTO_LENGTH) {
            return PROTO_ERR_DLC;
        }
        (void)ddrive_can_cmd_goto_unpack(&m, frame->data, dlc);
        cmd->kind = PROTO_CMD_GOTO; /* ranges are the goto module's to check */
        cmd->u.go.x_mm = m.x;
        cmd->u.go.y_mm = m.y;
        cmd->u.go.theta_100urad = m.theta;
        cmd->u.go.goal_id = m.goal_id;
        cmd->u.go.flags = m.flags;
        cmd->e2e_counter = m.e2e_counter;
        return PROTO_OK;
    }
#endif

    case MSG_OF(DDRIVE_CAN_PARAM_REQUEST_FRAME_ID):
        if (dlc != DDRIVE_CAN_PARAM_REQUEST_LENGTH) {
            return PROTO_ERR_DLC;
        }
        return decode_param_request(frame, cmd);

    default:
        return PROTO_ERR_UNKNOWN; /* incl. robot->host ids and SIM_TRUTH */
    }
}

void proto_encode_heartbeat(uint8_t node_id, const proto_heartbeat_t *hb,
                            hal_can_frame_t *frame)
{
    frame_begin(frame, node_id, DDRIVE_CAN_HEARTBEAT_FRAME_ID, DDRIVE_CAN_HEARTBEAT_LENGTH);
    ddrive_can_heartbeat_pack_saturated(frame->data, hb->state, hb->faults, hb->warnings,
                                        hb->rx_errors, hb->counter);
}

void proto_encode_param_response(uint8_t node_id, const proto_param_response_t *resp,
                                 hal_can_frame_t *frame)
{
    frame_begin(frame, node_id, DDRIVE_CAN_PARAM_RESPONSE_FRAME_ID,
                DDRIVE_CAN_PARAM_RESPONSE_LENGTH);
    /* 0 for an unknown index */
    ddrive_can_param_response_pack_saturated(frame->data, resp->op, resp->index, resp->status,
                                             ddrive_param_value_set(resp->index, resp->value));
}

void proto_encode_odom_pose(uint8_t node_id, const proto_pose_t *pose,
                            hal_can_frame_t *frame)
{
    frame_begin(frame, node_id, DDRIVE_CAN_ODOM_POSE_FRAME_ID, DDRIVE_CAN_ODOM_POSE_LENGTH);
    ddrive_can_odom_pose_pack_saturated(frame->data, pose->x_100um, pose->y_100um,
                                        pose->theta_100urad);
}

void proto_encode_sim_truth(uint8_t node_id, const proto_pose_t *truth,
                            hal_can_frame_t *frame)
{
    frame_begin(frame, node_id, DDRIVE_CAN_SIM_TRUTH_FRAME_ID, DDRIVE_CAN_SIM_TRUTH_LENGTH);
    ddrive_can_sim_truth_pack_saturated(frame->data, truth->x_100um, truth->y_100um,
                                        truth->theta_100urad);
}

void proto_encode_odom_twist(uint8_t node_id, const proto_twist_t *twist,
                             hal_can_frame_t *frame)
{
    frame_begin(frame, node_id, DDRIVE_CAN_ODOM_TWIST_FRAME_ID, DDRIVE_CAN_ODOM_TWIST_LENGTH);
    ddrive_can_odom_twist_pack_saturated(frame->data, twist->linear_mm_s, twist->angular_mrad_s);
}

void proto_encode_wheel_state(uint8_t node_id, const proto_wheel_state_t *ws,
                              hal_can_frame_t *frame)
{
    frame_begin(frame, node_id, DDRIVE_CAN_WHEEL_STATE_FRAME_ID, DDRIVE_CAN_WHEEL_STATE_LENGTH);
    ddrive_can_wheel_state_pack_saturated(frame->data, ws->left_speed_crad_s,
                                          ws->right_speed_crad_s, ws->left_voltage_10mv,
                                          ws->right_voltage_10mv);
}

void proto_encode_power_state(uint8_t node_id, const proto_power_state_t *ps,
                              hal_can_frame_t *frame)
{
    frame_begin(frame, node_id, DDRIVE_CAN_POWER_STATE_FRAME_ID, DDRIVE_CAN_POWER_STATE_LENGTH);
    ddrive_can_power_state_pack_saturated(frame->data, ps->left_current_ma, ps->right_current_ma,
                                          ps->battery_voltage_10mv);
}

void proto_encode_calib_status(uint8_t node_id, const proto_calib_status_t *cs,
                               hal_can_frame_t *frame)
{
    frame_begin(frame, node_id, DDRIVE_CAN_CALIB_STATUS_FRAME_ID, DDRIVE_CAN_CALIB_STATUS_LENGTH);
    ddrive_can_calib_status_pack_saturated(frame->data, cs->step, cs->side, cs->progress,
                                           cs->result);
}

void proto_encode_goal_status(uint8_t node_id, const proto_goal_status_t *gs,
                              hal_can_frame_t *frame)
{
    frame_begin(frame, node_id, DDRIVE_CAN_GOAL_STATUS_FRAME_ID, DDRIVE_CAN_GOAL_STATUS_LENGTH);
    ddrive_can_goal_status_pack_saturated(frame->data, gs->goal_id, gs->status, gs->reason,
                                          gs->queued, gs->distance_mm, gs->heading_error_100urad);
}

void proto_encode_alive_counters(uint8_t node_id, const e2e_rx_t rx[DDRIVE_E2E_SLOTS],
                                 hal_can_frame_t *frame)
{
    frame_begin(frame, node_id, DDRIVE_CAN_ALIVE_COUNTERS_FRAME_ID, DDRIVE_CAN_ALIVE_COUNTERS_LENGTH);
    /* each counter is 4 bits already (e2e.h): the codec packs it as is */
    const struct ddrive_can_alive_counters_t m = {
        .e2e_set_state = rx[DDRIVE_E2E_SLOT_SET_STATE].last,
        .e2e_cmd_velocity = rx[DDRIVE_E2E_SLOT_CMD_VELOCITY].last,
        .e2e_cmd_wheels = rx[DDRIVE_E2E_SLOT_CMD_WHEELS].last,
        .e2e_cmd_goto = rx[DDRIVE_E2E_SLOT_CMD_GOTO].last,
    };
    (void)ddrive_can_alive_counters_pack(frame->data, &m, DDRIVE_CAN_ALIVE_COUNTERS_LENGTH);
}
