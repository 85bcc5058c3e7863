/* SPDX-License-Identifier: Apache-2.0 */
/* Deterministic pseudo-random numbers for the scenario generator:
 * xoshiro256** seeded through splitmix64, normal draws by Box-Muller.
 * Independent of the C library (rand() differs between platforms), so a
 * given seed gives the same scenario everywhere. */
#ifndef HS_RNG_H
#define HS_RNG_H

#include <stdint.h>

typedef struct {
    uint64_t s[4];
    int have_spare; /* Box-Muller makes two normals; the second is kept */
    double spare;
} hs_rng_t;

/* Seed from a 64-bit seed and a stream number (distinct streams of one seed
 * are independent: noise, duties and faults each use their own). */
void hs_rng_seed(hs_rng_t *r, uint64_t seed, uint64_t stream);
uint64_t hs_rng_next(hs_rng_t *r);
/* Uniform in [0, 1), 53 random bits. */
double hs_rng_uniform(hs_rng_t *r);
/* Standard normal. */
double hs_rng_normal(hs_rng_t *r);

#endif
