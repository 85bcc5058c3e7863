/* SPDX-License-Identifier: Apache-2.0 */
/* Issue 14: the temperature and auxiliary-input terms of the float filter
 * on the generator's presets (fixed seeds), asserted against their truth:
 *  - temp_orbit with MAGCAL_TERM_TEMP_BIAS | MAGCAL_TERM_TEMP_SCALE recovers
 *    c_b and c_D within 3 sigma and leaves a residual within 1.05x the
 *    noise floor (without the terms: well above it);
 *  - temp_const (constant temperature) reports the terms not determined
 *    (sigma above half the prior), and b, D, K are as good as without the
 *    terms;
 *  - aux_currents with the temperature terms and AUX1 | AUX2 recovers G. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>

#include "magcal/magcal.h"
#include "scn_test_util.h"

#define US_PER_S 1e6
#define SIGMA_LIMIT 3.0       /* truth within this many sigmas */
#define FLOOR_RATIO 1.05      /* final residual RMS / noise floor */
#define NO_TERMS_RATIO 1.3    /* without the terms the orbit's swing stays in the residual */
#define UNDETERMINED_FRAC 0.5 /* MAGCAL_TERM_DETERMINED: sigma above half the prior */
#define AS_GOOD 1.1           /* temp_const with terms: b, D, K errors within this of those without */
#define AS_GOOD_ABS_NT 5.0    /* ... or within this (nT; D, K scaled) when both are tiny */

/* The log in memory and the truth. */
typedef struct {
    magcal_sample_t *s;
    double *floor_nT;
    long n, cap;
} run_log_t;

static int collect(const hs_sample_t *in, void *vctx)
{
    run_log_t *L = vctx;
    if (L->n == L->cap) {
        L->cap = L->cap ? 2 * L->cap : 4096;
        L->s = realloc(L->s, (size_t)L->cap * sizeof *L->s);
        L->floor_nT = realloc(L->floor_nT, (size_t)L->cap * sizeof *L->floor_nT);
        if (L->s == NULL || L->floor_nT == NULL) {
            return -1;
        }
    }
    magcal_sample_t *m = &L->s[L->n];
    memset(m, 0, sizeof *m);
    m->t_us = (int64_t)llround(in->t_s * US_PER_S);
    for (int i = 0; i < 3; ++i) {
        m->b_nT[i] = (magcal_real_t)in->b_nT[i];
        m->duty[i] = (magcal_real_t)in->duty[i];
    }
    m->href_nT = (magcal_real_t)in->href_nT;
    m->temp_C = (magcal_real_t)in->temp_log_C;
    m->aux[0] = (magcal_real_t)in->aux_log_A[0];
    m->aux[1] = (magcal_real_t)in->aux_log_A[1];
    L->floor_nT[L->n] = in->floor_nT;
    L->n++;
    return 0;
}

static void load_log(const char *preset, hs_scenario_t *sc, hs_truth_t *tr, run_log_t *L)
{
    char err[512];
    memset(L, 0, sizeof *L);
    assert_int_equal(scn_load_preset(preset, sc), 0);
    assert_int_equal(hs_scenario_run(sc, collect, L, tr, err, sizeof err), 0);
    assert_true(L->n > 1000);
}

static void free_log(run_log_t *L)
{
    free(L->s);
    free(L->floor_nT);
}

/* The filter's result on a log: the estimate and the RMS residual of the
 * final estimate over the used samples' inputs. */
typedef struct {
    magcal_estimate_t est;
    double resid_rms_nT;
    uint32_t used;
} run_out_t;

static magcal_filter_t g_filt;

static void run_filter(const run_log_t *L, const hs_scenario_t *sc, unsigned terms, run_out_t *out)
{
    magcal_config_t cfg;
    assert_int_equal(magcal_config_default(&cfg, MAGCAL_MODEL_18), MAGCAL_OK);
    for (int i = 0; i < 3; ++i) {
        cfg.sensor_noise_nT[i] = (magcal_real_t)sc->noise_nT[i];
    }
    cfg.aux.terms = (uint8_t)terms;
    cfg.aux.temp_ref_C = (magcal_real_t)sc->temp_ref_C;
    assert_int_equal(magcal_init(&g_filt, &cfg), MAGCAL_OK);
    for (long k = 0; k < L->n; ++k) {
        magcal_result_t r;
        const magcal_status_t st = magcal_step(&g_filt, &L->s[k], &r);
        assert_true(st == MAGCAL_OK || st < 0);
    }
    assert_int_equal(magcal_get_estimate(&g_filt, &out->est), MAGCAL_OK);
    magcal_counters_t c;
    assert_int_equal(magcal_get_counters(&g_filt, &c), MAGCAL_OK);
    out->used = c.used;
    double sum = 0.0;
    long cnt = 0;
    for (long k = 0; k < L->n; ++k) {
        const magcal_sample_t *s = &L->s[k];
        magcal_real_t y[3];
        if (!isfinite(s->b_nT[0]) || magcal_apply_aux(&g_filt, s->b_nT, s->duty, s->temp_C, s->aux, y) != MAGCAL_OK) {
            continue;
        }
        const double m = sqrt((double)y[0] * y[0] + (double)y[1] * y[1] + (double)y[2] * y[2]) - s->href_nT;
        sum += m * m;
        cnt++;
    }
    assert_true(cnt > 0);
    out->resid_rms_nT = sqrt(sum / (double)cnt);
}

/* |estimate - truth| / sigma */
static double z_of(double est, double sigma, double truth)
{
    return fabs(est - truth) / sigma;
}

static void test_temp_orbit(void **state)
{
    (void)state;
    if (MAGCAL_MAX_TERM_STATES_COMPILED < 6) {
        skip();
    }
    hs_scenario_t sc;
    hs_truth_t tr;
    run_log_t L;
    load_log("temp_orbit", &sc, &tr, &L);
    run_out_t with, without;
    run_filter(&L, &sc, MAGCAL_TERM_TEMP_BIAS | MAGCAL_TERM_TEMP_SCALE, &with);
    run_filter(&L, &sc, 0u, &without);
    const magcal_estimate_t *e = &with.est;
    print_message("temp_orbit (seed %llu): floor %.1f nT, residual %.1f nT with the terms (%.3fx), %.1f nT "
                  "without (%.2fx)\n",
                  (unsigned long long)sc.seed, tr.noise_floor_nT, with.resid_rms_nT,
                  with.resid_rms_nT / tr.noise_floor_nT, without.resid_rms_nT,
                  without.resid_rms_nT / tr.noise_floor_nT);
    double zmax = 0.0;
    for (int i = 0; i < 3; ++i) {
        const double zb = z_of(e->temp_bias_nT_C[i], e->temp_bias_sigma_nT_C[i], sc.bias_temp_nT_C[i]);
        const double zd = z_of(e->temp_D_C[i], e->temp_D_sigma_C[i], sc.D_temp_C[i]);
        print_message("  c_b[%d] %8.3f +/- %.3f nT/C (truth %g, %.2f sigma)   c_D[%d] %.3e +/- %.1e /C (truth %g, "
                      "%.2f sigma)\n",
                      i, (double)e->temp_bias_nT_C[i], (double)e->temp_bias_sigma_nT_C[i], sc.bias_temp_nT_C[i], zb, i,
                      (double)e->temp_D_C[i], (double)e->temp_D_sigma_C[i], sc.D_temp_C[i], zd);
        zmax = fmax(zmax, fmax(zb, zd));
    }
    assert_true(zmax < SIGMA_LIMIT);
    assert_int_equal(e->terms, MAGCAL_TERM_TEMP_BIAS | MAGCAL_TERM_TEMP_SCALE);
    assert_int_equal(e->determined, MAGCAL_TERM_TEMP_BIAS | MAGCAL_TERM_TEMP_SCALE);
    assert_true(with.resid_rms_nT < FLOOR_RATIO * tr.noise_floor_nT);
    assert_true(without.resid_rms_nT > NO_TERMS_RATIO * tr.noise_floor_nT);
    free_log(&L);
}

/* The largest error of b and D as applied at the constant temperature T
 * (b + c_b (T - T0), D + diag(c_D) (T - T0) against the truth at T; b nT,
 * D dimensionless) and of K (nT). */
static double base_error(const magcal_estimate_t *e, const hs_scenario_t *sc, const hs_truth_t *tr, double *eb,
                         double *ed, double *ek)
{
    *eb = 0.0;
    *ed = 0.0;
    *ek = 0.0;
    const double dT = tr->temp_mean_C - sc->temp_ref_C;
    for (int i = 0; i < 3; ++i) {
        *eb = fmax(*eb, fabs(e->bias_nT[i] + e->temp_bias_nT_C[i] * dT - tr->bias_final_nT[i]));
        for (int j = 0; j < 3; ++j) {
            *ek = fmax(*ek, fabs(e->K_nT[i][j] - sc->K_nT[i][j]));
        }
    }
    for (int i = 0; i < 6; ++i) {
        const double at_t = (i < 3) ? (e->temp_D_C[i] - sc->D_temp_C[i]) * dT : 0.0; /* D(T) on the diagonal */
        *ed = fmax(*ed, fabs(e->D[i] - sc->D[i] + at_t));
    }
    return *eb;
}

static void test_temp_const(void **state)
{
    (void)state;
    if (MAGCAL_MAX_TERM_STATES_COMPILED < 6) {
        skip();
    }
    hs_scenario_t sc;
    hs_truth_t tr;
    run_log_t L;
    load_log("temp_const", &sc, &tr, &L);
    run_out_t with, without;
    run_filter(&L, &sc, MAGCAL_TERM_TEMP_BIAS | MAGCAL_TERM_TEMP_SCALE, &with);
    run_filter(&L, &sc, 0u, &without);
    magcal_config_t cfg;
    assert_int_equal(magcal_config_default(&cfg, MAGCAL_MODEL_18), MAGCAL_OK);
    const magcal_estimate_t *e = &with.est;
    for (int i = 0; i < 3; ++i) {
        print_message("temp_const: c_b[%d] %.2f +/- %.2f nT/C (prior %.0f), c_D[%d] %.2e +/- %.2e (prior %.0e)\n", i,
                      (double)e->temp_bias_nT_C[i], (double)e->temp_bias_sigma_nT_C[i],
                      (double)cfg.aux.init_temp_bias_sigma_nT_C, i, (double)e->temp_D_C[i],
                      (double)e->temp_D_sigma_C[i], (double)cfg.aux.init_temp_D_sigma_C);
        assert_true(e->temp_bias_sigma_nT_C[i] > UNDETERMINED_FRAC * cfg.aux.init_temp_bias_sigma_nT_C);
        assert_true(e->temp_D_sigma_C[i] > UNDETERMINED_FRAC * cfg.aux.init_temp_D_sigma_C);
    }
    assert_int_equal(e->determined, 0);
    double wb, wd, wk, ob, od, ok;
    base_error(&with.est, &sc, &tr, &wb, &wd, &wk);
    base_error(&without.est, &sc, &tr, &ob, &od, &ok);
    print_message("temp_const: residual %.1f / %.1f nT (with / without terms, floor %.1f); max error b %.1f / %.1f "
                  "nT, D %.2e / %.2e, K %.1f / %.1f nT; converged %d / %d\n",
                  with.resid_rms_nT, without.resid_rms_nT, tr.noise_floor_nT, wb, ob, wd, od, wk, ok,
                  with.est.converged, without.est.converged);
    assert_true(wb <= AS_GOOD * ob || wb <= AS_GOOD_ABS_NT);
    assert_true(wd <= AS_GOOD * od || wd <= AS_GOOD_ABS_NT / cfg.field_norm_nT);
    assert_true(wk <= AS_GOOD * ok || wk <= AS_GOOD_ABS_NT);
    assert_true(with.resid_rms_nT <= AS_GOOD * without.resid_rms_nT);
    assert_int_equal(with.est.converged, without.est.converged);
    free_log(&L);
}

static void test_aux_currents(void **state)
{
    (void)state;
    if (MAGCAL_MAX_TERM_STATES_COMPILED < 12) {
        skip();
    }
    hs_scenario_t sc;
    hs_truth_t tr;
    run_log_t L;
    load_log("aux_currents", &sc, &tr, &L);
    run_out_t with;
    run_filter(&L, &sc, MAGCAL_TERMS_ALL, &with);
    const magcal_estimate_t *e = &with.est;
    print_message("aux_currents (seed %llu): floor %.1f nT, residual %.1f nT (%.3fx)\n", (unsigned long long)sc.seed,
                  tr.noise_floor_nT, with.resid_rms_nT, with.resid_rms_nT / tr.noise_floor_nT);
    double zmax = 0.0;
    for (int j = 0; j < 2; ++j) {
        for (int i = 0; i < 3; ++i) {
            const double z = z_of(e->aux_G_nT[j][i], e->aux_G_sigma_nT[j][i], sc.aux[j].G_nT_A[i]);
            print_message("  G%d[%d] %8.2f +/- %.2f nT/A (truth %g, %.2f sigma)\n", j + 1, i, (double)e->aux_G_nT[j][i],
                          (double)e->aux_G_sigma_nT[j][i], sc.aux[j].G_nT_A[i], z);
            zmax = fmax(zmax, z);
        }
    }
    for (int i = 0; i < 3; ++i) {
        zmax = fmax(zmax, z_of(e->temp_bias_nT_C[i], e->temp_bias_sigma_nT_C[i], sc.bias_temp_nT_C[i]));
    }
    assert_true(zmax < SIGMA_LIMIT);
    assert_true((e->determined & (MAGCAL_TERM_AUX1 | MAGCAL_TERM_AUX2)) == (MAGCAL_TERM_AUX1 | MAGCAL_TERM_AUX2));
    assert_true(with.resid_rms_nT < FLOOR_RATIO * tr.noise_floor_nT);
    free_log(&L);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_temp_orbit),
        cmocka_unit_test(test_temp_const),
        cmocka_unit_test(test_aux_currents),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
