/* SPDX-License-Identifier: Apache-2.0 */
/* The fixed-point filter with a D random walk far beyond its prior
 * (src/magcal_q31.c derive, rate_times_us, add_process_noise): the walk
 * per sqrt(s) relative to the prior sigma is held at 1 in Q31 (the ratio
 * d_rw_p_sqrt_s / init_d_sigma beyond 2^44, here UINT32_MAX pico per
 * sqrt(s) against a prior of 1e-4), and its variance over a gap of
 * minutes saturates; the configuration is valid (d_rw_p_sqrt_s has no
 * upper limit). Every step returns a documented
 * status, D's sigma is refilled to its prior and never beyond it (so the
 * filter never converges), the estimate stays physical and the bias is
 * still estimated (the truth has D = 0). Synthetic data
 * of known truth (test/support/synth.h, fixed seed). */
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
#define SEED 4646u
#define SAMPLES 600
#define D_SIGMA 1e-4
#define GAP_AT 300 /* a gap of GAP_S before this sample */
#define GAP_S 600
#define REL_TOL 0.01      /* Q30 rounding of the reported sigma */
#define BIAS_TOL_NT 100.0 /* 100 nT noise, a few hundred samples */
#define D_REFILLED 0.8    /* D sigma after an update at least this share of the prior */
#define US_PER_S 1000000LL

static magcal_q31_filter_t g_filt; /* large: static, not on the (target) stack */

static void to_q31(const synth_sample_t *in, int64_t t_us, magcal_q31_sample_t *out)
{
    out->t_us = t_us;
    for (int i = 0; i < 3; ++i) {
        out->b_counts[i] = (int32_t)lround(in->b_nT[i] / LSB_NT);
        out->duty_q15[i] = (int32_t)lround(in->duty[i] * MAGCAL_Q31_DUTY_ONE);
    }
    out->href_nT_q8 = (uint32_t)lround(in->href_nT * Q8);
}

static void test_saturated_d_walk(void **state)
{
    (void)state;
    synth_config_t sc;
    synth_t gen;
    synth_default_config(&sc, SEED, 0);
    sc.duty_hold_s = 0.0;
    memset(sc.truth.D, 0, sizeof(sc.truth.D)); /* D = 0: the tight prior holds the truth */
    synth_init(&gen, &sc);
    magcal_q31_config_t c;
    assert_int_equal(magcal_q31_config_default(&c, MAGCAL_MODEL_9), MAGCAL_OK);
    c.lsb_nT_q16 = LSB_Q16;
    c.sensor_range_counts = 200000u; /* 100,000 nT */
    c.ref_sigma_nT = 0u;
    c.init_d_sigma_q30 = (uint32_t)(D_SIGMA * Q30);
    c.conv_d_sigma_q30 = c.init_d_sigma_q30 / 2u;
    c.d_rw_p_sqrt_s = UINT32_MAX;
    assert_int_equal(magcal_q31_init(&g_filt, &c), MAGCAL_OK);
    int64_t t_us = 0;
    int used = 0;
    double worst_d_ratio = 0.0, least_d_ratio = INFINITY;
    for (int k = 0; k < SAMPLES; ++k) {
        synth_sample_t in;
        synth_next(&gen, &in);
        t_us += US_PER_S + ((k == GAP_AT) ? GAP_S * US_PER_S : 0);
        magcal_q31_sample_t s;
        to_q31(&in, t_us, &s);
        magcal_q31_result_t r;
        const magcal_status_t st = magcal_q31_step(&g_filt, &s, &r);
        assert_true(st == MAGCAL_OK || (st <= MAGCAL_REJ_B_NONFINITE && st >= MAGCAL_REJ_LAST));
        used += st == MAGCAL_OK;
        magcal_q31_estimate_t e;
        assert_int_equal(magcal_q31_get_estimate(&g_filt, &e), MAGCAL_OK);
        for (int i = 0; i < 6; ++i) {
            const double ratio = (double)e.D_sigma_q30[i] / (double)c.init_d_sigma_q30;
            worst_d_ratio = fmax(worst_d_ratio, ratio);
            least_d_ratio = fmin(least_d_ratio, ratio);
            assert_true(fabs(e.D_q30[i] / Q30) < 1.0); /* inside the eigenvalue bounds */
        }
        assert_int_equal(e.converged, 0); /* D's sigma never falls below half its prior */
    }
    magcal_q31_estimate_t e;
    assert_int_equal(magcal_q31_get_estimate(&g_filt, &e), MAGCAL_OK);
    print_message("D walk saturated: %d of %d used; D sigma / prior %.3f .. %.3f; bias %.0f %.0f %.0f nT\n", used,
                  SAMPLES, least_d_ratio, worst_d_ratio, e.bias_nT_q8[0] / Q8, e.bias_nT_q8[1] / Q8,
                  e.bias_nT_q8[2] / Q8);
    assert_true(used > SAMPLES / 2);
    /* the walk refills D's variance to the prior before every update,
     * never beyond it; one update takes only a share of it */
    assert_true(worst_d_ratio <= 1.0 + REL_TOL);
    assert_true(least_d_ratio > D_REFILLED);
    for (int i = 0; i < 3; ++i) {
        assert_true(fabs(e.bias_nT_q8[i] / Q8 - sc.truth.bias_nT[i]) < BIAS_TOL_NT);
    }
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_saturated_d_walk),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
