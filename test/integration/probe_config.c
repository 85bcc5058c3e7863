/* SPDX-License-Identifier: Apache-2.0 */
/* Prints every value of magcal/magcal_config.h, one per line, so that two
 * configuration headers can be compared (check_default_config.cmake). */
#include <stdio.h>

#include "magcal/magcal_config.h"

int main(void)
{
    printf("MAGCAL_VERSION_MAJOR %u\n", (unsigned)MAGCAL_VERSION_MAJOR);
    printf("MAGCAL_VERSION_MINOR %u\n", (unsigned)MAGCAL_VERSION_MINOR);
    printf("MAGCAL_VERSION_PATCH %u\n", (unsigned)MAGCAL_VERSION_PATCH);
    printf("MAGCAL_VERSION 0x%06x\n", (unsigned)MAGCAL_VERSION);
    printf("MAGCAL_VERSION_STRING %s\n", MAGCAL_VERSION_STRING);
    printf("MAGCAL_REAL_IS_DOUBLE %d\n", (int)MAGCAL_REAL_IS_DOUBLE);
    printf("MAGCAL_MAX_MODEL %d\n", (int)MAGCAL_MAX_MODEL);
    printf("MAGCAL_MAX_TERM_STATES_COMPILED %d\n", (int)MAGCAL_MAX_TERM_STATES_COMPILED);
    printf("MAGCAL_MAX_STATES %d\n", (int)MAGCAL_MAX_STATES);
    printf("MAGCAL_IGRF_MAX_DEGREE %d\n", (int)MAGCAL_IGRF_MAX_DEGREE);
    printf("MAGCAL_IGRF_FIRST_EPOCH %d\n", (int)MAGCAL_IGRF_FIRST_EPOCH);
    printf("sizeof(magcal_real_t) %u\n", (unsigned)sizeof(magcal_real_t));
    printf("magcal_real_t is floating %d\n", (int)((magcal_real_t)0.5 != (magcal_real_t)0));
    return 0;
}
