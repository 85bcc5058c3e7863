/* SPDX-License-Identifier: Apache-2.0 */
/* Fuzz harness of the batch initialiser (magcal_batch.h): a filter
 * configuration and batch options derived from the fuzz bytes around the
 * defaults, then a sequence of calls (plausible, raw and corrupted samples
 * added, solves with every kind of covariance buffer, get_estimate,
 * get_info, load into a filter, the warm start magcal_batch_step, reset),
 * with the invariants of magcal_batch.h checked after every call. See
 * docs/reliability.md. */
#include "fuzz_batch.h"

#include <float.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "magcal/magcal_batch.h"
#include "fuzz_real.h"
#include "fuzz_terms.h"

#define FZ_MAX_OPS 400
#define FZ_MAX_SAMPLES 4000
#define FZ_MAX_SOLVES 12
#define FZ_N_MAX MAGCAL_MAX_STATES
#define FZ_PI 3.14159265358979323846
#define FZ_BOUND_SLACK 1e-4
#define US_PER_S 1000000

static double mutate_value(fz_reader_t *r, double v)
{
    switch (fz_u8(r) % 12u) {
    case 0: return 0.0;
    case 1: return -v;
    case 2: return NAN;
    case 3: return INFINITY;
    case 4: return v * ldexp(1.0, (int)(int8_t)fz_u8(r) / 4);
    case 5: return fz_raw_double(r);
    case 6: return 1e-30;
    case 7: return 1e30;
    case 8: return 1.0;
    case 9: return DBL_MIN;
    default: return v * (1.0 + (double)(int8_t)fz_u8(r) / 64.0);
    }
}

/* Bytes of one generated sample (plausible() reads 2 + 2 + 1 + 3 + 3). */
#define FZ_GEN_BYTES 16u

/* xorshift64*: the bytes of generated samples (a long run from a short input). */
static void fz_gen(uint64_t *st, uint8_t *out, size_t n)
{
    for (size_t i = 0; i < n; ++i) {
        *st ^= *st >> 12;
        *st ^= *st << 25;
        *st ^= *st >> 27;
        out[i] = (uint8_t)((*st * 0x2545F4914F6CDD1Dull) >> 56);
    }
}

static int k_used(magcal_model_t m, int i, int j)
{
    return (m == MAGCAL_MODEL_18) || (m == MAGCAL_MODEL_12 && i == j);
}

static int named(magcal_status_t st)
{
    return strcmp(magcal_status_str(st), "MAGCAL_UNKNOWN") != 0;
}

static int is_rejection(magcal_status_t st)
{
    return (int)st <= (int)MAGCAL_REJ_B_NONFINITE && (int)st >= (int)MAGCAL_REJ_LAST;
}

/* The input checks magcal_batch_add documents, MAGCAL_REJ_NUMERIC (a
 * sample whose weight is not finite and positive, e.g. href_sigma_nT
 * 1e300: finding B1), and with terms enabled the term-input checks. */
static int add_rejection(magcal_status_t st, unsigned terms)
{
    return ((terms != 0u) && (st == MAGCAL_REJ_AUX_MISSING || st == MAGCAL_REJ_AUX_RANGE)) ||
           st == MAGCAL_REJ_NUMERIC || st == MAGCAL_REJ_B_NONFINITE || st == MAGCAL_REJ_B_RANGE ||
           st == MAGCAL_REJ_B_NEAR_ZERO || st == MAGCAL_REJ_DUTY_NONFINITE || st == MAGCAL_REJ_DUTY_RANGE ||
           st == MAGCAL_REJ_HREF_NONFINITE || st == MAGCAL_REJ_HREF_RANGE || st == MAGCAL_REJ_HREF_SIGMA ||
           st == MAGCAL_REJ_NO_DUTY_HISTORY;
}

static int solve_status_ok(magcal_status_t st, const magcal_batch_options_t *o)
{
    return st == MAGCAL_OK || st == MAGCAL_BATCH_ERR_TOO_FEW || st == MAGCAL_BATCH_ERR_ROTATION ||
           (st == MAGCAL_BATCH_ERR_TORQUER && o->drop_idle_k == 0u) || st == MAGCAL_BATCH_ERR_NONPHYSICAL ||
           st == MAGCAL_BATCH_ERR_NUMERIC;
}

typedef struct {
    magcal_batch_t batch;
    magcal_filter_t filt; /* the warm-start filter (same configuration) */
    magcal_filter_t other;
    magcal_config_t cfg;
    magcal_batch_options_t opt;
    fz_terms_t terms; /* the terms and their truth (fuzz_terms.h) */
    int filt_ok;
    double bias[3], K[3][3], D[3][3];
    int64_t t_us;
    magcal_real_t prev_duty[3];
    int samples;
    int solves;
    magcal_real_t cov[FZ_N_MAX * FZ_N_MAX];
    double covd[FZ_N_MAX * FZ_N_MAX];
    double work[FZ_N_MAX * FZ_N_MAX];
} fz_batch_t;

static void build_config(fz_reader_t *r, fz_batch_t *x)
{
    magcal_config_t *c = &x->cfg;
    const uint8_t msel = fz_u8(r);
    const magcal_model_t model = (msel < 85u) ? MAGCAL_MODEL_9 : (msel < 170u) ? MAGCAL_MODEL_12 : MAGCAL_MODEL_18;
    (void)magcal_config_default(c, model);
    if (msel >= 250u) {
        c->model = (magcal_model_t)(int)(msel - 240u); /* 10..15: none is a model */
    }
    const uint8_t lag = fz_u8(r);
    c->duty_lag = (lag < 100u) ? 0u : (lag < 200u) ? 1u : (lag < 250u) ? (uint8_t)MAGCAL_LAG_AUTO : lag;
    /* the fields the batch reads (magcal_batch_init) */
    magcal_real_t *fields[] = {&c->field_norm_nT,
                               &c->sensor_noise_nT[0],
                               &c->sensor_noise_nT[1],
                               &c->sensor_noise_nT[2],
                               &c->ref_sigma_nT,
                               &c->ref_sigma_rel,
                               &c->init_bias_sigma_nT,
                               &c->init_d_sigma,
                               &c->init_k_sigma_nT,
                               &c->max_bias_nT,
                               &c->eig_min,
                               &c->eig_max,
                               &c->max_k_nT,
                               &c->sensor_range_nT,
                               &c->href_min_nT,
                               &c->href_max_nT,
                               &c->gate_nis};
    for (size_t i = 0; i < sizeof fields / sizeof fields[0]; ++i) {
        if (fz_u8(r) >= 200u) {
            *fields[i] = real_of(mutate_value(r, d_of(*fields[i])));
        }
    }
    (void)magcal_batch_options_default(&x->opt);
    const uint8_t o = fz_u8(r);
    if (o & 1u) {
        x->opt.n_collect = fz_u16(r);
    }
    if (o & 2u) {
        x->opt.min_samples = fz_u16(r) % 400u;
    }
    if (o & 4u) {
        x->opt.min_info_ratio = real_of(mutate_value(r, d_of(x->opt.min_info_ratio)));
    }
    x->opt.skip_filter_outliers = (uint8_t)((o & 8u) ? 0u : 1u);
    x->opt.drop_idle_k = (uint8_t)((o & 16u) ? 0u : 1u);
    /* last, so that an input without terms keeps its meaning (fuzz_terms.h) */
    (void)fz_terms_config(r, c, &x->terms, mutate_value);
    if (x->terms.on) {
        const uint8_t t = fz_u8(r);
        if (t & 1u) {
            x->opt.min_temp_sd_C = real_of(mutate_value(r, d_of(x->opt.min_temp_sd_C)));
        }
        if (t & 2u) {
            x->opt.min_aux_sd = real_of(mutate_value(r, d_of(x->opt.min_aux_sd)));
        }
    }
}

/* A sample of the truth: B = (I + D)^-1 (H + b + K u) + noise (nT). */
static void plausible(fz_reader_t *r, fz_batch_t *x, magcal_sample_t *s)
{
    const double ct = 1.0 - 2.0 * (double)fz_u16(r) / 65535.0;
    const double ph = 2.0 * FZ_PI * (double)fz_u16(r) / 65535.0;
    const double m = 15000.0 + 45000.0 * (double)fz_u8(r) / 255.0;
    const double st = sqrt(fmax(0.0, 1.0 - ct * ct));
    const double h[3] = {m * st * cos(ph), m * st * sin(ph), m * ct};
    magcal_real_t duty[3];
    for (int i = 0; i < 3; ++i) {
        duty[i] = (magcal_real_t)((double)(int8_t)fz_u8(r) / 127.0);
    }
    magcal_sample_t in; /* the term inputs (NaN without terms) and their field */
    double tf[3];
    fz_terms_inputs(r, &x->terms, &in, tf);
    const magcal_real_t *acting = (x->cfg.duty_lag == 1u) ? x->prev_duty : duty;
    double v[3];
    for (int i = 0; i < 3; ++i) {
        v[i] = h[i] + x->bias[i] + tf[i];
        for (int j = 0; j < 3; ++j) {
            v[i] += x->K[i][j] * d_of(acting[j]);
        }
    }
    double a[3][3];
    for (int i = 0; i < 3; ++i) {
        for (int j = 0; j < 3; ++j) {
            a[i][j] = (i == j ? 1.0 : 0.0) + x->D[i][j];
        }
    }
    /* (I + D)^-1 v by Cramer's rule */
    const double det = a[0][0] * (a[1][1] * a[2][2] - a[1][2] * a[2][1]) -
                       a[0][1] * (a[1][0] * a[2][2] - a[1][2] * a[2][0]) +
                       a[0][2] * (a[1][0] * a[2][1] - a[1][1] * a[2][0]);
    memset(s, 0, sizeof *s);
    for (int k = 0; k < 3; ++k) {
        double m3[3][3];
        memcpy(m3, a, sizeof m3);
        for (int i = 0; i < 3; ++i) {
            m3[i][k] = v[i];
        }
        const double b = (m3[0][0] * (m3[1][1] * m3[2][2] - m3[1][2] * m3[2][1]) -
                          m3[0][1] * (m3[1][0] * m3[2][2] - m3[1][2] * m3[2][0]) +
                          m3[0][2] * (m3[1][0] * m3[2][1] - m3[1][1] * m3[2][0])) /
                         det;
        s->b_nT[k] = real_of(b + (double)(int8_t)fz_u8(r) * 0.5);
        s->duty[k] = duty[k];
    }
    x->t_us += US_PER_S;
    s->t_us = x->t_us;
    s->href_nT = (magcal_real_t)m;
    s->temp_C = in.temp_C;
    s->aux[0] = in.aux[0];
    s->aux[1] = in.aux[1];
    memcpy(x->prev_duty, duty, sizeof duty);
}

static void corrupt_sample(fz_reader_t *r, fz_batch_t *x, magcal_sample_t *s)
{
    plausible(r, x, s);
    const uint8_t k = fz_u8(r);
    const int ax = (int)(fz_u8(r) % 3u);
    if (x->terms.on && k >= 250u) {
        /* a term input */
        magcal_real_t *slot = (ax == 0) ? &s->temp_C : &s->aux[ax - 1];
        *slot = real_of(mutate_value(r, d_of(*slot)));
        return;
    }
    switch (k % 10u) {
    case 0: s->b_nT[ax] = (magcal_real_t)NAN; break;
    case 1: s->b_nT[ax] = (magcal_real_t)INFINITY; break;
    case 2: s->b_nT[ax] = real_of(fz_raw_double(r)); break;
    case 3: s->b_nT[0] = s->b_nT[1] = s->b_nT[2] = (magcal_real_t)0.0; break;
    case 4: s->duty[ax] = (magcal_real_t)NAN; break;
    case 5: s->duty[ax] = real_of(fz_raw_double(r)); break;
    case 6: s->href_nT = real_of(fz_raw_double(r)); break;
    case 7: s->href_sigma_nT = real_of(fz_raw_double(r)); break;
    case 8: s->href_nT = (magcal_real_t)0.0; break;
    default: s->b_nT[ax] = real_of(mutate_value(r, d_of(s->b_nT[ax]))); break;
    }
}

static int info_ok(fz_batch_t *x, magcal_batch_info_t *info, fz_fail_t *fail)
{
    const magcal_status_t st = magcal_batch_get_info(&x->batch, info);
    if (st != MAGCAL_OK) {
        return fz_fail(fail, "get_info: %s", magcal_status_str(st));
    }
    if (!(info->solve_status == MAGCAL_BATCH_ERR_NOT_SOLVED || solve_status_ok(info->solve_status, &x->opt))) {
        return fz_fail(fail, "info.solve_status %s", magcal_status_str(info->solve_status));
    }
    if ((int)info->phase < 0 || (int)info->phase > 2 || info->iterations > MAGCAL_BATCH_MAX_ITER) {
        return fz_fail(fail, "info.phase %d, iterations %u", (int)info->phase, (unsigned)info->iterations);
    }
    if ((info->k_idle & ~info->k_dropped) != 0u || info->k_dropped > 7u) {
        return fz_fail(fail, "info.k_idle 0x%x not within k_dropped 0x%x", (unsigned)info->k_idle,
                       (unsigned)info->k_dropped);
    }
    for (int i = 0; i < 3; ++i) {
        if (!isfinite(d_of(info->duty_sd[i])) || info->duty_sd[i] < 0) {
            return fz_fail(fail, "info.duty_sd[%d] = %g", i, d_of(info->duty_sd[i]));
        }
    }
    return 0;
}

/* A calibration inside the plausibility bounds, zero where the model has no K. */
static int calibration_ok(const magcal_config_t *c, const magcal_real_t b[3], const magcal_real_t d[6],
                          const magcal_real_t k[3][3], const char *what, fz_fail_t *fail)
{
    const double sl = 1.0 + FZ_BOUND_SLACK;
    for (int i = 0; i < 3; ++i) {
        if (!isfinite(d_of(b[i])) || fabs(d_of(b[i])) > d_of(c->max_bias_nT) * sl) {
            return fz_fail(fail, "%s: bias[%d] = %g (max_bias_nT %g)", what, i, d_of(b[i]), d_of(c->max_bias_nT));
        }
        const double e = 1.0 + d_of(d[i]);
        if (!isfinite(e) || e < d_of(c->eig_min) / sl || e > d_of(c->eig_max) * sl) {
            return fz_fail(fail, "%s: 1 + D%d%d = %g outside the eigenvalue bounds", what, i + 1, i + 1, e);
        }
        for (int j = 0; j < 3; ++j) {
            const double kv = d_of(k[i][j]);
            if (k_used(c->model, i, j) ? (!isfinite(kv) || fabs(kv) > d_of(c->max_k_nT) * sl) : kv != 0.0) {
                return fz_fail(fail, "%s: K[%d][%d] = %g", what, i, j, kv);
            }
        }
    }
    for (int i = 3; i < 6; ++i) {
        if (!isfinite(d_of(d[i]))) {
            return fz_fail(fail, "%s: D not finite", what);
        }
    }
    return 0;
}

/* The solved terms: finite where enabled. */
static int terms_ok(const magcal_config_t *c, const magcal_calibration_t *cal, fz_fail_t *fail)
{
    const unsigned t = c->aux.terms;
    for (int i = 0; i < 3; ++i) {
        const int bad = ((t & MAGCAL_TERM_TEMP_BIAS) != 0u && !isfinite(d_of(cal->temp_bias_nT_C[i]))) ||
                        ((t & MAGCAL_TERM_TEMP_SCALE) != 0u && !isfinite(d_of(cal->temp_D_C[i]))) ||
                        ((t & MAGCAL_TERM_AUX1) != 0u && !isfinite(d_of(cal->aux_G_nT[0][i]))) ||
                        ((t & MAGCAL_TERM_AUX2) != 0u && !isfinite(d_of(cal->aux_G_nT[1][i])));
        if (bad) {
            return fz_fail(fail, "solve: a term of axis %d not finite (terms 0x%x)", i, t);
        }
    }
    return 0;
}

static int op_add(fz_batch_t *x, const magcal_sample_t *s, fz_fail_t *fail)
{
    magcal_batch_info_t i0, i1;
    if (info_ok(x, &i0, fail)) {
        return 1;
    }
    const magcal_status_t st = magcal_batch_add(&x->batch, s);
    x->samples++;
    if (!(st == MAGCAL_OK || add_rejection(st, x->cfg.aux.terms)) || !named(st)) {
        return fz_fail(fail, "add: %d (%s) not documented", (int)st, magcal_status_str(st));
    }
    if (info_ok(x, &i1, fail)) {
        return 1;
    }
    const int ok = st == MAGCAL_OK;
    if (i1.accepted != i0.accepted + (ok ? 1u : 0u) || i1.rejected != i0.rejected + (ok ? 0u : 1u)) {
        return fz_fail(fail, "add %s: accepted %u -> %u, rejected %u -> %u", magcal_status_str(st),
                       (unsigned)i0.accepted, (unsigned)i1.accepted, (unsigned)i0.rejected, (unsigned)i1.rejected);
    }
    return 0;
}

static int op_solve(fz_reader_t *r, fz_batch_t *x, fz_fail_t *fail)
{
    const int n = (int)x->cfg.model + fz_terms_states(x->cfg.aux.terms);
    const uint8_t mode = fz_u8(r) % 4u;
    const uint32_t full = (uint32_t)(n * n);
    const uint32_t len = (mode == 1u) ? full - 1u - (uint32_t)(fz_u8(r) % full) : full;
    magcal_real_t *cov = (mode == 2u) ? NULL : x->cov;
    magcal_calibration_t cal;
    const unsigned char sentinel = 0xA5u;
    memset(&cal, sentinel, sizeof cal);
    memset(x->cov, sentinel, sizeof x->cov);
    magcal_batch_info_t info;
    if (info_ok(x, &info, fail)) {
        return 1;
    }
    const uint32_t accepted = info.accepted;
    const magcal_status_t st = magcal_batch_solve(&x->batch, &cal, cov, len);
    x->solves++;
    if (cov != NULL && len < full) {
        if (st != MAGCAL_ERR_ARG) {
            return fz_fail(fail, "solve with cov_len %u < %u: %s", (unsigned)len, (unsigned)full,
                           magcal_status_str(st));
        }
    } else if (!solve_status_ok(st, &x->opt) || !named(st)) {
        return fz_fail(fail, "solve: %d (%s) not documented", (int)st, magcal_status_str(st));
    }
    if (st == MAGCAL_OK && accepted < x->opt.min_samples) {
        return fz_fail(fail, "solve OK with %u samples, min_samples %u", (unsigned)accepted,
                       (unsigned)x->opt.min_samples);
    }
    if (st != MAGCAL_OK) {
        const unsigned char *p = (const unsigned char *)&cal;
        for (size_t i = 0; i < sizeof cal; ++i) {
            if (p[i] != sentinel) {
                return fz_fail(fail, "solve failed (%s) but wrote cal", magcal_status_str(st));
            }
        }
        p = (const unsigned char *)x->cov;
        for (size_t i = 0; i < sizeof x->cov; ++i) {
            if (p[i] != sentinel) {
                return fz_fail(fail, "solve failed (%s) but wrote cov", magcal_status_str(st));
            }
        }
        return 0;
    }
    if (calibration_ok(&x->cfg, cal.bias_nT, cal.D, cal.K_nT, "solve", fail) || terms_ok(&x->cfg, &cal, fail)) {
        return 1;
    }
    if (cov != NULL) {
        for (int i = 0; i < n * n; ++i) {
            x->covd[i] = d_of(x->cov[i]);
        }
        const int bad = fz_cholesky_pd(x->covd, n, x->work);
        if (bad != 0) {
            return fz_fail(fail, "solve: covariance not positive definite (pivot %d)", bad);
        }
    }
    /* get_estimate gives the same solution */
    magcal_estimate_t e;
    const magcal_status_t es = magcal_batch_get_estimate(&x->batch, &e);
    if (es != MAGCAL_OK || e.converged != 1u || e.model != x->cfg.model ||
        memcmp(e.bias_nT, cal.bias_nT, sizeof e.bias_nT) != 0 || memcmp(e.D, cal.D, sizeof e.D) != 0 ||
        memcmp(e.K_nT, cal.K_nT, sizeof e.K_nT) != 0) {
        return fz_fail(fail, "get_estimate after a solve: %s, not the solution", magcal_status_str(es));
    }
    for (int i = 0; i < 3; ++i) {
        if (!isfinite(d_of(e.bias_sigma_nT[i])) || e.bias_sigma_nT[i] < 0) {
            return fz_fail(fail, "get_estimate: bias sigma %g", d_of(e.bias_sigma_nT[i]));
        }
    }
    return 0;
}

/* get_estimate answers exactly when the last solve succeeded. */
static int op_estimate(fz_batch_t *x, fz_fail_t *fail)
{
    magcal_batch_info_t info;
    if (info_ok(x, &info, fail)) {
        return 1;
    }
    magcal_estimate_t e;
    const magcal_status_t st = magcal_batch_get_estimate(&x->batch, &e);
    if (st != (info.solve_status == MAGCAL_OK ? MAGCAL_OK : MAGCAL_BATCH_ERR_NOT_SOLVED)) {
        return fz_fail(fail, "get_estimate %s with solve_status %s", magcal_status_str(st),
                       magcal_status_str(info.solve_status));
    }
    return (st == MAGCAL_OK) ? calibration_ok(&x->cfg, e.bias_nT, e.D, e.K_nT, "get_estimate", fail) : 0;
}

static int op_load(fz_reader_t *r, fz_batch_t *x, fz_fail_t *fail)
{
    const int other = (fz_u8(r) & 1u) != 0u;
    magcal_filter_t *f = &x->filt;
    if (other) {
        magcal_config_t c;
        (void)magcal_config_default(&c, x->cfg.model == MAGCAL_MODEL_9 ? MAGCAL_MODEL_18 : MAGCAL_MODEL_9);
        if (magcal_init(&x->other, &c) != MAGCAL_OK) {
            return fz_fail(fail, "default configuration refused");
        }
        f = &x->other;
    } else if (!x->filt_ok) {
        return 0;
    }
    magcal_batch_info_t info;
    if (info_ok(x, &info, fail)) {
        return 1;
    }
    const magcal_status_t st = magcal_batch_load(&x->batch, f);
    if (info.solve_status != MAGCAL_OK) {
        return (st != MAGCAL_BATCH_ERR_NOT_SOLVED) ? fz_fail(fail, "load before a solve: %s", magcal_status_str(st))
                                                   : 0;
    }
    if (other) {
        return (st != MAGCAL_ERR_ARG) ? fz_fail(fail, "load into another model: %s", magcal_status_str(st)) : 0;
    }
    if (!(st == MAGCAL_OK || st == MAGCAL_ERR_LOAD_VALUE || st == MAGCAL_ERR_LOAD_SIGMA)) {
        return fz_fail(fail, "load: %s", magcal_status_str(st));
    }
    magcal_estimate_t e;
    if (magcal_get_estimate(f, &e) != MAGCAL_OK) {
        return fz_fail(fail, "filter estimate after load refused");
    }
    return calibration_ok(&x->cfg, e.bias_nT, e.D, e.K_nT, "filter after load", fail);
}

static int op_step(fz_reader_t *r, fz_batch_t *x, fz_fail_t *fail)
{
    if (!x->filt_ok) {
        return 0;
    }
    magcal_sample_t s;
    if (fz_u8(r) < 240u) {
        plausible(r, x, &s);
    } else {
        corrupt_sample(r, x, &s);
    }
    magcal_result_t res;
    const magcal_status_t st = magcal_batch_step(&x->batch, &x->filt, &s, &res);
    x->samples++;
    if (!(st == MAGCAL_OK || is_rejection(st)) || st != res.status || !named(st)) {
        return fz_fail(fail, "batch_step: %s (result %s)", magcal_status_str(st), magcal_status_str(res.status));
    }
    magcal_estimate_t e;
    if (magcal_get_estimate(&x->filt, &e) != MAGCAL_OK) {
        return fz_fail(fail, "filter estimate refused after batch_step");
    }
    magcal_batch_info_t info;
    return info_ok(x, &info, fail) || calibration_ok(&x->cfg, e.bias_nT, e.D, e.K_nT, "filter", fail);
}

static int op_reset(fz_batch_t *x, fz_fail_t *fail)
{
    const magcal_status_t st = magcal_batch_reset(&x->batch);
    magcal_batch_info_t info;
    if (st != MAGCAL_OK || info_ok(x, &info, fail)) {
        return st != MAGCAL_OK ? fz_fail(fail, "reset: %s", magcal_status_str(st)) : 1;
    }
    if (info.accepted != 0u || info.rejected != 0u || info.solve_status != MAGCAL_BATCH_ERR_NOT_SOLVED) {
        return fz_fail(fail, "reset: counts %u/%u, solve_status %s", (unsigned)info.accepted, (unsigned)info.rejected,
                       magcal_status_str(info.solve_status));
    }
    return 0;
}

static int run_ops(fz_reader_t *r, fz_batch_t *x, fz_fail_t *fail)
{
    for (int op = 0; op < FZ_MAX_OPS && fz_left(r) > 0 && x->samples < FZ_MAX_SAMPLES; ++op) {
        const uint8_t code = fz_u8(r);
        magcal_sample_t s;
        int bad = 0;
        if (code < 170u) {
            plausible(r, x, &s);
            bad = op_add(x, &s, fail);
        } else if (code < 180u) {
            corrupt_sample(r, x, &s);
            bad = op_add(x, &s, fail);
        } else if (code < 190u) {
            /* a run of plausible samples from a generator seeded by two bytes */
            const int len = 1 + (int)fz_u8(r);
            uint64_t seed = 0x9E3779B97F4A7C15ull ^ fz_u16(r);
            for (int k = 0; k < len && !bad && x->samples < FZ_MAX_SAMPLES; ++k) {
                uint8_t g[FZ_GEN_BYTES];
                fz_gen(&seed, g, sizeof g);
                fz_reader_t gr;
                fz_reader_init(&gr, g, sizeof g);
                plausible(&gr, x, &s);
                bad = op_add(x, &s, fail);
            }
        } else if (code < 205u) {
            bad = (x->solves < FZ_MAX_SOLVES) ? op_solve(r, x, fail) : 0;
        } else if (code < 215u) {
            bad = op_estimate(x, fail);
        } else if (code < 225u) {
            bad = op_load(r, x, fail);
        } else if (code < 245u) {
            bad = op_step(r, x, fail);
        } else if (code < 250u) {
            magcal_batch_info_t info;
            bad = info_ok(x, &info, fail);
        } else {
            bad = op_reset(x, fail);
        }
        if (bad) {
            char tmp[sizeof fail->msg];
            memcpy(tmp, fail->msg, sizeof tmp);
            (void)snprintf(fail->msg, sizeof fail->msg, "op %d (code %u, model %d, lag %u): %.400s", op, (unsigned)code,
                           (int)x->cfg.model, (unsigned)x->cfg.duty_lag, tmp);
            return 1;
        }
    }
    return 0;
}

int fz_batch_run(const uint8_t *data, size_t size, fz_fail_t *fail)
{
    static fz_batch_t x;
    memset(&x, 0, sizeof x);
    fz_reader_t r;
    fz_reader_init(&r, data, size);
    build_config(&r, &x);
    /* The configuration verdict is that of magcal_init; then the options. */
    const magcal_status_t fst = magcal_init(&x.filt, &x.cfg);
    x.filt_ok = fst == MAGCAL_OK;
    const int opt_bad =
        !(isfinite(d_of(x.opt.min_info_ratio)) && x.opt.min_info_ratio > 0 && x.opt.min_info_ratio < 1) ||
        x.opt.min_samples == 0u || x.opt.n_collect == 0u ||
        !(isfinite(d_of(x.opt.min_temp_sd_C)) && x.opt.min_temp_sd_C >= 0) ||
        !(isfinite(d_of(x.opt.min_aux_sd)) && x.opt.min_aux_sd >= 0);
    /* the batch refuses the misalignment (it needs vectors: magcal_vbatch.h) after the options */
    const int misalign = (x.cfg.aux.terms & MAGCAL_TERM_MISALIGN) != 0u;
    const magcal_status_t want = (fst != MAGCAL_OK) ? fst
                                 : opt_bad          ? MAGCAL_ERR_ARG
                                 : misalign         ? MAGCAL_ERR_CFG_TERMS
                                                    : MAGCAL_OK;
    const magcal_status_t st = magcal_batch_init(&x.batch, &x.cfg, &x.opt);
    if (st != want) {
        return fz_fail(fail, "batch_init: %s, expected %s (magcal_init %s, options %s)", magcal_status_str(st),
                       magcal_status_str(want), magcal_status_str(fst), opt_bad ? "invalid" : "valid");
    }
    if (st != MAGCAL_OK) {
        magcal_sample_t s;
        memset(&s, 0, sizeof s);
        const magcal_status_t st2 = magcal_batch_add(&x.batch, &s);
        return (st2 != MAGCAL_ERR_NOT_INIT) ? fz_fail(fail, "add after a refused init: %s", magcal_status_str(st2)) : 0;
    }
    /* the truth: bias +/-5,080 nT, K +/-1,270 nT per duty, D +/-0.0127 (symmetric) */
    for (int i = 0; i < 3; ++i) {
        x.bias[i] = (double)(int8_t)fz_u8(&r) * 40.0;
        for (int j = 0; j < 3; ++j) {
            const double k = (double)(int8_t)fz_u8(&r) * 10.0;
            x.K[i][j] = k_used(x.cfg.model, i, j) ? k : 0.0;
        }
    }
    static const int di[6][2] = {{0, 0}, {1, 1}, {2, 2}, {0, 1}, {0, 2}, {1, 2}};
    for (int k = 0; k < 6; ++k) {
        const double d = (double)(int8_t)fz_u8(&r) * 1e-4;
        x.D[di[k][0]][di[k][1]] = d;
        x.D[di[k][1]][di[k][0]] = d;
    }
    return run_ops(&r, &x, fail);
}

#ifdef FZ_LIBFUZZER
int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    fz_fail_t fail;
    if (fz_batch_run(data, size, &fail) != 0) {
        fprintf(stderr, "fuzz_batch invariant failed: %s\n", fail.msg);
        abort();
    }
    return 0;
}
#endif
