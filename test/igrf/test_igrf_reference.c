/* SPDX-License-Identifier: Apache-2.0 */
/* IGRF-14 against published values: the 12 geocentric test values of
 * pyIGRF (testvalues_geocentric.csv) and the 2,898-point NOAA NCEI grid at
 * 5 km geodetic height, 2010.0 (noaa_grid_2010_geodetic.csv); and the
 * degree-1 field and its time interpolation against a closed-form dipole
 * from g(1,0), g(1,1), h(1,1) read here from IGRF14.shc.
 *
 * Tolerances (per component, nT). Double: 0.1 (test values) and 0.2 (NOAA,
 * whose values are rounded to 0.1 nT), as the issue asks; measured 0.0099
 * and 0.0500 (the NOAA maximum is the grid's own rounding). Float: measured
 * 0.028 (test values) and 0.098 (NOAA). The float evaluation itself differs
 * from double by at most 1.5e-6 F (0.06 nT; 18,000 points 1900-2030,
 * -50..1700 km), i.e. a few float ulps of the largest components; adding the
 * 0.05 nT rounding of the NOAA values gives the limits 0.05 and 0.2 nT,
 * far below the model's own error in LEO (tens of nT) yet tight enough to
 * catch a lost digit or a double-to-float slip.
 */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>

#include <cmocka.h>

#include "igrf_test_data.h"
#include "magcal/magcal_igrf.h"

#if MAGCAL_REAL_IS_DOUBLE
#define TOL_TESTVALUES_NT 0.1
#define TOL_NOAA_NT 0.2
#else
#define TOL_TESTVALUES_NT 0.05
#define TOL_NOAA_NT 0.2
#endif

#define NUM_TESTVALUES 12
#define DEG (3.14159265358979323846 / 180.0)
#define R(x) ((magcal_real_t)(x))
/* Relative agreement of two evaluations that differ only by rounding. */
#if MAGCAL_REAL_IS_DOUBLE
#define REL_TOL 1e-9
#else
#define REL_TOL 3e-6
#endif
#define NUM_NOAA_POINTS 2898

static int g_argc;
static char **g_argv;

static double max3(double a, double b, double c)
{
    double m = a > b ? a : b;
    return m > c ? m : c;
}

static void test_geocentric_testvalues(void **state)
{
    char path[IGRF_TEST_PATH_MAX];
    double v[IGRF_TEST_MAX_COLS];
    double worst = 0.0;
    int rows = 0;
    int n;
    FILE *f;
    (void)state;
    if (MAGCAL_IGRF_MAX_DEGREE < 13) {
        skip(); /* the values are those of the full model */
    }
    f = igrf_test_open(igrf_test_source_dir(g_argc, g_argv), "testvalues_geocentric.csv", path, sizeof path);
    assert_non_null(f);
    while ((n = igrf_test_next_row(f, v, IGRF_TEST_MAX_COLS)) > 0) {
        magcal_igrf_field_t b;
        double err;
        assert_int_equal(n, 7);
        if (v[0] < MAGCAL_IGRF_YEAR_MIN) { /* build without the early epochs */
            assert_int_equal(magcal_igrf_geocentric((magcal_real_t)v[0], (magcal_real_t)v[3], (magcal_real_t)v[1],
                                                    (magcal_real_t)v[2], MAGCAL_IGRF_MAX_DEGREE, &b),
                             MAGCAL_IGRF_ERR_TIME);
            ++rows;
            continue;
        }
        assert_int_equal(magcal_igrf_geocentric((magcal_real_t)v[0], (magcal_real_t)v[3], (magcal_real_t)v[1],
                                                (magcal_real_t)v[2], MAGCAL_IGRF_MAX_DEGREE, &b),
                         MAGCAL_IGRF_OK);
        err = max3(fabs((double)b.ned_nT[0] - v[4]), fabs((double)b.ned_nT[1] - v[5]),
                   fabs((double)b.ned_nT[2] - v[6]));
        if (err > TOL_TESTVALUES_NT) {
            print_error("%s row %d (year %.1f): X %.3f Y %.3f Z %.3f, expected %.2f %.2f %.2f\n", path, rows + 1, v[0],
                        (double)b.ned_nT[0], (double)b.ned_nT[1], (double)b.ned_nT[2], v[4], v[5], v[6]);
        }
        assert_true(err <= TOL_TESTVALUES_NT);
        /* F is |ned|, and the ECEF vector has the same length. */
        assert_true(fabs((double)b.f_nT - sqrt(v[4] * v[4] + v[5] * v[5] + v[6] * v[6])) <= TOL_TESTVALUES_NT * 2.0);
        assert_true(fabs(sqrt((double)b.ecef_nT[0] * (double)b.ecef_nT[0] + (double)b.ecef_nT[1] * (double)b.ecef_nT[1] +
                              (double)b.ecef_nT[2] * (double)b.ecef_nT[2]) -
                         (double)b.f_nT) <= 1e-5 * (double)b.f_nT);
        worst = err > worst ? err : worst;
        ++rows;
    }
    fclose(f);
    assert_int_equal(rows, NUM_TESTVALUES);
    print_message("testvalues_geocentric: %d points, max component error %.4f nT (tolerance %.2f)\n", rows, worst,
                  TOL_TESTVALUES_NT);
}

static void test_noaa_grid(void **state)
{
    char path[IGRF_TEST_PATH_MAX];
    double v[IGRF_TEST_MAX_COLS];
    double worst = 0.0;
    double sum2 = 0.0;
    int rows = 0;
    int bad = 0;
    int n;
    FILE *f;
    (void)state;
    if (MAGCAL_IGRF_YEAR_MIN > 2010.0 || MAGCAL_IGRF_MAX_DEGREE < 13) {
        skip(); /* reduced build: the grid is 2010.0, degree 13 */
    }
    f = igrf_test_open(igrf_test_source_dir(g_argc, g_argv), "noaa_grid_2010_geodetic.csv", path, sizeof path);
    assert_non_null(f);
    while ((n = igrf_test_next_row(f, v, IGRF_TEST_MAX_COLS)) > 0) {
        magcal_igrf_field_t b;
        double err;
        int i;
        assert_int_equal(n, 7);
        assert_int_equal(magcal_igrf_geodetic((magcal_real_t)v[0], (magcal_real_t)v[1], (magcal_real_t)v[2],
                                              (magcal_real_t)v[3], MAGCAL_IGRF_MAX_DEGREE, &b),
                         MAGCAL_IGRF_OK);
        err = 0.0;
        for (i = 0; i < 3; ++i) {
            const double d = fabs((double)b.ned_nT[i] - v[4 + i]);
            err = d > err ? d : err;
            sum2 += d * d;
        }
        if (err > TOL_NOAA_NT && bad < 5) {
            print_error("%s data row %d (lat %.1f lon %.1f): X %.3f Y %.3f Z %.3f, expected %.1f %.1f %.1f\n", path,
                        rows + 1, v[1], v[2], (double)b.ned_nT[0], (double)b.ned_nT[1], (double)b.ned_nT[2], v[4],
                        v[5], v[6]);
        }
        bad += err > TOL_NOAA_NT ? 1 : 0;
        worst = err > worst ? err : worst;
        ++rows;
    }
    fclose(f);
    assert_int_equal(rows, NUM_NOAA_POINTS);
    print_message("noaa_grid_2010: %d points, max component error %.4f nT, rms %.4f nT (tolerance %.2f)\n", rows,
                  worst, sqrt(sum2 / (3.0 * rows)), TOL_NOAA_NT);
    assert_int_equal(bad, 0);
}

/* g(1,0), g(1,1), h(1,1) at every epoch, read from IGRF14.shc here (rows 1-3). */
static int read_dipole(double g10[], double g11[], double h11[], double epochs[], int max_epochs)
{
    char path[IGRF_TEST_PATH_MAX];
    char line[4096];
    int row = 0;
    int ne = 0;
    FILE *f = igrf_test_open(igrf_test_source_dir(g_argc, g_argv), "IGRF14.shc", path, sizeof path);
    if (f == NULL) {
        return 0;
    }
    while (fgets(line, sizeof line, f) != NULL && row < 5) {
        char *p = line;
        char *end;
        int k = 0;
        double v;
        if (line[0] == '#') {
            continue;
        }
        if (row == 1) { /* epochs */
            while (k < max_epochs && (v = strtod(p, &end), end != p)) {
                epochs[k++] = v;
                p = end;
            }
            ne = k;
        } else if (row >= 2) {
            (void)strtol(p, &end, 10);
            p = end;
            (void)strtol(p, &end, 10);
            p = end;
            while (k < ne && (v = strtod(p, &end), end != p)) {
                (row == 2 ? g10 : row == 3 ? g11 : h11)[k++] = v;
                p = end;
            }
        }
        ++row;
    }
    fclose(f);
    return ne;
}

static void test_dipole_and_time_interpolation(void **state)
{
    double g10[32];
    double g11[32];
    double h11[32];
    double ep[32];
    static const double years[] = {1900.0, 1903.7, 1957.25, 2000.0, 2004.99, 2012.5, 2025.0, 2027.3, 2030.0};
    size_t i;
    const int ne = read_dipole(g10, g11, h11, ep, 32);
    (void)state;
    assert_int_equal(ne, 27);
    assert_true(ep[0] == 1900.0 && ep[26] == 2030.0);
    for (i = 0; i < sizeof years / sizeof years[0]; ++i) {
        const double t = years[i];
        const double colat = 63.0 * DEG;
        const double lon = -71.0 * DEG;
        const double r = 6371.2 + 600.0;
        int k = 0;
        double w;
        double c10;
        double c11;
        double d11;
        double f1;
        double x;
        double y;
        double z;
        magcal_igrf_field_t b;
        if (t < MAGCAL_IGRF_YEAR_MIN) {
            continue;
        }
        while (k < ne - 2 && t >= ep[k + 1]) {
            ++k;
        }
        w = (t - ep[k]) / (ep[k + 1] - ep[k]);
        c10 = g10[k] + w * (g10[k + 1] - g10[k]);
        c11 = g11[k] + w * (g11[k + 1] - g11[k]);
        d11 = h11[k] + w * (h11[k + 1] - h11[k]);
        /* Dipole: V = a (a/r)^2 (g10 cos th + (g11 cos ph + h11 sin ph) sin th). */
        f1 = pow(6371.2 / r, 3.0);
        x = f1 * (-c10 * sin(colat) + (c11 * cos(lon) + d11 * sin(lon)) * cos(colat));
        y = f1 * (c11 * sin(lon) - d11 * cos(lon));
        z = -2.0 * f1 * (c10 * cos(colat) + (c11 * cos(lon) + d11 * sin(lon)) * sin(colat));
        assert_int_equal(magcal_igrf_geocentric(R(t), R(r), R(63.0), R(-71.0), 1, &b), MAGCAL_IGRF_OK);
        assert_true(fabs((double)b.ned_nT[0] - x) <= 1e-3 + REL_TOL * fabs(z));
        assert_true(fabs((double)b.ned_nT[1] - y) <= 1e-3 + REL_TOL * fabs(z));
        assert_true(fabs((double)b.ned_nT[2] - z) <= 1e-3 + REL_TOL * fabs(z));
    }
}

int main(int argc, char **argv)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_geocentric_testvalues),
        cmocka_unit_test(test_noaa_grid),
        cmocka_unit_test(test_dipole_and_time_interpolation),
    };
    g_argc = argc;
    g_argv = argv;
    return cmocka_run_group_tests(tests, NULL, NULL);
}
