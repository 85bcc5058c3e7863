/* SPDX-License-Identifier: Apache-2.0 */
/* hs_replay: `host_sim replay LOG [options]` (see docs/replay.md): read the
 * options and the log, run the passes, write the outputs, print the summary.
 * The rows and the per-sample records live in temporary files (hs_store.h),
 * so that memory stays bounded whatever the length of the log. */
#define _POSIX_C_SOURCE 200809L

#include <errno.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <sys/types.h>

#include "../commands.h"
#include "hs_replay.h"
#include "hs_uplink.h"

#define HS_DIR_MODE 0777

/* mkdir -p */
static int make_dirs(const char *path)
{
    size_t len = strlen(path);
    char *p = malloc(len + 1);
    if (p == NULL) {
        return -1;
    }
    memcpy(p, path, len + 1);
    for (size_t i = 1; i <= len; ++i) {
        if (p[i] == '/' || p[i] == '\0') {
            char c = p[i];
            p[i] = '\0';
            if (mkdir(p, HS_DIR_MODE) != 0 && errno != EEXIST) {
                free(p);
                return -1;
            }
            p[i] = c;
        }
    }
    free(p);
    struct stat st;
    return (stat(path, &st) == 0 && S_ISDIR(st.st_mode)) ? 0 : -1;
}

static char *join(const char *dir, const char *name)
{
    size_t n = strlen(dir) + strlen(name) + 2;
    char *s = malloc(n);
    if (s != NULL) {
        snprintf(s, n, "%s/%s", dir, name);
    }
    return s;
}

/* A replay command in progress. */
typedef struct {
    hs_replay_opts_t o;
    hs_log_t log;
    hs_store_t rows;
    hs_store_t pts;
    hs_replay_result_t res;
    char *p_est, *p_sum, *p_res;
} replay_cmd_t;

/* Inputs that must be there before any work. 0 or an exit status. */
static int check_inputs(replay_cmd_t *c)
{
    if (c->o.truth_path != NULL) {
        struct stat st;
        FILE *t = fopen(c->o.truth_path, "rb");
        if (t == NULL) {
            fprintf(stderr, "replay: --truth %s: %s\n", c->o.truth_path, strerror(errno));
            return HS_EXIT_USAGE;
        }
        const int dir = fstat(fileno(t), &st) == 0 && S_ISDIR(st.st_mode);
        fclose(t);
        if (dir) {
            fprintf(stderr, "replay: --truth %s: is a directory, not a truth file\n", c->o.truth_path);
            return HS_EXIT_USAGE;
        }
    }
    return HS_EXIT_OK;
}

/* Each row of the log into the row store. */
static int keep_row(void *ctx, const hs_log_row_t *row)
{
    return hs_store_append(ctx, row);
}

/* Read the log into a row store on disk: the memory of a replay does not
 * grow with the log. 0 or HS_EXIT_INPUT (nothing written). */
static int read_log(replay_cmd_t *c)
{
    const hs_replay_opts_t *o = &c->o;
    if (hs_store_file(&c->rows, sizeof(hs_log_row_t)) != 0 || hs_store_file(&c->pts, sizeof(hs_replay_point_t)) != 0) {
        fprintf(stderr, "replay: cannot create a temporary file (TMPDIR): %s\n", strerror(errno));
        return HS_EXIT_INPUT;
    }
    hs_log_status_t ls = hs_log_scan(o->log_path, &o->log, &c->log, keep_row, &c->rows, stderr);
    if (ls != HS_LOG_OK) {
        fprintf(stderr, "replay: %s cannot be used; nothing was written\n", o->log_path);
        return HS_EXIT_INPUT;
    }
    if (c->log.bad_total > 0) {
        fprintf(stderr, "replay: %s: %zu bad line%s skipped, the rest is used\n", o->log_path, c->log.bad_total,
                c->log.bad_total == 1 ? "" : "s");
    }
    if (c->log.n == 0) {
        fprintf(stderr, "replay: %s: no usable sample in the log; nothing was written\n", o->log_path);
        return HS_EXIT_INPUT;
    }
    if (hs_replay_check_terms(o, &c->log, stderr) != 0) {
        fprintf(stderr, "replay: %s cannot be used; nothing was written\n", o->log_path);
        return HS_EXIT_INPUT;
    }
    if (!c->log.have_duty && (o->model == MAGCAL_MODEL_12 || o->model == MAGCAL_MODEL_18)) {
        fprintf(stderr, "replay: warning: --model %d but the log has no duty columns (ux,uy,uz): "
                        "the duty is taken as 0 and K stays at its prior\n",
                o->model);
    }
    return HS_EXIT_OK;
}

/* The passes, with estimates.csv written as they go. */
static int run(replay_cmd_t *c)
{
    const hs_replay_opts_t *o = &c->o;
    if (make_dirs(o->out_dir) != 0) {
        fprintf(stderr, "replay: cannot create the output folder %s: %s\n", o->out_dir, strerror(errno));
        return HS_EXIT_OUTPUT;
    }
    c->p_est = join(o->out_dir, "estimates.csv");
    c->p_sum = join(o->out_dir, "summary.json");
    c->p_res = join(o->out_dir, "residuals.csv");
    FILE *est = c->p_est ? fopen(c->p_est, "w") : NULL;
    if (est == NULL || c->p_sum == NULL || c->p_res == NULL) {
        fprintf(stderr, "replay: cannot write %s\n", c->p_est ? c->p_est : o->out_dir);
        if (est != NULL) {
            fclose(est);
        }
        return HS_EXIT_OUTPUT;
    }
    hs_replay_write_estimates_header(est, hs_replay_resolve_all_terms(o, &c->log));
    int rc = hs_replay_run_store(o, &c->log, &c->rows, &c->pts, est, &c->res, stderr);
    if (fclose(est) != 0 && rc == HS_EXIT_OK) {
        fprintf(stderr, "replay: error writing %s\n", c->p_est);
        rc = HS_EXIT_OUTPUT;
    }
    return rc;
}

/* residuals.csv, the truth and its bound, summary.json, the plots, stdout. */
static int write_outputs(replay_cmd_t *c)
{
    const hs_replay_opts_t *o = &c->o;
    if (hs_replay_write_residuals_every(c->p_res, &c->pts, o->every) != 0) {
        fprintf(stderr, "replay: cannot write %s\n", c->p_res);
        return HS_EXIT_OUTPUT;
    }
    if (o->truth_path != NULL) {
        if (hs_replay_compare_truth(o->truth_path, &c->res, stderr) != 0) {
            return HS_EXIT_INPUT;
        }
        hs_replay_bound(o, &c->rows, &c->res);
    }
    if (hs_replay_write_summary_json(c->p_sum, o, &c->log, &c->res) != 0) {
        fprintf(stderr, "replay: cannot write %s\n", c->p_sum);
        return HS_EXIT_OUTPUT;
    }
    const int n_png = o->plots ? hs_replay_plot(o, &c->log, &c->rows, &c->pts, &c->res, stderr) : 0;
    if (hs_replay_write_html(o, &c->log, &c->res) != 0) {
        fprintf(stderr, "replay: cannot write %s/report.html\n", o->out_dir);
        return HS_EXIT_OUTPUT;
    }
    if (!o->quiet) {
        hs_replay_print_summary(stdout, o, &c->log, &c->res);
        printf("\n  outputs in %s/: summary.json estimates.csv residuals.csv report.html", o->out_dir);
        if (n_png > 0) {
            printf(" and %d figures (PNG)", n_png);
        }
        printf("\n  (%zu samples in %.2f s)\n", c->res.samples, c->res.run_time_s);
    }
    if (c->res.counters.used == 0) {
        fprintf(stderr, "replay: %s: no sample was used by the filter (all %zu rejected); nothing is "
                        "determined (exit %d)\n",
                o->log_path, c->res.samples, HS_EXIT_NO_DATA);
        return HS_EXIT_NO_DATA;
    }
    return HS_EXIT_OK;
}

static void release(replay_cmd_t *c)
{
    hs_store_close(&c->pts);
    hs_store_close(&c->rows);
    hs_replay_result_free(&c->res);
    free(c->p_est);
    free(c->p_sum);
    free(c->p_res);
    hs_log_free(&c->log);
    hs_replay_opts_free(&c->o);
}

int hs_cmd_replay(int argc, char **argv)
{
    static replay_cmd_t c; /* the result holds two covariances: off the stack */
    memset(&c, 0, sizeof c);
    hs_replay_opts_default(&c.o);
    int rc = hs_replay_parse_args(argc, argv, &c.o, stderr);
    if (rc == 1) {
        hs_replay_print_help(stdout);
        rc = HS_EXIT_OK;
    } else if (rc == 0) {
        rc = check_inputs(&c);
        if (rc == HS_EXIT_OK) {
            rc = read_log(&c);
        }
        if (rc == HS_EXIT_OK) {
            rc = run(&c);
        }
        if (rc == HS_EXIT_OK) {
            rc = write_outputs(&c);
        }
        if (rc == HS_EXIT_OK) {
            rc = hs_uplink_write(&c.o, &c.res, stderr);
        }
    }
    release(&c);
    return rc;
}
