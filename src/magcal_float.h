/* SPDX-License-Identifier: Apache-2.0 */
/* Cross-file functions of the float libraries (magcal_f32, magcal_f64):
 * the model in magcal_real_t, the configuration and sample checks the batch
 * shares with the filter, and the filter object's protection. Each block
 * names the file that defines it. Scalar helpers: magcal_real.h. */
#ifndef MAGCAL_FLOAT_H
#define MAGCAL_FLOAT_H

#include <stddef.h>
#include <string.h>

#include "magcal/magcal.h"
#include "magcal_model.h"
#include "magcal_real.h"

/* ------------------------------------------------------------------------
 * The model in magcal_real_t (src/magcal_state.c)
 * ------------------------------------------------------------------------ */

/* The configured initial estimate as a calibration. */
void magcal_initial_calibration(const magcal_config_t *c, magcal_calibration_t *cal);
/* Normalised state x (l->n entries) of a calibration in physical units (K
 * entries the model lacks and terms not enabled are not read); aux gives
 * the normalisation of the term states. */
void magcal_state_from_calibration(magcal_real_t *x, const magcal_layout_t *l, const magcal_terms_config_t *aux,
                                   magcal_real_t inv_norm, const magcal_calibration_t *cal);
/* The calibration of a normalised state (K entries the model lacks and
 * terms not enabled are 0). With x the one-sigma values instead, the
 * one-sigma calibration. */
void magcal_state_to_calibration(const magcal_real_t *x, const magcal_layout_t *l, const magcal_terms_config_t *aux,
                                 magcal_real_t norm, magcal_calibration_t *cal);
/* Physical scale of state i (physical = normalised times it): norm (nT)
 * for bias and K, 1 for D; norm / temp_scale_C for c_b, 1 / temp_scale_C
 * for c_D, norm / aux_scale[j] for G_j. */
magcal_real_t magcal_state_scale(const magcal_layout_t *l, const magcal_terms_config_t *aux, int i, magcal_real_t norm);
/* 1 if x (l->n entries) is finite and inside the plausibility bounds of cfg. */
int magcal_state_plausible(const magcal_config_t *cfg, const magcal_layout_t *l, magcal_real_t inv_norm,
                           const magcal_real_t *x);
/* The normalised inputs of the terms for one sample:
 * tau = (T - T0) / temp_scale_C, a'_j = a_j / aux_scale[j]. */
typedef struct magcal_term_in {
    magcal_real_t tau;
    magcal_real_t a[2];
} magcal_term_in_t;

/* out += the term contributions of state (or offset) v, normalised:
 * out_i += c_D,i tau B_i - c_b,i tau - G1_i a'_1 - G2_i a'_2 (linear in v,
 * so the same for a state and an offset). Only the enabled terms. */
static inline void magcal_term_field(const magcal_real_t *v, const magcal_layout_t *l, const magcal_term_in_t *in,
                                     const magcal_real_t b[3], magcal_real_t out[3])
{
    const unsigned t = l->terms;
    if ((t & MAGCAL_TERM_TEMP_BIAS) != 0u) {
        const magcal_real_t *c = &v[l->first[MAGCAL_TERMK_TEMP_BIAS]];
        for (int i = 0; i < 3; ++i) {
            out[i] -= c[i] * in->tau;
        }
    }
    if ((t & MAGCAL_TERM_TEMP_SCALE) != 0u) {
        const magcal_real_t *c = &v[l->first[MAGCAL_TERMK_TEMP_SCALE]];
        for (int i = 0; i < 3; ++i) {
            out[i] += c[i] * in->tau * b[i];
        }
    }
    if ((t & MAGCAL_TERM_AUX1) != 0u) {
        const magcal_real_t *g = &v[l->first[MAGCAL_TERMK_AUX1]];
        for (int i = 0; i < 3; ++i) {
            out[i] -= g[i] * in->a[0];
        }
    }
    if ((t & MAGCAL_TERM_AUX2) != 0u) {
        const magcal_real_t *g = &v[l->first[MAGCAL_TERMK_AUX2]];
        for (int i = 0; i < 3; ++i) {
            out[i] -= g[i] * in->a[1];
        }
    }
}

/* 1 if the build has term states and the layout enables one: the step
 * adds magcal_term_field only then (a constant 0 in a build without term
 * states, so the compiler drops that code). */
static inline int magcal_has_terms(const magcal_layout_t *l)
{
    return MAGCAL_MAX_TERM_STATES_COMPILED > 0 && l->terms != 0u;
}

/* The measurement model, described once for every variant of the float
 * step: the corrected field of the vectors p = v + i stride, i < rows,
 *   y_k = base B_k + sum_l D(p)_kl B_l - p_b,k - (K(p) u)_k  (+ the terms),
 * normalised. With base 1 and p a state it is that state's corrected field;
 * the model being linear in the state, base 0 gives the change M p for an
 * offset p (p the rows of P: the rows of P M^T). D is symmetric, stored as
 * magcal_model_d_index maps it; K is absent (9), diagonal (12) or full
 * (18). Only the structural non-zeros of M are taken, with B, u and base B
 * held across the rows. The terms (magcal_term_field) are added when tin is
 * not NULL and the layout enables one. out[k][i] receives component k of
 * row i. Inline: it runs for every sigma point and every row of P (out of
 * line it cost 4-11 % of a step on the Cortex-M4F, docs/targets.md). */
static inline void magcal_field_rows(const magcal_layout_t *l, const magcal_real_t *v, int rows, size_t stride,
                                     magcal_real_t base, const magcal_real_t b[3], const magcal_real_t u[3],
                                     const magcal_term_in_t *tin, magcal_real_t *const out[3])
{
    const int model = (int)l->model;
    const int terms = (tin != NULL) && magcal_has_terms(l);
    const magcal_real_t b0 = b[0], b1 = b[1], b2 = b[2];
    const magcal_real_t u0 = u[0], u1 = u[1], u2 = u[2];
    const magcal_real_t c0 = base * b0, c1 = base * b1, c2 = base * b2;
    for (int i = 0; i < rows; ++i) {
        const magcal_real_t *p = &v[(size_t)i * stride];
        const magcal_real_t *d = &p[MAGCAL_IDX_D];
        const magcal_real_t *k = &p[MAGCAL_IDX_K];
        /* D = [[D11, D12, D13], [D12, D22, D23], [D13, D23, D33]] */
        magcal_real_t y[3] = {c0 + d[0] * b0 + d[3] * b1 + d[4] * b2 - p[MAGCAL_IDX_B],
                              c1 + d[3] * b0 + d[1] * b1 + d[5] * b2 - p[MAGCAL_IDX_B + 1],
                              c2 + d[4] * b0 + d[5] * b1 + d[2] * b2 - p[MAGCAL_IDX_B + 2]};
        if (model == (int)MAGCAL_MODEL_12) {
            y[0] -= k[0] * u0;
            y[1] -= k[1] * u1;
            y[2] -= k[2] * u2;
        } else if (model == (int)MAGCAL_MODEL_18) {
            y[0] -= k[0] * u0 + k[1] * u1 + k[2] * u2;
            y[1] -= k[3] * u0 + k[4] * u1 + k[5] * u2;
            y[2] -= k[6] * u0 + k[7] * u1 + k[8] * u2;
        } else {
            /* model 9: no torquer terms */
        }
        if (terms) {
            magcal_term_field(p, l, tin, b, y);
        }
        out[0][i] = y[0];
        out[1][i] = y[1];
        out[2][i] = y[2];
    }
}

/* One row of magcal_field_rows into y[3]: the corrected field of the state
 * v (base 1) or the change M v for an offset v (base 0); tin NULL: without
 * the terms. */
static inline void magcal_corrected_field(const magcal_layout_t *l, const magcal_real_t *v, magcal_real_t base,
                                          const magcal_real_t b[3], const magcal_real_t u[3],
                                          const magcal_term_in_t *tin, magcal_real_t y[3])
{
    magcal_real_t *const out[3] = {&y[0], &y[1], &y[2]};
    magcal_field_rows(l, v, 1, 0u, base, b, u, tin, out);
}

/* ------------------------------------------------------------------------
 * Configuration (src/magcal_config.c)
 * ------------------------------------------------------------------------ */

/* The checks of magcal_init, shared with the batch: MAGCAL_OK or the
 * MAGCAL_ERR_CFG_* code of a bad field. */
magcal_status_t magcal_config_check(const magcal_config_t *c);
/* The normalised initial one-sigma of term kind k (MAGCAL_TERMK_*). */
magcal_real_t magcal_term_sigma(const magcal_config_t *c, int k);
/* The factor that makes the physical values of term kind k normalised
 * states: c_b temp_scale_C / norm, c_D temp_scale_C, G_j aux_scale[j] / norm
 * (src/magcal_state.c); inv_norm = 1 / field_norm_nT. */
magcal_real_t magcal_term_factor(const magcal_terms_config_t *aux, int k, magcal_real_t inv_norm);
/* src field by field into a cleared *dst (padding zero; dst may overlap src). */
void magcal_config_copy(magcal_config_t *dst, const magcal_config_t *src);
/* v finite and in [lo, hi]. */
int magcal_in_range(magcal_real_t v, magcal_real_t lo, magcal_real_t hi);
/* One-sigma values of the three groups within their documented ranges. */
int magcal_sigmas_in_range(magcal_real_t bias_nT, magcal_real_t d, magcal_real_t k_nT);
/* The documented sigma ranges (initial, loaded, convergence thresholds):
 * bias and K in nT, D dimensionless. Their normalised squares are normal
 * numbers in float32 for any field_norm_nT, so no variance over- or
 * underflows. */
#define MAGCAL_SIGMA_NT_MIN MAGCAL_R(1e-3)
#define MAGCAL_SIGMA_NT_MAX MAGCAL_R(1e7)
#define MAGCAL_D_SIGMA_MIN MAGCAL_R(1e-9)
#define MAGCAL_D_SIGMA_MAX MAGCAL_R(10.0)
/* Normalised variance range of state i (the sigma ranges, squared). Inline:
 * the time update and the covariance adjustments call it per state. The D
 * states are the block MAGCAL_IDX_D .. + MAGCAL_N_D of the layout
 * (src/magcal_model.h, group MAGCAL_GROUP_D), and c_D (MAGCAL_GROUP_TEMP_D)
 * shares their range; c_b and G share the bias range. */
static inline int magcal_d_like(const magcal_layout_t *l, int i)
{
    if (i >= MAGCAL_IDX_D && i < MAGCAL_IDX_D + MAGCAL_N_D) {
        return 1;
    }
    /* c_D (group MAGCAL_GROUP_TEMP_D) is dimensionless like D, and so is
     * the misalignment (rad) */
    return magcal_has_terms(l) &&
           (((l->terms & MAGCAL_TERM_TEMP_SCALE) != 0u && i >= (int)l->first[MAGCAL_TERMK_TEMP_SCALE] &&
             i < (int)l->first[MAGCAL_TERMK_TEMP_SCALE] + MAGCAL_TERM_N) ||
            ((l->terms & MAGCAL_TERM_MISALIGN) != 0u && i >= (int)l->first[MAGCAL_TERMK_MISALIGN]));
}
static inline void magcal_variance_range(const magcal_filter_t *f, int i, magcal_real_t *lo, magcal_real_t *hi)
{
    if (magcal_d_like(&f->k.lay, i)) {
        *lo = MAGCAL_D_SIGMA_MIN * MAGCAL_D_SIGMA_MIN;
        *hi = MAGCAL_D_SIGMA_MAX * MAGCAL_D_SIGMA_MAX;
    } else {
        const magcal_real_t a = MAGCAL_SIGMA_NT_MIN * f->k.inv_norm, b = MAGCAL_SIGMA_NT_MAX * f->k.inv_norm;
        *lo = a * a;
        *hi = b * b;
    }
}

/* Dimensions of the unscented transform: 3 (the corrected field) for
 * MAGCAL_UKF_MEASUREMENT, the state count n for MAGCAL_UKF_STATE. */
static inline int magcal_ukf_dims(uint8_t transform, int n)
{
    return (transform == MAGCAL_UKF_STATE) ? n : 3;
}

/* The constants derived from f->cfg (f->k); the caller seals them. */
void magcal_derive(magcal_filter_t *f);
/* The configured initial estimate and covariance P = diag(p0). */
void magcal_initial_estimate(magcal_filter_t *f);

/* ------------------------------------------------------------------------
 * Sample checks (src/magcal_sample.c), shared by magcal_step and the batch
 * ------------------------------------------------------------------------ */

/* MAGCAL_OK or the MAGCAL_REJ_* code of the first bad field (the term
 * inputs not included: magcal_term_inputs). model is the base model (9,
 * 12, 18; not the state count), lag the duty lag in use (0 or 1);
 * prev_duty_valid tells whether the previous sample gave a valid duty
 * (lag 1). */
magcal_status_t magcal_sample_check(const magcal_config_t *c, int model, uint8_t lag, int prev_duty_valid,
                                    const magcal_sample_t *s);
/* 1 if every duty is finite and in [-1, 1]; else 0 and *why is the reason. */
int magcal_duty_check(const magcal_real_t u[3], magcal_status_t *why);
/* Copy into u the duty that acted on sample s (zero for base model 9, the
 * previous duty prev with lag 1). */
void magcal_acting_duty(int model, uint8_t lag, const magcal_real_t prev[3], const magcal_sample_t *s,
                        magcal_real_t u[3]);
/* The duty lag in use: cfg.duty_lag, or the lag MAGCAL_LAG_AUTO chose (src/magcal_filter.c). */
uint8_t magcal_lag_in_use(const magcal_filter_t *f);
/* The normalised term inputs of sample s for the enabled terms (zero for
 * the others), a NaN input replaced by the held one if at most hold_s
 * old; the valid inputs become the held ones. MAGCAL_OK,
 * MAGCAL_REJ_AUX_MISSING or MAGCAL_REJ_AUX_RANGE (the hold then unchanged).
 * The caller seals the estimate (the hold is part of it). */
magcal_status_t magcal_term_inputs(magcal_filter_t *f, const magcal_sample_t *s, magcal_term_in_t *in);
/* No held term input (start, recovery, restore). */
void magcal_forget_inputs(magcal_filter_t *f);
/* After a sample: its duty acts on the next one (lag 1). */
void magcal_push_duty(uint8_t *prev_valid, magcal_real_t prev[3], const magcal_sample_t *s);

/* ------------------------------------------------------------------------
 * Integrity of the float filter object (src/magcal_guard.c): what each
 * checksum covers, checkpoints, the invariants of an estimate, recovery.
 * ------------------------------------------------------------------------ */

/* 1 if filt went through magcal_init (magic word within its upset margin);
 * the _claim form also repairs the word (functions that modify filt). */
int magcal_filter_initialised(const magcal_filter_t *f);
int magcal_filter_claim(magcal_filter_t *f);
/* Set the magic word (the end of magcal_init). */
void magcal_filter_mark(magcal_filter_t *f);
/* 1 if the configuration copy matches its checksum. */
int magcal_config_intact(const magcal_filter_t *f);
/* Claim the object for a change: MAGCAL_OK, MAGCAL_ERR_NOT_INIT, or
 * MAGCAL_ERR_CORRUPT_CONFIG if the configuration copy failed its checksum. */
magcal_status_t magcal_filter_open(magcal_filter_t *f);
/* Verify without changing anything (the read-only accessors): MAGCAL_OK,
 * MAGCAL_ERR_NOT_INIT, MAGCAL_ERR_CORRUPT_CONFIG, or MAGCAL_ERR_CORRUPT_STATE
 * if the derived constants (the state count above all) or the estimate
 * failed their checksum. With cfg.integrity_check 0 only the magic word and
 * the bounds of the state count are checked. */
magcal_status_t magcal_filter_verify(const magcal_filter_t *f);
/* Before a function that replaces the estimate: magcal_check (the
 * configuration must be intact; derived constants and estimate recovered),
 * or with cfg.integrity_check 0 the magic word and the state count bounds. */
magcal_status_t magcal_filter_prepare(magcal_filter_t *f);
/* The checks at the start of magcal_step: magcal_check (in full: the
 * checksums and the estimate's invariants) every MAGCAL_CONFIG_CHECK_INTERVAL
 * samples, when the state count disagrees with the configured model
 * (magcal_filter_count_intact 0: every loop and index uses it), and when
 * magcal_check_estimate fails; otherwise only that: MAGCAL_OK if the
 * estimate matches its checksum, else MAGCAL_ERR_CORRUPT_STATE (nothing
 * recovered: the full check decides). */
int magcal_filter_count_intact(const magcal_filter_t *f);
magcal_status_t magcal_check_estimate(magcal_filter_t *filt, int mirror);
/* P written out in full: its upper triangle (never read as such, not
 * sealed) from the lower one; p_block the sum of the lower triangle made on
 * the way (as for magcal_seal_state_p). magcal_check_estimate with mirror 1
 * does this as it verifies the estimate. */
void magcal_mirror_covariance(magcal_filter_t *f, uint32_t p_block[2]);
/* The stored form of cfg.integrity_check: MAGCAL_INTEGRITY_ON (all bits
 * set) if requested, so that no single flipped bit turns checking off. */
uint8_t magcal_integrity_flag(uint8_t requested);
/* Record the checksum of a block after every change of it. */
void magcal_seal_config(magcal_filter_t *f);
void magcal_seal_derived(magcal_filter_t *f);
void magcal_seal_state(magcal_filter_t *f);
/* Add the words of v to a block's Fletcher sums (s1 += w; s2 += s1, in
 * memory order), for a block summed from {0, 0} while it is written. */
static inline void magcal_sum_value(uint32_t block[2], magcal_real_t v)
{
    uint32_t w[sizeof(magcal_real_t) / sizeof(uint32_t)];
    memcpy(w, &v, sizeof(w));
    for (size_t i = 0u; i < sizeof(w) / sizeof(w[0]); ++i) {
        block[0] += w[i];
        block[1] += block[0];
    }
}
/* magcal_seal_state with the sum of the lower triangle of P made while it
 * was written (magcal_sum_value from {0, 0}, row by row; joined with
 * magcal_sum_join, src/magcal_integrity.h). */
void magcal_seal_state_p(magcal_filter_t *f, const uint32_t p_block[2]);
/* Keep the current estimate as the recovery checkpoint. */
void magcal_take_checkpoint(magcal_filter_t *f);
/* The convergence test: enough samples used, every variance below its threshold. */
int magcal_estimate_converged(const magcal_filter_t *f);
/* A loaded or restored estimate becomes the current one and the checkpoint. */
void magcal_commit_loaded(magcal_filter_t *f);
/* Factor the full symmetric matrix held in the workspace S in place: 1 if
 * its variances are within their ranges and it is positive definite. */
int magcal_workspace_is_pd(magcal_filter_t *f);

#endif /* MAGCAL_FLOAT_H */
