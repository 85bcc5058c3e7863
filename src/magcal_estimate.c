/* SPDX-License-Identifier: Apache-2.0 */
/* Reading and replacing the float filter's estimate: magcal_get_estimate,
 * magcal_get_covariance, magcal_get_counters, magcal_get_adapt, magcal_apply, magcal_load,
 * magcal_load_covariance. */
#include <stddef.h>
#include <string.h>

#include "magcal_adapt_int.h"
#include "magcal_float.h"

/* MAGCAL_TERM_* bits of the enabled terms whose every sigma (normalised,
 * sig) is below MAGCAL_TERM_DETERMINED times its initial sigma. */
static uint8_t terms_determined(const magcal_filter_t *f, const magcal_real_t *sig)
{
    const magcal_layout_t *l = &f->k.lay;
    const magcal_real_t frac = (magcal_real_t)MAGCAL_TERM_DETERMINED;
    unsigned bits = 0u;
    for (int k = 0; k < MAGCAL_TERM_KINDS; ++k) {
        if ((l->terms & MAGCAL_TERM_BIT(k)) == 0u) {
            continue;
        }
        const magcal_real_t lim = frac * magcal_term_sigma(&f->cfg, k);
        int all = 1;
        for (int i = 0; i < MAGCAL_TERM_N; ++i) {
            all = all && sig[(int)l->first[k] + i] < lim;
        }
        if (all) {
            bits |= MAGCAL_TERM_BIT(k);
        }
    }
    return (uint8_t)bits;
}

magcal_status_t magcal_get_estimate(const magcal_filter_t *filt, magcal_estimate_t *est)
{
    if (filt == NULL || est == NULL) {
        return MAGCAL_ERR_NULL;
    }
    const magcal_status_t vst = magcal_filter_verify(filt);
    if (vst != MAGCAL_OK) {
        return vst;
    }
    const int n = (int)filt->k.n;
    magcal_real_t sig[MAGCAL_MAX_STATES] = {MAGCAL_R(0.0)};
    for (int i = 0; i < n; ++i) {
        const magcal_real_t v = filt->e.P[i * n + i];
        sig[i] = (v > MAGCAL_R(0.0)) ? magcal_sqrt(v) : MAGCAL_R(0.0);
    }
    magcal_calibration_t val, sd;
    const magcal_layout_t *l = &filt->k.lay;
    magcal_state_to_calibration(filt->e.x, l, &filt->cfg.aux, filt->cfg.field_norm_nT, &val);
    magcal_state_to_calibration(sig, l, &filt->cfg.aux, filt->cfg.field_norm_nT, &sd);
    memset(est, 0, sizeof(*est));
    est->model = filt->cfg.model;
    memcpy(est->bias_nT, val.bias_nT, sizeof(est->bias_nT));
    memcpy(est->D, val.D, sizeof(est->D));
    memcpy(est->K_nT, val.K_nT, sizeof(est->K_nT));
    memcpy(est->bias_sigma_nT, sd.bias_nT, sizeof(est->bias_sigma_nT));
    memcpy(est->D_sigma, sd.D, sizeof(est->D_sigma));
    memcpy(est->K_sigma_nT, sd.K_nT, sizeof(est->K_sigma_nT));
    est->converged = (magcal_estimate_converged(filt) != 0 && filt->ad.mismatch == 0u) ? 1u : 0u;
    est->terms = l->terms;
    if (magcal_has_terms(l)) {
        memcpy(est->temp_bias_nT_C, val.temp_bias_nT_C, sizeof(est->temp_bias_nT_C));
        memcpy(est->temp_bias_sigma_nT_C, sd.temp_bias_nT_C, sizeof(est->temp_bias_sigma_nT_C));
        memcpy(est->temp_D_C, val.temp_D_C, sizeof(est->temp_D_C));
        memcpy(est->temp_D_sigma_C, sd.temp_D_C, sizeof(est->temp_D_sigma_C));
        memcpy(est->aux_G_nT, val.aux_G_nT, sizeof(est->aux_G_nT));
        memcpy(est->aux_G_sigma_nT, sd.aux_G_nT, sizeof(est->aux_G_sigma_nT));
        memcpy(est->misalign_rad, val.misalign_rad, sizeof(est->misalign_rad));
        memcpy(est->misalign_sigma_rad, sd.misalign_rad, sizeof(est->misalign_sigma_rad));
        est->determined = terms_determined(filt, sig);
    }
    return MAGCAL_OK;
}

magcal_status_t magcal_get_covariance(const magcal_filter_t *filt, magcal_real_t *cov, uint32_t cov_len)
{
    if (filt == NULL || cov == NULL) {
        return MAGCAL_ERR_NULL;
    }
    const magcal_status_t vst = magcal_filter_verify(filt);
    if (vst != MAGCAL_OK) {
        return vst;
    }
    const int n = (int)filt->k.n;
    if (cov_len < (uint32_t)(n * n)) {
        return MAGCAL_ERR_ARG;
    }
    const magcal_real_t norm = filt->cfg.field_norm_nT;
    for (int i = 0; i < n; ++i) {
        for (int j = 0; j <= i; ++j) {
            const magcal_real_t v = filt->e.P[i * n + j] * magcal_state_scale(&filt->k.lay, &filt->cfg.aux, i, norm) *
                                    magcal_state_scale(&filt->k.lay, &filt->cfg.aux, j, norm);
            cov[i * n + j] = v;
            cov[j * n + i] = v;
        }
    }
    return MAGCAL_OK;
}

magcal_status_t magcal_get_counters(const magcal_filter_t *filt, magcal_counters_t *counters)
{
    if (filt == NULL || counters == NULL) {
        return MAGCAL_ERR_NULL;
    }
    /* Bookkeeping, not protected by a checksum: only the magic word. */
    if (!magcal_filter_initialised(filt)) {
        return MAGCAL_ERR_NOT_INIT;
    }
    *counters = filt->track.counters;
    return MAGCAL_OK;
}

/* b_cal of magcal_apply and magcal_apply_aux (tin NULL: T = T0, a = 0). */
static magcal_status_t apply_with(const magcal_filter_t *filt, const magcal_real_t b_raw_nT[3],
                                  const magcal_real_t duty[3], const magcal_term_in_t *tin, magcal_real_t b_cal_nT[3])
{
    const magcal_real_t zero_duty[3] = {MAGCAL_R(0.0), MAGCAL_R(0.0), MAGCAL_R(0.0)};
    const magcal_real_t *u = (duty != NULL) ? duty : zero_duty;
    for (int i = 0; i < 3; ++i) {
        if (!magcal_finite(b_raw_nT[i]) || !magcal_finite(u[i])) {
            return MAGCAL_ERR_ARG;
        }
    }
    const magcal_real_t inv = filt->k.inv_norm;
    const magcal_real_t b[3] = {b_raw_nT[0] * inv, b_raw_nT[1] * inv, b_raw_nT[2] * inv};
    magcal_real_t y[3];
    magcal_corrected_field(&filt->k.lay, filt->e.x, MAGCAL_R(1.0), b, u, tin, y);
    for (int i = 0; i < 3; ++i) {
        y[i] *= filt->cfg.field_norm_nT;
        if (!magcal_finite(y[i])) {
            return MAGCAL_ERR_ARG; /* the input is so large that the result overflows */
        }
    }
    memcpy(b_cal_nT, y, sizeof(y));
    return MAGCAL_OK;
}

magcal_status_t magcal_apply(const magcal_filter_t *filt, const magcal_real_t b_raw_nT[3], const magcal_real_t duty[3],
                             magcal_real_t b_cal_nT[3])
{
    if (filt == NULL || b_raw_nT == NULL || b_cal_nT == NULL) {
        return MAGCAL_ERR_NULL;
    }
    const magcal_status_t vst = magcal_filter_verify(filt);
    if (vst != MAGCAL_OK) {
        return vst;
    }
    return apply_with(filt, b_raw_nT, duty, NULL, b_cal_nT);
}

magcal_status_t magcal_apply_aux(const magcal_filter_t *filt, const magcal_real_t b_raw_nT[3],
                                 const magcal_real_t duty[3], magcal_real_t temp_C, const magcal_real_t aux[2],
                                 magcal_real_t b_cal_nT[3])
{
    if (filt == NULL || b_raw_nT == NULL || b_cal_nT == NULL) {
        return MAGCAL_ERR_NULL;
    }
    const magcal_status_t vst = magcal_filter_verify(filt);
    if (vst != MAGCAL_OK) {
        return vst;
    }
    if (!magcal_has_terms(&filt->k.lay)) {
        return apply_with(filt, b_raw_nT, duty, NULL, b_cal_nT);
    }
    const unsigned t = filt->k.lay.terms;
    const magcal_real_t a0 = (aux != NULL) ? aux[0] : MAGCAL_R(0.0);
    const magcal_real_t a1 = (aux != NULL) ? aux[1] : MAGCAL_R(0.0);
    /* the inputs of the enabled terms must be finite (no hold here) */
    if (((t & (MAGCAL_TERM_TEMP_BIAS | MAGCAL_TERM_TEMP_SCALE)) != 0u && !magcal_finite(temp_C)) ||
        ((t & MAGCAL_TERM_AUX1) != 0u && !magcal_finite(a0)) || ((t & MAGCAL_TERM_AUX2) != 0u && !magcal_finite(a1))) {
        return MAGCAL_ERR_ARG;
    }
    magcal_term_in_t tin = {MAGCAL_R(0.0), {MAGCAL_R(0.0), MAGCAL_R(0.0)}};
    if ((t & (MAGCAL_TERM_TEMP_BIAS | MAGCAL_TERM_TEMP_SCALE)) != 0u) {
        tin.tau = (temp_C - filt->k.temp_ref) * filt->k.inv_temp_scale;
    }
    if ((t & MAGCAL_TERM_AUX1) != 0u) {
        tin.a[0] = a0 * filt->k.inv_aux_scale[0];
    }
    if ((t & MAGCAL_TERM_AUX2) != 0u) {
        tin.a[1] = a1 * filt->k.inv_aux_scale[1];
    }
    return apply_with(filt, b_raw_nT, duty, &tin, b_cal_nT);
}

/* Normalised state of a calibration, if finite and plausible (K entries
 * the model lacks are not read). */
static int calibration_state(const magcal_filter_t *f, const magcal_calibration_t *cal, magcal_real_t *x)
{
    magcal_state_from_calibration(x, &f->k.lay, &f->cfg.aux, f->k.inv_norm, cal);
    return magcal_state_plausible(&f->cfg, &f->k.lay, f->k.inv_norm, x);
}

magcal_status_t magcal_load(magcal_filter_t *filt, const magcal_calibration_t *cal, magcal_real_t bias_sigma_nT,
                            magcal_real_t d_sigma, magcal_real_t k_sigma_nT)
{
    if (filt == NULL || cal == NULL) {
        return MAGCAL_ERR_NULL;
    }
    const magcal_status_t pst = magcal_filter_prepare(filt);
    if (pst != MAGCAL_OK) {
        return pst;
    }
    if (!magcal_sigmas_in_range(bias_sigma_nT, d_sigma, k_sigma_nT)) {
        return MAGCAL_ERR_LOAD_SIGMA;
    }
    const int n = (int)filt->k.n;
    magcal_real_t x[MAGCAL_MAX_STATES];
    if (!calibration_state(filt, cal, x)) {
        return MAGCAL_ERR_LOAD_VALUE;
    }
    memcpy(filt->e.x, x, (size_t)n * sizeof(x[0]));
    memset(filt->e.P, 0, sizeof(filt->e.P));
    for (int i = 0; i < n; ++i) {
        magcal_real_t s;
        const int g = magcal_layout_group(&filt->k.lay, i);
        if (magcal_has_terms(&filt->k.lay) && g >= MAGCAL_GROUP_TEMP_BIAS) {
            s = magcal_term_sigma(&filt->cfg, magcal_term_kind(&filt->k.lay, i)); /* the configured prior */
        } else if (g == MAGCAL_GROUP_BIAS) {
            s = bias_sigma_nT * filt->k.inv_norm;
        } else if (g == MAGCAL_GROUP_D) {
            s = d_sigma;
        } else {
            s = k_sigma_nT * filt->k.inv_norm;
        }
        filt->e.P[i * n + i] = s * s;
    }
    magcal_commit_loaded(filt);
    return MAGCAL_OK;
}

magcal_status_t magcal_load_covariance(magcal_filter_t *filt, const magcal_calibration_t *cal, const magcal_real_t *cov,
                                       uint32_t cov_len)
{
    if (filt == NULL || cal == NULL || cov == NULL) {
        return MAGCAL_ERR_NULL;
    }
    const magcal_status_t pst = magcal_filter_prepare(filt);
    if (pst != MAGCAL_OK) {
        return pst;
    }
    const int n = (int)filt->k.n;
    if (cov_len < (uint32_t)(n * n)) {
        return MAGCAL_ERR_ARG;
    }
    magcal_real_t x[MAGCAL_MAX_STATES];
    if (!calibration_state(filt, cal, x)) {
        return MAGCAL_ERR_LOAD_VALUE;
    }
    /* Normalise into the workspace and check it factorises before commit. */
    const magcal_real_t norm = filt->cfg.field_norm_nT;
    for (int pass = 0; pass < 2; ++pass) {
        magcal_real_t *dst = (pass == 0) ? filt->S : filt->e.P;
        for (int i = 0; i < n; ++i) {
            for (int j = 0; j <= i; ++j) {
                const magcal_real_t v = cov[i * n + j] / (magcal_state_scale(&filt->k.lay, &filt->cfg.aux, i, norm) *
                                                          magcal_state_scale(&filt->k.lay, &filt->cfg.aux, j, norm));
                if (!magcal_finite(v)) {
                    memset(filt->S, 0, sizeof(filt->S));
                    return MAGCAL_ERR_LOAD_SIGMA;
                }
                dst[i * n + j] = v;
                dst[j * n + i] = v;
            }
        }
        if (pass == 0 && !magcal_workspace_is_pd(filt)) {
            memset(filt->S, 0, sizeof(filt->S));
            return MAGCAL_ERR_LOAD_SIGMA;
        }
    }
    memcpy(filt->e.x, x, (size_t)n * sizeof(x[0]));
    magcal_commit_loaded(filt);
    return MAGCAL_OK;
}

magcal_status_t magcal_get_adapt(const magcal_filter_t *filt, magcal_adapt_info_t *info)
{
    if (filt == NULL || info == NULL) {
        return MAGCAL_ERR_NULL;
    }
    /* The self-check state is sealed with the estimate: verified like it. */
    const magcal_status_t vst = magcal_filter_verify(filt);
    if (vst != MAGCAL_OK) {
        return vst;
    }
    magcal_adapt_report(&filt->ad, &filt->cfg, info);
    info->lag = magcal_lag_in_use(filt);
    return MAGCAL_OK;
}
