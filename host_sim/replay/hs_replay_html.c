/* SPDX-License-Identifier: Apache-2.0 */
/* hs_replay_html: report.html, the replay for a person with a browser: one
 * self-contained file (no network, no script library) with the summary
 * table and the figures of this run embedded as base64 PNG. A small inline
 * script counts, once the page has loaded, the figures the browser decoded
 * and writes the count into the title ("... (9/9 figures)"); the browser
 * test of the report reads it (test/replay/test_report_browser.sh). */
#define _POSIX_C_SOURCE 200809L

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "hs_replay.h"

#define HS_HTML_DEG_PER_RAD 57.29577951308232

#define HS_B64_LINE 76

/* Text with the HTML specials escaped (a file name, a column name). */
static void html_text(FILE *f, const char *s)
{
    for (; s != NULL && *s != '\0'; ++s) {
        switch (*s) {
        case '<': fputs("&lt;", f); break;
        case '>': fputs("&gt;", f); break;
        case '&': fputs("&amp;", f); break;
        case '"': fputs("&quot;", f); break;
        default: fputc(*s, f); break;
        }
    }
}

/* The file at path as base64 (RFC 4648). 0, or -1 if it cannot be read. */
static int base64_file(FILE *out, const char *path)
{
    static const char tab[] = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    FILE *in = fopen(path, "rb");
    if (in == NULL) {
        return -1;
    }
    unsigned char b[3];
    size_t n, col = 0;
    while ((n = fread(b, 1, 3, in)) > 0) {
        const unsigned v = ((unsigned)b[0] << 16) | ((n > 1 ? (unsigned)b[1] : 0u) << 8) | (n > 2 ? b[2] : 0u);
        char q[4] = {tab[(v >> 18) & 63u], tab[(v >> 12) & 63u], n > 1 ? tab[(v >> 6) & 63u] : '=',
                     n > 2 ? tab[v & 63u] : '='};
        fwrite(q, 1, 4, out);
        col += 4;
        if (col >= HS_B64_LINE) {
            fputc('\n', out);
            col = 0;
        }
        if (n < 3) {
            break;
        }
    }
    const int bad = ferror(in);
    fclose(in);
    return bad ? -1 : 0;
}

static void row2(FILE *f, const char *key, const char *value)
{
    fprintf(f, "<tr><th>%s</th><td>", key);
    html_text(f, value);
    fputs("</td></tr>\n", f);
}

/* The log: file, counts, time span, sources, filters. */
static void table_log(FILE *f, const hs_replay_opts_t *o, const hs_log_t *log, const hs_replay_result_t *res)
{
    static const char *const tsrc[] = {"t only", "utc column", "unix column", "gps column", "t + --epoch"};
    static const char *const psrc[] = {"none", "lat/lon/alt", "ECEF", "ECI (GMST)"};
    char v[512], a[40], b[40];
    fputs("<h2>Log</h2>\n<table class=\"kv\">\n", f);
    row2(f, "log", o->log_path);
    snprintf(v, sizeof v, "%ld lines, %zu rows used as samples, %zu bad lines skipped, %zu missing samples",
             log->lines, log->n, log->bad_total, log->missing);
    row2(f, "read", v);
    hs_format_utc(log->unix_first_s, a, sizeof a);
    hs_format_utc(log->unix_last_s, b, sizeof b);
    snprintf(v, sizeof v, "%s to %s (%.1f s)", a, b, res->t_last_s - res->t_first_s);
    row2(f, "time span (UTC)", v);
    snprintf(v, sizeof v, "time from the %s; reference %s%s", tsrc[log->time_source],
             log->ref_from_igrf ? "IGRF-14 at the position from " : "href column",
             log->ref_from_igrf ? psrc[log->pos_source] : "");
    row2(f, "sources", v);
    snprintf(v, sizeof v, "--from %zu, --to %zu, --where %zu, --decimate %zu rows left out", log->filtered_from,
             log->filtered_to, log->filtered_where, log->filtered_decimate);
    row2(f, "filters", v);
    if (o->log.duty_path != NULL) {
        snprintf(v, sizeof v, "%s: %zu rows; %zu samples without a duty (none yet, or older than %g s)",
                 o->log.duty_path, log->duty_rows, log->duty_unknown, o->log.duty_max_age_s);
        row2(f, "duty log", v);
    }
    snprintf(v, sizeof v, "%d states%s, lag %d; %zu samples, %lu used", res->model,
             res->model_auto ? " (chosen automatically)" : "", res->lag, res->samples,
             (unsigned long)res->counters.used);
    row2(f, "filter", v);
    if ((res->terms & MAGCAL_TERMS_ALL) != 0u || log->have_temp) {
        /* the temperature and auxiliary terms: which, T0, the range, the verdicts */
        size_t used = 0;
        v[0] = '\0';
        for (unsigned bit = 1u, k = 0; bit <= MAGCAL_TERMS_ALL && used < sizeof v; bit <<= 1, ++k) {
            if (res->terms & bit) {
                used += (size_t)snprintf(v + used, sizeof v - used, "%s%s %s", used ? ", " : "",
                                         hs_replay_term_name(bit),
                                         res->term_det[k] == HS_DET_NONE ? "NOT DETERMINED" : "determined");
            }
        }
        if (used < sizeof v) {
            used += (size_t)snprintf(v + used, sizeof v - used, "%s%s", used ? "" : "none",
                                     res->terms_auto ? " (auto)" : "");
        }
        if (used < sizeof v && isfinite(res->temp_ref_C)) {
            snprintf(v + used, sizeof v - used, "; T0 = %g C; temperature %.1f to %.1f C (sd %.2f C)", res->temp_ref_C,
                     res->temp_min_C, res->temp_max_C, res->temp_sd_C);
        }
        row2(f, "temperature and auxiliary terms", v);
    }
    if ((res->terms & MAGCAL_TERM_MISALIGN) != 0u) {
        /* issue 15: the angles in degrees with their sigmas and the verdict */
        size_t used = 0;
        v[0] = '\0';
        for (int i = res->model; i < res->n_states && used < sizeof v; ++i) {
            int axis;
            if (hs_replay_state_term(res->model, res->terms, i, &axis) != MAGCAL_TERM_MISALIGN) {
                continue;
            }
            double sg;
            const double x = hs_replay_state_value(&res->est, res->model, i, &sg);
            used += (size_t)snprintf(v + used, sizeof v - used, "%s%s %+.4f +/- %.4f deg", used ? ", " : "",
                                     hs_replay_param_name(res, i), x * HS_HTML_DEG_PER_RAD, sg * HS_HTML_DEG_PER_RAD);
        }
        if (used < sizeof v) {
            snprintf(v + used, sizeof v - used, "; %s; %zu vector updates",
                     res->term_det[HS_REPLAY_TERM_KINDS - 1] == HS_DET_NONE ? "NOT DETERMINED" : "determined",
                     res->n_vector);
        }
        row2(f, "misalignment", v);
    }
    snprintf(v, sizeof v, "raw %.1f nT, final %.1f nT, online %.1f nT (RMS over %zu valid samples)", res->rms_raw,
             res->rms_final, res->rms_online, res->n_valid);
    row2(f, "residual |B| - |H|", v);
    if (res->converged) {
        snprintf(v, sizeof v, "yes, since t = %.1f s", res->converged_at_s);
    } else {
        snprintf(v, sizeof v, "no");
    }
    row2(f, "converged", v);
    snprintf(v, sizeof v, "spread %.1f deg RMS about (%.3f, %.3f, %.3f)", res->dir_spread_deg, res->mean_dir[0],
             res->mean_dir[1], res->mean_dir[2]);
    row2(f, "field direction (sensor frame)", v);
    fputs("</table>\n", f);
}

/* The parameters with their verdicts. */
static void table_parameters(FILE *f, const hs_replay_result_t *res)
{
    static const char *const word[3] = {"determined", "weakly determined", "NOT DETERMINED"};
    static const char *const cls[3] = {"good", "weak", "none"};
    fputs("<h2>Estimate</h2>\n<table class=\"est\">\n<tr><th>parameter</th><th>value</th><th>1 sigma</th>"
          "<th>sigma / prior</th><th>fwd-bwd (sigmas)</th><th>verdict</th>",
          f);
    fputs(res->have_truth ? "<th>truth</th><th>error (sigmas)</th></tr>\n" : "</tr>\n", f);
    for (int i = 0; i < res->n_states; ++i) {
        double s;
        const double v = hs_replay_state_value(&res->est, res->model, i, &s);
        const int d = res->counters.used == 0 ? HS_DET_NONE : (int)res->det[i];
        fprintf(f, "<tr class=\"%s\"><td>%s</td><td>%.6g</td><td>%.3g</td><td>%.2f</td><td>%.1f</td><td>%s</td>",
                cls[d], hs_replay_param_name(res, i), v, s, res->sigma_ratio[i], res->fwd_bwd_z[i], word[d]);
        if (res->have_truth) {
            fprintf(f, "<td>%.6g</td><td>%+.1f</td>", res->truth[i], res->truth_z[i]);
        }
        fputs("</tr>\n", f);
    }
    fputs("</table>\n<p class=\"note\">Units: b in nT, D dimensionless, K in nT per unit duty. A parameter is "
          "not determined when its sigma stays above half its prior, when the run over the log backwards "
          "disagrees, or when it lies beyond 3 prior sigmas (docs/replay.md).</p>\n",
          f);
}

int hs_replay_write_html(const hs_replay_opts_t *o, const hs_log_t *log, const hs_replay_result_t *res)
{
    char path[4096];
    snprintf(path, sizeof path, "%s/report.html", o->out_dir);
    FILE *f = fopen(path, "w");
    if (f == NULL) {
        return -1;
    }
    int figures = 0;
    char png[4096];
    for (int k = 0; k < HS_REPLAY_N_FIGURES; ++k) {
        snprintf(png, sizeof png, "%s/%s", o->out_dir, hs_replay_figure_file(k));
        FILE *t = fopen(png, "rb");
        if (t != NULL) {
            fclose(t);
            ++figures;
        }
    }
    fputs("<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n", f);
    fputs("<title>host_sim replay: ", f);
    html_text(f, o->log_path);
    fputs("</title>\n<style>\n"
          "body{font-family:sans-serif;margin:1.5em;max-width:1800px;color:#222}\n"
          "table{border-collapse:collapse;margin:0.5em 0}\n"
          "th,td{border:1px solid #ccc;padding:0.25em 0.6em;text-align:left}\n"
          "table.est td{text-align:right;font-variant-numeric:tabular-nums}\n"
          "table.est td:first-child,table.est td:nth-child(6){text-align:left}\n"
          "tr.good td:nth-child(6){color:#006d2c}tr.weak td:nth-child(6){color:#d94801}\n"
          "tr.none td:nth-child(6){color:#cb181d;font-weight:bold}\n"
          "figure{margin:1em 0}figure img{max-width:100%;border:1px solid #ddd}\n"
          "figcaption{font-weight:bold;margin-bottom:0.3em}.note{color:#555;font-size:90%}\n"
          "</style>\n</head>\n<body>\n",
          f);
    fputs("<h1>host_sim replay ", f);
    html_text(f, MAGCAL_VERSION_STRING);
    fputs("</h1>\n", f);
    table_log(f, o, log, res);
    table_parameters(f, res);
    fprintf(f, "<h2>Figures</h2>\n");
    if (figures == 0) {
        fputs("<p>No figures: the run had --no-plots, or gnuplot was not available.</p>\n", f);
    }
    int rc = 0;
    for (int k = 0; k < HS_REPLAY_N_FIGURES; ++k) {
        snprintf(png, sizeof png, "%s/%s", o->out_dir, hs_replay_figure_file(k));
        FILE *t = fopen(png, "rb");
        if (t == NULL) {
            continue;
        }
        fclose(t);
        fprintf(f, "<figure id=\"%s\"><figcaption>%s</figcaption>\n<img class=\"fig\" alt=\"%s\" "
                   "src=\"data:image/png;base64,\n",
                hs_replay_figure_file(k), hs_replay_figure_caption(k), hs_replay_figure_file(k));
        rc |= base64_file(f, png);
        fputs("\"></figure>\n", f);
    }
    fprintf(f, "<script>\nwindow.addEventListener('load', function () {\n"
               "  var im = document.querySelectorAll('img.fig'), ok = 0;\n"
               "  for (var i = 0; i < im.length; ++i) { if (im[i].complete && im[i].naturalWidth > 0) ++ok; }\n"
               "  document.title += ' (' + ok + '/' + im.length + ' figures)';\n"
               "});\n</script>\n</body>\n</html>\n");
    return (fclose(f) == 0 && rc == 0) ? 0 : -1;
}
