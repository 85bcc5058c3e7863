/* SPDX-License-Identifier: Apache-2.0 */
/**
 * @file magcal_status.h
 * @brief The one status vocabulary of every magcal component (float filter,
 *        fixed-point filter, batch initialiser, IGRF), the result flags, the
 *        model sizes, the sample counters and the per-step bookkeeping both
 *        filters keep. Integer only: it includes no
 *        generated configuration, so the fixed-point library uses it as is.
 *
 * Every function of the library returns a magcal_status_t. MAGCAL_OK (0) is
 * success (for a step: the sample was used). Every other value is negative,
 * in one of these disjoint ranges:
 *
 *   -1 .. -9    call errors (nothing was changed; -4 asks for the configuration again),
 *   -10 .. -39  configuration refused by an init (the name gives the field),
 *   -40 .. -59  sample rejected by a step (the estimate is unchanged but for
 *               a bias moved by the jump handling: MAGCAL_FLAG_BIAS_MOVED),
 *   -60 .. -69  refused calibration in magcal_load,
 *   -70 .. -79  refused buffer in save / restore,
 *   -80 .. -89  batch initialiser (magcal_batch.h),
 *   -90 .. -99  IGRF reference field (magcal_igrf.h).
 *
 * All values lie in [-128, 127], so the enum has the same values where the
 * ABI makes it one byte (AAPCS short enums). magcal_status_str() names every
 * code; the names come from the one list MAGCAL_STATUS_LIST below.
 */
#ifndef MAGCAL_MAGCAL_STATUS_H
#define MAGCAL_MAGCAL_STATUS_H

#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

/**
 * Every status code, X(name, value), with its meaning. The enum and the name
 * table of magcal_status_str() are generated from this list; add a code here
 * and nowhere else.
 */
/* clang-format off */
#define MAGCAL_STATUS_LIST(X) \
    X(MAGCAL_OK, 0)                        /* Success; for a step: the sample updated the estimate. */ \
    /* Call errors. */ \
    X(MAGCAL_ERR_NULL, -1)                 /* A required pointer argument is NULL. */ \
    X(MAGCAL_ERR_NOT_INIT, -2)             /* The object was not initialised by its init function. */ \
    X(MAGCAL_ERR_ARG, -3)                  /* An argument is out of its documented domain (e.g. non-finite input to magcal_apply). */ \
    X(MAGCAL_ERR_CORRUPT_CONFIG, -4)       /* The filter's copy of its configuration failed its checksum (a memory upset): nothing was done. Call the recover_config function with the configuration; the estimate is kept. */ \
    X(MAGCAL_ERR_CORRUPT_STATE, -5)        /* A read-only accessor (get_estimate, get_covariance, apply, save) found the estimate or the derived constants failing their checksum (a memory upset): nothing was returned or written. The step, check, or reset function recovers the estimate. */ \
    /* Configuration errors (init). Each names the field that is wrong. */ \
    X(MAGCAL_ERR_CFG_MODEL, -10)           /* model is not 9, 12 or 18, or larger than the states compiled in. */ \
    X(MAGCAL_ERR_CFG_LAG, -11)             /* duty_lag is not 0, 1 or MAGCAL_LAG_AUTO (2; MAGCAL_Q31_LAG_AUTO in the fixed-point filter). */ \
    X(MAGCAL_ERR_CFG_FIELD_NORM, -12)      /* field_norm_nT not finite or outside [1000, 200000]. */ \
    X(MAGCAL_ERR_CFG_SENSOR_NOISE, -13)    /* a sensor_noise_nT entry not finite or outside (0, 10000], or in float32 below 4e-6 field_norm_nT (0.2 nT at 50,000 nT: below it the covariance loses positive definiteness). */ \
    X(MAGCAL_ERR_CFG_REF_SIGMA, -14)       /* ref_sigma_nT not finite or outside [0, 10000], or ref_sigma_rel outside [0, 0.1]. */ \
    X(MAGCAL_ERR_CFG_PROCESS_NOISE, -15)   /* a random walk not finite or outside [0, 1e4] nT/sqrt(s) (bias, K) or [0, 1] 1/sqrt(s) (D). */ \
    X(MAGCAL_ERR_CFG_GATE, -16)            /* gate_nis not finite or below 1. */ \
    X(MAGCAL_ERR_CFG_UKF, -17)             /* ukf_alpha, ukf_beta, ukf_kappa give a negative weight (with 3 dimensions, or n for MAGCAL_UKF_STATE) or are not finite, or ukf_transform is not 0 or 1. */ \
    X(MAGCAL_ERR_CFG_INITIAL_SIGMA, -18)   /* an initial sigma not finite or outside [1e-3, 1e7] nT (bias, K) or [1e-9, 10] (D). */ \
    X(MAGCAL_ERR_CFG_INITIAL_STATE, -19)   /* the initial estimate (the entries the model uses) is not finite or outside the plausibility bounds. */ \
    X(MAGCAL_ERR_CFG_BOUNDS, -20)          /* plausibility bounds not finite or inconsistent: need max_bias_nT > 0, max_k_nT > 0, 0 < eig_min < 1 < eig_max. */ \
    X(MAGCAL_ERR_CFG_SENSOR_RANGE, -21)    /* sensor_range_nT not finite or not positive. */ \
    X(MAGCAL_ERR_CFG_HREF_RANGE, -22)      /* href_min_nT/href_max_nT not finite, min <= 0 or min >= max. */ \
    X(MAGCAL_ERR_CFG_TIME, -23)            /* max_gap_s not finite, not positive or above 1e9 s (31 years). */ \
    X(MAGCAL_ERR_CFG_CONVERGENCE, -24)     /* a convergence threshold not finite or outside the initial-sigma ranges. */ \
    X(MAGCAL_ERR_CFG_DIVERGENCE, -25)      /* divergence_rejects is 0, or divergence_inflation not finite or below 1. */ \
    X(MAGCAL_ERR_CFG_ADAPT_JUMP, -26)      /* jump_threshold not finite or below 1, or jump_window above 100000. */ \
    X(MAGCAL_ERR_CFG_ADAPT_SPIKE, -27)     /* spike_threshold not finite, negative, or in (0, 2); or stuck_run 1 or above 100000. */ \
    X(MAGCAL_ERR_CFG_ADAPT_NOISE, -28)     /* noise_window above 100000, or noise_scale_min/max not finite or not 0 < min <= 1 <= max <= 100. */ \
    X(MAGCAL_ERR_CFG_ADAPT_DRIFT, -29)     /* drift_window above 1000000 (fixed point: not 0 and outside [16, 65536]), or drift_rw_max not finite or outside [1, 1e4]. */ \
    X(MAGCAL_ERR_CFG_ADAPT_FIT, -30)       /* fit_window 0 or above 1000000, fit_lag_llr not finite or below 1, or fit_autocorr outside (0, 1]. */ \
    X(MAGCAL_ERR_CFG_TERMS, -31)           /* a field of aux (magcal_terms_config_t) is bad: unknown term bits, more term states than compiled in (model + 3 per term > MAGCAL_MAX_STATES, or any term in a build with MAGCAL_MAX_TERM_STATES_COMPILED 0), or a value not finite or outside its documented range. */ \
    /* Sample rejections (step). The estimate x is unchanged, but for the bias when the result has MAGCAL_FLAG_BIAS_MOVED. */ \
    X(MAGCAL_REJ_B_NONFINITE, -40)         /* a raw field component is NaN or infinite. */ \
    X(MAGCAL_REJ_B_RANGE, -41)             /* a raw field component beyond +/- sensor_range_nT (saturated). */ \
    X(MAGCAL_REJ_DUTY_NONFINITE, -42)      /* a duty used by the model is NaN or infinite. */ \
    X(MAGCAL_REJ_DUTY_RANGE, -43)          /* a duty used by the model is outside [-1, 1]. */ \
    X(MAGCAL_REJ_HREF_NONFINITE, -44)      /* the reference magnitude is NaN or infinite. */ \
    X(MAGCAL_REJ_HREF_RANGE, -45)          /* the reference magnitude is outside [href_min_nT, href_max_nT] (default 10,000-100,000). */ \
    X(MAGCAL_REJ_HREF_SIGMA, -46)          /* the per-sample reference sigma is negative, NaN or infinite. */ \
    X(MAGCAL_REJ_TIME_NOT_INCREASING, -47) /* t_us is not after the previous sample's; the time origin moves to this sample. */ \
    X(MAGCAL_REJ_TIME_JUMP, -48)           /* t_us is more than max_gap_s after the previous sample; the covariance grows by max_gap_s of process noise and the time origin moves to this sample. */ \
    X(MAGCAL_REJ_NO_DUTY_HISTORY, -49)     /* models 12/18 with duty_lag = 1: the previous sample gave no valid duty. */ \
    X(MAGCAL_REJ_OUTLIER, -50)             /* normalised innovation squared above gate_nis. */ \
    X(MAGCAL_REJ_BOUNDS, -51)              /* the update would leave the plausibility bounds, even shortened. */ \
    X(MAGCAL_REJ_COVARIANCE, -52)          /* the covariance failed to factorise; it was repaired (see the result flags) and the sample skipped. */ \
    X(MAGCAL_REJ_NUMERIC, -53)             /* a non-finite or degenerate intermediate (e.g. corrected field of zero length); the estimate is unchanged (as for every rejection after the input checks, the covariance has grown by the process noise of the elapsed time). */ \
    X(MAGCAL_REJ_SPIKE, -54)               /* the reading is out of family with the three before it (its third difference, the torquer term removed, beyond spike_threshold times its running RMS): a spike; the estimate is unchanged. */ \
    X(MAGCAL_REJ_B_NEAR_ZERO, -55)         /* the raw field magnitude is below 1e-3 times href_min_nT (10 nT by default): a stuck-at-zero or disconnected sensor, not a field. */ \
    X(MAGCAL_REJ_STUCK, -56)               /* a run of identical raw readings: the sensor is stuck (stuck_run readings in a row exactly equal, this one included; the run's first stuck_run - 1 readings were used); the estimate is unchanged. */ \
    X(MAGCAL_REJ_AUX_MISSING, -57)         /* an enabled term's input (temp_C, aux[j]) is NaN and no valid value of it is at most aux.hold_s old. */ \
    X(MAGCAL_REJ_AUX_RANGE, -58)           /* an enabled term's input is infinite or outside its range (aux.temp_min_C..temp_max_C, |aux[j]| <= aux.aux_max[j]). */ \
    X(MAGCAL_REJ_ATTITUDE, -59)            /* an attitude given to magcal_step_att is unusable: quaternion not finite or its norm not within 1e-3 of 1, a per-axis sigma negative, NaN or above 0.1 rad, or the reference vector not finite or its magnitude outside [href_min_nT, href_max_nT]. */ \
    /* magcal_load errors. */ \
    X(MAGCAL_ERR_LOAD_VALUE, -60)          /* a calibration value the model uses is not finite or outside the plausibility bounds. */ \
    X(MAGCAL_ERR_LOAD_SIGMA, -61)          /* a sigma (or the square root of a covariance diagonal entry) outside the initial-sigma ranges, or a covariance not positive definite. */ \
    /* save / restore errors (the filter is unchanged). */ \
    X(MAGCAL_ERR_PERSIST_SPACE, -70)       /* save: the buffer is smaller than the save_size function gives. */ \
    X(MAGCAL_ERR_PERSIST_TRUNCATED, -71)   /* restore: the buffer is shorter than its header says. */ \
    X(MAGCAL_ERR_PERSIST_FORMAT, -72)      /* restore: not a magcal buffer, or written with another scalar type (float32, float64, q31) or byte order. */ \
    X(MAGCAL_ERR_PERSIST_VERSION, -73)     /* restore: format version not supported. */ \
    X(MAGCAL_ERR_PERSIST_MODEL, -74)       /* restore: written by a filter with another model. */ \
    X(MAGCAL_ERR_PERSIST_CRC, -75)         /* restore: CRC-32 mismatch (corrupted). */ \
    X(MAGCAL_ERR_PERSIST_VALUE, -76)       /* restore: intact but its estimate is implausible, a variance outside its range, or its covariance not positive definite. */ \
    X(MAGCAL_ERR_PERSIST_CONFIG, -77)      /* restore: written by a filter configured otherwise (another field normalisation, duty lag, or another value of a configuration field that changes the meaning of the saved numbers). */ \
    /* Batch initialiser (magcal_batch.h). */ \
    X(MAGCAL_BATCH_ERR_TOO_FEW, -80)       /* fewer samples than opts.min_samples (or than parameters). */ \
    X(MAGCAL_BATCH_ERR_ROTATION, -81)      /* b or D not determined: too little rotation or field change. */ \
    X(MAGCAL_BATCH_ERR_TORQUER, -82)       /* K not determined and not dropped (magcal_batch_options_t.drop_idle_k = 0): torquers constant, off, or varied with the field. */ \
    X(MAGCAL_BATCH_ERR_NONPHYSICAL, -83)   /* the solution has 1 + s_i <= 0 or leaves the plausibility bounds. */ \
    X(MAGCAL_BATCH_ERR_NUMERIC, -84)       /* a factorisation failed or a value is not finite. */ \
    X(MAGCAL_BATCH_ERR_NOT_SOLVED, -85)    /* no successful solve yet (magcal_batch_load). */ \
    /* IGRF reference field (magcal_igrf.h); a NULL pointer is MAGCAL_ERR_NULL. */ \
    X(MAGCAL_IGRF_ERR_NONFINITE, -90)      /* an input is NaN or infinite. */ \
    X(MAGCAL_IGRF_ERR_TIME, -91)           /* year outside MAGCAL_IGRF_YEAR_MIN..MAGCAL_IGRF_YEAR_MAX; for magcal_igrf_decimal_year, an invalid calendar field. */ \
    X(MAGCAL_IGRF_ERR_LATITUDE, -92)       /* latitude outside [-90, 90] deg, or colatitude outside [0, 180] deg. */ \
    X(MAGCAL_IGRF_ERR_RADIUS, -93)         /* geocentric radius outside [MAGCAL_IGRF_MIN_RADIUS_KM, MAGCAL_IGRF_MAX_RADIUS_KM] (ECEF: |pos| too), or geodetic height below MAGCAL_IGRF_MIN_HEIGHT_KM or giving a radius beyond the maximum. */ \
    X(MAGCAL_IGRF_ERR_DEGREE, -94)         /* degree not in 1..MAGCAL_IGRF_MAX_DEGREE. */
/* clang-format on */

/** Status codes: the values of MAGCAL_STATUS_LIST, plus the two IGRF names
 *  kept for existing users (MAGCAL_IGRF_OK is MAGCAL_OK, MAGCAL_IGRF_ERR_NULL
 *  is MAGCAL_ERR_NULL). */
typedef enum magcal_status {
#define MAGCAL_STATUS_ENUMERATOR_(name, value) name = (value),
    MAGCAL_STATUS_LIST(MAGCAL_STATUS_ENUMERATOR_)
#undef MAGCAL_STATUS_ENUMERATOR_
        MAGCAL_IGRF_OK = MAGCAL_OK,
    MAGCAL_IGRF_ERR_NULL = MAGCAL_ERR_NULL
} magcal_status_t;

/** The last sample-rejection code: rejections are MAGCAL_REJ_B_NONFINITE
 *  down to this one, contiguous (add a new one after it and move this). */
#define MAGCAL_REJ_LAST MAGCAL_REJ_ATTITUDE
/** Number of sample-rejection reasons (size of magcal_counters_t.rejected). */
#define MAGCAL_REJECT_COUNT 20

/** Flags in the result of a step (informational, several may be set). */
#define MAGCAL_FLAG_CONVERGED 0x01u      /**< the estimate meets the convergence thresholds after this step. */
#define MAGCAL_FLAG_STEP_SHORTENED 0x02u /**< the update was shortened or held at a bound to stay plausible. */
#define MAGCAL_FLAG_COV_REPAIRED 0x04u   /**< the covariance was repaired (its factorisation failed). */
#define MAGCAL_FLAG_CAL_VALID 0x08u      /**< the calibrated field and residual hold values for this sample. */
#define MAGCAL_FLAG_SEU_RECOVERED                                                                                      \
    0x10u /**< a corrupted internal state was detected before this sample and recovered (see the check function). */
#define MAGCAL_FLAG_COV_INFLATED 0x20u /**< divergence_rejects consecutive outliers: the covariance was inflated. */
#define MAGCAL_FLAG_BIAS_JUMP                                                                                          \
    0x40u /**< a bias jump was detected (reading step or jump test): the bias covariance was opened. */
#define MAGCAL_FLAG_MODEL_MISMATCH                                                                                     \
    0x80u /**< the innovations show that the model does not fit (magcal_adapt_info_t.mismatch says why); convergence is not claimed. */
#define MAGCAL_FLAG_LAG_SWITCHED                                                                                       \
    0x100u /**< duty_lag MAGCAL_LAG_AUTO: the other lag explains the data better and is now used. */
#define MAGCAL_FLAG_VECTOR                                                                                             \
    0x200u /**< the step made a vector update (an attitude was given and MAGCAL_TERM_MISALIGN is on); residual_vec_nT holds its residual. */
#define MAGCAL_FLAG_BIAS_MOVED                                                                                         \
    0x400u /**< float filter: the bias estimate was moved by the jump handling (a jump test or a reading step moved it, or a tentative reading step was undone), whatever the status; on a rejection the bias is then the only part of the estimate that changed. The fixed-point filter never moves the bias this way (it opens the covariance only). */

/** Every flag, for magcal_flag_str() and its test; add a flag here too. */
#define MAGCAL_FLAG_LIST(X)                                                                                            \
    X(MAGCAL_FLAG_CONVERGED)                                                                                           \
    X(MAGCAL_FLAG_STEP_SHORTENED)                                                                                      \
    X(MAGCAL_FLAG_COV_REPAIRED)                                                                                        \
    X(MAGCAL_FLAG_CAL_VALID)                                                                                           \
    X(MAGCAL_FLAG_SEU_RECOVERED)                                                                                       \
    X(MAGCAL_FLAG_COV_INFLATED)                                                                                        \
    X(MAGCAL_FLAG_BIAS_JUMP)                                                                                           \
    X(MAGCAL_FLAG_MODEL_MISMATCH)                                                                                      \
    X(MAGCAL_FLAG_LAG_SWITCHED)                                                                                        \
    X(MAGCAL_FLAG_VECTOR)                                                                                              \
    X(MAGCAL_FLAG_BIAS_MOVED)

/** Measurement model: the number of states. */
typedef enum magcal_model {
    MAGCAL_MODEL_9 = 9,   /**< bias and symmetric D. Use when the torquers are off while sampling. */
    MAGCAL_MODEL_12 = 12, /**< plus one coupling gain per coil on its own axis. */
    MAGCAL_MODEL_18 = 18  /**< plus the full 3x3 coupling matrix K. Recommended when torquers run during sampling. */
} magcal_model_t;

/** Sample counters since init or reset (float and fixed-point filters). */
typedef struct magcal_counters {
    uint32_t samples; /**< calls of the step that reached the sample checks. */
    uint32_t used;    /**< samples that updated the estimate. */
    /** rejected[i] counts status (MAGCAL_REJ_B_NONFINITE - i); see magcal_reject_index(). */
    uint32_t rejected[MAGCAL_REJECT_COUNT];
    uint32_t recoveries; /**< corrupted states detected and recovered (memory upsets). */
    uint32_t inflations; /**< covariance inflations after a run of rejections. */
} magcal_counters_t;

/** Version of the saved-buffer format (magcal_save, magcal_q31_save) that
 *  magcal_restore and magcal_q31_restore accept; a buffer of another version
 *  is refused with MAGCAL_ERR_PERSIST_VERSION. Version 2 added the meaning
 *  block (field normalisation, duty lag, configuration hash). */
#define MAGCAL_PERSIST_VERSION 2u

/** Used samples between two checkpoints of the estimate (for upset recovery). */
#define MAGCAL_CHECKPOINT_INTERVAL 64u

/**
 * Per-step bookkeeping of a filter (float and fixed point alike): part of
 * the filter objects, members private. src/magcal_model.c keeps it.
 */
typedef struct magcal_track {
    int64_t t_prev_us;       /* time origin: the previous sample's time */
    uint32_t reject_run;     /* consecutive outlier rejections */
    uint8_t have_time;       /* a time origin exists */
    uint8_t prev_duty_valid; /* the previous sample gave a valid duty (lag 1) */
    uint8_t converged;       /* the convergence thresholds are met */
    uint8_t have_checkpoint; /* a recovery checkpoint was taken */
    magcal_counters_t counters;
} magcal_track_t;

/** Kinds of model term (temperature bias, temperature scale, auxiliary
 *  channels 1 and 2, sensor misalignment); magcal.h names their bits
 *  (MAGCAL_TERM_*). */
#define MAGCAL_TERM_KINDS 5

/**
 * The state layout of a filter (private; src/magcal_model.h keeps it): the
 * base model (9, 12, 18: b, D, K), the state count n (the base model plus 3
 * per enabled term), the enabled term bits, and the index of the first of
 * the 3 states of each term kind (0 where not enabled).
 */
typedef struct magcal_layout {
    uint8_t model;
    uint8_t n;
    uint8_t terms;
    uint8_t first[MAGCAL_TERM_KINDS];
    uint8_t reserved;
} magcal_layout_t;

/** Name of a status code ("MAGCAL_REJ_OUTLIER"), or "MAGCAL_UNKNOWN". Never NULL. */
const char *magcal_status_str(magcal_status_t status);

/** Name of one result flag ("MAGCAL_FLAG_CONVERGED"), or "MAGCAL_FLAG_UNKNOWN"
 *  for any value that is not exactly one of the MAGCAL_FLAG_* bits. Never NULL. */
const char *magcal_flag_str(uint32_t flag);

/** Index into magcal_counters_t.rejected of a MAGCAL_REJ_* code, or -1 for any other code. */
int magcal_reject_index(magcal_status_t status);

#ifdef __cplusplus
}
#endif

#endif /* MAGCAL_MAGCAL_STATUS_H */
