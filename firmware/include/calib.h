/*
 * calib.h - motor calibration: the firmware measures each motor's terminal
 * resistance R and back-EMF constant K_e = N K_w, and the spin-in-place
 * mechanical time constant and c/a, while the robot spins in place on open-loop
 * voltages; from them it computes the speed gains for control_bandwidth
 * (docs/calibration.md, the method and its equations; docs/robots.md §2, the
 * gain rule).
 *
 * One calib_t, owned by the caller (fw_t). The caller starts a run, then at
 * every control step hands in that step's readings and applies the duty it
 * returns; calib_step() says when the run is over and with what result. It
 * never touches the parameters itself: on CALIB_RESULT_OK the caller writes
 * calib_t.out (raw parameter values) and keeps the old ones otherwise.
 *
 * Time is an argument (a free-running 32-bit us counter, wrap-safe
 * differences). Pure: no HAL, no globals. Not for interrupt context.
 */
#ifndef DDRIVE_CALIB_H
#define DDRIVE_CALIB_H

#include <stdbool.h>
#include <stdint.h>

#include "fx.h"
#include "params.h"

/* CALIB_STATUS `step` (the DBC's values). */
typedef enum {
    CALIB_STEP_NONE = 0,    /* not running */
    CALIB_STEP_SETTLE = 1,  /* motors off: standstill, current-sense offset, battery */
    CALIB_STEP_RAMP = 2,    /* spin voltage ramps up until both wheels reach the spin speed */
    CALIB_STEP_HOLD = 3,    /* the voltage is held: steady spin one way */
    CALIB_STEP_REVERSE = 4, /* the voltage reverses: transient, then steady spin the other way */
    CALIB_STEP_STOP = 5     /* motors off until the wheels stand still */
} calib_step_t;

/* CALIB_STATUS `result` (the DBC's values). */
typedef enum {
    CALIB_RESULT_RUNNING = 0,     /* running, or never run */
    CALIB_RESULT_OK = 1,          /* the new values are in calib_t.out */
    CALIB_RESULT_ABORTED = 2,     /* ESTOP, a fault or DISABLE (calib_abort) */
    CALIB_RESULT_DISAGREE = 3,    /* left and right R or K_e differ by more than 10 % */
    CALIB_RESULT_NO_TURN = 4,     /* a wheel does not turn (stalled, or its encoder is dead) */
    CALIB_RESULT_BATTERY = 5,     /* battery below the minimum for a calibration */
    CALIB_RESULT_NOT_STILL = 6,   /* the wheels were not at rest when it started */
    CALIB_RESULT_IMPLAUSIBLE = 7  /* a result outside its parameter's range, or too slow a plant */
} calib_result_t;

/* Calibration spin: the robot turns at this yaw rate, mrad/s. With the
 * centre of mass d ahead of the axle the axle midpoint A then runs on a circle
 * of radius m d w r^2 / (2c) (docs/calibration.md §3): 4 mm on the default
 * robot, 7 mm on the heavy one. */
#define CALIB_SPIN_MRAD_S 600
/* The battery must stay at or above undervoltage_trip x 9/8 during a run. */
#define CALIB_BATTERY_MIN_NUM 9u
#define CALIB_BATTERY_MIN_DEN 8u

/* The raw parameter values a successful run found. */
typedef struct {
    int32_t resistance_raw;  /* motor_resistance, 1e-4 ohm: the mean of both sides */
    int32_t back_emf_raw;    /* motor_back_emf, 1e-7 V s/rad at the motor shaft: the mean */
    int32_t kp_raw;          /* speed_kp, 0.001 V/(rad/s) */
    int32_t ki_raw;          /* speed_ki, 0.001 V/rad */
    int32_t side_r_raw[2];   /* R per side (hal_side_t index), 1e-4 ohm */
    int32_t side_ke_raw[2];  /* K_w per side, 1e-7 V s/rad */
    int32_t tau_us;          /* spin-in-place mechanical time constant, us */
} calib_out_t;

/* The control period calib_step() is called at, us: the window sums are
 * sums of samples, one per step (fw.h FW_STEP_PERIOD_US). */
#define CALIB_STEP_US 1000u

/* Sums of one window per side, one sample per step (at most 2000 per
 * window: |V| <= 65.5 V keeps the sum below 2^31). */
typedef struct {
    int32_t v[2];            /* sum of V, 1/8 mV (duty x battery mV / 4096) */
    int32_t i[2];            /* sum of i - offset, mA */
    int32_t c[2];            /* encoder counts */
    int32_t n;               /* samples */
} calib_sums_t;

/* Indices of the windows in calib_t.win. */
enum { CALIB_WIN_B1 = 0, CALIB_WIN_T = 1, CALIB_WIN_B2 = 2, CALIB_WIN_COUNT = 3 };

typedef struct {
    calib_step_t step;       /* current step */
    calib_result_t result;   /* result of the last run (RUNNING while it runs) */
    uint8_t side;            /* CALIB_STATUS side a failure concerns: 0 both/none, 1 left, 2 right */
    uint32_t step_start_us;  /* when the current step began */
    uint32_t run_start_us;   /* when the run began */
    int32_t spin_mrad_s;     /* wheel speed of the spin, mrad/s */
    int32_t ramp_mv_per_s;   /* ramp rate: the old K_e's voltage for the spin, per second */
    uint32_t ramp_uv;        /* spin voltage, uV (left gets -, right +) */
    uint32_t hold_mv;        /* voltage held from the end of the ramp, mV */
    uint32_t battery_min_mv; /* below this: CALIB_RESULT_BATTERY */
    int32_t encoder_cpr;     /* counts per wheel revolution */
    int32_t gear_ratio_milli; /* N x 1000 */
    int32_t bandwidth_raw;   /* control_bandwidth, 0.001 Hz */
    int32_t offset_sum[2];   /* current readings at rest, mA, summed over CALIB_OFFSET_N steps */
    int32_t offset_n;        /* ... steps summed so far */
    int32_t offset_ma[2];    /* current-sense offset, mA */
    int16_t duty_q15[2];     /* duty applied since the last step */
    calib_sums_t win[CALIB_WIN_COUNT]; /* B1 steady +, T reversal transient, B2 steady - */
    calib_out_t out;         /* valid when result is OK */
} calib_t;

/* One step's readings (hal_side_t indices). */
typedef struct {
    int32_t delta_counts[2]; /* encoder counts since the last step */
    int32_t current_ma[2];   /* motor currents, mA */
    q16_t speed_rad_s[2];    /* wheel speed estimates, rad/s Q15.16 */
    uint32_t battery_mv;     /* battery, mV */
} calib_inputs_t;

/* Start a run from the parameters in force (geometry, gear_ratio, encoder_cpr,
 * motor_back_emf for the ramp, control_bandwidth, undervoltage_trip).
 * now_us: current time. */
void calib_start(calib_t *c, const params_t *p, uint32_t now_us);

/* Stop a running run with CALIB_RESULT_ABORTED (nothing measured is kept). */
void calib_abort(calib_t *c);

/* True while a run is going on. */
bool calib_running(const calib_t *c);

/* One control step of a running run, every CALIB_STEP_US: account for what the duties of the last
 * step did, then choose the next duties (duty_q15[side], Q0.15, signed; 0 at
 * the end). Returns CALIB_RESULT_RUNNING, or the result when the run ended at
 * this step (then step is NONE and, for OK, out holds the new values). */
calib_result_t calib_step(calib_t *c, const calib_inputs_t *in, uint32_t now_us,
                          int16_t duty_q15[2]);

/* Progress of the run, percent 0..100 (CALIB_STATUS progress). */
uint8_t calib_progress(const calib_t *c, uint32_t now_us);

#endif /* DDRIVE_CALIB_H */
