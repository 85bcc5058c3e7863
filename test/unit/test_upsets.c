/* SPDX-License-Identifier: Apache-2.0 */
/* Single-event upsets: flip one random bit anywhere in a converged filter
 * object between two steps, run it beside an untouched copy, and classify:
 * detected (and recovered), harmless (undetected, calibration unchanged
 * within the noise floor) or silent (undetected, calibration changed by more
 * than the noise floor). Silent must be zero. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include <cmocka.h>

#include "magcal/magcal.h"
#include "synth.h"

#define TRIALS 2000
#define WARMUP 3000
#define AFTER 40          /* steps run after each flip */
#define N_PROBES 16       /* raw samples on which the calibrations are compared */
#define NOISE_FLOOR_NT 100.0

static synth_sample_t samples[WARMUP + AFTER];
static magcal_filter_t base, clean, faulty;
static magcal_real_t probe_b[N_PROBES][3], probe_u[N_PROBES][3];

static void to_sample(const synth_sample_t *s, magcal_sample_t *m)
{
    m->t_us = s->t_us;
    for (int i = 0; i < 3; ++i) {
        m->b_nT[i] = (magcal_real_t)s->b_nT[i];
        m->duty[i] = (magcal_real_t)s->duty[i];
    }
    m->href_nT = (magcal_real_t)s->href_nT;
    m->href_sigma_nT = 0;
}

/* Largest difference of the two calibrations over the probes (nT). */
static double calibration_difference(void)
{
    double worst = 0.0;
    for (int p = 0; p < N_PROBES; ++p) {
        magcal_real_t a[3], b[3];
        assert_int_equal(magcal_apply(&clean, probe_b[p], probe_u[p], a), MAGCAL_OK);
        if (magcal_apply(&faulty, probe_b[p], probe_u[p], b) != MAGCAL_OK) {
            return INFINITY;
        }
        double d2 = 0.0;
        for (int i = 0; i < 3; ++i) {
            const double d = (double)a[i] - (double)b[i];
            d2 += d * d;
        }
        const double d = sqrt(d2);
        worst = (d > worst || d != d) ? d : worst;
    }
    return worst;
}

static void test_bit_flips(void **state)
{
    (void)state;
    const magcal_model_t model = (MAGCAL_MAX_STATES >= 18) ? MAGCAL_MODEL_18 : MAGCAL_MODEL_12;
    synth_config_t sc;
    synth_t gen;
    synth_default_config(&sc, 31u, 1);
    if (model == MAGCAL_MODEL_12) {
        for (int i = 0; i < 3; ++i) {
            for (int j = 0; j < 3; ++j) {
                sc.truth.K_nT[i][j] = (i == j) ? sc.truth.K_nT[i][j] : 0.0;
            }
        }
    }
    synth_init(&gen, &sc);
    for (int k = 0; k < WARMUP + AFTER; ++k) {
        synth_next(&gen, &samples[k]);
    }
    magcal_config_t cfg;
    magcal_config_default(&cfg, model);
    cfg.ref_sigma_nT = 0;
    assert_int_equal(magcal_init(&base, &cfg), MAGCAL_OK);
    for (int k = 0; k < WARMUP; ++k) {
        magcal_sample_t m;
        to_sample(&samples[k], &m);
        (void)magcal_step(&base, &m, NULL);
    }
    uint64_t rng = 2024u;
    for (int p = 0; p < N_PROBES; ++p) {
        double d[3] = {synth_normal(&rng), synth_normal(&rng), synth_normal(&rng)};
        const double n = sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
        for (int i = 0; i < 3; ++i) {
            probe_b[p][i] = (magcal_real_t)(35000.0 * d[i] / n);
            probe_u[p][i] = (magcal_real_t)(2.0 * synth_uniform(&rng) - 1.0);
        }
    }

    int detected = 0, config_hits = 0, harmless = 0, silent = 0;
    double worst_after_recovery = 0.0, sum_after_recovery = 0.0, worst_harmless = 0.0;
    for (int t = 0; t < TRIALS; ++t) {
        memcpy(&clean, &base, sizeof(base));
        memcpy(&faulty, &base, sizeof(base));
        const size_t byte = (size_t)(synth_uniform(&rng) * (double)sizeof(faulty));
        const unsigned bit = (unsigned)(synth_uniform(&rng) * 8.0);
        ((unsigned char *)&faulty)[byte] ^= (unsigned char)(1u << bit);

        int seen = 0, was_silent = 0;
        for (int k = WARMUP; k < WARMUP + AFTER; ++k) {
            magcal_sample_t m;
            magcal_result_t rc, rf;
            to_sample(&samples[k], &m);
            (void)magcal_step(&clean, &m, &rc);
            magcal_status_t st = magcal_step(&faulty, &m, &rf);
            if (st == MAGCAL_ERR_CORRUPT_CONFIG) {
                /* The firmware hands the filter its configuration again. */
                assert_int_equal(magcal_recover_config(&faulty, &cfg), MAGCAL_OK);
                ++config_hits;
                seen = 1;
                st = magcal_step(&faulty, &m, &rf);
            }
            assert_true(st != MAGCAL_ERR_NOT_INIT && st != MAGCAL_ERR_CORRUPT_CONFIG);
            if (rf.flags & MAGCAL_FLAG_SEU_RECOVERED) {
                seen = 1;
            }
            if (!seen && calibration_difference() > NOISE_FLOOR_NT) {
                was_silent = 1;
            }
        }
        const double after = calibration_difference();
        if (seen) {
            ++detected;
            worst_after_recovery = fmax(worst_after_recovery, after);
            sum_after_recovery += after;
        } else if (was_silent || after > NOISE_FLOOR_NT) {
            ++silent;
            print_message("silent: byte %zu bit %u, calibration moved %.1f nT\n", byte, bit, after);
        } else {
            ++harmless;
            worst_harmless = fmax(worst_harmless, after);
        }
        /* Whatever happened, the estimate is finite and usable. */
        magcal_estimate_t e;
        assert_int_equal(magcal_get_estimate(&faulty, &e), MAGCAL_OK);
        for (int i = 0; i < 3; ++i) {
            assert_true(isfinite(e.bias_nT[i]) && isfinite(e.bias_sigma_nT[i]));
        }
    }
    print_message("%d flips in a %zu-byte filter (model %d): %d detected (%d in the configuration copy), "
                  "%d harmless (largest change %.3f nT), %d silent\n",
                  TRIALS, sizeof(faulty), (int)model, detected, config_hits, harmless, worst_harmless, silent);
    print_message("calibration error %d steps after recovery: mean %.2f nT, worst %.2f nT (noise floor %.0f nT)\n",
                  AFTER, detected ? sum_after_recovery / detected : 0.0, worst_after_recovery, NOISE_FLOOR_NT);
    assert_int_equal(silent, 0);
    assert_true(detected > 0);
    /* Recovery restarts from a checkpoint at most 64 samples old. */
    assert_true(worst_after_recovery < 0.2 * NOISE_FLOOR_NT);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_bit_flips),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
