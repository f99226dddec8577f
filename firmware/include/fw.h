/*
 * fw.h - the firmware as a whole: one instance, owned by its caller (the
 * simulator's main loop, or the board's main()), stepped at 1 kHz on a time
 * base handed to it.
 *
 * The struct fw_t is defined here (complete, so the caller can own it without a
 * heap); its fields are private to firmware/src/fw*.c (fw.c, the glue, and the
 * files of firmware/src/fw_internal.h).
 */
#ifndef DDRIVE_FW_H
#define DDRIVE_FW_H

#include <stdbool.h>
#include <stdint.h>

#include "calib.h"
#include "canq.h"
#include "diffdrive.h"
#include "e2e.h"
#include "fx.h"
#include "goto.h"
#include "hal.h"
#include "odom.h"
#include "params.h"
#include "proof.h"
#include "proto.h"
#include "safety.h"
#include "speed_est.h"
#include "telem.h"
#include "wheel_ctl.h"

#define FW_STEP_PERIOD_US 1000u /* the control step runs at 1 kHz */

/* The firmware instance. Every field is private to firmware/src/fw*.c. */
typedef struct fw {
    hal_t *hal;                          /* the HAL instance handed to fw_init */
    uint8_t node_id;                     /* in force (the parameter takes effect at restart) */
    params_t params;                     /* values in force, raw */
    safety_t safety;                     /* state machine, watchdog, faults, warnings */
    safety_cfg_t safety_cfg;             /* from params */
    safety_state_t state_seen;           /* the state fw_transition last ran for */
    uint8_t faults_seen;                 /* ... and the latched faults then */
    canq_t rxq;                          /* filled by fw_can_rx_isr */
    volatile uint32_t estop_rx;          /* fw_can_estop_isr-owned: ESTOPs received, free-running */
    volatile uint32_t estop_mark;        /* fw_can_estop_isr-owned: rxq frames pushed before the last */
    uint32_t estop_done;                 /* step-owned: estop_rx when last obeyed */
    telem_t telem;                       /* telemetry deadlines */
    uint16_t rx_errors;                  /* HEARTBEAT rx_errors, wraps */
    uint8_t hb_counter;                  /* HEARTBEAT counter, wraps */
    uint32_t tx_dropped;                 /* frames the HAL could not send (mailboxes full, bus-off) */
    bool tx_failed;                      /* a send failed since the last heartbeat that went out */
    e2e_rx_t e2e[DDRIVE_E2E_SLOTS];      /* E2E state per protected message (ddrive_rules.h slot) */
    proof_t proof;                       /* CLEAR_FAULTS' test of a drive fault (ENCODER_*, OVERCURRENT_*) */
    proof_cfg_t proof_cfg;               /* its thresholds, from the parameters at its start */
    int32_t enc_delta[HAL_SIDE_COUNT];   /* this step's encoder deltas */
    uint32_t last_step_us;               /* time of the previous step */
    uint16_t enc_prev[HAL_SIDE_COUNT];   /* last encoder register values */
    int32_t current_ma[HAL_SIDE_COUNT];  /* this step's current readings */
    uint32_t battery_mv;                 /* this step's battery reading */
    speed_est_cfg_t speed_cfg;           /* from encoder_cpr */
    speed_est_t speed[HAL_SIDE_COUNT];   /* wheel speed estimates */
    wheel_ctl_cfg_t wheel_cfg;           /* from speed_kp, speed_ki, current_limit */
    wheel_ctl_t wheel[HAL_SIDE_COUNT];   /* wheel speed PI loops */
    q16_t inv_kcl_a_per_v;               /* 1 / the controller's resistance estimate, A/V, Q15.16 */
    diffdrive_cfg_t dd_cfg;              /* geometry and limits */
    diffdrive_twist_t target;            /* motion target, clamped by the limiter */
    diffdrive_twist_t command;           /* limited command of the last step */
    odom_cfg_t odom_cfg;                 /* geometry and encoder resolution */
    odom_t odom;                         /* pose of A */
    calib_t calib;                       /* motor calibration, while CALIBRATING */
    uint32_t calib_status_us;            /* last CALIB_STATUS sent */
    goto_cfg_t goto_cfg;                 /* arrival tolerances, blend radius */
    goto_t go;                           /* goal queue (CMD_GOTO) */
    bool save_pending;                   /* a SAVE awaits fw_background */
    uint8_t save_index;                  /* the SAVE request's index, for its answer */
} fw_t;

/* Initialise the firmware: load parameters from NVM (defaults and
 * NVM_DEFAULTS when the store is empty or corrupt), state BOOT -> IDLE,
 * motors off. now_us is the current time, a free-running 32-bit microsecond
 * counter (wraps every 71.6 min). node_override 1..62 replaces the stored
 * node_id for this run (a board's address switch; the simulator's --node);
 * 0 keeps the stored one. */
void fw_init(fw_t *fw, hal_t *hal, uint32_t now_us, uint8_t node_override);

/* One control step, to be called every FW_STEP_PERIOD_US: read encoders,
 * currents and battery; drain the CAN receive queue; run the state machine,
 * watchdog, fault checks, wheel control and odometry; set the PWM duty; send
 * the telemetry that is due. Never reads a clock: now_us is all it knows. */
void fw_step(fw_t *fw, uint32_t now_us);

/* The background job, outside the control step: call it from the main loop
 * between steps (never from an interrupt, never inside fw_step), before the
 * next fw_step. It runs a pending SAVE (a parameter store write takes long on
 * an EEPROM: up to about 0.3 s) on the values in force, those of the step that
 * received SAVE, then answers it with PARAM_RESPONSE OK or NVM_ERROR. SAVE is
 * accepted only in IDLE or FAULT without a pulse test, so no motor is driven
 * meanwhile. Does nothing when no SAVE is pending. */
void fw_background(fw_t *fw);

/* Called by the HAL's CAN receive interrupt for each received frame: queue it
 * for the next step. Safe in interrupt context against a concurrent fw_step
 * (single producer, single consumer). A full queue drops the frame and raises
 * RX_OVERRUN at the next heartbeat. */
void fw_can_rx_isr(fw_t *fw, const hal_can_frame_t *frame);

/* Called by the HAL's ESTOP FIFO interrupt (hal_can_estop_filter) for each
 * frame there: latch an emergency stop. The next step obeys it before motion,
 * at its place in arrival order among the queued frames (so a frame received
 * before it cannot undo it), and zeroes the motors in that step. Never drops:
 * ESTOPs between two steps fold into one. Safe in interrupt context against a
 * concurrent fw_step, at the priority of the fw_can_rx_isr interrupt. */
void fw_can_estop_isr(fw_t *fw);

/* What the firmware knows, for the simulator's --log and for tests: the
 * odometry, estimates and commands in fixed integer units. */
typedef struct {
    uint8_t node_id;                 /* in force */
    uint8_t state;                   /* FW state: BOOT 0, IDLE 1, ACTIVE 2, FAULT 3, ESTOP 4, CALIBRATING 5 */
    uint8_t faults;                  /* latched fault bits (HEARTBEAT) */
    uint8_t warnings;                /* live warning bits (HEARTBEAT) */
    int32_t x_um, y_um;              /* odometry pose of A */
    int32_t theta_urad;              /* heading, wrapped to (-pi, pi] */
    int32_t v_um_s;                  /* forward speed of A */
    int32_t omega_urad_s;            /* yaw rate */
    int32_t wheel_speed_mrad_s[HAL_SIDE_COUNT]; /* estimated wheel speeds [left, right] */
    int32_t voltage_mv[HAL_SIDE_COUNT];         /* commanded motor voltages [left, right] */
    uint32_t odom_period_ms;         /* parameter 13 in force */
    uint32_t tx_dropped;             /* frames hal_can_send refused (mailboxes full, bus-off), total */
} fw_status_t;

/* Copy out the firmware's status. Thread context. */
void fw_get_status(const fw_t *fw, fw_status_t *st);

#endif /* DDRIVE_FW_H */
