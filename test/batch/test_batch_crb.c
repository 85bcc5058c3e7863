/* SPDX-License-Identifier: Apache-2.0 */
/* Fisher information of host_sim/batch (hs_crb_*) against a hand
 * computation on a tiny case, its inverse, and the batch covariance
 * against the bound at the truth on synthetic data. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include <cmocka.h>

#include "hs_batch.h"
#include "near.h"
#include "synth.h"

/* Two samples, model 9, truth b = (b0, 0, 0), D = 0:
 *  1. B = (h + b0, 0, 0): y = (h, 0, 0), yhat = e_x, R = s1^2,
 *     dh/dx = (-1, 0, 0, h + b0, 0, 0, 0, 0, 0);
 *  2. B = (c + b0, c, 0), c = h / sqrt2: y = (c, c, 0), yhat = (1, 1, 0)/sqrt2,
 *     R = (s1^2 + s2^2) / 2 + sref^2,
 *     dh/dx = (-1/sqrt2, -1/sqrt2, 0, (c + b0)/sqrt2, c/sqrt2, 0, (c + c + b0)/sqrt2, 0, 0). */
static void test_fisher_hand(void **state)
{
    (void)state;
    const double h = 30000.0, b0 = 500.0, s1 = 100.0, s2 = 50.0, s3 = 80.0, sref = 20.0;
    const double c = h / sqrt(2.0), r2 = 1.0 / sqrt(2.0);
    hs_crb_model_t m = {9, {s1, s2, s3}, sref, 0.0};
    const double bias[3] = {b0, 0.0, 0.0}, d[6] = {0, 0, 0, 0, 0, 0}, k[3][3] = {{0}};
    double x[18];
    hs_crb_pack_state(9, bias, d, k, x);
    hs_crb_sample_t s[2];
    memset(s, 0, sizeof s);
    s[0].b_nT[0] = h + b0;
    s[0].href_nT = h;
    s[0].href_sigma_nT = 1e-9; /* explicit (near zero) reference sigma for sample 1 */
    s[1].b_nT[0] = c + b0;
    s[1].b_nT[1] = c;
    s[1].href_nT = h;
    double j[81];
    size_t used = 0;
    assert_int_equal(hs_crb_fisher(&m, x, s, 2, j, &used), 0);
    assert_int_equal(used, 2);
    const double g1[9] = {-1, 0, 0, h + b0, 0, 0, 0, 0, 0};
    const double g2[9] = {-r2, -r2, 0, (c + b0) * r2, c * r2, 0, (2.0 * c + b0) * r2, 0, 0};
    const double rr1 = s1 * s1 + 1e-18, rr2 = 0.5 * (s1 * s1 + s2 * s2) + sref * sref;
    for (int a = 0; a < 9; ++a) {
        for (int b = 0; b < 9; ++b) {
            const double want = g1[a] * g1[b] / rr1 + g2[a] * g2[b] / rr2;
            ASSERT_NEAR(j[a * 9 + b], want, 1e-12 * (fabs(want) + 1e-6));
        }
    }
}

/* K columns: B = (h, 0, 0), u = (1, 0, 0.5), b = D = K = 0: dh/dK_1j = -u_j. */
static void test_fisher_k(void **state)
{
    (void)state;
    hs_crb_model_t m = {18, {100.0, 100.0, 100.0}, 0.0, 0.0};
    double x[18] = {0};
    hs_crb_sample_t s;
    memset(&s, 0, sizeof s);
    s.b_nT[0] = 40000.0;
    s.u_eff[0] = 1.0;
    s.u_eff[2] = 0.5;
    s.href_nT = 40000.0;
    double g[18], r;
    assert_int_equal(hs_crb_row(&m, x, &s, g, &r), 0);
    ASSERT_NEAR(r, 1e4, 1e-9);
    ASSERT_NEAR(g[9], -1.0, 1e-15);
    ASSERT_NEAR(g[10], 0.0, 1e-15);
    ASSERT_NEAR(g[11], -0.5, 1e-15);
    for (int i = 12; i < 18; ++i) {
        ASSERT_NEAR(g[i], 0.0, 1e-15);
    }
    m.model = 12;
    assert_int_equal(hs_crb_row(&m, x, &s, g, &r), 0);
    ASSERT_NEAR(g[9], -1.0, 1e-15);
    ASSERT_NEAR(g[10], 0.0, 1e-15);
    ASSERT_NEAR(g[11], 0.0, 1e-15);
}

static void synth_samples(int n, int count, uint64_t seed, hs_crb_sample_t *cs, magcal_sample_t *ms,
                          synth_truth_t *truth)
{
    synth_config_t sc;
    synth_default_config(&sc, seed, n > 9);
    *truth = sc.truth;
    synth_t gen;
    synth_init(&gen, &sc);
    for (int k = 0; k < count; ++k) {
        synth_sample_t s;
        synth_next(&gen, &s);
        memset(&cs[k], 0, sizeof cs[k]);
        memset(&ms[k], 0, sizeof ms[k]);
        ms[k].t_us = s.t_us;
        for (int i = 0; i < 3; ++i) {
            cs[k].b_nT[i] = s.b_nT[i];
            cs[k].u_eff[i] = s.duty[i];
            ms[k].b_nT[i] = s.b_nT[i];
            ms[k].duty[i] = s.duty[i];
        }
        cs[k].href_nT = s.href_nT;
        ms[k].href_nT = s.href_nT;
    }
}

#define N_CMP 3000
static hs_crb_sample_t crb_s[N_CMP];
static magcal_sample_t mag_s[N_CMP];

/* J^-1 J = I, and the batch covariance (its Fisher information at its
 * estimate, from the z-form with fixed weights) equals the bound at the
 * truth within a few per cent per sigma. */
static void test_bound_vs_batch(void **state)
{
    (void)state;
    if (MAGCAL_MAX_STATES < 18) {
        skip(); /* built with a smaller MAGCAL_MAX_MODEL */
    }
    synth_truth_t t;
    synth_samples(18, N_CMP, 77u, crb_s, mag_s, &t);
    hs_crb_model_t m = {18, {100.0, 100.0, 100.0}, 1e-3, 0.0};
    double x[18], j[324], cov[324], sig[18];
    hs_crb_pack_state(18, t.bias_nT, t.D, (const double(*)[3])t.K_nT, x);
    assert_int_equal(hs_crb_fisher(&m, x, crb_s, N_CMP, j, NULL), 0);
    assert_int_equal(hs_crb_bound(j, 18, cov, sig), 0);
    for (int a = 0; a < 18; ++a) {
        for (int b = 0; b < 18; ++b) {
            double s = 0.0;
            for (int k = 0; k < 18; ++k) {
                s += j[a * 18 + k] * cov[k * 18 + b];
            }
            ASSERT_NEAR(s, a == b ? 1.0 : 0.0, 1e-8);
        }
    }
    magcal_config_t cfg;
    assert_int_equal(magcal_config_default(&cfg, MAGCAL_MODEL_18), MAGCAL_OK);
    cfg.ref_sigma_nT = 1e-3;
    static hs_batch_result_t res;
    assert_int_equal(hs_batch_run(&cfg, NULL, mag_s, N_CMP, &res), 0);
    double worst = 0.0;
    for (int i = 0; i < 18; ++i) {
        const double ratio = sqrt(res.cov[i * 18 + i]) / sig[i];
        if (fabs(ratio - 1.0) > worst) {
            worst = fabs(ratio - 1.0);
        }
        if (!(fabs(ratio - 1.0) < 0.05)) {
            fail_msg("state %d: batch sigma %.4g, bound %.4g", i, sqrt(res.cov[i * 18 + i]), sig[i]);
        }
    }
    print_message("batch sigma / CRB: worst deviation %.3f; final residual %.2f nT over %zu samples\n", worst,
                  res.rms_final_nT, res.n_rms);
    assert_true(res.rms_final_nT > 80.0 && res.rms_final_nT < 120.0);
}

/* The host batch gates outliers: 1 % of samples with 5,000 nT added. The
 * gated passes drop them and the estimate is back within 3 sigma of the
 * truth with a residual at the noise. */
static void test_host_gating(void **state)
{
    (void)state;
    if (MAGCAL_MAX_STATES < 18) {
        skip();
    }
    synth_config_t sc;
    synth_default_config(&sc, 91u, 1);
    sc.outlier_prob = 0.01;
    sc.outlier_nT = 5000.0;
    synth_t gen;
    synth_init(&gen, &sc);
    int n_out = 0;
    for (int k = 0; k < N_CMP; ++k) {
        synth_sample_t s;
        synth_next(&gen, &s);
        memset(&mag_s[k], 0, sizeof mag_s[k]);
        mag_s[k].t_us = s.t_us;
        for (int i = 0; i < 3; ++i) {
            mag_s[k].b_nT[i] = s.b_nT[i];
            mag_s[k].duty[i] = s.duty[i];
        }
        mag_s[k].href_nT = s.href_nT;
        n_out += s.outlier;
    }
    magcal_config_t cfg;
    assert_int_equal(magcal_config_default(&cfg, MAGCAL_MODEL_18), MAGCAL_OK);
    cfg.ref_sigma_nT = 1e-3;
    static hs_batch_result_t res;
    assert_int_equal(hs_batch_run(&cfg, NULL, mag_s, N_CMP, &res), 0);
    print_message("%d outliers, %zu gated\n", n_out, res.n_gated);
    assert_true(n_out > 10);
    /* an outlier nearly perpendicular to the field changes the magnitude by
     * only ~5000^2 / (2 |H|), below the gate: not all can be seen */
    assert_true(res.n_gated >= (size_t)n_out / 2 && res.n_gated <= (size_t)n_out + 10);
    double x[18], t[18];
    magcal_calibration_t cal;
    memcpy(cal.bias_nT, res.est.bias_nT, sizeof cal.bias_nT);
    memcpy(cal.D, res.est.D, sizeof cal.D);
    memcpy(cal.K_nT, res.est.K_nT, sizeof cal.K_nT);
    hs_crb_pack_state(18, cal.bias_nT, cal.D, (const double(*)[3])cal.K_nT, x);
    hs_crb_pack_state(18, sc.truth.bias_nT, sc.truth.D, (const double(*)[3])sc.truth.K_nT, t);
    for (int i = 0; i < 18; ++i) {
        const double z = (x[i] - t[i]) / sqrt(res.cov[i * 18 + i]);
        if (!(fabs(z) <= 3.0)) {
            fail_msg("state %d: z = %.2f after gating", i, z);
        }
    }
}

/* A bound that cannot exist (a singular J) is refused. */
static void test_bound_singular(void **state)
{
    (void)state;
    double j[81] = {0};
    double sig[9];
    assert_int_equal(hs_crb_bound(j, 9, NULL, sig), -1);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_fisher_hand),
        cmocka_unit_test(test_fisher_k),
        cmocka_unit_test(test_bound_vs_batch),
        cmocka_unit_test(test_bound_singular),
        cmocka_unit_test(test_host_gating),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
