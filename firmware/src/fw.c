/*
 * fw.c - the firmware as a whole: ties the modules together in one 1 kHz step
 * (the glue; the transitions, received commands and frames sent are the other
 * fw_*.c files, fw_internal.h).
 *
 * The order inside a step matters and is fixed:
 *   1. sensors: encoder deltas (wrap-safe 16-bit differences), speed estimates,
 *      odometry, currents, battery;
 *   2. received frames, oldest first: ESTOP, state requests, motion targets,
 *      pose reset, parameters (a parameter write takes effect in this step);
 *      an ESTOP latched by fw_can_estop_isr() takes its place among them,
 *      at the latest after the last frame of the step;
 *   3. safety: fault detection on this step's readings, then the watchdog;
 *   4. motion: limits and ramps, wheel control, PWM duty (zero unless ACTIVE);
 *   5. telemetry that is due.
 * So an ESTOP received before a step zeroes the voltage in that same step.
 */
#include "fw_internal.h"

#include <string.h>

#include "nvm.h"

/* Wheel speed estimator bandwidth (rad/s): tuned with wheel_ctl. */
#define FW_SPEED_EST_BW_RAD_S SPEED_EST_DEFAULT_BANDWIDTH_RAD_S

/* Below this wheel speed a wheel commanded to rest is released to 0 V:
 * 0.5 rad/s is 25 mm/s at the default rim, a few counts per 10 ms. */
#define FW_STANDSTILL_RAD_S FX_Q16(1, 2)

/* The modules take the parameters' raw values as is, in these units (1/N of
 * the DBC unit); a DBC scale that does not give exactly them stops the build. */
PARAMS_UNIT_IS(WHEEL_RADIUS, 1000000);      /* um */
PARAMS_UNIT_IS(WHEEL_SEPARATION, 1000000);  /* um */
PARAMS_UNIT_IS(WHEEL_DIAMETER_RATIO, 1000000); /* ppm (E_d) */
PARAMS_UNIT_IS(ENCODER_CPR, 1);             /* counts per rev */
PARAMS_UNIT_IS(MAX_LINEAR_SPEED, 1000);     /* mm/s */
PARAMS_UNIT_IS(MAX_ANGULAR_SPEED, 1000);    /* mrad/s */
PARAMS_UNIT_IS(MAX_LINEAR_ACCEL, 1000);     /* mm/s^2 */
PARAMS_UNIT_IS(MAX_ANGULAR_ACCEL, 1000);    /* mrad/s^2 */
PARAMS_UNIT_IS(SPEED_KP, 1000);             /* mV per rad/s */
PARAMS_UNIT_IS(SPEED_KI, 1000);             /* mV per rad */
PARAMS_UNIT_IS(ODOM_PERIOD, 1);             /* ms */
PARAMS_UNIT_IS(HEARTBEAT_PERIOD, 1);        /* ms */
PARAMS_UNIT_IS(GEAR_RATIO, 1000);           /* 0.001 (wheel_ctl_motor_t) */
PARAMS_UNIT_IS(MOTOR_BACK_EMF, 10000000);   /* 1e-7 V s/rad */
PARAMS_UNIT_IS(MOTOR_RESISTANCE, 10000);    /* 1e-4 ohm */
PARAMS_UNIT_IS(GOAL_POS_TOL, 1000000);      /* um (goto) */
PARAMS_UNIT_IS(GOAL_HEADING_TOL, 1000000);  /* urad */
PARAMS_UNIT_IS(GOAL_BLEND, 1000000);        /* um */

/* Frames decoded per step at most: a full queue; the rest wait a step. */
#define FW_RX_PER_STEP CANQ_CAPACITY

/* The id of a node's ESTOP (PROTO_NODE_BROADCAST: the broadcast one, 0x000). */
#define FW_ESTOP_ID(node) \
    ((uint16_t)(((uint32_t)(node) << PROTO_MSG_BITS) | (DDRIVE_CAN_ESTOP_FRAME_ID & PROTO_MSG_MASK)))

/* Compiler barrier between the ESTOP latch's two words (as CANQ_BARRIER). */
#if defined(__GNUC__)
#define FW_BARRIER() __asm__ __volatile__("" ::: "memory")
#else
#define FW_BARRIER() ((void)0)
#endif

/* The body twist from the wheel speed estimates (smoother than counts over
 * the odometry period): the forward kinematics with the per-side radii. */
diffdrive_twist_t fw_twist(const fw_t *fw)
{
    const diffdrive_wheels_t w = { fw->speed[HAL_SIDE_LEFT].speed_rad_s,
                                   fw->speed[HAL_SIDE_RIGHT].speed_rad_s };
    return diffdrive_from_wheels(&fw->dd_cfg, w);
}

void fw_apply_params(fw_t *fw)
{
    const params_t *p = &fw->params;
    params_safety_cfg(p, &fw->safety_cfg);
    const wheel_ctl_motor_t motor = { params_get(p, PARAM_GEAR_RATIO), params_get(p, PARAM_MOTOR_BACK_EMF),
                                      params_get(p, PARAM_MOTOR_RESISTANCE) };
    wheel_ctl_cfg_from_params(&fw->wheel_cfg, params_get(p, PARAM_SPEED_KP),
                              params_get(p, PARAM_SPEED_KI), params_get(p, PARAM_CURRENT_LIMIT), &motor);
    /* once here, so the step multiplies (no divide on a Cortex-M0+) */
    fw->inv_kcl_a_per_v = fw->wheel_cfg.kcl_v_per_a > 0
                              ? fx_div_q16(FX_Q16_ONE, fw->wheel_cfg.kcl_v_per_a)
                              : 0;
    /* Each module accepts the whole range of the parameter table, so these
     * cannot fail; if one did, the module would keep its previous cfg. */
    bool ok = speed_est_cfg_init(&fw->speed_cfg, params_get(p, PARAM_ENCODER_CPR),
                                 FW_SPEED_EST_BW_RAD_S);
    diffdrive_cfg_set_limits(&fw->dd_cfg, params_get(p, PARAM_MAX_LINEAR_SPEED),
                             params_get(p, PARAM_MAX_ANGULAR_SPEED),
                             params_get(p, PARAM_MAX_LINEAR_ACCEL),
                             params_get(p, PARAM_MAX_ANGULAR_ACCEL));
    /* geometry and resolution: the table's ranges are the modules' ranges */
    const int32_t ratio = params_get(p, PARAM_WHEEL_DIAMETER_RATIO);
    ok = diffdrive_cfg_set_geometry(&fw->dd_cfg, params_get(p, PARAM_WHEEL_RADIUS),
                                    params_get(p, PARAM_WHEEL_SEPARATION), ratio) && ok;
    ok = odom_cfg_init(&fw->odom_cfg, params_get(p, PARAM_WHEEL_RADIUS),
                       params_get(p, PARAM_WHEEL_SEPARATION), params_get(p, PARAM_ENCODER_CPR), ratio) && ok;
    (void)ok;
    if (FW_WITH_GOTO)
        goto_cfg_set(&fw->goto_cfg, params_get(p, PARAM_GOAL_POS_TOL),
                 params_get(p, PARAM_GOAL_HEADING_TOL), params_get(p, PARAM_GOAL_BLEND));
    telem_set_odom_period(&fw->telem, (uint32_t)params_get(p, PARAM_ODOM_PERIOD));
    telem_set_heartbeat_period(&fw->telem, (uint32_t)params_get(p, PARAM_HEARTBEAT_PERIOD));
}

/* CALIB_STATUS period while calibrating (docs/calibration.md) */
#define FW_CALIB_STATUS_US 100000u

void fw_init(fw_t *fw, hal_t *hal, uint32_t now_us, uint8_t node_override)
{
    memset(fw, 0, sizeof *fw);
    fw->hal = hal;
    canq_init(&fw->rxq); /* proof: the memset is proof_init, the whole budget */
    nvm_result_t r = nvm_load(hal, &fw->params);
    safety_init(&fw->safety, now_us);
    safety_set_nvm_defaults(&fw->safety, r != NVM_OK);
    fw->node_id = (uint8_t)params_get(&fw->params, PARAM_NODE_ID);
    if (node_override >= 1 && node_override <= PROTO_NODE_ID_MAX)
        fw->node_id = node_override;
    hal_can_estop_filter(hal, FW_ESTOP_ID(PROTO_NODE_BROADCAST), FW_ESTOP_ID(fw->node_id));
    telem_init(&fw->telem, now_us, (uint32_t)params_get(&fw->params, PARAM_ODOM_PERIOD),
               (uint32_t)params_get(&fw->params, PARAM_HEARTBEAT_PERIOD));
    fw_apply_params(fw);
    for (int s = 0; s < HAL_SIDE_COUNT; s++) {
        speed_est_init(&fw->speed[s]);
        wheel_ctl_init(&fw->wheel[s]);
        fw->enc_prev[s] = hal_encoder_read(hal, (hal_side_t)s);
        hal_pwm_set(hal, (hal_side_t)s, 0);
    }
    odom_init(&fw->odom);
    if (FW_WITH_GOTO)
        goto_init(&fw->go);
    /* targets zero and state_seen BOOT (the memset): BOOT -> IDLE matches no
     * transition row */
    fw->last_step_us = now_us - FW_STEP_PERIOD_US;
}

void fw_can_rx_isr(fw_t *fw, const hal_can_frame_t *frame)
{
    (void)canq_push(&fw->rxq, frame); /* a full queue counts the drop itself */
}

void fw_can_estop_isr(fw_t *fw)
{
    fw->estop_mark = fw->rxq.head; /* before the count: the step reads them the other way */
    FW_BARRIER();
    fw->estop_rx = fw->estop_rx + 1u; /* ours alone, so this RMW is safe */
}

void fw_background(fw_t *fw)
{
    if (!fw->save_pending)
        return;
    fw->save_pending = false;
    /* on the values in force: no step (no frame) since SAVE; the answer once written */
    const bool ok = nvm_save(fw->hal, &fw->params) == NVM_OK;
    if (ok)
        safety_set_nvm_defaults(&fw->safety, false);
    fw_param_answer(fw, DDRIVE_CAN_PARAM_REQUEST_OP_SAVE_CHOICE, fw->save_index,
                    ok ? PARAM_STATUS_OK : PARAM_STATUS_NVM_ERROR);
}

/* CLEAR_FAULTS' pulse test (proof.h), in FAULT only: its voltage on the
 * sides under test, 0 V elsewhere; the verdict goes to safety. */
static void fw_proof(fw_t *fw, uint32_t dt_us, uint32_t now_us)
{
    fw_motion_stop(fw);
    /* V_test / battery, Q16 -> Q15 (0 on a battery too low to judge, or below V_test) */
    q16_t battery_v = fx_q16_from_scaled((int32_t)fw->battery_mv, 1000);
    int32_t duty = fw->battery_mv > WHEEL_CTL_MIN_BATTERY_MV && fw->proof_cfg.volt_v < battery_v
                       ? fx_div_q16(fw->proof_cfg.volt_v, battery_v) >> 1
                       : 0;
    /* this step's over-current, as safety judged it (step 3) */
    const uint8_t causes = safety_causes(&fw->safety);
    for (unsigned s = 0; s < HAL_SIDE_COUNT; s++) {
        q16_t v = proof_step_side(&fw->proof, &fw->proof_cfg, s, fw->enc_delta[s], fw->current_ma[s],
                                  (causes & (SAFETY_FAULT_OVERCURRENT_LEFT << s)) != 0u, dt_us);
        fw->wheel[s].voltage_v = v; /* what the fault checks see next step */
        hal_pwm_set(fw->hal, (hal_side_t)s, (int16_t)(v > 0 ? duty : v < 0 ? -duty : 0));
    }
    proof_advance(&fw->proof, dt_us);
    if (proof_running(&fw->proof))
        return;
    /* the verdict: whatever state it leads to, the motors are at 0 V from this step on */
    fw_motors_off(fw);
    safety_proof_done(&fw->safety, FW_PROOF_FAULTS(fw->proof.passed), FW_PROOF_FAULTS(fw->proof.failed));
    fw_transition(fw, FW_CAUSE_PROOF_DONE, now_us);
}

/* Step 4: limits and ramps, wheel control, PWM duty. */
static void fw_motion(fw_t *fw, uint32_t dt_us, uint32_t now_us)
{
    if (proof_running(&fw->proof)) {
        fw_proof(fw, dt_us, now_us);
        return;
    }
    /* NONE outside ACTIVE, where the motors are off anyway */
    safety_watchdog_action_t wd = safety_watchdog_action(&fw->safety);
    bool enabled = safety_motors_enabled(&fw->safety);
    /* goals steer in ACTIVE (leaving it dropped them: fw_transition); the
     * watchdog stops the robot below (as for CMD_VELOCITY) and the goals wait
     * for the host's next CMD_GOTO (docs/goto.md) */
    if (enabled && FW_WITH_GOTO && goto_engaged(&fw->go))
        fw->target = goto_step(&fw->go, &fw->goto_cfg, &fw->dd_cfg, odom_get_pose(&fw->odom),
                               fw->command, fw_twist(fw));
    if (!enabled || wd == SAFETY_WATCHDOG_COAST) {
        fw_motors_off(fw);
        return;
    }
    if (wd == SAFETY_WATCHDOG_STOP)
        fw->target.v_m_s = fw->target.w_rad_s = 0; /* ramps down at the deceleration limits */
    fw->command = diffdrive_limit(&fw->dd_cfg, fw->target, fw->command, dt_us);
    diffdrive_wheels_t wt = diffdrive_to_wheels(&fw->dd_cfg, fw->command);
    const q16_t target[HAL_SIDE_COUNT] = { wt.left_rad_s, wt.right_rad_s };
    bool at_rest = fw->target.v_m_s == 0 && fw->target.w_rad_s == 0 &&
                   fw->command.v_m_s == 0 && fw->command.w_rad_s == 0;
    /* a reached goal is held with the motors stopped, whatever the estimates */
    const bool hold = FW_WITH_GOTO && goto_holding(&fw->go) && at_rest;
    for (int s = 0; s < HAL_SIDE_COUNT; s++) {
        q16_t speed = fw->speed[s].speed_rad_s;
        int16_t duty = 0;
        if (hold || (at_rest && speed < FW_STANDSTILL_RAD_S && speed > -FW_STANDSTILL_RAD_S)) {
            /* Standstill: the robot is commanded to rest and this wheel has
             * (nearly) stopped. Hand it to 0 V, which brakes it through its
             * back-EMF, instead of letting the PI hunt on single encoder
             * counts (a count is 3.3 mrad; the estimator turns it into a
             * speed spike that kp makes a volt-sized kick). */
            wheel_ctl_reset(&fw->wheel[s]);
        } else {
            duty = wheel_ctl_step(&fw->wheel[s], &fw->wheel_cfg, target[s], speed,
                                  fw->current_ma[s], fw->battery_mv, dt_us);
        }
        hal_pwm_set(fw->hal, (hal_side_t)s, duty);
    }
}

/* Step 4 in CALIBRATING: the calibration drives the motors (calib.h) and,
 * when it ends, sets its results (OK only) and returns to IDLE. Returns
 * false outside CALIBRATING; leaving it any other way (ESTOP, a fault,
 * DISABLE) aborts the run and keeps the old values. */
static bool fw_calibrate(fw_t *fw, const int32_t delta[HAL_SIDE_COUNT], uint32_t now_us)
{
    if (!FW_WITH_CALIB)
        return false;
    calib_t *c = &fw->calib;
    /* started and ended by fw_transition, on entering and leaving CALIBRATING */
    if (safety_state(&fw->safety) != SAFETY_STATE_CALIBRATING || !calib_running(c))
        return false;
    calib_inputs_t in = { .battery_mv = fw->battery_mv };
    for (int s = 0; s < HAL_SIDE_COUNT; s++) {
        in.delta_counts[s] = delta[s];
        in.current_ma[s] = fw->current_ma[s];
        in.speed_rad_s[s] = fw->speed[s].speed_rad_s;
    }
    int16_t duty[HAL_SIDE_COUNT];
    calib_result_t r = calib_step(c, &in, now_us, duty);
    for (int s = 0; s < HAL_SIDE_COUNT; s++) {
        hal_pwm_set(fw->hal, (hal_side_t)s, duty[s]);
        /* the voltage applied, for the safety checks and WHEEL_STATE */
        fw->wheel[s].voltage_v = fx_q16_from_scaled(((int32_t)duty[s] * (int32_t)fw->battery_mv) >> 15, 1000);
    }
    if (r != CALIB_RESULT_RUNNING) {
        if (r == CALIB_RESULT_OK) {
            /* calib checked each against its parameter's range */
            fw->params.raw[PARAM_MOTOR_RESISTANCE] = c->out.resistance_raw;
            fw->params.raw[PARAM_MOTOR_BACK_EMF] = c->out.back_emf_raw;
            fw->params.raw[PARAM_SPEED_KP] = c->out.kp_raw;
            fw->params.raw[PARAM_SPEED_KI] = c->out.ki_raw;
            fw_apply_params(fw);
        }
        safety_calibration_done(&fw->safety, r != CALIB_RESULT_OK);
        fw_transition(fw, FW_CAUSE_CALIB_DONE, now_us);
        fw_calib_status(fw, now_us);
    } else if ((uint32_t)(now_us - fw->calib_status_us) >= FW_CALIB_STATUS_US) {
        fw_calib_status(fw, now_us);
    }
    return true;
}

void fw_step(fw_t *fw, uint32_t now_us)
{
    uint32_t dt_us = now_us - fw->last_step_us; /* unsigned: wrap-safe */
    fw->last_step_us = now_us;

    /* 1. sensors */
    int32_t delta[HAL_SIDE_COUNT];
    for (int s = 0; s < HAL_SIDE_COUNT; s++) {
        uint16_t raw = hal_encoder_read(fw->hal, (hal_side_t)s);
        delta[s] = (int16_t)(uint16_t)(raw - fw->enc_prev[s]);
        fw->enc_prev[s] = raw;
        fw->enc_delta[s] = delta[s];
        speed_est_update(&fw->speed[s], &fw->speed_cfg, delta[s], dt_us);
        fw->current_ma[s] = hal_current_read_ma(fw->hal, (hal_side_t)s);
    }
    fw->battery_mv = hal_battery_read_mv(fw->hal);
    odom_update(&fw->odom, &fw->odom_cfg, delta[HAL_SIDE_LEFT], delta[HAL_SIDE_RIGHT]);

    /* 2. received frames; a latched ESTOP after the frames queued before it
     * (all in the queue, so within FW_RX_PER_STEP), else after the last one */
    const uint32_t estops = fw->estop_rx;
    FW_BARRIER();
    const uint32_t before = fw->estop_mark - fw->rxq.tail; /* frames queued before it */
    bool estop = estops != fw->estop_done;
    fw->estop_done = estops;
    hal_can_frame_t frame;
    for (uint32_t n = 0; n < FW_RX_PER_STEP; n++) {
        if (estop && n == before) {
            fw_estop(fw, now_us);
            estop = false;
        }
        if (!canq_pop(&fw->rxq, &frame))
            break;
        proto_cmd_t cmd;
        proto_result_t r = proto_decode_frame(fw->node_id, &frame, &cmd);
        if (r == PROTO_OK)
            fw_dispatch(fw, &cmd, &frame, now_us);
        else if (r != PROTO_IGNORED)
            fw->rx_errors++;
    }
    if (estop)
        fw_estop(fw, now_us);

    /* 3. safety, on what was applied since the last step */
    safety_inputs_t in;
    for (int s = 0; s < HAL_SIDE_COUNT; s++) {
        in.current_ma[s] = fw->current_ma[s];
        in.voltage_mv[s] = fx_q16_to_scaled(fw->wheel[s].voltage_v, 1000);
        in.speed_mrad_s[s] = fx_q16_to_scaled(fw->speed[s].speed_rad_s, 1000);
        /* (V - kff w) / kcl: the controller's back-EMF and resistance estimates */
        q16_t emf = fx_mul_q16(fw->wheel_cfg.kff_v_per_rad_s, fw->speed[s].speed_rad_s);
        q16_t drive_v = fx_sub_sat(fw->wheel[s].voltage_v, emf);
        in.expected_ma[s] = fx_q16_to_scaled(fx_mul_q16(drive_v, fw->inv_kcl_a_per_v), 1000);
        if (safety_state(&fw->safety) == SAFETY_STATE_CALIBRATING)
            in.expected_ma[s] = 0; /* the motor constants are what is being measured */
    }
    in.battery_mv = fw->battery_mv;
    safety_step(&fw->safety, &fw->safety_cfg, &in, now_us);
    /* the controller's state: bus-off stops the motors in this step (4.) */
    hal_can_error_state_t can = hal_can_error_state(fw->hal);
    safety_can_status(&fw->safety, can != HAL_CAN_ERROR_ACTIVE || fw->tx_failed,
                      can == HAL_CAN_BUS_OFF);
    /* a new fault or bus-off ends a test or a calibration, and its PWM, now */
    fw_transition(fw, can == HAL_CAN_BUS_OFF ? FW_CAUSE_BUS_OFF : FW_CAUSE_SENSE, now_us);

    /* 4. motion, or the calibration */
    if (!fw_calibrate(fw, delta, now_us))
        fw_motion(fw, dt_us, now_us);

    /* 5. telemetry */
    fw_telemetry(fw, now_us);
}

void fw_get_status(const fw_t *fw, fw_status_t *st)
{
    memset(st, 0, sizeof *st);
    st->node_id = fw->node_id;
    st->state = (uint8_t)safety_state(&fw->safety);
    st->faults = safety_faults(&fw->safety);
    st->warnings = safety_warnings(&fw->safety);
    /* Q23.40 m -> Q.20 m -> um: |x| < 2^23 m keeps x_q20 x 10^6 below 2^63;
     * beyond +-2147 m the int32 um saturate */
    st->x_um = fx_sat32(fx_rshift_round64(fx_rshift_round64(fw->odom.x_q40, 20) * 1000000, 20));
    st->y_um = fx_sat32(fx_rshift_round64(fx_rshift_round64(fw->odom.y_q40, 20) * 1000000, 20));
    st->theta_urad = (int32_t)fx_rshift_round64((int64_t)odom_get_pose(&fw->odom).theta_rad * 1000000, 29);
    const diffdrive_twist_t t = fw_twist(fw);
    st->v_um_s = (int32_t)(((int64_t)t.v_m_s * 1000000) >> 16);
    st->omega_urad_s = (int32_t)(((int64_t)t.w_rad_s * 1000000) >> 16);
    for (int s = 0; s < HAL_SIDE_COUNT; s++) {
        st->wheel_speed_mrad_s[s] = fx_q16_to_scaled(fw->speed[s].speed_rad_s, 1000);
        st->voltage_mv[s] = fx_q16_to_scaled(fw->wheel[s].voltage_v, 1000);
    }
    st->odom_period_ms = (uint32_t)params_get(&fw->params, PARAM_ODOM_PERIOD);
    st->tx_dropped = fw->tx_dropped;
}
