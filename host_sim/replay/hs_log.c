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

#include "hs_csv.h"
#include "hs_filter.h"
#include "hs_text.h"
#include "hs_time.h"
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
#define HS_ABSURD_POS_KM 1.0e6
/* a temperature (C) or an auxiliary channel beyond this is no measurement */
#define HS_ABSURD_AUX 1.0e6
/* a quaternion component beyond this, an attitude sigma beyond this (deg)
 * or a negative one, a reference-vector component beyond this (nT) */
#define HS_ABSURD_QUAT 10.0
#define HS_ABSURD_ATT_SIGMA_DEG 180.0
#define HS_ABSURD_HVEC_NT 1.0e6
#define HS_RAD_PER_DEG (3.14159265358979323846 / 180.0)
#define HS_KM_PER_M 1.0e-3
/* Characters of the header a missing-column message lists */
#define HS_FOUND_SIZE 400
#define HS_UNIT_SIZE 16

static const char *const col_names[HS_COL_COUNT] = {
    "t",    "utc",    "bx",     "by",     "bz",     "ux",    "uy",    "uz",   "href",
    "href_sigma_nT",  "lat",    "lon",    "alt",    "unix",  "gps",   "ecef_x", "ecef_y",
    "ecef_z", "eci_x", "eci_y", "eci_z", "temp", "aux1", "aux2",
    "qw", "qx", "qy", "qz", "att_sigma_deg", "att_sigma_x_deg", "att_sigma_y_deg", "att_sigma_z_deg",
    "hx", "hy", "hz"};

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
    opt->epoch_unix = NAN;
    opt->duty_max_age_s = HS_DEFAULT_DUTY_MAX_AGE_S;
    opt->from_t = NAN;
    opt->to_t = NAN;
    opt->from_unix = NAN;
    opt->to_unix = NAN;
    opt->decimate = 1;
    opt->temp_scale = 1.0;
    opt->aux_scale[0] = 1.0;
    opt->aux_scale[1] = 1.0;
    opt->attitude = 1;
    opt->att_frame = HS_ATT_FRAME_J2000;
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

typedef enum { NUM_OK = 0, NUM_EMPTY_OR_NAN, NUM_TEXT } num_status_t;

static num_status_t parse_number(const char *s, double *v)
{
    if (hs_csv_fast_double(s, v)) {
        return NUM_OK; /* strtod's value, without asking it (hs_csv.h) */
    }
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
    char unit[HS_COL_COUNT][HS_UNIT_SIZE]; /* its unit in brackets ("bx [nT]"), or "" */
    size_t nfields;
    char sep;                        /* the field separator */
    char found[HS_FOUND_SIZE];       /* the header's names, for messages */
    int have_where;
    hs_where_t where;                /* --where, compiled against this header */
} header_t;

/* "bx [nT]" -> "bx", unit "nT" (in place; the unit is copied). */
static void strip_unit(char *name, char *unit, size_t size)
{
    unit[0] = '\0';
    size_t n = strlen(name);
    if (n < 2 || name[n - 1] != ']') {
        return;
    }
    char *open = strrchr(name, '[');
    if (open == NULL) {
        return;
    }
    name[n - 1] = '\0';
    snprintf(unit, size, "%s", trim(open + 1));
    *open = '\0';
    char *t = trim(name);
    if (t != name) {
        memmove(name, t, strlen(t) + 1);
    }
}

/* The names of the header, comma-separated and shortened, for messages. */
static void list_found(header_t *h, char **fields, size_t n)
{
    size_t used = 0;
    h->found[0] = '\0';
    for (size_t f = 0; f < n; ++f) {
        char e[HS_ECHO_SIZE];
        const int w = snprintf(h->found + used, sizeof h->found - used, "%s%s", f ? ", " : "",
                               hs_echo(fields[f], e, sizeof e));
        if (w < 0 || used + (size_t)w >= sizeof h->found) {
            snprintf(h->found + (used < sizeof h->found - 5 ? used : sizeof h->found - 5),
                     5, "...");
            break;
        }
        used += (size_t)w;
    }
}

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
    h->sep = opt->sep ? opt->sep : hs_csv_detect_sep(line);
    const size_t max = hs_csv_count(line, h->sep);
    char **fields = calloc(max, sizeof(*fields));
    char (*units)[HS_UNIT_SIZE] = calloc(max, sizeof(*units));
    if (fields == NULL || units == NULL) {
        free(fields);
        free((void *)units);
        return HS_LOG_ERR_MEMORY;
    }
    size_t n = hs_csv_split(line, h->sep, fields, max);
    n = n < max ? n : max; /* equal unless out of memory in hs_csv_count */
    h->nfields = n;
    for (size_t f = 0; f < n; ++f) {
        strip_unit(fields[f], units[f], sizeof units[f]);
    }
    list_found(h, fields, n);
    for (int c = 0; c < HS_COL_COUNT; ++c) {
        h->idx[c] = -1;
        h->unit[c][0] = '\0';
        const char *want = opt->names[c] ? opt->names[c] : col_names[c];
        h->name[c] = want;
        for (size_t f = 0; f < n; ++f) {
            if (strcasecmp(fields[f], want) == 0) {
                h->idx[c] = (int)f;
                memcpy(h->unit[c], units[f], sizeof h->unit[c]);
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
                    "(or separated by ';' or tabs; found %zu field%s)\n",
                    d->path, lineno, n, n == 1 ? "" : "s");
        }
        free(fields);
        free((void *)units);
        return HS_LOG_ERR_NOT_CSV;
    }
    warn_duplicates(d, lineno, fields, n, h);
    hs_log_status_t st = HS_LOG_OK;
    h->have_where = 0;
    if (opt->where != NULL) {
        char err[HS_FOUND_SIZE + 200];
        if (hs_where_compile(&h->where, opt->where, fields, n, err, sizeof err) != 0) {
            if (d->diag) {
                fprintf(d->diag, "%s: --where: %s\n", d->path, err);
            }
            st = HS_LOG_ERR_OPTION;
        }
        h->have_where = 1;
    }
    free(fields);
    free((void *)units);
    return st;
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

/* After a missing-column message: what the header does hold. */
static void header_found(diag_t *d, const header_t *h)
{
    if (d->diag != NULL) {
        fprintf(d->diag, "%s: the header has: %s\n", d->path, h->found);
    }
}

static int have3(const header_t *h, hs_col_t first)
{
    return h->idx[first] >= 0 && h->idx[first + 1] >= 0 && h->idx[first + 2] >= 0;
}

/* The absolute time: utc, then unix, then gps, then t with --epoch. */
static int time_source(const header_t *h, const hs_log_options_t *opt)
{
    if (h->idx[HS_COL_UTC] >= 0) {
        return HS_TIME_UTC;
    }
    if (h->idx[HS_COL_UNIX] >= 0) {
        return HS_TIME_UNIX;
    }
    if (h->idx[HS_COL_GPS] >= 0) {
        return HS_TIME_GPS;
    }
    return (h->idx[HS_COL_T] >= 0 && isfinite(opt->epoch_unix)) ? HS_TIME_EPOCH : HS_TIME_NONE;
}

/* The position: lat/lon/alt, then ecef_x/y/z, then eci_x/y/z. */
static int pos_source(const header_t *h)
{
    if (h->idx[HS_COL_LAT] >= 0 && h->idx[HS_COL_LON] >= 0 && h->idx[HS_COL_ALT] >= 0) {
        return HS_POS_GEODETIC;
    }
    return have3(h, HS_COL_ECEF_X) ? HS_POS_ECEF : have3(h, HS_COL_ECI_X) ? HS_POS_ECI : HS_POS_NONE;
}

/* km per unit of the Cartesian position: --pos-unit, else the header's. */
static double pos_unit(const header_t *h, const hs_log_options_t *opt, int src)
{
    if (opt->pos_unit_km > 0) {
        return opt->pos_unit_km;
    }
    const char *u = h->unit[src == HS_POS_ECI ? HS_COL_ECI_X : HS_COL_ECEF_X];
    return strcmp(u, "m") == 0 ? HS_KM_PER_M : 1.0;
}

/* The attitude columns (issue 15): none, or qw..qz with a sigma (all three
 * per-axis columns or att_sigma_deg) and hx,hy,hz; a column asked for by
 * --map must be there. */
static hs_log_status_t check_attitude(const header_t *h, const hs_log_options_t *opt, hs_log_t *log, diag_t *d)
{
    for (int c = HS_COL_QW; c <= HS_COL_HZ; ++c) {
        if (h->idx[c] < 0 && opt->names[c] != NULL && strcmp(opt->names[c], col_names[c]) != 0) {
            missing_column(d, opt, (hs_col_t)c, " (asked for by --map)");
            header_found(d, h);
            return HS_LOG_ERR_COLUMN;
        }
    }
    int nq = 0;
    for (int c = HS_COL_QW; c <= HS_COL_QZ; ++c) {
        nq += (h->idx[c] >= 0);
    }
    log->att_columns = (nq == 4);
    if (nq == 0 || !opt->attitude) {
        return HS_LOG_OK;
    }
    const char *why = NULL;
    hs_col_t miss = HS_COL_QW;
    for (int c = HS_COL_QW; c <= HS_COL_QZ && why == NULL; ++c) {
        if (h->idx[c] < 0) {
            why = " (the attitude quaternion comes in fours: qw,qx,qy,qz)";
            miss = (hs_col_t)c;
        }
    }
    log->att_per_axis = have3(h, HS_COL_ATT_SIGMA_X);
    if (why == NULL && !log->att_per_axis && h->idx[HS_COL_ATT_SIGMA] < 0) {
        why = " (an attitude needs its one sigma: att_sigma_deg, or att_sigma_x/y/z_deg; or --attitude off)";
        miss = HS_COL_ATT_SIGMA;
    }
    const int nh = (h->idx[HS_COL_HX] >= 0) + (h->idx[HS_COL_HY] >= 0) + (h->idx[HS_COL_HZ] >= 0);
    if (why == NULL && nh == 0) {
        /* no H in the log: IGRF-14 at the position and time (--attitude-frame) */
        if (log->pos_source == HS_POS_NONE || log->time_source == HS_TIME_NONE) {
            why = " (an attitude needs the reference field vector hx,hy,hz in its frame, or a position with a time "
                  "to compute it from; or --attitude off)";
            miss = HS_COL_HX;
        }
        log->att_h_from_igrf = (why == NULL);
        log->att_h_frame = opt->att_frame;
    }
    for (int c = HS_COL_HX; c <= HS_COL_HZ && why == NULL && nh > 0; ++c) {
        if (h->idx[c] < 0) {
            why = " (an attitude needs the reference field vector hx,hy,hz in its frame; or --attitude off)";
            miss = (hs_col_t)c;
        }
    }
    if (why != NULL) {
        log->att_h_from_igrf = 0;
        missing_column(d, opt, miss, why);
        header_found(d, h);
        return HS_LOG_ERR_COLUMN;
    }
    log->have_att = 1;
    return HS_LOG_OK;
}

static hs_log_status_t check_columns(const header_t *h, const hs_log_options_t *opt,
                                     hs_log_t *log, diag_t *d)
{
    log->time_source = time_source(h, opt);
    if (h->idx[HS_COL_T] < 0 && log->time_source == HS_TIME_NONE) {
        missing_column(d, opt, HS_COL_T, " (nor 'utc', 'unix' or 'gps'): no time");
        header_found(d, h);
        return HS_LOG_ERR_COLUMN;
    }
    for (int c = HS_COL_BX; c <= HS_COL_BZ; ++c) {
        if (h->idx[c] < 0) {
            missing_column(d, opt, (hs_col_t)c, ": no magnetometer reading");
            header_found(d, h);
            return HS_LOG_ERR_COLUMN;
        }
    }
    int nduty = 0;
    for (int c = HS_COL_UX; c <= HS_COL_UZ; ++c) {
        nduty += (h->idx[c] >= 0);
    }
    if (nduty != 0 && nduty != 3 && opt->duty_path == NULL) {
        for (int c = HS_COL_UX; c <= HS_COL_UZ; ++c) {
            if (h->idx[c] < 0) {
                missing_column(d, opt, (hs_col_t)c, " (duty columns come in threes)");
            }
        }
        header_found(d, h);
        return HS_LOG_ERR_COLUMN;
    }
    if (nduty != 0 && opt->duty_path != NULL && d->diag != NULL) {
        fprintf(d->diag, "%s: warning: the duty columns of this file are ignored: the duty is read from %s "
                         "(--duty-log)\n",
                d->path, opt->duty_path);
    }
    log->have_duty = (nduty == 3) || opt->duty_path != NULL;
    log->have_href_sigma = (h->idx[HS_COL_HREF_SIGMA] >= 0);
    for (int c = HS_COL_TEMP; c <= HS_COL_AUX2; ++c) {
        /* optional, but a column asked for by --map must be there */
        if (h->idx[c] < 0 && opt->names[c] != NULL && strcmp(opt->names[c], col_names[c]) != 0) {
            missing_column(d, opt, (hs_col_t)c, " (asked for by --map)");
            header_found(d, h);
            return HS_LOG_ERR_COLUMN;
        }
    }
    log->pos_source = pos_source(h);
    log->pos_unit_km = pos_unit(h, opt, log->pos_source);
    if (check_attitude(h, opt, log, d) != HS_LOG_OK) {
        return HS_LOG_ERR_COLUMN;
    }
    log->have_temp = (h->idx[HS_COL_TEMP] >= 0);
    log->have_aux[0] = (h->idx[HS_COL_AUX1] >= 0);
    log->have_aux[1] = (h->idx[HS_COL_AUX2] >= 0);
    log->time_from_utc = (h->idx[HS_COL_T] < 0);

    int have_href = (h->idx[HS_COL_HREF] >= 0);
    hs_ref_mode_t ref = opt->ref;
    if (ref == HS_REF_AUTO) {
        ref = have_href ? HS_REF_HREF : HS_REF_IGRF;
    }
    if (ref == HS_REF_HREF) {
        if (!have_href) {
            missing_column(d, opt, HS_COL_HREF, ": no reference magnitude");
            header_found(d, h);
            return HS_LOG_ERR_COLUMN;
        }
        log->ref_from_igrf = 0;
        return HS_LOG_OK;
    }
    if (log->pos_source == HS_POS_NONE || log->time_source == HS_TIME_NONE) {
        if (d->diag) {
            fprintf(d->diag,
                    "%s: no reference: the header has neither '%s' nor a position ('%s', '%s', '%s'; "
                    "or ecef_x/y/z; or eci_x/y/z) with a time ('%s', unix, gps, or t with --epoch)\n",
                    d->path, opt->names[HS_COL_HREF], opt->names[HS_COL_LAT], opt->names[HS_COL_LON],
                    opt->names[HS_COL_ALT], opt->names[HS_COL_UTC]);
        }
        header_found(d, h);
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
    const int geodetic = h->idx[HS_COL_LAT] >= 0 && h->idx[HS_COL_ALT] >= 0;
    if (h->idx[HS_COL_UTC] < 0 && status == MAGCAL_IGRF_ERR_TIME) {
        status = 0; /* the time came from another column: the generic message */
    }
    if (!geodetic && (status == MAGCAL_IGRF_ERR_RADIUS || status == MAGCAL_IGRF_ERR_LATITUDE)) {
        status = 0;
    }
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
    int need_abs;   /* a row without its absolute time is skipped (the time or the reference needs it) */
    double epoch;   /* --epoch (Unix s), NAN if none */
} sequence_t;

/* One data line being converted: its fields and where it is reported. */
typedef struct {
    char **fields;
    const header_t *h;
    hs_log_t *log;
    diag_t *d;
    long lineno;
} line_t;

static int line_number(const line_t *l, hs_col_t c, double *v, int nan_ok)
{
    return field_number(l->fields, l->h, c, v, nan_ok, l->log, l->d, l->lineno);
}

static int line_absurd(const line_t *l, hs_col_t c)
{
    return absurd(l->log, l->d, l->lineno, l->h, c, l->fields[l->h->idx[c]]);
}

/* The absolute time of the line from the utc, unix or gps column. With
 * strict, an unreadable value is counted and reported. 1 or 0. */
static int abs_time(const line_t *l, int strict, double *unix_s)
{
    const header_t *h = l->h;
    const int src = l->log->time_source;
    if (src == HS_TIME_UTC) {
        const char *text = l->fields[h->idx[HS_COL_UTC]];
        double year;
        if (hs_log_parse_utc(text, unix_s, &year) == 0) {
            return 1;
        }
        if (strict) {
            count_bad(l->log, HS_BAD_UTC, l->lineno);
            report(l->d, l->lineno, "column 'utc': '%s' is not an ISO 8601 time%s", text, "");
        }
        return 0;
    }
    const hs_col_t c = (src == HS_TIME_GPS) ? HS_COL_GPS : HS_COL_UNIX;
    double v;
    if (strict) {
        if (line_number(l, c, &v, 0) != 0) {
            return 0;
        }
    } else if (parse_number(l->fields[h->idx[c]], &v) != NUM_OK) {
        return 0;
    }
    if (!(fabs(v) < HS_ABSURD_TIME_S)) {
        return strict ? line_absurd(l, c) : 0;
    }
    if (src == HS_TIME_GPS) {
        return hs_gps_to_unix(v, unix_s) == 0;
    }
    *unix_s = v;
    return 1;
}

/* The time of the line: t as in the file, or the absolute time since the
 * first row when there is no t; also the absolute time and *year for IGRF. */
static int row_time(const line_t *l, sequence_t *seq, hs_log_row_t *row, double *year)
{
    double unix_s = NAN;
    const int src = l->log->time_source;
    if (src != HS_TIME_NONE && src != HS_TIME_EPOCH && !abs_time(l, seq->need_abs, &unix_s)) {
        if (seq->need_abs) {
            return 0;
        }
        unix_s = NAN;
    }
    if (l->log->time_from_utc) {
        if (isnan(seq->t0_utc)) {
            seq->t0_utc = unix_s;
        }
        row->t_s = unix_s - seq->t0_utc;
    } else {
        if (line_number(l, HS_COL_T, &row->t_s, 0) != 0) {
            return 0;
        }
        if (!(fabs(row->t_s) < HS_ABSURD_TIME_S)) {
            return line_absurd(l, HS_COL_T);
        }
        if (src == HS_TIME_EPOCH) {
            unix_s = seq->epoch + row->t_s;
        }
    }
    row->unix_s = unix_s;
    if (!isfinite(unix_s) || hs_unix_to_decimal_year(unix_s, year) != 0) {
        *year = NAN;
    }
    return 1;
}

/* Three columns from first on (bx,by,bz or ux,uy,uz; empty = NaN), each
 * below limit after scaling, permuted into the sensor frame. */
static int row_vector(const line_t *l, hs_col_t first, double scale, const int axis[3], const int sign[3],
                      double limit, double out[3])
{
    double raw[3];
    for (int i = 0; i < 3; ++i) {
        const hs_col_t c = (hs_col_t)((int)first + i);
        if (line_number(l, c, &raw[i], 1) != 0) {
            return 0;
        }
        if (!isnan(raw[i]) && !(fabs(raw[i] * scale) < limit)) {
            return line_absurd(l, c);
        }
    }
    for (int i = 0; i < 3; ++i) {
        out[i] = (double)sign[i] * raw[axis[i]] * scale;
    }
    return 1;
}

/* The position of the line for IGRF-14: geodetic lat, lon (deg), alt (km),
 * or ECEF / ECI (km after the unit). 1, or 0 for a bad line; with nan_ok an
 * empty or nan cell gives 1 with pos[0] NAN (no position on this line). */
static int row_position(const line_t *l, int nan_ok, double pos[3])
{
    const int src = l->log->pos_source;
    const hs_col_t first = src == HS_POS_GEODETIC ? HS_COL_LAT : src == HS_POS_ECI ? HS_COL_ECI_X : HS_COL_ECEF_X;
    int missing = 0;
    for (int i = 0; i < 3; ++i) {
        const hs_col_t c = (hs_col_t)((int)first + i);
        if (line_number(l, c, &pos[i], nan_ok) != 0) {
            return 0;
        }
        missing = missing || isnan(pos[i]);
        if (src != HS_POS_GEODETIC && !isnan(pos[i])) {
            pos[i] *= l->log->pos_unit_km;
            if (!(fabs(pos[i]) < HS_ABSURD_POS_KM)) {
                return line_absurd(l, c);
            }
        }
    }
    if (missing) {
        pos[0] = NAN;
        return 1;
    }
    if (src != HS_POS_GEODETIC) {
        return 1;
    }
    if (!(fabs(pos[0]) <= 90.0)) {
        return line_absurd(l, HS_COL_LAT);
    }
    if (!(fabs(pos[1]) <= 360.0)) {
        return line_absurd(l, HS_COL_LON);
    }
    return (pos[2] > HS_MIN_ALT_KM && pos[2] < HS_ABSURD_ALT_KM) ? 1 : line_absurd(l, HS_COL_ALT);
}

/* The reference magnitude: the href column, or IGRF-14 at the position;
 * then (h_vec not NULL, the log's H from IGRF-14) also the field vector in
 * the attitude's frame. */
static int row_reference(const line_t *l, double year, hs_log_row_t *row, double h_vec[3])
{
    if (!l->log->ref_from_igrf) {
        if (line_number(l, HS_COL_HREF, &row->href_nT, 0) != 0) {
            return 0;
        }
        return (row->href_nT > 0.0 && row->href_nT < HS_ABSURD_HREF_NT) ? 1 : line_absurd(l, HS_COL_HREF);
    }
    double pos[3], h[3];
    if (!row_position(l, 0, pos)) {
        return 0;
    }
    const int frame = h_vec != NULL ? l->log->att_h_frame : HS_ATT_FRAME_ECEF; /* ECEF: no rotation to make */
    const int ref = hs_ref_igrf_vector(year, row->unix_s, l->log->pos_source, pos, frame, h, &row->href_nT);
    if (ref != 0) {
        count_bad(l->log, HS_BAD_REF, l->lineno);
        report_igrf(l->d, l->lineno, l->h, l->fields, ref);
        return 0;
    }
    if (h_vec != NULL) {
        memcpy(h_vec, h, sizeof h);
    }
    return 1;
}

/* The per-sample reference sigma, 0 when none is given. */
static int row_sigma(const line_t *l, hs_log_row_t *row)
{
    double s;
    if (line_number(l, HS_COL_HREF_SIGMA, &s, 1) != 0) {
        return 0;
    }
    if (isnan(s)) {
        s = 0.0; /* none given for this sample: the configured value applies */
    } else if (!(s >= 0.0 && s < HS_ABSURD_SIGMA_NT)) {
        return line_absurd(l, HS_COL_HREF_SIGMA);
    }
    row->href_sigma_nT = s;
    return 1;
}

/* An optional auxiliary input (temp, aux1, aux2): count * scale + offset;
 * NAN without the column or for an empty/nan cell. */
static int row_aux(const line_t *l, hs_col_t c, double scale, double offset, double *out)
{
    *out = NAN;
    if (l->h->idx[c] < 0) {
        return 1;
    }
    double v;
    if (line_number(l, c, &v, 1) != 0) {
        return 0;
    }
    if (isnan(v)) {
        return 1;
    }
    *out = v * scale + offset;
    return fabs(*out) < HS_ABSURD_AUX ? 1 : line_absurd(l, c);
}

/* One optional number of the attitude: NAN for an empty or nan cell, else
 * below limit in magnitude (and not negative with non_negative). */
static int row_att_number(const line_t *l, hs_col_t c, double limit, int non_negative, double *out)
{
    if (line_number(l, c, out, 1) != 0) {
        return 0;
    }
    if (isnan(*out)) {
        return 1;
    }
    return (fabs(*out) < limit && !(non_negative && *out < 0.0)) ? 1 : line_absurd(l, c);
}

/* H of a row from IGRF-14 (a log without hx,hy,hz) when the reference
 * did not give it: at the row's position and time, NAN without them. */
static void row_igrf_vector(const line_t *l, double year, const hs_log_row_t *row, double hv[3])
{
    double pos[3], f;
    if (!isnan(hv[0])) {
        return;
    }
    if (isfinite(year) && row_position(l, 1, pos) && !isnan(pos[0]) &&
        hs_ref_igrf_vector(year, row->unix_s, l->log->pos_source, pos, l->log->att_h_frame, hv, &f) == 0) {
        return;
    }
    hv[0] = NAN;
}

/* The attitude of a row (issue 15): q, sigma (deg -> rad) and H, all NAN
 * unless every cell is a number. h_igrf: H from the reference (NAN if not
 * computed there) for a log without hx,hy,hz. 1, or 0 for a bad line. */
static int row_attitude(const line_t *l, double year, const double h_igrf[3], hs_log_row_t *row)
{
    double q[4], sg[3], hv[3];
    const int from_igrf = l->log->att_h_from_igrf;
    int ok = 1;
    for (int i = 0; i < 4; ++i) {
        ok = ok && row_att_number(l, (hs_col_t)(HS_COL_QW + i), HS_ABSURD_QUAT, 0, &q[i]);
    }
    for (int i = 0; i < 3; ++i) {
        const hs_col_t c = l->log->att_per_axis ? (hs_col_t)(HS_COL_ATT_SIGMA_X + i) : HS_COL_ATT_SIGMA;
        ok = ok && row_att_number(l, c, HS_ABSURD_ATT_SIGMA_DEG, 1, &sg[i]);
        if (from_igrf) {
            hv[i] = h_igrf[i];
        } else {
            ok = ok && row_att_number(l, (hs_col_t)(HS_COL_HX + i), HS_ABSURD_HVEC_NT, 0, &hv[i]);
        }
    }
    if (!ok) {
        return 0;
    }
    int all = !isnan(q[3]);
    for (int i = 0; i < 3; ++i) {
        all = all && !isnan(q[i]) && !isnan(sg[i]);
    }
    if (all && from_igrf) {
        row_igrf_vector(l, year, row, hv);
        l->log->att_no_ref += isnan(hv[0]) ? 1u : 0u;
    }
    all = all && !isnan(hv[0]) && !isnan(hv[1]) && !isnan(hv[2]);
    if (!all) {
        return 1; /* no attitude for this sample */
    }
    memcpy(row->q_att, q, sizeof q);
    for (int i = 0; i < 3; ++i) {
        row->att_sigma_rad[i] = sg[i] * HS_RAD_PER_DEG;
    }
    memcpy(row->h_vec_nT, hv, sizeof hv);
    return 1;
}

/* Convert one data line into a row. Returns 1 if the row is kept, 0 if skipped. */
static int parse_row(char **fields, const header_t *h, const hs_log_options_t *opt,
                     hs_log_t *log, diag_t *d, long lineno, sequence_t *seq, hs_log_row_t *row)
{
    const line_t l = {fields, h, log, d, lineno};
    double year = NAN;
    double h_igrf[3] = {NAN, NAN, NAN};
    memset(row, 0, sizeof(*row));
    row->line = lineno;
    for (int i = 0; i < 4; ++i) {
        row->q_att[i] = NAN;
    }
    for (int i = 0; i < 3; ++i) {
        row->att_sigma_rad[i] = NAN;
        row->h_vec_nT[i] = NAN;
    }
    if (!row_time(&l, seq, row, &year) ||
        !row_vector(&l, HS_COL_BX, opt->b_scale, opt->b_axis, opt->b_sign, HS_ABSURD_FIELD_NT, row->b_nT) ||
        (log->have_duty && opt->duty_path == NULL &&
         !row_vector(&l, HS_COL_UX, opt->duty_scale, opt->u_axis, opt->u_sign, HS_ABSURD_DUTY, row->duty)) ||
        !row_reference(&l, year, row, log->att_h_from_igrf ? h_igrf : NULL) ||
        (log->have_href_sigma && !row_sigma(&l, row))) {
        return 0;
    }
    if (!row_aux(&l, HS_COL_TEMP, opt->temp_scale, opt->temp_offset, &row->temp_C) ||
        !row_aux(&l, HS_COL_AUX1, opt->aux_scale[0], 0.0, &row->aux[0]) ||
        !row_aux(&l, HS_COL_AUX2, opt->aux_scale[1], 0.0, &row->aux[1]) ||
        (log->have_att && !row_attitude(&l, year, h_igrf, row))) {
        return 0;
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
    if (isnan(row->b_nT[0]) || isnan(row->b_nT[1]) || isnan(row->b_nT[2])) {
        log->missing++;
    }
    log->temp_missing += log->have_temp && isnan(row->temp_C);
    log->aux_missing[0] += log->have_aux[0] && isnan(row->aux[0]);
    log->aux_missing[1] += log->have_aux[1] && isnan(row->aux[1]);
    log->att_rows += isnan(row->q_att[0]) ? 0u : 1u;
    seq->prev_t = row->t_s;
    seq->have_prev = 1;
    return 1;
}

/* The torquer file of --duty-log: its rows are read ahead of the
 * magnetometer rows and each duty is held until the next one, at most
 * opt->duty_max_age_s (hold-last-value). */
typedef struct {
    hs_csv_t csv;
    hs_log_t log;      /* its own flags and counts */
    diag_t d;
    header_t h;
    char **fields;
    sequence_t seq;
    int by_unix;       /* merged on the absolute time (else on t as in both files) */
    int have_cur, have_next, eof;
    double cur_key, next_key;
    double cur[3], next[3];
} duty_stream_t;

/* A read in progress. */
typedef struct {
    const hs_log_options_t *opt;
    hs_log_t *log;
    diag_t d;
    header_t h;
    int have_header;
    char **fields; /* h.nfields pointers into the current line */
    sequence_t seq;
    hs_log_row_cb cb;
    void *ctx;
    size_t passed;  /* rows through --from/--to/--where, for --decimate */
    duty_stream_t *duty;
} reader_t;

/* Whether a parsed row passes --from, --to, --where and --decimate
 * (counted per filter in the log). */
static int keep_row(reader_t *r, const hs_log_row_t *row)
{
    const hs_log_options_t *o = r->opt;
    hs_log_t *log = r->log;
    if ((isfinite(o->from_t) && row->t_s < o->from_t) ||
        (isfinite(o->from_unix) && !(row->unix_s >= o->from_unix))) {
        log->filtered_from++;
        return 0;
    }
    if ((isfinite(o->to_t) && row->t_s > o->to_t) || (isfinite(o->to_unix) && !(row->unix_s <= o->to_unix))) {
        log->filtered_to++;
        return 0;
    }
    if (r->h.have_where && !hs_where_eval(&r->h.where, r->fields)) {
        log->filtered_where++;
        return 0;
    }
    const long every = o->decimate > 1 ? o->decimate : 1;
    if (r->passed++ % (size_t)every != 0) {
        log->filtered_decimate++;
        return 0;
    }
    return 1;
}

/* The next usable row of the duty file into next_key/next; eof at the end. */
static hs_log_status_t duty_advance(duty_stream_t *u, const hs_log_options_t *opt)
{
    u->have_next = 0;
    while (!u->eof) {
        char *rec;
        size_t len;
        long lineno;
        const int got = hs_csv_next(&u->csv, &rec, &len, &lineno);
        if (got < 0) {
            return HS_LOG_ERR_OPEN;
        }
        if (got == 0) {
            u->eof = 1;
            break;
        }
        char *s = trim(rec);
        if (*s == '\0' || *s == '#' || has_binary(rec, len)) {
            continue;
        }
        if (hs_csv_split(s, u->h.sep, u->fields, u->h.nfields) != u->h.nfields) {
            count_bad(&u->log, HS_BAD_FIELDS, lineno);
            report(&u->d, lineno, "wrong number of fields%s%s", "", "");
            continue;
        }
        const line_t l = {u->fields, &u->h, &u->log, &u->d, lineno};
        hs_log_row_t row;
        double year;
        memset(&row, 0, sizeof row);
        if (!row_time(&l, &u->seq, &row, &year) ||
            !row_vector(&l, HS_COL_UX, opt->duty_scale, opt->u_axis, opt->u_sign, HS_ABSURD_DUTY, row.duty)) {
            continue;
        }
        const double key = u->by_unix ? row.unix_s : row.t_s;
        const double prev = u->have_cur ? u->cur_key : -HUGE_VAL;
        if (!(key > prev)) {
            count_bad(&u->log, HS_BAD_TIME, lineno);
            report(&u->d, lineno, "time not after the previous duty row's%s%s", "", "");
            continue;
        }
        u->log.n++;
        u->next_key = key;
        memcpy(u->next, row.duty, sizeof u->next);
        u->have_next = 1;
        break;
    }
    return HS_LOG_OK;
}

/* The duty at a magnetometer row: the last duty row at or before it, if
 * younger than the maximum age; else unknown (NaN). */
static hs_log_status_t duty_at(reader_t *r, hs_log_row_t *row)
{
    duty_stream_t *u = r->duty;
    const double key = u->by_unix ? row->unix_s : row->t_s;
    while (u->have_next && u->next_key <= key) {
        u->cur_key = u->next_key;
        memcpy(u->cur, u->next, sizeof u->cur);
        u->have_cur = 1;
        const hs_log_status_t st = duty_advance(u, r->opt);
        if (st != HS_LOG_OK) {
            return st;
        }
    }
    const int fresh = u->have_cur && key - u->cur_key <= r->opt->duty_max_age_s;
    for (int i = 0; i < 3; ++i) {
        row->duty[i] = fresh ? u->cur[i] : (double)NAN;
    }
    r->log->duty_unknown += !fresh;
    return HS_LOG_OK;
}

/* Open the duty file and read its header; it needs ux,uy,uz and a time
 * shared with the magnetometer log. */
static hs_log_status_t duty_open(reader_t *r, duty_stream_t *u)
{
    const hs_log_options_t *opt = r->opt;
    memset(u, 0, sizeof(*u));
    u->d = (diag_t){r->d.diag, opt->duty_path, 0, opt->max_messages};
    if (hs_csv_open(&u->csv, opt->duty_path, r->d.diag) != 0) {
        return HS_LOG_ERR_OPEN;
    }
    hs_log_status_t st = HS_LOG_ERR_EMPTY;
    char *rec;
    size_t len;
    long lineno;
    int got;
    while ((got = hs_csv_next(&u->csv, &rec, &len, &lineno)) > 0) {
        char *s = trim(rec);
        if (*s == '\0' || *s == '#') {
            continue;
        }
        hs_log_options_t dopt = *opt;
        dopt.where = NULL; /* --where applies to the magnetometer log */
        st = has_binary(rec, len) ? HS_LOG_ERR_NOT_CSV : parse_header(s, &dopt, &u->h, &u->d, lineno);
        break;
    }
    if (st != HS_LOG_OK) {
        if (r->d.diag && st == HS_LOG_ERR_EMPTY) {
            fprintf(r->d.diag, "%s: empty duty log: no header line\n", opt->duty_path);
        }
        return st;
    }
    for (int c = HS_COL_UX; c <= HS_COL_UZ; ++c) {
        if (u->h.idx[c] < 0) {
            missing_column(&u->d, opt, (hs_col_t)c, " of the duty log (--duty-log)");
            header_found(&u->d, &u->h);
            return HS_LOG_ERR_COLUMN;
        }
    }
    u->log.time_source = time_source(&u->h, opt);
    u->log.time_from_utc = (u->h.idx[HS_COL_T] < 0);
    const int mag_abs = r->log->time_source != HS_TIME_NONE;
    u->by_unix = mag_abs && u->log.time_source != HS_TIME_NONE;
    if (!u->by_unix && (r->h.idx[HS_COL_T] < 0 || u->h.idx[HS_COL_T] < 0)) {
        if (r->d.diag) {
            fprintf(r->d.diag, "%s: the duty log and %s share no time: both need an absolute time (utc, unix, "
                               "gps or t with --epoch) or both a column t\n",
                    opt->duty_path, r->d.path);
        }
        header_found(&u->d, &u->h);
        return HS_LOG_ERR_COLUMN;
    }
    u->seq = (sequence_t){NAN, 0.0, 0, u->by_unix, opt->epoch_unix};
    u->fields = calloc(u->h.nfields, sizeof(*u->fields));
    if (u->fields == NULL) {
        return HS_LOG_ERR_MEMORY;
    }
    return duty_advance(u, opt);
}

static int duty_close(reader_t *r, duty_stream_t *u)
{
    r->log->duty_rows = u->log.n;
    r->log->duty_bad = u->log.bad_total;
    free(u->fields);
    return hs_csv_close(&u->csv, r->opt->duty_path, r->d.diag);
}

/* The first line that is not a comment: the header. */
static hs_log_status_t read_header(reader_t *r, char *s, long lineno)
{
    hs_log_status_t status = parse_header(s, r->opt, &r->h, &r->d, lineno);
    if (status == HS_LOG_OK) {
        status = check_columns(&r->h, r->opt, r->log, &r->d);
    }
    if (status == HS_LOG_OK) {
        r->fields = calloc(r->h.nfields, sizeof(*r->fields));
        status = (r->fields != NULL) ? HS_LOG_OK : HS_LOG_ERR_MEMORY;
    }
    r->log->sep = r->h.sep;
    /* the absolute time is required where the time, the reference, --from/--to
     * as UTC or the merge with the duty log are based on it */
    r->seq.need_abs = r->log->time_from_utc || r->log->ref_from_igrf || isfinite(r->opt->from_unix) ||
                      isfinite(r->opt->to_unix);
    r->seq.epoch = r->opt->epoch_unix;
    if (status == HS_LOG_OK && r->opt->duty_path != NULL) {
        status = duty_open(r, r->duty);
        r->seq.need_abs = r->seq.need_abs || r->duty->by_unix;
    }
    r->have_header = (status == HS_LOG_OK);
    return status;
}

/* One record of the file (len bytes, a BOM already removed). */
static hs_log_status_t read_line(reader_t *r, char *line, size_t len, long lineno)
{
    if (has_binary(line, len)) {
        if (!r->have_header) {
            if (r->d.diag) {
                fprintf(r->d.diag, "%s:%ld: not a CSV log: binary data\n", r->d.path, lineno);
            }
            return HS_LOG_ERR_NOT_CSV;
        }
        count_bad(r->log, HS_BAD_NUMBER, lineno);
        report(&r->d, lineno, "binary data%s%s", "", "");
        return HS_LOG_OK;
    }
    char *s = trim(line);
    if (*s == '\0' || *s == '#') {
        return HS_LOG_OK;
    }
    if (!r->have_header) {
        return read_header(r, s, lineno);
    }
    size_t n = hs_csv_split(s, r->h.sep, r->fields, r->h.nfields);
    if (n != r->h.nfields) {
        char got[32], want[32];
        snprintf(got, sizeof got, "%zu", n);
        snprintf(want, sizeof want, "%zu", r->h.nfields);
        count_bad(r->log, HS_BAD_FIELDS, lineno);
        report(&r->d, lineno, "%s fields where the header has %s", got, want);
        return HS_LOG_OK;
    }
    hs_log_row_t row;
    if (!parse_row(r->fields, &r->h, r->opt, r->log, &r->d, lineno, &r->seq, &row) || !keep_row(r, &row)) {
        return HS_LOG_OK;
    }
    if (r->duty != NULL) {
        const hs_log_status_t st = duty_at(r, &row);
        if (st != HS_LOG_OK) {
            return st;
        }
    }
    if (r->cb(r->ctx, &row) != 0) {
        return HS_LOG_ERR_MEMORY;
    }
    if (r->log->n == 0) {
        r->log->unix_first_s = row.unix_s;
    }
    r->log->unix_last_s = row.unix_s;
    r->log->n++;
    return HS_LOG_OK;
}

hs_log_status_t hs_log_scan(const char *path, const hs_log_options_t *opt, hs_log_t *log,
                            hs_log_row_cb cb, void *ctx, FILE *diag)
{
    duty_stream_t duty; /* about 3 kB each with its header: reentrant, no static */
    memset(log, 0, sizeof(*log));
    log->unix_first_s = NAN;
    log->unix_last_s = NAN;
    for (int i = 0; i < 3; ++i) {
        if (opt->b_axis[i] < 0 || opt->b_axis[i] > 2 || opt->u_axis[i] < 0 || opt->u_axis[i] > 2) {
            if (diag) {
                fprintf(diag, "%s: invalid axis permutation\n", path);
            }
            return HS_LOG_ERR_OPTION;
        }
    }
    hs_csv_t csv;
    if (hs_csv_open(&csv, path, diag) != 0) {
        return HS_LOG_ERR_OPEN;
    }
    log->gzip = csv.gzip;
    reader_t r;
    memset(&r, 0, sizeof r);
    r.opt = opt;
    r.log = log;
    r.d = (diag_t){diag, path, 0, opt->max_messages};
    r.seq = (sequence_t){NAN, 0.0, 0, 0, NAN};
    r.cb = cb;
    r.ctx = ctx;
    memset(&duty, 0, sizeof duty);
    r.duty = opt->duty_path != NULL ? &duty : NULL;
    char *rec = NULL;
    size_t len = 0;
    long lineno = 0;
    hs_log_status_t status = HS_LOG_OK;
    int got = 0;
    while (status == HS_LOG_OK && (got = hs_csv_next(&csv, &rec, &len, &lineno)) > 0) {
        status = read_line(&r, rec, len, lineno);
    }
    log->lines = csv.lines;
    if (status == HS_LOG_OK && got < 0) {
        if (diag) {
            fprintf(diag, "%s:%ld: read error: %s\n", path, csv.lines + 1, strerror(errno));
        }
        status = HS_LOG_ERR_OPEN;
    }
    const int close_failed = hs_csv_close(&csv, path, diag) != 0;
    if (status == HS_LOG_OK && !r.have_header && !close_failed) {
        if (diag) {
            fprintf(diag, "%s: empty log: no header line%s\n", path,
                    log->lines > 0 ? " (only comments or blank lines)" : "");
        }
        status = HS_LOG_ERR_EMPTY;
    }
    if (status == HS_LOG_ERR_MEMORY && diag) {
        fprintf(diag, "%s:%ld: out of memory (or of space for the temporary copy of the rows)\n", path, lineno);
    }
    if (r.duty != NULL && r.duty->csv.f != NULL && duty_close(&r, r.duty) != 0 && status == HS_LOG_OK) {
        status = HS_LOG_ERR_OPEN;
    }
    free(r.fields);
    if (close_failed) {
        status = HS_LOG_ERR_OPEN; /* a corrupt gzip: what was read is not the log */
    }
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
