/* SPDX-License-Identifier: Apache-2.0 */
/* Are the presets fit for calibration? The Cramer-Rao bound of the
 * attitude-independent magnitude measurement, computed from each preset's
 * samples at the true parameters, must be small on tumble, bdot, pwm_lag1
 * and faults, and clearly worse on slow (weak observability by design).
 *
 * h_k(x) = |c_k|, c_k = (I + D) B_k - b - K u_eff,k with x = [b, D (6), K (9)];
 *   dh/db = -c/|c|, dh/dD_ii = c_i B_i/|c|, dh/dD_ij = (c_i B_j + c_j B_i)/|c|,
 *   dh/dK_ij = -c_i u_j/|c|,   R_k = c^T Sigma c/|c|^2 + lsb^2/12,
 *   J = sum_k g_k g_k^T / R_k, sigma_i = sqrt((J^-1)_ii). */
#include <stdarg.h>
#include <stddef.h>
#include <setjmp.h>
#include <stdint.h>
#include <cmocka.h>

#include <math.h>
#include <string.h>

#include "hs_scenario.h"
#include "hs_vec.h"
#include "scn_test_util.h"

#define NP_MAX 18

typedef struct {
    const hs_scenario_t *sc;
    int np; /* 9 or 18 */
    double ipd[3][3];
    double J[NP_MAX][NP_MAX];
} fisher_t;

static int fisher_cb(const hs_sample_t *s, void *vctx)
{
    fisher_t *f = vctx;
    if (s->missing || s->outlier || s->saturated) {
        return 0;
    }
    double c[3], ku[3];
    hs_mat3_mul_vec(f->ipd, s->b_nT, c);
    hs_mat3_mul_vec(f->sc->K_nT, s->u_eff, ku);
    for (int i = 0; i < 3; ++i) {
        c[i] -= s->bias_nT[i] + ku[i];
    }
    const double r = sqrt(hs_dot3(c, c));
    const double *bm = s->b_nT;
    double g[NP_MAX];
    for (int i = 0; i < 3; ++i) {
        g[i] = -c[i] / r;
        g[3 + i] = c[i] * bm[i] / r;
    }
    g[6] = (c[0] * bm[1] + c[1] * bm[0]) / r;
    g[7] = (c[0] * bm[2] + c[2] * bm[0]) / r;
    g[8] = (c[1] * bm[2] + c[2] * bm[1]) / r;
    for (int i = 0; i < 3 && f->np == NP_MAX; ++i) {
        for (int j = 0; j < 3; ++j) {
            g[9 + 3 * i + j] = -c[i] * s->u_eff[j] / r;
        }
    }
    const double *n = f->sc->noise_nT;
    const double var = (c[0] * c[0] * n[0] * n[0] + c[1] * c[1] * n[1] * n[1] + c[2] * c[2] * n[2] * n[2]) / (r * r)
                       + f->sc->lsb_nT * f->sc->lsb_nT / 12.0;
    for (int i = 0; i < f->np; ++i) {
        for (int j = 0; j < f->np; ++j) {
            f->J[i][j] += g[i] * g[j] / var;
        }
    }
    return 0;
}

/* sigma_i = sqrt(diag(J^-1)) by Cholesky J = L L^T; returns -1 if J is singular. */
static int crb_sigmas(double J[NP_MAX][NP_MAX], int n, double sigma[NP_MAX])
{
    double L[NP_MAX][NP_MAX];
    memset(L, 0, sizeof L);
    for (int j = 0; j < n; ++j) {
        double d = J[j][j];
        for (int k = 0; k < j; ++k) {
            d -= L[j][k] * L[j][k];
        }
        if (!(d > 0.0)) {
            return -1;
        }
        L[j][j] = sqrt(d);
        for (int i = j + 1; i < n; ++i) {
            double v = J[i][j];
            for (int k = 0; k < j; ++k) {
                v -= L[i][k] * L[j][k];
            }
            L[i][j] = v / L[j][j];
        }
    }
    /* (J^-1)_ii = |L^-1 e_i|^2: solve L y = e_i */
    for (int i = 0; i < n; ++i) {
        double y[NP_MAX] = {0};
        for (int r = i; r < n; ++r) {
            double v = (r == i) ? 1.0 : 0.0;
            for (int k = i; k < r; ++k) {
                v -= L[r][k] * y[k];
            }
            y[r] = v / L[r][r];
        }
        double s2 = 0.0;
        for (int r = i; r < n; ++r) {
            s2 += y[r] * y[r];
        }
        sigma[i] = sqrt(s2);
    }
    return 0;
}

typedef struct {
    double bias, d, k; /* largest sigma of each group */
} crb_t;

static crb_t preset_crb(const char *name, int with_k)
{
    hs_scenario_t sc;
    assert_int_equal(scn_load_preset(name, &sc), 0);
    static fisher_t f;
    memset(&f, 0, sizeof f);
    f.sc = &sc;
    f.np = with_k ? NP_MAX : 9;
    hs_sym3_from6(sc.D, f.ipd);
    for (int i = 0; i < 3; ++i) {
        f.ipd[i][i] += 1.0;
    }
    hs_truth_t tr;
    char err[256];
    assert_int_equal(hs_scenario_run(&sc, fisher_cb, &f, &tr, err, sizeof err), 0);
    double sigma[NP_MAX];
    crb_t out = {INFINITY, INFINITY, INFINITY};
    if (crb_sigmas(f.J, f.np, sigma) == 0) {
        out.bias = fmax(sigma[0], fmax(sigma[1], sigma[2]));
        out.d = 0.0;
        for (int i = 3; i < 9; ++i) {
            out.d = fmax(out.d, sigma[i]);
        }
        out.k = 0.0;
        for (int i = 9; i < f.np; ++i) {
            out.k = fmax(out.k, sigma[i]);
        }
    }
    print_message("%-9s CRB (largest sigma): bias %.2f nT, D %.2e, K %.2f nT/duty\n", name, out.bias, out.d, out.k);
    return out;
}

static void test_observable_presets(void **state)
{
    (void)state;
    const crb_t tumble = preset_crb("tumble", 0);
    assert_true(tumble.bias < 10.0 && tumble.d < 3e-4);
    const char *with_k[] = {"bdot", "pwm_lag1", "faults"};
    for (int p = 0; p < 3; ++p) {
        const crb_t c = preset_crb(with_k[p], 1);
        assert_true(c.bias < 20.0);
        assert_true(c.d < 5e-4);
        assert_true(c.k < 50.0);
    }
}

static void test_slow_is_weak(void **state)
{
    (void)state;
    const crb_t tumble = preset_crb("tumble", 0);
    const crb_t slow = preset_crb("slow", 0);
    assert_true(slow.bias > 3.0 * tumble.bias);
    assert_true(slow.d > 3.0 * tumble.d);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_observable_presets),
        cmocka_unit_test(test_slow_is_weak),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
