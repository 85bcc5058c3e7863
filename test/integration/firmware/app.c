/* SPDX-License-Identifier: Apache-2.0 */
/*
 * A complete firmware integration of magcal (docs/integration.md shows this
 * file): a static filter, a configuration for the sensor, a ground
 * calibration loaded as the starting point, one magcal_step per
 * magnetometer sample, the calibrated field for the attitude estimator, and
 * the estimate saved for the next boot.
 */
#include <math.h>
#include <stdint.h>

#include "app.h"
#include "magcal/magcal.h"

/* The filter is large (sizeof(magcal_filter_t), a few KB): give it static
 * storage, never the stack. */
static magcal_filter_t mag_filter;
static uint8_t mag_saved[1024];
static uint32_t mag_saved_len;

/* The ground calibration, from host_sim replay on the last downlinked log
 * (or from the pre-flight calibration). Here: bias and scale of a bench
 * measurement of the sensor. */
static const magcal_calibration_t ground_cal = {
    .bias_nT = {780.0f, -520.0f, 290.0f},
    .D = {0.0f, 0.0f, 0.0f, 0.0f, 0.0f, 0.0f},
    .K_nT = {{0.0f, 0.0f, 0.0f}, {0.0f, 0.0f, 0.0f}, {0.0f, 0.0f, 0.0f}},
};

magcal_status_t app_mag_init(void)
{
    magcal_config_t cfg;
    magcal_status_t st = magcal_config_default(&cfg, MAGCAL_MODEL_9);
    if (st != MAGCAL_OK) {
        return st;
    }
    /* The sensor: 50 nT white noise per axis; the IGRF model on board is
     * good to about 150 nT. */
    cfg.sensor_noise_nT[0] = 50.0f;
    cfg.sensor_noise_nT[1] = 50.0f;
    cfg.sensor_noise_nT[2] = 50.0f;
    cfg.ref_sigma_nT = 150.0f;
    st = magcal_init(&mag_filter, &cfg);
    if (st != MAGCAL_OK) {
        return st;
    }
    /* Start from the ground calibration with its uncertainty: 100 nT on
     * the bias, 0.01 on D (the K sigma must be positive but the 9-state
     * model has no K). A full covariance from a batch solution would go
     * through magcal_load_covariance. */
    return magcal_load(&mag_filter, &ground_cal, 100.0f, 0.01f, 100.0f);
}

magcal_status_t app_mag_sample(int64_t t_us, const float raw_nT[3], float href_nT, float cal_nT[3])
{
    magcal_sample_t s = {t_us, {raw_nT[0], raw_nT[1], raw_nT[2]}, {0.0f, 0.0f, 0.0f}, href_nT, 0.0f, NAN, {NAN, NAN}};
    magcal_result_t r;
    magcal_status_t st = magcal_step(&mag_filter, &s, &r);
    /* A rejected sample (st < 0) still has a calibrated field when its
     * inputs were valid; the estimate is then unchanged. */
    if ((r.flags & MAGCAL_FLAG_CAL_VALID) != 0u) {
        cal_nT[0] = r.b_cal_nT[0];
        cal_nT[1] = r.b_cal_nT[1];
        cal_nT[2] = r.b_cal_nT[2];
    }
    return st;
}

magcal_status_t app_mag_estimate(magcal_estimate_t *est)
{
    return magcal_get_estimate(&mag_filter, est);
}

magcal_status_t app_mag_save(void)
{
    /* To non-volatile memory in a real firmware: restored at the next boot
     * with magcal_restore after magcal_init. */
    if (magcal_save_size(&mag_filter) > sizeof mag_saved) {
        return MAGCAL_ERR_ARG;
    }
    return magcal_save(&mag_filter, mag_saved, (uint32_t)sizeof mag_saved, &mag_saved_len);
}

magcal_status_t app_mag_restore_check(void)
{
    /* What the next boot does: restore into a fresh filter object (here the same one). */
    return magcal_restore(&mag_filter, mag_saved, mag_saved_len);
}
