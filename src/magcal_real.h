/* SPDX-License-Identifier: Apache-2.0 */
/* The scalar shim of the float libraries: literals and functions for the
 * configured magcal_real_t (float32 or float64), so the filter code itself
 * has no #if. Nothing else lives here. */
#ifndef MAGCAL_REAL_H
#define MAGCAL_REAL_H

#include <math.h>

#include "magcal/magcal_config.h"

#if MAGCAL_REAL_IS_DOUBLE
#define MAGCAL_R(x) (x)
static inline magcal_real_t magcal_sqrt(magcal_real_t v)
{
    return sqrt(v);
}
static inline magcal_real_t magcal_fabs(magcal_real_t v)
{
    return fabs(v);
}
#else
#define MAGCAL_R(x) (x##f)
static inline magcal_real_t magcal_sqrt(magcal_real_t v)
{
    return sqrtf(v);
}
static inline magcal_real_t magcal_fabs(magcal_real_t v)
{
    return fabsf(v);
}
#endif

/* Non-zero if v is neither NaN nor infinite. */
static inline int magcal_finite(magcal_real_t v)
{
    return isfinite(v) ? 1 : 0;
}

/* An exact rational NUM / DEN of two integers as magcal_real_t (one
 * correctly rounded division: the same value as the decimal literal). */
#define MAGCAL_RATIO(num, den) ((magcal_real_t)(num) / (magcal_real_t)(den))

#endif /* MAGCAL_REAL_H */
