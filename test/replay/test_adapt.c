/* SPDX-License-Identifier: Apache-2.0 */
#define _POSIX_C_SOURCE 200809L
/* The replay on what the adaptive filter learns (issue 12), on logs from
 * the generator (fixed seeds, asserted against their truth):
 *   - pwm_lag1 (lag 1) replayed with --lag 0: "the model does not fit these
 *     data" with the lag as the cause, never "converged: yes", and
 *     summary.json model_fit.fits false; with --lag 1: it fits;
 *   - pwm_lag1 with no --lag: lag 1 chosen by likelihood, at most 1
 *     parameter beyond 3 sigma;
 *   - big_bias (30,000 nT): the prior and bound from the log, the final
 *     residual within 1.05 x the floor, at most 1 parameter beyond 3 sigma;
 *     with --max-bias 20000 b_x is reported at the bound, no convergence;
 *   - bias_jump: the jumps found are printed and in summary.json adapt;
 *   - coils_idle (coil 3 never driven): the warm start drops its K column
 *     (summary.json warm_start.k_dropped) instead of refusing, and the
 *     final residual and parameters meet the clean-data aims;
 *   - spikes seeds 3, 4 and 5 (a spike in the cold start): rejected, final
 *     residual within 1.05 x the floor;
 *   - bias_jump seed 4: online residual, cold start included, within
 *     1.10 x the floor;
 *   - temp_orbit with --terms none: the swing followed online within
 *     1.2 x the floor. */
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

static const char *g_dir;

/* Generate a shipped scenario into the test folder; the log's path. */
static const char *generate(const char *name)
{
    static char log[1024];
    char scn[1024], truth[1024], logname[128], truthname[128];
    snprintf(scn, sizeof scn, "%s/host_sim/scenarios/%s.scn", rt_source_dir(), name);
    snprintf(logname, sizeof logname, "%s.csv", name);
    snprintf(truthname, sizeof truthname, "%s_truth.json", name);
    snprintf(log, sizeof log, "%s", rt_path(g_dir, logname));
    snprintf(truth, sizeof truth, "%s", rt_path(g_dir, truthname));
    const char *argv[] = {"generate", scn, "--log", log, "--truth", truth, NULL};
    assert_int_equal(rt_run_generate(argv), 0);
    return log;
}

/* The same with another seed (into NAME_SEED.csv and NAME_SEED_truth.json). */
static const char *generate_seed(const char *name, int seed)
{
    static char log[1024];
    char scn[1024], truth[1024], logname[128], truthname[128], seed_s[16];
    snprintf(scn, sizeof scn, "%s/host_sim/scenarios/%s.scn", rt_source_dir(), name);
    snprintf(logname, sizeof logname, "%s_%d.csv", name, seed);
    snprintf(truthname, sizeof truthname, "%s_%d_truth.json", name, seed);
    snprintf(seed_s, sizeof seed_s, "%d", seed);
    snprintf(log, sizeof log, "%s", rt_path(g_dir, logname));
    snprintf(truth, sizeof truth, "%s", rt_path(g_dir, truthname));
    const char *argv[] = {"generate", scn, "--seed", seed_s, "--log", log, "--truth", truth, NULL};
    assert_int_equal(rt_run_generate(argv), 0);
    return log;
}

/* Replay log into out (extra options NULL-terminated); summary.json and the
 * printed summary (both to free). */
static char *replay(const char *log, const char *out, const char *const *extra, char **stdout_text)
{
    const char *argv[24];
    int argc = 0;
    const char *dir = rt_path(g_dir, out);
    argv[argc++] = "replay";
    argv[argc++] = log;
    argv[argc++] = "--out";
    argv[argc++] = dir;
    argv[argc++] = "--no-plots";
    for (int i = 0; extra != NULL && extra[i] != NULL; ++i) {
        argv[argc++] = extra[i];
    }
    argv[argc] = NULL;
    char so[1024];
    snprintf(so, sizeof so, "%s.txt", dir);
    assert_int_equal(rt_run_replay(so, argv), 0);
    *stdout_text = rt_read_file(so);
    assert_non_null(*stdout_text);
    char *json = rt_read_file(rt_path(dir, "summary.json"));
    assert_non_null(json);
    return json;
}

static void test_wrong_lag_is_a_misfit(void **state)
{
    (void)state;
    const char *log = generate("pwm_lag1");
    const char *lag0[] = {"--lag", "0", NULL};
    char *text;
    char *json = replay(log, "lag0", lag0, &text);
    assert_non_null(strstr(text, "the model does not fit these data"));
    assert_non_null(strstr(text, "likely cause: the duty lag"));
    assert_null(strstr(text, "converged: yes"));
    assert_non_null(strstr(json, "\"fits\": false"));
    assert_non_null(strstr(json, "\"causes\": [\"lag\""));
    assert_non_null(strstr(json, "\"converged\": false"));
    assert_true(rt_json_sub(json, "adapt", "lag_evidence_llr") > 25.0); /* fit_lag_llr default */
    free(json);
    free(text);

    const char *lag1[] = {"--lag", "1", NULL};
    json = replay(log, "lag1", lag1, &text);
    assert_null(strstr(text, "the model does not fit these data"));
    assert_non_null(strstr(text, "converged: yes"));
    assert_non_null(strstr(json, "\"fits\": true"));
    assert_true(rt_json_sub(json, "adapt", "lag_evidence_llr") < 0.0);
    free(json);
    free(text);
}

/* No --lag: both lags are run and the likelier kept; lag 1 for pwm_lag1,
 * at most 1 parameter beyond 3 sigma of the truth. */
static void test_lag_chosen_by_likelihood(void **state)
{
    (void)state;
    const char *log = generate("pwm_lag1");
    const char *truth[] = {"--truth", rt_path(g_dir, "pwm_lag1_truth.json"), NULL};
    char *text;
    char *json = replay(log, "lagauto", truth, &text);
    assert_true(rt_json_sub(json, "lag_choice", "chosen") == 1.0);
    assert_true(rt_json_sub(json, "lag_choice", "evidence") > 100.0);
    assert_non_null(strstr(json, "\"lag1\": {\"minus2_log_likelihood\""));
    assert_non_null(strstr(text, "duty lag: 1 chosen by likelihood"));
    assert_true(rt_json_sub(json, "truth", "beyond_3_sigma") <= 1.0);
    assert_non_null(strstr(json, "\"fits\": true"));
    free(json);
    free(text);
}

/* A 30,000 nT bias in 1,500 samples with the default options: the bias
 * prior and bound come from the log, the residual is at the floor. */
static void test_big_bias_prior_from_log(void **state)
{
    (void)state;
    const char *log = generate("big_bias");
    const char *truth[] = {"--truth", rt_path(g_dir, "big_bias_truth.json"), NULL};
    char *text;
    char *json = replay(log, "bigbias", truth, &text);
    assert_non_null(strstr(text, "bias prior from the log"));
    assert_true(rt_json_sub(json, "config", "max_bias_nT") > 30000.0);
    assert_true(rt_json_sub(json, "truth", "beyond_3_sigma") <= 1.0);
    const double fin = rt_json_sub(json, "residual_rms_nT", "final");
    const double floor_nT = rt_json_sub(json, "truth", "noise_floor_nT");
    assert_true(isfinite(fin) && isfinite(floor_nT) && fin <= 1.05 * floor_nT);
    assert_non_null(strstr(json, "\"at_bound\": []"));
    assert_null(strstr(text, "at the plausibility bound"));
    free(json);
    free(text);
}

/* The same log with the bound forced below its bias: the update holds b_x
 * at the bound, and the replay says so (and does not claim convergence). */
static void test_big_bias_held_at_a_narrow_bound(void **state)
{
    (void)state;
    const char *log = generate("big_bias");
    const char *args[] = {"--truth", rt_path(g_dir, "big_bias_truth.json"), "--max-bias", "20000", NULL};
    char *text;
    char *json = replay(log, "bigbias_bound", args, &text);
    assert_non_null(strstr(json, "\"at_bound\": [\"b_x\"]"));
    assert_non_null(strstr(text, "at the plausibility bound: b_x (|b| <= 20000 nT"));
    assert_null(strstr(text, "converged: yes"));
    free(json);
    free(text);
}

static void test_bias_jumps_are_reported(void **state)
{
    (void)state;
    const char *log = generate("bias_jump");
    char *text;
    char *json = replay(log, "jump", NULL, &text);
    const double jumps = rt_json_sub(json, "adapt", "bias_jumps");
    assert_true(jumps >= 1.0);
    const double t_jump = rt_json_sub(json, "adapt", "last_jump_t_s");
    assert_true(isfinite(t_jump) && t_jump > 0.0);
    char line[64];
    snprintf(line, sizeof line, "bias jumps found: %.0f, the last at t = ", jumps);
    assert_non_null(strstr(text, line));
    assert_non_null(strstr(text, "noise learnt: "));
    assert_non_null(strstr(text, "bias drift: "));
    /* the backward run ends with the bias before the jumps: no "runs disagree" for the bias */
    assert_non_null(strstr(json, "\"bias_forward_backward_compared\": false"));
    for (const char *l = strstr(text, "\n    b_"); l != NULL; l = strstr(l + 1, "\n    b_")) {
        const char *e = strchr(l + 1, '\n');
        const char *d = strstr(l, "runs disagree");
        assert_true(d == NULL || (e != NULL && d > e));
    }
    free(json);
    free(text);
}

static void test_idle_coil_dropped_by_warm_start(void **state)
{
    (void)state;
    const char *log = generate("coils_idle");
    const char *truth[] = {"--truth", rt_path(g_dir, "coils_idle_truth.json"), NULL};
    char *text;
    char *json = replay(log, "idle", truth, &text);
    const char *ws = strstr(json, "\"warm_start\"");
    assert_non_null(ws);
    const char *kd = strstr(ws, "\"k_dropped\": {\"coils\": [3], \"never_moved\": [3]");
    assert_non_null(kd);
    const char *st = strstr(ws, "\"status\": \"MAGCAL_OK\"");
    assert_non_null(st);
    assert_true(rt_json_sub(json, "truth", "beyond_3_sigma") <= 1.0);
    const double fin = rt_json_sub(json, "residual_rms_nT", "final");
    const double floor_nT = rt_json_sub(json, "truth", "noise_floor_nT");
    assert_true(isfinite(fin) && isfinite(floor_nT) && fin <= 1.05 * floor_nT);
    free(json);
    free(text);
}

/* Residual (final or online) of a summary over the truth's noise floor. */
static double over_floor(const char *json, const char *which)
{
    const double v = rt_json_sub(json, "residual_rms_nT", which);
    const double floor_nT = rt_json_sub(json, "truth", "noise_floor_nT");
    assert_true(isfinite(v) && isfinite(floor_nT) && floor_nT > 0.0);
    return v / floor_nT;
}

/* spikes seed 3 has a spike in its third sample, seed 4 one right after a
 * duty change in the cold start: both rejected now (before: accepted, the
 * final residual 1.30 and 1.17 x the floor); seed 5 one right after a
 * duty change at 209 s, gated by the filter but taken by the batch warm
 * start, which now skips a gated reading the reading test could not
 * judge (before: 4 parameters beyond 3 sigma, D22 -4.8, D12 4.5); the
 * issue 12 aims hold. */
static void test_spikes_in_the_cold_start(void **state)
{
    (void)state;
    static const int seeds[3] = {3, 4, 5};
    for (int k = 0; k < 3; ++k) {
        const char *log = generate_seed("spikes", seeds[k]);
        char truthname[64], out[32];
        snprintf(truthname, sizeof truthname, "spikes_%d_truth.json", seeds[k]);
        snprintf(out, sizeof out, "spikes%d", seeds[k]);
        const char *truth[] = {"--truth", rt_path(g_dir, truthname), NULL};
        char *text;
        char *json = replay(log, out, truth, &text);
        const double fin = over_floor(json, "final");
        print_message("spikes seed %d: final / floor %.3f, beyond 3 sigma %.0f\n", seeds[k], fin,
                      rt_json_sub(json, "truth", "beyond_3_sigma"));
        assert_true(fin <= 1.05);
        assert_true(rt_json_sub(json, "truth", "beyond_3_sigma") <= 1.0);
        free(json);
        free(text);
    }
}

/* bias_jump seed 4: the online residual over the whole log, cold start
 * included, within the issue 12 aim of 1.10 x the floor (before: 1.124),
 * with every parameter within 3 sigma at the end. */
static void test_bias_jump_online_residual(void **state)
{
    (void)state;
    const char *log = generate_seed("bias_jump", 4);
    const char *truth[] = {"--truth", rt_path(g_dir, "bias_jump_4_truth.json"), NULL};
    char *text;
    char *json = replay(log, "jump4", truth, &text);
    const double online = over_floor(json, "online");
    print_message("bias_jump seed 4: online / floor %.3f\n", online);
    assert_true(online <= 1.10);
    assert_true(rt_json_sub(json, "truth", "beyond_3_sigma") <= 1.0);
    free(json);
    free(text);
}

/* temp_orbit replayed without its temperature (--terms none: the model
 * has no temperature terms, the issue 14 case for the adaptive filter):
 * the drift adaptation raises the bias and D random walks and follows the
 * orbital swing of +-300 nT and +-0.3 % online within 1.2 x the floor
 * (before: 1.27 to 1.35 x on seeds 1-4). */
static void test_temperature_swing_followed_online(void **state)
{
    (void)state;
    const char *log = generate("temp_orbit");
    const char *opts[] = {"--truth", rt_path(g_dir, "temp_orbit_truth.json"), "--terms", "none", NULL};
    char *text;
    char *json = replay(log, "tempnone", opts, &text);
    const double online = over_floor(json, "online");
    print_message("temp_orbit without the temperature: online / floor %.3f, bias random walk %.2f nT/sqrt(s)\n",
                  online, rt_json_sub(json, "adapt", "bias_rw_nT_sqrt_s"));
    assert_true(online <= 1.20);
    assert_true(rt_json_sub(json, "adapt", "bias_rw_nT_sqrt_s") > 10.0 * 0.01); /* raised from the default */
    free(json);
    free(text);
}

int main(void)
{
    g_dir = rt_tmpdir();
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_wrong_lag_is_a_misfit),
        cmocka_unit_test(test_lag_chosen_by_likelihood),
        cmocka_unit_test(test_big_bias_prior_from_log),
        cmocka_unit_test(test_big_bias_held_at_a_narrow_bound),
        cmocka_unit_test(test_bias_jumps_are_reported),
        cmocka_unit_test(test_idle_coil_dropped_by_warm_start),
        cmocka_unit_test(test_spikes_in_the_cold_start),
        cmocka_unit_test(test_bias_jump_online_residual),
        cmocka_unit_test(test_temperature_swing_followed_online),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
