/* SPDX-License-Identifier: Apache-2.0 */
/* Building blocks of the unscented update: the weights, and the predicted
 * measurement and its variance against a finite-difference linearisation
 * of the measurement model |(I + D) B - b - K u|. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include <cmocka.h>

#include "magcal/magcal.h"
#include "near.h"

static const magcal_model_t models[] = {MAGCAL_MODEL_9, MAGCAL_MODEL_12, MAGCAL_MODEL_18};
#define N_MODELS (sizeof(models) / sizeof(models[0]))

/* Default weights (alpha = 1, beta = 2, kappa = 0) are non-negative, the mean
 * weights sum to one and gamma^2 = n + lambda; a kappa > 0 moves weight to the
 * centre and stays valid. */
static void test_weights(void **state)
{
    (void)state;
    static const double kappas[] = {0.0, 1.0, 3.0};
    for (size_t m = 0; m < 2u * N_MODELS; ++m) {
        for (size_t k = 0; k < sizeof(kappas) / sizeof(kappas[0]); ++k) {
            magcal_config_t cfg;
            magcal_filter_t f;
            /* the measurement transform has 3 dimensions, the state transform n */
            const int state_ut = m >= N_MODELS;
            assert_int_equal(magcal_config_default(&cfg, models[m % N_MODELS]), MAGCAL_OK);
            cfg.ukf_kappa = (magcal_real_t)kappas[k];
            cfg.ukf_transform = state_ut ? MAGCAL_UKF_STATE : MAGCAL_UKF_MEASUREMENT;
            assert_int_equal(magcal_init(&f, &cfg), MAGCAL_OK);
            const double n = state_ut ? (double)models[m % N_MODELS] : 3.0;
            const double lambda = n * 0.0 + kappas[k]; /* alpha = 1: lambda = kappa */
            const double wm0 = 1.0 - 2.0 * n * (double)f.k.wi;
            assert_true(f.k.wi > 0);
            assert_true(wm0 >= -1e-6);
            assert_true(f.k.wc0 >= 0);
            ASSERT_NEAR(wm0, lambda / (n + lambda), 1e-6);
            ASSERT_NEAR((double)f.k.gamma * (double)f.k.gamma, n + lambda, 1e-4);
            ASSERT_NEAR((double)f.k.wc0, lambda / (n + lambda) + 2.0, 1e-6);
        }
    }
}

/* |y| for a calibration applied with magcal_apply, in nT. */
static double model_magnitude(magcal_filter_t *f, const magcal_calibration_t *cal, const magcal_real_t b[3],
                              const magcal_real_t u[3])
{
    magcal_real_t y[3];
    assert_int_equal(magcal_load(f, cal, 1, 1e-3f, 1), MAGCAL_OK);
    assert_int_equal(magcal_apply(f, b, u, y), MAGCAL_OK);
    return sqrt((double)y[0] * (double)y[0] + (double)y[1] * (double)y[1] + (double)y[2] * (double)y[2]);
}

/* Pointer to state element i inside a calibration, in the filter's order. */
static magcal_real_t *cal_element(magcal_calibration_t *c, magcal_model_t model, int i)
{
    if (i < 3) {
        return &c->bias_nT[i];
    }
    if (i < 9) {
        return &c->D[i - 3];
    }
    if (model == MAGCAL_MODEL_12) {
        return &c->K_nT[i - 9][i - 9];
    }
    return &c->K_nT[(i - 9) / 3][(i - 9) % 3];
}

/* First step from P0 = diag(sigma0^2): the unscented prediction must match
 * the linearised one, zhat = h(x) + O(sigma^2) and
 * Pzz = sum_i (dh/dx_i)^2 sigma_i^2 + R, with dh/dx by central differences
 * and R = y^T Sigma y / |y|^2 + sigma_ref^2. */
static void test_measurement_against_finite_differences(void **state)
{
    (void)state;
    const magcal_real_t b_raw[3] = {21000.0f, -14000.0f, 26000.0f};
    const magcal_real_t duty[3] = {0.6f, -0.3f, 0.8f};
    const double noise[3] = {80.0, 150.0, 120.0};
    const double ref_sigma = 90.0;
    for (size_t m = 0; m < N_MODELS; ++m) {
        magcal_config_t cfg;
        magcal_filter_t f, probe;
        magcal_config_default(&cfg, models[m]);
        for (int i = 0; i < 3; ++i) {
            cfg.sensor_noise_nT[i] = (magcal_real_t)noise[i];
        }
        cfg.ref_sigma_nT = (magcal_real_t)ref_sigma;
        cfg.init_bias_nT[0] = 900.0f;
        cfg.init_bias_nT[1] = -400.0f;
        cfg.init_bias_nT[2] = 1500.0f;
        cfg.init_D[0] = 0.02f;
        cfg.init_D[4] = -0.01f;
        cfg.init_K_nT[0][0] = 1200.0f;
        cfg.init_K_nT[1][1] = -800.0f;
        cfg.init_K_nT[2][2] = 700.0f;
        cfg.init_K_nT[0][2] = 500.0f;
        cfg.init_K_nT[2][1] = -300.0f;
        /* Small enough that second-order terms stay below 0.1 % of Pzz. */
        cfg.init_bias_sigma_nT = 60.0f;
        cfg.init_d_sigma = 1.5e-3f;
        cfg.init_k_sigma_nT = 80.0f;
        cfg.gate_nis = 1e6f;
        assert_int_equal(magcal_init(&f, &cfg), MAGCAL_OK);
        assert_int_equal(magcal_init(&probe, &cfg), MAGCAL_OK);

        magcal_calibration_t x0;
        memset(&x0, 0, sizeof(x0));
        memcpy(x0.bias_nT, cfg.init_bias_nT, sizeof(x0.bias_nT));
        memcpy(x0.D, cfg.init_D, sizeof(x0.D));
        memcpy(x0.K_nT, cfg.init_K_nT, sizeof(x0.K_nT));
        const int n = (int)models[m];
        if (n == 12) {
            x0.K_nT[0][2] = x0.K_nT[2][1] = 0;
        }
        const magcal_real_t *u = (n == 9) ? NULL : duty;
        magcal_real_t u0[3] = {0, 0, 0};
        const double h0 = model_magnitude(&probe, &x0, b_raw, u != NULL ? u : u0);

        double jpj = 0.0;
        for (int i = 0; i < n; ++i) {
            const double sigma = (i < 3) ? 60.0 : (i < 9) ? 1.5e-3 : 80.0;
            const double step = sigma * 1e-2;
            magcal_calibration_t xp = x0, xm = x0;
            *cal_element(&xp, models[m], i) += (magcal_real_t)step;
            *cal_element(&xm, models[m], i) -= (magcal_real_t)step;
            const double hp = model_magnitude(&probe, &xp, b_raw, u != NULL ? u : u0);
            const double hm = model_magnitude(&probe, &xm, b_raw, u != NULL ? u : u0);
            const double dh = (hp - hm) / (2.0 * step);
            jpj += dh * dh * sigma * sigma;
        }
        magcal_real_t y[3];
        assert_int_equal(magcal_load(&probe, &x0, 1, 1e-3f, 1), MAGCAL_OK);
        assert_int_equal(magcal_apply(&probe, b_raw, u, y), MAGCAL_OK);
        double ysy = 0.0, yy = 0.0;
        for (int i = 0; i < 3; ++i) {
            ysy += (double)y[i] * (double)y[i] * noise[i] * noise[i];
            yy += (double)y[i] * (double)y[i];
        }
        const double r = ysy / yy + ref_sigma * ref_sigma;

        const double href = h0 + 300.0;
        magcal_sample_t s = {0, {b_raw[0], b_raw[1], b_raw[2]}, {duty[0], duty[1], duty[2]}, (magcal_real_t)href, 0, NAN, {NAN, NAN}};
        magcal_result_t res;
        assert_int_equal(magcal_step(&f, &s, &res), MAGCAL_OK);
        /* innovation = href - zhat, zhat = h(x) + curvature term (< 1 nT here) */
        ASSERT_NEAR((double)res.innovation_nT, href - h0, 1.0);
        const double pzz = (double)res.innovation_nT * (double)res.innovation_nT / (double)res.nis;
        const double expected = jpj + r;
        print_message("model %d: Pzz %.2f nT^2 unscented vs %.2f linearised (R %.2f)\n", n, pzz, expected, r);
        assert_true(fabs(pzz - expected) <= 2e-3 * expected);
    }
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_weights),
        cmocka_unit_test(test_measurement_against_finite_differences),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
