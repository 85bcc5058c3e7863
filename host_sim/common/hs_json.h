/* SPDX-License-Identifier: Apache-2.0 */
/* hs_json: the flat JSON documents host_sim writes and reads back
 * (summary.json, truth files).
 *
 * Writing: strings escaped so that the output is valid JSON and valid UTF-8
 * whatever the bytes given (invalid UTF-8 becomes U+FFFD), numbers with 10
 * significant digits and null for a non-finite value.
 *
 * Reading: not a general JSON parser: it finds keys of the top-level object
 * only and reads numbers, true/false, null (NAN) and arrays of them (nested
 * arrays flattened). */
#ifndef HS_JSON_H
#define HS_JSON_H

#include <stdio.h>

/* s as a JSON string literal, quotes included (NULL: ""). */
void hs_json_str(FILE *f, const char *s);
/* v with %.10g, or null when it is not finite. */
void hs_json_num(FILE *f, double v);

/* Values of the top-level key into out[max]. Returns how many the value
 * holds (may exceed max), or -1 if the key is absent. */
int hs_json_numbers(const char *json, const char *key, double *out, int max);
/* The number key.sub of a top-level object key; NAN if absent. */
double hs_json_sub(const char *json, const char *key, const char *sub);
/* Whether the top-level array of strings key contains name. */
int hs_json_array_has(const char *json, const char *key, const char *name);

#endif
