/* SPDX-License-Identifier: Apache-2.0 */
#define _POSIX_C_SOURCE 200809L
/* host_sim replay as a command: exit codes, the outputs and their keys,
 * options files, bad lines processed end to end. Logs come from the small
 * synthetic generator of test/support (known truth, fixed seed). */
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
#include "synth.h"

#define N_SAMPLES 3000
#define SEED 4242

static synth_truth_t g_truth;

/* Write a synthetic log with torquers. Every line in bad_at (1-based file
 * line numbers, header = line 2) is replaced by a malformed one. */
static int g_torquers_off;

static void write_log(const char *path, const int *bad_at, int n_bad, int missing_every)
{
    synth_config_t cfg;
    synth_default_config(&cfg, SEED, 1);
    if (g_torquers_off) {
        cfg.duty_hold_s = 0.0;
    }
    g_truth = cfg.truth;
    synth_t s;
    synth_init(&s, &cfg);
    FILE *f = fopen(path, "w");
    assert_non_null(f);
    fprintf(f, "# synthetic log for the replay CLI test\nt,bx,by,bz,ux,uy,uz,href\n");
    int line = 2;
    for (int k = 0; k < N_SAMPLES; ++k) {
        synth_sample_t o;
        synth_next(&s, &o);
        ++line;
        int bad = 0;
        for (int i = 0; i < n_bad; ++i) {
            bad |= (bad_at[i] == line);
        }
        if (bad) {
            switch (line % 3) {
            case 0: fprintf(f, "%.6f,1,2\n", (double)o.t_us * 1e-6); break;
            case 1: fprintf(f, "%.6f,one,2,3,0,0,0,40000\n", (double)o.t_us * 1e-6); break;
            default: fprintf(f, "-5,1,2,3,0,0,0,40000\n"); break;
            }
            continue;
        }
        if (missing_every > 0 && k % missing_every == missing_every - 1) {
            fprintf(f, "%.6f,,%.3f,%.3f,%.6f,%.6f,%.6f,%.3f\n", (double)o.t_us * 1e-6, o.b_nT[1],
                    o.b_nT[2], o.duty[0], o.duty[1], o.duty[2], o.href_nT);
            continue;
        }
        fprintf(f, "%.6f,%.3f,%.3f,%.3f,%.6f,%.6f,%.6f,%.3f\n", (double)o.t_us * 1e-6, o.b_nT[0],
                o.b_nT[1], o.b_nT[2], o.duty[0], o.duty[1], o.duty[2], o.href_nT);
    }
    fclose(f);
}

static int count_lines(const char *path)
{
    char *t = rt_read_file(path);
    assert_non_null(t);
    int n = 0;
    for (const char *p = t; *p; ++p) {
        n += (*p == '\n');
    }
    free(t);
    return n;
}

/* Every key the issue requires, with its size; the counts add up; the
 * truth is found; the outputs exist. */
static void test_outputs_and_keys(void **state)
{
    (void)state;
    const char *dir = rt_tmpdir();
    const char *log = rt_path(dir, "synth.csv");
    const char *out = rt_path(dir, "out_keys");
    const char *txt = rt_path(dir, "keys_stdout.txt");
    write_log(log, NULL, 0, 0);
    const char *argv[] = {"replay", log, "--out", out, "--no-plots", NULL};
    assert_int_equal(rt_run_replay(txt, argv), 0);

    char *js = rt_read_file(rt_path(out, "summary.json"));
    assert_non_null(js);
    double v[32];
    assert_int_equal(rt_json_numbers(js, "model", v, 1), 1);
    assert_true(v[0] == 18); /* automatic: the duties vary */
    assert_int_equal(rt_json_numbers(js, "lag", v, 1), 1);
    assert_true(v[0] == 0);
    assert_int_equal(rt_json_numbers(js, "samples", v, 1), 1);
    assert_true(v[0] == N_SAMPLES);
    double used = 0;
    assert_int_equal(rt_json_numbers(js, "used", &used, 1), 1);
    double rej[32];
    int nrej = rt_json_numbers(js, "rejected", rej, 32); /* an object: not numbers at top */
    (void)nrej;
    assert_int_equal(rt_json_numbers(js, "bias_nT", v, 32), 3);
    for (int i = 0; i < 3; ++i) {
        double s;
        double sig[3];
        assert_int_equal(rt_json_numbers(js, "bias_sigma_nT", sig, 3), 3);
        s = sig[i];
        assert_true(s > 0 && s < 100);
        assert_true(fabs(v[i] - g_truth.bias_nT[i]) < 4 * s + 1.0);
    }
    assert_int_equal(rt_json_numbers(js, "D", v, 32), 6);
    double ds[6];
    assert_int_equal(rt_json_numbers(js, "D_sigma", ds, 6), 6);
    for (int i = 0; i < 6; ++i) {
        assert_true(fabs(v[i] - g_truth.D[i]) < 4 * ds[i] + 1e-5);
    }
    assert_int_equal(rt_json_numbers(js, "K_nT", v, 32), 9);
    assert_int_equal(rt_json_numbers(js, "K_sigma_nT", v, 32), 9);
    double raw = rt_json_sub(js, "residual_rms_nT", "raw");
    double fin = rt_json_sub(js, "residual_rms_nT", "final");
    double onl = rt_json_sub(js, "residual_rms_nT", "online");
    assert_true(isfinite(raw) && isfinite(fin) && isfinite(onl));
    assert_true(fin < raw / 5);
    assert_true(onl >= fin);
    assert_int_equal(rt_json_numbers(js, "converged", v, 1), 1);
    assert_true(v[0] == 1);
    assert_int_equal(rt_json_numbers(js, "converged_at_s", v, 1), 1);
    assert_true(v[0] > 0 && v[0] < N_SAMPLES);
    /* used + every rejection = samples */
    double total = used;
    const char *names[] = {"MAGCAL_REJ_B_NONFINITE", "MAGCAL_REJ_OUTLIER", "MAGCAL_REJ_BOUNDS",
                           "MAGCAL_REJ_TIME_JUMP", "MAGCAL_REJ_NUMERIC", "MAGCAL_REJ_COVARIANCE"};
    for (size_t i = 0; i < sizeof names / sizeof names[0]; ++i) {
        double r = rt_json_sub(js, "rejected", names[i]);
        assert_true(isfinite(r));
        total += r;
    }
    assert_true(total == N_SAMPLES);
    free(js);

    /* one estimates row per sample, plus the header */
    assert_int_equal(count_lines(rt_path(out, "estimates.csv")), N_SAMPLES + 1);
    assert_int_equal(count_lines(rt_path(out, "residuals.csv")), N_SAMPLES + 1);
    char *so = rt_read_file(txt);
    assert_non_null(so);
    assert_non_null(strstr(so, "converged: yes"));
    assert_non_null(strstr(so, "every parameter is determined"));
    assert_non_null(strstr(so, "raw "));
    free(so);
}

/* Bad lines are skipped and counted; missing samples reach the filter and
 * are rejected as such; the rest is calibrated as usual. */
static void test_bad_lines_processed(void **state)
{
    (void)state;
    const char *dir = rt_tmpdir();
    const char *log = rt_path(dir, "bad.csv");
    const char *out = rt_path(dir, "out_bad");
    int bad[] = {10, 11, 12, 1000, 1001, 2004};
    write_log(log, bad, 6, 100);
    const char *argv[] = {"replay", log, "--out", out, "--no-plots", "--quiet", NULL};
    assert_int_equal(rt_run_replay(NULL, argv), 0);
    char *js = rt_read_file(rt_path(out, "summary.json"));
    assert_non_null(js);
    double v;
    assert_int_equal(rt_json_numbers(js, "samples", &v, 1), 1);
    assert_true(v == N_SAMPLES - 6);
    assert_true(rt_json_sub(js, "bad_lines", "total") == 6);
    assert_true(rt_json_sub(js, "bad_lines", "fields") == 2);
    assert_true(rt_json_sub(js, "bad_lines", "number") == 2);
    assert_true(rt_json_sub(js, "bad_lines", "time") == 2);
    double missing;
    assert_int_equal(rt_json_numbers(js, "missing_samples", &missing, 1), 1);
    assert_true(missing >= 29 && missing <= 30);
    assert_true(rt_json_sub(js, "rejected", "MAGCAL_REJ_B_NONFINITE") == missing);
    assert_true(rt_json_sub(js, "residual_rms_nT", "final") < 200);
    free(js);
}

static void test_unusable_logs_stop_before_work(void **state)
{
    (void)state;
    const char *dir = rt_tmpdir();
    struct {
        const char *name;
        const char *text;
    } cases[] = {
        {"nocol.csv", "t,bx,by,href\n0,1,2,40000\n"},
        {"empty.csv", ""},
        {"notcsv.txt", "just words\nmore words\n"},
    };
    for (size_t i = 0; i < sizeof cases / sizeof cases[0]; ++i) {
        const char *log = rt_path(dir, cases[i].name);
        assert_int_equal(rt_write_file(log, cases[i].text), 0);
        char outname[64];
        snprintf(outname, sizeof outname, "out_unusable_%zu", i);
        const char *out = rt_path(dir, outname);
        const char *argv[] = {"replay", log, "--out", out, "--no-plots", NULL};
        assert_int_equal(rt_run_replay(NULL, argv), 3);
        assert_false(rt_file_exists(out)); /* nothing was written */
    }
    const char *argv[] = {"replay", "/nonexistent/log.csv", "--out", rt_path(dir, "out_none"), NULL};
    assert_int_equal(rt_run_replay(NULL, argv), 3);

    /* only bad lines: nothing usable, non-zero exit */
    const char *log = rt_path(dir, "allbad.csv");
    rt_write_file(log, "t,bx,by,bz,href\nx,1,2,3,4\n");
    const char *argv2[] = {"replay", log, "--out", rt_path(dir, "out_allbad"), NULL};
    assert_int_equal(rt_run_replay(NULL, argv2), 3);
}

static void test_usage_errors_and_help(void **state)
{
    (void)state;
    const char *dir = rt_tmpdir();
    const char *log = rt_path(dir, "synth_usage.csv");
    write_log(log, NULL, 0, 0);
    const char *bad[][6] = {
        {"replay", NULL},
        {"replay", log, "--model", "7", NULL},
        {"replay", log, "--lag", "2", NULL},
        {"replay", log, "--noise", "-1", NULL},
        {"replay", log, "--axes", "x,x,z", NULL},
        {"replay", log, "--map", "bq=foo", NULL},
        {"replay", log, "--frobnicate", NULL},
        {"replay", log, "--gate", NULL},
    };
    for (size_t i = 0; i < sizeof bad / sizeof bad[0]; ++i) {
        assert_int_equal(rt_run_replay(NULL, bad[i]), 2);
    }
    const char *txt = rt_path(dir, "help.txt");
    const char *help[] = {"replay", "--help", NULL};
    assert_int_equal(rt_run_replay(txt, help), 0);
    char *h = rt_read_file(txt);
    assert_non_null(h);
    const char *must[] = {"--model", "--lag", "--noise", "--ref-sigma", "--process-noise",
                          "--gate", "--out", "--map", "--scale", "--duty-scale", "--axes",
                          "--quiet", "--options", "nT"};
    for (size_t i = 0; i < sizeof must / sizeof must[0]; ++i) {
        assert_non_null(strstr(h, must[i]));
    }
    free(h);
}

/* Options files are read in order; the command line after them wins. */
static void test_options_file(void **state)
{
    (void)state;
    const char *dir = rt_tmpdir();
    const char *log = rt_path(dir, "synth_opts.csv");
    write_log(log, NULL, 0, 0);
    const char *opts = rt_path(dir, "replay.opts");
    char text[512];
    snprintf(text, sizeof text,
             "# a comment\n--model 9   # trailing comment\n--noise 80,90,100\n--out %s\n",
             rt_path(dir, "out_from_file"));
    rt_write_file(opts, text);
    const char *a1[] = {"replay", log, "--options", opts, "--no-plots", "--quiet", NULL};
    assert_int_equal(rt_run_replay(NULL, a1), 0);
    char *js = rt_read_file(rt_path(rt_path(dir, "out_from_file"), "summary.json"));
    assert_non_null(js);
    double v[3];
    rt_json_numbers(js, "model", v, 1);
    assert_true(v[0] == 9);
    free(js);

    const char *out2 = rt_path(dir, "out_override");
    const char *a2[] = {"replay", log, "--options", opts, "--model", "12", "--out", out2,
                        "--no-plots", "--quiet", NULL};
    assert_int_equal(rt_run_replay(NULL, a2), 0);
    js = rt_read_file(rt_path(out2, "summary.json"));
    assert_non_null(js);
    rt_json_numbers(js, "model", v, 1);
    assert_true(v[0] == 12);
    free(js);

    const char *a3[] = {"replay", log, "--options", rt_path(dir, "missing.opts"), NULL};
    assert_int_equal(rt_run_replay(NULL, a3), 2);
}

/* The 9-state model on a log with torquer coupling is told apart from the
 * 18-state one by its residual. */
static void test_model_choice_matters(void **state)
{
    (void)state;
    const char *dir = rt_tmpdir();
    const char *log = rt_path(dir, "synth_models.csv");
    write_log(log, NULL, 0, 0);
    double fin[2];
    const char *models[2] = {"9", "18"};
    for (int m = 0; m < 2; ++m) {
        char name[32];
        snprintf(name, sizeof name, "out_model_%s", models[m]);
        const char *out = rt_path(dir, name);
        const char *argv[] = {"replay", log, "--model", models[m], "--out", out, "--no-plots",
                              "--quiet", NULL};
        assert_int_equal(rt_run_replay(NULL, argv), 0);
        char *js = rt_read_file(rt_path(out, "summary.json"));
        fin[m] = rt_json_sub(js, "residual_rms_nT", "final");
        free(js);
    }
    assert_true(fin[0] > 2.0 * fin[1]);
}

/* Forced to 18 states on a log whose torquers never run, the replay must
 * call every K term not determined, and still determine bias and D. */
static void test_unobservable_k_reported(void **state)
{
    (void)state;
    const char *dir = rt_tmpdir();
    const char *log = rt_path(dir, "synth_off.csv");
    g_torquers_off = 1;
    write_log(log, NULL, 0, 0);
    g_torquers_off = 0;
    const char *out = rt_path(dir, "out_off");
    const char *txt = rt_path(dir, "off_stdout.txt");
    const char *argv[] = {"replay", log, "--model", "18", "--out", out, "--no-plots", NULL};
    assert_int_equal(rt_run_replay(txt, argv), 0);
    char *js = rt_read_file(rt_path(out, "summary.json"));
    assert_non_null(js);
    const char *k[9] = {"K11", "K12", "K13", "K21", "K22", "K23", "K31", "K32", "K33"};
    for (int i = 0; i < 9; ++i) {
        assert_true(rt_json_array_has(js, "not_determined", k[i]));
    }
    const char *bd[9] = {"b_x", "b_y", "b_z", "D11", "D22", "D33", "D12", "D13", "D23"};
    for (int i = 0; i < 9; ++i) {
        assert_false(rt_json_array_has(js, "not_determined", bd[i]));
    }
    free(js);
    char *so = rt_read_file(txt);
    assert_non_null(so);
    assert_non_null(strstr(so, "NOT DETERMINED by this log: K11 K12 K13 K21 K22 K23 K31 K32 K33"));
    free(so);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_outputs_and_keys),
        cmocka_unit_test(test_bad_lines_processed),
        cmocka_unit_test(test_unusable_logs_stop_before_work),
        cmocka_unit_test(test_usage_errors_and_help),
        cmocka_unit_test(test_options_file),
        cmocka_unit_test(test_model_choice_matters),
        cmocka_unit_test(test_unobservable_k_reported),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
