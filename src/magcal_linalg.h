/* SPDX-License-Identifier: Apache-2.0 */
/* Small dense linear algebra of the float libraries (filter and batch;
 * internal). Matrices are n x n, row-major, n <= MAGCAL_MAX_STATES. */
#ifndef MAGCAL_LINALG_H
#define MAGCAL_LINALG_H

#include "magcal_real.h"

/** Jacobi sweeps of the 3x3 eigen-decomposition at most (converges in 4-6);
 *  published as MAGCAL_BATCH_JACOBI_SWEEPS (test/unit/test_linalg.c checks they agree). */
#define MAGCAL_LA_JACOBI_SWEEPS 12

/**
 * Cholesky factorisation P = L L^T of a symmetric matrix of which only the
 * lower triangle is read. The factor is written transposed, lt[j*n + i] =
 * L[i][j] for i >= j and 0 for i < j, so that column j of L is the
 * contiguous row j of lt. lt may be p if p holds the full symmetric matrix
 * (the factorisation then runs in place).
 * @return 0 on success, -1 if a pivot is not positive and finite (P not
 *         positive definite, or not finite); lt is then partly written.
 */
int magcal_la_cholesky(const magcal_real_t *p, magcal_real_t *lt, int n);

/**
 * Positive definiteness of the symmetric 3x3 matrix
 * [[m0, m3, m4], [m3, m1, m5], [m4, m5, m2]] by Sylvester's criterion.
 * @return 1 if every leading principal minor is positive, else 0.
 */
int magcal_la_sym3_is_pd(const magcal_real_t m[6]);

/**
 * Solve L L^T x = rhs in place, with the factor of magcal_la_cholesky
 * (lt[j*n + i] = L[i][j]): forward then back substitution.
 */
void magcal_la_chol_solve(const magcal_real_t *lt, int n, magcal_real_t *x);

/**
 * Projection of a Kalman update onto the box bounds it crosses. With
 * x+ = x0 + g nu the full step and P+ = P - g g^T pzz its posterior
 * covariance (the lower triangle of the n x n p is read), the components
 * i < nb with bound[i] > 0 and |x_i| > bound[i] form the active set S,
 * c_i = +/-bound[i] on the side crossed, and
 *   x_c = x+ - P+ A^T (A P+ A^T)^-1 (A x+ - c),  A = the rows e_i^T, i in S:
 * the mean of x given x_S = c under N(x+, P+) (every other component takes
 * its step conditional on the held ones). The set grows while a
 * projection pushes another component beyond its bound (all projected
 * together: a second projection with the unconditioned P+ would move the
 * first off its bound), at most nb times; it never shrinks (a held
 * component whose conditional mean lies inside stays at the bound). The
 * covariance is not changed: the bound is an inequality (the truth may lie
 * inside it), and the conditional P+ - P+ A^T (A P+ A^T)^-1 A P+ gives
 * the held components zero variance (not positive definite).
 * nb <= 32; ws holds at least m^2 + m values (m = |S| <= nb); x holds x+
 * on entry and x_c on return (x_c_S = c exactly).
 * @return |S| (0: no component beyond its bound, x unchanged), or -1 if
 *         A P+ A^T is not positive definite or x_c is not finite (x is then
 *         partly written).
 */
int magcal_la_project_bounds(const magcal_real_t *p, int n, const magcal_real_t *g, magcal_real_t pzz,
                             const magcal_real_t *x0, magcal_real_t nu, const magcal_real_t *bound, int nb,
                             magcal_real_t *ws, magcal_real_t *x);

/** Symmetric 3x3 from the packed (11, 22, 33, 12, 13, 23) form d, plus s on the diagonal. */
void magcal_la_sym_unpack(const magcal_real_t d[6], magcal_real_t s, magcal_real_t m[3][3]);

/**
 * Cyclic Jacobi eigen-decomposition of a symmetric 3x3: A = U diag(e) U^T,
 * at most MAGCAL_LA_JACOBI_SWEEPS sweeps.
 */
void magcal_la_jacobi3(const magcal_real_t a_in[3][3], magcal_real_t e[3], magcal_real_t u[3][3]);

/** out = U diag(f) U^T: a symmetric matrix from its eigen-decomposition. */
void magcal_la_sym_from_eig(const magcal_real_t u[3][3], const magcal_real_t f[3], magcal_real_t out[3][3]);

#endif /* MAGCAL_LINALG_H */
