/* SPDX-License-Identifier: Apache-2.0 */
/* Convergence on synthetic data with known truth (test/support/synth.h):
 * every parameter within 3 sigma, the calibrated residual at the sensor
 * noise floor, the torquer model needed when torquers run, and covariance
 * consistency (NEES) over 30 seeds. Fixed seeds throughout. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>

#include "magcal/magcal.h"
#include "synth.h"

#define N_SAMPLES 6000      /* 100 min at 1 Hz, about one orbit */
#define N_NEES_SAMPLES N_SAMPLES
#ifdef MAGCAL_TEST_ON_TARGET
#define N_NEES_SEEDS 10     /* emulated targets: the 30-seed run takes 7 minutes on a soft-float core */
#else
#define N_NEES_SEEDS 30
#endif
#define MAX_N 18
#define Z_975 1.959964      /* standard normal 97.5 % quantile */

typedef enum { TRUTH_NO_K, TRUTH_DIAG_K, TRUTH_FULL_K } truth_kind_t;

typedef struct {
    int n;
    double est[MAX_N];
    double truth[MAX_N];
    double cov[MAX_N * MAX_N];
    double rms_final_nT;
    double rms_floor_nT;
    uint32_t used;
    int converged;
} run_t;

static synth_sample_t samples[N_SAMPLES];

/* Pack bias, D and the K entries the model has into the state order. */
static void pack(int n, const double bias[3], const double d[6], const double k[3][3], double *x)
{
    for (int i = 0; i < 3; ++i) {
        x[i] = bias[i];
    }
    for (int i = 0; i < 6; ++i) {
        x[3 + i] = d[i];
    }
    if (n == 12) {
        for (int i = 0; i < 3; ++i) {
            x[9 + i] = k[i][i];
        }
    } else if (n == 18) {
        for (int i = 0; i < 9; ++i) {
            x[9 + i] = k[i / 3][i % 3];
        }
    }
}

static void run_case(magcal_model_t model, truth_kind_t kind, int lag, uint64_t seed, int n_samples, run_t *out)
{
    if ((int)model > MAGCAL_MAX_MODEL) {
        skip(); /* this build was configured with a smaller MAGCAL_MAX_MODEL */
    }
    synth_config_t sc;
    synth_default_config(&sc, seed, kind != TRUTH_NO_K);
    sc.lag = lag;
    if (kind == TRUTH_DIAG_K) {
        for (int i = 0; i < 3; ++i) {
            for (int j = 0; j < 3; ++j) {
                if (i != j) {
                    sc.truth.K_nT[i][j] = 0.0;
                }
            }
        }
    }
    if (kind == TRUTH_NO_K) {
        sc.duty_hold_s = 0.0;
    }
    synth_t gen;
    synth_init(&gen, &sc);

    magcal_config_t cfg;
    magcal_filter_t f;
    assert_int_equal(magcal_config_default(&cfg, model), MAGCAL_OK);
    for (int i = 0; i < 3; ++i) {
        cfg.sensor_noise_nT[i] = (magcal_real_t)sc.noise_nT[i];
    }
    cfg.ref_sigma_nT = 0.0f; /* the synthetic reference is exact */
    cfg.duty_lag = (uint8_t)lag;
    assert_int_equal(magcal_init(&f, &cfg), MAGCAL_OK);

    for (int k = 0; k < n_samples; ++k) {
        synth_next(&gen, &samples[k]);
        magcal_sample_t s;
        s.t_us = samples[k].t_us;
        for (int i = 0; i < 3; ++i) {
            s.b_nT[i] = (magcal_real_t)samples[k].b_nT[i];
            s.duty[i] = (magcal_real_t)samples[k].duty[i];
        }
        s.href_nT = (magcal_real_t)samples[k].href_nT;
        s.href_sigma_nT = 0.0f;
        magcal_result_t r;
        const magcal_status_t st = magcal_step(&f, &s, &r);
        /* Valid inputs: never an input rejection, never a numerical failure. */
        assert_true(st == MAGCAL_OK || st == MAGCAL_REJ_OUTLIER || st == MAGCAL_REJ_BOUNDS ||
                    (st == MAGCAL_REJ_NO_DUTY_HISTORY && k == 0));
        assert_int_equal(r.flags & MAGCAL_FLAG_COV_REPAIRED, 0);
    }

    magcal_estimate_t e;
    assert_int_equal(magcal_get_estimate(&f, &e), MAGCAL_OK);
    const int n = (int)model;
    out->n = n;
    double bias[3], d[6], kk[3][3];
    for (int i = 0; i < 3; ++i) {
        bias[i] = (double)e.bias_nT[i];
        for (int j = 0; j < 3; ++j) {
            kk[i][j] = (double)e.K_nT[i][j];
        }
    }
    for (int i = 0; i < 6; ++i) {
        d[i] = (double)e.D[i];
    }
    pack(n, bias, d, kk, out->est);
    pack(n, sc.truth.bias_nT, sc.truth.D, sc.truth.K_nT, out->truth);
    magcal_real_t cov[MAX_N * MAX_N];
    assert_int_equal(magcal_get_covariance(&f, cov, MAX_N * MAX_N), MAGCAL_OK);
    for (int i = 0; i < n * n; ++i) {
        out->cov[i] = (double)cov[i];
    }
    out->converged = e.converged;

    magcal_counters_t c;
    assert_int_equal(magcal_get_counters(&f, &c), MAGCAL_OK);
    out->used = c.used;

    /* Residual of the final calibration over every sample, and the floor
     * a perfect calibration leaves. */
    double ss = 0.0, sf = 0.0;
    for (int k = 0; k < n_samples; ++k) {
        magcal_real_t b[3], u[3], y[3];
        for (int i = 0; i < 3; ++i) {
            b[i] = (magcal_real_t)samples[k].b_nT[i];
            const double ui = (lag && k > 0) ? samples[k - 1].duty[i] : (lag ? 0.0 : samples[k].duty[i]);
            u[i] = (magcal_real_t)ui;
        }
        assert_int_equal(magcal_apply(&f, b, u, y), MAGCAL_OK);
        const double mag = sqrt((double)y[0] * (double)y[0] + (double)y[1] * (double)y[1] + (double)y[2] * (double)y[2]);
        const double res = mag - samples[k].href_nT;
        ss += res * res;
        sf += samples[k].floor_nT * samples[k].floor_nT;
    }
    out->rms_final_nT = sqrt(ss / n_samples);
    out->rms_floor_nT = sqrt(sf / n_samples);
}

/* e^T P^-1 e by Cholesky in double. */
static double nees(const run_t *r)
{
    const int n = r->n;
    double l[MAX_N * MAX_N], e[MAX_N], y[MAX_N];
    memset(l, 0, sizeof(l));
    for (int j = 0; j < n; ++j) {
        double s = r->cov[j * n + j];
        for (int k = 0; k < j; ++k) {
            s -= l[j * n + k] * l[j * n + k];
        }
        assert_true(s > 0.0);
        l[j * n + j] = sqrt(s);
        for (int i = j + 1; i < n; ++i) {
            double t = r->cov[i * n + j];
            for (int k = 0; k < j; ++k) {
                t -= l[i * n + k] * l[j * n + k];
            }
            l[i * n + j] = t / l[j * n + j];
        }
    }
    for (int i = 0; i < n; ++i) {
        e[i] = r->est[i] - r->truth[i];
    }
    /* Solve L y = e; NEES = |y|^2. */
    double q = 0.0;
    for (int i = 0; i < n; ++i) {
        double s = e[i];
        for (int k = 0; k < i; ++k) {
            s -= l[i * n + k] * y[k];
        }
        y[i] = s / l[i * n + i];
        q += y[i] * y[i];
    }
    return q;
}

static void assert_within_3_sigma(const run_t *r)
{
    for (int i = 0; i < r->n; ++i) {
        const double sigma = sqrt(r->cov[i * r->n + i]);
        const double z = (r->est[i] - r->truth[i]) / sigma;
        if (!(fabs(z) <= 3.0)) {
            fail_msg("state %d: estimate %.6g, truth %.6g, sigma %.3g (%.2f sigma)", i, r->est[i], r->truth[i],
                     sigma, z);
        }
    }
}

/* A well-specified model uses (nearly) every sample: the 5-sigma gate may
 * catch a rare tail sample, nothing else is rejected. */
static void assert_used_nearly_all(const run_t *r, int n_samples)
{
    assert_true(r->used >= (uint32_t)(n_samples - n_samples / 200));
}

static void assert_at_floor(const run_t *r)
{
    print_message("residual %.2f nT, floor %.2f nT (ratio %.3f)\n", r->rms_final_nT, r->rms_floor_nT,
                  r->rms_final_nT / r->rms_floor_nT);
    assert_true(fabs(r->rms_final_nT / r->rms_floor_nT - 1.0) <= 0.10);
}

static void test_model9_no_torquers(void **state)
{
    (void)state;
    static run_t r;
    run_case(MAGCAL_MODEL_9, TRUTH_NO_K, 0, 11u, N_SAMPLES, &r);
    assert_used_nearly_all(&r, N_SAMPLES);
    assert_within_3_sigma(&r);
    assert_at_floor(&r);
    assert_true(r.converged);
}

static void test_model12_diagonal_coupling(void **state)
{
    (void)state;
    static run_t r;
    run_case(MAGCAL_MODEL_12, TRUTH_DIAG_K, 0, 12u, N_SAMPLES, &r);
    assert_used_nearly_all(&r, N_SAMPLES);
    assert_within_3_sigma(&r);
    assert_at_floor(&r);
    assert_true(r.converged);
}

static void test_model18_full_coupling(void **state)
{
    (void)state;
    static run_t r;
    run_case(MAGCAL_MODEL_18, TRUTH_FULL_K, 0, 13u, N_SAMPLES, &r);
    assert_used_nearly_all(&r, N_SAMPLES);
    assert_within_3_sigma(&r);
    assert_at_floor(&r);
    assert_true(r.converged);
}

static void test_model18_lag1(void **state)
{
    (void)state;
    static run_t r;
    run_case(MAGCAL_MODEL_18, TRUTH_FULL_K, 1, 14u, N_SAMPLES, &r);
    assert_used_nearly_all(&r, N_SAMPLES);
    assert_within_3_sigma(&r);
    assert_at_floor(&r);
}

/* With full torquer coupling in the data, the 18-state model reaches the
 * floor and the 9-state model (no torquer term) cannot. */
static void test_coupling_needs_model18(void **state)
{
    (void)state;
    static run_t r18, r9;
    run_case(MAGCAL_MODEL_18, TRUTH_FULL_K, 0, 15u, N_SAMPLES, &r18);
    run_case(MAGCAL_MODEL_9, TRUTH_FULL_K, 0, 15u, N_SAMPLES, &r9);
    assert_at_floor(&r18);
    print_message("9-state on coupled data: residual %.1f nT, floor %.1f nT\n", r9.rms_final_nT, r9.rms_floor_nT);
    assert_true(r9.rms_final_nT > 1.10 * r9.rms_floor_nT);
}

/* Wilson-Hilferty approximation of the chi-square quantile with k dof. */
static double chi2_quantile(double k, double z)
{
    const double c = 2.0 / (9.0 * k);
    const double t = 1.0 - c + z * sqrt(c);
    return k * t * t * t;
}

/* Average NEES over N_NEES_SEEDS runs: the sum of independent chi-square(n)
 * values is chi-square(seeds * n), so the average lies in
 * [q(0.025), q(0.975)] / seeds with 95 % probability when the covariance
 * is consistent. */
static void nees_case(magcal_model_t model, truth_kind_t kind)
{
    static run_t r;
    double sum = 0.0;
    for (int s = 0; s < N_NEES_SEEDS; ++s) {
        run_case(model, kind, 0, 1000u + (uint64_t)s, N_NEES_SAMPLES, &r);
        sum += nees(&r);
    }
    const double dof = (double)N_NEES_SEEDS * (double)model;
    const double avg = sum / N_NEES_SEEDS;
    const double lo = chi2_quantile(dof, -Z_975) / N_NEES_SEEDS;
    const double hi = chi2_quantile(dof, Z_975) / N_NEES_SEEDS;
    print_message("model %d: average NEES %.2f, 95%% interval [%.2f, %.2f]\n", (int)model, avg, lo, hi);
    assert_true(avg >= lo && avg <= hi);
}

static void test_nees_model9(void **state)
{
    (void)state;
    nees_case(MAGCAL_MODEL_9, TRUTH_NO_K);
}

static void test_nees_model12(void **state)
{
    (void)state;
    nees_case(MAGCAL_MODEL_12, TRUTH_DIAG_K);
}

static void test_nees_model18(void **state)
{
    (void)state;
    nees_case(MAGCAL_MODEL_18, TRUTH_FULL_K);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_model9_no_torquers),
        cmocka_unit_test(test_model12_diagonal_coupling),
        cmocka_unit_test(test_model18_full_coupling),
        cmocka_unit_test(test_model18_lag1),
        cmocka_unit_test(test_coupling_needs_model18),
        cmocka_unit_test(test_nees_model9),
        cmocka_unit_test(test_nees_model12),
        cmocka_unit_test(test_nees_model18),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
