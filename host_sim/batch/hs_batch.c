/* SPDX-License-Identifier: Apache-2.0 */
/* hs_batch: Fisher information / Cramer-Rao bound and the batch solver
 * over samples in memory (see hs_batch.h). */
#include "hs_batch.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#define HS_N_BIAS 3
#define HS_IDX_D 3
#define HS_IDX_K 9
/* Term bits in state order (magcal.h): c_b, c_D, G1, G2. */
#define HS_N_TERMS 4
#define HS_TERM_STATES 3

static const unsigned hs_term_bit[HS_N_TERMS] = {MAGCAL_TERM_TEMP_BIAS, MAGCAL_TERM_TEMP_SCALE, MAGCAL_TERM_AUX1,
                                                 MAGCAL_TERM_AUX2};

int hs_crb_states(const hs_crb_model_t *m)
{
    if (m->model != 9 && m->model != 12 && m->model != 18) {
        return -1;
    }
    if ((m->terms & ~(unsigned)MAGCAL_TERMS_ALL) != 0u) {
        return -1;
    }
    int n = m->model;
    for (int t = 0; t < HS_N_TERMS; ++t) {
        if ((m->terms & hs_term_bit[t]) != 0u) {
            n += HS_TERM_STATES;
        }
    }
    return n;
}

int hs_crb_pack_terms(unsigned terms, const double temp_bias_nT_C[3], const double temp_d_C[3],
                      const double aux_g[2][3], double *x_terms)
{
    const double *src[HS_N_TERMS] = {temp_bias_nT_C, temp_d_C, aux_g[0], aux_g[1]};
    int k = 0;
    for (int t = 0; t < HS_N_TERMS; ++t) {
        if ((terms & hs_term_bit[t]) != 0u) {
            for (int i = 0; i < HS_TERM_STATES; ++i) {
                x_terms[k++] = src[t][i];
            }
        }
    }
    return k;
}

void hs_crb_pack_state(int model, const double bias_nT[3], const double d[6], const double k_nT[3][3],
                       double *x)
{
    for (int i = 0; i < 3; ++i) {
        x[i] = bias_nT[i];
    }
    for (int i = 0; i < 6; ++i) {
        x[HS_IDX_D + i] = d[i];
    }
    if (model == 12) {
        for (int i = 0; i < 3; ++i) {
            x[HS_IDX_K + i] = k_nT[i][i];
        }
    } else if (model == 18) {
        for (int i = 0; i < 9; ++i) {
            x[HS_IDX_K + i] = k_nT[i / 3][i % 3];
        }
    }
}

/* The inputs of the terms for one sample: the multiplier of each term's
 * three states in y (T - T0 for c_b and c_D, a_j for G_j), and the index of
 * each enabled term's first state (-1 if not enabled). */
typedef struct {
    double in[HS_N_TERMS];
    int idx[HS_N_TERMS];
} hs_term_inputs_t;

static void term_inputs(const hs_crb_model_t *m, const hs_crb_sample_t *s, hs_term_inputs_t *ti)
{
    const double dt = s->temp_C - m->temp_ref_C;
    ti->in[0] = dt;
    ti->in[1] = dt;
    ti->in[2] = s->aux[0];
    ti->in[3] = s->aux[1];
    int next = m->model;
    for (int t = 0; t < HS_N_TERMS; ++t) {
        ti->idx[t] = -1;
        if ((m->terms & hs_term_bit[t]) != 0u) {
            ti->idx[t] = next;
            next += HS_TERM_STATES;
        }
    }
}

/* y = (I + D + diag(c_D) (T - T0)) B - b - c_b (T - T0) - K u - G1 a1 - G2 a2 at x. */
static void corrected(const hs_crb_model_t *m, const double *x, const hs_crb_sample_t *s, double y[3])
{
    const int model = m->model;
    const double *d = &x[HS_IDX_D];
    const double *b = s->b_nT, *u = s->u_eff;
    y[0] = b[0] + d[0] * b[0] + d[3] * b[1] + d[4] * b[2] - x[0];
    y[1] = b[1] + d[3] * b[0] + d[1] * b[1] + d[5] * b[2] - x[1];
    y[2] = b[2] + d[4] * b[0] + d[5] * b[1] + d[2] * b[2] - x[2];
    if (model == 12) {
        for (int i = 0; i < 3; ++i) {
            y[i] -= x[HS_IDX_K + i] * u[i];
        }
    } else if (model == 18) {
        for (int i = 0; i < 3; ++i) {
            y[i] -= x[HS_IDX_K + 3 * i] * u[0] + x[HS_IDX_K + 3 * i + 1] * u[1] + x[HS_IDX_K + 3 * i + 2] * u[2];
        }
    }
    if (m->terms == 0u) {
        return;
    }
    hs_term_inputs_t ti;
    term_inputs(m, s, &ti);
    for (int t = 0; t < HS_N_TERMS; ++t) {
        if (ti.idx[t] < 0) {
            continue;
        }
        for (int i = 0; i < 3; ++i) {
            const double c = x[ti.idx[t] + i] * ti.in[t];
            /* c_D scales the reading; the others add to the bias */
            y[i] += (t == 1) ? c * b[i] : -c;
        }
    }
}

int hs_crb_row(const hs_crb_model_t *m, const double *x, const hs_crb_sample_t *s, double *grad, double *r_var)
{
    double y[3];
    corrected(m, x, s, y);
    const double yy = y[0] * y[0] + y[1] * y[1] + y[2] * y[2];
    if (!(yy > 0.0) || !isfinite(yy)) {
        return -1;
    }
    const double yn = sqrt(yy);
    const double e[3] = {y[0] / yn, y[1] / yn, y[2] / yn};
    const double *b = s->b_nT;
    /* dh/db_i = -yhat_i */
    for (int i = 0; i < 3; ++i) {
        grad[i] = -e[i];
    }
    /* dh/dD_ii = yhat_i B_i; dh/dD_pq = yhat_p B_q + yhat_q B_p */
    grad[HS_IDX_D + 0] = e[0] * b[0];
    grad[HS_IDX_D + 1] = e[1] * b[1];
    grad[HS_IDX_D + 2] = e[2] * b[2];
    grad[HS_IDX_D + 3] = e[0] * b[1] + e[1] * b[0];
    grad[HS_IDX_D + 4] = e[0] * b[2] + e[2] * b[0];
    grad[HS_IDX_D + 5] = e[1] * b[2] + e[2] * b[1];
    /* dh/dK_ij = -yhat_i u_j */
    if (m->model == 12) {
        for (int i = 0; i < 3; ++i) {
            grad[HS_IDX_K + i] = -e[i] * s->u_eff[i];
        }
    } else if (m->model == 18) {
        for (int i = 0; i < 3; ++i) {
            for (int j = 0; j < 3; ++j) {
                grad[HS_IDX_K + 3 * i + j] = -e[i] * s->u_eff[j];
            }
        }
    }
    /* dh/dc_b_i = -yhat_i (T - T0), dh/dc_D_i = yhat_i B_i (T - T0), dh/dG_ji = -yhat_i a_j */
    if (m->terms != 0u) {
        hs_term_inputs_t ti;
        term_inputs(m, s, &ti);
        for (int t = 0; t < HS_N_TERMS; ++t) {
            if (ti.idx[t] < 0) {
                continue;
            }
            for (int i = 0; i < 3; ++i) {
                grad[ti.idx[t] + i] = (t == 1) ? e[i] * b[i] * ti.in[t] : -e[i] * ti.in[t];
            }
        }
    }
    /* R = yhat^T Sigma yhat + s_ref^2 + (rel |H|)^2 */
    const double sref = s->href_sigma_nT > 0.0 ? s->href_sigma_nT : m->ref_sigma_nT;
    const double srel = m->ref_sigma_rel * s->href_nT;
    double r = sref * sref + srel * srel;
    for (int i = 0; i < 3; ++i) {
        r += e[i] * e[i] * m->noise_nT[i] * m->noise_nT[i];
    }
    *r_var = r;
    return r > 0.0 ? 0 : -1;
}

/* Every value the bound reads is finite (the inputs only of enabled terms). */
static int sample_finite(const hs_crb_model_t *m, const hs_crb_sample_t *s)
{
    for (int i = 0; i < 3; ++i) {
        if (!isfinite(s->b_nT[i]) || !isfinite(s->u_eff[i])) {
            return 0;
        }
    }
    const unsigned temp = (unsigned)MAGCAL_TERM_TEMP_BIAS | (unsigned)MAGCAL_TERM_TEMP_SCALE;
    if ((m->terms & temp) != 0u && !isfinite(s->temp_C)) {
        return 0;
    }
    if (((m->terms & MAGCAL_TERM_AUX1) != 0u && !isfinite(s->aux[0])) ||
        ((m->terms & MAGCAL_TERM_AUX2) != 0u && !isfinite(s->aux[1]))) {
        return 0;
    }
    return isfinite(s->href_nT) && isfinite(s->href_sigma_nT);
}

int hs_crb_corrected(const hs_crb_model_t *m, const double *x, const hs_crb_sample_t *s, double y[3], double *dy,
                     int stride)
{
    const int n = hs_crb_states(m);
    if (n < 0 || stride < n) {
        return -1;
    }
    corrected(m, x, s, y);
    if (dy == NULL) {
        return 0;
    }
    const double *b = s->b_nT, *u = s->u_eff;
    for (int i = 0; i < 3; ++i) {
        memset(&dy[i * stride], 0, (size_t)n * sizeof(double));
    }
    /* dy/db_i = -e_i; dy/dD_ii = B_i e_i; dy/dD_pq = B_q e_p + B_p e_q */
    static const int pq[3][2] = {{0, 1}, {0, 2}, {1, 2}};
    for (int i = 0; i < 3; ++i) {
        dy[i * stride + i] = -1.0;
        dy[i * stride + HS_IDX_D + i] = b[i];
    }
    for (int k = 0; k < 3; ++k) {
        const int p = pq[k][0], q = pq[k][1];
        dy[p * stride + HS_IDX_D + 3 + k] = b[q];
        dy[q * stride + HS_IDX_D + 3 + k] = b[p];
    }
    /* dy/dK_ij = -u_j e_i (model 12: the diagonal only) */
    for (int i = 0; i < 3; ++i) {
        if (m->model == 12) {
            dy[i * stride + HS_IDX_K + i] = -u[i];
        } else if (m->model == 18) {
            for (int j = 0; j < 3; ++j) {
                dy[i * stride + HS_IDX_K + 3 * i + j] = -u[j];
            }
        }
    }
    /* dy/dc_b_i = -(T - T0) e_i, dy/dc_D_i = (T - T0) B_i e_i, dy/dG_ji = -a_j e_i */
    if (m->terms != 0u) {
        hs_term_inputs_t ti;
        term_inputs(m, s, &ti);
        for (int t = 0; t < HS_N_TERMS; ++t) {
            if (ti.idx[t] < 0) {
                continue;
            }
            for (int i = 0; i < 3; ++i) {
                dy[i * stride + ti.idx[t] + i] = (t == 1) ? b[i] * ti.in[t] : -ti.in[t];
            }
        }
    }
    return 0;
}

int hs_crb_sample_finite(const hs_crb_model_t *m, const hs_crb_sample_t *s)
{
    return sample_finite(m, s);
}

int hs_crb_fisher_add(const hs_crb_model_t *m, const double *x, const hs_crb_sample_t *s, double *j)
{
    const int n = hs_crb_states(m);
    double g[HS_CRB_MAX_N], r;
    if (n < 0 || !sample_finite(m, s) || hs_crb_row(m, x, s, g, &r) != 0) {
        return 0;
    }
    for (int i = 0; i < n; ++i) {
        const double gi = g[i] / r;
        for (int k = 0; k < n; ++k) {
            j[i * n + k] += gi * g[k];
        }
    }
    return 1;
}

int hs_crb_fisher(const hs_crb_model_t *m, const double *x, const hs_crb_sample_t *s, size_t n_samples,
                  double *j_out, size_t *used)
{
    const int n = hs_crb_states(m);
    if (n < 0) {
        return -1;
    }
    memset(j_out, 0, (size_t)(n * n) * sizeof(double));
    size_t cnt = 0;
    for (size_t k = 0; k < n_samples; ++k) {
        cnt += (size_t)hs_crb_fisher_add(m, x, &s[k], j_out);
    }
    if (used != NULL) {
        *used = cnt;
    }
    return 0;
}

int hs_crb_bound(const double *j, int n, double *cov_out, double *sigma_out)
{
    /* Cholesky J = L L^T (row-major L), then columns of J^-1. */
    double l[HS_CRB_MAX_N * HS_CRB_MAX_N];
    if (n <= 0 || n > HS_CRB_MAX_N) {
        return -1;
    }
    memset(l, 0, sizeof l);
    for (int c = 0; c < n; ++c) {
        double d = j[c * n + c];
        for (int k = 0; k < c; ++k) {
            d -= l[c * n + k] * l[c * n + k];
        }
        if (!(d > 0.0) || !isfinite(d)) {
            return -1;
        }
        l[c * n + c] = sqrt(d);
        for (int r = c + 1; r < n; ++r) {
            double s = j[r * n + c];
            for (int k = 0; k < c; ++k) {
                s -= l[r * n + k] * l[c * n + k];
            }
            l[r * n + c] = s / l[c * n + c];
        }
    }
    double col[HS_CRB_MAX_N];
    for (int c = 0; c < n; ++c) {
        for (int i = 0; i < n; ++i) {
            double s = (i == c) ? 1.0 : 0.0;
            for (int k = 0; k < i; ++k) {
                s -= l[i * n + k] * col[k];
            }
            col[i] = s / l[i * n + i];
        }
        for (int i = n - 1; i >= 0; --i) {
            double s = col[i];
            for (int k = i + 1; k < n; ++k) {
                s -= l[k * n + i] * col[k];
            }
            col[i] = s / l[i * n + i];
        }
        for (int i = 0; i < n; ++i) {
            if (cov_out != NULL) {
                cov_out[i * n + c] = col[i];
            }
            if (i == c && sigma_out != NULL) {
                sigma_out[i] = sqrt(col[i]);
            }
        }
    }
    return 0;
}

int hs_crb_bound_observable(const double *j, int n, double *sigma_out, int *observable)
{
    int idx[HS_CRB_MAX_N], r = 0;
    double jr[HS_CRB_MAX_N * HS_CRB_MAX_N], sr[HS_CRB_MAX_N];
    if (n <= 0 || n > HS_CRB_MAX_N) {
        return -1;
    }
    for (int i = 0; i < n; ++i) {
        const int obs = j[i * n + i] > 0.0;
        if (observable != NULL) {
            observable[i] = obs;
        }
        sigma_out[i] = (double)INFINITY;
        if (obs) {
            idx[r++] = i;
        }
    }
    for (int a = 0; a < r; ++a) {
        for (int b = 0; b < r; ++b) {
            jr[a * r + b] = j[idx[a] * n + idx[b]];
        }
    }
    if (r == 0 || hs_crb_bound(jr, r, NULL, sr) != 0) {
        return -1;
    }
    for (int a = 0; a < r; ++a) {
        sigma_out[idx[a]] = sr[a];
    }
    return 0;
}

/* Residual |y| - |H| of sample k with the calibration x and its variance R
 * (the filter's), with the lag as the batch applies it. 0 if the sample is
 * one the batch accepts, -1 if not. */
typedef struct {
    double prev_u[3];
    int prev_ok;
} hs_lag_t;

static int sample_residual(const magcal_config_t *cfg, const double *x, const magcal_sample_t *s, hs_lag_t *lag,
                           double *res_nT, double *r_var)
{
    const int n = (int)cfg->model;
    double b[3], u[3] = {0, 0, 0}, cur_u[3];
    int ok = isfinite((double)s->href_nT) && s->href_nT >= cfg->href_min_nT && s->href_nT <= cfg->href_max_nT;
    for (int i = 0; i < 3; ++i) {
        b[i] = (double)s->b_nT[i];
        cur_u[i] = (double)s->duty[i];
        ok = ok && isfinite(b[i]) && fabs(b[i]) <= (double)cfg->sensor_range_nT;
    }
    const int cur_ok = isfinite(cur_u[0]) && isfinite(cur_u[1]) && isfinite(cur_u[2]) && fabs(cur_u[0]) <= 1.0 &&
                       fabs(cur_u[1]) <= 1.0 && fabs(cur_u[2]) <= 1.0;
    if (n > 9) {
        if (cfg->duty_lag) {
            ok = ok && lag->prev_ok;
            memcpy(u, lag->prev_u, sizeof u);
        } else {
            ok = ok && cur_ok;
            memcpy(u, cur_u, sizeof u);
        }
    }
    lag->prev_ok = cur_ok;
    memcpy(lag->prev_u, cur_u, sizeof lag->prev_u);
    if (!ok) {
        return -1;
    }
    hs_crb_model_t m = {n,
                        {(double)cfg->sensor_noise_nT[0], (double)cfg->sensor_noise_nT[1],
                         (double)cfg->sensor_noise_nT[2]},
                        (double)cfg->ref_sigma_nT,
                        (double)cfg->ref_sigma_rel,
                        (unsigned)cfg->aux.terms,
                        (double)cfg->aux.temp_ref_C};
    hs_crb_sample_t c;
    memset(&c, 0, sizeof c);
    memcpy(c.b_nT, b, sizeof b);
    memcpy(c.u_eff, u, sizeof u);
    c.href_nT = (double)s->href_nT;
    c.href_sigma_nT = (double)s->href_sigma_nT;
    c.temp_C = (double)s->temp_C;
    c.aux[0] = (double)s->aux[0];
    c.aux[1] = (double)s->aux[1];
    /* as the batch: a missing input of an enabled term drops the sample */
    if (!sample_finite(&m, &c)) {
        return -1;
    }
    double g[HS_CRB_MAX_N];
    if (hs_crb_row(&m, x, &c, g, r_var) != 0) {
        return -1;
    }
    double y[3];
    corrected(&m, x, &c, y);
    *res_nT = sqrt(y[0] * y[0] + y[1] * y[1] + y[2] * y[2]) - c.href_nT;
    return 0;
}

static void calibration_to_x(const magcal_config_t *cfg, const magcal_calibration_t *cal, double *x)
{
    const int n = (int)cfg->model;
    double kd[3][3];
    for (int i = 0; i < 3; ++i) {
        for (int j = 0; j < 3; ++j) {
            kd[i][j] = (double)cal->K_nT[i][j];
        }
    }
    const double bd[3] = {(double)cal->bias_nT[0], (double)cal->bias_nT[1], (double)cal->bias_nT[2]};
    const double dd[6] = {(double)cal->D[0], (double)cal->D[1], (double)cal->D[2],
                          (double)cal->D[3], (double)cal->D[4], (double)cal->D[5]};
    hs_crb_pack_state(n, bd, dd, (const double(*)[3])kd, x);
    double tb[3], td[3], tg[2][3];
    for (int i = 0; i < 3; ++i) {
        tb[i] = (double)cal->temp_bias_nT_C[i];
        td[i] = (double)cal->temp_D_C[i];
        tg[0][i] = (double)cal->aux_G_nT[0][i];
        tg[1][i] = (double)cal->aux_G_nT[1][i];
    }
    (void)hs_crb_pack_terms((unsigned)cfg->aux.terms, tb, td, (const double(*)[3])tg, &x[n]);
}

/* One pass over the source into a fresh accumulator: every sample (pass
 * 0), or without those whose residual with the previous solution x exceeds
 * the filter's gate (res^2 / R > gate_nis). Returns the gated count, or -1. */
static long batch_pass(magcal_batch_t *bt, const magcal_config_t *cfg, hs_sample_source_t *src, int gate,
                       const double *x)
{
    if (src->rewind(src->ctx) != 0) {
        return -1;
    }
    hs_lag_t lag = {{0, 0, 0}, 0};
    long gated = 0;
    magcal_sample_t s;
    int got;
    while ((got = src->next(src->ctx, &s)) == 1) {
        double r, rv;
        if (gate && sample_residual(cfg, x, &s, &lag, &r, &rv) == 0 && r * r > (double)cfg->gate_nis * rv) {
            /* left out, but the duty history of the batch stays in step */
            s.b_nT[0] = (magcal_real_t)NAN;
            gated++;
        }
        (void)magcal_batch_add(bt, &s);
    }
    return got == 0 ? gated : -1;
}

/* RMS of the residual over the samples the batch accepts, at x. */
static int final_residual(const magcal_config_t *cfg, hs_sample_source_t *src, const double *x,
                          hs_batch_result_t *res)
{
    if (src->rewind(src->ctx) != 0) {
        return -1;
    }
    double ss = 0.0;
    hs_lag_t lag = {{0, 0, 0}, 0};
    magcal_sample_t s;
    int got;
    while ((got = src->next(src->ctx, &s)) == 1) {
        double r, rv;
        if (sample_residual(cfg, x, &s, &lag, &r, &rv) != 0) {
            continue;
        }
        ss += r * r;
        res->n_rms++;
    }
    res->rms_final_nT = res->n_rms > 0 ? sqrt(ss / (double)res->n_rms) : (double)NAN;
    return got == 0 ? 0 : -1;
}

int hs_batch_run_source(const magcal_config_t *cfg, const magcal_batch_options_t *opts, hs_sample_source_t *src,
                        hs_batch_result_t *res)
{
    static magcal_batch_t bt; /* 34 kB, 186 kB with the term states compiled in: off the stack */
    const hs_crb_model_t shape = {(int)cfg->model, {0, 0, 0}, 0.0, 0.0, (unsigned)cfg->aux.terms, 0.0};
    const int n = hs_crb_states(&shape);
    magcal_calibration_t cal;
    magcal_real_t cov[HS_CRB_MAX_N * HS_CRB_MAX_N];
    double x[HS_CRB_MAX_N] = {0};
    memset(res, 0, sizeof(*res));
    if (n < 0) {
        res->status = MAGCAL_ERR_CFG_TERMS;
        return -1;
    }
    res->n = n;
    /* Pass 0 uses every sample; passes 1.. re-solve without the gated ones
     * until the gated set no longer changes. */
    long prev_gated = -1;
    for (int pass = 0; pass <= HS_BATCH_GATE_PASSES; ++pass) {
        res->status = magcal_batch_init(&bt, cfg, opts);
        if (res->status != MAGCAL_OK) {
            return -1;
        }
        const long gated = batch_pass(&bt, cfg, src, pass > 0, x);
        if (gated < 0) {
            res->status = MAGCAL_ERR_ARG;
            return -1;
        }
        res->status = magcal_batch_solve(&bt, &cal, cov, (uint32_t)(HS_CRB_MAX_N * HS_CRB_MAX_N));
        (void)magcal_batch_get_info(&bt, &res->info);
        if (res->status != MAGCAL_OK) {
            return -1;
        }
        res->n_gated = (size_t)gated;
        calibration_to_x(cfg, &cal, x);
        if (gated == prev_gated) {
            break;
        }
        prev_gated = gated;
    }
    (void)magcal_batch_get_estimate(&bt, &res->est);
    for (int i = 0; i < n * n; ++i) {
        res->cov[i] = (double)cov[i];
    }
    return final_residual(cfg, src, x, res);
}

/* The samples of an array as a source. */
typedef struct {
    const magcal_sample_t *s;
    size_t n;
    size_t k;
} hs_array_source_t;

static int array_rewind(void *ctx)
{
    ((hs_array_source_t *)ctx)->k = 0;
    return 0;
}

static int array_next(void *ctx, magcal_sample_t *s)
{
    hs_array_source_t *a = ctx;
    if (a->k >= a->n) {
        return 0;
    }
    *s = a->s[a->k++];
    return 1;
}

int hs_batch_run(const magcal_config_t *cfg, const magcal_batch_options_t *opts, const magcal_sample_t *s,
                 size_t n_samples, hs_batch_result_t *res)
{
    hs_array_source_t a = {s, n_samples, 0};
    hs_sample_source_t src = {&a, array_rewind, array_next};
    return hs_batch_run_source(cfg, opts, &src, res);
}
