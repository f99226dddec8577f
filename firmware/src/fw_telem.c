/*
 * fw_telem.c - the frames the firmware sends (docs/protocol.md section 8): the
 * telemetry telem.c says is due, the goal reports, CALIB_STATUS and every
 * send's accounting (tx_dropped, CAN_ERROR).
 */
#include "fw_internal.h"

bool fw_send(fw_t *fw, const hal_can_frame_t *f)
{
    if (hal_can_send(fw->hal, f))
        return true;
    fw->tx_dropped++;
    fw->tx_failed = true; /* CAN_ERROR until a heartbeat goes out */
    return false;
}

void fw_telemetry(fw_t *fw, uint32_t now_us)
{
    uint32_t due = telem_due(&fw->telem, now_us);
    hal_can_frame_t f;
    goto_report_t gr;
    if (FW_WITH_GOTO && goto_take_report(&fw->go, now_us, &gr)) {
        proto_goal_status_t gs = { gr.goal_id, gr.status, gr.reason, gr.queued, gr.distance_mm,
                                   gr.heading_error_100urad };
        proto_encode_goal_status(fw->node_id, &gs, &f);
        fw_send(fw, &f);
    }
    if (!due)
        return;
    if (due & TELEM_DUE_HEARTBEAT) {
        if (canq_take_overrun(&fw->rxq))
            safety_note_rx_overrun(&fw->safety);
        proto_heartbeat_t hb = {
            .state = (uint8_t)safety_state(&fw->safety),
            .faults = safety_faults(&fw->safety),
            .warnings = safety_warnings(&fw->safety),
            .rx_errors = fw->rx_errors,
            .counter = fw->hb_counter++,
        };
        proto_encode_heartbeat(fw->node_id, &hb, &f);
        if (fw_send(fw, &f))
            fw->tx_failed = false; /* the CAN_ERROR of earlier failures is out */
        safety_heartbeat_sent(&fw->safety);
        /* where each protected message's sequence stands, for a sender that joins */
        proto_encode_alive_counters(fw->node_id, fw->e2e, &f);
        (void)fw_send(fw, &f);
    }
    if (due & TELEM_DUE_POWER_STATE) {
        proto_power_state_t ps = {
            .left_current_ma = fw->current_ma[HAL_SIDE_LEFT],
            .right_current_ma = fw->current_ma[HAL_SIDE_RIGHT],
            .battery_voltage_10mv = (fw->battery_mv + 5u) / 10u,
        };
        proto_encode_power_state(fw->node_id, &ps, &f);
        (void)fw_send(fw, &f);
    }
    if (due & TELEM_DUE_ODOM_POSE) {
        odom_pose_t op = odom_get_pose(&fw->odom);
        proto_pose_t pose = {
            .x_100um = fx_q16_to_scaled(op.x_m, 10000),
            .y_100um = fx_q16_to_scaled(op.y_m, 10000),
            .theta_100urad = (int32_t)fx_rshift_round64((int64_t)op.theta_rad * 10000, 29),
        };
        proto_encode_odom_pose(fw->node_id, &pose, &f);
        (void)fw_send(fw, &f);
    }
    if (due & TELEM_DUE_ODOM_TWIST) {
        const diffdrive_twist_t t = fw_twist(fw);
        proto_twist_t tw = { .linear_mm_s = fx_q16_to_scaled(t.v_m_s, 1000),
                             .angular_mrad_s = fx_q16_to_scaled(t.w_rad_s, 1000) };
        proto_encode_odom_twist(fw->node_id, &tw, &f);
        (void)fw_send(fw, &f);
    }
    if (due & TELEM_DUE_WHEEL_STATE) {
        proto_wheel_state_t ws = {
            .left_speed_crad_s = fx_q16_to_scaled(fw->speed[HAL_SIDE_LEFT].speed_rad_s, 100),
            .right_speed_crad_s = fx_q16_to_scaled(fw->speed[HAL_SIDE_RIGHT].speed_rad_s, 100),
            .left_voltage_10mv = fx_q16_to_scaled(fw->wheel[HAL_SIDE_LEFT].voltage_v, 100),
            .right_voltage_10mv = fx_q16_to_scaled(fw->wheel[HAL_SIDE_RIGHT].voltage_v, 100),
        };
        proto_encode_wheel_state(fw->node_id, &ws, &f);
        (void)fw_send(fw, &f);
    }
}

void fw_calib_status(fw_t *fw, uint32_t now_us)
{
    const calib_t *c = &fw->calib;
    proto_calib_status_t cs = { .step = (uint8_t)c->step, .side = c->side,
                                .progress = calib_progress(c, now_us), .result = (uint8_t)c->result };
    hal_can_frame_t f;
    proto_encode_calib_status(fw->node_id, &cs, &f);
    fw_send(fw, &f);
    fw->calib_status_us = now_us;
}
