/* SPDX-License-Identifier: Apache-2.0 */
/* The Cramer-Rao bound of the attitude-aided (vector) model, hs_vcrb.h
 * (issue 15): its Jacobian against central differences of the model
 * written out here, the bound against the scatter of the maximum-likelihood
 * estimate over Monte-Carlo trials whose attitude error is drawn as the
 * generator draws it (a rotation of the quaternion), and the samples
 * without an attitude (magnitude information, misalignment unobservable). */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include <cmocka.h>

#include "hs_vcrb.h"
#include "near.h"

#define DEG (3.14159265358979323846 / 180.0)
#define N_MODEL 18
#define N_STATES (N_MODEL + HS_VCRB_MISALIGN_STATES)

/* --- a small deterministic random source (xorshift64*, Box-Muller) --- */
static uint64_t rng_state;

static double uniform(void)
{
    rng_state ^= rng_state >> 12;
    rng_state ^= rng_state << 25;
    rng_state ^= rng_state >> 27;
    return (double)((rng_state * 2685821657736338717ull) >> 11) * (1.0 / 9007199254740992.0);
}

static double gauss(void)
{
    const double u1 = uniform(), u2 = uniform();
    return sqrt(-2.0 * log(u1 > 0.0 ? u1 : 1e-300)) * cos(2.0 * 3.14159265358979323846 * u2);
}

/* --- the model, written out independently of hs_vcrb.c --- */
static void qmul(const double a[4], const double b[4], double o[4])
{
    o[0] = a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3];
    o[1] = a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2];
    o[2] = a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1];
    o[3] = a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0];
}

/* v_body = q (0, v_ref) q* */
static void qrot(const double q[4], const double v[3], double out[3])
{
    const double p[4] = {0.0, v[0], v[1], v[2]}, qc[4] = {q[0], -q[1], -q[2], -q[3]};
    double t[4], u[4];
    qmul(q, p, t);
    qmul(t, qc, u);
    out[0] = u[1];
    out[1] = u[2];
    out[2] = u[3];
}

/* M v = Rz(z) (Ry(y) (Rx(x) v)) */
static void mis_apply(const double a[3], const double v[3], double out[3])
{
    const double y1 = cos(a[0]) * v[1] - sin(a[0]) * v[2], z1 = sin(a[0]) * v[1] + cos(a[0]) * v[2];
    const double x2 = cos(a[1]) * v[0] + sin(a[1]) * z1, z2 = -sin(a[1]) * v[0] + cos(a[1]) * z1;
    out[0] = cos(a[2]) * x2 - sin(a[2]) * y1;
    out[1] = sin(a[2]) * x2 + cos(a[2]) * y1;
    out[2] = z2;
}

/* r = (I + D + diag(c_D) dT) B - b - c_b dT - K u - M R(q) H, x = (b, D, K, c_b, c_D, m) */
static void residual(const double *x, const double b[3], const double u[3], double dt, const double q[4],
                     const double h[3], double r[3])
{
    const double dd[3][3] = {
        {x[3] + x[24] * dt, x[6], x[7]}, {x[6], x[4] + x[25] * dt, x[8]}, {x[7], x[8], x[5] + x[26] * dt}};
    double v[3], mv[3];
    qrot(q, h, v);
    mis_apply(&x[27], v, mv);
    for (int i = 0; i < 3; ++i) {
        r[i] = b[i] - x[i] - x[18 + i] * dt - mv[i];
        for (int j = 0; j < 3; ++j) {
            r[i] += dd[i][j] * b[j] - x[9 + 3 * i + j] * u[j];
        }
    }
}

static void random_unit(double v[3])
{
    double n;
    do {
        v[0] = gauss();
        v[1] = gauss();
        v[2] = gauss();
        n = sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
    } while (!(n > 1e-6));
    for (int i = 0; i < 3; ++i) {
        v[i] /= n;
    }
}

static void random_quat(double q[4])
{
    double n;
    do {
        n = 0.0;
        for (int i = 0; i < 4; ++i) {
            q[i] = gauss();
            n += q[i] * q[i];
        }
        n = sqrt(n);
    } while (!(n > 1e-6));
    for (int i = 0; i < 4; ++i) {
        q[i] /= n;
    }
}

/* q(theta) of a rotation vector theta (rad) */
static void rotvec_quat(const double th[3], double q[4])
{
    const double a = sqrt(th[0] * th[0] + th[1] * th[1] + th[2] * th[2]);
    const double s = a > 0.0 ? sin(0.5 * a) / a : 0.5;
    q[0] = cos(0.5 * a);
    q[1] = s * th[0];
    q[2] = s * th[1];
    q[3] = s * th[2];
}

/* The truth of attitude.scn (b, D, K, misalignment). */
static void truth_x(double *x, int with_terms)
{
    static const double t[N_STATES] = {1400,   -600,  -1900, 0.015, -0.013,    0.011,      0.008,
                                       -0.005, 0.006, 1600,  -1300, 1000,      1200,       1900,
                                       -1100,  -900,  1200,  2000,  1.5 * DEG, -1.0 * DEG, 0.8 * DEG};
    memcpy(x, t, N_MODEL * sizeof(double));
    if (with_terms) {
        const double cb[3] = {3.0, -2.0, 1.5}, cd[3] = {2e-5, -3e-5, 1e-5};
        memcpy(&x[18], cb, sizeof cb);
        memcpy(&x[21], cd, sizeof cd);
        memcpy(&x[24], &t[18], 3 * sizeof(double));
    } else {
        memcpy(&x[18], &t[18], 3 * sizeof(double));
    }
}

/* The Jacobian of hs_vcrb_rows against central differences of residual(),
 * with both temperature terms on (x in the order b, D, K, c_b, c_D, m). */
static void test_jacobian(void **state)
{
    (void)state;
    hs_vcrb_model_t m;
    memset(&m, 0, sizeof m);
    m.mag.model = 18;
    m.mag.noise_nT[0] = m.mag.noise_nT[1] = m.mag.noise_nT[2] = 100.0;
    m.mag.terms = MAGCAL_TERM_TEMP_BIAS | MAGCAL_TERM_TEMP_SCALE;
    m.mag.temp_ref_C = 20.0;
    m.misalign = 1;
    const int n = hs_vcrb_states(&m);
    assert_int_equal(n, 27);
    double x[HS_CRB_MAX_N], xt[30];
    truth_x(x, 1);
    rng_state = 0x9e3779b97f4a7c15ull;
    for (int trial = 0; trial < 20; ++trial) {
        hs_vcrb_sample_t s;
        memset(&s, 0, sizeof s);
        double dir[3];
        random_unit(dir);
        for (int i = 0; i < 3; ++i) {
            s.h_ref_nT[i] = 45000.0 * dir[i];
            s.mag.b_nT[i] = 50000.0 * (2.0 * uniform() - 1.0);
            s.mag.u_eff[i] = 2.0 * uniform() - 1.0;
            s.att_sigma_rad[i] = 0.02 * DEG;
        }
        s.mag.href_nT = 45000.0;
        s.mag.temp_C = 20.0 + 30.0 * (uniform() - 0.5);
        random_quat(s.q);
        double r[3], jac[3 * HS_CRB_MAX_N], rc[9];
        assert_int_equal(hs_vcrb_rows(&m, x, &s, r, jac, rc), 0);
        /* the test's model has c_b, c_D at 18..23 and m at 27..29: map */
        const int map[27] = {0,  1,  2,  3,  4,  5,  6,  7,  8,  9,  10, 11, 12, 13,
                             14, 15, 16, 17, 18, 19, 20, 24, 25, 26, 27, 28, 29};
        memset(xt, 0, sizeof xt);
        for (int i = 0; i < n; ++i) {
            xt[map[i]] = x[i];
        }
        double r0[3];
        residual(xt, s.mag.b_nT, s.mag.u_eff, s.mag.temp_C - 20.0, s.q, s.h_ref_nT, r0);
        for (int i = 0; i < 3; ++i) {
            ASSERT_NEAR(r[i], r0[i], 1e-8 * 50000.0);
        }
        for (int c = 0; c < n; ++c) {
            const double step = (c < 3 || (c >= 9 && c < 21)) ? 1.0 : 1e-5;
            double xp[30], xm[30], rp[3], rm[3];
            memcpy(xp, xt, sizeof xp);
            memcpy(xm, xt, sizeof xm);
            xp[map[c]] += step;
            xm[map[c]] -= step;
            residual(xp, s.mag.b_nT, s.mag.u_eff, s.mag.temp_C - 20.0, s.q, s.h_ref_nT, rp);
            residual(xm, s.mag.b_nT, s.mag.u_eff, s.mag.temp_C - 20.0, s.q, s.h_ref_nT, rm);
            for (int i = 0; i < 3; ++i) {
                const double fd = (rp[i] - rm[i]) / (2.0 * step);
                ASSERT_NEAR(jac[i * n + c], fd, 1e-6 * fabs(fd) + 1e-4);
            }
        }
        /* the reference error on each component with vec_ref */
        double rc2[9];
        m.vec_ref = 1;
        m.mag.ref_sigma_nT = 30.0;
        m.mag.ref_sigma_rel = 1e-3;
        assert_int_equal(hs_vcrb_rows(&m, x, &s, NULL, NULL, rc2), 0);
        for (int i = 0; i < 9; ++i) {
            ASSERT_NEAR(rc2[i] - rc[i], (i % 4 == 0) ? 30.0 * 30.0 + 45.0 * 45.0 : 0.0, 1e-6);
        }
        s.mag.href_sigma_nT = 10.0; /* the sample's own reference sigma */
        assert_int_equal(hs_vcrb_rows(&m, x, &s, NULL, NULL, rc2), 0);
        ASSERT_NEAR(rc2[4] - rc[4], 10.0 * 10.0 + 45.0 * 45.0, 1e-6);
        m.vec_ref = 0;
        m.mag.ref_sigma_nT = 0.0;
        m.mag.ref_sigma_rel = 0.0;
        /* R symmetric positive definite, at least the sensor noise */
        for (int i = 0; i < 3; ++i) {
            assert_true(rc[i * 3 + i] >= 1e4);
            for (int k = 0; k < 3; ++k) {
                ASSERT_NEAR(rc[i * 3 + k], rc[k * 3 + i], 1e-9);
            }
        }
    }
}

/* --- Monte Carlo: the maximum-likelihood estimate's scatter is the bound --- */
#define MC_SAMPLES 300
#define MC_TRIALS 300
#define MC_GN_ITER 3

typedef struct {
    double q_true[4], h[3], u[3], b_clean[3];
} mc_geom_t;

static mc_geom_t geom[MC_SAMPLES];
static hs_vcrb_sample_t mc_s[MC_SAMPLES];
static double err[MC_TRIALS][N_STATES];

/* B = (I + D)^-1 (M A H + b + K u + eps) */
static void reading(const double *x, const double ah[3], const double u[3], const double eps[3], double b_out[3])
{
    double mv[3], rhs[3];
    mis_apply(&x[18], ah, mv);
    for (int i = 0; i < 3; ++i) {
        rhs[i] = mv[i] + x[i] + eps[i];
        for (int j = 0; j < 3; ++j) {
            rhs[i] += x[9 + 3 * i + j] * u[j];
        }
    }
    const double a[3][3] = {{1.0 + x[3], x[6], x[7]}, {x[6], 1.0 + x[4], x[8]}, {x[7], x[8], 1.0 + x[5]}};
    /* Cramer's rule */
    const double det = a[0][0] * (a[1][1] * a[2][2] - a[1][2] * a[2][1]) -
                       a[0][1] * (a[1][0] * a[2][2] - a[1][2] * a[2][0]) +
                       a[0][2] * (a[1][0] * a[2][1] - a[1][1] * a[2][0]);
    for (int c = 0; c < 3; ++c) {
        double t[3][3];
        memcpy(t, a, sizeof t);
        for (int i = 0; i < 3; ++i) {
            t[i][c] = rhs[i];
        }
        b_out[c] =
            (t[0][0] * (t[1][1] * t[2][2] - t[1][2] * t[2][1]) - t[0][1] * (t[1][0] * t[2][2] - t[1][2] * t[2][0]) +
             t[0][2] * (t[1][0] * t[2][1] - t[1][1] * t[2][0])) /
            det;
    }
}

static void mc_model(hs_vcrb_model_t *m, const double sig_deg[3])
{
    memset(m, 0, sizeof *m);
    m->mag.model = 18;
    m->mag.noise_nT[0] = 100.0;
    m->mag.noise_nT[1] = 80.0;
    m->mag.noise_nT[2] = 120.0;
    m->misalign = 1;
    for (int k = 0; k < MC_SAMPLES; ++k) {
        for (int i = 0; i < 3; ++i) {
            mc_s[k].att_sigma_rad[i] = sig_deg[i] * DEG;
        }
    }
}

/* The bound at the truth with the noise-free readings. */
static void mc_bound(const hs_vcrb_model_t *m, const double *x, double *sigma)
{
    static double j[N_STATES * N_STATES];
    memset(j, 0, sizeof j);
    for (int k = 0; k < MC_SAMPLES; ++k) {
        hs_vcrb_sample_t s = mc_s[k];
        memcpy(s.mag.b_nT, geom[k].b_clean, sizeof s.mag.b_nT);
        memcpy(s.q, geom[k].q_true, sizeof s.q);
        assert_int_equal(hs_vcrb_fisher_add(m, x, &s, j), 2);
    }
    assert_int_equal(hs_crb_bound(j, N_STATES, NULL, sigma), 0);
}

static void test_monte_carlo(void **state)
{
    (void)state;
    const double sig_deg[3] = {0.10, 0.25, 0.15}; /* across a 45,000 nT field: 80-200 nT, as large as the noise */
    hs_vcrb_model_t m;
    double xt[N_STATES];
    truth_x(xt, 0);
    rng_state = 0x243f6a8885a308d3ull;
    for (int k = 0; k < MC_SAMPLES; ++k) {
        mc_geom_t *g = &geom[k];
        double dir[3], ah[3];
        random_quat(g->q_true);
        random_unit(dir);
        const double hn = 25000.0 + 25000.0 * uniform();
        for (int i = 0; i < 3; ++i) {
            g->h[i] = hn * dir[i];
            g->u[i] = 2.0 * uniform() - 1.0;
        }
        qrot(g->q_true, g->h, ah);
        const double zero[3] = {0.0, 0.0, 0.0};
        reading(xt, ah, g->u, zero, g->b_clean);
        memset(&mc_s[k], 0, sizeof mc_s[k]);
        memcpy(mc_s[k].h_ref_nT, g->h, sizeof g->h);
        memcpy(mc_s[k].mag.u_eff, g->u, sizeof g->u);
        mc_s[k].mag.href_nT = hn;
    }
    mc_model(&m, sig_deg);
    double crb[N_STATES];
    mc_bound(&m, xt, crb);

    static double j[N_STATES * N_STATES], cov[N_STATES * N_STATES];
    for (int t = 0; t < MC_TRIALS; ++t) {
        /* a noisy log: readings with sensor noise, attitudes with their error */
        for (int k = 0; k < MC_SAMPLES; ++k) {
            const mc_geom_t *g = &geom[k];
            double ah[3], eps[3], th[3], qe[4];
            for (int i = 0; i < 3; ++i) {
                eps[i] = m.mag.noise_nT[i] * gauss();
                th[i] = mc_s[k].att_sigma_rad[i] * gauss();
            }
            qrot(g->q_true, g->h, ah);
            reading(xt, ah, g->u, eps, mc_s[k].mag.b_nT);
            rotvec_quat(th, qe);
            qmul(qe, g->q_true, mc_s[k].q);
        }
        /* Gauss-Newton on sum r^T R^-1 r from the truth */
        double x[N_STATES];
        memcpy(x, xt, sizeof x);
        for (int it = 0; it < MC_GN_ITER; ++it) {
            double grad[N_STATES] = {0};
            memset(j, 0, sizeof j);
            for (int k = 0; k < MC_SAMPLES; ++k) {
                double r[3], h[3 * N_STATES], rc[9];
                assert_int_equal(hs_vcrb_rows(&m, x, &mc_s[k], r, h, rc), 0);
                assert_int_equal(hs_vcrb_fisher_add(&m, x, &mc_s[k], j), 2);
                /* grad += H^T R^-1 r, R^-1 r by solving the 3x3 with Cramer */
                const double det = rc[0] * (rc[4] * rc[8] - rc[5] * rc[7]) - rc[1] * (rc[3] * rc[8] - rc[5] * rc[6]) +
                                   rc[2] * (rc[3] * rc[7] - rc[4] * rc[6]);
                double w[3];
                for (int c = 0; c < 3; ++c) {
                    double a[9];
                    memcpy(a, rc, sizeof a);
                    a[c] = r[0];
                    a[3 + c] = r[1];
                    a[6 + c] = r[2];
                    w[c] = (a[0] * (a[4] * a[8] - a[5] * a[7]) - a[1] * (a[3] * a[8] - a[5] * a[6]) +
                            a[2] * (a[3] * a[7] - a[4] * a[6])) /
                           det;
                }
                for (int c = 0; c < N_STATES; ++c) {
                    grad[c] += h[c] * w[0] + h[N_STATES + c] * w[1] + h[2 * N_STATES + c] * w[2];
                }
            }
            assert_int_equal(hs_crb_bound(j, N_STATES, cov, NULL), 0);
            for (int a = 0; a < N_STATES; ++a) {
                double d = 0.0;
                for (int b = 0; b < N_STATES; ++b) {
                    d += cov[a * N_STATES + b] * grad[b];
                }
                x[a] -= d;
            }
        }
        for (int a = 0; a < N_STATES; ++a) {
            err[t][a] = x[a] - xt[a];
        }
    }
    double worst = 0.0, best = 1e9;
    for (int a = 0; a < N_STATES; ++a) {
        double s1 = 0.0, s2 = 0.0;
        for (int t = 0; t < MC_TRIALS; ++t) {
            s1 += err[t][a];
            s2 += err[t][a] * err[t][a];
        }
        const double mean = s1 / MC_TRIALS, sd = sqrt(s2 / MC_TRIALS - mean * mean);
        const double ratio = sd / crb[a];
        worst = fmax(worst, ratio);
        best = fmin(best, ratio);
        /* the estimate is unbiased to within 4 standard errors */
        assert_true(fabs(mean) < 4.0 * crb[a] / sqrt((double)MC_TRIALS));
        /* 300 trials: the sample SD is within 4 % (1 sigma) of the true one */
        assert_true(ratio > 0.82 && ratio < 1.18);
        if (a >= N_MODEL) {
            printf("misalignment %c: CRB %.5f deg, Monte-Carlo SD %.5f deg (ratio %.3f)\n", 'x' + (a - N_MODEL),
                   crb[a] / DEG, sd / DEG, ratio);
        }
    }
    printf("Monte-Carlo SD / CRB over the %d states: %.3f .. %.3f\n", N_STATES, best, worst);
    /* the attitude term matters here: a bound without it is too optimistic */
    const double none[3] = {0.0, 0.0, 0.0};
    double crb0[N_STATES];
    mc_model(&m, none);
    mc_bound(&m, xt, crb0);
    for (int a = N_MODEL; a < N_STATES; ++a) {
        assert_true(crb0[a] < 0.8 * crb[a]);
    }
}

/* Samples without an attitude: the magnitude information of hs_crb_row,
 * zero in the angle rows and columns (unobservable: INFINITY); a bad
 * quaternion is no attitude either. */
static void test_magnitude_samples(void **state)
{
    (void)state;
    hs_vcrb_model_t m;
    memset(&m, 0, sizeof m);
    m.mag.model = 18;
    m.mag.noise_nT[0] = m.mag.noise_nT[1] = m.mag.noise_nT[2] = 100.0;
    m.mag.ref_sigma_nT = 50.0;
    m.misalign = 1;
    m.mag.terms = MAGCAL_TERMS_ALL;
    assert_int_equal(hs_vcrb_states(&m), 33);
    m.mag.terms = 0u;
    double x[N_STATES];
    truth_x(x, 0);
    static double jv[N_STATES * N_STATES], jm[N_MODEL * N_MODEL];
    memset(jv, 0, sizeof jv);
    memset(jm, 0, sizeof jm);
    rng_state = 0x13198a2e03707344ull;
    for (int k = 0; k < 200; ++k) {
        hs_vcrb_sample_t s;
        memset(&s, 0, sizeof s);
        double dir[3];
        random_unit(dir);
        for (int i = 0; i < 3; ++i) {
            s.mag.b_nT[i] = 45000.0 * dir[i];
            s.mag.u_eff[i] = 2.0 * uniform() - 1.0;
        }
        s.mag.href_nT = 45000.0;
        s.q[0] = (double)NAN;
        if (k % 3 == 1) { /* a quaternion that is not a rotation */
            s.q[0] = 0.9;
            s.q[1] = 0.1;
        }
        assert_false(hs_vcrb_has_attitude(&s));
        assert_int_equal(hs_vcrb_fisher_add(&m, x, &s, jv), 1);
        assert_int_equal(hs_crb_fisher_add(&m.mag, x, &s.mag, jm), 1);
        assert_int_equal(hs_vcrb_rows(&m, x, &s, NULL, NULL, NULL), -1);
    }
    for (int a = 0; a < N_STATES; ++a) {
        for (int b = 0; b < N_STATES; ++b) {
            const double want = (a < N_MODEL && b < N_MODEL) ? jm[a * N_MODEL + b] : 0.0;
            assert_true(jv[a * N_STATES + b] == want);
        }
    }
    double sig[N_STATES];
    int obs[N_STATES];
    assert_int_equal(hs_crb_bound_observable(jv, N_STATES, sig, obs), 0);
    for (int a = N_MODEL; a < N_STATES; ++a) {
        assert_int_equal(obs[a], 0);
        assert_true(isinf(sig[a]));
    }
    /* a non-finite reading counts for nothing */
    hs_vcrb_sample_t s;
    memset(&s, 0, sizeof s);
    s.q[0] = 1.0;
    s.h_ref_nT[0] = 45000.0;
    s.mag.b_nT[0] = (double)NAN;
    s.mag.href_nT = 45000.0;
    assert_int_equal(hs_vcrb_fisher_add(&m, x, &s, jv), 0);
    /* without the misalignment states, M = I: the vector residual of an exact reading is 0 */
    m.misalign = 0;
    assert_int_equal(hs_vcrb_states(&m), 18);
    double x0[N_MODEL] = {0};
    s.mag.b_nT[0] = 45000.0;
    double r[3];
    assert_int_equal(hs_vcrb_rows(&m, x0, &s, r, NULL, NULL), 0);
    ASSERT_NEAR(r[0], 0.0, 1e-9);
    ASSERT_NEAR(r[1], 0.0, 1e-9);
    /* the misalignment of zero angles is the identity; of x alone, Rx */
    const double ang[3] = {0.1, 0.0, 0.0};
    double mm[3][3];
    hs_vcrb_misalignment(ang, mm);
    ASSERT_NEAR(mm[1][2], -sin(0.1), 1e-15);
    ASSERT_NEAR(mm[2][1], sin(0.1), 1e-15);
    ASSERT_NEAR(mm[0][0], 1.0, 1e-15);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_jacobian),
        cmocka_unit_test(test_monte_carlo),
        cmocka_unit_test(test_magnitude_samples),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
