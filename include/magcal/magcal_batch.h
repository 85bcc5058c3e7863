/* SPDX-License-Identifier: Apache-2.0 */
/**
 * @file magcal_batch.h
 * @brief Batch TWOSTEP initialiser (Alonso and Shuster 2002) in constant
 *        memory, extended with the torquer terms; and a warm start of the
 *        unscented filter from its estimate and covariance.
 *
 * ## What it solves
 *
 * The sensor model, state order, units and calibrated field are those of
 * magcal.h. With B the raw reading, H the reference magnitude, u the duty
 * that acted on the reading (after the configured lag) and all fields
 * divided by cfg.field_norm_nT, the attitude-independent measurement is
 *
 *     z = |B|^2 - |H|^2 - tr(Sigma)
 *       = l^T theta - beta + v,                  beta = |b|^2,
 *
 * with the regressor l and the linear parameters theta (in this order)
 *
 *     E = 2D + D^2 (6)   regressor -(B1^2, B2^2, B3^2, 2B1B2, 2B1B3, 2B2B3)
 *     c = (I + D) b (3)  regressor  2 B
 *     M = (I + D) K (9)  regressor  2 B_i u_j            (models 12, 18)
 *     g = K^T b (3)      regressor -2 u                  (models 12, 18)
 *     Q = K^T K (6)      regressor -(u1^2, u2^2, u3^2, 2u1u2, 2u1u3, 2u2u3)
 *
 * since |b + K u|^2 = |b|^2 + 2 g^T u + u^T Q u. g and Q are nuisance
 * unknowns of the linear step only: the refinement writes every block as
 * the function theta(x) of the n states, so the solution and its covariance
 * have exactly the n states of the model. The 9-state model has 9
 * linear parameters, the 12- and 18-state models 27 (for model 12 the
 * linear step treats M as a full matrix and Q, g as free: over-
 * parameterised but linear; the refinement then uses the 12 true states).
 * With y = (I + D) B - c = A H + eps (exact for the measured B), the noise
 * of |B|^2 - |H|^2 is 2 (A H)^T eps + |eps|^2 (plus the reference error):
 * its mean is +tr(Sigma), which z subtracts (the reference notes, section
 * 2, give -tr(Sigma); with y containing eps the sign is +). Its variance,
 * with the fixed weights used here (A H approximated by |H| along the raw
 * direction), is
 *
 *     var(v) = 4 |H|^2 (Bhat^T Sigma Bhat + s_ref^2) + 2 tr(Sigma^2).
 *
 * ## Temperature and auxiliary terms (cfg.aux.terms)
 *
 * With the terms of magcal.h, y = (I + D0 + C tau) B - P w, P = [b0 K c_b
 * G1 G2], w = [1; u; tau; a'_1; a'_2] (the enabled inputs, normalised as in
 * the filter: tau = (T - T0) / temp_scale_C, a'_j = a_j / aux_scale[j]),
 * C = diag(c_D). c_b and G are biases with an input, exactly like a K
 * column: the linear step treats the inputs v = (u, tau, a'_1, a'_2) alike
 * (M = (I + D) [K c_b G], g and Q over all of them), so with c_b and G the
 * centred TWOSTEP estimate is still exact for the noise-free data.
 *
 * c_D multiplies the reading, not a bias: |y|^2 gains
 *
 *     -tau B^T (A0 C + C A0) B - tau^2 B^T C^2 B + 2 tau B^T C P w,
 *
 * whose regressors (F1: tau times the six E patterns, F2: tau^2 B_i^2, CP:
 * 2 tau B_i w_k) are accumulated with the others. The linear step leaves
 * them out (c_D starts at its configured initial value: C tau is about
 * 1e-3, a second-order effect on the other linear parameters), and the
 * Gauss-Newton refinement fits c_D with every other state on the full
 * statistics: theta(x) includes F1, F2, CP, still quadratic in x, so the
 * refinement and its covariance F^-1 are exact for c_D as for the other
 * states. Why not leave c_D at its prior: on temp_orbit (+/-0.3 % of scale
 * over the orbit) the unmodelled scale swing would be absorbed into c_b and
 * D and reported with a confident, wrong covariance; a second linear stage
 * would need the same statistics and would still not give the covariance.
 * Cost with every term and model 18: 84 linear parameters instead of 27
 * (magcal_batch_t 186 kB in float64, 93 kB in float32; a build with
 * MAGCAL_MAX_TERMS = 0, the firmware default, keeps the 27 and 34 / 17 kB,
 * 256 / 184 bytes more than before the terms). The telemetry noise of the inputs is not corrected (errors in
 * variables of T and a_j): at 0.1 C on a +/-15 C swing it attenuates the
 * coefficients by about 1e-5.
 *
 * Observability: a term is fitted only if its input varied. Before the
 * solve, the inputs of c_b, G1, G2 go through the same screen as the duty
 * channels (below): idle if the input's standard deviation over the
 * collected samples is below opts.min_temp_sd_C (temperature; default
 * 0.5 C, since a constant temperature still shows its telemetry noise,
 * which does not act on the field) or opts.min_aux_sd (auxiliary channel),
 * or if even the best case could not beat the prior sigma; dropped if it
 * moved only together with another input (Gram-Schmidt over the duties and
 * the term inputs together). c_D is dropped when the temperature is idle
 * (the same spread test, and the best-case variance
 * 5 var_nominal / (4 W |B|^4 s_tau^2) against its prior). After the solve a
 * term state with rho below opts.min_info_ratio drops its term and the
 * solve is repeated. A dropped term is held at its configured initial value
 * with its initial variance and no correlation (the filter loaded from the
 * solution keeps it as uncertain as before); magcal_batch_info_t names the
 * dropped terms (terms_dropped) and the idle ones (terms_idle), and
 * magcal_batch_get_estimate reports them not determined. With a constant
 * temperature T_c the bias then holds b0 + c_b (T_c - T0), D likewise: the
 * readings of the log are explained exactly. Terms are always dropped,
 * never refused (drop_idle_k concerns the duty channels only).
 *
 * With no term enabled every statistic, every step and every result are
 * those of the 9/12/18 models, bit for bit.
 *
 * ## Constant memory: how both steps get their data
 *
 * magcal_batch_add() folds each sample into weighted running means and
 * centred co-moments (West's weighted form of Welford's update) of the
 * augmented vector a = [l; z]: mean += (w / W) (a - mean),
 * C += w (a - mean_old)(a - mean_new)^T. No sample is stored.
 *
 * Step 1 (centred linear estimate): the |b|^2 term is a constant, so it
 * drops out of the centred problem, C_ll theta = C_lz (Cholesky). That is
 * exactly the centred TWOSTEP estimate. D is recovered from E by a Jacobi
 * eigen-decomposition E = U diag(s) U^T (at most MAGCAL_BATCH_JACOBI_SWEEPS
 * sweeps), D = U diag(sqrt(1 + s_i) - 1) U^T, b = (I + D)^-1 c,
 * K = (I + D)^-1 M (model 12 keeps its diagonal).
 *
 * Step 2 (Gauss-Newton on the full likelihood, weights fixed): the cost
 *
 *     J(x) = sum_k w_k (z_k - l_k^T theta(x) + beta(x))^2
 *          = [theta; -1]^T C [theta; -1] + W (zbar - lbar^T theta + beta)^2
 *
 * depends on the samples only through C, the means and W, so every
 * iteration runs on the stored statistics: with T = d theta / dx (exact
 * by central differences, theta is quadratic in x) and q = T^T lbar - d beta/dx,
 *
 *     F = T^T C_ll T + W q q^T,
 *     F dx = T^T (C_lz - C_ll theta) + W q (zbar - lbar^T theta + beta).
 *
 * This removes the centring bias of step 1 and gives the covariance
 * F^-1 (normalised units; converted to nT on output), i.e. the inverse of
 * the Fisher information of the data at the estimate. It runs at most
 * MAGCAL_BATCH_MAX_ITER iterations, stopping when dx^T F dx is below
 * 1e-4 (a step of 1 % of a sigma).
 *
 * ## Errors in variables
 *
 * The regressors are built from the noisy B, so the centred co-moments
 * contain the noise covariance of each sample's entries; left in, it biases
 * the scale factors by about -(sigma/|H|)^2 times a geometry factor (-1.7
 * sigma at 1,000 nT noise, -0.2 sigma at 100 nT, 6,000 samples). The
 * accumulator keeps, apart from C, the weighted sum of an unbiased estimate
 * of that covariance (adjusted least squares: alpha(B)^T Sigma alpha(B) -
 * 2 tr(G Sigma G Sigma) per pair of noisy entries, see src/magcal_batch.c)
 * and subtracts it for the solve; -B_i^2 + sigma_i^2 replaces -B_i^2 in the
 * means. Sigma is the configured sensor noise.
 *
 * ## Degenerate data
 *
 * The determination of parameter j is rho_j = 1 / (F_jj (F^-1)_jj) in
 * (0, 1]: the share of the information on x_j not explained by the other
 * parameters (1 - R^2 of its Jacobian column on the others). If the
 * smallest rho over b and D is below opts.min_info_ratio the solve returns
 * MAGCAL_BATCH_ERR_ROTATION (too little rotation / field change): there is
 * no partial answer to give. The same groups are tested on the linear step
 * (scaled Cholesky pivots of C_ll, which are the same kind of ratio for
 * the linear parameters), so the status is reported before a meaningless
 * refinement is attempted.
 *
 * ## Torquer channels that never move: dropped, not refused
 *
 * A duty channel j that does not vary leaves column j of K (K_1j..K_3j,
 * or K_jj in model 12) unobservable: K_j u_j is a second constant bias.
 * With opts.drop_idle_k (default 1) the solve drops such columns, solves
 * the rest and returns MAGCAL_OK; magcal_batch_info_t.k_dropped names them
 * (bit j = duty channel j, i.e. coil j + 1), k_idle says which of those
 * never moved. A channel is dropped when, with s_j^2 the weighted variance
 * of u_j over the collected samples (duty full scale 1),
 *
 *   - it never moved: s_j < MAGCAL_BATCH_IDLE_DUTY_SD, or the data could
 *     not determine an entry of its column better than the prior even in
 *     the best case: sqrt(3 var_nominal / (|B|^2 4 W s_j^2)) (normalised)
 *     above cfg.init_k_sigma_nT (k_idle);
 *   - or it moved only together with the others: its variance left after
 *     projecting on the channels kept so far (taken in order of decreasing
 *     variance, a Gram-Schmidt rank test of the duty covariance) is below
 *     opts.min_info_ratio times s_j^2, or fails the prior test above;
 *   - or, after these screens, the solve itself finds the column not
 *     determined (a pivot of its M entries, or rho of one of its K states,
 *     below opts.min_info_ratio): that channel is dropped and the solve
 *     repeated (at most three times).
 *
 * A dropped column is held at its prior (cfg.init_K_nT) in the solution;
 * its covariance rows are zero except the diagonal, the prior variance
 * cfg.init_k_sigma_nT^2, so the filter loaded from it keeps the column as
 * uncertain as before rather than confidently at its prior. While u_j
 * stays at a constant c_j the bias absorbs (K_j - K_j,prior) c_j (exact for
 * the readings of the log: an idle coil at 0 changes nothing). A column
 * dropped because it moved with another is absorbed by that one (only the
 * combination is observable). Collinear nuisance terms of the linear step
 * (g, Q: e.g. u_j^2 = u_j for on/off duties) are left out of the linear
 * solve silently; they are not states. With opts.drop_idle_k = 0 the solve
 * refuses as before with MAGCAL_BATCH_ERR_TORQUER.
 *
 * ## Precision
 *
 * The statistics are accumulated in normalised units, centred, with weights
 * divided by the nominal weight of the configured noise, so in float32 the
 * entries are of order 1 to N. Measured float32 against float64 (model 18,
 * bench_batch_precision): largest estimate difference 0.002 sigma at 3,000
 * samples, 0.005 at 11,400, 0.03 at 50,000, 0.3 at 200,000 (the rounding of
 * the running sums grows with N): keep n_collect at or below ~50,000 in
 * float32. Sigmas agree to 1e-5. The residual cost is never evaluated from
 * the moments (in float32 it cancels catastrophically); no step needs it.
 *
 * ## Rules
 *
 * All storage is in the caller-owned magcal_batch_t (no heap, no globals,
 * no recursion, small stack). Every function returns a magcal_status_t:
 * MAGCAL_OK, the call errors of magcal.h, the MAGCAL_REJ_* input checks of
 * magcal_step (for magcal_batch_add), or one of the MAGCAL_BATCH_ERR_* codes
 * (range -80 .. -89 of magcal/magcal_status.h, which documents them;
 * magcal_status_str() names them).
 */
#ifndef MAGCAL_MAGCAL_BATCH_H
#define MAGCAL_MAGCAL_BATCH_H

#include <stdint.h>

#include "magcal/magcal.h"

#ifdef __cplusplus
extern "C" {
#endif

/** Term columns compiled in (MAGCAL_MAX_TERM_STATES_COMPILED / 3). */
#define MAGCAL_BATCH_TERMS_COMPILED ((MAGCAL_MAX_TERM_STATES_COMPILED) / 3)
/** Largest number of inputs of the linear step: the duty channels and the
 *  inputs of c_b, G1, G2 (T, a1, a2). */
#define MAGCAL_BATCH_MAX_INPUTS                                                                                        \
    (((MAGCAL_MAX_MODEL) > 9 ? 3 : 0) + ((MAGCAL_BATCH_TERMS_COMPILED) > 3 ? 3 : (MAGCAL_BATCH_TERMS_COMPILED)))
/** Linear parameters with nv inputs: E 6, c 3, M 3 nv, g nv, Q nv (nv + 1) / 2. */
#define MAGCAL_BATCH_LIN_OF(nv) (9 + 4 * (nv) + (nv) * ((nv) + 1) / 2)
/** Entries of the c_D block: F1 6, F2 3, CP 3 (1 + nv). */
#define MAGCAL_BATCH_CD_OF(nv) (12 + 3 * (nv))
/** Largest number of linear parameters theta and of augmented entries [l; z]
 *  (27 and 9 without terms; 84 with every term and model 18). */
#define MAGCAL_BATCH_MAX_LIN                                                                                           \
    (MAGCAL_BATCH_LIN_OF(MAGCAL_BATCH_MAX_INPUTS) +                                                                    \
     ((MAGCAL_BATCH_TERMS_COMPILED) > 0 ? MAGCAL_BATCH_CD_OF(MAGCAL_BATCH_MAX_INPUTS) : 0))
#define MAGCAL_BATCH_MAX_AUG (MAGCAL_BATCH_MAX_LIN + 1)
/** Largest linear step (the c_D block is never in it; 27 and 9 without
 *  terms) and so the side of the solve workspace (also >= the states). */
#define MAGCAL_BATCH_MAX_SOLVE MAGCAL_BATCH_LIN_OF(MAGCAL_BATCH_MAX_INPUTS)
/** Largest number of entries of [l; z] that carry sensor noise (E, c, M,
 *  the c_D block, z). */
#define MAGCAL_BATCH_MAX_NOISY                                                                                         \
    (10 + 3 * (MAGCAL_BATCH_MAX_INPUTS) +                                                                              \
     ((MAGCAL_BATCH_TERMS_COMPILED) > 0 ? MAGCAL_BATCH_CD_OF(MAGCAL_BATCH_MAX_INPUTS) : 0))
/** State groups of the determinations (bias, D, K, c_b, c_D, G). */
#define MAGCAL_BATCH_GROUPS 6
/** Input channels of the drop masks: duties 0..2, T (c_b), a1, a2, c_D. */
#define MAGCAL_BATCH_CHANNELS 7
/** Jacobi sweeps of the 3x3 eigen-decomposition (converges in 4-6). */
#define MAGCAL_BATCH_JACOBI_SWEEPS 12
/** Gauss-Newton iterations at most (the stop on dx^T F dx is 1e-4). */
#define MAGCAL_BATCH_MAX_ITER 10
/** A duty channel whose standard deviation over the collected samples is
 *  below this (duty full scale 1; a 10-bit PWM step) never moved. */
#define MAGCAL_BATCH_IDLE_DUTY_SD MAGCAL_R(1e-3)

/** Phases of the warm start (magcal_batch_step). */
typedef enum magcal_batch_phase {
    MAGCAL_BATCH_COLLECTING = 0, /**< samples go to the batch and to the (cold) filter. */
    MAGCAL_BATCH_LOADED = 1,     /**< the batch estimate was loaded into the filter. */
    MAGCAL_BATCH_FAILED =
        2 /**< the filter refused the solution (magcal_load_covariance); it goes on with its own estimate. */
} magcal_batch_phase_t;

/** Options. magcal_batch_options_default() gives the documented defaults. */
typedef struct magcal_batch_options {
    /** Warm start: samples to collect before solving (magcal_batch_step). Default 3000. */
    uint32_t n_collect;
    /** Fewest accepted samples magcal_batch_solve works with. Default 100. */
    uint32_t min_samples;
    /** Smallest determination rho (see the file comment) per group. Default 1e-3. */
    magcal_real_t min_info_ratio;
    /** Warm start: skip samples the running filter, once converged, gated out as outliers. Default 1. */
    uint8_t skip_filter_outliers;
    /** Drop the K columns of duty channels that never move or are not
     *  independently excited (file comment) instead of refusing with
     *  MAGCAL_BATCH_ERR_TORQUER. Default 1. (Terms are always dropped.) */
    uint8_t drop_idle_k;
    /** Least standard deviation of the temperature over the collected
     *  samples for c_b and c_D to be fitted, C. Default 0.5 (a few times a
     *  typical telemetry noise, which does not act on the field). */
    magcal_real_t min_temp_sd_C;
    /** Least standard deviation of an auxiliary channel for its G to be
     *  fitted, in the channel's units. Default 1e-3. */
    magcal_real_t min_aux_sd;
} magcal_batch_options_t;

/** Diagnostics of the last solve. */
typedef struct magcal_batch_info {
    uint32_t accepted;            /**< samples folded into the statistics. */
    uint32_t rejected;            /**< samples refused by the input checks. */
    uint32_t iterations;          /**< Gauss-Newton iterations run. */
    magcal_status_t solve_status; /**< last result of magcal_batch_solve (MAGCAL_BATCH_ERR_NOT_SOLVED before). */
    magcal_batch_phase_t phase;
    magcal_real_t rho_bias;  /**< smallest determination over b (refined; linear step if it failed there). */
    magcal_real_t rho_d;     /**< over D. */
    magcal_real_t rho_k;     /**< over K (1 for model 9), over the columns kept. */
    magcal_real_t last_step; /**< dx^T F dx of the last iteration. */
    /** K columns left out of the last solve, bit j = duty channel j (coil
     *  j + 1); 0 for model 9. Held at the prior with the prior variance. */
    uint8_t k_dropped;
    /** The dropped columns whose duty never moved (subset of k_dropped);
     *  the others moved only with other channels or were not determined. */
    uint8_t k_idle;
    /** Standard deviation of each duty channel over the collected samples (0 for model 9). */
    magcal_real_t duty_sd[3];
    /** Terms (MAGCAL_TERM_* bits) held at their prior with the prior
     *  variance: their input did not vary enough, moved only with another
     *  input, or the solve found them not determined. */
    uint8_t terms_dropped;
    /** The dropped terms whose input did not vary (spread below
     *  opts.min_temp_sd_C / min_aux_sd, or too small to beat the prior). */
    uint8_t terms_idle;
    /** Smallest determination over the term states kept (1 if none). */
    magcal_real_t rho_terms;
    /** Standard deviation of the temperature (C) and of the auxiliary
     *  channels (their units) over the collected samples (0 when not used). */
    magcal_real_t temp_sd_C;
    magcal_real_t aux_sd[2];
} magcal_batch_info_t;

/**
 * The batch accumulator and solver. Caller-owned; members are private.
 * sizeof(magcal_batch_t) is printed by bench/accuracy.
 */
typedef struct magcal_batch {
    uint32_t magic;
    uint8_t n; /* states of the model and the terms */
    uint8_t p; /* linear parameters */
    uint8_t prev_duty_valid;
    uint8_t phase;
    magcal_config_t cfg;
    magcal_batch_options_t opt;
    magcal_real_t inv_norm;
    magcal_real_t noise_var[3]; /* normalised */
    magcal_real_t trace_sigma;  /* tr(Sigma), normalised */
    magcal_real_t trace_sigma2; /* tr(Sigma^2) */
    magcal_real_t w_nominal;    /* weight of a nominal sample; weights are stored divided by it */
    magcal_real_t prev_duty[3];
    uint32_t accepted, rejected, iterations;
    magcal_status_t solve_status;
    magcal_real_t rho[MAGCAL_BATCH_GROUPS]; /* per state group */
    magcal_real_t last_step;
    /* layout (magcal_batch_init) */
    magcal_layout_t lay;                      /* the filter's state layout of cfg.model and cfg.aux.terms */
    uint8_t n_model;                          /* states of the model alone */
    uint8_t terms;                            /* cfg.aux.terms */
    uint8_t nv;                               /* inputs of the linear step */
    uint8_t nz;                               /* noisy entries of [l; z] */
    uint8_t lin_m, lin_g, lin_q, lin_cd;      /* offsets of M, g, Q and the c_D block */
    uint8_t vch[MAGCAL_BATCH_MAX_INPUTS + 1]; /* channel of each input */
    int8_t vpos[MAGCAL_BATCH_CHANNELS];       /* input of each channel, -1 if none */
    int8_t tidx[4];                           /* first state of each term, -1 if not enabled */
    uint8_t nz_idx[MAGCAL_BATCH_MAX_NOISY];   /* entry of [l; z] of each noisy entry */
    uint8_t nz_kind[MAGCAL_BATCH_MAX_NOISY];  /* its E pattern, z or linear */
    uint8_t nz_pow[MAGCAL_BATCH_MAX_NOISY];   /* its power of tau */
    uint8_t drop;                             /* channels dropped (bit mask of MAGCAL_BATCH_CHANNELS) */
    uint8_t idle;                             /* of which idle */
    uint8_t lin_off[MAGCAL_BATCH_MAX_LIN];    /* linear parameters left out of the linear step */
    magcal_real_t duty_sd[3];
    magcal_real_t in_mean[3], in_m2[3], in_sd[3]; /* temperature (C), aux1, aux2 (units) */
    uint8_t act[MAGCAL_BATCH_MAX_LIN];            /* linear parameters in the linear step */
    /* sufficient statistics */
    magcal_real_t wsum;                                             /* W */
    magcal_real_t mean[MAGCAL_BATCH_MAX_AUG];                       /* [lbar; zbar] */
    magcal_real_t com[MAGCAL_BATCH_MAX_AUG * MAGCAL_BATCH_MAX_AUG]; /* C, row-major, lower triangle authoritative */
    magcal_real_t
        eiv[MAGCAL_BATCH_MAX_NOISY * MAGCAL_BATCH_MAX_NOISY]; /* errors-in-variables correction of C, noisy entries */
    /* solution */
    magcal_real_t x[MAGCAL_MAX_STATES];                       /* normalised state */
    magcal_real_t cov[MAGCAL_MAX_STATES * MAGCAL_MAX_STATES]; /* F^-1, normalised */
    /* workspace (kept here, not on the stack) */
    magcal_real_t work_a[MAGCAL_BATCH_MAX_SOLVE * MAGCAL_BATCH_MAX_SOLVE];
    magcal_real_t work_l[MAGCAL_BATCH_MAX_SOLVE * MAGCAL_BATCH_MAX_SOLVE];
    magcal_real_t tjac[MAGCAL_BATCH_MAX_AUG * MAGCAL_MAX_STATES]; /* [T; d beta/dx], (p + 1) x n */
    magcal_real_t ct[MAGCAL_BATCH_MAX_LIN * MAGCAL_MAX_STATES];   /* C_ll T */
    magcal_real_t theta[MAGCAL_BATCH_MAX_AUG];
    magcal_real_t theta_p[MAGCAL_BATCH_MAX_AUG];
    magcal_real_t theta_m[MAGCAL_BATCH_MAX_AUG];
    magcal_real_t vec[MAGCAL_BATCH_MAX_AUG];
    magcal_real_t
        alpha[MAGCAL_BATCH_MAX_NOISY * 3]; /* noise gradients of one sample (errors-in-variables correction) */
    magcal_real_t rhs[MAGCAL_MAX_STATES];
} magcal_batch_t;

/**
 * Fill opts with the defaults documented in magcal_batch_options_t.
 * @return MAGCAL_OK or MAGCAL_ERR_NULL.
 */
magcal_status_t magcal_batch_options_default(magcal_batch_options_t *opts);

/**
 * Validate the filter configuration cfg exactly as magcal_init does (the
 * batch uses the model, lag, normalisation, noise, reference sigma, bounds
 * and input ranges) and the options, and start empty. opts may be NULL for
 * the defaults.
 * @return MAGCAL_OK, MAGCAL_ERR_NULL, a MAGCAL_ERR_CFG_* code (as
 *         magcal_init; MAGCAL_ERR_CFG_TERMS also for terms in a build
 *         without term states, MAGCAL_MAX_TERMS 0, whose batch arrays
 *         cannot hold them), or MAGCAL_ERR_ARG for invalid options
 *         (min_info_ratio not in (0, 1), min_samples or n_collect of 0).
 */
magcal_status_t magcal_batch_init(magcal_batch_t *batch, const magcal_config_t *cfg,
                                  const magcal_batch_options_t *opts);

/**
 * Empty the statistics and the solution (configuration kept).
 * @return MAGCAL_OK, MAGCAL_ERR_NULL, MAGCAL_ERR_NOT_INIT.
 */
magcal_status_t magcal_batch_reset(magcal_batch_t *batch);

/**
 * Fold one sample into the statistics (O(p^2) operations, no storage).
 * The duty lag is applied as in magcal_step. Time is not used.
 * @return MAGCAL_OK (sample used), MAGCAL_ERR_NULL, MAGCAL_ERR_NOT_INIT, or
 *         the MAGCAL_REJ_* code of the failed input check (B not finite or
 *         saturated, duty, reference magnitude or sigma invalid, no duty
 *         history with lag 1), or MAGCAL_REJ_NUMERIC when the sample's
 *         weight is not finite and positive (e.g. a per-sample reference
 *         sigma so large that its inverse square underflows); with terms
 *         enabled, MAGCAL_REJ_AUX_MISSING (an enabled term's input is NaN:
 *         the batch does not hold the last value as the filter does) or
 *         MAGCAL_REJ_AUX_RANGE (infinite or outside cfg.aux's ranges). A
 *         refused sample changes nothing but the duty history and the
 *         rejected count.
 */
magcal_status_t magcal_batch_add(magcal_batch_t *batch, const magcal_sample_t *sample);

/**
 * Solve (linear step, then Gauss-Newton on the stored statistics) and
 * write the calibration and its covariance in physical units (n x n
 * row-major, state order of magcal.h, n = model + 3 per enabled term; the
 * terms nT/C, 1/C, nT per unit) into cal and cov, so that
 * magcal_load_covariance takes them directly.
 * The statistics are kept: more samples may be added and solved again.
 * cov may be NULL (cov_len is then ignored).
 * @return MAGCAL_OK, MAGCAL_ERR_NULL, MAGCAL_ERR_NOT_INIT, MAGCAL_ERR_ARG
 *         (cov_len < n * n), MAGCAL_BATCH_ERR_TOO_FEW, _ROTATION, _TORQUER
 *         (only with opts.drop_idle_k = 0), _NONPHYSICAL, _NUMERIC. On an
 *         error cal and cov are not written. MAGCAL_OK may come with K
 *         columns dropped (magcal_batch_get_info: k_dropped).
 */
magcal_status_t magcal_batch_solve(magcal_batch_t *batch, magcal_calibration_t *cal, magcal_real_t *cov,
                                   uint32_t cov_len);

/**
 * The last successful solution as an estimate with one-sigma values
 * (converged is set to 1; terms and determined as the filter reports them:
 * a dropped term is not determined).
 * @return MAGCAL_OK, MAGCAL_ERR_NULL, MAGCAL_ERR_NOT_INIT, MAGCAL_BATCH_ERR_NOT_SOLVED.
 */
magcal_status_t magcal_batch_get_estimate(const magcal_batch_t *batch, magcal_estimate_t *est);

/**
 * Load the last successful solution with its full covariance into a
 * filter initialised with the same model (magcal_load_covariance). The
 * batch's workspace is used for the conversion; the solution is kept.
 * @return MAGCAL_OK, MAGCAL_ERR_NULL, MAGCAL_ERR_NOT_INIT (either object),
 *         MAGCAL_ERR_ARG (different model), MAGCAL_BATCH_ERR_NOT_SOLVED, or
 *         the code of magcal_load_covariance.
 */
magcal_status_t magcal_batch_load(magcal_batch_t *batch, magcal_filter_t *filt);

/**
 * Warm start. While collecting, each sample goes to magcal_step (the cold
 * filter keeps its clock and duty history and is the fallback) and, if
 * the filter found it a usable measurement (and, with skip_filter_outliers,
 * the filter is not both converged and gating it out as an outlier), to
 * magcal_batch_add. When
 * opts.n_collect samples are in, the batch is solved and loaded into the
 * filter, replacing the filter's estimate from the same data (no sample
 * is counted twice). If the solve fails (degenerate data so far, e.g. slow
 * rotation), collection goes on and the solve is tried again at every
 * further n_collect accepted samples, on all the data since the start;
 * the cold filter runs meanwhile. If the filter refuses the solution the
 * phase becomes MAGCAL_BATCH_FAILED and the filter simply continues.
 * After LOADED or FAILED every call is magcal_step.
 * @return the status of magcal_step for this sample (the batch outcome is
 *         in magcal_batch_get_info), or MAGCAL_ERR_NULL/MAGCAL_ERR_NOT_INIT.
 */
magcal_status_t magcal_batch_step(magcal_batch_t *batch, magcal_filter_t *filt, const magcal_sample_t *sample,
                                  magcal_result_t *result);

/**
 * Diagnostics (counts, phase, last solve status, determinations, the K
 * columns dropped and the duty spreads).
 * @return MAGCAL_OK, MAGCAL_ERR_NULL, MAGCAL_ERR_NOT_INIT.
 */
magcal_status_t magcal_batch_get_info(const magcal_batch_t *batch, magcal_batch_info_t *info);

/** Same as magcal_status_str() (every code has one name table); kept for
 *  existing callers. Never NULL. */
const char *magcal_batch_status_str(magcal_status_t status);

#ifdef __cplusplus
}
#endif

#endif /* MAGCAL_MAGCAL_BATCH_H */
