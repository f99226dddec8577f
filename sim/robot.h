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
} robot_t;

/* Fill *r with the default robot of docs/simulator.md §4 (the values of robots/default.ini). */
void robot_defaults(robot_t *r);

/* Parse the INI robot file at path (sections [body] [wheel] [motor] [encoder]
 * [battery], keys as docs/simulator.md §4; every key optional) over the values already in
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

#endif /* DDRIVE_SIM_ROBOT_H */
