/* SPDX-License-Identifier: Apache-2.0 */
/* The oldest buffer magcal_restore takes: saved by a filter without the
 * misalignment states (before issue 15) AND in the format before the float
 * adaptation block (before issue 12), restored into a filter configured
 * with MAGCAL_TERM_MISALIGN (src/magcal_save.c: the second open, at the
 * saved state count, of a plain payload). The buffer is built the way
 * test_persistence builds its previous-format buffers: the adaptation
 * block cut out of a current save, the payload size and the CRC as that
 * format had them. Restored: the 18 saved states and their covariance
 * exactly, the misalignment at its configured prior (uncorrelated), the
 * adaptation as configured (nothing learnt is known). Synthetic data of
 * known truth (test/support/synth.h, fixed seed). */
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
#define SEED 79u
#define NOISE_NT 250.0 /* the noise scale learnt is then not 1 (what the old format cannot carry) */
#define HEADER 16u
#define PAYLOAD_SIZE_AT 12u
/* The adaptation block at the start of the payload (src/magcal_save.c):
 * 4 u32 (version, lag, noise count, 0), 6 scalars. */
#define BLOCK ((uint32_t)(4u * 4u + 6u * sizeof(magcal_real_t)))
#define N_SAVED 18
#define N_MIS 3
#define N_ALL (N_SAVED + N_MIS)
#define MEANING_BYTES 12u
#define CRC_BYTES 4u
#define CRC32_POLY 0xEDB88320u /* IEEE, reflected */
#define USED_BYTES 4u
/* a prior of the misalignment that is not 0, to see it restored */
#define MIS_X_RAD 0.01
#define MIS_Z_RAD (-0.004)
#define MIS_SIGMA_RAD 0.03
#define REL_TOL 1e-6

static magcal_filter_t saved_from, target;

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

/* CRC-32 (IEEE, reflected) over all but the last 4 bytes, written there. */
static void fix_crc(uint8_t *buf, uint32_t len)
{
    uint32_t crc = 0xFFFFFFFFu;
    for (uint32_t i = 0; i < len - CRC_BYTES; ++i) {
        crc ^= buf[i];
        for (int b = 0; b < 8; ++b) {
            crc = (crc & 1u) ? (crc >> 1) ^ CRC32_POLY : crc >> 1;
        }
    }
    crc = ~crc;
    memcpy(buf + len - CRC_BYTES, &crc, sizeof(crc));
}

/* The current buffer with its adaptation block cut out. */
static uint32_t previous_format(const uint8_t *cur, uint32_t len, uint8_t *old)
{
    const uint32_t payload = len - HEADER - CRC_BYTES - BLOCK;
    memcpy(old, cur, HEADER);
    memcpy(old + PAYLOAD_SIZE_AT, &payload, sizeof(payload));
    memcpy(old + HEADER, cur + HEADER + BLOCK, payload);
    fix_crc(old, HEADER + payload + CRC_BYTES);
    return HEADER + payload + CRC_BYTES;
}

static void test_oldest_buffer_into_misalignment(void **state)
{
    (void)state;
    if (MAGCAL_MAX_MODEL < N_SAVED || MAGCAL_MAX_STATES < N_ALL || MAGCAL_MAX_TERM_STATES_COMPILED < N_MIS) {
        skip(); /* a build without the 18-state model or the misalignment states */
    }
    static uint8_t buf[BUF_MAX], old[BUF_MAX];
    synth_config_t sc;
    synth_t gen;
    synth_default_config(&sc, SEED, 1);
    for (int i = 0; i < 3; ++i) {
        sc.noise_nT[i] = NOISE_NT;
    }
    synth_init(&gen, &sc);
    magcal_config_t c0;
    assert_int_equal(magcal_config_default(&c0, MAGCAL_MODEL_18), MAGCAL_OK);
    assert_int_equal(magcal_init(&saved_from, &c0), MAGCAL_OK);
    feed(&saved_from, &gen, WARMUP);
    uint32_t len = 0u;
    assert_int_equal(magcal_save(&saved_from, buf, BUF_MAX, &len), MAGCAL_OK);
    const uint32_t old_len = previous_format(buf, len, old);
    /* the oldest layout: header, x, lower triangle of P, meaning, used count, CRC */
    assert_int_equal(old_len, HEADER + (uint32_t)(N_SAVED + N_SAVED * (N_SAVED + 1) / 2) * sizeof(magcal_real_t) +
                                  MEANING_BYTES + USED_BYTES + CRC_BYTES);
    magcal_adapt_info_t learnt;
    assert_int_equal(magcal_get_adapt(&saved_from, &learnt), MAGCAL_OK);
    assert_true(learnt.noise_scale != (magcal_real_t)1.0);

    magcal_config_t c = c0;
    c.aux.terms = (uint8_t)MAGCAL_TERM_MISALIGN;
    c.aux.init_misalign_rad[0] = (magcal_real_t)MIS_X_RAD;
    c.aux.init_misalign_rad[2] = (magcal_real_t)MIS_Z_RAD;
    c.aux.init_misalign_sigma_rad = (magcal_real_t)MIS_SIGMA_RAD;
    assert_int_equal(magcal_init(&target, &c), MAGCAL_OK);
    assert_int_equal(magcal_restore(&target, old, old_len), MAGCAL_OK);

    /* the saved states, exactly */
    magcal_estimate_t e0, e1;
    assert_int_equal(magcal_get_estimate(&saved_from, &e0), MAGCAL_OK);
    assert_int_equal(magcal_get_estimate(&target, &e1), MAGCAL_OK);
    assert_memory_equal(e0.bias_nT, e1.bias_nT, sizeof(e0.bias_nT));
    assert_memory_equal(e0.bias_sigma_nT, e1.bias_sigma_nT, sizeof(e0.bias_sigma_nT));
    assert_memory_equal(e0.D, e1.D, sizeof(e0.D));
    assert_memory_equal(e0.D_sigma, e1.D_sigma, sizeof(e0.D_sigma));
    assert_memory_equal(e0.K_nT, e1.K_nT, sizeof(e0.K_nT));
    assert_memory_equal(e0.K_sigma_nT, e1.K_sigma_nT, sizeof(e0.K_sigma_nT));
    assert_int_equal(e1.terms, MAGCAL_TERM_MISALIGN);
    /* the misalignment at its prior */
    for (int i = 0; i < 3; ++i) {
        assert_true(e1.misalign_rad[i] == c.aux.init_misalign_rad[i]);
        assert_true(fabs((double)e1.misalign_sigma_rad[i] - MIS_SIGMA_RAD) < REL_TOL * MIS_SIGMA_RAD);
    }
    /* the covariance: the saved block as saved, the misalignment rows
     * uncorrelated with it */
    static magcal_real_t p0[N_SAVED * N_SAVED], p1[N_ALL * N_ALL];
    assert_int_equal(magcal_get_covariance(&saved_from, p0, N_SAVED * N_SAVED), MAGCAL_OK);
    assert_int_equal(magcal_get_covariance(&target, p1, N_ALL * N_ALL), MAGCAL_OK);
    for (int i = 0; i < N_ALL; ++i) {
        for (int j = 0; j < N_ALL; ++j) {
            const magcal_real_t v = p1[i * N_ALL + j];
            if (i < N_SAVED && j < N_SAVED) {
                assert_true(v == p0[i * N_SAVED + j]);
            } else if (i != j) {
                assert_true(v == (magcal_real_t)0.0);
            } else {
                assert_true(v > (magcal_real_t)0.0);
            }
        }
    }
    /* nothing learnt is known: the adaptation as configured */
    magcal_adapt_info_t a;
    assert_int_equal(magcal_get_adapt(&target, &a), MAGCAL_OK);
    assert_true(a.noise_scale == (magcal_real_t)1.0);
    assert_true(a.bias_rw_nT_sqrt_s == c.bias_rw_nT_sqrt_s);
    assert_int_equal(a.lag, 0);
    magcal_counters_t n0, n1;
    magcal_get_counters(&saved_from, &n0);
    magcal_get_counters(&target, &n1);
    assert_int_equal(n0.used, n1.used);

    /* still checked: a flipped bit is refused and leaves the filter as it was */
    old[HEADER + 3u] ^= 0x04u;
    assert_int_equal(magcal_restore(&target, old, old_len), MAGCAL_ERR_PERSIST_CRC);
    magcal_estimate_t e2;
    assert_int_equal(magcal_get_estimate(&target, &e2), MAGCAL_OK);
    assert_memory_equal(&e1, &e2, sizeof(e1));
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_oldest_buffer_into_misalignment),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
