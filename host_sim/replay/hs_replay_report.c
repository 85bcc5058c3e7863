/* SPDX-License-Identifier: Apache-2.0 */
/* hs_replay_report: the human summary of a replay on stdout
 * (docs/replay.md, sections 4-6). */
#include <math.h>
#include <string.h>

#include "hs_replay.h"
#include "magcal/magcal_batch.h"

#define HS_N_BIAS 3
#define HS_N_D 6
/* Below this RMS spread of the field direction in the sensor frame, the
 * magnitude sees essentially one direction (a magnetically locked craft). */
#define HS_LOCKED_SPREAD_DEG 15.0
/* Below this spread the summary also shows bias and scale along the field. */
#define HS_ALONG_SHOWN_DEG 30.0
#define HS_PPM 1.0e6
#define HS_DEG_PER_RAD 57.29577951308232

/* Plain-language meaning of each rejection, for the human summary. */
static const char *reject_reason(magcal_status_t st)
{
    switch (st) {
    case MAGCAL_REJ_B_NONFINITE: return "missing magnetometer sample (empty or NaN)";
    case MAGCAL_REJ_B_RANGE: return "magnetometer saturated (beyond --sensor-range)";
    case MAGCAL_REJ_DUTY_NONFINITE: return "missing torquer duty";
    case MAGCAL_REJ_DUTY_RANGE: return "torquer duty outside [-1, 1] (check --duty-scale)";
    case MAGCAL_REJ_HREF_NONFINITE: return "reference magnitude not finite";
    case MAGCAL_REJ_HREF_RANGE: return "reference magnitude outside 10,000-100,000 nT";
    case MAGCAL_REJ_HREF_SIGMA: return "invalid per-sample reference sigma";
    case MAGCAL_REJ_TIME_NOT_INCREASING: return "time not increasing";
    case MAGCAL_REJ_TIME_JUMP: return "first sample after a gap longer than --max-gap";
    case MAGCAL_REJ_NO_DUTY_HISTORY: return "lag 1 and no valid duty on the previous row";
    case MAGCAL_REJ_OUTLIER: return "outlier: innovation beyond the --gate";
    case MAGCAL_REJ_SPIKE: return "spike: reading out of family with the ones before it";
    case MAGCAL_REJ_STUCK: return "stuck sensor: a run of identical readings";
    case MAGCAL_REJ_B_NEAR_ZERO: return "magnetometer reading of near-zero magnitude";
    case MAGCAL_REJ_BOUNDS: return "update would leave the plausibility bounds";
    case MAGCAL_REJ_COVARIANCE: return "covariance repaired, sample skipped";
    case MAGCAL_REJ_NUMERIC: return "numerical problem, sample skipped";
    case MAGCAL_REJ_AUX_MISSING: return "temperature/aux input missing, none valid within --aux-hold";
    case MAGCAL_REJ_AUX_RANGE: return "temperature/aux input infinite or out of range";
    default: return "other";
    }
}

static const char *det_word(hs_det_t d)
{
    return d == HS_DET_NONE ? "NOT DETERMINED" : d == HS_DET_WEAK ? "weakly determined" : "determined";
}

/* Telemetry as it comes: the time span, the filters, the duty log. */
static void report_telemetry(FILE *out, const hs_replay_opts_t *o, const hs_log_t *log)
{
    static const char *const src[] = {"t", "the utc column", "the unix column", "the gps column", "t + --epoch"};
    if (isfinite(log->unix_first_s)) {
        char a[40], b[40];
        hs_format_utc(log->unix_first_s, a, sizeof a);
        hs_format_utc(log->unix_last_s, b, sizeof b);
        fprintf(out, "  time: %s to %s (UTC from %s)\n", a, b, src[log->time_source]);
    }
    const size_t filtered = log->filtered_from + log->filtered_to + log->filtered_where + log->filtered_decimate;
    if (filtered > 0) {
        fprintf(out, "  filters: %zu rows left out (--from %zu, --to %zu, --where %zu, --decimate %zu)\n", filtered,
                log->filtered_from, log->filtered_to, log->filtered_where, log->filtered_decimate);
    }
    if (o->log.duty_path != NULL) {
        fprintf(out, "  duty log: %s, %zu rows, %zu bad lines; %zu samples without a duty (none yet, or older than "
                     "%g s)\n",
                o->log.duty_path, log->duty_rows, log->duty_bad, log->duty_unknown, o->log.duty_max_age_s);
    }
}

/* The log, the reference, the filter and what it did with the samples. */
static void report_input(FILE *out, const hs_replay_opts_t *o, const hs_log_t *log, const hs_replay_result_t *res)
{
    fprintf(out, "host_sim replay %s\n", o->log_path);
    fprintf(out, "  log: %ld lines, %zu samples read, %zu bad lines skipped, %zu missing samples\n", log->lines,
            log->n, log->bad_total, log->missing);
    for (int k = 0; k < HS_BAD_COUNT; ++k) {
        if (log->bad[k] > 0) {
            fprintf(out, "        %zu x %s (first at line %ld)\n", log->bad[k], hs_log_bad_str((hs_bad_t)k),
                    log->first_bad_line[k]);
        }
    }
    report_telemetry(out, o, log);
    static const char *const pos[] = {"the position", "lat/lon/alt", "the ECEF position", "the ECI position"};
    fprintf(out, "  reference: %s%s%s\n", log->ref_from_igrf ? "IGRF-14 at " : "href column",
            log->ref_from_igrf ? pos[log->pos_source] : "", log->have_href_sigma ? ", with a per-sample sigma" : "");
    char plus[48] = "";
    if (res->n_states > res->model) {
        const int mis = (res->terms & MAGCAL_TERM_MISALIGN) != 0u ? 3 : 0;
        if (res->n_states - res->model - mis > 0) {
            snprintf(plus, sizeof plus, " + %d term states", res->n_states - res->model - mis);
        }
        if (mis > 0) {
            const size_t used = strlen(plus);
            snprintf(plus + used, sizeof plus - used, " + %d misalignment", mis);
        }
        const size_t used = strlen(plus);
        snprintf(plus + used, sizeof plus - used, " = %d", res->n_states);
    }
    fprintf(out, "  filter: %d states%s%s, lag %d, noise %g/%g/%g nT, reference sigma %g nT, gate %g\n", res->model,
            res->model_auto ? " (chosen automatically)" : "", plus, res->lag, (double)res->cfg.sensor_noise_nT[0],
            (double)res->cfg.sensor_noise_nT[1], (double)res->cfg.sensor_noise_nT[2], (double)res->cfg.ref_sigma_nT,
            (double)res->cfg.gate_nis);
    if (res->model_auto && res->model == MAGCAL_MODEL_9 && log->have_duty) {
        fprintf(out, "          (the duty columns are constant: torquer coupling cannot be separated "
                     "from the bias)\n");
    }
    unsigned long rejected = (unsigned long)(res->samples - res->counters.used);
    fprintf(out, "  samples: %zu, used %lu, rejected %lu\n", res->samples, (unsigned long)res->counters.used,
            rejected);
    for (int i = 0; i < MAGCAL_REJECT_COUNT; ++i) {
        if (res->counters.rejected[i] == 0) {
            continue;
        }
        magcal_status_t st = (magcal_status_t)(MAGCAL_REJ_B_NONFINITE - i);
        fprintf(out, "    %6lu  %-30s %s\n", (unsigned long)res->counters.rejected[i], magcal_status_str(st),
                reject_reason(st));
    }
}

/* Why parameter i is not determined: " (sigma ~ prior, runs disagree)". */
static void why_not(const hs_replay_result_t *res, int i, char *why, size_t size)
{
    size_t n = 0;
    const char *sep = " (";
    why[0] = '\0';
    if (res->counters.used == 0) {
        n += (size_t)snprintf(why + n, size - n, "%sno sample used", sep);
        sep = ", ";
    }
    if (res->sigma_ratio[i] > HS_DET_NONE_RATIO) {
        n += (size_t)snprintf(why + n, size - n, "%ssigma ~ prior", sep);
        sep = ", ";
    }
    if (res->fwd_bwd_z[i] > HS_DET_FWD_BWD_Z && !(i < 3 && res->bias_cmp_skipped)) {
        n += (size_t)snprintf(why + n, size - n, "%sruns disagree", sep);
        sep = ", ";
    } else if (res->inconsistent[i] && res->sigma_ratio[i] <= HS_DET_NONE_RATIO) {
        n += (size_t)snprintf(why + n, size - n, "%sbackward run learns nothing", sep);
        sep = ", ";
    }
    if (res->flat_input[i]) {
        n += (size_t)snprintf(why + n, size - n, "%stemperature hardly varied", sep);
        sep = ", ";
    }
    if (res->implausible[i]) {
        n += (size_t)snprintf(why + n, size - n, "%s%.0f prior sigmas off", sep, res->prior_z[i]);
    }
    snprintf(why + n, size - n, ")");
}

/* One row of the parameter table. */
static void report_parameter(FILE *out, const hs_replay_result_t *res, int i)
{
    double s;
    double v = hs_replay_state_value(&res->est, res->model, i, &s);
    char val[64];
    int axis;
    const unsigned term = hs_replay_state_term(res->model, res->terms, i, &axis);
    if (term == MAGCAL_TERM_TEMP_BIAS) {
        snprintf(val, sizeof val, "%+9.2f +/- %7.2f nT/C", v, s);
    } else if (term == MAGCAL_TERM_TEMP_SCALE) {
        /* in parts per million per C: c_D is of order 1e-4 */
        snprintf(val, sizeof val, "%+9.1f +/- %7.1f ppm/C", v * HS_PPM, s * HS_PPM);
    } else if (term == MAGCAL_TERM_MISALIGN) {
        snprintf(val, sizeof val, "%+9.4f +/- %7.4f deg", v * HS_DEG_PER_RAD, s * HS_DEG_PER_RAD);
    } else if (term != 0u) {
        snprintf(val, sizeof val, "%+9.1f +/- %7.1f nT/unit", v, s);
    } else if (i < HS_N_BIAS) {
        snprintf(val, sizeof val, "%+9.1f +/- %7.1f nT", v, s);
    } else if (i < HS_N_BIAS + HS_N_D) {
        snprintf(val, sizeof val, "%+9.5f +/- %7.5f   ", v, s);
    } else {
        snprintf(val, sizeof val, "%+9.1f +/- %7.1f nT/duty", v, s);
    }
    char why[128] = "";
    if (res->det[i] == HS_DET_NONE) {
        why_not(res, i, why, sizeof why);
    }
    char truth[96] = "";
    if (res->have_truth) {
        /* the misalignment in degrees, as its value */
        const double u = term == MAGCAL_TERM_MISALIGN ? HS_DEG_PER_RAD : 1.0;
        snprintf(truth, sizeof truth, "   truth %+.6g (%+.1f sigma%s)", res->truth[i] * u, res->truth_z[i],
                 fabs(res->truth_z[i]) > HS_TRUTH_Z ? " !" : "");
        if (res->have_crb && isfinite(res->crb_sigma[i])) {
            const size_t used = strlen(truth);
            snprintf(truth + used, sizeof truth - used, " CRB %.3g, error/CRB %+.2f", res->crb_sigma[i] * u,
                     (v - res->truth[i]) / res->crb_sigma[i]);
        }
    }
    fprintf(out, "    %-4s %-30s %5.2f  %6.1f    %s%s%s\n", hs_replay_param_name(res, i), val,
            res->sigma_ratio[i], res->fwd_bwd_z[i], det_word(res->det[i]), why, truth);
}

/* The terms: T0, the inputs' ranges and each term's verdict. */
static void report_terms(FILE *out, const hs_log_t *log, const hs_replay_result_t *res)
{
    if ((res->terms & MAGCAL_TERMS_ALL) == 0u && !log->have_temp && !log->have_aux[0] && !log->have_aux[1]) {
        return;
    }
    fputc('\n', out);
    if (log->have_temp) {
        fprintf(out, "  temperature: %.1f .. %.1f C (sd %.2f C), %zu rows without a value", res->temp_min_C,
                res->temp_max_C, res->temp_sd_C, log->temp_missing);
        if (isfinite(res->temp_ref_C)) {
            fprintf(out, "; T0 = %g C (%s)", res->temp_ref_C,
                    res->temp_ref_from_log ? "median of the log, --temp-ref sets it" : "--temp-ref");
        }
        fputc('\n', out);
    }
    for (int j = 0; j < 2; ++j) {
        if (log->have_aux[j]) {
            fprintf(out, "  aux%d: %.4g .. %.4g, %zu rows without a value\n", j + 1, res->aux_min[j], res->aux_max[j],
                    log->aux_missing[j]);
        }
    }
    if ((res->terms & MAGCAL_TERMS_ALL) == 0u) {
        fprintf(out, "  terms: none (%s); the model has no temperature or auxiliary term\n",
                res->terms_auto ? "no temp/aux column" : "--terms none");
        return;
    }
    fprintf(out, "  terms%s:", res->terms_auto ? " (auto, from the columns)" : "");
    for (unsigned k = 0; k < 4; ++k) {
        if (res->terms & (1u << k)) {
            fprintf(out, " %s %s;", hs_replay_term_name(1u << k),
                    res->term_det[k] == HS_DET_NONE ? "NOT DETERMINED" : det_word((hs_det_t)res->term_det[k]));
        }
    }
    fputc('\n', out);
    const unsigned temp = MAGCAL_TERM_TEMP_BIAS | MAGCAL_TERM_TEMP_SCALE;
    if ((res->terms & temp) && !(res->temp_sd_C > HS_DET_TEMP_SD_C)) {
        fprintf(out, "    the temperature hardly varied (sd %.2f C, below %.1f C): its coefficients are not "
                     "observable (NOT DETERMINED whatever their sigmas); --terms none gives the model without them\n",
                res->temp_sd_C, HS_DET_TEMP_SD_C);
    }
}

/* The misalignment (issue 15): the angles, the verdict, the vector
 * residual against its floor. */
static void report_misalignment(FILE *out, const hs_log_t *log, const hs_replay_result_t *res)
{
    if (!log->att_columns) {
        return;
    }
    if ((res->terms & MAGCAL_TERM_MISALIGN) == 0u) {
        fprintf(out, "\n  misalignment: not estimated (--attitude off: the attitude columns are ignored)\n");
        return;
    }
    double m[3], sg[3];
    hs_det_t worst = HS_DET_GOOD;
    for (int i = res->model, k = 0; i < res->n_states; ++i) {
        int axis;
        if (hs_replay_state_term(res->model, res->terms, i, &axis) == MAGCAL_TERM_MISALIGN && k < 3) {
            m[k] = hs_replay_state_value(&res->est, res->model, i, &sg[k]) * HS_DEG_PER_RAD;
            sg[k++] *= HS_DEG_PER_RAD;
            worst = res->det[i] > worst ? res->det[i] : worst;
        }
    }
    fprintf(out, "\n  misalignment: (%+.4f, %+.4f, %+.4f) +/- (%.4f, %.4f, %.4f) deg, %.3f deg in all: %s\n", m[0],
            m[1], m[2], sg[0], sg[1], sg[2], sqrt(m[0] * m[0] + m[1] * m[1] + m[2] * m[2]),
            worst == HS_DET_NONE ? "NOT DETERMINED" : det_word(worst));
    fprintf(out, "    attitude on %zu of %zu rows, %zu vector updates\n", log->att_rows, log->n, res->n_vector);
    if (log->att_h_from_igrf) {
        fprintf(out, "    reference vector: IGRF-14 at the log's position in %s (--attitude-frame; the log has no "
                     "hx,hy,hz)%s\n",
                log->att_h_frame == HS_ATT_FRAME_ECEF ? "ECEF" : "J2000",
                log->att_no_ref > 0 ? ", rows without a position or time have no attitude" : "");
    }
    if (res->n_vec_final > 0) {
        fprintf(out, "    vector residual, final estimate: (%.1f, %.1f, %.1f) nT RMS per axis, floor (%.1f, %.1f, %.1f) nT "
                     "(final / floor %.3f, %.3f, %.3f)\n",
                res->vec_rms_final[0], res->vec_rms_final[1], res->vec_rms_final[2], res->vec_floor[0],
                res->vec_floor[1], res->vec_floor[2], res->vec_rms_final[0] / res->vec_floor[0],
                res->vec_rms_final[1] / res->vec_floor[1], res->vec_rms_final[2] / res->vec_floor[2]);
    }
    if (res->have_adapt && (double)res->adapt.attitude_var_ratio > 0.0) {
        fprintf(out, "    attitude error variance the data show: %.2f x the stated (z %.1f; about 1 when att_sigma is "
                     "right)\n",
                (double)res->adapt.attitude_var_ratio, (double)res->adapt.attitude_var_z);
    }
    if (res->have_adapt && (res->adapt.mismatch & MAGCAL_MISFIT_ATTITUDE) != 0u) {
        fprintf(out, "    the attitude error looks understated (across-field NIS %.2f per dof): check att_sigma\n",
                (double)res->adapt.attitude_fit);
    }
}

/* The field direction and, when it hardly moved, what is seen along it. */
static void report_direction(FILE *out, const hs_replay_result_t *res)
{
    if (!isfinite(res->dir_spread_deg)) {
        fprintf(out, "\n  field direction in the sensor frame: unknown (no used sample with a non-zero reading)\n");
        return;
    }
    fprintf(out, "\n  field direction in the sensor frame: mean (%.3f, %.3f, %.3f), spread %.1f deg RMS\n",
            res->mean_dir[0], res->mean_dir[1], res->mean_dir[2], res->dir_spread_deg);
    if (res->dir_spread_deg < HS_ALONG_SHOWN_DEG) {
        fprintf(out, "    along it: bias %+.1f +/- %.1f nT, scale (u^T D u) %+.5f +/- %.5f\n", res->bias_along_nT,
                res->bias_along_sigma_nT, res->scale_along, res->scale_along_sigma);
        fprintf(out, "    backward run: bias %+.1f +/- %.1f nT, scale %+.5f +/- %.5f\n", res->bwd_bias_along_nT,
                res->bwd_bias_along_sigma_nT, res->bwd_scale_along, res->bwd_scale_along_sigma);
        fprintf(out, "    -> bias along the field %s, scale along the field %s\n",
                res->along_bias_determined ? "determined (runs agree)" : "NOT determined",
                res->along_scale_determined ? "determined (runs agree)" : "NOT determined");
    }
}

/* Residuals before and after, against the truth's floor. */
static void report_residuals(FILE *out, const hs_replay_result_t *res)
{
    fprintf(out, "\n  residual |B| - href, RMS over %zu valid samples (measured, not outliers):\n", res->n_valid);
    fprintf(out, "    raw %.1f nT, with the final estimate %.1f nT, online (estimate of the "
                 "moment) %.1f nT\n",
            res->rms_raw, res->rms_final, res->rms_online);
    fprintf(out, "    over the %lu used samples: raw %.1f nT, final %.1f nT; over all %zu measured "
                 "samples, outliers too: final %.1f nT\n",
            (unsigned long)res->counters.used, res->rms_raw_used, res->rms_final_used, res->n_measured,
            res->rms_final_all);
    if (res->n_flagged_final > 0) {
        fprintf(out, "    %zu measured samples lie beyond the gate even with the final estimate "
                     "(flagged in residuals.csv)\n",
                res->n_flagged_final);
    }
    if (res->have_truth) {
        fprintf(out, "    truth file: %d of %d parameters beyond %.0f sigma; noise floor %.1f nT "
                     "(final / floor = %.3f)\n",
                res->truth_beyond, res->n_states, HS_TRUTH_Z, res->truth_floor_nT, res->rms_final / res->truth_floor_nT);
    }
}

/* What the filter learnt about its assumptions: jumps, noise, drift, lag. */
static void report_adapt(FILE *out, const hs_replay_result_t *res)
{
    const magcal_adapt_info_t *a = &res->adapt;
    if (!res->have_adapt) {
        return;
    }
    if (res->bias_prior_from_log || res->bias_bound_from_log) {
        fprintf(out, "\n  bias prior from the log (raw RMS of |B| - |H| %.0f nT): sigma %.0f nT%s, bound %.0f nT%s\n",
                res->raw_rms_prior_nT, (double)res->cfg.init_bias_sigma_nT,
                res->bias_prior_from_log ? " (2 x raw RMS)" : " (default)", (double)res->cfg.max_bias_nT,
                res->bias_bound_from_log ? " (3 x prior)" : " (default)");
    }
    if (a->jumps > 0) {
        fprintf(out, "\n  bias jumps found: %lu, the last at t = %.1f s of (%.0f, %.0f, %.0f) nT\n",
                (unsigned long)a->jumps, (double)a->last_jump_t_us * 1e-6, (double)a->last_jump_nT[0],
                (double)a->last_jump_nT[1], (double)a->last_jump_nT[2]);
        fprintf(out, "  (the bias is not compared with the backward run, which ends with the bias before "
                     "the jumps)\n");
    } else {
        fprintf(out, "\n  bias jumps found: none\n");
    }
    fprintf(out, "  noise learnt: %.2f x the configured, (%.1f, %.1f, %.1f) nT\n", (double)a->noise_scale,
            (double)a->noise_nT[0], (double)a->noise_nT[1], (double)a->noise_nT[2]);
    fprintf(out, "  bias drift: (%.2f, %.2f, %.2f) nT/h; bias random walk in use %.3g nT/sqrt(s)\n",
            (double)a->bias_drift_nT_h[0], (double)a->bias_drift_nT_h[1], (double)a->bias_drift_nT_h[2],
            (double)a->bias_rw_nT_sqrt_s);
    if (res->lag_auto) {
        char trial[64] = "";
        if (res->lag_trial_rows < res->samples) {
            (void)snprintf(trial, sizeof trial, "; over the first %zu rows", res->lag_trial_rows);
        }
        fprintf(out, "  duty lag: %d chosen by likelihood (log-likelihood %.1f above lag %d; "
                     "-2 log L lag 0 %.1f, lag 1 %.1f; online residual %.1f / %.1f nT%s); --lag forces one\n",
                res->lag, 0.5 * fabs(res->lag_nll[0] - res->lag_nll[1]), 1 - res->lag, res->lag_nll[0],
                res->lag_nll[1], res->lag_rms_online[0], res->lag_rms_online[1], trial);
    }
    if (res->model != MAGCAL_MODEL_9) {
        fprintf(out, "  duty lag in use: %u (log-likelihood of the other lag against it: %.1f)\n",
                (unsigned)a->lag, (double)a->lag_evidence);
    }
}

/* Components the final estimate holds at their plausibility bound: the
 * bound is narrower than these data (the update does not cross it). */
static void report_bounds(FILE *out, const hs_replay_result_t *res)
{
    if (res->at_bound == 0u) {
        return;
    }
    fprintf(out, "\n  at the plausibility bound:");
    for (int i = 0; i < res->model; ++i) {
        if ((res->at_bound >> i) & 1u) {
            fprintf(out, " %s", hs_replay_state_name(res->model, i));
        }
    }
    fprintf(out, " (|b| <= %.0f nT, |K| <= %.0f nT): the data want more; widen --max-bias / --max-k, "
                 "or check the log's units\n",
            (double)res->cfg.max_bias_nT, (double)res->cfg.max_k_nT);
}

/* The model does not fit: the evidence and the likely cause. */
static void report_misfit(FILE *out, const hs_replay_result_t *res)
{
    const magcal_adapt_info_t *a = &res->adapt;
    fprintf(out, "\n  converged: NO -- the model does not fit these data\n");
    fprintf(out, "    evidence: model-mismatch flag on %zu of the last %zu samples; "
                 "lag log-likelihood ratio %.1f (limit %.1f), innovation autocorrelation %.2f "
                 "(limit %.2f), noise scale %.2f (limit %.2f)\n",
            res->tail_mismatch, res->tail_samples, (double)a->lag_evidence, (double)res->cfg.fit_lag_llr,
            (double)a->autocorr, (double)res->cfg.fit_autocorr, (double)a->noise_scale,
            (double)res->cfg.noise_scale_max);
    if (res->misfit_bits & MAGCAL_MISFIT_LAG) {
        fprintf(out, "    likely cause: the duty lag: the other lag (--lag %d) explains the data far better\n",
                res->lag == 1 ? 0 : 1);
    }
    if (res->misfit_bits & MAGCAL_MISFIT_CORRELATED) {
        fprintf(out, "    likely cause: an unmodelled variation (temperature, drift beyond its limit) "
                     "or a model too small (try --model 18)\n");
    }
    if (res->misfit_bits & MAGCAL_MISFIT_NOISE) {
        fprintf(out, "    likely cause: the residual is far above the noise (check --noise, the reference "
                     "field, the time base)\n");
    }
    if (res->misfit_bits & MAGCAL_MISFIT_ATTITUDE) {
        fprintf(out, "    likely cause: the attitude error is understated (the vector residual across the "
                     "field is beyond att_sigma_deg)\n");
    }
}

/* The warm start and the convergence. */
static void report_start_and_convergence(FILE *out, const hs_replay_result_t *res)
{
    if (res->warm_start > 0 && res->warm_loaded) {
        fprintf(out, "\n  warm start: %s solution of the first %ld samples%s loaded at t = %.1f s\n",
                res->warm_vector ? "vector batch (magcal_vbatch)" : "batch TWOSTEP", res->warm_start,
                res->warm_vector ? " with an attitude" : "", res->warm_loaded_at_s);
    } else if (res->warm_start > 0 && res->warm_status == (int)MAGCAL_BATCH_ERR_NOT_SOLVED) {
        fprintf(out, "\n  warm start: none (fewer than %ld usable samples); the filter started from the prior\n",
                res->warm_start);
    } else if (res->warm_start > 0) {
        fprintf(out, "\n  warm start: not loaded (batch solve: %s); the filter started from the prior\n",
                magcal_batch_status_str((magcal_status_t)res->warm_status));
    }
    report_bounds(out, res);
    if (res->model_misfit) {
        report_misfit(out, res);
    } else if (res->converged) {
        fprintf(out, "\n  converged: yes, since t = %.1f s\n", res->converged_at_s);
    } else {
        fprintf(out, "\n  converged: NO (the sigmas did not all reach the thresholds %g nT, %g, "
                     "%g nT)\n",
                (double)res->cfg.conv_bias_sigma_nT, (double)res->cfg.conv_d_sigma, (double)res->cfg.conv_k_sigma_nT);
    }
}

/* The names of the parameters with a verdict, space-separated. */
static void report_names(FILE *out, const hs_replay_result_t *res, hs_det_t which)
{
    for (int i = 0; i < res->n_states; ++i) {
        if (res->det[i] == which) {
            fprintf(out, "%s ", hs_replay_param_name(res, i));
        }
    }
}

/* What the log determines, and the hints. */
static void report_conclusion(FILE *out, const hs_replay_result_t *res)
{
    if (res->counters.used == 0) {
        fprintf(out, "  NO SAMPLE USED: every sample was rejected (see the counts above); the values are the\n"
                     "    prior, nothing is determined by this log.\n");
        return;
    }
    int n_none = 0, n_weak = 0;
    for (int i = 0; i < res->n_states; ++i) {
        n_none += res->det[i] == HS_DET_NONE;
        n_weak += res->det[i] == HS_DET_WEAK;
    }
    if (n_none > 0) {
        fprintf(out, "  NOT DETERMINED by this log: ");
        report_names(out, res, HS_DET_NONE);
        fprintf(out, "\n    treat these values as unknown. Criteria: sigma above %.0f %% of the prior "
                     "(--init-sigma),\n    or the run over the log backwards disagrees by more "
                     "than %.0f sigma or keeps the prior, or\n    the value lies more than %.0f prior "
                     "sigmas from its initial value.\n",
                100.0 * HS_DET_NONE_RATIO, HS_DET_FWD_BWD_Z, HS_DET_PRIOR_Z);
    }
    if (n_weak > 0) {
        fprintf(out, "  weakly determined (sigma %.0f-%.0f %% of the prior): ", 100.0 * HS_DET_WEAK_RATIO,
                100.0 * HS_DET_NONE_RATIO);
        report_names(out, res, HS_DET_WEAK);
        fputc('\n', out);
    }
    if (n_none == 0 && n_weak == 0) {
        fprintf(out, "  every parameter is determined (sigma below %.0f %% of its prior)\n", 100.0 * HS_DET_WEAK_RATIO);
    }
    if (res->rms_raw > (double)res->cfg.init_bias_sigma_nT) {
        fprintf(out, "  hint: the raw residual (%.0f nT RMS) exceeds the bias prior (%.0f nT): a bias "
                     "that large\n    is improbable to the filter. Try --init-sigma with a larger bias "
                     "sigma; if the answer\n    then moves beyond its sigmas, the log does not "
                     "determine it.\n",
                res->rms_raw, (double)res->cfg.init_bias_sigma_nT);
    }
    if (res->dir_spread_deg < HS_LOCKED_SPREAD_DEG && res->counters.used > 0) {
        fprintf(out, "  the field hardly moved in the sensor frame (%.1f deg): at most the bias and "
                     "scale along it\n    are observable, the other combinations are not.\n",
                res->dir_spread_deg);
    }
}

void hs_replay_print_summary(FILE *out, const hs_replay_opts_t *o, const hs_log_t *log,
                             const hs_replay_result_t *res)
{
    report_input(out, o, log, res);
    fprintf(out, "\n  estimate (1 sigma)                sigma/  fwd-bwd\n"
                 "                                    prior   (sigmas)  verdict\n");
    for (int i = 0; i < res->n_states; ++i) {
        report_parameter(out, res, i);
    }
    report_terms(out, log, res);
    report_misalignment(out, log, res);
    report_direction(out, res);
    report_residuals(out, res);
    report_start_and_convergence(out, res);
    report_adapt(out, res);
    report_conclusion(out, res);
}
