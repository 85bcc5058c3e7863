/* SPDX-License-Identifier: Apache-2.0 */
/* hs_replay_plot: the PNG figures of a replay, drawn by gnuplot from
 * estimates.csv and residuals.csv in the output folder. The gnuplot script
 * is kept there (plots.gp) so a user can restyle and rerun it. gnuplot is
 * run with an argument vector in that folder: no shell sees a file name. */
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

/* Columns of estimates.csv (1-based, as gnuplot counts) */
#define EST_COL_STATE0 5
#define EST_COL_SIGMA0 23
#define EST_COL_USED 4
/* Columns of residuals.csv */
#define RES_COL_USED 4
#define RES_COL_RAW 6
#define RES_COL_ONLINE 7
#define RES_COL_FINAL 8
#define RES_COL_NINNOV 9
#define RES_COL_FLAGGED 10

#define HS_PLOT_MAX_POINTS 4000   /* parameter curves are thinned to about this many rows */
#define HS_PLOT_HOURS_ABOVE_S 7200.0
#define HS_LOG_MODE 0644
/* exit status of the child when gnuplot cannot be started (as a shell's) */
#define HS_EXEC_FAILED 127

/* One parameter against time with its 3-sigma band. The y range shows the
 * path from the initial value to the final one with a margin of several
 * final sigmas (at most HS_PLOT_PRIOR_SPAN prior sigmas), so the
 * wide early band does not flatten the converged part. */
#define HS_PLOT_SIGMA_MARGIN 15.0
#define HS_PLOT_PRIOR_SPAN 3.5
#define HS_PLOT_PATH_MARGIN 0.15

static void panel(FILE *g, const char *title, const char *ylabel, int col, int scol, int every,
                  const char *x, double yscale, double x0, double xf, double sf, double prior,
                  double truth)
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
    fprintf(g, "set title '%s'\nset ylabel '%s'\n", title, ylabel);
    if (hi > lo && isfinite(lo) && isfinite(hi)) {
        fprintf(g, "set yrange [%.9g:%.9g]\n", lo * yscale, hi * yscale);
    } else {
        fprintf(g, "set autoscale y\n");
    }
    fprintf(g,
            "plot 'estimates.csv' every %d using (%s):(($%d-3*$%d)*%g):(($%d+3*$%d)*%g) "
            "with filledcurves lc rgb '#c6dbef' title '+/- 3 sigma', \\\n"
            "     '' every %d using (%s):($%d*%g) with lines lw 2 lc rgb '#08519c' title 'estimate'",
            every, x, col, scol, yscale, col, scol, yscale, every, x, col, yscale);
    if (isfinite(truth)) {
        fprintf(g, ", \\\n     %.9g with lines dt 2 lw 2 lc rgb 'black' title 'truth'", truth * yscale);
    }
    fputc('\n', g);
    fprintf(g, "set autoscale y\n");
}

/* Arguments of panel() for state i. */
static void state_panel(FILE *g, const hs_replay_result_t *res, int i, const char *title,
                        const char *ylabel, int col, int scol, int every, const char *x,
                        double yscale)
{
    double sf, prior;
    double xf = hs_replay_state_value(&res->est, res->model, i, &sf);
    double x0 = hs_replay_state_prior(&res->cfg, res->model, i, &prior);
    panel(g, title, ylabel, col, scol, every, x, yscale, x0, xf, sf, prior,
          res->have_truth ? res->truth[i] : (double)NAN);
}

/* residual.png: |B| - href before and after. */
static void plot_residuals(FILE *g, const hs_replay_result_t *res, const char *x)
{
    fprintf(g, "set terminal pngcairo size 1200,800 font ',11'\nset output 'residual.png'\n");
    fprintf(g, "set multiplot layout 2,1 title '|B| - |H| before and after calibration (RMS over "
               "valid samples: raw %.0f nT, final %.0f nT)'\n",
            res->rms_raw, res->rms_final);
    fprintf(g, "set title 'raw reading'\nset ylabel '|B_{raw}| - href (nT)'\n");
    fprintf(g, "plot 'residuals.csv' using (%s):%d with points pt 7 ps 0.4 lc rgb '#969696' "
               "title 'raw'\n",
            x, RES_COL_RAW);
    fprintf(g, "set title 'calibrated with the final estimate'\nset ylabel '|B_{cal}| - href (nT)'\n");
    fprintf(g, "set key outside top center horizontal noopaque nobox\n");
    fprintf(g,
            "plot 'residuals.csv' using (%s):($%d==1&&$%d==0?$%d:NaN) with points pt 7 ps 0.4 lc "
            "rgb '#08519c' title 'used by the filter', \\\n"
            "     '' using (%s):($%d==1&&$%d==1?$%d:NaN) with points pt 5 ps 0.6 lc rgb '#fd8d3c' "
            "title 'used, but beyond the gate with the final estimate', \\\n"
            "     '' using (%s):($%d==1?NaN:$%d) with points pt 6 ps 0.8 lc rgb '#cb181d' "
            "title 'rejected by the filter'\n",
            x, RES_COL_USED, RES_COL_FLAGGED, RES_COL_FINAL, x, RES_COL_USED, RES_COL_FLAGGED,
            RES_COL_FINAL, x, RES_COL_USED, RES_COL_FINAL);
    fprintf(g, "unset multiplot\nset key inside top right opaque box vertical\n");

}

/* innovation.png: the normalised innovation and the online residual. */
static void plot_innovation(FILE *g, const hs_replay_result_t *res, const char *x)
{
    fprintf(g, "set output 'innovation.png'\n");
    fprintf(g, "set multiplot layout 2,1 title 'Innovation: the filter against each new sample'\n");
    fprintf(g, "set title 'normalised innovation (innovation / its predicted sigma); gate at "
               "+/- %.1f'\nset ylabel 'normalised innovation (-)'\n",
            sqrt((double)res->cfg.gate_nis));
    fprintf(g,
            "set key outside top center horizontal noopaque nobox\ng = %.6g\nplot 'residuals.csv' using (%s):($%d==1?$%d:NaN) with points pt 7 ps 0.4 "
            "lc rgb '#08519c' title 'used', \\\n"
            "     '' using (%s):($%d==1?NaN:$%d) with points pt 6 ps 0.8 lc rgb '#cb181d' title "
            "'rejected', \\\n"
            "     g with lines dt 2 lc rgb 'black' title 'gate', -g with lines dt 2 lc rgb 'black' "
            "notitle\n",
            sqrt((double)res->cfg.gate_nis), x, RES_COL_USED, RES_COL_NINNOV, x, RES_COL_USED,
            RES_COL_NINNOV);
    fprintf(g, "set key inside top right opaque box vertical\n");
    fprintf(g, "set title 'online residual: the estimate available before each sample'\n"
               "set ylabel '|B_{cal}| - href (nT)'\n");
    fprintf(g, "plot 'residuals.csv' using (%s):%d with points pt 7 ps 0.4 lc rgb '#238b45' "
               "title 'online'\n",
            x, RES_COL_ONLINE);
    fprintf(g, "unset multiplot\n");

}

/* bias.png, D.png and (models 12, 18) K.png. Returns the number of PNGs. */
static int plot_states(FILE *g, const hs_replay_result_t *res, int every, const char *x)
{
    /* bias */
    fprintf(g, "set terminal pngcairo size 1200,900 font ',11'\nset output 'bias.png'\n");
    fprintf(g, "set multiplot layout 3,1 title 'Bias estimate with its 3-sigma band'\n");
    const char *axes = "xyz";
    for (int i = 0; i < 3; ++i) {
        char title[64];
        snprintf(title, sizeof title, "bias b_%c", axes[i]);
        state_panel(g, res, i, title, "nT", EST_COL_STATE0 + i, EST_COL_SIGMA0 + i, every, x, 1.0);
    }
    fprintf(g, "unset multiplot\n");

    /* D */
    fprintf(g, "set terminal pngcairo size 1400,900 font ',10'\nset output 'D.png'\n");
    fprintf(g, "set multiplot layout 2,3 title 'Scale and non-orthogonality D (10^{-3}) with "
               "the 3-sigma band'\n");
    static const char *const dn[6] = {"D11", "D22", "D33", "D12", "D13", "D23"};
    for (int i = 0; i < 6; ++i) {
        state_panel(g, res, 3 + i, dn[i], "10^{-3}", EST_COL_STATE0 + 3 + i,
                    EST_COL_SIGMA0 + 3 + i, every, x, 1000.0);
    }
    fprintf(g, "unset multiplot\n");

    int n_png = 4;
    if (res->model != MAGCAL_MODEL_9) {
        fprintf(g, "set terminal pngcairo size 1400,%d font ',10'\nset output 'K.png'\n",
                res->model == MAGCAL_MODEL_18 ? 1000 : 900);
        fprintf(g, "set multiplot layout %s title 'Torquer coupling K (nT per unit duty; row = "
                   "sensor axis, column = coil) with the 3-sigma band'\n",
                res->model == MAGCAL_MODEL_18 ? "3,3" : "3,1");
        for (int r = 0; r < 3; ++r) {
            for (int c = 0; c < 3; ++c) {
                if (res->model == MAGCAL_MODEL_12 && r != c) {
                    continue;
                }
                char title[32];
                snprintf(title, sizeof title, "K%d%d", r + 1, c + 1);
                int state = (res->model == MAGCAL_MODEL_12) ? 9 + r : 9 + 3 * r + c;
                state_panel(g, res, state, title, "nT per duty", EST_COL_STATE0 + 9 + 3 * r + c,
                            EST_COL_SIGMA0 + 9 + 3 * r + c, every, x, 1.0);
            }
        }
        fprintf(g, "unset multiplot\n");
        ++n_png;
    }
    return n_png;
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

int hs_replay_plot(const char *out_dir, const hs_replay_result_t *res, FILE *err)
{
    size_t len = strlen(out_dir) + 32;
    char *script = malloc(len);
    if (script == NULL) {
        return -1;
    }
    snprintf(script, len, "%s/plots.gp", out_dir);
    FILE *g = fopen(script, "w");
    if (g == NULL) {
        fprintf(err, "replay: cannot write %s\n", script);
        free(script);
        return -1;
    }
    double span = res->n_pts > 0 ? res->t_last_s - res->t_first_s : 0.0;
    double t0 = res->n_pts > 0 ? res->t_first_s : 0.0;
    int hours = span > HS_PLOT_HOURS_ABOVE_S;
    char x[64];
    snprintf(x, sizeof x, "($1-%.6f)/%g", t0, hours ? 3600.0 : 1.0);
    const char *xlabel = hours ? "time since the first sample (h)" : "time since the first sample (s)";
    int every = (int)(res->n_pts / HS_PLOT_MAX_POINTS) + 1;

    fprintf(g, "# gnuplot script written by host_sim replay; run it in this folder\n");
    fprintf(g, "set datafile separator ','\nset datafile columnheaders\n");
    fprintf(g, "set grid\nset key top right opaque box\nset xlabel '%s'\n", xlabel);

    plot_residuals(g, res, x);
    plot_innovation(g, res, x);
    const int n_png = plot_states(g, res, every, x);
    fprintf(g, "unset output\n");
    fclose(g);

    const int rc = run_gnuplot(out_dir);
    if (rc == HS_EXEC_FAILED) {
        fprintf(err, "replay: plots skipped: gnuplot not found (install gnuplot-nox); the script is %s\n",
                script);
        free(script);
        return -1;
    }
    if (rc != 0) {
        fprintf(err, "replay: gnuplot failed (see %s/plots.log)\n", out_dir);
        free(script);
        return -1;
    }
    free(script);
    return n_png;
}
