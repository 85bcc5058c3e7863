/* SPDX-License-Identifier: Apache-2.0 */
/* host_sim igrf: evaluate IGRF-14 (magcal_igrf_f64) at one point given on
 * the command line, or at every row of a CSV file. Exit status: 0 success,
 * 1 a data or evaluation error (CSV line, position or time out of range),
 * 2 bad command-line arguments. */
#include <ctype.h>
#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "commands.h"
#include "hs_time.h"
#include "magcal/magcal_igrf.h"

#define HS_EXIT_OK 0
#define HS_EXIT_DATA 1
#define HS_EXIT_USAGE 2
#define HS_LINE_MAX 65536
#define HS_MAX_FIELDS 256
#define HS_PI 3.14159265358979323846
#define HS_RAD_TO_DEG (180.0 / HS_PI)

static const char *const hs_prog = "host_sim igrf";

typedef struct {
    int have_year;
    double year;
    const char *utc; /* as given, for messages */
    int have_lat, have_lon, have_alt, have_radius, have_colat;
    double lat, lon, alt, radius, colat;
    int degree;
    const char *csv;
    const char *out;
} hs_igrf_opts_t;

static void hs_igrf_usage(FILE *f)
{
    fprintf(f,
            "usage: host_sim igrf TIME POSITION [--degree N] [--out FILE]\n"
            "       host_sim igrf --csv FILE [TIME] [--degree N] [--out FILE]\n"
            "\n"
            "Evaluate the IGRF-14 main field (double precision).\n"
            "\n"
            "TIME (one of):\n"
            "  --year Y         decimal year, e.g. 2025.5 (valid %.1f to %.1f)\n"
            "  --utc T          UTC time, ISO 8601: 2025-06-01T12:00:00Z, 2025-06-01 12:00,\n"
            "                   2025-06-01 (midnight), optional fraction and +HH:MM offset\n"
            "POSITION (one of):\n"
            "  --lat D --lon D --alt KM\n"
            "                   geodetic: WGS84 latitude (deg, -90..90), east longitude (deg),\n"
            "                   height above the WGS84 ellipsoid (km, >= %.0f)\n"
            "  --radius KM --colat D --lon D\n"
            "                   geocentric: radius from the Earth's centre (km, %.0f..%.0f),\n"
            "                   colatitude (deg, 0..180), east longitude (deg)\n"
            "OTHER:\n"
            "  --degree N       truncation degree 1..%d (default %d = full model)\n"
            "  --csv FILE       evaluate every row of FILE: a header line names the columns;\n"
            "                   needs 'lat', 'lon', 'alt' (geodetic, deg, deg, km; aliases\n"
            "                   lat_deg, lon_deg, alt_km, height_km) and 'utc' (ISO 8601) or\n"
            "                   'year' (decimal year); without a time column, --year/--utc\n"
            "                   gives the time of every row. Lines starting with '#' and\n"
            "                   blank lines are skipped; fields are not quoted.\n"
            "                   Output: the header and each row as read, followed by\n"
            "                   X,Y,Z,F (geodetic north, east, down, total; nT).\n"
            "  --out FILE       write the output to FILE instead of standard output\n"
            "  --help           this text\n"
            "\n"
            "Single-point output: X (north), Y (east), Z (down), F, H (nT), declination D and\n"
            "inclination I (deg), and the ECEF vector (nT). NED is geodetic for --lat/--alt,\n"
            "geocentric for --radius/--colat.\n"
            "Exit status: 0 success, 1 data or evaluation error, 2 bad arguments.\n",
            MAGCAL_IGRF_YEAR_MIN, MAGCAL_IGRF_YEAR_MAX, MAGCAL_IGRF_MIN_HEIGHT_KM, MAGCAL_IGRF_MIN_RADIUS_KM,
            MAGCAL_IGRF_MAX_RADIUS_KM, MAGCAL_IGRF_MAX_DEGREE, MAGCAL_IGRF_MAX_DEGREE);
}

/* Explanation of a status for messages. */
static const char *hs_igrf_explain(magcal_igrf_status_t st)
{
    switch (st) {
    case MAGCAL_IGRF_ERR_NONFINITE:
        return "an input is not finite";
    case MAGCAL_IGRF_ERR_TIME:
        return "time outside the IGRF-14 range";
    case MAGCAL_IGRF_ERR_LATITUDE:
        return "latitude outside [-90, 90] deg or colatitude outside [0, 180] deg";
    case MAGCAL_IGRF_ERR_RADIUS:
        return "position below the Earth's surface (radius < 6300 km, height < -100 km) or beyond 100000 km";
    case MAGCAL_IGRF_ERR_DEGREE:
        return "degree out of range";
    default:
        return "evaluation failed";
    }
}

/* A whole string as a finite double (surrounding blanks allowed). */
static int hs_parse_double(const char *s, double *v)
{
    char *end;
    double x;
    while (isspace((unsigned char)*s)) {
        ++s;
    }
    if (*s == '\0') {
        return -1;
    }
    errno = 0;
    x = strtod(s, &end);
    if (end == s || errno == ERANGE) {
        return -1;
    }
    while (isspace((unsigned char)*end)) {
        ++end;
    }
    if (*end != '\0' || !isfinite(x)) {
        return -1;
    }
    *v = x;
    return 0;
}

static int hs_parse_int(const char *s, int *v)
{
    char *end;
    long x;
    errno = 0;
    x = strtol(s, &end, 10);
    if (end == s || *end != '\0' || errno == ERANGE || x < -1000000L || x > 1000000L) {
        return -1;
    }
    *v = (int)x;
    return 0;
}

/* --name VALUE or --name=VALUE. Returns 1 and sets *value when argv[*i]
 * is option name, 0 when it is not, -1 when the value is missing. */
static int hs_opt(int argc, char **argv, int *i, const char *name, const char **value)
{
    const char *a = argv[*i];
    const size_t n = strlen(name);
    if (strncmp(a, name, n) != 0) {
        return 0;
    }
    if (a[n] == '=') {
        *value = a + n + 1;
        return 1;
    }
    if (a[n] != '\0') {
        return 0;
    }
    if (*i + 1 >= argc) {
        fprintf(stderr, "%s: %s needs a value (see --help)\n", hs_prog, name);
        return -1;
    }
    ++*i;
    *value = argv[*i];
    return 1;
}

typedef struct {
    const char *name;
    int *have;
    double *value;
} hs_num_opt_t;

/* Parse argv into o. Returns -1 on error (message printed), 1 for --help, 0 otherwise. */
static int hs_igrf_parse_args(int argc, char **argv, hs_igrf_opts_t *o)
{
    const hs_num_opt_t nums[] = {
        {"--lat", &o->have_lat, &o->lat},          {"--lon", &o->have_lon, &o->lon},
        {"--alt", &o->have_alt, &o->alt},          {"--radius", &o->have_radius, &o->radius},
        {"--colat", &o->have_colat, &o->colat},
    };
    int i;
    memset(o, 0, sizeof *o);
    o->degree = MAGCAL_IGRF_MAX_DEGREE;
    for (i = 1; i < argc; ++i) {
        const char *v = NULL;
        int r;
        size_t k;
        int matched = 0;
        if (strcmp(argv[i], "--help") == 0 || strcmp(argv[i], "-h") == 0) {
            return 1;
        }
        for (k = 0; k < sizeof nums / sizeof nums[0] && !matched; ++k) {
            r = hs_opt(argc, argv, &i, nums[k].name, &v);
            if (r < 0) {
                return -1;
            }
            if (r > 0) {
                matched = 1;
                if (*nums[k].have) {
                    fprintf(stderr, "%s: %s given twice\n", hs_prog, nums[k].name);
                    return -1;
                }
                if (hs_parse_double(v, nums[k].value) != 0) {
                    fprintf(stderr, "%s: %s: '%s' is not a number\n", hs_prog, nums[k].name, v);
                    return -1;
                }
                *nums[k].have = 1;
            }
        }
        if (matched) {
            continue;
        }
        if ((r = hs_opt(argc, argv, &i, "--year", &v)) != 0) {
            if (r < 0) {
                return -1;
            }
            if (o->have_year) {
                fprintf(stderr, "%s: give one time: --year or --utc, once\n", hs_prog);
                return -1;
            }
            if (hs_parse_double(v, &o->year) != 0) {
                fprintf(stderr, "%s: --year: '%s' is not a number\n", hs_prog, v);
                return -1;
            }
            o->have_year = 1;
        } else if ((r = hs_opt(argc, argv, &i, "--utc", &v)) != 0) {
            double unix_s;
            if (r < 0) {
                return -1;
            }
            if (o->have_year) {
                fprintf(stderr, "%s: give one time: --year or --utc, once\n", hs_prog);
                return -1;
            }
            if (hs_parse_utc(v, &unix_s) != 0 || hs_unix_to_decimal_year(unix_s, &o->year) != 0) {
                fprintf(stderr, "%s: --utc: '%s' is not a UTC time like 2025-06-01T12:00:00Z\n", hs_prog, v);
                return -1;
            }
            o->utc = v;
            o->have_year = 1;
        } else if ((r = hs_opt(argc, argv, &i, "--degree", &v)) != 0) {
            if (r < 0) {
                return -1;
            }
            if (hs_parse_int(v, &o->degree) != 0 || o->degree < 1 || o->degree > MAGCAL_IGRF_MAX_DEGREE) {
                fprintf(stderr, "%s: --degree: '%s' is not an integer 1..%d\n", hs_prog, v, MAGCAL_IGRF_MAX_DEGREE);
                return -1;
            }
        } else if ((r = hs_opt(argc, argv, &i, "--csv", &v)) != 0) {
            if (r < 0) {
                return -1;
            }
            o->csv = v;
        } else if ((r = hs_opt(argc, argv, &i, "--out", &v)) != 0) {
            if (r < 0) {
                return -1;
            }
            o->out = v;
        } else {
            fprintf(stderr, "%s: unknown argument '%s' (see --help)\n", hs_prog, argv[i]);
            return -1;
        }
    }
    return 0;
}

/* ------------------------------------------------------------------------- */
/* Single point                                                               */
/* ------------------------------------------------------------------------- */

static int hs_igrf_point(const hs_igrf_opts_t *o)
{
    const int geodetic = o->have_lat || o->have_alt;
    const int geocentric = o->have_radius || o->have_colat;
    magcal_igrf_field_t b;
    magcal_igrf_status_t st;
    FILE *out = stdout;
    double h;

    if (!o->have_year) {
        fprintf(stderr, "%s: give the time with --year or --utc (see --help)\n", hs_prog);
        return HS_EXIT_USAGE;
    }
    if (geodetic && geocentric) {
        fprintf(stderr, "%s: give a geodetic (--lat --lon --alt) or a geocentric (--radius --colat --lon) "
                        "position, not both\n", hs_prog);
        return HS_EXIT_USAGE;
    }
    if (geodetic ? !(o->have_lat && o->have_lon && o->have_alt)
                 : !(o->have_radius && o->have_colat && o->have_lon)) {
        fprintf(stderr, "%s: incomplete position: give --lat --lon --alt or --radius --colat --lon\n", hs_prog);
        return HS_EXIT_USAGE;
    }
    if (geodetic) {
        st = magcal_igrf_geodetic(o->year, o->lat, o->lon, o->alt, o->degree, &b);
    } else {
        st = magcal_igrf_geocentric(o->year, o->radius, o->colat, o->lon, o->degree, &b);
    }
    if (st != MAGCAL_IGRF_OK) {
        fprintf(stderr, "%s: %s: %s\n", hs_prog, magcal_igrf_status_str(st), hs_igrf_explain(st));
        return HS_EXIT_DATA;
    }
    if (o->out != NULL) {
        out = fopen(o->out, "w");
        if (out == NULL) {
            fprintf(stderr, "%s: cannot write %s: %s\n", hs_prog, o->out, strerror(errno));
            return HS_EXIT_DATA;
        }
    }
    if (o->utc != NULL) {
        fprintf(out, "IGRF-14, degree %d, at %s (decimal year %.6f)\n", o->degree, o->utc, o->year);
    } else {
        fprintf(out, "IGRF-14, degree %d, at decimal year %.6f\n", o->degree, o->year);
    }
    if (geodetic) {
        fprintf(out, "position: geodetic (WGS84) lat %.6f deg, lon %.6f deg, height %.3f km\n", o->lat, o->lon,
                o->alt);
        fprintf(out, "frame: geodetic north-east-down\n");
    } else {
        fprintf(out, "position: geocentric radius %.3f km, colatitude %.6f deg, lon %.6f deg\n", o->radius,
                o->colat, o->lon);
        fprintf(out, "frame: geocentric north-east-down\n");
    }
    h = hypot(b.ned_nT[0], b.ned_nT[1]);
    fprintf(out, "X (north)       %12.3f nT\n", b.ned_nT[0]);
    fprintf(out, "Y (east)        %12.3f nT\n", b.ned_nT[1]);
    fprintf(out, "Z (down)        %12.3f nT\n", b.ned_nT[2]);
    fprintf(out, "F (total)       %12.3f nT\n", b.f_nT);
    fprintf(out, "H (horizontal)  %12.3f nT\n", h);
    fprintf(out, "D (declination) %12.4f deg\n", atan2(b.ned_nT[1], b.ned_nT[0]) * HS_RAD_TO_DEG);
    fprintf(out, "I (inclination) %12.4f deg\n", atan2(b.ned_nT[2], h) * HS_RAD_TO_DEG);
    fprintf(out, "ECEF x          %12.3f nT\n", b.ecef_nT[0]);
    fprintf(out, "ECEF y          %12.3f nT\n", b.ecef_nT[1]);
    fprintf(out, "ECEF z          %12.3f nT\n", b.ecef_nT[2]);
    if (out != stdout && fclose(out) != 0) {
        fprintf(stderr, "%s: error writing %s\n", hs_prog, o->out);
        return HS_EXIT_DATA;
    }
    return HS_EXIT_OK;
}

/* ------------------------------------------------------------------------- */
/* CSV                                                                        */
/* ------------------------------------------------------------------------- */

/* Remove a trailing newline (LF or CRLF). Returns 0 if the line was complete. */
static int hs_chomp(char *line, FILE *f)
{
    size_t n = strlen(line);
    if (n > 0 && line[n - 1] == '\n') {
        line[--n] = '\0';
        if (n > 0 && line[n - 1] == '\r') {
            line[--n] = '\0';
        }
        return 0;
    }
    return feof(f) ? 0 : -1; /* last line without newline is fine; otherwise too long */
}

static int hs_is_blank(const char *s)
{
    while (isspace((unsigned char)*s)) {
        ++s;
    }
    return *s == '\0';
}

/* Split a copy of the line at commas, trimming blanks around each field. */
static int hs_split(char *buf, char **fields, int max_fields)
{
    int n = 0;
    char *p = buf;
    for (;;) {
        char *start = p;
        char *end;
        char *comma = strchr(p, ',');
        if (n >= max_fields) {
            return -1;
        }
        if (comma != NULL) {
            *comma = '\0';
        }
        while (isspace((unsigned char)*start)) {
            ++start;
        }
        end = start + strlen(start);
        while (end > start && isspace((unsigned char)end[-1])) {
            *--end = '\0';
        }
        fields[n++] = start;
        if (comma == NULL) {
            return n;
        }
        p = comma + 1;
    }
}

static int hs_name_is(const char *field, const char *const *names)
{
    for (; *names != NULL; ++names) {
        const char *a = field;
        const char *b = *names;
        while (*a != '\0' && *b != '\0' && tolower((unsigned char)*a) == *b) {
            ++a;
            ++b;
        }
        if (*a == '\0' && *b == '\0') {
            return 1;
        }
    }
    return 0;
}

enum { HS_COL_UTC, HS_COL_YEAR, HS_COL_LAT, HS_COL_LON, HS_COL_ALT, HS_NUM_COLS };

/* A --csv run in progress: where each column is, the line being read. */
typedef struct {
    const hs_igrf_opts_t *o;
    FILE *out;
    int col[HS_NUM_COLS];
    int nfields;
    long lineno;
} hs_csv_t;

static const char *const hs_col_label[HS_NUM_COLS] = {"utc", "year", "lat", "lon", "alt"};

/* The header line: find the columns, echo it with X,Y,Z,F. */
static int hs_csv_header(hs_csv_t *c, char **fields, int n, const char *line)
{
    static const char *const utc_names[] = {"utc", NULL};
    static const char *const year_names[] = {"year", NULL};
    static const char *const lat_names[] = {"lat", "lat_deg", NULL};
    static const char *const lon_names[] = {"lon", "lon_deg", NULL};
    static const char *const alt_names[] = {"alt", "alt_km", "height_km", NULL};
    static const char *const *const col_names[HS_NUM_COLS] = {utc_names, year_names, lat_names, lon_names,
                                                                alt_names};
    const char *csv = c->o->csv;
    int status = HS_EXIT_OK;
    int i, k;
    for (i = 0; i < n; ++i) {
        for (k = 0; k < HS_NUM_COLS; ++k) {
            if (hs_name_is(fields[i], col_names[k])) {
                if (c->col[k] >= 0) {
                    fprintf(stderr, "%s: %s:%ld: two '%s' columns\n", hs_prog, csv, c->lineno, hs_col_label[k]);
                    status = HS_EXIT_DATA;
                }
                c->col[k] = i;
            }
        }
    }
    if (status != HS_EXIT_OK) {
        return status;
    }
    for (k = HS_COL_LAT; k <= HS_COL_ALT; ++k) {
        if (c->col[k] < 0) {
            fprintf(stderr, "%s: %s:%ld: header has no '%s' column (need lat, lon, alt and utc or year)\n", hs_prog,
                    csv, c->lineno, hs_col_label[k]);
            status = HS_EXIT_DATA;
        }
    }
    if (c->col[HS_COL_UTC] >= 0 && c->col[HS_COL_YEAR] >= 0) {
        fprintf(stderr, "%s: %s:%ld: header has both 'utc' and 'year'; keep one\n", hs_prog, csv, c->lineno);
        status = HS_EXIT_DATA;
    }
    if (c->col[HS_COL_UTC] < 0 && c->col[HS_COL_YEAR] < 0 && !c->o->have_year) {
        fprintf(stderr, "%s: %s:%ld: header has no 'utc' or 'year' column and no --year/--utc was given\n", hs_prog,
                csv, c->lineno);
        status = HS_EXIT_DATA;
    }
    if (status == HS_EXIT_OK) {
        c->nfields = n;
        fprintf(c->out, "%s,X,Y,Z,F\n", line);
    }
    return status;
}

/* A data line: its time and position, and the field there. */
static int hs_csv_row(hs_csv_t *c, char **fields, const char *line)
{
    const char *csv = c->o->csv;
    double year = c->o->year;
    double v[HS_NUM_COLS];
    magcal_igrf_field_t b;
    magcal_igrf_status_t st;
    int k;
    if (c->col[HS_COL_UTC] >= 0) {
        double unix_s;
        const char *s = fields[c->col[HS_COL_UTC]];
        if (hs_parse_utc(s, &unix_s) != 0 || hs_unix_to_decimal_year(unix_s, &year) != 0) {
            fprintf(stderr, "%s: %s:%ld: column 'utc': '%s' is not a UTC time like 2025-06-01T12:00:00Z\n", hs_prog,
                    csv, c->lineno, s);
            return HS_EXIT_DATA;
        }
    }
    for (k = HS_COL_YEAR; k < HS_NUM_COLS; ++k) {
        if (c->col[k] >= 0 && hs_parse_double(fields[c->col[k]], &v[k]) != 0) {
            fprintf(stderr, "%s: %s:%ld: column '%s': '%s' is not a number\n", hs_prog, csv, c->lineno,
                    hs_col_label[k], fields[c->col[k]]);
            return HS_EXIT_DATA;
        }
    }
    if (c->col[HS_COL_YEAR] >= 0) {
        year = v[HS_COL_YEAR];
    }
    st = magcal_igrf_geodetic(year, v[HS_COL_LAT], v[HS_COL_LON], v[HS_COL_ALT], c->o->degree, &b);
    if (st != MAGCAL_IGRF_OK) {
        fprintf(stderr, "%s: %s:%ld: %s: %s (year %.6f, lat %g, lon %g, alt %g km)\n", hs_prog, csv, c->lineno,
                magcal_igrf_status_str(st), hs_igrf_explain(st), year, v[HS_COL_LAT], v[HS_COL_LON], v[HS_COL_ALT]);
        return HS_EXIT_DATA;
    }
    fprintf(c->out, "%s,%.3f,%.3f,%.3f,%.3f\n", line, b.ned_nT[0], b.ned_nT[1], b.ned_nT[2], b.f_nT);
    return HS_EXIT_OK;
}

/* One line of the file: comments and blanks skipped, the header, a row. */
static int hs_csv_line(hs_csv_t *c, char *line, FILE *in)
{
    static char work[HS_LINE_MAX];
    char *fields[HS_MAX_FIELDS];
    const char *csv = c->o->csv;
    int n;
    if (hs_chomp(line, in) != 0) {
        fprintf(stderr, "%s: %s:%ld: line longer than %d characters\n", hs_prog, csv, c->lineno, HS_LINE_MAX - 2);
        return HS_EXIT_DATA;
    }
    if (line[0] == '#' || hs_is_blank(line)) {
        return HS_EXIT_OK;
    }
    if (strchr(line, '"') != NULL) {
        fprintf(stderr, "%s: %s:%ld: quoted fields are not supported\n", hs_prog, csv, c->lineno);
        return HS_EXIT_DATA;
    }
    memcpy(work, line, strlen(line) + 1);
    n = hs_split(work, fields, HS_MAX_FIELDS);
    if (n < 0) {
        fprintf(stderr, "%s: %s:%ld: more than %d fields\n", hs_prog, csv, c->lineno, HS_MAX_FIELDS);
        return HS_EXIT_DATA;
    }
    if (c->nfields == 0) {
        return hs_csv_header(c, fields, n, line);
    }
    if (n != c->nfields) {
        fprintf(stderr, "%s: %s:%ld: %d fields, the header has %d\n", hs_prog, csv, c->lineno, n, c->nfields);
        return HS_EXIT_DATA;
    }
    return hs_csv_row(c, fields, line);
}

static int hs_igrf_csv(const hs_igrf_opts_t *o)
{
    static char line[HS_LINE_MAX];
    hs_csv_t c;
    int status = HS_EXIT_OK;
    FILE *in;
    int k;

    if (o->have_lat || o->have_lon || o->have_alt || o->have_radius || o->have_colat) {
        fprintf(stderr, "%s: --csv takes the positions from the file; drop --lat/--lon/--alt/--radius/--colat\n",
                hs_prog);
        return HS_EXIT_USAGE;
    }
    in = fopen(o->csv, "r");
    if (in == NULL) {
        fprintf(stderr, "%s: cannot open %s: %s\n", hs_prog, o->csv, strerror(errno));
        return HS_EXIT_DATA;
    }
    memset(&c, 0, sizeof c);
    c.o = o;
    c.out = stdout;
    if (o->out != NULL) {
        c.out = fopen(o->out, "w");
        if (c.out == NULL) {
            fprintf(stderr, "%s: cannot write %s: %s\n", hs_prog, o->out, strerror(errno));
            fclose(in);
            return HS_EXIT_DATA;
        }
    }
    for (k = 0; k < HS_NUM_COLS; ++k) {
        c.col[k] = -1;
    }
    while (status == HS_EXIT_OK && fgets(line, sizeof line, in) != NULL) {
        ++c.lineno;
        status = hs_csv_line(&c, line, in);
    }
    if (status == HS_EXIT_OK && ferror(in)) {
        fprintf(stderr, "%s: error reading %s\n", hs_prog, o->csv);
        status = HS_EXIT_DATA;
    }
    if (status == HS_EXIT_OK && c.nfields == 0) {
        fprintf(stderr, "%s: %s: no header line\n", hs_prog, o->csv);
        status = HS_EXIT_DATA;
    }
    fclose(in);
    if (c.out != stdout) {
        if (fclose(c.out) != 0 && status == HS_EXIT_OK) {
            fprintf(stderr, "%s: error writing %s\n", hs_prog, o->out);
            status = HS_EXIT_DATA;
        }
        if (status != HS_EXIT_OK) {
            remove(o->out); /* no partial result file */
        }
    } else if (fflush(c.out) != 0 && status == HS_EXIT_OK) {
        status = HS_EXIT_DATA;
    }
    return status;
}

int hs_cmd_igrf(int argc, char **argv)
{
    hs_igrf_opts_t o;
    const int r = hs_igrf_parse_args(argc, argv, &o);
    if (r > 0) {
        hs_igrf_usage(stdout);
        return HS_EXIT_OK;
    }
    if (r < 0) {
        return HS_EXIT_USAGE;
    }
    if (argc < 2) {
        hs_igrf_usage(stderr);
        return HS_EXIT_USAGE;
    }
    return o.csv != NULL ? hs_igrf_csv(&o) : hs_igrf_point(&o);
}
