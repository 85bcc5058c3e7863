/* SPDX-License-Identifier: Apache-2.0 */
/* Fuzz harness of the filter: an arbitrary configuration (derived from the
 * fuzz bytes around magcal_config_default) and an arbitrary sequence of
 * calls (samples, resets, loads, apply), with the invariants of magcal.h
 * checked after every call. See docs/reliability.md. */
#include "fuzz_step.h"

#include <float.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "magcal/magcal.h"
#include "fuzz_real.h"
#include "fuzz_terms.h"

/* Longest call sequence of one input (operations, and filter steps within
 * them): bounds the time per input. */
#define FZ_MAX_OPS 1000
#define FZ_MAX_STEPS 1000
#define FZ_N_MAX MAGCAL_MAX_STATES
/* Every flag the header documents (its X-macro list), so a new flag needs no edit here. */
#define FZ_FLAG_BIT(f) | (f)
#define FZ_KNOWN_FLAGS (0u MAGCAL_FLAG_LIST(FZ_FLAG_BIT))
/* Magnitude beyond which an injected value is "extreme" for the tolerated
 * findings F1 and F5 (docs/reliability.md). */
#define FZ_HUGE 1e15
#define FZ_PI 3.14159265358979323846
/* Relative slack of the bound checks: the estimate goes through a
 * normalisation and back, in float for the f32 flavour. */
#define FZ_BOUND_SLACK 1e-4

/* Special values and scalings a mutated field may take. */
static double mutate_value(fz_reader_t *r, double v)
{
    const uint8_t kind = fz_u8(r);
    switch (kind % 16u) {
    case 0: return 0.0;
    case 1: return -v;
    case 2: return NAN;
    case 3: return INFINITY;
    case 4: return -INFINITY;
    case 5: return v * ldexp(1.0, (int)(int8_t)fz_u8(r) / 4);
    case 6: return fz_raw_double(r);
    case 7: return v + (double)(int8_t)fz_u8(r);
    case 8: return 1e-30;
    case 9: return 1e30;
    case 10: return 1.0;
    case 11: return -1.0;
    case 12: return DBL_MIN;
    case 13: return (double)FLT_MAX;
    default: return v * (1.0 + (double)(int8_t)fz_u8(r) / 64.0);
    }
}

/* One configuration field: kept (3 times in 4) or mutated. Returns 1 if mutated. */
static int fuzz_field(fz_reader_t *r, magcal_real_t *v)
{
    if (fz_u8(r) < 192u) {
        return 0;
    }
    *v = real_of(mutate_value(r, d_of(*v)));
    return 1;
}

typedef struct {
    magcal_config_t cfg;
    int mutated;        /* fields changed from the defaults, that matter */
    int mutated_ignored; /* K entries changed that the model lacks */
    fz_terms_t terms;   /* the terms, their truth (fuzz_terms.h) */
} fz_cfg_t;

/* Whether K entry (i, j) is part of the state of the model. */
static int k_used(magcal_model_t m, int i, int j)
{
    return (m == MAGCAL_MODEL_18) || (m == MAGCAL_MODEL_12 && i == j);
}

static void build_config(fz_reader_t *r, fz_cfg_t *fc)
{
    magcal_config_t *c = &fc->cfg;
    const uint8_t msel = fz_u8(r);
    magcal_model_t model = (msel < 85u) ? MAGCAL_MODEL_9 : (msel < 170u) ? MAGCAL_MODEL_12 : MAGCAL_MODEL_18;
    (void)magcal_config_default(c, model);
    fc->mutated = 0;
    fc->mutated_ignored = 0;
    if (msel >= 250u) {
        /* 0, 10, 17, 19, -9, 255: none is a model */
        static const int bad_models[6] = {0, 10, 17, 19, -9, 255};
        c->model = (magcal_model_t)bad_models[msel - 250u];
        fc->mutated++;
    }
    const uint8_t lag = fz_u8(r);
    c->duty_lag = (lag < 120u) ? 0u : (lag < 240u) ? 1u : lag;
    fc->mutated += (c->duty_lag > 1u);

    magcal_real_t *fields[] = {
        &c->field_norm_nT, &c->sensor_noise_nT[0], &c->sensor_noise_nT[1], &c->sensor_noise_nT[2],
        &c->ref_sigma_nT, &c->ref_sigma_rel, &c->bias_rw_nT_sqrt_s, &c->d_rw_sqrt_s,
        &c->k_rw_nT_sqrt_s, &c->gate_nis, &c->ukf_alpha, &c->ukf_beta, &c->ukf_kappa,
        &c->init_bias_nT[0], &c->init_bias_nT[1], &c->init_bias_nT[2],
        &c->init_D[0], &c->init_D[1], &c->init_D[2], &c->init_D[3], &c->init_D[4], &c->init_D[5],
        &c->init_bias_sigma_nT, &c->init_d_sigma, &c->init_k_sigma_nT,
        &c->max_bias_nT, &c->eig_min, &c->eig_max, &c->max_k_nT, &c->sensor_range_nT,
        &c->href_min_nT, &c->href_max_nT, &c->max_gap_s,
        &c->conv_bias_sigma_nT, &c->conv_d_sigma, &c->conv_k_sigma_nT, &c->divergence_inflation};
    static const char *const names[] = {
        "field_norm_nT", "sensor_noise_nT[0]", "sensor_noise_nT[1]", "sensor_noise_nT[2]",
        "ref_sigma_nT", "ref_sigma_rel", "bias_rw_nT_sqrt_s", "d_rw_sqrt_s",
        "k_rw_nT_sqrt_s", "gate_nis", "ukf_alpha", "ukf_beta", "ukf_kappa",
        "init_bias_nT[0]", "init_bias_nT[1]", "init_bias_nT[2]",
        "init_D[0]", "init_D[1]", "init_D[2]", "init_D[3]", "init_D[4]", "init_D[5]",
        "init_bias_sigma_nT", "init_d_sigma", "init_k_sigma_nT",
        "max_bias_nT", "eig_min", "eig_max", "max_k_nT", "sensor_range_nT",
        "href_min_nT", "href_max_nT", "max_gap_s",
        "conv_bias_sigma_nT", "conv_d_sigma", "conv_k_sigma_nT", "divergence_inflation"};
    const int verbose = getenv("FZ_VERBOSE") != NULL;
    if (verbose) {
        fprintf(stderr, "config: model %d lag %u\n", (int)c->model, (unsigned)c->duty_lag);
    }
    for (size_t i = 0; i < sizeof fields / sizeof fields[0]; ++i) {
        if (fuzz_field(r, fields[i])) {
            fc->mutated++;
            if (verbose) {
                fprintf(stderr, "config: %s = %.17g\n", names[i], d_of(*fields[i]));
            }
        }
    }
    /* The initial D and bias are usually small non-zero values, not only the defaults. */
    for (int i = 0; i < 3; ++i) {
        for (int j = 0; j < 3; ++j) {
            if (fuzz_field(r, &c->init_K_nT[i][j])) {
                if (verbose) {
                    fprintf(stderr, "config: init_K_nT[%d][%d] = %.17g\n", i, j, d_of(c->init_K_nT[i][j]));
                }
                if (k_used(c->model, i, j)) {
                    fc->mutated++;
                } else {
                    fc->mutated_ignored++;
                }
            }
        }
    }
    if (fz_u8(r) >= 192u) {
        c->conv_min_used = fz_u8(r);
    }
    const uint8_t dr = fz_u8(r);
    if (dr >= 192u) {
        c->divergence_rejects = (uint32_t)(dr - 192u) / 8u; /* 0 (invalid) .. 7 */
        fc->mutated += (c->divergence_rejects != 30u);
    }
    const uint8_t ic = fz_u8(r);
    if (ic >= 128u) {
        c->integrity_check = (ic >= 250u) ? ic : 0u;
    } else if (ic >= 100u) {
        /* the stuck-sensor run: off, 1 (invalid) or short runs the repeated samples reach */
        c->stuck_run = (uint32_t)(ic - 100u);
        fc->mutated += (c->stuck_run == 1u);
    }
    /* last, so that an input without terms keeps its meaning (fuzz_terms.h) */
    fc->mutated += fz_terms_config(r, c, &fc->terms, mutate_value);
    if (verbose && fc->terms.on) {
        fprintf(stderr, "config: terms 0x%x\n", (unsigned)c->aux.terms);
    }
}

static int bad_finite(double v)
{
    return !isfinite(v);
}

/* The documented domain of the configuration (magcal.h), checked in double
 * with the documented limits. Returns 1 if some documented rule is broken
 * (init must then refuse with a MAGCAL_ERR_CFG_* code). Only the simple,
 * unambiguous rules are mirrored; a config that passes may still be
 * refused (e.g. by the UKF weight or eigenvalue rules). */
static int documented_invalid(const magcal_config_t *c)
{
    const int m = (int)c->model;
    if (!(m == 9 || m == 12 || m == 18) || m > MAGCAL_MAX_STATES || c->duty_lag > 1u) {
        return 1;
    }
    const double norm = d_of(c->field_norm_nT);
    if (bad_finite(norm) || norm < 1000.0 || norm > 200000.0) {
        return 1;
    }
    for (int i = 0; i < 3; ++i) {
        const double s = d_of(c->sensor_noise_nT[i]);
        if (bad_finite(s) || !(s > 0.0) || s > 10000.0) {
            return 1;
        }
    }
    if (bad_finite(d_of(c->ref_sigma_nT)) || c->ref_sigma_nT < 0 || c->ref_sigma_nT > 10000 ||
        !(c->ref_sigma_rel >= 0) || !(c->ref_sigma_rel <= (magcal_real_t)0.1)) {
        return 1;
    }
    const magcal_real_t rw[3] = {c->bias_rw_nT_sqrt_s, c->d_rw_sqrt_s, c->k_rw_nT_sqrt_s};
    for (int i = 0; i < 3; ++i) {
        if (bad_finite(d_of(rw[i])) || rw[i] < 0) {
            return 1;
        }
    }
    if (bad_finite(d_of(c->gate_nis)) || c->gate_nis < 1) {
        return 1;
    }
    if (bad_finite(d_of(c->ukf_alpha)) || !(c->ukf_alpha > 0) || c->ukf_alpha > 2 ||
        bad_finite(d_of(c->ukf_beta)) || c->ukf_beta < 0 || bad_finite(d_of(c->ukf_kappa))) {
        return 1;
    }
    const magcal_real_t sig[6] = {c->init_bias_sigma_nT, c->init_d_sigma, c->init_k_sigma_nT,
                                  c->conv_bias_sigma_nT, c->conv_d_sigma, c->conv_k_sigma_nT};
    for (int i = 0; i < 6; ++i) {
        if (bad_finite(d_of(sig[i])) || !(sig[i] > 0)) {
            return 1;
        }
    }
    if (bad_finite(d_of(c->max_bias_nT)) || !(c->max_bias_nT > 0) || bad_finite(d_of(c->max_k_nT)) ||
        !(c->max_k_nT > 0) || bad_finite(d_of(c->eig_min)) || !(c->eig_min > 0) ||
        bad_finite(d_of(c->eig_max)) || !(c->eig_min < c->eig_max)) {
        return 1;
    }
    for (int i = 0; i < 3; ++i) {
        if (bad_finite(d_of(c->init_bias_nT[i])) || fabs(d_of(c->init_bias_nT[i])) > d_of(c->max_bias_nT)) {
            return 1;
        }
        for (int j = 0; j < 3; ++j) {
            const double k = d_of(c->init_K_nT[i][j]);
            if (k_used(c->model, i, j) && (bad_finite(k) || fabs(k) > d_of(c->max_k_nT))) {
                return 1;
            }
        }
    }
    for (int i = 0; i < 6; ++i) {
        if (bad_finite(d_of(c->init_D[i]))) {
            return 1;
        }
    }
    for (int i = 0; i < 3; ++i) {
        /* a diagonal element of I + D lies between its extreme eigenvalues */
        const double e = 1.0 + d_of(c->init_D[i]);
        if (e < d_of(c->eig_min) || e > d_of(c->eig_max)) {
            return 1;
        }
    }
    if (bad_finite(d_of(c->sensor_range_nT)) || !(c->sensor_range_nT > 0)) {
        return 1;
    }
    if (bad_finite(d_of(c->href_min_nT)) || bad_finite(d_of(c->href_max_nT)) || !(c->href_min_nT > 0) ||
        !(c->href_min_nT < c->href_max_nT)) {
        return 1;
    }
    if (bad_finite(d_of(c->max_gap_s)) || !(c->max_gap_s > 0)) {
        return 1;
    }
    if (c->divergence_rejects == 0u || bad_finite(d_of(c->divergence_inflation)) || c->divergence_inflation < 1) {
        return 1;
    }
    if (c->stuck_run == 1u || c->stuck_run > 100000u) {
        return 1;
    }
    /* the misalignment (MAGCAL_TERM_MISALIGN) is a valid selector of the
     * filter; its 3 states are not counted here (init may still refuse) */
    if ((c->aux.terms & ~(MAGCAL_TERMS_ALL | MAGCAL_TERM_MISALIGN)) != 0u ||
        m + fz_terms_states(c->aux.terms) > MAGCAL_MAX_STATES) {
        return 1;
    }
    return 0;
}

/* Known finding F1 (docs/reliability.md): init accepts sigmas and random
 * walks whose normalised squares overflow or underflow magcal_real_t, and
 * the covariance is then not finite or not positive definite from the
 * start. With FZ_TOLERATE=F1 in the environment such configurations are
 * skipped, so that a campaign can look past F1; CI runs strict. */
static int tolerate(const char *id)
{
    const char *t = getenv("FZ_TOLERATE");
    return t != NULL && strstr(t, id) != NULL;
}

static int square_bad(magcal_real_t s, magcal_real_t scale)
{
    const magcal_real_t v = s * scale;
    const magcal_real_t v2 = v * v;
    return !(v2 > 0) || !isfinite(d_of(v2)) || !isnormal(d_of(v2));
}

static int extreme_config(const magcal_config_t *c)
{
    const magcal_real_t inv = (magcal_real_t)1 / c->field_norm_nT;
    const magcal_real_t one = (magcal_real_t)1;
    int bad = square_bad(c->init_bias_sigma_nT, inv) || square_bad(c->init_d_sigma, one) ||
              square_bad(c->init_k_sigma_nT, inv) || square_bad(c->conv_bias_sigma_nT, inv) ||
              square_bad(c->conv_d_sigma, one) || square_bad(c->conv_k_sigma_nT, inv);
    for (int i = 0; i < 3; ++i) {
        bad |= square_bad(c->sensor_noise_nT[i], inv);
    }
    const magcal_real_t rw[3] = {c->bias_rw_nT_sqrt_s * inv, c->d_rw_sqrt_s, c->k_rw_nT_sqrt_s * inv};
    for (int i = 0; i < 3; ++i) {
        const magcal_real_t q = rw[i] * rw[i];
        bad |= !isfinite(d_of(q * c->max_gap_s)) || (q > 0 && !isnormal(d_of(q)));
    }
    return bad;
}

static int is_cfg_error(magcal_status_t st)
{
    return (int)st <= -10 && (int)st >= -39; /* documented range of MAGCAL_ERR_CFG_* */
}

static int is_rejection(magcal_status_t st)
{
    return (int)st <= (int)MAGCAL_REJ_B_NONFINITE && (int)st >= (int)MAGCAL_REJ_LAST;
}

static int status_named(magcal_status_t st)
{
    return strcmp(magcal_status_str(st), "MAGCAL_UNKNOWN") != 0;
}

/* The values of the estimate (not its sigmas, which a rejection may grow). */
typedef struct {
    magcal_real_t b[3];
    magcal_real_t d[6];
    magcal_real_t k[3][3];
    magcal_real_t cb[3], cd[3], g[2][3];
} fz_values_t;

static void values_of(const magcal_estimate_t *e, fz_values_t *v)
{
    memcpy(v->b, e->bias_nT, sizeof v->b);
    memcpy(v->d, e->D, sizeof v->d);
    memcpy(v->k, e->K_nT, sizeof v->k);
    memcpy(v->cb, e->temp_bias_nT_C, sizeof v->cb);
    memcpy(v->cd, e->temp_D_C, sizeof v->cd);
    memcpy(v->g, e->aux_G_nT, sizeof v->g);
}

typedef struct {
    magcal_filter_t filt;
    magcal_config_t cfg;
    fz_terms_t terms;
    int n;
    magcal_real_t cov[FZ_N_MAX * FZ_N_MAX];
    double covd[FZ_N_MAX * FZ_N_MAX];
    double work[FZ_N_MAX * FZ_N_MAX];
} fz_ctx_t;

/* One term value and its sigma: finite, the sigma not negative, within
 * the bound when the term is enabled, both zero when it is not. */
static int check_term(magcal_real_t v, magcal_real_t sg, int on, magcal_real_t bound, const char *what, int i,
                      const char *after, fz_fail_t *fail)
{
    if (!isfinite(d_of(v)) || !isfinite(d_of(sg)) || sg < 0) {
        return fz_fail(fail, "%s: %s[%d] = %g +/- %g", after, what, i, d_of(v), d_of(sg));
    }
    if (on ? fabs(d_of(v)) > d_of(bound) * (1.0 + FZ_BOUND_SLACK) : (v != 0 || sg != 0)) {
        return fz_fail(fail, "%s: %s[%d] = %g +/- %g (%s, bound %g)", after, what, i, d_of(v), d_of(sg),
                       on ? "enabled" : "not enabled", d_of(bound));
    }
    return 0;
}

static int check_terms(const magcal_estimate_t *e, const magcal_config_t *c, const char *after, fz_fail_t *fail)
{
    const unsigned t = c->aux.terms;
    const magcal_terms_config_t *a = &c->aux;
    for (int i = 0; i < 3; ++i) {
        if (check_term(e->temp_bias_nT_C[i], e->temp_bias_sigma_nT_C[i], (t & MAGCAL_TERM_TEMP_BIAS) != 0u,
                       a->max_temp_bias_nT_C, "temp_bias", i, after, fail) ||
            check_term(e->temp_D_C[i], e->temp_D_sigma_C[i], (t & MAGCAL_TERM_TEMP_SCALE) != 0u, a->max_temp_D_C,
                       "temp_D", i, after, fail) ||
            check_term(e->aux_G_nT[0][i], e->aux_G_sigma_nT[0][i], (t & MAGCAL_TERM_AUX1) != 0u, a->max_aux_G_nT,
                       "aux_G1", i, after, fail) ||
            check_term(e->aux_G_nT[1][i], e->aux_G_sigma_nT[1][i], (t & MAGCAL_TERM_AUX2) != 0u, a->max_aux_G_nT,
                       "aux_G2", i, after, fail)) {
            return 1;
        }
    }
    return 0;
}

/* Invariants that hold after every call on an initialised filter. */
static int check_state(fz_ctx_t *x, const char *after, fz_fail_t *fail)
{
    magcal_estimate_t e;
    magcal_status_t st = magcal_get_estimate(&x->filt, &e);
    if (st != MAGCAL_OK) {
        return fz_fail(fail, "%s: get_estimate returned %d", after, (int)st);
    }
    if (e.model != x->cfg.model || e.converged > 1u || e.terms != x->cfg.aux.terms ||
        (e.determined & ~e.terms) != 0u) {
        return fz_fail(fail, "%s: estimate model %d converged %u terms 0x%x determined 0x%x", after, (int)e.model,
                       (unsigned)e.converged, (unsigned)e.terms, (unsigned)e.determined);
    }
    if (check_terms(&e, &x->cfg, after, fail)) {
        return 1;
    }
    const magcal_real_t *vals = &e.bias_nT[0];
    for (int i = 0; i < 3; ++i) {
        if (!isfinite(d_of(e.bias_nT[i])) || !isfinite(d_of(e.bias_sigma_nT[i])) || e.bias_sigma_nT[i] < 0) {
            return fz_fail(fail, "%s: bias[%d] = %g +/- %g", after, i, d_of(e.bias_nT[i]), d_of(e.bias_sigma_nT[i]));
        }
        if (fabs(d_of(vals[i])) > d_of(x->cfg.max_bias_nT) * (1.0 + FZ_BOUND_SLACK)) {
            return fz_fail(fail, "%s: bias[%d] = %g beyond max_bias_nT %g", after, i, d_of(vals[i]),
                           d_of(x->cfg.max_bias_nT));
        }
        for (int j = 0; j < 3; ++j) {
            if (!isfinite(d_of(e.K_nT[i][j])) || !isfinite(d_of(e.K_sigma_nT[i][j])) || e.K_sigma_nT[i][j] < 0) {
                return fz_fail(fail, "%s: K[%d][%d] = %g +/- %g", after, i, j, d_of(e.K_nT[i][j]),
                               d_of(e.K_sigma_nT[i][j]));
            }
            if (fabs(d_of(e.K_nT[i][j])) > d_of(x->cfg.max_k_nT) * (1.0 + FZ_BOUND_SLACK)) {
                return fz_fail(fail, "%s: K[%d][%d] = %g beyond max_k_nT", after, i, j, d_of(e.K_nT[i][j]));
            }
            if (!k_used(x->cfg.model, i, j) && (e.K_nT[i][j] != 0 || e.K_sigma_nT[i][j] != 0)) {
                return fz_fail(fail, "%s: K[%d][%d] non-zero outside the model", after, i, j);
            }
        }
    }
    for (int i = 0; i < 6; ++i) {
        if (!isfinite(d_of(e.D[i])) || !isfinite(d_of(e.D_sigma[i])) || e.D_sigma[i] < 0) {
            return fz_fail(fail, "%s: D[%d] = %g +/- %g", after, i, d_of(e.D[i]), d_of(e.D_sigma[i]));
        }
    }
    /* Eigenvalues of I + D within [eig_min, eig_max] (Sylvester on the
     * shifted matrices, with slack). */
    {
        const double lo = d_of(x->cfg.eig_min) * (1.0 - FZ_BOUND_SLACK);
        const double hi = d_of(x->cfg.eig_max) * (1.0 + FZ_BOUND_SLACK);
        for (int pass = 0; pass < 2; ++pass) {
            const double sg = pass == 0 ? 1.0 : -1.0;
            const double sh = pass == 0 ? (1.0 - lo) : (1.0 - hi);
            double m[9] = {sg * (sh + d_of(e.D[0])), sg * d_of(e.D[3]), sg * d_of(e.D[4]),
                           sg * d_of(e.D[3]), sg * (sh + d_of(e.D[1])), sg * d_of(e.D[5]),
                           sg * d_of(e.D[4]), sg * d_of(e.D[5]), sg * (sh + d_of(e.D[2]))};
            double w[9];
            if (fz_cholesky_pd(m, 3, w) != 0) {
                return fz_fail(fail, "%s: I + D = [%g %g %g; . %g %g; . . %g] has an eigenvalue outside [%g, %g]",
                               after, 1.0 + d_of(e.D[0]), d_of(e.D[3]), d_of(e.D[4]), 1.0 + d_of(e.D[1]),
                               d_of(e.D[5]), 1.0 + d_of(e.D[2]), lo, hi);
            }
        }
    }

    const int n = x->n;
    st = magcal_get_covariance(&x->filt, x->cov, (uint32_t)(n * n));
    if (st != MAGCAL_OK) {
        return fz_fail(fail, "%s: get_covariance returned %d", after, (int)st);
    }
    for (int i = 0; i < n; ++i) {
        for (int j = 0; j < n; ++j) {
            if (memcmp(&x->cov[i * n + j], &x->cov[j * n + i], sizeof x->cov[0]) != 0) {
                return fz_fail(fail, "%s: covariance not symmetric at (%d, %d)", after, i, j);
            }
            x->covd[i * n + j] = d_of(x->cov[i * n + j]);
        }
    }
    const int bad = fz_cholesky_pd(x->covd, n, x->work);
    if (bad != 0) {
        return fz_fail(fail, "%s: covariance not positive definite (pivot %d; P[%d][%d] = %g)", after, bad,
                       bad - 1, bad - 1, x->covd[(bad - 1) * n + (bad - 1)]);
    }
    return 0;
}

/* Truth used to synthesise plausible samples: B = (I - D) (H + b + K u). */
typedef struct {
    double b[3];
    double d[6];
    double k[3][3];
    int64_t t_us;
} fz_truth_t;

static void plausible_sample(fz_reader_t *r, const fz_truth_t *tr, const fz_terms_t *terms, magcal_sample_t *s)
{
    const double lon = fz_unit(r, -FZ_PI, FZ_PI);
    const double z = fz_unit(r, -1.0, 1.0);
    const double h = 15000.0 + 45000.0 * (double)fz_u8(r) / 255.0;
    const double rho = sqrt(1.0 - z * z);
    const double hv[3] = {h * rho * cos(lon), h * rho * sin(lon), h * z};
    double u[3];
    for (int i = 0; i < 3; ++i) {
        u[i] = (double)(int8_t)fz_u8(r) / 127.0;
        if (u[i] < -1.0) {
            u[i] = -1.0;
        }
    }
    double y[3];
    for (int i = 0; i < 3; ++i) {
        y[i] = hv[i] + tr->b[i] + tr->k[i][0] * u[0] + tr->k[i][1] * u[1] + tr->k[i][2] * u[2] +
               (double)(int8_t)fz_u8(r);
    }
    double tf[3];
    fz_terms_inputs(r, terms, s, tf);
    for (int i = 0; i < 3; ++i) {
        y[i] += tf[i];
    }
    const double *d = tr->d;
    const double raw[3] = {y[0] - (d[0] * y[0] + d[3] * y[1] + d[4] * y[2]),
                           y[1] - (d[3] * y[0] + d[1] * y[1] + d[5] * y[2]),
                           y[2] - (d[4] * y[0] + d[5] * y[1] + d[2] * y[2])};
    for (int i = 0; i < 3; ++i) {
        s->b_nT[i] = real_of(raw[i]);
        s->duty[i] = real_of(u[i]);
    }
    s->href_nT = real_of(h);
    s->href_sigma_nT = 0;
}

/* t + d without overflow (saturated at the int64 limits). */
static int64_t add_time(int64_t t, int64_t d)
{
    if (d > 0 && t > INT64_MAX - d) {
        return INT64_MAX;
    }
    if (d < 0 && t < INT64_MIN - d) {
        return INT64_MIN;
    }
    return t + d;
}

/* Time of the next sample. */
static int64_t next_time(fz_reader_t *r, int64_t t)
{
    const uint8_t c = fz_u8(r);
    if (c < 200u) {
        return add_time(t, 100000 * (int64_t)(c + 1u)); /* 0.1 .. 20 s */
    }
    if (c < 215u) {
        return add_time(t, -(int64_t)(c - 200u)); /* repeated or going back */
    }
    if (c < 225u) {
        return add_time(t, (int64_t)fz_u16(r) * 1000000 * 3600); /* up to 7.5 years */
    }
    if (c < 235u) {
        return add_time(t, 1); /* one microsecond */
    }
    if (c < 245u) {
        return (fz_u8(r) & 1u) ? INT64_MAX - (int64_t)fz_u8(r) : INT64_MIN + (int64_t)fz_u8(r);
    }
    /* any int64 */
    const uint64_t u = fz_u64(r);
    int64_t v;
    memcpy(&v, &u, sizeof v);
    return v;
}

static void corrupt_sample(fz_reader_t *r, const fz_terms_t *terms, magcal_sample_t *s)
{
    const uint8_t what = fz_u8(r);
    magcal_real_t *slot;
    /* with terms, one corruption in eight is a term input's */
    const unsigned kind = (terms->on && what % 8u == 7u) ? 8u : what % 8u;
    switch (kind) {
    case 0: slot = &s->b_nT[what / 8u % 3u]; break;
    case 1: slot = &s->duty[what / 8u % 3u]; break;
    case 2: slot = &s->href_nT; break;
    case 3: slot = &s->href_sigma_nT; break;
    case 4: slot = &s->b_nT[0]; s->b_nT[1] = 0; s->b_nT[2] = 0; break;
    case 8: slot = (what / 8u % 3u == 0u) ? &s->temp_C : &s->aux[what / 8u % 3u - 1u]; break;
    default: slot = &s->b_nT[what % 3u]; break;
    }
    *slot = real_of(mutate_value(r, d_of(*slot)));
}

/* Compare two filters' estimate values and covariance, bit for bit. */
static int unchanged(fz_ctx_t *x, const fz_values_t *before, const magcal_real_t *cov_before, const char *what,
                     magcal_status_t st, fz_fail_t *fail)
{
    magcal_estimate_t e;
    fz_values_t now;
    (void)magcal_get_estimate(&x->filt, &e);
    values_of(&e, &now);
    if (memcmp(&now, before, sizeof now) != 0) {
        return fz_fail(fail, "%s returned %s but changed the estimate", what, magcal_status_str(st));
    }
    if (cov_before != NULL) {
        (void)magcal_get_covariance(&x->filt, x->cov, (uint32_t)(x->n * x->n));
        if (memcmp(x->cov, cov_before, (size_t)(x->n * x->n) * sizeof x->cov[0]) != 0) {
            return fz_fail(fail, "%s returned %s but changed the covariance", what, magcal_status_str(st));
        }
    }
    return 0;
}

static int do_step(fz_ctx_t *x, const magcal_sample_t *s, fz_fail_t *fail)
{
    magcal_estimate_t e;
    fz_values_t before;
    magcal_counters_t c0, c1;
    (void)magcal_get_estimate(&x->filt, &e);
    values_of(&e, &before);
    (void)magcal_get_counters(&x->filt, &c0);

    magcal_result_t res;
    memset(&res, 0xA5, sizeof res);
    const magcal_status_t st = magcal_step(&x->filt, s, &res);
    if (!(st == MAGCAL_OK || is_rejection(st)) || !status_named(st)) {
        return fz_fail(fail, "step returned %d (%s), not OK or a MAGCAL_REJ_* code", (int)st, magcal_status_str(st));
    }
    if (res.status != st) {
        return fz_fail(fail, "step returned %d but result.status is %d", (int)st, (int)res.status);
    }
    if ((res.flags & ~FZ_KNOWN_FLAGS) != 0u) {
        return fz_fail(fail, "result.flags 0x%x has undocumented bits", (unsigned)res.flags);
    }
    if ((res.flags & MAGCAL_FLAG_SEU_RECOVERED) != 0u) {
        return fz_fail(fail, "%s: SEU_RECOVERED without any memory upset (false detection)", magcal_status_str(st));
    }
    if ((res.flags & MAGCAL_FLAG_CAL_VALID) != 0u) {
        for (int i = 0; i < 3; ++i) {
            if (!isfinite(d_of(res.b_cal_nT[i]))) {
                return fz_fail(fail, "%s with CAL_VALID but b_cal[%d] = %g", magcal_status_str(st), i,
                               d_of(res.b_cal_nT[i]));
            }
        }
        if (!isfinite(d_of(res.residual_nT))) {
            return fz_fail(fail, "%s with CAL_VALID but residual %g", magcal_status_str(st), d_of(res.residual_nT));
        }
    }
    if (!isfinite(d_of(res.nis)) || res.nis < 0 || !isfinite(d_of(res.innovation_nT))) {
        return fz_fail(fail, "%s: nis %g innovation %g", magcal_status_str(st), d_of(res.nis),
                       d_of(res.innovation_nT));
    }
    if (st == MAGCAL_OK && !(res.nis <= x->cfg.gate_nis)) {
        return fz_fail(fail, "sample used with nis %g above the gate %g", d_of(res.nis), d_of(x->cfg.gate_nis));
    }
    if ((res.flags & MAGCAL_FLAG_BIAS_MOVED) != 0u) {
        /* a rejection's documented exception: the jump handling moved the
         * bias, and nothing else */
        magcal_estimate_t e1;
        (void)magcal_get_estimate(&x->filt, &e1);
        memcpy(before.b, e1.bias_nT, sizeof before.b);
    }
    if (st != MAGCAL_OK && unchanged(x, &before, NULL, "step", st, fail)) {
        return 1;
    }
    (void)magcal_get_counters(&x->filt, &c1);
    uint32_t sum = c1.used;
    for (int i = 0; i < MAGCAL_REJECT_COUNT; ++i) {
        sum += c1.rejected[i];
    }
    if (c1.recoveries != 0u) {
        return fz_fail(fail, "%u recoveries without any memory upset", (unsigned)c1.recoveries);
    }
    if (c1.samples != c0.samples + 1u || sum != c1.samples) {
        return fz_fail(fail, "counters: samples %u -> %u, used + rejected = %u", (unsigned)c0.samples,
                       (unsigned)c1.samples, (unsigned)sum);
    }
    const int idx = magcal_reject_index(st);
    if ((st == MAGCAL_OK && c1.used != c0.used + 1u) || (st != MAGCAL_OK && (idx < 0 || c1.rejected[idx] != c0.rejected[idx] + 1u))) {
        return fz_fail(fail, "counters: %s not counted", magcal_status_str(st));
    }
    return check_state(x, magcal_status_str(st), fail);
}

static void calibration_from(fz_reader_t *r, const fz_ctx_t *x, magcal_calibration_t *cal)
{
    magcal_estimate_t e;
    (void)magcal_get_estimate(&x->filt, &e);
    memcpy(cal->bias_nT, e.bias_nT, sizeof cal->bias_nT);
    memcpy(cal->D, e.D, sizeof cal->D);
    memcpy(cal->K_nT, e.K_nT, sizeof cal->K_nT);
    memcpy(cal->temp_bias_nT_C, e.temp_bias_nT_C, sizeof cal->temp_bias_nT_C);
    memcpy(cal->temp_D_C, e.temp_D_C, sizeof cal->temp_D_C);
    memcpy(cal->aux_G_nT, e.aux_G_nT, sizeof cal->aux_G_nT);
    if (x->terms.on && fz_u8(r) >= 128u) {
        /* one term value of the 12 replaced */
        const uint8_t at = (uint8_t)(fz_u8(r) % 12u);
        magcal_real_t *slot = (at < 3u)   ? &cal->temp_bias_nT_C[at]
                              : (at < 6u) ? &cal->temp_D_C[at - 3u]
                                          : &cal->aux_G_nT[(at - 6u) / 3u][(at - 6u) % 3u];
        *slot = real_of(mutate_value(r, d_of(*slot)));
    }
    for (int i = 0; i < 3; ++i) {
        cal->bias_nT[i] = real_of((double)(int8_t)fz_u8(r) * 100.0);
    }
    for (int i = 0; i < 6; ++i) {
        cal->D[i] = real_of((double)(int8_t)fz_u8(r) * 1e-3);
    }
    if (fz_u8(r) >= 128u) {
        magcal_real_t *all = &cal->bias_nT[0];
        magcal_real_t *slot = (fz_u8(r) & 1u) ? &cal->K_nT[fz_u8(r) % 3u][fz_u8(r) % 3u] : &all[fz_u8(r) % 9u];
        *slot = real_of(mutate_value(r, d_of(*slot)));
    }
}

static int do_load(fz_ctx_t *x, fz_reader_t *r, fz_fail_t *fail)
{
    magcal_calibration_t cal;
    calibration_from(r, x, &cal);
    magcal_real_t sig[3] = {(magcal_real_t)100, (magcal_real_t)0.01, (magcal_real_t)100};
    if (fz_u8(r) >= 200u) {
        const uint8_t i = (uint8_t)(fz_u8(r) % 3u);
        sig[i] = real_of(mutate_value(r, d_of(sig[i])));
    }
    magcal_estimate_t e;
    fz_values_t before;
    magcal_real_t cov_before[FZ_N_MAX * FZ_N_MAX];
    (void)magcal_get_estimate(&x->filt, &e);
    values_of(&e, &before);
    (void)magcal_get_covariance(&x->filt, cov_before, (uint32_t)(x->n * x->n));
    if (getenv("FZ_VERBOSE") != NULL) {
        fprintf(stderr, "load: sigmas %.17g %.17g %.17g\n", d_of(sig[0]), d_of(sig[1]), d_of(sig[2]));
    }
    const magcal_real_t inv = (magcal_real_t)1 / x->cfg.field_norm_nT;
    const int extreme = square_bad(sig[0], inv) || square_bad(sig[1], (magcal_real_t)1) || square_bad(sig[2], inv);
    const magcal_status_t st = magcal_load(&x->filt, &cal, sig[0], sig[1], sig[2]);
    if (st != MAGCAL_OK && st != MAGCAL_ERR_LOAD_VALUE && st != MAGCAL_ERR_LOAD_SIGMA) {
        return fz_fail(fail, "load returned %d", (int)st);
    }
    if (st != MAGCAL_OK) {
        return unchanged(x, &before, cov_before, "load", st, fail);
    }
    if (extreme && tolerate("F1")) {
        return -1; /* known finding F1: stop this input */
    }
    return check_state(x, "load", fail);
}

/* A typical sigma of state i in physical units: nT (bias, K), 1e-3 (D),
 * then the terms: nT/C (c_b), 1e-4 / C (c_D), nT per unit (G). */
static double cov_scale(const fz_ctx_t *x, int i)
{
    if (i < (int)x->cfg.model) {
        return (i >= 3 && i < 9) ? 1e-3 : 100.0;
    }
    static const double term_scale[FZ_TERMS_KINDS] = {10.0, 1e-4, 100.0, 100.0};
    const int k = fz_terms_kind_of(x->cfg.aux.terms, (int)x->cfg.model, i);
    return (k >= 0) ? term_scale[k] : 100.0;
}

static int do_load_covariance(fz_ctx_t *x, fz_reader_t *r, fz_fail_t *fail)
{
    magcal_calibration_t cal;
    calibration_from(r, x, &cal);
    const int n = x->n;
    magcal_real_t cov[FZ_N_MAX * FZ_N_MAX];
    /* Diagonally dominant (so positive definite) unless mutated below. */
    for (int i = 0; i < n; ++i) {
        const double scale = cov_scale(x, i);
        for (int j = 0; j <= i; ++j) {
            double v;
            if (i == j) {
                v = scale * scale * (1.0 + (double)fz_u8(r));
            } else {
                const double sj = cov_scale(x, j);
                v = scale * sj * (double)(int8_t)fz_u8(r) / (128.0 * (double)n);
            }
            cov[i * n + j] = real_of(v);
            cov[j * n + i] = real_of(v);
        }
    }
    int extreme = 0;
    if (fz_u8(r) >= 128u) {
        const int i = fz_u8(r) % n;
        const int j = fz_u8(r) % n;
        cov[i * n + j] = real_of(mutate_value(r, d_of(cov[i * n + j])));
        extreme = fabs(d_of(cov[i * n + j])) > FZ_HUGE;
    }
    magcal_estimate_t e;
    fz_values_t before;
    magcal_real_t cov_before[FZ_N_MAX * FZ_N_MAX];
    (void)magcal_get_estimate(&x->filt, &e);
    values_of(&e, &before);
    (void)magcal_get_covariance(&x->filt, cov_before, (uint32_t)(n * n));
    const uint32_t len = (fz_u8(r) >= 250u) ? (uint32_t)(n * n - 1) : (uint32_t)(n * n);
    const magcal_status_t st = magcal_load_covariance(&x->filt, &cal, cov, len);
    if (st != MAGCAL_OK && st != MAGCAL_ERR_LOAD_VALUE && st != MAGCAL_ERR_LOAD_SIGMA && st != MAGCAL_ERR_ARG) {
        return fz_fail(fail, "load_covariance returned %d", (int)st);
    }
    if (len < (uint32_t)(n * n) && st != MAGCAL_ERR_ARG) {
        return fz_fail(fail, "load_covariance with cov_len %u < n*n returned %d", (unsigned)len, (int)st);
    }
    if (st != MAGCAL_OK) {
        return unchanged(x, &before, cov_before, "load_covariance", st, fail);
    }
    if (extreme && tolerate("F1")) {
        return -1; /* known finding F1: stop this input */
    }
    return check_state(x, "load_covariance", fail);
}

static int do_apply(fz_ctx_t *x, fz_reader_t *r, fz_fail_t *fail)
{
    magcal_real_t b[3], u[3], out[3] = {(magcal_real_t)7, (magcal_real_t)7, (magcal_real_t)7};
    for (int i = 0; i < 3; ++i) {
        b[i] = real_of((double)(int16_t)fz_u16(r) * 2.0);
        u[i] = real_of((double)(int8_t)fz_u8(r) / 128.0);
    }
    if (fz_u8(r) >= 200u) {
        magcal_real_t *slot = (fz_u8(r) & 1u) ? &b[fz_u8(r) % 3u] : &u[fz_u8(r) % 3u];
        *slot = real_of(mutate_value(r, d_of(*slot)));
    }
    int finite = 1;
    for (int i = 0; i < 3; ++i) {
        finite &= isfinite(d_of(b[i])) && isfinite(d_of(u[i]));
    }
    const int null_duty = (fz_u8(r) & 1u) != 0u;
    int huge_in = 0;
    for (int i = 0; i < 3; ++i) {
        huge_in |= fabs(d_of(b[i])) > FZ_HUGE || fabs(d_of(u[i])) > FZ_HUGE;
    }
    /* with terms, apply_aux with term inputs from the bytes (NaN possible);
     * only the enabled terms' inputs are read */
    const int with_aux = x->terms.on && (fz_u8(r) & 1u) != 0u;
    magcal_real_t temp = (magcal_real_t)NAN, aux[2] = {(magcal_real_t)NAN, (magcal_real_t)NAN};
    int aux_used_finite = 1;
    const int null_aux = with_aux && (fz_u8(r) % 8u) == 0u;
    if (with_aux) {
        temp = real_of(fz_terms_input_of(fz_u8(r), 20.0, FZ_TERMS_TEMP_STEP_C));
        for (int j = 0; j < 2; ++j) {
            aux[j] = real_of(fz_terms_input_of(fz_u8(r), 0.0, FZ_TERMS_AUX_STEP));
        }
        const unsigned t = x->cfg.aux.terms;
        aux_used_finite = (!(t & (MAGCAL_TERM_TEMP_BIAS | MAGCAL_TERM_TEMP_SCALE)) || isfinite(d_of(temp))) &&
                          (null_aux || ((!(t & MAGCAL_TERM_AUX1) || isfinite(d_of(aux[0]))) &&
                                        (!(t & MAGCAL_TERM_AUX2) || isfinite(d_of(aux[1])))));
    }
    const magcal_status_t st = with_aux ? magcal_apply_aux(&x->filt, b, null_duty ? NULL : u, temp,
                                                           null_aux ? NULL : aux, out)
                                        : magcal_apply(&x->filt, b, null_duty ? NULL : u, out);
    const int finite_used =
        (null_duty ? (isfinite(d_of(b[0])) && isfinite(d_of(b[1])) && isfinite(d_of(b[2]))) : finite) &&
        aux_used_finite;
    /* Documented: MAGCAL_ERR_ARG if an input or the result is not finite. A
     * result can only overflow for inputs far beyond any field (FZ_HUGE). */
    const int arg_ok = !finite_used || huge_in;
    if (!(st == MAGCAL_OK || (st == MAGCAL_ERR_ARG && arg_ok))) {
        return fz_fail(fail, "apply returned %d with %s input", (int)st, finite_used ? "finite" : "non-finite");
    }
    if (!finite_used && st == MAGCAL_OK) {
        return fz_fail(fail, "apply accepted a non-finite input");
    }
    for (int i = 0; i < 3; ++i) {
        if (st == MAGCAL_OK && !isfinite(d_of(out[i])) && !(huge_in && tolerate("F5"))) {
            return fz_fail(fail, "apply gave b_cal[%d] = %g", i, d_of(out[i]));
        }
        if (st != MAGCAL_OK && out[i] != (magcal_real_t)7) {
            return fz_fail(fail, "apply returned %d but wrote b_cal", (int)st);
        }
    }
    return 0;
}

/* magcal_check on a filter no upset touched: intact, nothing recovered. */
static int do_check(fz_ctx_t *x, fz_fail_t *fail)
{
    uint8_t recovered = 7u;
    const magcal_status_t st = magcal_check(&x->filt, &recovered);
    if (st != MAGCAL_OK || recovered != 0u) {
        return fz_fail(fail, "check on an intact filter returned %s, recovered %u", magcal_status_str(st),
                       (unsigned)recovered);
    }
    return 0;
}

/* CRC-32 (IEEE 802.3, reflected), as documented for the magcal_save buffer. */
static uint32_t fz_crc32(const uint8_t *p, size_t len)
{
    uint32_t crc = 0xFFFFFFFFu;
    for (size_t i = 0; i < len; ++i) {
        crc ^= p[i];
        for (int b = 0; b < 8; ++b) {
            crc = (crc >> 1) ^ (0xEDB88320u & (0u - (crc & 1u)));
        }
    }
    return ~crc;
}

#define FZ_PERSIST_HEADER 16u
#define FZ_PERSIST_MAX 4096u

/* magcal_save, then magcal_restore of the buffer: as saved (must restore
 * the same estimate and covariance), with one byte changed or truncated
 * (must be refused, filter unchanged), or with fuzzed payload values and a
 * recomputed CRC (the value checks: refused, or the invariants hold). */
static int do_persist(fz_ctx_t *x, fz_reader_t *r, fz_fail_t *fail)
{
    static uint8_t buf[FZ_PERSIST_MAX];
    const uint32_t size = magcal_save_size(&x->filt);
    if (size <= FZ_PERSIST_HEADER + 4u || size > FZ_PERSIST_MAX) {
        return fz_fail(fail, "save_size %u", (unsigned)size);
    }
    uint32_t written = 0u;
    magcal_status_t st = magcal_save(&x->filt, buf, size - 1u, &written);
    if (st != MAGCAL_ERR_PERSIST_SPACE) {
        return fz_fail(fail, "save into %u bytes of %u returned %s", (unsigned)(size - 1u), (unsigned)size,
                       magcal_status_str(st));
    }
    st = magcal_save(&x->filt, buf, size, &written);
    if (st != MAGCAL_OK || written != size) {
        return fz_fail(fail, "save returned %s, %u bytes of %u", magcal_status_str(st), (unsigned)written,
                       (unsigned)size);
    }
    magcal_estimate_t e;
    fz_values_t before;
    magcal_real_t cov_before[FZ_N_MAX * FZ_N_MAX];
    (void)magcal_get_estimate(&x->filt, &e);
    values_of(&e, &before);
    (void)magcal_get_covariance(&x->filt, cov_before, (uint32_t)(x->n * x->n));

    const uint8_t how = fz_u8(r);
    uint32_t len = size;
    int must_fail = 0;
    int crafted = 0;
    if (how < 64u) {
        /* as saved */
    } else if (how < 128u) {
        const uint32_t at = fz_u16(r) % size;
        const uint8_t flip = (uint8_t)(fz_u8(r) | 1u);
        buf[at] ^= flip;
        must_fail = 1;
    } else if (how < 160u) {
        len = fz_u16(r) % size;
        must_fail = 1;
    } else {
        /* fuzzed values in the payload, CRC made valid again */
        const uint32_t body = size - 4u;
        const int count = 1 + fz_u8(r) % 4;
        int extreme = 0;
        for (int k = 0; k < count; ++k) {
            const uint32_t nval = (body - FZ_PERSIST_HEADER - 4u) / (uint32_t)sizeof(magcal_real_t);
            const uint32_t at = FZ_PERSIST_HEADER + (fz_u16(r) % nval) * (uint32_t)sizeof(magcal_real_t);
            magcal_real_t v;
            memcpy(&v, &buf[at], sizeof v);
            v = real_of(mutate_value(r, d_of(v)));
            extreme |= fabs(d_of(v)) > FZ_HUGE;
            memcpy(&buf[at], &v, sizeof v);
        }
        if (extreme && tolerate("F1")) {
            return -1; /* known finding F1: stop this input */
        }
        const uint32_t crc = fz_crc32(buf, body);
        memcpy(&buf[body], &crc, sizeof crc);
        crafted = 1;
    }
    st = magcal_restore(&x->filt, buf, len);
    const int persist_err = (int)st <= -70 && (int)st >= -79 && status_named(st);
    if (st != MAGCAL_OK && !persist_err) {
        return fz_fail(fail, "restore returned %d (%s)", (int)st, magcal_status_str(st));
    }
    if (must_fail && st == MAGCAL_OK) {
        return fz_fail(fail, "restore accepted a %s buffer", how < 128u ? "corrupted" : "truncated");
    }
    if (!must_fail && !crafted && st != MAGCAL_OK) {
        return fz_fail(fail, "restore refused (%s) the buffer magcal_save wrote", magcal_status_str(st));
    }
    if (st != MAGCAL_OK) {
        return unchanged(x, &before, cov_before, "restore", st, fail);
    }
    if (!crafted && unchanged(x, &before, cov_before, "restore of the saved buffer", st, fail)) {
        return fz_fail(fail, "restore of the saved buffer did not give back the estimate and covariance");
    }
    return check_state(x, crafted ? "restore (crafted)" : "restore", fail);
}

static int do_reset(fz_ctx_t *x, fz_fail_t *fail)
{
    const magcal_status_t st = magcal_reset(&x->filt);
    magcal_counters_t c;
    (void)magcal_get_counters(&x->filt, &c);
    if (st != MAGCAL_OK || c.samples != 0u || c.used != 0u) {
        return fz_fail(fail, "reset returned %d, samples %u", (int)st, (unsigned)c.samples);
    }
    return check_state(x, "reset", fail);
}

int fz_step_run(const uint8_t *data, size_t size, fz_fail_t *fail)
{
    static fz_ctx_t ctx; /* large; one harness call at a time */
    fz_ctx_t *x = &ctx;
    fz_reader_t rd;
    fz_reader_t *r = &rd;
    fz_reader_init(r, data, size);
    memset(x, 0, sizeof *x);
    fail->msg[0] = '\0';

    fz_cfg_t fc;
    build_config(r, &fc);
    x->cfg = fc.cfg;
    x->terms = fc.terms;
    const int doc_bad = documented_invalid(&fc.cfg);
    magcal_status_t st = magcal_init(&x->filt, &fc.cfg);
    if (st != MAGCAL_OK && !is_cfg_error(st)) {
        return fz_fail(fail, "init returned %d (%s), not OK or a MAGCAL_ERR_CFG_* code", (int)st, magcal_status_str(st));
    }
    if (!status_named(st)) {
        return fz_fail(fail, "init returned the unnamed status %d", (int)st);
    }
    if (doc_bad && st == MAGCAL_OK) {
        return fz_fail(fail, "init accepted a configuration outside the documented domain");
    }
    if (fc.mutated == 0 && st != MAGCAL_OK && !tolerate("F2")) {
        return fz_fail(fail, "init refused (%s) a configuration that differs from the defaults only in %d K "
                       "entries the model lacks (documented as ignored)", magcal_status_str(st), fc.mutated_ignored);
    }
    if (st != MAGCAL_OK) {
        magcal_sample_t s;
        memset(&s, 0, sizeof s);
        magcal_estimate_t e;
        if (magcal_step(&x->filt, &s, NULL) != MAGCAL_ERR_NOT_INIT ||
            magcal_get_estimate(&x->filt, &e) != MAGCAL_ERR_NOT_INIT || magcal_reset(&x->filt) != MAGCAL_ERR_NOT_INIT) {
            return fz_fail(fail, "a filter whose init failed (%s) is usable", magcal_status_str(st));
        }
        return 0;
    }
    x->n = (int)fc.cfg.model + fz_terms_states(fc.cfg.aux.terms);
    if (tolerate("F1") && extreme_config(&fc.cfg)) {
        return 0;
    }
    if (check_state(x, "init", fail)) {
        return 1;
    }

    fz_truth_t tr;
    memset(&tr, 0, sizeof tr);
    for (int i = 0; i < 3; ++i) {
        tr.b[i] = (double)(int8_t)fz_u8(r) * 40.0;
        for (int j = 0; j < 3; ++j) {
            tr.k[i][j] = (double)(int8_t)fz_u8(r) * 10.0;
        }
    }
    for (int i = 0; i < 6; ++i) {
        tr.d[i] = (double)(int8_t)fz_u8(r) * 1e-4;
    }
    tr.t_us = (int64_t)(fz_u64(r) >> 20);

    int steps = 0;
    for (int op = 0; op < FZ_MAX_OPS && steps < FZ_MAX_STEPS && fz_left(r) > 0; ++op) {
        const uint8_t code = fz_u8(r);
        int bad = 0;
        ++steps;
        if (code < 200u) {
            magcal_sample_t s;
            tr.t_us = next_time(r, tr.t_us);
            s.t_us = tr.t_us;
            plausible_sample(r, &tr, &x->terms, &s);
            if (code >= 180u) {
                corrupt_sample(r, &x->terms, &s);
            }
            bad = do_step(x, &s, fail);
        } else if (code < 205u) {
            bad = do_reset(x, fail);
        } else if (code < 215u) {
            bad = do_load(x, r, fail);
        } else if (code < 225u) {
            bad = do_load_covariance(x, r, fail);
        } else if (code < 230u) {
            bad = do_apply(x, r, fail);
        } else if (code < 232u) {
            bad = do_check(x, fail);
        } else if (code < 235u) {
            bad = do_persist(x, r, fail);
        } else if (code < 245u) {
            /* every field raw */
            magcal_sample_t s;
            s.t_us = tr.t_us = next_time(r, tr.t_us);
            for (int i = 0; i < 3; ++i) {
                s.b_nT[i] = real_of(fz_raw_double(r));
                s.duty[i] = real_of(fz_raw_double(r));
            }
            s.href_nT = real_of(fz_raw_double(r));
            s.href_sigma_nT = real_of(fz_raw_double(r));
            s.temp_C = x->terms.on ? real_of(fz_raw_double(r)) : (magcal_real_t)NAN;
            for (int i = 0; i < 2; ++i) {
                s.aux[i] = x->terms.on ? real_of(fz_raw_double(r)) : (magcal_real_t)NAN;
            }
            bad = do_step(x, &s, fail);
        } else {
            /* a burst of identical plausible samples at a fast rate: drives
             * the covariance small (convergence, near-singular updates) */
            magcal_sample_t s;
            const int count = 1 + fz_u8(r) / 4;
            steps += count - 1;
            const int64_t dt = 1 + (int64_t)fz_u16(r);
            fz_reader_t again = *r;
            for (int k = 0; k < count && !bad; ++k) {
                *r = again;
                tr.t_us = add_time(tr.t_us, dt);
                s.t_us = tr.t_us;
                plausible_sample(r, &tr, &x->terms, &s);
                bad = do_step(x, &s, fail);
            }
        }
        if (bad < 0) {
            return 0;
        }
        if (bad) {
            char tmp[sizeof fail->msg];
            memcpy(tmp, fail->msg, sizeof tmp);
            const int w = snprintf(fail->msg, sizeof fail->msg, "op %d (code %u, model %d, lag %u): %s", op,
                                   (unsigned)code, x->n, (unsigned)fc.cfg.duty_lag, tmp);
            if (w < 0 || (size_t)w >= sizeof fail->msg) {
                fail->msg[sizeof fail->msg - 2] = '~'; /* truncated */
            }
            return 1;
        }
    }
    if (getenv("FZ_VERBOSE") != NULL) {
        magcal_counters_t c;
        magcal_estimate_t e;
        (void)magcal_get_counters(&x->filt, &c);
        (void)magcal_get_estimate(&x->filt, &e);
        fprintf(stderr, "run: %u samples, %u used, converged %u, bias %g %g %g\n", (unsigned)c.samples,
                (unsigned)c.used, (unsigned)e.converged, d_of(e.bias_nT[0]), d_of(e.bias_nT[1]), d_of(e.bias_nT[2]));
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
#include <stdlib.h>

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    fz_fail_t fail;
    if (fz_step_run(data, size, &fail) != 0) {
        fprintf(stderr, "fuzz_step invariant failed: %s\n", fail.msg);
        abort();
    }
    return 0;
}
#endif
