/* SPDX-License-Identifier: Apache-2.0 */
/* Fuzz harness of the host_sim replay log reader (fuzz_log.c). */
#ifndef FZ_LOG_H
#define FZ_LOG_H

#include "fuzz_util.h"

/* data[0] selects reader options, the rest is the log file. 0: every
 * invariant held; 1: fail->msg says which did not. */
int fz_log_run(const uint8_t *data, size_t size, fz_fail_t *fail);

#endif
