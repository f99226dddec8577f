/*
 * test_odom.c - fixed-point arc odometry against analytic paths (straight,
 * spin, circle) and against the same algorithm written here in double
 * precision on the same counts (1 km of mixed random driving).
 */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>

#include <cmocka.h>

#include "odom.h"

#include "ddrive_params.h"

#define RATIO_1 PARAM_WHEEL_DIAMETER_RATIO_DEFAULT_RAW /* E_d = 1 */

#define Q16 65536.0
#define Q29 536870912.0
#define R_UM 50000
#define SEP_UM 200000
#define CPR 1920

static double xm(const odom_t *o)
{
    return (double)o->x_q40 / 1099511627776.0;
}
static double ym(const odom_t *o)
{
    return (double)o->y_q40 / 1099511627776.0;
}
static double wrap(double a) /* to (-pi, pi] */
{
    a = fmod(a, 2 * M_PI);
    if (a > M_PI)
        a -= 2 * M_PI;
    if (a <= -M_PI)
        a += 2 * M_PI;
    return a;
}
/* heading of the fixed-point odometry, rad in [0, 2pi), from its 64-bit angle */
static double heading(const odom_t *o)
{
    return (double)o->heading_bam64 * (2 * M_PI / 18446744073709551616.0);
}
static double ang_err(double a, double b)
{
    return fabs(wrap(a - b));
}

/* The same algorithm in double precision: heading from the cumulative counts
 * of each side, arc with the midpoint heading; radii r_l = 2 r / (E_d + 1),
 * r_r = 2 r / (1/E_d + 1) (docs/imperfections.md §10). */
typedef struct {
    double rl, rr, b, cpr, theta0, x, y;
    int64_t nl, nr; /* cumulative counts */
} ref_odom_t;
static ref_odom_t ref_make(double r, double b, double cpr, double e_d)
{
    ref_odom_t f = {2 * r / (e_d + 1), 2 * r / (1 / e_d + 1), b, cpr, 0, 0, 0, 0, 0};
    return f;
}
static double ref_theta(const ref_odom_t *f)
{
    double c = 2 * M_PI / f->cpr / (2 * f->b); /* rad of heading per m of rim-count */
    return f->theta0 + c * (f->rr * (double)f->nr - f->rl * (double)f->nl);
}
static void ref_update(ref_odom_t *f, int32_t dl, int32_t dr)
{
    double ds = M_PI / f->cpr * (f->rr * dr + f->rl * dl);
    double th0 = ref_theta(f);
    f->nl += dl;
    f->nr += dr;
    double th1 = ref_theta(f);
    double th_mid = (th0 + th1) / 2.0;
    double h = (th1 - th0) / 2.0;
    double sinc = (h == 0.0) ? 1.0 : sin(h) / h;
    f->x += ds * cos(th_mid) * sinc;
    f->y += ds * sin(th_mid) * sinc;
}

typedef struct {
    odom_cfg_t cfg;
    odom_t o;
} fix_t;

static int setup(void **state)
{
    static fix_t f;
    assert_true(odom_cfg_init(&f.cfg, R_UM, SEP_UM, CPR, RATIO_1));
    odom_init(&f.o);
    *state = &f;
    return 0;
}

static void test_odom_cfg_init_out_of_range_rejected(void **state)
{
    (void)state;
    odom_cfg_t c;
    assert_false(odom_cfg_init(&c, 4999, SEP_UM, CPR, RATIO_1));
    assert_false(odom_cfg_init(&c, 500001, SEP_UM, CPR, RATIO_1));
    assert_false(odom_cfg_init(&c, R_UM, 19999, CPR, RATIO_1));
    assert_false(odom_cfg_init(&c, R_UM, 2000001, CPR, RATIO_1));
    assert_false(odom_cfg_init(&c, R_UM, SEP_UM, 15, RATIO_1));
    assert_false(odom_cfg_init(&c, R_UM, SEP_UM, 1000001, RATIO_1));
    assert_true(odom_cfg_init(&c, 5000, 2000000, 1000000, RATIO_1));
    assert_true(odom_cfg_init(&c, 500000, 20000, 16, RATIO_1));
    /* the derived constants against double */
    assert_true(odom_cfg_init(&c, R_UM, SEP_UM, CPR, RATIO_1));
    for (int s = 0; s < 2; s++) {
        assert_true(fabs(c.ds_per_count_q44[s] / 17592186044416.0 - 0.05 * M_PI / 1920) < 3e-14); /* 0.5 LSB */
        assert_true(fabs(c.half_rad_per_count_q36[s] / 68719476736.0 - M_PI * 0.05 / (1920 * 0.2)) < 1e-10);
    }
    /* wheel_diameter_ratio: the DBC's range (generated header), not retyped */
    assert_true(odom_cfg_init(&c, R_UM, SEP_UM, CPR, PARAM_WHEEL_DIAMETER_RATIO_MIN_RAW));
    assert_true(odom_cfg_init(&c, R_UM, SEP_UM, CPR, PARAM_WHEEL_DIAMETER_RATIO_MAX_RAW));
    assert_false(odom_cfg_init(&c, R_UM, SEP_UM, CPR, PARAM_WHEEL_DIAMETER_RATIO_MIN_RAW - 1));
    assert_false(odom_cfg_init(&c, R_UM, SEP_UM, CPR, PARAM_WHEEL_DIAMETER_RATIO_MAX_RAW + 1));
    /* E_d = 1.003: the per-side constants r_k pi / cpr */
    assert_true(odom_cfg_init(&c, R_UM, SEP_UM, CPR, 1003000));
    const double rk[2] = {0.1 / 2.003, 0.1 / (1 / 1.003 + 1)};
    for (int s = 0; s < 2; s++) {
        assert_true(fabs(c.ds_per_count_q44[s] / 17592186044416.0 - rk[s] * M_PI / 1920) < 2e-13);
        assert_true(fabs(c.half_turn_per_count_q64[s] / 18446744073709551616.0 - rk[s] / (2 * 1920 * 0.2)) <
                    1e-18);
    }
}

/* 20000 counts on both wheels (3 at a time): x = n 2 pi r / cpr, y = 0,
 * theta = 0; within 1e-8 m (the per-count constant is rounded to 2.8e-14 m). */
static void test_odom_update_straight_line_exact(void **state)
{
    fix_t *f = *state;
    int n = 0;
    while (n < 20000) {
        odom_update(&f->o, &f->cfg, 3, 3);
        n += 3;
    }
    double want = n * 2 * M_PI * 0.05 / CPR;
    assert_true(fabs(xm(&f->o) - want) < 1e-8);
    assert_true(fabs(ym(&f->o)) < 1e-12);
    odom_pose_t p = odom_get_pose(&f->o);
    assert_int_equal(p.theta_rad, 0);
    assert_true(fabs(p.x_m / Q16 - want) <= 0.5 / Q16 + 1e-9);
    /* and backwards to the start */
    for (int k = 0; k < n / 3; k++)
        odom_update(&f->o, &f->cfg, -3, -3);
    assert_true(fabs(xm(&f->o)) < 1e-8);
}

/* Spin in place: A does not move; heading = r (n_r - n_l) 2 pi / cpr / 2b;
 * 7680 counts of difference is one full turn exactly, back to theta = 0. */
static void test_odom_update_pure_spin_heading_exact_no_drift(void **state)
{
    fix_t *f = *state;
    for (int k = 0; k < 1000; k++)
        odom_update(&f->o, &f->cfg, -1, 1);
    double want = 0.05 * 2000 * 2 * M_PI / CPR / 0.2; /* 1.636 rad */
    odom_pose_t p = odom_get_pose(&f->o);
    assert_true(fabs(p.theta_rad / Q29 - want) < 2e-9);
    assert_true(xm(&f->o) == 0.0 && ym(&f->o) == 0.0);
    /* 100 full turns more (768000 counts of D): heading error does not grow */
    for (int k = 0; k < 100 * 3840 / 8; k++)
        odom_update(&f->o, &f->cfg, -8, 8);
    p = odom_get_pose(&f->o);
    assert_true(fabs(p.theta_rad / Q29 - want) < 2e-9);
    /* 64-bit binary heading: 3.4e-19 rad per count of D at most */
    assert_true(ang_err(heading(&f->o), want) < 1e-12);
}

/* Circle of radius R = b (n_r + n_l) / (n_r - n_l): 3 and 2 counts per update
 * give R = 0.1 * 5 / 1 = 0.5 m. On the way x = R sin(theta), y = R (1 - cos
 * theta); after a full turn the robot is back at the start. */
static void test_odom_update_circle_known_radius_matches_analytic(void **state)
{
    fix_t *f = *state;
    const double R = 0.5;
    double worst = 0.0;
    for (int k = 1; k <= 7680; k++) { /* D = k; one turn at D = 7680 */
        odom_update(&f->o, &f->cfg, 2, 3);
        double th = 2 * M_PI * k / 7680.0;
        worst = fmax(worst, hypot(xm(&f->o) - R * sin(th), ym(&f->o) - R * (1 - cos(th))));
    }
    printf("      circle R = 0.5 m: worst position error %.3g m over one lap\n", worst);
    assert_true(worst < 1e-8);
    assert_true(hypot(xm(&f->o), ym(&f->o)) < 1e-8);
    assert_true(ang_err(heading(&f->o), 0.0) < 1e-12);
    /* one whole lap in a single update (an arc of dtheta = 2 pi: chord 0) */
    odom_update(&f->o, &f->cfg, 2 * 7680, 3 * 7680);
    assert_true(hypot(xm(&f->o), ym(&f->o)) < 1e-7);
}

/* SET_POSE: pose in force, then a straight move goes along theta0. */
static void test_odom_reset_pose_then_moves_along_heading(void **state)
{
    fix_t *f = *state;
    odom_update(&f->o, &f->cfg, 100, 300);
    odom_reset(&f->o, (q16_t)lround(1.25 * Q16), (q16_t)lround(-3.5 * Q16),
               (q29_t)lround(2.5 * Q29));
    odom_pose_t p = odom_get_pose(&f->o);
    assert_int_equal(p.x_m, (q16_t)lround(1.25 * Q16));
    assert_int_equal(p.y_m, (q16_t)lround(-3.5 * Q16));
    if (fabs(p.theta_rad / Q29 - 2.5) >= 3e-9)
        fail_msg("theta %.12f", p.theta_rad / Q29);
    for (int k = 0; k < 1000; k++)
        odom_update(&f->o, &f->cfg, 2, 2);
    double dist = 2000 * 2 * M_PI * 0.05 / CPR;
    assert_true(fabs(xm(&f->o) - (1.25 + dist * cos(2.5))) < 1e-8);
    assert_true(fabs(ym(&f->o) - (-3.5 + dist * sin(2.5))) < 1e-8);
    /* theta beyond pi is wrapped: 4 rad -> 4 - 2 pi */
    odom_reset(&f->o, 0, 0, (q29_t)lround(-3.9 * Q29));
    p = odom_get_pose(&f->o);
    assert_true(fabs(p.theta_rad / Q29 - (2 * M_PI - 3.9)) < 3e-9);
    odom_init(&f->o);
    p = odom_get_pose(&f->o);
    assert_true(p.x_m == 0 && p.y_m == 0 && p.theta_rad == 0);
}

/* The 16-bit counter registers wrap: with (int16_t)(now - prev) deltas the
 * odometry sees every count. 200000 counts (3 wraps) each way at 9 counts/ms. */
static void test_odom_update_counter_wrap_no_count_lost(void **state)
{
    fix_t *f = *state;
    uint16_t regl = 65000, regr = 65000;
    int64_t nl = 0, nr = 0;
    ref_odom_t ref = ref_make(0.05, 0.1, CPR, 1.0);
    for (int k = 0; k < 22222; k++) {
        int32_t sl = 9, sr = (k % 2) ? 9 : 8; /* a gentle arc */
        uint16_t nowl = (uint16_t)(regl + sl), nowr = (uint16_t)(regr + sr);
        int16_t dl = (int16_t)(uint16_t)(nowl - regl), dr = (int16_t)(uint16_t)(nowr - regr);
        regl = nowl;
        regr = nowr;
        nl += dl;
        nr += dr;
        odom_update(&f->o, &f->cfg, dl, dr);
        ref_update(&ref, dl, dr);
    }
    assert_true(nl == 199998);
    assert_true(hypot(xm(&f->o) - ref.x, ym(&f->o) - ref.y) < 1e-8);
    assert_true(ang_err(heading(&f->o), ref_theta(&ref)) < 1e-12);
}

/* docs/targets.md figure 8: 1 km of mixed random driving (segments of random v, w and duration,
 * wheel angles exact in double, floor-quantized 16-bit registers, int16 deltas
 * every 1 ms) against the double-precision algorithm on the same counts:
 * <= 1 mm. The measured figure is printed. */
static void drive_1km(fix_t *f, int32_t ratio_ppm)
{
    assert_true(odom_cfg_init(&f->cfg, R_UM, SEP_UM, CPR, ratio_ppm));
    uint64_t rs = 0x243F6A8885A308D3u;
#define URAND() ((double)((rs = rs * 6364136223846793005u + 1442695040888963407u) >> 11) / 9007199254740992.0)
    ref_odom_t ref = ref_make(0.05, 0.1, CPR, ratio_ppm * 1e-6);
    double phl = 0.0, phr = 0.0, travelled = 0.0, worst = 0.0, worst_th = 0.0;
    int64_t cl = 0, cr = 0;
    uint16_t regl = 0, regr = 0;
    long steps = 0;
    while (travelled < 1000.0) {
        double v = (URAND() * 2 - 1) * 1.5, w = (URAND() * 2 - 1) * 6.0;
        if (URAND() < 0.15)
            w = 0.0; /* some straight runs */
        if (URAND() < 0.1)
            v = 0.0; /* some spins */
        int n = 200 + (int)(URAND() * 2800);
        double wl = (v - 0.1 * w) / ref.rl, wr = (v + 0.1 * w) / ref.rr;
        for (int k = 0; k < n && travelled < 1000.0; k++) {
            phl += wl * 0.001;
            phr += wr * 0.001;
            int64_t nl = (int64_t)floor(phl * CPR / (2 * M_PI));
            int64_t nr = (int64_t)floor(phr * CPR / (2 * M_PI));
            uint16_t nowl = (uint16_t)(uint64_t)nl, nowr = (uint16_t)(uint64_t)nr;
            int16_t dl = (int16_t)(uint16_t)(nowl - regl), dr = (int16_t)(uint16_t)(nowr - regr);
            regl = nowl;
            regr = nowr;
            cl += dl;
            cr += dr;
            odom_update(&f->o, &f->cfg, dl, dr);
            ref_update(&ref, dl, dr);
            travelled += fabs(v) * 0.001;
            steps++;
            if ((steps & 1023) == 0) {
                worst = fmax(worst, hypot(xm(&f->o) - ref.x, ym(&f->o) - ref.y));
                worst_th = fmax(worst_th, ang_err(heading(&f->o), ref_theta(&ref)));
            }
        }
    }
    double final_err = hypot(xm(&f->o) - ref.x, ym(&f->o) - ref.y);
    worst = fmax(worst, final_err);
    assert_true(cl == (int64_t)floor(phl * CPR / (2 * M_PI)));
    printf("      1 km mixed driving, E_d %.6f (%ld steps, end at %.1f, %.1f m, |N_r - N_l| = %lld): "
           "position error %.3g m (worst on the way %.3g m), heading error %.3g rad\n",
           ratio_ppm * 1e-6, steps, ref.x, ref.y, (long long)llabs(ref.nr - ref.nl), final_err, worst,
           worst_th);
    assert_true(worst <= 1e-3);
    assert_true(worst_th <= 1e-9);
    /* the Q15.16 pose output rounds the accumulators */
    odom_pose_t p = odom_get_pose(&f->o);
    assert_true(fabs(p.x_m / Q16 - ref.x) <= 1e-3);
    assert_true(fabs(p.y_m / Q16 - ref.y) <= 1e-3);
    assert_true(ang_err(p.theta_rad / Q29, ref_theta(&ref)) <= 3e-9);
    assert_true(p.theta_rad > -(q29_t)FX_PI_Q29 && p.theta_rad <= FX_PI_Q29);
}

static void test_odom_update_1km_mixed_driving_within_1mm_of_double(void **state)
{
    drive_1km(*state, RATIO_1);
}

/* The same with unequal radii: E_d 1.003 (the realistic robot's), and the
 * parameter range's ends. */
static void test_odom_update_1km_unequal_radii_within_1mm_of_double(void **state)
{
    fix_t *f = *state;
    const int32_t ppm[] = {1003000, PARAM_WHEEL_DIAMETER_RATIO_MIN_RAW, PARAM_WHEEL_DIAMETER_RATIO_MAX_RAW};
    for (int i = 0; i < 3; i++) {
        odom_init(&f->o);
        drive_1km(f, ppm[i]);
    }
}

/* Straight open-loop driving with equal counts on unequal wheels: the arc of
 * curvature kappa = (r_r - r_l) / (b (r_r + r_l)) (docs/imperfections.md eq.
 * 1.1), x = sin(theta) / kappa, y = (1 - cos theta) / kappa, theta = kappa s. */
static void test_odom_update_equal_counts_unequal_radii_curvature(void **state)
{
    fix_t *f = *state;
    assert_true(odom_cfg_init(&f->cfg, R_UM, SEP_UM, CPR, 1003000));
    const double rl = 0.1 / 2.003, rr = 0.1 / (1 / 1.003 + 1);
    const double kappa = (rr - rl) / (0.1 * (rr + rl)); /* 0.01498 1/m */
    double worst = 0.0;
    for (int k = 1; k <= 100000; k++) { /* 5 counts a step: 81.8 m */
        odom_update(&f->o, &f->cfg, 5, 5);
        if (k % 1000 == 0) {
            double s = k * 5 * M_PI * (rr + rl) / CPR, th = kappa * s;
            worst = fmax(worst, hypot(xm(&f->o) - sin(th) / kappa, ym(&f->o) - (1 - cos(th)) / kappa));
            assert_true(ang_err(heading(&f->o), th) < 1e-12);
        }
    }
    printf("      equal counts, E_d 1.003: curvature %.6f 1/m, worst position error %.3g m over 82 m\n",
           kappa, worst);
    assert_true(worst < 1e-6);
    /* the heading turns left (the right wheel is the larger) */
    odom_pose_t p = odom_get_pose(&f->o);
    assert_true(p.theta_rad > 0);
    /* pure spin on unequal wheels: A moves by pi (r_r - r_l) n / cpr per step */
    odom_init(&f->o);
    for (int k = 0; k < 1000; k++)
        odom_update(&f->o, &f->cfg, -2, 2);
    double th = 2 * M_PI * 2000 * (rr + rl) / CPR / 0.2, ds = M_PI * 2000 * (rr - rl) / CPR;
    assert_true(ang_err(heading(&f->o), th) < 1e-12);
    assert_true(hypot(xm(&f->o), ym(&f->o)) <= ds + 1e-9 && hypot(xm(&f->o), ym(&f->o)) > 0.5 * ds);
}

/* Extreme parameters with full-scale random deltas: no UB (UBSan), heading
 * in range, and against the double algorithm (relative 1e-6 of the travel). */
static void test_odom_update_extreme_parameters_no_overflow(void **state)
{
    (void)state;
    const int32_t lo = PARAM_WHEEL_DIAMETER_RATIO_MIN_RAW, hi = PARAM_WHEEL_DIAMETER_RATIO_MAX_RAW;
    const int32_t cfgs[][4] = {{500000, 20000, 16, RATIO_1},       {5000, 2000000, 1000000, RATIO_1},
                               {500000, 2000000, 16, RATIO_1},     {5000, 20000, 1000000, RATIO_1},
                               {123456, 654321, 4099, RATIO_1},    {500000, 20000, 16, hi},
                               {5000, 2000000, 1000000, lo},       {500000, 2000000, 16, lo},
                               {5000, 20000, 1000000, hi},         {123456, 654321, 4099, 1003000}};
    for (int i = 0; i < 10; i++) {
        odom_cfg_t c;
        odom_t o;
        assert_true(odom_cfg_init(&c, cfgs[i][0], cfgs[i][1], cfgs[i][2], cfgs[i][3]));
        odom_init(&o);
        ref_odom_t ref = ref_make(cfgs[i][0] * 1e-6, cfgs[i][1] * 0.5e-6, cfgs[i][2], cfgs[i][3] * 1e-6);
        uint64_t x = 0x9E3779B97F4A7C15u + (uint64_t)i;
        double travel = 0.0;
        for (int k = 0; k < 20000; k++) {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            int32_t dl = (int16_t)(uint16_t)x, dr = (int16_t)(uint16_t)(x >> 16);
            if (k % 3 == 0)
                dr = dl + (int32_t)((x >> 32) % 7u) - 3; /* near-straight arcs too */
            odom_update(&o, &c, dl, dr);
            ref_update(&ref, dl, dr);
            travel += fabs(M_PI / ref.cpr * (ref.rr * dr + ref.rl * dl));
            odom_pose_t p = odom_get_pose(&o);
            assert_true(p.theta_rad > -(q29_t)FX_PI_Q29 && p.theta_rad <= FX_PI_Q29);
        }
        double e = hypot(xm(&o) - ref.x, ym(&o) - ref.y);
        if (!(e <= 1e-6 * travel + 1e-6))
            fail_msg("cfg %d: error %.3g m after %.3g m of travel", i, e, travel);
        assert_true(ang_err(heading(&o), ref_theta(&ref)) < 1e-6);
    }
    /* beyond ODOM_MAX_DELTA_COUNTS: clamped, still no UB */
    odom_cfg_t c;
    odom_t o;
    assert_true(odom_cfg_init(&c, 500000, 20000, 16, hi));
    odom_init(&o);
    odom_update(&o, &c, INT32_MAX, INT32_MIN);
    odom_update(&o, &c, INT32_MAX, INT32_MAX);
    (void)odom_get_pose(&o);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_odom_cfg_init_out_of_range_rejected),
        cmocka_unit_test_setup(test_odom_update_straight_line_exact, setup),
        cmocka_unit_test_setup(test_odom_update_pure_spin_heading_exact_no_drift, setup),
        cmocka_unit_test_setup(test_odom_update_circle_known_radius_matches_analytic, setup),
        cmocka_unit_test_setup(test_odom_reset_pose_then_moves_along_heading, setup),
        cmocka_unit_test_setup(test_odom_update_counter_wrap_no_count_lost, setup),
        cmocka_unit_test_setup(test_odom_update_1km_mixed_driving_within_1mm_of_double, setup),
        cmocka_unit_test_setup(test_odom_update_1km_unequal_radii_within_1mm_of_double, setup),
        cmocka_unit_test_setup(test_odom_update_equal_counts_unequal_radii_curvature, setup),
        cmocka_unit_test(test_odom_update_extreme_parameters_no_overflow),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
