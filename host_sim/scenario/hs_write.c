/* SPDX-License-Identifier: Apache-2.0 */
/* Writers of the scenario generator: the log CSV (hs_scenario_write) and
 * the truth JSON. Optional columns and truth sections appear only when
 * their term is on, so a scenario without them writes the same bytes as
 * before they existed. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "hs_json.h"
#include "hs_scenario.h"
#include "hs_scn_util.h"
#include "hs_text.h"

/* Columns of the log; the optional ones in this order after utc. */
#define HS_LOG_BASE_COLUMNS "t,bx,by,bz,ux,uy,uz,href,lat,lon,alt,utc"

typedef struct {
    FILE *log;              /* NULL: no log, only the spike list */
    const hs_scenario_t *sc;
    int att_aniso;          /* per-axis sigma columns */
    uint64_t *spikes;       /* indices of the spiked samples */
    size_t n_spikes, cap_spikes;
    int oom;
} hs_writer_t;

static void write_header(FILE *f, const hs_scenario_t *sc)
{
    fprintf(f, "# host_sim generate: scenario '%s', file '%s', seed %llu, mode %s\n", sc->name, sc->source,
            (unsigned long long)sc->seed, hs_mode_name(sc->mode));
    fprintf(f, "# b in nT (sensor frame, raw), u duty [-1,1], href |IGRF| nT, lat/lon geodetic deg, alt km (WGS84)\n");
    if ((sc->temp_profile != HS_TEMP_NONE && sc->temp_column) || sc->n_aux > 0) {
        fprintf(f, "# temp: sensor temperature telemetry, C; aux1, aux2: auxiliary currents, A\n");
    }
    if (sc->att_frame != HS_ATT_NONE) {
        fprintf(f, "# q: attitude, body from %s, scalar first (v_body = R(q) v_%s), empty in a star-tracker "
                   "outage; att_sigma_deg: one sigma per body axis; h: reference field in %s, nT\n",
                hs_att_frame_name(sc->att_frame), hs_att_frame_name(sc->att_frame),
                hs_att_frame_name(sc->att_frame));
    }
    fputs(HS_LOG_BASE_COLUMNS, f);
    if (sc->temp_profile != HS_TEMP_NONE && sc->temp_column) {
        fputs(",temp", f);
    }
    for (int j = 0; j < sc->n_aux; ++j) {
        fprintf(f, ",aux%d", j + 1);
    }
    if (sc->att_frame != HS_ATT_NONE) {
        fputs(",qw,qx,qy,qz,att_sigma_deg", f);
        if (hs_scn_att_aniso(sc)) {
            fputs(",att_sigma_x_deg,att_sigma_y_deg,att_sigma_z_deg", f);
        }
        fputs(",hx,hy,hz", f);
    }
    fputc('\n', f);
}

static void write_extra_columns(FILE *f, const hs_writer_t *w, const hs_sample_t *s)
{
    const hs_scenario_t *sc = w->sc;
    if (sc->temp_profile != HS_TEMP_NONE && sc->temp_column) {
        fprintf(f, ",%.4f", s->temp_log_C);
    }
    for (int j = 0; j < sc->n_aux; ++j) {
        fprintf(f, ",%.6f", s->aux_log_A[j]);
    }
    if (sc->att_frame != HS_ATT_NONE) {
        const double f_sig = sc->att_sigma_factor;
        if (s->att_valid) {
            const double smax = fmax(s->att_sigma_deg[0], fmax(s->att_sigma_deg[1], s->att_sigma_deg[2]));
            fprintf(f, ",%.10f,%.10f,%.10f,%.10f,%.6f", s->q_log[0], s->q_log[1], s->q_log[2], s->q_log[3],
                    f_sig * smax);
            if (w->att_aniso) {
                fprintf(f, ",%.6f,%.6f,%.6f", f_sig * s->att_sigma_deg[0], f_sig * s->att_sigma_deg[1],
                        f_sig * s->att_sigma_deg[2]);
            }
        } else {
            fputs(",,,,,", f);
            if (w->att_aniso) {
                fputs(",,,", f);
            }
        }
        fprintf(f, ",%.4f,%.4f,%.4f", s->h_ref_nT[0], s->h_ref_nT[1], s->h_ref_nT[2]);
    }
}

static int write_row(const hs_sample_t *s, void *ctx)
{
    hs_writer_t *w = (hs_writer_t *)ctx;
    if (s->spike) {
        if (w->n_spikes == w->cap_spikes) {
            const size_t cap = w->cap_spikes > 0 ? 2 * w->cap_spikes : 256;
            uint64_t *p = realloc(w->spikes, cap * sizeof *p);
            if (p == NULL) {
                w->oom = 1;
                return 1;
            }
            w->spikes = p;
            w->cap_spikes = cap;
        }
        w->spikes[w->n_spikes++] = s->index;
    }
    FILE *f = w->log;
    if (f == NULL) {
        return 0;
    }
    fprintf(f, "%.6f,", s->t_s);
    if (s->missing) {
        fputs(",,,", f);
    } else {
        fprintf(f, "%.4f,%.4f,%.4f,", s->b_nT[0], s->b_nT[1], s->b_nT[2]);
    }
    fprintf(f, "%.6f,%.6f,%.6f,%.4f,%.8f,%.8f,%.6f,%s", s->duty[0], s->duty[1], s->duty[2], s->href_nT,
            s->lat_deg, s->lon_deg, s->alt_km, s->utc);
    write_extra_columns(f, w, s);
    fputc('\n', f);
    return ferror(f) ? 1 : 0;
}

static void json_vec(FILE *f, const double *v, int n)
{
    fputc('[', f);
    for (int i = 0; i < n; ++i) {
        fputs(i ? ", " : "", f);
        hs_json_num(f, v[i]);
    }
    fputc(']', f);
}

static void json_mat3(FILE *f, const double m[3][3])
{
    fputc('[', f);
    for (int i = 0; i < 3; ++i) {
        fprintf(f, "%s", i ? ", " : "");
        json_vec(f, m[i], 3);
    }
    fputc(']', f);
}

/* The sections of the adaptive-filter terms (each only when on). */
static void truth_adaptive(FILE *f, const hs_scenario_t *sc, const hs_truth_t *tr, const uint64_t *spike_index,
                           size_t n_spike)
{
    if (hs_scn_any_nonzero(sc->noise_nominal_nT, 3)) {
        fprintf(f, ",\n  \"noise_nominal_nT\": ");
        json_vec(f, sc->noise_nominal_nT, 3);
    }
    if (sc->duty_mask[0] != 1.0 || sc->duty_mask[1] != 1.0 || sc->duty_mask[2] != 1.0) {
        fprintf(f, ",\n  \"duty_mask\": ");
        json_vec(f, sc->duty_mask, 3);
    }
    const int d_time = hs_scn_D_time_varies(sc);
    if (d_time) {
        fprintf(f, ",\n  \"D_variation\": {\"drift_per_h\": ");
        json_vec(f, sc->D_drift_h, 6);
        fprintf(f, ", \"wave_period_s\": %.10g, \"wave_amplitude\": ", sc->D_wave[0]);
        json_vec(f, sc->D_wave + 1, 6);
        fputc('}', f);
    }
    if (d_time || (sc->temp_profile != HS_TEMP_NONE && hs_scn_any_nonzero(sc->D_temp_C, 3))) {
        fprintf(f, ",\n  \"D_final\": ");
        json_vec(f, tr->D_final, 6);
    }
    if (sc->spike_rate > 0.0) {
        fprintf(f, ",\n  \"spikes\": {\"rate\": %.10g, \"size_nT\": ", sc->spike_rate);
        json_vec(f, sc->spike_size_nT, 2);
        fprintf(f, ", \"axis\": \"%s\", \"samples\": %llu, \"indices\": [", hs_spike_axis_name(sc->spike_axis),
                (unsigned long long)tr->spikes);
        for (size_t j = 0; j < n_spike; ++j) {
            fprintf(f, "%s%llu", j ? ", " : "", (unsigned long long)spike_index[j]);
        }
        fprintf(f, "]}");
    }
}

/* Temperature, auxiliary channels and attitude output (each only when on). */
static void truth_inputs(FILE *f, const hs_scenario_t *sc, const hs_truth_t *tr)
{
    const double sun_frac = tr->samples > 0 ? (double)tr->sunlit / (double)tr->samples : 0.0;
    if (sc->temp_profile != HS_TEMP_NONE) {
        fprintf(f, ",\n  \"temperature\": {\"profile\": \"%s\", \"mean_C\": %.10g, \"amplitude_C\": %.10g, "
                   "\"tau_s\": %.10g, \"noise_C\": %.10g, \"lsb_C\": %.10g, \"ref_C\": %.10g, \"bias_coef_nT_per_C\": ",
                hs_temp_profile_name(sc->temp_profile), sc->temp_mean_C, sc->temp_amplitude_C, sc->temp_tau_s,
                sc->temp_noise_C, sc->temp_lsb_C, sc->temp_ref_C);
        json_vec(f, sc->bias_temp_nT_C, 3);
        fprintf(f, ", \"D_coef_per_C\": ");
        json_vec(f, sc->D_temp_C, 3);
        fprintf(f, ", \"true_min_C\": %.6f, \"true_max_C\": %.6f, \"true_mean_C\": %.6f, \"sunlit_fraction\": %.6f%s}",
                tr->temp_min_C, tr->temp_max_C, tr->temp_mean_C, sun_frac,
                sc->temp_column ? "" : ", \"column\": false");
    }
    if (sc->n_aux > 0) {
        fprintf(f, ",\n  \"aux\": [");
        for (int j = 0; j < sc->n_aux; ++j) {
            const hs_aux_t *a = &sc->aux[j];
            fprintf(f, "%s{\"column\": \"aux%d\", \"sun_A\": %.10g, \"eclipse_A\": %.10g, \"panel\": ", j ? ", " : "",
                    j + 1, a->sun_A, a->eclipse_A);
            json_vec(f, a->panel, 3);
            fprintf(f, ", \"noise_A\": %.10g, \"lsb_A\": %.10g, \"G_nT_per_A\": ", a->noise_A, a->lsb_A);
            json_vec(f, a->G_nT_A, 3);
            fputc('}', f);
        }
        fprintf(f, "],\n  \"sunlit_fraction\": %.6f", sun_frac);
    }
    if (sc->att_frame != HS_ATT_NONE) {
        fprintf(f, ",\n  \"attitude_output\": {\"frame\": \"%s\", \"quaternion\": \"body from %s, scalar first, "
                   "Hamilton: v_body = R(q) v_%s, w >= 0\", \"error\": \"q_log = q(theta) q_true, theta ~ N(0, sigma^2) "
                   "per body axis, white\", \"sigma_deg\": ",
                hs_att_frame_name(sc->att_frame), hs_att_frame_name(sc->att_frame), hs_att_frame_name(sc->att_frame));
        json_vec(f, sc->att_sigma_deg, 3);
        fprintf(f, ", \"sigma_max_deg\": %.10g, \"sigma_factor\": %.10g, \"outage\": {\"period_s\": %.10g, "
                   "\"duration_s\": %.10g, \"start_s\": %.10g}, \"samples\": %llu, \"error_rms_deg\": ",
                sc->att_sigma_max_deg, sc->att_sigma_factor, sc->att_outage_s[0], sc->att_outage_s[1],
                sc->att_outage_s[2], (unsigned long long)tr->att_samples);
        hs_json_num(f, tr->att_err_rms_deg);
        fputc('}', f);
    }
}

int hs_scenario_write_truth_json(const hs_scenario_t *sc, const hs_truth_t *tr, const uint64_t *spike_index,
                                 size_t n_spike, FILE *f)
{
    double mis[3][3];
    hs_scenario_misalignment(sc, mis);
    double(*steps)[4] = malloc(sizeof sc->bias_step);
    if (steps == NULL) {
        return -1;
    }
    hs_scn_sorted_steps(sc, steps);

    fprintf(f, "{\n  \"format\": \"magcal-scenario-truth-1\",\n  \"scenario\": ");
    hs_json_str(f, sc->name);
    fprintf(f, ",\n  \"file\": ");
    hs_json_str(f, sc->source);
    fprintf(f, ",\n  \"seed\": %llu,\n  \"mode\": \"%s\",\n", (unsigned long long)sc->seed, hs_mode_name(sc->mode));
    fprintf(f, "  \"rate_hz\": %.10g,\n  \"duration_s\": %.10g,\n  \"epoch\": ", sc->rate_hz, sc->duration_s);
    hs_json_str(f, sc->epoch);
    fprintf(f, ",\n  \"samples\": %llu,\n  \"valid_samples\": %llu,\n", (unsigned long long)tr->samples,
            (unsigned long long)tr->valid);
    fprintf(f, "  \"missing_samples\": %llu,\n  \"outlier_samples\": %llu,\n  \"saturated_samples\": %llu,\n",
            (unsigned long long)tr->missing, (unsigned long long)tr->outliers, (unsigned long long)tr->saturated);
    fprintf(f, "  \"bias_nT\": ");
    json_vec(f, sc->bias_nT, 3);
    fprintf(f, ",\n  \"D\": ");
    json_vec(f, sc->D, 6);
    fprintf(f, ",\n  \"K_nT\": ");
    json_mat3(f, sc->K_nT);
    fprintf(f, ",\n  \"lag\": %d,\n  \"noise_nT\": ", sc->lag);
    json_vec(f, sc->noise_nT, 3);
    fprintf(f, ",\n  \"lsb_nT\": %.10g,\n  \"range_nT\": %.10g,\n", sc->lsb_nT, sc->range_nT);
    fprintf(f, "  \"misalignment_deg\": ");
    json_vec(f, sc->misalign_deg, 3);
    fprintf(f, ",\n  \"misalignment_matrix\": ");
    json_mat3(f, mis);
    fprintf(f, ",\n  \"bias_steps\": [");
    for (int j = 0; j < sc->n_bias_steps; ++j) {
        fprintf(f, "%s{\"t_s\": %.10g, \"delta_nT\": ", j ? ", " : "", steps[j][0]);
        json_vec(f, &steps[j][1], 3);
        fputc('}', f);
    }
    free(steps);
    fprintf(f, "],\n  \"bias_drift\": {\"t0_s\": %.10g, \"rate_nT_per_h\": ", sc->drift_t0_s);
    json_vec(f, sc->drift_nT_h, 3);
    fprintf(f, "},\n  \"bias_final_nT\": ");
    json_vec(f, tr->bias_final_nT, 3);
    fprintf(f, ",\n  \"outlier_rate\": %.10g,\n  \"outlier_size_nT\": %.10g,\n  \"missing_rate\": %.10g,\n",
            sc->outlier_rate, sc->outlier_nT, sc->missing_rate);
    fprintf(f, "  \"noise_floor_nT\": %.6f,\n  \"noise_floor_eps_nT\": %.6f,\n", tr->noise_floor_nT,
            tr->noise_floor_eps_nT);
    fprintf(f, "  \"href_min_nT\": %.4f,\n  \"href_max_nT\": %.4f,\n", tr->href_min_nT, tr->href_max_nT);
    fprintf(f, "  \"orbit\": {\"alt_km\": %.10g, \"ecc\": %.10g, \"inc_deg\": %.10g, \"raan_deg\": %.10g, "
               "\"argp_deg\": %.10g, \"ma0_deg\": %.10g, \"j2\": %d, \"period_s\": %.6f, \"igrf_degree\": %d},\n",
            sc->alt_km, sc->ecc, sc->inc_deg, sc->raan_deg, sc->argp_deg, sc->ma0_deg, sc->j2, tr->orbit_period_s,
            sc->igrf_degree);
    fprintf(f, "  \"attitude\": {\"inertia_kg_m2\": ");
    json_vec(f, sc->inertia, 6);
    fprintf(f, ", \"q0\": ");
    json_vec(f, sc->q0, 4);
    fprintf(f, ", \"rate0_deg_s\": ");
    json_vec(f, sc->rate0_deg_s, 3);
    fprintf(f, ", \"att_step_s\": %.10g, \"mtq_max_Am2\": ", sc->att_step_s);
    json_vec(f, sc->mtq_max_Am2, 3);
    fprintf(f, ", \"rate_final_deg_s\": %.6f}", tr->rate_final_deg_s);
    truth_adaptive(f, sc, tr, spike_index, n_spike);
    truth_inputs(f, sc, tr);
    fprintf(f, "\n}\n");
    return ferror(f) ? -1 : 0;
}

static int write_truth_file(const hs_scenario_t *sc, const hs_truth_t *tr, const hs_writer_t *w, const char *path,
                            char *err, size_t errlen)
{
    FILE *f = fopen(path, "w");
    if (f == NULL) {
        hs_set_err(err, errlen, "%s: cannot open for writing", path);
        return -1;
    }
    const int wr = hs_scenario_write_truth_json(sc, tr, w->spikes, w->n_spikes, f);
    if (fclose(f) != 0 || wr != 0) {
        hs_set_err(err, errlen, "%s: write error", path);
        return -1;
    }
    return 0;
}

int hs_scenario_write(const hs_scenario_t *sc, const char *log_path, const char *truth_path, hs_truth_t *truth_out,
                      char *err, size_t errlen)
{
    hs_writer_t w;
    memset(&w, 0, sizeof w);
    w.sc = sc;
    w.att_aniso = hs_scn_att_aniso(sc);
    if (log_path != NULL) {
        w.log = fopen(log_path, "w");
        if (w.log == NULL) {
            hs_set_err(err, errlen, "%s: cannot open for writing", log_path);
            return -1;
        }
        write_header(w.log, sc);
    }
    hs_truth_t tr;
    int rc = hs_scenario_run(sc, write_row, &w, &tr, err, errlen);
    if (w.log != NULL) {
        const int bad = ferror(w.log);
        if ((fclose(w.log) != 0 || bad || rc == 1) && rc >= 0) {
            hs_set_err(err, errlen, "%s: write error", log_path);
            rc = -1;
        }
    }
    if (w.oom && rc >= 0) {
        hs_set_err(err, errlen, "out of memory for the spike list");
        rc = -1;
    }
    if (rc == 0 && truth_path != NULL) {
        rc = write_truth_file(sc, &tr, &w, truth_path, err, errlen);
    }
    free(w.spikes);
    if (rc != 0) {
        return -1;
    }
    if (truth_out != NULL) {
        *truth_out = tr;
    }
    return 0;
}
