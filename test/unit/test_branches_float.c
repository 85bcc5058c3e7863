/* SPDX-License-Identifier: Apache-2.0 */
/* Documented error statuses of the float filter that the other unit tests
 * do not produce (branch coverage of the flight sources, tools/coverage.sh): the
 * eigenvalue bounds and the time gap limit of the configuration,
 * magcal_get_adapt's NULL and upset arguments (nothing written), and the
 * IGRF entry points with a NULL output. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include <cmocka.h>

#include "magcal/magcal.h"
#include "magcal/magcal_igrf.h"

#define SENTINEL 0x3C
#define GAP_TOO_LONG_S 2e9 /* beyond the documented 1e9 s */

static magcal_filter_t filt;

static int all_bytes(const void *p, size_t n, unsigned char v)
{
    const unsigned char *b = (const unsigned char *)p;
    for (size_t i = 0; i < n; ++i) {
        if (b[i] != v) {
            return 0;
        }
    }
    return 1;
}

static void test_config_bounds_and_gap(void **state)
{
    (void)state;
    magcal_config_t c;
    assert_int_equal(magcal_config_default(&c, MAGCAL_MODEL_12), MAGCAL_OK);
    c.eig_min = (magcal_real_t)1.0;
    assert_int_equal(magcal_init(&filt, &c), MAGCAL_ERR_CFG_BOUNDS);
    assert_int_equal(magcal_config_default(&c, MAGCAL_MODEL_12), MAGCAL_OK);
    c.eig_max = (magcal_real_t)1.0;
    assert_int_equal(magcal_init(&filt, &c), MAGCAL_ERR_CFG_BOUNDS);
    assert_int_equal(magcal_config_default(&c, MAGCAL_MODEL_12), MAGCAL_OK);
    c.max_gap_s = (magcal_real_t)GAP_TOO_LONG_S;
    assert_int_equal(magcal_init(&filt, &c), MAGCAL_ERR_CFG_TIME);
    /* refused: the filter answers nothing */
    magcal_estimate_t e;
    assert_int_equal(magcal_get_estimate(&filt, &e), MAGCAL_ERR_NOT_INIT);
}

static void test_get_adapt_errors(void **state)
{
    (void)state;
    magcal_config_t c;
    magcal_adapt_info_t info;
    assert_int_equal(magcal_config_default(&c, MAGCAL_MODEL_12), MAGCAL_OK);
    assert_int_equal(magcal_init(&filt, &c), MAGCAL_OK);
    assert_int_equal(magcal_get_adapt(NULL, &info), MAGCAL_ERR_NULL);
    assert_int_equal(magcal_get_adapt(&filt, NULL), MAGCAL_ERR_NULL);
    assert_int_equal(magcal_get_adapt(&filt, &info), MAGCAL_OK);
    /* an upset estimate: refused, nothing written */
    filt.e.x[0] += (magcal_real_t)0.25;
    memset(&info, SENTINEL, sizeof(info));
    assert_int_equal(magcal_get_adapt(&filt, &info), MAGCAL_ERR_CORRUPT_STATE);
    assert_true(all_bytes(&info, sizeof(info), SENTINEL));
    /* never initialised */
    memset(&filt, 0, sizeof(filt));
    assert_int_equal(magcal_get_adapt(&filt, &info), MAGCAL_ERR_NOT_INIT);
    assert_true(all_bytes(&info, sizeof(info), SENTINEL));
}

static void test_igrf_null_output(void **state)
{
    (void)state;
    const magcal_real_t pos[3] = {(magcal_real_t)7000.0, (magcal_real_t)0.0, (magcal_real_t)0.0};
    const magcal_real_t year = (magcal_real_t)2025.0;
    assert_int_equal(magcal_igrf_geodetic(year, (magcal_real_t)10.0, (magcal_real_t)20.0, (magcal_real_t)500.0,
                                          MAGCAL_IGRF_MAX_DEGREE, NULL),
                     MAGCAL_IGRF_ERR_NULL);
    assert_int_equal(magcal_igrf_ecef(year, pos, MAGCAL_IGRF_MAX_DEGREE, NULL), MAGCAL_IGRF_ERR_NULL);
    magcal_igrf_field_t out;
    memset(&out, SENTINEL, sizeof(out));
    assert_int_equal(magcal_igrf_ecef(year, NULL, MAGCAL_IGRF_MAX_DEGREE, &out), MAGCAL_IGRF_ERR_NULL);
    /* on error *out is all zeros (documented) */
    assert_true(all_bytes(&out, sizeof(out), 0u));
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_config_bounds_and_gap),
        cmocka_unit_test(test_get_adapt_errors),
        cmocka_unit_test(test_igrf_null_output),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
