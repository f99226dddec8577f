/*
 * plant.c - docs/model.md §4 full model (and its L = 0 reduced order).
 *
 * The velocity subsystem s = (v, omega, i_l, i_r) does not depend on the pose
 * (docs/model.md §3.2: M is constant and m(w) q-independent), so it is integrated on
 * its own and the pose follows by quadrature. Written as
 *     s' = A s + B E + g(s),   g = (m d omega^2 / m_eff, -m d omega v / I_eff, 0, 0),
 * the stiff part (the electrical pole near -2200 1/s) is linear and is
 * propagated exactly by the exponential integrator ETDRK4 (Cox & Matthews
 * 2002); only the slow, quadratic g is approximated, to fourth order. The
 * augmented states int v dt, int omega dt (rows 4-5) give the heading and
 * wheel-angle increments from the same scheme. Internally arrays are indexed
 * by side (0 left, 1 right) like the API.
 *
 * The ideal model only: it knows nothing of the imperfections, whose layer
 * (plant_rough.c, the entry points of plant.h that it changes) wraps it.
 */
#include "plant_ideal.h"

#include <math.h>
#include <string.h>

#define PLANT_H_MAX_S 1.0e-3      /* longest step: one control period */
#define PLANT_TWO_PI 6.283185307179586476925

enum { SV = 0, SW = 1, SIL = 2, SIR = 3, NS = 4, NA = 6 };

/* ---------------------------------------------------------------- setup */

/* Linear part A, B of the current fault mode (docs/model.md §4, §3.2 closed form). */
static void plant_build_linear(plant_t *p)
{
    const robot_t *r = &p->robot;
    const double rad = r->wheel_radius_m, b = p->b_m;
    double wf[2][NS] = { { 1.0 / rad, -b / rad, 0, 0 }, { 1.0 / rad, b / rad, 0, 0 } }; /* §2 */
    double i_s[2][NS], i_e[2][2], tau_s[2][NS], tau_e[2][2];

    memset(p->lin_a, 0, sizeof p->lin_a);
    memset(p->lin_b, 0, sizeof p->lin_b);
    memset(i_s, 0, sizeof i_s);
    memset(i_e, 0, sizeof i_e);
    for (int k = 0; k < 2; k++) {
        if (p->locked[k])
            memset(wf[k], 0, sizeof wf[k]);
    }
    for (int k = 0; k < 2; k++) {
        if (p->open[k]) {
            /* no current */
        } else if (p->reduced) {
            /* docs/model.md §4, L = 0: i = (E - K_e w)/R */
            for (int j = 0; j < NS; j++)
                i_s[k][j] = -p->k_e_v_s / r->resistance_ohm * wf[k][j];
            i_e[k][k] = 1.0 / r->resistance_ohm;
        } else {
            i_s[k][SIL + k] = 1.0;
        }
        /* tau = K_tau i - B_v w */
        for (int j = 0; j < NS; j++)
            tau_s[k][j] = p->k_tau_nm_per_a * i_s[k][j] - p->b_v_nm_s * wf[k][j];
        for (int j = 0; j < 2; j++)
            tau_e[k][j] = p->k_tau_nm_per_a * i_e[k][j];
    }

    /* mechanical rows: coefficients (cv, cw) of tau_l and tau_r in v', omega' */
    double cv[2], cw[2];
    if (!p->locked[0] && !p->locked[1]) {
        /* m_eff v' = (tau_r + tau_l)/r + m d w^2;  I_eff w' = b (tau_r - tau_l)/r - m d w v */
        cv[0] = cv[1] = 1.0 / (rad * p->m_eff_kg);
        cw[1] = b / (rad * p->i_eff_kg_m2);
        cw[0] = -cw[1];
    } else if (p->locked[0] && p->locked[1]) {
        cv[0] = cv[1] = cw[0] = cw[1] = 0.0;
    } else {
        /* Row k of M w' + m(w) = tau with the other wheel's w = 0: alpha w_k' = tau_k
         * (m(w) vanishes); v' = (r/2) w_k', w' = +-(r/2b) w_k'. */
        const int k = p->locked[0] ? 1 : 0;
        cv[k] = 0.5 * rad / p->alpha_kg_m2;
        cw[k] = (k == 1 ? 1.0 : -1.0) * 0.5 * rad / (b * p->alpha_kg_m2);
        cv[1 - k] = cw[1 - k] = 0.0;
    }
    for (int k = 0; k < 2; k++) {
        for (int j = 0; j < NS; j++) {
            p->lin_a[SV][j] += cv[k] * tau_s[k][j];
            p->lin_a[SW][j] += cw[k] * tau_s[k][j];
        }
        for (int j = 0; j < 2; j++) {
            p->lin_b[SV][j] += cv[k] * tau_e[k][j];
            p->lin_b[SW][j] += cw[k] * tau_e[k][j];
        }
    }
    /* electrical rows: L i' = E - R i - K_e w */
    for (int k = 0; k < 2; k++) {
        if (p->reduced || p->open[k])
            continue;
        const double l = r->inductance_h;
        for (int j = 0; j < NS; j++)
            p->lin_a[SIL + k][j] = -p->k_e_v_s / l * wf[k][j];
        p->lin_a[SIL + k][SIL + k] -= r->resistance_ohm / l;
        p->lin_b[SIL + k][k] = 1.0 / l;
    }
    p->gyro = !p->locked[0] && !p->locked[1];
    p->etd[0].h_s = 0.0; /* invalidate the coefficient cache */
    p->etd[1].h_s = 0.0;
}

/* exp(w) for an n x n matrix (n <= 24, row-major), scaling and squaring with a
 * degree-18 Taylor polynomial at ||w/2^s||_1 <= 1/4 (truncation < 1e-28). */
#define EXPM_MAX 24
static void expm(int n, const double *w, double *out)
{
    double norm = 0.0;
    for (int j = 0; j < n; j++) {
        double col = 0.0;
        for (int i = 0; i < n; i++)
            col += fabs(w[i * n + j]);
        if (col > norm)
            norm = col;
    }
    int sq = 0;
    double scale = 1.0;
    while (norm * scale > 0.25) {
        scale *= 0.5;
        sq++;
    }
    static const int deg = 18;
    double x[EXPM_MAX * EXPM_MAX], acc[EXPM_MAX * EXPM_MAX], tmp[EXPM_MAX * EXPM_MAX];
    for (int i = 0; i < n * n; i++)
        x[i] = w[i] * scale;
    /* Horner: acc = I + x/1 (I + x/2 (I + ... (I + x/deg))) */
    for (int i = 0; i < n * n; i++)
        acc[i] = (i % (n + 1) == 0) ? 1.0 : 0.0;
    for (int k = deg; k >= 1; k--) {
        for (int i = 0; i < n; i++)
            for (int j = 0; j < n; j++) {
                double sum = 0.0;
                for (int m = 0; m < n; m++)
                    sum += x[i * n + m] * acc[m * n + j];
                tmp[i * n + j] = sum / (double)k + (i == j ? 1.0 : 0.0);
            }
        memcpy(acc, tmp, sizeof(double) * (size_t)(n * n));
    }
    for (int s = 0; s < sq; s++) {
        for (int i = 0; i < n; i++)
            for (int j = 0; j < n; j++) {
                double sum = 0.0;
                for (int m = 0; m < n; m++)
                    sum += acc[i * n + m] * acc[m * n + j];
                tmp[i * n + j] = sum;
            }
        memcpy(acc, tmp, sizeof(double) * (size_t)(n * n));
    }
    memcpy(out, acc, sizeof(double) * (size_t)(n * n));
}

/* phi_0..phi_kmax of (A' t), A' the augmented 6x6 matrix (rows 4-5 integrate v,
 * omega), from exp of the block matrix [[A't, I, 0..],[0, 0, I..],..,[0..0]]:
 * its first block row is [phi_0, phi_1, .., phi_kmax] (phi_0 = e^(A't)). */
static void phi_functions(const plant_t *p, double t, int kmax, double phi[4][NA][NA])
{
    double aug[NA][NA];
    memset(aug, 0, sizeof aug);
    for (int i = 0; i < NS; i++)
        for (int j = 0; j < NS; j++)
            aug[i][j] = p->lin_a[i][j];
    aug[4][SV] = 1.0;
    aug[5][SW] = 1.0;
    const int nb = kmax + 1, n = NA * nb;
    double w[EXPM_MAX * EXPM_MAX], e[EXPM_MAX * EXPM_MAX];
    memset(w, 0, sizeof w);
    for (int i = 0; i < NA; i++)
        for (int j = 0; j < NA; j++)
            w[i * n + j] = aug[i][j] * t;
    for (int blk = 0; blk + 1 < nb; blk++)
        for (int i = 0; i < NA; i++)
            w[(blk * NA + i) * n + (blk + 1) * NA + i] = 1.0;
    expm(n, w, e);
    for (int k = 0; k < nb; k++)
        for (int i = 0; i < NA; i++)
            for (int j = 0; j < NA; j++)
                phi[k][i][j] = e[i * n + k * NA + j];
}

static void etd_compute(const plant_t *p, double h, struct plant_etd *c)
{
    double ph[4][NA][NA], pq[4][NA][NA];
    phi_functions(p, h, 3, ph);
    phi_functions(p, 0.5 * h, 1, pq);
    const double bb[NA][2] = { { p->lin_b[0][0], p->lin_b[0][1] }, { p->lin_b[1][0], p->lin_b[1][1] },
                               { p->lin_b[2][0], p->lin_b[2][1] }, { p->lin_b[3][0], p->lin_b[3][1] },
                               { 0, 0 }, { 0, 0 } };
    for (int i = 0; i < NS; i++) {
        for (int j = 0; j < NS; j++)
            c->e2[i][j] = pq[0][i][j];
        for (int j = 0; j < 2; j++) {
            c->q2[i][j] = 0.5 * h * pq[1][i][j];
            double sum = 0.0;
            for (int m = 0; m < NA; m++)
                sum += pq[1][i][m] * bb[m][j];
            c->p2[i][j] = 0.5 * h * sum;
        }
    }
    for (int i = 0; i < NA; i++) {
        for (int j = 0; j < NS; j++)
            c->e1[i][j] = ph[0][i][j];
        for (int j = 0; j < 2; j++) {
            double sum = 0.0;
            for (int m = 0; m < NA; m++)
                sum += ph[1][i][m] * bb[m][j];
            c->p1[i][j] = h * sum;
            const double f1 = ph[1][i][j], f2 = ph[2][i][j], f3 = ph[3][i][j];
            c->f[0][i][j] = h * (f1 - 3.0 * f2 + 4.0 * f3);
            c->f[1][i][j] = h * (f2 - 2.0 * f3);
            c->f[2][i][j] = h * (-f2 + 4.0 * f3);
        }
    }
    /* A very stiff robot (tiny L) leaves entries that underflowed to
     * subnormals; flush them, as subnormal arithmetic is slow on every step. */
    double *all[] = { &c->e2[0][0], &c->q2[0][0], &c->p2[0][0], &c->e1[0][0], &c->p1[0][0], &c->f[0][0][0] };
    const size_t len[] = { 16, 8, 8, 24, 12, 36 };
    for (size_t k = 0; k < sizeof len / sizeof len[0]; k++)
        for (size_t i = 0; i < len[k]; i++)
            if (fabs(all[k][i]) < 1e-280)
                all[k][i] = 0.0;
    c->h_s = h;
}

void plant_ideal_init(plant_t *p, const robot_t *r)
{
    memset(p, 0, sizeof *p);
    p->robot = *r;
    const double m = r->mass_kg, d = r->com_offset_m, rad = r->wheel_radius_m;
    const double n = r->gear_ratio, eta = r->gear_efficiency;
    const double b = 0.5 * r->wheel_separation_m;
    p->b_m = b;
    /* docs/model.md §4 */
    p->j_w_kg_m2 = r->wheel_inertia_kg_m2 + eta * n * n * r->rotor_inertia_kg_m2;
    p->k_tau_nm_per_a = eta * n * r->torque_constant_nm_per_a;
    p->b_v_nm_s = eta * n * n * r->viscous_friction_nm_s_per_rad;
    p->k_e_v_s = n * r->back_emf_v_s_per_rad;
    /* docs/model.md §3.2 */
    const double i_a = r->yaw_inertia_kg_m2 + m * d * d;
    p->md_kg_m = m * d;
    p->m_eff_kg = m + 2.0 * p->j_w_kg_m2 / (rad * rad);
    p->i_eff_kg_m2 = i_a + 2.0 * b * b * p->j_w_kg_m2 / (rad * rad);
    p->alpha_kg_m2 = m * rad * rad / 4.0 + i_a * rad * rad / (4.0 * b * b) + p->j_w_kg_m2;
    p->beta_kg_m2 = m * rad * rad / 4.0 - i_a * rad * rad / (4.0 * b * b);
    p->kv_gyro = p->md_kg_m / p->m_eff_kg;
    p->kw_gyro = p->md_kg_m / p->i_eff_kg_m2;
    p->reduced = !(r->inductance_h > 0.0);
    p->h_max_s = PLANT_H_MAX_S;
    p->battery_v = r->battery_voltage_v;
    plant_build_linear(p);
}

int plant_substeps(const plant_t *p, double dt_s)
{
    double n = ceil(dt_s / p->h_max_s - 1e-9);
    return n < 1.0 ? 1 : (int)n;
}

/* ---------------------------------------------------------------- stepping */

static inline void gyro(const plant_t *p, const double s[NS], double g[2])
{
    /* docs/model.md §3.2, §4: + m d w^2 in v', - m d w v in w' */
    g[0] = p->kv_gyro * s[SW] * s[SW];
    g[1] = -p->kw_gyro * s[SW] * s[SV];
}

/* One ETDRK4 step of length h (Cox & Matthews 2002, eq. 26):
 *   a = e^(Ah/2) u + (h/2)phi1(Ah/2) N(u)            b = e^(Ah/2) u + (h/2)phi1(Ah/2) N(a)
 *   c = e^(Ah/2) a + (h/2)phi1(Ah/2) (2N(b) - N(u))
 *   u+ = e^(Ah) u + h[f1 N(u) + 2 f2 (N(a) + N(b)) + f3 N(c)]
 * with N = B E + g; the constant part B E collapses to h phi1 B E (exact).
 * out[0..3] = new s, out[4..5] = int v, int omega over the step. */
static void etd_step(const plant_t *p, const struct plant_etd *c, const double e[2],
                     const double u[NS], double out[NA])
{
    double pe2[NS], eu[NS], a[NS], bs[NS], cs[NS];
    double g0[2] = { 0, 0 }, ga[2] = { 0, 0 }, gb[2] = { 0, 0 }, gc[2] = { 0, 0 };
    const bool nl = p->gyro;
    for (int i = 0; i < NS; i++) {
        pe2[i] = c->p2[i][0] * e[0] + c->p2[i][1] * e[1];
        eu[i] = c->e2[i][0] * u[0] + c->e2[i][1] * u[1] + c->e2[i][2] * u[2] + c->e2[i][3] * u[3];
    }
    if (nl)
        gyro(p, u, g0);
    for (int i = 0; i < NS; i++)
        a[i] = eu[i] + pe2[i] + c->q2[i][0] * g0[0] + c->q2[i][1] * g0[1];
    if (nl)
        gyro(p, a, ga);
    for (int i = 0; i < NS; i++)
        bs[i] = eu[i] + pe2[i] + c->q2[i][0] * ga[0] + c->q2[i][1] * ga[1];
    if (nl)
        gyro(p, bs, gb);
    const double d0 = 2.0 * gb[0] - g0[0], d1 = 2.0 * gb[1] - g0[1];
    for (int i = 0; i < NS; i++)
        cs[i] = c->e2[i][0] * a[0] + c->e2[i][1] * a[1] + c->e2[i][2] * a[2] + c->e2[i][3] * a[3] +
                pe2[i] + c->q2[i][0] * d0 + c->q2[i][1] * d1;
    if (nl)
        gyro(p, cs, gc);
    const double s0 = ga[0] + gb[0], s1 = ga[1] + gb[1];
    for (int i = 0; i < NA; i++)
        out[i] = c->e1[i][0] * u[0] + c->e1[i][1] * u[1] + c->e1[i][2] * u[2] + c->e1[i][3] * u[3] +
                 c->p1[i][0] * e[0] + c->p1[i][1] * e[1] +
                 c->f[0][i][0] * g0[0] + c->f[0][i][1] * g0[1] +
                 2.0 * (c->f[1][i][0] * s0 + c->f[1][i][1] * s1) +
                 c->f[2][i][0] * gc[0] + c->f[2][i][1] * gc[1];
}

static const struct plant_etd *etd_get(plant_t *p, double h)
{
    for (int k = 0; k < 2; k++)
        if (p->etd[k].h_s == h)
            return &p->etd[k];
    struct plant_etd *c = &p->etd[p->etd_next];
    p->etd_next = 1 - p->etd_next;
    etd_compute(p, h, c);
    return c;
}

/* Pose along an arc of length ds turning by dth: A moves ds * sinc(dth/2)
 * along the mid-arc heading theta + dth/2 (exact for constant v/omega). */
void plant_arc_advance(plant_t *p, double ds, double dth)
{
    const double a = 0.5 * dth, a2 = a * a;
    double sinc;
    if (fabs(a) < 1e-3) /* Taylor: error < 1e-19 */
        sinc = 1.0 - a2 * (1.0 / 6.0) * (1.0 - a2 * (1.0 / 20.0));
    else
        sinc = sin(a) / a;
    const double hm = p->theta_rad + a;
    p->x_m += ds * sinc * cos(hm);
    p->y_m += ds * sinc * sin(hm);
    p->theta_rad += dth;
}

void plant_ideal_step(plant_t *p, double e_left_v, double e_right_v, double dt_s)
{
    if (!(dt_s > 0.0))
        return; /* contract: dt_s > 0; never integrate backwards */
    const double e[2] = { e_left_v, e_right_v };
    p->e_v[0] = e_left_v;
    p->e_v[1] = e_right_v;
    const int n = plant_substeps(p, dt_s);
    const double h = dt_s / (double)n;
    const struct plant_etd *c = etd_get(p, h);
    double u[NS] = { p->v_m_s, p->omega_rad_s, p->i_a[0], p->i_a[1] };
    const double rad = p->robot.wheel_radius_m;

    for (int k = 0; k < n; k++) {
        double out[NA];
        etd_step(p, c, e, u, out);
        memcpy(u, out, sizeof u);
        plant_arc_advance(p, out[4], out[5]);
        /* docs/model.md §2: phi_l' = (v - b w)/r, phi_r' = (v + b w)/r */
        if (!p->locked[0])
            p->phi_rad[0] += (out[4] - p->b_m * out[5]) / rad;
        if (!p->locked[1])
            p->phi_rad[1] += (out[4] + p->b_m * out[5]) / rad;
    }
    /* keep a locked wheel's speed exactly 0 (the dynamics preserve it up to rounding) */
    if (p->locked[0] && p->locked[1]) {
        u[SV] = u[SW] = 0.0;
    } else if (p->locked[0] || p->locked[1]) {
        const double sgn = p->locked[0] ? 1.0 : -1.0;
        const double wk = (u[SV] + sgn * p->b_m * u[SW]) / rad;
        u[SV] = 0.5 * rad * wk;
        u[SW] = sgn * 0.5 * rad * wk / p->b_m;
    }
    p->v_m_s = u[SV];
    p->omega_rad_s = u[SW];
    for (int k = 0; k < 2; k++) {
        if (p->open[k]) {
            p->i_a[k] = 0.0;
        } else if (p->reduced) {
            const double w = p->locked[k] ? 0.0
                                          : (p->v_m_s + (k == 1 ? 1.0 : -1.0) * p->b_m * p->omega_rad_s) / rad;
            p->i_a[k] = (e[k] - p->k_e_v_s * w) / p->robot.resistance_ohm; /* docs/model.md §4, L = 0 */
        } else {
            p->i_a[k] = u[SIL + k];
        }
    }
}

/* ---------------------------------------------------------------- access */

static void wheel_speeds(const plant_t *p, double w[2])
{
    w[0] = (p->v_m_s - p->b_m * p->omega_rad_s) / p->robot.wheel_radius_m;
    w[1] = (p->v_m_s + p->b_m * p->omega_rad_s) / p->robot.wheel_radius_m;
    for (int k = 0; k < 2; k++)
        if (p->locked[k])
            w[k] = 0.0;
}

void plant_ideal_get_state(const plant_t *p, plant_state_t *s)
{
    s->x_m = p->x_m;
    s->y_m = p->y_m;
    s->theta_rad = p->theta_rad;
    s->v_m_s = p->v_m_s;
    s->omega_rad_s = p->omega_rad_s;
    wheel_speeds(p, s->speed_rad_s);
    for (int k = 0; k < 2; k++) {
        s->angle_rad[k] = p->phi_rad[k];
        s->current_a[k] = p->i_a[k];
    }
}

void plant_ideal_set_state(plant_t *p, const plant_state_t *s)
{
    const double rad = p->robot.wheel_radius_m;
    p->x_m = s->x_m;
    p->y_m = s->y_m;
    p->theta_rad = s->theta_rad;
    p->v_m_s = 0.5 * rad * (s->speed_rad_s[0] + s->speed_rad_s[1]);
    p->omega_rad_s = rad * (s->speed_rad_s[1] - s->speed_rad_s[0]) / (2.0 * p->b_m);
    for (int k = 0; k < 2; k++) {
        p->phi_rad[k] = s->angle_rad[k];
        if (!p->reduced)
            p->i_a[k] = p->open[k] ? 0.0 : s->current_a[k];
    }
}

void plant_derivatives(const plant_t *p, double e_left_v, double e_right_v, plant_deriv_t *d)
{
    const double s[NS] = { p->v_m_s, p->omega_rad_s, p->i_a[0], p->i_a[1] };
    const double e[2] = { e_left_v, e_right_v };
    double g[2] = { 0.0, 0.0 }, ds[NS];
    if (p->gyro)
        gyro(p, s, g);
    for (int i = 0; i < NS; i++) {
        ds[i] = p->lin_b[i][0] * e[0] + p->lin_b[i][1] * e[1];
        for (int j = 0; j < NS; j++)
            ds[i] += p->lin_a[i][j] * s[j];
    }
    ds[SV] += g[0];
    ds[SW] += g[1];
    d->v_dot_m_s2 = ds[SV];
    d->omega_dot_rad_s2 = ds[SW];
    d->accel_rad_s2[0] = (ds[SV] - p->b_m * ds[SW]) / p->robot.wheel_radius_m;
    d->accel_rad_s2[1] = (ds[SV] + p->b_m * ds[SW]) / p->robot.wheel_radius_m;
    for (int k = 0; k < 2; k++) {
        if (p->locked[k])
            d->accel_rad_s2[k] = 0.0;
        d->current_dot_a_s[k] = ds[SIL + k];
    }
}

int64_t plant_ideal_encoder_count(const plant_t *p, int side)
{
    const double counts = p->phi_rad[side] * p->robot.gear_ratio *
                          (double)p->robot.counts_per_motor_rev / PLANT_TWO_PI;
    return (int64_t)floor(counts);
}

double plant_battery_voltage_v(const plant_t *p)
{
    return p->battery_v;
}

/* ---------------------------------------------------------------- faults */

void plant_ideal_set_wheel_locked(plant_t *p, int side, bool locked)
{
    if (locked == p->locked[side])
        return;
    if (locked) {
        double w[2];
        wheel_speeds(p, w);
        const int other = 1 - side;
        /* Impact: the impulse acts on coordinate `side` only, so the other row of
         * the generalized momentum M w is conserved: alpha w_o' = alpha w_o + beta w_s. */
        if (!p->locked[other])
            w[other] += p->beta_kg_m2 / p->alpha_kg_m2 * w[side];
        else
            w[other] = 0.0;
        w[side] = 0.0;
        const double rad = p->robot.wheel_radius_m;
        p->v_m_s = 0.5 * rad * (w[0] + w[1]);
        p->omega_rad_s = rad * (w[1] - w[0]) / (2.0 * p->b_m);
    }
    p->locked[side] = locked;
    plant_build_linear(p);
}

void plant_set_motor_open(plant_t *p, int side, bool open)
{
    if (open == p->open[side])
        return;
    p->open[side] = open;
    if (open)
        p->i_a[side] = 0.0;
    plant_build_linear(p);
}

void plant_set_battery_voltage(plant_t *p, double volts)
{
    p->battery_v = volts;
}

/* ---------------------------------------------------------------- model matrices */

void plant_mass_matrix(const plant_t *p, double m_out[2][2])
{
    m_out[0][0] = p->alpha_kg_m2;
    m_out[0][1] = p->beta_kg_m2;
    m_out[1][0] = p->beta_kg_m2;
    m_out[1][1] = p->alpha_kg_m2;
}

void plant_gyro_vector(const plant_t *p, const double w_rl[2], double m_out[2])
{
    const double rad = p->robot.wheel_radius_m, b = p->b_m;
    const double k = p->md_kg_m * rad * rad * rad / (4.0 * b * b) * (w_rl[0] - w_rl[1]);
    m_out[0] = k * w_rl[1];
    m_out[1] = -k * w_rl[0];
}

void plant_constraint_at(const plant_t *p, double theta_rad, double at[3][5])
{
    const double c = cos(theta_rad), s = sin(theta_rad), b = p->b_m, r = p->robot.wheel_radius_m;
    const double rows[3][5] = { { s, -c, 0.0, 0.0, 0.0 }, { c, s, b, -r, 0.0 }, { c, s, -b, 0.0, -r } };
    memcpy(at, rows, sizeof rows);
}

void plant_constraint_g(const plant_t *p, double theta_rad, double g[5][2])
{
    const double c = cos(theta_rad), s = sin(theta_rad), b = p->b_m, r = p->robot.wheel_radius_m;
    const double rows[5][2] = { { 0.5 * r * c, 0.5 * r * c }, { 0.5 * r * s, 0.5 * r * s },
                                { r / (2.0 * b), -r / (2.0 * b) }, { 1.0, 0.0 }, { 0.0, 1.0 } };
    memcpy(g, rows, sizeof rows);
}
