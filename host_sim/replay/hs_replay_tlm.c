/* SPDX-License-Identifier: Apache-2.0 */
/* hs_replay_tlm: the options of host_sim replay for telemetry as it comes
 * (issue 19: time and position kinds, separators, the duty log, row
 * filters) and what summary.json says about them (the filters,
 * the time span in UTC, the full covariance, the options in effect).
 * The option table of hs_replay_opts.c lists each of them once and hands
 * its value to hs_replay_tlm_option. */
#define _POSIX_C_SOURCE 200809L

#include <errno.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "hs_json.h"
#include "hs_replay.h"
#include "hs_text.h"
#include "hs_time.h"

static int bad(FILE *err, const char *name, const char *v, const char *what)
{
    char echo[HS_ECHO_SIZE];
    fprintf(err, "replay: %s %s: %s\n", name, hs_echo(v, echo, sizeof echo), what);
    return -1;
}

static int whole_number(const char *v, long *out)
{
    char *end = NULL;
    errno = 0;
    const long n = strtol(v, &end, 10);
    if (end == v || *end != '\0' || errno == ERANGE || n < 1) {
        return -1;
    }
    *out = n;
    return 0;
}

static int number(const char *v, double *out)
{
    char *end = NULL;
    errno = 0;
    const double x = strtod(v, &end);
    if (end == v || *end != '\0' || errno == ERANGE || !isfinite(x)) {
        return -1;
    }
    *out = x;
    return 0;
}

/* --from/--to: seconds of t, or a UTC time. */
static int bound(const char *name, const char *v, double *t, double *unix_s, FILE *err)
{
    double x;
    if (number(v, &x) == 0) {
        *t = x;
        *unix_s = NAN;
        return 0;
    }
    if (hs_parse_utc(v, &x) == 0) {
        *unix_s = x;
        *t = NAN;
        return 0;
    }
    return bad(err, name, v, "must be seconds of t or an ISO 8601 UTC time (2025-06-01T12:00:00Z)");
}

int hs_replay_tlm_option(hs_replay_opts_t *o, const char *name, const char *v, FILE *err)
{
    hs_log_options_t *lo = &o->log;
    double x;
    if (strcmp(name, "--duty-log") == 0) {
        lo->duty_path = v;
    } else if (strcmp(name, "--duty-max-age") == 0) {
        if (number(v, &x) != 0 || !(x > 0)) {
            return bad(err, name, v, "must be a positive number of seconds");
        }
        lo->duty_max_age_s = x;
    } else if (strcmp(name, "--epoch") == 0) {
        if (hs_parse_utc(v, &x) != 0) {
            return bad(err, name, v, "must be an ISO 8601 UTC time (2025-06-01T12:00:00Z)");
        }
        lo->epoch_unix = x;
    } else if (strcmp(name, "--pos-unit") == 0) {
        if (strcmp(v, "km") == 0) {
            lo->pos_unit_km = 1.0;
        } else if (strcmp(v, "m") == 0) {
            lo->pos_unit_km = 1.0e-3;
        } else if (strcmp(v, "auto") == 0) {
            lo->pos_unit_km = 0.0;
        } else {
            return bad(err, name, v, "must be km, m or auto");
        }
    } else if (strcmp(name, "--sep") == 0) {
        if (strcmp(v, ",") == 0 || strcmp(v, ";") == 0) {
            lo->sep = v[0];
        } else if (strcmp(v, "tab") == 0 || strcmp(v, "\t") == 0) {
            lo->sep = '\t';
        } else if (strcmp(v, "auto") == 0) {
            lo->sep = 0;
        } else {
            return bad(err, name, v, "must be ',', ';', tab or auto");
        }
    } else if (strcmp(name, "--from") == 0) {
        return bound(name, v, &lo->from_t, &lo->from_unix, err);
    } else if (strcmp(name, "--to") == 0) {
        return bound(name, v, &lo->to_t, &lo->to_unix, err);
    } else if (strcmp(name, "--where") == 0) {
        lo->where = v;
    } else if (strcmp(name, "--decimate") == 0) {
        if (whole_number(v, &lo->decimate) != 0) {
            return bad(err, name, v, "must be a whole number >= 1");
        }
    } else {
        return bad(err, name, v, "unknown option");
    }
    return 0;
}

void hs_replay_tlm_help(FILE *out)
{
    fprintf(out,
            "\n"
            "Telemetry as it comes (docs/replay.md, \"Telemetry as it comes\"):\n"
            "  LOG may be '-' (standard input) or gzip-compressed (any name; gzip -dc).\n"
            "  Time: t (s), utc (ISO 8601), unix (s) or gps (s since 1980-01-06, leap\n"
            "  seconds counted); the absolute time is utc, else unix, else gps, else t\n"
            "  with --epoch; t, when present, is the filter's time. Position for IGRF-14:\n"
            "  lat,lon,alt, else ecef_x,ecef_y,ecef_z, else eci_x,eci_y,eci_z (ECEF =\n"
            "  Rz(-GMST) ECI, IAU 1982, UT1 = UTC). Headers may carry units: 'bx [nT]'.\n"
            "  --epoch UTC          the UTC time of t = 0\n"
            "  --pos-unit km|m|auto unit of the ecef_/eci_ columns (auto: the header's\n"
            "                       [m] or [km], else km)\n"
            "  --sep ,|;|tab|auto   field separator (default auto: from the header)\n"
            "  --duty-log FILE      torquer duties ux,uy,uz in a file of their own (rows when\n"
            "                       they change), merged by time: each duty holds until\n"
            "                       the next one\n"
            "  --duty-max-age S     a held duty older than S seconds is unknown (default %g)\n"
            "  --from T|UTC, --to T|UTC\n"
            "                       use only rows from / up to this time (seconds of t, or UTC)\n"
            "  --where EXPR         use only rows where EXPR holds: COLUMN OP NUMBER joined\n"
            "                       by and/or/not and parentheses, OP one of < <= > >= == !=\n"
            "                       (e.g. \"eclipse == 0 and mode != 3\")\n"
            "  --decimate N         use one row in N (after the other filters)\n",
            HS_DEFAULT_DUTY_MAX_AGE_S);
}

/* The time span of the log in UTC. */
static void json_span(FILE *f, const hs_log_t *log, const hs_replay_result_t *res)
{
    char a[40], b[40];
    hs_format_utc(log->unix_first_s, a, sizeof a);
    hs_format_utc(log->unix_last_s, b, sizeof b);
    fprintf(f, ",\n  \"time_span\": {\"first_s\": ");
    hs_json_num(f, res->t_first_s);
    fprintf(f, ", \"last_s\": ");
    hs_json_num(f, res->t_last_s);
    fprintf(f, ", \"first_utc\": ");
    if (isfinite(log->unix_first_s)) {
        hs_json_str(f, a);
    } else {
        fputs("null", f);
    }
    fprintf(f, ", \"last_utc\": ");
    if (isfinite(log->unix_last_s)) {
        hs_json_str(f, b);
    } else {
        fputs("null", f);
    }
    static const char *const src[] = {"none", "utc", "unix", "gps", "t+epoch"};
    static const char *const pos[] = {"none", "geodetic", "ecef", "eci"};
    fprintf(f, ", \"time_source\": \"%s\", \"position\": \"%s\"}", src[log->time_source], pos[log->pos_source]);
}

/* What the filters and the merge left out. */
static void json_filters(FILE *f, const hs_log_t *log)
{
    fprintf(f, ",\n  \"filtered\": {\"from\": %zu, \"to\": %zu, \"where\": %zu, \"decimate\": %zu}", log->filtered_from,
            log->filtered_to, log->filtered_where, log->filtered_decimate);
    fprintf(f, ",\n  \"duty_log\": {\"rows\": %zu, \"bad_lines\": %zu, \"unknown_duty\": %zu}", log->duty_rows,
            log->duty_bad, log->duty_unknown);
}

/* The full covariance of the final estimate with its parameter order. */
static void json_covariance(FILE *f, const hs_replay_result_t *res)
{
    fprintf(f, ",\n  \"covariance\": {\"order\": [");
    const int n = res->n_states;
    for (int i = 0; i < n; ++i) {
        fprintf(f, "%s", i ? ", " : "");
        hs_json_str(f, hs_replay_param_name(res, i));
    }
    fprintf(f, "], \"matrix\": [");
    for (int i = 0; i < n; ++i) {
        fprintf(f, "%s\n    [", i ? "," : "");
        for (int j = 0; j < n; ++j) {
            fprintf(f, "%s", j ? ", " : "");
            hs_json_num(f, res->cov[i * n + j]);
        }
        fputc(']', f);
    }
    fprintf(f, "]}");
}

static void json_opt_num(FILE *f, const char *key, double v)
{
    fprintf(f, ", \"%s\": ", key);
    hs_json_num(f, v);
}

static void json_opt_str(FILE *f, const char *key, const char *v)
{
    fprintf(f, ", \"%s\": ", key);
    if (v != NULL) {
        hs_json_str(f, v);
    } else {
        fputs("null", f);
    }
}

/* The reader and run options in effect (the filter's are in "config"). */
static void json_options(FILE *f, const hs_replay_opts_t *o, const hs_log_t *log)
{
    const hs_log_options_t *lo = &o->log;
    fprintf(f, ",\n  \"options\": {\"out\": ");
    hs_json_str(f, o->out_dir);
    fprintf(f, ", \"columns\": {");
    /* the attitude columns (issue 15) only for a log that has them: the
     * summary of a magnitude-only log keeps its bytes */
    const int ncol = (log != NULL && log->att_columns) ? HS_COL_COUNT : HS_COL_QW;
    for (int c = 0; c < ncol; ++c) {
        fprintf(f, "%s\"%s\": ", c ? ", " : "", hs_log_column_name((hs_col_t)c));
        hs_json_str(f, lo->names[c] ? lo->names[c] : hs_log_column_name((hs_col_t)c));
    }
    const char *axes = "xyz";
    char b_axes[16], u_axes[16];
    snprintf(b_axes, sizeof b_axes, "%s%c,%s%c,%s%c", lo->b_sign[0] < 0 ? "-" : "", axes[lo->b_axis[0]],
             lo->b_sign[1] < 0 ? "-" : "", axes[lo->b_axis[1]], lo->b_sign[2] < 0 ? "-" : "", axes[lo->b_axis[2]]);
    snprintf(u_axes, sizeof u_axes, "%s%c,%s%c,%s%c", lo->u_sign[0] < 0 ? "-" : "", axes[lo->u_axis[0]],
             lo->u_sign[1] < 0 ? "-" : "", axes[lo->u_axis[1]], lo->u_sign[2] < 0 ? "-" : "", axes[lo->u_axis[2]]);
    fprintf(f, "}");
    json_opt_str(f, "axes", b_axes);
    json_opt_str(f, "duty_axes", u_axes);
    json_opt_num(f, "scale", lo->b_scale);
    json_opt_num(f, "duty_scale", lo->duty_scale);
    json_opt_num(f, "temp_scale", lo->temp_scale);
    json_opt_num(f, "temp_offset", lo->temp_offset);
    fprintf(f, ", \"aux_scale\": [");
    hs_json_num(f, lo->aux_scale[0]);
    fputs(", ", f);
    hs_json_num(f, lo->aux_scale[1]);
    fputc(']', f);
    if (o->terms == HS_TERMS_AUTO) {
        json_opt_str(f, "terms", "auto");
    } else {
        fprintf(f, ", \"terms\": %d", o->terms);
    }
    json_opt_num(f, "temp_ref_C", o->temp_ref_C);
    char sep[8];
    snprintf(sep, sizeof sep, "%s", log->sep == '\t' ? "tab" : log->sep == ';' ? ";" : ",");
    json_opt_str(f, "sep", sep);
    fprintf(f, ", \"gzip\": %s", log->gzip ? "true" : "false");
    json_opt_num(f, "pos_unit_km", log->pos_unit_km);
    char epoch[40];
    hs_format_utc(lo->epoch_unix, epoch, sizeof epoch);
    json_opt_str(f, "epoch", isfinite(lo->epoch_unix) ? epoch : NULL);
    json_opt_str(f, "duty_log", lo->duty_path);
    json_opt_num(f, "duty_max_age_s", lo->duty_max_age_s);
    char from[40], to[40];
    hs_format_utc(lo->from_unix, from, sizeof from);
    hs_format_utc(lo->to_unix, to, sizeof to);
    if (isfinite(lo->from_unix)) {
        json_opt_str(f, "from", from);
    } else {
        json_opt_num(f, "from", lo->from_t);
    }
    if (isfinite(lo->to_unix)) {
        json_opt_str(f, "to", to);
    } else {
        json_opt_num(f, "to", lo->to_t);
    }
    json_opt_str(f, "where", lo->where);
    fprintf(f, ", \"decimate\": %ld, \"every\": %ld", lo->decimate, o->every > 1 ? o->every : 1L);
    json_opt_num(f, "max_gap_s", o->max_gap_s);
    fprintf(f, ", \"warm_start\": %ld, \"batch\": %s, \"plots\": %s", o->warm_start, o->batch ? "true" : "false",
            o->plots ? "true" : "false");
    json_opt_str(f, "truth", o->truth_path);
    fprintf(f, "}");
}

void hs_replay_tlm_summary(FILE *f, const hs_replay_opts_t *o, const hs_log_t *log, const hs_replay_result_t *res)
{
    json_span(f, log, res);
    json_filters(f, log);
    json_covariance(f, res);
    json_options(f, o, log);
}
