/* SPDX-License-Identifier: Apache-2.0 */
/* Uses the installed library as a firmware would: a static filter, a
 * configuration, steps on a rotating field of constant magnitude with a
 * bias; exits non-zero unless the samples are used and the bias moves
 * toward the truth. */
#include <math.h>
#include <stdio.h>

#include "magcal/magcal.h"

static magcal_filter_t filt;

int main(void)
{
    magcal_config_t cfg;
    if (magcal_config_default(&cfg, MAGCAL_MODEL_9) != MAGCAL_OK || magcal_init(&filt, &cfg) != MAGCAL_OK) {
        return 1;
    }
    const double bias[3] = {800.0, -500.0, 300.0};
    const double h = 40000.0;
    int used = 0;
    for (int k = 0; k < 2000; ++k) {
        const double a = 0.05 * k, e = 0.031 * k;
        magcal_sample_t s = {(int64_t)k * 1000000, {0, 0, 0}, {0, 0, 0}, (magcal_real_t)h, 0};
        s.b_nT[0] = (magcal_real_t)(h * cos(a) * cos(e) + bias[0]);
        s.b_nT[1] = (magcal_real_t)(h * sin(a) * cos(e) + bias[1]);
        s.b_nT[2] = (magcal_real_t)(h * sin(e) + bias[2]);
        if (magcal_step(&filt, &s, NULL) == MAGCAL_OK) {
            ++used;
        }
    }
    magcal_estimate_t est;
    if (magcal_get_estimate(&filt, &est) != MAGCAL_OK) {
        return 1;
    }
    printf("consumer: %d samples used, bias %.1f %.1f %.1f nT, sizeof(magcal_filter_t) = %u\n", used,
           (double)est.bias_nT[0], (double)est.bias_nT[1], (double)est.bias_nT[2], (unsigned)sizeof(filt));
    for (int i = 0; i < 3; ++i) {
        if (fabs((double)est.bias_nT[i] - bias[i]) > 20.0) {
            return 1;
        }
    }
    return used == 2000 ? 0 : 1;
}
