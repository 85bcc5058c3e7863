/* SPDX-License-Identifier: Apache-2.0 */
/* hs_log: CSV log reader of host_sim replay (see hs_log.h). */
#define _POSIX_C_SOURCE 200809L

#include "hs_log.h"

#include <ctype.h>
#include <errno.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>
#include <sys/stat.h>

#include "hs_text.h"
#include "magcal/magcal_igrf.h"

/* Values beyond these are not a measurement of anything (they are about a
 * hundred times the largest real instrument range or orbit), so the line is
 * skipped as malformed; values merely out of the sensor's or filter's range
 * are passed on and rejected, with their reason, by the filter. */
#define HS_ABSURD_FIELD_NT 1.0e7
#define HS_ABSURD_DUTY 100.0
#define HS_ABSURD_HREF_NT 1.0e6
#define HS_ABSURD_SIGMA_NT 1.0e6
#define HS_ABSURD_TIME_S 1.0e11
#define HS_ABSURD_ALT_KM 1.0e6
#define HS_MIN_ALT_KM (-1000.0)
#define HS_US_PER_S 1.0e6
#define HS_DEFAULT_MAX_MESSAGES 20
#define HS_ROWS_INITIAL 1024

static const char *const col_names[HS_COL_COUNT] = {
    "t", "utc", "bx", "by", "bz", "ux", "uy", "uz", "href", "href_sigma_nT", "lat", "lon", "alt"};

static const char *const bad_str[HS_BAD_COUNT] = {
    "wrong number of fields", "text in a numeric field", "missing or NaN value",
    "absurd value",           "time not increasing",     "unreadable utc",
    "reference field not computable"};

static const char *const bad_key[HS_BAD_COUNT] = {"fields", "number", "nan", "absurd",
                                                  "time", "utc", "reference"};

void hs_log_options_default(hs_log_options_t *opt)
{
    memset(opt, 0, sizeof(*opt));
    for (int c = 0; c < HS_COL_COUNT; ++c) {
        opt->names[c] = col_names[c];
    }
    opt->b_scale = 1.0;
    opt->duty_scale = 1.0;
    for (int i = 0; i < 3; ++i) {
        opt->b_axis[i] = i;
        opt->b_sign[i] = 1;
        opt->u_axis[i] = i;
        opt->u_sign[i] = 1;
    }
    opt->ref = HS_REF_AUTO;
    opt->max_messages = HS_DEFAULT_MAX_MESSAGES;
}

const char *hs_log_column_name(hs_col_t col)
{
    return (col >= 0 && col < HS_COL_COUNT) ? col_names[col] : "?";
}

int hs_log_column_by_name(const char *name)
{
    for (int c = 0; c < HS_COL_COUNT; ++c) {
        if (strcasecmp(name, col_names[c]) == 0) {
            return c;
        }
    }
    /* accepted aliases */
    if (strcasecmp(name, "href_sigma") == 0) {
        return HS_COL_HREF_SIGMA;
    }
    return -1;
}

const char *hs_log_bad_str(hs_bad_t kind)
{
    return (kind >= 0 && kind < HS_BAD_COUNT) ? bad_str[kind] : "?";
}

const char *hs_log_bad_key(hs_bad_t kind)
{
    return (kind >= 0 && kind < HS_BAD_COUNT) ? bad_key[kind] : "?";
}

int hs_log_parse_axes(const char *text, int axis[3], int sign[3])
{
    int used[3] = {0, 0, 0};
    const char *p = text;
    for (int i = 0; i < 3; ++i) {
        while (*p == ' ') {
            ++p;
        }
        sign[i] = 1;
        if (*p == '-' || *p == '+') {
            sign[i] = (*p == '-') ? -1 : 1;
            ++p;
        }
        int c = tolower((unsigned char)*p);
        if (c < 'x' || c > 'z') {
            return -1;
        }
        axis[i] = c - 'x';
        if (used[axis[i]]) {
            return -1;
        }
        used[axis[i]] = 1;
        ++p;
        while (*p == ' ') {
            ++p;
        }
        if (i < 2) {
            if (*p != ',') {
                return -1;
            }
            ++p;
        }
    }
    return (*p == '\0') ? 0 : -1;
}

/* ---- small string helpers ---------------------------------------------- */

static char *trim(char *s)
{
    while (*s != '\0' && isspace((unsigned char)*s)) {
        ++s;
    }
    size_t n = strlen(s);
    while (n > 0 && isspace((unsigned char)s[n - 1])) {
        s[--n] = '\0';
    }
    return s;
}

/* Split s in place at commas; returns the number of fields (at most max;
 * *more is set when there were more). */
static size_t split(char *s, char **fields, size_t max, int *more)
{
    size_t n = 0;
    *more = 0;
    char *p = s;
    for (;;) {
        char *comma = strchr(p, ',');
        if (comma != NULL) {
            *comma = '\0';
        }
        if (n < max) {
            fields[n] = trim(p);
        } else {
            *more = 1;
        }
        ++n;
        if (comma == NULL) {
            break;
        }
        p = comma + 1;
    }
    return n;
}

typedef enum { NUM_OK = 0, NUM_EMPTY_OR_NAN, NUM_TEXT } num_status_t;

static num_status_t parse_number(const char *s, double *v)
{
    if (*s == '\0' || strcasecmp(s, "nan") == 0 || strcasecmp(s, "-nan") == 0) {
        *v = NAN;
        return NUM_EMPTY_OR_NAN;
    }
    char *end = NULL;
    errno = 0;
    double x = strtod(s, &end);
    if (end == s || *end != '\0') {
        return NUM_TEXT;
    }
    if (isnan(x)) {
        *v = NAN;
        return NUM_EMPTY_OR_NAN;
    }
    *v = x; /* overflow gives +/-HUGE_VAL, caught as absurd */
    return NUM_OK;
}

static int has_binary(const char *s, size_t len)
{
    if (strlen(s) != len) {
        return 1; /* an embedded NUL */
    }
    for (size_t i = 0; i < len; ++i) {
        unsigned char c = (unsigned char)s[i];
        if (c < 0x20 && c != '\t' && c != '\r' && c != '\n') {
            return 1;
        }
    }
    return 0;
}

/* ---- diagnostics ------------------------------------------------------- */

typedef struct {
    FILE *diag;
    const char *path;
    int printed;
    int max;
} diag_t;

static void report(diag_t *d, long line, const char *fmt, const char *a, const char *b)
{
    if (d->diag == NULL) {
        return;
    }
    if (d->printed < d->max) {
        /* a and b may repeat the line's text: a short, printable copy */
        char ea[HS_ECHO_SIZE], eb[HS_ECHO_SIZE];
        fprintf(d->diag, "%s:%ld: ", d->path, line);
        fprintf(d->diag, fmt, hs_echo(a, ea, sizeof ea), hs_echo(b, eb, sizeof eb));
        fprintf(d->diag, "; line skipped\n");
    } else if (d->printed == d->max) {
        fprintf(d->diag, "%s: further bad lines are counted but not listed\n", d->path);
    }
    d->printed++;
}

static void count_bad(hs_log_t *log, hs_bad_t kind, long line)
{
    if (log->bad[kind] == 0) {
        log->first_bad_line[kind] = line;
    }
    log->bad[kind]++;
    log->bad_total++;
}

static int push_row(void *ctx, const hs_log_row_t *row)
{
    hs_log_t *log = ctx;
    if (log->n == log->cap) {
        size_t cap = (log->cap == 0) ? HS_ROWS_INITIAL : 2 * log->cap;
        hs_log_row_t *r = realloc(log->rows, cap * sizeof(*r));
        if (r == NULL) {
            return -1;
        }
        log->rows = r;
        log->cap = cap;
    }
    log->rows[log->n++] = *row;
    return 0;
}

void hs_log_free(hs_log_t *log)
{
    free(log->rows);
    memset(log, 0, sizeof(*log));
}

/* ---- the reader -------------------------------------------------------- */

typedef struct {
    int idx[HS_COL_COUNT];           /* field index of each logical column, -1 if absent */
    const char *name[HS_COL_COUNT];  /* its name in the file, for messages */
    size_t nfields;
} header_t;

/* Whether a header field can be a column name: no control characters
 * (names in any language, UTF-8 or not, are fine: unknown ones are ignored). */
static int name_ok(const char *name)
{
    for (const char *p = name; *p != '\0'; ++p) {
        const unsigned char c = (unsigned char)*p;
        if (c < 0x20u || c == 0x7fu) {
            return 0;
        }
    }
    return 1;
}

/* Warn about a name the header holds more than once, or about two names
 * for one column: the first field found is the one used. */
static void warn_duplicates(diag_t *d, long lineno, char **fields, size_t n, const header_t *h)
{
    if (d->diag == NULL) {
        return;
    }
    char e1[HS_ECHO_SIZE], e2[HS_ECHO_SIZE];
    for (int c = 0; c < HS_COL_COUNT; ++c) {
        if (h->idx[c] < 0) {
            continue;
        }
        for (size_t f = (size_t)h->idx[c] + 1; f < n; ++f) {
            const int same = strcasecmp(fields[f], h->name[c]) == 0;
            const int alias = c == HS_COL_HREF_SIGMA && strcasecmp(fields[f], "href_sigma") == 0;
            if (same || alias) {
                fprintf(d->diag, "%s:%ld: warning: %s '%s' (field %zu) and '%s' (field %zu): column %s is read "
                        "from field %d, the other is ignored\n",
                        d->path, lineno, same ? "the header repeats" : "two names for one column",
                        hs_echo(fields[h->idx[c]], e1, sizeof e1), (size_t)h->idx[c] + 1,
                        hs_echo(fields[f], e2, sizeof e2), f + 1, col_names[c], h->idx[c] + 1);
            }
        }
        for (int c2 = c + 1; c2 < HS_COL_COUNT; ++c2) {
            if (h->idx[c2] == h->idx[c]) {
                fprintf(d->diag, "%s:%ld: warning: field %d ('%s') is read as both %s and %s (--map)\n", d->path,
                        lineno, h->idx[c] + 1, hs_echo(fields[h->idx[c]], e1, sizeof e1), col_names[c],
                        col_names[c2]);
            }
        }
        if (strcmp(h->name[c], col_names[c]) != 0) {
            /* mapped elsewhere: a field with the default name is ignored */
            for (size_t f = 0; f < n; ++f) {
                if (strcasecmp(fields[f], col_names[c]) == 0) {
                    fprintf(d->diag, "%s:%ld: warning: field %zu ('%s') is ignored: %s is read from '%s' "
                            "(--map)\n",
                            d->path, lineno, f + 1, hs_echo(fields[f], e1, sizeof e1), col_names[c],
                            hs_echo(h->name[c], e2, sizeof e2));
                }
            }
        }
    }
}

static hs_log_status_t parse_header(char *line, const hs_log_options_t *opt, header_t *h,
                                    diag_t *d, long lineno)
{
    size_t max = 1;
    for (const char *p = line; *p != '\0'; ++p) {
        max += (*p == ',');
    }
    char **fields = calloc(max, sizeof(*fields));
    if (fields == NULL) {
        return HS_LOG_ERR_MEMORY;
    }
    int more = 0;
    size_t n = split(line, fields, max, &more);
    h->nfields = n;
    for (int c = 0; c < HS_COL_COUNT; ++c) {
        h->idx[c] = -1;
        const char *want = opt->names[c] ? opt->names[c] : col_names[c];
        h->name[c] = want;
        for (size_t f = 0; f < n; ++f) {
            if (strcasecmp(fields[f], want) == 0) {
                h->idx[c] = (int)f;
                break;
            }
        }
    }
    /* the alias of the sigma column, unless mapped explicitly */
    if (h->idx[HS_COL_HREF_SIGMA] < 0 && opt->names[HS_COL_HREF_SIGMA] != NULL &&
        strcmp(opt->names[HS_COL_HREF_SIGMA], col_names[HS_COL_HREF_SIGMA]) == 0) {
        for (size_t f = 0; f < n && h->idx[HS_COL_HREF_SIGMA] < 0; ++f) {
            if (strcasecmp(fields[f], "href_sigma") == 0) {
                h->idx[HS_COL_HREF_SIGMA] = (int)f;
            }
        }
    }
    int names_ok = 1;
    for (size_t f = 0; f < n; ++f) {
        names_ok = names_ok && name_ok(fields[f]);
    }
    if (!names_ok || n < 2) {
        if (d->diag) {
            fprintf(d->diag,
                    "%s:%ld: not a CSV log: the header must be comma-separated column names "
                    "(found %zu field%s)\n",
                    d->path, lineno, n, n == 1 ? "" : "s");
        }
        free(fields);
        return HS_LOG_ERR_NOT_CSV;
    }
    warn_duplicates(d, lineno, fields, n, h);
    free(fields);
    return HS_LOG_OK;
}

static void missing_column(diag_t *d, const hs_log_options_t *opt, hs_col_t c, const char *why)
{
    if (d->diag == NULL) {
        return;
    }
    const char *name = opt->names[c] ? opt->names[c] : col_names[c];
    char echo[HS_ECHO_SIZE];
    if (strcmp(name, col_names[c]) != 0) {
        fprintf(d->diag, "%s: required column '%s' (mapped from %s) not in the header%s\n",
                d->path, hs_echo(name, echo, sizeof echo), col_names[c], why);
    } else {
        fprintf(d->diag, "%s: required column '%s' not in the header%s\n", d->path, name, why);
    }
}

static hs_log_status_t check_columns(const header_t *h, const hs_log_options_t *opt,
                                     hs_log_t *log, diag_t *d)
{
    if (h->idx[HS_COL_T] < 0 && h->idx[HS_COL_UTC] < 0) {
        missing_column(d, opt, HS_COL_T, " (nor 'utc'): no time");
        return HS_LOG_ERR_COLUMN;
    }
    for (int c = HS_COL_BX; c <= HS_COL_BZ; ++c) {
        if (h->idx[c] < 0) {
            missing_column(d, opt, (hs_col_t)c, ": no magnetometer reading");
            return HS_LOG_ERR_COLUMN;
        }
    }
    int nduty = 0;
    for (int c = HS_COL_UX; c <= HS_COL_UZ; ++c) {
        nduty += (h->idx[c] >= 0);
    }
    if (nduty != 0 && nduty != 3) {
        for (int c = HS_COL_UX; c <= HS_COL_UZ; ++c) {
            if (h->idx[c] < 0) {
                missing_column(d, opt, (hs_col_t)c, " (duty columns come in threes)");
            }
        }
        return HS_LOG_ERR_COLUMN;
    }
    log->have_duty = (nduty == 3);
    log->have_href_sigma = (h->idx[HS_COL_HREF_SIGMA] >= 0);
    log->time_from_utc = (h->idx[HS_COL_T] < 0);

    int have_href = (h->idx[HS_COL_HREF] >= 0);
    int have_pos = h->idx[HS_COL_LAT] >= 0 && h->idx[HS_COL_LON] >= 0 &&
                   h->idx[HS_COL_ALT] >= 0 && h->idx[HS_COL_UTC] >= 0;
    hs_ref_mode_t ref = opt->ref;
    if (ref == HS_REF_AUTO) {
        ref = have_href ? HS_REF_HREF : HS_REF_IGRF;
    }
    if (ref == HS_REF_HREF) {
        if (!have_href) {
            missing_column(d, opt, HS_COL_HREF, ": no reference magnitude");
            return HS_LOG_ERR_COLUMN;
        }
        log->ref_from_igrf = 0;
        return HS_LOG_OK;
    }
    if (!have_pos) {
        if (d->diag) {
            fprintf(d->diag,
                    "%s: no reference: the header has neither '%s' nor all of '%s', '%s', '%s' "
                    "and '%s'\n",
                    d->path, opt->names[HS_COL_HREF], opt->names[HS_COL_LAT],
                    opt->names[HS_COL_LON], opt->names[HS_COL_ALT], opt->names[HS_COL_UTC]);
        }
        return HS_LOG_ERR_COLUMN;
    }
    log->ref_from_igrf = 1;
    return HS_LOG_OK;
}

/* Parse a numeric field; on failure count and report, return -1. */
static int field_number(char **fields, const header_t *h, hs_col_t c, double *v, int nan_ok,
                        hs_log_t *log, diag_t *d, long lineno)
{
    int i = h->idx[c];
    num_status_t st = parse_number(fields[i], v);
    if (st == NUM_TEXT) {
        count_bad(log, HS_BAD_NUMBER, lineno);
        report(d, lineno, "column '%s': '%s' is not a number", h->name[c], fields[i]);
        return -1;
    }
    if (st == NUM_EMPTY_OR_NAN && !nan_ok) {
        count_bad(log, HS_BAD_NAN, lineno);
        report(d, lineno, "column '%s': %s", h->name[c],
               fields[i][0] == '\0' ? "empty" : "NaN");
        return -1;
    }
    return 0;
}

/* Count and report an absurd value; returns 0 (the row is skipped). */
static int absurd(hs_log_t *log, diag_t *d, long lineno, const header_t *h, hs_col_t c,
                  const char *value)
{
    count_bad(log, HS_BAD_ABSURD, lineno);
    report(d, lineno, "column '%s': absurd value %s", h->name[c], value);
    return 0;
}

/* Why IGRF-14 refused the position or time of a line. */
static void report_igrf(diag_t *d, long lineno, const header_t *h, char **fields, int status)
{
    char what[128];
    switch (status) {
    case MAGCAL_IGRF_ERR_TIME:
        snprintf(what, sizeof what, "is outside the years IGRF-14 covers (%.0f-%.0f)", MAGCAL_IGRF_YEAR_MIN,
                 MAGCAL_IGRF_YEAR_MAX);
        report(d, lineno, "reference field: utc %s %s", fields[h->idx[HS_COL_UTC]], what);
        break;
    case MAGCAL_IGRF_ERR_RADIUS:
        snprintf(what, sizeof what, "km is outside the altitudes IGRF-14 accepts (%.0f km to a radius of %.0f km)",
                 MAGCAL_IGRF_MIN_HEIGHT_KM, MAGCAL_IGRF_MAX_RADIUS_KM);
        report(d, lineno, "reference field: column 'alt': %s %s", fields[h->idx[HS_COL_ALT]], what);
        break;
    case MAGCAL_IGRF_ERR_LATITUDE:
        report(d, lineno, "reference field: column 'lat': %s %s", fields[h->idx[HS_COL_LAT]],
               "is outside [-90, 90] deg");
        break;
    default:
        report(d, lineno, "reference field: IGRF-14 refused the position or time (%s)%s",
               magcal_status_str((magcal_status_t)status), "");
        break;
    }
}

/* What a read carries from line to line. */
typedef struct {
    double t0_utc;  /* utc of the first row (time from utc), NAN before it */
    double prev_t;  /* time of the last kept row */
    int have_prev;
} sequence_t;

/* Convert one data line into a row. Returns 1 if the row is kept, 0 if skipped. */
static int parse_row(char **fields, const header_t *h, const hs_log_options_t *opt,
                     hs_log_t *log, diag_t *d, long lineno, sequence_t *seq, hs_log_row_t *row)
{
    memset(row, 0, sizeof(*row));
    row->line = lineno;
    double raw[3];
    double unix_s = NAN;
    double year = NAN;

    if (h->idx[HS_COL_UTC] >= 0 && (log->time_from_utc || log->ref_from_igrf)) {
        if (hs_log_parse_utc(fields[h->idx[HS_COL_UTC]], &unix_s, &year) != 0) {
            count_bad(log, HS_BAD_UTC, lineno);
            report(d, lineno, "column 'utc': '%s' is not an ISO 8601 time%s",
                   fields[h->idx[HS_COL_UTC]], "");
            return 0;
        }
    }
    if (log->time_from_utc) {
        if (isnan(seq->t0_utc)) {
            seq->t0_utc = unix_s;
        }
        row->t_s = unix_s - seq->t0_utc;
    } else {
        if (field_number(fields, h, HS_COL_T, &row->t_s, 0, log, d, lineno) != 0) {
            return 0;
        }
        if (!(fabs(row->t_s) < HS_ABSURD_TIME_S)) {
            return absurd(log, d, lineno, h, HS_COL_T, fields[h->idx[HS_COL_T]]);
        }
    }

    int missing = 0;
    for (int i = 0; i < 3; ++i) {
        if (field_number(fields, h, (hs_col_t)(HS_COL_BX + i), &raw[i], 1, log, d, lineno) != 0) {
            return 0;
        }
        if (isnan(raw[i])) {
            missing = 1;
        } else if (!(fabs(raw[i] * opt->b_scale) < HS_ABSURD_FIELD_NT)) {
            return absurd(log, d, lineno, h, (hs_col_t)(HS_COL_BX + i), fields[h->idx[HS_COL_BX + i]]);
        }
    }
    for (int i = 0; i < 3; ++i) {
        row->b_nT[i] = (double)opt->b_sign[i] * raw[opt->b_axis[i]] * opt->b_scale;
    }
    if (log->have_duty) {
        for (int i = 0; i < 3; ++i) {
            if (field_number(fields, h, (hs_col_t)(HS_COL_UX + i), &raw[i], 1, log, d, lineno) != 0) {
                return 0;
            }
            if (!isnan(raw[i]) && !(fabs(raw[i] * opt->duty_scale) < HS_ABSURD_DUTY)) {
                return absurd(log, d, lineno, h, (hs_col_t)(HS_COL_UX + i), fields[h->idx[HS_COL_UX + i]]);
            }
        }
        for (int i = 0; i < 3; ++i) {
            row->duty[i] = (double)opt->u_sign[i] * raw[opt->u_axis[i]] * opt->duty_scale;
        }
    }

    if (log->ref_from_igrf) {
        double lat, lon, alt;
        if (field_number(fields, h, HS_COL_LAT, &lat, 0, log, d, lineno) != 0 ||
            field_number(fields, h, HS_COL_LON, &lon, 0, log, d, lineno) != 0 ||
            field_number(fields, h, HS_COL_ALT, &alt, 0, log, d, lineno) != 0) {
            return 0;
        }
        if (!(fabs(lat) <= 90.0)) {
            return absurd(log, d, lineno, h, HS_COL_LAT, fields[h->idx[HS_COL_LAT]]);
        }
        if (!(fabs(lon) <= 360.0)) {
            return absurd(log, d, lineno, h, HS_COL_LON, fields[h->idx[HS_COL_LON]]);
        }
        if (!(alt > HS_MIN_ALT_KM && alt < HS_ABSURD_ALT_KM)) {
            return absurd(log, d, lineno, h, HS_COL_ALT, fields[h->idx[HS_COL_ALT]]);
        }
        const int ref = hs_ref_igrf(year, lat, lon, alt, &row->href_nT);
        if (ref != 0) {
            count_bad(log, HS_BAD_REF, lineno);
            report_igrf(d, lineno, h, fields, ref);
            return 0;
        }
    } else {
        if (field_number(fields, h, HS_COL_HREF, &row->href_nT, 0, log, d, lineno) != 0) {
            return 0;
        }
        if (!(row->href_nT > 0.0 && row->href_nT < HS_ABSURD_HREF_NT)) {
            return absurd(log, d, lineno, h, HS_COL_HREF, fields[h->idx[HS_COL_HREF]]);
        }
    }
    if (log->have_href_sigma) {
        double s;
        if (field_number(fields, h, HS_COL_HREF_SIGMA, &s, 1, log, d, lineno) != 0) {
            return 0;
        }
        if (isnan(s)) {
            s = 0.0; /* none given for this sample: the configured value applies */
        } else if (!(s >= 0.0 && s < HS_ABSURD_SIGMA_NT)) {
            return absurd(log, d, lineno, h, HS_COL_HREF_SIGMA, fields[h->idx[HS_COL_HREF_SIGMA]]);
        }
        row->href_sigma_nT = s;
    }

    if (seq->have_prev && !(row->t_s > seq->prev_t)) {
        char now[32], before[32];
        snprintf(now, sizeof now, "%.6f", row->t_s);
        snprintf(before, sizeof before, "%.6f", seq->prev_t);
        count_bad(log, HS_BAD_TIME, lineno);
        report(d, lineno, "time %s s is not after the previous line's %s s", now, before);
        return 0;
    }
    row->t_us = (int64_t)llround(row->t_s * HS_US_PER_S);
    if (missing) {
        log->missing++;
    }
    seq->prev_t = row->t_s;
    seq->have_prev = 1;
    return 1;
}

hs_log_status_t hs_log_scan(const char *path, const hs_log_options_t *opt, hs_log_t *log,
                            hs_log_row_cb cb, void *ctx, FILE *diag)
{
    memset(log, 0, sizeof(*log));
    diag_t d = {diag, path, 0, opt->max_messages};
    for (int i = 0; i < 3; ++i) {
        if (opt->b_axis[i] < 0 || opt->b_axis[i] > 2 || opt->u_axis[i] < 0 || opt->u_axis[i] > 2) {
            if (diag) {
                fprintf(diag, "%s: invalid axis permutation\n", path);
            }
            return HS_LOG_ERR_OPTION;
        }
    }
    FILE *f = fopen(path, "rb");
    if (f == NULL) {
        if (diag) {
            fprintf(diag, "%s: cannot open: %s\n", path, strerror(errno));
        }
        return HS_LOG_ERR_OPEN;
    }
    struct stat st;
    if (fstat(fileno(f), &st) == 0 && S_ISDIR(st.st_mode)) {
        if (diag) {
            fprintf(diag, "%s: is a directory, not a log file\n", path);
        }
        fclose(f);
        return HS_LOG_ERR_OPEN;
    }
    char *line = NULL;
    size_t linecap = 0;
    ssize_t len;
    long lineno = 0;
    int have_header = 0;
    header_t h;
    char **fields = NULL;
    hs_log_status_t status = HS_LOG_OK;
    sequence_t seq = {NAN, 0.0, 0};

    while ((len = getline(&line, &linecap, f)) >= 0) {
        ++lineno;
        if (lineno == 1 && len >= 3 && (unsigned char)line[0] == 0xEF &&
            (unsigned char)line[1] == 0xBB && (unsigned char)line[2] == 0xBF) {
            /* a UTF-8 byte-order mark, as spreadsheet exports write it */
            memmove(line, line + 3, (size_t)len - 2);
            len -= 3;
        }
        if (has_binary(line, (size_t)len)) {
            if (!have_header) {
                if (diag) {
                    fprintf(diag, "%s:%ld: not a CSV log: binary data\n", path, lineno);
                }
                status = HS_LOG_ERR_NOT_CSV;
                break;
            }
            count_bad(log, HS_BAD_NUMBER, lineno);
            report(&d, lineno, "binary data%s%s", "", "");
            continue;
        }
        char *s = trim(line);
        if (*s == '\0' || *s == '#') {
            continue;
        }
        if (!have_header) {
            status = parse_header(s, opt, &h, &d, lineno);
            if (status == HS_LOG_OK) {
                status = check_columns(&h, opt, log, &d);
            }
            if (status != HS_LOG_OK) {
                break;
            }
            fields = calloc(h.nfields, sizeof(*fields));
            if (fields == NULL) {
                status = HS_LOG_ERR_MEMORY;
                break;
            }
            have_header = 1;
            continue;
        }
        int more = 0;
        size_t n = split(s, fields, h.nfields, &more);
        if (n != h.nfields) {
            char got[32], want[32];
            snprintf(got, sizeof got, "%zu", n);
            snprintf(want, sizeof want, "%zu", h.nfields);
            count_bad(log, HS_BAD_FIELDS, lineno);
            report(&d, lineno, "%s fields where the header has %s", got, want);
            continue;
        }
        hs_log_row_t row;
        if (parse_row(fields, &h, opt, log, &d, lineno, &seq, &row)) {
            if (cb(ctx, &row) != 0) {
                status = HS_LOG_ERR_MEMORY;
                break;
            }
            log->n++;
        }
    }
    log->lines = lineno;
    if (status == HS_LOG_OK && ferror(f)) {
        if (diag) {
            fprintf(diag, "%s:%ld: read error: %s\n", path, lineno + 1, strerror(errno));
        }
        status = HS_LOG_ERR_OPEN;
    }
    if (status == HS_LOG_OK && !have_header) {
        if (diag) {
            fprintf(diag, "%s: empty log: no header line%s\n", path,
                    lineno > 0 ? " (only comments or blank lines)" : "");
        }
        status = HS_LOG_ERR_EMPTY;
    }
    if (status == HS_LOG_ERR_MEMORY && diag) {
        fprintf(diag, "%s:%ld: out of memory (or of space for the temporary copy of the rows)\n", path, lineno);
    }
    free(fields);
    free(line);
    fclose(f);
    if (status != HS_LOG_OK) {
        log->n = 0;
    }
    return status;
}

hs_log_status_t hs_log_read(const char *path, const hs_log_options_t *opt, hs_log_t *log,
                            FILE *diag)
{
    hs_log_t rows;
    memset(&rows, 0, sizeof rows);
    const hs_log_status_t status = hs_log_scan(path, opt, log, push_row, &rows, diag);
    if (status != HS_LOG_OK) {
        free(rows.rows);
        return status;
    }
    log->rows = rows.rows;
    log->cap = rows.cap;
    return status;
}
