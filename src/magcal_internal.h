/* SPDX-License-Identifier: Apache-2.0 */
/* Internal helpers shared by the flight sources: scalar functions for the
 * configured magcal_real_t, so the filter code itself has no #if. */
#ifndef MAGCAL_INTERNAL_H
#define MAGCAL_INTERNAL_H

#include <math.h>

#include "magcal/magcal.h"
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

/* The configuration checks of magcal_init (src/magcal.c), shared with the
 * batch solver: MAGCAL_OK or the MAGCAL_ERR_CFG_* code of a bad field. */
magcal_status_t magcal_config_check(const magcal_config_t *c);

/* The input checks of a sample, shared by magcal_step and the batch
 * accumulator (src/magcal.c): MAGCAL_OK or the MAGCAL_REJ_* code of the
 * first bad field. n is the model's state count; prev_duty_valid tells
 * whether the previous sample gave a valid duty (lag 1). */
magcal_status_t magcal_sample_check(const magcal_config_t *c, int n, int prev_duty_valid,
                                    const magcal_sample_t *s);

/* 1 if every duty is finite and in [-1, 1]; else 0 and *why is the reason. */
int magcal_duty_check(const magcal_real_t u[3], magcal_status_t *why);

#endif /* MAGCAL_INTERNAL_H */
