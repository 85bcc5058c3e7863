/* SPDX-License-Identifier: Apache-2.0 */
/* hs_json: writer and small reader of the flat JSON files host_sim writes
 * (summary.json, the generator's truth files). See hs_json.h. */
#include "hs_json.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#define HS_UTF8_MAX 0x10FFFFul
#define HS_UTF8_SURROGATE_FIRST 0xD800ul
#define HS_UTF8_SURROGATE_LAST 0xDFFFul

/* Length of the well-formed UTF-8 sequence at p (RFC 3629: shortest form,
 * no surrogates, at most U+10FFFF), or 0 if the bytes there are not one. */
static size_t utf8_len(const unsigned char *p)
{
    static const unsigned long min_of_len[5] = {0, 0, 0x80ul, 0x800ul, 0x10000ul};
    size_t n;
    unsigned long cp;
    if (p[0] < 0x80u) {
        return 1;
    } else if ((p[0] & 0xE0u) == 0xC0u) {
        n = 2;
        cp = p[0] & 0x1Fu;
    } else if ((p[0] & 0xF0u) == 0xE0u) {
        n = 3;
        cp = p[0] & 0x0Fu;
    } else if ((p[0] & 0xF8u) == 0xF0u) {
        n = 4;
        cp = p[0] & 0x07u;
    } else {
        return 0;
    }
    for (size_t i = 1; i < n; ++i) {
        if ((p[i] & 0xC0u) != 0x80u) {
            return 0; /* also stops at the terminating NUL */
        }
        cp = (cp << 6) | (p[i] & 0x3Fu);
    }
    if (cp < min_of_len[n] || cp > HS_UTF8_MAX ||
        (cp >= HS_UTF8_SURROGATE_FIRST && cp <= HS_UTF8_SURROGATE_LAST)) {
        return 0;
    }
    return n;
}

void hs_json_str(FILE *f, const char *s)
{
    fputc('"', f);
    const unsigned char *p = (const unsigned char *)(s != NULL ? s : "");
    while (*p != '\0') {
        const size_t n = utf8_len(p);
        if (n == 0) {
            fputs("\\ufffd", f); /* not UTF-8: the replacement character */
            ++p;
        } else if (*p == '"' || *p == '\\') {
            fprintf(f, "\\%c", *p);
            ++p;
        } else if (*p < 0x20u) {
            fprintf(f, "\\u%04x", *p);
            ++p;
        } else {
            fwrite(p, 1, n, f);
            p += n;
        }
    }
    fputc('"', f);
}

void hs_json_num(FILE *f, double v)
{
    if (isfinite(v)) {
        fprintf(f, "%.10g", v);
    } else {
        fputs("null", f);
    }
}

/* Position just after "key": at the top level of the object, or NULL. */
static const char *find_top_key(const char *json, const char *key)
{
    int depth = 0;
    size_t klen = strlen(key);
    for (const char *p = json; *p != '\0'; ++p) {
        if (*p == '"') {
            const char *start = p + 1;
            const char *q = start;
            while (*q != '\0' && *q != '"') {
                q += (*q == '\\' && q[1] != '\0') ? 2 : 1;
            }
            if (*q == '\0') {
                return NULL;
            }
            if (depth == 1 && (size_t)(q - start) == klen && strncmp(start, key, klen) == 0) {
                const char *r = q + 1;
                while (*r == ' ' || *r == '\n' || *r == '\t' || *r == '\r') {
                    ++r;
                }
                if (*r == ':') {
                    return r + 1;
                }
            }
            p = q;
        } else if (*p == '{' || *p == '[') {
            ++depth;
        } else if (*p == '}' || *p == ']') {
            --depth;
        }
    }
    return NULL;
}

static int parse_values(const char *p, double *out, int max)
{
    int n = 0, depth = 0;
    do {
        while (*p == ' ' || *p == '\n' || *p == '\t' || *p == '\r' || *p == ',') {
            ++p;
        }
        if (*p == '[') {
            ++depth;
            ++p;
            continue;
        }
        if (*p == ']') {
            --depth;
            ++p;
            continue;
        }
        double v;
        if (strncmp(p, "null", 4) == 0) {
            v = NAN;
            p += 4;
        } else if (strncmp(p, "true", 4) == 0) {
            v = 1;
            p += 4;
        } else if (strncmp(p, "false", 5) == 0) {
            v = 0;
            p += 5;
        } else {
            char *end;
            v = strtod(p, &end);
            if (end == p) {
                return n;
            }
            p = end;
        }
        if (n < max) {
            out[n] = v;
        }
        ++n;
    } while (depth > 0 && *p != '\0');
    return n;
}

int hs_json_numbers(const char *json, const char *key, double *out, int max)
{
    const char *p = find_top_key(json, key);
    if (p == NULL) {
        return -1;
    }
    return parse_values(p, out, max);
}

double hs_json_sub(const char *json, const char *key, const char *sub)
{
    const char *p = find_top_key(json, key);
    if (p == NULL) {
        return NAN;
    }
    while (*p == ' ' || *p == '\n') {
        ++p;
    }
    if (*p != '{') {
        return NAN;
    }
    /* the object as its own document */
    int depth = 0;
    const char *q = p;
    do {
        if (*q == '{' || *q == '[') {
            ++depth;
        } else if (*q == '}' || *q == ']') {
            --depth;
        }
        ++q;
    } while (depth > 0 && *q != '\0');
    size_t len = (size_t)(q - p);
    char *obj = malloc(len + 1);
    if (obj == NULL) {
        return NAN;
    }
    memcpy(obj, p, len);
    obj[len] = '\0';
    double v = NAN;
    if (hs_json_numbers(obj, sub, &v, 1) < 1) {
        v = NAN;
    }
    free(obj);
    return v;
}

int hs_json_array_has(const char *json, const char *key, const char *name)
{
    const char *p = find_top_key(json, key);
    if (p == NULL) {
        return 0;
    }
    const char *end = strchr(p, ']');
    size_t nl = strlen(name);
    for (const char *q = p; q != NULL && q < end; ++q) {
        if (*q == '"' && strncmp(q + 1, name, nl) == 0 && q[1 + nl] == '"') {
            return 1;
        }
    }
    return 0;
}

