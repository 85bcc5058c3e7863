/* SPDX-License-Identifier: Apache-2.0 */
/* host_sim igrf, run as a program: CSV mode (columns found by name,
 * comments, utc or year, output = input columns + X,Y,Z,F), error messages
 * naming file and line with a non-zero exit, argument errors, the
 * single-point mode; and the hs_time helpers it uses. Reference values come
 * from the library (magcal_igrf_f64) and, for Unix times, from Python's
 * datetime. HOSTSIM_EXE and TEST_WORK_DIR are set by CMake. */
#define _POSIX_C_SOURCE 200809L
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/wait.h>

#include <cmocka.h>

#include "hs_time.h"
#include "magcal/magcal_igrf.h"

#define CMD_MAX 8192
#define LINE_MAX_LEN 4096
/* Output is printed with 3 decimals. */
#define PRINT_TOL_NT 0.0006

static void path_of(char *buf, size_t size, const char *name)
{
    snprintf(buf, size, "%s/%s", TEST_WORK_DIR, name);
}

static void write_file(const char *path, const char *text)
{
    FILE *f = fopen(path, "w");
    assert_non_null(f);
    fputs(text, f);
    fclose(f);
}

/* Run host_sim with the arguments; stdout/stderr to files. Returns the exit status. */
static int run_hostsim(const char *args, const char *out_path, const char *err_path)
{
    char cmd[CMD_MAX];
    int rc;
    snprintf(cmd, sizeof cmd, "\"%s\" igrf %s >\"%s\" 2>\"%s\"", HOSTSIM_EXE, args, out_path, err_path);
    rc = system(cmd);
    assert_true(rc != -1 && WIFEXITED(rc));
    return WEXITSTATUS(rc);
}

static char *read_all(const char *path)
{
    static char buf[65536];
    size_t n;
    FILE *f = fopen(path, "r");
    assert_non_null(f);
    n = fread(buf, 1, sizeof buf - 1, f);
    buf[n] = '\0';
    fclose(f);
    return buf;
}

static void test_hs_time(void **state)
{
    double t = 0.0;
    double y = 0.0;
    double back = 0.0;
    magcal_real_t y_lib;
    (void)state;
    /* Reference Unix times from Python datetime. */
    assert_int_equal(hs_parse_utc("2025-06-01T12:00:00Z", &t), 0);
    assert_true(t == 1748779200.0);
    assert_int_equal(hs_parse_utc("2000-01-01", &t), 0);
    assert_true(t == 946684800.0);
    assert_int_equal(hs_parse_utc("1969-12-31T23:59:59Z", &t), 0);
    assert_true(t == -1.0);
    assert_int_equal(hs_parse_utc("1900-03-01 00:00", &t), 0);
    assert_true(t == -2203891200.0);
    assert_int_equal(hs_parse_utc("2024-02-29T10:30:15.25Z", &t), 0);
    assert_true(fabs(t - 1709202615.25) < 1e-6);
    assert_int_equal(hs_parse_utc("2024-02-29T12:30:15.25+02:00", &t), 0);
    assert_true(fabs(t - 1709202615.25) < 1e-6);
    assert_int_equal(hs_parse_utc("2024-02-29T05:00:15.25-0530", &t), 0);
    assert_true(fabs(t - 1709202615.25) < 1e-6);
    /* Rejected. */
    t = 123.0;
    assert_int_equal(hs_parse_utc("2023-02-29", &t), -1);
    assert_int_equal(hs_parse_utc("2025-06-01T24:00:00Z", &t), -1);
    assert_int_equal(hs_parse_utc("2025-06-01T12:00:00Zjunk", &t), -1);
    assert_int_equal(hs_parse_utc("2025-6-1", &t), -1);
    assert_int_equal(hs_parse_utc("2025-06-01T12", &t), -1);
    assert_int_equal(hs_parse_utc("2025-06-01T12:00:00.", &t), -1);
    assert_int_equal(hs_parse_utc("", &t), -1);
    assert_int_equal(hs_parse_utc(NULL, &t), -1);
    assert_true(t == 123.0);
    /* Decimal year agrees with the flight definition, and inverts. */
    assert_int_equal(hs_parse_utc("2024-12-31T18:30:30Z", &t), 0);
    assert_int_equal(hs_unix_to_decimal_year(t, &y), 0);
    assert_int_equal(magcal_igrf_decimal_year(2024, 12, 31, 18, 30, 30.0, &y_lib), MAGCAL_IGRF_OK);
    assert_true(fabs(y - y_lib) < 1e-9);
    assert_int_equal(hs_decimal_year_to_unix(y, &back), 0);
    assert_true(fabs(back - t) < 1e-3);
    assert_int_equal(hs_unix_to_decimal_year(1748779200.0, &y), 0); /* 2025-06-01T12:00Z: day 151.5 */
    assert_true(fabs(y - (2025.0 + 151.5 / 365.0)) < 1e-12);
    assert_int_equal(hs_unix_to_decimal_year(946684800.0, &y), 0);
    assert_true(y == 2000.0);
    assert_int_equal(hs_unix_to_decimal_year((double)NAN, &y), -1);
}

/* Parse "a,b,...,X,Y,Z,F" from the end of an output line. */
static void last4(const char *line, double v[4])
{
    const char *p = line + strlen(line);
    int k;
    for (k = 3; k >= 0; --k) {
        while (p > line && p[-1] != ',') {
            --p;
        }
        v[k] = strtod(p, NULL);
        assert_true(p > line);
        --p;
    }
}

static void check_csv_rows(const char *out_text, const char *header, const char *const *rows, const double *years,
                           const double (*pos)[3], int nrows, int degree)
{
    char line[LINE_MAX_LEN];
    const char *p = out_text;
    int i;
    /* Header: the input header followed by X,Y,Z,F. */
    snprintf(line, sizeof line, "%s,X,Y,Z,F\n", header);
    assert_true(strncmp(p, line, strlen(line)) == 0);
    p += strlen(line);
    for (i = 0; i < nrows; ++i) {
        const char *nl = strchr(p, '\n');
        double v[4];
        magcal_igrf_field_t b;
        size_t len;
        assert_non_null(nl);
        len = (size_t)(nl - p);
        assert_true(len < sizeof line);
        memcpy(line, p, len);
        line[len] = '\0';
        /* The input columns come first, unchanged. */
        assert_true(strncmp(line, rows[i], strlen(rows[i])) == 0);
        assert_true(line[strlen(rows[i])] == ',');
        last4(line, v);
        assert_int_equal(magcal_igrf_geodetic(years[i], pos[i][0], pos[i][1], pos[i][2], degree, &b), MAGCAL_IGRF_OK);
        assert_true(fabs(v[0] - b.ned_nT[0]) < PRINT_TOL_NT);
        assert_true(fabs(v[1] - b.ned_nT[1]) < PRINT_TOL_NT);
        assert_true(fabs(v[2] - b.ned_nT[2]) < PRINT_TOL_NT);
        assert_true(fabs(v[3] - b.f_nT) < PRINT_TOL_NT);
        p = nl + 1;
    }
    assert_true(*p == '\0'); /* comments and blank lines are not copied */
}

static void test_csv_utc(void **state)
{
    static const char *const rows[] = {"sat-a,2025-06-01T12:00:00Z,51.5,-0.1,450.0",
                                       "sat-b , 2010-01-01T00:00:00Z , -33.9 , 151.2 , 5",
                                       "sat-c,2029-12-31T23:00:00Z,89.5,100,800"};
    static const double pos[3][3] = {{51.5, -0.1, 450.0}, {-33.9, 151.2, 5.0}, {89.5, 100.0, 800.0}};
    static const char *const utc[] = {"2025-06-01T12:00:00Z", "2010-01-01T00:00:00Z", "2029-12-31T23:00:00Z"};
    char in[1024];
    char out[1024];
    char err[1024];
    char args[4096];
    char text[4096];
    double years[3];
    int i;
    (void)state;
    for (i = 0; i < 3; ++i) {
        double t;
        assert_int_equal(hs_parse_utc(utc[i], &t), 0);
        assert_int_equal(hs_unix_to_decimal_year(t, &years[i]), 0);
    }
    path_of(in, sizeof in, "hs_igrf_utc.csv");
    path_of(out, sizeof out, "hs_igrf_utc.out");
    path_of(err, sizeof err, "hs_igrf_utc.err");
    snprintf(text, sizeof text, "# points along a pass\nid,UTC,lat,lon,alt\n%s\n\n# comment\n%s\r\n%s", rows[0],
             rows[1], rows[2]);
    write_file(in, text);
    snprintf(args, sizeof args, "--csv \"%s\"", in);
    assert_int_equal(run_hostsim(args, out, err), 0);
    check_csv_rows(read_all(out), "id,UTC,lat,lon,alt", rows, years, pos, 3, MAGCAL_IGRF_MAX_DEGREE);

    /* --out FILE and --degree. */
    snprintf(args, sizeof args, "--degree 4 --csv \"%s\" --out \"%s.csv\"", in, out);
    assert_int_equal(run_hostsim(args, out, err), 0);
    assert_string_equal(read_all(out), "");
    snprintf(text, sizeof text, "%s.csv", out);
    check_csv_rows(read_all(text), "id,UTC,lat,lon,alt", rows, years, pos, 3, 4);
}

static void test_csv_year(void **state)
{
    static const char *const rows[] = {"0.0,0.0,2020.25,400", "-60.5,300,1995.0,-5.5"};
    static const double pos[2][3] = {{0.0, 0.0, 400.0}, {-60.5, 300.0, -5.5}};
    static const double years[2] = {2020.25, 1995.0};
    char in[1024];
    char out[1024];
    char err[1024];
    char args[4096];
    char text[4096];
    (void)state;
    path_of(in, sizeof in, "hs_igrf_year.csv");
    path_of(out, sizeof out, "hs_igrf_year.out");
    path_of(err, sizeof err, "hs_igrf_year.err");
    snprintf(text, sizeof text, "lat_deg,lon,year,height_km\n%s\n%s\n", rows[0], rows[1]);
    write_file(in, text);
    snprintf(args, sizeof args, "--csv=\"%s\"", in);
    assert_int_equal(run_hostsim(args, out, err), 0);
    check_csv_rows(read_all(out), "lat_deg,lon,year,height_km", rows, years, pos, 2, MAGCAL_IGRF_MAX_DEGREE);
}

/* Each bad file: exit 1 and a message naming file:line. */
static void test_csv_errors(void **state)
{
    static const struct {
        const char *text;
        const char *expect; /* in stderr after "<file>:" */
    } cases[] = {
        {"year,lat,lon,alt\n2025,10,20,500\n# c\n2025,1O,20,500\n", ":4: column 'lat': '1O' is not a number"},
        {"year,lat,lon,alt\n2025,10,20\n", ":2: 3 fields, the header has 4"},
        {"year,lat,lon,alt\n2025,95,20,500\n", ":2: MAGCAL_IGRF_ERR_LATITUDE"},
        {"year,lat,lon,alt\n2031,10,20,500\n", ":2: MAGCAL_IGRF_ERR_TIME"},
        {"year,lat,lon,alt\n2025,10,20,-500\n", ":2: MAGCAL_IGRF_ERR_RADIUS"},
        {"utc,lat,lon,alt\n2025-13-01T00:00:00Z,10,20,500\n", ":2: column 'utc'"},
        {"#\nyear,lat,lon\n2025,10,20\n", ":2: header has no 'alt' column"},
        {"lat,lon,alt\n10,20,30\n", ":1: header has no 'utc' or 'year' column"},
    };
    char in[1024];
    char out[1024];
    char err[1024];
    char args[4096];
    size_t i;
    (void)state;
    path_of(in, sizeof in, "hs_igrf_bad.csv");
    path_of(out, sizeof out, "hs_igrf_bad.out");
    path_of(err, sizeof err, "hs_igrf_bad.err");
    for (i = 0; i < sizeof cases / sizeof cases[0]; ++i) {
        char expect[2048];
        char outfile[1100];
        FILE *f;
        const char *msg;
        write_file(in, cases[i].text);
        snprintf(outfile, sizeof outfile, "%s.csv", out);
        remove(outfile);
        snprintf(args, sizeof args, "--csv \"%s\" --out \"%s\"", in, outfile);
        assert_int_equal(run_hostsim(args, out, err), 1);
        msg = read_all(err);
        snprintf(expect, sizeof expect, "%s%s", in, cases[i].expect);
        if (strstr(msg, expect) == NULL) {
            print_error("case %zu: expected '%s' in '%s'\n", i, expect, msg);
        }
        assert_non_null(strstr(msg, expect));
        /* No partial output file is left behind. */
        f = fopen(outfile, "r");
        assert_null(f);
    }
}

static void test_arguments_and_point(void **state)
{
    char out[1024];
    char err[1024];
    magcal_igrf_field_t b;
    const char *text;
    const char *p;
    double x;
    double ex;
    (void)state;
    path_of(out, sizeof out, "hs_igrf_args.out");
    path_of(err, sizeof err, "hs_igrf_args.err");
    assert_int_equal(run_hostsim("--help", out, err), 0);
    text = read_all(out);
    assert_non_null(strstr(text, "--csv FILE"));
    assert_non_null(strstr(text, "--utc"));
    assert_non_null(strstr(text, "(km"));
    assert_int_equal(run_hostsim("--year 2025 --lat 1 --lon 2 --alt 3 --bogus", out, err), 2);
    assert_non_null(strstr(read_all(err), "--bogus"));
    assert_int_equal(run_hostsim("--year", out, err), 2);
    assert_int_equal(run_hostsim("--year 20x5 --lat 1 --lon 2 --alt 3", out, err), 2);
    assert_int_equal(run_hostsim("--year 2025 --lat 1 --lon 2", out, err), 2);
    assert_int_equal(run_hostsim("--lat 1 --lon 2 --alt 3", out, err), 2);
    assert_int_equal(run_hostsim("--year 2025 --lat 1 --lon 2 --alt 3 --radius 7000", out, err), 2);
    assert_int_equal(run_hostsim("--year 2025 --lat 1 --lon 2 --alt 3 --degree 14", out, err), 2);
    assert_int_equal(run_hostsim("--utc 2025-02-30 --lat 1 --lon 2 --alt 3", out, err), 2);
    assert_int_equal(run_hostsim("", out, err), 2);
    assert_int_equal(run_hostsim("--year 1899 --lat 1 --lon 2 --alt 3", out, err), 1);
    assert_non_null(strstr(read_all(err), "MAGCAL_IGRF_ERR_TIME"));

    /* Geocentric point: X and the ECEF z line agree with the library. */
    assert_int_equal(run_hostsim("--utc 2025-06-01T12:00:00Z --radius 6871.2 --colat 39 --lon -1", out, err), 0);
    text = read_all(out);
    assert_non_null(strstr(text, "geocentric north-east-down"));
    assert_int_equal(magcal_igrf_geocentric(2025.0 + 151.5 / 365.0, 6871.2, 39.0, -1.0, MAGCAL_IGRF_MAX_DEGREE, &b),
                     MAGCAL_IGRF_OK);
    p = strstr(text, "X (north)");
    assert_non_null(p);
    x = strtod(p + strlen("X (north)"), NULL);
    ex = b.ned_nT[0];
    assert_true(fabs(x - ex) < PRINT_TOL_NT);
    p = strstr(text, "ECEF z");
    assert_non_null(p);
    assert_true(fabs(strtod(p + strlen("ECEF z"), NULL) - b.ecef_nT[2]) < PRINT_TOL_NT);
    p = strstr(text, "F (total)");
    assert_non_null(p);
    assert_true(fabs(strtod(p + strlen("F (total)"), NULL) - b.f_nT) < PRINT_TOL_NT);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_hs_time),
        cmocka_unit_test(test_csv_utc),
        cmocka_unit_test(test_csv_year),
        cmocka_unit_test(test_csv_errors),
        cmocka_unit_test(test_arguments_and_point),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
