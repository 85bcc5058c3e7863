/* SPDX-License-Identifier: Apache-2.0 */
/* Batch TWOSTEP initialiser on synthetic data with known truth
 * (test/support/synth.h): every model within 3 sigma of truth, exact
 * recovery without noise, the degenerate-data statuses, and the warm start
 * of the filter against a cold start. Fixed seeds throughout. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include <cmocka.h>

#include "magcal/magcal.h"
#include "magcal/magcal_batch.h"
#include "near.h"
#include "synth.h"

#define MAX_N 18
#define N_SOLVE 4000        /* samples of the known-truth solves */
#define N_WARM_TOTAL 6000   /* warm-start comparison: samples in all */
#define N_WARM_COLLECT 1500 /* of which the batch collects */
#define Z_MAX 3.0
#define PI 3.14159265358979323846

static magcal_batch_t batch;
static magcal_filter_t filt_cold, filt_warm;

static void to_sample(const synth_sample_t *s, magcal_sample_t *out)
{
    memset(out, 0, sizeof(*out));
    out->t_us = s->t_us;
    for (int i = 0; i < 3; ++i) {
        out->b_nT[i] = (magcal_real_t)s->b_nT[i];
        out->duty[i] = (magcal_real_t)s->duty[i];
    }
    out->href_nT = (magcal_real_t)s->href_nT;
}

/* Truth in state order for a model. */
static void pack_truth(int n, const synth_truth_t *t, double *x)
{
    for (int i = 0; i < 3; ++i) {
        x[i] = t->bias_nT[i];
    }
    for (int i = 0; i < 6; ++i) {
        x[3 + i] = t->D[i];
    }
    if (n == 12) {
        for (int i = 0; i < 3; ++i) {
            x[9 + i] = t->K_nT[i][i];
        }
    } else if (n == 18) {
        for (int i = 0; i < 9; ++i) {
            x[9 + i] = t->K_nT[i / 3][i % 3];
        }
    }
}

static void pack_cal(int n, const magcal_calibration_t *c, double *x)
{
    for (int i = 0; i < 3; ++i) {
        x[i] = (double)c->bias_nT[i];
    }
    for (int i = 0; i < 6; ++i) {
        x[3 + i] = (double)c->D[i];
    }
    if (n == 12) {
        for (int i = 0; i < 3; ++i) {
            x[9 + i] = (double)c->K_nT[i][i];
        }
    } else if (n == 18) {
        for (int i = 0; i < 9; ++i) {
            x[9 + i] = (double)c->K_nT[i / 3][i % 3];
        }
    }
}

static void synth_for_model(int n, uint64_t seed, synth_config_t *sc)
{
    synth_default_config(sc, seed, n > 9);
    if (n == 9) {
        sc->duty_hold_s = 0.0;
    }
    if (n == 12) {
        for (int i = 0; i < 3; ++i) {
            for (int j = 0; j < 3; ++j) {
                if (i != j) {
                    sc->truth.K_nT[i][j] = 0.0;
                }
            }
        }
    }
}

static void batch_config(int n, double noise_nT, double ref_nT, magcal_config_t *cfg)
{
    assert_int_equal(magcal_config_default(cfg, (magcal_model_t)n), MAGCAL_OK);
    for (int i = 0; i < 3; ++i) {
        cfg->sensor_noise_nT[i] = (magcal_real_t)noise_nT;
    }
    cfg->ref_sigma_nT = (magcal_real_t)ref_nT;
}

/* Solve a synthetic run; returns the solve status, fills est/cov. */
static magcal_status_t solve_synth(const synth_config_t *sc, const magcal_config_t *cfg, int n_samples,
                                   magcal_calibration_t *cal, magcal_real_t *cov)
{
    assert_int_equal(magcal_batch_init(&batch, cfg, NULL), MAGCAL_OK);
    synth_t gen;
    synth_init(&gen, sc);
    for (int k = 0; k < n_samples; ++k) {
        synth_sample_t s;
        magcal_sample_t m;
        synth_next(&gen, &s);
        to_sample(&s, &m);
        assert_int_equal(magcal_batch_add(&batch, &m), MAGCAL_OK);
    }
    return magcal_batch_solve(&batch, cal, cov, MAX_N * MAX_N);
}

static void check_within_sigma(int n)
{
    if (n > MAGCAL_MAX_STATES) {
        skip();
    }
    synth_config_t sc;
    synth_for_model(n, 11u + (uint64_t)n, &sc);
    /* The sensor noise; the synthetic |H| is exact, so the reference
     * sigma is (nearly) zero. */
    magcal_config_t cfg;
    batch_config(n, 100.0, 1e-3, &cfg);
    magcal_calibration_t cal;
    static magcal_real_t cov[MAX_N * MAX_N];
    const magcal_status_t st = solve_synth(&sc, &cfg, N_SOLVE, &cal, cov);
    assert_int_equal(st, MAGCAL_OK);
    double x[MAX_N], t[MAX_N], zmax = 0.0, chi2 = 0.0;
    pack_cal(n, &cal, x);
    pack_truth(n, &sc.truth, t);
    for (int i = 0; i < n; ++i) {
        const double sg = sqrt((double)cov[i * n + i]);
        assert_true(sg > 0.0);
        const double z = (x[i] - t[i]) / sg;
        if (fabs(z) > zmax) {
            zmax = fabs(z);
        }
        chi2 += z * z;
        print_message("  z[%d] = %+.4f\n", i, z);
        if (!(fabs(z) <= Z_MAX)) {
            fail_msg("model %d state %d: estimate %.6g truth %.6g sigma %.3g (z = %.2f)", n, i, x[i], t[i], sg, z);
        }
    }
    magcal_batch_info_t info;
    assert_int_equal(magcal_batch_get_info(&batch, &info), MAGCAL_OK);
    print_message("model %d: max |z| %.2f, sum z^2 %.1f (n = %d), %u GN iterations, rho b %.3g D %.3g K %.3g\n", n,
                  zmax, chi2, n, (unsigned)info.iterations, (double)info.rho_bias, (double)info.rho_d, (double)info.rho_k);
    assert_true(info.iterations >= 1u && info.iterations <= MAGCAL_BATCH_MAX_ITER);
}

static void test_within_sigma_9(void **state)
{
    (void)state;
    check_within_sigma(9);
}

static void test_within_sigma_12(void **state)
{
    (void)state;
    check_within_sigma(12);
}

static void test_within_sigma_18(void **state)
{
    (void)state;
    check_within_sigma(18);
}

/* Without noise the solution is the truth: to ~1e-6 relative in double
 * (the scale of each group: 1 for D, |b| and |K| in nT), ~1e-3 in float. */
static void check_exact(int n)
{
    if (n > MAGCAL_MAX_STATES) {
        skip();
    }
    synth_config_t sc;
    synth_for_model(n, 5u, &sc);
    for (int i = 0; i < 3; ++i) {
        sc.noise_nT[i] = 0.0;
    }
    magcal_config_t cfg;
    /* 0.5 nT: the configured noise only weights the samples here, and a
     * float32 filter refuses one below 0.2 nT (4e-6 of field_norm_nT). */
    batch_config(n, 0.5, 0.0, &cfg);
    magcal_calibration_t cal;
    static magcal_real_t cov[MAX_N * MAX_N];
    assert_int_equal(solve_synth(&sc, &cfg, 2000, &cal, cov), MAGCAL_OK);
    double x[MAX_N], t[MAX_N];
    pack_cal(n, &cal, x);
    pack_truth(n, &sc.truth, t);
    const double tol_rel = MAGCAL_REAL_IS_DOUBLE ? 1e-6 : 2e-3;
    const double sc_b = 50000.0; /* errors relative to the field norm for b, K */
    double worst = 0.0;
    for (int i = 0; i < n; ++i) {
        const double scale = (i >= 3 && i < 9) ? 1.0 : sc_b;
        const double rel = fabs(x[i] - t[i]) / scale;
        if (rel > worst) {
            worst = rel;
        }
        if (!(rel <= tol_rel)) {
            fail_msg("model %d state %d: %.9g vs truth %.9g (relative %.3g)", n, i, x[i], t[i], rel);
        }
    }
    print_message("model %d noise-free: worst relative error %.3g\n", n, worst);
}

static void test_exact_9(void **state)
{
    (void)state;
    check_exact(9);
}

static void test_exact_12(void **state)
{
    (void)state;
    check_exact(12);
}

static void test_exact_18(void **state)
{
    (void)state;
    check_exact(18);
}

/* No rotation: the field keeps one direction in the sensor frame while
 * its magnitude sweeps 20,000-50,000 nT. Only the projections on that
 * direction are observable: ROTATION for every model. */
static void check_no_rotation(int n)
{
    if (n > MAGCAL_MAX_STATES) {
        skip();
    }
    synth_truth_t truth;
    synth_default_truth(&truth, n > 9);
    magcal_config_t cfg;
    batch_config(n, 100.0, 1e-3, &cfg);
    assert_int_equal(magcal_batch_init(&batch, &cfg, NULL), MAGCAL_OK);
    uint64_t rng = 99u;
    const double dir[3] = {0.48, -0.6, 0.64};
    double duty[3] = {0.0, 0.0, 0.0};
    for (int k = 0; k < 3000; ++k) {
        const double h = 35000.0 + 15000.0 * sin(2.0 * PI * (double)k / 1500.0);
        if (k % 7 == 0) {
            for (int i = 0; i < 3; ++i) {
                duty[i] = 2.0 * synth_uniform(&rng) - 1.0;
            }
        }
        /* B = (I + D)^-1 (h dir + b + K u + eps), I + D inverted to first
         * order is enough: the statement is about the geometry. */
        double v[3], b[3];
        for (int i = 0; i < 3; ++i) {
            v[i] = h * dir[i] + truth.bias_nT[i] + 100.0 * synth_normal(&rng);
            for (int j = 0; j < 3; ++j) {
                v[i] += truth.K_nT[i][j] * duty[j];
            }
        }
        const double d[3][3] = {{truth.D[0], truth.D[3], truth.D[4]},
                                {truth.D[3], truth.D[1], truth.D[5]},
                                {truth.D[4], truth.D[5], truth.D[2]}};
        for (int i = 0; i < 3; ++i) {
            b[i] = v[i] - (d[i][0] * v[0] + d[i][1] * v[1] + d[i][2] * v[2]);
        }
        magcal_sample_t m;
        memset(&m, 0, sizeof(m));
        m.t_us = (int64_t)k * 1000000;
        for (int i = 0; i < 3; ++i) {
            m.b_nT[i] = (magcal_real_t)b[i];
            m.duty[i] = (magcal_real_t)duty[i];
        }
        m.href_nT = (magcal_real_t)h;
        assert_int_equal(magcal_batch_add(&batch, &m), MAGCAL_OK);
    }
    magcal_calibration_t cal;
    memset(&cal, 0x5a, sizeof(cal));
    const magcal_calibration_t untouched = cal;
    static magcal_real_t cov[MAX_N * MAX_N];
    const magcal_status_t st = magcal_batch_solve(&batch, &cal, cov, MAX_N * MAX_N);
    assert_int_equal(st, MAGCAL_BATCH_ERR_ROTATION);
    assert_memory_equal(&cal, &untouched, sizeof(cal)); /* no meaningless estimate written */
    magcal_estimate_t est;
    assert_int_equal(magcal_batch_get_estimate(&batch, &est), MAGCAL_BATCH_ERR_NOT_SOLVED);
    magcal_batch_info_t info;
    assert_int_equal(magcal_batch_get_info(&batch, &info), MAGCAL_OK);
    magcal_batch_options_t opt;
    assert_int_equal(magcal_batch_options_default(&opt), MAGCAL_OK);
    assert_true(info.rho_bias < opt.min_info_ratio || info.rho_d < opt.min_info_ratio);
}

static void test_no_rotation_9(void **state)
{
    (void)state;
    check_no_rotation(9);
}

static void test_no_rotation_18(void **state)
{
    (void)state;
    check_no_rotation(18);
}

/* Torquers never varied: K u is a second constant bias. Every K column is
 * dropped (named in k_dropped, all idle) and the rest solved; the refusal
 * with drop_idle_k = 0 and the partial cases are in test_batch_idle.c. */
static void check_constant_torquers(int n)
{
    if (n > MAGCAL_MAX_STATES) {
        skip();
    }
    synth_config_t sc;
    synth_for_model(n, 21u, &sc);
    sc.duty_hold_s = 1e9; /* drawn once, then held */
    magcal_config_t cfg;
    batch_config(n, 100.0, 1e-3, &cfg);
    magcal_calibration_t cal;
    static magcal_real_t cov[MAX_N * MAX_N];
    assert_int_equal(solve_synth(&sc, &cfg, 3000, &cal, cov), MAGCAL_OK);
    magcal_batch_info_t info;
    assert_int_equal(magcal_batch_get_info(&batch, &info), MAGCAL_OK);
    assert_int_equal(info.k_dropped, 0x7u);
    assert_int_equal(info.k_idle, 0x7u);
    /* the same rotation with varying duties solves with every column */
    synth_for_model(n, 21u, &sc);
    assert_int_equal(solve_synth(&sc, &cfg, 3000, &cal, cov), MAGCAL_OK);
    assert_int_equal(magcal_batch_get_info(&batch, &info), MAGCAL_OK);
    assert_int_equal(info.k_dropped, 0u);
}

static void test_constant_torquers_12(void **state)
{
    (void)state;
    check_constant_torquers(12);
}

static void test_constant_torquers_18(void **state)
{
    (void)state;
    check_constant_torquers(18);
}

/* Unbiased at high noise: 1,000 nT per axis (3 % of |H|), where the noisy
 * regressors (errors in variables) bias an uncorrected fit of the scale
 * factors by about -1.7 sigma at 6,000 samples; with the adjusted moments
 * the mean normalised error over 60 seeds stays within 0.6 (its standard
 * error is 0.13), and the scatter matches the covariance (RMS z 0.75-1.3). */
#define N_BIAS_SEEDS 60
static void test_unbiased_high_noise(void **state)
{
    (void)state;
    double sum[9] = {0}, sum2[9] = {0};
    for (int s = 0; s < N_BIAS_SEEDS; ++s) {
        synth_config_t sc;
        synth_for_model(9, 100u + (uint64_t)s, &sc);
        for (int i = 0; i < 3; ++i) {
            sc.noise_nT[i] = 1000.0;
        }
        magcal_config_t cfg;
        batch_config(9, 1000.0, 0.0, &cfg);
        magcal_calibration_t cal;
        static magcal_real_t cov[MAX_N * MAX_N];
        assert_int_equal(solve_synth(&sc, &cfg, 6000, &cal, cov), MAGCAL_OK);
        double x[MAX_N], t[MAX_N];
        pack_cal(9, &cal, x);
        pack_truth(9, &sc.truth, t);
        for (int i = 0; i < 9; ++i) {
            const double z = (x[i] - t[i]) / sqrt((double)cov[i * 9 + i]);
            sum[i] += z;
            sum2[i] += z * z;
        }
    }
    for (int i = 0; i < 9; ++i) {
        const double mean = sum[i] / N_BIAS_SEEDS, rms = sqrt(sum2[i] / N_BIAS_SEEDS);
        print_message("state %d: mean z %+.2f, RMS z %.2f\n", i, mean, rms);
        assert_true(fabs(mean) < 0.6);
        assert_true(rms > 0.75 && rms < 1.3);
    }
}

static void test_too_few(void **state)
{
    (void)state;
    magcal_config_t cfg;
    batch_config(9, 100.0, 100.0, &cfg);
    assert_int_equal(magcal_batch_init(&batch, &cfg, NULL), MAGCAL_OK);
    magcal_calibration_t cal;
    assert_int_equal(magcal_batch_solve(&batch, &cal, NULL, 0u), MAGCAL_BATCH_ERR_TOO_FEW);
    assert_string_equal(magcal_batch_status_str(MAGCAL_BATCH_ERR_TOO_FEW), "MAGCAL_BATCH_ERR_TOO_FEW");
    assert_string_equal(magcal_batch_status_str(MAGCAL_OK), "MAGCAL_OK");
}

/* Bad inputs are refused with the filter's codes and change nothing. */
static void test_rejects(void **state)
{
    (void)state;
    if (MAGCAL_MAX_STATES < 18) {
        skip();
    }
    magcal_config_t cfg;
    batch_config(18, 100.0, 100.0, &cfg);
    assert_int_equal(magcal_batch_init(&batch, NULL, NULL), MAGCAL_ERR_NULL);
    magcal_batch_options_t opt;
    assert_int_equal(magcal_batch_options_default(&opt), MAGCAL_OK);
    opt.min_info_ratio = (magcal_real_t)0.0;
    assert_int_equal(magcal_batch_init(&batch, &cfg, &opt), MAGCAL_ERR_ARG);
    cfg.field_norm_nT = (magcal_real_t)10.0;
    assert_int_equal(magcal_batch_init(&batch, &cfg, NULL), MAGCAL_ERR_CFG_FIELD_NORM);
    batch_config(18, 100.0, 100.0, &cfg);
    assert_int_equal(magcal_batch_init(&batch, &cfg, NULL), MAGCAL_OK);
    magcal_sample_t m;
    memset(&m, 0, sizeof(m));
    m.b_nT[0] = (magcal_real_t)30000.0;
    m.href_nT = (magcal_real_t)30000.0;
    m.duty[1] = (magcal_real_t)1.5;
    assert_int_equal(magcal_batch_add(&batch, &m), MAGCAL_REJ_DUTY_RANGE);
    m.duty[1] = (magcal_real_t)0.5;
    m.href_nT = (magcal_real_t)5000.0;
    assert_int_equal(magcal_batch_add(&batch, &m), MAGCAL_REJ_HREF_RANGE);
    m.href_nT = (magcal_real_t)30000.0;
    m.b_nT[2] = (magcal_real_t)200000.0;
    assert_int_equal(magcal_batch_add(&batch, &m), MAGCAL_REJ_B_RANGE);
    m.b_nT[2] = (magcal_real_t)NAN;
    assert_int_equal(magcal_batch_add(&batch, &m), MAGCAL_REJ_B_NONFINITE);
    magcal_batch_info_t info;
    assert_int_equal(magcal_batch_get_info(&batch, &info), MAGCAL_OK);
    assert_int_equal(info.accepted, 0);
    assert_int_equal(info.rejected, 4);
    m.b_nT[2] = (magcal_real_t)0.0;
    assert_int_equal(magcal_batch_add(&batch, &m), MAGCAL_OK);
    assert_int_equal(magcal_batch_get_info(&batch, &info), MAGCAL_OK);
    assert_int_equal(info.accepted, 1);
}

/* Sum over states of ((x - truth) / sigma_truth_scale)^2 with the final
 * covariance of a filter, and the RMS of the calibrated residual over the
 * last samples. */
typedef struct {
    double nees;
    double rms_nT;
    double max_abs_z;
    int converged;
} filter_score_t;

static void score_filter(const magcal_filter_t *f, int n, const synth_config_t *sc, filter_score_t *out)
{
    magcal_estimate_t est;
    assert_int_equal(magcal_get_estimate(f, &est), MAGCAL_OK);
    static magcal_real_t cov[MAX_N * MAX_N];
    assert_int_equal(magcal_get_covariance(f, cov, MAX_N * MAX_N), MAGCAL_OK);
    magcal_calibration_t cal;
    memcpy(cal.bias_nT, est.bias_nT, sizeof(cal.bias_nT));
    memcpy(cal.D, est.D, sizeof(cal.D));
    memcpy(cal.K_nT, est.K_nT, sizeof(cal.K_nT));
    double x[MAX_N], t[MAX_N];
    pack_cal(n, &cal, x);
    pack_truth(n, &sc->truth, t);
    out->max_abs_z = 0.0;
    out->nees = 0.0;
    for (int i = 0; i < n; ++i) {
        const double z = (x[i] - t[i]) / sqrt((double)cov[i * n + i]);
        out->nees += z * z;
        if (fabs(z) > out->max_abs_z) {
            out->max_abs_z = fabs(z);
        }
    }
    out->converged = est.converged;
    /* residual over a fresh stretch of the same configuration */
    synth_config_t c2 = *sc;
    c2.seed = sc->seed + 1000u;
    synth_t gen;
    synth_init(&gen, &c2);
    double ss = 0.0;
    const int m = 1000;
    for (int k = 0; k < m; ++k) {
        synth_sample_t s;
        synth_next(&gen, &s);
        magcal_real_t b[3], u[3], o[3];
        for (int i = 0; i < 3; ++i) {
            b[i] = (magcal_real_t)s.b_nT[i];
            u[i] = (magcal_real_t)s.duty[i];
        }
        assert_int_equal(magcal_apply(f, b, n > 9 ? u : NULL, o), MAGCAL_OK);
        const double r = sqrt((double)o[0] * (double)o[0] + (double)o[1] * (double)o[1] + (double)o[2] * (double)o[2]) -
                         s.href_nT;
        ss += r * r;
    }
    out->rms_nT = sqrt(ss / (double)m);
}

static void check_warm_start(int n)
{
    if (n > MAGCAL_MAX_STATES) {
        skip();
    }
    synth_config_t sc;
    synth_for_model(n, 31u, &sc);
    magcal_config_t cfg;
    batch_config(n, 100.0, 1e-3, &cfg);
    assert_int_equal(magcal_init(&filt_cold, &cfg), MAGCAL_OK);
    assert_int_equal(magcal_init(&filt_warm, &cfg), MAGCAL_OK);
    magcal_batch_options_t opt;
    assert_int_equal(magcal_batch_options_default(&opt), MAGCAL_OK);
    opt.n_collect = N_WARM_COLLECT;
    assert_int_equal(magcal_batch_init(&batch, &cfg, &opt), MAGCAL_OK);
    synth_t gen;
    synth_init(&gen, &sc);
    int loaded_at = -1, cold_conv_at = -1;
    for (int k = 0; k < N_WARM_TOTAL; ++k) {
        synth_sample_t s;
        magcal_sample_t m;
        magcal_result_t r;
        synth_next(&gen, &s);
        to_sample(&s, &m);
        (void)magcal_step(&filt_cold, &m, &r);
        if (cold_conv_at < 0 && (r.flags & MAGCAL_FLAG_CONVERGED)) {
            cold_conv_at = k;
        }
        (void)magcal_batch_step(&batch, &filt_warm, &m, NULL);
        magcal_batch_info_t info;
        assert_int_equal(magcal_batch_get_info(&batch, &info), MAGCAL_OK);
        if (loaded_at < 0 && info.phase == MAGCAL_BATCH_LOADED) {
            loaded_at = k;
        }
        assert_true(info.phase != MAGCAL_BATCH_FAILED);
    }
    assert_true(loaded_at >= N_WARM_COLLECT - 1);
    filter_score_t cold, warm;
    score_filter(&filt_cold, n, &sc, &cold);
    score_filter(&filt_warm, n, &sc, &warm);
    print_message("model %d: batch loaded at sample %d; cold converged at %d; NEES cold %.1f warm %.1f; "
                  "residual cold %.2f warm %.2f nT\n",
                  n, loaded_at, cold_conv_at, cold.nees, warm.nees, cold.rms_nT, warm.rms_nT);
    assert_true(warm.converged);
    assert_true(warm.max_abs_z <= Z_MAX + 0.5);
    /* at least as well: residual no worse than the cold filter's (1 %) */
    assert_true(warm.rms_nT <= cold.rms_nT * 1.01);
}

static void test_warm_start_9(void **state)
{
    (void)state;
    check_warm_start(9);
}

static void test_warm_start_18(void **state)
{
    (void)state;
    check_warm_start(18);
}

/* Warm start with degenerate data first: 1,500 samples with the field fixed
 * in the sensor frame, then tumbling. The first solve (at 1,500) reports
 * ROTATION and collection goes on; the second (at 3,000, all data) loads. */
static void test_warm_start_retry(void **state)
{
    (void)state;
    synth_config_t sc;
    synth_for_model(9, 41u, &sc);
    magcal_config_t cfg;
    batch_config(9, 100.0, 1e-3, &cfg);
    /* The log below is stitched from two pieces (the field jumps where they
     * meet): the reading test would rightly reject that reading, and this
     * test counts every sample to 3,000. */
    cfg.spike_threshold = 0;
    assert_int_equal(magcal_init(&filt_warm, &cfg), MAGCAL_OK);
    magcal_batch_options_t opt;
    assert_int_equal(magcal_batch_options_default(&opt), MAGCAL_OK);
    opt.n_collect = 1500u;
    assert_int_equal(magcal_batch_init(&batch, &cfg, &opt), MAGCAL_OK);
    uint64_t rng = 5u;
    const double dir[3] = {0.6, 0.0, 0.8};
    const synth_truth_t *t = &sc.truth;
    magcal_batch_info_t info;
    for (int k = 0; k < 1500; ++k) {
        const double h = 35000.0 + 15000.0 * sin(2.0 * PI * (double)k / 1500.0);
        double v[3];
        for (int i = 0; i < 3; ++i) {
            v[i] = h * dir[i] + t->bias_nT[i] + 100.0 * synth_normal(&rng);
        }
        const double d[3][3] = {{t->D[0], t->D[3], t->D[4]}, {t->D[3], t->D[1], t->D[5]}, {t->D[4], t->D[5], t->D[2]}};
        /* B = (I + D)^-1 v by the fixed point B = v - D B (|D| << 1) */
        double bb[3] = {v[0], v[1], v[2]};
        for (int it = 0; it < 12; ++it) {
            double nb[3];
            for (int i = 0; i < 3; ++i) {
                nb[i] = v[i] - (d[i][0] * bb[0] + d[i][1] * bb[1] + d[i][2] * bb[2]);
            }
            memcpy(bb, nb, sizeof(bb));
        }
        magcal_sample_t m;
        memset(&m, 0, sizeof(m));
        m.t_us = (int64_t)k * 1000000;
        for (int i = 0; i < 3; ++i) {
            m.b_nT[i] = (magcal_real_t)bb[i];
        }
        m.href_nT = (magcal_real_t)h;
        (void)magcal_batch_step(&batch, &filt_warm, &m, NULL);
    }
    assert_int_equal(magcal_batch_get_info(&batch, &info), MAGCAL_OK);
    assert_int_equal(info.phase, MAGCAL_BATCH_COLLECTING);
    assert_int_equal(info.solve_status, MAGCAL_BATCH_ERR_ROTATION);
    synth_t gen;
    synth_init(&gen, &sc);
    for (int k = 0; k < 1500; ++k) {
        synth_sample_t s;
        magcal_sample_t m;
        synth_next(&gen, &s);
        to_sample(&s, &m);
        m.t_us += (int64_t)1500 * 1000000;
        (void)magcal_batch_step(&batch, &filt_warm, &m, NULL);
    }
    assert_int_equal(magcal_batch_get_info(&batch, &info), MAGCAL_OK);
    assert_int_equal(info.phase, MAGCAL_BATCH_LOADED);
    assert_int_equal(info.solve_status, MAGCAL_OK);
    assert_int_equal(info.accepted, 3000);
    /* the filter now holds the batch solution: within 3 sigma of the truth */
    magcal_estimate_t est;
    assert_int_equal(magcal_get_estimate(&filt_warm, &est), MAGCAL_OK);
    for (int i = 0; i < 3; ++i) {
        assert_true(fabs((double)est.bias_nT[i] - t->bias_nT[i]) <= Z_MAX * (double)est.bias_sigma_nT[i]);
    }
    for (int i = 0; i < 6; ++i) {
        assert_true(fabs((double)est.D[i] - t->D[i]) <= Z_MAX * (double)est.D_sigma[i]);
    }
}

/* ---- temperature and auxiliary terms (issue 14) --------------------------- */

#define TERMS_N 30
#define TERMS_SAMPLES 4000
#define TERMS_T0 20.0
#define TERMS_A2_CONST 0.5 /* a2 of the idle-channel case */
#define TERMS_FLAG_A2_CONST 1u /* terms_sample: a2 held at TERMS_A2_CONST */
#define TERMS_FLAG_NO_TEMP 2u  /* terms_sample: c_b and c_D do not act */
static const double terms_cb[3] = {20.0, -15.0, 25.0};    /* nT/C */
static const double terms_cd[3] = {2e-4, -1.5e-4, 2.5e-4}; /* 1/C */
static const double terms_g[2][3] = {{250.0, -180.0, 120.0}, {-150.0, 90.0, 200.0}};

/* Sample k of a synthetic run with every term: T swings +/-15 C, a1 steps
 * between random levels in [0, 2], a2 follows a slower sine; B =
 * (I + D + diag(c_D)(T - T0))^-1 (A H + b + c_b (T - T0) + K u + G1 a1 + G2 a2). */
static double terms_uniform(uint64_t *rng)
{
    *rng = *rng * 6364136223846793005u + 1442695040888963407u;
    return ((double)(*rng >> 11) + 0.5) / 9007199254740992.0;
}

static void terms_sample(synth_t *gen, const synth_truth_t *t, int k, uint64_t *rng, double *a1, double noise_nT,
                         unsigned flags, magcal_sample_t *m)
{
    synth_sample_t s;
    synth_next(gen, &s);
    const double temp = TERMS_T0 + 15.0 * sin(2.0 * 3.14159265358979 * k / 1500.0) + 2.0;
    const double dt = temp - TERMS_T0;
    if (k % 37 == 0) {
        *a1 = 2.0 * terms_uniform(rng);
    }
    const double a2 = (flags & TERMS_FLAG_A2_CONST) != 0u ? TERMS_A2_CONST
                                                          : 0.3 + 0.8 * cos(2.0 * 3.14159265358979 * k / 2300.0);
    const double tf = (flags & TERMS_FLAG_NO_TEMP) != 0u ? 0.0 : 1.0;
    double v[3];
    for (int i = 0; i < 3; ++i) {
        /* Box-Muller noise */
        const double eps = noise_nT * sqrt(-2.0 * log(terms_uniform(rng))) * cos(6.283185307179586 * terms_uniform(rng));
        v[i] = s.h_sensor[i] + t->bias_nT[i] + tf * terms_cb[i] * dt + terms_g[0][i] * *a1 + terms_g[1][i] * a2 + eps;
        for (int j = 0; j < 3; ++j) {
            v[i] += t->K_nT[i][j] * s.duty[j];
        }
    }
    /* solve (I + D(T)) B = v by Cramer's rule */
    const double a[3][3] = {{1.0 + t->D[0] + tf * terms_cd[0] * dt, t->D[3], t->D[4]},
                            {t->D[3], 1.0 + t->D[1] + tf * terms_cd[1] * dt, t->D[5]},
                            {t->D[4], t->D[5], 1.0 + t->D[2] + tf * terms_cd[2] * dt}};
    const double det = a[0][0] * (a[1][1] * a[2][2] - a[1][2] * a[2][1]) -
                       a[0][1] * (a[1][0] * a[2][2] - a[1][2] * a[2][0]) +
                       a[0][2] * (a[1][0] * a[2][1] - a[1][1] * a[2][0]);
    memset(m, 0, sizeof(*m));
    for (int c = 0; c < 3; ++c) {
        double r[3][3];
        memcpy(r, a, sizeof r);
        for (int i = 0; i < 3; ++i) {
            r[i][c] = v[i];
        }
        const double dc = r[0][0] * (r[1][1] * r[2][2] - r[1][2] * r[2][1]) -
                          r[0][1] * (r[1][0] * r[2][2] - r[1][2] * r[2][0]) +
                          r[0][2] * (r[1][0] * r[2][1] - r[1][1] * r[2][0]);
        m->b_nT[c] = (magcal_real_t)(dc / det);
        m->duty[c] = (magcal_real_t)s.duty[c];
    }
    m->t_us = s.t_us;
    m->href_nT = (magcal_real_t)s.href_nT;
    m->temp_C = (magcal_real_t)temp;
    m->aux[0] = (magcal_real_t)*a1;
    m->aux[1] = (magcal_real_t)a2;
}

/* Noise-free data with every term: the batch recovers every state (c_b and
 * G through the linear step, c_D through the refinement). */
static void check_terms_exact(int model)
{
    if (MAGCAL_MAX_STATES < TERMS_N) {
        skip();
    }
    const int n = model + 12;
    synth_config_t sc;
    synth_for_model(model, 5u, &sc);
    for (int i = 0; i < 3; ++i) {
        sc.noise_nT[i] = 0.0;
    }
    magcal_config_t cfg;
    batch_config(model, 0.5, 0.0, &cfg);
    cfg.aux.terms = MAGCAL_TERMS_ALL;
    cfg.aux.temp_ref_C = (magcal_real_t)TERMS_T0;
    assert_int_equal(magcal_batch_init(&batch, &cfg, NULL), MAGCAL_OK);
    synth_t gen;
    synth_init(&gen, &sc);
    uint64_t rng = 99u;
    double a1 = 0.0;
    for (int k = 0; k < TERMS_SAMPLES; ++k) {
        magcal_sample_t m;
        terms_sample(&gen, &sc.truth, k, &rng, &a1, 0.0, 0u, &m);
        assert_int_equal(magcal_batch_add(&batch, &m), MAGCAL_OK);
    }
    magcal_calibration_t cal;
    static magcal_real_t tcov[TERMS_N * TERMS_N];
    assert_int_equal(magcal_batch_solve(&batch, &cal, tcov, (uint32_t)(n * n)), MAGCAL_OK);
    magcal_batch_info_t info;
    assert_int_equal(magcal_batch_get_info(&batch, &info), MAGCAL_OK);
    assert_int_equal(info.terms_dropped, 0);
    double x[MAX_N], t[MAX_N];
    pack_cal(model, &cal, x);
    pack_truth(model, &sc.truth, t);
    const double tol_rel = MAGCAL_REAL_IS_DOUBLE ? 1e-6 : 3e-3;
    double worst = 0.0;
    for (int i = 0; i < model; ++i) {
        const double rel = fabs(x[i] - t[i]) / ((i >= 3 && i < 9) ? 1.0 : 50000.0);
        worst = fmax(worst, rel);
        if (!(rel <= tol_rel)) {
            fail_msg("state %d: %.9g vs truth %.9g (relative %.3g)", i, x[i], t[i], rel);
        }
    }
    /* the terms, relative to their normalisation (temp_scale_C 10, aux_scale 1) */
    for (int i = 0; i < 3; ++i) {
        const double e[4] = {fabs((double)cal.temp_bias_nT_C[i] - terms_cb[i]) * 10.0 / 50000.0,
                             fabs((double)cal.temp_D_C[i] - terms_cd[i]) * 10.0,
                             fabs((double)cal.aux_G_nT[0][i] - terms_g[0][i]) / 50000.0,
                             fabs((double)cal.aux_G_nT[1][i] - terms_g[1][i]) / 50000.0};
        for (int k = 0; k < 4; ++k) {
            worst = fmax(worst, e[k]);
            if (!(e[k] <= tol_rel)) {
                fail_msg("term %d axis %d: relative error %.3g", k, i, e[k]);
            }
        }
    }
    print_message("model %d with every term, noise-free: worst relative error %.3g\n", model, worst);
    /* the estimate reports them determined, and the filter takes the solution */
    magcal_estimate_t est;
    assert_int_equal(magcal_batch_get_estimate(&batch, &est), MAGCAL_OK);
    assert_int_equal(est.terms, MAGCAL_TERMS_ALL);
    assert_int_equal(est.determined, MAGCAL_TERMS_ALL);
    assert_int_equal(magcal_init(&filt_warm, &cfg), MAGCAL_OK);
    assert_int_equal(magcal_batch_load(&batch, &filt_warm), MAGCAL_OK);
    magcal_estimate_t fe;
    assert_int_equal(magcal_get_estimate(&filt_warm, &fe), MAGCAL_OK);
    for (int i = 0; i < 3; ++i) {
        ASSERT_NEAR(fe.temp_D_C[i], est.temp_D_C[i], 1e-6 * fabs((double)est.temp_D_C[i]) + 1e-12);
        ASSERT_NEAR(fe.aux_G_sigma_nT[1][i], est.aux_G_sigma_nT[1][i], 1e-3 * (double)est.aux_G_sigma_nT[1][i]);
    }
}

static void test_terms_exact_9(void **state)
{
    (void)state;
    check_terms_exact(9);
}

static void test_terms_exact_12(void **state)
{
    (void)state;
    check_terms_exact(12);
}

static void test_terms_exact(void **state)
{
    (void)state;
    check_terms_exact(18);
}

/* With 100 nT noise, the 30 states against the truth in both flavours
 * (float32: 84 linear parameters accumulated over 6,000 samples): the sum
 * of the squared errors in sigmas below the 99.9 % point of chi-square
 * with 30 degrees of freedom, and every error within 4 sigma. */
#define TERMS_CHI2_999 59.7
static void test_terms_noisy(void **state)
{
    (void)state;
    if (MAGCAL_MAX_STATES < TERMS_N) {
        skip();
    }
    synth_config_t sc;
    synth_for_model(18, 21u, &sc);
    for (int i = 0; i < 3; ++i) {
        sc.noise_nT[i] = 0.0;
    }
    magcal_config_t cfg;
    batch_config(18, 100.0, 1e-3, &cfg);
    cfg.aux.terms = MAGCAL_TERMS_ALL;
    cfg.aux.temp_ref_C = (magcal_real_t)TERMS_T0;
    assert_int_equal(magcal_batch_init(&batch, &cfg, NULL), MAGCAL_OK);
    synth_t gen;
    synth_init(&gen, &sc);
    uint64_t rng = 1234u;
    double a1 = 0.0;
    for (int k = 0; k < 6000; ++k) {
        magcal_sample_t m;
        terms_sample(&gen, &sc.truth, k, &rng, &a1, 100.0, 0u, &m);
        assert_int_equal(magcal_batch_add(&batch, &m), MAGCAL_OK);
    }
    magcal_calibration_t cal;
    static magcal_real_t tcov[TERMS_N * TERMS_N];
    assert_int_equal(magcal_batch_solve(&batch, &cal, tcov, TERMS_N * TERMS_N), MAGCAL_OK);
    double x[TERMS_N], t[TERMS_N];
    pack_cal(18, &cal, x);
    pack_truth(18, &sc.truth, t);
    for (int i = 0; i < 3; ++i) {
        x[18 + i] = (double)cal.temp_bias_nT_C[i];
        x[21 + i] = (double)cal.temp_D_C[i];
        x[24 + i] = (double)cal.aux_G_nT[0][i];
        x[27 + i] = (double)cal.aux_G_nT[1][i];
        t[18 + i] = terms_cb[i];
        t[21 + i] = terms_cd[i];
        t[24 + i] = terms_g[0][i];
        t[27 + i] = terms_g[1][i];
    }
    double worst = 0.0, chi2 = 0.0;
    for (int i = 0; i < TERMS_N; ++i) {
        const double z = (x[i] - t[i]) / sqrt((double)tcov[i * TERMS_N + i]);
        worst = fmax(worst, fabs(z));
        chi2 += z * z;
        if (!(fabs(z) <= 4.0)) {
            fail_msg("state %d: %.9g vs truth %.9g (z %.2f)", i, x[i], t[i], z);
        }
    }
    print_message("every term, 100 nT noise: sum of z^2 %.1f over the 30 states, worst |z| %.2f\n", chi2, worst);
    assert_true(chi2 < TERMS_CHI2_999);
}

/* aux2 held constant: G2 cannot be told from the bias, so it is dropped
 * (idle), held at its prior with the prior sigma and not determined; G1
 * is still recovered and the bias takes b + G2 a2 (noise-free, exact). */
static void test_terms_idle_aux(void **state)
{
    (void)state;
    if (MAGCAL_MAX_STATES < 24) {
        skip();
    }
    synth_config_t sc;
    synth_for_model(18, 6u, &sc);
    for (int i = 0; i < 3; ++i) {
        sc.noise_nT[i] = 0.0;
    }
    magcal_config_t cfg;
    batch_config(18, 0.5, 0.0, &cfg);
    cfg.aux.terms = MAGCAL_TERM_AUX1 | MAGCAL_TERM_AUX2;
    assert_int_equal(magcal_batch_init(&batch, &cfg, NULL), MAGCAL_OK);
    synth_t gen;
    synth_init(&gen, &sc);
    uint64_t rng = 7u;
    double a1 = 0.0;
    for (int k = 0; k < TERMS_SAMPLES; ++k) {
        magcal_sample_t m;
        terms_sample(&gen, &sc.truth, k, &rng, &a1, 0.0, TERMS_FLAG_A2_CONST | TERMS_FLAG_NO_TEMP, &m);
        assert_int_equal(magcal_batch_add(&batch, &m), MAGCAL_OK);
    }
    magcal_calibration_t cal;
    static magcal_real_t tcov[24 * 24];
    assert_int_equal(magcal_batch_solve(&batch, &cal, tcov, 24 * 24), MAGCAL_OK);
    magcal_batch_info_t info;
    assert_int_equal(magcal_batch_get_info(&batch, &info), MAGCAL_OK);
    assert_int_equal(info.terms_dropped, MAGCAL_TERM_AUX2);
    assert_int_equal(info.terms_idle, MAGCAL_TERM_AUX2);
    assert_true((double)info.aux_sd[1] < 1e-6);
    /* the bias holds b + G2 a2 */
    for (int i = 0; i < 3; ++i) {
        ASSERT_NEAR(cal.bias_nT[i], sc.truth.bias_nT[i] + terms_g[1][i] * TERMS_A2_CONST,
                    MAGCAL_REAL_IS_DOUBLE ? 1e-3 : 50.0);
        ASSERT_NEAR(cal.aux_G_nT[0][i], terms_g[0][i], MAGCAL_REAL_IS_DOUBLE ? 1e-3 : 50.0);
    }
    magcal_estimate_t est;
    assert_int_equal(magcal_batch_get_estimate(&batch, &est), MAGCAL_OK);
    assert_int_equal(est.determined, MAGCAL_TERM_AUX1);
    for (int i = 0; i < 3; ++i) {
        assert_true(est.aux_G_nT[1][i] == cfg.aux.init_aux_G_nT[1][i]);
        ASSERT_NEAR(est.aux_G_sigma_nT[1][i], cfg.aux.init_aux_G_sigma_nT, 1e-6 * (double)cfg.aux.init_aux_G_sigma_nT);
        for (int j = 0; j < 21; ++j) {
            assert_true((double)tcov[(21 + i) * 24 + j] == 0.0);
        }
    }
    print_message("aux2 constant: G2 dropped; G1 %.3f %.3f %.3f (truth %.0f %.0f %.0f)\n", (double)est.aux_G_nT[0][0],
                  (double)est.aux_G_nT[0][1], (double)est.aux_G_nT[0][2], terms_g[0][0], terms_g[0][1], terms_g[0][2]);
}

/* A build without term states (MAGCAL_MAX_TERMS 0, the firmware default)
 * may accept terms on a smaller model in the filter (9 + 3 states fit an
 * 18-state build), but the batch's arrays are sized for the compiled term
 * states: it refuses them rather than ignoring them. With term states
 * compiled in it takes them. */
static void test_terms_not_compiled(void **state)
{
    (void)state;
    magcal_config_t cfg;
    batch_config(9, 100.0, 100.0, &cfg);
    cfg.aux.terms = MAGCAL_TERM_TEMP_BIAS;
    const magcal_status_t st = magcal_init(&filt_cold, &cfg);
    if (st != MAGCAL_OK) {
        assert_int_equal(magcal_batch_init(&batch, &cfg, NULL), st);
    } else if (MAGCAL_MAX_TERM_STATES_COMPILED == 0) {
        assert_int_equal(magcal_batch_init(&batch, &cfg, NULL), MAGCAL_ERR_CFG_TERMS);
    } else {
        assert_int_equal(magcal_batch_init(&batch, &cfg, NULL), MAGCAL_OK);
    }
}

/* The term inputs are checked like the filter's, without its hold: a NaN
 * input of an enabled term drops the sample (MAGCAL_REJ_AUX_MISSING), an
 * infinite or out-of-range one is refused (MAGCAL_REJ_AUX_RANGE); the
 * input of a term not enabled is not read. */
static void test_terms_rejects(void **state)
{
    (void)state;
    if (MAGCAL_MAX_STATES < 24) {
        skip();
    }
    magcal_config_t cfg;
    batch_config(18, 100.0, 100.0, &cfg);
    cfg.aux.terms = MAGCAL_TERM_TEMP_BIAS | MAGCAL_TERM_AUX2;
    assert_int_equal(magcal_batch_init(&batch, &cfg, NULL), MAGCAL_OK);
    magcal_sample_t m;
    memset(&m, 0, sizeof(m));
    m.b_nT[0] = (magcal_real_t)30000.0;
    m.href_nT = (magcal_real_t)30000.0;
    m.temp_C = (magcal_real_t)NAN;
    m.aux[0] = (magcal_real_t)NAN; /* aux1 not enabled: not read */
    m.aux[1] = (magcal_real_t)0.5;
    assert_int_equal(magcal_batch_add(&batch, &m), MAGCAL_REJ_AUX_MISSING);
    m.temp_C = (magcal_real_t)INFINITY;
    assert_int_equal(magcal_batch_add(&batch, &m), MAGCAL_REJ_AUX_RANGE);
    m.temp_C = (magcal_real_t)200.0;
    assert_int_equal(magcal_batch_add(&batch, &m), MAGCAL_REJ_AUX_RANGE);
    m.temp_C = (magcal_real_t)25.0;
    m.aux[1] = (magcal_real_t)NAN;
    assert_int_equal(magcal_batch_add(&batch, &m), MAGCAL_REJ_AUX_MISSING);
    m.aux[1] = (magcal_real_t)2000.0;
    assert_int_equal(magcal_batch_add(&batch, &m), MAGCAL_REJ_AUX_RANGE);
    magcal_batch_info_t info;
    assert_int_equal(magcal_batch_get_info(&batch, &info), MAGCAL_OK);
    assert_int_equal(info.accepted, 0);
    assert_int_equal(info.rejected, 5);
    m.aux[1] = (magcal_real_t)-0.5;
    assert_int_equal(magcal_batch_add(&batch, &m), MAGCAL_OK);
    /* the same sample with terms 0: temperature and channels not read */
    cfg.aux.terms = 0u;
    assert_int_equal(magcal_batch_init(&batch, &cfg, NULL), MAGCAL_OK);
    m.temp_C = (magcal_real_t)NAN;
    m.aux[1] = (magcal_real_t)NAN;
    assert_int_equal(magcal_batch_add(&batch, &m), MAGCAL_OK);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_terms_exact),
        cmocka_unit_test(test_terms_exact_9),
        cmocka_unit_test(test_terms_exact_12),
        cmocka_unit_test(test_terms_idle_aux),
        cmocka_unit_test(test_terms_not_compiled),
        cmocka_unit_test(test_terms_noisy),
        cmocka_unit_test(test_terms_rejects),
        cmocka_unit_test(test_within_sigma_9),      cmocka_unit_test(test_within_sigma_12),
        cmocka_unit_test(test_within_sigma_18),     cmocka_unit_test(test_exact_9),
        cmocka_unit_test(test_exact_12),            cmocka_unit_test(test_exact_18),
        cmocka_unit_test(test_no_rotation_9),       cmocka_unit_test(test_no_rotation_18),
        cmocka_unit_test(test_constant_torquers_12), cmocka_unit_test(test_constant_torquers_18),
        cmocka_unit_test(test_unbiased_high_noise), cmocka_unit_test(test_too_few),             cmocka_unit_test(test_rejects),
        cmocka_unit_test(test_warm_start_9),        cmocka_unit_test(test_warm_start_18),
        cmocka_unit_test(test_warm_start_retry),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
