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
 * rotation, i.e. a misalignment of the sensor) cannot be estimated and is
 * not part of the state.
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
 * ## How to use it
 *
 *     magcal_config_t cfg;
 *     magcal_filter_t filt;        // caller-owned, e.g. a static variable
 *     magcal_config_default(&cfg, MAGCAL_MODEL_18);
 *     cfg.sensor_noise_nT[0] = 120.0f; ... adjust to the sensor
 *     if (magcal_init(&filt, &cfg) != MAGCAL_OK) { ... }
 *     for each magnetometer sample:
 *         magcal_sample_t s = { t_us, {bx, by, bz}, {ux, uy, uz}, href, 0 };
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
 * in enum magcal_status below with its meaning. magcal_status_str() gives the
 * name of a code for logs.
 */
#ifndef MAGCAL_MAGCAL_H
#define MAGCAL_MAGCAL_H

#include <stdint.h>

#include "magcal/magcal_config.h"
#include "magcal/magcal_version.h"

#ifdef __cplusplus
extern "C" {
#endif

/** Used samples between two checkpoints of the estimate (for upset recovery). */
#define MAGCAL_CHECKPOINT_INTERVAL 64u

/** Number of sample-rejection reasons (size of magcal_counters_t.rejected). */
#define MAGCAL_REJECT_COUNT 16

/**
 * Status codes. Grouped by range:
 *   -1 .. -9    call errors (nothing was changed; -4 asks for the configuration again),
 *   -10 .. -39  configuration refused by magcal_init (the name gives the field),
 *   -40 .. -55  sample rejected by magcal_step (the estimate is unchanged),
 *   -60 .. -69  refused calibration in magcal_load,
 *   -70 .. -79  refused buffer in magcal_save / magcal_restore.
 */
typedef enum magcal_status {
    MAGCAL_OK = 0, /**< Success; for magcal_step: the sample updated the estimate. */

    /* Call errors. */
    MAGCAL_ERR_NULL = -1,     /**< A required pointer argument is NULL. */
    MAGCAL_ERR_NOT_INIT = -2, /**< The filter object was not initialised by magcal_init. */
    MAGCAL_ERR_ARG = -3,      /**< An argument is out of its documented domain (e.g. non-finite input to magcal_apply). */
    /** The filter's copy of its configuration failed its checksum (a memory
     *  upset): nothing was done. Call magcal_recover_config() with the
     *  configuration; the estimate is kept. */
    MAGCAL_ERR_CORRUPT_CONFIG = -4,

    /* Configuration errors (magcal_init). Each names the field that is wrong. */
    MAGCAL_ERR_CFG_MODEL = -10,          /**< model is not 9, 12 or 18, or larger than MAGCAL_MAX_STATES. */
    MAGCAL_ERR_CFG_LAG = -11,            /**< duty_lag is not 0 or 1. */
    MAGCAL_ERR_CFG_FIELD_NORM = -12,     /**< field_norm_nT not finite or outside [1000, 200000]. */
    MAGCAL_ERR_CFG_SENSOR_NOISE = -13,   /**< a sensor_noise_nT entry not finite or outside (0, 10000]. */
    MAGCAL_ERR_CFG_REF_SIGMA = -14,      /**< ref_sigma_nT not finite or outside [0, 10000], or ref_sigma_rel outside [0, 0.1]. */
    MAGCAL_ERR_CFG_PROCESS_NOISE = -15,  /**< a random walk not finite or outside [0, 1e4] nT/sqrt(s) (bias, K) or [0, 1] 1/sqrt(s) (D). */
    MAGCAL_ERR_CFG_GATE = -16,           /**< gate_nis not finite or below 1. */
    MAGCAL_ERR_CFG_UKF = -17,            /**< ukf_alpha, ukf_beta, ukf_kappa give a negative weight or are not finite. */
    MAGCAL_ERR_CFG_INITIAL_SIGMA = -18,  /**< an initial sigma not finite or outside [1e-3, 1e7] nT (bias, K) or [1e-9, 10] (D). */
    MAGCAL_ERR_CFG_INITIAL_STATE = -19,  /**< the initial estimate (the entries the model uses) is not finite or outside the plausibility bounds. */
    MAGCAL_ERR_CFG_BOUNDS = -20,         /**< plausibility bounds not finite or inconsistent: need max_bias_nT > 0, max_k_nT > 0, 0 < eig_min < 1 < eig_max (the identity must be plausible). */
    MAGCAL_ERR_CFG_SENSOR_RANGE = -21,   /**< sensor_range_nT not finite or not positive. */
    MAGCAL_ERR_CFG_HREF_RANGE = -22,     /**< href_min_nT/href_max_nT not finite, min <= 0 or min >= max. */
    MAGCAL_ERR_CFG_TIME = -23,           /**< max_gap_s not finite, not positive or above 1e9 s (31 years). */
    MAGCAL_ERR_CFG_CONVERGENCE = -24,    /**< a convergence threshold not finite or outside the initial-sigma ranges. */
    MAGCAL_ERR_CFG_DIVERGENCE = -25,     /**< divergence_rejects is 0, or divergence_inflation not finite or below 1. */

    /* Sample rejections (magcal_step). The estimate x is unchanged. */
    MAGCAL_REJ_B_NONFINITE = -40,       /**< a raw field component is NaN or infinite. */
    MAGCAL_REJ_B_RANGE = -41,           /**< a raw field component beyond +/- sensor_range_nT (saturated). */
    MAGCAL_REJ_DUTY_NONFINITE = -42,    /**< a duty used by the model is NaN or infinite. */
    MAGCAL_REJ_DUTY_RANGE = -43,        /**< a duty used by the model is outside [-1, 1]. */
    MAGCAL_REJ_HREF_NONFINITE = -44,    /**< the reference magnitude is NaN or infinite. */
    MAGCAL_REJ_HREF_RANGE = -45,        /**< the reference magnitude is outside [href_min_nT, href_max_nT] (default 10,000-100,000). */
    MAGCAL_REJ_HREF_SIGMA = -46,        /**< the per-sample reference sigma is negative, NaN or infinite. */
    MAGCAL_REJ_TIME_NOT_INCREASING = -47, /**< t_us is not after the previous sample's; the time origin moves to this sample. */
    MAGCAL_REJ_TIME_JUMP = -48,         /**< t_us is more than max_gap_s after the previous sample; the covariance grows by max_gap_s of process noise and the time origin moves to this sample. */
    MAGCAL_REJ_NO_DUTY_HISTORY = -49,   /**< models 12/18 with duty_lag = 1: the previous sample gave no valid duty. */
    MAGCAL_REJ_OUTLIER = -50,           /**< normalised innovation squared above gate_nis. */
    MAGCAL_REJ_BOUNDS = -51,            /**< the update would leave the plausibility bounds, even shortened. */
    MAGCAL_REJ_COVARIANCE = -52,        /**< the covariance failed to factorise; it was repaired (see magcal_result_t.flags) and the sample skipped. */
    MAGCAL_REJ_NUMERIC = -53,           /**< a non-finite or degenerate intermediate (e.g. corrected field of zero length); the estimate is unchanged (as for every rejection after the input checks, the covariance has grown by the process noise of the elapsed time). */

    /* magcal_load errors. */
    MAGCAL_ERR_LOAD_VALUE = -60,        /**< a calibration value the model uses is not finite or outside the plausibility bounds. */
    MAGCAL_ERR_LOAD_SIGMA = -61,        /**< a sigma (or the square root of a covariance diagonal entry) outside the initial-sigma ranges, or a covariance not positive definite. */

    /* magcal_save / magcal_restore errors (the filter is unchanged). */
    MAGCAL_ERR_PERSIST_SPACE = -70,     /**< magcal_save: the buffer is smaller than magcal_save_size(). */
    MAGCAL_ERR_PERSIST_TRUNCATED = -71, /**< magcal_restore: the buffer is shorter than its header says. */
    MAGCAL_ERR_PERSIST_FORMAT = -72,    /**< magcal_restore: not a magcal buffer, or written with another scalar type or byte order. */
    MAGCAL_ERR_PERSIST_VERSION = -73,   /**< magcal_restore: format version not supported. */
    MAGCAL_ERR_PERSIST_MODEL = -74,     /**< magcal_restore: written by a filter with another model. */
    MAGCAL_ERR_PERSIST_CRC = -75,       /**< magcal_restore: CRC-32 mismatch (corrupted). */
    MAGCAL_ERR_PERSIST_VALUE = -76      /**< magcal_restore: intact but its estimate is implausible, a variance outside the initial-sigma ranges, or its covariance not positive definite. */
} magcal_status_t;

/** Measurement model: the number of states. */
typedef enum magcal_model {
    MAGCAL_MODEL_9 = 9,   /**< bias and symmetric D. Use when the torquers are off while sampling. */
    MAGCAL_MODEL_12 = 12, /**< plus one coupling gain per coil on its own axis. */
    MAGCAL_MODEL_18 = 18  /**< plus the full 3x3 coupling matrix K. Recommended when torquers run during sampling. */
} magcal_model_t;

/** Flags in magcal_result_t.flags (informational, several may be set). */
#define MAGCAL_FLAG_CONVERGED 0x01u      /**< the estimate meets the convergence thresholds after this step. */
#define MAGCAL_FLAG_STEP_SHORTENED 0x02u /**< the update was shortened to stay inside the plausibility bounds. */
#define MAGCAL_FLAG_COV_REPAIRED 0x04u   /**< the covariance was repaired (its factorisation failed). */
#define MAGCAL_FLAG_CAL_VALID 0x08u      /**< b_cal_nT and residual_nT hold values for this sample. */
#define MAGCAL_FLAG_SEU_RECOVERED 0x10u  /**< a corrupted internal state was detected before this sample and recovered (see magcal_check). */
#define MAGCAL_FLAG_COV_INFLATED 0x20u   /**< divergence_rejects consecutive outliers: the covariance was inflated. */

/**
 * Configuration. Fill with magcal_config_default() and change what differs;
 * magcal_init() validates it and keeps a copy, so the caller's struct may be
 * discarded afterwards. Units are in each field's name.
 */
typedef struct magcal_config {
    magcal_model_t model; /**< 9, 12 or 18 states. Default: the argument of magcal_config_default. */
    uint8_t duty_lag;     /**< 0: the duty given with a sample acted on it; 1: the one given with the previous sample did. Default 0. */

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
    /** Initial one-sigma uncertainty per group. Defaults 5,000 nT, 0.05, 2,000 nT. */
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

    /** 1: check the filter's memory for upsets before every step (checksums
     *  and invariants, see magcal_check); 0: only when magcal_check is called.
     *  Default 1. */
    uint8_t integrity_check;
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
} magcal_sample_t;

/** What magcal_step did with a sample. */
typedef struct magcal_result {
    magcal_status_t status;     /**< same as the return value of magcal_step. */
    uint32_t flags;             /**< MAGCAL_FLAG_* bits. */
    /** Calibrated field with the estimate after this step. Valid (flag
     *  MAGCAL_FLAG_CAL_VALID) when the sample's inputs were valid: status
     *  MAGCAL_OK, MAGCAL_REJ_OUTLIER, MAGCAL_REJ_BOUNDS or MAGCAL_REJ_COVARIANCE. */
    magcal_real_t b_cal_nT[3];
    magcal_real_t residual_nT;  /**< |b_cal| - href after this step (valid if MAGCAL_FLAG_CAL_VALID). */
    magcal_real_t innovation_nT; /**< href - predicted magnitude before the update (0 if not computed). */
    magcal_real_t nis;          /**< innovation^2 / its predicted variance (0 if not computed). */
} magcal_result_t;

/** The current estimate with one-sigma uncertainties (square roots of the covariance diagonal). */
typedef struct magcal_estimate {
    magcal_model_t model;
    magcal_real_t bias_nT[3];
    magcal_real_t bias_sigma_nT[3];
    magcal_real_t D[6];        /**< D11, D22, D33, D12, D13, D23 */
    magcal_real_t D_sigma[6];
    magcal_real_t K_nT[3][3];  /**< row = sensor axis, column = coil; zero where the model has none. */
    magcal_real_t K_sigma_nT[3][3];
    uint8_t converged;         /**< 1 if the convergence thresholds are met. */
} magcal_estimate_t;

/** A calibration to load (from ground or non-volatile memory). */
typedef struct magcal_calibration {
    magcal_real_t bias_nT[3];
    magcal_real_t D[6];
    magcal_real_t K_nT[3][3]; /**< entries the model lacks are not read. */
} magcal_calibration_t;

/** Sample counters since init or reset. */
typedef struct magcal_counters {
    uint32_t samples; /**< calls of magcal_step that reached the sample checks. */
    uint32_t used;    /**< samples that updated the estimate. */
    /** rejected[i] counts status (MAGCAL_REJ_B_NONFINITE - i); see magcal_reject_index(). */
    uint32_t rejected[MAGCAL_REJECT_COUNT];
    uint32_t recoveries;  /**< corrupted states detected and recovered (memory upsets). */
    uint32_t inflations;  /**< covariance inflations after a run of rejections. */
} magcal_counters_t;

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
    struct {
        int64_t max_gap_us;
        magcal_real_t inv_norm;
        magcal_real_t noise_var[3];
        magcal_real_t q[MAGCAL_MAX_STATES];    /* process noise variance per second */
        magcal_real_t p0[MAGCAL_MAX_STATES];   /* initial variances, for reset and repair */
        magcal_real_t conv_var[MAGCAL_MAX_STATES];
        magcal_real_t gamma, wc0, wi;
        uint32_t n;                            /* states of the configured model */
    } k;
    struct {
        magcal_real_t x[MAGCAL_MAX_STATES];
        magcal_real_t P[MAGCAL_MAX_STATES * MAGCAL_MAX_STATES]; /* n x n row-major; only the lower triangle is used */
        magcal_real_t prev_duty[3];
    } e;
    struct {
        magcal_real_t x[MAGCAL_MAX_STATES];
        magcal_real_t var[MAGCAL_MAX_STATES];
    } checkpoint;                              /* last good estimate, every MAGCAL_CHECKPOINT_INTERVAL used samples */
    int64_t t_prev_us;
    uint8_t have_time;
    uint8_t prev_duty_valid;
    uint8_t converged;
    uint8_t have_checkpoint;
    uint32_t reject_run;                       /* consecutive outlier rejections */
    magcal_counters_t counters;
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
 * (the covariance may have grown by the process noise of the elapsed time),
 * and the reason was counted. result may be NULL.
 * @return MAGCAL_OK, MAGCAL_ERR_NULL, MAGCAL_ERR_NOT_INIT,
 *         MAGCAL_ERR_CORRUPT_CONFIG (see magcal_check; nothing was done), or a
 *         MAGCAL_REJ_* code.
 */
magcal_status_t magcal_step(magcal_filter_t *filt, const magcal_sample_t *sample,
                            magcal_result_t *result);

/**
 * The current estimate with one-sigma uncertainties and the converged flag.
 * @return MAGCAL_OK, MAGCAL_ERR_NULL, MAGCAL_ERR_NOT_INIT.
 */
magcal_status_t magcal_get_estimate(const magcal_filter_t *filt, magcal_estimate_t *est);

/**
 * The covariance of the state in physical units (nT, -, nT per duty), n x n
 * row-major into cov (n = model). cov_len is the number of elements available.
 * @return MAGCAL_OK, MAGCAL_ERR_NULL, MAGCAL_ERR_NOT_INIT, MAGCAL_ERR_ARG if cov_len < n * n.
 */
magcal_status_t magcal_get_covariance(const magcal_filter_t *filt, magcal_real_t *cov,
                                      uint32_t cov_len);

/**
 * Sample counters since init or reset.
 * @return MAGCAL_OK, MAGCAL_ERR_NULL, MAGCAL_ERR_NOT_INIT.
 */
magcal_status_t magcal_get_counters(const magcal_filter_t *filt, magcal_counters_t *counters);

/**
 * Apply the current calibration to a raw sample: b_cal = (I + D) b_raw - b - K duty.
 * duty is the duty that acted on this sample (apply the lag yourself); it
 * may be NULL for "no torquer current". b_cal may alias b_raw.
 * @return MAGCAL_OK, MAGCAL_ERR_NULL, MAGCAL_ERR_NOT_INIT, MAGCAL_ERR_ARG if an
 *         input or the result is not finite (b_cal is then left unchanged).
 */
magcal_status_t magcal_apply(const magcal_filter_t *filt, const magcal_real_t b_raw_nT[3],
                             const magcal_real_t duty[3], magcal_real_t b_cal_nT[3]);

/**
 * Replace the estimate by a known calibration with the given one-sigma
 * uncertainties (the covariance becomes diagonal). Counters are kept.
 * @return MAGCAL_OK, MAGCAL_ERR_NULL, MAGCAL_ERR_NOT_INIT, MAGCAL_ERR_LOAD_VALUE,
 *         MAGCAL_ERR_LOAD_SIGMA (the filter is then unchanged).
 */
magcal_status_t magcal_load(magcal_filter_t *filt, const magcal_calibration_t *cal,
                            magcal_real_t bias_sigma_nT, magcal_real_t d_sigma,
                            magcal_real_t k_sigma_nT);

/**
 * Replace the estimate by a known calibration and a full covariance in
 * physical units (n x n row-major, n = model, state order as in the file
 * comment; e.g. from a batch solution). cov must be symmetric positive
 * definite; only its lower triangle is read.
 * @return MAGCAL_OK, MAGCAL_ERR_NULL, MAGCAL_ERR_NOT_INIT, MAGCAL_ERR_ARG if
 *         cov_len < n * n, MAGCAL_ERR_LOAD_VALUE, MAGCAL_ERR_LOAD_SIGMA if cov
 *         is not finite or not positive definite (the filter is then unchanged).
 */
magcal_status_t magcal_load_covariance(magcal_filter_t *filt, const magcal_calibration_t *cal,
                                       const magcal_real_t *cov, uint32_t cov_len);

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
 * repaired from inside: MAGCAL_ERR_CORRUPT_CONFIG.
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
 *         code if cfg is invalid or of another model (MAGCAL_ERR_CFG_MODEL).
 */
magcal_status_t magcal_recover_config(magcal_filter_t *filt, const magcal_config_t *cfg);

/**
 * Bytes magcal_save writes for this filter's model and scalar type.
 * Buffer format (version 1, native byte order and float format): a 16-byte
 * header {"MCAL" magic, u16 version, u8 model, u8 sizeof(magcal_real_t),
 * u16 byte-order mark 0x0102, u16 reserved, u32 payload bytes}, the payload
 * {state x[n], covariance lower triangle row by row (n (n + 1) / 2), in the
 * filter's normalised units, u32 used-sample count}, then the CRC-32 (IEEE
 * 802.3, reflected, of header and payload).
 * @return the size, or 0 if filt is NULL or not initialised.
 */
uint32_t magcal_save_size(const magcal_filter_t *filt);

/**
 * Save what is needed to resume (estimate, covariance) into buf, for
 * non-volatile memory. *written (may be NULL) receives the bytes written.
 * @return MAGCAL_OK, MAGCAL_ERR_NULL, MAGCAL_ERR_NOT_INIT, MAGCAL_ERR_PERSIST_SPACE.
 */
magcal_status_t magcal_save(const magcal_filter_t *filt, uint8_t *buf, uint32_t len, uint32_t *written);

/**
 * Restore an estimate saved by magcal_save into an initialised filter of the
 * same model (e.g. after a reboot: magcal_init, then magcal_restore). Time
 * history is not restored: the next sample starts the clock.
 * @return MAGCAL_OK, MAGCAL_ERR_NULL, MAGCAL_ERR_NOT_INIT, or a
 *         MAGCAL_ERR_PERSIST_* code (the filter is then unchanged).
 */
magcal_status_t magcal_restore(magcal_filter_t *filt, const uint8_t *buf, uint32_t len);

/** Index into magcal_counters_t.rejected of a MAGCAL_REJ_* code, or -1 for any other code. */
int magcal_reject_index(magcal_status_t status);

/** Name of a status code ("MAGCAL_REJ_OUTLIER"), or "MAGCAL_UNKNOWN". Never NULL. */
const char *magcal_status_str(magcal_status_t status);

#ifdef __cplusplus
}
#endif

#endif /* MAGCAL_MAGCAL_H */
