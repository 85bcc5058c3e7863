/* SPDX-License-Identifier: Apache-2.0 */
/* Conversions between double and magcal_real_t for the harnesses of the
 * float libraries (fuzz_step.c, fuzz_batch.c, fuzz_igrf.c). */
#ifndef FZ_REAL_H
#define FZ_REAL_H

#include <float.h>
#include <math.h>

#include "magcal/magcal_config.h"

static inline double d_of(magcal_real_t v)
{
    return (double)v;
}

/* double -> magcal_real_t without the undefined out-of-range conversion. */
static inline magcal_real_t real_of(double d)
{
#if MAGCAL_REAL_IS_DOUBLE
    return d;
#else
    if (d > (double)FLT_MAX) {
        return (magcal_real_t)INFINITY;
    }
    if (d < -(double)FLT_MAX) {
        return (magcal_real_t)-INFINITY;
    }
    return (magcal_real_t)d;
#endif
}

#endif /* FZ_REAL_H */
