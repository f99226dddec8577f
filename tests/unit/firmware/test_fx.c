/*
 * test_fx.c - fixed-point arithmetic against double (and exact __int128)
 * references over the whole input ranges: dense sweeps plus random samples.
 * Stated maximum errors are asserted; the worst sin/cos error is printed.
 */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>

#include <cmocka.h>

#include "fx.h"

#define Q16 65536.0
#define Q30 1073741824.0
#define Q29 536870912.0
#define TWO32 4294967296.0

/* Deterministic 64-bit generator (splitmix64): tests are reproducible. */
static uint64_t rng_state = 0x1234567887654321u;
static uint64_t rnd64(void)
{
    uint64_t z = (rng_state += 0x9E3779B97F4A7C15u);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9u;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBu;
    return z ^ (z >> 31);
}
static int32_t rnd32(void)
{
    /* mix magnitudes: uniform bits, then a random right shift */
    uint64_t r = rnd64();
    int32_t v = (int32_t)(uint32_t)r;
    return v >> (unsigned)((r >> 40) % 32u);
}

static int64_t sat32_ref(__int128 x)
{
    if (x > INT32_MAX)
        return INT32_MAX;
    if (x < INT32_MIN)
        return INT32_MIN;
    return (int64_t)x;
}

/* exact round-half-up of x / 2^s (floor(x / 2^s + 1/2)) */
static __int128 rshift_ref(__int128 x, unsigned s)
{
    __int128 d = (__int128)1 << s;
    __int128 q = x / d;
    __int128 r = x % d;
    if (r < 0) { q -= 1; r += d; }
    if (2 * r >= d)
        q += 1;
    return q;
}

static void test_FX_Q16_constants_compile_time_rounded(void **state)
{
    (void)state;
    enum { HALF = FX_Q16(1, 2), NEG = FX_Q16(-3, 2) }; /* must be constant expressions */
    assert_int_equal(HALF, 32768);
    assert_int_equal(NEG, -98304);
    assert_int_equal(FX_Q16(1, 3), 21845);        /* 21845.33 */
    assert_int_equal(FX_Q16(2, 3), 43691);        /* 43690.67 */
    assert_int_equal(FX_Q16(-2, 3), -43691);
    assert_int_equal(FX_Q30(1, 1), 1073741824);
    assert_int_equal(FX_Q29(314159265, 100000000), 1686629711); /* 3.14159265 */
    assert_true(fabs(FX_PI_Q29 / Q29 - M_PI) < 1e-9);
    assert_int_equal(FX_TWO_PI_Q29, 2 * (int64_t)FX_PI_Q29);
}

static void test_fx_sat32_extremes_clamped(void **state)
{
    (void)state;
    assert_int_equal(fx_sat32(INT64_MAX), INT32_MAX);
    assert_int_equal(fx_sat32(INT64_MIN), INT32_MIN);
    assert_int_equal(fx_sat32((int64_t)INT32_MAX + 1), INT32_MAX);
    assert_int_equal(fx_sat32((int64_t)INT32_MIN - 1), INT32_MIN);
    assert_int_equal(fx_sat32(-5), -5);
}

static void test_fx_add_sat_random_and_edges_match_reference(void **state)
{
    (void)state;
    const int32_t edges[] = {0, 1, -1, INT32_MAX, INT32_MIN, INT32_MAX - 1, INT32_MIN + 1, 65536};
    for (size_t i = 0; i < 8; i++)
        for (size_t j = 0; j < 8; j++) {
            int32_t a = edges[i], b = edges[j];
            assert_int_equal(fx_add_sat(a, b), sat32_ref((__int128)a + b));
            assert_int_equal(fx_sub_sat(a, b), sat32_ref((__int128)a - b));
        }
    for (int k = 0; k < 200000; k++) {
        int32_t a = rnd32(), b = rnd32();
        assert_int_equal(fx_add_sat(a, b), sat32_ref((__int128)a + b));
        assert_int_equal(fx_sub_sat(a, b), sat32_ref((__int128)a - b));
    }
}

/* Max error: exactly the round-half-up result (0.5 LSB from the real product). */
static void test_fx_mul_q_random_exactly_rounded_and_saturated(void **state)
{
    (void)state;
    double worst = 0.0;
    for (int k = 0; k < 300000; k++) {
        int32_t a = rnd32(), b = rnd32();
        unsigned s = (unsigned)(rnd64() % 63u);
        int32_t got = fx_mul_q(a, b, s);
        __int128 p = (__int128)a * b;
        int64_t want = sat32_ref(s ? rshift_ref(p, s) : p);
        assert_int_equal(got, want);
        if (s == 16u) {
            int32_t g16 = fx_mul_q16(a, b);
            double ref = (double)a * (double)b / Q16;
            if (fabs(ref) < 2.0e9) {
                double e = fabs((double)g16 - ref);
                if (e > worst)
                    worst = e;
            }
        }
    }
    assert_true(worst <= 0.5 + 1e-6);
    assert_int_equal(fx_mul_q16(FX_Q16(3, 2), FX_Q16(-5, 2)), FX_Q16(-15, 4));
    assert_int_equal(fx_mul_q16(INT32_MAX, INT32_MAX), INT32_MAX);
    assert_int_equal(fx_mul_q16(INT32_MIN, INT32_MAX), INT32_MIN);
    assert_int_equal(fx_mul_q16(INT32_MIN, INT32_MIN), INT32_MAX);
    assert_int_equal(fx_mul_q16(1, 32768), 1);  /* 0.5 LSB rounds up */
    assert_int_equal(fx_mul_q16(-1, 32768), 0); /* -0.5 LSB rounds up (towards +inf) */
}

/* Max error 0.5 LSB (round half away from zero), saturation at the int32 range. */
static void test_fx_div_q_random_rounded_saturated_div0_defined(void **state)
{
    (void)state;
    for (int k = 0; k < 300000; k++) {
        int32_t n = rnd32(), d = rnd32();
        unsigned s = (unsigned)(rnd64() % 32u);
        if (d == 0)
            continue;
        int32_t got = fx_div_q(n, d, s);
        __int128 num = (__int128)n * ((__int128)1 << s);
        __int128 an = num < 0 ? -num : num, ad = d < 0 ? -(__int128)d : d;
        __int128 q = (an + ad / 2) / ad; /* ties away from zero */
        if ((num < 0) != (d < 0))
            q = -q;
        assert_int_equal(got, sat32_ref(q));
        double ref = ldexp((double)n, (int)s) / (double)d;
        if (fabs(ref) < 2.0e9)
            assert_true(fabs((double)got - ref) <= 0.5 + 1e-6);
    }
    assert_int_equal(fx_div_q16(FX_Q16(1, 1), 0), INT32_MAX);
    assert_int_equal(fx_div_q16(FX_Q16(-1, 1), 0), -INT32_MAX);
    assert_int_equal(fx_div_q16(0, 0), 0);
    assert_int_equal(fx_div_q16(INT32_MIN, -1), INT32_MAX);
    assert_int_equal(fx_div_q16(INT32_MIN, FX_Q16(1, 1)), INT32_MIN);
    assert_int_equal(fx_div_q16(INT32_MAX, 1), INT32_MAX);
    assert_int_equal(fx_div_q16(FX_Q16(1, 1), FX_Q16(3, 1)), FX_Q16(1, 3));
    assert_int_equal(fx_div_q16(FX_Q16(-1, 1), FX_Q16(3, 1)), FX_Q16(-1, 3));
}

static void test_fx_mul64_q_random_matches_int128(void **state)
{
    (void)state;
    for (int k = 0; k < 300000; k++) {
        int64_t a = (int64_t)rnd64() >> (unsigned)(rnd64() % 64u);
        int32_t b = rnd32();
        unsigned s = 1u + (unsigned)(rnd64() % 62u);
        if (k < 8) {
            a = (k & 1) ? INT64_MIN : INT64_MAX;
            b = (k & 2) ? INT32_MIN : INT32_MAX;
        }
        int64_t got = fx_mul64_q(a, b, s);
        __int128 p = (__int128)a * b;
        __int128 ap = p < 0 ? -p : p;
        __int128 q = (ap + ((__int128)1 << (s - 1))) >> s; /* half away from zero */
        if (p < 0)
            q = -q;
        if (q > INT64_MAX)
            q = INT64_MAX;
        if (q < INT64_MIN)
            q = INT64_MIN;
        assert_true(got == (int64_t)q);
    }
}

static void test_fx_rshift_round64_extremes_no_overflow(void **state)
{
    (void)state;
    for (int k = 0; k < 200000; k++) {
        int64_t a = (int64_t)rnd64();
        unsigned s = 1u + (unsigned)(rnd64() % 62u);
        assert_true(fx_rshift_round64(a, s) == (int64_t)rshift_ref(a, s));
    }
    assert_true(fx_rshift_round64(INT64_MAX, 1) == ((int64_t)1 << 62));
    assert_true(fx_rshift_round64(INT64_MIN, 1) == -((int64_t)1 << 62));
    assert_true(fx_rshift_round64(-3, 1) == -1); /* -1.5 -> -1 (ties up) */
}

static void test_fx_sqrt_u64_random_is_floor_sqrt(void **state)
{
    (void)state;
    for (int k = 0; k < 100000; k++) {
        uint64_t x = rnd64() >> (unsigned)(rnd64() % 64u);
        if (k == 0)
            x = UINT64_MAX;
        if (k == 1)
            x = 0;
        uint64_t r = fx_sqrt_u64(x);
        assert_true((unsigned __int128)r * r <= x);
        assert_true((unsigned __int128)(r + 1) * (r + 1) > x);
    }
}

static void test_fx_q16_scaled_conversions_rounded(void **state)
{
    (void)state;
    assert_int_equal(fx_q16_from_scaled(1500, 1000), FX_Q16(3, 2));
    assert_int_equal(fx_q16_from_scaled(-1, 1000), -66); /* -65.536 */
    assert_int_equal(fx_q16_from_scaled(INT32_MAX, 1), INT32_MAX);
    assert_int_equal(fx_q16_from_scaled(INT32_MIN, 1), INT32_MIN);
    assert_int_equal(fx_q16_from_scaled(5, 0), 0);
    for (int k = 0; k < 100000; k++) {
        int32_t raw = rnd32();
        int32_t per = 1 + (int32_t)(rnd64() % 1000000u);
        double ref = (double)raw * Q16 / per;
        int32_t got = fx_q16_from_scaled(raw, per);
        if (fabs(ref) < 2.1e9)
            assert_true(fabs(got - ref) <= 0.5 + 1e-6);
        int32_t v = rnd32();
        double r2 = (double)v * per / Q16;
        int32_t g2 = fx_q16_to_scaled(v, per);
        if (fabs(r2) < 2.1e9)
            assert_true(fabs(g2 - r2) <= 0.5 + 1e-6);
        else if (fabs(r2) > 2.2e9)
            assert_true(g2 == (r2 > 0 ? INT32_MAX : INT32_MIN));
    }
}

/* sin/cos: stated maximum error 3e-9 (Q1.30 LSB is 9.3e-10). */
#define SINCOS_MAX_ERR 3.0e-9
static void check_sincos(uint32_t a, double *worst)
{
    q30_t s, c;
    fx_sincos_bam(a, &s, &c);
    double ang = (double)a * (2.0 * M_PI / TWO32);
    double es = fabs(s / Q30 - sin(ang));
    double ec = fabs(c / Q30 - cos(ang));
    if (es > *worst)
        *worst = es;
    if (ec > *worst)
        *worst = ec;
    if (es > SINCOS_MAX_ERR || ec > SINCOS_MAX_ERR)
        fail_msg("sincos(0x%08x): sin err %.3g cos err %.3g", a, es, ec);
}

static void test_fx_sincos_bam_dense_sweep_within_3e9(void **state)
{
    (void)state;
    double worst = 0.0;
    for (uint64_t a = 0; a < ((uint64_t)1 << 32); a += 2053u) /* 2.1 M points */
        check_sincos((uint32_t)a, &worst);
    for (int k = 0; k < 1000000; k++)
        check_sincos((uint32_t)rnd64(), &worst);
    /* octant and quadrant boundaries, and their neighbours */
    for (uint32_t q = 0; q < 16; q++)
        for (int d = -2; d <= 2; d++)
            check_sincos((uint32_t)(q * 0x20000000u + (uint32_t)d), &worst);
    assert_int_equal(fx_sin_bam(0), 0);
    assert_int_equal(fx_cos_bam(0), FX_Q30_ONE);
    assert_int_equal(fx_sin_bam(0x40000000u), FX_Q30_ONE);
    assert_int_equal(fx_cos_bam(0x80000000u), -FX_Q30_ONE);
    assert_int_equal(fx_sin_bam(0xC0000000u), -FX_Q30_ONE);
    printf("      worst sin/cos error over 3.1 M angles: %.3g (%.2f LSB of Q1.30)\n", worst,
           worst * Q30);
}

static void test_fx_angle_conversions_sweep_match_reference(void **state)
{
    (void)state;
    /* q29 -> bam over the whole Q2.29 range: error <= 0.5 LSB + 2e-10 rad */
    for (int64_t q = INT32_MIN; q <= INT32_MAX; q += 65521) {
        double ang = q / Q29;
        double turns = ang / (2.0 * M_PI);
        double want = (turns - floor(turns)) * TWO32;
        double got = fx_q29_to_bam((q29_t)q);
        double e = fabs(got - want);
        if (e > TWO32 / 2)
            e = TWO32 - e;
        assert_true(e <= 0.5 + 0.2);
    }
    /* bam -> q29: in (-pi, pi], error <= 0.6 LSB of Q2.29 */
    for (uint64_t a = 0; a < ((uint64_t)1 << 32); a += 65537u) {
        double ang = (double)(int32_t)(uint32_t)a * (2.0 * M_PI / TWO32);
        q29_t got = fx_bam_to_q29((uint32_t)a);
        assert_true(got > -FX_PI_Q29 && got <= FX_PI_Q29);
        assert_true(fabs(got - ang * Q29) <= 0.6); /* 0.5 rounding + 0.1 constant */
    }
    assert_int_equal(fx_bam_to_q29(0x80000000u), FX_PI_Q29);
    assert_int_equal(fx_bam_to_q29(0), 0);
    /* sin/cos in rad */
    double worst = 0.0;
    for (int64_t q = INT32_MIN; q <= INT32_MAX; q += 40009) {
        double ang = q / Q29;
        double es = fabs(fx_sin_q29((q29_t)q) / Q30 - sin(ang));
        double ec = fabs(fx_cos_q29((q29_t)q) / Q30 - cos(ang));
        worst = fmax(worst, fmax(es, ec));
    }
    assert_true(worst <= 4.0e-9);
}

static void test_fx_wrap_pi_q29_any_input_lands_in_half_open_range(void **state)
{
    (void)state;
    const double tp = (double)FX_TWO_PI_Q29;
    for (int k = 0; k < 200000; k++) {
        int64_t a = (int64_t)rnd64() >> (unsigned)(rnd64() % 64u);
        q29_t w = fx_wrap_pi_q29(a);
        assert_true(w > -FX_PI_Q29 && w <= FX_PI_Q29);
        /* same angle: the difference is an exact multiple of 2 pi (Q2.29) */
        __int128 d = (__int128)a - w;
        assert_true(d % FX_TWO_PI_Q29 == 0);
        (void)tp;
    }
    assert_int_equal(fx_wrap_pi_q29(FX_PI_Q29), FX_PI_Q29);
    assert_int_equal(fx_wrap_pi_q29(-(int64_t)FX_PI_Q29), FX_PI_Q29);
    assert_int_equal(fx_wrap_pi_q29((int64_t)FX_PI_Q29 + 1), -FX_PI_Q29 + 1);
    assert_int_equal(fx_wrap_pi_q29(INT64_MIN) > -FX_PI_Q29, 1);
    assert_int_equal(fx_wrap_pi_q29(0), 0);
}

static void test_fx_sinc_small_sweep_within_2e9(void **state)
{
    (void)state;
    double worst = 0.0;
    for (int64_t q = -FX_Q30_ONE; q <= FX_Q30_ONE; q += 1021) {
        double x = q / Q30;
        double want = (x == 0.0) ? 1.0 : sin(x) / x;
        double e = fabs(fx_sinc_small_q30((q30_t)q) / Q30 - want);
        worst = fmax(worst, e);
    }
    assert_true(worst <= 2.0e-9);
    assert_int_equal(fx_sinc_small_q30(0), FX_Q30_ONE);
    assert_int_equal(fx_sinc_small_q30(INT32_MAX), fx_sinc_small_q30(FX_Q30_ONE)); /* clamped */
    worst = 0.0;
    for (int64_t q = INT32_MIN; q <= INT32_MAX; q += 30011) {
        double x = q / Q29;
        double want = (x == 0.0) ? 1.0 : sin(x) / x;
        double e = fabs(fx_sinc_q29((q29_t)q) / Q30 - want);
        worst = fmax(worst, e);
    }
    assert_true(worst <= 4.0e-9);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_FX_Q16_constants_compile_time_rounded),
        cmocka_unit_test(test_fx_sat32_extremes_clamped),
        cmocka_unit_test(test_fx_add_sat_random_and_edges_match_reference),
        cmocka_unit_test(test_fx_mul_q_random_exactly_rounded_and_saturated),
        cmocka_unit_test(test_fx_div_q_random_rounded_saturated_div0_defined),
        cmocka_unit_test(test_fx_mul64_q_random_matches_int128),
        cmocka_unit_test(test_fx_rshift_round64_extremes_no_overflow),
        cmocka_unit_test(test_fx_sqrt_u64_random_is_floor_sqrt),
        cmocka_unit_test(test_fx_q16_scaled_conversions_rounded),
        cmocka_unit_test(test_fx_sincos_bam_dense_sweep_within_3e9),
        cmocka_unit_test(test_fx_angle_conversions_sweep_match_reference),
        cmocka_unit_test(test_fx_wrap_pi_q29_any_input_lands_in_half_open_range),
        cmocka_unit_test(test_fx_sinc_small_sweep_within_2e9),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
