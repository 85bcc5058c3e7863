/* SPDX-License-Identifier: Apache-2.0 */
/* The noise adaptation's scaling of the covariance when a variance would
 * leave its range (src/magcal_filter.c apply_adapt): the learnt noise
 * scale f multiplies P by the change of f^2, unless a scaled variance
 * would leave [lo, hi] (the ranges of the initial sigmas, magcal_float.h:
 * 1e-3 to 1e7 nT). A state nothing observes keeps its prior variance: K
 * of a model-12 filter whose torquers never run. With its prior at the top
 * of the range (1e7 nT) and a noise larger than configured (f grows), or
 * at the bottom (1e-3 nT, no random walk) and a noise smaller than
 * configured (f falls), the scaling is refused: K's sigma never leaves
 * the range (at the bottom it stays at its prior exactly). With a prior
 * inside the range the same data scale it by f. Synthetic data of known truth (test/support/synth.h, fixed seed). */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include <cmocka.h>

#include "magcal/magcal.h"
#include "synth.h"

#define SEED 29u
#define SAMPLES 3000
#define CONFIG_NOISE_NT 100.0
#define LOUD_NOISE_NT 300.0 /* f grows towards 3 */
#define QUIET_NOISE_NT 30.0 /* f falls to noise_scale_min (0.5) */
/* the range of the nT-like sigmas (magcal_float.h MAGCAL_SIGMA_NT_MIN/MAX) */
#define SIGMA_TOP_NT 1e7
#define SIGMA_BOTTOM_NT 1e-3
/* priors inside the range */
#define SIGMA_INSIDE_HIGH_NT 1e6
#define SIGMA_INSIDE_LOW_NT 1.0
#define REL_TOL 1e-5        /* float32 rounding of a sigma kept */
#define SCALED_SHARE 0.9    /* a scaled sigma follows at least this share of the change of f */
#define LOUD_SCALE_MIN 2.0  /* f after the loud run at least this */
#define QUIET_SCALE_MAX 0.6 /* after the quiet run at most this */
#define NOT_FOLLOWED 0.5    /* a refused sigma ends below this share of prior times f */
#define SCALE_TOL 1e-3      /* an unobserved sigma against its prior times the scale made (the K random walk is 0) */

static magcal_filter_t g_f;

typedef struct {
    double k_sigma_max; /* largest K sigma over the run (nT) */
    double k_sigma_min; /* smallest */
    double k_sigma_end;
    double noise_scale;
    double scale_made; /* the noise scale P was last scaled for */
} outcome_t;

static void run(double noise_nT, double k_sigma_nT, outcome_t *o)
{
    synth_config_t sc;
    synth_t gen;
    synth_default_config(&sc, SEED, 0);
    sc.duty_hold_s = 0.0; /* the torquers never run: K is not observed */
    for (int i = 0; i < 3; ++i) {
        sc.noise_nT[i] = noise_nT;
    }
    synth_init(&gen, &sc);
    magcal_config_t cfg;
    assert_int_equal(magcal_config_default(&cfg, MAGCAL_MODEL_12), MAGCAL_OK);
    cfg.ref_sigma_nT = (magcal_real_t)1.0; /* synth's |H| is exact */
    for (int i = 0; i < 3; ++i) {
        cfg.sensor_noise_nT[i] = (magcal_real_t)CONFIG_NOISE_NT;
    }
    cfg.init_k_sigma_nT = (magcal_real_t)k_sigma_nT;
    cfg.k_rw_nT_sqrt_s = (magcal_real_t)0.0; /* K's variance stays at its prior */
    assert_int_equal(magcal_init(&g_f, &cfg), MAGCAL_OK);
    o->k_sigma_max = 0.0;
    o->k_sigma_min = INFINITY;
    for (int k = 0; k < SAMPLES; ++k) {
        synth_sample_t s;
        synth_next(&gen, &s);
        magcal_sample_t m = {s.t_us, {0, 0, 0}, {0, 0, 0}, (magcal_real_t)s.href_nT, 0, NAN, {NAN, NAN}};
        for (int i = 0; i < 3; ++i) {
            m.b_nT[i] = (magcal_real_t)s.b_nT[i];
        }
        (void)magcal_step(&g_f, &m, NULL);
        magcal_estimate_t e;
        assert_int_equal(magcal_get_estimate(&g_f, &e), MAGCAL_OK);
        for (int i = 0; i < 3; ++i) {
            const double sk = (double)e.K_sigma_nT[i][i];
            assert_true(isfinite(sk));
            o->k_sigma_max = fmax(o->k_sigma_max, sk);
            o->k_sigma_min = fmin(o->k_sigma_min, sk);
            o->k_sigma_end = sk;
        }
    }
    magcal_adapt_info_t a;
    assert_int_equal(magcal_get_adapt(&g_f, &a), MAGCAL_OK);
    o->noise_scale = (double)a.noise_scale;
    o->scale_made = (double)g_f.ad.noise_scale_p;
}

/* f grows: K at the top of the range is not scaled beyond it. */
static void test_scaling_refused_at_the_top(void **state)
{
    (void)state;
    if (MAGCAL_MAX_MODEL < (int)MAGCAL_MODEL_12) {
        skip(); /* this build was configured with a smaller MAGCAL_MAX_MODEL */
    }
    outcome_t top, inside;
    run(LOUD_NOISE_NT, SIGMA_TOP_NT, &top);
    run(LOUD_NOISE_NT, SIGMA_INSIDE_HIGH_NT, &inside);
    print_message("noise %.0f nT (configured %.0f): f %.2f; K sigma prior %.0e -> %.4g .. %.4g, prior %.0e -> %.4g\n",
                  LOUD_NOISE_NT, CONFIG_NOISE_NT, top.noise_scale, SIGMA_TOP_NT, top.k_sigma_min, top.k_sigma_max,
                  SIGMA_INSIDE_HIGH_NT, inside.k_sigma_end);
    assert_true(top.noise_scale > LOUD_SCALE_MIN && inside.noise_scale > LOUD_SCALE_MIN);
    /* the prior inside the range follows f */
    assert_true(inside.k_sigma_end > SIGMA_INSIDE_HIGH_NT * (1.0 + SCALED_SHARE * (inside.noise_scale - 1.0)));
    /* the one at the top never leaves the range (it may be scaled down
     * while f falls early on, and back up to the top, not beyond) */
    assert_true(top.k_sigma_max <= SIGMA_TOP_NT * (1.0 + REL_TOL));
    assert_true(top.k_sigma_end < NOT_FOLLOWED * SIGMA_TOP_NT * top.noise_scale);
    /* K, unobserved and without a random walk, has its prior times the
     * scale P was last made for: a refused scaling is not recorded as
     * made (it is tried again at the next innovation) */
    print_message("P last scaled for f %.4f (top), %.4f (inside); K sigma at the end %.6g, %.6g\n", top.scale_made,
                  inside.scale_made, top.k_sigma_end, inside.k_sigma_end);
    assert_true(fabs(top.k_sigma_end - SIGMA_TOP_NT * top.scale_made) <= SCALE_TOL * SIGMA_TOP_NT);
    assert_true(fabs(inside.k_sigma_end - SIGMA_INSIDE_HIGH_NT * inside.scale_made) <= SCALE_TOL * SIGMA_INSIDE_HIGH_NT);
}

/* f falls: K at the bottom of the range is not scaled below it. */
static void test_scaling_refused_at_the_bottom(void **state)
{
    (void)state;
    if (MAGCAL_MAX_MODEL < (int)MAGCAL_MODEL_12) {
        skip(); /* this build was configured with a smaller MAGCAL_MAX_MODEL */
    }
    outcome_t bottom, inside;
    run(QUIET_NOISE_NT, SIGMA_BOTTOM_NT, &bottom);
    run(QUIET_NOISE_NT, SIGMA_INSIDE_LOW_NT, &inside);
    print_message("noise %.0f nT (configured %.0f): f %.2f; K sigma prior %.0e -> %.4g .. %.4g, prior %.0e -> %.4g\n",
                  QUIET_NOISE_NT, CONFIG_NOISE_NT, bottom.noise_scale, SIGMA_BOTTOM_NT, bottom.k_sigma_min,
                  bottom.k_sigma_max, SIGMA_INSIDE_LOW_NT, inside.k_sigma_end);
    assert_true(bottom.noise_scale < QUIET_SCALE_MAX && inside.noise_scale < QUIET_SCALE_MAX);
    assert_true(inside.k_sigma_end < SIGMA_INSIDE_LOW_NT * (1.0 - SCALED_SHARE * (1.0 - inside.noise_scale)));
    assert_true(fabs(bottom.k_sigma_max - SIGMA_BOTTOM_NT) <= REL_TOL * SIGMA_BOTTOM_NT);
    assert_true(fabs(bottom.k_sigma_min - SIGMA_BOTTOM_NT) <= REL_TOL * SIGMA_BOTTOM_NT);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_scaling_refused_at_the_top),
        cmocka_unit_test(test_scaling_refused_at_the_bottom),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
