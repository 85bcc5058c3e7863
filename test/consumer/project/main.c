/* SPDX-License-Identifier: Apache-2.0 */
/* Uses the installed library as a firmware would: a static filter, a
 * configuration, steps on a rotating field of constant magnitude with a
 * bias; exits non-zero unless the samples are used and the bias moves
 * toward the truth, or unless the version of the package (find_package),
 * of the headers and of the linked library are one. */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "magcal/magcal.h"

static magcal_filter_t filt;

static int version_agrees(void)
{
    char header[32];
    (void)snprintf(header, sizeof header, "%u.%u.%u", (unsigned)MAGCAL_VERSION_MAJOR,
                   (unsigned)MAGCAL_VERSION_MINOR, (unsigned)MAGCAL_VERSION_PATCH);
    printf("consumer: package %s, headers %s (0x%06x), library %s\n", CONSUMER_PACKAGE_VERSION,
           MAGCAL_VERSION_STRING, (unsigned)MAGCAL_VERSION, magcal_version());
    return strcmp(header, CONSUMER_PACKAGE_VERSION) == 0 && strcmp(MAGCAL_VERSION_STRING, CONSUMER_PACKAGE_VERSION) == 0 &&
           strcmp(magcal_version(), CONSUMER_PACKAGE_VERSION) == 0 &&
           MAGCAL_VERSION == ((MAGCAL_VERSION_MAJOR << 16) | (MAGCAL_VERSION_MINOR << 8) | MAGCAL_VERSION_PATCH);
}

int main(void)
{
    if (!version_agrees()) {
        return 1;
    }
    magcal_config_t cfg;
    if (magcal_config_default(&cfg, MAGCAL_MODEL_9) != MAGCAL_OK || magcal_init(&filt, &cfg) != MAGCAL_OK) {
        return 1;
    }
    const double bias[3] = {800.0, -500.0, 300.0};
    const double h = 40000.0;
    int used = 0;
    for (int k = 0; k < 2000; ++k) {
        const double a = 0.05 * k, e = 0.031 * k;
        magcal_sample_t s = {(int64_t)k * 1000000, {0, 0, 0}, {0, 0, 0}, (magcal_real_t)h, 0, NAN, {NAN, NAN}};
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
