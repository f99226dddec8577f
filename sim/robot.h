/*
 * robot.h - the physical parameters of one robot (docs/simulator.md §4 robot file), SI units.
 *
 * A robot_t is plain data: robot_defaults() fills in the default robot (docs/simulator.md §4,
 * robots/default.ini), robot_load() overrides it key by key from an INI file.
 * Symbols in the trailing comments are docs/model.md §1's.
 */
#ifndef DDRIVE_SIM_ROBOT_H
#define DDRIVE_SIM_ROBOT_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

/* [imperfections] (docs/imperfections.md): every item off by default (zero,
 * or 1 for a scale), and with all of them off the plant is the ideal model. */
/* Keys a robot file can hold, at most (robot.c checks its table fits). */
#define ROBOT_KEYS_MAX 64

typedef struct {
    uint64_t seed;                         /* PRNG seed of the noise items (§8); any integer >= 0 */
    double wheel_radius_m[2];              /* actual r per side [left, right]; 0 = nominal (§1) */
    double effective_track_m;              /* actual contact-point track; 0 = nominal (§1) */
    double resistance_scale[2];            /* R x this, per side, > 0, 1 = nominal (§1) */
    double motor_constant_scale[2];        /* K_t and K_w x this, per side, > 0 (§1) */
    double coulomb_friction_nm;            /* T_C at the motor shaft, >= 0 (§2) */
    double static_friction_nm;             /* T_S at the motor shaft, >= T_C; 0 = T_C (§2) */
    double backlash_rad;                   /* total play, wheel side, >= 0 (§3) */
    double gear_stiffness_nm_per_rad;      /* contact stiffness, wheel side, > 0 (§3) */
    double mu;                             /* tyre friction coefficient; 0 = no slip (§4) */
    double caster_offset_m;                /* caster ahead (> 0) or behind (< 0) A; sets the load (§4) */
    double slip_speed_m_s;                 /* slip speed at which traction saturates, > 0 (§4) */
    double encoder_noise_counts;           /* std dev of the edge jitter, counts, >= 0 (§5) */
    double encoder_miss_probability;       /* P(an edge is missed), [0, 1) (§5) */
    double current_offset_a[2];            /* current-sense offset per side, A (§6) */
    double current_noise_a;                /* current-sense noise std dev, A, >= 0 (§6) */
    double dead_time_s;                    /* PWM dead time per period, >= 0 (§7) */
    double pwm_frequency_hz;               /* PWM frequency, > 0 (§7) */
} robot_imp_t;

/* The optional [firmware] section: each field NaN unless the file gives it. */
typedef struct {
    double current_limit_a;                /* |motor current| limit, > 0, at most the stall current */
    double undervoltage_trip_v;            /* UNDERVOLTAGE below this, > 0, below the battery voltage */
    double control_bandwidth_hz;           /* closed-loop speed bandwidth the gains place, > 0 */
    double speed_kp_v_per_rad_s;           /* override the derived gains (both or neither), >= 0 */
    double speed_ki_v_per_rad;
    double max_linear_speed_m_s;           /* override the derived limits, > 0 */
    double max_angular_speed_rad_s;
    double max_linear_accel_m_s2;
    double max_angular_accel_rad_s2;
} robot_fw_keys_t;

/* A robot's factory configuration of the firmware, in physical units (the
 * parameters' units of docs/protocol.md), as robot_fw_derive() computes it. */
typedef struct {
    double wheel_radius_m;
    double wheel_separation_m;
    double encoder_cpr;                    /* counts per wheel revolution (an integer) */
    double gear_ratio;
    double motor_resistance_ohm;
    double motor_back_emf_v_s_per_rad;
    double current_limit_a;
    double undervoltage_trip_v;
    double control_bandwidth_hz;
    double speed_kp_v_per_rad_s;
    double speed_ki_v_per_rad;
    double max_linear_speed_m_s;
    double max_angular_speed_rad_s;
    double max_linear_accel_m_s2;
    double max_angular_accel_rad_s2;
} robot_fw_t;

/* What robot_fw_derive() falls back on for the limits the physics only caps:
 * the firmware's own defaults (the DBC's), physical units. */
typedef struct {
    double max_linear_speed_m_s;
    double max_angular_speed_rad_s;
    double max_linear_accel_m_s2;
    double max_angular_accel_rad_s2;
} robot_fw_limits_t;

typedef struct {
    /* [body] */
    double mass_kg;                        /* m, total mass (platform + wheels + motors), > 0 */
    double yaw_inertia_kg_m2;              /* I_C, total yaw inertia about the CoM C, > 0 */
    double com_offset_m;                   /* d, CoM ahead of the axle midpoint A (may be <= 0) */
    double wheel_separation_m;             /* 2b, track, > 0 */
    /* [wheel] */
    double wheel_radius_m;                 /* r, > 0 */
    double wheel_inertia_kg_m2;            /* I_w, spin inertia of one wheel about its axle, >= 0 */
    /* [motor] (motor-shaft quantities, per side) */
    double resistance_ohm;                 /* R, > 0 */
    double inductance_h;                   /* L, >= 0; 0 selects the reduced-order model (docs/model.md §4) */
    double torque_constant_nm_per_a;       /* K_t, > 0 */
    double back_emf_v_s_per_rad;           /* K_w, > 0 */
    double rotor_inertia_kg_m2;            /* I_s, >= 0 */
    double viscous_friction_nm_s_per_rad;  /* b_m, >= 0 */
    double gear_ratio;                     /* N, rotor angle = N x wheel angle, > 0 */
    double gear_efficiency;                /* eta, constant, in (0, 1] */
    /* [encoder] */
    uint32_t counts_per_motor_rev;         /* quadrature counts per motor-shaft revolution, >= 1 */
    /* [battery] */
    double battery_voltage_v;              /* ideal source, > 0 */
    /* [imperfections] */
    robot_imp_t imp;
    /* [firmware] (what the physics does not say; NaN = derive it, docs/robots.md §2) */
    robot_fw_keys_t fw;
    /* the line each key was read from in the last robot_load (robot.c's key table
     * order; 0 = not in the file); for messages that name a key and its line */
    uint32_t key_line[ROBOT_KEYS_MAX];
} robot_t;

/* Fill *r with the default robot of docs/simulator.md §4 (the values of robots/default.ini). */
void robot_defaults(robot_t *r);

/* Parse the INI robot file at path (sections [body] [wheel] [motor] [encoder]
 * [battery], keys as docs/simulator.md §4, and [imperfections], keys as
 * docs/imperfections.md; every key optional) over the values already in
 * *r (call robot_defaults() first). Returns true on success. On failure returns
 * false, writes "FILE:LINE: [section] key: what is wrong" (or "FILE: ..." for a
 * file that cannot be opened) into err (always NUL-terminated when err_len > 0),
 * and leaves *r unchanged. Errors: missing/unreadable file, syntax error, line
 * too long, unknown section or key, duplicate key, a value that is not a finite
 * number (or not an integer for counts_per_motor_rev), a value out of range. */
__attribute__((warn_unused_result))
bool robot_load(robot_t *r, const char *path, char *err, size_t err_len);

/* Check the ranges robot_load() enforces on an in-memory robot. Returns true if
 * valid; otherwise false with "key: what is wrong" in err. */
__attribute__((warn_unused_result))
bool robot_validate(const robot_t *r, char *err, size_t err_len);

/* The line [section] key was read from by robot_load, 0 when the file does not
 * give it. */
uint32_t robot_key_line(const robot_t *r, const char *section, const char *key);

/* The key of the file to blame when ok(r, ctx) is false: the first key the file
 * gives (in file order) that, alone put back to the default robot's value (a
 * [firmware] key: derived), makes ok true. Returns its line, with *section, *key
 * and *value (its value in r) set; 0 when no one key does. */
uint32_t robot_blame(const robot_t *r, bool (*ok)(const robot_t *r, void *ctx), void *ctx,
                     const char **section, const char **key, double *value);

/* True if any [imperfections] item that changes the dynamics is on (per-side
 * constants, track, friction, backlash, slip): the plant then integrates the
 * rough model of docs/imperfections.md §9 instead of the ideal one. */
bool robot_imp_dynamic(const robot_t *r);

/* Physical figures of a robot at its nominal battery voltage (docs/model.md
 * §6's analytic results), for deriving its firmware configuration and for
 * judging how close the firmware comes to what the physics allows. */
typedef struct {
    double top_wheel_speed_rad_s;          /* no-load wheel speed, equal voltages = battery */
    double top_speed_m_s;                  /* r x the above */
    double stall_current_a;                /* battery / R */
    double tau_v_s;                        /* straight-line time constant (L = 0) */
    double volts_per_wheel_rad_s;          /* c / a: steady-state voltage per wheel rad/s */
    double wheel_inertia_straight_kg_m2;   /* J_eq = m_eff r^2 / 2, per wheel */
    double max_linear_accel_m_s2;          /* from rest, both motors at the current limit */
    double max_angular_accel_rad_s2;       /* from rest, motors at +/- the current limit */
} robot_figures_t;

/* Figures of r at current limit current_limit_a. */
void robot_figures(const robot_t *r, double current_limit_a, robot_figures_t *f);

/* The robot's factory firmware configuration (docs/robots.md §2): geometry and
 * motor constants from the physics, the [firmware] keys where given, else the
 * documented rules (current limit 70 % of stall, undervoltage trip 75 % of the
 * battery, gains placing control_bandwidth_hz, limits = the firmware defaults
 * capped by what the motors can do). */
void robot_fw_derive(const robot_t *r, const robot_fw_limits_t *defaults, robot_fw_t *out);

/* The lower bound on the 10-90 % rise of a wheel-speed step
 * from rest to target_rad_s on both wheels (straight line), given the current
 * limit and the battery: bang-bang at I = min(I_lim, (E - K_e w)/R), L = 0.
 * Seconds; +inf when target is beyond what the battery reaches. */
double robot_min_rise_s(const robot_t *r, double current_limit_a, double target_rad_s);

#endif /* DDRIVE_SIM_ROBOT_H */
