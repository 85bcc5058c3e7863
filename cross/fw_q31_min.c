/* SPDX-License-Identifier: Apache-2.0 */
/* Minimal firmware image of the fixed-point filter, integers only: the
 * library the way a no-FPU on-board computer links it. Whatever floating
 * point helper routine this image holds was pulled in by the library, so
 * test/q31/check_no_float.sh on it proves the build links none.
 * Exit status: 0 if the filter used samples. */
#include <stdint.h>

#include "magcal/magcal_q31.h"

#define FW_N_DIRECTIONS 8
#define FW_N_SAMPLES 64
#define FW_SAMPLE_PERIOD_US 1000000
#define FW_FIELD_COUNTS 45000 /* 1 count = 1 nT */
#define FW_BIAS_COUNTS 1500
#define FW_UNIT 1000 /* directions in thousandths */

/* Directions of the field in the sensor frame, thousandths; volatile so the
 * compiler cannot evaluate the filter at build time. */
static volatile const int32_t g_dirs[FW_N_DIRECTIONS][3] = {
    {1000, 0, 0}, {0, 1000, 0}, {0, 0, 1000}, {577, 577, 577},
    {-707, 707, 0}, {0, -707, -707}, {-1000, 0, 0}, {600, -800, 0},
};

static magcal_q31_filter_t g_filter;

int main(void)
{
    magcal_q31_config_t cfg;
    magcal_q31_sample_t s;
    magcal_q31_result_t r;
    magcal_q31_estimate_t est;
    magcal_counters_t cnt;
    int32_t cal[3];
    int k, i;

    if (magcal_q31_config_default(&cfg, MAGCAL_MODEL_18) != MAGCAL_OK) {
        return 1;
    }
    if (magcal_q31_init(&g_filter, &cfg) != MAGCAL_OK) {
        return 2;
    }
    for (k = 0; k < FW_N_SAMPLES; ++k) {
        s.t_us = (int64_t)k * FW_SAMPLE_PERIOD_US;
        for (i = 0; i < 3; ++i) {
            s.b_counts[i] = g_dirs[k % FW_N_DIRECTIONS][i] * (FW_FIELD_COUNTS / FW_UNIT) + FW_BIAS_COUNTS;
            s.duty_q15[i] = (k % 3 == i) ? MAGCAL_Q31_DUTY_ONE / 2 : 0;
        }
        s.href_nT_q8 = (uint32_t)FW_FIELD_COUNTS << 8;
        (void)magcal_q31_step(&g_filter, &s, &r);
    }
    if (magcal_q31_get_estimate(&g_filter, &est) != MAGCAL_OK || magcal_q31_get_counters(&g_filter, &cnt) != MAGCAL_OK ||
        magcal_q31_apply(&g_filter, s.b_counts, s.duty_q15, cal) != MAGCAL_OK) {
        return 3;
    }
    return cnt.used > 0u ? 0 : 4;
}
