/* SPDX-License-Identifier: Apache-2.0 */
/* Protection of the fixed-point filter, tested as the float filter's
 * (test/unit/test_upsets.c, test_persistence.c): random bit flips of the
 * object between steps and before each accessor (detected and recovered,
 * or harmless; never silent), configuration recovery, and save/restore:
 * round trip, every truncation, every corrupted byte, a float filter's
 * buffer, forged buffers with a valid CRC, with the filter left unchanged. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include <cmocka.h>

#include "magcal/magcal.h"
#include "magcal/magcal_q31.h"
#include "synth.h"

#ifdef MAGCAL_TEST_ON_TARGET
#define TRIALS 300
#else
#define TRIALS 2000
#endif
#define WARMUP 3000
#define AFTER 40
#define N_PROBES 16
#define NOISE_FLOOR_NT 100.0
#define BUF_MAX 4096
#define HEADER 16u
#define ADAPT_BLOCK 28u /* the adaptation block at the start of the payload (magcal_q31_save_size) */
#define X_AT (HEADER + ADAPT_BLOCK)
#define Q8 256.0
#define LSB_NT 0.5
#define LSB_Q16 32768u

static synth_sample_t samples[WARMUP + AFTER];
static magcal_q31_filter_t base, clean, faulty, snapshot;
static magcal_q31_config_t g_cfg;
static int32_t probe_b[N_PROBES][3], probe_u[N_PROBES][3];
static uint8_t buf[BUF_MAX], forged[BUF_MAX];

static void to_q31(const synth_sample_t *in, magcal_q31_sample_t *out)
{
    out->t_us = in->t_us;
    for (int i = 0; i < 3; ++i) {
        out->b_counts[i] = (int32_t)lround(in->b_nT[i] / LSB_NT);
        out->duty_q15[i] = (int32_t)lround(in->duty[i] * MAGCAL_Q31_DUTY_ONE);
    }
    out->href_nT_q8 = (uint32_t)lround(in->href_nT * Q8);
}

static void make_cfg(magcal_q31_config_t *c, magcal_model_t m)
{
    assert_int_equal(magcal_q31_config_default(c, m), MAGCAL_OK);
    assert_int_equal(c->integrity_check, 1u); /* on by default, as for the float filter */
    c->lsb_nT_q16 = LSB_Q16;
    c->sensor_range_counts = 200000u;
    c->ref_sigma_nT = 0u;
}

/* base: a converged 18-state filter on the fixed-seed scenario. */
static void warm_base(void)
{
    synth_config_t sc;
    synth_t gen;
    synth_default_config(&sc, 31u, 1);
    synth_init(&gen, &sc);
    for (int k = 0; k < WARMUP + AFTER; ++k) {
        synth_next(&gen, &samples[k]);
    }
    make_cfg(&g_cfg, MAGCAL_MODEL_18);
    assert_int_equal(magcal_q31_init(&base, &g_cfg), MAGCAL_OK);
    for (int k = 0; k < WARMUP; ++k) {
        magcal_q31_sample_t m;
        to_q31(&samples[k], &m);
        (void)magcal_q31_step(&base, &m, NULL);
    }
    magcal_q31_estimate_t e;
    assert_int_equal(magcal_q31_get_estimate(&base, &e), MAGCAL_OK);
    assert_true(e.converged);
    uint64_t rng = 2024u;
    for (int p = 0; p < N_PROBES; ++p) {
        double d[3] = {synth_normal(&rng), synth_normal(&rng), synth_normal(&rng)};
        const double n = sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
        for (int i = 0; i < 3; ++i) {
            probe_b[p][i] = (int32_t)lround(35000.0 * d[i] / n / LSB_NT);
            probe_u[p][i] = (int32_t)lround((2.0 * synth_uniform(&rng) - 1.0) * MAGCAL_Q31_DUTY_ONE);
        }
    }
}

/* Largest difference of the two calibrations over the probes (nT). */
static double calibration_difference(const magcal_q31_filter_t *a, const magcal_q31_filter_t *b)
{
    double worst = 0.0;
    for (int p = 0; p < N_PROBES; ++p) {
        int32_t ya[3], yb[3];
        assert_int_equal(magcal_q31_apply(a, probe_b[p], probe_u[p], ya), MAGCAL_OK);
        if (magcal_q31_apply(b, probe_b[p], probe_u[p], yb) != MAGCAL_OK) {
            return INFINITY;
        }
        double d2 = 0.0;
        for (int i = 0; i < 3; ++i) {
            const double d = ((double)ya[i] - (double)yb[i]) / Q8;
            d2 += d * d;
        }
        worst = fmax(worst, sqrt(d2));
    }
    return worst;
}

static void flip_random_bit(magcal_q31_filter_t *f, uint64_t *rng, size_t *byte, unsigned *bit)
{
    *byte = (size_t)(synth_uniform(rng) * (double)sizeof(*f));
    *bit = (unsigned)(synth_uniform(rng) * 8.0);
    ((unsigned char *)f)[*byte] ^= (unsigned char)(1u << *bit);
}

/* Every accessor on a flipped object: a documented status, never a crash;
 * with the check run first (as a firmware does before trusting a read),
 * the calibration read is the clean one unless the check recovered. */
static int accessors_after_flip(int which, int *recovered)
{
    uint8_t rec = 0u;
    magcal_status_t st = magcal_q31_check(&faulty, &rec);
    if (st == MAGCAL_ERR_CORRUPT_CONFIG) {
        assert_int_equal(magcal_q31_recover_config(&faulty, &g_cfg), MAGCAL_OK);
        rec = 1u;
        st = magcal_q31_check(&faulty, NULL);
    }
    assert_int_equal(st, MAGCAL_OK);
    *recovered = rec;
    switch (which) {
    case 0: {
        magcal_q31_estimate_t e;
        assert_int_equal(magcal_q31_get_estimate(&faulty, &e), MAGCAL_OK);
        assert_int_equal(e.model, MAGCAL_MODEL_18);
        break;
    }
    case 1: {
        magcal_counters_t c;
        assert_int_equal(magcal_q31_get_counters(&faulty, &c), MAGCAL_OK);
        break;
    }
    case 2: {
        uint32_t written = 0u;
        assert_int_equal(magcal_q31_save(&faulty, buf, BUF_MAX, &written), MAGCAL_OK);
        assert_int_equal(written, magcal_q31_save_size(&faulty));
        break;
    }
    default:
        break; /* magcal_q31_apply: in calibration_difference */
    }
    return !rec && calibration_difference(&clean, &faulty) > NOISE_FLOOR_NT;
}

static void test_bit_flips(void **state)
{
    (void)state;
    warm_base();
    uint64_t rng = 77u;
    int detected = 0, config_hits = 0, harmless = 0, silent = 0;
    double worst_after_recovery = 0.0;
    for (int t = 0; t < TRIALS; ++t) {
        memcpy(&clean, &base, sizeof(base));
        memcpy(&faulty, &base, sizeof(base));
        size_t byte;
        unsigned bit;
        flip_random_bit(&faulty, &rng, &byte, &bit);
        int seen = 0, was_silent = 0;
        if ((t & 1) != 0) {
            /* before an accessor */
            was_silent = accessors_after_flip((t >> 1) % 4, &seen);
        }
        for (int k = WARMUP; k < WARMUP + AFTER; ++k) {
            magcal_q31_sample_t m;
            magcal_q31_result_t rc, rf;
            to_q31(&samples[k], &m);
            (void)magcal_q31_step(&clean, &m, &rc);
            magcal_status_t st = magcal_q31_step(&faulty, &m, &rf);
            if (st == MAGCAL_ERR_CORRUPT_CONFIG) {
                assert_int_equal(magcal_q31_recover_config(&faulty, &g_cfg), MAGCAL_OK);
                ++config_hits;
                seen = 1;
                st = magcal_q31_step(&faulty, &m, &rf);
            }
            assert_true(st != MAGCAL_ERR_NOT_INIT && st != MAGCAL_ERR_CORRUPT_CONFIG);
            if (rf.flags & MAGCAL_FLAG_SEU_RECOVERED) {
                seen = 1;
            }
            if (!seen && calibration_difference(&clean, &faulty) > NOISE_FLOOR_NT) {
                was_silent = 1;
            }
        }
        const double after = calibration_difference(&clean, &faulty);
        if (seen) {
            ++detected;
            worst_after_recovery = fmax(worst_after_recovery, after);
        } else if (was_silent || after > NOISE_FLOOR_NT) {
            ++silent;
            print_message("silent: byte %zu bit %u, calibration moved %.1f nT\n", byte, bit, after);
        } else {
            ++harmless;
        }
    }
    print_message("%d flips in a %zu-byte q31 filter: %d detected (%d in the configuration copy), %d harmless, "
                  "%d silent; worst calibration error %d steps after recovery %.2f nT\n",
                  TRIALS, sizeof(faulty), detected, config_hits, harmless, silent, AFTER, worst_after_recovery);
    assert_int_equal(silent, 0);
    assert_true(detected > TRIALS / 4);
    /* Recovery restarts from a checkpoint at most 64 samples old. */
    assert_true(worst_after_recovery < 0.2 * NOISE_FLOOR_NT);
}

/* Issue 13 items 2, 3 and 5 for the q31 filter: a flip straight before a
 * read-only accessor (before: MAGCAL_OK from the upset estimate; a state
 * count of 50 indexed out of bounds), and any single flip of the stored
 * integrity_check flag (before: bit 0 turned checking off). */
static void test_accessors_refuse_upsets(void **state)
{
    (void)state;
    warm_base();
    for (int c = 0; c < 2; ++c) {
        memcpy(&faulty, &base, sizeof(base));
        if (c == 0) {
            faulty.x_q28[0] ^= 1 << 20;
        } else {
            faulty.k.n = 50u;
        }
        magcal_q31_estimate_t e;
        uint32_t written = 1u;
        const int32_t b[3] = {1000, 2000, 3000};
        int32_t y[3];
        assert_int_equal(magcal_q31_get_estimate(&faulty, &e), MAGCAL_ERR_CORRUPT_STATE);
        assert_int_equal(magcal_q31_save(&faulty, buf, BUF_MAX, &written), MAGCAL_ERR_CORRUPT_STATE);
        assert_int_equal(written, 0u);
        assert_int_equal(magcal_q31_save_size(&faulty), 0u);
        assert_int_equal(magcal_q31_apply(&faulty, b, NULL, y), MAGCAL_ERR_CORRUPT_STATE);
        uint8_t rec = 0u;
        assert_int_equal(magcal_q31_check(&faulty, &rec), MAGCAL_OK);
        assert_int_equal(rec, 1u);
        assert_int_equal(magcal_q31_get_estimate(&faulty, &e), MAGCAL_OK);
    }
    for (unsigned bit = 0; bit < 8u; ++bit) {
        memcpy(&faulty, &base, sizeof(base));
        faulty.cfg.integrity_check = (uint8_t)(faulty.cfg.integrity_check ^ (1u << bit));
        uint8_t rec = 0u;
        assert_int_equal(magcal_q31_check(&faulty, &rec), MAGCAL_ERR_CORRUPT_CONFIG);
        magcal_q31_sample_t m;
        magcal_q31_result_t r;
        to_q31(&samples[WARMUP], &m);
        assert_int_equal(magcal_q31_step(&faulty, &m, &r), MAGCAL_ERR_CORRUPT_CONFIG);
    }
}

static void test_check_and_recover_config(void **state)
{
    (void)state;
    uint8_t rec = 7u;
    assert_int_equal(magcal_q31_check(NULL, &rec), MAGCAL_ERR_NULL);
    assert_int_equal(rec, 0u);
    memset(&faulty, 0, sizeof(faulty));
    assert_int_equal(magcal_q31_check(&faulty, NULL), MAGCAL_ERR_NOT_INIT);
    assert_int_equal(magcal_q31_recover_config(&faulty, &g_cfg), MAGCAL_ERR_NOT_INIT);
    memcpy(&faulty, &base, sizeof(base));
    assert_int_equal(magcal_q31_check(&faulty, &rec), MAGCAL_OK);
    assert_int_equal(rec, 0u); /* intact: nothing recovered, nothing changed */
    assert_memory_equal(&faulty, &base, offsetof(magcal_q31_filter_t, ay_q));

    /* A corrupted configuration copy: every entry point that needs it refuses. */
    ((uint8_t *)&faulty.cfg)[offsetof(magcal_q31_config_t, gate_nis_q16)] ^= 0x10u;
    magcal_q31_sample_t m;
    to_q31(&samples[WARMUP], &m);
    assert_int_equal(magcal_q31_step(&faulty, &m, NULL), MAGCAL_ERR_CORRUPT_CONFIG);
    assert_int_equal(magcal_q31_reset(&faulty), MAGCAL_ERR_CORRUPT_CONFIG);
    assert_int_equal(magcal_q31_check(&faulty, NULL), MAGCAL_ERR_CORRUPT_CONFIG);
    /* Another model, or an invalid configuration: refused, filter unchanged. */
    magcal_q31_config_t other;
    make_cfg(&other, MAGCAL_MODEL_12);
    memcpy(&snapshot, &faulty, sizeof(faulty));
    assert_int_equal(magcal_q31_recover_config(&faulty, &other), MAGCAL_ERR_CFG_MODEL);
    make_cfg(&other, MAGCAL_MODEL_18);
    other.gate_nis_q16 = 0u;
    assert_int_equal(magcal_q31_recover_config(&faulty, &other), MAGCAL_ERR_CFG_GATE);
    assert_int_equal(magcal_q31_recover_config(&faulty, NULL), MAGCAL_ERR_NULL);
    assert_memory_equal(&faulty, &snapshot, offsetof(magcal_q31_filter_t, ay_q));
    /* The right one: the estimate is kept, the recovery counted. */
    magcal_counters_t c0, c1;
    assert_int_equal(magcal_q31_get_counters(&base, &c0), MAGCAL_OK);
    assert_int_equal(magcal_q31_recover_config(&faulty, &g_cfg), MAGCAL_OK);
    assert_int_equal(magcal_q31_get_counters(&faulty, &c1), MAGCAL_OK);
    assert_int_equal(c1.recoveries, c0.recoveries + 1u);
    assert_true(calibration_difference(&base, &faulty) == 0.0);
    assert_int_equal(magcal_q31_step(&faulty, &m, NULL), magcal_q31_step(&base, &m, NULL));

    /* A corrupted estimate with no checkpoint yet: back to the initial one. */
    assert_int_equal(magcal_q31_init(&faulty, &g_cfg), MAGCAL_OK);
    faulty.x_q28[0] ^= 0x4000000; /* a flipped bias bit: the checksum of the estimate catches it */
    assert_int_equal(magcal_q31_check(&faulty, &rec), MAGCAL_OK);
    assert_int_equal(rec, 1u);
    assert_int_equal(faulty.x_q28[0], 0);
}

/* ------------------------------------------------------------------------
 * Persistence
 * ------------------------------------------------------------------------ */

static uint32_t crc32_ref(const uint8_t *p, uint32_t len)
{
    uint32_t crc = 0xFFFFFFFFu;
    for (uint32_t i = 0; i < len; ++i) {
        crc ^= p[i];
        for (int b = 0; b < 8; ++b) {
            crc = (crc & 1u) ? (crc >> 1) ^ 0xEDB88320u : crc >> 1;
        }
    }
    return ~crc;
}

static void fix_crc(uint8_t *b, uint32_t len)
{
    const uint32_t crc = crc32_ref(b, len - 4u);
    memcpy(b + len - 4u, &crc, sizeof(crc));
}

/* target: a fresh filter of the same configuration. */
static void fresh_target(magcal_q31_filter_t *f)
{
    assert_int_equal(magcal_q31_init(f, &g_cfg), MAGCAL_OK);
    memcpy(&snapshot, f, sizeof(*f));
}

static void assert_unchanged(const magcal_q31_filter_t *f)
{
    assert_memory_equal(f, &snapshot, offsetof(magcal_q31_filter_t, ay_q));
}

static void test_save_restore_round_trip(void **state)
{
    (void)state;
    const uint32_t size = magcal_q31_save_size(&base);
    /* header, adaptation block, x, factor, meaning block (12), used count, CRC */
    assert_int_equal(size, HEADER + ADAPT_BLOCK + (18u + 18u * 19u / 2u) * 4u + 12u + 4u + 4u);
    uint32_t written = 1u;
    assert_int_equal(magcal_q31_save(&base, buf, size - 1u, &written), MAGCAL_ERR_PERSIST_SPACE);
    assert_int_equal(written, 0u);
    assert_int_equal(magcal_q31_save(&base, buf, BUF_MAX, &written), MAGCAL_OK);
    assert_int_equal(written, size);
    fresh_target(&faulty);
    assert_int_equal(magcal_q31_restore(&faulty, buf, size), MAGCAL_OK);
    magcal_q31_estimate_t a, b;
    magcal_counters_t ca, cb;
    assert_int_equal(magcal_q31_get_estimate(&base, &a), MAGCAL_OK);
    assert_int_equal(magcal_q31_get_estimate(&faulty, &b), MAGCAL_OK);
    assert_memory_equal(&a, &b, sizeof(a));
    assert_int_equal(magcal_q31_get_counters(&base, &ca), MAGCAL_OK);
    assert_int_equal(magcal_q31_get_counters(&faulty, &cb), MAGCAL_OK);
    assert_int_equal(ca.used, cb.used);
    assert_int_equal(memcmp(faulty.x_q28, base.x_q28, sizeof(base.x_q28)), 0);
    assert_int_equal(memcmp(faulty.L_q31, base.L_q31, sizeof(base.L_q31)), 0);
    /* what the adaptation learnt comes back with it */
    magcal_q31_adapt_info_t ia, ib;
    assert_int_equal(magcal_q31_get_adapt(&base, &ia), MAGCAL_OK);
    assert_int_equal(magcal_q31_get_adapt(&faulty, &ib), MAGCAL_OK);
    print_message("saved adaptation: noise scale %.4f, bias random walk %u, lag %u\n", ia.noise_scale_q16 / 65536.0,
                  (unsigned)ia.bias_rw_unT_sqrt_s, (unsigned)ia.lag);
    assert_true(ia.noise_scale_q16 != 65536u);
    assert_int_equal(ib.noise_scale_q16, ia.noise_scale_q16);
    assert_int_equal(ib.bias_rw_unT_sqrt_s, ia.bias_rw_unT_sqrt_s);
    assert_int_equal(ib.lag, ia.lag);
    assert_int_equal(faulty.ad.noise_scale_p_q24, base.ad.noise_scale_p_q24);
    /* the restored filter passes its own check and goes on tracking */
    uint8_t rec = 1u;
    assert_int_equal(magcal_q31_check(&faulty, &rec), MAGCAL_OK);
    assert_int_equal(rec, 0u);
    memcpy(&clean, &base, sizeof(base));
    for (int k = WARMUP; k < WARMUP + AFTER; ++k) {
        magcal_q31_sample_t m;
        to_q31(&samples[k], &m);
        (void)magcal_q31_step(&clean, &m, NULL);
        (void)magcal_q31_step(&faulty, &m, NULL);
    }
    assert_true(calibration_difference(&clean, &faulty) < 1.0);
}

static void test_restore_refused(void **state)
{
    (void)state;
    uint32_t size = 0u;
    assert_int_equal(magcal_q31_save(&base, buf, BUF_MAX, &size), MAGCAL_OK);
    fresh_target(&faulty);
    assert_int_equal(magcal_q31_restore(NULL, buf, size), MAGCAL_ERR_NULL);
    assert_int_equal(magcal_q31_restore(&faulty, NULL, size), MAGCAL_ERR_NULL);
    assert_int_equal(magcal_q31_save(NULL, buf, size, NULL), MAGCAL_ERR_NULL);
    assert_int_equal(magcal_q31_save_size(NULL), 0u);
    /* every truncation */
    for (uint32_t len = 0u; len < size; ++len) {
        assert_int_equal(magcal_q31_restore(&faulty, buf, len), MAGCAL_ERR_PERSIST_TRUNCATED);
        assert_unchanged(&faulty);
    }
    /* every corrupted byte (one flipped bit each): refused with a persist code */
    for (uint32_t i = 0u; i < size; ++i) {
        memcpy(forged, buf, size);
        forged[i] ^= (uint8_t)(1u << (i % 8u));
        const magcal_status_t st = magcal_q31_restore(&faulty, forged, size);
        assert_true(st <= MAGCAL_ERR_PERSIST_TRUNCATED && st >= MAGCAL_ERR_PERSIST_VALUE);
        assert_unchanged(&faulty);
    }
    /* another model */
    magcal_q31_config_t c12;
    make_cfg(&c12, MAGCAL_MODEL_12);
    assert_int_equal(magcal_q31_init(&clean, &c12), MAGCAL_OK);
    uint32_t n12 = 0u;
    assert_int_equal(magcal_q31_save(&clean, forged, BUF_MAX, &n12), MAGCAL_OK);
    assert_int_equal(magcal_q31_restore(&faulty, forged, n12), MAGCAL_ERR_PERSIST_MODEL);
    assert_unchanged(&faulty);
    /* another version (valid CRC) */
    memcpy(forged, buf, size);
    forged[4] = (uint8_t)(MAGCAL_PERSIST_VERSION + 1u);
    fix_crc(forged, size);
    assert_int_equal(magcal_q31_restore(&faulty, forged, size), MAGCAL_ERR_PERSIST_VERSION);
    /* a filter configured otherwise: the factor is of the state scaled by
     * the initial sigmas, so another init_d_sigma changes its meaning, as
     * another field normalisation or lag does */
    for (int c = 0; c < 3; ++c) {
        magcal_q31_config_t other = g_cfg;
        if (c == 0) {
            other.init_d_sigma_q30 /= 2u;
        } else if (c == 1) {
            other.field_norm_nT = 60000u;
        } else {
            other.duty_lag = 1u;
        }
        assert_int_equal(magcal_q31_init(&clean, &other), MAGCAL_OK);
        memcpy(&snapshot, &clean, sizeof(clean));
        assert_int_equal(magcal_q31_restore(&clean, buf, size), MAGCAL_ERR_PERSIST_CONFIG);
        assert_unchanged(&clean);
    }
    memcpy(&snapshot, &faulty, sizeof(faulty));
    /* a float filter's buffer, and this buffer into a float filter */
    static magcal_filter_t ff;
    magcal_config_t fc;
    assert_int_equal(magcal_config_default(&fc, (MAGCAL_MAX_STATES >= 18) ? MAGCAL_MODEL_18 : MAGCAL_MODEL_12),
                     MAGCAL_OK);
    assert_int_equal(magcal_init(&ff, &fc), MAGCAL_OK);
    uint32_t nf = 0u;
    assert_int_equal(magcal_save(&ff, forged, BUF_MAX, &nf), MAGCAL_OK);
    assert_int_equal(magcal_q31_restore(&faulty, forged, nf), MAGCAL_ERR_PERSIST_FORMAT);
    assert_int_equal(magcal_restore(&ff, buf, size), MAGCAL_ERR_PERSIST_FORMAT);
    assert_unchanged(&faulty);
    /* intact CRC, implausible state: a bias beyond max_bias_nT */
    memcpy(forged, buf, size);
    const int32_t big = INT32_MAX / 2; /* 4 field norms */
    memcpy(forged + X_AT, &big, sizeof(big));
    fix_crc(forged, size);
    assert_int_equal(magcal_q31_restore(&faulty, forged, size), MAGCAL_ERR_PERSIST_VALUE);
    assert_unchanged(&faulty);
    /* intact CRC, a factor with a non-positive diagonal entry (row 5) */
    memcpy(forged, buf, size);
    const int32_t zero = 0;
    memcpy(forged + X_AT + (18u + 5u * 6u / 2u + 5u) * 4u, &zero, sizeof(zero));
    fix_crc(forged, size);
    assert_int_equal(magcal_q31_restore(&faulty, forged, size), MAGCAL_ERR_PERSIST_VALUE);
    assert_unchanged(&faulty);
    /* not initialised */
    memset(&clean, 0, sizeof(clean));
    assert_int_equal(magcal_q31_restore(&clean, buf, size), MAGCAL_ERR_NOT_INIT);
    assert_int_equal(magcal_q31_save(&clean, forged, BUF_MAX, NULL), MAGCAL_ERR_NOT_INIT);
    assert_int_equal(magcal_q31_save_size(&clean), 0u);
    /* and the original is still accepted */
    assert_int_equal(magcal_q31_restore(&faulty, buf, size), MAGCAL_OK);
}

/* A buffer of the payload before the adaptation block (header, x, factor,
 * meaning, used count, CRC) still restores, the adaptation starting again;
 * an adaptation block of another version or with a value no filter writes
 * is refused. */
static void test_restore_older_payload(void **state)
{
    (void)state;
    uint32_t size = 0u;
    assert_int_equal(magcal_q31_save(&base, buf, BUF_MAX, &size), MAGCAL_OK);
    const uint32_t old_size = size - ADAPT_BLOCK;
    memcpy(forged, buf, HEADER);
    memcpy(forged + HEADER, buf + X_AT, size - X_AT - 4u);
    const uint32_t payload = old_size - HEADER - 4u;
    memcpy(forged + HEADER - 4u, &payload, sizeof(payload));
    fix_crc(forged, old_size);
    fresh_target(&faulty);
    assert_int_equal(magcal_q31_restore(&faulty, forged, old_size), MAGCAL_OK);
    assert_int_equal(memcmp(faulty.x_q28, base.x_q28, sizeof(base.x_q28)), 0);
    assert_int_equal(memcmp(faulty.L_q31, base.L_q31, sizeof(base.L_q31)), 0);
    magcal_q31_adapt_info_t info;
    assert_int_equal(magcal_q31_get_adapt(&faulty, &info), MAGCAL_OK);
    assert_int_equal(info.noise_scale_q16, 65536u);
    assert_int_equal(info.bias_rw_unT_sqrt_s, g_cfg.bias_rw_unT_sqrt_s);
    /* every truncation of the older buffer */
    for (uint32_t len = 0u; len < old_size; ++len) {
        assert_int_equal(magcal_q31_restore(&faulty, forged, len), MAGCAL_ERR_PERSIST_TRUNCATED);
    }
    /* another block version, a lag of 2, a zero noise scale (CRC intact) */
    const uint32_t words[3] = {0u, 4u, 1u};
    const uint32_t values[3] = {2u, 2u, 0u};
    const magcal_status_t want[3] = {MAGCAL_ERR_PERSIST_VERSION, MAGCAL_ERR_PERSIST_VALUE, MAGCAL_ERR_PERSIST_VALUE};
    for (int i = 0; i < 3; ++i) {
        memcpy(forged, buf, size);
        memcpy(forged + HEADER + 4u * words[i], &values[i], sizeof(values[i]));
        fix_crc(forged, size);
        fresh_target(&faulty);
        assert_int_equal(magcal_q31_restore(&faulty, forged, size), want[i]);
        assert_unchanged(&faulty);
    }
}

/* Findings Q1 and Q2 of docs/reliability.md. Q1: a count far beyond the
 * sensor range is refused before its conversion (which overflowed int64:
 * UBSan fails this test without the fix). Q2: the converged flag of the
 * estimate does not follow a flip of the unsealed bookkeeping. */
static void test_fault_findings(void **state)
{
    (void)state;
    warm_base();
    memcpy(&faulty, &base, sizeof(base));
    magcal_q31_sample_t m;
    magcal_q31_result_t r;
    to_q31(&samples[WARMUP], &m);
    m.b_counts[0] = INT32_MAX;
    m.b_counts[2] = INT32_MIN;
    assert_int_equal(magcal_q31_step(&faulty, &m, &r), MAGCAL_REJ_B_RANGE);
    assert_true(calibration_difference(&faulty, &base) == 0.0);

    memcpy(&faulty, &base, sizeof(base));
    faulty.track.converged = (uint8_t)(faulty.track.converged ^ 1u);
    magcal_q31_estimate_t e;
    assert_int_equal(magcal_q31_get_estimate(&faulty, &e), MAGCAL_OK);
    assert_int_equal(e.converged, 1u);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_bit_flips),
        cmocka_unit_test(test_accessors_refuse_upsets),
        cmocka_unit_test(test_check_and_recover_config),
        cmocka_unit_test(test_save_restore_round_trip),
        cmocka_unit_test(test_restore_refused),
        cmocka_unit_test(test_restore_older_payload),
        cmocka_unit_test(test_fault_findings),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
