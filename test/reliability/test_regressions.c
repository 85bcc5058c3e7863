/* SPDX-License-Identifier: Apache-2.0 */
/* Regression tests of the fuzzers (test/fuzz, docs/reliability.md).
 *
 * Every file of test/fuzz/crashes/<harness>/ is an input a fuzzer once
 * found to crash or break an invariant; every file of
 * test/fuzz/corpus/<harness>/ is a seed. Each is replayed through the same
 * harness function, with the same invariant checks, as one CMocka test, so
 * a fixed finding stays fixed and the seeds keep meaning what they mean.
 * A crash file fails here until the finding it reproduces is fixed
 * (docs/reliability.md lists the open ones).
 *
 * Built five times: with FZ_WITH_STEP (the filter harness, both
 * flavours), FZ_WITH_IGRF (the IGRF harness, both flavours),
 * FZ_WITH_LOG (the replay log reader, f64 with host_sim), FZ_WITH_Q31
 * (the fixed-point filter) and FZ_WITH_BATCH (the batch initialiser, both
 * flavours). */
#define _GNU_SOURCE /* opendir, memfd_create in fuzz_log.c */
#include <dirent.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>
#include <math.h>

#include "magcal/magcal.h"

#ifdef FZ_WITH_STEP
#include "fuzz_step.h"
#endif
#ifdef FZ_WITH_LOG
#include "fuzz_log.h"
#endif
#ifdef FZ_WITH_IGRF
#include "fuzz_igrf.h"
#endif
#ifdef FZ_WITH_Q31
#include "fuzz_q31.h"
#endif
#ifdef FZ_WITH_BATCH
#include "fuzz_batch.h"
#endif

typedef int (*fz_run_fn)(const uint8_t *data, size_t size, fz_fail_t *fail);

typedef struct {
    char path[1024];
    fz_run_fn run;
} replay_t;

#define MAX_FILES 512
#define FZ_MAX_INPUT (1u << 20)

static replay_t replays[MAX_FILES];
static struct CMUnitTest tests[MAX_FILES + 4];
static char names[MAX_FILES][160];
static size_t n_tests;

static void replay_file(void **state)
{
    const replay_t *rp = (const replay_t *)*state;
    FILE *f = fopen(rp->path, "rb");
    assert_non_null(f);
    static uint8_t buf[FZ_MAX_INPUT];
    const size_t n = fread(buf, 1, sizeof buf, f);
    fclose(f);
    assert_true(n < sizeof buf);
    fz_fail_t fail;
    const int bad = rp->run(buf, n, &fail);
    if (bad) {
        print_error("%s: %s\n", rp->path, fail.msg);
    }
    assert_int_equal(bad, 0);
}

static int name_order(const void *a, const void *b)
{
    return strcmp(*(const char *const *)a, *(const char *const *)b);
}

/* One test per file of dir (sorted; none is an error only for crashes/). */
static size_t add_dir(const char *root, const char *dir, const char *label, fz_run_fn run)
{
    char path[1024];
    const int w = snprintf(path, sizeof path, "%s/%s", root, dir);
    if (w < 0 || (size_t)w >= sizeof path) {
        return 0;
    }
    DIR *d = opendir(path);
    if (d == NULL) {
        return 0;
    }
    char *entries[MAX_FILES];
    size_t count = 0;
    struct dirent *e;
    while ((e = readdir(d)) != NULL && count < MAX_FILES) {
        if (e->d_name[0] == '.') {
            continue;
        }
        entries[count++] = strdup(e->d_name);
    }
    closedir(d);
    qsort(entries, count, sizeof entries[0], name_order);
    size_t added = 0;
    for (size_t i = 0; i < count && n_tests < MAX_FILES; ++i) {
        replay_t *rp = &replays[n_tests];
        const int w1 = snprintf(rp->path, sizeof rp->path, "%s/%s", path, entries[i]);
        const int w2 = snprintf(names[n_tests], sizeof names[n_tests], "%s/%s", label, entries[i]);
        if (w1 < 0 || (size_t)w1 >= sizeof rp->path || w2 < 0 || (size_t)w2 >= sizeof names[n_tests]) {
            fprintf(stderr, "path too long: %s/%s\n", path, entries[i]);
            free(entries[i]);
            continue;
        }
        rp->run = run;
        struct CMUnitTest t = {names[n_tests], replay_file, NULL, NULL, rp};
        tests[n_tests++] = t;
        ++added;
        free(entries[i]);
    }
    return added;
}

#ifdef FZ_WITH_STEP
/* Finding F3 (docs/reliability.md): check_time computes t_us - t_prev_us
 * before comparing, a signed overflow (undefined behaviour) for times far
 * apart on the int64 clock. Documented behaviour: a later sample more than
 * max_gap_s after the previous one is MAGCAL_REJ_TIME_JUMP, an earlier one
 * MAGCAL_REJ_TIME_NOT_INCREASING; the covariance stays positive. */
static void sample_at(magcal_sample_t *s, int64_t t_us)
{
    memset(s, 0, sizeof *s);
    s->t_us = t_us;
    s->b_nT[0] = (magcal_real_t)30000;
    s->b_nT[1] = (magcal_real_t)-20000;
    s->b_nT[2] = (magcal_real_t)25000;
    s->href_nT = (magcal_real_t)43874.8;
}

static void assert_variances_positive(const magcal_filter_t *filt)
{
    magcal_estimate_t e;
    assert_int_equal(magcal_get_estimate(filt, &e), MAGCAL_OK);
    for (int i = 0; i < 3; ++i) {
        assert_true(e.bias_sigma_nT[i] > 0);
    }
    for (int i = 0; i < 6; ++i) {
        assert_true(e.D_sigma[i] > 0);
    }
}

static void time_extremes(void **state)
{
    (void)state;
    static magcal_filter_t filt;
    magcal_config_t cfg;
    magcal_sample_t s;
    assert_int_equal(magcal_config_default(&cfg, MAGCAL_MODEL_9), MAGCAL_OK);
    assert_int_equal(magcal_init(&filt, &cfg), MAGCAL_OK);

    sample_at(&s, INT64_MIN + 1);
    assert_int_equal(magcal_step(&filt, &s, NULL), MAGCAL_OK);
    sample_at(&s, INT64_MAX);
    assert_int_equal(magcal_step(&filt, &s, NULL), MAGCAL_REJ_TIME_JUMP);
    assert_variances_positive(&filt);
    /* the origin moved to INT64_MAX: the next sample at the other end is earlier */
    sample_at(&s, INT64_MIN + 1);
    assert_int_equal(magcal_step(&filt, &s, NULL), MAGCAL_REJ_TIME_NOT_INCREASING);
    assert_variances_positive(&filt);
}

/* The covariance of an initialised filter: finite, symmetric, positive
 * definite (Cholesky in double). */
static void assert_covariance_pd(const magcal_filter_t *filt, int n)
{
    magcal_real_t cov[MAGCAL_MAX_STATES * MAGCAL_MAX_STATES];
    double a[MAGCAL_MAX_STATES * MAGCAL_MAX_STATES];
    double w[MAGCAL_MAX_STATES * MAGCAL_MAX_STATES];
    assert_int_equal(magcal_get_covariance(filt, cov, (uint32_t)(n * n)), MAGCAL_OK);
    for (int i = 0; i < n * n; ++i) {
        a[i] = (double)cov[i];
    }
    assert_int_equal(fz_cholesky_pd(a, n, w), 0);
}

/* Sigmas whose normalised square overflows (huge) or underflows (tiny)
 * the scalar type. */
#if MAGCAL_REAL_IS_DOUBLE
#define F1_HUGE 1e200
#define F1_TINY 1e-200
#else
#define F1_HUGE 1e30f
#define F1_TINY 1e-30f
#endif

/* Finding F1 (docs/reliability.md), by direct calls: a finite positive
 * sigma is either refused (MAGCAL_ERR_CFG_INITIAL_SIGMA, MAGCAL_ERR_LOAD_SIGMA)
 * or gives a finite positive definite covariance. */
static void sigma_extremes(void **state)
{
    (void)state;
    static magcal_filter_t filt;
    const magcal_real_t values[2] = {F1_HUGE, F1_TINY};
    for (int k = 0; k < 2; ++k) {
        magcal_config_t cfg;
        assert_int_equal(magcal_config_default(&cfg, MAGCAL_MODEL_18), MAGCAL_OK);
        cfg.init_bias_sigma_nT = values[k];
        const magcal_status_t st = magcal_init(&filt, &cfg);
        if (st != MAGCAL_ERR_CFG_INITIAL_SIGMA) {
            print_message("init_bias_sigma_nT = %g: %s\n", (double)values[k], magcal_status_str(st));
            assert_int_equal(st, MAGCAL_OK);
            assert_variances_positive(&filt);
            assert_covariance_pd(&filt, 18);
        }

        assert_int_equal(magcal_config_default(&cfg, MAGCAL_MODEL_18), MAGCAL_OK);
        assert_int_equal(magcal_init(&filt, &cfg), MAGCAL_OK);
        magcal_calibration_t cal;
        memset(&cal, 0, sizeof cal);
        const magcal_status_t ld = magcal_load(&filt, &cal, (magcal_real_t)100, (magcal_real_t)0.01, values[k]);
        if (ld != MAGCAL_ERR_LOAD_SIGMA) {
            print_message("load k_sigma_nT = %g: %s\n", (double)values[k], magcal_status_str(ld));
            assert_int_equal(ld, MAGCAL_OK);
            assert_covariance_pd(&filt, 18);
        }
    }
}

/* Finding F5 (docs/reliability.md): magcal_apply with finite inputs gives a
 * finite result or MAGCAL_ERR_ARG. */
static void apply_extremes(void **state)
{
    (void)state;
    static magcal_filter_t filt;
    magcal_config_t cfg;
    assert_int_equal(magcal_config_default(&cfg, MAGCAL_MODEL_9), MAGCAL_OK);
    assert_int_equal(magcal_init(&filt, &cfg), MAGCAL_OK);
    magcal_calibration_t cal;
    memset(&cal, 0, sizeof cal);
    cal.D[0] = (magcal_real_t)0.4; /* I + D eigenvalue 1.4: inside the default bounds */
#if MAGCAL_REAL_IS_DOUBLE
    const magcal_real_t big = 1.7e308;
#else
    const magcal_real_t big = 3.0e38f;
#endif
    assert_int_equal(magcal_load(&filt, &cal, (magcal_real_t)100, (magcal_real_t)0.01, (magcal_real_t)100), MAGCAL_OK);
    const magcal_real_t b[3] = {big, (magcal_real_t)0, (magcal_real_t)0};
    magcal_real_t out[3] = {(magcal_real_t)7, (magcal_real_t)7, (magcal_real_t)7};
    const magcal_status_t st = magcal_apply(&filt, b, NULL, out);
    if (st == MAGCAL_OK) {
        for (int i = 0; i < 3; ++i) {
            assert_true(isfinite((double)out[i]));
        }
    } else {
        assert_int_equal(st, MAGCAL_ERR_ARG);
    }
}
#endif

#ifdef FZ_WITH_IGRF
#include "magcal/magcal_igrf.h"

/* Finding F6 (docs/reliability.md): next to the polar axis the ECEF field
 * keeps the magnitude of the NED field. */
static void ecef_near_axis(void **state)
{
    (void)state;
#if MAGCAL_REAL_IS_DOUBLE
    const magcal_real_t pos[2][3] = {{9.4920232174599822e-298, -5.1583556021474532e-162, -58558.93797207599},
                                     {1e-170, 0.0, 7000.0}};
#else
    const magcal_real_t pos[2][3] = {{3.2863576e-23f, 0.0f, -60000.0f}, {1e-22f, 0.0f, 7000.0f}};
#endif
    for (int k = 0; k < 2; ++k) {
        magcal_igrf_field_t out;
        const magcal_igrf_status_t st = magcal_igrf_ecef((magcal_real_t)2020.5, pos[k], 13, &out);
        assert_int_equal(st, MAGCAL_IGRF_OK);
        double ecef = 0.0;
        for (int i = 0; i < 3; ++i) {
            ecef += (double)out.ecef_nT[i] * (double)out.ecef_nT[i];
        }
        const double f = (double)out.f_nT;
        print_message("pos %d: f %.9g nT, |ecef| %.9g nT\n", k, f, sqrt(ecef));
        assert_true(fabs(sqrt(ecef) - f) <= 1e-4 * f);
    }
}
#endif

int main(void)
{
    const char *root = getenv("MAGCAL_SOURCE_DIR");
    if (root == NULL) {
        fprintf(stderr, "MAGCAL_SOURCE_DIR is not set (ctest sets it)\n");
        return 1;
    }
    size_t seeds = 0;
#ifdef FZ_WITH_STEP
    seeds += add_dir(root, "test/fuzz/corpus/step", "seed/step", fz_step_run);
    (void)add_dir(root, "test/fuzz/crashes/step", "crash/step", fz_step_run);
    {
        const struct CMUnitTest direct[3] = {cmocka_unit_test(time_extremes), cmocka_unit_test(sigma_extremes),
                                             cmocka_unit_test(apply_extremes)};
        for (int i = 0; i < 3; ++i) {
            tests[n_tests++] = direct[i];
        }
    }
#endif
#ifdef FZ_WITH_LOG
    seeds += add_dir(root, "test/fuzz/corpus/log", "seed/log", fz_log_run);
    (void)add_dir(root, "test/fuzz/crashes/log", "crash/log", fz_log_run);
#endif
#ifdef FZ_WITH_IGRF
    seeds += add_dir(root, "test/fuzz/corpus/igrf", "seed/igrf", fz_igrf_run);
    (void)add_dir(root, "test/fuzz/crashes/igrf", "crash/igrf", fz_igrf_run);
    {
        const struct CMUnitTest t = cmocka_unit_test(ecef_near_axis);
        tests[n_tests++] = t;
    }
#endif
#ifdef FZ_WITH_Q31
    seeds += add_dir(root, "test/fuzz/corpus/q31", "seed/q31", fz_q31_run);
    (void)add_dir(root, "test/fuzz/crashes/q31", "crash/q31", fz_q31_run);
#endif
#ifdef FZ_WITH_BATCH
    seeds += add_dir(root, "test/fuzz/corpus/batch", "seed/batch", fz_batch_run);
    (void)add_dir(root, "test/fuzz/crashes/batch", "crash/batch", fz_batch_run);
#endif
    if (seeds == 0) {
        fprintf(stderr, "no seed corpus under %s/test/fuzz/corpus\n", root);
        return 1;
    }
    return _cmocka_run_group_tests("reliability_regressions", tests, n_tests, NULL, NULL);
}
