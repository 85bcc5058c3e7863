/* SPDX-License-Identifier: Apache-2.0 */
/* Persistence: magcal_save / magcal_restore round trip (the estimate and
 * what the adaptation learnt), a buffer of the format before the
 * adaptation block, and every refused buffer (truncated, corrupted, wrong
 * version, wrong model, wrong format, implausible content, a forged
 * adaptation block) with the filter left unchanged. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include <cmocka.h>

#include "magcal/magcal.h"
#include "synth_sample.h"

#define BUF_MAX 4096
#define WARMUP 1500
#define HEADER 16u
/* The adaptation block at the start of the payload (src/magcal_save.c):
 * 4 u32 (version, lag, noise count, 0), 6 scalars (noise scale, the scale
 * of the covariance, random-walk factor, drift rate x3). */
#define BLOCK_WORDS 4u
#define BLOCK_REALS 6u
#define BLOCK ((uint32_t)(BLOCK_WORDS * 4u + BLOCK_REALS * sizeof(magcal_real_t)))
#define X_AT (HEADER + BLOCK)

static magcal_filter_t saved_from, target, snapshot;

static void feed(magcal_filter_t *f, synth_t *gen, int count)
{
    for (int k = 0; k < count; ++k) {
        synth_sample_t s;
        synth_next(gen, &s);
        magcal_sample_t m;
        synth_to_sample(&s, &m);
        (void)magcal_step(f, &m, NULL);
    }
}

/* A warmed-up 18-state filter (or 12-state when that is the largest compiled). */
static magcal_model_t model_under_test(void)
{
    return (MAGCAL_MAX_STATES >= 18) ? MAGCAL_MODEL_18 : MAGCAL_MODEL_12;
}

/* A filter of the default configuration (cfg, lag as given) warmed up on
 * synth data of that noise and lag, saved into buf. */
static uint32_t save_warm_with(uint8_t *buf, magcal_config_t *cfg, double noise_nT, int lag, uint8_t cfg_lag)
{
    synth_config_t sc;
    synth_t gen;
    synth_default_config(&sc, 77u, 1);
    for (int i = 0; i < 3; ++i) {
        sc.noise_nT[i] = noise_nT;
    }
    sc.lag = lag;
    synth_init(&gen, &sc);
    magcal_config_default(cfg, model_under_test());
    cfg->duty_lag = cfg_lag;
    assert_int_equal(magcal_init(&saved_from, cfg), MAGCAL_OK);
    feed(&saved_from, &gen, WARMUP);
    uint32_t written = 0;
    assert_int_equal(magcal_save(&saved_from, buf, BUF_MAX, &written), MAGCAL_OK);
    assert_int_equal(written, magcal_save_size(&saved_from));
    return written;
}

static uint32_t save_warm(uint8_t *buf, magcal_config_t *cfg)
{
    return save_warm_with(buf, cfg, 100.0, 0, 0u);
}

/* The test's own CRC-32 (IEEE, reflected), to forge buffers with a valid CRC. */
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

static void fix_crc(uint8_t *buf, uint32_t len)
{
    const uint32_t crc = crc32_ref(buf, len - 4u);
    memcpy(buf + len - 4u, &crc, sizeof(crc));
}

static void assert_same_estimate(const magcal_filter_t *a, const magcal_filter_t *b)
{
    magcal_estimate_t ea, eb;
    magcal_real_t ca[18 * 18], cb[18 * 18];
    assert_int_equal(magcal_get_estimate(a, &ea), MAGCAL_OK);
    assert_int_equal(magcal_get_estimate(b, &eb), MAGCAL_OK);
    assert_memory_equal(&ea, &eb, sizeof(ea));
    assert_int_equal(magcal_get_covariance(a, ca, 18 * 18), MAGCAL_OK);
    assert_int_equal(magcal_get_covariance(b, cb, 18 * 18), MAGCAL_OK);
    const int n = (int)ea.model;
    assert_memory_equal(ca, cb, (size_t)(n * n) * sizeof(ca[0]));
}

static void test_round_trip(void **state)
{
    (void)state;
    static uint8_t buf[BUF_MAX];
    magcal_config_t cfg;
    const uint32_t len = save_warm(buf, &cfg);
    const int n = (int)cfg.model;
    /* header, adaptation block, x, lower triangle of P, meaning block (12), used count, CRC */
    assert_int_equal(len, X_AT + (uint32_t)(n + n * (n + 1) / 2) * sizeof(magcal_real_t) + 12u + 4u + 4u);

    /* A reboot: a fresh filter, then restore. */
    assert_int_equal(magcal_init(&target, &cfg), MAGCAL_OK);
    assert_int_equal(magcal_restore(&target, buf, len), MAGCAL_OK);
    assert_same_estimate(&saved_from, &target);
    magcal_counters_t c1, c2;
    magcal_get_counters(&saved_from, &c1);
    magcal_get_counters(&target, &c2);
    assert_int_equal(c1.used, c2.used);

    /* Both continue on the same data and stay together (the restored one
     * restarts its clock, so only the first prediction differs slightly). */
    synth_config_t sc;
    synth_t g1, g2;
    synth_default_config(&sc, 78u, 1);
    synth_init(&g1, &sc);
    synth_init(&g2, &sc);
    feed(&saved_from, &g1, 500);
    feed(&target, &g2, 500);
    magcal_estimate_t e1, e2;
    magcal_get_estimate(&saved_from, &e1);
    magcal_get_estimate(&target, &e2);
    for (int i = 0; i < 3; ++i) {
        assert_true(fabs((double)e1.bias_nT[i] - (double)e2.bias_nT[i]) < 0.1 * (double)e1.bias_sigma_nT[i]);
    }
}

/* Restore of a bad buffer returns its status and changes nothing. */
static void expect_refused(const magcal_config_t *cfg, const uint8_t *buf, uint32_t len, magcal_status_t want)
{
    memcpy(&target, &snapshot, sizeof(target));
    assert_int_equal(magcal_restore(&target, buf, len), want);
    assert_same_estimate(&target, &snapshot);
    (void)cfg;
}

static void test_refused_buffers(void **state)
{
    (void)state;
    static uint8_t good[BUF_MAX], bad[BUF_MAX];
    magcal_config_t cfg;
    const uint32_t len = save_warm(good, &cfg);
    assert_int_equal(magcal_init(&snapshot, &cfg), MAGCAL_OK);

    /* Truncated: shorter than the header, and one byte short. */
    expect_refused(&cfg, good, HEADER - 1u, MAGCAL_ERR_PERSIST_TRUNCATED);
    expect_refused(&cfg, good, len - 1u, MAGCAL_ERR_PERSIST_TRUNCATED);

    /* Corrupted: every single-bit flip in the payload is caught by the CRC. */
    for (uint32_t byte = HEADER; byte < len; byte += 7u) {
        memcpy(bad, good, len);
        bad[byte] ^= (uint8_t)(1u << (byte % 8u));
        expect_refused(&cfg, bad, len, MAGCAL_ERR_PERSIST_CRC);
    }
    /* Not a magcal buffer. */
    memcpy(bad, good, len);
    bad[0] = 'X';
    expect_refused(&cfg, bad, len, MAGCAL_ERR_PERSIST_FORMAT);
    /* Wrong version: 1, the format before the meaning block, and the next one. */
    assert_int_equal(MAGCAL_PERSIST_VERSION, 2u);
    memcpy(bad, good, len);
    bad[4] = 1;
    bad[5] = 0;
    expect_refused(&cfg, bad, len, MAGCAL_ERR_PERSIST_VERSION);
    bad[4] = 3;
    expect_refused(&cfg, bad, len, MAGCAL_ERR_PERSIST_VERSION);
    /* Written with the other scalar type, or the other byte order. */
    memcpy(bad, good, len);
    bad[7] = (uint8_t)(sizeof(magcal_real_t) == 4u ? 8u : 4u);
    expect_refused(&cfg, bad, len, MAGCAL_ERR_PERSIST_FORMAT);
    memcpy(bad, good, len);
    {
        const uint8_t t = bad[8];
        bad[8] = bad[9];
        bad[9] = t;
    }
    expect_refused(&cfg, bad, len, MAGCAL_ERR_PERSIST_FORMAT);
    /* Wrong model: a 9-state filter refuses the buffer. */
    {
        magcal_config_t c9;
        magcal_config_default(&c9, MAGCAL_MODEL_9);
        static magcal_filter_t f9, f9_copy;
        assert_int_equal(magcal_init(&f9, &c9), MAGCAL_OK);
        memcpy(&f9_copy, &f9, sizeof(f9));
        assert_int_equal(magcal_restore(&f9, good, len), MAGCAL_ERR_PERSIST_MODEL);
        assert_same_estimate(&f9, &f9_copy);
    }
    /* Intact (valid CRC) but implausible: a bias of 10^6 nT. */
    memcpy(bad, good, len);
    {
        const magcal_real_t big = (magcal_real_t)(1e6 / 50000.0);
        memcpy(bad + X_AT, &big, sizeof(big));
        fix_crc(bad, len);
        expect_refused(&cfg, bad, len, MAGCAL_ERR_PERSIST_VALUE);
    }
    /* Intact but the covariance is not positive definite (first variance negative). */
    memcpy(bad, good, len);
    {
        const int n = (int)cfg.model;
        const magcal_real_t neg = (magcal_real_t)-1e-6;
        memcpy(bad + X_AT + (uint32_t)n * sizeof(magcal_real_t), &neg, sizeof(neg));
        fix_crc(bad, len);
        expect_refused(&cfg, bad, len, MAGCAL_ERR_PERSIST_VALUE);
    }
    /* Intact but a non-finite state value. */
    memcpy(bad, good, len);
    {
        const magcal_real_t nan = (magcal_real_t)NAN;
        memcpy(bad + X_AT + 4u * sizeof(magcal_real_t), &nan, sizeof(nan));
        fix_crc(bad, len);
        expect_refused(&cfg, bad, len, MAGCAL_ERR_PERSIST_VALUE);
    }
    /* The good buffer is accepted by the same filter. */
    memcpy(&target, &snapshot, sizeof(target));
    assert_int_equal(magcal_restore(&target, good, len), MAGCAL_OK);
    assert_same_estimate(&target, &saved_from);
}

/* A buffer holds normalised numbers: a filter configured with another field
 * normalisation or duty lag would read them as another calibration (issue
 * 13, item 4: b_x 1201.5 -> 961.2 nT). It refuses them, unchanged. */
static void test_refused_other_configuration(void **state)
{
    (void)state;
    static uint8_t good[BUF_MAX];
    magcal_config_t cfg;
    const uint32_t len = save_warm(good, &cfg);
    for (int c = 0; c < 3; ++c) {
        magcal_config_t other = cfg;
        if (c == 0) {
            other.field_norm_nT = cfg.field_norm_nT * (magcal_real_t)0.8;
        } else if (c == 1) {
            other.duty_lag = 1u;
        } else {
            other.field_norm_nT = cfg.field_norm_nT + (magcal_real_t)1.0; /* 1 nT: only the hash differs much */
        }
        assert_int_equal(magcal_init(&target, &other), MAGCAL_OK);
        memcpy(&snapshot, &target, sizeof(target));
        assert_int_equal(magcal_restore(&target, good, len), MAGCAL_ERR_PERSIST_CONFIG);
        assert_same_estimate(&target, &snapshot);
    }
    /* The configuration it was saved with takes it. */
    assert_int_equal(magcal_init(&target, &cfg), MAGCAL_OK);
    assert_int_equal(magcal_restore(&target, good, len), MAGCAL_OK);
    assert_same_estimate(&target, &saved_from);
}

static void assert_same_adapt(const magcal_filter_t *a, const magcal_filter_t *b)
{
    magcal_adapt_info_t ia, ib;
    assert_int_equal(magcal_get_adapt(a, &ia), MAGCAL_OK);
    assert_int_equal(magcal_get_adapt(b, &ib), MAGCAL_OK);
    assert_true(ia.noise_scale == ib.noise_scale);
    assert_true(ia.bias_rw_nT_sqrt_s == ib.bias_rw_nT_sqrt_s);
    assert_int_equal(ia.lag, ib.lag);
    for (int i = 0; i < 3; ++i) {
        assert_true(ia.bias_drift_nT_h[i] == ib.bias_drift_nT_h[i]);
    }
}

/* What the adaptation learnt survives the reboot: a noise 2.5 x the
 * configured one and lag-1 data found by MAGCAL_LAG_AUTO. The restored
 * filter then goes on as the one that saved (no new learning from 1). */
static void test_adaptation_restored(void **state)
{
    (void)state;
    static uint8_t buf[BUF_MAX];
    magcal_config_t cfg;
    const uint32_t len = save_warm_with(buf, &cfg, 250.0, 1, MAGCAL_LAG_AUTO);
    magcal_adapt_info_t learnt;
    assert_int_equal(magcal_get_adapt(&saved_from, &learnt), MAGCAL_OK);
    print_message("learnt: noise scale %.3f, lag %u\n", (double)learnt.noise_scale, (unsigned)learnt.lag);
    assert_true(learnt.noise_scale > (magcal_real_t)1.5);
    assert_int_equal(learnt.lag, 1);

    assert_int_equal(magcal_init(&target, &cfg), MAGCAL_OK);
    assert_int_equal(magcal_restore(&target, buf, len), MAGCAL_OK);
    assert_same_estimate(&saved_from, &target);
    assert_same_adapt(&saved_from, &target);

    /* Both continue on the same data and stay together. */
    synth_config_t sc;
    synth_t g1, g2;
    synth_default_config(&sc, 78u, 1);
    for (int i = 0; i < 3; ++i) {
        sc.noise_nT[i] = 250.0;
    }
    sc.lag = 1;
    synth_init(&g1, &sc);
    synth_init(&g2, &sc);
    feed(&saved_from, &g1, 500);
    feed(&target, &g2, 500);
    magcal_estimate_t e1, e2;
    magcal_adapt_info_t a1, a2;
    magcal_get_estimate(&saved_from, &e1);
    magcal_get_estimate(&target, &e2);
    magcal_get_adapt(&saved_from, &a1);
    magcal_get_adapt(&target, &a2);
    assert_int_equal(a2.lag, 1);
    assert_true(fabs((double)a1.noise_scale - (double)a2.noise_scale) < 0.01 * (double)a1.noise_scale);
    for (int i = 0; i < 3; ++i) {
        assert_true(fabs((double)e1.bias_nT[i] - (double)e2.bias_nT[i]) < 0.1 * (double)e1.bias_sigma_nT[i]);
    }

    /* A filter that does not learn the noise keeps the configured one. */
    magcal_config_t fixed = cfg;
    fixed.noise_window = 0u;
    fixed.drift_window = 0u;
    assert_int_equal(magcal_init(&target, &fixed), MAGCAL_OK);
    assert_int_equal(magcal_restore(&target, buf, len), MAGCAL_OK);
    magcal_adapt_info_t kept;
    assert_int_equal(magcal_get_adapt(&target, &kept), MAGCAL_OK);
    assert_true(kept.noise_scale == (magcal_real_t)1.0);
    assert_true(kept.bias_rw_nT_sqrt_s == fixed.bias_rw_nT_sqrt_s);
    assert_int_equal(kept.lag, 1);
    /* and goes on so: no drift rate without the drift adaptation */
    feed(&target, &g2, 50);
    assert_int_equal(magcal_get_adapt(&target, &kept), MAGCAL_OK);
    assert_true(kept.noise_scale == (magcal_real_t)1.0);
    assert_true(kept.bias_drift_nT_h[0] == (magcal_real_t)0.0);
}

/* A saved scale beyond the restoring filter's limits is held at them: a
 * noise scale of 0.3 (a filter with noise_scale_min 0.3 wrote it) into the
 * default minimum 0.5, the learnt one (1.8) into noise_scale_max 1.2, a
 * random-walk factor of 4 into drift_rw_max 1. */
static void test_adaptation_held_within_limits(void **state)
{
    (void)state;
    static uint8_t buf[BUF_MAX];
    magcal_config_t cfg;
    const uint32_t len = save_warm_with(buf, &cfg, 250.0, 0, 0u);
    const uint32_t reals = HEADER + BLOCK_WORDS * 4u;
    magcal_adapt_info_t a;

    magcal_config_t narrow = cfg;
    narrow.noise_scale_max = (magcal_real_t)1.2;
    narrow.drift_rw_max = (magcal_real_t)1.0;
    assert_int_equal(magcal_init(&target, &narrow), MAGCAL_OK);
    const magcal_real_t q4 = (magcal_real_t)4.0;
    memcpy(buf + reals + 2u * (uint32_t)sizeof(magcal_real_t), &q4, sizeof(q4));
    fix_crc(buf, len);
    assert_int_equal(magcal_restore(&target, buf, len), MAGCAL_OK);
    assert_int_equal(magcal_get_adapt(&target, &a), MAGCAL_OK);
    assert_true(a.noise_scale == narrow.noise_scale_max);
    assert_true(a.bias_rw_nT_sqrt_s == narrow.bias_rw_nT_sqrt_s);

    const magcal_real_t small = (magcal_real_t)0.3;
    memcpy(buf + reals, &small, sizeof(small));
    fix_crc(buf, len);
    assert_int_equal(magcal_init(&target, &cfg), MAGCAL_OK);
    assert_int_equal(magcal_restore(&target, buf, len), MAGCAL_OK);
    assert_int_equal(magcal_get_adapt(&target, &a), MAGCAL_OK);
    assert_true(a.noise_scale == cfg.noise_scale_min);
    assert_true(fabs((double)a.bias_rw_nT_sqrt_s - 2.0 * (double)cfg.bias_rw_nT_sqrt_s) <
                1e-6 * (double)cfg.bias_rw_nT_sqrt_s);
}

/* The buffer the format before the adaptation block wrote: header, x,
 * lower triangle of P, meaning block, used count, CRC (the block cut out
 * of a new buffer, the payload size and the CRC as that format had them). */
static uint32_t previous_format(const uint8_t *cur, uint32_t len, uint8_t *old)
{
    const uint32_t payload = len - HEADER - 4u - BLOCK;
    memcpy(old, cur, HEADER);
    memcpy(old + 12, &payload, sizeof(payload));
    memcpy(old + HEADER, cur + X_AT, payload);
    fix_crc(old, HEADER + payload + 4u);
    return HEADER + payload + 4u;
}

static void test_previous_format_restores(void **state)
{
    (void)state;
    static uint8_t buf[BUF_MAX], old[BUF_MAX];
    magcal_config_t cfg;
    const uint32_t len = save_warm_with(buf, &cfg, 250.0, 1, MAGCAL_LAG_AUTO);
    const uint32_t old_len = previous_format(buf, len, old);
    assert_int_equal(magcal_init(&target, &cfg), MAGCAL_OK);
    assert_int_equal(magcal_restore(&target, old, old_len), MAGCAL_OK);
    assert_same_estimate(&saved_from, &target);
    /* nothing learnt is known: the adaptation starts as configured */
    magcal_adapt_info_t a;
    assert_int_equal(magcal_get_adapt(&target, &a), MAGCAL_OK);
    assert_true(a.noise_scale == (magcal_real_t)1.0);
    assert_true(a.bias_rw_nT_sqrt_s == cfg.bias_rw_nT_sqrt_s);
    assert_int_equal(a.lag, 0);
    /* still checked as before: one byte short, a flipped bit, another lag */
    assert_int_equal(magcal_restore(&target, old, old_len - 1u), MAGCAL_ERR_PERSIST_TRUNCATED);
    old[HEADER + 3u] ^= 0x04u;
    assert_int_equal(magcal_restore(&target, old, old_len), MAGCAL_ERR_PERSIST_CRC);
    old[HEADER + 3u] ^= 0x04u;
    magcal_config_t other = cfg;
    other.duty_lag = 1u;
    assert_int_equal(magcal_init(&target, &other), MAGCAL_OK);
    assert_int_equal(magcal_restore(&target, old, old_len), MAGCAL_ERR_PERSIST_CONFIG);
}

/* An intact (valid CRC) buffer whose adaptation block no filter writes is
 * refused and changes nothing: another block version, a lag other than
 * the configured one or beyond 1, a noise scale not finite or not
 * positive or beyond any limit, a random-walk factor below 1 or beyond
 * any limit, a drift rate not finite, the reserved word set. */
static void test_refused_adaptation_block(void **state)
{
    (void)state;
    static uint8_t good[BUF_MAX], bad[BUF_MAX];
    magcal_config_t cfg;
    const uint32_t len = save_warm(good, &cfg);
    assert_int_equal(magcal_init(&snapshot, &cfg), MAGCAL_OK);
    const uint32_t reals = HEADER + BLOCK_WORDS * 4u;
    for (int c = 0; c < 12; ++c) {
        memcpy(bad, good, len);
        magcal_status_t want = MAGCAL_ERR_PERSIST_VALUE;
        uint32_t word_at = 0u, word = 0u;
        uint32_t real_at = 0u;
        magcal_real_t real = (magcal_real_t)0.0;
        switch (c) {
        case 0: word_at = HEADER; word = 2u; want = MAGCAL_ERR_PERSIST_VERSION; break;
        case 1: word_at = HEADER + 4u; word = 1u; break; /* lag 1 in a lag-0 filter */
        case 2: word_at = HEADER + 4u; word = 2u; break;
        case 3: word_at = HEADER + 12u; word = 1u; break;
        case 4: real_at = reals; real = (magcal_real_t)NAN; break;
        case 5: real_at = reals; real = (magcal_real_t)0.0; break;
        case 6: real_at = reals + (uint32_t)sizeof(magcal_real_t); real = (magcal_real_t)0.0; break;
        case 7: real_at = reals + 2u * (uint32_t)sizeof(magcal_real_t); real = (magcal_real_t)0.5; break;
        case 8: real_at = reals; real = (magcal_real_t)200.0; break; /* beyond any noise_scale_max */
        case 9: real_at = reals + (uint32_t)sizeof(magcal_real_t); real = (magcal_real_t)NAN; break;
        case 10: real_at = reals + 2u * (uint32_t)sizeof(magcal_real_t); real = (magcal_real_t)1e9; break;
        default: real_at = reals + 4u * (uint32_t)sizeof(magcal_real_t); real = (magcal_real_t)INFINITY; break;
        }
        if (word_at != 0u) {
            memcpy(bad + word_at, &word, sizeof(word));
        } else {
            memcpy(bad + real_at, &real, sizeof(real));
        }
        fix_crc(bad, len);
        expect_refused(&cfg, bad, len, want);
    }
    /* the same lag 1 block is taken by a MAGCAL_LAG_AUTO filter of a lag-1 save */
    magcal_config_t cfg_auto;
    const uint32_t len_auto = save_warm_with(good, &cfg_auto, 100.0, 1, MAGCAL_LAG_AUTO);
    assert_int_equal(magcal_init(&target, &cfg_auto), MAGCAL_OK);
    assert_int_equal(magcal_restore(&target, good, len_auto), MAGCAL_OK);
}

static void test_save_errors(void **state)
{
    (void)state;
    static uint8_t buf[BUF_MAX];
    magcal_config_t cfg;
    const uint32_t len = save_warm(buf, &cfg);
    uint32_t written = 123u;
    assert_int_equal(magcal_save(&saved_from, buf, len - 1u, &written), MAGCAL_ERR_PERSIST_SPACE);
    assert_int_equal(written, 0u);
    assert_int_equal(magcal_save(NULL, buf, len, &written), MAGCAL_ERR_NULL);
    assert_int_equal(magcal_save(&saved_from, NULL, len, &written), MAGCAL_ERR_NULL);
    assert_int_equal(magcal_restore(NULL, buf, len), MAGCAL_ERR_NULL);
    assert_int_equal(magcal_restore(&saved_from, NULL, len), MAGCAL_ERR_NULL);
    static magcal_filter_t zeroed;
    memset(&zeroed, 0, sizeof(zeroed));
    assert_int_equal(magcal_save(&zeroed, buf, len, &written), MAGCAL_ERR_NOT_INIT);
    assert_int_equal(magcal_restore(&zeroed, buf, len), MAGCAL_ERR_NOT_INIT);
    assert_int_equal(magcal_save_size(&zeroed), 0u);
    assert_int_equal(magcal_save_size(NULL), 0u);
    assert_int_equal(magcal_save(&saved_from, buf, len, NULL), MAGCAL_OK);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_round_trip),
        cmocka_unit_test(test_refused_buffers),
        cmocka_unit_test(test_refused_other_configuration),
        cmocka_unit_test(test_adaptation_restored),
        cmocka_unit_test(test_adaptation_held_within_limits),
        cmocka_unit_test(test_previous_format_restores),
        cmocka_unit_test(test_refused_adaptation_block),
        cmocka_unit_test(test_save_errors),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
