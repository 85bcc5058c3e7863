/* SPDX-License-Identifier: Apache-2.0 */
/* hs_replay: `host_sim replay LOG [options]` (see docs/replay.md). */
#define _POSIX_C_SOURCE 200809L

#include <errno.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <sys/types.h>

#include "../commands.h"
#include "hs_replay.h"
#ifdef HS_REPLAY_HAVE_BATCH
#include "hs_batch.h"
#endif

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

int hs_cmd_replay(int argc, char **argv)
{
    hs_replay_opts_t o;
    hs_replay_opts_default(&o);
    int rc = hs_replay_parse_args(argc, argv, &o, stderr);
    if (rc == 1) {
        hs_replay_print_help(stdout);
        hs_replay_opts_free(&o);
        return HS_EXIT_OK;
    }
    if (rc != 0) {
        hs_replay_opts_free(&o);
        return rc;
    }

    if (o.truth_path != NULL) {
        FILE *t = fopen(o.truth_path, "rb");
        if (t == NULL) {
            fprintf(stderr, "replay: --truth %s: %s\n", o.truth_path, strerror(errno));
            hs_replay_opts_free(&o);
            return HS_EXIT_USAGE;
        }
        fclose(t);
    }

    hs_log_t log;
    hs_log_status_t ls = hs_log_read(o.log_path, &o.log, &log, stderr);
    if (ls != HS_LOG_OK) {
        fprintf(stderr, "replay: %s cannot be used; nothing was written\n", o.log_path);
        hs_log_free(&log);
        hs_replay_opts_free(&o);
        return HS_EXIT_INPUT;
    }
    if (log.bad_total > 0) {
        fprintf(stderr, "replay: %s: %zu bad line%s skipped, the rest is used\n", o.log_path,
                log.bad_total, log.bad_total == 1 ? "" : "s");
    }
    if (log.n == 0) {
        fprintf(stderr, "replay: %s: no usable sample in the log; nothing was written\n",
                o.log_path);
        hs_log_free(&log);
        hs_replay_opts_free(&o);
        return HS_EXIT_INPUT;
    }
    if (!log.have_duty && (o.model == MAGCAL_MODEL_12 || o.model == MAGCAL_MODEL_18)) {
        fprintf(stderr, "replay: warning: --model %d but the log has no duty columns (ux,uy,uz): "
                        "the duty is taken as 0 and K stays at its prior\n",
                o.model);
    }

    if (make_dirs(o.out_dir) != 0) {
        fprintf(stderr, "replay: cannot create the output folder %s: %s\n", o.out_dir,
                strerror(errno));
        hs_log_free(&log);
        hs_replay_opts_free(&o);
        return HS_EXIT_OUTPUT;
    }
    char *p_est = join(o.out_dir, "estimates.csv");
    char *p_sum = join(o.out_dir, "summary.json");
    char *p_res = join(o.out_dir, "residuals.csv");
    FILE *est = p_est ? fopen(p_est, "w") : NULL;
    hs_replay_result_t res;
    memset(&res, 0, sizeof res);
    rc = HS_EXIT_OK;
    if (est == NULL) {
        fprintf(stderr, "replay: cannot write %s\n", p_est ? p_est : o.out_dir);
        rc = HS_EXIT_OUTPUT;
    } else {
        hs_replay_write_estimates_header(est);
        rc = hs_replay_run(&o, &log, est, &res, stderr);
        if (fclose(est) != 0 && rc == HS_EXIT_OK) {
            fprintf(stderr, "replay: error writing %s\n", p_est);
            rc = HS_EXIT_OUTPUT;
        }
    }
    if (rc == HS_EXIT_OK) {
        if (hs_replay_write_residuals_csv(p_res, &res) != 0) {
            fprintf(stderr, "replay: cannot write %s\n", p_res);
            rc = HS_EXIT_OUTPUT;
        }
    }
    if (rc == HS_EXIT_OK && o.truth_path != NULL &&
        hs_replay_compare_truth(o.truth_path, &res, stderr) != 0) {
        rc = HS_EXIT_INPUT;
    }
#ifdef HS_REPLAY_HAVE_BATCH
    if (rc == HS_EXIT_OK && res.have_truth) {
        /* the bound of this log at the truth, with the filter's noise model */
        hs_crb_model_t m = {res.model,
                            {(double)res.cfg.sensor_noise_nT[0], (double)res.cfg.sensor_noise_nT[1],
                             (double)res.cfg.sensor_noise_nT[2]},
                            (double)res.cfg.ref_sigma_nT, (double)res.cfg.ref_sigma_rel};
        res.have_crb = hs_crb_log(&m, o.lag, res.truth, &log, res.crb_sigma, NULL) == 0;
    }
#endif
    if (rc == HS_EXIT_OK) {
        if (hs_replay_write_summary_json(p_sum, &o, &log, &res) != 0) {
            fprintf(stderr, "replay: cannot write %s\n", p_sum);
            rc = HS_EXIT_OUTPUT;
        }
    }
    int n_png = 0;
    if (rc == HS_EXIT_OK && o.plots) {
        n_png = hs_replay_plot(o.out_dir, &res, stderr);
    }
    if (rc == HS_EXIT_OK && !o.quiet) {
        hs_replay_print_summary(stdout, &o, &log, &res);
        printf("\n  outputs in %s/: summary.json estimates.csv residuals.csv", o.out_dir);
        if (n_png > 0) {
            printf(" residual.png innovation.png bias.png D.png%s", res.model != MAGCAL_MODEL_9 ? " K.png" : "");
        }
        printf("\n  (%zu samples in %.2f s)\n", res.samples, res.run_time_s);
    }
    hs_replay_result_free(&res);
    free(p_est);
    free(p_sum);
    free(p_res);
    hs_log_free(&log);
    hs_replay_opts_free(&o);
    return rc;
}
