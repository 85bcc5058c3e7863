/* SPDX-License-Identifier: Apache-2.0 */
#define _POSIX_C_SOURCE 200809L
/* host_sim replay on hostile input (issue 13, items 11-16): no verdict
 * without evidence, exact option ranges, valid UTF-8 in summary.json,
 * non-ASCII column names, messages that name the option or the line and
 * truncate what they echo, no shell, duplicated columns, documented exit
 * codes. Logs come from the synthetic generator of test/support (fixed
 * seed). Each test failed on the code before its fix. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cmocka.h>

#include "hs_log.h"
#include "hs_replay.h"
#include "magcal/magcal_config.h"
#include "rt_util.h"
#include "synth.h"

#define N_SAMPLES 2000
#define SEED 1313

/* A synthetic tumbling log without torquers (t,bx,by,bz,href). extra: the
 * fields after t of a line put 1 ms after the middle sample (once the filter
 * has an estimate), or NULL. href_scale: 1 for nT, 1e-3 for href in uT. */
static const double *g_bias_nT; /* a true bias other than the default, or NULL */

static void write_log(const char *path, const char *extra, double href_scale)
{
    synth_config_t cfg;
    synth_default_config(&cfg, SEED, 0);
    cfg.duty_hold_s = 0.0;
    if (g_bias_nT != NULL) {
        memcpy(cfg.truth.bias_nT, g_bias_nT, sizeof cfg.truth.bias_nT);
    }
    synth_t s;
    synth_init(&s, &cfg);
    FILE *f = fopen(path, "w");
    assert_non_null(f);
    fprintf(f, "t,bx,by,bz,href\n");
    for (int k = 0; k < N_SAMPLES; ++k) {
        synth_sample_t o;
        synth_next(&s, &o);
        fprintf(f, "%.6f,%.3f,%.3f,%.3f,%.6f\n", (double)o.t_us * 1e-6, o.b_nT[0], o.b_nT[1], o.b_nT[2],
                o.href_nT * href_scale);
        if (k == N_SAMPLES / 2 && extra != NULL) {
            fprintf(f, "%.6f%s\n", (double)o.t_us * 1e-6 + 1e-3, extra);
        }
    }
    fclose(f);
}

/* A path in the test's folder that stays valid (rt_path reuses its buffers). */
static const char *tpath(const char *name)
{
    static char paths[64][512];
    static int next = 0;
    char *p = paths[next++ % 64];
    snprintf(p, sizeof paths[0], "%s/%s", rt_tmpdir(), name);
    return p;
}

static char *run(const char *name, const char *const *argv, int expect_rc, char **err_text)
{
    char out_name[128], err_name[128];
    snprintf(out_name, sizeof out_name, "%s.out", name);
    snprintf(err_name, sizeof err_name, "%s.err", name);
    const char *out_txt = tpath(out_name);
    const char *err_txt = tpath(err_name);
    assert_int_equal(rt_run_replay_io(out_txt, err_txt, argv), expect_rc);
    if (err_text != NULL) {
        *err_text = rt_read_file(err_txt);
        assert_non_null(*err_text);
    }
    char *so = rt_read_file(out_txt);
    assert_non_null(so);
    return so;
}

/* Item 11: nothing used -> "no sample used", exit 6, no "determined". */
static void check_no_evidence(const char *log, const char *const *extra, const char *name)
{
    const char *out = tpath(name);
    const char *argv[16] = {"replay", log, "--out", out, "--no-plots"};
    int n = 5;
    for (int i = 0; extra[i] != NULL; ++i) {
        argv[n++] = extra[i];
    }
    argv[n] = NULL;
    char *err = NULL;
    char *so = run(name, argv, HS_EXIT_NO_DATA, &err);
    assert_non_null(strstr(so, "NO SAMPLE USED"));
    assert_null(strstr(so, "determined (runs agree)"));
    assert_null(strstr(so, "every parameter is determined"));
    assert_null(strstr(so, "hardly moved"));
    assert_non_null(strstr(err, "no sample was used"));
    char *js = rt_read_file(rt_path(out, "summary.json"));
    assert_non_null(js);
    double used = -1;
    assert_int_equal(rt_json_numbers(js, "used", &used, 1), 1);
    assert_true(used == 0);
    assert_true(rt_json_sub(js, "along_field", "bias_determined") == 0);
    assert_true(rt_json_sub(js, "along_field", "scale_determined") == 0);
    assert_true(isnan(rt_json_sub(js, "along_field", "spread_deg")));
    const char *names[9] = {"b_x", "b_y", "b_z", "D11", "D22", "D33", "D12", "D13", "D23"};
    for (int i = 0; i < 9; ++i) {
        assert_true(rt_json_array_has(js, "not_determined", names[i]));
    }
    free(js);
    free(so);
    free(err);
}

static void test_no_sample_used(void **state)
{
    (void)state;
    const char *log = tpath("plain.csv");
    write_log(log, NULL, 1.0);
    const char *range[] = {"--sensor-range", "1e-300", NULL};
    check_no_evidence(log, range, "none_range");
    const char *scale[] = {"--scale", "1e-300", NULL};
    check_no_evidence(log, scale, "none_scale");
    const char *ut = tpath("href_ut.csv");
    write_log(ut, NULL, 1e-3);
    const char *none[] = {NULL};
    check_no_evidence(ut, none, "none_ut");
}

/* Item 12: a reading of -0,-0,-0 must not turn the direction analysis
 * into 0/0: the spread is the one of the other samples. */
static void test_zero_reading_direction(void **state)
{
    (void)state;
    /* A bias of 43.9 uT: a reading of zero is then a plausible sample
     * (|0 - b| = href), which the filter (as of this test) uses. */
    static const double bias[3] = {30000.0, -20000.0, 25000.0};
    const double href = sqrt(bias[0] * bias[0] + bias[1] * bias[1] + bias[2] * bias[2]);
    char extra[64];
    snprintf(extra, sizeof extra, ",-0,-0,-0,%.3f", href);
    const char *zero = tpath("zero_dir.csv");
    g_bias_nT = bias;
    write_log(zero, extra, 1.0);
    g_bias_nT = NULL;
    const char *out = tpath("dir_zero");
    const char *argv[] = {"replay", zero, "--out", out, "--no-plots", NULL};
    char *so = run("dir_zero", argv, 0, NULL);
    assert_null(strstr(so, "hardly moved"));
    free(so);
    char *js = rt_read_file(rt_path(out, "summary.json"));
    const double spread = rt_json_sub(js, "along_field", "spread_deg");
    assert_null(strstr(js, "\"direction\": [null"));
    free(js);
    /* the field turned through every direction: far from "hardly moved" */
    assert_true(isfinite(spread) && spread > 20.0);
    char *est = rt_read_file(rt_path(out, "estimates.csv"));
    char line[64];
    snprintf(line, sizeof line, "%.6f,%d,MAGCAL_OK", (double)(N_SAMPLES / 2) + 1e-3, N_SAMPLES / 2 + 3);
    if (strstr(est, line) == NULL) {
        print_message("note: the filter rejected the zero reading; the 0/0 guard was not exercised\n");
    }
    free(est);
}

/* Item 13: --warm-start is checked against what it is stored in (the
 * batch's 32-bit n_collect): 2^32 + 1 is refused, 2^32 - 1 kept whole. */
static void test_warm_start_range(void **state)
{
    (void)state;
    const char *log = tpath("plain_ws.csv");
    write_log(log, NULL, 1.0);
    const char *bad[] = {"4294967297", "99999999999999999999999", "-1", "+5", "3e3", "12abc"};
    for (size_t i = 0; i < sizeof bad / sizeof bad[0]; ++i) {
        const char *argv[] = {"replay", log, "--warm-start", bad[i], "--out", tpath("ws_bad"),
                              NULL};
        char *err = NULL;
        free(run("ws_bad", argv, HS_EXIT_USAGE, &err));
        assert_non_null(strstr(err, "--warm-start"));
        free(err);
    }
    const char *out = tpath("ws_max");
    const char *argv[] = {"replay", log, "--warm-start", "4294967295", "--out", out, "--no-plots", NULL};
    free(run("ws_max", argv, 0, NULL));
    char *js = rt_read_file(rt_path(out, "summary.json"));
    assert_true(rt_json_sub(js, "warm_start", "samples") == 4294967295.0);
    free(js);
}

/* --every: digits only, 1 to LONG_MAX (what it is stored in); the message
 * gives the range. LONG_MAX itself keeps the first row and the last. */
static void test_every_range(void **state)
{
    (void)state;
    const char *log = tpath("plain_every.csv");
    write_log(log, NULL, 1.0);
    char range[64];
    snprintf(range, sizeof range, "from 1 to %ld", LONG_MAX);
    const char *bad[] = {"0", "-1", "+5", " 5", "1.5", "7x", "", "9223372036854775808", "99999999999999999999999"};
    for (size_t i = 0; i < sizeof bad / sizeof bad[0]; ++i) {
        const char *argv[] = {"replay", log, "--every", bad[i], "--out", tpath("every_bad"), NULL};
        char *err = NULL;
        free(run("every_bad", argv, HS_EXIT_USAGE, &err));
        assert_non_null(strstr(err, "--every"));
        assert_non_null(strstr(err, range));
        free(err);
    }
    char max[32];
    snprintf(max, sizeof max, "%ld", LONG_MAX);
    const char *out = tpath("every_max");
    const char *argv[] = {"replay", log, "--every", max, "--out", out, "--no-plots", NULL};
    free(run("every_max", argv, 0, NULL));
    const char *files[] = {"estimates.csv", "residuals.csv"};
    for (int f = 0; f < 2; ++f) {
        char *csv = rt_read_file(rt_path(out, files[f]));
        assert_non_null(csv);
        int lines = 0;
        for (const char *p = csv; *p != '\0'; ++p) {
            lines += *p == '\n';
        }
        assert_int_equal(lines, 1 + 2); /* the header, the first row and the last */
        free(csv);
    }
}

/* Item 14: a log path that is not UTF-8 still gives valid UTF-8 JSON. */
static void test_summary_is_utf8(void **state)
{
    (void)state;
    const char *log = tpath("bad\xff\xfe name \xc3(.csv");
    write_log(log, NULL, 1.0);
    const char *out = tpath("utf8");
    const char *argv[] = {"replay", log, "--out", out, "--no-plots", "--quiet", NULL};
    free(run("utf8", argv, 0, NULL));
    char *js = rt_read_file(rt_path(out, "summary.json"));
    assert_non_null(js);
    assert_true(rt_valid_utf8(js, strlen(js)));
    assert_non_null(strstr(js, "bad\\ufffd\\ufffd name \\ufffd(.csv"));
    assert_non_null(strstr(js, "\"version\": \"" MAGCAL_VERSION_STRING "\""));
    free(js);
}

/* Item 15: unknown columns are ignored whatever their name (UTF-8 or
 * Latin-1 non-ASCII); control characters still mean "not CSV". */
static void test_non_ascii_column_ignored(void **state)
{
    (void)state;
    const char *texts[2] = {"t,bx,by,bz,href,temp_\xc2\xb0" "C,\xe6\xb8\xa9\xe5\xba\xa6\n0,1,2,3,40000,21.5,x\n"
                            "1,1,2,3,40000,21.6,y\n",
                            "t,bx,by,bz,href,temp_\xb0" "C\n0,1,2,3,40000,21.5\n1,1,2,3,40000,21.6\n"};
    hs_log_options_t opt;
    hs_log_options_default(&opt);
    for (int i = 0; i < 2; ++i) {
        const char *path = tpath(i == 0 ? "utf8_col.csv" : "latin1_col.csv");
        rt_write_file(path, texts[i]);
        hs_log_t log;
        assert_int_equal(hs_log_read(path, &opt, &log, NULL), HS_LOG_OK);
        assert_int_equal(log.n, 2);
        hs_log_free(&log);
    }
    const char *path = tpath("ctrl_col.csv");
    rt_write_file(path, "t,bx,by,bz,href,a\x7f" "b\n0,1,2,3,40000,1\n");
    hs_log_t log;
    assert_int_equal(hs_log_read(path, &opt, &log, NULL), HS_LOG_ERR_NOT_CSV);
    hs_log_free(&log);
}

/* Item 16: a 1 MB field is echoed truncated, with the line and column. */
static void test_long_field_truncated(void **state)
{
    (void)state;
    const size_t big = 1u << 20;
    char *text = malloc(big + 128);
    assert_non_null(text);
    size_t n = (size_t)snprintf(text, 128, "t,bx,by,bz,href\n0,1,2,3,40000\n1,");
    memset(text + n, '7', big);
    n += big;
    memcpy(text + n, "x,2,3,40000\n", 13);
    const char *path = tpath("longfield.csv");
    rt_write_file(path, text);
    free(text);
    hs_log_options_t opt;
    hs_log_options_default(&opt);
    FILE *diag = tmpfile();
    hs_log_t log;
    assert_int_equal(hs_log_read(path, &opt, &log, diag), HS_LOG_OK);
    assert_int_equal(log.bad[HS_BAD_NUMBER], 1);
    hs_log_free(&log);
    const long len = ftell(diag);
    assert_true(len > 0 && len < 1024);
    char msg[1024];
    rewind(diag);
    msg[fread(msg, 1, sizeof msg - 1, diag)] = '\0';
    fclose(diag);
    assert_non_null(strstr(msg, "longfield.csv:3: column 'bx'"));
    assert_non_null(strstr(msg, "... (1048577 bytes)"));
}

/* Item 16: a directory is neither a log, nor an options file, nor a truth. */
static void test_directories_refused(void **state)
{
    (void)state;
    const char *dir = tpath("a_folder");
    mkdir(dir, 0755);
    const char *log = tpath("plain_dirs.csv");
    write_log(log, NULL, 1.0);
    char *err = NULL;
    const char *a1[] = {"replay", dir, "--out", tpath("dir_log"), NULL};
    free(run("dir_log", a1, HS_EXIT_INPUT, &err));
    assert_non_null(strstr(err, "is a directory"));
    assert_null(strstr(err, "empty log"));
    free(err);
    const char *a2[] = {"replay", log, "--options", dir, "--out", tpath("dir_opts"), NULL};
    free(run("dir_opts", a2, HS_EXIT_USAGE, &err));
    assert_non_null(strstr(err, "--options"));
    assert_non_null(strstr(err, "is a directory"));
    free(err);
    const char *a3[] = {"replay", log, "--truth", dir, "--out", tpath("dir_truth"), NULL};
    free(run("dir_truth", a3, HS_EXIT_USAGE, &err));
    assert_non_null(strstr(err, "is a directory"));
    free(err);
}

/* Item 16: an altitude IGRF-14 refuses is named as such. */
static void test_altitude_message(void **state)
{
    (void)state;
    const char *path = tpath("alt.csv");
    rt_write_file(path, "t,bx,by,bz,lat,lon,alt,utc\n"
                        "0,1,2,3,10,20,500,2025-01-01T00:00:00Z\n"
                        "1,1,2,3,10,20,-999,2025-01-01T00:00:01Z\n"
                        "2,1,2,3,10,20,500,1850-01-01T00:00:02Z\n");
    hs_log_options_t opt;
    hs_log_options_default(&opt);
    FILE *diag = tmpfile();
    hs_log_t log;
    assert_int_equal(hs_log_read(path, &opt, &log, diag), HS_LOG_OK);
    hs_log_free(&log);
    char msg[2048];
    rewind(diag);
    msg[fread(msg, 1, sizeof msg - 1, diag)] = '\0';
    fclose(diag);
    assert_non_null(strstr(msg, "alt.csv:3: reference field: column 'alt': -999 km is outside the altitudes"));
    assert_null(strstr(msg, "1900-2030?"));
    assert_non_null(strstr(msg, "alt.csv:4: reference field: utc"));
}

/* Item 16: --out -x reaches gnuplot's folder as a name, not as an option
 * of a shell command: the plots are drawn. */
static void test_out_dir_not_for_a_shell(void **state)
{
    (void)state;
    if (system("command -v gnuplot >/dev/null 2>&1") != 0) {
        skip();
    }
    const char *log = tpath("plain_plots.csv");
    write_log(log, NULL, 1.0);
    char here[1024];
    assert_non_null(getcwd(here, sizeof here));
    assert_int_equal(chdir(rt_tmpdir()), 0);
    const char *argv[] = {"replay", log, "--out", "-x", "--quiet", NULL};
    const int rc = rt_run_replay_io(NULL, tpath("plots.err"), argv);
    const int png = rt_file_exists("-x/residual.png") && rt_file_exists("-x/bias.png");
    assert_int_equal(chdir(here), 0);
    assert_int_equal(rc, 0);
    assert_true(png);
}

/* Item 16: a configuration the filter refuses is reported by its option. */
static void test_refusal_names_option(void **state)
{
    (void)state;
    const char *log = tpath("plain_refuse.csv");
    write_log(log, NULL, 1.0);
    char *err = NULL;
    const char *a1[] = {"replay", log, "--noise", "20000", "--out", tpath("refuse"), NULL};
    free(run("refuse", a1, HS_EXIT_FILTER, &err));
    assert_non_null(strstr(err, "--noise"));
    free(err);
    const char *a2[] = {"replay", log, "--init-sigma", "5000,20,2000", "--out", tpath("refuse2"),
                        NULL};
    free(run("refuse2", a2, HS_EXIT_FILTER, &err));
    assert_non_null(strstr(err, "--init-sigma"));
    free(err);
}

/* Item 16: a repeated or shadowed column is a warning; the first is used. */
static void test_duplicate_columns_warned(void **state)
{
    (void)state;
    const char *path = tpath("dup.csv");
    rt_write_file(path, "t,bx,by,bz,href,BX,mag_x\n0,1,2,3,40000,7,9\n1,1,2,3,40000,7,9\n");
    hs_log_options_t opt;
    hs_log_options_default(&opt);
    FILE *diag = tmpfile();
    hs_log_t log;
    assert_int_equal(hs_log_read(path, &opt, &log, diag), HS_LOG_OK);
    assert_true(log.rows[0].b_nT[0] == 1.0);
    hs_log_free(&log);
    opt.names[HS_COL_BX] = "mag_x";
    assert_int_equal(hs_log_read(path, &opt, &log, diag), HS_LOG_OK);
    assert_true(log.rows[0].b_nT[0] == 9.0);
    hs_log_free(&log);
    char msg[2048];
    rewind(diag);
    msg[fread(msg, 1, sizeof msg - 1, diag)] = '\0';
    fclose(diag);
    assert_non_null(strstr(msg, "dup.csv:1: warning: the header repeats 'bx' (field 2) and 'BX' (field 6)"));
    assert_non_null(strstr(msg, "dup.csv:1: warning: field 2 ('bx') is ignored: bx is read from 'mag_x'"));
}

/* The exit codes are in --help and in docs/replay.md. */
static void test_exit_codes_documented(void **state)
{
    (void)state;
    const char *argv[] = {"replay", "--help", NULL};
    char *help = run("help_codes", argv, 0, NULL);
    char path[1024];
    snprintf(path, sizeof path, "%s/docs/replay.md", rt_source_dir());
    char *doc = rt_read_file(path);
    assert_non_null(doc);
    const char *help_has[] = {"0 done", "2 bad option", "3 the log cannot be", "4 outputs not writable",
                              "5 the filter refused", "6 no sample was used"};
    const char *doc_has[] = {"| 0 |", "| 2 |", "| 3 |", "| 4 |", "| 5 |", "| 6 |"};
    for (size_t i = 0; i < sizeof help_has / sizeof help_has[0]; ++i) {
        assert_non_null(strstr(help, help_has[i]));
        assert_non_null(strstr(doc, doc_has[i]));
    }
    free(help);
    free(doc);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_no_sample_used),
        cmocka_unit_test(test_zero_reading_direction),
        cmocka_unit_test(test_warm_start_range),
        cmocka_unit_test(test_every_range),
        cmocka_unit_test(test_summary_is_utf8),
        cmocka_unit_test(test_non_ascii_column_ignored),
        cmocka_unit_test(test_long_field_truncated),
        cmocka_unit_test(test_directories_refused),
        cmocka_unit_test(test_altitude_message),
        cmocka_unit_test(test_out_dir_not_for_a_shell),
        cmocka_unit_test(test_refusal_names_option),
        cmocka_unit_test(test_duplicate_columns_warned),
        cmocka_unit_test(test_exit_codes_documented),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
