/* SPDX-License-Identifier: Apache-2.0 */
/* Fuzz harness of the fixed-point filter (fuzz_q31.c). */
#ifndef FZ_Q31_H
#define FZ_Q31_H

#include "fuzz_util.h"

/* Build a configuration and a call sequence from the bytes, run them on
 * magcal_q31_* and check the invariants. 0: all held; 1: fail->msg says
 * which did not. */
int fz_q31_run(const uint8_t *data, size_t size, fz_fail_t *fail);

#endif
