/* SPDX-License-Identifier: Apache-2.0 */
/* The calibration model in magcal_real_t, for the filter and the batch:
 * state <-> calibration packing, plausibility, the corrected field. The
 * layout itself is in src/magcal_model.h. */
#include <string.h>

#include "magcal_float.h"
#include "magcal_linalg.h"

void magcal_initial_calibration(const magcal_config_t *c, magcal_calibration_t *cal)
{
    memcpy(cal->bias_nT, c->init_bias_nT, sizeof(cal->bias_nT));
    memcpy(cal->D, c->init_D, sizeof(cal->D));
    memcpy(cal->K_nT, c->init_K_nT, sizeof(cal->K_nT));
}

void magcal_state_from_calibration(magcal_real_t *x, int n, magcal_real_t inv_norm, const magcal_calibration_t *cal)
{
    for (int i = 0; i < MAGCAL_N_BIAS; ++i) {
        x[MAGCAL_IDX_B + i] = cal->bias_nT[i] * inv_norm;
    }
    for (int i = 0; i < MAGCAL_N_D; ++i) {
        x[MAGCAL_IDX_D + i] = cal->D[i];
    }
    for (int i = 0; i < 3; ++i) {
        for (int j = 0; j < 3; ++j) {
            const int s = magcal_model_k_slot(n, i, j);
            if (s >= 0) {
                x[s] = cal->K_nT[i][j] * inv_norm;
            }
        }
    }
}

void magcal_state_to_calibration(const magcal_real_t *x, int n, magcal_real_t norm, magcal_calibration_t *cal)
{
    memset(cal, 0, sizeof(*cal));
    for (int i = 0; i < MAGCAL_N_BIAS; ++i) {
        cal->bias_nT[i] = x[MAGCAL_IDX_B + i] * norm;
    }
    for (int i = 0; i < MAGCAL_N_D; ++i) {
        cal->D[i] = x[MAGCAL_IDX_D + i];
    }
    for (int i = 0; i < 3; ++i) {
        for (int j = 0; j < 3; ++j) {
            const int s = magcal_model_k_slot(n, i, j);
            if (s >= 0) {
                cal->K_nT[i][j] = x[s] * norm;
            }
        }
    }
}

magcal_real_t magcal_state_scale(int i, magcal_real_t norm)
{
    return (magcal_model_group(i) == MAGCAL_GROUP_D) ? MAGCAL_R(1.0) : norm;
}

/* Plausibility: |b_i| <= max_bias, every eigenvalue of I + D in
 * [eig_min, eig_max], |K_ij| <= max_k. The eigenvalue condition is
 * (I + D - eig_min I) > 0 and (eig_max I - I - D) > 0 (positive definite). */
int magcal_state_plausible(const magcal_config_t *cfg, magcal_real_t inv_norm, const magcal_real_t *x, int n)
{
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
    for (int i = MAGCAL_IDX_K; i < n; ++i) {
        if (magcal_fabs(x[i]) > max_k) {
            return 0;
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
