/* SPDX-License-Identifier: Apache-2.0 */
/* hs_batch: host-side helpers of the batch initialiser (host only, double);
 * host_sim/batch, used by replay and the accuracy benchmark.
 *
 *  - hs_crb_*: the Fisher information of a set of samples at a known truth
 *    and the Cramer-Rao bound sqrt(diag(J^-1)), for the replay (when a truth
 *    JSON is given) and the accuracy benchmark.
 *  - hs_batch_run*: the flight batch solver (magcal_batch.h, float64 build)
 *    over samples in memory or from any source (a log on disk), returning the
 *    estimate and sigmas in the shape the replay writes (magcal_estimate_t:
 *    bias_nT, bias_sigma_nT, D, D_sigma, K_nT, K_sigma_nT) with the full
 *    covariance.
 *
 * Measurement model of the bound (the filter's, magcal.h and src/magcal.c):
 *   h_k(x) = |y_k|, y_k = (I + D(T_k)) B_k - b(T_k) - K u_k - G1 a1_k - G2 a2_k (nT),
 *   b(T) = b0 + c_b (T - T0), D(T) = D0 + diag(c_D) (T - T0) (docs/temperature.md),
 *   R_k = y_k^T Sigma y_k / |y_k|^2 + s_ref,k^2 + (ref_sigma_rel |H_k|)^2,
 *   J = sum_k (dh_k/dx)^T (dh_k/dx) / R_k, x in physical units and state
 *   order (b nT, D, K nT per duty, then the enabled terms: c_b nT/C, c_D 1/C,
 *   G1, G2 nT per unit of the channel), evaluated at the truth.
 *   dh/dx = yhat^T dy/dx:
 *   dy/db_i = -e_i, dy/dD_ii = B_i e_i, dy/dD_pq = B_q e_p + B_p e_q,
 *   dy/dK_ij = -u_j e_i, dy/dc_b_i = -(T - T0) e_i, dy/dc_D_i = (T - T0) B_i e_i,
 *   dy/dG_ji = -a_j e_i. T and a_j are the logged inputs (their telemetry
 *   noise is not in the bound).
 * Every function returning int returns 0 on success and -1 on error. */
#ifndef HS_BATCH_H
#define HS_BATCH_H

#include <stddef.h>
#include <stdint.h>

#include "magcal/magcal.h"
#include "magcal/magcal_batch.h"

#ifdef __cplusplus
extern "C" {
#endif

/* 18 model states, 12 term states and the 3 misalignment angles of the
 * vector bound (hs_vcrb.h). */
#define HS_CRB_MAX_N 33

/* One sample for the bound: the raw reading, the duty that acted on it
 * (lag already applied), the reference magnitude (and its sigma, 0 = use
 * the model's ref_sigma_nT), and the inputs of the terms (read only when
 * the matching term is enabled; a sample with a NaN input of an enabled
 * term counts for nothing). */
typedef struct {
    double b_nT[3];
    double u_eff[3];
    double href_nT;
    double href_sigma_nT;
    double temp_C; /* sensor temperature, C */
    double aux[2]; /* auxiliary channels, their own units */
} hs_crb_sample_t;

/* The noise model and the number of states: n = model + 3 per bit of terms
 * (hs_crb_states). */
typedef struct {
    int model;            /* 9, 12, 18 */
    double noise_nT[3];   /* sensor noise, one sigma per axis */
    double ref_sigma_nT;  /* reference-field error */
    double ref_sigma_rel; /* reference error proportional to |H| */
    unsigned terms;       /* MAGCAL_TERM_* bits (0: the model alone) */
    double temp_ref_C;    /* T0 of the temperature terms */
} hs_crb_model_t;

/* Number of states of the bound (model + 3 per term), or -1 if the model or
 * the terms are not valid. */
int hs_crb_states(const hs_crb_model_t *m);

/* The term states of the truth after the model's (x + model): for each
 * enabled bit in the order c_b (nT/C), c_D (1/C), G1, G2 (nT per unit).
 * Returns the number of values written. */
int hs_crb_pack_terms(unsigned terms, const double temp_bias_nT_C[3], const double temp_d_C[3],
                      const double aux_g[2][3], double *x_terms);

/* Truth in state order for a model from bias, D (D11 D22 D33 D12 D13 D23)
 * and K (row = sensor axis): n = model values written into x (the terms:
 * hs_crb_pack_terms). */
void hs_crb_pack_state(int model, const double bias_nT[3], const double d[6], const double k_nT[3][3],
                       double *x);

/* Jacobian row dh/dx (n values) and R of one sample at x. -1 if |y| = 0. */
int hs_crb_row(const hs_crb_model_t *m, const double *x, const hs_crb_sample_t *s, double *grad,
               double *r_var);

/* The corrected field y of the model (above) at x and, if dy is not NULL,
 * its Jacobian dy/dx: 3 rows of n = hs_crb_states(m) values, row i at
 * dy + i * stride (stride >= n; the rest of a row is left alone). -1 if
 * the model is invalid. The vector bound (hs_vcrb.h) builds on it. */
int hs_crb_corrected(const hs_crb_model_t *m, const double *x, const hs_crb_sample_t *s, double y[3], double *dy,
                     int stride);
/* Whether every value the bound reads of s is finite (the inputs of the
 * enabled terms only). */
int hs_crb_sample_finite(const hs_crb_model_t *m, const hs_crb_sample_t *s);

/* Add one sample to the Fisher information j (n x n row-major, zeroed by
 * the caller) at x. Returns 1 if it counted, 0 if skipped (a non-finite
 * value, |y| = 0). */
int hs_crb_fisher_add(const hs_crb_model_t *m, const double *x, const hs_crb_sample_t *s, double *j);

/* Fisher information J (n x n row-major, physical units) of n_samples samples at x.
 * Samples with a non-finite value are skipped; *used (may be NULL) counts the others. */
int hs_crb_fisher(const hs_crb_model_t *m, const double *x, const hs_crb_sample_t *s, size_t n_samples,
                  double *j_out, size_t *used);

/* cov = J^-1 (n x n) and sigma = sqrt(diag(J^-1)); -1 if J is not positive definite.
 * cov_out or sigma_out may be NULL. */
int hs_crb_bound(const double *j, int n, double *cov_out, double *sigma_out);

/* The bound over the observable states only: states with J_ii = 0 (e.g. K
 * when the duties are always 0) get sigma = INFINITY and observable[i] = 0
 * (observable may be NULL); the others are bounded by the inverse of their
 * sub-matrix (exact when the unobservable rows are zero). -1 if that
 * sub-matrix is not positive definite. */
int hs_crb_bound_observable(const double *j, int n, double *sigma_out, int *observable);

/* Result of a batch run, in the replay's shape. With terms (cfg.aux.terms)
 * est also holds them: temp_bias_nT_C, temp_D_C, aux_G_nT with their
 * sigmas (*_sigma_*), terms and determined; info.terms_dropped names the
 * terms held at their prior (prior value and sigma), info.terms_idle those
 * whose input did not vary, info.temp_sd_C / aux_sd the input spreads. */
typedef struct {
    magcal_status_t status;   /* of magcal_batch_solve (or of init) */
    magcal_batch_info_t info;
    magcal_estimate_t est;    /* bias_nT, bias_sigma_nT, D, D_sigma, K_nT, K_sigma_nT, the terms */
    int n;                    /* states: model + 3 per enabled term */
    double cov[HS_CRB_MAX_N * HS_CRB_MAX_N]; /* n x n, physical units, state order of hs_crb_pack_* */
    double rms_final_nT;      /* RMS of |B_cal| - |H| over the usable samples (outliers too), final estimate */
    size_t n_rms;
    size_t n_gated;           /* samples left out of the final solve by the residual gate */
} hs_batch_result_t;

/* Passes of the host batch after the first, each re-solving without the
 * samples beyond the filter's gate (cfg->gate_nis) with the previous
 * solution: the ground has all the samples, so outliers need not reach
 * the solution (in flight, magcal_batch_step uses the filter's gate). */
#define HS_BATCH_GATE_PASSES 3

/* A sequence of samples in time order that can be read more than once
 * (the gated passes read it again): an array, or the rows of a log on disk.
 * rewind returns 0 or -1; next returns 1 with a sample, 0 at the end, -1 on
 * an error. */
typedef struct {
    void *ctx;
    int (*rewind)(void *ctx);
    int (*next)(void *ctx, magcal_sample_t *s);
} hs_sample_source_t;

/* Run the batch over the samples of src (the lag of cfg is applied as in
 * magcal_step), then the gated passes. opts may be NULL. Returns 0 when the
 * solve succeeded, -1 otherwise (res->status says why). The K columns of
 * duty channels that never move are dropped, not refused (opts->drop_idle_k,
 * default on): res->info.k_dropped names them, res->est and res->cov hold
 * them at the prior with the prior sigma. */
int hs_batch_run_source(const magcal_config_t *cfg, const magcal_batch_options_t *opts, hs_sample_source_t *src,
                        hs_batch_result_t *res);
/* The same over n_samples samples in memory. */
int hs_batch_run(const magcal_config_t *cfg, const magcal_batch_options_t *opts, const magcal_sample_t *s,
                 size_t n_samples, hs_batch_result_t *res);

#ifdef __cplusplus
}
#endif

#endif
