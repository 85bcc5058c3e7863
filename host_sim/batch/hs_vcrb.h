/* SPDX-License-Identifier: Apache-2.0 */
/* hs_vcrb: the Cramer-Rao bound of the attitude-aided (vector) model
 * (issue 15; host only, double), for the replay with --truth and the tests.
 *
 * Model (docs/attitude.md, magcal_vbatch.h, host_sim generate):
 *   (I + D) B_k = M A_k H_k + b + K u_k + [terms] + eps_k,
 *   M = Rz(z) Ry(y) Rx(x) the misalignment (body -> sensor), A_k = R(q_k)
 *   the attitude (body from the frame of H_k), eps_k ~ N(0, diag(s^2)).
 * The logged attitude carries an error theta_k ~ N(0, diag(sigma_att^2))
 * about the body axes (R(q_log) = R(theta) R(q_true)), so with v = A_log H
 *   A_true H = v + [v x] theta + O(theta^2),
 * and the vector residual
 *   r_k(x) = (I + D) B_k - b - K u_k - [terms] - M v_k
 * is zero-mean with the covariance
 *   R_k = diag(s^2) + M [v x] diag(sigma_att^2) [v x]^T M^T + s_vref^2 I
 * (s_vref: with vec_ref, the reference error of the magnitude bound on each
 * component, s_ref,k^2 + (ref_sigma_rel |H_k|)^2, as the filter's vector
 * update has it; src/magcal_vector.c).
 * r_k is linear in (b, D, K, terms) and, to first order, in the angles:
 *   dr/db_i = -e_i, dr/dD_ii = B_i e_i, dr/dD_pq = B_q e_p + B_p e_q,
 *   dr/dK_ij = -u_j e_i, the terms as in hs_batch.h, and
 *   dr/dm_a = -(dM/dm_a) v, with dM/dx = Rz Ry Rx [e_x x],
 *   dM/dy = Rz Ry [e_y x] Rx, dM/dz = [e_z x] Rz Ry Rx (at the truth).
 * The Fisher information is J = sum_k (dr_k/dx)^T R_k^-1 (dr_k/dx) over the
 * samples with an attitude, plus the magnitude information of hs_batch.h
 * (hs_crb_row) for the samples without one, whose misalignment columns are
 * zero: |M v| = |H| does not see M. The state order is the magnitude
 * bound's (b, D, K, terms) followed by the three angles (rad), as in the
 * filter (MAGCAL_TERM_MISALIGN after the other terms).
 * Every function returning int returns 0 on success and -1 on error,
 * unless it says otherwise. */
#ifndef HS_VCRB_H
#define HS_VCRB_H

#include "hs_batch.h"

#ifdef __cplusplus
extern "C" {
#endif

/* Misalignment states (x, y, z angles of M, rad). */
#define HS_VCRB_MISALIGN_STATES 3

/* The noise model: the magnitude bound's (model, sensor noise, reference
 * error for the magnitude samples, terms) and the vector part. */
typedef struct {
    hs_crb_model_t mag;
    int misalign;            /* 1: the three angle states after the others; 0: none (M held at the truth) */
    int vec_ref;             /* 1: each reference-vector component has the magnitude's reference error; 0: none */
} hs_vcrb_model_t;

/* One sample: the magnitude bound's sample and the attitude. A sample
 * whose q[0] is NaN has no attitude and counts as a magnitude sample. */
typedef struct {
    hs_crb_sample_t mag;
    double q[4];             /* attitude, body from the frame of h_ref_nT: w x y z, Hamilton, v_body = R(q) v_ref */
    double att_sigma_rad[3]; /* one-sigma attitude error per body axis (rad) */
    double h_ref_nT[3];      /* reference field vector in the attitude's frame (nT) */
} hs_vcrb_sample_t;

/* Number of states: the magnitude bound's plus HS_VCRB_MISALIGN_STATES when
 * misalign is set; -1 if invalid (or beyond HS_CRB_MAX_N). */
int hs_vcrb_states(const hs_vcrb_model_t *m);

/* Whether a sample carries a usable attitude (q finite with a norm within
 * 1e-3 of 1, the sigmas finite and non-negative, h_ref_nT finite). */
int hs_vcrb_has_attitude(const hs_vcrb_sample_t *s);

/* Vector residual r (3), its Jacobian jac (3 rows of n = hs_vcrb_states
 * values, row-major) and covariance r_cov (3x3 row-major) of a sample with
 * an attitude at x (x: the states in order, the angles last when
 * misalign; without misalign M = I). -1 without a usable attitude. Any
 * output may be NULL. */
int hs_vcrb_rows(const hs_vcrb_model_t *m, const double *x, const hs_vcrb_sample_t *s, double r[3], double *jac,
                 double r_cov[9]);

/* Add one sample to the Fisher information j (n x n row-major, zeroed by
 * the caller) at x: the vector information with an attitude, the magnitude
 * information without. Returns 2 for a vector sample, 1 for a magnitude
 * sample, 0 if skipped (a value not finite, |y| = 0, R not positive definite). */
int hs_vcrb_fisher_add(const hs_vcrb_model_t *m, const double *x, const hs_vcrb_sample_t *s, double *j);

/* Misalignment M = Rz(z) Ry(y) Rx(x) of the angles (rad), body -> sensor. */
void hs_vcrb_misalignment(const double ang[3], double m_out[3][3]);

#ifdef __cplusplus
}
#endif

#endif
