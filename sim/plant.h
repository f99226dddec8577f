/*
 * plant.h - the physics plant: docs/model.md §4's full model of the differential-drive
 * robot (rigid body on two rolling wheels, two geared DC motors with armature
 * inductance), integrated in double precision. No globals, no I/O: the caller
 * owns the plant_t.
 *
 * Side convention (the firmware's hal_side_t): side 0 = left, 1 = right. Where a
 * function deals in docs/model.md §1's vectors (w = [phi_r', phi_l']) it says "(r, l)".
 *
 * Integration: the velocity subsystem s = (v, omega, i_l, i_r) is
 * s' = A s + B E + g(s), with A, B constant for a given fault mode and the only
 * nonlinearity g = (m d omega^2 / m_eff, -m d omega v / I_eff) slow. It is
 * stepped by Cox-Matthews ETDRK4 (the linear part, including the stiff
 * electrical pole, exactly), one step of at most 1 ms per plant_step() call,
 * with the phi-functions of A computed once per (mode, step length). Heading
 * and wheel angles come from the same scheme on the augmented states int v,
 * int omega; (x, y) follows the exact arc of each step (docs/model.md §6).
 */
#ifndef DDRIVE_SIM_PLANT_H
#define DDRIVE_SIM_PLANT_H

#include <stdbool.h>
#include <stdint.h>

#include "robot.h"

#define PLANT_SIDE_LEFT 0
#define PLANT_SIDE_RIGHT 1

/* A snapshot of the plant's state. */
typedef struct {
    double x_m;               /* axle midpoint A, world frame */
    double y_m;
    double theta_rad;         /* heading of body +x, not wrapped */
    double v_m_s;             /* forward speed of A */
    double omega_rad_s;       /* yaw rate */
    double speed_rad_s[2];    /* wheel speeds phi' relative to the body, [left, right] */
    double angle_rad[2];      /* wheel angles phi, [left, right] */
    double current_a[2];      /* armature currents, [left, right] */
} plant_state_t;

/* Time derivatives at a state (docs/model.md §4), returned by plant_derivatives(). */
typedef struct {
    double v_dot_m_s2;          /* forward acceleration of A */
    double omega_dot_rad_s2;    /* yaw acceleration */
    double accel_rad_s2[2];     /* wheel accelerations phi'', [left, right] */
    double current_dot_a_s[2];  /* di/dt, [left, right]; 0 when L = 0 (currents algebraic) */
} plant_deriv_t;

/* The rough model of docs/imperfections.md §9, used instead of the ideal one
 * when robot_imp_dynamic(): per-side constants, friction, backlash, slip,
 * integrated by explicit substeps. All quantities wheel-referred. */
typedef struct {
    bool on;                  /* robot_imp_dynamic(): step this model */
    bool backlash;            /* motor and wheel are separate bodies (§3) */
    bool slip;                /* tyre force from slip (§4); else rolling without slip */
    double r_m[2];            /* wheel radius per side */
    double b_m;               /* half effective track */
    double k_tau[2];          /* eta N K_t s_k, N m/A at the wheel */
    double k_e[2];            /* N K_w s_k, V s/rad at the wheel */
    double res_ohm[2];        /* R s_R,k */
    double b_v_nm_s;          /* eta N^2 b_m */
    double j_motor;           /* eta N^2 I_s: rotor + gear, at the wheel */
    double j_wheel[2];        /* wheel-side inertia: I_w, or I_w + j_motor without backlash */
    double t_c_nm, t_s_nm;    /* Coulomb, static friction at the wheel (eta N x motor shaft) */
    double half_play_rad;     /* backlash / 2 */
    double k_gear, c_gear;    /* gear contact stiffness N m/rad, damping N m s/rad */
    double mu_n[2];           /* mu x normal load per wheel, N */
    double v_slip_m_s;        /* slip speed of full traction */
    double m_inv[2][2];       /* inverse mass matrix on (v, omega), rigid rolling only */
    double i_a_kg_m2;         /* I_C + m d^2 */
    double h_max_s;           /* substep bound from the stiffest coupling */
    /* state beyond the body's (v, omega) and the currents */
    double u_rad_s[2];        /* motor speed (wheel-referred) */
    double w_rad_s[2];        /* wheel speed (slip model; else follows the body) */
    double gap_rad[2];        /* motor angle - wheel angle, backlash only */
} plant_rough_t;

/* Sensor and drive imperfections (docs/imperfections.md §5-7), both models. */
typedef struct {
    bool on;                  /* any of them set */
    uint64_t rng;             /* splitmix64 state (§8) */
    int64_t last_count[2];    /* true count at the last step (missed-count model) */
    int64_t lost[2];          /* counts missed so far, signed */
    double jitter_counts[2];  /* encoder edge jitter drawn this step */
    double i_noise_a[2];      /* current-sense noise drawn this step */
    double dead_v;            /* voltage lost to dead time at the current battery voltage */
} plant_sense_t;

typedef struct {
    robot_t robot;            /* parameters, copied at init */
    /* derived constants (docs/model.md §3.2, §4) */
    double b_m;               /* half track b */
    double j_w_kg_m2;         /* J_w = I_w + eta N^2 I_s */
    double k_tau_nm_per_a;    /* K_tau = eta N K_t */
    double b_v_nm_s;          /* B_v = eta N^2 b_m */
    double k_e_v_s;           /* K_e = N K_w */
    double m_eff_kg;          /* m + 2 J_w / r^2 */
    double i_eff_kg_m2;       /* I_C + m d^2 + 2 b^2 J_w / r^2 */
    double md_kg_m;           /* m d */
    double alpha_kg_m2;       /* M = [alpha beta; beta alpha] */
    double beta_kg_m2;
    double h_max_s;           /* largest integration step */
    bool reduced;             /* inductance_h == 0: currents algebraic */
    /* linear part of the current fault mode, s = (v, omega, i_l, i_r) */
    double lin_a[4][4];       /* A */
    double lin_b[4][2];       /* B, inputs (e_left, e_right) */
    bool gyro;                /* g(s) active (no wheel locked) */
    double kv_gyro, kw_gyro;  /* g = (kv_gyro w^2, -kw_gyro w v) */
    /* ETDRK4 coefficients for step h_s (rows 4, 5: int v, int omega) */
    struct plant_etd {
        double h_s;           /* step these are for; 0 = invalid */
        double e2[4][4];      /* e^(A h/2) */
        double q2[4][2];      /* (h/2) phi1(A h/2), columns v, omega (for g) */
        double p2[4][2];      /* (h/2) phi1(A h/2) B */
        double e1[6][4];      /* e^(A' h), augmented, columns of s */
        double p1[6][2];      /* h phi1(A' h) B' */
        double f[3][6][2];    /* h f1, h f2, h f3 (Cox-Matthews), columns v, omega */
    } etd[2];                 /* two-entry cache */
    int etd_next;             /* slot to overwrite next */
    /* state */
    double x_m, y_m, theta_rad;
    double v_m_s, omega_rad_s;
    double phi_rad[2];        /* [left, right] */
    double i_a[2];            /* [left, right]; with L = 0 the algebraic value at the last voltage */
    double e_v[2];            /* voltages of the last step, [left, right] */
    double battery_v;         /* ideal battery voltage */
    bool locked[2];           /* fault: wheel held at phi' = 0 */
    bool open[2];             /* fault: motor open circuit, i = 0 */
    plant_rough_t rough;      /* docs/imperfections.md §9 */
    plant_sense_t sense;      /* docs/imperfections.md §5-8 */
} plant_t;

/* Set up *p for robot *r (copied; r must satisfy robot_validate()), at rest at
 * the origin, theta = 0, zero currents, battery at r->battery_voltage_v, no faults. */
void plant_init(plant_t *p, const robot_t *r);

/* Advance the plant by dt_s > 0 seconds (dt_s <= 0: no-op) with motor voltages
 * e_left_v, e_right_v held constant over the interval (steps inside:
 * plant_substeps()). Not for interrupt context. A step
 * length not seen before costs one coefficient computation (~0.25 ms); the
 * last two are cached. */
void plant_step(plant_t *p, double e_left_v, double e_right_v, double dt_s);

/* Number of integration steps plant_step() takes for dt_s: ceil(dt_s / 1 ms). */
int plant_substeps(const plant_t *p, double dt_s);

/* Copy out the state. */
void plant_get_state(const plant_t *p, plant_state_t *s);

/* Overwrite the state (tests, and restoring a pose): pose, v/omega taken from
 * s->speed_rad_s (v and omega fields ignored), wheel angles, currents (ignored
 * with L = 0). Speeds of a locked wheel are not checked: the caller keeps them 0. */
void plant_set_state(plant_t *p, const plant_state_t *s);

/* Derivatives at the current state with voltages e_left_v, e_right_v applied
 * (honours the fault flags). The ideal model's, also when the rough one runs. */
void plant_derivatives(const plant_t *p, double e_left_v, double e_right_v, plant_deriv_t *d);

/* --- sensors the firmware sees ------------------------------------------- */

/* Motor-shaft quadrature count of one side: floor(phi * N * counts_per_motor_rev / 2pi),
 * signed, unbounded (the HAL truncates it to its 16-bit register). With
 * imperfections: phi is the motor angle (wheel angle + backlash gap), plus
 * edge jitter, minus missed counts (docs/imperfections.md §5). */
int64_t plant_encoder_count(const plant_t *p, int side);

/* Armature current of one side in A (positive when driving forward), as the
 * current sense reads it (+ offset + noise, docs/imperfections.md §6). */
double plant_current_a(const plant_t *p, int side);

/* Battery terminal voltage in V (ideal source). */
double plant_battery_voltage_v(const plant_t *p);

/* --- fault hooks ----------------------------------------------------------- */

/* Lock (or release) one wheel: its phi' is held at 0 and the robot pivots on
 * it. Locking a turning wheel is an impact: the free wheel's generalized
 * momentum is conserved, w_free += (beta / alpha) w_locked. Current keeps
 * flowing in the locked motor (stall: no back-EMF). */
void plant_set_wheel_locked(plant_t *p, int side, bool locked);

/* Open (or reconnect) one motor's circuit: no current, no motor torque; the
 * rotor's viscous friction B_v still acts on the wheel. */
void plant_set_motor_open(plant_t *p, int side, bool open);

/* Set the battery voltage (sag). */
void plant_set_battery_voltage(plant_t *p, double volts);

/* --- model matrices, for checks ------------------------------------------ */

/* docs/model.md §3.2 mass matrix M = G^T B G, (r, l) order. Constant. */
void plant_mass_matrix(const plant_t *p, double m_out[2][2]);

/* docs/model.md §3.2 gyroscopic vector m(w), (r, l) order, for w_rl = [phi_r', phi_l']. */
void plant_gyro_vector(const plant_t *p, const double w_rl[2], double m_out[2]);

/* docs/model.md §2 constraint matrix A^T(q) (3x5) and G(q) (5x2) at heading theta. */
void plant_constraint_at(const plant_t *p, double theta_rad, double at[3][5]);
void plant_constraint_g(const plant_t *p, double theta_rad, double g[5][2]);

#endif /* DDRIVE_SIM_PLANT_H */
