/* SPDX-License-Identifier: Apache-2.0 */
/* Attitude-independent unscented Kalman filter for magnetometer calibration.
 * The header magcal.h documents the behaviour; this file documents why. */
#include "magcal/magcal.h"

#include <stddef.h>
#include <string.h>

#include "magcal_internal.h"
#include "magcal_linalg.h"

#define MAGCAL_MAGIC 0x4D43414Cu /* "MCAL": the object went through magcal_init */

/* State layout. */
#define IDX_B 0
#define IDX_D 3
#define IDX_K 9
#define N_BIAS 3
#define N_D 6

/* Defaults (see magcal_config_t). */
#define DEF_FIELD_NORM_NT MAGCAL_R(50000.0)
#define DEF_SENSOR_NOISE_NT MAGCAL_R(100.0)
#define DEF_REF_SIGMA_NT MAGCAL_R(100.0)
#define DEF_BIAS_RW MAGCAL_R(0.01)
#define DEF_D_RW MAGCAL_R(1e-7)
#define DEF_K_RW MAGCAL_R(0.01)
#define DEF_GATE_NIS MAGCAL_R(25.0)
#define DEF_UKF_ALPHA MAGCAL_R(1.0)
#define DEF_UKF_BETA MAGCAL_R(2.0)
#define DEF_UKF_KAPPA MAGCAL_R(0.0)
#define DEF_INIT_BIAS_SIGMA_NT MAGCAL_R(5000.0)
#define DEF_INIT_D_SIGMA MAGCAL_R(0.05)
#define DEF_INIT_K_SIGMA_NT MAGCAL_R(2000.0)
#define DEF_MAX_BIAS_NT MAGCAL_R(20000.0)
#define DEF_EIG_MIN MAGCAL_R(0.5)
#define DEF_EIG_MAX MAGCAL_R(2.0)
#define DEF_MAX_K_NT MAGCAL_R(20000.0)
#define DEF_SENSOR_RANGE_NT MAGCAL_R(100000.0)
#define DEF_HREF_MIN_NT MAGCAL_R(10000.0)
#define DEF_HREF_MAX_NT MAGCAL_R(100000.0)
#define DEF_MAX_GAP_S MAGCAL_R(86400.0)
#define DEF_CONV_BIAS_SIGMA_NT MAGCAL_R(50.0)
#define DEF_CONV_D_SIGMA MAGCAL_R(0.002)
#define DEF_CONV_K_SIGMA_NT MAGCAL_R(100.0)
#define DEF_CONV_MIN_USED 50u
#define DEF_DIVERGENCE_REJECTS 30u
#define DEF_DIVERGENCE_INFLATION MAGCAL_R(100.0)

/* Validation limits of the configuration. */
#define LIM_FIELD_NORM_MIN MAGCAL_R(1000.0)
#define LIM_FIELD_NORM_MAX MAGCAL_R(200000.0)
#define LIM_NOISE_MAX_NT MAGCAL_R(10000.0)
#define LIM_REF_REL_MAX MAGCAL_R(0.1)
#define LIM_ALPHA_MAX MAGCAL_R(2.0)
/* Sigmas (initial, loaded, convergence thresholds) and random walks are kept
 * in ranges whose normalised squares are normal numbers in float32 for any
 * field_norm_nT, so no variance over- or underflows. */
#define LIM_SIGMA_NT_MIN MAGCAL_R(1e-3)
#define LIM_SIGMA_NT_MAX MAGCAL_R(1e7)
#define LIM_D_SIGMA_MIN MAGCAL_R(1e-9)
#define LIM_D_SIGMA_MAX MAGCAL_R(10.0)
#define LIM_RW_NT_MAX MAGCAL_R(1e4)
#define LIM_D_RW_MAX MAGCAL_R(1.0)

/* The update is shortened by halving at most this many times to stay
 * inside the plausibility bounds. */
#define MAX_STEP_HALVINGS 4

/* Smallest corrected-field length (normalised) for which the magnitude and
 * its direction are meaningful. */
#define MIN_FIELD_NORMALISED MAGCAL_R(1e-3)

#define US_PER_S 1000000
/* Longest max_gap_s: its whole seconds must fit an int32 (conversions
 * between float and 64-bit integers would pull double-precision helpers
 * into a float32 build). */
#define LIM_MAX_GAP_S MAGCAL_R(1e9)

static int is_model(magcal_model_t m)
{
    return (m == MAGCAL_MODEL_9 || m == MAGCAL_MODEL_12 || m == MAGCAL_MODEL_18) &&
           (int)m <= MAGCAL_MAX_STATES;
}

magcal_status_t magcal_config_default(magcal_config_t *cfg, magcal_model_t model)
{
    if (cfg == NULL) {
        return MAGCAL_ERR_NULL;
    }
    memset(cfg, 0, sizeof(*cfg));
    cfg->model = model;
    cfg->duty_lag = 0u;
    cfg->field_norm_nT = DEF_FIELD_NORM_NT;
    for (int i = 0; i < 3; ++i) {
        cfg->sensor_noise_nT[i] = DEF_SENSOR_NOISE_NT;
    }
    cfg->ref_sigma_nT = DEF_REF_SIGMA_NT;
    cfg->ref_sigma_rel = MAGCAL_R(0.0);
    cfg->bias_rw_nT_sqrt_s = DEF_BIAS_RW;
    cfg->d_rw_sqrt_s = DEF_D_RW;
    cfg->k_rw_nT_sqrt_s = DEF_K_RW;
    cfg->gate_nis = DEF_GATE_NIS;
    cfg->ukf_alpha = DEF_UKF_ALPHA;
    cfg->ukf_beta = DEF_UKF_BETA;
    cfg->ukf_kappa = DEF_UKF_KAPPA;
    cfg->init_bias_sigma_nT = DEF_INIT_BIAS_SIGMA_NT;
    cfg->init_d_sigma = DEF_INIT_D_SIGMA;
    cfg->init_k_sigma_nT = DEF_INIT_K_SIGMA_NT;
    cfg->max_bias_nT = DEF_MAX_BIAS_NT;
    cfg->eig_min = DEF_EIG_MIN;
    cfg->eig_max = DEF_EIG_MAX;
    cfg->max_k_nT = DEF_MAX_K_NT;
    cfg->sensor_range_nT = DEF_SENSOR_RANGE_NT;
    cfg->href_min_nT = DEF_HREF_MIN_NT;
    cfg->href_max_nT = DEF_HREF_MAX_NT;
    cfg->max_gap_s = DEF_MAX_GAP_S;
    cfg->conv_bias_sigma_nT = DEF_CONV_BIAS_SIGMA_NT;
    cfg->conv_d_sigma = DEF_CONV_D_SIGMA;
    cfg->conv_k_sigma_nT = DEF_CONV_K_SIGMA_NT;
    cfg->conv_min_used = DEF_CONV_MIN_USED;
    cfg->divergence_rejects = DEF_DIVERGENCE_REJECTS;
    cfg->divergence_inflation = DEF_DIVERGENCE_INFLATION;
    cfg->integrity_check = 1u;
    return is_model(model) ? MAGCAL_OK : MAGCAL_ERR_CFG_MODEL;
}

/* ------------------------------------------------------------------------
 * State helpers
 * ------------------------------------------------------------------------ */

/* Copy a calibration in physical units into a normalised state vector. */
static void state_from_calibration(magcal_real_t *x, int n, magcal_real_t inv_norm,
                                   const magcal_calibration_t *cal)
{
    for (int i = 0; i < N_BIAS; ++i) {
        x[IDX_B + i] = cal->bias_nT[i] * inv_norm;
    }
    for (int i = 0; i < N_D; ++i) {
        x[IDX_D + i] = cal->D[i];
    }
    if (n == (int)MAGCAL_MODEL_12) {
        for (int i = 0; i < 3; ++i) {
            x[IDX_K + i] = cal->K_nT[i][i] * inv_norm;
        }
    } else if (n == (int)MAGCAL_MODEL_18) {
        for (int i = 0; i < 3; ++i) {
            for (int j = 0; j < 3; ++j) {
                x[IDX_K + 3 * i + j] = cal->K_nT[i][j] * inv_norm;
            }
        }
    }
}

/* The configured initial estimate as a calibration. */
static void initial_calibration(const magcal_config_t *c, magcal_calibration_t *cal)
{
    memcpy(cal->bias_nT, c->init_bias_nT, sizeof(cal->bias_nT));
    memcpy(cal->D, c->init_D, sizeof(cal->D));
    memcpy(cal->K_nT, c->init_K_nT, sizeof(cal->K_nT));
}

/* out = base * B + D(v) B - b(v) - K(v) u for the state (or state offset) v:
 * the corrected field (I + D) B - b - K u when base = 1, and its change for
 * an offset v when base = 0 (the model is linear in the state). */
static void corrected_field(const magcal_real_t *v, int n, magcal_real_t base,
                            const magcal_real_t b[3], const magcal_real_t u[3], magcal_real_t out[3])
{
    const magcal_real_t *d = &v[IDX_D];
    /* D = [[D11, D12, D13], [D12, D22, D23], [D13, D23, D33]] */
    out[0] = base * b[0] + d[0] * b[0] + d[3] * b[1] + d[4] * b[2] - v[IDX_B + 0];
    out[1] = base * b[1] + d[3] * b[0] + d[1] * b[1] + d[5] * b[2] - v[IDX_B + 1];
    out[2] = base * b[2] + d[4] * b[0] + d[5] * b[1] + d[2] * b[2] - v[IDX_B + 2];
    if (n == (int)MAGCAL_MODEL_12) {
        for (int i = 0; i < 3; ++i) {
            out[i] -= v[IDX_K + i] * u[i];
        }
    } else if (n == (int)MAGCAL_MODEL_18) {
        for (int i = 0; i < 3; ++i) {
            const magcal_real_t *k = &v[IDX_K + 3 * i];
            out[i] -= k[0] * u[0] + k[1] * u[1] + k[2] * u[2];
        }
    }
}

/* Plausibility: |b_i| <= max_bias, every eigenvalue of I + D in
 * [eig_min, eig_max], |K_ij| <= max_k. The eigenvalue condition is
 * (I + D - eig_min I) > 0 and (eig_max I - I - D) > 0 (positive definite). */
static int state_plausible(const magcal_config_t *cfg, magcal_real_t inv_norm, const magcal_real_t *x, int n)
{
    const magcal_real_t max_b = cfg->max_bias_nT * inv_norm;
    const magcal_real_t max_k = cfg->max_k_nT * inv_norm;
    for (int i = 0; i < n; ++i) {
        if (!magcal_finite(x[i])) {
            return 0;
        }
    }
    for (int i = 0; i < N_BIAS; ++i) {
        if (magcal_fabs(x[IDX_B + i]) > max_b) {
            return 0;
        }
    }
    for (int i = IDX_K; i < n; ++i) {
        if (magcal_fabs(x[i]) > max_k) {
            return 0;
        }
    }
    const magcal_real_t *d = &x[IDX_D];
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

/* ------------------------------------------------------------------------
 * Configuration
 * ------------------------------------------------------------------------ */

static int in_range(magcal_real_t v, magcal_real_t lo, magcal_real_t hi)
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

/* One-sigma values of the three groups within their documented ranges. */
static int sigmas_in_range(magcal_real_t bias_nT, magcal_real_t d, magcal_real_t k_nT)
{
    return in_range(bias_nT, LIM_SIGMA_NT_MIN, LIM_SIGMA_NT_MAX) && in_range(d, LIM_D_SIGMA_MIN, LIM_D_SIGMA_MAX) &&
           in_range(k_nT, LIM_SIGMA_NT_MIN, LIM_SIGMA_NT_MAX);
}

magcal_status_t magcal_config_check(const magcal_config_t *c)
{
    if (!is_model(c->model)) {
        return MAGCAL_ERR_CFG_MODEL;
    }
    if (c->duty_lag > 1u) {
        return MAGCAL_ERR_CFG_LAG;
    }
    if (!in_range(c->field_norm_nT, LIM_FIELD_NORM_MIN, LIM_FIELD_NORM_MAX)) {
        return MAGCAL_ERR_CFG_FIELD_NORM;
    }
    for (int i = 0; i < 3; ++i) {
        if (!positive(c->sensor_noise_nT[i]) || c->sensor_noise_nT[i] > LIM_NOISE_MAX_NT) {
            return MAGCAL_ERR_CFG_SENSOR_NOISE;
        }
    }
    if (!in_range(c->ref_sigma_nT, MAGCAL_R(0.0), LIM_NOISE_MAX_NT) ||
        !in_range(c->ref_sigma_rel, MAGCAL_R(0.0), LIM_REF_REL_MAX)) {
        return MAGCAL_ERR_CFG_REF_SIGMA;
    }
    if (!in_range(c->bias_rw_nT_sqrt_s, MAGCAL_R(0.0), LIM_RW_NT_MAX) ||
        !in_range(c->d_rw_sqrt_s, MAGCAL_R(0.0), LIM_D_RW_MAX) ||
        !in_range(c->k_rw_nT_sqrt_s, MAGCAL_R(0.0), LIM_RW_NT_MAX)) {
        return MAGCAL_ERR_CFG_PROCESS_NOISE;
    }
    if (!magcal_finite(c->gate_nis) || c->gate_nis < MAGCAL_R(1.0)) {
        return MAGCAL_ERR_CFG_GATE;
    }
    {
        /* Scaled unscented transform: lambda = alpha^2 (n + kappa) - n.
         * Non-negative weights need lambda >= 0 (central mean weight
         * lambda / (n + lambda)) and 1 - alpha^2 + beta + lambda/(n+lambda) >= 0. */
        const magcal_real_t n = (magcal_real_t)c->model;
        if (!(magcal_finite(c->ukf_alpha) && c->ukf_alpha > MAGCAL_R(0.0) && c->ukf_alpha <= LIM_ALPHA_MAX) ||
            !non_negative(c->ukf_beta) || !magcal_finite(c->ukf_kappa)) {
            return MAGCAL_ERR_CFG_UKF;
        }
        const magcal_real_t lambda = c->ukf_alpha * c->ukf_alpha * (n + c->ukf_kappa) - n;
        const magcal_real_t wc0 = lambda / (n + lambda) + MAGCAL_R(1.0) - c->ukf_alpha * c->ukf_alpha + c->ukf_beta;
        if (!(lambda >= MAGCAL_R(0.0)) || !(wc0 >= MAGCAL_R(0.0))) {
            return MAGCAL_ERR_CFG_UKF;
        }
    }
    if (!sigmas_in_range(c->init_bias_sigma_nT, c->init_d_sigma, c->init_k_sigma_nT)) {
        return MAGCAL_ERR_CFG_INITIAL_SIGMA;
    }
    if (!positive(c->max_bias_nT) || !positive(c->max_k_nT) || !positive(c->eig_min) ||
        !magcal_finite(c->eig_max) || !(c->eig_min < MAGCAL_R(1.0)) || !(c->eig_max > MAGCAL_R(1.0))) {
        return MAGCAL_ERR_CFG_BOUNDS;
    }
    {
        magcal_real_t x[MAGCAL_MAX_STATES];
        const int n = (int)c->model;
        magcal_calibration_t cal;
        initial_calibration(c, &cal);
        state_from_calibration(x, n, MAGCAL_R(1.0) / c->field_norm_nT, &cal);
        if (!state_plausible(c, MAGCAL_R(1.0) / c->field_norm_nT, x, n)) {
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
    if (!sigmas_in_range(c->conv_bias_sigma_nT, c->conv_d_sigma, c->conv_k_sigma_nT)) {
        return MAGCAL_ERR_CFG_CONVERGENCE;
    }
    if (c->divergence_rejects == 0u || !magcal_finite(c->divergence_inflation) ||
        c->divergence_inflation < MAGCAL_R(1.0)) {
        return MAGCAL_ERR_CFG_DIVERGENCE;
    }
    return MAGCAL_OK;
}

/* ------------------------------------------------------------------------
 * Integrity: checksums over the protected parts of the filter
 * ------------------------------------------------------------------------ */

/* Fletcher-style sums over 32-bit words, s1 = sum w_i, s2 = sum s1_i
 * (mod 2^32): any single flipped bit changes s1, and a pair of flips that
 * cancels in s1 changes s2 unless the words are 2^(32-b) apart. Words are
 * read with memcpy so the bytes of any type can be summed. */
static void sum_words(uint32_t sum[2], const void *data, size_t bytes)
{
    const unsigned char *p = (const unsigned char *)data;
    uint32_t s1 = sum[0], s2 = sum[1];
    for (size_t i = 0; i + sizeof(uint32_t) <= bytes; i += sizeof(uint32_t)) {
        uint32_t w;
        memcpy(&w, p + i, sizeof(w));
        s1 += w;
        s2 += s1;
    }
    sum[0] = s1;
    sum[1] = s2;
}

#define SUM_SEED_1 0x6D63616Cu /* non-zero seeds: an all-zero block does not sum to zero */
#define SUM_SEED_2 0x17u

static void sum_start(uint32_t sum[2])
{
    sum[0] = SUM_SEED_1;
    sum[1] = SUM_SEED_2;
}

static void sum_cfg(const magcal_filter_t *f, uint32_t out[2])
{
    sum_start(out);
    sum_words(out, &f->cfg, sizeof(f->cfg));
}

static void sum_derived(const magcal_filter_t *f, uint32_t out[2])
{
    sum_start(out);
    sum_words(out, &f->k, sizeof(f->k));
}

/* The estimate: x[0..n), the lower triangle of P, the previous duty. */
static void sum_state(const magcal_filter_t *f, uint32_t out[2])
{
    const uint32_t n = f->k.n;
    sum_start(out);
    sum_words(out, f->e.x, (size_t)n * sizeof(f->e.x[0]));
    for (uint32_t i = 0; i < n; ++i) {
        sum_words(out, &f->e.P[(size_t)i * n], (size_t)(i + 1u) * sizeof(f->e.P[0]));
    }
    sum_words(out, f->e.prev_duty, sizeof(f->e.prev_duty));
}

static void sum_checkpoint(const magcal_filter_t *f, uint32_t out[2])
{
    sum_start(out);
    sum_words(out, &f->checkpoint, sizeof(f->checkpoint));
}

static int sums_equal(const uint32_t a[2], const uint32_t b[2])
{
    return a[0] == b[0] && a[1] == b[1];
}

/* Record the checksum of the estimate after every change of it. */
static void seal_state(magcal_filter_t *f)
{
    sum_state(f, f->sum_state);
}

/* ------------------------------------------------------------------------
 * Initialisation
 * ------------------------------------------------------------------------ */

/* Constants derived from the configuration, in normalised units. */
static void derive(magcal_filter_t *f)
{
    const magcal_config_t *cfg = &f->cfg;
    const int n = (int)cfg->model;
    memset(&f->k, 0, sizeof(f->k));
    f->k.n = (uint32_t)n;
    f->k.inv_norm = MAGCAL_R(1.0) / cfg->field_norm_nT;
    {
        /* whole seconds and microseconds, each through int32 */
        const int32_t whole_s = (int32_t)cfg->max_gap_s;
        const int32_t frac_us = (int32_t)((cfg->max_gap_s - (magcal_real_t)whole_s) * (magcal_real_t)US_PER_S);
        f->k.max_gap_us = (int64_t)whole_s * US_PER_S + frac_us;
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
        if (i < IDX_D) {
            rw = cfg->bias_rw_nT_sqrt_s * inv;
            s0 = cfg->init_bias_sigma_nT * inv;
            sc = cfg->conv_bias_sigma_nT * inv;
        } else if (i < IDX_K) {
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
    /* Scaled unscented weights: lambda = alpha^2 (n + kappa) - n,
     * gamma = sqrt(n + lambda), Wi = 1 / (2 (n + lambda)),
     * Wc0 = lambda / (n + lambda) + 1 - alpha^2 + beta. */
    const magcal_real_t nr = (magcal_real_t)n;
    const magcal_real_t a2 = cfg->ukf_alpha * cfg->ukf_alpha;
    const magcal_real_t lambda = a2 * (nr + cfg->ukf_kappa) - nr;
    f->k.gamma = magcal_sqrt(nr + lambda);
    f->k.wi = MAGCAL_R(0.5) / (nr + lambda);
    f->k.wc0 = lambda / (nr + lambda) + MAGCAL_R(1.0) - a2 + cfg->ukf_beta;
    sum_derived(f, f->sum_derived);
}

/* The configured initial estimate and covariance P = diag(p0). */
static void initial_estimate(magcal_filter_t *f)
{
    const int n = (int)f->k.n;
    magcal_calibration_t cal;
    initial_calibration(&f->cfg, &cal);
    state_from_calibration(f->e.x, n, f->k.inv_norm, &cal);
    memset(f->e.P, 0, sizeof(f->e.P));
    for (int i = 0; i < n; ++i) {
        f->e.P[i * n + i] = f->k.p0[i];
    }
}

/* Start afresh: initial estimate, no history, no checkpoint, zero counters. */
static void start(magcal_filter_t *f)
{
    initial_estimate(f);
    memset(f->S, 0, sizeof(f->S));
    memset(&f->counters, 0, sizeof(f->counters));
    memset(&f->checkpoint, 0, sizeof(f->checkpoint));
    memset(f->e.prev_duty, 0, sizeof(f->e.prev_duty));
    f->have_checkpoint = 0u;
    f->have_time = 0u;
    f->t_prev_us = 0;
    f->prev_duty_valid = 0u;
    f->converged = 0u;
    f->reject_run = 0u;
    seal_state(f);
}

magcal_status_t magcal_init(magcal_filter_t *filt, const magcal_config_t *cfg)
{
    if (filt == NULL || cfg == NULL) {
        return MAGCAL_ERR_NULL;
    }
    filt->magic = 0u;
    const magcal_status_t st = magcal_config_check(cfg);
    if (st != MAGCAL_OK) {
        return st;
    }
    memset(filt, 0, sizeof(*filt));
    /* memcpy, not assignment: the padding bytes are summed too. */
    memcpy(&filt->cfg, cfg, sizeof(filt->cfg));
    sum_cfg(filt, filt->sum_cfg);
    derive(filt);
    start(filt);
    filt->magic = MAGCAL_MAGIC;
    return MAGCAL_OK;
}

/* The object went through magcal_init. A magic word with up to
 * MAGIC_MAX_FLIPS flipped bits is an upset, not an uninitialised object
 * (a zeroed object differs in every set bit of the magic), so it is
 * repaired rather than bricking the filter. */
#define MAGIC_MAX_FLIPS 3

static int initialised_const(const magcal_filter_t *f)
{
    uint32_t d = f->magic ^ MAGCAL_MAGIC;
    int flips = 0;
    while (d != 0u && flips <= MAGIC_MAX_FLIPS) {
        d &= d - 1u;
        ++flips;
    }
    return flips <= MAGIC_MAX_FLIPS;
}

/* As initialised_const, and repair the magic word. */
static int initialised(magcal_filter_t *f)
{
    if (!initialised_const(f)) {
        return 0;
    }
    f->magic = MAGCAL_MAGIC;
    return 1;
}

magcal_status_t magcal_reset(magcal_filter_t *filt)
{
    if (filt == NULL) {
        return MAGCAL_ERR_NULL;
    }
    if (!initialised(filt)) {
        return MAGCAL_ERR_NOT_INIT;
    }
    uint32_t sum[2];
    sum_cfg(filt, sum);
    if (!sums_equal(sum, filt->sum_cfg)) {
        return MAGCAL_ERR_CORRUPT_CONFIG;
    }
    derive(filt);
    start(filt);
    return MAGCAL_OK;
}

magcal_status_t magcal_recover_config(magcal_filter_t *filt, const magcal_config_t *cfg)
{
    if (filt == NULL || cfg == NULL) {
        return MAGCAL_ERR_NULL;
    }
    if (!initialised(filt)) {
        return MAGCAL_ERR_NOT_INIT;
    }
    const magcal_status_t st = magcal_config_check(cfg);
    if (st != MAGCAL_OK) {
        return st;
    }
    if ((uint32_t)cfg->model != filt->k.n && (uint32_t)cfg->model != (uint32_t)filt->cfg.model) {
        return MAGCAL_ERR_CFG_MODEL;
    }
    memcpy(&filt->cfg, cfg, sizeof(filt->cfg));
    sum_cfg(filt, filt->sum_cfg);
    derive(filt);
    filt->counters.recoveries++;
    return MAGCAL_OK;
}

/* Invariants of an estimate: finite and plausible state, positive finite
 * variances. */
static int estimate_sane(const magcal_filter_t *f, const magcal_real_t *x, const magcal_real_t *var, int stride)
{
    const int n = (int)f->k.n;
    if (!state_plausible(&f->cfg, f->k.inv_norm, x, n)) {
        return 0;
    }
    for (int i = 0; i < n; ++i) {
        const magcal_real_t v = var[(size_t)i * (size_t)stride];
        if (!magcal_finite(v) || !(v > MAGCAL_R(0.0))) {
            return 0;
        }
    }
    return 1;
}

/* Variance inflation of a recovered checkpoint: its age is unknown. */
#define RECOVERY_INFLATION MAGCAL_R(4.0)

/* Replace a corrupted estimate by the checkpoint (variances inflated, capped
 * at p0, correlations dropped) or, failing that, the initial estimate. */
static void recover_estimate(magcal_filter_t *f)
{
    const int n = (int)f->k.n;
    uint32_t sum[2];
    sum_checkpoint(f, sum);
    if (f->have_checkpoint && sums_equal(sum, f->sum_checkpoint) &&
        estimate_sane(f, f->checkpoint.x, f->checkpoint.var, 1)) {
        memcpy(f->e.x, f->checkpoint.x, (size_t)n * sizeof(f->e.x[0]));
        memset(f->e.P, 0, sizeof(f->e.P));
        for (int i = 0; i < n; ++i) {
            const magcal_real_t v = f->checkpoint.var[i] * RECOVERY_INFLATION;
            f->e.P[i * n + i] = (v < f->k.p0[i]) ? v : f->k.p0[i];
        }
    } else {
        initial_estimate(f);
    }
    memset(f->e.prev_duty, 0, sizeof(f->e.prev_duty));
    f->prev_duty_valid = 0u;
    seal_state(f);
}

magcal_status_t magcal_check(magcal_filter_t *filt, uint8_t *recovered)
{
    if (recovered != NULL) {
        *recovered = 0u;
    }
    if (filt == NULL) {
        return MAGCAL_ERR_NULL;
    }
    if (!initialised(filt)) {
        return MAGCAL_ERR_NOT_INIT;
    }
    uint32_t sum[2];
    int fixed = 0;
    sum_cfg(filt, sum);
    if (!sums_equal(sum, filt->sum_cfg)) {
        return MAGCAL_ERR_CORRUPT_CONFIG;
    }
    sum_derived(filt, sum);
    if (!sums_equal(sum, filt->sum_derived)) {
        derive(filt);
        fixed = 1;
    }
    const int n = (int)filt->k.n;
    sum_state(filt, sum);
    if (!sums_equal(sum, filt->sum_state) || !estimate_sane(filt, filt->e.x, filt->e.P, n + 1)) {
        recover_estimate(filt);
        fixed = 1;
    }
    if (fixed) {
        filt->counters.recoveries++;
        if (recovered != NULL) {
            *recovered = 1u;
        }
    }
    return MAGCAL_OK;
}

/* Keep the current estimate as the recovery checkpoint. */
static void take_checkpoint(magcal_filter_t *f)
{
    const int n = (int)f->k.n;
    memset(&f->checkpoint, 0, sizeof(f->checkpoint));
    memcpy(f->checkpoint.x, f->e.x, (size_t)n * sizeof(f->e.x[0]));
    for (int i = 0; i < n; ++i) {
        f->checkpoint.var[i] = f->e.P[i * n + i];
    }
    sum_checkpoint(f, f->sum_checkpoint);
    f->have_checkpoint = 1u;
}

/* ------------------------------------------------------------------------
 * Step
 * ------------------------------------------------------------------------ */

/* Replace a covariance that failed to factorise by its diagonal, each
 * variance kept within (0, p0]; a non-finite or non-positive variance
 * returns to p0. Correlations are lost, the estimate is kept. */
static void repair_covariance(magcal_filter_t *f)
{
    const int n = (int)f->k.n;
    for (int i = 0; i < n; ++i) {
        magcal_real_t v = f->e.P[i * n + i];
        if (!magcal_finite(v) || !(v > MAGCAL_R(0.0)) || v > f->k.p0[i]) {
            v = f->k.p0[i];
        }
        for (int j = 0; j < n; ++j) {
            f->e.P[i * n + j] = MAGCAL_R(0.0);
        }
        f->e.P[i * n + i] = v;
    }
}

/* Normalised variance range of state i (the sigma ranges, squared). */
static void variance_range(const magcal_filter_t *f, int i, magcal_real_t *lo, magcal_real_t *hi)
{
    if (i >= IDX_D && i < IDX_K) {
        *lo = LIM_D_SIGMA_MIN * LIM_D_SIGMA_MIN;
        *hi = LIM_D_SIGMA_MAX * LIM_D_SIGMA_MAX;
    } else {
        const magcal_real_t a = LIM_SIGMA_NT_MIN * f->k.inv_norm, b = LIM_SIGMA_NT_MAX * f->k.inv_norm;
        *lo = a * a;
        *hi = b * b;
    }
}

/* P_ii += q_i dt (random walk; the prediction of the mean is the identity). */
static void predict(magcal_filter_t *f, magcal_real_t dt)
{
    const int n = (int)f->k.n;
    for (int i = 0; i < n; ++i) {
        /* A variance grows up to the top of its range and no further (only
         * growth is skipped, so P stays positive definite). */
        magcal_real_t lo, hi;
        variance_range(f, i, &lo, &hi);
        const magcal_real_t v = f->e.P[i * n + i] + f->k.q[i] * dt;
        if (v <= hi) {
            f->e.P[i * n + i] = v;
        }
    }
}

static magcal_status_t check_time(magcal_filter_t *f, int64_t t_us, magcal_real_t *dt)
{
    *dt = MAGCAL_R(0.0);
    if (!f->have_time) {
        return MAGCAL_OK;
    }
    if (t_us <= f->t_prev_us) {
        return MAGCAL_REJ_TIME_NOT_INCREASING;
    }
    /* Unsigned: the difference of two int64 may not fit in an int64. */
    const uint64_t d = (uint64_t)t_us - (uint64_t)f->t_prev_us;
    if (d > (uint64_t)f->k.max_gap_us) {
        return MAGCAL_REJ_TIME_JUMP;
    }
    /* d <= max_gap_us: whole seconds fit an int32. Short gaps (the usual
     * case) convert in one step. */
    if (d <= (uint64_t)INT32_MAX) {
        *dt = (magcal_real_t)(int32_t)d / (magcal_real_t)US_PER_S;
    } else {
        *dt = (magcal_real_t)(int32_t)(d / (uint64_t)US_PER_S) +
              (magcal_real_t)(int32_t)(d % (uint64_t)US_PER_S) / (magcal_real_t)US_PER_S;
    }
    return MAGCAL_OK;
}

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

magcal_status_t magcal_sample_check(const magcal_config_t *c, int n, int prev_duty_valid,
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
    if (!magcal_finite(s->href_nT)) {
        return MAGCAL_REJ_HREF_NONFINITE;
    }
    if (s->href_nT < c->href_min_nT || s->href_nT > c->href_max_nT) {
        return MAGCAL_REJ_HREF_RANGE;
    }
    if (!magcal_finite(s->href_sigma_nT) || s->href_sigma_nT < MAGCAL_R(0.0)) {
        return MAGCAL_REJ_HREF_SIGMA;
    }
    if (n > (int)MAGCAL_MODEL_9) {
        magcal_status_t why = MAGCAL_OK;
        if (c->duty_lag == 0u) {
            if (!magcal_duty_check(s->duty, &why)) {
                return why;
            }
        } else if (!prev_duty_valid) {
            return MAGCAL_REJ_NO_DUTY_HISTORY;
        }
    }
    return MAGCAL_OK;
}

/* One unscented measurement update with the scalar measurement |H|.
 *
 * Measurement model (normalised units): h(x) = |y(x)|,
 *   y(x) = (I + D) B - b - K u,  linear in x: y(x + d) = y(x) + dy(d).
 * Sigma points x +/- gamma L_j (L_j column j of the Cholesky factor), so
 *   z_j+/- - z_0 = (+/-2 y0.dy_j + |dy_j|^2) / (|y0 +/- dy_j| + |y0|),
 * computed without the cancellation of subtracting two magnitudes near 1.
 *   zhat = z_0 + Wi sum(dz),  Pzz = Wc0 (zhat - z0)^2 + Wi sum (dz - (zhat - z0))^2 + R,
 *   Pxz = Wi gamma sum_j L_j (dz_j+ - dz_j-),  G = Pxz / Pzz,
 *   x += G nu,  P -= G G^T Pzz,  nu = |H| - zhat.
 * R = y0^T Sigma y0 / |y0|^2 + sigma_ref^2: the sensor noise projected on
 * the field direction plus the reference-field error. */
static magcal_status_t update(magcal_filter_t *f, const magcal_sample_t *s, const magcal_real_t u[3],
                              magcal_result_t *r)
{
    const int n = (int)f->k.n;
    const magcal_real_t inv = f->k.inv_norm;
    const magcal_real_t b[3] = {s->b_nT[0] * inv, s->b_nT[1] * inv, s->b_nT[2] * inv};

    magcal_real_t y0[3];
    corrected_field(f->e.x, n, MAGCAL_R(1.0), b, u, y0);
    const magcal_real_t z0sq = y0[0] * y0[0] + y0[1] * y0[1] + y0[2] * y0[2];
    const magcal_real_t z0 = magcal_sqrt(z0sq);
    if (!(z0 > MIN_FIELD_NORMALISED) || !magcal_finite(z0)) {
        return MAGCAL_REJ_NUMERIC;
    }

    if (magcal_la_cholesky(f->e.P, f->S, n) != 0) {
        repair_covariance(f);
        r->flags |= MAGCAL_FLAG_COV_REPAIRED;
        return MAGCAL_REJ_COVARIANCE;
    }

    magcal_real_t sum_dz = MAGCAL_R(0.0);
    for (int j = 0; j < n; ++j) {
        magcal_real_t dy[3];
        corrected_field(&f->S[(size_t)j * (size_t)n], n, MAGCAL_R(0.0), b, u, dy);
        magcal_real_t a = MAGCAL_R(0.0), c = MAGCAL_R(0.0), zp = MAGCAL_R(0.0), zm = MAGCAL_R(0.0);
        for (int i = 0; i < 3; ++i) {
            dy[i] *= f->k.gamma;
            a += y0[i] * dy[i];
            c += dy[i] * dy[i];
            zp += (y0[i] + dy[i]) * (y0[i] + dy[i]);
            zm += (y0[i] - dy[i]) * (y0[i] - dy[i]);
        }
        f->dz_plus[j] = (MAGCAL_R(2.0) * a + c) / (magcal_sqrt(zp) + z0);
        f->dz_minus[j] = (c - MAGCAL_R(2.0) * a) / (magcal_sqrt(zm) + z0);
        sum_dz += f->dz_plus[j] + f->dz_minus[j];
    }
    const magcal_real_t dzhat = f->k.wi * sum_dz;
    magcal_real_t pzz = f->k.wc0 * dzhat * dzhat;
    for (int j = 0; j < n; ++j) {
        const magcal_real_t ep = f->dz_plus[j] - dzhat;
        const magcal_real_t em = f->dz_minus[j] - dzhat;
        pzz += f->k.wi * (ep * ep + em * em);
    }

    /* R = (sum_i y0_i^2 sigma_i^2) / |y0|^2 + (s_ref^2 + (rel |H|)^2) / N^2 */
    const magcal_real_t sref = (s->href_sigma_nT > MAGCAL_R(0.0) ? s->href_sigma_nT : f->cfg.ref_sigma_nT) * inv;
    const magcal_real_t srel = f->cfg.ref_sigma_rel * s->href_nT * inv;
    const magcal_real_t rvar = (y0[0] * y0[0] * f->k.noise_var[0] + y0[1] * y0[1] * f->k.noise_var[1] +
                                y0[2] * y0[2] * f->k.noise_var[2]) / z0sq +
                               sref * sref + srel * srel;
    pzz += rvar;

    const magcal_real_t nu = s->href_nT * inv - (z0 + dzhat);
    if (!magcal_finite(pzz) || !(pzz > MAGCAL_R(0.0)) || !magcal_finite(nu)) {
        return MAGCAL_REJ_NUMERIC;
    }
    const magcal_real_t nis = nu * nu / pzz;
    r->innovation_nT = nu * f->cfg.field_norm_nT;
    r->nis = nis;
    if (!(nis <= f->cfg.gate_nis)) {
        return MAGCAL_REJ_OUTLIER;
    }

    /* G = Pxz / Pzz with Pxz_i = Wi gamma sum_{j<=i} L_ij (dz_j+ - dz_j-) */
    const magcal_real_t gscale = f->k.wi * f->k.gamma / pzz;
    for (int i = 0; i < n; ++i) {
        magcal_real_t acc = MAGCAL_R(0.0);
        for (int j = 0; j <= i; ++j) {
            acc += f->S[j * n + i] * (f->dz_plus[j] - f->dz_minus[j]);
        }
        f->gain[i] = acc * gscale;
        if (!magcal_finite(f->gain[i])) {
            return MAGCAL_REJ_NUMERIC;
        }
    }

    /* Shorten the step x + s G nu (s = 1, 1/2, ...) until it is plausible. */
    magcal_real_t step = MAGCAL_R(1.0);
    magcal_real_t cand[MAGCAL_MAX_STATES] = {MAGCAL_R(0.0)};
    int ok = 0;
    for (int h = 0; h <= MAX_STEP_HALVINGS && !ok; ++h) {
        for (int i = 0; i < n; ++i) {
            cand[i] = f->e.x[i] + step * f->gain[i] * nu;
        }
        ok = state_plausible(&f->cfg, inv, cand, n);
        if (!ok) {
            step *= MAGCAL_R(0.5);
        }
    }
    if (!ok) {
        return MAGCAL_REJ_BOUNDS;
    }
    if (step < MAGCAL_R(1.0)) {
        r->flags |= MAGCAL_FLAG_STEP_SHORTENED;
    }
    memcpy(f->e.x, cand, (size_t)n * sizeof(cand[0]));

    /* Covariance with the gain s G (Joseph form for a scalar measurement):
     * P -= (2 s - s^2) G G^T Pzz; s = 1 is the optimal update. */
    const magcal_real_t pscale = (MAGCAL_R(2.0) * step - step * step) * pzz;
    for (int i = 0; i < n; ++i) {
        const magcal_real_t gi = f->gain[i] * pscale;
        for (int j = 0; j <= i; ++j) {
            f->e.P[i * n + j] -= gi * f->gain[j];
        }
    }
    return MAGCAL_OK;
}

/* P_ij *= sqrt(f_i f_j), f_i = min(inflation, p0_i / P_ii) (at least 1):
 * a congruence with a positive diagonal, so P stays positive definite and
 * no variance exceeds its initial value. */
static void inflate_covariance(magcal_filter_t *f)
{
    const int n = (int)f->k.n;
    magcal_real_t *sc = f->gain; /* workspace: free between steps */
    for (int i = 0; i < n; ++i) {
        const magcal_real_t v = f->e.P[i * n + i];
        magcal_real_t fi = f->cfg.divergence_inflation;
        if (v * fi > f->k.p0[i]) {
            fi = (v < f->k.p0[i]) ? f->k.p0[i] / v : MAGCAL_R(1.0);
        }
        sc[i] = magcal_sqrt(fi);
    }
    for (int i = 0; i < n; ++i) {
        for (int j = 0; j <= i; ++j) {
            f->e.P[i * n + j] *= sc[i] * sc[j];
        }
    }
}

static int is_converged(const magcal_filter_t *f)
{
    if (f->counters.used < f->cfg.conv_min_used) {
        return 0;
    }
    for (int i = 0; i < (int)f->k.n; ++i) {
        if (!(f->e.P[i * (int)f->k.n + i] <= f->k.conv_var[i])) {
            return 0;
        }
    }
    return 1;
}

magcal_status_t magcal_step(magcal_filter_t *filt, const magcal_sample_t *sample, magcal_result_t *result)
{
    magcal_result_t local = {MAGCAL_OK, 0u, {MAGCAL_R(0.0)}, MAGCAL_R(0.0), MAGCAL_R(0.0), MAGCAL_R(0.0)};
    magcal_result_t *r = (result != NULL) ? result : &local;
    if (filt == NULL || sample == NULL) {
        return MAGCAL_ERR_NULL;
    }
    if (!initialised(filt)) {
        return MAGCAL_ERR_NOT_INIT;
    }
    memset(r, 0, sizeof(*r));
    if (filt->cfg.integrity_check != 0u) {
        uint8_t recovered = 0u;
        const magcal_status_t chk = magcal_check(filt, &recovered);
        if (chk != MAGCAL_OK) {
            r->status = chk;
            return chk;
        }
        if (recovered) {
            r->flags |= MAGCAL_FLAG_SEU_RECOVERED;
        }
    }
    filt->counters.samples++;

    const magcal_real_t zero_duty[3] = {MAGCAL_R(0.0), MAGCAL_R(0.0), MAGCAL_R(0.0)};
    const magcal_real_t *u = zero_duty;
    magcal_real_t lagged[3];
    if ((int)filt->k.n > (int)MAGCAL_MODEL_9) {
        if (filt->cfg.duty_lag != 0u) {
            memcpy(lagged, filt->e.prev_duty, sizeof(lagged));
            u = lagged;
        } else {
            u = sample->duty;
        }
    }

    magcal_real_t dt = MAGCAL_R(0.0);
    magcal_status_t st = check_time(filt, sample->t_us, &dt);
    if (st == MAGCAL_REJ_TIME_JUMP) {
        predict(filt, filt->cfg.max_gap_s);
    }
    if (st != MAGCAL_OK) {
        filt->t_prev_us = sample->t_us;
    } else {
        st = magcal_sample_check(&filt->cfg, (int)filt->k.n, filt->prev_duty_valid, sample);
        if (st == MAGCAL_OK) {
            predict(filt, dt);
            filt->t_prev_us = sample->t_us;
            filt->have_time = 1u;
            st = update(filt, sample, u, r);
        } else if (!filt->have_time) {
            /* The clock starts at the first sample even if it is rejected
             * (e.g. lag 1 without duty history): the process noise of the
             * time until the next sample is then not lost. Later rejected
             * samples leave the origin, so the next dt spans them. */
            filt->t_prev_us = sample->t_us;
            filt->have_time = 1u;
        }
    }

    /* The duty commanded now acts on the next sample (lag 1). */
    {
        magcal_status_t why = MAGCAL_OK;
        filt->prev_duty_valid = (uint8_t)magcal_duty_check(sample->duty, &why);
        if (filt->prev_duty_valid) {
            memcpy(filt->e.prev_duty, sample->duty, sizeof(filt->e.prev_duty));
        }
    }

    if (st == MAGCAL_OK) {
        filt->counters.used++;
        filt->reject_run = 0u;
        if (filt->counters.used % MAGCAL_CHECKPOINT_INTERVAL == 0u) {
            take_checkpoint(filt);
        }
    } else {
        const int idx = magcal_reject_index(st);
        if (idx >= 0) {
            filt->counters.rejected[idx]++;
        }
        if (st == MAGCAL_REJ_OUTLIER) {
            /* A long run of outliers means the model no longer matches
             * (e.g. a bias step beyond the gate): widen the covariance.
             * Bounds rejections do not count: widening would only push the
             * estimate further against the bounds. */
            if (++filt->reject_run >= filt->cfg.divergence_rejects) {
                inflate_covariance(filt);
                filt->reject_run = 0u;
                filt->counters.inflations++;
                r->flags |= MAGCAL_FLAG_COV_INFLATED;
            }
        }
    }
    seal_state(filt);
    filt->converged = (uint8_t)is_converged(filt);
    if (filt->converged) {
        r->flags |= MAGCAL_FLAG_CONVERGED;
    }

    /* Calibrated field of this sample with the current estimate, when the
     * inputs it needs are valid. */
    if (st == MAGCAL_OK || st == MAGCAL_REJ_OUTLIER || st == MAGCAL_REJ_BOUNDS || st == MAGCAL_REJ_COVARIANCE) {
        magcal_real_t y[3];
        const magcal_real_t norm = filt->cfg.field_norm_nT;
        const magcal_real_t inv = filt->k.inv_norm;
        const magcal_real_t b[3] = {sample->b_nT[0] * inv, sample->b_nT[1] * inv, sample->b_nT[2] * inv};
        corrected_field(filt->e.x, (int)filt->k.n, MAGCAL_R(1.0), b, u, y);
        for (int i = 0; i < 3; ++i) {
            r->b_cal_nT[i] = y[i] * norm;
        }
        r->residual_nT = magcal_sqrt(y[0] * y[0] + y[1] * y[1] + y[2] * y[2]) * norm - sample->href_nT;
        r->flags |= MAGCAL_FLAG_CAL_VALID;
    }
    r->status = st;
    return st;
}

/* ------------------------------------------------------------------------
 * Queries and loading
 * ------------------------------------------------------------------------ */

/* Physical scale of state i: nT for bias and K, 1 for D. */
static magcal_real_t state_scale(const magcal_filter_t *f, int i)
{
    return (i >= IDX_D && i < IDX_K) ? MAGCAL_R(1.0) : f->cfg.field_norm_nT;
}

magcal_status_t magcal_get_estimate(const magcal_filter_t *filt, magcal_estimate_t *est)
{
    if (filt == NULL || est == NULL) {
        return MAGCAL_ERR_NULL;
    }
    if (!initialised_const(filt)) {
        return MAGCAL_ERR_NOT_INIT;
    }
    const int n = (int)filt->k.n;
    memset(est, 0, sizeof(*est));
    est->model = filt->cfg.model;
    magcal_real_t val[MAGCAL_MAX_STATES] = {MAGCAL_R(0.0)};
    magcal_real_t sig[MAGCAL_MAX_STATES] = {MAGCAL_R(0.0)};
    for (int i = 0; i < n; ++i) {
        const magcal_real_t sc = state_scale(filt, i);
        val[i] = filt->e.x[i] * sc;
        const magcal_real_t v = filt->e.P[i * n + i];
        sig[i] = (v > MAGCAL_R(0.0)) ? magcal_sqrt(v) * sc : MAGCAL_R(0.0);
    }
    for (int i = 0; i < N_BIAS; ++i) {
        est->bias_nT[i] = val[IDX_B + i];
        est->bias_sigma_nT[i] = sig[IDX_B + i];
    }
    for (int i = 0; i < N_D; ++i) {
        est->D[i] = val[IDX_D + i];
        est->D_sigma[i] = sig[IDX_D + i];
    }
    if (n == (int)MAGCAL_MODEL_12) {
        for (int i = 0; i < 3; ++i) {
            est->K_nT[i][i] = val[IDX_K + i];
            est->K_sigma_nT[i][i] = sig[IDX_K + i];
        }
    } else if (n == (int)MAGCAL_MODEL_18) {
        for (int i = 0; i < 3; ++i) {
            for (int j = 0; j < 3; ++j) {
                est->K_nT[i][j] = val[IDX_K + 3 * i + j];
                est->K_sigma_nT[i][j] = sig[IDX_K + 3 * i + j];
            }
        }
    }
    est->converged = filt->converged;
    return MAGCAL_OK;
}

magcal_status_t magcal_get_covariance(const magcal_filter_t *filt, magcal_real_t *cov, uint32_t cov_len)
{
    if (filt == NULL || cov == NULL) {
        return MAGCAL_ERR_NULL;
    }
    if (!initialised_const(filt)) {
        return MAGCAL_ERR_NOT_INIT;
    }
    const int n = (int)filt->k.n;
    if (cov_len < (uint32_t)(n * n)) {
        return MAGCAL_ERR_ARG;
    }
    for (int i = 0; i < n; ++i) {
        for (int j = 0; j <= i; ++j) {
            const magcal_real_t v = filt->e.P[i * n + j] * state_scale(filt, i) * state_scale(filt, j);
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
    if (!initialised_const(filt)) {
        return MAGCAL_ERR_NOT_INIT;
    }
    *counters = filt->counters;
    return MAGCAL_OK;
}

magcal_status_t magcal_apply(const magcal_filter_t *filt, const magcal_real_t b_raw_nT[3],
                             const magcal_real_t duty[3], magcal_real_t b_cal_nT[3])
{
    if (filt == NULL || b_raw_nT == NULL || b_cal_nT == NULL) {
        return MAGCAL_ERR_NULL;
    }
    if (!initialised_const(filt)) {
        return MAGCAL_ERR_NOT_INIT;
    }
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
    corrected_field(filt->e.x, (int)filt->k.n, MAGCAL_R(1.0), b, u, y);
    for (int i = 0; i < 3; ++i) {
        y[i] *= filt->cfg.field_norm_nT;
        if (!magcal_finite(y[i])) {
            return MAGCAL_ERR_ARG; /* the input is so large that the result overflows */
        }
    }
    memcpy(b_cal_nT, y, sizeof(y));
    return MAGCAL_OK;
}

/* Normalised state of a calibration, if finite and plausible (K entries
 * the model lacks are not read). */
static int calibration_state(const magcal_filter_t *f, const magcal_calibration_t *cal, magcal_real_t *x)
{
    state_from_calibration(x, (int)f->k.n, f->k.inv_norm, cal);
    return state_plausible(&f->cfg, f->k.inv_norm, x, (int)f->k.n);
}

/* A loaded or restored estimate becomes the current one and the checkpoint. */
static void commit_loaded(magcal_filter_t *f)
{
    memset(f->S, 0, sizeof(f->S));
    f->reject_run = 0u;
    f->converged = (uint8_t)is_converged(f);
    take_checkpoint(f);
    seal_state(f);
}

magcal_status_t magcal_load(magcal_filter_t *filt, const magcal_calibration_t *cal,
                            magcal_real_t bias_sigma_nT, magcal_real_t d_sigma, magcal_real_t k_sigma_nT)
{
    if (filt == NULL || cal == NULL) {
        return MAGCAL_ERR_NULL;
    }
    if (!initialised(filt)) {
        return MAGCAL_ERR_NOT_INIT;
    }
    if (!sigmas_in_range(bias_sigma_nT, d_sigma, k_sigma_nT)) {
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
        if (i < IDX_D) {
            s = bias_sigma_nT * filt->k.inv_norm;
        } else if (i < IDX_K) {
            s = d_sigma;
        } else {
            s = k_sigma_nT * filt->k.inv_norm;
        }
        filt->e.P[i * n + i] = s * s;
    }
    commit_loaded(filt);
    return MAGCAL_OK;
}

/* Factor the full symmetric matrix held in the workspace S in place: 1 if
 * its variances are within their ranges and it is positive definite. */
static int workspace_is_pd(magcal_filter_t *f)
{
    const int n = (int)f->k.n;
    for (int i = 0; i < n; ++i) {
        magcal_real_t lo, hi;
        variance_range(f, i, &lo, &hi);
        if (!in_range(f->S[i * n + i], lo, hi)) {
            return 0;
        }
    }
    return magcal_la_cholesky(f->S, f->S, n) == 0;
}

magcal_status_t magcal_load_covariance(magcal_filter_t *filt, const magcal_calibration_t *cal,
                                       const magcal_real_t *cov, uint32_t cov_len)
{
    if (filt == NULL || cal == NULL || cov == NULL) {
        return MAGCAL_ERR_NULL;
    }
    if (!initialised(filt)) {
        return MAGCAL_ERR_NOT_INIT;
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
    for (int pass = 0; pass < 2; ++pass) {
        magcal_real_t *dst = (pass == 0) ? filt->S : filt->e.P;
        for (int i = 0; i < n; ++i) {
            for (int j = 0; j <= i; ++j) {
                const magcal_real_t v = cov[i * n + j] / (state_scale(filt, i) * state_scale(filt, j));
                if (!magcal_finite(v)) {
                    memset(filt->S, 0, sizeof(filt->S));
                    return MAGCAL_ERR_LOAD_SIGMA;
                }
                dst[i * n + j] = v;
                dst[j * n + i] = v;
            }
        }
        if (pass == 0 && !workspace_is_pd(filt)) {
            memset(filt->S, 0, sizeof(filt->S));
            return MAGCAL_ERR_LOAD_SIGMA;
        }
    }
    memcpy(filt->e.x, x, (size_t)n * sizeof(x[0]));
    commit_loaded(filt);
    return MAGCAL_OK;
}

/* ------------------------------------------------------------------------
 * Persistence
 * ------------------------------------------------------------------------ */

static const uint8_t persist_magic[4] = {(uint8_t)'M', (uint8_t)'C', (uint8_t)'A', (uint8_t)'L'};
#define PERSIST_VERSION 1u
#define PERSIST_BOM 0x0102u
#define PERSIST_HEADER_BYTES 16u
#define PERSIST_CRC_BYTES 4u
#define CRC32_POLY_REFLECTED 0xEDB88320u

/* CRC-32 (IEEE 802.3, reflected, initial and final xor 0xFFFFFFFF), bitwise:
 * saving is rare, so no 1 KB table. */
static uint32_t crc32(const uint8_t *p, uint32_t len)
{
    uint32_t crc = 0xFFFFFFFFu;
    for (uint32_t i = 0; i < len; ++i) {
        crc ^= p[i];
        for (int b = 0; b < 8; ++b) {
            crc = (crc >> 1) ^ (CRC32_POLY_REFLECTED & (0u - (crc & 1u)));
        }
    }
    return ~crc;
}

static uint32_t payload_bytes(uint32_t n)
{
    return (n + n * (n + 1u) / 2u) * (uint32_t)sizeof(magcal_real_t) + (uint32_t)sizeof(uint32_t);
}

uint32_t magcal_save_size(const magcal_filter_t *filt)
{
    if (filt == NULL || !initialised_const(filt)) {
        return 0u;
    }
    return PERSIST_HEADER_BYTES + payload_bytes(filt->k.n) + PERSIST_CRC_BYTES;
}

static void put_u16(uint8_t *p, uint16_t v)
{
    memcpy(p, &v, sizeof(v));
}

static void put_u32(uint8_t *p, uint32_t v)
{
    memcpy(p, &v, sizeof(v));
}

static uint16_t get_u16(const uint8_t *p)
{
    uint16_t v;
    memcpy(&v, p, sizeof(v));
    return v;
}

static uint32_t get_u32(const uint8_t *p)
{
    uint32_t v;
    memcpy(&v, p, sizeof(v));
    return v;
}

magcal_status_t magcal_save(const magcal_filter_t *filt, uint8_t *buf, uint32_t len, uint32_t *written)
{
    if (written != NULL) {
        *written = 0u;
    }
    if (filt == NULL || buf == NULL) {
        return MAGCAL_ERR_NULL;
    }
    if (!initialised_const(filt)) {
        return MAGCAL_ERR_NOT_INIT;
    }
    const uint32_t n = filt->k.n;
    const uint32_t total = magcal_save_size(filt);
    if (len < total) {
        return MAGCAL_ERR_PERSIST_SPACE;
    }
    /* header: magic, version, model, sizeof(real), byte-order mark, reserved, payload bytes */
    memcpy(buf, persist_magic, sizeof(persist_magic));
    put_u16(buf + 4, (uint16_t)PERSIST_VERSION);
    buf[6] = (uint8_t)n;
    buf[7] = (uint8_t)sizeof(magcal_real_t);
    put_u16(buf + 8, (uint16_t)PERSIST_BOM);
    put_u16(buf + 10, 0u);
    put_u32(buf + 12, payload_bytes(n));
    uint8_t *p = buf + PERSIST_HEADER_BYTES;
    memcpy(p, filt->e.x, (size_t)n * sizeof(magcal_real_t));
    p += n * sizeof(magcal_real_t);
    for (uint32_t i = 0; i < n; ++i) {
        memcpy(p, &filt->e.P[(size_t)i * n], (size_t)(i + 1u) * sizeof(magcal_real_t));
        p += (i + 1u) * sizeof(magcal_real_t);
    }
    put_u32(p, filt->counters.used);
    p += sizeof(uint32_t);
    put_u32(p, crc32(buf, (uint32_t)(p - buf)));
    if (written != NULL) {
        *written = total;
    }
    return MAGCAL_OK;
}

magcal_status_t magcal_restore(magcal_filter_t *filt, const uint8_t *buf, uint32_t len)
{
    if (filt == NULL || buf == NULL) {
        return MAGCAL_ERR_NULL;
    }
    if (!initialised(filt)) {
        return MAGCAL_ERR_NOT_INIT;
    }
    if (len < PERSIST_HEADER_BYTES) {
        return MAGCAL_ERR_PERSIST_TRUNCATED;
    }
    if (memcmp(buf, persist_magic, sizeof(persist_magic)) != 0) {
        return MAGCAL_ERR_PERSIST_FORMAT;
    }
    if (get_u16(buf + 4) != PERSIST_VERSION) {
        return MAGCAL_ERR_PERSIST_VERSION;
    }
    if (buf[7] != (uint8_t)sizeof(magcal_real_t) || get_u16(buf + 8) != PERSIST_BOM) {
        return MAGCAL_ERR_PERSIST_FORMAT;
    }
    const uint32_t n = filt->k.n;
    if ((uint32_t)buf[6] != n) {
        return MAGCAL_ERR_PERSIST_MODEL;
    }
    if (get_u32(buf + 12) != payload_bytes(n)) {
        return MAGCAL_ERR_PERSIST_FORMAT;
    }
    const uint32_t body = PERSIST_HEADER_BYTES + payload_bytes(n);
    if (len < body + PERSIST_CRC_BYTES) {
        return MAGCAL_ERR_PERSIST_TRUNCATED;
    }
    if (crc32(buf, body) != get_u32(buf + body)) {
        return MAGCAL_ERR_PERSIST_CRC;
    }
    const uint8_t *p = buf + PERSIST_HEADER_BYTES;
    magcal_real_t x[MAGCAL_MAX_STATES];
    memcpy(x, p, (size_t)n * sizeof(magcal_real_t));
    p += n * sizeof(magcal_real_t);
    if (!state_plausible(&filt->cfg, filt->k.inv_norm, x, (int)n)) {
        return MAGCAL_ERR_PERSIST_VALUE;
    }
    /* Covariance into the workspace (full symmetric), check it factorises. */
    const uint8_t *cov = p;
    for (int pass = 0; pass < 2; ++pass) {
        magcal_real_t *dst = (pass == 0) ? filt->S : filt->e.P;
        p = cov;
        for (uint32_t i = 0; i < n; ++i) {
            for (uint32_t j = 0; j <= i; ++j) {
                magcal_real_t v;
                memcpy(&v, p, sizeof(v));
                p += sizeof(v);
                dst[i * n + j] = v;
                dst[j * n + i] = v;
            }
        }
        if (pass == 0 && !workspace_is_pd(filt)) {
            memset(filt->S, 0, sizeof(filt->S));
            return MAGCAL_ERR_PERSIST_VALUE;
        }
    }
    memcpy(filt->e.x, x, (size_t)n * sizeof(x[0]));
    filt->counters.used = get_u32(p);
    filt->have_time = 0u;
    filt->prev_duty_valid = 0u;
    commit_loaded(filt);
    return MAGCAL_OK;
}
