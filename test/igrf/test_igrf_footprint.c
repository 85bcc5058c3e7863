/* SPDX-License-Identifier: Apache-2.0 */
/* Reduced-footprint builds of the IGRF component (same sources, other build
 * options): the compiled table has exactly N(N+2) x epochs int32 entries,
 * calls beyond the compiled degree or before the first compiled epoch get
 * their status, and the values in the remaining range are unchanged. Built
 * by test/igrf/CMakeLists.txt for (degree 13, first epoch 2020) and
 * (degree 8, first epoch 1900). */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>

#include <cmocka.h>

#include "igrf_test_data.h"
#include "magcal/magcal_igrf.h"

/* The table symbol (its layout is private to the component; only its size is checked here). */
extern const int32_t magcal_igrf_coeffs[MAGCAL_IGRF_MAX_DEGREE * (MAGCAL_IGRF_MAX_DEGREE + 2)]
                                       [(2030 - MAGCAL_IGRF_FIRST_EPOCH) / 5 + 1];

/* Degree-8 truncation at the 12 test points (radius 6300..6700 km): the
 * full model at degree 8 (host_sim igrf --degree 8) is up to 160 nT from the
 * degree-13 values there; 300 nT still separates truncation from an
 * indexing or layout error (thousands of nT). */
#define TRUNCATION8_TOL_NT 300.0

static int g_argc;
static char **g_argv;

static void test_table_size(void **state)
{
    const size_t n = MAGCAL_IGRF_MAX_DEGREE * (MAGCAL_IGRF_MAX_DEGREE + 2);
    const size_t epochs = (size_t)((2030 - MAGCAL_IGRF_FIRST_EPOCH) / 5 + 1);
    (void)state;
    assert_int_equal(sizeof magcal_igrf_coeffs, n * epochs * sizeof(int32_t));
    print_message("degree %d from %d: %zu coefficient bytes\n", MAGCAL_IGRF_MAX_DEGREE, MAGCAL_IGRF_FIRST_EPOCH,
                  sizeof magcal_igrf_coeffs);
}

static void test_limits(void **state)
{
    magcal_igrf_field_t b;
    (void)state;
    assert_int_equal(magcal_igrf_geodetic(MAGCAL_IGRF_YEAR_MIN, 10.0, 20.0, 500.0, MAGCAL_IGRF_MAX_DEGREE, &b),
                     MAGCAL_IGRF_OK);
    assert_int_equal(magcal_igrf_geodetic(MAGCAL_IGRF_YEAR_MIN - 0.01, 10.0, 20.0, 500.0, MAGCAL_IGRF_MAX_DEGREE, &b),
                     MAGCAL_IGRF_ERR_TIME);
    assert_int_equal(magcal_igrf_geodetic(2030.0, 10.0, 20.0, 500.0, MAGCAL_IGRF_MAX_DEGREE, &b), MAGCAL_IGRF_OK);
    assert_int_equal(magcal_igrf_geodetic(2025.0, 10.0, 20.0, 500.0, MAGCAL_IGRF_MAX_DEGREE + 1, &b),
                     MAGCAL_IGRF_ERR_DEGREE);
}

static void test_values(void **state)
{
    char path[IGRF_TEST_PATH_MAX];
    double v[IGRF_TEST_MAX_COLS];
    int checked = 0;
    int n;
    double worst = 0.0;
    const double tol = MAGCAL_IGRF_MAX_DEGREE == 13 ? 0.1 : TRUNCATION8_TOL_NT;
    FILE *f = igrf_test_open(igrf_test_source_dir(g_argc, g_argv), "testvalues_geocentric.csv", path, sizeof path);
    (void)state;
    assert_non_null(f);
    while ((n = igrf_test_next_row(f, v, IGRF_TEST_MAX_COLS)) > 0) {
        magcal_igrf_field_t b;
        const magcal_igrf_status_t st =
            magcal_igrf_geocentric(v[0], v[3], v[1], v[2], MAGCAL_IGRF_MAX_DEGREE, &b);
        int i;
        assert_int_equal(n, 7);
        if (v[0] < MAGCAL_IGRF_YEAR_MIN) {
            assert_int_equal(st, MAGCAL_IGRF_ERR_TIME);
            continue;
        }
        assert_int_equal(st, MAGCAL_IGRF_OK);
        for (i = 0; i < 3; ++i) {
            const double e = fabs(b.ned_nT[i] - v[4 + i]);
            worst = e > worst ? e : worst;
            assert_true(e <= tol);
        }
        ++checked;
    }
    fclose(f);
    print_message("%d test values in range, max error %.3f nT\n", checked, worst);
    assert_true(checked >= 3);
}

int main(int argc, char **argv)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_table_size),
        cmocka_unit_test(test_limits),
        cmocka_unit_test(test_values),
    };
    g_argc = argc;
    g_argv = argv;
    return cmocka_run_group_tests(tests, NULL, NULL);
}
