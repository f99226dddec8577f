/*
 * wheel_ctl.h - one wheel's speed controller: wheel speed error -> motor
 * voltage -> PWM duty.
 *
 *   V = kff * w_target + kp * e + I,   e = w_target - w_measured,
 *   I += ki * e * dt   (conditional integration: when the output is clamped,
 *                       I only moves towards the clamp up to the point where
 *                       the output reaches it, never further; moving out of it
 *                       is always allowed; |I| <= battery voltage)
 *
 * The feedforward kff * w_target is the steady-state back-EMF plus friction
 * voltage (MODEL.md §6: w_ss = K_t E / (N (K_t K_w + R b_m)), i.e. E = w / 2.88
 * V per rad/s on the default robot), so the PI only closes the residual.
 *
 * V is then clamped to the battery voltage, and to the current-limit window
 *   V_prev - kcl (I_lim + i) <= V <= V_prev + kcl (I_lim - i)
 * where i is the measured current and V_prev the voltage applied last step:
 * with kcl ~ R the window is the voltage that would bring the current to the
 * limit next step (the armature settles in L/R = 0.46 ms < 1 ms), so a
 * current above the limit pulls the voltage down by kcl volts per amp of
 * excess. current_limit 0 disables the window. duty = V / battery, Q0.15.
 *
 * Pure: no HAL, no globals, dt passed in. Not for interrupt context.
 */
#ifndef DDRIVE_WHEEL_CTL_H
#define DDRIVE_WHEEL_CTL_H

#include <stdbool.h>
#include <stdint.h>

#include "fx.h"

/* Defaults for the default robot (SPEC §4), found by test_wheel_ctl's plant. The PI
 * gains are the parameters speed_kp and speed_ki: their defaults are in the DBC
 * (PARAM_SPEED_KP_DEFAULT_RAW, PARAM_SPEED_KI_DEFAULT_RAW of ddrive_params.h). */
#define WHEEL_CTL_MIN_BATTERY_MV 1000u       /* below this the output is 0 V, duty 0 */
#define WHEEL_CTL_MAX_DT_US 100000u          /* longer dt is clamped (integration) */
#define WHEEL_CTL_DUTY_MAX_Q15 32767         /* = HAL_PWM_DUTY_MAX_Q15 */

typedef struct {
    q16_t kp_v_per_rad_s;     /* proportional gain, V per rad/s, Q15.16, >= 0 */
    q16_t ki_v_per_rad;       /* integral gain, V per rad (V/s per rad/s), Q15.16, >= 0 */
    q16_t kff_v_per_rad_s;    /* feedforward, V per rad/s of target, Q15.16 */
    int32_t current_limit_ma; /* |current| limit, mA; 0 = off */
    q16_t kcl_v_per_a;        /* current-limit gain, V per A of excess, Q15.16, >= 0 */
} wheel_ctl_cfg_t;

typedef struct {
    int64_t integral_q32;     /* I, V, Q31.32 */
    q16_t voltage_v;          /* voltage applied this step (after all clamps), V, Q15.16 */
    int16_t duty_q15;         /* duty applied this step, Q0.15 */
    bool saturated;           /* the output was clamped this step (battery or current) */
    bool current_limited;     /* the current-limit window was the active clamp */
} wheel_ctl_t;

/* The motor that cfg controls, from the raw parameters: gear ratio in 0.001,
 * back-EMF constant at the motor shaft in 1e-7 V s/rad, terminal resistance in
 * 1e-4 ohm (docs/robots.md §2). */
typedef struct {
    int32_t gear_ratio_milli;
    int32_t back_emf_1e7_v_s_per_rad;
    int32_t resistance_1e4_ohm;
} wheel_ctl_motor_t;

/* cfg from the raw parameters: speed_kp 0.001 V/(rad/s), speed_ki 0.001 V/rad,
 * current_limit 0.001 A (0 = off); the feedforward kff = N K_w (V per wheel
 * rad/s) and the current-window gain kcl = R from the motor. Negative raws are
 * taken as 0. */
void wheel_ctl_cfg_from_params(wheel_ctl_cfg_t *cfg, int32_t speed_kp_raw, int32_t speed_ki_raw,
                               int32_t current_limit_raw, const wheel_ctl_motor_t *motor);

/* Zero the state (integral, voltage, duty). */
void wheel_ctl_init(wheel_ctl_t *w);

/* Zero the integral and the remembered voltage: call on disable, ESTOP or a
 * fault, so re-enabling starts from rest. */
void wheel_ctl_reset(wheel_ctl_t *w);

/* One control step. target and measured speed in wheel rad/s (Q15.16),
 * current_ma the measured motor current (signed, mA), battery_mv the measured
 * battery voltage, dt_us since the last step (clamped to WHEEL_CTL_MAX_DT_US).
 * Returns the PWM duty, Q0.15 in [-32767, 32767]; also kept in w->duty_q15,
 * with the voltage in w->voltage_v. */
int16_t wheel_ctl_step(wheel_ctl_t *w, const wheel_ctl_cfg_t *cfg, q16_t target_rad_s,
                       q16_t speed_rad_s, int32_t current_ma, uint32_t battery_mv, uint32_t dt_us);

#endif /* DDRIVE_WHEEL_CTL_H */
