/* SPDX-License-Identifier: Apache-2.0 */
/* Configuration of the float filter: defaults, the checks of magcal_init
 * (shared with the batch), and the constants and initial estimate derived
 * from a valid configuration. */
#include <string.h>

#include "magcal_adapt_int.h"
#include "magcal_float.h"

/* Validation limits of the configuration (the shared ones: magcal_model.h). */
#define LIM_FIELD_NORM_MIN ((magcal_real_t)MAGCAL_LIM_FIELD_NORM_MIN_NT)
#define LIM_FIELD_NORM_MAX ((magcal_real_t)MAGCAL_LIM_FIELD_NORM_MAX_NT)
#define LIM_NOISE_MAX_NT ((magcal_real_t)MAGCAL_LIM_NOISE_MAX_NT)
/* Smallest sensor noise relative to field_norm_nT: in float32 0.2 nT at
 * 50,000 nT (twice the smallest that kept P positive definite); none in
 * float64. */
#if MAGCAL_REAL_IS_DOUBLE
#define LIM_NOISE_MIN_REL MAGCAL_R(0.0)
#else
#define LIM_NOISE_MIN_REL MAGCAL_R(4e-6)
#endif
#define LIM_REF_REL_MAX MAGCAL_RATIO(MAGCAL_LIM_REF_REL_NUM, MAGCAL_LIM_REF_REL_DEN)
#define LIM_ALPHA_MAX ((magcal_real_t)MAGCAL_LIM_UKF_ALPHA_MAX)
/* Sigmas (initial, loaded, convergence thresholds) and random walks are kept
 * in ranges whose normalised squares are normal numbers in float32 for any
 * field_norm_nT, so no variance over- or underflows (the sigma ranges:
 * src/magcal_float.h, with magcal_variance_range). */
#define LIM_SIGMA_NT_MIN MAGCAL_SIGMA_NT_MIN
#define LIM_SIGMA_NT_MAX MAGCAL_SIGMA_NT_MAX
#define LIM_D_SIGMA_MIN MAGCAL_D_SIGMA_MIN
#define LIM_D_SIGMA_MAX MAGCAL_D_SIGMA_MAX
#define LIM_RW_NT_MAX MAGCAL_R(1e4)
#define LIM_D_RW_MAX MAGCAL_R(1.0)
/* Longest max_gap_s: its whole seconds must fit an int32 (conversions
 * between float and 64-bit integers would pull double-precision helpers
 * into a float32 build). */
#define LIM_MAX_GAP_S MAGCAL_R(1e9)
/* Term settings (magcal_terms_config_t documents each). */
#define LIM_TEMP_ABS_C MAGCAL_R(1000.0)
#define LIM_TEMP_SCALE_MIN_C MAGCAL_R(0.01)
#define LIM_TEMP_SCALE_MAX_C MAGCAL_R(1000.0)
#define LIM_AUX_SCALE_MIN MAGCAL_R(1e-6)
#define LIM_AUX_SCALE_MAX MAGCAL_R(1e6)
#define LIM_AUX_MAX MAGCAL_R(1e9)
/* Term defaults (physical units). */
#define DEF_TEMP_REF_C MAGCAL_R(20.0)
#define DEF_TEMP_SCALE_C MAGCAL_R(10.0)
#define DEF_TEMP_MIN_C MAGCAL_R(-80.0)
#define DEF_TEMP_MAX_C MAGCAL_R(150.0)
#define DEF_AUX_SCALE MAGCAL_R(1.0)
#define DEF_AUX_MAX MAGCAL_R(1000.0)
#define DEF_HOLD_S MAGCAL_R(60.0)
#define DEF_TEMP_DEADBAND_C MAGCAL_R(0.25)
#define LIM_TEMP_DEADBAND_C MAGCAL_R(10.0)
#define DEF_TEMP_BIAS_SIGMA_NT_C MAGCAL_R(50.0)
#define DEF_TEMP_D_SIGMA_C MAGCAL_R(5e-4)
#define DEF_AUX_G_SIGMA_NT MAGCAL_R(1000.0)
#define DEF_MAX_TEMP_BIAS_NT_C MAGCAL_R(2000.0)
#define DEF_MAX_TEMP_D_C MAGCAL_R(0.01)
#define DEF_MAX_AUX_G_NT MAGCAL_R(20000.0)
/* Misalignment (rad): prior, bound; the small-angle range of the vector
 * update's linearisation (docs/attitude.md). */
#define DEF_MISALIGN_SIGMA_RAD MAGCAL_R(0.05)
#define DEF_MAX_MISALIGN_RAD MAGCAL_R(0.2)
#define LIM_MISALIGN_RAD MAGCAL_R(0.5)
#define LIM_MISALIGN_RW MAGCAL_R(1e-3)

magcal_status_t magcal_config_default(magcal_config_t *cfg, magcal_model_t model)
{
    if (cfg == NULL) {
        return MAGCAL_ERR_NULL;
    }
    memset(cfg, 0, sizeof(*cfg));
    cfg->model = model;
    cfg->duty_lag = 0u;
    cfg->field_norm_nT = (magcal_real_t)MAGCAL_DEF_FIELD_NORM_NT;
    for (int i = 0; i < 3; ++i) {
        cfg->sensor_noise_nT[i] = (magcal_real_t)MAGCAL_DEF_SENSOR_NOISE_NT;
    }
    cfg->ref_sigma_nT = (magcal_real_t)MAGCAL_DEF_REF_SIGMA_NT;
    cfg->ref_sigma_rel = MAGCAL_R(0.0);
    cfg->bias_rw_nT_sqrt_s = MAGCAL_RATIO(MAGCAL_DEF_BIAS_RW_NUM, MAGCAL_DEF_BIAS_RW_DEN);
    cfg->d_rw_sqrt_s = MAGCAL_RATIO(MAGCAL_DEF_D_RW_NUM, MAGCAL_DEF_D_RW_DEN);
    cfg->k_rw_nT_sqrt_s = MAGCAL_RATIO(MAGCAL_DEF_K_RW_NUM, MAGCAL_DEF_K_RW_DEN);
    cfg->gate_nis = (magcal_real_t)MAGCAL_DEF_GATE_NIS;
    cfg->ukf_alpha = (magcal_real_t)MAGCAL_DEF_UKF_ALPHA;
    cfg->ukf_beta = (magcal_real_t)MAGCAL_DEF_UKF_BETA;
    cfg->ukf_kappa = (magcal_real_t)MAGCAL_DEF_UKF_KAPPA;
    cfg->init_bias_sigma_nT = (magcal_real_t)MAGCAL_DEF_INIT_BIAS_SIGMA_NT;
    cfg->init_d_sigma = MAGCAL_RATIO(MAGCAL_DEF_INIT_D_SIGMA_NUM, MAGCAL_DEF_INIT_D_SIGMA_DEN);
    cfg->init_k_sigma_nT = (magcal_real_t)MAGCAL_DEF_INIT_K_SIGMA_NT;
    cfg->max_bias_nT = (magcal_real_t)MAGCAL_DEF_MAX_BIAS_NT;
    cfg->eig_min = MAGCAL_RATIO(MAGCAL_DEF_EIG_MIN_NUM, MAGCAL_DEF_EIG_MIN_DEN);
    cfg->eig_max = (magcal_real_t)MAGCAL_DEF_EIG_MAX;
    cfg->max_k_nT = (magcal_real_t)MAGCAL_DEF_MAX_K_NT;
    cfg->sensor_range_nT = (magcal_real_t)MAGCAL_DEF_SENSOR_RANGE_NT;
    cfg->href_min_nT = (magcal_real_t)MAGCAL_DEF_HREF_MIN_NT;
    cfg->href_max_nT = (magcal_real_t)MAGCAL_DEF_HREF_MAX_NT;
    cfg->max_gap_s = (magcal_real_t)MAGCAL_DEF_MAX_GAP_S;
    cfg->conv_bias_sigma_nT = (magcal_real_t)MAGCAL_DEF_CONV_BIAS_SIGMA_NT;
    cfg->conv_d_sigma = MAGCAL_RATIO(MAGCAL_DEF_CONV_D_SIGMA_NUM, MAGCAL_DEF_CONV_D_SIGMA_DEN);
    cfg->conv_k_sigma_nT = (magcal_real_t)MAGCAL_DEF_CONV_K_SIGMA_NT;
    cfg->conv_min_used = MAGCAL_DEF_CONV_MIN_USED;
    cfg->divergence_rejects = MAGCAL_DEF_DIVERGENCE_REJECTS;
    cfg->divergence_inflation = (magcal_real_t)MAGCAL_DEF_DIVERGENCE_INFLATION;
    magcal_adapt_defaults(cfg); /* adaptive: the self-check settings */
    cfg->integrity_check = 1u;
    cfg->ukf_transform = MAGCAL_UKF_MEASUREMENT;
    cfg->aux.terms = 0u;
    cfg->aux.temp_ref_C = DEF_TEMP_REF_C;
    cfg->aux.temp_scale_C = DEF_TEMP_SCALE_C;
    cfg->aux.temp_min_C = DEF_TEMP_MIN_C;
    cfg->aux.temp_max_C = DEF_TEMP_MAX_C;
    for (int j = 0; j < 2; ++j) {
        cfg->aux.aux_scale[j] = DEF_AUX_SCALE;
        cfg->aux.aux_max[j] = DEF_AUX_MAX;
    }
    cfg->aux.hold_s = DEF_HOLD_S;
    cfg->aux.temp_deadband_C = DEF_TEMP_DEADBAND_C;
    cfg->aux.init_temp_bias_sigma_nT_C = DEF_TEMP_BIAS_SIGMA_NT_C;
    cfg->aux.init_temp_D_sigma_C = DEF_TEMP_D_SIGMA_C;
    cfg->aux.init_aux_G_sigma_nT = DEF_AUX_G_SIGMA_NT;
    cfg->aux.max_temp_bias_nT_C = DEF_MAX_TEMP_BIAS_NT_C;
    cfg->aux.max_temp_D_C = DEF_MAX_TEMP_D_C;
    cfg->aux.max_aux_G_nT = DEF_MAX_AUX_G_NT;
    cfg->aux.init_misalign_sigma_rad = DEF_MISALIGN_SIGMA_RAD;
    cfg->aux.misalign_rw = MAGCAL_R(0.0);
    cfg->aux.max_misalign_rad = DEF_MAX_MISALIGN_RAD;
    return magcal_model_valid(model, MAGCAL_MAX_MODEL) ? MAGCAL_OK : MAGCAL_ERR_CFG_MODEL;
}

int magcal_in_range(magcal_real_t v, magcal_real_t lo, magcal_real_t hi)
{
    return magcal_finite(v) && v >= lo && v <= hi;
}

static int positive(magcal_real_t v)
{
    return magcal_finite(v) && v > MAGCAL_R(0.0);
}

static int non_negative(magcal_real_t v)
{
    return magcal_finite(v) && v >= MAGCAL_R(0.0);
}

int magcal_sigmas_in_range(magcal_real_t bias_nT, magcal_real_t d, magcal_real_t k_nT)
{
    return magcal_in_range(bias_nT, LIM_SIGMA_NT_MIN, LIM_SIGMA_NT_MAX) &&
           magcal_in_range(d, LIM_D_SIGMA_MIN, LIM_D_SIGMA_MAX) &&
           magcal_in_range(k_nT, LIM_SIGMA_NT_MIN, LIM_SIGMA_NT_MAX);
}

/* The normalised one-sigma of each term kind (c_b and G like the bias,
 * c_D like D) from its physical value. */
magcal_real_t magcal_term_sigma(const magcal_config_t *c, int k)
{
    const magcal_terms_config_t *a = &c->aux;
    const magcal_real_t s = (k == MAGCAL_TERMK_TEMP_BIAS)    ? a->init_temp_bias_sigma_nT_C
                            : (k == MAGCAL_TERMK_TEMP_SCALE) ? a->init_temp_D_sigma_C
                            : (k == MAGCAL_TERMK_MISALIGN)   ? a->init_misalign_sigma_rad
                                                             : a->init_aux_G_sigma_nT;
    return s * magcal_term_factor(a, k, MAGCAL_R(1.0) / c->field_norm_nT);
}

/* The normalised random walk (per sqrt(s)) of each term kind. */
static magcal_real_t term_rw(const magcal_config_t *c, int k)
{
    const magcal_terms_config_t *a = &c->aux;
    const magcal_real_t rw = (k == MAGCAL_TERMK_TEMP_BIAS)    ? a->temp_bias_rw
                             : (k == MAGCAL_TERMK_TEMP_SCALE) ? a->temp_D_rw
                             : (k == MAGCAL_TERMK_MISALIGN)   ? a->misalign_rw
                                                              : a->aux_G_rw;
    return rw * magcal_term_factor(a, k, MAGCAL_R(1.0) / c->field_norm_nT);
}

/* The checks of cfg.aux (MAGCAL_ERR_CFG_TERMS): the settings are checked
 * whether or not a term is enabled, so that enabling one later cannot
 * meet an unchecked value. The normalised sigmas and random walks must lie
 * in the ranges of the bias (c_b, G) or D (c_D), whose squares are normal
 * float32 numbers. */
static magcal_status_t terms_check(const magcal_config_t *c)
{
    const magcal_terms_config_t *a = &c->aux;
    magcal_layout_t l;
    if (!magcal_layout_make(&l, c->model, a->terms, MAGCAL_MAX_STATES)) {
        return MAGCAL_ERR_CFG_TERMS;
    }
    /* A build without term states has the term code compiled out
     * (magcal_has_terms): a smaller model's spare states cannot hold them. */
    if (a->terms != 0u && MAGCAL_MAX_TERM_STATES_COMPILED == 0) {
        return MAGCAL_ERR_CFG_TERMS;
    }
    if (!magcal_in_range(a->temp_ref_C, -LIM_TEMP_ABS_C, LIM_TEMP_ABS_C) ||
        !magcal_in_range(a->temp_scale_C, LIM_TEMP_SCALE_MIN_C, LIM_TEMP_SCALE_MAX_C) ||
        !magcal_in_range(a->temp_min_C, -LIM_TEMP_ABS_C, LIM_TEMP_ABS_C) ||
        !magcal_in_range(a->temp_max_C, -LIM_TEMP_ABS_C, LIM_TEMP_ABS_C) || !(a->temp_min_C < a->temp_max_C) ||
        !magcal_in_range(a->hold_s, MAGCAL_R(0.0), LIM_MAX_GAP_S) ||
        !magcal_in_range(a->temp_deadband_C, MAGCAL_R(0.0), LIM_TEMP_DEADBAND_C)) {
        return MAGCAL_ERR_CFG_TERMS;
    }
    for (int j = 0; j < 2; ++j) {
        if (!magcal_in_range(a->aux_scale[j], LIM_AUX_SCALE_MIN, LIM_AUX_SCALE_MAX) || !positive(a->aux_max[j]) ||
            a->aux_max[j] > LIM_AUX_MAX) {
            return MAGCAL_ERR_CFG_TERMS;
        }
    }
    if (!positive(a->max_temp_bias_nT_C) || !positive(a->max_temp_D_C) || !positive(a->max_aux_G_nT)) {
        return MAGCAL_ERR_CFG_TERMS;
    }
    if (!magcal_in_range(a->init_misalign_sigma_rad, LIM_D_SIGMA_MIN, LIM_MISALIGN_RAD) ||
        !magcal_in_range(a->misalign_rw, MAGCAL_R(0.0), LIM_MISALIGN_RW) || !positive(a->max_misalign_rad) ||
        a->max_misalign_rad > LIM_MISALIGN_RAD) {
        return MAGCAL_ERR_CFG_TERMS;
    }
    const magcal_real_t inv = MAGCAL_R(1.0) / c->field_norm_nT;
    for (int k = 0; k < MAGCAL_TERM_KINDS; ++k) {
        const int d_like = k == MAGCAL_TERMK_TEMP_SCALE || k == MAGCAL_TERMK_MISALIGN;
        const magcal_real_t lo = d_like ? LIM_D_SIGMA_MIN : LIM_SIGMA_NT_MIN * inv;
        const magcal_real_t hi = d_like ? LIM_D_SIGMA_MAX : LIM_SIGMA_NT_MAX * inv;
        const magcal_real_t rw_hi = d_like ? LIM_D_RW_MAX : LIM_RW_NT_MAX * inv;
        if (!magcal_in_range(magcal_term_sigma(c, k), lo, hi) ||
            !magcal_in_range(term_rw(c, k), MAGCAL_R(0.0), rw_hi)) {
            return MAGCAL_ERR_CFG_TERMS;
        }
    }
    for (int i = 0; i < 3; ++i) {
        if (!magcal_finite(a->init_temp_bias_nT_C[i]) || !magcal_finite(a->init_temp_D_C[i]) ||
            !magcal_finite(a->init_aux_G_nT[0][i]) || !magcal_finite(a->init_aux_G_nT[1][i]) ||
            !magcal_finite(a->init_misalign_rad[i])) {
            return MAGCAL_ERR_CFG_TERMS;
        }
    }
    /* The initial term values within their bounds (the base states were
     * checked before: a failure here is a term's). */
    magcal_real_t x[MAGCAL_MAX_STATES];
    magcal_calibration_t cal;
    magcal_initial_calibration(c, &cal);
    magcal_state_from_calibration(x, &l, a, inv, &cal);
    return magcal_state_plausible(c, &l, inv, x) ? MAGCAL_OK : MAGCAL_ERR_CFG_TERMS;
}

magcal_status_t magcal_config_check(const magcal_config_t *c)
{
    if (!magcal_model_valid(c->model, MAGCAL_MAX_MODEL)) {
        return MAGCAL_ERR_CFG_MODEL;
    }
    if (c->duty_lag > 1u && c->duty_lag != MAGCAL_LAG_AUTO) {
        return MAGCAL_ERR_CFG_LAG;
    }
    if (!magcal_in_range(c->field_norm_nT, LIM_FIELD_NORM_MIN, LIM_FIELD_NORM_MAX)) {
        return MAGCAL_ERR_CFG_FIELD_NORM;
    }
    for (int i = 0; i < 3; ++i) {
        if (!positive(c->sensor_noise_nT[i]) || c->sensor_noise_nT[i] > LIM_NOISE_MAX_NT) {
            return MAGCAL_ERR_CFG_SENSOR_NOISE;
        }
        /* float32: a measurement variance this far below the field's keeps
         * shrinking P past the precision of its entries on noise-free data
         * and P stops being positive definite (issue 13 item 9: 2163 of 5000
         * steps at 1e-6 nT, none at 0.1 nT with field_norm_nT 50,000). */
        if (c->sensor_noise_nT[i] < c->field_norm_nT * LIM_NOISE_MIN_REL) {
            return MAGCAL_ERR_CFG_SENSOR_NOISE;
        }
    }
    if (!magcal_in_range(c->ref_sigma_nT, MAGCAL_R(0.0), LIM_NOISE_MAX_NT) ||
        !magcal_in_range(c->ref_sigma_rel, MAGCAL_R(0.0), LIM_REF_REL_MAX)) {
        return MAGCAL_ERR_CFG_REF_SIGMA;
    }
    if (!magcal_in_range(c->bias_rw_nT_sqrt_s, MAGCAL_R(0.0), LIM_RW_NT_MAX) ||
        !magcal_in_range(c->d_rw_sqrt_s, MAGCAL_R(0.0), LIM_D_RW_MAX) ||
        !magcal_in_range(c->k_rw_nT_sqrt_s, MAGCAL_R(0.0), LIM_RW_NT_MAX)) {
        return MAGCAL_ERR_CFG_PROCESS_NOISE;
    }
    if (!magcal_finite(c->gate_nis) || c->gate_nis < MAGCAL_R(1.0)) {
        return MAGCAL_ERR_CFG_GATE;
    }
    {
        /* Scaled unscented transform: lambda = alpha^2 (n + kappa) - n.
         * Non-negative weights need lambda >= 0 (central mean weight
         * lambda / (n + lambda)) and 1 - alpha^2 + beta + lambda/(n+lambda) >= 0. */
        if (c->ukf_transform != MAGCAL_UKF_MEASUREMENT && c->ukf_transform != MAGCAL_UKF_STATE) {
            return MAGCAL_ERR_CFG_UKF;
        }
        /* The state transform runs in the dimensions of the whole state,
         * the terms' states included (magcal_derive takes the weights
         * there); a layout the terms check refuses below counts the base
         * model alone (magcal_layout_make). */
        magcal_layout_t lay;
        (void)magcal_layout_make(&lay, c->model, c->aux.terms, MAGCAL_MAX_STATES);
        const magcal_real_t n = (magcal_real_t)magcal_ukf_dims(c->ukf_transform, (int)lay.n);
        if (!(magcal_finite(c->ukf_alpha) && c->ukf_alpha > MAGCAL_R(0.0) && c->ukf_alpha <= LIM_ALPHA_MAX) ||
            !non_negative(c->ukf_beta) || !magcal_finite(c->ukf_kappa)) {
            return MAGCAL_ERR_CFG_UKF;
        }
        /* lambda first: with lambda >= 0 the divisor n + lambda is >= n
         * (kappa = -n would divide by zero). */
        const magcal_real_t lambda = c->ukf_alpha * c->ukf_alpha * (n + c->ukf_kappa) - n;
        if (!(lambda >= MAGCAL_R(0.0))) {
            return MAGCAL_ERR_CFG_UKF;
        }
        const magcal_real_t wc0 = lambda / (n + lambda) + MAGCAL_R(1.0) - c->ukf_alpha * c->ukf_alpha + c->ukf_beta;
        if (!(wc0 >= MAGCAL_R(0.0))) {
            return MAGCAL_ERR_CFG_UKF;
        }
    }
    if (!magcal_sigmas_in_range(c->init_bias_sigma_nT, c->init_d_sigma, c->init_k_sigma_nT)) {
        return MAGCAL_ERR_CFG_INITIAL_SIGMA;
    }
    if (!positive(c->max_bias_nT) || !positive(c->max_k_nT) || !positive(c->eig_min) || !magcal_finite(c->eig_max) ||
        !(c->eig_min < MAGCAL_R(1.0)) || !(c->eig_max > MAGCAL_R(1.0))) {
        return MAGCAL_ERR_CFG_BOUNDS;
    }
    {
        /* the base states here; the terms' initial values in terms_check */
        magcal_real_t x[MAGCAL_MAX_STATES];
        magcal_layout_t l;
        (void)magcal_layout_make(&l, c->model, 0u, MAGCAL_MAX_STATES);
        magcal_calibration_t cal;
        magcal_initial_calibration(c, &cal);
        magcal_state_from_calibration(x, &l, &c->aux, MAGCAL_R(1.0) / c->field_norm_nT, &cal);
        if (!magcal_state_plausible(c, &l, MAGCAL_R(1.0) / c->field_norm_nT, x)) {
            return MAGCAL_ERR_CFG_INITIAL_STATE;
        }
    }
    if (!positive(c->sensor_range_nT)) {
        return MAGCAL_ERR_CFG_SENSOR_RANGE;
    }
    if (!positive(c->href_min_nT) || !magcal_finite(c->href_max_nT) || !(c->href_min_nT < c->href_max_nT)) {
        return MAGCAL_ERR_CFG_HREF_RANGE;
    }
    /* The gap must convert to microseconds through int32 seconds. */
    if (!positive(c->max_gap_s) || c->max_gap_s > LIM_MAX_GAP_S) {
        return MAGCAL_ERR_CFG_TIME;
    }
    if (!magcal_sigmas_in_range(c->conv_bias_sigma_nT, c->conv_d_sigma, c->conv_k_sigma_nT)) {
        return MAGCAL_ERR_CFG_CONVERGENCE;
    }
    if (c->divergence_rejects == 0u || !magcal_finite(c->divergence_inflation) ||
        c->divergence_inflation < MAGCAL_R(1.0)) {
        return MAGCAL_ERR_CFG_DIVERGENCE;
    }
    {
        const magcal_status_t tst = terms_check(c);
        if (tst != MAGCAL_OK) {
            return tst;
        }
    }
    return magcal_adapt_config_check(c); /* adaptive: the self-check settings */
}

void magcal_derive(magcal_filter_t *f)
{
    const magcal_config_t *cfg = &f->cfg;
    memset(&f->k, 0, sizeof(f->k));
    (void)magcal_layout_make(&f->k.lay, cfg->model, cfg->aux.terms, MAGCAL_MAX_STATES);
    const int n = (int)f->k.lay.n;
    f->k.n = (uint32_t)n;
    f->k.inv_norm = MAGCAL_R(1.0) / cfg->field_norm_nT;
    f->k.temp_ref = cfg->aux.temp_ref_C;
    f->k.inv_temp_scale = MAGCAL_R(1.0) / cfg->aux.temp_scale_C;
    for (int j = 0; j < 2; ++j) {
        f->k.inv_aux_scale[j] = MAGCAL_R(1.0) / cfg->aux.aux_scale[j];
    }
    {
        /* whole seconds and microseconds, each through int32 */
        const int32_t whole_s = (int32_t)cfg->aux.hold_s;
        const int32_t frac_us = (int32_t)((cfg->aux.hold_s - (magcal_real_t)whole_s) * (magcal_real_t)MAGCAL_US_PER_S);
        f->k.hold_us = (int64_t)whole_s * MAGCAL_US_PER_S + frac_us;
    }
    {
        /* whole seconds and microseconds, each through int32 */
        const int32_t whole_s = (int32_t)cfg->max_gap_s;
        const int32_t frac_us = (int32_t)((cfg->max_gap_s - (magcal_real_t)whole_s) * (magcal_real_t)MAGCAL_US_PER_S);
        f->k.max_gap_us = (int64_t)whole_s * MAGCAL_US_PER_S + frac_us;
    }

    const magcal_real_t inv = f->k.inv_norm;
    for (int i = 0; i < 3; ++i) {
        const magcal_real_t s = cfg->sensor_noise_nT[i] * inv;
        f->k.noise_var[i] = s * s;
    }
    /* Per-state variances: process noise rate q (per s), initial variance
     * p0 and convergence threshold. */
    for (int i = 0; i < n; ++i) {
        magcal_real_t rw, s0, sc;
        const int g = magcal_layout_group(&f->k.lay, i);
        if (magcal_has_terms(&f->k.lay) && g >= MAGCAL_GROUP_TEMP_BIAS) {
            /* a term: its random walk and prior; no convergence threshold
             * (the terms are not part of converged) */
            const int kind = magcal_term_kind(&f->k.lay, i);
            rw = term_rw(cfg, kind);
            s0 = magcal_term_sigma(cfg, kind);
            sc = s0;
        } else if (g == MAGCAL_GROUP_BIAS) {
            rw = cfg->bias_rw_nT_sqrt_s * inv;
            s0 = cfg->init_bias_sigma_nT * inv;
            sc = cfg->conv_bias_sigma_nT * inv;
        } else if (g == MAGCAL_GROUP_D) {
            rw = cfg->d_rw_sqrt_s;
            s0 = cfg->init_d_sigma;
            sc = cfg->conv_d_sigma;
        } else {
            rw = cfg->k_rw_nT_sqrt_s * inv;
            s0 = cfg->init_k_sigma_nT * inv;
            sc = cfg->conv_k_sigma_nT * inv;
        }
        f->k.q[i] = rw * rw;
        f->k.p0[i] = s0 * s0;
        f->k.conv_var[i] = sc * sc;
    }
    /* Scaled unscented weights in the transform's dimensions n (3 or the
     * state count): lambda = alpha^2 (n + kappa) - n,
     * gamma = sqrt(n + lambda), Wi = 1 / (2 (n + lambda)),
     * Wc0 = lambda / (n + lambda) + 1 - alpha^2 + beta. */
    const magcal_real_t nr = (magcal_real_t)magcal_ukf_dims(cfg->ukf_transform, (int)n);
    const magcal_real_t a2 = cfg->ukf_alpha * cfg->ukf_alpha;
    const magcal_real_t lambda = a2 * (nr + cfg->ukf_kappa) - nr;
    f->k.gamma = magcal_sqrt(nr + lambda);
    f->k.wi = MAGCAL_R(0.5) / (nr + lambda);
    f->k.wc0 = lambda / (nr + lambda) + MAGCAL_R(1.0) - a2 + cfg->ukf_beta;
}

void magcal_initial_estimate(magcal_filter_t *f)
{
    const int n = (int)f->k.n;
    magcal_calibration_t cal;
    magcal_initial_calibration(&f->cfg, &cal);
    magcal_state_from_calibration(f->e.x, &f->k.lay, &f->cfg.aux, f->k.inv_norm, &cal);
    memset(f->e.P, 0, sizeof(f->e.P));
    for (int i = 0; i < n; ++i) {
        f->e.P[i * n + i] = f->k.p0[i];
    }
}

/* The configuration field by field into a cleared struct: the caller's
 * padding bytes may be uninitialised, and the configuration checksum sums
 * the bytes of the copy (issue 13 item 10). dst may overlap src
 * (magcal_init(&f, &f.cfg)): the fields go through a local copy. */
void magcal_config_copy(magcal_config_t *dst, const magcal_config_t *src)
{
    magcal_config_t c;
    memset(&c, 0, sizeof(c));
    c.model = src->model;
    c.duty_lag = src->duty_lag;
    c.field_norm_nT = src->field_norm_nT;
    for (int i = 0; i < 3; ++i) {
        c.sensor_noise_nT[i] = src->sensor_noise_nT[i];
        c.init_bias_nT[i] = src->init_bias_nT[i];
        for (int j = 0; j < 3; ++j) {
            c.init_K_nT[i][j] = src->init_K_nT[i][j];
        }
    }
    for (int i = 0; i < 6; ++i) {
        c.init_D[i] = src->init_D[i];
    }
    c.ref_sigma_nT = src->ref_sigma_nT;
    c.ref_sigma_rel = src->ref_sigma_rel;
    c.bias_rw_nT_sqrt_s = src->bias_rw_nT_sqrt_s;
    c.d_rw_sqrt_s = src->d_rw_sqrt_s;
    c.k_rw_nT_sqrt_s = src->k_rw_nT_sqrt_s;
    c.gate_nis = src->gate_nis;
    c.ukf_alpha = src->ukf_alpha;
    c.ukf_beta = src->ukf_beta;
    c.ukf_kappa = src->ukf_kappa;
    c.init_bias_sigma_nT = src->init_bias_sigma_nT;
    c.init_d_sigma = src->init_d_sigma;
    c.init_k_sigma_nT = src->init_k_sigma_nT;
    c.max_bias_nT = src->max_bias_nT;
    c.eig_min = src->eig_min;
    c.eig_max = src->eig_max;
    c.max_k_nT = src->max_k_nT;
    c.sensor_range_nT = src->sensor_range_nT;
    c.href_min_nT = src->href_min_nT;
    c.href_max_nT = src->href_max_nT;
    c.max_gap_s = src->max_gap_s;
    c.conv_bias_sigma_nT = src->conv_bias_sigma_nT;
    c.conv_d_sigma = src->conv_d_sigma;
    c.conv_k_sigma_nT = src->conv_k_sigma_nT;
    c.conv_min_used = src->conv_min_used;
    c.divergence_rejects = src->divergence_rejects;
    c.divergence_inflation = src->divergence_inflation;
    c.jump_window = src->jump_window;
    c.jump_threshold = src->jump_threshold;
    c.spike_threshold = src->spike_threshold;
    c.stuck_run = src->stuck_run;
    c.noise_window = src->noise_window;
    c.noise_scale_min = src->noise_scale_min;
    c.noise_scale_max = src->noise_scale_max;
    c.drift_window = src->drift_window;
    c.drift_rw_max = src->drift_rw_max;
    c.fit_window = src->fit_window;
    c.fit_lag_llr = src->fit_lag_llr;
    c.fit_autocorr = src->fit_autocorr;
    c.integrity_check = src->integrity_check;
    c.ukf_transform = src->ukf_transform;
    {
        const magcal_terms_config_t *a = &src->aux;
        c.aux.terms = a->terms;
        c.aux.temp_ref_C = a->temp_ref_C;
        c.aux.temp_scale_C = a->temp_scale_C;
        c.aux.temp_min_C = a->temp_min_C;
        c.aux.temp_max_C = a->temp_max_C;
        c.aux.hold_s = a->hold_s;
        c.aux.temp_deadband_C = a->temp_deadband_C;
        for (int j = 0; j < 2; ++j) {
            c.aux.aux_scale[j] = a->aux_scale[j];
            c.aux.aux_max[j] = a->aux_max[j];
        }
        for (int i = 0; i < 3; ++i) {
            c.aux.init_temp_bias_nT_C[i] = a->init_temp_bias_nT_C[i];
            c.aux.init_temp_D_C[i] = a->init_temp_D_C[i];
            c.aux.init_aux_G_nT[0][i] = a->init_aux_G_nT[0][i];
            c.aux.init_aux_G_nT[1][i] = a->init_aux_G_nT[1][i];
            c.aux.init_misalign_rad[i] = a->init_misalign_rad[i];
        }
        c.aux.init_temp_bias_sigma_nT_C = a->init_temp_bias_sigma_nT_C;
        c.aux.init_temp_D_sigma_C = a->init_temp_D_sigma_C;
        c.aux.init_aux_G_sigma_nT = a->init_aux_G_sigma_nT;
        c.aux.temp_bias_rw = a->temp_bias_rw;
        c.aux.temp_D_rw = a->temp_D_rw;
        c.aux.aux_G_rw = a->aux_G_rw;
        c.aux.max_temp_bias_nT_C = a->max_temp_bias_nT_C;
        c.aux.max_temp_D_C = a->max_temp_D_C;
        c.aux.max_aux_G_nT = a->max_aux_G_nT;
        c.aux.init_misalign_sigma_rad = a->init_misalign_sigma_rad;
        c.aux.misalign_rw = a->misalign_rw;
        c.aux.max_misalign_rad = a->max_misalign_rad;
    }
    memcpy(dst, &c, sizeof(*dst));
}
