/* SPDX-License-Identifier: Apache-2.0 */
/**
 * @file magcal_adapt.h
 * @brief What the float filter learns about its own assumptions: the state
 * of its self-checks (spike test, bias-jump test, model-fit statistics) and
 * of its adaptation (measurement-noise scale, bias random walk, lag), and
 * the report of them (magcal_get_adapt, magcal.h).
 *
 * Included by magcal.h; nothing here is called directly.
 */
#ifndef MAGCAL_ADAPT_H
#define MAGCAL_ADAPT_H

#include <stdint.h>

#include "magcal/magcal_config.h"

#ifdef __cplusplus
extern "C" {
#endif

/** duty_lag value: the filter finds the lag itself (0 or 1), from the
 * likelihood of the two innovation streams (see magcal_config_t). */
#define MAGCAL_LAG_AUTO 2u

/** Causes of MAGCAL_FLAG_MODEL_MISMATCH (magcal_adapt_info_t.mismatch). */
#define MAGCAL_MISFIT_LAG 0x01u /**< the other duty lag explains the data far better. */
#define MAGCAL_MISFIT_CORRELATED                                                                                       \
    0x02u /**< the innovations are strongly correlated in time: an unmodelled variation (temperature, drift beyond its limit, model too small). */
#define MAGCAL_MISFIT_NOISE                                                                                            \
    0x04u /**< the measurement-noise scale is at its upper limit: the residual is far above the predicted noise. */
#define MAGCAL_MISFIT_ATTITUDE                                                                                         \
    0x08u /**< vector updates: the innovation across the field (which the attitude error moves, the sensor noise being learnt along it) is far above its predicted covariance: the attitude sigma is understated. */

/**
 * The self-check and adaptation state inside magcal_filter_t (private:
 * use magcal_get_adapt). Normalised units (fields divided by
 * field_norm_nT) like the rest of the filter.
 */
typedef struct magcal_adapt_state {
    magcal_real_t jump_A[6];    /* bias-jump test: sum of w h h^T / S (symmetric: 11 22 33 12 13 23) */
    magcal_real_t jump_g[3];    /*                 sum of w h nu / S */
    magcal_real_t jump_graw[3]; /*               the same with nu unclipped (size of a detected jump) */
    magcal_real_t drift_A[6];   /* the same over the drift window */
    magcal_real_t drift_g[3];
    magcal_real_t noise_scale;   /* sigma factor on the predicted measurement noise */
    magcal_real_t noise_scale_p; /* the factor the covariance was last scaled for */
    magcal_real_t bias_q_scale;  /* factor on the bias and D random-walk variances */
    magcal_real_t hist[3][3];    /* torquer-corrected readings, newest first */
    magcal_real_t hist_u[3][3];  /* the duties that acted on them */
    magcal_real_t hist_dt;       /* their spacing (s) */
    magcal_real_t pred[3];       /* this sample's extrapolated reading */
    magcal_real_t spike_dev[3];  /* deviation of the last flagged reading */
    magcal_real_t d3_ms;         /* running mean square of the third difference */
    magcal_real_t d2_ms;         /* running mean square of the second difference */
    magcal_real_t lag_llr;       /* running log-likelihood ratio, other lag against this one */
    magcal_real_t fit_ac;        /* running sum of nu_k nu_k-1 (normalised, clipped) */
    magcal_real_t fit_var;       /* running sum of nu_k^2 */
    magcal_real_t fit_prev;      /* previous normalised innovation */
    magcal_real_t drift_rate[3]; /* running rate of the bias estimate (per s) */
    magcal_real_t bias_prev[3];
    magcal_real_t last_jump[3]; /* size of the last detected jump (normalised) */
    magcal_real_t stuck_ref[3]; /* stuck-sensor test: the last raw reading (nT, not normalised: compared bit for bit) */
    magcal_real_t step_open[3]; /* bias variance a tentative step opened per axis (undone if not confirmed) */
    int64_t last_jump_t_us;
    int64_t hist_t[3];        /* times of the readings in hist */
    int64_t t_us;             /* time of the reading under test */
    int64_t late_oldest_t_us; /* time of the oldest reading of a flagged reading's window */
    int64_t late_t_us;        /* time of the last late spike */
    int64_t late_cand_t_us;   /* time of a late spike waiting for the gate's verdict on the next reading */
    uint32_t hist_real;       /* bit i: hist[i] is a reading, not the stand-in of a spike */
    uint32_t late_real;       /* hist_real of a flagged reading's window (bit i + 1: hist[i] at the flag) */
    uint32_t late_spikes;     /* readings found to be spikes at a later reading */
    uint32_t n_hist;          /* readings in hist (0..3) */
    uint32_t spike_run;       /* consecutive flagged readings */
    uint32_t stuck_n;         /* readings equal to stuck_ref in a row (saturates at stuck_run) */
    uint32_t holdoff;         /* samples before the jump test may fire again */
    uint32_t armed;           /* innovations seen with the state known (converged, or better than one measurement) */
    uint32_t noise_n;         /* innovations the noise scale has seen */
    uint32_t jumps;           /* bias jumps detected */
    uint32_t lag;             /* lag in use (0 or 1) */
    uint32_t lag_switches;
    uint32_t mismatch;     /* MAGCAL_MISFIT_* bits after the last step */
    uint32_t step_moved;   /* 1: the tentative step moved the bias (it was plausible) */
    uint32_t flags;        /* bit 1 have fit_prev, bit 2 have bias_prev */
    magcal_real_t att_fit; /* vector updates: running mean of the NIS across the field per dof (src/magcal_vector.c) */
    uint32_t att_n;        /* vector innovations att_fit has seen */
    /* The attitude variance test (src/magcal_vector.c), over the vector
     * updates used since convergence: running means of the across-field
     * excess x, the along-field excess y and the stated attitude share g
     * (all per dof, in units of the configured noise), the co-moment of g
     * and x, g's second moment; the variance factor c and its z score. */
    magcal_real_t att_mx, att_my, att_mg, att_cgx, att_m2g;
    magcal_real_t att_ratio;
    magcal_real_t att_z;
    uint32_t att_seq_n;
} magcal_adapt_state_t;

/** What the filter has learnt about its assumptions (magcal_get_adapt). */
typedef struct magcal_adapt_info {
    uint32_t jumps;         /**< bias jumps detected (spike test steps and jump test). */
    int64_t last_jump_t_us; /**< time of the last one (0 if none). */
    uint32_t
        late_spikes; /**< readings found to be spikes only at a later reading (used when they came: the first readings of a history, or right after a duty change before K is known); found only at the step right after a MAGCAL_REJ_SPIKE (when that step passes the gate), up to 4 samples back. */
    int64_t last_late_spike_t_us;  /**< time of the last one (0 if none). */
    magcal_real_t last_jump_nT[3]; /**< its estimated size (nT; from the jump test, or the reading step). */
    magcal_real_t noise_scale;     /**< factor on the predicted measurement sigma (1 = as configured). */
    magcal_real_t noise_nT[3];     /**< sensor_noise_nT times noise_scale: the noise the data show. */
    magcal_real_t
        bias_rw_nT_sqrt_s; /**< bias random walk in use (bias_rw_nT_sqrt_s of the configuration, raised by the drift adaptation). */
    magcal_real_t bias_drift_nT_h
        [3];     /**< rate of change of the bias estimate, averaged over about two drift windows (nT per hour). */
    uint8_t lag; /**< duty lag in use (0 or 1; with MAGCAL_LAG_AUTO, the one chosen). */
    uint32_t lag_switches; /**< times MAGCAL_LAG_AUTO changed the lag. */
    magcal_real_t
        lag_evidence; /**< running log-likelihood ratio of the other lag against the one in use (> fit_lag_llr: the other explains the data better). */
    magcal_real_t autocorr; /**< lag-one correlation of the normalised innovations (near 0 when the model fits). */
    magcal_real_t
        attitude_fit; /**< vector updates: running mean NIS per dof across the field (about 1 when the attitude sigma is right; 0 before any). */
    magcal_real_t
        attitude_var_ratio; /**< vector updates since convergence: the attitude-error variance the data show over the stated one (about 1 when the attitude sigma is right, 25 when it is understated 5x; 0 before any; docs/attitude.md). */
    magcal_real_t
        attitude_var_z; /**< (attitude_var_ratio - 1) in units of its standard error (one-sided test against 1). */
    uint32_t mismatch; /**< MAGCAL_MISFIT_* bits (0: no sign of a misfit). */
} magcal_adapt_info_t;

#ifdef __cplusplus
}
#endif

#endif /* MAGCAL_ADAPT_H */
