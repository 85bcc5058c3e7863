/* SPDX-License-Identifier: Apache-2.0 */
/* hs_replay_plot: the PNG figures of a replay, drawn by gnuplot.
 *
 * The figures are drawn from small data files that this file writes into
 * the output folder from the row and point stores (plot_*.dat) and from
 * estimates.csv (plot_est.csv), so a log of a million rows is drawn from a
 * few thousand lines:
 *   - time series with more than HS_PLOT_FULL_POINTS samples become a
 *     min/max envelope over HS_PLOT_BINS time bins (every excursion stays
 *     visible); shorter ones are drawn sample by sample;
 *   - a gap in the time (more than HS_PLOT_GAP_FACTOR typical steps, or an
 *     empty bin) is a blank line in the data: gnuplot breaks the curve;
 *   - the time axis is UTC when the log has an absolute time;
 *   - scatter figures take every k-th sample, at most HS_PLOT_SCATTER_MAX.
 * The gnuplot script is kept there (plots.gp) so a user can restyle and
 * rerun it. gnuplot is run with an argument vector in that folder: no shell
 * sees a file name. Figures (docs/replay.md, "Figures"): residual,
 * innovation, bias, D, K, coverage, duty, histogram, correlation. */
#define _POSIX_C_SOURCE 200809L

#include <errno.h>
#include <fcntl.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/types.h>
#include <sys/wait.h>
#include <unistd.h>

#include "hs_replay.h"
#include "hs_vec.h"

/* Columns of estimates.csv (1-based, as gnuplot counts) */
#define EST_COL_STATE0 5
#define EST_COL_SIGMA0 23
/* the first term column of estimates.csv (after the 18 sigmas and 5 more) */
#define EST_COL_TERM0 46
#define HS_PLOT_DEG_PER_RAD 57.29577951308232

#define HS_PLOT_BINS 2000            /* time bins of an envelope */
#define HS_PLOT_FULL_POINTS 20000    /* up to this many samples, every one is drawn */
#define HS_PLOT_EST_ROWS 4000        /* parameter curves: about this many rows */
#define HS_PLOT_SCATTER_MAX 20000    /* points of a scatter figure */
#define HS_PLOT_GAP_FACTOR 5.0       /* a step this many typical steps long is a gap */
#define HS_PLOT_MEDIAN_STEPS 1001    /* steps the typical step is the median of */
#define HS_PLOT_HOURS_ABOVE_S 7200.0
#define HS_PLOT_HIST_BINS 61
#define HS_PLOT_HIST_SIGMAS 6.0      /* the histogram spans +/- this many predicted sigmas */
#define HS_COVER_AZ 36               /* equal-area cells of the coverage: 10 deg in azimuth ... */
#define HS_COVER_EL 18               /* ... and 18 bands of equal sin(elevation) */
#define HS_LOG_MODE 0644
#define HS_RAD_TO_DEG 57.29577951308232
/* exit status of the child when gnuplot cannot be started (as a shell's) */
#define HS_EXEC_FAILED 127

/* One parameter against time with its 3-sigma band. The y range shows the
 * path from the initial value to the final one with a margin of several
 * final sigmas (at most HS_PLOT_PRIOR_SPAN prior sigmas), so the
 * wide early band does not flatten the converged part. */
#define HS_PLOT_SIGMA_MARGIN 15.0
#define HS_PLOT_PRIOR_SPAN 3.5
#define HS_PLOT_PATH_MARGIN 0.15
/* b(T), D(T): points over the temperature range */
#define HS_PLOT_TERM_STEPS 50

/* The figures, in the order of the report. */
static const char *const figure_file[HS_REPLAY_N_FIGURES] = {
    "residual.png", "innovation.png", "coverage.png", "histogram.png", "duty.png",
    "bias.png",     "D.png",          "K.png",        "correlation.png", "temperature.png", "terms.png",
    "misalignment.png"};
static const char *const figure_caption[HS_REPLAY_N_FIGURES] = {
    "Residual |B| - |H| before and after calibration",
    "Normalised innovation and online residual",
    "Field direction in the sensor frame (what the log can determine)",
    "Residual histogram against the predicted noise",
    "Residual against each coil's duty, before and after",
    "Bias estimate with its 3-sigma band",
    "Scale and non-orthogonality D",
    "Torquer coupling K",
    "Parameter correlation matrix of the final estimate",
    "Residual against the temperature, before and after the temperature terms",
    "Bias b(T) and scale D(T) over the log's temperature range with their 1-sigma bands",
    "Misalignment of the sensor axes (deg) with its 3-sigma band"};

const char *hs_replay_figure_file(int k)
{
    return (k >= 0 && k < HS_REPLAY_N_FIGURES) ? figure_file[k] : NULL;
}

const char *hs_replay_figure_caption(int k)
{
    return (k >= 0 && k < HS_REPLAY_N_FIGURES) ? figure_caption[k] : NULL;
}

/* What the figures share. */
typedef struct {
    const char *dir;
    const hs_replay_opts_t *o;
    const hs_log_t *log;
    hs_store_t *rows, *pts;
    const hs_replay_result_t *res;
    FILE *err;
    double gap_s;         /* a step longer than this is a gap */
    int utc;              /* the time axis is UTC */
    char x[96];           /* the gnuplot x expression of a time column $1 (t_s) */
} fig_t;

static FILE *open_in(const fig_t *f, const char *name)
{
    char path[4096];
    snprintf(path, sizeof path, "%s/%s", f->dir, name);
    return fopen(path, "w");
}

static int cmp_double(const void *a, const void *b)
{
    const double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

/* The typical time step: the median of the first steps; the gap threshold
 * is HS_PLOT_GAP_FACTOR of it. */
static double gap_threshold(hs_store_t *pts)
{
    double steps[HS_PLOT_MEDIAN_STEPS];
    size_t n = 0;
    double prev = NAN;
    for (size_t k = 0; k < pts->n && n < HS_PLOT_MEDIAN_STEPS; ++k) {
        const hs_replay_point_t *p = hs_store_get(pts, k);
        if (p == NULL) {
            break;
        }
        if (isfinite(prev) && p->t_s > prev) {
            steps[n++] = p->t_s - prev;
        }
        prev = p->t_s;
    }
    if (n == 0) {
        return INFINITY;
    }
    qsort(steps, n, sizeof steps[0], cmp_double);
    return HS_PLOT_GAP_FACTOR * steps[n / 2];
}

/* ---- the data files ---------------------------------------------------- */

/* Series of plot_res.dat: raw, final (used), online, normalised innovation (used). */
#define N_SERIES 4

typedef struct {
    double t_sum;
    size_t n;
    double lo[N_SERIES], hi[N_SERIES];
} bin_t;

static void bin_reset(bin_t *b)
{
    b->t_sum = 0.0;
    b->n = 0;
    for (int s = 0; s < N_SERIES; ++s) {
        b->lo[s] = INFINITY;
        b->hi[s] = -INFINITY;
    }
}

static void bin_add(bin_t *b, double t, const double v[N_SERIES])
{
    b->t_sum += t;
    b->n++;
    for (int s = 0; s < N_SERIES; ++s) {
        if (isfinite(v[s])) {
            b->lo[s] = v[s] < b->lo[s] ? v[s] : b->lo[s];
            b->hi[s] = v[s] > b->hi[s] ? v[s] : b->hi[s];
        }
    }
}

/* One line "t lo1 hi1 lo2 hi2 ..." (NaN where a series had no value). */
static void bin_write(FILE *d, const bin_t *b)
{
    fprintf(d, "%.6f", b->t_sum / (double)b->n);
    for (int s = 0; s < N_SERIES; ++s) {
        if (b->lo[s] <= b->hi[s]) {
            fprintf(d, " %.5g %.5g", b->lo[s], b->hi[s]);
        } else {
            fprintf(d, " NaN NaN");
        }
    }
    fputc('\n', d);
}

/* The values a point contributes to the residual figures. */
static void point_values(const hs_replay_point_t *p, double v[N_SERIES])
{
    const int used = p->status == MAGCAL_OK;
    v[0] = p->measured ? p->raw_nT : (double)NAN;
    v[1] = used ? p->final_nT : (double)NAN;
    v[2] = p->measured ? p->online_nT : (double)NAN;
    v[3] = used ? p->norm_innov : (double)NAN;
}

/* plot_res.dat (the envelope or every sample, blank lines at gaps) and
 * plot_rej.dat (samples the filter rejected, and used ones flagged by the
 * final estimate: t, final, normalised innovation, flagged). */
static int write_residual_data(const fig_t *f, int *envelope)
{
    FILE *d = open_in(f, "plot_res.dat");
    FILE *j = open_in(f, "plot_rej.dat");
    if (d == NULL || j == NULL) {
        if (d != NULL) {
            fclose(d);
        }
        if (j != NULL) {
            fclose(j);
        }
        return -1;
    }
    const size_t n = f->pts->n;
    *envelope = n > HS_PLOT_FULL_POINTS;
    const double t0 = f->res->t_first_s, span = f->res->t_last_s - f->res->t_first_s;
    const double width = (*envelope && span > 0) ? span / HS_PLOT_BINS : 0.0;
    size_t n_odd = 0, odd_stride = 1;
    for (size_t k = 0; k < n; ++k) {
        const hs_replay_point_t *p = hs_store_get(f->pts, k);
        n_odd += p != NULL && p->measured && (p->status != MAGCAL_OK || p->flagged);
    }
    odd_stride = n_odd / HS_PLOT_SCATTER_MAX + 1;
    fprintf(d, "# t_s raw_lo raw_hi final_lo final_hi online_lo online_hi ninnov_lo ninnov_hi\n");
    fprintf(j, "# t_s final_nT norm_innovation flagged (every %zu-th)\n", odd_stride);
    bin_t b;
    bin_reset(&b);
    long cur_bin = -1;
    double prev_t = NAN;
    size_t odd = 0;
    int rc = 0;
    for (size_t k = 0; k < n; ++k) {
        const hs_replay_point_t *p = hs_store_get(f->pts, k);
        if (p == NULL) {
            rc = -1;
            break;
        }
        double v[N_SERIES];
        point_values(p, v);
        const long this_bin = width > 0 ? (long)((p->t_s - t0) / width) : (long)k;
        const int gap = isfinite(prev_t) && p->t_s - prev_t > f->gap_s;
        if (b.n > 0 && (this_bin != cur_bin || gap)) {
            bin_write(d, &b);
            bin_reset(&b);
        }
        if (gap || (cur_bin >= 0 && this_bin > cur_bin + 1 && width > 0)) {
            fputc('\n', d); /* a gap, or an empty bin: the curve is broken */
        }
        bin_add(&b, p->t_s, v);
        cur_bin = this_bin;
        prev_t = p->t_s;
        if (p->measured && (p->status != MAGCAL_OK || p->flagged) && odd++ % odd_stride == 0) {
            fprintf(j, "%.6f %.5g %.5g %d\n", p->t_s, isfinite(p->final_nT) ? p->final_nT : p->raw_nT,
                    isfinite(p->norm_innov) ? p->norm_innov : (double)NAN, p->status == MAGCAL_OK);
        }
    }
    if (b.n > 0) {
        bin_write(d, &b);
    }
    if (odd == 0) {
        fprintf(j, "NaN NaN NaN 0\n"); /* gnuplot refuses an empty file */
    }
    const int e1 = fclose(d), e2 = fclose(j);
    return (rc == 0 && e1 == 0 && e2 == 0) ? 0 : -1;
}

/* plot_est.csv: about HS_PLOT_EST_ROWS lines of estimates.csv (every k-th
 * and the last), a blank line at each gap. */
static int write_estimate_data(const fig_t *f)
{
    char path[4096];
    snprintf(path, sizeof path, "%s/estimates.csv", f->dir);
    FILE *in = fopen(path, "r");
    FILE *out = open_in(f, "plot_est.csv");
    if (in == NULL || out == NULL) {
        if (in != NULL) {
            fclose(in);
        }
        if (out != NULL) {
            fclose(out);
        }
        return -1;
    }
    char *line = NULL, *held = NULL;
    size_t cap = 0, held_cap = 0;
    ssize_t len;
    size_t lines = 0;
    while (getline(&line, &cap, in) >= 0) {
        ++lines;
    }
    const size_t stride = lines / HS_PLOT_EST_ROWS + 1;
    /* estimates.csv holds one row in --every: its steps are that much longer */
    const double gap_s = f->gap_s * (double)(f->o->every > 1 ? f->o->every : 1);
    rewind(in);
    size_t k = 0;
    double prev_t = NAN;
    int pending = 0; /* a line skipped by the stride is held: the last is always written */
    while ((len = getline(&line, &cap, in)) >= 0) {
        if (k++ == 0) {
            fputs(line, out); /* the header */
            continue;
        }
        const double t = strtod(line, NULL);
        if (isfinite(prev_t) && t - prev_t > gap_s) {
            if (pending) {
                fputs(held, out);
                pending = 0;
            }
            fputc('\n', out);
        }
        prev_t = t;
        if ((k - 2) % stride == 0) {
            fputs(line, out);
            pending = 0;
        } else {
            if (held_cap < (size_t)len + 1) {
                char *h = realloc(held, (size_t)len + 1);
                if (h == NULL) {
                    break;
                }
                held = h;
                held_cap = (size_t)len + 1;
            }
            memcpy(held, line, (size_t)len + 1);
            pending = 1;
        }
    }
    if (pending) {
        fputs(held, out);
    }
    free(line);
    free(held);
    fclose(in);
    return fclose(out) == 0 ? 0 : -1;
}

/* plot_cover.dat: azimuth and elevation (deg) of the raw field over the
 * used samples, every k-th; *coverage: the fraction of equal-area sky
 * cells the field visited (over every used sample). plot_duty.dat: the
 * duties with the raw and final residual of the measured samples. */
static int write_scatter_data(const fig_t *f, double *coverage)
{
    FILE *c = open_in(f, "plot_cover.dat");
    FILE *u = open_in(f, "plot_duty.dat");
    if (c == NULL || u == NULL) {
        if (c != NULL) {
            fclose(c);
        }
        if (u != NULL) {
            fclose(u);
        }
        return -1;
    }
    static unsigned char cell[HS_COVER_AZ][HS_COVER_EL];
    memset(cell, 0, sizeof cell);
    const size_t n = f->rows->n;
    const size_t stride = n / HS_PLOT_SCATTER_MAX + 1;
    fprintf(c, "# azimuth_deg elevation_deg (raw field, sensor frame, used samples, every %zu-th)\n", stride);
    fprintf(u, "# ux uy uz raw_nT final_nT (measured samples, every %zu-th)\n", stride);
    size_t written = 0, cells = 0;
    int rc = 0;
    for (size_t k = 0; k < n; ++k) {
        const hs_log_row_t *r = hs_store_get(f->rows, k);
        if (r == NULL) {
            rc = -1;
            break;
        }
        double b[3];
        memcpy(b, r->b_nT, sizeof b);
        double duty[3];
        memcpy(duty, r->duty, sizeof duty);
        const hs_replay_point_t *p = hs_store_get(f->pts, k);
        if (p == NULL) {
            rc = -1;
            break;
        }
        const double nb = hs_norm3(b);
        if (p->status == MAGCAL_OK && nb > 0 && isfinite(nb)) {
            /* azimuth atan2(by, bx), elevation asin(bz / |b|); cells equal in
             * azimuth and in sin(elevation) have equal areas on the sphere */
            const double az = atan2(b[1], b[0]) * HS_RAD_TO_DEG, s = b[2] / nb;
            int ia = (int)((az + 180.0) / 360.0 * HS_COVER_AZ), ie = (int)((s + 1.0) / 2.0 * HS_COVER_EL);
            ia = ia < 0 ? 0 : (ia >= HS_COVER_AZ ? HS_COVER_AZ - 1 : ia);
            ie = ie < 0 ? 0 : (ie >= HS_COVER_EL ? HS_COVER_EL - 1 : ie);
            cells += !cell[ia][ie];
            cell[ia][ie] = 1;
            if (k % stride == 0) {
                fprintf(c, "%.3f %.3f\n", az, asin(s) * HS_RAD_TO_DEG);
                ++written;
            }
        }
        if (p->measured && k % stride == 0 && isfinite(duty[0]) && isfinite(duty[1]) && isfinite(duty[2])) {
            fprintf(u, "%.5g %.5g %.5g %.5g %.5g\n", duty[0], duty[1], duty[2], p->raw_nT,
                    isfinite(p->final_nT) ? p->final_nT : (double)NAN);
        }
    }
    if (written == 0) {
        fprintf(c, "NaN NaN\n");
    }
    fprintf(u, "NaN NaN NaN NaN NaN\n"); /* never empty */
    *coverage = (double)cells / (double)(HS_COVER_AZ * HS_COVER_EL);
    const int e1 = fclose(c), e2 = fclose(u);
    return (rc == 0 && e1 == 0 && e2 == 0) ? 0 : -1;
}

/* The predicted sigma of |B| - |H| for a used sample: sensor noise and the
 * reference error, as the filter's gate (hs_replay_run.c, final pass). */
static double predicted_sigma(const hs_replay_result_t *res)
{
    const double s = (double)res->cfg.sensor_noise_nT[0], r = (double)res->cfg.ref_sigma_nT;
    return sqrt(s * s + r * r);
}

/* plot_hist.dat: the density of the final residual of the used samples,
 * over +/- HS_PLOT_HIST_SIGMAS predicted sigmas (*outside: beyond). */
static int write_histogram_data(const fig_t *f, double *sample_sigma, size_t *outside)
{
    const double sig = predicted_sigma(f->res);
    const double lo = -HS_PLOT_HIST_SIGMAS * sig, w = 2.0 * HS_PLOT_HIST_SIGMAS * sig / HS_PLOT_HIST_BINS;
    size_t count[HS_PLOT_HIST_BINS] = {0};
    size_t n = 0;
    double ss = 0.0;
    *outside = 0;
    for (size_t k = 0; k < f->pts->n; ++k) {
        const hs_replay_point_t *p = hs_store_get(f->pts, k);
        if (p == NULL) {
            return -1;
        }
        if (p->status != MAGCAL_OK || !isfinite(p->final_nT)) {
            continue;
        }
        ++n;
        ss += p->final_nT * p->final_nT;
        const double i = floor((p->final_nT - lo) / w);
        if (i >= 0 && i < HS_PLOT_HIST_BINS) {
            count[(int)i]++;
        } else {
            (*outside)++;
        }
    }
    *sample_sigma = n > 0 ? sqrt(ss / (double)n) : (double)NAN;
    FILE *d = open_in(f, "plot_hist.dat");
    if (d == NULL) {
        return -1;
    }
    fprintf(d, "# residual_nT density_per_nT (final estimate, used samples; %zu beyond the range)\n", *outside);
    for (int i = 0; i < HS_PLOT_HIST_BINS; ++i) {
        fprintf(d, "%.5g %.6g\n", lo + (i + 0.5) * w, n > 0 ? (double)count[i] / ((double)n * w) : 0.0);
    }
    return fclose(d) == 0 ? 0 : -1;
}

/* plot_corr.dat: the correlation matrix of the final estimate (rows top
 * down as the matrix reads, for `matrix with image`). */
static int write_correlation_data(const fig_t *f)
{
    const hs_replay_result_t *res = f->res;
    const int m = res->n_states;
    FILE *d = open_in(f, "plot_corr.dat");
    if (d == NULL) {
        return -1;
    }
    for (int i = 0; i < m; ++i) {
        for (int j = 0; j < m; ++j) {
            /* rho_ij = P_ij / sqrt(P_ii P_jj) */
            const double den = sqrt(res->cov[i * m + i] * res->cov[j * m + j]);
            fprintf(d, "%s%.4f", j ? " " : "", den > 0 ? res->cov[i * m + j] / den : (double)NAN);
        }
        fputc('\n', d);
    }
    return fclose(d) == 0 ? 0 : -1;
}

/* plot_temp.dat: the temperature and the residuals of the measured samples
 * (every k-th): before = with the final estimate without its terms (T = T0,
 * a = 0), or the raw reading when the run has no term; after = with the
 * final estimate. */
static int write_temperature_data(const fig_t *f)
{
    FILE *d = open_in(f, "plot_temp.dat");
    if (d == NULL) {
        return -1;
    }
    const size_t n = f->rows->n;
    const size_t stride = n / HS_PLOT_SCATTER_MAX + 1;
    fprintf(d, "# temp_C before_nT final_nT used (measured samples, every %zu-th)\n", stride);
    int rc = 0;
    size_t written = 0;
    for (size_t k = 0; k < n; k += stride) {
        const hs_log_row_t *r = hs_store_get(f->rows, k);
        const double temp = r != NULL ? r->temp_C : (double)NAN;
        const hs_replay_point_t *p = hs_store_get(f->pts, k);
        if (r == NULL || p == NULL) {
            rc = -1;
            break;
        }
        if (!p->measured || !isfinite(temp)) {
            continue;
        }
        const double before = f->res->terms != 0u ? p->base_nT : p->raw_nT;
        fprintf(d, "%.4f %.5g %.5g %d\n", temp, isfinite(before) ? before : (double)NAN,
                isfinite(p->final_nT) ? p->final_nT : (double)NAN, p->status == MAGCAL_OK);
        ++written;
    }
    if (written == 0) {
        fprintf(d, "NaN NaN NaN 0\n");
    }
    return (fclose(d) == 0 && rc == 0) ? 0 : -1;
}

/* State index of the term state (bit, axis), -1 if the run lacks it. */
static int term_state(const hs_replay_result_t *res, unsigned bit, int axis)
{
    for (int i = res->model; i < res->n_states; ++i) {
        int a;
        if (hs_replay_state_term(res->model, res->terms, i, &a) == bit && a == axis) {
            return i;
        }
    }
    return -1;
}

/* One line x(T) = x0 + c (T - T0) of states i0 (value) and ic (its
 * coefficient, -1: none) at dT, with its sigma:
 *   var = P00 + 2 dT P0c + dT^2 Pcc; the truth line likewise (NAN without). */
static void line_at(const hs_replay_result_t *res, int i0, int ic, double dt, double *v, double *sd, double *truth)
{
    const int n = res->n_states;
    const double *P = res->cov;
    double s0, sc = 0.0;
    const double x0 = hs_replay_state_value(&res->est, res->model, i0, &s0);
    const double c = ic >= 0 ? hs_replay_state_value(&res->est, res->model, ic, &sc) : 0.0;
    *v = x0 + c * dt;
    double var = P[i0 * n + i0];
    if (ic >= 0) {
        var += 2.0 * dt * P[i0 * n + ic] + dt * dt * P[ic * n + ic];
    }
    *sd = var > 0 ? sqrt(var) : 0.0;
    *truth = res->have_truth ? res->truth[i0] + (ic >= 0 ? res->truth[ic] * dt : 0.0) : (double)NAN;
}

/* plot_terms.dat: b(T) and the diagonal of D(T) over the log's
 * temperature range: T, then per line value, sigma, truth (b_x b_y b_z
 * D11 D22 D33). */
static int write_terms_data(const fig_t *f)
{
    const hs_replay_result_t *res = f->res;
    FILE *d = open_in(f, "plot_terms.dat");
    if (d == NULL) {
        return -1;
    }
    fprintf(d, "# temp_C then value sigma truth of b_x b_y b_z (nT) D11 D22 D33 (10^-3); T0 = %g C\n",
            res->temp_ref_C);
    const double lo = res->temp_min_C, hi = res->temp_max_C;
    for (int k = 0; k <= HS_PLOT_TERM_STEPS; ++k) {
        const double t = lo + (hi - lo) * (double)k / HS_PLOT_TERM_STEPS, dt = t - res->temp_ref_C;
        fprintf(d, "%.4f", t);
        for (int i = 0; i < 6; ++i) {
            const int bias = i < 3;
            const int i0 = i; /* b_x b_y b_z D11 D22 D33 are states 0..5 */
            const int ic = term_state(res, bias ? MAGCAL_TERM_TEMP_BIAS : MAGCAL_TERM_TEMP_SCALE, i % 3);
            const double scale = bias ? 1.0 : 1000.0;
            double v, sd, tr;
            line_at(res, i0, ic, dt, &v, &sd, &tr);
            fprintf(d, " %.9g %.6g %.9g", v * scale, sd * scale, tr * scale);
        }
        fputc('\n', d);
        if (!(hi > lo)) {
            break; /* a constant temperature: one point */
        }
    }
    return fclose(d) == 0 ? 0 : -1;
}

/* temperature.png: the residual against the temperature, before and after. */
static void plot_temperature(FILE *g, const fig_t *f)
{
    const hs_replay_result_t *res = f->res;
    fprintf(g, "set terminal pngcairo size 1300,900 font ',11'\nset output 'temperature.png'\n");
    fprintf(g, "set multiplot layout 2,1 title 'Residual |B_{cal}| - href against the sensor temperature'\n");
    fprintf(g, "set xlabel 'temperature (C)'\nset key outside bottom center horizontal\n");
    fprintf(g, "set title '%s'\nset ylabel 'residual (nT)'\n",
            res->terms != 0u ? "before: the final estimate without its terms (T = T0, a = 0)" : "before: raw reading");
    fprintf(g, "plot 'plot_temp.dat' using 1:($4==1?$2:NaN) with points pt 7 ps 0.3 lc rgb '#969696' title 'used', "
               "'' using 1:($4==0?$2:NaN) with points pt 6 ps 0.5 lc rgb '#cb181d' title 'rejected'\n");
    fprintf(g, "set title 'after: the final estimate%s'\n",
            res->terms != 0u ? " with its terms" : " (no temperature term: --terms none, or no temp column)");
    fprintf(g, "plot 'plot_temp.dat' using 1:($4==1?$3:NaN) with points pt 7 ps 0.3 lc rgb '#08519c' title 'used', "
               "'' using 1:($4==0?$3:NaN) with points pt 6 ps 0.5 lc rgb '#cb181d' title 'rejected'\n");
    fprintf(g, "unset multiplot\n");
}

/* terms.png: b(T) and D(T) with their 1-sigma bands, and the truth. */
static void plot_terms(FILE *g, const fig_t *f)
{
    const hs_replay_result_t *res = f->res;
    static const char *const name[6] = {"b_x", "b_y", "b_z", "D11", "D22", "D33"};
    fprintf(g, "set terminal pngcairo size 1600,950 font ',10'\nset output 'terms.png'\n");
    fprintf(g, "set multiplot layout 2,3 title 'b(T) = b_0 + c_b (T - T_0) and D(T) = D_0 + c_D (T - T_0), "
               "T_0 = %g C, over the log''s temperatures, with the 1-sigma band'\n",
            res->temp_ref_C);
    fprintf(g, "set xlabel 'temperature (C)'\nset key outside bottom center horizontal\n");
    for (int i = 0; i < 6; ++i) {
        const int col = 2 + 3 * i;
        fprintf(g, "set title '%s(T)'\nset ylabel '%s'\n", name[i], i < 3 ? "nT" : "10^{-3}");
        fprintf(g, "plot 'plot_terms.dat' using 1:($%d-$%d):($%d+$%d) with filledcurves lc rgb '#c6dbef' "
                   "title '+/- 1 sigma', '' using 1:%d with lines lw 2 lc rgb '#08519c' title 'estimate'",
                col, col + 1, col, col + 1, col);
        if (res->have_truth) {
            fprintf(g, ", '' using 1:%d with lines dt 2 lw 2 lc rgb 'black' title 'truth'", col + 2);
        }
        fputc('\n', g);
    }
    fprintf(g, "unset multiplot\n");
}

/* ---- the script -------------------------------------------------------- */

/* The time axis: UTC, or seconds/hours since the first sample. */
static void time_axis(FILE *g, fig_t *f)
{
    const hs_replay_result_t *res = f->res;
    const double span = res->n_pts > 0 ? res->t_last_s - res->t_first_s : 0.0;
    const double t0 = res->n_pts > 0 ? res->t_first_s : 0.0;
    f->utc = isfinite(f->log->unix_first_s) && isfinite(t0);
    if (f->utc) {
        char first[40];
        hs_format_utc(f->log->unix_first_s, first, sizeof first);
        snprintf(f->x, sizeof f->x, "($1+%.6f)", f->log->unix_first_s - t0);
        fprintf(g, "set xdata time\nset format x \"%s\"\nset xlabel 'UTC (log from %s)'\n",
                span > 12 * 3600.0 ? "%d %b\\n%H:%M" : span > 600.0 ? "%H:%M" : "%H:%M:%S", first);
    } else {
        const int hours = span > HS_PLOT_HOURS_ABOVE_S;
        snprintf(f->x, sizeof f->x, "(($1-%.6f)/%g)", t0, hours ? 3600.0 : 1.0);
        fprintf(g, "unset xdata\nset format x '%% h'\nset xlabel 'time since the first sample (%s)'\n",
                hours ? "h" : "s");
    }
}

/* A band (envelope) or points of plot_res.dat columns lo, hi. */
static void series(FILE *g, const fig_t *f, int envelope, int lo, const char *colour, const char *title)
{
    if (envelope) {
        fprintf(g, "'plot_res.dat' using %s:%d:%d with filledcurves lc rgb '%s' fs solid 0.6 title '%s (min/max "
                   "per bin)'",
                f->x, lo, lo + 1, colour, title);
    } else {
        fprintf(g, "'plot_res.dat' using %s:%d with points pt 7 ps 0.35 lc rgb '%s' title '%s'", f->x, lo, colour,
                title);
    }
}

/* residual.png: |B| - href before and after. */
static void plot_residuals(FILE *g, const fig_t *f, int envelope)
{
    const hs_replay_result_t *res = f->res;
    fprintf(g, "set terminal pngcairo size 1200,850 font ',11'\nset output 'residual.png'\n");
    fprintf(g, "set multiplot layout 2,1 title '|B| - |H| before and after calibration (RMS over "
               "valid samples: raw %.0f nT, final %.0f nT)'\n",
            res->rms_raw, res->rms_final);
    fprintf(g, "set title 'raw reading'\nset ylabel '|B_{raw}| - href (nT)'\nplot ");
    series(g, f, envelope, 2, "#969696", "raw");
    fprintf(g, "\nset title 'calibrated with the final estimate'\nset ylabel '|B_{cal}| - href (nT)'\nplot ");
    series(g, f, envelope, 4, "#08519c", "used by the filter");
    fprintf(g, ", \\\n     'plot_rej.dat' using %s:($4==1?$2:NaN) with points pt 5 ps 0.6 lc rgb '#fd8d3c' "
               "title 'used, beyond the gate with the final estimate', \\\n"
               "     'plot_rej.dat' using %s:($4==0?$2:NaN) with points pt 6 ps 0.8 lc rgb '#cb181d' "
               "title 'rejected by the filter'\n",
            f->x, f->x);
    fprintf(g, "unset multiplot\n");
}

/* innovation.png: the normalised innovation and the online residual. */
static void plot_innovation(FILE *g, const fig_t *f, int envelope)
{
    const double gate = sqrt((double)f->res->cfg.gate_nis);
    fprintf(g, "set output 'innovation.png'\n");
    fprintf(g, "set multiplot layout 2,1 title 'Innovation: the filter against each new sample'\n");
    fprintf(g, "set title 'normalised innovation (innovation / its predicted sigma); gate at +/- %.1f'\n"
               "set ylabel 'normalised innovation (-)'\ng = %.6g\nplot ",
            gate, gate);
    series(g, f, envelope, 8, "#08519c", "used");
    fprintf(g, ", \\\n     'plot_rej.dat' using %s:($4==0?$3:NaN) with points pt 6 ps 0.8 lc rgb '#cb181d' "
               "title 'rejected', \\\n"
               "     g with lines dt 2 lc rgb 'black' title 'gate', -g with lines dt 2 lc rgb 'black' notitle\n",
            f->x);
    fprintf(g, "set title 'online residual: the estimate available before each sample'\n"
               "set ylabel '|B_{cal}| - href (nT)'\nplot ");
    series(g, f, envelope, 6, "#238b45", "online");
    fprintf(g, "\nunset multiplot\n");
}

/* The verdict of a state as a panel title and its colour. */
static void verdict_title(FILE *g, const hs_replay_result_t *res, int i, const char *name)
{
    static const char *const word[3] = {"determined", "weakly determined", "NOT DETERMINED"};
    static const char *const colour[3] = {"#006d2c", "#d94801", "#cb181d"};
    const int d = (res->counters.used == 0) ? HS_DET_NONE : (int)res->det[i];
    fprintf(g, "set title \"%s: %s (sigma/prior %.2g)\" tc rgb '%s'\n", name, word[d], res->sigma_ratio[i], colour[d]);
}

static void panel(FILE *g, const fig_t *f, int col, int scol, double yscale, double x0, double xf, double sf,
                  double prior, double truth)
{
    if (isfinite(truth)) {
        x0 = (fabs(truth - xf) > fabs(x0 - xf)) ? truth : x0;
    }
    double half = HS_PLOT_SIGMA_MARGIN * sf;
    double path = fabs(xf - x0) * HS_PLOT_PATH_MARGIN;
    half = half > path ? half : path;
    half = half < HS_PLOT_PRIOR_SPAN * prior ? half : HS_PLOT_PRIOR_SPAN * prior;
    double lo = (x0 < xf ? x0 : xf) - half;
    double hi = (x0 > xf ? x0 : xf) + half;
    if (hi > lo && isfinite(lo) && isfinite(hi)) {
        fprintf(g, "set yrange [%.9g:%.9g]\n", lo * yscale, hi * yscale);
    } else {
        fprintf(g, "set autoscale y\n");
    }
    fprintf(g,
            "plot 'plot_est.csv' using %s:(($%d-3*$%d)*%g):(($%d+3*$%d)*%g) "
            "with filledcurves lc rgb '#c6dbef' title '+/- 3 sigma', \\\n"
            "     '' using %s:($%d*%g) with lines lw 2 lc rgb '#08519c' title 'estimate'",
            f->x, col, scol, yscale, col, scol, yscale, f->x, col, yscale);
    if (isfinite(truth)) {
        fprintf(g, ", \\\n     %.9g with lines dt 2 lw 2 lc rgb 'black' title 'truth'", truth * yscale);
    }
    fprintf(g, "\nset autoscale y\n");
}

/* Panel of state i: its verdict as the title, the estimate and its band. */
static void state_panel(FILE *g, const fig_t *f, int i, const char *name, const char *ylabel, int est_col,
                        double yscale)
{
    const hs_replay_result_t *res = f->res;
    double sf, prior;
    const double xf = hs_replay_state_value(&res->est, res->model, i, &sf);
    const double x0 = hs_replay_state_prior(&res->cfg, res->model, i, &prior);
    verdict_title(g, res, i, name);
    fprintf(g, "set ylabel '%s'\n", ylabel);
    panel(g, f, EST_COL_STATE0 + est_col, EST_COL_SIGMA0 + est_col, yscale, x0, xf, sf, prior,
          res->have_truth ? res->truth[i] : (double)NAN);
}

/* bias.png, D.png and (models 12, 18) K.png. */
static void plot_states(FILE *g, const fig_t *f)
{
    const hs_replay_result_t *res = f->res;
    fprintf(g, "set key outside right top vertical\n");
    fprintf(g, "set terminal pngcairo size 1300,950 font ',11'\nset output 'bias.png'\n");
    fprintf(g, "set multiplot layout 3,1 title 'Bias estimate with its 3-sigma band'\n");
    static const char *const bn[3] = {"b_x", "b_y", "b_z"};
    for (int i = 0; i < 3; ++i) {
        state_panel(g, f, i, bn[i], "nT", i, 1.0);
    }
    fprintf(g, "unset multiplot\n");

    fprintf(g, "set terminal pngcairo size 1600,950 font ',10'\nset output 'D.png'\n");
    fprintf(g, "set multiplot layout 2,3 title 'Scale and non-orthogonality D (10^{-3}) with the 3-sigma band'\n");
    static const char *const dn[6] = {"D11", "D22", "D33", "D12", "D13", "D23"};
    for (int i = 0; i < 6; ++i) {
        state_panel(g, f, 3 + i, dn[i], "10^{-3}", 3 + i, 1000.0);
    }
    fprintf(g, "unset multiplot\n");

    if (res->model != MAGCAL_MODEL_9) {
        fprintf(g, "set terminal pngcairo size 1700,%d font ',10'\nset output 'K.png'\n",
                res->model == MAGCAL_MODEL_18 ? 1050 : 950);
        fprintf(g, "set multiplot layout %s title 'Torquer coupling K (nT per unit duty; row = sensor axis, "
                   "column = coil) with the 3-sigma band'\n",
                res->model == MAGCAL_MODEL_18 ? "3,3" : "3,1");
        for (int r = 0; r < 3; ++r) {
            for (int c = 0; c < 3; ++c) {
                if (res->model == MAGCAL_MODEL_12 && r != c) {
                    continue;
                }
                char name[8];
                snprintf(name, sizeof name, "K%d%d", r + 1, c + 1);
                const int state = (res->model == MAGCAL_MODEL_12) ? 9 + r : 9 + 3 * r + c;
                state_panel(g, f, state, name, "nT per duty", 9 + 3 * r + c, 1.0);
            }
        }
        fprintf(g, "unset multiplot\n");
    }
}

/* misalignment.png (issue 15): the three angles of M = Rz Ry Rx in degrees
 * with their 3-sigma band and the truth. */
static void plot_misalignment(FILE *g, const fig_t *f)
{
    const hs_replay_result_t *res = f->res;
    const int nts = res->n_states - res->model;
    fprintf(g, "set terminal pngcairo size 1300,950 font ',11'\nset output 'misalignment.png'\n");
    fprintf(g, "set multiplot layout 3,1 title 'Misalignment of the sensor axes, M = Rz Ry Rx (deg), with its "
               "3-sigma band'\n");
    for (int i = res->model; i < res->n_states; ++i) {
        int axis;
        if (hs_replay_state_term(res->model, res->terms, i, &axis) != MAGCAL_TERM_MISALIGN) {
            continue;
        }
        const int j = i - res->model;
        double sf, prior;
        const double xf = hs_replay_state_value(&res->est, res->model, i, &sf);
        const double x0 = hs_replay_state_prior(&res->cfg, res->model, i, &prior);
        verdict_title(g, res, i, hs_replay_param_name(res, i));
        fprintf(g, "set ylabel 'deg'\n");
        panel(g, f, EST_COL_TERM0 + j, EST_COL_TERM0 + nts + j, HS_PLOT_DEG_PER_RAD, x0, xf, sf, prior,
              res->have_truth ? res->truth[i] : (double)NAN);
    }
    fprintf(g, "unset multiplot\n");
}

/* coverage.png: where the field pointed in the sensor frame. */
static void plot_coverage(FILE *g, const fig_t *f, double coverage)
{
    const hs_replay_result_t *res = f->res;
    fprintf(g, "unset xdata\nset format x '%% h'\nset key outside right top vertical\n");
    fprintf(g, "set terminal pngcairo size 1200,700 font ',11'\nset output 'coverage.png'\n");
    fprintf(g, "set title \"Field direction in the sensor frame over the used samples: %.0f %% of the sphere "
               "visited (10-degree cells), spread %.1f deg RMS\"\n",
            100.0 * coverage, res->dir_spread_deg);
    fprintf(g, "set xlabel 'azimuth atan2(b_y, b_x) (deg)'\nset ylabel 'elevation asin(b_z / |b|) (deg)'\n");
    fprintf(g, "set xrange [-180:180]\nset yrange [-90:90]\nset xtics 45\nset ytics 30\n");
    fprintf(g, "plot 'plot_cover.dat' using 1:2 with points pt 7 ps 0.3 lc rgb '#08519c' title 'raw field "
               "direction'");
    if (isfinite(res->mean_dir[0])) {
        fprintf(g, ", \\\n     '+' using (%.3f):(%.3f) every ::0::0 with points pt 3 ps 3 lw 2 lc rgb '#cb181d' "
                   "title 'mean direction'",
                atan2(res->mean_dir[1], res->mean_dir[0]) * HS_RAD_TO_DEG, asin(res->mean_dir[2]) * HS_RAD_TO_DEG);
    }
    fprintf(g, "\nset autoscale x\nset autoscale y\nset xtics autofreq\nset ytics autofreq\n");
}

/* histogram.png: the final residual against the predicted noise. */
static void plot_histogram(FILE *g, const fig_t *f, double sample_sigma, size_t outside)
{
    const double sig = predicted_sigma(f->res);
    fprintf(g, "set terminal pngcairo size 1100,650 font ',11'\nset output 'histogram.png'\n");
    fprintf(g, "set key outside bottom center horizontal\n");
    fprintf(g, "set title \"Residual |B_{cal}| - href of the used samples with the final estimate: RMS %.1f nT\\n"
               "predicted by the filter's noise model (sensor noise, reference sigma): %.1f nT\"\n",
            sample_sigma, sig);
    fprintf(g, "set xlabel 'residual with the final estimate (nT)'\nset ylabel 'density (1/nT)'\n");
    fprintf(g, "s = %.6g\nset style fill solid 0.5\n", sig);
    fprintf(g, "plot 'plot_hist.dat' using 1:2 with boxes lc rgb '#6baed6' title 'residuals (%zu beyond +/- %g "
               "sigma)', \\\n"
               "     exp(-x*x/(2*s*s))/(s*sqrt(2*pi)) with lines lw 2 lc rgb '#cb181d' title 'predicted: normal, "
               "sigma %.1f nT'\n",
            outside, HS_PLOT_HIST_SIGMAS, sig);
}

/* duty.png: the residual against each coil's duty, before and after. */
static void plot_duty(FILE *g)
{
    fprintf(g, "set terminal pngcairo size 1500,850 font ',10'\nset output 'duty.png'\n");
    fprintf(g, "set multiplot layout 2,3 title 'Residual against each coil duty: a slope before calibration is "
               "torquer coupling, none should remain after'\n");
    static const char *const coil[3] = {"x", "y", "z"};
    for (int before = 1; before >= 0; --before) {
        for (int c = 0; c < 3; ++c) {
            fprintf(g, "set title '%s calibration, coil %s'\nset xlabel 'duty u_%s'\nset ylabel '%s (nT)'\n",
                    before ? "before" : "after", coil[c], coil[c],
                    before ? "|B_{raw}| - href" : "|B_{cal}| - href");
            fprintf(g, "plot 'plot_duty.dat' using %d:%d with points pt 7 ps 0.3 lc rgb '%s' notitle\n", c + 1,
                    before ? 4 : 5, before ? "#969696" : "#08519c");
        }
    }
    fprintf(g, "unset multiplot\n");
}

/* correlation.png: the correlation matrix of the final estimate. */
static void plot_correlation(FILE *g, const fig_t *f)
{
    const int m = f->res->n_states;
    fprintf(g, "set terminal pngcairo size 1000,900 font ',10'\nset output 'correlation.png'\n");
    fprintf(g, "set title 'Correlation of the parameters in the final covariance (|rho| near 1: only a "
               "combination is determined)'\n");
    fprintf(g, "unset xlabel\nunset ylabel\nset xrange [-0.5:%d.5]\nset yrange [%d.5:-0.5]\n", m - 1, m - 1);
    fprintf(g, "set cbrange [-1:1]\nset palette defined (-1 '#2166ac', 0 'white', 1 '#b2182b')\n");
    fprintf(g, "set xtics (");
    for (int i = 0; i < m; ++i) {
        fprintf(g, "%s'%s' %d", i ? ", " : "", hs_replay_param_name(f->res, i), i);
    }
    fprintf(g, ") rotate by 90 right\nset ytics (");
    for (int i = 0; i < m; ++i) {
        fprintf(g, "%s'%s' %d", i ? ", " : "", hs_replay_param_name(f->res, i), i);
    }
    fprintf(g, ")\nset cblabel 'correlation'\nunset key\nset grid front noxtics noytics\n");
    fprintf(g, "plot 'plot_corr.dat' matrix with image, \\\n"
               "     '' matrix using 1:2:(sprintf('%%.2f', $3)) with labels font ',7'\n");
}

/* `gnuplot plots.gp` in out_dir, output to plots.log there. Returns its
 * exit status, HS_EXEC_FAILED when it cannot be started, -1 on another error. */
static int run_gnuplot(const char *out_dir)
{
    fflush(NULL);
    const pid_t pid = fork();
    if (pid < 0) {
        return -1;
    }
    if (pid == 0) {
        char *const argv[] = {"gnuplot", "plots.gp", NULL};
        const int fd = (chdir(out_dir) == 0) ? open("plots.log", O_WRONLY | O_CREAT | O_TRUNC, HS_LOG_MODE) : -1;
        if (fd < 0 || dup2(fd, STDOUT_FILENO) < 0 || dup2(fd, STDERR_FILENO) < 0) {
            _exit(HS_EXEC_FAILED - 1);
        }
        close(fd);
        execvp(argv[0], argv);
        _exit(HS_EXEC_FAILED);
    }
    int status = 0;
    while (waitpid(pid, &status, 0) < 0) {
        if (errno != EINTR) {
            return -1;
        }
    }
    return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

/* The script; the data files are written first. 0 or -1. */
static int write_script(fig_t *f, FILE *g)
{
    int envelope = 0;
    double coverage = 0.0, sample_sigma = NAN;
    size_t outside = 0;
    if (write_residual_data(f, &envelope) != 0 || write_estimate_data(f) != 0 ||
        write_scatter_data(f, &coverage) != 0 || write_histogram_data(f, &sample_sigma, &outside) != 0 ||
        write_correlation_data(f) != 0 || (f->log->have_temp && write_temperature_data(f) != 0) ||
        ((f->res->terms & (MAGCAL_TERM_TEMP_BIAS | MAGCAL_TERM_TEMP_SCALE)) != 0u && isfinite(f->res->temp_min_C) &&
         write_terms_data(f) != 0)) {
        return -1;
    }
    fprintf(g, "# gnuplot script written by host_sim replay; run it in this folder (gnuplot plots.gp)\n");
    fprintf(g, "set grid\nset key outside bottom center horizontal noopaque nobox\n");
    time_axis(g, f);
    plot_residuals(g, f, envelope);
    plot_innovation(g, f, envelope);
    fprintf(g, "set datafile separator ','\nset datafile columnheaders\n");
    plot_states(g, f);
    if ((f->res->terms & MAGCAL_TERM_MISALIGN) != 0u) {
        plot_misalignment(g, f);
    }
    fprintf(g, "set title tc default\nset datafile separator whitespace\nset datafile nocolumnheaders\n");
    plot_coverage(g, f, coverage);
    plot_histogram(g, f, sample_sigma, outside);
    if (f->res->model != MAGCAL_MODEL_9 || f->log->have_duty) {
        plot_duty(g);
    }
    plot_correlation(g, f);
    const int temp_terms = (f->res->terms & (MAGCAL_TERM_TEMP_BIAS | MAGCAL_TERM_TEMP_SCALE)) != 0u &&
                           isfinite(f->res->temp_min_C);
    if (f->log->have_temp || temp_terms) {
        fprintf(g, "set autoscale x\nset autoscale y\nset xtics autofreq norotate\nset ytics autofreq\nset key\n"
                   "set grid\nunset xdata\nset format x '%% h'\n");
    }
    if (f->log->have_temp) {
        plot_temperature(g, f);
    }
    if (temp_terms) {
        plot_terms(g, f);
    }
    fprintf(g, "unset output\n");
    return 0;
}

int hs_replay_plot(const hs_replay_opts_t *o, const hs_log_t *log, hs_store_t *rows, hs_store_t *pts,
                   const hs_replay_result_t *res, FILE *err)
{
    fig_t f;
    memset(&f, 0, sizeof f);
    f.dir = o->out_dir;
    f.o = o;
    f.log = log;
    f.rows = rows;
    f.pts = pts;
    f.res = res;
    f.err = err;
    f.gap_s = gap_threshold(pts);
    char path[4096];
    for (int k = 0; k < HS_REPLAY_N_FIGURES; ++k) {
        snprintf(path, sizeof path, "%s/%s", o->out_dir, figure_file[k]);
        (void)unlink(path); /* a figure of an earlier run must not pass for this one's */
    }
    snprintf(path, sizeof path, "%s/plots.gp", o->out_dir);
    FILE *g = fopen(path, "w");
    if (g == NULL) {
        fprintf(err, "replay: cannot write %s\n", path);
        return -1;
    }
    const int ok = write_script(&f, g) == 0;
    if (fclose(g) != 0 || !ok) {
        fprintf(err, "replay: cannot write the plot data in %s\n", o->out_dir);
        return -1;
    }
    const int rc = run_gnuplot(o->out_dir);
    if (rc == HS_EXEC_FAILED) {
        fprintf(err, "replay: plots skipped: gnuplot not found (install gnuplot-nox); the script is %s\n", path);
        return -1;
    }
    if (rc != 0) {
        fprintf(err, "replay: gnuplot failed (see %s/plots.log)\n", o->out_dir);
        return -1;
    }
    int n_png = 0;
    for (int k = 0; k < HS_REPLAY_N_FIGURES; ++k) {
        snprintf(path, sizeof path, "%s/%s", o->out_dir, figure_file[k]);
        n_png += access(path, R_OK) == 0;
    }
    return n_png;
}
