/* SPDX-License-Identifier: Apache-2.0 */
/* Fuzz harness of the filter (fuzz_step.c). */
#ifndef FZ_STEP_H
#define FZ_STEP_H

#include "fuzz_util.h"

/* Build a configuration and a call sequence from the bytes, run them and
 * check the invariants. 0: all held; 1: fail->msg says which did not. */
int fz_step_run(const uint8_t *data, size_t size, fz_fail_t *fail);

#endif
