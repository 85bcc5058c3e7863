/* SPDX-License-Identifier: Apache-2.0 */
/* Integrity of the float filter object: what each checksum covers, the
 * checkpoints, the invariants of an estimate, and the upset check and
 * recovery (magcal_check, magcal_recover_config). The checksums and the
 * magic word themselves are src/magcal_integrity.c. */
#include <stddef.h>
#include <string.h>

#include "magcal_adapt_int.h"
#include "magcal_float.h"
#include "magcal_integrity.h"
#include "magcal_linalg.h"

#define MAGCAL_MAGIC 0x4D43414Cu /* "MCAL": the object went through magcal_init */
/* field_norm_nT times the stored 1 / field_norm_nT: a few rounding errors
 * from 1 for the same norm. */
#define NORM_MATCH_TOLERANCE MAGCAL_R(1e-5)

int magcal_filter_initialised(const magcal_filter_t *f)
{
    return magcal_magic_ok(f->magic, MAGCAL_MAGIC);
}

int magcal_filter_claim(magcal_filter_t *f)
{
    return magcal_magic_repair(&f->magic, MAGCAL_MAGIC);
}

void magcal_filter_mark(magcal_filter_t *f)
{
    f->magic = MAGCAL_MAGIC;
}

/* ------------------------------------------------------------------------
 * What each checksum covers
 * ------------------------------------------------------------------------ */

static void sum_cfg(const magcal_filter_t *f, uint32_t out[2])
{
    magcal_sum_block(out, &f->cfg, sizeof(f->cfg));
}

static void sum_derived(const magcal_filter_t *f, uint32_t out[2])
{
    magcal_sum_block(out, &f->k, sizeof(f->k));
}

/* The estimate: x[0..n), the lower triangle of P, the previous duty, the
 * self-check state (it decides the noise scale, the random walk and the
 * lag the next step uses) and, with terms, the held term inputs. p_block, if not NULL, is the sum of the
 * lower triangle of P alone (magcal_sum_value from {0, 0}, row by row),
 * made while the step wrote it. */
static void sum_state_with(const magcal_filter_t *f, const uint32_t *p_block, uint32_t out[2])
{
    const uint32_t n = f->k.n;
    magcal_sum_start(out);
    magcal_sum_add(out, f->e.x, (size_t)n * sizeof(f->e.x[0]));
    if (p_block != NULL) {
        const size_t words = (size_t)n * (size_t)(n + 1u) / 2u * (sizeof(f->e.P[0]) / sizeof(uint32_t));
        magcal_sum_join(out, p_block, words);
    } else {
        magcal_sum_add_lower(out, f->e.P, (size_t)n, sizeof(f->e.P[0]));
    }
    magcal_sum_add(out, f->e.prev_duty, sizeof(f->e.prev_duty));
    magcal_sum_add(out, &f->ad, sizeof(f->ad));
    if (magcal_has_terms(&f->k.lay)) {
        /* the held term inputs decide the next steps like the previous duty */
        magcal_sum_add(out, f->e.in_last, sizeof(f->e.in_last));
        magcal_sum_add(out, f->e.in_t_us, sizeof(f->e.in_t_us));
        magcal_sum_add(out, f->e.in_valid, sizeof(f->e.in_valid));
    }
}

static void sum_state(const magcal_filter_t *f, uint32_t out[2])
{
    sum_state_with(f, NULL, out);
}

static void sum_checkpoint(const magcal_filter_t *f, uint32_t out[2])
{
    magcal_sum_block(out, &f->checkpoint, sizeof(f->checkpoint));
}

int magcal_config_intact(const magcal_filter_t *f)
{
    uint32_t sum[2];
    sum_cfg(f, sum);
    return magcal_sum_equal(sum, f->sum_cfg);
}

/* The derived state count and layout are what every loop and index uses:
 * they must be the configured model and terms (checked before any block is
 * summed with them; the configuration itself was checked first). */
static int count_intact(const magcal_filter_t *f)
{
    const magcal_layout_t *l = &f->k.lay;
    const int fits = l->model == (uint8_t)f->cfg.model && l->terms == f->cfg.aux.terms && f->k.n == (uint32_t)l->n;
    /* with terms, their indices too (the step indexes with them); without,
     * n is the model (checked every step: kept cheap) */
    return fits && ((l->terms == 0u) ? l->n == l->model : magcal_layout_valid(l, MAGCAL_MAX_STATES));
}

/* The state count and layout are within the compiled arrays (checked
 * however the filter is configured: every accessor indexes with them). */
static int count_bounded(const magcal_filter_t *f)
{
    return magcal_layout_valid(&f->k.lay, MAGCAL_MAX_STATES) && f->k.n == (uint32_t)f->k.lay.n;
}

magcal_status_t magcal_filter_verify(const magcal_filter_t *f)
{
    if (!magcal_filter_initialised(f)) {
        return MAGCAL_ERR_NOT_INIT;
    }
    if (f->cfg.integrity_check == 0u) {
        return count_bounded(f) ? MAGCAL_OK : MAGCAL_ERR_CORRUPT_STATE;
    }
    if (!magcal_config_intact(f)) {
        return MAGCAL_ERR_CORRUPT_CONFIG;
    }
    uint32_t sum[2];
    sum_derived(f, sum);
    if (!magcal_sum_equal(sum, f->sum_derived) || !count_intact(f)) {
        return MAGCAL_ERR_CORRUPT_STATE;
    }
    sum_state(f, sum);
    return magcal_sum_equal(sum, f->sum_state) ? MAGCAL_OK : MAGCAL_ERR_CORRUPT_STATE;
}

magcal_status_t magcal_filter_prepare(magcal_filter_t *f)
{
    if (!magcal_filter_claim(f)) {
        return MAGCAL_ERR_NOT_INIT;
    }
    if (f->cfg.integrity_check == 0u) {
        return count_bounded(f) ? MAGCAL_OK : MAGCAL_ERR_CORRUPT_STATE;
    }
    return magcal_check(f, NULL);
}

uint8_t magcal_integrity_flag(uint8_t requested)
{
    return (requested != 0u) ? MAGCAL_INTEGRITY_ON : 0u;
}

magcal_status_t magcal_filter_open(magcal_filter_t *f)
{
    if (!magcal_filter_claim(f)) {
        return MAGCAL_ERR_NOT_INIT;
    }
    return magcal_config_intact(f) ? MAGCAL_OK : MAGCAL_ERR_CORRUPT_CONFIG;
}

void magcal_seal_config(magcal_filter_t *f)
{
    sum_cfg(f, f->sum_cfg);
}

void magcal_seal_derived(magcal_filter_t *f)
{
    sum_derived(f, f->sum_derived);
}

void magcal_seal_state(magcal_filter_t *f)
{
    sum_state(f, f->sum_state);
}

void magcal_seal_state_p(magcal_filter_t *f, const uint32_t p_block[2])
{
    sum_state_with(f, p_block, f->sum_state);
}

/* ------------------------------------------------------------------------
 * Checkpoints and the invariants of an estimate
 * ------------------------------------------------------------------------ */

/* The configuration copy and the derived constants match their checksums
 * (and the state count the configured model). */
static int constants_intact(const magcal_filter_t *f)
{
    uint32_t sum[2];
    sum_derived(f, sum);
    return magcal_config_intact(f) && magcal_sum_equal(sum, f->sum_derived) && count_intact(f);
}

/* The step verifies the configuration and the derived constants only every
 * MAGCAL_CONFIG_CHECK_INTERVAL samples, so they are verified here too: a
 * checkpoint is only ever made of steps that all ran with intact constants
 * (an upset persists until it is repaired), and recovery from a late
 * detection can return to it. If they fail, the previous checkpoint stays. */
void magcal_take_checkpoint(magcal_filter_t *f)
{
    if (!constants_intact(f)) {
        return;
    }
    const int n = (int)f->k.n;
    memset(&f->checkpoint, 0, sizeof(f->checkpoint));
    memcpy(f->checkpoint.x, f->e.x, (size_t)n * sizeof(f->e.x[0]));
    for (int i = 0; i < n; ++i) {
        f->checkpoint.var[i] = f->e.P[i * n + i];
    }
    sum_checkpoint(f, f->sum_checkpoint);
    f->track.have_checkpoint = 1u;
}

/* Finite and plausible state, positive finite variances. */
static int estimate_sane(const magcal_filter_t *f, const magcal_real_t *x, const magcal_real_t *var, int stride)
{
    const int n = (int)f->k.n;
    if (!magcal_state_plausible(&f->cfg, &f->k.lay, f->k.inv_norm, x)) {
        return 0;
    }
    for (int i = 0; i < n; ++i) {
        const magcal_real_t v = var[(size_t)i * (size_t)stride];
        if (!magcal_finite(v) || !(v > MAGCAL_R(0.0))) {
            return 0;
        }
    }
    return 1;
}

/* P_ij from the lower triangle. */
static magcal_real_t p_at(const magcal_filter_t *f, int i, int j)
{
    const int n = (int)f->k.n;
    return (i >= j) ? f->e.P[i * n + j] : f->e.P[j * n + i];
}

/* The held normalised input a'_j, 0 if none. */
static magcal_real_t held_aux(const magcal_filter_t *f, int j)
{
    return (f->e.in_valid[1 + j] != 0u) ? f->e.in_last[1 + j] * f->k.inv_aux_scale[j] : MAGCAL_R(0.0);
}

/* With terms, the variance of what the calibration applies at the inputs
 * in use (the held ones): for b_i, b_i + c_b,i tau + G1_i a'_1 + G2_i a'_2;
 * for D_ii, D_ii + c_D,i tau; var = v^T P v over those states. A term whose
 * input did not vary is confounded with b or D (c_b (T - T0) adds to b at
 * a constant T): its prior must not keep b from converging. */
static magcal_real_t applied_var(const magcal_filter_t *f, int i)
{
    const magcal_layout_t *l = &f->k.lay;
    int idx[1 + MAGCAL_TERM_KINDS];
    magcal_real_t c[1 + MAGCAL_TERM_KINDS];
    idx[0] = i;
    c[0] = MAGCAL_R(1.0);
    int m = 1;
    const magcal_real_t tau =
        (f->e.in_valid[0] != 0u) ? (f->e.in_last[0] - f->k.temp_ref) * f->k.inv_temp_scale : MAGCAL_R(0.0);
    if (i < MAGCAL_IDX_B + MAGCAL_N_BIAS) {
        static const int kinds[3] = {MAGCAL_TERMK_TEMP_BIAS, MAGCAL_TERMK_AUX1, MAGCAL_TERMK_AUX2};
        for (int q = 0; q < 3; ++q) {
            const int k = kinds[q];
            if ((l->terms & MAGCAL_TERM_BIT(k)) != 0u) {
                /* input slot q: the temperature, then the channels */
                idx[m] = (int)l->first[k] + i;
                c[m] = (q == 0) ? tau : held_aux(f, q - 1);
                ++m;
            }
        }
    } else if (i < MAGCAL_IDX_D + 3 && (l->terms & MAGCAL_TERM_TEMP_SCALE) != 0u) {
        idx[m] = (int)l->first[MAGCAL_TERMK_TEMP_SCALE] + (i - MAGCAL_IDX_D);
        c[m] = tau;
        ++m;
    } else {
        /* off-diagonal D and K: no term acts on them */
    }
    magcal_real_t v = MAGCAL_R(0.0);
    for (int a = 0; a < m; ++a) {
        for (int b = 0; b < m; ++b) {
            v += c[a] * c[b] * p_at(f, idx[a], idx[b]);
        }
    }
    return v;
}

/* The base states only: the terms are not part of converged (a constant
 * temperature must not block the convergence of b, D and K); with terms,
 * b and the diagonal of D as applied at the inputs in use (applied_var). */
int magcal_estimate_converged(const magcal_filter_t *f)
{
    if (!magcal_track_enough_used(&f->track, f->cfg.conv_min_used)) {
        return 0;
    }
    const int terms = magcal_has_terms(&f->k.lay);
    for (int i = 0; i < (int)f->k.lay.model; ++i) {
        const magcal_real_t v = terms ? applied_var(f, i) : f->e.P[i * (int)f->k.n + i];
        if (!(v <= f->k.conv_var[i])) {
            return 0;
        }
    }
    return 1;
}

void magcal_commit_loaded(magcal_filter_t *f)
{
    memset(f->S, 0, sizeof(f->S));
    f->track.reject_run = 0u;
    f->track.converged = (uint8_t)magcal_estimate_converged(f);
    magcal_adapt_loaded(&f->ad);
    magcal_take_checkpoint(f);
    magcal_seal_state(f);
}

int magcal_workspace_is_pd(magcal_filter_t *f)
{
    const int n = (int)f->k.n;
    for (int i = 0; i < n; ++i) {
        magcal_real_t lo, hi;
        magcal_variance_range(f, i, &lo, &hi);
        if (!magcal_in_range(f->S[i * n + i], lo, hi)) {
            return 0;
        }
    }
    return magcal_la_cholesky(f->S, f->S, n) == 0;
}

/* ------------------------------------------------------------------------
 * Check and recovery
 * ------------------------------------------------------------------------ */

/* Replace a corrupted estimate by the checkpoint (variances inflated, capped
 * at p0, correlations dropped) or, failing that, the initial estimate. */
static void recover_estimate(magcal_filter_t *f)
{
    const int n = (int)f->k.n;
    uint32_t sum[2];
    sum_checkpoint(f, sum);
    if (f->track.have_checkpoint && magcal_sum_equal(sum, f->sum_checkpoint) &&
        estimate_sane(f, f->checkpoint.x, f->checkpoint.var, 1)) {
        memcpy(f->e.x, f->checkpoint.x, (size_t)n * sizeof(f->e.x[0]));
        memset(f->e.P, 0, sizeof(f->e.P));
        for (int i = 0; i < n; ++i) {
            const magcal_real_t v = f->checkpoint.var[i] * (magcal_real_t)MAGCAL_RECOVERY_INFLATION;
            f->e.P[i * n + i] = (v < f->k.p0[i]) ? v : f->k.p0[i];
        }
    } else {
        magcal_initial_estimate(f);
    }
    memset(f->e.prev_duty, 0, sizeof(f->e.prev_duty));
    f->track.prev_duty_valid = 0u;
    magcal_forget_inputs(f);
    /* Which part was hit is unknown: the self-checks start afresh. */
    magcal_adapt_reset(&f->ad, f->cfg.duty_lag);
    magcal_seal_state(f);
}

magcal_status_t magcal_check(magcal_filter_t *filt, uint8_t *recovered)
{
    if (recovered != NULL) {
        *recovered = 0u;
    }
    if (filt == NULL) {
        return MAGCAL_ERR_NULL;
    }
    const magcal_status_t st = magcal_filter_open(filt);
    if (st != MAGCAL_OK) {
        return st;
    }
    uint32_t sum[2];
    int fixed = 0;
    sum_derived(filt, sum);
    if (!magcal_sum_equal(sum, filt->sum_derived) || !count_intact(filt)) {
        /* The step may have used the upset constants for up to
         * MAGCAL_CONFIG_CHECK_INTERVAL samples: the estimate returns to
         * the checkpoint, which predates the upset. */
        magcal_derive(filt);
        magcal_seal_derived(filt);
        recover_estimate(filt);
        fixed = 1;
    } else {
        /* The estimate against its checksum and invariants. */
        const int n = (int)filt->k.n;
        sum_state(filt, sum);
        if (!magcal_sum_equal(sum, filt->sum_state) || !estimate_sane(filt, filt->e.x, filt->e.P, n + 1)) {
            recover_estimate(filt);
            fixed = 1;
        }
    }
    if (fixed) {
        filt->track.counters.recoveries++;
        if (recovered != NULL) {
            *recovered = 1u;
        }
    }
    return MAGCAL_OK;
}

int magcal_filter_count_intact(const magcal_filter_t *f)
{
    return count_intact(f);
}

void magcal_mirror_covariance(magcal_filter_t *f, uint32_t p_block[2])
{
    const size_t n = (size_t)f->k.n;
    uint32_t blk[2] = {0u, 0u};
    for (size_t i = 0u; i < n; ++i) {
        const magcal_real_t *row = &f->e.P[i * n];
        for (size_t j = 0u; j < i; ++j) {
            const magcal_real_t v = row[j];
            f->e.P[j * n + i] = v;
            magcal_sum_value(blk, v);
        }
        magcal_sum_value(blk, row[i]);
    }
    p_block[0] = blk[0];
    p_block[1] = blk[1];
}

/* The checksum alone: the invariants (estimate_sane) of an estimate that
 * matches its seal are what the step made them (its update keeps the state
 * plausible and tests the variances before it uses them), so only a fault
 * before the seal breaks them; magcal_check tests them on the schedule of
 * the configuration. */
magcal_status_t magcal_check_estimate(magcal_filter_t *filt, int mirror)
{
    uint32_t sum[2];
    if (mirror) {
        uint32_t p_block[2];
        magcal_mirror_covariance(filt, p_block);
        sum_state_with(filt, p_block, sum);
    } else {
        sum_state(filt, sum);
    }
    return magcal_sum_equal(sum, filt->sum_state) ? MAGCAL_OK : MAGCAL_ERR_CORRUPT_STATE;
}

magcal_status_t magcal_recover_config(magcal_filter_t *filt, const magcal_config_t *cfg)
{
    if (filt == NULL || cfg == NULL) {
        return MAGCAL_ERR_NULL;
    }
    if (!magcal_filter_claim(filt)) {
        return MAGCAL_ERR_NOT_INIT;
    }
    const magcal_status_t st = magcal_config_check(cfg);
    if (st != MAGCAL_OK) {
        return st;
    }
    if ((uint32_t)cfg->model != filt->k.n && (uint32_t)cfg->model != (uint32_t)filt->cfg.model) {
        return MAGCAL_ERR_CFG_MODEL;
    }
    /* The estimate is in units of the field norm it was made with: with
     * intact derived constants, that is 1 / k.inv_norm, and another norm
     * would rescale the estimate silently (issue 13 item 4). */
    uint32_t dsum[2];
    sum_derived(filt, dsum);
    if (magcal_sum_equal(dsum, filt->sum_derived)) {
        const magcal_real_t ratio = cfg->field_norm_nT * filt->k.inv_norm;
        if (!(magcal_fabs(ratio - MAGCAL_R(1.0)) <= NORM_MATCH_TOLERANCE)) {
            return MAGCAL_ERR_CFG_FIELD_NORM;
        }
    }
    const int was_intact = magcal_config_intact(filt);
    magcal_config_copy(&filt->cfg, cfg); /* field by field, padding zero */
    filt->cfg.integrity_check = magcal_integrity_flag(filt->cfg.integrity_check);
    magcal_seal_config(filt);
    magcal_derive(filt);
    magcal_seal_derived(filt);
    if (!was_intact) {
        /* The steps since the configuration was last verified (at most
         * MAGCAL_CONFIG_CHECK_INTERVAL) may have used the upset copy: the
         * estimate returns to the checkpoint, which predates the upset. An
         * estimate that fails its own checksum is left to the next check,
         * which recovers it the same way and reports it. */
        uint32_t sum[2];
        sum_state(filt, sum);
        if (magcal_sum_equal(sum, filt->sum_state)) {
            recover_estimate(filt);
        }
    }
    filt->track.counters.recoveries++;
    return MAGCAL_OK;
}
