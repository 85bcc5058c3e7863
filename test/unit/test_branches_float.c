/* SPDX-License-Identifier: Apache-2.0 */
/* Documented error statuses of the float filter that the other unit tests
 * do not produce (branch coverage of the flight sources, tools/coverage.sh): the
 * eigenvalue bounds and the time gap limit of the configuration,
 * magcal_get_adapt's NULL and upset arguments (nothing written), the
 * IGRF entry points with a NULL output and each calendar field out of range, upsets under a recomputed
 * checksum, and the state-count bound with the integrity check off. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include <cmocka.h>

#include "magcal/magcal.h"
#include "magcal/magcal_igrf.h"
#include "magcal_float.h" /* magcal_seal_*: an upset with a recomputed checksum */

#define SENTINEL 0x3C
#define GAP_TOO_LONG_S 2e9 /* beyond the documented 1e9 s */
#define IMPLAUSIBLE_NORMALISED 100.0 /* a bias of 100 field norms */
#define BAD_STATE_COUNT 50u
#define LOADED_BIAS_NT 321.0
#define BIAS_AS_READING_NT 2000.0 /* initial bias and the reading that equals it */
#define FIT_WINDOW_TOO_LONG 100000000u /* beyond the documented limit */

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

/* The model-fit settings: each limit MAGCAL_ERR_CFG_ADAPT_FIT. */
static void test_config_fit_limits(void **state)
{
    (void)state;
    for (int k = 0; k < 6; ++k) {
        magcal_config_t c;
        assert_int_equal(magcal_config_default(&c, MAGCAL_MODEL_12), MAGCAL_OK);
        switch (k) {
        case 0: c.fit_window = 0u; break;
        case 1: c.fit_window = FIT_WINDOW_TOO_LONG; break;
        case 2: c.fit_lag_llr = (magcal_real_t)NAN; break;
        case 3: c.fit_lag_llr = (magcal_real_t)0.5; break;
        case 4: c.fit_autocorr = (magcal_real_t)0.0; break;
        default: c.fit_autocorr = (magcal_real_t)1.5; break;
        }
        assert_int_equal(magcal_init(&filt, &c), MAGCAL_ERR_CFG_ADAPT_FIT);
    }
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
    /* a calendar field out of range: MAGCAL_IGRF_ERR_TIME, each of them */
    magcal_real_t y = (magcal_real_t)0.0;
    const int bad[6][5] = {{2025, 1, 0, 0, 0}, {2025, 1, 32, 0, 0}, {2025, 1, 1, -1, 0},
                           {2025, 1, 1, 24, 0}, {2025, 1, 1, 0, -1}, {2025, 1, 1, 0, 60}};
    for (int k = 0; k < 6; ++k) {
        assert_int_equal(magcal_igrf_decimal_year(bad[k][0], bad[k][1], bad[k][2], bad[k][3], bad[k][4],
                                                  (magcal_real_t)0.0, &y),
                         MAGCAL_IGRF_ERR_TIME);
    }
    assert_int_equal(magcal_igrf_decimal_year(2025, 1, 1, 0, 0, (magcal_real_t)-1.0, &y), MAGCAL_IGRF_ERR_TIME);
    assert_int_equal(magcal_igrf_decimal_year(2025, 7, 2, 12, 0, (magcal_real_t)0.0, &y), MAGCAL_IGRF_OK);
    assert_true(y > (magcal_real_t)2025.49 && y < (magcal_real_t)2025.51);
}

/* Upsets that keep their block's checksum (a state count changed with the
 * derived constants resealed, an implausible estimate resealed: two
 * coordinated upsets, or a fault before the seal): the second checks,
 * the state count against the model and the estimate's invariants, find
 * them; magcal_check recovers, the accessors refuse. */
static void test_resealed_upsets(void **state)
{
    (void)state;
    static magcal_filter_t copy;
    magcal_config_t c;
    magcal_estimate_t e0, e;
    uint8_t rec = 0u;
    assert_int_equal(magcal_config_default(&c, MAGCAL_MODEL_12), MAGCAL_OK);
    assert_int_equal(magcal_init(&filt, &c), MAGCAL_OK);
    assert_int_equal(magcal_get_estimate(&filt, &e0), MAGCAL_OK);

    memcpy(&copy, &filt, sizeof(copy));
    copy.k.n = (uint32_t)MAGCAL_MODEL_9;
    magcal_seal_derived(&copy);
    assert_int_equal(magcal_get_estimate(&copy, &e), MAGCAL_ERR_CORRUPT_STATE);
    assert_int_equal(magcal_check(&copy, &rec), MAGCAL_OK);
    assert_int_equal(rec, 1u);
    assert_int_equal(copy.k.n, (uint32_t)MAGCAL_MODEL_12);
    assert_int_equal(magcal_get_estimate(&copy, &e), MAGCAL_OK);
    assert_memory_equal(e.bias_nT, e0.bias_nT, sizeof(e.bias_nT));

    for (int k = 0; k < 2; ++k) {
        memcpy(&copy, &filt, sizeof(copy));
        if (k == 0) {
            copy.e.x[0] = (magcal_real_t)IMPLAUSIBLE_NORMALISED;
        } else {
            copy.e.P[0] = (magcal_real_t)-1.0;
        }
        magcal_seal_state(&copy);
        rec = 0u;
        assert_int_equal(magcal_check(&copy, &rec), MAGCAL_OK);
        assert_int_equal(rec, 1u);
        assert_int_equal(magcal_get_estimate(&copy, &e), MAGCAL_OK);
        assert_memory_equal(e.bias_nT, e0.bias_nT, sizeof(e.bias_nT));
        assert_true(e.bias_sigma_nT[0] > (magcal_real_t)0.0);
    }
}

/* With the integrity check off the accessors still bound the state
 * count: a count beyond the models is MAGCAL_ERR_CORRUPT_STATE from
 * get_estimate and from the functions that replace the estimate (load),
 * never an out-of-bounds access. (The step does not bound it with the
 * check off: finding H5-1, /work/progress/h5-findings.md.) */
static void test_integrity_off_count_bounded(void **state)
{
    (void)state;
    static magcal_filter_t copy;
    magcal_config_t c;
    magcal_estimate_t e;
    assert_int_equal(magcal_config_default(&c, MAGCAL_MODEL_12), MAGCAL_OK);
    c.integrity_check = 0u;
    assert_int_equal(magcal_init(&filt, &c), MAGCAL_OK);
    magcal_sample_t m;
    memset(&m, 0, sizeof(m));
    m.t_us = 1000000;
    m.b_nT[0] = (magcal_real_t)30000.0;
    m.b_nT[1] = (magcal_real_t)20000.0;
    m.b_nT[2] = (magcal_real_t)-30000.0;
    m.href_nT = (magcal_real_t)47000.0;
    magcal_result_t r;
    const magcal_status_t st = magcal_step(&filt, &m, &r);
    assert_true(st == MAGCAL_OK || st == MAGCAL_REJ_OUTLIER);
    memcpy(&copy, &filt, sizeof(copy));
    copy.k.n = BAD_STATE_COUNT;
    assert_int_equal(magcal_get_estimate(&copy, &e), MAGCAL_ERR_CORRUPT_STATE);
    magcal_calibration_t cal;
    memset(&cal, 0, sizeof(cal));
    assert_int_equal(magcal_load(&copy, &cal, (magcal_real_t)100.0, (magcal_real_t)0.01, (magcal_real_t)100.0),
                     MAGCAL_ERR_CORRUPT_STATE);
    assert_int_equal(copy.k.n, BAD_STATE_COUNT);
    assert_memory_equal(copy.e.x, filt.e.x, sizeof(filt.e.x));
    /* and the step refuses it before any loop uses it (finding H5-1) */
    m.t_us += 1000000;
    assert_int_equal(magcal_step(&copy, &m, &r), MAGCAL_ERR_CORRUPT_STATE);
    assert_int_equal(r.status, MAGCAL_ERR_CORRUPT_STATE);
    assert_int_equal(copy.k.n, BAD_STATE_COUNT);
    assert_memory_equal(copy.e.x, filt.e.x, sizeof(filt.e.x));
    /* the intact filter with the check off loads */
    cal.bias_nT[1] = (magcal_real_t)LOADED_BIAS_NT;
    assert_int_equal(magcal_load(&filt, &cal, (magcal_real_t)100.0, (magcal_real_t)0.01, (magcal_real_t)100.0),
                     MAGCAL_OK);
    assert_int_equal(magcal_get_estimate(&filt, &e), MAGCAL_OK);
    assert_true(fabs((double)e.bias_nT[1] - LOADED_BIAS_NT) < 1e-3);
}

/* A reading equal to the estimated bias: the corrected field is zero, so
 * the measurement has no direction (MAGCAL_REJ_NUMERIC), the estimate is
 * kept bit for bit; the sample checks pass it (|B| is far above the
 * near-zero limit). */
static void test_zero_corrected_field(void **state)
{
    (void)state;
    magcal_config_t c;
    assert_int_equal(magcal_config_default(&c, MAGCAL_MODEL_9), MAGCAL_OK);
    c.init_bias_nT[0] = (magcal_real_t)BIAS_AS_READING_NT;
    assert_int_equal(magcal_init(&filt, &c), MAGCAL_OK);
    magcal_estimate_t before, after;
    assert_int_equal(magcal_get_estimate(&filt, &before), MAGCAL_OK);
    magcal_sample_t m;
    memset(&m, 0, sizeof(m));
    m.t_us = 1000000;
    m.b_nT[0] = (magcal_real_t)BIAS_AS_READING_NT;
    m.href_nT = (magcal_real_t)47000.0;
    magcal_result_t r;
    assert_int_equal(magcal_step(&filt, &m, &r), MAGCAL_REJ_NUMERIC);
    assert_int_equal(r.status, MAGCAL_REJ_NUMERIC);
    assert_int_equal(magcal_get_estimate(&filt, &after), MAGCAL_OK);
    assert_memory_equal(&before, &after, sizeof(before));
    magcal_counters_t cnt;
    assert_int_equal(magcal_get_counters(&filt, &cnt), MAGCAL_OK);
    assert_int_equal(cnt.used, 0u);
}

/* Upsets of the state layout (k.lay, which the step indexes with): with
 * the integrity check on and the derived constants resealed (two
 * coordinated upsets, or one before the seal), the layout is checked
 * against the one the configuration makes (a first index moved, the
 * padding byte set, the count and k.n moved together): the accessors
 * refuse with MAGCAL_ERR_CORRUPT_STATE and magcal_check recovers the
 * estimate; with the check off the layout itself must still be one the
 * library makes (a model that is none, a term bit that is none, a first
 * index moved): refused, the estimate not read. */
static void layout_filter(uint8_t integrity)
{
    magcal_config_t c;
    assert_int_equal(magcal_config_default(&c, MAGCAL_MODEL_12), MAGCAL_OK);
    c.aux.terms = (uint8_t)(MAGCAL_TERM_TEMP_BIAS | MAGCAL_TERM_AUX1);
    c.integrity_check = integrity;
    assert_int_equal(magcal_init(&filt, &c), MAGCAL_OK);
}

static void test_layout_upsets(void **state)
{
    (void)state;
    static magcal_filter_t copy;
    if (MAGCAL_MAX_STATES < (int)MAGCAL_MODEL_12 + 6 || MAGCAL_MAX_TERM_STATES_COMPILED < 6) {
        skip(); /* two terms on the 12-state model */
    }
    magcal_estimate_t e0, e;
    layout_filter(1u);
    assert_int_equal(magcal_get_estimate(&filt, &e0), MAGCAL_OK);
    for (int k = 0; k < 3; ++k) {
        memcpy(&copy, &filt, sizeof(copy));
        switch (k) {
        case 0: copy.k.lay.first[2]++; break;
        case 1: copy.k.lay.reserved = 1u; break;
        default:
            copy.k.lay.n++;
            copy.k.n++;
            break;
        }
        magcal_seal_derived(&copy);
        assert_int_equal(magcal_get_estimate(&copy, &e), MAGCAL_ERR_CORRUPT_STATE);
        uint8_t rec = 0u;
        assert_int_equal(magcal_check(&copy, &rec), MAGCAL_OK);
        assert_int_equal(rec, 1u);
        assert_memory_equal(&copy.k.lay, &filt.k.lay, sizeof(filt.k.lay));
        assert_int_equal(magcal_get_estimate(&copy, &e), MAGCAL_OK);
        assert_memory_equal(e.bias_nT, e0.bias_nT, sizeof(e.bias_nT));
    }

    layout_filter(0u);
    for (int k = 0; k < 3; ++k) {
        memcpy(&copy, &filt, sizeof(copy));
        switch (k) {
        case 0: copy.k.lay.model = 10u; break;
        case 1: copy.k.lay.terms |= 0x10u; break;
        default: copy.k.lay.first[0]++; break;
        }
        memset(&e, SENTINEL, sizeof(e));
        assert_int_equal(magcal_get_estimate(&copy, &e), MAGCAL_ERR_CORRUPT_STATE);
        assert_true(all_bytes(&e, sizeof(e), SENTINEL));
    }
    assert_int_equal(magcal_get_estimate(&filt, &e), MAGCAL_OK);
}

/* The frame functions' time and input checks: a POSIX time before year 1
 * (days before 0000-03-01: the calendar's negative era) and one inside
 * the calendar but before the first IGRF epoch are MAGCAL_IGRF_ERR_TIME;
 * a non-finite last position component MAGCAL_IGRF_ERR_NONFINITE; the
 * outputs all zeros on error. */
#define US_BEFORE_YEAR_1 (-INT64_C(100000000000) * INT64_C(1000000)) /* about 1200 BC */
#define US_1850 (-INT64_C(3786825600) * INT64_C(1000000))           /* 1850-01-01 */
static void test_igrf_frames_checks(void **state)
{
    (void)state;
    magcal_real_t y = (magcal_real_t)1.0;
    assert_int_equal(magcal_igrf_unix_year(US_BEFORE_YEAR_1, &y), MAGCAL_IGRF_ERR_TIME);
    assert_int_equal(magcal_igrf_unix_year(US_1850, &y), MAGCAL_IGRF_OK);
    assert_true(y > (magcal_real_t)1849.99 && y < (magcal_real_t)1850.01);
    const magcal_real_t pos[3] = {(magcal_real_t)7000.0, (magcal_real_t)0.0, (magcal_real_t)0.0};
    magcal_igrf_eci_field_t out;
    memset(&out, SENTINEL, sizeof(out));
    assert_int_equal(magcal_igrf_eci(US_1850, pos, MAGCAL_IGRF_MAX_DEGREE, &out), MAGCAL_IGRF_ERR_TIME);
    assert_true(all_bytes(&out, sizeof(out), 0u));
    const magcal_real_t pos_nan[3] = {(magcal_real_t)7000.0, (magcal_real_t)0.0, (magcal_real_t)NAN};
    memset(&out, SENTINEL, sizeof(out));
    assert_int_equal(magcal_igrf_eci(0, pos_nan, MAGCAL_IGRF_MAX_DEGREE, &out), MAGCAL_IGRF_ERR_NONFINITE);
    assert_true(all_bytes(&out, sizeof(out), 0u));
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_config_bounds_and_gap),
        cmocka_unit_test(test_config_fit_limits),
        cmocka_unit_test(test_get_adapt_errors),
        cmocka_unit_test(test_igrf_null_output),
        cmocka_unit_test(test_resealed_upsets),
        cmocka_unit_test(test_integrity_off_count_bounded),
        cmocka_unit_test(test_zero_corrected_field),
        cmocka_unit_test(test_layout_upsets),
        cmocka_unit_test(test_igrf_frames_checks),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
