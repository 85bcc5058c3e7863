/* SPDX-License-Identifier: Apache-2.0 */
/* Small 3-vector, 3x3-matrix and quaternion helpers of host_sim (double,
 * row-major matrices, quaternions scalar first). The inline ones serve every
 * command (host_sim/common); the matrix and quaternion functions declared at
 * the end are the scenario generator's (host_sim/scenario/hs_rigid.c). */
#ifndef HS_VEC_H
#define HS_VEC_H

#include <math.h>

#define HS_PI 3.14159265358979323846
#define HS_TWO_PI (2.0 * HS_PI)
#define HS_DEG (HS_PI / 180.0)

static inline double hs_dot3(const double a[3], const double b[3])
{
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
}

/* |v| */
static inline double hs_norm3(const double v[3])
{
    return sqrt(hs_dot3(v, v));
}

static inline void hs_cross3(const double a[3], const double b[3], double out[3])
{
    const double x = a[1] * b[2] - a[2] * b[1];
    const double y = a[2] * b[0] - a[0] * b[2];
    const double z = a[0] * b[1] - a[1] * b[0];
    out[0] = x;
    out[1] = y;
    out[2] = z;
}

/* out = M v (out may alias v) */
static inline void hs_mat3_mul_vec(const double m[3][3], const double v[3], double out[3])
{
    const double x = m[0][0] * v[0] + m[0][1] * v[1] + m[0][2] * v[2];
    const double y = m[1][0] * v[0] + m[1][1] * v[1] + m[1][2] * v[2];
    const double z = m[2][0] * v[0] + m[2][1] * v[1] + m[2][2] * v[2];
    out[0] = x;
    out[1] = y;
    out[2] = z;
}

/* out = M^T v (out may alias v) */
static inline void hs_mat3_tmul_vec(const double m[3][3], const double v[3], double out[3])
{
    const double x = m[0][0] * v[0] + m[1][0] * v[1] + m[2][0] * v[2];
    const double y = m[0][1] * v[0] + m[1][1] * v[1] + m[2][1] * v[2];
    const double z = m[0][2] * v[0] + m[1][2] * v[1] + m[2][2] * v[2];
    out[0] = x;
    out[1] = y;
    out[2] = z;
}

/* 3x3 products and helpers (hs_rigid.c). */
void hs_mat3_mul(const double a[3][3], const double b[3][3], double out[3][3]);
/* Inverse of a 3x3 matrix; returns 0, or -1 if singular. */
int hs_mat3_inv(const double m[3][3], double out[3][3]);
/* Symmetric matrix from the 6 components (11, 22, 33, 12, 13, 23). */
void hs_sym3_from6(const double s[6], double out[3][3]);
/* Rotation matrix R (v_out = R v) of the unit quaternion q = (w, x, y, z). */
void hs_quat_to_mat(const double q[4], double out[3][3]);
/* Hamilton product a * b. */
void hs_quat_mul(const double a[4], const double b[4], double out[4]);
void hs_quat_normalize(double q[4]);
/* Unit quaternion of a rotation matrix (inverse of hs_quat_to_mat, w >= 0). */
void hs_mat_to_quat(const double r[3][3], double q[4]);

#endif
