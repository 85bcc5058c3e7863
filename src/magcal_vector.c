/* SPDX-License-Identifier: Apache-2.0 */
/* The vector measurement update of the float filter (issue 15;
 * docs/attitude.md). With an attitude A (body from the reference frame)
 * and the reference field H in that frame, the model of magcal.h with the
 * misalignment M = Rz(m_z) Ry(m_y) Rx(m_x) (body -> sensor) is
 *
 *     y(x) = (I + D(T)) B - b(T) - K u - G a = M A H + eps,
 *
 * three measurements instead of one magnitude. Why a linear (extended)
 * Kalman update and not the unscented one of the magnitude: y(x) is affine
 * in every state but m, and M A H is a rotation by angles bounded by
 * max_misalign_rad whose curvature |H| |dm|^2 / 2 is below the noise once
 * the first vector updates have shrunk the prior (0.05 rad: 60 nT at
 * 50,000 nT, and after a few samples far less); the Jacobian is exact at
 * the estimate, the prediction M(m) A H is exact (not the small-angle
 * I + [m x]), so the fixed point is the true one. It costs one pass over P
 * (P J^T), no factorisation of P and no sigma points. */
#include <stddef.h>
#include <string.h>

#include "magcal_vector.h"

/* Attitude input limits (MAGCAL_REJ_ATTITUDE). */
#define MAGCAL_VEC_Q_NORM_TOL MAGCAL_R(1e-3)
#define MAGCAL_VEC_MAX_ATT_SIGMA_RAD MAGCAL_R(0.1)
/* The update is shortened by halving at most this many times to stay
 * inside the plausibility bounds (as the magnitude update). */
#define MAX_STEP_HALVINGS 4
/* The across-field misfit statistic: each innovation's NIS per dof is
 * clipped here (an outlier must not decide it alone). */
#define ATT_FIT_CLIP MAGCAL_R(10.0)
/* The attitude variance test's weights: var y = 2 var x, so the along-field
 * stream counts half (the normal equations of track_attitude_var, scaled). */
#define ATT_VAR_W_X MAGCAL_R(1.5)
#define ATT_VAR_W_Y MAGCAL_R(0.5)
/* Components of a vector, and of the lower triangle of a symmetric 3x3. */
#define V3 3
#define SYM3 6
/* A 3x3 matrix row by row; the scratch vectors of the update's helpers. */
#define MAT3 9
#define SCRATCH 12

int magcal_vector_wanted(const magcal_filter_t *f, const magcal_attitude_t *att)
{
    return att != NULL && magcal_has_terms(&f->k.lay) && (f->k.lay.terms & MAGCAL_TERM_MISALIGN) != 0u;
}

magcal_status_t magcal_vector_check(const magcal_config_t *c, const magcal_attitude_t *att)
{
    magcal_real_t qq = MAGCAL_R(0.0), hh = MAGCAL_R(0.0);
    for (int i = 0; i < 4; ++i) {
        if (!magcal_finite(att->q[i])) {
            return MAGCAL_REJ_ATTITUDE;
        }
        qq += att->q[i] * att->q[i];
    }
    for (int i = 0; i < V3; ++i) {
        if (!magcal_in_range(att->att_sigma_rad[i], MAGCAL_R(0.0), MAGCAL_VEC_MAX_ATT_SIGMA_RAD) ||
            !magcal_in_range(att->href_vec_nT[i], -c->href_max_nT, c->href_max_nT)) {
            return MAGCAL_REJ_ATTITUDE;
        }
        hh += att->href_vec_nT[i] * att->href_vec_nT[i];
    }
    /* |q|^2 within (1 -/+ tol)^2; |H|^2 within the magnitude range squared */
    const magcal_real_t lo = MAGCAL_R(1.0) - MAGCAL_VEC_Q_NORM_TOL, hi = MAGCAL_R(1.0) + MAGCAL_VEC_Q_NORM_TOL;
    if (!(qq >= lo * lo && qq <= hi * hi) || !(hh >= c->href_min_nT * c->href_min_nT) ||
        !(hh <= c->href_max_nT * c->href_max_nT)) {
        return MAGCAL_REJ_ATTITUDE;
    }
    return MAGCAL_OK;
}

/* sin and cos of |a| <= LIM_MISALIGN_RAD (0.5) by their Taylor series to
 * the a^10 term: truncation below 3e-11 (float64) and below float32
 * rounding, with no libm and no double promotion. */
static void sin_cos(magcal_real_t a, magcal_real_t *s, magcal_real_t *c)
{
    const magcal_real_t a2 = a * a;
    /* sin a = a (1 - a^2/6 (1 - a^2/20 (1 - a^2/42 (1 - a^2/72)))) */
    *s = a * (MAGCAL_R(1.0) -
              a2 / MAGCAL_R(6.0) *
                  (MAGCAL_R(1.0) - a2 / MAGCAL_R(20.0) *
                                       (MAGCAL_R(1.0) - a2 / MAGCAL_R(42.0) * (MAGCAL_R(1.0) - a2 / MAGCAL_R(72.0)))));
    /* cos a = 1 - a^2/2 (1 - a^2/12 (1 - a^2/30 (1 - a^2/56 (1 - a^2/90)))) */
    *c = MAGCAL_R(1.0) -
         a2 / MAGCAL_R(2.0) *
             (MAGCAL_R(1.0) -
              a2 / MAGCAL_R(12.0) *
                  (MAGCAL_R(1.0) - a2 / MAGCAL_R(30.0) *
                                       (MAGCAL_R(1.0) - a2 / MAGCAL_R(56.0) * (MAGCAL_R(1.0) - a2 / MAGCAL_R(90.0)))));
}

/* The misalignment rotations: Rx, Ry, Rz (active, by the angle), as
 * host_sim generate and magcal_vbatch; r holds the sines of the three
 * angles, then their cosines (ROT3 values). */
#define ROT3 6

static void rot_of(const magcal_real_t m[3], magcal_real_t r[ROT3])
{
    for (int i = 0; i < V3; ++i) {
        sin_cos(m[i], &r[i], &r[V3 + i]);
    }
}

static void rot_x(const magcal_real_t r[ROT3], const magcal_real_t v[3], magcal_real_t o[3])
{
    const magcal_real_t a = v[1], b = v[2];
    o[0] = v[0];
    o[1] = r[V3 + 0] * a - r[0] * b;
    o[2] = r[0] * a + r[V3 + 0] * b;
}

static void rot_y(const magcal_real_t r[ROT3], const magcal_real_t v[3], magcal_real_t o[3])
{
    const magcal_real_t a = v[0], b = v[2];
    o[0] = r[V3 + 1] * a + r[1] * b;
    o[1] = v[1];
    o[2] = -r[1] * a + r[V3 + 1] * b;
}

static void rot_z(const magcal_real_t r[ROT3], const magcal_real_t v[3], magcal_real_t o[3])
{
    const magcal_real_t a = v[0], b = v[1];
    o[0] = r[V3 + 2] * a - r[2] * b;
    o[1] = r[2] * a + r[V3 + 2] * b;
    o[2] = v[2];
}

/* M v = Rz Ry Rx v. */
static void rot_m(const magcal_real_t r[ROT3], const magcal_real_t v[3], magcal_real_t o[3])
{
    magcal_real_t t1[3], t2[3];
    rot_x(r, v, t1);
    rot_y(r, t1, t2);
    rot_z(r, t2, o);
}

/* The body-frame reference field h = R(q) H / |q|^2, normalised (N the
 * field normalisation): R(q) = (w^2 - |v|^2) I + 2 v v^T + 2 w [v x], so
 * R(q) H = (w^2 - |v|^2) H + 2 (v.H) v + 2 w v x H. */
static void body_field(const magcal_attitude_t *att, magcal_real_t inv_norm, magcal_real_t h[3])
{
    const magcal_real_t *q = att->q;
    const magcal_real_t *hr = att->href_vec_nT;
    const magcal_real_t qq = q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3];
    const magcal_real_t vv = q[1] * q[1] + q[2] * q[2] + q[3] * q[3];
    const magcal_real_t vh = q[1] * hr[0] + q[2] * hr[1] + q[3] * hr[2];
    const magcal_real_t cx[3] = {q[2] * hr[2] - q[3] * hr[1], q[3] * hr[0] - q[1] * hr[2], q[1] * hr[1] - q[2] * hr[0]};
    const magcal_real_t k = inv_norm / qq;
    for (int i = 0; i < V3; ++i) {
        h[i] = ((q[0] * q[0] - vv) * hr[i] + MAGCAL_R(2.0) * vh * q[1 + i] + MAGCAL_R(2.0) * q[0] * cx[i]) * k;
    }
}

/* The prediction w = M(m) h and its derivatives dw/dm_k (columns):
 *   p1 = Rx h, p2 = Ry p1, w = Rz p2, and since dRx/dx = [e1 x] Rx (and so
 *   on), dw/dm_x = Rz Ry (e1 x p1), dw/dm_y = Rz (e2 x p2), dw/dm_z = e3 x w
 *   (row k of dw); tmp is scratch. */
static void predict_vector(const magcal_real_t r[ROT3], const magcal_real_t h[3], magcal_real_t w[3],
                           magcal_real_t dw[MAT3], magcal_real_t tmp[SCRATCH])
{
    magcal_real_t *p1 = &tmp[0], *p2 = &tmp[3], *t = &tmp[6], *e = &tmp[9];
    rot_x(r, h, p1);
    rot_y(r, p1, p2);
    rot_z(r, p2, w);
    e[0] = MAGCAL_R(0.0);
    e[1] = -p1[2];
    e[2] = p1[1];
    rot_y(r, e, t);
    rot_z(r, t, &dw[0]);
    e[0] = p2[2];
    e[1] = MAGCAL_R(0.0);
    e[2] = -p2[0];
    rot_z(r, e, &dw[V3]);
    dw[2 * V3 + 0] = -w[1];
    dw[2 * V3 + 1] = w[0];
    dw[2 * V3 + 2] = MAGCAL_R(0.0);
}

/* The measurement noise (normalised, lower triangle 00 11 22 10 20 21):
 *   R = f^2 (Sigma + s_ref^2 I) + R_att,  R_att = M C C^T M^T,
 *   C = [h x] diag(sigma_att): column k is sigma_k (h x e_k).
 * Sigma is the sensor noise in the corrected frame (magcal.h: eps is added
 * to M A H + b + K u, as in the magnitude update's R and the generator);
 * the reference error is isotropic, so no frame matters for it; the
 * attitude error theta (R(q) = R(theta) R(q_true), body axes) moves the
 * predicted body field by h x theta, across the field. f is the learnt
 * noise scale: the self-checks learn it along the field, where the
 * attitude error does not reach, so it does not absorb an understated
 * attitude sigma (that shows across the field: MAGCAL_MISFIT_ATTITUDE). */
static void noise_of(const magcal_filter_t *f, const magcal_sample_t *s, const magcal_attitude_t *att,
                     const magcal_real_t r[ROT3], const magcal_real_t h[3], magcal_real_t rm[SYM3],
                     magcal_real_t tmp[SCRATCH])
{
    const magcal_real_t inv = f->k.inv_norm;
    const magcal_real_t sref = (s->href_sigma_nT > MAGCAL_R(0.0) ? s->href_sigma_nT : f->cfg.ref_sigma_nT) * inv;
    const magcal_real_t srel = f->cfg.ref_sigma_rel * s->href_nT * inv;
    const magcal_real_t f2 = f->ad.noise_scale * f->ad.noise_scale;
    const magcal_real_t ref = sref * sref + srel * srel;
    for (int i = 0; i < V3; ++i) {
        rm[i] = f2 * (f->k.noise_var[i] + ref);
    }
    rm[3] = MAGCAL_R(0.0);
    rm[4] = MAGCAL_R(0.0);
    rm[5] = MAGCAL_R(0.0);
    for (int k = 0; k < V3; ++k) {
        /* h x e_k */
        magcal_real_t *c = &tmp[0], *mc = &tmp[V3];
        c[0] = MAGCAL_R(0.0);
        c[1] = MAGCAL_R(0.0);
        c[2] = MAGCAL_R(0.0);
        const int k1 = (k + 1) % V3, k2 = (k + 2) % V3;
        c[k1] = h[k2];
        c[k2] = -h[k1];
        rot_m(r, c, mc);
        const magcal_real_t v = att->att_sigma_rad[k] * att->att_sigma_rad[k];
        rm[0] += v * mc[0] * mc[0];
        rm[1] += v * mc[1] * mc[1];
        rm[2] += v * mc[2] * mc[2];
        rm[3] += v * mc[1] * mc[0];
        rm[4] += v * mc[2] * mc[0];
        rm[5] += v * mc[2] * mc[1];
    }
}

/* Cholesky factor of the symmetric 3x3 S (00 11 22 10 20 21) into the same
 * packing: S = L L^T. 0 if a pivot is not positive (NaN included); an
 * infinite entry leaves a non-finite factor, which the gain check of the
 * update refuses. */
static int chol3(const magcal_real_t sm[SYM3], magcal_real_t l[SYM3])
{
    if (!(sm[0] > MAGCAL_R(0.0))) {
        return 0;
    }
    l[0] = magcal_sqrt(sm[0]);
    l[3] = sm[3] / l[0];
    l[4] = sm[4] / l[0];
    const magcal_real_t d1 = sm[1] - l[3] * l[3];
    if (!(d1 > MAGCAL_R(0.0))) {
        return 0;
    }
    l[1] = magcal_sqrt(d1);
    l[5] = (sm[5] - l[4] * l[3]) / l[1];
    const magcal_real_t d2 = sm[2] - l[4] * l[4] - l[5] * l[5];
    if (!(d2 > MAGCAL_R(0.0))) {
        return 0;
    }
    l[2] = magcal_sqrt(d2);
    return 1;
}

/* z = L^-1 v (forward substitution). */
static void lsolve3(const magcal_real_t l[SYM3], const magcal_real_t v[3], magcal_real_t z[3])
{
    z[0] = v[0] / l[0];
    z[1] = (v[1] - l[3] * z[0]) / l[1];
    z[2] = (v[2] - l[4] * z[0] - l[5] * z[1]) / l[2];
}

/* a^T S b for S packed (00 11 22 10 20 21). */
static magcal_real_t quad3(const magcal_real_t sm[SYM3], const magcal_real_t a[3], const magcal_real_t b[3])
{
    return a[0] * (sm[0] * b[0] + sm[3] * b[1] + sm[4] * b[2]) + a[1] * (sm[3] * b[0] + sm[1] * b[1] + sm[5] * b[2]) +
           a[2] * (sm[4] * b[0] + sm[5] * b[1] + sm[2] * b[2]);
}

/* The across-field misfit statistic: the NIS of the part of the
 * innovation that the along-field one does not explain, nis3 - nu_a^2 /
 * s_a (chi-square, 2 dof, when the model holds), per dof and clipped,
 * averaged over a window that grows to fit_window. Counted only once the
 * state is known better than one measurement tells it (as the other fit
 * statistics). */
static void track_attitude_fit(magcal_adapt_state_t *a, const magcal_config_t *cfg, magcal_real_t perp)
{
    magcal_real_t x = perp * MAGCAL_R(0.5);
    if (x > ATT_FIT_CLIP) {
        x = ATT_FIT_CLIP;
    }
    if (a->att_n < UINT32_MAX) {
        a->att_n++;
    }
    const uint32_t w = (a->att_n < cfg->fit_window) ? a->att_n : cfg->fit_window;
    a->att_fit += (x - a->att_fit) / (magcal_real_t)w;
}

/* The attitude variance test. Per vector update used after convergence,
 * in units of the configured noise (the learnt noise scale f left out:
 * it follows the along-field innovations over noise_window samples, and
 * its swings would correlate the regressor with the statistic), per dof:
 *   x = (|nu|^2 - nu_a^2 - (tr HPH - hph_a)) / 2 / n   across the field,
 *   y = (nu_a^2 - hph_a) / n_a                           along it,
 *   g = tr(R_att) / 2 / n                                the stated attitude,
 * with n, n_a the configured sensor and reference noise across and along.
 * When the sensor noise is rho times the configured variance and the
 * attitude-error variance c times the stated one, E x = rho + c g and
 * E y = rho (var x = rho^2, var y = 2 rho^2): the least-squares fit of
 * (rho, c) over both streams, from running means (Welford) and the
 * co-moment of g and x,
 *   c = (3/2 C_gx + N/2 m_g (m_x - m_y)) / (3/2 M2_g + N/2 m_g^2),
 *   var c = rho^2 (3/2) / (3/2 M2_g + N/2 m_g^2),
 *   rho = (m_x + m_y / 2 - c m_g) / (3/2),
 * and z = (c - 1) / sd(c). A wrong sensor noise moves rho, not c. */
static void track_attitude_var(magcal_adapt_state_t *a, magcal_real_t x, magcal_real_t y, magcal_real_t g)
{
    if (a->att_seq_n == UINT32_MAX) {
        return;
    }
    a->att_seq_n++;
    const magcal_real_t n = (magcal_real_t)a->att_seq_n;
    const magcal_real_t dg = g - a->att_mg;
    a->att_mg += dg / n;
    a->att_mx += (x - a->att_mx) / n;
    a->att_my += (y - a->att_my) / n;
    a->att_cgx += dg * (x - a->att_mx);
    a->att_m2g += dg * (g - a->att_mg);
    const magcal_real_t info = ATT_VAR_W_X * a->att_m2g + ATT_VAR_W_Y * n * a->att_mg * a->att_mg;
    if (!(info > MAGCAL_R(0.0))) {
        return;
    }
    const magcal_real_t c = (ATT_VAR_W_X * a->att_cgx + ATT_VAR_W_Y * n * a->att_mg * (a->att_mx - a->att_my)) / info;
    const magcal_real_t rho = (a->att_mx + ATT_VAR_W_Y * a->att_my - c * a->att_mg) / ATT_VAR_W_X;
    a->att_ratio = c;
    a->att_z = (rho > MAGCAL_R(0.0)) ? (c - MAGCAL_R(1.0)) * magcal_sqrt(info / ATT_VAR_W_X) / rho : MAGCAL_R(0.0);
}

/* The inputs of track_attitude_var from one update (normalised units): nu
 * the innovation, hph = J P J^T (packed), h the body-frame field. */
static void attitude_var_inputs(const magcal_filter_t *f, const magcal_sample_t *s, const magcal_attitude_t *att,
                                const magcal_real_t h[3], const magcal_real_t nu[3], const magcal_real_t hph[SYM3],
                                const magcal_adapt_in_t *ai, magcal_real_t *x, magcal_real_t *y, magcal_real_t *g)
{
    const magcal_real_t inv = f->k.inv_norm;
    const magcal_real_t sref = (s->href_sigma_nT > MAGCAL_R(0.0) ? s->href_sigma_nT : f->cfg.ref_sigma_nT) * inv;
    const magcal_real_t srel = f->cfg.ref_sigma_rel * s->href_nT * inv;
    const magcal_real_t ref = sref * sref + srel * srel;
    const magcal_real_t hh = h[0] * h[0] + h[1] * h[1] + h[2] * h[2];
    magcal_real_t tr_n = MAGCAL_R(0.0), n_a = ref, tr_att = MAGCAL_R(0.0);
    for (int i = 0; i < V3; ++i) {
        tr_n += f->k.noise_var[i] + ref;
        n_a += ai->e[i] * ai->e[i] * f->k.noise_var[i];
        tr_att += att->att_sigma_rad[i] * att->att_sigma_rad[i] * (hh - h[i] * h[i]);
    }
    const magcal_real_t n_p = MAGCAL_R(0.5) * (tr_n - n_a);
    const magcal_real_t nn = nu[0] * nu[0] + nu[1] * nu[1] + nu[2] * nu[2];
    const magcal_real_t hph_p = hph[0] + hph[1] + hph[2] - ai->hph;
    *x = MAGCAL_R(0.5) * (nn - ai->nu * ai->nu - hph_p) / n_p;
    *y = (ai->nu * ai->nu - ai->hph) / n_a;
    *g = MAGCAL_R(0.5) * tr_att / n_p;
}

/* Workspace of one vector update, in f->S (free here: the vector update
 * factors no n x n matrix): J (3 x n, row c = dh_c/dx), then W (n x 3)
 * with W L^T = P J^T (S = J P J^T + R = L L^T). n x n >= 6 n for n >= 9. */
#define WS_J(f, c) (&(f)->S[(size_t)(c) * (size_t)(f)->k.n])
#define WS_W(f) (&(f)->S[(size_t)V3 * (size_t)(f)->k.n])
/* After them the small vectors and 3x3 blocks of the update (kept off the
 * stack, the deepest path of the step): VWS_ROT + ROT3 = 63 values at
 * 6 n, within n x n since n >= 12 with the misalignment (6 n + 63 <= n^2). */
#define WS_V(f) (&(f)->S[(size_t)2 * (size_t)V3 * (size_t)(f)->k.n])
#define VWS_H 0
#define VWS_W 3
#define VWS_DW 6
#define VWS_NU 15
#define VWS_HPH 18
#define VWS_RM 24
#define VWS_SM 30
#define VWS_L 36
#define VWS_Z 42
#define VWS_TMP 45
#define VWS_ROT (VWS_TMP + SCRATCH)

/* J = d(y - M A H)/dx: for the states of y, the change of the corrected
 * field for a unit offset (y is linear); for m, -dw/dm. */
static void jacobian(magcal_filter_t *f, const magcal_real_t b[3], const magcal_real_t u[3],
                     const magcal_term_in_t *tin, const magcal_real_t dw[MAT3], magcal_real_t dy[3])
{
    const int n = (int)f->k.n;
    const int fm = (int)f->k.lay.first[MAGCAL_TERMK_MISALIGN];
    magcal_real_t *unit = f->dz_minus; /* workspace: a unit offset */
    memset(unit, 0, (size_t)n * sizeof(unit[0]));
    for (int j = 0; j < fm; ++j) {
        unit[j] = MAGCAL_R(1.0);
        magcal_corrected_field(&f->k.lay, unit, MAGCAL_R(0.0), b, u, tin, dy);
        unit[j] = MAGCAL_R(0.0);
        for (int c = 0; c < V3; ++c) {
            WS_J(f, c)[j] = dy[c];
        }
    }
    for (int k = 0; k < V3; ++k) {
        for (int c = 0; c < V3; ++c) {
            WS_J(f, c)[fm + k] = -dw[V3 * k + c];
        }
    }
}

/* W = P J^T L^-T row by row, with P J^T from the lower triangle of P:
 * (P J^T)_i = sum_j P_ij J_j (P_ij = P_ji read from row max(i, j)); also
 * J P J^T (hph, packed) = sum_i J_i (P J^T)_i^T. */
static void cross_covariance(magcal_filter_t *f, magcal_real_t hph[SYM3])
{
    const int n = (int)f->k.n;
    const magcal_real_t *j0 = WS_J(f, 0), *j1 = WS_J(f, 1), *j2 = WS_J(f, 2);
    magcal_real_t *w = WS_W(f);
    memset(w, 0, (size_t)V3 * (size_t)n * sizeof(w[0]));
    for (int i = 0; i < n; ++i) {
        const magcal_real_t *row = &f->e.P[(size_t)i * (size_t)n];
        magcal_real_t a0 = MAGCAL_R(0.0), a1 = MAGCAL_R(0.0), a2 = MAGCAL_R(0.0);
        for (int j = 0; j < i; ++j) {
            const magcal_real_t p = row[j];
            a0 += p * j0[j];
            a1 += p * j1[j];
            a2 += p * j2[j];
            /* the upper triangle's P_ji = P_ij adds to row j */
            w[V3 * j + 0] += p * j0[i];
            w[V3 * j + 1] += p * j1[i];
            w[V3 * j + 2] += p * j2[i];
        }
        const magcal_real_t p = row[i];
        w[V3 * i + 0] += a0 + p * j0[i];
        w[V3 * i + 1] += a1 + p * j1[i];
        w[V3 * i + 2] += a2 + p * j2[i];
    }
    memset(hph, 0, SYM3 * sizeof(hph[0]));
    for (int i = 0; i < n; ++i) {
        const magcal_real_t *pj = &w[(size_t)V3 * (size_t)i];
        hph[0] += j0[i] * pj[0];
        hph[1] += j1[i] * pj[1];
        hph[2] += j2[i] * pj[2];
        hph[3] += j1[i] * pj[0];
        hph[4] += j2[i] * pj[0];
        hph[5] += j2[i] * pj[1];
    }
}

/* The innovation seen along the field (the magnitude update's, to first
 * order) for the self-checks: e = y0 / |y0|, nu_a = e^T nu, its variance
 * e^T S e and parts; the other lag's nu_a + e^T (y0 - y_alt). */
static void along_field(magcal_filter_t *f, const magcal_real_t b[3], const magcal_term_in_t *tin,
                        const magcal_real_t y0[3], magcal_real_t z0, const magcal_real_t nu[3],
                        const magcal_real_t hph[SYM3], const magcal_real_t rm[SYM3], const magcal_real_t *u_alt,
                        magcal_adapt_in_t *ai, magcal_real_t ya[3])
{
    for (int i = 0; i < V3; ++i) {
        ai->e[i] = y0[i] / z0;
    }
    ai->nu = ai->e[0] * nu[0] + ai->e[1] * nu[1] + ai->e[2] * nu[2];
    ai->hph = quad3(hph, ai->e, ai->e);
    ai->r = quad3(rm, ai->e, ai->e);
    ai->s = ai->hph + ai->r;
    ai->have_alt = 0;
    if (u_alt != NULL) {
        magcal_corrected_field(&f->k.lay, f->e.x, MAGCAL_R(1.0), b, u_alt, tin, ya);
        ai->nu_alt = ai->nu + ai->e[0] * (y0[0] - ya[0]) + ai->e[1] * (y0[1] - ya[1]) + ai->e[2] * (y0[2] - ya[2]);
        ai->have_alt = magcal_finite(ai->nu_alt);
    }
}

/* One linear Kalman update with the vector measurement (normalised units):
 *   nu = M(m) h - y(x),  J = d(y - M h)/dx,  S = J P J^T + R = L L^T,
 *   W = P J^T L^-T,  x += s W L^-1 nu,  P -= (2 s - s^2) W W^T
 * (the Joseph form for the gain s K, K = P J^T S^-1, since K J P = K S K^T
 * = W W^T; s = 1, 1/2, ... shortens the step into the plausibility
 * bounds). Gate: each component of L^-1 nu (independent N(0, 1) when the
 * model holds) within the gate of the magnitude update, |z_i|^2 <=
 * gate_nis: three times the false-alarm rate of one magnitude update, for
 * three measurements. */
magcal_status_t magcal_vector_update(magcal_filter_t *f, const magcal_sample_t *s, const magcal_attitude_t *att,
                                     const magcal_real_t b[3], const magcal_real_t u[3], const magcal_term_in_t *tin,
                                     const magcal_real_t y0[3], const magcal_real_t *u_alt, magcal_adapt_in_t *ai,
                                     magcal_result_t *r, uint32_t p_block[2])
{
    const int n = (int)f->k.n;
    const magcal_real_t inv = f->k.inv_norm;
    /* |y0| above the magnitude update's MIN_FIELD_NORMALISED and finite:
     * checked_update refused the sample otherwise before calling this */
    const magcal_real_t z0 = magcal_sqrt(y0[0] * y0[0] + y0[1] * y0[1] + y0[2] * y0[2]);
    magcal_real_t *ws = WS_V(f);
    magcal_real_t *h = &ws[VWS_H], *w = &ws[VWS_W], *dw = &ws[VWS_DW], *nu = &ws[VWS_NU];
    magcal_real_t *hph = &ws[VWS_HPH], *rm = &ws[VWS_RM], *sm = &ws[VWS_SM], *l = &ws[VWS_L], *z = &ws[VWS_Z];
    magcal_real_t *rot = &ws[VWS_ROT];
    rot_of(&f->e.x[f->k.lay.first[MAGCAL_TERMK_MISALIGN]], rot);
    body_field(att, inv, h);
    predict_vector(rot, h, w, dw, &ws[VWS_TMP]);
    for (int i = 0; i < V3; ++i) {
        nu[i] = w[i] - y0[i];
    }
    jacobian(f, b, u, tin, dw, &ws[VWS_TMP]);
    cross_covariance(f, hph);
    noise_of(f, s, att, rot, h, rm, &ws[VWS_TMP]);
    for (int i = 0; i < SYM3; ++i) {
        sm[i] = hph[i] + rm[i];
    }
    if (!chol3(sm, l)) {
        return MAGCAL_REJ_NUMERIC;
    }
    lsolve3(l, nu, z);
    const magcal_real_t nis3 = z[0] * z[0] + z[1] * z[1] + z[2] * z[2];
    /* a non-finite nu (or factor) shows in its NIS */
    if (!magcal_finite(nis3)) {
        return MAGCAL_REJ_NUMERIC;
    }
    along_field(f, b, tin, y0, z0, nu, hph, rm, u_alt, ai, &ws[VWS_TMP]);
    r->innovation_nT = ai->nu * f->cfg.field_norm_nT;
    r->nis = nis3 / (magcal_real_t)V3;
    if (f->track.converged != 0u || ai->hph < ai->r) {
        const magcal_real_t perp = nis3 - ai->nu * ai->nu / ai->s;
        track_attitude_fit(&f->ad, &f->cfg, (perp > MAGCAL_R(0.0)) ? perp : MAGCAL_R(0.0));
    }
    for (int i = 0; i < V3; ++i) {
        if (!(z[i] * z[i] <= f->cfg.gate_nis)) {
            return MAGCAL_REJ_OUTLIER;
        }
    }
    if (f->track.converged != 0u) {
        magcal_real_t vx, vy, vg;
        attitude_var_inputs(f, s, att, h, nu, hph, ai, &vx, &vy, &vg);
        track_attitude_var(&f->ad, vx, vy, vg);
    }

    /* W rows: solve L W_i^T = (P J^T)_i^T in place */
    magcal_real_t *wk = WS_W(f);
    for (int i = 0; i < n; ++i) {
        magcal_real_t *t = &ws[VWS_TMP];
        lsolve3(l, &wk[(size_t)V3 * (size_t)i], t);
        memcpy(&wk[(size_t)V3 * (size_t)i], t, (size_t)V3 * sizeof(t[0]));
        /* one test for the three (a sum of finite values overflowing is refused too) */
        if (!magcal_finite(t[0] + t[1] + t[2])) {
            return MAGCAL_REJ_NUMERIC;
        }
    }
    /* Shorten the step x + s W z (s = 1, 1/2, ...) until it is plausible;
     * the candidate in the workspace dz_plus. */
    magcal_real_t step = MAGCAL_R(1.0);
    magcal_real_t *cand = f->dz_plus;
    int ok = 0;
    for (int hv = 0; hv <= MAX_STEP_HALVINGS && !ok; ++hv) {
        for (int i = 0; i < n; ++i) {
            const magcal_real_t *wi = &wk[(size_t)V3 * (size_t)i];
            cand[i] = f->e.x[i] + step * (wi[0] * z[0] + wi[1] * z[1] + wi[2] * z[2]);
        }
        ok = magcal_state_plausible(&f->cfg, &f->k.lay, inv, cand);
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
    memcpy(f->e.x, cand, (size_t)n * sizeof(f->e.x[0]));
    const magcal_real_t pscale = MAGCAL_R(2.0) * step - step * step;
    p_block[0] = 0u;
    p_block[1] = 0u;
    for (int i = 0; i < n; ++i) {
        const magcal_real_t *wi = &wk[(size_t)V3 * (size_t)i];
        const magcal_real_t g0 = wi[0] * pscale, g1 = wi[1] * pscale, g2 = wi[2] * pscale;
        magcal_real_t *row = &f->e.P[(size_t)i * (size_t)n];
        for (int j = 0; j <= i; ++j) {
            const magcal_real_t *wj = &wk[(size_t)V3 * (size_t)j];
            row[j] -= g0 * wj[0] + g1 * wj[1] + g2 * wj[2];
            magcal_sum_value(p_block, row[j]);
        }
    }
    return MAGCAL_OK;
}

void magcal_vector_report(const magcal_filter_t *f, const magcal_attitude_t *att, magcal_result_t *r)
{
    magcal_real_t h[3], w[3];
    magcal_real_t rot[ROT3];
    rot_of(&f->e.x[f->k.lay.first[MAGCAL_TERMK_MISALIGN]], rot);
    body_field(att, MAGCAL_R(1.0), h);
    rot_m(rot, h, w);
    for (int i = 0; i < V3; ++i) {
        r->residual_vec_nT[i] = r->b_cal_nT[i] - w[i];
    }
    r->flags |= MAGCAL_FLAG_VECTOR;
}

const magcal_vector_ops_t magcal_vector_ops = {magcal_vector_wanted, magcal_vector_check, magcal_vector_update,
                                               magcal_vector_report};
