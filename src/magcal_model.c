/* SPDX-License-Identifier: Apache-2.0 */
/* The model's layout maps and the per-step bookkeeping shared by the float
 * and fixed-point filters (src/magcal_model.h). Integer only. */
#include "magcal_model.h"

#include <string.h>

/* D = [[D11, D12, D13], [D12, D22, D23], [D13, D23, D33]] */
const uint8_t magcal_model_d_index[3][3] = {{0u, 3u, 4u}, {3u, 1u, 5u}, {4u, 5u, 2u}};

int magcal_model_valid(magcal_model_t m, int max_states)
{
    return (m == MAGCAL_MODEL_9 || m == MAGCAL_MODEL_12 || m == MAGCAL_MODEL_18) && (int)m <= max_states;
}

int magcal_model_group(int i)
{
    if (i < MAGCAL_IDX_D) {
        return MAGCAL_GROUP_BIAS;
    }
    if (i < MAGCAL_IDX_K) {
        return MAGCAL_GROUP_D;
    }
    return MAGCAL_GROUP_K;
}

int magcal_model_k_slot(int model, int row, int col)
{
    if (model == (int)MAGCAL_MODEL_18) {
        return MAGCAL_IDX_K + 3 * row + col;
    }
    if (model == (int)MAGCAL_MODEL_12 && row == col) {
        return MAGCAL_IDX_K + row;
    }
    return -1;
}

magcal_duty_source_t magcal_model_duty_source(int model, uint8_t duty_lag)
{
    if (model <= (int)MAGCAL_MODEL_9) {
        return MAGCAL_DUTY_NONE;
    }
    return (duty_lag != 0u) ? MAGCAL_DUTY_PREVIOUS : MAGCAL_DUTY_SAMPLE;
}

int magcal_terms_states(unsigned terms)
{
    int count = 0;
    for (int k = 0; k < MAGCAL_TERM_KINDS; ++k) {
        if ((terms & MAGCAL_TERM_BIT(k)) != 0u) {
            count += MAGCAL_TERM_N;
        }
    }
    return count;
}

int magcal_layout_make(magcal_layout_t *l, magcal_model_t model, unsigned terms, int max_states)
{
    memset(l, 0, sizeof(*l));
    l->model = (uint8_t)model;
    l->n = (uint8_t)model;
    if (!magcal_model_valid(model, max_states)) {
        return 0;
    }
    if ((terms & ~MAGCAL_TERM_BITS_ALL) != 0u || (int)model + magcal_terms_states(terms) > max_states) {
        return 0;
    }
    int next = (int)model;
    for (int k = 0; k < MAGCAL_TERM_KINDS; ++k) {
        if ((terms & MAGCAL_TERM_BIT(k)) != 0u) {
            l->first[k] = (uint8_t)next;
            next += MAGCAL_TERM_N;
        }
    }
    l->terms = (uint8_t)terms;
    l->n = (uint8_t)next;
    return 1;
}

int magcal_layout_valid(const magcal_layout_t *l, int max_states)
{
    magcal_layout_t want;
    if (!magcal_layout_make(&want, (magcal_model_t)l->model, l->terms, max_states)) {
        return 0;
    }
    int same = want.n == l->n && want.reserved == l->reserved;
    for (int k = 0; k < MAGCAL_TERM_KINDS; ++k) {
        same = same && want.first[k] == l->first[k];
    }
    return same;
}

int magcal_term_kind(const magcal_layout_t *l, int i)
{
    int kind = -1;
    for (int k = 0; k < MAGCAL_TERM_KINDS; ++k) {
        const int f = (int)l->first[k];
        if ((l->terms & MAGCAL_TERM_BIT(k)) != 0u && i >= f && i < f + MAGCAL_TERM_N) {
            kind = k;
        }
    }
    return kind;
}

int magcal_layout_group(const magcal_layout_t *l, int i)
{
    if (i < (int)l->model) {
        return magcal_model_group(i);
    }
    /* the group of each term kind's states */
    static const uint8_t term_group[MAGCAL_TERM_KINDS] = {MAGCAL_GROUP_TEMP_BIAS, MAGCAL_GROUP_TEMP_D, MAGCAL_GROUP_AUX,
                                                          MAGCAL_GROUP_AUX, MAGCAL_GROUP_MISALIGN};
    const int kind = magcal_term_kind(l, i);
    return (kind >= 0) ? (int)term_group[kind] : MAGCAL_GROUP_AUX;
}

int magcal_model_cal_valid(magcal_status_t st)
{
    return st == MAGCAL_OK || st == MAGCAL_REJ_OUTLIER || st == MAGCAL_REJ_BOUNDS || st == MAGCAL_REJ_COVARIANCE;
}

void magcal_track_start(magcal_track_t *t)
{
    memset(t, 0, sizeof(*t));
}

magcal_status_t magcal_track_check_time(const magcal_track_t *t, int64_t t_us, int64_t max_gap_us, uint64_t *dt_us)
{
    *dt_us = 0u;
    if (!t->have_time) {
        return MAGCAL_OK;
    }
    if (t_us <= t->t_prev_us) {
        return MAGCAL_REJ_TIME_NOT_INCREASING;
    }
    /* Unsigned: the difference of two int64 may not fit in an int64. */
    const uint64_t d = (uint64_t)t_us - (uint64_t)t->t_prev_us;
    if (d > (uint64_t)max_gap_us) {
        return MAGCAL_REJ_TIME_JUMP;
    }
    *dt_us = d;
    return MAGCAL_OK;
}

void magcal_track_clock(magcal_track_t *t, int64_t t_us, magcal_status_t time_st, magcal_status_t sample_st)
{
    if (time_st != MAGCAL_OK) {
        t->t_prev_us = t_us;
    } else if (sample_st == MAGCAL_OK || !t->have_time) {
        t->t_prev_us = t_us;
        t->have_time = 1u;
    }
}

int magcal_track_tally(magcal_track_t *t, magcal_status_t st, uint32_t divergence_rejects)
{
    if (st == MAGCAL_OK) {
        t->counters.used++;
        t->reject_run = 0u;
        return 0;
    }
    const int idx = magcal_reject_index(st);
    if (idx >= 0) {
        t->counters.rejected[idx]++;
    }
    /* A long run of outliers means the model no longer matches (e.g. a bias
     * step beyond the gate): widen the covariance. Bounds rejections do not
     * count: widening would only push the estimate further against the
     * bounds. */
    if (st != MAGCAL_REJ_OUTLIER) {
        return 0;
    }
    t->reject_run++;
    if (t->reject_run < divergence_rejects) {
        return 0;
    }
    t->reject_run = 0u;
    t->counters.inflations++;
    return 1;
}

int magcal_track_checkpoint_due(const magcal_track_t *t, magcal_status_t st)
{
    return st == MAGCAL_OK && t->counters.used % MAGCAL_CHECKPOINT_INTERVAL == 0u;
}

int magcal_track_enough_used(const magcal_track_t *t, uint32_t conv_min_used)
{
    return t->counters.used >= conv_min_used;
}
