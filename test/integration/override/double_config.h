/* SPDX-License-Identifier: Apache-2.0 */
/* An override for config/magcal/magcal_config.h (MAGCAL_CONFIG_HEADER):
 * float64, as the CMake flavour f64 with the default options. */
#define MAGCAL_REAL_IS_DOUBLE 1
