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

magcal_status_t magcal_sample_check(const magcal_config_t *c, int model, uint8_t lag, int prev_duty_valid,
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
    const magcal_duty_source_t src = magcal_model_duty_source(model, lag);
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

void magcal_acting_duty(int model, uint8_t lag, const magcal_real_t prev[3], const magcal_sample_t *s,
                        magcal_real_t u[3])
{
    const magcal_duty_source_t src = magcal_model_duty_source(model, lag);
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

void magcal_forget_inputs(magcal_filter_t *f)
{
    memset(f->e.in_last, 0, sizeof(f->e.in_last));
    memset(f->e.in_t_us, 0, sizeof(f->e.in_t_us));
    memset(f->e.in_valid, 0, sizeof(f->e.in_valid));
}

/* 1 if the held value of input slot k (0 temperature, 1 and 2 the
 * channels) is at most hold_us old at t_us. */
static int held_fresh(const magcal_filter_t *f, int k, int64_t t_us)
{
    const int64_t t0 = f->e.in_t_us[k];
    /* unsigned: the difference of two int64 may not fit in an int64 */
    return f->e.in_valid[k] != 0u && t_us >= t0 && (uint64_t)t_us - (uint64_t)t0 <= (uint64_t)f->k.hold_us;
}

magcal_status_t magcal_term_inputs(magcal_filter_t *f, const magcal_sample_t *s, magcal_term_in_t *in)
{
    const magcal_terms_config_t *a = &f->cfg.aux;
    const unsigned t = f->k.lay.terms;
    const magcal_real_t raw[3] = {s->temp_C, s->aux[0], s->aux[1]};
    const int need[3] = {(t & (MAGCAL_TERM_TEMP_BIAS | MAGCAL_TERM_TEMP_SCALE)) != 0u, (t & MAGCAL_TERM_AUX1) != 0u,
                         (t & MAGCAL_TERM_AUX2) != 0u};
    const magcal_real_t lo[3] = {a->temp_min_C, -a->aux_max[0], -a->aux_max[1]};
    const magcal_real_t hi[3] = {a->temp_max_C, a->aux_max[0], a->aux_max[1]};
    magcal_real_t v[3] = {f->k.temp_ref, MAGCAL_R(0.0), MAGCAL_R(0.0)};
    if (!magcal_has_terms(&f->k.lay)) {
        in->tau = MAGCAL_R(0.0);
        in->a[0] = MAGCAL_R(0.0);
        in->a[1] = MAGCAL_R(0.0);
        return MAGCAL_OK; /* a build without term states: nothing to read */
    }
    /* Every input checked before any is held: a refused sample leaves the
     * hold as it was. NaN is "not available"; an infinite or
     * out-of-range value is refused. */
    for (int k = 0; k < 3; ++k) {
        if (!need[k]) {
            continue;
        }
        if (isnan(raw[k])) {
            if (!held_fresh(f, k, s->t_us)) {
                return MAGCAL_REJ_AUX_MISSING;
            }
            v[k] = f->e.in_last[k];
        } else if (!magcal_in_range(raw[k], lo[k], hi[k])) {
            return MAGCAL_REJ_AUX_RANGE;
        } else {
            v[k] = raw[k];
        }
    }
    /* The temperature in use moves only beyond the deadband (hysteresis). */
    if (need[0] && !isnan(raw[0]) && f->e.in_valid[0] != 0u &&
        magcal_fabs(raw[0] - f->e.in_last[0]) <= a->temp_deadband_C) {
        v[0] = f->e.in_last[0];
    }
    for (int k = 0; k < 3; ++k) {
        if (need[k] && !isnan(raw[k])) {
            f->e.in_last[k] = v[k];
            f->e.in_t_us[k] = s->t_us;
            f->e.in_valid[k] = 1u;
        }
    }
    /* tau = (T - T0) / temp_scale_C, a'_j = a_j / aux_scale[j] */
    in->tau = (v[0] - f->k.temp_ref) * f->k.inv_temp_scale;
    in->a[0] = v[1] * f->k.inv_aux_scale[0];
    in->a[1] = v[2] * f->k.inv_aux_scale[1];
    return MAGCAL_OK;
}
