/* SPDX-License-Identifier: Apache-2.0 */
/*
 * Test harness of the firmware example (app.c) on an emulated board: a
 * simulated magnetometer with a known calibration (bias and scale factors)
 * in a field of constant magnitude whose direction sweeps the sphere; the
 * example's task calibrates it from a deliberately imperfect ground
 * calibration. Exit status 0 only if every sample was used, the estimate
 * reached the truth, the saved state restores, and the headers and the
 * library report the same version.
 */
#include <stdint.h>
#include <string.h>

#include "app.h"
#include "board.h"
#include "magcal/magcal.h"

#define N_SAMPLES 3000
#define FIELD_NT 40000.0
#define BIAS_TOL_NT 15.0f
#define D_TOL 1.5e-3f

static const double true_bias_nT[3] = {800.0, -500.0, 300.0};
static const double true_d[3] = {0.01, -0.005, 0.008}; /* diagonal of D */

static float absf(float x)
{
    return x < 0.0f ? -x : x;
}

int main(void)
{
    /* Field direction (cos a cos e, sin a cos e, sin e), a += 0.05, e += 0.031
     * per sample, by exact rotation recurrences (no libm in the harness). */
    const double ca = 0.99875026039496628, sa = 0.049979169270678331;
    const double ce = 0.99951952998374292, se = 0.030995035048841478;
    double c1 = 1.0, s1 = 0.0, c2 = 1.0, s2 = 0.0;
    int used = 0;
    float cal[3] = {0.0f, 0.0f, 0.0f};

    board_puts("firmware: magcal ");
    board_puts(magcal_version());
    board_puts("\n");
    if (strcmp(magcal_version(), MAGCAL_VERSION_STRING) != 0) {
        return 1;
    }
    const magcal_status_t st = app_mag_init();
    if (st != MAGCAL_OK) {
        board_puts("firmware: app_mag_init: ");
        board_puts(magcal_status_str(st));
        board_puts("\n");
        return 1;
    }
    for (int k = 0; k < N_SAMPLES; ++k) {
        const double h[3] = {FIELD_NT * c1 * c2, FIELD_NT * s1 * c2, FIELD_NT * s2};
        float raw[3];
        /* B = (I + D)^-1 (H + b), D diagonal */
        for (int i = 0; i < 3; ++i) {
            raw[i] = (float)((h[i] + true_bias_nT[i]) / (1.0 + true_d[i]));
        }
        if (app_mag_sample((int64_t)k * 100000, raw, (float)FIELD_NT, cal) == MAGCAL_OK) {
            ++used;
        }
        const double c1n = c1 * ca - s1 * sa, c2n = c2 * ce - s2 * se;
        s1 = s1 * ca + c1 * sa;
        s2 = s2 * ce + c2 * se;
        c1 = c1n;
        c2 = c2n;
    }
    magcal_estimate_t est;
    if (app_mag_estimate(&est) != MAGCAL_OK) {
        return 1;
    }
    int ok = used == N_SAMPLES;
    board_puts("firmware: used ");
    board_put_int(used);
    board_puts(", bias (0.1 nT)");
    for (int i = 0; i < 3; ++i) {
        board_puts(" ");
        board_put_int((int32_t)(est.bias_nT[i] * 10.0f));
        ok = ok && absf(est.bias_nT[i] - (float)true_bias_nT[i]) < BIAS_TOL_NT;
        ok = ok && absf(est.D[i] - (float)true_d[i]) < D_TOL;
    }
    board_puts(", D (1e-6)");
    for (int i = 0; i < 3; ++i) {
        board_puts(" ");
        board_put_int((int32_t)(est.D[i] * 1e6f));
    }
    /* Bit patterns of the estimate: equal between two builds only if they
     * computed the same floats (docs/integration.md, fused multiply-add). */
    board_puts("\nfirmware: bits");
    for (int i = 0; i < 3; ++i) {
        uint32_t u;
        memcpy(&u, &est.bias_nT[i], sizeof u);
        board_puts(" ");
        board_put_hex(u);
    }
    board_puts("\n");
    ok = ok && app_mag_save() == MAGCAL_OK && app_mag_restore_check() == MAGCAL_OK;
    board_puts(ok ? "firmware: PASS\n" : "firmware: FAIL\n");
    return ok ? 0 : 1;
}
