/* SPDX-License-Identifier: Apache-2.0 */
/* hs_log: the CSV log reader of host_sim replay.
 *
 * Format (docs/replay.md and docs/replay-telemetry.md have the user's version):
 *   - RFC 4180 records (hs_csv.h): ',' ';' or tab separators (from the
 *     header), quoted fields; a file, '-' (standard input) or gzip.
 *   - '#' comment lines and blank lines anywhere; the first other line is the
 *     header; columns are found by name (case-insensitive, surrounding blanks
 *     and a unit in brackets, "bx [nT]", ignored), in any order; unknown
 *     columns are ignored (any name without control characters, non-ASCII
 *     too); a repeated name is a warning and the first is used.
 *   - time: `t` (s, strictly increasing) is the filter's time; the absolute
 *     time is `utc` (ISO 8601), else `unix`, else `gps` (leap seconds), else
 *     `t` + --epoch; without `t`, t is the absolute time since the first row.
 *   - `bx,by,bz`: raw field (nT after --scale); empty or `nan` = missing sample.
 *   - `ux,uy,uz`: torquer duty in [-1, 1] (after --duty-scale), optional, or
 *     from a duty log merged by time (opt->duty_path, hold-last-value up to
 *     opt->duty_max_age_s, else NaN).
 *   - reference: `href` (nT), or IGRF-14 at `lat,lon,alt` (geodetic deg, deg,
 *     km), else `ecef_x/y/z`, else `eci_x/y/z` (km, or m), with the absolute
 *     time; optional `href_sigma_nT`.
 *   - row filters --from/--to/--where (hs_filter.h)/--decimate, counted.
 *   - optional auxiliary inputs (issue 14): `temp` (C), `aux1`, `aux2`;
 *     an empty or `nan` cell is NaN (the filter holds the last valid value
 *     or rejects the sample), text is a bad line.
 *   - optional attitude (issue 15; read unless opt->attitude is 0):
 *     `qw,qx,qy,qz` (body from the frame of H, scalar first), its one sigma
 *     `att_sigma_x_deg,att_sigma_y_deg,att_sigma_z_deg` (per body axis) or
 *     `att_sigma_deg` (isotropic), and the reference field vector
 *     `hx,hy,hz` (nT, the frame of the attitude); all four of q with a
 *     sigma and hx,hy,hz, or none. A row with any of them empty or nan has
 *     no attitude (its sample is a magnitude one). Without hx,hy,hz, H is
 *     IGRF-14 at the row's position and time in opt->att_frame (J2000 or
 *     ECEF); a row without a usable position or time then has no attitude.
 *
 * Lines that cannot be used are reported on the diagnostic stream as
 * "FILE:LINE: problem", skipped and counted by kind; the rest of the log is
 * still read. A missing required column (the message lists the header), an
 * empty or non-text file stop the read with a negative status before any row
 * is kept. The reference from IGRF-14 is hs_ref_igrf.c, the times
 * hs_log_utc.c. */
#ifndef HS_LOG_H
#define HS_LOG_H

#include <stddef.h>
#include <stdint.h>
#include <stdio.h>

/* Logical columns; hs_log_column_name() gives their default header names. */
typedef enum {
    HS_COL_T = 0,
    HS_COL_UTC,
    HS_COL_BX,
    HS_COL_BY,
    HS_COL_BZ,
    HS_COL_UX,
    HS_COL_UY,
    HS_COL_UZ,
    HS_COL_HREF,
    HS_COL_HREF_SIGMA,
    HS_COL_LAT,
    HS_COL_LON,
    HS_COL_ALT,
    HS_COL_UNIX,   /* Unix seconds (UTC, no leap seconds) */
    HS_COL_GPS,    /* GPS seconds since 1980-01-06T00:00:00Z (leap seconds counted) */
    HS_COL_ECEF_X, /* position, Earth-fixed (km; m with a [m] unit or --pos-unit m) */
    HS_COL_ECEF_Y,
    HS_COL_ECEF_Z,
    HS_COL_ECI_X,  /* position, inertial J2000-like frame (ECEF rotated by GMST, docs/replay.md) */
    HS_COL_ECI_Y,
    HS_COL_ECI_Z,
    HS_COL_TEMP,   /* sensor temperature (C after --temp-scale, --temp-offset), optional (issue 14) */
    HS_COL_AUX1,   /* auxiliary channels (e.g. A, after --aux-scale), optional */
    HS_COL_AUX2,
    HS_COL_QW,     /* attitude quaternion, body from the frame of hx,hy,hz (issue 15), optional */
    HS_COL_QX,
    HS_COL_QY,
    HS_COL_QZ,
    HS_COL_ATT_SIGMA,   /* one-sigma attitude error, isotropic (deg) */
    HS_COL_ATT_SIGMA_X, /* the same per body axis (deg); preferred when all three exist */
    HS_COL_ATT_SIGMA_Y,
    HS_COL_ATT_SIGMA_Z,
    HS_COL_HX,     /* reference field vector in the attitude's frame (nT) */
    HS_COL_HY,
    HS_COL_HZ,
    HS_COL_COUNT
} hs_col_t;

/* Where the reference magnitude comes from. */
typedef enum {
    HS_REF_AUTO = 0, /* href if the column exists, else IGRF from lat/lon/alt/utc */
    HS_REF_HREF,     /* the href column */
    HS_REF_IGRF      /* IGRF-14 at lat/lon/alt/utc */
} hs_ref_mode_t;

/* Where the absolute (UTC) time of a row comes from, in this order of
 * preference when several columns exist. */
typedef enum {
    HS_TIME_NONE = 0, /* no absolute time: t only */
    HS_TIME_UTC,      /* the utc column (ISO 8601) */
    HS_TIME_UNIX,     /* the unix column */
    HS_TIME_GPS,      /* the gps column */
    HS_TIME_EPOCH     /* t + --epoch */
} hs_time_src_t;

/* Where the position for IGRF-14 comes from, in this order of preference. */
typedef enum { HS_POS_NONE = 0, HS_POS_GEODETIC, HS_POS_ECEF, HS_POS_ECI } hs_pos_src_t;

/* Frame of the reference field vector that the reader computes from the
 * position (a log with an attitude but no hx,hy,hz; --attitude-frame): the
 * frame the attitude is body from. */
typedef enum {
    HS_ATT_FRAME_J2000 = 0, /* J2000 (magcal_igrf_eci: IAU 1976 precession + GMST), a star tracker's */
    HS_ATT_FRAME_ECEF       /* Earth-fixed */
} hs_att_frame_opt_t;

/* Default of --duty-max-age (s): a held torquer duty older than this is unknown. */
#define HS_DEFAULT_DUTY_MAX_AGE_S 60.0

/* Kinds of skipped lines. */
typedef enum {
    HS_BAD_FIELDS = 0, /* wrong number of fields */
    HS_BAD_NUMBER,     /* text in a numeric field */
    HS_BAD_NAN,        /* empty or NaN where a value is required (t, href, position) */
    HS_BAD_ABSURD,     /* a value no instrument or orbit can produce */
    HS_BAD_TIME,       /* time not after the previous line's */
    HS_BAD_UTC,        /* unreadable utc */
    HS_BAD_REF,        /* reference field could not be computed */
    HS_BAD_COUNT
} hs_bad_t;

/* Status of hs_log_read. */
typedef enum {
    HS_LOG_OK = 0,
    HS_LOG_ERR_OPEN = -1,    /* the file cannot be opened or read (or is a directory) */
    HS_LOG_ERR_EMPTY = -2,   /* no header line */
    HS_LOG_ERR_NOT_CSV = -3, /* binary content or a header that is not comma-separated names */
    HS_LOG_ERR_COLUMN = -4,  /* a required column is missing (or mapped to a missing name) */
    HS_LOG_ERR_MEMORY = -6,  /* out of memory, or the row callback refused a row */
    HS_LOG_ERR_OPTION = -7   /* inconsistent reader options */
} hs_log_status_t;

/* Reader options. hs_log_options_default() gives the identity. */
typedef struct {
    const char *names[HS_COL_COUNT]; /* header name of each logical column */
    double b_scale;                  /* nT per count of bx,by,bz (default 1) */
    double duty_scale;               /* duty per count of ux,uy,uz (default 1) */
    int b_axis[3];                   /* sensor axis i = b_sign[i] * file axis b_axis[i] */
    int b_sign[3];
    int u_axis[3];                   /* the same for the coils */
    int u_sign[3];
    hs_ref_mode_t ref;
    int max_messages;                /* diagnostics printed per read before going quiet (default 20) */
    /* telemetry as it comes (issue 19): */
    char sep;                        /* field separator; 0: from the header (',' ';' or tab) */
    double epoch_unix;               /* --epoch: Unix time of t = 0, NAN if none */
    double pos_unit_km;              /* km per unit of ecef_/eci_ columns; 0: the header's [m]/[km], else km */
    const char *duty_path;           /* --duty-log: torquer telemetry in its own file (merged), or NULL */
    double duty_max_age_s;           /* --duty-max-age: a held duty older than this is unknown */
    double from_t, to_t;             /* --from/--to in seconds of t (NAN: none) */
    double from_unix, to_unix;       /* --from/--to as UTC (NAN: none) */
    const char *where;               /* --where EXPR, or NULL */
    long decimate;                   /* --decimate N: keep one row in N (1: all) */
    /* auxiliary inputs (issue 14): value = count * scale (+ offset) */
    double temp_scale;               /* --temp-scale: C per count of temp (default 1) */
    double temp_offset;              /* --temp-offset: C added after the scale (default 0) */
    double aux_scale[2];             /* --aux-scale: unit per count of aux1, aux2 (default 1) */
    int attitude;                    /* --attitude: 1 read the attitude columns when present (default), 0 ignore them */
    int att_frame;                   /* --attitude-frame: hs_att_frame_opt_t of H computed from the position */
} hs_log_options_t;

/* One usable line of the log, after mapping, scaling and axis permutation. */
typedef struct {
    long line;           /* line number in the file (1-based) */
    double t_s;          /* time as in the file (t), or seconds since the first utc */
    int64_t t_us;        /* t_s in integer microseconds */
    double b_nT[3];      /* NaN components: missing sample */
    double duty[3];      /* 0 when the log has no duty columns */
    double href_nT;
    double href_sigma_nT; /* 0: none given */
    double unix_s;        /* absolute time (Unix seconds), NAN if the log has none */
    double temp_C;        /* sensor temperature, NAN: none (no column, or an empty/nan cell) */
    double aux[2];        /* auxiliary channels, NAN: none */
    /* attitude (issue 15): q_att[0] NAN = none for this row (no columns, --attitude off, or a cell empty) */
    double q_att[4];         /* body from the frame of h_vec_nT, w x y z, as logged */
    double att_sigma_rad[3]; /* one sigma per body axis (rad) */
    double h_vec_nT[3];      /* reference field vector in that frame (nT) */
} hs_log_row_t;

typedef struct {
    hs_log_row_t *rows;   /* hs_log_read: the rows; hs_log_scan: NULL */
    size_t n;             /* usable rows read */
    size_t cap;
    int have_duty;        /* ux,uy,uz present */
    int have_href_sigma;  /* a reference-sigma column present */
    int have_temp;        /* a temp column present (issue 14) */
    int have_aux[2];      /* aux1, aux2 columns present */
    size_t temp_missing;  /* kept rows whose temp cell is empty or nan (with a temp column) */
    size_t aux_missing[2];
    /* attitude (issue 15) */
    int have_att;         /* the attitude columns are read (present, and not --attitude off) */
    int att_columns;      /* qw..qz present in the header (whether read or not) */
    int att_per_axis;     /* the sigma comes from att_sigma_x/y/z_deg */
    size_t att_rows;      /* kept rows with an attitude */
    int att_h_from_igrf;  /* no hx,hy,hz: H is IGRF-14 at the row's position and time, in att_h_frame */
    int att_h_frame;      /* hs_att_frame_opt_t of that H */
    size_t att_no_ref;    /* rows whose attitude was dropped: no usable position or time for H */
    int ref_from_igrf;    /* href computed from the position */
    int time_from_utc;    /* t derived from utc */
    long lines;           /* lines in the file */
    size_t missing;       /* rows kept with a missing field sample */
    size_t bad[HS_BAD_COUNT];
    size_t bad_total;
    long first_bad_line[HS_BAD_COUNT];
    /* telemetry as it comes (issue 19): */
    char sep;                  /* the separator used */
    int gzip;                  /* the log was gzip-compressed */
    int time_source;           /* hs_time_src_t of the absolute time */
    int pos_source;            /* hs_pos_src_t of the IGRF position */
    double pos_unit_km;        /* km per unit of the ecef_/eci_ columns */
    double unix_first_s, unix_last_s; /* absolute time of the first and last kept row, NAN if none */
    size_t filtered_from, filtered_to, filtered_where, filtered_decimate; /* rows left out, per filter */
    size_t duty_rows;          /* --duty-log: rows of the duty file read */
    size_t duty_unknown;       /* --duty-log: kept rows with no duty (none yet, or older than the max age) */
    size_t duty_bad;           /* --duty-log: bad lines of the duty file */
} hs_log_t;

void hs_log_options_default(hs_log_options_t *opt);
/* Default header name of a logical column ("bx"). */
const char *hs_log_column_name(hs_col_t col);
/* Logical column of a default name, or -1. */
int hs_log_column_by_name(const char *name);
/* Short description of a bad-line kind ("wrong number of fields"). */
const char *hs_log_bad_str(hs_bad_t kind);
/* Key of a bad-line kind for JSON ("fields"). */
const char *hs_log_bad_key(hs_bad_t kind);

/* Parse "-y,x,z" into axis indices and signs. Returns 0 or -1. */
int hs_log_parse_axes(const char *text, int axis[3], int sign[3]);

/* Read a log into memory. diag receives the diagnostics (may be NULL). log
 * is filled (and must be released with hs_log_free) whatever the status. */
hs_log_status_t hs_log_read(const char *path, const hs_log_options_t *opt, hs_log_t *log,
                            FILE *diag);
void hs_log_free(hs_log_t *log);

/* Called with each usable row, in file order; non-zero stops the read
 * (HS_LOG_ERR_MEMORY). */
typedef int (*hs_log_row_cb)(void *ctx, const hs_log_row_t *row);
/* Read a log without keeping it: the rows go to cb, log gets everything
 * but the rows (rows NULL, n the count). Same diagnostics and statuses as
 * hs_log_read. */
hs_log_status_t hs_log_scan(const char *path, const hs_log_options_t *opt, hs_log_t *log,
                            hs_log_row_cb cb, void *ctx, FILE *diag);

/* |H| (nT) from IGRF-14 at a geodetic position and a decimal year. 0, or
 * the (negative) magcal status of IGRF-14's refusal (MAGCAL_IGRF_ERR_*). */
int hs_ref_igrf(double year, double lat_deg, double lon_deg, double alt_km, double *href_nT);
/* The same at an ECEF position (km), by magcal_igrf_ecef. */
int hs_ref_igrf_ecef(double year, const double pos_km[3], double *href_nT);
/* The same at an inertial position (km) at Unix time unix_s: ECEF =
 * Rz(-GMST) ECI, GMST of IAU 1982 with UT1 = UTC (the generator's). */
int hs_ref_igrf_eci(double year, double unix_s, const double pos_km[3], double *href_nT);

/* The IGRF-14 field vector at a position of the log (pos_source: geodetic
 * lat, lon (deg), alt (km); ECEF or ECI (hs_ref_igrf_eci's frame) km) at
 * Unix time unix_s (decimal year year), in frame (hs_att_frame_opt_t; J2000
 * by magcal_igrf_eci_to_ecef), and its magnitude *f_nT: the same number as
 * hs_ref_igrf, hs_ref_igrf_ecef or hs_ref_igrf_eci give. 0, or the
 * (negative) magcal status of the refusal. */
int hs_ref_igrf_vector(double year, double unix_s, int pos_source, const double pos[3], int frame, double h_nT[3],
                       double *f_nT);

/* Unix seconds of GPS seconds (since 1980-01-06T00:00:00Z, leap seconds
 * counted: GPS - UTC is 18 s since 2017). 0, or -1 if not finite. */
int hs_gps_to_unix(double gps_s, double *unix_s);
/* GPS seconds of Unix seconds. */
double hs_unix_to_gps(double unix_s);
/* Format Unix seconds as ISO 8601 UTC with milliseconds into buf. */
void hs_format_utc(double unix_s, char *buf, size_t size);

/* Parse an ISO 8601 UTC time ("2017-06-23T07:02:55.000Z", also with a space
 * instead of T, without a zone, with an offset; see hs_time.h) into seconds
 * since 1970-01-01 and the decimal year. 0 or -1. */
int hs_log_parse_utc(const char *text, double *unix_s, double *decimal_year);

#endif
