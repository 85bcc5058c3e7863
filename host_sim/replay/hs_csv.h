/* SPDX-License-Identifier: Apache-2.0 */
/* hs_csv: the records of a CSV log as RFC 4180 defines them, from a file,
 * from standard input ("-") or from a gzip file (decompressed by `gzip -dc`,
 * run with an argument vector: no shell sees the name).
 *
 *  - a record is one line, or several when a quoted field holds a line end;
 *  - fields are separated by ',' ';' or TAB (hs_csv_detect_sep: the one the
 *    header uses most, outside quotes); a field in double quotes may hold
 *    the separator, line ends and "" for a quote;
 *  - blanks around an unquoted field are removed; a UTF-8 byte-order mark
 *    before the first record is dropped.
 * Comment and blank lines are the caller's business (hs_log.c). */
#ifndef HS_CSV_H
#define HS_CSV_H

#include <stddef.h>
#include <stdio.h>
#include <sys/types.h>

typedef struct {
    FILE *f;
    pid_t child;      /* gzip -dc, or 0 */
    int is_stdin;
    int gzip;         /* the input was gzip-compressed */
    char *rec;        /* the current record */
    size_t rec_len, rec_cap;
    char *line;       /* getline buffer */
    size_t line_cap;
    long lines;       /* physical lines read so far */
} hs_csv_t;

/* Open path ("-": standard input). A directory, a missing file or a gzip
 * that cannot be started is refused with a message on diag. 0 or -1. */
int hs_csv_open(hs_csv_t *c, const char *path, FILE *diag);
/* The next record (without its line end) in *rec (len bytes, valid until
 * the next call), *first_line its first line number (1-based). Returns 1,
 * 0 at the end, -1 on a read error or out of memory. */
int hs_csv_next(hs_csv_t *c, char **rec, size_t *len, long *first_line);
/* Close; for a gzip input, 0 if gzip reported success, else -1 after a
 * message on diag (a corrupt or truncated file). */
int hs_csv_close(hs_csv_t *c, const char *path, FILE *diag);

/* The separator of a header line: ',' ';' or '\t'. */
char hs_csv_detect_sep(const char *header);
/* Split a record in place at sep (quotes honoured, removed, "" -> ").
 * At most max fields are stored; returns the number of fields found. */
size_t hs_csv_split(char *rec, char sep, char **fields, size_t max);
/* Fields hs_csv_split finds in the record, for sizing the array (1 when
 * out of memory: the split then stores the first field only). */
size_t hs_csv_count(const char *rec, char sep);

/* The double strtod would give for a whole field of the usual shapes:
 * [sign] digits [. digits] [e|E [sign] digits], at most 19 significant
 * digits, a value m * 10^q with m below 2^53 and |q| at most 22 (then one
 * IEEE multiplication or division of two exact numbers is the correctly
 * rounded result, as strtod's is). Returns 1 with *v set, or 0 for
 * anything else (the caller asks strtod: more digits, a larger exponent,
 * hexadecimal, inf, nan, blanks, trailing text). */
int hs_csv_fast_double(const char *s, double *v);

#endif /* HS_CSV_H */
