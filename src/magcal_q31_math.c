/* SPDX-License-Identifier: Apache-2.0 */
/* Fixed-point primitives (see magcal_q31_math.h). */
#include "magcal_q31_math.h"

#define SAT_MAX ((int64_t)INT32_MAX)

/* The called copies of the halves (ARMv6-M, outside the step's loops). */
int64_t magcal_q31_lmul_call(int32_t a, int32_t b)
{
    return magcal_q31_lmul_halves(a, b);
}

uint64_t magcal_q31_umul_call(uint32_t a, uint32_t b)
{
    return magcal_q31_umul_halves(a, b);
}
#define RECIP_NUM_SHIFT 61 /* 2^61 / r with r normalised to [2^30, 2^31): m in (2^30, 2^31] */
#define RECIP_NORM_BIT 30

#define ISQRT_TOP_BIT (1u << 30) /* the highest bit pair of a 32-bit radicand */
#define ISQRT_FIX_MAX 8          /* unit corrections of the estimate (a few: test_q31_math test_isqrt_exact) */
#define WORD_BITS 32

static int bitlen_u64(uint64_t v)
{
    const uint32_t hi = (uint32_t)(v >> WORD_BITS);
    return (hi != 0u) ? WORD_BITS + magcal_q31_bitlen_inline(hi) : magcal_q31_bitlen_inline((uint32_t)v);
}

uint32_t magcal_q31_isqrt64(uint64_t v)
{
    if (v == 0u) {
        return 0u;
    }
    /* vn = v 4^k in [2^62, 2^64), t its high word: the 16-bit root of t
     * digit by digit (32-bit operations), then one Newton step by a 32-bit
     * division, sqrt(A^2 + E) ~ A + E / (2 A) with A = res 2^16 and
     * E = rem 2^32 + low (vn = A^2 + E): within a few units of sqrt(vn). */
    const int k = (2 * WORD_BITS - bitlen_u64(v)) / 2;
    const uint64_t vn = v << (2 * k);
    uint32_t rem = (uint32_t)(vn >> WORD_BITS), res = 0u;
    for (uint32_t bit = ISQRT_TOP_BIT; bit != 0u; bit >>= 2) {
        if (rem >= res + bit) {
            rem -= res + bit;
            res = (res >> 1) + bit;
        } else {
            res >>= 1;
        }
    }
    /* rem <= 2 res < 2^17: E / (2 A) = (rem 2^15 + low / 2^17) / res in 32 bits */
    const uint32_t delta = ((rem << 15) + ((uint32_t)vn >> 17)) / res;
    uint64_t est = (((uint64_t)res << 16) + delta) >> k;
    if (est > (uint64_t)UINT32_MAX) {
        est = UINT32_MAX;
    }
    /* floor(sqrt(v)) exactly, then to nearest: v >= (c + 1/2)^2 = c^2 + c + 1/4
     * iff v - c^2 > c. With d = v - c^2 (a few units of 2 c from 0: one
     * product) each unit move is an addition: (c -/+ 1)^2 = c^2 -/+ (2 c -/+ 1). */
    uint32_t c = (uint32_t)est;
    const uint64_t cc = magcal_q31_umul_fast(c, c);
    int64_t d = (v >= cc) ? (int64_t)(v - cc) : -(int64_t)(cc - v);
    for (int i = 0; i < ISQRT_FIX_MAX && d < 0; ++i) {
        d += 2 * (int64_t)c - 1;
        --c;
    }
    for (int i = 0; i < ISQRT_FIX_MAX && c < UINT32_MAX && d >= 2 * (int64_t)c + 1; ++i) {
        d -= 2 * (int64_t)c + 1;
        ++c;
    }
    if (d > (int64_t)c && c < UINT32_MAX) {
        ++c;
    }
    return c;
}

/* Newton-Raphson for y = 1 / x, x = rn / 2^31 in [1/2, 1), y in Q30:
 * y0 = 48/17 - 32/17 x (|error| <= 1/17), y <- y (2 - x y); three steps
 * take the relative error below 2^-31, a final exact correction rounds.
 * y0 and the first step need 16 bits only (relative error 2^-8 after it):
 * products of 16-bit values, one 32-bit multiply each; the two others use
 * the exact 64-bit products.
 * No 64-bit division (a long software routine on cores without a divider). */
#define NR_C1_Q15 92521u /* 48/17 in Q15 */
#define NR_C2_Q15 61681u /* 32/17 in Q15 */
#define NR_TWO_Q30 ((uint64_t)2 << 30)
#define NR_X_Q15_SHIFT 16 /* rn (Q31) -> x in Q15, [2^14, 2^15) */
#define NR_Q15_SHIFT 15
#define NR_STEPS_FULL 2
#define NR_FIX_MAX 4

int magcal_q31_recip(uint32_t r, magcal_q31_recip_t *out)
{
    if (r == 0u) {
        return -1;
    }
    /* r * 2^e in [2^30, 2^31): e = 31 - bitlen(r) (-1 for r >= 2^31). */
    const int32_t e = (int32_t)(RECIP_NORM_BIT + 1) - (int32_t)magcal_q31_bitlen_inline(r);
    const uint32_t rn = (e >= 0) ? (r << e) : (r >> 1);
    /* 1 / r = 2^e / rn = (2^61 / rn) / 2^(61 - e); 2^61 / rn = y / 2^30 * 2^30 ... = y (Q30) */
    const uint32_t x15 = rn >> NR_X_Q15_SHIFT;
    const uint32_t y15 = NR_C1_Q15 - ((NR_C2_Q15 * x15) >> NR_Q15_SHIFT); /* Q15, below 2^16 */
    const uint32_t t30 = (uint32_t)NR_TWO_Q30 - y15 * x15;                /* 2 - x y0 in Q30 */
    const uint32_t y1 = y15 * (t30 >> NR_Q15_SHIFT);                      /* Q30, below 2^32 */
    uint64_t y = y1;
    for (int i = 0; i < NR_STEPS_FULL; ++i) {
        /* y < 2^32 and 2 - x y in (0, 2^31]: 32-bit factors */
        const uint64_t xy = magcal_q31_umul_fast((uint32_t)y, rn) >> 31; /* Q30, < 2^31 */
        y = magcal_q31_umul_fast((uint32_t)y, (uint32_t)(NR_TWO_Q30 - xy)) >> 30;
    }
    /* round: m rn closest to 2^61, i.e. |d| <= rn / 2 for d = 2^61 - m rn.
     * After the three steps |y - 2^61 / rn| < 2: at most NR_FIX_MAX unit moves,
     * each changing d by rn (one product, then additions). */
    uint64_t m = y;
    const int64_t half = (int64_t)(rn / 2u);
    int64_t d = ((int64_t)1 << RECIP_NUM_SHIFT) - (int64_t)magcal_q31_umul_fast((uint32_t)m, rn);
    /* a move towards [-rn / 2, rn / 2] never overshoots it (its width is rn) */
    for (int i = 0; i < NR_FIX_MAX && (d < -half || d > half); ++i) {
        if (d < 0) {
            --m;
            d += (int64_t)rn;
        } else {
            ++m;
            d -= (int64_t)rn;
        }
    }
    out->m = (uint32_t)m;
    out->e = e;
    return 0;
}

int32_t magcal_q31_div(int32_t t, const magcal_q31_recip_t *rc, int k)
{
    /* t 2^k / r = t m / 2^(61 - e - k) */
    /* |t| <= 2^31 and m <= 2^31: an unsigned 32-bit product and the sign */
    const uint64_t pm = magcal_q31_umul_fast((t < 0) ? (uint32_t)0u - (uint32_t)t : (uint32_t)t, rc->m);
    const int64_t p = (t < 0) ? -(int64_t)pm : (int64_t)pm;
    const int s = RECIP_NUM_SHIFT - (int)rc->e - k;
    if (s < 0) {
        /* |p| < 2^62: a left shift by -s overflows unless p is tiny */
        if (p == 0) {
            return 0;
        }
        if (s < -31 || (p > 0 ? p : -p) > (SAT_MAX >> (-s))) {
            return p > 0 ? INT32_MAX : INT32_MIN;
        }
        return magcal_q31_sat32(p * ((int64_t)1 << (-s)));
    }
    if (s > 62) {
        return 0;
    }
    return magcal_q31_rshift_sat32(p, s);
}

int magcal_q31_bitlen(uint32_t v)
{
    return magcal_q31_bitlen_inline(v);
}

int32_t magcal_q31_div64(int64_t t, const magcal_q31_recip_t *rc, int k)
{
    /* t 2^k = (t / 2^j) 2^(k + j): bring t into the int32 range. */
    /* smallest j with |t| / 2^j < 2^31: bit length of |t| >> 31, by halving */
    const uint64_t mag = (t < 0) ? (uint64_t)(-(t + 1)) : (uint64_t)t; /* |t| - (t < 0), no overflow */
    int j = magcal_q31_bitlen((uint32_t)(mag >> 31));
    int kk = k + j;
    if (kk > 62) {
        j -= kk - 62;
        kk = 62;
    }
    t = magcal_q31_rshift64(t, j);
    if (t > (int64_t)INT32_MAX || t < (int64_t)INT32_MIN) {
        return t > 0 ? INT32_MAX : INT32_MIN;
    }
    return magcal_q31_div((int32_t)t, rc, kk);
}

#define HALF_BITS 32

int64_t magcal_q31_mul64(int64_t a, int32_t b, int s)
{
    /* a = ah 2^32 + al, al in [0, 2^32): a b / 2^s = ah b / 2^(s-32) + al b / 2^s */
    const int64_t ah = a >> HALF_BITS;
    const uint64_t al = (uint64_t)a & 0xFFFFFFFFu;
    const int64_t hi = magcal_q31_lmul_fast((int32_t)ah, b); /* |ah| < 2^30 */
    const int64_t lo_abs =
        (int64_t)magcal_q31_umul_fast((uint32_t)(al >> 1), (b < 0) ? (uint32_t)0u - (uint32_t)b : (uint32_t)b);
    const int64_t lo = (b < 0) ? -lo_abs : lo_abs; /* al b / 2, |.| < 2^62 */
    const int64_t h =
        (s >= HALF_BITS) ? magcal_q31_rshift64(hi, s - HALF_BITS) : (int64_t)((uint64_t)hi << (HALF_BITS - s));
    return h + magcal_q31_rshift64(lo, s - 1);
}
