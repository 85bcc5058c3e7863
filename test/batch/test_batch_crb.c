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
    hs_crb_model_t m = {9, {s1, s2, s3}, sref, 0.0, 0u, 0.0};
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
    hs_crb_model_t m = {18, {100.0, 100.0, 100.0}, 0.0, 0.0, 0u, 0.0};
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

/* Term columns: B = (h, 0, 0), x = 0, T - T0 = 5 C, a = (2, -3): yhat = e_x,
 * dh/dc_b = (-5, 0, 0), dh/dc_D = (5 h, 0, 0), dh/dG1 = (-2, 0, 0),
 * dh/dG2 = (3, 0, 0), in the state order after K. */
static void test_fisher_terms(void **state)
{
    (void)state;
    const double h = 40000.0;
    hs_crb_model_t m = {18, {100.0, 100.0, 100.0}, 0.0, 0.0, MAGCAL_TERMS_ALL, 20.0};
    assert_int_equal(hs_crb_states(&m), 30);
    double x[HS_CRB_MAX_N] = {0};
    hs_crb_sample_t s;
    memset(&s, 0, sizeof s);
    s.b_nT[0] = h;
    s.href_nT = h;
    s.temp_C = 25.0;
    s.aux[0] = 2.0;
    s.aux[1] = -3.0;
    double g[HS_CRB_MAX_N], r;
    assert_int_equal(hs_crb_row(&m, x, &s, g, &r), 0);
    const double want[12] = {-5.0, 0, 0, 5.0 * h, 0, 0, -2.0, 0, 0, 3.0, 0, 0};
    for (int i = 0; i < 12; ++i) {
        ASSERT_NEAR(g[18 + i], want[i], 1e-9);
    }
    /* only c_D and G2: their columns follow K directly */
    m.terms = MAGCAL_TERM_TEMP_SCALE | MAGCAL_TERM_AUX2;
    assert_int_equal(hs_crb_states(&m), 24);
    assert_int_equal(hs_crb_row(&m, x, &s, g, &r), 0);
    ASSERT_NEAR(g[18], 5.0 * h, 1e-9);
    ASSERT_NEAR(g[21], 3.0, 1e-12);
    /* an enabled term's missing input: the sample counts for nothing */
    double j[24 * 24];
    memset(j, 0, sizeof j);
    s.aux[1] = (double)NAN;
    assert_int_equal(hs_crb_fisher_add(&m, x, &s, j), 0);
    m.terms = MAGCAL_TERM_TEMP_SCALE; /* aux2 not read */
    assert_int_equal(hs_crb_fisher_add(&m, x, &s, j), 1);
    m.terms = 0x10u;
    assert_int_equal(hs_crb_states(&m), -1);
}

/* The row against central differences of h = |y| at a state with every
 * term non-zero, y written out here from the model of docs/temperature.md. */
static double h_of(const double *x, const hs_crb_sample_t *s, double t0)
{
    const double *b = s->b_nT, *u = s->u_eff;
    const double dt = s->temp_C - t0;
    const double dm[3][3] = {{x[3] + x[21] * dt, x[6], x[7]}, {x[6], x[4] + x[22] * dt, x[8]},
                             {x[7], x[8], x[5] + x[23] * dt}};
    double y[3];
    for (int i = 0; i < 3; ++i) {
        y[i] = b[i] - x[i] - x[18 + i] * dt - x[24 + i] * s->aux[0] - x[27 + i] * s->aux[1];
        for (int k = 0; k < 3; ++k) {
            y[i] += dm[i][k] * b[k] - x[9 + 3 * i + k] * u[k];
        }
    }
    return sqrt(y[0] * y[0] + y[1] * y[1] + y[2] * y[2]);
}

static void test_row_terms_numeric(void **state)
{
    (void)state;
    const hs_crb_model_t m = {18, {100.0, 80.0, 120.0}, 50.0, 0.0, MAGCAL_TERMS_ALL, 20.0};
    double x[30];
    const double bias[3] = {800, -1200, 400}, d[6] = {0.01, -0.02, 0.015, 0.004, -0.003, 0.002};
    const double k[3][3] = {{1500, -300, 200}, {400, 1800, -600}, {-100, 700, 2100}};
    const double cb[3] = {20, -15, 25}, cd[3] = {2e-4, -1.5e-4, 2.5e-4}, gg[2][3] = {{250, -180, 120}, {-150, 90, 200}};
    hs_crb_pack_state(18, bias, d, k, x);
    assert_int_equal(hs_crb_pack_terms(MAGCAL_TERMS_ALL, cb, cd, gg, &x[18]), 12);
    hs_crb_sample_t s = {{21000.0, -33000.0, 14000.0}, {0.4, -0.7, 0.2}, 41000.0, 0.0, 31.5, {1.3, -0.6}};
    double g[30], r;
    assert_int_equal(hs_crb_row(&m, x, &s, g, &r), 0);
    for (int i = 0; i < 30; ++i) {
        const double step = (i >= 3 && i < 9) || (i >= 21 && i < 24) ? 1e-7 : 1e-2;
        double xp[30], xm[30];
        memcpy(xp, x, sizeof xp);
        memcpy(xm, x, sizeof xm);
        xp[i] += step;
        xm[i] -= step;
        const double num = (h_of(xp, &s, 20.0) - h_of(xm, &s, 20.0)) / (2.0 * step);
        ASSERT_NEAR(g[i], num, 1e-6 * (fabs(num) + 1.0));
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
    hs_crb_model_t m = {18, {100.0, 100.0, 100.0}, 1e-3, 0.0, 0u, 0.0};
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
        cmocka_unit_test(test_fisher_terms),
        cmocka_unit_test(test_row_terms_numeric),
        cmocka_unit_test(test_bound_vs_batch),
        cmocka_unit_test(test_bound_singular),
        cmocka_unit_test(test_host_gating),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
