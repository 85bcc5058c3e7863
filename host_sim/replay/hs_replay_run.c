/* SPDX-License-Identifier: Apache-2.0 */
/* hs_replay_run: the passes of a replay over the rows of a log (a store,
 * hs_store.h: in memory or on disk):
 *   1. forward: the filter over the rows, sample by sample as on board,
 *      with the online residual, the per-sample record and estimates.csv;
 *   2. --batch: the batch solution of the whole log replaces the estimate;
 *   3. final: the residual of every sample with the final estimate and the
 *      spread of the field direction;
 *   4. backward: the same filter over the log in reverse time order;
 * then the verdicts (hs_replay_verdict.c).
 *
 * Threads (host code only; the results are those of the passes one after
 * the other, to the bit: each thread has its own filter and its own view
 * of the rows, and nothing is combined before they are joined):
 *  - the backward pass depends only on the setup, so it runs on a thread of
 *    its own while the forward and final passes run;
 *  - estimates.csv is formatted and written by a writer thread from rows
 *    the forward pass hands over in batches (est_pipe_t), in order;
 *  - without --lag (models 12/18), the forward passes of the two lag trials
 *    run at the same time; a trial is the forward pass only (all the lag
 *    choice uses), then the chosen lag is run in full. A long log is tried
 *    over its first rows when that decides (HS_LAG_TRIAL_LONG): the one
 *    place where the results are not those of the passes over every row.
 * Should a thread not start, the same work is done on the calling thread. */
#define _POSIX_C_SOURCE 200809L

#include <math.h>
#include <pthread.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#include "hs_batch.h"
#include "hs_json.h"
#include "hs_replay.h"
#include "hs_vcrb.h"
#include "hs_vec.h"
#include "magcal/magcal_batch.h"
#include "magcal/magcal_vbatch.h"

#define HS_PROGRESS_MIN_ROWS 20000
#define HS_PROGRESS_STEPS 100
#define HS_RAD_TO_DEG 57.29577951308232
/* the inputs of the terms: temperature, aux1, aux2 */
#define HS_N_INPUTS 3
/* The median temperature (the default T0) from a histogram of the
 * temperatures rounded to 1 C over this range (memory bounded whatever
 * the log); temperatures outside it count at its ends. */
#define HS_TEMP_HIST_MIN_C (-200)
#define HS_TEMP_HIST_MAX_C 300
/* estimates.csv rows handed to the writer thread at a time, and the batches
 * in flight: bounded memory (about 0.9 MB) whatever the log */
#define HS_EST_BATCH 256
#define HS_EST_BUFS 4
/* The lag trials of a long log (more than HS_LAG_TRIAL_LONG rows) run over
 * its first HS_LAG_TRIAL_ROWS rows; their choice stands when it is decisive
 * there (-2 log L apart by at least HS_LAG_DECISIVE: a likelihood ratio of
 * e^50), else they run again over the whole log. summary.json lag_choice
 * trial_rows says so. */
#define HS_LAG_TRIAL_LONG 400000
#define HS_LAG_TRIAL_ROWS 100000
#define HS_LAG_DECISIVE 100.0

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

/* The inputs of the terms (temperature, aux1, aux2) at a sample for the
 * residuals: the row's value, or the last valid one up to the filter's
 * hold time (magcal_terms_config_t.hold_s), else NAN, as the filter does. */
typedef struct {
    double value[HS_N_INPUTS];
    double t_s[HS_N_INPUTS];
    int have[HS_N_INPUTS];
} input_hold_t;

static void held_inputs(input_hold_t *h, const hs_log_row_t *row, double hold_s, double in[HS_N_INPUTS])
{
    const double now[HS_N_INPUTS] = {row->temp_C, row->aux[0], row->aux[1]};
    for (int k = 0; k < HS_N_INPUTS; ++k) {
        if (isfinite(now[k])) {
            h->value[k] = now[k];
            h->t_s[k] = row->t_s;
            h->have[k] = 1;
        }
        in[k] = (h->have[k] && row->t_s - h->t_s[k] <= hold_s) ? h->value[k] : (double)NAN;
    }
}

/* apply(filter, b, u) as a vector (the terms' inputs in, or NULL). 0 or -1. */
static int cal_vector(const magcal_filter_t *f, const double b[3], const double *u, const double *in, double out[3])
{
    magcal_real_t br[3], ur[3], o[3];
    for (int i = 0; i < 3; ++i) {
        br[i] = (magcal_real_t)b[i];
        ur[i] = (u != NULL) ? (magcal_real_t)u[i] : (magcal_real_t)0;
    }
    magcal_status_t st;
    if (in != NULL) {
        const magcal_real_t aux[2] = {(magcal_real_t)in[1], (magcal_real_t)in[2]};
        st = magcal_apply_aux(f, br, u ? ur : NULL, (magcal_real_t)in[0], aux, o);
    } else {
        st = magcal_apply(f, br, u ? ur : NULL, o);
    }
    if (st != MAGCAL_OK) {
        return -1;
    }
    for (int i = 0; i < 3; ++i) {
        out[i] = (double)o[i];
    }
    return 0;
}

/* |apply(filter, b, u)| - href, or NAN when apply refuses. With terms
 * (in != NULL: temperature, aux1, aux2) magcal_apply_aux applies them;
 * without, magcal_apply (T = T0, a = 0). */
static double cal_residual(const magcal_filter_t *f, const double b[3], const double *u,
                           double href, const double *in)
{
    double o[3];
    if (cal_vector(f, b, u, in, o) != 0) {
        return NAN;
    }
    return hs_norm3(o) - href;
}

static void row_to_sample(const hs_log_row_t *row, magcal_sample_t *s)
{
    memset(s, 0, sizeof(*s));
    s->t_us = row->t_us;
    for (int i = 0; i < 3; ++i) {
        s->b_nT[i] = (magcal_real_t)row->b_nT[i];
        s->duty[i] = (magcal_real_t)row->duty[i];
    }
    s->href_nT = (magcal_real_t)row->href_nT;
    s->href_sigma_nT = (magcal_real_t)row->href_sigma_nT;
    s->temp_C = (magcal_real_t)row->temp_C;
    s->aux[0] = (magcal_real_t)row->aux[0];
    s->aux[1] = (magcal_real_t)row->aux[1];
}

/* The row's attitude for magcal_step_att (issue 15), or NULL: none in the
 * row, or the misalignment not in the filter. */
static const magcal_attitude_t *row_attitude(unsigned terms, const hs_log_row_t *row, magcal_attitude_t *att)
{
    if ((terms & MAGCAL_TERM_MISALIGN) == 0u || isnan(row->q_att[0])) {
        return NULL;
    }
    for (int i = 0; i < 4; ++i) {
        att->q[i] = (magcal_real_t)row->q_att[i];
    }
    for (int i = 0; i < 3; ++i) {
        att->att_sigma_rad[i] = (magcal_real_t)row->att_sigma_rad[i];
        att->href_vec_nT[i] = (magcal_real_t)row->h_vec_nT[i];
    }
    return att;
}

/* Row k of the store, copied (a store pointer lasts until the next call). */
static int get_row(hs_store_t *rows, size_t k, hs_log_row_t *out)
{
    const hs_log_row_t *r = hs_store_get(rows, k);
    if (r == NULL) {
        return -1;
    }
    *out = *r;
    return 0;
}

/* The warm start (--warm-start N): samples go through magcal_batch_step,
 * which collects N of them, solves the batch problem and loads its estimate
 * and covariance into the filter; with N = 0 they go to magcal_step. */
typedef struct {
    magcal_batch_t batch;
    int on;
    /* With the misalignment (issue 15) the warm start is the vector batch:
     * each sample goes to magcal_step_att, and those with an attitude that
     * the filter found usable also to magcal_vbatch_add; at every further
     * n_collect of them it is solved until the solution is loaded. */
    int vec;
    magcal_vbatch_t vb;
    uint32_t n_collect, next_solve;
    int phase; /* magcal_batch_phase_t: collecting, loaded, failed */
    magcal_status_t last;
    int model;
    unsigned terms;
    magcal_vbatch_result_t vr; /* the last solve */
} warm_t;

static int warm_init(warm_t *w, const magcal_config_t *cfg, long n_collect)
{
    w->on = 0;
    w->vec = 0;
    if (n_collect <= 0) {
        return 0;
    }
    if ((cfg->aux.terms & MAGCAL_TERM_MISALIGN) != 0u) {
        magcal_vbatch_config_t vc;
        (void)magcal_vbatch_config_default(&vc);
        vc.with_k = cfg->model != MAGCAL_MODEL_9;
        vc.field_norm_nT = cfg->field_norm_nT;
        vc.sensor_noise_nT = (magcal_real_t)sqrt(
            (double)(cfg->sensor_noise_nT[0] * cfg->sensor_noise_nT[0] + cfg->sensor_noise_nT[1] * cfg->sensor_noise_nT[1] +
                     cfg->sensor_noise_nT[2] * cfg->sensor_noise_nT[2]) /
            3.0);
        vc.sensor_range_nT = cfg->sensor_range_nT;
        if (magcal_vbatch_init(&w->vb, &vc) != MAGCAL_OK) {
            return -1;
        }
        w->vec = 1;
        w->model = (int)cfg->model;
        w->terms = (unsigned)cfg->aux.terms;
        w->n_collect = (uint32_t)n_collect;
        w->next_solve = w->n_collect;
        w->phase = MAGCAL_BATCH_COLLECTING;
        w->last = MAGCAL_BATCH_ERR_NOT_SOLVED;
        w->on = 1;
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

/* The vector solution into the filter: b, D, K and the angles from the
 * batch with their sigmas, the input terms as the filter has them; the
 * covariance diagonal. */
static magcal_status_t vbatch_load(int model, unsigned terms, magcal_filter_t *f, const magcal_vbatch_result_t *v)
{
    magcal_estimate_t e;
    magcal_calibration_t cal;
    if (magcal_get_estimate(f, &e) != MAGCAL_OK) {
        return MAGCAL_ERR_NOT_INIT;
    }
    memset(&cal, 0, sizeof cal);
    memcpy(cal.bias_nT, v->bias_nT, sizeof cal.bias_nT);
    memcpy(cal.D, v->D, sizeof cal.D);
    memcpy(cal.K_nT, v->K_nT, sizeof cal.K_nT);
    memcpy(cal.temp_bias_nT_C, e.temp_bias_nT_C, sizeof cal.temp_bias_nT_C);
    memcpy(cal.temp_D_C, e.temp_D_C, sizeof cal.temp_D_C);
    memcpy(cal.aux_G_nT, e.aux_G_nT, sizeof cal.aux_G_nT);
    memcpy(cal.misalign_rad, v->misalign_rad, sizeof cal.misalign_rad);
    const int n = hs_replay_n_states(model, terms);
    magcal_real_t cov[MAGCAL_MAX_STATES * MAGCAL_MAX_STATES]; /* 7 kB of stack: the passes on threads each load */
    memset(cov, 0, sizeof cov);
    magcal_estimate_t sv = e; /* the batch's sigmas in an estimate, for the state order */
    memcpy(sv.bias_sigma_nT, v->bias_sigma_nT, sizeof sv.bias_sigma_nT);
    memcpy(sv.D_sigma, v->D_sigma, sizeof sv.D_sigma);
    memcpy(sv.K_sigma_nT, v->K_sigma_nT, sizeof sv.K_sigma_nT);
    memcpy(sv.misalign_sigma_rad, v->misalign_sigma_rad, sizeof sv.misalign_sigma_rad);
    for (int i = 0; i < n; ++i) {
        double sg;
        (void)hs_replay_state_value(&sv, model, i, &sg);
        cov[i * n + i] = (magcal_real_t)(sg * sg);
    }
    return magcal_load_covariance(f, &cal, cov, (uint32_t)(n * n));
}

/* One sample through the warm start (or straight to the filter). att: the
 * attitude or NULL; u_eff: the duty that acted (lag applied) or NULL. */
static magcal_status_t warm_step(warm_t *w, magcal_filter_t *f, const magcal_sample_t *s,
                                 const magcal_attitude_t *att, const double *u_eff, magcal_result_t *r)
{
    if (!w->on) {
        return magcal_step_att(f, s, att, r);
    }
    if (!w->vec) {
        return magcal_batch_step(&w->batch, f, s, r);
    }
    const magcal_status_t st = magcal_step_att(f, s, att, r);
    if (w->phase != MAGCAL_BATCH_COLLECTING || att == NULL || (st != MAGCAL_OK && st != MAGCAL_REJ_OUTLIER)) {
        return st;
    }
    /* the isotropic sigma of the batch: the RMS of the three */
    const magcal_real_t *sa = att->att_sigma_rad;
    const magcal_real_t s_iso = (magcal_real_t)sqrt((double)(sa[0] * sa[0] + sa[1] * sa[1] + sa[2] * sa[2]) / 3.0);
    magcal_real_t u[3] = {0, 0, 0};
    for (int i = 0; u_eff != NULL && i < 3; ++i) {
        u[i] = (magcal_real_t)u_eff[i];
    }
    if (magcal_vbatch_add(&w->vb, s->b_nT, u, att->q, s_iso, att->href_vec_nT) != MAGCAL_OK ||
        w->vb.used < w->next_solve) {
        return st;
    }
    w->last = magcal_vbatch_solve(&w->vb, &w->vr);
    if (w->last != MAGCAL_OK) {
        w->next_solve += w->n_collect; /* degenerate so far: more data, then again */
        return st;
    }
    w->phase = vbatch_load(w->model, w->terms, f, &w->vr) == MAGCAL_OK ? MAGCAL_BATCH_LOADED : MAGCAL_BATCH_FAILED;
    return st;
}

/* Estimate and covariance (n x n, the terms' states too) of a filter into doubles. */
static void read_filter(const magcal_filter_t *f, int n, magcal_estimate_t *est,
                        magcal_counters_t *counters, double *cov_out)
{
    magcal_get_estimate(f, est);
    magcal_get_counters(f, counters);
    magcal_real_t cov[MAGCAL_MAX_STATES * MAGCAL_MAX_STATES];
    if (magcal_get_covariance(f, cov, (uint32_t)(MAGCAL_MAX_STATES * MAGCAL_MAX_STATES)) ==
        MAGCAL_OK) {
        for (int i = 0; i < n * n; ++i) {
            cov_out[i] = (double)cov[i];
        }
    }
}

/* What the setup takes from the whole log, read once for every run of a
 * replay (the lag trials and the chosen run share it). */
typedef struct {
    int duties_vary; /* the duty columns change at all (automatic model choice) */
    double raw_ss;   /* sum of (|B| - |H|)^2 over the finite rows */
    size_t raw_n;
    int inputs_failed; /* the rows could not be read back */
    /* the temperature and auxiliary inputs: range, spread, median (input_stats) */
    double temp_min_C, temp_max_C, temp_sd_C, aux_min[2], aux_max[2], median_C;
} log_stats_t;

/* A filter and its warm start: one per pass that runs the filter (on the
 * heap, about 200 kB with the batch; a thread each). */
typedef struct {
    magcal_filter_t filt;
    warm_t warm;
} filter_mem_t;

/* A replay in progress: what the passes share. */
typedef struct {
    const hs_replay_opts_t *o;
    const log_stats_t *ls;
    hs_store_t *rows; /* hs_log_row_t */
    hs_store_t *pts;  /* hs_replay_point_t, or NULL (a lag trial keeps none) */
    hs_replay_result_t *res;
    FILE *err;
    int uses_duty;
    filter_mem_t *mem;
    magcal_filter_t *filt;
    warm_t *warm;
    double sum_dir[3]; /* sum of the unit field over the used samples */
    size_t n_dir;
    double nll;        /* -2 log L of the forward pass (up to a constant) */
    input_hold_t hold; /* the terms' inputs of the pass in progress */
    double in[HS_N_INPUTS];
    uint32_t late_spikes; /* the filter's count of late spikes (magcal_adapt_info_t) */
} run_t;

/* Store point k: in place (memory, or a record already written) or at the end. */
static int put_point(hs_store_t *pts, size_t k, const hs_replay_point_t *p)
{
    if (k < pts->n) {
        hs_replay_point_t *q = hs_store_at(pts, k);
        if (q == NULL) {
            return -1;
        }
        *q = *p;
        return 0;
    }
    return hs_store_append(pts, p);
}

/* Without --init-sigma / --max-bias: the bias prior at least twice the raw
 * RMS of |B| - |H| of the log, the bound three times the prior, both capped
 * (HS_BIAS_PRIOR_CAP_NT), neither below the filter's default. */
static void bias_prior_from_log(const hs_replay_opts_t *o, const log_stats_t *ls, hs_replay_result_t *res)
{
    res->raw_rms_prior_nT = hs_replay_rms(ls->raw_ss, ls->raw_n);
    if (!isfinite(res->raw_rms_prior_nT)) {
        return;
    }
    magcal_config_t *c = &res->cfg;
    /* Only when the defaults cannot hold the bias the raw residual suggests
     * (twice the raw RMS beyond the default bound): a prior wider than needed
     * lets a weakly observed log trade the bias against D (the 317-sample
     * skCube log: final residual 2,950 nT instead of 660 with a 19,800 nT prior). */
    const double want = HS_BIAS_PRIOR_RAW_FACTOR * res->raw_rms_prior_nT;
    if (!(want > (double)c->max_bias_nT)) {
        return;
    }
    if (isnan(o->init_bias_sigma_nT)) {
        double prior = want;
        prior = prior > HS_BIAS_PRIOR_CAP_NT ? HS_BIAS_PRIOR_CAP_NT : prior;
        if (prior > (double)c->init_bias_sigma_nT) {
            c->init_bias_sigma_nT = (magcal_real_t)prior;
            res->bias_prior_from_log = 1;
        }
    }
    if (isnan(o->max_bias_nT)) {
        double bound = HS_BIAS_BOUND_FACTOR * (double)c->init_bias_sigma_nT;
        bound = bound > HS_BIAS_BOUND_FACTOR * HS_BIAS_PRIOR_CAP_NT ? HS_BIAS_BOUND_FACTOR * HS_BIAS_PRIOR_CAP_NT : bound;
        if (bound > (double)c->max_bias_nT) {
            c->max_bias_nT = (magcal_real_t)bound;
            res->bias_bound_from_log = 1;
        }
    }
}

/* One read of the rows for the setup: whether the duties vary, the raw
 * residual of the bias prior, and (with inputs) the temperature and
 * auxiliary inputs' range, spread and the median temperature rounded to
 * 1 C (from a histogram: bounded memory). */
static void scan_log(const hs_log_t *log, hs_store_t *rows, log_stats_t *ls)
{
    size_t hist[HS_TEMP_HIST_MAX_C - HS_TEMP_HIST_MIN_C + 1];
    memset(hist, 0, sizeof hist);
    memset(ls, 0, sizeof(*ls));
    const int duties = log->have_duty && rows->n >= 2;
    const int inputs = log->have_temp || log->have_aux[0] || log->have_aux[1];
    double u0[3];
    int have_u0 = 0;
    double s1 = 0, s2 = 0;
    size_t n = 0;
    ls->temp_min_C = ls->temp_max_C = ls->temp_sd_C = ls->median_C = NAN;
    for (int j = 0; j < 2; ++j) {
        ls->aux_min[j] = ls->aux_max[j] = NAN;
    }
    for (size_t k = 0; k < rows->n; ++k) {
        const hs_log_row_t *row = hs_store_get(rows, k);
        if (row == NULL) {
            ls->inputs_failed = 1;
            return;
        }
        const double *u = row->duty;
        if (duties && !ls->duties_vary && !(isnan(u[0]) || isnan(u[1]) || isnan(u[2]))) {
            if (!have_u0) {
                memcpy(u0, u, sizeof u0);
                have_u0 = 1;
            } else if (u[0] != u0[0] || u[1] != u0[1] || u[2] != u0[2]) {
                ls->duties_vary = 1;
            }
        }
        const double d = hs_norm3(row->b_nT) - row->href_nT;
        if (isfinite(d)) {
            ls->raw_ss += d * d;
            ls->raw_n++;
        }
        if (!inputs) {
            continue;
        }
        for (int j = 0; j < 2; ++j) {
            const double a = row->aux[j];
            if (isfinite(a)) {
                ls->aux_min[j] = !(a >= ls->aux_min[j]) ? a : ls->aux_min[j];
                ls->aux_max[j] = !(a <= ls->aux_max[j]) ? a : ls->aux_max[j];
            }
        }
        const double t = row->temp_C;
        if (!isfinite(t)) {
            continue;
        }
        ls->temp_min_C = !(t >= ls->temp_min_C) ? t : ls->temp_min_C;
        ls->temp_max_C = !(t <= ls->temp_max_C) ? t : ls->temp_max_C;
        s1 += t;
        s2 += t * t;
        n++;
        long b = lround(t);
        b = b < HS_TEMP_HIST_MIN_C ? HS_TEMP_HIST_MIN_C : (b > HS_TEMP_HIST_MAX_C ? HS_TEMP_HIST_MAX_C : b);
        hist[b - HS_TEMP_HIST_MIN_C]++;
    }
    if (n == 0) {
        return;
    }
    const double mean = s1 / (double)n, var = s2 / (double)n - mean * mean;
    ls->temp_sd_C = var > 0 ? sqrt(var) : 0.0;
    size_t cum = 0;
    for (int b = 0; b <= HS_TEMP_HIST_MAX_C - HS_TEMP_HIST_MIN_C; ++b) {
        cum += hist[b];
        if (2 * cum >= n) {
            ls->median_C = (double)(b + HS_TEMP_HIST_MIN_C);
            break;
        }
    }
}

/* The terms of the run, T0 and the state count. 0, or -1 (a term whose
 * column the log lacks, or a store that cannot be read). */
static int setup_terms(run_t *r, const hs_log_t *log)
{
    hs_replay_result_t *res = r->res;
    if (hs_replay_check_terms(r->o, log, r->err) != 0) {
        return -1;
    }
    res->terms = hs_replay_resolve_all_terms(r->o, log);
    res->terms_auto = r->o->terms == HS_TERMS_AUTO;
    res->n_states = hs_replay_n_states(res->model, res->terms);
    res->temp_ref_C = NAN;
    const log_stats_t *ls = r->ls;
    if ((log->have_temp || log->have_aux[0] || log->have_aux[1]) && ls->inputs_failed) {
        fprintf(r->err, "replay: reading back the rows of the log failed (temporary file)\n");
        return -1;
    }
    const double median = ls->median_C;
    res->temp_min_C = ls->temp_min_C;
    res->temp_max_C = ls->temp_max_C;
    res->temp_sd_C = ls->temp_sd_C;
    for (int j = 0; j < 2; ++j) {
        res->aux_min[j] = ls->aux_min[j];
        res->aux_max[j] = ls->aux_max[j];
    }
    magcal_terms_config_t *a = &res->cfg.aux;
    a->terms = (uint8_t)res->terms;
    if (res->terms & (MAGCAL_TERM_TEMP_BIAS | MAGCAL_TERM_TEMP_SCALE)) {
        res->temp_ref_from_log = isnan(r->o->temp_ref_C) && isfinite(median);
        res->temp_ref_C = isnan(r->o->temp_ref_C) ? (isfinite(median) ? median : (double)a->temp_ref_C)
                                                  : r->o->temp_ref_C;
        a->temp_ref_C = (magcal_real_t)res->temp_ref_C;
    }
    return 0;
}

/* Model, configuration, filter and warm start. 0, or HS_EXIT_FILTER. */
static int setup(run_t *r, const hs_log_t *log)
{
    hs_replay_result_t *res = r->res;
    if (r->mem == NULL && (r->mem = malloc(sizeof(*r->mem))) == NULL) {
        fprintf(r->err, "replay: out of memory\n");
        return HS_EXIT_FILTER;
    }
    memset(r->mem, 0, sizeof(*r->mem));
    magcal_filter_t *const filt = &r->mem->filt;
    warm_t *const warm = &r->mem->warm;
    int model = r->o->model;
    if (model == 0) {
        res->model_auto = 1;
        model = r->ls->duties_vary ? MAGCAL_MODEL_18 : MAGCAL_MODEL_9;
    }
    res->model = model;
    res->lag = r->o->lag;
    magcal_status_t st = hs_replay_config(r->o, model, &res->cfg);
    if (st == MAGCAL_OK) {
        bias_prior_from_log(r->o, r->ls, res);
        if (setup_terms(r, log) != 0) {
            return HS_EXIT_INPUT;
        }
        st = magcal_init(filt, &res->cfg);
    }
    if (st != MAGCAL_OK) {
        fprintf(r->err, "replay: the filter refused the configuration (%s): check %s\n", magcal_status_str(st),
                hs_replay_config_option(st));
        return HS_EXIT_FILTER;
    }
    long n_warm = r->o->warm_start;
    if (n_warm == HS_WARM_START_AUTO) {
        const long half = (long)(r->rows->n / 2);
        n_warm = half < HS_WARM_START_MIN ? HS_WARM_START_MIN : (half > HS_DEFAULT_WARM_START ? HS_DEFAULT_WARM_START : half);
    }
    if (warm_init(warm, &res->cfg, n_warm) != 0) {
        fprintf(r->err, "replay: --warm-start %ld: the batch initialiser refused it\n", n_warm);
        return HS_EXIT_FILTER;
    }
    res->warm_start = warm->on ? n_warm : 0;
    res->warm_loaded_at_s = NAN;
    res->warm_status = (int)MAGCAL_BATCH_ERR_NOT_SOLVED;
    r->uses_duty = (model != MAGCAL_MODEL_9);
    r->filt = filt;
    r->warm = warm;
    return 0;
}

/* Whether a sample counts in the field direction: used by the filter, and
 * a reading with a direction (not of zero length, e.g. -0,-0,-0). */
static int has_direction(magcal_status_t st, const double b[3])
{
    const double nb = hs_norm3(b);
    return st == MAGCAL_OK && nb > 0.0 && isfinite(nb);
}

/* The K columns a batch solve dropped instead of refusing (magcal_batch.h). */
static void note_k_drop(const magcal_batch_info_t *bi, hs_k_drop_t *k)
{
    k->dropped = bi->k_dropped;
    k->idle = bi->k_idle;
    for (int j = 0; j < 3; ++j) {
        k->duty_sd[j] = (double)bi->duty_sd[j];
    }
    k->terms_dropped = bi->terms_dropped;
    k->terms_idle = bi->terms_idle;
}

/* Whether the warm start has loaded its batch solution. */
static void note_warm_start(run_t *r, double t_s)
{
    magcal_batch_info_t bi;
    if (r->warm->vec) {
        r->res->warm_vector = 1;
        r->res->warm_status = (int)r->warm->last;
        if (!r->res->warm_loaded && r->warm->phase == MAGCAL_BATCH_LOADED) {
            r->res->warm_loaded = 1;
            r->res->warm_loaded_at_s = t_s;
        }
        return;
    }
    if (!r->warm->on || r->res->warm_loaded || magcal_batch_get_info(&r->warm->batch, &bi) != MAGCAL_OK) {
        return;
    }
    r->res->warm_status = (int)bi.solve_status;
    if (bi.phase == MAGCAL_BATCH_LOADED) {
        r->res->warm_loaded = 1;
        r->res->warm_loaded_at_s = t_s;
        note_k_drop(&bi, &r->res->warm_k_drop);
    }
}

/* One line per dropped column: which and why. */
static void print_k_drop(FILE *err, const char *what, const hs_k_drop_t *k)
{
    for (int j = 0; j < 3; ++j) {
        if (k->dropped & (1u << j)) {
            fprintf(err,
                    "replay: %s: K column of coil %d dropped: %s (duty sd %.4f); held at the prior with its "
                    "prior sigma\n",
                    what, j + 1,
                    (k->idle & (1u << j)) ? "its duty never moved"
                                          : "its duty did not move independently of the other coils",
                    k->duty_sd[j]);
        }
    }
    for (unsigned bit = 1u; bit <= MAGCAL_TERMS_ALL; bit <<= 1) {
        if (k->terms_dropped & bit) {
            fprintf(err, "replay: %s: term %s dropped: %s; held at the prior with its prior sigma\n", what,
                    hs_replay_term_name(bit),
                    (k->terms_idle & bit) ? "its input did not vary" : "its input moved only with another one");
        }
    }
}

static void show_progress(size_t k, size_t n)
{
    fprintf(stderr, "\rreplay: %3d%% (%zu of %zu samples)", (int)(100.0 * (double)(k + 1) / (double)n),
            k + 1, n);
    if (k + 1 == n) {
        fputc('\n', stderr);
    }
}

/* Sums of the forward pass. */
typedef struct {
    double ss_raw, ss_online;
    double nll; /* sum of log S + nu^2 / S (normalised units) */
    size_t n_online;
    int was_converged;
} forward_sums_t;

/* The terms' inputs of a row for the residuals (held as the filter holds
 * them), or NULL without terms. The pointer lasts until the next call. */
static const double *row_inputs(run_t *r, const hs_log_row_t *row)
{
    if (r->res->terms == 0u) {
        return NULL;
    }
    held_inputs(&r->hold, row, (double)r->res->cfg.aux.hold_s, r->in);
    return r->in;
}

/* One sample of the forward pass: the online residual with the estimate
 * of the moment, the step, and its record p. Returns the step's status. */
static magcal_status_t forward_sample(run_t *r, const hs_log_row_t *row, const double *u_eff,
                                      hs_replay_point_t *p, magcal_result_t *out)
{
    memset(p, 0, sizeof(*p));
    p->t_s = row->t_s;
    p->href_nT = row->href_nT;
    p->raw_nT = hs_norm3(row->b_nT) - row->href_nT;
    p->norm_innov = NAN;
    p->bcal_norm_nT = NAN;
    p->final_nT = NAN;
    /* online residual: the calibration available before this sample */
    const double *in = row_inputs(r, row);
    p->base_nT = NAN;
    p->online_nT = (r->uses_duty && u_eff == NULL) ? (double)NAN
                                                    : cal_residual(r->filt, row->b_nT, u_eff, row->href_nT, in);
    magcal_sample_t s;
    row_to_sample(row, &s);
    memset(out, 0, sizeof(*out));
    magcal_attitude_t att;
    const magcal_attitude_t *a = row_attitude(r->res->terms, row, &att);
    const magcal_status_t st = warm_step(r->warm, r->filt, &s, a, r->uses_duty ? u_eff : NULL, out);
    note_warm_start(r, row->t_s);
    r->res->n_vector += (out->flags & MAGCAL_FLAG_VECTOR) != 0u ? 1u : 0u;
    p->status = (int)st;
    p->measured = !status_is_input_invalid(st) && isfinite(p->raw_nT) && (!r->uses_duty || u_eff != NULL);
    /* Outliers of either test (the innovation gate, the reading test) are
     * left out of the residual statistics. */
    p->valid = p->measured && st != MAGCAL_REJ_OUTLIER && st != MAGCAL_REJ_SPIKE;
    if (out->nis > 0 && isfinite((double)out->nis)) {
        double sn = sqrt((double)out->nis);
        p->norm_innov = (out->innovation_nT < 0) ? -sn : sn;
    }
    if (out->flags & MAGCAL_FLAG_CAL_VALID) {
        double b[3] = {(double)out->b_cal_nT[0], (double)out->b_cal_nT[1], (double)out->b_cal_nT[2]};
        p->bcal_norm_nT = hs_norm3(b);
    }
    return st;
}

/* What the forward pass learns from a sample: residual sums, the field
 * direction, the convergence time. */
static void forward_account(run_t *r, const hs_log_row_t *row, const hs_replay_point_t *p,
                            const magcal_estimate_t *e, forward_sums_t *f)
{
    hs_replay_result_t *res = r->res;
    if (p->valid) {
        res->n_valid++;
        f->ss_raw += p->raw_nT * p->raw_nT;
        if (isfinite(p->online_nT)) {
            f->ss_online += p->online_nT * p->online_nT;
            f->n_online++;
        }
    }
    if (has_direction((magcal_status_t)p->status, row->b_nT)) {
        const double nb = hs_norm3(row->b_nT);
        for (int i = 0; i < 3; ++i) {
            r->sum_dir[i] += row->b_nT[i] / nb;
        }
        r->n_dir++;
    }
    if (e->converged && !f->was_converged) {
        res->converged_at_s = row->t_s;
        if (isnan(res->first_converged_s)) {
            res->first_converged_s = row->t_s;
        }
    }
    f->was_converged = e->converged;
    if (isnan(res->t_first_s)) {
        res->t_first_s = row->t_s;
    }
    res->t_last_s = row->t_s;
}

/* estimates.csv through a writer thread: the forward pass fills a batch
 * of rows, hands it over and goes on with the next free one; the writer
 * formats them in order (hs_replay_write_estimate_row). Without the thread
 * every row is written at once, the same text. */
typedef struct {
    hs_log_row_t row;
    magcal_status_t st;
    magcal_estimate_t e;
    magcal_result_t out;
    double norm_innov;
} est_entry_t;

typedef struct {
    FILE *f;
    est_entry_t *buf; /* HS_EST_BUFS batches of HS_EST_BATCH entries */
    size_t fill[HS_EST_BUFS];
    int full[HS_EST_BUFS]; /* handed to the writer, not yet written */
    int head, tail;        /* the batch being filled; the writer's next */
    int done;
    int threaded;
    pthread_mutex_t mu;
    pthread_cond_t cv;
    pthread_t th;
} est_pipe_t;

static void *est_writer(void *arg)
{
    est_pipe_t *q = arg;
    pthread_mutex_lock(&q->mu);
    for (;;) {
        while (!q->full[q->tail] && !q->done) {
            pthread_cond_wait(&q->cv, &q->mu);
        }
        if (!q->full[q->tail]) {
            break;
        }
        const int b = q->tail;
        const size_t n = q->fill[b];
        pthread_mutex_unlock(&q->mu);
        const est_entry_t *e = q->buf + (size_t)b * HS_EST_BATCH;
        for (size_t i = 0; i < n; ++i) {
            hs_replay_write_estimate_row(q->f, &e[i].row, e[i].st, &e[i].e, &e[i].out, e[i].norm_innov);
        }
        pthread_mutex_lock(&q->mu);
        q->full[b] = 0;
        q->tail = (b + 1) % HS_EST_BUFS;
        pthread_cond_broadcast(&q->cv);
    }
    pthread_mutex_unlock(&q->mu);
    return NULL;
}

static void est_pipe_open(est_pipe_t *q, FILE *f)
{
    memset(q, 0, sizeof(*q));
    q->f = f;
    if (f == NULL) {
        return;
    }
    q->buf = malloc(sizeof(est_entry_t) * HS_EST_BATCH * HS_EST_BUFS);
    if (q->buf == NULL) {
        return;
    }
    if (pthread_mutex_init(&q->mu, NULL) != 0) {
        free(q->buf);
        q->buf = NULL;
        return;
    }
    if (pthread_cond_init(&q->cv, NULL) != 0) {
        pthread_mutex_destroy(&q->mu);
        free(q->buf);
        q->buf = NULL;
        return;
    }
    if (pthread_create(&q->th, NULL, est_writer, q) != 0) {
        pthread_cond_destroy(&q->cv);
        pthread_mutex_destroy(&q->mu);
        free(q->buf);
        q->buf = NULL;
        return;
    }
    q->threaded = 1;
}

/* Hand the batch being filled to the writer; wait for the next to be free. */
static void est_pipe_submit(est_pipe_t *q)
{
    pthread_mutex_lock(&q->mu);
    q->full[q->head] = 1;
    pthread_cond_broadcast(&q->cv);
    q->head = (q->head + 1) % HS_EST_BUFS;
    while (q->full[q->head]) {
        pthread_cond_wait(&q->cv, &q->mu);
    }
    pthread_mutex_unlock(&q->mu);
    q->fill[q->head] = 0;
}

static void est_pipe_put(est_pipe_t *q, const hs_log_row_t *row, magcal_status_t st, const magcal_estimate_t *e,
                         const magcal_result_t *out, double norm_innov)
{
    if (!q->threaded) {
        hs_replay_write_estimate_row(q->f, row, st, e, out, norm_innov);
        return;
    }
    est_entry_t *x = q->buf + (size_t)q->head * HS_EST_BATCH + q->fill[q->head];
    x->row = *row;
    x->st = st;
    x->e = *e;
    x->out = *out;
    x->norm_innov = norm_innov;
    if (++q->fill[q->head] == HS_EST_BATCH) {
        est_pipe_submit(q);
    }
}

/* Everything handed over is written when this returns. */
static void est_pipe_close(est_pipe_t *q)
{
    if (!q->threaded) {
        return;
    }
    if (q->fill[q->head] > 0) {
        est_pipe_submit(q);
    }
    pthread_mutex_lock(&q->mu);
    q->done = 1;
    pthread_cond_broadcast(&q->cv);
    pthread_mutex_unlock(&q->mu);
    pthread_join(q->th, NULL);
    pthread_cond_destroy(&q->cv);
    pthread_mutex_destroy(&q->mu);
    free(q->buf);
    q->buf = NULL;
    q->threaded = 0;
}

/* After the step that follows a MAGCAL_REJ_SPIKE (the only step at which
 * the filter finds a late spike): a reading up to 4 rows back that the
 * filter used and now finds to have been a spike leaves the residual
 * statistics, as a spike rejected at once does. */
#define HS_LATE_SPIKE_BACK 4
static void forward_late_spike(run_t *r, size_t k, forward_sums_t *f)
{
    magcal_adapt_info_t ai;
    if (magcal_get_adapt(r->filt, &ai) != MAGCAL_OK || ai.late_spikes == r->late_spikes) {
        return;
    }
    r->late_spikes = ai.late_spikes;
    for (size_t back = 1; back <= HS_LATE_SPIKE_BACK && back <= k; ++back) {
        hs_log_row_t row;
        if (get_row(r->rows, k - back, &row) != 0 || row.t_us != ai.last_late_spike_t_us) {
            continue;
        }
        hs_replay_point_t *q = hs_store_at(r->pts, k - back);
        if (q != NULL && q->valid) {
            q->valid = 0;
            r->res->n_valid--;
            f->ss_raw -= q->raw_nT * q->raw_nT;
            if (isfinite(q->online_nT)) {
                f->ss_online -= q->online_nT * q->online_nT;
                f->n_online--;
            }
        }
        return;
    }
}

/* Pass 1: the filter forward over the rows. */
static int forward_rows(run_t *r, est_pipe_t *est);

static int forward_pass(run_t *r, FILE *est_csv)
{
    est_pipe_t est;
    est_pipe_open(&est, est_csv);
    const int rc = forward_rows(r, &est);
    est_pipe_close(&est);
    return rc;
}

static int forward_rows(run_t *r, est_pipe_t *est)
{
    FILE *const est_csv = est->f;
    hs_replay_result_t *res = r->res;
    const size_t n = r->rows->n;
    int progress = r->o->progress;
    if (progress < 0) {
        progress = !r->o->quiet && isatty(fileno(stderr)) && n > HS_PROGRESS_MIN_ROWS;
    }
    const size_t progress_every = n / HS_PROGRESS_STEPS + 1;
    forward_sums_t f;
    memset(&f, 0, sizeof f);
    memset(&r->hold, 0, sizeof r->hold);
    hs_log_row_t row, prev;
    memset(&prev, 0, sizeof prev);
    magcal_status_t prev_st = MAGCAL_OK;
    r->late_spikes = 0u;
    for (size_t k = 0; k < n; ++k) {
        if (get_row(r->rows, k, &row) != 0) {
            return -1;
        }
        const double *u_eff = NULL;
        if (r->uses_duty) {
            u_eff = (r->o->lag == 1) ? (k > 0 ? prev.duty : NULL) : row.duty;
        }
        hs_replay_point_t p;
        magcal_result_t out;
        const magcal_status_t st = forward_sample(r, &row, u_eff, &p, &out);
        magcal_estimate_t e;
        magcal_get_estimate(r->filt, &e);
        forward_account(r, &row, &p, &e, &f);
        if (out.nis > 0 && out.innovation_nT != 0 && isfinite((double)out.nis)) {
            /* S = nu^2 / NIS, in units of the field norm so log S stays O(1) */
            const double nu = (double)out.innovation_nT / (double)res->cfg.field_norm_nT;
            const double nis = (double)out.nis;
            f.nll += log(nu * nu / nis) + (nis < HS_LAG_NIS_CLIP ? nis : HS_LAG_NIS_CLIP);
        }
        if (k >= n - n / 10) {
            res->tail_samples++;
            if (out.flags & MAGCAL_FLAG_MODEL_MISMATCH) {
                magcal_adapt_info_t ai;
                res->tail_mismatch++;
                if (magcal_get_adapt(r->filt, &ai) == MAGCAL_OK) {
                    res->tail_misfit_bits |= (unsigned)ai.mismatch;
                }
            }
        }
        if (est_csv != NULL && (r->o->every <= 1 || k % (size_t)r->o->every == 0 || k + 1 == n)) {
            est_pipe_put(est, &row, st, &e, &out, p.norm_innov);
        }
        if (r->pts != NULL && put_point(r->pts, k, &p) != 0) {
            return -1;
        }
        if (prev_st == MAGCAL_REJ_SPIKE && r->pts != NULL) {
            forward_late_spike(r, k, &f);
        }
        prev_st = st;
        if (progress && (k % progress_every == 0 || k + 1 == n)) {
            show_progress(k, n);
        }
        prev = row;
    }
    res->n_pts = n;
    res->rms_raw = hs_replay_rms(f.ss_raw, res->n_valid);
    res->rms_online = hs_replay_rms(f.ss_online, f.n_online);
    r->nll = f.nll;
    return 0;
}

/* The rows of the store as samples, for the batch solver. */
typedef struct {
    hs_store_t *rows;
    size_t k;
} row_source_t;

static int row_source_rewind(void *ctx)
{
    ((row_source_t *)ctx)->k = 0;
    return 0;
}

static int row_source_next(void *ctx, magcal_sample_t *s)
{
    row_source_t *src = ctx;
    hs_log_row_t row;
    if (src->k >= src->rows->n) {
        return 0;
    }
    if (get_row(src->rows, src->k++, &row) != 0) {
        return -1;
    }
    row_to_sample(&row, s);
    return 1;
}

/* Pass 2 (--batch) with an attitude and no input terms: the vector batch
 * over the rows with an attitude (b, D, K and the angles, diagonal
 * covariance) replaces the filter's final estimate. */
static int vbatch_pass(run_t *r)
{
    static magcal_vbatch_result_t vr;
    hs_replay_result_t *res = r->res;
    magcal_status_t st;
    res->batch_vector = 1;
    const int ok = hs_replay_vbatch(&res->cfg, r->rows, &vr, &res->batch_gated, &st) == 0;
    res->batch_status = (int)st;
    res->batch_accepted = vr.used;
    for (int i = 0; i < 3; ++i) {
        res->batch_rho[i] = NAN; /* the vector batch refuses a degenerate log rather than grading it */
    }
    if (!ok) {
        fprintf(r->err, "replay: --batch: the vector batch: %s\n", magcal_batch_status_str(st));
        return HS_EXIT_FILTER;
    }
    const magcal_status_t ls = vbatch_load(res->model, res->terms, r->filt, &vr);
    if (ls != MAGCAL_OK) {
        fprintf(r->err, "replay: --batch: the filter refused the vector batch solution: %s\n", magcal_status_str(ls));
        return HS_EXIT_FILTER;
    }
    return 0;
}

/* Pass 2 (--batch): the batch solution of the whole log replaces the
 * filter's final estimate and covariance; everything after uses it. */
static int batch_pass(run_t *r)
{
    static hs_batch_result_t br; /* ~3 kB, off the stack */
    hs_replay_result_t *res = r->res;
    row_source_t rs = {r->rows, 0};
    hs_sample_source_t src = {&rs, row_source_rewind, row_source_next};
    res->batch = 1;
    if ((res->terms & MAGCAL_TERM_MISALIGN) != 0u && (res->terms & ~MAGCAL_TERM_MISALIGN) == 0u) {
        return vbatch_pass(r);
    }
    /* the magnitude batch knows no misalignment (issue 15): it solves the
     * other states, the angles stay the filter's (the vector batch knows
     * no input terms: with them, this batch) */
    magcal_config_t bcfg = res->cfg;
    bcfg.aux.terms = (uint8_t)(bcfg.aux.terms & ~MAGCAL_TERM_MISALIGN);
    const int ok = hs_batch_run_source(&bcfg, NULL, &src, &br) == 0;
    res->batch_status = (int)br.status;
    res->batch_accepted = br.info.accepted;
    res->batch_gated = br.n_gated;
    res->batch_rho[0] = (double)br.info.rho_bias;
    res->batch_rho[1] = (double)br.info.rho_d;
    res->batch_rho[2] = (double)br.info.rho_k;
    note_k_drop(&br.info, &res->batch_k_drop);
    if (!ok) {
        fprintf(r->err, "replay: --batch: %s (determination b %.2g, D %.2g, K %.2g)\n",
                magcal_batch_status_str(br.status), res->batch_rho[0], res->batch_rho[1], res->batch_rho[2]);
        return HS_EXIT_FILTER;
    }
    magcal_calibration_t cal;
    memcpy(cal.bias_nT, br.est.bias_nT, sizeof cal.bias_nT);
    memcpy(cal.D, br.est.D, sizeof cal.D);
    memcpy(cal.K_nT, br.est.K_nT, sizeof cal.K_nT);
    memcpy(cal.temp_bias_nT_C, br.est.temp_bias_nT_C, sizeof cal.temp_bias_nT_C);
    memcpy(cal.temp_D_C, br.est.temp_D_C, sizeof cal.temp_D_C);
    memcpy(cal.aux_G_nT, br.est.aux_G_nT, sizeof cal.aux_G_nT);
    static magcal_real_t bc[MAGCAL_MAX_STATES * MAGCAL_MAX_STATES];
    const int n = res->n_states, nb = br.n;
    memset(bc, 0, sizeof bc);
    for (int i = 0; i < nb; ++i) {
        for (int j = 0; j < nb; ++j) {
            bc[i * n + j] = (magcal_real_t)br.cov[i * nb + j];
        }
    }
    if (nb < n) {
        /* the misalignment (last) as the forward filter ended, its variances */
        magcal_estimate_t fe;
        (void)magcal_get_estimate(r->filt, &fe);
        memcpy(cal.misalign_rad, fe.misalign_rad, sizeof cal.misalign_rad);
        for (int k = 0; k < n - nb; ++k) {
            const double sg = (double)fe.misalign_sigma_rad[k];
            bc[(nb + k) * n + nb + k] = (magcal_real_t)(sg * sg);
        }
    }
    const magcal_status_t ls = magcal_load_covariance(r->filt, &cal, bc, (uint32_t)(n * n));
    if (ls != MAGCAL_OK) {
        fprintf(r->err, "replay: --batch: the filter refused the batch solution: %s\n", magcal_status_str(ls));
        return HS_EXIT_FILTER;
    }
    return 0;
}

/* Residual sums of the final pass. */
typedef struct {
    double ss_final, ss_final_used, ss_raw_used, ss_final_all, ss_ang;
    size_t n_final, n_used, n_final_all;
    double ss_vec[3], sum_att_var[3]; /* vector residual, the attitude part of R_ii (issue 15) */
    size_t n_vec;
} final_sums_t;

/* The vector residual of a valid sample with an attitude (issue 15) with
 * the final estimate: r = (I + D) B - b - K u - M A H per sensor axis, and
 * the attitude error's share of its variance (hs_vcrb.h, R_k without the
 * sensor noise), for the floor. */
static void final_vector(run_t *r, const hs_log_row_t *row, const double *u_eff, const double *in, final_sums_t *f)
{
    const hs_replay_result_t *res = r->res;
    double y[3];
    if ((res->terms & MAGCAL_TERM_MISALIGN) == 0u || isnan(row->q_att[0]) ||
        cal_vector(r->filt, row->b_nT, u_eff, in, y) != 0) {
        return;
    }
    hs_vcrb_model_t m;
    memset(&m, 0, sizeof m);
    m.mag.model = res->model;
    hs_vcrb_sample_t vs;
    memset(&vs, 0, sizeof vs);
    memcpy(vs.q, row->q_att, sizeof vs.q);
    memcpy(vs.att_sigma_rad, row->att_sigma_rad, sizeof vs.att_sigma_rad);
    memcpy(vs.h_ref_nT, row->h_vec_nT, sizeof vs.h_ref_nT);
    memcpy(vs.mag.b_nT, y, sizeof vs.mag.b_nT); /* x = 0 below: the corrected field is the reading */
    double x[HS_CRB_MAX_N] = {0}, res3[3], rc[9];
    m.misalign = 1;
    const int n0 = res->model;
    for (int i = 0; i < 3; ++i) {
        x[n0 + i] = (double)res->est.misalign_rad[i];
    }
    if (hs_vcrb_rows(&m, x, &vs, res3, NULL, rc) != 0) {
        return;
    }
    for (int i = 0; i < 3; ++i) {
        f->ss_vec[i] += res3[i] * res3[i];
        f->sum_att_var[i] += rc[4 * i];
    }
    f->n_vec++;
}

/* One point of the final pass: the residual with the final estimate, the
 * gate flag and the angle of the field from its mean direction. */
static void final_point(run_t *r, const hs_log_row_t *row, const double *prev_duty, hs_replay_point_t *p,
                        final_sums_t *f)
{
    const hs_replay_result_t *res = r->res;
    const double *in = row_inputs(r, row); /* every row updates the held inputs */
    if (isfinite(res->mean_dir[0]) && has_direction((magcal_status_t)p->status, row->b_nT)) {
        const double *b = row->b_nT;
        double c = hs_dot3(b, res->mean_dir) / hs_norm3(b);
        c = c > 1.0 ? 1.0 : (c < -1.0 ? -1.0 : c);
        double a = acos(c) * HS_RAD_TO_DEG;
        f->ss_ang += a * a;
    }
    if (!p->measured) {
        return;
    }
    const double *u_eff = NULL;
    if (r->uses_duty) {
        u_eff = (r->o->lag == 1) ? prev_duty : row->duty;
    }
    p->final_nT = cal_residual(r->filt, row->b_nT, u_eff, row->href_nT, in);
    if (res->terms != 0u) {
        p->base_nT = cal_residual(r->filt, row->b_nT, u_eff, row->href_nT, NULL);
    }
    if (!isfinite(p->final_nT)) {
        return;
    }
    f->ss_final_all += p->final_nT * p->final_nT;
    f->n_final_all++;
    if (p->valid) {
        f->ss_final += p->final_nT * p->final_nT;
        f->n_final++;
        final_vector(r, row, u_eff, in, f);
    }
    const double noise2 = (double)(res->cfg.sensor_noise_nT[0] * res->cfg.sensor_noise_nT[0]);
    const double s_k = row->href_sigma_nT > 0
                           ? sqrt(noise2 + row->href_sigma_nT * row->href_sigma_nT)
                           : sqrt((double)(res->cfg.sensor_noise_nT[0] * res->cfg.sensor_noise_nT[0] +
                                           res->cfg.ref_sigma_nT * res->cfg.ref_sigma_nT));
    if (fabs(p->final_nT) > sqrt((double)res->cfg.gate_nis) * s_k) {
        p->flagged = 1;
        r->res->n_flagged_final++;
    }
    if (p->status == MAGCAL_OK) {
        f->ss_final_used += p->final_nT * p->final_nT;
        f->ss_raw_used += p->raw_nT * p->raw_nT;
        f->n_used++;
    }
}

/* Pass 3: residuals with the final estimate, the field direction's spread. */
static int final_pass(run_t *r)
{
    hs_replay_result_t *res = r->res;
    /* without a used sample (or when the unit vectors cancel) there is no
     * mean direction: NAN, reported as unknown, never as "hardly moved" */
    const double nd = hs_norm3(r->sum_dir);
    const int have_dir = r->n_dir > 0 && nd > 0;
    for (int i = 0; i < 3; ++i) {
        res->mean_dir[i] = have_dir ? r->sum_dir[i] / nd : (double)NAN;
    }
    res->dir_spread_deg = NAN;
    final_sums_t f;
    memset(&f, 0, sizeof f);
    memset(&r->hold, 0, sizeof r->hold);
    hs_log_row_t row, prev;
    memset(&prev, 0, sizeof prev);
    for (size_t k = 0; k < r->rows->n; ++k) {
        hs_replay_point_t *p;
        if (get_row(r->rows, k, &row) != 0 || (p = hs_store_at(r->pts, k)) == NULL) {
            return -1;
        }
        final_point(r, &row, k > 0 ? prev.duty : NULL, p, &f);
        prev = row;
    }
    res->rms_final = hs_replay_rms(f.ss_final, f.n_final);
    res->rms_final_used = hs_replay_rms(f.ss_final_used, f.n_used);
    res->rms_final_all = hs_replay_rms(f.ss_final_all, f.n_final_all);
    res->n_measured = f.n_final_all;
    res->rms_raw_used = hs_replay_rms(f.ss_raw_used, f.n_used);
    if (have_dir) {
        res->dir_spread_deg = sqrt(f.ss_ang / (double)r->n_dir);
    }
    /* the floor of the vector residual: the sensor noise and the attitude
     * error across the field (the truth's noise replaces the configured
     * one in hs_replay_compare_truth) */
    res->n_vec_final = f.n_vec;
    for (int i = 0; i < 3; ++i) {
        res->vec_rms_final[i] = hs_replay_rms(f.ss_vec[i], f.n_vec);
        res->vec_att_var[i] = f.n_vec > 0 ? f.sum_att_var[i] / (double)f.n_vec : (double)NAN;
        const double s = (double)res->cfg.sensor_noise_nT[i];
        res->vec_floor[i] = sqrt(s * s + res->vec_att_var[i]);
    }
    return hs_store_flush(r->pts);
}

/* Pass 4 on a thread of its own: its view of the rows, its filter. */
typedef struct {
    run_t *r;
    hs_store_t rows;
    filter_mem_t *mem;
    int rc;
    int threaded;
    pthread_t th;
} bwd_t;

/* Pass 4: the filter over the log in reverse order (time mirrored; the
 * duty that acted on each reading is given directly, so the lag is 0). */
static int backward_pass(bwd_t *b)
{
    run_t *r = b->r;
    magcal_filter_t *const bf = &b->mem->filt;
    warm_t *const bw = &b->mem->warm;
    hs_replay_result_t *res = r->res;
    const size_t n = b->rows.n;
    magcal_config_t cfg = res->cfg;
    cfg.duty_lag = 0;
    memset(&res->bwd_est, 0, sizeof res->bwd_est);
    if (magcal_init(bf, &cfg) != MAGCAL_OK || n == 0 || warm_init(bw, &cfg, res->warm_start) != 0) {
        return 0;
    }
    hs_log_row_t row, before;
    memset(&before, 0, sizeof before);
    if (get_row(&b->rows, n - 1, &row) != 0) {
        return -1;
    }
    const int64_t t_end = row.t_us;
    for (size_t j = n; j-- > 0;) {
        if (j > 0 && get_row(&b->rows, j - 1, &before) != 0) {
            return -1;
        }
        magcal_sample_t s;
        row_to_sample(&row, &s);
        s.t_us = t_end - row.t_us;
        if (r->o->lag == 1) {
            for (int i = 0; i < 3; ++i) {
                s.duty[i] = (j > 0) ? (magcal_real_t)before.duty[i] : (magcal_real_t)NAN;
            }
        }
        magcal_attitude_t att;
        const double u_eff[3] = {(double)s.duty[0], (double)s.duty[1], (double)s.duty[2]};
        (void)warm_step(bw, bf, &s, row_attitude(res->terms, &row, &att), r->uses_duty ? u_eff : NULL, NULL);
        row = before;
    }
    read_filter(bf, res->n_states, &res->bwd_est, &res->bwd_counters, res->bwd_cov);
    return 0;
}

static void *backward_thread(void *arg)
{
    bwd_t *b = arg;
    b->rc = backward_pass(b);
    return NULL;
}

/* Start pass 4 once the setup is done (it needs nothing else). */
static void backward_start(bwd_t *b, run_t *r)
{
    memset(b, 0, sizeof(*b));
    b->r = r;
    b->rc = -1;
    b->mem = malloc(sizeof(*b->mem));
    if (b->mem == NULL || hs_store_view(r->rows, &b->rows) != 0) {
        free(b->mem);
        b->mem = NULL;
        return;
    }
    memset(b->mem, 0, sizeof(*b->mem));
    b->threaded = pthread_create(&b->th, NULL, backward_thread, b) == 0;
}

/* Pass 4 done (on this thread if it did not start on its own). 0 or -1. */
static int backward_finish(bwd_t *b)
{
    if (b->mem == NULL) {
        return -1;
    }
    if (b->threaded) {
        pthread_join(b->th, NULL);
    } else {
        b->rc = backward_pass(b);
    }
    free(b->mem);
    b->mem = NULL;
    hs_store_close(&b->rows);
    return b->rc;
}

/* The model-fit check: the filter's mismatch bits at the end, or the flag
 * on a large share of the last tenth of the samples. A run whose model
 * does not fit never counts as converged. */
static void model_fit_check(hs_replay_result_t *res)
{
    res->misfit_bits = res->have_adapt ? (unsigned)res->adapt.mismatch : 0u;
    const int tail = res->tail_samples > 0 &&
                     (double)res->tail_mismatch > HS_MISFIT_SHARE * (double)res->tail_samples;
    if (tail) {
        res->misfit_bits |= res->tail_misfit_bits;
    }
    res->model_misfit = res->misfit_bits != 0u || tail;
    if (res->model_misfit) {
        res->converged = 0;
    }
}

/* The bias and K components of the final estimate at their plausibility
 * bound (states 0-2 the bias, 3-8 D, then K: hs_replay_state_name). */
static void bound_check(hs_replay_result_t *res)
{
    enum { FIRST_D = 3, FIRST_K = 9, MAX_BITS = 32 };
    res->at_bound = 0u;
    for (int i = 0; i < res->model && i < MAX_BITS; ++i) {
        if (i >= FIRST_D && i < FIRST_K) {
            continue; /* D is bounded by the eigenvalues of I + D */
        }
        double sigma;
        const double v = hs_replay_state_value(&res->est, res->model, i, &sigma);
        const double bound = (i < FIRST_D) ? (double)res->cfg.max_bias_nT : (double)res->cfg.max_k_nT;
        if (fabs(v) >= (1.0 - HS_AT_BOUND_REL) * bound) {
            res->at_bound |= 1u << i;
        }
    }
}

/* A run's result and state before its setup (res->pts kept). */
static void run_init(run_t *r, const hs_replay_opts_t *o, const log_stats_t *ls, hs_store_t *rows, hs_store_t *pts,
                     hs_replay_result_t *res, FILE *err)
{
    hs_replay_point_t *keep = res->pts;
    memset(res, 0, sizeof(*res));
    res->pts = keep;
    res->converged_at_s = NAN;
    res->first_converged_s = NAN;
    res->t_first_s = NAN;
    res->t_last_s = NAN;
    memset(r, 0, sizeof(*r));
    r->o = o;
    r->ls = ls;
    r->rows = rows;
    r->pts = pts;
    r->res = res;
    r->err = err;
}

/* After the forward pass (and --batch): the estimate, its convergence and
 * the model-fit check. */
static void forward_summary(run_t *r)
{
    hs_replay_result_t *res = r->res;
    res->samples = r->rows->n;
    res->lag_nll[res->lag] = r->nll;
    read_filter(r->filt, res->n_states, &res->est, &res->counters, res->cov);
    res->converged = res->est.converged;
    res->have_adapt = magcal_get_adapt(r->filt, &res->adapt) == MAGCAL_OK;
    model_fit_check(res);
    bound_check(res);
    if (!res->converged) {
        res->converged_at_s = NAN;
    }
}

static int run_store(const hs_replay_opts_t *o, const log_stats_t *ls, const hs_log_t *log, hs_store_t *rows,
                     hs_store_t *pts, FILE *est_csv, hs_replay_result_t *res, FILE *err)
{
    struct timespec t_start, t_end;
    clock_gettime(CLOCK_MONOTONIC, &t_start);
    run_t r;
    run_init(&r, o, ls, rows, pts, res, err);
    int rc = setup(&r, log);
    bwd_t bwd;
    const int have_bwd = rc == 0;
    if (have_bwd) {
        backward_start(&bwd, &r);
    }
    if (rc == 0 && forward_pass(&r, est_csv) != 0) {
        rc = HS_EXIT_INPUT;
    }
    if (rc == 0 && o->batch) {
        rc = batch_pass(&r);
    }
    if (rc != 0) {
        if (have_bwd) {
            (void)backward_finish(&bwd);
        }
        free(r.mem);
        return rc;
    }
    forward_summary(&r);
    const int fin = final_pass(&r);
    const int back = backward_finish(&bwd);
    free(r.mem);
    if (fin != 0 || back != 0) {
        fprintf(err, "replay: reading back the rows of the log failed (temporary file)\n");
        return HS_EXIT_INPUT;
    }
    hs_replay_verdicts(res);
    clock_gettime(CLOCK_MONOTONIC, &t_end);
    res->run_time_s = (double)(t_end.tv_sec - t_start.tv_sec) + 1e-9 * (double)(t_end.tv_nsec - t_start.tv_nsec);
    return 0;
}

/* A lag trial: the forward pass (and --batch) of one lag over its own view
 * of the rows; all the choice needs. */
typedef struct {
    hs_replay_opts_t o;
    run_t r;
    hs_store_t rows;
    hs_replay_result_t *res;
    int rc;
    int threaded;
    pthread_t th;
} trial_t;

static void *trial_thread(void *arg)
{
    trial_t *t = arg;
    t->rc = forward_pass(&t->r, NULL) != 0 ? HS_EXIT_INPUT : 0;
    return NULL;
}

static void trial_free(trial_t *t)
{
    free(t->r.mem);
    t->r.mem = NULL;
    hs_store_close(&t->rows);
}

/* What the lag choice keeps of each trial. */
typedef struct {
    double nll[2], llr[2], rms[2];
    unsigned long used[2];
    int misfit[2], conv[2];
    int model9; /* the setup chose the 9-state model: no lag to choose */
} trials_t;

/* The forward pass with each lag over the first n_rows rows (at the same
 * time, unless --batch, whose solve then follows each). 0 or an exit status. */
static int run_trials(const hs_replay_opts_t *o, const log_stats_t *ls, const hs_log_t *log, hs_store_t *rows,
                      size_t n_rows, FILE *err, trials_t *out)
{
    trial_t *t = calloc(2, sizeof(*t));
    hs_replay_result_t *tres = calloc(2, sizeof(*tres)); /* large (covariances): on the heap */
    if (t == NULL || tres == NULL) {
        free(t);
        free(tres);
        fprintf(err, "replay: out of memory\n");
        return HS_EXIT_FILTER;
    }
    memset(out, 0, sizeof(*out));
    int rc = 0;
    for (int lag = 0; lag < 2 && rc == 0; ++lag) {
        t[lag].o = *o;
        t[lag].o.lag = lag;
        t[lag].o.progress = 0;
        t[lag].res = &tres[lag];
        if (hs_store_view(rows, &t[lag].rows) != 0) {
            fprintf(err, "replay: reading back the rows of the log failed (temporary file)\n");
            rc = HS_EXIT_INPUT;
            break;
        }
        t[lag].rows.n = n_rows < rows->n ? n_rows : rows->n;
        run_init(&t[lag].r, &t[lag].o, ls, &t[lag].rows, NULL, &tres[lag], err);
        rc = setup(&t[lag].r, log);
    }
    out->model9 = rc == 0 && tres[0].model == MAGCAL_MODEL_9;
    if (rc == 0 && !out->model9) {
        const int together = !o->batch && pthread_create(&t[1].th, NULL, trial_thread, &t[1]) == 0;
        for (int lag = 0; lag < 2; ++lag) {
            if (lag == 1 && together) {
                pthread_join(t[1].th, NULL);
            } else {
                trial_thread(&t[lag]);
            }
            if (t[lag].rc == 0 && o->batch) {
                t[lag].rc = batch_pass(&t[lag].r);
            }
            if (t[lag].rc != 0) {
                if (lag == 0 && together) {
                    pthread_join(t[1].th, NULL);
                }
                rc = t[lag].rc;
                break;
            }
            forward_summary(&t[lag].r);
            const hs_replay_result_t *tr = &tres[lag];
            out->nll[lag] = tr->lag_nll[lag];
            out->llr[lag] = tr->have_adapt ? (double)tr->adapt.lag_evidence : (double)NAN;
            out->rms[lag] = tr->rms_online;
            out->used[lag] = (unsigned long)tr->counters.used;
            out->misfit[lag] = tr->model_misfit;
            out->conv[lag] = tr->converged;
        }
    }
    trial_free(&t[0]);
    trial_free(&t[1]);
    free(t);
    free(tres);
    return rc;
}

/* No --lag and a model with duties: the lag trials (over a prefix of a long
 * log when that decides), and the whole run with the lag of the higher
 * likelihood (its outputs written). */
static int run_lag_auto(const hs_replay_opts_t *o, const log_stats_t *ls, const hs_log_t *log, hs_store_t *rows,
                        hs_store_t *pts, FILE *est_csv, hs_replay_result_t *res, FILE *err)
{
    trials_t tv;
    size_t n_trial = rows->n > HS_LAG_TRIAL_LONG ? HS_LAG_TRIAL_ROWS : rows->n;
    int rc = run_trials(o, ls, log, rows, n_trial, err, &tv);
    if (rc == 0 && !tv.model9 && n_trial < rows->n && !(fabs(tv.nll[1] - tv.nll[0]) >= HS_LAG_DECISIVE)) {
        n_trial = rows->n; /* not decisive over the prefix: the whole log */
        rc = run_trials(o, ls, log, rows, n_trial, err, &tv);
    }
    if (rc != 0) {
        return rc;
    }
    hs_replay_opts_t oc = *o;
    if (tv.model9) {
        /* no duties: the lag means nothing, one run is the answer */
        oc.lag = 0;
        return run_store(&oc, ls, log, rows, pts, est_csv, res, err);
    }
    oc.lag = tv.nll[1] < tv.nll[0] ? 1 : 0;
    rc = run_store(&oc, ls, log, rows, pts, est_csv, res, err);
    res->lag_auto = 1;
    res->lag_trial_rows = n_trial;
    memcpy(res->lag_nll, tv.nll, sizeof tv.nll);
    memcpy(res->lag_filter_llr, tv.llr, sizeof tv.llr);
    memcpy(res->lag_rms_online, tv.rms, sizeof tv.rms);
    memcpy(res->lag_used, tv.used, sizeof tv.used);
    memcpy(res->lag_misfit, tv.misfit, sizeof tv.misfit);
    memcpy(res->lag_converged, tv.conv, sizeof tv.conv);
    return rc;
}

int hs_replay_run_store(const hs_replay_opts_t *o, const hs_log_t *log, hs_store_t *rows, hs_store_t *pts,
                        FILE *est_csv, hs_replay_result_t *res, FILE *err)
{
    log_stats_t ls;
    scan_log(log, rows, &ls);
    int rc;
    /* the automatic model without varying duties is the 9-state one: no lag to choose */
    const int lag_matters = o->model != MAGCAL_MODEL_9 && (o->model != 0 || ls.duties_vary);
    if (o->lag == HS_LAG_AUTO && lag_matters) {
        rc = run_lag_auto(o, &ls, log, rows, pts, est_csv, res, err);
    } else {
        hs_replay_opts_t oc = *o;
        if (oc.lag == HS_LAG_AUTO) {
            oc.lag = 0;
        }
        rc = run_store(&oc, &ls, log, rows, pts, est_csv, res, err);
    }
    if (rc == 0) {
        print_k_drop(err, "warm start", &res->warm_k_drop);
        print_k_drop(err, "--batch", &res->batch_k_drop);
    }
    return rc;
}

int hs_replay_run(const hs_replay_opts_t *o, const hs_log_t *log, FILE *est_csv, hs_replay_result_t *res,
                  FILE *err)
{
    memset(res, 0, sizeof(*res));
    res->pts = calloc(log->n > 0 ? log->n : 1, sizeof(*res->pts));
    if (res->pts == NULL) {
        fprintf(err, "replay: out of memory\n");
        return HS_EXIT_FILTER;
    }
    hs_store_t rows, pts;
    hs_store_memory(&rows, log->rows, log->n, sizeof(hs_log_row_t));
    hs_store_memory(&pts, res->pts, log->n, sizeof(hs_replay_point_t));
    return hs_replay_run_store(o, log, &rows, &pts, est_csv, res, err);
}
