/* SPDX-License-Identifier: Apache-2.0 */
#define _POSIX_C_SOURCE 200809L
/* The real skCube log (examples/skcube) with its options file: the replay
 * must say what its README says a calibrator should find. The satellite was
 * nearly magnetically locked, so at most the bias and scale along the field
 * can be determined; D is not; no convergence; and the readings that jump by
 * 5,000-15,000 nT for minutes after eclipse exit are rejected or flagged. */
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

#define N_PACKETS 315
#define JUMP_WINDOW_S 600.0   /* after eclipse exit */
#define CLEAN_AFTER_S 900.0   /* the README's undisturbed samples */
#define JUMP_NT 5000.0        /* a jump (README: 5,000-15,000 nT): raw residual this far above the clean median */
#define MIN_JUMPS 20
#define CAUGHT_FRACTION 0.9

static char *g_json, *g_stdout, *g_residuals, *g_log;

static int cmp_double(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

static int setup(void **state)
{
    (void)state;
    const char *dir = rt_tmpdir();
    char log[1024], opts[1024];
    snprintf(log, sizeof log, "%s/examples/skcube/skcube_adcs_2017.csv", rt_source_dir());
    snprintf(opts, sizeof opts, "%s/examples/skcube/replay.opts", rt_source_dir());
    const char *out = rt_path(dir, "skcube");
    const char *txt = rt_path(dir, "skcube_stdout.txt");
    const char *argv[] = {"replay", log, "--options", opts, "--out", out, "--no-plots", NULL};
    if (rt_run_replay(txt, argv) != 0) {
        return -1;
    }
    g_json = rt_read_file(rt_path(out, "summary.json"));
    g_stdout = rt_read_file(txt);
    g_residuals = rt_read_file(rt_path(out, "residuals.csv"));
    g_log = rt_read_file(log);
    return (g_json && g_stdout && g_residuals && g_log) ? 0 : -1;
}

static int teardown(void **state)
{
    (void)state;
    free(g_json);
    free(g_stdout);
    free(g_residuals);
    free(g_log);
    return 0;
}

static void test_not_a_confident_answer(void **state)
{
    (void)state;
    double v;
    rt_json_numbers(g_json, "samples", &v, 1);
    assert_true(v == N_PACKETS);
    rt_json_numbers(g_json, "converged", &v, 1);
    assert_true(v == 0);
    /* the symmetric matrix D is not determined, none of its six terms */
    const char *dn[6] = {"D11", "D22", "D33", "D12", "D13", "D23"};
    for (int i = 0; i < 6; ++i) {
        assert_true(rt_json_array_has(g_json, "not_determined", dn[i]));
    }
    /* the field hardly moves in the sensor frame */
    double spread = rt_json_sub(g_json, "along_field", "spread_deg");
    assert_true(spread > 0 && spread < 15.0);
    /* The README expects the bias and scale along the field to be determined.
     * With the current filter the forward and backward runs disagree on them
     * (see the replay report); the replay must then not call them determined. */
    double bf = rt_json_sub(g_json, "along_field", "bias_nT");
    double bfs = rt_json_sub(g_json, "along_field", "bias_sigma_nT");
    double bb = rt_json_sub(g_json, "along_field", "backward_bias_nT");
    double bbs = rt_json_sub(g_json, "along_field", "backward_bias_sigma_nT");
    int agree = fabs(bf - bb) <= 3.0 * sqrt(bfs * bfs + bbs * bbs);
    printf("  skCube: bias along the field %.0f +/- %.0f nT, backward %.0f +/- %.0f nT\n", bf, bfs,
           bb, bbs);
    if (!agree) {
        assert_true(rt_json_sub(g_json, "along_field", "bias_determined") == 0);
        assert_non_null(strstr(g_stdout, "bias along the field NOT determined"));
    }
    /* and the human summary says so in words */
    assert_non_null(strstr(g_stdout, "converged: NO"));
    assert_non_null(strstr(g_stdout, "NOT DETERMINED by this log: "));
    assert_non_null(strstr(g_stdout, "at most the bias and scale along it"));
    /* the calibration still helps where it can */
    double raw = rt_json_sub(g_json, "residual_rms_nT", "raw_used");
    double fin = rt_json_sub(g_json, "residual_rms_nT", "final_used");
    printf("  skCube: raw %.0f nT, final %.0f nT over the used samples, field spread %.1f deg\n",
           raw, fin, spread);
    assert_true(fin < raw / 5.0);
}

/* Column index of name in the CSV header line starting at hdr. */
static int column(const char *hdr, const char *name)
{
    int idx = 0;
    size_t n = strlen(name);
    for (const char *p = hdr; *p && *p != '\n'; ++idx) {
        if (strncmp(p, name, n) == 0 && (p[n] == ',' || p[n] == '\n' || p[n] == '\r')) {
            return idx;
        }
        p = strchr(p, ',');
        if (p == NULL) {
            break;
        }
        ++p;
    }
    return -1;
}

static const char *field(const char *line, int idx)
{
    for (int i = 0; i < idx && line != NULL; ++i) {
        line = strchr(line, ',');
        if (line != NULL) {
            ++line;
        }
    }
    return line;
}

/* --ukf-transform state (MAGCAL_UKF_STATE, the n-dimensional transform) on
 * this cold start: the bias and scale along the field become determined
 * (forward and backward runs agree), D stays not determined; the default
 * run says which transform it used. A bad value is exit 2 naming the option. */
static void test_state_transform(void **state)
{
    (void)state;
    const char *dir = rt_tmpdir();
    char log[1024], opts[1024];
    snprintf(log, sizeof log, "%s/examples/skcube/skcube_adcs_2017.csv", rt_source_dir());
    snprintf(opts, sizeof opts, "%s/examples/skcube/replay.opts", rt_source_dir());
    const char *out = rt_path(dir, "skcube_state");
    const char *argv[] = {"replay", log, "--options", opts, "--out", out, "--no-plots", "--quiet",
                          "--ukf-transform", "state", NULL};
    assert_int_equal(rt_run_replay(NULL, argv), 0);
    char *json = rt_read_file(rt_path(out, "summary.json"));
    assert_non_null(json);
    assert_non_null(strstr(json, "\"ukf_transform\": \"state\""));
    assert_non_null(strstr(g_json, "\"ukf_transform\": \"measurement\""));
    double used = 0.0, used_default = 0.0;
    rt_json_numbers(json, "used", &used, 1);
    rt_json_numbers(g_json, "used", &used_default, 1);
    printf("  skCube, state transform: used %.0f (default %.0f), bias along the field %.0f +/- %.0f nT, backward %.0f "
           "+/- %.0f nT\n",
           used, used_default, rt_json_sub(json, "along_field", "bias_nT"),
           rt_json_sub(json, "along_field", "bias_sigma_nT"), rt_json_sub(json, "along_field", "backward_bias_nT"),
           rt_json_sub(json, "along_field", "backward_bias_sigma_nT"));
    assert_true(rt_json_sub(json, "along_field", "bias_determined") == 1);
    assert_true(rt_json_sub(json, "along_field", "scale_determined") == 1);
    assert_true(rt_json_sub(g_json, "along_field", "bias_determined") == 0);
    const char *dn[6] = {"D11", "D22", "D33", "D12", "D13", "D23"};
    for (int i = 0; i < 6; ++i) {
        assert_true(rt_json_array_has(json, "not_determined", dn[i]));
    }
    free(json);
    const char *err = rt_path(dir, "skcube_ukf_err.txt");
    const char *bad[] = {"replay", log, "--out", out, "--ukf-transform", "sigma", NULL};
    assert_int_equal(rt_run_replay_io(NULL, err, bad), 2);
    char *msg = rt_read_file(err);
    assert_non_null(msg);
    assert_non_null(strstr(msg, "--ukf-transform"));
    assert_non_null(strstr(msg, "measurement or state"));
    free(msg);
}

static void test_eclipse_exit_jumps_caught(void **state)
{
    (void)state;
    /* t_since_eclipse_exit_s per packet, from the log */
    static double te[N_PACKETS];
    int n = 0;
    const char *p = g_log;
    int col = -1;
    while (*p) {
        const char *nl = strchr(p, '\n');
        if (*p != '#') {
            if (col < 0) {
                col = column(p, "t_since_eclipse_exit_s");
                assert_true(col >= 0);
            } else if (n < N_PACKETS) {
                te[n++] = strtod(field(p, col), NULL);
            }
        }
        if (nl == NULL) {
            break;
        }
        p = nl + 1;
    }
    assert_int_equal(n, N_PACKETS);
    /* residuals.csv: t_s,status,valid,used,href_nT,raw_nT,online_nT,final_nT,norm_innovation,flagged */
    static double raw[N_PACKETS], clean[N_PACKETS];
    static int used[N_PACKETS], flagged[N_PACKETS];
    int m = 0, nc = 0;
    p = strchr(g_residuals, '\n') + 1;
    while (*p && m < N_PACKETS) {
        raw[m] = strtod(field(p, 5), NULL);
        used[m] = atoi(field(p, 3));
        flagged[m] = atoi(field(p, 9));
        if (te[m] > CLEAN_AFTER_S) {
            clean[nc++] = raw[m];
        }
        ++m;
        const char *nl = strchr(p, '\n');
        if (nl == NULL) {
            break;
        }
        p = nl + 1;
    }
    assert_int_equal(m, N_PACKETS);
    qsort(clean, (size_t)nc, sizeof clean[0], cmp_double);
    double median = clean[nc / 2];
    int jumps = 0, caught = 0;
    for (int k = 0; k < N_PACKETS; ++k) {
        if (te[k] < JUMP_WINDOW_S && raw[k] > median + JUMP_NT) {
            ++jumps;
            caught += (!used[k] || flagged[k]);
        }
    }
    printf("  skCube: %d readings jump by more than %.0f nT after eclipse exit; %d rejected or "
           "flagged\n",
           jumps, JUMP_NT, caught);
    assert_true(jumps >= MIN_JUMPS);
    assert_true((double)caught >= CAUGHT_FRACTION * (double)jumps);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_not_a_confident_answer),
        cmocka_unit_test(test_eclipse_exit_jumps_caught),
        cmocka_unit_test(test_state_transform),
    };
    return cmocka_run_group_tests(tests, setup, teardown);
}
