/* SPDX-License-Identifier: Apache-2.0 */
/* hs_json: read numbers and string lists from the flat JSON documents that
 * host_sim writes (summary.json, truth files). Not a general JSON parser:
 * it finds keys of the top-level object only and reads numbers, true/false,
 * null (NAN) and arrays of them (nested arrays flattened). */
#ifndef HS_JSON_H
#define HS_JSON_H

/* Values of the top-level key into out[max]. Returns how many the value
 * holds (may exceed max), or -1 if the key is absent. */
int hs_json_numbers(const char *json, const char *key, double *out, int max);
/* The number key.sub of a top-level object key; NAN if absent. */
double hs_json_sub(const char *json, const char *key, const char *sub);
/* Whether the top-level array of strings key contains name. */
int hs_json_array_has(const char *json, const char *key, const char *name);

#endif
