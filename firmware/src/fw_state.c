/*
 * fw_state.c - the transitions (docs/firmware.md section 2).
 *
 * safety.c alone decides the state. Whatever may have changed it (a command,
 * the step's fault detection, bus-off, the end of a test or a calibration),
 * fw_transition() runs right after, and it is the only place the side
 * effects of a change run, from the table below: every row whose cause
 * (FW_CAUSE_*, fw_internal.h), from-state and to-state match adds its
 * actions, which then run once, in the order of the FW_ACT_* bits. Nothing
 * else drops goals, ends or starts a pulse test or a calibration (after
 * ODrive's axis.cpp: requests go in, one place changes state, the motors are
 * disarmed in one place).
 */
#include "fw_internal.h"

/* Actions, run in this order. */
#define FW_ACT_END_PROOF 0x01u   /* the pulse test ends without a verdict */
#define FW_ACT_END_CALIB 0x02u   /* the calibration ends, ABORTED, old values kept */
#define FW_ACT_DROP_GOALS 0x04u  /* every goal and path (ABORTED, STOPPED) */
#define FW_ACT_STOP_MOTION 0x08u /* targets, ramps and controllers to zero */
#define FW_ACT_PWM_OFF 0x10u     /* 0 V on both motors in this step */
#define FW_ACT_START_CALIB 0x20u /* a calibration run starts */
#define FW_ACT_START_PROOF 0x40u /* the test of the drive faults CLEAR_FAULTS left */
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
    /* a CLEAR_FAULTS that left a drive fault (ENCODER_*, OVERCURRENT_*) latched: its test */
    { FW_CAUSE_CLEAR, FW_ST(FAULT) | FW_ST(ESTOP), FW_ST(FAULT), FW_ACT_START_PROOF },
};

void fw_goto_abort(fw_t *fw, goto_reason_t why)
{
    if (FW_WITH_GOTO)
        (void)goto_abort(&fw->go, why);
}

void fw_motion_stop(fw_t *fw)
{
    for (int s = 0; s < HAL_SIDE_COUNT; s++)
        wheel_ctl_reset(&fw->wheel[s]);
    fw->target.v_m_s = fw->target.w_rad_s = 0;
    fw->command = fw->target;
}

/* Motors off: zero duty now; controllers, targets and ramps reset. */
void fw_motors_off(fw_t *fw)
{
    fw_motion_stop(fw);
    for (int s = 0; s < HAL_SIDE_COUNT; s++) {
        hal_pwm_set(fw->hal, (hal_side_t)s, 0);
        fw->wheel[s].voltage_v = 0; /* what the fault checks see next step */
    }
}

static void fw_start_proof(fw_t *fw)
{
    const uint8_t wanted = safety_proof_wanted(&fw->safety);
    /* the sides: OVERCURRENT_* are bits 0 and 1, ENCODER_* bits 3 and 4 */
    uint8_t sides = (uint8_t)((wanted | wanted / SAFETY_FAULT_ENCODER_LEFT) & 3u);
    /* a test under way runs on (a storm of CLEAR_FAULTS never restarts it); a
     * side whose budget is spent is refused at once (proof.h) */
    if (sides == 0u || proof_running(&fw->proof))
        return;
    proof_cfg_init(&fw->proof_cfg, params_get(&fw->params, PARAM_CURRENT_LIMIT),
                   fw->wheel_cfg.kcl_v_per_a, fw->wheel_cfg.kff_v_per_rad_s,
                   params_get(&fw->params, PARAM_WHEEL_RADIUS), params_get(&fw->params, PARAM_ENCODER_CPR));
    uint8_t spent = (uint8_t)(sides & (uint8_t)~proof_start(&fw->proof, sides));
    if (spent != 0u)
        safety_proof_done(&fw->safety, 0u, FW_PROOF_FAULTS(spent));
}

void fw_transition(fw_t *fw, uint8_t cause, uint32_t now_us)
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

void fw_estop(fw_t *fw, uint32_t now_us)
{
    safety_estop(&fw->safety);
    fw_transition(fw, FW_CAUSE_ESTOP, now_us);
}
