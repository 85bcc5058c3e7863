/* SPDX-License-Identifier: Apache-2.0 */
/* The float filter itself: magcal_init, magcal_reset and the step (time
 * update, unscented measurement update, covariance repair and inflation).
 * The header magcal.h documents the behaviour; this file documents why. */
#include <stddef.h>
#include <string.h>

#include "magcal_float.h"
#include "magcal_linalg.h"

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
    magcal_track_start(&f->track);
    magcal_seal_state(f);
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

/* P_ii += q_i dt (random walk; the prediction of the mean is the identity). */
static void predict(magcal_filter_t *f, magcal_real_t dt)
{
    const int n = (int)f->k.n;
    for (int i = 0; i < n; ++i) {
        /* A variance grows up to the top of its range and no further (only
         * growth is skipped, so P stays positive definite). */
        magcal_real_t lo, hi;
        magcal_variance_range(f, i, &lo, &hi);
        const magcal_real_t v = f->e.P[i * n + i] + f->k.q[i] * dt;
        if (v <= hi) {
            f->e.P[i * n + i] = v;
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
    magcal_corrected_field(f->e.x, n, MAGCAL_R(1.0), b, u, y0);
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
        magcal_corrected_field(&f->S[(size_t)j * (size_t)n], n, MAGCAL_R(0.0), b, u, dy);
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
    const magcal_real_t rvar =
        (y0[0] * y0[0] * f->k.noise_var[0] + y0[1] * y0[1] * f->k.noise_var[1] + y0[2] * y0[2] * f->k.noise_var[2]) /
            z0sq +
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
        ok = magcal_state_plausible(&f->cfg, inv, cand, n);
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

/* ------------------------------------------------------------------------
 * Step
 * ------------------------------------------------------------------------ */

/* Calibrated field of this sample with the current estimate, when the
 * inputs it needs are valid. */
static void report_calibrated(const magcal_filter_t *f, const magcal_sample_t *s, const magcal_real_t u[3],
                              magcal_result_t *r)
{
    magcal_real_t y[3];
    const magcal_real_t norm = f->cfg.field_norm_nT;
    const magcal_real_t inv = f->k.inv_norm;
    const magcal_real_t b[3] = {s->b_nT[0] * inv, s->b_nT[1] * inv, s->b_nT[2] * inv};
    magcal_corrected_field(f->e.x, (int)f->k.n, MAGCAL_R(1.0), b, u, y);
    for (int i = 0; i < 3; ++i) {
        r->b_cal_nT[i] = y[i] * norm;
    }
    r->residual_nT = magcal_sqrt(y[0] * y[0] + y[1] * y[1] + y[2] * y[2]) * norm - s->href_nT;
    r->flags |= MAGCAL_FLAG_CAL_VALID;
}

magcal_status_t magcal_step(magcal_filter_t *filt, const magcal_sample_t *sample, magcal_result_t *result)
{
    magcal_result_t local = {MAGCAL_OK, 0u, {MAGCAL_R(0.0)}, MAGCAL_R(0.0), MAGCAL_R(0.0), MAGCAL_R(0.0)};
    magcal_result_t *r = (result != NULL) ? result : &local;
    if (filt == NULL || sample == NULL) {
        return MAGCAL_ERR_NULL;
    }
    if (!magcal_filter_claim(filt)) {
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
    magcal_track_t *t = &filt->track;
    const int n = (int)filt->k.n;
    t->counters.samples++;

    magcal_real_t u[3];
    magcal_acting_duty(&filt->cfg, n, filt->e.prev_duty, sample, u);

    uint64_t dt_us = 0u;
    const magcal_status_t time_st = magcal_track_check_time(t, sample->t_us, filt->k.max_gap_us, &dt_us);
    magcal_status_t sample_st = time_st;
    magcal_status_t st = time_st;
    if (time_st == MAGCAL_REJ_TIME_JUMP) {
        predict(filt, filt->cfg.max_gap_s);
    }
    if (time_st == MAGCAL_OK) {
        sample_st = magcal_sample_check(&filt->cfg, n, t->prev_duty_valid, sample);
        st = sample_st;
        if (sample_st == MAGCAL_OK) {
            predict(filt, seconds(dt_us));
            st = update(filt, sample, u, r);
        }
    }
    magcal_track_clock(t, sample->t_us, time_st, sample_st);
    magcal_push_duty(&t->prev_duty_valid, filt->e.prev_duty, sample);

    if (magcal_track_tally(t, st, filt->cfg.divergence_rejects)) {
        inflate_covariance(filt);
        r->flags |= MAGCAL_FLAG_COV_INFLATED;
    }
    if (magcal_track_checkpoint_due(t, st)) {
        magcal_take_checkpoint(filt);
    }
    magcal_seal_state(filt);
    t->converged = (uint8_t)magcal_estimate_converged(filt);
    if (t->converged) {
        r->flags |= MAGCAL_FLAG_CONVERGED;
    }
    if (magcal_model_cal_valid(st)) {
        report_calibrated(filt, sample, u, r);
    }
    r->status = st;
    return st;
}
