/* SPDX-License-Identifier: Apache-2.0 */
/* Small dense linear algebra for the filter (internal). Matrices are n x n,
 * row-major, n <= MAGCAL_MAX_STATES. */
#ifndef MAGCAL_LINALG_H
#define MAGCAL_LINALG_H

#include "magcal/magcal_config.h"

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

#endif /* MAGCAL_LINALG_H */
