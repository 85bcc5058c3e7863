/* SPDX-License-Identifier: Apache-2.0 */
/* hs_json: a small reader for the flat JSON files host_sim writes
 * (summary.json, the generator's truth files). See hs_json.h. */
#include "hs_json.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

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

