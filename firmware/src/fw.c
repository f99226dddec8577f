/*
 * fw.c - the firmware as a whole: ties the modules together in one 1 kHz step.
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
#include "fw.h"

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

/* Features a board may build without (docs/firmware.md): a 16 KiB part leaves
 * out goto and calibration (Makefile, firmware-arm); the simulator has both.
 * Without one, its request (CMD_GOTO, SET_STATE CALIBRATE) is a frame that does
 * not apply: counted in rx_errors, nothing changes. */
#ifndef FW_WITH_GOTO
#define FW_WITH_GOTO 1
#endif
#ifndef FW_WITH_CALIB
#define FW_WITH_CALIB 1
#endif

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
static diffdrive_twist_t fw_twist(const fw_t *fw)
{
    const diffdrive_wheels_t w = { fw->speed[HAL_SIDE_LEFT].speed_rad_s,
                                   fw->speed[HAL_SIDE_RIGHT].speed_rad_s };
    return diffdrive_from_wheels(&fw->dd_cfg, w);
}

static void fw_apply_params(fw_t *fw)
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

static void fw_goto_abort(fw_t *fw, goto_reason_t why)
{
    if (FW_WITH_GOTO)
        (void)goto_abort(&fw->go, why);
}

static void fw_motion_stop(fw_t *fw)
{
    for (int s = 0; s < HAL_SIDE_COUNT; s++)
        wheel_ctl_reset(&fw->wheel[s]);
    fw->target.v_m_s = fw->target.w_rad_s = 0;
    fw->command = fw->target;
}

/* Motors off: zero duty now; controllers, targets and ramps reset. */
static void fw_motors_off(fw_t *fw)
{
    fw_motion_stop(fw);
    for (int s = 0; s < HAL_SIDE_COUNT; s++) {
        hal_pwm_set(fw->hal, (hal_side_t)s, 0);
        fw->wheel[s].voltage_v = 0; /* what the fault checks see next step */
    }
}

/* CALIB_STATUS period while calibrating (docs/calibration.md) */
#define FW_CALIB_STATUS_US 100000u

static void fw_calib_status(fw_t *fw, uint32_t now_us);

/* ---- Transitions (docs/firmware.md section 2) ----------------------------
 * safety.c alone decides the state. Whatever may have changed it (a command,
 * the step's fault detection, bus-off, the end of a test or a calibration),
 * fw_transition() runs right after, and it is the only place the side
 * effects of a change run, from the table below: every row whose cause,
 * from-state and to-state match adds its actions, which then run once, in the
 * order of the FW_ACT_* bits. Nothing else drops goals, ends or starts a
 * pulse test or a calibration (after ODrive's axis.cpp: requests go in, one
 * place changes state, the motors are disarmed in one place). */
enum {
    FW_CAUSE_ESTOP = 0x01u,      /* ESTOP (either path) */
    FW_CAUSE_REQUEST = 0x02u,    /* SET_STATE */
    FW_CAUSE_CLEAR = 0x04u,      /* CLEAR_FAULTS */
    FW_CAUSE_FAULT = 0x08u,      /* a fault bit latched that was not (derived here) */
    FW_CAUSE_BUS_OFF = 0x10u,    /* the CAN controller is bus-off */
    FW_CAUSE_PROOF_DONE = 0x20u, /* the pulse test's verdict */
    FW_CAUSE_CALIB_DONE = 0x40u, /* the calibration ended */
    FW_CAUSE_SENSE = 0x80u,      /* the step's fault detection ran */
    FW_CAUSE_ANY = 0xFFu
};

/* Actions, run in this order. */
#define FW_ACT_END_PROOF 0x01u   /* the pulse test ends without a verdict */
#define FW_ACT_END_CALIB 0x02u   /* the calibration ends, ABORTED, old values kept */
#define FW_ACT_DROP_GOALS 0x04u  /* every goal and path (ABORTED, STOPPED) */
#define FW_ACT_STOP_MOTION 0x08u /* targets, ramps and controllers to zero */
#define FW_ACT_PWM_OFF 0x10u     /* 0 V on both motors in this step */
#define FW_ACT_START_CALIB 0x20u /* a calibration run starts */
#define FW_ACT_START_PROOF 0x40u /* the test of the ENCODER_* faults CLEAR_FAULTS left */
#define FW_ACT_HALT \
    (FW_ACT_END_PROOF | FW_ACT_END_CALIB | FW_ACT_DROP_GOALS | FW_ACT_STOP_MOTION | FW_ACT_PWM_OFF)

#define FW_ST(x) (1u << SAFETY_STATE_##x)
#define FW_ST_ANY ((1u << SAFETY_STATE_COUNT) - 1u)
#define FW_ST_NOT(x) (FW_ST_ANY & ~FW_ST(x))

typedef struct {
    uint8_t causes; /* FW_CAUSE_* bits, any of which matches */
    uint8_t from;   /* FW_ST bits: the state before */
    uint8_t to;     /* ... and after */
    uint8_t act;    /* FW_ACT_* bits */
} fw_transition_t;

static const fw_transition_t fw_transitions[] = {
    /* ESTOP, bus-off and any new fault halt everything, in whatever state */
    { FW_CAUSE_ESTOP | FW_CAUSE_BUS_OFF | FW_CAUSE_FAULT, FW_ST_ANY, FW_ST_ANY, FW_ACT_HALT },
    /* leaving ACTIVE drops every goal, target and path */
    { FW_CAUSE_ANY, FW_ST(ACTIVE), FW_ST_NOT(ACTIVE), FW_ACT_DROP_GOALS | FW_ACT_STOP_MOTION | FW_ACT_PWM_OFF },
    /* ENABLE starts from zero targets, and nothing from before it drives */
    { FW_CAUSE_ANY, FW_ST_NOT(ACTIVE), FW_ST(ACTIVE), FW_ACT_DROP_GOALS | FW_ACT_STOP_MOTION },
    { FW_CAUSE_ANY, FW_ST_NOT(CALIBRATING), FW_ST(CALIBRATING), FW_ACT_STOP_MOTION | FW_ACT_START_CALIB },
    { FW_CAUSE_ANY, FW_ST(CALIBRATING), FW_ST_NOT(CALIBRATING),
      FW_ACT_END_CALIB | FW_ACT_STOP_MOTION | FW_ACT_PWM_OFF },
    /* the pulse test lives in FAULT only */
    { FW_CAUSE_ANY, FW_ST(FAULT), FW_ST_NOT(FAULT), FW_ACT_END_PROOF | FW_ACT_PWM_OFF },
    /* a CLEAR_FAULTS that left an ENCODER_* fault latched: its test */
    { FW_CAUSE_CLEAR, FW_ST(FAULT) | FW_ST(ESTOP), FW_ST(FAULT), FW_ACT_START_PROOF },
};

static void fw_goto_abort(fw_t *fw, goto_reason_t why);

static void fw_start_proof(fw_t *fw)
{
    uint8_t sides = (uint8_t)(safety_proof_wanted(&fw->safety) / SAFETY_FAULT_ENCODER_LEFT);
    /* a test under way runs on (a storm of CLEAR_FAULTS never restarts it); a
     * side whose budget is spent is refused at once (proof.h) */
    if (sides == 0u || proof_running(&fw->proof))
        return;
    proof_cfg_init(&fw->proof_cfg, params_get(&fw->params, PARAM_CURRENT_LIMIT),
                   fw->wheel_cfg.kcl_v_per_a, fw->wheel_cfg.kff_v_per_rad_s,
                   params_get(&fw->params, PARAM_WHEEL_RADIUS), params_get(&fw->params, PARAM_ENCODER_CPR));
    uint8_t spent = (uint8_t)(sides & (uint8_t)~proof_start(&fw->proof, sides));
    if (spent != 0u)
        safety_proof_done(&fw->safety, 0u, (uint8_t)(spent * SAFETY_FAULT_ENCODER_LEFT));
}

static void fw_transition(fw_t *fw, uint8_t cause, uint32_t now_us)
{
    const safety_state_t to = safety_state(&fw->safety);
    const uint8_t faults = safety_faults(&fw->safety);
    if (cause == FW_CAUSE_SENSE && to == fw->state_seen && faults == fw->faults_seen)
        return; /* the step's usual case: nothing changed, no row can match */
    if ((faults & (uint8_t)~fw->faults_seen) != 0u)
        cause = (uint8_t)(cause | FW_CAUSE_FAULT);
    const uint8_t from_bit = (uint8_t)(1u << fw->state_seen), to_bit = (uint8_t)(1u << to);
    uint8_t act = 0u;
    for (unsigned i = 0; i < sizeof fw_transitions / sizeof fw_transitions[0]; i++) {
        const fw_transition_t *t = &fw_transitions[i];
        if ((t->causes & cause) != 0u && (t->from & from_bit) != 0u && (t->to & to_bit) != 0u)
            act = (uint8_t)(act | t->act);
    }
    fw->state_seen = to;
    fw->faults_seen = faults;
    if (act & FW_ACT_END_PROOF)
        proof_abort(&fw->proof);
    if (FW_WITH_CALIB && (act & FW_ACT_END_CALIB) && calib_running(&fw->calib)) {
        calib_abort(&fw->calib);
        fw_calib_status(fw, now_us);
    }
    if (act & FW_ACT_DROP_GOALS)
        fw_goto_abort(fw, GOTO_REASON_STOPPED);
    if (act & FW_ACT_STOP_MOTION)
        fw_motion_stop(fw);
    if (act & FW_ACT_PWM_OFF)
        fw_motors_off(fw);
    if (FW_WITH_CALIB && (act & FW_ACT_START_CALIB)) {
        calib_start(&fw->calib, &fw->params, now_us);
        fw_calib_status(fw, now_us);
    }
    if (act & FW_ACT_START_PROOF)
        fw_start_proof(fw);
}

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

static void fw_estop(fw_t *fw, uint32_t now_us)
{
    safety_estop(&fw->safety);
    fw_transition(fw, FW_CAUSE_ESTOP, now_us);
}

static bool fw_send(fw_t *fw, const hal_can_frame_t *f)
{
    if (hal_can_send(fw->hal, f))
        return true;
    fw->tx_dropped++;
    fw->tx_failed = true; /* CAN_ERROR until a heartbeat goes out */
    return false;
}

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
static void fw_param_answer(fw_t *fw, uint8_t op, uint8_t index, param_status_t st)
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
static void fw_dispatch(fw_t *fw, const proto_cmd_t *c, const hal_can_frame_t *frame, uint32_t now_us)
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

static void fw_telemetry(fw_t *fw, uint32_t now_us)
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
    for (unsigned s = 0; s < HAL_SIDE_COUNT; s++) {
        q16_t v = proof_step_side(&fw->proof, &fw->proof_cfg, s, fw->enc_delta[s],
                                  fw->current_ma[s], dt_us);
        fw->wheel[s].voltage_v = v; /* what the fault checks see next step */
        hal_pwm_set(fw->hal, (hal_side_t)s, (int16_t)(v > 0 ? duty : v < 0 ? -duty : 0));
    }
    proof_advance(&fw->proof, dt_us);
    if (proof_running(&fw->proof))
        return;
    /* the verdict: whatever state it leads to, the motors are at 0 V from this step on */
    fw_motors_off(fw);
    safety_proof_done(&fw->safety, (uint8_t)(fw->proof.passed * SAFETY_FAULT_ENCODER_LEFT),
                      (uint8_t)(fw->proof.failed * SAFETY_FAULT_ENCODER_LEFT));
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

static void fw_calib_status(fw_t *fw, uint32_t now_us)
{
    const calib_t *c = &fw->calib;
    proto_calib_status_t cs = { .step = (uint8_t)c->step, .side = c->side,
                                .progress = calib_progress(c, now_us), .result = (uint8_t)c->result };
    hal_can_frame_t f;
    proto_encode_calib_status(fw->node_id, &cs, &f);
    fw_send(fw, &f);
    fw->calib_status_us = now_us;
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
