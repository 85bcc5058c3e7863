/* SPDX-License-Identifier: Apache-2.0 */
/* The fixed-point filter's divergence inflation with variances near the
 * top of their range (src/magcal_q31.c inflate_covariance): after
 * divergence_rejects outliers in a row every variance is multiplied by
 * divergence_inflation, capped at its initial value p0. Early in a run
 * (150 samples) some variances lie between p0 / inflation and p0 (they go
 * to p0 exactly), K of a model-12 filter whose torquers never run is
 * still at p0 (it stays there), and the others are scaled by the
 * inflation. Synthetic data of known truth (test/support/synth.h, fixed
 * seed), as test_q31_filter's test_divergence_and_reset (which inflates
 * a converged filter: every variance far below p0 / inflation). */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include <cmocka.h>

#include "magcal/magcal_q31.h"
#include "synth.h"

#define LSB_NT 0.5 /* 1 count = 0.5 nT */
#define LSB_Q16 32768u
#define Q8 256.0
#define Q30 1073741824.0
#define SEED 4545u
#define WARMUP 150
#define HREF_OFFSET_NT 8000.0 /* every sample far beyond the gate */
#define REL_TOL 0.01          /* Q8 / Q30 rounding of the sigmas and of the square root of the inflation */
#define N_STATES 12

static magcal_q31_filter_t g_filt; /* large: static, not on the (target) stack */

static void to_q31(const synth_sample_t *in, magcal_q31_sample_t *out)
{
    out->t_us = in->t_us;
    for (int i = 0; i < 3; ++i) {
        out->b_counts[i] = (int32_t)lround(in->b_nT[i] / LSB_NT);
        out->duty_q15[i] = (int32_t)lround(in->duty[i] * MAGCAL_Q31_DUTY_ONE);
    }
    out->href_nT_q8 = (uint32_t)lround(in->href_nT * Q8);
}

/* sigma / prior of the 12 states: b, D, K diagonal */
static void sigma_ratios(const magcal_q31_estimate_t *e, const magcal_q31_config_t *c, double r[N_STATES])
{
    for (int i = 0; i < 3; ++i) {
        r[i] = (double)e->bias_sigma_nT_q8[i] / Q8 / (double)c->init_bias_sigma_nT;
        r[9 + i] = (double)e->K_sigma_nT_q8[i][i] / Q8 / (double)c->init_k_sigma_nT;
    }
    for (int i = 0; i < 6; ++i) {
        r[3 + i] = (double)e->D_sigma_q30[i] / Q30 / ((double)c->init_d_sigma_q30 / Q30);
    }
}

static void test_inflation_capped_at_prior(void **state)
{
    (void)state;
    synth_config_t sc;
    synth_t gen;
    synth_default_config(&sc, SEED, 0);
    sc.duty_hold_s = 0.0; /* the torquers never run: K stays at its prior */
    synth_init(&gen, &sc);
    magcal_q31_config_t c;
    assert_int_equal(magcal_q31_config_default(&c, MAGCAL_MODEL_12), MAGCAL_OK);
    c.lsb_nT_q16 = LSB_Q16;
    c.sensor_range_counts = 200000u; /* 100,000 nT */
    c.ref_sigma_nT = 0u;
    /* the run of outliers would also be a bias jump and raise the learnt
     * noise scale: this test is about the inflation */
    c.jump_window = 0u;
    c.noise_window = 0u;
    assert_int_equal(magcal_q31_init(&g_filt, &c), MAGCAL_OK);
    synth_sample_t in;
    magcal_q31_sample_t s;
    magcal_q31_result_t r;
    for (int k = 0; k < WARMUP; ++k) {
        synth_next(&gen, &in);
        to_q31(&in, &s);
        (void)magcal_q31_step(&g_filt, &s, &r);
    }
    magcal_q31_estimate_t e0, e1;
    assert_int_equal(magcal_q31_get_estimate(&g_filt, &e0), MAGCAL_OK);
    int inflated_at = -1;
    for (int k = 0; k < (int)c.divergence_rejects; ++k) {
        synth_next(&gen, &in);
        in.href_nT += HREF_OFFSET_NT;
        to_q31(&in, &s);
        assert_int_equal(magcal_q31_step(&g_filt, &s, &r), MAGCAL_REJ_OUTLIER);
        if ((r.flags & MAGCAL_FLAG_COV_INFLATED) != 0u) {
            inflated_at = k;
        }
    }
    assert_int_equal(inflated_at, (int)c.divergence_rejects - 1);
    assert_int_equal(magcal_q31_get_estimate(&g_filt, &e1), MAGCAL_OK);
    double r0[N_STATES], r1[N_STATES];
    sigma_ratios(&e0, &c, r0);
    sigma_ratios(&e1, &c, r1);
    const double grow = sqrt((double)c.divergence_inflation);
    int at_prior = 0, capped = 0, scaled = 0;
    for (int i = 0; i < N_STATES; ++i) {
        print_message("state %2d: sigma / prior %.4f -> %.4f\n", i, r0[i], r1[i]);
        if (r0[i] >= 1.0 - REL_TOL) {
            at_prior++; /* stays at its prior */
            assert_true(fabs(r1[i] - 1.0) < REL_TOL);
        } else if (r0[i] * grow > 1.0) {
            capped++; /* between p0 / inflation and p0: to p0 */
            assert_true(fabs(r1[i] - 1.0) < REL_TOL);
        } else {
            scaled++;
            assert_true(fabs(r1[i] / r0[i] - grow) < REL_TOL * grow);
        }
    }
    print_message("inflation %u: %d states at the prior, %d capped there, %d scaled by %.0f\n",
                  (unsigned)c.divergence_inflation, at_prior, capped, scaled, grow);
    assert_true(at_prior >= 3); /* K */
    assert_true(capped > 0);
    assert_true(scaled > 0);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_inflation_capped_at_prior),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
