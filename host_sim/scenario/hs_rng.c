/* SPDX-License-Identifier: Apache-2.0 */
#include "hs_rng.h"

#include <math.h>

#include "hs_vec.h"

static uint64_t splitmix64(uint64_t *x)
{
    uint64_t z = (*x += 0x9E3779B97F4A7C15ull);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return z ^ (z >> 31);
}

static uint64_t rotl(uint64_t x, int k)
{
    return (x << k) | (x >> (64 - k));
}

void hs_rng_seed(hs_rng_t *r, uint64_t seed, uint64_t stream)
{
    /* Mix the stream into the seed through one splitmix round so that
     * neighbouring (seed, stream) pairs do not share state words. */
    uint64_t x = seed ^ (0xD1B54A32D192ED03ull * (stream + 1u));
    (void)splitmix64(&x);
    for (int i = 0; i < 4; ++i) {
        r->s[i] = splitmix64(&x);
    }
    r->have_spare = 0;
    r->spare = 0.0;
}

uint64_t hs_rng_next(hs_rng_t *r)
{
    uint64_t *s = r->s;
    const uint64_t result = rotl(s[1] * 5u, 7) * 9u;
    const uint64_t t = s[1] << 17;
    s[2] ^= s[0];
    s[3] ^= s[1];
    s[1] ^= s[2];
    s[0] ^= s[3];
    s[2] ^= t;
    s[3] = rotl(s[3], 45);
    return result;
}

double hs_rng_uniform(hs_rng_t *r)
{
    /* top 53 bits times 2^-53 */
    return (double)(hs_rng_next(r) >> 11) * 0x1.0p-53;
}

double hs_rng_normal(hs_rng_t *r)
{
    if (r->have_spare) {
        r->have_spare = 0;
        return r->spare;
    }
    /* Box-Muller: u1 in (0, 1] so the log is finite. */
    const double u1 = 1.0 - hs_rng_uniform(r);
    const double u2 = hs_rng_uniform(r);
    const double rad = sqrt(-2.0 * log(u1));
    const double ang = HS_TWO_PI * u2;
    r->spare = rad * sin(ang);
    r->have_spare = 1;
    return rad * cos(ang);
}
