/*
 * odom.c - exact arc odometry in fixed point (see odom.h).
 */
#include "odom.h"

#include "ddrive_params.h"

/* cpr sep < 2^41 below: the DBC's encoder_cpr range at most 1e6 */
typedef char odom_cpr_range[(PARAM_ENCODER_CPR_MIN_RAW > 0 && PARAM_ENCODER_CPR_MAX_RAW <= 1000000) ? 1 : -1];

#define PI_Q40 ((int64_t)3454217652358) /* round(pi * 2^40) */
#define PI_Q38 ((int64_t)863554413089)   /* round(pi * 2^38) */

/* round(num * 2^64 / den) modulo 2^64 (the fraction of num / den in 2^-64
 * units; whole turns vanish) for 0 <= num, 0 < den < 2^62: bit by bit. */
static uint64_t frac64(uint64_t num, uint64_t den)
{
    uint64_t f = 0, x = num % den;
    for (int k = 0; k < 64; k++) { /* x < den: 2 x < 2^63 */
        x <<= 1;
        f <<= 1;
        if (x >= den) {
            x -= den;
            f |= 1u;
        }
    }
    return f + ((2u * x >= den) ? 1u : 0u);
}

static int64_t round_div(int64_t num, int64_t den) /* num >= 0, den > 0 */
{
    return (num + den / 2) / den;
}

bool odom_cfg_init(odom_cfg_t *cfg, int32_t wheel_radius_um, int32_t wheel_separation_um,
                   int32_t encoder_cpr, int32_t diameter_ratio_ppm)
{
    q30_t k[2];
    if (!diffdrive_geometry_ok(wheel_radius_um, wheel_separation_um, diameter_ratio_ppm) ||
        encoder_cpr < PARAM_ENCODER_CPR_MIN_RAW || encoder_cpr > PARAM_ENCODER_CPR_MAX_RAW ||
        !diffdrive_side_scale(diameter_ratio_ppm, k))
        return false;
    const int64_t r = wheel_radius_um, sep = wheel_separation_um, cpr = encoder_cpr;
    const int64_t q = cpr * sep; /* < 2^41 */

    /* r pi / cpr [m] = r_um pi / (1e6 cpr), Q.44: pi 2^44 r_um does not fit in
     * 64 bits, so divide pi 2^38 r_um first and the remainder times 2^6 next */
    const int64_t den = 1000000 * cpr; /* < 2^40 */
    int64_t hi = PI_Q38 * r;           /* < 2^59 */
    int64_t ds = hi / den;
    int64_t rem = hi % den;            /* < 2^40: rem << 6 fits */
    ds = ds * 64 + round_div(rem * 64, den);
    const int64_t half_rad = round_div(PI_Q40 * r / 16, q); /* pi r / (cpr sep), Q.36 */

    /* dtheta/2 per count of side k: r_k / (2 cpr sep) turns, r_k = 2 r n_k /
     * (ppm + 1e6) (n_l = 1e6, n_r = ppm), as the exact fraction r n_k / ((ppm +
     * 1e6) cpr sep) in 2^-64 turns (r n_k < 2^40, the denominator < 2^62) */
    const uint64_t n[2] = { 1000000u, (uint64_t)diameter_ratio_ppm };
    const uint64_t qd = (uint64_t)q * (uint64_t)((int64_t)diameter_ratio_ppm + 1000000);
    for (int s = 0; s < 2; s++) {
        cfg->half_turn_per_count_q64[s] = frac64((uint64_t)r * n[s], qd);
        /* the rest scale with k_k: relative error 1e-9 (ds < 2^41 * 2^31) */
        cfg->ds_per_count_q44[s] = fx_mul64_q(ds, k[s], 30u);
        cfg->half_rad_per_count_q36[s] = fx_mul64_q(half_rad, k[s], 30u);
    }
    return true;
}

void odom_init(odom_t *o)
{
    odom_reset(o, 0, 0, 0);
}

void odom_reset(odom_t *o, q16_t x_m, q16_t y_m, q29_t theta_rad)
{
    o->x_q40 = (int64_t)x_m * (1 << 24);
    o->y_q40 = (int64_t)y_m * (1 << 24);
    /* theta_q29 2^64 / (2 pi 2^29) = theta_q29 2^34 / pi; modulo 2^64 is
     * exactly the wrap to whole turns (unsigned arithmetic: defined) */
    const uint64_t k = 5468522205u; /* round(2^34 / pi) */
    o->heading_bam64 = (uint64_t)(int64_t)theta_rad * k;
}

static int32_t clamp_delta(int32_t d)
{
    if (d > ODOM_MAX_DELTA_COUNTS)
        return ODOM_MAX_DELTA_COUNTS;
    if (d < -ODOM_MAX_DELTA_COUNTS)
        return -ODOM_MAX_DELTA_COUNTS;
    return d;
}

static int64_t add_sat64(int64_t a, int64_t b)
{
    if (b > 0 && a > INT64_MAX - b)
        return INT64_MAX;
    if (b < 0 && a < INT64_MIN - b)
        return INT64_MIN;
    return a + b;
}

static fx_bam32_t bam32(uint64_t h) /* nearest 32-bit binary angle */
{
    return (fx_bam32_t)((h + ((uint64_t)1 << 31)) >> 32);
}

void odom_update(odom_t *o, const odom_cfg_t *cfg, int32_t d_left, int32_t d_right)
{
    const int64_t dl = clamp_delta(d_left), dr = clamp_delta(d_right); /* |.| <= 2^20 */

    /* heading: two half steps, so the midpoint heading is exact too */
    const uint64_t half = (uint64_t)dr * cfg->half_turn_per_count_q64[DIFFDRIVE_RIGHT] -
                          (uint64_t)dl * cfg->half_turn_per_count_q64[DIFFDRIVE_LEFT]; /* modulo 2^64 */
    const uint64_t h_mid = o->heading_bam64 + half;
    o->heading_bam64 = h_mid + half;
    /* products < 2^60.7 each */
    const int64_t ds_q44 = dr * cfg->ds_per_count_q44[DIFFDRIVE_RIGHT] + dl * cfg->ds_per_count_q44[DIFFDRIVE_LEFT];
    if (ds_q44 == 0)
        return; /* pure spin on equal wheels (or no motion): A does not move */

    /* sinc(h), h = dtheta / 2 */
    const int64_t h_q36 = dr * cfg->half_rad_per_count_q36[DIFFDRIVE_RIGHT] -
                          dl * cfg->half_rad_per_count_q36[DIFFDRIVE_LEFT]; /* < 2^20 * 2^38.4 each */
    q30_t sinc;
    if (h_q36 == 0) {
        sinc = FX_Q30_ONE; /* straight */
    } else if (h_q36 <= ((int64_t)1 << 36) && h_q36 >= -((int64_t)1 << 36)) {
        sinc = fx_sinc_small_q30((q30_t)fx_rshift_round64(h_q36, 6u));
    } else {
        /* |h| > 1 rad (only with extreme parameters): sin from the exact binary
         * half angle, over h */
        int64_t s = fx_sin_bam(bam32(half));
        int64_t h_q30 = fx_rshift_round64(h_q36, 6u); /* |h_q30| > 2^30 */
        sinc = (q30_t)((s * ((int64_t)1 << 30)) / h_q30);
    }
    q30_t s_mid, c_mid;
    fx_sincos_bam(bam32(h_mid), &s_mid, &c_mid);
    const q30_t kx = fx_mul_q(c_mid, sinc, 30u); /* cos(theta_mid) sinc(h) */
    const q30_t ky = fx_mul_q(s_mid, sinc, 30u);

    const int64_t ds_q40 = fx_rshift_round64(ds_q44, 4u); /* < 2^58 */
    int64_t dx, dy;
    if (ds_q40 < ((int64_t)1 << 32) && ds_q40 > -((int64_t)1 << 32)) {
        /* the usual case (< 3.9 mm per update): one int64 multiply each */
        dx = fx_rshift_round64(ds_q40 * kx, 30u);
        dy = fx_rshift_round64(ds_q40 * ky, 30u);
    } else {
        dx = fx_mul64_q(ds_q40, kx, 30u);
        dy = fx_mul64_q(ds_q40, ky, 30u);
    }
    o->x_q40 = add_sat64(o->x_q40, dx);
    o->y_q40 = add_sat64(o->y_q40, dy);
}

odom_pose_t odom_get_pose(const odom_t *o)
{
    odom_pose_t p;
    p.x_m = fx_sat32(fx_rshift_round64(o->x_q40, 24u));
    p.y_m = fx_sat32(fx_rshift_round64(o->y_q40, 24u));
    p.theta_rad = fx_bam_to_q29(bam32(o->heading_bam64));
    return p;
}
