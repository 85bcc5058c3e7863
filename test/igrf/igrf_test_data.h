/* SPDX-License-Identifier: Apache-2.0 */
/* Test helpers for the IGRF tests: locate and read the data files under
 * data/igrf14/ (MAGCAL_SOURCE_DIR from ctest, or argv[1]). Host code. */
#ifndef IGRF_TEST_DATA_H
#define IGRF_TEST_DATA_H

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define IGRF_TEST_PATH_MAX 4096
#define IGRF_TEST_MAX_COLS 16

#if defined(__GNUC__)
#define IGRF_TEST_MAYBE_UNUSED __attribute__((unused))
#else
#define IGRF_TEST_MAYBE_UNUSED
#endif

/* Source tree root: argv[1] if given, else $MAGCAL_SOURCE_DIR, else ".". */
IGRF_TEST_MAYBE_UNUSED static const char *igrf_test_source_dir(int argc, char **argv)
{
    const char *env = getenv("MAGCAL_SOURCE_DIR");
    if (argc > 1) {
        return argv[1];
    }
    return env != NULL ? env : ".";
}

/* Open data/igrf14/<name> under the source dir; NULL and a message on failure. */
IGRF_TEST_MAYBE_UNUSED static FILE *igrf_test_open(const char *src_dir, const char *name, char *path, size_t path_size)
{
    FILE *f;
    snprintf(path, path_size, "%s/data/igrf14/%s", src_dir, name);
    f = fopen(path, "r");
    if (f == NULL) {
        fprintf(stderr, "cannot open %s (set MAGCAL_SOURCE_DIR or pass the source dir)\n", path);
    }
    return f;
}

/* Read the next data row of a numeric CSV (skipping '#' comments, blank
 * lines and a header whose first field is not a number) into vals.
 * Returns the number of fields, 0 at end of file. */
IGRF_TEST_MAYBE_UNUSED static int igrf_test_next_row(FILE *f, double *vals, int max_vals)
{
    char line[1024];
    while (fgets(line, sizeof line, f) != NULL) {
        char *p = line;
        char *end;
        int n = 0;
        if (line[0] == '#' || line[0] == '\n' || line[0] == '\r') {
            continue;
        }
        (void)strtod(p, &end);
        if (end == p) {
            continue; /* header */
        }
        while (n < max_vals) {
            vals[n] = strtod(p, &end);
            if (end == p) {
                break;
            }
            ++n;
            p = end;
            if (*p != ',') {
                break;
            }
            ++p;
        }
        return n;
    }
    return 0;
}

#endif /* IGRF_TEST_DATA_H */
