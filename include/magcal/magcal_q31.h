/* SPDX-License-Identifier: Apache-2.0 */
/**
 * @file magcal_q31.h
 * @brief Fixed-point (integer only) build of the calibration filter, for
 *        processors without an FPU. Library magcal_q31; parallel to magcal.h.
 *
 * Same estimator as magcal.h (read its file comment for the model and the
 * state order): an attitude-independent unscented Kalman filter on the
 * scalar measurement |(I + D) B - b - K u| = |H|, models 9, 12 and 18, the
 * same input checks, innovation gate, plausibility bounds with step
 * shortening, covariance repair and divergence inflation, the same
 * magcal_status_t codes (magcal/magcal_status.h), and the same protection:
 * memory-upset checks with checkpoints and recovery (magcal_q31_check,
 * magcal_q31_recover_config), persistence (magcal_q31_save_size,
 * magcal_q31_save, magcal_q31_restore), through the code the float filter
 * uses. Not provided: magcal_load, magcal_get_covariance.
 *
 * Self-checks (as the float filter's, docs/adaptive.md): readings of
 * near-zero magnitude (MAGCAL_REJ_B_NEAR_ZERO) and runs of identical
 * readings (MAGCAL_REJ_STUCK) are refused; a reading out of family with the
 * three before it is a spike (MAGCAL_REJ_SPIKE); a likelihood-ratio test on
 * the normalised innovations finds bias jumps and opens the bias
 * covariance (MAGCAL_FLAG_BIAS_JUMP); the fit statistics (other duty lag,
 * correlation, mean NIS, persistent drift) raise MAGCAL_FLAG_MODEL_MISMATCH
 * and convergence is then not claimed. The filter adapts, as the float
 * filter does: it learns the measurement-noise scale (noise_window), raises
 * the bias random walk while a bias offset persists (drift_window,
 * drift_rw_max) and, with duty_lag MAGCAL_Q31_LAG_AUTO, chooses the duty lag
 * from the two innovation streams. magcal_q31_get_adapt reports all of it.
 *
 * What differs is the arithmetic: int32 values, int64 intermediates, no
 * floating point anywhere (no float or double type, no soft-float helper
 * routine is linked). Every operation saturates on overflow, never wraps.
 * Quantities are fixed-point numbers "Qm": the integer v stands for
 * v / 2^m. docs/fixed-point.md gives the range of every internal quantity
 * and why its format was chosen.
 *
 * ## Square-root form
 *
 * The covariance is never formed. The filter keeps the lower-triangular
 * Cholesky factor of the covariance of the *scaled* state x_i / s0_i (s0_i
 * the initial one-sigma of state i), so every entry of the factor lies in
 * [-1, 1] (Q31) while no variance exceeds its initial value. The
 * measurement depends on the state only through the corrected field
 * y = M x + c (affine in x), so the unscented transform runs in those three
 * dimensions: A = M S0 L~ (S0 the initial sigmas) is a square root of
 * P_y = M P M^T, its 3x3 Cholesky factor gives 7 sigma points (the weights
 * of ukf_alpha, ukf_beta, ukf_kappa with 3 dimensions) and the cross
 * covariance is P M^T P_y^-1 P_yz; the innovation is taken about |y(x)|,
 * as in the float filter. The measurement update is a rank-1
 * Cholesky downdate; process noise is added exactly, by rank-1 updates, but
 * only once MAGCAL_Q31_PROCESS_PERIOD_US of elapsed time has accumulated
 * (and on a time jump): it costs as much as four steps, and with the
 * default random walks 300 s of it is below 1 % of a converged variance.
 * A downdate that would lose positive definiteness is a factorisation
 * failure (MAGCAL_REJ_COVARIANCE, the factor is repaired to its diagonal).
 * docs/fixed-point.md explains the choices and gives the measured
 * agreement with float32 and the cost.
 *
 * ## Inputs, as a magnetometer delivers them
 *
 *   - raw field: counts (int32), times cfg.lsb_nT_q16 nT per count;
 *   - duties: Q15 in an int32 (32768 = full duty +1, -32768 = -1);
 *   - |H|: nT in Q8 (uint32, up to 16.7e6 nT); time: microseconds, int64.
 *
 * Out-of-range inputs are rejected with the MAGCAL_REJ_* code of the float
 * filter. Values the fixed-point ranges cannot hold (a corrected field
 * longer than MAGCAL_Q31_MAX_FIELD_NORMALISED times the nominal field, an
 * innovation variance beyond its Q format) give MAGCAL_REJ_NUMERIC: never
 * a wrapped or garbage result.
 *
 *     magcal_q31_config_t cfg;
 *     static magcal_q31_filter_t filt;
 *     magcal_q31_config_default(&cfg, MAGCAL_MODEL_18);
 *     cfg.lsb_nT_q16 = 10u << 16;          // 10 nT per count
 *     cfg.sensor_range_counts = 10000u;     // saturation at +/-100,000 nT
 *     if (magcal_q31_init(&filt, &cfg) != MAGCAL_OK) { ... }
 *     magcal_q31_sample_t s = { t_us, {cx, cy, cz}, {ux, uy, uz}, href_nT << 8 };
 *     magcal_q31_result_t r;
 *     magcal_status_t st = magcal_q31_step(&filt, &s, &r);
 */
#ifndef MAGCAL_MAGCAL_Q31_H
#define MAGCAL_MAGCAL_Q31_H

#include <stdint.h>

#include "magcal/magcal_status.h" /* magcal_status_t, magcal_model_t, magcal_counters_t, MAGCAL_FLAG_* */

#ifdef __cplusplus
extern "C" {
#endif

/** Largest model of the fixed-point filter (sizes magcal_q31_filter_t). */
#define MAGCAL_Q31_MAX_STATES 18

/** Process noise is added when this much time has accumulated (us, 300 s), and on a time jump. */
#define MAGCAL_Q31_PROCESS_PERIOD_US 300000000

/** Corrected fields longer than this many times field_norm_nT are beyond the Q28 range: MAGCAL_REJ_NUMERIC. */
#define MAGCAL_Q31_MAX_FIELD_NORMALISED 7

/** Full duty (+1) in Q15. */
#define MAGCAL_Q31_DUTY_ONE 32768

/** duty_lag value: the filter finds the lag itself (0 or 1) from the
 *  log-likelihood ratio of the two innovation streams (the value of
 *  magcal_adapt.h's MAGCAL_LAG_AUTO). It starts with lag 0. */
#define MAGCAL_Q31_LAG_AUTO 2u

/**
 * Configuration: integers only. Units and Q formats are in the names
 * (_q16: value * 2^16, _q30: value * 2^30; _u: micro-units, _p: pico-units).
 * magcal_q31_init validates it (limits in brackets; a field outside them
 * gives the MAGCAL_ERR_CFG_* code of the float filter) and keeps a copy.
 */
typedef struct magcal_q31_config {
    magcal_model_t model; /**< 9, 12 or 18. */
    uint8_t duty_lag;     /**< 0, 1 or MAGCAL_Q31_LAG_AUTO, as in magcal_config_t. Default 0. */
    uint32_t
        lsb_nT_q16; /**< nT per count, Q16 [1 (1.5e-5 nT) .. 1000 nT]. Default 1 nT (with the default range: +/-100,000 nT). */
    uint32_t field_norm_nT;      /**< normalising field [1000, 200000]. Default 50,000. */
    uint32_t sensor_noise_nT[3]; /**< one sigma per axis [1, 10000]. Default 100. */
    uint32_t ref_sigma_nT;       /**< reference error [0, 10000]. Default 100. */
    uint32_t ref_sigma_rel_q31;  /**< reference error relative to |H|, Q31 [0, 0.1]. Default 0. */
    uint32_t bias_rw_unT_sqrt_s; /**< bias random walk, 1e-6 nT per sqrt(s). Default 10,000 (0.01). */
    uint32_t d_rw_p_sqrt_s;      /**< D random walk, 1e-12 per sqrt(s). Default 100,000 (1e-7). */
    uint32_t k_rw_unT_sqrt_s;    /**< K random walk, 1e-6 nT per sqrt(s). Default 10,000 (0.01). */
    uint32_t gate_nis_q16;       /**< gate on the NIS, Q16 [1, 10000]. Default 25. */
    int32_t ukf_alpha_q16;       /**< (0, 2]. Default 1. */
    int32_t ukf_beta_q16;        /**< [0, 16]. Default 2. */
    int32_t
        ukf_kappa_q16; /**< [-2, 64]; the weights (of 3 dimensions, see Square-root form) must be non-negative. Default 0. */
    int32_t init_bias_nT[3];     /**< initial estimate. Default 0. */
    int32_t init_D_q30[6];       /**< D11 D22 D33 D12 D13 D23, Q30. Default 0. */
    int32_t init_K_nT[3][3];     /**< nT per full duty; entries a model lacks are not read. */
    uint32_t init_bias_sigma_nT; /**< [1, field_norm). Default 5,000. */
    uint32_t init_d_sigma_q30;   /**< (0, 1), Q30. Default 0.05. */
    uint32_t init_k_sigma_nT;    /**< [1, field_norm). Default 2,000. */
    uint32_t max_bias_nT;        /**< |b_i| bound [1, 4 field_norm]. Default 20,000. */
    uint32_t
        eig_min_q30; /**< eigenvalues of I + D inside (eig_min, eig_max): 0 < min < 1 < max < 4, Q30. Default 0.5, 2. */
    uint32_t eig_max_q30;
    uint32_t max_k_nT; /**< |K_ij| bound [1, 4 field_norm]. Default 20,000. */
    uint32_t
        sensor_range_counts; /**< |count| beyond this is saturated (MAGCAL_REJ_B_RANGE); range * lsb <= 2 field_norm. Default 100,000. */
    uint32_t href_min_nT; /**< valid |H| (0 < min < max <= 4 field_norm). Defaults 10,000, 100,000. */
    uint32_t href_max_nT;
    uint32_t max_gap_s;          /**< a longer gap is a time jump [1, 1e6]. Default 86,400. */
    uint32_t conv_bias_sigma_nT; /**< convergence thresholds (> 0). Defaults 50, 0.002 (Q30), 100, 50. */
    uint32_t conv_d_sigma_q30;
    uint32_t conv_k_sigma_nT;
    uint32_t conv_min_used;
    uint32_t divergence_rejects;   /**< > 0. Default 30. */
    uint32_t divergence_inflation; /**< integer factor [1, 10000]. Default 100. */
    /* Self-checks and adaptation (docs/adaptive.md, "Fixed point"). Errors:
     * MAGCAL_ERR_CFG_ADAPT_SPIKE, _JUMP, _NOISE, _DRIFT, _FIT. */
    uint32_t
        spike_threshold_q16; /**< reading (spike) test: c of |d3|^2 > c^2 max(mean d3^2, 20 sigma^2), Q16, 0 = off, else [2, 16]. Default 5. */
    uint32_t
        stuck_run; /**< this many identical raw readings in a row and later ones are MAGCAL_REJ_STUCK; 0 = off, else [2, 100000]. Default 10. */
    uint32_t
        jump_window; /**< bias-jump test: window of the likelihood ratio (forgetting 1 - 1/w), samples; 0 = off, else [4, 256]. Default 30. */
    uint32_t jump_threshold_q16; /**< the ratio T = g^T A^-1 g above this is a jump, Q16 [1, 10000]. Default 40. */
    uint32_t fit_window; /**< model-fit statistics: window (forgetting 1 - 1/w), samples [1, 100000]. Default 500. */
    uint32_t
        fit_autocorr_q16; /**< lag-one correlation of the normalised innovations above this: MAGCAL_Q31_MISFIT_CORRELATED, Q16 (0, 1]. Default 0.5. */
    uint32_t
        fit_nis_q16; /**< mean normalised innovation squared (each clipped at 9) above this: MAGCAL_Q31_MISFIT_NOISE, Q16; 0 = off, else (1, 9). Default 3. */
    uint32_t
        fit_lag_llr_q16; /**< log-likelihood ratio of the other duty lag above this: MAGCAL_Q31_MISFIT_LAG (with MAGCAL_Q31_LAG_AUTO: the lag switches, MAGCAL_FLAG_LAG_SWITCHED), Q16 [1, 10000]. Default 25. */
    /** Noise scale f: averaging window in innovations, 0 = off (f stays 1),
     *  else [1, 100000]. Default 300. f multiplies the predicted measurement
     *  sigma (R and the spike test's noise floor by f^2); it follows
     *  E min(|nu| / sigma_z, 3) = 0.7971, each step weighted by R / Pzz, and
     *  the covariance is scaled by the change of f^2 when it exceeds 2 %. */
    uint32_t noise_window;
    uint32_t noise_scale_min_q16; /**< lower limit of f, Q16 (0, 1] (1 .. 65536). Default 0.5 (32768). */
    uint32_t
        noise_scale_max_q16; /**< upper limit of f, Q16 [1, 100] (65536 .. 6553600); f at this limit is MAGCAL_Q31_MISFIT_NOISE. Default 10 (655360). */
    /** Drift: window of the drift test (forgetting 1 - 1/w; the jump test's
     *  likelihood ratio T of a bias offset over the longer window),
     *  innovations; 0 = off (no drift test, no MAGCAL_Q31_MISFIT_DRIFT), else
     *  [16, 65536] (the float filter allows 1e6: longer means lose their Q24
     *  resolution). Default 1800. Once converged: T > 10 multiplies the bias
     *  random-walk variance by 1 + 1/600 per innovation, T < 3 divides it by
     *  1 + 1/6000, within [1, drift_rw_max^2]. */
    uint32_t drift_window;
    uint32_t
        drift_rw_max; /**< largest factor on bias_rw_unT_sqrt_s, integer [1, 10000]; 1 = report only (MAGCAL_Q31_MISFIT_DRIFT, no adaptation). Default 100. */
    /** 1: check the filter's memory for upsets before every step (as
     *  magcal_config_t.integrity_check; see magcal_q31_check); 0: only when
     *  magcal_q31_check is called. Default 1. */
    uint8_t integrity_check;
} magcal_q31_config_t;

/** One sample in sensor units. */
typedef struct magcal_q31_sample {
    int64_t t_us;        /**< microseconds, monotonic clock. */
    int32_t b_counts[3]; /**< raw reading, counts. */
    int32_t duty_q15[3]; /**< commanded duty, Q15, [-32768, 32768]. Ignored by model 9. */
    uint32_t href_nT_q8; /**< |H| in nT, Q8 (1/256 nT; an integer nT is href << 8). */
} magcal_q31_sample_t;

/** What magcal_q31_step did (fields as in magcal_result_t, nT in Q8, NIS in Q16). */
typedef struct magcal_q31_result {
    magcal_status_t status;
    uint32_t flags;           /**< MAGCAL_FLAG_* */
    int32_t b_cal_nT_q8[3];   /**< calibrated field, nT Q8 (valid with MAGCAL_FLAG_CAL_VALID). */
    int32_t residual_nT_q8;   /**< |b_cal| - href, nT Q8. */
    int32_t innovation_nT_q8; /**< href - predicted magnitude, nT Q8 (0 if not computed). */
    uint32_t nis_q16;         /**< NIS, Q16, saturated (0 if not computed). */
} magcal_q31_result_t;

/** Estimate with one-sigma uncertainties: nT in Q8 (b, K), D in Q30. */
typedef struct magcal_q31_estimate {
    magcal_model_t model;
    int32_t bias_nT_q8[3];
    int32_t bias_sigma_nT_q8[3];
    int32_t D_q30[6];
    int32_t D_sigma_q30[6];
    int32_t K_nT_q8[3][3];
    int32_t K_sigma_nT_q8[3][3];
    uint8_t converged;
} magcal_q31_estimate_t;

/** The filter: caller-owned, members private. */
typedef struct magcal_q31_filter {
    uint32_t magic;
    /* Protected by checksums (magcal_q31_check): the configuration copy,
     * the constants derived from it, the estimate, the checkpoint. */
    uint32_t sum_cfg[2];
    uint32_t sum_derived[2];
    uint32_t sum_state[2];
    uint32_t sum_checkpoint[2];
    magcal_q31_config_t cfg;
    struct magcal_q31_derived {
        uint32_t n;
        int64_t max_gap_us;
        int64_t lsb_q16;                                 /* nT per count, Q16 */
        int64_t count_gain;                              /* counts -> Q28: lsb_q16 2^32 / N (Q20) */
        int64_t href_gain;                               /* nT Q8 -> Q28: 2^40 / N (Q20) */
        int32_t s0_q31[MAGCAL_Q31_MAX_STATES];           /* initial sigma, normalised, Q31 */
        int64_t qrate_q62[MAGCAL_Q31_MAX_STATES];        /* scaled random-walk variance per s, Q62 */
        int64_t conv_var_q62[MAGCAL_Q31_MAX_STATES];     /* scaled convergence variance, Q62 */
        int64_t noise_var_q48[3];                        /* normalised sensor variance, Q48 */
        int64_t ref_var_q48;                             /* normalised reference variance, Q48 */
        int32_t wi_q31, wigamma_q31, wc0_q16, gamma_q16; /* unscented weights of 3 dimensions */
        int32_t max_b_q28, max_k_q28, eig_min_q28, eig_max_q28;
        uint64_t gate_q48;
        uint64_t near_zero_q56;  /* (1e-3 href_min)^2, normalised, Q56: smaller |B|^2 is MAGCAL_REJ_B_NEAR_ZERO */
        uint64_t d3_floor_q48;   /* 20 sum sigma_i^2: the third difference of white noise */
        uint32_t spike_c2_q16;   /* spike_threshold^2 */
        int32_t jump_lambda_q31; /* 1 - 1 / jump_window */
        int32_t fit_lambda_q31;  /* 1 - 1 / fit_window */
        uint32_t jump_threshold_q16;
        int32_t drift_inv_w_q31;   /* 1 / drift_window */
        uint32_t drift_rate_den_s; /* averaging time of the reported drift rate: two drift windows (s) */
        int64_t bias_q_max_q24;    /* drift_rw_max^2, Q24 */
        uint32_t noise_inv_w_m;    /* 1 / noise_window as mantissa and shift (src/magcal_q31_math.h) */
        int32_t noise_inv_w_e;
    } k;
    int32_t x_q28[MAGCAL_Q31_MAX_STATES];                         /* normalised state, Q28 */
    int32_t L_q31[MAGCAL_Q31_MAX_STATES * MAGCAL_Q31_MAX_STATES]; /* scaled Cholesky factor, lower, row-major */
    uint64_t var_q58[MAGCAL_Q31_MAX_STATES];                      /* diagonal of the scaled covariance, Q58 */
    int32_t prev_duty_q15[3];
    struct magcal_q31_checkpoint {
        int32_t x_q28[MAGCAL_Q31_MAX_STATES];
        uint64_t var_q58[MAGCAL_Q31_MAX_STATES];
    } checkpoint;      /* last good estimate, every MAGCAL_CHECKPOINT_INTERVAL used samples */
    int64_t pn_acc_us; /* elapsed time whose process noise is not yet added */
    /* Self-checks (sealed with the estimate; no padding: summed as bytes). */
    struct magcal_q31_adapt {
        int64_t hist_dt_us;       /* spacing of the readings in hist */
        int64_t d3_ms_q48;        /* running mean square of the third difference, normalised, Q48 */
        int64_t last_jump_t_us;   /* time of the last detected jump (0: none) */
        int64_t fit_ac_q24;       /* running sum of x_k x_k-1 (x = nu / sigma_z clipped at 3) */
        int64_t fit_var_q24;      /* running sum of x_k^2 */
        int64_t fit_w_q24;        /* running sum of the weights */
        int64_t lag_llr_q24;      /* running log-likelihood ratio, the other duty lag against this one */
        int64_t bias_q_scale_q24; /* factor on the bias random-walk variance, Q24 [1, drift_rw_max^2] */
        int64_t rate_dt_us;       /* the spacing the two drift-rate ratios below are for */
        int32_t hist_q28[3][3];   /* raw readings (normalised), newest first */
        int32_t hist_u_q15[3][3]; /* the duties that acted on them */
        int32_t spike_dev_q28[3]; /* deviation of the last rejected reading */
        int32_t last_jump_q28[3]; /* size of the last detected jump (normalised) */
        int32_t jump_A_q16[6];    /* bias-jump test: sum w e e^T (11 22 33 12 13 23) */
        int32_t jump_g_q16[3];    /*                 -sum w e x (x = nu / sigma_z clipped at 4) */
        int32_t stuck_counts[3];  /* the raw reading of the present run */
        int32_t fit_prev_q24;     /* previous x */
        int32_t drift_A_q24[6];   /* drift test: the jump test's sums as means over a long window */
        int32_t drift_g_q24[3];
        int32_t noise_scale_q24;   /* f, Q24 [noise_scale_min, noise_scale_max] */
        int32_t noise_scale_p_q24; /* the f the covariance was last scaled for */
        int32_t drift_rate_q28[3]; /* running rate of the bias estimate, normalised per hour, Q28 */
        int32_t bias_prev_q28[3];  /* the bias estimate after the previous innovation */
        int32_t rate_alpha_q31;    /* dt / (dt + T) of the drift rate, Q31 */
        int32_t rate_g_q16;        /* 1 h / (dt + T), Q16 */
        uint32_t noise_n;          /* innovations the noise scale has seen (saturates) */
        uint32_t lag;              /* duty lag in use (0 or 1) */
        uint32_t lag_switches;     /* times MAGCAL_Q31_LAG_AUTO changed it */
        uint32_t n_hist;           /* readings in hist (0..3) */
        uint32_t spike_run;        /* 1 after a rejected reading */
        uint32_t stuck_n;          /* length of the run of identical readings */
        uint32_t holdoff;          /* samples before the jump test may fire again */
        uint32_t drift_holdoff;    /* innovations before the drift test starts its window again */
        uint32_t armed;            /* innovations with the state known (converged, or better than the noise) */
        uint32_t jumps;            /* bias jumps detected */
        uint32_t mismatch;         /* MAGCAL_Q31_MISFIT_* after the last step */
        uint32_t flags; /* bit 0: fit_prev valid, bit 1: drift test above its limit, bit 2: bias_prev valid */
    } ad;
    magcal_track_t track; /* time origin, duty history, counters (src/magcal_model.c) */
    /* workspace of one step */
    int32_t ay_q[3]
                [MAGCAL_Q31_MAX_STATES];   /* A = M S0 L~ of the update, block format (src/magcal_q31.c field_factor) */
    int32_t da_q28[MAGCAL_Q31_MAX_STATES]; /* t = A^T S_y^-T (dz+ - dz-) */
    int32_t w_q31[MAGCAL_Q31_MAX_STATES];
    int32_t cand_q28[MAGCAL_Q31_MAX_STATES];
} magcal_q31_filter_t;

/** Causes of MAGCAL_FLAG_MODEL_MISMATCH in the fixed-point filter
 *  (magcal_q31_adapt_info_t.mismatch; the values of magcal_adapt.h's
 *  MAGCAL_MISFIT_LAG, _CORRELATED and _NOISE). */
#define MAGCAL_Q31_MISFIT_LAG                                                                                          \
    0x01u /**< the other duty lag explains the data far better (models 12 and 18): duty_lag is wrong. */
#define MAGCAL_Q31_MISFIT_CORRELATED                                                                                   \
    0x02u /**< lag-one correlation of the normalised innovations above fit_autocorr: an unmodelled variation or a wrong duty lag. */
#define MAGCAL_Q31_MISFIT_NOISE                                                                                        \
    0x04u /**< the noise scale is at noise_scale_max, or the mean normalised innovation squared is above fit_nis: the residual is far above the predicted noise. */
#define MAGCAL_Q31_MISFIT_DRIFT                                                                                        \
    0x08u /**< a persistent bias offset over the drift window (T > 25) with the bias random walk at drift_rw_max: the bias moves faster than the adaptation may follow. */

/** What the self-checks found (magcal_q31_get_adapt). */
typedef struct magcal_q31_adapt_info {
    uint32_t jumps;             /**< bias jumps detected (reading step or jump test). */
    int64_t last_jump_t_us;     /**< time of the last one (0 if none). */
    int32_t last_jump_nT_q8[3]; /**< its estimated size, nT Q8 (saturated). */
    int32_t autocorr_q16; /**< lag-one correlation of the normalised innovations, Q16 (near 0 when the model fits). */
    uint32_t
        mean_nis_q16; /**< mean normalised innovation squared (each clipped at 9), Q16 (near 1 when the model fits). */
    int32_t
        lag_evidence_q16; /**< running log-likelihood ratio of the other duty lag against the one configured, Q16 (> fit_lag_llr: the other explains the data better). */
    uint32_t fit_samples; /**< innovations the fit statistics have seen (they say nothing before 300). */
    uint32_t mismatch;    /**< MAGCAL_Q31_MISFIT_* bits (0: no sign of a misfit). */
    uint32_t noise_scale_q16; /**< learnt factor f on the predicted measurement sigma, Q16 (65536 = as configured). */
    uint32_t
        noise_nT_q8[3]; /**< sensor_noise_nT times f: the noise the data show, nT Q8 (at most 10,000 x 100 nT: fits). */
    uint32_t
        bias_rw_unT_sqrt_s; /**< bias random walk in use: bias_rw_unT_sqrt_s times sqrt of the drift factor (saturated at UINT32_MAX). */
    int32_t bias_drift_nT_h_q8
        [3]; /**< rate of change of the bias estimate averaged over about two drift windows, nT per hour Q8 (saturated). */
    uint32_t lag_switches; /**< times MAGCAL_Q31_LAG_AUTO changed the lag. */
    uint8_t lag;           /**< duty lag in use (0 or 1; with MAGCAL_Q31_LAG_AUTO, the one chosen). */
} magcal_q31_adapt_info_t;

/** Defaults documented in magcal_q31_config_t. @return MAGCAL_OK, MAGCAL_ERR_NULL, MAGCAL_ERR_CFG_MODEL (cfg still filled). */
magcal_status_t magcal_q31_config_default(magcal_q31_config_t *cfg, magcal_model_t model);

/** Validate, copy, start from the initial estimate. @return MAGCAL_OK, MAGCAL_ERR_NULL, a MAGCAL_ERR_CFG_* code. */
magcal_status_t magcal_q31_init(magcal_q31_filter_t *filt, const magcal_q31_config_t *cfg);

/** Restart from the initial estimate; counters and time cleared. @return MAGCAL_OK, MAGCAL_ERR_NULL,
 *  MAGCAL_ERR_NOT_INIT, MAGCAL_ERR_CORRUPT_CONFIG. */
magcal_status_t magcal_q31_reset(magcal_q31_filter_t *filt);

/**
 * Process one sample, as magcal_step. result may be NULL. Inputs: counts
 * (int32), duties Q15, |H| nT Q8 (see magcal_q31_sample_t); internally
 * normalised Q28 (docs/fixed-point.md). Overflow: every intermediate
 * saturates; one that cannot be represented (corrected field >=
 * MAGCAL_Q31_MAX_FIELD_NORMALISED field norms, innovation variance >= 64
 * field norms squared) gives MAGCAL_REJ_NUMERIC with the estimate
 * unchanged; result fields saturate at their Q range.
 * @return MAGCAL_OK, MAGCAL_ERR_NULL, MAGCAL_ERR_NOT_INIT,
 *         MAGCAL_ERR_CORRUPT_CONFIG (see magcal_q31_check; nothing was done),
 *         MAGCAL_ERR_CORRUPT_STATE (integrity_check 0 and the state count
 *         outside its bounds; nothing was done),
 *         or a MAGCAL_REJ_* code: B_RANGE, B_NEAR_ZERO, STUCK, DUTY_RANGE, HREF_RANGE,
 *         TIME_NOT_INCREASING, TIME_JUMP, NO_DUTY_HISTORY, SPIKE, OUTLIER, BOUNDS, COVARIANCE, NUMERIC
 *         (integers have no NaN: the *_NONFINITE codes do not occur).
 */
magcal_status_t magcal_q31_step(magcal_q31_filter_t *filt, const magcal_q31_sample_t *sample,
                                magcal_q31_result_t *result);

/** Current estimate and one-sigma: b, K in nT Q8, D in Q30 (saturated at
 *  +/-8.4e6 nT and +/-2). @return MAGCAL_OK, MAGCAL_ERR_NULL, MAGCAL_ERR_NOT_INIT. */
magcal_status_t magcal_q31_get_estimate(const magcal_q31_filter_t *filt, magcal_q31_estimate_t *est);

/** What the self-checks found and the adaptation learnt (bias jumps, model
 *  fit, noise scale, bias random walk and drift rate, lag). @return MAGCAL_OK,
 *  MAGCAL_ERR_NULL, MAGCAL_ERR_NOT_INIT, MAGCAL_ERR_CORRUPT_* (as
 *  magcal_q31_get_estimate). */
magcal_status_t magcal_q31_get_adapt(const magcal_q31_filter_t *filt, magcal_q31_adapt_info_t *info);

/** Sample counters. @return MAGCAL_OK, MAGCAL_ERR_NULL, MAGCAL_ERR_NOT_INIT. */
magcal_status_t magcal_q31_get_counters(const magcal_q31_filter_t *filt, magcal_counters_t *counters);

/**
 * Calibrate a raw reading: b_cal = (I + D) B - b - K u, nT Q8 (saturated).
 * duty_q15 may be NULL (no torquer current).
 * @return MAGCAL_OK, MAGCAL_ERR_NULL, MAGCAL_ERR_NOT_INIT, MAGCAL_ERR_ARG
 *         (a count beyond sensor_range_counts or a duty beyond +/-1).
 */
magcal_status_t magcal_q31_apply(const magcal_q31_filter_t *filt, const int32_t b_counts[3], const int32_t duty_q15[3],
                                 int32_t b_cal_nT_q8[3]);

/**
 * Check the filter's memory for upsets and recover, as magcal_check does for
 * the float filter (magcal_q31_step does it first when cfg.integrity_check
 * is 1). Checked: Fletcher checksums over the configuration copy, the
 * derived constants and the estimate (state, Cholesky factor, variances,
 * previous duty, the self-check and adaptation state, the time whose
 * process noise is pending), and the invariants (plausible state, positive diagonal of
 * the factor). Recovery: derived constants are recomputed; a corrupted
 * estimate is replaced by the last checkpoint (every
 * MAGCAL_CHECKPOINT_INTERVAL used samples) with its variances inflated 4
 * times (capped at the initial ones; correlations are not kept), or by the
 * configured initial estimate. Each recovery is counted. A corrupted
 * configuration copy gives MAGCAL_ERR_CORRUPT_CONFIG.
 * @param recovered set to 1 if something was recovered, else 0 (may be NULL).
 * @return MAGCAL_OK (intact or recovered), MAGCAL_ERR_NULL, MAGCAL_ERR_NOT_INIT,
 *         MAGCAL_ERR_CORRUPT_CONFIG.
 */
magcal_status_t magcal_q31_check(magcal_q31_filter_t *filt, uint8_t *recovered);

/**
 * Replace a corrupted configuration copy (after MAGCAL_ERR_CORRUPT_CONFIG) by
 * cfg, the configuration the filter was initialised with (same model). The
 * estimate and counters are kept (recoveries is incremented).
 * @return MAGCAL_OK, MAGCAL_ERR_NULL, MAGCAL_ERR_NOT_INIT, a MAGCAL_ERR_CFG_*
 *         code if cfg is invalid or of another model (MAGCAL_ERR_CFG_MODEL).
 */
magcal_status_t magcal_q31_recover_config(magcal_q31_filter_t *filt, const magcal_q31_config_t *cfg);

/**
 * Bytes magcal_q31_save writes for this filter's model: the buffer format of
 * magcal_save_size (16-byte header, payload, CRC-32) with scalar code 0x31
 * (a float filter refuses it, MAGCAL_ERR_PERSIST_FORMAT) and the payload
 * {the adaptation block (7 u32: block version 1, the learnt noise scale
 * and the one the factor was made for (Q24), the innovations the scale has
 * seen, the duty lag in use, the bias random-walk factor (Q24, low and
 * high word)), x_q28[n], the lower triangle of the scaled Cholesky factor
 * row by row (int32, n (n + 1) / 2), the meaning block (field_norm_nT in
 * 1e-3 nT, duty_lag, a hash of model, lag, field_norm_nT and the three
 * initial sigmas, which scale the factor), u32 used-sample count}. The
 * payload without the adaptation block (saved before it existed) is still
 * read by magcal_q31_restore.
 * @return the size, or 0 if filt is NULL or not initialised.
 */
uint32_t magcal_q31_save_size(const magcal_q31_filter_t *filt);

/**
 * Save the estimate and its factor into buf, for non-volatile memory.
 * *written (may be NULL) receives the bytes written.
 * @return MAGCAL_OK, MAGCAL_ERR_NULL, MAGCAL_ERR_NOT_INIT, MAGCAL_ERR_PERSIST_SPACE.
 */
magcal_status_t magcal_q31_save(const magcal_q31_filter_t *filt, uint8_t *buf, uint32_t len, uint32_t *written);

/**
 * Restore an estimate saved by magcal_q31_save into an initialised filter of
 * the same model, with what the adaptation learnt: the noise scale (held
 * within this filter's noise_scale_min/max; 1 if its noise_window is 0),
 * the bias random-walk factor (within drift_rw_max^2; 1 if drift_window is
 * 0) and the duty lag in use. A buffer without the adaptation block (saved
 * before it existed) restores the estimate and the adaptation starts again
 * as configured. Time history is not restored: the next sample starts the
 * clock.
 * @return MAGCAL_OK, MAGCAL_ERR_NULL, MAGCAL_ERR_NOT_INIT, or a
 *         MAGCAL_ERR_PERSIST_* code (the filter is then unchanged):
 *         _TRUNCATED, _FORMAT (also a float filter's buffer), _VERSION,
 *         _MODEL, _CRC, _CONFIG (saved by a filter with another
 *         field_norm_nT, duty_lag or initial sigma), _VALUE (implausible
 *         state, a factor whose diagonal is not positive, or an adaptation
 *         block value no filter writes), _VERSION also for an adaptation
 *         block of another version.
 */
magcal_status_t magcal_q31_restore(magcal_q31_filter_t *filt, const uint8_t *buf, uint32_t len);

#ifdef __cplusplus
}
#endif

#endif /* MAGCAL_MAGCAL_Q31_H */
