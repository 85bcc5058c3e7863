/* SPDX-License-Identifier: Apache-2.0 */
/* Small dense linear algebra for the filter (internal). */
#include "magcal_linalg.h"

#include "magcal_internal.h"

int magcal_la_cholesky(const magcal_real_t *p, magcal_real_t *lt, int n)
{
    for (int j = 0; j < n; ++j) {
        /* L_jj = sqrt(P_jj - sum_{k<j} L_jk^2) */
        magcal_real_t d = p[j * n + j];
        for (int k = 0; k < j; ++k) {
            d -= lt[k * n + j] * lt[k * n + j];
        }
        if (!(d > MAGCAL_R(0.0)) || !magcal_finite(d)) {
            return -1;
        }
        const magcal_real_t ljj = magcal_sqrt(d);
        const magcal_real_t inv = MAGCAL_R(1.0) / ljj;
        /* Row j of lt left of the diagonal is L^T below it: zero. (Those
         * entries of p were last read by earlier columns, so p may be lt.) */
        for (int i = 0; i < j; ++i) {
            lt[j * n + i] = MAGCAL_R(0.0);
        }
        lt[j * n + j] = ljj;
        /* L_ij = (P_ij - sum_{k<j} L_ik L_jk) / L_jj, i > j */
        for (int i = j + 1; i < n; ++i) {
            magcal_real_t s = p[i * n + j];
            for (int k = 0; k < j; ++k) {
                s -= lt[k * n + i] * lt[k * n + j];
            }
            lt[j * n + i] = s * inv;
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
