/* SPDX-License-Identifier: Apache-2.0 */
/* Fuzz harness of the fixed-point filter (magcal_q31.h): a configuration
 * derived from the fuzz bytes around magcal_q31_config_default, then a
 * sequence of calls (plausible, raw and corrupted samples, repeated
 * readings, bursts, reset, apply, check, save/restore of intact, changed
 * and truncated buffers, recover_config, get_adapt), with the invariants
 * of magcal_q31.h checked after every call. See docs/reliability.md. */
#include "fuzz_q31.h"

#include <math.h>
#include <stddef.h>
#include <stdlib.h>
#include <string.h>

#include "magcal/magcal_q31.h"

#define FZ_MAX_OPS 600
#define FZ_MAX_STEPS 1500
#define FZ_FLAG_BIT(f) | (f)
#define FZ_KNOWN_FLAGS (0u MAGCAL_FLAG_LIST(FZ_FLAG_BIT))
#define FZ_MISFIT_ALL (MAGCAL_Q31_MISFIT_LAG | MAGCAL_Q31_MISFIT_CORRELATED | MAGCAL_Q31_MISFIT_NOISE)
#define FZ_PI 3.14159265358979323846
#define FZ_BUF_MAX 4096u
#define Q8 256.0
#define Q30 1073741824.0
#define US_PER_S 1000000
/* Slack of the bound checks: one unit of the Q8 result plus the rounding
 * of the normalisation (the bounds are held in Q28 of field_norm_nT). */
#define FZ_BOUND_SLACK_REL 1e-6
#define FZ_BOUND_SLACK_Q8 2.0

/* The configuration words between lsb_nT_q16 and integrity_check: every
 * one is a 32-bit integer, so they are mutated as words (a field added
 * to the header is fuzzed without an edit here). */
#define FZ_CFG_FIRST offsetof(magcal_q31_config_t, lsb_nT_q16)
#define FZ_CFG_WORDS ((offsetof(magcal_q31_config_t, integrity_check) - FZ_CFG_FIRST) / sizeof(uint32_t))

static uint32_t mutate_word(fz_reader_t *r, uint32_t v)
{
    switch (fz_u8(r) % 12u) {
    case 0: return 0u;
    case 1: return 1u;
    case 2: return UINT32_MAX;
    case 3: return (uint32_t)INT32_MAX;
    case 4: return 0x80000000u;
    case 5: return v << 1;
    case 6: return v >> 1;
    case 7: return (uint32_t)((int64_t)v + (int8_t)fz_u8(r));
    case 8: return (uint32_t)fz_u16(r) | ((uint32_t)fz_u16(r) << 16);
    case 9: return v - 1u;
    case 10: return v + 1u;
    default: {
        /* a relative change of -2 to +2 */
        const int64_t w = (int64_t)v + ((int64_t)v * (int8_t)fz_u8(r)) / 64;
        return (w < 0) ? 0u : (w > (int64_t)UINT32_MAX) ? UINT32_MAX : (uint32_t)w;
    }
    }
}

static void build_config(fz_reader_t *r, magcal_q31_config_t *c)
{
    const uint8_t msel = fz_u8(r);
    const magcal_model_t model = (msel < 85u) ? MAGCAL_MODEL_9 : (msel < 170u) ? MAGCAL_MODEL_12 : MAGCAL_MODEL_18;
    (void)magcal_q31_config_default(c, model);
    if (msel >= 250u) {
        static const int bad_models[6] = {0, 10, 17, 19, -9, 255};
        c->model = (magcal_model_t)bad_models[msel - 250u];
    }
    const uint8_t lag = fz_u8(r);
    c->duty_lag = (lag < 120u) ? 0u : (lag < 240u) ? 1u : lag;
    /* Up to 15 mutations, each (word index, mutation): an input means the
     * same configuration when the header gains a field at its end. */
    unsigned char *base = (unsigned char *)c + FZ_CFG_FIRST;
    const int n_mut = (int)(fz_u8(r) % 16u);
    for (int k = 0; k < n_mut; ++k) {
        const size_t i = (size_t)fz_u8(r) % FZ_CFG_WORDS;
        uint32_t w;
        memcpy(&w, base + i * sizeof w, sizeof w);
        w = mutate_word(r, w);
        memcpy(base + i * sizeof w, &w, sizeof w);
    }
    const uint8_t ic = fz_u8(r);
    if (ic >= 128u) {
        c->integrity_check = (ic >= 250u) ? ic : 0u;
    }
}

static int is_cfg_error(magcal_status_t st)
{
    return (int)st <= -10 && (int)st >= -39;
}

static int is_persist_error(magcal_status_t st)
{
    return (int)st <= -70 && (int)st >= -79;
}

static int named(magcal_status_t st)
{
    return strcmp(magcal_status_str(st), "MAGCAL_UNKNOWN") != 0;
}

/* The rejections magcal_q31_step documents (integers have no NaN). */
static int q31_rejection(magcal_status_t st)
{
    static const magcal_status_t doc[] = {
        MAGCAL_REJ_B_RANGE,    MAGCAL_REJ_B_NEAR_ZERO,     MAGCAL_REJ_STUCK,
        MAGCAL_REJ_DUTY_RANGE, MAGCAL_REJ_HREF_RANGE,      MAGCAL_REJ_TIME_NOT_INCREASING,
        MAGCAL_REJ_TIME_JUMP,  MAGCAL_REJ_NO_DUTY_HISTORY, MAGCAL_REJ_SPIKE,
        MAGCAL_REJ_OUTLIER,    MAGCAL_REJ_BOUNDS,          MAGCAL_REJ_COVARIANCE,
        MAGCAL_REJ_NUMERIC};
    for (size_t i = 0; i < sizeof doc / sizeof doc[0]; ++i) {
        if (st == doc[i]) {
            return 1;
        }
    }
    return 0;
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

typedef struct {
    magcal_q31_filter_t filt;
    magcal_q31_config_t cfg; /* as given to init */
    magcal_q31_estimate_t initial;
    /* the truth the plausible samples come from (nT, -, nT per duty) */
    double bias[3], K[3][3], D[3][3];
    double lsb_nT;
    int64_t t_us;
    int32_t prev_duty[3]; /* duty of the previous sample (lag 1 truth) */
    magcal_q31_sample_t last;
    int have_last;
    /* the estimate and counters after the last checked step (valid while
     * nothing else was called since): saves two reads per step */
    magcal_q31_estimate_t cached_est;
    magcal_counters_t cached_cnt;
    int have_cached;
    int steps;
    uint8_t buf[FZ_BUF_MAX];
    uint8_t buf2[FZ_BUF_MAX];
} fz_q31_t;

/* Values only (a rejection may grow the sigmas). */
static int values_equal(const magcal_q31_estimate_t *a, const magcal_q31_estimate_t *b)
{
    return memcmp(a->bias_nT_q8, b->bias_nT_q8, sizeof a->bias_nT_q8) == 0 &&
           memcmp(a->D_q30, b->D_q30, sizeof a->D_q30) == 0 && memcmp(a->K_nT_q8, b->K_nT_q8, sizeof a->K_nT_q8) == 0;
}

static int estimate_ok(fz_q31_t *x, magcal_q31_estimate_t *e, fz_fail_t *fail)
{
    const magcal_status_t st = magcal_q31_get_estimate(&x->filt, e);
    if (st != MAGCAL_OK) {
        return fz_fail(fail, "get_estimate on an intact filter: %s", magcal_status_str(st));
    }
    const magcal_q31_config_t *c = &x->cfg;
    if (e->model != c->model || e->converged > 1u) {
        return fz_fail(fail, "estimate model %d converged %u", (int)e->model, (unsigned)e->converged);
    }
    const double bmax = (double)c->max_bias_nT * Q8 * (1.0 + FZ_BOUND_SLACK_REL) + FZ_BOUND_SLACK_Q8;
    const double kmax = (double)c->max_k_nT * Q8 * (1.0 + FZ_BOUND_SLACK_REL) + FZ_BOUND_SLACK_Q8;
    for (int i = 0; i < 3; ++i) {
        if (fabs((double)e->bias_nT_q8[i]) > bmax || e->bias_sigma_nT_q8[i] < 0) {
            return fz_fail(fail, "bias[%d] %d Q8 (sigma %d) beyond max_bias_nT %u", i, (int)e->bias_nT_q8[i],
                           (int)e->bias_sigma_nT_q8[i], (unsigned)c->max_bias_nT);
        }
        /* a diagonal element of I + D lies between its extreme eigenvalues */
        const double dii = 1.0 + (double)e->D_q30[i] / Q30;
        const double slack = 4.0 / Q30 + 1e-6;
        if (dii < (double)c->eig_min_q30 / Q30 - slack || dii > (double)c->eig_max_q30 / Q30 + slack) {
            return fz_fail(fail, "1 + D%d%d = %.9g outside the eigenvalue bounds", i + 1, i + 1, dii);
        }
        for (int j = 0; j < 3; ++j) {
            const int32_t k = e->K_nT_q8[i][j];
            if (k_used(c->model, i, j) ? fabs((double)k) > kmax : k != 0) {
                return fz_fail(fail, "K[%d][%d] = %d Q8 (model %d, max_k_nT %u)", i, j, (int)k, (int)c->model,
                               (unsigned)c->max_k_nT);
            }
            if (e->K_sigma_nT_q8[i][j] < 0) {
                return fz_fail(fail, "K sigma negative");
            }
        }
    }
    for (int i = 0; i < 6; ++i) {
        if (e->D_sigma_q30[i] < 0) {
            return fz_fail(fail, "D sigma negative");
        }
    }
    return 0;
}

static int counters_ok(const magcal_counters_t *c, fz_fail_t *fail)
{
    uint64_t sum = c->used;
    for (int i = 0; i < MAGCAL_REJECT_COUNT; ++i) {
        sum += c->rejected[i];
    }
    if (sum != c->samples) {
        return fz_fail(fail, "counters: used + rejected = %llu, samples %u", (unsigned long long)sum,
                       (unsigned)c->samples);
    }
    return 0;
}

static int32_t sat32(double v)
{
    if (!(v > -2147483648.0)) {
        return INT32_MIN;
    }
    if (v > 2147483647.0) {
        return INT32_MAX;
    }
    return (int32_t)lround(v);
}

static uint32_t satu32(double v)
{
    if (!(v > 0.0)) {
        return 0u;
    }
    return (v > 4294967295.0) ? UINT32_MAX : (uint32_t)llround(v);
}

/* t + d, wrapping (a raw time may lie anywhere in the int64 range). */
static int64_t t_plus(int64_t t, int64_t d)
{
    return (int64_t)((uint64_t)t + (uint64_t)d);
}

/* Finding Q1 (docs/reliability.md, fixed): the step converted a count to
 * Q28 before its range check, and a count beyond about 1.6e9 overflowed
 * int64. With FZ_TOLERATE=Q1 in the environment counts are kept within
 * twice the sensor range (and 2^30), for a campaign against an older
 * library. */
static int tolerate(const char *id)
{
    const char *t = getenv("FZ_TOLERATE");
    return t != NULL && strstr(t, id) != NULL;
}

static int32_t count_of(const magcal_q31_config_t *cfg, int32_t c)
{
    if (!tolerate("Q1")) {
        return c;
    }
    /* twice the range (still saturated): |c G| < 2^51 for a valid configuration */
    const int64_t r = 2 * (int64_t)cfg->sensor_range_counts + 1;
    const int64_t lim = (r < ((int64_t)1 << 30)) ? r : ((int64_t)1 << 30);
    return (int32_t)((c > lim) ? lim : (c < -lim) ? -lim : c);
}

/* A sample of the truth: B = (I + D)^-1 (H + b + K u) + noise, in counts. */
static void plausible(fz_reader_t *r, fz_q31_t *x, int64_t dt_us, magcal_q31_sample_t *s)
{
    static const double mags[4] = {15000.0, 30000.0, 45000.0, 60000.0};
    const double ct = 1.0 - 2.0 * (double)fz_u16(r) / 65535.0;
    const double ph = 2.0 * FZ_PI * (double)fz_u16(r) / 65535.0;
    const uint8_t mb = fz_u8(r);
    const double m = mags[mb & 3u] + (double)(mb >> 2) * 100.0;
    const double st = sqrt(fmax(0.0, 1.0 - ct * ct));
    const double h[3] = {m * st * cos(ph), m * st * sin(ph), m * ct};
    int32_t duty[3];
    for (int i = 0; i < 3; ++i) {
        duty[i] = (int32_t)(int8_t)fz_u8(r) * 256;
    }
    const int32_t *acting = (x->cfg.duty_lag == 1u) ? x->prev_duty : duty;
    double v[3];
    for (int i = 0; i < 3; ++i) {
        v[i] = h[i] + x->bias[i];
        for (int j = 0; j < 3; ++j) {
            v[i] += x->K[i][j] * (double)acting[j] / (double)MAGCAL_Q31_DUTY_ONE;
        }
    }
    /* (I + D)^-1 v by Cramer's rule */
    double a[3][3];
    for (int i = 0; i < 3; ++i) {
        for (int j = 0; j < 3; ++j) {
            a[i][j] = (i == j ? 1.0 : 0.0) + x->D[i][j];
        }
    }
    const double det = a[0][0] * (a[1][1] * a[2][2] - a[1][2] * a[2][1]) -
                       a[0][1] * (a[1][0] * a[2][2] - a[1][2] * a[2][0]) +
                       a[0][2] * (a[1][0] * a[2][1] - a[1][1] * a[2][0]);
    double b[3];
    for (int k = 0; k < 3; ++k) {
        double m3[3][3];
        memcpy(m3, a, sizeof m3);
        for (int i = 0; i < 3; ++i) {
            m3[i][k] = v[i];
        }
        b[k] = (m3[0][0] * (m3[1][1] * m3[2][2] - m3[1][2] * m3[2][1]) -
                m3[0][1] * (m3[1][0] * m3[2][2] - m3[1][2] * m3[2][0]) +
                m3[0][2] * (m3[1][0] * m3[2][1] - m3[1][1] * m3[2][0])) /
               det;
    }
    memset(s, 0, sizeof *s);
    x->t_us = t_plus(x->t_us, dt_us);
    s->t_us = x->t_us;
    for (int i = 0; i < 3; ++i) {
        const double noise = (double)(int8_t)fz_u8(r) * 0.5;
        s->b_counts[i] = count_of(&x->cfg, sat32((b[i] + noise) / x->lsb_nT));
        s->duty_q15[i] = duty[i];
    }
    s->href_nT_q8 = satu32(m * Q8);
    memcpy(x->prev_duty, duty, sizeof duty);
}

static int64_t dt_of(uint8_t b)
{
    static const int64_t table[8] = {100000, 500000, 1000000, 1000000, 1000000, 2000000, 5000000, 20000000};
    return table[b & 7u];
}

/* One step with every check of its result. */
static int step_checked(fz_q31_t *x, const magcal_q31_sample_t *s, fz_fail_t *fail)
{
    magcal_q31_estimate_t before, after;
    magcal_counters_t c0, c1;
    if (x->have_cached) {
        before = x->cached_est;
        c0 = x->cached_cnt;
    } else if (estimate_ok(x, &before, fail) || magcal_q31_get_counters(&x->filt, &c0) != MAGCAL_OK) {
        return 1;
    }
    x->have_cached = 0;
    magcal_q31_result_t res;
    memset(&res, 0xA5, sizeof res);
    const magcal_status_t st = magcal_q31_step(&x->filt, s, &res);
    x->steps++;
    x->last = *s;
    x->have_last = 1;
    if (st != res.status) {
        return fz_fail(fail, "step returned %s, result.status %s", magcal_status_str(st),
                       magcal_status_str(res.status));
    }
    if (st != MAGCAL_OK && !q31_rejection(st)) {
        return fz_fail(fail, "step status %d (%s) not documented", (int)st, magcal_status_str(st));
    }
    if (!named(st)) {
        return fz_fail(fail, "step status %d has no name", (int)st);
    }
    if ((res.flags & ~FZ_KNOWN_FLAGS) != 0u) {
        return fz_fail(fail, "undocumented flags 0x%x", (unsigned)res.flags);
    }
    if ((res.flags & MAGCAL_FLAG_BIAS_MOVED) != 0u) {
        return fz_fail(fail, "BIAS_MOVED from the fixed-point filter (%s)", magcal_status_str(st));
    }
    if ((res.flags & MAGCAL_FLAG_SEU_RECOVERED) != 0u) {
        return fz_fail(fail, "SEU_RECOVERED with no upset (%s)", magcal_status_str(st));
    }
    if (st == MAGCAL_OK && (res.flags & MAGCAL_FLAG_CAL_VALID) == 0u) {
        return fz_fail(fail, "MAGCAL_OK without MAGCAL_FLAG_CAL_VALID");
    }
    if (estimate_ok(x, &after, fail) || magcal_q31_get_counters(&x->filt, &c1) != MAGCAL_OK || counters_ok(&c1, fail)) {
        return 1;
    }
    if (st != MAGCAL_OK && !values_equal(&before, &after)) {
        return fz_fail(fail, "rejected sample (%s) moved the estimate", magcal_status_str(st));
    }
    if (c1.samples != c0.samples + 1u || c1.recoveries != c0.recoveries) {
        return fz_fail(fail, "counters: samples %u -> %u, recoveries %u -> %u", (unsigned)c0.samples,
                       (unsigned)c1.samples, (unsigned)c0.recoveries, (unsigned)c1.recoveries);
    }
    const int idx = magcal_reject_index(st);
    if (st == MAGCAL_OK ? c1.used != c0.used + 1u : c1.rejected[idx] != c0.rejected[idx] + 1u) {
        return fz_fail(fail, "status %s not counted in its slot", magcal_status_str(st));
    }
    x->cached_est = after;
    x->cached_cnt = c1;
    x->have_cached = 1;
    return 0;
}

static void raw_sample(fz_reader_t *r, fz_q31_t *x, magcal_q31_sample_t *s)
{
    memset(s, 0, sizeof *s);
    const uint8_t tk = fz_u8(r);
    x->t_us = (tk < 200u) ? t_plus(x->t_us, dt_of(tk)) : (int64_t)fz_u64(r);
    s->t_us = x->t_us;
    for (int i = 0; i < 3; ++i) {
        s->b_counts[i] = count_of(&x->cfg, (int32_t)((uint32_t)fz_u16(r) | ((uint32_t)fz_u16(r) << 16)));
        s->duty_q15[i] = (int32_t)(int16_t)fz_u16(r) * ((fz_u8(r) & 1u) ? 1 : 2);
    }
    s->href_nT_q8 = (uint32_t)fz_u16(r) | ((uint32_t)fz_u16(r) << 16);
}

static void corrupt_sample(fz_reader_t *r, fz_q31_t *x, magcal_q31_sample_t *s)
{
    plausible(r, x, dt_of(fz_u8(r)), s);
    const uint8_t k = fz_u8(r);
    const int ax = (int)(fz_u8(r) % 3u);
    switch (k % 12u) {
    case 0: s->b_counts[ax] = count_of(&x->cfg, INT32_MAX); break;
    case 1: s->b_counts[ax] = count_of(&x->cfg, INT32_MIN); break;
    case 2: s->b_counts[ax] = (int32_t)(x->cfg.sensor_range_counts + 1u); break;
    case 3: s->b_counts[0] = s->b_counts[1] = s->b_counts[2] = 0; break;
    case 4: s->duty_q15[ax] = MAGCAL_Q31_DUTY_ONE + 1; break;
    case 5: s->duty_q15[ax] = INT32_MIN; break;
    case 6: s->href_nT_q8 = 0u; break;
    case 7: s->href_nT_q8 = UINT32_MAX; break;
    case 8: s->t_us = t_plus(x->t_us, -dt_of(k)); break;
    case 9: s->t_us = INT64_MAX; break;
    case 10: s->t_us = INT64_MIN; break;
    default: s->t_us = t_plus(x->t_us, (int64_t)x->cfg.max_gap_s * US_PER_S + 1); break;
    }
}

static int op_apply(fz_reader_t *r, fz_q31_t *x, fz_fail_t *fail)
{
    int32_t b[3], u[3], out[3];
    const uint8_t mode = fz_u8(r);
    for (int i = 0; i < 3; ++i) {
        b[i] = (mode & 1u) ? (int32_t)((uint32_t)fz_u16(r) | ((uint32_t)fz_u16(r) << 16)) : (int32_t)(int16_t)fz_u16(r);
        u[i] = (mode & 2u) ? (int32_t)(int16_t)fz_u16(r) * 2 : (int32_t)(int8_t)fz_u8(r) * 256;
    }
    const int32_t *du = (mode & 4u) ? NULL : u;
    int expect_arg = 0;
    for (int i = 0; i < 3; ++i) {
        expect_arg |= llabs((long long)b[i]) > (long long)x->cfg.sensor_range_counts;
        expect_arg |= du != NULL && (du[i] < -MAGCAL_Q31_DUTY_ONE || du[i] > MAGCAL_Q31_DUTY_ONE);
    }
    const int32_t sentinel = 0x5A5A5A5A;
    out[0] = out[1] = out[2] = sentinel;
    const magcal_status_t st = magcal_q31_apply(&x->filt, b, du, out);
    if (st != (expect_arg ? MAGCAL_ERR_ARG : MAGCAL_OK)) {
        return fz_fail(fail, "apply: %s, expected %s", magcal_status_str(st), expect_arg ? "ERR_ARG" : "OK");
    }
    if (st != MAGCAL_OK && (out[0] != sentinel || out[1] != sentinel || out[2] != sentinel)) {
        return fz_fail(fail, "apply refused but wrote its output");
    }
    return 0;
}

/* Save, then restore into the same filter: the same estimate, bit for bit. */
static int op_save_restore(fz_reader_t *r, fz_q31_t *x, int kind, fz_fail_t *fail)
{
    magcal_q31_estimate_t e0, e1;
    if (estimate_ok(x, &e0, fail)) {
        return 1;
    }
    const uint32_t size = magcal_q31_save_size(&x->filt);
    if (size == 0u || size > FZ_BUF_MAX) {
        return fz_fail(fail, "save_size %u", (unsigned)size);
    }
    uint32_t written = 0u;
    magcal_status_t st = magcal_q31_save(&x->filt, x->buf, size - 1u, &written);
    if (st != MAGCAL_ERR_PERSIST_SPACE) {
        return fz_fail(fail, "save into a buffer one byte short: %s", magcal_status_str(st));
    }
    st = magcal_q31_save(&x->filt, x->buf, size, &written);
    if (st != MAGCAL_OK || written != size) {
        return fz_fail(fail, "save: %s, %u of %u bytes", magcal_status_str(st), (unsigned)written, (unsigned)size);
    }
    memcpy(x->buf2, x->buf, size);
    uint32_t len = size;
    if (kind == 1) {
        const uint32_t pos = (uint32_t)fz_u16(r) % size;
        const uint8_t flip = (uint8_t)(fz_u8(r) | 1u);
        x->buf2[pos] ^= flip;
    } else if (kind == 2) {
        len = (uint32_t)fz_u16(r) % size;
    }
    st = magcal_q31_restore(&x->filt, x->buf2, len);
    if (estimate_ok(x, &e1, fail)) {
        return 1;
    }
    if (kind == 0) {
        if (st != MAGCAL_OK || !values_equal(&e0, &e1)) {
            return fz_fail(fail, "restore of the saved buffer: %s, estimate %s", magcal_status_str(st),
                           values_equal(&e0, &e1) ? "kept" : "changed");
        }
    } else {
        if (!is_persist_error(st)) {
            return fz_fail(fail, "restore of a %s buffer: %s", kind == 1 ? "changed" : "truncated",
                           magcal_status_str(st));
        }
        if (memcmp(&e0, &e1, sizeof e0) != 0) {
            return fz_fail(fail, "refused restore changed the estimate");
        }
    }
    return 0;
}

static int op_check(fz_q31_t *x, fz_fail_t *fail)
{
    magcal_q31_estimate_t e0, e1;
    if (estimate_ok(x, &e0, fail)) {
        return 1;
    }
    uint8_t rec = 0xEEu;
    const magcal_status_t st = magcal_q31_check(&x->filt, &rec);
    if (st != MAGCAL_OK || rec != 0u) {
        return fz_fail(fail, "check on an intact filter: %s, recovered %u", magcal_status_str(st), (unsigned)rec);
    }
    if (estimate_ok(x, &e1, fail)) {
        return 1;
    }
    return memcmp(&e0, &e1, sizeof e0) != 0 ? fz_fail(fail, "check changed the estimate") : 0;
}

static int op_recover_config(fz_q31_t *x, fz_fail_t *fail)
{
    magcal_q31_estimate_t e0, e1;
    if (estimate_ok(x, &e0, fail)) {
        return 1;
    }
    const magcal_status_t st = magcal_q31_recover_config(&x->filt, &x->cfg);
    if (st != MAGCAL_OK) {
        return fz_fail(fail, "recover_config with the configuration of init: %s", magcal_status_str(st));
    }
    if (estimate_ok(x, &e1, fail)) {
        return 1;
    }
    return !values_equal(&e0, &e1) ? fz_fail(fail, "recover_config changed the estimate") : 0;
}

static int op_reset(fz_q31_t *x, fz_fail_t *fail)
{
    const magcal_status_t st = magcal_q31_reset(&x->filt);
    magcal_q31_estimate_t e;
    magcal_counters_t c;
    if (st != MAGCAL_OK || estimate_ok(x, &e, fail) || magcal_q31_get_counters(&x->filt, &c) != MAGCAL_OK) {
        return st != MAGCAL_OK ? fz_fail(fail, "reset: %s", magcal_status_str(st)) : 1;
    }
    if (memcmp(&e, &x->initial, sizeof e) != 0 || c.samples != 0u || c.used != 0u) {
        return fz_fail(fail, "reset: not the initial estimate or counters not cleared");
    }
    x->have_last = 0;
    return 0;
}

static int op_adapt(fz_q31_t *x, fz_fail_t *fail)
{
    magcal_q31_adapt_info_t a;
    const magcal_status_t st = magcal_q31_get_adapt(&x->filt, &a);
    if (st != MAGCAL_OK || (a.mismatch & ~(uint32_t)FZ_MISFIT_ALL) != 0u) {
        return fz_fail(fail, "get_adapt: %s, mismatch 0x%x", magcal_status_str(st), (unsigned)a.mismatch);
    }
    return 0;
}

static int run_ops(fz_reader_t *r, fz_q31_t *x, fz_fail_t *fail)
{
    for (int op = 0; op < FZ_MAX_OPS && fz_left(r) > 0 && x->steps < FZ_MAX_STEPS; ++op) {
        const uint8_t code = fz_u8(r);
        magcal_q31_sample_t s;
        int bad = 0;
        if (code >= 190u && !(code >= 240u && code < 245u)) {
            x->have_cached = 0; /* a call other than a step */
        }
        if (code < 160u) {
            plausible(r, x, dt_of(code), &s);
            bad = step_checked(x, &s, fail);
        } else if (code < 170u) {
            raw_sample(r, x, &s);
            bad = step_checked(x, &s, fail);
        } else if (code < 180u) {
            corrupt_sample(r, x, &s);
            bad = step_checked(x, &s, fail);
        } else if (code < 190u) {
            /* a stuck sensor: the last reading again, time moving on */
            const int reps = 1 + (int)(fz_u8(r) % 32u);
            if (!x->have_last) {
                plausible(r, x, dt_of(code), &x->last);
            }
            s = x->last;
            for (int k = 0; k < reps && !bad; ++k) {
                x->t_us = t_plus(x->t_us, US_PER_S);
                s.t_us = x->t_us;
                bad = step_checked(x, &s, fail);
            }
        } else if (code < 195u) {
            bad = op_reset(x, fail);
        } else if (code < 205u) {
            bad = op_apply(r, x, fail);
        } else if (code < 210u) {
            bad = op_check(x, fail);
        } else if (code < 220u) {
            bad = op_save_restore(r, x, 0, fail);
        } else if (code < 225u) {
            bad = op_save_restore(r, x, 1, fail);
        } else if (code < 230u) {
            bad = op_save_restore(r, x, 2, fail);
        } else if (code < 235u) {
            bad = op_adapt(x, fail);
        } else if (code < 240u) {
            bad = op_recover_config(x, fail);
        } else if (code < 245u) {
            /* a run from a generator seeded by two bytes: spacing 1-65 ms
             * (drives the factor small) or the usual 0.1-20 s */
            const int len = 1 + (int)fz_u8(r) + ((code & 1u) ? 256 : 0);
            const uint8_t g0 = fz_u8(r);
            const int64_t gap = (g0 < 128u) ? 1000 * (1 + (int64_t)(g0 % 65u)) : dt_of(g0);
            uint64_t seed = 0x9E3779B97F4A7C15ull ^ fz_u16(r);
            for (int k = 0; k < len && !bad && x->steps < FZ_MAX_STEPS; ++k) {
                uint8_t g[FZ_GEN_BYTES];
                fz_gen(&seed, g, sizeof g);
                fz_reader_t gr;
                fz_reader_init(&gr, g, sizeof g);
                plausible(&gr, x, gap, &s);
                bad = step_checked(x, &s, fail);
            }
        } else {
            /* result NULL is allowed */
            plausible(r, x, dt_of(code), &s);
            const magcal_status_t st = magcal_q31_step(&x->filt, &s, NULL);
            x->steps++;
            if (st != MAGCAL_OK && !q31_rejection(st)) {
                bad = fz_fail(fail, "step (result NULL): %s", magcal_status_str(st));
            }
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

int fz_q31_run(const uint8_t *data, size_t size, fz_fail_t *fail)
{
    static fz_q31_t x;
    memset(&x, 0, sizeof x);
    fz_reader_t r;
    fz_reader_init(&r, data, size);
    build_config(&r, &x.cfg);
    const magcal_status_t st = magcal_q31_init(&x.filt, &x.cfg);
    if (st != MAGCAL_OK) {
        if (!is_cfg_error(st) || !named(st)) {
            return fz_fail(fail, "init: %d (%s) is not a MAGCAL_ERR_CFG_* code", (int)st, magcal_status_str(st));
        }
        magcal_q31_sample_t s;
        memset(&s, 0, sizeof s);
        const magcal_status_t st2 = magcal_q31_step(&x.filt, &s, NULL);
        return (st2 != MAGCAL_ERR_NOT_INIT) ? fz_fail(fail, "step after a refused init: %s", magcal_status_str(st2))
                                            : 0;
    }
    if (estimate_ok(&x, &x.initial, fail)) {
        return 1;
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
    x.lsb_nT = (double)x.cfg.lsb_nT_q16 / 65536.0;
    x.t_us = (int64_t)fz_u16(&r) * US_PER_S;
    if (run_ops(&r, &x, fail)) {
        return 1;
    }
    if (getenv("FZ_VERBOSE") != NULL) {
        magcal_counters_t c;
        magcal_q31_estimate_t e;
        (void)magcal_q31_get_counters(&x.filt, &c);
        (void)magcal_q31_get_estimate(&x.filt, &e);
        fprintf(stderr, "run: %d steps, %u samples, %u used, converged %u, bias %g %g %g nT (truth %g %g %g)\n",
                x.steps, (unsigned)c.samples, (unsigned)c.used, (unsigned)e.converged, e.bias_nT_q8[0] / Q8,
                e.bias_nT_q8[1] / Q8, e.bias_nT_q8[2] / Q8, x.bias[0], x.bias[1], x.bias[2]);
        for (int i = 0; i < MAGCAL_REJECT_COUNT; ++i) {
            if (c.rejected[i] != 0u) {
                fprintf(stderr, "run: %s %u\n", magcal_status_str((magcal_status_t)((int)MAGCAL_REJ_B_NONFINITE - i)),
                        (unsigned)c.rejected[i]);
            }
        }
    }
    return 0;
}

#ifdef FZ_LIBFUZZER
int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    fz_fail_t fail;
    if (fz_q31_run(data, size, &fail) != 0) {
        fprintf(stderr, "fuzz_q31 invariant failed: %s\n", fail.msg);
        abort();
    }
    return 0;
}
#endif
