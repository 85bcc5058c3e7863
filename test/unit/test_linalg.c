/* SPDX-License-Identifier: Apache-2.0 */
/* Cholesky factorisation, its failure path, and the 3x3 definiteness test. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include <cmocka.h>

#include "magcal/magcal_batch.h"
#include "magcal_linalg.h"
#include "near.h"
#include "synth.h"

#define N_MAX 18

#if MAGCAL_REAL_IS_DOUBLE
#define REL_TOL 1e-12
#else
#define REL_TOL 2e-5
#endif

/* A random symmetric positive definite matrix A = M M^T + n I. */
static void random_spd(double *a, int n, uint64_t *rng)
{
    double m[N_MAX * N_MAX];
    for (int i = 0; i < n * n; ++i) {
        m[i] = synth_normal(rng);
    }
    for (int i = 0; i < n; ++i) {
        for (int j = 0; j < n; ++j) {
            double s = (i == j) ? (double)n : 0.0;
            for (int k = 0; k < n; ++k) {
                s += m[i * n + k] * m[j * n + k];
            }
            a[i * n + j] = s;
        }
    }
}

static void test_cholesky_reconstructs(void **state)
{
    (void)state;
    uint64_t rng = 42u;
    static const int sizes[] = {1, 3, 9, 12, 18};
    for (size_t t = 0; t < sizeof(sizes) / sizeof(sizes[0]); ++t) {
        const int n = sizes[t];
        double a[N_MAX * N_MAX];
        magcal_real_t p[N_MAX * N_MAX], lt[N_MAX * N_MAX];
        random_spd(a, n, &rng);
        for (int i = 0; i < n * n; ++i) {
            p[i] = (magcal_real_t)a[i];
        }
        /* Garbage above the diagonal must not be read. */
        for (int i = 0; i < n; ++i) {
            for (int j = i + 1; j < n; ++j) {
                p[i * n + j] = (magcal_real_t)NAN;
            }
        }
        memset(lt, 0, sizeof(lt));
        assert_int_equal(magcal_la_cholesky(p, lt, n), 0);
        double maxerr = 0.0, scale = 0.0;
        for (int i = 0; i < n; ++i) {
            for (int j = 0; j <= i; ++j) {
                /* (L L^T)_ij = sum_k L_ik L_jk, with L_ik = lt[k n + i] */
                double s = 0.0;
                for (int k = 0; k <= j; ++k) {
                    s += (double)lt[k * n + i] * (double)lt[k * n + j];
                }
                maxerr = fmax(maxerr, fabs(s - a[i * n + j]));
                scale = fmax(scale, fabs(a[i * n + j]));
            }
            assert_true(lt[i * n + i] > 0);
        }
        assert_true(maxerr <= REL_TOL * scale);
    }
}

static void test_cholesky_known_3x3(void **state)
{
    (void)state;
    /* [[4, 2, -2], [2, 10, 2], [-2, 2, 6]] = L L^T with
     * L = [[2, 0, 0], [1, 3, 0], [-1, 1, 2]]. */
    const magcal_real_t p[9] = {4, 2, -2, 2, 10, 2, -2, 2, 6};
    const double l[3][3] = {{2, 0, 0}, {1, 3, 0}, {-1, 1, 2}};
    magcal_real_t lt[9];
    memset(lt, 0, sizeof(lt));
    assert_int_equal(magcal_la_cholesky(p, lt, 3), 0);
    for (int i = 0; i < 3; ++i) {
        for (int j = 0; j <= i; ++j) {
            ASSERT_NEAR((double)lt[j * 3 + i], l[i][j], 1e-6);
        }
    }
}

static void test_cholesky_failure(void **state)
{
    (void)state;
    magcal_real_t lt[9];
    /* Indefinite: eigenvalues 3 and -1 in the leading 2x2. */
    const magcal_real_t indefinite[9] = {1, 2, 0, 2, 1, 0, 0, 0, 1};
    assert_int_equal(magcal_la_cholesky(indefinite, lt, 3), -1);
    /* Singular (rank 1). */
    const magcal_real_t singular[9] = {1, 1, 1, 1, 1, 1, 1, 1, 1};
    assert_int_equal(magcal_la_cholesky(singular, lt, 3), -1);
    /* Negative and zero diagonal. */
    const magcal_real_t negative[9] = {-1, 0, 0, 0, 1, 0, 0, 0, 1};
    assert_int_equal(magcal_la_cholesky(negative, lt, 3), -1);
    const magcal_real_t zero[9] = {1, 0, 0, 0, 0, 0, 0, 0, 1};
    assert_int_equal(magcal_la_cholesky(zero, lt, 3), -1);
    /* NaN and infinity anywhere in the lower triangle. */
    magcal_real_t bad[9] = {4, 0, 0, 1, 4, 0, 1, 1, 4};
    assert_int_equal(magcal_la_cholesky(bad, lt, 3), 0);
    bad[7] = (magcal_real_t)NAN;
    assert_int_equal(magcal_la_cholesky(bad, lt, 3), -1);
    bad[7] = (magcal_real_t)INFINITY;
    assert_int_equal(magcal_la_cholesky(bad, lt, 3), -1);
    bad[7] = 1;
    bad[0] = (magcal_real_t)INFINITY;
    assert_int_equal(magcal_la_cholesky(bad, lt, 3), -1);
}

static void test_sym3_pd(void **state)
{
    (void)state;
    /* m = [m0 m1 m2 m3 m4 m5] is [[m0, m3, m4], [m3, m1, m5], [m4, m5, m2]] */
    const magcal_real_t identity[6] = {1, 1, 1, 0, 0, 0};
    const magcal_real_t pd[6] = {4, 10, 6, 2, -2, 2};
    const magcal_real_t indefinite[6] = {1, 1, 1, 2, 0, 0};
    const magcal_real_t negative_last[6] = {1, 1, -0.5, 0, 0, 0};
    const magcal_real_t singular[6] = {1, 1, 1, 1, 1, 1};
    assert_int_equal(magcal_la_sym3_is_pd(identity), 1);
    assert_int_equal(magcal_la_sym3_is_pd(pd), 1);
    assert_int_equal(magcal_la_sym3_is_pd(indefinite), 0);
    assert_int_equal(magcal_la_sym3_is_pd(negative_last), 0);
    assert_int_equal(magcal_la_sym3_is_pd(singular), 0);
    /* Only the 3rd leading minor is negative: eigenvalues of
     * [[1, 0, 0.9], [0, 1, 0.9], [0.9, 0.9, 1]] are 1, 1 +/- 0.9 sqrt 2. */
    const magcal_real_t third_minor[6] = {1, 1, 1, 0, 0.9f, 0.9f};
    assert_int_equal(magcal_la_sym3_is_pd(third_minor), 0);
    const magcal_real_t nan_entry[6] = {1, 1, (magcal_real_t)NAN, 0, 0, 0};
    assert_int_equal(magcal_la_sym3_is_pd(nan_entry), 0);
}

/* L L^T x = b solved by magcal_la_chol_solve, for a known SPD matrix. */
static void test_chol_solve(void **state)
{
    (void)state;
    const magcal_real_t a[9] = {4, 2, 0.4f, 2, 5, 1, 0.4f, 1, 3};
    const double x_true[3] = {1.5, -2.0, 0.25};
    magcal_real_t lt[9], x[3];
    for (int i = 0; i < 3; ++i) {
        double b = 0.0;
        for (int j = 0; j < 3; ++j) {
            b += (double)a[i * 3 + j] * x_true[j];
        }
        x[i] = (magcal_real_t)b;
    }
    assert_int_equal(magcal_la_cholesky(a, lt, 3), 0);
    magcal_la_chol_solve(lt, 3, x);
    for (int i = 0; i < 3; ++i) {
        ASSERT_NEAR(x[i], x_true[i], 1e-5);
    }
}

/* Jacobi eigen-decomposition of a symmetric 3x3 and its inverse
 * magcal_la_sym_from_eig give back the matrix; U is orthonormal; the
 * documented sweep count is the batch header's. */
static void check_jacobi3(const magcal_real_t d[6])
{
    magcal_real_t m[3][3], u[3][3], back[3][3], e[3];
    magcal_la_sym_unpack(d, (magcal_real_t)1.0, m);
    assert_true(m[0][1] == d[3] && m[1][0] == d[3] && m[2][2] == (magcal_real_t)1.0 + d[2]);
    magcal_la_jacobi3(m, e, u);
    magcal_la_sym_from_eig(u, e, back);
    for (int i = 0; i < 3; ++i) {
        for (int j = 0; j < 3; ++j) {
            ASSERT_NEAR(back[i][j], m[i][j], 1e-5);
            double dot = 0.0;
            for (int k = 0; k < 3; ++k) {
                dot += (double)u[k][i] * (double)u[k][j];
            }
            ASSERT_NEAR(dot, i == j ? 1.0 : 0.0, 1e-5);
        }
    }
}

/* Also with an off-diagonal element exactly zero (the rotation of that
 * pair is skipped in the first sweep). */
static void test_jacobi3(void **state)
{
    (void)state;
    assert_int_equal(MAGCAL_LA_JACOBI_SWEEPS, MAGCAL_BATCH_JACOBI_SWEEPS);
    const magcal_real_t d[6] = {0.3f, -0.2f, 0.1f, 0.05f, -0.04f, 0.02f};
    check_jacobi3(d);
    const magcal_real_t d0[6] = {0.3f, -0.2f, 0.1f, 0.0f, -0.04f, 0.02f};
    check_jacobi3(d0);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_cholesky_reconstructs),
        cmocka_unit_test(test_cholesky_known_3x3),
        cmocka_unit_test(test_cholesky_failure),
        cmocka_unit_test(test_sym3_pd),
        cmocka_unit_test(test_chol_solve),
        cmocka_unit_test(test_jacobi3),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
