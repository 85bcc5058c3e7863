/* SPDX-License-Identifier: Apache-2.0 */
/* The firmware's magnetometer calibration task (app.c). */
#ifndef APP_H
#define APP_H

#include <stdint.h>

#include "magcal/magcal.h"

magcal_status_t app_mag_init(void);
magcal_status_t app_mag_sample(int64_t t_us, const float raw_nT[3], float href_nT, float cal_nT[3]);
magcal_status_t app_mag_estimate(magcal_estimate_t *est);
magcal_status_t app_mag_save(void);
magcal_status_t app_mag_restore_check(void);

#endif
