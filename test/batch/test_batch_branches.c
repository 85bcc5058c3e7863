/* SPDX-License-Identifier: Apache-2.0 */
/* Every documented error status of the batch initialiser's entry points
 * (include/magcal/magcal_batch.h), each produced and checked together
 * with what the call must leave alone: NULL arguments, an object never
 * initialised, invalid options, too few samples, a filter not
 * initialised, a warm start whose load is refused (phase FAILED) and the
 * samples the warm start must not fold in (repeated times, a stuck
 * sensor, a gated outlier unless skip_filter_outliers is 0). Branch coverage of src/magcal_batch.c (tools/coverage.sh);
 * synthetic data of test/support/synth.h with fixed seeds. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include <cmocka.h>

#include "magcal/magcal.h"
#include "magcal/magcal_batch.h"
#include "synth.h"

#define MAX_N 18
#define SENTINEL 0xA5
#define N_FEW 5          /* fewer samples than the 10 unknowns of model 9 + 1 */
#define N_COLLECT 400    /* warm start: samples before the solve */
#define N_WARM 600       /* warm start: samples in all */
#define N_STUCK 30       /* repeats of one reading */
#define SEED_BRANCHES 77 /* synthetic run of this file */
/* finite, but its normalised square overflows: the weight is 0 */
#define HUGE_SIGMA_F32 1e30
#define NEVER_SOLVE 1000000u /* n_collect: the warm start only collects */
#define N_CONVERGE 2000       /* samples to a converged filter */
#define OUTLIER_NT 1200.0     /* added to one axis: beyond the gate, below the spike test */
#define HUGE_SIGMA_F64 1e200

static magcal_batch_t batch;
static magcal_filter_t filt;
static magcal_real_t cov[MAX_N * MAX_N];

static void to_sample(const synth_sample_t *s, magcal_sample_t *out)
{
    memset(out, 0, sizeof(*out));
    out->t_us = s->t_us;
    for (int i = 0; i < 3; ++i) {
        out->b_nT[i] = (magcal_real_t)s->b_nT[i];
        out->duty[i] = (magcal_real_t)s->duty[i];
    }
    out->href_nT = (magcal_real_t)s->href_nT;
}

/* A synthetic run of the model-9 truth (no torquer effect, duties off). */
static void start_synth(synth_t *gen)
{
    synth_config_t sc;
    synth_default_config(&sc, SEED_BRANCHES, 0);
    sc.duty_hold_s = 0.0;
    synth_init(gen, &sc);
}

static void next_sample(synth_t *gen, magcal_sample_t *m)
{
    synth_sample_t s;
    synth_next(gen, &s);
    to_sample(&s, m);
}

static int all_bytes(const void *p, size_t n, unsigned char v)
{
    const unsigned char *b = (const unsigned char *)p;
    for (size_t i = 0; i < n; ++i) {
        if (b[i] != v) {
            return 0;
        }
    }
    return 1;
}

static void init_batch(magcal_model_t model, const magcal_batch_options_t *opts)
{
    magcal_config_t cfg;
    assert_int_equal(magcal_config_default(&cfg, model), MAGCAL_OK);
    assert_int_equal(magcal_batch_init(&batch, &cfg, opts), MAGCAL_OK);
}

static void init_filter(magcal_model_t model)
{
    magcal_config_t cfg;
    assert_int_equal(magcal_config_default(&cfg, model), MAGCAL_OK);
    assert_int_equal(magcal_init(&filt, &cfg), MAGCAL_OK);
}

/* MAGCAL_ERR_NULL from every entry point, for each pointer argument. */
static void test_null_arguments(void **state)
{
    (void)state;
    magcal_config_t cfg;
    magcal_batch_options_t opts;
    magcal_sample_t m;
    magcal_calibration_t cal;
    magcal_estimate_t est;
    magcal_batch_info_t info;
    magcal_result_t res;
    memset(&m, 0, sizeof(m));
    assert_int_equal(magcal_config_default(&cfg, MAGCAL_MODEL_9), MAGCAL_OK);
    assert_int_equal(magcal_batch_options_default(NULL), MAGCAL_ERR_NULL);
    assert_int_equal(magcal_batch_options_default(&opts), MAGCAL_OK);
    assert_int_equal(magcal_batch_init(NULL, &cfg, &opts), MAGCAL_ERR_NULL);
    assert_int_equal(magcal_batch_init(&batch, NULL, &opts), MAGCAL_ERR_NULL);
    init_batch(MAGCAL_MODEL_9, NULL);
    init_filter(MAGCAL_MODEL_9);
    assert_int_equal(magcal_batch_reset(NULL), MAGCAL_ERR_NULL);
    assert_int_equal(magcal_batch_add(NULL, &m), MAGCAL_ERR_NULL);
    assert_int_equal(magcal_batch_add(&batch, NULL), MAGCAL_ERR_NULL);
    assert_int_equal(magcal_batch_solve(NULL, &cal, NULL, 0u), MAGCAL_ERR_NULL);
    assert_int_equal(magcal_batch_solve(&batch, NULL, NULL, 0u), MAGCAL_ERR_NULL);
    assert_int_equal(magcal_batch_get_estimate(NULL, &est), MAGCAL_ERR_NULL);
    assert_int_equal(magcal_batch_get_estimate(&batch, NULL), MAGCAL_ERR_NULL);
    assert_int_equal(magcal_batch_load(NULL, &filt), MAGCAL_ERR_NULL);
    assert_int_equal(magcal_batch_load(&batch, NULL), MAGCAL_ERR_NULL);
    assert_int_equal(magcal_batch_step(NULL, &filt, &m, &res), MAGCAL_ERR_NULL);
    assert_int_equal(magcal_batch_step(&batch, NULL, &m, &res), MAGCAL_ERR_NULL);
    assert_int_equal(magcal_batch_step(&batch, &filt, NULL, &res), MAGCAL_ERR_NULL);
    assert_int_equal(magcal_batch_get_info(NULL, &info), MAGCAL_ERR_NULL);
    assert_int_equal(magcal_batch_get_info(&batch, NULL), MAGCAL_ERR_NULL);
    /* None of them counted anything. */
    assert_int_equal(magcal_batch_get_info(&batch, &info), MAGCAL_OK);
    assert_int_equal(info.accepted, 0u);
    assert_int_equal(info.rejected, 0u);
    magcal_counters_t c;
    assert_int_equal(magcal_get_counters(&filt, &c), MAGCAL_OK);
    assert_int_equal(c.samples, 0u);
}

/* MAGCAL_ERR_NOT_INIT from every entry point of a batch never initialised
 * (or whose init failed), and nothing written. */
static void test_not_initialised(void **state)
{
    (void)state;
    magcal_sample_t m;
    magcal_calibration_t cal;
    magcal_estimate_t est;
    magcal_batch_info_t info;
    magcal_result_t res;
    memset(&m, 0, sizeof(m));
    memset(&batch, 0, sizeof(batch));
    init_filter(MAGCAL_MODEL_9);
    memset(&cal, SENTINEL, sizeof(cal));
    memset(&est, SENTINEL, sizeof(est));
    memset(&info, SENTINEL, sizeof(info));
    assert_int_equal(magcal_batch_reset(&batch), MAGCAL_ERR_NOT_INIT);
    assert_int_equal(magcal_batch_add(&batch, &m), MAGCAL_ERR_NOT_INIT);
    assert_int_equal(magcal_batch_solve(&batch, &cal, NULL, 0u), MAGCAL_ERR_NOT_INIT);
    assert_int_equal(magcal_batch_get_estimate(&batch, &est), MAGCAL_ERR_NOT_INIT);
    assert_int_equal(magcal_batch_load(&batch, &filt), MAGCAL_ERR_NOT_INIT);
    assert_int_equal(magcal_batch_step(&batch, &filt, &m, &res), MAGCAL_ERR_NOT_INIT);
    assert_int_equal(magcal_batch_get_info(&batch, &info), MAGCAL_ERR_NOT_INIT);
    assert_true(all_bytes(&cal, sizeof(cal), SENTINEL));
    assert_true(all_bytes(&est, sizeof(est), SENTINEL));
    assert_true(all_bytes(&info, sizeof(info), SENTINEL));
    /* The filter did not see the sample. */
    magcal_counters_t c;
    assert_int_equal(magcal_get_counters(&filt, &c), MAGCAL_OK);
    assert_int_equal(c.samples, 0u);

    /* A failed init leaves the object uninitialised. */
    init_batch(MAGCAL_MODEL_9, NULL);
    magcal_config_t bad;
    assert_int_equal(magcal_config_default(&bad, MAGCAL_MODEL_9), MAGCAL_OK);
    bad.field_norm_nT = (magcal_real_t)-1.0;
    assert_true(magcal_batch_init(&batch, &bad, NULL) != MAGCAL_OK);
    assert_int_equal(magcal_batch_reset(&batch), MAGCAL_ERR_NOT_INIT);
}

/* MAGCAL_ERR_ARG for each invalid option (min_info_ratio outside (0, 1)
 * or not finite, min_samples 0, n_collect 0, min_temp_sd_C or min_aux_sd
 * negative or not finite); the object stays
 * uninitialised. */
static void test_invalid_options(void **state)
{
    (void)state;
    magcal_config_t cfg;
    assert_int_equal(magcal_config_default(&cfg, MAGCAL_MODEL_9), MAGCAL_OK);
    const double bad_ratio[] = {0.0, -0.5, 1.0, 2.0, NAN, INFINITY};
    for (size_t k = 0; k < sizeof(bad_ratio) / sizeof(bad_ratio[0]); ++k) {
        magcal_batch_options_t o;
        assert_int_equal(magcal_batch_options_default(&o), MAGCAL_OK);
        o.min_info_ratio = (magcal_real_t)bad_ratio[k];
        init_batch(MAGCAL_MODEL_9, NULL);
        assert_int_equal(magcal_batch_init(&batch, &cfg, &o), MAGCAL_ERR_ARG);
        assert_int_equal(magcal_batch_reset(&batch), MAGCAL_ERR_NOT_INIT);
    }
    magcal_batch_options_t o;
    assert_int_equal(magcal_batch_options_default(&o), MAGCAL_OK);
    o.min_samples = 0u;
    assert_int_equal(magcal_batch_init(&batch, &cfg, &o), MAGCAL_ERR_ARG);
    assert_int_equal(magcal_batch_options_default(&o), MAGCAL_OK);
    o.n_collect = 0u;
    assert_int_equal(magcal_batch_init(&batch, &cfg, &o), MAGCAL_ERR_ARG);
    assert_int_equal(magcal_batch_reset(&batch), MAGCAL_ERR_NOT_INIT);
    /* the input-spread floors of the terms: finite and not negative */
    const double bad_sd[] = {-1.0, NAN, INFINITY};
    for (size_t k = 0; k < sizeof(bad_sd) / sizeof(bad_sd[0]); ++k) {
        for (int which = 0; which < 2; ++which) {
            assert_int_equal(magcal_batch_options_default(&o), MAGCAL_OK);
            if (which == 0) {
                o.min_temp_sd_C = (magcal_real_t)bad_sd[k];
            } else {
                o.min_aux_sd = (magcal_real_t)bad_sd[k];
            }
            assert_int_equal(magcal_batch_init(&batch, &cfg, &o), MAGCAL_ERR_ARG);
            assert_int_equal(magcal_batch_reset(&batch), MAGCAL_ERR_NOT_INIT);
        }
    }
    /* The defaults given explicitly are accepted. */
    assert_int_equal(magcal_batch_options_default(&o), MAGCAL_OK);
    assert_int_equal(magcal_batch_init(&batch, &cfg, &o), MAGCAL_OK);
}

/* MAGCAL_BATCH_ERR_TOO_FEW below min_samples, and with min_samples 1 while
 * the samples do not exceed the unknowns; cal and cov not written, the
 * estimate still MAGCAL_BATCH_ERR_NOT_SOLVED, load refused. */
static void test_too_few(void **state)
{
    (void)state;
    magcal_batch_options_t o;
    assert_int_equal(magcal_batch_options_default(&o), MAGCAL_OK);
    for (int pass = 0; pass < 2; ++pass) {
        o.min_samples = (pass == 0) ? 100u : 1u;
        init_batch(MAGCAL_MODEL_9, &o);
        init_filter(MAGCAL_MODEL_9);
        synth_t gen;
        start_synth(&gen);
        for (int k = 0; k < N_FEW; ++k) {
            magcal_sample_t m;
            next_sample(&gen, &m);
            assert_int_equal(magcal_batch_add(&batch, &m), MAGCAL_OK);
        }
        magcal_calibration_t cal;
        memset(&cal, SENTINEL, sizeof(cal));
        memset(cov, SENTINEL, sizeof(cov));
        assert_int_equal(magcal_batch_solve(&batch, &cal, cov, (uint32_t)(MAX_N * MAX_N)), MAGCAL_BATCH_ERR_TOO_FEW);
        assert_true(all_bytes(&cal, sizeof(cal), SENTINEL));
        assert_true(all_bytes(cov, sizeof(cov), SENTINEL));
        magcal_batch_info_t info;
        assert_int_equal(magcal_batch_get_info(&batch, &info), MAGCAL_OK);
        assert_int_equal(info.solve_status, MAGCAL_BATCH_ERR_TOO_FEW);
        assert_int_equal(info.accepted, (uint32_t)N_FEW);
        magcal_estimate_t est;
        assert_int_equal(magcal_batch_get_estimate(&batch, &est), MAGCAL_BATCH_ERR_NOT_SOLVED);
        assert_int_equal(magcal_batch_load(&batch, &filt), MAGCAL_BATCH_ERR_NOT_SOLVED);
    }
}

/* A solved batch loaded into a filter that was never initialised: the
 * filter's MAGCAL_ERR_NOT_INIT, the filter object untouched. */
static void test_load_into_uninitialised_filter(void **state)
{
    (void)state;
    init_batch(MAGCAL_MODEL_9, NULL);
    synth_t gen;
    start_synth(&gen);
    for (int k = 0; k < N_COLLECT; ++k) {
        magcal_sample_t m;
        next_sample(&gen, &m);
        assert_int_equal(magcal_batch_add(&batch, &m), MAGCAL_OK);
    }
    magcal_calibration_t cal;
    assert_int_equal(magcal_batch_solve(&batch, &cal, NULL, 0u), MAGCAL_OK);
    memset(&filt, 0, sizeof(filt));
    assert_int_equal(magcal_batch_load(&batch, &filt), MAGCAL_ERR_NOT_INIT);
    assert_true(all_bytes(&filt, sizeof(filt), 0u));
    /* and the warm start passes the filter's refusal on, folding nothing */
    magcal_sample_t m;
    next_sample(&gen, &m);
    magcal_batch_info_t before, after;
    assert_int_equal(magcal_batch_get_info(&batch, &before), MAGCAL_OK);
    assert_int_equal(magcal_batch_step(&batch, &filt, &m, NULL), MAGCAL_ERR_NOT_INIT);
    assert_int_equal(magcal_batch_get_info(&batch, &after), MAGCAL_OK);
    assert_int_equal(after.accepted, before.accepted);
    assert_int_equal(after.rejected, before.rejected);
}

/* Warm start into a filter of another model: the solve succeeds, the load
 * is refused (MAGCAL_ERR_ARG), the phase becomes MAGCAL_BATCH_FAILED and
 * the filter goes on with its own estimate; every later call is a plain
 * magcal_step (nothing more folded in). */
static void test_warm_start_load_refused(void **state)
{
    (void)state;
    magcal_batch_options_t o;
    assert_int_equal(magcal_batch_options_default(&o), MAGCAL_OK);
    o.n_collect = N_COLLECT;
    init_batch(MAGCAL_MODEL_9, &o);
    init_filter(MAGCAL_MODEL_12);
    synth_t gen;
    start_synth(&gen);
    magcal_estimate_t before;
    int k = 0;
    for (; k < N_COLLECT; ++k) {
        magcal_sample_t m;
        magcal_result_t res;
        next_sample(&gen, &m);
        if (k == N_COLLECT - 1) {
            assert_int_equal(magcal_get_estimate(&filt, &before), MAGCAL_OK);
        }
        const magcal_status_t st = magcal_batch_step(&batch, &filt, &m, &res);
        assert_int_equal(st, res.status);
    }
    magcal_batch_info_t info;
    assert_int_equal(magcal_batch_get_info(&batch, &info), MAGCAL_OK);
    assert_int_equal(info.solve_status, MAGCAL_OK);
    assert_int_equal(info.phase, MAGCAL_BATCH_FAILED);
    const uint32_t accepted = info.accepted;
    /* The filter kept its own model and was not replaced by the batch's
     * solution (model 9 estimate into a model 12 filter). */
    magcal_estimate_t after;
    assert_int_equal(magcal_get_estimate(&filt, &after), MAGCAL_OK);
    assert_int_equal(after.model, MAGCAL_MODEL_12);
    for (; k < N_WARM; ++k) {
        magcal_sample_t m;
        next_sample(&gen, &m);
        (void)magcal_batch_step(&batch, &filt, &m, NULL);
    }
    assert_int_equal(magcal_batch_get_info(&batch, &info), MAGCAL_OK);
    assert_int_equal(info.phase, MAGCAL_BATCH_FAILED);
    assert_int_equal(info.accepted, accepted);
}

/* The warm start folds in neither a repeated time
 * (MAGCAL_REJ_TIME_NOT_INCREASING) nor a stuck sensor's repeats
 * (MAGCAL_REJ_STUCK from the filter's stuck_run-th equal reading). */
static void test_warm_start_skips_repeats(void **state)
{
    (void)state;
    init_batch(MAGCAL_MODEL_9, NULL);
    init_filter(MAGCAL_MODEL_9);
    synth_t gen;
    start_synth(&gen);
    magcal_sample_t m;
    magcal_result_t res;
    for (int k = 0; k < 20; ++k) {
        next_sample(&gen, &m);
        assert_int_equal(magcal_batch_step(&batch, &filt, &m, &res), MAGCAL_OK);
    }
    magcal_batch_info_t info;
    assert_int_equal(magcal_batch_get_info(&batch, &info), MAGCAL_OK);
    uint32_t accepted = info.accepted;
    assert_int_equal(accepted, 20u);
    /* the same time again */
    assert_int_equal(magcal_batch_step(&batch, &filt, &m, &res), MAGCAL_REJ_TIME_NOT_INCREASING);
    assert_int_equal(magcal_batch_get_info(&batch, &info), MAGCAL_OK);
    assert_int_equal(info.accepted, accepted);
    /* one reading repeated at later times */
    int stuck = 0;
    for (int k = 0; k < N_STUCK; ++k) {
        m.t_us += 1000000;
        const magcal_status_t st = magcal_batch_step(&batch, &filt, &m, &res);
        if (st == MAGCAL_REJ_STUCK) {
            ++stuck;
        } else {
            ++accepted;
        }
    }
    assert_true(stuck > 0);
    assert_int_equal(magcal_batch_get_info(&batch, &info), MAGCAL_OK);
    assert_int_equal(info.accepted, accepted);
}

/* A reference sigma so large that the sample's weight underflows to 0:
 * MAGCAL_REJ_NUMERIC (finding B1), counted as rejected, statistics kept. */
static void test_weight_underflow(void **state)
{
    (void)state;
    init_batch(MAGCAL_MODEL_9, NULL);
    synth_t gen;
    start_synth(&gen);
    magcal_sample_t m;
    for (int k = 0; k < N_FEW; ++k) {
        next_sample(&gen, &m);
        assert_int_equal(magcal_batch_add(&batch, &m), MAGCAL_OK);
    }
    next_sample(&gen, &m);
    m.href_sigma_nT = (sizeof(magcal_real_t) == sizeof(float)) ? (magcal_real_t)HUGE_SIGMA_F32 : (magcal_real_t)HUGE_SIGMA_F64;
    assert_int_equal(magcal_batch_add(&batch, &m), MAGCAL_REJ_NUMERIC);
    magcal_batch_info_t info;
    assert_int_equal(magcal_batch_get_info(&batch, &info), MAGCAL_OK);
    assert_int_equal(info.accepted, (uint32_t)N_FEW);
    assert_int_equal(info.rejected, 1u);
}

/* A gated outlier of a converged filter during the warm start: left out
 * of the batch with skip_filter_outliers 1 (the default), folded in with
 * 0. */
static void test_warm_start_outlier_option(void **state)
{
    (void)state;
    uint32_t added[2];
    for (int skip = 0; skip < 2; ++skip) {
        magcal_batch_options_t o;
        assert_int_equal(magcal_batch_options_default(&o), MAGCAL_OK);
        o.n_collect = NEVER_SOLVE;
        o.skip_filter_outliers = (uint8_t)skip;
        init_batch(MAGCAL_MODEL_9, &o);
        init_filter(MAGCAL_MODEL_9);
        synth_t gen;
        start_synth(&gen);
        magcal_sample_t m;
        magcal_result_t res;
        for (int k = 0; k < N_CONVERGE; ++k) {
            next_sample(&gen, &m);
            (void)magcal_batch_step(&batch, &filt, &m, &res);
        }
        magcal_batch_info_t before, after;
        assert_int_equal(magcal_batch_get_info(&batch, &before), MAGCAL_OK);
        next_sample(&gen, &m);
        m.b_nT[0] += (magcal_real_t)OUTLIER_NT;
        assert_int_equal(magcal_batch_step(&batch, &filt, &m, &res), MAGCAL_REJ_OUTLIER);
        assert_true((res.flags & MAGCAL_FLAG_CONVERGED) != 0u);
        assert_int_equal(magcal_batch_get_info(&batch, &after), MAGCAL_OK);
        added[skip] = after.accepted - before.accepted;
    }
    assert_int_equal(added[0], 1u);
    assert_int_equal(added[1], 0u);
}

/* The terms in the batch: c_D alone on model 9 (no input column, only
 * the c_D block: solved, kept), a temperature that never changes
 * (screened as idle: c_b held at its prior, reported in terms_idle and
 * terms_dropped) next to an auxiliary channel that moves (kept), and a
 * load into a filter of the same model configured with other terms
 * (MAGCAL_ERR_ARG, the filter unchanged). Synthetic data, the true terms 0. */
#define TERMS_SAMPLES 1500
#define TERMS_TEMP_SPAN_C 30.0
#define TERMS_CONST_C 21.5
#define TERMS_G_TOL_NT 50.0 /* the true G is 0; 100 nT noise over 1500 samples */
static void terms_run(magcal_model_t model, unsigned terms, int temp_moves, int aux_two_valued)
{
    magcal_config_t cfg;
    assert_int_equal(magcal_config_default(&cfg, model), MAGCAL_OK);
    cfg.aux.terms = (uint8_t)terms;
    assert_int_equal(magcal_batch_init(&batch, &cfg, NULL), MAGCAL_OK);
    synth_t gen;
    start_synth(&gen);
    for (int k = 0; k < TERMS_SAMPLES; ++k) {
        magcal_sample_t m;
        next_sample(&gen, &m);
        /* a slow triangle of temperature; the channel a sine */
        const double ph = (double)(k % 600) / 600.0;
        m.temp_C = (magcal_real_t)(temp_moves ? 5.0 + TERMS_TEMP_SPAN_C * (ph < 0.5 ? 2.0 * ph : 2.0 - 2.0 * ph)
                                              : TERMS_CONST_C);
        m.aux[0] = aux_two_valued ? (magcal_real_t)((k % 2 == 0) ? 1.0 : -1.0) : (magcal_real_t)sin(0.05 * (double)k);
        m.aux[1] = (magcal_real_t)cos(0.031 * (double)k);
        assert_int_equal(magcal_batch_add(&batch, &m), MAGCAL_OK);
    }
}

static void test_terms_paths(void **state)
{
    (void)state;
    if (MAGCAL_MAX_STATES < (int)MAGCAL_MODEL_18 + 6) {
        skip();
    }
    magcal_calibration_t cal;
    magcal_batch_info_t info;
    terms_run(MAGCAL_MODEL_9, MAGCAL_TERM_TEMP_SCALE, 1, 0);
    assert_int_equal(magcal_batch_solve(&batch, &cal, NULL, 0u), MAGCAL_OK);
    assert_int_equal(magcal_batch_get_info(&batch, &info), MAGCAL_OK);
    assert_int_equal(info.terms_dropped, 0u);
    assert_true(info.temp_sd_C > (magcal_real_t)1.0);
    for (int i = 0; i < 3; ++i) {
        assert_true(isfinite((double)cal.temp_D_C[i]));
    }

    const unsigned both = MAGCAL_TERM_TEMP_BIAS | MAGCAL_TERM_AUX1;
    terms_run(MAGCAL_MODEL_12, both, 0, 0);
    assert_int_equal(magcal_batch_solve(&batch, &cal, NULL, 0u), MAGCAL_OK);
    assert_int_equal(magcal_batch_get_info(&batch, &info), MAGCAL_OK);
    assert_int_equal(info.terms_idle, MAGCAL_TERM_TEMP_BIAS);
    assert_int_equal(info.terms_dropped, MAGCAL_TERM_TEMP_BIAS);
    assert_true(info.temp_sd_C == (magcal_real_t)0.0);
    assert_true(info.aux_sd[0] > (magcal_real_t)0.5);
    for (int i = 0; i < 3; ++i) {
        assert_true(cal.temp_bias_nT_C[i] == (magcal_real_t)0.0); /* held at its prior, the default 0 */
    }

    /* a channel of two values (+1, -1): its square never changes, so the
     * quadratic entry of the linear step is not determined and is left
     * out; G1 itself is (the channel moves) */
    terms_run(MAGCAL_MODEL_12, MAGCAL_TERM_AUX1, 1, 1);
    assert_int_equal(magcal_batch_solve(&batch, &cal, NULL, 0u), MAGCAL_OK);
    assert_int_equal(magcal_batch_get_info(&batch, &info), MAGCAL_OK);
    assert_int_equal(info.terms_dropped, 0u);
    for (int i = 0; i < 3; ++i) {
        assert_true(fabs((double)cal.aux_G_nT[0][i]) < TERMS_G_TOL_NT);
    }

    /* the same model with other terms: not this batch's state */
    magcal_config_t fc;
    assert_int_equal(magcal_config_default(&fc, MAGCAL_MODEL_12), MAGCAL_OK);
    fc.aux.terms = (uint8_t)MAGCAL_TERM_TEMP_BIAS;
    assert_int_equal(magcal_init(&filt, &fc), MAGCAL_OK);
    magcal_estimate_t e0, e1;
    assert_int_equal(magcal_get_estimate(&filt, &e0), MAGCAL_OK);
    assert_int_equal(magcal_batch_load(&batch, &filt), MAGCAL_ERR_ARG);
    assert_int_equal(magcal_get_estimate(&filt, &e1), MAGCAL_OK);
    assert_memory_equal(&e0, &e1, sizeof(e0));
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_null_arguments),
        cmocka_unit_test(test_not_initialised),
        cmocka_unit_test(test_invalid_options),
        cmocka_unit_test(test_too_few),
        cmocka_unit_test(test_load_into_uninitialised_filter),
        cmocka_unit_test(test_warm_start_load_refused),
        cmocka_unit_test(test_warm_start_skips_repeats),
        cmocka_unit_test(test_weight_underflow),
        cmocka_unit_test(test_warm_start_outlier_option),
        cmocka_unit_test(test_terms_paths),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
