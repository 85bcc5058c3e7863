/* SPDX-License-Identifier: Apache-2.0 */
/* hs_fmt: fast number text for host_sim's large CSV outputs (host code).
 *
 * hs_fmt_g and hs_fmt_f write exactly the characters snprintf would for
 * "%.*g" and "%.*f" (glibc: correctly rounded, ties to even), at about a
 * tenth of its cost: the value is scaled by an exact power of ten (one
 * rounding), and the rounding to the printed digits is taken from it only
 * where that one rounding cannot have changed it; the rare value near a
 * tie, and values outside the scaled range (below about 1e-17 or above
 * 1e27 for %g, NaN, infinities, denormals), go to snprintf itself. So a
 * file written through them is the file fprintf would have written, byte
 * for byte (test/replay/test_fmt.c checks it over many random and edge
 * values).
 *
 * hs_out_t collects text in a caller's buffer and hands it to the FILE with
 * one fwrite whenever it fills (or at hs_out_flush), instead of one fprintf
 * per field; a failed write is remembered (err), not retried. */
#ifndef HS_FMT_H
#define HS_FMT_H

#include <stddef.h>
#include <stdio.h>

/* Longest text of hs_fmt_g / hs_fmt_f at the precisions below, terminator
 * included ("%.9f" of -DBL_MAX: sign, 309 digits, point, 9 digits). */
#define HS_FMT_MAX 328
/* Precisions served: %g 1..HS_FMT_G_MAX_PREC, %f 0..HS_FMT_F_MAX_PREC. */
#define HS_FMT_G_MAX_PREC 15
#define HS_FMT_F_MAX_PREC 9

/* The text of snprintf(buf, HS_FMT_MAX, "%.*g", prec, x) in buf (NUL
 * terminated, at least HS_FMT_MAX bytes); returns its length. */
size_t hs_fmt_g(char *buf, double x, int prec);
/* The same for "%.*f". */
size_t hs_fmt_f(char *buf, double x, int prec);
/* The decimal text of a long ("%ld"). */
size_t hs_fmt_long(char *buf, long v);

typedef struct {
    FILE *f;
    char *buf;
    size_t cap; /* at least 2 * HS_FMT_MAX */
    size_t n;
    int err;    /* an fwrite failed */
} hs_out_t;

void hs_out_init(hs_out_t *o, FILE *f, char *buf, size_t cap);
/* Write what is collected. 0, or -1 if any write so far failed. */
int hs_out_flush(hs_out_t *o);
void hs_out_str(hs_out_t *o, const char *s);

/* One character, a number: inline, they are called for every field. */
static inline void hs_out_char(hs_out_t *o, char c)
{
    if (o->n >= o->cap) {
        (void)hs_out_flush(o);
    }
    o->buf[o->n++] = c;
}

static inline void hs_out_room(hs_out_t *o)
{
    if (o->cap - o->n < HS_FMT_MAX) {
        (void)hs_out_flush(o);
    }
}

static inline void hs_out_g(hs_out_t *o, double x, int prec)
{
    hs_out_room(o);
    o->n += hs_fmt_g(o->buf + o->n, x, prec);
}

static inline void hs_out_f(hs_out_t *o, double x, int prec)
{
    hs_out_room(o);
    o->n += hs_fmt_f(o->buf + o->n, x, prec);
}

static inline void hs_out_long(hs_out_t *o, long v)
{
    hs_out_room(o);
    o->n += hs_fmt_long(o->buf + o->n, v);
}

#endif /* HS_FMT_H */
