/*
 * fw_dispatch.c - received commands (docs/protocol.md "Command rules"): each
 * decoded frame through its rules (the DBC's Cmd* attributes, generated into
 * ddrive_cmd_rules), then what it asks for; a change of state goes on to
 * fw_transition() (fw_state.c).
 */
#include "fw_internal.h"

/* The E2E verdict on a frame of a protected message (e2e.h, docs/protocol.md
 * section 9): E2E_OK when it is fresh (always with e2e_mode OFF, which also
 * forgets the reference, so CHECK starts afresh). */
static e2e_result_t fw_e2e(fw_t *fw, const ddrive_cmd_rule_t *rule, const proto_cmd_t *c,
                           const hal_can_frame_t *frame)
{
    if (rule->e2e == DDRIVE_CMD_E2E_NONE)
        return E2E_OK;
    e2e_rx_t *rx = &fw->e2e[rule->e2e_slot];
    if (params_get(&fw->params, PARAM_E2E_MODE) != PARAM_E2E_MODE_CHECK) {
        e2e_reset(rx);
        return E2E_OK;
    }
    e2e_result_t r = e2e_check(rx, frame, c->e2e_counter,
                               (uint32_t)params_get(&fw->params, PARAM_E2E_MAX_DELTA),
                               rule->e2e == DDRIVE_CMD_E2E_COUNTER_CRC);
    if (r == E2E_ERR_REPEATED && rule->repeat_fresh)
        r = E2E_OK;
    safety_note_e2e(&fw->safety, r != E2E_OK);
    return r;
}

/* PARAM_RESPONSE to op on index: status st and the value now in force (what a
 * READ reads; 0 for an unknown index). */
void fw_param_answer(fw_t *fw, uint8_t op, uint8_t index, param_status_t st)
{
    proto_param_response_t resp = { .op = op, .index = index, .status = (uint8_t)st,
                                    .value = params_get(&fw->params, (param_index_t)index) };
    hal_can_frame_t f;
    proto_encode_param_response(fw->node_id, &resp, &f);
    (void)fw_send(fw, &f);
}

/* PARAM_REQUEST: answered (a SAVE once its job ran); true when it applied. */
static bool fw_param_request(fw_t *fw, uint8_t op, uint8_t index, int32_t value)
{
    int32_t read; /* params_read's value is the answer's: params_get */
    param_status_t st = PARAM_STATUS_OK;
    safety_state_t state = safety_state(&fw->safety);
    switch (op) {
    case DDRIVE_CAN_PARAM_REQUEST_OP_READ_CHOICE:
        st = params_read(&fw->params, index, &read);
        break;
    case DDRIVE_CAN_PARAM_REQUEST_OP_WRITE_CHOICE:
        st = params_set(&fw->params, index, value, state);
        if (st == PARAM_STATUS_OK && index != PARAM_NODE_ID) /* node_id: after SAVE and restart */
            fw_apply_params(fw);
        break;
    case DDRIVE_CAN_PARAM_REQUEST_OP_SAVE_CHOICE:
        /* a background job (fw_background, before the next step): IDLE or FAULT, no
         * pulse test, one at a time; the job answers once the store is written */
        if ((state != SAFETY_STATE_IDLE && state != SAFETY_STATE_FAULT) ||
            proof_running(&fw->proof) || fw->save_pending) {
            st = PARAM_STATUS_NOT_IN_THIS_STATE;
            break;
        }
        fw->save_index = index;
        fw->save_pending = true;
        return true;
    default: /* LOAD_DEFAULTS: IDLE only, since it resets the IDLE-only geometry too */
        if (state != SAFETY_STATE_IDLE) {
            st = PARAM_STATUS_NOT_IN_THIS_STATE;
        } else {
            params_defaults(&fw->params); /* node_id too: in force after SAVE + restart */
            fw_apply_params(fw);
        }
        break;
    }
    fw_param_answer(fw, op, index, st);
    return st == PARAM_STATUS_OK;
}

/* The twist a CMD_VELOCITY or CMD_WHEELS asks for. One motion path: wheel
 * targets become the twist they imply, so the same speed clamps and
 * acceleration ramps shape both commands. */
static diffdrive_twist_t fw_motion_target(const fw_t *fw, const proto_cmd_t *c)
{
    if (c->kind == PROTO_CMD_VELOCITY) {
        diffdrive_twist_t t = {
            .v_m_s = fx_q16_from_scaled(c->u.velocity.linear_mm_s, 1000),
            .w_rad_s = fx_q16_from_scaled(c->u.velocity.angular_mrad_s, 1000),
        };
        return t;
    }
    diffdrive_wheels_t w = {
        .left_rad_s = fx_q16_from_scaled(c->u.wheels.left_mrad_s, 1000),
        .right_rad_s = fx_q16_from_scaled(c->u.wheels.right_mrad_s, 1000),
    };
    return diffdrive_from_wheels(&fw->dd_cfg, diffdrive_clamp_wheels(&fw->dd_cfg, w));
}

/* One command its rules admitted (fw_dispatch): true when it applied. */
static bool fw_handle(fw_t *fw, const proto_cmd_t *c, uint32_t now_us)
{
    switch (c->kind) {
    case PROTO_CMD_ESTOP:
        fw_estop(fw, now_us);
        return true;
    case PROTO_CMD_SET_STATE:
        if ((!FW_WITH_CALIB && c->u.set_state.request == SAFETY_REQUEST_CALIBRATE) ||
            !safety_request_state(&fw->safety, c->u.set_state.request, now_us))
            return false;
        fw_transition(fw, FW_CAUSE_REQUEST, now_us);
        return true;
    case PROTO_CMD_CLEAR_FAULTS:
        if (!safety_clear_faults(&fw->safety))
            return false;
        fw_transition(fw, FW_CAUSE_CLEAR, now_us);
        return true;
    case PROTO_CMD_VELOCITY:
    case PROTO_CMD_WHEELS:
        fw_goto_abort(fw, GOTO_REASON_MOTION);
        fw->target = fw_motion_target(fw, c);
        return true;
    case PROTO_CMD_SET_POSE:
        /* 0.1 mrad -> Q2.29 rad (|theta| <= 3.2767 rad: the 16-bit signal) */
        odom_reset(&fw->odom, fx_q16_from_scaled(c->u.pose.x_100um, 10000),
                   fx_q16_from_scaled(c->u.pose.y_100um, 10000),
                   fx_div_q(c->u.pose.theta_100urad, 10000, 29));
        return true;
    case PROTO_CMD_GOTO: {
        const goto_goal_t g = { c->u.go.x_mm, c->u.go.y_mm, c->u.go.theta_100urad,
                                c->u.go.goal_id, c->u.go.flags };
        /* a bad goal or a full queue changes nothing; a repeat only feeds */
        return FW_WITH_GOTO && goto_command(&fw->go, &g) != GOTO_CMD_REJECTED;
    }
    case PROTO_CMD_PARAM_REQUEST:
        return fw_param_request(fw, c->u.param.op, c->u.param.index, c->u.param.value);
    }
    return false;
}

/* A decoded command through its rules (the DBC's Cmd* attributes, generated
 * into ddrive_cmd_rules; docs/protocol.md "Command rules"): a safe-direction
 * command is obeyed whenever it is well-formed; any other must be fresh (E2E)
 * and in one of its states; an obeyed fresh command that feeds the watchdog
 * feeds it. Whatever is refused or does not apply changes nothing and counts
 * in rx_errors. */
void fw_dispatch(fw_t *fw, const proto_cmd_t *c, const hal_can_frame_t *frame, uint32_t now_us)
{
    const uint32_t msg = (uint32_t)frame->id & PROTO_MSG_MASK; /* decoded: a command's msg */
    const ddrive_cmd_rule_t *rule = &ddrive_cmd_rules[msg];
    const bool safe = rule->safe == DDRIVE_CMD_SAFE_ALWAYS ||
                      (rule->safe == DDRIVE_CMD_SAFE_BYTE0 && frame->data[0] == rule->safe_byte0);
    const bool fresh = fw_e2e(fw, rule, c, frame) == E2E_OK;
    const bool in_state = (rule->states >> safety_state(&fw->safety)) & 1u;
    if (!safe && (!fresh || !in_state)) {
        fw->rx_errors++;
        return;
    }
    if (!fw_handle(fw, c, now_us))
        fw->rx_errors++;
    else if (rule->feeds_watchdog && fresh)
        safety_feed(&fw->safety, now_us);
}
