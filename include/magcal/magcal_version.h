/* SPDX-License-Identifier: Apache-2.0 */
/**
 * @file magcal_version.h
 * @brief The version of the magcal library a program is linked with.
 *
 * The macros MAGCAL_VERSION_MAJOR, MAGCAL_VERSION_MINOR, MAGCAL_VERSION_PATCH,
 * MAGCAL_VERSION ((MAJOR << 16) | (MINOR << 8) | PATCH) and
 * MAGCAL_VERSION_STRING ("MAJOR.MINOR.PATCH") of magcal/magcal_config.h
 * (included by magcal.h) give the version of the headers a unit was compiled
 * with; magcal_version() gives the version of the library the program was
 * linked with. A firmware can compare the two at start-up, and log the
 * string. This header includes no configuration header, so the integer-only
 * q31 library (magcal_q31.h) has magcal_version() too.
 */
#ifndef MAGCAL_MAGCAL_VERSION_H
#define MAGCAL_MAGCAL_VERSION_H

#ifdef __cplusplus
extern "C" {
#endif

/**
 * The library's version as text, "MAJOR.MINOR.PATCH" (MAGCAL_VERSION_STRING
 * of the build of the library). The string is static and constant; never NULL.
 */
const char *magcal_version(void);

#ifdef __cplusplus
}
#endif

#endif /* MAGCAL_MAGCAL_VERSION_H */
