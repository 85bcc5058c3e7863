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

#ifdef MAGCAL_TEST_ON_TARGET
#define TRIALS 500 /* emulated targets: 2,000 take 4.5 minutes on a soft-float core; the host runs them all */
#else
#define TRIALS 2000
#endif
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

/* Issue 13 item 3: cfg.integrity_check was stored as given (1), so one
 * flip of its bit 0 turned the step's checks off for good (the fault test
 * counted it harmless; 655 of 2,000 later flips were then silent). It is
 * stored with every bit set: any single flip leaves it on, and the step
 * reports the configuration copy's checksum. */
static void test_integrity_flag_flip(void **state)
{
    (void)state;
    magcal_config_t cfg;
    magcal_config_default(&cfg, MAGCAL_MODEL_9);
    assert_int_equal(magcal_init(&base, &cfg), MAGCAL_OK);
    const magcal_sample_t m = {1000000, {20000, 1000, -3000}, {0, 0, 0}, 20250, 0, NAN, {NAN, NAN}};
    for (unsigned bit = 0; bit < 8u; ++bit) {
        memcpy(&faulty, &base, sizeof(base));
        faulty.cfg.integrity_check = (uint8_t)(faulty.cfg.integrity_check ^ (1u << bit));
        faulty.e.x[0] = (magcal_real_t)0.5; /* and an upset estimate */
        magcal_result_t r;
        assert_int_equal(magcal_step(&faulty, &m, &r), MAGCAL_ERR_CORRUPT_CONFIG);
        assert_int_equal(magcal_recover_config(&faulty, &cfg), MAGCAL_OK);
        assert_int_equal(magcal_step(&faulty, &m, &r), MAGCAL_OK);
        assert_true((r.flags & MAGCAL_FLAG_SEU_RECOVERED) != 0u);
    }
}

/* Issue 13 item 1: a flip between a step and magcal_save was written under a
 * fresh CRC and accepted by magcal_restore after the reboot (b_x 1197.0 ->
 * 598.5 nT). Now save verifies the estimate's checksum first. */
static void test_save_after_flip(void **state)
{
    (void)state;
    magcal_config_t cfg;
    magcal_config_default(&cfg, MAGCAL_MODEL_9);
    cfg.init_bias_nT[0] = (magcal_real_t)1197.0;
    assert_int_equal(magcal_init(&base, &cfg), MAGCAL_OK);
    static uint8_t buf[4096];
    uint32_t w = 0u;
    const size_t bits = sizeof(base.e.x[0]) * 8u;
    for (size_t bit = 0; bit < bits; ++bit) {
        memcpy(&faulty, &base, sizeof(base));
        unsigned char *p = (unsigned char *)&faulty.e.x[0];
        p[bit / 8u] = (unsigned char)(p[bit / 8u] ^ (1u << (bit % 8u)));
        assert_int_equal(magcal_save(&faulty, buf, (uint32_t)sizeof(buf), &w), MAGCAL_ERR_CORRUPT_STATE);
        assert_int_equal(w, 0u);
    }
    assert_int_equal(magcal_save(&base, buf, (uint32_t)sizeof(buf), &w), MAGCAL_OK);
    assert_int_equal(magcal_init(&clean, &cfg), MAGCAL_OK);
    assert_int_equal(magcal_restore(&clean, buf, w), MAGCAL_OK);
    magcal_estimate_t e;
    assert_int_equal(magcal_get_estimate(&clean, &e), MAGCAL_OK);
    assert_true(fabs((double)e.bias_nT[0] - 1197.0) < 1e-3);
}

/* Issue 13 item 7: magcal_init(&f, &f.cfg) cleared the object, then copied
 * the (now zero) configuration over itself: undefined behaviour, MAGCAL_OK
 * with an all-zero configuration. */
static void test_init_from_own_config(void **state)
{
    (void)state;
    magcal_config_t cfg;
    magcal_config_default(&cfg, MAGCAL_MODEL_12);
    cfg.field_norm_nT = (magcal_real_t)42000.0;
    assert_int_equal(magcal_init(&base, &cfg), MAGCAL_OK);
    assert_int_equal(magcal_init(&base, &base.cfg), MAGCAL_OK);
    assert_int_equal((int)base.cfg.model, (int)MAGCAL_MODEL_12);
    assert_true(base.cfg.field_norm_nT == (magcal_real_t)42000.0);
    assert_true(base.cfg.sensor_noise_nT[0] == cfg.sensor_noise_nT[0]);
    uint8_t rec = 1u;
    assert_int_equal(magcal_check(&base, &rec), MAGCAL_OK);
    assert_int_equal(rec, 0u);
}

/* Issue 13 item 4 (recover_config): a configuration with another
 * field_norm_nT was accepted and the normalised estimate reinterpreted
 * (b_x 1201.5 -> 961.2 nT). Now refused while the derived constants that
 * record the norm are intact. */
static void test_recover_config_other_norm(void **state)
{
    (void)state;
    magcal_config_t cfg, other;
    magcal_config_default(&cfg, MAGCAL_MODEL_9);
    cfg.init_bias_nT[0] = (magcal_real_t)1201.5;
    assert_int_equal(magcal_init(&faulty, &cfg), MAGCAL_OK);
    other = cfg;
    other.field_norm_nT = (magcal_real_t)(0.8 * (double)cfg.field_norm_nT);
    faulty.cfg.gate_nis = (magcal_real_t)((double)faulty.cfg.gate_nis * 2.0); /* the upset */
    assert_int_equal(magcal_recover_config(&faulty, &other), MAGCAL_ERR_CFG_FIELD_NORM);
    assert_int_equal(magcal_recover_config(&faulty, &cfg), MAGCAL_OK);
    magcal_estimate_t e;
    assert_int_equal(magcal_get_estimate(&faulty, &e), MAGCAL_OK);
    assert_true(fabs((double)e.bias_nT[0] - 1201.5) < 1e-2);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_bit_flips),
        cmocka_unit_test(test_integrity_flag_flip),
        cmocka_unit_test(test_save_after_flip),
        cmocka_unit_test(test_init_from_own_config),
        cmocka_unit_test(test_recover_config_other_norm),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
