/* SPDX-License-Identifier: Apache-2.0 */
/* The batch initialiser's screen of the term inputs (src/magcal_batch.c
 * screen_inputs, magcal_batch_get_info).
 * 1. The screen of c_D (the temperature coefficients of
 * the diagonal of D, MAGCAL_TERM_TEMP_SCALE; src/magcal_batch.c
 * screen_inputs): a temperature that varies beyond opts.min_temp_sd_C
 * but whose information on c_D cannot beat the prior
 * (4 W |B|^4 s_tau^2 sigma_cD^2 below 5 var_nominal: a small swing and a
 * tight prior, or a short log) is screened as idle: the term is dropped
 * and reported (terms_idle, terms_dropped), c_D held at its configured
 * initial value, the rest solved. The whole log with the default prior
 * keeps the term.
 * 2. A channel that moves only with another input: dropped, not idle.
 * Synthetic data of known truth (test/support/synth.h, fixed seed; the
 * true terms are 0). */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include <cmocka.h>

#include "magcal/magcal.h"
#include "magcal/magcal_batch.h"
#include "synth.h"

#define SEED 83u
#define SAMPLES 1500
#define SHORT_SAMPLES 250 /* about 0.72 C of temperature sd: beyond min_temp_sd_C, too little to beat the prior */
#define RATE_DEG_S 10.0   /* tumbling fast enough for the short log's rotation test */
#define TEMP_BASE_C 20.0
#define TEMP_PERIOD 600 /* samples of one triangle of temperature */
#define TEMP_SPAN_C 3.0 /* standard deviation of the triangle: span / sqrt(12), about 0.87 C */
/* priors of c_D (1/C): tight (the swing cannot beat it) and the default */
#define CD_SIGMA_TIGHT 1e-6
#define CD_PRIOR_C 2e-5 /* initial c_D: held there when dropped */
/* the copied channel: aux1 = gain (T - T0) + offset, a 30 C swing */
#define COPY_SPAN_C 30.0
#define COPY_GAIN 0.05
#define COPY_OFFSET 0.3
#define CB_PRIOR_NT_C 1.5 /* priors of c_b and G1, to see the dropped one held */
#define G_PRIOR_NT 40.0
#define BIAS_TOL_NT 100.0 /* the bias solved anyway (truth of synth_default_truth) */

static magcal_batch_t batch;

static void run(magcal_real_t cd_sigma, int samples, magcal_batch_info_t *info, magcal_calibration_t *cal,
                magcal_config_t *cfg)
{
    assert_int_equal(magcal_config_default(cfg, MAGCAL_MODEL_9), MAGCAL_OK);
    cfg->aux.terms = (uint8_t)MAGCAL_TERM_TEMP_SCALE;
    cfg->aux.temp_ref_C = (magcal_real_t)TEMP_BASE_C;
    cfg->aux.init_temp_D_sigma_C = cd_sigma;
    for (int i = 0; i < 3; ++i) {
        cfg->aux.init_temp_D_C[i] = (magcal_real_t)CD_PRIOR_C;
    }
    assert_int_equal(magcal_batch_init(&batch, cfg, NULL), MAGCAL_OK);
    synth_config_t sc;
    synth_t gen;
    synth_default_config(&sc, SEED, 0);
    sc.duty_hold_s = 0.0;
    sc.rate_deg_s = RATE_DEG_S;
    synth_init(&gen, &sc);
    for (int k = 0; k < samples; ++k) {
        synth_sample_t s;
        synth_next(&gen, &s);
        magcal_sample_t m;
        memset(&m, 0, sizeof(m));
        m.t_us = s.t_us;
        for (int i = 0; i < 3; ++i) {
            m.b_nT[i] = (magcal_real_t)s.b_nT[i];
        }
        m.href_nT = (magcal_real_t)s.href_nT;
        const double ph = (double)(k % TEMP_PERIOD) / (double)TEMP_PERIOD;
        m.temp_C = (magcal_real_t)(TEMP_BASE_C + TEMP_SPAN_C * (ph < 0.5 ? 2.0 * ph : 2.0 - 2.0 * ph));
        assert_int_equal(magcal_batch_add(&batch, &m), MAGCAL_OK);
    }
    assert_int_equal(magcal_batch_solve(&batch, cal, NULL, 0u), MAGCAL_OK);
    assert_int_equal(magcal_batch_get_info(&batch, info), MAGCAL_OK);
}

/* c_D screened as idle though the temperature varies: info, the solve OK,
 * c_D at its prior, the bias solved. */
static void expect_cd_dropped(const magcal_batch_info_t *info, const magcal_calibration_t *cal,
                              const magcal_config_t *cfg)
{
    magcal_batch_options_t o;
    assert_int_equal(magcal_batch_options_default(&o), MAGCAL_OK);
    synth_truth_t truth;
    synth_default_truth(&truth, 0);
    /* the spread is there: it is the information that fails */
    assert_true(info->temp_sd_C >= o.min_temp_sd_C);
    assert_int_equal(info->terms_idle, MAGCAL_TERM_TEMP_SCALE);
    assert_int_equal(info->terms_dropped, MAGCAL_TERM_TEMP_SCALE);
    for (int i = 0; i < 3; ++i) {
        assert_true(cal->temp_D_C[i] == cfg->aux.init_temp_D_C[i]); /* held at its prior */
        assert_true(fabs((double)cal->bias_nT[i] - truth.bias_nT[i]) < BIAS_TOL_NT);
    }
}

/* A short log (the swing of temperature below half a period) with the
 * default prior, and the whole log with a tight prior: both dropped; the
 * whole log with the default prior: kept. */
static void test_cd_without_information_dropped(void **state)
{
    (void)state;
    if (MAGCAL_MAX_TERM_STATES_COMPILED < 3 || MAGCAL_MAX_STATES < (int)MAGCAL_MODEL_9 + 3) {
        skip(); /* a build without (enough) term states */
    }
    magcal_batch_info_t info;
    magcal_calibration_t cal;
    magcal_config_t cfg, def;
    assert_int_equal(magcal_config_default(&def, MAGCAL_MODEL_9), MAGCAL_OK);

    run(def.aux.init_temp_D_sigma_C, SHORT_SAMPLES, &info, &cal, &cfg);
    print_message("%d samples, c_D prior %.0e: temperature sd %.2f C, terms idle 0x%x, dropped 0x%x\n", SHORT_SAMPLES,
                  (double)def.aux.init_temp_D_sigma_C, (double)info.temp_sd_C, (unsigned)info.terms_idle,
                  (unsigned)info.terms_dropped);
    expect_cd_dropped(&info, &cal, &cfg);

    run((magcal_real_t)CD_SIGMA_TIGHT, SAMPLES, &info, &cal, &cfg);
    print_message("%d samples, c_D prior %.0e: temperature sd %.2f C, terms idle 0x%x, dropped 0x%x\n", SAMPLES,
                  CD_SIGMA_TIGHT, (double)info.temp_sd_C, (unsigned)info.terms_idle, (unsigned)info.terms_dropped);
    expect_cd_dropped(&info, &cal, &cfg);

    run(def.aux.init_temp_D_sigma_C, SAMPLES, &info, &cal, &cfg);
    print_message("%d samples, c_D prior %.0e: terms idle 0x%x, dropped 0x%x\n", SAMPLES,
                  (double)def.aux.init_temp_D_sigma_C, (unsigned)info.terms_idle, (unsigned)info.terms_dropped);
    assert_int_equal(info.terms_idle, 0u);
    assert_int_equal(info.terms_dropped, 0u);
    for (int i = 0; i < 3; ++i) {
        assert_true(isfinite((double)cal.temp_D_C[i]));
        assert_true(cal.temp_D_C[i] != cfg.aux.init_temp_D_C[i]);
    }
}

/* A channel that moves, but only with another input (aux1 a linear
 * function of the temperature): the second of the two in the screen's
 * order carries no information of its own beyond min_info_ratio, so its
 * term is dropped (terms_dropped) but not reported idle (its spread is
 * there), held at its prior; the first is kept and solved. */
static void test_copied_channel_dropped_not_idle(void **state)
{
    (void)state;
    if (MAGCAL_MAX_TERM_STATES_COMPILED < 6 || MAGCAL_MAX_STATES < (int)MAGCAL_MODEL_9 + 6) {
        skip(); /* a build without (enough) term states */
    }
    magcal_config_t cfg;
    assert_int_equal(magcal_config_default(&cfg, MAGCAL_MODEL_9), MAGCAL_OK);
    cfg.aux.terms = (uint8_t)(MAGCAL_TERM_TEMP_BIAS | MAGCAL_TERM_AUX1);
    cfg.aux.temp_ref_C = (magcal_real_t)TEMP_BASE_C;
    for (int i = 0; i < 3; ++i) {
        cfg.aux.init_temp_bias_nT_C[i] = (magcal_real_t)CB_PRIOR_NT_C;
        cfg.aux.init_aux_G_nT[0][i] = (magcal_real_t)G_PRIOR_NT;
    }
    assert_int_equal(magcal_batch_init(&batch, &cfg, NULL), MAGCAL_OK);
    synth_config_t sc;
    synth_t gen;
    synth_default_config(&sc, SEED, 0);
    sc.duty_hold_s = 0.0;
    sc.rate_deg_s = RATE_DEG_S;
    synth_init(&gen, &sc);
    for (int k = 0; k < SAMPLES; ++k) {
        synth_sample_t s;
        synth_next(&gen, &s);
        magcal_sample_t m;
        memset(&m, 0, sizeof(m));
        m.t_us = s.t_us;
        for (int i = 0; i < 3; ++i) {
            m.b_nT[i] = (magcal_real_t)s.b_nT[i];
        }
        m.href_nT = (magcal_real_t)s.href_nT;
        const double ph = (double)(k % TEMP_PERIOD) / (double)TEMP_PERIOD;
        const double t = TEMP_BASE_C + COPY_SPAN_C * (ph < 0.5 ? 2.0 * ph : 2.0 - 2.0 * ph);
        m.temp_C = (magcal_real_t)t;
        m.aux[0] = (magcal_real_t)(COPY_GAIN * (t - TEMP_BASE_C) + COPY_OFFSET);
        assert_int_equal(magcal_batch_add(&batch, &m), MAGCAL_OK);
    }
    magcal_calibration_t cal;
    magcal_batch_info_t info;
    assert_int_equal(magcal_batch_solve(&batch, &cal, NULL, 0u), MAGCAL_OK);
    assert_int_equal(magcal_batch_get_info(&batch, &info), MAGCAL_OK);
    print_message("aux1 = %.2f (T - T0) + %.1f: terms dropped 0x%x, idle 0x%x; temperature sd %.2f C, aux1 sd %.3f\n",
                  COPY_GAIN, COPY_OFFSET, (unsigned)info.terms_dropped, (unsigned)info.terms_idle,
                  (double)info.temp_sd_C, (double)info.aux_sd[0]);
    /* exactly one of the two dropped, neither idle */
    const unsigned both = MAGCAL_TERM_TEMP_BIAS | MAGCAL_TERM_AUX1;
    assert_true(info.terms_dropped == MAGCAL_TERM_TEMP_BIAS || info.terms_dropped == MAGCAL_TERM_AUX1);
    assert_int_equal(info.terms_idle, 0u);
    assert_true((info.terms_dropped & both) != both);
    for (int i = 0; i < 3; ++i) {
        if (info.terms_dropped == MAGCAL_TERM_AUX1) {
            assert_true(cal.aux_G_nT[0][i] == cfg.aux.init_aux_G_nT[0][i]);
            assert_true(cal.temp_bias_nT_C[i] != cfg.aux.init_temp_bias_nT_C[i]);
        } else {
            assert_true(cal.temp_bias_nT_C[i] == cfg.aux.init_temp_bias_nT_C[i]);
            assert_true(cal.aux_G_nT[0][i] != cfg.aux.init_aux_G_nT[0][i]);
        }
    }
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_cd_without_information_dropped),
        cmocka_unit_test(test_copied_channel_dropped_not_idle),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
