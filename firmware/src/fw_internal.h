/*
 * fw_internal.h - what the files of the firmware as a whole (fw.h) share,
 * private to firmware/src/:
 *   fw.c          the glue: init, the step's order, motion, background, status
 *   fw_state.c    the transitions (docs/firmware.md section 2): the only place
 *                 the side effects of a state change run
 *   fw_dispatch.c received commands through their rules (docs/protocol.md
 *                 "Command rules")
 *   fw_telem.c    the frames the firmware sends (docs/protocol.md section 8)
 * Every function here is the step's (thread context), never an interrupt's.
 */
#ifndef DDRIVE_FW_INTERNAL_H
#define DDRIVE_FW_INTERNAL_H

#include "fw.h"

/* Features a board may build without (docs/firmware.md section 10): a 16 KiB
 * part leaves out goto and calibration (Makefile, firmware-arm); the simulator
 * has both. Without one, its request (CMD_GOTO, SET_STATE CALIBRATE) is a
 * frame that does not apply: counted in rx_errors, nothing changes. */
#ifndef FW_WITH_GOTO
#define FW_WITH_GOTO 1
#endif
#ifndef FW_WITH_CALIB
#define FW_WITH_CALIB 1
#endif

/* What may have changed the state, for fw_transition() (fw_state.c). */
enum {
    FW_CAUSE_ESTOP = 0x01u,      /* ESTOP (either path) */
    FW_CAUSE_REQUEST = 0x02u,    /* SET_STATE */
    FW_CAUSE_CLEAR = 0x04u,      /* CLEAR_FAULTS */
    FW_CAUSE_FAULT = 0x08u,      /* a fault bit latched that was not (derived there) */
    FW_CAUSE_BUS_OFF = 0x10u,    /* the CAN controller is bus-off */
    FW_CAUSE_PROOF_DONE = 0x20u, /* the pulse test's verdict */
    FW_CAUSE_CALIB_DONE = 0x40u, /* the calibration ended */
    FW_CAUSE_SENSE = 0x80u,      /* the step's fault detection ran */
    FW_CAUSE_ANY = 0xFFu
};

/* The drive faults (SAFETY_FAULT_PROOF) of the hal sides in mask (bit s =
 * side s): one pulse test of a side speaks for both, ENCODER_<side> and
 * OVERCURRENT_<side> (no carry: the sides' bits are 0x09 and 0x12). */
#define FW_PROOF_FAULTS(mask) \
    ((uint8_t)((mask) * (SAFETY_FAULT_ENCODER_LEFT | SAFETY_FAULT_OVERCURRENT_LEFT)))

/* ---- fw_state.c: transitions */

/* Run right after anything that may have changed the state (cause: FW_CAUSE_*):
 * the side effects of the change, from the transition table. */
void fw_transition(fw_t *fw, uint8_t cause, uint32_t now_us);

/* ESTOP, from either path (the ESTOP FIFO's latch or a queued frame). */
void fw_estop(fw_t *fw, uint32_t now_us);

/* Drop every goal and path, with the reason reported (no-op without goto). */
void fw_goto_abort(fw_t *fw, goto_reason_t why);

/* Targets, ramps and controllers to zero. */
void fw_motion_stop(fw_t *fw);

/* Motors off: zero duty now; controllers, targets and ramps reset. */
void fw_motors_off(fw_t *fw);

/* ---- fw_dispatch.c: received commands */

/* A decoded command for this node, through its rules; what is refused or does
 * not apply counts in rx_errors. */
void fw_dispatch(fw_t *fw, const proto_cmd_t *c, const hal_can_frame_t *frame, uint32_t now_us);

/* PARAM_RESPONSE to op on index: status st and the value now in force. */
void fw_param_answer(fw_t *fw, uint8_t op, uint8_t index, param_status_t st);

/* ---- fw_telem.c: frames sent */

/* Send a frame; a refusal counts in tx_dropped and raises CAN_ERROR until a
 * heartbeat goes out. True when the HAL took it. */
bool fw_send(fw_t *fw, const hal_can_frame_t *f);

/* Step 5: the goal report and the telemetry that is due. */
void fw_telemetry(fw_t *fw, uint32_t now_us);

/* CALIB_STATUS now (and its period restarts). */
void fw_calib_status(fw_t *fw, uint32_t now_us);

/* ---- fw.c: the glue */

/* The parameters in force into every module's configuration. */
void fw_apply_params(fw_t *fw);

/* The body twist from the wheel speed estimates. */
diffdrive_twist_t fw_twist(const fw_t *fw);

#endif /* DDRIVE_FW_INTERNAL_H */
