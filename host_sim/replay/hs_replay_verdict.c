/* SPDX-License-Identifier: Apache-2.0 */
/* hs_replay_verdict: what a replay concludes from its passes: the state
 * names and values, bias and scale along the field, the determination of
 * each parameter, the comparison with a truth file and the Cramer-Rao
 * bound of the log at the truth. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "hs_batch.h"
#include "hs_json.h"
#include "hs_replay.h"
#include "hs_vcrb.h"

#define HS_N_BIAS 3
#define HS_N_D 6
/* the input terms and the misalignment (issue 15), in state order */
#define HS_N_TERM_BITS HS_REPLAY_TERM_KINDS
#define HS_TERM_MISALIGN_INDEX 4
#define HS_DEG_TO_RAD (3.14159265358979323846 / 180.0)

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

/* The term states, 3 per bit in the order of the bits (magcal.h). */
static const unsigned term_bits[HS_N_TERM_BITS] = {MAGCAL_TERM_TEMP_BIAS, MAGCAL_TERM_TEMP_SCALE, MAGCAL_TERM_AUX1,
                                                   MAGCAL_TERM_AUX2, MAGCAL_TERM_MISALIGN};
static const char *const term_state_names[HS_N_TERM_BITS][3] = {{"cb_x", "cb_y", "cb_z"},
                                                                {"cD11", "cD22", "cD33"},
                                                                {"G1_x", "G1_y", "G1_z"},
                                                                {"G2_x", "G2_y", "G2_z"},
                                                                {"m_x", "m_y", "m_z"}};

int hs_replay_n_states(int model, unsigned terms)
{
    int n = model;
    for (int k = 0; k < HS_N_TERM_BITS; ++k) {
        n += (terms & term_bits[k]) ? 3 : 0;
    }
    return n;
}

/* Index (0..3) of the term of state i >= model, -1 for a model state. */
static int term_index(int model, unsigned terms, int i, int *axis)
{
    int j = i - model;
    *axis = 0;
    for (int k = 0; j >= 0 && k < HS_N_TERM_BITS; ++k) {
        if (terms & term_bits[k]) {
            if (j < 3) {
                *axis = j;
                return k;
            }
            j -= 3;
        }
    }
    return -1;
}

unsigned hs_replay_state_term(int model, unsigned terms, int i, int *axis)
{
    const int k = term_index(model, terms, i, axis);
    return k < 0 ? 0u : term_bits[k];
}

const char *hs_replay_param_name(const hs_replay_result_t *res, int i)
{
    if (i < res->model) {
        return hs_replay_state_name(res->model, i);
    }
    int axis;
    const int k = term_index(res->model, res->terms, i, &axis);
    return k < 0 ? "?" : term_state_names[k][axis];
}

unsigned hs_replay_resolve_terms(const hs_replay_opts_t *o, const hs_log_t *log)
{
    if (o->terms != HS_TERMS_AUTO) {
        return (unsigned)o->terms;
    }
    /* a constant temperature still turns them on: the verdicts then say
     * that the log does not determine them */
    unsigned t = log->have_temp ? (MAGCAL_TERM_TEMP_BIAS | MAGCAL_TERM_TEMP_SCALE) : 0u;
    t |= log->have_aux[0] ? MAGCAL_TERM_AUX1 : 0u;
    t |= log->have_aux[1] ? MAGCAL_TERM_AUX2 : 0u;
    return t;
}

unsigned hs_replay_resolve_all_terms(const hs_replay_opts_t *o, const hs_log_t *log)
{
    /* the misalignment with the attitude columns, whatever --terms says */
    return hs_replay_resolve_terms(o, log) | (log->have_att ? MAGCAL_TERM_MISALIGN : 0u);
}

int hs_replay_check_terms(const hs_replay_opts_t *o, const hs_log_t *log, FILE *err)
{
    const unsigned t = hs_replay_resolve_terms(o, log);
    const struct {
        unsigned bits;
        int have;
        hs_col_t col;
    } need[3] = {{MAGCAL_TERM_TEMP_BIAS | MAGCAL_TERM_TEMP_SCALE, log->have_temp, HS_COL_TEMP},
                 {MAGCAL_TERM_AUX1, log->have_aux[0], HS_COL_AUX1},
                 {MAGCAL_TERM_AUX2, log->have_aux[1], HS_COL_AUX2}};
    for (int k = 0; k < 3; ++k) {
        if ((t & need[k].bits) != 0 && !need[k].have) {
            const char *name = o->log.names[need[k].col];
            fprintf(err, "replay: %s: --terms asks for a column '%s' that the log does not have (--map %s=COL, "
                         "or --terms without it)\n",
                    o->log_path, name != NULL ? name : hs_log_column_name(need[k].col),
                    hs_log_column_name(need[k].col));
            return -1;
        }
    }
    return 0;
}

double hs_replay_rms(double sum_sq, size_t n)
{
    return n > 0 ? sqrt(sum_sq / (double)n) : (double)NAN;
}

/* Row and column in K of K state k (k = 0.. after b and D). */
static void k_index(int model, int k, int *r, int *c)
{
    *r = (model == MAGCAL_MODEL_12) ? k : k / 3;
    *c = (model == MAGCAL_MODEL_12) ? k : k % 3;
}

/* Value and sigma of term state (k, axis) of an estimate. */
static double term_value(const magcal_estimate_t *e, int k, int axis, double *sigma)
{
    switch (k) {
    case 0:
        *sigma = (double)e->temp_bias_sigma_nT_C[axis];
        return (double)e->temp_bias_nT_C[axis];
    case 1:
        *sigma = (double)e->temp_D_sigma_C[axis];
        return (double)e->temp_D_C[axis];
    case HS_TERM_MISALIGN_INDEX:
        *sigma = (double)e->misalign_sigma_rad[axis];
        return (double)e->misalign_rad[axis];
    default:
        *sigma = (double)e->aux_G_sigma_nT[k - 2][axis];
        return (double)e->aux_G_nT[k - 2][axis];
    }
}

double hs_replay_state_value(const magcal_estimate_t *e, int model, int i, double *sigma)
{
    if (i >= model) {
        int axis;
        const int k = term_index(model, e->terms, i, &axis);
        *sigma = NAN;
        return k < 0 ? (double)NAN : term_value(e, k, axis, sigma);
    }
    if (i < HS_N_BIAS) {
        *sigma = (double)e->bias_sigma_nT[i];
        return (double)e->bias_nT[i];
    }
    if (i < HS_N_BIAS + HS_N_D) {
        *sigma = (double)e->D_sigma[i - HS_N_BIAS];
        return (double)e->D[i - HS_N_BIAS];
    }
    int r, c;
    k_index(model, i - HS_N_BIAS - HS_N_D, &r, &c);
    *sigma = (double)e->K_sigma_nT[r][c];
    return (double)e->K_nT[r][c];
}

double hs_replay_state_prior(const magcal_config_t *cfg, int model, int i, double *sigma)
{
    if (i >= model) {
        int axis;
        const magcal_terms_config_t *a = &cfg->aux;
        const int k = term_index(model, a->terms, i, &axis);
        if (k == 0) {
            *sigma = (double)a->init_temp_bias_sigma_nT_C;
            return (double)a->init_temp_bias_nT_C[axis];
        }
        if (k == 1) {
            *sigma = (double)a->init_temp_D_sigma_C;
            return (double)a->init_temp_D_C[axis];
        }
        if (k == HS_TERM_MISALIGN_INDEX) {
            *sigma = (double)a->init_misalign_sigma_rad;
            return (double)a->init_misalign_rad[axis];
        }
        *sigma = k < 0 ? (double)NAN : (double)a->init_aux_G_sigma_nT;
        return k < 0 ? (double)NAN : (double)a->init_aux_G_nT[k - 2][axis];
    }
    if (i < HS_N_BIAS) {
        *sigma = (double)cfg->init_bias_sigma_nT;
        return (double)cfg->init_bias_nT[i];
    }
    if (i < HS_N_BIAS + HS_N_D) {
        *sigma = (double)cfg->init_d_sigma;
        return (double)cfg->init_D[i - HS_N_BIAS];
    }
    int r, c;
    k_index(model, i - HS_N_BIAS - HS_N_D, &r, &c);
    *sigma = (double)cfg->init_k_sigma_nT;
    return (double)cfg->init_K_nT[r][c];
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

/* Bias and scale along the mean field direction, forward and backward. */
static void along_field_verdict(hs_replay_result_t *res)
{
    along_field(&res->est, res->cov, res->model, res->mean_dir, &res->bias_along_nT, &res->bias_along_sigma_nT,
                &res->scale_along, &res->scale_along_sigma);
    along_field(&res->bwd_est, res->bwd_cov, res->model, res->mean_dir, &res->bwd_bias_along_nT,
                &res->bwd_bias_along_sigma_nT, &res->bwd_scale_along, &res->bwd_scale_along_sigma);
    /* after bias jumps the backward run ends at the start of the log with
     * the bias before them: their disagreement is the jump, not a doubt */
    const int skip = res->bias_cmp_skipped;
    res->along_bias_determined =
        (skip || agree(res->bias_along_nT, res->bias_along_sigma_nT, res->bwd_bias_along_nT, res->bwd_bias_along_sigma_nT)) &&
        res->bias_along_sigma_nT < HS_DET_NONE_RATIO * (double)res->cfg.init_bias_sigma_nT &&
        (skip || res->bwd_bias_along_sigma_nT < HS_DET_NONE_RATIO * (double)res->cfg.init_bias_sigma_nT);
    res->along_scale_determined =
        agree(res->scale_along, res->scale_along_sigma, res->bwd_scale_along, res->bwd_scale_along_sigma) &&
        res->scale_along_sigma < HS_DET_NONE_RATIO * (double)res->cfg.init_d_sigma &&
        res->bwd_scale_along_sigma < HS_DET_NONE_RATIO * (double)res->cfg.init_d_sigma;
}

/* Determination: a parameter is not determined when its sigma stays
 * comparable to the prior, when the forward and backward runs disagree
 * beyond their combined sigma, or when it left the plausible range. */
static void parameter_verdicts(hs_replay_result_t *res)
{
    for (int i = 0; i < res->n_states; ++i) {
        double prior_sigma, sf, sb;
        double x0 = hs_replay_state_prior(&res->cfg, res->model, i, &prior_sigma);
        double xf = hs_replay_state_value(&res->est, res->model, i, &sf);
        double xb = hs_replay_state_value(&res->bwd_est, res->model, i, &sb);
        double r = sf / prior_sigma;
        double comb = sqrt(sf * sf + sb * sb);
        res->sigma_ratio[i] = r;
        res->fwd_bwd_z[i] = comb > 0 ? fabs(xf - xb) / comb : 0.0;
        res->prior_z[i] = fabs(xf - x0) / prior_sigma;
        res->bwd_sigma_ratio[i] = sb / prior_sigma;
        /* agreement with a run that learnt nothing confirms nothing */
        res->inconsistent[i] = res->fwd_bwd_z[i] > HS_DET_FWD_BWD_Z || res->bwd_sigma_ratio[i] > HS_DET_NONE_RATIO;
        if (i < 3 && res->bias_cmp_skipped) {
            res->inconsistent[i] = 0; /* the bias before the jumps: see along_field_verdict */
        }
        res->implausible[i] = res->prior_z[i] > HS_DET_PRIOR_Z;
        int axis;
        const unsigned term = hs_replay_state_term(res->model, res->terms, i, &axis);
        res->flat_input[i] = (term & (MAGCAL_TERM_TEMP_BIAS | MAGCAL_TERM_TEMP_SCALE)) != 0u &&
                             !(res->temp_sd_C > HS_DET_TEMP_SD_C);
        res->det[i] = (r > HS_DET_NONE_RATIO || res->inconsistent[i] || res->implausible[i] || res->flat_input[i])
                          ? HS_DET_NONE
                      : (r > HS_DET_WEAK_RATIO)                                                ? HS_DET_WEAK
                                                                                               : HS_DET_GOOD;
    }
}

void hs_replay_verdicts(hs_replay_result_t *res)
{
    res->bias_cmp_skipped = res->have_adapt && res->adapt.jumps > 0;
    along_field_verdict(res);
    parameter_verdicts(res);
    if (res->counters.used == 0) {
        /* no evidence, no verdict: whatever the sigmas say, the log taught
         * the filter nothing */
        res->along_bias_determined = 0;
        res->along_scale_determined = 0;
        for (int i = 0; i < res->n_states; ++i) {
            res->det[i] = HS_DET_NONE;
        }
    }
    /* a term is as determined as the worst of its three states */
    for (int k = 0; k < HS_N_TERM_BITS; ++k) {
        res->term_det[k] = HS_DET_GOOD;
    }
    for (int i = res->model; i < res->n_states; ++i) {
        int axis;
        const int k = term_index(res->model, res->terms, i, &axis);
        if (k >= 0 && (int)res->det[i] > res->term_det[k]) {
            res->term_det[k] = (int)res->det[i];
        }
    }
}

/* The truth of the terms: the temperature coefficients and the couplings
 * of the auxiliary channels (zero where the truth has none). */
typedef struct {
    double ref_C;                    /* T0 of the truth, NAN without a temperature */
    double coef[HS_N_TERM_BITS][3];  /* c_b, c_D, G1, G2, the misalignment (rad) */
} truth_terms_t;

/* Numbers of key inside the object that starts at the first '{' after from. */
static void object_numbers(const char *from, const char *key, double *out, int n)
{
    const char *brace = from != NULL ? strchr(from, '{') : NULL;
    if (brace == NULL || hs_json_numbers(brace, key, out, n) != n) {
        memset(out, 0, (size_t)n * sizeof(*out));
    }
}

static void truth_terms(const char *text, truth_terms_t *tt)
{
    memset(tt, 0, sizeof(*tt));
    tt->ref_C = hs_json_sub(text, "temperature", "ref_C");
    const char *temp = strstr(text, "\"temperature\":");
    if (temp != NULL) {
        object_numbers(temp, "bias_coef_nT_per_C", tt->coef[0], 3);
        object_numbers(temp, "D_coef_per_C", tt->coef[1], 3);
    }
    static const char *const column[2] = {"{\"column\": \"aux1\"", "{\"column\": \"aux2\""};
    for (int j = 0; j < 2; ++j) {
        object_numbers(strstr(text, column[j]), "G_nT_per_A", tt->coef[2 + j], 3);
    }
    double deg[3];
    if (hs_json_numbers(text, "misalignment_deg", deg, 3) == 3) {
        for (int i = 0; i < 3; ++i) {
            tt->coef[HS_TERM_MISALIGN_INDEX][i] = deg[i] * HS_DEG_TO_RAD;
        }
    }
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
    truth_terms_t tt;
    truth_terms(text, &tt);
    /* with temperature terms the bias is b0 at T0 (bias_final_nT holds the
     * terms of the last sample), moved to the T0 of the run */
    const int temp_on = (res->terms & (MAGCAL_TERM_TEMP_BIAS | MAGCAL_TERM_TEMP_SCALE)) != 0;
    int ok = ((!temp_on && hs_json_numbers(text, "bias_final_nT", b, 3) == 3) ||
              hs_json_numbers(text, "bias_nT", b, 3) == 3) &&
             hs_json_numbers(text, "D", D, 6) == 6;
    /* without them, a constant calibration of a temperature log is compared
     * with b0 and D0 at the log's mean true temperature */
    const double t_mean = hs_json_sub(text, "temperature", "true_mean_C");
    if (ok && !temp_on && isfinite(tt.ref_C) && isfinite(t_mean)) {
        ok = hs_json_numbers(text, "bias_nT", b, 3) == 3;
    }
    if (ok && isfinite(tt.ref_C) && (temp_on || isfinite(t_mean))) {
        const double dt = (temp_on ? res->temp_ref_C : t_mean) - tt.ref_C;
        for (int i = 0; i < 3; ++i) {
            b[i] += tt.coef[0][i] * dt;
            D[i] += tt.coef[1][i] * dt;
        }
    }
    if (hs_json_numbers(text, "K_nT", K, 9) != 9) {
        memset(K, 0, sizeof K);
    }
    res->truth_floor_nT = NAN;
    if (hs_json_numbers(text, "noise_floor_nT", &res->truth_floor_nT, 1) != 1) {
        res->truth_floor_nT = NAN;
    }
    /* the vector residual's floor with the true sensor noise (issue 15) */
    double noise[3];
    res->truth_noise_nT[0] = res->truth_noise_nT[1] = res->truth_noise_nT[2] = NAN;
    if ((res->terms & MAGCAL_TERM_MISALIGN) != 0u && hs_json_numbers(text, "noise_nT", noise, 3) == 3) {
        for (int i = 0; i < 3; ++i) {
            res->vec_floor[i] = sqrt(noise[i] * noise[i] + res->vec_att_var[i]);
            res->truth_noise_nT[i] = noise[i];
        }
    }
    free(text);
    if (!ok) {
        fprintf(err, "replay: --truth %s: no bias_nT and D arrays (not a truth file?)\n", path);
        return -1;
    }
    res->have_truth = 1;
    res->truth_beyond = 0;
    for (int i = 0; i < res->n_states; ++i) {
        double t;
        int axis;
        const int k_term = term_index(res->model, res->terms, i, &axis);
        if (k_term >= 0) {
            t = tt.coef[k_term][axis];
        } else if (i < HS_N_BIAS) {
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

static void bound_vector(hs_store_t *rows, hs_replay_result_t *res, const double *noise, double *sigma_out);

void hs_replay_bound(const hs_replay_opts_t *o, hs_store_t *rows, hs_replay_result_t *res)
{
    /* the bound of this log at the truth, with the filter's noise model
     * and the lag the run used (res->lag: --lag, or the one chosen) */
    (void)o;
    const int n = res->n_states;
    hs_crb_model_t m;
    memset(&m, 0, sizeof m);
    m.model = res->model;
    for (int i = 0; i < 3; ++i) {
        m.noise_nT[i] = (double)res->cfg.sensor_noise_nT[i];
    }
    m.ref_sigma_nT = (double)res->cfg.ref_sigma_nT;
    m.ref_sigma_rel = (double)res->cfg.ref_sigma_rel;
    m.terms = res->terms;
    m.temp_ref_C = isfinite(res->temp_ref_C) ? res->temp_ref_C : 0.0; /* NAN without temperature terms */
    double j[HS_CRB_MAX_N * HS_CRB_MAX_N];
    res->have_crb = 0;
    if (!res->have_truth || res->model < MAGCAL_MODEL_9 || n > HS_CRB_MAX_N) {
        return;
    }
    if ((res->terms & MAGCAL_TERM_MISALIGN) != 0u) {
        bound_vector(rows, res, NULL, res->crb_sigma);
        res->have_crb_true = 0;
        if (isfinite(res->truth_noise_nT[0])) {
            /* the bound of the data as generated: the truth's sensor noise, an exact reference */
            const int saved = res->have_crb;
            bound_vector(rows, res, res->truth_noise_nT, res->crb_true_sigma);
            res->have_crb_true = res->have_crb;
            res->have_crb = saved;
        }
        return;
    }
    memset(j, 0, sizeof j);
    /* rows with a missing reading count for nothing; with lag 1 the duty
     * of the previous row acted (model 9: duties ignored) */
    double prev_duty[3] = {0, 0, 0};
    for (size_t k = 0; k < rows->n; ++k) {
        const hs_log_row_t *row = hs_store_get(rows, k);
        if (row == NULL) {
            return;
        }
        hs_crb_sample_t c;
        memcpy(c.b_nT, row->b_nT, sizeof c.b_nT);
        c.href_nT = row->href_nT;
        c.href_sigma_nT = row->href_sigma_nT;
        c.temp_C = row->temp_C;
        c.aux[0] = row->aux[0];
        c.aux[1] = row->aux[1];
        const int input_missing = ((res->terms & (MAGCAL_TERM_TEMP_BIAS | MAGCAL_TERM_TEMP_SCALE)) && isnan(c.temp_C)) ||
                                  ((res->terms & MAGCAL_TERM_AUX1) && isnan(c.aux[0])) ||
                                  ((res->terms & MAGCAL_TERM_AUX2) && isnan(c.aux[1]));
        if (res->model == MAGCAL_MODEL_9) {
            memset(c.u_eff, 0, sizeof c.u_eff);
        } else {
            memcpy(c.u_eff, res->lag == 1 ? prev_duty : row->duty, sizeof c.u_eff);
        }
        memcpy(prev_duty, row->duty, sizeof prev_duty);
        if (!input_missing && (res->model == MAGCAL_MODEL_9 || res->lag != 1 || k > 0)) {
            (void)hs_crb_fisher_add(&m, res->truth, &c, j);
        }
    }
    res->have_crb = hs_crb_bound_observable(j, n, res->crb_sigma, NULL) == 0;
}

/* The bound with the misalignment (issue 15): the vector information of
 * the rows with an attitude, the magnitude information of the others
 * (hs_vcrb.h), with the filter's noise model (the reference error on each
 * component too, as its vector update has it). */
static void bound_vector(hs_store_t *rows, hs_replay_result_t *res, const double *noise, double *sigma_out)
{
    const int n = res->n_states;
    hs_vcrb_model_t m;
    memset(&m, 0, sizeof m);
    m.mag.model = res->model;
    for (int i = 0; i < 3; ++i) {
        m.mag.noise_nT[i] = noise != NULL ? noise[i] : (double)res->cfg.sensor_noise_nT[i];
    }
    /* with the truth's noise the reference is exact (href_sigma_nT of the rows then counts) */
    m.mag.ref_sigma_nT = noise != NULL ? 0.0 : (double)res->cfg.ref_sigma_nT;
    m.mag.ref_sigma_rel = noise != NULL ? 0.0 : (double)res->cfg.ref_sigma_rel;
    m.mag.terms = res->terms & MAGCAL_TERMS_ALL;
    m.mag.temp_ref_C = isfinite(res->temp_ref_C) ? res->temp_ref_C : 0.0;
    m.misalign = 1;
    m.vec_ref = 1;
    static double j[HS_CRB_MAX_N * HS_CRB_MAX_N];
    if (hs_vcrb_states(&m) != n) {
        return;
    }
    memset(j, 0, sizeof j);
    double prev_duty[3] = {0, 0, 0};
    for (size_t k = 0; k < rows->n; ++k) {
        const hs_log_row_t *row = hs_store_get(rows, k);
        if (row == NULL) {
            return;
        }
        hs_vcrb_sample_t c;
        memset(&c, 0, sizeof c);
        memcpy(c.mag.b_nT, row->b_nT, sizeof c.mag.b_nT);
        c.mag.href_nT = row->href_nT;
        c.mag.href_sigma_nT = row->href_sigma_nT;
        c.mag.temp_C = row->temp_C;
        c.mag.aux[0] = row->aux[0];
        c.mag.aux[1] = row->aux[1];
        memcpy(c.q, row->q_att, sizeof c.q);
        memcpy(c.att_sigma_rad, row->att_sigma_rad, sizeof c.att_sigma_rad);
        memcpy(c.h_ref_nT, row->h_vec_nT, sizeof c.h_ref_nT);
        if (res->model != MAGCAL_MODEL_9) {
            memcpy(c.mag.u_eff, res->lag == 1 ? prev_duty : row->duty, sizeof c.mag.u_eff);
        }
        memcpy(prev_duty, row->duty, sizeof prev_duty);
        if (res->model == MAGCAL_MODEL_9 || res->lag != 1 || k > 0) {
            (void)hs_vcrb_fisher_add(&m, res->truth, &c, j);
        }
    }
    res->have_crb = hs_crb_bound_observable(j, n, sigma_out, NULL) == 0;
}
