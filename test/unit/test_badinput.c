/* SPDX-License-Identifier: Apache-2.0 */
/* Every bad input, bad configuration and call error of the filter API
 * (include/magcal/magcal.h), in the manner of NASA OSAL's coverage tests:
 * every status code the header lists is produced by some test here (the
 * last test checks that), and each rejection is checked for its documented
 * side effects: the estimate unchanged bit for bit, the covariance unchanged
 * or grown by exactly the documented process noise, exactly one counter
 * incremented, and the next valid sample used again.
 *
 * Filters are warmed up on samples of the synthetic generator (test/support)
 * so that the estimate under test is not the initial one. Large objects are
 * static so the test also fits the stack of an emulated target. */
#include <float.h>
#include <fenv.h>
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include <cmocka.h>

/* The floating-point exceptions the kappa test checks; bare-metal C
 * libraries without an FPU environment define none of them (0: nothing to
 * check there, the refusal itself is still tested). */
#if defined(FE_DIVBYZERO) && defined(FE_INVALID)
#define FP_TRAPS_CHECKED (FE_DIVBYZERO | FE_INVALID)
#else
#define FP_TRAPS_CHECKED 0
#endif

#include "magcal/magcal.h"
#include "near.h"
#include "synth.h"

#if MAGCAL_REAL_IS_DOUBLE
#define T_EPS DBL_EPSILON
#define T_REAL_MAX DBL_MAX
#else
#define T_EPS ((double)FLT_EPSILON)
#define T_REAL_MAX ((double)FLT_MAX)
#endif
#define T_NAN ((double)NAN)
#define T_INF ((double)INFINITY)
#define NMAX MAGCAL_MAX_STATES

/* The tests use every model, so they need a library built with
 * MAGCAL_MAX_MODEL=18 (the default); with a smaller one they are skipped. */
#if MAGCAL_MAX_MODEL >= 18

/* Test configuration: the defaults with random walks large enough that one
 * second, or one maximal gap, of process noise is clearly visible in the
 * covariance of both flavours, a gap limit of 10 minutes and a sensor range
 * below the default (so "the configured range" is what is tested). */
#define TC_BIAS_RW 0.5    /* nT / sqrt(s) */
#define TC_D_RW 1e-6      /* 1 / sqrt(s) */
#define TC_K_RW 0.5       /* nT / sqrt(s) */
#define TC_MAX_GAP_S 600.0
#define TC_SENSOR_RANGE 80000.0
#define US_PER_S 1000000
#define WARM_SAMPLES 300
#define CONVERGE_SAMPLES 1000 /* enough for MAGCAL_FLAG_CONVERGED with the defaults */
#define BOUNDS_SAMPLES 400
#define SEED 20260613u

/* ------------------------------------------------------------------------
 * Status bookkeeping: every status any API call returned in this run.
 * ------------------------------------------------------------------------ */

#define STATUS_MIN (-100)
#define STATUS_SPAN 201
static unsigned char g_seen[STATUS_SPAN];

static magcal_status_t note(magcal_status_t st)
{
    const int s = (int)st;
    if (s >= STATUS_MIN && s < STATUS_MIN + STATUS_SPAN) {
        g_seen[s - STATUS_MIN] = 1u;
    }
    return st;
}

/* Evaluate an API call, remember its status and require the expected one. */
#define EXPECT_ST(call, expected)                                                                 \
    do {                                                                                          \
        const magcal_status_t ex_st_ = note(call);                                                \
        const magcal_status_t ex_want_ = (expected);                                              \
        if (ex_st_ != ex_want_) {                                                                 \
            fail_msg("%s returned %s, expected %s", #call, magcal_status_str(ex_st_),             \
                     magcal_status_str(ex_want_));                                                \
        }                                                                                         \
    } while (0)

typedef struct {
    magcal_status_t code;
    const char *name;
} status_name_t;

#define SN(code) {code, #code}
static const status_name_t k_status[] = {
    SN(MAGCAL_OK),
    SN(MAGCAL_ERR_NULL),
    SN(MAGCAL_ERR_NOT_INIT),
    SN(MAGCAL_ERR_ARG),
    SN(MAGCAL_ERR_CORRUPT_CONFIG),
    SN(MAGCAL_ERR_CORRUPT_STATE),
    SN(MAGCAL_ERR_CFG_MODEL),
    SN(MAGCAL_ERR_CFG_LAG),
    SN(MAGCAL_ERR_CFG_FIELD_NORM),
    SN(MAGCAL_ERR_CFG_SENSOR_NOISE),
    SN(MAGCAL_ERR_CFG_REF_SIGMA),
    SN(MAGCAL_ERR_CFG_PROCESS_NOISE),
    SN(MAGCAL_ERR_CFG_GATE),
    SN(MAGCAL_ERR_CFG_UKF),
    SN(MAGCAL_ERR_CFG_INITIAL_SIGMA),
    SN(MAGCAL_ERR_CFG_INITIAL_STATE),
    SN(MAGCAL_ERR_CFG_BOUNDS),
    SN(MAGCAL_ERR_CFG_SENSOR_RANGE),
    SN(MAGCAL_ERR_CFG_HREF_RANGE),
    SN(MAGCAL_ERR_CFG_TIME),
    SN(MAGCAL_ERR_CFG_CONVERGENCE),
    SN(MAGCAL_ERR_CFG_DIVERGENCE),
    SN(MAGCAL_ERR_CFG_ADAPT_JUMP),
    SN(MAGCAL_ERR_CFG_ADAPT_SPIKE),
    SN(MAGCAL_ERR_CFG_ADAPT_NOISE),
    SN(MAGCAL_ERR_CFG_ADAPT_DRIFT),
    SN(MAGCAL_ERR_CFG_ADAPT_FIT),
    SN(MAGCAL_ERR_CFG_TERMS),
    SN(MAGCAL_REJ_B_NONFINITE),
    SN(MAGCAL_REJ_B_RANGE),
    SN(MAGCAL_REJ_DUTY_NONFINITE),
    SN(MAGCAL_REJ_DUTY_RANGE),
    SN(MAGCAL_REJ_HREF_NONFINITE),
    SN(MAGCAL_REJ_HREF_RANGE),
    SN(MAGCAL_REJ_HREF_SIGMA),
    SN(MAGCAL_REJ_TIME_NOT_INCREASING),
    SN(MAGCAL_REJ_TIME_JUMP),
    SN(MAGCAL_REJ_NO_DUTY_HISTORY),
    SN(MAGCAL_REJ_OUTLIER),
    SN(MAGCAL_REJ_BOUNDS),
    SN(MAGCAL_REJ_COVARIANCE),
    SN(MAGCAL_REJ_NUMERIC),
    SN(MAGCAL_REJ_SPIKE),
    SN(MAGCAL_REJ_B_NEAR_ZERO),
    SN(MAGCAL_REJ_STUCK),
    SN(MAGCAL_REJ_AUX_MISSING),
    SN(MAGCAL_REJ_AUX_RANGE),
    SN(MAGCAL_REJ_ATTITUDE),
    SN(MAGCAL_ERR_LOAD_VALUE),
    SN(MAGCAL_ERR_LOAD_SIGMA),
    SN(MAGCAL_ERR_PERSIST_SPACE),
    SN(MAGCAL_ERR_PERSIST_TRUNCATED),
    SN(MAGCAL_ERR_PERSIST_FORMAT),
    SN(MAGCAL_ERR_PERSIST_VERSION),
    SN(MAGCAL_ERR_PERSIST_MODEL),
    SN(MAGCAL_ERR_PERSIST_CRC),
    SN(MAGCAL_ERR_PERSIST_VALUE),
    SN(MAGCAL_ERR_PERSIST_CONFIG),
};
#define N_STATUS (sizeof(k_status) / sizeof(k_status[0]))

/* The codes of the other components (batch, IGRF) in the same vocabulary:
 * named by magcal_status_str too, never produced by the filter. */
static const status_name_t k_status_other[] = {
    SN(MAGCAL_BATCH_ERR_TOO_FEW),
    SN(MAGCAL_BATCH_ERR_ROTATION),
    SN(MAGCAL_BATCH_ERR_TORQUER),
    SN(MAGCAL_BATCH_ERR_NONPHYSICAL),
    SN(MAGCAL_BATCH_ERR_NUMERIC),
    SN(MAGCAL_BATCH_ERR_NOT_SOLVED),
    SN(MAGCAL_IGRF_ERR_NONFINITE),
    SN(MAGCAL_IGRF_ERR_TIME),
    SN(MAGCAL_IGRF_ERR_LATITUDE),
    SN(MAGCAL_IGRF_ERR_RADIUS),
    SN(MAGCAL_IGRF_ERR_DEGREE),
};
#define N_STATUS_OTHER (sizeof(k_status_other) / sizeof(k_status_other[0]))

static int is_rejection(magcal_status_t st)
{
    return st <= MAGCAL_REJ_B_NONFINITE && st >= MAGCAL_REJ_LAST;
}

/* ------------------------------------------------------------------------
 * Small double-precision helpers of the test's own
 * ------------------------------------------------------------------------ */

/* Eigenvalues of the symmetric 3x3 matrix I + D, D = (D11 D22 D33 D12 D13 D23),
 * by the trigonometric solution of the characteristic cubic:
 * q = tr/3, p = sqrt(tr((A - qI)^2)/6), B = (A - qI)/p, r = det(B)/2,
 * lambda = q + 2p cos(acos(r)/3 + 2 pi k/3). */
static void eig_i_plus_d(const double d[6], double ev[3])
{
    const double a[3][3] = {{1.0 + d[0], d[3], d[4]}, {d[3], 1.0 + d[1], d[5]}, {d[4], d[5], 1.0 + d[2]}};
    const double p1 = d[3] * d[3] + d[4] * d[4] + d[5] * d[5];
    const double q = (a[0][0] + a[1][1] + a[2][2]) / 3.0;
    const double p2 = (a[0][0] - q) * (a[0][0] - q) + (a[1][1] - q) * (a[1][1] - q) +
                      (a[2][2] - q) * (a[2][2] - q) + 2.0 * p1;
    if (p2 <= 0.0) {
        ev[0] = ev[1] = ev[2] = q;
        return;
    }
    const double p = sqrt(p2 / 6.0);
    double b[3][3];
    for (int i = 0; i < 3; ++i) {
        for (int j = 0; j < 3; ++j) {
            b[i][j] = (a[i][j] - (i == j ? q : 0.0)) / p;
        }
    }
    double r = 0.5 * (b[0][0] * (b[1][1] * b[2][2] - b[1][2] * b[2][1]) -
                      b[0][1] * (b[1][0] * b[2][2] - b[1][2] * b[2][0]) +
                      b[0][2] * (b[1][0] * b[2][1] - b[1][1] * b[2][0]));
    r = r < -1.0 ? -1.0 : (r > 1.0 ? 1.0 : r);
    const double phi = acos(r) / 3.0;
    const double two_pi_3 = 2.0943951023931954923;
    ev[0] = q + 2.0 * p * cos(phi);
    ev[2] = q + 2.0 * p * cos(phi + two_pi_3);
    ev[1] = 3.0 * q - ev[0] - ev[2];
}

/* 1 if the symmetric n x n matrix (row-major, double) is positive definite:
 * its Cholesky factorisation L L^T completes with positive pivots. */
static int is_pd(const double *a, int n)
{
    static double l[NMAX * NMAX];
    for (int j = 0; j < n; ++j) {
        double s = a[j * n + j];
        for (int k = 0; k < j; ++k) {
            s -= l[j * n + k] * l[j * n + k];
        }
        if (!(s > 0.0) || !isfinite(s)) {
            return 0;
        }
        l[j * n + j] = sqrt(s);
        for (int i = j + 1; i < n; ++i) {
            double t = a[i * n + j];
            for (int k = 0; k < j; ++k) {
                t -= l[i * n + k] * l[j * n + k];
            }
            l[i * n + j] = t / l[j * n + j];
        }
    }
    return 1;
}

/* Solve the 3x3 system m x = v by Cramer's rule. */
static void solve3(const double m[3][3], const double v[3], double x[3])
{
    const double det = m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1]) -
                       m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0]) +
                       m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0]);
    for (int c = 0; c < 3; ++c) {
        double a[3][3];
        memcpy(a, m, sizeof(a));
        for (int r = 0; r < 3; ++r) {
            a[r][c] = v[r];
        }
        x[c] = (a[0][0] * (a[1][1] * a[2][2] - a[1][2] * a[2][1]) -
                a[0][1] * (a[1][0] * a[2][2] - a[1][2] * a[2][0]) +
                a[0][2] * (a[1][0] * a[2][1] - a[1][1] * a[2][0])) / det;
    }
}

/* ------------------------------------------------------------------------
 * Rig: a configured filter fed by the synthetic generator
 * ------------------------------------------------------------------------ */

typedef struct {
    magcal_config_t cfg;
    magcal_filter_t f;
    synth_t gen;
    int64_t t_last;              /* time of the last sample that passed the time check */
    magcal_real_t last_duty[3];  /* duty of the previous sample (lag 1), if valid */
    int last_duty_valid;
} rig_t;

typedef struct {
    magcal_estimate_t est;
    magcal_real_t cov[NMAX * NMAX];
    magcal_counters_t cnt;
} snap_t;

static rig_t g_master, g_work;
static snap_t g_before, g_after;

static void test_config(magcal_config_t *cfg, magcal_model_t model, int lag)
{
    EXPECT_ST(magcal_config_default(cfg, model), MAGCAL_OK);
    cfg->duty_lag = (uint8_t)lag;
    cfg->bias_rw_nT_sqrt_s = (magcal_real_t)TC_BIAS_RW;
    cfg->d_rw_sqrt_s = (magcal_real_t)TC_D_RW;
    cfg->k_rw_nT_sqrt_s = (magcal_real_t)TC_K_RW;
    cfg->max_gap_s = (magcal_real_t)TC_MAX_GAP_S;
    cfg->sensor_range_nT = (magcal_real_t)TC_SENSOR_RANGE;
    /* These tests check that a rejected sample leaves the covariance as the
     * random walk alone makes it: the jump test and the adaptation of the
     * noise and of the random walk (test_adapt) are off; the reading test
     * stays on (test_spike_reading). */
    cfg->jump_window = 0u;
    cfg->noise_window = 0u;
    cfg->drift_window = 0u;
}

static void to_sample(const synth_sample_t *in, magcal_sample_t *out)
{
    memset(out, 0, sizeof(*out));
    out->t_us = in->t_us;
    for (int i = 0; i < 3; ++i) {
        out->b_nT[i] = (magcal_real_t)in->b_nT[i];
        out->duty[i] = (magcal_real_t)in->duty[i];
    }
    out->href_nT = (magcal_real_t)in->href_nT;
    out->href_sigma_nT = (magcal_real_t)0.0;
}

/* Generator truth matching the model: no torquers for model 9, a diagonal
 * K for model 12, the full default K for model 18. */
static void rig_synth_config(synth_config_t *sc, magcal_model_t model, int lag, uint64_t seed)
{
    synth_default_config(sc, seed, model != MAGCAL_MODEL_9);
    sc->lag = lag;
    if (model == MAGCAL_MODEL_9) {
        sc->duty_hold_s = 0.0;
    } else if (model == MAGCAL_MODEL_12) {
        for (int i = 0; i < 3; ++i) {
            for (int j = 0; j < 3; ++j) {
                if (i != j) {
                    sc->truth.K_nT[i][j] = 0.0;
                }
            }
        }
    }
}

static void rig_start(rig_t *rg, const magcal_config_t *cfg, const synth_config_t *sc)
{
    memset(rg, 0, sizeof(*rg));
    rg->cfg = *cfg;
    synth_init(&rg->gen, sc);
    EXPECT_ST(magcal_init(&rg->f, &rg->cfg), MAGCAL_OK);
}

static void rig_init(rig_t *rg, magcal_model_t model, int lag, uint64_t seed)
{
    magcal_config_t cfg;
    synth_config_t sc;
    test_config(&cfg, model, lag);
    rig_synth_config(&sc, model, lag, seed);
    rig_start(rg, &cfg, &sc);
}

/* The same without the integrity check before each step, for the tests
 * that corrupt the covariance through the struct to reach the numerical
 * safeguards of the update (with the check on, the checksum catches the
 * corruption first and the estimate is recovered instead). */
static void rig_init_unchecked_ut(rig_t *rg, magcal_model_t model, int lag, uint64_t seed, uint8_t transform)
{
    magcal_config_t cfg;
    synth_config_t sc;
    test_config(&cfg, model, lag);
    cfg.integrity_check = 0u;
    cfg.ukf_transform = transform;
    rig_synth_config(&sc, model, lag, seed);
    rig_start(rg, &cfg, &sc);
}

static void rig_init_unchecked(rig_t *rg, magcal_model_t model, int lag, uint64_t seed)
{
    magcal_config_t cfg;
    synth_config_t sc;
    test_config(&cfg, model, lag);
    cfg.integrity_check = 0u;
    rig_synth_config(&sc, model, lag, seed);
    rig_start(rg, &cfg, &sc);
}

static void rig_next(rig_t *rg, magcal_sample_t *s)
{
    synth_sample_t raw;
    synth_next(&rg->gen, &raw);
    to_sample(&raw, s);
}

static int duty_ok(const magcal_real_t u[3])
{
    for (int i = 0; i < 3; ++i) {
        if (!isfinite(u[i]) || u[i] < (magcal_real_t)-1.0 || u[i] > (magcal_real_t)1.0) {
            return 0;
        }
    }
    return 1;
}

/* The duty that acted on sample s according to the configuration (what the
 * caller passes to magcal_apply): none for model 9, this sample's for lag
 * 0, the previous sample's for lag 1. */
static const magcal_real_t *rig_u_eff(const rig_t *rg, const magcal_sample_t *s)
{
    if (rg->cfg.model == MAGCAL_MODEL_9) {
        return NULL;
    }
    return rg->cfg.duty_lag ? rg->last_duty : s->duty;
}

/* Step and check what the header promises of every result: status equals
 * the return value; MAGCAL_OK always has MAGCAL_FLAG_CAL_VALID; whenever
 * that flag is set, b_cal_nT is magcal_apply of the sample with the
 * estimate after the step and residual_nT = |b_cal| - href; a rejected
 * sample was not applied, so its step cannot have been shortened; the
 * CONVERGED flag matches the estimate's converged field. */
static magcal_status_t rig_step(rig_t *rg, const magcal_sample_t *s, magcal_result_t *r)
{
    magcal_real_t u[3] = {0, 0, 0};
    const magcal_real_t *ue = rig_u_eff(rg, s);
    if (ue != NULL) {
        memcpy(u, ue, sizeof(u));
    }
    memset(r, 0xA5, sizeof(*r));
    const magcal_status_t st = note(magcal_step(&rg->f, s, r));
    assert_int_equal(r->status, st);
    if (st == MAGCAL_OK) {
        assert_true((r->flags & MAGCAL_FLAG_CAL_VALID) != 0u);
    } else {
        assert_true(is_rejection(st));
        assert_true((r->flags & MAGCAL_FLAG_STEP_SHORTENED) == 0u);
    }
    if (r->flags & MAGCAL_FLAG_CAL_VALID) {
        magcal_real_t out[3];
        EXPECT_ST(magcal_apply(&rg->f, s->b_nT, ue != NULL ? u : NULL, out), MAGCAL_OK);
        double n2 = 0.0;
        for (int i = 0; i < 3; ++i) {
            ASSERT_NEAR(r->b_cal_nT[i], out[i], 4.0 * T_EPS * TC_SENSOR_RANGE);
            n2 += (double)out[i] * (double)out[i];
        }
        ASSERT_NEAR(r->residual_nT, sqrt(n2) - (double)s->href_nT, 16.0 * T_EPS * TC_SENSOR_RANGE);
    }
    magcal_estimate_t e;
    EXPECT_ST(magcal_get_estimate(&rg->f, &e), MAGCAL_OK);
    assert_int_equal((r->flags & MAGCAL_FLAG_CONVERGED) != 0u, e.converged != 0u);

    if (st == MAGCAL_OK || st == MAGCAL_REJ_OUTLIER || st == MAGCAL_REJ_BOUNDS ||
        st == MAGCAL_REJ_COVARIANCE || st == MAGCAL_REJ_NUMERIC) {
        rg->t_last = s->t_us;
    }
    rg->last_duty_valid = duty_ok(s->duty);
    if (rg->last_duty_valid) {
        memcpy(rg->last_duty, s->duty, sizeof(rg->last_duty));
    }
    return st;
}

static int est_values_equal(const magcal_estimate_t *a, const magcal_estimate_t *b)
{
    return a->model == b->model && memcmp(a->bias_nT, b->bias_nT, sizeof(a->bias_nT)) == 0 &&
           memcmp(a->D, b->D, sizeof(a->D)) == 0 && memcmp(a->K_nT, b->K_nT, sizeof(a->K_nT)) == 0;
}

/* Warm up on count samples: most are used and the estimate moves. */
static void rig_warm(rig_t *rg, int count)
{
    magcal_estimate_t e0, e1;
    magcal_result_t r;
    magcal_sample_t s;
    EXPECT_ST(magcal_get_estimate(&rg->f, &e0), MAGCAL_OK);
    int used = 0;
    for (int k = 0; k < count; ++k) {
        rig_next(rg, &s);
        if (rig_step(rg, &s, &r) == MAGCAL_OK) {
            ++used;
        }
    }
    assert_true(used >= count - count / 10);
    EXPECT_ST(magcal_get_estimate(&rg->f, &e1), MAGCAL_OK);
    assert_false(est_values_equal(&e0, &e1));
}

/* The default model-18 rig, warmed up (WARM_SAMPLES) or converged
 * (CONVERGE_SAMPLES), computed once and copied into g_master for each test
 * that needs it: the warm-up dominates the run time on slow targets. */
static rig_t g_cache_warm, g_cache_conv;
static int g_have_warm, g_have_conv;

static void master_warm(void)
{
    if (!g_have_warm) {
        rig_init(&g_cache_warm, MAGCAL_MODEL_18, 0, SEED);
        rig_warm(&g_cache_warm, WARM_SAMPLES);
        g_have_warm = 1;
    }
    g_master = g_cache_warm;
}

static void master_converged(void)
{
    if (!g_have_conv) {
        rig_init(&g_cache_conv, MAGCAL_MODEL_18, 0, SEED + 8u);
        rig_warm(&g_cache_conv, CONVERGE_SAMPLES);
        g_have_conv = 1;
    }
    g_master = g_cache_conv;
}

static void take(const magcal_filter_t *f, snap_t *s)
{
    memset(s, 0, sizeof(*s));
    EXPECT_ST(magcal_get_estimate(f, &s->est), MAGCAL_OK);
    EXPECT_ST(magcal_get_covariance(f, s->cov, (uint32_t)(NMAX * NMAX)), MAGCAL_OK);
    EXPECT_ST(magcal_get_counters(f, &s->cnt), MAGCAL_OK);
}

/* Process noise density of state i in physical units (per second). */
static double q_phys(const magcal_config_t *c, int i)
{
    const double rw = (i < 3) ? (double)c->bias_rw_nT_sqrt_s
                              : (i < 9 ? (double)c->d_rw_sqrt_s : (double)c->k_rw_nT_sqrt_s);
    return rw * rw;
}

typedef enum {
    COV_SAME,         /* bit for bit */
    COV_GROWN,        /* diagonal grew by q dt within rounding, the rest bit for bit */
    COV_SAME_OR_GROWN /* either, per diagonal element */
} cov_expect_t;

static void check_cov(const char *what, const magcal_config_t *c, const magcal_real_t *before,
                      const magcal_real_t *after, cov_expect_t mode, double dt_s)
{
    const int n = (int)c->model;
    for (int i = 0; i < n; ++i) {
        for (int j = 0; j < n; ++j) {
            const int same = memcmp(&before[i * n + j], &after[i * n + j], sizeof(magcal_real_t)) == 0;
            if (i != j || mode == COV_SAME) {
                if (!same) {
                    fail_msg("%s: covariance (%d,%d) changed from %.17g to %.17g", what, i, j,
                             (double)before[i * n + j], (double)after[i * n + j]);
                }
                continue;
            }
            const double b = (double)before[i * n + i], a = (double)after[i * n + i];
            const double want = q_phys(c, i) * dt_s;
            const double tol = 16.0 * T_EPS * (fabs(a) + fabs(b) + want);
            if (mode == COV_SAME_OR_GROWN && same) {
                continue;
            }
            if (!(fabs((a - b) - want) <= tol)) {
                fail_msg("%s: covariance (%d,%d) grew by %.9g, expected %.9g (+/- %.3g)", what, i, i, a - b,
                         want, tol);
            }
        }
    }
}

/* Counters after one step: samples + 1 and either used + 1 (idx < 0) or
 * exactly rejected[idx] + 1. */
static void check_counters(const char *what, const magcal_counters_t *b, const magcal_counters_t *a, int idx)
{
    if (a->samples != b->samples + 1u) {
        fail_msg("%s: samples %u -> %u", what, (unsigned)b->samples, (unsigned)a->samples);
    }
    if (a->used != b->used + (idx < 0 ? 1u : 0u)) {
        fail_msg("%s: used %u -> %u", what, (unsigned)b->used, (unsigned)a->used);
    }
    if (a->recoveries != b->recoveries || a->inflations != b->inflations) {
        fail_msg("%s: recoveries %u -> %u, inflations %u -> %u", what, (unsigned)b->recoveries,
                 (unsigned)a->recoveries, (unsigned)b->inflations, (unsigned)a->inflations);
    }
    for (int i = 0; i < MAGCAL_REJECT_COUNT; ++i) {
        const uint32_t want = b->rejected[i] + (i == idx ? 1u : 0u);
        if (a->rejected[i] != want) {
            fail_msg("%s: rejected[%d] %u -> %u, expected %u", what, i, (unsigned)b->rejected[i],
                     (unsigned)a->rejected[i], (unsigned)want);
        }
    }
}

/* Feed a bad sample and check the rejection and its side effects. */
static void expect_rejection(rig_t *rg, const char *what, const magcal_sample_t *bad, magcal_status_t expect,
                             cov_expect_t cov_mode, double dt_s, magcal_result_t *r)
{
    take(&rg->f, &g_before);
    const magcal_status_t st = rig_step(rg, bad, r);
    if (st != expect) {
        fail_msg("%s: %s, expected %s", what, magcal_status_str(st), magcal_status_str(expect));
    }
    take(&rg->f, &g_after);
    if (!est_values_equal(&g_before.est, &g_after.est)) {
        fail_msg("%s: the estimate changed", what);
    }
    if (cov_mode == COV_SAME && memcmp(&g_before.est, &g_after.est, sizeof(g_before.est)) != 0) {
        fail_msg("%s: the estimate (sigmas or converged) changed", what);
    }
    check_cov(what, &rg->cfg, g_before.cov, g_after.cov, cov_mode, dt_s);
    check_counters(what, &g_before.cnt, &g_after.cnt, magcal_reject_index(expect));
}

/* The next valid sample (time strictly after the time origin) is used. */
static void expect_used(rig_t *rg, const char *what, const magcal_sample_t *s)
{
    magcal_result_t r;
    take(&rg->f, &g_before);
    const magcal_status_t st = rig_step(rg, s, &r);
    if (st != MAGCAL_OK) {
        fail_msg("%s: the next valid sample gave %s", what, magcal_status_str(st));
    }
    take(&rg->f, &g_after);
    check_counters(what, &g_before.cnt, &g_after.cnt, -1);
    assert_false(est_values_equal(&g_before.est, &g_after.est));
}

static void expect_next_used(rig_t *rg, const char *what)
{
    magcal_sample_t s;
    rig_next(rg, &s);
    expect_used(rg, what, &s);
}

/* A case on a copy of the warmed master rig: the sample it is given is the
 * next valid one. */
static void fresh_case(magcal_sample_t *s)
{
    g_work = g_master;
    rig_next(&g_work, s);
}

/* Inputs checked before the update touch nothing and compute nothing. */
static void expect_not_computed(const magcal_result_t *r)
{
    assert_true((r->flags & (MAGCAL_FLAG_CAL_VALID | MAGCAL_FLAG_STEP_SHORTENED | MAGCAL_FLAG_COV_REPAIRED |
                             MAGCAL_FLAG_SEU_RECOVERED | MAGCAL_FLAG_COV_INFLATED)) == 0u);
    assert_true(r->innovation_nT == (magcal_real_t)0.0);
    assert_true(r->nis == (magcal_real_t)0.0);
}

/* ------------------------------------------------------------------------
 * Bad samples
 * ------------------------------------------------------------------------ */

static void test_bad_field(void **state)
{
    (void)state;
    master_warm();
    static const double bad[] = {T_NAN, T_INF, -T_INF, TC_SENSOR_RANGE + 1.0, -(TC_SENSOR_RANGE + 1.0),
                                 2.0 * TC_SENSOR_RANGE};
    static const magcal_status_t want[] = {MAGCAL_REJ_B_NONFINITE, MAGCAL_REJ_B_NONFINITE, MAGCAL_REJ_B_NONFINITE,
                                           MAGCAL_REJ_B_RANGE,     MAGCAL_REJ_B_RANGE,     MAGCAL_REJ_B_RANGE};
    for (int axis = 0; axis < 3; ++axis) {
        for (size_t v = 0; v < sizeof(bad) / sizeof(bad[0]); ++v) {
            char what[64];
            magcal_sample_t s;
            magcal_result_t r;
            snprintf(what, sizeof(what), "b_nT[%d] = %g", axis, bad[v]);
            fresh_case(&s);
            s.b_nT[axis] = (magcal_real_t)bad[v];
            expect_rejection(&g_work, what, &s, want[v], COV_SAME, 0.0, &r);
            expect_not_computed(&r);
            expect_next_used(&g_work, what);
        }
        /* Exactly at the configured range is not saturated. */
        for (int sign = -1; sign <= 1; sign += 2) {
            magcal_sample_t s;
            magcal_result_t r;
            fresh_case(&s);
            s.b_nT[axis] = (magcal_real_t)(sign * TC_SENSOR_RANGE);
            const magcal_status_t st = rig_step(&g_work, &s, &r);
            assert_true(st != MAGCAL_REJ_B_RANGE && st != MAGCAL_REJ_B_NONFINITE);
        }
    }
}

static void bad_duty_cases(magcal_model_t model)
{
    static const double bad[] = {T_NAN, T_INF, -T_INF, 1.001, -1.001, 3.0, -1e6};
    static const magcal_status_t want[] = {MAGCAL_REJ_DUTY_NONFINITE, MAGCAL_REJ_DUTY_NONFINITE,
                                           MAGCAL_REJ_DUTY_NONFINITE, MAGCAL_REJ_DUTY_RANGE,
                                           MAGCAL_REJ_DUTY_RANGE,     MAGCAL_REJ_DUTY_RANGE,
                                           MAGCAL_REJ_DUTY_RANGE};
    rig_init(&g_master, model, 0, SEED + 1u);
    rig_warm(&g_master, WARM_SAMPLES);
    for (int axis = 0; axis < 3; ++axis) {
        for (size_t v = 0; v < sizeof(bad) / sizeof(bad[0]); ++v) {
            char what[64];
            magcal_sample_t s;
            magcal_result_t r;
            snprintf(what, sizeof(what), "model %d duty[%d] = %g", (int)model, axis, bad[v]);
            fresh_case(&s);
            s.duty[axis] = (magcal_real_t)bad[v];
            expect_rejection(&g_work, what, &s, want[v], COV_SAME, 0.0, &r);
            expect_not_computed(&r);
            expect_next_used(&g_work, what);
        }
        /* +/-1 are inside [-1, 1]. */
        for (int sign = -1; sign <= 1; sign += 2) {
            magcal_sample_t s;
            magcal_result_t r;
            fresh_case(&s);
            s.duty[axis] = (magcal_real_t)sign;
            const magcal_status_t st = rig_step(&g_work, &s, &r);
            assert_true(st != MAGCAL_REJ_DUTY_RANGE && st != MAGCAL_REJ_DUTY_NONFINITE);
        }
    }
}

static void test_bad_duty(void **state)
{
    (void)state;
    bad_duty_cases(MAGCAL_MODEL_12);
    bad_duty_cases(MAGCAL_MODEL_18);
}

/* Model 9 ignores the duties: a sample with any duty is used. */
static void test_model9_ignores_duty(void **state)
{
    (void)state;
    static const double bad[] = {T_NAN, T_INF, -T_INF, 1.001, -3.0};
    for (int lag = 0; lag <= 1; ++lag) {
        rig_init(&g_master, MAGCAL_MODEL_9, lag, SEED + 2u);
        /* Lag 1, first sample ever, invalid duty: no duty history is needed. */
        {
            magcal_sample_t s;
            fresh_case(&s);
            s.duty[0] = (magcal_real_t)T_NAN;
            expect_used(&g_work, "model 9, first sample", &s);
        }
        rig_warm(&g_master, WARM_SAMPLES / 2);
        for (int axis = 0; axis < 3; ++axis) {
            for (size_t v = 0; v < sizeof(bad) / sizeof(bad[0]); ++v) {
                char what[64];
                magcal_sample_t s;
                snprintf(what, sizeof(what), "model 9 lag %d duty[%d] = %g", lag, axis, bad[v]);
                fresh_case(&s);
                s.duty[axis] = (magcal_real_t)bad[v];
                expect_used(&g_work, what, &s);
                /* and the next one, whose lagged duty would be invalid */
                expect_next_used(&g_work, what);
            }
        }
    }
}

static void test_bad_href(void **state)
{
    (void)state;
    master_warm();
    static const double bad[] = {T_NAN, T_INF, -T_INF, 0.0, -35000.0, 9999.0, 100001.0, 1e30};
    static const magcal_status_t want[] = {MAGCAL_REJ_HREF_NONFINITE, MAGCAL_REJ_HREF_NONFINITE,
                                           MAGCAL_REJ_HREF_NONFINITE, MAGCAL_REJ_HREF_RANGE,
                                           MAGCAL_REJ_HREF_RANGE,     MAGCAL_REJ_HREF_RANGE,
                                           MAGCAL_REJ_HREF_RANGE,     MAGCAL_REJ_HREF_RANGE};
    for (size_t v = 0; v < sizeof(bad) / sizeof(bad[0]); ++v) {
        char what[64];
        magcal_sample_t s;
        magcal_result_t r;
        snprintf(what, sizeof(what), "href_nT = %g", bad[v]);
        fresh_case(&s);
        s.href_nT = (magcal_real_t)bad[v];
        expect_rejection(&g_work, what, &s, want[v], COV_SAME, 0.0, &r);
        expect_not_computed(&r);
        expect_next_used(&g_work, what);
    }
    /* The ends of the default range are valid reference magnitudes. */
    static const double ends[] = {10000.0, 100000.0};
    for (size_t v = 0; v < 2; ++v) {
        magcal_sample_t s;
        magcal_result_t r;
        fresh_case(&s);
        s.href_nT = (magcal_real_t)ends[v];
        const magcal_status_t st = rig_step(&g_work, &s, &r);
        assert_true(st != MAGCAL_REJ_HREF_RANGE && st != MAGCAL_REJ_HREF_NONFINITE);
    }
}

/* The configured range, not the default, is what counts. */
static void test_href_configured_range(void **state)
{
    (void)state;
    magcal_config_t cfg;
    synth_config_t sc;
    test_config(&cfg, MAGCAL_MODEL_18, 0);
    cfg.href_min_nT = (magcal_real_t)15000.0;
    cfg.href_max_nT = (magcal_real_t)60000.0;
    rig_synth_config(&sc, MAGCAL_MODEL_18, 0, SEED + 4u);
    rig_start(&g_master, &cfg, &sc);
    rig_warm(&g_master, WARM_SAMPLES / 3);
    static const double bad[] = {14999.0, 60001.0};
    for (size_t v = 0; v < 2; ++v) {
        magcal_sample_t s;
        magcal_result_t r;
        fresh_case(&s);
        s.href_nT = (magcal_real_t)bad[v];
        expect_rejection(&g_work, "configured href range", &s, MAGCAL_REJ_HREF_RANGE, COV_SAME, 0.0, &r);
        expect_next_used(&g_work, "configured href range");
    }
}

static void test_bad_href_sigma(void **state)
{
    (void)state;
    master_warm();
    static const double bad[] = {-1.0, -1e-3, -100.0, T_NAN, T_INF, -T_INF};
    for (size_t v = 0; v < sizeof(bad) / sizeof(bad[0]); ++v) {
        char what[64];
        magcal_sample_t s;
        magcal_result_t r;
        snprintf(what, sizeof(what), "href_sigma_nT = %g", bad[v]);
        fresh_case(&s);
        s.href_sigma_nT = (magcal_real_t)bad[v];
        expect_rejection(&g_work, what, &s, MAGCAL_REJ_HREF_SIGMA, COV_SAME, 0.0, &r);
        expect_not_computed(&r);
        expect_next_used(&g_work, what);
    }
    /* 0 (use the configured sigma) and a positive sigma are valid. */
    static const double good[] = {0.0, 150.0};
    for (size_t v = 0; v < 2; ++v) {
        magcal_sample_t s;
        fresh_case(&s);
        s.href_sigma_nT = (magcal_real_t)good[v];
        expect_used(&g_work, "valid href_sigma_nT", &s);
    }
}

static void test_bad_time(void **state)
{
    (void)state;
    const int64_t gap_us = (int64_t)TC_MAX_GAP_S * US_PER_S;
    master_warm();
    const int64_t t0 = g_master.t_last;
    magcal_sample_t s;
    magcal_result_t r;

    /* Equal to the previous sample's time. */
    fresh_case(&s);
    s.t_us = t0;
    expect_rejection(&g_work, "t equal", &s, MAGCAL_REJ_TIME_NOT_INCREASING, COV_SAME, 0.0, &r);
    expect_not_computed(&r);
    rig_next(&g_work, &s);
    s.t_us = t0 + US_PER_S;
    expect_used(&g_work, "after t equal", &s);

    /* Backwards by 100 s, then 1 s after the rejected sample: used, so the
     * time origin moved to the rejected sample. */
    const int64_t back[] = {1, 100 * (int64_t)US_PER_S, t0 + 1000 * (int64_t)US_PER_S};
    for (size_t k = 0; k < sizeof(back) / sizeof(back[0]); ++k) {
        fresh_case(&s);
        s.t_us = t0 - back[k];
        expect_rejection(&g_work, "t backwards", &s, MAGCAL_REJ_TIME_NOT_INCREASING, COV_SAME, 0.0, &r);
        expect_not_computed(&r);
        rig_next(&g_work, &s);
        s.t_us = t0 - back[k] + US_PER_S;
        expect_used(&g_work, "1 s after a backwards sample", &s);
    }

    /* A gap of exactly max_gap_s is not a jump. */
    fresh_case(&s);
    s.t_us = t0 + gap_us;
    expect_used(&g_work, "gap = max_gap_s", &s);

    /* One microsecond more is: the covariance grows by max_gap_s of process
     * noise, the estimate stays, and the time origin moves to the sample. */
    static const int64_t jump[] = {gap_us + 1, 10 * gap_us, 365LL * 86400 * US_PER_S};
    for (size_t k = 0; k < sizeof(jump) / sizeof(jump[0]); ++k) {
        fresh_case(&s);
        s.t_us = t0 + jump[k];
        expect_rejection(&g_work, "time jump", &s, MAGCAL_REJ_TIME_JUMP, COV_GROWN, TC_MAX_GAP_S, &r);
        expect_not_computed(&r);
        rig_next(&g_work, &s);
        s.t_us = t0 + jump[k] + US_PER_S;
        expect_used(&g_work, "1 s after a time jump", &s);
    }

    /* A jump right after a backwards sample is measured from that sample. */
    fresh_case(&s);
    s.t_us = t0 - 10 * (int64_t)US_PER_S;
    expect_rejection(&g_work, "t backwards", &s, MAGCAL_REJ_TIME_NOT_INCREASING, COV_SAME, 0.0, &r);
    rig_next(&g_work, &s);
    s.t_us = t0 - 10 * (int64_t)US_PER_S + gap_us + 1;
    expect_rejection(&g_work, "jump after backwards", &s, MAGCAL_REJ_TIME_JUMP, COV_GROWN, TC_MAX_GAP_S, &r);
}

/* Lag 1: the duty that acted on a sample is the previous sample's. */
static void no_history_cases(magcal_model_t model)
{
    magcal_sample_t s;
    magcal_result_t r;
    char what[64];
    rig_init(&g_master, model, 1, SEED + 7u);
    /* No previous sample at all. */
    rig_next(&g_master, &s);
    expect_rejection(&g_master, "lag 1, first sample", &s, MAGCAL_REJ_NO_DUTY_HISTORY, COV_SAME, 0.0, &r);
    expect_not_computed(&r);
    rig_warm(&g_master, WARM_SAMPLES);

    static const double bad[] = {T_NAN, T_INF, 1.5, -1.001};
    for (int axis = 0; axis < 3; ++axis) {
        for (size_t v = 0; v < sizeof(bad) / sizeof(bad[0]); ++v) {
            snprintf(what, sizeof(what), "model %d lag 1 duty[%d] = %g", (int)model, axis, bad[v]);
            /* The invalid duty does not act on its own sample: used. */
            fresh_case(&s);
            s.duty[axis] = (magcal_real_t)bad[v];
            expect_used(&g_work, what, &s);
            /* It would act on the next one: rejected. */
            rig_next(&g_work, &s);
            expect_rejection(&g_work, what, &s, MAGCAL_REJ_NO_DUTY_HISTORY, COV_SAME, 0.0, &r);
            expect_not_computed(&r);
            /* That one's duty was valid: the one after is used. */
            expect_next_used(&g_work, what);
        }
    }
    /* A reset forgets the duty history. */
    g_work = g_master;
    EXPECT_ST(magcal_reset(&g_work.f), MAGCAL_OK);
    rig_next(&g_work, &s);
    expect_rejection(&g_work, "lag 1 after reset", &s, MAGCAL_REJ_NO_DUTY_HISTORY, COV_SAME, 0.0, &r);
    expect_next_used(&g_work, "lag 1 after reset");
}

static void test_no_duty_history(void **state)
{
    (void)state;
    no_history_cases(MAGCAL_MODEL_12);
    no_history_cases(MAGCAL_MODEL_18);
}

/* ------------------------------------------------------------------------
 * Rejections inside the update
 * ------------------------------------------------------------------------ */

/* href off by 20,000 nT after convergence: gated out, nis above the gate. */
static void test_outlier(void **state)
{
    (void)state;
    master_converged();
    magcal_estimate_t e;
    EXPECT_ST(magcal_get_estimate(&g_master.f, &e), MAGCAL_OK);
    assert_true(e.converged);
    magcal_sample_t s;
    magcal_result_t r;
    fresh_case(&s);
    s.href_nT = (magcal_real_t)((double)s.href_nT + 20000.0); /* at most 70,000: in range */
    expect_rejection(&g_work, "outlier", &s, MAGCAL_REJ_OUTLIER, COV_SAME_OR_GROWN, 1.0, &r);
    assert_true(isfinite(r.nis));
    assert_true((double)r.nis > (double)g_work.cfg.gate_nis);
    expect_next_used(&g_work, "after an outlier");
}

/* The innovation of an outlier is href - predicted magnitude: off by the
 * offset added to a sample the converged filter predicts well. */
static void test_outlier_innovation(void **state)
{
    (void)state;
    master_converged();
    for (int k = 0; k < 20; ++k) {
        magcal_sample_t s;
        magcal_result_t r;
        fresh_case(&s);
        const double off = (s.href_nT > (magcal_real_t)35000.0) ? -20000.0 : 20000.0;
        s.href_nT = (magcal_real_t)((double)s.href_nT + off);
        expect_rejection(&g_work, "outlier", &s, MAGCAL_REJ_OUTLIER, COV_SAME_OR_GROWN, 1.0, &r);
        ASSERT_NEAR(r.innovation_nT, off, 1000.0);
        assert_true((double)r.nis > (double)g_work.cfg.gate_nis);
        /* a used sample between them, so no run of rejections builds up */
        expect_next_used(&g_work, "between outliers");
        g_master = g_work; /* move on along the trajectory */
    }
}

/* divergence_rejects consecutive outliers: the last one inflates the
 * covariance by divergence_inflation (each variance capped at its initial
 * value), flags it and counts it; the estimate stays. A used sample in
 * between restarts the run. */
static void divergence_case(int capped)
{
    magcal_sample_t s;
    magcal_result_t r;
    magcal_config_t cfg;
    synth_config_t sc;
    if (capped) {
        /* every inflated variance would exceed its initial value */
        test_config(&cfg, MAGCAL_MODEL_18, 0);
        cfg.divergence_rejects = 3u;
        cfg.divergence_inflation = (magcal_real_t)1e9;
        rig_synth_config(&sc, MAGCAL_MODEL_18, 0, SEED + 12u);
        rig_start(&g_master, &cfg, &sc);
        rig_warm(&g_master, CONVERGE_SAMPLES);
    } else {
        master_converged();
    }
    g_work = g_master;
    const uint32_t run = g_work.cfg.divergence_rejects;
    const double infl = (double)g_work.cfg.divergence_inflation;
    assert_true(run >= 2u);
    /* run - 1 outliers, one used sample, run - 1 outliers: no inflation */
    for (int half = 0; half < 2; ++half) {
        for (uint32_t k = 0; k + 1u < run; ++k) {
            rig_next(&g_work, &s);
            s.href_nT = (magcal_real_t)((double)s.href_nT + 20000.0);
            expect_rejection(&g_work, "outlier run", &s, MAGCAL_REJ_OUTLIER, COV_SAME_OR_GROWN, 1.0, &r);
            assert_true((r.flags & MAGCAL_FLAG_COV_INFLATED) == 0u);
        }
        if (half == 0) {
            expect_next_used(&g_work, "between outlier runs");
        }
    }
    /* the run-th consecutive one */
    rig_next(&g_work, &s);
    s.href_nT = (magcal_real_t)((double)s.href_nT + 20000.0);
    take(&g_work.f, &g_before);
    const magcal_status_t st = rig_step(&g_work, &s, &r);
    assert_int_equal(st, MAGCAL_REJ_OUTLIER);
    assert_true((r.flags & MAGCAL_FLAG_COV_INFLATED) != 0u);
    take(&g_work.f, &g_after);
    assert_true(est_values_equal(&g_before.est, &g_after.est));
    assert_int_equal(g_after.cnt.inflations, g_before.cnt.inflations + 1u);
    assert_int_equal(g_after.cnt.used, g_before.cnt.used);
    assert_int_equal(g_after.cnt.rejected[magcal_reject_index(MAGCAL_REJ_OUTLIER)],
                     g_before.cnt.rejected[magcal_reject_index(MAGCAL_REJ_OUTLIER)] + 1u);
    const int n = (int)MAGCAL_MODEL_18;
    int inflated = 0;
    for (int i = 0; i < n; ++i) {
        const double p0 = (i < 3) ? (double)g_work.cfg.init_bias_sigma_nT * (double)g_work.cfg.init_bias_sigma_nT
                          : (i < 9) ? (double)g_work.cfg.init_d_sigma * (double)g_work.cfg.init_d_sigma
                                    : (double)g_work.cfg.init_k_sigma_nT * (double)g_work.cfg.init_k_sigma_nT;
        const double before = (double)g_before.cov[i * n + i] + q_phys(&g_work.cfg, i) * 1.0;
        const double want = (before * infl < p0) ? before * infl : (before > p0 ? before : p0);
        ASSERT_NEAR(g_after.cov[i * n + i], want, 64.0 * T_EPS * want);
        inflated += (want > 2.0 * before);
        if (capped) {
            ASSERT_NEAR(g_after.cov[i * n + i], p0, 64.0 * T_EPS * p0);
        }
    }
    assert_true(inflated > 0);
    /* still positive definite, and the filter carries on */
    {
        static double a[NMAX * NMAX];
        for (int i = 0; i < n * n; ++i) {
            a[i] = (double)g_after.cov[i];
        }
        assert_true(is_pd(a, n));
    }
    expect_next_used(&g_work, "after the inflation");
}

static void test_divergence_inflation(void **state)
{
    (void)state;
    divergence_case(0);
    divergence_case(1);
}

/* Corrupt the covariance through the struct: the step reports
 * MAGCAL_REJ_COVARIANCE with MAGCAL_FLAG_COV_REPAIRED, the estimate stays,
 * and the filter carries on with a finite, positive definite covariance. */
static void covariance_repair(uint8_t transform)
{
    rig_init_unchecked_ut(&g_master, MAGCAL_MODEL_18, 0, SEED + 10u, transform);
    rig_warm(&g_master, WARM_SAMPLES);
    /* The measurement transform tests the diagonal every step and the whole
     * factorisation every MAGCAL_PD_CHECK_INTERVAL samples (an indefinite
     * P with a positive diagonal, case 4, shows there): the corrupted step
     * is one of those. */
    while (transform == MAGCAL_UKF_MEASUREMENT &&
           (g_master.f.track.counters.samples + 1u) % MAGCAL_PD_CHECK_INTERVAL != 0u) {
        magcal_sample_t s;
        magcal_result_t r;
        rig_next(&g_master, &s);
        (void)rig_step(&g_master, &s, &r);
    }
    const int n = (int)MAGCAL_MODEL_18;
    for (int c = 0; c < 5; ++c) {
        magcal_sample_t s;
        magcal_result_t r;
        fresh_case(&s);
        magcal_real_t *p = g_work.f.e.P;
        switch (c) {
        case 0: p[0] = (magcal_real_t)-1.0; break;                          /* negative variance */
        case 1: p[(n - 1) * n + (n - 1)] = (magcal_real_t)T_NAN; break;      /* NaN variance */
        case 2: p[4 * n + 4] = (magcal_real_t)T_INF; break;                  /* infinite variance */
        case 3: p[5 * n + 5] = (magcal_real_t)0.0; break;                    /* singular */
        default: {                                                          /* indefinite, |rho| = 2 */
            const magcal_real_t v = (magcal_real_t)(2.0 * sqrt((double)p[0] * (double)p[n + 1]));
            p[1 * n + 0] = v;
            p[0 * n + 1] = v;
            break;
        }
        }
        magcal_estimate_t e0, e1;
        EXPECT_ST(magcal_get_estimate(&g_work.f, &e0), MAGCAL_OK);
        const magcal_status_t st = rig_step(&g_work, &s, &r);
        assert_int_equal(st, MAGCAL_REJ_COVARIANCE);
        assert_true((r.flags & MAGCAL_FLAG_COV_REPAIRED) != 0u);
        EXPECT_ST(magcal_get_estimate(&g_work.f, &e1), MAGCAL_OK);
        assert_true(est_values_equal(&e0, &e1));
        take(&g_work.f, &g_after);
        take(&g_master.f, &g_before); /* the filter before the corruption */
        check_counters("covariance repair", &g_before.cnt, &g_after.cnt, magcal_reject_index(MAGCAL_REJ_COVARIANCE));
        /* The repaired covariance: finite, symmetric, positive definite. */
        {
            static double a[NMAX * NMAX];
            for (int i = 0; i < n * n; ++i) {
                a[i] = (double)g_after.cov[i];
                assert_true(isfinite(a[i]));
            }
            for (int i = 0; i < n; ++i) {
                for (int j = 0; j < n; ++j) {
                    assert_true(a[i * n + j] == a[j * n + i]);
                }
            }
            assert_true(is_pd(a, n));
        }
        /* and the filter carries on. */
        int used = 0;
        for (int k = 0; k < 60; ++k) {
            rig_next(&g_work, &s);
            const magcal_status_t sk = rig_step(&g_work, &s, &r);
            used += (sk == MAGCAL_OK);
            assert_true(sk != MAGCAL_REJ_COVARIANCE && sk != MAGCAL_REJ_NUMERIC);
            take(&g_work.f, &g_after);
            for (int i = 0; i < 3; ++i) {
                assert_true(isfinite(g_after.est.bias_nT[i]) && isfinite(g_after.est.bias_sigma_nT[i]));
            }
            for (int i = 0; i < 6; ++i) {
                assert_true(isfinite(g_after.est.D[i]) && isfinite(g_after.est.D_sigma[i]));
            }
            for (int i = 0; i < 9; ++i) {
                assert_true(isfinite(g_after.est.K_nT[i / 3][i % 3]) && isfinite(g_after.est.K_sigma_nT[i / 3][i % 3]));
            }
            for (int i = 0; i < n * n; ++i) {
                assert_true(isfinite(g_after.cov[i]));
            }
        }
        assert_true(used >= 57);
    }
}

static void test_covariance_repair(void **state)
{
    (void)state;
    covariance_repair(MAGCAL_UKF_MEASUREMENT);
    covariance_repair(MAGCAL_UKF_STATE);
}

/* Check the estimate against the plausibility bounds of the configuration. */
static void check_in_bounds(const magcal_config_t *c, const magcal_estimate_t *e)
{
    const double tol_b = (double)c->max_bias_nT * 8.0 * T_EPS;
    for (int i = 0; i < 3; ++i) {
        if (!(fabs((double)e->bias_nT[i]) <= (double)c->max_bias_nT + tol_b)) {
            fail_msg("|bias[%d]| = %.9g beyond %.9g", i, fabs((double)e->bias_nT[i]), (double)c->max_bias_nT);
        }
    }
    const double tol_k = (double)c->max_k_nT * 8.0 * T_EPS;
    for (int i = 0; i < 3; ++i) {
        for (int j = 0; j < 3; ++j) {
            if (!(fabs((double)e->K_nT[i][j]) <= (double)c->max_k_nT + tol_k)) {
                fail_msg("|K[%d][%d]| = %.9g beyond %.9g", i, j, fabs((double)e->K_nT[i][j]), (double)c->max_k_nT);
            }
        }
    }
    double d[6], ev[3];
    for (int i = 0; i < 6; ++i) {
        d[i] = (double)e->D[i];
    }
    eig_i_plus_d(d, ev);
    const double tol_e = 64.0 * T_EPS;
    for (int i = 0; i < 3; ++i) {
        if (!(ev[i] >= (double)c->eig_min - tol_e && ev[i] <= (double)c->eig_max + tol_e)) {
            fail_msg("eigenvalue %.9g of I + D outside [%.9g, %.9g]", ev[i], (double)c->eig_min, (double)c->eig_max);
        }
    }
}

static int g_saw_shortened, g_saw_bounds;

/* Truth outside tight bounds: the estimate never leaves them. */
static void bounds_case(magcal_model_t model, int which)
{
    magcal_config_t cfg;
    synth_config_t sc;
    test_config(&cfg, model, 0);
    rig_synth_config(&sc, model, 0, SEED + 11u + (uint64_t)which);
    switch (which) {
    case 0: cfg.max_bias_nT = (magcal_real_t)500.0; break;  /* truth up to 2,500 nT */
    case 1:                                                /* truth eigenvalues about 0.97-1.05 */
        cfg.eig_min = (magcal_real_t)0.99;
        cfg.eig_max = (magcal_real_t)1.01;
        break;
    default: cfg.max_k_nT = (magcal_real_t)500.0; break;    /* truth |K| up to 2,600 nT */
    }
    rig_start(&g_master, &cfg, &sc);
    uint32_t n_bounds = 0u;
    int shortened = 0;
    for (int k = 0; k < BOUNDS_SAMPLES; ++k) {
        magcal_sample_t s;
        magcal_result_t r;
        rig_next(&g_master, &s);
        magcal_estimate_t e0, e1;
        EXPECT_ST(magcal_get_estimate(&g_master.f, &e0), MAGCAL_OK);
        const magcal_status_t st = rig_step(&g_master, &s, &r);
        EXPECT_ST(magcal_get_estimate(&g_master.f, &e1), MAGCAL_OK);
        if (st == MAGCAL_REJ_BOUNDS) {
            ++n_bounds;
            assert_true(est_values_equal(&e0, &e1));
        }
        if (r.flags & MAGCAL_FLAG_STEP_SHORTENED) {
            assert_int_equal(st, MAGCAL_OK);
            ++shortened;
        }
        check_in_bounds(&cfg, &e1);
    }
    magcal_counters_t cnt;
    EXPECT_ST(magcal_get_counters(&g_master.f, &cnt), MAGCAL_OK);
    assert_int_equal(cnt.rejected[magcal_reject_index(MAGCAL_REJ_BOUNDS)], n_bounds);
    assert_true(shortened > 0 || n_bounds > 0u);
    g_saw_shortened |= shortened > 0;
    g_saw_bounds |= n_bounds > 0u;
}

static void test_bounds(void **state)
{
    (void)state;
    g_saw_shortened = g_saw_bounds = 0;
    bounds_case(MAGCAL_MODEL_9, 0);
    bounds_case(MAGCAL_MODEL_9, 1);
    bounds_case(MAGCAL_MODEL_18, 2);
    bounds_case(MAGCAL_MODEL_18, 0);
    assert_true(g_saw_shortened);
    assert_true(g_saw_bounds);
}

/* A raw field that the current calibration maps to (almost) zero: the
 * magnitude has no direction, MAGCAL_REJ_NUMERIC. */
static void test_numeric_zero_field(void **state)
{
    (void)state;
    master_warm();
    for (int k = 0; k < 3; ++k) {
        magcal_sample_t s;
        magcal_result_t r;
        magcal_estimate_t e;
        fresh_case(&s);
        EXPECT_ST(magcal_get_estimate(&g_work.f, &e), MAGCAL_OK);
        /* (I + D) B = b + K u  =>  B = (I + D)^-1 (b + K u) */
        const double m[3][3] = {{1.0 + (double)e.D[0], (double)e.D[3], (double)e.D[4]},
                                {(double)e.D[3], 1.0 + (double)e.D[1], (double)e.D[5]},
                                {(double)e.D[4], (double)e.D[5], 1.0 + (double)e.D[2]}};
        double v[3], b[3];
        for (int i = 0; i < 3; ++i) {
            v[i] = (double)e.bias_nT[i];
            for (int j = 0; j < 3; ++j) {
                v[i] += (double)e.K_nT[i][j] * (double)s.duty[j];
            }
        }
        solve3(m, v, b);
        for (int i = 0; i < 3; ++i) {
            /* k = 1, 2: a few nT off zero, still degenerate */
            s.b_nT[i] = (magcal_real_t)(b[i] + (double)k * 3.0 * (i == k ? 1.0 : 0.0));
        }
        expect_rejection(&g_work, "corrected field ~0", &s, MAGCAL_REJ_NUMERIC, COV_SAME_OR_GROWN, 1.0, &r);
        expect_next_used(&g_work, "after a zero corrected field");
    }
}

/* A converged filter and a reading 20,000 nT off on one axis, the duties
 * unchanged: the reading test rejects it as a spike (its own status and
 * counter), and the next reading is used. */
static void test_spike_reading(void **state)
{
    (void)state;
    master_warm();
    for (int axis = 0; axis < 3; ++axis) {
        magcal_sample_t s;
        magcal_result_t r;
        fresh_case(&s);
        s.b_nT[axis] += (magcal_real_t)20000.0;
        expect_rejection(&g_work, "spike", &s, MAGCAL_REJ_SPIKE, COV_SAME_OR_GROWN, 1.0, &r);
        assert_true((r.flags & MAGCAL_FLAG_CAL_VALID) == 0u);
    }
}

/* A huge raw field within a huge configured range: |B_cal|^2 overflows. */
static void test_numeric_overflow(void **state)
{
    (void)state;
    magcal_config_t cfg;
    synth_config_t sc;
    test_config(&cfg, MAGCAL_MODEL_18, 0);
    cfg.sensor_range_nT = (magcal_real_t)T_REAL_MAX;
    rig_synth_config(&sc, MAGCAL_MODEL_18, 0, SEED + 21u);
    rig_start(&g_master, &cfg, &sc);
    rig_warm(&g_master, WARM_SAMPLES / 3);
    for (int axis = 0; axis < 3; ++axis) {
        magcal_sample_t s;
        magcal_result_t r;
        fresh_case(&s);
        s.b_nT[axis] = (magcal_real_t)(T_REAL_MAX / 4.0);
        expect_rejection(&g_work, "overflowing field", &s, MAGCAL_REJ_NUMERIC, COV_SAME_OR_GROWN, 1.0, &r);
        assert_true((r.flags & MAGCAL_FLAG_CAL_VALID) == 0u);
        expect_next_used(&g_work, "after an overflowing field");
    }
}

/* A covariance that factorises but whose sigma points overflow (corrupted
 * through the struct): the predicted variance is not finite. */
static void test_numeric_huge_covariance(void **state)
{
    (void)state;
    rig_init_unchecked(&g_master, MAGCAL_MODEL_18, 0, SEED + 22u);
    rig_warm(&g_master, WARM_SAMPLES / 3);
    magcal_sample_t s;
    magcal_result_t r;
    fresh_case(&s);
    /* the 3 sigma directions of the measurement transform (gamma^2 = 3)
     * overflow from half the largest number on */
    g_work.f.e.P[0] = (magcal_real_t)(T_REAL_MAX / 2.0);
    magcal_estimate_t e0, e1;
    EXPECT_ST(magcal_get_estimate(&g_work.f, &e0), MAGCAL_OK);
    const magcal_status_t st = rig_step(&g_work, &s, &r);
    assert_int_equal(st, MAGCAL_REJ_NUMERIC);
    EXPECT_ST(magcal_get_estimate(&g_work.f, &e1), MAGCAL_OK);
    assert_true(est_values_equal(&e0, &e1));
    take(&g_work.f, &g_after);
    take(&g_master.f, &g_before);
    check_counters("huge covariance", &g_before.cnt, &g_after.cnt, magcal_reject_index(MAGCAL_REJ_NUMERIC));
}

/* ------------------------------------------------------------------------
 * Configuration
 * ------------------------------------------------------------------------ */

#define NO_FIELD ((size_t)-1)
typedef struct {
    const char *name;
    magcal_model_t model;
    size_t off1;
    double v1;
    size_t off2;
    double v2;
    magcal_status_t expect;
} cfg_case_t;

#define OFF(field) offsetof(magcal_config_t, field)
#define C1(field, v, code) {#field " = " #v, MAGCAL_MODEL_18, OFF(field), (double)(v), NO_FIELD, 0.0, code}
#define C1M(model, field, v, code) {"model " #model ": " #field " = " #v, model, OFF(field), (double)(v), NO_FIELD, 0.0, code}
#define C2(f1, v1, f2, v2, code) \
    {#f1 " = " #v1 ", " #f2 " = " #v2, MAGCAL_MODEL_18, OFF(f1), (double)(v1), OFF(f2), (double)(v2), code}

static const cfg_case_t k_cfg_cases[] = {
    C1(field_norm_nT, T_NAN, MAGCAL_ERR_CFG_FIELD_NORM),
    C1(field_norm_nT, T_INF, MAGCAL_ERR_CFG_FIELD_NORM),
    C1(field_norm_nT, -T_INF, MAGCAL_ERR_CFG_FIELD_NORM),
    C1(field_norm_nT, 0.0, MAGCAL_ERR_CFG_FIELD_NORM),
    C1(field_norm_nT, -50000.0, MAGCAL_ERR_CFG_FIELD_NORM),
    C1(field_norm_nT, 999.0, MAGCAL_ERR_CFG_FIELD_NORM),
    C1(field_norm_nT, 200001.0, MAGCAL_ERR_CFG_FIELD_NORM),
    C1(field_norm_nT, 1000.0, MAGCAL_OK),
    C1(field_norm_nT, 200000.0, MAGCAL_OK),

    C1(sensor_noise_nT[0], 0.0, MAGCAL_ERR_CFG_SENSOR_NOISE),
    C1(sensor_noise_nT[1], -100.0, MAGCAL_ERR_CFG_SENSOR_NOISE),
    C1(sensor_noise_nT[2], T_NAN, MAGCAL_ERR_CFG_SENSOR_NOISE),
    C1(sensor_noise_nT[0], T_INF, MAGCAL_ERR_CFG_SENSOR_NOISE),
    C1(sensor_noise_nT[1], 10001.0, MAGCAL_ERR_CFG_SENSOR_NOISE),
    C1(sensor_noise_nT[2], -T_INF, MAGCAL_ERR_CFG_SENSOR_NOISE),
    C1(sensor_noise_nT[2], 10000.0, MAGCAL_OK),
    C1(sensor_noise_nT[0], 0.2, MAGCAL_OK), /* the float32 floor at 50,000 nT (test_float32_noise_floor) */

    C1(ref_sigma_nT, -1.0, MAGCAL_ERR_CFG_REF_SIGMA),
    C1(ref_sigma_nT, T_NAN, MAGCAL_ERR_CFG_REF_SIGMA),
    C1(ref_sigma_nT, T_INF, MAGCAL_ERR_CFG_REF_SIGMA),
    C1(ref_sigma_nT, 10001.0, MAGCAL_ERR_CFG_REF_SIGMA),
    C1(ref_sigma_rel, -0.01, MAGCAL_ERR_CFG_REF_SIGMA),
    C1(ref_sigma_rel, 0.11, MAGCAL_ERR_CFG_REF_SIGMA),
    C1(ref_sigma_rel, T_NAN, MAGCAL_ERR_CFG_REF_SIGMA),
    C1(ref_sigma_rel, T_INF, MAGCAL_ERR_CFG_REF_SIGMA),
    C1(ref_sigma_nT, 0.0, MAGCAL_OK),
    C1(ref_sigma_nT, 10000.0, MAGCAL_OK),
    C1(ref_sigma_rel, 0.1, MAGCAL_OK),

    C1(bias_rw_nT_sqrt_s, -1.0, MAGCAL_ERR_CFG_PROCESS_NOISE),
    C1(bias_rw_nT_sqrt_s, T_NAN, MAGCAL_ERR_CFG_PROCESS_NOISE),
    C1(bias_rw_nT_sqrt_s, T_INF, MAGCAL_ERR_CFG_PROCESS_NOISE),
    C1(d_rw_sqrt_s, -1e-9, MAGCAL_ERR_CFG_PROCESS_NOISE),
    C1(d_rw_sqrt_s, T_NAN, MAGCAL_ERR_CFG_PROCESS_NOISE),
    C1(d_rw_sqrt_s, T_INF, MAGCAL_ERR_CFG_PROCESS_NOISE),
    C1(k_rw_nT_sqrt_s, -0.01, MAGCAL_ERR_CFG_PROCESS_NOISE),
    C1(k_rw_nT_sqrt_s, T_NAN, MAGCAL_ERR_CFG_PROCESS_NOISE),
    C1(k_rw_nT_sqrt_s, T_INF, MAGCAL_ERR_CFG_PROCESS_NOISE),
    C1(bias_rw_nT_sqrt_s, 0.0, MAGCAL_OK),
    C1(d_rw_sqrt_s, 0.0, MAGCAL_OK),
    C1(k_rw_nT_sqrt_s, 0.0, MAGCAL_OK),

    C1(gate_nis, T_NAN, MAGCAL_ERR_CFG_GATE),
    C1(gate_nis, T_INF, MAGCAL_ERR_CFG_GATE),
    C1(gate_nis, 0.999, MAGCAL_ERR_CFG_GATE),
    C1(gate_nis, 0.0, MAGCAL_ERR_CFG_GATE),
    C1(gate_nis, -25.0, MAGCAL_ERR_CFG_GATE),
    C1(gate_nis, 1.0, MAGCAL_OK),

    C1(ukf_alpha, 0.0, MAGCAL_ERR_CFG_UKF),
    C1(ukf_alpha, -1.0, MAGCAL_ERR_CFG_UKF),
    C1(ukf_alpha, 2.001, MAGCAL_ERR_CFG_UKF),
    C1(ukf_alpha, T_NAN, MAGCAL_ERR_CFG_UKF),
    C1(ukf_alpha, T_INF, MAGCAL_ERR_CFG_UKF),
    C1(ukf_beta, -0.001, MAGCAL_ERR_CFG_UKF),
    C1(ukf_beta, T_NAN, MAGCAL_ERR_CFG_UKF),
    C1(ukf_beta, T_INF, MAGCAL_ERR_CFG_UKF),
    C1(ukf_kappa, T_NAN, MAGCAL_ERR_CFG_UKF),
    C1(ukf_kappa, T_INF, MAGCAL_ERR_CFG_UKF),
    C1(ukf_kappa, -T_INF, MAGCAL_ERR_CFG_UKF),
    C1(ukf_kappa, -1.0, MAGCAL_ERR_CFG_UKF),        /* lambda = -1: negative central weight */
    C2(ukf_alpha, 2.0, ukf_beta, 2.0, MAGCAL_ERR_CFG_UKF), /* Wc0 = 3/4 + 1 - 4 + 2 < 0 */
    C2(ukf_alpha, 2.0, ukf_beta, 3.0, MAGCAL_OK),          /* Wc0 = 3/4 */
    C2(ukf_alpha, 0.5, ukf_kappa, 54.0, MAGCAL_OK),        /* lambda = 0.25 * 72 - 18 = 0 */

    C1(init_bias_sigma_nT, 0.0, MAGCAL_ERR_CFG_INITIAL_SIGMA),
    C1(init_bias_sigma_nT, -1.0, MAGCAL_ERR_CFG_INITIAL_SIGMA),
    C1(init_bias_sigma_nT, T_NAN, MAGCAL_ERR_CFG_INITIAL_SIGMA),
    C1(init_bias_sigma_nT, T_INF, MAGCAL_ERR_CFG_INITIAL_SIGMA),
    C1(init_d_sigma, 0.0, MAGCAL_ERR_CFG_INITIAL_SIGMA),
    C1(init_d_sigma, -0.05, MAGCAL_ERR_CFG_INITIAL_SIGMA),
    C1(init_d_sigma, T_NAN, MAGCAL_ERR_CFG_INITIAL_SIGMA),
    C1(init_d_sigma, T_INF, MAGCAL_ERR_CFG_INITIAL_SIGMA),
    C1(init_k_sigma_nT, 0.0, MAGCAL_ERR_CFG_INITIAL_SIGMA),
    C1(init_k_sigma_nT, -2000.0, MAGCAL_ERR_CFG_INITIAL_SIGMA),
    C1(init_k_sigma_nT, T_NAN, MAGCAL_ERR_CFG_INITIAL_SIGMA),
    C1(init_k_sigma_nT, T_INF, MAGCAL_ERR_CFG_INITIAL_SIGMA),

    C1(init_bias_nT[0], T_NAN, MAGCAL_ERR_CFG_INITIAL_STATE),
    C1(init_bias_nT[1], T_INF, MAGCAL_ERR_CFG_INITIAL_STATE),
    C1(init_bias_nT[2], 20001.0, MAGCAL_ERR_CFG_INITIAL_STATE),
    C1(init_bias_nT[0], -20001.0, MAGCAL_ERR_CFG_INITIAL_STATE),
    C1(init_D[0], T_NAN, MAGCAL_ERR_CFG_INITIAL_STATE),
    C1(init_D[5], T_INF, MAGCAL_ERR_CFG_INITIAL_STATE),
    C1(init_D[0], -0.6, MAGCAL_ERR_CFG_INITIAL_STATE), /* eigenvalue 0.4 */
    C1(init_D[2], 1.5, MAGCAL_ERR_CFG_INITIAL_STATE),  /* eigenvalue 2.5 */
    C1(init_D[3], 0.7, MAGCAL_ERR_CFG_INITIAL_STATE),  /* eigenvalues 0.3, 1.7 */
    C1(init_K_nT[0][0], T_NAN, MAGCAL_ERR_CFG_INITIAL_STATE),
    C1(init_K_nT[1][2], T_INF, MAGCAL_ERR_CFG_INITIAL_STATE),
    C1(init_K_nT[2][1], -20001.0, MAGCAL_ERR_CFG_INITIAL_STATE),
    C1(init_bias_nT[1], 20000.0, MAGCAL_OK),
    C1(init_D[0], 0.5, MAGCAL_OK),
    C1(init_D[4], 0.4, MAGCAL_OK),
    C1(init_K_nT[2][0], 20000.0, MAGCAL_OK),
    C1M(MAGCAL_MODEL_12, init_K_nT[1][1], 20001.0, MAGCAL_ERR_CFG_INITIAL_STATE),
    C1M(MAGCAL_MODEL_12, init_K_nT[0][1], 1e9, MAGCAL_OK),  /* entry model 12 lacks: ignored */
    C1M(MAGCAL_MODEL_9, init_K_nT[0][0], -1e9, MAGCAL_OK),  /* model 9 has no K: ignored */

    C1(max_bias_nT, 0.0, MAGCAL_ERR_CFG_BOUNDS),
    C1(max_bias_nT, -1.0, MAGCAL_ERR_CFG_BOUNDS),
    C1(max_bias_nT, T_NAN, MAGCAL_ERR_CFG_BOUNDS),
    C1(max_k_nT, 0.0, MAGCAL_ERR_CFG_BOUNDS),
    C1(max_k_nT, -20000.0, MAGCAL_ERR_CFG_BOUNDS),
    C1(max_k_nT, T_NAN, MAGCAL_ERR_CFG_BOUNDS),
    C1(eig_min, 0.0, MAGCAL_ERR_CFG_BOUNDS),
    C1(eig_min, -0.5, MAGCAL_ERR_CFG_BOUNDS),
    C1(eig_min, T_NAN, MAGCAL_ERR_CFG_BOUNDS),
    C1(eig_max, T_NAN, MAGCAL_ERR_CFG_BOUNDS),
    C2(eig_min, 1.5, eig_max, 1.5, MAGCAL_ERR_CFG_BOUNDS),
    C2(eig_min, 1.9, eig_max, 0.6, MAGCAL_ERR_CFG_BOUNDS),
    C2(eig_min, 0.9, eig_max, 1.1, MAGCAL_OK),

    C1(sensor_range_nT, 0.0, MAGCAL_ERR_CFG_SENSOR_RANGE),
    C1(sensor_range_nT, -100000.0, MAGCAL_ERR_CFG_SENSOR_RANGE),
    C1(sensor_range_nT, T_NAN, MAGCAL_ERR_CFG_SENSOR_RANGE),
    C1(sensor_range_nT, T_INF, MAGCAL_ERR_CFG_SENSOR_RANGE),

    C1(href_min_nT, 0.0, MAGCAL_ERR_CFG_HREF_RANGE),
    C1(href_min_nT, -10000.0, MAGCAL_ERR_CFG_HREF_RANGE),
    C1(href_min_nT, T_NAN, MAGCAL_ERR_CFG_HREF_RANGE),
    C1(href_max_nT, T_NAN, MAGCAL_ERR_CFG_HREF_RANGE),
    C1(href_max_nT, T_INF, MAGCAL_ERR_CFG_HREF_RANGE),
    C2(href_min_nT, 50000.0, href_max_nT, 50000.0, MAGCAL_ERR_CFG_HREF_RANGE),
    C2(href_min_nT, 60000.0, href_max_nT, 40000.0, MAGCAL_ERR_CFG_HREF_RANGE),
    C2(href_min_nT, 1.0, href_max_nT, 1e6, MAGCAL_OK),

    C1(max_gap_s, 0.0, MAGCAL_ERR_CFG_TIME),
    C1(max_gap_s, -1.0, MAGCAL_ERR_CFG_TIME),
    C1(max_gap_s, T_NAN, MAGCAL_ERR_CFG_TIME),
    C1(max_gap_s, T_INF, MAGCAL_ERR_CFG_TIME),
    C1(max_gap_s, 0.001, MAGCAL_OK),

    C1(conv_bias_sigma_nT, 0.0, MAGCAL_ERR_CFG_CONVERGENCE),
    C1(conv_bias_sigma_nT, -50.0, MAGCAL_ERR_CFG_CONVERGENCE),
    C1(conv_bias_sigma_nT, T_NAN, MAGCAL_ERR_CFG_CONVERGENCE),
    C1(conv_bias_sigma_nT, T_INF, MAGCAL_ERR_CFG_CONVERGENCE),
    C1(conv_d_sigma, 0.0, MAGCAL_ERR_CFG_CONVERGENCE),
    C1(conv_d_sigma, -0.002, MAGCAL_ERR_CFG_CONVERGENCE),
    C1(conv_d_sigma, T_NAN, MAGCAL_ERR_CFG_CONVERGENCE),
    C1(conv_d_sigma, T_INF, MAGCAL_ERR_CFG_CONVERGENCE),
    C1(conv_k_sigma_nT, 0.0, MAGCAL_ERR_CFG_CONVERGENCE),
    C1(conv_k_sigma_nT, -100.0, MAGCAL_ERR_CFG_CONVERGENCE),
    C1(conv_k_sigma_nT, T_NAN, MAGCAL_ERR_CFG_CONVERGENCE),
    C1(conv_k_sigma_nT, T_INF, MAGCAL_ERR_CFG_CONVERGENCE),

    C1(divergence_inflation, T_NAN, MAGCAL_ERR_CFG_DIVERGENCE),
    C1(divergence_inflation, T_INF, MAGCAL_ERR_CFG_DIVERGENCE),
    C1(divergence_inflation, 0.999, MAGCAL_ERR_CFG_DIVERGENCE),
    C1(divergence_inflation, 0.0, MAGCAL_ERR_CFG_DIVERGENCE),
    C1(divergence_inflation, -100.0, MAGCAL_ERR_CFG_DIVERGENCE),
    C1(divergence_inflation, 1.0, MAGCAL_OK),
    C1(max_gap_s, 1e9, MAGCAL_OK), /* 31 years: finite and positive */

    C1(jump_threshold, 0.5, MAGCAL_ERR_CFG_ADAPT_JUMP),
    C1(jump_threshold, T_NAN, MAGCAL_ERR_CFG_ADAPT_JUMP),
    C1(spike_threshold, -1.0, MAGCAL_ERR_CFG_ADAPT_SPIKE),
    C1(spike_threshold, 1.5, MAGCAL_ERR_CFG_ADAPT_SPIKE),
    C1(spike_threshold, T_INF, MAGCAL_ERR_CFG_ADAPT_SPIKE),
    C1(spike_threshold, 0.0, MAGCAL_OK),
    C1(noise_scale_min, 0.0, MAGCAL_ERR_CFG_ADAPT_NOISE),
    C1(noise_scale_min, 1.5, MAGCAL_ERR_CFG_ADAPT_NOISE),
    C1(noise_scale_max, 0.9, MAGCAL_ERR_CFG_ADAPT_NOISE),
    C1(noise_scale_max, 101.0, MAGCAL_ERR_CFG_ADAPT_NOISE),
    C1(noise_scale_max, T_NAN, MAGCAL_ERR_CFG_ADAPT_NOISE),
    C1(drift_rw_max, 0.5, MAGCAL_ERR_CFG_ADAPT_DRIFT),
    C1(drift_rw_max, T_NAN, MAGCAL_ERR_CFG_ADAPT_DRIFT),
    C1(fit_lag_llr, 0.5, MAGCAL_ERR_CFG_ADAPT_FIT),
    C1(fit_autocorr, 0.0, MAGCAL_ERR_CFG_ADAPT_FIT),
    C1(fit_autocorr, 1.5, MAGCAL_ERR_CFG_ADAPT_FIT),
    C1(fit_autocorr, T_NAN, MAGCAL_ERR_CFG_ADAPT_FIT),
};

static magcal_filter_t g_fz, g_fi;

/* init with cfg must give expect; on failure both a zero-filled object and
 * one that was initialised before are left not initialised. */
static void check_init(const char *name, const magcal_config_t *cfg, magcal_status_t expect)
{
    magcal_config_t good;
    magcal_sample_t s;
    magcal_result_t r;
    synth_t gen;
    synth_config_t sc;
    synth_sample_t raw;
    synth_default_config(&sc, SEED, 1);
    synth_init(&gen, &sc);
    synth_next(&gen, &raw);
    to_sample(&raw, &s);

    memset(&g_fz, 0, sizeof(g_fz));
    const magcal_status_t st = note(magcal_init(&g_fz, cfg));
    if (st != expect) {
        fail_msg("%s: init gave %s, expected %s", name, magcal_status_str(st), magcal_status_str(expect));
    }
    if (magcal_config_default(&good, cfg->model) != MAGCAL_OK) {
        EXPECT_ST(magcal_config_default(&good, MAGCAL_MODEL_18), MAGCAL_OK);
    }
    EXPECT_ST(magcal_init(&g_fi, &good), MAGCAL_OK);
    EXPECT_ST(magcal_init(&g_fi, cfg), expect);
    if (expect == MAGCAL_OK) {
        /* initialised: the sample reaches the checks (lag 1 with torquers has no duty history yet) */
        const magcal_status_t want =
            (cfg->duty_lag == 1u && cfg->model != MAGCAL_MODEL_9) ? MAGCAL_REJ_NO_DUTY_HISTORY : MAGCAL_OK;
        EXPECT_ST(magcal_step(&g_fz, &s, &r), want);
        EXPECT_ST(magcal_step(&g_fi, &s, &r), want);
    } else {
        const magcal_status_t s1 = note(magcal_step(&g_fz, &s, &r));
        const magcal_status_t s2 = note(magcal_step(&g_fi, &s, &r));
        if (s1 != MAGCAL_ERR_NOT_INIT || s2 != MAGCAL_ERR_NOT_INIT) {
            fail_msg("%s: after a refused init, step gave %s and %s", name, magcal_status_str(s1),
                     magcal_status_str(s2));
        }
    }
}

static void set_real(magcal_config_t *cfg, size_t off, double v)
{
    magcal_real_t x = (magcal_real_t)v;
    memcpy((char *)cfg + off, &x, sizeof(x));
}

static void test_config_fields(void **state)
{
    (void)state;
    for (size_t k = 0; k < sizeof(k_cfg_cases) / sizeof(k_cfg_cases[0]); ++k) {
        const cfg_case_t *c = &k_cfg_cases[k];
        magcal_config_t cfg;
        EXPECT_ST(magcal_config_default(&cfg, c->model), MAGCAL_OK);
        set_real(&cfg, c->off1, c->v1);
        if (c->off2 != NO_FIELD) {
            set_real(&cfg, c->off2, c->v2);
        }
        check_init(c->name, &cfg, c->expect);
    }
}

/* The integer settings of the self-checks (windows) and MAGCAL_LAG_AUTO. */
static void test_config_adapt_windows(void **state)
{
    (void)state;
    magcal_config_t cfg;
    EXPECT_ST(magcal_config_default(&cfg, MAGCAL_MODEL_18), MAGCAL_OK);
    cfg.duty_lag = (uint8_t)MAGCAL_LAG_AUTO;
    check_init("duty_lag = auto", &cfg, MAGCAL_OK);
    EXPECT_ST(magcal_config_default(&cfg, MAGCAL_MODEL_18), MAGCAL_OK);
    cfg.jump_window = 0u; /* off */
    cfg.noise_window = 0u;
    cfg.drift_window = 0u;
    check_init("self-checks off", &cfg, MAGCAL_OK);
    EXPECT_ST(magcal_config_default(&cfg, MAGCAL_MODEL_18), MAGCAL_OK);
    cfg.jump_window = 100001u;
    check_init("jump_window", &cfg, MAGCAL_ERR_CFG_ADAPT_JUMP);
    EXPECT_ST(magcal_config_default(&cfg, MAGCAL_MODEL_18), MAGCAL_OK);
    cfg.noise_window = 100001u;
    check_init("noise_window", &cfg, MAGCAL_ERR_CFG_ADAPT_NOISE);
    EXPECT_ST(magcal_config_default(&cfg, MAGCAL_MODEL_18), MAGCAL_OK);
    cfg.drift_window = 1000001u;
    check_init("drift_window", &cfg, MAGCAL_ERR_CFG_ADAPT_DRIFT);
    EXPECT_ST(magcal_config_default(&cfg, MAGCAL_MODEL_18), MAGCAL_OK);
    cfg.fit_window = 0u;
    check_init("fit_window", &cfg, MAGCAL_ERR_CFG_ADAPT_FIT);
}

/* Issue 14: a bad term setting is refused at init (MAGCAL_ERR_CFG_TERMS);
 * an enabled term's input NaN with nothing held is MAGCAL_REJ_AUX_MISSING,
 * infinite or out of range MAGCAL_REJ_AUX_RANGE, and neither changes the
 * estimate (test/unit/test_terms.c tests the terms themselves). */
static void test_config_terms(void **state)
{
    (void)state;
    magcal_config_t cfg;
    EXPECT_ST(magcal_config_default(&cfg, MAGCAL_MODEL_9), MAGCAL_OK);
    cfg.aux.terms = 0x20u; /* no such term */
    check_init("aux.terms 0x20", &cfg, MAGCAL_ERR_CFG_TERMS);
    EXPECT_ST(magcal_config_default(&cfg, MAGCAL_MODEL_9), MAGCAL_OK);
    cfg.aux.temp_scale_C = (magcal_real_t)0.0;
    check_init("aux.temp_scale_C 0", &cfg, MAGCAL_ERR_CFG_TERMS);
    EXPECT_ST(magcal_config_default(&cfg, MAGCAL_MODEL_9), MAGCAL_OK);
    cfg.aux.init_temp_bias_sigma_nT_C = (magcal_real_t)NAN;
    check_init("aux.init_temp_bias_sigma_nT_C NaN", &cfg, MAGCAL_ERR_CFG_TERMS);
    if (MAGCAL_MAX_TERM_STATES_COMPILED < 3) {
        /* the largest model compiled: its state count plus 3 exceeds the
         * states compiled in (a smaller model may still fit the terms) */
        EXPECT_ST(magcal_config_default(&cfg, (magcal_model_t)MAGCAL_MAX_MODEL), MAGCAL_OK);
        cfg.aux.terms = (uint8_t)MAGCAL_TERM_TEMP_BIAS;
        check_init("aux.terms without term states", &cfg, MAGCAL_ERR_CFG_TERMS);
        skip();
    }
    EXPECT_ST(magcal_config_default(&cfg, MAGCAL_MODEL_9), MAGCAL_OK);
    cfg.aux.terms = (uint8_t)MAGCAL_TERM_TEMP_BIAS;
    cfg.aux.hold_s = (magcal_real_t)0.0;
    EXPECT_ST(magcal_init(&g_fz, &cfg), MAGCAL_OK);
    synth_t gen;
    synth_config_t sc;
    synth_sample_t raw;
    synth_default_config(&sc, SEED, 0);
    synth_init(&gen, &sc);
    magcal_sample_t s;
    magcal_result_t r;
    magcal_estimate_t e0, e1;
    synth_next(&gen, &raw);
    to_sample(&raw, &s);
    s.temp_C = (magcal_real_t)NAN;
    EXPECT_ST(magcal_get_estimate(&g_fz, &e0), MAGCAL_OK);
    EXPECT_ST(magcal_step(&g_fz, &s, &r), MAGCAL_REJ_AUX_MISSING);
    s.t_us += US_PER_S;
    s.temp_C = (magcal_real_t)INFINITY;
    EXPECT_ST(magcal_step(&g_fz, &s, &r), MAGCAL_REJ_AUX_RANGE);
    s.t_us += US_PER_S;
    s.temp_C = cfg.aux.temp_max_C + (magcal_real_t)1.0;
    EXPECT_ST(magcal_step(&g_fz, &s, &r), MAGCAL_REJ_AUX_RANGE);
    EXPECT_ST(magcal_get_estimate(&g_fz, &e1), MAGCAL_OK);
    assert_memory_equal(&e0, &e1, sizeof(e0));
    s.t_us += US_PER_S;
    s.temp_C = (magcal_real_t)25.0;
    EXPECT_ST(magcal_step(&g_fz, &s, &r), MAGCAL_OK);
    /* an unusable attitude (test/attitude/test_filter_attitude.c tests each case) */
    cfg.aux.terms = (uint8_t)(MAGCAL_TERM_TEMP_BIAS | MAGCAL_TERM_MISALIGN);
    EXPECT_ST(magcal_init(&g_fz, &cfg), MAGCAL_OK);
    const magcal_attitude_t att = {{(magcal_real_t)NAN, (magcal_real_t)0.0, (magcal_real_t)0.0, (magcal_real_t)0.0},
                                   {(magcal_real_t)0.0, (magcal_real_t)0.0, (magcal_real_t)0.0},
                                   {(magcal_real_t)20000.0, (magcal_real_t)0.0, (magcal_real_t)0.0}};
    EXPECT_ST(magcal_step_att(&g_fz, &s, &att, &r), MAGCAL_REJ_ATTITUDE);
}

static void test_config_model_lag(void **state)
{
    (void)state;
    static const int bad_models[] = {0, 1, 8, 10, 11, 13, 17, 19, 36, -9, -18};
    for (size_t k = 0; k < sizeof(bad_models) / sizeof(bad_models[0]); ++k) {
        magcal_config_t cfg;
        char name[32];
        snprintf(name, sizeof(name), "model %d", bad_models[k]);
        /* config_default refuses the model but still fills the struct */
        memset(&cfg, 0, sizeof(cfg));
        EXPECT_ST(magcal_config_default(&cfg, (magcal_model_t)bad_models[k]), MAGCAL_ERR_CFG_MODEL);
        assert_true(cfg.field_norm_nT == (magcal_real_t)50000.0);
        check_init(name, &cfg, MAGCAL_ERR_CFG_MODEL);
        EXPECT_ST(magcal_config_default(&cfg, MAGCAL_MODEL_18), MAGCAL_OK);
        cfg.model = (magcal_model_t)bad_models[k];
        check_init(name, &cfg, MAGCAL_ERR_CFG_MODEL);
    }
    static const magcal_model_t models[] = {MAGCAL_MODEL_9, MAGCAL_MODEL_12, MAGCAL_MODEL_18};
    for (size_t k = 0; k < 3; ++k) {
        magcal_config_t cfg;
        const magcal_status_t want = ((int)models[k] <= MAGCAL_MAX_MODEL) ? MAGCAL_OK : MAGCAL_ERR_CFG_MODEL;
        EXPECT_ST(magcal_config_default(&cfg, models[k]), want);
        check_init("supported model", &cfg, want);
        if (want != MAGCAL_OK) {
            continue;
        }
        static const unsigned bad_lags[] = {3u, 4u, 255u}; /* 2 is MAGCAL_LAG_AUTO */
        for (size_t j = 0; j < 3; ++j) {
            cfg.duty_lag = (uint8_t)bad_lags[j];
            check_init("duty_lag", &cfg, MAGCAL_ERR_CFG_LAG);
        }
        cfg.duty_lag = 1u;
        check_init("duty_lag = 1", &cfg, MAGCAL_OK);
        cfg.duty_lag = 0u;
        cfg.divergence_rejects = 0u;
        check_init("divergence_rejects = 0", &cfg, MAGCAL_ERR_CFG_DIVERGENCE);
        cfg.divergence_rejects = 1u;
        check_init("divergence_rejects = 1", &cfg, MAGCAL_OK);
        cfg.integrity_check = 0u;
        check_init("integrity_check = 0", &cfg, MAGCAL_OK);
    }
}

/* Unscented weights: alpha = 0.1, kappa = 3 - n gives a large negative
 * central weight and is refused; alpha = 1, kappa = 0 is fine. */
static void test_config_ukf_weights(void **state)
{
    (void)state;
    static const magcal_model_t models[] = {MAGCAL_MODEL_9, MAGCAL_MODEL_12, MAGCAL_MODEL_18};
    for (size_t k = 0; k < 3; ++k) {
        magcal_config_t cfg;
        if ((int)models[k] > MAGCAL_MAX_MODEL) {
            continue;
        }
        EXPECT_ST(magcal_config_default(&cfg, models[k]), MAGCAL_OK);
        cfg.ukf_alpha = (magcal_real_t)0.1;
        cfg.ukf_kappa = (magcal_real_t)(3.0 - (double)models[k]);
        check_init("alpha 0.1, kappa 3 - n", &cfg, MAGCAL_ERR_CFG_UKF);
        cfg.ukf_alpha = (magcal_real_t)1.0;
        check_init("alpha 1, kappa 3 - n", &cfg, MAGCAL_ERR_CFG_UKF);
        cfg.ukf_kappa = (magcal_real_t)0.0;
        check_init("alpha 1, kappa 0", &cfg, MAGCAL_OK);
        /* Issue 13 item 8: kappa = -n made n + lambda = 0 and the weight
         * test divided by it before refusing (FE_DIVBYZERO raised). */
        cfg.ukf_kappa = (magcal_real_t)(-(double)models[k]);
        feclearexcept(FE_ALL_EXCEPT);
        check_init("kappa -n", &cfg, MAGCAL_ERR_CFG_UKF);
        assert_int_equal(fetestexcept(FP_TRAPS_CHECKED), 0);
        /* The transform: 3 dimensions (default) or n; nothing else. With
         * alpha 0.5, lambda = 0.25 (d + kappa) - d is negative for d = 3
         * and kappa = 8, non-negative for d = n (kappa 8 >= 3 d). */
        cfg.ukf_kappa = (magcal_real_t)0.0;
        cfg.ukf_transform = 2u;
        check_init("ukf_transform 2", &cfg, MAGCAL_ERR_CFG_UKF);
        cfg.ukf_transform = 0xFFu;
        check_init("ukf_transform 0xFF", &cfg, MAGCAL_ERR_CFG_UKF);
        cfg.ukf_transform = MAGCAL_UKF_STATE;
        check_init("ukf_transform state", &cfg, MAGCAL_OK);
        cfg.ukf_alpha = (magcal_real_t)0.5;
        cfg.ukf_kappa = (magcal_real_t)(3.0 * (double)models[k]);
        check_init("alpha 0.5, kappa 3 n, state transform", &cfg, MAGCAL_OK);
        cfg.ukf_transform = MAGCAL_UKF_MEASUREMENT;
        cfg.ukf_kappa = (magcal_real_t)8.0;
        check_init("alpha 0.5, kappa 8, measurement transform", &cfg, MAGCAL_ERR_CFG_UKF);
    }
}

/* The state transform with term states runs in n = model + terms
 * dimensions, and the weight check takes that n (it took the base model's
 * and let negative weights through): alpha 0.9, kappa 2.5 give lambda =
 * 0.81 (9 + 2.5) - 9 >= 0 for the 9 base states but 0.81 (12 + 2.5) - 12
 * < 0 with the 3 temperature-bias states; the measurement transform (3
 * dimensions) takes them. */
static void test_config_ukf_weights_terms(void **state)
{
    (void)state;
    if (MAGCAL_MAX_TERM_STATES_COMPILED < 3) {
        skip();
    }
    magcal_config_t cfg;
    EXPECT_ST(magcal_config_default(&cfg, MAGCAL_MODEL_9), MAGCAL_OK);
    cfg.ukf_alpha = (magcal_real_t)0.9;
    cfg.ukf_kappa = (magcal_real_t)2.5;
    cfg.ukf_transform = MAGCAL_UKF_STATE;
    check_init("alpha 0.9, kappa 2.5, state transform, 9 states", &cfg, MAGCAL_OK);
    cfg.aux.terms = (uint8_t)MAGCAL_TERM_TEMP_BIAS;
    check_init("alpha 0.9, kappa 2.5, state transform, 12 states with terms", &cfg, MAGCAL_ERR_CFG_UKF);
    cfg.ukf_kappa = (magcal_real_t)3.0; /* lambda = 0.81 * 15 - 12 >= 0 */
    check_init("alpha 0.9, kappa 3, state transform, 12 states with terms", &cfg, MAGCAL_OK);
    cfg.ukf_kappa = (magcal_real_t)2.5;
    cfg.ukf_transform = MAGCAL_UKF_MEASUREMENT;
    check_init("alpha 0.9, kappa 2.5, measurement transform with terms", &cfg, MAGCAL_OK);
}

/* Issue 13 item 9: float32 accepted a sensor noise of 1e-6 nT with
 * ref_sigma 0, and on noise-free data the covariance then stopped being
 * positive definite without any status (2163 of 5000 steps). Now float32
 * refuses a noise below 4e-6 field_norm_nT, and at that floor P stays
 * positive definite (checked by a Cholesky factorisation in double). */
static void test_float32_noise_floor(void **state)
{
    (void)state;
    if ((int)MAGCAL_MODEL_18 > MAGCAL_MAX_MODEL) {
        return;
    }
    magcal_config_t cfg;
    EXPECT_ST(magcal_config_default(&cfg, MAGCAL_MODEL_18), MAGCAL_OK);
    cfg.ref_sigma_nT = (magcal_real_t)0.0;
    for (int i = 0; i < 3; ++i) {
        cfg.sensor_noise_nT[i] = (magcal_real_t)1e-6;
    }
    check_init("sensor noise 1e-6 nT", &cfg,
               sizeof(magcal_real_t) < sizeof(double) ? MAGCAL_ERR_CFG_SENSOR_NOISE : MAGCAL_OK);
    const double floor_nT = 4e-6 * (double)cfg.field_norm_nT;
    for (int i = 0; i < 3; ++i) {
        cfg.sensor_noise_nT[i] = (magcal_real_t)floor_nT;
    }
    static magcal_filter_t f;
    EXPECT_ST(magcal_init(&f, &cfg), MAGCAL_OK);
    synth_config_t sc;
    synth_t gen;
    synth_default_config(&sc, 31u, 1);
    for (int i = 0; i < 3; ++i) {
        sc.noise_nT[i] = 0.0;
    }
    synth_init(&gen, &sc);
    int not_pd = 0;
    for (int k = 0; k < 1500; ++k) { /* the first failure was at step 273 */
        synth_sample_t ss;
        synth_next(&gen, &ss);
        magcal_sample_t m;
        m.t_us = ss.t_us;
        for (int i = 0; i < 3; ++i) {
            m.b_nT[i] = (magcal_real_t)ss.b_nT[i];
            m.duty[i] = (magcal_real_t)ss.duty[i];
        }
        m.href_nT = (magcal_real_t)ss.href_nT;
        m.href_sigma_nT = (magcal_real_t)0.0;
        magcal_result_t r;
        (void)magcal_step(&f, &m, &r);
        static magcal_real_t cov[NMAX * NMAX];
        static double d[NMAX * NMAX];
        EXPECT_ST(magcal_get_covariance(&f, cov, (uint32_t)(NMAX * NMAX)), MAGCAL_OK);
        for (int i = 0; i < 18 * 18; ++i) {
            d[i] = (double)cov[i];
        }
        not_pd += !is_pd(d, 18);
    }
    assert_int_equal(not_pd, 0);
    magcal_estimate_t e;
    EXPECT_ST(magcal_get_estimate(&f, &e), MAGCAL_OK);
    assert_true(fabs((double)e.bias_nT[0] - sc.truth.bias_nT[0]) < 1.0);
}

/* Issue 13 item 6: a stuck-at-zero sensor (readings exactly 0, 0, 0) was
 * used: 100 such samples moved the bias of a converged filter by 5.7 uT and
 * lost convergence. Now each is MAGCAL_REJ_B_NEAR_ZERO, and so is a reading
 * a few nT from zero; the estimate stays. */
static void test_stuck_zero(void **state)
{
    (void)state;
    master_converged();
    magcal_sample_t s;
    magcal_result_t r;
    fresh_case(&s);
    magcal_estimate_t e0, e1;
    EXPECT_ST(magcal_get_estimate(&g_work.f, &e0), MAGCAL_OK);
    assert_true(e0.converged);
    for (int k = 0; k < 100; ++k) {
        const magcal_real_t v = (k == 99) ? (magcal_real_t)3.0 : (magcal_real_t)0.0;
        s.b_nT[0] = v;
        s.b_nT[1] = (magcal_real_t)0.0;
        s.b_nT[2] = (k % 2 == 0) ? (magcal_real_t)-0.0 : (magcal_real_t)0.0;
        s.t_us += 1000000;
        EXPECT_ST(rig_step(&g_work, &s, &r), MAGCAL_REJ_B_NEAR_ZERO);
        expect_not_computed(&r);
    }
    EXPECT_ST(magcal_get_estimate(&g_work.f, &e1), MAGCAL_OK);
    assert_true(e1.converged);
    for (int i = 0; i < 3; ++i) {
        assert_true(fabs((double)e1.bias_nT[i] - (double)e0.bias_nT[i]) < 1.0);
    }
    magcal_counters_t c;
    EXPECT_ST(magcal_get_counters(&g_work.f, &c), MAGCAL_OK);
    assert_int_equal(c.rejected[magcal_reject_index(MAGCAL_REJ_B_NEAR_ZERO)], 100u);
}

/* A sensor stuck at a plausible reading (issue 13): 100 readings exactly
 * equal to a real one, a second apart, on a converged filter. The first
 * stuck_run - 1 are used like any sample; every later one is
 * MAGCAL_REJ_STUCK, counted, computes nothing and leaves the estimate bit
 * for bit; the bias has moved by less than the sensor noise. Readings that
 * vary slowly (0.01 nT per sample on one axis) are never flagged, nor are
 * exact repeats with stuck_run 0; stuck_run 1 and above 100000 are refused. */
#define STUCK_REPEATS 100
#define SLOW_READINGS 500
#define SLOW_STEP_NT 0.01
static void test_stuck_run(void **state)
{
    (void)state;
    master_converged();
    magcal_sample_t s0, s;
    magcal_result_t r;
    fresh_case(&s0);
    magcal_estimate_t e0, e_run, e1;
    EXPECT_ST(magcal_get_estimate(&g_work.f, &e0), MAGCAL_OK);
    assert_true(e0.converged);
    const int run = (int)g_work.cfg.stuck_run;
    assert_true(run >= 2 && run < STUCK_REPEATS);
    s = s0;
    for (int k = 0; k < STUCK_REPEATS; ++k) {
        s.t_us += US_PER_S;
        if (k + 1 < run) {
            EXPECT_ST(rig_step(&g_work, &s, &r), MAGCAL_OK);
            EXPECT_ST(magcal_get_estimate(&g_work.f, &e_run), MAGCAL_OK);
        } else {
            EXPECT_ST(rig_step(&g_work, &s, &r), MAGCAL_REJ_STUCK);
            expect_not_computed(&r);
        }
    }
    EXPECT_ST(magcal_get_estimate(&g_work.f, &e1), MAGCAL_OK);
    assert_true(est_values_equal(&e1, &e_run));
    assert_true(e1.converged);
    for (int i = 0; i < 3; ++i) {
        assert_true(fabs((double)e1.bias_nT[i] - (double)e0.bias_nT[i]) < (double)g_work.cfg.sensor_noise_nT[i]);
    }
    magcal_counters_t c;
    EXPECT_ST(magcal_get_counters(&g_work.f, &c), MAGCAL_OK);
    assert_int_equal(c.rejected[magcal_reject_index(MAGCAL_REJ_STUCK)], (uint32_t)(STUCK_REPEATS - run + 1));

    /* The sensor recovers, or only drifts slowly: nothing flagged. */
    for (int k = 0; k < SLOW_READINGS; ++k) {
        s.t_us += US_PER_S;
        s.b_nT[0] = (magcal_real_t)((double)s0.b_nT[0] + SLOW_STEP_NT * (double)(k + 1));
        const magcal_status_t st = rig_step(&g_work, &s, &r);
        assert_int_not_equal(st, MAGCAL_REJ_STUCK);
    }
    EXPECT_ST(magcal_get_counters(&g_work.f, &c), MAGCAL_OK);
    assert_int_equal(c.rejected[magcal_reject_index(MAGCAL_REJ_STUCK)], (uint32_t)(STUCK_REPEATS - run + 1));

    /* stuck_run 0: the test is off; 1 and beyond the limit are refused. */
    magcal_config_t cfg = g_work.cfg;
    cfg.integrity_check = 1u;
    cfg.stuck_run = 0u;
    magcal_filter_t f;
    EXPECT_ST(magcal_init(&f, &cfg), MAGCAL_OK);
    s = s0;
    for (int k = 0; k < STUCK_REPEATS; ++k) {
        s.t_us += US_PER_S;
        assert_int_not_equal(magcal_step(&f, &s, &r), MAGCAL_REJ_STUCK);
    }
    cfg.stuck_run = 1u;
    EXPECT_ST(magcal_init(&f, &cfg), MAGCAL_ERR_CFG_ADAPT_SPIKE);
    cfg.stuck_run = 100001u;
    EXPECT_ST(magcal_init(&f, &cfg), MAGCAL_ERR_CFG_ADAPT_SPIKE);
    cfg.stuck_run = 100000u;
    EXPECT_ST(magcal_init(&f, &cfg), MAGCAL_OK);
    cfg.stuck_run = 2u;
    EXPECT_ST(magcal_init(&f, &cfg), MAGCAL_OK);
}

/* ------------------------------------------------------------------------
 * Call errors
 * ------------------------------------------------------------------------ */

static magcal_filter_t g_zero;

static void test_null_pointers(void **state)
{
    (void)state;
    magcal_config_t cfg;
    magcal_sample_t s;
    magcal_result_t r, r0;
    magcal_estimate_t e;
    magcal_counters_t cnt, cnt0;
    magcal_calibration_t cal;
    static magcal_real_t cov[NMAX * NMAX];
    const magcal_real_t b[3] = {(magcal_real_t)20000.0, (magcal_real_t)-10000.0, (magcal_real_t)30000.0};
    const magcal_real_t u[3] = {(magcal_real_t)0.1, (magcal_real_t)0.2, (magcal_real_t)-0.3};
    magcal_real_t out[3];
    const magcal_real_t one = (magcal_real_t)1.0;

    memset(&cal, 0, sizeof(cal));
    rig_init(&g_master, MAGCAL_MODEL_18, 0, SEED + 30u);
    rig_warm(&g_master, 50);
    rig_next(&g_master, &s);
    magcal_filter_t *f = &g_master.f;
    const uint32_t len = (uint32_t)(NMAX * NMAX);

    EXPECT_ST(magcal_config_default(NULL, MAGCAL_MODEL_18), MAGCAL_ERR_NULL);
    EXPECT_ST(magcal_config_default(&cfg, MAGCAL_MODEL_18), MAGCAL_OK);
    EXPECT_ST(magcal_init(NULL, &cfg), MAGCAL_ERR_NULL);
    EXPECT_ST(magcal_init(f, NULL), MAGCAL_ERR_NULL);
    EXPECT_ST(magcal_reset(NULL), MAGCAL_ERR_NULL);

    /* Nothing was changed: not the result, not the counters. */
    EXPECT_ST(magcal_get_counters(f, &cnt0), MAGCAL_OK);
    memset(&r0, 0x5A, sizeof(r0));
    r = r0;
    EXPECT_ST(magcal_step(NULL, &s, &r), MAGCAL_ERR_NULL);
    EXPECT_ST(magcal_step(f, NULL, &r), MAGCAL_ERR_NULL);
    EXPECT_ST(magcal_step(NULL, NULL, NULL), MAGCAL_ERR_NULL);
    assert_memory_equal(&r, &r0, sizeof(r));
    EXPECT_ST(magcal_get_counters(f, &cnt), MAGCAL_OK);
    assert_memory_equal(&cnt, &cnt0, sizeof(cnt));

    EXPECT_ST(magcal_get_estimate(NULL, &e), MAGCAL_ERR_NULL);
    EXPECT_ST(magcal_get_estimate(f, NULL), MAGCAL_ERR_NULL);
    EXPECT_ST(magcal_get_covariance(NULL, cov, len), MAGCAL_ERR_NULL);
    EXPECT_ST(magcal_get_covariance(f, NULL, len), MAGCAL_ERR_NULL);
    EXPECT_ST(magcal_get_counters(NULL, &cnt), MAGCAL_ERR_NULL);
    EXPECT_ST(magcal_get_counters(f, NULL), MAGCAL_ERR_NULL);
    EXPECT_ST(magcal_apply(NULL, b, u, out), MAGCAL_ERR_NULL);
    EXPECT_ST(magcal_apply(f, NULL, u, out), MAGCAL_ERR_NULL);
    EXPECT_ST(magcal_apply(f, b, u, NULL), MAGCAL_ERR_NULL);
    EXPECT_ST(magcal_load(NULL, &cal, one, one, one), MAGCAL_ERR_NULL);
    EXPECT_ST(magcal_load(f, NULL, one, one, one), MAGCAL_ERR_NULL);
    EXPECT_ST(magcal_get_covariance(f, cov, len), MAGCAL_OK);
    EXPECT_ST(magcal_load_covariance(NULL, &cal, cov, len), MAGCAL_ERR_NULL);
    EXPECT_ST(magcal_load_covariance(f, NULL, cov, len), MAGCAL_ERR_NULL);
    EXPECT_ST(magcal_load_covariance(f, &cal, NULL, len), MAGCAL_ERR_NULL);
    {
        uint8_t rec = 7u;
        EXPECT_ST(magcal_check(NULL, &rec), MAGCAL_ERR_NULL);
        EXPECT_ST(magcal_check(NULL, NULL), MAGCAL_ERR_NULL);
        EXPECT_ST(magcal_recover_config(NULL, &g_master.cfg), MAGCAL_ERR_NULL);
        EXPECT_ST(magcal_recover_config(f, NULL), MAGCAL_ERR_NULL);
        static uint8_t buf[4096];
        uint32_t written = 99u;
        assert_int_equal(magcal_save_size(NULL), 0u);
        EXPECT_ST(magcal_save(NULL, buf, (uint32_t)sizeof(buf), &written), MAGCAL_ERR_NULL);
        EXPECT_ST(magcal_save(f, NULL, (uint32_t)sizeof(buf), &written), MAGCAL_ERR_NULL);
        EXPECT_ST(magcal_restore(NULL, buf, (uint32_t)sizeof(buf)), MAGCAL_ERR_NULL);
        EXPECT_ST(magcal_restore(f, NULL, (uint32_t)sizeof(buf)), MAGCAL_ERR_NULL);
        /* the optional outputs may be NULL */
        EXPECT_ST(magcal_check(f, NULL), MAGCAL_OK);
        EXPECT_ST(magcal_save(f, buf, (uint32_t)sizeof(buf), NULL), MAGCAL_OK);
    }

    /* The filter is still initialised and unchanged by all that: the next
     * step is used, and result may be NULL. */
    EXPECT_ST(magcal_step(f, &s, NULL), MAGCAL_OK);
    EXPECT_ST(magcal_get_counters(f, &cnt), MAGCAL_OK);
    assert_int_equal(cnt.used, cnt0.used + 1u);
    assert_int_equal(cnt.samples, cnt0.samples + 1u);
    /* A rejection without a result is counted the same. */
    rig_next(&g_master, &s);
    s.b_nT[0] = (magcal_real_t)T_NAN;
    EXPECT_ST(magcal_step(f, &s, NULL), MAGCAL_REJ_B_NONFINITE);
    EXPECT_ST(magcal_get_counters(f, &cnt), MAGCAL_OK);
    assert_int_equal(cnt.rejected[magcal_reject_index(MAGCAL_REJ_B_NONFINITE)],
                     cnt0.rejected[magcal_reject_index(MAGCAL_REJ_B_NONFINITE)] + 1u);
}

/* Every function that takes a filter refuses one magcal_init did not set
 * up (zero-filled, or garbage), and leaves its outputs alone. */
static void test_not_initialised(void **state)
{
    (void)state;
    magcal_sample_t s;
    magcal_result_t r, r0;
    magcal_estimate_t e, e0;
    magcal_counters_t cnt, cnt0;
    magcal_calibration_t cal;
    static magcal_real_t cov[NMAX * NMAX], cov0[NMAX * NMAX];
    const magcal_real_t b[3] = {(magcal_real_t)20000.0, (magcal_real_t)-10000.0, (magcal_real_t)30000.0};
    magcal_real_t out[3], out0[3];
    const magcal_real_t one = (magcal_real_t)1.0;
    memset(&cal, 0, sizeof(cal));
    rig_init(&g_master, MAGCAL_MODEL_18, 0, SEED + 31u);
    rig_next(&g_master, &s);

    for (int pattern = 0; pattern < 2; ++pattern) {
        memset(&g_zero, pattern ? 0xA5 : 0, sizeof(g_zero));
        memset(&r0, 0x5A, sizeof(r0));
        memset(&e0, 0x5A, sizeof(e0));
        memset(&cnt0, 0x5A, sizeof(cnt0));
        memset(cov0, 0x5A, sizeof(cov0));
        memset(out0, 0x5A, sizeof(out0));
        r = r0;
        e = e0;
        cnt = cnt0;
        memcpy(cov, cov0, sizeof(cov));
        memcpy(out, out0, sizeof(out));
        EXPECT_ST(magcal_reset(&g_zero), MAGCAL_ERR_NOT_INIT);
        EXPECT_ST(magcal_step(&g_zero, &s, &r), MAGCAL_ERR_NOT_INIT);
        EXPECT_ST(magcal_step(&g_zero, &s, NULL), MAGCAL_ERR_NOT_INIT);
        EXPECT_ST(magcal_get_estimate(&g_zero, &e), MAGCAL_ERR_NOT_INIT);
        EXPECT_ST(magcal_get_covariance(&g_zero, cov, (uint32_t)(NMAX * NMAX)), MAGCAL_ERR_NOT_INIT);
        EXPECT_ST(magcal_get_counters(&g_zero, &cnt), MAGCAL_ERR_NOT_INIT);
        EXPECT_ST(magcal_apply(&g_zero, b, NULL, out), MAGCAL_ERR_NOT_INIT);
        EXPECT_ST(magcal_load(&g_zero, &cal, one, one, one), MAGCAL_ERR_NOT_INIT);
        EXPECT_ST(magcal_load_covariance(&g_zero, &cal, cov0, (uint32_t)(NMAX * NMAX)), MAGCAL_ERR_NOT_INIT);
        {
            uint8_t rec = 7u;
            static uint8_t buf[4096], buf0[4096];
            uint32_t written = 99u;
            memset(buf0, 0x5A, sizeof(buf0));
            memcpy(buf, buf0, sizeof(buf));
            EXPECT_ST(magcal_check(&g_zero, &rec), MAGCAL_ERR_NOT_INIT);
            assert_int_equal(rec, 0u);
            EXPECT_ST(magcal_recover_config(&g_zero, &g_master.cfg), MAGCAL_ERR_NOT_INIT);
            assert_int_equal(magcal_save_size(&g_zero), 0u);
            EXPECT_ST(magcal_save(&g_zero, buf, (uint32_t)sizeof(buf), &written), MAGCAL_ERR_NOT_INIT);
            assert_memory_equal(buf, buf0, sizeof(buf));
            assert_int_equal(written, 0u);
            EXPECT_ST(magcal_restore(&g_zero, buf, (uint32_t)sizeof(buf)), MAGCAL_ERR_NOT_INIT);
        }
        assert_memory_equal(&r, &r0, sizeof(r));
        assert_memory_equal(&e, &e0, sizeof(e));
        assert_memory_equal(&cnt, &cnt0, sizeof(cnt));
        assert_memory_equal(cov, cov0, sizeof(cov));
        assert_memory_equal(out, out0, sizeof(out));
        /* still not initialised after all those calls */
        EXPECT_ST(magcal_get_estimate(&g_zero, &e), MAGCAL_ERR_NOT_INIT);
    }
}

static void test_covariance_buffer(void **state)
{
    (void)state;
    static const magcal_model_t models[] = {MAGCAL_MODEL_9, MAGCAL_MODEL_12, MAGCAL_MODEL_18};
    static magcal_real_t cov[NMAX * NMAX + 1], cov0[NMAX * NMAX + 1];
    for (size_t k = 0; k < 3; ++k) {
        if ((int)models[k] > MAGCAL_MAX_MODEL) {
            continue;
        }
        const uint32_t n = (uint32_t)models[k];
        rig_init(&g_master, models[k], 0, SEED + 32u);
        rig_warm(&g_master, 100);
        static const uint32_t short_len[] = {0u, 1u, 8u};
        for (size_t j = 0; j < 4; ++j) {
            const uint32_t len = (j < 3) ? short_len[j] : n * n - 1u;
            memset(cov0, 0x5A, sizeof(cov0));
            memcpy(cov, cov0, sizeof(cov));
            EXPECT_ST(magcal_get_covariance(&g_master.f, cov, len), MAGCAL_ERR_ARG);
            assert_memory_equal(cov, cov0, sizeof(cov));
        }
        /* Exactly n * n is enough, and nothing beyond it is written. */
        EXPECT_ST(magcal_get_covariance(&g_master.f, cov, n * n), MAGCAL_OK);
        assert_memory_equal(&cov[n * n], &cov0[n * n], sizeof(magcal_real_t));
        magcal_estimate_t e;
        EXPECT_ST(magcal_get_estimate(&g_master.f, &e), MAGCAL_OK);
        ASSERT_NEAR(sqrt((double)cov[0]), e.bias_sigma_nT[0], 8.0 * T_EPS * (double)e.bias_sigma_nT[0]);
        ASSERT_NEAR(sqrt((double)cov[4 * n + 4]), e.D_sigma[1], 8.0 * T_EPS * (double)e.D_sigma[1]);
    }
}

static void test_apply_bad_input(void **state)
{
    (void)state;
    rig_init(&g_master, MAGCAL_MODEL_18, 0, SEED + 33u);
    rig_warm(&g_master, 100);
    static const double bad[] = {T_NAN, T_INF, -T_INF};
    for (int axis = 0; axis < 3; ++axis) {
        for (size_t v = 0; v < 3; ++v) {
            magcal_real_t b[3] = {(magcal_real_t)20000.0, (magcal_real_t)-10000.0, (magcal_real_t)30000.0};
            magcal_real_t u[3] = {(magcal_real_t)0.1, (magcal_real_t)0.2, (magcal_real_t)-0.3};
            magcal_real_t out[3], out0[3];
            memset(out0, 0x5A, sizeof(out0));
            memcpy(out, out0, sizeof(out));
            b[axis] = (magcal_real_t)bad[v];
            EXPECT_ST(magcal_apply(&g_master.f, b, u, out), MAGCAL_ERR_ARG);
            EXPECT_ST(magcal_apply(&g_master.f, b, NULL, out), MAGCAL_ERR_ARG);
            assert_memory_equal(out, out0, sizeof(out));
            b[axis] = (magcal_real_t)1000.0;
            u[axis] = (magcal_real_t)bad[v];
            EXPECT_ST(magcal_apply(&g_master.f, b, u, out), MAGCAL_ERR_ARG);
            assert_memory_equal(out, out0, sizeof(out));
            /* b_cal may alias b_raw; refused input then leaves it alone too */
            magcal_real_t alias[3];
            memcpy(alias, b, sizeof(alias));
            EXPECT_ST(magcal_apply(&g_master.f, alias, u, alias), MAGCAL_ERR_ARG);
            assert_memory_equal(alias, b, sizeof(alias));
        }
    }
    /* Aliased output equals the separate one. */
    {
        magcal_real_t b[3] = {(magcal_real_t)20000.0, (magcal_real_t)-10000.0, (magcal_real_t)30000.0};
        const magcal_real_t u[3] = {(magcal_real_t)0.1, (magcal_real_t)0.2, (magcal_real_t)-0.3};
        magcal_real_t out[3];
        EXPECT_ST(magcal_apply(&g_master.f, b, u, out), MAGCAL_OK);
        EXPECT_ST(magcal_apply(&g_master.f, b, u, b), MAGCAL_OK);
        assert_memory_equal(b, out, sizeof(out));
    }
}

/* ------------------------------------------------------------------------
 * magcal_load
 * ------------------------------------------------------------------------ */

static magcal_filter_t g_copy;

static void good_calibration(magcal_calibration_t *cal)
{
    static const double bias[3] = {1500.0, -2200.0, 700.0};
    static const double d[6] = {0.03, -0.02, 0.015, 0.01, -0.005, 0.008};
    static const double k[3][3] = {{1200.0, -300.0, 450.0}, {-800.0, 2100.0, 150.0}, {600.0, -900.0, 1700.0}};
    memset(cal, 0, sizeof(*cal));
    for (int i = 0; i < 3; ++i) {
        cal->bias_nT[i] = (magcal_real_t)bias[i];
        for (int j = 0; j < 3; ++j) {
            cal->K_nT[i][j] = (magcal_real_t)k[i][j];
        }
    }
    for (int i = 0; i < 6; ++i) {
        cal->D[i] = (magcal_real_t)d[i];
    }
}

static void test_load_refused(void **state)
{
    (void)state;
    master_converged();
    {
        magcal_estimate_t e;
        EXPECT_ST(magcal_get_estimate(&g_master.f, &e), MAGCAL_OK);
        assert_true(e.converged); /* so a refused load that clears it is seen */
    }
    const magcal_real_t ok_b = (magcal_real_t)10.0, ok_d = (magcal_real_t)1e-3, ok_k = (magcal_real_t)20.0;
    magcal_calibration_t cal;

    /* Bad values: the filter is unchanged, byte for byte. */
    for (int c = 0; c < 13; ++c) {
        good_calibration(&cal);
        switch (c) {
        case 0: cal.bias_nT[0] = (magcal_real_t)T_NAN; break;
        case 1: cal.bias_nT[1] = (magcal_real_t)T_INF; break;
        case 2: cal.bias_nT[2] = (magcal_real_t)20001.0; break;
        case 3: cal.bias_nT[0] = (magcal_real_t)-20001.0; break;
        case 4: cal.D[0] = (magcal_real_t)T_NAN; break;
        case 5: cal.D[5] = (magcal_real_t)-T_INF; break;
        case 6: cal.D[1] = (magcal_real_t)-0.6; break; /* eigenvalue 0.4 */
        case 7: cal.D[2] = (magcal_real_t)1.2; break;  /* eigenvalue 2.2 */
        case 8: cal.D[4] = (magcal_real_t)0.8; break;  /* eigenvalue about 0.2 */
        case 9: cal.K_nT[0][0] = (magcal_real_t)T_NAN; break;
        case 10: cal.K_nT[1][2] = (magcal_real_t)T_INF; break;
        case 11: cal.K_nT[2][1] = (magcal_real_t)20001.0; break;
        default: cal.K_nT[0][1] = (magcal_real_t)-25000.0; break;
        }
        g_copy = g_master.f;
        EXPECT_ST(magcal_load(&g_master.f, &cal, ok_b, ok_d, ok_k), MAGCAL_ERR_LOAD_VALUE);
        assert_memory_equal(&g_master.f, &g_copy, sizeof(g_copy));
    }
    /* Bad sigmas. */
    static const double bad_sigma[] = {0.0, -1.0, T_NAN, T_INF, -T_INF};
    good_calibration(&cal);
    for (int which = 0; which < 3; ++which) {
        for (size_t v = 0; v < sizeof(bad_sigma) / sizeof(bad_sigma[0]); ++v) {
            const magcal_real_t x = (magcal_real_t)bad_sigma[v];
            g_copy = g_master.f;
            EXPECT_ST(magcal_load(&g_master.f, &cal, which == 0 ? x : ok_b, which == 1 ? x : ok_d,
                                  which == 2 ? x : ok_k),
                      MAGCAL_ERR_LOAD_SIGMA);
            assert_memory_equal(&g_master.f, &g_copy, sizeof(g_copy));
        }
    }
}

/* (I + D) b - bias - K u in double, with the K entries the model has. */
static void apply_double(const magcal_calibration_t *cal, magcal_model_t model, const double b[3],
                         const double u[3], double out[3], double *scale)
{
    double d[6];
    for (int i = 0; i < 6; ++i) {
        d[i] = (double)cal->D[i];
    }
    const double m[3][3] = {{1.0 + d[0], d[3], d[4]}, {d[3], 1.0 + d[1], d[5]}, {d[4], d[5], 1.0 + d[2]}};
    *scale = 0.0;
    for (int i = 0; i < 3; ++i) {
        out[i] = -(double)cal->bias_nT[i];
        *scale += fabs((double)cal->bias_nT[i]);
        for (int j = 0; j < 3; ++j) {
            out[i] += m[i][j] * b[j];
            *scale += fabs(m[i][j] * b[j]);
            const int has_k = (model == MAGCAL_MODEL_18) || (model == MAGCAL_MODEL_12 && i == j);
            if (has_k) {
                out[i] -= (double)cal->K_nT[i][j] * u[j];
                *scale += fabs((double)cal->K_nT[i][j] * u[j]);
            }
        }
    }
}

static void test_load_then_apply(void **state)
{
    (void)state;
    static const magcal_model_t models[] = {MAGCAL_MODEL_9, MAGCAL_MODEL_12, MAGCAL_MODEL_18};
    for (size_t mk = 0; mk < 3; ++mk) {
        const magcal_model_t model = models[mk];
        if ((int)model > MAGCAL_MAX_MODEL) {
            continue;
        }
        const int n = (int)model;
        rig_init(&g_master, model, 0, SEED + 41u);
        rig_warm(&g_master, 200);
        magcal_counters_t c0, c1;
        EXPECT_ST(magcal_get_counters(&g_master.f, &c0), MAGCAL_OK);
        magcal_calibration_t cal;
        good_calibration(&cal);
        if (model == MAGCAL_MODEL_12) {
            cal.K_nT[0][1] = (magcal_real_t)1e9; /* an entry model 12 lacks: ignored */
            cal.K_nT[2][0] = (magcal_real_t)-1e9;
        }
        const double sb = 10.0, sd = 1e-3, sk = 20.0;
        EXPECT_ST(magcal_load(&g_master.f, &cal, (magcal_real_t)sb, (magcal_real_t)sd, (magcal_real_t)sk), MAGCAL_OK);
        EXPECT_ST(magcal_get_counters(&g_master.f, &c1), MAGCAL_OK);
        assert_memory_equal(&c0, &c1, sizeof(c0)); /* counters are kept */

        /* The estimate is the calibration with the given sigmas. */
        magcal_estimate_t e;
        EXPECT_ST(magcal_get_estimate(&g_master.f, &e), MAGCAL_OK);
        for (int i = 0; i < 3; ++i) {
            ASSERT_NEAR(e.bias_nT[i], cal.bias_nT[i], 4.0 * T_EPS * 20000.0);
            ASSERT_NEAR(e.bias_sigma_nT[i], sb, 8.0 * T_EPS * sb);
            for (int j = 0; j < 3; ++j) {
                const int has_k = (model == MAGCAL_MODEL_18) || (model == MAGCAL_MODEL_12 && i == j);
                ASSERT_NEAR(e.K_nT[i][j], has_k ? (double)cal.K_nT[i][j] : 0.0, 4.0 * T_EPS * 20000.0);
                ASSERT_NEAR(e.K_sigma_nT[i][j], has_k ? sk : 0.0, 8.0 * T_EPS * sk);
            }
        }
        for (int i = 0; i < 6; ++i) {
            assert_true(memcmp(&e.D[i], &cal.D[i], sizeof(cal.D[i])) == 0);
            ASSERT_NEAR(e.D_sigma[i], sd, 8.0 * T_EPS * sd);
        }
        /* The covariance becomes diagonal. */
        static magcal_real_t cov[NMAX * NMAX];
        EXPECT_ST(magcal_get_covariance(&g_master.f, cov, (uint32_t)(n * n)), MAGCAL_OK);
        for (int i = 0; i < n; ++i) {
            for (int j = 0; j < n; ++j) {
                if (i != j) {
                    assert_true(cov[i * n + j] == (magcal_real_t)0.0);
                }
            }
            const double s = (i < 3) ? sb : (i < 9 ? sd : sk);
            ASSERT_NEAR(cov[i * n + i], s * s, 8.0 * T_EPS * s * s);
        }

        /* magcal_apply = (I + D) b - bias - K u. */
        uint64_t rng = SEED + 42u;
        for (int k = 0; k < 50; ++k) {
            magcal_real_t b[3], u[3], out[3];
            double bd[3], ud[3], want[3], scale;
            for (int i = 0; i < 3; ++i) {
                b[i] = (magcal_real_t)(60000.0 * (2.0 * synth_uniform(&rng) - 1.0));
                u[i] = (magcal_real_t)(2.0 * synth_uniform(&rng) - 1.0);
                bd[i] = (double)b[i];
                ud[i] = (double)u[i];
            }
            EXPECT_ST(magcal_apply(&g_master.f, b, u, out), MAGCAL_OK);
            apply_double(&cal, model, bd, ud, want, &scale);
            for (int i = 0; i < 3; ++i) {
                ASSERT_NEAR(out[i], want[i], 16.0 * T_EPS * scale);
            }
            /* NULL duty: no torquer current */
            const double zero[3] = {0.0, 0.0, 0.0};
            EXPECT_ST(magcal_apply(&g_master.f, b, NULL, out), MAGCAL_OK);
            apply_double(&cal, model, bd, zero, want, &scale);
            for (int i = 0; i < 3; ++i) {
                ASSERT_NEAR(out[i], want[i], 16.0 * T_EPS * scale);
            }
        }
    }
}

/* The observable part of a filter: everything before the per-step
 * workspace (S, dz_plus, dz_minus, gain), which the header describes as
 * scratch kept in the object instead of on the stack. */
static int filter_same(const magcal_filter_t *a, const magcal_filter_t *b)
{
    return memcmp(a, b, offsetof(magcal_filter_t, S)) == 0;
}

static magcal_filter_t g_fresh;

/* A correlated covariance in physical units: sigma_i^2 on the diagonal,
 * correlation 0.3 between neighbours (tridiagonal, so positive definite). */
static void make_cov(magcal_real_t *cov, int n, const double sig[3])
{
    for (int i = 0; i < n; ++i) {
        const double si = (i < 3) ? sig[0] : (i < 9 ? sig[1] : sig[2]);
        for (int j = 0; j < n; ++j) {
            const double sj = (j < 3) ? sig[0] : (j < 9 ? sig[1] : sig[2]);
            const double rho = (i == j) ? 1.0 : ((i - j == 1 || j - i == 1) ? 0.3 : 0.0);
            cov[i * n + j] = (magcal_real_t)(rho * si * sj);
        }
    }
}

static void test_load_covariance(void **state)
{
    (void)state;
    const int n = (int)MAGCAL_MODEL_18;
    static magcal_real_t cov[NMAX * NMAX], got[NMAX * NMAX];
    const double sig[3] = {10.0, 1e-3, 20.0};
    magcal_calibration_t cal;
    master_warm();

    /* Refusals leave the filter unchanged. */
    for (int c = 0; c < 11; ++c) {
        magcal_status_t want = MAGCAL_ERR_LOAD_SIGMA;
        uint32_t len = (uint32_t)(n * n);
        good_calibration(&cal);
        make_cov(cov, n, sig);
        switch (c) {
        case 0: len = (uint32_t)(n * n - 1); want = MAGCAL_ERR_ARG; break;
        case 1: len = 0u; want = MAGCAL_ERR_ARG; break;
        case 2: cal.bias_nT[0] = (magcal_real_t)T_NAN; want = MAGCAL_ERR_LOAD_VALUE; break;
        case 3: cal.K_nT[1][2] = (magcal_real_t)T_INF; want = MAGCAL_ERR_LOAD_VALUE; break;
        case 4: cal.D[0] = (magcal_real_t)-0.6; want = MAGCAL_ERR_LOAD_VALUE; break;
        case 5: cov[0] = (magcal_real_t)T_NAN; break;
        case 6: cov[5 * n + 5] = (magcal_real_t)-1e-6; break;
        case 7: cov[3 * n + 3] = (magcal_real_t)0.0; break;
        case 8: cov[(n - 1) * n + (n - 2)] = (magcal_real_t)T_INF; break;
        case 9: cov[1 * n + 0] = (magcal_real_t)(2.0 * sig[0] * sig[0]); break; /* indefinite */
        default: cov[10 * n + 9] = (magcal_real_t)(1.5 * sig[2] * sig[2]); break; /* indefinite */
        }
        g_copy = g_master.f;
        EXPECT_ST(magcal_load_covariance(&g_master.f, &cal, cov, len), want);
        if (!filter_same(&g_master.f, &g_copy)) {
            fail_msg("load_covariance case %d changed the filter", c);
        }
    }

    /* Accepted (the generator's truth, so the filter carries on): only the
     * lower triangle is read. */
    memset(&cal, 0, sizeof(cal));
    for (int i = 0; i < 3; ++i) {
        cal.bias_nT[i] = (magcal_real_t)g_master.gen.cfg.truth.bias_nT[i];
        for (int j = 0; j < 3; ++j) {
            cal.K_nT[i][j] = (magcal_real_t)g_master.gen.cfg.truth.K_nT[i][j];
        }
    }
    for (int i = 0; i < 6; ++i) {
        cal.D[i] = (magcal_real_t)g_master.gen.cfg.truth.D[i];
    }
    make_cov(cov, n, sig);
    for (int i = 0; i < n; ++i) {
        for (int j = i + 1; j < n; ++j) {
            cov[i * n + j] = (magcal_real_t)T_NAN;
        }
    }
    magcal_counters_t c0, c1;
    EXPECT_ST(magcal_get_counters(&g_master.f, &c0), MAGCAL_OK);
    EXPECT_ST(magcal_load_covariance(&g_master.f, &cal, cov, (uint32_t)(n * n)), MAGCAL_OK);
    EXPECT_ST(magcal_get_counters(&g_master.f, &c1), MAGCAL_OK);
    assert_int_equal(c0.used, c1.used);
    assert_int_equal(c0.samples, c1.samples);
    magcal_estimate_t e;
    EXPECT_ST(magcal_get_estimate(&g_master.f, &e), MAGCAL_OK);
    for (int i = 0; i < 3; ++i) {
        ASSERT_NEAR(e.bias_nT[i], cal.bias_nT[i], 4.0 * T_EPS * 20000.0);
        ASSERT_NEAR(e.bias_sigma_nT[i], sig[0], 8.0 * T_EPS * sig[0]);
    }
    EXPECT_ST(magcal_get_covariance(&g_master.f, got, (uint32_t)(n * n)), MAGCAL_OK);
    make_cov(cov, n, sig);
    for (int i = 0; i < n * n; ++i) {
        ASSERT_NEAR(got[i], cov[i], 8.0 * T_EPS * fabs((double)cov[i]));
    }
    expect_next_used(&g_master, "after load_covariance");
}

/* Flip one bit of a stored value (a single-event upset). */
static void flip_bit(void *p, unsigned bit)
{
    unsigned char *b = (unsigned char *)p;
    b[bit / 8u] = (unsigned char)(b[bit / 8u] ^ (1u << (bit % 8u)));
}

static void test_integrity(void **state)
{
    (void)state;
    magcal_sample_t s;
    magcal_result_t r;
    uint8_t rec = 7u;
    master_converged();
    EXPECT_ST(magcal_check(&g_master.f, &rec), MAGCAL_OK);
    assert_int_equal(rec, 0u);

    /* A corrupted configuration copy: magcal_check and the accessors refuse
     * at once, the step within 16 samples (it verifies the configuration
     * every MAGCAL_CONFIG_CHECK_INTERVAL samples, docs/reliability.md);
     * from then on nothing is done until it is replaced. */
    fresh_case(&s);
    flip_bit(&g_work.f.cfg.gate_nis, 3u);
    EXPECT_ST(magcal_check(&g_work.f, &rec), MAGCAL_ERR_CORRUPT_CONFIG);
    for (int k = 0; k < 16 && magcal_step(&g_work.f, &s, &r) != MAGCAL_ERR_CORRUPT_CONFIG; ++k) {
        rig_next(&g_work, &s);
    }
    static magcal_filter_t upset;
    memcpy(&upset, &g_work.f, sizeof(upset));
    memset(&r, 0x5A, sizeof(r));
    EXPECT_ST(magcal_step(&g_work.f, &s, &r), MAGCAL_ERR_CORRUPT_CONFIG);
    assert_int_equal(r.status, MAGCAL_ERR_CORRUPT_CONFIG);
    /* Issue 13 item 2: the read-only accessors refuse too (they answered
     * MAGCAL_OK from the upset object before). */
    {
        magcal_estimate_t e;
        magcal_real_t y[3];
        const magcal_real_t b[3] = {(magcal_real_t)20000.0, (magcal_real_t)0.0, (magcal_real_t)0.0};
        uint8_t buf[4096];
        uint32_t w = 1u;
        EXPECT_ST(magcal_get_estimate(&g_work.f, &e), MAGCAL_ERR_CORRUPT_CONFIG);
        EXPECT_ST(magcal_apply(&g_work.f, b, NULL, y), MAGCAL_ERR_CORRUPT_CONFIG);
        EXPECT_ST(magcal_save(&g_work.f, buf, (uint32_t)sizeof(buf), &w), MAGCAL_ERR_CORRUPT_CONFIG);
        assert_int_equal(w, 0u);
    }
    assert_memory_equal(&upset, &g_work.f, sizeof(upset));
    {
        magcal_config_t other;
        EXPECT_ST(magcal_config_default(&other, MAGCAL_MODEL_12), MAGCAL_OK);
        EXPECT_ST(magcal_recover_config(&g_work.f, &other), MAGCAL_ERR_CFG_MODEL);
        other = g_work.cfg;
        other.gate_nis = (magcal_real_t)T_NAN;
        EXPECT_ST(magcal_recover_config(&g_work.f, &other), MAGCAL_ERR_CFG_GATE);
        EXPECT_ST(magcal_check(&g_work.f, &rec), MAGCAL_ERR_CORRUPT_CONFIG);
    }
    EXPECT_ST(magcal_recover_config(&g_work.f, &g_work.cfg), MAGCAL_OK);
    /* The steps before the detection may have used the upset copy: the
     * estimate returns to the checkpoint, made while the copy was intact. */
    take(&g_work.f, &g_after);
    for (int i = 0; i < 3; ++i) {
        assert_true(g_after.est.bias_nT[i] == upset.checkpoint.x[i] * g_work.cfg.field_norm_nT);
    }
    assert_int_equal(upset.track.counters.used, g_after.cnt.used);
    assert_int_equal(upset.track.counters.samples, g_after.cnt.samples);
    EXPECT_ST(magcal_check(&g_work.f, &rec), MAGCAL_OK);
    assert_int_equal(rec, 0u);
    expect_used(&g_work, "after recover_config", &s);

    /* A corrupted estimate is recovered before the step and reported. */
    for (int c = 0; c < 3; ++c) {
        fresh_case(&s);
        switch (c) {
        case 0: flip_bit(&g_work.f.e.x[0], 5u); break;
        case 1: flip_bit(&g_work.f.e.P[3 * 18 + 2], 7u); break;
        default: g_work.f.e.x[4] = (magcal_real_t)T_NAN; break;
        }
        magcal_counters_t c0, c1;
        EXPECT_ST(magcal_get_counters(&g_work.f, &c0), MAGCAL_OK);
        const magcal_status_t st = rig_step(&g_work, &s, &r);
        assert_true(st == MAGCAL_OK || is_rejection(st));
        assert_true((r.flags & MAGCAL_FLAG_SEU_RECOVERED) != 0u);
        EXPECT_ST(magcal_get_counters(&g_work.f, &c1), MAGCAL_OK);
        assert_int_equal(c1.recoveries, c0.recoveries + 1u);
        magcal_estimate_t e;
        EXPECT_ST(magcal_get_estimate(&g_work.f, &e), MAGCAL_OK);
        check_in_bounds(&g_work.cfg, &e);
        EXPECT_ST(magcal_check(&g_work.f, &rec), MAGCAL_OK);
        assert_int_equal(rec, 0u);
    }

    /* Issue 13 items 2 and 5: a flip in the estimate or in the derived
     * state count, then a read-only accessor. Before, get_estimate and
     * apply answered MAGCAL_OK from the upset estimate, and a state count
     * of 50 made get_estimate, save, load and load_covariance index out of
     * bounds (ASan stack-buffer-overflow). Now they refuse with
     * MAGCAL_ERR_CORRUPT_STATE; the functions that replace the estimate
     * recover first and succeed. */
    for (int c = 0; c < 2; ++c) {
        g_work = g_master;
        if (c == 0) {
            flip_bit(&g_work.f.e.x[0], 40u);
        } else {
            g_work.f.k.n = 50u;
        }
        magcal_estimate_t e;
        magcal_real_t y[3];
        const magcal_real_t b[3] = {(magcal_real_t)20000.0, (magcal_real_t)0.0, (magcal_real_t)0.0};
        static magcal_real_t cov[NMAX * NMAX];
        uint8_t buf[4096];
        uint32_t w = 1u;
        EXPECT_ST(note(magcal_get_estimate(&g_work.f, &e)), MAGCAL_ERR_CORRUPT_STATE);
        EXPECT_ST(magcal_apply(&g_work.f, b, NULL, y), MAGCAL_ERR_CORRUPT_STATE);
        EXPECT_ST(magcal_get_covariance(&g_work.f, cov, (uint32_t)(NMAX * NMAX)), MAGCAL_ERR_CORRUPT_STATE);
        EXPECT_ST(magcal_save(&g_work.f, buf, (uint32_t)sizeof(buf), &w), MAGCAL_ERR_CORRUPT_STATE);
        assert_int_equal(w, 0u);
        assert_int_equal(magcal_save_size(&g_work.f), 0u);
        magcal_calibration_t cal;
        memset(&cal, 0, sizeof(cal));
        EXPECT_ST(magcal_load(&g_work.f, &cal, (magcal_real_t)100.0, (magcal_real_t)1e-3, (magcal_real_t)100.0),
                  MAGCAL_OK);
        EXPECT_ST(magcal_get_estimate(&g_work.f, &e), MAGCAL_OK);
        assert_int_equal(g_work.f.k.n, 18u);
    }

    /* Corrupted derived constants are recomputed; the steps since they were
     * last verified may have used them, so the estimate returns to the
     * checkpoint. */
    g_work = g_master;
    take(&g_work.f, &g_before);
    g_work.f.k.q[0] = (magcal_real_t)1e6;
    EXPECT_ST(magcal_check(&g_work.f, &rec), MAGCAL_OK);
    assert_int_equal(rec, 1u);
    take(&g_work.f, &g_after);
    assert_true(g_master.f.track.have_checkpoint != 0u);
    for (int i = 0; i < 3; ++i) {
        assert_true(g_after.est.bias_nT[i] == g_master.f.checkpoint.x[i] * g_work.cfg.field_norm_nT);
    }
    assert_int_equal(g_after.cnt.recoveries, g_before.cnt.recoveries + 1u);
    assert_memory_equal(&g_work.f.k, &g_master.f.k, sizeof(g_work.f.k));
}

/* CRC-32 (IEEE 802.3, reflected polynomial 0xEDB88320), bit by bit. */
static uint32_t crc32_ref(const uint8_t *p, size_t len)
{
    uint32_t crc = 0xFFFFFFFFu;
    for (size_t i = 0; i < len; ++i) {
        crc ^= p[i];
        for (int b = 0; b < 8; ++b) {
            crc = (crc & 1u) ? (crc >> 1) ^ 0xEDB88320u : (crc >> 1);
        }
    }
    return ~crc;
}

static uint32_t rd32(const uint8_t *p)
{
    uint32_t v;
    memcpy(&v, p, sizeof(v));
    return v;
}

static uint16_t rd16(const uint8_t *p)
{
    uint16_t v;
    memcpy(&v, p, sizeof(v));
    return v;
}

static void wr16(uint8_t *p, uint16_t v)
{
    memcpy(p, &v, sizeof(v));
}

static void wr_real(uint8_t *p, double v)
{
    const magcal_real_t x = (magcal_real_t)v;
    memcpy(p, &x, sizeof(x));
}

static double rd_real(const uint8_t *p)
{
    magcal_real_t x;
    memcpy(&x, p, sizeof(x));
    return (double)x;
}

#define PBUF_MAX 4096
static uint8_t g_buf[PBUF_MAX], g_good[PBUF_MAX];

static void test_persist(void **state)
{
    (void)state;
    const uint32_t n = 18u, sz = (uint32_t)sizeof(magcal_real_t);
    const uint32_t block = 16u + 6u * sz; /* the adaptation block (src/magcal_save.c) */
    const uint32_t payload = block + (n + n * (n + 1u) / 2u) * sz + 12u + 4u; /* block, x, P, meaning block, used */
    const uint32_t size = 16u + payload + 4u;
    const uint32_t x_off = 16u + block, p_off = x_off + n * sz;
    uint32_t written = 99u;
    master_converged();
    assert_int_equal(magcal_save_size(&g_master.f), size);
    assert_true(size <= PBUF_MAX);

    /* Too small a buffer. */
    g_copy = g_master.f;
    memset(g_buf, 0x5A, sizeof(g_buf));
    EXPECT_ST(magcal_save(&g_master.f, g_buf, size - 1u, &written), MAGCAL_ERR_PERSIST_SPACE);
    assert_int_equal(written, 0u);
    EXPECT_ST(magcal_save(&g_master.f, g_buf, 0u, &written), MAGCAL_ERR_PERSIST_SPACE);
    assert_true(filter_same(&g_master.f, &g_copy));

    /* The documented format. */
    EXPECT_ST(magcal_save(&g_master.f, g_buf, size, &written), MAGCAL_OK);
    assert_int_equal(written, size);
    assert_memory_equal(g_buf, "MCAL", 4);
    assert_int_equal(rd16(g_buf + 4), MAGCAL_PERSIST_VERSION);
    assert_int_equal(g_buf[6], n);
    assert_int_equal(g_buf[7], sz);
    assert_int_equal(rd16(g_buf + 8), 0x0102u);
    assert_int_equal(rd16(g_buf + 10), 0u);
    assert_int_equal(rd32(g_buf + 12), payload);
    assert_int_equal(rd32(g_buf + size - 4u), crc32_ref(g_buf, size - 4u));
    magcal_estimate_t e;
    magcal_counters_t cnt;
    EXPECT_ST(magcal_get_estimate(&g_master.f, &e), MAGCAL_OK);
    EXPECT_ST(magcal_get_counters(&g_master.f, &cnt), MAGCAL_OK);
    ASSERT_NEAR(rd_real(g_buf + x_off) * (double)g_master.cfg.field_norm_nT, e.bias_nT[0], 4.0 * T_EPS * 20000.0);
    ASSERT_NEAR(rd_real(g_buf + x_off + 3u * sz), e.D[0], 0.0);
    ASSERT_NEAR(sqrt(rd_real(g_buf + p_off)) * (double)g_master.cfg.field_norm_nT, e.bias_sigma_nT[0],
                8.0 * T_EPS * (double)e.bias_sigma_nT[0]);
    assert_int_equal(rd32(g_buf + size - 8u), cnt.used);
    /* the meaning block: field normalisation (1e-3 nT), duty lag, configuration hash */
    assert_int_equal(rd32(g_buf + size - 20u), (uint32_t)lround((double)g_master.cfg.field_norm_nT * 1000.0));
    assert_int_equal(rd32(g_buf + size - 16u), g_master.cfg.duty_lag);
    memcpy(g_good, g_buf, size);

    /* Restored into a freshly initialised filter: the same estimate. */
    EXPECT_ST(magcal_init(&g_fresh, &g_master.cfg), MAGCAL_OK);
    EXPECT_ST(magcal_restore(&g_fresh, g_good, size), MAGCAL_OK);
    take(&g_master.f, &g_before);
    take(&g_fresh, &g_after);
    assert_memory_equal(&g_before.est, &g_after.est, sizeof(g_before.est));
    assert_memory_equal(g_before.cov, g_after.cov, sizeof(g_before.cov));
    assert_int_equal(g_after.cnt.used, cnt.used);
    /* Time history is not restored: any time starts the clock. */
    {
        magcal_sample_t s;
        magcal_result_t r;
        rig_next(&g_master, &s);
        s.t_us = -5 * (int64_t)US_PER_S;
        const magcal_status_t st = note(magcal_step(&g_fresh, &s, &r));
        assert_int_equal(st, MAGCAL_OK);
    }

    /* Refused buffers leave the filter unchanged. */
    EXPECT_ST(magcal_init(&g_fresh, &g_master.cfg), MAGCAL_OK);
    for (int c = 0; c < 21; ++c) {
        magcal_status_t want;
        uint32_t len = size;
        int fix_crc = 0;
        memcpy(g_buf, g_good, size);
        switch (c) {
        case 0: len = 0u; want = MAGCAL_ERR_PERSIST_TRUNCATED; break;
        case 1: len = 15u; want = MAGCAL_ERR_PERSIST_TRUNCATED; break;
        case 2: len = 16u; want = MAGCAL_ERR_PERSIST_TRUNCATED; break;
        case 3: len = size - 1u; want = MAGCAL_ERR_PERSIST_TRUNCATED; break;
        case 4: g_buf[0] = 'X'; want = MAGCAL_ERR_PERSIST_FORMAT; break;
        case 5: g_buf[7] = (uint8_t)(sz == 4u ? 8u : 4u); want = MAGCAL_ERR_PERSIST_FORMAT; break;
        case 6: wr16(g_buf + 8, 0x0201u); want = MAGCAL_ERR_PERSIST_FORMAT; break;
        case 7: g_buf[12] = (uint8_t)(g_buf[12] + 4u); want = MAGCAL_ERR_PERSIST_FORMAT; break;
        case 8: wr16(g_buf + 4, 1u); want = MAGCAL_ERR_PERSIST_VERSION; break; /* before the meaning block */
        case 9: wr16(g_buf + 4, 0u); want = MAGCAL_ERR_PERSIST_VERSION; break;
        case 10: g_buf[6] = 12u; want = MAGCAL_ERR_PERSIST_MODEL; break;
        case 11: g_buf[6] = 9u; want = MAGCAL_ERR_PERSIST_MODEL; break;
        case 12: g_buf[x_off + 1u] ^= 0x10u; want = MAGCAL_ERR_PERSIST_CRC; break;
        case 13: g_buf[p_off + 7u] ^= 0x01u; want = MAGCAL_ERR_PERSIST_CRC; break;
        case 14: g_buf[size - 1u] ^= 0x80u; want = MAGCAL_ERR_PERSIST_CRC; break;
        case 15: wr_real(g_buf + x_off, 1.0); fix_crc = 1; want = MAGCAL_ERR_PERSIST_VALUE; break; /* 50,000 nT */
        case 16: wr_real(g_buf + x_off + 3u * sz, T_NAN); fix_crc = 1; want = MAGCAL_ERR_PERSIST_VALUE; break;
        case 17: wr_real(g_buf + x_off + 3u * sz, -0.7); fix_crc = 1; want = MAGCAL_ERR_PERSIST_VALUE; break;
        case 18: wr_real(g_buf + p_off, -1e-6); fix_crc = 1; want = MAGCAL_ERR_PERSIST_VALUE; break;
        case 19: wr_real(g_buf + p_off + 2u * sz, T_INF); fix_crc = 1; want = MAGCAL_ERR_PERSIST_VALUE; break;
        default: { /* P10 = 2 sqrt(P00 P11): indefinite */
            const double p00 = rd_real(g_buf + p_off), p11 = rd_real(g_buf + p_off + 2u * sz);
            wr_real(g_buf + p_off + sz, 2.0 * sqrt(p00 * p11));
            fix_crc = 1;
            want = MAGCAL_ERR_PERSIST_VALUE;
            break;
        }
        }
        if (fix_crc) {
            const uint32_t crc = crc32_ref(g_buf, size - 4u);
            memcpy(g_buf + size - 4u, &crc, sizeof(crc));
        }
        g_copy = g_fresh;
        const magcal_status_t st = note(magcal_restore(&g_fresh, g_buf, len));
        if (st != want) {
            fail_msg("restore case %d: %s, expected %s", c, magcal_status_str(st), magcal_status_str(want));
        }
        if (!filter_same(&g_fresh, &g_copy)) {
            fail_msg("restore case %d changed the filter", c);
        }
    }
    /* A buffer of another model. */
    rig_init(&g_work, MAGCAL_MODEL_12, 0, SEED + 71u);
    g_copy = g_work.f;
    EXPECT_ST(magcal_restore(&g_work.f, g_good, size), MAGCAL_ERR_PERSIST_MODEL);
    assert_true(filter_same(&g_work.f, &g_copy));
    /* A filter configured with another field normalisation. */
    {
        magcal_config_t other = g_master.cfg;
        other.field_norm_nT = other.field_norm_nT * (magcal_real_t)0.8;
        EXPECT_ST(magcal_init(&g_fresh, &other), MAGCAL_OK);
        g_copy = g_fresh;
        EXPECT_ST(magcal_restore(&g_fresh, g_good, size), MAGCAL_ERR_PERSIST_CONFIG);
        assert_true(filter_same(&g_fresh, &g_copy));
    }
}

/* ------------------------------------------------------------------------
 * Reset, names, indices
 * ------------------------------------------------------------------------ */

static snap_t g_initial;

static void test_reset(void **state)
{
    (void)state;
    rig_init(&g_master, MAGCAL_MODEL_18, 0, SEED + 50u);
    take(&g_master.f, &g_initial);
    rig_warm(&g_master, 300);
    magcal_sample_t s;
    magcal_result_t r;
    rig_next(&g_master, &s);
    s.href_nT = (magcal_real_t)T_NAN;
    (void)rig_step(&g_master, &s, &r); /* a rejection on the counters too */
    magcal_calibration_t cal;
    good_calibration(&cal);
    EXPECT_ST(magcal_load(&g_master.f, &cal, (magcal_real_t)10.0, (magcal_real_t)1e-3, (magcal_real_t)20.0),
              MAGCAL_OK);

    /* and a recovered upset, so every counter is non-zero or was moved */
    {
        uint8_t rec = 0u;
        flip_bit(&g_master.f.e.x[1], 9u);
        EXPECT_ST(magcal_check(&g_master.f, &rec), MAGCAL_OK);
        assert_int_equal(rec, 1u);
    }
    EXPECT_ST(magcal_get_counters(&g_master.f, &g_before.cnt), MAGCAL_OK);
    assert_true(g_before.cnt.recoveries > 0u && g_before.cnt.used > 0u && g_before.cnt.samples > 0u);

    EXPECT_ST(magcal_reset(&g_master.f), MAGCAL_OK);
    take(&g_master.f, &g_after);
    assert_int_equal(g_after.cnt.recoveries, 0u);
    assert_int_equal(g_after.cnt.inflations, 0u);
    assert_memory_equal(&g_after.est, &g_initial.est, sizeof(g_after.est));
    assert_memory_equal(g_after.cov, g_initial.cov, sizeof(g_after.cov));
    assert_int_equal(g_after.cnt.samples, 0u);
    assert_int_equal(g_after.cnt.used, 0u);
    for (int i = 0; i < MAGCAL_REJECT_COUNT; ++i) {
        assert_int_equal(g_after.cnt.rejected[i], 0u);
    }
    /* The time history is cleared: an earlier time is accepted. */
    rig_next(&g_master, &s);
    s.t_us = 0;
    expect_used(&g_master, "after reset, t = 0", &s);
}

/* Values other than the codes that the enum type can hold: with the AAPCS
 * short enums of arm-none-eabi, magcal_status_t is one byte, and converting
 * an int outside [-128, 127] to it would wrap onto a real code. */
#define OTHER_MIN (-128)
#define OTHER_MAX 127

static void test_status_str(void **state)
{
    (void)state;
    for (size_t i = 0; i < N_STATUS; ++i) {
        const char *name = magcal_status_str(k_status[i].code);
        assert_non_null(name);
        assert_string_equal(name, k_status[i].name);
        for (size_t j = 0; j < i; ++j) {
            assert_true(k_status[i].code != k_status[j].code);
            assert_true(strcmp(name, magcal_status_str(k_status[j].code)) != 0);
        }
    }
    for (size_t i = 0; i < N_STATUS_OTHER; ++i) {
        assert_string_equal(magcal_status_str(k_status_other[i].code), k_status_other[i].name);
        for (size_t j = 0; j < N_STATUS; ++j) {
            assert_true(k_status_other[i].code != k_status[j].code);
        }
    }
    /* Every other value is unknown. */
    for (int v = OTHER_MIN; v <= OTHER_MAX; ++v) {
        int listed = 0;
        for (size_t i = 0; i < N_STATUS; ++i) {
            listed |= ((int)k_status[i].code == v);
        }
        for (size_t i = 0; i < N_STATUS_OTHER; ++i) {
            listed |= ((int)k_status_other[i].code == v);
        }
        if (!listed) {
            const char *name = magcal_status_str((magcal_status_t)v);
            assert_non_null(name);
            assert_string_equal(name, "MAGCAL_UNKNOWN");
        }
    }
    if (sizeof(magcal_status_t) >= sizeof(int32_t)) {
        assert_string_equal(magcal_status_str((magcal_status_t)INT32_MIN), "MAGCAL_UNKNOWN");
        assert_string_equal(magcal_status_str((magcal_status_t)INT32_MAX), "MAGCAL_UNKNOWN");
    }
}

static void test_reject_index(void **state)
{
    (void)state;
    unsigned char used[MAGCAL_REJECT_COUNT];
    memset(used, 0, sizeof(used));
    int n_rej = 0;
    for (size_t i = 0; i < N_STATUS; ++i) {
        const int idx = magcal_reject_index(k_status[i].code);
        if (is_rejection(k_status[i].code)) {
            ++n_rej;
            assert_true(idx >= 0 && idx < MAGCAL_REJECT_COUNT);
            assert_int_equal(idx, (int)MAGCAL_REJ_B_NONFINITE - (int)k_status[i].code);
            assert_false(used[idx]);
            used[idx] = 1u;
        } else {
            assert_int_equal(idx, -1);
        }
    }
    assert_int_equal(n_rej, (int)MAGCAL_REJ_B_NONFINITE - (int)MAGCAL_REJ_LAST + 1);
    for (int v = OTHER_MIN; v <= OTHER_MAX; ++v) {
        const magcal_status_t st = (magcal_status_t)v;
        if (!(v <= (int)MAGCAL_REJ_B_NONFINITE && v >= (int)MAGCAL_REJ_LAST)) {
            assert_int_equal(magcal_reject_index(st), -1);
        }
    }
    if (sizeof(magcal_status_t) >= sizeof(int32_t)) {
        assert_int_equal(magcal_reject_index((magcal_status_t)INT32_MIN), -1);
        assert_int_equal(magcal_reject_index((magcal_status_t)INT32_MAX), -1);
    }
}

/* OSAL-style: every status code of the header was produced by a test. */
static void test_every_status_produced(void **state)
{
    (void)state;
    int missing = 0;
    for (size_t i = 0; i < N_STATUS; ++i) {
        const int s = (int)k_status[i].code;
        /* a build without term states cannot reach the term inputs */
        const int needs_terms = k_status[i].code == MAGCAL_REJ_AUX_MISSING || k_status[i].code == MAGCAL_REJ_AUX_RANGE ||
                                k_status[i].code == MAGCAL_REJ_ATTITUDE;
        if (needs_terms && MAGCAL_MAX_TERM_STATES_COMPILED == 0) {
            continue;
        }
        if (!g_seen[s - STATUS_MIN]) {
            print_error("never produced: %s\n", k_status[i].name);
            ++missing;
        }
    }
    assert_int_equal(missing, 0);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_bad_field),
        cmocka_unit_test(test_bad_duty),
        cmocka_unit_test(test_model9_ignores_duty),
        cmocka_unit_test(test_bad_href),
        cmocka_unit_test(test_href_configured_range),
        cmocka_unit_test(test_bad_href_sigma),
        cmocka_unit_test(test_bad_time),
        cmocka_unit_test(test_no_duty_history),
        cmocka_unit_test(test_outlier),
        cmocka_unit_test(test_outlier_innovation),
        cmocka_unit_test(test_divergence_inflation),
        cmocka_unit_test(test_covariance_repair),
        cmocka_unit_test(test_bounds),
        cmocka_unit_test(test_numeric_zero_field),
        cmocka_unit_test(test_spike_reading),
        cmocka_unit_test(test_numeric_overflow),
        cmocka_unit_test(test_numeric_huge_covariance),
        cmocka_unit_test(test_config_fields),
        cmocka_unit_test(test_config_model_lag),
        cmocka_unit_test(test_config_terms),
        cmocka_unit_test(test_config_ukf_weights),
        cmocka_unit_test(test_config_ukf_weights_terms),
        cmocka_unit_test(test_stuck_zero),
        cmocka_unit_test(test_stuck_run),
        cmocka_unit_test(test_float32_noise_floor),
        cmocka_unit_test(test_config_adapt_windows),
        cmocka_unit_test(test_null_pointers),
        cmocka_unit_test(test_not_initialised),
        cmocka_unit_test(test_covariance_buffer),
        cmocka_unit_test(test_apply_bad_input),
        cmocka_unit_test(test_load_refused),
        cmocka_unit_test(test_load_then_apply),
        cmocka_unit_test(test_load_covariance),
        cmocka_unit_test(test_integrity),
        cmocka_unit_test(test_persist),
        cmocka_unit_test(test_reset),
        cmocka_unit_test(test_status_str),
        cmocka_unit_test(test_reject_index),
        cmocka_unit_test(test_every_status_produced),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}

#else /* MAGCAL_MAX_MODEL < 18 */

static void test_needs_model_18(void **state)
{
    (void)state;
    skip();
}

int main(void)
{
    const struct CMUnitTest tests[] = {cmocka_unit_test(test_needs_model_18)};
    return cmocka_run_group_tests(tests, NULL, NULL);
}

#endif
