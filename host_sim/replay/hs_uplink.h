/* SPDX-License-Identifier: Apache-2.0 */
/* hs_uplink: ground to flight (docs/integration.md, "From the ground").
 * After a replay, `--uplink FILE` writes the replay's estimate and
 * covariance as a magcal_save buffer for a target build (scalar type
 * --uplink-scalar, field_norm_nT --uplink-norm; the model and the duty lag
 * are the replay's), and `--c-init FILE.h` a C header with the same
 * calibration as a magcal_calibration_t and its covariance.
 *
 * The buffer is made by the library itself: a float64 filter configured as
 * the target, magcal_load_covariance, magcal_save. For a float32 target the
 * saved numbers (already in the target's normalised units) are rounded to
 * float and framed again with the library's persistence helpers
 * (src/magcal_persist.h: header, meaning block with the float32
 * configuration hash, CRC): host_sim links one flavour only. */
#ifndef HS_UPLINK_H
#define HS_UPLINK_H

#include <stddef.h>
#include <stdint.h>
#include <stdio.h>

#include "hs_replay.h"

/* The uplink options of the command being parsed (host_sim runs one
 * command per process): hs_uplink_reset clears them, hs_replay_opts_default
 * calls it. */
void hs_uplink_reset(void);
/* --uplink, --uplink-scalar, --uplink-norm, --c-init: 0, or -1 after a message on err. */
int hs_uplink_option(const char *name, const char *v, FILE *err);
void hs_uplink_help(FILE *out);

/* The target of an uplink buffer: scalar bytes (4 or 8), model, lag, norm. */
typedef struct {
    int scalar;
    int model;
    uint32_t lag;
    double field_norm_nT;
} hs_uplink_target_t;

/* A magcal_save buffer of the estimate est and covariance cov (physical
 * units, n x n, state order of the model) for the target, loaded into a
 * float64 filter configured as base with the target's norm, model and lag.
 * Returns the bytes written into buf (cap bytes), or 0 after a message on err. */
size_t hs_uplink_buffer(const hs_uplink_target_t *t, const magcal_config_t *base, const magcal_estimate_t *est,
                        const double *cov, uint8_t *buf, size_t cap, FILE *err);

/* Write the files asked for after a replay whose outputs are written.
 * HS_EXIT_OK, HS_EXIT_FILTER (the target refused the estimate) or
 * HS_EXIT_OUTPUT, after a message on err. */
int hs_uplink_write(const hs_replay_opts_t *o, const hs_replay_result_t *res, FILE *err);

#endif
