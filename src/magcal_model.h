/* SPDX-License-Identifier: Apache-2.0 */
/* The calibration model once for every variant (float, q31, batch), integer
 * only: the state layout and its index maps, the defaults in physical units,
 * and the per-step bookkeeping (time checks, duty history, counters, the
 * outlier run) that the float and fixed-point filters share. The arithmetic
 * of the model is written per scalar type (src/magcal_state.c for
 * magcal_real_t, src/magcal_q31.c for Q28). */
#ifndef MAGCAL_MODEL_H
#define MAGCAL_MODEL_H

#include <stdint.h>

#include "magcal/magcal_status.h"

/* State layout: b (3), D (6: D11 D22 D33 D12 D13 D23), then K (none, the
 * diagonal K11 K22 K33, or the full matrix row by row): the base model
 * (9, 12, 18). Then, for each enabled term kind in the order below, its 3
 * states (x, y, z sensor axis): n = model + 3 per term (magcal_layout_t).
 * Everything indexed by the base model (K slots, the duty source) takes the
 * base model, never n. */
#define MAGCAL_IDX_B 0
#define MAGCAL_IDX_D 3
#define MAGCAL_IDX_K 9
#define MAGCAL_N_BIAS 3
#define MAGCAL_N_D 6
/** Largest state count of any variant. */
#define MAGCAL_MODEL_MAX_STATES 18

/* Groups of states (the blocks of the configuration: sigmas, random walks,
 * bounds, convergence thresholds are given per group). */
#define MAGCAL_GROUP_BIAS 0
#define MAGCAL_GROUP_D 1
#define MAGCAL_GROUP_K 2
#define MAGCAL_GROUP_TEMP_BIAS 3 /* c_b: variance ranges, bounds like the bias (nT) */
#define MAGCAL_GROUP_TEMP_D 4    /* c_D: like D */
#define MAGCAL_GROUP_AUX 5       /* G_j: like the bias (nT) */
#define MAGCAL_GROUP_MISALIGN 6  /* m: rad, not normalised; variance ranges like D */

/* Term kinds (the bit of kind k is 1 << k; magcal.h names the bits
 * MAGCAL_TERM_*) and the states of one term. */
#define MAGCAL_TERMK_TEMP_BIAS 0
#define MAGCAL_TERMK_TEMP_SCALE 1
#define MAGCAL_TERMK_AUX1 2
#define MAGCAL_TERMK_AUX2 3
#define MAGCAL_TERMK_MISALIGN 4 /* acts only in vector updates (src/magcal_vector.c) */
#define MAGCAL_TERM_N 3
#define MAGCAL_TERM_BITS_ALL ((1u << MAGCAL_TERM_KINDS) - 1u)
#define MAGCAL_TERM_BIT(k) (1u << (unsigned)(k))

/* The layout of a base model with the term bits terms: 1 and *l filled if
 * the model is valid, terms has no unknown bit and n fits max_states; else
 * 0 (*l is then filled with the base model alone). */
int magcal_layout_make(magcal_layout_t *l, magcal_model_t model, unsigned terms, int max_states);
/* 1 if *l is what magcal_layout_make gives for its model and terms and fits
 * max_states (every index it holds is then within the arrays). */
int magcal_layout_valid(const magcal_layout_t *l, int max_states);
/* Term states of the term bits (3 per bit). */
int magcal_terms_states(unsigned terms);
/* Group (MAGCAL_GROUP_*) of state i of a layout. */
int magcal_layout_group(const magcal_layout_t *l, int i);
/* Term kind (MAGCAL_TERMK_*) of state i of a layout, or -1 for a base state. */
int magcal_term_kind(const magcal_layout_t *l, int i);

/* D as a symmetric matrix: the offset in D (0..5) of entry (row, col). */
extern const uint8_t magcal_model_d_index[3][3];

/* 1 if m is 9, 12 or 18 and at most max_states. */
int magcal_model_valid(magcal_model_t m, int max_states);

/* Group (MAGCAL_GROUP_BIAS, _D, _K) of state i < model of a base model
 * (the term states: magcal_layout_group). */
int magcal_model_group(int i);

/* State index of K[row][col] for a base model (9, 12, 18), or -1 if the
 * model has no such state (model 9: none; model 12: the diagonal). */
int magcal_model_k_slot(int model, int row, int col);

/* Which duty acts on a sample: none (model 9), the sample's own (lag 0) or
 * the previous sample's (lag 1). */
typedef enum magcal_duty_source {
    MAGCAL_DUTY_NONE = 0,
    MAGCAL_DUTY_SAMPLE = 1,
    MAGCAL_DUTY_PREVIOUS = 2
} magcal_duty_source_t;
magcal_duty_source_t magcal_model_duty_source(int model, uint8_t duty_lag);

/* 1 if the status leaves a calibrated field to report for the sample (the
 * inputs were valid): OK, OUTLIER, BOUNDS, COVARIANCE. */
int magcal_model_cal_valid(magcal_status_t st);

/* ------------------------------------------------------------------------
 * Defaults in physical units (magcal_config_t documents them). A value is
 * NUM / DEN, both exact integers, so every variant derives its own
 * representation without rounding twice: a float build divides (correctly
 * rounded, hence the same as the decimal literal), q31 scales in integers.
 * ------------------------------------------------------------------------ */
#define MAGCAL_DEF_FIELD_NORM_NT 50000
#define MAGCAL_DEF_SENSOR_NOISE_NT 100
#define MAGCAL_DEF_REF_SIGMA_NT 100
#define MAGCAL_DEF_BIAS_RW_NUM 1 /* nT per sqrt(s): 1 / 100 */
#define MAGCAL_DEF_BIAS_RW_DEN 100
#define MAGCAL_DEF_D_RW_NUM 1 /* per sqrt(s): 1 / 10^7 */
#define MAGCAL_DEF_D_RW_DEN 10000000
#define MAGCAL_DEF_K_RW_NUM 1 /* nT per sqrt(s): 1 / 100 */
#define MAGCAL_DEF_K_RW_DEN 100
#define MAGCAL_DEF_GATE_NIS 25
#define MAGCAL_DEF_UKF_ALPHA 1
#define MAGCAL_DEF_UKF_BETA 2
#define MAGCAL_DEF_UKF_KAPPA 0
#define MAGCAL_DEF_INIT_BIAS_SIGMA_NT 5000
#define MAGCAL_DEF_INIT_D_SIGMA_NUM 5 /* 5 / 100 */
#define MAGCAL_DEF_INIT_D_SIGMA_DEN 100
#define MAGCAL_DEF_INIT_K_SIGMA_NT 2000
#define MAGCAL_DEF_MAX_BIAS_NT 20000
#define MAGCAL_DEF_EIG_MIN_NUM 1 /* 1 / 2 */
#define MAGCAL_DEF_EIG_MIN_DEN 2
#define MAGCAL_DEF_EIG_MAX 2
#define MAGCAL_DEF_MAX_K_NT 20000
#define MAGCAL_DEF_SENSOR_RANGE_NT 100000
#define MAGCAL_DEF_HREF_MIN_NT 10000
#define MAGCAL_DEF_HREF_MAX_NT 100000
#define MAGCAL_DEF_MAX_GAP_S 86400
#define MAGCAL_DEF_CONV_BIAS_SIGMA_NT 50
#define MAGCAL_DEF_CONV_D_SIGMA_NUM 2 /* 2 / 1000 */
#define MAGCAL_DEF_CONV_D_SIGMA_DEN 1000
#define MAGCAL_DEF_CONV_K_SIGMA_NT 100
#define MAGCAL_DEF_CONV_MIN_USED 50u
#define MAGCAL_DEF_DIVERGENCE_REJECTS 30u
#define MAGCAL_DEF_DIVERGENCE_INFLATION 100

/* Validation limits both filters share (physical units). */
#define MAGCAL_LIM_FIELD_NORM_MIN_NT 1000
#define MAGCAL_LIM_FIELD_NORM_MAX_NT 200000
#define MAGCAL_LIM_NOISE_MAX_NT 10000
#define MAGCAL_LIM_REF_REL_NUM 1 /* 1 / 10 */
#define MAGCAL_LIM_REF_REL_DEN 10
#define MAGCAL_LIM_UKF_ALPHA_MAX 2

#define MAGCAL_US_PER_S 1000000

/* ------------------------------------------------------------------------
 * Per-step bookkeeping (magcal_track_t). The order of one step, for every
 * filter: magcal_track_check_time; on MAGCAL_REJ_TIME_JUMP the process noise
 * of max_gap; the sample checks; the update; magcal_track_clock;
 * the duty history (track.prev_duty_valid, kept by the scalar-specific duty
 * check); magcal_track_tally; then, if due, a checkpoint.
 * ------------------------------------------------------------------------ */

/* No time origin, no duty history, no checkpoint, counters zero. */
void magcal_track_start(magcal_track_t *t);

/* Time check against the origin: MAGCAL_OK with *dt_us the elapsed time
 * (0 for the first sample), MAGCAL_REJ_TIME_NOT_INCREASING, or
 * MAGCAL_REJ_TIME_JUMP beyond max_gap_us. */
magcal_status_t magcal_track_check_time(const magcal_track_t *t, int64_t t_us, int64_t max_gap_us, uint64_t *dt_us);

/* Move the time origin after a step with time status time_st and sample
 * status sample_st (the sample checks; not run if time_st failed): a bad
 * time moves the origin to this sample; a good one starts or advances the
 * clock when the sample passed its checks, and starts it (only) at the
 * first sample even if rejected, so the process noise of the time until
 * the next sample is not lost. */
void magcal_track_clock(magcal_track_t *t, int64_t t_us, magcal_status_t time_st, magcal_status_t sample_st);

/* Count the outcome of a step: used samples, rejections by reason, and the
 * run of outliers. 1 if divergence_rejects consecutive outliers call for a
 * covariance inflation (counted here; the caller inflates), else 0. */
int magcal_track_tally(magcal_track_t *t, magcal_status_t st, uint32_t divergence_rejects);

/* 1 if a used step completed a checkpoint interval. */
int magcal_track_checkpoint_due(const magcal_track_t *t, magcal_status_t st);

/* 1 if enough samples were used for the convergence test. */
int magcal_track_enough_used(const magcal_track_t *t, uint32_t conv_min_used);

#endif /* MAGCAL_MODEL_H */
