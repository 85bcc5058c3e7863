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
