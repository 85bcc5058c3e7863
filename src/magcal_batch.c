/* SPDX-License-Identifier: Apache-2.0 */
/* Batch TWOSTEP initialiser in constant memory. magcal_batch.h documents
 * the method and the behaviour; this file documents why. */
#include "magcal/magcal_batch.h"

#include <stddef.h>
#include <string.h>

#include "magcal_adapt_int.h"
#include "magcal_float.h"
#include "magcal_linalg.h"

#define BATCH_MAGIC 0x4D424154u /* "MBAT": the object went through magcal_batch_init */

/* State layout: src/magcal_model.h. */
#define IDX_B MAGCAL_IDX_B
#define IDX_D MAGCAL_IDX_D
#define IDX_K MAGCAL_IDX_K

/* Linear parameter layout: E (6), c (3), then per object (lin_m, lin_g,
 * lin_q, lin_cd): M (3 x nv), g (nv), Q (nv diagonal, then the pairs),
 * the c_D block F1 (6), F2 (3), CP (3 x (1 + nv)). With terms 0 and the
 * duty channels as the inputs this is E, c, M, g, Q at 0, 6, 9, 18, 21. */
#define LIN_E 0
#define LIN_C 6
#define LIN_M 9
#define LIN_9 9
/* Entries of the c_D block before CP: F1 (E pattern times tau), F2 (tau^2 B_i^2). */
#define CD_F1 0
#define CD_F2 6
#define CD_CP 9

/* Whether this build has torquer states at all (MAGCAL_MAX_MODEL > 9): a
 * constant, so the torquer branches vanish from a 9-state build. */
#define HAVE_K (MAGCAL_MAX_MODEL > 9)
#define HAVE_K18 (MAGCAL_MAX_MODEL >= 18)
/* Whether term states are compiled in. */
#define HAVE_TERMS (MAGCAL_BATCH_TERMS_COMPILED > 0)

/* Groups of the determination tests: the state groups of the model. */
#define GROUP_BIAS MAGCAL_GROUP_BIAS
#define GROUP_D MAGCAL_GROUP_D
#define GROUP_K MAGCAL_GROUP_K
#define GROUP_TB MAGCAL_GROUP_TEMP_BIAS
#define GROUP_TD MAGCAL_GROUP_TEMP_D
#define GROUP_AUX MAGCAL_GROUP_AUX
#define N_GROUPS MAGCAL_BATCH_GROUPS

/* Defaults of the options. */
#define DEF_N_COLLECT 3000u
#define DEF_MIN_SAMPLES 100u
#define DEF_MIN_INFO_RATIO MAGCAL_R(1e-3)
#define DEF_MIN_TEMP_SD_C MAGCAL_R(0.5)
#define DEF_MIN_AUX_SD MAGCAL_R(1e-3)

/* Gauss-Newton stops when dx^T F dx is below this (1 % of a sigma). */
#define GN_STEP_TOL MAGCAL_R(1e-4)
/* The Gauss-Newton step is halved at most this often to stay plausible. */
#define GN_MAX_HALVINGS 6
/* Duty channels (coils), one K column each. */
#define N_DUTY 3
/* Channels: the duties 0..2, the temperature of c_b, aux1, aux2 (each the
 * input of one column of [K c_b G1 G2]) and c_D (bit masks of drops). */
#define CH_TEMP 3
#define CH_AUX1 4
#define CH_TEMP_D 6
#define N_CH 7
/* Solves per magcal_batch_solve: the first, and one more per channel the
 * solve itself finds undetermined. */
#define DROP_PASSES (1 + N_CH)
/* A channel is idle when the best-case sigma of its entries from the data
 * exceeds this share of the prior sigma (screen_inputs). */
#define IDLE_PRIOR_RATIO MAGCAL_R(1.0)
/* Kinds of the noisy entries of [l; z] (errors-in-variables correction):
 * 0..5 the quadratic E patterns, the residual z, or linear in B. */
#define NZ_Z 6
#define NZ_LIN 7
/* Terms in state order (magcal.h) and their 3 states. */
#define N_TERMS 4
#define TERM_STATES 3
#define T_BIAS 0
#define T_D 1
#define T_AUX1 2
/* Moments of an isotropic field direction: E[B_i^2] = |B|^2 / 3,
 * E[B_i^4] = |B|^4 / 5 (the best-case screens). */
#define ISO_M2 MAGCAL_R(3.0)
#define ISO_M4 MAGCAL_R(5.0)

static const uint8_t term_bit[N_TERMS] = {MAGCAL_TERM_TEMP_BIAS, MAGCAL_TERM_TEMP_SCALE, MAGCAL_TERM_AUX1,
                                          MAGCAL_TERM_AUX2};
/* Channel of each term's states. */
static const int term_chan[N_TERMS] = {CH_TEMP, CH_TEMP_D, CH_AUX1, CH_AUX1 + 1};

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
    opts->min_temp_sd_C = DEF_MIN_TEMP_SD_C;
    opts->min_aux_sd = DEF_MIN_AUX_SD;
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
    for (int i = 0; i < N_GROUPS; ++i) {
        bt->rho[i] = MAGCAL_R(0.0);
    }
    bt->last_step = MAGCAL_R(0.0);
    bt->drop = 0u;
    bt->idle = 0u;
    memset(bt->lin_off, 0, sizeof(bt->lin_off));
    memset(bt->duty_sd, 0, sizeof(bt->duty_sd));
    memset(bt->in_mean, 0, sizeof(bt->in_mean));
    memset(bt->in_m2, 0, sizeof(bt->in_m2));
    memset(bt->in_sd, 0, sizeof(bt->in_sd));
    bt->wsum = MAGCAL_R(0.0);
    memset(bt->mean, 0, sizeof(bt->mean));
    memset(bt->com, 0, sizeof(bt->com));
    memset(bt->eiv, 0, sizeof(bt->eiv));
    memset(bt->x, 0, sizeof(bt->x));
    memset(bt->cov, 0, sizeof(bt->cov));
}

/* The inputs of the linear step and the layout of [l; z] (0 if this
 * build's arrays cannot hold them). The inputs v
 * are the duty channels (models 12, 18), then T (c_b), a1, a2 as
 * enabled: the columns of [K c_b G1 G2], each a bias with an input. The
 * noisy entries (kinds for the errors-in-variables correction) are E, c,
 * M, the c_D block and z, in this order. */
static int layout(magcal_batch_t *bt)
{
    const int model = (int)bt->cfg.model;
    const uint8_t terms = HAVE_TERMS ? bt->cfg.aux.terms : 0u;
    /* the sizes first: a configuration the filter takes may need more than
     * the arrays of this build hold (a smaller model with more terms) */
    int n_duty = 0;
    if (HAVE_K && model != (int)MAGCAL_MODEL_9) {
        n_duty = N_DUTY;
    }
    int nv = n_duty, n = model;
    for (int t = 0; t < N_TERMS; ++t) {
        if ((terms & term_bit[t]) != 0u) {
            n += TERM_STATES;
            nv += (t != T_D) ? 1 : 0;
        }
    }
    const int lin_cd = MAGCAL_BATCH_LIN_OF(nv);
    const int has_cd = (terms & MAGCAL_TERM_TEMP_SCALE) != 0u;
    const int p = lin_cd + (has_cd ? MAGCAL_BATCH_CD_OF(nv) : 0);
    const int nz = LIN_M + 3 * nv + (has_cd ? MAGCAL_BATCH_CD_OF(nv) : 0) + 1;
    if (p > MAGCAL_BATCH_MAX_LIN || nz > MAGCAL_BATCH_MAX_NOISY || nv > MAGCAL_BATCH_MAX_INPUTS ||
        lin_cd > MAGCAL_BATCH_MAX_SOLVE || n > MAGCAL_MAX_STATES) {
        return 0;
    }
    for (int c = 0; c < N_CH; ++c) {
        bt->vpos[c] = -1;
    }
    int k = 0;
    for (int c = 0; c < n_duty; ++c) {
        bt->vpos[c] = (int8_t)k;
        bt->vch[k] = (uint8_t)c;
        k++;
    }
    int next = model;
    for (int t = 0; t < N_TERMS; ++t) {
        bt->tidx[t] = -1;
        if ((terms & term_bit[t]) != 0u) {
            bt->tidx[t] = (int8_t)next;
            next += TERM_STATES;
            if (t != T_D) {
                bt->vpos[term_chan[t]] = (int8_t)k;
                bt->vch[k] = (uint8_t)term_chan[t];
                k++;
            }
        }
    }
    (void)magcal_layout_make(&bt->lay, (magcal_model_t)model, terms,
                             MAGCAL_MAX_STATES); /* checked by magcal_config_check */
    bt->terms = terms;
    bt->n_model = (uint8_t)model;
    bt->n = (uint8_t)n;
    bt->nv = (uint8_t)nv;
    bt->lin_m = (uint8_t)LIN_M;
    bt->lin_g = (uint8_t)(LIN_M + 3 * nv);
    bt->lin_q = (uint8_t)(bt->lin_g + nv);
    bt->lin_cd = (uint8_t)lin_cd;
    bt->p = (uint8_t)p;
    /* noisy entries */
    k = 0;
    for (int i = 0; i < LIN_M + 3 * nv; ++i) {
        bt->nz_idx[k] = (uint8_t)i;
        bt->nz_kind[k] = (uint8_t)((i < LIN_C) ? i : NZ_LIN);
        bt->nz_pow[k] = 0u;
        k++;
    }
    for (int i = lin_cd; i < p; ++i) {
        const int r = i - lin_cd;
        bt->nz_idx[k] = (uint8_t)i;
        bt->nz_kind[k] = (uint8_t)((r < CD_F2) ? r : ((r < CD_CP) ? r - CD_F2 : NZ_LIN));
        bt->nz_pow[k] = (uint8_t)((r < CD_F2) ? 1 : ((r < CD_CP) ? 2 : 1));
        k++;
    }
    bt->nz_idx[k] = bt->p;
    bt->nz_kind[k] = (uint8_t)NZ_Z;
    bt->nz_pow[k] = 0u;
    bt->nz = (uint8_t)(k + 1);
    return 1;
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
        o.min_samples == 0u || o.n_collect == 0u ||
        !(magcal_finite(o.min_temp_sd_C) && o.min_temp_sd_C >= MAGCAL_R(0.0)) ||
        !(magcal_finite(o.min_aux_sd) && o.min_aux_sd >= MAGCAL_R(0.0))) {
        return MAGCAL_ERR_ARG;
    }
    /* The arrays hold the terms of the compiled term states; a build
     * without them (MAGCAL_MAX_TERMS 0) may still accept terms on a
     * smaller model in the filter, but not in the batch. */
    if (!HAVE_TERMS && cfg->aux.terms != 0u) {
        return MAGCAL_ERR_CFG_TERMS;
    }
    /* The misalignment needs vector measurements (magcal_vbatch.h). */
    if ((cfg->aux.terms & MAGCAL_TERM_MISALIGN) != 0u) {
        return MAGCAL_ERR_CFG_TERMS;
    }
    memset(batch, 0, sizeof(*batch));
    batch->cfg = *cfg;
    batch->opt = o;
    if (!layout(batch)) {
        return MAGCAL_ERR_CFG_TERMS;
    }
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

/* Augmented vector a = [l; z] of one sample (normalised units), with v
 * the inputs (duties, tau, a'_j) and w = [1; v]:
 *   l = [-(B1^2, B2^2, B3^2, 2B1B2, 2B1B3, 2B2B3), 2B, 2 B_i v_k (row-major),
 *        -2v, -(v_k^2 ..., 2 v_a v_b ...),
 *        tau E-pattern, -tau^2 B_i^2, 2 tau B_i w_k (row-major)]   (c_D block)
 *   z = |B|^2 - |H|^2 - tr(Sigma)
 * from |B|^2 - |H|^2 = -B^T (A(T)^2 - I) B + 2 B^T A(T) P w - |P w|^2 with
 * A(T) = I + D0 + C tau, C = diag(c_D), P = [b0 K c_b G1 G2].
 * With y = (I + D) B - c = A H + eps exactly, |y|^2 = |H|^2 + 2 (A H)^T eps + |eps|^2,
 * so the noise of |B|^2 - |H|^2 has mean +tr(Sigma); subtracting it centres v. */
static void regressor(const magcal_batch_t *bt, const magcal_real_t b[3], const magcal_real_t *v, magcal_real_t tau,
                      magcal_real_t h, magcal_real_t *a)
{
    const int p = bt->p, nv = bt->nv;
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
    if (nv > 0) {
        for (int i = 0; i < 3; ++i) {
            for (int j = 0; j < nv; ++j) {
                a[LIN_M + nv * i + j] = MAGCAL_R(2.0) * b[i] * v[j];
            }
        }
        for (int j = 0; j < nv; ++j) {
            a[bt->lin_g + j] = MAGCAL_R(-2.0) * v[j];
            a[bt->lin_q + j] = -v[j] * v[j];
        }
        int q = bt->lin_q + nv;
        for (int i = 0; i < nv; ++i) {
            for (int j = i + 1; j < nv; ++j) {
                a[q] = MAGCAL_R(-2.0) * v[i] * v[j];
                q++;
            }
        }
    }
    if (bt->lin_cd < p) {
        magcal_real_t *cd = &a[bt->lin_cd];
        for (int r = 0; r < 6; ++r) {
            cd[CD_F1 + r] = tau * a[LIN_E + r];
        }
        for (int i = 0; i < 3; ++i) {
            cd[CD_F2 + i] = tau * tau * a[LIN_E + i];
            const magcal_real_t t2b = MAGCAL_R(2.0) * tau * b[i];
            cd[CD_CP + (1 + nv) * i] = t2b;
            for (int j = 0; j < nv; ++j) {
                cd[CD_CP + (1 + nv) * i + 1 + j] = t2b * v[j];
            }
        }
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
 * are below the rounding of C) and subtracted from C for the solve. Noisy
 * entries: E (G = -e_i e_i^T, or -(e_i e_j^T + e_j e_i^T)), c, M and CP
 * (G = 0), z (G = I), the c_D entries F1, F2 (tau or tau^2 times an E
 * pattern: G scaled by it); g, Q are exact (the inputs' own telemetry
 * noise is not corrected). The 2 tr(G Sigma G Sigma) terms for diagonal
 * Sigma and unit scale: E_ii,E_ii: 2 s_i^4; E_ij,E_ij: 4 s_i^2 s_j^2;
 * z,z: 2 sum s_k^4; z,E_ii: -2 s_i^4; else 0. */
static const int pair_i[3] = {0, 0, 1};
static const int pair_j[3] = {1, 2, 2};

static magcal_real_t eiv_gamma(const magcal_batch_t *bt, int m, int n)
{
    const magcal_real_t *v = bt->noise_var;
    const int z = NZ_Z;
    if (m > n) {
        const int t = m;
        m = n;
        n = t;
    }
    if (n == NZ_LIN) {
        return MAGCAL_R(0.0);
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

/* Scale of a noisy entry's E pattern or linear slope: 1, tau or tau^2. */
static magcal_real_t nz_scale(const magcal_batch_t *bt, int r, magcal_real_t tau)
{
    const int pw = bt->nz_pow[r];
    return (pw == 0) ? MAGCAL_R(1.0) : ((pw == 1) ? tau : tau * tau);
}

static void eiv_correct(magcal_batch_t *bt, const magcal_real_t b[3], const magcal_real_t *v, magcal_real_t tau,
                        magcal_real_t w)
{
    const int nz = bt->nz, nv = bt->nv;
    magcal_real_t sd[3];
    for (int k = 0; k < 3; ++k) {
        sd[k] = magcal_sqrt(bt->noise_var[k]);
    }
    /* alpha_m scaled by the sigmas: row r of bt->alpha (3 values) for
     * noisy entry r; a linear entry 2 B_i f has alpha 2 f sd_i e_i */
    magcal_real_t *al = bt->alpha;
    memset(al, 0, (size_t)nz * 3u * sizeof(al[0]));
    magcal_real_t fs[MAGCAL_BATCH_MAX_NOISY];
    for (int r = 0; r < nz; ++r) {
        const int kind = bt->nz_kind[r];
        const magcal_real_t f = nz_scale(bt, r, tau);
        fs[r] = f;
        magcal_real_t *ar = &al[(size_t)r * 3u];
        if (kind < 3) {
            ar[kind] = f * MAGCAL_R(-2.0) * b[kind] * sd[kind];
        } else if (kind < NZ_Z) {
            const int i = pair_i[kind - 3], j = pair_j[kind - 3];
            ar[j] = f * MAGCAL_R(-2.0) * b[i] * sd[j];
            ar[i] = f * MAGCAL_R(-2.0) * b[j] * sd[i];
        } else if (kind == NZ_Z) {
            for (int i = 0; i < 3; ++i) {
                ar[i] = MAGCAL_R(2.0) * b[i] * sd[i];
            }
        } else {
            /* linear: c (input 1), M (v_k), CP (tau w_k) */
            const int ix = bt->nz_idx[r];
            int axis, k;
            if (ix < LIN_M) {
                axis = ix - LIN_C;
                k = -1;
            } else if (ix < bt->lin_g && nv > 0) {
                axis = (ix - LIN_M) / nv;
                k = (ix - LIN_M) % nv;
            } else {
                axis = (ix - bt->lin_cd - CD_CP) / (1 + nv);
                k = (ix - bt->lin_cd - CD_CP) % (1 + nv) - 1;
            }
            const magcal_real_t in = (k < 0) ? MAGCAL_R(1.0) : v[k];
            ar[axis] = MAGCAL_R(2.0) * f * in * sd[axis];
        }
    }
    for (int r = 0; r < nz; ++r) {
        const magcal_real_t *ar = &al[(size_t)r * 3u];
        const magcal_real_t fr = fs[r];
        for (int c = 0; c <= r; ++c) {
            const magcal_real_t *ac = &al[(size_t)c * 3u];
            const magcal_real_t fc = fs[c];
            const magcal_real_t cv =
                ar[0] * ac[0] + ar[1] * ac[1] + ar[2] * ac[2] - fr * fc * eiv_gamma(bt, bt->nz_kind[r], bt->nz_kind[c]);
            bt->eiv[r * MAGCAL_BATCH_MAX_NOISY + c] += w * cv;
        }
    }
}

/* C += sign * correction (sign -1 before a solve, +1 after it). */
static void eiv_apply(magcal_batch_t *bt, magcal_real_t sign)
{
    const int m = bt->p + 1, nz = bt->nz;
    for (int r = 0; r < nz; ++r) {
        const int ir = bt->nz_idx[r];
        for (int c = 0; c <= r; ++c) {
            const int ic = bt->nz_idx[c];
            bt->com[ir * m + ic] += sign * bt->eiv[r * MAGCAL_BATCH_MAX_NOISY + c];
        }
    }
}

/* The inputs of one sample: v (duties u, then tau, a'_1, a'_2 as
 * enabled) and tau = (T - T0) / temp_scale_C (0 without temperature terms). */
static magcal_real_t sample_inputs(const magcal_batch_t *bt, const magcal_sample_t *s, const magcal_real_t u[3],
                                   magcal_real_t *v)
{
    magcal_real_t tau = MAGCAL_R(0.0);
    const unsigned temp = (unsigned)MAGCAL_TERM_TEMP_BIAS | (unsigned)MAGCAL_TERM_TEMP_SCALE;
    if (HAVE_TERMS && (bt->terms & temp) != 0u) {
        tau = (s->temp_C - bt->cfg.aux.temp_ref_C) / bt->cfg.aux.temp_scale_C;
    }
    for (int k = 0; k < bt->nv; ++k) {
        const int c = bt->vch[k];
        if (c < N_DUTY) {
            v[k] = u[c];
        } else if (c == CH_TEMP) {
            v[k] = tau;
        } else {
            v[k] = s->aux[c - CH_AUX1] / bt->cfg.aux.aux_scale[c - CH_AUX1];
        }
    }
    return tau;
}

/* Weighted running mean and co-moment of the inputs in their units (T in
 * C, a_j in its units), for the spreads the screens test. */
static void input_moments(magcal_batch_t *bt, const magcal_sample_t *s, magcal_real_t f, magcal_real_t g)
{
    const magcal_real_t in[3] = {s->temp_C, s->aux[0], s->aux[1]};
    const uint8_t used[3] = {(uint8_t)(MAGCAL_TERM_TEMP_BIAS | MAGCAL_TERM_TEMP_SCALE), MAGCAL_TERM_AUX1,
                             MAGCAL_TERM_AUX2};
    for (int k = 0; k < 3; ++k) {
        if ((bt->terms & used[k]) != 0u) {
            const magcal_real_t d = in[k] - bt->in_mean[k];
            bt->in_m2[k] += g * d * d;
            bt->in_mean[k] += f * d;
        }
    }
}

/* The term inputs of an enabled term: NaN is missing (the batch has no
 * hold), infinite or out of cfg.aux's range is refused; in the order of
 * the filter's check (temperature, aux1, aux2). */
static magcal_status_t term_check(const magcal_batch_t *bt, const magcal_sample_t *s)
{
    const magcal_terms_config_t *a = &bt->cfg.aux;
    const magcal_real_t raw[3] = {s->temp_C, s->aux[0], s->aux[1]};
    const unsigned need[3] = {bt->terms & (MAGCAL_TERM_TEMP_BIAS | MAGCAL_TERM_TEMP_SCALE),
                              bt->terms & MAGCAL_TERM_AUX1, bt->terms & MAGCAL_TERM_AUX2};
    const magcal_real_t lo[3] = {a->temp_min_C, -a->aux_max[0], -a->aux_max[1]};
    const magcal_real_t hi[3] = {a->temp_max_C, a->aux_max[0], a->aux_max[1]};
    for (int k = 0; k < 3; ++k) {
        if (need[k] == 0u) {
            continue;
        }
        if (isnan(raw[k])) {
            return MAGCAL_REJ_AUX_MISSING;
        }
        if (!magcal_in_range(raw[k], lo[k], hi[k])) {
            return MAGCAL_REJ_AUX_RANGE;
        }
    }
    return MAGCAL_OK;
}

/* Checks, duty history, and (if use) the statistics. */
static magcal_status_t add_sample(magcal_batch_t *bt, const magcal_sample_t *s, uint8_t lag, int use)
{
    magcal_real_t u[3];
    const int nm = (int)bt->n_model;
    magcal_acting_duty(nm, lag, bt->prev_duty, s, u);
    magcal_status_t st = magcal_sample_check(&bt->cfg, nm, lag, bt->prev_duty_valid, s); /* the checks of magcal_step */
    if (st == MAGCAL_OK && HAVE_TERMS && bt->terms != 0u) {
        st = term_check(bt, s);
    }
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
    magcal_real_t v[MAGCAL_BATCH_MAX_INPUTS + 1];
    const magcal_real_t tau = sample_inputs(bt, s, u, v);
    regressor(bt, b, v, tau, h, a);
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
    if (HAVE_TERMS && bt->terms != 0u) {
        input_moments(bt, s, f, g);
    }
    eiv_correct(bt, b, v, tau, w);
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

/* Term (MAGCAL_TERMK_*: T_BIAS .. T_AUX1 + 1) of state i, -1 for a model state. */
static int term_of_state(const magcal_batch_t *bt, int i)
{
    return (HAVE_TERMS && i >= (int)bt->n_model) ? magcal_term_kind(&bt->lay, i) : -1;
}

/* Group of a linear parameter: its column's channel for M (K, c_b or G). */
static int group_of_lin(const magcal_batch_t *bt, int j)
{
    if (j < LIN_C) {
        return GROUP_D;
    }
    if (j < LIN_M) {
        return GROUP_BIAS;
    }
    if (j < bt->lin_g && bt->nv > 0u) {
        const int c = bt->vch[(j - LIN_M) % bt->nv];
        return (c < N_DUTY) ? GROUP_K : ((c == CH_TEMP) ? GROUP_TB : GROUP_AUX);
    }
    return GROUP_K;
}

static int group_of_state(const magcal_batch_t *bt, int i)
{
    return magcal_layout_group(&bt->lay, i);
}

/* ------------------------------------------------------------------------
 * Solve
 * ------------------------------------------------------------------------ */

/* Column k of P = [b0 K c_b G1 G2] (k = 0: b0; k = 1 + input) at x. */
static void p_column(const magcal_batch_t *bt, const magcal_real_t *x, int k, magcal_real_t col[3])
{
    const int n = bt->n_model;
    if (k == 0) {
        for (int i = 0; i < 3; ++i) {
            col[i] = x[IDX_B + i];
        }
        return;
    }
    const int c = bt->vch[k - 1];
    for (int i = 0; i < 3; ++i) {
        if (c >= N_DUTY) {
            const int t = (c == CH_TEMP) ? T_BIAS : T_AUX1 + (c - CH_AUX1);
            col[i] = x[bt->tidx[t] + i];
        } else if (HAVE_K18 && n == (int)MAGCAL_MODEL_18) {
            col[i] = x[IDX_K + 3 * i + c];
        } else {
            col[i] = (i == c) ? x[IDX_K + i] : MAGCAL_R(0.0);
        }
    }
}

/* theta(x) and beta(x) = |b|^2 (at index p), normalised, A0 = I + D0:
 *   E = 2D + D^2, c = A0 b, M = A0 [K c_b G], g = [K c_b G]^T b,
 *   Q = [K c_b G]^T [K c_b G]; with c_D (C = diag(c_D)):
 *   F1 = A0 C + C A0, F2 = C^2 (diagonal), CP = C P. */
static void theta_of_x(const magcal_batch_t *bt, const magcal_real_t *x, magcal_real_t *th)
{
    const int nv = bt->nv;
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
    if (nv > 0) {
        magcal_real_t k[3][MAGCAL_BATCH_MAX_INPUTS];
        for (int j = 0; j < nv; ++j) {
            magcal_real_t col[3];
            p_column(bt, x, 1 + j, col);
            for (int i = 0; i < 3; ++i) {
                k[i][j] = col[i];
            }
        }
        for (int i = 0; i < 3; ++i) {
            for (int j = 0; j < nv; ++j) {
                th[LIN_M + nv * i + j] = ipd[i][0] * k[0][j] + ipd[i][1] * k[1][j] + ipd[i][2] * k[2][j];
            }
        }
        for (int j = 0; j < nv; ++j) {
            th[bt->lin_g + j] = k[0][j] * b[0] + k[1][j] * b[1] + k[2][j] * b[2];
            th[bt->lin_q + j] = k[0][j] * k[0][j] + k[1][j] * k[1][j] + k[2][j] * k[2][j];
        }
        int q = bt->lin_q + nv;
        for (int i = 0; i < nv; ++i) {
            for (int j = i + 1; j < nv; ++j) {
                th[q] = k[0][i] * k[0][j] + k[1][i] * k[1][j] + k[2][i] * k[2][j];
                q++;
            }
        }
    }
    if (bt->lin_cd < bt->p) {
        const magcal_real_t *cd = &x[bt->tidx[T_D]];
        magcal_real_t *t = &th[bt->lin_cd];
        for (int r = 0; r < 6; ++r) {
            const int i = (r < 3) ? r : pair_i[r - 3], j = (r < 3) ? r : pair_j[r - 3];
            t[CD_F1 + r] = ipd[i][j] * (cd[i] + cd[j]);
        }
        for (int i = 0; i < 3; ++i) {
            t[CD_F2 + i] = cd[i] * cd[i];
        }
        for (int k = 0; k <= nv; ++k) {
            magcal_real_t col[3];
            p_column(bt, x, k, col);
            for (int i = 0; i < 3; ++i) {
                t[CD_CP + (1 + nv) * i + k] = cd[i] * col[i];
            }
        }
    }
    th[bt->p] = b[0] * b[0] + b[1] * b[1] + b[2] * b[2];
}

/* Plausibility as in the filter (the term bounds included). */
static int plausible(const magcal_batch_t *bt, const magcal_real_t *x)
{
    return magcal_state_plausible(&bt->cfg, &bt->lay, bt->inv_norm, x);
}

static uint8_t bit8(int i)
{
    return (uint8_t)(1u << (unsigned)i);
}

/* The linear parameters that involve the input channels in chans: the M
 * column, g, every Q entry with that input, its CP column; with c_D in
 * chans (or c_D not enabled) the whole c_D block, which the linear step
 * never solves (it is second order: C tau is about 1e-3; the
 * refinement has it). */
static void lin_of_channels(magcal_batch_t *bt, uint8_t chans)
{
    const int nv = bt->nv;
    memset(bt->lin_off, 0, sizeof(bt->lin_off));
    int q = bt->lin_q + nv;
    for (int a = 0; a < nv; ++a) {
        const int ca = (chans & bit8(bt->vch[a])) != 0u;
        if (ca) {
            for (int i = 0; i < 3; ++i) {
                bt->lin_off[LIN_M + nv * i + a] = 1u;
            }
            bt->lin_off[bt->lin_g + a] = 1u;
            bt->lin_off[bt->lin_q + a] = 1u;
        }
        for (int c = a + 1; c < nv; ++c) {
            if (ca || (chans & bit8(bt->vch[c])) != 0u) {
                bt->lin_off[q] = 1u;
            }
            q++;
        }
    }
    for (int j = bt->lin_cd; j < bt->p; ++j) {
        bt->lin_off[j] = 1u;
    }
}

/* Channel of state i (K states and term states). */
static int chan_of_state(const magcal_batch_t *bt, int i)
{
    const int t = term_of_state(bt, i);
    if (t >= 0) {
        return term_chan[t];
    }
    return (bt->n_model == (uint8_t)MAGCAL_MODEL_12) ? (i - IDX_K) : ((i - IDX_K) % 3);
}

static int state_dropped(const magcal_batch_t *bt, int i)
{
    return (HAVE_K || HAVE_TERMS) && i >= IDX_K && (bt->drop & bit8(chan_of_state(bt, i))) != 0u;
}

/* Prior (configured initial value) and prior sigma of state i, normalised
 * (K and term states). */
static void state_prior(const magcal_batch_t *bt, int i, magcal_real_t *val, magcal_real_t *sd)
{
    const magcal_config_t *c = &bt->cfg;
    const int t = term_of_state(bt, i);
    if (t < 0) {
        const int ch = chan_of_state(bt, i);
        const int r = (bt->n_model == (uint8_t)MAGCAL_MODEL_12) ? ch : (i - IDX_K) / 3;
        *val = c->init_K_nT[r][ch] * bt->inv_norm;
        *sd = c->init_k_sigma_nT * bt->inv_norm;
        return;
    }
    const int ax = i - bt->tidx[t];
    const magcal_real_t *init;
    if (t == T_BIAS) {
        init = c->aux.init_temp_bias_nT_C;
    } else if (t == T_D) {
        init = c->aux.init_temp_D_C;
    } else {
        init = c->aux.init_aux_G_nT[t - T_AUX1];
    }
    *val = init[ax] * magcal_term_factor(&c->aux, t, bt->inv_norm);
    *sd = magcal_term_sigma(c, t); /* as the filter starts it */
}

/* Prior variance of state i, normalised (K and term states). */
static magcal_real_t state_prior_var(const magcal_batch_t *bt, int i)
{
    if (term_of_state(bt, i) < 0) {
        return bt->cfg.init_k_sigma_nT * bt->inv_norm * bt->cfg.init_k_sigma_nT * bt->inv_norm;
    }
    magcal_real_t val, sd;
    state_prior(bt, i, &val, &sd);
    return sd * sd;
}

/* Prior sigma (normalised) of the column of input channel ch. */
static magcal_real_t chan_prior_sd(const magcal_batch_t *bt, int ch)
{
    magcal_real_t val, sd;
    const int i = (ch < N_DUTY) ? IDX_K + ch : bt->tidx[(ch == CH_TEMP) ? T_BIAS : T_AUX1 + ch - CH_AUX1];
    state_prior(bt, i, &val, &sd);
    return sd;
}

/* Screen of the input channels before the solve (the duties and the
 * inputs of c_b, G1, G2). With the weighted input covariance
 * S = C_gg / (4 W) (the regressor of g_k is -2 v_k), input k is idle if
 * its spread is below the channel's least (duty: MAGCAL_BATCH_IDLE_DUTY_SD;
 * T: opts.min_temp_sd_C; a_j: opts.min_aux_sd) or if the best-case
 * variance of one entry of its column,
 *     var_k = 3 var_nominal / (|B|^2 4 W r_k)   (|B|^2 = E |B_true|^2),
 * exceeds the column's prior variance, with r_k = S_kk. Inputs taken in
 * order of decreasing S_kk: r_k = S_kk - S_kj S_jj^-1 S_jk over the inputs
 * j kept so far (a Cholesky of S on the kept ones, a Gram-Schmidt rank
 * test); r_k < min_info_ratio S_kk or the same prior test on r_k: not
 * independently excited. c_D is screened on the temperature alone: idle
 * if its spread is below opts.min_temp_sd_C or the best-case variance
 * 5 var_nominal / (4 W |B|^4 s_tau^2) (dz/dc_D_i = -2 tau B_i^2,
 * E B_i^4 = |B|^4 / 5) exceeds its prior variance. */
static void screen_inputs(magcal_batch_t *bt)
{
    const int m = bt->p + 1, nv = bt->nv;
    const magcal_real_t w4 = MAGCAL_R(4.0) * bt->wsum;
    magcal_real_t sv[MAGCAL_BATCH_MAX_INPUTS][MAGCAL_BATCH_MAX_INPUTS];
    magcal_real_t sdv[MAGCAL_BATCH_MAX_INPUTS];
    for (int i = 0; i < nv; ++i) {
        for (int j = 0; j <= i; ++j) {
            const magcal_real_t v = bt->com[(bt->lin_g + i) * m + bt->lin_g + j] / w4;
            sv[i][j] = v;
            sv[j][i] = v;
        }
        sdv[i] = (sv[i][i] > MAGCAL_R(0.0)) ? magcal_sqrt(sv[i][i]) : MAGCAL_R(0.0);
        if (bt->vch[i] < N_DUTY) {
            bt->duty_sd[bt->vch[i]] = sdv[i];
        }
    }
    for (int k = 0; k < 3; ++k) {
        bt->in_sd[k] = (bt->wsum > MAGCAL_R(0.0) && bt->in_m2[k] > MAGCAL_R(0.0)) ? magcal_sqrt(bt->in_m2[k] / bt->wsum)
                                                                                  : MAGCAL_R(0.0);
    }
    const magcal_real_t b2 = -(bt->mean[LIN_E + 0] + bt->mean[LIN_E + 1] + bt->mean[LIN_E + 2]);
    int order[MAGCAL_BATCH_MAX_INPUTS];
    for (int i = 0; i < nv; ++i) {
        order[i] = i;
    }
    for (int i = 1; i < nv; ++i) {
        for (int j = i; j > 0 && sv[order[j]][order[j]] > sv[order[j - 1]][order[j - 1]]; --j) {
            const int t = order[j];
            order[j] = order[j - 1];
            order[j - 1] = t;
        }
    }
    magcal_real_t lk[MAGCAL_BATCH_MAX_INPUTS][MAGCAL_BATCH_MAX_INPUTS]; /* rows: kept inputs, factor of S over them */
    int kept[MAGCAL_BATCH_MAX_INPUTS];
    memset(lk, 0, sizeof(lk));
    memset(kept, 0, sizeof(kept));
    int nk = 0;
    for (int o = 0; o < nv; ++o) {
        const int j = order[o];
        const int ch = bt->vch[j];
        const magcal_real_t sjj = sv[j][j];
        /* least variance the input needs: var_k <= (ratio * prior sigma)^2 */
        const magcal_real_t ks = chan_prior_sd(bt, ch) * IDLE_PRIOR_RATIO;
        const magcal_real_t den = b2 * w4 * ks * ks;
        const magcal_real_t r_min = (den > MAGCAL_R(0.0)) ? ISO_M2 * bt->w_nominal / den : MAGCAL_R(0.0);
        int spread_ok;
        if (ch < N_DUTY) {
            spread_ok = sdv[j] >= MAGCAL_BATCH_IDLE_DUTY_SD;
        } else if (ch == CH_TEMP) {
            spread_ok = bt->in_sd[0] >= bt->opt.min_temp_sd_C;
        } else {
            spread_ok = bt->in_sd[1 + ch - CH_AUX1] >= bt->opt.min_aux_sd;
        }
        if (!spread_ok || !(sjj >= r_min) || !magcal_finite(sjj)) {
            bt->idle |= bit8(ch);
            continue;
        }
        /* L v = S_Kj, r = S_jj - |v|^2 */
        magcal_real_t vv[MAGCAL_BATCH_MAX_INPUTS];
        magcal_real_t r = sjj;
        for (int a = 0; a < nk; ++a) {
            magcal_real_t t = sv[kept[a]][j];
            for (int c = 0; c < a; ++c) {
                t -= lk[a][c] * vv[c];
            }
            vv[a] = t / lk[a][a];
            r -= vv[a] * vv[a];
        }
        if (!(r > bt->opt.min_info_ratio * sjj) || !(r >= r_min)) {
            bt->drop |= bit8(ch);
            continue;
        }
        for (int c = 0; c < nk; ++c) {
            lk[nk][c] = vv[c];
        }
        lk[nk][nk] = magcal_sqrt(r);
        kept[nk] = j;
        nk++;
    }
    if (bt->tidx[T_D] >= 0) {
        magcal_real_t pv, psd;
        state_prior(bt, bt->tidx[T_D], &pv, &psd);
        const magcal_real_t st = bt->in_sd[0] / bt->cfg.aux.temp_scale_C;
        const magcal_real_t ks = psd * IDLE_PRIOR_RATIO;
        const magcal_real_t info = w4 * b2 * b2 * st * st * ks * ks; /* 4 W |B|^4 s^2 prior^2 */
        if (!(bt->in_sd[0] >= bt->opt.min_temp_sd_C) || !(info >= ISO_M4 * bt->w_nominal)) {
            bt->idle |= bit8(CH_TEMP_D);
        }
    }
    bt->drop |= bt->idle;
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
    magcal_real_t rmin[N_GROUPS];
    int pa = 0, solved = 0;
    *drop = -1;
    /* each repetition leaves one more entry out: at most p */
    for (int pass = 0; pass <= p && !solved; ++pass) {
        pa = 0;
        for (int i = 0; i < p; ++i) {
            if (bt->lin_off[i] == 0u) {
                act[pa] = (uint8_t)i;
                pa++;
            }
        }
        for (int i = 0; i < N_GROUPS; ++i) {
            rmin[i] = MAGCAL_R(1.0);
        }
        int failed = -1;
        for (int a = 0; a < pa && failed < 0; ++a) {
            const magcal_real_t cii = bt->com[act[a] * m + act[a]];
            if (!(cii > MAGCAL_R(0.0)) || !magcal_finite(cii)) {
                failed = act[a];
                rmin[group_of_lin(bt, failed)] = MAGCAL_R(0.0);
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
            const int g = group_of_lin(bt, act[j]);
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
        } else if (failed >= bt->lin_g) {
            bt->lin_off[failed] = 1u;
        } else {
            for (int i = 0; i < N_GROUPS; ++i) {
                bt->rho[i] = rmin[i];
            }
            if (failed >= LIN_M && bt->nv > 0u) {
                /* an M entry: its input channel is not determined */
                *drop = bt->vch[(failed - LIN_M) % bt->nv];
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
    /* the columns of [K c_b G1 G2]: (I + D)^-1 M */
    for (int k = 0; k < bt->nv; ++k) {
        const int c = bt->vch[k];
        for (int i = 0; i < 3; ++i) {
            const magcal_real_t kij =
                im[i][0] * y[LIN_M + k] + im[i][1] * y[LIN_M + bt->nv + k] + im[i][2] * y[LIN_M + 2 * bt->nv + k];
            if (c >= N_DUTY) {
                const int t = (c == CH_TEMP) ? T_BIAS : T_AUX1 + (c - CH_AUX1);
                x[bt->tidx[t] + i] = kij;
            } else if (HAVE_K18 && bt->n_model == (uint8_t)MAGCAL_MODEL_18) {
                x[IDX_K + 3 * i + c] = kij;
            } else if (i == c) {
                x[IDX_K + i] = kij;
            } else {
                /* model 12: the off-diagonal entries of M are not states */
            }
        }
    }
    /* c_D (not in the linear step) and the dropped columns start at their
     * prior (the refinement keeps the dropped ones there) */
    for (int i = IDX_K; i < bt->n; ++i) {
        if (state_dropped(bt, i) || term_of_state(bt, i) == T_D) {
            magcal_real_t sd;
            state_prior(bt, i, &x[i], &sd);
        }
    }
    for (int i = 0; i < N_GROUPS; ++i) {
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
    /* rho_j = 1 / (F_jj (F^-1)_jj), smallest per group; the least
     * determined state of a droppable group (K, terms) below the limit */
    const magcal_real_t lim = bt->opt.min_info_ratio;
    magcal_real_t rmin[N_GROUPS];
    for (int i = 0; i < N_GROUPS; ++i) {
        rmin[i] = MAGCAL_R(1.0);
    }
    int worst = -1;
    magcal_real_t rworst = lim;
    for (int j = 0; j < n; ++j) {
        const magcal_real_t rj = MAGCAL_R(1.0) / (bt->work_a[j * n + j] * bt->cov[j * n + j]);
        if (!magcal_finite(rj)) {
            return MAGCAL_BATCH_ERR_NUMERIC;
        }
        const int g = group_of_state(bt, j);
        if (rj < rmin[g]) {
            rmin[g] = rj;
        }
        if (g != GROUP_BIAS && g != GROUP_D && rj < rworst) {
            rworst = rj;
            worst = j;
        }
    }
    for (int i = 0; i < N_GROUPS; ++i) {
        bt->rho[i] = rmin[i];
    }
    if (rmin[GROUP_BIAS] < lim || rmin[GROUP_D] < lim) {
        return MAGCAL_BATCH_ERR_ROTATION;
    }
    if (worst >= 0) {
        *drop = chan_of_state(bt, worst);
        return MAGCAL_BATCH_ERR_TORQUER;
    }
    /* Physical covariance scale: cov = var_nominal F^-1 (weights were
     * stored divided by 1 / var_nominal); a dropped state gets the prior
     * variance and no correlation. */
    for (int i = 0; i < n; ++i) {
        magcal_real_t pvar = MAGCAL_R(0.0);
        if (state_dropped(bt, i)) {
            pvar = state_prior_var(bt, i);
        }
        for (int j = 0; j < n; ++j) {
            magcal_real_t *c = &bt->cov[i * n + j];
            if (state_dropped(bt, i) || state_dropped(bt, j)) {
                *c = (i == j) ? pvar : MAGCAL_R(0.0);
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

/* Physical scale of state i: nT for bias and K, 1 for D; c_b nT/C,
 * c_D 1/C, G nT per unit of the channel (magcal_state_scale). */
static magcal_real_t state_scale(const magcal_batch_t *bt, int i)
{
    return magcal_state_scale(&bt->lay, &bt->cfg.aux, i, bt->cfg.field_norm_nT);
}

static void to_calibration(const magcal_batch_t *bt, const magcal_real_t *x, magcal_calibration_t *cal)
{
    magcal_state_to_calibration(x, &bt->lay, &bt->cfg.aux, bt->cfg.field_norm_nT, cal);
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
        batch->drop = 0u;
        batch->idle = 0u;
        if (batch->nv > 0u || batch->tidx[T_D] >= 0) {
            screen_inputs(batch);
            if (batch->opt.drop_idle_k == 0u) {
                /* duty channels: reported in idle, refused by the solve */
                batch->drop &= (uint8_t) ~(uint8_t)(bit8(0) | bit8(1) | bit8(2));
            }
        }
        st = MAGCAL_BATCH_ERR_NUMERIC;
        int again = 1;
        for (int pass = 0; pass < DROP_PASSES && again; ++pass) {
            int drop = -1;
            lin_of_channels(batch, batch->drop);
            st = linear_step(batch, &drop);
            if (st == MAGCAL_OK) {
                st = refine(batch, &drop);
            }
            /* a term is always dropped (held at its prior); a duty channel
             * only with drop_idle_k */
            again = st == MAGCAL_BATCH_ERR_TORQUER && drop >= 0 && (batch->opt.drop_idle_k != 0u || drop >= N_DUTY) &&
                    (batch->drop & bit8(drop)) == 0u;
            if (again) {
                batch->drop |= bit8(drop);
            }
        }
        eiv_apply(batch, MAGCAL_R(1.0));
    }
    batch->solve_status = st;
    if (st != MAGCAL_OK) {
        return st;
    }
    to_calibration(batch, batch->x, cal);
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
    to_calibration(batch, batch->x, &cal);
    memset(est, 0, sizeof(*est));
    est->model = batch->cfg.model;
    memcpy(est->bias_nT, cal.bias_nT, sizeof(est->bias_nT));
    memcpy(est->D, cal.D, sizeof(est->D));
    memcpy(est->K_nT, cal.K_nT, sizeof(est->K_nT));
    magcal_real_t sig[MAGCAL_MAX_STATES]; /* one-sigma values, normalised */
    memset(sig, 0, sizeof(sig));
    for (int i = 0; i < n; ++i) {
        const magcal_real_t v = batch->cov[i * n + i];
        const magcal_real_t sv = v > MAGCAL_R(0.0) ? magcal_sqrt(v) : MAGCAL_R(0.0);
        const magcal_real_t sg = sv * state_scale(batch, i);
        sig[i] = sv;
        if (i < IDX_D) {
            est->bias_sigma_nT[i] = sg;
        } else if (i < IDX_K) {
            est->D_sigma[i - IDX_D] = sg;
        } else if (i >= (int)batch->n_model) {
            /* terms: below */
        } else if (HAVE_K && batch->n_model == (uint8_t)MAGCAL_MODEL_12) {
            est->K_sigma_nT[i - IDX_K][i - IDX_K] = sg;
        } else {
            est->K_sigma_nT[(i - IDX_K) / 3][(i - IDX_K) % 3] = sg;
        }
    }
    if (HAVE_TERMS) {
        est->terms = batch->terms;
        memcpy(est->temp_bias_nT_C, cal.temp_bias_nT_C, sizeof(est->temp_bias_nT_C));
        memcpy(est->temp_D_C, cal.temp_D_C, sizeof(est->temp_D_C));
        memcpy(est->aux_G_nT, cal.aux_G_nT, sizeof(est->aux_G_nT));
        magcal_calibration_t sd;
        to_calibration(batch, sig, &sd);
        memcpy(est->temp_bias_sigma_nT_C, sd.temp_bias_nT_C, sizeof(est->temp_bias_sigma_nT_C));
        memcpy(est->temp_D_sigma_C, sd.temp_D_C, sizeof(est->temp_D_sigma_C));
        memcpy(est->aux_G_sigma_nT, sd.aux_G_nT, sizeof(est->aux_G_sigma_nT));
        /* determined: every sigma below MAGCAL_TERM_DETERMINED times the prior's */
        uint8_t det = 0u;
        for (int t = 0; t < N_TERMS; ++t) {
            if (batch->tidx[t] < 0) {
                continue;
            }
            int ok = 1;
            for (int i = 0; i < TERM_STATES; ++i) {
                const int j = batch->tidx[t] + i;
                magcal_real_t pv, psd;
                state_prior(batch, j, &pv, &psd);
                ok = ok && sig[j] < (magcal_real_t)MAGCAL_TERM_DETERMINED * psd;
            }
            if (ok) {
                det |= term_bit[t];
            }
        }
        est->determined = det;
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
    if (probe.model != batch->cfg.model || (HAVE_TERMS && probe.terms != batch->terms)) {
        return MAGCAL_ERR_ARG;
    }
    magcal_calibration_t cal;
    to_calibration(batch, batch->x, &cal);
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
     * outliers are skipped once the running filter is converged, and
     * before only if the reading test could not vouch for them (a spike
     * right after a duty change, which the test cannot judge, would pull
     * the whole warm start): the gate of a filter that has not converged
     * (or has gone astray on degenerate data) would select the samples
     * that agree with a wrong estimate. The duty history is kept either
     * way. Readings the
     * filter's reading test called spikes are not measurements of the
     * calibration either (the test is local: it needs no converged
     * estimate while the duties stay constant). With MAGCAL_LAG_AUTO the
     * batch takes the lag the filter uses. A stuck sensor's repeats are
     * not measurements either. */
    const int vouched = (r->flags & MAGCAL_FLAG_CONVERGED) == 0u && magcal_adapt_judged(&filt->ad);
    const int gated = st == MAGCAL_REJ_OUTLIER && batch->opt.skip_filter_outliers != 0u && !vouched;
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
    info->rho_terms = MAGCAL_R(1.0);
    for (int g = GROUP_TB; g <= GROUP_AUX; ++g) {
        if (batch->rho[g] < info->rho_terms) {
            info->rho_terms = batch->rho[g];
        }
    }
    info->last_step = batch->last_step;
    const uint8_t duties = (uint8_t)(bit8(0) | bit8(1) | bit8(2));
    info->k_dropped = (uint8_t)(batch->drop & duties);
    info->k_idle = (uint8_t)(batch->idle & batch->drop & duties);
    memcpy(info->duty_sd, batch->duty_sd, sizeof(info->duty_sd));
    for (int t = 0; t < N_TERMS; ++t) {
        const uint8_t c = bit8(term_chan[t]);
        if (batch->tidx[t] >= 0 && (batch->drop & c) != 0u) {
            info->terms_dropped |= term_bit[t];
            if ((batch->idle & c) != 0u) {
                info->terms_idle |= term_bit[t];
            }
        }
    }
    info->temp_sd_C = batch->in_sd[0];
    info->aux_sd[0] = batch->in_sd[1];
    info->aux_sd[1] = batch->in_sd[2];
    return MAGCAL_OK;
}

const char *magcal_batch_status_str(magcal_status_t status)
{
    return magcal_status_str(status);
}
