/* SPDX-License-Identifier: Apache-2.0 */
/* Divergence handling: after convergence, a bias step far beyond the gate
 * makes most samples outliers. With the default divergence handling the
 * covariance is inflated after a run of rejections and the new bias is
 * tracked; with it disabled the filter would reject forever. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include <cmocka.h>

#include "magcal/magcal.h"
#include "synth.h"

#define STEP_AT_S 3000.0
#define STEP_NT 4000.0
#define N_SAMPLES 9000

typedef struct {
    uint32_t used_after_step;
    uint32_t outliers_after_step;
    uint32_t inflations;
    double final_error_sigma; /* worst |b - b_true| / sigma over the axes */
} outcome_t;

static void run(uint32_t divergence_rejects, outcome_t *out)
{
    synth_config_t sc;
    synth_t gen;
    synth_default_config(&sc, 5u, 0);
    sc.duty_hold_s = 0.0;
    sc.step_period_s = STEP_AT_S; /* first step at 3000 s, the next one after the run */
    sc.step_nT = STEP_NT;
    synth_init(&gen, &sc);
    magcal_config_t cfg;
    magcal_filter_t f;
    magcal_config_default(&cfg, MAGCAL_MODEL_9);
    cfg.ref_sigma_nT = 0;
    cfg.divergence_rejects = divergence_rejects;
    /* The mechanism under test alone: the jump and reading tests (which
     * would see the step first, test_adapt) are off. */
    cfg.jump_window = 0u;
    cfg.spike_threshold = 0;
    cfg.noise_window = 0u;
    cfg.drift_window = 0u;
    assert_int_equal(magcal_init(&f, &cfg), MAGCAL_OK);
    memset(out, 0, sizeof(*out));
    synth_sample_t s;
    for (int k = 0; k < N_SAMPLES; ++k) {
        synth_next(&gen, &s);
        magcal_sample_t m = {s.t_us, {0, 0, 0}, {0, 0, 0}, (magcal_real_t)s.href_nT, 0, NAN, {NAN, NAN}};
        for (int i = 0; i < 3; ++i) {
            m.b_nT[i] = (magcal_real_t)s.b_nT[i];
        }
        magcal_result_t r;
        const magcal_status_t st = magcal_step(&f, &m, &r);
        if ((double)k >= STEP_AT_S) {
            out->used_after_step += (st == MAGCAL_OK);
            out->outliers_after_step += (st == MAGCAL_REJ_OUTLIER);
        }
        if ((double)k == STEP_AT_S - 1.0) {
            magcal_estimate_t e;
            magcal_get_estimate(&f, &e);
            assert_true(e.converged); /* converged before the step */
        }
    }
    magcal_estimate_t e;
    magcal_counters_t c;
    magcal_get_estimate(&f, &e);
    magcal_get_counters(&f, &c);
    out->inflations = c.inflations;
    for (int i = 0; i < 3; ++i) {
        const double z = fabs((double)e.bias_nT[i] - s.bias_nT[i]) / (double)e.bias_sigma_nT[i];
        out->final_error_sigma = fmax(out->final_error_sigma, z);
    }
}

static void test_bias_step_is_tracked(void **state)
{
    (void)state;
    outcome_t o;
    run(30u, &o);
    print_message("with divergence handling: %u used, %u outliers after the step, %u inflations, "
                  "final bias error %.2f sigma\n",
                  (unsigned)o.used_after_step, (unsigned)o.outliers_after_step, (unsigned)o.inflations,
                  o.final_error_sigma);
    assert_true(o.inflations >= 1u);
    assert_true(o.final_error_sigma <= 3.0);
    assert_true(o.used_after_step > (uint32_t)(0.9 * (N_SAMPLES - STEP_AT_S)));
}

static void test_without_handling_rejects_forever(void **state)
{
    (void)state;
    outcome_t o;
    run(UINT32_MAX, &o);
    print_message("without: %u used, %u outliers after the step, final bias error %.1f sigma\n",
                  (unsigned)o.used_after_step, (unsigned)o.outliers_after_step, o.final_error_sigma);
    assert_int_equal(o.inflations, 0u);
    /* Most samples are gated out and the few that pass cannot move a
     * confident estimate to the new bias. */
    assert_true(o.outliers_after_step > (uint32_t)(0.5 * (N_SAMPLES - STEP_AT_S)));
    assert_true(o.final_error_sigma > 10.0);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_bias_step_is_tracked),
        cmocka_unit_test(test_without_handling_rejects_forever),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
