/* SPDX-License-Identifier: Apache-2.0 */
/* The float filter itself: magcal_init, magcal_reset and the step (time
 * update, unscented measurement update, covariance repair and inflation).
 * The header magcal.h documents the behaviour; this file documents why. */
#include <stddef.h>
#include <string.h>

#include "magcal_adapt_int.h"
#include "magcal_float.h"
#include "magcal_integrity.h"
#include "magcal_linalg.h"
#include "magcal_vector.h"

/* The update is shortened by halving at most this many times to stay
 * inside the plausibility bounds. */
#define MAX_STEP_HALVINGS 4

/* Smallest corrected-field length (normalised) for which the magnitude and
 * its direction are meaningful. */
#define MIN_FIELD_NORMALISED MAGCAL_R(1e-3)

/* ------------------------------------------------------------------------
 * Initialisation
 * ------------------------------------------------------------------------ */

/* Start afresh: initial estimate, no history, no checkpoint, zero counters. */
static void start(magcal_filter_t *f)
{
    magcal_initial_estimate(f);
    memset(f->S, 0, sizeof(f->S));
    memset(&f->checkpoint, 0, sizeof(f->checkpoint));
    memset(f->e.prev_duty, 0, sizeof(f->e.prev_duty));
    magcal_forget_inputs(f);
    magcal_track_start(&f->track);
    magcal_adapt_reset(&f->ad, f->cfg.duty_lag);
    magcal_seal_state(f);
}

magcal_status_t magcal_init(magcal_filter_t *filt, const magcal_config_t *cfg)
{
    if (filt == NULL || cfg == NULL) {
        return MAGCAL_ERR_NULL;
    }
    /* cfg may lie inside filt (magcal_init(&f, &f.cfg)): copy it out
     * before the object is cleared, field by field: the caller's padding
     * bytes may be uninitialised and the checksum sums the copy's bytes. */
    magcal_config_t c;
    magcal_config_copy(&c, cfg);
    filt->magic = 0u;
    const magcal_status_t st = magcal_config_check(&c);
    if (st != MAGCAL_OK) {
        return st;
    }
    memset(filt, 0, sizeof(*filt));
    memcpy(&filt->cfg, &c, sizeof(filt->cfg));
    filt->cfg.integrity_check = magcal_integrity_flag(c.integrity_check);
    magcal_seal_config(filt);
    magcal_derive(filt);
    magcal_seal_derived(filt);
    start(filt);
    magcal_filter_mark(filt);
    return MAGCAL_OK;
}

magcal_status_t magcal_reset(magcal_filter_t *filt)
{
    if (filt == NULL) {
        return MAGCAL_ERR_NULL;
    }
    const magcal_status_t st = magcal_filter_open(filt);
    if (st != MAGCAL_OK) {
        return st;
    }
    magcal_derive(filt);
    magcal_seal_derived(filt);
    start(filt);
    return MAGCAL_OK;
}

/* ------------------------------------------------------------------------
 * Time update
 * ------------------------------------------------------------------------ */

/* P_ii += q_i dt (random walk; the prediction of the mean is the identity);
 * the bias and D q_i times the drift adaptation's factor (what drifts with
 * temperature or age moves both the offset and the scale). */
static void predict(magcal_filter_t *f, magcal_real_t dt)
{
    const int n = (int)f->k.n;
    /* The tops of the two variance ranges (magcal_variance_range), once. */
    magcal_real_t lo, hi_nt, hi_d;
    magcal_variance_range(f, MAGCAL_IDX_B, &lo, &hi_nt);
    magcal_variance_range(f, MAGCAL_IDX_D, &lo, &hi_d);
    const magcal_real_t qscale = f->ad.bias_q_scale;
    for (int i = 0; i < n; ++i) {
        magcal_real_t *pii = &f->e.P[i * n + i];
        /* A variance grows up to the top of its range and no further (only
         * growth is skipped, so P stays positive definite). */
        const int b_or_d = i < MAGCAL_IDX_D + MAGCAL_N_D;
        const magcal_real_t hi = (b_or_d ? i >= MAGCAL_IDX_D : magcal_d_like(&f->k.lay, i)) ? hi_d : hi_nt;
        const magcal_real_t q = b_or_d ? f->k.q[i] * qscale : f->k.q[i];
        const magcal_real_t v = *pii + q * dt;
        if (v <= hi) {
            *pii = v;
        }
    }
}

/* Elapsed microseconds (at most max_gap_us, whose whole seconds fit an
 * int32) as seconds, through int32 only: conversions between float and
 * 64-bit integers would pull double-precision helpers into a float32
 * build. Short gaps (the usual case) convert in one step. */
static magcal_real_t seconds(uint64_t d)
{
    if (d <= (uint64_t)INT32_MAX) {
        return (magcal_real_t)(int32_t)d / (magcal_real_t)MAGCAL_US_PER_S;
    }
    return (magcal_real_t)(int32_t)(d / (uint64_t)MAGCAL_US_PER_S) +
           (magcal_real_t)(int32_t)(d % (uint64_t)MAGCAL_US_PER_S) / (magcal_real_t)MAGCAL_US_PER_S;
}

/* ------------------------------------------------------------------------
 * Measurement update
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

/* The measurement transform's 3x3 quantities in the workspace S: P_y, its
 * factor L (row-major 3x3 each), the magnitude changes of the 3 pairs and
 * v = L^-T w (n >= 9, so S has room). */
#define WS_PY 0
#define WS_L 9
#define WS_DZP 18
#define WS_DZM 21
#define WS_V 24

/* The magnitude changes of the sigma-point pairs y0 +/- gamma d_j about
 * z0 = |y0| (d_j = M L_j, or L_j itself with M = I: the 3x3 factor), in
 * dzp[j], dzm[j]:
 *   z+/- - z0 = (+/-2 y0.dy + |dy|^2) / (|y0 +/- dy| + |y0|),  dy = gamma d_j,
 * without the cancellation of subtracting two magnitudes near 1. Returns
 *   HPH = Wc0 (zhat - z0)^2 + Wi sum (dz - (zhat - z0))^2,  zhat - z0 = Wi sum(dz). */
static magcal_real_t sigma_pair(const magcal_filter_t *f, const magcal_real_t y0[3], magcal_real_t z0,
                                const magcal_real_t d[3], magcal_real_t *dzp, magcal_real_t *dzm)
{
    magcal_real_t a = MAGCAL_R(0.0), c = MAGCAL_R(0.0), zp = MAGCAL_R(0.0), zm = MAGCAL_R(0.0);
    for (int i = 0; i < 3; ++i) {
        const magcal_real_t dy = f->k.gamma * d[i];
        a += y0[i] * dy;
        c += dy * dy;
        zp += (y0[i] + dy) * (y0[i] + dy);
        zm += (y0[i] - dy) * (y0[i] - dy);
    }
    *dzp = (MAGCAL_R(2.0) * a + c) / (magcal_sqrt(zp) + z0);
    *dzm = (c - MAGCAL_R(2.0) * a) / (magcal_sqrt(zm) + z0);
    return *dzp + *dzm;
}

/* HPH from the m pairs' magnitude changes and their sum (sigma_pair). */
static magcal_real_t spread(const magcal_filter_t *f, const magcal_real_t *dzp, const magcal_real_t *dzm, int m,
                            magcal_real_t sum_dz)
{
    const magcal_real_t dzhat = f->k.wi * sum_dz;
    magcal_real_t hph = f->k.wc0 * dzhat * dzhat;
    for (int j = 0; j < m; ++j) {
        const magcal_real_t ep = dzp[j] - dzhat;
        const magcal_real_t em = dzm[j] - dzhat;
        hph += f->k.wi * (ep * ep + em * em);
    }
    return hph;
}

/* The step's corrected fields and rows of P M^T: magcal_field_rows
 * (src/magcal_float.h) for this filter's layout, in one out-of-line copy
 * for the step's calls. */
static void field_rows(const magcal_filter_t *f, const magcal_real_t *v, int rows, size_t stride, magcal_real_t base,
                       const magcal_real_t b[3], const magcal_real_t u[3], const magcal_term_in_t *tin,
                       magcal_real_t *const out[3])
{
    magcal_field_rows(&f->k.lay, v, rows, stride, base, b, u, tin, out);
}

/* One row of field_rows into y[3]: the corrected field of the state v
 * (base 1) or the change M v for an offset (base 0). */
static void field_at(const magcal_filter_t *f, const magcal_real_t *v, magcal_real_t base, const magcal_real_t b[3],
                     const magcal_real_t u[3], const magcal_term_in_t *tin, magcal_real_t y[3])
{
    magcal_real_t *const out[3] = {&y[0], &y[1], &y[2]};
    field_rows(f, v, 1, 0u, base, b, u, tin, out);
}

/* The state transform (MAGCAL_UKF_STATE): sigma points x +/- gamma L_j,
 * L_j column j (row j of S) of the Cholesky factor of P, d_j = M L_j.
 * HPH in *hph; the pairs' magnitude changes stay in dz_plus, dz_minus for
 * the gain. MAGCAL_REJ_COVARIANCE if P does not factorise. */
static magcal_status_t sigma_state(magcal_filter_t *f, const magcal_real_t b[3], const magcal_real_t u[3],
                                   const magcal_term_in_t *tin, const magcal_real_t y0[3], magcal_real_t z0,
                                   magcal_real_t *hph)
{
    const int n = (int)f->k.n;
    if (magcal_la_cholesky(f->e.P, f->S, n) != 0) {
        return MAGCAL_REJ_COVARIANCE;
    }
    magcal_real_t sum_dz = MAGCAL_R(0.0);
    for (int j = 0; j < n; ++j) {
        magcal_real_t d[3];
        field_at(f, &f->S[(size_t)j * (size_t)n], MAGCAL_R(0.0), b, u, tin, d);
        sum_dz += sigma_pair(f, y0, z0, d, &f->dz_plus[j], &f->dz_minus[j]);
    }
    *hph = spread(f, f->dz_plus, f->dz_minus, n, sum_dz);
    return MAGCAL_OK;
}

/* G = Pxz / Pzz with Pxz_i = Wi gamma sum_{j<=i} L_ij (dz_j+ - dz_j-)
 * (gscale = Wi gamma / Pzz); row j of S is column j of L. */
static void gain_state(magcal_filter_t *f, magcal_real_t gscale)
{
    const int n = (int)f->k.n;
    for (int i = 0; i < n; ++i) {
        f->gain[i] = MAGCAL_R(0.0);
    }
    for (int j = 0; j < n; ++j) {
        const magcal_real_t w = f->dz_plus[j] - f->dz_minus[j];
        const magcal_real_t *row = &f->S[(size_t)j * (size_t)n];
        for (int i = j; i < n; ++i) {
            f->gain[i] += row[i] * w;
        }
    }
    for (int i = 0; i < n; ++i) {
        f->gain[i] *= gscale;
    }
}

/* The test of positive definiteness that the state transform's Cholesky
 * factor makes every step: every variance positive and finite (every
 * step; a failed update shows there first), and the whole factorisation
 * every MAGCAL_PD_CHECK_INTERVAL samples. */
static int covariance_pd(magcal_filter_t *f)
{
    const int n = (int)f->k.n;
    int ok = 1;
    for (int i = 0; i < n; ++i) {
        const magcal_real_t v = f->e.P[i * n + i];
        if (!(v > MAGCAL_R(0.0)) || !magcal_finite(v)) {
            ok = 0;
        }
    }
    if (ok && (f->track.counters.samples % MAGCAL_PD_CHECK_INTERVAL) == 0u) {
        ok = magcal_la_cholesky(f->e.P, f->S, n) == 0;
    }
    return ok;
}

/* A pivot of the 3x3 factor of P_y: positive and finite. */
static int pivot_ok(magcal_real_t c)
{
    return (c > MAGCAL_R(0.0)) && magcal_finite(c);
}

/* The measurement transform (MAGCAL_UKF_MEASUREMENT). The measurement
 * depends on x only through y = M x + c, so the transform runs in the 3
 * dimensions of y:
 *   P_M = P M^T (n x 3),  P_y = M P_M = L L^T (3 x 3 Cholesky),
 *   sigma points y0 +/- gamma L_k (the weights of 3 dimensions),
 *   P_yz = Wi gamma L w,  w_k = dz_k+ - dz_k-,
 *   Pxz = P_M P_y^-1 P_yz = Wi gamma P_M L^-T w  (v = L^-T w, in S).
 * Exact for the linear part; the two transforms differ beyond second
 * order. Row i of P M^T is M applied to row i of P, so P is written out
 * in full first (magcal_mirror_covariance: mirrored 1 if the step's check
 * did it on the way, as the time update and the bias opening change only
 * the diagonal); P M^T goes by columns into dz_plus, dz_minus and gain.
 * HPH in *hph. MAGCAL_REJ_COVARIANCE if P fails covariance_pd or P_y does
 * not factorise. */
static magcal_status_t sigma_measurement(magcal_filter_t *f, const magcal_real_t b[3], const magcal_real_t u[3],
                                         const magcal_term_in_t *tin, const magcal_real_t y0[3], magcal_real_t z0,
                                         int mirrored, magcal_real_t *hph)
{
    const int n = (int)f->k.n;
    if (!covariance_pd(f)) {
        return MAGCAL_REJ_COVARIANCE;
    }
    if (!mirrored) {
        uint32_t unused[2];
        magcal_mirror_covariance(f, unused);
    }
    magcal_real_t *const pm[3] = {f->dz_plus, f->dz_minus, f->gain};
    field_rows(f, f->e.P, n, (size_t)n, MAGCAL_R(0.0), b, u, tin, pm);
    /* P_y = M P_M, row r = M applied to column r of P_M (the lower
     * triangle is used). */
    magcal_real_t *const py = &f->S[WS_PY];
    magcal_real_t *const l = &f->S[WS_L];
    for (int r = 0; r < 3; ++r) {
        field_at(f, pm[r], MAGCAL_R(0.0), b, u, tin, &py[(size_t)3 * (size_t)r]);
    }
    /* L L^T = P_y: L_jj = sqrt(p_jj - sum_{k<j} L_jk^2),
     * L_ij = (p_ij - sum_{k<j} L_ik L_jk) / L_jj, i > j, written out for
     * 3 x 3 (the loops cost more than the arithmetic); the upper triangle
     * of l is zero. */
    magcal_real_t piv = py[0];
    if (!pivot_ok(piv)) {
        return MAGCAL_REJ_COVARIANCE;
    }
    l[0] = magcal_sqrt(piv);
    l[3] = py[3] / l[0];
    l[6] = py[6] / l[0];
    piv = py[4] - l[3] * l[3];
    if (!pivot_ok(piv)) {
        return MAGCAL_REJ_COVARIANCE;
    }
    l[4] = magcal_sqrt(piv);
    l[7] = (py[7] - l[6] * l[3]) / l[4];
    piv = py[8] - l[6] * l[6] - l[7] * l[7];
    if (!pivot_ok(piv)) {
        return MAGCAL_REJ_COVARIANCE;
    }
    l[8] = magcal_sqrt(piv);
    l[1] = MAGCAL_R(0.0);
    l[2] = MAGCAL_R(0.0);
    l[5] = MAGCAL_R(0.0);
    magcal_real_t *const dzp = &f->S[WS_DZP];
    magcal_real_t *const dzm = &f->S[WS_DZM];
    magcal_real_t *const v = &f->S[WS_V];
    magcal_real_t sum_dz = MAGCAL_R(0.0);
    for (int k = 0; k < 3; ++k) {
        /* column k of L is row k of L^T; the upper triangle of l is zero */
        const magcal_real_t d[3] = {l[k], l[3 + k], l[6 + k]};
        sum_dz += sigma_pair(f, y0, z0, d, &dzp[k], &dzm[k]);
    }
    *hph = spread(f, dzp, dzm, 3, sum_dz);
    /* L^T v = w by back substitution: v_k = (w_k - sum_{i>k} L_ik v_i) / L_kk. */
    for (int k = 2; k >= 0; --k) {
        magcal_real_t c = dzp[k] - dzm[k];
        for (int i = k + 1; i < 3; ++i) {
            c -= l[3 * i + k] * v[i];
        }
        v[k] = c / l[3 * k + k];
    }
    return MAGCAL_OK;
}

/* G = Wi gamma P_M v / Pzz (gscale = Wi gamma / Pzz), in place over the
 * third column of P_M. */
static void gain_measurement(magcal_filter_t *f, magcal_real_t gscale)
{
    const int n = (int)f->k.n;
    const magcal_real_t *v = &f->S[WS_V];
    const magcal_real_t v0 = v[0] * gscale, v1 = v[1] * gscale, v2 = v[2] * gscale;
    for (int i = 0; i < n; ++i) {
        f->gain[i] = f->dz_plus[i] * v0 + f->dz_minus[i] * v1 + f->gain[i] * v2;
    }
}

/* A component held at a bound by the projection of the update is placed
 * this fraction of its bound inside it. */
#define BOUND_HOLD_MARGIN MAGCAL_R(0.999)

/* A full step x+ = x + G nu that leaves a bias or K bound is projected
 * onto the bounds it crosses with the posterior covariance
 * P+ = P - G G^T Pzz as the metric (magcal_la_project_bounds, the estimate
 * projection of a constrained Kalman filter):
 *   x_c = x+ - P+ A^T (A P+ A^T)^-1 (A x+ - c),
 * A selecting the components beyond, c their bound times
 * BOUND_HOLD_MARGIN. D's bounds are on its eigenvalues: not projected
 * (bound 0). The covariance stays P+ (see magcal_linalg.h). The bounds go
 * into dz_minus and the factor into S (both free after the gain); x holds
 * x+ on entry and x_c on return. The number of components held, 0, or -1
 * (x is then not usable). */
static int hold_at_bounds(magcal_filter_t *f, magcal_real_t nu, magcal_real_t pzz, magcal_real_t *x)
{
    const int n = (int)f->k.n;
    const int last = (int)f->k.lay.model;
    const magcal_real_t hb = f->cfg.max_bias_nT * f->k.inv_norm * BOUND_HOLD_MARGIN;
    const magcal_real_t hk = f->cfg.max_k_nT * f->k.inv_norm * BOUND_HOLD_MARGIN;
    magcal_real_t *const bound = f->dz_minus;
    for (int i = 0; i < last; ++i) {
        bound[i] = (i < MAGCAL_IDX_D) ? hb : ((i >= MAGCAL_IDX_K) ? hk : MAGCAL_R(0.0));
    }
    return magcal_la_project_bounds(f->e.P, n, f->gain, pzz, f->e.x, nu, bound, last, f->S, x);
}

/* One unscented measurement update with the scalar measurement |H|.
 *
 * Measurement model (normalised units): h(x) = |y(x)|,
 *   y(x) = (I + D) B - b - K u (+ the terms),  linear in x: y(x + d) = y(x) + M d.
 * The sigma points (sigma_measurement by default, sigma_state with
 * cfg.ukf_transform MAGCAL_UKF_STATE) give HPH and Pxz; then
 *   Pzz = HPH + R,  G = Pxz / Pzz,  x += G nu,  P -= G G^T Pzz,  nu = |H| - z_0.
 * The innovation is taken about z_0 = |y(x)|, the magnitude at the
 * estimate, not about zhat: while the state is far less known than the
 * field is large, zhat - z_0 ~ tr(P_perp) / 2 |y0| (the convexity of the
 * magnitude; ~1,000 nT with the default prior) and an update about zhat
 * pulls the estimate inside the sphere, so the calibrated field of the
 * first minutes reads that much low. Converged, the two agree to far
 * below the noise.
 * R = y0^T Sigma y0 / |y0|^2 + sigma_ref^2: the sensor noise projected on
 * the field direction plus the reference-field error. On MAGCAL_OK,
 * p_block holds the checksum of the new lower triangle of P on its own,
 * made as it is written (magcal_seal_state_p). b is the normalised
 * reading, y0 = y(x) (checked_update computed both). */
static magcal_status_t update(magcal_filter_t *f, const magcal_sample_t *s, const magcal_real_t b[3],
                              const magcal_real_t u[3], const magcal_term_in_t *tin, const magcal_real_t y0[3],
                              const magcal_real_t *u_alt, int mirrored, magcal_adapt_in_t *ai, magcal_result_t *r,
                              uint32_t p_block[2])
{
    const int n = (int)f->k.n;
    const int state_ut = f->cfg.ukf_transform == MAGCAL_UKF_STATE;
    const magcal_real_t inv = f->k.inv_norm;
    const magcal_real_t z0sq = y0[0] * y0[0] + y0[1] * y0[1] + y0[2] * y0[2];
    const magcal_real_t z0 = magcal_sqrt(z0sq);
    if (!(z0 > MIN_FIELD_NORMALISED) || !magcal_finite(z0)) {
        return MAGCAL_REJ_NUMERIC;
    }

    magcal_real_t pzz = MAGCAL_R(0.0);
    const magcal_status_t sst =
        state_ut ? sigma_state(f, b, u, tin, y0, z0, &pzz) : sigma_measurement(f, b, u, tin, y0, z0, mirrored, &pzz);
    if (sst != MAGCAL_OK) {
        repair_covariance(f);
        r->flags |= MAGCAL_FLAG_COV_REPAIRED;
        return sst;
    }

    /* R = (sum_i y0_i^2 sigma_i^2) / |y0|^2 + (s_ref^2 + (rel |H|)^2) / N^2 */
    const magcal_real_t sref = (s->href_sigma_nT > MAGCAL_R(0.0) ? s->href_sigma_nT : f->cfg.ref_sigma_nT) * inv;
    const magcal_real_t srel = f->cfg.ref_sigma_rel * s->href_nT * inv;
    const magcal_real_t rvar =
        (y0[0] * y0[0] * f->k.noise_var[0] + y0[1] * y0[1] * f->k.noise_var[1] + y0[2] * y0[2] * f->k.noise_var[2]) /
            z0sq +
        sref * sref + srel * srel;
    /* The noise the data show: R times the learnt scale squared. */
    const magcal_real_t rscaled = rvar * f->ad.noise_scale * f->ad.noise_scale;
    const magcal_real_t hph = pzz;
    pzz += rscaled;

    const magcal_real_t nu = s->href_nT * inv - z0;
    if (!magcal_finite(pzz) || !(pzz > MAGCAL_R(0.0)) || !magcal_finite(nu)) {
        return MAGCAL_REJ_NUMERIC;
    }
    /* What the self-checks see: e = y0 / |y0|, nu, its variance and parts,
     * and nu with the other lag's duty, nu_alt = nu + |y0| - |y_alt| (the
     * same sigma-point correction for both). */
    for (int i = 0; i < 3; ++i) {
        ai->e[i] = y0[i] / z0;
    }
    ai->nu = nu;
    ai->s = pzz;
    ai->hph = hph;
    ai->r = rscaled;
    ai->have_alt = 0;
    if (u_alt != NULL) {
        magcal_real_t ya[3];
        field_at(f, f->e.x, MAGCAL_R(1.0), b, u_alt, tin, ya);
        ai->nu_alt = nu + z0 - magcal_sqrt(ya[0] * ya[0] + ya[1] * ya[1] + ya[2] * ya[2]);
        ai->have_alt = magcal_finite(ai->nu_alt);
    }
    const magcal_real_t nis = nu * nu / pzz;
    r->innovation_nT = nu * f->cfg.field_norm_nT;
    r->nis = nis;
    if (!(nis <= f->cfg.gate_nis)) {
        return MAGCAL_REJ_OUTLIER;
    }

    const magcal_real_t gscale = f->k.wi * f->k.gamma / pzz;
    if (state_ut) {
        gain_state(f, gscale);
    } else {
        gain_measurement(f, gscale);
    }
    for (int i = 0; i < n; ++i) {
        if (!magcal_finite(f->gain[i])) {
            return MAGCAL_REJ_NUMERIC;
        }
    }

    /* The step x + G nu if it is plausible. If not, and it leaves a bias
     * or K bound, its projection onto the bounds (hold_at_bounds) if that
     * is plausible. Otherwise (the projection cannot be made, or D's
     * eigenvalues or a term leave their bounds) the step shortened as
     * without the projection, x + s G nu with s = 1/2, ..., 1/16, until it
     * is plausible; then MAGCAL_REJ_BOUNDS. The candidate state lives in
     * the workspace (dz_plus is no longer needed), not on the stack. */
    magcal_real_t step = MAGCAL_R(1.0);
    magcal_real_t *cand = f->dz_plus;
    for (int i = 0; i < n; ++i) {
        cand[i] = f->e.x[i] + f->gain[i] * nu;
    }
    int ok = magcal_state_plausible(&f->cfg, &f->k.lay, inv, cand);
    if (!ok) {
        const int held = hold_at_bounds(f, nu, pzz, cand);
        ok = (held > 0) && magcal_state_plausible(&f->cfg, &f->k.lay, inv, cand);
        for (int h = 0; h < MAX_STEP_HALVINGS && !ok; ++h) {
            step *= MAGCAL_R(0.5);
            for (int i = 0; i < n; ++i) {
                cand[i] = f->e.x[i] + step * f->gain[i] * nu;
            }
            ok = magcal_state_plausible(&f->cfg, &f->k.lay, inv, cand);
        }
        if (!ok) {
            return MAGCAL_REJ_BOUNDS;
        }
        r->flags |= MAGCAL_FLAG_STEP_SHORTENED;
    }
    memcpy(f->e.x, cand, (size_t)n * sizeof(f->e.x[0]));

    /* Covariance with the gain s G (Joseph form for a scalar measurement):
     * P -= (2 s - s^2) G G^T Pzz; s = 1 is the optimal update (and the
     * projected step's P+, see hold_at_bounds). */
    const magcal_real_t pscale = (MAGCAL_R(2.0) * step - step * step) * pzz;
    uint32_t blk[2] = {0u, 0u}; /* local: the sums stay in registers */
    for (int i = 0; i < n; ++i) {
        const magcal_real_t gi = f->gain[i] * pscale;
        magcal_real_t *row = &f->e.P[(size_t)i * (size_t)n];
        for (int j = 0; j <= i; ++j) {
            const magcal_real_t v = row[j] - gi * f->gain[j];
            row[j] = v;
            magcal_sum_value(blk, v);
        }
    }
    p_block[0] = blk[0];
    p_block[1] = blk[1];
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

/* ------------------------------------------------------------------------
 * Step
 * ------------------------------------------------------------------------ */

/* The duty lag in use: the configured one, or the one MAGCAL_LAG_AUTO chose. */
uint8_t magcal_lag_in_use(const magcal_filter_t *f)
{
    return (f->cfg.duty_lag == MAGCAL_LAG_AUTO) ? (uint8_t)f->ad.lag : f->cfg.duty_lag;
}

/* The duty the other lag would use, or NULL (model 9, or that duty is not valid). */
static const magcal_real_t *other_duty(const magcal_filter_t *f, uint8_t lag, const magcal_sample_t *s)
{
    magcal_status_t why = MAGCAL_OK;
    if ((int)f->k.lay.model == (int)MAGCAL_MODEL_9) {
        return NULL;
    }
    if (lag != 0u) {
        return magcal_duty_check(s->duty, &why) ? s->duty : NULL;
    }
    return (f->track.prev_duty_valid != 0u) ? f->e.prev_duty : NULL;
}

/* P_bb += v I, each variance capped at the top of its range: adding a
 * non-negative diagonal keeps P positive definite. added (or NULL)
 * receives what each variance grew by. */
static void open_bias(magcal_filter_t *f, magcal_real_t v, magcal_real_t *added)
{
    const int n = (int)f->k.n;
    for (int i = MAGCAL_IDX_B; i < MAGCAL_IDX_B + MAGCAL_N_BIAS; ++i) {
        magcal_real_t lo, hi;
        magcal_variance_range(f, i, &lo, &hi);
        const magcal_real_t before = f->e.P[i * n + i];
        const magcal_real_t p = before + v;
        f->e.P[i * n + i] = (p < hi) ? p : ((before < hi) ? hi : before);
        if (added != NULL) {
            added[i - MAGCAL_IDX_B] = f->e.P[i * n + i] - before;
        }
    }
}

/* Move the bias by the step of the reading test (sign 1), or back (-1),
 * if the result is plausible (the candidate in the workspace, as in
 * update). 1 if moved. */
static int shift_bias(magcal_filter_t *f, magcal_real_t sign)
{
    const size_t n = (size_t)f->k.n;
    memcpy(f->dz_plus, f->e.x, n * sizeof(f->e.x[0]));
    magcal_adapt_step_shift(&f->ad, f->dz_plus, sign);
    if (!magcal_state_plausible(&f->cfg, &f->k.lay, f->k.inv_norm, f->dz_plus)) {
        return 0;
    }
    memcpy(f->e.x, f->dz_plus, n * sizeof(f->e.x[0]));
    return 1;
}

/* A tentative step the next reading did not continue (two spikes alike):
 * the bias moves back and the variances it opened close again, P_bb -=
 * what was added (P is then what it was plus the random walk since, or an
 * inflation of that: positive definite). 1 if the bias moved back. */
static int undo_step(magcal_filter_t *f)
{
    const int n = (int)f->k.n;
    const int moved = (f->ad.step_moved != 0u) ? shift_bias(f, MAGCAL_R(-1.0)) : 0;
    for (int i = MAGCAL_IDX_B; i < MAGCAL_IDX_B + MAGCAL_N_BIAS; ++i) {
        magcal_real_t lo, hi;
        magcal_variance_range(f, i, &lo, &hi);
        const magcal_real_t p = f->e.P[i * n + i] - f->ad.step_open[i - MAGCAL_IDX_B];
        if (p >= lo) {
            f->e.P[i * n + i] = p;
        }
    }
    memset(f->ad.step_open, 0, sizeof(f->ad.step_open));
    f->ad.step_moved = 0u;
    return moved;
}

/* What the self-checks decided for the covariance: open the bias, scale P
 * (positive factor: P stays positive definite; skipped if a variance would
 * leave its range), widen it after a lag switch. 1 if P was changed. */
static int apply_adapt(magcal_filter_t *f, const magcal_adapt_act_t *act, magcal_result_t *r)
{
    const int n = (int)f->k.n;
    int changed = 0;
    if (act->open_bias_var > MAGCAL_R(0.0)) {
        open_bias(f, act->open_bias_var, NULL);
        changed = 1;
    }
    if (act->jump) {
        r->flags |= MAGCAL_FLAG_BIAS_JUMP;
        /* the jump's estimate, kept if plausible (the candidate in the workspace) */
        const size_t nb = (size_t)f->k.n;
        memcpy(f->dz_plus, f->e.x, nb * sizeof(f->e.x[0]));
        for (int i = 0; i < MAGCAL_N_BIAS; ++i) {
            f->dz_plus[MAGCAL_IDX_B + i] += act->bias_shift[i];
        }
        if (magcal_state_plausible(&f->cfg, &f->k.lay, f->k.inv_norm, f->dz_plus)) {
            memcpy(f->e.x, f->dz_plus, nb * sizeof(f->e.x[0]));
            r->flags |= MAGCAL_FLAG_BIAS_MOVED;
        }
    }
    if (act->p_scale != MAGCAL_R(1.0)) {
        int fits = 1;
        for (int i = 0; i < n; ++i) {
            magcal_real_t lo, hi;
            magcal_variance_range(f, i, &lo, &hi);
            const magcal_real_t v = f->e.P[i * n + i] * act->p_scale;
            fits = fits && v >= lo && v <= hi;
        }
        for (int i = 0; i < n && fits; ++i) {
            for (int j = 0; j <= i; ++j) {
                f->e.P[i * n + j] *= act->p_scale;
            }
        }
        if (fits) {
            /* recorded only when made: a refused scaling is tried again */
            f->ad.noise_scale_p = act->noise_scale_p;
        }
        changed = changed || fits;
    }
    if (act->lag_switched) {
        /* Every parameter was fitted with the other duty: widen as after
         * a run of outliers. */
        inflate_covariance(f);
        r->flags |= MAGCAL_FLAG_LAG_SWITCHED;
        changed = 1;
    }
    return changed;
}

/* The stuck-sensor and reading tests before the update (MAGCAL_REJ_STUCK,
 * MAGCAL_REJ_SPIKE, or a step that opens the bias covariance), the update,
 * and what its innovation tells the self-checks. *p_fresh is 1 if p_block
 * is the checksum of P as the step leaves it (update's, P unchanged since). */
static magcal_status_t checked_update(magcal_filter_t *f, const magcal_sample_t *s, const magcal_vector_ops_t *vec,
                                      const magcal_attitude_t *att, const magcal_real_t u[3],
                                      const magcal_term_in_t *tin, uint8_t lag, magcal_real_t dt, int mirrored,
                                      magcal_result_t *r, uint32_t p_block[2], int *p_fresh)
{
    const int model = (int)f->k.lay.model;
    const int settled = f->track.converged != 0u;
    const magcal_real_t inv = f->k.inv_norm;
    const magcal_real_t b[3] = {s->b_nT[0] * inv, s->b_nT[1] * inv, s->b_nT[2] * inv};
    if (magcal_adapt_stuck(&f->ad, &f->cfg, s->b_nT)) {
        return MAGCAL_REJ_STUCK;
    }
    /* A reading the calibration maps to (almost) nothing, or beyond the
     * range of the arithmetic, is refused as the update would refuse it,
     * and does not enter the reading history. */
    magcal_real_t y0[3];
    field_at(f, f->e.x, MAGCAL_R(1.0), b, u, tin, y0);
    const magcal_real_t z0 = magcal_sqrt(y0[0] * y0[0] + y0[1] * y0[1] + y0[2] * y0[2]);
    if (!(z0 > MIN_FIELD_NORMALISED) || !magcal_finite(z0)) {
        return MAGCAL_REJ_NUMERIC;
    }
    magcal_real_t open_var = MAGCAL_R(0.0);
    const magcal_real_t noise_var = f->k.noise_var[0] + f->k.noise_var[1] + f->k.noise_var[2];
    /* The duty that acted (the lag applied) tells the test when the
     * torquer field changed, whether or not the model has terms for it. */
    magcal_status_t why = MAGCAL_OK;
    static const magcal_real_t no_duty[3] = {MAGCAL_R(0.0), MAGCAL_R(0.0), MAGCAL_R(0.0)};
    const magcal_real_t *commanded = no_duty;
    if (lag == 0u && magcal_duty_check(s->duty, &why)) {
        commanded = s->duty;
    } else if (lag != 0u && f->track.prev_duty_valid != 0u) {
        commanded = f->e.prev_duty;
    } else {
        /* no duty known: the torquer field is taken as constant */
    }
    const magcal_real_t *k = (settled && model == (int)MAGCAL_MODEL_18) ? &f->e.x[MAGCAL_IDX_K] : NULL;
    const int reading = magcal_adapt_reading(&f->ad, &f->cfg, b, commanded, k, dt, noise_var, f->k.p0[MAGCAL_IDX_B],
                                             s->t_us, &open_var);
    if (reading == MAGCAL_READING_SPIKE) {
        return MAGCAL_REJ_SPIKE;
    }
    if (reading == MAGCAL_READING_STEP_TENTATIVE) {
        /* Two readings moved alike: the bias moves by the step they show
         * now, so the next reading is already calibrated with it; that
         * reading confirms the move or undoes it. */
        f->ad.step_moved = (uint32_t)shift_bias(f, MAGCAL_R(1.0));
        r->flags |= (f->ad.step_moved != 0u) ? MAGCAL_FLAG_BIAS_MOVED : 0u;
        open_bias(f, open_var, f->ad.step_open);
        return MAGCAL_REJ_SPIKE;
    }
    if (reading == MAGCAL_READING_STEP_UNDONE) {
        /* the update sees the estimate before the tentative step */
        r->flags |= (undo_step(f) != 0) ? MAGCAL_FLAG_BIAS_MOVED : 0u;
        field_at(f, f->e.x, MAGCAL_R(1.0), b, u, tin, y0);
    }
    if (reading == MAGCAL_READING_STEP) {
        memset(f->ad.step_open, 0, sizeof(f->ad.step_open));
        f->ad.step_moved = 0u;
        f->ad.last_jump_t_us = s->t_us;
        r->flags |= MAGCAL_FLAG_BIAS_JUMP;
    }
    magcal_adapt_in_t ai;
    memset(&ai, 0, sizeof(ai));
    /* with an attitude the vector update (src/magcal_vector.c) */
    const magcal_status_t st = (vec != NULL)
                                   ? vec->update(f, s, att, b, u, tin, y0, other_duty(f, lag, s), &ai, r, p_block)
                                   : update(f, s, b, u, tin, y0, other_duty(f, lag, s), mirrored, &ai, r, p_block);
    *p_fresh = st == MAGCAL_OK;
    if ((st == MAGCAL_OK || st == MAGCAL_REJ_OUTLIER) && ai.s > MAGCAL_R(0.0)) {
        ai.converged = settled;
        ai.t_us = s->t_us;
        ai.dt = dt;
        ai.bias = &f->e.x[MAGCAL_IDX_B];
        magcal_adapt_act_t act;
        magcal_adapt_innovation(&f->ad, &f->cfg, &ai, &act);
        if (apply_adapt(f, &act, r)) {
            *p_fresh = 0;
        }
    }
    return st;
}

/* Calibrated field of this sample with the current estimate, when the
 * inputs it needs are valid. */
static void report_calibrated(const magcal_filter_t *f, const magcal_sample_t *s, const magcal_real_t u[3],
                              const magcal_term_in_t *tin, magcal_result_t *r)
{
    magcal_real_t y[3];
    const magcal_real_t norm = f->cfg.field_norm_nT;
    const magcal_real_t inv = f->k.inv_norm;
    const magcal_real_t b[3] = {s->b_nT[0] * inv, s->b_nT[1] * inv, s->b_nT[2] * inv};
    field_at(f, f->e.x, MAGCAL_R(1.0), b, u, tin, y);
    for (int i = 0; i < 3; ++i) {
        r->b_cal_nT[i] = y[i] * norm;
    }
    r->residual_nT = magcal_sqrt(y[0] * y[0] + y[1] * y[1] + y[2] * y[2]) * norm - s->href_nT;
    r->flags |= MAGCAL_FLAG_CAL_VALID;
}

/* magcal_step and magcal_step_att: ops is the vector step's table for
 * magcal_step_att, NULL for magcal_step (src/magcal_vector.h). */
static magcal_status_t filter_step(magcal_filter_t *filt, const magcal_sample_t *sample,
                                   const magcal_attitude_t *att_in, const magcal_vector_ops_t *ops,
                                   magcal_result_t *result)
{
    magcal_result_t local;
    magcal_result_t *r = result;
    if (r == NULL) {
        /* cleared only when used (it is cleared again below with *r) */
        memset(&local, 0, sizeof(local));
        r = &local;
    }
    if (filt == NULL || sample == NULL) {
        return MAGCAL_ERR_NULL;
    }
    if (!magcal_filter_claim(filt)) {
        return MAGCAL_ERR_NOT_INIT;
    }
    memset(r, 0, sizeof(*r));
    magcal_track_t *t = &filt->track;
    int mirrored = 0;
    if (filt->cfg.integrity_check != 0u) {
        /* The estimate every step; the configuration and the constants
         * derived from it, which never change, every
         * MAGCAL_CONFIG_CHECK_INTERVAL samples (and before every
         * checkpoint and accessor). */
        uint8_t recovered = 0u;
        const int full =
            (t->counters.samples % MAGCAL_CONFIG_CHECK_INTERVAL) == 0u || !magcal_filter_count_intact(filt);
        /* The measurement transform needs P in full: written out while
         * the check reads it. */
        const int mirror = filt->cfg.ukf_transform != MAGCAL_UKF_STATE;
        magcal_status_t chk = full ? MAGCAL_ERR_CORRUPT_STATE : magcal_check_estimate(filt, mirror);
        mirrored = mirror && chk == MAGCAL_OK;
        if (chk == MAGCAL_ERR_CORRUPT_STATE) {
            chk = magcal_check(filt, &recovered);
        }
        if (chk != MAGCAL_OK) {
            r->status = chk;
            return chk;
        }
        if (recovered) {
            r->flags |= MAGCAL_FLAG_SEU_RECOVERED;
        }
    } else if (magcal_filter_prepare(filt) != MAGCAL_OK) {
        /* Checking off still bounds the state count, as every accessor
         * does: every loop and index of the step uses it (finding H5-1). */
        r->status = MAGCAL_ERR_CORRUPT_STATE;
        return MAGCAL_ERR_CORRUPT_STATE;
    } else {
        /* checking off and the state count within its bounds */
    }
    const int model = (int)filt->k.lay.model;
    t->counters.samples++;
    /* the attitude only where it makes a vector update */
    const magcal_vector_ops_t *vec = (ops != NULL && ops->wanted(filt, att_in)) ? ops : NULL;
    const magcal_attitude_t *att = (vec != NULL) ? att_in : NULL;

    const uint8_t lag = magcal_lag_in_use(filt);
    magcal_real_t u[3];
    magcal_acting_duty(model, lag, filt->e.prev_duty, sample, u);
    magcal_term_in_t tin = {MAGCAL_R(0.0), {MAGCAL_R(0.0), MAGCAL_R(0.0)}};

    uint64_t dt_us = 0u;
    const magcal_status_t time_st = magcal_track_check_time(t, sample->t_us, filt->k.max_gap_us, &dt_us);
    magcal_status_t sample_st = time_st;
    magcal_status_t st = time_st;
    /* The checksum of P made by the update, while P is as it left it. */
    uint32_t p_block[2] = {0u, 0u};
    int p_fresh = 0;
    if (time_st == MAGCAL_REJ_TIME_JUMP) {
        predict(filt, filt->cfg.max_gap_s);
    }
    if (time_st == MAGCAL_OK) {
        sample_st = magcal_sample_check(&filt->cfg, model, lag, t->prev_duty_valid, sample);
        if (sample_st == MAGCAL_OK && vec != NULL) {
            sample_st = vec->check(&filt->cfg, att);
        }
        if (sample_st == MAGCAL_OK && magcal_has_terms(&filt->k.lay)) {
            sample_st = magcal_term_inputs(filt, sample, &tin);
        }
        st = sample_st;
        if (sample_st == MAGCAL_OK) {
            const magcal_real_t dt = seconds(dt_us);
            predict(filt, dt);
            st = checked_update(filt, sample, vec, att, u, &tin, lag, dt, mirrored, r, p_block, &p_fresh);
        }
    }
    if (sample_st != MAGCAL_OK) {
        magcal_adapt_restart(&filt->ad);
    }
    magcal_track_clock(t, sample->t_us, time_st, sample_st);
    magcal_push_duty(&t->prev_duty_valid, filt->e.prev_duty, sample);

    if (magcal_track_tally(t, st, filt->cfg.divergence_rejects)) {
        inflate_covariance(filt);
        r->flags |= MAGCAL_FLAG_COV_INFLATED;
        p_fresh = 0;
    }
    if (magcal_track_checkpoint_due(t, st)) {
        magcal_take_checkpoint(filt);
    }
    /* Converged is claimed only while the model fits the data. */
    t->converged = (uint8_t)magcal_estimate_converged(filt);
    filt->ad.mismatch = magcal_adapt_mismatch(&filt->ad, &filt->cfg);
    if (p_fresh) {
        magcal_seal_state_p(filt, p_block);
    } else {
        magcal_seal_state(filt);
    }
    if (filt->ad.mismatch != 0u) {
        r->flags |= MAGCAL_FLAG_MODEL_MISMATCH;
    } else if (t->converged) {
        r->flags |= MAGCAL_FLAG_CONVERGED;
    }
    if (magcal_model_cal_valid(st)) {
        report_calibrated(filt, sample, u, &tin, r);
        if (vec != NULL) {
            vec->report(filt, att, r);
        }
    }
    r->status = st;
    return st;
}

magcal_status_t magcal_step(magcal_filter_t *filt, const magcal_sample_t *sample, magcal_result_t *result)
{
    return filter_step(filt, sample, NULL, NULL, result);
}

magcal_status_t magcal_step_att(magcal_filter_t *filt, const magcal_sample_t *sample, const magcal_attitude_t *att,
                                magcal_result_t *result)
{
    return filter_step(filt, sample, att, &magcal_vector_ops, result);
}
