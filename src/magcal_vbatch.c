/* SPDX-License-Identifier: Apache-2.0 */
/* Attitude-aided batch calibration (include/magcal/magcal_vbatch.h): the
 * accumulator of weighted means and co-moments, the per-axis least squares
 * and the polar decomposition of the calibration matrix. */
#include <stddef.h>
#include <string.h>

#include "magcal/magcal_vbatch.h"
#include "magcal_linalg.h"
#include "magcal_real.h"

#if MAGCAL_REAL_IS_DOUBLE
static magcal_real_t vb_atan2(magcal_real_t y, magcal_real_t x)
{
    return atan2(y, x);
}
static magcal_real_t vb_asin(magcal_real_t v)
{
    return asin(v);
}
#else
static magcal_real_t vb_atan2(magcal_real_t y, magcal_real_t x)
{
    return atan2f(y, x);
}
static magcal_real_t vb_asin(magcal_real_t v)
{
    return asinf(v);
}
#endif

#define VB_MAGIC 0x4D435642u /* "MCVB" */
#define IDX_B 0
#define IDX_U 3
#define IDX_Y 6
#define REG_B 3
#define REG_BK 6

#define DEF_FIELD_NORM_NT 50000
#define DEF_SENSOR_NOISE_NT 100
#define DEF_SENSOR_RANGE_NT 100000
#define DEF_MIN_SAMPLES 100u
#define FIELD_NORM_MIN_NT 1000
#define FIELD_NORM_MAX_NT 200000
#define NOISE_MAX_NT 10000
/* A unit quaternion within this of norm 1 (telemetry rounding). */
#define QUAT_NORM_TOL MAGCAL_R(1e-3)
/* The mean of |H|^2 (I - h h^T) over directions: (2/3) |H|^2 per axis. */
#define ATT_VAR_FRACTION MAGCAL_RATIO(2, 3)
/* A regressor is determined when at least this fraction of its variance is
 * not explained by the regressors before it (the squared Cholesky pivot
 * over its variance). */
#define MIN_PIVOT_FRACTION MAGCAL_R(1e-4)
/* The accepted eigenvalues of I + D (the default plausibility bounds of
 * magcal_config_t). */
#define EIG_MIN MAGCAL_R(0.5)
#define EIG_MAX MAGCAL_R(2.0)

magcal_status_t magcal_vbatch_config_default(magcal_vbatch_config_t *c)
{
    if (c == NULL) {
        return MAGCAL_ERR_NULL;
    }
    memset(c, 0, sizeof(*c));
    c->with_k = 1u;
    c->field_norm_nT = (magcal_real_t)DEF_FIELD_NORM_NT;
    c->sensor_noise_nT = (magcal_real_t)DEF_SENSOR_NOISE_NT;
    c->sensor_range_nT = (magcal_real_t)DEF_SENSOR_RANGE_NT;
    c->min_samples = DEF_MIN_SAMPLES;
    return MAGCAL_OK;
}

static int regressors(const magcal_vbatch_config_t *c)
{
    return (c->with_k != 0u) ? REG_BK : REG_B;
}

magcal_status_t magcal_vbatch_init(magcal_vbatch_t *vb, const magcal_vbatch_config_t *c)
{
    if (vb == NULL || c == NULL) {
        return MAGCAL_ERR_NULL;
    }
    magcal_vbatch_config_t k;
    memset(&k, 0, sizeof(k));
    k.with_k = c->with_k;
    k.field_norm_nT = c->field_norm_nT;
    k.sensor_noise_nT = c->sensor_noise_nT;
    k.sensor_range_nT = c->sensor_range_nT;
    k.min_samples = c->min_samples;
    vb->magic = 0u;
    if (!magcal_finite(k.field_norm_nT) || k.field_norm_nT < (magcal_real_t)FIELD_NORM_MIN_NT ||
        k.field_norm_nT > (magcal_real_t)FIELD_NORM_MAX_NT) {
        return MAGCAL_ERR_CFG_FIELD_NORM;
    }
    if (!magcal_finite(k.sensor_noise_nT) || !(k.sensor_noise_nT > MAGCAL_R(0.0)) ||
        k.sensor_noise_nT > (magcal_real_t)NOISE_MAX_NT) {
        return MAGCAL_ERR_CFG_SENSOR_NOISE;
    }
    if (!magcal_finite(k.sensor_range_nT) || !(k.sensor_range_nT > MAGCAL_R(0.0))) {
        return MAGCAL_ERR_CFG_SENSOR_RANGE;
    }
    if (k.with_k > 1u || k.min_samples < (uint32_t)(2 * regressors(&k) + 1)) {
        return MAGCAL_ERR_CFG_MODEL;
    }
    memset(vb, 0, sizeof(*vb));
    vb->cfg = k;
    vb->inv_norm = MAGCAL_R(1.0) / k.field_norm_nT;
    vb->magic = VB_MAGIC;
    return MAGCAL_OK;
}

/* y = R(q) h, R(q) = (w^2 - |v|^2) I + 2 v v^T + 2 w [v x]. */
static void rotate(const magcal_real_t q[4], const magcal_real_t h[3], magcal_real_t y[3])
{
    const magcal_real_t w = q[0], x = q[1], yy = q[2], z = q[3];
    const magcal_real_t s = w * w - (x * x + yy * yy + z * z);
    const magcal_real_t vh = x * h[0] + yy * h[1] + z * h[2];
    /* v x h */
    const magcal_real_t c0 = yy * h[2] - z * h[1];
    const magcal_real_t c1 = z * h[0] - x * h[2];
    const magcal_real_t c2 = x * h[1] - yy * h[0];
    y[0] = s * h[0] + MAGCAL_R(2.0) * (vh * x + w * c0);
    y[1] = s * h[1] + MAGCAL_R(2.0) * (vh * yy + w * c1);
    y[2] = s * h[2] + MAGCAL_R(2.0) * (vh * z + w * c2);
}

static magcal_status_t check_inputs(const magcal_vbatch_t *vb, const magcal_real_t b[3], const magcal_real_t *duty,
                                    const magcal_real_t q[4], magcal_real_t att_sigma, const magcal_real_t h[3])
{
    for (int i = 0; i < 3; ++i) {
        if (!magcal_finite(b[i])) {
            return MAGCAL_REJ_B_NONFINITE;
        }
    }
    for (int i = 0; i < 3; ++i) {
        if (magcal_fabs(b[i]) > vb->cfg.sensor_range_nT) {
            return MAGCAL_REJ_B_RANGE;
        }
    }
    if (vb->cfg.with_k != 0u && duty != NULL) {
        for (int i = 0; i < 3; ++i) {
            if (!magcal_finite(duty[i])) {
                return MAGCAL_REJ_DUTY_NONFINITE;
            }
            if (duty[i] < MAGCAL_R(-1.0) || duty[i] > MAGCAL_R(1.0)) {
                return MAGCAL_REJ_DUTY_RANGE;
            }
        }
    }
    magcal_real_t qn = MAGCAL_R(0.0), hn = MAGCAL_R(0.0);
    for (int i = 0; i < 4; ++i) {
        qn += q[i] * q[i];
    }
    for (int i = 0; i < 3; ++i) {
        hn += h[i] * h[i];
    }
    if (!magcal_finite(qn) || magcal_fabs(magcal_sqrt(qn) - MAGCAL_R(1.0)) > QUAT_NORM_TOL) {
        return MAGCAL_ERR_ARG;
    }
    if (!magcal_finite(hn) || !(hn > MAGCAL_R(0.0)) || !magcal_finite(att_sigma) || att_sigma < MAGCAL_R(0.0)) {
        return MAGCAL_ERR_ARG;
    }
    return MAGCAL_OK;
}

magcal_status_t magcal_vbatch_add(magcal_vbatch_t *vb, const magcal_real_t b_nT[3], const magcal_real_t duty[3],
                                  const magcal_real_t q[4], magcal_real_t att_sigma_rad,
                                  const magcal_real_t h_ref_nT[3])
{
    if (vb == NULL || b_nT == NULL || q == NULL || h_ref_nT == NULL) {
        return MAGCAL_ERR_NULL;
    }
    if (vb->magic != VB_MAGIC) {
        return MAGCAL_ERR_NOT_INIT;
    }
    const magcal_status_t st = check_inputs(vb, b_nT, duty, q, att_sigma_rad, h_ref_nT);
    if (st != MAGCAL_OK) {
        vb->rejected++;
        return st;
    }
    magcal_real_t z[MAGCAL_VBATCH_AUG];
    magcal_real_t hn[3], y[3];
    for (int i = 0; i < 3; ++i) {
        z[IDX_B + i] = b_nT[i] * vb->inv_norm;
        z[IDX_U + i] = (vb->cfg.with_k != 0u && duty != NULL) ? duty[i] : MAGCAL_R(0.0);
        hn[i] = h_ref_nT[i] * vb->inv_norm;
    }
    /* the quaternion normalised: the tolerance above lets rounding through */
    const magcal_real_t qn = magcal_sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
    const magcal_real_t qu[4] = {q[0] / qn, q[1] / qn, q[2] / qn, q[3] / qn};
    rotate(qu, hn, y);
    /* The observation is kept as A H - B, which the regression then takes
     * as (G - I) B - c - L u: G is near I, so this is the small part, and
     * its residual does not cancel against |A H|^2 in float32. */
    for (int i = 0; i < 3; ++i) {
        z[IDX_Y + i] = y[i] - z[IDX_B + i];
    }
    /* w = s^2 / (s^2 + (2/3) sigma_att^2 |H|^2) (normalised fields) */
    const magcal_real_t s = vb->cfg.sensor_noise_nT * vb->inv_norm;
    const magcal_real_t h2 = hn[0] * hn[0] + hn[1] * hn[1] + hn[2] * hn[2];
    const magcal_real_t w = (s * s) / (s * s + ATT_VAR_FRACTION * att_sigma_rad * att_sigma_rad * h2);

    /* Weighted Welford: W' = W + w, mean' = mean + (w / W') (z - mean),
     * C += w (z - mean)(z - mean')^T. */
    vb->wsum += w;
    const magcal_real_t f = w / vb->wsum;
    magcal_real_t d_old[MAGCAL_VBATCH_AUG], d_new[MAGCAL_VBATCH_AUG];
    for (int j = 0; j < MAGCAL_VBATCH_AUG; ++j) {
        d_old[j] = z[j] - vb->mean[j];
        vb->mean[j] += f * d_old[j];
        d_new[j] = z[j] - vb->mean[j];
    }
    for (int j = 0; j < MAGCAL_VBATCH_AUG; ++j) {
        for (int k = 0; k <= j; ++k) {
            vb->com[j * MAGCAL_VBATCH_AUG + k] += w * d_old[j] * d_new[k];
        }
    }
    vb->used++;
    return MAGCAL_OK;
}

static magcal_real_t com_at(const magcal_vbatch_t *vb, int j, int k)
{
    return (j >= k) ? vb->com[j * MAGCAL_VBATCH_AUG + k] : vb->com[k * MAGCAL_VBATCH_AUG + j];
}

/* Factor the regressors' co-moment matrix (B, then u); the status names the
 * first regressor that the ones before it explain (MIN_PIVOT_FRACTION). */
static magcal_status_t factor(magcal_vbatch_t *vb, int p)
{
    for (int j = 0; j < p; ++j) {
        for (int k = 0; k < p; ++k) {
            vb->chol[j * p + k] = com_at(vb, j, k);
        }
    }
    magcal_real_t var[MAGCAL_VBATCH_MAX_REG];
    for (int j = 0; j < p; ++j) {
        var[j] = vb->chol[j * p + j];
    }
    const int ok = magcal_la_cholesky(vb->chol, vb->chol, p) == 0;
    for (int j = 0; j < p; ++j) {
        const magcal_real_t piv = ok ? vb->chol[j * p + j] : MAGCAL_R(0.0);
        if (!ok || !(var[j] > MAGCAL_R(0.0)) || !(piv * piv >= MIN_PIVOT_FRACTION * var[j])) {
            if (!ok) {
                /* which block: refactor the field block on its own */
                for (int a = 0; a < REG_B; ++a) {
                    for (int c = 0; c < REG_B; ++c) {
                        vb->chol[a * REG_B + c] = com_at(vb, a, c);
                    }
                }
                if (p == REG_B || magcal_la_cholesky(vb->chol, vb->chol, REG_B) != 0) {
                    return MAGCAL_BATCH_ERR_ROTATION;
                }
                return MAGCAL_BATCH_ERR_TORQUER;
            }
            return (j < REG_B) ? MAGCAL_BATCH_ERR_ROTATION : MAGCAL_BATCH_ERR_TORQUER;
        }
    }
    return MAGCAL_OK;
}

/* x^T C^-1 x for the factored regressors (x is overwritten by C^-1 x). */
static magcal_real_t quad_inv(const magcal_vbatch_t *vb, int p, magcal_real_t *x)
{
    magcal_real_t x0[MAGCAL_VBATCH_MAX_REG] = {MAGCAL_R(0.0)};
    memcpy(x0, x, (size_t)p * sizeof(x[0]));
    magcal_la_chol_solve(vb->chol, p, x);
    magcal_real_t s = MAGCAL_R(0.0);
    for (int j = 0; j < p; ++j) {
        s += x0[j] * x[j];
    }
    return s;
}

/* Polar decomposition G = Q S: S = (G^T G)^(1/2) = U diag(sqrt e) U^T,
 * Q = G S^-1. 0 if an eigenvalue of S is outside [EIG_MIN, EIG_MAX]. */
static int polar(const magcal_real_t g[3][3], magcal_real_t s_out[3][3], magcal_real_t q_out[3][3])
{
    magcal_real_t gtg[3][3], e[3], u[3][3], r[3], ri[3], sinv[3][3];
    for (int i = 0; i < 3; ++i) {
        for (int j = 0; j < 3; ++j) {
            gtg[i][j] = g[0][i] * g[0][j] + g[1][i] * g[1][j] + g[2][i] * g[2][j];
        }
    }
    magcal_la_jacobi3(gtg, e, u);
    for (int i = 0; i < 3; ++i) {
        if (!(e[i] > MAGCAL_R(0.0)) || !magcal_finite(e[i])) {
            return 0;
        }
        r[i] = magcal_sqrt(e[i]);
        if (r[i] < EIG_MIN || r[i] > EIG_MAX) {
            return 0;
        }
        ri[i] = MAGCAL_R(1.0) / r[i];
    }
    magcal_la_sym_from_eig(u, r, s_out);
    magcal_la_sym_from_eig(u, ri, sinv);
    for (int i = 0; i < 3; ++i) {
        for (int j = 0; j < 3; ++j) {
            q_out[i][j] = g[i][0] * sinv[0][j] + g[i][1] * sinv[1][j] + g[i][2] * sinv[2][j];
        }
    }
    return 1;
}

static magcal_real_t half_hypot(magcal_real_t a, magcal_real_t b)
{
    return MAGCAL_R(0.5) * magcal_sqrt(a * a + b * b);
}

/* Per axis i, with y the stored A H - B: beta = C_rr^-1 C_ry (coefficients
 * of B and u; G = I + those of B), c = rbar . beta - ybar,
 * RSS = C_yy - beta . C_ry, s^2 = RSS / (W - p - 1),
 * var(beta_j) = s^2 (C^-1)_jj, var(c) = s^2 (1 / W + rbar^T C^-1 rbar). */
static magcal_status_t solve_axes(magcal_vbatch_t *vb, int p, magcal_real_t g[3][3], magcal_real_t l[3][3],
                                  magcal_real_t c[3], magcal_real_t g_sd[3][3], magcal_real_t l_sd[3][3],
                                  magcal_real_t c_sd[3], magcal_real_t rss_w[3], magcal_real_t s2[3])
{
    const magcal_real_t dof = vb->wsum - (magcal_real_t)(p + 1);
    magcal_real_t inv_diag[MAGCAL_VBATCH_MAX_REG];
    for (int j = 0; j < p; ++j) {
        for (int k = 0; k < p; ++k) {
            vb->col[k] = (k == j) ? MAGCAL_R(1.0) : MAGCAL_R(0.0);
        }
        magcal_la_chol_solve(vb->chol, p, vb->col);
        inv_diag[j] = vb->col[j];
    }
    magcal_real_t rbar[MAGCAL_VBATCH_MAX_REG] = {MAGCAL_R(0.0)};
    memcpy(rbar, vb->mean, (size_t)p * sizeof(rbar[0]));
    const magcal_real_t lev = quad_inv(vb, p, rbar);
    for (int i = 0; i < 3; ++i) {
        const int iy = IDX_Y + i;
        magcal_real_t beta[MAGCAL_VBATCH_MAX_REG] = {MAGCAL_R(0.0)};
        for (int j = 0; j < p; ++j) {
            beta[j] = com_at(vb, iy, j);
        }
        const magcal_real_t fit = quad_inv(vb, p, beta);
        magcal_real_t rss = com_at(vb, iy, iy) - fit;
        if (rss < MAGCAL_R(0.0)) {
            rss = MAGCAL_R(0.0);
        }
        rss_w[i] = rss;
        s2[i] = rss / dof;
        magcal_real_t cc = -vb->mean[iy];
        for (int j = 0; j < p; ++j) {
            cc += vb->mean[j] * beta[j];
        }
        c[i] = cc;
        c_sd[i] = magcal_sqrt(s2[i] * (MAGCAL_R(1.0) / vb->wsum + lev));
        for (int j = 0; j < 3; ++j) {
            g[i][j] = beta[IDX_B + j] + ((i == j) ? MAGCAL_R(1.0) : MAGCAL_R(0.0));
            g_sd[i][j] = magcal_sqrt(s2[i] * inv_diag[IDX_B + j]);
            l[i][j] = (p == REG_BK) ? -beta[IDX_U + j] : MAGCAL_R(0.0);
            l_sd[i][j] = (p == REG_BK) ? magcal_sqrt(s2[i] * inv_diag[IDX_U + j]) : MAGCAL_R(0.0);
        }
        if (!magcal_finite(c[i]) || !magcal_finite(c_sd[i]) || !magcal_finite(s2[i])) {
            return MAGCAL_BATCH_ERR_NUMERIC;
        }
    }
    return MAGCAL_OK;
}

magcal_status_t magcal_vbatch_solve(magcal_vbatch_t *vb, magcal_vbatch_result_t *out)
{
    if (vb == NULL || out == NULL) {
        return MAGCAL_ERR_NULL;
    }
    memset(out, 0, sizeof(*out));
    if (vb->magic != VB_MAGIC) {
        return MAGCAL_ERR_NOT_INIT;
    }
    const int p = regressors(&vb->cfg);
    if (vb->used < vb->cfg.min_samples || !(vb->wsum > (magcal_real_t)(2 * p + 1))) {
        return MAGCAL_BATCH_ERR_TOO_FEW;
    }
    magcal_status_t st = factor(vb, p);
    if (st != MAGCAL_OK) {
        return st;
    }
    magcal_real_t g[3][3], l[3][3], c[3], g_sd[3][3], l_sd[3][3], c_sd[3], rss[3], s2[3];
    st = solve_axes(vb, p, g, l, c, g_sd, l_sd, c_sd, rss, s2);
    if (st != MAGCAL_OK) {
        return st;
    }
    magcal_real_t s[3][3], qm[3][3];
    for (int i = 0; i < 3; ++i) {
        for (int j = 0; j < 3; ++j) {
            if (!magcal_finite(g[i][j]) || !magcal_finite(l[i][j])) {
                return MAGCAL_BATCH_ERR_NUMERIC;
            }
        }
    }
    if (!polar(g, s, qm)) {
        return MAGCAL_BATCH_ERR_NONPHYSICAL;
    }
    const magcal_real_t norm = vb->cfg.field_norm_nT;
    /* M = Q^T; b = M c; K = M L (physical units) */
    for (int i = 0; i < 3; ++i) {
        for (int j = 0; j < 3; ++j) {
            out->G[i][j] = g[i][j];
            out->M[i][j] = qm[j][i];
        }
    }
    for (int i = 0; i < 3; ++i) {
        out->bias_nT[i] = (out->M[i][0] * c[0] + out->M[i][1] * c[1] + out->M[i][2] * c[2]) * norm;
        out->bias_sigma_nT[i] = c_sd[i] * norm;
        for (int j = 0; j < 3; ++j) {
            out->K_nT[i][j] = (out->M[i][0] * l[0][j] + out->M[i][1] * l[1][j] + out->M[i][2] * l[2][j]) * norm;
            out->K_sigma_nT[i][j] = l_sd[i][j] * norm;
        }
        out->residual_rms_nT[i] = magcal_sqrt(rss[i] / vb->wsum) * norm;
    }
    /* D = S - I, packed D11 D22 D33 D12 D13 D23 */
    out->D[0] = s[0][0] - MAGCAL_R(1.0);
    out->D[1] = s[1][1] - MAGCAL_R(1.0);
    out->D[2] = s[2][2] - MAGCAL_R(1.0);
    out->D[3] = s[0][1];
    out->D[4] = s[0][2];
    out->D[5] = s[1][2];
    out->D_sigma[0] = g_sd[0][0];
    out->D_sigma[1] = g_sd[1][1];
    out->D_sigma[2] = g_sd[2][2];
    out->D_sigma[3] = half_hypot(g_sd[0][1], g_sd[1][0]);
    out->D_sigma[4] = half_hypot(g_sd[0][2], g_sd[2][0]);
    out->D_sigma[5] = half_hypot(g_sd[1][2], g_sd[2][1]);
    /* M = Rz(z) Ry(y) Rx(x): x = atan2(M21, M22), y = -asin(M20), z = atan2(M10, M00) */
    magcal_real_t m20 = out->M[2][0];
    m20 = (m20 > MAGCAL_R(1.0)) ? MAGCAL_R(1.0) : ((m20 < MAGCAL_R(-1.0)) ? MAGCAL_R(-1.0) : m20);
    out->misalign_rad[0] = vb_atan2(out->M[2][1], out->M[2][2]);
    out->misalign_rad[1] = -vb_asin(m20);
    out->misalign_rad[2] = vb_atan2(out->M[1][0], out->M[0][0]);
    /* G = I + D - [m x]: m_x from G23, G32; m_y from G13, G31; m_z from G12, G21 */
    out->misalign_sigma_rad[0] = half_hypot(g_sd[1][2], g_sd[2][1]);
    out->misalign_sigma_rad[1] = half_hypot(g_sd[0][2], g_sd[2][0]);
    out->misalign_sigma_rad[2] = half_hypot(g_sd[0][1], g_sd[1][0]);
    const magcal_real_t sn = vb->cfg.sensor_noise_nT * vb->inv_norm;
    out->noise_ratio = magcal_sqrt((s2[0] + s2[1] + s2[2]) / (MAGCAL_R(3.0) * sn * sn));
    out->used = vb->used;
    return MAGCAL_OK;
}
