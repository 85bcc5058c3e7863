/* SPDX-License-Identifier: Apache-2.0 */
/* The version of the library as built (include/magcal/magcal_version.h). */
#include "magcal/magcal_version.h"

#include "magcal/magcal_config.h"

const char *magcal_version(void)
{
    return MAGCAL_VERSION_STRING;
}
