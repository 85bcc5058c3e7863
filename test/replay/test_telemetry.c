/* SPDX-License-Identifier: Apache-2.0 */
#define _POSIX_C_SOURCE 200809L
/* Telemetry as it comes (issue 19), at the reader: RFC 4180 quoting, ';'
 * and tab separators, units in the header, the missing-column message,
 * Unix / GPS / --epoch times, ECEF (km, m) and ECI positions, the duty log
 * merged by time with its maximum age, --from/--to/--where/--decimate, and
 * standard input and gzip. */
#include <fcntl.h>
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cmocka.h>

#include "hs_filter.h"
#include "hs_log.h"
#include "hs_orbit.h"
#include "hs_time.h"
#include "rt_util.h"
#include "magcal/magcal_igrf.h"

typedef struct {
    hs_log_t log;
    hs_log_status_t st;
    char *diag;
} read_t;

static void read_path(const char *path, const hs_log_options_t *opt, read_t *r)
{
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

static const char *write_text(const char *name, const char *text)
{
    const char *path = rt_path(rt_tmpdir(), name);
    assert_int_equal(rt_write_file(path, text), 0);
    return path;
}

static void read_text(const char *name, const char *text, const hs_log_options_t *opt, read_t *r)
{
    read_path(write_text(name, text), opt, r);
}

static void done(read_t *r)
{
    hs_log_free(&r->log);
    free(r->diag);
}

static void test_quoting_separators_units(void **state)
{
    (void)state;
    read_t r;
    /* quoted header and fields, a separator, a quote and a line end inside
     * quotes, units in brackets, ';' */
    read_text("semi.csv",
              "# exported; with \"one quote\n"
              "\"t [s]\";\"bx [nT]\";\"by [nT]\";\"bz [nT]\";\"href [nT]\";\"note\"\n"
              "\"0.5\";\"100\";\"-200\";\"300\";\"40000\";\"a;b \"\"c\"\"\"\n"
              "1.5;101;-201;301;41000;\"two\nlines\"\n"
              "2.5 ; 102 ; -202 ; 302 ; 42000 ; plain\n",
              NULL, &r);
    assert_int_equal(r.st, HS_LOG_OK);
    assert_int_equal(r.log.n, 3);
    assert_int_equal(r.log.bad_total, 0);
    assert_true(r.log.sep == ';');
    assert_true(r.log.rows[0].b_nT[1] == -200 && r.log.rows[2].href_nT == 42000);
    assert_int_equal(r.log.rows[2].line, 6); /* the quoted line end counts as a line */
    done(&r);

    read_text("tab.tsv", "t\tbx\tby\tbz\thref\n0\t1\t2\t3\t40000\n1\t4\t5\t6\t40000\n", NULL, &r);
    assert_int_equal(r.st, HS_LOG_OK);
    assert_int_equal(r.log.n, 2);
    assert_true(r.log.sep == '\t' && r.log.rows[1].b_nT[2] == 6);
    done(&r);

    /* a quote inside an unquoted header field is text: the header is sized
     * as it is split (a fuzz finding: they disagreed, a heap overflow) */
    read_text("midquote.csv", "t,b\"x,by,bz,href\n0,1,2,3,40000\n", NULL, &r);
    assert_int_equal(r.st, HS_LOG_ERR_NOT_CSV); /* the odd quote took the next line into the header */
    done(&r);
    read_text("midquote2.csv", "t,b\"x\",by,bz,href\n0,1,2,3,40000\n", NULL, &r);
    assert_int_equal(r.st, HS_LOG_ERR_COLUMN);
    assert_non_null(strstr(r.diag, "the header has: t, b\"x\", by, bz, href"));
    done(&r);

    /* --sep forces a separator: ';' inside a comma file is then data */
    hs_log_options_t opt;
    hs_log_options_default(&opt);
    opt.sep = ',';
    read_text("forced.csv", "t,bx,by,bz,href,note\n0,1,2,3,40000,x;y;z\n", &opt, &r);
    assert_int_equal(r.st, HS_LOG_OK);
    assert_int_equal(r.log.n, 1);
    done(&r);
}

static void test_missing_column_lists_header(void **state)
{
    (void)state;
    read_t r;
    read_text("nobz.csv", "time,bx [nT],by [nT],Bz,href\n0,1,2,3,40000\n", NULL, &r);
    assert_int_equal(r.st, HS_LOG_ERR_COLUMN);
    assert_non_null(strstr(r.diag, "required column 't' not in the header (nor 'utc', 'unix' or 'gps')"));
    assert_non_null(strstr(r.diag, "the header has: time, bx, by, Bz, href"));
    done(&r);
}

static void test_gps_unix_epoch(void **state)
{
    (void)state;
    double u;
    /* 2017-01-01T00:00:00Z, 18 leap seconds after the GPS epoch */
    assert_int_equal(hs_parse_utc("2017-01-01T00:00:00Z", &u), 0);
    assert_true(hs_unix_to_gps(u) == u - 315964800.0 + 18.0);
    double back;
    assert_int_equal(hs_gps_to_unix(hs_unix_to_gps(u), &back), 0);
    assert_true(back == u);
    /* the second before it: 17 */
    assert_true(hs_unix_to_gps(u - 1.0) == u - 1.0 - 315964800.0 + 17.0);
    assert_int_equal(hs_gps_to_unix(hs_unix_to_gps(u - 1.0), &back), 0);
    assert_true(back == u - 1.0);
    assert_int_equal(hs_gps_to_unix(0.0, &back), 0);
    assert_true(back == 315964800.0);

    read_t r;
    read_text("gps.csv", "gps,bx,by,bz,href\n1167264018.0,1,2,3,40000\n1167264018.5,1,2,3,40000\n", NULL, &r);
    assert_int_equal(r.st, HS_LOG_OK);
    assert_int_equal(r.log.time_source, HS_TIME_GPS);
    assert_true(r.log.rows[0].unix_s == u && r.log.rows[1].t_s == 0.5);
    done(&r);

    /* t with --epoch; utc wins over unix when both exist */
    hs_log_options_t opt;
    hs_log_options_default(&opt);
    opt.epoch_unix = u;
    read_text("epoch.csv", "t,bx,by,bz,href\n10,1,2,3,40000\n", &opt, &r);
    assert_int_equal(r.st, HS_LOG_OK);
    assert_int_equal(r.log.time_source, HS_TIME_EPOCH);
    assert_true(r.log.rows[0].unix_s == u + 10.0 && r.log.rows[0].t_s == 10.0);
    done(&r);
    read_text("both.csv", "unix,utc,bx,by,bz,href\n5,2017-01-01T00:00:00Z,1,2,3,40000\n", NULL, &r);
    assert_int_equal(r.log.time_source, HS_TIME_UTC);
    assert_true(r.log.rows[0].unix_s == u);
    done(&r);
}

static void test_ecef_eci_positions(void **state)
{
    (void)state;
    const double lat = 51.5, lon = -20.25, alt = 550.0;
    double u, year;
    assert_int_equal(hs_log_parse_utc("2025-06-01T12:00:00Z", &u, &year), 0);
    magcal_igrf_field_t g;
    assert_int_equal(magcal_igrf_geodetic(year, lat, lon, alt, MAGCAL_IGRF_MAX_DEGREE, &g), MAGCAL_IGRF_OK);
    /* WGS84 geodetic -> ECEF */
    const double d = 3.14159265358979323846 / 180.0, f = 1.0 / 298.257223563, e2 = f * (2.0 - f);
    const double n = 6378.137 / sqrt(1.0 - e2 * sin(lat * d) * sin(lat * d));
    const double r[3] = {(n + alt) * cos(lat * d) * cos(lon * d), (n + alt) * cos(lat * d) * sin(lon * d),
                         (n * (1.0 - e2) + alt) * sin(lat * d)};
    double eci[3];
    hs_ecef_to_inertial(hs_gmst_rad(u), r, eci);
    char text[1024];
    snprintf(text, sizeof text,
             "utc,bx,by,bz,ecef_x [m],ecef_y [m],ecef_z [m]\n2025-06-01T12:00:00Z,1,2,3,%.4f,%.4f,%.4f\n",
             r[0] * 1e3, r[1] * 1e3, r[2] * 1e3);
    read_t a, b, c;
    read_text("ecef_m.csv", text, NULL, &a);
    snprintf(text, sizeof text, "utc,bx,by,bz,ecef_x,ecef_y,ecef_z\n2025-06-01T12:00:00Z,1,2,3,%.7f,%.7f,%.7f\n",
             r[0], r[1], r[2]);
    read_text("ecef_km.csv", text, NULL, &b);
    snprintf(text, sizeof text, "utc,bx,by,bz,eci_x,eci_y,eci_z\n2025-06-01T12:00:00Z,1,2,3,%.7f,%.7f,%.7f\n",
             eci[0], eci[1], eci[2]);
    read_text("eci_km.csv", text, NULL, &c);
    assert_int_equal(a.st, HS_LOG_OK);
    assert_int_equal(b.st, HS_LOG_OK);
    assert_int_equal(c.st, HS_LOG_OK);
    assert_int_equal(a.log.pos_source, HS_POS_ECEF);
    assert_true(a.log.pos_unit_km == 1e-3 && b.log.pos_unit_km == 1.0);
    assert_int_equal(c.log.pos_source, HS_POS_ECI);
    printf("  |H| geodetic %.6f, ECEF m %.6f, ECEF km %.6f, ECI %.6f nT\n", g.f_nT, a.log.rows[0].href_nT,
           b.log.rows[0].href_nT, c.log.rows[0].href_nT);
    assert_true(fabs(a.log.rows[0].href_nT - g.f_nT) < 1e-3);
    assert_true(fabs(b.log.rows[0].href_nT - g.f_nT) < 1e-3);
    assert_true(fabs(c.log.rows[0].href_nT - g.f_nT) < 1e-3);
    /* a wrong rotation (no GMST) would move the point by thousands of km */
    snprintf(text, sizeof text, "utc,bx,by,bz,eci_x,eci_y,eci_z\n2025-06-01T12:00:00Z,1,2,3,%.7f,%.7f,%.7f\n",
             r[0], r[1], r[2]);
    read_t w;
    read_text("eci_wrong.csv", text, NULL, &w);
    assert_true(fabs(w.log.rows[0].href_nT - g.f_nT) > 100.0);
    done(&a);
    done(&b);
    done(&c);
    done(&w);
}

static void test_duty_log_merge(void **state)
{
    (void)state;
    const char *duty = write_text("duty.csv", "# event-driven\nt,ux,uy,uz\n1.0,0.1,0.2,0.3\n3.0,-0.5,0,0.5\n");
    hs_log_options_t opt;
    hs_log_options_default(&opt);
    opt.duty_path = duty;
    opt.duty_max_age_s = 5.0;
    read_t r;
    read_text("mag.csv", "t,bx,by,bz,href\n0.5,1,2,3,40000\n1.0,1,2,3,40000\n2.9,1,2,3,40000\n"
                         "3.0,1,2,3,40000\n7.9,1,2,3,40000\n8.1,1,2,3,40000\n",
              &opt, &r);
    assert_int_equal(r.st, HS_LOG_OK);
    assert_int_equal(r.log.n, 6);
    assert_true(r.log.have_duty);
    const hs_log_row_t *x = r.log.rows;
    assert_true(isnan(x[0].duty[0]));                          /* before the first duty row */
    assert_true(x[1].duty[0] == 0.1 && x[1].duty[2] == 0.3);   /* at it */
    assert_true(x[2].duty[1] == 0.2);                          /* held */
    assert_true(x[3].duty[0] == -0.5);                         /* the next */
    assert_true(x[4].duty[2] == 0.5);                          /* 4.9 s old: held */
    assert_true(isnan(x[5].duty[0]));                          /* 5.1 s old: unknown */
    assert_int_equal(r.log.duty_rows, 2);
    assert_int_equal(r.log.duty_unknown, 2);
    done(&r);

    /* no shared time: the magnetometer on utc, the duties on t only */
    read_text("mag_utc.csv", "utc,bx,by,bz,href\n2025-01-01T00:00:00Z,1,2,3,40000\n", &opt, &r);
    assert_int_equal(r.st, HS_LOG_ERR_COLUMN);
    assert_non_null(strstr(r.diag, "share no time"));
    done(&r);
    /* a duty file without uz */
    opt.duty_path = write_text("duty_bad.csv", "t,ux,uy\n1,0,0\n");
    read_text("mag2.csv", "t,bx,by,bz,href\n0.5,1,2,3,40000\n", &opt, &r);
    assert_int_equal(r.st, HS_LOG_ERR_COLUMN);
    assert_non_null(strstr(r.diag, "the header has: t, ux, uy"));
    done(&r);
}

static void test_row_filters(void **state)
{
    (void)state;
    const char *text = "utc,bx,by,bz,href,eclipse,mode\n"
                       "2025-01-01T00:00:00Z,1,2,3,40000,0,1\n"
                       "2025-01-01T00:00:01Z,1,2,3,40000,1,1\n"
                       "2025-01-01T00:00:02Z,1,2,3,40000,0,3\n"
                       "2025-01-01T00:00:03Z,1,2,3,40000,0,2\n"
                       "2025-01-01T00:00:04Z,1,2,3,40000,,2\n"
                       "2025-01-01T00:00:05Z,1,2,3,40000,0,2\n"
                       "2025-01-01T00:00:06Z,1,2,3,40000,0,2\n";
    hs_log_options_t opt;
    hs_log_options_default(&opt);
    opt.from_t = 1.0;
    assert_int_equal(hs_parse_utc("2025-01-01T00:00:05Z", &opt.to_unix), 0);
    opt.where = "eclipse == 0 and (mode != 3 or not mode < 3)";
    read_t r;
    read_text("filters.csv", text, &opt, &r);
    assert_int_equal(r.st, HS_LOG_OK);
    /* rows 0 (from), 6 (to), 1 (eclipse), 4 (empty eclipse: false) out; 2 (mode 3) passes
     * 'not mode < 3' */
    assert_int_equal(r.log.filtered_from, 1);
    assert_int_equal(r.log.filtered_to, 1);
    assert_int_equal(r.log.filtered_where, 2);
    assert_int_equal(r.log.n, 3);
    assert_true(r.log.rows[0].t_s == 2.0 && r.log.rows[2].t_s == 5.0);
    done(&r);

    hs_log_options_default(&opt);
    opt.decimate = 3;
    read_text("decimate.csv", text, &opt, &r);
    assert_int_equal(r.log.n, 3); /* rows 0, 3, 6 */
    assert_int_equal(r.log.filtered_decimate, 4);
    assert_true(r.log.rows[1].t_s == 3.0);
    done(&r);

    opt.where = "Mode >= 2 && eclips == 0";
    read_text("where_bad.csv", text, &opt, &r);
    assert_int_equal(r.st, HS_LOG_ERR_OPTION);
    assert_non_null(strstr(r.diag, "no column 'eclips' in the header (it has: utc, bx, by, bz, href, eclipse, mode)"));
    done(&r);

    /* the language itself */
    char *names[] = {"a", "b [x]", "c"};
    char *row[] = {"1", "2", "x"};
    hs_where_t w;
    char err[256];
    assert_int_equal(hs_where_compile(&w, "a = 1 || c > 0", names, 3, err, sizeof err), 0);
    assert_int_equal(hs_where_eval(&w, row), 1);
    assert_int_equal(hs_where_compile(&w, "!(a == 1) or c != 5", names, 3, err, sizeof err), 0);
    assert_int_equal(hs_where_eval(&w, row), 0); /* c is text: every comparison with it is false */
    assert_int_equal(hs_where_compile(&w, "\"b [x]\" <= 2.5e0", names, 3, err, sizeof err), 0);
    assert_int_equal(hs_where_eval(&w, row), 1);
    const char *bad[] = {"", "a", "a ==", "a == 1 and", "(a == 1", "a == 1)", "a ~ 1", "a == x", "and a == 1"};
    for (size_t k = 0; k < sizeof bad / sizeof bad[0]; ++k) {
        assert_int_equal(hs_where_compile(&w, bad[k], names, 3, err, sizeof err), -1);
        assert_true(err[0] != '\0');
    }
}

static void gzip_to(const char *in, const char *out)
{
    const pid_t pid = fork();
    assert_true(pid >= 0);
    if (pid == 0) {
        const int fd = open(out, O_WRONLY | O_CREAT | O_TRUNC, 0644);
        if (fd < 0 || dup2(fd, STDOUT_FILENO) < 0) {
            _exit(127);
        }
        execlp("gzip", "gzip", "-c", "--", in, (char *)NULL);
        _exit(127);
    }
    int status = 0;
    assert_true(waitpid(pid, &status, 0) == pid && WIFEXITED(status) && WEXITSTATUS(status) == 0);
}

static void test_stdin_and_gzip(void **state)
{
    (void)state;
    const char *plain = write_text("plain.csv", "t,bx,by,bz,href\n0,1,2,3,40000\n1,4,5,6,40000\n");
    const char *gz = rt_path(rt_tmpdir(), "name without suffix");
    gzip_to(plain, gz);
    read_t r;
    read_path(gz, NULL, &r);
    assert_int_equal(r.st, HS_LOG_OK);
    assert_true(r.log.gzip);
    assert_int_equal(r.log.n, 2);
    assert_true(r.log.rows[1].b_nT[2] == 6);
    done(&r);

    /* a truncated gzip file is refused, not read as a shorter log */
    char *bytes = rt_read_file(gz);
    assert_non_null(bytes);
    FILE *f = fopen(rt_path(rt_tmpdir(), "cut.gz"), "wb");
    assert_non_null(f);
    fwrite(bytes, 1, 20, f);
    fclose(f);
    free(bytes);
    read_path(rt_path(rt_tmpdir(), "cut.gz"), NULL, &r);
    assert_int_equal(r.st, HS_LOG_ERR_OPEN);
    assert_non_null(strstr(r.diag, "gzip -dc failed"));
    done(&r);

    /* standard input */
    assert_non_null(freopen(plain, "r", stdin));
    read_path("-", NULL, &r);
    assert_int_equal(r.st, HS_LOG_OK);
    assert_int_equal(r.log.n, 2);
    done(&r);
}

/* The command end to end: --from/--where/--decimate counted in summary.json,
 * --every thinning estimates.csv and residuals.csv to the same rows, the
 * UTC span, the full covariance (its diagonal is the square of the sigmas
 * the summary prints, in its order) and the options in effect. */
static void test_command_outputs(void **state)
{
    (void)state;
    const char *dir = rt_tmpdir();
    char scn[1024], log[1024], out[1024];
    snprintf(scn, sizeof scn, "%s/host_sim/scenarios/tumble.scn", rt_source_dir());
    snprintf(log, sizeof log, "%s", rt_path(dir, "tumble.csv"));
    snprintf(out, sizeof out, "%s", rt_path(dir, "out_cmd"));
    const char *gen[] = {"generate", scn, "--log", log, "--set", "duration=1200", NULL};
    assert_int_equal(rt_run_generate(gen), 0);
    const char *argv[] = {"replay", log, "--out", out, "--no-plots", "--quiet", "--from", "2025-03-20T06:01:40Z",
                          "--where", "lat > -90 and not alt < 0", "--decimate", "2", "--every", "10", NULL};
    assert_int_equal(rt_run_replay(NULL, argv), 0);
    char *js = rt_read_file(rt_path(out, "summary.json"));
    assert_non_null(js);
    assert_true(rt_json_sub(js, "filtered", "from") == 100);
    assert_true(rt_json_sub(js, "filtered", "where") == 0);
    assert_true(rt_json_sub(js, "filtered", "decimate") == 550);
    double v;
    assert_int_equal(rt_json_numbers(js, "samples", &v, 1), 1);
    assert_true(v == 550);
    assert_non_null(strstr(js, "\"first_utc\": \"2025-03-20T06:01:40.000Z\""));
    assert_non_null(strstr(js, "\"last_utc\": \"2025-03-20T06:19:58.000Z\""));
    assert_non_null(strstr(js, "\"where\": \"lat > -90 and not alt < 0\""));
    assert_non_null(strstr(js, "\"every\": 10"));
    assert_non_null(strstr(js, "\"order\": [\"b_x\", \"b_y\", \"b_z\", \"D11\""));
    /* the covariance: 9 x 9 for the 9-state model, symmetric, diagonal = sigma^2 */
    const char *m = strstr(js, "\"matrix\": [");
    assert_non_null(m);
    double cov[81];
    int n = 0;
    for (const char *p = m + 11; n < 81 && *p != '}'; ++p) {
        if ((*p >= '0' && *p <= '9') || *p == '-') {
            char *end;
            cov[n++] = strtod(p, &end);
            p = end - 1;
        }
    }
    assert_int_equal(n, 81);
    double sb[3], sd[6];
    assert_int_equal(rt_json_numbers(js, "bias_sigma_nT", sb, 3), 3);
    assert_int_equal(rt_json_numbers(js, "D_sigma", sd, 6), 6);
    for (int i = 0; i < 9; ++i) {
        const double s = i < 3 ? sb[i] : sd[i - 3];
        assert_true(fabs(sqrt(cov[i * 9 + i]) - s) <= 1e-6 * s);
        for (int j = 0; j < 9; ++j) {
            assert_true(fabs(cov[i * 9 + j] - cov[j * 9 + i]) <= 1e-9 * sqrt(cov[i * 9 + i] * cov[j * 9 + j]));
        }
    }
    free(js);
    /* estimates.csv: the header, one row in 10 and the last */
    char *est = rt_read_file(rt_path(out, "estimates.csv"));
    assert_non_null(est);
    int lines = 0;
    for (const char *p = est; *p != '\0'; ++p) {
        lines += (*p == '\n');
    }
    assert_int_equal(lines, 1 + 55 + 1); /* rows 0, 10, ..., 540 and 549 */
    /* residuals.csv: the same rows, so the same times in the first column */
    char *resid = rt_read_file(rt_path(out, "residuals.csv"));
    assert_non_null(resid);
    const char *pe = strchr(est, '\n'), *pr = strchr(resid, '\n');
    int rows = 0;
    while (pe != NULL && pr != NULL && pe[1] != '\0' && pr[1] != '\0') {
        ++pe;
        ++pr;
        const size_t te = strcspn(pe, ","), tr = strcspn(pr, ",");
        assert_int_equal(te, tr);
        assert_memory_equal(pe, pr, te);
        ++rows;
        pe = strchr(pe, '\n');
        pr = strchr(pr, '\n');
    }
    assert_int_equal(rows, 55 + 1);
    assert_true(pe != NULL && pr != NULL && pe[1] == '\0' && pr[1] == '\0');
    free(resid);
    free(est);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_quoting_separators_units),
        cmocka_unit_test(test_missing_column_lists_header),
        cmocka_unit_test(test_gps_unix_epoch),
        cmocka_unit_test(test_ecef_eci_positions),
        cmocka_unit_test(test_duty_log_merge),
        cmocka_unit_test(test_row_filters),
        cmocka_unit_test(test_stdin_and_gzip),
        cmocka_unit_test(test_command_outputs),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
