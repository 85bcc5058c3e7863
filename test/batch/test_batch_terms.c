/* SPDX-License-Identifier: Apache-2.0 */
/* The batch initialiser with the temperature and auxiliary terms (issue 14,
 * "Batch and Cramer-Rao bound" in docs/temperature.md) on the generator's
 * presets with their fixed seeds, against their truth:
 *  - temp_orbit: c_b and c_D recovered within 3 sigma, the batch sigma
 *    within a factor of the Cramer-Rao bound at the truth;
 *  - temp_const: the temperature never varies, so both terms are dropped,
 *    held at their prior with the prior sigma, not determined, and b, D, K
 *    are those of the batch without terms;
 *  - aux_currents: G1, G2 (and c_b, c_D) within 3 sigma, sigma against the bound;
 *  - a warm start with the terms loads into the filter (full covariance).
 * The logged temperature and currents are the inputs (as a filter has
 * them); the truth uses the true ones. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>

#include "hs_batch.h"
#include "near.h"
#include "hs_scenario.h"

#define MAX_SAMPLES 30000
#define Z_MAX 3.0
/* The batch sigma against the bound at the truth: the z-form with fixed
 * weights is efficient to first order (test_batch_crb: within 5 % without
 * terms); the terms' inputs carry telemetry noise the bound ignores. */
#define CRB_RATIO_MIN 0.8
#define CRB_RATIO_MAX 1.25
#define REF_SIGMA_NT 1e-3 /* the generator's reference is the truth */

static magcal_sample_t ms[MAX_SAMPLES];
static hs_crb_sample_t cs[MAX_SAMPLES];
static hs_batch_result_t res;
static hs_batch_result_t res0;

typedef struct {
    size_t n;
} collect_t;

static int collect_cb(const hs_sample_t *s, void *vctx)
{
    collect_t *c = vctx;
    if (c->n >= MAX_SAMPLES) {
        return 1;
    }
    magcal_sample_t *m = &ms[c->n];
    hs_crb_sample_t *k = &cs[c->n];
    memset(m, 0, sizeof *m);
    memset(k, 0, sizeof *k);
    m->t_us = (int64_t)llround(s->t_s * 1e6);
    for (int i = 0; i < 3; ++i) {
        m->b_nT[i] = (magcal_real_t)s->b_nT[i];
        m->duty[i] = (magcal_real_t)s->duty[i];
        k->b_nT[i] = s->b_nT[i];
        k->u_eff[i] = s->u_eff[i];
    }
    m->href_nT = (magcal_real_t)s->href_nT;
    m->temp_C = (magcal_real_t)s->temp_log_C;
    m->aux[0] = (magcal_real_t)s->aux_log_A[0];
    m->aux[1] = (magcal_real_t)s->aux_log_A[1];
    k->href_nT = s->href_nT;
    k->temp_C = s->temp_log_C;
    k->aux[0] = s->aux_log_A[0];
    k->aux[1] = s->aux_log_A[1];
    c->n++;
    return 0;
}

static size_t run_preset(const char *name, hs_scenario_t *sc)
{
    char path[1024], err[512];
    const char *src = getenv("MAGCAL_SOURCE_DIR");
    snprintf(path, sizeof path, "%s/host_sim/scenarios/%s.scn", src != NULL ? src : ".", name);
    hs_scenario_defaults(sc);
    if (hs_scenario_load_file(path, sc, err, sizeof err) != 0) {
        fail_msg("%s", err);
    }
    collect_t c = {0};
    hs_truth_t tr;
    if (hs_scenario_run(sc, collect_cb, &c, &tr, err, sizeof err) != 0) {
        fail_msg("%s: %s", name, err);
    }
    return c.n;
}

static void config_for(const hs_scenario_t *sc, unsigned terms, magcal_config_t *cfg)
{
    assert_int_equal(magcal_config_default(cfg, MAGCAL_MODEL_18), MAGCAL_OK);
    for (int i = 0; i < 3; ++i) {
        cfg->sensor_noise_nT[i] = (magcal_real_t)sc->noise_nT[i];
    }
    cfg->ref_sigma_nT = (magcal_real_t)REF_SIGMA_NT;
    cfg->duty_lag = (uint8_t)sc->lag;
    cfg->aux.terms = (uint8_t)terms;
    cfg->aux.temp_ref_C = (magcal_real_t)sc->temp_ref_C;
}

/* Truth in the batch's state order (model 18, then the enabled terms). */
static int truth_state(const hs_scenario_t *sc, unsigned terms, double *x)
{
    hs_crb_pack_state(18, sc->bias_nT, sc->D, (const double(*)[3])sc->K_nT, x);
    const double g[2][3] = {{sc->aux[0].G_nT_A[0], sc->aux[0].G_nT_A[1], sc->aux[0].G_nT_A[2]},
                            {sc->aux[1].G_nT_A[0], sc->aux[1].G_nT_A[1], sc->aux[1].G_nT_A[2]}};
    return 18 + hs_crb_pack_terms(terms, sc->bias_temp_nT_C, sc->D_temp_C, g, &x[18]);
}

/* The batch estimate in state order. */
static void estimate_state(const hs_batch_result_t *r, unsigned terms, double *x)
{
    double b[3], d[6], k[3][3], tb[3], td[3], tg[2][3];
    for (int i = 0; i < 3; ++i) {
        b[i] = (double)r->est.bias_nT[i];
        tb[i] = (double)r->est.temp_bias_nT_C[i];
        td[i] = (double)r->est.temp_D_C[i];
        tg[0][i] = (double)r->est.aux_G_nT[0][i];
        tg[1][i] = (double)r->est.aux_G_nT[1][i];
        for (int j = 0; j < 3; ++j) {
            k[i][j] = (double)r->est.K_nT[i][j];
        }
    }
    for (int i = 0; i < 6; ++i) {
        d[i] = (double)r->est.D[i];
    }
    hs_crb_pack_state(18, b, d, (const double(*)[3])k, x);
    (void)hs_crb_pack_terms(terms, tb, td, (const double(*)[3])tg, &x[18]);
}

/* The bound of the samples at the truth. */
static void bound_at_truth(const magcal_config_t *cfg, size_t n_samples, const double *xt, int n, double *sig)
{
    const hs_crb_model_t m = {
        18,
        {(double)cfg->sensor_noise_nT[0], (double)cfg->sensor_noise_nT[1], (double)cfg->sensor_noise_nT[2]},
        (double)cfg->ref_sigma_nT,
        (double)cfg->ref_sigma_rel,
        (unsigned)cfg->aux.terms,
        (double)cfg->aux.temp_ref_C};
    static double j[HS_CRB_MAX_N * HS_CRB_MAX_N];
    assert_int_equal(hs_crb_states(&m), n);
    size_t used = 0;
    assert_int_equal(hs_crb_fisher(&m, xt, cs, n_samples, j, &used), 0);
    assert_true(used > n_samples / 2);
    assert_int_equal(hs_crb_bound(j, n, NULL, sig), 0);
    for (int i = 0; i < n; ++i) {
        assert_true(isfinite(sig[i]) && sig[i] > 0.0);
    }
}

/* Every term state within Z_MAX sigma of the truth and its sigma within
 * [CRB_RATIO_MIN, CRB_RATIO_MAX] of the bound; the model states: at most
 * one outside Z_MAX (the aim). Returns the worst |z| of the terms. */
static double check_against_truth(const char *name, const hs_batch_result_t *r, const double *xt, const double *crb,
                                  int n)
{
    static const char *const term_name[4] = {"c_b", "c_D", "G1", "G2"};
    double xe[HS_CRB_MAX_N];
    estimate_state(r, (unsigned)r->est.terms, xe);
    int model_out = 0;
    double worst = 0.0;
    for (int i = 0; i < n; ++i) {
        const double sg = sqrt(r->cov[i * n + i]);
        const double z = (xe[i] - xt[i]) / sg;
        const double ratio = sg / crb[i];
        if (i >= 18) {
            /* which term: the enabled bits in order, 3 states each */
            int t = -1;
            for (int k = 0, seen = 0; k < 4; ++k) {
                if ((r->est.terms & (1u << k)) != 0u) {
                    if ((i - 18) / 3 == seen) {
                        t = k;
                    }
                    seen++;
                }
            }
            print_message("%s %s[%d]: est %.6g truth %.6g sigma %.3g (z %+.2f) CRB %.3g (sigma/CRB %.3f)\n", name,
                          term_name[t], (i - 18) % 3, xe[i], xt[i], sg, z, crb[i], ratio);
            if (!(fabs(z) <= Z_MAX)) {
                fail_msg("%s state %d: z = %.2f", name, i, z);
            }
            if (!(ratio >= CRB_RATIO_MIN && ratio <= CRB_RATIO_MAX)) {
                fail_msg("%s state %d: sigma / CRB = %.3f", name, i, ratio);
            }
            worst = fmax(worst, fabs(z));
        } else if (!(fabs(z) <= Z_MAX)) {
            print_message("%s model state %d: z = %+.2f\n", name, i, z);
            model_out++;
        }
    }
    assert_true(model_out <= 1);
    return worst;
}

static void test_temp_orbit(void **state)
{
    (void)state;
    hs_scenario_t sc;
    const size_t ns = run_preset("temp_orbit", &sc);
    const unsigned terms = MAGCAL_TERM_TEMP_BIAS | MAGCAL_TERM_TEMP_SCALE;
    magcal_config_t cfg;
    config_for(&sc, terms, &cfg);
    assert_int_equal(hs_batch_run(&cfg, NULL, ms, ns, &res), 0);
    assert_int_equal(res.n, 24);
    assert_int_equal(res.info.terms_dropped, 0);
    assert_true(res.info.temp_sd_C > 5.0);
    assert_int_equal(res.est.terms, terms);
    assert_int_equal(res.est.determined, terms);
    double xt[HS_CRB_MAX_N], crb[HS_CRB_MAX_N];
    assert_int_equal(truth_state(&sc, terms, xt), 24);
    bound_at_truth(&cfg, ns, xt, 24, crb);
    const double worst = check_against_truth("temp_orbit", &res, xt, crb, 24);
    print_message("temp_orbit: %zu samples, temperature sd %.2f C, worst term |z| %.2f, residual %.1f nT, %zu gated\n",
                  ns, (double)res.info.temp_sd_C, worst, res.rms_final_nT, res.n_gated);
}

static void test_temp_const(void **state)
{
    (void)state;
    hs_scenario_t sc;
    const size_t ns = run_preset("temp_const", &sc);
    const unsigned terms = MAGCAL_TERM_TEMP_BIAS | MAGCAL_TERM_TEMP_SCALE;
    magcal_config_t cfg;
    config_for(&sc, terms, &cfg);
    assert_int_equal(hs_batch_run(&cfg, NULL, ms, ns, &res), 0);
    print_message("temp_const: temperature sd %.3f C, dropped 0x%x idle 0x%x\n", (double)res.info.temp_sd_C,
                  res.info.terms_dropped, res.info.terms_idle);
    assert_int_equal(res.info.terms_dropped, terms);
    assert_int_equal(res.info.terms_idle, terms);
    assert_int_equal(res.est.determined, 0);
    /* at the prior with the prior sigma, uncorrelated */
    for (int i = 0; i < 3; ++i) {
        assert_true(res.est.temp_bias_nT_C[i] == cfg.aux.init_temp_bias_nT_C[i]);
        assert_true(res.est.temp_D_C[i] == cfg.aux.init_temp_D_C[i]);
        ASSERT_NEAR(res.est.temp_bias_sigma_nT_C[i], cfg.aux.init_temp_bias_sigma_nT_C,
                    1e-9 * cfg.aux.init_temp_bias_sigma_nT_C);
        ASSERT_NEAR(res.est.temp_D_sigma_C[i], cfg.aux.init_temp_D_sigma_C, 1e-9 * cfg.aux.init_temp_D_sigma_C);
    }
    for (int i = 18; i < 24; ++i) {
        for (int j = 0; j < 24; ++j) {
            if (j != i) {
                assert_true(res.cov[i * 24 + j] == 0.0);
            }
        }
    }
    /* b, D, K as without the terms (b then holds b0 + c_b (T - T0) at the
     * constant temperature) */
    magcal_config_t cfg0;
    config_for(&sc, 0u, &cfg0);
    assert_int_equal(hs_batch_run(&cfg0, NULL, ms, ns, &res0), 0);
    double x1[HS_CRB_MAX_N], x0[HS_CRB_MAX_N];
    estimate_state(&res, terms, x1);
    estimate_state(&res0, 0u, x0);
    double worst = 0.0;
    for (int i = 0; i < 18; ++i) {
        const double sg = sqrt(res0.cov[i * 18 + i]);
        worst = fmax(worst, fabs(x1[i] - x0[i]) / sg);
        ASSERT_NEAR(sqrt(res.cov[i * 24 + i]), sg, 1e-6 * sg);
    }
    print_message("temp_const: b, D, K with the dropped terms differ from the batch without terms by %.2e sigma\n",
                  worst);
    assert_true(worst < 1e-6);
}

static void test_aux_currents(void **state)
{
    (void)state;
    hs_scenario_t sc;
    const size_t ns = run_preset("aux_currents", &sc);
    const unsigned terms = MAGCAL_TERMS_ALL;
    magcal_config_t cfg;
    config_for(&sc, terms, &cfg);
    assert_int_equal(hs_batch_run(&cfg, NULL, ms, ns, &res), 0);
    assert_int_equal(res.n, 30);
    print_message("aux_currents: sd T %.2f C, a1 %.3f A, a2 %.3f A; dropped 0x%x, rho_terms %.3g\n",
                  (double)res.info.temp_sd_C, (double)res.info.aux_sd[0], (double)res.info.aux_sd[1],
                  res.info.terms_dropped, (double)res.info.rho_terms);
    assert_int_equal(res.info.terms_dropped, 0);
    double xt[HS_CRB_MAX_N], crb[HS_CRB_MAX_N];
    assert_int_equal(truth_state(&sc, terms, xt), 30);
    bound_at_truth(&cfg, ns, xt, 30, crb);
    const double worst = check_against_truth("aux_currents", &res, xt, crb, 30);
    print_message("aux_currents: worst term |z| %.2f, residual %.1f nT\n", worst, res.rms_final_nT);
}

/* Warm start with the terms on temp_orbit: the batch solution (24 states,
 * full covariance) loads into the filter, which then runs on; its final
 * coefficients stay within Z_MAX sigma of the truth. */
static magcal_batch_t warm;
static magcal_filter_t filt;

static void test_warm_start_terms(void **state)
{
    (void)state;
    hs_scenario_t sc;
    const size_t ns = run_preset("temp_orbit", &sc);
    const unsigned terms = MAGCAL_TERM_TEMP_BIAS | MAGCAL_TERM_TEMP_SCALE;
    magcal_config_t cfg;
    config_for(&sc, terms, &cfg);
    magcal_batch_options_t opt;
    assert_int_equal(magcal_batch_options_default(&opt), MAGCAL_OK);
    opt.n_collect = 6000u;
    assert_int_equal(magcal_init(&filt, &cfg), MAGCAL_OK);
    assert_int_equal(magcal_batch_init(&warm, &cfg, &opt), MAGCAL_OK);
    for (size_t k = 0; k < ns; ++k) {
        magcal_result_t r;
        (void)magcal_batch_step(&warm, &filt, &ms[k], &r);
    }
    magcal_batch_info_t info;
    assert_int_equal(magcal_batch_get_info(&warm, &info), MAGCAL_OK);
    assert_int_equal(info.phase, MAGCAL_BATCH_LOADED);
    assert_int_equal(info.terms_dropped, 0);
    magcal_estimate_t est;
    assert_int_equal(magcal_get_estimate(&filt, &est), MAGCAL_OK);
    assert_int_equal(est.terms, terms);
    assert_int_equal(est.determined, terms);
    for (int i = 0; i < 3; ++i) {
        const double zb = ((double)est.temp_bias_nT_C[i] - sc.bias_temp_nT_C[i]) / (double)est.temp_bias_sigma_nT_C[i];
        const double zd = ((double)est.temp_D_C[i] - sc.D_temp_C[i]) / (double)est.temp_D_sigma_C[i];
        print_message(
            "warm start, filter at the end: c_b[%d] %.3f +/- %.3f (z %+.2f), c_D[%d] %.3g +/- %.2g (z %+.2f)\n", i,
            (double)est.temp_bias_nT_C[i], (double)est.temp_bias_sigma_nT_C[i], zb, i, (double)est.temp_D_C[i],
            (double)est.temp_D_sigma_C[i], zd);
        assert_true(fabs(zb) <= Z_MAX && fabs(zd) <= Z_MAX);
    }
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_temp_orbit),
        cmocka_unit_test(test_temp_const),
        cmocka_unit_test(test_aux_currents),
        cmocka_unit_test(test_warm_start_terms),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
