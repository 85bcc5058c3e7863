/* SPDX-License-Identifier: Apache-2.0 */
/* A synthetic sample (synth.h) as the float filter's magcal_sample_t: the
 * time, raw field, duty and |H|; no per-sample reference sigma and no term
 * inputs (NaN). For the tests that feed synth_next to magcal_step. */
#ifndef SYNTH_SAMPLE_H
#define SYNTH_SAMPLE_H

#include <math.h>

#include "magcal/magcal.h"
#include "synth.h"

static inline void synth_to_sample(const synth_sample_t *s, magcal_sample_t *m)
{
    m->t_us = s->t_us;
    for (int i = 0; i < 3; ++i) {
        m->b_nT[i] = (magcal_real_t)s->b_nT[i];
        m->duty[i] = (magcal_real_t)s->duty[i];
    }
    m->href_nT = (magcal_real_t)s->href_nT;
    m->href_sigma_nT = (magcal_real_t)0.0;
    m->temp_C = (magcal_real_t)NAN;
    m->aux[0] = (magcal_real_t)NAN;
    m->aux[1] = (magcal_real_t)NAN;
}

#endif /* SYNTH_SAMPLE_H */
