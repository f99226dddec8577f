/*
 * fx.c - fixed-point arithmetic (see fx.h for formats and contracts).
 */
#include "fx.h"

int32_t fx_div_q(int32_t num, int32_t den, unsigned shift)
{
    if (den == 0) {
        if (num == 0)
            return 0;
        return num > 0 ? INT32_MAX : -INT32_MAX;
    }
    /* Magnitudes in unsigned 64-bit: |num| << 31 < 2^63. */
    uint64_t n = (num < 0) ? (uint64_t)0 - (uint64_t)(int64_t)num : (uint64_t)num;
    uint64_t d = (den < 0) ? (uint64_t)0 - (uint64_t)(int64_t)den : (uint64_t)den;
    uint64_t q = ((n << shift) + d / 2u) / d;
    if ((num < 0) != (den < 0)) {
        if (q >= (uint64_t)1 << 31)
            return INT32_MIN;
        return -(int32_t)q;
    }
    if (q > (uint64_t)INT32_MAX)
        return INT32_MAX;
    return (int32_t)q;
}

q16_t fx_div_q16(q16_t num, q16_t den)
{
    return fx_div_q(num, den, 16u);
}

int64_t fx_mul64_q(int64_t a, int32_t b, unsigned shift)
{
    /* |a| * |b| as a 128-bit unsigned (H:L), rounded half away from zero. */
    uint64_t ua = (a < 0) ? (uint64_t)0 - (uint64_t)a : (uint64_t)a;
    uint64_t ub = (b < 0) ? (uint64_t)0 - (uint64_t)(int64_t)b : (uint64_t)b;
    int neg = (a < 0) != (b < 0);
    uint64_t hi = (ua >> 32) * ub;          /* <= 2^63 */
    uint64_t lo = (ua & 0xFFFFFFFFu) * ub;  /* < 2^63 */
    uint64_t hl = hi << 32;
    uint64_t L = hl + lo;
    uint64_t H = (hi >> 32) + (L < hl ? 1u : 0u);
    uint64_t half = (uint64_t)1 << (shift - 1u);
    uint64_t L2 = L + half;
    H += (L2 < L) ? 1u : 0u;
    if ((H >> shift) != 0u)
        return neg ? INT64_MIN : INT64_MAX;
    uint64_t r = (L2 >> shift) | (H << (64u - shift));
    if (neg) {
        if (r > (uint64_t)1 << 63)
            return INT64_MIN;
        return (r == (uint64_t)1 << 63) ? INT64_MIN : -(int64_t)r;
    }
    if (r > (uint64_t)INT64_MAX)
        return INT64_MAX;
    return (int64_t)r;
}

uint32_t fx_sqrt_u64(uint64_t x)
{
    uint64_t res = 0;
    uint64_t bit = (uint64_t)1 << 62;
    while (bit > x)
        bit >>= 2;
    while (bit != 0u) {
        if (x >= res + bit) {
            x -= res + bit;
            res = (res >> 1) + bit;
        } else {
            res >>= 1;
        }
        bit >>= 2;
    }
    return (uint32_t)res;
}

q16_t fx_q16_from_scaled(int32_t raw, int32_t per_unit)
{
    if (per_unit <= 0)
        return 0;
    int64_t n = (int64_t)raw * 65536;
    int64_t half = per_unit / 2;
    int64_t q = (n >= 0) ? (n + half) / per_unit : -((-n + half) / per_unit);
    return fx_sat32(q);
}

int32_t fx_q16_to_scaled(q16_t value, int32_t per_unit)
{
    return fx_sat32(fx_rshift_round64((int64_t)value * per_unit, 16u));
}

/* ---------------------------------------------------------------- sin / cos */

/* Taylor coefficients in Q0.31 (truncation error at pi/4: sin 7e-12, cos 4e-13). */
#define S1 357913941 /* 1/6 */
#define S2 17895697  /* 1/120 */
#define S3 426088    /* 1/5040 */
#define S4 5918      /* 1/362880 */
#define S5 54        /* 1/39916800 */
#define C1 1073741824 /* 1/2 */
#define C2 89478485   /* 1/24 */
#define C3 2982616    /* 1/720 */
#define C4 53261      /* 1/40320 */
#define C5 592        /* 1/3628800 */
#define C6 4          /* 1/479001600 */
#define ONE_Q31 ((int64_t)1 << 31)
#define PI_Q32 ((uint64_t)13493037705u) /* round(pi * 2^32) */

static int64_t mul31(int64_t a, int64_t b) /* Q.31 x Q.31, both in [0, 2^31] */
{
    return (a * b + ((int64_t)1 << 30)) >> 31;
}

/* 1 - u (k[0] - u (k[1] - ... - u k[n-1])) by Horner's rule, Q.31. */
static int64_t alt_poly_q31(int64_t u, const int32_t *k, uint32_t n)
{
    int64_t p = k[n - 1u];
    while (--n > 0u) {
        p = k[n - 1u] - mul31(u, p);
    }
    return ONE_Q31 - mul31(u, p);
}

/* sin(x)/x and cos(x) as polynomials in u = x^2 (Q0.31, u <= 1). */
static const int32_t SINC_K[] = { S1, S2, S3, S4, S5 };
static const int32_t COS_K[] = { C1, C2, C3, C4, C5, C6 };
#define N_OF(a) ((uint32_t)(sizeof(a) / sizeof((a)[0])))

/* sin and cos of f/2^30 quarter turns, f in [0, 2^29] (0..pi/4), Q1.30. */
static void sincos_octant(uint32_t f, q30_t *s, q30_t *c)
{
    int64_t x = (int64_t)(((uint64_t)f * PI_Q32 + ((uint64_t)1 << 31)) >> 32); /* rad Q.31 */
    int64_t u = mul31(x, x);
    *s = (q30_t)((x * alt_poly_q31(u, SINC_K, N_OF(SINC_K)) + ((int64_t)1 << 31)) >> 32);
    *c = (q30_t)((alt_poly_q31(u, COS_K, N_OF(COS_K)) + 1) >> 1);
}

void fx_sincos_bam(fx_bam32_t a, q30_t *sin_q30, q30_t *cos_q30)
{
    uint32_t quadrant = a >> 30;
    uint32_t f = a & 0x3FFFFFFFu;
    q30_t s0, c0;
    if (f <= (1u << 29)) {
        sincos_octant(f, &s0, &c0);
    } else {
        sincos_octant((1u << 30) - f, &c0, &s0); /* sin(pi/2 - g) = cos g */
    }
    switch (quadrant) {
    case 0u: *sin_q30 = s0;  *cos_q30 = c0;  break;
    case 1u: *sin_q30 = c0;  *cos_q30 = -s0; break;
    case 2u: *sin_q30 = -s0; *cos_q30 = -c0; break;
    default: *sin_q30 = -c0; *cos_q30 = s0;  break;
    }
}

q30_t fx_sin_bam(fx_bam32_t a)
{
    q30_t s, c;
    fx_sincos_bam(a, &s, &c);
    return s;
}

q30_t fx_cos_bam(fx_bam32_t a)
{
    q30_t s, c;
    fx_sincos_bam(a, &s, &c);
    return c;
}

fx_bam32_t fx_q29_to_bam(q29_t angle_rad_q29)
{
    /* bam = angle * 4/pi; the product wraps modulo 2^64 = whole turns, which is
     * exactly what a binary angle wants (unsigned: no overflow). */
    const uint64_t k = 5468522205u; /* round(4/pi * 2^32) */
    uint64_t p = (uint64_t)(int64_t)angle_rad_q29 * k + ((uint64_t)1 << 31);
    return (fx_bam32_t)(p >> 32);
}

static int32_t u32_to_s32(uint32_t u) /* two's complement, without impl.-defined casts */
{
    if (u < 0x80000000u)
        return (int32_t)u;
    return (int32_t)(u - 0x80000000u) + INT32_MIN;
}

q29_t fx_bam_to_q29(fx_bam32_t a)
{
    if (a == 0x80000000u)
        return FX_PI_Q29;
    const int64_t k = 3373259426; /* round(pi/4 * 2^32) */
    return (q29_t)fx_rshift_round64((int64_t)u32_to_s32(a) * k, 32u);
}

q30_t fx_sin_q29(q29_t angle_rad_q29)
{
    return fx_sin_bam(fx_q29_to_bam(angle_rad_q29));
}

q30_t fx_cos_q29(q29_t angle_rad_q29)
{
    return fx_cos_bam(fx_q29_to_bam(angle_rad_q29));
}

q29_t fx_wrap_pi_q29(int64_t angle_rad_q29)
{
    int64_t r = angle_rad_q29 % FX_TWO_PI_Q29;
    if (r > FX_PI_Q29)
        r -= FX_TWO_PI_Q29;
    else if (r <= -(int64_t)FX_PI_Q29)
        r += FX_TWO_PI_Q29;
    return (q29_t)r;
}

q30_t fx_sinc_small_q30(q30_t x_rad_q30)
{
    int64_t x = x_rad_q30;
    if (x > FX_Q30_ONE)
        x = FX_Q30_ONE;
    else if (x < -FX_Q30_ONE)
        x = -FX_Q30_ONE;
    x *= 2; /* Q.31 */
    int64_t u = mul31(x, x);
    if (u <= ((int64_t)1 << 23)) {
        /* |x| <= 1/16 rad (every 1 ms odometry step of the default robot):
         * three terms, truncation u^3 / 5040 <= 1.4e-11 */
        return (q30_t)((alt_poly_q31(u, SINC_K, 2u) + 1) >> 1);
    }
    return (q30_t)((alt_poly_q31(u, SINC_K, N_OF(SINC_K)) + 1) >> 1);
}

q30_t fx_sinc_q29(q29_t x_rad_q29)
{
    if (x_rad_q29 <= (1 << 29) && x_rad_q29 >= -(1 << 29))
        return fx_sinc_small_q30(x_rad_q29 * 2);
    return fx_div_q(fx_sin_q29(x_rad_q29), x_rad_q29, 29u);
}
