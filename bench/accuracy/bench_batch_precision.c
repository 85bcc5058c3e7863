/* SPDX-License-Identifier: Apache-2.0 */
/* Precision of the batch solver in this build's scalar type: solves a
 * synthetic 18-state run (test/support/synth.h, seed 7) of N samples and
 * prints the status, then value and sigma of every state on one line.
 * Built for both flavours (bench_batch_precision_f32, _f64); compare the
 * two outputs (docs/accuracy.md has the command). */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "magcal/magcal_batch.h"
#include "synth.h"

static magcal_batch_t bt;

int main(int argc, char **argv)
{
    const long n = argc > 1 ? atol(argv[1]) : 11400;
    synth_config_t sc;
    synth_default_config(&sc, 7u, 1);
    magcal_config_t cfg;
    magcal_config_default(&cfg, MAGCAL_MODEL_18);
    cfg.ref_sigma_nT = (magcal_real_t)1e-3;
    if (magcal_batch_init(&bt, &cfg, NULL) != MAGCAL_OK) {
        return 1;
    }
    synth_t g;
    synth_init(&g, &sc);
    for (long k = 0; k < n; ++k) {
        synth_sample_t x;
        magcal_sample_t m;
        synth_next(&g, &x);
        memset(&m, 0, sizeof m);
        m.t_us = x.t_us;
        for (int i = 0; i < 3; ++i) {
            m.b_nT[i] = (magcal_real_t)x.b_nT[i];
            m.duty[i] = (magcal_real_t)x.duty[i];
        }
        m.href_nT = (magcal_real_t)x.href_nT;
        (void)magcal_batch_add(&bt, &m);
    }
    magcal_calibration_t cal;
    magcal_estimate_t e;
    const magcal_status_t st = magcal_batch_solve(&bt, &cal, NULL, 0u);
    printf("%d", (int)st);
    if (st == MAGCAL_OK && magcal_batch_get_estimate(&bt, &e) == MAGCAL_OK) {
        for (int i = 0; i < 3; ++i) {
            printf(" %.9g %.9g", (double)e.bias_nT[i], (double)e.bias_sigma_nT[i]);
        }
        for (int i = 0; i < 6; ++i) {
            printf(" %.9g %.9g", (double)e.D[i], (double)e.D_sigma[i]);
        }
        for (int i = 0; i < 9; ++i) {
            printf(" %.9g %.9g", (double)e.K_nT[i / 3][i % 3], (double)e.K_sigma_nT[i / 3][i % 3]);
        }
    }
    printf("\n");
    return st == MAGCAL_OK ? 0 : 1;
}
