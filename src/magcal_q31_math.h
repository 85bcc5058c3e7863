/* SPDX-License-Identifier: Apache-2.0 */
/* Fixed-point primitives of the magcal_q31 filter (internal; tested by
 * test/q31/test_q31_math.c). Integer only. Every function saturates to
 * the int32 range instead of wrapping; shifts of negative values are
 * arithmetic (gcc, clang and every target compiler of the project). */
#ifndef MAGCAL_Q31_MATH_H
#define MAGCAL_Q31_MATH_H

#include <stdint.h>

/* The small primitives are inline: they sit in every inner loop, and a call
 * costs as much as the operation on cores without a 64-bit multiplier. */

/** The exact product of two uint32 as uint64 from 16-bit halves, for
 *  cores whose only multiply is 32 x 32 -> 32 (ARMv6-M: Cortex-M0/M0+):
 *  a = ah 2^16 + al, the low word is a b mod 2^32 (one multiply), the high
 *  word ah bh + (t >> 16) + (w >> 16) with t = (al bl >> 16) + ah bl and
 *  w = (t mod 2^16) + al bh (Hacker's Delight; every partial sum below
 *  2^32: (2^16 - 1)^2 + 2 (2^16 - 1) < 2^32). About 20 inline instructions
 *  instead of the 45 of a call to the compiler's 64 x 64 routine
 *  (__aeabi_lmul). Exact for every pair (test_q31_math). */
#define MAGCAL_Q31_HALF_MASK 0xFFFFu
#define MAGCAL_Q31_HALF_BITS 16
static inline uint64_t magcal_q31_umul_halves(uint32_t a, uint32_t b)
{
    const uint32_t al = a & MAGCAL_Q31_HALF_MASK;
    const uint32_t bl = b & MAGCAL_Q31_HALF_MASK;
    const uint32_t ah = a >> MAGCAL_Q31_HALF_BITS;
    const uint32_t bh = b >> MAGCAL_Q31_HALF_BITS;
    const uint32_t t = ((al * bl) >> MAGCAL_Q31_HALF_BITS) + ah * bl;
    const uint32_t w = (t & MAGCAL_Q31_HALF_MASK) + al * bh;
    const uint32_t hi = ah * bh + (t >> MAGCAL_Q31_HALF_BITS) + (w >> MAGCAL_Q31_HALF_BITS);
    return ((uint64_t)hi << 32) | (uint64_t)(a * b);
}

/** The exact product of two int32 from halves as above, ah and bh signed
 *  (the arithmetic shift a >> 16 = floor(a / 2^16), one instruction);
 *  |ah bl|, |al bh| <= 2^31 - 98,303, so t and w stay inside int32. */
static inline int64_t magcal_q31_lmul_halves(int32_t a, int32_t b)
{
    const uint32_t al = (uint32_t)a & MAGCAL_Q31_HALF_MASK;
    const uint32_t bl = (uint32_t)b & MAGCAL_Q31_HALF_MASK;
    const int32_t ah = a >> MAGCAL_Q31_HALF_BITS;
    const int32_t bh = b >> MAGCAL_Q31_HALF_BITS;
    const int32_t t = (int32_t)((al * bl) >> MAGCAL_Q31_HALF_BITS) + ah * (int32_t)bl;
    const int32_t w = (int32_t)((uint32_t)t & MAGCAL_Q31_HALF_MASK) + (int32_t)al * bh;
    const int32_t hi = ah * bh + (t >> MAGCAL_Q31_HALF_BITS) + (w >> MAGCAL_Q31_HALF_BITS);
    return (int64_t)(((uint64_t)(uint32_t)hi << 32) | (uint64_t)((uint32_t)a * (uint32_t)b));
}

/* Thumb-1 (ARMv6-M) has no widening multiply: the halves, inline in the
 * loops of the step (magcal_q31_lmul_fast) and called elsewhere (one copy
 * of the code; still cheaper than __aeabi_lmul). Elsewhere the compiler's
 * widening multiply (one instruction on most cores). */
int64_t magcal_q31_lmul_call(int32_t a, int32_t b);
uint64_t magcal_q31_umul_call(uint32_t a, uint32_t b);
#if defined(__ARM_ARCH_ISA_THUMB) && (__ARM_ARCH_ISA_THUMB == 1)
static inline int64_t magcal_q31_lmul_fast(int32_t a, int32_t b)
{
    return magcal_q31_lmul_halves(a, b);
}

static inline uint64_t magcal_q31_umul_fast(uint32_t a, uint32_t b)
{
    return magcal_q31_umul_halves(a, b);
}

static inline int64_t magcal_q31_lmul(int32_t a, int32_t b)
{
    return magcal_q31_lmul_call(a, b);
}

static inline uint64_t magcal_q31_umul(uint32_t a, uint32_t b)
{
    return magcal_q31_umul_call(a, b);
}
#else
static inline int64_t magcal_q31_lmul_fast(int32_t a, int32_t b)
{
    return (int64_t)a * (int64_t)b;
}

static inline uint64_t magcal_q31_umul_fast(uint32_t a, uint32_t b)
{
    return (uint64_t)a * (uint64_t)b;
}

static inline int64_t magcal_q31_lmul(int32_t a, int32_t b)
{
    return (int64_t)a * (int64_t)b;
}

static inline uint64_t magcal_q31_umul(uint32_t a, uint32_t b)
{
    return (uint64_t)a * (uint64_t)b;
}
#endif

/** A 64-bit sum kept as two words (hi, lo: the value hi 2^32 + lo, hi's
 *  bits read as two's complement): on 32-bit cores the compiler keeps the
 *  words of a running int64 sum in memory between products; as words they
 *  stay in registers. */
typedef struct {
    uint32_t lo;
    uint32_t hi;
} magcal_q31_acc_t;

/** acc += a b (exact). */
static inline void magcal_q31_acc_mac(magcal_q31_acc_t *acc, int32_t a, int32_t b)
{
    const uint64_t p = (uint64_t)magcal_q31_lmul_fast(a, b);
    const uint32_t pl = (uint32_t)(p & 0xFFFFFFFFu);
    const uint32_t ph = (uint32_t)(p >> 32);
    const uint32_t s = acc->lo + pl;
    acc->hi += ph + ((s < pl) ? 1u : 0u);
    acc->lo = s;
}

/** acc += round(a b / 2^16) (magcal_q31_rshift64 of the exact product). */
#define MAGCAL_Q31_R16_HALF 0x8000u
static inline void magcal_q31_acc_mac_r16(magcal_q31_acc_t *acc, int32_t a, int32_t b)
{
    const uint64_t p = (uint64_t)magcal_q31_lmul_fast(a, b);
    const uint32_t pl = (uint32_t)(p & 0xFFFFFFFFu) + MAGCAL_Q31_R16_HALF;
    const uint32_t ph = (uint32_t)(p >> 32) + ((pl < MAGCAL_Q31_R16_HALF) ? 1u : 0u);
    /* the arithmetic shift of (ph, pl) by 16 */
    const uint32_t rl = (pl >> MAGCAL_Q31_HALF_BITS) | (ph << MAGCAL_Q31_HALF_BITS);
    const uint32_t rh = (uint32_t)((int32_t)ph >> MAGCAL_Q31_HALF_BITS);
    const uint32_t s = acc->lo + rl;
    acc->hi += rh + ((s < rl) ? 1u : 0u);
    acc->lo = s;
}

/** The int64 value of acc. */
static inline int64_t magcal_q31_acc_value(const magcal_q31_acc_t *acc)
{
    return (int64_t)(((uint64_t)acc->hi << 32) | (uint64_t)acc->lo);
}

/** The int64 hi 2^32 + lo (hi read as two's complement) clamped to the
 *  int32 range: it fits iff hi is the sign extension of lo. */
static inline int magcal_q31_words_fit(uint32_t hi, uint32_t lo)
{
    /* cppcheck-suppress shiftTooManyBitsSigned ; arithmetic shift by 31 (see the top of this file) */
    return (int32_t)hi == ((int32_t)lo >> 31);
}

static inline int32_t magcal_q31_sat_words(uint32_t hi, uint32_t lo)
{
    return magcal_q31_words_fit(hi, lo) ? (int32_t)lo : (((int32_t)hi < 0) ? INT32_MIN : INT32_MAX);
}

/** int64 -> int32, clamped to [INT32_MIN, INT32_MAX]: v fits iff its high
 *  word is the sign extension of its low word (one comparison of words
 *  instead of two of 64-bit values on 32-bit cores). */
static inline int32_t magcal_q31_sat32(int64_t v)
{
    const int32_t lo = (int32_t)(uint32_t)((uint64_t)v & 0xFFFFFFFFu);
    const int32_t hi = (int32_t)(v >> 32);
    /* cppcheck-suppress shiftTooManyBitsSigned ; arithmetic shift by up to 31 (see the top of this file) */
    return (hi == (lo >> 31)) ? lo : ((hi < 0) ? INT32_MIN : INT32_MAX);
}

/** round(v / 2^s) for s in [0, 62] (halves towards plus infinity); the sum
 *  v + 2^(s-1) cannot overflow for the |v| < 2^62 the callers pass. */
static inline int64_t magcal_q31_rshift64(int64_t v, int s)
{
    if (s <= 0) {
        return v;
    }
    /* in 32-bit words (the compiler's 64-bit shift by a variable count
     * keeps its operands in memory on ARMv6-M) */
    uint32_t lo = (uint32_t)((uint64_t)v & 0xFFFFFFFFu);
    uint32_t hi = (uint32_t)((uint64_t)v >> 32);
    if (s <= 32) {
        const uint32_t h = 1u << (s - 1);
        lo += h;
        hi += ((lo < h) ? 1u : 0u);
    } else {
        hi += 1u << ((uint32_t)(s - 33) & 31u); /* s in [33, 62]: the mask changes nothing */
    }
    if (s < 32) {
        lo = (lo >> s) | (hi << (32 - s));
        /* cppcheck-suppress shiftTooManyBitsSigned ; arithmetic shift by up to 31 (see the top of this file) */
        hi = (uint32_t)((int32_t)hi >> s);
    } else {
        lo = (uint32_t)((int32_t)hi >> ((uint32_t)(s - 32) & 31u));
        /* cppcheck-suppress shiftTooManyBitsSigned ; arithmetic shift by up to 31 (see the top of this file) */
        hi = (uint32_t)((int32_t)hi >> 31);
    }
    return (int64_t)(((uint64_t)hi << 32) | (uint64_t)lo);
}

/** sat32(rshift64(v, s)) for s in [0, 62], |v| < 2^62, in 32-bit words:
 *  the rounding constant 2^(s-1) added to the word it falls in, the shift
 *  across the two words, the saturation test as in magcal_q31_sat32. */
#define MAGCAL_Q31_WORD_BITS 32
static inline int32_t magcal_q31_rshift_sat32(int64_t v, int s)
{
    uint32_t lo = (uint32_t)((uint64_t)v & 0xFFFFFFFFu);
    uint32_t hi = (uint32_t)((uint64_t)v >> MAGCAL_Q31_WORD_BITS);
    if (s > 0) {
        if (s <= MAGCAL_Q31_WORD_BITS) {
            const uint32_t h = 1u << (s - 1);
            lo += h;
            hi += ((lo < h) ? 1u : 0u);
        } else {
            hi += 1u << ((uint32_t)(s - MAGCAL_Q31_WORD_BITS - 1) & 31u);
        }
        if (s < MAGCAL_Q31_WORD_BITS) {
            lo = (lo >> s) | (hi << (MAGCAL_Q31_WORD_BITS - s));
            /* cppcheck-suppress shiftTooManyBitsSigned ; arithmetic shift by up to 31 (see the top of this file) */
            hi = (uint32_t)((int32_t)hi >> s);
        } else {
            lo = (uint32_t)((int32_t)hi >> ((uint32_t)(s - MAGCAL_Q31_WORD_BITS) & 31u));
            /* cppcheck-suppress shiftTooManyBitsSigned ; arithmetic shift by up to 31 (see the top of this file) */
            hi = (uint32_t)((int32_t)hi >> (MAGCAL_Q31_WORD_BITS - 1));
        }
    }
    const int32_t l = (int32_t)lo;
    const int32_t h = (int32_t)hi;
    /* cppcheck-suppress shiftTooManyBitsSigned ; arithmetic shift by up to 31 (see the top of this file) */
    return (h == (l >> (MAGCAL_Q31_WORD_BITS - 1))) ? l : ((h < 0) ? INT32_MIN : INT32_MAX);
}

/** sat32(round(a * b / 2^s)), s in [0, 62]: the product of a Qa and a Qb number in Q(a + b - s). */
static inline int32_t magcal_q31_mul(int32_t a, int32_t b, int s)
{
    return magcal_q31_rshift_sat32(magcal_q31_lmul(a, b), s);
}

/** sat32(a + b). */
static inline int32_t magcal_q31_add(int32_t a, int32_t b)
{
    return magcal_q31_sat32((int64_t)a + (int64_t)b);
}

/** round(sqrt(v)): the square root of a Q2m number in Qm (nearest, so
 *  repeated square roots, as in the Cholesky updates, carry no bias). */
uint32_t magcal_q31_isqrt64(uint64_t v);

/** Reciprocal of a positive integer r, kept as mantissa m in [2^30, 2^31]
 *  and shift e: 1 / r = m / 2^(61 - e). */
typedef struct {
    uint32_t m;
    int32_t e;
} magcal_q31_recip_t;

/** 0 and *out set if r > 0; -1 otherwise. m is 2^(61 - e) / r rounded to
 *  nearest (for r >= 2^31, of r with its lowest bit dropped: 2^-31 relative). */
int magcal_q31_recip(uint32_t r, magcal_q31_recip_t *out);

/** sat32(round(t * 2^k / r)) for the r of rc, k in [0, 62]: in the Q format
 *  of t plus k minus that of r. */
int32_t magcal_q31_div(int32_t t, const magcal_q31_recip_t *rc, int k);

/** Number of significant bits of v (0 for 0, 32 for v >= 2^31): a binary
 *  search of five unrolled steps (ARMv6-M has no count-leading-zeros). */
#define MAGCAL_Q31_BITLEN_16 16
#define MAGCAL_Q31_BITLEN_8 8
#define MAGCAL_Q31_BITLEN_4 4
#define MAGCAL_Q31_BITLEN_2 2
static inline int magcal_q31_bitlen_inline(uint32_t v)
{
    uint32_t x = v;
    int n = 0;
    if (x >= (1u << MAGCAL_Q31_BITLEN_16)) {
        x >>= MAGCAL_Q31_BITLEN_16;
        n += MAGCAL_Q31_BITLEN_16;
    }
    if (x >= (1u << MAGCAL_Q31_BITLEN_8)) {
        x >>= MAGCAL_Q31_BITLEN_8;
        n += MAGCAL_Q31_BITLEN_8;
    }
    if (x >= (1u << MAGCAL_Q31_BITLEN_4)) {
        x >>= MAGCAL_Q31_BITLEN_4;
        n += MAGCAL_Q31_BITLEN_4;
    }
    if (x >= (1u << MAGCAL_Q31_BITLEN_2)) {
        x >>= MAGCAL_Q31_BITLEN_2;
        n += MAGCAL_Q31_BITLEN_2;
    }
    /* x < 4: one more bit for 2 and 3, one for 1 */
    return n + ((x >= 2u) ? 2 : (int)x);
}
int magcal_q31_bitlen(uint32_t v);

/** As magcal_q31_div for an int64 t (any magnitude below 2^62). */
int32_t magcal_q31_div64(int64_t t, const magcal_q31_recip_t *rc, int k);

/** round(a * b / 2^s) for |a| < 2^62, s in [1, 62], without the 96-bit
 *  product (a is split in 32-bit halves); the caller keeps the result
 *  below 2^62 (for s < 32 this needs |a b| < 2^(62 + s)). */
int64_t magcal_q31_mul64(int64_t a, int32_t b, int s);

#endif
