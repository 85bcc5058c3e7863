/* SPDX-License-Identifier: Apache-2.0 */
/* Issue 13 item 10: the configuration checksum read the padding bytes of
 * the caller's magcal_config_t, which may be uninitialised (MemorySanitizer:
 * use-of-uninitialized-value in the checksum comparison of magcal_check).
 * magcal_init and magcal_recover_config now copy the fields into a cleared
 * struct. Checked: a configuration whose padding bytes are garbage gives
 * the same filter object (configuration copy and its checksum, byte for
 * byte) and the same answers as one whose padding is zero; every byte of
 * the copy that is not a field is zero; and the copy has every field (a
 * configuration with every field non-zero is copied exactly). The table of
 * fields below finds the padding; it is complete when the fields cover
 * sizeof(magcal_config_t) minus the bytes the checks find zero. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include <cmocka.h>
#include <math.h>

#include "magcal/magcal.h"

typedef struct {
    size_t off, size;
} field_t;

#define FIELD(m) {offsetof(magcal_config_t, m), sizeof(((magcal_config_t *)0)->m)}
static const field_t k_fields[] = {
    FIELD(model),          FIELD(duty_lag),           FIELD(field_norm_nT),      FIELD(sensor_noise_nT),
    FIELD(ref_sigma_nT),   FIELD(ref_sigma_rel),      FIELD(bias_rw_nT_sqrt_s),  FIELD(d_rw_sqrt_s),
    FIELD(k_rw_nT_sqrt_s), FIELD(gate_nis),           FIELD(ukf_alpha),          FIELD(ukf_beta),
    FIELD(ukf_kappa),      FIELD(init_bias_nT),       FIELD(init_D),             FIELD(init_K_nT),
    FIELD(init_bias_sigma_nT), FIELD(init_d_sigma),   FIELD(init_k_sigma_nT),    FIELD(max_bias_nT),
    FIELD(eig_min),        FIELD(eig_max),            FIELD(max_k_nT),           FIELD(sensor_range_nT),
    FIELD(href_min_nT),    FIELD(href_max_nT),        FIELD(max_gap_s),          FIELD(conv_bias_sigma_nT),
    FIELD(conv_d_sigma),   FIELD(conv_k_sigma_nT),    FIELD(conv_min_used),      FIELD(divergence_rejects),
    FIELD(divergence_inflation), FIELD(jump_window),  FIELD(jump_threshold),     FIELD(spike_threshold),
    FIELD(stuck_run),      FIELD(noise_window),       FIELD(noise_scale_min),    FIELD(noise_scale_max),
    FIELD(drift_window),   FIELD(drift_rw_max),       FIELD(fit_window),         FIELD(fit_lag_llr),
    FIELD(fit_autocorr),   FIELD(integrity_check),    FIELD(ukf_transform),
    /* issue 14: the terms (a nested struct with padding of its own) */
    FIELD(aux.terms), FIELD(aux.temp_ref_C), FIELD(aux.temp_scale_C), FIELD(aux.temp_min_C), FIELD(aux.temp_max_C),
    FIELD(aux.aux_scale), FIELD(aux.aux_max), FIELD(aux.hold_s), FIELD(aux.temp_deadband_C), FIELD(aux.init_temp_bias_nT_C),
    FIELD(aux.init_temp_D_C), FIELD(aux.init_aux_G_nT), FIELD(aux.init_temp_bias_sigma_nT_C),
    FIELD(aux.init_temp_D_sigma_C), FIELD(aux.init_aux_G_sigma_nT), FIELD(aux.temp_bias_rw), FIELD(aux.temp_D_rw),
    FIELD(aux.aux_G_rw), FIELD(aux.max_temp_bias_nT_C), FIELD(aux.max_temp_D_C), FIELD(aux.max_aux_G_nT),
    FIELD(aux.init_misalign_rad), FIELD(aux.init_misalign_sigma_rad), FIELD(aux.misalign_rw), FIELD(aux.max_misalign_rad),
};
#define N_FIELDS (sizeof(k_fields) / sizeof(k_fields[0]))
#define GARBAGE 0xA5u
#define N_SAMPLES 200
#define US_PER_S 1000000

static unsigned char g_is_field[sizeof(magcal_config_t)];
static size_t g_padding;

static void map_fields(void)
{
    memset(g_is_field, 0, sizeof(g_is_field));
    size_t covered = 0;
    for (size_t i = 0; i < N_FIELDS; ++i) {
        assert_true(k_fields[i].off + k_fields[i].size <= sizeof(magcal_config_t));
        for (size_t b = 0; b < k_fields[i].size; ++b) {
            assert_int_equal(g_is_field[k_fields[i].off + b], 0); /* no overlap */
            g_is_field[k_fields[i].off + b] = 1u;
        }
        covered += k_fields[i].size;
    }
    g_padding = sizeof(magcal_config_t) - covered;
}

/* The same fields as *c, every padding byte set to v. */
static void with_padding(magcal_config_t *out, const magcal_config_t *c, unsigned char v)
{
    memcpy(out, c, sizeof(*out));
    unsigned char *p = (unsigned char *)out;
    for (size_t b = 0; b < sizeof(*out); ++b) {
        if (!g_is_field[b]) {
            p[b] = v;
        }
    }
}

static void run_samples(magcal_filter_t *f, magcal_estimate_t *e)
{
    magcal_sample_t s;
    memset(&s, 0, sizeof(s));
    for (int k = 0; k < N_SAMPLES; ++k) {
        /* a field turning about two axes, |H| from the truth b = (100, -50, 30) nT */
        const double a = 0.05 * (double)k, c = 0.031 * (double)k;
        const double h[3] = {40000.0 * cos(a) * cos(c), 40000.0 * sin(a) * cos(c), 40000.0 * sin(c)};
        s.t_us = (int64_t)(k + 1) * US_PER_S;
        s.b_nT[0] = (magcal_real_t)(h[0] + 100.0);
        s.b_nT[1] = (magcal_real_t)(h[1] - 50.0);
        s.b_nT[2] = (magcal_real_t)(h[2] + 30.0);
        s.href_nT = (magcal_real_t)40000.0;
        (void)magcal_step(f, &s, NULL);
    }
    assert_int_equal(magcal_get_estimate(f, e), MAGCAL_OK);
}

static void test_padding_not_read(void **state)
{
    (void)state;
    map_fields();
    magcal_config_t d, zero_pad, junk_pad;
    assert_int_equal(magcal_config_default(&d, MAGCAL_MODEL_18), MAGCAL_OK);
    with_padding(&zero_pad, &d, 0u);
    with_padding(&junk_pad, &d, (unsigned char)GARBAGE);
    static magcal_filter_t f0, f1;
    assert_int_equal(magcal_init(&f0, &zero_pad), MAGCAL_OK);
    assert_int_equal(magcal_init(&f1, &junk_pad), MAGCAL_OK);
    /* the copies and their checksums are the same bytes; the copy's padding is zero */
    assert_memory_equal(&f0.cfg, &f1.cfg, sizeof(f0.cfg));
    assert_memory_equal(f0.sum_cfg, f1.sum_cfg, sizeof(f0.sum_cfg));
    const unsigned char *p = (const unsigned char *)&f1.cfg;
    for (size_t b = 0; b < sizeof(f1.cfg); ++b) {
        if (!g_is_field[b]) {
            assert_int_equal(p[b], 0u);
        }
    }
    magcal_estimate_t e0, e1;
    run_samples(&f0, &e0);
    run_samples(&f1, &e1);
    assert_memory_equal(&e0, &e1, sizeof(e0));
    /* recover_config with garbage padding is the same configuration too */
    assert_int_equal(magcal_recover_config(&f1, &junk_pad), MAGCAL_OK);
    assert_memory_equal(&f0.cfg, &f1.cfg, sizeof(f0.cfg));
    assert_memory_equal(f0.sum_cfg, f1.sum_cfg, sizeof(f0.sum_cfg));
}

/* Every field is copied: a configuration with every field non-zero (and
 * valid) comes out exactly, its padding zero. */
static void test_every_field_copied(void **state)
{
    (void)state;
    map_fields();
    magcal_config_t c;
    assert_int_equal(magcal_config_default(&c, MAGCAL_MODEL_18), MAGCAL_OK);
    c.duty_lag = 1u;
    c.ref_sigma_rel = (magcal_real_t)1e-3;
    c.ukf_kappa = (magcal_real_t)0.5;
    c.ukf_transform = MAGCAL_UKF_STATE;
    for (int i = 0; i < 3; ++i) {
        c.init_bias_nT[i] = (magcal_real_t)(10.0 * (i + 1));
        for (int j = 0; j < 3; ++j) {
            c.init_K_nT[i][j] = (magcal_real_t)(i * 3 + j + 1);
        }
    }
    for (int i = 0; i < 6; ++i) {
        c.init_D[i] = (magcal_real_t)(1e-4 * (i + 1));
    }
    c.integrity_check = 0xFFu; /* as the filter stores it */
    if (MAGCAL_MAX_STATES >= (int)MAGCAL_MODEL_18 + MAGCAL_MAX_TERM_STATES) {
        c.aux.terms = (uint8_t)MAGCAL_TERMS_ALL;
    } else {
        skip(); /* a build without the term states cannot hold every field non-zero and valid */
    }
    for (int i = 0; i < 3; ++i) {
        c.aux.init_temp_bias_nT_C[i] = (magcal_real_t)(1.0 + i);
        c.aux.init_temp_D_C[i] = (magcal_real_t)(1e-5 * (i + 1));
        c.aux.init_aux_G_nT[0][i] = (magcal_real_t)(5.0 + i);
        c.aux.init_aux_G_nT[1][i] = (magcal_real_t)(-5.0 - i);
    }
    c.aux.temp_bias_rw = (magcal_real_t)1e-3;
    c.aux.temp_D_rw = (magcal_real_t)1e-9;
    c.aux.aux_G_rw = (magcal_real_t)1e-2;
    c.aux.misalign_rw = (magcal_real_t)1e-6;
    for (int i = 0; i < 3; ++i) {
        c.aux.init_misalign_rad[i] = (magcal_real_t)(1e-2 * (i + 1));
    }
    const unsigned char *q = (const unsigned char *)&c;
    for (size_t i = 0; i < N_FIELDS; ++i) {
        int nonzero = 0;
        for (size_t b = 0; b < k_fields[i].size; ++b) {
            nonzero |= q[k_fields[i].off + b] != 0u;
        }
        assert_true(nonzero);
    }
    magcal_config_t in;
    with_padding(&in, &c, (unsigned char)GARBAGE);
    static magcal_filter_t f;
    assert_int_equal(magcal_init(&f, &in), MAGCAL_OK);
    magcal_config_t want;
    with_padding(&want, &c, 0u);
    assert_memory_equal(&f.cfg, &want, sizeof(want));
    print_message("magcal_config_t: %zu bytes, %zu fields, %zu padding bytes\n", sizeof(magcal_config_t),
                  (size_t)N_FIELDS, g_padding);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_padding_not_read),
        cmocka_unit_test(test_every_field_copied),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
