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

/* Validation limits of the configuration. */
#define LIM_FIELD_NORM_MIN MAGCAL_R(1000.0)
#define LIM_FIELD_NORM_MAX MAGCAL_R(200000.0)
#define LIM_NOISE_MAX_NT MAGCAL_R(10000.0)
#define LIM_REF_REL_MAX MAGCAL_R(0.1)
#define LIM_ALPHA_MAX MAGCAL_R(2.0)

/* The update is shortened by halving at most this many times to stay
 * inside the plausibility bounds. */
#define MAX_STEP_HALVINGS 4

/* Smallest corrected-field length (normalised) for which the magnitude and
 * its direction are meaningful. */
#define MIN_FIELD_NORMALISED MAGCAL_R(1e-3)

#define US_PER_S 1000000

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

static magcal_status_t validate_config(const magcal_config_t *c)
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
    if (!non_negative(c->bias_rw_nT_sqrt_s) || !non_negative(c->d_rw_sqrt_s) ||
        !non_negative(c->k_rw_nT_sqrt_s)) {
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
    if (!positive(c->init_bias_sigma_nT) || !positive(c->init_d_sigma) || !positive(c->init_k_sigma_nT)) {
        return MAGCAL_ERR_CFG_INITIAL_SIGMA;
    }
    if (!positive(c->max_bias_nT) || !positive(c->max_k_nT) || !positive(c->eig_min) ||
        !magcal_finite(c->eig_max) || !(c->eig_min < MAGCAL_R(1.0)) || !(c->eig_max > MAGCAL_R(1.0))) {
        return MAGCAL_ERR_CFG_BOUNDS;
    }
    {
        magcal_real_t x[MAGCAL_MAX_STATES];
        const int n = (int)c->model;
        for (int i = 0; i < 3; ++i) {
            for (int j = 0; j < 3; ++j) {
                if (!magcal_finite(c->init_K_nT[i][j])) {
                    return MAGCAL_ERR_CFG_INITIAL_STATE;
                }
            }
        }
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
    /* The gap must be representable in microseconds in an int64 (~292,000 years). */
    if (!positive(c->max_gap_s) || c->max_gap_s > MAGCAL_R(1e12)) {
        return MAGCAL_ERR_CFG_TIME;
    }
    if (!positive(c->conv_bias_sigma_nT) || !positive(c->conv_d_sigma) || !positive(c->conv_k_sigma_nT)) {
        return MAGCAL_ERR_CFG_CONVERGENCE;
    }
    return MAGCAL_OK;
}

/* Start from the configured initial estimate: P = diag(p0), S = 0. */
static void start(magcal_filter_t *f)
{
    const magcal_config_t *c = &f->cfg;
    const int n = f->n;
    magcal_calibration_t cal;
    initial_calibration(c, &cal);
    state_from_calibration(f->x, n, f->inv_norm, &cal);
    memset(f->P, 0, sizeof(f->P));
    memset(f->S, 0, sizeof(f->S));
    for (int i = 0; i < n; ++i) {
        f->P[i * n + i] = f->p0[i];
    }
    memset(&f->counters, 0, sizeof(f->counters));
    f->have_time = 0u;
    f->t_prev_us = 0;
    f->prev_duty_valid = 0u;
    f->converged = 0u;
    memset(f->prev_duty, 0, sizeof(f->prev_duty));
}

magcal_status_t magcal_init(magcal_filter_t *filt, const magcal_config_t *cfg)
{
    if (filt == NULL || cfg == NULL) {
        return MAGCAL_ERR_NULL;
    }
    filt->magic = 0u;
    const magcal_status_t st = validate_config(cfg);
    if (st != MAGCAL_OK) {
        return st;
    }
    memset(filt, 0, sizeof(*filt));
    filt->cfg = *cfg;
    const int n = (int)cfg->model;
    filt->n = (uint8_t)n;
    filt->inv_norm = MAGCAL_R(1.0) / cfg->field_norm_nT;
    filt->max_gap_us = (int64_t)(cfg->max_gap_s * (magcal_real_t)US_PER_S);

    const magcal_real_t inv = filt->inv_norm;
    for (int i = 0; i < 3; ++i) {
        const magcal_real_t s = cfg->sensor_noise_nT[i] * inv;
        filt->noise_var[i] = s * s;
    }
    /* Per-state variances in normalised units: process noise rate q (per s),
     * initial variance p0 and convergence threshold. */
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
        filt->q[i] = rw * rw;
        filt->p0[i] = s0 * s0;
        filt->conv_var[i] = sc * sc;
    }
    /* Scaled unscented weights: lambda = alpha^2 (n + kappa) - n,
     * gamma = sqrt(n + lambda), Wi = 1 / (2 (n + lambda)),
     * Wc0 = lambda / (n + lambda) + 1 - alpha^2 + beta. */
    {
        const magcal_real_t nr = (magcal_real_t)n;
        const magcal_real_t a2 = cfg->ukf_alpha * cfg->ukf_alpha;
        const magcal_real_t lambda = a2 * (nr + cfg->ukf_kappa) - nr;
        filt->gamma = magcal_sqrt(nr + lambda);
        filt->wi = MAGCAL_R(0.5) / (nr + lambda);
        filt->wc0 = lambda / (nr + lambda) + MAGCAL_R(1.0) - a2 + cfg->ukf_beta;
    }
    start(filt);
    filt->magic = MAGCAL_MAGIC;
    return MAGCAL_OK;
}

magcal_status_t magcal_reset(magcal_filter_t *filt)
{
    if (filt == NULL) {
        return MAGCAL_ERR_NULL;
    }
    if (filt->magic != MAGCAL_MAGIC) {
        return MAGCAL_ERR_NOT_INIT;
    }
    start(filt);
    return MAGCAL_OK;
}

/* ------------------------------------------------------------------------
 * Step
 * ------------------------------------------------------------------------ */

/* Replace a covariance that failed to factorise by its diagonal, each
 * variance kept within (0, p0]; a non-finite or non-positive variance
 * returns to p0. Correlations are lost, the estimate is kept. */
static void repair_covariance(magcal_filter_t *f)
{
    const int n = f->n;
    for (int i = 0; i < n; ++i) {
        magcal_real_t v = f->P[i * n + i];
        if (!magcal_finite(v) || !(v > MAGCAL_R(0.0)) || v > f->p0[i]) {
            v = f->p0[i];
        }
        for (int j = 0; j < n; ++j) {
            f->P[i * n + j] = MAGCAL_R(0.0);
        }
        f->P[i * n + i] = v;
    }
}

/* P_ii += q_i dt (random walk; the prediction of the mean is the identity). */
static void predict(magcal_filter_t *f, magcal_real_t dt)
{
    const int n = f->n;
    for (int i = 0; i < n; ++i) {
        f->P[i * n + i] += f->q[i] * dt;
    }
}

static magcal_status_t check_time(magcal_filter_t *f, int64_t t_us, magcal_real_t *dt)
{
    *dt = MAGCAL_R(0.0);
    if (!f->have_time) {
        return MAGCAL_OK;
    }
    const int64_t d = t_us - f->t_prev_us;
    if (t_us <= f->t_prev_us) {
        return MAGCAL_REJ_TIME_NOT_INCREASING;
    }
    if (d > f->max_gap_us) {
        return MAGCAL_REJ_TIME_JUMP;
    }
    *dt = (magcal_real_t)d / (magcal_real_t)US_PER_S;
    return MAGCAL_OK;
}

static int duty_valid(const magcal_real_t u[3], magcal_status_t *why)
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

static magcal_status_t check_sample(const magcal_filter_t *f, const magcal_sample_t *s)
{
    const magcal_config_t *c = &f->cfg;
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
    if (f->n > (int)MAGCAL_MODEL_9) {
        magcal_status_t why = MAGCAL_OK;
        if (c->duty_lag == 0u) {
            if (!duty_valid(s->duty, &why)) {
                return why;
            }
        } else if (!f->prev_duty_valid) {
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
    const int n = f->n;
    const magcal_real_t inv = f->inv_norm;
    const magcal_real_t b[3] = {s->b_nT[0] * inv, s->b_nT[1] * inv, s->b_nT[2] * inv};

    magcal_real_t y0[3];
    corrected_field(f->x, n, MAGCAL_R(1.0), b, u, y0);
    const magcal_real_t z0sq = y0[0] * y0[0] + y0[1] * y0[1] + y0[2] * y0[2];
    const magcal_real_t z0 = magcal_sqrt(z0sq);
    if (!(z0 > MIN_FIELD_NORMALISED) || !magcal_finite(z0)) {
        return MAGCAL_REJ_NUMERIC;
    }

    if (magcal_la_cholesky(f->P, f->S, n) != 0) {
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
            dy[i] *= f->gamma;
            a += y0[i] * dy[i];
            c += dy[i] * dy[i];
            zp += (y0[i] + dy[i]) * (y0[i] + dy[i]);
            zm += (y0[i] - dy[i]) * (y0[i] - dy[i]);
        }
        f->dz_plus[j] = (MAGCAL_R(2.0) * a + c) / (magcal_sqrt(zp) + z0);
        f->dz_minus[j] = (c - MAGCAL_R(2.0) * a) / (magcal_sqrt(zm) + z0);
        sum_dz += f->dz_plus[j] + f->dz_minus[j];
    }
    const magcal_real_t dzhat = f->wi * sum_dz;
    magcal_real_t pzz = f->wc0 * dzhat * dzhat;
    for (int j = 0; j < n; ++j) {
        const magcal_real_t ep = f->dz_plus[j] - dzhat;
        const magcal_real_t em = f->dz_minus[j] - dzhat;
        pzz += f->wi * (ep * ep + em * em);
    }

    /* R = (sum_i y0_i^2 sigma_i^2) / |y0|^2 + (s_ref^2 + (rel |H|)^2) / N^2 */
    const magcal_real_t sref = (s->href_sigma_nT > MAGCAL_R(0.0) ? s->href_sigma_nT : f->cfg.ref_sigma_nT) * inv;
    const magcal_real_t srel = f->cfg.ref_sigma_rel * s->href_nT * inv;
    const magcal_real_t rvar = (y0[0] * y0[0] * f->noise_var[0] + y0[1] * y0[1] * f->noise_var[1] +
                                y0[2] * y0[2] * f->noise_var[2]) / z0sq +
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
    const magcal_real_t gscale = f->wi * f->gamma / pzz;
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
            cand[i] = f->x[i] + step * f->gain[i] * nu;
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
    memcpy(f->x, cand, (size_t)n * sizeof(cand[0]));

    /* Covariance with the gain s G (Joseph form for a scalar measurement):
     * P -= (2 s - s^2) G G^T Pzz; s = 1 is the optimal update. */
    const magcal_real_t pscale = (MAGCAL_R(2.0) * step - step * step) * pzz;
    for (int i = 0; i < n; ++i) {
        const magcal_real_t gi = f->gain[i] * pscale;
        for (int j = 0; j <= i; ++j) {
            f->P[i * n + j] -= gi * f->gain[j];
        }
    }
    for (int i = 0; i < n; ++i) {
        for (int j = i + 1; j < n; ++j) {
            f->P[i * n + j] = f->P[j * n + i];
        }
    }
    return MAGCAL_OK;
}

static int is_converged(const magcal_filter_t *f)
{
    if (f->counters.used < f->cfg.conv_min_used) {
        return 0;
    }
    for (int i = 0; i < f->n; ++i) {
        if (!(f->P[i * f->n + i] <= f->conv_var[i])) {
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
    if (filt->magic != MAGCAL_MAGIC) {
        return MAGCAL_ERR_NOT_INIT;
    }
    memset(r, 0, sizeof(*r));
    filt->counters.samples++;

    const magcal_real_t zero_duty[3] = {MAGCAL_R(0.0), MAGCAL_R(0.0), MAGCAL_R(0.0)};
    const magcal_real_t *u = zero_duty;
    magcal_real_t lagged[3];
    if (filt->n > (int)MAGCAL_MODEL_9) {
        if (filt->cfg.duty_lag != 0u) {
            memcpy(lagged, filt->prev_duty, sizeof(lagged));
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
        st = check_sample(filt, sample);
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
        filt->prev_duty_valid = (uint8_t)duty_valid(sample->duty, &why);
        if (filt->prev_duty_valid) {
            memcpy(filt->prev_duty, sample->duty, sizeof(filt->prev_duty));
        }
    }

    if (st == MAGCAL_OK) {
        filt->counters.used++;
    } else {
        const int idx = magcal_reject_index(st);
        if (idx >= 0) {
            filt->counters.rejected[idx]++;
        }
    }
    filt->converged = (uint8_t)is_converged(filt);
    if (filt->converged) {
        r->flags |= MAGCAL_FLAG_CONVERGED;
    }

    /* Calibrated field of this sample with the current estimate, when the
     * inputs it needs are valid. */
    if (st == MAGCAL_OK || st == MAGCAL_REJ_OUTLIER || st == MAGCAL_REJ_BOUNDS || st == MAGCAL_REJ_COVARIANCE) {
        magcal_real_t y[3];
        const magcal_real_t norm = filt->cfg.field_norm_nT;
        const magcal_real_t inv = filt->inv_norm;
        const magcal_real_t b[3] = {sample->b_nT[0] * inv, sample->b_nT[1] * inv, sample->b_nT[2] * inv};
        corrected_field(filt->x, filt->n, MAGCAL_R(1.0), b, u, y);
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
    if (filt->magic != MAGCAL_MAGIC) {
        return MAGCAL_ERR_NOT_INIT;
    }
    const int n = filt->n;
    memset(est, 0, sizeof(*est));
    est->model = filt->cfg.model;
    magcal_real_t val[MAGCAL_MAX_STATES] = {MAGCAL_R(0.0)};
    magcal_real_t sig[MAGCAL_MAX_STATES] = {MAGCAL_R(0.0)};
    for (int i = 0; i < n; ++i) {
        const magcal_real_t sc = state_scale(filt, i);
        val[i] = filt->x[i] * sc;
        const magcal_real_t v = filt->P[i * n + i];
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
    if (filt->magic != MAGCAL_MAGIC) {
        return MAGCAL_ERR_NOT_INIT;
    }
    const int n = filt->n;
    if (cov_len < (uint32_t)(n * n)) {
        return MAGCAL_ERR_ARG;
    }
    for (int i = 0; i < n; ++i) {
        for (int j = 0; j <= i; ++j) {
            const magcal_real_t v = filt->P[i * n + j] * state_scale(filt, i) * state_scale(filt, j);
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
    if (filt->magic != MAGCAL_MAGIC) {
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
    if (filt->magic != MAGCAL_MAGIC) {
        return MAGCAL_ERR_NOT_INIT;
    }
    const magcal_real_t zero_duty[3] = {MAGCAL_R(0.0), MAGCAL_R(0.0), MAGCAL_R(0.0)};
    const magcal_real_t *u = (duty != NULL) ? duty : zero_duty;
    for (int i = 0; i < 3; ++i) {
        if (!magcal_finite(b_raw_nT[i]) || !magcal_finite(u[i])) {
            return MAGCAL_ERR_ARG;
        }
    }
    const magcal_real_t inv = filt->inv_norm;
    const magcal_real_t b[3] = {b_raw_nT[0] * inv, b_raw_nT[1] * inv, b_raw_nT[2] * inv};
    magcal_real_t y[3];
    corrected_field(filt->x, filt->n, MAGCAL_R(1.0), b, u, y);
    for (int i = 0; i < 3; ++i) {
        b_cal_nT[i] = y[i] * filt->cfg.field_norm_nT;
    }
    return MAGCAL_OK;
}

magcal_status_t magcal_load(magcal_filter_t *filt, const magcal_calibration_t *cal,
                            magcal_real_t bias_sigma_nT, magcal_real_t d_sigma, magcal_real_t k_sigma_nT)
{
    if (filt == NULL || cal == NULL) {
        return MAGCAL_ERR_NULL;
    }
    if (filt->magic != MAGCAL_MAGIC) {
        return MAGCAL_ERR_NOT_INIT;
    }
    if (!positive(bias_sigma_nT) || !positive(d_sigma) || !positive(k_sigma_nT)) {
        return MAGCAL_ERR_LOAD_SIGMA;
    }
    const int n = filt->n;
    magcal_real_t x[MAGCAL_MAX_STATES];
    for (int i = 0; i < 3; ++i) {
        for (int j = 0; j < 3; ++j) {
            if (!magcal_finite(cal->K_nT[i][j])) {
                return MAGCAL_ERR_LOAD_VALUE;
            }
        }
    }
    state_from_calibration(x, n, filt->inv_norm, cal);
    if (!state_plausible(&filt->cfg, filt->inv_norm, x, n)) {
        return MAGCAL_ERR_LOAD_VALUE;
    }
    memcpy(filt->x, x, (size_t)n * sizeof(x[0]));
    memset(filt->P, 0, sizeof(filt->P));
    for (int i = 0; i < n; ++i) {
        magcal_real_t s;
        if (i < IDX_D) {
            s = bias_sigma_nT * filt->inv_norm;
        } else if (i < IDX_K) {
            s = d_sigma;
        } else {
            s = k_sigma_nT * filt->inv_norm;
        }
        filt->P[i * n + i] = s * s;
    }
    filt->converged = (uint8_t)is_converged(filt);
    return MAGCAL_OK;
}

magcal_status_t magcal_load_covariance(magcal_filter_t *filt, const magcal_calibration_t *cal,
                                       const magcal_real_t *cov, uint32_t cov_len)
{
    if (filt == NULL || cal == NULL || cov == NULL) {
        return MAGCAL_ERR_NULL;
    }
    if (filt->magic != MAGCAL_MAGIC) {
        return MAGCAL_ERR_NOT_INIT;
    }
    const int n = filt->n;
    if (cov_len < (uint32_t)(n * n)) {
        return MAGCAL_ERR_ARG;
    }
    magcal_real_t x[MAGCAL_MAX_STATES];
    for (int i = 0; i < 3; ++i) {
        for (int j = 0; j < 3; ++j) {
            if (!magcal_finite(cal->K_nT[i][j])) {
                return MAGCAL_ERR_LOAD_VALUE;
            }
        }
    }
    state_from_calibration(x, n, filt->inv_norm, cal);
    if (!state_plausible(&filt->cfg, filt->inv_norm, x, n)) {
        return MAGCAL_ERR_LOAD_VALUE;
    }
    /* Normalise into the workspace, check it factorises, then commit. */
    for (int i = 0; i < n; ++i) {
        for (int j = 0; j <= i; ++j) {
            const magcal_real_t v = cov[i * n + j] / (state_scale(filt, i) * state_scale(filt, j));
            if (!magcal_finite(v)) {
                return MAGCAL_ERR_LOAD_SIGMA;
            }
            filt->S[i * n + j] = v;
            filt->S[j * n + i] = v;
        }
    }
    magcal_real_t lt[MAGCAL_MAX_STATES * MAGCAL_MAX_STATES];
    if (magcal_la_cholesky(filt->S, lt, n) != 0) {
        memset(filt->S, 0, sizeof(filt->S));
        return MAGCAL_ERR_LOAD_SIGMA;
    }
    memcpy(filt->x, x, (size_t)n * sizeof(x[0]));
    memcpy(filt->P, filt->S, (size_t)n * (size_t)n * sizeof(filt->P[0]));
    memset(filt->S, 0, sizeof(filt->S));
    filt->converged = (uint8_t)is_converged(filt);
    return MAGCAL_OK;
}

int magcal_reject_index(magcal_status_t status)
{
    const int s = (int)status;
    if (s <= (int)MAGCAL_REJ_B_NONFINITE && s >= (int)MAGCAL_REJ_NUMERIC) {
        return (int)MAGCAL_REJ_B_NONFINITE - s;
    }
    return -1;
}

const char *magcal_status_str(magcal_status_t status)
{
    switch (status) {
    case MAGCAL_OK: return "MAGCAL_OK";
    case MAGCAL_ERR_NULL: return "MAGCAL_ERR_NULL";
    case MAGCAL_ERR_NOT_INIT: return "MAGCAL_ERR_NOT_INIT";
    case MAGCAL_ERR_ARG: return "MAGCAL_ERR_ARG";
    case MAGCAL_ERR_CFG_MODEL: return "MAGCAL_ERR_CFG_MODEL";
    case MAGCAL_ERR_CFG_LAG: return "MAGCAL_ERR_CFG_LAG";
    case MAGCAL_ERR_CFG_FIELD_NORM: return "MAGCAL_ERR_CFG_FIELD_NORM";
    case MAGCAL_ERR_CFG_SENSOR_NOISE: return "MAGCAL_ERR_CFG_SENSOR_NOISE";
    case MAGCAL_ERR_CFG_REF_SIGMA: return "MAGCAL_ERR_CFG_REF_SIGMA";
    case MAGCAL_ERR_CFG_PROCESS_NOISE: return "MAGCAL_ERR_CFG_PROCESS_NOISE";
    case MAGCAL_ERR_CFG_GATE: return "MAGCAL_ERR_CFG_GATE";
    case MAGCAL_ERR_CFG_UKF: return "MAGCAL_ERR_CFG_UKF";
    case MAGCAL_ERR_CFG_INITIAL_SIGMA: return "MAGCAL_ERR_CFG_INITIAL_SIGMA";
    case MAGCAL_ERR_CFG_INITIAL_STATE: return "MAGCAL_ERR_CFG_INITIAL_STATE";
    case MAGCAL_ERR_CFG_BOUNDS: return "MAGCAL_ERR_CFG_BOUNDS";
    case MAGCAL_ERR_CFG_SENSOR_RANGE: return "MAGCAL_ERR_CFG_SENSOR_RANGE";
    case MAGCAL_ERR_CFG_HREF_RANGE: return "MAGCAL_ERR_CFG_HREF_RANGE";
    case MAGCAL_ERR_CFG_TIME: return "MAGCAL_ERR_CFG_TIME";
    case MAGCAL_ERR_CFG_CONVERGENCE: return "MAGCAL_ERR_CFG_CONVERGENCE";
    case MAGCAL_REJ_B_NONFINITE: return "MAGCAL_REJ_B_NONFINITE";
    case MAGCAL_REJ_B_RANGE: return "MAGCAL_REJ_B_RANGE";
    case MAGCAL_REJ_DUTY_NONFINITE: return "MAGCAL_REJ_DUTY_NONFINITE";
    case MAGCAL_REJ_DUTY_RANGE: return "MAGCAL_REJ_DUTY_RANGE";
    case MAGCAL_REJ_HREF_NONFINITE: return "MAGCAL_REJ_HREF_NONFINITE";
    case MAGCAL_REJ_HREF_RANGE: return "MAGCAL_REJ_HREF_RANGE";
    case MAGCAL_REJ_HREF_SIGMA: return "MAGCAL_REJ_HREF_SIGMA";
    case MAGCAL_REJ_TIME_NOT_INCREASING: return "MAGCAL_REJ_TIME_NOT_INCREASING";
    case MAGCAL_REJ_TIME_JUMP: return "MAGCAL_REJ_TIME_JUMP";
    case MAGCAL_REJ_NO_DUTY_HISTORY: return "MAGCAL_REJ_NO_DUTY_HISTORY";
    case MAGCAL_REJ_OUTLIER: return "MAGCAL_REJ_OUTLIER";
    case MAGCAL_REJ_BOUNDS: return "MAGCAL_REJ_BOUNDS";
    case MAGCAL_REJ_COVARIANCE: return "MAGCAL_REJ_COVARIANCE";
    case MAGCAL_REJ_NUMERIC: return "MAGCAL_REJ_NUMERIC";
    case MAGCAL_ERR_LOAD_VALUE: return "MAGCAL_ERR_LOAD_VALUE";
    case MAGCAL_ERR_LOAD_SIGMA: return "MAGCAL_ERR_LOAD_SIGMA";
    default: return "MAGCAL_UNKNOWN";
    }
}
