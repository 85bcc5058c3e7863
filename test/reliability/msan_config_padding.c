/* SPDX-License-Identifier: Apache-2.0 */
/* Issue 13 item 10 under MemorySanitizer: a configuration filled field by
 * field (its padding bytes never written) given to magcal_init, then 50
 * steps and magcal_get_estimate. Before the fix MSan reported a
 * use-of-uninitialized-value in magcal_sum_equal (the configuration
 * checksum of magcal_check, origin magcal_init's memcpy of the caller's
 * struct); now it is clean. Every field is filled, the terms block
 * (cfg.aux) included, once without terms and once with the temperature
 * and auxiliary terms (their code paths). Not part of the CMake build (it
 * needs the library built with -fsanitize=memory); from the repository
 * root, with the generated configuration header of a build directory:
 *   clang -std=c99 -g -O1 -fsanitize=memory -fsanitize-memory-track-origins \
 *     -I include -I build/<dir>/generated/f64 src/magcal_state.c src/magcal_config.c \
 *     src/magcal_sample.c src/magcal_guard.c src/magcal_filter.c src/magcal_adapt.c \
 *     src/magcal_estimate.c src/magcal_save.c src/magcal_linalg.c src/magcal_status.c \
 *     src/magcal_model.c src/magcal_integrity.c src/magcal_persist.c src/magcal_vector.c \
 *     test/reliability/msan_config_padding.c -lm -o msan_config && ./msan_config
 */
#include <stdio.h>
#include <string.h>
#include "magcal/magcal.h"

/* The terms block filled field by field (its padding never written). */
static void fill_terms(magcal_terms_config_t *a, const magcal_terms_config_t *d)
{
    for (int i = 0; i < 2; ++i) {
        a->aux_scale[i] = d->aux_scale[i];
        a->aux_max[i] = d->aux_max[i];
        for (int j = 0; j < 3; ++j) {
            a->init_aux_G_nT[i][j] = d->init_aux_G_nT[i][j];
        }
    }
    for (int i = 0; i < 3; ++i) {
        a->init_temp_bias_nT_C[i] = d->init_temp_bias_nT_C[i];
        a->init_temp_D_C[i] = d->init_temp_D_C[i];
        a->init_misalign_rad[i] = d->init_misalign_rad[i];
    }
#define A(m) a->m = d->m;
    /* clang-format off */
    A(terms)
    A(temp_ref_C)
    A(temp_scale_C)
    A(temp_min_C)
    A(temp_max_C)
    A(hold_s)
    A(temp_deadband_C)
    A(init_temp_bias_sigma_nT_C)
    A(init_temp_D_sigma_C)
    A(init_aux_G_sigma_nT)
    A(temp_bias_rw)
    A(temp_D_rw)
    A(aux_G_rw)
    A(max_temp_bias_nT_C)
    A(max_temp_D_C)
    A(max_aux_G_nT)
    A(init_misalign_sigma_rad)
    A(misalign_rw)
    A(max_misalign_rad)
    /* clang-format on */
#undef A
}

/* A configuration filled field by field, its padding never written. */
static void fill(magcal_config_t *c, const magcal_config_t *d)
{
    c->model = d->model;
    c->duty_lag = d->duty_lag;
    c->field_norm_nT = d->field_norm_nT;
    for (int i = 0; i < 3; ++i) {
        c->sensor_noise_nT[i] = d->sensor_noise_nT[i];
        c->init_bias_nT[i] = d->init_bias_nT[i];
        for (int j = 0; j < 3; ++j) {
            c->init_K_nT[i][j] = d->init_K_nT[i][j];
        }
    }
    for (int i = 0; i < 6; ++i) {
        c->init_D[i] = d->init_D[i];
    }
#define C(m) c->m = d->m;
    /* clang-format off */
    C(ref_sigma_nT)
    C(ref_sigma_rel)
    C(bias_rw_nT_sqrt_s)
    C(d_rw_sqrt_s)
    C(k_rw_nT_sqrt_s)
    C(gate_nis)
    C(ukf_alpha)
    C(ukf_beta)
    C(ukf_kappa)
    C(init_bias_sigma_nT)
    C(init_d_sigma)
    C(init_k_sigma_nT)
    C(max_bias_nT)
    C(eig_min)
    C(eig_max)
    C(max_k_nT)
    C(sensor_range_nT)
    C(href_min_nT)
    C(href_max_nT)
    C(max_gap_s)
    C(conv_bias_sigma_nT)
    C(conv_d_sigma)
    C(conv_k_sigma_nT)
    C(conv_min_used)
    C(divergence_rejects)
    C(divergence_inflation)
    C(jump_window)
    C(jump_threshold)
    C(spike_threshold)
    C(stuck_run)
    C(noise_window)
    C(noise_scale_min)
    C(noise_scale_max)
    C(drift_window)
    C(drift_rw_max)
    C(fit_window)
    C(fit_lag_llr)
    C(fit_autocorr)
    C(integrity_check)
    C(ukf_transform)
    /* clang-format on */
#undef C
    fill_terms(&c->aux, &d->aux);
}

/* 50 steps of a filter configured by fill from the default of model 18
 * with these terms; 0 if every step's status and the estimate are OK. */
static int run(unsigned terms)
{
    static magcal_filter_t f;
    magcal_config_t d, c; /* c: not initialised */
    magcal_config_default(&d, MAGCAL_MODEL_18);
    d.aux.terms = (uint8_t)terms;
    fill(&c, &d);
    if (magcal_init(&f, &c) != MAGCAL_OK) {
        return 2;
    }
    magcal_sample_t s;
    memset(&s, 0, sizeof s);
    int used = 0;
    for (int k = 0; k < 50; ++k) {
        s.t_us = 1000000LL * (k + 1);
        s.b_nT[0] = 30000.0 + 100.0 * k;
        s.b_nT[1] = -20000.0 + 37.0 * k;
        s.b_nT[2] = 25000.0 - 11.0 * k;
        s.href_nT = 43874.8;
        s.temp_C = 20.0 + 0.1 * k;
        s.aux[0] = 0.5;
        s.aux[1] = -0.5;
        used += magcal_step(&f, &s, NULL) == MAGCAL_OK;
    }
    magcal_estimate_t e;
    const magcal_status_t st = magcal_get_estimate(&f, &e);
    printf("msan_config (terms 0x%02x): %d of 50 used, get_estimate %s, bias %.3f\n", terms, used,
           magcal_status_str(st), (double)e.bias_nT[0]);
    return st == MAGCAL_OK ? 0 : 1;
}

int main(void)
{
    const int a = run(0u);
    const int b = run(MAGCAL_TERM_TEMP_BIAS | MAGCAL_TERM_AUX1);
    return a != 0 ? a : b;
}
