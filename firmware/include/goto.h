/*
 * goto.h - go to a pose: a queue of goals (CMD_GOTO) and the polar
 * posture-regulation law that drives the robot to them on odometry feedback
 * (docs/goto.md; Aicardi et al. 1995, Siciliano et al. "Robotics" §11.6).
 *
 * With rho the distance to the goal, gamma the bearing of the goal seen from
 * the robot's heading and delta the bearing minus the goal's heading (all
 * wrapped to (-pi, pi]):
 *   v     = V(rho) cos(gamma)
 *   omega = W(gamma) + (V(rho) / rho) cos(gamma) sinc(gamma) (gamma + k3 delta)
 * where V and W are the textbook k1 rho and k2 gamma capped by the
 * deceleration profiles sqrt(2 a rho), sqrt(2 alpha |gamma|); v and omega are
 * scaled together into the speed limits, and the caller's diffdrive_limit()
 * applies the acceleration limits. sinc(gamma) = sin(gamma)/gamma is 1 at 0:
 * no division by gamma. Within the position tolerance the robot turns in
 * place to the goal heading (the polar map is singular at rho = 0).
 *
 * Intermediate goals of a queue are passed without stopping (any heading,
 * switched within the blend radius), at a corner speed the turn there and the
 * angular limits allow; the last goal is reached within the tolerances and held.
 *
 * Pure: no HAL, no globals, time passed in. Not for interrupt context.
 */
#ifndef DDRIVE_GOTO_H
#define DDRIVE_GOTO_H

#include <stdbool.h>
#include <stdint.h>

#include "diffdrive.h"
#include "fx.h"
#include "odom.h"

#define GOTO_QUEUE_LEN 16u                /* goals held: the active one and 15 waiting */
#define GOTO_REPORT_PERIOD_US 100000u     /* GOAL_STATUS while a goal is active: 10 Hz */
#define GOTO_FLAG_APPEND 0x01u            /* queue after the last goal instead of replacing */
#define GOTO_FLAG_ANY_HEADING 0x02u       /* ignore theta at the end */
#define GOTO_FLAG_REVERSE_OK 0x04u        /* the robot may back up to the goal */
#define GOTO_FLAGS_KNOWN 0x07u
#define GOTO_THETA_MAX_100URAD 31416      /* |theta| <= pi (0.0001 rad) */

/* GOAL_STATUS status (the DBC's values). */
typedef enum {
    GOTO_STATUS_NONE = 0,    /* no goal since boot */
    GOTO_STATUS_ACTIVE = 1,  /* driving to goal_id */
    GOTO_STATUS_REACHED = 2, /* the last goal is reached and held */
    GOTO_STATUS_ABORTED = 3  /* the goals were dropped (reason says why) */
} goto_status_t;

/* GOAL_STATUS reason (the DBC's values): why the last change happened. */
typedef enum {
    GOTO_REASON_NONE = 0,
    GOTO_REASON_QUEUE_FULL = 1, /* an APPEND found the queue full: rejected */
    GOTO_REASON_MOTION = 2,     /* CMD_VELOCITY / CMD_WHEELS took over */
    GOTO_REASON_STOPPED = 3     /* DISABLE, ESTOP or a fault (the watchdog only stops) */
} goto_reason_t;

/* Result of goto_command(). */
typedef enum {
    GOTO_CMD_ACCEPTED = 0, /* a new goal (active or queued) */
    GOTO_CMD_REPEAT = 1,   /* same goal_id and target as a queued goal or the newest one
                            * accepted (even reached or aborted): feeds the watchdog only */
    GOTO_CMD_REJECTED = -1 /* goal_id 0, unknown flag, |theta| > pi or a full queue: nothing changed */
} goto_cmd_result_t;

/* One goal, in CMD_GOTO's raw units. */
typedef struct {
    int16_t x_mm;           /* odometry frame */
    int16_t y_mm;
    int16_t theta_100urad;  /* goal heading, |theta| <= pi */
    uint8_t id;             /* 1..255 */
    uint8_t flags;          /* GOTO_FLAG_* */
} goto_goal_t;

/* Tolerances and gains; goto_cfg_set() from the raw parameters. */
typedef struct {
    q16_t pos_tol_m;        /* arrival: rho <= this, m, Q15.16 */
    q29_t heading_tol_rad;  /* arrival: |theta error| <= this, rad, Q2.29 */
    q16_t blend_m;          /* an intermediate goal is passed within this, m, Q15.16 */
} goto_cfg_t;

/* GOAL_STATUS payload. */
typedef struct {
    uint8_t goal_id;        /* active goal (or the last one) */
    uint8_t status;         /* goto_status_t */
    uint8_t reason;         /* goto_reason_t */
    uint8_t queued;         /* goals waiting after the active one */
    uint32_t distance_mm;   /* rho to the active goal */
    int32_t heading_error_100urad; /* goal theta - theta, wrapped */
} goto_report_t;

typedef struct {
    goto_goal_t q[GOTO_QUEUE_LEN]; /* ring: q[head] is the active (or held) goal */
    uint8_t head;           /* index of the active goal */
    uint8_t newest;         /* index of the goal accepted last (kept when reached or
                             * aborted, until the next one): its repeats only feed */
    uint8_t count;          /* goals in the queue incl. the active one; 0 when none is active */
    uint8_t status;         /* goto_status_t */
    uint8_t reason;         /* goto_reason_t of the last change */
    uint8_t reverse;        /* the active goal is approached backwards */
    uint8_t captured;       /* within the position tolerance: turning in place */
    uint8_t choose;         /* 1: the active goal's direction and corner speed are to be chosen; 2: its corner speed */
    uint8_t changed;        /* a GOAL_STATUS is due now */
    uint8_t held;           /* the last goal is REACHED and held (q[head]): motors stopped */
    q16_t corner_m_s;       /* speed the active goal is passed at (not the last), m/s, Q15.16 */
    q16_t rho_m;            /* last distance to the active goal, Q15.16 */
    q29_t heading_err_rad;  /* last goal heading - heading, Q2.29 */
    uint32_t last_report_us; /* time of the last GOAL_STATUS */
} goto_t;

/* No goal, status NONE. */
void goto_init(goto_t *g);

/* From the raw parameters goal_pos_tol (1e-6 m), goal_heading_tol (1e-6 rad)
 * and goal_blend (1e-6 m), each >= 0 (the parameter table's ranges). */
void goto_cfg_set(goto_cfg_t *cfg, int32_t pos_tol_um, int32_t heading_tol_urad, int32_t blend_um);

/* A CMD_GOTO in ACTIVE (the caller rejects it in any other state). Without
 * APPEND the goal replaces the queue; with APPEND it is queued after the last
 * one (becomes active when none is). See goto_cmd_result_t. A full queue also
 * reports QUEUE_FULL in the next GOAL_STATUS. */
__attribute__((warn_unused_result))
goto_cmd_result_t goto_command(goto_t *g, const goto_goal_t *goal);

/* Drop every goal: status ABORTED with reason, when a goal was active.
 * Returns true when one was (the caller then zeroes its motion target). */
bool goto_abort(goto_t *g, goto_reason_t reason);

/* True while goto_step() owns the motion target: a goal is active, or the
 * last one is reached and held. */
bool goto_engaged(const goto_t *g);

/* One control step at the odometry pose: the twist target (before the
 * acceleration limits, which the caller applies with diffdrive_limit();
 * speeds already within dd's limits). prev is the caller's last limited
 * command, meas the measured twist: the last goal is REACHED (reported once)
 * only within the tolerances and with both at rest (|v| < 0.01 m/s, |w| < k2
 * tol + 0.01), and is then held: zero, goto_holding() true, until the pose
 * leaves a tolerance, which re-engages it (ACTIVE again). */
diffdrive_twist_t goto_step(goto_t *g, const goto_cfg_t *cfg, const diffdrive_cfg_t *dd,
                            odom_pose_t pose, diffdrive_twist_t prev, diffdrive_twist_t meas);

/* True while a reached goal is held: the caller keeps the motors stopped (0 V),
 * whatever the wheel speed estimates say. */
bool goto_holding(const goto_t *g);

/* GOAL_STATUS due at now_us (on every change; every GOTO_REPORT_PERIOD_US
 * while a goal is active): fill *r and return true. */
bool goto_take_report(goto_t *g, uint32_t now_us, goto_report_t *r);

/* atan2(y, x) in rad, Q2.29 in (-pi, pi], |error| <= 2e-5 rad; 0 for (0, 0).
 * Any common scale of x and y. */
q29_t goto_atan2_q29(int32_t y, int32_t x);

#endif /* DDRIVE_GOTO_H */
