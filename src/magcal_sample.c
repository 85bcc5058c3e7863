/* SPDX-License-Identifier: Apache-2.0 */
/* Input checks of a sample and the duty history, in magcal_real_t: shared
 * by magcal_step and the batch accumulator. */
#include <string.h>

#include "magcal_float.h"

/* A raw magnitude below this fraction of the smallest reference field is a
 * sensor reading zero (stuck or disconnected), not a field: even a bias
 * cancelling the field leaves more than the quantisation of a real sensor. */
#define NEAR_ZERO_FRACTION MAGCAL_R(1e-3)

int magcal_duty_check(const magcal_real_t u[3], magcal_status_t *why)
{
    for (int i = 0; i < 3; ++i) {
        if (!magcal_finite(u[i])) {
            *why = MAGCAL_REJ_DUTY_NONFINITE;
            return 0;
        }
        if (u[i] < MAGCAL_R(-1.0) || u[i] > MAGCAL_R(1.0)) {
            *why = MAGCAL_REJ_DUTY_RANGE;
            return 0;
        }
    }
    return 1;
}

magcal_status_t magcal_sample_check(const magcal_config_t *c, int n, uint8_t lag, int prev_duty_valid,
                                    const magcal_sample_t *s)
{
    for (int i = 0; i < 3; ++i) {
        if (!magcal_finite(s->b_nT[i])) {
            return MAGCAL_REJ_B_NONFINITE;
        }
    }
    for (int i = 0; i < 3; ++i) {
        if (magcal_fabs(s->b_nT[i]) > c->sensor_range_nT) {
            return MAGCAL_REJ_B_RANGE;
        }
    }
    {
        const magcal_real_t m2 = s->b_nT[0] * s->b_nT[0] + s->b_nT[1] * s->b_nT[1] + s->b_nT[2] * s->b_nT[2];
        const magcal_real_t lim = NEAR_ZERO_FRACTION * c->href_min_nT;
        if (m2 < lim * lim) {
            return MAGCAL_REJ_B_NEAR_ZERO;
        }
    }
    if (!magcal_finite(s->href_nT)) {
        return MAGCAL_REJ_HREF_NONFINITE;
    }
    if (s->href_nT < c->href_min_nT || s->href_nT > c->href_max_nT) {
        return MAGCAL_REJ_HREF_RANGE;
    }
    if (!magcal_finite(s->href_sigma_nT) || s->href_sigma_nT < MAGCAL_R(0.0)) {
        return MAGCAL_REJ_HREF_SIGMA;
    }
    const magcal_duty_source_t src = magcal_model_duty_source(n, lag);
    if (src == MAGCAL_DUTY_SAMPLE) {
        magcal_status_t why = MAGCAL_OK;
        if (!magcal_duty_check(s->duty, &why)) {
            return why;
        }
    } else if (src == MAGCAL_DUTY_PREVIOUS && !prev_duty_valid) {
        return MAGCAL_REJ_NO_DUTY_HISTORY;
    }
    return MAGCAL_OK;
}

void magcal_acting_duty(int n, uint8_t lag, const magcal_real_t prev[3], const magcal_sample_t *s, magcal_real_t u[3])
{
    const magcal_duty_source_t src = magcal_model_duty_source(n, lag);
    if (src == MAGCAL_DUTY_SAMPLE) {
        memcpy(u, s->duty, 3u * sizeof(u[0]));
    } else if (src == MAGCAL_DUTY_PREVIOUS) {
        memcpy(u, prev, 3u * sizeof(u[0]));
    } else {
        for (int i = 0; i < 3; ++i) {
            u[i] = MAGCAL_R(0.0);
        }
    }
}

void magcal_push_duty(uint8_t *prev_valid, magcal_real_t prev[3], const magcal_sample_t *s)
{
    magcal_status_t why = MAGCAL_OK;
    const int valid = magcal_duty_check(s->duty, &why);
    *prev_valid = (uint8_t)valid;
    if (valid) {
        memcpy(prev, s->duty, 3u * sizeof(prev[0]));
    }
}
