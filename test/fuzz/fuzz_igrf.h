/* SPDX-License-Identifier: Apache-2.0 */
/* Fuzz harness of the IGRF component (fuzz_igrf.c). */
#ifndef FZ_IGRF_H
#define FZ_IGRF_H

#include "fuzz_util.h"

/* Up to 64 calls of the IGRF functions built from the bytes. 0: every
 * invariant held; 1: fail->msg says which did not. */
int fz_igrf_run(const uint8_t *data, size_t size, fz_fail_t *fail);

#endif
