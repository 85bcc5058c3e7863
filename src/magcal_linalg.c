/* SPDX-License-Identifier: Apache-2.0 */
/* Small dense linear algebra of the float libraries (internal): Cholesky
 * factor and solve, the 3x3 definiteness test, the 3x3 symmetric
 * eigen-decomposition and its inverse, the projection of an update onto
 * box bounds. magcal_linalg.h documents each. */
#include "magcal_linalg.h"

#include <stddef.h>
#include <stdint.h>
#include <string.h>

/* Off-diagonal magnitude below which a Jacobi sweep stops, relative to the
 * diagonal. */
#define JACOBI_EPS MAGCAL_R(1e-12)

/* Rows of the column being factored that one pass of the inner loop of
 * magcal_la_cholesky updates (register accumulators). */
#define CHOL_BLOCK 4

int magcal_la_cholesky(const magcal_real_t *p, magcal_real_t *lt, int n)
{
    for (int j = 0; j < n; ++j) {
        /* Column j of L (row j of lt), before the division by L_jj:
         *   c_i = P_ij - sum_{k<j} L_ik L_jk,  i >= j,  L_jj = sqrt(c_j).
         * Each c_i subtracts its products in increasing k, as a dot product
         * would, but the inner loop runs along row k of lt (contiguous) for
         * CHOL_BLOCK rows i at once. P_ij is read below the diagonal, so p
         * may be lt: rows i > j of lt are not written yet. */
        magcal_real_t *out = &lt[(size_t)j * (size_t)n];
        int i = j;
        for (; i + CHOL_BLOCK <= n; i += CHOL_BLOCK) {
            magcal_real_t c0 = p[i * n + j], c1 = p[(i + 1) * n + j];
            magcal_real_t c2 = p[(i + 2) * n + j], c3 = p[(i + 3) * n + j];
            for (int k = 0; k < j; ++k) {
                const magcal_real_t *row = &lt[(size_t)k * (size_t)n + (size_t)i];
                const magcal_real_t a = lt[k * n + j];
                c0 -= row[0] * a;
                c1 -= row[1] * a;
                c2 -= row[2] * a;
                c3 -= row[3] * a;
            }
            out[i] = c0;
            out[i + 1] = c1;
            out[i + 2] = c2;
            out[i + 3] = c3;
        }
        for (; i < n; ++i) {
            magcal_real_t c = p[i * n + j];
            for (int k = 0; k < j; ++k) {
                c -= lt[k * n + i] * lt[k * n + j];
            }
            out[i] = c;
        }
        const magcal_real_t d = out[j];
        if (!(d > MAGCAL_R(0.0)) || !magcal_finite(d)) {
            return -1;
        }
        const magcal_real_t ljj = magcal_sqrt(d);
        const magcal_real_t inv = MAGCAL_R(1.0) / ljj;
        /* Row j of lt left of the diagonal is L^T below it: zero. (Those
         * entries of p were last read by earlier columns, so p may be lt.) */
        for (i = 0; i < j; ++i) {
            out[i] = MAGCAL_R(0.0);
        }
        out[j] = ljj;
        /* L_ij = c_i / L_jj, i > j */
        for (i = j + 1; i < n; ++i) {
            out[i] *= inv;
        }
    }
    return 0;
}

int magcal_la_sym3_is_pd(const magcal_real_t m[6])
{
    /* Leading minors of [[a, d, e], [d, b, f], [e, f, c]]:
     * a, a b - d^2, a (b c - f^2) - d (d c - f e) + e (d f - b e). */
    const magcal_real_t a = m[0], b = m[1], c = m[2], d = m[3], e = m[4], f = m[5];
    const magcal_real_t m2 = a * b - d * d;
    const magcal_real_t m3 = a * (b * c - f * f) - d * (d * c - f * e) + e * (d * f - b * e);
    return (a > MAGCAL_R(0.0) && m2 > MAGCAL_R(0.0) && m3 > MAGCAL_R(0.0)) ? 1 : 0;
}

/* Symmetric 3x3 from the packed (11, 22, 33, 12, 13, 23) form, plus s on the diagonal. */
void magcal_la_sym_unpack(const magcal_real_t d[6], magcal_real_t s, magcal_real_t m[3][3])
{
    m[0][0] = s + d[0];
    m[1][1] = s + d[1];
    m[2][2] = s + d[2];
    m[0][1] = m[1][0] = d[3];
    m[0][2] = m[2][0] = d[4];
    m[1][2] = m[2][1] = d[5];
}

/* Cyclic Jacobi eigen-decomposition of a symmetric 3x3: A = U diag(e) U^T.
 * Each rotation zeroes a_pq with t = sgn(th) / (|th| + sqrt(th^2 + 1)),
 * th = (a_qq - a_pp) / (2 a_pq) (Golub and Van Loan, 8.5). At most
 * MAGCAL_LA_JACOBI_SWEEPS sweeps. */
void magcal_la_jacobi3(const magcal_real_t a_in[3][3], magcal_real_t e[3], magcal_real_t u[3][3])
{
    magcal_real_t a[3][3];
    memcpy(a, a_in, sizeof(a));
    for (int i = 0; i < 3; ++i) {
        for (int j = 0; j < 3; ++j) {
            u[i][j] = (i == j) ? MAGCAL_R(1.0) : MAGCAL_R(0.0);
        }
    }
    static const int pairs[3][2] = {{0, 1}, {0, 2}, {1, 2}};
    for (int sweep = 0; sweep < MAGCAL_LA_JACOBI_SWEEPS; ++sweep) {
        const magcal_real_t off = magcal_fabs(a[0][1]) + magcal_fabs(a[0][2]) + magcal_fabs(a[1][2]);
        const magcal_real_t diag = magcal_fabs(a[0][0]) + magcal_fabs(a[1][1]) + magcal_fabs(a[2][2]);
        if (!(off > JACOBI_EPS * diag)) {
            break;
        }
        for (int r = 0; r < 3; ++r) {
            const int p = pairs[r][0], q = pairs[r][1];
            const magcal_real_t apq = a[p][q];
            if (apq == MAGCAL_R(0.0)) {
                continue;
            }
            const magcal_real_t th = (a[q][q] - a[p][p]) / (MAGCAL_R(2.0) * apq);
            const magcal_real_t sgn = (th >= MAGCAL_R(0.0)) ? MAGCAL_R(1.0) : MAGCAL_R(-1.0);
            const magcal_real_t t = sgn / (magcal_fabs(th) + magcal_sqrt(th * th + MAGCAL_R(1.0)));
            const magcal_real_t c = MAGCAL_R(1.0) / magcal_sqrt(t * t + MAGCAL_R(1.0));
            const magcal_real_t s = t * c;
            /* A' = J^T A J with J the rotation in the (p, q) plane. */
            for (int k = 0; k < 3; ++k) {
                const magcal_real_t akp = a[k][p], akq = a[k][q];
                a[k][p] = c * akp - s * akq;
                a[k][q] = s * akp + c * akq;
            }
            for (int k = 0; k < 3; ++k) {
                const magcal_real_t apk = a[p][k], aqk = a[q][k];
                a[p][k] = c * apk - s * aqk;
                a[q][k] = s * apk + c * aqk;
            }
            for (int k = 0; k < 3; ++k) {
                const magcal_real_t ukp = u[k][p], ukq = u[k][q];
                u[k][p] = c * ukp - s * ukq;
                u[k][q] = s * ukp + c * ukq;
            }
        }
    }
    for (int i = 0; i < 3; ++i) {
        e[i] = a[i][i];
    }
}

/* out = U diag(f) U^T */
void magcal_la_sym_from_eig(const magcal_real_t u[3][3], const magcal_real_t f[3], magcal_real_t out[3][3])
{
    for (int i = 0; i < 3; ++i) {
        for (int j = 0; j < 3; ++j) {
            out[i][j] = u[i][0] * f[0] * u[j][0] + u[i][1] * f[1] * u[j][1] + u[i][2] * f[2] * u[j][2];
        }
    }
}

/* Solve L L^T x = rhs in place, with the factor of magcal_la_cholesky
 * (lt[j*n + i] = L[i][j]). */
void magcal_la_chol_solve(const magcal_real_t *lt, int n, magcal_real_t *x)
{
    /* L y = rhs: y_i = (rhs_i - sum_{k<i} L_ik y_k) / L_ii */
    for (int i = 0; i < n; ++i) {
        magcal_real_t s = x[i];
        for (int k = 0; k < i; ++k) {
            s -= lt[k * n + i] * x[k];
        }
        x[i] = s / lt[i * n + i];
    }
    /* L^T x = y: x_i = (y_i - sum_{k>i} L_ki x_k) / L_ii */
    for (int i = n - 1; i >= 0; --i) {
        magcal_real_t s = x[i];
        for (int k = i + 1; k < n; ++k) {
            s -= lt[i * n + k] * x[k];
        }
        x[i] = s / lt[i * n + i];
    }
}

/* P+_ij = P_ij - g_i g_j pzz (the lower triangle of p is read). */
static magcal_real_t post_cov(const magcal_real_t *p, int n, const magcal_real_t *g, magcal_real_t pzz, int i, int j)
{
    const magcal_real_t v = (i >= j) ? p[i * n + j] : p[j * n + i];
    return v - g[i] * g[j] * pzz;
}

int magcal_la_project_bounds(const magcal_real_t *p, int n, const magcal_real_t *g, magcal_real_t pzz,
                             const magcal_real_t *x0, magcal_real_t nu, const magcal_real_t *bound, int nb,
                             magcal_real_t *ws, magcal_real_t *x)
{
    /* the active set and the side of each as bit masks over i < nb <= 32 */
    uint32_t active = 0u, negative = 0u;
    int m = 0;
    int grown = 1;
    for (int pass = 0; pass < nb && grown; ++pass) {
        const int before = m;
        for (int i = 0; i < nb; ++i) {
            const uint32_t bit = 1u << (uint32_t)i;
            /* a held component sits at its bound exactly: not beyond */
            if ((active & bit) == 0u && bound[i] > MAGCAL_R(0.0) && magcal_fabs(x[i]) > bound[i]) {
                active |= bit;
                negative |= (x[i] < MAGCAL_R(0.0)) ? bit : 0u;
                ++m;
            }
        }
        grown = m > before;
        if (grown) {
            /* M = P+(S, S) (full, m x m) and lambda = M^-1 (x+_S - c) by Cholesky */
            magcal_real_t *const mm = ws;
            magcal_real_t *const lam = &ws[(size_t)m * (size_t)m];
            int a = 0;
            for (int i = 0; i < nb; ++i) {
                const uint32_t bi = 1u << (uint32_t)i;
                if ((active & bi) != 0u) {
                    int b = 0;
                    for (int j = 0; j < nb; ++j) {
                        if ((active & (1u << (uint32_t)j)) != 0u) {
                            mm[a * m + b] = post_cov(p, n, g, pzz, i, j);
                            ++b;
                        }
                    }
                    const magcal_real_t c = ((negative & bi) != 0u) ? -bound[i] : bound[i];
                    lam[a] = x0[i] + g[i] * nu - c;
                    ++a;
                }
            }
            if (magcal_la_cholesky(mm, mm, m) != 0) {
                return -1;
            }
            magcal_la_chol_solve(mm, m, lam);
            /* x_c_j = x+_j - sum_a P+_{j, S_a} lambda_a; x_c_S = c */
            for (int j = 0; j < n; ++j) {
                magcal_real_t v = x0[j] + g[j] * nu;
                a = 0;
                for (int i = 0; i < nb; ++i) {
                    if ((active & (1u << (uint32_t)i)) != 0u) {
                        v -= post_cov(p, n, g, pzz, j, i) * lam[a];
                        ++a;
                    }
                }
                if (!magcal_finite(v)) {
                    return -1;
                }
                x[j] = v;
            }
            for (int j = 0; j < nb; ++j) {
                const uint32_t bj = 1u << (uint32_t)j;
                if ((active & bj) != 0u) {
                    x[j] = ((negative & bj) != 0u) ? -bound[j] : bound[j];
                }
            }
        }
    }
    return m;
}
