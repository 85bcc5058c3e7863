/* SPDX-License-Identifier: Apache-2.0 */
/* hs_fmt: fast number text that is exactly printf's (see hs_fmt.h). */
#include "hs_fmt.h"

#include <float.h>
#include <math.h>
#include <stdint.h>
#include <string.h>

/* 10^k is exact in binary64 up to k = 22. */
#define HS_POW10_EXACT 22
static const double pow10_tab[HS_POW10_EXACT + 1] = {1e0,  1e1,  1e2,  1e3,  1e4,  1e5,  1e6,  1e7,
                                                      1e8,  1e9,  1e10, 1e11, 1e12, 1e13, 1e14, 1e15,
                                                      1e16, 1e17, 1e18, 1e19, 1e20, 1e21, 1e22};

/* Below 2^52 the fraction y - floor(y) is exact and floor(y) fits in 64 bits. */
#define HS_SCALED_MAX 4503599627370496.0
/* A scaled value y = |x| * 10^k (or |x| / 10^k) carries one rounding, at
 * most 2^-53 y away from the exact product. A fraction closer to one half
 * than this share of y might lie on the other side of it exactly: such a
 * value is left to snprintf (2^-50, eight times the bound). */
#define HS_TIE_MARGIN 8.8817841970012523e-16
/* log10(2) ~ HS_LOG10_2_NUM / 2^HS_LOG10_2_SHIFT (to 1e-6, so the
 * product is floor(b log10 2) or one below it for |b| < 1100). */
#define HS_LOG10_2_NUM 315653
#define HS_LOG10_2_SHIFT 20
/* binary64: 52 stored mantissa bits, an 11-bit exponent biased by 1023 */
#define HS_MANT_BITS 52
#define HS_EXP_MASK 0x7ffu
#define HS_EXP_BIAS 1023
/* Steps of the exponent search: one for the estimate from the binary
 * exponent, one for a carry of the rounding (999999.7 -> 1e+06), one spare. */
#define HS_EXP_STEPS 4

static size_t fallback_g(char *buf, double x, int prec)
{
    const int n = snprintf(buf, HS_FMT_MAX, "%.*g", prec, x);
    return n < 0 ? 0 : (n >= HS_FMT_MAX ? HS_FMT_MAX - 1 : (size_t)n);
}

static size_t fallback_f(char *buf, double x, int prec)
{
    const int n = snprintf(buf, HS_FMT_MAX, "%.*f", prec, x);
    return n < 0 ? 0 : (n >= HS_FMT_MAX ? HS_FMT_MAX - 1 : (size_t)n);
}

/* About floor(b log10(2)), in integers; the exponent search corrects it. */
static int floor_log10_pow2(int b)
{
    const long t = (long)b * HS_LOG10_2_NUM;
    /* floor division by 2^HS_LOG10_2_SHIFT, also for negative t */
    const long d = 1L << HS_LOG10_2_SHIFT;
    return (int)(t >= 0 ? t / d : -((-t + d - 1) / d));
}

/* The integer nearest to the exact value behind y, when y's own rounding
 * cannot have moved it across a half; 0, or -1 for snprintf to decide. */
static int round_scaled(double y, uint64_t *r)
{
    if (!(y < HS_SCALED_MAX)) {
        return -1;
    }
    /* y >= 0: the conversion truncates, which is floor */
    const uint64_t fl = (uint64_t)y;
    const double fr = y - (double)fl;
    if (fabs(fr - 0.5) <= y * HS_TIE_MARGIN) {
        return -1;
    }
    *r = fl + (fr > 0.5 ? 1u : 0u);
    return 0;
}

/* "00" "01" ... "99": two digits per division */
static const char two_digits[201] = "00010203040506070809101112131415161718192021222324252627282930313233343536373839"
                                    "40414243444546474849505152535455565758596061626364656667686970717273747576777879"
                                    "8081828384858687888990919293949596979899";

/* The n decimal digits of v, zero-padded; below 2^32 (the usual case:
 * up to 9 digits) in 32-bit arithmetic, which is cheaper. */
static void digits(char *d, uint64_t v, int n)
{
    int i = n;
    while (i >= 2 && v > UINT32_MAX) {
        const unsigned q = (unsigned)(v % 100u);
        v /= 100u;
        i -= 2;
        d[i] = two_digits[2u * q];
        d[i + 1] = two_digits[2u * q + 1u];
    }
    uint32_t w = (uint32_t)v;
    while (i >= 2) {
        const uint32_t q = w % 100u;
        w /= 100u;
        i -= 2;
        d[i] = two_digits[2u * q];
        d[i + 1] = two_digits[2u * q + 1u];
    }
    if (i == 1) {
        d[0] = (char)('0' + (int)(w % 10u));
    }
}

static char *put_uint(char *p, uint64_t v)
{
    char tmp[24];
    int n = 0;
    do {
        tmp[n++] = (char)('0' + (int)(v % 10u));
        v /= 10u;
    } while (v != 0u);
    while (n > 0) {
        *p++ = tmp[--n];
    }
    return p;
}

/* x = r * 10^(e - prec + 1) with r of exactly prec digits, printed as %g
 * prints it: style e when the exponent e is below -4 or not below prec,
 * else style f; trailing zeros and a bare point dropped. */
static char *put_g(char *p, uint64_t r, int e, int prec)
{
    char d[HS_FMT_G_MAX_PREC];
    digits(d, r, prec);
    int last = prec - 1;
    if (e < -4 || e >= prec) {
        while (last > 0 && d[last] == '0') {
            --last;
        }
        *p++ = d[0];
        if (last > 0) {
            *p++ = '.';
            for (int i = 1; i <= last; ++i) {
                *p++ = d[i];
            }
        }
        *p++ = 'e';
        *p++ = e < 0 ? '-' : '+';
        const unsigned ae = (unsigned)(e < 0 ? -e : e);
        if (ae < 10u) {
            *p++ = '0';
        }
        return put_uint(p, ae);
    }
    if (e >= 0) {
        for (int i = 0; i <= e; ++i) {
            *p++ = d[i];
        }
        while (last > e && d[last] == '0') {
            --last;
        }
        if (last > e) {
            *p++ = '.';
            for (int i = e + 1; i <= last; ++i) {
                *p++ = d[i];
            }
        }
        return p;
    }
    *p++ = '0';
    *p++ = '.';
    for (int i = 0; i < -e - 1; ++i) {
        *p++ = '0';
    }
    while (last > 0 && d[last] == '0') {
        --last;
    }
    for (int i = 0; i <= last; ++i) {
        *p++ = d[i];
    }
    return p;
}

size_t hs_fmt_g(char *buf, double x, int prec)
{
    if (prec < 1 || prec > HS_FMT_G_MAX_PREC || !isfinite(x) || (x != 0.0 && fabs(x) < DBL_MIN)) {
        return fallback_g(buf, x, prec);
    }
    char *p = buf;
    if (signbit(x)) {
        *p++ = '-';
    }
    if (x == 0.0) {
        *p++ = '0';
        *p = '\0';
        return (size_t)(p - buf);
    }
    const double a = fabs(x);
    /* a in [2^b, 2^(b+1)) (b from the exponent bits of a normal number):
     * its decimal exponent is floor(b log10(2)) or one more */
    uint64_t bits;
    memcpy(&bits, &a, sizeof bits);
    const int b = (int)((bits >> HS_MANT_BITS) & HS_EXP_MASK) - HS_EXP_BIAS;
    int e = floor_log10_pow2(b);
    const uint64_t lo = (uint64_t)pow10_tab[prec - 1];
    const uint64_t hi = (uint64_t)pow10_tab[prec];
    uint64_t r = 0;
    int found = 0;
    /* the prec significant digits: r = round(a / 10^(e - prec + 1)) in [10^(prec-1), 10^prec) */
    for (int step = 0; step < HS_EXP_STEPS && !found; ++step) {
        const int k = prec - 1 - e;
        double y;
        if (k >= 0 && k <= HS_POW10_EXACT) {
            y = a * pow10_tab[k];
        } else if (k < 0 && -k <= HS_POW10_EXACT) {
            y = a / pow10_tab[-k];
        } else {
            break;
        }
        if (round_scaled(y, &r) != 0) {
            break;
        }
        if (r >= hi) {
            ++e;
        } else if (r < lo) {
            --e;
        } else {
            found = 1;
        }
    }
    if (!found) {
        return fallback_g(buf, x, prec);
    }
    p = put_g(p, r, e, prec);
    *p = '\0';
    return (size_t)(p - buf);
}

size_t hs_fmt_f(char *buf, double x, int prec)
{
    if (prec < 0 || prec > HS_FMT_F_MAX_PREC || !isfinite(x)) {
        return fallback_f(buf, x, prec);
    }
    uint64_t r = 0;
    /* round(|x| * 10^prec): the integer and the prec decimals */
    if (round_scaled(fabs(x) * pow10_tab[prec], &r) != 0) {
        return fallback_f(buf, x, prec);
    }
    char *p = buf;
    if (signbit(x)) {
        *p++ = '-';
    }
    const uint64_t scale = (uint64_t)pow10_tab[prec];
    p = put_uint(p, r / scale);
    if (prec > 0) {
        *p++ = '.';
        digits(p, r % scale, prec);
        p += prec;
    }
    *p = '\0';
    return (size_t)(p - buf);
}

size_t hs_fmt_long(char *buf, long v)
{
    char *p = buf;
    /* the magnitude in unsigned arithmetic: LONG_MIN has no positive long */
    unsigned long m = (unsigned long)v;
    if (v < 0) {
        *p++ = '-';
        m = 0ul - m;
    }
    p = put_uint(p, (uint64_t)m);
    *p = '\0';
    return (size_t)(p - buf);
}

/* ---- the buffered writer ------------------------------------------------ */

void hs_out_init(hs_out_t *o, FILE *f, char *buf, size_t cap)
{
    o->f = f;
    o->buf = buf;
    o->cap = cap;
    o->n = 0;
    o->err = 0;
}

int hs_out_flush(hs_out_t *o)
{
    if (o->n > 0 && fwrite(o->buf, 1, o->n, o->f) != o->n) {
        o->err = 1;
    }
    o->n = 0;
    return o->err ? -1 : 0;
}

void hs_out_str(hs_out_t *o, const char *s)
{
    const size_t len = strlen(s);
    if (o->cap - o->n < len) {
        (void)hs_out_flush(o);
    }
    if (len > o->cap) {
        if (fwrite(s, 1, len, o->f) != len) {
            o->err = 1;
        }
        return;
    }
    memcpy(o->buf + o->n, s, len);
    o->n += len;
}
