/* SPDX-License-Identifier: Apache-2.0 */
/* hs_replay_run: run the filter over a log, collect residuals and the
 * determination of each parameter. */
#define _POSIX_C_SOURCE 200809L

#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#include "hs_json.h"
#include "hs_replay.h"
#include "magcal/magcal_batch.h"
#ifdef HS_REPLAY_HAVE_BATCH
#include "hs_batch.h"
#endif

#define HS_PROGRESS_MIN_ROWS 20000
#define HS_PROGRESS_STEPS 100
#define HS_RAD_TO_DEG 57.29577951308232
#define HS_N_BIAS 3
#define HS_N_D 6

static const char *const state_names[MAGCAL_MODEL_18] = {
    "b_x", "b_y", "b_z", "D11", "D22", "D33", "D12", "D13", "D23",
    "K11", "K12", "K13", "K21", "K22", "K23", "K31", "K32", "K33"};
static const char *const state_names12[3] = {"K11", "K22", "K33"};

const char *hs_replay_state_name(int model, int i)
{
    if (i < 0 || i >= model) {
        return "?";
    }
    if (model == MAGCAL_MODEL_12 && i >= HS_N_BIAS + HS_N_D) {
        return state_names12[i - HS_N_BIAS - HS_N_D];
    }
    return state_names[i];
}

void hs_replay_result_free(hs_replay_result_t *res)
{
    free(res->pts);
    res->pts = NULL;
    res->n_pts = 0;
}

/* Whether a status means the sample was not a usable measurement at all
 * (as opposed to a measurement the filter judged inconsistent). */
static int status_is_input_invalid(magcal_status_t st)
{
    switch (st) {
    case MAGCAL_REJ_B_NONFINITE:
    case MAGCAL_REJ_B_RANGE:
    case MAGCAL_REJ_DUTY_NONFINITE:
    case MAGCAL_REJ_DUTY_RANGE:
    case MAGCAL_REJ_HREF_NONFINITE:
    case MAGCAL_REJ_HREF_RANGE:
    case MAGCAL_REJ_HREF_SIGMA:
    case MAGCAL_REJ_NO_DUTY_HISTORY:
    case MAGCAL_REJ_TIME_NOT_INCREASING:
        return 1;
    default:
        return 0;
    }
}

static double norm3(const double v[3])
{
    return sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
}

/* |apply(filter, b, u)| - href, or NAN when apply refuses. */
static double cal_residual(const magcal_filter_t *f, const double b[3], const double *u,
                           double href)
{
    magcal_real_t br[3], ur[3], out[3];
    for (int i = 0; i < 3; ++i) {
        br[i] = (magcal_real_t)b[i];
        ur[i] = (u != NULL) ? (magcal_real_t)u[i] : (magcal_real_t)0;
    }
    if (magcal_apply(f, br, u ? ur : NULL, out) != MAGCAL_OK) {
        return NAN;
    }
    double o[3] = {(double)out[0], (double)out[1], (double)out[2]};
    return norm3(o) - href;
}

static int duties_vary(const hs_log_t *log)
{
    if (!log->have_duty || log->n < 2) {
        return 0;
    }
    const double *u0 = NULL;
    for (size_t k = 0; k < log->n; ++k) {
        const double *u = log->rows[k].duty;
        if (isnan(u[0]) || isnan(u[1]) || isnan(u[2])) {
            continue;
        }
        if (u0 == NULL) {
            u0 = u;
        } else if (u[0] != u0[0] || u[1] != u0[1] || u[2] != u0[2]) {
            return 1;
        }
    }
    return 0;
}

void hs_replay_write_estimates_header(FILE *f)
{
    fprintf(f, "t_s,line,status,used");
    for (int i = 0; i < MAGCAL_MODEL_18; ++i) {
        fprintf(f, ",%s", state_names[i]);
    }
    for (int i = 0; i < MAGCAL_MODEL_18; ++i) {
        fprintf(f, ",sigma_%s", state_names[i]);
    }
    fprintf(f, ",norm_innovation,nis,innovation_nT,bcal_norm_nT,href_nT\n");
}

static void write_estimate_row(FILE *f, const hs_log_row_t *row, magcal_status_t st,
                               const magcal_estimate_t *e, const magcal_result_t *r,
                               double norm_innov)
{
    fprintf(f, "%.6f,%ld,%s,%d", row->t_s, row->line, magcal_status_str(st), st == MAGCAL_OK);
    for (int i = 0; i < 3; ++i) {
        fprintf(f, ",%.6g", (double)e->bias_nT[i]);
    }
    for (int i = 0; i < 6; ++i) {
        fprintf(f, ",%.6g", (double)e->D[i]);
    }
    for (int i = 0; i < 9; ++i) {
        fprintf(f, ",%.6g", (double)e->K_nT[i / 3][i % 3]);
    }
    for (int i = 0; i < 3; ++i) {
        fprintf(f, ",%.6g", (double)e->bias_sigma_nT[i]);
    }
    for (int i = 0; i < 6; ++i) {
        fprintf(f, ",%.6g", (double)e->D_sigma[i]);
    }
    for (int i = 0; i < 9; ++i) {
        fprintf(f, ",%.6g", (double)e->K_sigma_nT[i / 3][i % 3]);
    }
    if (isnan(norm_innov)) {
        fprintf(f, ",,,");
    } else {
        fprintf(f, ",%.6g,%.6g,%.6g", norm_innov, (double)r->nis, (double)r->innovation_nT);
    }
    if (r->flags & MAGCAL_FLAG_CAL_VALID) {
        double b[3] = {(double)r->b_cal_nT[0], (double)r->b_cal_nT[1], (double)r->b_cal_nT[2]};
        fprintf(f, ",%.3f", norm3(b));
    } else {
        fprintf(f, ",");
    }
    fprintf(f, ",%.3f\n", row->href_nT);
}

/* Sigma of a linear combination g^T x of the first m states. */
static double combo_sigma(const double *cov, int n, const double *g, int m)
{
    double v = 0.0;
    for (int i = 0; i < m; ++i) {
        for (int j = 0; j < m; ++j) {
            v += g[i] * cov[i * n + j] * g[j];
        }
    }
    return v > 0.0 ? sqrt(v) : 0.0;
}

double hs_replay_state_value(const magcal_estimate_t *e, int model, int i, double *sigma)
{
    if (i < HS_N_BIAS) {
        *sigma = (double)e->bias_sigma_nT[i];
        return (double)e->bias_nT[i];
    }
    if (i < HS_N_BIAS + HS_N_D) {
        *sigma = (double)e->D_sigma[i - HS_N_BIAS];
        return (double)e->D[i - HS_N_BIAS];
    }
    int k = i - HS_N_BIAS - HS_N_D;
    int r = (model == MAGCAL_MODEL_12) ? k : k / 3;
    int c = (model == MAGCAL_MODEL_12) ? k : k % 3;
    *sigma = (double)e->K_sigma_nT[r][c];
    return (double)e->K_nT[r][c];
}

/* Initial value and prior sigma of state i. */
static double state_prior(const magcal_config_t *cfg, int model, int i, double *sigma)
{
    if (i < HS_N_BIAS) {
        *sigma = (double)cfg->init_bias_sigma_nT;
        return (double)cfg->init_bias_nT[i];
    }
    if (i < HS_N_BIAS + HS_N_D) {
        *sigma = (double)cfg->init_d_sigma;
        return (double)cfg->init_D[i - HS_N_BIAS];
    }
    int k = i - HS_N_BIAS - HS_N_D;
    int r = (model == MAGCAL_MODEL_12) ? k : k / 3;
    int c = (model == MAGCAL_MODEL_12) ? k : k % 3;
    *sigma = (double)cfg->init_k_sigma_nT;
    return (double)cfg->init_K_nT[r][c];
}

/* The warm start (--warm-start N): samples go through magcal_batch_step,
 * which collects N of them, solves the batch problem and loads its estimate
 * and covariance into the filter; with N = 0 they go to magcal_step. */
typedef struct {
    magcal_batch_t batch;
    int on;
} warm_t;

static int warm_init(warm_t *w, const magcal_config_t *cfg, long n_collect)
{
    w->on = 0;
    if (n_collect <= 0) {
        return 0;
    }
    magcal_batch_options_t bo;
    magcal_batch_options_default(&bo);
    bo.n_collect = (uint32_t)n_collect;
    if (magcal_batch_init(&w->batch, cfg, &bo) != MAGCAL_OK) {
        return -1;
    }
    w->on = 1;
    return 0;
}

static magcal_status_t warm_step(warm_t *w, magcal_filter_t *f, const magcal_sample_t *s, magcal_result_t *r)
{
    return w->on ? magcal_batch_step(&w->batch, f, s, r) : magcal_step(f, s, r);
}

/* The filter over the log in reverse order (time mirrored; the duty that
 * acted on each reading is given directly, so the lag is 0). */
static void run_backward(const hs_replay_opts_t *o, const hs_log_t *log, hs_replay_result_t *res)
{
    static magcal_filter_t bf; /* kept off the stack */
    static warm_t bw;
    magcal_config_t cfg = res->cfg;
    cfg.duty_lag = 0;
    memset(&res->bwd_est, 0, sizeof res->bwd_est);
    if (magcal_init(&bf, &cfg) != MAGCAL_OK || log->n == 0 || warm_init(&bw, &cfg, o->warm_start) != 0) {
        return;
    }
    int64_t t_end = log->rows[log->n - 1].t_us;
    for (size_t j = log->n; j-- > 0;) {
        const hs_log_row_t *row = &log->rows[j];
        magcal_sample_t s;
        memset(&s, 0, sizeof s);
        s.t_us = t_end - row->t_us;
        for (int i = 0; i < 3; ++i) {
            s.b_nT[i] = (magcal_real_t)row->b_nT[i];
            if (o->lag == 1) {
                s.duty[i] = (j > 0) ? (magcal_real_t)log->rows[j - 1].duty[i] : (magcal_real_t)NAN;
            } else {
                s.duty[i] = (magcal_real_t)row->duty[i];
            }
        }
        s.href_nT = (magcal_real_t)row->href_nT;
        s.href_sigma_nT = (magcal_real_t)row->href_sigma_nT;
        (void)warm_step(&bw, &bf, &s, NULL);
    }
    magcal_get_estimate(&bf, &res->bwd_est);
    magcal_get_counters(&bf, &res->bwd_counters);
    magcal_real_t cov[MAGCAL_MAX_STATES * MAGCAL_MAX_STATES];
    if (magcal_get_covariance(&bf, cov, (uint32_t)(MAGCAL_MAX_STATES * MAGCAL_MAX_STATES)) ==
        MAGCAL_OK) {
        for (int i = 0; i < res->model * res->model; ++i) {
            res->bwd_cov[i] = (double)cov[i];
        }
    }
}

/* Bias and scale along the unit direction u, with sigmas from cov:
 *   bias_u = u . b,   scale_u = u^T D u = sum_i D_ii u_i^2 + 2 sum_{i<j} D_ij u_i u_j,
 *   sigma^2 = g^T P g with g the gradient of each in the state. */
static void along_field(const magcal_estimate_t *e, const double *cov, int model, const double u[3],
                        double *bias, double *bias_sigma, double *scale, double *scale_sigma)
{
    double gb[MAGCAL_MAX_STATES] = {0};
    double gd[MAGCAL_MAX_STATES] = {0};
    gb[0] = u[0];
    gb[1] = u[1];
    gb[2] = u[2];
    gd[3] = u[0] * u[0];
    gd[4] = u[1] * u[1];
    gd[5] = u[2] * u[2];
    gd[6] = 2 * u[0] * u[1];
    gd[7] = 2 * u[0] * u[2];
    gd[8] = 2 * u[1] * u[2];
    *bias = 0;
    *scale = 0;
    for (int i = 0; i < 3; ++i) {
        *bias += gb[i] * (double)e->bias_nT[i];
    }
    for (int i = 0; i < HS_N_D; ++i) {
        *scale += gd[HS_N_BIAS + i] * (double)e->D[i];
    }
    *bias_sigma = combo_sigma(cov, model, gb, HS_N_BIAS);
    *scale_sigma = combo_sigma(cov, model, gd, HS_N_BIAS + HS_N_D);
}

/* Two estimates agree within HS_DET_FWD_BWD_Z combined sigmas. */
static int agree(double a, double sa, double b, double sb)
{
    return fabs(a - b) <= HS_DET_FWD_BWD_Z * sqrt(sa * sa + sb * sb);
}

static double rms(double sum_sq, size_t n)
{
    return n > 0 ? sqrt(sum_sq / (double)n) : (double)NAN;
}

int hs_replay_run(const hs_replay_opts_t *o, const hs_log_t *log, FILE *est_csv,
                  hs_replay_result_t *res, FILE *err)
{
    struct timespec t_start, t_end;
    clock_gettime(CLOCK_MONOTONIC, &t_start);
    memset(res, 0, sizeof(*res));
    res->converged_at_s = NAN;
    res->first_converged_s = NAN;

    int model = o->model;
    if (model == 0) {
        res->model_auto = 1;
        model = duties_vary(log) ? MAGCAL_MODEL_18 : MAGCAL_MODEL_9;
    }
    res->model = model;
    res->lag = o->lag;
    magcal_status_t st = hs_replay_config(o, model, &res->cfg);
    static magcal_filter_t filt; /* about 3 kB; kept off the stack */
    if (st == MAGCAL_OK) {
        st = magcal_init(&filt, &res->cfg);
    }
    static warm_t warm;
    if (st == MAGCAL_OK && warm_init(&warm, &res->cfg, o->warm_start) != 0) {
        st = MAGCAL_ERR_ARG;
    }
    if (st != MAGCAL_OK) {
        fprintf(err, "replay: the filter refused the configuration: %s\n", magcal_status_str(st));
        return HS_EXIT_FILTER;
    }
    res->warm_start = warm.on ? o->warm_start : 0;
    res->warm_loaded_at_s = NAN;
    res->warm_status = (int)MAGCAL_BATCH_ERR_NOT_SOLVED;
    res->pts = calloc(log->n > 0 ? log->n : 1, sizeof(*res->pts));
    if (res->pts == NULL) {
        fprintf(err, "replay: out of memory\n");
        return HS_EXIT_FILTER;
    }
    int uses_duty = (model != MAGCAL_MODEL_9);
    int progress = o->progress;
    if (progress < 0) {
        progress = !o->quiet && isatty(fileno(stderr)) && log->n > HS_PROGRESS_MIN_ROWS;
    }
    size_t progress_every = log->n / HS_PROGRESS_STEPS + 1;

    double ss_raw = 0, ss_online = 0;
    size_t n_online = 0;
    double sum_dir[3] = {0, 0, 0};
    size_t n_dir = 0;
    int was_converged = 0;
    for (size_t k = 0; k < log->n; ++k) {
        const hs_log_row_t *row = &log->rows[k];
        const double *u_eff = NULL;
        if (uses_duty) {
            u_eff = (o->lag == 1) ? (k > 0 ? log->rows[k - 1].duty : NULL) : row->duty;
        }
        hs_replay_point_t *p = &res->pts[res->n_pts++];
        p->t_s = row->t_s;
        p->href_nT = row->href_nT;
        p->raw_nT = norm3(row->b_nT) - row->href_nT;
        p->norm_innov = NAN;
        p->bcal_norm_nT = NAN;
        p->final_nT = NAN;
        /* online residual: the calibration available before this sample */
        p->online_nT = (uses_duty && u_eff == NULL) ? (double)NAN
                                                    : cal_residual(&filt, row->b_nT, u_eff,
                                                                   row->href_nT);

        magcal_sample_t s;
        memset(&s, 0, sizeof s);
        s.t_us = row->t_us;
        for (int i = 0; i < 3; ++i) {
            s.b_nT[i] = (magcal_real_t)row->b_nT[i];
            s.duty[i] = (magcal_real_t)row->duty[i];
        }
        s.href_nT = (magcal_real_t)row->href_nT;
        s.href_sigma_nT = (magcal_real_t)row->href_sigma_nT;
        magcal_result_t r;
        memset(&r, 0, sizeof r);
        st = warm_step(&warm, &filt, &s, &r);
        if (warm.on && !res->warm_loaded) {
            magcal_batch_info_t bi;
            if (magcal_batch_get_info(&warm.batch, &bi) == MAGCAL_OK) {
                res->warm_status = (int)bi.solve_status;
                if (bi.phase == MAGCAL_BATCH_LOADED) {
                    res->warm_loaded = 1;
                    res->warm_loaded_at_s = row->t_s;
                }
            }
        }
        p->status = (int)st;
        p->measured = !status_is_input_invalid(st) && isfinite(p->raw_nT) &&
                      (!uses_duty || u_eff != NULL);
        p->valid = p->measured && st != MAGCAL_REJ_OUTLIER;
        if (r.nis > 0 && isfinite((double)r.nis)) {
            double sn = sqrt((double)r.nis);
            p->norm_innov = (r.innovation_nT < 0) ? -sn : sn;
        }
        if (r.flags & MAGCAL_FLAG_CAL_VALID) {
            double b[3] = {(double)r.b_cal_nT[0], (double)r.b_cal_nT[1], (double)r.b_cal_nT[2]};
            p->bcal_norm_nT = norm3(b);
        }
        if (p->valid) {
            res->n_valid++;
            ss_raw += p->raw_nT * p->raw_nT;
            if (isfinite(p->online_nT)) {
                ss_online += p->online_nT * p->online_nT;
                n_online++;
            }
        }
        if (st == MAGCAL_OK) {
            double nb = norm3(row->b_nT);
            for (int i = 0; i < 3; ++i) {
                sum_dir[i] += row->b_nT[i] / nb;
            }
            n_dir++;
        }
        magcal_estimate_t e;
        magcal_get_estimate(&filt, &e);
        if (e.converged && !was_converged) {
            res->converged_at_s = row->t_s;
            if (isnan(res->first_converged_s)) {
                res->first_converged_s = row->t_s;
            }
        }
        was_converged = e.converged;
        if (est_csv != NULL) {
            write_estimate_row(est_csv, row, st, &e, &r, p->norm_innov);
        }
        if (progress && (k % progress_every == 0 || k + 1 == log->n)) {
            fprintf(stderr, "\rreplay: %3d%% (%zu of %zu samples)",
                    (int)(100.0 * (double)(k + 1) / (double)log->n), k + 1, log->n);
            if (k + 1 == log->n) {
                fputc('\n', stderr);
            }
        }
    }
#ifdef HS_REPLAY_HAVE_BATCH
    /* --batch: the batch solution of the whole log replaces the filter's
     * final estimate and covariance; everything after uses it. */
    if (o->batch) {
        static hs_batch_result_t br; /* ~3 kB, off the stack */
        res->batch = 1;
        const int ok = hs_batch_run_log(&res->cfg, NULL, log, &br) == 0;
        res->batch_status = (int)br.status;
        res->batch_accepted = br.info.accepted;
        res->batch_gated = br.n_gated;
        res->batch_rho[0] = (double)br.info.rho_bias;
        res->batch_rho[1] = (double)br.info.rho_d;
        res->batch_rho[2] = (double)br.info.rho_k;
        if (!ok) {
            fprintf(err, "replay: --batch: %s (determination b %.2g, D %.2g, K %.2g)\n",
                    magcal_batch_status_str(br.status), res->batch_rho[0], res->batch_rho[1],
                    res->batch_rho[2]);
            return HS_EXIT_FILTER;
        }
        magcal_calibration_t cal;
        memcpy(cal.bias_nT, br.est.bias_nT, sizeof cal.bias_nT);
        memcpy(cal.D, br.est.D, sizeof cal.D);
        memcpy(cal.K_nT, br.est.K_nT, sizeof cal.K_nT);
        magcal_real_t bc[MAGCAL_MAX_STATES * MAGCAL_MAX_STATES];
        for (int i = 0; i < model * model; ++i) {
            bc[i] = (magcal_real_t)br.cov[i];
        }
        const magcal_status_t ls = magcal_load_covariance(&filt, &cal, bc, (uint32_t)(model * model));
        if (ls != MAGCAL_OK) {
            fprintf(err, "replay: --batch: the filter refused the batch solution: %s\n",
                    magcal_status_str(ls));
            return HS_EXIT_FILTER;
        }
    }
#endif
    res->samples = log->n;
    magcal_get_counters(&filt, &res->counters);
    magcal_get_estimate(&filt, &res->est);
    magcal_real_t cov[MAGCAL_MAX_STATES * MAGCAL_MAX_STATES];
    magcal_get_covariance(&filt, cov, (uint32_t)(MAGCAL_MAX_STATES * MAGCAL_MAX_STATES));
    for (int i = 0; i < model * model; ++i) {
        res->cov[i] = (double)cov[i];
    }
    res->converged = res->est.converged;
    if (!res->converged) {
        res->converged_at_s = NAN;
    }

    /* residuals with the final estimate */
    double ss_final = 0, ss_final_used = 0, ss_raw_used = 0, ss_final_all = 0;
    size_t n_final = 0, n_used = 0, n_final_all = 0;
    double sigma_floor = sqrt((double)(res->cfg.sensor_noise_nT[0] * res->cfg.sensor_noise_nT[0] +
                                       res->cfg.ref_sigma_nT * res->cfg.ref_sigma_nT));
    double gate_sigma = sqrt((double)res->cfg.gate_nis);
    for (size_t k = 0; k < res->n_pts; ++k) {
        hs_replay_point_t *p = &res->pts[k];
        if (!p->measured) {
            continue;
        }
        const hs_log_row_t *row = &log->rows[k];
        const double *u_eff = NULL;
        if (uses_duty) {
            u_eff = (o->lag == 1) ? log->rows[k - 1].duty : row->duty;
        }
        p->final_nT = cal_residual(&filt, row->b_nT, u_eff, row->href_nT);
        if (!isfinite(p->final_nT)) {
            continue;
        }
        ss_final_all += p->final_nT * p->final_nT;
        n_final_all++;
        if (p->valid) {
            ss_final += p->final_nT * p->final_nT;
            n_final++;
        }
        double s_k = row->href_sigma_nT > 0
                         ? sqrt((double)(res->cfg.sensor_noise_nT[0] * res->cfg.sensor_noise_nT[0]) +
                                row->href_sigma_nT * row->href_sigma_nT)
                         : sigma_floor;
        if (fabs(p->final_nT) > gate_sigma * s_k) {
            p->flagged = 1;
            res->n_flagged_final++;
        }
        if (p->status == MAGCAL_OK) {
            ss_final_used += p->final_nT * p->final_nT;
            ss_raw_used += p->raw_nT * p->raw_nT;
            n_used++;
        }
    }
    res->rms_raw = rms(ss_raw, res->n_valid);
    res->rms_online = rms(ss_online, n_online);
    res->rms_final = rms(ss_final, n_final);
    res->rms_final_used = rms(ss_final_used, n_used);
    res->rms_final_all = rms(ss_final_all, n_final_all);
    res->n_measured = n_final_all;
    res->rms_raw_used = rms(ss_raw_used, n_used);

    /* The field direction in the sensor frame: how much it moved decides
     * what the magnitude can tell; along it, bias and scale are the
     * best-determined combinations. */
    double nd = norm3(sum_dir);
    if (n_dir > 0 && nd > 0) {
        for (int i = 0; i < 3; ++i) {
            res->mean_dir[i] = sum_dir[i] / nd;
        }
        double ss_ang = 0;
        for (size_t k = 0; k < res->n_pts; ++k) {
            if (res->pts[k].status != MAGCAL_OK) {
                continue;
            }
            const double *b = log->rows[k].b_nT;
            double c = (b[0] * res->mean_dir[0] + b[1] * res->mean_dir[1] + b[2] * res->mean_dir[2]) /
                       norm3(b);
            c = c > 1.0 ? 1.0 : (c < -1.0 ? -1.0 : c);
            double a = acos(c) * HS_RAD_TO_DEG;
            ss_ang += a * a;
        }
        res->dir_spread_deg = sqrt(ss_ang / (double)n_dir);
    }
    run_backward(o, log, res);
    along_field(&res->est, res->cov, model, res->mean_dir, &res->bias_along_nT,
                &res->bias_along_sigma_nT, &res->scale_along, &res->scale_along_sigma);
    along_field(&res->bwd_est, res->bwd_cov, model, res->mean_dir, &res->bwd_bias_along_nT,
                &res->bwd_bias_along_sigma_nT, &res->bwd_scale_along, &res->bwd_scale_along_sigma);
    res->along_bias_determined =
        agree(res->bias_along_nT, res->bias_along_sigma_nT, res->bwd_bias_along_nT,
              res->bwd_bias_along_sigma_nT) &&
        res->bias_along_sigma_nT < HS_DET_NONE_RATIO * (double)res->cfg.init_bias_sigma_nT &&
        res->bwd_bias_along_sigma_nT < HS_DET_NONE_RATIO * (double)res->cfg.init_bias_sigma_nT;
    res->along_scale_determined =
        agree(res->scale_along, res->scale_along_sigma, res->bwd_scale_along,
              res->bwd_scale_along_sigma) &&
        res->scale_along_sigma < HS_DET_NONE_RATIO * (double)res->cfg.init_d_sigma &&
        res->bwd_scale_along_sigma < HS_DET_NONE_RATIO * (double)res->cfg.init_d_sigma;

    /* Determination: a parameter is not determined when its sigma stays
     * comparable to the prior, when the forward and backward runs disagree
     * beyond their combined sigma, or when it left the plausible range. */
    for (int i = 0; i < model; ++i) {
        double prior_sigma, sf, sb;
        double x0 = state_prior(&res->cfg, model, i, &prior_sigma);
        double xf = hs_replay_state_value(&res->est, model, i, &sf);
        double xb = hs_replay_state_value(&res->bwd_est, model, i, &sb);
        double r = sf / prior_sigma;
        double comb = sqrt(sf * sf + sb * sb);
        res->sigma_ratio[i] = r;
        res->fwd_bwd_z[i] = comb > 0 ? fabs(xf - xb) / comb : 0.0;
        res->prior_z[i] = fabs(xf - x0) / prior_sigma;
        res->bwd_sigma_ratio[i] = sb / prior_sigma;
        /* agreement with a run that learnt nothing confirms nothing */
        res->inconsistent[i] = res->fwd_bwd_z[i] > HS_DET_FWD_BWD_Z ||
                               res->bwd_sigma_ratio[i] > HS_DET_NONE_RATIO;
        res->implausible[i] = res->prior_z[i] > HS_DET_PRIOR_Z;
        res->det[i] = (r > HS_DET_NONE_RATIO || res->inconsistent[i] || res->implausible[i])
                          ? HS_DET_NONE
                      : (r > HS_DET_WEAK_RATIO) ? HS_DET_WEAK
                                                : HS_DET_GOOD;
    }
    clock_gettime(CLOCK_MONOTONIC, &t_end);
    res->run_time_s = (double)(t_end.tv_sec - t_start.tv_sec) +
                      1e-9 * (double)(t_end.tv_nsec - t_start.tv_nsec);
    return 0;
}

int hs_replay_compare_truth(const char *path, hs_replay_result_t *res, FILE *err)
{
    FILE *f = fopen(path, "rb");
    if (f == NULL) {
        fprintf(err, "replay: --truth %s: cannot open\n", path);
        return -1;
    }
    size_t cap = 1 << 16, n = 0;
    char *text = malloc(cap);
    while (text != NULL) {
        size_t got = fread(text + n, 1, cap - n - 1, f);
        n += got;
        if (got == 0 || n + 1 < cap) {
            break;
        }
        char *grown = realloc(text, cap * 2);
        if (grown == NULL) {
            free(text);
            text = NULL;
            break;
        }
        text = grown;
        cap *= 2;
    }
    fclose(f);
    if (text == NULL) {
        fprintf(err, "replay: --truth %s: out of memory\n", path);
        return -1;
    }
    text[n] = '\0';
    double b[3], D[6], K[9];
    int ok = (hs_json_numbers(text, "bias_final_nT", b, 3) == 3 ||
              hs_json_numbers(text, "bias_nT", b, 3) == 3) &&
             hs_json_numbers(text, "D", D, 6) == 6;
    if (hs_json_numbers(text, "K_nT", K, 9) != 9) {
        memset(K, 0, sizeof K);
    }
    res->truth_floor_nT = NAN;
    if (hs_json_numbers(text, "noise_floor_nT", &res->truth_floor_nT, 1) != 1) {
        res->truth_floor_nT = NAN;
    }
    free(text);
    if (!ok) {
        fprintf(err, "replay: --truth %s: no bias_nT and D arrays (not a truth file?)\n", path);
        return -1;
    }
    res->have_truth = 1;
    res->truth_beyond = 0;
    for (int i = 0; i < res->model; ++i) {
        double t;
        if (i < HS_N_BIAS) {
            t = b[i];
        } else if (i < HS_N_BIAS + HS_N_D) {
            t = D[i - HS_N_BIAS];
        } else {
            int k = i - HS_N_BIAS - HS_N_D;
            t = (res->model == MAGCAL_MODEL_12) ? K[4 * k] : K[k];
        }
        double s;
        double x = hs_replay_state_value(&res->est, res->model, i, &s);
        res->truth[i] = t;
        res->truth_z[i] = s > 0 ? (x - t) / s : 0.0;
        res->truth_beyond += fabs(res->truth_z[i]) > HS_TRUTH_Z;
    }
    return 0;
}
