/*
 * proto.h - the CAN protocol layer: CAN frames <-> firmware-level commands and
 * telemetry, in the DBC's raw integer units (physical = raw x the DBC scale).
 *
 * Pure functions, no state: every bit position, length and range comes from
 * the C codec cantools generates from proto/ddrive.dbc (build/gen/ddrive_can.h,
 * ddrive_can_<msg>_pack/unpack); nothing here restates the DBC's layout.
 * Identifiers are id = node_id << 5 | msg (docs/protocol.md §2); node 0 is broadcast.
 *
 * Enumerated signal values (SET_STATE request, PARAM_REQUEST op, HEARTBEAT
 * state/fault/warning bits, PARAM_RESPONSE status) are the generated
 * DDRIVE_CAN_<MSG>_<SIGNAL>_<NAME>_CHOICE macros of ddrive_can.h.
 *
 * Pure and reentrant: they touch only their arguments, so any context may
 * call them (the firmware's fw*.c call them from the step, thread context).
 */
#ifndef DDRIVE_PROTO_H
#define DDRIVE_PROTO_H

#include <stdbool.h>
#include <stdint.h>

#include "ddrive_can.h"
#include "ddrive_rules.h"
#include "e2e.h"
#include "hal.h"

#define PROTO_NODE_BROADCAST 0u /* id 0x000: ESTOP to every node */
#define PROTO_NODE_ID_MAX 62u   /* node ids are 1..62 */
#define PROTO_MSG_BITS 5u       /* id = node_id << PROTO_MSG_BITS | msg */
#define PROTO_MSG_MASK 0x1Fu

/* Result of proto_decode_frame(). Negative values are bad frames for this
 * node: count each in HEARTBEAT rx_errors and change nothing (docs/protocol.md §7). */
typedef enum {
    PROTO_OK = 0,            /* *cmd holds a command for this node */
    PROTO_IGNORED = 1,       /* not addressed to this node (or a broadcast other than ESTOP): not an error */
    PROTO_ERR_DLC = -1,      /* for this node, but DLC differs from the DBC's */
    PROTO_ERR_UNKNOWN = -2,  /* for this node, msg is not a host->robot message */
    PROTO_ERR_RANGE = -3     /* SET_STATE request not 0..2, or PARAM_REQUEST op > 3 */
} proto_result_t;

typedef enum {
    PROTO_CMD_ESTOP = 0,        /* no payload */
    PROTO_CMD_SET_STATE,        /* u.set_state */
    PROTO_CMD_CLEAR_FAULTS,     /* no payload */
    PROTO_CMD_VELOCITY,         /* u.velocity */
    PROTO_CMD_WHEELS,           /* u.wheels */
    PROTO_CMD_SET_POSE,         /* u.pose */
    PROTO_CMD_PARAM_REQUEST,    /* u.param */
    PROTO_CMD_GOTO              /* u.go */
} proto_cmd_kind_t;

/* Pose, raw ODOM_POSE / SET_POSE / SIM_TRUTH units. */
typedef struct {
    int32_t x_100um;        /* x of the axle midpoint A, 0.1 mm (24-bit signal) */
    int32_t y_100um;        /* y of A, 0.1 mm (24-bit signal) */
    int32_t theta_100urad;  /* heading, 0.1 mrad (16-bit signal) */
} proto_pose_t;

typedef struct {
    proto_cmd_kind_t kind; /* which member of u is valid */
    uint8_t e2e_counter;   /* a protected message's (CmdE2E, ddrive_rules.h) E2E alive counter
                              (e2e.h); a CRC is the frame's last byte, checked by the caller */
    union {
        struct {
            uint8_t request;        /* DDRIVE_CAN_SET_STATE_REQUEST_{DISABLE,ENABLE,CALIBRATE}_CHOICE */
        } set_state;
        struct {
            int32_t linear_mm_s;    /* v target of A, mm/s (0.001 m/s) */
            int32_t angular_mrad_s; /* omega target, mrad/s (0.001 rad/s) */
        } velocity;
        struct {
            int32_t left_mrad_s;    /* left wheel speed target, mrad/s */
            int32_t right_mrad_s;   /* right wheel speed target, mrad/s */
        } wheels;
        proto_pose_t pose;          /* new odometry pose */
        struct {
            int16_t x_mm;           /* goal x, mm, odometry frame */
            int16_t y_mm;           /* goal y, mm */
            int16_t theta_100urad;  /* goal heading, 0.1 mrad (unchecked: goto checks) */
            uint8_t goal_id;        /* unchecked (goto rejects 0) */
            uint8_t flags;          /* DDRIVE_CAN_CMD_GOTO_FLAGS_* bits, unchecked */
        } go;
        struct {
            uint8_t op;             /* DDRIVE_CAN_PARAM_REQUEST_OP_*_CHOICE, 0..3 */
            uint8_t index;          /* parameter index, unchecked (0..255): params validates */
            int32_t value;          /* raw value in the index's scale; 0 for an index the DBC lacks */
        } param;
    } u;
} proto_cmd_t;

/* Decode one received frame for node node_id (1..62).
 * - id 0x000 (broadcast ESTOP) and this node's ESTOP: PROTO_OK, kind ESTOP,
 *   whatever the DLC. Any other broadcast id, or another node's id: PROTO_IGNORED.
 * - this node's host->robot messages with exactly the DBC's DLC: PROTO_OK and
 *   the command in raw DBC units (through ddrive_can_<msg>_unpack).
 * - this node, wrong DLC: PROTO_ERR_DLC; msg that is not host->robot
 *   (including robot->host ids such as HEARTBEAT, and SIM_TRUTH):
 *   PROTO_ERR_UNKNOWN; SET_STATE request outside the DBC's range (0..2) or
 *   PARAM_REQUEST op outside 0..3: PROTO_ERR_RANGE.
 * The E2E fields are passed through unchecked (e2e.h: the check needs state).
 * Parameter index and value are passed through unchecked (params owns them);
 * motion targets are passed through unclamped (motion clamps them).
 * *cmd is written only on PROTO_OK. Constant time, a few dozen instructions. */
__attribute__((warn_unused_result))
proto_result_t proto_decode_frame(uint8_t node_id, const hal_can_frame_t *frame,
                                  proto_cmd_t *cmd);

/* Encoders for the robot->host messages: fill *frame (id = node_id << 5 | msg,
 * the DBC's DLC, data through ddrive_can_<msg>_pack; bytes past the DLC zero).
 * node_id is masked to 6 bits so the id is always an 11-bit id. Raw values
 * beyond a signal's bit width saturate to the nearest representable value
 * (e.g. x beyond +-838.8607 m sends +-838.8607 m), they never wrap: the generated
 * ddrive_can_<msg>_pack_saturated (ddrive_can_sat.h) clamps them. Each payload type
 * below comes with its encoder. */

/* ODOM_POSE: the odometry pose (proto_pose_t above). */
void proto_encode_odom_pose(uint8_t node_id, const proto_pose_t *pose,
                            hal_can_frame_t *frame);
/* SIM_TRUTH: the simulator's true pose, same units as ODOM_POSE. Sent by the
 * simulator, never by the firmware. */
void proto_encode_sim_truth(uint8_t node_id, const proto_pose_t *truth,
                            hal_can_frame_t *frame);

/* HEARTBEAT payload (field widths are the signals' widths: no saturation). */
typedef struct {
    uint8_t state;      /* DDRIVE_CAN_HEARTBEAT_STATE_*_CHOICE */
    uint8_t faults;     /* latched fault bits */
    uint8_t warnings;   /* live warning bits */
    uint16_t rx_errors; /* bad frames for this node, wraps */
    uint8_t counter;    /* +1 per heartbeat, wraps */
} proto_heartbeat_t;
void proto_encode_heartbeat(uint8_t node_id, const proto_heartbeat_t *hb,
                            hal_can_frame_t *frame);

/* PARAM_RESPONSE payload. */
typedef struct {
    uint8_t op;         /* echoes the request's op */
    uint8_t index;      /* echoes the request's index */
    uint8_t status;     /* DDRIVE_CAN_PARAM_RESPONSE_STATUS_*_CHOICE */
    int32_t value;      /* raw value now in force (0 for an index the DBC lacks: not sent) */
} proto_param_response_t;
void proto_encode_param_response(uint8_t node_id, const proto_param_response_t *resp,
                                 hal_can_frame_t *frame);

/* ODOM_TWIST payload. */
typedef struct {
    int32_t linear_mm_s;    /* v of A, mm/s (16-bit signal) */
    int32_t angular_mrad_s; /* omega, mrad/s (16-bit signal) */
} proto_twist_t;
void proto_encode_odom_twist(uint8_t node_id, const proto_twist_t *twist,
                             hal_can_frame_t *frame);

/* WHEEL_STATE payload. */
typedef struct {
    int32_t left_speed_crad_s;   /* 0.01 rad/s (16-bit signal) */
    int32_t right_speed_crad_s;  /* 0.01 rad/s (16-bit signal) */
    int32_t left_voltage_10mv;   /* applied motor voltage, 10 mV (16-bit signal) */
    int32_t right_voltage_10mv;  /* 10 mV (16-bit signal) */
} proto_wheel_state_t;
void proto_encode_wheel_state(uint8_t node_id, const proto_wheel_state_t *ws,
                              hal_can_frame_t *frame);

/* POWER_STATE payload. */
typedef struct {
    int32_t left_current_ma;       /* mA (16-bit signed signal) */
    int32_t right_current_ma;      /* mA (16-bit signed signal) */
    uint32_t battery_voltage_10mv; /* 10 mV (16-bit unsigned signal) */
} proto_power_state_t;
void proto_encode_power_state(uint8_t node_id, const proto_power_state_t *ps,
                              hal_can_frame_t *frame);

/* CALIB_STATUS payload. */
typedef struct {
    uint8_t step;       /* DDRIVE_CAN_CALIB_STATUS_STEP_*_CHOICE */
    uint8_t side;       /* 0 both or none, 1 left, 2 right */
    uint8_t progress;   /* percent */
    uint8_t result;     /* DDRIVE_CAN_CALIB_STATUS_RESULT_*_CHOICE */
} proto_calib_status_t;
void proto_encode_calib_status(uint8_t node_id, const proto_calib_status_t *cs,
                               hal_can_frame_t *frame);

/* GOAL_STATUS payload. */
typedef struct {
    uint8_t goal_id;               /* active (or last) goal */
    uint8_t status;                /* DDRIVE_CAN_GOAL_STATUS_STATUS_*_CHOICE */
    uint8_t reason;                /* DDRIVE_CAN_GOAL_STATUS_REASON_*_CHOICE */
    uint8_t queued;                /* goals waiting after the active one */
    uint32_t distance_mm;          /* to the active goal, mm (24-bit signal, saturates) */
    int32_t heading_error_100urad; /* goal heading - heading, 0.1 mrad (16-bit signal) */
} proto_goal_status_t;
void proto_encode_goal_status(uint8_t node_id, const proto_goal_status_t *gs,
                              hal_can_frame_t *frame);

/* ALIVE_COUNTERS: per protected message (its slot, ddrive_rules.h), the counter
 * of the last frame the firmware accepted or took as its reference (rx[].last). */
void proto_encode_alive_counters(uint8_t node_id, const e2e_rx_t rx[DDRIVE_E2E_SLOTS],
                                 hal_can_frame_t *frame);

#endif /* DDRIVE_PROTO_H */
