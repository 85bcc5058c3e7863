/* SPDX-License-Identifier: Apache-2.0 */
/* Issue 14: the mechanics of the temperature and auxiliary-input terms in
 * the float filter (both flavours, the targets too): the input checks and
 * the hold (MAGCAL_REJ_AUX_MISSING, MAGCAL_REJ_AUX_RANGE), no NaN in the
 * state from any input, the layout and normalisation of the term states
 * (load, get_covariance, load_covariance, apply_aux), persistence, and
 * upsets in the new fields. The accuracy on the generator's presets:
 * test/scenario/test_terms.c. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include <cmocka.h>

#include "magcal/magcal.h"
#include "synth.h"

#define SEED 20261217u
#define US_PER_S 1000000
#define HOLD_S 5.0
#define WARM 600     /* samples before the term checks */
#define SWING_C 15.0 /* temperature swing of the synthetic log (true c_b = 0) */
#define SWING_PERIOD_S 600.0
#define GARBAGE_STEPS 400
#define SIGMA_LIMIT 3.0
#define APPLY_TOL_NT 1e-2 /* float32: b_cal of ~50,000 nT to a few ulp */
#define N_ALL (18 + MAGCAL_MAX_TERM_STATES)
#define PI 3.14159265358979323846
#define R2D(x) ((double)(x))

static magcal_filter_t g_f, g_g;

static int have_terms(int states)
{
    return MAGCAL_MAX_STATES >= (int)MAGCAL_MODEL_18 + states;
}

static void config(magcal_config_t *c, unsigned terms)
{
    assert_int_equal(magcal_config_default(c, MAGCAL_MODEL_18), MAGCAL_OK);
    c->aux.terms = (uint8_t)terms;
    c->aux.hold_s = (magcal_real_t)HOLD_S;
}

/* Sample k of the synthetic log (true terms zero) with a temperature and
 * two channels that vary. */
static void sample_at(synth_t *gen, magcal_sample_t *m)
{
    synth_sample_t raw;
    synth_next(gen, &raw);
    memset(m, 0, sizeof(*m));
    m->t_us = raw.t_us;
    for (int i = 0; i < 3; ++i) {
        m->b_nT[i] = (magcal_real_t)raw.b_nT[i];
        m->duty[i] = (magcal_real_t)raw.duty[i];
    }
    m->href_nT = (magcal_real_t)raw.href_nT;
    const double t = (double)raw.t_us / US_PER_S;
    m->temp_C = (magcal_real_t)(20.0 + SWING_C * sin(2.0 * PI * t / SWING_PERIOD_S));
    m->aux[0] = (magcal_real_t)(1.0 + cos(2.0 * PI * t / (0.7 * SWING_PERIOD_S)));
    m->aux[1] = (magcal_real_t)(sin(2.0 * PI * t / (1.3 * SWING_PERIOD_S)));
}

static void start(magcal_filter_t *f, unsigned terms, synth_t *gen)
{
    magcal_config_t c;
    config(&c, terms);
    assert_int_equal(magcal_init(f, &c), MAGCAL_OK);
    synth_config_t sc;
    synth_default_config(&sc, SEED, 1);
    synth_init(gen, &sc);
}

static void run(magcal_filter_t *f, synth_t *gen, int steps)
{
    for (int k = 0; k < steps; ++k) {
        magcal_sample_t s;
        sample_at(gen, &s);
        (void)magcal_step(f, &s, NULL);
    }
}

/* The hold: a NaN input takes the last valid one up to hold_s, then the
 * sample is refused (counted); a refused sample changes nothing. */
static void test_hold_and_rejects(void **state)
{
    (void)state;
    if (!have_terms(3)) {
        skip();
    }
    synth_t gen;
    start(&g_f, MAGCAL_TERM_TEMP_BIAS, &gen);
    run(&g_f, &gen, WARM);
    magcal_sample_t s;
    sample_at(&gen, &s);
    assert_int_equal(magcal_step(&g_f, &s, NULL), MAGCAL_OK);
    const int64_t t_valid = s.t_us;
    /* NaN within hold_s: used with the held temperature */
    for (int k = 0; k < 4; ++k) {
        sample_at(&gen, &s);
        s.temp_C = (magcal_real_t)NAN;
        assert_true(s.t_us - t_valid <= (int64_t)(HOLD_S * US_PER_S));
        assert_int_equal(magcal_step(&g_f, &s, NULL), MAGCAL_OK);
    }
    /* beyond hold_s: refused, estimate unchanged, counted */
    magcal_estimate_t e0, e1;
    magcal_counters_t c0, c1;
    assert_int_equal(magcal_get_estimate(&g_f, &e0), MAGCAL_OK);
    assert_int_equal(magcal_get_counters(&g_f, &c0), MAGCAL_OK);
    for (int k = 0; k < 3; ++k) {
        sample_at(&gen, &s);
        s.temp_C = (magcal_real_t)NAN;
    }
    assert_true(s.t_us - t_valid > (int64_t)(HOLD_S * US_PER_S));
    assert_int_equal(magcal_step(&g_f, &s, NULL), MAGCAL_REJ_AUX_MISSING);
    sample_at(&gen, &s);
    s.temp_C = (magcal_real_t)INFINITY;
    assert_int_equal(magcal_step(&g_f, &s, NULL), MAGCAL_REJ_AUX_RANGE);
    sample_at(&gen, &s);
    s.temp_C = (magcal_real_t)-100.0; /* below temp_min_C */
    assert_int_equal(magcal_step(&g_f, &s, NULL), MAGCAL_REJ_AUX_RANGE);
    assert_int_equal(magcal_get_counters(&g_f, &c1), MAGCAL_OK);
    assert_int_equal(c1.rejected[magcal_reject_index(MAGCAL_REJ_AUX_MISSING)],
                     c0.rejected[magcal_reject_index(MAGCAL_REJ_AUX_MISSING)] + 1u);
    assert_int_equal(c1.rejected[magcal_reject_index(MAGCAL_REJ_AUX_RANGE)],
                     c0.rejected[magcal_reject_index(MAGCAL_REJ_AUX_RANGE)] + 2u);
    assert_int_equal(magcal_get_estimate(&g_f, &e1), MAGCAL_OK);
    assert_memory_equal(e0.bias_nT, e1.bias_nT, sizeof(e0.bias_nT));
    assert_memory_equal(e0.temp_bias_nT_C, e1.temp_bias_nT_C, sizeof(e0.temp_bias_nT_C));
    /* a valid temperature again: used */
    sample_at(&gen, &s);
    assert_int_equal(magcal_step(&g_f, &s, NULL), MAGCAL_OK);
    /* a channel: only read when its term is enabled */
    sample_at(&gen, &s);
    s.aux[0] = (magcal_real_t)NAN;
    s.aux[1] = (magcal_real_t)INFINITY;
    assert_int_equal(magcal_step(&g_f, &s, NULL), MAGCAL_OK);
}

static void test_aux_range(void **state)
{
    (void)state;
    if (!have_terms(6)) {
        skip();
    }
    synth_t gen;
    start(&g_f, MAGCAL_TERM_AUX1 | MAGCAL_TERM_AUX2, &gen);
    run(&g_f, &gen, 10);
    magcal_sample_t s;
    sample_at(&gen, &s);
    s.temp_C = (magcal_real_t)NAN; /* not read: no temperature term */
    assert_int_equal(magcal_step(&g_f, &s, NULL), MAGCAL_OK);
    sample_at(&gen, &s);
    s.aux[1] = (magcal_real_t)2000.0; /* beyond aux_max */
    assert_int_equal(magcal_step(&g_f, &s, NULL), MAGCAL_REJ_AUX_RANGE);
    sample_at(&gen, &s);
    s.aux[0] = (magcal_real_t)-INFINITY;
    assert_int_equal(magcal_step(&g_f, &s, NULL), MAGCAL_REJ_AUX_RANGE);
    /* hold_s 0: a NaN is missing at once unless at the same time */
    magcal_config_t c;
    config(&c, MAGCAL_TERM_AUX1);
    c.aux.hold_s = (magcal_real_t)0.0;
    assert_int_equal(magcal_init(&g_g, &c), MAGCAL_OK);
    sample_at(&gen, &s);
    assert_int_equal(magcal_step(&g_g, &s, NULL), MAGCAL_OK);
    sample_at(&gen, &s);
    s.aux[0] = (magcal_real_t)NAN;
    assert_int_equal(magcal_step(&g_g, &s, NULL), MAGCAL_REJ_AUX_MISSING);
}

/* Every bad term setting is refused at init. */
static void test_config(void **state)
{
    (void)state;
    magcal_config_t c;
    typedef struct {
        const char *name;
        magcal_real_t *field;
        magcal_real_t value;
    } bad_t;
    config(&c, 0u);
    const magcal_config_t good = c;
    bad_t bad[] = {
        {"temp_ref_C NaN", &c.aux.temp_ref_C, (magcal_real_t)NAN},
        {"temp_scale_C 0", &c.aux.temp_scale_C, (magcal_real_t)0.0},
        {"temp_min_C > max", &c.aux.temp_min_C, (magcal_real_t)200.0},
        {"temp_max_C inf", &c.aux.temp_max_C, (magcal_real_t)INFINITY},
        {"aux_scale 0", &c.aux.aux_scale[1], (magcal_real_t)0.0},
        {"aux_max -1", &c.aux.aux_max[0], (magcal_real_t)-1.0},
        {"hold_s -1", &c.aux.hold_s, (magcal_real_t)-1.0},
        {"temp_deadband_C 100", &c.aux.temp_deadband_C, (magcal_real_t)100.0},
        {"init_temp_bias NaN", &c.aux.init_temp_bias_nT_C[2], (magcal_real_t)NAN},
        {"init_temp_bias_sigma 0", &c.aux.init_temp_bias_sigma_nT_C, (magcal_real_t)0.0},
        {"init_temp_D_sigma 100", &c.aux.init_temp_D_sigma_C, (magcal_real_t)100.0},
        {"init_aux_G_sigma NaN", &c.aux.init_aux_G_sigma_nT, (magcal_real_t)NAN},
        {"temp_bias_rw -1", &c.aux.temp_bias_rw, (magcal_real_t)-1.0},
        {"temp_D_rw 10", &c.aux.temp_D_rw, (magcal_real_t)10.0},
        {"aux_G_rw inf", &c.aux.aux_G_rw, (magcal_real_t)INFINITY},
        {"max_temp_bias 0", &c.aux.max_temp_bias_nT_C, (magcal_real_t)0.0},
        {"max_temp_D NaN", &c.aux.max_temp_D_C, (magcal_real_t)NAN},
        {"max_aux_G -5", &c.aux.max_aux_G_nT, (magcal_real_t)-5.0},
        {"init_aux_G beyond max", &c.aux.init_aux_G_nT[1][0], (magcal_real_t)1e6},
        {"temp_scale_C above 1000", &c.aux.temp_scale_C, (magcal_real_t)1001.0},
        {"aux_max above 1e9", &c.aux.aux_max[1], (magcal_real_t)2e9},
        {"init_temp_D NaN", &c.aux.init_temp_D_C[1], (magcal_real_t)NAN},
        {"init_aux_G channel 1 NaN", &c.aux.init_aux_G_nT[0][2], (magcal_real_t)NAN},
        {"init_aux_G channel 2 inf", &c.aux.init_aux_G_nT[1][0], (magcal_real_t)INFINITY},
    };
    for (size_t i = 0; i < sizeof(bad) / sizeof(bad[0]); ++i) {
        c = good;
        *bad[i].field = bad[i].value;
        if (strcmp(bad[i].name, "init_aux_G beyond max") == 0) {
            if (!have_terms(12)) {
                continue;
            }
            c.aux.terms = (uint8_t)MAGCAL_TERMS_ALL; /* bounds apply to enabled terms */
        }
        const magcal_status_t st = magcal_init(&g_f, &c);
        if (st != MAGCAL_ERR_CFG_TERMS) {
            fail_msg("%s: %s", bad[i].name, magcal_status_str(st));
        }
    }
    c = good;
    c.aux.terms = 0x30u;
    assert_int_equal(magcal_init(&g_f, &c), MAGCAL_ERR_CFG_TERMS);
    c.aux.terms = (uint8_t)MAGCAL_TERMS_ALL;
    assert_int_equal(magcal_init(&g_f, &c), have_terms(12) ? MAGCAL_OK : MAGCAL_ERR_CFG_TERMS);
}

/* Garbage term inputs never put a NaN into the state. */
static void test_no_nan(void **state)
{
    (void)state;
    if (!have_terms(12)) {
        skip();
    }
    synth_t gen;
    start(&g_f, MAGCAL_TERMS_ALL, &gen);
    static const double junk[] = {NAN, INFINITY, -INFINITY, 1e30, -1e30, 149.9, -79.9, 999.0, -999.0, 0.0};
    uint64_t rng = SEED;
    for (int k = 0; k < GARBAGE_STEPS; ++k) {
        magcal_sample_t s;
        sample_at(&gen, &s);
        if (k % 3 == 0) {
            s.temp_C = (magcal_real_t)junk[(size_t)(synth_uniform(&rng) * 10.0)];
            s.aux[0] = (magcal_real_t)junk[(size_t)(synth_uniform(&rng) * 10.0)];
            s.aux[1] = (magcal_real_t)junk[(size_t)(synth_uniform(&rng) * 10.0)];
        }
        (void)magcal_step(&g_f, &s, NULL);
    }
    magcal_real_t cov[N_ALL * N_ALL];
    assert_int_equal(magcal_get_covariance(&g_f, cov, (uint32_t)(N_ALL * N_ALL)), MAGCAL_OK);
    for (int i = 0; i < N_ALL * N_ALL; ++i) {
        assert_true(isfinite(cov[i]));
    }
    magcal_estimate_t e;
    assert_int_equal(magcal_get_estimate(&g_f, &e), MAGCAL_OK);
    for (int i = 0; i < 3; ++i) {
        assert_true(isfinite(e.temp_bias_nT_C[i]) && isfinite(e.temp_D_C[i]) && isfinite(e.aux_G_nT[0][i]) &&
                    isfinite(e.aux_G_nT[1][i]) && isfinite(e.bias_nT[i]));
    }
}

/* The terms of a log whose true coefficients are zero: estimated at zero
 * within 3 sigma, determined (the inputs vary), and apply_aux is the model
 * B_cal = (I + D(T)) B - b(T) - K u - G a with the reported values. */
static void test_estimate_and_apply(void **state)
{
    (void)state;
    if (!have_terms(12)) {
        skip();
    }
    synth_t gen;
    start(&g_f, MAGCAL_TERMS_ALL, &gen);
    run(&g_f, &gen, 3000);
    magcal_estimate_t e;
    assert_int_equal(magcal_get_estimate(&g_f, &e), MAGCAL_OK);
    assert_int_equal(e.terms, MAGCAL_TERMS_ALL);
    assert_int_equal(e.determined, MAGCAL_TERMS_ALL);
    for (int i = 0; i < 3; ++i) {
        assert_true(fabs(R2D(e.temp_bias_nT_C[i])) < SIGMA_LIMIT * R2D(e.temp_bias_sigma_nT_C[i]));
        assert_true(fabs(R2D(e.temp_D_C[i])) < SIGMA_LIMIT * R2D(e.temp_D_sigma_C[i]));
        for (int j = 0; j < 2; ++j) {
            assert_true(fabs(R2D(e.aux_G_nT[j][i])) < SIGMA_LIMIT * R2D(e.aux_G_sigma_nT[j][i]));
        }
    }
    const magcal_real_t b[3] = {(magcal_real_t)21000.0, (magcal_real_t)-14000.0, (magcal_real_t)30500.0};
    const magcal_real_t u[3] = {(magcal_real_t)0.3, (magcal_real_t)-0.8, (magcal_real_t)0.1};
    const magcal_real_t a[2] = {(magcal_real_t)1.7, (magcal_real_t)-0.4};
    const double T = 33.0, dT = T - 20.0; /* T0 default 20 */
    magcal_real_t y[3], y0[3];
    assert_int_equal(magcal_apply_aux(&g_f, b, u, (magcal_real_t)T, a, y), MAGCAL_OK);
    assert_int_equal(magcal_apply(&g_f, b, u, y0), MAGCAL_OK);
    magcal_real_t y1[3];
    assert_int_equal(magcal_apply_aux(&g_f, b, u, (magcal_real_t)20.0, NULL, y1), MAGCAL_OK);
    static const int dmap[3][3] = {{0, 3, 4}, {3, 1, 5}, {4, 5, 2}};
    for (int i = 0; i < 3; ++i) {
        assert_true(fabs(R2D(y1[i] - y0[i])) <= APPLY_TOL_NT); /* apply means T = T0, a = 0 */
        double want = R2D(b[i]);
        for (int j = 0; j < 3; ++j) {
            want += R2D(e.D[dmap[i][j]]) * R2D(b[j]) - R2D(e.K_nT[i][j]) * R2D(u[j]);
        }
        want += R2D(e.temp_D_C[i]) * dT * R2D(b[i]) - R2D(e.bias_nT[i]) - R2D(e.temp_bias_nT_C[i]) * dT -
                R2D(e.aux_G_nT[0][i]) * R2D(a[0]) - R2D(e.aux_G_nT[1][i]) * R2D(a[1]);
        assert_true(fabs(R2D(y[i]) - want) <= APPLY_TOL_NT * 10.0);
    }
    assert_int_equal(magcal_apply_aux(&g_f, b, u, (magcal_real_t)NAN, a, y), MAGCAL_ERR_ARG);
    /* each enabled channel's input must be finite; nothing written otherwise */
    const magcal_real_t a_nan1[2] = {(magcal_real_t)NAN, (magcal_real_t)0.0};
    const magcal_real_t a_inf2[2] = {(magcal_real_t)0.0, (magcal_real_t)INFINITY};
    magcal_real_t untouched[3] = {(magcal_real_t)7.0, (magcal_real_t)7.0, (magcal_real_t)7.0};
    assert_int_equal(magcal_apply_aux(&g_f, b, u, (magcal_real_t)T, a_nan1, untouched), MAGCAL_ERR_ARG);
    assert_int_equal(magcal_apply_aux(&g_f, b, u, (magcal_real_t)T, a_inf2, untouched), MAGCAL_ERR_ARG);
    assert_int_equal(magcal_apply_aux(NULL, b, u, (magcal_real_t)T, a, untouched), MAGCAL_ERR_NULL);
    assert_int_equal(magcal_apply_aux(&g_f, NULL, u, (magcal_real_t)T, a, untouched), MAGCAL_ERR_NULL);
    assert_int_equal(magcal_apply_aux(&g_f, b, u, (magcal_real_t)T, a, NULL), MAGCAL_ERR_NULL);
    for (int i = 0; i < 3; ++i) {
        assert_true(untouched[i] == (magcal_real_t)7.0);
    }
    /* an upset configuration is refused first (the integrity check) */
    g_g = g_f;
    g_g.cfg.aux.temp_ref_C += (magcal_real_t)1.0;
    assert_int_equal(magcal_apply_aux(&g_g, b, u, (magcal_real_t)T, a, untouched), MAGCAL_ERR_CORRUPT_CONFIG);
    assert_true(untouched[0] == (magcal_real_t)7.0);
}

/* A filter with the first auxiliary channel only: apply_aux reads neither
 * the temperature nor the second channel (NaN accepted there) and gives
 * magcal_apply's field minus G1 a1; a NaN in the first channel is refused. */
static void test_apply_aux_one_channel(void **state)
{
    (void)state;
    if (!have_terms(3)) {
        skip();
    }
    synth_t gen;
    start(&g_f, MAGCAL_TERM_AUX1, &gen);
    run(&g_f, &gen, 300);
    magcal_estimate_t e;
    assert_int_equal(magcal_get_estimate(&g_f, &e), MAGCAL_OK);
    assert_int_equal(e.terms, MAGCAL_TERM_AUX1);
    const magcal_real_t b[3] = {(magcal_real_t)21000.0, (magcal_real_t)-14000.0, (magcal_real_t)30500.0};
    const magcal_real_t u[3] = {(magcal_real_t)0.3, (magcal_real_t)-0.8, (magcal_real_t)0.1};
    const magcal_real_t a[2] = {(magcal_real_t)2.5, (magcal_real_t)NAN};
    magcal_real_t y[3], y0[3];
    assert_int_equal(magcal_apply_aux(&g_f, b, u, (magcal_real_t)NAN, a, y), MAGCAL_OK);
    assert_int_equal(magcal_apply(&g_f, b, u, y0), MAGCAL_OK);
    for (int i = 0; i < 3; ++i) {
        const double want = R2D(y0[i]) - R2D(e.aux_G_nT[0][i]) * R2D(a[0]);
        assert_true(fabs(R2D(y[i]) - want) <= APPLY_TOL_NT * 10.0);
    }
    const magcal_real_t a_bad[2] = {(magcal_real_t)NAN, (magcal_real_t)0.0};
    assert_int_equal(magcal_apply_aux(&g_f, b, u, (magcal_real_t)20.0, a_bad, y), MAGCAL_ERR_ARG);
}

/* load, get_covariance and load_covariance in physical units with the
 * full n; load gives the terms their configured sigmas. */
static void test_load(void **state)
{
    (void)state;
    if (!have_terms(12)) {
        skip();
    }
    magcal_config_t c;
    config(&c, MAGCAL_TERMS_ALL);
    c.aux.temp_scale_C = (magcal_real_t)7.0; /* the normalisation must not show */
    c.aux.aux_scale[1] = (magcal_real_t)3.0;
    assert_int_equal(magcal_init(&g_f, &c), MAGCAL_OK);
    magcal_calibration_t cal;
    memset(&cal, 0, sizeof(cal));
    for (int i = 0; i < 3; ++i) {
        cal.bias_nT[i] = (magcal_real_t)(100.0 * (i + 1));
        cal.temp_bias_nT_C[i] = (magcal_real_t)(10.0 - 5.0 * i);
        cal.temp_D_C[i] = (magcal_real_t)(1e-4 * (i - 1));
        cal.aux_G_nT[0][i] = (magcal_real_t)(200.0 + i);
        cal.aux_G_nT[1][i] = (magcal_real_t)(-50.0 * i);
    }
    assert_int_equal(magcal_load(&g_f, &cal, (magcal_real_t)100.0, (magcal_real_t)0.01, (magcal_real_t)100.0),
                     MAGCAL_OK);
    magcal_estimate_t e;
    assert_int_equal(magcal_get_estimate(&g_f, &e), MAGCAL_OK);
    for (int i = 0; i < 3; ++i) {
        assert_true(fabs(e.temp_bias_nT_C[i] - cal.temp_bias_nT_C[i]) < 1e-3);
        assert_true(fabs(e.temp_D_C[i] - cal.temp_D_C[i]) < 1e-8);
        assert_true(fabs(e.aux_G_nT[1][i] - cal.aux_G_nT[1][i]) < 1e-2);
        assert_true(fabs(e.temp_bias_sigma_nT_C[i] - c.aux.init_temp_bias_sigma_nT_C) < 1e-2);
        assert_true(fabs(e.temp_D_sigma_C[i] - c.aux.init_temp_D_sigma_C) < 1e-7);
        assert_true(fabs(e.aux_G_sigma_nT[0][i] - c.aux.init_aux_G_sigma_nT) < 1e-1);
    }
    static magcal_real_t cov[N_ALL * N_ALL];
    assert_int_equal(magcal_get_covariance(&g_f, cov, (uint32_t)(N_ALL * N_ALL - 1)), MAGCAL_ERR_ARG);
    assert_int_equal(magcal_get_covariance(&g_f, cov, (uint32_t)(N_ALL * N_ALL)), MAGCAL_OK);
    assert_true(fabs(sqrt(R2D(cov[18 * N_ALL + 18])) - R2D(c.aux.init_temp_bias_sigma_nT_C)) < 1e-2); /* c_b first */
    /* a full covariance in physical units goes back in as it came out */
    cov[19 * N_ALL + 0] = cov[0 * N_ALL + 19] = (magcal_real_t)(0.3 * sqrt(R2D(cov[0]) * R2D(cov[19 * N_ALL + 19])));
    assert_int_equal(magcal_load_covariance(&g_f, &cal, cov, (uint32_t)(N_ALL * N_ALL - 1)), MAGCAL_ERR_ARG);
    assert_int_equal(magcal_load_covariance(&g_f, &cal, cov, (uint32_t)(N_ALL * N_ALL)), MAGCAL_OK);
    static magcal_real_t back[N_ALL * N_ALL];
    assert_int_equal(magcal_get_covariance(&g_f, back, (uint32_t)(N_ALL * N_ALL)), MAGCAL_OK);
    for (int i = 0; i < N_ALL * N_ALL; ++i) {
        assert_true(fabs(R2D(back[i] - cov[i])) <= 1e-4 * fabs(R2D(cov[i])) + 1e-12);
    }
    /* a term value beyond its plausibility bound is refused */
    cal.aux_G_nT[0][2] = (magcal_real_t)1e6;
    assert_int_equal(magcal_load(&g_f, &cal, (magcal_real_t)100.0, (magcal_real_t)0.01, (magcal_real_t)100.0),
                     MAGCAL_ERR_LOAD_VALUE);
}

/* Save and restore with terms: the same estimate; a filter with other
 * terms refuses the buffer (model byte n), one with another T0 too
 * (meaning hash). */
static void test_persistence(void **state)
{
    (void)state;
    if (!have_terms(6)) {
        skip();
    }
    synth_t gen;
    const unsigned terms = MAGCAL_TERM_TEMP_BIAS | MAGCAL_TERM_TEMP_SCALE;
    start(&g_f, terms, &gen);
    run(&g_f, &gen, 300);
    static uint8_t buf[8192];
    uint32_t len = 0u;
    assert_true(magcal_save_size(&g_f) <= sizeof(buf));
    assert_int_equal(magcal_save(&g_f, buf, (uint32_t)sizeof(buf), &len), MAGCAL_OK);
    magcal_config_t c;
    config(&c, terms);
    assert_int_equal(magcal_init(&g_g, &c), MAGCAL_OK);
    assert_int_equal(magcal_restore(&g_g, buf, len), MAGCAL_OK);
    magcal_estimate_t e0, e1;
    assert_int_equal(magcal_get_estimate(&g_f, &e0), MAGCAL_OK);
    assert_int_equal(magcal_get_estimate(&g_g, &e1), MAGCAL_OK);
    assert_memory_equal(e0.temp_bias_nT_C, e1.temp_bias_nT_C, sizeof(e0.temp_bias_nT_C));
    assert_memory_equal(e0.temp_D_sigma_C, e1.temp_D_sigma_C, sizeof(e0.temp_D_sigma_C));
    config(&c, MAGCAL_TERM_TEMP_BIAS);
    assert_int_equal(magcal_init(&g_g, &c), MAGCAL_OK);
    assert_int_equal(magcal_restore(&g_g, buf, len), MAGCAL_ERR_PERSIST_MODEL);
    config(&c, 0u);
    assert_int_equal(magcal_init(&g_g, &c), MAGCAL_OK);
    assert_int_equal(magcal_restore(&g_g, buf, len), MAGCAL_ERR_PERSIST_MODEL);
    config(&c, terms);
    c.aux.temp_ref_C = (magcal_real_t)25.0;
    assert_int_equal(magcal_init(&g_g, &c), MAGCAL_OK);
    assert_int_equal(magcal_restore(&g_g, buf, len), MAGCAL_ERR_PERSIST_CONFIG);
}

/* Upsets in the new fields: the held input (sealed with the estimate), the
 * layout in the derived constants, the term settings in the configuration. */
static void test_upsets(void **state)
{
    (void)state;
    if (!have_terms(12)) {
        skip();
    }
    synth_t gen;
    start(&g_f, MAGCAL_TERMS_ALL, &gen);
    run(&g_f, &gen, 200);
    uint8_t rec = 0u;
    /* the held temperature */
    uint8_t *p = (uint8_t *)&g_f.e.in_last[0];
    p[sizeof(magcal_real_t) - 1u] ^= 0x08u;
    magcal_estimate_t e;
    assert_int_equal(magcal_get_estimate(&g_f, &e), MAGCAL_ERR_CORRUPT_STATE);
    assert_int_equal(magcal_check(&g_f, &rec), MAGCAL_OK);
    assert_int_equal(rec, 1u);
    assert_int_equal(g_f.e.in_valid[0], 0u); /* the hold is dropped with the estimate */
    assert_int_equal(magcal_get_estimate(&g_f, &e), MAGCAL_OK);
    /* the hold's time */
    run(&g_f, &gen, 10);
    g_f.e.in_t_us[1] ^= (int64_t)1 << 40;
    assert_int_equal(magcal_check(&g_f, &rec), MAGCAL_OK);
    assert_int_equal(rec, 1u);
    /* the layout: a first index moved is found by the step's count check */
    run(&g_f, &gen, 10);
    g_f.k.lay.first[3] ^= 0x01u;
    magcal_sample_t s;
    sample_at(&gen, &s);
    magcal_result_t r;
    (void)magcal_step(&g_f, &s, &r);
    assert_true((r.flags & MAGCAL_FLAG_SEU_RECOVERED) != 0u);
    assert_int_equal(g_f.k.lay.first[3], 27u);
    /* the term bits of the configuration: not repairable from inside */
    g_f.cfg.aux.terms ^= 0x02u;
    assert_int_equal(magcal_check(&g_f, &rec), MAGCAL_ERR_CORRUPT_CONFIG);
    magcal_config_t c;
    config(&c, MAGCAL_TERMS_ALL);
    assert_int_equal(magcal_recover_config(&g_f, &c), MAGCAL_OK);
    assert_int_equal(magcal_check(&g_f, &rec), MAGCAL_OK);
    run(&g_f, &gen, 10);
    assert_int_equal(magcal_get_estimate(&g_f, &e), MAGCAL_OK);
}

/* No term enabled: the layout is the model's, the term fields read zero. */
static void test_terms_off(void **state)
{
    (void)state;
    synth_t gen;
    start(&g_f, 0u, &gen);
    run(&g_f, &gen, 50);
    magcal_estimate_t e;
    assert_int_equal(magcal_get_estimate(&g_f, &e), MAGCAL_OK);
    assert_int_equal(e.terms, 0u);
    assert_int_equal(e.determined, 0u);
    for (int i = 0; i < 3; ++i) {
        assert_true(e.temp_bias_nT_C[i] == 0 && e.temp_D_sigma_C[i] == 0 && e.aux_G_nT[1][i] == 0);
    }
    assert_int_equal(g_f.k.n, 18u);
    /* header, adaptation block (16 bytes and 6 scalars), x, P, meaning, used, CRC */
    assert_int_equal(magcal_save_size(&g_f), 16u + 16u + 24u * (uint32_t)sizeof(magcal_real_t) +
                                                 171u * (uint32_t)sizeof(magcal_real_t) + 12u + 4u + 4u);
}

/* With terms the convergence test takes b and the diagonal of D as
 * applied at the inputs in use (c_b, c_D, G included): a long run with
 * varying inputs converges. */
static void test_converged_with_temp_terms(void **state)
{
    (void)state;
    if (!have_terms(6)) {
        skip();
    }
    /* with c_D, and with a channel only (no term on D) */
    const unsigned sets[2] = {MAGCAL_TERM_TEMP_BIAS | MAGCAL_TERM_TEMP_SCALE, MAGCAL_TERM_AUX1};
    for (int k = 0; k < 2; ++k) {
        synth_t gen;
        start(&g_f, sets[k], &gen);
        run(&g_f, &gen, 3000);
        magcal_estimate_t e;
        assert_int_equal(magcal_get_estimate(&g_f, &e), MAGCAL_OK);
        assert_int_equal(e.converged, 1u);
    }
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_hold_and_rejects),
        cmocka_unit_test(test_aux_range),
        cmocka_unit_test(test_config),
        cmocka_unit_test(test_no_nan),
        cmocka_unit_test(test_estimate_and_apply),
        cmocka_unit_test(test_apply_aux_one_channel),
        cmocka_unit_test(test_converged_with_temp_terms),
        cmocka_unit_test(test_load),
        cmocka_unit_test(test_persistence),
        cmocka_unit_test(test_upsets),
        cmocka_unit_test(test_terms_off),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
