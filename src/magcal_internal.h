/* Internal helpers shared by the flight sources: scalar functions for the
 * configured magcal_real_t, so the filter code itself has no #if. */
#ifndef MAGCAL_INTERNAL_H
#define MAGCAL_INTERNAL_H

#include <math.h>

#include "magcal/magcal_config.h"

#if MAGCAL_REAL_IS_DOUBLE
#define MAGCAL_R(x) (x)
static inline magcal_real_t magcal_sqrt(magcal_real_t v) { return sqrt(v); }
static inline magcal_real_t magcal_fabs(magcal_real_t v) { return fabs(v); }
#else
#define MAGCAL_R(x) (x##f)
static inline magcal_real_t magcal_sqrt(magcal_real_t v) { return sqrtf(v); }
static inline magcal_real_t magcal_fabs(magcal_real_t v) { return fabsf(v); }
#endif

/* Non-zero if v is neither NaN nor infinite. */
static inline int magcal_finite(magcal_real_t v) { return isfinite(v) ? 1 : 0; }

#endif /* MAGCAL_INTERNAL_H */
