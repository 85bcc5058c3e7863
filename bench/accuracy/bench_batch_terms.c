/* SPDX-License-Identifier: Apache-2.0 */
/* The batch initialiser with the temperature and auxiliary terms over noise
 * seeds (a program, not a test): for each preset (temp_orbit: c_b, c_D;
 * aux_currents: every term; temp_const: c_b, c_D), seeds 1..N, model 18,
 * the logged inputs, the errors of the term states against the truth in
 * the batch's sigmas (z) and in their Cramer-Rao bound at the truth, the
 * batch sigma over the bound, how often a term was dropped, and the model
 * states beyond 3 sigma (against b0 and D0; with a constant temperature
 * the batch's b and D hold b0 + c_b (T - T0), D0 + diag(c_D) (T - T0)).
 * The bound takes the logged inputs as exact: with a constant temperature
 * it is finite (the telemetry noise looks like variation) although
 * nothing can be learnt; the batch drops the terms there.
 *
 * Usage: bench_batch_terms [--seeds N] [--scenarios DIR]
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "hs_batch.h"
#include "hs_scenario.h"

#ifndef BENCH_SCENARIO_DIR
#define BENCH_SCENARIO_DIR "host_sim/scenarios"
#endif

#define MAX_SAMPLES 30000
#define MODEL 18
#define Z_LIMIT 3.0
#define REF_SIGMA_NT 1e-3 /* the generator's reference is the truth */
#define N_KINDS 4

static magcal_sample_t ms[MAX_SAMPLES];
static hs_crb_sample_t cs[MAX_SAMPLES];
static hs_batch_result_t res;
static double fisher[HS_CRB_MAX_N * HS_CRB_MAX_N];
static size_t n_samples;

static int collect(const hs_sample_t *s, void *ctx)
{
    (void)ctx;
    if (n_samples >= MAX_SAMPLES) {
        return 1;
    }
    magcal_sample_t *m = &ms[n_samples];
    hs_crb_sample_t *k = &cs[n_samples];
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
    n_samples++;
    return 0;
}

/* The state vector (model 18, then the terms) of an estimate. */
static void estimate_state(const magcal_estimate_t *e, unsigned terms, double *x)
{
    double b[3], d[6], k[3][3], tb[3], td[3], tg[2][3];
    for (int i = 0; i < 3; ++i) {
        b[i] = (double)e->bias_nT[i];
        tb[i] = (double)e->temp_bias_nT_C[i];
        td[i] = (double)e->temp_D_C[i];
        tg[0][i] = (double)e->aux_G_nT[0][i];
        tg[1][i] = (double)e->aux_G_nT[1][i];
        for (int j = 0; j < 3; ++j) {
            k[i][j] = (double)e->K_nT[i][j];
        }
    }
    for (int i = 0; i < 6; ++i) {
        d[i] = (double)e->D[i];
    }
    hs_crb_pack_state(MODEL, b, d, (const double(*)[3])k, x);
    (void)hs_crb_pack_terms(terms, tb, td, (const double(*)[3])tg, &x[MODEL]);
}

typedef struct {
    double z2[N_KINDS], e2[N_KINDS];
    int count[N_KINDS];
    double z_max, ratio_min, ratio_max;
    int beyond, model_beyond, dropped, failed;
} tally_t;

static int run_seed(const char *dir, const char *name, unsigned terms, unsigned seed, tally_t *t)
{
    char path[1024], err[512];
    snprintf(path, sizeof path, "%s/%s.scn", dir, name);
    hs_scenario_t sc;
    hs_scenario_defaults(&sc);
    if (hs_scenario_load_file(path, &sc, err, sizeof err) != 0) {
        fprintf(stderr, "%s\n", err);
        return -1;
    }
    sc.seed = seed;
    n_samples = 0;
    hs_truth_t tr;
    if (hs_scenario_run(&sc, collect, NULL, &tr, err, sizeof err) != 0) {
        fprintf(stderr, "%s: %s\n", name, err);
        return -1;
    }
    magcal_config_t cfg;
    (void)magcal_config_default(&cfg, MAGCAL_MODEL_18);
    for (int i = 0; i < 3; ++i) {
        cfg.sensor_noise_nT[i] = (magcal_real_t)sc.noise_nT[i];
    }
    cfg.ref_sigma_nT = (magcal_real_t)REF_SIGMA_NT;
    cfg.duty_lag = (uint8_t)sc.lag;
    cfg.aux.terms = (uint8_t)terms;
    cfg.aux.temp_ref_C = (magcal_real_t)sc.temp_ref_C;
    if (hs_batch_run(&cfg, NULL, ms, n_samples, &res) != 0) {
        t->failed++;
        return 0;
    }
    t->dropped += res.info.terms_dropped != 0u;
    double xt[HS_CRB_MAX_N], xe[HS_CRB_MAX_N], crb[HS_CRB_MAX_N];
    hs_crb_pack_state(MODEL, sc.bias_nT, sc.D, (const double(*)[3])sc.K_nT, xt);
    const double g[2][3] = {{sc.aux[0].G_nT_A[0], sc.aux[0].G_nT_A[1], sc.aux[0].G_nT_A[2]},
                            {sc.aux[1].G_nT_A[0], sc.aux[1].G_nT_A[1], sc.aux[1].G_nT_A[2]}};
    const int n = MODEL + hs_crb_pack_terms(terms, sc.bias_temp_nT_C, sc.D_temp_C, g, &xt[MODEL]);
    estimate_state(&res.est, terms, xe);
    const hs_crb_model_t m = {MODEL, {sc.noise_nT[0], sc.noise_nT[1], sc.noise_nT[2]}, REF_SIGMA_NT, 0.0, terms,
                              sc.temp_ref_C};
    if (hs_crb_fisher(&m, xt, cs, n_samples, fisher, NULL) != 0 || hs_crb_bound(fisher, n, NULL, crb) != 0) {
        t->failed++;
        return 0;
    }
    int kinds[N_KINDS], nk = 0;
    for (int k = 0; k < N_KINDS; ++k) {
        if ((terms & (1u << (unsigned)k)) != 0u) {
            kinds[nk++] = k;
        }
    }
    for (int i = 0; i < n; ++i) {
        const double sg = sqrt(res.cov[i * n + i]);
        const double z = (xe[i] - xt[i]) / sg;
        if (i < MODEL) {
            t->model_beyond += fabs(z) > Z_LIMIT;
            continue;
        }
        const int k = kinds[(i - MODEL) / 3];
        t->z2[k] += z * z;
        t->e2[k] += ((xe[i] - xt[i]) / crb[i]) * ((xe[i] - xt[i]) / crb[i]);
        t->count[k]++;
        t->z_max = fmax(t->z_max, fabs(z));
        t->beyond += fabs(z) > Z_LIMIT;
        t->ratio_min = fmin(t->ratio_min, sg / crb[i]);
        t->ratio_max = fmax(t->ratio_max, sg / crb[i]);
    }
    return 0;
}

int main(int argc, char **argv)
{
    unsigned seeds = 20u;
    const char *dir = BENCH_SCENARIO_DIR;
    for (int a = 1; a < argc; ++a) {
        if (strcmp(argv[a], "--seeds") == 0 && a + 1 < argc) {
            seeds = (unsigned)strtoul(argv[++a], NULL, 10);
        } else if (strcmp(argv[a], "--scenarios") == 0 && a + 1 < argc) {
            dir = argv[++a];
        } else {
            fprintf(stderr, "usage: bench_batch_terms [--seeds N] [--scenarios DIR]\n");
            return 2;
        }
    }
    const struct {
        const char *name;
        unsigned terms;
    } cases[] = {
        {"temp_orbit", MAGCAL_TERM_TEMP_BIAS | MAGCAL_TERM_TEMP_SCALE},
        {"aux_currents", MAGCAL_TERMS_ALL},
        {"temp_const", MAGCAL_TERM_TEMP_BIAS | MAGCAL_TERM_TEMP_SCALE},
    };
    static const char *const kind_name[N_KINDS] = {"c_b", "c_D", "G1", "G2"};
    printf("batch with terms, model 18, seeds 1..%u (logged inputs; z = error / batch sigma)\n", seeds);
    for (size_t c = 0; c < sizeof cases / sizeof cases[0]; ++c) {
        tally_t t;
        memset(&t, 0, sizeof t);
        t.ratio_min = INFINITY;
        for (unsigned s = 1; s <= seeds; ++s) {
            if (run_seed(dir, cases[c].name, cases[c].terms, s, &t) != 0) {
                return 1;
            }
        }
        printf("%s (terms 0x%x): solves failed %d, terms dropped in %d of %u runs; term states beyond %.0f sigma %d, "
               "max |z| %.2f; batch sigma / CRB %.3f..%.3f; model states beyond %.0f sigma %d of %u\n",
               cases[c].name, cases[c].terms, t.failed, t.dropped, seeds, Z_LIMIT, t.beyond, t.z_max, t.ratio_min,
               t.ratio_max, Z_LIMIT, t.model_beyond, MODEL * seeds);
        for (int k = 0; k < N_KINDS; ++k) {
            if (t.count[k] > 0) {
                printf("  %s: RMS z %.2f, RMS error / CRB %.2f over %d values\n", kind_name[k],
                       sqrt(t.z2[k] / t.count[k]), sqrt(t.e2[k] / t.count[k]), t.count[k]);
            }
        }
    }
    return 0;
}
