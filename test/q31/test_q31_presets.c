/* SPDX-License-Identifier: Apache-2.0 */
/* Fixed point against float32 on every shipped scenario preset (the .scn
 * files of host_sim/scenarios, run in memory): the final residual RMS (last
 * quarter of the run) of the fixed-point filter is within 10 % of the
 * float32 filter's and every parameter is within 2 float32 sigmas of the
 * float32 estimate.
 *
 * Both filters get the same configuration: model 18 with the preset's lag
 * when the torquers act (bdot, pwm), model 9 otherwise (tumble, slow),
 * sensor noise of the preset, defaults elsewhere (on slow, a tighter prior:
 * see run_preset). The fixed-point filter
 * sees the samples as a magnetometer gives them: counts of 10 nT (the
 * presets' LSB) in int32, duties in Q15, |H| in nT Q8; the float32 filter
 * gets the same values converted to nT and duty (the counts are exact, the
 * presets quantise to 10 nT).
 *
 * Conditioning check: a third filter, float32 again, gets |H| larger by one
 * Q8 LSB (1/256 nT). Where that alone moves a float32 parameter by more
 * than 1 sigma, the preset is ill-conditioned (as `slow` is with the
 * default prior), agreement in sigmas with float32 is not a property any
 * arithmetic can have, and the test would ask only that the fixed-point
 * residual is not more than 10 % above the float32 one. With the
 * configurations used here every preset is well conditioned. The test
 * prints every figure. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>

#include "hs_scenario.h"
#include "magcal/magcal.h"
#include "magcal/magcal_q31.h"

#define LSB_NT 10.0
#define RESIDUAL_TOLERANCE 0.10
#define SIGMA_TOLERANCE 2.0
#define CONDITIONING_SIGMA 1.0
#define SLOW_PRIOR_BIAS_NT 2000.0
#define SLOW_PRIOR_D 0.01
#define FINAL_FRACTION 4 /* residual over the last quarter of the samples */
#define Q8 256.0
#define Q30 1073741824.0
#define NMAX 18

typedef struct {
    magcal_filter_t f32;
    magcal_filter_t f32p; /* |H| + 1/256 nT */
    magcal_q31_filter_t q31;
    uint64_t from; /* first sample of the final window */
    double ss_f, ss_q;
    uint64_t n_f, n_q;
} run_t;

static int on_sample(const hs_sample_t *s, void *ctx)
{
    run_t *r = (run_t *)ctx;
    if (s->missing) {
        return 0;
    }
    magcal_sample_t fs;
    magcal_q31_sample_t qs;
    memset(&fs, 0, sizeof(fs));
    memset(&qs, 0, sizeof(qs));
    fs.t_us = (int64_t)llround(s->t_s * 1e6);
    qs.t_us = fs.t_us;
    for (int i = 0; i < 3; ++i) {
        qs.b_counts[i] = (int32_t)lround(s->b_nT[i] / LSB_NT);
        qs.duty_q15[i] = (int32_t)lround(s->duty[i] * MAGCAL_Q31_DUTY_ONE);
        fs.b_nT[i] = (magcal_real_t)(qs.b_counts[i] * LSB_NT);
        fs.duty[i] = (magcal_real_t)((double)qs.duty_q15[i] / MAGCAL_Q31_DUTY_ONE);
    }
    qs.href_nT_q8 = (uint32_t)lround(s->href_nT * Q8);
    fs.href_nT = (magcal_real_t)(qs.href_nT_q8 / Q8);
    magcal_sample_t fsp = fs;
    fsp.href_nT = (magcal_real_t)((qs.href_nT_q8 + 1u) / Q8);

    magcal_result_t fr, frp;
    magcal_q31_result_t qr;
    (void)magcal_step(&r->f32, &fs, &fr);
    (void)magcal_step(&r->f32p, &fsp, &frp);
    (void)magcal_q31_step(&r->q31, &qs, &qr);
    if (s->index >= r->from && !s->outlier && !s->saturated) {
        if (fr.flags & MAGCAL_FLAG_CAL_VALID) {
            r->ss_f += (double)fr.residual_nT * (double)fr.residual_nT;
            r->n_f++;
        }
        if (qr.flags & MAGCAL_FLAG_CAL_VALID) {
            const double res = qr.residual_nT_q8 / Q8;
            r->ss_q += res * res;
            r->n_q++;
        }
    }
    return 0;
}

/* State vector in physical units (nT, -, nT) with one-sigma. */
static int float_state(const magcal_filter_t *f, double v[NMAX], double sg[NMAX])
{
    magcal_estimate_t e;
    assert_int_equal(magcal_get_estimate(f, &e), MAGCAL_OK);
    int n = 0;
    for (int i = 0; i < 3; ++i, ++n) {
        v[n] = (double)e.bias_nT[i];
        sg[n] = (double)e.bias_sigma_nT[i];
    }
    for (int i = 0; i < 6; ++i, ++n) {
        v[n] = (double)e.D[i];
        sg[n] = (double)e.D_sigma[i];
    }
    if (e.model == MAGCAL_MODEL_18) {
        for (int i = 0; i < 9; ++i, ++n) {
            v[n] = (double)e.K_nT[i / 3][i % 3];
            sg[n] = (double)e.K_sigma_nT[i / 3][i % 3];
        }
    }
    return n;
}

static void q31_state(const magcal_q31_filter_t *f, double v[NMAX], double sg[NMAX])
{
    magcal_q31_estimate_t e;
    assert_int_equal(magcal_q31_get_estimate(f, &e), MAGCAL_OK);
    int n = 0;
    for (int i = 0; i < 3; ++i, ++n) {
        v[n] = e.bias_nT_q8[i] / Q8;
        sg[n] = e.bias_sigma_nT_q8[i] / Q8;
    }
    for (int i = 0; i < 6; ++i, ++n) {
        v[n] = e.D_q30[i] / Q30;
        sg[n] = e.D_sigma_q30[i] / Q30;
    }
    if (e.model == MAGCAL_MODEL_18) {
        for (int i = 0; i < 9; ++i, ++n) {
            v[n] = e.K_nT_q8[i / 3][i % 3] / Q8;
            sg[n] = e.K_sigma_nT_q8[i / 3][i % 3] / Q8;
        }
    }
}

/* max_i |a_i - b_i| / sigma_i */
static double max_sigmas(const double *a, const double *b, const double *sg, int n, int *at)
{
    double worst = 0.0;
    for (int i = 0; i < n; ++i) {
        const double d = fabs(a[i] - b[i]) / sg[i];
        if (d > worst) {
            worst = d;
            *at = i;
        }
    }
    return worst;
}

static void run_preset(const char *name)
{
    char path[1024], err[256];
    const char *root = getenv("MAGCAL_SOURCE_DIR");
    assert_non_null(root);
    snprintf(path, sizeof(path), "%s/host_sim/scenarios/%s.scn", root, name);
    hs_scenario_t sc;
    hs_scenario_defaults(&sc);
    assert_int_equal(hs_scenario_load_file(path, &sc, err, sizeof(err)), 0);
    assert_true(fabs(sc.lsb_nT - LSB_NT) < 1e-9);

    const int torquers = (sc.mode == HS_MODE_BDOT || sc.mode == HS_MODE_PWM);
    const magcal_model_t model = torquers ? MAGCAL_MODEL_18 : MAGCAL_MODEL_9;
    run_t *r = calloc(1, sizeof(*r));
    assert_non_null(r);

    magcal_config_t fc;
    magcal_q31_config_t qc;
    assert_int_equal(magcal_config_default(&fc, model), MAGCAL_OK);
    assert_int_equal(magcal_q31_config_default(&qc, model), MAGCAL_OK);
    fc.duty_lag = (uint8_t)sc.lag;
    qc.duty_lag = (uint8_t)sc.lag;
    /* Like against like: the arithmetic of the estimator is compared, so
     * both run without the self-checks and the adaptation that change the
     * estimate (tested in test_q31_adapt.c). */
    fc.jump_window = 0u;
    fc.spike_threshold = 0;
    fc.noise_window = 0u;
    fc.drift_window = 0u;
    qc.jump_window = 0u;
    qc.spike_threshold_q16 = 0u;
    qc.noise_window = 0u;
    qc.drift_window = 0u;
    for (int i = 0; i < 3; ++i) {
        fc.sensor_noise_nT[i] = (magcal_real_t)sc.noise_nT[i];
        qc.sensor_noise_nT[i] = (uint32_t)lround(sc.noise_nT[i]);
    }
    if (sc.mode == HS_MODE_SLOW) {
        /* With the default 5,000 nT / 0.05 prior the cold-started filter is
         * chaotic on slow rotation (float32 moves 167 sigma under a 1/256 nT
         * change of |H|; docs/accuracy.md): compare both with a prior of
         * 2,000 nT / 0.01, as from a ground calibration, where they are well
         * conditioned and the full criterion applies. */
        fc.init_bias_sigma_nT = (magcal_real_t)SLOW_PRIOR_BIAS_NT;
        qc.init_bias_sigma_nT = (uint32_t)SLOW_PRIOR_BIAS_NT;
        fc.init_d_sigma = (magcal_real_t)SLOW_PRIOR_D;
        qc.init_d_sigma_q30 = (uint32_t)lround(SLOW_PRIOR_D * 1073741824.0);
    }
    qc.lsb_nT_q16 = (uint32_t)lround(LSB_NT * 65536.0);
    qc.sensor_range_counts = (uint32_t)lround(sc.range_nT / LSB_NT);
    fc.sensor_range_nT = (magcal_real_t)sc.range_nT;
    assert_int_equal(magcal_init(&r->f32, &fc), MAGCAL_OK);
    assert_int_equal(magcal_init(&r->f32p, &fc), MAGCAL_OK);
    assert_int_equal(magcal_q31_init(&r->q31, &qc), MAGCAL_OK);

    const uint64_t n_samples = (uint64_t)(sc.duration_s * sc.rate_hz);
    r->from = n_samples - n_samples / FINAL_FRACTION;
    assert_int_equal(hs_scenario_run(&sc, on_sample, r, NULL, err, sizeof(err)), 0);

    double fv[NMAX], fs[NMAX], pv[NMAX], ps[NMAX], qv[NMAX], qs[NMAX];
    const int n = float_state(&r->f32, fv, fs);
    (void)float_state(&r->f32p, pv, ps);
    q31_state(&r->q31, qv, qs);
    int at_q = 0, at_p = 0;
    const double worst = max_sigmas(qv, fv, fs, n, &at_q);
    const double spread = max_sigmas(pv, fv, fs, n, &at_p);
    assert_true(r->n_f > 0 && r->n_q > 0);
    const double rms_f = sqrt(r->ss_f / (double)r->n_f);
    const double rms_q = sqrt(r->ss_q / (double)r->n_q);
    const int conditioned = spread <= CONDITIONING_SIGMA;
    printf("[ preset   ] %-9s model %2d  residual rms f32 %8.2f q31 %8.2f nT (%+6.2f %%)  max |q31 - f32| %7.3f sigma"
           " (state %2d)  f32 under a 1/256 nT |H| change: %7.3f sigma%s\n",
           name, (int)model, rms_f, rms_q, 100.0 * (rms_q - rms_f) / rms_f, worst, at_q, spread,
           conditioned ? "" : "  (ill-conditioned)");
    for (int i = 0; i < n; ++i) {
        printf("[          ]   state %2d  f32 %12.5f +/- %10.5f   q31 %12.5f +/- %10.5f   (%+6.3f sigma)\n", i, fv[i],
               fs[i], qv[i], qs[i], (qv[i] - fv[i]) / fs[i]);
    }
    free(r);
    if (conditioned) {
        assert_true(fabs(rms_q - rms_f) <= RESIDUAL_TOLERANCE * rms_f);
        assert_true(worst <= SIGMA_TOLERANCE);
    } else {
        assert_true(rms_q <= (1.0 + RESIDUAL_TOLERANCE) * rms_f);
    }
}

static void test_tumble(void **state)
{
    (void)state;
    run_preset("tumble");
}

static void test_slow(void **state)
{
    (void)state;
    run_preset("slow");
}

static void test_bdot(void **state)
{
    (void)state;
    run_preset("bdot");
}

static void test_pwm_lag1(void **state)
{
    (void)state;
    run_preset("pwm_lag1");
}

static void test_faults(void **state)
{
    (void)state;
    run_preset("faults");
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_tumble), cmocka_unit_test(test_slow), cmocka_unit_test(test_bdot),
        cmocka_unit_test(test_pwm_lag1), cmocka_unit_test(test_faults),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
