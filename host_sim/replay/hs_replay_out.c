/* SPDX-License-Identifier: Apache-2.0 */
/* hs_replay_out: the files of a replay: summary.json, estimates.csv and
 * residuals.csv (docs/replay.md, section 3). */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "hs_fmt.h"
#include "hs_json.h"
#include "hs_replay.h"
#include "hs_vec.h"
#include "magcal/magcal_batch.h"

#define HS_N_D 6
#define HS_DEG_PER_RAD 57.29577951308232

static void json_arr(FILE *f, const magcal_real_t *v, int n)
{
    fputc('[', f);
    for (int i = 0; i < n; ++i) {
        if (i) {
            fputs(", ", f);
        }
        hs_json_num(f, (double)v[i]);
    }
    fputc(']', f);
}

/* A 2x3 matrix (the couplings G of aux1, aux2) as an array of rows. */
static void json_mat2x3(FILE *f, const magcal_real_t m[2][3])
{
    fputc('[', f);
    json_arr(f, m[0], 3);
    fputs(", ", f);
    json_arr(f, m[1], 3);
    fputc(']', f);
}

/* A 3x3 matrix as an array of rows. */
static void json_mat3(FILE *f, const magcal_real_t m[3][3])
{
    fputc('[', f);
    for (int i = 0; i < 3; ++i) {
        fprintf(f, i ? ", " : "");
        json_arr(f, m[i], 3);
    }
    fputc(']', f);
}

/* The names of the states whose flag is set, as a JSON array. */
static void json_state_list(FILE *f, const hs_replay_result_t *res, const int *flag)
{
    fputc('[', f);
    int first = 1;
    for (int i = 0; i < res->n_states; ++i) {
        if (flag[i]) {
            fputs(first ? "" : ", ", f);
            hs_json_str(f, hs_replay_param_name(res, i));
            first = 0;
        }
    }
    fputc(']', f);
}

/* A value per state, as a JSON object keyed by the state names. */
static void json_state_map(FILE *f, const hs_replay_result_t *res, const double *v)
{
    fputc('{', f);
    for (int i = 0; i < res->n_states; ++i) {
        fprintf(f, "%s\"%s\": ", i ? ", " : "", hs_replay_param_name(res, i));
        hs_json_num(f, v[i]);
    }
    fputc('}', f);
}

/* Which states have a given verdict. */
static void det_flags(const hs_replay_result_t *res, hs_det_t which, int *flag)
{
    for (int i = 0; i < res->n_states; ++i) {
        flag[i] = res->det[i] == which;
    }
}

/* The log and the counts of samples. */
static void json_counts(FILE *f, const hs_replay_opts_t *o, const hs_log_t *log, const hs_replay_result_t *res)
{
    fprintf(f, "  \"log\": ");
    hs_json_str(f, o->log_path);
    fprintf(f, ",\n  \"options_files\": [");
    for (int i = 0; i < o->n_option_files; ++i) {
        if (i) {
            fputs(", ", f);
        }
        hs_json_str(f, o->option_files[i]);
    }
    fprintf(f, "],\n  \"model\": %d,\n  \"model_auto\": %s,\n  \"lag\": %d,\n", res->model,
            res->model_auto ? "true" : "false", res->lag);
    fprintf(f, "  \"samples\": %zu,\n  \"used\": %lu,\n  \"rejected\": {", res->samples,
            (unsigned long)res->counters.used);
    int first = 1;
    for (int i = 0; i < MAGCAL_REJECT_COUNT; ++i) {
        magcal_status_t st = (magcal_status_t)(MAGCAL_REJ_B_NONFINITE - i);
        const char *name = magcal_status_str(st);
        /* the attitude's refusal only for a log with one (issue 15): a
         * magnitude log's summary keeps its bytes */
        if (strcmp(name, "MAGCAL_UNKNOWN") == 0 || strncmp(name, "MAGCAL_REJ_", strlen("MAGCAL_REJ_")) != 0 ||
            (st == MAGCAL_REJ_ATTITUDE && !log->have_att)) {
            continue;
        }
        fprintf(f, "%s\n    \"%s\": %lu", first ? "" : ",", name, (unsigned long)res->counters.rejected[i]);
        first = 0;
    }
    fprintf(f, "\n  },\n  \"log_lines\": %ld,\n  \"missing_samples\": %zu,\n", log->lines, log->missing);
    fprintf(f, "  \"bad_lines\": {\"total\": %zu", log->bad_total);
    for (int k = 0; k < HS_BAD_COUNT; ++k) {
        fprintf(f, ", \"%s\": %zu", hs_log_bad_key((hs_bad_t)k), log->bad[k]);
    }
    fprintf(f, "},\n");
}

/* The final estimate and its sigmas. */
static void json_estimate(FILE *f, const magcal_estimate_t *e)
{
    fprintf(f, "  \"bias_nT\": ");
    json_arr(f, e->bias_nT, 3);
    fprintf(f, ",\n  \"bias_sigma_nT\": ");
    json_arr(f, e->bias_sigma_nT, 3);
    fprintf(f, ",\n  \"D\": ");
    json_arr(f, e->D, HS_N_D);
    fprintf(f, ",\n  \"D_sigma\": ");
    json_arr(f, e->D_sigma, HS_N_D);
    fprintf(f, ",\n  \"K_nT\": ");
    json_mat3(f, e->K_nT);
    fprintf(f, ",\n  \"K_sigma_nT\": ");
    json_mat3(f, e->K_sigma_nT);
}

/* Residuals, convergence and the gate flags. */
static void json_residuals(FILE *f, const hs_replay_result_t *res)
{
    const char *keys[6] = {"raw", "final", "online", "raw_used", "final_used", "final_all"};
    const double v[6] = {res->rms_raw,      res->rms_final,      res->rms_online,
                         res->rms_raw_used, res->rms_final_used, res->rms_final_all};
    fprintf(f, ",\n  \"residual_rms_nT\": {");
    for (int i = 0; i < 6; ++i) {
        fprintf(f, "%s\"%s\": ", i ? ", " : "", keys[i]);
        hs_json_num(f, v[i]);
    }
    fprintf(f, ", \"valid_samples\": %zu, \"measured_samples\": %zu},\n", res->n_valid, res->n_measured);
    fprintf(f, "  \"converged\": %s,\n  \"converged_at_s\": ", res->converged ? "true" : "false");
    hs_json_num(f, res->converged_at_s);
    fprintf(f, ",\n  \"first_converged_s\": ");
    hs_json_num(f, res->first_converged_s);
    fprintf(f, ",\n  \"flagged_by_final_estimate\": %zu,\n", res->n_flagged_final);
}

/* What the forward filter learnt about its assumptions (magcal_get_adapt). */
static void json_adapt(FILE *f, const hs_replay_result_t *res)
{
    const magcal_adapt_info_t *a = &res->adapt;
    if (!res->have_adapt) {
        fprintf(f, "  \"adapt\": null,\n");
        return;
    }
    double v3[3];
    fprintf(f, "  \"adapt\": {\"bias_jumps\": %lu, \"last_jump_t_s\": ", (unsigned long)a->jumps);
    hs_json_num(f, a->jumps > 0 ? (double)a->last_jump_t_us * 1e-6 : (double)NAN);
    fprintf(f, ", \"late_spikes\": %lu", (unsigned long)a->late_spikes);
    for (int i = 0; i < 3; ++i) {
        v3[i] = (double)a->last_jump_nT[i];
    }
    fprintf(f, ", \"last_jump_nT\": [");
    for (int i = 0; i < 3; ++i) {
        fprintf(f, i ? ", " : "");
        hs_json_num(f, v3[i]);
    }
    fprintf(f, "], \"noise_scale\": ");
    hs_json_num(f, (double)a->noise_scale);
    fprintf(f, ", \"noise_nT\": [");
    for (int i = 0; i < 3; ++i) {
        fprintf(f, i ? ", " : "");
        hs_json_num(f, (double)a->noise_nT[i]);
    }
    fprintf(f, "], \"bias_rw_nT_sqrt_s\": ");
    hs_json_num(f, (double)a->bias_rw_nT_sqrt_s);
    fprintf(f, ", \"bias_drift_nT_h\": [");
    for (int i = 0; i < 3; ++i) {
        fprintf(f, i ? ", " : "");
        hs_json_num(f, (double)a->bias_drift_nT_h[i]);
    }
    fprintf(f, "], \"lag\": %u, \"lag_switches\": %lu, \"lag_evidence_llr\": ", (unsigned)a->lag,
            (unsigned long)a->lag_switches);
    hs_json_num(f, (double)a->lag_evidence);
    fprintf(f, ", \"autocorr\": ");
    hs_json_num(f, (double)a->autocorr);
    fprintf(f, ", \"mismatch\": %lu},\n", (unsigned long)a->mismatch);
}

/* The lag chosen by likelihood (hs_replay_run.c), or forced by --lag. */
static void json_lag_choice(FILE *f, const hs_replay_result_t *res)
{
    if (!res->lag_auto) {
        fprintf(f, "  \"lag_choice\": {\"chosen\": %d, \"forced\": true},\n", res->lag);
        return;
    }
    fprintf(f, "  \"lag_choice\": {\"chosen\": %d, \"forced\": false, \"evidence\": ", res->lag);
    /* log-likelihood of the chosen lag against the other */
    hs_json_num(f, 0.5 * fabs(res->lag_nll[0] - res->lag_nll[1]));
    for (int l = 0; l < 2; ++l) {
        fprintf(f, ", \"lag%d\": {\"minus2_log_likelihood\": ", l);
        hs_json_num(f, res->lag_nll[l]);
        fprintf(f, ", \"filter_lag_evidence_llr\": ");
        hs_json_num(f, res->lag_filter_llr[l]);
        fprintf(f, ", \"residual_online_rms_nT\": ");
        hs_json_num(f, res->lag_rms_online[l]);
        fprintf(f, ", \"used\": %lu, \"converged\": %s, \"model_fits\": %s}", res->lag_used[l],
                res->lag_converged[l] ? "true" : "false", res->lag_misfit[l] ? "false" : "true");
    }
    if (res->lag_trial_rows < res->samples) {
        /* a long log decided over its first rows (hs_replay_run.c) */
        fprintf(f, ", \"trial_rows\": %zu", res->lag_trial_rows);
    }
    fprintf(f, "},\n");
}

/* The model-fit check (hs_replay_run.c). */
static void json_model_fit(FILE *f, const hs_replay_result_t *res)
{
    fprintf(f, "  \"model_fit\": {\"fits\": %s, \"causes\": [", res->model_misfit ? "false" : "true");
    const unsigned bits[4] = {MAGCAL_MISFIT_LAG, MAGCAL_MISFIT_CORRELATED, MAGCAL_MISFIT_NOISE, MAGCAL_MISFIT_ATTITUDE};
    const char *names[4] = {"lag", "correlated", "noise", "attitude"};
    int first = 1;
    for (int i = 0; i < 4; ++i) {
        if (res->misfit_bits & bits[i]) {
            fprintf(f, "%s\"%s\"", first ? "" : ", ", names[i]);
            first = 0;
        }
    }
    fprintf(f, "], \"mismatch_bits_end\": %lu, \"tail_samples\": %zu, \"tail_mismatch_samples\": %zu, "
               "\"lag_evidence_llr\": ",
            res->have_adapt ? (unsigned long)res->adapt.mismatch : 0ul, res->tail_samples, res->tail_mismatch);
    hs_json_num(f, res->have_adapt ? (double)res->adapt.lag_evidence : (double)NAN);
    fprintf(f, ", \"autocorr\": ");
    hs_json_num(f, res->have_adapt ? (double)res->adapt.autocorr : (double)NAN);
    fprintf(f, ", \"noise_scale\": ");
    hs_json_num(f, res->have_adapt ? (double)res->adapt.noise_scale : (double)NAN);
    fprintf(f, ", \"at_bound\": [");
    first = 1;
    for (int i = 0; i < res->model; ++i) {
        if ((res->at_bound >> i) & 1u) {
            fprintf(f, "%s\"%s\"", first ? "" : ", ", hs_replay_state_name(res->model, i));
            first = 0;
        }
    }
    fprintf(f, "]},\n");
}

/* Bias and scale along the mean field direction. */
static void json_along_field(FILE *f, const hs_replay_result_t *res)
{
    const char *keys[9] = {"spread_deg",      "bias_nT",
                           "bias_sigma_nT",   "scale",
                           "scale_sigma",     "backward_bias_nT",
                           "backward_bias_sigma_nT", "backward_scale",
                           "backward_scale_sigma"};
    const double v[9] = {res->dir_spread_deg,    res->bias_along_nT,      res->bias_along_sigma_nT,
                         res->scale_along,       res->scale_along_sigma,  res->bwd_bias_along_nT,
                         res->bwd_bias_along_sigma_nT, res->bwd_scale_along, res->bwd_scale_along_sigma};
    fprintf(f, "  \"along_field\": {\"direction\": [");
    for (int i = 0; i < 3; ++i) {
        fprintf(f, i ? ", " : "");
        hs_json_num(f, res->mean_dir[i]);
    }
    fprintf(f, "]");
    for (int i = 0; i < 9; ++i) {
        fprintf(f, ", \"%s\": ", keys[i]);
        hs_json_num(f, v[i]);
    }
    fprintf(f, ", \"bias_determined\": %s, \"scale_determined\": %s}", res->along_bias_determined ? "true" : "false",
            res->along_scale_determined ? "true" : "false");
}

/* The verdicts, the backward run and the ratios behind them. */
static void json_determination(FILE *f, const hs_replay_result_t *res)
{
    int flag[MAGCAL_MAX_STATES];
    fprintf(f, ",\n  \"not_determined\": ");
    det_flags(res, HS_DET_NONE, flag);
    json_state_list(f, res, flag);
    fprintf(f, ",\n  \"inconsistent_forward_backward\": ");
    json_state_list(f, res, res->inconsistent);
    fprintf(f, ",\n  \"outside_prior\": ");
    json_state_list(f, res, res->implausible);
    fprintf(f, ",\n  \"input_hardly_varied\": ");
    json_state_list(f, res, res->flat_input);
    fprintf(f, ",\n  \"backward\": {\"bias_nT\": ");
    json_arr(f, res->bwd_est.bias_nT, 3);
    fprintf(f, ", \"D\": ");
    json_arr(f, res->bwd_est.D, HS_N_D);
    fprintf(f, ", \"K_nT\": ");
    json_mat3(f, res->bwd_est.K_nT);
    fprintf(f, ", \"used\": %lu},\n  \"fwd_bwd_z\": ", (unsigned long)res->bwd_counters.used);
    json_state_map(f, res, res->fwd_bwd_z);
    fprintf(f, ",\n  \"weakly_determined\": ");
    det_flags(res, HS_DET_WEAK, flag);
    json_state_list(f, res, flag);
    fprintf(f, ",\n  \"sigma_over_prior\": ");
    json_state_map(f, res, res->sigma_ratio);
}

/* Every filter setting used. */
static void json_config(FILE *f, const hs_replay_opts_t *o, const hs_log_t *log, const magcal_config_t *c)
{
    fprintf(f, ",\n  \"config\": {\"sensor_noise_nT\": ");
    json_arr(f, c->sensor_noise_nT, 3);
    fprintf(f, ", \"ref_sigma_nT\": %g, \"ref_sigma_rel\": %g, \"per_sample_ref_sigma\": %s",
            (double)c->ref_sigma_nT, (double)c->ref_sigma_rel, log->have_href_sigma ? "true" : "false");
    fprintf(f, ", \"bias_rw_nT_sqrt_s\": %g, \"d_rw_sqrt_s\": %g, \"k_rw_nT_sqrt_s\": %g",
            (double)c->bias_rw_nT_sqrt_s, (double)c->d_rw_sqrt_s, (double)c->k_rw_nT_sqrt_s);
    fprintf(f, ", \"gate_nis\": %g, \"init_sigma\": [%g, %g, %g], \"sensor_range_nT\": %g", (double)c->gate_nis,
            (double)c->init_bias_sigma_nT, (double)c->init_d_sigma, (double)c->init_k_sigma_nT,
            (double)c->sensor_range_nT);
    fprintf(f, ", \"max_bias_nT\": %g, \"max_k_nT\": %g, \"eig_range\": [%g, %g]", (double)c->max_bias_nT,
            (double)c->max_k_nT, (double)c->eig_min, (double)c->eig_max);
    fprintf(f, ", \"b_scale\": %g, \"duty_scale\": %g, \"reference\": \"%s\", \"ukf_transform\": \"%s\"}",
            o->log.b_scale, o->log.duty_scale, log->ref_from_igrf ? "igrf" : "href",
            c->ukf_transform == MAGCAL_UKF_STATE ? "state" : "measurement");
}

/* --truth: the true values, the errors in sigmas and the bound. */
static void json_truth(FILE *f, const hs_replay_opts_t *o, const hs_replay_result_t *res)
{
    fprintf(f, ",\n  \"truth\": {\"file\": ");
    hs_json_str(f, o->truth_path);
    fprintf(f, ", \"beyond_3_sigma\": %d, \"noise_floor_nT\": ", res->truth_beyond);
    hs_json_num(f, res->truth_floor_nT);
    fprintf(f, ", \"values\": ");
    json_state_map(f, res, res->truth);
    fprintf(f, ", \"z\": ");
    json_state_map(f, res, res->truth_z);
    if (res->have_crb) {
        double over[MAGCAL_MAX_STATES];
        for (int i = 0; i < res->n_states; ++i) {
            double s;
            over[i] = (hs_replay_state_value(&res->est, res->model, i, &s) - res->truth[i]) / res->crb_sigma[i];
        }
        fprintf(f, ", \"crb_sigma\": ");
        json_state_map(f, res, res->crb_sigma);
        fprintf(f, ", \"error_over_crb\": ");
        json_state_map(f, res, over);
    }
    fprintf(f, "}");
}

static void json_term_list(FILE *f, unsigned bits);

/* The coils (1-3) of a mask as a JSON list. */
static void json_coils(FILE *f, unsigned mask)
{
    const char *sep = "";
    fprintf(f, "[");
    for (int j = 0; j < 3; ++j) {
        if (mask & (1u << j)) {
            fprintf(f, "%s%d", sep, j + 1);
            sep = ", ";
        }
    }
    fprintf(f, "]");
}

/* The "k_dropped" member of a batch block: coils dropped, those that
 * never moved, the duty spreads. */
static void json_k_drop(FILE *f, const hs_k_drop_t *k)
{
    fprintf(f, ", \"k_dropped\": {\"coils\": ");
    json_coils(f, k->dropped);
    fprintf(f, ", \"never_moved\": ");
    json_coils(f, k->idle);
    fprintf(f, ", \"duty_sd\": [");
    for (int j = 0; j < 3; ++j) {
        fprintf(f, "%s", j ? ", " : "");
        hs_json_num(f, k->duty_sd[j]);
    }
    fprintf(f, "]}");
    /* the terms the batch held at their prior (issue 14) */
    fprintf(f, ", \"terms_dropped\": ");
    json_term_list(f, k->terms_dropped);
    fprintf(f, ", \"terms_idle\": ");
    json_term_list(f, k->terms_idle);
}

/* --batch and the warm start. */
static void json_batch(FILE *f, const hs_replay_result_t *res)
{
    if (res->batch) {
        fprintf(f, ",\n  \"batch\": {\"status\": \"%s\", \"accepted\": %zu, \"gated\": %zu, \"rho\": [",
                magcal_batch_status_str((magcal_status_t)res->batch_status), res->batch_accepted, res->batch_gated);
        for (int i = 0; i < 3; ++i) {
            fprintf(f, "%s", i ? ", " : "");
            hs_json_num(f, res->batch_rho[i]);
        }
        fprintf(f, "]");
        json_k_drop(f, &res->batch_k_drop);
        if (res->batch_vector) {
            fprintf(f, ", \"vector\": true"); /* magcal_vbatch over the rows with an attitude (issue 15) */
        }
        fprintf(f, "}");
    }
    fprintf(f, ",\n  \"warm_start\": {\"samples\": %ld, \"loaded\": %s, \"loaded_at_s\": ", res->warm_start,
            res->warm_loaded ? "true" : "false");
    hs_json_num(f, res->warm_loaded_at_s);
    fprintf(f, ", \"status\": \"%s\"", magcal_batch_status_str((magcal_status_t)res->warm_status));
    json_k_drop(f, &res->warm_k_drop);
    fprintf(f, "}");
}

/* Three values of a term state group (values or sigmas). */
static void json_num3(FILE *f, const magcal_real_t v[3])
{
    json_arr(f, v, 3);
}

/* The names of the term bits set in bits, as a JSON array. */
static void json_term_list(FILE *f, unsigned bits)
{
    const char *sep = "";
    fputc('[', f);
    for (unsigned bit = 1u; bit <= MAGCAL_TERMS_ALL; bit <<= 1) {
        if (bits & bit) {
            fprintf(f, "%s\"%s\"", sep, hs_replay_term_name(bit));
            sep = ", ";
        }
    }
    fputc(']', f);
}

/* The states of one term (value, sigma, truth, error in sigmas, bound) by name. */
static void json_term_states(FILE *f, const hs_replay_result_t *res, unsigned bit)
{
    const char *sep = "";
    fputc('{', f);
    for (int i = res->model; i < res->n_states; ++i) {
        int axis;
        if (hs_replay_state_term(res->model, res->terms, i, &axis) != bit) {
            continue;
        }
        double sg;
        const double v = hs_replay_state_value(&res->est, res->model, i, &sg);
        fprintf(f, "%s\"%s\": {\"value\": ", sep, hs_replay_param_name(res, i));
        hs_json_num(f, v);
        fprintf(f, ", \"sigma\": ");
        hs_json_num(f, sg);
        fprintf(f, ", \"sigma_over_prior\": ");
        hs_json_num(f, res->sigma_ratio[i]);
        fprintf(f, ", \"verdict\": \"%s\"", res->det[i] == HS_DET_NONE ? "not determined"
                                             : res->det[i] == HS_DET_WEAK ? "weakly determined"
                                                                          : "determined");
        if (res->have_truth) {
            fprintf(f, ", \"truth\": ");
            hs_json_num(f, res->truth[i]);
            fprintf(f, ", \"error_sigmas\": ");
            hs_json_num(f, res->truth_z[i]);
            fprintf(f, ", \"crb_sigma\": ");
            hs_json_num(f, res->have_crb ? res->crb_sigma[i] : (double)NAN);
            fprintf(f, ", \"error_over_crb\": ");
            hs_json_num(f, res->have_crb ? (v - res->truth[i]) / res->crb_sigma[i] : (double)NAN);
        }
        fputc('}', f);
        sep = ", ";
    }
    fputc('}', f);
}

/* The temperature and auxiliary terms (issue 14): which, T0, the inputs'
 * ranges, the coefficients with their sigmas, the verdicts. */
static void json_terms(FILE *f, const hs_log_t *log, const hs_replay_result_t *res)
{
    const magcal_estimate_t *e = &res->est;
    fprintf(f, ",\n  \"terms\": {\"enabled\": ");
    json_term_list(f, res->terms);
    fprintf(f, ", \"auto\": %s, \"columns\": {\"temp\": %s, \"aux1\": %s, \"aux2\": %s}",
            res->terms_auto ? "true" : "false", log->have_temp ? "true" : "false", log->have_aux[0] ? "true" : "false",
            log->have_aux[1] ? "true" : "false");
    fprintf(f, ", \"temp_ref_C\": ");
    hs_json_num(f, res->temp_ref_C);
    fprintf(f, ", \"temp_ref_from_log\": %s, \"temp_range_C\": [", res->temp_ref_from_log ? "true" : "false");
    hs_json_num(f, res->temp_min_C);
    fputs(", ", f);
    hs_json_num(f, res->temp_max_C);
    fprintf(f, "], \"temp_sd_C\": ");
    hs_json_num(f, res->temp_sd_C);
    fprintf(f, ", \"aux_range\": [");
    for (int j = 0; j < 2; ++j) {
        fprintf(f, "%s[", j ? ", " : "");
        hs_json_num(f, res->aux_min[j]);
        fputs(", ", f);
        hs_json_num(f, res->aux_max[j]);
        fputc(']', f);
    }
    fprintf(f, "], \"missing\": {\"temp\": %zu, \"aux1\": %zu, \"aux2\": %zu}", log->temp_missing,
            log->aux_missing[0], log->aux_missing[1]);
    fprintf(f, ",\n    \"temp_bias_nT_C\": ");
    json_num3(f, e->temp_bias_nT_C);
    fprintf(f, ", \"temp_bias_sigma_nT_C\": ");
    json_num3(f, e->temp_bias_sigma_nT_C);
    fprintf(f, ",\n    \"temp_D_C\": ");
    json_num3(f, e->temp_D_C);
    fprintf(f, ", \"temp_D_sigma_C\": ");
    json_num3(f, e->temp_D_sigma_C);
    fprintf(f, ",\n    \"aux_G_nT\": ");
    json_mat2x3(f, e->aux_G_nT);
    fprintf(f, ", \"aux_G_sigma_nT\": ");
    json_mat2x3(f, e->aux_G_sigma_nT);
    /* determined: the replay's verdict (every state of the term passes the
     * checks of section 4); filter_determined: the filter's own bits */
    unsigned det = 0;
    for (unsigned k = 0; k < 4; ++k) {
        det |= ((res->terms & (1u << k)) && res->term_det[k] != HS_DET_NONE) ? (1u << k) : 0u;
    }
    fprintf(f, ",\n    \"determined\": ");
    json_term_list(f, det);
    fprintf(f, ", \"not_determined\": ");
    json_term_list(f, res->terms & ~det);
    fprintf(f, ", \"filter_determined\": ");
    json_term_list(f, (unsigned)e->determined & res->terms);
    fprintf(f, ",\n    \"states\": {");
    const char *sep = "";
    for (unsigned bit = 1u; bit <= MAGCAL_TERMS_ALL; bit <<= 1) {
        if (res->terms & bit) {
            fprintf(f, "%s\"%s\": ", sep, hs_replay_term_name(bit));
            json_term_states(f, res, bit);
            sep = ",\n      ";
        }
    }
    fprintf(f, "}}");
}

/* Three doubles as a JSON array. */
static void json_d3(FILE *f, const double v[3])
{
    fputc('[', f);
    for (int i = 0; i < 3; ++i) {
        fputs(i ? ", " : "", f);
        hs_json_num(f, v[i]);
    }
    fputc(']', f);
}

/* The misalignment (issue 15; a log with attitude columns only): the angles
 * in degrees with their sigmas, the verdict, the vector residual per axis
 * against its floor, and with --truth the errors and the Cramer-Rao bound. */
static void json_misalignment(FILE *f, const hs_log_t *log, const hs_replay_result_t *res)
{
    const int on = (res->terms & MAGCAL_TERM_MISALIGN) != 0u;
    double ang[3] = {NAN, NAN, NAN}, sig[3] = {NAN, NAN, NAN}, tru[3] = {NAN, NAN, NAN}, z[3] = {NAN, NAN, NAN},
           crb[3] = {NAN, NAN, NAN}, eoc[3] = {NAN, NAN, NAN}, crt[3] = {NAN, NAN, NAN}, eot[3] = {NAN, NAN, NAN};
    const char *verdict[3] = {"off", "off", "off"};
    int det = on;
    for (int i = res->model; on && i < res->n_states; ++i) {
        int axis;
        if (hs_replay_state_term(res->model, res->terms, i, &axis) != MAGCAL_TERM_MISALIGN) {
            continue;
        }
        ang[axis] = hs_replay_state_value(&res->est, res->model, i, &sig[axis]) * HS_DEG_PER_RAD;
        sig[axis] *= HS_DEG_PER_RAD;
        verdict[axis] = res->det[i] == HS_DET_NONE   ? "not determined"
                        : res->det[i] == HS_DET_WEAK ? "weakly determined"
                                                     : "determined";
        det = det && res->det[i] != HS_DET_NONE;
        if (res->have_truth) {
            tru[axis] = res->truth[i] * HS_DEG_PER_RAD;
            z[axis] = res->truth_z[i];
            crb[axis] = res->have_crb ? res->crb_sigma[i] * HS_DEG_PER_RAD : (double)NAN;
            eoc[axis] = res->have_crb ? (ang[axis] - tru[axis]) / crb[axis] : (double)NAN;
            crt[axis] = res->have_crb_true ? res->crb_true_sigma[i] * HS_DEG_PER_RAD : (double)NAN;
            eot[axis] = res->have_crb_true ? (ang[axis] - tru[axis]) / crt[axis] : (double)NAN;
        }
    }
    fprintf(f, ",\n  \"misalignment\": {\"enabled\": %s, \"attitude_rows\": %zu, \"vector_updates\": %zu",
            on ? "true" : "false", log->att_rows, res->n_vector);
    fprintf(f, ", \"sigma_from\": \"%s\"", log->att_per_axis ? "per axis" : "isotropic");
    /* H: the log's hx,hy,hz, or IGRF-14 at the position (--attitude-frame) */
    fprintf(f, ", \"reference_vector\": \"%s\", \"rows_without_reference\": %zu,\n    \"angles_deg\": ",
            !log->att_h_from_igrf                        ? "log"
            : log->att_h_frame == HS_ATT_FRAME_ECEF ? "igrf_ecef"
                                                    : "igrf_j2000",
            log->att_no_ref);
    json_d3(f, ang);
    fprintf(f, ", \"sigma_deg\": ");
    json_d3(f, sig);
    fprintf(f, ", \"verdict\": [\"%s\", \"%s\", \"%s\"], \"determined\": %s, \"filter_determined\": %s", verdict[0],
            verdict[1], verdict[2], det ? "true" : "false",
            (on && ((unsigned)res->est.determined & MAGCAL_TERM_MISALIGN) != 0u) ? "true" : "false");
    fprintf(f, ",\n    \"truth_deg\": ");
    json_d3(f, tru);
    fprintf(f, ", \"error_sigmas\": ");
    json_d3(f, z);
    fprintf(f, ", \"crb_sigma_deg\": ");
    json_d3(f, crb);
    fprintf(f, ", \"error_over_crb\": ");
    json_d3(f, eoc);
    fprintf(f, ",\n    \"crb_truth_noise_sigma_deg\": ");
    json_d3(f, crt);
    fprintf(f, ", \"error_over_crb_truth_noise\": ");
    json_d3(f, eot);
    fprintf(f, ",\n    \"vector_residual\": {\"samples\": %zu, \"final_rms_nT\": ", res->n_vec_final);
    json_d3(f, res->vec_rms_final);
    fprintf(f, ", \"floor_nT\": ");
    json_d3(f, res->vec_floor);
    double ratio[3];
    for (int i = 0; i < 3; ++i) {
        ratio[i] = res->vec_rms_final[i] / res->vec_floor[i];
    }
    fprintf(f, ", \"final_over_floor\": ");
    json_d3(f, ratio);
    fprintf(f, "}, \"warm_start_vector\": %s", res->warm_vector ? "true" : "false");
    fprintf(f, ", \"attitude_fit\": ");
    hs_json_num(f, res->have_adapt ? (double)res->adapt.attitude_fit : (double)NAN);
    fprintf(f, ", \"attitude_var_ratio\": ");
    hs_json_num(f, res->have_adapt ? (double)res->adapt.attitude_var_ratio : (double)NAN);
    fprintf(f, ", \"attitude_var_z\": ");
    hs_json_num(f, res->have_adapt ? (double)res->adapt.attitude_var_z : (double)NAN);
    fprintf(f, ",\n    \"states\": ");
    if (on) {
        json_term_states(f, res, MAGCAL_TERM_MISALIGN);
    } else {
        fputs("{}", f);
    }
    fputc('}', f);
}

int hs_replay_write_summary_json(const char *path, const hs_replay_opts_t *o, const hs_log_t *log,
                                 const hs_replay_result_t *res)
{
    FILE *f = fopen(path, "w");
    if (f == NULL) {
        return -1;
    }
    fprintf(f, "{\n  \"version\": ");
    hs_json_str(f, MAGCAL_VERSION_STRING);
    fprintf(f, ",\n");
    json_counts(f, o, log, res);
    json_estimate(f, &res->est);
    json_residuals(f, res);
    json_adapt(f, res);
    json_model_fit(f, res);
    json_lag_choice(f, res);
    fprintf(f, "  \"bias_forward_backward_compared\": %s,\n", res->bias_cmp_skipped ? "false" : "true");
    fprintf(f, "  \"bias_prior\": {\"raw_rms_nT\": ");
    hs_json_num(f, res->raw_rms_prior_nT);
    fprintf(f, ", \"sigma_nT\": %g, \"sigma_from_log\": %s, \"bound_nT\": %g, \"bound_from_log\": %s},\n",
            (double)res->cfg.init_bias_sigma_nT, res->bias_prior_from_log ? "true" : "false",
            (double)res->cfg.max_bias_nT, res->bias_bound_from_log ? "true" : "false");
    json_along_field(f, res);
    json_determination(f, res);
    json_config(f, o, log, &res->cfg);
    json_terms(f, log, res);
    if (log->att_columns) {
        json_misalignment(f, log, res);
    }
    if (res->have_truth) {
        json_truth(f, o, res);
    }
    json_batch(f, res);
    hs_replay_tlm_summary(f, o, log, res);
    fprintf(f, ",\n  \"run_time_s\": ");
    hs_json_num(f, res->run_time_s);
    fprintf(f, "\n}\n");
    return fclose(f) == 0 ? 0 : -1;
}

void hs_replay_write_estimates_header(FILE *f, unsigned terms)
{
    fprintf(f, "t_s,line,status,used");
    for (int i = 0; i < MAGCAL_MODEL_18; ++i) {
        fprintf(f, ",%s", hs_replay_state_name(MAGCAL_MODEL_18, i));
    }
    for (int i = 0; i < MAGCAL_MODEL_18; ++i) {
        fprintf(f, ",sigma_%s", hs_replay_state_name(MAGCAL_MODEL_18, i));
    }
    fprintf(f, ",norm_innovation,nis,innovation_nT,bcal_norm_nT,href_nT");
    /* the terms' columns after the existing ones, so those keep their places */
    hs_replay_result_t names;
    names.model = MAGCAL_MODEL_18;
    names.terms = terms;
    names.n_states = hs_replay_n_states(MAGCAL_MODEL_18, terms);
    for (int pass = 0; pass < 2; ++pass) {
        for (int i = MAGCAL_MODEL_18; i < names.n_states; ++i) {
            fprintf(f, ",%s%s", pass ? "sigma_" : "", hs_replay_param_name(&names, i));
        }
    }
    fputc('\n', f);
}

/* The terms' values, then their sigmas, in state order (after href_nT). */
static void term_fields(hs_out_t *w, const magcal_estimate_t *e)
{
    const unsigned t = e->terms;
    for (int pass = 0; pass < 2; ++pass) {
        /* the input terms, then the misalignment (issue 15: rad) */
        for (unsigned bit = 1u; bit <= MAGCAL_TERM_MISALIGN; bit <<= 1) {
            if ((t & bit) == 0u) {
                continue;
            }
            const magcal_real_t *v = bit == MAGCAL_TERM_TEMP_BIAS ? (pass ? e->temp_bias_sigma_nT_C : e->temp_bias_nT_C)
                                     : bit == MAGCAL_TERM_TEMP_SCALE ? (pass ? e->temp_D_sigma_C : e->temp_D_C)
                                     : bit == MAGCAL_TERM_AUX1       ? (pass ? e->aux_G_sigma_nT[0] : e->aux_G_nT[0])
                                     : bit == MAGCAL_TERM_AUX2       ? (pass ? e->aux_G_sigma_nT[1] : e->aux_G_nT[1])
                                                                     : (pass ? e->misalign_sigma_rad : e->misalign_rad);
            for (int i = 0; i < 3; ++i) {
                hs_out_char(w, ',');
                hs_out_g(w, (double)v[i], HS_CSV_EST_DIGITS);
            }
        }
    }
}

/* Text of a row of estimates.csv or residuals.csv: room for every field at
 * its longest (HS_FMT_MAX each), so a row is one fwrite. */
#define HS_ROW_BUF (72 * HS_FMT_MAX)
/* residuals.csv is collected this many bytes at a time. */
#define HS_RES_BUF (1 << 16)

/* b, D, K (row-major) of an estimate's values or sigmas, %.6g each. */
static void estimate_fields(hs_out_t *w, const magcal_real_t b[3], const magcal_real_t d[6],
                            const magcal_real_t k[3][3])
{
    for (int i = 0; i < 3; ++i) {
        hs_out_char(w, ',');
        hs_out_g(w, (double)b[i], HS_CSV_EST_DIGITS);
    }
    for (int i = 0; i < HS_N_D; ++i) {
        hs_out_char(w, ',');
        hs_out_g(w, (double)d[i], HS_CSV_EST_DIGITS);
    }
    for (int i = 0; i < 9; ++i) {
        hs_out_char(w, ',');
        hs_out_g(w, (double)k[i / 3][i % 3], HS_CSV_EST_DIGITS);
    }
}

/* The text is that of the fprintf formats of docs/replay.md: %.6f for
 * t_s, %.6g for the states, sigmas and innovations, %.3f for the fields
 * (hs_fmt.h writes exactly printf's characters). */
void hs_replay_write_estimate_row(FILE *f, const hs_log_row_t *row, magcal_status_t st, const magcal_estimate_t *e,
                                  const magcal_result_t *r, double norm_innov)
{
    char buf[HS_ROW_BUF];
    hs_out_t w;
    hs_out_init(&w, f, buf, sizeof buf);
    hs_out_f(&w, row->t_s, HS_CSV_TIME_DECIMALS);
    hs_out_char(&w, ',');
    hs_out_long(&w, row->line);
    hs_out_char(&w, ',');
    hs_out_str(&w, magcal_status_str(st));
    hs_out_str(&w, st == MAGCAL_OK ? ",1" : ",0");
    estimate_fields(&w, e->bias_nT, e->D, e->K_nT);
    estimate_fields(&w, e->bias_sigma_nT, e->D_sigma, e->K_sigma_nT);
    if (isnan(norm_innov)) {
        hs_out_str(&w, ",,,");
    } else {
        const double v[3] = {norm_innov, (double)r->nis, (double)r->innovation_nT};
        for (int i = 0; i < 3; ++i) {
            hs_out_char(&w, ',');
            hs_out_g(&w, v[i], HS_CSV_EST_DIGITS);
        }
    }
    hs_out_char(&w, ',');
    if (r->flags & MAGCAL_FLAG_CAL_VALID) {
        double b[3] = {(double)r->b_cal_nT[0], (double)r->b_cal_nT[1], (double)r->b_cal_nT[2]};
        hs_out_f(&w, hs_norm3(b), HS_CSV_FIELD_DECIMALS);
    }
    hs_out_char(&w, ',');
    hs_out_f(&w, row->href_nT, HS_CSV_FIELD_DECIMALS);
    if (e->terms != 0u) {
        term_fields(&w, e);
    }
    hs_out_char(&w, '\n');
    (void)hs_out_flush(&w); /* a failed write shows in ferror(f), which the caller checks at fclose */
}

int hs_replay_write_residuals_every(const char *path, hs_store_t *pts, long every)
{
    FILE *f = fopen(path, "w");
    if (f == NULL) {
        return -1;
    }
    char *buf = malloc(HS_RES_BUF);
    if (buf == NULL) {
        fclose(f);
        return -1;
    }
    hs_out_t w;
    hs_out_init(&w, f, buf, HS_RES_BUF);
    hs_out_str(&w, "t_s,status,valid,used,href_nT,raw_nT,online_nT,final_nT,norm_innovation,"
                   "flagged\n");
    const size_t step = every > 1 ? (size_t)every : 1u;
    int rc = 0;
    for (size_t k = 0; k < pts->n; ++k) {
        /* one row in every (and the last), the rows estimates.csv keeps */
        if (k % step != 0 && k + 1 != pts->n) {
            continue;
        }
        const hs_replay_point_t *p = hs_store_get(pts, k);
        if (p == NULL) {
            rc = -1;
            break;
        }
        hs_out_f(&w, p->t_s, HS_CSV_TIME_DECIMALS);
        hs_out_char(&w, ',');
        hs_out_str(&w, magcal_status_str((magcal_status_t)p->status));
        hs_out_char(&w, ',');
        hs_out_long(&w, p->valid);
        hs_out_char(&w, ',');
        hs_out_long(&w, p->status == MAGCAL_OK);
        hs_out_char(&w, ',');
        hs_out_f(&w, p->href_nT, HS_CSV_FIELD_DECIMALS);
        hs_out_char(&w, ',');
        const double v[4] = {p->raw_nT, p->online_nT, p->final_nT, p->norm_innov};
        for (int i = 0; i < 4; ++i) {
            if (isfinite(v[i])) {
                hs_out_g(&w, v[i], HS_CSV_RES_DIGITS);
            }
            hs_out_char(&w, ',');
        }
        hs_out_long(&w, p->flagged);
        hs_out_char(&w, '\n');
    }
    if (hs_out_flush(&w) != 0) {
        rc = -1;
    }
    free(buf);
    return (fclose(f) == 0 && rc == 0) ? 0 : -1;
}

int hs_replay_write_residuals_store(const char *path, hs_store_t *pts)
{
    return hs_replay_write_residuals_every(path, pts, 1);
}

int hs_replay_write_residuals_csv(const char *path, const hs_replay_result_t *res)
{
    hs_store_t pts;
    hs_store_memory(&pts, res->pts, res->pts != NULL ? res->n_pts : 0, sizeof(hs_replay_point_t));
    return hs_replay_write_residuals_store(path, &pts);
}
