/* SPDX-License-Identifier: Apache-2.0 */
/* Accuracy benchmark: Monte Carlo over the shipped scenario presets
 * (the .scn files of host_sim/scenarios, noise seeds varied), every estimator against
 * the Cramer-Rao bound of its model at the truth.
 *
 * Estimators: the UKF with 9, 12 and 18 states; the batch TWOSTEP solution
 * alone (18 states when the duties vary, else 9); the UKF warm-started by
 * the batch (18/9 states, batch over the first WARM_COLLECT samples); and the
 * 9-state UKF fed only the samples taken with the torquers (nearly) off,
 * as missions that blank the magnetometer do.
 *
 * Figures per estimator and scenario, over the seeds:
 *   err/CRB   RMS over seeds and observable parameters of (x_hat - x) / sigma_CRB
 *   worst     the largest per-parameter RMS of that ratio
 *   res/floor RMS of |B_cal| - |H| with the final estimate over the samples the
 *             estimator is meant for, over the RMS noise floor of the same samples
 *   ANEES     mean of (x_hat - x)^T P^-1 (x_hat - x) / n_observable
 *   t_conv    median time since which the filter's converged flag stayed set
 *   b_err_nT  RMS bias error in nT (over seeds and axes), to compare estimators
 *             whose bounds differ (e.g. the blanked filter sees fewer samples)
 *
 * Usage: bench_accuracy [--seeds N] [--duration S] [--csv FILE]
 *                       [--scenarios DIR] [--only NAME] [--set key=value]...
 *                       [--warm-collect N] [--bias-rw NT_SQRT_S] [--no-process-noise]
 * (--set changes a scenario key in every preset run, e.g. bias_step=none.)
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "hs_batch.h"
#include "hs_scenario.h"
#include "magcal/magcal.h"
#include "magcal/magcal_batch.h"

#ifndef BENCH_SCENARIO_DIR
#define BENCH_SCENARIO_DIR "host_sim/scenarios"
#endif

#define MAX_N 18
#define N_EST 6
#define MAX_SEEDS 200
#define WARM_COLLECT 3000u
#define BLANK_DUTY 0.02 /* |u_i| at or below this counts as "torquers off" */
#define SEED_BASE 1000u

enum { E_UKF9 = 0, E_UKF12, E_UKF18, E_BATCH, E_WARM, E_BLANK };
static const char *const est_names[N_EST] = {"ukf9", "ukf12", "ukf18", "batch", "batch+ukf", "ukf9-blanked"};
static const char *const state_names[MAX_N] = {"b_x", "b_y", "b_z", "D11", "D22", "D33", "D12", "D13", "D23",
                                              "K11", "K12", "K13", "K21", "K22", "K23", "K31", "K32", "K33"};
static const char *const state_names12[3] = {"K11", "K22", "K33"};
static const char *const presets[] = {"tumble", "bdot", "pwm_lag1", "slow", "faults"};
#define N_PRESETS (sizeof presets / sizeof presets[0])

typedef struct {
    magcal_sample_t m;  /* as the flight code gets it (duty commanded) */
    hs_crb_sample_t c;  /* for the bound (duty that acted) */
    double floor_nT;
    int valid;          /* not missing, outlier or saturated */
} bench_sample_t;

static bench_sample_t *samples;
static size_t n_samples, cap_samples;

static int collect(const hs_sample_t *s, void *ctx)
{
    (void)ctx;
    if (n_samples == cap_samples) {
        cap_samples = cap_samples ? 2 * cap_samples : 16384;
        samples = realloc(samples, cap_samples * sizeof(*samples));
        if (samples == NULL) {
            return 1;
        }
    }
    bench_sample_t *b = &samples[n_samples++];
    memset(b, 0, sizeof(*b));
    b->m.t_us = (int64_t)llround(s->t_s * 1e6);
    for (int i = 0; i < 3; ++i) {
        b->m.b_nT[i] = s->b_nT[i];
        b->m.duty[i] = s->duty[i];
        b->c.b_nT[i] = s->b_nT[i];
        b->c.u_eff[i] = s->u_eff[i];
    }
    b->m.href_nT = s->href_nT;
    b->c.href_nT = s->href_nT;
    b->floor_nT = s->floor_nT;
    b->valid = !s->missing && !s->outlier && !s->saturated;
    return 0;
}

/* Accumulated figures of one estimator on one scenario. */
typedef struct {
    int runs, failed;
    double sum_z2[MAX_N];
    int cnt_z[MAX_N];
    double sum_nees;
    int cnt_nees;
    double sum_res_ratio;
    int cnt_res;
    double t_conv[MAX_SEEDS];
    int n_conv;
    int not_conv;
    double samples_used;
    double sum_berr2; /* bias error^2 (nT^2), summed over axes and runs */
    int model;
} acc_t;

static int blanked(const bench_sample_t *b)
{
    return fabs(b->c.u_eff[0]) <= BLANK_DUTY && fabs(b->c.u_eff[1]) <= BLANK_DUTY &&
           fabs(b->c.u_eff[2]) <= BLANK_DUTY;
}

/* Bound over the observable states (J_ii > 0); sigma 0 where not observable. */
static int crb_sigmas(int model, const hs_crb_model_t *nm, const double *x, int only_blanked, double *sig,
                      int *obs)
{
    static hs_crb_sample_t *cs;
    static size_t cs_cap;
    if (cs_cap < n_samples) {
        free(cs);
        cs = malloc(n_samples * sizeof(*cs));
        cs_cap = n_samples;
    }
    size_t cnt = 0;
    for (size_t k = 0; k < n_samples; ++k) {
        if (!samples[k].valid || (only_blanked && !blanked(&samples[k]))) {
            continue;
        }
        cs[cnt++] = samples[k].c;
    }
    hs_crb_model_t m = *nm;
    m.model = model;
    double j[MAX_N * MAX_N];
    if (cnt == 0 || hs_crb_fisher(&m, x, cs, cnt, j, NULL) != 0) {
        return -1;
    }
    if (hs_crb_bound_observable(j, model, sig, obs) != 0) {
        return -1;
    }
    return 0;
}

static void estimate_to_x(const magcal_estimate_t *e, int model, double *x)
{
    double k[3][3], d[6], b[3];
    for (int i = 0; i < 3; ++i) {
        b[i] = e->bias_nT[i];
        for (int j = 0; j < 3; ++j) {
            k[i][j] = e->K_nT[i][j];
        }
    }
    for (int i = 0; i < 6; ++i) {
        d[i] = e->D[i];
    }
    hs_crb_pack_state(model, b, d, (const double(*)[3])k, x);
}

/* (e^T P_obs^-1 e) / n_obs over the observable states. */
static double nees(int model, const double *err, const double *cov, const int *obs)
{
    int idx[MAX_N], r = 0;
    for (int i = 0; i < model; ++i) {
        if (obs[i]) {
            idx[r++] = i;
        }
    }
    double p[MAX_N * MAX_N], pinv[MAX_N * MAX_N];
    for (int a = 0; a < r; ++a) {
        for (int b = 0; b < r; ++b) {
            p[a * r + b] = cov[idx[a] * model + idx[b]];
        }
    }
    if (hs_crb_bound(p, r, pinv, NULL) != 0) {
        return NAN;
    }
    double s = 0.0;
    for (int a = 0; a < r; ++a) {
        for (int b = 0; b < r; ++b) {
            s += err[idx[a]] * pinv[a * r + b] * err[idx[b]];
        }
    }
    return s / r;
}

/* Residual of the final estimate over the samples meant (valid; blanked
 * only for the blanked estimator), and the floor of the same samples. */
static double residual_ratio(const double *x, int model, int only_blanked)
{
    double ss = 0.0, sf = 0.0;
    size_t cnt = 0;
    hs_crb_model_t m = {model, {1, 1, 1}, 0, 0, 0u, 0.0};
    for (size_t k = 0; k < n_samples; ++k) {
        const bench_sample_t *b = &samples[k];
        if (!b->valid || (only_blanked && !blanked(b))) {
            continue;
        }
        double g[MAX_N], rv;
        (void)g;
        (void)rv;
        /* y = (I + D) B - b - K u with the model's K */
        const double *d = &x[3];
        double y[3];
        y[0] = b->c.b_nT[0] + d[0] * b->c.b_nT[0] + d[3] * b->c.b_nT[1] + d[4] * b->c.b_nT[2] - x[0];
        y[1] = b->c.b_nT[1] + d[3] * b->c.b_nT[0] + d[1] * b->c.b_nT[1] + d[5] * b->c.b_nT[2] - x[1];
        y[2] = b->c.b_nT[2] + d[4] * b->c.b_nT[0] + d[5] * b->c.b_nT[1] + d[2] * b->c.b_nT[2] - x[2];
        for (int i = 0; i < 3; ++i) {
            if (model == 12) {
                y[i] -= x[9 + i] * b->c.u_eff[i];
            } else if (model == 18) {
                y[i] -= x[9 + 3 * i] * b->c.u_eff[0] + x[10 + 3 * i] * b->c.u_eff[1] + x[11 + 3 * i] * b->c.u_eff[2];
            }
        }
        const double r = sqrt(y[0] * y[0] + y[1] * y[1] + y[2] * y[2]) - b->c.href_nT;
        ss += r * r;
        sf += b->floor_nT * b->floor_nT;
        cnt++;
    }
    (void)m;
    return cnt > 0 ? sqrt(ss / sf) : (double)NAN;
}

static void score(acc_t *a, int model, const double *xhat, const double *cov, const double *truth,
                  const hs_crb_model_t *nm, int only_blanked)
{
    double sig[MAX_N], err[MAX_N];
    int obs[MAX_N];
    a->model = model;
    if (crb_sigmas(model, nm, truth, only_blanked, sig, obs) != 0) {
        a->failed++;
        return;
    }
    for (int i = 0; i < 3; ++i) {
        a->sum_berr2 += (xhat[i] - truth[i]) * (xhat[i] - truth[i]);
    }
    for (int i = 0; i < model; ++i) {
        err[i] = xhat[i] - truth[i];
        if (obs[i]) {
            const double z = err[i] / sig[i];
            a->sum_z2[i] += z * z;
            a->cnt_z[i]++;
        }
    }
    const double ne = nees(model, err, cov, obs);
    if (isfinite(ne)) {
        a->sum_nees += ne;
        a->cnt_nees++;
    }
    const double rr = residual_ratio(xhat, model, only_blanked);
    if (isfinite(rr)) {
        a->sum_res_ratio += rr;
        a->cnt_res++;
    }
    a->runs++;
}

static int cmp_double(const void *p, const void *q)
{
    const double a = *(const double *)p, b = *(const double *)q;
    return (a > b) - (a < b);
}

static magcal_filter_t filt[N_EST];
static magcal_batch_t warm_batch;

static void configure(magcal_config_t *cfg, int model, const hs_scenario_t *sc, int no_q, double bias_rw)
{
    magcal_config_default(cfg, (magcal_model_t)model);
    for (int i = 0; i < 3; ++i) {
        /* sensor noise plus the quantisation (LSB^2 / 12) */
        cfg->sensor_noise_nT[i] = sqrt(sc->noise_nT[i] * sc->noise_nT[i] + sc->lsb_nT * sc->lsb_nT / 12.0);
    }
    cfg->ref_sigma_nT = 0.0; /* the synthetic reference is the generator's IGRF */
    cfg->duty_lag = (uint8_t)sc->lag;
    if (bias_rw >= 0.0) {
        cfg->bias_rw_nT_sqrt_s = bias_rw;
    }
    if (no_q) {
        cfg->bias_rw_nT_sqrt_s = 0.0;
        cfg->d_rw_sqrt_s = 0.0;
        cfg->k_rw_nT_sqrt_s = 0.0;
    }
}

int main(int argc, char **argv)
{
    int seeds = 30, no_q = 0;
    double duration = 0.0;
    const char *csv_path = "accuracy.csv";
    const char *dir = BENCH_SCENARIO_DIR;
    const char *only = NULL;
    const char *sets[16];
    int n_sets = 0;
    unsigned warm_collect = WARM_COLLECT;
    double bias_rw = -1.0;
    for (int i = 1; i < argc; ++i) {
        if (!strcmp(argv[i], "--seeds") && i + 1 < argc) {
            seeds = atoi(argv[++i]);
        } else if (!strcmp(argv[i], "--duration") && i + 1 < argc) {
            duration = atof(argv[++i]);
        } else if (!strcmp(argv[i], "--csv") && i + 1 < argc) {
            csv_path = argv[++i];
        } else if (!strcmp(argv[i], "--scenarios") && i + 1 < argc) {
            dir = argv[++i];
        } else if (!strcmp(argv[i], "--only") && i + 1 < argc) {
            only = argv[++i];
        } else if (!strcmp(argv[i], "--set") && i + 1 < argc && n_sets < 16) {
            sets[n_sets++] = argv[++i];
        } else if (!strcmp(argv[i], "--warm-collect") && i + 1 < argc) {
            warm_collect = (unsigned)atoi(argv[++i]);
        } else if (!strcmp(argv[i], "--bias-rw") && i + 1 < argc) {
            bias_rw = atof(argv[++i]);
        } else if (!strcmp(argv[i], "--no-process-noise")) {
            no_q = 1;
        } else {
            fprintf(stderr, "usage: %s [--seeds N] [--duration S] [--csv FILE] [--scenarios DIR] [--only NAME] "
                            "[--set key=value] [--warm-collect N] [--bias-rw NT_SQRT_S] [--no-process-noise]\n", argv[0]);
            return 2;
        }
    }
    if (seeds < 1 || seeds > MAX_SEEDS) {
        fprintf(stderr, "--seeds must be 1..%d\n", MAX_SEEDS);
        return 2;
    }
    FILE *csv = fopen(csv_path, "w");
    if (csv == NULL) {
        perror(csv_path);
        return 1;
    }
    fprintf(csv, "scenario,estimator,model,runs,failed,err_over_crb_rms,err_over_crb_worst_param,worst_param,"
                 "residual_over_floor,anees,t_conv_median_s,not_converged,samples_used,bias_err_rms_nT\n");
    printf("accuracy benchmark: %d seeds per preset (noise seeds %u..%u), duration %s, process noise %s, "
           "warm start after %u samples\n",
           seeds, SEED_BASE, SEED_BASE + (unsigned)seeds - 1u, duration > 0 ? "trimmed" : "as in the preset",
           no_q ? "off" : "filter defaults", warm_collect);
    for (int i = 0; i < n_sets; ++i) {
        printf("  --set %s\n", sets[i]);
    }
    if (bias_rw >= 0.0) {
        printf("  bias random walk %g nT/sqrt(s)\n", bias_rw);
    }
    printf("sizeof(magcal_filter_t) = %zu, sizeof(magcal_batch_t) = %zu (float64 build)\n\n", sizeof(magcal_filter_t),
           sizeof(magcal_batch_t));
    printf("%-9s %-13s %5s %4s %8s %11s %9s %7s %9s %8s %8s\n", "scenario", "estimator", "model", "runs", "err/CRB",
           "worst", "res/floor", "ANEES", "t_conv_s", "samples", "b_err_nT");
    const clock_t c0 = clock();
    for (size_t p = 0; p < N_PRESETS; ++p) {
        if (only != NULL && strcmp(only, presets[p]) != 0) {
            continue;
        }
        hs_scenario_t sc;
        char err[512], path[1024];
        hs_scenario_defaults(&sc);
        snprintf(path, sizeof path, "%s/%s.scn", dir, presets[p]);
        if (hs_scenario_load_file(path, &sc, err, sizeof err) != 0) {
            fprintf(stderr, "%s\n", err);
            return 1;
        }
        if (duration > 0.0) {
            sc.duration_s = duration;
        }
        for (int i = 0; i < n_sets; ++i) {
            if (hs_scenario_set_assign(&sc, sets[i], err, sizeof err) != 0) {
                fprintf(stderr, "--set %s: %s\n", sets[i], err);
                return 2;
            }
        }
        const int torquers = (sc.mode == HS_MODE_BDOT || sc.mode == HS_MODE_PWM);
        const int batch_model = torquers ? 18 : 9;
        static acc_t acc[N_EST];
        memset(acc, 0, sizeof acc);
        for (int s = 0; s < seeds; ++s) {
            sc.seed = SEED_BASE + (uint64_t)s;
            n_samples = 0;
            hs_truth_t truth;
            if (hs_scenario_run(&sc, collect, NULL, &truth, err, sizeof err) != 0) {
                fprintf(stderr, "%s: %s\n", presets[p], err);
                return 1;
            }
            hs_crb_model_t nm = {18, {0, 0, 0}, 0.0, 0.0, 0u, 0.0};
            for (int i = 0; i < 3; ++i) {
                nm.noise_nT[i] = sqrt(sc.noise_nT[i] * sc.noise_nT[i] + sc.lsb_nT * sc.lsb_nT / 12.0);
            }
            double xt[N_EST][MAX_N];
            const int models[N_EST] = {9, 12, 18, batch_model, batch_model, 9};
            for (int e = 0; e < N_EST; ++e) {
                hs_crb_pack_state(models[e], truth.bias_final_nT, sc.D, (const double(*)[3])sc.K_nT, xt[e]);
            }
            /* filters */
            magcal_config_t cfg[N_EST];
            for (int e = 0; e < N_EST; ++e) {
                configure(&cfg[e], models[e], &sc, no_q, bias_rw);
                if (e != E_BATCH) {
                    magcal_init(&filt[e], &cfg[e]);
                }
            }
            magcal_batch_options_t bo;
            magcal_batch_options_default(&bo);
            bo.n_collect = warm_collect;
            magcal_batch_init(&warm_batch, &cfg[E_WARM], &bo);
            double conv_since[N_EST];
            int used_blank = 0;
            for (int e = 0; e < N_EST; ++e) {
                conv_since[e] = NAN;
            }
            static magcal_sample_t *ms;
            static size_t ms_cap;
            if (ms_cap < n_samples) {
                free(ms);
                ms = malloc(n_samples * sizeof(*ms));
                ms_cap = n_samples;
            }
            for (size_t k = 0; k < n_samples; ++k) {
                const bench_sample_t *b = &samples[k];
                ms[k] = b->m;
                const double t = (double)b->m.t_us * 1e-6;
                for (int e = 0; e < N_EST; ++e) {
                    magcal_result_t r;
                    magcal_status_t st;
                    if (e == E_BATCH) {
                        continue;
                    }
                    if (e == E_WARM) {
                        st = magcal_batch_step(&warm_batch, &filt[e], &b->m, &r);
                    } else if (e == E_BLANK) {
                        if (!blanked(b)) {
                            continue;
                        }
                        st = magcal_step(&filt[e], &b->m, &r);
                        used_blank += (st == MAGCAL_OK);
                    } else {
                        st = magcal_step(&filt[e], &b->m, &r);
                    }
                    (void)st;
                    if (r.flags & MAGCAL_FLAG_CONVERGED) {
                        if (isnan(conv_since[e])) {
                            conv_since[e] = t;
                        }
                    } else {
                        conv_since[e] = NAN;
                    }
                }
            }
            for (int e = 0; e < N_EST; ++e) {
                acc_t *a = &acc[e];
                double xh[MAX_N], cov[MAX_N * MAX_N];
                const int n = models[e];
                if (e == E_BATCH) {
                    static hs_batch_result_t br;
                    if (hs_batch_run(&cfg[e], NULL, ms, n_samples, &br) != 0) {
                        a->failed++;
                        a->model = n;
                        continue;
                    }
                    estimate_to_x(&br.est, n, xh);
                    memcpy(cov, br.cov, sizeof(double) * (size_t)(n * n));
                    a->samples_used += (double)br.info.accepted;
                } else {
                    if (e == E_BLANK && used_blank == 0) {
                        a->failed++;
                        a->model = n;
                        continue;
                    }
                    magcal_estimate_t est;
                    magcal_counters_t cn;
                    magcal_get_estimate(&filt[e], &est);
                    magcal_get_counters(&filt[e], &cn);
                    magcal_get_covariance(&filt[e], cov, MAX_N * MAX_N);
                    estimate_to_x(&est, n, xh);
                    a->samples_used += (double)cn.used;
                    if (isnan(conv_since[e])) {
                        a->not_conv++;
                    } else if (a->n_conv < MAX_SEEDS) {
                        a->t_conv[a->n_conv++] = conv_since[e];
                    }
                }
                score(a, n, xh, cov, xt[e], &nm, e == E_BLANK);
            }
        }
        for (int e = 0; e < N_EST; ++e) {
            acc_t *a = &acc[e];
            double s2 = 0.0, worst = 0.0;
            int c = 0, worst_i = -1;
            for (int i = 0; i < MAX_N; ++i) {
                if (a->cnt_z[i] > 0) {
                    const double m = a->sum_z2[i] / a->cnt_z[i];
                    s2 += m;
                    c++;
                    if (sqrt(m) > worst) {
                        worst = sqrt(m);
                        worst_i = i;
                    }
                }
            }
            const double rms = c > 0 ? sqrt(s2 / c) : (double)NAN;
            const double res = a->cnt_res > 0 ? a->sum_res_ratio / a->cnt_res : (double)NAN;
            const double an = a->cnt_nees > 0 ? a->sum_nees / a->cnt_nees : (double)NAN;
            double tc = NAN;
            if (a->n_conv > 0 && a->not_conv <= a->n_conv) {
                qsort(a->t_conv, (size_t)a->n_conv, sizeof(double), cmp_double);
                tc = a->t_conv[a->n_conv / 2];
            }
            const double su = a->runs > 0 ? a->samples_used / a->runs : 0.0;
            char tcs[32];
            if (e == E_BATCH) {
                snprintf(tcs, sizeof tcs, "all data");
            } else if (isnan(tc)) {
                snprintf(tcs, sizeof tcs, "never");
            } else {
                snprintf(tcs, sizeof tcs, "%.0f", tc);
            }
            const char *wn = worst_i < 0 ? "-"
                             : (a->model == 12 && worst_i >= 9) ? state_names12[worst_i - 9]
                                                                : state_names[worst_i];
            const double berr = a->runs > 0 ? sqrt(a->sum_berr2 / (3.0 * a->runs)) : (double)NAN;
            printf("%-9s %-13s %5d %4d %8.2f %6.2f %-4s %9.3f %7.2f %9s %8.0f %8.1f", presets[p], est_names[e],
                   a->model, a->runs, rms, worst, wn, res, an, tcs, su, berr);
            if (a->failed) {
                printf("  (%d failed)", a->failed);
            }
            printf("\n");
            fprintf(csv, "%s,%s,%d,%d,%d,%.4f,%.4f,%s,%.4f,%.4f,%s,%d,%.0f,%.2f\n", presets[p], est_names[e], a->model,
                    a->runs, a->failed, rms, worst, wn, res, an, isnan(tc) ? "" : tcs, a->not_conv, su, berr);
        }
        printf("%-9s (%zu samples per run, %s)\n\n", presets[p], n_samples, torquers ? "torquers on" : "torquers off");
        fflush(stdout);
    }
    fclose(csv);
    printf("CSV: %s; CPU time %.1f s\n", csv_path, (double)(clock() - c0) / CLOCKS_PER_SEC);
    return 0;
}
