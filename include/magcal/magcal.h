/* SPDX-License-Identifier: Apache-2.0 */
/**
 * @file magcal.h
 * @brief In-flight magnetometer calibration: an attitude-independent
 *        unscented Kalman filter with static memory.
 *
 * This header is the manual of the flight library. Read it top to bottom.
 *
 * ## What it estimates
 *
 * The sensor model is (all fields in nT, sensor frame)
 *
 *     B_k = (I3 + D)^-1 (A_k H_k + b + K u_k + eps_k)
 *
 * with B_k the raw reading, H_k the reference field (IGRF) at the spacecraft,
 * A_k the unknown attitude, b the bias, D a symmetric 3x3 matrix (scale
 * factors and non-orthogonality), K the torquer coupling (field on sensor
 * axis i per unit duty of coil j) and u_k the three torquer duty cycles.
 * Because |A_k H_k| = |H_k|, the filter compares the magnitude of the
 * corrected field with the reference magnitude and never needs the attitude.
 * A consequence: the antisymmetric part of the calibration matrix (a small
 * rotation, i.e. a misalignment of the sensor) cannot be estimated from
 * magnitudes. When an attitude is known, magcal_step_att compares the field
 * vector instead, and the misalignment states (MAGCAL_TERM_MISALIGN) are
 * estimated too (docs/attitude.md).
 *
 * State vector, in this order:
 *   - b (3): bias, nT
 *   - D (6): D11, D22, D33, D12, D13, D23 (dimensionless)
 *   - K: none (MAGCAL_MODEL_9), the diagonal K11, K22, K33
 *     (MAGCAL_MODEL_12), or the full matrix row by row K11, K12, K13,
 *     K21, ... K33 (MAGCAL_MODEL_18), in nT per unit duty.
 *
 * Calibrated field: B_cal = (I3 + D) B_raw - b - K u.
 *
 * Optional terms (cfg.aux.terms, MAGCAL_TERM_* bits; docs/temperature.md):
 * with a sensor temperature T (sample temp_C) and up to two auxiliary
 * channels a_j (sample aux[j], e.g. solar-array currents in A),
 *
 *     B_cal = (I3 + D(T)) B_raw - b(T) - K u - G1 a1 - G2 a2,
 *     b(T) = b + c_b (T - T0),   D(T) = D + diag(c_D) (T - T0),
 *
 * each enabled term adding 3 states after K, in the order c_b (nT/C), c_D
 * (1/C), G1, G2 (nT per unit of the channel), x, y, z sensor axis each,
 * then the misalignment m (rad, MAGCAL_TERM_MISALIGN), used only by vector
 * updates.
 * With no term enabled the state, every result and every saved byte are
 * those of the 9/12/18 models. MAGCAL_MAX_TERM_STATES_COMPILED (the CMake
 * option MAGCAL_MAX_TERMS) says how many term states the build holds.
 *
 * ## How to use it
 *
 *     magcal_config_t cfg;
 *     magcal_filter_t filt;        // caller-owned, e.g. a static variable
 *     magcal_config_default(&cfg, MAGCAL_MODEL_18);
 *     cfg.sensor_noise_nT[0] = 120.0f; ... adjust to the sensor
 *     if (magcal_init(&filt, &cfg) != MAGCAL_OK) { ... }
 *     for each magnetometer sample:
 *         magcal_sample_t s = { t_us, {bx, by, bz}, {ux, uy, uz}, href, 0, temp, {a1, a2} };
 *         magcal_result_t r;
 *         magcal_status_t st = magcal_step(&filt, &s, &r);
 *         // st == MAGCAL_OK: sample used; r.b_cal_nT is the calibrated field
 *
 * A filter object whose magic word has up to 3 flipped bits (a memory
 * upset) is still recognised as initialised; the functions that modify the
 * object also repair the word.
 *
 * All storage is inside magcal_filter_t (no heap, no globals), so several
 * filters can run side by side. Functions are reentrant for distinct filter
 * objects; none is safe to call concurrently on the same object.
 *
 * ## Status codes
 *
 * Every function returns a magcal_status_t. MAGCAL_OK (0) is success (for
 * magcal_step: the sample was used). Every other value is negative and listed
 * with its meaning in magcal/magcal_status.h, the one status vocabulary of
 * all components; magcal_status_str() gives the name of a code for logs.
 */
#ifndef MAGCAL_MAGCAL_H
#define MAGCAL_MAGCAL_H

#include <stdint.h>

#include "magcal/magcal_config.h"
#include "magcal/magcal_status.h" /* magcal_status_t, MAGCAL_FLAG_*, magcal_model_t, magcal_counters_t */
#include "magcal/magcal_adapt.h"  /* magcal_adapt_state_t, magcal_adapt_info_t, MAGCAL_LAG_AUTO */
#include "magcal/magcal_version.h"

#ifdef __cplusplus
extern "C" {
#endif

/** Term bits of magcal_terms_config_t.terms (3 states each, in this order after K). */
#define MAGCAL_TERM_TEMP_BIAS 0x01u  /**< c_b: bias temperature coefficients, nT/C */
#define MAGCAL_TERM_TEMP_SCALE 0x02u /**< c_D: coefficients of the diagonal of D, 1/C */
#define MAGCAL_TERM_AUX1 0x04u       /**< G1: field per unit of auxiliary channel 1, nT per unit */
#define MAGCAL_TERM_AUX2 0x08u       /**< G2: field per unit of auxiliary channel 2, nT per unit */
#define MAGCAL_TERMS_ALL 0x0Fu       /**< the input terms above (not the misalignment) */
/** m: three small angles of the sensor axes against the body (rad; M =
 *  Rz(m_z) Ry(m_y) Rx(m_x), body -> sensor, the convention of
 *  magcal_vbatch.h), after the input terms. Observable only through vector
 *  updates (magcal_step_att); magnitude updates leave them at their prior
 *  (reported not determined). Its 3 states count against
 *  MAGCAL_MAX_TERM_STATES_COMPILED like any term. */
#define MAGCAL_TERM_MISALIGN 0x10u
/** Term states when every input term (MAGCAL_TERMS_ALL) is enabled. */
#define MAGCAL_MAX_TERM_STATES 12
/** A term is determined (magcal_estimate_t.determined) when each of its
 *  sigmas is below this fraction of its initial sigma. */
#define MAGCAL_TERM_DETERMINED 0.5

/** Unscented transforms of magcal_config_t.ukf_transform. */
#define MAGCAL_UKF_MEASUREMENT 0u /**< 7 sigma points in the 3 dimensions of y = M x + c (the default) */
#define MAGCAL_UKF_STATE 1u       /**< 2 n + 1 sigma points in the n dimensions of the state */
/** With MAGCAL_UKF_MEASUREMENT, the step factorises the whole covariance
 *  (the test of positive definiteness the state transform makes every step)
 *  at every sample whose counter is a multiple of this (a power of two). */
#define MAGCAL_PD_CHECK_INTERVAL 64u

/**
 * Temperature and auxiliary-input terms (magcal_config_t.aux;
 * docs/temperature.md). Inside the filter the inputs are normalised:
 * tau = (T - temp_ref_C) / temp_scale_C and a'_j = a_j / aux_scale[j], so
 * the term states are of the order of the other states. Defaults in each
 * field's comment; magcal_init refuses a bad field with MAGCAL_ERR_CFG_TERMS.
 */
typedef struct magcal_terms_config {
    uint8_t terms;              /**< MAGCAL_TERM_* bits. Default 0 (no term: the 9/12/18 model). */
    magcal_real_t temp_ref_C;   /**< T0, the temperature at which b and D hold (C). Default 20; |T0| <= 1000. */
    magcal_real_t temp_scale_C; /**< normalisation of T - T0 (C). Default 10; in [0.01, 1000]. */
    /** Valid telemetry: a temperature outside [temp_min_C, temp_max_C] is
     *  rejected (MAGCAL_REJ_AUX_RANGE). Defaults -80, 150. */
    magcal_real_t temp_min_C;
    magcal_real_t temp_max_C;
    magcal_real_t aux_scale[2]; /**< normalisation of each channel (its units). Default 1; in [1e-6, 1e6]. */
    magcal_real_t aux_max[2];   /**< |a_j| above this is rejected (MAGCAL_REJ_AUX_RANGE). Default 1000; positive. */
    /** A NaN input is replaced by the last valid one if that is at most
     *  hold_s old, else the sample is rejected (MAGCAL_REJ_AUX_MISSING).
     *  Default 60 s; in [0, 1e9]. */
    magcal_real_t hold_s;
    /** A temperature reading within temp_deadband_C of the one in use
     *  leaves it in use (hysteresis): the telemetry's noise and resolution
     *  are not temperature changes, and a filter fed with them would draw
     *  information on c_b and c_D from noise (a constant temperature must
     *  leave them not determined). A few times the telemetry noise plus its
     *  resolution; 0 uses every reading. Default 0.25 C; in [0, 10]. */
    magcal_real_t temp_deadband_C;
    magcal_real_t init_temp_bias_nT_C[3]; /**< initial c_b (nT/C). Default 0. */
    magcal_real_t init_temp_D_C[3];       /**< initial c_D (1/C). Default 0. */
    magcal_real_t init_aux_G_nT[2][3];    /**< initial G_j, row = channel (nT per unit). Default 0. */
    /** Initial one-sigma per term: c_b (nT/C), c_D (1/C), G (nT per unit).
     *  Defaults 50, 5e-4, 1000. Their normalised values (times temp_scale_C
     *  or aux_scale, divided by field_norm_nT for c_b and G) must lie in the
     *  ranges of the initial sigmas of b (nT) and D. */
    magcal_real_t init_temp_bias_sigma_nT_C;
    magcal_real_t init_temp_D_sigma_C;
    magcal_real_t init_aux_G_sigma_nT;
    /** Random walks per sqrt(s) in physical units (c_b nT/C, c_D 1/C, G nT
     *  per unit). Default 0 (constant coefficients). */
    magcal_real_t temp_bias_rw;
    magcal_real_t temp_D_rw;
    magcal_real_t aux_G_rw;
    /** Plausibility bounds: |c_b_i| <= max_temp_bias_nT_C, |c_D_i| <=
     *  max_temp_D_C, |G_ji| <= max_aux_G_nT. Defaults 2000, 0.01, 20000. */
    magcal_real_t max_temp_bias_nT_C;
    magcal_real_t max_temp_D_C;
    magcal_real_t max_aux_G_nT;
    /* Misalignment (MAGCAL_TERM_MISALIGN; docs/attitude.md), in rad. */
    magcal_real_t init_misalign_rad[3];    /**< initial m (x, y, z). Default 0. */
    magcal_real_t init_misalign_sigma_rad; /**< its one-sigma. Default 0.05 (2.9 deg); in [1e-9, 0.5]. */
    magcal_real_t misalign_rw;             /**< random walk per sqrt(s). Default 0; in [0, 1e-3]. */
    magcal_real_t max_misalign_rad;        /**< bound |m_i| <= this. Default 0.2 (11 deg); in (0, 0.5]. */
} magcal_terms_config_t;

/**
 * Configuration. Fill with magcal_config_default() and change what differs;
 * magcal_init() validates it and keeps a copy, so the caller's struct may be
 * discarded afterwards. Units are in each field's name.
 */
typedef struct magcal_config {
    magcal_model_t model; /**< 9, 12 or 18 states. Default: the argument of magcal_config_default. */
    /** 0: the duty given with a sample acted on it; 1: the one given with the
     *  previous sample did; MAGCAL_LAG_AUTO: the filter finds out (it starts
     *  with 0 and switches when the other lag's innovations are more likely
     *  by fit_lag_llr, see magcal_get_adapt). Default 0. */
    uint8_t duty_lag;

    /** Nominal field used to normalise all fields inside the filter (nT). Default 50,000. */
    magcal_real_t field_norm_nT;

    /** Sensor white noise, one sigma per axis (nT). Default 100 on each axis. */
    magcal_real_t sensor_noise_nT[3];
    /** Reference-field error, one sigma (nT), added to every sample. Default 100. */
    magcal_real_t ref_sigma_nT;
    /** Reference-field error proportional to |H| (fraction, one sigma). Default 0. */
    magcal_real_t ref_sigma_rel;

    /** Random walk of each bias component (nT per sqrt(s)). Default 0.01. */
    magcal_real_t bias_rw_nT_sqrt_s;
    /** Random walk of each D element (1 per sqrt(s)). Default 1e-7. */
    magcal_real_t d_rw_sqrt_s;
    /** Random walk of each K element (nT per sqrt(s)). Default 0.01. */
    magcal_real_t k_rw_nT_sqrt_s;

    /** Innovation gate on the normalised innovation squared (chi-square, 1 dof). Default 25 (5 sigma). */
    magcal_real_t gate_nis;

    /** Unscented transform: alpha in (0, 2], beta >= 0, kappa; the weights must be non-negative. Defaults 1, 2, 0. */
    magcal_real_t ukf_alpha;
    magcal_real_t ukf_beta;
    magcal_real_t ukf_kappa;

    /** Initial estimate (nT, -, nT per duty). Default zero. K entries a model lacks are not read. */
    magcal_real_t init_bias_nT[3];
    magcal_real_t init_D[6];
    magcal_real_t init_K_nT[3][3];
    /** Initial one-sigma uncertainty per group. Defaults 5,000 nT, 0.05, 2,000 nT. A bias sigma of
     *  more than a few times the field is accepted, but from a cold start the magnitude alone may
     *  then lock on a wrong solution (over the first samples many biases fit the magnitudes): on
     *  the bdot scenario 300,000 nT converged, 500,000 nT did not converge in 11,400 samples and
     *  1,000,000 nT ended 840 nT RMS off (no convergence claimed). Start such a sensor from a batch
     *  solution (magcal_batch.h) or a ground calibration instead. */
    magcal_real_t init_bias_sigma_nT;
    magcal_real_t init_d_sigma;
    magcal_real_t init_k_sigma_nT;

    /** Plausibility bounds on the estimate. Defaults: |b_i| <= 20,000 nT, eigenvalues of I + D strictly inside (0.5, 2), |K_ij| <= 20,000 nT. */
    magcal_real_t max_bias_nT;
    magcal_real_t eig_min;
    magcal_real_t eig_max;
    magcal_real_t max_k_nT;

    /** Raw components beyond +/- this are saturated (nT). Default 100,000. */
    magcal_real_t sensor_range_nT;
    /** Valid reference magnitudes (nT). Defaults 10,000 and 100,000. */
    magcal_real_t href_min_nT;
    magcal_real_t href_max_nT;
    /** A gap between samples longer than this is a time jump (s). Default 86,400. */
    magcal_real_t max_gap_s;

    /** Converged when every one-sigma is below these and at least conv_min_used samples were used. Defaults 50 nT, 0.002, 100 nT, 50. */
    magcal_real_t conv_bias_sigma_nT;
    magcal_real_t conv_d_sigma;
    magcal_real_t conv_k_sigma_nT;
    uint32_t conv_min_used;

    /** Divergence handling: after this many consecutive outlier
     *  rejections the covariance is multiplied by divergence_inflation (each
     *  variance capped at its initial value), so a real change such as a bias
     *  step larger than the gate is tracked instead of rejected forever.
     *  Defaults 30 and 100. */
    uint32_t divergence_rejects;
    magcal_real_t divergence_inflation;

    /* Self-checks and adaptation (docs/adaptive.md). They start once the
     * estimate has converged; each has a setting that turns it off. */

    /** Bias-jump test: the likelihood ratio of a bias offset over an
     *  exponential window of jump_window samples (chi-square, 3 dof); above
     *  jump_threshold the bias covariance is opened by the offset found.
     *  Defaults 30 samples and 40; jump_window 0 turns the test off. */
    uint32_t jump_window;
    magcal_real_t jump_threshold;
    /** Reading (spike) test: a reading whose third difference (the torquer
     *  term removed) exceeds spike_threshold times its running RMS is
     *  rejected with MAGCAL_REJ_SPIKE; two consistent ones in a row are a
     *  step of the bias. Default 5; 0 turns the test off. */
    magcal_real_t spike_threshold;
    /** Stuck-sensor test: a reading that completes a run of stuck_run raw
     *  readings exactly equal (bit for bit, one after the other among the
     *  samples that passed the input checks) is rejected with
     *  MAGCAL_REJ_STUCK, and so is every further one of the run: a real
     *  sensor's noise moves at least one component between two samples.
     *  Default 10; 0 turns the test off (a coarsely quantised, quiet sensor
     *  may need a longer run). */
    uint32_t stuck_run;
    /** Measurement-noise scale learnt from the innovations over about
     *  noise_window samples, within [noise_scale_min, noise_scale_max] times
     *  the configured noise; the covariance follows it. Defaults 300, 0.5,
     *  10; noise_window 0 keeps the configured noise. */
    uint32_t noise_window;
    magcal_real_t noise_scale_min;
    magcal_real_t noise_scale_max;
    /** Drift: while a bias offset persists over drift_window samples, the
     *  bias and D random walks grow, up to drift_rw_max times bias_rw_nT_sqrt_s
     *  and d_rw_sqrt_s. Defaults 1800 samples and 300; drift_window 0 turns
     *  it off. */
    uint32_t drift_window;
    magcal_real_t drift_rw_max;
    /** Model fit over fit_window samples: MAGCAL_FLAG_MODEL_MISMATCH when
     *  the other duty lag is more likely by fit_lag_llr (log-likelihood), or
     *  the lag-one correlation of the innovations exceeds fit_autocorr, or
     *  the noise scale sits at noise_scale_max. Defaults 500, 25, 0.5. */
    uint32_t fit_window;
    magcal_real_t fit_lag_llr;
    magcal_real_t fit_autocorr;

    /** Non-zero: check the filter's memory for upsets before every step and
     *  accessor (checksums and invariants, see magcal_check; stored as 0xFF so
     *  that no single flipped bit turns it off); 0: only when magcal_check is
     *  called (the accessors and the step still check the state count). Default 1. */
    uint8_t integrity_check;
    /** Where the unscented transform draws its sigma points (ukf_alpha,
     *  ukf_beta, ukf_kappa with 3 or n dimensions): MAGCAL_UKF_MEASUREMENT
     *  (0, default): the measurement depends on the state only through the
     *  corrected field y = M x + c, affine in x, so 7 points y +/- gamma S_k
     *  of the 3x3 factor of M P M^T give the same update as the state
     *  transform to second order at a fraction of its cost; positive
     *  definiteness of P is then tested on its diagonal every step and by a
     *  full factorisation every MAGCAL_PD_CHECK_INTERVAL samples.
     *  MAGCAL_UKF_STATE (1): 2 n + 1 points from the n x n Cholesky factor
     *  of P, every step. Other values: MAGCAL_ERR_CFG_UKF. */
    uint8_t ukf_transform;

    /** Temperature and auxiliary-input terms (default: none). */
    magcal_terms_config_t aux;
} magcal_config_t;

/** One magnetometer sample, the input of magcal_step. */
typedef struct magcal_sample {
    /** Sample time in microseconds on any monotonic clock. An integer: a float
     *  of seconds would lose the sample spacing after days of flight. */
    int64_t t_us;
    magcal_real_t b_nT[3]; /**< raw reading, sensor frame (nT). */
    magcal_real_t duty[3]; /**< torquer duty commanded at this sample, [-1, 1]. Ignored by MAGCAL_MODEL_9. */
    magcal_real_t href_nT; /**< reference field magnitude |H| at the spacecraft (nT). */
    /** One-sigma error of href_nT for this sample (nT), replacing ref_sigma_nT;
     *  0 means use the configured value. */
    magcal_real_t href_sigma_nT;
    /** Sensor temperature (C); NaN = not available. Read only when a
     *  temperature term is enabled (cfg.aux.terms). */
    magcal_real_t temp_C;
    /** Auxiliary channels (e.g. currents in A); NaN = not available. Read
     *  only when MAGCAL_TERM_AUX1 / MAGCAL_TERM_AUX2 is enabled. Firmware
     *  that enables a term should set the inputs it lacks to NAN, never
     *  leave them uninitialised. */
    magcal_real_t aux[2];
} magcal_sample_t;

/**
 * An attitude for magcal_step_att (docs/attitude.md). Convention of
 * magcal_vbatch.h: q = (w, x, y, z), scalar first, unit, Hamilton, body
 * from the frame of href_vec_nT: v_body = R(q) v_ref with R(q) = (w^2 -
 * |v|^2) I + 2 v v^T + 2 w [v x]. The attitude error is a small rotation
 * theta of the body axes, R(q) = R(theta) R(q_true), theta ~ N(0,
 * diag(att_sigma_rad^2)) in body axes.
 */
typedef struct magcal_attitude {
    magcal_real_t q[4];             /**< attitude, body from the reference frame (norm within 1e-3 of 1) */
    magcal_real_t att_sigma_rad[3]; /**< one-sigma attitude error about each body axis (rad, in [0, 0.1]) */
    magcal_real_t href_vec_nT[3];   /**< reference field H in that frame (nT); |H| in [href_min_nT, href_max_nT] */
} magcal_attitude_t;

/** What magcal_step did with a sample. */
typedef struct magcal_result {
    magcal_status_t status; /**< same as the return value of magcal_step. */
    uint32_t flags;         /**< MAGCAL_FLAG_* bits. */
    /** Calibrated field with the estimate after this step. Valid (flag
     *  MAGCAL_FLAG_CAL_VALID) when the sample's inputs were valid: status
     *  MAGCAL_OK, MAGCAL_REJ_OUTLIER, MAGCAL_REJ_BOUNDS or MAGCAL_REJ_COVARIANCE. */
    magcal_real_t b_cal_nT[3];
    magcal_real_t residual_nT;   /**< |b_cal| - href after this step (valid if MAGCAL_FLAG_CAL_VALID). */
    magcal_real_t innovation_nT; /**< href - predicted magnitude before the update (0 if not computed). */
    magcal_real_t
        nis; /**< innovation^2 / its predicted variance (0 if not computed); vector steps: nu^T S^-1 nu / 3. */
    /** Vector steps (MAGCAL_FLAG_VECTOR): b_cal - M A H after this step,
     *  sensor frame (nT), valid with MAGCAL_FLAG_CAL_VALID; else 0. For a
     *  vector step innovation_nT is the innovation along the field. */
    magcal_real_t residual_vec_nT[3];
} magcal_result_t;

/** The current estimate with one-sigma uncertainties (square roots of the covariance diagonal). */
typedef struct magcal_estimate {
    magcal_model_t model;
    magcal_real_t bias_nT[3];
    magcal_real_t bias_sigma_nT[3];
    magcal_real_t D[6]; /**< D11, D22, D33, D12, D13, D23 */
    magcal_real_t D_sigma[6];
    magcal_real_t K_nT[3][3]; /**< row = sensor axis, column = coil; zero where the model has none. */
    magcal_real_t K_sigma_nT[3][3];
    /** 1 if the convergence thresholds are met (b, D, K; the terms do not
     *  take part: a constant temperature must not block convergence). */
    uint8_t converged;
    uint8_t terms; /**< cfg.aux.terms. */
    uint8_t
        determined; /**< MAGCAL_TERM_* bits of the terms whose every sigma is below MAGCAL_TERM_DETERMINED times its initial sigma. */
    /* The terms (zero where not enabled), physical units, x y z sensor axis. */
    magcal_real_t temp_bias_nT_C[3], temp_bias_sigma_nT_C[3];
    magcal_real_t temp_D_C[3], temp_D_sigma_C[3];
    magcal_real_t aux_G_nT[2][3], aux_G_sigma_nT[2][3]; /**< row = channel */
    /** Misalignment angles (x, y, z) of M = Rz Ry Rx, rad (MAGCAL_TERM_MISALIGN;
     *  zero where not enabled). determined has MAGCAL_TERM_MISALIGN only once
     *  vector updates brought each sigma below half its prior. */
    magcal_real_t misalign_rad[3], misalign_sigma_rad[3];
} magcal_estimate_t;

/** A calibration to load (from ground or non-volatile memory). */
typedef struct magcal_calibration {
    magcal_real_t bias_nT[3];
    magcal_real_t D[6];
    magcal_real_t K_nT[3][3]; /**< entries the model lacks are not read. */
    /* The terms (read only when enabled; see magcal_estimate_t). */
    magcal_real_t temp_bias_nT_C[3];
    magcal_real_t temp_D_C[3];
    magcal_real_t aux_G_nT[2][3];
    /** Misalignment angles (rad; read only with MAGCAL_TERM_MISALIGN), e.g.
     *  magcal_vbatch_result_t.misalign_rad. */
    magcal_real_t misalign_rad[3];
} magcal_calibration_t;

/**
 * The filter. Caller-owned; treat every member as private and use the
 * functions below. Its size depends on MAGCAL_MAX_STATES and magcal_real_t
 * (sizeof(magcal_filter_t)); the benchmark program prints it.
 */
typedef struct magcal_filter {
    uint32_t magic;
    /* Protected by checksums (magcal_check): the configuration copy, the
     * constants derived from it, and the estimate. */
    uint32_t sum_cfg[2];
    uint32_t sum_derived[2];
    uint32_t sum_state[2];
    uint32_t sum_checkpoint[2];
    magcal_config_t cfg;
    struct magcal_filter_derived {
        int64_t max_gap_us;
        magcal_real_t inv_norm;
        magcal_real_t noise_var[3];
        magcal_real_t q[MAGCAL_MAX_STATES];  /* process noise variance per second */
        magcal_real_t p0[MAGCAL_MAX_STATES]; /* initial variances, for reset and repair */
        magcal_real_t conv_var[MAGCAL_MAX_STATES];
        magcal_real_t gamma, wc0, wi;
        uint32_t n;          /* states: the model's plus 3 per enabled term */
        magcal_layout_t lay; /* base model, terms and their first indices (src/magcal_model.h) */
        /* term inputs: T0, 1 / temp_scale_C, 1 / aux_scale[j]; hold_s in us */
        magcal_real_t temp_ref, inv_temp_scale, inv_aux_scale[2];
        int64_t hold_us;
    } k;
    struct magcal_filter_estimate {
        magcal_real_t x[MAGCAL_MAX_STATES];
        magcal_real_t P[MAGCAL_MAX_STATES * MAGCAL_MAX_STATES]; /* n x n row-major; only the lower triangle is used */
        magcal_real_t prev_duty[3];
        /* last valid term inputs (temp_C, aux[0], aux[1]) and their times, for the hold */
        magcal_real_t in_last[3];
        int64_t in_t_us[3];
        uint8_t in_valid[3];
    } e;
    struct magcal_filter_checkpoint {
        magcal_real_t x[MAGCAL_MAX_STATES];
        magcal_real_t var[MAGCAL_MAX_STATES];
    } checkpoint;            /* last good estimate, every MAGCAL_CHECKPOINT_INTERVAL used samples */
    magcal_track_t track;    /* time origin, duty history, counters (src/magcal_model.c) */
    magcal_adapt_state_t ad; /* self-checks and adaptation (src/magcal_adapt.c); sealed with the estimate */
    /* workspace of one step (kept here, not on the stack) */
    magcal_real_t S[MAGCAL_MAX_STATES * MAGCAL_MAX_STATES]; /* Cholesky factor, row j = column j of L */
    magcal_real_t dz_plus[MAGCAL_MAX_STATES];
    magcal_real_t dz_minus[MAGCAL_MAX_STATES];
    magcal_real_t gain[MAGCAL_MAX_STATES];
} magcal_filter_t;

/**
 * Fill cfg with the defaults documented in magcal_config_t for a model.
 * @return MAGCAL_OK, MAGCAL_ERR_NULL, or MAGCAL_ERR_CFG_MODEL if the model is
 *         not 9, 12, 18 or exceeds MAGCAL_MAX_STATES (cfg is still filled).
 */
magcal_status_t magcal_config_default(magcal_config_t *cfg, magcal_model_t model);

/**
 * Validate cfg, copy it into filt and start from the configured initial
 * estimate and uncertainty.
 * @return MAGCAL_OK, MAGCAL_ERR_NULL, or a MAGCAL_ERR_CFG_* code naming an
 *         invalid field (if several are invalid, one of them; filt is then
 *         left not initialised).
 */
magcal_status_t magcal_init(magcal_filter_t *filt, const magcal_config_t *cfg);

/**
 * Restart from the configured initial estimate and uncertainty; counters
 * and time history are cleared.
 * @return MAGCAL_OK, MAGCAL_ERR_NULL, MAGCAL_ERR_NOT_INIT, MAGCAL_ERR_CORRUPT_CONFIG.
 */
magcal_status_t magcal_reset(magcal_filter_t *filt);

/**
 * Process one sample. On MAGCAL_OK the estimate was updated. On a
 * MAGCAL_REJ_* code the sample was not used, the estimate is unchanged
 * (the covariance may have grown by the process noise of the elapsed time)
 * except for the bias when the result has MAGCAL_FLAG_BIAS_MOVED (a bias
 * jump found from this sample's innovation or reading, or a tentative
 * reading step undone: the bias alone moved and its covariance opened or
 * closed), and the reason was counted. result may be NULL.
 * @return MAGCAL_OK, MAGCAL_ERR_NULL, MAGCAL_ERR_NOT_INIT,
 *         MAGCAL_ERR_CORRUPT_CONFIG (see magcal_check; nothing was done),
 *         MAGCAL_ERR_CORRUPT_STATE (integrity_check 0 and the state count
 *         outside its bounds: a memory upset the step cannot recover without
 *         the checks; nothing was done), or a MAGCAL_REJ_* code.
 */
magcal_status_t magcal_step(magcal_filter_t *filt, const magcal_sample_t *sample, magcal_result_t *result);

/**
 * magcal_step with an attitude (docs/attitude.md). With att not NULL and
 * MAGCAL_TERM_MISALIGN enabled the step makes a vector update: the
 * corrected field y = (I + D(T)) B - b(T) - K u - G a against M A H, a
 * linear Kalman update with the 3x3 innovation covariance (sensor noise,
 * the attitude error across the field, the reference error), gated on the
 * 3-dof NIS, with the bounds, checks and self-checks of the magnitude
 * update; the result has MAGCAL_FLAG_VECTOR. With att NULL, or without
 * MAGCAL_TERM_MISALIGN, exactly magcal_step (att is not read). Samples
 * with and without attitude may alternate.
 * @return as magcal_step; also MAGCAL_REJ_ATTITUDE (the attitude is
 *         unusable; the sample is not used).
 */
magcal_status_t magcal_step_att(magcal_filter_t *filt, const magcal_sample_t *sample, const magcal_attitude_t *att,
                                magcal_result_t *result);

/**
 * The current estimate with one-sigma uncertainties and the converged flag.
 * @return MAGCAL_OK, MAGCAL_ERR_NULL, MAGCAL_ERR_NOT_INIT.
 */
magcal_status_t magcal_get_estimate(const magcal_filter_t *filt, magcal_estimate_t *est);

/**
 * The covariance of the state in physical units (nT, -, nT per duty; the
 * terms nT/C, 1/C, nT per unit), n x n row-major into cov (n = model + 3
 * per enabled term). cov_len is the number of elements available.
 * @return MAGCAL_OK, MAGCAL_ERR_NULL, MAGCAL_ERR_NOT_INIT, MAGCAL_ERR_ARG if cov_len < n * n.
 */
magcal_status_t magcal_get_covariance(const magcal_filter_t *filt, magcal_real_t *cov, uint32_t cov_len);

/**
 * Sample counters since init or reset.
 * @return MAGCAL_OK, MAGCAL_ERR_NULL, MAGCAL_ERR_NOT_INIT.
 */
magcal_status_t magcal_get_counters(const magcal_filter_t *filt, magcal_counters_t *counters);

/**
 * What the filter has learnt about its own assumptions: bias jumps found
 * (count, time and size of the last), the noise the data show, the bias
 * random walk and drift rate in use, the duty lag in use and the evidence
 * for the other one, and the causes of MAGCAL_FLAG_MODEL_MISMATCH
 * (MAGCAL_MISFIT_*). docs/adaptive.md describes each test.
 * @return MAGCAL_OK, MAGCAL_ERR_NULL, MAGCAL_ERR_NOT_INIT, MAGCAL_ERR_CORRUPT_CONFIG or
 *         MAGCAL_ERR_CORRUPT_STATE (a memory upset, as for magcal_get_estimate).
 */
magcal_status_t magcal_get_adapt(const magcal_filter_t *filt, magcal_adapt_info_t *info);

/**
 * Apply the current calibration to a raw sample: b_cal = (I + D) b_raw - b - K duty.
 * duty is the duty that acted on this sample (apply the lag yourself); it
 * may be NULL for "no torquer current". b_cal may alias b_raw.
 * @return MAGCAL_OK, MAGCAL_ERR_NULL, MAGCAL_ERR_NOT_INIT, MAGCAL_ERR_ARG if an
 *         input or the result is not finite (b_cal is then left unchanged).
 */
magcal_status_t magcal_apply(const magcal_filter_t *filt, const magcal_real_t b_raw_nT[3], const magcal_real_t duty[3],
                             magcal_real_t b_cal_nT[3]);

/**
 * magcal_apply with the term inputs: b_cal = (I + D(T)) b_raw - b(T) - K duty
 * - G1 a1 - G2 a2 (magcal_apply takes T = T0 and a = 0). temp_C and aux (2
 * values, or NULL for zero) are read only for the enabled terms and must
 * then be finite (no hold, no range check). b_cal may alias b_raw.
 * @return as magcal_apply; MAGCAL_ERR_ARG also for a non-finite input of an
 *         enabled term.
 */
magcal_status_t magcal_apply_aux(const magcal_filter_t *filt, const magcal_real_t b_raw_nT[3],
                                 const magcal_real_t duty[3], magcal_real_t temp_C, const magcal_real_t aux[2],
                                 magcal_real_t b_cal_nT[3]);

/**
 * Replace the estimate by a known calibration with the given one-sigma
 * uncertainties (the covariance becomes diagonal; the enabled terms take
 * their configured initial sigmas, cfg.aux.init_*_sigma). Counters are kept.
 * @return MAGCAL_OK, MAGCAL_ERR_NULL, MAGCAL_ERR_NOT_INIT, MAGCAL_ERR_LOAD_VALUE,
 *         MAGCAL_ERR_LOAD_SIGMA (the filter is then unchanged).
 */
magcal_status_t magcal_load(magcal_filter_t *filt, const magcal_calibration_t *cal, magcal_real_t bias_sigma_nT,
                            magcal_real_t d_sigma, magcal_real_t k_sigma_nT);

/**
 * Replace the estimate by a known calibration and a full covariance in
 * physical units (n x n row-major, n = model + 3 per enabled term, state
 * order as in the file comment; e.g. from a batch solution). cov must be symmetric positive
 * definite; only its lower triangle is read.
 * @return MAGCAL_OK, MAGCAL_ERR_NULL, MAGCAL_ERR_NOT_INIT, MAGCAL_ERR_ARG if
 *         cov_len < n * n, MAGCAL_ERR_LOAD_VALUE, MAGCAL_ERR_LOAD_SIGMA if cov
 *         is not finite or not positive definite (the filter is then unchanged).
 */
magcal_status_t magcal_load_covariance(magcal_filter_t *filt, const magcal_calibration_t *cal, const magcal_real_t *cov,
                                       uint32_t cov_len);

/**
 * Check the filter's memory for upsets (single-event upsets in RAM) and
 * recover. magcal_step does this first when cfg.integrity_check is 1.
 *
 * Checked: a Fletcher checksum over the configuration copy, over the
 * constants derived from it, and over the estimate (state, covariance,
 * previous duty), updated by every function that changes them; and the
 * invariants (finite, plausible estimate, positive variances). Recovery:
 * derived constants are recomputed from the configuration; a corrupted
 * estimate is replaced by the last checkpoint (taken every
 * MAGCAL_CHECKPOINT_INTERVAL used samples) with its variances inflated 4
 * times (capped at the initial ones; correlations are not kept), or, if the
 * checkpoint is also bad, by
 * the configured initial estimate. Each recovery is counted
 * (magcal_counters_t.recoveries). A corrupted configuration copy cannot be
 * repaired from inside: MAGCAL_ERR_CORRUPT_CONFIG. With integrity_check on,
 * every other function verifies the same checksums (and that the derived
 * state count is the configured model) first: get_estimate, get_covariance,
 * apply, save and save_size refuse with MAGCAL_ERR_CORRUPT_STATE (or
 * MAGCAL_ERR_CORRUPT_CONFIG) and write nothing (save_size gives 0); load,
 * load_covariance and restore run this check first.
 * @param recovered set to 1 if something was recovered, else 0 (may be NULL).
 * @return MAGCAL_OK (intact or recovered), MAGCAL_ERR_NULL, MAGCAL_ERR_NOT_INIT,
 *         MAGCAL_ERR_CORRUPT_CONFIG.
 */
magcal_status_t magcal_check(magcal_filter_t *filt, uint8_t *recovered);

/**
 * Replace a corrupted configuration copy (after MAGCAL_ERR_CORRUPT_CONFIG) by
 * cfg, which must be the configuration the filter was initialised with
 * (same model). The estimate, covariance and counters are kept (the
 * recoveries counter is incremented).
 * @return MAGCAL_OK, MAGCAL_ERR_NULL, MAGCAL_ERR_NOT_INIT, a MAGCAL_ERR_CFG_*
 *         code if cfg is invalid or of another model (MAGCAL_ERR_CFG_MODEL),
 *         or, while the derived constants are intact, of another
 *         field_norm_nT (MAGCAL_ERR_CFG_FIELD_NORM: the estimate is in its units).
 */
magcal_status_t magcal_recover_config(magcal_filter_t *filt, const magcal_config_t *cfg);

/**
 * Bytes magcal_save writes for this filter's model and scalar type.
 * Buffer format (version MAGCAL_PERSIST_VERSION = 2, native byte order and
 * float format): a 16-byte header {"MCAL" magic, u16 version, u8 model,
 * u8 sizeof(magcal_real_t), u16 byte-order mark 0x0102, u16 reserved, u32
 * payload bytes}, the payload {what the adaptation learnt: u32 block
 * version 1, u32 duty lag in use, u32 innovations the noise scale has
 * seen, u32 0, then as magcal_real_t the noise scale, the scale the
 * covariance was made for, the bias random-walk factor and the bias drift
 * rate (3, normalised per s); state x[n], covariance lower triangle row by
 * row (n (n + 1) / 2), in the filter's normalised units; what they mean:
 * u32 field_norm_nT in 1e-3 nT, u32 duty_lag, u32 FNV-1a hash of the
 * model, lag, scalar size and field_norm_nT; u32 used-sample count}, then
 * the CRC-32 (IEEE 802.3, reflected, of header and payload). A version 2
 * buffer without the adaptation block (saved before it existed; told
 * apart by its payload size) still restores; version 1 (no meaning block)
 * is refused.
 * @return the size, or 0 if filt is NULL or not initialised.
 */
uint32_t magcal_save_size(const magcal_filter_t *filt);

/**
 * Save what is needed to resume (estimate, covariance, the learnt noise
 * scale, random walk, drift rate and lag) into buf, for non-volatile
 * memory. *written (may be NULL) receives the bytes written.
 * @return MAGCAL_OK, MAGCAL_ERR_NULL, MAGCAL_ERR_NOT_INIT, MAGCAL_ERR_PERSIST_SPACE.
 */
magcal_status_t magcal_save(const magcal_filter_t *filt, uint8_t *buf, uint32_t len, uint32_t *written);

/**
 * Restore an estimate saved by magcal_save into an initialised filter of the
 * same model (e.g. after a reboot: magcal_init, then magcal_restore). Time
 * history is not restored: the next sample starts the clock. The learnt
 * adaptation is held within this configuration's limits (a filter with
 * noise_window 0 or drift_window 0 keeps the configured noise or random
 * walk); the self-check statistics and the reading history start afresh.
 * From a buffer without the adaptation block the adaptation starts as
 * configured.
 * @return MAGCAL_OK, MAGCAL_ERR_NULL, MAGCAL_ERR_NOT_INIT, or a
 *         MAGCAL_ERR_PERSIST_* code (the filter is then unchanged), among
 *         them MAGCAL_ERR_PERSIST_CONFIG for a buffer saved by a filter with
 *         another field_norm_nT or duty_lag, MAGCAL_ERR_PERSIST_VERSION for
 *         an adaptation block of another version, MAGCAL_ERR_PERSIST_VALUE
 *         for one with values no filter of this configuration writes (a
 *         lag other than the configured one, a scale not finite or out of
 *         the limits of any configuration).
 */
magcal_status_t magcal_restore(magcal_filter_t *filt, const uint8_t *buf, uint32_t len);

#ifdef __cplusplus
}
#endif

#endif /* MAGCAL_MAGCAL_H */
