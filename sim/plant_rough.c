/*
 * plant_rough.c - docs/imperfections.md: the rough plant (per-side constants,
 * Karnopp friction, gear backlash, tyre slip) and the sensor and driver
 * imperfections, as a layer over the ideal model (plant.c, plant_ideal.h).
 * It implements the entry points of plant.h that the imperfections change
 * (init, step, state, sensors, wheel lock): with none set each one is the ideal
 * model's. The ideal model stays the validated reference; the rough one runs
 * only when a robot file asks for it, with explicit substeps short enough for
 * its stiffest coupling (§9).
 */
#include "plant_ideal.h"

#include <math.h>
#include <string.h>

#define ROUGH_H_MAX_S 1.0e-4      /* accuracy bound on the substep (§9) */
#define ROUGH_STICK_RAD_S 1.0e-3  /* Karnopp's stick band DV (§2) */
#define ROUGH_GRAVITY_M_S2 9.80665
#define ROUGH_GEAR_ZETA 0.5       /* damping ratio of the gear contact (§3) */
#define ROUGH_TWO_PI 6.283185307179586476925

/* ---------------------------------------------------------------- PRNG (§8) */

static uint64_t splitmix64(uint64_t *s)
{
    uint64_t z = (*s += 0x9E3779B97F4A7C15ull);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return z ^ (z >> 31);
}

/* uniform in (0, 1) */
static double rng_uniform(uint64_t *s)
{
    return ((double)(splitmix64(s) >> 11) + 0.5) * (1.0 / 9007199254740992.0);
}

/* standard normal, Box-Muller */
static double rng_gauss(uint64_t *s)
{
    const double u1 = rng_uniform(s), u2 = rng_uniform(s);
    return sqrt(-2.0 * log(u1)) * cos(ROUGH_TWO_PI * u2);
}

/* ---------------------------------------------------------------- setup */

static void rough_init(plant_t *p)
{
    const robot_t *r = &p->robot;
    const robot_imp_t *m = &r->imp;
    plant_rough_t *q = &p->rough;
    plant_sense_t *sn = &p->sense;
    memset(q, 0, sizeof *q);
    memset(sn, 0, sizeof *sn);

    sn->on = m->encoder_noise_counts > 0.0 || m->encoder_miss_probability > 0.0 || m->current_noise_a > 0.0 ||
             m->current_offset_a[0] != 0.0 || m->current_offset_a[1] != 0.0 || m->dead_time_s > 0.0;
    sn->rng = m->seed;

    q->on = robot_imp_dynamic(r);
    if (!q->on)
        return;
    const double n = r->gear_ratio, eta = r->gear_efficiency;
    q->backlash = m->backlash_rad > 0.0;
    q->slip = m->mu > 0.0;
    q->b_m = 0.5 * (m->effective_track_m > 0.0 ? m->effective_track_m : r->wheel_separation_m);
    q->b_v_nm_s = eta * n * n * r->viscous_friction_nm_s_per_rad;
    q->j_motor = eta * n * n * r->rotor_inertia_kg_m2;
    for (int k = 0; k < 2; k++) {
        q->r_m[k] = m->wheel_radius_m[k] > 0.0 ? m->wheel_radius_m[k] : r->wheel_radius_m;
        q->k_tau[k] = eta * n * r->torque_constant_nm_per_a * m->motor_constant_scale[k];
        q->k_e[k] = n * r->back_emf_v_s_per_rad * m->motor_constant_scale[k];
        q->res_ohm[k] = r->resistance_ohm * m->resistance_scale[k];
        q->j_wheel[k] = r->wheel_inertia_kg_m2 + (q->backlash ? 0.0 : q->j_motor);
    }
    /* §2: friction at the motor shaft, seen at the wheel through the gear */
    q->t_c_nm = eta * n * m->coulomb_friction_nm;
    q->t_s_nm = eta * n * (m->static_friction_nm > m->coulomb_friction_nm ? m->static_friction_nm
                                                                          : m->coulomb_friction_nm);
    const double i_a = r->yaw_inertia_kg_m2 + r->mass_kg * r->com_offset_m * r->com_offset_m;
    q->i_a_kg_m2 = i_a;
    const double b = q->b_m;
    double h = ROUGH_H_MAX_S;
    if (q->backlash) {
        /* §3: contact spring-damper between the rotor side and the wheel */
        q->half_play_rad = 0.5 * m->backlash_rad;
        q->k_gear = m->gear_stiffness_nm_per_rad;
        const double j_min = q->j_motor < r->wheel_inertia_kg_m2 ? q->j_motor : r->wheel_inertia_kg_m2;
        const double j_red = j_min > 0.0 ? j_min : 1e-9;
        q->c_gear = 2.0 * ROUGH_GEAR_ZETA * sqrt(q->k_gear * j_red);
        const double wn = sqrt(q->k_gear / j_red);
        if (0.1 / wn < h)
            h = 0.1 / wn;
    }
    if (q->slip) {
        /* §4: static normal load from moments about the caster, split evenly */
        const double c = m->caster_offset_m;
        const double frac = c != 0.0 ? 1.0 - r->com_offset_m / c : 1.0;
        const double load_n = 0.5 * r->mass_kg * ROUGH_GRAVITY_M_S2 * frac;
        q->v_slip_m_s = m->slip_speed_m_s;
        double lam = 0.0;
        for (int k = 0; k < 2; k++) {
            q->mu_n[k] = m->mu * load_n;
            const double jw = q->j_wheel[k] > 0.0 ? q->j_wheel[k] : 1e-9;
            const double l = q->mu_n[k] / q->v_slip_m_s *
                             (q->r_m[k] * q->r_m[k] / jw + 1.0 / r->mass_kg + b * b / i_a);
            if (l > lam)
                lam = l;
        }
        if (lam > 0.0 && 0.3 / lam < h)
            h = 0.3 / lam;
    } else {
        /* rolling: M = diag(m, I_a) + sum_k J_k g_k g_k^T, g_k = (1, -+b) / r_k (§9) */
        double mm[2][2] = { { r->mass_kg, 0.0 }, { 0.0, i_a } };
        for (int k = 0; k < 2; k++) {
            const double g[2] = { 1.0 / q->r_m[k], (k == 1 ? b : -b) / q->r_m[k] };
            for (int i = 0; i < 2; i++)
                for (int j = 0; j < 2; j++)
                    mm[i][j] += q->j_wheel[k] * g[i] * g[j];
        }
        const double det = mm[0][0] * mm[1][1] - mm[0][1] * mm[1][0];
        q->m_inv[0][0] = mm[1][1] / det;
        q->m_inv[1][1] = mm[0][0] / det;
        q->m_inv[0][1] = q->m_inv[1][0] = -mm[0][1] / det;
    }
    q->h_max_s = h;
}

/* ---------------------------------------------------------------- stepping */

static double clampd(double x, double lim)
{
    return x > lim ? lim : (x < -lim ? -lim : x);
}

/* Gear contact torque (§3) for gap d and relative speed dw = u - w. */
static double gear_torque(const plant_rough_t *q, double d, double dw)
{
    double spring;
    if (d > q->half_play_rad)
        spring = q->k_gear * (d - q->half_play_rad);
    else if (d < -q->half_play_rad)
        spring = q->k_gear * (d + q->half_play_rad);
    else
        return 0.0;
    const double t = spring + q->c_gear * dw;
    /* a contact pushes, never pulls */
    return (spring > 0.0) ? (t > 0.0 ? t : 0.0) : (t < 0.0 ? t : 0.0);
}

/* Friction torques (§2) on the two friction elements with speeds x, free
 * accelerations a_free and mobility W (acceleration per unit torque): the
 * torque that stops the element within this step, capped at T_S in the stick
 * band and at T_C outside it (an exact stop instead of chattering). A locked
 * side (fault) is a jammed gearbox: no cap. */
static void friction(const plant_t *p, const double x[2], const double a_free[2], const double w[2][2],
                     double h, double tf[2])
{
    const plant_rough_t *q = &p->rough;
    const double need[2] = { x[0] / h + a_free[0], x[1] / h + a_free[1] };
    double t[2];
    const double det = w[0][0] * w[1][1] - w[0][1] * w[1][0];
    if (w[0][1] == 0.0 && w[1][0] == 0.0) {
        t[0] = need[0] / w[0][0];
        t[1] = need[1] / w[1][1];
    } else {
        t[0] = (w[1][1] * need[0] - w[0][1] * need[1]) / det;
        t[1] = (w[0][0] * need[1] - w[1][0] * need[0]) / det;
    }
    for (int k = 0; k < 2; k++) {
        if (p->locked[k]) {
            tf[k] = t[k];
            continue;
        }
        const double lim = fabs(x[k]) < ROUGH_STICK_RAD_S ? q->t_s_nm : q->t_c_nm;
        tf[k] = clampd(t[k], lim);
    }
}

static void rough_step(plant_t *p, const double e[2], double dt_s)
{
    plant_rough_t *q = &p->rough;
    const robot_t *r = &p->robot;
    int n = (int)ceil(dt_s / q->h_max_s - 1e-9);
    if (n < 1)
        n = 1;
    const double h = dt_s / (double)n;
    const double b = q->b_m, md = r->mass_kg * r->com_offset_m;
    double decay[2];
    for (int k = 0; k < 2; k++)
        decay[k] = r->inductance_h > 0.0 ? exp(-q->res_ohm[k] * h / r->inductance_h) : 0.0;

    for (int step = 0; step < n; step++) {
        const double v = p->v_m_s, om = p->omega_rad_s;
        double roll[2]; /* wheel speed that rolls without slip at the body's motion */
        roll[0] = (v - b * om) / q->r_m[0];
        roll[1] = (v + b * om) / q->r_m[1];
        double ww[2]; /* wheel speeds now */
        for (int k = 0; k < 2; k++) {
            ww[k] = q->slip ? q->w_rad_s[k] : roll[k];
            if (!q->backlash)
                q->u_rad_s[k] = ww[k];
        }
        /* §9 electrical: exact decay towards (E - K_e u) / R over h */
        double tm[2];
        for (int k = 0; k < 2; k++) {
            if (p->open[k]) {
                p->i_a[k] = 0.0;
            } else {
                const double inf = (e[k] - q->k_e[k] * q->u_rad_s[k]) / q->res_ohm[k];
                p->i_a[k] = inf + (p->i_a[k] - inf) * decay[k];
            }
            tm[k] = q->k_tau[k] * p->i_a[k] - q->b_v_nm_s * q->u_rad_s[k];
        }
        double tg[2] = { 0.0, 0.0 }; /* torque into the wheel from the drive */
        if (q->backlash)
            for (int k = 0; k < 2; k++)
                tg[k] = gear_torque(q, q->gap_rad[k], q->u_rad_s[k] - ww[k]);
        double fx[2] = { 0.0, 0.0 }; /* tyre forces, forward */
        if (q->slip)
            for (int k = 0; k < 2; k++) {
                const double s = q->r_m[k] * q->w_rad_s[k] - (k == 1 ? v + b * om : v - b * om);
                fx[k] = q->mu_n[k] * clampd(s / q->v_slip_m_s, 1.0);
            }

        /* Accelerations without friction, and friction's mobility. */
        double x[2], a_free[2], mob[2][2] = { { 0, 0 }, { 0, 0 } }, tf[2];
        double dv = 0.0, dom = 0.0, dw[2] = { 0, 0 };
        if (q->slip) {
            dv = (fx[0] + fx[1]) / r->mass_kg + md * om * om / r->mass_kg;
            dom = (b * (fx[1] - fx[0]) - md * om * v) / q->i_a_kg_m2;
            for (int k = 0; k < 2; k++) {
                const double drive = q->backlash ? tg[k] : tm[k];
                dw[k] = (drive - q->r_m[k] * fx[k]) / q->j_wheel[k];
            }
        } else {
            const double drive[2] = { q->backlash ? tg[0] : tm[0], q->backlash ? tg[1] : tm[1] };
            const double qv = drive[0] / q->r_m[0] + drive[1] / q->r_m[1] + md * om * om;
            const double qw = b * (drive[1] / q->r_m[1] - drive[0] / q->r_m[0]) - md * om * v;
            dv = q->m_inv[0][0] * qv + q->m_inv[0][1] * qw;
            dom = q->m_inv[1][0] * qv + q->m_inv[1][1] * qw;
        }
        if (q->backlash) {
            for (int k = 0; k < 2; k++) {
                x[k] = q->u_rad_s[k];
                a_free[k] = q->j_motor > 0.0 ? (tm[k] - tg[k]) / q->j_motor : 0.0;
                mob[k][k] = q->j_motor > 0.0 ? 1.0 / q->j_motor : 1e9;
            }
        } else if (q->slip) {
            for (int k = 0; k < 2; k++) {
                x[k] = q->w_rad_s[k];
                a_free[k] = dw[k];
                mob[k][k] = 1.0 / q->j_wheel[k];
            }
        } else {
            /* wheel k's acceleration g_k . (v', omega'); W = G M^-1 G^T */
            double g[2][2];
            for (int k = 0; k < 2; k++) {
                g[k][0] = 1.0 / q->r_m[k];
                g[k][1] = (k == 1 ? b : -b) / q->r_m[k];
                x[k] = roll[k];
                a_free[k] = g[k][0] * dv + g[k][1] * dom;
            }
            for (int i = 0; i < 2; i++)
                for (int j = 0; j < 2; j++)
                    mob[i][j] = g[i][0] * (q->m_inv[0][0] * g[j][0] + q->m_inv[0][1] * g[j][1]) +
                                g[i][1] * (q->m_inv[1][0] * g[j][0] + q->m_inv[1][1] * g[j][1]);
        }
        friction(p, x, a_free, mob, h, tf);

        /* Apply friction, then step speeds, then angles with the new speeds. */
        if (q->backlash) {
            for (int k = 0; k < 2; k++)
                q->u_rad_s[k] += h * (a_free[k] - mob[k][k] * tf[k]);
        } else if (q->slip) {
            for (int k = 0; k < 2; k++)
                dw[k] -= tf[k] / q->j_wheel[k];
        } else {
            const double qv = -tf[0] / q->r_m[0] - tf[1] / q->r_m[1];
            const double qw = b * (tf[0] / q->r_m[0] - tf[1] / q->r_m[1]);
            dv += q->m_inv[0][0] * qv + q->m_inv[0][1] * qw;
            dom += q->m_inv[1][0] * qv + q->m_inv[1][1] * qw;
        }
        p->v_m_s = v + h * dv;
        p->omega_rad_s = om + h * dom;
        double wn[2];
        for (int k = 0; k < 2; k++) {
            if (q->slip) {
                q->w_rad_s[k] += h * dw[k];
                wn[k] = q->w_rad_s[k];
            } else {
                wn[k] = (p->v_m_s + (k == 1 ? b : -b) * p->omega_rad_s) / q->r_m[k];
            }
            if (!q->backlash)
                q->u_rad_s[k] = wn[k];
            p->phi_rad[k] += h * wn[k];
            if (q->backlash)
                q->gap_rad[k] += h * (q->u_rad_s[k] - wn[k]);
        }
        plant_arc_advance(p, h * p->v_m_s, h * p->omega_rad_s);
    }
}

/* ---------------------------------------------------------------- sensors */

static double sense_drive_v(const plant_t *p, double e_v)
{
    /* §7: each PWM period loses t_d of drive: |E| - V_bat t_d f_pwm, not below 0 */
    const double loss = p->sense.dead_v;
    if (e_v > loss)
        return e_v - loss;
    if (e_v < -loss)
        return e_v + loss;
    return 0.0;
}

static void sense_update(plant_t *p)
{
    plant_sense_t *sn = &p->sense;
    const robot_imp_t *m = &p->robot.imp;
    sn->dead_v = p->battery_v * m->dead_time_s * m->pwm_frequency_hz;
    const double scale = p->robot.gear_ratio * (double)p->robot.counts_per_motor_rev / ROUGH_TWO_PI;
    for (int k = 0; k < 2; k++) {
        const double motor = p->phi_rad[k] + p->rough.gap_rad[k];
        const int64_t now = (int64_t)floor(motor * scale);
        if (m->encoder_miss_probability > 0.0) {
            int64_t edges = now - sn->last_count[k];
            const int64_t dir = edges < 0 ? -1 : 1;
            for (int64_t e = edges * dir; e > 0; e--)
                if (rng_uniform(&sn->rng) < m->encoder_miss_probability)
                    sn->lost[k] += dir;
        }
        sn->last_count[k] = now;
        if (m->encoder_noise_counts > 0.0)
            sn->jitter_counts[k] = m->encoder_noise_counts * rng_gauss(&sn->rng);
        if (m->current_noise_a > 0.0)
            sn->i_noise_a[k] = m->current_noise_a * rng_gauss(&sn->rng);
    }
}

/* ---------------------------------------------------------------- plant.h */

void plant_init(plant_t *p, const robot_t *r)
{
    plant_ideal_init(p, r);
    rough_init(p); /* all off for an ideal robot */
    if (p->sense.on)
        sense_update(p);
}

void plant_step(plant_t *p, double e_left_v, double e_right_v, double dt_s)
{
    if (!(dt_s > 0.0))
        return; /* contract: dt_s > 0; never integrate backwards */
    if (p->sense.on) { /* §7: PWM dead time */
        e_left_v = sense_drive_v(p, e_left_v);
        e_right_v = sense_drive_v(p, e_right_v);
    }
    if (p->rough.on) { /* §9 */
        const double er[2] = { e_left_v, e_right_v };
        p->e_v[0] = e_left_v;
        p->e_v[1] = e_right_v;
        rough_step(p, er, dt_s);
    } else {
        plant_ideal_step(p, e_left_v, e_right_v, dt_s);
    }
    if (p->sense.on)
        sense_update(p);
}

void plant_get_state(const plant_t *p, plant_state_t *s)
{
    plant_ideal_get_state(p, s);
    if (!p->rough.on)
        return;
    const plant_rough_t *q = &p->rough;
    for (int k = 0; k < 2; k++)
        s->speed_rad_s[k] = q->slip ? q->w_rad_s[k]
                                    : (p->v_m_s + (k == 1 ? q->b_m : -q->b_m) * p->omega_rad_s) / q->r_m[k];
}

void plant_set_state(plant_t *p, const plant_state_t *s)
{
    if (!p->rough.on) {
        plant_ideal_set_state(p, s);
        return;
    }
    plant_rough_t *q = &p->rough;
    p->x_m = s->x_m;
    p->y_m = s->y_m;
    p->theta_rad = s->theta_rad;
    const double sl = q->r_m[0] * s->speed_rad_s[0], sr = q->r_m[1] * s->speed_rad_s[1];
    p->v_m_s = 0.5 * (sl + sr);
    p->omega_rad_s = (sr - sl) / (2.0 * q->b_m);
    for (int k = 0; k < 2; k++) {
        p->phi_rad[k] = s->angle_rad[k];
        q->w_rad_s[k] = q->u_rad_s[k] = s->speed_rad_s[k];
        q->gap_rad[k] = 0.0;
        p->i_a[k] = p->open[k] ? 0.0 : s->current_a[k];
    }
    if (p->sense.on)
        sense_update(p);
}

int64_t plant_encoder_count(const plant_t *p, int side)
{
    if (!p->sense.on && !p->rough.on)
        return plant_ideal_encoder_count(p, side);
    /* §3, §5: the motor angle (wheel + backlash gap), edge jitter, missed counts */
    const double motor = p->phi_rad[side] + p->rough.gap_rad[side];
    const double c = motor * p->robot.gear_ratio * (double)p->robot.counts_per_motor_rev / ROUGH_TWO_PI;
    return (int64_t)floor(c + p->sense.jitter_counts[side]) - p->sense.lost[side];
}

double plant_current_a(const plant_t *p, int side)
{
    if (p->sense.on) /* §6 */
        return p->i_a[side] + p->robot.imp.current_offset_a[side] + p->sense.i_noise_a[side];
    return p->i_a[side];
}

void plant_set_wheel_locked(plant_t *p, int side, bool locked)
{
    if (!p->rough.on) {
        plant_ideal_set_wheel_locked(p, side, locked);
        return;
    }
    p->locked[side] = locked; /* §9: a jammed gearbox, stopped by the friction step */
}
