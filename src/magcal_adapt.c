/* SPDX-License-Identifier: Apache-2.0 */
/* Self-checks and adaptation of the float filter: the reading (spike) test,
 * the bias-jump test, the noise-scale, drift and lag adaptation, and the
 * model-fit statistics. magcal_adapt_int.h says who calls what; the header
 * magcal.h documents the configuration fields. */
#include "magcal_adapt_int.h"

#include <stddef.h>
#include <string.h>

#include "magcal_model.h"
#include "magcal_real.h"

/* The reading test compares the reading with its extrapolation from the
 * three before it, y_k - (3 y_k-1 - 3 y_k-2 + y_k-3): the third difference,
 * zero for any field that turns with a constant angular acceleration and
 * 20 sigma^2 per axis for white noise. */
#define D3_NOISE_GAIN MAGCAL_R(20.0)
/* The second difference, y_k - (2 y_k-1 - y_k-2): 6 sigma^2 per axis. */
#define D2_NOISE_GAIN MAGCAL_R(6.0)
/* Window of the running mean square of the third difference (samples). */
#define D3_WINDOW MAGCAL_R(100.0)
/* Spacing changes above this fraction restart the reading history. */
#define DT_TOLERANCE MAGCAL_R(0.01)
/* After a step the bias sigma opens by this fraction of the step's size
 * (besides the noise of its estimate): what the readings show as a step
 * is the bias's only as far as the field and the torquers did not move. */
#define STEP_SHIFT_SIGMA MAGCAL_R(0.25)
/* spike_run after a flag raised before the history was ever found
 * consistent: the next reading cannot make it a step. */
#define SPIKE_UNVERIFIED 2u
/* The sample after a spike is extrapolated from the extrapolation that
 * stood in for it: 6 h0 - 8 h1 + 3 h2, noise gain 110 against 20 (third
 * difference); 3 h0 - 2 h1, 14 against 6 (second). The consistency of
 * its deviation with the flagged one is judged against that much more. */
#define AFTER_SPIKE_GAIN3 MAGCAL_R(5.5)
#define AFTER_SPIKE_GAIN2 MAGCAL_R(2.33)
/* Two deviations belong to one step if they differ by less than this
 * fraction of the first (squared) and by less than the test threshold. */
#define STEP_CONSISTENCY MAGCAL_R(0.25)
/* Readings before a flagged one that late_spike may find to be the
 * spike instead (three in a third difference's window). */
#define LATE_CANDIDATES 3

/* Innovations fed to the jump and drift tests are clipped to this many
 * sigmas: a single wild sample cannot make a jump, a run of them can. */
#define JUMP_CLIP MAGCAL_R(4.0)
/* On a jump the bias variance opens by JUMP_OPEN_FACTOR |d|^2 plus the
 * trace of the estimate's covariance, equally on every axis: from a few
 * samples only the component along the field is known, so the jump's
 * direction is left to the filter. */
#define JUMP_OPEN_FACTOR MAGCAL_R(2.0)

/* Noise scale: the mean absolute normalised innovation, clipped at
 * NOISE_CLIP sigmas, is E min(|x|, 3) = 0.7971 for x ~ N(0, 1) (the clip
 * keeps outliers from inflating the scale). */
#define NOISE_CLIP MAGCAL_R(3.0)
#define NOISE_CLIPPED_MEAN MAGCAL_R(0.7971)
/* Shortest averaging window of the scale (samples), at the start. */
#define NOISE_FIRST_WINDOW 20u
/* The covariance follows the scale when it has moved by 2 %. */
#define P_RESCALE_BAND MAGCAL_R(0.02)

/* Drift: the bias (and D) random walk grows by 1/DRIFT_GROW_SAMPLES per
 * sample while the drift test sees an offset (statistic above DRIFT_UP)
 * and decays ten times slower while it sees none (below DRIFT_DOWN). */
#define DRIFT_UP MAGCAL_R(10.0)
#define DRIFT_DOWN MAGCAL_R(3.0)
#define DRIFT_GROW_SAMPLES MAGCAL_R(600.0)
#define DRIFT_DECAY_SAMPLES MAGCAL_R(6000.0)
#define S_PER_H MAGCAL_R(3600.0)
/* The drift rate reported is averaged over this many drift windows. */
#define DRIFT_RATE_WINDOWS MAGCAL_R(2.0)

/* Model fit: the statistics count only after this many converged
 * innovations; an innovation enters them clipped at FIT_CLIP sigmas. */
#define FIT_MIN_SAMPLES 300u
#define FIT_CLIP MAGCAL_R(3.0)
/* The noise scale is at its limit above this fraction of it. */
#define NOISE_AT_LIMIT MAGCAL_R(0.999)

#define HAVE_FIT_PREV 0x2u
#define HAVE_BIAS_PREV 0x4u
/* The reading test: a step waits for the next reading; a reading of the
 * history passed an armed test. */
#define STEP_PENDING 0x8u
#define TREND_VERIFIED 0x10u
/* The last reading entered the history without a test (magcal_adapt_innovation
 * drops it if the gate rejects it). */
#define READING_UNJUDGED 0x20u
/* The last reading was found consistent with the ones before it
 * (magcal_adapt_judged). */
#define READING_JUDGED 0x40u
/* The flagged reading was judged by the third difference (its deviation
 * is the third difference of the four readings ending with it). */
#define SPIKE_ORDER3 0x80u
#define SPIKE_ORDER2 0x100u
/* late_spike found an older reading to be the spike: counted once this
 * reading's innovation passes the gate (two spikes in a row, the second
 * about 2-3 times the first, look the same to the readings alone). */
#define LATE_PENDING 0x200u
/* hist_real bits: the reading in that slot of the history is a reading
 * the filter used (not the extrapolation that stood in for a spike). */
#define HIST_REAL_MASK 0x7u

/* Defaults of the settings (magcal_config_t documents them). */
#define DEF_JUMP_WINDOW 30u
#define DEF_JUMP_THRESHOLD MAGCAL_R(40.0)
#define DEF_SPIKE_THRESHOLD MAGCAL_R(5.0)
#define DEF_NOISE_WINDOW 300u
#define DEF_NOISE_SCALE_MIN MAGCAL_R(0.5)
#define DEF_NOISE_SCALE_MAX MAGCAL_R(10.0)
#define DEF_DRIFT_WINDOW 1800u
#define DEF_DRIFT_RW_MAX MAGCAL_R(300.0)
#define DEF_FIT_WINDOW 500u
#define DEF_FIT_LAG_LLR MAGCAL_R(25.0)
#define DEF_FIT_AUTOCORR MAGCAL_R(0.5)
#define DEF_STUCK_RUN 10u

/* Their validation limits. */
#define LIM_JUMP_WINDOW 100000u
#define LIM_SPIKE_MIN MAGCAL_R(2.0)
#define LIM_NOISE_WINDOW 100000u
#define LIM_NOISE_SCALE_MAX MAGCAL_R(100.0)
#define LIM_LONG_WINDOW 1000000u
#define LIM_DRIFT_RW_MAX MAGCAL_R(1e4)
/* A run of one reading is every reading; runs longer than this are no
 * longer a test. */
#define LIM_STUCK_RUN_MIN 2u
#define LIM_STUCK_RUN_MAX 100000u

void magcal_adapt_defaults(magcal_config_t *cfg)
{
    cfg->jump_window = DEF_JUMP_WINDOW;
    cfg->jump_threshold = DEF_JUMP_THRESHOLD;
    cfg->spike_threshold = DEF_SPIKE_THRESHOLD;
    cfg->stuck_run = DEF_STUCK_RUN;
    cfg->noise_window = DEF_NOISE_WINDOW;
    cfg->noise_scale_min = DEF_NOISE_SCALE_MIN;
    cfg->noise_scale_max = DEF_NOISE_SCALE_MAX;
    cfg->drift_window = DEF_DRIFT_WINDOW;
    cfg->drift_rw_max = DEF_DRIFT_RW_MAX;
    cfg->fit_window = DEF_FIT_WINDOW;
    cfg->fit_lag_llr = DEF_FIT_LAG_LLR;
    cfg->fit_autocorr = DEF_FIT_AUTOCORR;
}

static int finite_in(magcal_real_t v, magcal_real_t lo, magcal_real_t hi)
{
    return magcal_finite(v) && v >= lo && v <= hi;
}

magcal_status_t magcal_adapt_config_check(const magcal_config_t *c)
{
    if (c->jump_window > LIM_JUMP_WINDOW || !magcal_finite(c->jump_threshold) || c->jump_threshold < MAGCAL_R(1.0)) {
        return MAGCAL_ERR_CFG_ADAPT_JUMP;
    }
    if (!magcal_finite(c->spike_threshold) || c->spike_threshold < MAGCAL_R(0.0) ||
        (c->spike_threshold > MAGCAL_R(0.0) && c->spike_threshold < LIM_SPIKE_MIN)) {
        return MAGCAL_ERR_CFG_ADAPT_SPIKE;
    }
    if ((c->stuck_run != 0u && c->stuck_run < LIM_STUCK_RUN_MIN) || c->stuck_run > LIM_STUCK_RUN_MAX) {
        return MAGCAL_ERR_CFG_ADAPT_SPIKE;
    }
    if (c->noise_window > LIM_NOISE_WINDOW || !finite_in(c->noise_scale_min, MAGCAL_R(0.0), MAGCAL_R(1.0)) ||
        !(c->noise_scale_min > MAGCAL_R(0.0)) || !finite_in(c->noise_scale_max, MAGCAL_R(1.0), LIM_NOISE_SCALE_MAX)) {
        return MAGCAL_ERR_CFG_ADAPT_NOISE;
    }
    if (c->drift_window > LIM_LONG_WINDOW || !finite_in(c->drift_rw_max, MAGCAL_R(1.0), LIM_DRIFT_RW_MAX)) {
        return MAGCAL_ERR_CFG_ADAPT_DRIFT;
    }
    if (c->fit_window == 0u || c->fit_window > LIM_LONG_WINDOW || !magcal_finite(c->fit_lag_llr) ||
        c->fit_lag_llr < MAGCAL_R(1.0) || !(c->fit_autocorr > MAGCAL_R(0.0)) || !(c->fit_autocorr <= MAGCAL_R(1.0))) {
        return MAGCAL_ERR_CFG_ADAPT_FIT;
    }
    return MAGCAL_OK;
}

static magcal_real_t clip(magcal_real_t v, magcal_real_t lim)
{
    if (v > lim) {
        return lim;
    }
    return (v < -lim) ? -lim : v;
}

/* Exponential forgetting factor of a window of w samples: 1 - 1/w. */
static magcal_real_t forget(uint32_t w)
{
    return MAGCAL_R(1.0) - MAGCAL_R(1.0) / (magcal_real_t)w;
}

void magcal_adapt_reset(magcal_adapt_state_t *a, uint8_t duty_lag)
{
    memset(a, 0, sizeof(*a));
    a->noise_scale = MAGCAL_R(1.0);
    a->noise_scale_p = MAGCAL_R(1.0);
    a->bias_q_scale = MAGCAL_R(1.0);
    a->lag = (duty_lag == 1u) ? (uint32_t)1u : (uint32_t)0u;
}

void magcal_adapt_restart(magcal_adapt_state_t *a)
{
    a->n_hist = 0u;
    a->spike_run = 0u;
    a->flags &= ~(STEP_PENDING | TREND_VERIFIED);
}

int magcal_adapt_stuck(magcal_adapt_state_t *a, const magcal_config_t *cfg, const magcal_real_t b_nT[3])
{
    if (cfg->stuck_run == 0u) {
        return 0;
    }
    /* Exact equality on purpose: a working sensor's noise changes at least
     * one component between two samples, a stuck one repeats its bits. */
    const int same =
        a->stuck_n > 0u && b_nT[0] == a->stuck_ref[0] && b_nT[1] == a->stuck_ref[1] && b_nT[2] == a->stuck_ref[2];
    if (!same) {
        memcpy(a->stuck_ref, b_nT, sizeof(a->stuck_ref));
        a->stuck_n = 1u;
        return 0;
    }
    if (a->stuck_n < cfg->stuck_run) {
        a->stuck_n++;
    }
    if (a->stuck_n < cfg->stuck_run) {
        return 0;
    }
    magcal_adapt_restart(a);
    return 1;
}

void magcal_adapt_loaded(magcal_adapt_state_t *a)
{
    a->noise_scale_p = MAGCAL_R(1.0);
}

/* Push a reading (or the stand-in of a spike: real 0) taken at a->t_us. */
static void push_entry(magcal_adapt_state_t *a, const magcal_real_t y[3], const magcal_real_t u[3], uint32_t real)
{
    memmove(a->hist[1], a->hist[0], 2u * sizeof(a->hist[0]));
    memmove(a->hist_u[1], a->hist_u[0], 2u * sizeof(a->hist_u[0]));
    memmove(&a->hist_t[1], &a->hist_t[0], 2u * sizeof(a->hist_t[0]));
    memcpy(a->hist[0], y, sizeof(a->hist[0]));
    memcpy(a->hist_u[0], u, sizeof(a->hist_u[0]));
    a->hist_t[0] = a->t_us;
    a->hist_real = ((a->hist_real << 1u) | real) & HIST_REAL_MASK;
    if (a->n_hist < 3u) {
        a->n_hist++;
    }
}

static void push_reading(magcal_adapt_state_t *a, const magcal_real_t y[3], const magcal_real_t u[3])
{
    push_entry(a, y, u, 1u);
}

static magcal_real_t sq3(const magcal_real_t v[3])
{
    return v[0] * v[0] + v[1] * v[1] + v[2] * v[2];
}

/* The duties of the last `depth` readings in the history equal u. */
static int same_duty(const magcal_adapt_state_t *a, const magcal_real_t u[3], uint32_t depth)
{
    int same = 1;
    for (uint32_t j = 0u; j < depth; ++j) {
        for (int i = 0; i < 3; ++i) {
            if (a->hist_u[j][i] != u[i]) {
                same = 0;
            }
        }
    }
    return same;
}

/* The extrapolation of the reading and of the duty from the history, of
 * the given order: 3: 3 h0 - 3 h1 + h2; 2: 2 h0 - h1. */
static void extrapolate(const magcal_real_t h[3][3], int order, magcal_real_t out[3])
{
    for (int i = 0; i < 3; ++i) {
        out[i] = (order == 3) ? MAGCAL_R(3.0) * h[0][i] - MAGCAL_R(3.0) * h[1][i] + h[2][i]
                              : MAGCAL_R(2.0) * h[0][i] - h[1][i];
    }
}

/* The order of the difference the reading test uses for this sample (0:
 * the test cannot judge it). The third difference when the history has
 * three readings and the torquer field cancels (duties unchanged over the
 * four samples, or the filter removes it: k known); else the second over
 * three samples on the same condition (the first readings, and the third
 * sample after a duty change without a known K). */
static int reading_order(const magcal_adapt_state_t *a, const magcal_real_t u[3], int k_known)
{
    if (a->n_hist >= 3u && (k_known || same_duty(a, u, 3u))) {
        return 3;
    }
    if (a->n_hist >= 2u && (k_known || same_duty(a, u, 2u))) {
        return 2;
    }
    return 0;
}

/* The running mean square of the difference of an order and its floor:
 * white noise, 20 sigma^2 (third) or 6 sigma^2 (second difference) per
 * axis, scaled by the learnt noise; the second difference also sees the
 * field turning, |B| w^2 dt^2 ~ |h0 - h1|^2 / |h0|, known from the last
 * two readings before the test has learnt its own scale. */
static magcal_real_t reading_ref(const magcal_adapt_state_t *a, int order, magcal_real_t noise_var)
{
    const magcal_real_t s2 = noise_var * a->noise_scale * a->noise_scale;
    if (order == 3) {
        const magcal_real_t floor3 = D3_NOISE_GAIN * s2;
        return (a->d3_ms > floor3) ? a->d3_ms : floor3;
    }
    magcal_real_t d1[3];
    for (int i = 0; i < 3; ++i) {
        d1[i] = a->hist[0][i] - a->hist[1][i];
    }
    const magcal_real_t h0 = sq3(a->hist[0]);
    const magcal_real_t turn = (h0 > MAGCAL_R(0.0)) ? sq3(d1) * sq3(d1) / h0 : MAGCAL_R(0.0);
    const magcal_real_t floor2 = D2_NOISE_GAIN * s2 + turn;
    return (a->d2_ms > floor2) ? a->d2_ms : floor2;
}

/* Two readings moved alike (last_jump holds the step): the filter moves
 * the bias by it at once (magcal_adapt_step_shift) and opens the bias
 * variance by the uncertainty of that estimate, the test's reference per
 * axis (ref_axis) plus STEP_SHIFT_SIGMA of the step's size squared, at
 * most max_open; the next reading confirms the move or undoes it. */
static int reading_step_tentative(magcal_adapt_state_t *a, magcal_real_t ref_axis, magcal_real_t max_open,
                                  magcal_real_t *open_var)
{
    magcal_real_t v = ref_axis + STEP_SHIFT_SIGMA * STEP_SHIFT_SIGMA * sq3(a->last_jump);
    if (v > max_open) {
        v = max_open;
    }
    *open_var = v;
    a->flags |= STEP_PENDING;
    return MAGCAL_READING_STEP_TENTATIVE;
}

/* A confirmed step: counted, the jump test starts anew. */
static int reading_step(magcal_adapt_state_t *a, const magcal_config_t *cfg)
{
    a->jumps++;
    a->holdoff = cfg->jump_window;
    memset(a->jump_A, 0, sizeof(a->jump_A));
    memset(a->jump_g, 0, sizeof(a->jump_g));
    memset(a->jump_graw, 0, sizeof(a->jump_graw));
    return MAGCAL_READING_STEP;
}

/* The reading after a flagged one, y_n, whose deviation D_a
 * (spike_dev) is the difference of the flagged reading's window: third,
 * c = (-1, 3, -3, 1) over y_n-4 .. y_n-1, or second, (1, -2, 1) over
 * y_n-3 .. y_n-1. dev, this reading's deviation from the stand-in, gives
 * the third difference D_b of y_n-3 .. y_n with the flagged reading as it
 * was: D_b = dev - 3 D_a. A single outlier e shows in both as c_a e and
 * c_b e; at the flagged reading D_b / D_a = -3, at an older reading of the
 * window the ratio of that reading's coefficients (table below). If D_b
 * = r D_a for an older reading (|D_b - r D_a|^2 within thr (1 + r^2), the
 * noise of the combination), that reading was the spike, not the flagged
 * one: it entered the history unjudged (the first readings, a duty change
 * without a known K) or judged against a reference it inflated itself.
 * It is counted as a late spike (its time kept for the report), the
 * history keeps the readings after it with the flagged one as it was, and
 * this reading is in family. */
static int late_spike(magcal_adapt_state_t *a, const magcal_real_t y[3], const magcal_real_t u[3],
                      const magcal_real_t dev[3], magcal_real_t thr)
{
    /* per order of the flag: D_b / D_a of an outlier at each older reading
     * of the window, and its slot in the history now (slot 3: the reading
     * has left it; slot 0 is the stand-in) */
    static const magcal_real_t ratio3[LATE_CANDIDATES] = {MAGCAL_R(0.0), MAGCAL_R(-1.0) / MAGCAL_R(3.0),
                                                          MAGCAL_R(-1.0)};
    static const uint32_t slot3[LATE_CANDIDATES] = {3u, 2u, 1u};
    static const magcal_real_t ratio2[LATE_CANDIDATES - 1] = {MAGCAL_R(-1.0), MAGCAL_R(-1.5)};
    static const uint32_t slot2[LATE_CANDIDATES - 1] = {2u, 1u};
    const int order3 = (a->flags & SPIKE_ORDER3) != 0u;
    const magcal_real_t *ratio = order3 ? ratio3 : ratio2;
    const uint32_t *slot = order3 ? slot3 : slot2;
    const int nc = order3 ? LATE_CANDIDATES : LATE_CANDIDATES - 1;
    /* (the caller judges this reading by the third difference: the
     * history is full; a flagged reading was judged by one order) */
    int best = -1;
    magcal_real_t best_q = MAGCAL_R(0.0);
    for (int j = 0; j < nc; ++j) {
        magcal_real_t r[3];
        for (int i = 0; i < 3; ++i) {
            r[i] = dev[i] - MAGCAL_R(3.0) * a->spike_dev[i] - ratio[j] * a->spike_dev[i];
        }
        const magcal_real_t q = sq3(r) / (MAGCAL_R(1.0) + ratio[j] * ratio[j]);
        const uint32_t bit = 1u << slot[j];
        if ((a->late_real & bit) != 0u && !(q > thr) && (best < 0 || q < best_q)) {
            best = j;
            best_q = q;
        }
    }
    if (best < 0) {
        return 0;
    }
    /* the flagged reading as it was (the stand-in plus its deviation) */
    for (int i = 0; i < 3; ++i) {
        a->hist[0][i] += a->spike_dev[i];
    }
    a->late_cand_t_us = (slot[best] == 3u) ? a->late_oldest_t_us : a->hist_t[slot[best]];
    /* an outlier right before the flagged reading leaves it alone */
    a->n_hist = (slot[best] == 1u) ? (uint32_t)1u : (uint32_t)2u;
    a->hist_real = (slot[best] == 1u) ? (uint32_t)1u : (uint32_t)3u;
    push_reading(a, y, u);
    /* unjudged until the gate has seen it (magcal_adapt_innovation) */
    a->flags |= TREND_VERIFIED | READING_UNJUDGED | LATE_PENDING;
    return 1;
}

int magcal_adapt_reading(magcal_adapt_state_t *a, const magcal_config_t *cfg, const magcal_real_t y[3],
                         const magcal_real_t u[3], const magcal_real_t *k, magcal_real_t dt, magcal_real_t noise_var,
                         magcal_real_t max_open, int64_t t_us, magcal_real_t *open_var)
{
    a->flags &= ~(READING_UNJUDGED | READING_JUDGED | LATE_PENDING);
    a->t_us = t_us;
    /* The spacing of the history is known from its second reading on. */
    if (a->n_hist == 1u) {
        a->hist_dt = dt;
    }
    if (a->n_hist == 0u || magcal_fabs(dt - a->hist_dt) > DT_TOLERANCE * a->hist_dt) {
        magcal_adapt_restart(a);
        push_reading(a, y, u);
        return MAGCAL_READING_OK;
    }
    if (a->n_hist < 2u || !(cfg->spike_threshold > MAGCAL_R(0.0))) {
        push_reading(a, y, u);
        return MAGCAL_READING_OK;
    }
    const int order = reading_order(a, u, k != NULL);
    /* The second difference keeps its scale learnt wherever its window
     * is clean, also where the third difference judges. */
    const int order2_clean = a->n_hist >= 2u && same_duty(a, u, 2u);

    /* d = y - extrapolation - K (u - extrapolated duty);
     * threshold c^2 max(mean d^2, floor of the order) */
    magcal_real_t du[3], dev[3], pred2[3], dev2[3];
    extrapolate(a->hist, (order == 0) ? 2 : order, a->pred);
    extrapolate(a->hist_u, (order == 0) ? 2 : order, du);
    extrapolate(a->hist, 2, pred2);
    for (int i = 0; i < 3; ++i) {
        du[i] = u[i] - du[i];
    }
    for (int i = 0; i < 3; ++i) {
        const magcal_real_t *row = (k != NULL) ? &k[(size_t)3 * (size_t)i] : NULL;
        const magcal_real_t kdu = (row != NULL) ? row[0] * du[0] + row[1] * du[1] + row[2] * du[2] : MAGCAL_R(0.0);
        /* the reading expected with this sample's duty */
        a->pred[i] += kdu;
        dev[i] = y[i] - a->pred[i];
        dev2[i] = y[i] - pred2[i];
    }
    const int armed = order != 0;
    const magcal_real_t m = sq3(dev);
    const magcal_real_t c2 = cfg->spike_threshold * cfg->spike_threshold;
    const magcal_real_t thr = c2 * reading_ref(a, (order == 0) ? 2 : order, noise_var);
    const uint32_t after_spike = a->spike_run;
    a->spike_run = 0u;
    if ((a->flags & STEP_PENDING) != 0u) {
        a->flags &= ~STEP_PENDING;
        /* The two readings after the move continued by this one in family:
         * the reading moved and stayed, a step of the bias. Anything else
         * (or a window the test cannot judge): two spikes in a row, or
         * nothing known; the move is undone, the history restarts. */
        if (armed && !(m > thr)) {
            push_reading(a, y, u);
            a->flags |= TREND_VERIFIED | READING_JUDGED;
            return reading_step(a, cfg);
        }
        magcal_adapt_restart(a);
        push_reading(a, y, u);
        return MAGCAL_READING_STEP_UNDONE;
    }
    if (after_spike == 0u) {
        if (!(armed && m > thr)) {
            if (order == 3) {
                a->d3_ms += (m - a->d3_ms) / D3_WINDOW;
            }
            if (order2_clean) {
                const magcal_real_t m2 = sq3(dev2);
                if (m2 <= c2 * reading_ref(a, 2, noise_var)) {
                    a->d2_ms += (m2 - a->d2_ms) / D3_WINDOW;
                }
            }
            a->flags |= armed ? (TREND_VERIFIED | READING_JUDGED) : READING_UNJUDGED;
            push_reading(a, y, u);
            return MAGCAL_READING_OK;
        }
        /* Out of family: reject it; the history keeps the extrapolation. */
        memcpy(a->spike_dev, dev, sizeof(dev));
        a->spike_run = ((a->flags & TREND_VERIFIED) != 0u) ? (uint32_t)1u : (uint32_t)SPIKE_UNVERIFIED;
        a->flags &= ~(SPIKE_ORDER3 | SPIKE_ORDER2);
        a->flags |= (order == 3) ? SPIKE_ORDER3 : SPIKE_ORDER2; /* armed: order 2 or 3 */
        /* what late_spike needs of y_k, which leaves the history now */
        a->late_real = a->hist_real << 1u;
        a->late_oldest_t_us = a->hist_t[2];
        push_entry(a, a->pred, u, 0u);
        return MAGCAL_READING_SPIKE;
    }
    /* The sample after a rejected one, judged against the extrapolation
     * that stood in for it. The same deviation again: the reading moved
     * and stayed, or the history the test judged from was wrong; a step
     * is called only if the following reading continues the two in
     * family (a pair of equal spikes would otherwise move the bias).
     * Before the history was ever found consistent, the history is
     * dropped instead. */
    magcal_real_t diff[3];
    for (int i = 0; i < 3; ++i) {
        diff[i] = dev[i] - a->spike_dev[i];
    }
    const magcal_real_t dd = sq3(diff);
    const magcal_real_t m_first = sq3(a->spike_dev);
    const magcal_real_t gain = (order == 3) ? AFTER_SPIKE_GAIN3 : AFTER_SPIKE_GAIN2;
    const int same = armed && m > thr && dd < gain * thr && dd < STEP_CONSISTENCY * m_first;
    if (same && after_spike == 1u) {
        /* history: the flagged reading (the stand-in plus its deviation), then this one */
        for (int i = 0; i < 3; ++i) {
            a->hist[0][i] += a->spike_dev[i];
            a->last_jump[i] = MAGCAL_R(0.5) * (dev[i] + a->spike_dev[i]);
        }
        a->n_hist = 1u;
        push_reading(a, y, u);
        return reading_step_tentative(a, thr / (c2 * MAGCAL_R(3.0)), max_open, open_var);
    }
    if (order == 3 && late_spike(a, y, u, dev, thr)) {
        return MAGCAL_READING_OK;
    }
    magcal_adapt_restart(a);
    push_reading(a, y, u);
    return MAGCAL_READING_OK;
}

int magcal_adapt_judged(const magcal_adapt_state_t *a)
{
    return (a->flags & READING_JUDGED) != 0u;
}

void magcal_adapt_step_shift(const magcal_adapt_state_t *a, magcal_real_t *x, magcal_real_t sign)
{
    /* The raw reading B moved by s with the field unchanged, so
     * y = (I + D) B - b - K u stays put when b moves by (I + D) s. */
    const magcal_real_t *d = &x[MAGCAL_IDX_D];
    magcal_real_t s[3];
    for (int i = 0; i < 3; ++i) {
        s[i] = sign * a->last_jump[i];
    }
    x[MAGCAL_IDX_B + 0] += s[0] + d[0] * s[0] + d[3] * s[1] + d[4] * s[2];
    x[MAGCAL_IDX_B + 1] += s[1] + d[3] * s[0] + d[1] * s[1] + d[5] * s[2];
    x[MAGCAL_IDX_B + 2] += s[2] + d[4] * s[0] + d[5] * s[1] + d[2] * s[2];
}

/* Accumulate one innovation for a bias offset delta: nu = h^T delta + w,
 * h = -e (the magnitude grows by e^T delta), var w = s, forgetting lam:
 * A = lam A + h h^T / s, g = lam g + h nu / s. */
static void offset_accumulate(magcal_real_t A[6], magcal_real_t g[3], magcal_real_t lam, const magcal_real_t e[3],
                              magcal_real_t nu, magcal_real_t s)
{
    const magcal_real_t w = MAGCAL_R(1.0) / s;
    A[0] = lam * A[0] + e[0] * e[0] * w;
    A[1] = lam * A[1] + e[1] * e[1] * w;
    A[2] = lam * A[2] + e[2] * e[2] * w;
    A[3] = lam * A[3] + e[0] * e[1] * w;
    A[4] = lam * A[4] + e[0] * e[2] * w;
    A[5] = lam * A[5] + e[1] * e[2] * w;
    for (int i = 0; i < 3; ++i) {
        g[i] = lam * g[i] - e[i] * nu * w;
    }
}

/* The generalised likelihood ratio of an offset: d = A^-1 g (its
 * estimate, covariance A^-1), T = g^T A^-1 g (chi-square, 3 dof, when
 * there is none). 0 with d = 0 when A is not positive definite. A is
 * inverted by its adjugate (symmetric 3x3). */
/* inv = A^-1 by the adjugate (symmetric 3x3, layout 11 22 33 12 13 23);
 * 0 when A is not positive definite. */
static int sym3_inverse(const magcal_real_t A[6], magcal_real_t inv[6])
{
    const magcal_real_t c11 = A[1] * A[2] - A[5] * A[5];
    const magcal_real_t c12 = A[4] * A[5] - A[3] * A[2];
    const magcal_real_t c13 = A[3] * A[5] - A[4] * A[1];
    const magcal_real_t det = A[0] * c11 + A[3] * c12 + A[4] * c13;
    if (!(A[0] > MAGCAL_R(0.0)) || !(c11 > MAGCAL_R(0.0)) || !(det > MAGCAL_R(0.0)) || !magcal_finite(det)) {
        return 0;
    }
    inv[0] = c11 / det;
    inv[1] = (A[0] * A[2] - A[4] * A[4]) / det;
    inv[2] = (A[0] * A[1] - A[3] * A[3]) / det;
    inv[3] = c12 / det;
    inv[4] = c13 / det;
    inv[5] = (A[4] * A[3] - A[0] * A[5]) / det;
    return 1;
}

/* d = M g for a symmetric M (layout of sym3_inverse). */
static void sym3_apply(const magcal_real_t m[6], const magcal_real_t g[3], magcal_real_t d[3])
{
    d[0] = m[0] * g[0] + m[3] * g[1] + m[4] * g[2];
    d[1] = m[3] * g[0] + m[1] * g[1] + m[5] * g[2];
    d[2] = m[4] * g[0] + m[5] * g[1] + m[2] * g[2];
}

static magcal_real_t offset_test(const magcal_real_t A[6], const magcal_real_t g[3], magcal_real_t d[3],
                                 magcal_real_t *trace_inv)
{
    magcal_real_t inv[6];
    memset(d, 0, 3u * sizeof(d[0]));
    *trace_inv = MAGCAL_R(0.0);
    if (!sym3_inverse(A, inv)) {
        return MAGCAL_R(0.0);
    }
    sym3_apply(inv, g, d);
    *trace_inv = inv[0] + inv[1] + inv[2];
    const magcal_real_t t = g[0] * d[0] + g[1] * d[1] + g[2] * d[2];
    return magcal_finite(t) ? t : MAGCAL_R(0.0);
}

/* Noise scale f (a stochastic approximation of E min(|nu|/sqrt(s), 3) =
 * 0.7971): f *= 1 + (a / 0.7971 - 1) / w, bounded; the covariance is
 * multiplied by (f / f_p)^2 when that ratio leaves 1 +/- 2 %, since a
 * covariance built from measurements with a variance wrong by a factor
 * is wrong by the same factor. Each step is weighted by r / s, the part
 * of the innovation's variance that the noise explains, so an innovation
 * dominated by the state's uncertainty hardly moves the scale. */
static void adapt_noise(magcal_adapt_state_t *a, const magcal_config_t *cfg, const magcal_adapt_in_t *in,
                        magcal_adapt_act_t *act)
{
    if (cfg->noise_window == 0u) {
        return;
    }
    magcal_real_t x = magcal_fabs(in->nu) / magcal_sqrt(in->s);
    if (x > NOISE_CLIP) {
        x = NOISE_CLIP;
    }
    /* The window grows from NOISE_FIRST_WINDOW to noise_window, so the
     * first informative samples set the scale quickly. */
    const uint32_t w =
        (a->noise_n + NOISE_FIRST_WINDOW < cfg->noise_window) ? a->noise_n + NOISE_FIRST_WINDOW : cfg->noise_window;
    a->noise_n++;
    const magcal_real_t weight = in->r / in->s; /* how much of the innovation is noise */
    magcal_real_t f =
        a->noise_scale * (MAGCAL_R(1.0) + weight * (x / NOISE_CLIPPED_MEAN - MAGCAL_R(1.0)) / (magcal_real_t)w);
    if (f > cfg->noise_scale_max) {
        f = cfg->noise_scale_max;
    }
    if (f < cfg->noise_scale_min) {
        f = cfg->noise_scale_min;
    }
    a->noise_scale = f;
    const magcal_real_t ratio = (f * f) / (a->noise_scale_p * a->noise_scale_p);
    if (ratio > MAGCAL_R(1.0) + P_RESCALE_BAND || ratio < MAGCAL_R(1.0) - P_RESCALE_BAND) {
        act->p_scale = ratio;
        act->noise_scale_p = f;
    }
}

/* Bias and D random walk: q *= 1 + 1/600 while the drift test sees an offset
 * (T > 10), /= (1 + 1/6000) while it sees none (T < 3), within
 * [1, drift_rw_max^2]. */
static void adapt_drift(magcal_adapt_state_t *a, const magcal_config_t *cfg)
{
    if (cfg->drift_window == 0u) {
        return;
    }
    magcal_real_t d[3], tr;
    const magcal_real_t t = offset_test(a->drift_A, a->drift_g, d, &tr);
    magcal_real_t q = a->bias_q_scale;
    if (t > DRIFT_UP) {
        q *= MAGCAL_R(1.0) + MAGCAL_R(1.0) / DRIFT_GROW_SAMPLES;
    } else if (t < DRIFT_DOWN) {
        q *= MAGCAL_R(1.0) - MAGCAL_R(1.0) / DRIFT_DECAY_SAMPLES;
    } else {
        /* between the two: keep it */
    }
    const magcal_real_t qmax = cfg->drift_rw_max * cfg->drift_rw_max;
    a->bias_q_scale = (q > qmax) ? qmax : ((q < MAGCAL_R(1.0)) ? MAGCAL_R(1.0) : q);
}

/* Running rate of the bias estimate (per s), averaged over T = two drift
 * windows of seconds: r += dt / (dt + T) ((b - b_prev) / dt - r). */
static void track_drift_rate(magcal_adapt_state_t *a, const magcal_config_t *cfg, const magcal_adapt_in_t *in)
{
    if ((a->flags & HAVE_BIAS_PREV) != 0u && cfg->drift_window != 0u && in->dt > MAGCAL_R(0.0)) {
        /* alpha = dt / (dt + T) keeps the average stable across long gaps */
        const magcal_real_t horizon = DRIFT_RATE_WINDOWS * (magcal_real_t)cfg->drift_window;
        const magcal_real_t alpha = in->dt / (in->dt + horizon);
        for (int i = 0; i < 3; ++i) {
            const magcal_real_t rate = (in->bias[i] - a->bias_prev[i]) / in->dt;
            a->drift_rate[i] += alpha * (rate - a->drift_rate[i]);
        }
    }
    memcpy(a->bias_prev, in->bias, sizeof(a->bias_prev));
    a->flags |= HAVE_BIAS_PREV;
}

/* Model fit: the lag-one correlation sum(nu_k nu_k-1) / sum(nu_k^2) of the
 * normalised, clipped innovations, and the log-likelihood ratio of the
 * other lag, sum (nu^2 - nu_alt^2) / s (each term clipped), both with the
 * forgetting of fit_window. */
static void track_fit(magcal_adapt_state_t *a, const magcal_config_t *cfg, const magcal_adapt_in_t *in)
{
    const magcal_real_t lam = forget(cfg->fit_window);
    const magcal_real_t x = clip(in->nu / magcal_sqrt(in->s), FIT_CLIP);
    if ((a->flags & HAVE_FIT_PREV) != 0u) {
        a->fit_ac = lam * a->fit_ac + x * a->fit_prev;
    }
    a->fit_var = lam * a->fit_var + x * x;
    a->fit_prev = x;
    a->flags |= HAVE_FIT_PREV;
    if (in->have_alt) {
        const magcal_real_t c2 = JUMP_CLIP * JUMP_CLIP;
        const magcal_real_t term = clip((in->nu * in->nu - in->nu_alt * in->nu_alt) / in->s, c2);
        a->lag_llr = lam * a->lag_llr + term;
    }
}

/* Jump test: when T = g^T A^-1 g exceeds jump_threshold, open the bias
 * variance by v = 2 |d|^2 + tr(A^-1) on every axis, move the bias by the
 * posterior mean of the offset under that prior, (A + I / v)^-1 g (the
 * window's innovations, most of them gated while the estimate stood
 * still, tell the offset along the directions the field took; the prior
 * holds the rest at 0), and start the window anew. */
static void test_jump(magcal_adapt_state_t *a, const magcal_config_t *cfg, const magcal_adapt_in_t *in,
                      magcal_adapt_act_t *act)
{
    if (a->holdoff > 0u) {
        a->holdoff--;
        return;
    }
    magcal_real_t d[3], tr;
    const magcal_real_t t = offset_test(a->jump_A, a->jump_g, d, &tr);
    if (!(t > cfg->jump_threshold)) {
        return;
    }
    /* Its size from the unclipped innovations: the clip that keeps one
     * wild sample from making a jump would make a large jump look small
     * (innovations of 20 sigma counted as 4), and the opening too small
     * to let the next samples through the gate. */
    magcal_real_t inv[6];
    if (sym3_inverse(a->jump_A, inv)) {
        sym3_apply(inv, a->jump_graw, d);
    }
    const magcal_real_t v = JUMP_OPEN_FACTOR * sq3(d) + tr;
    act->open_bias_var += v;
    act->jump = 1;
    magcal_real_t post[6];
    memcpy(post, a->jump_A, sizeof(post));
    for (int i = 0; i < 3; ++i) {
        post[i] += MAGCAL_R(1.0) / v;
    }
    if (sym3_inverse(post, inv)) {
        sym3_apply(inv, a->jump_graw, act->bias_shift);
    }
    memcpy(a->last_jump, d, sizeof(a->last_jump));
    a->last_jump_t_us = in->t_us;
    a->jumps++;
    a->holdoff = cfg->jump_window;
    memset(a->jump_A, 0, sizeof(a->jump_A));
    memset(a->jump_g, 0, sizeof(a->jump_g));
    memset(a->jump_graw, 0, sizeof(a->jump_graw));
    memset(a->drift_A, 0, sizeof(a->drift_A));
    memset(a->drift_g, 0, sizeof(a->drift_g));
    memset(a->drift_rate, 0, sizeof(a->drift_rate));
}

void magcal_adapt_innovation(magcal_adapt_state_t *a, const magcal_config_t *cfg, const magcal_adapt_in_t *in,
                             magcal_adapt_act_t *act)
{
    act->open_bias_var = MAGCAL_R(0.0);
    memset(act->bias_shift, 0, sizeof(act->bias_shift));
    act->p_scale = MAGCAL_R(1.0);
    act->noise_scale_p = a->noise_scale_p;
    act->lag_switched = 0;
    act->jump = 0;
    if (!(in->s > MAGCAL_R(0.0)) || !magcal_finite(in->nu)) {
        return;
    }
    /* A reading the reading test could not judge and the gate rejected
     * is out of family: the test must not extrapolate from it. */
    const int gated = !(in->nu * in->nu <= cfg->gate_nis * in->s);
    if ((a->flags & READING_UNJUDGED) != 0u && gated) {
        magcal_adapt_restart(a);
    }
    if ((a->flags & LATE_PENDING) != 0u && !gated) {
        a->late_spikes++;
        a->late_t_us = a->late_cand_t_us;
    }
    a->flags &= ~LATE_PENDING;
    const magcal_real_t nu = clip(in->nu, JUMP_CLIP * magcal_sqrt(in->s));
    if (cfg->jump_window != 0u) {
        const magcal_real_t lam = forget(cfg->jump_window);
        offset_accumulate(a->jump_A, a->jump_g, lam, in->e, nu, in->s);
        /* the same sum unclipped, for the size of a detected jump */
        for (int i = 0; i < 3; ++i) {
            a->jump_graw[i] = lam * a->jump_graw[i] - in->e[i] * in->nu / in->s;
        }
    }
    if (cfg->drift_window != 0u) {
        offset_accumulate(a->drift_A, a->drift_g, forget(cfg->drift_window), in->e, nu, in->s);
    }
    track_drift_rate(a, cfg, in);
    adapt_noise(a, cfg, in, act);
    /* The statistics of the fit mean something once the state is known
     * better than one measurement tells it. */
    if (!in->converged && !(in->hph < in->r)) {
        return;
    }
    a->armed++;
    track_fit(a, cfg, in);
    if (!in->converged) {
        return;
    }
    adapt_drift(a, cfg);
    if (cfg->duty_lag == MAGCAL_LAG_AUTO && a->lag_llr > cfg->fit_lag_llr) {
        a->lag ^= 1u;
        a->lag_llr = MAGCAL_R(0.0);
        a->lag_switches++;
        act->lag_switched = 1;
    }
    if (cfg->jump_window != 0u) {
        test_jump(a, cfg, in, act);
    }
}

/* A saved drift rate beyond this (normalised per s: 5e10 nT/s) is no
 * filter's: the report would no longer be finite in float32. */
#define LIM_SAVED_RATE MAGCAL_R(1e6)

void magcal_adapt_export(const magcal_adapt_state_t *a, magcal_adapt_saved_t *s)
{
    memset(s, 0, sizeof(*s));
    s->noise_scale = a->noise_scale;
    s->noise_scale_p = a->noise_scale_p;
    s->bias_q_scale = a->bias_q_scale;
    memcpy(s->drift_rate, a->drift_rate, sizeof(s->drift_rate));
    s->noise_n = a->noise_n;
    s->lag = a->lag;
}

int magcal_adapt_saved_valid(const magcal_config_t *cfg, const magcal_adapt_saved_t *s)
{
    int ok = finite_in(s->noise_scale, MAGCAL_R(0.0), LIM_NOISE_SCALE_MAX) && s->noise_scale > MAGCAL_R(0.0) &&
             finite_in(s->noise_scale_p, MAGCAL_R(0.0), LIM_NOISE_SCALE_MAX) && s->noise_scale_p > MAGCAL_R(0.0) &&
             finite_in(s->bias_q_scale, MAGCAL_R(1.0), LIM_DRIFT_RW_MAX * LIM_DRIFT_RW_MAX) && s->lag <= 1u &&
             (cfg->duty_lag == MAGCAL_LAG_AUTO || s->lag == (uint32_t)cfg->duty_lag);
    for (int i = 0; i < 3; ++i) {
        ok = ok && finite_in(s->drift_rate[i], -LIM_SAVED_RATE, LIM_SAVED_RATE);
    }
    return ok;
}

void magcal_adapt_resume(magcal_adapt_state_t *a, const magcal_config_t *cfg, const magcal_adapt_saved_t *s)
{
    magcal_adapt_reset(a, cfg->duty_lag);
    if (s == NULL) {
        return;
    }
    a->lag = s->lag;
    if (cfg->noise_window != 0u) {
        const magcal_real_t f = s->noise_scale;
        a->noise_scale =
            (f > cfg->noise_scale_max) ? cfg->noise_scale_max : ((f < cfg->noise_scale_min) ? cfg->noise_scale_min : f);
        /* the restored covariance is the saved one: made for the saved
         * scale; the next step rescales it if the limits moved f */
        a->noise_scale_p = s->noise_scale_p;
        a->noise_n = s->noise_n;
    }
    if (cfg->drift_window != 0u) {
        const magcal_real_t qmax = cfg->drift_rw_max * cfg->drift_rw_max;
        a->bias_q_scale = (s->bias_q_scale > qmax) ? qmax : s->bias_q_scale;
        memcpy(a->drift_rate, s->drift_rate, sizeof(a->drift_rate));
    }
}

uint32_t magcal_adapt_mismatch(const magcal_adapt_state_t *a, const magcal_config_t *cfg)
{
    uint32_t m = 0u;
    if (a->armed < FIT_MIN_SAMPLES) {
        return 0u;
    }
    if (cfg->duty_lag != MAGCAL_LAG_AUTO && a->lag_llr > cfg->fit_lag_llr) {
        m |= MAGCAL_MISFIT_LAG;
    }
    if (a->fit_var > MAGCAL_R(0.0) && a->fit_ac > cfg->fit_autocorr * a->fit_var) {
        m |= MAGCAL_MISFIT_CORRELATED;
    }
    if (cfg->noise_window != 0u && a->noise_scale >= NOISE_AT_LIMIT * cfg->noise_scale_max) {
        m |= MAGCAL_MISFIT_NOISE;
    }
    /* vector updates (src/magcal_vector.c keeps att_fit and the variance test) */
    if ((a->att_n >= FIT_MIN_SAMPLES && a->att_fit > MAGCAL_ATT_FIT_LIMIT) ||
        (a->att_seq_n >= MAGCAL_ATT_VAR_ARM && a->att_z > MAGCAL_ATT_VAR_Z && a->att_ratio > MAGCAL_ATT_VAR_MIN)) {
        m |= MAGCAL_MISFIT_ATTITUDE;
    }
    return m;
}

void magcal_adapt_report(const magcal_adapt_state_t *a, const magcal_config_t *cfg, magcal_adapt_info_t *info)
{
    const magcal_real_t norm = cfg->field_norm_nT;
    memset(info, 0, sizeof(*info));
    info->jumps = a->jumps;
    info->late_spikes = a->late_spikes;
    info->last_late_spike_t_us = a->late_t_us;
    info->last_jump_t_us = a->last_jump_t_us;
    for (int i = 0; i < 3; ++i) {
        info->last_jump_nT[i] = a->last_jump[i] * norm;
        info->noise_nT[i] = cfg->sensor_noise_nT[i] * a->noise_scale;
        info->bias_drift_nT_h[i] = a->drift_rate[i] * norm * S_PER_H;
    }
    info->noise_scale = a->noise_scale;
    info->bias_rw_nT_sqrt_s = cfg->bias_rw_nT_sqrt_s * magcal_sqrt(a->bias_q_scale);
    info->lag = (uint8_t)a->lag;
    info->lag_switches = a->lag_switches;
    info->lag_evidence = a->lag_llr;
    info->autocorr = (a->fit_var > MAGCAL_R(0.0)) ? a->fit_ac / a->fit_var : MAGCAL_R(0.0);
    info->attitude_fit = a->att_fit;
    info->attitude_var_ratio = a->att_ratio;
    info->attitude_var_z = a->att_z;
    info->mismatch = magcal_adapt_mismatch(a, cfg);
}
