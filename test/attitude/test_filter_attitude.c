/* SPDX-License-Identifier: Apache-2.0 */
/* The vector measurement path of the filter (magcal_step_att, issue 15)
 * on generated scenarios against their truth, fixed seeds:
 * - host_sim/scenarios/attitude.scn (tumbling, torquers on, 2 deg of
 *   misalignment, attitude error 0.01..0.05 deg, every sample with an
 *   attitude): every parameter within 3 sigma, the misalignment sigma
 *   within 1.2x (and not below 0.8x) its Cramer-Rao bound computed here
 *   (the vector model is linear: FIM = prior + sum J^T R^-1 J at the
 *   truth), the vector residual with the final estimate within 1.05x of
 *   what the true calibration leaves (the noise floor);
 * - attitude_outage.scn (no attitude half of the time, 20 min on, 20 off):
 *   converges, and the final estimation errors are consistent with the
 *   covariance (ANEES over several seeds inside its 95 % interval);
 * - the attitude sigma understated 5x (att_sigma_factor 0.2) on a variant
 *   with an attitude error the residual can see: MAGCAL_FLAG_MODEL_MISMATCH
 *   with MAGCAL_MISFIT_ATTITUDE, the estimate physical; the same log with
 *   the right sigma: no flag;
 * - attitude_understated.scn (the attitude preset, its sigma stated 5x
 *   too small): the attitude variance test flags MAGCAL_MISFIT_ATTITUDE
 *   (not converged) on most seeds and the estimate stays physical; on
 *   attitude.scn and attitude_outage.scn it does not (seeds 1-5 in CI,
 *   MAGCAL_ATT_TEST_SEEDS=N for more: at least 3/5 detected, at most 1/10
 *   false alarms at the end of the log, none for N <= 9);
 * - one vector update against a dense double-precision reference of the
 *   same equations (K = P J^T S^-1, P - K S K^T);
 * - without MAGCAL_TERM_MISALIGN an attitude changes nothing (byte for
 *   byte), and without attitudes the misalignment stays at its prior;
 * - bad attitudes are MAGCAL_REJ_ATTITUDE; save/restore carry the states. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>

#include "../scenario/scn_test_util.h"
#include "magcal/magcal.h"
#include "magcal/magcal_batch.h"

#define DEG_TO_RAD (3.14159265358979323846 / 180.0)
#define NP 21 /* b 3, D 6, K 9, m 3: model 18 with MAGCAL_TERM_MISALIGN */
#define FM 18 /* index of the first misalignment state */
#define MAX_SAMPLES 12000
#define SIGMA_LIMIT 3.0
#define CRB_RATIO_MAX 1.2
#define CRB_RATIO_MIN 0.8
#define FLOOR_RATIO_MAX 1.05
#define DIFF_STEP 1e-6

#if MAGCAL_REAL_IS_DOUBLE
#define REF_TOL 1e-9
#else
#define REF_TOL 2e-3
#endif

/* One logged sample, kept for the second pass. */
typedef struct {
    double t, b[3], u[3], href, q[4], sig[3], h[3];
    int att;
} row_t;

typedef struct {
    row_t rows[MAX_SAMPLES];
    long n;
    double sig_factor;
    int use_att;
} log_t;

static log_t g_log;
static magcal_filter_t g_f;

/* ---------------------------------------------------------------- math */

/* R(q) v / |q|^2, q scalar first (magcal_vbatch.h). */
static void quat_rot(const double q[4], const double v[3], double o[3])
{
    const double qq = q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3];
    const double vv = q[1] * q[1] + q[2] * q[2] + q[3] * q[3];
    const double vh = q[1] * v[0] + q[2] * v[1] + q[3] * v[2];
    const double c[3] = {q[2] * v[2] - q[3] * v[1], q[3] * v[0] - q[1] * v[2], q[1] * v[1] - q[2] * v[0]};
    for (int i = 0; i < 3; ++i) {
        o[i] = ((q[0] * q[0] - vv) * v[i] + 2.0 * vh * q[1 + i] + 2.0 * q[0] * c[i]) / qq;
    }
}

static void mat_mul(const double a[3][3], const double b[3][3], double o[3][3])
{
    for (int i = 0; i < 3; ++i) {
        for (int j = 0; j < 3; ++j) {
            o[i][j] = a[i][0] * b[0][j] + a[i][1] * b[1][j] + a[i][2] * b[2][j];
        }
    }
}

/* M = Rz(z) Ry(y) Rx(x) (host_sim generate's convention). */
static void mis_matrix(const double m[3], double M[3][3])
{
    const double rx[3][3] = {{1, 0, 0}, {0, cos(m[0]), -sin(m[0])}, {0, sin(m[0]), cos(m[0])}};
    const double ry[3][3] = {{cos(m[1]), 0, sin(m[1])}, {0, 1, 0}, {-sin(m[1]), 0, cos(m[1])}};
    const double rz[3][3] = {{cos(m[2]), -sin(m[2]), 0}, {sin(m[2]), cos(m[2]), 0}, {0, 0, 1}};
    double t[3][3];
    mat_mul(ry, rx, t);
    mat_mul(rz, t, M);
}

static void mat_vec(const double M[3][3], const double v[3], double o[3])
{
    for (int i = 0; i < 3; ++i) {
        o[i] = M[i][0] * v[0] + M[i][1] * v[1] + M[i][2] * v[2];
    }
}

/* The parameter vector p (physical units, filter state order). */
typedef struct {
    double p[NP];
} par_t;

static void truth_par(const hs_scenario_t *sc, par_t *t)
{
    for (int i = 0; i < 3; ++i) {
        t->p[i] = sc->bias_nT[i];
        t->p[FM + i] = sc->misalign_deg[i] * DEG_TO_RAD;
        for (int j = 0; j < 3; ++j) {
            t->p[9 + 3 * i + j] = sc->K_nT[i][j];
        }
    }
    for (int i = 0; i < 6; ++i) {
        t->p[3 + i] = sc->D[i];
    }
}

static void est_par(const magcal_estimate_t *e, par_t *p, par_t *sd)
{
    for (int i = 0; i < 3; ++i) {
        p->p[i] = (double)e->bias_nT[i];
        sd->p[i] = (double)e->bias_sigma_nT[i];
        p->p[FM + i] = (double)e->misalign_rad[i];
        sd->p[FM + i] = (double)e->misalign_sigma_rad[i];
        for (int j = 0; j < 3; ++j) {
            p->p[9 + 3 * i + j] = (double)e->K_nT[i][j];
            sd->p[9 + 3 * i + j] = (double)e->K_sigma_nT[i][j];
        }
    }
    for (int i = 0; i < 6; ++i) {
        p->p[3 + i] = (double)e->D[i];
        sd->p[3 + i] = (double)e->D_sigma[i];
    }
}

/* The corrected field y = (I + D) B - b - K u of parameters p. */
static void corrected(const par_t *p, const row_t *r, double y[3])
{
    const double *d = &p->p[3];
    const double D[3][3] = {{d[0], d[3], d[4]}, {d[3], d[1], d[5]}, {d[4], d[5], d[2]}};
    for (int i = 0; i < 3; ++i) {
        y[i] = r->b[i] - p->p[i];
        for (int j = 0; j < 3; ++j) {
            y[i] += D[i][j] * r->b[j] - p->p[9 + 3 * i + j] * r->u[j];
        }
    }
}

/* The predicted field M(m) A H of parameters p. */
static void predicted(const par_t *p, const row_t *r, double w[3])
{
    double hb[3], M[3][3];
    quat_rot(r->q, r->h, hb);
    mis_matrix(&p->p[FM], M);
    mat_vec(M, hb, w);
}

/* J = d(y - M A H)/dp at p (3 x NP, physical units). */
static void jacobian(const par_t *p, const row_t *r, double J[3][NP])
{
    memset(J, 0, 3 * NP * sizeof(double));
    for (int k = 0; k < NP; ++k) {
        par_t a = *p, b = *p;
        const double step = (k >= FM) ? DIFF_STEP : 1.0;
        a.p[k] += step;
        b.p[k] -= step;
        double ya[3], yb[3], wa[3], wb[3];
        corrected(&a, r, ya);
        corrected(&b, r, yb);
        predicted(&a, r, wa);
        predicted(&b, r, wb);
        for (int c = 0; c < 3; ++c) {
            J[c][k] = ((ya[c] - wa[c]) - (yb[c] - wb[c])) / (2.0 * step);
        }
    }
}

/* R = s^2 I + M C C^T M^T, C = [h x] diag(sigma_att) (docs/attitude.md). */
static void noise_cov(const par_t *p, const row_t *r, double s_nT, double R[3][3])
{
    double hb[3], M[3][3];
    quat_rot(r->q, r->h, hb);
    mis_matrix(&p->p[FM], M);
    memset(R, 0, 9 * sizeof(double));
    for (int i = 0; i < 3; ++i) {
        R[i][i] = s_nT * s_nT;
    }
    for (int k = 0; k < 3; ++k) {
        double c[3] = {0, 0, 0}, mc[3];
        c[(k + 1) % 3] = hb[(k + 2) % 3];
        c[(k + 2) % 3] = -hb[(k + 1) % 3];
        mat_vec(M, c, mc);
        const double v = r->sig[k] * r->sig[k];
        for (int i = 0; i < 3; ++i) {
            for (int j = 0; j < 3; ++j) {
                R[i][j] += v * mc[i] * mc[j];
            }
        }
    }
}

/* In-place Cholesky of a symmetric n x n (row-major); 0 if not PD. */
static int chol(double *a, int n)
{
    for (int j = 0; j < n; ++j) {
        double d = a[j * n + j];
        for (int k = 0; k < j; ++k) {
            d -= a[j * n + k] * a[j * n + k];
        }
        if (!(d > 0.0)) {
            return 0;
        }
        a[j * n + j] = sqrt(d);
        for (int i = j + 1; i < n; ++i) {
            double s = a[i * n + j];
            for (int k = 0; k < j; ++k) {
                s -= a[i * n + k] * a[j * n + k];
            }
            a[i * n + j] = s / a[j * n + j];
        }
    }
    return 1;
}

/* Solve L L^T x = b in place with a factor from chol. */
static void chol_solve(const double *l, int n, double *x)
{
    for (int i = 0; i < n; ++i) {
        for (int k = 0; k < i; ++k) {
            x[i] -= l[i * n + k] * x[k];
        }
        x[i] /= l[i * n + i];
    }
    for (int i = n - 1; i >= 0; --i) {
        for (int k = i + 1; k < n; ++k) {
            x[i] -= l[k * n + i] * x[k];
        }
        x[i] /= l[i * n + i];
    }
}

/* ------------------------------------------------------------ scenario */

static int collect(const hs_sample_t *s, void *vctx)
{
    log_t *L = vctx;
    if (s->missing || L->n >= MAX_SAMPLES) {
        return 0;
    }
    row_t *r = &L->rows[L->n++];
    r->t = s->t_s;
    r->href = s->href_nT;
    r->att = s->att_valid && L->use_att;
    for (int i = 0; i < 3; ++i) {
        r->b[i] = s->b_nT[i];
        r->u[i] = s->u_eff[i];
        r->h[i] = s->h_ref_nT[i];
        r->sig[i] = s->att_sigma_deg[i] * DEG_TO_RAD * L->sig_factor;
    }
    for (int i = 0; i < 4; ++i) {
        r->q[i] = s->q_log[i];
    }
    return 0;
}

static void generate(const char *preset, uint64_t seed, hs_scenario_t *sc, const char *att_error,
                     const char *att_error_max)
{
    assert_int_equal(scn_load_preset(preset, sc), 0);
    /* the sigma the log states (attitude_understated.scn: 0.2 of the drawn one) */
    g_log.sig_factor *= sc->att_sigma_factor;
    char v[32];
    snprintf(v, sizeof v, "%llu", (unsigned long long)seed);
    scn_set_ok(sc, "seed", v);
    if (att_error != NULL) {
        scn_set_ok(sc, "att_error", att_error);
        scn_set_ok(sc, "att_error_max", att_error_max);
    }
    g_log.n = 0;
    hs_truth_t tr;
    char err[512];
    assert_int_equal(hs_scenario_run(sc, collect, &g_log, &tr, err, sizeof err), 0);
}

static void config(magcal_config_t *c, const hs_scenario_t *sc, unsigned terms)
{
    assert_int_equal(magcal_config_default(c, MAGCAL_MODEL_18), MAGCAL_OK);
    for (int i = 0; i < 3; ++i) {
        c->sensor_noise_nT[i] = (magcal_real_t)sc->noise_nT[i];
    }
    /* the generator's reference field is the truth's, and its parameters
     * are constant: no reference error, no random walk */
    c->ref_sigma_nT = (magcal_real_t)0.0;
    c->bias_rw_nT_sqrt_s = (magcal_real_t)0.0;
    c->d_rw_sqrt_s = (magcal_real_t)0.0;
    c->k_rw_nT_sqrt_s = (magcal_real_t)0.0;
    c->aux.terms = (uint8_t)terms;
}

static void to_sample(const row_t *r, magcal_sample_t *s, magcal_attitude_t *a)
{
    memset(s, 0, sizeof(*s));
    s->t_us = (int64_t)llround(r->t * 1e6);
    for (int i = 0; i < 3; ++i) {
        s->b_nT[i] = (magcal_real_t)r->b[i];
        s->duty[i] = (magcal_real_t)r->u[i];
        a->att_sigma_rad[i] = (magcal_real_t)r->sig[i];
        a->href_vec_nT[i] = (magcal_real_t)r->h[i];
    }
    for (int i = 0; i < 4; ++i) {
        a->q[i] = (magcal_real_t)r->q[i];
    }
    s->href_nT = (magcal_real_t)r->href;
    s->temp_C = (magcal_real_t)NAN;
    s->aux[0] = s->aux[1] = (magcal_real_t)NAN;
}

/* Run the filter over the log: counts of vector and magnitude steps used,
 * the flags of the last step, and the RMS of the online vector residual
 * over the second half. */
typedef struct {
    long vec_used, mag_used;
    uint32_t last_flags;
    double online_rms;
} run_t;

static void run_filter(const magcal_config_t *c, run_t *out)
{
    assert_int_equal(magcal_init(&g_f, c), MAGCAL_OK);
    memset(out, 0, sizeof(*out));
    double sum2 = 0.0;
    long cnt = 0;
    for (long k = 0; k < g_log.n; ++k) {
        const row_t *r = &g_log.rows[k];
        magcal_sample_t s;
        magcal_attitude_t a;
        to_sample(r, &s, &a);
        magcal_result_t res;
        const magcal_status_t st = magcal_step_att(&g_f, &s, r->att ? &a : NULL, &res);
        if (st == MAGCAL_OK) {
            if ((res.flags & MAGCAL_FLAG_VECTOR) != 0u) {
                out->vec_used++;
            } else {
                out->mag_used++;
            }
        }
        if ((res.flags & MAGCAL_FLAG_VECTOR) != 0u && k > g_log.n / 2) {
            for (int i = 0; i < 3; ++i) {
                sum2 += (double)res.residual_vec_nT[i] * (double)res.residual_vec_nT[i];
            }
            cnt += 3;
        }
        out->last_flags = res.flags;
    }
    out->online_rms = cnt > 0 ? sqrt(sum2 / (double)cnt) : 0.0;
}

/* RMS per component of y - M A H over the samples with attitude. */
static double vector_rms(const par_t *p)
{
    double sum2 = 0.0;
    long cnt = 0;
    for (long k = 0; k < g_log.n; ++k) {
        const row_t *r = &g_log.rows[k];
        if (!r->att) {
            continue;
        }
        double y[3], w[3];
        corrected(p, r, y);
        predicted(p, r, w);
        for (int i = 0; i < 3; ++i) {
            sum2 += (y[i] - w[i]) * (y[i] - w[i]);
        }
        cnt += 3;
    }
    return sqrt(sum2 / (double)cnt);
}

/* The Cramer-Rao bound (one-sigma per parameter) of the vector model at
 * the truth over the samples with attitude, with the filter's prior:
 * FIM = diag(1 / sigma0^2) + sum J^T R^-1 J. */
static void crb(const par_t *t, const magcal_config_t *c, double bound[NP])
{
    static double fim[NP * NP];
    memset(fim, 0, sizeof fim);
    for (int k = 0; k < NP; ++k) {
        const double s0 = (k < 3)    ? (double)c->init_bias_sigma_nT
                          : (k < 9)  ? (double)c->init_d_sigma
                          : (k < FM) ? (double)c->init_k_sigma_nT
                                     : (double)c->aux.init_misalign_sigma_rad;
        fim[k * NP + k] = 1.0 / (s0 * s0);
    }
    for (long n = 0; n < g_log.n; ++n) {
        const row_t *r = &g_log.rows[n];
        if (!r->att) {
            continue;
        }
        double J[3][NP], R[3][3], Ri[3][3];
        jacobian(t, r, J);
        noise_cov(t, r, (double)c->sensor_noise_nT[0], R);
        double l[9];
        memcpy(l, R, sizeof l);
        assert_true(chol(l, 3));
        for (int j = 0; j < 3; ++j) {
            double e[3] = {0, 0, 0};
            e[j] = 1.0;
            chol_solve(l, 3, e);
            for (int i = 0; i < 3; ++i) {
                Ri[i][j] = e[i];
            }
        }
        for (int a = 0; a < NP; ++a) {
            double ra[3];
            for (int i = 0; i < 3; ++i) {
                ra[i] = Ri[i][0] * J[0][a] + Ri[i][1] * J[1][a] + Ri[i][2] * J[2][a];
            }
            for (int b = 0; b < NP; ++b) {
                fim[a * NP + b] += J[0][b] * ra[0] + J[1][b] * ra[1] + J[2][b] * ra[2];
            }
        }
    }
    assert_true(chol(fim, NP));
    for (int k = 0; k < NP; ++k) {
        double e[NP] = {0};
        e[k] = 1.0;
        chol_solve(fim, NP, e);
        bound[k] = sqrt(e[k]);
    }
}

static const char *par_name(int k)
{
    static const char *names[NP] = {"b_x", "b_y", "b_z", "D11", "D22", "D33", "D12", "D13", "D23", "K11", "K12",
                                    "K13", "K21", "K22", "K23", "K31", "K32", "K33", "m_x", "m_y", "m_z"};
    return names[k];
}

/* Worst |error| / sigma of the final estimate (printed). */
static double worst_z(const par_t *t, par_t *e, par_t *sd, const double *bound)
{
    magcal_estimate_t est;
    assert_int_equal(magcal_get_estimate(&g_f, &est), MAGCAL_OK);
    est_par(&est, e, sd);
    double worst = 0.0;
    for (int k = 0; k < NP; ++k) {
        const double z = (e->p[k] - t->p[k]) / sd->p[k];
        if (bound != NULL) {
            printf("  %-4s %+14.7g +/- %-10.4g truth %+14.7g  (%+.2f sigma, sigma/CRB %.3f)\n", par_name(k), e->p[k],
                   sd->p[k], t->p[k], z, sd->p[k] / bound[k]);
        }
        worst = fmax(worst, fabs(z));
    }
    return worst;
}

/* Eigenvalues of I + D within [lo, hi]: I + D - lo I and hi I - I - D
 * positive definite. */
static int ipd_within(const magcal_estimate_t *e, double lo, double hi)
{
    for (int pass = 0; pass < 2; ++pass) {
        const double sg = pass == 0 ? 1.0 : -1.0, off = pass == 0 ? 1.0 - lo : hi - 1.0;
        const double *d = NULL;
        double dd[6];
        for (int i = 0; i < 6; ++i) {
            dd[i] = (double)e->D[i];
        }
        d = dd;
        double m[9] = {off + sg * d[0], sg * d[3], sg * d[4], sg * d[3],      off + sg * d[1],
                       sg * d[5],       sg * d[4], sg * d[5], off + sg * d[2]};
        if (!chol(m, 3)) {
            return 0;
        }
    }
    return 1;
}

/* ---------------------------------------------------------------- tests */

static void test_attitude_preset(void **state)
{
    (void)state;
    static hs_scenario_t sc;
    for (uint64_t seed = 1u; seed <= 3u; ++seed) {
        g_log.sig_factor = 1.0;
        g_log.use_att = 1;
        generate("attitude", seed, &sc, NULL, NULL);
        magcal_config_t c;
        config(&c, &sc, MAGCAL_TERM_MISALIGN);
        run_t run;
        run_filter(&c, &run);
        par_t t, e, sd;
        truth_par(&sc, &t);
        double bound[NP];
        crb(&t, &c, bound);
        printf("attitude seed %llu: %ld vector steps used of %ld\n", (unsigned long long)seed, run.vec_used, g_log.n);
        const double wz = worst_z(&t, &e, &sd, bound);
        const double floor_rms = vector_rms(&t), fit_rms = vector_rms(&e);
        printf("  worst %.2f sigma; vector residual %.2f nT (final estimate), floor %.2f nT, ratio %.4f; online "
               "(second half) %.2f nT\n",
               wz, fit_rms, floor_rms, fit_rms / floor_rms, run.online_rms);
        assert_true(run.vec_used > g_log.n * 99 / 100);
        assert_true(wz < SIGMA_LIMIT);
        for (int k = FM; k < NP; ++k) {
            assert_true(sd.p[k] < CRB_RATIO_MAX * bound[k]);
            assert_true(sd.p[k] > CRB_RATIO_MIN * bound[k]);
        }
        assert_true(fit_rms < FLOOR_RATIO_MAX * floor_rms);
        magcal_estimate_t est;
        assert_int_equal(magcal_get_estimate(&g_f, &est), MAGCAL_OK);
        assert_true((est.determined & MAGCAL_TERM_MISALIGN) != 0u);
        assert_int_equal(est.converged, 1);
    }
}

/* The ANEES interval: mean of N chi-square(NP) draws, 95 % two-sided, by
 * the Wilson-Hilferty approximation of chi-square(N NP) / N. */
static void anees_interval(int seeds, double *lo, double *hi)
{
    const double k = (double)seeds * NP, z = 1.959964;
    const double a = 2.0 / (9.0 * k);
    *lo = k * pow(1.0 - a - z * sqrt(a), 3.0) / (double)seeds;
    *hi = k * pow(1.0 - a + z * sqrt(a), 3.0) / (double)seeds;
}

static void test_outage_preset(void **state)
{
    (void)state;
    static hs_scenario_t sc;
    const char *env = getenv("MAGCAL_ATTITUDE_SEEDS");
#ifdef MAGCAL_TEST_ON_TARGET
    int seeds = 2;
#else
    int seeds = 10;
#endif
    if (env != NULL && atoi(env) > 0) {
        seeds = atoi(env);
    }
    double sum_nees = 0.0;
    for (int s = 1; s <= seeds; ++s) {
        g_log.sig_factor = 1.0;
        g_log.use_att = 1;
        generate("attitude_outage", (uint64_t)s, &sc, NULL, NULL);
        magcal_config_t c;
        config(&c, &sc, MAGCAL_TERM_MISALIGN);
        run_t run;
        run_filter(&c, &run);
        par_t t, e, sd;
        truth_par(&sc, &t);
        const double wz = worst_z(&t, &e, &sd, NULL);
        static magcal_real_t cov[NP * NP];
        assert_int_equal(magcal_get_covariance(&g_f, cov, NP * NP), MAGCAL_OK);
        double p[NP * NP], err[NP];
        for (int i = 0; i < NP * NP; ++i) {
            p[i] = (double)cov[i];
        }
        for (int i = 0; i < NP; ++i) {
            err[i] = e.p[i] - t.p[i];
        }
        double x[NP];
        memcpy(x, err, sizeof x);
        assert_true(chol(p, NP));
        chol_solve(p, NP, x);
        double nees = 0.0;
        for (int i = 0; i < NP; ++i) {
            nees += err[i] * x[i];
        }
        sum_nees += nees;
        magcal_estimate_t est;
        assert_int_equal(magcal_get_estimate(&g_f, &est), MAGCAL_OK);
        printf("attitude_outage seed %d: %ld vector, %ld magnitude steps used; worst %.2f sigma; NEES %.2f; "
               "converged %d\n",
               s, run.vec_used, run.mag_used, wz, nees, est.converged);
        assert_true(run.mag_used > 4000 && run.vec_used > 4000);
        assert_int_equal(est.converged, 1);
        assert_true((est.determined & MAGCAL_TERM_MISALIGN) != 0u);
    }
    double lo, hi;
    anees_interval(seeds, &lo, &hi);
    const double anees = sum_nees / (double)seeds;
    printf("attitude_outage: ANEES %.2f over %d seeds (%d states), 95 %% interval [%.2f, %.2f]\n", anees, seeds, NP, lo,
           hi);
    assert_true(anees > lo && anees < hi);
}

/* The understated attitude sigma: a variant of attitude.scn with an
 * attitude error of 0.2..0.4 deg (70-350 nT across a 20,000-50,000 nT
 * field, against 100 nT of sensor noise: the attitude has to matter for
 * any check to see it; with the preset's 0.01..0.05 deg it adds at most
 * 18 % to the across-field variance even when stated right). */
static void test_understated(void **state)
{
    (void)state;
    static hs_scenario_t sc;
    const double factors[2] = {1.0, 0.2};
    for (int f = 0; f < 2; ++f) {
        g_log.sig_factor = factors[f];
        g_log.use_att = 1;
        generate("attitude", 1u, &sc, "0.2", "0.4");
        magcal_config_t c;
        config(&c, &sc, MAGCAL_TERM_MISALIGN);
        run_t run;
        run_filter(&c, &run);
        magcal_adapt_info_t ai;
        assert_int_equal(magcal_get_adapt(&g_f, &ai), MAGCAL_OK);
        magcal_estimate_t est;
        assert_int_equal(magcal_get_estimate(&g_f, &est), MAGCAL_OK);
        printf("attitude 0.2..0.4 deg, stated x%.1f: attitude fit %.3f, noise scale %.3f, mismatch 0x%x, flags 0x%x\n",
               factors[f], (double)ai.attitude_fit, (double)ai.noise_scale, (unsigned)ai.mismatch,
               (unsigned)run.last_flags);
        assert_true(ipd_within(&est, 0.5, 2.0));
        if (f == 0) {
            assert_true((ai.mismatch & MAGCAL_MISFIT_ATTITUDE) == 0u);
            assert_true((run.last_flags & MAGCAL_FLAG_MODEL_MISMATCH) == 0u);
        } else {
            assert_true((ai.mismatch & MAGCAL_MISFIT_ATTITUDE) != 0u);
            assert_true((run.last_flags & MAGCAL_FLAG_MODEL_MISMATCH) != 0u);
            assert_int_equal(est.converged, 0);
        }
    }
}

/* What the attitude variance test says after a run. */
typedef struct {
    int flagged;     /* MAGCAL_MISFIT_ATTITUDE after the last sample */
    int ever;        /* ... after any sample */
    int physical;    /* eigenvalues of I + D within [0.5, 2] */
    int converged;   /* magcal_get_estimate's claim */
    double ratio, z; /* attitude_var_ratio, attitude_var_z */
    double resid;    /* vector residual of the final estimate over the floor */
} att_verdict_t;

static void att_verdict(const char *preset, uint64_t seed, att_verdict_t *v)
{
    static hs_scenario_t sc;
    g_log.sig_factor = 1.0;
    g_log.use_att = 1;
    generate(preset, seed, &sc, NULL, NULL);
    magcal_config_t c;
    config(&c, &sc, MAGCAL_TERM_MISALIGN);
    assert_int_equal(magcal_init(&g_f, &c), MAGCAL_OK);
    v->ever = 0;
    for (long k = 0; k < g_log.n; ++k) {
        const row_t *r = &g_log.rows[k];
        magcal_sample_t s;
        magcal_attitude_t a;
        to_sample(r, &s, &a);
        magcal_result_t res;
        (void)magcal_step_att(&g_f, &s, r->att ? &a : NULL, &res);
        v->ever = v->ever || (g_f.ad.mismatch & MAGCAL_MISFIT_ATTITUDE) != 0u;
    }
    magcal_adapt_info_t ai;
    assert_int_equal(magcal_get_adapt(&g_f, &ai), MAGCAL_OK);
    magcal_estimate_t est;
    assert_int_equal(magcal_get_estimate(&g_f, &est), MAGCAL_OK);
    par_t t, e, sd;
    truth_par(&sc, &t);
    est_par(&est, &e, &sd);
    v->flagged = (ai.mismatch & MAGCAL_MISFIT_ATTITUDE) != 0u;
    v->physical = ipd_within(&est, 0.5, 2.0);
    v->converged = est.converged;
    v->ratio = (double)ai.attitude_var_ratio;
    v->z = (double)ai.attitude_var_z;
    v->resid = vector_rms(&e) / vector_rms(&t);
    printf("%s seed %llu: attitude variance %.2f x stated (z %.2f), attitude_fit %.3f; flagged %d (ever %d), "
           "converged %d, physical %d, vector residual %.4f x floor\n",
           preset, (unsigned long long)seed, v->ratio, v->z, (double)ai.attitude_fit, v->flagged, v->ever, v->converged,
           v->physical, v->resid);
    assert_true(v->physical);
    assert_true(v->resid < FLOOR_RATIO_MAX);
    assert_true(!v->flagged || !v->converged);
}

/* The attitude sigma understated 5x on the log (attitude error
 * 0.01-0.05 deg, 100 nT of noise: a 3-18 % excess of the across-field
 * variance, which only the whole run resolves). */
static void test_understated_preset(void **state)
{
    (void)state;
    const char *env = getenv("MAGCAL_ATT_TEST_SEEDS");
    int seeds = 5;
    if (env != NULL && atoi(env) > 0) {
        seeds = atoi(env);
    }
    int det = 0, fa = 0, fa_ever = 0, fa_out = 0, fa_out_ever = 0;
    for (int s = 1; s <= seeds; ++s) {
        att_verdict_t v;
        att_verdict("attitude_understated", (uint64_t)s, &v);
        det += v.flagged;
        att_verdict("attitude", (uint64_t)s, &v);
        fa += v.flagged;
        fa_ever += v.ever;
        att_verdict("attitude_outage", (uint64_t)s, &v);
        fa_out += v.flagged;
        fa_out_ever += v.ever;
    }
    printf("attitude variance test over %d seeds: understated 5x flagged %d; stated right: attitude %d (ever %d), "
           "attitude_outage %d (ever %d)\n",
           seeds, det, fa, fa_ever, fa_out, fa_out_ever);
    /* 26 of seeds 1-30 (docs/attitude.md); the z of seed 1 is at the threshold */
    assert_true(det * 5 >= seeds * 3);
    assert_true(fa <= seeds / 10 && fa_out <= seeds / 10);
}

/* A log that states a perfect attitude (sigma 0) and a per-sample
 * reference sigma: the variance test has no information (g = 0) and says
 * nothing, attitude_var_ratio and attitude_var_z stay 0. */
static void test_attitude_var_no_information(void **state)
{
    (void)state;
    static hs_scenario_t sc;
    g_log.sig_factor = 0.0;
    g_log.use_att = 1;
    generate("attitude", 6u, &sc, NULL, NULL);
    g_log.n = 3000;
    magcal_config_t c;
    config(&c, &sc, MAGCAL_TERM_MISALIGN);
    assert_int_equal(magcal_init(&g_f, &c), MAGCAL_OK);
    long vec = 0;
    for (long k = 0; k < g_log.n; ++k) {
        magcal_sample_t s;
        magcal_attitude_t a;
        to_sample(&g_log.rows[k], &s, &a);
        s.href_sigma_nT = (magcal_real_t)1.0;
        magcal_result_t r;
        vec += magcal_step_att(&g_f, &s, &a, &r) == MAGCAL_OK && (r.flags & MAGCAL_FLAG_VECTOR) != 0u;
    }
    magcal_adapt_info_t ai;
    assert_int_equal(magcal_get_adapt(&g_f, &ai), MAGCAL_OK);
    printf("stated sigma 0: %ld vector steps, converged %u, attitude_var_ratio %g, z %g\n", vec,
           (unsigned)g_f.track.converged, (double)ai.attitude_var_ratio, (double)ai.attitude_var_z);
    assert_true(vec > 2000);
    assert_true(g_f.track.converged != 0u);
    assert_true(ai.attitude_var_ratio == (magcal_real_t)0.0 && ai.attitude_var_z == (magcal_real_t)0.0);
}

/* One vector update against the dense reference: from a loaded
 * calibration with a full covariance, the first sample (no process noise),
 * the adaptation off (noise_window 0). */
static void test_reference_update(void **state)
{
    (void)state;
    static hs_scenario_t sc;
    g_log.sig_factor = 1.0;
    g_log.use_att = 1;
    generate("attitude", 7u, &sc, NULL, NULL);
    magcal_config_t c;
    config(&c, &sc, MAGCAL_TERM_MISALIGN);
    c.noise_window = 0u;
    assert_int_equal(magcal_init(&g_f, &c), MAGCAL_OK);
    par_t t;
    truth_par(&sc, &t);
    /* a start off the truth, with correlations */
    magcal_calibration_t cal;
    memset(&cal, 0, sizeof cal);
    par_t x0 = t;
    for (int k = 0; k < NP; ++k) {
        x0.p[k] += (k < 3) ? 150.0 : (k < 9) ? 2e-3 : (k < FM) ? 200.0 : 3e-3;
    }
    static double p0[NP * NP];
    for (int i = 0; i < NP; ++i) {
        const double s = (i < 3) ? 300.0 : (i < 9) ? 4e-3 : (i < FM) ? 400.0 : 6e-3;
        for (int j = 0; j < NP; ++j) {
            const double sj = (j < 3) ? 300.0 : (j < 9) ? 4e-3 : (j < FM) ? 400.0 : 6e-3;
            p0[i * NP + j] = (i == j) ? s * s : 0.1 * s * sj * cos((double)(i + 2 * j));
        }
    }
    for (int i = 0; i < NP; ++i) {
        for (int j = 0; j < i; ++j) {
            p0[j * NP + i] = p0[i * NP + j];
        }
    }
    for (int i = 0; i < 3; ++i) {
        cal.bias_nT[i] = (magcal_real_t)x0.p[i];
        cal.misalign_rad[i] = (magcal_real_t)x0.p[FM + i];
        for (int j = 0; j < 3; ++j) {
            cal.K_nT[i][j] = (magcal_real_t)x0.p[9 + 3 * i + j];
        }
    }
    for (int i = 0; i < 6; ++i) {
        cal.D[i] = (magcal_real_t)x0.p[3 + i];
    }
    static magcal_real_t cov[NP * NP];
    for (int i = 0; i < NP * NP; ++i) {
        cov[i] = (magcal_real_t)p0[i];
    }
    assert_int_equal(magcal_load_covariance(&g_f, &cal, cov, NP * NP), MAGCAL_OK);
    /* the state as the filter holds it (rounded in float32) */
    magcal_estimate_t e0;
    assert_int_equal(magcal_get_estimate(&g_f, &e0), MAGCAL_OK);
    par_t xs, sd;
    est_par(&e0, &xs, &sd);
    assert_int_equal(magcal_get_covariance(&g_f, cov, NP * NP), MAGCAL_OK);
    for (int i = 0; i < NP * NP; ++i) {
        p0[i] = (double)cov[i];
    }
    const row_t *r = &g_log.rows[0];
    magcal_sample_t s;
    magcal_attitude_t a;
    to_sample(r, &s, &a);
    magcal_result_t res;
    assert_int_equal(magcal_step_att(&g_f, &s, &a, &res), MAGCAL_OK);
    assert_true((res.flags & MAGCAL_FLAG_VECTOR) != 0u);
    assert_true((res.flags & MAGCAL_FLAG_STEP_SHORTENED) == 0u);
    /* the reference: nu = M A H - y, S = J P J^T + R, K = P J^T S^-1 */
    row_t rr = *r;
    for (int i = 0; i < 3; ++i) {
        rr.b[i] = (double)s.b_nT[i];
        rr.u[i] = (double)s.duty[i];
        rr.h[i] = (double)a.href_vec_nT[i];
        rr.sig[i] = (double)a.att_sigma_rad[i];
    }
    for (int i = 0; i < 4; ++i) {
        rr.q[i] = (double)a.q[i];
    }
    double J[3][NP], R[3][3], y[3], w[3], nu[3];
    jacobian(&xs, &rr, J);
    noise_cov(&xs, &rr, (double)c.sensor_noise_nT[0], R);
    corrected(&xs, &rr, y);
    predicted(&xs, &rr, w);
    for (int i = 0; i < 3; ++i) {
        nu[i] = w[i] - y[i];
    }
    static double pjt[NP][3];
    for (int i = 0; i < NP; ++i) {
        for (int cc = 0; cc < 3; ++cc) {
            pjt[i][cc] = 0.0;
            for (int j = 0; j < NP; ++j) {
                pjt[i][cc] += p0[i * NP + j] * J[cc][j];
            }
        }
    }
    double sm[9];
    for (int a1 = 0; a1 < 3; ++a1) {
        for (int b1 = 0; b1 < 3; ++b1) {
            sm[a1 * 3 + b1] = R[a1][b1];
            for (int i = 0; i < NP; ++i) {
                sm[a1 * 3 + b1] += J[a1][i] * pjt[i][b1];
            }
        }
    }
    assert_true(chol(sm, 3));
    double z[3];
    memcpy(z, nu, sizeof z);
    chol_solve(sm, 3, z);
    magcal_estimate_t e1;
    assert_int_equal(magcal_get_estimate(&g_f, &e1), MAGCAL_OK);
    par_t x1, sd1;
    est_par(&e1, &x1, &sd1);
    assert_int_equal(magcal_get_covariance(&g_f, cov, NP * NP), MAGCAL_OK);
    double worst_x = 0.0, worst_p = 0.0;
    for (int i = 0; i < NP; ++i) {
        const double want = xs.p[i] + pjt[i][0] * z[0] + pjt[i][1] * z[1] + pjt[i][2] * z[2];
        worst_x = fmax(worst_x, fabs((x1.p[i] - want) / sqrt(p0[i * NP + i])));
        for (int j = 0; j <= i; ++j) {
            double kj[3] = {pjt[j][0], pjt[j][1], pjt[j][2]};
            chol_solve(sm, 3, kj);
            const double pw = p0[i * NP + j] - (pjt[i][0] * kj[0] + pjt[i][1] * kj[1] + pjt[i][2] * kj[2]);
            worst_p = fmax(worst_p, fabs((double)cov[i * NP + j] - pw) / sqrt(p0[i * NP + i] * p0[j * NP + j]));
        }
    }
    double nis3 = nu[0] * z[0] + nu[1] * z[1] + nu[2] * z[2];
    printf("reference update: state %.3g, covariance %.3g (relative to the prior sigmas), nis %.6g vs %.6g\n", worst_x,
           worst_p, (double)res.nis, nis3 / 3.0);
    assert_true(worst_x < REF_TOL);
    assert_true(worst_p < REF_TOL);
    assert_true(fabs((double)res.nis - nis3 / 3.0) < REF_TOL * (1.0 + nis3));
}

/* Without MAGCAL_TERM_MISALIGN the attitude is not read: the same bytes
 * as magcal_step. With it but no attitude, the misalignment keeps its
 * prior and is not determined. */
static void test_magnitude_unchanged(void **state)
{
    (void)state;
    static hs_scenario_t sc;
    static magcal_filter_t other;
    g_log.sig_factor = 1.0;
    g_log.use_att = 1;
    generate("attitude", 2u, &sc, NULL, NULL);
    magcal_config_t c;
    config(&c, &sc, 0u);
    assert_int_equal(magcal_init(&g_f, &c), MAGCAL_OK);
    assert_int_equal(magcal_init(&other, &c), MAGCAL_OK);
    for (long k = 0; k < g_log.n; k += 2) {
        magcal_sample_t s;
        magcal_attitude_t a;
        to_sample(&g_log.rows[k], &s, &a);
        magcal_result_t r1, r2;
        const magcal_status_t s1 = magcal_step_att(&g_f, &s, &a, &r1);
        const magcal_status_t s2 = magcal_step(&other, &s, &r2);
        assert_int_equal(s1, s2);
        assert_memory_equal(&r1, &r2, sizeof r1);
    }
    assert_memory_equal(&g_f, &other, sizeof g_f);
    /* the misalignment states without any attitude */
    config(&c, &sc, MAGCAL_TERM_MISALIGN);
    g_log.use_att = 0;
    generate("attitude", 2u, &sc, NULL, NULL);
    run_t run;
    run_filter(&c, &run);
    magcal_estimate_t est;
    assert_int_equal(magcal_get_estimate(&g_f, &est), MAGCAL_OK);
    printf("no attitude: %ld magnitude steps; misalignment (%g %g %g) +/- (%g %g %g) rad, determined 0x%x\n",
           run.mag_used, (double)est.misalign_rad[0], (double)est.misalign_rad[1], (double)est.misalign_rad[2],
           (double)est.misalign_sigma_rad[0], (double)est.misalign_sigma_rad[1], (double)est.misalign_sigma_rad[2],
           (unsigned)est.determined);
    assert_int_equal(run.vec_used, 0);
    assert_true((est.determined & MAGCAL_TERM_MISALIGN) == 0u);
    for (int i = 0; i < 3; ++i) {
        assert_true(fabs((double)est.misalign_rad[i]) < 1e-6);
        /* the prior, up to the covariance's scaling by the learnt noise
         * scale (applied to every state) */
        assert_true((double)est.misalign_sigma_rad[i] > 0.9 * (double)c.aux.init_misalign_sigma_rad);
        assert_true((double)est.misalign_sigma_rad[i] < 1.2 * (double)c.aux.init_misalign_sigma_rad);
    }
}

static void test_bad_attitude(void **state)
{
    (void)state;
    static hs_scenario_t sc;
    g_log.sig_factor = 1.0;
    g_log.use_att = 1;
    generate("attitude", 3u, &sc, NULL, NULL);
    magcal_config_t c;
    config(&c, &sc, MAGCAL_TERM_MISALIGN);
    assert_int_equal(magcal_init(&g_f, &c), MAGCAL_OK);
    for (int kind = 0; kind < 9; ++kind) {
        magcal_sample_t s;
        magcal_attitude_t a;
        to_sample(&g_log.rows[kind], &s, &a);
        switch (kind) {
        case 0: a.q[2] = (magcal_real_t)NAN; break;
        case 1: a.q[0] *= (magcal_real_t)1.01; break;
        case 2: a.att_sigma_rad[1] = (magcal_real_t)-1e-4; break;
        case 3: a.att_sigma_rad[2] = (magcal_real_t)0.2; break;
        case 4: a.href_vec_nT[0] = (magcal_real_t)INFINITY; break;
        case 5:
            for (int i = 0; i < 3; ++i) {
                a.href_vec_nT[i] *= (magcal_real_t)0.01;
            }
            break;
        case 7:
            a.q[0] *= (magcal_real_t)0.99, a.q[1] *= (magcal_real_t)0.99, a.q[2] *= (magcal_real_t)0.99,
                a.q[3] *= (magcal_real_t)0.99;
            break;
        case 8:
            /* each component within href_max_nT, the magnitude beyond it */
            a.href_vec_nT[0] = (magcal_real_t)90000.0;
            a.href_vec_nT[1] = (magcal_real_t)-90000.0;
            a.href_vec_nT[2] = (magcal_real_t)0.0;
            break;
        default:
            for (int i = 0; i < 3; ++i) {
                a.href_vec_nT[i] *= (magcal_real_t)100.0;
            }
            break;
        }
        magcal_result_t r;
        assert_int_equal(magcal_step_att(&g_f, &s, &a, &r), MAGCAL_REJ_ATTITUDE);
        assert_true((r.flags & (MAGCAL_FLAG_VECTOR | MAGCAL_FLAG_CAL_VALID)) == 0u);
    }
    magcal_counters_t cnt;
    assert_int_equal(magcal_get_counters(&g_f, &cnt), MAGCAL_OK);
    assert_int_equal(cnt.rejected[magcal_reject_index(MAGCAL_REJ_ATTITUDE)], 9);
    assert_int_equal(cnt.used, 0);
    assert_string_equal(magcal_status_str(MAGCAL_REJ_ATTITUDE), "MAGCAL_REJ_ATTITUDE");
    assert_string_equal(magcal_flag_str(MAGCAL_FLAG_VECTOR), "MAGCAL_FLAG_VECTOR");
    /* the bounds: a misalignment beyond max_misalign_rad is refused by load */
    magcal_calibration_t cal;
    memset(&cal, 0, sizeof cal);
    cal.misalign_rad[1] = (magcal_real_t)0.3;
    assert_int_equal(magcal_load(&g_f, &cal, 100, (magcal_real_t)0.01, 100), MAGCAL_ERR_LOAD_VALUE);
    /* bad misalignment settings */
    magcal_config_t bad = c;
    bad.aux.max_misalign_rad = (magcal_real_t)0.6;
    assert_int_equal(magcal_init(&g_f, &bad), MAGCAL_ERR_CFG_TERMS);
    bad = c;
    bad.aux.init_misalign_sigma_rad = (magcal_real_t)0.0;
    assert_int_equal(magcal_init(&g_f, &bad), MAGCAL_ERR_CFG_TERMS);
    bad = c;
    bad.aux.misalign_rw = (magcal_real_t)0.01;
    assert_int_equal(magcal_init(&g_f, &bad), MAGCAL_ERR_CFG_TERMS);
    bad = c;
    bad.aux.init_misalign_rad[0] = (magcal_real_t)NAN;
    assert_int_equal(magcal_init(&g_f, &bad), MAGCAL_ERR_CFG_TERMS);
    bad = c;
    bad.aux.init_misalign_rad[0] = (magcal_real_t)0.25;
    assert_int_equal(magcal_init(&g_f, &bad), MAGCAL_ERR_CFG_TERMS);
    /* the magnitude batch cannot estimate the misalignment */
    static magcal_batch_t batch;
    assert_int_equal(magcal_batch_init(&batch, &c, NULL), MAGCAL_ERR_CFG_TERMS);
    /* input terms without the misalignment: the attitude is not read */
    magcal_config_t c1 = c;
    c1.aux.terms = (uint8_t)MAGCAL_TERM_AUX1;
    assert_int_equal(magcal_init(&g_f, &c1), MAGCAL_OK);
    magcal_sample_t s;
    magcal_attitude_t a;
    to_sample(&g_log.rows[0], &s, &a);
    s.aux[0] = (magcal_real_t)0.5;
    a.q[0] = (magcal_real_t)NAN;
    magcal_result_t r;
    assert_int_equal(magcal_step_att(&g_f, &s, &a, &r), MAGCAL_OK);
    assert_true((r.flags & MAGCAL_FLAG_VECTOR) == 0u);
}

/* Save after vector steps, restore into a new filter: the same estimate
 * and covariance; the misalignment goes with them. */
static void test_save_restore(void **state)
{
    (void)state;
    static hs_scenario_t sc;
    static magcal_filter_t other;
    static uint8_t buf[8192];
    g_log.sig_factor = 1.0;
    g_log.use_att = 1;
    generate("attitude", 4u, &sc, NULL, NULL);
    g_log.n = 3000;
    magcal_config_t c;
    config(&c, &sc, MAGCAL_TERM_MISALIGN);
    run_t run;
    run_filter(&c, &run);
    uint32_t len = 0u;
    assert_int_equal(magcal_save(&g_f, buf, sizeof buf, &len), MAGCAL_OK);
    assert_int_equal(len, magcal_save_size(&g_f));
    assert_int_equal(magcal_init(&other, &c), MAGCAL_OK);
    assert_int_equal(magcal_restore(&other, buf, len), MAGCAL_OK);
    magcal_estimate_t e1, e2;
    assert_int_equal(magcal_get_estimate(&g_f, &e1), MAGCAL_OK);
    assert_int_equal(magcal_get_estimate(&other, &e2), MAGCAL_OK);
    assert_memory_equal(e1.misalign_rad, e2.misalign_rad, sizeof e1.misalign_rad);
    assert_memory_equal(e1.misalign_sigma_rad, e2.misalign_sigma_rad, sizeof e1.misalign_sigma_rad);
    assert_memory_equal(e1.D, e2.D, sizeof e1.D);
    assert_true(fabs((double)e1.misalign_rad[0] - sc.misalign_deg[0] * DEG_TO_RAD) < 0.01);
    /* a filter without the misalignment refuses the buffer (other meaning) */
    magcal_config_t c0;
    config(&c0, &sc, 0u);
    assert_int_equal(magcal_init(&other, &c0), MAGCAL_OK);
    assert_true(magcal_restore(&other, buf, len) != MAGCAL_OK);
    /* an old buffer (no misalignment) restores into a filter with it: the
     * saved states as they were, the misalignment at its prior */
    g_log.use_att = 0;
    generate("attitude", 4u, &sc, NULL, NULL);
    g_log.n = 3000;
    run_filter(&c0, &run);
    assert_int_equal(magcal_save(&g_f, buf, sizeof buf, &len), MAGCAL_OK);
    assert_int_equal(magcal_init(&other, &c), MAGCAL_OK);
    assert_int_equal(magcal_restore(&other, buf, len), MAGCAL_OK);
    assert_int_equal(magcal_get_estimate(&g_f, &e1), MAGCAL_OK);
    assert_int_equal(magcal_get_estimate(&other, &e2), MAGCAL_OK);
    assert_memory_equal(e1.bias_nT, e2.bias_nT, sizeof e1.bias_nT);
    assert_memory_equal(e1.bias_sigma_nT, e2.bias_sigma_nT, sizeof e1.bias_sigma_nT);
    assert_memory_equal(e1.K_nT, e2.K_nT, sizeof e1.K_nT);
    for (int i = 0; i < 3; ++i) {
        assert_true(e2.misalign_rad[i] == c.aux.init_misalign_rad[i]);
        assert_true(fabs((double)e2.misalign_sigma_rad[i] - (double)c.aux.init_misalign_sigma_rad) <
                    1e-6 * (double)c.aux.init_misalign_sigma_rad);
    }
    /* and with another term set besides, the model byte decides first */
    magcal_config_t c1 = c;
    c1.aux.terms = (uint8_t)(MAGCAL_TERM_MISALIGN | MAGCAL_TERM_AUX1);
    assert_int_equal(magcal_init(&other, &c1), MAGCAL_OK);
    assert_int_equal(magcal_restore(&other, buf, len), MAGCAL_ERR_PERSIST_MODEL);
}

/* A bound tighter than the truth (|m_x| <= 0.02 rad against 0.026): the
 * vector updates are shortened or refused at the bound and the estimate
 * stays inside it; an attitude 20 deg off is an outlier. */
static void test_bounds_and_gate(void **state)
{
    (void)state;
    static hs_scenario_t sc;
    g_log.sig_factor = 1.0;
    g_log.use_att = 1;
    generate("attitude", 5u, &sc, NULL, NULL);
    g_log.n = 2000;
    magcal_config_t c;
    config(&c, &sc, MAGCAL_TERM_MISALIGN);
    c.aux.max_misalign_rad = (magcal_real_t)0.02;
    assert_int_equal(magcal_init(&g_f, &c), MAGCAL_OK);
    long shortened = 0, bounds = 0;
    for (long k = 0; k < g_log.n; ++k) {
        magcal_sample_t s;
        magcal_attitude_t a;
        to_sample(&g_log.rows[k], &s, &a);
        magcal_result_t r;
        const magcal_status_t st = magcal_step_att(&g_f, &s, &a, &r);
        shortened += (r.flags & MAGCAL_FLAG_STEP_SHORTENED) != 0u;
        bounds += st == MAGCAL_REJ_BOUNDS;
    }
    magcal_estimate_t est;
    assert_int_equal(magcal_get_estimate(&g_f, &est), MAGCAL_OK);
    printf("bound 0.02 rad: %ld steps shortened, %ld refused at the bound; m_x %.5f\n", shortened, bounds,
           (double)est.misalign_rad[0]);
    assert_true(shortened > 0 && bounds > 0);
    assert_true(fabs((double)est.misalign_rad[0]) <= 0.02);
    /* a 20 deg attitude error: gated */
    magcal_sample_t s;
    magcal_attitude_t a;
    to_sample(&g_log.rows[g_log.n - 1], &s, &a);
    s.t_us += 1000000;
    s.href_sigma_nT = (magcal_real_t)100.0; /* the per-sample reference sigma */
    const double h = 0.5 * 20.0 * DEG_TO_RAD;
    const double q[4] = {(double)a.q[0], (double)a.q[1], (double)a.q[2], (double)a.q[3]};
    const double e[4] = {cos(h), sin(h), 0.0, 0.0};
    /* q' = e * q (Hamilton) */
    a.q[0] = (magcal_real_t)(e[0] * q[0] - e[1] * q[1]);
    a.q[1] = (magcal_real_t)(e[0] * q[1] + e[1] * q[0]);
    a.q[2] = (magcal_real_t)(e[0] * q[2] - e[1] * q[3]);
    a.q[3] = (magcal_real_t)(e[0] * q[3] + e[1] * q[2]);
    magcal_result_t r;
    assert_int_equal(magcal_step_att(&g_f, &s, &a, &r), MAGCAL_REJ_OUTLIER);
    assert_true((r.flags & MAGCAL_FLAG_VECTOR) != 0u);
    assert_true(r.nis > (magcal_real_t)10.0);
    /* the bound itself must be positive */
    magcal_config_t bad = c;
    bad.aux.max_misalign_rad = (magcal_real_t)0.0;
    assert_int_equal(magcal_init(&g_f, &bad), MAGCAL_ERR_CFG_TERMS);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_reference_update),    cmocka_unit_test(test_bad_attitude),
        cmocka_unit_test(test_magnitude_unchanged), cmocka_unit_test(test_save_restore),
        cmocka_unit_test(test_attitude_preset),     cmocka_unit_test(test_understated),
        cmocka_unit_test(test_outage_preset),       cmocka_unit_test(test_bounds_and_gate),
        cmocka_unit_test(test_understated_preset),  cmocka_unit_test(test_attitude_var_no_information),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
