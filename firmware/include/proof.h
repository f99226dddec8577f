/*
 * proof.h - CLEAR_FAULTS' test of a drive fault, ENCODER_* or OVERCURRENT_*
 * (docs/protocol.md "Clearing a fault"): a short voltage pulse on the wheel,
 * which must show current flowing, below the over-current trip, and the wheel
 * turning before the fault may clear.
 *
 * Per side under test, each control step: apply +V_test (the voltage that
 * drives I_test = current_limit / 4 through the resistance estimate R), count
 * the encoder, keep the largest current, and integrate the wheel angle the
 * electrical model implies, theta' = (V_test - |i| R) / K_e = R (I_test - |i|)
 * / K_e (K_e: the back-EMF estimate, V per wheel rad/s): as a charge,
 * q += max(0, I_test - |i|) dt, which reaches q_max = theta_max K_e / R when
 * the model angle reaches theta_max. The side
 *   - passes once |counts| >= counts_ok (0.3 mm of rim, at least
 *     PROOF_MIN_COUNTS) and the current reached I_test / 2;
 *   - fails at once, before any other verdict and without a brake (which
 *     would drive as much current again), when the current is above the
 *     over-current trip (safety.h; a short, or a drive that over-currents at
 *     V_test);
 *   - fails once q reaches q_max (PROOF_ARC_UM of rim: the wheel turned, or
 *     no current flowed, yet the encoder says nothing: a dead encoder or an
 *     open circuit), or after PROOF_TIME_US (a locked wheel: the current
 *     flows, nothing turns).
 * The pulse ends on the verdict; then the side brakes with -V_test for as
 * long as the pulse lasted (not after a timeout: a locked wheel gained no
 * speed), which takes back the speed the pulse gave (the
 * wheel's speed rises and falls at about the same rate while the pulse is
 * short against the mechanical time constant), so the rim moves about
 * PROOF_ARC_UM and no coast-down follows, whatever the robot's mass; the axle
 * midpoint half of that per side (docs/protocol.md "Clearing a fault"). The
 * verdict stands once every side has braked. Every threshold comes from the parameters in force
 * (current_limit, the wheel controller's R and K_e, wheel_radius,
 * encoder_cpr), not from one motor.
 *
 * Pure, no HAL; from the control step.
 */
#ifndef DDRIVE_PROOF_H
#define DDRIVE_PROOF_H

#include <stdbool.h>
#include <stdint.h>

#include "fx.h"

#define PROOF_ARC_UM 3000          /* model rim travel that ends a pulse: 3 mm */
#define PROOF_OK_ARC_UM 300        /* encoder rim travel that proves turning: 0.3 mm */
#define PROOF_MIN_COUNTS 2         /* ... but at least this many counts */
#define PROOF_TIME_US 200000u      /* a pulse lasts at most 200 ms */
#define PROOF_NO_LIMIT_MA 2000     /* I_test with current_limit 0 (limiter off) */
/* The proof budget: a side that failed this many tests since start-up (or
 * since it last passed) is not pulsed again: CLEAR_FAULTS then refuses at
 * once (CLEAR_REFUSED), and only a restart gives it new tests. So a storm of
 * CLEAR_FAULTS with a dead encoder moves each rim at most PROOF_MAX_FAILS
 * tests' worth (docs/protocol.md section 10). */
#define PROOF_MAX_FAILS 2u

typedef struct {
    q16_t volt_v;                  /* V_test, V, Q15.16 */
    int32_t i_test_ma;             /* I_test, mA */
    int32_t i_min_ma;              /* current that must be seen, mA */
    uint32_t q_max_ma_us;          /* model charge that ends the pulse, mA x us */
    int32_t counts_ok;             /* encoder counts that prove turning */
} proof_cfg_t;

typedef struct {
    uint8_t testing;               /* bit per hal side still under test */
    uint8_t passed;                /* sides that passed */
    uint8_t failed;                /* sides that failed */
    uint32_t elapsed_us;           /* since the pulse started */
    int32_t counts[2];             /* encoder counts since the start */
    int32_t i_max_ma[2];           /* largest |current| seen */
    uint32_t q_ma_us[2];           /* model charge, mA x us */
    uint32_t pulse_us[2];          /* how long +V_test was applied */
    uint32_t brake_us[2];          /* -V_test still to apply after the verdict */
    uint8_t fails[2];              /* failed tests since start-up or the last pass (the budget);
                                      the last field: proof_abort keeps it */
} proof_t;

/* cfg from the parameters in force: current_limit_ma (0 = off), the wheel
 * controller's r_ohm (kcl) and ke_v_per_rad_s (kff), wheel_radius_um,
 * encoder_cpr. */
void proof_cfg_init(proof_cfg_t *cfg, int32_t current_limit_ma, q16_t r_ohm, q16_t ke_v_per_rad_s,
                    int32_t wheel_radius_um, int32_t encoder_cpr);

/* Nothing under test, the whole budget left (start-up). */
void proof_init(proof_t *p);

/* Start a test of the sides in mask (bit s = hal side s) whose budget is not
 * spent. A test already running is left as it is (never restarted: nothing
 * starts). Returns the sides started. */
__attribute__((warn_unused_result))
uint8_t proof_start(proof_t *p, uint8_t mask);

/* Abort: nothing under test, no verdict; the budget stays as it is. */
void proof_abort(proof_t *p);

/* True while a side is under test or braking. */
bool proof_running(const proof_t *p);

/* One step of side s: its encoder delta and current since the last step, and
 * whether that current is above the over-current trip (over_trip: the caller's
 * fault detection judges it, safety.h). Returns the voltage to apply (+V_test
 * under test, -V_test braking, then 0). Call proof_advance once per step after
 * the sides. */
q16_t proof_step_side(proof_t *p, const proof_cfg_t *cfg, unsigned s, int32_t delta_counts,
                      int32_t current_ma, bool over_trip, uint32_t dt_us);

/* Advance the test's clock by dt_us. */
void proof_advance(proof_t *p, uint32_t dt_us);

#endif /* DDRIVE_PROOF_H */
