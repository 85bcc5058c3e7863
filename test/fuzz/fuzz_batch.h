/* SPDX-License-Identifier: Apache-2.0 */
/* Fuzz harness of the batch initialiser (fuzz_batch.c). */
#ifndef FZ_BATCH_H
#define FZ_BATCH_H

#include "fuzz_util.h"

/* Build a configuration, batch options and a call sequence from the bytes,
 * run them on magcal_batch_* and check the invariants. 0: all held; 1:
 * fail->msg says which did not. */
int fz_batch_run(const uint8_t *data, size_t size, fz_fail_t *fail);

#endif
