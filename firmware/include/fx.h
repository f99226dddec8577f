/*
 * fx.h - fixed-point arithmetic for the firmware (integers only).
 *
 * Named Q formats (the format is on every typedef; a name that changes format
 * says so, e.g. duty_q15):
 *   q16_t   Q15.16  general physical values: rad/s, V, m/s, m   (LSB 1.5e-5)
 *   q30_t   Q1.30   sin, cos, sinc and other values in [-2, 2)  (LSB 9.3e-10)
 *   q29_t   Q2.29   angle in rad, [-4, 4); wrapped angles are in (-pi, pi]
 *   q15_t   Q0.15   int16 PWM duty, |duty| <= 32767
 *   q40_t   Q23.40  int64 position in m (odometry accumulators, LSB 9.1e-13 m)
 *   fx_bam32_t      binary angle: uint32, 2^32 = one turn, wraps for free
 *
 * Rounding: multiplies round to nearest (ties towards +inf); divisions round to
 * nearest (ties away from zero). Every function saturates instead of
 * overflowing; no path has signed overflow (overflow checks are done in 64-bit
 * or unsigned arithmetic). Right shifts of negative values are arithmetic
 * (GCC/Clang guarantee it, on x86-64 and ARM).
 *
 * All functions are pure and reentrant: safe in interrupt context.
 */
#ifndef DDRIVE_FX_H
#define DDRIVE_FX_H

#include <stdint.h>

typedef int32_t q16_t;      /* Q15.16 */
typedef int32_t q30_t;      /* Q1.30 */
typedef int32_t q29_t;      /* Q2.29, angle in rad */
typedef int16_t q15_t;      /* Q0.15 */
typedef int64_t q40_t;      /* Q23.40 (int64) */
typedef uint32_t fx_bam32_t; /* binary angle, 2^32 = 2 pi rad */

#define FX_Q16_ONE ((q16_t)65536)       /* 1.0 in Q15.16 */
#define FX_Q30_ONE ((q30_t)1073741824)  /* 1.0 in Q1.30 */
#define FX_Q16_MAX ((q16_t)INT32_MAX)
#define FX_Q16_MIN ((q16_t)INT32_MIN)
#define FX_PI_Q29 ((q29_t)1686629713)   /* round(pi * 2^29) */
#define FX_TWO_PI_Q29 ((int64_t)3373259426) /* 2 * FX_PI_Q29 (> INT32_MAX: int64) */

/* Compile-time-only constant: FX_CONST_CHECK(e) is 0 and fails to compile when
 * e is not an integer constant expression (a bit-field width must be one). */
#define FX_CONST_CHECK(e) ((int64_t)(0 * sizeof(struct { int fx_c_ : (1 + 0 * (e)); })))

/* round(num / den * 2^frac) as an int64 constant expression; num, den integer
 * constants (den > 0). FX_Q16(1, 2) = 0.5 in Q15.16 = 32768. */
#define FX_QFRAC(num, den, frac)                                                     \
    ((((int64_t)(num) * ((int64_t)1 << (frac))) +                                    \
      (((num) >= 0) ? ((int64_t)(den) / 2) : -((int64_t)(den) / 2))) /               \
         (int64_t)(den) + FX_CONST_CHECK(num) + FX_CONST_CHECK(den))
#define FX_Q16(num, den) ((q16_t)FX_QFRAC(num, den, 16))
#define FX_Q30(num, den) ((q30_t)FX_QFRAC(num, den, 30))
#define FX_Q29(num, den) ((q29_t)FX_QFRAC(num, den, 29))

/* The small helpers are static inline: they sit in every control path. */

/* Saturate an int64 to the int32 range. */
static inline int32_t fx_sat32(int64_t x)
{
    return (x > INT32_MAX) ? INT32_MAX : (x < INT32_MIN) ? INT32_MIN : (int32_t)x;
}

/* Saturating int32 add / subtract (any Q format, both operands the same). */
/* |x| as unsigned: no signed overflow at INT32_MIN (2^31). */
static inline uint32_t fx_abs_u32(int32_t x)
{
    return x < 0 ? 0u - (uint32_t)x : (uint32_t)x;
}

/* x clamped to [lo, hi] (lo <= hi). */
static inline int64_t fx_clamp64(int64_t x, int64_t lo, int64_t hi)
{
    if (x < lo)
        return lo;
    if (x > hi)
        return hi;
    return x;
}

static inline int32_t fx_add_sat(int32_t a, int32_t b)
{
    return fx_sat32((int64_t)a + b);
}
static inline int32_t fx_sub_sat(int32_t a, int32_t b)
{
    return fx_sat32((int64_t)a - b);
}

/* Rounded arithmetic right shift of an int64, shift 1..62: round(a / 2^shift),
 * ties towards +inf, for any a (never overflows: floor(a / 2^s) plus the first
 * discarded bit, unlike (a + half) >> s). */
static inline int64_t fx_rshift_round64(int64_t a, unsigned shift)
{
    return (a >> shift) + ((a >> (shift - 1u)) & 1);
}

/* Rounded, saturating product of two int32 fixed-point values:
 * round(a * b / 2^shift), shift 0..62. With a, b in Q(m).f and shift = f the
 * result is in the same format; mixed formats follow the usual rule. */
static inline int32_t fx_mul_q(int32_t a, int32_t b, unsigned shift)
{
    const int64_t p = (int64_t)a * b; /* |p| <= 2^62: no overflow */
    return fx_sat32(shift == 0u ? p : fx_rshift_round64(p, shift));
}

/* Q15.16 x Q15.16 -> Q15.16, rounded, saturating. */
static inline q16_t fx_mul_q16(q16_t a, q16_t b)
{
    return fx_mul_q(a, b, 16u);
}

/* Rounded (half away from zero), saturating quotient round(num * 2^shift / den),
 * shift 0..31. Divide by zero: 0 when num == 0, else +INT32_MAX or -INT32_MAX
 * with the sign of num. */
int32_t fx_div_q(int32_t num, int32_t den, unsigned shift);

/* Q15.16 / Q15.16 -> Q15.16 (fx_div_q with shift 16). */
q16_t fx_div_q16(q16_t num, q16_t den);

/* round(a * b / 2^shift) (ties away from zero) for an int64 a and an int32 b,
 * shift 1..62, saturated to the int64 range; exact for any inputs (the 96-bit
 * product is done in two halves). Scales int64 accumulators by a Q1.30 factor. */
int64_t fx_mul64_q(int64_t a, int32_t b, unsigned shift);

/* Integer square root: floor(sqrt(x)) for x in [0, 2^64). */
uint32_t fx_sqrt_u64(uint64_t x);

/* Physical value in integer units of 1/per_unit (e.g. per_unit = 1000 for a
 * "0.001" raw CAN/param scale) <-> Q15.16, rounded, saturating; per_unit >= 1.
 * from_scaled divides (use it at parameter-change time); to_scaled does one
 * 64-bit multiply and shift. */
q16_t fx_q16_from_scaled(int32_t raw, int32_t per_unit);
int32_t fx_q16_to_scaled(q16_t value, int32_t per_unit);

/* sin and cos of a binary angle, Q1.30, |error| <= 3e-9 (3.2 LSB; the test
 * measures the worst case over a dense sweep). fx_sincos writes both at the
 * cost of about one. */
q30_t fx_sin_bam(fx_bam32_t a);
q30_t fx_cos_bam(fx_bam32_t a);
void fx_sincos_bam(fx_bam32_t a, q30_t *sin_q30, q30_t *cos_q30);

/* Angle in rad (Q2.29, any value in [-4, 4)) -> binary angle, and back.
 * fx_bam_to_q29 returns (-pi, pi]: half a turn (0x80000000) maps to +pi. */
fx_bam32_t fx_q29_to_bam(q29_t angle_rad_q29);
q29_t fx_bam_to_q29(fx_bam32_t a);

/* sin/cos of an angle in rad, Q2.29 in, Q1.30 out (through the binary angle). */
q30_t fx_sin_q29(q29_t angle_rad_q29);
q30_t fx_cos_q29(q29_t angle_rad_q29);

/* Wrap any angle in rad, Q2.29 held in an int64 (so sums of wrapped angles fit),
 * to (-pi, pi] (modulo FX_TWO_PI_Q29). */
q29_t fx_wrap_pi_q29(int64_t angle_rad_q29);

/* sinc(x) = sin(x)/x (1 at 0) for |x| <= 1 rad, Q1.30 in and out; |error| <=
 * 2e-9. Arguments beyond +-1 are clamped to +-1. Used by the arc odometry. */
q30_t fx_sinc_small_q30(q30_t x_rad_q30);

/* sinc(x) for any Q2.29 angle in [-4, 4) rad, Q1.30 out, |error| <= 4e-9:
 * the series up to 1 rad, sin(x)/x (one division) beyond. */
q30_t fx_sinc_q29(q29_t x_rad_q29);

#endif /* DDRIVE_FX_H */
