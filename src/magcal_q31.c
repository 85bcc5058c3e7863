/* SPDX-License-Identifier: Apache-2.0 */
/* Fixed-point build of the attitude-independent UKF (see magcal_q31.h for
 * the behaviour and docs/fixed-point.md for the ranges). Integer only.
 *
 * Formats used below (normalised = divided by field_norm_nT):
 *   fields, state x, sigma-point offsets, dz, innovation: Q28 (|v| < 8)
 *   scaled Cholesky factor L (covariance of x_i / s0_i):  Q31 (|v| <= 1)
 *   innovation variance Pzz, noise variances:            Q48 in int64
 *   normalised innovation nu / sigma_z:                  Q24 (|v| < 128) */
#include "magcal/magcal_q31.h"

#include <stddef.h>
#include <string.h>

#include "magcal_integrity.h"
#include "magcal_model.h"
#include "magcal_persist.h"
#include "magcal_q31_math.h"

#define Q31_MAGIC 0x4D435131u /* "MCQ1" */

/* State layout: src/magcal_model.h. */
#define IDX_B MAGCAL_IDX_B
#define IDX_D MAGCAL_IDX_D
#define IDX_K MAGCAL_IDX_K
#define N_BIAS MAGCAL_N_BIAS
#define N_D MAGCAL_N_D
#define NMAX MAGCAL_Q31_MAX_STATES

#define Q16_ONE 65536
#define Q28_SHIFT 28
#define Q30_SHIFT 30
#define Q31_SHIFT 31
#define Q8_FROM_Q28 20 /* nT Q8 = x_q28 * N / 2^20 */
#define DUTY_Q15_TO_Q28 13
#define DUTY_Q15_SHIFT 15
#define CONV_SHIFT 20 /* fractional bits of the input conversion gains */
#define US_PER_S MAGCAL_US_PER_S
#define POW5_6 15625      /* 10^6 = 2^6 5^6 */
#define POW5_12 244140625 /* 10^12 = 2^12 5^12 */

/* Defaults (see magcal_q31_config_t): the physical defaults of
 * src/magcal_model.h in this filter's units. */
#define Q30_RATIO(num, den) ((uint32_t)((((uint64_t)(num) << 30) + (uint64_t)(den) / 2u) / (uint64_t)(den)))
#define MICRO_RATIO(num, den) ((uint32_t)((uint64_t)(num)*1000000u / (uint64_t)(den)))
#define PICO_RATIO(num, den) ((uint32_t)((uint64_t)(num)*1000000000000u / (uint64_t)(den)))
#define DEF_LSB_Q16 65536u /* 1 nT per count: the range in counts is the range in nT */
#define DEF_FIELD_NORM_NT ((uint32_t)MAGCAL_DEF_FIELD_NORM_NT)
#define DEF_NOISE_NT ((uint32_t)MAGCAL_DEF_SENSOR_NOISE_NT)
#define DEF_REF_SIGMA_NT ((uint32_t)MAGCAL_DEF_REF_SIGMA_NT)
#define DEF_BIAS_RW_U MICRO_RATIO(MAGCAL_DEF_BIAS_RW_NUM, MAGCAL_DEF_BIAS_RW_DEN)
#define DEF_D_RW_P PICO_RATIO(MAGCAL_DEF_D_RW_NUM, MAGCAL_DEF_D_RW_DEN)
#define DEF_K_RW_U MICRO_RATIO(MAGCAL_DEF_K_RW_NUM, MAGCAL_DEF_K_RW_DEN)
#define DEF_GATE_Q16 ((uint32_t)MAGCAL_DEF_GATE_NIS * 65536u)
#define DEF_INIT_BIAS_SIGMA_NT ((uint32_t)MAGCAL_DEF_INIT_BIAS_SIGMA_NT)
#define DEF_INIT_D_SIGMA_Q30 Q30_RATIO(MAGCAL_DEF_INIT_D_SIGMA_NUM, MAGCAL_DEF_INIT_D_SIGMA_DEN)
#define DEF_INIT_K_SIGMA_NT ((uint32_t)MAGCAL_DEF_INIT_K_SIGMA_NT)
#define DEF_MAX_BIAS_NT ((uint32_t)MAGCAL_DEF_MAX_BIAS_NT)
#define DEF_EIG_MIN_Q30 Q30_RATIO(MAGCAL_DEF_EIG_MIN_NUM, MAGCAL_DEF_EIG_MIN_DEN)
#define DEF_EIG_MAX_Q30 Q30_RATIO(MAGCAL_DEF_EIG_MAX, 1)
#define DEF_MAX_K_NT ((uint32_t)MAGCAL_DEF_MAX_K_NT)
#define DEF_RANGE_COUNTS ((uint32_t)MAGCAL_DEF_SENSOR_RANGE_NT)
#define DEF_HREF_MIN_NT ((uint32_t)MAGCAL_DEF_HREF_MIN_NT)
#define DEF_HREF_MAX_NT ((uint32_t)MAGCAL_DEF_HREF_MAX_NT)
#define DEF_MAX_GAP_S ((uint32_t)MAGCAL_DEF_MAX_GAP_S)
#define DEF_CONV_BIAS_NT ((uint32_t)MAGCAL_DEF_CONV_BIAS_SIGMA_NT)
#define DEF_CONV_D_Q30 Q30_RATIO(MAGCAL_DEF_CONV_D_SIGMA_NUM, MAGCAL_DEF_CONV_D_SIGMA_DEN)
#define DEF_CONV_K_NT ((uint32_t)MAGCAL_DEF_CONV_K_SIGMA_NT)
#define DEF_CONV_MIN_USED MAGCAL_DEF_CONV_MIN_USED
#define DEF_DIV_REJECTS MAGCAL_DEF_DIVERGENCE_REJECTS
#define DEF_DIV_INFLATION ((uint32_t)MAGCAL_DEF_DIVERGENCE_INFLATION)
/* Self-checks: the float filter's defaults (src/magcal_adapt.c), plus the
 * stuck-reading run and the mean-NIS limit that stand in for the noise
 * adaptation the fixed-point filter does not have. */
#define DEF_SPIKE_THRESHOLD_Q16 (5u * 65536u)
#define DEF_STUCK_RUN 10u
#define DEF_JUMP_WINDOW 30u
#define DEF_JUMP_THRESHOLD_Q16 (40u * 65536u)
#define DEF_FIT_WINDOW 500u
#define DEF_FIT_AUTOCORR_Q16 32768u /* 0.5 */
#define DEF_FIT_NIS_Q16 (3u * 65536u)
#define DEF_FIT_LAG_LLR_Q16 (25u * 65536u)
#define DEF_NOISE_WINDOW 300u
#define DEF_NOISE_SCALE_MIN_Q16 32768u         /* 0.5 */
#define DEF_NOISE_SCALE_MAX_Q16 (10u * 65536u) /* 10 */
#define DEF_DRIFT_WINDOW 1800u
#define DEF_DRIFT_RW_MAX 100u

/* Validation limits. */
#define LIM_LSB_Q16_MAX (1000u * 65536u)
#define LIM_NORM_MIN ((uint32_t)MAGCAL_LIM_FIELD_NORM_MIN_NT)
#define LIM_NORM_MAX ((uint32_t)MAGCAL_LIM_FIELD_NORM_MAX_NT)
#define LIM_NOISE_MAX ((uint32_t)MAGCAL_LIM_NOISE_MAX_NT)
#define LIM_REL_MAX_Q31                                                                                                \
    ((uint32_t)((((uint64_t)MAGCAL_LIM_REF_REL_NUM << 31) + MAGCAL_LIM_REF_REL_DEN / 2) / MAGCAL_LIM_REF_REL_DEN))
#define LIM_GATE_MAX_Q16 (10000u * 65536u)
#define LIM_ALPHA_MAX_Q16 (MAGCAL_LIM_UKF_ALPHA_MAX * Q16_ONE)
#define LIM_BETA_MAX_Q16 (16 * Q16_ONE)
#define LIM_KAPPA_MAX_Q16 (64 * Q16_ONE)
#define LIM_RANGE_FIELDS 2u /* range * lsb <= 2 field_norm */
#define LIM_BOUND_FIELDS 4u /* bias, K, href bounds <= 4 field_norm */
#define LIM_GAP_MAX_S 1000000u
#define LIM_INFLATION_MAX 10000u
#define LIM_ENTRY_Q28 ((int32_t)4 << 28) /* |entry| of I + D - eig I beyond 4: implausible */
#define LIM_SPIKE_MIN_Q16 (2u * 65536u)
#define LIM_SPIKE_MAX_Q16 (16u * 65536u) /* c^2 max(mean d3^2, floor) then fits Q48 */
#define LIM_STUCK_MIN 2u                 /* a run of 1 would refuse every reading */
#define LIM_STUCK_MAX 100000u
#define LIM_JUMP_WINDOW_MIN 4u
#define LIM_JUMP_WINDOW_MAX 256u /* the jump sums and their adjugate fit int64 (docs/fixed-point.md) */
#define LIM_JUMP_THRESHOLD_MAX_Q16 (10000u * 65536u)
#define LIM_FIT_WINDOW_MAX 100000u
#define LIM_FIT_NIS_MAX_Q16 (9u * 65536u) /* the clipped NIS cannot exceed 9 */
#define LIM_NOISE_WINDOW_MAX 100000u
#define LIM_NOISE_SCALE_MAX_Q16 (100u * 65536u)
#define LIM_DRIFT_WINDOW_MIN 16u
#define LIM_DRIFT_WINDOW_MAX 65536u /* the drift means keep Q24 resolution (magcal_q31.h) */
#define LIM_DRIFT_RW_MAX 10000u

#define UKF_DIMS 3 /* the unscented transform's dimensions: the corrected field (update) */
#define WORD_BITS 32
#define WORD_MASK 0xFFFFFFFFu
#define RANK1_MANT_BITS 29 /* bits of the rotation coefficients in chol_rank1 */
#define MAX_STEP_HALVINGS 4
/* sqrt(2 s - s^2) for s = 1, 1/2, ..., 1/16, Q31: the downdate of a shortened step */
static const int32_t k_short_sqrt_q31[MAX_STEP_HALVINGS + 1] = {2147483647, 1859775393, 1420470954, 1039636118,
                                                                747266183};

#define PXZ_Q 43 /* cross covariance sums */
#if (Q28_SHIFT + Q31_SHIFT - PXZ_Q) != MAGCAL_Q31_HALF_BITS
#error "the gain sums round each Q59 product by 16 bits (magcal_q31_acc_mac_r16)"
#endif
#define NU_Q 24              /* normalised innovation */
#define MIN_FIELD_Q28 268435 /* 1e-3 normalised */
#define MAX_FIELD_Q28 ((int32_t)MAGCAL_Q31_MAX_FIELD_NORMALISED << 28)
#define MAX_PZZ_Q48 ((int64_t)1 << 54) /* Pzz < 64: sigma_z fits Q28 */

/* Self-checks (the float filter's, src/magcal_adapt.c; docs/adaptive.md).
 * A raw magnitude below href_min / NEAR_ZERO_PER is a sensor reading zero. */
#define NEAR_ZERO_PER 1000
/* The third difference of white noise has 20 sigma^2 per axis. */
#define D3_NOISE_GAIN 20u
/* Its running mean square forgets with 1 - 2^-D3_WINDOW_SHIFT (128
 * samples; the float filter's 100, as a shift). */
#define D3_WINDOW_SHIFT 7
/* Spacing changes above 1/DT_TOLERANCE_PER restart the reading history. */
#define DT_TOLERANCE_PER 100
/* Deviations are clamped at 4 field norms (Q28) before squaring: three
 * squares then fit Q56 in an int64. */
#define DEV_CLAMP_Q28 ((int64_t)1 << 30)
/* Innovations enter the jump test clipped at 4 sigma, the fit statistics
 * at 3 sigma (Q24). */
#define JUMP_CLIP_Q24 ((int32_t)4 << NU_Q)
#define FIT_CLIP_Q24 ((int32_t)3 << NU_Q)
/* A term of the lag log-likelihood ratio is clipped at 16 (4 sigma squared, Q24). */
#define LLR_CLIP_Q24 ((int64_t)16 << NU_Q)
/* The fit statistics say nothing before this many armed innovations. */
#define FIT_MIN_SAMPLES 300u
/* A jump estimate is clamped at 4096 innovation sigmas (Q16), its
 * determinant must exceed 1/1024 (Q16): below, A is too close to singular
 * for its Q16 entries. */
#define JUMP_D_MAX_Q16 ((int64_t)1 << 28)
#define JUMP_DET_MIN_Q16 64
#define HAVE_FIT_PREV 0x1u
#define DRIFT_SEEN 0x2u
#define HAVE_BIAS_PREV 0x4u
/* Drift test: the jump test's statistic over drift_window innovations,
 * its sums kept as means in Q24. The bias random walk grows by
 * 1/600 per innovation above DRIFT_UP_T and decays ten
 * times slower below DRIFT_DOWN_T (the float filter's rule); at its limit,
 * above DRIFT_MISFIT_T (chi-square, 3 dof: clean logs stay near 3), the
 * drift is a misfit. */
#define DRIFT_UP_T 10
#define DRIFT_DOWN_T 3
#define DRIFT_MISFIT_T 25
#define DRIFT_GROW_Q31 3579139 /* 1/600, Q31 */
#define DRIFT_DECAY_Q31 357914 /* 1/6000, Q31 */
/* The reported drift rate is averaged over this many drift windows. */
#define DRIFT_RATE_WINDOWS 2u
#define US_PER_H 3600000000LL
/* Noise scale: E min(|x|, 3) = 0.7971 for x ~ N(0, 1); its inverse in Q30
 * (2^30 / 0.7971). The averaging window grows from NOISE_FIRST_WINDOW to
 * noise_window. */
#define NOISE_CLIP_Q24 ((int32_t)3 << NU_Q)
#define NOISE_INV_MEAN_Q30 1347060374
#define NOISE_FIRST_WINDOW 20u
/* The noise scale is at its limit within 2^-NOISE_AT_LIMIT_SHIFT of it
 * (the float filter's 0.999). */
#define NOISE_AT_LIMIT_SHIFT 10
#define Q24_ONE ((int32_t)1 << NU_Q)
#define DRIFT_DET_MIN_Q24 16 /* 1e-6: below, A is too close to singular for its Q24 entries */
/* After a jump the drift window starts again this many innovations later:
 * the filter is still following the jump (90 % within 120 s). */
#define DRIFT_RESTART 300u

magcal_status_t magcal_q31_config_default(magcal_q31_config_t *cfg, magcal_model_t model)
{
    if (cfg == NULL) {
        return MAGCAL_ERR_NULL;
    }
    memset(cfg, 0, sizeof(*cfg));
    cfg->model = model;
    cfg->lsb_nT_q16 = DEF_LSB_Q16;
    cfg->field_norm_nT = DEF_FIELD_NORM_NT;
    for (int i = 0; i < 3; ++i) {
        cfg->sensor_noise_nT[i] = DEF_NOISE_NT;
    }
    cfg->ref_sigma_nT = DEF_REF_SIGMA_NT;
    cfg->bias_rw_unT_sqrt_s = DEF_BIAS_RW_U;
    cfg->d_rw_p_sqrt_s = DEF_D_RW_P;
    cfg->k_rw_unT_sqrt_s = DEF_K_RW_U;
    cfg->gate_nis_q16 = DEF_GATE_Q16;
    cfg->ukf_alpha_q16 = MAGCAL_DEF_UKF_ALPHA * Q16_ONE;
    cfg->ukf_beta_q16 = MAGCAL_DEF_UKF_BETA * Q16_ONE;
    cfg->ukf_kappa_q16 = MAGCAL_DEF_UKF_KAPPA * Q16_ONE;
    cfg->init_bias_sigma_nT = DEF_INIT_BIAS_SIGMA_NT;
    cfg->init_d_sigma_q30 = DEF_INIT_D_SIGMA_Q30;
    cfg->init_k_sigma_nT = DEF_INIT_K_SIGMA_NT;
    cfg->max_bias_nT = DEF_MAX_BIAS_NT;
    cfg->eig_min_q30 = DEF_EIG_MIN_Q30;
    cfg->eig_max_q30 = DEF_EIG_MAX_Q30;
    cfg->max_k_nT = DEF_MAX_K_NT;
    cfg->sensor_range_counts = DEF_RANGE_COUNTS;
    cfg->href_min_nT = DEF_HREF_MIN_NT;
    cfg->href_max_nT = DEF_HREF_MAX_NT;
    cfg->max_gap_s = DEF_MAX_GAP_S;
    cfg->conv_bias_sigma_nT = DEF_CONV_BIAS_NT;
    cfg->conv_d_sigma_q30 = DEF_CONV_D_Q30;
    cfg->conv_k_sigma_nT = DEF_CONV_K_NT;
    cfg->conv_min_used = DEF_CONV_MIN_USED;
    cfg->divergence_rejects = DEF_DIV_REJECTS;
    cfg->divergence_inflation = DEF_DIV_INFLATION;
    cfg->spike_threshold_q16 = DEF_SPIKE_THRESHOLD_Q16;
    cfg->stuck_run = DEF_STUCK_RUN;
    cfg->jump_window = DEF_JUMP_WINDOW;
    cfg->jump_threshold_q16 = DEF_JUMP_THRESHOLD_Q16;
    cfg->fit_window = DEF_FIT_WINDOW;
    cfg->fit_autocorr_q16 = DEF_FIT_AUTOCORR_Q16;
    cfg->fit_nis_q16 = DEF_FIT_NIS_Q16;
    cfg->fit_lag_llr_q16 = DEF_FIT_LAG_LLR_Q16;
    cfg->noise_window = DEF_NOISE_WINDOW;
    cfg->noise_scale_min_q16 = DEF_NOISE_SCALE_MIN_Q16;
    cfg->noise_scale_max_q16 = DEF_NOISE_SCALE_MAX_Q16;
    cfg->drift_window = DEF_DRIFT_WINDOW;
    cfg->drift_rw_max = DEF_DRIFT_RW_MAX;
    cfg->integrity_check = 1u;
    return magcal_model_valid(model, NMAX) ? MAGCAL_OK : MAGCAL_ERR_CFG_MODEL;
}

/* ------------------------------------------------------------------------
 * Unit conversions (all saturating)
 * ------------------------------------------------------------------------ */

/* nT (integer) -> normalised Q28: v 2^28 / N */
static int32_t nt_to_q28(int64_t v_nT, uint32_t norm)
{
    return magcal_q31_sat32((v_nT * ((int64_t)1 << Q28_SHIFT)) / (int64_t)norm);
}

/* nT Q8 -> normalised Q28: v 2^20 / N = v H / 2^20 with H = 2^40 / N
 * precomputed (v <= 4 N 2^8: v H < 2^50). */
static int32_t href_to_q28(const magcal_q31_filter_t *f, uint32_t v_q8)
{
    return magcal_q31_sat32(magcal_q31_rshift64((int64_t)v_q8 * f->k.href_gain, CONV_SHIFT));
}

/* counts -> normalised Q28: c lsb_q16 2^12 / N = c G / 2^20 with
 * G = lsb_q16 2^32 / N precomputed (|c lsb| <= 2 N: |c G| < 2^50). */
static int32_t counts_to_q28(const magcal_q31_filter_t *f, int32_t c)
{
    return magcal_q31_sat32(magcal_q31_rshift64((int64_t)c * f->k.count_gain, CONV_SHIFT));
}

/* normalised Q28 -> nT Q8 */
static int32_t q28_to_nt_q8(int64_t v, uint32_t norm)
{
    return magcal_q31_sat32(magcal_q31_rshift64(v * (int64_t)norm, Q8_FROM_Q28));
}

/* a / b in Q31, saturated at just below 1 (a, b > 0). */
static int32_t ratio_q31(uint64_t a, uint64_t b)
{
    if (a >= b) {
        return INT32_MAX;
    }
    return (int32_t)((a << Q31_SHIFT) / b); /* a < b <= 2^32: no overflow */
}

/* ------------------------------------------------------------------------
 * State helpers
 * ------------------------------------------------------------------------ */

static void state_from_config(const magcal_q31_config_t *c, int32_t *x)
{
    const int n = (int)c->model;
    for (int i = 0; i < N_BIAS; ++i) {
        x[IDX_B + i] = nt_to_q28(c->init_bias_nT[i], c->field_norm_nT);
    }
    for (int i = 0; i < N_D; ++i) {
        x[IDX_D + i] = (int32_t)magcal_q31_rshift64(c->init_D_q30[i], Q30_SHIFT - Q28_SHIFT);
    }
    for (int i = 0; i < 3; ++i) {
        for (int j = 0; j < 3; ++j) {
            const int s = magcal_model_k_slot(n, i, j);
            if (s >= 0) {
                x[s] = nt_to_q28(c->init_K_nT[i][j], c->field_norm_nT);
            }
        }
    }
}

/* y = base * B + D(v) B - b(v) - K(v) u, all Q28: the corrected field for
 * the state (base 1) or its change for a state offset (base 0).
 * 0, or -1 if a component left the Q28 range. */
static int corrected_field(const int32_t *v, int n, int base, const int32_t b[3], const int32_t u[3], int32_t out[3])
{
    const int32_t *d = &v[IDX_D];
    const uint8_t(*didx)[3] = magcal_model_d_index;
    int bad = 0;
    for (int i = 0; i < 3; ++i) {
        int64_t acc = ((base ? (int64_t)b[i] : 0) - (int64_t)v[IDX_B + i]) * ((int64_t)1 << Q28_SHIFT);
        /* zero entries are skipped: a sigma-point column of the factor is
         * zero above its index (a third of the products) */
        for (int j = 0; j < 3; ++j) {
            if (d[didx[i][j]] != 0) {
                acc += magcal_q31_lmul(d[didx[i][j]], b[j]);
            }
        }
        if (n == (int)MAGCAL_MODEL_12) {
            acc -= magcal_q31_lmul(v[IDX_K + i], u[i]);
        } else if (n == (int)MAGCAL_MODEL_18) {
            for (int j = 0; j < 3; ++j) {
                if (v[IDX_K + 3 * i + j] != 0) {
                    acc -= magcal_q31_lmul(v[IDX_K + 3 * i + j], u[j]);
                }
            }
        }
        const int64_t r = magcal_q31_rshift64(acc, Q28_SHIFT);
        out[i] = magcal_q31_sat32(r);
        bad |= (r != (int64_t)out[i]);
    }
    return bad ? -1 : 0;
}

/* Leading minors of [[a, d, e], [d, b, f], [e, f, c]] (Q28 entries below 4
 * in magnitude) all > 0: a, a b - d^2 in Q56, and the determinant
 * a (b c - f^2) - d (d c - f e) + e (d f - b e) with the 2x2 cofactors
 * rounded to Q28 first (|cofactor| < 32: each product stays below 2^62). */
static int sym3_pd_q28(const int32_t m[6])
{
    const int64_t a = m[0], d = m[3], e = m[4];
    const int64_t m2 = magcal_q31_lmul(m[0], m[1]) - magcal_q31_lmul(m[3], m[3]);
    const int64_t c1 = magcal_q31_rshift64(magcal_q31_lmul(m[1], m[2]) - magcal_q31_lmul(m[5], m[5]), Q28_SHIFT);
    const int64_t c2 = magcal_q31_rshift64(magcal_q31_lmul(m[3], m[2]) - magcal_q31_lmul(m[5], m[4]), Q28_SHIFT);
    const int64_t c3 = magcal_q31_rshift64(magcal_q31_lmul(m[3], m[5]) - magcal_q31_lmul(m[1], m[4]), Q28_SHIFT);
    const int64_t m3 = a * c1 - d * c2 + e * c3;
    return a > 0 && m2 > 0 && m3 > 0;
}

/* Plausibility: |b_i| <= max_b, |K_ij| <= max_k, eigenvalues of I + D in
 * (eig_min, eig_max): I + D - eig_min I and eig_max I - I - D positive
 * definite (tested in Q28; both positive definite imply every entry below
 * eig_max - eig_min <= 4, so larger entries are implausible). */
static int state_plausible(const magcal_q31_filter_t *f, const int32_t *x)
{
    const int n = (int)f->k.n;
    for (int i = 0; i < N_BIAS; ++i) {
        if (x[IDX_B + i] > f->k.max_b_q28 || x[IDX_B + i] < -f->k.max_b_q28) {
            return 0;
        }
    }
    for (int i = IDX_K; i < n; ++i) {
        if (x[i] > f->k.max_k_q28 || x[i] < -f->k.max_k_q28) {
            return 0;
        }
    }
    const int32_t *d = &x[IDX_D];
    int32_t lo[6], hi[6];
    for (int i = 0; i < 6; ++i) {
        int64_t l = d[i], h = -(int64_t)d[i];
        if (i < 3) {
            l += ((int64_t)1 << Q28_SHIFT) - f->k.eig_min_q28;
            h += (int64_t)f->k.eig_max_q28 - ((int64_t)1 << Q28_SHIFT);
        }
        if (l >= LIM_ENTRY_Q28 || l <= -LIM_ENTRY_Q28 || h >= LIM_ENTRY_Q28 || h <= -LIM_ENTRY_Q28) {
            return 0;
        }
        lo[i] = (int32_t)l;
        hi[i] = (int32_t)h;
    }
    return sym3_pd_q28(lo) && sym3_pd_q28(hi);
}

/* P~_ii = sum_k L_ik^2 of the scaled covariance, Q58 (no overflow for 18 rows of Q31). */
static uint64_t scaled_var_q58(const magcal_q31_filter_t *f, int i)
{
    const int n = (int)f->k.n;
    uint64_t s = 0u;
    for (int k = 0; k <= i; ++k) {
        const int32_t l = f->L_q31[i * n + k];
        s += (uint64_t)magcal_q31_lmul(l, l) >> 4;
    }
    return s;
}

/* The scaled variances from the factor (after every change other than a
 * measurement downdate, which updates them itself). */
static void resync_var(magcal_q31_filter_t *f)
{
    for (int i = 0; i < (int)f->k.n; ++i) {
        f->var_q58[i] = scaled_var_q58(f, i);
    }
}

/* ------------------------------------------------------------------------
 * Configuration
 * ------------------------------------------------------------------------ */

/* The self-check settings (the float filter's MAGCAL_ERR_CFG_ADAPT_* codes;
 * the stuck-reading run is an input check of the reading, as the spike test). */
static magcal_status_t validate_checks(const magcal_q31_config_t *c)
{
    if ((c->spike_threshold_q16 != 0u &&
         (c->spike_threshold_q16 < LIM_SPIKE_MIN_Q16 || c->spike_threshold_q16 > LIM_SPIKE_MAX_Q16)) ||
        (c->stuck_run != 0u && (c->stuck_run < LIM_STUCK_MIN || c->stuck_run > LIM_STUCK_MAX))) {
        return MAGCAL_ERR_CFG_ADAPT_SPIKE;
    }
    if ((c->jump_window != 0u && (c->jump_window < LIM_JUMP_WINDOW_MIN || c->jump_window > LIM_JUMP_WINDOW_MAX)) ||
        c->jump_threshold_q16 < (uint32_t)Q16_ONE || c->jump_threshold_q16 > LIM_JUMP_THRESHOLD_MAX_Q16) {
        return MAGCAL_ERR_CFG_ADAPT_JUMP;
    }
    if (c->fit_window == 0u || c->fit_window > LIM_FIT_WINDOW_MAX || c->fit_autocorr_q16 == 0u ||
        c->fit_autocorr_q16 > (uint32_t)Q16_ONE ||
        (c->fit_nis_q16 != 0u && (c->fit_nis_q16 <= (uint32_t)Q16_ONE || c->fit_nis_q16 >= LIM_FIT_NIS_MAX_Q16)) ||
        c->fit_lag_llr_q16 < (uint32_t)Q16_ONE || c->fit_lag_llr_q16 > LIM_JUMP_THRESHOLD_MAX_Q16) {
        return MAGCAL_ERR_CFG_ADAPT_FIT;
    }
    if (c->noise_window > LIM_NOISE_WINDOW_MAX || c->noise_scale_min_q16 == 0u ||
        c->noise_scale_min_q16 > (uint32_t)Q16_ONE || c->noise_scale_max_q16 < (uint32_t)Q16_ONE ||
        c->noise_scale_max_q16 > LIM_NOISE_SCALE_MAX_Q16) {
        return MAGCAL_ERR_CFG_ADAPT_NOISE;
    }
    if ((c->drift_window != 0u && (c->drift_window < LIM_DRIFT_WINDOW_MIN || c->drift_window > LIM_DRIFT_WINDOW_MAX)) ||
        c->drift_rw_max < 1u || c->drift_rw_max > LIM_DRIFT_RW_MAX) {
        return MAGCAL_ERR_CFG_ADAPT_DRIFT;
    }
    return MAGCAL_OK;
}

static magcal_status_t validate_config(const magcal_q31_config_t *c)
{
    if (!magcal_model_valid(c->model, NMAX)) {
        return MAGCAL_ERR_CFG_MODEL;
    }
    if (c->duty_lag > MAGCAL_Q31_LAG_AUTO) {
        return MAGCAL_ERR_CFG_LAG;
    }
    if (c->field_norm_nT < LIM_NORM_MIN || c->field_norm_nT > LIM_NORM_MAX) {
        return MAGCAL_ERR_CFG_FIELD_NORM;
    }
    for (int i = 0; i < 3; ++i) {
        if (c->sensor_noise_nT[i] < 1u || c->sensor_noise_nT[i] > LIM_NOISE_MAX) {
            return MAGCAL_ERR_CFG_SENSOR_NOISE;
        }
    }
    if (c->ref_sigma_nT > LIM_NOISE_MAX || c->ref_sigma_rel_q31 > LIM_REL_MAX_Q31) {
        return MAGCAL_ERR_CFG_REF_SIGMA;
    }
    if (c->gate_nis_q16 < (uint32_t)Q16_ONE || c->gate_nis_q16 > LIM_GATE_MAX_Q16) {
        return MAGCAL_ERR_CFG_GATE;
    }
    {
        /* lambda = alpha^2 (n + kappa) - n >= 0 and
         * Wc0 = lambda / (n + lambda) + 1 - alpha^2 + beta >= 0, n = 3: the
         * transform runs in the dimensions of the corrected field (update) */
        const int64_t n16 = (int64_t)UKF_DIMS * Q16_ONE;
        if (c->ukf_alpha_q16 <= 0 || c->ukf_alpha_q16 > LIM_ALPHA_MAX_Q16 || c->ukf_beta_q16 < 0 ||
            c->ukf_beta_q16 > LIM_BETA_MAX_Q16 || c->ukf_kappa_q16 > LIM_KAPPA_MAX_Q16 ||
            (int64_t)c->ukf_kappa_q16 + n16 < Q16_ONE) {
            return MAGCAL_ERR_CFG_UKF;
        }
        const int64_t a2 = ((int64_t)c->ukf_alpha_q16 * c->ukf_alpha_q16) >> 16;
        const int64_t nl = (a2 * (n16 + c->ukf_kappa_q16)) >> 16;
        const int64_t lambda = nl - n16;
        if (lambda < 0 || nl <= 0) {
            return MAGCAL_ERR_CFG_UKF;
        }
        const int64_t wc0 = (lambda * Q16_ONE) / nl + Q16_ONE - a2 + c->ukf_beta_q16;
        if (wc0 < 0) {
            return MAGCAL_ERR_CFG_UKF;
        }
    }
    if (c->init_bias_sigma_nT < 1u || c->init_bias_sigma_nT >= c->field_norm_nT || c->init_d_sigma_q30 == 0u ||
        c->init_d_sigma_q30 >= (1u << Q30_SHIFT) || c->init_k_sigma_nT < 1u || c->init_k_sigma_nT >= c->field_norm_nT) {
        return MAGCAL_ERR_CFG_INITIAL_SIGMA;
    }
    if (c->max_bias_nT < 1u || c->max_bias_nT > LIM_BOUND_FIELDS * c->field_norm_nT || c->max_k_nT < 1u ||
        c->max_k_nT > LIM_BOUND_FIELDS * c->field_norm_nT || c->eig_min_q30 == 0u ||
        c->eig_min_q30 >= (1u << Q30_SHIFT) || c->eig_max_q30 <= (1u << Q30_SHIFT)) {
        return MAGCAL_ERR_CFG_BOUNDS;
    }
    if (c->lsb_nT_q16 == 0u || c->lsb_nT_q16 > LIM_LSB_Q16_MAX || c->sensor_range_counts == 0u ||
        (uint64_t)c->sensor_range_counts * c->lsb_nT_q16 > ((uint64_t)LIM_RANGE_FIELDS * c->field_norm_nT << 16)) {
        return MAGCAL_ERR_CFG_SENSOR_RANGE;
    }
    if (c->href_min_nT == 0u || c->href_min_nT >= c->href_max_nT ||
        c->href_max_nT > LIM_BOUND_FIELDS * c->field_norm_nT) {
        return MAGCAL_ERR_CFG_HREF_RANGE;
    }
    if (c->max_gap_s == 0u || c->max_gap_s > LIM_GAP_MAX_S) {
        return MAGCAL_ERR_CFG_TIME;
    }
    if (c->conv_bias_sigma_nT == 0u || c->conv_d_sigma_q30 == 0u || c->conv_k_sigma_nT == 0u) {
        return MAGCAL_ERR_CFG_CONVERGENCE;
    }
    if (c->divergence_rejects == 0u || c->divergence_inflation < 1u || c->divergence_inflation > LIM_INFLATION_MAX) {
        return MAGCAL_ERR_CFG_DIVERGENCE;
    }
    return validate_checks(c);
}

/* Scaled random-walk variance per second (rw / s0)^2 in Q62 from the ratio in Q31. */
static int64_t sq_q62(int32_t r_q31)
{
    return (int64_t)r_q31 * (int64_t)r_q31;
}

/* Forgetting factor 1 - 1/w of a window of w samples, Q31 (0 for w = 0). */
static int32_t forgetting_q31(uint32_t w)
{
    return (w == 0u) ? 0 : (int32_t)(((uint64_t)1 << Q31_SHIFT) - (((uint64_t)1 << Q31_SHIFT) + w / 2u) / w);
}

/* Constants derived from the configuration (validate_config keeps each in its format). */
static void derive(magcal_q31_filter_t *f)
{
    const magcal_q31_config_t *c = &f->cfg;
    const int n = (int)c->model;
    const uint32_t norm = c->field_norm_nT;
    memset(&f->k, 0, sizeof(f->k));
    f->k.n = (uint32_t)n;
    f->k.lsb_q16 = (int64_t)c->lsb_nT_q16;
    f->k.count_gain = (int64_t)((((uint64_t)c->lsb_nT_q16 << 32) + norm / 2u) / norm);
    f->k.href_gain = (int64_t)((((uint64_t)1 << 40) + norm / 2u) / norm);
    f->k.max_gap_us = (int64_t)c->max_gap_s * US_PER_S;

    /* Unscented weights of the 3 dimensions of the corrected field (update):
     * n3 + lambda = alpha^2 (n3 + kappa), gamma = sqrt(n3 + lambda),
     * Wi = 1 / (2 (n3 + lambda)), Wc0 = lambda / (n3 + lambda) + 1 - alpha^2 + beta. */
    const int64_t n16 = (int64_t)UKF_DIMS * Q16_ONE;
    const int64_t a2 = ((int64_t)c->ukf_alpha_q16 * c->ukf_alpha_q16) >> 16;
    const int64_t nl = (a2 * (n16 + c->ukf_kappa_q16)) >> 16;
    const int32_t gamma_q16 = (int32_t)magcal_q31_isqrt64((uint64_t)nl << 16);
    f->k.wi_q31 = (int32_t)(((int64_t)1 << 46) / nl);
    f->k.gamma_q16 = gamma_q16;
    f->k.wigamma_q31 = magcal_q31_mul(f->k.wi_q31, gamma_q16, 16);
    f->k.wc0_q16 = (int32_t)(((nl - n16) * Q16_ONE) / nl + Q16_ONE - a2 + c->ukf_beta_q16);

    for (int i = 0; i < n; ++i) {
        int32_t s0, rw, cv;
        if (i < IDX_D) {
            s0 = ratio_q31(c->init_bias_sigma_nT, norm);
            /* (rw 1e-6 / sigma0) in Q31 = rw 2^25 / (sigma0 5^6) */
            rw = magcal_q31_sat32(
                (int64_t)(((uint64_t)c->bias_rw_unT_sqrt_s << 25) / ((uint64_t)c->init_bias_sigma_nT * POW5_6)));
            cv = ratio_q31(c->conv_bias_sigma_nT, c->init_bias_sigma_nT);
        } else if (i < IDX_K) {
            s0 = (int32_t)(c->init_d_sigma_q30 << 1);
            /* rw 1e-12 / (sigma0_q30 / 2^30) in Q31 = t 2^19 / 5^12, t = rw 2^30 / sigma0_q30 */
            const uint64_t t = ((uint64_t)c->d_rw_p_sqrt_s << Q30_SHIFT) / c->init_d_sigma_q30;
            rw = (t >= ((uint64_t)1 << 44)) ? INT32_MAX : magcal_q31_sat32((int64_t)((t << 19) / POW5_12));
            cv = ratio_q31(c->conv_d_sigma_q30, c->init_d_sigma_q30);
        } else {
            s0 = ratio_q31(c->init_k_sigma_nT, norm);
            rw = magcal_q31_sat32(
                (int64_t)(((uint64_t)c->k_rw_unT_sqrt_s << 25) / ((uint64_t)c->init_k_sigma_nT * POW5_6)));
            cv = ratio_q31(c->conv_k_sigma_nT, c->init_k_sigma_nT);
        }
        f->k.s0_q31[i] = s0;
        f->k.qrate_q62[i] = sq_q62(rw);
        f->k.conv_var_q62[i] = sq_q62(cv);
    }
    for (int i = 0; i < 3; ++i) {
        const int64_t s = ((int64_t)c->sensor_noise_nT[i] << 24) / norm; /* sigma, Q24 */
        f->k.noise_var_q48[i] = s * s;
    }
    {
        const int64_t s = ((int64_t)c->ref_sigma_nT << 24) / norm;
        f->k.ref_var_q48 = s * s;
    }
    f->k.max_b_q28 = nt_to_q28(c->max_bias_nT, norm);
    f->k.max_k_q28 = nt_to_q28(c->max_k_nT, norm);
    f->k.eig_min_q28 = (int32_t)(c->eig_min_q30 >> 2);
    f->k.eig_max_q28 = (int32_t)(c->eig_max_q30 >> 2);
    f->k.gate_q48 = (uint64_t)c->gate_nis_q16 << 32;
    {
        /* |B| < 1e-3 href_min (the float filter's rule, src/magcal_sample.c) */
        const int64_t lim = (((int64_t)c->href_min_nT << Q28_SHIFT) / NEAR_ZERO_PER) / norm;
        f->k.near_zero_q56 = (uint64_t)(lim * lim);
    }
    f->k.d3_floor_q48 =
        (uint64_t)D3_NOISE_GAIN * (uint64_t)(f->k.noise_var_q48[0] + f->k.noise_var_q48[1] + f->k.noise_var_q48[2]);
    f->k.spike_c2_q16 = (uint32_t)(((uint64_t)c->spike_threshold_q16 * c->spike_threshold_q16) >> 16);
    f->k.jump_lambda_q31 = forgetting_q31(c->jump_window);
    f->k.fit_lambda_q31 = forgetting_q31(c->fit_window);
    f->k.jump_threshold_q16 = c->jump_threshold_q16;
    f->k.drift_inv_w_q31 = (c->drift_window == 0u) ? 0 : (int32_t)(((uint64_t)1 << Q31_SHIFT) / c->drift_window);
    f->k.drift_rate_den_s = DRIFT_RATE_WINDOWS * c->drift_window;
    f->k.bias_q_max_q24 = ((int64_t)c->drift_rw_max * c->drift_rw_max) << NU_Q;
    if (c->noise_window != 0u) {
        magcal_q31_recip_t rw;
        (void)magcal_q31_recip(c->noise_window, &rw);
        f->k.noise_inv_w_m = rw.m;
        f->k.noise_inv_w_e = rw.e;
    }
}

/* ------------------------------------------------------------------------
 * Integrity: what each checksum covers (src/magcal_integrity.c sums them)
 * ------------------------------------------------------------------------ */

/* The Fletcher sums of src/magcal_integrity.c (s1 += w, s2 += s1) over the
 * 32-bit words of a block, each assembled from its bytes little-endian (the
 * word magcal_sum_add reads on a little-endian core): magcal_sum_add reads
 * every word with memcpy, a call per word on cores without unaligned loads
 * (ARMv6-M), and the configuration, the derived constants and the
 * self-check state are verified every step. A trailing partial word is not
 * summed (as magcal_sum_add; these blocks are whole words). */
#define BYTE_BITS 8
static void sum_bytes(uint32_t sum[2], const unsigned char *p, size_t bytes)
{
    uint32_t a = sum[0], b = sum[1];
    for (size_t i = 0u; i + sizeof(uint32_t) <= bytes; i += sizeof(uint32_t)) {
        const uint32_t w = (uint32_t)p[i] | ((uint32_t)p[i + 1u] << BYTE_BITS) |
                           ((uint32_t)p[i + 2u] << (2 * BYTE_BITS)) | ((uint32_t)p[i + 3u] << (3 * BYTE_BITS));
        a += w;
        b += a;
    }
    sum[0] = a;
    sum[1] = b;
}

static void sum_cfg(const magcal_q31_filter_t *f, uint32_t out[2])
{
    magcal_sum_start(out);
    sum_bytes(out, (const unsigned char *)&f->cfg, sizeof(f->cfg));
}

static void sum_derived(const magcal_q31_filter_t *f, uint32_t out[2])
{
    magcal_sum_start(out);
    sum_bytes(out, (const unsigned char *)&f->k, sizeof(f->k));
}

/* The estimate: x[0..n), the lower triangle of L, the variances, the
 * previous duty, the self-check and adaptation state, and the time whose
 * process noise is pending (an upset there would inflate the covariance). */
/* The Fletcher sums of src/magcal_integrity.c (s1 += w, s2 += s1) over
 * int32 and uint64 arrays read by value (a uint64 as its low, then its
 * high word: the words magcal_sum_add reads on a little-endian core).
 * magcal_sum_add reads every word with memcpy, a call per word on cores
 * without unaligned loads (ARMv6-M); these arrays are aligned by type.
 * The estimate is verified and sealed every step. */
static void sum_i32(uint32_t sum[2], const int32_t *v, uint32_t count)
{
    uint32_t a = sum[0], b = sum[1];
    for (uint32_t i = 0; i < count; ++i) {
        a += (uint32_t)v[i];
        b += a;
    }
    sum[0] = a;
    sum[1] = b;
}

static void sum_u64(uint32_t sum[2], const uint64_t *v, uint32_t count)
{
    uint32_t a = sum[0], b = sum[1];
    for (uint32_t i = 0; i < count; ++i) {
        a += (uint32_t)v[i];
        b += a;
        a += (uint32_t)(v[i] >> 32);
        b += a;
    }
    sum[0] = a;
    sum[1] = b;
}

static void sum_state(const magcal_q31_filter_t *f, uint32_t out[2])
{
    const uint32_t n = f->k.n;
    magcal_sum_start(out);
    sum_i32(out, f->x_q28, n);
    for (uint32_t i = 0; i < n; ++i) {
        sum_i32(out, &f->L_q31[(size_t)i * n], i + 1u);
    }
    sum_u64(out, f->var_q58, n);
    sum_i32(out, f->prev_duty_q15, 3u);
    sum_bytes(out, (const unsigned char *)&f->ad, sizeof(f->ad));
    sum_bytes(out, (const unsigned char *)&f->pn_acc_us, sizeof(f->pn_acc_us));
}

static void sum_checkpoint(const magcal_q31_filter_t *f, uint32_t out[2])
{
    magcal_sum_block(out, &f->checkpoint, sizeof(f->checkpoint));
}

static void seal_state(magcal_q31_filter_t *f)
{
    sum_state(f, f->sum_state);
}

static int config_intact(const magcal_q31_filter_t *f)
{
    uint32_t sum[2];
    sum_cfg(f, sum);
    return magcal_sum_equal(sum, f->sum_cfg);
}

/* Claim the object for a change: MAGCAL_OK, MAGCAL_ERR_NOT_INIT or MAGCAL_ERR_CORRUPT_CONFIG. */
static magcal_status_t filter_open(magcal_q31_filter_t *f)
{
    if (!magcal_magic_repair(&f->magic, Q31_MAGIC)) {
        return MAGCAL_ERR_NOT_INIT;
    }
    return config_intact(f) ? MAGCAL_OK : MAGCAL_ERR_CORRUPT_CONFIG;
}

/* Verify without changing anything (the read-only accessors), as
 * magcal_filter_verify does for the float filter: the magic word, then
 * with checking on the configuration, the derived constants with the state
 * count, and the estimate; with checking off the state count's bounds. */
static magcal_status_t filter_verify(const magcal_q31_filter_t *f)
{
    if (!magcal_magic_ok(f->magic, Q31_MAGIC)) {
        return MAGCAL_ERR_NOT_INIT;
    }
    if (f->cfg.integrity_check == 0u) {
        return magcal_model_valid((magcal_model_t)f->k.n, NMAX) ? MAGCAL_OK : MAGCAL_ERR_CORRUPT_STATE;
    }
    if (!config_intact(f)) {
        return MAGCAL_ERR_CORRUPT_CONFIG;
    }
    uint32_t sum[2];
    sum_derived(f, sum);
    if (!magcal_sum_equal(sum, f->sum_derived) || f->k.n != (uint32_t)f->cfg.model) {
        return MAGCAL_ERR_CORRUPT_STATE;
    }
    sum_state(f, sum);
    return magcal_sum_equal(sum, f->sum_state) ? MAGCAL_OK : MAGCAL_ERR_CORRUPT_STATE;
}

/* ------------------------------------------------------------------------
 * Initialisation
 * ------------------------------------------------------------------------ */

/* The configured initial estimate; scaled covariance = identity, so L = I. */
static void initial_estimate(magcal_q31_filter_t *f)
{
    const int n = (int)f->k.n;
    memset(f->x_q28, 0, sizeof(f->x_q28));
    state_from_config(&f->cfg, f->x_q28);
    memset(f->L_q31, 0, sizeof(f->L_q31));
    for (int i = 0; i < n; ++i) {
        f->L_q31[i * n + i] = INT32_MAX;
    }
    resync_var(f);
}

/* The self-checks and the adaptation start again: noise scale and random
 * walk as configured, the lag MAGCAL_Q31_LAG_AUTO starts from 0. */
static void adapt_reset(magcal_q31_filter_t *f)
{
    memset(&f->ad, 0, sizeof(f->ad));
    f->ad.noise_scale_q24 = Q24_ONE;
    f->ad.noise_scale_p_q24 = Q24_ONE;
    f->ad.bias_q_scale_q24 = (int64_t)Q24_ONE;
    f->ad.lag = (f->cfg.duty_lag == 1u) ? (uint32_t)1u : (uint32_t)0u;
}

/* The duty lag in use: the configured one, or the one MAGCAL_Q31_LAG_AUTO chose. */
static uint8_t lag_in_use(const magcal_q31_filter_t *f)
{
    return (f->cfg.duty_lag == MAGCAL_Q31_LAG_AUTO) ? (uint8_t)(f->ad.lag & 1u) : f->cfg.duty_lag;
}

static void start(magcal_q31_filter_t *f)
{
    initial_estimate(f);
    memset(f->prev_duty_q15, 0, sizeof(f->prev_duty_q15));
    memset(&f->checkpoint, 0, sizeof(f->checkpoint));
    f->pn_acc_us = 0;
    adapt_reset(f);
    magcal_track_start(&f->track);
    seal_state(f);
}

/* The checks of magcal_q31_init beyond validate_config: the derived
 * constants fit their formats and the initial state is plausible. cfg is
 * already in f->cfg; f->k is derived (and sealed) on success. */
static magcal_status_t derive_checked(magcal_q31_filter_t *f)
{
    derive(f);
    int32_t x[NMAX] = {0};
    state_from_config(&f->cfg, x);
    if (!state_plausible(f, x)) {
        return MAGCAL_ERR_CFG_INITIAL_STATE;
    }
    sum_derived(f, f->sum_derived);
    return MAGCAL_OK;
}

magcal_status_t magcal_q31_init(magcal_q31_filter_t *filt, const magcal_q31_config_t *cfg)
{
    if (filt == NULL || cfg == NULL) {
        return MAGCAL_ERR_NULL;
    }
    /* cfg may lie inside filt: copy it out before the object is cleared. */
    magcal_q31_config_t c;
    memcpy(&c, cfg, sizeof(c));
    filt->magic = 0u;
    magcal_status_t st = validate_config(&c);
    if (st != MAGCAL_OK) {
        return st;
    }
    memset(filt, 0, sizeof(*filt));
    memcpy(&filt->cfg, &c, sizeof(filt->cfg));
    filt->cfg.integrity_check = (c.integrity_check != 0u) ? MAGCAL_INTEGRITY_ON : 0u;
    st = derive_checked(filt);
    if (st != MAGCAL_OK) {
        filt->magic = 0u;
        return st;
    }
    sum_cfg(filt, filt->sum_cfg);
    start(filt);
    filt->magic = Q31_MAGIC;
    return MAGCAL_OK;
}

magcal_status_t magcal_q31_reset(magcal_q31_filter_t *filt)
{
    if (filt == NULL) {
        return MAGCAL_ERR_NULL;
    }
    const magcal_status_t ost = filter_open(filt);
    if (ost != MAGCAL_OK) {
        return ost;
    }
    derive(filt);
    sum_derived(filt, filt->sum_derived);
    start(filt);
    return MAGCAL_OK;
}

/* ------------------------------------------------------------------------
 * Square-root covariance
 * ------------------------------------------------------------------------ */

/* Column k of a Givens rotation (the update of chol_rank1):
 *   L'_ik = (c_m L_ik + s_m v_i) / 2^e,  v'_i = (c_m v_i - s_m L_ik) / 2^e,
 * rounded (half = 2^(e-1), 0 for e = 0), four products per entry. 1 if an
 * entry of L saturates. */
static int rotate_up(int32_t *L, int32_t *v, int n, int k, int32_t cm, int32_t sm, int64_t half, int e)
{
    for (int i = k + 1; i < n; ++i) {
        const int32_t lik = L[i * n + k];
        const int32_t vi = v[i];
        const int64_t a = (magcal_q31_lmul_fast(cm, lik) + magcal_q31_lmul_fast(sm, vi) + half) >> e;
        const int64_t bb = (magcal_q31_lmul_fast(cm, vi) - magcal_q31_lmul_fast(sm, lik) + half) >> e;
        const int32_t ln = magcal_q31_sat32(a);
        L[i * n + k] = ln;
        v[i] = magcal_q31_sat32(bb);
        if ((int64_t)ln != a) {
            return 1;
        }
    }
    return 0;
}

/* Column k of a hyperbolic rotation (the downdate of chol_rank1), the same
 * rounded values as
 *   L'_ik = (c_m L_ik - s_m v_i) / 2^e,  v'_i = (c_m v_i - s_m L_ik) / 2^e
 * with two products per entry instead of four: with x = L_ik, y = v_i,
 *   x c - y s = ((x + y)(c - s) + (x - y)(c + s)) / 2,
 *   y c - x s = ((x + y)(c - s) - (x - y)(c + s)) / 2,
 * and x + y = 2 u + b, x - y = 2 w + b (u, w, b in int32, b = x xor y mod 2):
 *   x c - y s = u (c - s) + w (c + s) + b c,
 *   y c - x s = u (c - s) - w (c + s) - b s,
 * exact: |c|, |s| <= 2^29 (chol_rank1), so |c -/+ s| <= 2^30 and the two
 * products are below 2^61. 1 if an entry of L saturates. */
static int rotate_down(int32_t *L, int32_t *v, int n, int k, int32_t cm, int32_t sm, int64_t half, int e)
{
    const int32_t dm = cm - sm;
    const int32_t dp = cm + sm;
    /* the constants added to the two sums, for b = 0 and b = 1, as words */
    const uint64_t off0 = (uint64_t)half;
    const uint64_t off_a = (uint64_t)(half + cm);
    const uint64_t off_b = (uint64_t)(half - sm);
    const uint32_t o0l = (uint32_t)(off0 & WORD_MASK), o0h = (uint32_t)(off0 >> WORD_BITS);
    const uint32_t oal = (uint32_t)(off_a & WORD_MASK), oah = (uint32_t)(off_a >> WORD_BITS);
    const uint32_t obl = (uint32_t)(off_b & WORD_MASK), obh = (uint32_t)(off_b >> WORD_BITS);
    const int rs = (WORD_BITS - 1) - e; /* (hi << rs) << 1 = hi << (32 - e), also for e = 0 */
    for (int i = k + 1; i < n; ++i) {
        const int32_t x = L[i * n + k];
        const int32_t y = v[i];
        const int32_t xb = (int32_t)((uint32_t)x & 1u);
        const int32_t yb = (int32_t)((uint32_t)y & 1u);
        const int32_t u = (x >> 1) + (y >> 1) + (xb & yb);
        const int32_t w = (x >> 1) - (y >> 1) - (yb & (xb ^ 1));
        const uint64_t pu = (uint64_t)magcal_q31_lmul_fast(u, dm);
        const uint64_t pw = (uint64_t)magcal_q31_lmul_fast(w, dp);
        const uint32_t pul = (uint32_t)(pu & WORD_MASK), puh = (uint32_t)(pu >> WORD_BITS);
        const uint32_t pwl = (uint32_t)(pw & WORD_MASK), pwh = (uint32_t)(pw >> WORD_BITS);
        const int b = (xb ^ yb) != 0;
        /* A = pu + pw + off (the new L_ik before the shift), B = pu - pw + off (v_i), in words */
        uint32_t al = pul + pwl;
        uint32_t ah = puh + pwh + ((al < pul) ? 1u : 0u);
        uint32_t bl = pul - pwl;
        uint32_t bh = puh - pwh - ((pul < pwl) ? 1u : 0u);
        const uint32_t oa_l = b ? oal : o0l, oa_h = b ? oah : o0h;
        const uint32_t ob_l = b ? obl : o0l, ob_h = b ? obh : o0h;
        al += oa_l;
        ah += oa_h + ((al < oa_l) ? 1u : 0u);
        bl += ob_l;
        bh += ob_h + ((bl < ob_l) ? 1u : 0u);
        /* arithmetic shift right by e of each (hi, lo); the result fits
         * int32 iff its high word is the sign extension of its low word */
        const uint32_t ra = (al >> e) | ((ah << rs) << 1);
        const uint32_t rah = (uint32_t)((int32_t)ah >> e);
        const uint32_t rb = (bl >> e) | ((bh << rs) << 1);
        const uint32_t rbh = (uint32_t)((int32_t)bh >> e);
        const int fits = magcal_q31_words_fit(rah, ra);
        L[i * n + k] = magcal_q31_sat_words(rah, ra);
        v[i] = magcal_q31_sat_words(rbh, rb);
        if (!fits) {
            return 1;
        }
    }
    return 0;
}

/* Rank-1 update (sign +1) or downdate (-1) of the scaled factor from row
 * `first` on: L' L'^T = L L^T + sign v v^T (v is destroyed). For each k,
 *   r = sqrt(L_kk^2 + sign v_k^2),
 *   L'_ik = (L_kk L_ik + sign v_k v_i) / r,  v'_i = (L_kk v_i - v_k L_ik) / r  (i > k),
 * a Givens (update) or hyperbolic (downdate) rotation written without the
 * ratios L_kk / r, which are unbounded in a downdate. -1 if r^2 <= 0 or an
 * entry saturates: the factorisation has failed (L is then partly updated). */
static int chol_rank1(magcal_q31_filter_t *f, int32_t *v, int first, int sign)
{
    const int n = (int)f->k.n;
    int32_t *L = f->L_q31;
    for (int k = first; k < n; ++k) {
        const int64_t lkk = L[k * n + k];
        const int64_t vk = v[k];
        const int64_t vk2 = magcal_q31_lmul((int32_t)vk, (int32_t)vk);
        const int64_t r2 = magcal_q31_lmul((int32_t)lkk, (int32_t)lkk) + ((sign > 0) ? vk2 : -vk2);
        if (r2 <= 0) {
            return -1;
        }
        const uint32_t r = magcal_q31_isqrt64((uint64_t)r2);
        magcal_q31_recip_t rc;
        if (r > (uint32_t)INT32_MAX || magcal_q31_recip(r, &rc) != 0) {
            return -1;
        }
        L[k * n + k] = (int32_t)r;
        /* c = L_kk / r and s = v_k / r as c_m / 2^e, s_m / 2^e with
         * |c_m|, |s_m| <= 2^29 (a downdate has c >= 1, unbounded): the
         * inner loop is then a few products and a shift per entry. */
        const uint32_t mx = (uint32_t)((lkk > (vk < 0 ? -vk : vk)) ? lkk : (vk < 0 ? -vk : vk));
        const int e = RANK1_MANT_BITS - (magcal_q31_bitlen_inline(mx) - magcal_q31_bitlen_inline(r) + 1);
        if (e < 0) {
            return -1;
        }
        const int32_t cm = magcal_q31_div((int32_t)lkk, &rc, e);
        const int32_t sm0 = magcal_q31_div((int32_t)vk, &rc, e);
        /* L'_ik = (L_kk L_ik + sign v_k v_i) / r = (c_m L_ik + sign s_m v_i) / 2^e,
         * v'_i = (L_kk v_i - v_k L_ik) / r = (c_m v_i - s_m L_ik) / 2^e, rounded */
        const int64_t half = (e > 0) ? ((int64_t)1 << (e - 1)) : 0;
        const int bad =
            (sign > 0) ? rotate_up(L, v, n, k, cm, sm0, half, e) : rotate_down(L, v, n, k, cm, sm0, half, e);
        if (bad) {
            return -1;
        }
    }
    return 0;
}

/* Replace the factor by the square root of its diagonal, each scaled
 * variance kept in (0, 1] (0 or beyond: back to 1, the initial one). */
static void repair_covariance(magcal_q31_filter_t *f)
{
    const int n = (int)f->k.n;
    for (int i = 0; i < n; ++i) {
        uint64_t v = scaled_var_q58(f, i);
        if (v == 0u || v > ((uint64_t)1 << 58)) {
            v = (uint64_t)1 << 58;
        }
        for (int k = 0; k < n; ++k) {
            f->L_q31[i * n + k] = 0;
        }
        const uint32_t s = magcal_q31_isqrt64(v << 4);
        f->L_q31[i * n + i] = (s > (uint32_t)INT32_MAX) ? INT32_MAX : (int32_t)s;
    }
    resync_var(f);
}

/* q T / 10^6 for a rate q (Q62, per s) and T us > 0, saturated at 1 (Q62):
 * whole seconds and the rest apart, so a raised rate does not overflow. */
static int64_t rate_times_us(int64_t q, int64_t t_us)
{
    const int64_t one = (int64_t)1 << 62;
    const int64_t secs = t_us / US_PER_S;
    const int64_t rest = t_us % US_PER_S;
    if (secs > 0 && q > one / secs) {
        return one;
    }
    const int64_t whole = q * secs;
    const int64_t part = (q / US_PER_S) * rest + ((q % US_PER_S) * rest) / US_PER_S;
    return (part >= one - whole) ? one : whole + part;
}

/* The bias rate times the drift adaptation's factor (Q24), saturated at 1 (Q62). */
static int64_t bias_rate_q62(const magcal_q31_filter_t *f, int64_t q)
{
    const int64_t s = f->ad.bias_q_scale_q24;
    if (s <= (int64_t)Q24_ONE) {
        return q;
    }
    const int64_t whole = s >> NU_Q;
    const int64_t one = (int64_t)1 << 62;
    if (q > one / (whole + 1)) {
        return one;
    }
    return q * whole + magcal_q31_mul64(q, (int32_t)(s & (Q24_ONE - 1)), NU_Q);
}

/* P~ += diag(q~ T): one rank-1 update per state with v = sqrt(q~_i T) e_i
 * (zero above row i, so the update starts there); the bias rate is raised
 * by the drift adaptation. */
static int add_process_noise(magcal_q31_filter_t *f, int64_t t_us)
{
    const int n = (int)f->k.n;
    int32_t *v = f->w_q31; /* workspace, free outside the update */
    for (int i = 0; i < n; ++i) {
        const int64_t q = (i < IDX_D) ? bias_rate_q62(f, f->k.qrate_q62[i]) : f->k.qrate_q62[i];
        if (q == 0 || t_us <= 0) {
            continue;
        }
        /* var = q T / 10^6 (Q62), saturated at 1 */
        const int64_t var = rate_times_us(q, t_us);
        const uint32_t s = magcal_q31_isqrt64((uint64_t)var);
        if (s == 0u) {
            continue;
        }
        memset(v, 0, sizeof(f->w_q31));
        v[i] = (s > (uint32_t)INT32_MAX) ? INT32_MAX : (int32_t)s;
        if (chol_rank1(f, v, i, 1) != 0) {
            repair_covariance(f);
            return -1;
        }
    }
    resync_var(f);
    return 0;
}

/* Accumulate elapsed time; add its process noise once a period has passed. */
static void predict(magcal_q31_filter_t *f, int64_t dt_us)
{
    f->pn_acc_us += dt_us;
    if (f->pn_acc_us >= MAGCAL_Q31_PROCESS_PERIOD_US) {
        (void)add_process_noise(f, f->pn_acc_us);
        f->pn_acc_us = 0;
    }
}

/* L_ik *= sqrt(f_i), f_i = min(inflation, 1 / P~_ii) (at least 1): the
 * congruence of the float filter in the scaled covariance (p0 = 1). */
static void inflate_covariance(magcal_q31_filter_t *f)
{
    const int n = (int)f->k.n;
    const uint64_t one_q58 = (uint64_t)1 << 58;
    const int32_t sqrt_infl_q16 = (int32_t)magcal_q31_isqrt64((uint64_t)f->cfg.divergence_inflation << 32);
    for (int i = 0; i < n; ++i) {
        const uint64_t v = scaled_var_q58(f, i);
        int32_t sc_q16 = sqrt_infl_q16;
        if (v == 0u) {
            continue;
        }
        if (v > one_q58 / f->cfg.divergence_inflation) {
            if (v < one_q58) {
                /* sqrt(1 / v) = 2^45 / sqrt(v_q58) in Q16 */
                sc_q16 = (int32_t)(((uint64_t)1 << 45) / magcal_q31_isqrt64(v));
            } else {
                sc_q16 = Q16_ONE;
            }
        }
        for (int k = 0; k <= i; ++k) {
            f->L_q31[i * n + k] = magcal_q31_mul(f->L_q31[i * n + k], sc_q16, 16);
        }
    }
    resync_var(f);
}

static int is_converged(const magcal_q31_filter_t *f)
{
    if (!magcal_track_enough_used(&f->track, f->cfg.conv_min_used)) {
        return 0;
    }
    for (int i = 0; i < (int)f->k.n; ++i) {
        if (f->var_q58[i] > ((uint64_t)f->k.conv_var_q62[i] >> 4)) {
            return 0;
        }
    }
    return 1;
}

/* ------------------------------------------------------------------------
 * Step
 * ------------------------------------------------------------------------ */

static int duty_valid(const int32_t u[3])
{
    for (int i = 0; i < 3; ++i) {
        if (u[i] < -MAGCAL_Q31_DUTY_ONE || u[i] > MAGCAL_Q31_DUTY_ONE) {
            return 0;
        }
    }
    return 1;
}

static int counts_valid(const magcal_q31_filter_t *f, const int32_t b[3])
{
    for (int i = 0; i < 3; ++i) {
        const int64_t c = b[i];
        if (c > (int64_t)f->cfg.sensor_range_counts || -c > (int64_t)f->cfg.sensor_range_counts) {
            return 0;
        }
    }
    return 1;
}

/* b: the reading in Q28 (valid once the counts are in range). */
static magcal_status_t check_sample(const magcal_q31_filter_t *f, const magcal_q31_sample_t *s, const int32_t b[3])
{
    if (!counts_valid(f, s->b_counts)) {
        return MAGCAL_REJ_B_RANGE;
    }
    {
        /* |B|^2 < (1e-3 href_min)^2 in Q56 (|b_i| <= 2: no overflow) */
        uint64_t m2 = 0u;
        for (int i = 0; i < 3; ++i) {
            m2 += (uint64_t)magcal_q31_lmul(b[i], b[i]);
        }
        if (m2 < f->k.near_zero_q56) {
            return MAGCAL_REJ_B_NEAR_ZERO;
        }
    }
    if (s->href_nT_q8 < ((uint64_t)f->cfg.href_min_nT << 8) || s->href_nT_q8 > ((uint64_t)f->cfg.href_max_nT << 8)) {
        return MAGCAL_REJ_HREF_RANGE;
    }
    if ((int)f->k.n > (int)MAGCAL_MODEL_9) {
        if (lag_in_use(f) == 0u) {
            if (!duty_valid(s->duty_q15)) {
                return MAGCAL_REJ_DUTY_RANGE;
            }
        } else if (!f->track.prev_duty_valid) {
            return MAGCAL_REJ_NO_DUTY_HISTORY;
        }
    }
    return MAGCAL_OK;
}

/* |a + sign b| in Q28 for Q28 vectors; -1 if beyond the range. */
static int32_t norm3_q28(const int32_t a[3], const int32_t b[3], int sign)
{
    uint64_t s = 0u;
    for (int i = 0; i < 3; ++i) {
        const int64_t c = (sign > 0) ? (int64_t)a[i] + b[i] : (int64_t)a[i] - b[i];
        if (c > (int64_t)MAX_FIELD_Q28 || c < -(int64_t)MAX_FIELD_Q28) {
            return -1;
        }
        s += (uint64_t)magcal_q31_lmul((int32_t)c, (int32_t)c);
    }
    const uint32_t r = magcal_q31_isqrt64(s);
    return (r > (uint32_t)MAX_FIELD_Q28) ? -1 : (int32_t)r;
}

/* dz+/- = |y0 +/- dy| - |y0| (Q28) of one pair of sigma points. With
 * delta = |dy|^2 +/- 2 y0.dy, d1 = delta / (2 |y0|) and t = d1 / (2 |y0|),
 *   dz = |y0| (sqrt(1 + 4 t) - 1) = d1 (1 - t + 2 t^2 - 5 t^3 + 14 t^4 ...)
 * (the series of the root), used while |t| < 2^-8, where the first
 * omitted term is below 2^-31 of d1: no square root in the usual case,
 * once the uncertainty is small. Otherwise the magnitudes are taken.
 * 0, or -1 if a sigma point leaves the Q28 range. */
#define SERIES_T_MAX_Q31 ((int32_t)1 << 23)
#define SERIES_DY_MAX_Q28 ((int32_t)1 << 29)
static int sigma_dz(const int32_t y0[3], const int32_t dy[3], int32_t z0, const magcal_q31_recip_t *rz2, int32_t *dzp,
                    int32_t *dzm)
{
    int small = 1;
    for (int i = 0; i < 3; ++i) {
        small &= (dy[i] < SERIES_DY_MAX_Q28 && dy[i] > -SERIES_DY_MAX_Q28);
    }
    if (small) {
        int64_t a = 0, c = 0;
        for (int i = 0; i < 3; ++i) {
            a += magcal_q31_lmul(y0[i], dy[i]);
            c += magcal_q31_lmul(dy[i], dy[i]);
        }
        for (int sgn = 1; sgn >= -1 && small; sgn -= 2) {
            const int32_t d1 = magcal_q31_div64((sgn > 0) ? c + 2 * a : c - 2 * a, rz2, 0); /* Q56 / Q28 -> Q28 */
            const int32_t t = magcal_q31_div(d1, rz2, Q31_SHIFT);                           /* Q31 */
            if (t >= SERIES_T_MAX_Q31 || t <= -SERIES_T_MAX_Q31) {
                small = 0;
                break;
            }
            const int32_t t2 = magcal_q31_mul(t, t, Q31_SHIFT);
            const int32_t t3 = magcal_q31_mul(t2, t, Q31_SHIFT);
            const int32_t corr = t - 2 * t2 + 5 * t3; /* |corr| < 2^24 */
            *((sgn > 0) ? dzp : dzm) = d1 - magcal_q31_mul(d1, corr, Q31_SHIFT);
        }
        if (small) {
            return 0;
        }
    }
    const int32_t zp = norm3_q28(y0, dy, 1);
    const int32_t zm = norm3_q28(y0, dy, -1);
    if (zp < 0 || zm < 0) {
        return -1;
    }
    *dzp = zp - z0;
    *dzm = zm - z0;
    return 0;
}

/* v * f / 2^16 for f_q16 < 2^32, saturated at UINT64_MAX. */
static uint64_t scale_u64_q16(uint64_t v, uint32_t f_q16)
{
    const uint64_t hi = v >> 16;
    /* below 2^32 both: the product fits (the usual case, no division) */
    if ((hi >> 32) != 0u && f_q16 != 0u && hi > UINT64_MAX / f_q16) {
        return UINT64_MAX;
    }
    return hi * f_q16 + (((v & 0xFFFFu) * f_q16) >> 16);
}

/* f^2 of the noise scale in Q16 (f in Q24 below 2^31: f^2 below 2^62). */
static uint32_t noise_f2_q16(const magcal_q31_filter_t *f)
{
    const int64_t v = f->ad.noise_scale_q24;
    return (uint32_t)((uint64_t)(v * v) >> 32);
}

/* One computed innovation, as the self-checks see it. */
typedef struct {
    int32_t e_q30[3];       /* unit direction of the corrected field */
    int32_t nut_q24;        /* nu / sigma_z */
    int32_t sz_q28;         /* sigma_z */
    int64_t pzz_q48;        /* sigma_z^2 */
    int64_t hph_q48;        /* the part of it from the state's uncertainty */
    int64_t r_q48;          /* the part from the measurement noise (R times f^2) */
    int32_t nut_alt_q24;    /* nu / sigma_z with the other lag's duty (if have_alt) */
    magcal_q31_recip_t rsz; /* 1 / sigma_z */
    int have_alt;
    int valid;
} innov_t;

/* S_y (lower, 3x3) as 6 entries: 00 11 22 10 20 21. */
#define SY_IDX(i, k) (((i) == (k)) ? (i) : ((i) + (k) + 2))
#define A_BITS 28   /* |A| entries below 2^28: 18 products of two fit the Q(2 ea) int64 sums */
#define M_ROW_MAX 7 /* entries of a row of M: b_k, three of D, three of K */

/* Significant bits of a uint64. */
static int bitlen64(uint64_t v)
{
    const uint32_t hi = (uint32_t)(v >> 32);
    return (hi != 0u) ? 32 + magcal_q31_bitlen(hi) : magcal_q31_bitlen((uint32_t)v);
}

/* The measurement's dependence on the scaled state: y = M x + c, so
 * A = M S0 L~ (3 x n, S0 = diag(s0)) is a square root of
 * P_y = M P M^T = A A^T, and S_y its 3x3 Cholesky factor:
 *   G = M S0 (Q28, at most 7 entries per row: b_k, the D row, the K row),
 *   A_kj = sum_{i>=j} G_ki L~_ij  (exact Q59 sums),
 *   stored in f->ay_q with one shift for all entries (a block format,
 *   Q(ea), ea = 59 - shift) such that |A_kj| <= 2^28: the shift comes from
 *   the bound |A_kj| <= sum_i |G_ki| max_j |L~_ij|, so converged
 *   uncertainties keep their bits,
 *   S_y00 = sqrt(P00), S_y10 = P10 / S_y00, S_y11 = sqrt(P11 - S_y10^2),
 *   S_y20 = P20 / S_y00, S_y21 = (P21 - S_y20 S_y10) / S_y11,
 *   S_y22 = sqrt(P22 - S_y20^2 - S_y21^2)  (Q(ea); P in Q(2 ea)).
 * rsy receives 1 / S_y,kk. ea, or -1 if P_y is not positive definite. */
static int field_factor(magcal_q31_filter_t *f, const int32_t b[3], const int32_t u[3], int32_t sy[6],
                        magcal_q31_recip_t rsy[3])
{
    const int n = (int)f->k.n;
    const int32_t *L = f->L_q31;
    const uint8_t(*didx)[3] = magcal_model_d_index;
    uint8_t idx[3][M_ROW_MAX];
    int32_t g[3][M_ROW_MAX];
    int cnt[3] = {0, 0, 0};
    for (int k = 0; k < 3; ++k) {
        /* row k of M: -1 for b_k, B_j for the D entry (k, j), -u_j for K_kj */
        idx[k][cnt[k]] = (uint8_t)(IDX_B + k);
        g[k][cnt[k]] = -(int32_t)magcal_q31_rshift64(f->k.s0_q31[IDX_B + k], Q31_SHIFT - Q28_SHIFT);
        ++cnt[k];
        for (int j = 0; j < 3; ++j) {
            const int i = IDX_D + didx[k][j];
            idx[k][cnt[k]] = (uint8_t)i;
            g[k][cnt[k]] = magcal_q31_mul(b[j], f->k.s0_q31[i], Q31_SHIFT);
            ++cnt[k];
        }
        for (int j = 0; j < 3; ++j) {
            const int i = magcal_model_k_slot(n, k, j);
            if (i >= 0) {
                idx[k][cnt[k]] = (uint8_t)i;
                g[k][cnt[k]] = -magcal_q31_mul(u[j], f->k.s0_q31[i], Q31_SHIFT);
                ++cnt[k];
            }
        }
    }
    /* the largest |L~_ij| of each row (bounds A for the block shift; in the
     * workspace w, free until the gain) */
    int32_t *rmax = f->w_q31;
    for (int i = 0; i < n; ++i) {
        int32_t m = 0;
        for (int j = 0; j <= i; ++j) {
            const int32_t v = L[i * n + j];
            const int32_t a = (v < 0) ? ((v == INT32_MIN) ? INT32_MAX : -v) : v;
            m = (a > m) ? a : m;
        }
        rmax[i] = m;
    }
    uint64_t bnd = 0u;
    for (int k = 0; k < 3; ++k) {
        uint64_t s = 0u;
        for (int m = 0; m < cnt[k]; ++m) {
            const int32_t gv = g[k][m];
            s += magcal_q31_umul((gv < 0) ? (uint32_t)0u - (uint32_t)gv : (uint32_t)gv, (uint32_t)rmax[idx[k][m]]);
        }
        bnd = (s > bnd) ? s : bnd;
    }
    const int bl = bitlen64(bnd);
    const int sh = (bl > A_BITS) ? bl - A_BITS : 0;
    const int ea = Q28_SHIFT + Q31_SHIFT - sh;
    for (int k = 0; k < 3; ++k) {
        /* row k of A: the rows i of L~ that row k of M touches, each
         * along its contiguous entries j <= i */
        magcal_q31_acc_t acc[NMAX];
        memset(acc, 0, sizeof(acc));
        for (int m = 0; m < cnt[k]; ++m) {
            const int i = idx[k][m];
            const int32_t gv = g[k][m];
            const int32_t *row = &L[(size_t)i * (size_t)n];
            for (int j = 0; j <= i; ++j) {
                magcal_q31_acc_mac(&acc[j], gv, row[j]);
            }
        }
        for (int j = 0; j < n; ++j) {
            f->ay_q[k][j] = (int32_t)magcal_q31_rshift64(magcal_q31_acc_value(&acc[j]), sh);
        }
    }
    /* P_y = A A^T, Q(2 ea): 00 11 22 10 20 21 */
    static const uint8_t pr[6][2] = {{0, 0}, {1, 1}, {2, 2}, {1, 0}, {2, 0}, {2, 1}};
    int64_t p[6];
    for (int e = 0; e < 6; ++e) {
        const int32_t *r0 = f->ay_q[pr[e][0]];
        const int32_t *r1 = f->ay_q[pr[e][1]];
        magcal_q31_acc_t acc = {0u, 0u};
        for (int j = 0; j < n; ++j) {
            magcal_q31_acc_mac(&acc, r0[j], r1[j]);
        }
        p[e] = magcal_q31_acc_value(&acc);
    }
    for (int k = 0; k < 3; ++k) {
        int64_t dd = p[k];
        for (int m = 0; m < k; ++m) {
            dd -= magcal_q31_lmul(sy[SY_IDX(k, m)], sy[SY_IDX(k, m)]);
        }
        if (dd <= 0) {
            return -1;
        }
        const uint32_t root = magcal_q31_isqrt64((uint64_t)dd);
        if (root == 0u || root > (uint32_t)INT32_MAX) {
            return -1;
        }
        sy[k] = (int32_t)root;
        (void)magcal_q31_recip(root, &rsy[k]);
        for (int i = k + 1; i < 3; ++i) {
            int64_t c = p[SY_IDX(i, k)];
            for (int m = 0; m < k; ++m) {
                c -= magcal_q31_lmul(sy[SY_IDX(i, m)], sy[SY_IDX(k, m)]);
            }
            sy[SY_IDX(i, k)] = magcal_q31_div64(c, &rsy[k], 0); /* Q(2 ea) / Q(ea) */
        }
    }
    return ea;
}

/* The unscented update of the float filter (src/magcal_filter.c, update()) in the
 * square-root form:
 * the three dimensions of the corrected field y = M x + c (field_factor:
 * P_y = A A^T = S_y S_y^T, A = M S0 L~):
 *   sigma points y0 +/- gamma S_y,k (k = 1..3; the weights Wi, Wc0 and
 *     gamma of 3 dimensions), dz_k+/- = |y0 +/- dy_k| - |y0|
 *     (no cancellation problem in fixed point: absolute resolution 2^-28),
 *   dzhat = Wi sum dz, Pzz = Wc0 dzhat^2 + Wi sum (dz - dzhat)^2 + R,
 *   sigma_z = sqrt(Pzz), nu~ = (|H| - |y0|) / sigma_z (about the predicted
 *     magnitude |y(x)|, as the float filter), NIS = nu~^2,
 *   t = A^T S_y^-T (dz+ - dz-),
 *   w_i = Wi gamma sum_j L~_ij t_j / sigma_z  (= Pxz~_i / sigma_z),
 *   x_i += s s0_i w_i nu~ (s = 1, 1/2, ... to stay plausible),
 *   L~ L~^T -= (2 s - s^2) w w^T  (rank-1 downdate).
 * R = f^2 (y0^T Sigma y0 / |y0|^2 + sigma_ref^2 + (rel |H|)^2), f the
 * learnt noise scale.
 * *ai receives the innovation for the self-checks (valid once it exists,
 * also for an outlier), and with the other lag's duty u_alt (Q28, NULL if
 * none) nu_alt = nu + |y0| - |y_alt| (the same sigma-point correction),
 * computed only where u_alt differs from u. */
static magcal_status_t update(magcal_q31_filter_t *f, const int32_t b[3], const int32_t u[3], const int32_t *u_alt,
                              int32_t href_q28, innov_t *ai, magcal_q31_result_t *r)
{
    const int n = (int)f->k.n;
    const int32_t *L = f->L_q31;
    int32_t y0[3];
    if (corrected_field(f->x_q28, n, 1, b, u, y0) != 0) {
        return MAGCAL_REJ_NUMERIC;
    }
    const int32_t zero3[3] = {0, 0, 0};
    const int32_t z0 = norm3_q28(y0, zero3, 1);
    if (z0 < MIN_FIELD_Q28) {
        return MAGCAL_REJ_NUMERIC;
    }

    /* P_y = M P M^T = A A^T with A = M S0 L~ (block format, Q(ea)), its
     * factor S_y and the three sigma-point pairs y0 +/- gamma S_y,k. */
    int32_t sy[6];
    magcal_q31_recip_t rsy[3];
    const int ea = field_factor(f, b, u, sy, rsy);
    if (ea < 0) {
        repair_covariance(f);
        r->flags |= MAGCAL_FLAG_COV_REPAIRED;
        return MAGCAL_REJ_COVARIANCE;
    }
    magcal_q31_recip_t rz2; /* 1 / (2 |y0|) */
    (void)magcal_q31_recip(2u * (uint32_t)z0, &rz2);
    int32_t dzp[3], dzm[3];
    int64_t sum_dz = 0;
    for (int k = 0; k < 3; ++k) {
        int32_t dy[3];
        for (int i = 0; i < 3; ++i) {
            /* gamma S_y,ik: Q(ea) x Q16 -> Q28 */
            dy[i] = (i < k) ? 0 : magcal_q31_mul(sy[SY_IDX(i, k)], f->k.gamma_q16, ea + 16 - Q28_SHIFT);
        }
        if (sigma_dz(y0, dy, z0, &rz2, &dzp[k], &dzm[k]) != 0) {
            return MAGCAL_REJ_NUMERIC;
        }
        sum_dz += (int64_t)dzp[k] + dzm[k];
    }
    const int32_t dzhat = magcal_q31_sat32(magcal_q31_mul64(sum_dz, f->k.wi_q31, Q31_SHIFT));

    /* Pzz in Q48 */
    int64_t se = 0;
    for (int k = 0; k < 3; ++k) {
        const int64_t ep = (int64_t)dzp[k] - dzhat;
        const int64_t em = (int64_t)dzm[k] - dzhat;
        se += (ep * ep) >> 8;
        se += (em * em) >> 8;
    }
    int64_t pzz = magcal_q31_mul64(se, f->k.wi_q31, Q31_SHIFT);
    pzz += (magcal_q31_lmul(dzhat, dzhat) >> 24) * f->k.wc0_q16; /* Q32 x Q16 */
    ai->hph_q48 = pzz;
    {
        /* R: unit vector e = y0 / |y0| (Q30), sum e_i^2 sigma_i^2 */
        magcal_q31_recip_t rz;
        (void)magcal_q31_recip((uint32_t)z0, &rz);
        int64_t rv = 0;
        for (int i = 0; i < 3; ++i) {
            const int32_t e = magcal_q31_div(y0[i], &rz, Q30_SHIFT);
            const int32_t e2 = magcal_q31_mul(e, e, 29); /* Q31 */
            ai->e_q30[i] = e;
            rv += magcal_q31_mul64(f->k.noise_var_q48[i], e2, Q31_SHIFT);
        }
        rv += f->k.ref_var_q48;
        if (f->cfg.ref_sigma_rel_q31 != 0u) {
            const int64_t srel = magcal_q31_mul((int32_t)f->cfg.ref_sigma_rel_q31, href_q28, Q31_SHIFT);
            rv += (srel * srel) >> 8;
        }
        /* times f^2, held below MAX_PZZ_Q48 (beyond it: MAGCAL_REJ_NUMERIC below) */
        const uint64_t rs = scale_u64_q16((uint64_t)rv, noise_f2_q16(f));
        ai->r_q48 = (rs >= (uint64_t)MAX_PZZ_Q48) ? MAX_PZZ_Q48 : (int64_t)rs;
        pzz += ai->r_q48;
    }
    if (pzz <= 0 || pzz >= MAX_PZZ_Q48) {
        return MAGCAL_REJ_NUMERIC;
    }
    const int32_t sz = (int32_t)magcal_q31_isqrt64((uint64_t)pzz << 8); /* Q28 */
    magcal_q31_recip_t rsz;
    if (magcal_q31_recip((uint32_t)sz, &rsz) != 0) {
        return MAGCAL_REJ_NUMERIC;
    }
    const int32_t nu = magcal_q31_sat32((int64_t)href_q28 - z0);
    const int32_t nut = magcal_q31_div(nu, &rsz, NU_Q);
    const uint64_t nis_q48 = (uint64_t)magcal_q31_lmul(nut, nut);
    r->innovation_nT_q8 = q28_to_nt_q8(nu, f->cfg.field_norm_nT);
    r->nis_q16 = (nis_q48 >> 32) > UINT32_MAX ? UINT32_MAX : (uint32_t)(nis_q48 >> 32);
    ai->nut_q24 = nut;
    ai->sz_q28 = sz;
    ai->rsz = rsz;
    ai->pzz_q48 = pzz;
    ai->valid = 1;
    if (u_alt != NULL) {
        ai->have_alt = 1;
        ai->nut_alt_q24 = nut;
        if (u_alt[0] != u[0] || u_alt[1] != u[1] || u_alt[2] != u[2]) {
            int32_t ya[3];
            const int32_t za = (corrected_field(f->x_q28, n, 1, b, u_alt, ya) == 0) ? norm3_q28(ya, zero3, 1) : -1;
            ai->have_alt = (za >= 0);
            ai->nut_alt_q24 = magcal_q31_add(nut, magcal_q31_div(z0 - za, &rsz, NU_Q));
        }
    }
    if (nut == INT32_MAX || nut == INT32_MIN || nis_q48 > f->k.gate_q48) {
        return MAGCAL_REJ_OUTLIER;
    }

    {
        /* rho = S_y^-T d (Q24), d_k = dz_k+ - dz_k- (Q28), by back
         * substitution; then t = A^T rho (Q28), the n-vector whose product
         * with L~ is the scaled cross covariance over Wi gamma:
         *   P_yz = Wi gamma S_y d,  P_y^-1 P_yz = Wi gamma S_y^-T d,
         *   Pxz~ = L~ A^T P_y^-1 P_yz = Wi gamma L~ t. */
        const int sh = ea + NU_Q - Q28_SHIFT; /* Q(ea) x Q24 -> Q28 */
        int32_t d[3], rho[3];
        for (int k = 0; k < 3; ++k) {
            d[k] = magcal_q31_sat32((int64_t)dzp[k] - dzm[k]);
        }
        for (int k = 2; k >= 0; --k) {
            int64_t num = d[k];
            for (int i = k + 1; i < 3; ++i) {
                num -= magcal_q31_rshift64(magcal_q31_lmul(sy[SY_IDX(i, k)], rho[i]), sh);
            }
            rho[k] = magcal_q31_div64(num, &rsy[k], sh);
        }
        for (int j = 0; j < n; ++j) {
            const int64_t acc = magcal_q31_lmul_fast(f->ay_q[0][j], rho[0]) +
                                magcal_q31_lmul_fast(f->ay_q[1][j], rho[1]) +
                                magcal_q31_lmul_fast(f->ay_q[2][j], rho[2]);
            f->da_q28[j] = magcal_q31_rshift_sat32(acc, sh);
        }
    }
    /* w_i = Wi gamma sum_{j<=i} L~_ij t_j / sigma_z, Q31. The sum
     * is kept in Q43: at convergence both factors are ~1e-4 and their
     * product would have only a few significant bits in Q28. */
    for (int i = 0; i < n; ++i) {
        /* each product rounded from Q59 to Q43 (PXZ_Q) before the sum */
        magcal_q31_acc_t acc = {0u, 0u};
        for (int j = 0; j <= i; ++j) {
            magcal_q31_acc_mac_r16(&acc, f->da_q28[j], L[i * n + j]);
        }
        const int64_t c = magcal_q31_mul64(magcal_q31_acc_value(&acc), f->k.wigamma_q31, Q31_SHIFT); /* Q43 */
        f->w_q31[i] = magcal_q31_div64(c, &rsz, Q31_SHIFT + Q28_SHIFT - PXZ_Q);
    }

    /* Shorten x + s dx (s = 1, 1/2, ...) until plausible. */
    int h = 0, ok = 0;
    for (h = 0; h <= MAX_STEP_HALVINGS && !ok; ++h) {
        for (int i = 0; i < n; ++i) {
            /* dx = s0 w nu~ / 2^h: Q31 Q31 Q24 -> Q28 in one rounding */
            const int64_t t = magcal_q31_lmul(f->k.s0_q31[i], f->w_q31[i]); /* Q62 */
            const int64_t dx = magcal_q31_mul64(t, nut, Q31_SHIFT + Q31_SHIFT + NU_Q - Q28_SHIFT + h);
            f->cand_q28[i] = magcal_q31_sat32((int64_t)f->x_q28[i] + dx);
        }
        ok = state_plausible(f, f->cand_q28);
    }
    if (!ok) {
        return MAGCAL_REJ_BOUNDS;
    }
    --h;
    if (h > 0) {
        r->flags |= MAGCAL_FLAG_STEP_SHORTENED;
    }

    /* Covariance: rank-1 downdate with sqrt(2 s - s^2) w. */
    /* the variances follow: P~_ii -= v_i^2 */
    for (int i = 0; i < n; ++i) {
        f->w_q31[i] = magcal_q31_mul(f->w_q31[i], k_short_sqrt_q31[h], Q31_SHIFT);
        const uint64_t d = (uint64_t)magcal_q31_lmul(f->w_q31[i], f->w_q31[i]) >> 4;
        f->var_q58[i] = (f->var_q58[i] > d) ? f->var_q58[i] - d : 0u;
    }
    if (chol_rank1(f, f->w_q31, 0, -1) != 0) {
        repair_covariance(f);
        r->flags |= MAGCAL_FLAG_COV_REPAIRED;
        return MAGCAL_REJ_COVARIANCE;
    }
    memcpy(f->x_q28, f->cand_q28, (size_t)n * sizeof(f->x_q28[0]));
    return MAGCAL_OK;
}

/* ------------------------------------------------------------------------
 * Self-checks: reading (spike) test, bias-jump test, model fit
 * (the float filter's, src/magcal_adapt.c; docs/adaptive.md)
 * ------------------------------------------------------------------------ */

static int32_t clip32(int32_t v, int32_t lim)
{
    return (v > lim) ? lim : ((v < -lim) ? -lim : v);
}

static int64_t clamp64(int64_t v, int64_t lim)
{
    return (v > lim) ? lim : ((v < -lim) ? -lim : v);
}

/* |v|^2 in Q48 of three Q28 components (each below DEV_CLAMP_Q28). */
static uint64_t sq3_q48(const int64_t v[3])
{
    uint64_t s = 0u;
    for (int i = 0; i < 3; ++i) {
        s += (uint64_t)(v[i] * v[i]) >> 8;
    }
    return s;
}

/* P~_bb += min(sd^2 / s0_b^2, 1 - P~_bb) on each bias axis (sd normalised,
 * Q28): one rank-1 update per axis with v = sqrt(that) e_i, as the process
 * noise is added, so the bias variances open up to the initial ones and
 * no further (the factor stays in Q31). */
static void open_bias(magcal_q31_filter_t *f, int64_t sd_q28)
{
    const uint64_t one_q58 = (uint64_t)1 << 58;
    int32_t *v = f->w_q31; /* workspace, free outside the update */
    if (sd_q28 <= 0) {
        return;
    }
    for (int i = IDX_B; i < IDX_B + N_BIAS; ++i) {
        const int64_t s0 = f->k.s0_q31[i];
        /* r = sd / s0, Q31 (sd in Q31 is sd_q28 2^3) */
        const uint64_t r =
            (sd_q28 >= (s0 >> 3)) ? (uint64_t)INT32_MAX : (uint64_t)ratio_q31((uint64_t)sd_q28 << 3, (uint64_t)s0);
        const uint64_t var = scaled_var_q58(f, i);
        if (var >= one_q58) {
            continue;
        }
        uint64_t inc = (r * r) >> 4;
        if (inc > one_q58 - var) {
            inc = one_q58 - var;
        }
        const uint32_t sq = magcal_q31_isqrt64(inc << 4);
        if (sq == 0u) {
            continue;
        }
        memset(v, 0, sizeof(f->w_q31));
        v[i] = (sq > (uint32_t)INT32_MAX) ? INT32_MAX : (int32_t)sq;
        if (chol_rank1(f, v, i, 1) != 0) {
            repair_covariance(f);
            return;
        }
    }
    resync_var(f);
}

/* Any discontinuity of the sample stream: the reading history restarts. */
static void reading_restart(magcal_q31_filter_t *f)
{
    f->ad.n_hist = 0u;
    f->ad.spike_run = 0u;
}

static void push_reading(magcal_q31_filter_t *f, const int32_t y[3], const int32_t u[3])
{
    struct magcal_q31_adapt *a = &f->ad;
    memmove(a->hist_q28[1], a->hist_q28[0], 2u * sizeof(a->hist_q28[0]));
    memmove(a->hist_u_q15[1], a->hist_u_q15[0], 2u * sizeof(a->hist_u_q15[0]));
    memcpy(a->hist_q28[0], y, sizeof(a->hist_q28[0]));
    memcpy(a->hist_u_q15[0], u, sizeof(a->hist_u_q15[0]));
    if (a->n_hist < 3u) {
        a->n_hist++;
    }
}

/* A bias jump was found: count it, keep its size and time, and let the
 * jump test start a new window after a hold-off. */
static void note_jump(magcal_q31_filter_t *f, const int64_t d_q28[3], int64_t t_us)
{
    struct magcal_q31_adapt *a = &f->ad;
    for (int i = 0; i < 3; ++i) {
        a->last_jump_q28[i] = magcal_q31_sat32(d_q28[i]);
    }
    a->last_jump_t_us = t_us;
    a->jumps++;
    a->holdoff = f->cfg.jump_window;
    memset(a->jump_A_q16, 0, sizeof(a->jump_A_q16));
    memset(a->jump_g_q16, 0, sizeof(a->jump_g_q16));
    memset(a->drift_A_q24, 0, sizeof(a->drift_A_q24));
    memset(a->drift_g_q24, 0, sizeof(a->drift_g_q24));
    a->flags &= ~DRIFT_SEEN;
    a->drift_holdoff = DRIFT_RESTART;
}

/* Outcome of the reading test. */
#define READING_OK 0
#define READING_SPIKE 1
#define READING_STEP 2

/* The reading test before the update (as magcal_adapt_reading): the third
 * difference d3 = y - (3 h0 - 3 h1 + h2) - K (u - (3 u0 - 3 u1 + u2)) of
 * the raw reading y (Q28) against the three before it, the torquer term
 * only when k (the full K, Q28, row by row) is given, otherwise armed only
 * where the duties u (Q15) did not change; a spike if
 * |d3|^2 > c^2 max(mean |d3|^2, 20 sum sigma^2). The reading after a spike
 * with the same deviation again is a step of the bias: its variance opens
 * by a quarter of the step's squared size (*open_var, Q48). */
static int reading_test(magcal_q31_filter_t *f, const int32_t y[3], const int32_t u[3], const int32_t *k, int64_t dt_us,
                        uint64_t *open_var)
{
    struct magcal_q31_adapt *a = &f->ad;
    int64_t dt_dev = dt_us - a->hist_dt_us;
    dt_dev = (dt_dev < 0) ? -dt_dev : dt_dev;
    if (a->n_hist == 0u || dt_dev * DT_TOLERANCE_PER > a->hist_dt_us) {
        reading_restart(f);
        a->hist_dt_us = dt_us;
        push_reading(f, y, u);
        return READING_OK;
    }
    if (a->n_hist < 3u || f->cfg.spike_threshold_q16 == 0u) {
        push_reading(f, y, u);
        return READING_OK;
    }
    int same_duty = 1;
    for (int j = 0; j < 3; ++j) {
        for (int i = 0; i < 3; ++i) {
            same_duty &= (a->hist_u_q15[j][i] == u[i]);
        }
    }
    const int armed = (k != NULL) || same_duty;
    int64_t du[3], dev[3];
    int32_t pred[3];
    for (int i = 0; i < 3; ++i) {
        const int64_t p = 3 * (int64_t)a->hist_q28[0][i] - 3 * (int64_t)a->hist_q28[1][i] + a->hist_q28[2][i];
        pred[i] = magcal_q31_sat32(p);
        du[i] =
            (int64_t)u[i] - (3 * (int64_t)a->hist_u_q15[0][i] - 3 * (int64_t)a->hist_u_q15[1][i] + a->hist_u_q15[2][i]);
        dev[i] = (int64_t)y[i] - p;
    }
    for (int i = 0; (k != NULL) && i < 3; ++i) {
        /* K (Q28) du (Q15, |du| <= 8): Q43 -> Q28 */
        int64_t kdu = 0;
        for (int j = 0; j < 3; ++j) {
            kdu += magcal_q31_lmul(k[3 * i + j], (int32_t)du[j]); /* |du| <= 2^18 */
        }
        dev[i] -= magcal_q31_rshift64(kdu, DUTY_Q15_SHIFT);
    }
    for (int i = 0; i < 3; ++i) {
        dev[i] = clamp64(dev[i], DEV_CLAMP_Q28);
    }
    const uint64_t m = sq3_q48(dev);
    const uint64_t ms = (uint64_t)a->d3_ms_q48;
    const uint64_t floor_ms = scale_u64_q16(f->k.d3_floor_q48, noise_f2_q16(f)); /* 20 sum sigma^2 f^2 */
    const uint64_t thr = scale_u64_q16((ms > floor_ms) ? ms : floor_ms, f->k.spike_c2_q16);
    const int after_spike = a->spike_run != 0u;
    a->spike_run = 0u;
    if (!after_spike) {
        if (!(armed && m > thr)) {
            if (armed) {
                /* mean += (m - mean) / 128 */
                a->d3_ms_q48 += ((int64_t)m - a->d3_ms_q48) >> D3_WINDOW_SHIFT;
            }
            push_reading(f, y, u);
            return READING_OK;
        }
        /* Out of family: reject it; the history keeps the extrapolation. */
        for (int i = 0; i < 3; ++i) {
            a->spike_dev_q28[i] = (int32_t)dev[i];
        }
        a->spike_run = 1u;
        push_reading(f, pred, u);
        return READING_SPIKE;
    }
    /* The sample after a rejected one: the same deviation again means the
     * reading moved and stayed (a step of the bias), anything else that the
     * rejected one was a spike; the history restarts from this reading. */
    int64_t diff[3], first[3], mid[3];
    for (int i = 0; i < 3; ++i) {
        first[i] = a->spike_dev_q28[i];
        diff[i] = clamp64(dev[i] - first[i], DEV_CLAMP_Q28);
        mid[i] = (dev[i] + first[i]) / 2;
    }
    const uint64_t dd = sq3_q48(diff);
    const uint64_t m_first = sq3_q48(first);
    const int step = armed && m > thr && dd < thr && dd < (m_first >> 2);
    reading_restart(f);
    a->hist_dt_us = dt_us;
    push_reading(f, y, u);
    if (!step) {
        return READING_OK;
    }
    *open_var = ((m < m_first) ? m : m_first) >> 2;
    note_jump(f, mid, 0);
    return READING_STEP;
}

/* The likelihood ratio of a bias offset delta from the innovations
 * nu_k = -e_k^T delta + w_k, normalised by their sigma (x_k = nu_k /
 * sigma_k, clipped at 4): with A = sum lam^j e e^T, g = -sum lam^j e x,
 * the offset in sigmas is d = A^-1 g and T = g^T A^-1 g (chi-square, 3
 * dof, when there is none). A^-1 = adj(A) / det(A), so the test
 * T > threshold is g^T adj(A) g > threshold det(A): no division per step.
 * Q16 entries (|A_ij| <= w <= 256, |g_i| <= 4 w): cofactors below 2^33,
 * det below 2^41, adj(A) g below 2^44, all in int64. Returns 1 on a jump,
 * with d (Q16, clamped) and tr(A^-1) (Q16). */
static int jump_test(const struct magcal_q31_adapt *a, uint32_t thr_q16, int64_t d_q16[3], int64_t *tr_q16)
{
    const int64_t A0 = a->jump_A_q16[0], A1 = a->jump_A_q16[1], A2 = a->jump_A_q16[2];
    const int64_t A3 = a->jump_A_q16[3], A4 = a->jump_A_q16[4], A5 = a->jump_A_q16[5];
    const int64_t c11 = magcal_q31_rshift64(A1 * A2 - A5 * A5, 16);
    const int64_t c22 = magcal_q31_rshift64(A0 * A2 - A4 * A4, 16);
    const int64_t c33 = magcal_q31_rshift64(A0 * A1 - A3 * A3, 16);
    const int64_t c12 = magcal_q31_rshift64(A4 * A5 - A3 * A2, 16);
    const int64_t c13 = magcal_q31_rshift64(A3 * A5 - A4 * A1, 16);
    const int64_t c23 = magcal_q31_rshift64(A4 * A3 - A0 * A5, 16);
    const int64_t det = magcal_q31_rshift64(A0 * c11 + A3 * c12 + A4 * c13, 16);
    if (A0 <= 0 || c11 <= 0 || det < JUMP_DET_MIN_Q16) {
        return 0;
    }
    const int64_t g0 = a->jump_g_q16[0], g1 = a->jump_g_q16[1], g2 = a->jump_g_q16[2];
    const int64_t ag[3] = {magcal_q31_rshift64(c11 * g0 + c12 * g1 + c13 * g2, 16),
                           magcal_q31_rshift64(c12 * g0 + c22 * g1 + c23 * g2, 16),
                           magcal_q31_rshift64(c13 * g0 + c23 * g1 + c33 * g2, 16)};
    const int64_t q = magcal_q31_mul64(ag[0], (int32_t)g0, 16) + magcal_q31_mul64(ag[1], (int32_t)g1, 16) +
                      magcal_q31_mul64(ag[2], (int32_t)g2, 16);
    if (q <= magcal_q31_mul64(det, (int32_t)thr_q16, 16)) {
        return 0;
    }
    /* d = adj(A) g / det and tr(A^-1), with det brought below 2^31 first
     * (the same shift on the numerators) and |d| clamped. */
    const int sh = magcal_q31_bitlen((uint32_t)(det >> 31));
    const int64_t dn = det >> sh;
    for (int i = 0; i < 3; ++i) {
        const int64_t num = magcal_q31_rshift64(ag[i], sh);
        d_q16[i] = (num >= (JUMP_D_MAX_Q16 >> 16) * dn || -num >= (JUMP_D_MAX_Q16 >> 16) * dn)
                       ? ((num > 0) ? JUMP_D_MAX_Q16 : -JUMP_D_MAX_Q16)
                       : (num * Q16_ONE) / dn;
    }
    const int64_t tn = magcal_q31_rshift64(c11 + c22 + c33, sh);
    *tr_q16 = (tn >= (JUMP_D_MAX_Q16 >> 16) * dn) ? JUMP_D_MAX_Q16 : (tn * Q16_ONE) / dn;
    return 1;
}

/* The drift test: T = w g'^T A'^-1 g' for the means A', g' of the sums
 * over w = drift_window innovations (the sums are w times the means),
 * compared as w g'^T adj(A') g' against T det(A'). Q24 entries below 1
 * (A') and 4 (g'): cofactors and det below 2^24, adj(A') g' below 2^28,
 * the quadratic form below 2^31 (Q24), times w <= 2^16 below 2^47.
 * Returns how T compares: 0 below DRIFT_DOWN_T (also when A' is too close
 * to singular: no offset can be seen), 1 up to DRIFT_UP_T, 2 above it, 3
 * above DRIFT_MISFIT_T. */
#define DRIFT_LOW 0
#define DRIFT_MID 1
#define DRIFT_HIGH 2
#define DRIFT_MISFIT 3
static int drift_test(const struct magcal_q31_adapt *a, uint32_t w)
{
    const int64_t A0 = a->drift_A_q24[0], A1 = a->drift_A_q24[1], A2 = a->drift_A_q24[2];
    const int64_t A3 = a->drift_A_q24[3], A4 = a->drift_A_q24[4], A5 = a->drift_A_q24[5];
    const int64_t c11 = magcal_q31_rshift64(A1 * A2 - A5 * A5, NU_Q);
    const int64_t c22 = magcal_q31_rshift64(A0 * A2 - A4 * A4, NU_Q);
    const int64_t c33 = magcal_q31_rshift64(A0 * A1 - A3 * A3, NU_Q);
    const int64_t c12 = magcal_q31_rshift64(A4 * A5 - A3 * A2, NU_Q);
    const int64_t c13 = magcal_q31_rshift64(A3 * A5 - A4 * A1, NU_Q);
    const int64_t c23 = magcal_q31_rshift64(A4 * A3 - A0 * A5, NU_Q);
    const int64_t det = magcal_q31_rshift64(A0 * c11 + A3 * c12 + A4 * c13, NU_Q);
    if (A0 <= 0 || c11 <= 0 || det < DRIFT_DET_MIN_Q24) {
        return DRIFT_LOW;
    }
    const int64_t g0 = a->drift_g_q24[0], g1 = a->drift_g_q24[1], g2 = a->drift_g_q24[2];
    const int64_t ag0 = magcal_q31_rshift64(c11 * g0 + c12 * g1 + c13 * g2, NU_Q);
    const int64_t ag1 = magcal_q31_rshift64(c12 * g0 + c22 * g1 + c23 * g2, NU_Q);
    const int64_t ag2 = magcal_q31_rshift64(c13 * g0 + c23 * g1 + c33 * g2, NU_Q);
    const int64_t qw = magcal_q31_rshift64(ag0 * g0 + ag1 * g1 + ag2 * g2, NU_Q) * (int64_t)w;
    if (qw > (int64_t)DRIFT_MISFIT_T * det) {
        return DRIFT_MISFIT;
    }
    if (qw > (int64_t)DRIFT_UP_T * det) {
        return DRIFT_HIGH;
    }
    return (qw < (int64_t)DRIFT_DOWN_T * det) ? DRIFT_LOW : DRIFT_MID;
}

/* Bias random walk (the float filter's adapt_drift): its variance factor
 * q *= 1 + 1/600 while the drift test sees an offset (T > 10), /= about
 * 1 + 1/6000 while it sees none (T < 3), within [1, drift_rw_max^2]. The
 * process noise added next uses it. */
static void adapt_bias_rw(magcal_q31_filter_t *f, int level)
{
    struct magcal_q31_adapt *a = &f->ad;
    int64_t q = a->bias_q_scale_q24;
    if (level >= DRIFT_HIGH) {
        q += magcal_q31_mul64(q, DRIFT_GROW_Q31, Q31_SHIFT);
    } else if (level == DRIFT_LOW && q > (int64_t)Q24_ONE) {
        q -= magcal_q31_mul64(q, DRIFT_DECAY_Q31, Q31_SHIFT);
    } else {
        /* between the two, or at the floor: keep it */
    }
    a->bias_q_scale_q24 = (q > f->k.bias_q_max_q24) ? f->k.bias_q_max_q24 : ((q < (int64_t)Q24_ONE) ? Q24_ONE : q);
}

/* Running rate of the bias estimate (the float filter's track_drift_rate),
 * averaged over T = two drift windows: r += dt / (dt + T) ((b - b_prev) /
 * dt - r), written r += (b - b_prev) / (dt + T) - r dt / (dt + T), per
 * hour (Q28). dt + T < 2^41 us: both ratios from one reciprocal. */
static void track_drift_rate(magcal_q31_filter_t *f, int64_t dt_us)
{
    struct magcal_q31_adapt *a = &f->ad;
    const int32_t *b = &f->x_q28[IDX_B];
    if ((a->flags & HAVE_BIAS_PREV) != 0u && f->cfg.drift_window != 0u && dt_us > 0) {
        if (dt_us != a->rate_dt_us) {
            /* the two ratios of this spacing (kept: the spacing rarely changes) */
            const int64_t den = dt_us + (int64_t)f->k.drift_rate_den_s * US_PER_S;
            const int sh = magcal_q31_bitlen((uint32_t)(den >> Q31_SHIFT));
            magcal_q31_recip_t rd; /* 1 / (den / 2^sh) */
            if (magcal_q31_recip((uint32_t)(den >> sh), &rd) != 0) {
                return;
            }
            a->rate_alpha_q31 = magcal_q31_div((int32_t)(dt_us >> sh), &rd, Q31_SHIFT); /* dt / (dt + T) */
            a->rate_g_q16 = magcal_q31_div64(US_PER_H, &rd, 16 - sh);                   /* 1 h / (dt + T) */
            a->rate_dt_us = dt_us;
        }
        const int64_t alpha_q31 = a->rate_alpha_q31;
        const int64_t g_q16 = a->rate_g_q16;
        for (int i = 0; i < N_BIAS; ++i) {
            const int64_t db = clamp64((int64_t)b[i] - a->bias_prev_q28[i], DEV_CLAMP_Q28);
            const int64_t r = a->drift_rate_q28[i];
            a->drift_rate_q28[i] = magcal_q31_sat32(r + magcal_q31_rshift64(db * g_q16, 16) -
                                                    magcal_q31_rshift64(r * alpha_q31, Q31_SHIFT));
        }
    }
    memcpy(a->bias_prev_q28, b, sizeof(a->bias_prev_q28));
    a->flags |= HAVE_BIAS_PREV;
}

/* Covariance scaled by (fn / fp)^2, its factor by fn / fp (Q24 scales),
 * unless a scaled variance would exceed the initial one (the factor must
 * stay in Q31): then it stays, as the float filter leaves P when a
 * variance would leave its range. */
static void scale_covariance(magcal_q31_filter_t *f, int64_t fn, int64_t fp)
{
    const int n = (int)f->k.n;
    const uint64_t one_q58 = (uint64_t)1 << 58;
    const int64_t c = (fn << Q30_SHIFT) / fp; /* fn / fp, Q30 */
    /* One step moves f by at most 14 % (w >= 20): a ratio beyond [1/2, 2]
     * is not one of the filter's own (an upset with the checks off). */
    if (c > ((int64_t)2 << Q30_SHIFT) || c < ((int64_t)1 << (Q30_SHIFT - 1))) {
        return;
    }
    const uint32_t c2_q16 = (uint32_t)((uint64_t)(c * c) >> 44);
    for (int i = 0; i < n; ++i) {
        if (scale_u64_q16(f->var_q58[i], c2_q16) > one_q58) {
            return;
        }
    }
    for (int i = 0; i < n; ++i) {
        for (int k = 0; k <= i; ++k) {
            f->L_q31[i * n + k] = magcal_q31_sat32(magcal_q31_rshift64((int64_t)f->L_q31[i * n + k] * c, Q30_SHIFT));
        }
    }
    resync_var(f);
}

/* Noise scale f (the float filter's adapt_noise), a stochastic
 * approximation of E min(|nu| / sigma_z, 3) = 0.7971:
 *   f *= 1 + (R / Pzz) (min(|nu~|, 3) / 0.7971 - 1) / w,
 * w growing from 20 to noise_window, f within its limits, R / Pzz the
 * part of the innovation's variance that the noise explains. When f^2 has
 * moved by more than 2 % from the f the covariance was made for, the
 * covariance follows (a covariance built from measurements with a
 * variance wrong by a factor is wrong by the same factor). */
static void adapt_noise(magcal_q31_filter_t *f, const innov_t *in)
{
    struct magcal_q31_adapt *a = &f->ad;
    const uint32_t win = f->cfg.noise_window;
    if (win == 0u) {
        return;
    }
    const uint32_t w = (a->noise_n + NOISE_FIRST_WINDOW < win) ? a->noise_n + NOISE_FIRST_WINDOW : win;
    if (a->noise_n < UINT32_MAX) {
        a->noise_n++;
    }
    /* R / Pzz = (R / sigma_z) / sigma_z: Q48 -> Q28 -> Q16 (R / sigma_z <= sigma_z < 8) */
    const int64_t weight_q16 = magcal_q31_div(magcal_q31_div64(in->r_q48, &in->rsz, 8), &in->rsz, 16);
    const int32_t xc = clip32(in->nut_q24, NOISE_CLIP_Q24);
    const int64_t x = (xc < 0) ? -(int64_t)xc : (int64_t)xc;
    const int64_t dev = magcal_q31_rshift64(x * NOISE_INV_MEAN_Q30, Q30_SHIFT) - Q24_ONE; /* |.| < 2^26, Q24 */
    const int64_t fo = a->noise_scale_q24;
    const int64_t stp = magcal_q31_rshift64(dev * weight_q16, 16);
    /* / w: by the reciprocal of noise_window once the window is full */
    magcal_q31_recip_t rw = {f->k.noise_inv_w_m, f->k.noise_inv_w_e};
    if (w != win && magcal_q31_recip(w, &rw) != 0) {
        return;
    }
    int64_t fn = fo + magcal_q31_div64(magcal_q31_rshift64(fo * stp, NU_Q), &rw, 0);
    const int64_t lo = (int64_t)f->cfg.noise_scale_min_q16 << 8, hi = (int64_t)f->cfg.noise_scale_max_q16 << 8;
    fn = (fn > hi) ? hi : ((fn < lo) ? lo : fn);
    a->noise_scale_q24 = (int32_t)fn;
    /* (fn / fp)^2 outside 1 +/- 2 % (the band 1/64 + 1/256 + 1/2048 = 2.0 %) */
    const int64_t fp = a->noise_scale_p_q24;
    const int64_t f2 = fn * fn, p2 = fp * fp;
    const int64_t band = (p2 >> 6) + (p2 >> 8) + (p2 >> 11);
    if (f2 > p2 + band || f2 < p2 - band) {
        a->noise_scale_p_q24 = (int32_t)fn;
        scale_covariance(f, fn, fp);
    }
}

/* After an innovation (used or gated): the jump and drift sums, the noise
 * scale and the drift rate; once the state is known, the fit statistics;
 * once converged, the drift adaptation, the lag choice (MAGCAL_Q31_LAG_AUTO)
 * and the jump test. A jump opens the bias variance by 2 |d|^2 + tr(A^-1)
 * (in innovation variances) on every axis, as the float filter (the
 * direction is left to the filter); a lag switch widens the covariance as
 * after a run of outliers (every parameter was fitted with the other
 * duty). */
static void after_innovation(magcal_q31_filter_t *f, const innov_t *in, int settled, int64_t t_us, int64_t dt_us,
                             magcal_q31_result_t *r)
{
    struct magcal_q31_adapt *a = &f->ad;
    static const uint8_t pair[6][2] = {{0, 0}, {1, 1}, {2, 2}, {0, 1}, {0, 2}, {1, 2}};
    const int32_t *e = in->e_q30;
    const int32_t x = clip32(in->nut_q24, JUMP_CLIP_Q24);
    if (f->cfg.jump_window != 0u) {
        /* A = lam A + e e^T (Q60 -> Q16), g = lam g - e x (Q54 -> Q16) */
        const int32_t lam = f->k.jump_lambda_q31;
        for (int i = 0; i < 6; ++i) {
            const int64_t ee = magcal_q31_rshift64(magcal_q31_lmul(e[pair[i][0]], e[pair[i][1]]), 44);
            a->jump_A_q16[i] = magcal_q31_sat32((int64_t)magcal_q31_mul(a->jump_A_q16[i], lam, Q31_SHIFT) + ee);
        }
        for (int i = 0; i < 3; ++i) {
            const int64_t ex = magcal_q31_rshift64(magcal_q31_lmul(e[i], x), 38);
            a->jump_g_q16[i] = magcal_q31_sat32((int64_t)magcal_q31_mul(a->jump_g_q16[i], lam, Q31_SHIFT) - ex);
        }
    }
    if (f->cfg.drift_window != 0u && a->drift_holdoff == 0u) {
        /* the same as means over the drift window (Q60 -> Q24, Q54 -> Q24):
         * m += (v - m) / w */
        const int64_t iw = f->k.drift_inv_w_q31;
        for (int i = 0; i < 6; ++i) {
            const int64_t ee = magcal_q31_rshift64(magcal_q31_lmul(e[pair[i][0]], e[pair[i][1]]), 36);
            a->drift_A_q24[i] += (int32_t)magcal_q31_rshift64((ee - a->drift_A_q24[i]) * iw, Q31_SHIFT);
        }
        for (int i = 0; i < 3; ++i) {
            const int64_t ex = -magcal_q31_rshift64(magcal_q31_lmul(e[i], x), 30);
            a->drift_g_q24[i] += (int32_t)magcal_q31_rshift64((ex - a->drift_g_q24[i]) * iw, Q31_SHIFT);
        }
    }
    track_drift_rate(f, dt_us);
    adapt_noise(f, in);
    /* The fit statistics mean something once the state is known better
     * than one measurement tells it (Pzz - R < R). */
    if (!settled && !(2 * in->hph_q48 < in->pzz_q48)) {
        return;
    }
    if (a->armed < UINT32_MAX) {
        a->armed++;
    }
    {
        /* lag-one correlation sum x_k x_k-1 / sum x_k^2 and the mean x^2,
         * x clipped at 3, forgetting 1 - 1/fit_window */
        const int32_t lam = f->k.fit_lambda_q31;
        const int32_t xf = clip32(in->nut_q24, FIT_CLIP_Q24);
        if ((a->flags & HAVE_FIT_PREV) != 0u) {
            a->fit_ac_q24 = magcal_q31_mul64(a->fit_ac_q24, lam, Q31_SHIFT) +
                            magcal_q31_rshift64(magcal_q31_lmul(xf, a->fit_prev_q24), NU_Q);
        }
        a->fit_var_q24 =
            magcal_q31_mul64(a->fit_var_q24, lam, Q31_SHIFT) + magcal_q31_rshift64(magcal_q31_lmul(xf, xf), NU_Q);
        a->fit_w_q24 = magcal_q31_mul64(a->fit_w_q24, lam, Q31_SHIFT) + ((int64_t)1 << NU_Q);
        a->fit_prev_q24 = xf;
        a->flags |= HAVE_FIT_PREV;
        if (in->have_alt) {
            /* sum (nu^2 - nu_alt^2) / s, each term clipped at 16 */
            const int64_t term = magcal_q31_rshift64(
                magcal_q31_lmul(in->nut_q24, in->nut_q24) - magcal_q31_lmul(in->nut_alt_q24, in->nut_alt_q24), NU_Q);
            a->lag_llr_q24 = magcal_q31_mul64(a->lag_llr_q24, lam, Q31_SHIFT) + clamp64(term, LLR_CLIP_Q24);
        }
    }
    if (!settled) {
        return;
    }
    if (f->cfg.drift_window != 0u) {
        if (a->drift_holdoff > 0u) {
            a->drift_holdoff--;
        }
        const int level = drift_test(a, f->cfg.drift_window);
        adapt_bias_rw(f, level);
        a->flags = (level == DRIFT_MISFIT) ? (a->flags | DRIFT_SEEN) : (a->flags & ~DRIFT_SEEN);
    }
    if (f->cfg.duty_lag == MAGCAL_Q31_LAG_AUTO && a->lag_llr_q24 > ((int64_t)f->cfg.fit_lag_llr_q16 << (NU_Q - 16))) {
        a->lag ^= 1u;
        a->lag_llr_q24 = 0;
        if (a->lag_switches < UINT32_MAX) {
            a->lag_switches++;
        }
        inflate_covariance(f);
        r->flags |= MAGCAL_FLAG_LAG_SWITCHED;
    }
    if (f->cfg.jump_window == 0u) {
        return;
    }
    if (a->holdoff > 0u) {
        a->holdoff--;
        return;
    }
    int64_t d[3], tr;
    if (!jump_test(a, f->k.jump_threshold_q16, d, &tr)) {
        return;
    }
    /* open by sd = sqrt(2 |d|^2 + tr) sigma_z; the jump is d sigma_z */
    const int64_t dd = magcal_q31_rshift64(d[0] * d[0] + d[1] * d[1] + d[2] * d[2], 16);
    const uint32_t sf = magcal_q31_isqrt64((uint64_t)(2 * dd + tr) << 16); /* Q16 */
    const int64_t sd = magcal_q31_rshift64((int64_t)sf * in->sz_q28, 16);
    int64_t jump_q28[3];
    for (int i = 0; i < 3; ++i) {
        jump_q28[i] = magcal_q31_rshift64(d[i] * in->sz_q28, 16);
    }
    open_bias(f, sd);
    note_jump(f, jump_q28, t_us);
    r->flags |= MAGCAL_FLAG_BIAS_JUMP;
}

/* MAGCAL_Q31_MISFIT_* bits for the present fit statistics. */
static uint32_t misfit(const magcal_q31_filter_t *f)
{
    const struct magcal_q31_adapt *a = &f->ad;
    uint32_t m = 0u;
    if (a->armed < FIT_MIN_SAMPLES) {
        return 0u;
    }
    if (f->cfg.duty_lag != MAGCAL_Q31_LAG_AUTO && a->lag_llr_q24 > ((int64_t)f->cfg.fit_lag_llr_q16 << (NU_Q - 16))) {
        m |= MAGCAL_Q31_MISFIT_LAG;
    }
    if (a->fit_var_q24 > 0 && a->fit_ac_q24 > magcal_q31_mul64(a->fit_var_q24, (int32_t)f->cfg.fit_autocorr_q16, 16)) {
        m |= MAGCAL_Q31_MISFIT_CORRELATED;
    }
    if ((a->flags & DRIFT_SEEN) != 0u && a->bias_q_scale_q24 >= f->k.bias_q_max_q24) {
        m |= MAGCAL_Q31_MISFIT_DRIFT;
    }
    if (f->cfg.fit_nis_q16 != 0u && a->fit_var_q24 > magcal_q31_mul64(a->fit_w_q24, (int32_t)f->cfg.fit_nis_q16, 16)) {
        m |= MAGCAL_Q31_MISFIT_NOISE;
    }
    /* the noise scale at its upper limit (within 1/1024 of it) */
    const int64_t fmax = (int64_t)f->cfg.noise_scale_max_q16 << 8;
    if (f->cfg.noise_window != 0u && (int64_t)a->noise_scale_q24 >= fmax - (fmax >> NOISE_AT_LIMIT_SHIFT)) {
        m |= MAGCAL_Q31_MISFIT_NOISE;
    }
    return m;
}

/* A run of identical raw readings: 1 once it is stuck_run long. Every
 * reading that reaches the sample checks counts. */
static int stuck_reading(magcal_q31_filter_t *f, const int32_t c[3])
{
    struct magcal_q31_adapt *a = &f->ad;
    if (f->cfg.stuck_run == 0u) {
        return 0;
    }
    if (a->stuck_n > 0u && c[0] == a->stuck_counts[0] && c[1] == a->stuck_counts[1] && c[2] == a->stuck_counts[2]) {
        if (a->stuck_n < f->cfg.stuck_run) {
            a->stuck_n++;
        }
    } else {
        memcpy(a->stuck_counts, c, sizeof(a->stuck_counts));
        a->stuck_n = 1u;
    }
    return a->stuck_n >= f->cfg.stuck_run;
}

/* The reading test (MAGCAL_REJ_SPIKE, or a step that opens the bias
 * covariance), the update, and what its innovation tells the self-checks. */
static magcal_status_t checked_update(magcal_q31_filter_t *f, const magcal_q31_sample_t *s, const int32_t b[3],
                                      const int32_t u[3], int64_t dt_us, magcal_q31_result_t *r)
{
    const int n = (int)f->k.n;
    const int settled = f->track.converged != 0u;
    /* The duty that acted (the lag applied) tells the test when the
     * torquer field changed, whether or not the model has terms for it. */
    const int32_t zero3[3] = {0, 0, 0};
    const int32_t *commanded = zero3;
    const uint8_t lag = lag_in_use(f);
    if (lag == 0u && duty_valid(s->duty_q15)) {
        commanded = s->duty_q15;
    } else if (lag != 0u && f->track.prev_duty_valid != 0u) {
        commanded = f->prev_duty_q15;
    } else {
        /* no duty known: the torquer field is taken as constant */
    }
    const int32_t *k = (settled && n == (int)MAGCAL_MODEL_18) ? &f->x_q28[IDX_K] : NULL;
    uint64_t open_var = 0u;
    const int reading = reading_test(f, b, commanded, k, dt_us, &open_var);
    if (reading == READING_SPIKE) {
        return MAGCAL_REJ_SPIKE;
    }
    if (reading == READING_STEP) {
        /* sd = sqrt(v): Q48 -> Q24 -> Q28 */
        open_bias(f, (int64_t)magcal_q31_isqrt64(open_var) << 4);
        f->ad.last_jump_t_us = s->t_us;
        r->flags |= MAGCAL_FLAG_BIAS_JUMP;
    }
    /* The duty the other lag would use (Q28), when it is valid. */
    int32_t ua[3] = {0, 0, 0};
    const int32_t *d = (lag == 0u) ? f->prev_duty_q15 : s->duty_q15;
    const int have_other =
        (n != (int)MAGCAL_MODEL_9) && ((lag == 0u) ? (f->track.prev_duty_valid != 0u) : duty_valid(s->duty_q15));
    for (int i = 0; have_other && i < 3; ++i) {
        ua[i] = d[i] * (1 << DUTY_Q15_TO_Q28);
    }
    innov_t ai;
    memset(&ai, 0, sizeof(ai));
    const magcal_status_t st = update(f, b, u, have_other ? ua : NULL, href_to_q28(f, s->href_nT_q8), &ai, r);
    if ((st == MAGCAL_OK || st == MAGCAL_REJ_OUTLIER) && ai.valid) {
        after_innovation(f, &ai, settled, s->t_us, dt_us, r);
    }
    return st;
}

/* ------------------------------------------------------------------------
 * Checkpoints, upset check and recovery (as src/magcal_guard.c)
 * ------------------------------------------------------------------------ */

static void take_checkpoint(magcal_q31_filter_t *f)
{
    const int n = (int)f->k.n;
    memset(&f->checkpoint, 0, sizeof(f->checkpoint));
    memcpy(f->checkpoint.x_q28, f->x_q28, (size_t)n * sizeof(f->x_q28[0]));
    memcpy(f->checkpoint.var_q58, f->var_q58, (size_t)n * sizeof(f->var_q58[0]));
    sum_checkpoint(f, f->sum_checkpoint);
    f->track.have_checkpoint = 1u;
}

/* Invariants of an estimate: plausible state, and (when a factor is given)
 * a positive diagonal, so L L^T is positive definite. */
static int estimate_sane(const magcal_q31_filter_t *f, const int32_t *x, const int32_t *L)
{
    const int n = (int)f->k.n;
    if (!state_plausible(f, x)) {
        return 0;
    }
    for (int i = 0; L != NULL && i < n; ++i) {
        if (L[i * n + i] <= 0) {
            return 0;
        }
    }
    return 1;
}

/* Replace a corrupted estimate by the checkpoint, scaled variances inflated
 * MAGCAL_RECOVERY_INFLATION times and capped at 1 (the initial ones),
 * correlations dropped: L = diag(sqrt(min(4 var, 1))); or, failing that,
 * by the initial estimate. */
static void recover_estimate(magcal_q31_filter_t *f)
{
    const int n = (int)f->k.n;
    const uint64_t one_q58 = (uint64_t)1 << 58;
    uint32_t sum[2];
    sum_checkpoint(f, sum);
    if (f->track.have_checkpoint && magcal_sum_equal(sum, f->sum_checkpoint) &&
        estimate_sane(f, f->checkpoint.x_q28, NULL)) {
        memcpy(f->x_q28, f->checkpoint.x_q28, (size_t)n * sizeof(f->x_q28[0]));
        memset(f->L_q31, 0, sizeof(f->L_q31));
        for (int i = 0; i < n; ++i) {
            const uint64_t v = f->checkpoint.var_q58[i];
            const uint64_t w =
                (v == 0u || v > one_q58 / MAGCAL_RECOVERY_INFLATION) ? one_q58 : v * MAGCAL_RECOVERY_INFLATION;
            const uint32_t r = magcal_q31_isqrt64(w << 4);
            f->L_q31[i * n + i] = (r > (uint32_t)INT32_MAX) ? INT32_MAX : (int32_t)r;
        }
        resync_var(f);
    } else {
        initial_estimate(f);
    }
    memset(f->prev_duty_q15, 0, sizeof(f->prev_duty_q15));
    f->track.prev_duty_valid = 0u;
    f->pn_acc_us = 0;
    adapt_reset(f); /* the self-checks start again, as the float filter's */
    seal_state(f);
}

magcal_status_t magcal_q31_check(magcal_q31_filter_t *filt, uint8_t *recovered)
{
    if (recovered != NULL) {
        *recovered = 0u;
    }
    if (filt == NULL) {
        return MAGCAL_ERR_NULL;
    }
    const magcal_status_t ost = filter_open(filt);
    if (ost != MAGCAL_OK) {
        return ost;
    }
    uint32_t sum[2];
    int fixed = 0;
    sum_derived(filt, sum);
    if (!magcal_sum_equal(sum, filt->sum_derived) || filt->k.n != (uint32_t)filt->cfg.model) {
        derive(filt); /* the intact configuration passed init */
        sum_derived(filt, filt->sum_derived);
        fixed = 1;
    }
    sum_state(filt, sum);
    if (!magcal_sum_equal(sum, filt->sum_state) || !estimate_sane(filt, filt->x_q28, filt->L_q31)) {
        recover_estimate(filt);
        fixed = 1;
    }
    if (fixed) {
        filt->track.counters.recoveries++;
        if (recovered != NULL) {
            *recovered = 1u;
        }
    }
    return MAGCAL_OK;
}

magcal_status_t magcal_q31_recover_config(magcal_q31_filter_t *filt, const magcal_q31_config_t *cfg)
{
    if (filt == NULL || cfg == NULL) {
        return MAGCAL_ERR_NULL;
    }
    if (!magcal_magic_repair(&filt->magic, Q31_MAGIC)) {
        return MAGCAL_ERR_NOT_INIT;
    }
    magcal_status_t st = validate_config(cfg);
    if (st != MAGCAL_OK) {
        return st;
    }
    if ((uint32_t)cfg->model != filt->k.n && (uint32_t)cfg->model != (uint32_t)filt->cfg.model) {
        return MAGCAL_ERR_CFG_MODEL;
    }
    /* A refused configuration leaves the filter as it was. */
    magcal_q31_config_t old;
    memcpy(&old, &filt->cfg, sizeof(old));
    memmove(&filt->cfg, cfg, sizeof(filt->cfg));
    filt->cfg.integrity_check = (filt->cfg.integrity_check != 0u) ? MAGCAL_INTEGRITY_ON : 0u;
    st = derive_checked(filt);
    if (st != MAGCAL_OK) {
        memcpy(&filt->cfg, &old, sizeof(filt->cfg));
        derive(filt);
        sum_derived(filt, filt->sum_derived);
        return st;
    }
    sum_cfg(filt, filt->sum_cfg);
    filt->track.counters.recoveries++;
    return MAGCAL_OK;
}

/* ------------------------------------------------------------------------
 * Step
 * ------------------------------------------------------------------------ */

/* The duty that acted on this sample, Q28 (zero for model 9). */
static void acting_duty(const magcal_q31_filter_t *f, const magcal_q31_sample_t *s, int32_t u[3])
{
    const magcal_duty_source_t src = magcal_model_duty_source((int)f->k.n, lag_in_use(f));
    const int32_t *d = (src == MAGCAL_DUTY_PREVIOUS) ? f->prev_duty_q15 : s->duty_q15;
    for (int i = 0; i < 3; ++i) {
        u[i] = (src != MAGCAL_DUTY_NONE && d[i] >= -MAGCAL_Q31_DUTY_ONE && d[i] <= MAGCAL_Q31_DUTY_ONE)
                   ? d[i] * (1 << DUTY_Q15_TO_Q28)
                   : 0;
    }
}

/* Calibrated field of this sample with the current estimate. */
static void report_calibrated(const magcal_q31_filter_t *f, const magcal_q31_sample_t *s, const int32_t b[3],
                              const int32_t u[3], magcal_q31_result_t *r)
{
    int32_t y[3];
    const int32_t zero3[3] = {0, 0, 0};
    if (corrected_field(f->x_q28, (int)f->k.n, 1, b, u, y) == 0) {
        const int32_t z = norm3_q28(y, zero3, 1);
        for (int i = 0; i < 3; ++i) {
            r->b_cal_nT_q8[i] = q28_to_nt_q8(y[i], f->cfg.field_norm_nT);
        }
        if (z >= 0) {
            r->residual_nT_q8 = q28_to_nt_q8((int64_t)z - href_to_q28(f, s->href_nT_q8), f->cfg.field_norm_nT);
            r->flags |= MAGCAL_FLAG_CAL_VALID;
        }
    }
}

magcal_status_t magcal_q31_step(magcal_q31_filter_t *filt, const magcal_q31_sample_t *sample,
                                magcal_q31_result_t *result)
{
    magcal_q31_result_t local = {MAGCAL_OK, 0u, {0, 0, 0}, 0, 0, 0u};
    magcal_q31_result_t *r = (result != NULL) ? result : &local;
    if (filt == NULL || sample == NULL) {
        return MAGCAL_ERR_NULL;
    }
    if (!magcal_magic_repair(&filt->magic, Q31_MAGIC)) {
        return MAGCAL_ERR_NOT_INIT;
    }
    memset(r, 0, sizeof(*r));
    if (filt->cfg.integrity_check != 0u) {
        uint8_t recovered = 0u;
        const magcal_status_t chk = magcal_q31_check(filt, &recovered);
        if (chk != MAGCAL_OK) {
            r->status = chk;
            return chk;
        }
        if (recovered) {
            r->flags |= MAGCAL_FLAG_SEU_RECOVERED;
        }
    } else if (!magcal_model_valid((magcal_model_t)filt->k.n, NMAX)) {
        /* Checking off still bounds the state count, as every accessor
         * does: every loop and index of the step uses it (finding H5-1). */
        r->status = MAGCAL_ERR_CORRUPT_STATE;
        return MAGCAL_ERR_CORRUPT_STATE;
    } else {
        /* checking off and the state count within its bounds */
    }
    magcal_track_t *t = &filt->track;
    t->counters.samples++;

    int32_t u[3];
    acting_duty(filt, sample, u);

    uint64_t dt_us = 0u;
    const magcal_status_t time_st = magcal_track_check_time(t, sample->t_us, filt->k.max_gap_us, &dt_us);
    magcal_status_t sample_st = time_st;
    magcal_status_t st = time_st;
    if (time_st == MAGCAL_REJ_TIME_JUMP) {
        (void)add_process_noise(filt, filt->k.max_gap_us);
    }
    int32_t b[3] = {0, 0, 0};
    if (time_st == MAGCAL_OK) {
        /* Converted only within the sensor range: beyond it c G can
         * overflow int64; check_sample then refuses the counts. */
        if (counts_valid(filt, sample->b_counts)) {
            for (int i = 0; i < 3; ++i) {
                b[i] = counts_to_q28(filt, sample->b_counts[i]);
            }
        }
        const int stuck = stuck_reading(filt, sample->b_counts);
        sample_st = check_sample(filt, sample, b);
        if (sample_st == MAGCAL_OK && stuck) {
            sample_st = MAGCAL_REJ_STUCK;
        }
        st = sample_st;
        if (sample_st == MAGCAL_OK) {
            predict(filt, (int64_t)dt_us);
            st = checked_update(filt, sample, b, u, (int64_t)dt_us, r);
        }
    }
    if (sample_st != MAGCAL_OK) {
        reading_restart(filt);
    }
    magcal_track_clock(t, sample->t_us, time_st, sample_st);

    /* The duty commanded now acts on the next sample (lag 1). */
    t->prev_duty_valid = (uint8_t)duty_valid(sample->duty_q15);
    if (t->prev_duty_valid) {
        memcpy(filt->prev_duty_q15, sample->duty_q15, sizeof(filt->prev_duty_q15));
    }

    if (magcal_track_tally(t, st, filt->cfg.divergence_rejects)) {
        inflate_covariance(filt);
        r->flags |= MAGCAL_FLAG_COV_INFLATED;
    }
    if (magcal_track_checkpoint_due(t, st)) {
        take_checkpoint(filt);
    }
    filt->ad.mismatch = misfit(filt);
    seal_state(filt);
    /* Converged is claimed only while the model fits the data. */
    t->converged = (uint8_t)is_converged(filt);
    if (filt->ad.mismatch != 0u) {
        r->flags |= MAGCAL_FLAG_MODEL_MISMATCH;
    } else if (t->converged) {
        r->flags |= MAGCAL_FLAG_CONVERGED;
    }
    if (magcal_model_cal_valid(st)) {
        report_calibrated(filt, sample, b, u, r);
    }
    r->status = st;
    return st;
}

/* ------------------------------------------------------------------------
 * Queries
 * ------------------------------------------------------------------------ */

magcal_status_t magcal_q31_get_estimate(const magcal_q31_filter_t *filt, magcal_q31_estimate_t *est)
{
    if (filt == NULL || est == NULL) {
        return MAGCAL_ERR_NULL;
    }
    const magcal_status_t vst = filter_verify(filt);
    if (vst != MAGCAL_OK) {
        return vst;
    }
    const int n = (int)filt->k.n;
    const uint32_t norm = filt->cfg.field_norm_nT;
    int32_t val[NMAX] = {0}, sig[NMAX] = {0};
    memset(est, 0, sizeof(*est));
    est->model = filt->cfg.model;
    for (int i = 0; i < n; ++i) {
        /* sigma_i = s0_i sqrt(P~_ii): Q29 from Q58, times Q31 -> Q31 */
        const uint32_t st = magcal_q31_isqrt64(scaled_var_q58(filt, i));
        const int64_t s_q31 = magcal_q31_rshift64((int64_t)filt->k.s0_q31[i] * (int64_t)st, 29);
        if (magcal_model_group(i) == MAGCAL_GROUP_D) {
            val[i] = magcal_q31_sat32((int64_t)filt->x_q28[i] * 4);
            sig[i] = magcal_q31_sat32(s_q31 >> 1);
        } else {
            val[i] = q28_to_nt_q8(filt->x_q28[i], norm);
            sig[i] = magcal_q31_sat32(magcal_q31_rshift64(s_q31 * (int64_t)norm, 23));
        }
    }
    for (int i = 0; i < N_BIAS; ++i) {
        est->bias_nT_q8[i] = val[IDX_B + i];
        est->bias_sigma_nT_q8[i] = sig[IDX_B + i];
    }
    for (int i = 0; i < N_D; ++i) {
        est->D_q30[i] = val[IDX_D + i];
        est->D_sigma_q30[i] = sig[IDX_D + i];
    }
    for (int i = 0; i < 3; ++i) {
        for (int j = 0; j < 3; ++j) {
            const int k = magcal_model_k_slot(n, i, j);
            if (k >= 0) {
                est->K_nT_q8[i][j] = val[k];
                est->K_sigma_nT_q8[i][j] = sig[k];
            }
        }
    }
    /* From the sealed covariance, not track.converged (no checksum covers
     * the bookkeeping: one flip there must not change the answer). */
    est->converged = (is_converged(filt) && filt->ad.mismatch == 0u) ? 1u : 0u;
    return MAGCAL_OK;
}

magcal_status_t magcal_q31_get_adapt(const magcal_q31_filter_t *filt, magcal_q31_adapt_info_t *info)
{
    if (filt == NULL || info == NULL) {
        return MAGCAL_ERR_NULL;
    }
    const magcal_status_t vst = filter_verify(filt);
    if (vst != MAGCAL_OK) {
        return vst;
    }
    const struct magcal_q31_adapt *a = &filt->ad;
    memset(info, 0, sizeof(*info));
    info->jumps = a->jumps;
    info->last_jump_t_us = a->last_jump_t_us;
    for (int i = 0; i < 3; ++i) {
        info->last_jump_nT_q8[i] = q28_to_nt_q8(a->last_jump_q28[i], filt->cfg.field_norm_nT);
    }
    /* ratios of the running sums, Q16 (sums below 2^44: no overflow) */
    if (a->fit_var_q24 > 0) {
        info->autocorr_q16 = magcal_q31_sat32((a->fit_ac_q24 * Q16_ONE) / a->fit_var_q24);
    }
    if (a->fit_w_q24 > 0) {
        info->mean_nis_q16 = (uint32_t)magcal_q31_sat32((a->fit_var_q24 * Q16_ONE) / a->fit_w_q24);
    }
    info->lag_evidence_q16 = magcal_q31_sat32(magcal_q31_rshift64(a->lag_llr_q24, NU_Q - 16));
    info->fit_samples = a->armed;
    info->mismatch = a->mismatch;
    info->noise_scale_q16 = (uint32_t)a->noise_scale_q24 >> 8;
    for (int i = 0; i < 3; ++i) {
        /* sigma_i f: nT times Q24 -> nT Q8 (below 10,000 x 100 x 2^8) */
        info->noise_nT_q8[i] =
            (uint32_t)(((uint64_t)filt->cfg.sensor_noise_nT[i] * (uint32_t)a->noise_scale_q24) >> 16);
        info->bias_drift_nT_h_q8[i] = q28_to_nt_q8(a->drift_rate_q28[i], filt->cfg.field_norm_nT);
    }
    {
        /* rw sqrt(q): the root of a Q24 factor is Q12 */
        const uint64_t rw =
            ((uint64_t)filt->cfg.bias_rw_unT_sqrt_s * magcal_q31_isqrt64((uint64_t)a->bias_q_scale_q24)) >> (NU_Q / 2);
        info->bias_rw_unT_sqrt_s = (rw > UINT32_MAX) ? UINT32_MAX : (uint32_t)rw;
    }
    info->lag_switches = a->lag_switches;
    info->lag = lag_in_use(filt);
    return MAGCAL_OK;
}

magcal_status_t magcal_q31_get_counters(const magcal_q31_filter_t *filt, magcal_counters_t *counters)
{
    if (filt == NULL || counters == NULL) {
        return MAGCAL_ERR_NULL;
    }
    if (!magcal_magic_ok(filt->magic, Q31_MAGIC)) {
        return MAGCAL_ERR_NOT_INIT;
    }
    *counters = filt->track.counters;
    return MAGCAL_OK;
}

magcal_status_t magcal_q31_apply(const magcal_q31_filter_t *filt, const int32_t b_counts[3], const int32_t duty_q15[3],
                                 int32_t b_cal_nT_q8[3])
{
    if (filt == NULL || b_counts == NULL || b_cal_nT_q8 == NULL) {
        return MAGCAL_ERR_NULL;
    }
    const magcal_status_t vst = filter_verify(filt);
    if (vst != MAGCAL_OK) {
        return vst;
    }
    const int32_t zero3[3] = {0, 0, 0};
    const int32_t *du = (duty_q15 != NULL) ? duty_q15 : zero3;
    if (!counts_valid(filt, b_counts) || !duty_valid(du)) {
        return MAGCAL_ERR_ARG;
    }
    int32_t b[3], u[3], y[3];
    for (int i = 0; i < 3; ++i) {
        b[i] = counts_to_q28(filt, b_counts[i]);
        u[i] = du[i] * (1 << DUTY_Q15_TO_Q28);
    }
    (void)corrected_field(filt->x_q28, (int)filt->k.n, 1, b, u, y);
    for (int i = 0; i < 3; ++i) {
        b_cal_nT_q8[i] = q28_to_nt_q8(y[i], filt->cfg.field_norm_nT);
    }
    return MAGCAL_OK;
}

/* ------------------------------------------------------------------------
 * Persistence (the framing is src/magcal_persist.c, as for the float filter)
 * ------------------------------------------------------------------------ */

/* The adaptation block at the start of the payload (7 u32): its version,
 * the noise scale f and the f the factor was made for (Q24), the
 * innovations the scale has seen, the duty lag in use, the bias
 * random-walk factor (Q24, low and high words). A buffer without it (the
 * payload before this block existed) still restores; the adaptation then
 * starts again as configured. */
#define SAVE_ADAPT_VERSION 1u
#define SAVE_ADAPT_WORDS 7u
#define SAVE_ADAPT_BYTES 28u /* SAVE_ADAPT_WORDS u32 */
#define LIM_SAVED_SCALE_Q24 ((uint32_t)LIM_NOISE_SCALE_MAX_Q16 << 8)
#define LIM_SAVED_Q_Q24 (((uint64_t)LIM_DRIFT_RW_MAX * LIM_DRIFT_RW_MAX) << NU_Q)
/* The header's payload size (src/magcal_persist.h: the header's last u32). */
#define SAVE_PAYLOAD_SIZE_AT (MAGCAL_PERSIST_HEADER_BYTES - 4u)

static uint32_t payload_bytes(uint32_t n)
{
    return SAVE_ADAPT_BYTES + magcal_persist_estimate_bytes(n, (uint32_t)sizeof(int32_t));
}

/* The payload without the adaptation block. */
static uint32_t payload_bytes_plain(uint32_t n)
{
    return magcal_persist_estimate_bytes(n, (uint32_t)sizeof(int32_t));
}

static void put_adapt(uint8_t *p, const struct magcal_q31_adapt *a)
{
    const uint64_t q = (uint64_t)a->bias_q_scale_q24;
    const uint32_t w[SAVE_ADAPT_WORDS] = {
        SAVE_ADAPT_VERSION,          (uint32_t)a->noise_scale_q24, (uint32_t)a->noise_scale_p_q24, a->noise_n, a->lag,
        (uint32_t)(q & 0xFFFFFFFFu), (uint32_t)(q >> 32)};
    for (uint32_t i = 0; i < SAVE_ADAPT_WORDS; ++i) {
        magcal_persist_put_u32(p + (size_t)4u * i, w[i]);
    }
}

/* What a saved adaptation block holds, checked. */
typedef struct {
    int32_t f_q24, fp_q24;
    uint32_t noise_n, lag;
    int64_t q_q24;
} saved_adapt_t;

/* MAGCAL_OK, MAGCAL_ERR_PERSIST_VERSION (another block version) or
 * MAGCAL_ERR_PERSIST_VALUE (a value no filter writes); the scales are then
 * held within this filter's limits. */
static magcal_status_t get_adapt(const magcal_q31_filter_t *f, const uint8_t *p, saved_adapt_t *out)
{
    uint32_t w[SAVE_ADAPT_WORDS];
    for (uint32_t i = 0; i < SAVE_ADAPT_WORDS; ++i) {
        w[i] = magcal_persist_get_u32(p + (size_t)4u * i);
    }
    if (w[0] != SAVE_ADAPT_VERSION) {
        return MAGCAL_ERR_PERSIST_VERSION;
    }
    const uint64_t q = ((uint64_t)w[6] << 32) | w[5];
    if (w[1] == 0u || w[1] > LIM_SAVED_SCALE_Q24 || w[2] == 0u || w[2] > LIM_SAVED_SCALE_Q24 || w[4] > 1u ||
        (f->cfg.duty_lag != MAGCAL_Q31_LAG_AUTO && w[4] != (uint32_t)f->cfg.duty_lag) || q < (uint64_t)Q24_ONE ||
        q > LIM_SAVED_Q_Q24) {
        return MAGCAL_ERR_PERSIST_VALUE;
    }
    const int32_t lo = (int32_t)(f->cfg.noise_scale_min_q16 << 8), hi = (int32_t)(f->cfg.noise_scale_max_q16 << 8);
    const int32_t fs = (int32_t)w[1];
    out->lag = w[4];
    /* a filter that does not learn the noise or the drift keeps 1 */
    if (f->cfg.noise_window != 0u) {
        out->f_q24 = (fs > hi) ? hi : ((fs < lo) ? lo : fs);
        out->fp_q24 = (int32_t)w[2];
        out->noise_n = w[3];
    }
    if (f->cfg.drift_window != 0u) {
        out->q_q24 = ((int64_t)q > f->k.bias_q_max_q24) ? f->k.bias_q_max_q24 : (int64_t)q;
    }
    return MAGCAL_OK;
}

/* What the saved numbers mean: the state is divided by field_norm_nT, K is
 * per unit of the duty that acted (lag), and the factor is that of the
 * state scaled by the initial sigmas, so the hash covers those too. */
static void meaning_of(const magcal_q31_filter_t *f, magcal_persist_meaning_t *m)
{
    const magcal_q31_config_t *c = &f->cfg;
    const uint32_t fields[6] = {(uint32_t)c->model,    (uint32_t)c->duty_lag, c->field_norm_nT,
                                c->init_bias_sigma_nT, c->init_d_sigma_q30,   c->init_k_sigma_nT};
    m->field_norm_mnT = c->field_norm_nT * 1000u;
    m->duty_lag = c->duty_lag;
    m->config_hash = magcal_persist_hash(MAGCAL_PERSIST_HASH_SEED, fields, (uint32_t)sizeof(fields));
}

uint32_t magcal_q31_save_size(const magcal_q31_filter_t *filt)
{
    if (filt == NULL || filter_verify(filt) != MAGCAL_OK) {
        return 0u;
    }
    return magcal_persist_size(payload_bytes(filt->k.n));
}

magcal_status_t magcal_q31_save(const magcal_q31_filter_t *filt, uint8_t *buf, uint32_t len, uint32_t *written)
{
    if (written != NULL) {
        *written = 0u;
    }
    if (filt == NULL || buf == NULL) {
        return MAGCAL_ERR_NULL;
    }
    const magcal_status_t vst = filter_verify(filt);
    if (vst != MAGCAL_OK) {
        return vst;
    }
    const uint32_t n = filt->k.n;
    const uint32_t payload = payload_bytes(n);
    uint8_t *p = NULL;
    const magcal_status_t st =
        magcal_persist_begin(buf, len, (uint8_t)n, (uint8_t)MAGCAL_PERSIST_SCALAR_Q31, payload, &p);
    if (st != MAGCAL_OK) {
        return st;
    }
    magcal_persist_meaning_t meaning;
    meaning_of(filt, &meaning);
    put_adapt(p, &filt->ad);
    p = magcal_persist_put_estimate(p + SAVE_ADAPT_BYTES, filt->x_q28, filt->L_q31, n, (uint32_t)sizeof(int32_t),
                                    &meaning);
    magcal_persist_put_u32(p, filt->track.counters.used);
    magcal_persist_end(buf, payload);
    if (written != NULL) {
        *written = magcal_persist_size(payload);
    }
    return MAGCAL_OK;
}

magcal_status_t magcal_q31_restore(magcal_q31_filter_t *filt, const uint8_t *buf, uint32_t len)
{
    if (filt == NULL || buf == NULL) {
        return MAGCAL_ERR_NULL;
    }
    /* The configuration must be intact, the derived constants (the state
     * count) and the estimate are recovered first: a refused buffer leaves
     * a sane filter. */
    if (!magcal_magic_repair(&filt->magic, Q31_MAGIC)) {
        return MAGCAL_ERR_NOT_INIT;
    }
    if (filt->cfg.integrity_check != 0u) {
        const magcal_status_t cst = magcal_q31_check(filt, NULL);
        if (cst != MAGCAL_OK) {
            return cst;
        }
    } else if (!magcal_model_valid((magcal_model_t)filt->k.n, NMAX)) {
        return MAGCAL_ERR_CORRUPT_STATE;
    }
    const uint32_t n = filt->k.n;
    const uint8_t *p = NULL;
    magcal_persist_meaning_t meaning;
    meaning_of(filt, &meaning);
    /* the payload with the adaptation block, or without it (an older save) */
    const int plain = len >= MAGCAL_PERSIST_HEADER_BYTES &&
                      magcal_persist_get_u32(buf + SAVE_PAYLOAD_SIZE_AT) == payload_bytes_plain(n);
    magcal_status_t st = magcal_persist_open(buf, len, (uint8_t)n, (uint8_t)MAGCAL_PERSIST_SCALAR_Q31, &meaning,
                                             plain ? payload_bytes_plain(n) : payload_bytes(n), &p);
    if (st != MAGCAL_OK) {
        return st;
    }
    saved_adapt_t sa = {Q24_ONE, Q24_ONE, 0u, (filt->cfg.duty_lag == 1u) ? 1u : 0u, (int64_t)Q24_ONE};
    if (!plain) {
        st = get_adapt(filt, p, &sa);
        if (st != MAGCAL_OK) {
            return st;
        }
        p += SAVE_ADAPT_BYTES;
    }
    /* Into the workspace first (the candidate state and the rows of L are
     * checked before anything of the filter changes). */
    int32_t *x = filt->cand_q28;
    memcpy(x, p, (size_t)n * sizeof(int32_t));
    p += n * sizeof(int32_t);
    if (!state_plausible(filt, x)) {
        return MAGCAL_ERR_PERSIST_VALUE;
    }
    const uint8_t *lrows = p;
    for (uint32_t i = 0; i < n; ++i) {
        int32_t d;
        memcpy(&d, lrows + ((size_t)i * (i + 1u) / 2u + i) * sizeof(int32_t), sizeof(d));
        if (d <= 0) {
            return MAGCAL_ERR_PERSIST_VALUE;
        }
    }
    memcpy(filt->x_q28, x, (size_t)n * sizeof(int32_t));
    memset(filt->L_q31, 0, sizeof(filt->L_q31));
    for (uint32_t i = 0; i < n; ++i) {
        memcpy(&filt->L_q31[(size_t)i * n], p, (size_t)(i + 1u) * sizeof(int32_t));
        p += (i + 1u) * sizeof(int32_t);
    }
    resync_var(filt);
    filt->track.counters.used = magcal_persist_get_u32(p + MAGCAL_PERSIST_MEANING_BYTES);
    filt->track.have_time = 0u;
    filt->track.prev_duty_valid = 0u;
    filt->track.reject_run = 0u;
    filt->pn_acc_us = 0;
    filt->track.converged = (uint8_t)is_converged(filt);
    filt->ad.noise_scale_q24 = sa.f_q24;
    filt->ad.noise_scale_p_q24 = sa.fp_q24;
    filt->ad.noise_n = sa.noise_n;
    filt->ad.lag = sa.lag;
    filt->ad.bias_q_scale_q24 = sa.q_q24;
    reading_restart(filt);
    take_checkpoint(filt);
    seal_state(filt);
    return MAGCAL_OK;
}
