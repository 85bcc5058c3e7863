/* SPDX-License-Identifier: Apache-2.0 */
/* hs_replay: host_sim/replay, the `host_sim replay` command: its parts,
 * their interface (also used by the tests and the Python package).
 *
 *   hs_replay_opts.c     command line and options files
 *   hs_log*.c, hs_ref*.c the CSV log reader (hs_log.h); hs_csv.c its RFC 4180
 *                        records, hs_filter.c the --where language
 *   hs_replay_tlm.c      the telemetry options and their summary.json part
 *   hs_store.c           rows and per-sample records, in memory or on disk
 *   hs_replay_run.c      the passes of the filter over the log
 *   hs_replay_vbatch.c   --batch with an attitude: the vector batch
 *   hs_replay_verdict.c  determination, truth, Cramer-Rao bound
 *   hs_replay_out.c      summary.json, estimates.csv, residuals.csv
 *   hs_replay_report.c   the human summary
 *   hs_replay_plot.c     the gnuplot figures
 *   hs_replay_html.c     report.html
 *   hs_replay.c          hs_cmd_replay, tying them together */
#ifndef HS_REPLAY_H
#define HS_REPLAY_H

#include <limits.h>
#include <stddef.h>
#include <stdio.h>

#include "hs_log.h"
#include "hs_store.h"
#include "magcal/magcal.h"
#include "magcal/magcal_vbatch.h"

#define HS_REPLAY_MAX_OPTION_FILES 4
#define HS_REPLAY_DEFAULT_OUT "replay_out"

/* Options of a run. Numeric filter settings left at NAN take the filter's
 * default (magcal_config_default), which --help prints. */
typedef struct {
    const char *log_path;
    const char *out_dir;
    hs_log_options_t log;
    int model;            /* 9, 12, 18; 0 = automatic */
    int lag;              /* 0 or 1; HS_LAG_AUTO: both tried, chosen by likelihood */
    double noise_nT[3];
    double ref_sigma_nT;
    double ref_sigma_rel;
    double bias_rw;       /* nT / sqrt(s) */
    double d_rw;          /* 1 / sqrt(s) */
    double k_rw;          /* nT / sqrt(s) */
    double gate_nis;
    double init_bias_sigma_nT;
    double init_d_sigma;
    double init_k_sigma_nT;
    double sensor_range_nT;
    double max_bias_nT;   /* plausibility bounds; NAN: bias from the log, the rest the filter's */
    double max_k_nT;
    double eig_min, eig_max;
    double max_gap_s;
    int quiet;
    int plots;            /* 1: write PNGs (default) */
    int progress;         /* -1 automatic (stderr is a terminal and the log is long), 0, 1 */
    const char *truth_path; /* --truth: a generator truth file to compare with, or NULL */
    int batch;              /* --batch: report the batch TWOSTEP solution instead of the filter's */
    long warm_start;        /* --warm-start N: batch-initialise the filter after N samples (0: cold start;
                               HS_WARM_START_AUTO: min(HS_DEFAULT_WARM_START, max(HS_WARM_START_MIN, rows / 2))) */
    const char *option_files[HS_REPLAY_MAX_OPTION_FILES];
    int n_option_files;
    /* storage of the tokens read from options files (freed by hs_replay_opts_free) */
    char **owned;
    size_t n_owned;
    long every;             /* --every N: one row in N of estimates.csv and residuals.csv, and the
                               last (0 or 1: all; statistics and plots use every sample) */
    /* temperature and auxiliary terms (issue 14, docs/replay.md) */
    int terms;              /* --terms: MAGCAL_TERM_* bits, or HS_TERMS_AUTO (from the log's columns) */
    double temp_ref_C;      /* --temp-ref: T0; NAN: the median of the log's temperature rounded to 1 C */
    double term_sigma[3];   /* --term-sigma CB,CD,G: initial sigmas of c_b (nT/C), c_D (1/C), G (nT/unit); NAN: the filter's */
    double aux_hold_s;      /* --aux-hold: a NaN input holds the last valid one this long (s); NAN: the filter's */
    int ukf_transform;      /* --ukf-transform: MAGCAL_UKF_MEASUREMENT or MAGCAL_UKF_STATE; -1: the filter's */
} hs_replay_opts_t;

/* --terms not given (or auto): temp_bias + temp_scale with a temp column,
 * aux1 / aux2 with those columns. */
#define HS_TERMS_AUTO (-1)
/* Kinds of term states in the replay: the four input terms and the
 * misalignment (MAGCAL_TERM_MISALIGN, issue 15), 3 states each. */
#define HS_REPLAY_TERM_KINDS 5

/* Exit statuses of hs_cmd_replay. */
#define HS_EXIT_OK 0
#define HS_EXIT_USAGE 2    /* bad option */
#define HS_EXIT_INPUT 3    /* the log cannot be used (missing column, empty, not CSV) */
#define HS_EXIT_OUTPUT 4   /* the outputs cannot be written */
#define HS_EXIT_FILTER 5   /* the filter refused its configuration (the message names the option) */
#define HS_EXIT_NO_DATA 6  /* no sample was used: outputs written, nothing determined */

void hs_replay_opts_default(hs_replay_opts_t *o);
/* Parse argv (argv[0] is the command name). Returns 0 to run, 1 when --help
 * was printed (exit 0), or HS_EXIT_USAGE after a message on err. */
int hs_replay_parse_args(int argc, char **argv, hs_replay_opts_t *o, FILE *err);
void hs_replay_opts_free(hs_replay_opts_t *o);
void hs_replay_print_help(FILE *out);
/* The filter configuration of the options for a model (after automatic choice). */
magcal_status_t hs_replay_config(const hs_replay_opts_t *o, int model, magcal_config_t *cfg);
/* The option behind a configuration status of magcal_init, with the range
 * the filter accepts ("--noise: each value in (0, 10000] nT"). */
const char *hs_replay_config_option(magcal_status_t st);

/* Per-sample record kept for the outputs. */
typedef struct {
    double t_s;
    int status;            /* magcal_status_t of the step */
    int measured;          /* a usable measurement (passes the input checks) */
    int valid;             /* measured and not rejected by the filter as an outlier */
    double href_nT;
    double raw_nT;         /* |B_raw| - href */
    double online_nT;      /* |B_cal| - href with the estimate before this sample */
    double final_nT;       /* |B_cal| - href with the final estimate */
    double norm_innov;     /* innovation / its predicted sigma (signed), NAN if not computed */
    double bcal_norm_nT;   /* |B_cal| with the estimate after this sample */
    int flagged;           /* valid, but beyond the gate with the final estimate */
    double base_nT;        /* with terms: |B_cal| - href with the final estimate at T = T0, a = 0 (the
                              calibration without its terms); NAN without terms */
} hs_replay_point_t;

/* Determination of a parameter: posterior sigma against its prior. */
typedef enum { HS_DET_GOOD = 0, HS_DET_WEAK, HS_DET_NONE } hs_det_t;

/* K columns a batch solve dropped (magcal_batch_info_t; bit j = coil j + 1). */
typedef struct {
    unsigned dropped;   /* k_dropped: held at the prior with the prior variance */
    unsigned idle;      /* k_idle: of which the duty never moved (the others moved only with other coils) */
    double duty_sd[3];  /* standard deviation of each duty over the collected samples */
    unsigned terms_dropped; /* MAGCAL_TERM_* bits held at their prior (terms_dropped) */
    unsigned terms_idle;    /* of which the input did not vary */
} hs_k_drop_t;

typedef struct {
    int model;
    int lag;
    int model_auto;             /* the model was chosen automatically */
    /* temperature and auxiliary terms (issue 14): their states follow the
     * model's in the state order (b, D, K, then 3 per enabled term) */
    unsigned terms;             /* MAGCAL_TERM_* bits in the filter */
    int terms_auto;             /* chosen from the log's columns (--terms auto) */
    int n_states;               /* model + 3 per term: the length of every per-state array */
    double temp_ref_C;          /* T0 in use (NAN without temperature terms) */
    int temp_ref_from_log;      /* T0 is the median of the log's temperature */
    double temp_min_C, temp_max_C, temp_sd_C; /* over the rows with a temperature (NAN: none) */
    double aux_min[2], aux_max[2];             /* of aux1, aux2 (NAN: none) */
    int term_det[HS_REPLAY_TERM_KINDS]; /* per term bit (index = bit position): HS_DET_* of its worst state */
    magcal_config_t cfg;
    size_t samples;             /* rows given to the filter */
    magcal_counters_t counters;
    magcal_estimate_t est;
    double cov[MAGCAL_MAX_STATES * MAGCAL_MAX_STATES];
    hs_replay_point_t *pts;
    size_t n_pts;
    size_t n_valid;
    double rms_raw, rms_final, rms_online;  /* over valid samples */
    double rms_raw_used, rms_final_used;    /* over samples the filter used */
    double rms_final_all;                   /* over every measured sample, outliers included */
    size_t n_measured;
    size_t n_flagged_final;      /* measured samples beyond the gate with the final estimate */
    int converged;
    double converged_at_s;      /* since when it stayed converged, NAN if not at the end */
    double first_converged_s;   /* first time the flag was set, NAN if never */
    /* field direction in the sensor frame over the used samples */
    double mean_dir[3];
    double dir_spread_deg;      /* RMS angle of the raw field from its mean direction */
    double bias_along_nT, bias_along_sigma_nT;
    double scale_along, scale_along_sigma;
    /* The same filter run over the log in reverse time order: where a
     * parameter is determined, both runs agree within their sigmas. */
    magcal_estimate_t bwd_est;
    magcal_counters_t bwd_counters;
    double bwd_cov[MAGCAL_MAX_STATES * MAGCAL_MAX_STATES];
    double bwd_bias_along_nT, bwd_bias_along_sigma_nT;
    double bwd_scale_along, bwd_scale_along_sigma;
    int along_bias_determined;  /* forward and backward agree and the sigma is well below the prior */
    int along_scale_determined;
    /* parameter determination, in state order (b, D, K as the model has) */
    hs_det_t det[MAGCAL_MAX_STATES];
    double sigma_ratio[MAGCAL_MAX_STATES];   /* final sigma / prior sigma */
    double fwd_bwd_z[MAGCAL_MAX_STATES];     /* |forward - backward| / combined sigma */
    double bwd_sigma_ratio[MAGCAL_MAX_STATES]; /* backward sigma / prior sigma */
    double prior_z[MAGCAL_MAX_STATES];       /* |estimate - initial| / prior sigma */
    int inconsistent[MAGCAL_MAX_STATES];     /* fwd_bwd_z above HS_DET_FWD_BWD_Z, or the
                                                backward run left the sigma near the prior */
    int implausible[MAGCAL_MAX_STATES];      /* prior_z above HS_DET_PRIOR_Z */
    int flat_input[MAGCAL_MAX_STATES];       /* a term state whose input hardly varied (the
                                                temperature's sd below HS_DET_TEMP_SD_C): its
                                                sigma may shrink on telemetry noise alone */
    /* --truth: the true parameters in state order and the error in sigmas */
    int have_truth;
    double truth[MAGCAL_MAX_STATES];
    double truth_z[MAGCAL_MAX_STATES];
    int truth_beyond;           /* parameters more than 3 sigma from the truth */
    double truth_floor_nT;      /* noise_floor_nT of the truth file, NAN if absent */
    /* --truth: the Cramer-Rao bound of the log at the truth (INFINITY: not observable) */
    int have_crb;
    double crb_sigma[MAGCAL_MAX_STATES];
    /* --batch: the final estimate is the batch solution (host_sim/batch) */
    int batch;
    int batch_vector;           /* the batch is the vector batch (an attitude, no input terms: hs_replay_vbatch) */
    int batch_status;           /* magcal_status_t of magcal_batch_solve (or magcal_vbatch_solve) */
    size_t batch_accepted;      /* samples in the final solve */
    size_t batch_gated;         /* samples left out by the residual gate */
    double batch_rho[3];        /* determination of b, D, K (magcal_batch_info_t) */
    /* --warm-start: the batch solution loaded into the filter during the run */
    long warm_start;            /* samples to collect, 0 when off */
    int warm_loaded;            /* 1 if the batch estimate was loaded */
    double warm_loaded_at_s;    /* time of the sample at which it was loaded */
    int warm_status;            /* magcal_status_t of the last batch solve */
    hs_k_drop_t warm_k_drop;    /* K columns that solve dropped (and --batch's: batch_k_drop) */
    hs_k_drop_t batch_k_drop;
    /* What the forward filter learnt about its assumptions (magcal_get_adapt)
     * and the model-fit check: the mismatch bits at the end, or seen on a
     * large share (HS_MISFIT_SHARE) of the last tenth of the samples. */
    int have_adapt;
    magcal_adapt_info_t adapt;
    /* Lag chosen by likelihood (no --lag, a model with duties): the forward
     * run with each lag, -2 log L = sum of log S + nu^2 / S over the
     * innovations (nu^2 / S clipped at HS_LAG_NIS_CLIP), and what each saw. */
    /* The forward run found bias jumps: the bias is not compared with the
     * backward run (which ends with the bias before them). */
    int bias_cmp_skipped;
    int lag_auto;
    double lag_nll[2];
    double lag_filter_llr[2];   /* the filter's lag evidence at the end of each run */
    double lag_rms_online[2];
    unsigned long lag_used[2];
    int lag_misfit[2];
    int lag_converged[2];
    size_t lag_trial_rows;      /* rows the trials ran over: all, or a long log's first ones */
    size_t tail_samples;        /* samples in the last tenth of the log */
    size_t tail_mismatch;       /* of them, steps with MAGCAL_FLAG_MODEL_MISMATCH */
    unsigned tail_misfit_bits;  /* MAGCAL_MISFIT_* bits seen over them */
    int model_misfit;           /* the model does not fit these data */
    unsigned misfit_bits;       /* the causes (MAGCAL_MISFIT_*) */
    unsigned at_bound;          /* bit i: bias or K state i of the final estimate held at its plausibility
                                   bound (within a share HS_AT_BOUND_REL of max_bias_nT / max_k_nT) */
    /* Bias prior and bound from the log (no --init-sigma / --max-bias): the
     * raw RMS of |B| - |H| and what was derived from it. */
    double raw_rms_prior_nT;
    int bias_prior_from_log;
    int bias_bound_from_log;
    /* attitude-aided mode (issue 15; res->terms has MAGCAL_TERM_MISALIGN) */
    size_t n_vector;            /* forward steps that made a vector update (MAGCAL_FLAG_VECTOR) */
    size_t n_vec_final;         /* valid samples with an attitude in the final residual */
    double vec_rms_final[3];    /* RMS per sensor axis of (I + D) B - b - K u - M A H, final estimate */
    double vec_floor[3];        /* what the noise leaves on each axis: sqrt(s_i^2 + mean attitude part of R_ii) */
    double vec_att_var[3];      /* the mean attitude part of R_ii (hs_vcrb.h), nT^2 */
    int warm_vector;            /* the warm start is the vector batch (magcal_vbatch.h) */
    double truth_noise_nT[3];   /* --truth: the sensor noise of the truth file (NAN: none) */
    int have_crb_true;          /* the bound with the truth's noise and an exact reference (vector runs) */
    double crb_true_sigma[MAGCAL_MAX_STATES];
    double run_time_s;
    /* time of the first and of the last sample (NAN without samples) */
    double t_first_s, t_last_s;
} hs_replay_result_t;

/* Share of the last tenth of the samples flagged MAGCAL_FLAG_MODEL_MISMATCH
 * above which the replay says the model does not fit. */
#define HS_MISFIT_SHARE 0.5

/* --lag not given: try both. */
#define HS_LAG_AUTO (-1)
/* Clip of one innovation's nu^2 / S in the lag likelihood (spikes). */
#define HS_LAG_NIS_CLIP 100.0

/* --warm-start not given: half the log, within [HS_WARM_START_MIN, HS_DEFAULT_WARM_START]. */
#define HS_WARM_START_AUTO (-1L)
#define HS_WARM_START_MIN 500
/* Bias prior from the log: at least HS_BIAS_PRIOR_RAW_FACTOR x the raw RMS
 * of |B| - |H|, at most HS_BIAS_PRIOR_CAP_NT; the bound HS_BIAS_BOUND_FACTOR
 * x the prior (never below the filter's default). */
#define HS_BIAS_PRIOR_RAW_FACTOR 2.0
#define HS_BIAS_BOUND_FACTOR 3.0
#define HS_BIAS_PRIOR_CAP_NT 100000.0

/* Default of --warm-start (samples; the batch solver's own default). */
#define HS_DEFAULT_WARM_START 3000

/* Prior sigma ratio above which a parameter is reported as not determined,
 * and above which as weakly determined. */
#define HS_DET_NONE_RATIO 0.5
#define HS_DET_WEAK_RATIO 0.1
/* Forward and backward estimates further apart than this many combined
 * sigmas: the parameter is not determined (or changed during the log). */
#define HS_DET_FWD_BWD_Z 3.0
/* An estimate further than this many prior sigmas from its initial value
 * lies outside what the prior calls plausible. */
#define HS_DET_PRIOR_Z 3.0
/* A temperature term is not determined when the log's temperature has a
 * smaller standard deviation than this (C): c_b and c_D would be fitted to
 * the telemetry noise (temp_const.scn: 0.06 C of noise leaves the sigma of
 * c_b at 0.27 of its prior). */
#define HS_DET_TEMP_SD_C 0.5
/* --truth: an estimate further than this many of its sigmas from the truth is marked. */
#define HS_TRUTH_Z 3.0

/* Run the filter over a log read into memory (hs_log_read); res->pts gets
 * one record per row. est_csv (may be NULL) receives estimates.csv row by
 * row. Returns 0, or HS_EXIT_FILTER after a message on err. */
int hs_replay_run(const hs_replay_opts_t *o, const hs_log_t *log, FILE *est_csv,
                  hs_replay_result_t *res, FILE *err);
/* The same over rows in a store (hs_log_row_t records; log: the counts of
 * the read, hs_log_scan). The per-sample records go to pts (an empty file
 * store, or a memory store of rows->n records); res->pts is left alone
 * (NULL unless the caller set it), res->n_pts counts them. Also
 * HS_EXIT_INPUT if a store cannot be read back. */
int hs_replay_run_store(const hs_replay_opts_t *o, const hs_log_t *log, hs_store_t *rows,
                        hs_store_t *pts, FILE *est_csv, hs_replay_result_t *res, FILE *err);
void hs_replay_result_free(hs_replay_result_t *res);
/* The verdicts of a run from its estimates (called by the runs). */
void hs_replay_verdicts(hs_replay_result_t *res);
/* --batch with an attitude (issue 15): the vector batch (magcal_vbatch.h)
 * over the rows of the store that carry one (the duty that acted by
 * cfg->duty_lag; K with models 12 and 18), then up to HS_BATCH_GATE_PASSES
 * re-solves without the samples whose residual has a component beyond
 * cfg->gate_nis (sensor noise and the attitude error across the field).
 * 0 with *out, *gated the samples the last solve left out; -1 with *status
 * the refusal (magcal_vbatch_solve's, MAGCAL_ERR_NOT_INIT for a store that
 * cannot be read). */
int hs_replay_vbatch(const magcal_config_t *cfg, hs_store_t *rows, magcal_vbatch_result_t *out, size_t *gated,
                     magcal_status_t *status);
/* After hs_replay_compare_truth: the Cramer-Rao bound of the rows at the
 * truth with the filter's noise model (res->have_crb, res->crb_sigma). */
void hs_replay_bound(const hs_replay_opts_t *o, hs_store_t *rows, hs_replay_result_t *res);

/* Read a generator truth file (bias_final_nT or bias_nT, D, K_nT,
 * noise_floor_nT) and compare the estimate with it. 0, or -1 after a
 * message on err. */
int hs_replay_compare_truth(const char *path, hs_replay_result_t *res, FILE *err);

/* A bias or K component within this share of its plausibility bound is
 * at the bound: the update holds a component there when the full step
 * would cross it (src/magcal_filter.c), so a bound narrower than the data
 * leaves it exactly at the bound. */
#define HS_AT_BOUND_REL 0.01

/* State names ("b_x", "D11", "K12") for a model. */
const char *hs_replay_state_name(int model, int i);
/* States of a model with terms: model + 3 per MAGCAL_TERM_* bit. */
int hs_replay_n_states(int model, unsigned terms);
/* Name of state i of a run, the terms' too ("cb_x", "cD11", "G1_x", "G2_z"). */
const char *hs_replay_param_name(const hs_replay_result_t *res, int i);
/* Term bit (MAGCAL_TERM_*) and sensor axis of state i >= model; 0 for a model state. */
unsigned hs_replay_state_term(int model, unsigned terms, int i, int *axis);
/* Name of a term bit ("temp_bias", "temp_scale", "aux1", "aux2"). */
const char *hs_replay_term_name(unsigned bit);
/* The terms of a run from the options and the log's columns (--terms auto:
 * temp_bias + temp_scale with a temp column, aux1 / aux2 with theirs). */
unsigned hs_replay_resolve_terms(const hs_replay_opts_t *o, const hs_log_t *log);
/* The same with MAGCAL_TERM_MISALIGN when the log's attitude is read
 * (issue 15): the terms of the filter. */
unsigned hs_replay_resolve_all_terms(const hs_replay_opts_t *o, const hs_log_t *log);
/* The terms a log cannot feed (an explicit --terms without the column):
 * 0, or -1 after a message naming the column. */
int hs_replay_check_terms(const hs_replay_opts_t *o, const hs_log_t *log, FILE *err);
/* Value and sigma of state i of an estimate (i >= model: the terms of e->terms). */
double hs_replay_state_value(const magcal_estimate_t *e, int model, int i, double *sigma);
/* Initial value and prior sigma of state i of a configuration (i >= model: cfg->aux.terms). */
double hs_replay_state_prior(const magcal_config_t *cfg, int model, int i, double *sigma);
/* sqrt(sum_sq / n), NAN for n = 0. */
double hs_replay_rms(double sum_sq, size_t n);

/* Outputs. Each returns 0 or -1. */
/* The header of estimates.csv; the term columns (values, then sigmas,
 * after href_nT) for the terms given. */
void hs_replay_write_estimates_header(FILE *f, unsigned terms);
/* One row of estimates.csv: the row, the step's status and result, the
 * estimate after it. */
void hs_replay_write_estimate_row(FILE *f, const hs_log_row_t *row, magcal_status_t st,
                                  const magcal_estimate_t *e, const magcal_result_t *r,
                                  double norm_innov);
/* Text of the CSV numbers (docs/replay.md, section 3), written by hs_fmt.h
 * exactly as printf writes them: t_s %.6f; states, sigmas, norm_innovation,
 * nis and innovation_nT %.6g; href_nT and bcal_norm_nT %.3f; the residuals
 * of residuals.csv %.4g. */
#define HS_CSV_TIME_DECIMALS 6
#define HS_CSV_EST_DIGITS 6
#define HS_CSV_FIELD_DECIMALS 3
#define HS_CSV_RES_DIGITS 4
/* --every N: at most this many rows apart (what the long can hold). */
#define HS_EVERY_MAX LONG_MAX
/* residuals.csv from the per-sample records of a store: every record, or
 * (hs_replay_write_residuals_every) one in every (and the last), the rows
 * that --every keeps in estimates.csv. */
int hs_replay_write_residuals_store(const char *path, hs_store_t *pts);
int hs_replay_write_residuals_every(const char *path, hs_store_t *pts, long every);
int hs_replay_write_summary_json(const char *path, const hs_replay_opts_t *o, const hs_log_t *log,
                                 const hs_replay_result_t *res);
int hs_replay_write_residuals_csv(const char *path, const hs_replay_result_t *res);
void hs_replay_print_summary(FILE *out, const hs_replay_opts_t *o, const hs_log_t *log,
                             const hs_replay_result_t *res);
/* hs_replay_tlm.c: the telemetry options (--duty-log, --epoch, --from, --where,
 * --decimate, ...; 0 or -1 after a message), their help, and their part of
 * summary.json (time span in UTC, filters, covariance, options in effect). */
int hs_replay_tlm_option(hs_replay_opts_t *o, const char *name, const char *v, FILE *err);
void hs_replay_tlm_help(FILE *out);
void hs_replay_tlm_summary(FILE *f, const hs_replay_opts_t *o, const hs_log_t *log, const hs_replay_result_t *res);
/* The figures (hs_replay_plot.c, gnuplot) in o->out_dir, from the row and
 * point stores of the run and estimates.csv there. Returns the number of
 * PNGs written, -1 if gnuplot failed. */
#define HS_REPLAY_N_FIGURES 12
int hs_replay_plot(const hs_replay_opts_t *o, const hs_log_t *log, hs_store_t *rows, hs_store_t *pts,
                   const hs_replay_result_t *res, FILE *err);
/* File name and caption of figure k (0..HS_REPLAY_N_FIGURES-1), or NULL. */
const char *hs_replay_figure_file(int k);
const char *hs_replay_figure_caption(int k);
/* report.html in o->out_dir (hs_replay_html.c): the summary table and the
 * figures written by this run, embedded (base64 PNG). 0 or -1. */
int hs_replay_write_html(const hs_replay_opts_t *o, const hs_log_t *log, const hs_replay_result_t *res);

#endif
