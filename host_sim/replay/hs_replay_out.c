/* SPDX-License-Identifier: Apache-2.0 */
/* hs_replay_out: summary.json, residuals.csv and the human summary. */
#include <math.h>
#include <stdlib.h>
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
    case MAGCAL_REJ_BOUNDS: return "update would leave the plausibility bounds";
    case MAGCAL_REJ_COVARIANCE: return "covariance repaired, sample skipped";
    case MAGCAL_REJ_NUMERIC: return "numerical problem, sample skipped";
    default: return "other";
    }
}

static void json_num(FILE *f, double v)
{
    if (isfinite(v)) {
        fprintf(f, "%.10g", v);
    } else {
        fprintf(f, "null");
    }
}

static void json_arr(FILE *f, const magcal_real_t *v, int n)
{
    fputc('[', f);
    for (int i = 0; i < n; ++i) {
        if (i) {
            fputs(", ", f);
        }
        json_num(f, (double)v[i]);
    }
    fputc(']', f);
}

static void json_str(FILE *f, const char *s)
{
    fputc('"', f);
    for (; s && *s; ++s) {
        unsigned char c = (unsigned char)*s;
        if (c == '"' || c == '\\') {
            fprintf(f, "\\%c", c);
        } else if (c < 0x20) {
            fprintf(f, "\\u%04x", c);
        } else {
            fputc(c, f);
        }
    }
    fputc('"', f);
}

static void json_names(FILE *f, const hs_replay_result_t *res, hs_det_t which)
{
    fputc('[', f);
    int first = 1;
    for (int i = 0; i < res->model; ++i) {
        if (res->det[i] == which) {
            fprintf(f, "%s\"%s\"", first ? "" : ", ", hs_replay_state_name(res->model, i));
            first = 0;
        }
    }
    fputc(']', f);
}

int hs_replay_write_summary_json(const char *path, const hs_replay_opts_t *o, const hs_log_t *log,
                                 const hs_replay_result_t *res)
{
    FILE *f = fopen(path, "w");
    if (f == NULL) {
        return -1;
    }
    const magcal_estimate_t *e = &res->est;
    fprintf(f, "{\n  \"log\": ");
    json_str(f, o->log_path);
    fprintf(f, ",\n  \"options_files\": [");
    for (int i = 0; i < o->n_option_files; ++i) {
        if (i) {
            fputs(", ", f);
        }
        json_str(f, o->option_files[i]);
    }
    fprintf(f, "],\n  \"model\": %d,\n  \"model_auto\": %s,\n  \"lag\": %d,\n", res->model,
            res->model_auto ? "true" : "false", res->lag);
    fprintf(f, "  \"samples\": %zu,\n  \"used\": %lu,\n  \"rejected\": {", res->samples,
            (unsigned long)res->counters.used);
    int first = 1;
    for (int i = 0; i < MAGCAL_REJECT_COUNT; ++i) {
        magcal_status_t st = (magcal_status_t)(MAGCAL_REJ_B_NONFINITE - i);
        const char *name = magcal_status_str(st);
        if (strcmp(name, "MAGCAL_UNKNOWN") == 0) {
            continue;
        }
        fprintf(f, "%s\n    \"%s\": %lu", first ? "" : ",", name,
                (unsigned long)res->counters.rejected[i]);
        first = 0;
    }
    fprintf(f, "\n  },\n  \"log_lines\": %ld,\n  \"missing_samples\": %zu,\n", log->lines,
            log->missing);
    fprintf(f, "  \"bad_lines\": {\"total\": %zu", log->bad_total);
    for (int k = 0; k < HS_BAD_COUNT; ++k) {
        fprintf(f, ", \"%s\": %zu", hs_log_bad_key((hs_bad_t)k), log->bad[k]);
    }
    fprintf(f, "},\n  \"bias_nT\": ");
    json_arr(f, e->bias_nT, 3);
    fprintf(f, ",\n  \"bias_sigma_nT\": ");
    json_arr(f, e->bias_sigma_nT, 3);
    fprintf(f, ",\n  \"D\": ");
    json_arr(f, e->D, 6);
    fprintf(f, ",\n  \"D_sigma\": ");
    json_arr(f, e->D_sigma, 6);
    fprintf(f, ",\n  \"K_nT\": [");
    for (int i = 0; i < 3; ++i) {
        fprintf(f, i ? ", " : "");
        json_arr(f, e->K_nT[i], 3);
    }
    fprintf(f, "],\n  \"K_sigma_nT\": [");
    for (int i = 0; i < 3; ++i) {
        fprintf(f, i ? ", " : "");
        json_arr(f, e->K_sigma_nT[i], 3);
    }
    fprintf(f, "],\n  \"residual_rms_nT\": {\"raw\": ");
    json_num(f, res->rms_raw);
    fprintf(f, ", \"final\": ");
    json_num(f, res->rms_final);
    fprintf(f, ", \"online\": ");
    json_num(f, res->rms_online);
    fprintf(f, ", \"raw_used\": ");
    json_num(f, res->rms_raw_used);
    fprintf(f, ", \"final_used\": ");
    json_num(f, res->rms_final_used);
    fprintf(f, ", \"final_all\": ");
    json_num(f, res->rms_final_all);
    fprintf(f, ", \"valid_samples\": %zu, \"measured_samples\": %zu},\n", res->n_valid,
            res->n_measured);
    fprintf(f, "  \"converged\": %s,\n  \"converged_at_s\": ", res->converged ? "true" : "false");
    json_num(f, res->converged_at_s);
    fprintf(f, ",\n  \"first_converged_s\": ");
    json_num(f, res->first_converged_s);
    fprintf(f, ",\n  \"flagged_by_final_estimate\": %zu,\n", res->n_flagged_final);
    fprintf(f, "  \"along_field\": {\"direction\": [");
    for (int i = 0; i < 3; ++i) {
        fprintf(f, i ? ", " : "");
        json_num(f, res->mean_dir[i]);
    }
    fprintf(f, "], \"spread_deg\": ");
    json_num(f, res->dir_spread_deg);
    fprintf(f, ", \"bias_nT\": ");
    json_num(f, res->bias_along_nT);
    fprintf(f, ", \"bias_sigma_nT\": ");
    json_num(f, res->bias_along_sigma_nT);
    fprintf(f, ", \"scale\": ");
    json_num(f, res->scale_along);
    fprintf(f, ", \"scale_sigma\": ");
    json_num(f, res->scale_along_sigma);
    fprintf(f, ", \"backward_bias_nT\": ");
    json_num(f, res->bwd_bias_along_nT);
    fprintf(f, ", \"backward_bias_sigma_nT\": ");
    json_num(f, res->bwd_bias_along_sigma_nT);
    fprintf(f, ", \"backward_scale\": ");
    json_num(f, res->bwd_scale_along);
    fprintf(f, ", \"backward_scale_sigma\": ");
    json_num(f, res->bwd_scale_along_sigma);
    fprintf(f, ", \"bias_determined\": %s, \"scale_determined\": %s",
            res->along_bias_determined ? "true" : "false",
            res->along_scale_determined ? "true" : "false");
    fprintf(f, "},\n  \"not_determined\": ");
    json_names(f, res, HS_DET_NONE);
    fprintf(f, ",\n  \"inconsistent_forward_backward\": [");
    first = 1;
    for (int i = 0; i < res->model; ++i) {
        if (res->inconsistent[i]) {
            fprintf(f, "%s\"%s\"", first ? "" : ", ", hs_replay_state_name(res->model, i));
            first = 0;
        }
    }
    fprintf(f, "],\n  \"outside_prior\": [");
    first = 1;
    for (int i = 0; i < res->model; ++i) {
        if (res->implausible[i]) {
            fprintf(f, "%s\"%s\"", first ? "" : ", ", hs_replay_state_name(res->model, i));
            first = 0;
        }
    }
    fprintf(f, "],\n  \"backward\": {\"bias_nT\": ");
    json_arr(f, res->bwd_est.bias_nT, 3);
    fprintf(f, ", \"D\": ");
    json_arr(f, res->bwd_est.D, 6);
    fprintf(f, ", \"K_nT\": [");
    for (int i = 0; i < 3; ++i) {
        fprintf(f, i ? ", " : "");
        json_arr(f, res->bwd_est.K_nT[i], 3);
    }
    fprintf(f, "], \"used\": %lu},\n  \"fwd_bwd_z\": {", (unsigned long)res->bwd_counters.used);
    for (int i = 0; i < res->model; ++i) {
        fprintf(f, "%s\"%s\": ", i ? ", " : "", hs_replay_state_name(res->model, i));
        json_num(f, res->fwd_bwd_z[i]);
    }
    fprintf(f, "}");
    fprintf(f, ",\n  \"weakly_determined\": ");
    json_names(f, res, HS_DET_WEAK);
    fprintf(f, ",\n  \"sigma_over_prior\": {");
    for (int i = 0; i < res->model; ++i) {
        fprintf(f, "%s\"%s\": ", i ? ", " : "", hs_replay_state_name(res->model, i));
        json_num(f, res->sigma_ratio[i]);
    }
    const magcal_config_t *c = &res->cfg;
    fprintf(f, "},\n  \"config\": {\"sensor_noise_nT\": ");
    json_arr(f, c->sensor_noise_nT, 3);
    fprintf(f, ", \"ref_sigma_nT\": %g, \"ref_sigma_rel\": %g, \"per_sample_ref_sigma\": %s",
            (double)c->ref_sigma_nT, (double)c->ref_sigma_rel, log->have_href_sigma ? "true" : "false");
    fprintf(f, ", \"bias_rw_nT_sqrt_s\": %g, \"d_rw_sqrt_s\": %g, \"k_rw_nT_sqrt_s\": %g",
            (double)c->bias_rw_nT_sqrt_s, (double)c->d_rw_sqrt_s, (double)c->k_rw_nT_sqrt_s);
    fprintf(f, ", \"gate_nis\": %g, \"init_sigma\": [%g, %g, %g], \"sensor_range_nT\": %g",
            (double)c->gate_nis, (double)c->init_bias_sigma_nT, (double)c->init_d_sigma,
            (double)c->init_k_sigma_nT, (double)c->sensor_range_nT);
    fprintf(f, ", \"b_scale\": %g, \"duty_scale\": %g, \"reference\": \"%s\"}", o->log.b_scale,
            o->log.duty_scale, log->ref_from_igrf ? "igrf" : "href");
    if (res->have_truth) {
        fprintf(f, ",\n  \"truth\": {\"file\": ");
        json_str(f, o->truth_path);
        fprintf(f, ", \"beyond_3_sigma\": %d, \"noise_floor_nT\": ", res->truth_beyond);
        json_num(f, res->truth_floor_nT);
        fprintf(f, ", \"values\": {");
        for (int i = 0; i < res->model; ++i) {
            fprintf(f, "%s\"%s\": ", i ? ", " : "", hs_replay_state_name(res->model, i));
            json_num(f, res->truth[i]);
        }
        fprintf(f, "}, \"z\": {");
        for (int i = 0; i < res->model; ++i) {
            fprintf(f, "%s\"%s\": ", i ? ", " : "", hs_replay_state_name(res->model, i));
            json_num(f, res->truth_z[i]);
        }
        fprintf(f, "}");
        if (res->have_crb) {
            fprintf(f, ", \"crb_sigma\": {");
            for (int i = 0; i < res->model; ++i) {
                fprintf(f, "%s\"%s\": ", i ? ", " : "", hs_replay_state_name(res->model, i));
                json_num(f, res->crb_sigma[i]);
            }
            fprintf(f, "}, \"error_over_crb\": {");
            for (int i = 0; i < res->model; ++i) {
                double s;
                const double x = hs_replay_state_value(&res->est, res->model, i, &s);
                fprintf(f, "%s\"%s\": ", i ? ", " : "", hs_replay_state_name(res->model, i));
                json_num(f, (x - res->truth[i]) / res->crb_sigma[i]);
            }
            fprintf(f, "}");
        }
        fprintf(f, "}");
    }
#ifdef HS_REPLAY_HAVE_BATCH
    if (res->batch) {
        fprintf(f, ",\n  \"batch\": {\"status\": \"%s\", \"accepted\": %zu, \"gated\": %zu, \"rho\": [",
                magcal_batch_status_str((magcal_status_t)res->batch_status), res->batch_accepted,
                res->batch_gated);
        for (int i = 0; i < 3; ++i) {
            fprintf(f, "%s", i ? ", " : "");
            json_num(f, res->batch_rho[i]);
        }
        fprintf(f, "]}");
    }
#endif
    fprintf(f, ",\n  \"warm_start\": {\"samples\": %ld, \"loaded\": %s, \"loaded_at_s\": ", res->warm_start,
            res->warm_loaded ? "true" : "false");
    json_num(f, res->warm_loaded_at_s);
    fprintf(f, ", \"status\": \"%s\"}", magcal_batch_status_str((magcal_status_t)res->warm_status));
    fprintf(f, ",\n  \"run_time_s\": ");
    json_num(f, res->run_time_s);
    fprintf(f, "\n}\n");
    return fclose(f) == 0 ? 0 : -1;
}

int hs_replay_write_residuals_csv(const char *path, const hs_replay_result_t *res)
{
    FILE *f = fopen(path, "w");
    if (f == NULL) {
        return -1;
    }
    fprintf(f, "t_s,status,valid,used,href_nT,raw_nT,online_nT,final_nT,norm_innovation,"
               "flagged\n");
    for (size_t k = 0; k < res->n_pts; ++k) {
        const hs_replay_point_t *p = &res->pts[k];
        fprintf(f, "%.6f,%s,%d,%d,%.3f,", p->t_s, magcal_status_str((magcal_status_t)p->status),
                p->valid, p->status == MAGCAL_OK, p->href_nT);
        const double v[4] = {p->raw_nT, p->online_nT, p->final_nT, p->norm_innov};
        for (int i = 0; i < 4; ++i) {
            if (isfinite(v[i])) {
                fprintf(f, "%.4g", v[i]);
            }
            fputc(',', f);
        }
        fprintf(f, "%d\n", p->flagged);
    }
    return fclose(f) == 0 ? 0 : -1;
}

static const char *det_word(hs_det_t d)
{
    return d == HS_DET_NONE ? "NOT DETERMINED" : d == HS_DET_WEAK ? "weakly determined" : "determined";
}

void hs_replay_print_summary(FILE *out, const hs_replay_opts_t *o, const hs_log_t *log,
                             const hs_replay_result_t *res)
{
    const magcal_estimate_t *e = &res->est;
    fprintf(out, "host_sim replay %s\n", o->log_path);
    fprintf(out, "  log: %ld lines, %zu samples read, %zu bad lines skipped, %zu missing samples\n",
            log->lines, log->n, log->bad_total, log->missing);
    for (int k = 0; k < HS_BAD_COUNT; ++k) {
        if (log->bad[k] > 0) {
            fprintf(out, "        %zu x %s (first at line %ld)\n", log->bad[k],
                    hs_log_bad_str((hs_bad_t)k), log->first_bad_line[k]);
        }
    }
    fprintf(out, "  reference: %s%s\n", log->ref_from_igrf ? "IGRF-14 at lat/lon/alt/utc" : "href column",
            log->have_href_sigma ? ", with a per-sample sigma" : "");
    fprintf(out, "  filter: %d states%s, lag %d, noise %g/%g/%g nT, reference sigma %g nT, gate %g\n",
            res->model, res->model_auto ? " (chosen automatically)" : "", res->lag,
            (double)res->cfg.sensor_noise_nT[0], (double)res->cfg.sensor_noise_nT[1],
            (double)res->cfg.sensor_noise_nT[2], (double)res->cfg.ref_sigma_nT,
            (double)res->cfg.gate_nis);
    if (res->model_auto && res->model == MAGCAL_MODEL_9 && log->have_duty) {
        fprintf(out, "          (the duty columns are constant: torquer coupling cannot be separated "
                     "from the bias)\n");
    }
    unsigned long rejected = (unsigned long)(res->samples - res->counters.used);
    fprintf(out, "  samples: %zu, used %lu, rejected %lu\n", res->samples,
            (unsigned long)res->counters.used, rejected);
    for (int i = 0; i < MAGCAL_REJECT_COUNT; ++i) {
        if (res->counters.rejected[i] == 0) {
            continue;
        }
        magcal_status_t st = (magcal_status_t)(MAGCAL_REJ_B_NONFINITE - i);
        fprintf(out, "    %6lu  %-30s %s\n", (unsigned long)res->counters.rejected[i],
                magcal_status_str(st), reject_reason(st));
    }

    fprintf(out, "\n  estimate (1 sigma)                sigma/  fwd-bwd\n"
                 "                                    prior   (sigmas)  verdict\n");
    for (int i = 0; i < res->model; ++i) {
        double s;
        double v = hs_replay_state_value(e, res->model, i, &s);
        const char *name = hs_replay_state_name(res->model, i);
        char val[64];
        if (i < HS_N_BIAS) {
            snprintf(val, sizeof val, "%+9.1f +/- %7.1f nT", v, s);
        } else if (i < HS_N_BIAS + HS_N_D) {
            snprintf(val, sizeof val, "%+9.5f +/- %7.5f   ", v, s);
        } else {
            snprintf(val, sizeof val, "%+9.1f +/- %7.1f nT/duty", v, s);
        }
        char why[96] = "";
        if (res->det[i] == HS_DET_NONE) {
            const char *sep = " (";
            if (res->sigma_ratio[i] > HS_DET_NONE_RATIO) {
                strcat(why, sep);
                strcat(why, "sigma ~ prior");
                sep = ", ";
            }
            if (res->fwd_bwd_z[i] > HS_DET_FWD_BWD_Z) {
                strcat(why, sep);
                strcat(why, "runs disagree");
                sep = ", ";
            } else if (res->inconsistent[i] && res->sigma_ratio[i] <= HS_DET_NONE_RATIO) {
                strcat(why, sep);
                strcat(why, "backward run learns nothing");
                sep = ", ";
            }
            if (res->implausible[i]) {
                char t[48];
                snprintf(t, sizeof t, "%s%.0f prior sigmas off", sep, res->prior_z[i]);
                strcat(why, t);
            }
            strcat(why, ")");
        }
        char truth[96] = "";
        if (res->have_truth) {
            snprintf(truth, sizeof truth, "   truth %+.6g (%+.1f sigma%s)", res->truth[i],
                     res->truth_z[i], fabs(res->truth_z[i]) > HS_TRUTH_Z ? " !" : "");
            if (res->have_crb && isfinite(res->crb_sigma[i])) {
                const size_t used = strlen(truth);
                snprintf(truth + used, sizeof truth - used, " CRB %.3g, error/CRB %+.2f",
                         res->crb_sigma[i], (v - res->truth[i]) / res->crb_sigma[i]);
            }
        }
        fprintf(out, "    %-4s %-30s %5.2f  %6.1f    %s%s%s\n", name, val, res->sigma_ratio[i],
                res->fwd_bwd_z[i], det_word(res->det[i]), why, truth);
    }
    fprintf(out, "\n  field direction in the sensor frame: mean (%.3f, %.3f, %.3f), spread %.1f deg RMS\n",
            res->mean_dir[0], res->mean_dir[1], res->mean_dir[2], res->dir_spread_deg);
    if (res->dir_spread_deg < HS_ALONG_SHOWN_DEG) {
        fprintf(out, "    along it: bias %+.1f +/- %.1f nT, scale (u^T D u) %+.5f +/- %.5f\n",
                res->bias_along_nT, res->bias_along_sigma_nT, res->scale_along, res->scale_along_sigma);
        fprintf(out, "    backward run: bias %+.1f +/- %.1f nT, scale %+.5f +/- %.5f\n",
                res->bwd_bias_along_nT, res->bwd_bias_along_sigma_nT, res->bwd_scale_along,
                res->bwd_scale_along_sigma);
        fprintf(out, "    -> bias along the field %s, scale along the field %s\n",
                res->along_bias_determined ? "determined (runs agree)" : "NOT determined",
                res->along_scale_determined ? "determined (runs agree)" : "NOT determined");
    }
    fprintf(out, "\n  residual |B| - href, RMS over %zu valid samples (measured, not outliers):\n",
            res->n_valid);
    fprintf(out, "    raw %.1f nT, with the final estimate %.1f nT, online (estimate of the "
                 "moment) %.1f nT\n",
            res->rms_raw, res->rms_final, res->rms_online);
    fprintf(out, "    over the %lu used samples: raw %.1f nT, final %.1f nT; over all %zu measured "
                 "samples, outliers too: final %.1f nT\n",
            (unsigned long)res->counters.used, res->rms_raw_used, res->rms_final_used,
            res->n_measured, res->rms_final_all);
    if (res->n_flagged_final > 0) {
        fprintf(out, "    %zu measured samples lie beyond the gate even with the final estimate "
                     "(flagged in residuals.csv)\n",
                res->n_flagged_final);
    }
    if (res->have_truth) {
        fprintf(out, "    truth file: %d of %d parameters beyond %.0f sigma; noise floor %.1f nT "
                     "(final / floor = %.3f)\n",
                res->truth_beyond, res->model, HS_TRUTH_Z, res->truth_floor_nT,
                res->rms_final / res->truth_floor_nT);
    }
    if (res->warm_start > 0 && res->warm_loaded) {
        fprintf(out, "\n  warm start: batch TWOSTEP solution of the first %ld samples loaded at t = %.1f s\n",
                res->warm_start, res->warm_loaded_at_s);
    } else if (res->warm_start > 0 && res->warm_status == (int)MAGCAL_BATCH_ERR_NOT_SOLVED) {
        fprintf(out, "\n  warm start: none (fewer than %ld usable samples); the filter started from the prior\n",
                res->warm_start);
    } else if (res->warm_start > 0) {
        fprintf(out, "\n  warm start: not loaded (batch solve: %s); the filter started from the prior\n",
                magcal_batch_status_str((magcal_status_t)res->warm_status));
    }
    if (res->converged) {
        fprintf(out, "\n  converged: yes, since t = %.1f s\n", res->converged_at_s);
    } else {
        fprintf(out, "\n  converged: NO (the sigmas did not all reach the thresholds %g nT, %g, "
                     "%g nT)\n",
                (double)res->cfg.conv_bias_sigma_nT, (double)res->cfg.conv_d_sigma,
                (double)res->cfg.conv_k_sigma_nT);
    }
    int n_none = 0, n_weak = 0;
    for (int i = 0; i < res->model; ++i) {
        n_none += res->det[i] == HS_DET_NONE;
        n_weak += res->det[i] == HS_DET_WEAK;
    }
    if (n_none > 0) {
        fprintf(out, "  NOT DETERMINED by this log: ");
        for (int i = 0; i < res->model; ++i) {
            if (res->det[i] == HS_DET_NONE) {
                fprintf(out, "%s ", hs_replay_state_name(res->model, i));
            }
        }
        fprintf(out, "\n    treat these values as unknown. Criteria: sigma above %.0f %% of the prior "
                     "(--init-sigma),\n    or the run over the log backwards disagrees by more "
                     "than %.0f sigma or keeps the prior, or\n    the value lies more than %.0f prior "
                     "sigmas from its initial value.\n",
                100.0 * HS_DET_NONE_RATIO, HS_DET_FWD_BWD_Z, HS_DET_PRIOR_Z);
    }
    if (n_weak > 0) {
        fprintf(out, "  weakly determined (sigma %.0f-%.0f %% of the prior): ",
                100.0 * HS_DET_WEAK_RATIO, 100.0 * HS_DET_NONE_RATIO);
        for (int i = 0; i < res->model; ++i) {
            if (res->det[i] == HS_DET_WEAK) {
                fprintf(out, "%s ", hs_replay_state_name(res->model, i));
            }
        }
        fputc('\n', out);
    }
    if (n_none == 0 && n_weak == 0) {
        fprintf(out, "  every parameter is determined (sigma below %.0f %% of its prior)\n",
                100.0 * HS_DET_WEAK_RATIO);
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
