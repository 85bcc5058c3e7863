/* SPDX-License-Identifier: Apache-2.0 */
/**
 * @file magcal_vbatch.h
 * @brief Attitude-aided batch calibration: the full calibration matrix,
 *        misalignment included, by linear least squares on field vectors.
 *
 * When an attitude A_k (body from a reference frame) and the reference
 * field vector H_k in that frame are known, the sensor model of magcal.h
 * with the sensor's misalignment M (body -> sensor) is
 *
 *     (I + D) B_k = M A_k H_k + b + K u_k + eps_k,
 *
 * and, with G = M^T (I + D), c = M^T b, L = M^T K,
 *
 *     G B_k - c - L u_k = A_k H_k + M^T eps_k,
 *
 * which is linear in (G, c, L): each sensor axis i is an ordinary least
 * squares problem with the regressors (B_k, -1, -u_k) and the observation
 * (A_k H_k)_i. The accumulator keeps weighted means and co-moments of
 * (B, u, A H) (Welford's update, so float32 keeps its precision over long
 * batches) in static memory; the solve centres the regressors, factors the
 * 3x3 (or 6x6 with K) co-moment matrix, and splits G = M^T (I + D) by the
 * polar decomposition: I + D = (G^T G)^(1/2) symmetric positive definite,
 * M^T = G (I + D)^-1. Then b = M c and K = M L.
 *
 * Unlike the magnitude-only batch (magcal_batch.h) nothing is lost to the
 * attitude: the antisymmetric part of the calibration (the misalignment,
 * M = Rz(z) Ry(y) Rx(x) of the angles returned) is determined, and the
 * problem is linear, so one pass suffices.
 *
 * Weights: a sample counts w = s^2 / (s^2 + (2/3) sigma_att^2 |H|^2), s the
 * sensor noise, so a poor attitude (a large sigma_att) counts less; the
 * (2/3) is the mean over directions of the attitude error's variance
 * across the field (|H|^2 sigma^2 (I - h h^T), trace 2 |H|^2 sigma^2).
 *
 * Uncertainty: the covariance of each axis's coefficients is s_i^2 C^-1,
 * with C the weighted co-moment matrix and s_i^2 the residual variance per
 * unit weight found in the data (not assumed); axes are treated as
 * independent. The sigmas of D, the misalignment angles, b and K are the
 * first-order propagation through G = I + D - [m x] (small rotations):
 * sigma(D_ii) = sigma(G_ii), sigma(D_ij) = sigma(m_k) = sqrt(sigma(G_ij)^2 +
 * sigma(G_ji)^2) / 2, sigma(b) = sigma(c), sigma(K) = sigma(L).
 *
 * Quaternion convention: q = (w, x, y, z), scalar first, unit, Hamilton,
 * v_body = R(q) v_ref with R(q) = (w^2 - |v|^2) I + 2 v v^T + 2 w [v x]
 * (the convention of host_sim generate's qw,qx,qy,qz columns).
 *
 * No heap, no recursion; the accumulator is caller-owned (sizeof is about
 * 0.5 KB in float32). Status codes: magcal_status.h.
 */
#ifndef MAGCAL_MAGCAL_VBATCH_H
#define MAGCAL_MAGCAL_VBATCH_H

#include <stdint.h>

#include "magcal/magcal_config.h"
#include "magcal/magcal_status.h"

#ifdef __cplusplus
extern "C" {
#endif

/** Entries of the accumulated vector: B (3), u (3), A H (3). */
#define MAGCAL_VBATCH_AUG 9
/** Largest number of regressors per axis (B and u, the intercept apart). */
#define MAGCAL_VBATCH_MAX_REG 6

/** Configuration (magcal_vbatch_config_default gives the defaults). */
typedef struct magcal_vbatch_config {
    /** 1: estimate the torquer coupling K (all nine entries); 0: no torquer term. Default 1. */
    uint8_t with_k;
    /** Nominal field used to normalise the fields (nT), as in magcal_config_t. Default 50,000. */
    magcal_real_t field_norm_nT;
    /** Sensor white noise, one sigma, isotropic (nT). Default 100. */
    magcal_real_t sensor_noise_nT;
    /** Raw components beyond +/- this are saturated (nT). Default 100,000. */
    magcal_real_t sensor_range_nT;
    /** Fewest samples for a solution (at least 2 per regressor). Default 100. */
    uint32_t min_samples;
} magcal_vbatch_config_t;

/** The accumulator. Caller-owned; treat the members as private. */
typedef struct magcal_vbatch {
    uint32_t magic;
    magcal_vbatch_config_t cfg;
    magcal_real_t inv_norm;
    uint32_t used;     /**< samples accumulated */
    uint32_t rejected; /**< samples refused by magcal_vbatch_add */
    magcal_real_t wsum;
    magcal_real_t mean[MAGCAL_VBATCH_AUG];
    magcal_real_t com[MAGCAL_VBATCH_AUG * MAGCAL_VBATCH_AUG]; /* weighted co-moments, lower triangle */
    /* workspace of the solve */
    magcal_real_t chol[MAGCAL_VBATCH_MAX_REG * MAGCAL_VBATCH_MAX_REG];
    magcal_real_t col[MAGCAL_VBATCH_MAX_REG];
} magcal_vbatch_t;

/** The solution, in physical units. */
typedef struct magcal_vbatch_result {
    magcal_real_t G[3][3];               /**< M^T (I + D), the full calibration matrix found */
    magcal_real_t M[3][3];               /**< misalignment, body -> sensor (a rotation) */
    magcal_real_t misalign_rad[3];       /**< angles (x, y, z) of M = Rz(z) Ry(y) Rx(x) */
    magcal_real_t misalign_sigma_rad[3]; /**< their one-sigma */
    magcal_real_t bias_nT[3];            /**< b */
    magcal_real_t bias_sigma_nT[3];
    magcal_real_t D[6]; /**< D11, D22, D33, D12, D13, D23 */
    magcal_real_t D_sigma[6];
    magcal_real_t K_nT[3][3]; /**< row = sensor axis, column = coil; zero without with_k */
    magcal_real_t K_sigma_nT[3][3];
    magcal_real_t residual_rms_nT[3]; /**< RMS of G B - c - L u - A H per sensor axis (weighted) */
    /** Residual per unit weight over the configured sensor noise (RMS over the
     *  axes): about 1 when the noise and attitude sigmas are right; well
     *  above 1 when the attitude error (or the noise) is understated. */
    magcal_real_t noise_ratio;
    uint32_t used;
} magcal_vbatch_result_t;

/** Fill c with the defaults documented in magcal_vbatch_config_t.
 *  @return MAGCAL_OK or MAGCAL_ERR_NULL. */
magcal_status_t magcal_vbatch_config_default(magcal_vbatch_config_t *c);

/** Validate and copy the configuration, empty the accumulator.
 *  @return MAGCAL_OK, MAGCAL_ERR_NULL, MAGCAL_ERR_CFG_FIELD_NORM (field_norm_nT
 *          not finite or outside [1000, 200000]), MAGCAL_ERR_CFG_SENSOR_NOISE
 *          (not finite or outside (0, 10000]), MAGCAL_ERR_CFG_SENSOR_RANGE (not
 *          finite or not positive), MAGCAL_ERR_CFG_MODEL (with_k not 0 or 1, or
 *          min_samples below twice the regressors plus one). */
magcal_status_t magcal_vbatch_init(magcal_vbatch_t *vb, const magcal_vbatch_config_t *c);

/** Add one sample: raw reading b_nT, the duty that acted on it (lag applied;
 *  NULL for none; not read without with_k), the attitude q (body from the
 *  reference frame, see the file comment), its one-sigma error att_sigma_rad
 *  (isotropic) and the reference field h_ref_nT in the reference frame.
 *  @return MAGCAL_OK (used), MAGCAL_ERR_NULL, MAGCAL_ERR_NOT_INIT, or a
 *          refusal that leaves the sums unchanged and counts the sample in
 *          `rejected`: MAGCAL_REJ_B_NONFINITE, MAGCAL_REJ_B_RANGE,
 *          MAGCAL_REJ_DUTY_NONFINITE, MAGCAL_REJ_DUTY_RANGE, or MAGCAL_ERR_ARG
 *          (q not finite or its norm not within 1e-3 of 1, h_ref_nT not
 *          finite or zero, att_sigma_rad negative or not finite). */
magcal_status_t magcal_vbatch_add(magcal_vbatch_t *vb, const magcal_real_t b_nT[3], const magcal_real_t duty[3],
                                  const magcal_real_t q[4], magcal_real_t att_sigma_rad,
                                  const magcal_real_t h_ref_nT[3]);

/** Solve with the samples so far (the accumulator is kept; more samples may
 *  follow). out is zeroed first.
 *  @return MAGCAL_OK, MAGCAL_ERR_NULL, MAGCAL_ERR_NOT_INIT,
 *          MAGCAL_BATCH_ERR_TOO_FEW (fewer than min_samples),
 *          MAGCAL_BATCH_ERR_ROTATION (the readings do not span three
 *          dimensions: too little rotation), MAGCAL_BATCH_ERR_TORQUER (with_k
 *          and the duties do not vary independently of the field),
 *          MAGCAL_BATCH_ERR_NONPHYSICAL (G singular or I + D not positive
 *          definite), MAGCAL_BATCH_ERR_NUMERIC (a value not finite). */
magcal_status_t magcal_vbatch_solve(magcal_vbatch_t *vb, magcal_vbatch_result_t *out);

#ifdef __cplusplus
}
#endif

#endif /* MAGCAL_MAGCAL_VBATCH_H */
