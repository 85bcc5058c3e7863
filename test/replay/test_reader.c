/* SPDX-License-Identifier: Apache-2.0 */
#define _POSIX_C_SOURCE 200809L
/* The CSV log reader of host_sim replay: format, mapping, scaling, axes and
 * every kind of bad input. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>

#include "hs_log.h"
#include "rt_util.h"

typedef struct {
    hs_log_t log;
    hs_log_status_t st;
    char *diag; /* the diagnostics printed */
} read_t;

/* Write text to a log file named name in a fresh folder, read it. */
static void read_text(const char *name, const char *text, const hs_log_options_t *opt,
                      read_t *r)
{
    const char *path = rt_path(rt_tmpdir(), name);
    assert_int_equal(rt_write_file(path, text), 0);
    hs_log_options_t dflt;
    hs_log_options_default(&dflt);
    FILE *diag = tmpfile();
    assert_non_null(diag);
    r->st = hs_log_read(path, opt ? opt : &dflt, &r->log, diag);
    long n = ftell(diag);
    r->diag = calloc((size_t)n + 1, 1);
    rewind(diag);
    size_t got = fread(r->diag, 1, (size_t)n, diag);
    r->diag[got] = '\0';
    fclose(diag);
}

static void done(read_t *r)
{
    hs_log_free(&r->log);
    free(r->diag);
}

static void test_good_log(void **state)
{
    (void)state;
    read_t r;
    /* comments, blank lines, columns out of order, an unknown column, CRLF,
     * blanks around fields */
    read_text("good.csv",
              "# a comment before the header\n"
              "\n"
              "extra, href ,bz,by,bx,t,uz,uy,ux,href_sigma_nT\r\n"
              "foo,40000,300,-200,100,0.5,0.3,0.2,0.1,150\r\n"
              "# comment between rows\n"
              "bar, 41000 ,301,-201,101,1.5,-0.3,-0.2,-0.1,\r\n",
              NULL, &r);
    assert_int_equal(r.st, HS_LOG_OK);
    assert_int_equal(r.log.n, 2);
    assert_true(r.log.have_duty);
    assert_true(r.log.have_href_sigma);
    assert_false(r.log.ref_from_igrf);
    assert_int_equal(r.log.bad_total, 0);
    const hs_log_row_t *a = &r.log.rows[0], *b = &r.log.rows[1];
    assert_int_equal(a->line, 4);
    assert_int_equal(b->line, 6);
    assert_true(a->t_us == 500000);
    assert_true(b->t_us == 1500000);
    assert_true(a->b_nT[0] == 100 && a->b_nT[1] == -200 && a->b_nT[2] == 300);
    assert_true(a->duty[0] == 0.1 && a->duty[1] == 0.2 && a->duty[2] == 0.3);
    assert_true(b->duty[0] == -0.1);
    assert_true(a->href_nT == 40000 && b->href_nT == 41000);
    assert_true(a->href_sigma_nT == 150);
    assert_true(b->href_sigma_nT == 0); /* empty: the configured sigma applies */
    done(&r);
}

/* A UTF-8 byte-order mark (spreadsheet export) before the header is ignored. */
static void test_byte_order_mark(void **state)
{
    (void)state;
    read_t r;
    read_text("bom.csv", "\xEF\xBB\xBFt,bx,by,bz,href\n0,1,2,3,40000\n", NULL, &r);
    assert_int_equal(r.st, HS_LOG_OK);
    assert_int_equal(r.log.n, 1);
    done(&r);
}

static void test_missing_samples_kept(void **state)
{
    (void)state;
    read_t r;
    read_text("missing.csv",
              "t,bx,by,bz,href\n"
              "0,1,2,3,40000\n"
              "1,,2,3,40000\n"
              "2,1,nan,3,40000\n"
              "3,1,2,NaN,40000\n",
              NULL, &r);
    assert_int_equal(r.st, HS_LOG_OK);
    assert_int_equal(r.log.n, 4);
    assert_int_equal(r.log.missing, 3);
    assert_int_equal(r.log.bad_total, 0);
    assert_true(isnan(r.log.rows[1].b_nT[0]));
    assert_true(isnan(r.log.rows[2].b_nT[1]));
    assert_true(isnan(r.log.rows[3].b_nT[2]));
    assert_false(r.log.have_duty);
    done(&r);
}

/* Every malformed line is skipped, counted by kind and reported with the
 * file name and its line number; the lines around it are kept. */
static void test_bad_lines_skipped_and_counted(void **state)
{
    (void)state;
    read_t r;
    read_text("bad.csv",
              "t,bx,by,bz,href\n"     /* 1 */
              "0,1,2,3,40000\n"       /* 2 good */
              "1,1,2,3\n"             /* 3 too few fields */
              "2,1,2,3,40000,7\n"     /* 4 too many */
              "3,1,abc,3,40000\n"     /* 5 text */
              "nan,1,2,3,40000\n"     /* 6 NaN time */
              "7,1,2,3,\n"            /* 7 empty href */
              "8,1e12,2,3,40000\n"    /* 8 absurd field */
              "9,1,2,3,-5\n"          /* 9 absurd href */
              "-1,1,2,3,40000\n"      /* 10 time backwards */
              "10,1,2,3,40000\n"      /* 11 good */
              "10,1,2,3,40000\n"      /* 12 time repeated */
              "11,1,2,3,4e4x\n"       /* 13 text */
              "12,1,2,3,40000\n",     /* 14 good */
              NULL, &r);
    assert_int_equal(r.st, HS_LOG_OK);
    assert_int_equal(r.log.n, 3);
    assert_int_equal(r.log.rows[0].line, 2);
    assert_int_equal(r.log.rows[1].line, 11);
    assert_int_equal(r.log.rows[2].line, 14);
    assert_int_equal(r.log.bad[HS_BAD_FIELDS], 2);
    assert_int_equal(r.log.bad[HS_BAD_NUMBER], 2);
    assert_int_equal(r.log.bad[HS_BAD_NAN], 2);
    assert_int_equal(r.log.bad[HS_BAD_ABSURD], 2);
    assert_int_equal(r.log.bad[HS_BAD_TIME], 2);
    assert_int_equal(r.log.bad_total, 10);
    assert_int_equal(r.log.first_bad_line[HS_BAD_FIELDS], 3);
    assert_int_equal(r.log.first_bad_line[HS_BAD_TIME], 10);
    /* messages name the file and the line */
    assert_non_null(strstr(r.diag, "bad.csv:3: 4 fields where the header has 5"));
    assert_non_null(strstr(r.diag, "bad.csv:5: column 'by': 'abc' is not a number"));
    assert_non_null(strstr(r.diag, "bad.csv:6: column 't': NaN"));
    assert_non_null(strstr(r.diag, "bad.csv:7: column 'href': empty"));
    assert_non_null(strstr(r.diag, "bad.csv:8: column 'bx': absurd value"));
    assert_non_null(strstr(r.diag, "bad.csv:10: time -1.000000 s is not after the previous line's 0.000000 s"));
    done(&r);
}

static void test_missing_required_column(void **state)
{
    (void)state;
    read_t r;
    read_text("nobz.csv", "t,bx,by,href\n0,1,2,40000\n", NULL, &r);
    assert_int_equal(r.st, HS_LOG_ERR_COLUMN);
    assert_int_equal(r.log.n, 0);
    assert_non_null(strstr(r.diag, "nobz.csv: required column 'bz' not in the header"));
    done(&r);

    read_text("notime.csv", "bx,by,bz,href\n1,2,3,40000\n", NULL, &r);
    assert_int_equal(r.st, HS_LOG_ERR_COLUMN);
    assert_non_null(strstr(r.diag, "'t'"));
    done(&r);

    read_text("noref.csv", "t,bx,by,bz\n0,1,2,3\n", NULL, &r);
    assert_int_equal(r.st, HS_LOG_ERR_COLUMN);
    assert_non_null(strstr(r.diag, "no reference"));
    done(&r);

    read_text("halfduty.csv", "t,bx,by,bz,href,ux,uy\n0,1,2,3,40000,0,0\n", NULL, &r);
    assert_int_equal(r.st, HS_LOG_ERR_COLUMN);
    assert_non_null(strstr(r.diag, "'uz'"));
    done(&r);

    /* mapped to a name that the file does not have */
    hs_log_options_t opt;
    hs_log_options_default(&opt);
    opt.names[HS_COL_BX] = "mag1X";
    read_text("mapped.csv", "t,bx,by,bz,href\n0,1,2,3,40000\n", &opt, &r);
    assert_int_equal(r.st, HS_LOG_ERR_COLUMN);
    assert_non_null(strstr(r.diag, "'mag1X' (mapped from bx)"));
    done(&r);
}

static void test_empty_and_not_csv(void **state)
{
    (void)state;
    read_t r;
    read_text("empty.csv", "", NULL, &r);
    assert_int_equal(r.st, HS_LOG_ERR_EMPTY);
    assert_non_null(strstr(r.diag, "empty.csv: empty log"));
    done(&r);

    read_text("comments.csv", "# only\n# comments\n\n", NULL, &r);
    assert_int_equal(r.st, HS_LOG_ERR_EMPTY);
    done(&r);

    read_text("prose.txt", "This is a text file, not a log at all.\nIt has words.\n", NULL, &r);
    assert_int_equal(r.st, HS_LOG_ERR_COLUMN); /* comma-separated but no known column */
    done(&r);

    read_text("words.txt", "hello world\n1 2 3\n", NULL, &r);
    assert_int_equal(r.st, HS_LOG_ERR_NOT_CSV);
    assert_non_null(strstr(r.diag, "words.txt:1: not a CSV log"));
    done(&r);

    /* binary content (a PNG signature and NUL bytes) */
    const char *path = rt_path(rt_tmpdir(), "image.png");
    FILE *f = fopen(path, "wb");
    assert_non_null(f);
    static const unsigned char png[] = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n', 0, 0, 0, 13};
    fwrite(png, 1, sizeof png, f);
    fclose(f);
    hs_log_options_t opt;
    hs_log_options_default(&opt);
    hs_log_t log;
    FILE *diag = tmpfile();
    assert_int_equal(hs_log_read(path, &opt, &log, diag), HS_LOG_ERR_NOT_CSV);
    hs_log_free(&log);
    fclose(diag);

    assert_int_equal(hs_log_read("/nonexistent/x.csv", &opt, &log, NULL), HS_LOG_ERR_OPEN);
    hs_log_free(&log);
}

/* A foreign log: other column names, raw counts, duty counts, another axis order. */
static void test_mapping_scale_axes(void **state)
{
    (void)state;
    hs_log_options_t opt;
    hs_log_options_default(&opt);
    opt.names[HS_COL_T] = "time_s";
    opt.names[HS_COL_BX] = "mag1X";
    opt.names[HS_COL_BY] = "mag1Y";
    opt.names[HS_COL_BZ] = "mag1Z";
    opt.names[HS_COL_UX] = "pwmX";
    opt.names[HS_COL_UY] = "pwmY";
    opt.names[HS_COL_UZ] = "pwmZ";
    opt.names[HS_COL_HREF] = "igrfNorm";
    opt.names[HS_COL_HREF_SIGMA] = "igrfSigma";
    opt.b_scale = 50.0;
    opt.duty_scale = 1.0 / 4000.0;
    assert_int_equal(hs_log_parse_axes("-y,x,z", opt.b_axis, opt.b_sign), 0);
    assert_int_equal(hs_log_parse_axes("z,-x,y", opt.u_axis, opt.u_sign), 0);
    read_t r;
    read_text("foreign.csv",
              "MAG1x,mag1y,mag1z,pwmx,pwmy,pwmz,time_s,igrfNorm,igrfSigma,href\n"
              "10,-20,30,1000,-2000,4000,100,42000,120,1\n",
              &opt, &r);
    assert_int_equal(r.st, HS_LOG_OK);
    assert_int_equal(r.log.n, 1);
    const hs_log_row_t *a = &r.log.rows[0];
    /* sensor x = -file y, y = file x, z = file z; times 50 nT per count */
    assert_true(a->b_nT[0] == 1000.0 && a->b_nT[1] == 500.0 && a->b_nT[2] == 1500.0);
    /* coil x = file z, y = -file x, z = file y; divided by 4000 */
    assert_true(a->duty[0] == 1.0 && a->duty[1] == -0.25 && a->duty[2] == -0.5);
    assert_true(a->href_nT == 42000.0); /* the mapped column, not the one named href */
    assert_true(a->href_sigma_nT == 120.0);
    assert_true(a->t_us == 100000000);
    done(&r);
}

static void test_axes_parser(void **state)
{
    (void)state;
    int ax[3], sg[3];
    assert_int_equal(hs_log_parse_axes("x,y,z", ax, sg), 0);
    assert_true(ax[0] == 0 && ax[1] == 1 && ax[2] == 2 && sg[0] == 1);
    assert_int_equal(hs_log_parse_axes("-Z, +x, -y", ax, sg), 0);
    assert_true(ax[0] == 2 && sg[0] == -1 && ax[1] == 0 && sg[1] == 1 && ax[2] == 1 && sg[2] == -1);
    assert_int_equal(hs_log_parse_axes("x,x,z", ax, sg), -1);
    assert_int_equal(hs_log_parse_axes("x,y", ax, sg), -1);
    assert_int_equal(hs_log_parse_axes("x,y,z,x", ax, sg), -1);
    assert_int_equal(hs_log_parse_axes("a,b,c", ax, sg), -1);
}

static void test_utc_time(void **state)
{
    (void)state;
    double u, y;
    assert_int_equal(hs_log_parse_utc("1970-01-02T00:00:01Z", &u, &y), 0);
    assert_true(u == 86401.0);
    assert_int_equal(hs_log_parse_utc("2017-06-23T07:02:55.000Z", &u, &y), 0);
    assert_true(fabs(u - 1498201375.0) < 1e-6); /* the name of the skCube raw data archive */
    assert_true(y > 2017.47 && y < 2017.48);
    assert_int_equal(hs_log_parse_utc("2024-02-29 12:00:00", &u, &y), 0);
    assert_int_equal(hs_log_parse_utc("2023-02-29T12:00:00Z", &u, &y), -1);
    assert_int_equal(hs_log_parse_utc("yesterday", &u, &y), -1);

    read_t r;
    read_text("utc.csv",
              "utc,bx,by,bz,href\n"
              "2025-01-01T00:00:00Z,1,2,3,40000\n"
              "2025-01-01T00:00:01.5Z,1,2,3,40000\n"
              "not a time,1,2,3,40000\n"
              "2025-01-01T00:00:01Z,1,2,3,40000\n"
              "2025-01-01T00:01:00Z,1,2,3,40000\n",
              NULL, &r);
    assert_int_equal(r.st, HS_LOG_OK);
    assert_true(r.log.time_from_utc);
    assert_int_equal(r.log.n, 3);
    assert_true(r.log.rows[0].t_us == 0);
    assert_true(r.log.rows[1].t_us == 1500000);
    assert_true(r.log.rows[2].t_us == 60000000);
    assert_int_equal(r.log.bad[HS_BAD_UTC], 1);
    assert_int_equal(r.log.bad[HS_BAD_TIME], 1);
    assert_non_null(strstr(r.diag, "utc.csv:4: column 'utc'"));
    done(&r);
}

/* Reference from the position with IGRF-14 (always built into host_sim). */
static void test_igrf_reference(void **state)
{
    (void)state;
    read_t r;
    read_text("pos.csv",
              "t,bx,by,bz,lat,lon,alt,utc\n"
              "0,1,2,3,0,0,500,2025-01-01T00:00:00Z\n"
              "1,1,2,3,80,10,500,2025-01-01T00:00:01Z\n"
              "2,1,2,3,95,10,500,2025-01-01T00:00:02Z\n",
              NULL, &r);
    assert_int_equal(r.st, HS_LOG_OK);
    assert_true(r.log.ref_from_igrf);
    assert_int_equal(r.log.n, 2);
    assert_int_equal(r.log.bad[HS_BAD_ABSURD], 1); /* latitude 95 */
    double h0 = 0.0, h1 = 0.0;
    assert_int_equal(hs_ref_igrf(2025.0, 0, 0, 500, &h0), 0);
    assert_int_equal(hs_ref_igrf(2025.0, 80, 10, 500, &h1), 0);
    assert_true(fabs(r.log.rows[0].href_nT - h0) < 1.0);
    assert_true(fabs(r.log.rows[1].href_nT - h1) < 1.0);
    /* at 500 km the field is about 20,000-30,000 nT at the equator off the
     * anomaly and about 45,000-55,000 nT near the poles */
    assert_true(h0 > 18000 && h0 < 35000);
    assert_true(h1 > 40000 && h1 < 60000);
    done(&r);
}

/* Messages stop after max_messages lines; counting goes on. */
static void test_message_limit(void **state)
{
    (void)state;
    char text[4096] = "t,bx,by,bz,href\n";
    for (int i = 0; i < 50; ++i) {
        strcat(text, "x,1,2,3,40000\n");
    }
    strcat(text, "100,1,2,3,40000\n");
    hs_log_options_t opt;
    hs_log_options_default(&opt);
    opt.max_messages = 5;
    read_t r;
    read_text("many.csv", text, &opt, &r);
    assert_int_equal(r.st, HS_LOG_OK);
    assert_int_equal(r.log.n, 1);
    assert_int_equal(r.log.bad[HS_BAD_NUMBER], 50);
    int lines = 0;
    for (const char *p = r.diag; *p; ++p) {
        lines += (*p == '\n');
    }
    assert_int_equal(lines, 6); /* five messages and the notice */
    done(&r);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_good_log),
        cmocka_unit_test(test_byte_order_mark),
        cmocka_unit_test(test_missing_samples_kept),
        cmocka_unit_test(test_bad_lines_skipped_and_counted),
        cmocka_unit_test(test_missing_required_column),
        cmocka_unit_test(test_empty_and_not_csv),
        cmocka_unit_test(test_mapping_scale_axes),
        cmocka_unit_test(test_axes_parser),
        cmocka_unit_test(test_utc_time),
        cmocka_unit_test(test_igrf_reference),
        cmocka_unit_test(test_message_limit),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
