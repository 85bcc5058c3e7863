/* SPDX-License-Identifier: Apache-2.0 */
/* The self-checks and adaptation of the float filter (src/magcal_adapt.c):
 * arithmetic on magcal_adapt_state_t and the inputs the step hands over;
 * what they decide for the covariance comes back as an action that the
 * filter applies, so this file never touches the estimate itself. */
#ifndef MAGCAL_ADAPT_INT_H
#define MAGCAL_ADAPT_INT_H

#include <stdint.h>

#include "magcal/magcal.h"

/* Outcome of the reading test (magcal_adapt_reading). */
#define MAGCAL_READING_OK 0    /* consistent with the previous readings */
#define MAGCAL_READING_SPIKE 1 /* out of family: reject it */
#define MAGCAL_READING_STEP 2  /* moved and stayed: a bias jump (the move of ..._TENTATIVE confirmed) */
/* Moved alike twice in a row: reject the reading, move the bias by the
 * step and open the bias covariance now; the next reading confirms
 * (MAGCAL_READING_STEP) or undoes it (MAGCAL_READING_STEP_UNDONE). */
#define MAGCAL_READING_STEP_TENTATIVE 3
#define MAGCAL_READING_STEP_UNDONE 4 /* not continued: two spikes; undo the move, judge nothing */

/* One computed innovation, as the update saw it (normalised units). */
typedef struct magcal_adapt_in {
    magcal_real_t e[3];   /* unit direction of the corrected field */
    magcal_real_t nu;     /* innovation |H| - predicted magnitude */
    magcal_real_t s;      /* its predicted variance hph + r */
    magcal_real_t hph;    /* the part from the state uncertainty */
    magcal_real_t r;      /* the part from the measurement noise (scale applied) */
    magcal_real_t nu_alt; /* the innovation with the other lag's duty (if have_alt) */
    int have_alt;
    int converged; /* the estimate met its thresholds before this sample */
    int64_t t_us;
    magcal_real_t dt;          /* s since the previous sample */
    const magcal_real_t *bias; /* the bias estimate after the update */
} magcal_adapt_in_t;

/* What the filter does to its covariance after an innovation. */
typedef struct magcal_adapt_act {
    magcal_real_t open_bias_var; /* add to each bias variance (0: nothing) */
    magcal_real_t bias_shift[3]; /* add to the bias estimate if plausible (a jump; else 0) */
    magcal_real_t p_scale;       /* multiply the whole covariance (1: nothing) */
    magcal_real_t noise_scale_p; /* with p_scale: the noise scale P is then made for (the filter records it when it scales) */
    int lag_switched;            /* MAGCAL_LAG_AUTO changed the lag: widen the covariance */
    int jump;                    /* a bias jump was detected */
} magcal_adapt_act_t;

/* Vector updates (src/magcal_vector.c): MAGCAL_MISFIT_ATTITUDE when the
 * running mean of the across-field NIS per dof (1 when the attitude sigma
 * is right; its standard deviation about 1 / sqrt(2 fit_window), 0.03 with
 * the default window) exceeds this. */
#define MAGCAL_ATT_FIT_LIMIT MAGCAL_R(1.5)
/* And when the attitude variance test (src/magcal_vector.c: c, the
 * attitude-error variance the data show over the stated one, fitted over
 * the vector updates since convergence) has seen MAGCAL_ATT_VAR_ARM
 * updates and finds c - 1 above MAGCAL_ATT_VAR_Z standard errors
 * (one-sided) with c above MAGCAL_ATT_VAR_MIN (the sigma understated by
 * 2x or more). Measured in docs/attitude.md: on the attitude preset,
 * stated 5x too small, 86 % of 50 seeds flagged; stated right, none of
 * 100 (the arming count keeps the first, short averages out). */
#define MAGCAL_ATT_VAR_ARM 2000u
#define MAGCAL_ATT_VAR_Z MAGCAL_R(2.0)
#define MAGCAL_ATT_VAR_MIN MAGCAL_R(4.0)

/* The defaults of the self-check settings of magcal_config_t, and their
 * checks (MAGCAL_OK or a MAGCAL_ERR_CFG_ADAPT_* code). */
void magcal_adapt_defaults(magcal_config_t *cfg);
magcal_status_t magcal_adapt_config_check(const magcal_config_t *c);

/* Start: no history, scales 1, the configured lag (0 for MAGCAL_LAG_AUTO). */
void magcal_adapt_reset(magcal_adapt_state_t *a, uint8_t duty_lag);

/* The reading test, before the update. y: the raw reading (normalised),
 * u: the duty commanded with it (all zero if none is known), k: the full
 * torquer matrix row by row (normalised) when the filter knows it well
 * enough to remove duty changes (model 18, converged), else NULL: the test
 * then looks only where the duties did not change. dt: s since the
 * previous sample, noise_var: the sum of the three configured noise
 * variances (normalised), max_open: the largest bias variance a step may
 * open, t_us: the sample's time. A STEP_TENTATIVE sets *open_var. A
 * reading found to be a spike only at a later reading (late_spikes, its
 * time in late_t_us) is found only at the reading right after a
 * MAGCAL_READING_SPIKE, which is then MAGCAL_READING_OK. */
int magcal_adapt_reading(magcal_adapt_state_t *a, const magcal_config_t *cfg, const magcal_real_t y[3],
                         const magcal_real_t u[3], const magcal_real_t *k, magcal_real_t dt, magcal_real_t noise_var,
                         magcal_real_t max_open, int64_t t_us, magcal_real_t *open_var);

/* 1 if the last reading test found the reading consistent with the
 * readings before it (0: a spike, or a window the test could not judge:
 * the first readings of a history, a duty change without a known K). */
int magcal_adapt_judged(const magcal_adapt_state_t *a);

/* After MAGCAL_READING_STEP_TENTATIVE (sign 1): move the bias of the
 * state x (the filter's layout) by the step the readings showed,
 * (I + D) s; the filter keeps the result only if it is plausible. After
 * MAGCAL_READING_STEP_UNDONE (sign -1, D unchanged since): move it back. */
void magcal_adapt_step_shift(const magcal_adapt_state_t *a, magcal_real_t *x, magcal_real_t sign);

/* The stuck-sensor test, before the reading test: 1 when b_nT (the raw
 * reading, nT) completes or continues a run of cfg->stuck_run readings
 * exactly equal (reject it with MAGCAL_REJ_STUCK; the reading history
 * restarts), else 0. */
int magcal_adapt_stuck(magcal_adapt_state_t *a, const magcal_config_t *cfg, const magcal_real_t b_nT[3]);

/* Any discontinuity of the sample stream (time jump, bad input): the
 * reading history restarts. */
void magcal_adapt_restart(magcal_adapt_state_t *a);

/* After an update that computed an innovation (used or gated). */
void magcal_adapt_innovation(magcal_adapt_state_t *a, const magcal_config_t *cfg, const magcal_adapt_in_t *in,
                             magcal_adapt_act_t *act);

/* A covariance was loaded (batch warm start, magcal_load_covariance,
 * restore): it was made with the configured noise, so the next adaptation
 * step scales it to the present noise scale. */
void magcal_adapt_loaded(magcal_adapt_state_t *a);

/* What a saved buffer carries of the adaptation (src/magcal_save.c packs
 * it): the noise scale, the scale the covariance was made for, the
 * innovations the scale has seen, the bias random-walk factor, the drift
 * rate of the bias (normalised, per s) and the lag in use. */
typedef struct magcal_adapt_saved {
    magcal_real_t noise_scale;
    magcal_real_t noise_scale_p;
    magcal_real_t bias_q_scale;
    magcal_real_t drift_rate[3];
    uint32_t noise_n;
    uint32_t lag;
} magcal_adapt_saved_t;

/* The learnt part of the adaptation, for magcal_save. */
void magcal_adapt_export(const magcal_adapt_state_t *a, magcal_adapt_saved_t *s);

/* 1 if a filter with this configuration could have written s (finite
 * scales within the limits of any configuration, a lag of 0 or 1 and the
 * configured one unless MAGCAL_LAG_AUTO), else 0. */
int magcal_adapt_saved_valid(const magcal_config_t *cfg, const magcal_adapt_saved_t *s);

/* After a restore: the self-checks start afresh (magcal_adapt_reset) with
 * what s says was learnt, held within this configuration's limits (a
 * filter that does not learn the noise or the drift keeps 1); s NULL: a
 * buffer without the block, everything as configured. Call after the
 * covariance is committed (magcal_commit_loaded): the covariance is the
 * one saved, made for s->noise_scale_p. */
void magcal_adapt_resume(magcal_adapt_state_t *a, const magcal_config_t *cfg, const magcal_adapt_saved_t *s);

/* MAGCAL_MISFIT_* bits for the present statistics (0: none). */
uint32_t magcal_adapt_mismatch(const magcal_adapt_state_t *a, const magcal_config_t *cfg);

/* The report of magcal_get_adapt (the fields that need no filter state). */
void magcal_adapt_report(const magcal_adapt_state_t *a, const magcal_config_t *cfg, magcal_adapt_info_t *info);

#endif /* MAGCAL_ADAPT_INT_H */
