/* SPDX-License-Identifier: Apache-2.0 */
/* Fuzz harness of the host_sim replay log reader (host_sim/replay/hs_log.h):
 * the first byte chooses reader options, the rest is the file. The rows
 * read are checked against the documented format (the attitude columns
 * too) and then fed to the f64 filter (rows with an attitude through
 * magcal_step_att); short logs then go through the whole replay, and its
 * summary.json is checked: valid JSON and UTF-8, counts that add up, no
 * "determined" without a used sample. See docs/reliability.md. */
#define _GNU_SOURCE /* memfd_create */
#include "fuzz_log.h"

#include <ctype.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>
#include <unistd.h>

#include "hs_json.h"
#include "hs_log.h"
#include "hs_replay.h"
#include "magcal/magcal.h"

/* Documented limits of hs_log.c: larger values are "absurd" lines. */
#define FZ_ABSURD_FIELD_NT 1.0e7
#define FZ_ABSURD_DUTY 100.0
#define FZ_ABSURD_HREF_NT 1.0e6
#define FZ_ABSURD_SIGMA_NT 1.0e6
#define FZ_ABSURD_AUX 1.0e6 /* temp (C) and aux cells, as hs_log.c */
#define FZ_US_PER_S 1.0e6
/* the attitude columns (hs_log.c): |q_i|, sigma (deg, not negative), |h_i| (nT) */
#define FZ_ABSURD_QUAT 10.0
#define FZ_ABSURD_ATT_SIGMA_RAD (180.0 * 3.14159265358979323846 / 180.0)
#define FZ_ABSURD_HVEC_NT 1.0e6
/* Rows fed to the filter per input (bounds the time per input). */
#define FZ_MAX_FILTER_ROWS 2000
/* Logs up to this many rows also go through the whole replay. */
#define FZ_MAX_REPLAY_ROWS 200
/* Nesting a summary.json may have. */
#define FZ_JSON_MAX_DEPTH 16

static FILE *devnull(void)
{
    static FILE *f = NULL;
    if (f == NULL) {
        f = fopen("/dev/null", "w");
    }
    return f;
}

/* The attitude of each row (qw..qz, its sigma, hx..hz): all NaN (no
 * attitude columns read, or a cell empty) or all finite within the
 * reader's limits; att_rows counts the rows that have one, and without
 * read columns (none, or --attitude off) no row has one. */
static int check_attitude_rows(const hs_log_t *log, const hs_log_options_t *opt, fz_fail_t *fail)
{
    if (log->have_att && (!opt->attitude || !log->att_columns)) {
        return fz_fail(fail, "attitude read (columns %d) with --attitude %d", log->att_columns, opt->attitude);
    }
    if (log->att_h_from_igrf && (!log->have_att || log->att_h_frame != opt->att_frame)) {
        return fz_fail(fail, "H from IGRF (frame %d) with attitude %d, --attitude-frame %d", log->att_h_frame,
                       log->have_att, opt->att_frame);
    }
    size_t with = 0;
    for (size_t i = 0; i < log->n; ++i) {
        const hs_log_row_t *row = &log->rows[i];
        int nan = 0, fin = 0;
        for (int k = 0; k < 4; ++k) {
            nan += isnan(row->q_att[k]);
            fin += isfinite(row->q_att[k]) && fabs(row->q_att[k]) < FZ_ABSURD_QUAT;
        }
        for (int k = 0; k < 3; ++k) {
            nan += isnan(row->att_sigma_rad[k]) + isnan(row->h_vec_nT[k]);
            fin += isfinite(row->att_sigma_rad[k]) && row->att_sigma_rad[k] >= 0.0 &&
                   row->att_sigma_rad[k] < FZ_ABSURD_ATT_SIGMA_RAD;
            fin += isfinite(row->h_vec_nT[k]) && fabs(row->h_vec_nT[k]) < FZ_ABSURD_HVEC_NT;
        }
        if (nan != 10 && fin != 10) {
            return fz_fail(fail, "row %zu (line %ld): attitude partly given (%d of 10 NaN, %d valid)", i, row->line,
                           nan, fin);
        }
        if (fin == 10 && !log->have_att) {
            return fz_fail(fail, "row %zu (line %ld): an attitude without attitude columns", i, row->line);
        }
        if (fin == 10 && !log->att_per_axis &&
            !(row->att_sigma_rad[0] == row->att_sigma_rad[1] && row->att_sigma_rad[1] == row->att_sigma_rad[2])) {
            return fz_fail(fail, "row %zu: isotropic sigma %g %g %g", i, row->att_sigma_rad[0], row->att_sigma_rad[1],
                           row->att_sigma_rad[2]);
        }
        with += (size_t)(fin == 10);
    }
    if (with != log->att_rows) {
        return fz_fail(fail, "att_rows %zu but %zu rows have an attitude", log->att_rows, with);
    }
    return 0;
}

static int check_rows(const hs_log_t *log, const hs_log_options_t *opt, fz_fail_t *fail)
{
    if (log->n > log->cap || (log->n > 0 && log->rows == NULL)) {
        return fz_fail(fail, "n %zu cap %zu rows %p", log->n, log->cap, (const void *)log->rows);
    }
    size_t bad = 0;
    for (int k = 0; k < HS_BAD_COUNT; ++k) {
        bad += log->bad[k];
        if (log->bad[k] > 0 && (log->first_bad_line[k] < 1 || log->first_bad_line[k] > log->lines)) {
            return fz_fail(fail, "first bad line of kind %d is %ld of %ld", k, log->first_bad_line[k], log->lines);
        }
    }
    if (bad != log->bad_total) {
        return fz_fail(fail, "bad_total %zu but the kinds sum to %zu", log->bad_total, bad);
    }
    /* each line is a header, a comment, a blank, a kept row or a bad line */
    if ((long)(log->n + log->bad_total) > log->lines) {
        return fz_fail(fail, "%zu rows + %zu bad lines in a file of %ld lines", log->n, log->bad_total, log->lines);
    }
    size_t missing = 0;
    for (size_t i = 0; i < log->n; ++i) {
        const hs_log_row_t *row = &log->rows[i];
        if (row->line < 1 || row->line > log->lines || (i > 0 && row->line <= log->rows[i - 1].line)) {
            return fz_fail(fail, "row %zu: line %ld", i, row->line);
        }
        if (!isfinite(row->t_s)) {
            return fz_fail(fail, "row %zu (line %ld): time %g is not finite", i, row->line, row->t_s);
        }
        if (i > 0 && !(row->t_s > log->rows[i - 1].t_s)) {
            return fz_fail(fail, "row %zu (line %ld): time %.17g not after %.17g", i, row->line, row->t_s,
                           log->rows[i - 1].t_s);
        }
        if (fabs(row->t_s * FZ_US_PER_S) < 9.0e18 && row->t_us != (int64_t)llround(row->t_s * FZ_US_PER_S)) {
            return fz_fail(fail, "row %zu: t_us %lld for t %.17g s", i, (long long)row->t_us, row->t_s);
        }
        if (i > 0 && !(row->t_us >= log->rows[i - 1].t_us)) {
            return fz_fail(fail, "row %zu (line %ld): t_us %lld before %lld", i, row->line, (long long)row->t_us,
                           (long long)log->rows[i - 1].t_us);
        }
        int miss = 0;
        for (int a = 0; a < 3; ++a) {
            if (isnan(row->b_nT[a])) {
                miss = 1;
            } else if (!(fabs(row->b_nT[a]) < FZ_ABSURD_FIELD_NT)) {
                return fz_fail(fail, "row %zu: b[%d] = %g", i, a, row->b_nT[a]);
            }
            if (!log->have_duty && row->duty[a] != 0.0) {
                return fz_fail(fail, "row %zu: duty[%d] = %g without duty columns", i, a, row->duty[a]);
            }
            if (!isnan(row->duty[a]) && !(fabs(row->duty[a]) < FZ_ABSURD_DUTY)) {
                return fz_fail(fail, "row %zu: duty[%d] = %g", i, a, row->duty[a]);
            }
        }
        missing += (size_t)miss;
        if (!(row->href_nT > 0.0 && row->href_nT < FZ_ABSURD_HREF_NT)) {
            return fz_fail(fail, "row %zu (line %ld): href %g", i, row->line, row->href_nT);
        }
        if (!(row->href_sigma_nT >= 0.0 && row->href_sigma_nT < FZ_ABSURD_SIGMA_NT) ||
            (!log->have_href_sigma && row->href_sigma_nT != 0.0)) {
            return fz_fail(fail, "row %zu: href_sigma %g", i, row->href_sigma_nT);
        }
    }
    if (missing != log->missing) {
        return fz_fail(fail, "missing %zu but %zu rows have a NaN field component", log->missing, missing);
    }
    /* the term inputs (temp, aux1, aux2 columns): NaN without the column
     * or for an empty cell, else finite below the absurdity limit; the
     * missing counts match */
    size_t term_missing[3] = {0, 0, 0};
    for (size_t i = 0; i < log->n; ++i) {
        const hs_log_row_t *row = &log->rows[i];
        const double v[3] = {row->temp_C, row->aux[0], row->aux[1]};
        const int have[3] = {log->have_temp, log->have_aux[0], log->have_aux[1]};
        for (int k = 0; k < 3; ++k) {
            if (!have[k] && !isnan(v[k])) {
                return fz_fail(fail, "row %zu: term input %d = %g without its column", i, k, v[k]);
            }
            if (!isnan(v[k]) && !(fabs(v[k]) < FZ_ABSURD_AUX)) {
                return fz_fail(fail, "row %zu: term input %d = %g", i, k, v[k]);
            }
            term_missing[k] += (size_t)(have[k] && isnan(v[k]));
        }
    }
    if (term_missing[0] != log->temp_missing || term_missing[1] != log->aux_missing[0] ||
        term_missing[2] != log->aux_missing[1]) {
        return fz_fail(fail, "term inputs missing %zu %zu %zu, counted %zu %zu %zu", term_missing[0], term_missing[1],
                       term_missing[2], log->temp_missing, log->aux_missing[0], log->aux_missing[1]);
    }
    return check_attitude_rows(log, opt, fail);
}

/* The rows through the filter, as replay does: every status must be a
 * documented one and the estimate must stay finite. The log's term
 * columns enable their terms (temp: c_b and c_D, aux1, aux2: G1, G2), so
 * the input file drives cfg.aux.terms and the term inputs, and its
 * attitude columns the misalignment (the rows with an attitude go through
 * magcal_step_att: vector updates); in a build without term states the
 * terms stay off. */
static int run_filter(const hs_log_t *log, fz_fail_t *fail)
{
    static magcal_filter_t filt;
    magcal_config_t cfg;
    const magcal_model_t model = log->have_duty ? MAGCAL_MODEL_18 : MAGCAL_MODEL_9;
    (void)magcal_config_default(&cfg, model);
    unsigned terms = (log->have_temp ? (MAGCAL_TERM_TEMP_BIAS | MAGCAL_TERM_TEMP_SCALE) : 0u) |
                     (log->have_aux[0] ? MAGCAL_TERM_AUX1 : 0u) | (log->have_aux[1] ? MAGCAL_TERM_AUX2 : 0u) |
                     (log->have_att ? MAGCAL_TERM_MISALIGN : 0u);
    int states = 0;
    for (unsigned t = terms; t != 0u; t &= t - 1u) {
        states += 3;
    }
    if (MAGCAL_MAX_TERM_STATES_COMPILED == 0 || (int)model + states > MAGCAL_MAX_STATES) {
        terms = 0u;
    }
    cfg.aux.terms = (uint8_t)terms;
    if (magcal_init(&filt, &cfg) != MAGCAL_OK) {
        return fz_fail(fail, "default configuration (terms 0x%x) refused", terms);
    }
    const size_t n = log->n < FZ_MAX_FILTER_ROWS ? log->n : FZ_MAX_FILTER_ROWS;
    size_t vector = 0, used = 0;
    for (size_t i = 0; i < n; ++i) {
        const hs_log_row_t *row = &log->rows[i];
        magcal_sample_t s;
        s.t_us = row->t_us;
        memcpy(s.b_nT, row->b_nT, sizeof s.b_nT);
        memcpy(s.duty, row->duty, sizeof s.duty);
        s.href_nT = row->href_nT;
        s.href_sigma_nT = row->href_sigma_nT;
        s.temp_C = row->temp_C;
        s.aux[0] = row->aux[0];
        s.aux[1] = row->aux[1];
        magcal_attitude_t att;
        const int with_att = !isnan(row->q_att[0]);
        if (with_att) {
            memcpy(att.q, row->q_att, sizeof att.q);
            memcpy(att.att_sigma_rad, row->att_sigma_rad, sizeof att.att_sigma_rad);
            memcpy(att.href_vec_nT, row->h_vec_nT, sizeof att.href_vec_nT);
        }
        magcal_result_t r;
        const magcal_status_t st = magcal_step_att(&filt, &s, with_att ? &att : NULL, &r);
        const int rej = (int)st <= (int)MAGCAL_REJ_B_NONFINITE && (int)st >= (int)MAGCAL_REJ_LAST;
        if ((st != MAGCAL_OK && !rej) || strcmp(magcal_status_str(st), "MAGCAL_UNKNOWN") == 0) {
            return fz_fail(fail, "row %zu: step returned %d", i, (int)st);
        }
        /* a vector update only from a row with an attitude into a filter with the misalignment */
        if ((r.flags & MAGCAL_FLAG_VECTOR) != 0u && (!with_att || (terms & MAGCAL_TERM_MISALIGN) == 0u)) {
            return fz_fail(fail, "row %zu: a vector update (attitude %d, terms 0x%x)", i, with_att, terms);
        }
        vector += (r.flags & MAGCAL_FLAG_VECTOR) != 0u;
        used += st == MAGCAL_OK;
    }
    if (getenv("FZ_VERBOSE") != NULL) {
        fprintf(stderr, "filter: terms 0x%x, %zu of %zu rows used, %zu vector steps\n", terms, used, n, vector);
    }
    magcal_estimate_t e;
    (void)magcal_get_estimate(&filt, &e);
    for (int a = 0; a < 3; ++a) {
        if (!isfinite(e.bias_nT[a]) || !isfinite(e.bias_sigma_nT[a])) {
            return fz_fail(fail, "after %zu rows: bias[%d] = %g +/- %g", n, a, e.bias_nT[a], e.bias_sigma_nT[a]);
        }
        const double tv[5] = {e.temp_bias_nT_C[a], e.temp_D_C[a], e.aux_G_nT[0][a], e.aux_G_nT[1][a],
                              e.misalign_rad[a]};
        const double ts[5] = {e.temp_bias_sigma_nT_C[a], e.temp_D_sigma_C[a], e.aux_G_sigma_nT[0][a],
                              e.aux_G_sigma_nT[1][a], e.misalign_sigma_rad[a]};
        for (int k = 0; k < 5; ++k) {
            if (!isfinite(tv[k]) || !isfinite(ts[k]) || ts[k] < 0.0) {
                return fz_fail(fail, "after %zu rows: term %d [%d] = %g +/- %g", n, k, a, tv[k], ts[k]);
            }
        }
    }
    if (e.terms != terms) {
        return fz_fail(fail, "estimate terms 0x%x, configured 0x%x", (unsigned)e.terms, terms);
    }
    return 0;
}

/* ---- a strict JSON checker (RFC 8259) for summary.json -------------------- */

static const char *json_ws(const char *p)
{
    while (*p == ' ' || *p == '\n' || *p == '\t' || *p == '\r') {
        ++p;
    }
    return p;
}

/* A string at p (after the opening quote): escapes and UTF-8; the end or NULL. */
static const char *json_string(const char *p)
{
    while (*p != '"') {
        const unsigned char c = (unsigned char)*p;
        if (c < 0x20u) {
            return NULL; /* also the end of the text */
        }
        if (c == '\\') {
            ++p;
            if (*p == 'u') {
                for (int i = 1; i <= 4; ++i) {
                    if (!isxdigit((unsigned char)p[i])) {
                        return NULL;
                    }
                }
                p += 5;
            } else if (strchr("\"\\/bfnrt", *p) != NULL && *p != '\0') {
                ++p;
            } else {
                return NULL;
            }
            continue;
        }
        size_t n = c < 0x80u ? 1 : (c & 0xE0u) == 0xC0u ? 2 : (c & 0xF0u) == 0xE0u ? 3 : (c & 0xF8u) == 0xF0u ? 4 : 0;
        if (n == 0 || (n == 2 && c < 0xC2u)) {
            return NULL;
        }
        for (size_t i = 1; i < n; ++i) {
            if (((unsigned char)p[i] & 0xC0u) != 0x80u) {
                return NULL;
            }
        }
        p += n;
    }
    return p + 1;
}

static const char *json_number(const char *p)
{
    const char *q = p;
    q += (*q == '-');
    if (*q == '0') {
        ++q;
    } else if (isdigit((unsigned char)*q)) {
        while (isdigit((unsigned char)*q)) {
            ++q;
        }
    } else {
        return NULL;
    }
    if (*q == '.') {
        ++q;
        if (!isdigit((unsigned char)*q)) {
            return NULL;
        }
        while (isdigit((unsigned char)*q)) {
            ++q;
        }
    }
    if (*q == 'e' || *q == 'E') {
        ++q;
        q += (*q == '+' || *q == '-');
        if (!isdigit((unsigned char)*q)) {
            return NULL;
        }
        while (isdigit((unsigned char)*q)) {
            ++q;
        }
    }
    return q;
}

/* Whether text is one JSON value (iterative: a stack of open containers). */
static int json_valid(const char *text)
{
    char stack[FZ_JSON_MAX_DEPTH];
    int depth = 0;
    const char *p = json_ws(text);
    for (;;) {
        /* a value */
        if (*p == '{' || *p == '[') {
            if (depth == FZ_JSON_MAX_DEPTH) {
                return 0;
            }
            stack[depth++] = *p;
            p = json_ws(p + 1);
            if ((stack[depth - 1] == '{' && *p == '}') || (stack[depth - 1] == '[' && *p == ']')) {
                --depth;
                p = json_ws(p + 1);
            } else {
                if (stack[depth - 1] == '{') {
                    if (*p != '"' || (p = json_string(p + 1)) == NULL || *(p = json_ws(p)) != ':') {
                        return 0;
                    }
                    p = json_ws(p + 1);
                }
                continue;
            }
        } else if (*p == '"') {
            if ((p = json_string(p + 1)) == NULL) {
                return 0;
            }
        } else if (strncmp(p, "true", 4) == 0 || strncmp(p, "null", 4) == 0) {
            p += 4;
        } else if (strncmp(p, "false", 5) == 0) {
            p += 5;
        } else if ((p = json_number(p)) == NULL) {
            return 0;
        }
        /* after a value: a separator or the end of containers */
        for (;;) {
            p = json_ws(p);
            if (depth == 0) {
                return *p == '\0';
            }
            const char close = stack[depth - 1] == '{' ? '}' : ']';
            if (*p == close) {
                --depth;
                ++p;
                continue;
            }
            if (*p != ',') {
                return 0;
            }
            p = json_ws(p + 1);
            if (stack[depth - 1] == '{' &&
                (*p != '"' || (p = json_string(p + 1)) == NULL || *(p = json_ws(p)) != ':')) {
                return 0;
            }
            if (stack[depth - 1] == '{') {
                p = json_ws(p + 1);
            }
            break;
        }
    }
}

/* The whole replay on a short log, and the invariants of its summary. */
static int check_summary(const hs_log_t *log, fz_fail_t *fail)
{
    static hs_replay_result_t res; /* two covariances: off the stack */
    if (log->n == 0 || log->n > FZ_MAX_REPLAY_ROWS) {
        return 0;
    }
    hs_replay_opts_t o;
    hs_replay_opts_default(&o);
    o.log_path = "fuzz\xff.csv"; /* not UTF-8: the summary must still be */
    o.quiet = 1;
    o.plots = 0;
    /* estimates.csv to /dev/null: its writer (hs_fmt) runs on every row */
    if (hs_replay_run(&o, log, devnull(), &res, devnull()) != 0) {
        hs_replay_result_free(&res);
        return fz_fail(fail, "replay refused a log the reader accepted (%zu rows)", log->n);
    }
    const int fd = memfd_create("fuzz_summary", 0);
    char path[64];
    snprintf(path, sizeof path, "/proc/self/fd/%d", fd);
    int bad = (fd < 0 || hs_replay_write_summary_json(path, &o, log, &res) != 0)
                  ? fz_fail(fail, "summary.json not written")
                  : 0;
    static char js[1 << 16];
    const ssize_t got = bad ? 0 : pread(fd, js, sizeof js - 1, 0);
    js[got > 0 ? got : 0] = '\0';
    if (fd >= 0) {
        close(fd);
    }
    double used = -1, samples = -1, rejected = 0;
    (void)hs_json_numbers(js, "used", &used, 1);
    (void)hs_json_numbers(js, "samples", &samples, 1);
    for (int i = 0; i < MAGCAL_REJECT_COUNT && !bad; ++i) {
        const char *name = magcal_status_str((magcal_status_t)(MAGCAL_REJ_B_NONFINITE - i));
        const double r = hs_json_sub(js, "rejected", name);
        rejected += isnan(r) ? 0.0 : r;
    }
    const double valid = hs_json_sub(js, "residual_rms_nT", "valid_samples");
    const double measured = hs_json_sub(js, "residual_rms_nT", "measured_samples");
    if (!bad && !json_valid(js)) {
        bad = fz_fail(fail, "summary.json is not valid JSON (or not UTF-8): %.200s", js);
    }
    if (!bad && (samples != (double)log->n || used + rejected != samples)) {
        bad = fz_fail(fail, "samples %g (log %zu), used %g + rejected %g", samples, log->n, used, rejected);
    }
    /* a late spike was used by the filter, then left the valid samples */
    const double late_raw = hs_json_sub(js, "adapt", "late_spikes");
    const double late = isnan(late_raw) ? 0.0 : late_raw;
    if (!bad && !(used <= valid + late && valid <= samples && measured <= samples)) {
        bad = fz_fail(fail, "used %g, valid %g (late spikes %g), measured %g of %g samples", used, valid, late,
                      measured, samples);
    }
    /* the attitude: the rows the reader gave one; a vector update only
     * from such a row */
    const double att_rows = hs_json_sub(js, "misalignment", "attitude_rows");
    const double vec = hs_json_sub(js, "misalignment", "vector_updates");
    if (!bad && !isnan(att_rows) && (att_rows != (double)log->att_rows || !(vec >= 0.0 && vec <= att_rows))) {
        bad = fz_fail(fail, "attitude rows %g (log %zu), vector updates %g", att_rows, log->att_rows, vec);
    }
    if (!bad && used == 0 &&
        (strstr(js, "_determined\": true") != NULL || hs_json_array_has(js, "weakly_determined", "b_x") ||
         !hs_json_array_has(js, "not_determined", "b_x"))) {
        bad = fz_fail(fail, "a verdict without a used sample");
    }
    hs_replay_result_free(&res);
    return bad;
}

int fz_log_run(const uint8_t *data, size_t size, fz_fail_t *fail)
{
    fail->msg[0] = '\0';
    if (size == 0) {
        return 0;
    }
    const uint8_t sel = data[0];
    hs_log_options_t opt;
    hs_log_options_default(&opt);
    static const hs_ref_mode_t refs[4] = {HS_REF_AUTO, HS_REF_HREF, HS_REF_IGRF, HS_REF_AUTO};
    opt.ref = refs[sel & 3u];
    if ((sel & 4u) != 0u && hs_log_parse_axes("-y,x,z", opt.b_axis, opt.b_sign) != 0) {
        return fz_fail(fail, "hs_log_parse_axes refused -y,x,z");
    }
    if ((sel & 8u) != 0u) {
        opt.b_scale = 0.01;
    }
    if ((sel & 16u) != 0u) {
        opt.duty_scale = 0.001;
        (void)hs_log_parse_axes("z,-x,y", opt.u_axis, opt.u_sign);
    }
    if ((sel & 32u) != 0u) {
        opt.names[HS_COL_BX] = "mag_x";
        opt.names[HS_COL_HREF] = "Href";
    }
    FILE *diag = ((sel & 64u) != 0u) ? devnull() : NULL;
    opt.max_messages = (sel & 128u) ? 2 : 20;
    /* both of the last two bits: --attitude off (the columns ignored);
     * the permuted field axes with the duty scale: --attitude-frame ecef (H
     * from the position without hx,hy,hz) */
    if ((sel & 192u) == 192u) {
        opt.attitude = 0;
    }
    if ((sel & 20u) == 20u) {
        opt.att_frame = HS_ATT_FRAME_ECEF;
    }

    /* The reader takes a path: the bytes go to an anonymous memory file. */
    const int fd = memfd_create("fuzz_log", 0);
    if (fd < 0) {
        return fz_fail(fail, "memfd_create failed");
    }
    const uint8_t *p = data + 1;
    size_t left = size - 1;
    while (left > 0) {
        const ssize_t w = write(fd, p, left);
        if (w <= 0) {
            close(fd);
            return fz_fail(fail, "write to the memory file failed");
        }
        p += w;
        left -= (size_t)w;
    }
    char path[64];
    snprintf(path, sizeof path, "/proc/self/fd/%d", fd);

    hs_log_t log;
    const hs_log_status_t st = hs_log_read(path, &opt, &log, diag);
    close(fd);
    if (getenv("FZ_VERBOSE") != NULL) {
        fprintf(stderr,
                "log: status %d, %zu rows, %zu bad lines, %ld lines, %zu missing, igrf %d, utc %d, attitude %d (%zu "
                "rows)\n",
                (int)st, log.n, log.bad_total, log.lines, log.missing, log.ref_from_igrf, log.time_from_utc,
                log.have_att, log.att_rows);
    }
    int bad = 0;
    switch (st) {
    case HS_LOG_OK:
        bad = check_rows(&log, &opt, fail);
        if (!bad) {
            bad = run_filter(&log, fail);
        }
        if (!bad) {
            bad = check_summary(&log, fail);
        }
        break;
    case HS_LOG_ERR_EMPTY:
    case HS_LOG_ERR_NOT_CSV:
    case HS_LOG_ERR_COLUMN:
        if (log.rows != NULL || log.n != 0) {
            bad = fz_fail(fail, "status %d but %zu rows kept", (int)st, log.n);
        }
        break;
    default:
        /* open, memory and option errors cannot happen here */
        bad = fz_fail(fail, "hs_log_read returned %d", (int)st);
        break;
    }
    hs_log_free(&log);
    return bad;
}

#ifdef FZ_LIBFUZZER
int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    fz_fail_t fail;
    if (fz_log_run(data, size, &fail) != 0) {
        fprintf(stderr, "fuzz_log invariant failed: %s\n", fail.msg);
        abort();
    }
    return 0;
}
#endif
