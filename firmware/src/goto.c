/*
 * goto.c - goal queue and polar posture regulation (see goto.h, docs/goto.md).
 */
#include "goto.h"

/* Gains of the law (docs/goto.md §Gains): k1 1/s caps V(rho) near the goal,
 * k2 1/s the bearing loop, k3 the weight of the goal heading. */
#define GOTO_K1 FX_Q16(3, 1)
#define GOTO_K2 FX_Q16(6, 1)
#define GOTO_K3 FX_Q16(3, 2)
/* The deceleration profiles use this share of the acceleration limits, so
 * the limiter's ramp can follow them with margin. */
#define GOTO_DECEL_NUM 3
#define GOTO_DECEL_SHIFT 2u /* 3/4 */

/* Corner turns below this are taken as this (no division by 0): 0.01 rad. */
#define GOTO_PHI_MIN FX_Q16(1, 100)

/* At rest for REACHED: |v| below this, |w| below k2 tol plus this (0.01). */
#define GOTO_REST_M_S FX_Q16(1, 100)

#define GOTO_HALF_PI_Q29 ((q29_t)(FX_PI_Q29 / 2 + 1))

/* atan(z), 0 <= z <= 1: Abramowitz & Stegun 4.4.49, |error| <= 1e-5 rad. */
static const q30_t atan_poly_q30[5] = {
    FX_Q30(208351, 10000000), FX_Q30(-851330, 10000000), FX_Q30(1801410, 10000000),
    FX_Q30(-3302995, 10000000), FX_Q30(9998660, 10000000),
};

q29_t goto_atan2_q29(int32_t y, int32_t x)
{
    uint32_t ax = fx_abs_u32(x), ay = fx_abs_u32(y);
    if (ax == 0u && ay == 0u)
        return 0;
    bool swap = ay > ax;
    uint32_t num = swap ? ax : ay, den = swap ? ay : ax;
    /* the shared rounded divide (int32 operands: 2^31 halved, 1 bit of 31 lost) */
    int32_t z = fx_div_q((int32_t)(num >> (den >> 31)), (int32_t)(den >> (den >> 31)), 30u);
    int32_t z2 = fx_mul_q(z, z, 30u);
    int32_t p = atan_poly_q30[0];
    for (unsigned i = 1; i < 5u; i++)
        p = fx_mul_q(p, z2, 30u) + atan_poly_q30[i];
    q29_t a = fx_mul_q(z, p, 31u); /* Q30 x Q30 >> 31: Q29 */
    if (swap)
        a = GOTO_HALF_PI_Q29 - a;
    if (x < 0)
        a = FX_PI_Q29 - a;
    return y < 0 ? -a : a;
}

/* min(k e, sqrt(2 a' e)) for e >= 0 (a' = 3/4 a; a = 0: no cap), Q15.16. */
static q16_t profile(q16_t e, q16_t k, q16_t a)
{
    int64_t out = ((int64_t)k * e) >> 16;
    if (a > 0) {
        uint64_t a_dec = ((uint64_t)a * GOTO_DECEL_NUM) >> GOTO_DECEL_SHIFT;
        int64_t s = fx_sqrt_u64(2u * a_dec * (uint64_t)e); /* Q32 -> Q16 */
        if (s < out)
            out = s;
    }
    return fx_sat32(out);
}

static q16_t sgn_profile(q16_t e, q16_t k, q16_t a)
{
    return e < 0 ? -profile(-e, k, a) : profile(e, k, a);
}

static q16_t mm_q16(int32_t mm)
{
    return fx_q16_from_scaled(mm, 1000);
}

static goto_goal_t *slot(goto_t *g, uint32_t i)
{
    return &g->q[(g->head + i) % GOTO_QUEUE_LEN];
}

static void start_goal(goto_t *g)
{
    g->choose = 1;
    g->reverse = 0; /* the direction is the new goal's own (goto_step chooses it) */
    g->captured = 0;
    g->changed = 1;
}

void goto_init(goto_t *g)
{
    *g = (goto_t){ 0 };
}

void goto_cfg_set(goto_cfg_t *cfg, int32_t pos_tol_um, int32_t heading_tol_urad, int32_t blend_um)
{
    /* the parameter table's ranges are >= 0 */
    cfg->pos_tol_m = fx_q16_from_scaled(pos_tol_um, 1000000);
    cfg->heading_tol_rad = fx_div_q(heading_tol_urad, 1000000, 29u);
    cfg->blend_m = fx_q16_from_scaled(blend_um, 1000000);
}

/* Same id, target and flags (APPEND aside). */
static bool same_goal(const goto_goal_t *e, const goto_goal_t *goal)
{
    return e->id == goal->id && e->x_mm == goal->x_mm && e->y_mm == goal->y_mm &&
           e->theta_100urad == goal->theta_100urad &&
           ((e->flags ^ goal->flags) & ~GOTO_FLAG_APPEND) == 0u;
}

goto_cmd_result_t goto_command(goto_t *g, const goto_goal_t *goal)
{
    if (goal->id == 0u || (goal->flags & ~GOTO_FLAGS_KNOWN) != 0u ||
        (uint32_t)(goal->theta_100urad + GOTO_THETA_MAX_100URAD) > 2u * GOTO_THETA_MAX_100URAD)
        return GOTO_CMD_REJECTED;
    /* a repeat: a goal in the queue, or the newest one accepted, even reached
     * or aborted (a host still repeating it after an abort must not restart it) */
    if (g->status != GOTO_STATUS_NONE && same_goal(&g->q[g->newest], goal))
        return GOTO_CMD_REPEAT;
    for (uint32_t i = 0; i < g->count; i++)
        if (same_goal(slot(g, i), goal))
            return GOTO_CMD_REPEAT;
    if ((goal->flags & GOTO_FLAG_APPEND) && g->count) {
        if (g->count >= GOTO_QUEUE_LEN) {
            g->reason = GOTO_REASON_QUEUE_FULL;
            g->changed = 1;
            return GOTO_CMD_REJECTED;
        }
        g->newest = (uint8_t)((g->head + g->count++) % GOTO_QUEUE_LEN);
        g->q[g->newest] = *goal;
        g->reason = GOTO_REASON_NONE; /* a QUEUE_FULL of an earlier APPEND is over (defect 19) */
        g->changed = 1;
        /* the active goal is no longer the last: its corner speed again; a
         * direction still to be chosen (choose 1, a goal of this step) stays so */
        if (g->count == 2u && g->choose != 1u)
            g->choose = 2;
    } else {
        g->head = g->newest = 0;
        g->q[0] = *goal;
        g->count = 1;
        g->held = 0;
        g->status = GOTO_STATUS_ACTIVE;
        g->reason = GOTO_REASON_NONE;
        start_goal(g);
    }
    return GOTO_CMD_ACCEPTED;
}

bool goto_abort(goto_t *g, goto_reason_t reason)
{
    g->held = 0; /* a held goal is let go (nothing to report: it was REACHED) */
    if (!g->count)
        return false;
    g->count = 0;
    g->status = GOTO_STATUS_ABORTED;
    g->reason = (uint8_t)reason;
    g->changed = 1;
    return true;
}

bool goto_engaged(const goto_t *g)
{
    return g->count != 0u || g->held != 0u;
}

bool goto_holding(const goto_t *g)
{
    return g->held != 0u;
}

static q29_t wrap(int64_t a)
{
    return fx_wrap_pi_q29(a);
}

static q29_t abs_q29(q29_t a)
{
    return a < 0 ? -a : a;
}

/* sqrt(v^2 + 2 a' e), Q15.16: down to v where the goal is switched (e = rho -
 * blend <= 0, v); a = 0: no limit, INT32_MAX. */
static q16_t corner_profile(q16_t v, q16_t e, q16_t a)
{
    if (a <= 0)
        return INT32_MAX;
    if (e < 0)
        e = 0;
    uint64_t a_dec = ((uint64_t)a * GOTO_DECEL_NUM) >> GOTO_DECEL_SHIFT;
    return fx_sat32(fx_sqrt_u64((uint64_t)((int64_t)v * v) + 2u * a_dec * (uint64_t)e));
}

/* The speed at which an intermediate goal is passed (docs/goto.md §Paths): the
 * turn phi there (from the line of sight to the next leg) done within
 * +-blend of it: a bang-bang turn at alpha' takes 2 sqrt(phi / alpha'), at
 * most w_max, so v <= blend sqrt(alpha' / phi) and v <= 2 blend w_max / phi;
 * and no faster than the next leg can stop from, if it ends the path. */
static q16_t corner_speed(const goto_cfg_t *cfg, const diffdrive_cfg_t *dd, const goto_goal_t *a,
                          const goto_goal_t *b, q29_t los)
{
    int32_t dx = (int32_t)b->x_mm - a->x_mm, dy = (int32_t)b->y_mm - a->y_mm;
    q16_t len = mm_q16((int32_t)fx_sqrt_u64((uint64_t)((int64_t)dx * dx + (int64_t)dy * dy)));
    q16_t phi = (q16_t)fx_rshift_round64(abs_q29(wrap((int64_t)goto_atan2_q29(dy, dx) - los)), 13u);
    if (phi < GOTO_PHI_MIN)
        phi = GOTO_PHI_MIN;
    q16_t v = fx_div_q16(2 * fx_mul_q16(cfg->blend_m, dd->max_w_rad_s), phi);
    if (dd->max_alpha_rad_s2 > 0) {
        q16_t ratio = fx_div_q16((q16_t)(((int64_t)dd->max_alpha_rad_s2 * GOTO_DECEL_NUM) >>
                                         GOTO_DECEL_SHIFT), phi);
        q16_t vb = fx_mul_q16(cfg->blend_m, (q16_t)fx_sqrt_u64((uint64_t)ratio << 16));
        if (vb < v)
            v = vb;
    }
    q16_t stop = profile(len, GOTO_K1, dd->max_accel_m_s2);
    return stop < v ? stop : v;
}

/* The angle turned by pi, wrapped. */
static q29_t flip(q29_t a)
{
    return wrap((int64_t)a + FX_PI_Q29);
}

/* w within +-w_max. */
static q16_t clamp_w(q16_t w, const diffdrive_cfg_t *dd)
{
    return w > dd->max_w_rad_s ? dd->max_w_rad_s : w < -dd->max_w_rad_s ? -dd->max_w_rad_s : w;
}

/* |v| and |w| of t within the REACHED rest thresholds. */
static bool at_rest(diffdrive_twist_t t, q16_t rest_w)
{
    return t.w_rad_s <= rest_w && t.w_rad_s >= -rest_w && t.v_m_s <= GOTO_REST_M_S &&
           t.v_m_s >= -GOTO_REST_M_S;
}

diffdrive_twist_t goto_step(goto_t *g, const goto_cfg_t *cfg, const diffdrive_cfg_t *dd,
                            odom_pose_t pose, diffdrive_twist_t prev, diffdrive_twist_t meas)
{
    diffdrive_twist_t out = { 0, 0 };
    const goto_goal_t *goal;
    q16_t rho;
    q29_t los, theta_g;
    bool last;
    for (;;) {
        if (!g->count && !g->held)
            return out;
        goal = slot(g, 0);
        last = g->count <= 1u;
        int64_t dx = (int64_t)mm_q16(goal->x_mm) - pose.x_m;
        int64_t dy = (int64_t)mm_q16(goal->y_mm) - pose.y_m;
        /* |dx|, |dy| < 2^31 + 2^21: the squares' sum < 2^63 */
        rho = fx_sat32(fx_sqrt_u64((uint64_t)(dx * dx + dy * dy)));
        los = goto_atan2_q29(fx_sat32(dy), fx_sat32(dx));
        theta_g = fx_div_q(goal->theta_100urad, 10000, 29u);
        g->rho_m = rho;
        g->heading_err_rad = wrap((int64_t)theta_g - pose.theta_rad);
        if (g->held) {
            /* the reached goal is held with the motors stopped (goto_holding), and
             * re-engaged only once the pose is beyond a tolerance (defect 21) */
            if (rho <= cfg->pos_tol_m && ((goal->flags & GOTO_FLAG_ANY_HEADING) ||
                                          abs_q29(g->heading_err_rad) <= cfg->heading_tol_rad))
                return out;
            g->held = 0;
            g->count = 1;
            g->status = GOTO_STATUS_ACTIVE;
            g->changed = 1;
            start_goal(g);
        }
        q16_t reach = cfg->pos_tol_m;
        if (!last && cfg->blend_m > reach)
            reach = cfg->blend_m;
        if (last || rho > reach)
            break;
        /* an intermediate goal passed: on to the next, without stopping */
        g->head = (uint8_t)((g->head + 1u) % GOTO_QUEUE_LEN);
        g->count--;
        start_goal(g);
    }
    bool any = !last || (goal->flags & GOTO_FLAG_ANY_HEADING);
    if (rho <= cfg->pos_tol_m)
        g->captured = 1;
    else if (rho > 2 * cfg->pos_tol_m)
        g->captured = 0;
    if (g->captured) {
        /* at the goal position the bearing is undefined (the polar map is
         * singular): turn in place to the goal heading */
        q29_t e = g->heading_err_rad;
        /* reached only at rest: a turn still running when the heading passes
         * through the tolerance would carry it on (the limiter's ramp) */
        q16_t rest_w = fx_mul_q16(GOTO_K2, (q16_t)(cfg->heading_tol_rad >> 13)) + GOTO_REST_M_S;
        if ((any || abs_q29(e) <= cfg->heading_tol_rad) && at_rest(prev, rest_w) && at_rest(meas, rest_w)) {
            g->count = 0;
            g->held = 1;
            g->status = GOTO_STATUS_REACHED; /* once, at rest: the pose reported is where it stays */
            g->changed = 1;
            return out;
        }
        /* any heading: no target heading to turn to, only the turn under way to
         * stop (defect 11: at low angular accelerations it had turned to theta) */
        if (!any)
            out.w_rad_s = clamp_w(sgn_profile((q16_t)fx_rshift_round64(e, 13u), GOTO_K2,
                                              dd->max_alpha_rad_s2), dd);
        return out;
    }
    q29_t gam = wrap((int64_t)los - pose.theta_rad);
    q29_t del = wrap((int64_t)los - theta_g);
    if (g->choose) {
        /* once per goal: forward or reverse, and its corner speed */
        if (g->choose == 1u && (goal->flags & GOTO_FLAG_REVERSE_OK)) {
            int64_t fwd = abs_q29(gam), rev = abs_q29(flip(gam));
            if (!any) {
                fwd += abs_q29(del);
                rev += abs_q29(flip(del));
            }
            g->reverse = rev < fwd;
        } else if (g->choose == 1u) {
            g->reverse = 0;
        }
        g->choose = 0;
        g->corner_m_s = last ? 0 : corner_speed(cfg, dd, goal, slot(g, 1), los);
    }
    if (g->reverse) { /* the law for the robot turned by pi, then v negated */
        gam = flip(gam);
        del = flip(del);
    }
    q30_t s, c;
    fx_sincos_bam(fx_q29_to_bam(gam), &s, &c);
    (void)s;
    if (c < 0)
        c = 0; /* never against the chosen direction: turn first (V still falls) */
    /* the last goal: min(k1 rho, sqrt(2 a' rho)); one passed: down to its corner speed */
    q16_t vp = last ? profile(rho, GOTO_K1, dd->max_accel_m_s2)
                    : corner_profile(g->corner_m_s, fx_sub_sat(rho, cfg->blend_m), dd->max_accel_m_s2);
    if (vp > dd->max_v_m_s)
        vp = dd->max_v_m_s;
    q16_t k1_eff = fx_div_q16(vp, rho); /* rho > pos_tol >= 0 here */
    int64_t v = fx_mul_q(vp, c, 30u);
    q16_t gam16 = (q16_t)fx_rshift_round64(gam, 13u);
    int64_t sum = gam16;
    if (!any)
        sum += fx_mul_q16(GOTO_K3, (q16_t)fx_rshift_round64(del, 13u));
    /* (v / rho) sinc(gamma) (gamma + k3 delta): the textbook
     * k1 sin(g) cos(g) / g (g + k3 d), with no division by gamma */
    q16_t t = fx_mul_q(k1_eff, fx_mul_q(c, fx_sinc_q29(gam), 30u), 30u);
    int64_t w = (int64_t)sgn_profile(gam16, GOTO_K2, dd->max_alpha_rad_s2) +
                fx_rshift_round64((int64_t)t * sum, 16u);
    /* into the speed limits by one common factor: the path's curvature stays */
    q16_t w32 = fx_sat32(w), v32 = fx_sat32(v);
    /* |w| unsigned: -INT32_MIN would overflow (defect 18); 2^31 saturates to INT32_MAX */
    uint32_t aw_u = fx_abs_u32(w32);
    q16_t aw = aw_u > (uint32_t)INT32_MAX ? INT32_MAX : (q16_t)aw_u;
    if (aw > dd->max_w_rad_s) {
        v32 = fx_mul_q16(v32, fx_div_q16(dd->max_w_rad_s, aw)); /* factor < 1: no 64-bit divide */
        w32 = clamp_w(w32, dd);
    }
    out.v_m_s = g->reverse ? -v32 : v32;
    out.w_rad_s = w32;
    return out;
}

bool goto_take_report(goto_t *g, uint32_t now_us, goto_report_t *r)
{
    if (!g->changed &&
        !(g->status == GOTO_STATUS_ACTIVE && now_us - g->last_report_us >= GOTO_REPORT_PERIOD_US))
        return false;
    g->changed = 0;
    g->last_report_us = now_us;
    r->goal_id = g->q[g->head].id; /* 0 before the first goal (goto_init) */
    r->status = g->status;
    r->reason = g->reason;
    r->queued = g->count ? (uint8_t)(g->count - 1u) : 0u;
    r->distance_mm = (uint32_t)fx_q16_to_scaled(g->rho_m, 1000);
    r->heading_error_100urad = fx_q16_to_scaled((q16_t)(g->heading_err_rad >> 13), 10000);
    return true;
}
