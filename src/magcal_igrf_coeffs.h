/* SPDX-License-Identifier: Apache-2.0 */
/* Private to the IGRF component: layout of the generated coefficient table
 * (src/magcal_igrf_coeffs.c, written by tools/gen_igrf_coeffs.py). */
#ifndef MAGCAL_IGRF_COEFFS_H
#define MAGCAL_IGRF_COEFFS_H

#include <stdint.h>

#include "magcal/magcal_igrf.h"

/* What the .shc file holds (checked by the generated file). */
#define MAGCAL_IGRF_SHC_MAX_DEGREE 13
#define MAGCAL_IGRF_SHC_FIRST_EPOCH 1900
#define MAGCAL_IGRF_LAST_EPOCH 2030
#define MAGCAL_IGRF_EPOCH_STEP 5

/* Compiled table: epochs MAGCAL_IGRF_FIRST_EPOCH..2030 and degrees
 * 1..MAGCAL_IGRF_MAX_DEGREE, i.e. N(N+2) coefficients. */
#define MAGCAL_IGRF_NUM_EPOCHS ((MAGCAL_IGRF_LAST_EPOCH - MAGCAL_IGRF_FIRST_EPOCH) / MAGCAL_IGRF_EPOCH_STEP + 1)
#define MAGCAL_IGRF_NUM_COEFFS (MAGCAL_IGRF_MAX_DEGREE * (MAGCAL_IGRF_MAX_DEGREE + 2))

#if MAGCAL_IGRF_MAX_DEGREE < 1 || MAGCAL_IGRF_MAX_DEGREE > MAGCAL_IGRF_SHC_MAX_DEGREE
#error "MAGCAL_IGRF_MAX_DEGREE must be 1..13"
#endif
#if MAGCAL_IGRF_FIRST_EPOCH < MAGCAL_IGRF_SHC_FIRST_EPOCH ||                                                           \
    MAGCAL_IGRF_FIRST_EPOCH > (MAGCAL_IGRF_LAST_EPOCH - MAGCAL_IGRF_EPOCH_STEP) ||                                     \
    (MAGCAL_IGRF_FIRST_EPOCH - MAGCAL_IGRF_SHC_FIRST_EPOCH) % MAGCAL_IGRF_EPOCH_STEP != 0
#error "MAGCAL_IGRF_FIRST_EPOCH must be one of 1900, 1905, ..., 2025"
#endif

/* Table unit: 0.01 nT (every IGRF-14 value has at most two decimals). */
#define MAGCAL_IGRF_COEFF_UNIT_NT 0.01

/* Index of g(n,m) in a row-ordered table g(1,0) g(1,1) h(1,1) g(2,0) ...;
 * h(n,m) (m >= 1) follows at index + 1. */
#define MAGCAL_IGRF_INDEX_G(n, m) ((n) * (n)-1 + ((m) > 0 ? 2 * (m)-1 : 0))

/* coeffs[k][e]: coefficient k (order above) at epoch
 * MAGCAL_IGRF_FIRST_EPOCH + 5 e, in 0.01 nT. 2030 = 2025 + 5 years of SV. */
extern const int32_t magcal_igrf_coeffs[MAGCAL_IGRF_NUM_COEFFS][MAGCAL_IGRF_NUM_EPOCHS];

#endif /* MAGCAL_IGRF_COEFFS_H */
