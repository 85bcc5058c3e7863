/* SPDX-License-Identifier: Apache-2.0 */
/* The number text of estimates.csv and residuals.csv (host_sim/common/hs_fmt.h)
 * is printf's, character for character:
 *   - hs_fmt_g / hs_fmt_f against snprintf "%.*g" / "%.*f" on edge values
 *     (0, -0, denormals, DBL_MIN, DBL_MAX, 1e300, NaN, infinities, exact
 *     ties such as 2.5 and 1234565, the neighbours of powers of ten and of
 *     the 6-digit rounding boundaries) and on random values of every kind
 *     (any bit pattern, every decade from 1e-30 to 1e40, binary fractions
 *     that are exact decimal ties), at the precisions the files use and at
 *     random ones; so the text also parses back to the same double;
 *   - a row of estimates.csv and of residuals.csv against the fprintf
 *     formats they had (copied here), on random estimates;
 *   - --every in residuals.csv: rows 0, N, 2N, ... and the last;
 *   - the reader's number parser (hs_csv_fast_double) gives strtod's double,
 *     to the bit, whenever it answers, on the text of random values in the
 *     formats logs use and on random digit strings, and answers for the
 *     fields of a generated log. */
#include <float.h>
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>

#include "hs_csv.h"
#include "hs_fmt.h"
#include "hs_replay.h"
#include "hs_vec.h"
#include "rt_util.h"

#define N_RANDOM 40000
#define SEED 0x5eed18u

/* splitmix64: a fixed sequence of 64-bit words */
static uint64_t next_u64(uint64_t *s)
{
    uint64_t z = (*s += 0x9e3779b97f4a7c15ull);
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ull;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebull;
    return z ^ (z >> 31);
}

static double uniform(uint64_t *s)
{
    return (double)(next_u64(s) >> 11) * 0x1.0p-53;
}

static double from_bits(uint64_t b)
{
    double x;
    memcpy(&x, &b, sizeof x);
    return x;
}

static long n_checked;

/* hs_fmt_g and hs_fmt_f at prec against snprintf (fails with the value). */
static void check_g(double x, int prec)
{
    char want[HS_FMT_MAX], got[HS_FMT_MAX];
    snprintf(want, sizeof want, "%.*g", prec, x);
    const size_t n = hs_fmt_g(got, x, prec);
    if (strcmp(want, got) != 0 || n != strlen(want)) {
        fprintf(stderr, "%%.%dg of %a: printf '%s', hs_fmt_g '%s'\n", prec, x, want, got);
        fail();
    }
    ++n_checked;
}

static void check_f(double x, int prec)
{
    char want[HS_FMT_MAX], got[HS_FMT_MAX];
    snprintf(want, sizeof want, "%.*f", prec, x);
    const size_t n = hs_fmt_f(got, x, prec);
    if (strcmp(want, got) != 0 || n != strlen(want)) {
        fprintf(stderr, "%%.%df of %a: printf '%s', hs_fmt_f '%s'\n", prec, x, want, got);
        fail();
    }
    ++n_checked;
}

/* Every precision of both, and of the value negated. */
static void check_all(double x)
{
    for (int s = 0; s < 2; ++s) {
        const double v = s ? -x : x;
        for (int p = 1; p <= HS_FMT_G_MAX_PREC; ++p) {
            check_g(v, p);
        }
        for (int p = 0; p <= HS_FMT_F_MAX_PREC; ++p) {
            check_f(v, p);
        }
    }
}

/* The precisions of the CSV files and one random precision of each kind. */
static void check_some(double x, uint64_t *s)
{
    check_g(x, HS_CSV_EST_DIGITS);
    check_g(x, HS_CSV_RES_DIGITS);
    check_f(x, HS_CSV_TIME_DECIMALS);
    check_f(x, HS_CSV_FIELD_DECIMALS);
    check_g(x, 1 + (int)(next_u64(s) % HS_FMT_G_MAX_PREC));
    check_f(x, (int)(next_u64(s) % (HS_FMT_F_MAX_PREC + 1)));
}

static void test_edge_values(void **state)
{
    (void)state;
    const double edge[] = {0.0,
                           1.0,
                           0.5,
                           1.5,
                           2.5,
                           0.125,
                           0.375,
                           1234565.0,
                           123456.5,
                           9999995.0,
                           999999.5,
                           99999.95,
                           9.999995,
                           0.00001,
                           0.0001,
                           0.000099999949999,
                           1e-5,
                           1e15,
                           1e16,
                           1e17,
                           1e21,
                           1e22,
                           1e23,
                           1e27,
                           1e28,
                           1e300,
                           DBL_MAX,
                           DBL_MIN,
                           DBL_MIN / 2,
                           4.9406564584124654e-324,
                           2.2250738585072009e-308,
                           DBL_EPSILON,
                           4503599627370496.0,
                           4503599627370495.5,
                           9007199254740993.0,
                           (double)INFINITY,
                           (double)NAN,
                           0.1,
                           0.2,
                           0.3,
                           1.0 / 3.0,
                           2.0 / 3.0,
                           acos(-1.0),
                           51831.0005,
                           18288.0625,
                           86399.9999995,
                           1000000.0,
                           999999.9999995};
    for (size_t k = 0; k < sizeof edge / sizeof edge[0]; ++k) {
        check_all(edge[k]);
    }
    /* a NaN with its sign bit set */
    check_all(-(double)NAN);
    /* powers of ten and their neighbours, 1e-320 to 1e300 */
    for (int e = -320; e <= 300; ++e) {
        const double p = pow(10.0, e);
        check_all(p);
        check_all(nextafter(p, 0.0));
        check_all(nextafter(p, (double)INFINITY));
    }
    /* the boundaries of the rounding to d digits: (10^d - 0.5) 10^e and neighbours */
    for (int d = 1; d <= HS_FMT_G_MAX_PREC; ++d) {
        for (int e = -25; e <= 30; ++e) {
            const double b = (pow(10.0, d) - 0.5) * pow(10.0, e - d);
            check_all(b);
            check_all(nextafter(b, 0.0));
            check_all(nextafter(b, (double)INFINITY));
        }
    }
    assert_true(n_checked > 0);
}

static void test_random_values(void **state)
{
    (void)state;
    uint64_t s = SEED;
    for (int k = 0; k < N_RANDOM; ++k) {
        /* any bit pattern: NaNs, infinities, denormals, every exponent */
        check_some(from_bits(next_u64(&s)), &s);
        /* every decade from 1e-30 to 1e40, either sign */
        const double m = 1.0 + 9.0 * uniform(&s);
        const double x = m * pow(10.0, (double)((int)(next_u64(&s) % 71u) - 30));
        check_some((next_u64(&s) & 1u) ? -x : x, &s);
        /* binary fractions k / 2^j: exact decimal ties for %.*f and %.*g */
        const double t = (double)(next_u64(&s) % 2000000000u) / (double)(1u << (next_u64(&s) % 12u));
        check_some(t, &s);
        /* values like those of the files: fields, biases, D, sigmas, times */
        check_some(60000.0 * (uniform(&s) - 0.5), &s);
        check_some(0.05 * (uniform(&s) - 0.5), &s);
        check_some(1e-7 * uniform(&s), &s);
        check_some(floor(1e6 * uniform(&s)) + 1e-6 * floor(1e6 * uniform(&s)), &s);
    }
}

static void test_long(void **state)
{
    (void)state;
    const long v[] = {0, 1, -1, 9, 10, 99, 100, 123456789, -987654321, LONG_MAX, LONG_MIN, LONG_MIN + 1};
    for (size_t k = 0; k < sizeof v / sizeof v[0]; ++k) {
        char want[32], got[32];
        snprintf(want, sizeof want, "%ld", v[k]);
        assert_int_equal(hs_fmt_long(got, v[k]), strlen(want));
        assert_string_equal(got, want);
    }
}

/* ---- rows: the fprintf formats the files had --------------------------- */

static void ref_fields(FILE *f, const magcal_real_t b[3], const magcal_real_t d[6], const magcal_real_t k[3][3])
{
    for (int i = 0; i < 3; ++i) {
        fprintf(f, ",%.6g", (double)b[i]);
    }
    for (int i = 0; i < 6; ++i) {
        fprintf(f, ",%.6g", (double)d[i]);
    }
    for (int i = 0; i < 9; ++i) {
        fprintf(f, ",%.6g", (double)k[i / 3][i % 3]);
    }
}

static void ref_estimate_row(FILE *f, const hs_log_row_t *row, magcal_status_t st, const magcal_estimate_t *e,
                             const magcal_result_t *r, double norm_innov)
{
    fprintf(f, "%.6f,%ld,%s,%d", row->t_s, row->line, magcal_status_str(st), st == MAGCAL_OK);
    ref_fields(f, e->bias_nT, e->D, e->K_nT);
    ref_fields(f, e->bias_sigma_nT, e->D_sigma, e->K_sigma_nT);
    if (isnan(norm_innov)) {
        fprintf(f, ",,,");
    } else {
        fprintf(f, ",%.6g,%.6g,%.6g", norm_innov, (double)r->nis, (double)r->innovation_nT);
    }
    if (r->flags & MAGCAL_FLAG_CAL_VALID) {
        double b[3] = {(double)r->b_cal_nT[0], (double)r->b_cal_nT[1], (double)r->b_cal_nT[2]};
        fprintf(f, ",%.3f", hs_norm3(b));
    } else {
        fprintf(f, ",");
    }
    fprintf(f, ",%.3f\n", row->href_nT);
}

static void ref_residual_row(FILE *f, const hs_replay_point_t *p)
{
    fprintf(f, "%.6f,%s,%d,%d,%.3f,", p->t_s, magcal_status_str((magcal_status_t)p->status), p->valid,
            p->status == MAGCAL_OK, p->href_nT);
    const double v[4] = {p->raw_nT, p->online_nT, p->final_nT, p->norm_innov};
    for (int i = 0; i < 4; ++i) {
        if (isfinite(v[i])) {
            fprintf(f, "%.4g", v[i]);
        }
        fputc(',', f);
    }
    fprintf(f, "%d\n", p->flagged);
}

/* A value as the filter might give it: mostly ordinary, sometimes 0, -0,
 * tiny, huge, NaN or infinite. */
static double wild(uint64_t *s, double scale)
{
    switch (next_u64(s) % 16u) {
    case 0: return 0.0;
    case 1: return -0.0;
    case 2: return (double)NAN;
    case 3: return (next_u64(s) & 1u) ? (double)INFINITY : -(double)INFINITY;
    case 4: return from_bits(next_u64(s));
    case 5: return scale * 1e-12 * (uniform(s) - 0.5);
    default: return scale * (uniform(s) - 0.5);
    }
}

static char *file_text(FILE *f)
{
    const long n = ftell(f);
    assert_true(n >= 0);
    char *t = malloc((size_t)n + 1);
    assert_non_null(t);
    rewind(f);
    assert_int_equal(fread(t, 1, (size_t)n, f), (size_t)n);
    t[n] = '\0';
    return t;
}

static void test_estimate_rows(void **state)
{
    (void)state;
    uint64_t s = SEED + 1u;
    FILE *a = tmpfile(), *b = tmpfile();
    assert_non_null(a);
    assert_non_null(b);
    const magcal_status_t sts[] = {MAGCAL_OK, MAGCAL_REJ_B_NONFINITE, MAGCAL_REJ_OUTLIER};
    for (int k = 0; k < 20000; ++k) {
        hs_log_row_t row;
        memset(&row, 0, sizeof row);
        row.t_s = (k % 50 == 0) ? wild(&s, 1e7) : 1e6 * uniform(&s);
        row.line = (long)(next_u64(&s) % 10000000u) - (k % 97 == 0 ? 5000000 : 0);
        row.href_nT = (k % 50 == 1) ? wild(&s, 1e5) : 20000.0 + 40000.0 * uniform(&s);
        magcal_estimate_t e;
        magcal_result_t r;
        memset(&e, 0, sizeof e);
        memset(&r, 0, sizeof r);
        for (int i = 0; i < 3; ++i) {
            e.bias_nT[i] = (magcal_real_t)wild(&s, 1e4);
            e.bias_sigma_nT[i] = (magcal_real_t)fabs(wild(&s, 1e3));
            r.b_cal_nT[i] = (magcal_real_t)wild(&s, 1e5);
            for (int j = 0; j < 3; ++j) {
                e.K_nT[i][j] = (magcal_real_t)wild(&s, 1e3);
                e.K_sigma_nT[i][j] = (magcal_real_t)fabs(wild(&s, 1e2));
            }
        }
        for (int i = 0; i < 6; ++i) {
            e.D[i] = (magcal_real_t)wild(&s, 0.1);
            e.D_sigma[i] = (magcal_real_t)fabs(wild(&s, 0.01));
        }
        r.nis = (magcal_real_t)fabs(wild(&s, 50.0));
        r.innovation_nT = (magcal_real_t)wild(&s, 1e3);
        r.flags = (next_u64(&s) & 1u) ? MAGCAL_FLAG_CAL_VALID : 0u;
        const double ni = (k % 7 == 0) ? (double)NAN : wild(&s, 10.0);
        const magcal_status_t st = sts[next_u64(&s) % 3u];
        ref_estimate_row(a, &row, st, &e, &r, ni);
        hs_replay_write_estimate_row(b, &row, st, &e, &r, ni);
    }
    char *ta = file_text(a), *tb = file_text(b);
    assert_true(strlen(ta) > 20000u * 100u);
    assert_string_equal(ta, tb);
    free(ta);
    free(tb);
    fclose(a);
    fclose(b);
}

#define N_POINTS 1001

static void random_points(hs_replay_point_t *pts, size_t n)
{
    uint64_t s = SEED + 2u;
    for (size_t k = 0; k < n; ++k) {
        hs_replay_point_t *p = &pts[k];
        memset(p, 0, sizeof *p);
        p->t_s = 0.5 * (double)k + 1e-3 * uniform(&s);
        p->status = (k % 5 == 0) ? (int)MAGCAL_REJ_OUTLIER : (int)MAGCAL_OK;
        p->valid = k % 5 != 0;
        p->href_nT = 20000.0 + 40000.0 * uniform(&s);
        p->raw_nT = wild(&s, 5000.0);
        p->online_nT = wild(&s, 500.0);
        p->final_nT = wild(&s, 300.0);
        p->norm_innov = wild(&s, 6.0);
        p->flagged = k % 11 == 0;
    }
}

/* residuals.csv: every row as fprintf wrote it; with every = 7 the rows
 * 0, 7, ..., 994 and the last (1000), the same text. */
static void test_residual_rows_and_every(void **state)
{
    (void)state;
    hs_replay_point_t *pts = malloc(N_POINTS * sizeof *pts);
    assert_non_null(pts);
    random_points(pts, N_POINTS);
    hs_store_t st;
    hs_store_memory(&st, pts, N_POINTS, sizeof *pts);
    const char *path = rt_path(rt_tmpdir(), "residuals.csv");
    for (int pass = 0; pass < 2; ++pass) {
        const long every = pass ? 7 : 1;
        assert_int_equal(hs_replay_write_residuals_every(path, &st, every), 0);
        FILE *ref = tmpfile();
        assert_non_null(ref);
        fprintf(ref, "t_s,status,valid,used,href_nT,raw_nT,online_nT,final_nT,norm_innovation,flagged\n");
        size_t rows = 0;
        for (size_t k = 0; k < N_POINTS; ++k) {
            if (k % (size_t)every == 0 || k + 1 == N_POINTS) {
                ref_residual_row(ref, &pts[k]);
                ++rows;
            }
        }
        assert_int_equal(rows, pass ? 1000 / 7 + 1 + 1 : N_POINTS);
        char *want = file_text(ref);
        FILE *got_f = fopen(path, "r");
        assert_non_null(got_f);
        assert_int_equal(fseek(got_f, 0, SEEK_END), 0);
        char *got = file_text(got_f);
        assert_string_equal(got, want);
        free(want);
        free(got);
        fclose(got_f);
        fclose(ref);
    }
    hs_store_close(&st);
    free(pts);
}

/* strtod's double, to the bit, when the fast parser answers; 1 if it did. */
static int check_parse(const char *text)
{
    double fast = 0.0;
    if (!hs_csv_fast_double(text, &fast)) {
        return 0;
    }
    char *end = NULL;
    const double ref = strtod(text, &end);
    assert_true(*end == '\0');
    uint64_t a, b;
    memcpy(&a, &fast, sizeof a);
    memcpy(&b, &ref, sizeof b);
    if (a != b) {
        fail_msg("'%s': fast %.17g, strtod %.17g", text, fast, ref);
    }
    return 1;
}

static void test_parse_numbers(void **state)
{
    (void)state;
    /* the fields of a generated log: the fast path takes every one */
    static const char *const usual[] = {"0.000000",    "20970.0000", "-6190.0000", "21388.9174",  "-34.69863107",
                                        "500.000000",  "-0.0000",    "1e-5",       "+3.5E+2",     "0",
                                        "12345678901", ".5",         "5.",         "-0.000000001"};
    for (size_t i = 0; i < sizeof usual / sizeof usual[0]; ++i) {
        assert_true(check_parse(usual[i]));
    }
    /* left to strtod: more digits or a larger exponent than the exact
     * path holds, or text that is not a plain decimal */
    static const char *const other[] = {"",
                                        "-",
                                        ".",
                                        "e5",
                                        "1e",
                                        "1e+",
                                        " 1",
                                        "1 ",
                                        "nan",
                                        "inf",
                                        "0x1p3",
                                        "1.2.3",
                                        "12345678901234567890",
                                        "9007199254740993",
                                        "1e23",
                                        "1e-23",
                                        "1.5e400",
                                        "--1",
                                        "1,5"};
    for (size_t i = 0; i < sizeof other / sizeof other[0]; ++i) {
        double v;
        assert_false(hs_csv_fast_double(other[i], &v));
    }
    uint64_t s = SEED;
    static const char *const formats[] = {"%.4f", "%.6f", "%.8f", "%.3f", "%.10g", "%.15g", "%.17g", "%.6e", "%g"};
    char text[64];
    int fast = 0, tried = 0;
    for (int k = 0; k < N_RANDOM; ++k) {
        const double m = 1.0 + 9.0 * uniform(&s);
        double x = m * pow(10.0, (double)((int)(next_u64(&s) % 41u) - 20));
        x = (next_u64(&s) & 1u) ? -x : x;
        for (size_t f = 0; f < sizeof formats / sizeof formats[0]; ++f) {
            snprintf(text, sizeof text, formats[f], x);
            fast += check_parse(text);
            tried++;
        }
        /* random digit strings: up to 22 digits, a point anywhere, an exponent */
        const int nd = 1 + (int)(next_u64(&s) % 22u);
        const int point = (int)(next_u64(&s) % (uint64_t)(nd + 1));
        int n = 0;
        for (int i = 0; i < nd; ++i) {
            if (i == point) {
                text[n++] = '.';
            }
            text[n++] = (char)('0' + (int)(next_u64(&s) % 10u));
        }
        if (next_u64(&s) & 1u) {
            n += snprintf(text + n, sizeof text - (size_t)n, "e%d", (int)(next_u64(&s) % 61u) - 30);
        }
        text[n] = '\0';
        fast += check_parse(text);
        tried++;
    }
    /* most of them take the fast path (the test would be empty otherwise) */
    assert_true(fast > tried / 2);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_edge_values),
        cmocka_unit_test(test_random_values),
        cmocka_unit_test(test_long),
        cmocka_unit_test(test_estimate_rows),
        cmocka_unit_test(test_residual_rows_and_every),
        cmocka_unit_test(test_parse_numbers),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
