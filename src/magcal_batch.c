/* SPDX-License-Identifier: Apache-2.0 */
/* Batch TWOSTEP initialiser in constant memory. magcal_batch.h documents
 * the method and the behaviour; this file documents why. */
#include "magcal/magcal_batch.h"

#include <stddef.h>
#include <string.h>

#include "magcal_float.h"
#include "magcal_linalg.h"

#define BATCH_MAGIC 0x4D424154u /* "MBAT": the object went through magcal_batch_init */

/* State layout: src/magcal_model.h. */
#define IDX_B MAGCAL_IDX_B
#define IDX_D MAGCAL_IDX_D
#define IDX_K MAGCAL_IDX_K

/* Linear parameter layout: E (6), c (3), M (9), g (3), Q (6). */
#define LIN_E 0
#define LIN_C 6
#define LIN_M 9
#define LIN_G 18
#define LIN_Q 21
#define LIN_9 9
#define LIN_K 27

/* Whether this build has torquer states at all (MAGCAL_MAX_MODEL > 9): a
 * constant, so the torquer branches vanish from a 9-state build. */
#define HAVE_K (MAGCAL_MAX_MODEL > 9)
#define HAVE_K18 (MAGCAL_MAX_MODEL >= 18)

/* Groups of the determination tests: the state groups of the model. */
#define GROUP_BIAS MAGCAL_GROUP_BIAS
#define GROUP_D MAGCAL_GROUP_D
#define GROUP_K MAGCAL_GROUP_K

/* Defaults of the options. */
#define DEF_N_COLLECT 3000u
#define DEF_MIN_SAMPLES 100u
#define DEF_MIN_INFO_RATIO MAGCAL_R(1e-3)

/* Gauss-Newton stops when dx^T F dx is below this (1 % of a sigma). */
#define GN_STEP_TOL MAGCAL_R(1e-4)
/* The Gauss-Newton step is halved at most this often to stay plausible. */
#define GN_MAX_HALVINGS 6
/* Solves per magcal_batch_solve: the first, and one more per K column the
 * solve itself finds undetermined (three duty channels). */
#define DROP_PASSES 4
/* A duty channel is idle when the best-case sigma of its K entries from
 * the data exceeds this share of the prior sigma (screen_duties). */
#define IDLE_PRIOR_RATIO MAGCAL_R(1.0)
/* Duty channels (coils), one K column each. */
#define N_DUTY 3

magcal_status_t magcal_batch_options_default(magcal_batch_options_t *opts)
{
    if (opts == NULL) {
        return MAGCAL_ERR_NULL;
    }
    memset(opts, 0, sizeof(*opts));
    opts->n_collect = DEF_N_COLLECT;
    opts->min_samples = DEF_MIN_SAMPLES;
    opts->min_info_ratio = DEF_MIN_INFO_RATIO;
    opts->skip_filter_outliers = 1u;
    opts->drop_idle_k = 1u;
    return MAGCAL_OK;
}

static void clear(magcal_batch_t *bt)
{
    bt->prev_duty_valid = 0u;
    bt->phase = (uint8_t)MAGCAL_BATCH_COLLECTING;
    memset(bt->prev_duty, 0, sizeof(bt->prev_duty));
    bt->accepted = 0u;
    bt->rejected = 0u;
    bt->iterations = 0u;
    bt->solve_status = MAGCAL_BATCH_ERR_NOT_SOLVED;
    for (int i = 0; i < 3; ++i) {
        bt->rho[i] = MAGCAL_R(0.0);
    }
    bt->last_step = MAGCAL_R(0.0);
    bt->k_drop = 0u;
    bt->k_idle = 0u;
    bt->lin_off = 0u;
    memset(bt->duty_sd, 0, sizeof(bt->duty_sd));
    bt->wsum = MAGCAL_R(0.0);
    memset(bt->mean, 0, sizeof(bt->mean));
    memset(bt->com, 0, sizeof(bt->com));
    memset(bt->eiv, 0, sizeof(bt->eiv));
    memset(bt->x, 0, sizeof(bt->x));
    memset(bt->cov, 0, sizeof(bt->cov));
}

magcal_status_t magcal_batch_init(magcal_batch_t *batch, const magcal_config_t *cfg, const magcal_batch_options_t *opts)
{
    if (batch == NULL || cfg == NULL) {
        return MAGCAL_ERR_NULL;
    }
    batch->magic = 0u;
    const magcal_status_t st = magcal_config_check(cfg); /* as magcal_init checks it */
    if (st != MAGCAL_OK) {
        return st;
    }
    magcal_batch_options_t o;
    if (opts != NULL) {
        o = *opts;
    } else {
        (void)magcal_batch_options_default(&o);
    }
    if (!(magcal_finite(o.min_info_ratio) && o.min_info_ratio > MAGCAL_R(0.0) && o.min_info_ratio < MAGCAL_R(1.0)) ||
        o.min_samples == 0u || o.n_collect == 0u) {
        return MAGCAL_ERR_ARG;
    }
    memset(batch, 0, sizeof(*batch));
    batch->cfg = *cfg;
    batch->opt = o;
    batch->n = (uint8_t)cfg->model;
    batch->p = (uint8_t)((cfg->model == MAGCAL_MODEL_9) ? LIN_9 : LIN_K);
    batch->inv_norm = MAGCAL_R(1.0) / cfg->field_norm_nT;
    magcal_real_t tr = MAGCAL_R(0.0), tr2 = MAGCAL_R(0.0);
    for (int i = 0; i < 3; ++i) {
        const magcal_real_t s = cfg->sensor_noise_nT[i] * batch->inv_norm;
        batch->noise_var[i] = s * s;
        tr += s * s;
        tr2 += s * s * s * s;
    }
    batch->trace_sigma = tr;
    batch->trace_sigma2 = tr2;
    /* Nominal variance of v at |H| = 1 (normalised): 4 (tr(Sigma)/3 + s_ref^2).
     * Weights are stored as var_nominal / var(v), of order 1. */
    {
        const magcal_real_t sref = cfg->ref_sigma_nT * batch->inv_norm;
        batch->w_nominal = MAGCAL_R(4.0) * (tr / MAGCAL_R(3.0) + sref * sref);
    }
    clear(batch);
    batch->magic = BATCH_MAGIC;
    return MAGCAL_OK;
}

magcal_status_t magcal_batch_reset(magcal_batch_t *batch)
{
    if (batch == NULL) {
        return MAGCAL_ERR_NULL;
    }
    if (batch->magic != BATCH_MAGIC) {
        return MAGCAL_ERR_NOT_INIT;
    }
    clear(batch);
    return MAGCAL_OK;
}

/* ------------------------------------------------------------------------
 * Accumulation
 * ------------------------------------------------------------------------ */

/* Augmented vector a = [l; z] of one sample (normalised units):
 *   l = [-(B1^2, B2^2, B3^2, 2B1B2, 2B1B3, 2B2B3), 2B,
 *        2 B_i u_j (row-major), -2u, -(u1^2, u2^2, u3^2, 2u1u2, 2u1u3, 2u2u3)]
 *   z = |B|^2 - |H|^2 - tr(Sigma)
 * With y = (I + D) B - c = A H + eps exactly, |y|^2 = |H|^2 + 2 (A H)^T eps + |eps|^2,
 * so the noise of |B|^2 - |H|^2 has mean +tr(Sigma); subtracting it centres v. */
static void regressor(const magcal_batch_t *bt, const magcal_real_t b[3], const magcal_real_t u[3], magcal_real_t h,
                      magcal_real_t *a)
{
    const int p = bt->p;
    /* -B_i^2 + sigma_i^2 has the expectation -B_true,i^2 (the noise mean removed) */
    a[LIN_E + 0] = -b[0] * b[0] + bt->noise_var[0];
    a[LIN_E + 1] = -b[1] * b[1] + bt->noise_var[1];
    a[LIN_E + 2] = -b[2] * b[2] + bt->noise_var[2];
    a[LIN_E + 3] = MAGCAL_R(-2.0) * b[0] * b[1];
    a[LIN_E + 4] = MAGCAL_R(-2.0) * b[0] * b[2];
    a[LIN_E + 5] = MAGCAL_R(-2.0) * b[1] * b[2];
    for (int i = 0; i < 3; ++i) {
        a[LIN_C + i] = MAGCAL_R(2.0) * b[i];
    }
    if (HAVE_K && p == LIN_K) {
        for (int i = 0; i < 3; ++i) {
            for (int j = 0; j < 3; ++j) {
                a[LIN_M + 3 * i + j] = MAGCAL_R(2.0) * b[i] * u[j];
            }
            a[LIN_G + i] = MAGCAL_R(-2.0) * u[i];
        }
        a[LIN_Q + 0] = -u[0] * u[0];
        a[LIN_Q + 1] = -u[1] * u[1];
        a[LIN_Q + 2] = -u[2] * u[2];
        a[LIN_Q + 3] = MAGCAL_R(-2.0) * u[0] * u[1];
        a[LIN_Q + 4] = MAGCAL_R(-2.0) * u[0] * u[2];
        a[LIN_Q + 5] = MAGCAL_R(-2.0) * u[1] * u[2];
    }
    a[p] = b[0] * b[0] + b[1] * b[1] + b[2] * b[2] - h * h - bt->trace_sigma;
}

/* Errors-in-variables (adjusted least squares): with B = B_t + e,
 * e ~ N(0, Sigma), each noisy entry of a is a_m = a_m(B_t) + alpha_m^T e +
 * e^T G_m e - tr(G_m Sigma), so the centred co-moments gain, per sample,
 *   Cov(da_m, da_n) = alpha_m(B_t)^T Sigma alpha_n(B_t) + 2 tr(G_m Sigma G_n Sigma).
 * alpha is linear in B with slope 2 G, so an unbiased estimate from the
 * measured B is alpha_m(B)^T Sigma alpha_n(B) - 2 tr(G_m Sigma G_n Sigma);
 * its weighted sum is kept apart from C (in float32 the per-sample terms
 * are below the rounding of C) and subtracted from C for the solve. Noisy entries: E (G = -e_i e_i^T, or
 * -(e_i e_j^T + e_j e_i^T)), c and M (G = 0), z (G = I); g, Q are exact.
 * The 2 tr(G Sigma G Sigma) terms for diagonal Sigma: E_ii,E_ii: 2 s_i^4;
 * E_ij,E_ij: 4 s_i^2 s_j^2; z,z: 2 sum s_k^4; z,E_ii: -2 s_i^4; else 0. */
static const int pair_i[3] = {0, 0, 1};
static const int pair_j[3] = {1, 2, 2};

static magcal_real_t eiv_gamma(const magcal_batch_t *bt, int m, int n)
{
    const magcal_real_t *v = bt->noise_var;
    const int z = bt->p;
    if (m > n) {
        const int t = m;
        m = n;
        n = t;
    }
    if (m == z) {
        return MAGCAL_R(2.0) * bt->trace_sigma2;
    }
    if (m < 3 && n == z) {
        return MAGCAL_R(-2.0) * v[m] * v[m];
    }
    if (m == n && m < 3) {
        return MAGCAL_R(2.0) * v[m] * v[m];
    }
    if (m == n && m < LIN_C) {
        return MAGCAL_R(4.0) * v[pair_i[m - 3]] * v[pair_j[m - 3]];
    }
    return MAGCAL_R(0.0);
}

/* Number of the noisy entries of a (their indices: 0 .. last_noisy - 1 and p). */
static int noisy_count(const magcal_batch_t *bt)
{
    return (HAVE_K && bt->p == LIN_K) ? LIN_G : LIN_M;
}

static void eiv_correct(magcal_batch_t *bt, const magcal_real_t b[3], const magcal_real_t u[3], magcal_real_t w)
{
    const int p = bt->p, last = noisy_count(bt);
    magcal_real_t sd[3];
    for (int k = 0; k < 3; ++k) {
        sd[k] = magcal_sqrt(bt->noise_var[k]);
    }
    /* alpha_m scaled by the sigmas: row m of bt->alpha (3 values); the row
     * of z is kept at index last */
    magcal_real_t *al = bt->alpha;
    memset(al, 0, (size_t)(last + 1) * 3u * sizeof(al[0]));
    for (int i = 0; i < 3; ++i) {
        al[(LIN_E + i) * 3 + i] = MAGCAL_R(-2.0) * b[i] * sd[i];
        al[(LIN_C + i) * 3 + i] = MAGCAL_R(2.0) * sd[i];
        al[last * 3 + i] = MAGCAL_R(2.0) * b[i] * sd[i];
    }
    for (int r = 0; r < 3; ++r) {
        const int i = pair_i[r], j = pair_j[r];
        al[(LIN_E + 3 + r) * 3 + j] = MAGCAL_R(-2.0) * b[i] * sd[j];
        al[(LIN_E + 3 + r) * 3 + i] = MAGCAL_R(-2.0) * b[j] * sd[i];
    }
    if (HAVE_K && p == LIN_K) {
        for (int i = 0; i < 3; ++i) {
            for (int j = 0; j < 3; ++j) {
                al[(LIN_M + 3 * i + j) * 3 + i] = MAGCAL_R(2.0) * u[j] * sd[i];
            }
        }
    }
    for (int r = 0; r <= last; ++r) {
        const int ir = (r == last) ? p : r;
        const magcal_real_t *ar = &al[(size_t)r * 3u];
        for (int c = 0; c <= r; ++c) {
            const int ic = (c == last) ? p : c;
            const magcal_real_t *ac = &al[(size_t)c * 3u];
            const magcal_real_t cv = ar[0] * ac[0] + ar[1] * ac[1] + ar[2] * ac[2] - eiv_gamma(bt, ir, ic);
            bt->eiv[r * MAGCAL_BATCH_MAX_NOISY + c] += w * cv;
        }
    }
}

/* C += sign * correction (sign -1 before a solve, +1 after it). */
static void eiv_apply(magcal_batch_t *bt, magcal_real_t sign)
{
    const int p = bt->p, m = p + 1, last = noisy_count(bt);
    for (int r = 0; r <= last; ++r) {
        const int ir = (r == last) ? p : r;
        for (int c = 0; c <= r; ++c) {
            const int ic = (c == last) ? p : c;
            bt->com[ir * m + ic] += sign * bt->eiv[r * MAGCAL_BATCH_MAX_NOISY + c];
        }
    }
}

/* Checks, duty history, and (if use) the statistics. */
static magcal_status_t add_sample(magcal_batch_t *bt, const magcal_sample_t *s, uint8_t lag, int use)
{
    magcal_real_t u[3];
    magcal_acting_duty((int)bt->cfg.model, lag, bt->prev_duty, s, u);
    magcal_status_t st =
        magcal_sample_check(&bt->cfg, (int)bt->cfg.model, lag, bt->prev_duty_valid, s); /* the checks of magcal_step */
    magcal_push_duty(&bt->prev_duty_valid, bt->prev_duty, s);
    const magcal_real_t inv = bt->inv_norm;
    const magcal_real_t b[3] = {s->b_nT[0] * inv, s->b_nT[1] * inv, s->b_nT[2] * inv};
    const magcal_real_t bb = b[0] * b[0] + b[1] * b[1] + b[2] * b[2];
    if (st == MAGCAL_OK && !(bb > MAGCAL_R(0.0))) {
        st = MAGCAL_REJ_NUMERIC;
    }
    if (st != MAGCAL_OK) {
        bt->rejected++;
        return st;
    }
    if (!use) {
        return MAGCAL_OK;
    }

    /* var(v) = 4 |H|^2 (Bhat^T Sigma Bhat + s_ref^2 + (rel |H|)^2) + 2 tr(Sigma^2),
     * weight w = var_nominal / var(v). */
    const magcal_real_t h = s->href_nT * inv;
    const magcal_real_t sref = (s->href_sigma_nT > MAGCAL_R(0.0) ? s->href_sigma_nT : bt->cfg.ref_sigma_nT) * inv;
    const magcal_real_t srel = bt->cfg.ref_sigma_rel * h;
    const magcal_real_t proj =
        (b[0] * b[0] * bt->noise_var[0] + b[1] * b[1] * bt->noise_var[1] + b[2] * b[2] * bt->noise_var[2]) / bb;
    const magcal_real_t var =
        MAGCAL_R(4.0) * h * h * (proj + sref * sref + srel * srel) + MAGCAL_R(2.0) * bt->trace_sigma2;
    const magcal_real_t w = bt->w_nominal / var;
    if (!magcal_finite(w) || !(w > MAGCAL_R(0.0))) {
        bt->rejected++;
        return MAGCAL_REJ_NUMERIC;
    }

    /* Weighted Welford (West 1979): W' = W + w, d = a - mean,
     * mean' = mean + (w / W') d,  C' = C + w (1 - w / W') d d^T. */
    const int m = bt->p + 1;
    magcal_real_t *a = bt->vec;
    regressor(bt, b, u, h, a);
    const magcal_real_t wnew = bt->wsum + w;
    const magcal_real_t f = w / wnew;
    const magcal_real_t g = w * (MAGCAL_R(1.0) - f);
    for (int i = 0; i < m; ++i) {
        a[i] -= bt->mean[i];
    }
    for (int i = 0; i < m; ++i) {
        const magcal_real_t gi = g * a[i];
        for (int j = 0; j <= i; ++j) {
            bt->com[i * m + j] += gi * a[j];
        }
        bt->mean[i] += f * a[i];
    }
    bt->wsum = wnew;
    eiv_correct(bt, b, u, w);
    bt->accepted++;
    return MAGCAL_OK;
}

magcal_status_t magcal_batch_add(magcal_batch_t *batch, const magcal_sample_t *sample)
{
    if (batch == NULL || sample == NULL) {
        return MAGCAL_ERR_NULL;
    }
    if (batch->magic != BATCH_MAGIC) {
        return MAGCAL_ERR_NOT_INIT;
    }
    /* Alone, the batch knows only the configured lag (MAGCAL_LAG_AUTO: 0). */
    const uint8_t lag = (batch->cfg.duty_lag == 1u) ? 1u : 0u;
    return add_sample(batch, sample, lag, 1);
}

/* ------------------------------------------------------------------------
 * Parameter groups
 * ------------------------------------------------------------------------ */

static int group_of_lin(int j)
{
    if (j < LIN_C) {
        return GROUP_D;
    }
    if (j < LIN_M) {
        return GROUP_BIAS;
    }
    return GROUP_K;
}

static int group_of_state(int i)
{
    return magcal_model_group(i);
}

/* ------------------------------------------------------------------------
 * Solve
 * ------------------------------------------------------------------------ */

/* theta(x) and beta(x) = |b|^2 (at index p), normalised:
 *   E = 2D + D^2, c = (I + D) b, M = (I + D) K, g = K^T b, Q = K^T K. */
static void theta_of_x(const magcal_batch_t *bt, const magcal_real_t *x, magcal_real_t *th)
{
    const int n = bt->n;
    const magcal_real_t *b = &x[IDX_B];
    magcal_real_t d[3][3], ipd[3][3], e[3][3];
    magcal_la_sym_unpack(&x[IDX_D], MAGCAL_R(0.0), d);
    magcal_la_sym_unpack(&x[IDX_D], MAGCAL_R(1.0), ipd);
    for (int i = 0; i < 3; ++i) {
        for (int j = 0; j < 3; ++j) {
            e[i][j] = MAGCAL_R(2.0) * d[i][j] + d[i][0] * d[0][j] + d[i][1] * d[1][j] + d[i][2] * d[2][j];
        }
    }
    th[LIN_E + 0] = e[0][0];
    th[LIN_E + 1] = e[1][1];
    th[LIN_E + 2] = e[2][2];
    th[LIN_E + 3] = e[0][1];
    th[LIN_E + 4] = e[0][2];
    th[LIN_E + 5] = e[1][2];
    for (int i = 0; i < 3; ++i) {
        th[LIN_C + i] = ipd[i][0] * b[0] + ipd[i][1] * b[1] + ipd[i][2] * b[2];
    }
    if (HAVE_K && bt->p == LIN_K) {
        magcal_real_t k[3][3];
        memset(k, 0, sizeof(k));
        for (int i = 0; i < 3; ++i) {
            for (int j = 0; j < 3; ++j) {
                if (HAVE_K18 && n == (int)MAGCAL_MODEL_18) {
                    k[i][j] = x[IDX_K + 3 * i + j];
                } else if (i == j) {
                    k[i][j] = x[IDX_K + i];
                }
            }
        }
        for (int i = 0; i < 3; ++i) {
            for (int j = 0; j < 3; ++j) {
                th[LIN_M + 3 * i + j] = ipd[i][0] * k[0][j] + ipd[i][1] * k[1][j] + ipd[i][2] * k[2][j];
            }
            th[LIN_G + i] = k[0][i] * b[0] + k[1][i] * b[1] + k[2][i] * b[2];
        }
        magcal_real_t q[3][3];
        for (int i = 0; i < 3; ++i) {
            for (int j = 0; j < 3; ++j) {
                q[i][j] = k[0][i] * k[0][j] + k[1][i] * k[1][j] + k[2][i] * k[2][j];
            }
        }
        th[LIN_Q + 0] = q[0][0];
        th[LIN_Q + 1] = q[1][1];
        th[LIN_Q + 2] = q[2][2];
        th[LIN_Q + 3] = q[0][1];
        th[LIN_Q + 4] = q[0][2];
        th[LIN_Q + 5] = q[1][2];
    }
    th[bt->p] = b[0] * b[0] + b[1] * b[1] + b[2] * b[2];
}

/* The state layout of the batch: the base model, no term states (issue 14
 * terms in the batch: t2). */
static void batch_layout(const magcal_batch_t *bt, magcal_layout_t *l)
{
    (void)magcal_layout_make(l, (magcal_model_t)bt->n, 0u, MAGCAL_MAX_STATES);
}

/* Plausibility as in the filter. */
static int plausible(const magcal_batch_t *bt, const magcal_real_t *x)
{
    magcal_layout_t l;
    batch_layout(bt, &l);
    return magcal_state_plausible(&bt->cfg, &l, bt->inv_norm, x);
}

static uint32_t bit32(int i)
{
    return (uint32_t)1u << (uint32_t)i;
}

static uint8_t bit8(int i)
{
    return (uint8_t)(1u << (unsigned)i);
}

/* The linear parameters that involve the duty channels in chans: M_ij,
 * g_j, and every Q entry with a factor u_j. */
static uint32_t lin_of_channels(uint8_t chans)
{
    /* duty channels of the Q entries (u_a u_b): Q11 Q22 Q33 Q12 Q13 Q23 */
    static const int q_chan_a[6] = {0, 1, 2, 0, 0, 1};
    static const int q_chan_b[6] = {0, 1, 2, 1, 2, 2};
    uint32_t off = 0u;
    for (int c = 0; c < N_DUTY; ++c) {
        if ((chans & bit8(c)) != 0u) {
            for (int i = 0; i < 3; ++i) {
                off |= bit32(LIN_M + 3 * i + c);
            }
            off |= bit32(LIN_G + c);
        }
    }
    for (int r = 0; r < 6; ++r) {
        if ((chans & (uint8_t)(bit8(q_chan_a[r]) | bit8(q_chan_b[r]))) != 0u) {
            off |= bit32(LIN_Q + r);
        }
    }
    return off;
}

/* Duty channel of state i (K states only). */
static int chan_of_state(const magcal_batch_t *bt, int i)
{
    return (bt->n == (int)MAGCAL_MODEL_12) ? (i - IDX_K) : ((i - IDX_K) % 3);
}

static int state_dropped(const magcal_batch_t *bt, int i)
{
    return HAVE_K && i >= IDX_K && (bt->k_drop & bit8(chan_of_state(bt, i))) != 0u;
}

/* Screen of the duty channels before the solve. With the weighted duty
 * covariance S = C_gg / (4 W) (the regressor of g_j is -2 u_j), channel j
 * is idle if sqrt(S_jj) < MAGCAL_BATCH_IDLE_DUTY_SD or if the best-case
 * variance of one entry of its K column,
 *     var_j = 3 var_nominal / (|B|^2 4 W r_j)   (|B|^2 = E |B_true|^2),
 * exceeds the prior variance, with r_j = S_jj. Channels taken in order of
 * decreasing S_jj: r_j = S_jj - S_jk S_kk^-1 S_kj over the channels k kept
 * so far (a Cholesky of S on the kept ones, a Gram-Schmidt rank test);
 * r_j < min_info_ratio S_jj or the same prior test on r_j: not
 * independently excited. */
static void screen_duties(magcal_batch_t *bt)
{
    const int m = bt->p + 1;
    const magcal_real_t w4 = MAGCAL_R(4.0) * bt->wsum;
    magcal_real_t sv[N_DUTY][N_DUTY];
    for (int i = 0; i < N_DUTY; ++i) {
        for (int j = 0; j <= i; ++j) {
            const magcal_real_t v = bt->com[(LIN_G + i) * m + LIN_G + j] / w4;
            sv[i][j] = v;
            sv[j][i] = v;
        }
        bt->duty_sd[i] = (sv[i][i] > MAGCAL_R(0.0)) ? magcal_sqrt(sv[i][i]) : MAGCAL_R(0.0);
    }
    const magcal_real_t b2 = -(bt->mean[LIN_E + 0] + bt->mean[LIN_E + 1] + bt->mean[LIN_E + 2]);
    const magcal_real_t ks = bt->cfg.init_k_sigma_nT * bt->inv_norm * IDLE_PRIOR_RATIO;
    /* least variance a channel needs: var_j <= ks^2 */
    const magcal_real_t den = b2 * w4 * ks * ks;
    const magcal_real_t r_min = (den > MAGCAL_R(0.0)) ? MAGCAL_R(3.0) * bt->w_nominal / den : MAGCAL_R(0.0);
    int order[N_DUTY] = {0, 1, 2};
    for (int i = 1; i < N_DUTY; ++i) {
        for (int j = i; j > 0 && sv[order[j]][order[j]] > sv[order[j - 1]][order[j - 1]]; --j) {
            const int t = order[j];
            order[j] = order[j - 1];
            order[j - 1] = t;
        }
    }
    magcal_real_t lk[N_DUTY][N_DUTY]; /* rows: kept channels, factor of S over them */
    int kept[N_DUTY] = {0, 0, 0};
    memset(lk, 0, sizeof(lk));
    int nk = 0;
    for (int o = 0; o < N_DUTY; ++o) {
        const int j = order[o];
        const magcal_real_t sjj = sv[j][j];
        if (!(bt->duty_sd[j] >= MAGCAL_BATCH_IDLE_DUTY_SD) || !(sjj >= r_min) || !magcal_finite(sjj)) {
            bt->k_idle |= bit8(j);
            continue;
        }
        /* L v = S_Kj, r = S_jj - |v|^2 */
        magcal_real_t v[N_DUTY];
        magcal_real_t r = sjj;
        for (int a = 0; a < nk; ++a) {
            magcal_real_t t = sv[kept[a]][j];
            for (int c = 0; c < a; ++c) {
                t -= lk[a][c] * v[c];
            }
            v[a] = t / lk[a][a];
            r -= v[a] * v[a];
        }
        if (!(r > bt->opt.min_info_ratio * sjj) || !(r >= r_min)) {
            bt->k_drop |= bit8(j);
            continue;
        }
        for (int c = 0; c < nk; ++c) {
            lk[nk][c] = v[c];
        }
        lk[nk][nk] = magcal_sqrt(r);
        kept[nk] = j;
        nk++;
    }
    bt->k_drop |= bt->k_idle;
}

/* Step 1: centred linear least squares C_ll theta = C_lz over the linear
 * parameters not left out (lin_off), solved on the unit-diagonal scaling
 * S C_ll S (S = diag(C_ii^-1/2)): the Cholesky pivots L_jj^2 of the scaled
 * matrix are 1 - R^2 of regressor j on the previous ones, the
 * determination tested per group. A nuisance entry (g, Q) whose pivot
 * fails is collinear with the earlier ones: it is left out and the
 * factorisation repeated (the fit loses nothing). A failing M entry sets
 * *drop to its duty channel. Then the recovery of x. */
static magcal_status_t linear_step(magcal_batch_t *bt, int *drop)
{
    const int p = bt->p;
    const int m = p + 1;
    magcal_real_t *as = bt->work_a;
    magcal_real_t *lt = bt->work_l;
    magcal_real_t *sc = bt->theta_p; /* scale factors */
    magcal_real_t *yc = bt->vec;     /* solution over the parameters in use */
    magcal_real_t *y = bt->theta;
    uint8_t *act = bt->act;
    const magcal_real_t lim = bt->opt.min_info_ratio;
    magcal_real_t rmin[3] = {MAGCAL_R(1.0), MAGCAL_R(1.0), MAGCAL_R(1.0)};
    int pa = 0, solved = 0;
    *drop = -1;
    /* each repetition leaves one more entry out: at most p */
    for (int pass = 0; pass <= p && !solved; ++pass) {
        pa = 0;
        for (int i = 0; i < p; ++i) {
            if ((bt->lin_off & bit32(i)) == 0u) {
                act[pa] = (uint8_t)i;
                pa++;
            }
        }
        for (int i = 0; i < 3; ++i) {
            rmin[i] = MAGCAL_R(1.0);
        }
        int failed = -1;
        for (int a = 0; a < pa && failed < 0; ++a) {
            const magcal_real_t cii = bt->com[act[a] * m + act[a]];
            if (!(cii > MAGCAL_R(0.0)) || !magcal_finite(cii)) {
                failed = act[a];
                rmin[group_of_lin(failed)] = MAGCAL_R(0.0);
            } else {
                sc[a] = MAGCAL_R(1.0) / magcal_sqrt(cii);
            }
        }
        for (int a = 0; a < pa && failed < 0; ++a) {
            for (int c = 0; c <= a; ++c) {
                as[a * pa + c] = bt->com[act[a] * m + act[c]] * sc[a] * sc[c];
            }
        }
        /* Factorise column by column to see which pivot fails first. */
        for (int j = 0; j < pa && failed < 0; ++j) {
            /* L_jj^2 = A_jj - sum_{k<j} L_jk^2 */
            magcal_real_t dj = as[j * pa + j];
            for (int k = 0; k < j; ++k) {
                dj -= lt[k * pa + j] * lt[k * pa + j];
            }
            const int g = group_of_lin(act[j]);
            if (dj < rmin[g]) {
                rmin[g] = dj;
            }
            if (!(dj > lim) || !magcal_finite(dj)) {
                failed = act[j];
            } else {
                const magcal_real_t ljj = magcal_sqrt(dj);
                lt[j * pa + j] = ljj;
                for (int i = j + 1; i < pa; ++i) {
                    magcal_real_t sum = as[i * pa + j];
                    for (int k = 0; k < j; ++k) {
                        sum -= lt[k * pa + i] * lt[k * pa + j];
                    }
                    lt[j * pa + i] = sum / ljj;
                }
            }
        }
        if (failed < 0) {
            solved = 1;
        } else if (failed >= LIN_G) {
            bt->lin_off |= bit32(failed);
        } else {
            for (int i = 0; i < 3; ++i) {
                bt->rho[i] = rmin[i];
            }
            if (group_of_lin(failed) == GROUP_K) {
                *drop = (failed - LIN_M) % 3;
                return MAGCAL_BATCH_ERR_TORQUER;
            }
            return MAGCAL_BATCH_ERR_ROTATION;
        }
    }
    if (!solved) {
        return MAGCAL_BATCH_ERR_NUMERIC;
    }
    for (int a = 0; a < pa; ++a) {
        yc[a] = bt->com[p * m + act[a]] * sc[a];
    }
    magcal_la_chol_solve(lt, pa, yc);
    memset(y, 0, (size_t)p * sizeof(y[0]));
    for (int a = 0; a < pa; ++a) {
        y[act[a]] = yc[a] * sc[a];
        if (!magcal_finite(y[act[a]])) {
            return MAGCAL_BATCH_ERR_NUMERIC;
        }
    }

    /* E = U diag(s) U^T, D = U diag(sqrt(1 + s_i) - 1) U^T,
     * (I + D)^-1 = U diag(1 / sqrt(1 + s_i)) U^T, b = (I + D)^-1 c, K = (I + D)^-1 M. */
    magcal_real_t e[3][3], u[3][3], s[3], fd[3], fi[3], dm[3][3], im[3][3];
    magcal_la_sym_unpack(&y[LIN_E], MAGCAL_R(0.0), e);
    magcal_la_jacobi3(e, s, u);
    for (int i = 0; i < 3; ++i) {
        const magcal_real_t r = MAGCAL_R(1.0) + s[i];
        if (!(r > MAGCAL_R(0.0)) || !magcal_finite(r)) {
            return MAGCAL_BATCH_ERR_NONPHYSICAL;
        }
        const magcal_real_t sq = magcal_sqrt(r);
        /* sqrt(1 + s) - 1 = s / (sqrt(1 + s) + 1), without cancellation */
        fd[i] = s[i] / (sq + MAGCAL_R(1.0));
        fi[i] = MAGCAL_R(1.0) / sq;
    }
    magcal_la_sym_from_eig(u, fd, dm);
    magcal_la_sym_from_eig(u, fi, im);
    magcal_real_t *x = bt->x;
    memset(x, 0, sizeof(bt->x));
    x[IDX_D + 0] = dm[0][0];
    x[IDX_D + 1] = dm[1][1];
    x[IDX_D + 2] = dm[2][2];
    x[IDX_D + 3] = dm[0][1];
    x[IDX_D + 4] = dm[0][2];
    x[IDX_D + 5] = dm[1][2];
    for (int i = 0; i < 3; ++i) {
        x[IDX_B + i] = im[i][0] * y[LIN_C + 0] + im[i][1] * y[LIN_C + 1] + im[i][2] * y[LIN_C + 2];
    }
    if (HAVE_K && p == LIN_K) {
        for (int i = 0; i < 3; ++i) {
            for (int j = 0; j < 3; ++j) {
                const magcal_real_t kij =
                    im[i][0] * y[LIN_M + j] + im[i][1] * y[LIN_M + 3 + j] + im[i][2] * y[LIN_M + 6 + j];
                if (HAVE_K18 && bt->n == (int)MAGCAL_MODEL_18) {
                    x[IDX_K + 3 * i + j] = kij;
                } else if (i == j) {
                    x[IDX_K + i] = kij;
                }
            }
        }
    }
    /* dropped columns at their prior (the refinement keeps them there) */
    for (int i = IDX_K; i < bt->n; ++i) {
        if (state_dropped(bt, i)) {
            const int c = chan_of_state(bt, i);
            const int r = (bt->n == (int)MAGCAL_MODEL_12) ? c : (i - IDX_K) / 3;
            x[i] = bt->cfg.init_K_nT[r][c] * bt->inv_norm;
        }
    }
    for (int i = 0; i < 3; ++i) {
        bt->rho[i] = rmin[i];
    }
    return MAGCAL_OK;
}

/* One Gauss-Newton system at x: T = d theta/dx by central differences with
 * a unit step (exact: theta and beta are quadratic in x),
 *   F = T^T C_ll T + W q q^T,  q = T^T lbar - d beta/dx,
 *   rhs = T^T (C_lz - C_ll theta) + W q r,  r = zbar - lbar^T theta + beta.
 * F goes to work_a (n x n), rhs to bt->rhs. */
static void gn_system(magcal_batch_t *bt)
{
    const int n = bt->n, p = bt->p, m = p + 1;
    magcal_real_t *t = bt->tjac;
    magcal_real_t *xp = bt->vec;
    theta_of_x(bt, bt->x, bt->theta);
    for (int j = 0; j < n; ++j) {
        memcpy(xp, bt->x, (size_t)n * sizeof(xp[0]));
        xp[j] += MAGCAL_R(1.0);
        theta_of_x(bt, xp, bt->theta_p);
        xp[j] -= MAGCAL_R(2.0);
        theta_of_x(bt, xp, bt->theta_m);
        for (int i = 0; i <= p; ++i) {
            /* column j of [T; d beta/dx], row i; T is stored (p + 1) x n */
            t[i * n + j] = MAGCAL_R(0.5) * (bt->theta_p[i] - bt->theta_m[i]);
        }
    }
    /* CT = C_ll T (p x n) */
    for (int i = 0; i < p; ++i) {
        for (int j = 0; j < n; ++j) {
            magcal_real_t s = MAGCAL_R(0.0);
            for (int k = 0; k < p; ++k) {
                const magcal_real_t cik = (k <= i) ? bt->com[i * m + k] : bt->com[k * m + i];
                s += cik * t[k * n + j];
            }
            bt->ct[i * n + j] = s;
        }
    }
    /* r and q */
    magcal_real_t r = bt->mean[p] + bt->theta[p];
    for (int k = 0; k < p; ++k) {
        r -= bt->mean[k] * bt->theta[k];
    }
    magcal_real_t *q = bt->theta_p; /* reused, length n <= p + 1 */
    for (int j = 0; j < n; ++j) {
        magcal_real_t s = -t[p * n + j];
        for (int k = 0; k < p; ++k) {
            s += t[k * n + j] * bt->mean[k];
        }
        q[j] = s;
    }
    const magcal_real_t w = bt->wsum;
    for (int i = 0; i < n; ++i) {
        for (int j = 0; j <= i; ++j) {
            magcal_real_t s = w * q[i] * q[j];
            for (int k = 0; k < p; ++k) {
                s += t[k * n + i] * bt->ct[k * n + j];
            }
            bt->work_a[i * n + j] = s;
            bt->work_a[j * n + i] = s;
        }
        /* T^T (C_lz - C_ll theta) + W q r */
        magcal_real_t g = w * q[i] * r;
        for (int k = 0; k < p; ++k) {
            g += t[k * n + i] * bt->com[p * m + k];
        }
        bt->rhs[i] = g;
    }
    /* subtract T^T C_ll theta = CT^T theta */
    for (int i = 0; i < n; ++i) {
        magcal_real_t s = MAGCAL_R(0.0);
        for (int k = 0; k < p; ++k) {
            s += bt->ct[k * n + i] * bt->theta[k];
        }
        bt->rhs[i] -= s;
    }
    /* A dropped state is held: F_jj = 1, its row and column zero, no step. */
    for (int j = 0; j < n; ++j) {
        if (state_dropped(bt, j)) {
            for (int i = 0; i < n; ++i) {
                bt->work_a[i * n + j] = MAGCAL_R(0.0);
                bt->work_a[j * n + i] = MAGCAL_R(0.0);
            }
            bt->work_a[j * n + j] = MAGCAL_R(1.0);
            bt->rhs[j] = MAGCAL_R(0.0);
        }
    }
}

/* Step 2: Gauss-Newton on the statistics, then F^-1 and the
 * determinations; *drop gets the duty channel of the least determined K
 * state when that group fails. */
static magcal_status_t refine(magcal_batch_t *bt, int *drop)
{
    const int n = bt->n;
    magcal_real_t *lt = bt->work_l;
    magcal_real_t *dx = bt->vec;
    int converged = 0;
    bt->iterations = 0u;
    for (int it = 0; it < MAGCAL_BATCH_MAX_ITER && !converged; ++it) {
        gn_system(bt);
        if (magcal_la_cholesky(bt->work_a, lt, n) != 0) {
            return MAGCAL_BATCH_ERR_NUMERIC;
        }
        memcpy(dx, bt->rhs, (size_t)n * sizeof(dx[0]));
        magcal_la_chol_solve(lt, n, dx);
        magcal_real_t step = MAGCAL_R(0.0);
        for (int i = 0; i < n; ++i) {
            step += dx[i] * bt->rhs[i];
        }
        if (!magcal_finite(step)) {
            return MAGCAL_BATCH_ERR_NUMERIC;
        }
        bt->last_step = step;
        bt->iterations++;
        converged = step < GN_STEP_TOL;
        /* x + s dx with s = 1, 1/2, ... until plausible */
        magcal_real_t s = MAGCAL_R(1.0);
        int ok = 0;
        for (int h = 0; h <= GN_MAX_HALVINGS && !ok; ++h) {
            for (int i = 0; i < n; ++i) {
                bt->theta_m[i] = bt->x[i] + s * dx[i];
            }
            ok = plausible(bt, bt->theta_m);
            s *= MAGCAL_R(0.5);
        }
        if (!ok) {
            return MAGCAL_BATCH_ERR_NONPHYSICAL;
        }
        memcpy(bt->x, bt->theta_m, (size_t)n * sizeof(bt->x[0]));
    }
    /* Covariance F^-1 at the final x: column j solves F c = e_j. */
    gn_system(bt);
    if (magcal_la_cholesky(bt->work_a, lt, n) != 0) {
        return MAGCAL_BATCH_ERR_NUMERIC;
    }
    for (int j = 0; j < n; ++j) {
        for (int i = 0; i < n; ++i) {
            dx[i] = (i == j) ? MAGCAL_R(1.0) : MAGCAL_R(0.0);
        }
        magcal_la_chol_solve(lt, n, dx);
        for (int i = 0; i < n; ++i) {
            bt->cov[i * n + j] = dx[i];
        }
    }
    /* rho_j = 1 / (F_jj (F^-1)_jj), smallest per group */
    magcal_real_t rmin[3] = {MAGCAL_R(1.0), MAGCAL_R(1.0), MAGCAL_R(1.0)};
    int worst_k = -1;
    for (int j = 0; j < n; ++j) {
        const magcal_real_t rj = MAGCAL_R(1.0) / (bt->work_a[j * n + j] * bt->cov[j * n + j]);
        if (!magcal_finite(rj)) {
            return MAGCAL_BATCH_ERR_NUMERIC;
        }
        const int g = group_of_state(j);
        if (rj < rmin[g]) {
            rmin[g] = rj;
            if (g == GROUP_K) {
                worst_k = j;
            }
        }
    }
    for (int i = 0; i < 3; ++i) {
        bt->rho[i] = rmin[i];
    }
    const magcal_real_t lim = bt->opt.min_info_ratio;
    if (rmin[GROUP_BIAS] < lim || rmin[GROUP_D] < lim) {
        return MAGCAL_BATCH_ERR_ROTATION;
    }
    if (rmin[GROUP_K] < lim) {
        *drop = (worst_k >= 0) ? chan_of_state(bt, worst_k) : -1;
        return MAGCAL_BATCH_ERR_TORQUER;
    }
    /* Physical covariance scale: cov = var_nominal F^-1 (weights were
     * stored divided by 1 / var_nominal); a dropped state gets the prior
     * variance and no correlation. */
    const magcal_real_t kvar = bt->cfg.init_k_sigma_nT * bt->inv_norm * bt->cfg.init_k_sigma_nT * bt->inv_norm;
    for (int i = 0; i < n; ++i) {
        for (int j = 0; j < n; ++j) {
            magcal_real_t *c = &bt->cov[i * n + j];
            if (state_dropped(bt, i) || state_dropped(bt, j)) {
                *c = (i == j) ? kvar : MAGCAL_R(0.0);
            } else {
                *c *= bt->w_nominal;
            }
            if (!magcal_finite(*c)) {
                return MAGCAL_BATCH_ERR_NUMERIC;
            }
        }
    }
    return MAGCAL_OK;
}

/* Physical scale of state i: nT for bias and K, 1 for D. */
static magcal_real_t state_scale(const magcal_batch_t *bt, int i)
{
    magcal_layout_t l;
    batch_layout(bt, &l);
    return magcal_state_scale(&l, &bt->cfg.aux, i, bt->cfg.field_norm_nT);
}

static void to_calibration(const magcal_batch_t *bt, magcal_calibration_t *cal)
{
    magcal_layout_t l;
    batch_layout(bt, &l);
    magcal_state_to_calibration(bt->x, &l, &bt->cfg.aux, bt->cfg.field_norm_nT, cal);
}

magcal_status_t magcal_batch_solve(magcal_batch_t *batch, magcal_calibration_t *cal, magcal_real_t *cov,
                                   uint32_t cov_len)
{
    if (batch == NULL || cal == NULL) {
        return MAGCAL_ERR_NULL;
    }
    if (batch->magic != BATCH_MAGIC) {
        return MAGCAL_ERR_NOT_INIT;
    }
    const int n = batch->n;
    if (cov != NULL && cov_len < (uint32_t)(n * n)) {
        return MAGCAL_ERR_ARG;
    }
    magcal_status_t st;
    if (batch->accepted < batch->opt.min_samples || batch->accepted <= (uint32_t)batch->p + 1u) {
        st = MAGCAL_BATCH_ERR_TOO_FEW;
    } else {
        eiv_apply(batch, MAGCAL_R(-1.0));
        batch->k_drop = 0u;
        batch->k_idle = 0u;
        if (HAVE_K && batch->p == LIN_K) {
            screen_duties(batch);
            if (batch->opt.drop_idle_k == 0u) {
                batch->k_drop = 0u; /* reported in k_idle, refused by the solve */
            }
        }
        st = MAGCAL_BATCH_ERR_NUMERIC;
        int again = 1;
        for (int pass = 0; pass < DROP_PASSES && again; ++pass) {
            int drop = -1;
            batch->lin_off = lin_of_channels(batch->k_drop);
            st = linear_step(batch, &drop);
            if (st == MAGCAL_OK) {
                st = refine(batch, &drop);
            }
            again = st == MAGCAL_BATCH_ERR_TORQUER && batch->opt.drop_idle_k != 0u && drop >= 0 &&
                    (batch->k_drop & bit8(drop)) == 0u;
            if (again) {
                batch->k_drop |= bit8(drop);
            }
        }
        eiv_apply(batch, MAGCAL_R(1.0));
    }
    batch->solve_status = st;
    if (st != MAGCAL_OK) {
        return st;
    }
    to_calibration(batch, cal);
    if (cov != NULL) {
        for (int i = 0; i < n; ++i) {
            for (int j = 0; j < n; ++j) {
                cov[i * n + j] = batch->cov[i * n + j] * state_scale(batch, i) * state_scale(batch, j);
            }
        }
    }
    return MAGCAL_OK;
}

magcal_status_t magcal_batch_get_estimate(const magcal_batch_t *batch, magcal_estimate_t *est)
{
    if (batch == NULL || est == NULL) {
        return MAGCAL_ERR_NULL;
    }
    if (batch->magic != BATCH_MAGIC) {
        return MAGCAL_ERR_NOT_INIT;
    }
    if (batch->solve_status != MAGCAL_OK) {
        return MAGCAL_BATCH_ERR_NOT_SOLVED;
    }
    const int n = batch->n;
    magcal_calibration_t cal;
    to_calibration(batch, &cal);
    memset(est, 0, sizeof(*est));
    est->model = batch->cfg.model;
    memcpy(est->bias_nT, cal.bias_nT, sizeof(est->bias_nT));
    memcpy(est->D, cal.D, sizeof(est->D));
    memcpy(est->K_nT, cal.K_nT, sizeof(est->K_nT));
    for (int i = 0; i < n; ++i) {
        const magcal_real_t v = batch->cov[i * n + i];
        const magcal_real_t sg = (v > MAGCAL_R(0.0) ? magcal_sqrt(v) : MAGCAL_R(0.0)) * state_scale(batch, i);
        if (i < IDX_D) {
            est->bias_sigma_nT[i] = sg;
        } else if (i < IDX_K) {
            est->D_sigma[i - IDX_D] = sg;
        } else if (HAVE_K && n == (int)MAGCAL_MODEL_12) {
            est->K_sigma_nT[i - IDX_K][i - IDX_K] = sg;
        } else {
            est->K_sigma_nT[(i - IDX_K) / 3][(i - IDX_K) % 3] = sg;
        }
    }
    est->converged = 1u;
    return MAGCAL_OK;
}

magcal_status_t magcal_batch_load(magcal_batch_t *batch, magcal_filter_t *filt)
{
    if (batch == NULL || filt == NULL) {
        return MAGCAL_ERR_NULL;
    }
    if (batch->magic != BATCH_MAGIC) {
        return MAGCAL_ERR_NOT_INIT;
    }
    if (batch->solve_status != MAGCAL_OK) {
        return MAGCAL_BATCH_ERR_NOT_SOLVED;
    }
    magcal_estimate_t probe;
    const magcal_status_t st = magcal_get_estimate(filt, &probe);
    if (st != MAGCAL_OK) {
        return st;
    }
    if (probe.model != batch->cfg.model) {
        return MAGCAL_ERR_ARG;
    }
    magcal_calibration_t cal;
    to_calibration(batch, &cal);
    /* Physical units into the (free after a solve) linear workspace. */
    const int n = batch->n;
    magcal_real_t *cov = batch->work_l;
    for (int i = 0; i < n; ++i) {
        for (int j = 0; j < n; ++j) {
            cov[i * n + j] = batch->cov[i * n + j] * state_scale(batch, i) * state_scale(batch, j);
        }
    }
    return magcal_load_covariance(filt, &cal, cov, (uint32_t)(n * n));
}

magcal_status_t magcal_batch_step(magcal_batch_t *batch, magcal_filter_t *filt, const magcal_sample_t *sample,
                                  magcal_result_t *result)
{
    if (batch == NULL || filt == NULL || sample == NULL) {
        return MAGCAL_ERR_NULL;
    }
    if (batch->magic != BATCH_MAGIC) {
        return MAGCAL_ERR_NOT_INIT;
    }
    magcal_result_t local;
    memset(&local, 0, sizeof(local));
    magcal_result_t *r = (result != NULL) ? result : &local;
    const magcal_status_t st = magcal_step(filt, sample, r);
    if (st == MAGCAL_ERR_NULL || st == MAGCAL_ERR_NOT_INIT) {
        return st;
    }
    if (batch->phase != (uint8_t)MAGCAL_BATCH_COLLECTING) {
        return st;
    }
    /* Duplicated or reversed times are not new measurements. Gated
     * outliers are skipped only once the running filter is converged: the
     * gate of a filter that has not converged (or has gone astray on
     * degenerate data) would select the samples that agree with a wrong
     * estimate. The duty history is kept either way. Readings the
     * filter's reading test called spikes are not measurements of the
     * calibration either (the test is local: it needs no converged
     * estimate while the duties stay constant). With MAGCAL_LAG_AUTO the
     * batch takes the lag the filter uses. A stuck sensor's repeats are
     * not measurements either. */
    const int gated =
        st == MAGCAL_REJ_OUTLIER && batch->opt.skip_filter_outliers != 0u && (r->flags & MAGCAL_FLAG_CONVERGED) != 0u;
    const int use =
        !(st == MAGCAL_REJ_TIME_NOT_INCREASING || st == MAGCAL_REJ_SPIKE || st == MAGCAL_REJ_STUCK || gated);
    const magcal_status_t added = add_sample(batch, sample, magcal_lag_in_use(filt), use);
    /* Solve at n_collect accepted samples and, while the data stay
     * degenerate, again at every further n_collect (the statistics keep
     * growing; the cold filter runs meanwhile). */
    if (use && added == MAGCAL_OK && batch->accepted % batch->opt.n_collect == 0u) {
        magcal_calibration_t cal;
        magcal_status_t bs = magcal_batch_solve(batch, &cal, NULL, 0u);
        if (bs == MAGCAL_OK) {
            bs = magcal_batch_load(batch, filt);
            batch->phase = (uint8_t)((bs == MAGCAL_OK) ? MAGCAL_BATCH_LOADED : MAGCAL_BATCH_FAILED);
        }
    }
    return st;
}

magcal_status_t magcal_batch_get_info(const magcal_batch_t *batch, magcal_batch_info_t *info)
{
    if (batch == NULL || info == NULL) {
        return MAGCAL_ERR_NULL;
    }
    if (batch->magic != BATCH_MAGIC) {
        return MAGCAL_ERR_NOT_INIT;
    }
    memset(info, 0, sizeof(*info));
    info->accepted = batch->accepted;
    info->rejected = batch->rejected;
    info->iterations = batch->iterations;
    info->solve_status = batch->solve_status;
    info->phase = (magcal_batch_phase_t)batch->phase;
    info->rho_bias = batch->rho[GROUP_BIAS];
    info->rho_d = batch->rho[GROUP_D];
    info->rho_k = batch->rho[GROUP_K];
    info->last_step = batch->last_step;
    info->k_dropped = batch->k_drop;
    info->k_idle = (uint8_t)(batch->k_idle & batch->k_drop);
    memcpy(info->duty_sd, batch->duty_sd, sizeof(info->duty_sd));
    return MAGCAL_OK;
}

const char *magcal_batch_status_str(magcal_status_t status)
{
    return magcal_status_str(status);
}
