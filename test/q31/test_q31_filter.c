/* SPDX-License-Identifier: Apache-2.0 */
/* The fixed-point filter on synthetic data (test/support/synth.h): no host
 * files, so it also runs on the emulated no-FPU targets. Configuration
 * checks, input checks (integers have no NaN: out-of-range counts, duties,
 * |H| and time), and convergence to the known truth for models 9, 12, 18. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include <cmocka.h>

#include "magcal/magcal_q31.h"
#include "synth.h"

#define LSB_NT 0.5       /* 1 count = 0.5 nT */
#define LSB_Q16 32768u
#define Q8 256.0
#define Q30 1073741824.0
#define SEED 4242u

static magcal_q31_filter_t g_filt; /* large: static, not on the (target) stack */

static void to_q31(const synth_sample_t *in, magcal_q31_sample_t *out)
{
    out->t_us = in->t_us;
    for (int i = 0; i < 3; ++i) {
        out->b_counts[i] = (int32_t)lround(in->b_nT[i] / LSB_NT);
        out->duty_q15[i] = (int32_t)lround(in->duty[i] * MAGCAL_Q31_DUTY_ONE);
    }
    out->href_nT_q8 = (uint32_t)lround(in->href_nT * Q8);
}

static void default_cfg(magcal_q31_config_t *c, magcal_model_t m)
{
    assert_int_equal(magcal_q31_config_default(c, m), MAGCAL_OK);
    c->lsb_nT_q16 = LSB_Q16;
    c->sensor_range_counts = 200000u; /* 100,000 nT */
    c->ref_sigma_nT = 0u;
}

static void test_config_defaults_and_null(void **state)
{
    (void)state;
    magcal_q31_config_t c;
    assert_int_equal(magcal_q31_config_default(NULL, MAGCAL_MODEL_9), MAGCAL_ERR_NULL);
    assert_int_equal(magcal_q31_config_default(&c, (magcal_model_t)10), MAGCAL_ERR_CFG_MODEL);
    for (int m = 9; m <= 18; m += 3) {
        if (m == 15) {
            continue;
        }
        default_cfg(&c, (magcal_model_t)m);
        assert_int_equal(magcal_q31_init(&g_filt, &c), MAGCAL_OK);
    }
    assert_int_equal(magcal_q31_init(NULL, &c), MAGCAL_ERR_NULL);
    assert_int_equal(magcal_q31_init(&g_filt, NULL), MAGCAL_ERR_NULL);
}

typedef void (*cfg_edit_t)(magcal_q31_config_t *c);
static void e_model(magcal_q31_config_t *c) { c->model = (magcal_model_t)11; }
static void e_lag(magcal_q31_config_t *c) { c->duty_lag = MAGCAL_Q31_LAG_AUTO + 1u; }
static void e_norm(magcal_q31_config_t *c) { c->field_norm_nT = 999u; }
static void e_noise(magcal_q31_config_t *c) { c->sensor_noise_nT[1] = 0u; }
static void e_noise_big(magcal_q31_config_t *c) { c->sensor_noise_nT[2] = 10001u; }
static void e_ref(magcal_q31_config_t *c) { c->ref_sigma_rel_q31 = 300000000u; }
static void e_gate(magcal_q31_config_t *c) { c->gate_nis_q16 = 65535u; }
static void e_alpha(magcal_q31_config_t *c) { c->ukf_alpha_q16 = 0; }
static void e_lambda(magcal_q31_config_t *c) { c->ukf_alpha_q16 = 32768; } /* lambda < 0 */
static void e_sigma(magcal_q31_config_t *c) { c->init_bias_sigma_nT = c->field_norm_nT; }
static void e_dsigma(magcal_q31_config_t *c) { c->init_d_sigma_q30 = 0u; }
static void e_state(magcal_q31_config_t *c) { c->init_D_q30[0] = -(int32_t)(0.6 * Q30); } /* eigenvalue 0.4 */
static void e_bias_state(magcal_q31_config_t *c) { c->init_bias_nT[2] = 20001; }
static void e_bounds(magcal_q31_config_t *c) { c->eig_min_q30 = 1u << 30; }
static void e_lsb(magcal_q31_config_t *c) { c->lsb_nT_q16 = 0u; }
static void e_range(magcal_q31_config_t *c) { c->sensor_range_counts = 200001u; } /* > 2 field_norm */
static void e_href(magcal_q31_config_t *c) { c->href_min_nT = c->href_max_nT; }
static void e_gap(magcal_q31_config_t *c) { c->max_gap_s = 0u; }
static void e_conv(magcal_q31_config_t *c) { c->conv_d_sigma_q30 = 0u; }
static void e_div(magcal_q31_config_t *c) { c->divergence_rejects = 0u; }

static void test_config_rejected(void **state)
{
    (void)state;
    static const struct {
        cfg_edit_t edit;
        magcal_status_t want;
    } cases[] = {
        {e_model, MAGCAL_ERR_CFG_MODEL},         {e_lag, MAGCAL_ERR_CFG_LAG},
        {e_norm, MAGCAL_ERR_CFG_FIELD_NORM},     {e_noise, MAGCAL_ERR_CFG_SENSOR_NOISE},
        {e_noise_big, MAGCAL_ERR_CFG_SENSOR_NOISE}, {e_ref, MAGCAL_ERR_CFG_REF_SIGMA},
        {e_gate, MAGCAL_ERR_CFG_GATE},           {e_alpha, MAGCAL_ERR_CFG_UKF},
        {e_lambda, MAGCAL_ERR_CFG_UKF},          {e_sigma, MAGCAL_ERR_CFG_INITIAL_SIGMA},
        {e_dsigma, MAGCAL_ERR_CFG_INITIAL_SIGMA}, {e_state, MAGCAL_ERR_CFG_INITIAL_STATE},
        {e_bias_state, MAGCAL_ERR_CFG_INITIAL_STATE}, {e_bounds, MAGCAL_ERR_CFG_BOUNDS},
        {e_lsb, MAGCAL_ERR_CFG_SENSOR_RANGE},    {e_range, MAGCAL_ERR_CFG_SENSOR_RANGE},
        {e_href, MAGCAL_ERR_CFG_HREF_RANGE},     {e_gap, MAGCAL_ERR_CFG_TIME},
        {e_conv, MAGCAL_ERR_CFG_CONVERGENCE},    {e_div, MAGCAL_ERR_CFG_DIVERGENCE},
    };
    for (size_t i = 0; i < sizeof(cases) / sizeof(cases[0]); ++i) {
        magcal_q31_config_t c;
        default_cfg(&c, MAGCAL_MODEL_18);
        cases[i].edit(&c);
        assert_int_equal(magcal_q31_init(&g_filt, &c), cases[i].want);
        /* a refused configuration leaves the object not initialised */
        magcal_q31_sample_t s = {0, {0, 0, 0}, {0, 0, 0}, 0u};
        assert_int_equal(magcal_q31_step(&g_filt, &s, NULL), MAGCAL_ERR_NOT_INIT);
    }
}

/* The estimate is unchanged by a rejected sample. */
static void assert_same_estimate(const magcal_q31_estimate_t *a)
{
    magcal_q31_estimate_t b;
    assert_int_equal(magcal_q31_get_estimate(&g_filt, &b), MAGCAL_OK);
    assert_memory_equal(a->bias_nT_q8, b.bias_nT_q8, sizeof(b.bias_nT_q8));
    assert_memory_equal(a->D_q30, b.D_q30, sizeof(b.D_q30));
    assert_memory_equal(a->K_nT_q8, b.K_nT_q8, sizeof(b.K_nT_q8));
}

static void test_bad_inputs(void **state)
{
    (void)state;
    magcal_q31_config_t c;
    default_cfg(&c, MAGCAL_MODEL_18);
    assert_int_equal(magcal_q31_init(&g_filt, &c), MAGCAL_OK);
    const magcal_q31_sample_t good = {1000000, {60000, -40000, 50000}, {1000, -2000, 3000}, 45000u << 8};
    magcal_q31_result_t r;
    magcal_q31_estimate_t e0;
    assert_int_equal(magcal_q31_step(NULL, &good, &r), MAGCAL_ERR_NULL);
    assert_int_equal(magcal_q31_step(&g_filt, NULL, &r), MAGCAL_ERR_NULL);
    {
        /* a zero reading is a stuck or disconnected sensor, not a field
         * (as in the float filter); test_q31_adapt.c has the rest */
        const magcal_q31_sample_t zero = {0, {0, 0, 0}, {0, 0, 0}, 45000u << 8};
        assert_int_equal(magcal_q31_step(&g_filt, &zero, &r), MAGCAL_REJ_B_NEAR_ZERO);
        assert_true((r.flags & MAGCAL_FLAG_CAL_VALID) == 0u);
    }
    assert_int_equal(magcal_q31_step(&g_filt, &good, &r), MAGCAL_OK);
    assert_true((r.flags & MAGCAL_FLAG_CAL_VALID) != 0u);
    assert_int_equal(magcal_q31_get_estimate(&g_filt, &e0), MAGCAL_OK);

    magcal_q31_sample_t s = good;
    s.t_us += 1000000;
    s.b_counts[1] = -200001; /* beyond the range: saturated reading */
    assert_int_equal(magcal_q31_step(&g_filt, &s, &r), MAGCAL_REJ_B_RANGE);
    assert_int_equal(r.status, MAGCAL_REJ_B_RANGE);
    assert_same_estimate(&e0);

    s = good;
    s.t_us += 2000000;
    s.duty_q15[2] = MAGCAL_Q31_DUTY_ONE + 1;
    assert_int_equal(magcal_q31_step(&g_filt, &s, &r), MAGCAL_REJ_DUTY_RANGE);
    s.duty_q15[2] = -MAGCAL_Q31_DUTY_ONE; /* -1 exactly is valid */
    s.href_nT_q8 = 9999u << 8;
    assert_int_equal(magcal_q31_step(&g_filt, &s, &r), MAGCAL_REJ_HREF_RANGE);
    s.href_nT_q8 = (100000u << 8) + 1u;
    assert_int_equal(magcal_q31_step(&g_filt, &s, &r), MAGCAL_REJ_HREF_RANGE);
    assert_same_estimate(&e0);

    /* time: not increasing, then a jump beyond max_gap_s */
    s = good;
    assert_int_equal(magcal_q31_step(&g_filt, &s, &r), MAGCAL_REJ_TIME_NOT_INCREASING);
    s.t_us = good.t_us + (int64_t)c.max_gap_s * 1000000 + 1;
    assert_int_equal(magcal_q31_step(&g_filt, &s, &r), MAGCAL_REJ_TIME_JUMP);
    assert_same_estimate(&e0);
    {
        /* the jump added max_gap_s of process noise: sigmas grew */
        magcal_q31_estimate_t e1;
        assert_int_equal(magcal_q31_get_estimate(&g_filt, &e1), MAGCAL_OK);
        assert_true(e1.bias_sigma_nT_q8[0] > e0.bias_sigma_nT_q8[0]);
    }

    /* a gross error is gated */
    s = good;
    s.t_us = good.t_us + (int64_t)c.max_gap_s * 1000000 + 3000000;
    s.href_nT_q8 = 100000u << 8; /* |B| is ~44,000 nT */
    assert_int_equal(magcal_q31_step(&g_filt, &s, &r), MAGCAL_REJ_OUTLIER);
    assert_true(r.nis_q16 > c.gate_nis_q16);

    magcal_counters_t cnt;
    assert_int_equal(magcal_q31_get_counters(&g_filt, &cnt), MAGCAL_OK);
    assert_int_equal(cnt.used, 1u);
    assert_int_equal(cnt.rejected[MAGCAL_REJ_B_NONFINITE - MAGCAL_REJ_B_NEAR_ZERO], 1u);
    assert_int_equal(cnt.rejected[MAGCAL_REJ_B_NONFINITE - MAGCAL_REJ_HREF_RANGE], 2u);

    /* lag 1: the first sample has no duty history */
    c.duty_lag = 1u;
    assert_int_equal(magcal_q31_init(&g_filt, &c), MAGCAL_OK);
    assert_int_equal(magcal_q31_step(&g_filt, &good, &r), MAGCAL_REJ_NO_DUTY_HISTORY);
    s = good;
    s.t_us += 1000000;
    assert_int_equal(magcal_q31_step(&g_filt, &s, &r), MAGCAL_OK);

    /* apply checks its inputs too */
    int32_t out[3];
    const int32_t big[3] = {0, 0, 200001};
    const int32_t bad_duty[3] = {0, 40000, 0};
    assert_int_equal(magcal_q31_apply(&g_filt, big, NULL, out), MAGCAL_ERR_ARG);
    assert_int_equal(magcal_q31_apply(&g_filt, good.b_counts, bad_duty, out), MAGCAL_ERR_ARG);
    assert_int_equal(magcal_q31_apply(&g_filt, good.b_counts, NULL, out), MAGCAL_OK);
}

/* Run the generator and the filter; check the truth is within 4 sigma and
 * the residual at the end is at the noise floor. */
static void converge(magcal_model_t model, int lag, int n_samples)
{
    synth_config_t sc;
    synth_t gen;
    synth_default_config(&sc, SEED + (uint64_t)model, model != MAGCAL_MODEL_9);
    sc.lag = lag;
    if (model == MAGCAL_MODEL_9) {
        sc.duty_hold_s = 0.0;
    } else if (model == MAGCAL_MODEL_12) {
        for (int i = 0; i < 9; ++i) {
            if (i / 3 != i % 3) {
                sc.truth.K_nT[i / 3][i % 3] = 0.0;
            }
        }
    }
    synth_init(&gen, &sc);
    magcal_q31_config_t c;
    default_cfg(&c, model);
    c.duty_lag = (uint8_t)lag;
    assert_int_equal(magcal_q31_init(&g_filt, &c), MAGCAL_OK);
    double ss_res = 0.0, ss_floor = 0.0;
    int n_tail = 0;
    for (int k = 0; k < n_samples; ++k) {
        synth_sample_t in;
        magcal_q31_sample_t s;
        magcal_q31_result_t r;
        synth_next(&gen, &in);
        to_q31(&in, &s);
        const magcal_status_t st = magcal_q31_step(&g_filt, &s, &r);
        assert_true(st == MAGCAL_OK || st == MAGCAL_REJ_OUTLIER || (lag == 1 && k == 0));
        if (k >= n_samples - n_samples / 4 && (r.flags & MAGCAL_FLAG_CAL_VALID)) {
            const double res = r.residual_nT_q8 / Q8;
            ss_res += res * res;
            ss_floor += in.floor_nT * in.floor_nT;
            ++n_tail;
        }
    }
    magcal_q31_estimate_t e;
    assert_int_equal(magcal_q31_get_estimate(&g_filt, &e), MAGCAL_OK);
    for (int i = 0; i < 3; ++i) {
        const double sig = e.bias_sigma_nT_q8[i] / Q8;
        assert_true(sig > 0.0 && sig < 50.0);
        assert_true(fabs(e.bias_nT_q8[i] / Q8 - sc.truth.bias_nT[i]) < 4.0 * sig + 1.0);
    }
    for (int i = 0; i < 6; ++i) {
        const double sig = e.D_sigma_q30[i] / Q30;
        assert_true(sig > 0.0);
        assert_true(fabs(e.D_q30[i] / Q30 - sc.truth.D[i]) < 4.0 * sig + 1e-5);
    }
    if (model != MAGCAL_MODEL_9) {
        for (int i = 0; i < 3; ++i) {
            for (int j = 0; j < 3; ++j) {
                if (model == MAGCAL_MODEL_12 && i != j) {
                    assert_int_equal(e.K_nT_q8[i][j], 0);
                    continue;
                }
                const double sig = e.K_sigma_nT_q8[i][j] / Q8;
                assert_true(sig > 0.0 && sig < 100.0);
                assert_true(fabs(e.K_nT_q8[i][j] / Q8 - sc.truth.K_nT[i][j]) < 4.0 * sig + 1.0);
            }
        }
    }
    assert_int_equal(e.converged, 1);
    assert_true(n_tail > 0);
    assert_true(ss_res < 1.2 * 1.2 * ss_floor);
}

/* A factor that cannot be downdated (a zero pivot, as a memory upset or a
 * degenerate covariance would leave it) is detected, reported and repaired
 * to its diagonal; the estimate is unchanged and the next sample is used. */
static void test_factorisation_failure(void **state)
{
    (void)state;
    magcal_q31_config_t c;
    default_cfg(&c, MAGCAL_MODEL_9);
    c.integrity_check = 0u; /* the poke below tests the downdate, not the upset check */
    assert_int_equal(magcal_q31_init(&g_filt, &c), MAGCAL_OK);
    const int n = 9;
    magcal_q31_sample_t s = {0, {60000, -40000, 50000}, {0, 0, 0}, 45000u << 8};
    magcal_q31_result_t r;
    magcal_q31_estimate_t e0;
    assert_int_equal(magcal_q31_step(&g_filt, &s, &r), MAGCAL_OK);
    assert_int_equal(magcal_q31_get_estimate(&g_filt, &e0), MAGCAL_OK);
    g_filt.L_q31[0] = 0; /* zero pivot: L L^T - v v^T has no Cholesky factor */
    s.t_us += 1000000;
    s.b_counts[0] = 70000;
    assert_int_equal(magcal_q31_step(&g_filt, &s, &r), MAGCAL_REJ_COVARIANCE);
    assert_true((r.flags & MAGCAL_FLAG_COV_REPAIRED) != 0u);
    assert_true((r.flags & MAGCAL_FLAG_CAL_VALID) != 0u);
    assert_same_estimate(&e0);
    /* repaired: diagonal, every scaled variance in (0, 1] */
    for (int i = 0; i < n; ++i) {
        assert_true(g_filt.L_q31[i * n + i] > 0);
        for (int k = 0; k < i; ++k) {
            assert_int_equal(g_filt.L_q31[i * n + k], 0);
        }
    }
    s.t_us += 1000000;
    s.b_counts[1] = -30000;
    assert_int_equal(magcal_q31_step(&g_filt, &s, &r), MAGCAL_OK);
}

/* The extremes of the covariance the formats hold: initial sigmas just
 * below the field norm (the largest scaled factor entries and field
 * sigma points) and of 1 nT / 1e-6 (the smallest), started at the
 * truth. Both run without a numeric or factorisation rejection and stay
 * at the truth within their sigmas. */
static void run_extreme(uint32_t bias_sigma_nT, uint32_t d_sigma_q30, int start_at_truth, int n_samples)
{
    synth_config_t sc;
    synth_t gen;
    synth_default_config(&sc, SEED + 7u, 0);
    sc.duty_hold_s = 0.0;
    synth_init(&gen, &sc);
    magcal_q31_config_t c;
    default_cfg(&c, MAGCAL_MODEL_9);
    c.init_bias_sigma_nT = bias_sigma_nT;
    c.init_d_sigma_q30 = d_sigma_q30;
    if (start_at_truth) {
        for (int i = 0; i < 3; ++i) {
            c.init_bias_nT[i] = (int32_t)lround(sc.truth.bias_nT[i]);
        }
        for (int i = 0; i < 6; ++i) {
            c.init_D_q30[i] = (int32_t)lround(sc.truth.D[i] * Q30);
        }
    }
    assert_int_equal(magcal_q31_init(&g_filt, &c), MAGCAL_OK);
    for (int k = 0; k < n_samples; ++k) {
        synth_sample_t in;
        magcal_q31_sample_t s;
        magcal_q31_result_t r;
        synth_next(&gen, &in);
        to_q31(&in, &s);
        const magcal_status_t st = magcal_q31_step(&g_filt, &s, &r);
        if (!(st == MAGCAL_OK || st == MAGCAL_REJ_OUTLIER || st == MAGCAL_REJ_BOUNDS)) {
            print_error("sample %d: status %d\n", k, (int)st);
        }
        assert_true(st == MAGCAL_OK || st == MAGCAL_REJ_OUTLIER || st == MAGCAL_REJ_BOUNDS);
    }
    magcal_q31_estimate_t e;
    assert_int_equal(magcal_q31_get_estimate(&g_filt, &e), MAGCAL_OK);
    for (int i = 0; i < 3; ++i) {
        const double sig = e.bias_sigma_nT_q8[i] / Q8;
        assert_true(sig > 0.0 && sig <= (double)bias_sigma_nT * 1.001);
        assert_true(fabs(e.bias_nT_q8[i] / Q8 - sc.truth.bias_nT[i]) < 4.0 * sig + 2.0);
    }
}

/* A prior as large as the field is beyond the range where the unscented
 * transform in the three dimensions of the corrected field and the one in
 * the n state dimensions agree: the cold start settles more slowly (one
 * bias 4.7 sigma off after 1,500 samples, 1.9 sigma after 3,000). */
#define LARGEST_SAMPLES 3000
static void test_covariance_largest(void **state)
{
    (void)state;
    run_extreme(49999u, (uint32_t)(0.2 * Q30), 0, LARGEST_SAMPLES);
}

static void test_covariance_smallest(void **state)
{
    (void)state;
    run_extreme(1u, 1074u, 1, 1000); /* 1 nT, 1e-6 */
}

/* A run of divergence_rejects outliers inflates the covariance (capped at
 * the initial variances) and is flagged; reset returns to the initial state. */
static void test_divergence_and_reset(void **state)
{
    (void)state;
    synth_config_t sc;
    synth_t gen;
    synth_default_config(&sc, SEED + 11u, 0);
    sc.duty_hold_s = 0.0;
    synth_init(&gen, &sc);
    magcal_q31_config_t c;
    default_cfg(&c, MAGCAL_MODEL_9);
    /* the run of outliers would also be a bias jump for the jump test,
     * which opens the bias covariance, and would raise the learnt noise
     * scale, which scales it: this test is about the inflation */
    c.jump_window = 0u;
    c.noise_window = 0u;
    assert_int_equal(magcal_q31_init(&g_filt, &c), MAGCAL_OK);
    synth_sample_t in;
    magcal_q31_sample_t s;
    magcal_q31_result_t r;
    for (int k = 0; k < 800; ++k) {
        synth_next(&gen, &in);
        to_q31(&in, &s);
        (void)magcal_q31_step(&g_filt, &s, &r);
    }
    magcal_q31_estimate_t e0, e1;
    assert_int_equal(magcal_q31_get_estimate(&g_filt, &e0), MAGCAL_OK);
    int inflated_at = -1;
    for (int k = 0; k < (int)c.divergence_rejects; ++k) {
        synth_next(&gen, &in);
        in.href_nT += 8000.0; /* every sample far beyond the gate */
        to_q31(&in, &s);
        assert_int_equal(magcal_q31_step(&g_filt, &s, &r), MAGCAL_REJ_OUTLIER);
        if ((r.flags & MAGCAL_FLAG_COV_INFLATED) != 0u) {
            inflated_at = k;
        }
    }
    assert_int_equal(inflated_at, (int)c.divergence_rejects - 1);
    assert_int_equal(magcal_q31_get_estimate(&g_filt, &e1), MAGCAL_OK);
    for (int i = 0; i < 3; ++i) {
        /* sigma grew by sqrt(inflation) = 10 (within rounding), below the initial sigma */
        const double ratio = (double)e1.bias_sigma_nT_q8[i] / (double)e0.bias_sigma_nT_q8[i];
        assert_true(ratio > 9.9 && ratio < 10.1);
        assert_true(e1.bias_sigma_nT_q8[i] <= (int32_t)(c.init_bias_sigma_nT << 8));
    }
    magcal_counters_t cnt;
    assert_int_equal(magcal_q31_get_counters(&g_filt, &cnt), MAGCAL_OK);
    assert_int_equal(cnt.inflations, 1u);

    assert_int_equal(magcal_q31_reset(NULL), MAGCAL_ERR_NULL);
    assert_int_equal(magcal_q31_reset(&g_filt), MAGCAL_OK);
    assert_int_equal(magcal_q31_get_counters(&g_filt, &cnt), MAGCAL_OK);
    assert_int_equal(cnt.used, 0u);
    assert_int_equal(magcal_q31_get_estimate(&g_filt, &e1), MAGCAL_OK);
    for (int i = 0; i < 3; ++i) {
        assert_int_equal(e1.bias_nT_q8[i], 0);
        assert_true(fabs(e1.bias_sigma_nT_q8[i] / Q8 - (double)c.init_bias_sigma_nT) < 0.01);
    }
}

/* A bias bound far inside the truth (max_bias_nT 100 nT against a truth
 * of 1200, -800, 2500 nT): updates that would cross it are shortened
 * (MAGCAL_FLAG_STEP_SHORTENED) or, when the last halving still crosses
 * it, refused (MAGCAL_REJ_BOUNDS); the estimate never leaves the bound on
 * either side. */
#define BOUNDS_MAX_BIAS_NT 100u
#define BOUNDS_SAMPLES 300
static void test_bias_bound_held(void **state)
{
    (void)state;
    synth_config_t sc;
    synth_t gen;
    synth_default_config(&sc, SEED + 11u, 0);
    sc.duty_hold_s = 0.0;
    synth_init(&gen, &sc);
    magcal_q31_config_t c;
    default_cfg(&c, MAGCAL_MODEL_9);
    c.max_bias_nT = BOUNDS_MAX_BIAS_NT;
    assert_int_equal(magcal_q31_init(&g_filt, &c), MAGCAL_OK);
    int shortened = 0;
    int refused = 0;
    for (int k = 0; k < BOUNDS_SAMPLES; ++k) {
        synth_sample_t in;
        magcal_q31_sample_t s;
        magcal_q31_result_t r;
        synth_next(&gen, &in);
        to_q31(&in, &s);
        const magcal_status_t st = magcal_q31_step(&g_filt, &s, &r);
        refused += st == MAGCAL_REJ_BOUNDS;
        shortened += st == MAGCAL_OK && (r.flags & MAGCAL_FLAG_STEP_SHORTENED) != 0u;
        magcal_q31_estimate_t e;
        assert_int_equal(magcal_q31_get_estimate(&g_filt, &e), MAGCAL_OK);
        for (int i = 0; i < 3; ++i) {
            assert_true(fabs(e.bias_nT_q8[i] / Q8) <= (double)BOUNDS_MAX_BIAS_NT + 1.0);
        }
    }
    print_message("bias bound 100 nT: %d updates shortened, %d refused of %d\n", shortened, refused, BOUNDS_SAMPLES);
    assert_true(shortened > 0);
    assert_true(refused > 0);
}

static void test_converge_9(void **state)
{
    (void)state;
    converge(MAGCAL_MODEL_9, 0, 1500);
}

static void test_converge_12(void **state)
{
    (void)state;
    converge(MAGCAL_MODEL_12, 0, 2000);
}

static void test_converge_18_lag1(void **state)
{
    (void)state;
    converge(MAGCAL_MODEL_18, 1, 2500);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_config_defaults_and_null), cmocka_unit_test(test_config_rejected),
        cmocka_unit_test(test_bad_inputs),               cmocka_unit_test(test_factorisation_failure),
        cmocka_unit_test(test_covariance_largest),       cmocka_unit_test(test_covariance_smallest),
        cmocka_unit_test(test_divergence_and_reset),     cmocka_unit_test(test_converge_9),
        cmocka_unit_test(test_converge_12),              cmocka_unit_test(test_converge_18_lag1),
        cmocka_unit_test(test_bias_bound_held),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
