/* SPDX-License-Identifier: Apache-2.0 */
/* Batch initialiser with torquer channels that never move or move only
 * together (src/magcal_batch.c, "Torquer channels that never move" in
 * include/magcal/magcal_batch.h): the columns are dropped and named in
 * magcal_batch_info_t.k_dropped, the rest is recovered (exactly without
 * noise, within 3 sigma with noise, fixed seeds), the dropped columns keep
 * the prior value and variance, the warm start loads; with drop_idle_k = 0
 * the solve still refuses, and no rotation is still refused. The attitude
 * and field come from test/support/synth.h; the duties and the noise are
 * drawn here, per channel. */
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
#define N_EXACT 2000
#define N_NOISY 4000
#define DUTY_HOLD 7 /* samples a drawn duty is held */
#define Z_MAX 3.0
#define NOISE_NT 100.0
#define FIELD_NORM_NT 50000.0

/* How each duty channel behaves. */
typedef enum { CH_RANDOM, CH_ZERO, CH_CONST, CH_COPY0 } chan_mode_t;

#define CONST_DUTY 0.3 /* CH_CONST: held at this duty */

typedef struct {
    int model;
    chan_mode_t mode[3];
    double noise_nT; /* 0: exact geometry */
    int rotate;      /* 0: the field keeps one direction in the sensor frame */
    uint64_t seed;
    int n_samples;
} case_t;

static magcal_batch_t batch;
static magcal_filter_t filt;
static magcal_real_t cov[MAX_N * MAX_N];

/* B = (I + D)^-1 (A H + b + K u + eps), with (I + D)^-1 by the adjugate. */
static void raw_reading(const synth_truth_t *t, const double ah[3], const double u[3], const double eps[3], double b[3])
{
    const double m[3][3] = {
        {1.0 + t->D[0], t->D[3], t->D[4]}, {t->D[3], 1.0 + t->D[1], t->D[5]}, {t->D[4], t->D[5], 1.0 + t->D[2]}};
    double v[3];
    for (int i = 0; i < 3; ++i) {
        v[i] = ah[i] + t->bias_nT[i] + eps[i];
        for (int j = 0; j < 3; ++j) {
            v[i] += t->K_nT[i][j] * u[j];
        }
    }
    const double c00 = m[1][1] * m[2][2] - m[1][2] * m[2][1];
    const double c01 = m[1][2] * m[2][0] - m[1][0] * m[2][2];
    const double c02 = m[1][0] * m[2][1] - m[1][1] * m[2][0];
    const double det = m[0][0] * c00 + m[0][1] * c01 + m[0][2] * c02;
    const double inv[3][3] = {{c00, m[0][2] * m[2][1] - m[0][1] * m[2][2], m[0][1] * m[1][2] - m[0][2] * m[1][1]},
                              {c01, m[0][0] * m[2][2] - m[0][2] * m[2][0], m[0][2] * m[1][0] - m[0][0] * m[1][2]},
                              {c02, m[0][1] * m[2][0] - m[0][0] * m[2][1], m[0][0] * m[1][1] - m[0][1] * m[1][0]}};
    for (int i = 0; i < 3; ++i) {
        b[i] = (inv[i][0] * v[0] + inv[i][1] * v[1] + inv[i][2] * v[2]) / det;
    }
}

static void truth_for(int model, synth_truth_t *t)
{
    synth_default_truth(t, 1);
    if (model == 12) {
        for (int i = 0; i < 3; ++i) {
            for (int j = 0; j < 3; ++j) {
                if (i != j) {
                    t->K_nT[i][j] = 0.0;
                }
            }
        }
    }
}

static void case_config(const case_t *c, magcal_config_t *cfg)
{
    assert_int_equal(magcal_config_default(cfg, (magcal_model_t)c->model), MAGCAL_OK);
    /* without noise the configured noise only weights the samples (a
     * float32 build refuses one below 0.2 nT) */
    const double s = c->noise_nT > 0.0 ? c->noise_nT : 0.5;
    for (int i = 0; i < 3; ++i) {
        cfg->sensor_noise_nT[i] = (magcal_real_t)s;
    }
    cfg->ref_sigma_nT = (magcal_real_t)1e-3;
}

/* The k-th sample of a case (deterministic: the generators are advanced in step). */
typedef struct {
    synth_t gen;
    uint64_t rng;
    double u[3];
    int k;
} source_t;

static void source_init(source_t *src, const case_t *c)
{
    synth_config_t sc;
    synth_default_config(&sc, c->seed, 1);
    sc.duty_hold_s = 0.0; /* the duties are drawn here */
    for (int i = 0; i < 3; ++i) {
        sc.noise_nT[i] = 0.0; /* and the noise */
    }
    synth_init(&src->gen, &sc);
    src->rng = c->seed * 7919u + 1u;
    src->k = 0;
    memset(src->u, 0, sizeof(src->u));
}

static void source_next(source_t *src, const case_t *c, const synth_truth_t *t, magcal_sample_t *m)
{
    synth_sample_t s;
    synth_next(&src->gen, &s);
    if (src->k % DUTY_HOLD == 0) {
        for (int j = 0; j < 3; ++j) {
            const double r = 2.0 * synth_uniform(&src->rng) - 1.0;
            switch (c->mode[j]) {
            case CH_RANDOM: src->u[j] = r; break;
            case CH_CONST: src->u[j] = CONST_DUTY; break;
            case CH_COPY0: src->u[j] = src->u[0]; break;
            case CH_ZERO:
            default: src->u[j] = 0.0; break;
            }
        }
    }
    double ah[3], eps[3], b[3];
    if (c->rotate) {
        memcpy(ah, s.h_sensor, sizeof(ah));
    } else {
        const double dir[3] = {0.48, -0.6, 0.64};
        for (int i = 0; i < 3; ++i) {
            ah[i] = s.href_nT * dir[i];
        }
    }
    for (int i = 0; i < 3; ++i) {
        eps[i] = c->noise_nT * synth_normal(&src->rng);
    }
    raw_reading(t, ah, src->u, eps, b);
    memset(m, 0, sizeof(*m));
    m->t_us = s.t_us;
    for (int i = 0; i < 3; ++i) {
        m->b_nT[i] = (magcal_real_t)b[i];
        m->duty[i] = (magcal_real_t)src->u[i];
    }
    m->href_nT = (magcal_real_t)s.href_nT;
    src->k++;
}

static magcal_status_t solve_case(const case_t *c, const magcal_batch_options_t *opt, magcal_calibration_t *cal)
{
    synth_truth_t t;
    truth_for(c->model, &t);
    magcal_config_t cfg;
    case_config(c, &cfg);
    assert_int_equal(magcal_batch_init(&batch, &cfg, opt), MAGCAL_OK);
    source_t src;
    source_init(&src, c);
    for (int k = 0; k < c->n_samples; ++k) {
        magcal_sample_t m;
        source_next(&src, c, &t, &m);
        assert_int_equal(magcal_batch_add(&batch, &m), MAGCAL_OK);
    }
    return magcal_batch_solve(&batch, cal, cov, MAX_N * MAX_N);
}

/* Truth in state order. What the data determine: the bias absorbs K_j c
 * for a channel held at c (the dropped column is held at 0, the prior); a
 * channel that copies channel 0 adds its column to column 0. */
static void expected_state(const case_t *c, double *x)
{
    synth_truth_t t;
    truth_for(c->model, &t);
    double k[3][3];
    memcpy(k, t.K_nT, sizeof(k));
    double b[3] = {t.bias_nT[0], t.bias_nT[1], t.bias_nT[2]};
    for (int j = 0; j < 3; ++j) {
        for (int i = 0; i < 3; ++i) {
            if (c->mode[j] == CH_CONST) {
                b[i] += CONST_DUTY * k[i][j];
            } else if (c->mode[j] == CH_COPY0) {
                k[i][0] += k[i][j];
            }
        }
        if (c->mode[j] != CH_RANDOM) {
            for (int i = 0; i < 3; ++i) {
                k[i][j] = 0.0;
            }
        }
    }
    for (int i = 0; i < 3; ++i) {
        x[i] = b[i];
    }
    for (int i = 0; i < 6; ++i) {
        x[3 + i] = t.D[i];
    }
    for (int i = 0; i < (c->model == 12 ? 3 : 9); ++i) {
        x[9 + i] = (c->model == 12) ? k[i][i] : k[i / 3][i % 3];
    }
}

static int chan_of(int model, int i)
{
    return (model == 12) ? i - 9 : (i - 9) % 3;
}

static void pack_cal(int n, const magcal_calibration_t *cal, double *x)
{
    for (int i = 0; i < 3; ++i) {
        x[i] = (double)cal->bias_nT[i];
    }
    for (int i = 0; i < 6; ++i) {
        x[3 + i] = (double)cal->D[i];
    }
    for (int i = 0; i < n - 9; ++i) {
        x[9 + i] = (n == 12) ? (double)cal->K_nT[i][i] : (double)cal->K_nT[i / 3][i % 3];
    }
}

/* Solve a case and check: OK, the dropped mask, kept states exact (no
 * noise) or within 3 sigma, dropped states at the prior (0) with the prior
 * variance and no correlation. */
static void check_case(const case_t *c, uint8_t want_dropped, uint8_t want_idle)
{
    const int n = c->model;
    if (n > MAGCAL_MAX_STATES) {
        skip();
    }
    magcal_calibration_t cal;
    assert_int_equal(solve_case(c, NULL, &cal), MAGCAL_OK);
    magcal_batch_info_t info;
    assert_int_equal(magcal_batch_get_info(&batch, &info), MAGCAL_OK);
    print_message("model %d: dropped 0x%x idle 0x%x, duty sd %.3f %.3f %.3f, rho b %.3g D %.3g K %.3g\n", n,
                  (unsigned)info.k_dropped, (unsigned)info.k_idle, (double)info.duty_sd[0], (double)info.duty_sd[1],
                  (double)info.duty_sd[2], (double)info.rho_bias, (double)info.rho_d, (double)info.rho_k);
    assert_int_equal(info.k_dropped, want_dropped);
    assert_int_equal(info.k_idle, want_idle);
    magcal_config_t cfg;
    case_config(c, &cfg);
    const double kvar = (double)cfg.init_k_sigma_nT * (double)cfg.init_k_sigma_nT;
    double x[MAX_N], e[MAX_N];
    pack_cal(n, &cal, x);
    expected_state(c, e);
    const double tol_rel = MAGCAL_REAL_IS_DOUBLE ? 1e-6 : 2e-3;
    for (int i = 0; i < n; ++i) {
        const int dropped = i >= 9 && (want_dropped & (1u << (unsigned)chan_of(n, i))) != 0u;
        const double var = (double)cov[i * n + i];
        if (dropped) {
            ASSERT_NEAR(x[i], 0.0, 0.0);
            ASSERT_NEAR(var, kvar, kvar * 1e-5);
            for (int j = 0; j < n; ++j) {
                if (j != i) {
                    ASSERT_NEAR(cov[i * n + j], 0.0, 0.0);
                }
            }
        } else if (c->noise_nT > 0.0) {
            const double z = (x[i] - e[i]) / sqrt(var);
            print_message("  z[%d] = %+.3f\n", i, z);
            if (!(fabs(z) <= Z_MAX)) {
                fail_msg("state %d: %.6g, expected %.6g, sigma %.3g (z %.2f)", i, x[i], e[i], sqrt(var), z);
            }
            assert_true(var < kvar);
        } else {
            const double scale = (i >= 3 && i < 9) ? 1.0 : FIELD_NORM_NT;
            if (!(fabs(x[i] - e[i]) / scale <= tol_rel)) {
                fail_msg("state %d: %.9g, expected %.9g", i, x[i], e[i]);
            }
        }
    }
    /* the estimate reports the prior sigma for the dropped entries */
    magcal_estimate_t est;
    assert_int_equal(magcal_batch_get_estimate(&batch, &est), MAGCAL_OK);
    for (int j = 0; j < 3; ++j) {
        if ((want_dropped & (1u << (unsigned)j)) != 0u) {
            const int i = (n == 12) ? j : 0;
            ASSERT_NEAR(est.K_sigma_nT[i][j], cfg.init_k_sigma_nT, 1e-3 * (double)cfg.init_k_sigma_nT);
        }
    }
}

static void test_exact_one_idle_18(void **state)
{
    (void)state;
    const case_t c = {18, {CH_RANDOM, CH_RANDOM, CH_ZERO}, 0.0, 1, 5u, N_EXACT};
    check_case(&c, 0x4u, 0x4u);
}

static void test_exact_two_idle_18(void **state)
{
    (void)state;
    /* coil 2 held at 0.3: its field K_2 0.3 is a constant, found in the bias */
    const case_t c = {18, {CH_ZERO, CH_CONST, CH_RANDOM}, 0.0, 1, 6u, N_EXACT};
    check_case(&c, 0x3u, 0x3u);
}

static void test_exact_one_idle_12(void **state)
{
    (void)state;
    const case_t c = {12, {CH_ZERO, CH_RANDOM, CH_RANDOM}, 0.0, 1, 7u, N_EXACT};
    check_case(&c, 0x1u, 0x1u);
}

static void test_exact_all_idle_18(void **state)
{
    (void)state;
    const case_t c = {18, {CH_CONST, CH_ZERO, CH_CONST}, 0.0, 1, 8u, N_EXACT};
    check_case(&c, 0x7u, 0x7u);
}

/* Coil 3 driven with coil 1: only K_1 + K_3 is seen; one of them is
 * dropped as not independently excited (not idle). */
static void test_exact_copied_18(void **state)
{
    (void)state;
    const case_t c = {18, {CH_RANDOM, CH_RANDOM, CH_COPY0}, 0.0, 1, 9u, N_EXACT};
    if (c.model > MAGCAL_MAX_STATES) {
        skip();
    }
    magcal_calibration_t cal;
    assert_int_equal(solve_case(&c, NULL, &cal), MAGCAL_OK);
    magcal_batch_info_t info;
    assert_int_equal(magcal_batch_get_info(&batch, &info), MAGCAL_OK);
    assert_int_equal(info.k_idle, 0u);
    assert_true(info.k_dropped == 0x1u || info.k_dropped == 0x4u);
    const int kept = (info.k_dropped == 0x1u) ? 2 : 0;
    synth_truth_t t;
    truth_for(c.model, &t);
    for (int i = 0; i < 3; ++i) {
        const double sum = t.K_nT[i][0] + t.K_nT[i][2];
        const double tol = (MAGCAL_REAL_IS_DOUBLE ? 1e-6 : 2e-3) * FIELD_NORM_NT;
        ASSERT_NEAR(cal.K_nT[i][kept], sum, tol);
        ASSERT_NEAR(cal.bias_nT[i], t.bias_nT[i], tol);
    }
}

static void test_noisy_one_idle_18(void **state)
{
    (void)state;
    const case_t c = {18, {CH_RANDOM, CH_ZERO, CH_RANDOM}, NOISE_NT, 1, 41u, N_NOISY};
    check_case(&c, 0x2u, 0x2u);
}

static void test_noisy_two_idle_18(void **state)
{
    (void)state;
    const case_t c = {18, {CH_ZERO, CH_RANDOM, CH_CONST}, NOISE_NT, 1, 42u, N_NOISY};
    check_case(&c, 0x5u, 0x5u);
}

static void test_noisy_one_idle_12(void **state)
{
    (void)state;
    const case_t c = {12, {CH_RANDOM, CH_RANDOM, CH_ZERO}, NOISE_NT, 1, 43u, N_NOISY};
    check_case(&c, 0x4u, 0x4u);
}

/* With drop_idle_k = 0 the solve refuses as before (and names the idle
 * channel nowhere: nothing was dropped). */
static void test_refuse_when_asked(void **state)
{
    (void)state;
    const case_t c = {18, {CH_RANDOM, CH_RANDOM, CH_ZERO}, NOISE_NT, 1, 44u, N_NOISY};
    if (c.model > MAGCAL_MAX_STATES) {
        skip();
    }
    magcal_batch_options_t opt;
    assert_int_equal(magcal_batch_options_default(&opt), MAGCAL_OK);
    assert_int_equal(opt.drop_idle_k, 1u);
    opt.drop_idle_k = 0u;
    magcal_calibration_t cal;
    assert_int_equal(solve_case(&c, &opt, &cal), MAGCAL_BATCH_ERR_TORQUER);
    magcal_batch_info_t info;
    assert_int_equal(magcal_batch_get_info(&batch, &info), MAGCAL_OK);
    assert_int_equal(info.k_dropped, 0u);
}

/* No rotation stays a refusal, with and without an idle coil, for model 9
 * and 18: b and D cannot be separated, there is no partial answer. */
static void check_no_rotation(int model, chan_mode_t third)
{
    if (model > MAGCAL_MAX_STATES) {
        skip();
    }
    const case_t c = {model, {CH_RANDOM, CH_RANDOM, third}, NOISE_NT, 0, 45u, 3000};
    magcal_calibration_t cal;
    assert_int_equal(solve_case(&c, NULL, &cal), MAGCAL_BATCH_ERR_ROTATION);
    magcal_estimate_t est;
    assert_int_equal(magcal_batch_get_estimate(&batch, &est), MAGCAL_BATCH_ERR_NOT_SOLVED);
}

static void test_no_rotation_9(void **state)
{
    (void)state;
    check_no_rotation(9, CH_RANDOM);
}

static void test_no_rotation_idle_18(void **state)
{
    (void)state;
    check_no_rotation(18, CH_ZERO);
}

/* Warm start with an idle coil: loaded at n_collect (not retried as
 * before), and the filter's covariance keeps the dropped column at the
 * prior variance. */
static void test_warm_start_idle_18(void **state)
{
    (void)state;
    const case_t c = {18, {CH_RANDOM, CH_ZERO, CH_RANDOM}, NOISE_NT, 1, 46u, 0};
    if (c.model > MAGCAL_MAX_STATES) {
        skip();
    }
    enum { N_COLLECT = 1500 };
    synth_truth_t t;
    truth_for(c.model, &t);
    magcal_config_t cfg;
    case_config(&c, &cfg);
    assert_int_equal(magcal_init(&filt, &cfg), MAGCAL_OK);
    magcal_batch_options_t opt;
    assert_int_equal(magcal_batch_options_default(&opt), MAGCAL_OK);
    opt.n_collect = N_COLLECT;
    assert_int_equal(magcal_batch_init(&batch, &cfg, &opt), MAGCAL_OK);
    source_t src;
    source_init(&src, &c);
    magcal_batch_info_t info;
    int loaded_at = -1;
    for (int k = 0; k < N_COLLECT + 10 && loaded_at < 0; ++k) {
        magcal_sample_t m;
        source_next(&src, &c, &t, &m);
        (void)magcal_batch_step(&batch, &filt, &m, NULL);
        assert_int_equal(magcal_batch_get_info(&batch, &info), MAGCAL_OK);
        if (info.phase == MAGCAL_BATCH_LOADED) {
            loaded_at = k;
        }
    }
    assert_true(loaded_at >= N_COLLECT - 1 && loaded_at < N_COLLECT + 10);
    assert_int_equal(info.k_dropped, 0x2u);
    static magcal_real_t fc[MAX_N * MAX_N];
    assert_int_equal(magcal_get_covariance(&filt, fc, MAX_N * MAX_N), MAGCAL_OK);
    const double kvar = (double)cfg.init_k_sigma_nT * (double)cfg.init_k_sigma_nT;
    for (int i = 9; i < 18; ++i) {
        const double v = (double)fc[i * 18 + i];
        if (chan_of(18, i) == 1) {
            ASSERT_NEAR(v, kvar, 1e-3 * kvar);
        } else {
            assert_true(v < 1e-2 * kvar);
        }
    }
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_exact_one_idle_18),   cmocka_unit_test(test_exact_two_idle_18),
        cmocka_unit_test(test_exact_one_idle_12),   cmocka_unit_test(test_exact_all_idle_18),
        cmocka_unit_test(test_exact_copied_18),     cmocka_unit_test(test_noisy_one_idle_18),
        cmocka_unit_test(test_noisy_two_idle_18),   cmocka_unit_test(test_noisy_one_idle_12),
        cmocka_unit_test(test_refuse_when_asked),   cmocka_unit_test(test_no_rotation_9),
        cmocka_unit_test(test_no_rotation_idle_18), cmocka_unit_test(test_warm_start_idle_18),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
