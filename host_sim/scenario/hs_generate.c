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
            "writes the log (columns t,bx,by,bz,ux,uy,uz,href,lat,lon,alt,utc) and the truth JSON.\n"
            "--set is applied after the file, --seed after both. Either output may be left out,\n"
            "not both. SCENARIO.scn may be '-' for the defaults alone.\n\n");
    hs_scenario_print_keys(out);
}

int hs_cmd_generate(int argc, char **argv)
{
    const char *scn = NULL, *log_path = NULL, *truth_path = NULL, *seed_text = NULL;
    /* --set assignments are applied after the file: remember them */
    const char **sets = calloc((size_t)argc + 1u, sizeof *sets);
    int n_sets = 0;
    if (sets == NULL) {
        fprintf(stderr, "generate: out of memory\n");
        return 1;
    }
    int status = 2;
    for (int i = 1; i < argc; ++i) {
        const char *a = argv[i];
        if (strcmp(a, "--help") == 0 || strcmp(a, "-h") == 0) {
            usage(stdout);
            free(sets);
            return 0;
        }
        if ((strcmp(a, "--log") == 0 || strcmp(a, "--truth") == 0 || strcmp(a, "--set") == 0
             || strcmp(a, "--seed") == 0)) {
            if (i + 1 >= argc) {
                fprintf(stderr, "generate: %s needs a value\n", a);
                goto done;
            }
            const char *v = argv[++i];
            if (strcmp(a, "--log") == 0) {
                log_path = v;
            } else if (strcmp(a, "--truth") == 0) {
                truth_path = v;
            } else if (strcmp(a, "--set") == 0) {
                sets[n_sets++] = v;
            } else {
                seed_text = v;
            }
        } else if (a[0] == '-' && a[1] != '\0') {
            fprintf(stderr, "generate: unknown option '%s' (see --help)\n", a);
            goto done;
        } else if (scn == NULL) {
            scn = a;
        } else {
            fprintf(stderr, "generate: more than one scenario file ('%s', '%s')\n", scn, a);
            goto done;
        }
    }
    if (scn == NULL || (log_path == NULL && truth_path == NULL)) {
        usage(stderr);
        goto done;
    }

    hs_scenario_t sc;
    char err[768];
    hs_scenario_defaults(&sc);
    status = 1;
    if (strcmp(scn, "-") != 0 && hs_scenario_load_file(scn, &sc, err, sizeof err) != 0) {
        fprintf(stderr, "generate: %s\n", err);
        goto done;
    }
    for (int j = 0; j < n_sets; ++j) {
        if (hs_scenario_set_assign(&sc, sets[j], err, sizeof err) != 0) {
            fprintf(stderr, "generate: --set %s: %s\n", sets[j], err);
            goto done;
        }
    }
    if (seed_text != NULL && hs_scenario_set(&sc, "seed", seed_text, err, sizeof err) != 0) {
        fprintf(stderr, "generate: --seed: %s\n", err);
        goto done;
    }
    const clock_t c0 = clock();
    hs_truth_t tr;
    if (hs_scenario_write(&sc, log_path, truth_path, &tr, err, sizeof err) != 0) {
        fprintf(stderr, "generate: %s\n", err);
        goto done;
    }
    const double cpu = (double)(clock() - c0) / (double)CLOCKS_PER_SEC;
    fprintf(stderr,
            "generate: %s (%s, seed %llu): %llu samples, %llu valid, %llu missing, %llu outliers, "
            "%llu saturated; noise floor %.2f nT; |H| %.0f..%.0f nT; final rate %.3f deg/s; %.2f s CPU\n",
            sc.name, scn, (unsigned long long)sc.seed, (unsigned long long)tr.samples,
            (unsigned long long)tr.valid, (unsigned long long)tr.missing,
            (unsigned long long)tr.outliers, (unsigned long long)tr.saturated, tr.noise_floor_nT,
            tr.href_min_nT, tr.href_max_nT, tr.rate_final_deg_s, cpu);
    status = 0;
done:
    free(sets);
    return status;
}
