/* SPDX-License-Identifier: Apache-2.0 */
/* Shared helpers of the fuzz harnesses (test/fuzz) and of their regression
 * replay (test/reliability): a reader that turns fuzz bytes into values, a
 * failure message buffer and a Cholesky test in double.
 *
 * Every harness is a function
 *     int fz_<name>_run(const uint8_t *data, size_t size, fz_fail_t *fail)
 * returning 0 when every invariant held, 1 with fail->msg set otherwise.
 * The libFuzzer entry point (compiled with -DFZ_LIBFUZZER) aborts on 1, so
 * an invariant failure is a crash with a reproducer like any other. */
#ifndef FZ_UTIL_H
#define FZ_UTIL_H

#include <math.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

typedef struct {
    char msg[512];
} fz_fail_t;

/* Record the first failure; returns 1 so that a check reads
 * `if (bad) return fz_fail(f, "...")`. */
#if defined(__GNUC__)
__attribute__((format(printf, 2, 3)))
#endif
static inline int fz_fail(fz_fail_t *f, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(f->msg, sizeof f->msg, fmt, ap);
    va_end(ap);
    return 1;
}

/* Consumes the input from the front; past the end every read gives 0. */
typedef struct {
    const uint8_t *p;
    size_t n;
    size_t pos;
} fz_reader_t;

static inline void fz_reader_init(fz_reader_t *r, const uint8_t *p, size_t n)
{
    r->p = p;
    r->n = n;
    r->pos = 0;
}

static inline size_t fz_left(const fz_reader_t *r)
{
    return r->n - r->pos;
}

static inline uint8_t fz_u8(fz_reader_t *r)
{
    return (r->pos < r->n) ? r->p[r->pos++] : (uint8_t)0;
}

static inline uint16_t fz_u16(fz_reader_t *r)
{
    uint16_t v = fz_u8(r);
    return (uint16_t)(v | (uint16_t)(fz_u8(r) << 8));
}

static inline uint64_t fz_u64(fz_reader_t *r)
{
    uint64_t v = 0;
    for (int i = 0; i < 8; ++i) {
        v |= (uint64_t)fz_u8(r) << (8 * i);
    }
    return v;
}

/* Any double bit pattern (NaN, infinities, denormals included). */
static inline double fz_raw_double(fz_reader_t *r)
{
    uint64_t u = fz_u64(r);
    double d;
    memcpy(&d, &u, sizeof d);
    return d;
}

/* A uniform value in [lo, hi] from 16 bits. */
static inline double fz_unit(fz_reader_t *r, double lo, double hi)
{
    return lo + (hi - lo) * (double)fz_u16(r) / 65535.0;
}

/* Cholesky of the symmetric n x n row-major matrix a (lower triangle read),
 * in double. Returns 0 if every pivot is finite and positive, else the
 * 1-based index of the first bad pivot. */
static inline int fz_cholesky_pd(const double *a, int n, double *work)
{
    for (int j = 0; j < n; ++j) {
        double d = a[j * n + j];
        for (int k = 0; k < j; ++k) {
            d -= work[j * n + k] * work[j * n + k];
        }
        if (!(d > 0.0) || !isfinite(d)) {
            return j + 1;
        }
        const double l = sqrt(d);
        work[j * n + j] = l;
        for (int i = j + 1; i < n; ++i) {
            double s = a[i * n + j];
            for (int k = 0; k < j; ++k) {
                s -= work[i * n + k] * work[j * n + k];
            }
            work[i * n + j] = s / l;
        }
    }
    return 0;
}

#endif /* FZ_UTIL_H */
