/* SPDX-License-Identifier: Apache-2.0 */
/* Fixed-point primitives of magcal_q31 against double references, at the
 * edges of their ranges: saturation instead of wrap-around, rounding to
 * nearest, and the smallest and largest values the covariance factor uses. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>

#include <cmocka.h>

#include "magcal_q31_math.h"

#define TWO31 2147483648.0
#define LCG_MUL 6364136223846793005ull /* a fixed 64-bit linear congruential sweep */
#define LCG_ADD 1442695040888963407ull
#define TWO62 4611686018427387904.0

static double ldexp_i(double v, int e)
{
    return ldexp(v, e);
}

static void test_sat32(void **state)
{
    (void)state;
    assert_int_equal(magcal_q31_sat32((int64_t)INT32_MAX + 1), INT32_MAX);
    assert_int_equal(magcal_q31_sat32((int64_t)INT32_MIN - 1), INT32_MIN);
    assert_int_equal(magcal_q31_sat32(INT64_MAX), INT32_MAX);
    assert_int_equal(magcal_q31_sat32(INT64_MIN), INT32_MIN);
    assert_int_equal(magcal_q31_sat32(-12345), -12345);
    assert_int_equal(magcal_q31_add(INT32_MAX, 1), INT32_MAX);
    assert_int_equal(magcal_q31_add(INT32_MIN, -1), INT32_MIN);
    assert_int_equal(magcal_q31_add(-5, 7), 2);
}

static void test_rshift_rounds_to_nearest(void **state)
{
    (void)state;
    assert_int_equal(magcal_q31_rshift64(5, 1), 3);   /* 2.5 -> 3 */
    assert_int_equal(magcal_q31_rshift64(-5, 1), -2); /* -2.5 -> -2 (half up) */
    assert_int_equal(magcal_q31_rshift64(7, 2), 2);   /* 1.75 -> 2 */
    assert_int_equal(magcal_q31_rshift64(-7, 2), -2);
    assert_int_equal(magcal_q31_rshift64(123, 0), 123);
}

static void test_mul(void **state)
{
    (void)state;
    /* Q31 x Q31 -> Q31: (-1) (-1) = +1 does not fit: saturates, never wraps to -1. */
    assert_int_equal(magcal_q31_mul(INT32_MIN, INT32_MIN, 31), INT32_MAX);
    assert_int_equal(magcal_q31_mul(INT32_MIN, INT32_MAX, 31), -INT32_MAX);
    /* Smallest: 1 LSB times 0.5 rounds to 1 LSB (0.5 -> up), 0.25 to 0. */
    assert_int_equal(magcal_q31_mul(1, 1 << 30, 31), 1);
    assert_int_equal(magcal_q31_mul(1, 1 << 29, 31), 0);
    const int32_t a[] = {123456789, -987654321, 2147483000, -2147483000, 1, -1, 46341};
    for (size_t i = 0; i < sizeof(a) / sizeof(a[0]); ++i) {
        for (size_t j = 0; j < sizeof(a) / sizeof(a[0]); ++j) {
            const double ref = (double)a[i] * (double)a[j] / TWO31;
            assert_true(fabs((double)magcal_q31_mul(a[i], a[j], 31) - ref) <= 0.5 + 1e-9);
        }
    }
    /* Q28 x Q28 -> Q28 beyond the range saturates. */
    assert_int_equal(magcal_q31_mul(5 << 28, 5 << 28, 28), INT32_MAX);
    assert_int_equal(magcal_q31_mul(5 << 28, -(5 << 28), 28), INT32_MIN);
}

static void test_isqrt(void **state)
{
    (void)state;
    assert_int_equal(magcal_q31_isqrt64(0u), 0u);
    assert_int_equal(magcal_q31_isqrt64(1u), 1u);
    assert_int_equal(magcal_q31_isqrt64(2u), 1u); /* 1.414 */
    assert_int_equal(magcal_q31_isqrt64(3u), 2u); /* 1.732 -> 2 */
    assert_int_equal(magcal_q31_isqrt64(UINT64_MAX), UINT32_MAX);
    /* The largest scaled variance (1 in Q62) gives 1 in Q31. */
    assert_int_equal(magcal_q31_isqrt64((uint64_t)1 << 62), 1u << 31);
    const uint64_t v[] = {12345678901234ull, 4611686018427387903ull, 999999999999ull, 17ull, 1ull << 40};
    for (size_t i = 0; i < sizeof(v) / sizeof(v[0]); ++i) {
        const double ref = sqrt((double)v[i]);
        assert_true(fabs((double)magcal_q31_isqrt64(v[i]) - ref) <= 0.5 + 1e-6 * ref / 1e6);
    }
    /* The smallest covariance the factor holds: a scaled sigma of 1 LSB
     * (variance 1 in Q62) has root 1, not 0. */
    assert_int_equal(magcal_q31_isqrt64(1u), 1u);
}

/* The digit-by-digit root over all 64 bits (the reference for the faster
 * magcal_q31_isqrt64): round(sqrt(v)). */
static uint32_t isqrt_ref(uint64_t v)
{
    uint64_t rem = v, res = 0u, bit = (uint64_t)1 << 62;
    while (bit > rem) {
        bit >>= 2;
    }
    while (bit != 0u) {
        if (rem >= res + bit) {
            rem -= res + bit;
            res = (res >> 1) + bit;
        } else {
            res >>= 1;
        }
        bit >>= 2;
    }
    if (rem > res && res < (uint64_t)UINT32_MAX) {
        ++res;
    }
    return (uint32_t)res;
}

/* The root against the reference: squares and their neighbours at every
 * bit length, the halfway points, and a pseudo-random sweep of every
 * magnitude. */
#define ISQRT_SWEEP 300000u
static void test_isqrt_exact(void **state)
{
    (void)state;
    for (int b = 0; b < 32; ++b) {
        const uint64_t r[] = {(uint64_t)1 << b, ((uint64_t)1 << b) + 1u, ((uint64_t)2 << b) - 1u, 46341u, 3037000499u};
        for (size_t i = 0; i < sizeof(r) / sizeof(r[0]); ++i) {
            const uint64_t sq = r[i] * r[i];
            const uint64_t probe[] = {sq - 1u, sq, sq + 1u, sq + r[i], sq + r[i] + 1u, sq - r[i], sq - r[i] + 1u};
            for (size_t j = 0; j < sizeof(probe) / sizeof(probe[0]); ++j) {
                assert_int_equal(magcal_q31_isqrt64(probe[j]), isqrt_ref(probe[j]));
            }
        }
    }
    const uint64_t top[] = {UINT64_MAX, UINT64_MAX - 1u, 0xFFFFFFFE00000001ull, 0xFFFFFFFE00000000ull,
                            0xFFFFFFFF00000000ull, 0x3FFFFFFFFFFFFFFFull, 0x4000000000000000ull};
    for (size_t i = 0; i < sizeof(top) / sizeof(top[0]); ++i) {
        assert_int_equal(magcal_q31_isqrt64(top[i]), isqrt_ref(top[i]));
    }
    uint64_t x = 7u;
    for (uint32_t k = 0; k < ISQRT_SWEEP; ++k) {
        x = x * LCG_MUL + LCG_ADD;
        const uint64_t v = x >> (k % 64u);
        assert_int_equal(magcal_q31_isqrt64(v), isqrt_ref(v));
    }
}

static void test_recip_div(void **state)
{
    (void)state;
    magcal_q31_recip_t rc;
    assert_int_equal(magcal_q31_recip(0u, &rc), -1);
    const uint32_t r[] = {1u, 3u, 1000u, 1u << 30, (1u << 31) - 1u, 1u << 31, 0xFFFFFFFFu, 268435456u};
    const int32_t t[] = {1, -1, 1000000, -123456789, INT32_MAX, 536870912};
    for (size_t i = 0; i < sizeof(r) / sizeof(r[0]); ++i) {
        assert_int_equal(magcal_q31_recip(r[i], &rc), 0);
        assert_true(rc.m >= (1u << 30) && rc.m <= (1u << 31));
        for (size_t j = 0; j < sizeof(t) / sizeof(t[0]); ++j) {
            for (int k = 0; k <= 31; k += 31) {
                const double ref = ldexp_i((double)t[j], k) / (double)r[i];
                const int32_t got = magcal_q31_div(t[j], &rc, k);
                if (ref >= (double)INT32_MAX) {
                    assert_int_equal(got, INT32_MAX);
                } else if (ref <= (double)INT32_MIN) {
                    assert_int_equal(got, INT32_MIN);
                } else {
                    /* mantissa rounding: 2^-31 relative, plus the final rounding */
                    assert_true(fabs((double)got - ref) <= 1.0 + fabs(ref) * 1e-9);
                }
            }
        }
    }
    /* 64-bit numerator */
    assert_int_equal(magcal_q31_recip(1u << 28, &rc), 0);
    const int64_t big = (int64_t)1 << 50;
    assert_true(fabs((double)magcal_q31_div64(big, &rc, 0) - ldexp(1.0, 22)) <= 1.0);
    assert_int_equal(magcal_q31_div64(big, &rc, 31), INT32_MAX);
    assert_int_equal(magcal_q31_div64(-big, &rc, 31), INT32_MIN);
}

/* The Newton-Raphson reciprocal against the exact quotient over the whole
 * range (pseudo-random sweep and the end points of the normalised range),
 * and the bit length used to normalise. */
static void test_recip_exact(void **state)
{
    (void)state;
    uint32_t x = 12345u;
    for (int i = 0; i < 20000; ++i) {
        x = x * 1664525u + 1013904223u;
        uint32_t r = (i < 3) ? (uint32_t[]){1u << 30, (1u << 31) - 1u, (1u << 30) + 1u}[i] : x;
        if (r == 0u) {
            continue;
        }
        magcal_q31_recip_t rc;
        assert_int_equal(magcal_q31_recip(r, &rc), 0);
        /* 1 / r = m 2^-(61 - e); the exact mantissa is 2^(61 - e) / r */
        const double exact = ldexp(1.0, 61 - rc.e) / (double)r;
        /* rounded exactly; an r of 32 bits loses its lowest bit first */
        const double tol = (r < 0x80000000u) ? 0.5 + 1e-6 : 1.5 + 1e-6;
        assert_true(fabs((double)rc.m - exact) <= tol);
    }
    assert_int_equal(magcal_q31_bitlen(0u), 0);
    assert_int_equal(magcal_q31_bitlen(1u), 1);
    assert_int_equal(magcal_q31_bitlen(0x80000000u), 32);
    assert_int_equal(magcal_q31_bitlen(0xFFFFu), 16);
    assert_int_equal(magcal_q31_bitlen(0x10000u), 17);
}

static void test_mul64(void **state)
{
    (void)state;
    const int64_t a[] = {((int64_t)1 << 61) + 12345, -((int64_t)1 << 61) + 777, 123456789012345, -5, 0};
    const int32_t b[] = {INT32_MAX, INT32_MIN + 1, 12345, -1, 1 << 24};
    const int s[] = {31, 40, 58, 62};
    for (size_t i = 0; i < sizeof(a) / sizeof(a[0]); ++i) {
        for (size_t j = 0; j < sizeof(b) / sizeof(b[0]); ++j) {
            for (size_t k = 0; k < sizeof(s) / sizeof(s[0]); ++k) {
                const double ref = ldexp((double)a[i] * (double)b[j], -s[k]);
                if (fabs(ref) > TWO62) {
                    continue;
                }
                const double got = (double)magcal_q31_mul64(a[i], b[j], s[k]);
                assert_true(fabs(got - ref) <= 1.5 + fabs(ref) * 1e-15);
            }
        }
    }
}

/* The products from 16-bit halves (the ARMv6-M path of magcal_q31_lmul and
 * magcal_q31_umul) equal the exact 64-bit products: the extremes, the
 * carries between the halves, and a fixed pseudo-random sweep. */
#define HALVES_SWEEP 200000u
static void test_mul_halves(void **state)
{
    (void)state;
    const int32_t edge[] = {INT32_MIN, INT32_MIN + 1, -65537, -65536, -65535, -32768, -1, 0, 1,
                            32767, 65535, 65536, 65537, INT32_MAX - 1, INT32_MAX};
    const size_t ne = sizeof(edge) / sizeof(edge[0]);
    for (size_t i = 0; i < ne; ++i) {
        for (size_t j = 0; j < ne; ++j) {
            assert_true(magcal_q31_lmul_halves(edge[i], edge[j]) == (int64_t)edge[i] * (int64_t)edge[j]);
            const uint32_t ua = (uint32_t)edge[i], ub = (uint32_t)edge[j];
            assert_true(magcal_q31_umul_halves(ua, ub) == (uint64_t)ua * (uint64_t)ub);
        }
    }
    uint64_t r = 1u;
    for (uint32_t k = 0; k < HALVES_SWEEP; ++k) {
        r = r * LCG_MUL + LCG_ADD;
        const uint32_t ua = (uint32_t)(r >> 32), ub = (uint32_t)r;
        assert_true(magcal_q31_umul_halves(ua, ub) == (uint64_t)ua * (uint64_t)ub);
        const int32_t a = (int32_t)ua, b = (int32_t)ub;
        assert_true(magcal_q31_lmul_halves(a, b) == (int64_t)a * (int64_t)b);
        assert_true(magcal_q31_lmul(a, b) == (int64_t)a * (int64_t)b);
        assert_true(magcal_q31_umul(ua, ub) == (uint64_t)ua * (uint64_t)ub);
        assert_true(magcal_q31_lmul_call(a, b) == (int64_t)a * (int64_t)b);
        assert_true(magcal_q31_umul_call(ua, ub) == (uint64_t)ua * (uint64_t)ub);
        assert_true(magcal_q31_lmul_fast(a, b) == (int64_t)a * (int64_t)b);
        assert_true(magcal_q31_umul_fast(ua, ub) == (uint64_t)ua * (uint64_t)ub);
    }
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_sat32), cmocka_unit_test(test_rshift_rounds_to_nearest),
        cmocka_unit_test(test_mul),   cmocka_unit_test(test_isqrt), cmocka_unit_test(test_isqrt_exact),
        cmocka_unit_test(test_recip_div), cmocka_unit_test(test_recip_exact),
        cmocka_unit_test(test_mul64), cmocka_unit_test(test_mul_halves),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
