/*
 * test_plant.c - the plant against docs/model.md §7's analytic results and against
 * independent references written here: the 5-coordinate Lagrangian form of
 * docs/model.md §3.1 reduced numerically, and a tight-tolerance Dormand-Prince
 * integration of docs/model.md §4 in wheel coordinates.
 */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "plant.h"

#define L_ 0 /* hal side left */
#define R_ 1 /* hal side right */

static void assert_rel(double got, double want, double rel, const char *what)
{
    double err = fabs(got - want);
    double tol = rel * fabs(want);
    if (!(err <= tol)) {
        print_error("%s: got %.12g want %.12g (rel err %.3g > %.3g)\n", what, got, want,
                    err / fabs(want), rel);
        fail();
    }
}

static void assert_abs(double got, double want, double tol, const char *what)
{
    if (!(fabs(got - want) <= tol)) {
        print_error("%s: got %.12g want %.12g (err %.3g > %.3g)\n", what, got, want,
                    fabs(got - want), tol);
        fail();
    }
}

static double urand(double lo, double hi)
{
    return lo + (hi - lo) * ((double)rand() / (double)RAND_MAX);
}

static robot_t default_robot(void)
{
    robot_t r;
    robot_defaults(&r);
    return r;
}

/* The default robot; with L = 0 (the reduced model) when reduced. */
static robot_t robot_of_model(int reduced)
{
    robot_t rb = default_robot();
    if (reduced)
        rb.inductance_h = 0.0;
    return rb;
}

static robot_t random_robot(void)
{
    robot_t r;
    robot_defaults(&r);
    r.mass_kg = urand(1.0, 20.0);
    r.yaw_inertia_kg_m2 = urand(0.01, 0.5);
    r.com_offset_m = urand(-0.05, 0.1);
    r.wheel_separation_m = urand(0.1, 0.6);
    r.wheel_radius_m = urand(0.02, 0.15);
    r.wheel_inertia_kg_m2 = urand(0.0, 1e-3);
    r.rotor_inertia_kg_m2 = urand(0.0, 1e-5);
    r.gear_ratio = urand(1.0, 100.0);
    r.gear_efficiency = urand(0.5, 1.0);
    r.inductance_h = urand(1e-4, 5e-3);
    r.resistance_ohm = urand(0.5, 5.0);
    return r;
}

/* ------------------------------------------------------------------ independent model */

/* Derived constants of docs/model.md §4, computed here from the robot. */
typedef struct {
    double m, d, ic, r, b, jw, ktau, bv, ke, res, l;
} consts_t;

static consts_t consts_of(const robot_t *rb)
{
    consts_t c;
    c.m = rb->mass_kg;
    c.d = rb->com_offset_m;
    c.ic = rb->yaw_inertia_kg_m2;
    c.r = rb->wheel_radius_m;
    c.b = rb->wheel_separation_m / 2.0;
    const double n = rb->gear_ratio, eta = rb->gear_efficiency;
    c.jw = rb->wheel_inertia_kg_m2 + eta * n * n * rb->rotor_inertia_kg_m2;
    c.ktau = eta * n * rb->torque_constant_nm_per_a;
    c.bv = eta * n * n * rb->viscous_friction_nm_s_per_rad;
    c.ke = n * rb->back_emf_v_s_per_rad;
    c.res = rb->resistance_ohm;
    c.l = rb->inductance_h;
    return c;
}

/* docs/model.md §3.1: B(q), n(q, q') for q = [x y theta phi_r phi_l]. */
static void lagrange_b_n(const consts_t *c, double th, const double qd[5], double bm[5][5], double nv[5])
{
    memset(bm, 0, sizeof(double) * 25);
    const double s = sin(th), co = cos(th), md = c->m * c->d;
    bm[0][0] = c->m;
    bm[1][1] = c->m;
    bm[0][2] = bm[2][0] = -md * s;
    bm[1][2] = bm[2][1] = md * co;
    bm[2][2] = c->ic + c->m * c->d * c->d;
    bm[3][3] = bm[4][4] = c->jw;
    const double td = qd[2];
    nv[0] = -md * co * td * td;
    nv[1] = -md * s * td * td;
    nv[2] = nv[3] = nv[4] = 0.0;
}

/* docs/model.md §2: G(q) and its time derivative along q' = G w. */
static void g_and_gdot(const consts_t *c, double th, const double w[2], double g[5][2], double gd[5][2])
{
    const double s = sin(th), co = cos(th), r = c->r, b = c->b;
    const double thd = r * (w[0] - w[1]) / (2.0 * b);
    const double gg[5][2] = { { r / 2 * co, r / 2 * co }, { r / 2 * s, r / 2 * s },
                              { r / (2 * b), -r / (2 * b) }, { 1, 0 }, { 0, 1 } };
    const double gdd[5][2] = { { -r / 2 * s * thd, -r / 2 * s * thd }, { r / 2 * co * thd, r / 2 * co * thd },
                               { 0, 0 }, { 0, 0 }, { 0, 0 } };
    memcpy(g, gg, sizeof gg);
    memcpy(gd, gdd, sizeof gdd);
}

/* M = G^T B G and m = G^T (B G' w + n), numerically (docs/model.md §3.2). w = (r, l). */
static void reduce_numeric(const consts_t *c, double th, const double w[2], double mm[2][2], double mv[2])
{
    double g[5][2], gd[5][2], bm[5][5], nv[5], qd[5];
    g_and_gdot(c, th, w, g, gd);
    for (int i = 0; i < 5; i++)
        qd[i] = g[i][0] * w[0] + g[i][1] * w[1];
    lagrange_b_n(c, th, qd, bm, nv);
    double bg[5][2], bgdw[5];
    for (int i = 0; i < 5; i++) {
        for (int j = 0; j < 2; j++) {
            bg[i][j] = 0;
            for (int k = 0; k < 5; k++)
                bg[i][j] += bm[i][k] * g[k][j];
        }
        bgdw[i] = 0;
        for (int k = 0; k < 5; k++)
            bgdw[i] += bm[i][k] * (gd[k][0] * w[0] + gd[k][1] * w[1]);
    }
    for (int i = 0; i < 2; i++) {
        for (int j = 0; j < 2; j++) {
            mm[i][j] = 0;
            for (int k = 0; k < 5; k++)
                mm[i][j] += g[k][i] * bg[k][j];
        }
        mv[i] = 0;
        for (int k = 0; k < 5; k++)
            mv[i] += g[k][i] * (bgdw[k] + nv[k]);
    }
}

/* Wheel accelerations (r, l) from M w' + m(w) = tau (docs/model.md §3.2, §4). */
static void wheel_accel_numeric(const consts_t *c, double th, const double w[2], const double i[2],
                                double wd[2])
{
    double mm[2][2], mv[2];
    reduce_numeric(c, th, w, mm, mv);
    const double tau[2] = { c->ktau * i[0] - c->bv * w[0], c->ktau * i[1] - c->bv * w[1] };
    const double det = mm[0][0] * mm[1][1] - mm[0][1] * mm[1][0];
    const double f0 = tau[0] - mv[0], f1 = tau[1] - mv[1];
    wd[0] = (mm[1][1] * f0 - mm[0][1] * f1) / det;
    wd[1] = (-mm[1][0] * f0 + mm[0][0] * f1) / det;
}

/* Kinetic energy 1/2 q'^T B q' with q' = G w (docs/model.md §3.1). */
static double kinetic_energy(const consts_t *c, double th, const double w[2])
{
    double g[5][2], gd[5][2], bm[5][5], nv[5], qd[5];
    g_and_gdot(c, th, w, g, gd);
    for (int i = 0; i < 5; i++)
        qd[i] = g[i][0] * w[0] + g[i][1] * w[1];
    lagrange_b_n(c, th, qd, bm, nv);
    double t = 0;
    for (int i = 0; i < 5; i++)
        for (int j = 0; j < 5; j++)
            t += 0.5 * qd[i] * bm[i][j] * qd[j];
    return t;
}

/* ------------------------------------------------------------------ matrices */

static void test_plant_constraint_at_random_states_annihilates_g(void **state)
{
    (void)state;
    srand(1);
    for (int n = 0; n < 200; n++) {
        robot_t rb = random_robot();
        plant_t p;
        plant_init(&p, &rb);
        double at[3][5], g[5][2], th = urand(-10.0, 10.0);
        plant_constraint_at(&p, th, at);
        plant_constraint_g(&p, th, g);
        for (int i = 0; i < 3; i++)
            for (int j = 0; j < 2; j++) {
                double sum = 0;
                for (int k = 0; k < 5; k++)
                    sum += at[i][k] * g[k][j];
                assert_abs(sum, 0.0, 1e-14, "A^T G");
            }
        /* and G spans the constraint null space: rank 2 (lower block is I) */
        assert_abs(g[3][0], 1.0, 0.0, "G[3][0]");
        assert_abs(g[4][1], 1.0, 0.0, "G[4][1]");
    }
}

static void test_plant_mass_matrix_random_robots_symmetric_positive_definite(void **state)
{
    (void)state;
    srand(2);
    for (int n = 0; n < 200; n++) {
        robot_t rb = random_robot();
        plant_t p;
        plant_init(&p, &rb);
        consts_t c = consts_of(&rb);
        double m[2][2], mm[2][2], mv[2];
        const double w[2] = { urand(-50, 50), urand(-50, 50) };
        const double th = urand(-4, 4);
        plant_mass_matrix(&p, m);
        assert_true(m[0][1] == m[1][0]);
        assert_true(m[0][0] > 0.0);
        assert_true(m[0][0] * m[1][1] - m[0][1] * m[1][0] > 0.0);
        reduce_numeric(&c, th, w, mm, mv);
        for (int i = 0; i < 2; i++)
            for (int j = 0; j < 2; j++)
                assert_rel(m[i][j], mm[i][j], 1e-12, "M vs G^T B G");
        double gv[2];
        plant_gyro_vector(&p, w, gv);
        for (int i = 0; i < 2; i++)
            assert_abs(gv[i], mv[i], 1e-12 * (1.0 + fabs(mv[i])), "m(w) vs G^T(B G' w + n)");
        /* w^T m(w) = 0: the gyroscopic term does no work */
        assert_abs(w[0] * gv[0] + w[1] * gv[1], 0.0, 1e-9, "w^T m(w)");
    }
}

/* plant_derivatives (the (v, omega) closed form the integrator uses) against
 * the 5-coordinate form reduced numerically, on random robots and states. */
static void test_plant_derivatives_random_states_match_lagrangian_reduction(void **state)
{
    (void)state;
    srand(3);
    for (int n = 0; n < 500; n++) {
        robot_t rb = random_robot();
        if (n % 5 == 0)
            rb.inductance_h = 0.0;
        plant_t p;
        plant_init(&p, &rb);
        consts_t c = consts_of(&rb);
        plant_state_t s;
        memset(&s, 0, sizeof s);
        s.theta_rad = urand(-4, 4);
        s.speed_rad_s[L_] = urand(-40, 40);
        s.speed_rad_s[R_] = urand(-40, 40);
        s.current_a[L_] = urand(-6, 6);
        s.current_a[R_] = urand(-6, 6);
        plant_set_state(&p, &s);
        const double el = urand(-12, 12), er = urand(-12, 12);
        plant_deriv_t d;
        plant_derivatives(&p, el, er, &d);

        const double w[2] = { s.speed_rad_s[R_], s.speed_rad_s[L_] }; /* (r, l) */
        double i[2] = { s.current_a[R_], s.current_a[L_] };
        const double e[2] = { er, el };
        if (rb.inductance_h == 0.0)
            for (int k = 0; k < 2; k++)
                i[k] = (e[k] - c.ke * w[k]) / c.res; /* docs/model.md §4, L = 0 */
        double wd[2];
        wheel_accel_numeric(&c, s.theta_rad, w, i, wd);
        assert_abs(d.accel_rad_s2[R_], wd[0], 1e-9 * (1.0 + fabs(wd[0])), "phi_r''");
        assert_abs(d.accel_rad_s2[L_], wd[1], 1e-9 * (1.0 + fabs(wd[1])), "phi_l''");
        if (rb.inductance_h > 0.0) {
            for (int k = 0; k < 2; k++) {
                const double di = (e[k] - c.res * i[k] - c.ke * w[k]) / c.l;
                const int side = k == 0 ? R_ : L_;
                assert_abs(d.current_dot_a_s[side], di, 1e-9 * (1.0 + fabs(di)), "di/dt");
            }
        }
    }
}

/* ------------------------------------------------------------------ docs/model.md §7 */

static void run(plant_t *p, double el, double er, double seconds)
{
    const long n = lround(seconds / 1e-3);
    for (long k = 0; k < n; k++)
        plant_step(p, el, er, 1e-3);
}

static double phi_ss(const robot_t *r, double e)
{
    /* docs/model.md §7: phi'_ss = K_t E / (N (K_t K_w + R b_m)) */
    const double kt = r->torque_constant_nm_per_a, kw = r->back_emf_v_s_per_rad;
    return kt * e / (r->gear_ratio * (kt * kw + r->resistance_ohm * r->viscous_friction_nm_s_per_rad));
}

static void check_straight_steady(double e, double inductance)
{
    robot_t rb = default_robot();
    rb.inductance_h = inductance;
    plant_t p;
    plant_init(&p, &rb);
    run(&p, e, e, 5.0);
    plant_state_t s;
    plant_get_state(&p, &s);
    const double want = phi_ss(&rb, e);
    assert_rel(s.speed_rad_s[L_], want, 1e-6, "left speed");
    assert_rel(s.speed_rad_s[R_], want, 1e-6, "right speed");
    assert_abs(s.omega_rad_s, 0.0, 1e-12, "omega");
    assert_abs(s.y_m, 0.0, 1e-12, "y");
    const double i_ss = (e - rb.gear_ratio * rb.back_emf_v_s_per_rad * want) / rb.resistance_ohm;
    assert_rel(s.current_a[L_], i_ss, 1e-6, "left current");
    assert_rel(s.current_a[R_], i_ss, 1e-6, "right current");
}

static void test_plant_step_equal_voltages_reaches_steady_speed(void **state)
{
    (void)state;
    robot_t rb = default_robot();
    assert_abs(phi_ss(&rb, 12.0), 34.558, 5e-4, "table: 34.558 rad/s at 12 V");
    assert_abs(rb.wheel_radius_m * phi_ss(&rb, 6.0), 0.8639, 5e-5, "table: 0.8639 m/s at 6 V");
    check_straight_steady(6.0, rb.inductance_h);
    check_straight_steady(12.0, rb.inductance_h);
    check_straight_steady(12.0, 0.0);
    check_straight_steady(-6.0, 0.0);
}

static void test_plant_step_reduced_order_straight_is_first_order(void **state)
{
    (void)state;
    robot_t rb = default_robot();
    rb.inductance_h = 0.0;
    consts_t c = consts_of(&rb);
    const double cc = c.ktau * c.ke / c.res + c.bv;                 /* docs/model.md §4: c */
    const double tau_v = (c.m * c.r * c.r / 2.0 + c.jw) / cc;       /* docs/model.md §7 */
    assert_abs(tau_v, 0.1797, 5e-5, "table: tau_v");
    const double v_ss = c.r * phi_ss(&rb, 12.0);
    plant_t p;
    plant_init(&p, &rb);
    const double t_check[3] = { 0.05, 0.18, 0.5 };
    double t = 0.0;
    for (int k = 0; k < 3; k++) {
        run(&p, 12.0, 12.0, t_check[k] - t);
        t = t_check[k];
        plant_state_t s;
        plant_get_state(&p, &s);
        assert_rel(s.v_m_s, v_ss * (1.0 - exp(-t / tau_v)), 1e-6, "v(t)");
        assert_rel(s.x_m, v_ss * (t - tau_v * (1.0 - exp(-t / tau_v))), 1e-6, "x(t)");
    }
}

/* Real root of docs/model.md §7's cubic c3 w^3 + c1 w - c0 = 0 (Newton from the d = 0 root). */
static void steady_turn(const robot_t *rb, double er, double el, double *omega, double *v)
{
    consts_t c = consts_of(rb);
    const double a = c.ktau / c.res, cc = c.ktau * c.ke / c.res + c.bv;
    const double r = c.r, b = c.b, md = c.m * c.d;
    const double c3 = r * r * r * md * md / (2.0 * b * cc);
    const double c1 = 2.0 * b * cc / r + r * r * md * a * (er + el) / (2.0 * b * cc);
    const double c0 = a * (er - el);
    double w = c0 / c1;
    for (int k = 0; k < 100; k++)
        w -= (c3 * w * w * w + c1 * w - c0) / (3.0 * c3 * w * w + c1);
    *omega = w;
    *v = r * (a * (er + el) + r * md * w * w) / (2.0 * cc);
}

static void check_turn(double el, double er, double w_table, double v_table)
{
    robot_t rb = default_robot();
    double w_want, v_want;
    steady_turn(&rb, er, el, &w_want, &v_want);
    assert_abs(w_want, w_table, 5e-4, "table omega");
    assert_abs(v_want, v_table, 5e-4, "table v");
    for (int red = 0; red < 2; red++) {
        robot_t r2 = rb;
        if (red)
            r2.inductance_h = 0.0;
        plant_t p;
        plant_init(&p, &r2);
        run(&p, el, er, 6.0);
        plant_state_t s;
        plant_get_state(&p, &s);
        assert_rel(s.omega_rad_s, w_want, 1e-6, "omega");
        assert_rel(s.v_m_s, v_want, 1e-6, "v");
    }
}

static void test_plant_step_arc_8v_4v_matches_cubic(void **state)
{
    (void)state;
    check_turn(4.0, 8.0, 2.1606, 0.8816);
}

static void test_plant_step_spin_6v_drifts_forward(void **state)
{
    (void)state;
    check_turn(-6.0, 6.0, 7.929, 0.2374);
    /* A drifts on a circle of radius v/omega = 0.030 m */
    robot_t rb = default_robot();
    plant_t p;
    plant_init(&p, &rb);
    run(&p, -6.0, 6.0, 6.0);
    assert_abs(p.v_m_s / p.omega_rad_s, 0.030, 5e-4, "drift radius");
}

/* ------------------------------------------------------------------ energy */

typedef struct {
    double t;
    double el, er;
} seg_t;

/* steps, a turn, a spin, reversal: [t, left, right) */
static const seg_t schedule[] = {
    { 0.0, 12.0, 12.0 }, { 0.5, 4.0, 8.0 }, { 1.0, 6.0, -6.0 }, { 1.5, -6.0, 6.0 },
    { 1.8, -12.0, -12.0 }, { 2.3, 12.0, -3.0 }, { 2.7, 0.0, 0.0 },
};
#define N_SEG (sizeof schedule / sizeof schedule[0])

static void voltages_at(double t, double *el, double *er)
{
    for (size_t k = N_SEG; k-- > 0;)
        if (t >= schedule[k].t - 1e-12) {
            *el = schedule[k].el;
            *er = schedule[k].er;
            return;
        }
    *el = *er = 0.0;
}

static double stored_energy(const plant_t *p, const consts_t *c)
{
    plant_state_t s;
    plant_get_state(p, &s);
    const double w[2] = { s.speed_rad_s[R_], s.speed_rad_s[L_] };
    return kinetic_energy(c, s.theta_rad, w) +
           0.5 * c->l * (s.current_a[0] * s.current_a[0] + s.current_a[1] * s.current_a[1]);
}

/* eta = 1: d/dt(T + L|i|^2/2) = E.i - R|i|^2 - N^2 b_m |w|^2 (docs/model.md §4). */
static void test_plant_step_lossless_gear_energy_balances(void **state)
{
    (void)state;
    robot_t rb = default_robot();
    rb.gear_efficiency = 1.0;
    consts_t c = consts_of(&rb);
    const double nb = rb.gear_ratio * rb.gear_ratio * rb.viscous_friction_nm_s_per_rad;
    plant_t p;
    plant_init(&p, &rb);
    const double h = 2e-5; /* Simpson panels of 2h */
    const long n = lround(3.0 / h);
    double e0 = stored_energy(&p, &c), w_in = 0, w_cu = 0, w_fr = 0;
    double el = 0, er = 0;
    /* power terms at the panel's points, p_in(k), p_cu(k), p_fr(k) */
    double f_in[3], f_cu[3], f_fr[3];
    for (long k = 0; k < n; k += 2) {
        voltages_at((double)k * h, &el, &er);
        for (int j = 0; j < 3; j++) {
            plant_state_t s;
            plant_get_state(&p, &s);
            f_in[j] = el * s.current_a[L_] + er * s.current_a[R_];
            f_cu[j] = rb.resistance_ohm * (s.current_a[0] * s.current_a[0] + s.current_a[1] * s.current_a[1]);
            f_fr[j] = nb * (s.speed_rad_s[0] * s.speed_rad_s[0] + s.speed_rad_s[1] * s.speed_rad_s[1]);
            if (j < 2)
                plant_step(&p, el, er, h);
        }
        w_in += h / 3.0 * (f_in[0] + 4 * f_in[1] + f_in[2]);
        w_cu += h / 3.0 * (f_cu[0] + 4 * f_cu[1] + f_cu[2]);
        w_fr += h / 3.0 * (f_fr[0] + 4 * f_fr[1] + f_fr[2]);
    }
    /* The schedule's switch times fall on panel boundaries, so E is constant
     * and the power terms smooth within each Simpson panel. */
    const double de = stored_energy(&p, &c) - e0;
    print_message("energy: input %.6f J, copper %.6f J, friction %.6f J, stored change %.6f J, "
                  "residual %.3g J\n", w_in, w_cu, w_fr, de, de - (w_in - w_cu - w_fr));
    assert_true(w_in > 10.0);
    assert_abs(de, w_in - w_cu - w_fr, 1e-6 * w_in, "energy balance");
}

/* ------------------------------------------------------------------ convergence */

/* docs/model.md §4 in wheel coordinates, written independently of the plant:
 * y = [x, y, theta, phi_r, phi_l, w_r, w_l, i_r, i_l]. */
typedef struct {
    consts_t c;
    double alpha, beta, kgyro;
    double er, el;
    bool reduced;
} ref_t;

static void ref_init(ref_t *rf, const robot_t *rb)
{
    rf->c = consts_of(rb);
    const consts_t *c = &rf->c;
    const double ia = c->ic + c->m * c->d * c->d;
    rf->alpha = c->m * c->r * c->r / 4 + ia * c->r * c->r / (4 * c->b * c->b) + c->jw;
    rf->beta = c->m * c->r * c->r / 4 - ia * c->r * c->r / (4 * c->b * c->b);
    rf->kgyro = c->m * c->d * c->r * c->r * c->r / (4 * c->b * c->b);
    rf->reduced = rb->inductance_h == 0.0;
}

static void ref_f(const ref_t *rf, const double y[9], double dy[9])
{
    const consts_t *c = &rf->c;
    const double th = y[2], wr = y[5], wl = y[6];
    double ir = y[7], il = y[8];
    if (rf->reduced) {
        ir = (rf->er - c->ke * wr) / c->res;
        il = (rf->el - c->ke * wl) / c->res;
    }
    const double v = c->r * (wr + wl) / 2;
    dy[0] = v * cos(th);
    dy[1] = v * sin(th);
    dy[2] = c->r * (wr - wl) / (2 * c->b);
    dy[3] = wr;
    dy[4] = wl;
    const double m0 = rf->kgyro * (wr - wl) * wl, m1 = -rf->kgyro * (wr - wl) * wr;
    const double f0 = c->ktau * ir - c->bv * wr - m0, f1 = c->ktau * il - c->bv * wl - m1;
    const double det = rf->alpha * rf->alpha - rf->beta * rf->beta;
    dy[5] = (rf->alpha * f0 - rf->beta * f1) / det;
    dy[6] = (-rf->beta * f0 + rf->alpha * f1) / det;
    if (rf->reduced) {
        dy[7] = dy[8] = 0;
    } else {
        dy[7] = (rf->er - c->res * ir - c->ke * wr) / c->l;
        dy[8] = (rf->el - c->res * il - c->ke * wl) / c->l;
    }
}

/* Dormand-Prince 5(4), adaptive, from t to t + span exactly; *h carries over. */
static void ref_advance(const ref_t *rf, double y[9], double span, double *h, double tol)
{
    static const double c2 = 1. / 5, c3 = 3. / 10, c4 = 4. / 5, c5 = 8. / 9;
    static const double a21 = 1. / 5, a31 = 3. / 40, a32 = 9. / 40, a41 = 44. / 45, a42 = -56. / 15,
                        a43 = 32. / 9, a51 = 19372. / 6561, a52 = -25360. / 2187, a53 = 64448. / 6561,
                        a54 = -212. / 729, a61 = 9017. / 3168, a62 = -355. / 33, a63 = 46732. / 5247,
                        a64 = 49. / 176, a65 = -5103. / 18656, a71 = 35. / 384, a73 = 500. / 1113,
                        a74 = 125. / 192, a75 = -2187. / 6784, a76 = 11. / 84;
    static const double e1 = 71. / 57600, e3 = -71. / 16695, e4 = 71. / 1920, e5 = -17253. / 339200,
                        e6 = 22. / 525, e7 = -1. / 40;
    (void)c2; (void)c3; (void)c4; (void)c5;
    double t = 0;
    while (t < span) {
        double hh = *h;
        bool last = false;
        if (t + hh >= span) {
            hh = span - t;
            last = true;
        }
        double k1[9], k2[9], k3[9], k4[9], k5[9], k6[9], k7[9], yt[9], y5[9];
        ref_f(rf, y, k1);
        for (int i = 0; i < 9; i++) yt[i] = y[i] + hh * a21 * k1[i];
        ref_f(rf, yt, k2);
        for (int i = 0; i < 9; i++) yt[i] = y[i] + hh * (a31 * k1[i] + a32 * k2[i]);
        ref_f(rf, yt, k3);
        for (int i = 0; i < 9; i++) yt[i] = y[i] + hh * (a41 * k1[i] + a42 * k2[i] + a43 * k3[i]);
        ref_f(rf, yt, k4);
        for (int i = 0; i < 9; i++)
            yt[i] = y[i] + hh * (a51 * k1[i] + a52 * k2[i] + a53 * k3[i] + a54 * k4[i]);
        ref_f(rf, yt, k5);
        for (int i = 0; i < 9; i++)
            yt[i] = y[i] + hh * (a61 * k1[i] + a62 * k2[i] + a63 * k3[i] + a64 * k4[i] + a65 * k5[i]);
        ref_f(rf, yt, k6);
        for (int i = 0; i < 9; i++)
            y5[i] = y[i] + hh * (a71 * k1[i] + a73 * k3[i] + a74 * k4[i] + a75 * k5[i] + a76 * k6[i]);
        ref_f(rf, y5, k7);
        double err = 0;
        for (int i = 0; i < 9; i++) {
            const double ei = hh * (e1 * k1[i] + e3 * k3[i] + e4 * k4[i] + e5 * k5[i] + e6 * k6[i] + e7 * k7[i]);
            const double sc = tol * (1.0 + fabs(y[i]));
            const double q = ei / sc;
            err += q * q;
        }
        err = sqrt(err / 9);
        if (err <= 1.0) {
            t = last ? span : t + hh;
            memcpy(y, y5, sizeof y5);
        }
        double fac = err > 0 ? 0.9 * pow(err, -0.2) : 5.0;
        fac = fac < 0.2 ? 0.2 : (fac > 5.0 ? 5.0 : fac);
        if (!(last && err <= 1.0))
            *h = hh * fac;
    }
}

static void check_convergence_robot(const robot_t *robot, int steps_ms, double *errs);

static void check_convergence(double inductance, double *errs)
{
    robot_t rb = default_robot();
    rb.inductance_h = inductance;
    check_convergence_robot(&rb, 3000, errs);
}

static void check_convergence_robot(const robot_t *robot, int steps_ms, double *errs)
{
    const robot_t rb = *robot;
    const double inductance = rb.inductance_h;
    plant_t p;
    plant_init(&p, &rb);
    ref_t rf;
    ref_init(&rf, &rb);
    double y[9] = { 0 };
    double h = 1e-6;
    for (int k = 0; k < 6; k++)
        errs[k] = 0;
    for (int k = 0; k < steps_ms; k++) {
        double el, er;
        voltages_at(k * 1e-3 * 3000.0 / steps_ms, &el, &er);
        rf.el = el;
        rf.er = er;
        plant_step(&p, el, er, 1e-3);
        ref_advance(&rf, y, 1e-3, &h, 1e-11);
        plant_state_t s;
        plant_get_state(&p, &s);
        double ir = y[7], il = y[8];
        if (rf.reduced) {
            ir = (er - rf.c.ke * y[5]) / rf.c.res;
            il = (el - rf.c.ke * y[6]) / rf.c.res;
        }
        const double e[6] = { hypot(s.x_m - y[0], s.y_m - y[1]), fabs(s.theta_rad - y[2]),
                              fmax(fabs(s.angle_rad[R_] - y[3]), fabs(s.angle_rad[L_] - y[4])),
                              fmax(fabs(s.speed_rad_s[R_] - y[5]), fabs(s.speed_rad_s[L_] - y[6])),
                              fmax(fabs(s.current_a[R_] - ir), fabs(s.current_a[L_] - il)),
                              fabs(s.omega_rad_s - rf.c.r * (y[5] - y[6]) / (2 * rf.c.b)) };
        for (int j = 0; j < 6; j++)
            errs[j] = fmax(errs[j], e[j]);
    }
    print_message("L = %g H: max |dpos| %.3g m, |dtheta| %.3g rad, |dphi| %.3g rad, "
                  "|dw| %.3g rad/s, |di| %.3g A, |domega| %.3g rad/s (final x %.4f y %.4f)\n",
                  inductance, errs[0], errs[1], errs[2], errs[3], errs[4], errs[5], y[0], y[1]);
    assert_true(errs[0] <= 1e-4);
    assert_true(errs[1] <= 1e-4);
    assert_true(errs[2] <= 1e-4);
    assert_true(errs[3] <= 1e-3);
    assert_true(errs[4] <= 1e-3);
    assert_true(errs[5] <= 1e-3);
}

static void test_plant_step_demanding_3s_run_matches_tight_reference(void **state)
{
    (void)state;
    double errs[6];
    check_convergence(0.001, errs);
    check_convergence(0.0, errs);
}

/* Other robots: stiffer electrical poles (h lambda up to ~100), underdamped
 * motor modes, CoM behind the axle; the compressed schedule over 0.6 s. */
static void test_plant_step_random_robots_match_tight_reference(void **state)
{
    (void)state;
    srand(7);
    for (int n = 0; n < 6; n++) {
        robot_t rb = random_robot();
        if (n == 0)
            rb.inductance_h = 2e-5; /* R/L ~ 1e5 1/s */
        if (n == 1) {
            rb.inductance_h = 0.02; /* underdamped electro-mechanical mode */
            rb.resistance_ohm = 0.5;
        }
        double errs[6];
        check_convergence_robot(&rb, 600, errs);
    }
}

/* ------------------------------------------------------------------ sensors */

static void test_plant_encoder_count_angles_quantized_with_sign(void **state)
{
    (void)state;
    robot_t rb = default_robot();
    plant_t p;
    plant_init(&p, &rb);
    const double count_rad = 2.0 * M_PI / (30.0 * 64.0); /* one count = 3.27 mrad */
    assert_abs(count_rad, 3.27e-3, 5e-6, "brief: 1 count = 3.27 mrad");
    plant_state_t s;
    plant_get_state(&p, &s);
    assert_int_equal(plant_encoder_count(&p, L_), 0);
    const double angles[] = { 0.4, 1.0 - 1e-6, 1.0 + 1e-6, 1919.5, 1920.0 + 1e-6, -1e-6, -0.999, -1.0001, -5000.3 };
    const int64_t want[] = { 0, 0, 1, 1919, 1920, -1, -1, -2, -5001 };
    for (size_t k = 0; k < sizeof angles / sizeof angles[0]; k++) {
        s.angle_rad[L_] = angles[k] * count_rad;
        s.angle_rad[R_] = -angles[k] * count_rad;
        plant_set_state(&p, &s);
        assert_int_equal(plant_encoder_count(&p, L_), want[k]);
        assert_int_equal(plant_encoder_count(&p, R_), (int64_t)floor(-angles[k]));
    }
    /* driving forward counts up on both sides, backward counts down */
    plant_init(&p, &rb);
    run(&p, 6.0, 6.0, 1.0);
    plant_get_state(&p, &s);
    assert_true(plant_encoder_count(&p, L_) > 0);
    assert_int_equal(plant_encoder_count(&p, L_), (int64_t)floor(s.angle_rad[L_] / count_rad));
    assert_rel(s.angle_rad[L_], s.x_m / rb.wheel_radius_m, 1e-9, "rolling: phi = x / r");
    run(&p, -12.0, -12.0, 3.0);
    assert_true(plant_encoder_count(&p, L_) < 0);
    assert_true(plant_encoder_count(&p, R_) < 0);
}

static void test_plant_battery_voltage_set_reads_back(void **state)
{
    (void)state;
    robot_t rb = default_robot();
    plant_t p;
    plant_init(&p, &rb);
    assert_true(plant_battery_voltage_v(&p) == 12.0);
    plant_set_battery_voltage(&p, 9.5);
    assert_true(plant_battery_voltage_v(&p) == 9.5);
}

/* ------------------------------------------------------------------ faults */

static void test_plant_set_wheel_locked_left_pivots_on_left_wheel(void **state)
{
    (void)state;
    for (int red = 0; red < 2; red++) {
        robot_t rb = robot_of_model(red);
        consts_t c = consts_of(&rb);
        plant_t p;
        plant_init(&p, &rb);
        plant_set_wheel_locked(&p, L_, true);
        run(&p, 12.0, 12.0, 4.0);
        plant_state_t s;
        plant_get_state(&p, &s);
        /* the left wheel centre A + b e_y stays where it was: (0, b) */
        assert_abs(s.x_m - c.b * sin(s.theta_rad), 0.0, 1e-9, "pivot x");
        assert_abs(s.y_m + c.b * cos(s.theta_rad), c.b, 1e-9, "pivot y");
        assert_true(s.speed_rad_s[L_] == 0.0);
        assert_true(s.angle_rad[L_] == 0.0);
        assert_int_equal(plant_encoder_count(&p, L_), 0);
        assert_true(s.omega_rad_s > 0.0); /* right wheel drives: counter-clockwise */
        /* free wheel: alpha w' = a E - c w settles at the unloaded speed */
        assert_rel(s.speed_rad_s[R_], phi_ss(&rb, 12.0), 1e-6, "free wheel speed");
        /* locked motor stalls: E / R, 5.5 A */
        assert_rel(s.current_a[L_], 12.0 / rb.resistance_ohm, 1e-9, "stall current");
        assert_abs(s.current_a[L_], 5.5, 1e-3, "stall current 5.5 A");
        /* pivot dynamics time constant: alpha / c (docs/model.md §3.2: alpha = I_P r^2/4b^2 + J_w) */
        const double cc = c.ktau * c.ke / c.res + c.bv;
        const double ip = c.ic + c.m * (c.d * c.d + c.b * c.b);
        const double tau = (ip * c.r * c.r / (4 * c.b * c.b) + c.jw) / cc;
        plant_init(&p, &rb);
        plant_set_wheel_locked(&p, L_, true);
        run(&p, 0.0, 12.0, 0.3);
        plant_get_state(&p, &s);
        /* L > 0 adds a 0.46 ms lag: compare loosely there, exactly for L = 0 */
        assert_rel(s.speed_rad_s[R_], phi_ss(&rb, 12.0) * (1 - exp(-0.3 / tau)), red ? 1e-6 : 1e-2,
                   "pivot first-order response");
        /* release: rolls normally again */
        plant_set_wheel_locked(&p, L_, false);
        run(&p, 12.0, 12.0, 5.0);
        plant_get_state(&p, &s);
        assert_rel(s.speed_rad_s[L_], phi_ss(&rb, 12.0), 1e-6, "released left");
    }
}

static void test_plant_set_wheel_locked_moving_conserves_free_momentum(void **state)
{
    (void)state;
    robot_t rb = default_robot();
    consts_t c = consts_of(&rb);
    plant_t p;
    plant_init(&p, &rb);
    run(&p, 12.0, 6.0, 1.0);
    plant_state_t s0, s1;
    plant_get_state(&p, &s0);
    double mm[2][2], mv[2];
    const double w0[2] = { s0.speed_rad_s[R_], s0.speed_rad_s[L_] };
    reduce_numeric(&c, s0.theta_rad, w0, mm, mv);
    plant_set_wheel_locked(&p, R_, true);
    plant_get_state(&p, &s1);
    assert_true(s1.speed_rad_s[R_] == 0.0);
    /* generalized momentum of the free (left) coordinate: (M w)_l */
    const double pl0 = mm[1][0] * w0[0] + mm[1][1] * w0[1];
    const double pl1 = mm[1][1] * s1.speed_rad_s[L_];
    assert_rel(pl1, pl0, 1e-12, "free momentum");
    /* pivots on the right wheel centre A - b e_y afterwards */
    const double px = s1.x_m + c.b * sin(s1.theta_rad), py = s1.y_m - c.b * cos(s1.theta_rad);
    run(&p, 12.0, 12.0, 1.0);
    plant_state_t s2;
    plant_get_state(&p, &s2);
    assert_abs(s2.x_m + c.b * sin(s2.theta_rad), px, 1e-9, "pivot x");
    assert_abs(s2.y_m - c.b * cos(s2.theta_rad), py, 1e-9, "pivot y");
    assert_true(s2.omega_rad_s < 0.0); /* left wheel drives: clockwise */
    /* both locked: nothing moves, both stall */
    plant_set_wheel_locked(&p, L_, true);
    run(&p, 12.0, -12.0, 0.1);
    plant_state_t s3;
    plant_get_state(&p, &s3);
    assert_true(s3.v_m_s == 0.0 && s3.omega_rad_s == 0.0);
    assert_true(s3.x_m == s2.x_m && s3.theta_rad == s2.theta_rad);
    assert_rel(s3.current_a[R_], -12.0 / rb.resistance_ohm, 1e-9, "stall right");
}

static void test_plant_set_motor_open_no_current_no_torque(void **state)
{
    (void)state;
    for (int red = 0; red < 2; red++) {
        robot_t rb = robot_of_model(red);
        consts_t c = consts_of(&rb);
        plant_t p;
        plant_init(&p, &rb);
        run(&p, 12.0, 12.0, 1.0);
        plant_set_motor_open(&p, R_, true);
        plant_state_t s;
        plant_get_state(&p, &s);
        assert_true(s.current_a[R_] == 0.0);
        plant_deriv_t d;
        plant_derivatives(&p, 12.0, 12.0, &d);
        assert_true(d.current_dot_a_s[R_] == 0.0);
        /* the right wheel's torque is now only friction -B_v w_r: check the
         * right-wheel acceleration against the reduced 5-coordinate form */
        const double w[2] = { s.speed_rad_s[R_], s.speed_rad_s[L_] };
        double il = s.current_a[L_];
        if (red)
            il = (12.0 - c.ke * w[1]) / c.res;
        const double i[2] = { 0.0, il };
        double wd[2];
        wheel_accel_numeric(&c, s.theta_rad, w, i, wd);
        assert_abs(d.accel_rad_s2[R_], wd[0], 1e-9 * (1 + fabs(wd[0])), "open: phi_r''");
        assert_abs(d.accel_rad_s2[L_], wd[1], 1e-9 * (1 + fabs(wd[1])), "open: phi_l''");
        for (int k = 0; k < 1000; k++) {
            plant_step(&p, 12.0, 12.0, 1e-3);
            assert_true(plant_current_a(&p, R_) == 0.0);
        }
        plant_get_state(&p, &s);
        assert_true(s.omega_rad_s < -0.5); /* only the left pushes: turns clockwise */
        assert_true(s.speed_rad_s[R_] > 0.0); /* the right wheel is dragged along */
        /* reconnect: symmetric again */
        plant_set_motor_open(&p, R_, false);
        run(&p, 12.0, 12.0, 5.0);
        plant_get_state(&p, &s);
        assert_rel(s.speed_rad_s[R_], phi_ss(&rb, 12.0), 1e-6, "reconnected");
    }
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_plant_constraint_at_random_states_annihilates_g),
        cmocka_unit_test(test_plant_mass_matrix_random_robots_symmetric_positive_definite),
        cmocka_unit_test(test_plant_derivatives_random_states_match_lagrangian_reduction),
        cmocka_unit_test(test_plant_step_equal_voltages_reaches_steady_speed),
        cmocka_unit_test(test_plant_step_reduced_order_straight_is_first_order),
        cmocka_unit_test(test_plant_step_arc_8v_4v_matches_cubic),
        cmocka_unit_test(test_plant_step_spin_6v_drifts_forward),
        cmocka_unit_test(test_plant_step_lossless_gear_energy_balances),
        cmocka_unit_test(test_plant_step_demanding_3s_run_matches_tight_reference),
        cmocka_unit_test(test_plant_step_random_robots_match_tight_reference),
        cmocka_unit_test(test_plant_encoder_count_angles_quantized_with_sign),
        cmocka_unit_test(test_plant_battery_voltage_set_reads_back),
        cmocka_unit_test(test_plant_set_wheel_locked_left_pivots_on_left_wheel),
        cmocka_unit_test(test_plant_set_wheel_locked_moving_conserves_free_momentum),
        cmocka_unit_test(test_plant_set_motor_open_no_current_no_torque),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
