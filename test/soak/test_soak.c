/* SPDX-License-Identifier: Apache-2.0 */
/* Soak: one simulated year at 1 Hz (31,536,000 steps) in float32 with slow
 * bias drift, a bias step every 30 days and outliers. Asserts that no value
 * goes non-finite, the covariance stays positive definite, no numerical
 * rejection or covariance repair happens, and the bias is tracked within the
 * filter's own 3 sigma. Prints the wall time of each 30-day block (the step
 * cost must not grow; it is printed, not asserted: timing is not a test). */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include <cmocka.h>

#include "magcal/magcal.h"
#include "synth_sample.h"

#define DAY_S 86400L
#define YEAR_STEPS (365L * DAY_S)
#define BLOCK_S (30L * DAY_S)
#define CHECK_EVERY_S 3600L
#define SETTLE_AFTER_STEP_S (12L * 3600L) /* time the filter is given to follow a step */
#define MAX_N 18

static long soak_steps(void)
{
    /* MAGCAL_SOAK_DAYS shortens the run for a quick local try. */
    const char *days = getenv("MAGCAL_SOAK_DAYS");
    return (days != NULL && atol(days) > 0) ? atol(days) * DAY_S : YEAR_STEPS;
}

static int covariance_pd(const magcal_filter_t *f, int n)
{
    magcal_real_t c[MAX_N * MAX_N];
    double l[MAX_N * MAX_N];
    if (magcal_get_covariance(f, c, MAX_N * MAX_N) != MAGCAL_OK) {
        return 0;
    }
    for (int j = 0; j < n; ++j) {
        for (int i = j + 1; i < n; ++i) {
            if ((double)c[i * n + j] != (double)c[j * n + i]) {
                return 0; /* not symmetric */
            }
        }
        double d = (double)c[j * n + j];
        for (int k = 0; k < j; ++k) {
            d -= l[j * n + k] * l[j * n + k];
        }
        if (!(d > 0.0) || !isfinite(d)) {
            return 0;
        }
        l[j * n + j] = sqrt(d);
        for (int i = j + 1; i < n; ++i) {
            double s = (double)c[i * n + j];
            for (int k = 0; k < j; ++k) {
                s -= l[i * n + k] * l[j * n + k];
            }
            l[i * n + j] = s / l[j * n + j];
        }
    }
    return 1;
}

static void test_one_year(void **state)
{
    (void)state;
    const magcal_model_t model = MAGCAL_MODEL_18;
    const long steps = soak_steps();
    synth_config_t sc;
    synth_t gen;
    synth_default_config(&sc, 365u, 1);
    sc.bias_drift_nT_s[0] = 0.3 / 3600.0; /* nT per hour */
    sc.bias_drift_nT_s[1] = -0.2 / 3600.0;
    sc.bias_drift_nT_s[2] = 0.1 / 3600.0;
    sc.step_period_s = (double)BLOCK_S;
    sc.step_nT = 1500.0;
    sc.outlier_prob = 1e-3;
    sc.outlier_nT = 5000.0;
    synth_init(&gen, &sc);

    magcal_config_t cfg;
    magcal_filter_t f;
    magcal_config_default(&cfg, model);
    cfg.ref_sigma_nT = 0;
    cfg.bias_rw_nT_sqrt_s = 0.02f;
    assert_int_equal(magcal_init(&f, &cfg), MAGCAL_OK);

    long checks = 0, outside = 0, nonfinite = 0, numeric = 0;
    double worst_z = 0.0, last_step_t = 0.0;
    clock_t block_start = clock();
    print_message("%ld steps of the %d-state float32 filter; 30-day blocks:\n", steps, (int)model);
    for (long k = 0; k < steps; ++k) {
        synth_sample_t s;
        synth_next(&gen, &s);
        magcal_sample_t m;
        synth_to_sample(&s, &m);
        magcal_result_t r;
        const magcal_status_t st = magcal_step(&f, &m, &r);
        if (st == MAGCAL_REJ_NUMERIC || st == MAGCAL_REJ_COVARIANCE || (r.flags & MAGCAL_FLAG_COV_REPAIRED)) {
            ++numeric;
        }
        if ((r.flags & MAGCAL_FLAG_CAL_VALID) && !(isfinite(r.residual_nT) && isfinite(r.nis))) {
            ++nonfinite;
        }
        const double t = (double)k;
        if (k > 0 && k % BLOCK_S == 0) {
            last_step_t = t; /* synth steps the bias at every block boundary */
        }
        if (k % CHECK_EVERY_S == CHECK_EVERY_S - 1) {
            magcal_estimate_t e;
            assert_int_equal(magcal_get_estimate(&f, &e), MAGCAL_OK);
            for (int i = 0; i < 3; ++i) {
                if (!isfinite(e.bias_nT[i]) || !isfinite(e.bias_sigma_nT[i])) {
                    ++nonfinite;
                }
            }
            assert_true(covariance_pd(&f, (int)model));
            if (t > 6.0 * 3600.0 && t - last_step_t > (double)SETTLE_AFTER_STEP_S) {
                ++checks;
                double z = 0.0;
                for (int i = 0; i < 3; ++i) {
                    z = fmax(z, fabs((double)e.bias_nT[i] - s.bias_nT[i]) / (double)e.bias_sigma_nT[i]);
                }
                worst_z = fmax(worst_z, z);
                outside += (z > 3.0);
            }
        }
        if (k % BLOCK_S == BLOCK_S - 1) {
            const clock_t now = clock();
            magcal_estimate_t e;
            magcal_get_estimate(&f, &e);
            print_message("  day %3ld: %.3f s per million steps, bias error %.1f %.1f %.1f nT (sigma %.1f)\n",
                          (k + 1) / DAY_S, (double)(now - block_start) / CLOCKS_PER_SEC / ((double)BLOCK_S / 1e6),
                          (double)e.bias_nT[0] - s.bias_nT[0], (double)e.bias_nT[1] - s.bias_nT[1],
                          (double)e.bias_nT[2] - s.bias_nT[2], (double)e.bias_sigma_nT[0]);
            block_start = now;
        }
    }
    magcal_counters_t c;
    magcal_get_counters(&f, &c);
    print_message("used %u, outliers %u, bounds %u, inflations %u; %ld hourly checks, %ld outside 3 sigma "
                  "(worst %.2f sigma)\n",
                  (unsigned)c.used, (unsigned)c.rejected[magcal_reject_index(MAGCAL_REJ_OUTLIER)],
                  (unsigned)c.rejected[magcal_reject_index(MAGCAL_REJ_BOUNDS)], (unsigned)c.inflations, checks,
                  outside, worst_z);
    assert_int_equal(nonfinite, 0);
    assert_int_equal(numeric, 0);
    /* Each check is a 3-axis test at 3 sigma (0.8 % expected outside for a
     * consistent filter); allow twice that. */
    assert_true((double)outside <= 0.016 * (double)checks);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_one_year),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
