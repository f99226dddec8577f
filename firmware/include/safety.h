/*
 * safety.h - the firmware's state machine, command watchdog, latched faults
 * and live warnings (docs/firmware.md §2, §4, §6).
 *
 * One safety_t, owned by the caller (fw_t). The protocol glue hands in the
 * requests it decoded (ESTOP, SET_STATE, CLEAR_FAULTS, each motion command)
 * and, once per control step, the sensor readings and the configuration in
 * force; it reads back the state, whether the motors may be driven, what the
 * watchdog asks for, and the HEARTBEAT fault and warning bits.
 *
 * Time is always handed in: a free-running 32-bit microsecond counter that
 * wraps every 71.6 min. Every duration is an unsigned difference
 * (uint32_t)(now - then), correct across the wrap for any interval shorter
 * than 2^32 us.
 *
 * Nothing here may run in interrupt context: the CAN receive interrupt only
 * queues frames; the control step decodes them and calls in.
 */
#ifndef DDRIVE_SAFETY_H
#define DDRIVE_SAFETY_H

#include <stdbool.h>
#include <stdint.h>

/* The robot's state: HEARTBEAT `state` (values are the DBC's). */
typedef enum {
    SAFETY_STATE_BOOT = 0,   /* before safety_init */
    SAFETY_STATE_IDLE = 1,   /* motors off, parameters of every kind writable */
    SAFETY_STATE_ACTIVE = 2, /* closed loop on the motion targets */
    SAFETY_STATE_FAULT = 3,  /* a fault is latched: motors off until CLEAR_FAULTS */
    SAFETY_STATE_ESTOP = 4,  /* emergency stop: motors off until CLEAR_FAULTS */
    SAFETY_STATE_CALIBRATING = 5, /* the calibration drives the motors (calib.h), then IDLE */
    SAFETY_STATE_COUNT = 6
} safety_state_t;

/* HEARTBEAT `faults` bits (latched; the DBC's values). */
#define SAFETY_FAULT_OVERCURRENT_LEFT 0x01u
#define SAFETY_FAULT_OVERCURRENT_RIGHT 0x02u
#define SAFETY_FAULT_UNDERVOLTAGE 0x04u
#define SAFETY_FAULT_ENCODER_LEFT 0x08u
#define SAFETY_FAULT_ENCODER_RIGHT 0x10u
#define SAFETY_FAULT_ALL 0x1Fu
/* The drive's faults, which only CLEAR_FAULTS' pulse test (proof.h) clears:
 * with the motors off an encoder cannot show a stall and a current sense reads
 * 0 A, whatever the cause (docs/firmware.md §6). */
#define SAFETY_FAULT_PROOF (SAFETY_FAULT_OVERCURRENT_LEFT | SAFETY_FAULT_OVERCURRENT_RIGHT | \
                            SAFETY_FAULT_ENCODER_LEFT | SAFETY_FAULT_ENCODER_RIGHT)
#define SAFETY_FAULT_COUNT 5u /* number of fault bits */

/* HEARTBEAT `warnings` bits (live; the DBC's values). */
#define SAFETY_WARN_CMD_TIMEOUT 0x01u
#define SAFETY_WARN_NVM_DEFAULTS 0x02u
#define SAFETY_WARN_RX_OVERRUN 0x04u
#define SAFETY_WARN_E2E_ERROR 0x08u     /* a protected frame was rejected, until the next good one */
#define SAFETY_WARN_CAN_ERROR 0x10u     /* controller not error-active, or a transmit failed */
#define SAFETY_WARN_CLEAR_REFUSED 0x40u /* CLEAR_FAULTS' test found a drive fault's cause present */
#define SAFETY_WARN_CALIBRATION_FAILED 0x20u /* the last calibration gave no result it trusts */

/* SET_STATE `request` values (the DBC's). */
#define SAFETY_REQUEST_DISABLE 0u
#define SAFETY_REQUEST_ENABLE 1u
#define SAFETY_REQUEST_CALIBRATE 2u

/* Parameter `timeout_action` values (the DBC's). */
#define SAFETY_TIMEOUT_ACTION_STOP 0
#define SAFETY_TIMEOUT_ACTION_COAST 1

/*
 * Fault thresholds. Each fault condition must hold continuously for its
 * debounce time before it latches; one sample below the threshold restarts
 * the count.
 */

/* Over-current trips at |i| > current_limit x 3/2: the wheel controller
 * holds |i| at current_limit, so in normal running the current stays below
 * the limit apart from short excursions while the limiter catches up (the
 * default robot's worst, 5.5 A stall current at 12 V against the 4 A default
 * limit, is still below the 6 A trip). */
#define SAFETY_OVERCURRENT_TRIP_NUM 3
#define SAFETY_OVERCURRENT_TRIP_DEN 2
/* Absolute trip, also used with current_limit 0 (limiter off): 1.5 x the DBC's
 * largest current_limit (100 A) and POWER_STATE's +-150 A; an H-bridge reading
 * beyond it is a short (params.c checks it against the DBC). */
#define SAFETY_OVERCURRENT_TRIP_MAX_MA 150000
/* 10 ms: 20 times the default motor's electrical pole L/R = 0.46 ms and ten
 * control steps, so PWM and ADC spikes and the limiter's settling never trip
 * it, while a winding survives 10 ms of a few times its rated current
 * (thermal time constants are seconds). */
#define SAFETY_OVERCURRENT_DEBOUNCE_US 10000u

/* Under-voltage below the parameter undervoltage_trip (docs/robots.md §2: 75 %
 * of the nominal battery by default; below it the speed loop can no longer hold
 * its limits), for 50 ms so that the dip of a current step through the
 * battery's internal resistance does not trip it. The cause counts as gone
 * (CLEAR_FAULTS may clear it) only 0.5 V above the trip, so a battery sitting
 * at the threshold cannot chatter between FAULT and IDLE. */
#define SAFETY_UNDERVOLTAGE_DEBOUNCE_US 50000u
#define SAFETY_UNDERVOLTAGE_HYSTERESIS_MV 500u

/* Encoder fault: |applied motor voltage| > drive_check_mv while |measured
 * speed| < 0.3 rad/s for 200 ms: a stalled wheel or a dead encoder.
 * drive_check_mv is the voltage that drives drive_check_ma through the
 * winding at standstill (R x drive_check_ma), drive_check_ma 3/8 of the
 * current limit: a torque that moves any healthy wheel past 0.3 rad/s well
 * within 200 ms unless its load is near stall (on the default robot 3.3 V: a
 * free wheel heads for 9.5 rad/s with tau = 0.18 s and passes 0.3 rad/s after
 * about 6 ms). 0.3 rad/s is one encoder count per 11 ms at 1920 counts/rev,
 * well above the estimator's noise at rest. */
#define SAFETY_ENCODER_STILL_MRAD_S 300
#define SAFETY_ENCODER_DEBOUNCE_US 200000u
#define SAFETY_DRIVE_CHECK_NUM 3 /* drive_check_ma = current_limit x 3/8 */
#define SAFETY_DRIVE_CHECK_DEN 8
#define SAFETY_DRIVE_CHECK_OFF_MA 1500 /* ... and with the limiter off (current_limit 0) */

/* Open circuit (a motor lead or H-bridge leg lost): the drive should draw
 * more than drive_check_ma (the voltage applied minus the back-EMF at the
 * measured speed, over the winding resistance: the caller's estimate) yet less
 * than a tenth of that flows, for SAFETY_ENCODER_DEBOUNCE_US. It latches the
 * same ENCODER_<side> fault as a stall: the drive of that wheel does not work.
 * 3/8 of the limit keeps a 20 % error in motor_back_emf at top speed (0.2 x
 * battery / R: 1.1 A on the default robot, against 1.5 A) from tripping it. */
#define SAFETY_OPEN_FRACTION_DEN 10

/* What the watchdog asks the wheel controller to do (valid in ACTIVE). */
typedef enum {
    SAFETY_WATCHDOG_NONE = 0,  /* not expired: follow the motion targets */
    SAFETY_WATCHDOG_STOP = 1,  /* expired, timeout_action STOP: ramp to zero at the deceleration limits */
    SAFETY_WATCHDOG_COAST = 2  /* expired, timeout_action COAST: zero motor voltage */
} safety_watchdog_action_t;

/* The configuration in force, taken from the parameters (params_safety_cfg()
 * fills it) and handed in at every step, so a parameter write takes effect at
 * the next step. */
typedef struct {
    int32_t current_limit_ma;   /* parameter current_limit, mA; 0 = limiter off */
    uint32_t cmd_timeout_ms;    /* parameter cmd_timeout, ms; 0 = watchdog off */
    int32_t timeout_action;     /* parameter timeout_action: SAFETY_TIMEOUT_ACTION_* */
    uint32_t undervoltage_trip_mv;  /* parameter undervoltage_trip, mV */
    uint32_t undervoltage_clear_mv; /* the cause is gone from here up: trip + 0.5 V */
    uint32_t drive_check_ma;    /* encoder and open-circuit checks: the current that
                                   proves a drive (3/8 of current_limit) */
    uint32_t drive_check_mv;    /* ... and the voltage that drives it at standstill, R x it */
} safety_cfg_t;

/* One control step's readings. */
typedef struct {
    int32_t current_ma[2];      /* motor current per side (hal_side_t index), mA, signed */
    uint32_t battery_mv;        /* battery voltage, mV */
    int32_t voltage_mv[2];      /* motor voltage applied per side since the previous step, mV, signed */
    int32_t speed_mrad_s[2];    /* measured wheel speed per side, mrad/s, signed */
    int32_t expected_ma[2];     /* current the drive should draw, (V - back-EMF) / R, mA;
                                   0 when the caller cannot say (no open-circuit check) */
} safety_inputs_t;

/* Debounce of one fault condition. */
typedef struct {
    bool pending;               /* the condition held at the last step */
    uint32_t since_us;          /* time it started to hold (valid while pending) */
} safety_debounce_t;

typedef struct {
    safety_state_t state;       /* current state */
    uint8_t faults;             /* latched SAFETY_FAULT_* bits */
    uint8_t causes;             /* SAFETY_FAULT_* conditions present at the last step (undebounced) */
    bool nvm_defaults;          /* warning NVM_DEFAULTS */
    bool rx_overrun;            /* warning RX_OVERRUN, until the next heartbeat */
    bool calibration_failed;    /* warning CALIBRATION_FAILED, until the next CALIBRATE */
    bool wd_expired;            /* warning CMD_TIMEOUT: watchdog expired, until the next motion command */
    bool e2e_error;             /* warning E2E_ERROR */
    bool can_error;             /* warning CAN_ERROR */
    bool clear_refused;         /* warning CLEAR_REFUSED, until the next CLEAR_FAULTS */
    uint8_t proof_wanted;       /* SAFETY_FAULT_PROOF bits CLEAR_FAULTS asks the caller to test */
    uint32_t wd_last_feed_us;   /* last motion command, or entry to ACTIVE */
    bool wd_off;                /* cmd_timeout was 0 at the last ACTIVE step */
    int32_t wd_action;          /* timeout_action at the last ACTIVE step */
    safety_debounce_t deb[SAFETY_FAULT_COUNT]; /* per fault, indexed by the fault's bit number */
} safety_t;

/* BOOT -> IDLE: no faults, no warnings, watchdog not expired. now_us: current
 * time. */
void safety_init(safety_t *s, uint32_t now_us);

/* ESTOP: from any state to ESTOP at once (the caller zeroes the motor
 * voltage in the same step). Always applies. Latched faults stay latched. */
void safety_estop(safety_t *s);

/* SET_STATE: request SAFETY_REQUEST_ENABLE moves IDLE -> ACTIVE (the caller
 * then zeroes the motion targets and the controllers) and re-arms the
 * watchdog from now_us with CMD_TIMEOUT cleared; SAFETY_REQUEST_CALIBRATE
 * moves IDLE -> CALIBRATING and drops CALIBRATION_FAILED;
 * SAFETY_REQUEST_DISABLE moves ACTIVE or CALIBRATING -> IDLE. Returns true when the state changed; false (nothing
 * changed: count it in rx_errors) for any other request or state. */
__attribute__((warn_unused_result))
bool safety_request_state(safety_t *s, uint8_t request, uint32_t now_us);

/* CLEAR_FAULTS: in FAULT or ESTOP, clears each latched fault whose cause was
 * absent at the last safety_step (under-voltage: battery >=
 * cfg undervoltage_clear_mv), then goes to IDLE if no fault is left latched,
 * else to (or stays in) FAULT. The drive's faults (SAFETY_FAULT_PROOF) are
 * not cleared here: an ENCODER_* fault's cause cannot be seen with the motors
 * off, and an OVERCURRENT_* fault's reads 0 A then; each stays latched and
 * safety_proof_wanted() names it for the caller's test (proof.h), whose
 * verdict safety_proof_done() takes; except an over-current still read at the
 * last step (|i| above the trip with the motors off: a cause present, no
 * test). Drops CLEAR_REFUSED. Returns true in
 * FAULT or ESTOP (the request applied, even if a fault stays latched: see
 * safety_faults()); false in any other state (nothing to clear: nothing
 * changed). */
__attribute__((warn_unused_result))
bool safety_clear_faults(safety_t *s);

/* The SAFETY_FAULT_PROOF bits the last CLEAR_FAULTS asks to test, and forget
 * them (each request is taken once). */
uint8_t safety_proof_wanted(safety_t *s);

/* The caller's test of CLEAR_FAULTS ended: clear the SAFETY_FAULT_PROOF bits
 * in passed (their cause is gone), keep those in failed latched and raise
 * CLEAR_REFUSED; then, in FAULT with no fault left, go to IDLE (an ESTOP
 * meanwhile stays). */
void safety_proof_done(safety_t *s, uint8_t passed, uint8_t failed);

/* A protected frame was rejected (rejected = true: E2E_ERROR) or passed
 * (false: E2E_ERROR drops). */
void safety_note_e2e(safety_t *s, bool rejected);

/* The CAN controller this step: error (CAN_ERROR while true: not error-active,
 * or a transmit failed since the last heartbeat went out) and bus_off (ACTIVE
 * or CALIBRATING goes to IDLE at once: the caller zeroes the motors and ends a
 * pulse test in this step; after the controller's recovery the host enables
 * again). */
void safety_can_status(safety_t *s, bool error, bool bus_off);

/* A motion command (CMD_VELOCITY or CMD_WHEELS) was accepted at now_us: feed
 * the watchdog and clear CMD_TIMEOUT. Only motion commands may call this. */
void safety_feed(safety_t *s, uint32_t now_us);

/* Once per control step, after the received commands were handled: run the
 * fault detection on *in (latching a debounced fault moves IDLE, ACTIVE or CALIBRATING to
 * FAULT; in ESTOP the fault latches and the state stays ESTOP), then the
 * watchdog: in ACTIVE with cfg->cmd_timeout_ms != 0 it expires when
 * now_us - (last feed or entry to ACTIVE) >= cmd_timeout_ms x 1000, not one
 * microsecond earlier (then CMD_TIMEOUT until the next safety_feed or
 * ENABLE). cmd_timeout_ms 0: never expires; when it becomes non-zero the
 * period starts at the first step it is in force. cfg->timeout_action is
 * read at every ACTIVE step. */
void safety_step(safety_t *s, const safety_cfg_t *cfg, const safety_inputs_t *in,
                 uint32_t now_us);

/* The calibration ended: CALIBRATING -> IDLE (no change in any other state);
 * failed = true raises CALIBRATION_FAILED. */
void safety_calibration_done(safety_t *s, bool failed);

/* The current state. */
safety_state_t safety_state(const safety_t *s);

/* True only in ACTIVE: the wheel controller may drive the motors. In every
 * other state the caller sets zero duty. */
bool safety_motors_enabled(const safety_t *s);

/* In ACTIVE: what the watchdog asks for (NONE when not expired). Outside
 * ACTIVE: NONE (the motors are off anyway). */
safety_watchdog_action_t safety_watchdog_action(const safety_t *s);

/* HEARTBEAT `faults`: latched SAFETY_FAULT_* bits. */
uint8_t safety_faults(const safety_t *s);

/* The SAFETY_FAULT_* conditions present at the last safety_step, undebounced
 * (OVERCURRENT_<side>: |current| above the trip at that step). */
uint8_t safety_causes(const safety_t *s);

/* HEARTBEAT `warnings`: live SAFETY_WARN_* bits. */
uint8_t safety_warnings(const safety_t *s);

/* Raise (on = true) or drop the NVM_DEFAULTS warning: raise it when the
 * parameters came from defaults because the store was empty or corrupt. */
void safety_set_nvm_defaults(safety_t *s, bool on);

/* The receive queue dropped frames: raise RX_OVERRUN until the next
 * heartbeat is sent. Call from the step (e.g. when canq_take_overrun() says
 * so), not from the interrupt. */
void safety_note_rx_overrun(safety_t *s);

/* A heartbeat carrying safety_warnings() was just sent: drop RX_OVERRUN. */
void safety_heartbeat_sent(safety_t *s);

#endif /* DDRIVE_SAFETY_H */
