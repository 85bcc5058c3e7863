/* SPDX-License-Identifier: Apache-2.0 */
/* hs_csv: RFC 4180 records from a file, standard input or gzip (hs_csv.h). */
#define _POSIX_C_SOURCE 200809L

#include "hs_csv.h"

#include <ctype.h>
#include <errno.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#define HS_GZIP_MAGIC0 0x1f
#define HS_GZIP_MAGIC1 0x8b
#define HS_EXEC_FAILED 127

/* `gzip -dc -- path` with its stdout on a pipe we read. */
static FILE *spawn_gzip(const char *path, pid_t *child)
{
    int p[2];
    if (pipe(p) != 0) {
        return NULL;
    }
    fflush(NULL);
    const pid_t pid = fork();
    if (pid < 0) {
        close(p[0]);
        close(p[1]);
        return NULL;
    }
    if (pid == 0) {
        char *const argv[] = {"gzip", "-dc", "--", (char *)path, NULL};
        if (dup2(p[1], STDOUT_FILENO) < 0) {
            _exit(HS_EXEC_FAILED);
        }
        close(p[0]);
        close(p[1]);
        execvp(argv[0], argv);
        _exit(HS_EXEC_FAILED);
    }
    close(p[1]);
    FILE *f = fdopen(p[0], "rb");
    if (f == NULL) {
        close(p[0]);
        (void)waitpid(pid, NULL, 0);
        return NULL;
    }
    *child = pid;
    return f;
}

int hs_csv_open(hs_csv_t *c, const char *path, FILE *diag)
{
    memset(c, 0, sizeof(*c));
    if (strcmp(path, "-") == 0) {
        c->f = stdin;
        c->is_stdin = 1;
        return 0;
    }
    FILE *f = fopen(path, "rb");
    if (f == NULL) {
        if (diag) {
            fprintf(diag, "%s: cannot open: %s\n", path, strerror(errno));
        }
        return -1;
    }
    struct stat st;
    if (fstat(fileno(f), &st) == 0 && S_ISDIR(st.st_mode)) {
        if (diag) {
            fprintf(diag, "%s: is a directory, not a log file\n", path);
        }
        fclose(f);
        return -1;
    }
    /* gzip by its magic number, whatever the name */
    const int b0 = fgetc(f);
    const int b1 = (b0 == EOF) ? EOF : fgetc(f);
    if (b0 == HS_GZIP_MAGIC0 && b1 == HS_GZIP_MAGIC1) {
        fclose(f);
        c->f = spawn_gzip(path, &c->child);
        if (c->f == NULL) {
            if (diag) {
                fprintf(diag, "%s: gzip file, but gzip could not be started: %s\n", path, strerror(errno));
            }
            return -1;
        }
        c->gzip = 1;
        return 0;
    }
    rewind(f);
    c->f = f;
    return 0;
}

/* Whether rec[0..len) leaves a quoted field open (an odd number of quotes). */
static int quote_open(const char *rec, size_t len)
{
    size_t q = 0;
    for (size_t i = 0; i < len; ++i) {
        q += (rec[i] == '"');
    }
    return (q & 1u) != 0;
}

static int append(hs_csv_t *c, const char *s, size_t n)
{
    if (c->rec_len + n + 1 > c->rec_cap) {
        size_t cap = c->rec_cap ? c->rec_cap : 256;
        while (cap < c->rec_len + n + 1) {
            cap *= 2;
        }
        char *r = realloc(c->rec, cap);
        if (r == NULL) {
            return -1;
        }
        c->rec = r;
        c->rec_cap = cap;
    }
    memcpy(c->rec + c->rec_len, s, n);
    c->rec_len += n;
    c->rec[c->rec_len] = '\0';
    return 0;
}

int hs_csv_next(hs_csv_t *c, char **rec, size_t *len, long *first_line)
{
    c->rec_len = 0;
    int started = 0;
    for (;;) {
        ssize_t n = getline(&c->line, &c->line_cap, c->f);
        if (n < 0) {
            if (ferror(c->f)) {
                return -1;
            }
            if (!started) {
                return 0;
            }
            break; /* an unterminated quote at the end: the record as it is */
        }
        ++c->lines;
        char *s = c->line;
        if (c->lines == 1 && n >= 3 && (unsigned char)s[0] == 0xEF && (unsigned char)s[1] == 0xBB &&
            (unsigned char)s[2] == 0xBF) {
            s += 3; /* a UTF-8 byte-order mark, as spreadsheet exports write it */
            n -= 3;
        }
        if (!started) {
            *first_line = c->lines;
            started = 1;
            /* a comment or blank line is a record of its own, quotes or not */
            const char *q = s;
            while (*q == ' ' || *q == '\t') {
                ++q;
            }
            if (*q == '#' || *q == '\n' || *q == '\r' || *q == '\0') {
                if (append(c, s, (size_t)n) != 0) {
                    return -1;
                }
                break;
            }
        }
        if (append(c, s, (size_t)n) != 0) {
            return -1;
        }
        /* a line end inside quotes belongs to the field */
        if (!quote_open(c->rec, c->rec_len)) {
            break;
        }
    }
    while (c->rec_len > 0 && (c->rec[c->rec_len - 1] == '\n' || c->rec[c->rec_len - 1] == '\r')) {
        c->rec[--c->rec_len] = '\0';
    }
    *rec = c->rec;
    *len = c->rec_len;
    return 1;
}

int hs_csv_close(hs_csv_t *c, const char *path, FILE *diag)
{
    int rc = 0;
    if (c->f != NULL && !c->is_stdin) {
        fclose(c->f);
    }
    if (c->child > 0) {
        int status = 0;
        while (waitpid(c->child, &status, 0) < 0 && errno == EINTR) {
        }
        if (!WIFEXITED(status) || WEXITSTATUS(status) != 0) {
            if (diag) {
                fprintf(diag, "%s: gzip -dc failed (%s): the file is corrupt or truncated\n", path,
                        WIFEXITED(status) && WEXITSTATUS(status) == HS_EXEC_FAILED ? "gzip not found" : "exit status");
            }
            rc = -1;
        }
    }
    free(c->rec);
    free(c->line);
    memset(c, 0, sizeof(*c));
    return rc;
}

char hs_csv_detect_sep(const char *header)
{
    static const char seps[3] = {',', ';', '\t'};
    size_t count[3] = {0, 0, 0};
    int quoted = 0;
    for (const char *p = header; *p != '\0'; ++p) {
        if (*p == '"') {
            quoted = !quoted;
        }
        for (int k = 0; k < 3 && !quoted; ++k) {
            count[k] += (*p == seps[k]);
        }
    }
    int best = 0;
    for (int k = 1; k < 3; ++k) {
        if (count[k] > count[best]) {
            best = k;
        }
    }
    return seps[best];
}

size_t hs_csv_count(const char *rec, char sep)
{
    /* exactly what hs_csv_split finds (a quote inside an unquoted field is
     * text there): split a copy without storing the fields */
    const size_t len = strlen(rec);
    char *copy = malloc(len + 1);
    if (copy == NULL) {
        return 1;
    }
    memcpy(copy, rec, len + 1);
    const size_t n = hs_csv_split(copy, sep, NULL, 0);
    free(copy);
    return n;
}

/* Blanks (not the separator) around an unquoted field. */
static int blank(char ch, char sep)
{
    return ch != sep && isspace((unsigned char)ch);
}

size_t hs_csv_split(char *rec, char sep, char **fields, size_t max)
{
    size_t n = 0;
    char *p = rec;
    for (;;) {
        while (blank(*p, sep)) {
            ++p;
        }
        char *start = p, *out = p, *end_text = p;
        if (*p == '"') {
            /* quoted: copy down, "" -> ", until the closing quote */
            ++p;
            for (;;) {
                if (*p == '\0') {
                    break;
                }
                if (*p == '"' && p[1] == '"') {
                    *out++ = '"';
                    p += 2;
                } else if (*p == '"') {
                    ++p;
                    break;
                } else {
                    *out++ = *p++;
                }
            }
            end_text = out;
            /* anything after the closing quote up to the separator is kept, trimmed */
            while (*p != '\0' && *p != sep) {
                if (!blank(*p, sep)) {
                    *out++ = *p;
                    end_text = out;
                }
                ++p;
            }
        } else {
            while (*p != '\0' && *p != sep) {
                if (!blank(*p, sep)) {
                    end_text = p + 1;
                }
                ++p;
            }
            out = end_text;
        }
        const int more = (*p == sep);
        *end_text = '\0';
        (void)out;
        if (n < max) {
            fields[n] = start;
        }
        ++n;
        if (!more) {
            break;
        }
        p++;
    }
    return n;
}

/* ---- numbers -------------------------------------------------------- */

/* 10^k is exact in binary64 up to k = 22; integers are exact below 2^53. */
#define HS_CSV_POW10_EXACT 22
#define HS_CSV_MANT_LIMIT 9007199254740992ULL
/* Digits kept in the 64-bit mantissa (10^19 < 2^64). */
#define HS_CSV_MAX_DIGITS 19
/* A written exponent beyond this is left to strtod (and keeps the sum small). */
#define HS_CSV_MAX_EXP_TEXT 400

static const double csv_pow10[HS_CSV_POW10_EXACT + 1] = {1e0,  1e1,  1e2,  1e3,  1e4,  1e5,  1e6,  1e7,
                                                         1e8,  1e9,  1e10, 1e11, 1e12, 1e13, 1e14, 1e15,
                                                         1e16, 1e17, 1e18, 1e19, 1e20, 1e21, 1e22};

int hs_csv_fast_double(const char *s, double *v)
{
    const char *p = s;
    int neg = 0;
    if (*p == '-' || *p == '+') {
        neg = (*p == '-');
        ++p;
    }
    uint64_t m = 0;
    int nd = 0;    /* significant digits in m (leading zeros not counted) */
    int scale = 0; /* decimal places taken into m */
    int any = 0;
    for (; *p >= '0' && *p <= '9'; ++p) {
        any = 1;
        if (m == 0 && *p == '0') {
            continue;
        }
        if (++nd > HS_CSV_MAX_DIGITS) {
            return 0;
        }
        m = m * 10u + (uint64_t)(*p - '0');
    }
    if (*p == '.') {
        for (++p; *p >= '0' && *p <= '9'; ++p) {
            any = 1;
            ++scale;
            if (m == 0 && *p == '0') {
                continue;
            }
            if (++nd > HS_CSV_MAX_DIGITS) {
                return 0;
            }
            m = m * 10u + (uint64_t)(*p - '0');
        }
    }
    if (!any) {
        return 0;
    }
    int q = -scale;
    if (*p == 'e' || *p == 'E') {
        ++p;
        int eneg = 0;
        if (*p == '-' || *p == '+') {
            eneg = (*p == '-');
            ++p;
        }
        if (!(*p >= '0' && *p <= '9')) {
            return 0;
        }
        int ex = 0;
        for (; *p >= '0' && *p <= '9'; ++p) {
            ex = ex * 10 + (*p - '0');
            if (ex > HS_CSV_MAX_EXP_TEXT) {
                return 0;
            }
        }
        q += eneg ? -ex : ex;
    }
    if (*p != '\0' || m >= HS_CSV_MANT_LIMIT) {
        return 0;
    }
    double x = (double)m;
    if (m != 0) {
        if (q < -HS_CSV_POW10_EXACT || q > HS_CSV_POW10_EXACT) {
            return 0;
        }
        /* m and 10^|q| exact: one correctly rounded operation */
        x = q < 0 ? x / csv_pow10[-q] : x * csv_pow10[q];
    }
    *v = neg ? -x : x;
    return 1;
}
