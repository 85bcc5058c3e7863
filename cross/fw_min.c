/* SPDX-License-Identifier: Apache-2.0 */
/* Minimal firmware image: the flight library the way an on-board computer
 * links it, with no C library start-up and no I/O (cross runtime in its
 * CROSS_RUNTIME_MINIMAL form). Its symbols are what the checks of
 * cross/check-image.sh inspect: whatever is in the image that is not the
 * vector table, this file or the start-up code was pulled in by the
 * library. With CROSS_FW_IGRF the reference magnitude comes from the IGRF
 * component (image magcal_fw_min_igrf). With CROSS_FW_STEP_ONLY it calls
 * only magcal_config_default, magcal_init and magcal_step (image
 * magcal_fw_init_step: the smallest useful flight image, without the
 * attitude-aided step).
 *
 * Exit status: 0 if the filter used samples, else the failing step. */
#include <stdint.h>

#include "magcal/magcal.h"
#if defined(CROSS_FW_IGRF)
#include "magcal/magcal_igrf.h"
#endif

#define FW_N_DIRECTIONS 8
#define FW_N_SAMPLES 64
#define FW_SAMPLE_PERIOD_US 1000000
#define FW_FIELD_NT 45000.0f
#define FW_BIAS_NT 1500.0f

/* Directions of the field in the sensor frame (unit vectors, rounded);
 * volatile so the compiler cannot evaluate the filter at build time. */
static volatile const float g_dirs[FW_N_DIRECTIONS][3] = {
    {1.0f, 0.0f, 0.0f},       {0.0f, 1.0f, 0.0f},      {0.0f, 0.0f, 1.0f},
    {0.577f, 0.577f, 0.577f}, {-0.707f, 0.707f, 0.0f}, {0.0f, -0.707f, -0.707f},
    {-1.0f, 0.0f, 0.0f},      {0.6f, -0.8f, 0.0f},
};

static magcal_filter_t g_filter;

int main(void)
{
    magcal_config_t cfg;
    magcal_sample_t s;
    magcal_result_t r;
    magcal_estimate_t est;
    magcal_counters_t cnt;
    magcal_real_t cal[3];
    magcal_attitude_t att = {{0}, {0}, {0}};
    magcal_real_t href = (magcal_real_t)FW_FIELD_NT;
    int k, i;

    if (magcal_config_default(&cfg, (magcal_model_t)MAGCAL_MAX_STATES) != MAGCAL_OK) {
        return 1;
    }
    if (magcal_init(&g_filter, &cfg) != MAGCAL_OK) {
        return 2;
    }
#if defined(CROSS_FW_IGRF)
    {
        magcal_igrf_field_t fld;
        if (magcal_igrf_geodetic((magcal_real_t)2025.5f, (magcal_real_t)48.7f, (magcal_real_t)21.2f,
                                 (magcal_real_t)500.0f, MAGCAL_IGRF_MAX_DEGREE, &fld) != MAGCAL_IGRF_OK) {
            return 3;
        }
        href = fld.f_nT;
    }
#endif
    for (k = 0; k < FW_N_SAMPLES; ++k) {
        const int d = k % FW_N_DIRECTIONS;
        s.t_us = (int64_t)k * FW_SAMPLE_PERIOD_US;
        for (i = 0; i < 3; ++i) {
            s.b_nT[i] = (magcal_real_t)(g_dirs[d][i] * (float)href + FW_BIAS_NT);
            s.duty[i] = (magcal_real_t)0.0f;
        }
        s.href_nT = href;
        s.href_sigma_nT = (magcal_real_t)0.0f;
        (void)magcal_step(&g_filter, &s, &r);
    }
#if defined(CROSS_FW_STEP_ONLY)
    (void)est;
    (void)cnt;
    (void)cal;
    (void)att;
    return r.status == MAGCAL_OK ? 0 : 9;
#else
    /* the attitude-aided step as well, so that the image holds the whole
     * API (without the misalignment states it is a magnitude step) */
    att.q[0] = (magcal_real_t)1.0f;
    att.href_vec_nT[0] = href;
    s.t_us += FW_SAMPLE_PERIOD_US;
    if (magcal_step_att(&g_filter, &s, &att, &r) == MAGCAL_ERR_NULL) {
        return 10;
    }
    if (magcal_get_estimate(&g_filter, &est) != MAGCAL_OK || magcal_get_counters(&g_filter, &cnt) != MAGCAL_OK) {
        return 4;
    }
    if (magcal_apply(&g_filter, s.b_nT, s.duty, cal) != MAGCAL_OK) {
        return 5;
    }
    if (magcal_status_str(r.status)[0] != 'M' || magcal_reject_index(MAGCAL_REJ_OUTLIER) < 0) {
        return 6;
    }
    if (cnt.used == 0u) {
        return 7;
    }
    return magcal_reset(&g_filter) == MAGCAL_OK ? 0 : 8;
#endif
}
