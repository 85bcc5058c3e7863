/* SPDX-License-Identifier: Apache-2.0 */
/* The calibration model in magcal_real_t, for the filter and the batch:
 * state <-> calibration packing, plausibility, the corrected field. The
 * layout itself is in src/magcal_model.h. */
#include <string.h>

#include "magcal_float.h"
#include "magcal_linalg.h"

/* The public term bits are the model's term kinds (bit 1 << kind). */
#if (MAGCAL_TERM_TEMP_BIAS != 0x01u) || (MAGCAL_TERM_TEMP_SCALE != 0x02u) || (MAGCAL_TERM_AUX1 != 0x04u) ||            \
    (MAGCAL_TERM_AUX2 != 0x08u) || (MAGCAL_TERMK_TEMP_BIAS != 0) || (MAGCAL_TERMK_TEMP_SCALE != 1) ||                  \
    (MAGCAL_TERMK_AUX1 != 2) || (MAGCAL_TERMK_AUX2 != 3) || (MAGCAL_TERM_MISALIGN != 0x10u) ||                         \
    (MAGCAL_TERMK_MISALIGN != 4) || (MAGCAL_MAX_TERM_STATES != (MAGCAL_TERM_KINDS - 1) * MAGCAL_TERM_N)
#error "the term bits of magcal.h and the term kinds of magcal_model.h disagree"
#endif

void magcal_initial_calibration(const magcal_config_t *c, magcal_calibration_t *cal)
{
    memset(cal, 0, sizeof(*cal));
    memcpy(cal->bias_nT, c->init_bias_nT, sizeof(cal->bias_nT));
    memcpy(cal->D, c->init_D, sizeof(cal->D));
    memcpy(cal->K_nT, c->init_K_nT, sizeof(cal->K_nT));
    memcpy(cal->temp_bias_nT_C, c->aux.init_temp_bias_nT_C, sizeof(cal->temp_bias_nT_C));
    memcpy(cal->temp_D_C, c->aux.init_temp_D_C, sizeof(cal->temp_D_C));
    memcpy(cal->aux_G_nT, c->aux.init_aux_G_nT, sizeof(cal->aux_G_nT));
    memcpy(cal->misalign_rad, c->aux.init_misalign_rad, sizeof(cal->misalign_rad));
}

/* The physical values of term kind k in a calibration (3 entries), and the
 * factor that makes them normalised states: c_b temp_scale / norm, c_D
 * temp_scale, G_j aux_scale[j] / norm. */
static magcal_real_t *term_values(magcal_calibration_t *cal, int k)
{
    switch (k) {
    case MAGCAL_TERMK_TEMP_BIAS: return cal->temp_bias_nT_C;
    case MAGCAL_TERMK_TEMP_SCALE: return cal->temp_D_C;
    case MAGCAL_TERMK_AUX1: return cal->aux_G_nT[0];
    case MAGCAL_TERMK_AUX2: return cal->aux_G_nT[1];
    default: return cal->misalign_rad;
    }
}

static const magcal_real_t *term_values_of(const magcal_calibration_t *cal, int k)
{
    switch (k) {
    case MAGCAL_TERMK_TEMP_BIAS: return cal->temp_bias_nT_C;
    case MAGCAL_TERMK_TEMP_SCALE: return cal->temp_D_C;
    case MAGCAL_TERMK_AUX1: return cal->aux_G_nT[0];
    case MAGCAL_TERMK_AUX2: return cal->aux_G_nT[1];
    default: return cal->misalign_rad;
    }
}

magcal_real_t magcal_term_factor(const magcal_terms_config_t *aux, int k, magcal_real_t inv_norm)
{
    switch (k) {
    case MAGCAL_TERMK_TEMP_BIAS: return aux->temp_scale_C * inv_norm;
    case MAGCAL_TERMK_TEMP_SCALE: return aux->temp_scale_C;
    case MAGCAL_TERMK_AUX1: return aux->aux_scale[0] * inv_norm;
    case MAGCAL_TERMK_AUX2: return aux->aux_scale[1] * inv_norm;
    default: return MAGCAL_R(1.0); /* the misalignment: rad as it is */
    }
}

void magcal_state_from_calibration(magcal_real_t *x, const magcal_layout_t *l, const magcal_terms_config_t *aux,
                                   magcal_real_t inv_norm, const magcal_calibration_t *cal)
{
    const int model = (int)l->model;
    for (int i = 0; i < MAGCAL_N_BIAS; ++i) {
        x[MAGCAL_IDX_B + i] = cal->bias_nT[i] * inv_norm;
    }
    for (int i = 0; i < MAGCAL_N_D; ++i) {
        x[MAGCAL_IDX_D + i] = cal->D[i];
    }
    for (int i = 0; i < 3; ++i) {
        for (int j = 0; j < 3; ++j) {
            const int s = magcal_model_k_slot(model, i, j);
            if (s >= 0) {
                x[s] = cal->K_nT[i][j] * inv_norm;
            }
        }
    }
    if (!magcal_has_terms(l)) {
        return;
    }
    for (int k = 0; k < MAGCAL_TERM_KINDS; ++k) {
        if ((l->terms & MAGCAL_TERM_BIT(k)) != 0u) {
            const magcal_real_t *v = term_values_of(cal, k);
            const magcal_real_t f = magcal_term_factor(aux, k, inv_norm);
            for (int i = 0; i < MAGCAL_TERM_N; ++i) {
                x[(int)l->first[k] + i] = v[i] * f;
            }
        }
    }
}

void magcal_state_to_calibration(const magcal_real_t *x, const magcal_layout_t *l, const magcal_terms_config_t *aux,
                                 magcal_real_t norm, magcal_calibration_t *cal)
{
    const int model = (int)l->model;
    memset(cal, 0, sizeof(*cal));
    for (int i = 0; i < MAGCAL_N_BIAS; ++i) {
        cal->bias_nT[i] = x[MAGCAL_IDX_B + i] * norm;
    }
    for (int i = 0; i < MAGCAL_N_D; ++i) {
        cal->D[i] = x[MAGCAL_IDX_D + i];
    }
    for (int i = 0; i < 3; ++i) {
        for (int j = 0; j < 3; ++j) {
            const int s = magcal_model_k_slot(model, i, j);
            if (s >= 0) {
                cal->K_nT[i][j] = x[s] * norm;
            }
        }
    }
    if (!magcal_has_terms(l)) {
        return;
    }
    for (int k = 0; k < MAGCAL_TERM_KINDS; ++k) {
        if ((l->terms & MAGCAL_TERM_BIT(k)) != 0u) {
            magcal_real_t *v = term_values(cal, k);
            /* divided by the normalisation factor (norm in place of 1 / norm) */
            const magcal_real_t f = magcal_term_factor(aux, k, MAGCAL_R(1.0) / norm);
            for (int i = 0; i < MAGCAL_TERM_N; ++i) {
                v[i] = x[(int)l->first[k] + i] / f;
            }
        }
    }
}

magcal_real_t magcal_state_scale(const magcal_layout_t *l, const magcal_terms_config_t *aux, int i, magcal_real_t norm)
{
    if (i < (int)l->model || !magcal_has_terms(l)) {
        return (magcal_model_group(i) == MAGCAL_GROUP_D) ? MAGCAL_R(1.0) : norm;
    }
    for (int k = 0; k < MAGCAL_TERM_KINDS; ++k) {
        const int f = (int)l->first[k];
        if ((l->terms & MAGCAL_TERM_BIT(k)) != 0u && i >= f && i < f + MAGCAL_TERM_N) {
            return MAGCAL_R(1.0) / magcal_term_factor(aux, k, MAGCAL_R(1.0) / norm);
        }
    }
    return norm;
}

/* 1 if the 3 states of term kind k are within +/- lim (physical units). */
static int term_in_bounds(const magcal_config_t *cfg, const magcal_layout_t *l, magcal_real_t inv_norm,
                          const magcal_real_t *x, int k)
{
    if ((l->terms & MAGCAL_TERM_BIT(k)) == 0u) {
        return 1;
    }
    const magcal_real_t lim = (k == MAGCAL_TERMK_TEMP_BIAS)    ? cfg->aux.max_temp_bias_nT_C
                              : (k == MAGCAL_TERMK_TEMP_SCALE) ? cfg->aux.max_temp_D_C
                              : (k == MAGCAL_TERMK_MISALIGN)   ? cfg->aux.max_misalign_rad
                                                               : cfg->aux.max_aux_G_nT;
    const magcal_real_t max = lim * magcal_term_factor(&cfg->aux, k, inv_norm);
    for (int i = 0; i < MAGCAL_TERM_N; ++i) {
        if (magcal_fabs(x[(int)l->first[k] + i]) > max) {
            return 0;
        }
    }
    return 1;
}

/* Plausibility: |b_i| <= max_bias, every eigenvalue of I + D in
 * [eig_min, eig_max], |K_ij| <= max_k, each term within its bound. The
 * eigenvalue condition is (I + D - eig_min I) > 0 and
 * (eig_max I - I - D) > 0 (positive definite). */
int magcal_state_plausible(const magcal_config_t *cfg, const magcal_layout_t *l, magcal_real_t inv_norm,
                           const magcal_real_t *x)
{
    const int n = (int)l->n;
    const magcal_real_t max_b = cfg->max_bias_nT * inv_norm;
    const magcal_real_t max_k = cfg->max_k_nT * inv_norm;
    for (int i = 0; i < n; ++i) {
        if (!magcal_finite(x[i])) {
            return 0;
        }
    }
    for (int i = 0; i < MAGCAL_N_BIAS; ++i) {
        if (magcal_fabs(x[MAGCAL_IDX_B + i]) > max_b) {
            return 0;
        }
    }
    for (int i = MAGCAL_IDX_K; i < (int)l->model; ++i) {
        if (magcal_fabs(x[i]) > max_k) {
            return 0;
        }
    }
    if (magcal_has_terms(l)) {
        for (int k = 0; k < MAGCAL_TERM_KINDS; ++k) {
            if (!term_in_bounds(cfg, l, inv_norm, x, k)) {
                return 0;
            }
        }
    }
    const magcal_real_t *d = &x[MAGCAL_IDX_D];
    magcal_real_t lo[6], hi[6];
    for (int i = 0; i < 3; ++i) {
        lo[i] = MAGCAL_R(1.0) + d[i] - cfg->eig_min;
        hi[i] = cfg->eig_max - MAGCAL_R(1.0) - d[i];
    }
    for (int i = 3; i < 6; ++i) {
        lo[i] = d[i];
        hi[i] = -d[i];
    }
    return magcal_la_sym3_is_pd(lo) && magcal_la_sym3_is_pd(hi);
}
