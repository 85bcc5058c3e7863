/* SPDX-License-Identifier: Apache-2.0 */
#define _POSIX_C_SOURCE 200809L
/* End to end on one shipped scenario preset (RT_PRESET): generate the log
 * and its truth with host_sim generate, replay it, and check summary.json
 * against the truth:
 *   - every estimated parameter within 3 sigma of the truth (the bias
 *     against its value at the end of the log);
 *   - the residual with the final estimate within 10 % of the noise floor
 *     of the truth file (for a preset with a bias step: over the samples
 *     after the step, since one constant calibration cannot fit both sides);
 *   - honesty: a parameter outside 3 sigma must be reported not determined;
 *   - with torquer coupling, the 18-state run is at the floor and the
 *     9-state run is not; with lag 1, the lag-0 run is not at the floor. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>

#include "rt_util.h"

#ifndef RT_PRESET
#define RT_PRESET "bdot"
#endif

#define FLOOR_TOLERANCE 0.10 /* final RMS within 10 % of the floor */
#define TRUTH_SIGMAS 3.0
#define NOT_AT_FLOOR 1.5     /* a wrong model leaves at least this times the floor */
#define STEP_SETTLE_S 1500.0 /* after a bias step, time given to the filter to follow it */

typedef struct {
    char *json;
    double bias[3], D[6], K[9];
    double floor_nT;
    int lag;
    double step_t_s; /* time of the last bias step, NAN if none */
} truth_t;

static const char *g_dir;
static truth_t g_truth;
static char g_log[1024];
static char g_truth_path[1024];

static int setup(void **state)
{
    (void)state;
    g_dir = rt_tmpdir();
    snprintf(g_log, sizeof g_log, "%s", rt_path(g_dir, RT_PRESET ".csv"));
    char scn[1024], truth[1024];
    snprintf(scn, sizeof scn, "%s/host_sim/scenarios/%s.scn", rt_source_dir(), RT_PRESET);
    snprintf(truth, sizeof truth, "%s", rt_path(g_dir, RT_PRESET "_truth.json"));
    snprintf(g_truth_path, sizeof g_truth_path, "%s", truth);
    const char *argv[] = {"generate", scn, "--log", g_log, "--truth", truth, NULL};
    if (rt_run_generate(argv) != 0) {
        fprintf(stderr, "generate %s failed\n", scn);
        return -1;
    }
    truth_t *t = &g_truth;
    t->json = rt_read_file(truth);
    if (t->json == NULL) {
        return -1;
    }
    if (rt_json_numbers(t->json, "bias_final_nT", t->bias, 3) != 3 &&
        rt_json_numbers(t->json, "bias_nT", t->bias, 3) != 3) {
        return -1;
    }
    if (rt_json_numbers(t->json, "D", t->D, 6) != 6 || rt_json_numbers(t->json, "K_nT", t->K, 9) != 9 ||
        rt_json_numbers(t->json, "noise_floor_nT", &t->floor_nT, 1) != 1) {
        return -1;
    }
    double lag = 0;
    rt_json_numbers(t->json, "lag", &lag, 1);
    t->lag = (int)lag;
    t->step_t_s = NAN;
    const char *steps = strstr(t->json, "\"bias_steps\"");
    const char *p = steps;
    while (p != NULL && (p = strstr(p, "\"t_s\":")) != NULL && p < strstr(steps, "]")) {
        t->step_t_s = strtod(p + 6, NULL);
        p += 6;
    }
    return 0;
}

static int teardown(void **state)
{
    (void)state;
    free(g_truth.json);
    return 0;
}

/* Options each preset needs beyond the defaults (documented in docs/replay.md). */
static void preset_options(const char **argv, int *argc, char *lagbuf)
{
    snprintf(lagbuf, 8, "%d", g_truth.lag);
    argv[(*argc)++] = "--lag";
    argv[(*argc)++] = lagbuf;
    if (!isnan(g_truth.step_t_s)) {
        /* a bias that steps needs a random walk that lets it move */
        argv[(*argc)++] = "--bias-rw";
        argv[(*argc)++] = "1";
    }
}

static char *replay(const char *outname, const char *model, const char *lag_override)
{
    const char *argv[24];
    int argc = 0;
    char lagbuf[8];
    const char *out = rt_path(g_dir, outname);
    argv[argc++] = "replay";
    argv[argc++] = g_log;
    preset_options(argv, &argc, lagbuf);
    if (model != NULL) {
        argv[argc++] = "--model";
        argv[argc++] = model;
    }
    if (lag_override != NULL) {
        argv[argc++] = "--lag";
        argv[argc++] = lag_override;
    }
    argv[argc++] = "--truth";
    argv[argc++] = g_truth_path;
    argv[argc++] = "--out";
    argv[argc++] = out;
    argv[argc++] = "--no-plots";
    argv[argc++] = "--quiet";
    argv[argc] = NULL;
    assert_int_equal(rt_run_replay(NULL, argv), 0);
    char *js = rt_read_file(rt_path(out, "summary.json"));
    assert_non_null(js);
    return js;
}

/* RMS of final_nT in residuals.csv over valid rows with t >= t_min. */
static double final_rms_after(const char *outname, double t_min)
{
    char *csv = rt_read_file(rt_path(rt_path(g_dir, outname), "residuals.csv"));
    assert_non_null(csv);
    double ss = 0;
    long n = 0;
    char *save = NULL;
    char *line = strtok_r(csv, "\n", &save); /* header */
    while ((line = strtok_r(NULL, "\n", &save)) != NULL) {
        /* t_s,status,valid,used,href_nT,raw_nT,online_nT,final_nT,... */
        char *f[10] = {0};
        int k = 0;
        for (char *p = line; k < 10 && p != NULL; ++k) {
            f[k] = p;
            p = strchr(p, ',');
            if (p != NULL) {
                *p++ = '\0';
            }
        }
        if (k < 8 || atoi(f[2]) != 1 || strtod(f[0], NULL) < t_min || f[7][0] == '\0') {
            continue;
        }
        double r = strtod(f[7], NULL);
        ss += r * r;
        ++n;
    }
    free(csv);
    assert_true(n > 100);
    return sqrt(ss / (double)n);
}

static const char *const state_names[18] = {"b_x", "b_y", "b_z", "D11", "D22", "D33",
                                            "D12", "D13", "D23", "K11", "K12", "K13",
                                            "K21", "K22", "K23", "K31", "K32", "K33"};

static void test_truth_within_3_sigma_and_floor(void **state)
{
    (void)state;
    char *js = replay("out_auto", NULL, NULL);
    double model = 0;
    rt_json_numbers(js, "model", &model, 1);
    double b[3], bs[3], D[6], Ds[6], K[9], Ks[9];
    assert_int_equal(rt_json_numbers(js, "bias_nT", b, 3), 3);
    assert_int_equal(rt_json_numbers(js, "bias_sigma_nT", bs, 3), 3);
    assert_int_equal(rt_json_numbers(js, "D", D, 6), 6);
    assert_int_equal(rt_json_numbers(js, "D_sigma", Ds, 6), 6);
    assert_int_equal(rt_json_numbers(js, "K_nT", K, 9), 9);
    assert_int_equal(rt_json_numbers(js, "K_sigma_nT", Ks, 9), 9);
    int failures = 0, dishonest = 0;
    printf("%s, %d-state model, lag %d\n", RT_PRESET, (int)model, g_truth.lag);
    printf("  %-4s %12s %12s %10s %7s\n", "", "estimate", "truth", "sigma", "z");
    for (int i = 0; i < 18; ++i) {
        double est, sig, tru;
        if (i < 3) {
            est = b[i], sig = bs[i], tru = g_truth.bias[i];
        } else if (i < 9) {
            est = D[i - 3], sig = Ds[i - 3], tru = g_truth.D[i - 3];
        } else {
            int k = i - 9;
            if (model == 9 || (model == 12 && k % 4 != 0)) {
                continue; /* not estimated */
            }
            est = K[k], sig = Ks[k], tru = g_truth.K[k];
        }
        double z = (est - tru) / sig;
        printf("  %-4s %12.6g %12.6g %10.4g %7.2f%s\n", state_names[i], est, tru, sig, z,
               fabs(z) > TRUTH_SIGMAS ? "  <-- beyond 3 sigma" : "");
        if (!(fabs(z) <= TRUTH_SIGMAS)) {
            ++failures;
            /* the replay must not present such a parameter as determined */
            if (!rt_json_array_has(js, "not_determined", state_names[i])) {
                ++dishonest;
            }
        }
    }
    double fin = rt_json_sub(js, "residual_rms_nT", "final");
    double raw = rt_json_sub(js, "residual_rms_nT", "raw");
    double fin_cmp = fin;
    if (!isnan(g_truth.step_t_s)) {
        fin_cmp = final_rms_after("out_auto", g_truth.step_t_s + STEP_SETTLE_S);
        printf("  bias step at %.0f s: final RMS after %.0f s: %.1f nT (all samples %.1f nT)\n",
               g_truth.step_t_s, g_truth.step_t_s + STEP_SETTLE_S, fin_cmp, fin);
    }
    printf("  residual RMS: raw %.1f nT, final %.1f nT, floor %.1f nT, ratio %.3f\n", raw, fin_cmp,
           g_truth.floor_nT, fin_cmp / g_truth.floor_nT);
    /* the replay's own comparison (--truth) agrees with this one */
    assert_true(rt_json_sub(js, "truth", "beyond_3_sigma") == (double)failures);
    assert_int_equal(dishonest, 0);
    assert_int_equal(failures, 0);
    assert_true(fabs(fin_cmp / g_truth.floor_nT - 1.0) <= FLOOR_TOLERANCE);
    free(js);
}

static int preset_has_torquers(void)
{
    for (int i = 0; i < 9; ++i) {
        if (g_truth.K[i] != 0) {
            return 1;
        }
    }
    return 0;
}

/* With torquer coupling, leaving K out is visible in the residual. */
static void test_coupling_needs_18_states(void **state)
{
    (void)state;
    if (!preset_has_torquers() || !isnan(g_truth.step_t_s)) {
        skip(); /* no coupling, or a bias step keeps the one-estimate residual off the floor */
    }
    char *j18 = replay("out_18", "18", NULL);
    char *j9 = replay("out_9", "9", NULL);
    double f18 = rt_json_sub(j18, "residual_rms_nT", "final");
    double f9 = rt_json_sub(j9, "residual_rms_nT", "final");
    printf("  %s: final RMS 18 states %.1f nT, 9 states %.1f nT, floor %.1f nT\n", RT_PRESET, f18,
           f9, g_truth.floor_nT);
    assert_true(fabs(f18 / g_truth.floor_nT - 1.0) <= FLOOR_TOLERANCE);
    assert_true(f9 > NOT_AT_FLOOR * g_truth.floor_nT);
    free(j18);
    free(j9);
}

/* With a one-sample lag, replaying with lag 0 leaves a larger residual. */
static void test_lag_matters(void **state)
{
    (void)state;
    if (g_truth.lag != 1) {
        skip();
    }
    char *j1 = replay("out_lag1", "18", "1");
    char *j0 = replay("out_lag0", "18", "0");
    double f1 = rt_json_sub(j1, "residual_rms_nT", "final");
    double f0 = rt_json_sub(j0, "residual_rms_nT", "final");
    printf("  %s: final RMS lag 1 %.1f nT, lag 0 %.1f nT, floor %.1f nT\n", RT_PRESET, f1, f0,
           g_truth.floor_nT);
    assert_true(fabs(f1 / g_truth.floor_nT - 1.0) <= FLOOR_TOLERANCE);
    assert_true(f0 > (1.0 + FLOOR_TOLERANCE) * g_truth.floor_nT);
    free(j1);
    free(j0);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_truth_within_3_sigma_and_floor),
        cmocka_unit_test(test_coupling_needs_18_states),
        cmocka_unit_test(test_lag_matters),
    };
    return cmocka_run_group_tests(tests, setup, teardown);
}
