/* SPDX-License-Identifier: Apache-2.0 */
/* Helpers shared by the scenario tests (include cmocka.h first): setting
 * keys and writing, preset paths, readers for the log CSV and a minimal
 * reader of numbers in the truth JSON. */
#ifndef SCN_TEST_UTIL_H
#define SCN_TEST_UTIL_H

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "hs_scenario.h"

#ifndef SCN_SOURCE_DIR_FALLBACK
#define SCN_SOURCE_DIR_FALLBACK "."
#endif

/* Set a key or fail the test (cmocka.h is included before this header). */
static inline void scn_set_ok(hs_scenario_t *sc, const char *key, const char *value)
{
    char err[256];
    if (hs_scenario_set(sc, key, value, err, sizeof err) != 0) {
        fail_msg("%s=%s: %s", key, value, err);
    }
}

/* Write the log and/or truth or fail the test. */
static inline void scn_write_ok(const hs_scenario_t *sc, const char *log, const char *truth, hs_truth_t *tr)
{
    char err[512];
    if (hs_scenario_write(sc, log, truth, tr, err, sizeof err) != 0) {
        fail_msg("%s", err);
    }
}

/* Path of a preset, from MAGCAL_SOURCE_DIR (set by ctest) or the source tree. */
static inline void scn_preset_path(const char *name, char *buf, size_t len)
{
    const char *src = getenv("MAGCAL_SOURCE_DIR");
    snprintf(buf, len, "%s/host_sim/scenarios/%s.scn", src != NULL ? src : SCN_SOURCE_DIR_FALLBACK, name);
}

static inline int scn_load_preset(const char *name, hs_scenario_t *sc)
{
    char path[1024], err[512];
    scn_preset_path(name, path, sizeof path);
    hs_scenario_defaults(sc);
    if (hs_scenario_load_file(path, sc, err, sizeof err) != 0) {
        fprintf(stderr, "%s\n", err);
        return -1;
    }
    return 0;
}

/* One log row. */
typedef struct {
    double t, b[3], u[3], href, lat, lon, alt;
    int missing;
    char utc[40];
} scn_row_t;

/* Read the rows of a log (comment lines and the header skipped); returns
 * the count, or -1. *rows is malloc'd. */
static inline long scn_read_log(const char *path, scn_row_t **rows)
{
    FILE *f = fopen(path, "r");
    if (f == NULL) {
        return -1;
    }
    long cap = 1024, n = 0;
    scn_row_t *r = malloc((size_t)cap * sizeof *r);
    char line[1024];
    int header = 0;
    while (r != NULL && fgets(line, sizeof line, f) != NULL) {
        if (line[0] == '#') {
            continue;
        }
        if (!header) {
            header = 1;
            if (strncmp(line, "t,bx,by,bz,ux,uy,uz,href,lat,lon,alt,utc", 40) != 0) {
                free(r);
                r = NULL;
            }
            continue;
        }
        if (n == cap) {
            cap *= 2;
            scn_row_t *nr = realloc(r, (size_t)cap * sizeof *r);
            if (nr == NULL) {
                free(r);
                r = NULL;
                break;
            }
            r = nr;
        }
        scn_row_t *x = &r[n];
        memset(x, 0, sizeof *x);
        /* split on commas, keeping empty fields; optional columns after utc are ignored */
        char *fields[12];
        int nf = 0;
        char *p = line;
        fields[nf++] = p;
        while (*p != '\0') {
            if (*p == ',') {
                *p = '\0';
                if (nf == 12) {
                    break;
                }
                fields[nf++] = p + 1;
            }
            ++p;
        }
        if (nf != 12) {
            free(r);
            r = NULL;
            break;
        }
        x->t = atof(fields[0]);
        x->missing = fields[1][0] == '\0';
        for (int i = 0; i < 3; ++i) {
            x->b[i] = x->missing ? (double)NAN : atof(fields[1 + i]);
            x->u[i] = atof(fields[4 + i]);
        }
        x->href = atof(fields[7]);
        x->lat = atof(fields[8]);
        x->lon = atof(fields[9]);
        x->alt = atof(fields[10]);
        snprintf(x->utc, sizeof x->utc, "%s", fields[11]);
        x->utc[strcspn(x->utc, "\r\n")] = '\0';
        ++n;
    }
    fclose(f);
    *rows = r;
    return r != NULL ? n : -1;
}

/* A log as a table: every column by name, empty fields as NaN. */
#define SCN_MAX_COLS 32
typedef struct {
    int ncols;
    long nrows;
    char names[SCN_MAX_COLS][24];
    double *v; /* nrows x ncols, row-major; the utc column is NaN */
} scn_table_t;

static inline int scn_col(const scn_table_t *t, const char *name)
{
    for (int c = 0; c < t->ncols; ++c) {
        if (strcmp(t->names[c], name) == 0) {
            return c;
        }
    }
    return -1;
}

static inline double scn_at(const scn_table_t *t, long row, int col)
{
    return t->v[row * t->ncols + col];
}

/* Read any log of the generator; returns the row count or -1. */
static inline long scn_read_table(const char *path, scn_table_t *t)
{
    memset(t, 0, sizeof *t);
    FILE *f = fopen(path, "r");
    if (f == NULL) {
        return -1;
    }
    char line[2048];
    long cap = 0;
    int ok = 1;
    while (ok && fgets(line, sizeof line, f) != NULL) {
        if (line[0] == '#') {
            continue;
        }
        line[strcspn(line, "\r\n")] = '\0';
        char *fields[SCN_MAX_COLS];
        int nf = 0;
        char *p = line;
        fields[nf++] = p;
        for (; *p != '\0'; ++p) {
            if (*p == ',') {
                *p = '\0';
                if (nf == SCN_MAX_COLS) {
                    ok = 0;
                    break;
                }
                fields[nf++] = p + 1;
            }
        }
        if (t->ncols == 0) {
            t->ncols = nf;
            for (int c = 0; c < nf; ++c) {
                snprintf(t->names[c], sizeof t->names[c], "%s", fields[c]);
            }
            continue;
        }
        if (nf != t->ncols) {
            ok = 0;
            break;
        }
        if (t->nrows == cap) {
            cap = cap > 0 ? 2 * cap : 4096;
            double *nv = realloc(t->v, (size_t)cap * (size_t)t->ncols * sizeof *nv);
            if (nv == NULL) {
                ok = 0;
                break;
            }
            t->v = nv;
        }
        for (int c = 0; c < nf; ++c) {
            const int text = strcmp(t->names[c], "utc") == 0;
            t->v[t->nrows * t->ncols + c] = (fields[c][0] == '\0' || text) ? (double)NAN : atof(fields[c]);
        }
        t->nrows++;
    }
    fclose(f);
    if (!ok) {
        free(t->v);
        t->v = NULL;
        return -1;
    }
    return t->nrows;
}

static inline void scn_table_free(scn_table_t *t)
{
    free(t->v);
    t->v = NULL;
}

/* Whole file into a malloc'd string. */
static inline char *scn_slurp(const char *path, long *len_out)
{
    FILE *f = fopen(path, "rb");
    if (f == NULL) {
        return NULL;
    }
    fseek(f, 0, SEEK_END);
    const long len = ftell(f);
    fseek(f, 0, SEEK_SET);
    char *buf = malloc((size_t)len + 1u);
    if (buf != NULL && fread(buf, 1, (size_t)len, f) != (size_t)len) {
        free(buf);
        buf = NULL;
    }
    fclose(f);
    if (buf != NULL) {
        buf[len] = '\0';
    }
    if (len_out != NULL) {
        *len_out = len;
    }
    return buf;
}

/* The first n numbers after "key": in a JSON text (brackets, commas and
 * object keys skipped). Returns how many were read. */
static inline int scn_json_numbers(const char *json, const char *key, double *out, int n)
{
    char pat[128];
    snprintf(pat, sizeof pat, "\"%s\":", key);
    const char *p = strstr(json, pat);
    if (p == NULL) {
        return 0;
    }
    p += strlen(pat);
    int got = 0;
    while (*p != '\0' && got < n) {
        if (*p == '"') { /* skip a string (an object key) */
            const char *q = strchr(p + 1, '"');
            if (q == NULL) {
                break;
            }
            p = q + 1;
            continue;
        }
        if (*p == '-' || (*p >= '0' && *p <= '9')) {
            char *end = NULL;
            out[got++] = strtod(p, &end);
            p = end;
            continue;
        }
        ++p;
    }
    return got;
}

#endif
