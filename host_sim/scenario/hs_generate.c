/* SPDX-License-Identifier: Apache-2.0 */
/* host_sim generate: write a synthetic log and its truth from a scenario file. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "hs_scenario.h"

static void usage(FILE *out)
{
    fprintf(out,
            "usage: host_sim generate SCENARIO.scn --log OUT.csv --truth OUT.json\n"
            "                         [--set key=value ...] [--seed N]\n\n"
            "Runs the scenario (orbit, IGRF-14, attitude dynamics, torquers, sensor errors) and\n"
            "writes the log (columns t,bx,by,bz,ux,uy,uz,href,lat,lon,alt,utc, then temp, aux1, aux2,\n"
            "qw,qx,qy,qz,att_sigma_deg,hx,hy,hz when their terms are on) and the truth JSON.\n"
            "--set is applied after the file, --seed after both. Either output may be left out,\n"
            "not both. SCENARIO.scn may be '-' for the defaults alone.\n\n");
    hs_scenario_print_keys(out);
}

/* The command line: paths, the --set assignments (applied after the file)
 * and the seed. */
typedef struct {
    const char *scn, *log_path, *truth_path, *seed_text;
    const char **sets;
    int n_sets;
} gen_args_t;

/* Returns -1 to go on, else the exit status (0 for --help, 2 for usage). */
static int parse_args(int argc, char **argv, gen_args_t *g)
{
    for (int i = 1; i < argc; ++i) {
        const char *a = argv[i];
        if (strcmp(a, "--help") == 0 || strcmp(a, "-h") == 0) {
            usage(stdout);
            return 0;
        }
        if ((strcmp(a, "--log") == 0 || strcmp(a, "--truth") == 0 || strcmp(a, "--set") == 0
             || strcmp(a, "--seed") == 0)) {
            if (i + 1 >= argc) {
                fprintf(stderr, "generate: %s needs a value\n", a);
                return 2;
            }
            const char *v = argv[++i];
            if (strcmp(a, "--log") == 0) {
                g->log_path = v;
            } else if (strcmp(a, "--truth") == 0) {
                g->truth_path = v;
            } else if (strcmp(a, "--set") == 0) {
                g->sets[g->n_sets++] = v;
            } else {
                g->seed_text = v;
            }
        } else if (a[0] == '-' && a[1] != '\0') {
            fprintf(stderr, "generate: unknown option '%s' (see --help)\n", a);
            return 2;
        } else if (g->scn == NULL) {
            g->scn = a;
        } else {
            fprintf(stderr, "generate: more than one scenario file ('%s', '%s')\n", g->scn, a);
            return 2;
        }
    }
    if (g->scn == NULL || (g->log_path == NULL && g->truth_path == NULL)) {
        usage(stderr);
        return 2;
    }
    return -1;
}

/* The file, then the --set assignments, then --seed. */
static int build_scenario(const gen_args_t *g, hs_scenario_t *sc)
{
    char err[768];
    hs_scenario_defaults(sc);
    if (strcmp(g->scn, "-") != 0 && hs_scenario_load_file(g->scn, sc, err, sizeof err) != 0) {
        fprintf(stderr, "generate: %s\n", err);
        return -1;
    }
    for (int j = 0; j < g->n_sets; ++j) {
        if (hs_scenario_set_assign(sc, g->sets[j], err, sizeof err) != 0) {
            fprintf(stderr, "generate: --set %s: %s\n", g->sets[j], err);
            return -1;
        }
    }
    if (g->seed_text != NULL && hs_scenario_set(sc, "seed", g->seed_text, err, sizeof err) != 0) {
        fprintf(stderr, "generate: --seed: %s\n", err);
        return -1;
    }
    return 0;
}

static void report(const hs_scenario_t *sc, const char *scn, const hs_truth_t *tr, double cpu)
{
    fprintf(stderr,
            "generate: %s (%s, seed %llu): %llu samples, %llu valid, %llu missing, %llu outliers, "
            "%llu saturated; noise floor %.2f nT; |H| %.0f..%.0f nT; final rate %.3f deg/s; %.2f s CPU\n",
            sc->name, scn, (unsigned long long)sc->seed, (unsigned long long)tr->samples,
            (unsigned long long)tr->valid, (unsigned long long)tr->missing, (unsigned long long)tr->outliers,
            (unsigned long long)tr->saturated, tr->noise_floor_nT, tr->href_min_nT, tr->href_max_nT,
            tr->rate_final_deg_s, cpu);
    if (sc->spike_rate > 0.0) {
        fprintf(stderr, "generate: %llu spikes\n", (unsigned long long)tr->spikes);
    }
    if (sc->temp_profile != HS_TEMP_NONE) {
        fprintf(stderr, "generate: temperature %.2f..%.2f C (mean %.2f), sunlit %.1f %% of the samples\n",
                tr->temp_min_C, tr->temp_max_C, tr->temp_mean_C,
                100.0 * (double)tr->sunlit / (double)(tr->samples > 0 ? tr->samples : 1));
    }
    if (sc->att_frame != HS_ATT_NONE) {
        fprintf(stderr, "generate: attitude (%s) on %llu samples, error RMS %.4f deg\n",
                hs_att_frame_name(sc->att_frame), (unsigned long long)tr->att_samples, tr->att_err_rms_deg);
    }
}

int hs_cmd_generate(int argc, char **argv)
{
    gen_args_t g;
    memset(&g, 0, sizeof g);
    g.sets = calloc((size_t)argc + 1u, sizeof *g.sets);
    if (g.sets == NULL) {
        fprintf(stderr, "generate: out of memory\n");
        return 1;
    }
    int status = parse_args(argc, argv, &g);
    if (status < 0) {
        hs_scenario_t sc;
        hs_truth_t tr;
        char err[768];
        status = 1;
        if (build_scenario(&g, &sc) == 0) {
            const clock_t c0 = clock();
            if (hs_scenario_write(&sc, g.log_path, g.truth_path, &tr, err, sizeof err) != 0) {
                fprintf(stderr, "generate: %s\n", err);
            } else {
                report(&sc, g.scn, &tr, (double)(clock() - c0) / (double)CLOCKS_PER_SEC);
                status = 0;
            }
        }
    }
    free(g.sets);
    return status;
}
