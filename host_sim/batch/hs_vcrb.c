/* SPDX-License-Identifier: Apache-2.0 */
/* hs_vcrb: Fisher information of the attitude-aided (vector) model; the
 * equations are in hs_vcrb.h. */
#include "hs_vcrb.h"

#include <math.h>
#include <string.h>

/* A quaternion is a rotation when its norm is within this of 1 (the
 * tolerance of magcal_vbatch_add). */
#define HS_VCRB_QNORM_TOL 1e-3

int hs_vcrb_states(const hs_vcrb_model_t *m)
{
    const int n = hs_crb_states(&m->mag);
    if (n < 0) {
        return -1;
    }
    const int total = n + (m->misalign ? HS_VCRB_MISALIGN_STATES : 0);
    return total <= HS_CRB_MAX_N ? total : -1;
}

int hs_vcrb_has_attitude(const hs_vcrb_sample_t *s)
{
    double qq = 0.0;
    for (int i = 0; i < 4; ++i) {
        if (!isfinite(s->q[i])) {
            return 0;
        }
        qq += s->q[i] * s->q[i];
    }
    for (int i = 0; i < 3; ++i) {
        if (!isfinite(s->att_sigma_rad[i]) || s->att_sigma_rad[i] < 0.0 || !isfinite(s->h_ref_nT[i])) {
            return 0;
        }
    }
    return fabs(sqrt(qq) - 1.0) <= HS_VCRB_QNORM_TOL;
}

static void mat_mul(const double a[3][3], const double b[3][3], double out[3][3])
{
    double t[3][3];
    for (int i = 0; i < 3; ++i) {
        for (int j = 0; j < 3; ++j) {
            t[i][j] = a[i][0] * b[0][j] + a[i][1] * b[1][j] + a[i][2] * b[2][j];
        }
    }
    memcpy(out, t, sizeof t);
}

static void mat_vec(const double a[3][3], const double v[3], double out[3])
{
    double t[3];
    for (int i = 0; i < 3; ++i) {
        t[i] = a[i][0] * v[0] + a[i][1] * v[1] + a[i][2] * v[2];
    }
    memcpy(out, t, sizeof t);
}

/* Active rotations about the axes and their derivatives in the angle. */
static void rot_axis(int axis, double ang, double r[3][3], double dr[3][3])
{
    const double c = cos(ang), s = sin(ang);
    const int p = (axis + 1) % 3, q = (axis + 2) % 3;
    memset(r, 0, 9 * sizeof(double));
    memset(dr, 0, 9 * sizeof(double));
    r[axis][axis] = 1.0;
    r[p][p] = c;
    r[q][q] = c;
    r[p][q] = -s;
    r[q][p] = s;
    dr[p][p] = -s;
    dr[q][q] = -s;
    dr[p][q] = -c;
    dr[q][p] = c;
}

/* M = Rz Ry Rx and, if dm is not NULL, dM/dx, dM/dy, dM/dz. */
static void misalignment(const double ang[3], double m[3][3], double dm[3][3][3])
{
    double r[3][3][3], d[3][3][3];
    for (int a = 0; a < 3; ++a) {
        rot_axis(a, ang[a], r[a], d[a]);
    }
    double t[3][3];
    mat_mul(r[1], r[0], t);
    mat_mul(r[2], t, m);
    if (dm == NULL) {
        return;
    }
    mat_mul(r[1], d[0], t);
    mat_mul(r[2], t, dm[0]);
    mat_mul(d[1], r[0], t);
    mat_mul(r[2], t, dm[1]);
    mat_mul(r[1], r[0], t);
    mat_mul(d[2], t, dm[2]);
}

void hs_vcrb_misalignment(const double ang[3], double m_out[3][3])
{
    misalignment(ang, m_out, NULL);
}

/* R(q) = (w^2 - |v|^2) I + 2 v v^T + 2 w [v x] of the normalised q. */
static void quat_mat(const double q_in[4], double r[3][3])
{
    const double nq = sqrt(q_in[0] * q_in[0] + q_in[1] * q_in[1] + q_in[2] * q_in[2] + q_in[3] * q_in[3]);
    const double w = q_in[0] / nq, v[3] = {q_in[1] / nq, q_in[2] / nq, q_in[3] / nq};
    const double s = w * w - (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
    for (int i = 0; i < 3; ++i) {
        for (int j = 0; j < 3; ++j) {
            r[i][j] = (i == j ? s : 0.0) + 2.0 * v[i] * v[j];
        }
    }
    r[0][1] -= 2.0 * w * v[2];
    r[0][2] += 2.0 * w * v[1];
    r[1][0] += 2.0 * w * v[2];
    r[1][2] -= 2.0 * w * v[0];
    r[2][0] -= 2.0 * w * v[1];
    r[2][1] += 2.0 * w * v[0];
}

int hs_vcrb_rows(const hs_vcrb_model_t *m, const double *x, const hs_vcrb_sample_t *s, double r[3], double *jac,
                 double r_cov[9])
{
    const int n0 = hs_crb_states(&m->mag);
    const int n = hs_vcrb_states(m);
    if (n < 0 || !hs_vcrb_has_attitude(s)) {
        return -1;
    }
    double y[3];
    if (hs_crb_corrected(&m->mag, x, &s->mag, y, jac, n) != 0) {
        return -1;
    }
    /* v = A H (body); M v (sensor) */
    double a[3][3], v[3], mm[3][3], dm[3][3][3], mv[3];
    const double zero[3] = {0.0, 0.0, 0.0};
    quat_mat(s->q, a);
    mat_vec(a, s->h_ref_nT, v);
    misalignment(m->misalign ? &x[n0] : zero, mm, dm);
    mat_vec(mm, v, mv);
    if (r != NULL) {
        for (int i = 0; i < 3; ++i) {
            r[i] = y[i] - mv[i];
        }
    }
    /* dr/dm_a = -(dM/dm_a) v */
    if (jac != NULL && m->misalign) {
        for (int k = 0; k < HS_VCRB_MISALIGN_STATES; ++k) {
            double dv[3];
            mat_vec(dm[k], v, dv);
            for (int i = 0; i < 3; ++i) {
                jac[i * n + n0 + k] = -dv[i];
            }
        }
    }
    if (r_cov != NULL) {
        /* R = diag(s^2) + W diag(sigma^2) W^T + s_vref^2 I, W = M [v x] */
        const double vx[3][3] = {{0.0, -v[2], v[1]}, {v[2], 0.0, -v[0]}, {-v[1], v[0], 0.0}};
        double w[3][3];
        mat_mul(mm, vx, w);
        const double sref = s->mag.href_sigma_nT > 0.0 ? s->mag.href_sigma_nT : m->mag.ref_sigma_nT;
        const double srel = m->mag.ref_sigma_rel * s->mag.href_nT;
        const double sv2 = m->vec_ref ? sref * sref + srel * srel : 0.0;
        for (int i = 0; i < 3; ++i) {
            for (int j = 0; j < 3; ++j) {
                double c = (i == j) ? m->mag.noise_nT[i] * m->mag.noise_nT[i] + sv2 : 0.0;
                for (int k = 0; k < 3; ++k) {
                    c += w[i][k] * w[j][k] * s->att_sigma_rad[k] * s->att_sigma_rad[k];
                }
                r_cov[i * 3 + j] = c;
            }
        }
    }
    return 0;
}

/* Inverse of a symmetric positive definite 3x3 matrix by its cofactors;
 * -1 if not positive definite. */
static int spd3_inv(const double a[9], double out[9])
{
    const double c00 = a[4] * a[8] - a[5] * a[7], c01 = a[5] * a[6] - a[3] * a[8], c02 = a[3] * a[7] - a[4] * a[6];
    const double det = a[0] * c00 + a[1] * c01 + a[2] * c02;
    const double m2 = a[0] * a[4] - a[1] * a[3];
    if (!(a[0] > 0.0) || !(m2 > 0.0) || !(det > 0.0) || !isfinite(det)) {
        return -1;
    }
    out[0] = c00 / det;
    out[1] = (a[2] * a[7] - a[1] * a[8]) / det;
    out[2] = (a[1] * a[5] - a[2] * a[4]) / det;
    out[3] = c01 / det;
    out[4] = (a[0] * a[8] - a[2] * a[6]) / det;
    out[5] = (a[2] * a[3] - a[0] * a[5]) / det;
    out[6] = c02 / det;
    out[7] = (a[1] * a[6] - a[0] * a[7]) / det;
    out[8] = m2 / det;
    return 0;
}

int hs_vcrb_fisher_add(const hs_vcrb_model_t *m, const double *x, const hs_vcrb_sample_t *s, double *j)
{
    const int n = hs_vcrb_states(m);
    if (n < 0 || !hs_crb_sample_finite(&m->mag, &s->mag)) {
        return 0;
    }
    if (!hs_vcrb_has_attitude(s)) {
        /* magnitude information; the angle columns stay zero */
        double g[HS_CRB_MAX_N], rv;
        const int n0 = hs_crb_states(&m->mag);
        if (hs_crb_row(&m->mag, x, &s->mag, g, &rv) != 0) {
            return 0;
        }
        for (int a = 0; a < n0; ++a) {
            const double ga = g[a] / rv;
            for (int b = 0; b < n0; ++b) {
                j[a * n + b] += ga * g[b];
            }
        }
        return 1;
    }
    /* J += H^T R^-1 H, H = dr/dx (3 x n) */
    double h[3 * HS_CRB_MAX_N], rc[9], ri[9];
    if (hs_vcrb_rows(m, x, s, NULL, h, rc) != 0 || spd3_inv(rc, ri) != 0) {
        return 0;
    }
    double wh[3 * HS_CRB_MAX_N]; /* R^-1 H */
    for (int i = 0; i < 3; ++i) {
        for (int c = 0; c < n; ++c) {
            wh[i * n + c] = ri[i * 3 + 0] * h[c] + ri[i * 3 + 1] * h[n + c] + ri[i * 3 + 2] * h[2 * n + c];
        }
    }
    for (int a = 0; a < n; ++a) {
        for (int b = 0; b < n; ++b) {
            j[a * n + b] += h[a] * wh[b] + h[n + a] * wh[n + b] + h[2 * n + a] * wh[2 * n + b];
        }
    }
    return 2;
}
