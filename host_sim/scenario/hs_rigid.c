/* SPDX-License-Identifier: Apache-2.0 */
#include "hs_rigid.h"

#include <math.h>
#include <string.h>

#include "hs_vec.h"

void hs_mat3_mul(const double a[3][3], const double b[3][3], double out[3][3])
{
    double t[3][3];
    for (int i = 0; i < 3; ++i) {
        for (int j = 0; j < 3; ++j) {
            t[i][j] = a[i][0] * b[0][j] + a[i][1] * b[1][j] + a[i][2] * b[2][j];
        }
    }
    memcpy(out, t, sizeof t);
}

int hs_mat3_inv(const double m[3][3], double out[3][3])
{
    /* inverse = adjugate / determinant */
    const double c00 = m[1][1] * m[2][2] - m[1][2] * m[2][1];
    const double c01 = m[1][2] * m[2][0] - m[1][0] * m[2][2];
    const double c02 = m[1][0] * m[2][1] - m[1][1] * m[2][0];
    const double det = m[0][0] * c00 + m[0][1] * c01 + m[0][2] * c02;
    if (!(fabs(det) > 0.0) || !isfinite(det)) {
        return -1;
    }
    double t[3][3];
    t[0][0] = c00 / det;
    t[1][0] = c01 / det;
    t[2][0] = c02 / det;
    t[0][1] = (m[0][2] * m[2][1] - m[0][1] * m[2][2]) / det;
    t[1][1] = (m[0][0] * m[2][2] - m[0][2] * m[2][0]) / det;
    t[2][1] = (m[0][1] * m[2][0] - m[0][0] * m[2][1]) / det;
    t[0][2] = (m[0][1] * m[1][2] - m[0][2] * m[1][1]) / det;
    t[1][2] = (m[0][2] * m[1][0] - m[0][0] * m[1][2]) / det;
    t[2][2] = (m[0][0] * m[1][1] - m[0][1] * m[1][0]) / det;
    memcpy(out, t, sizeof t);
    return 0;
}

void hs_sym3_from6(const double s[6], double out[3][3])
{
    out[0][0] = s[0];
    out[1][1] = s[1];
    out[2][2] = s[2];
    out[0][1] = out[1][0] = s[3];
    out[0][2] = out[2][0] = s[4];
    out[1][2] = out[2][1] = s[5];
}

void hs_quat_to_mat(const double q[4], double r[3][3])
{
    const double w = q[0], x = q[1], y = q[2], z = q[3];
    r[0][0] = 1.0 - 2.0 * (y * y + z * z);
    r[0][1] = 2.0 * (x * y - w * z);
    r[0][2] = 2.0 * (x * z + w * y);
    r[1][0] = 2.0 * (x * y + w * z);
    r[1][1] = 1.0 - 2.0 * (x * x + z * z);
    r[1][2] = 2.0 * (y * z - w * x);
    r[2][0] = 2.0 * (x * z - w * y);
    r[2][1] = 2.0 * (y * z + w * x);
    r[2][2] = 1.0 - 2.0 * (x * x + y * y);
}

void hs_quat_mul(const double a[4], const double b[4], double out[4])
{
    const double w = a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3];
    const double x = a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2];
    const double y = a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1];
    const double z = a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0];
    out[0] = w;
    out[1] = x;
    out[2] = y;
    out[3] = z;
}

void hs_quat_normalize(double q[4])
{
    const double n = sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
    for (int i = 0; i < 4; ++i) {
        q[i] /= n;
    }
}

void hs_mat_to_quat(const double r[3][3], double q[4])
{
    /* Shepperd: take the largest of 4w^2, 4x^2, 4y^2, 4z^2 (from the trace
     * and the diagonal) as the pivot, for accuracy. */
    const double tr = r[0][0] + r[1][1] + r[2][2];
    if (tr >= r[0][0] && tr >= r[1][1] && tr >= r[2][2]) {
        const double s = 2.0 * sqrt(1.0 + tr);
        q[0] = 0.25 * s;
        q[1] = (r[2][1] - r[1][2]) / s;
        q[2] = (r[0][2] - r[2][0]) / s;
        q[3] = (r[1][0] - r[0][1]) / s;
    } else if (r[0][0] >= r[1][1] && r[0][0] >= r[2][2]) {
        const double s = 2.0 * sqrt(1.0 + r[0][0] - r[1][1] - r[2][2]);
        q[0] = (r[2][1] - r[1][2]) / s;
        q[1] = 0.25 * s;
        q[2] = (r[0][1] + r[1][0]) / s;
        q[3] = (r[0][2] + r[2][0]) / s;
    } else if (r[1][1] >= r[2][2]) {
        const double s = 2.0 * sqrt(1.0 + r[1][1] - r[0][0] - r[2][2]);
        q[0] = (r[0][2] - r[2][0]) / s;
        q[1] = (r[0][1] + r[1][0]) / s;
        q[2] = 0.25 * s;
        q[3] = (r[1][2] + r[2][1]) / s;
    } else {
        const double s = 2.0 * sqrt(1.0 + r[2][2] - r[0][0] - r[1][1]);
        q[0] = (r[1][0] - r[0][1]) / s;
        q[1] = (r[0][2] + r[2][0]) / s;
        q[2] = (r[1][2] + r[2][1]) / s;
        q[3] = 0.25 * s;
    }
    if (q[0] < 0.0) {
        for (int i = 0; i < 4; ++i) {
            q[i] = -q[i];
        }
    }
    hs_quat_normalize(q);
}

int hs_rigid_init(hs_rigid_t *rb, const double inertia6[6], const double q0[4], const double w0[3])
{
    const double *s = inertia6;
    /* Sylvester's criterion: positive leading minors */
    const double m1 = s[0];
    const double m2 = s[0] * s[1] - s[3] * s[3];
    hs_sym3_from6(inertia6, rb->J);
    if (!(m1 > 0.0) || !(m2 > 0.0) || hs_mat3_inv(rb->J, rb->Jinv) != 0) {
        return -1;
    }
    const double m3 = rb->J[0][0] * (rb->J[1][1] * rb->J[2][2] - rb->J[1][2] * rb->J[2][1])
                      - rb->J[0][1] * (rb->J[1][0] * rb->J[2][2] - rb->J[1][2] * rb->J[2][0])
                      + rb->J[0][2] * (rb->J[1][0] * rb->J[2][1] - rb->J[1][1] * rb->J[2][0]);
    const double qn = q0[0] * q0[0] + q0[1] * q0[1] + q0[2] * q0[2] + q0[3] * q0[3];
    if (!(m3 > 0.0) || !(qn > 0.0)) {
        return -1;
    }
    memcpy(rb->q, q0, sizeof rb->q);
    hs_quat_normalize(rb->q);
    memcpy(rb->w, w0, sizeof rb->w);
    return 0;
}

/* Time derivative of (q, w) with field h_T (inertial). */
static void deriv(const hs_rigid_t *rb, const double q[4], const double w[3], const double m[3],
                  const double h_T[3], double dq[4], double dw[3])
{
    const double wq[4] = {0.0, w[0], w[1], w[2]};
    hs_quat_mul(q, wq, dq);
    for (int i = 0; i < 4; ++i) {
        dq[i] *= 0.5;
    }
    double r[3][3], b_body[3], tau[3], jw[3], wxjw[3];
    hs_quat_to_mat(q, r);
    hs_mat3_tmul_vec(r, h_T, b_body);
    hs_cross3(m, b_body, tau);
    hs_mat3_mul_vec(rb->J, w, jw);
    hs_cross3(w, jw, wxjw);
    for (int i = 0; i < 3; ++i) {
        tau[i] -= wxjw[i];
    }
    hs_mat3_mul_vec(rb->Jinv, tau, dw);
}

void hs_rigid_step(hs_rigid_t *rb, double dt, const double m_body_Am2[3], const double h0_T[3],
                   const double h1_T[3])
{
    /* Classical RK4: k1 at t, k2 and k3 at t + dt/2, k4 at t + dt;
     * x += dt/6 (k1 + 2 k2 + 2 k3 + k4). */
    double hm[3], q2[4], w2[3];
    double kq[4][4], kw[4][3];
    for (int i = 0; i < 3; ++i) {
        hm[i] = 0.5 * (h0_T[i] + h1_T[i]);
    }
    deriv(rb, rb->q, rb->w, m_body_Am2, h0_T, kq[0], kw[0]);
    for (int stage = 1; stage < 4; ++stage) {
        const double f = (stage == 3) ? dt : 0.5 * dt;
        for (int i = 0; i < 4; ++i) {
            q2[i] = rb->q[i] + f * kq[stage - 1][i];
        }
        for (int i = 0; i < 3; ++i) {
            w2[i] = rb->w[i] + f * kw[stage - 1][i];
        }
        deriv(rb, q2, w2, m_body_Am2, (stage == 3) ? h1_T : hm, kq[stage], kw[stage]);
    }
    for (int i = 0; i < 4; ++i) {
        rb->q[i] += dt / 6.0 * (kq[0][i] + 2.0 * kq[1][i] + 2.0 * kq[2][i] + kq[3][i]);
    }
    for (int i = 0; i < 3; ++i) {
        rb->w[i] += dt / 6.0 * (kw[0][i] + 2.0 * kw[1][i] + 2.0 * kw[2][i] + kw[3][i]);
    }
    hs_quat_normalize(rb->q);
}

void hs_rigid_momentum_inertial(const hs_rigid_t *rb, double l_out[3])
{
    double r[3][3], jw[3];
    hs_mat3_mul_vec(rb->J, rb->w, jw);
    hs_quat_to_mat(rb->q, r);
    hs_mat3_mul_vec(r, jw, l_out);
}

double hs_rigid_energy(const hs_rigid_t *rb)
{
    double jw[3];
    hs_mat3_mul_vec(rb->J, rb->w, jw);
    return 0.5 * hs_dot3(rb->w, jw);
}

void hs_rigid_attitude(const hs_rigid_t *rb, double a_out[3][3])
{
    double r[3][3];
    hs_quat_to_mat(rb->q, r);
    for (int i = 0; i < 3; ++i) {
        for (int j = 0; j < 3; ++j) {
            a_out[i][j] = r[j][i];
        }
    }
}
