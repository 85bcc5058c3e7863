/* SPDX-License-Identifier: Apache-2.0 */
#define _POSIX_C_SOURCE 200809L
/* The replay with the temperature and auxiliary terms (issue 14), on logs
 * of the generator (fixed seeds, asserted against their truth):
 *   - the options: --terms auto|none|LIST, --map temp=..., --temp-scale,
 *     --temp-offset, --aux-scale, --temp-ref, --term-sigma, --aux-hold, and
 *     their errors (exit 2 for a bad value, 3 for a term whose column the
 *     log lacks or a --map to a missing column);
 *   - the reader: temp/aux1/aux2 found by name or --map, scaled, an empty
 *     or nan cell NaN, text a bad line;
 *   - temp_orbit (4 orbits, torquers on, +/-15 C with the orbit, c_b ~ 20
 *     nT/C, c_D ~ 2e-4 /C): with the terms the final residual within 1.05 x
 *     the noise floor, at most 1 parameter beyond 3 sigma, every
 *     coefficient within 1.5 x its Cramer-Rao bound; with --terms none
 *     (or the temp column left out: temp_column = 0) far off the floor;
 *   - temp_const: the coefficients reported NOT DETERMINED, the rest at the floor;
 *   - summary.json `terms`, estimates.csv term columns, the summary lines. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>

#include "replay/hs_replay.h"
#include "rt_util.h"

static const char *g_dir;

/* The aims of issue 14 for the temp_orbit log. */
#define AIM_FLOOR_RATIO 1.05
#define AIM_BEYOND 1.0
#define AIM_CRB_RATIO 1.5

/* Generate a shipped scenario (extra --set NULL-terminated) as name.csv and name_truth.json. */
static const char *generate(const char *scn_name, const char *name, const char *const *set)
{
    static char log[1024];
    char scn[1024], truth[1024], logname[128], truthname[128];
    snprintf(scn, sizeof scn, "%s/host_sim/scenarios/%s.scn", rt_source_dir(), scn_name);
    snprintf(logname, sizeof logname, "%s.csv", name);
    snprintf(truthname, sizeof truthname, "%s_truth.json", name);
    snprintf(log, sizeof log, "%s", rt_path(g_dir, logname));
    snprintf(truth, sizeof truth, "%s", rt_path(g_dir, truthname));
    const char *argv[16] = {"generate", scn, "--log", log, "--truth", truth};
    int argc = 6;
    for (int i = 0; set != NULL && set[i] != NULL; ++i) {
        argv[argc++] = "--set";
        argv[argc++] = set[i];
    }
    argv[argc] = NULL;
    assert_int_equal(rt_run_generate(argv), 0);
    return log;
}

static const char *truth_of(const char *name)
{
    static char path[1024];
    char t[128];
    snprintf(t, sizeof t, "%s_truth.json", name);
    snprintf(path, sizeof path, "%s", rt_path(g_dir, t));
    return path;
}

/* Replay log into out with --no-plots --lag 0 and the extra options; the
 * exit status, summary.json and the printed summary (to free; NULL when
 * not written). */
static int replay(const char *log, const char *out, const char *const *extra, char **json, char **text)
{
    const char *argv[32];
    int argc = 0;
    const char *dir = rt_path(g_dir, out);
    argv[argc++] = "replay";
    argv[argc++] = log;
    argv[argc++] = "--out";
    argv[argc++] = dir;
    argv[argc++] = "--no-plots";
    argv[argc++] = "--lag";
    argv[argc++] = "0";
    for (int i = 0; extra != NULL && extra[i] != NULL; ++i) {
        argv[argc++] = extra[i];
    }
    argv[argc] = NULL;
    char so[1024], se[1024];
    snprintf(so, sizeof so, "%s.txt", dir);
    snprintf(se, sizeof se, "%s.err", dir);
    const int rc = rt_run_replay_io(so, se, argv);
    if (text != NULL) {
        *text = rt_read_file(rc == 0 ? so : se);
    }
    if (json != NULL) {
        *json = rc == 0 ? rt_read_file(rt_path(dir, "summary.json")) : NULL;
    }
    return rc;
}

/* A number of a member of the object that follows the text `at` in json
 * (e.g. at = "\"error_over_crb\": " and key "cb_x"). NAN if absent. */
static double member(const char *json, const char *at, const char *key)
{
    const char *p = strstr(json, at);
    const char *brace = p != NULL ? strchr(p, '{') : NULL;
    double v = NAN;
    if (brace == NULL || rt_json_numbers(brace, key, &v, 1) < 1) {
        return NAN;
    }
    return v;
}

/* ---- options and reader -------------------------------------------------- */

static int parse(const char *const *args, hs_replay_opts_t *o, char *err, size_t size)
{
    const char *argv[40] = {"replay", "log.csv"};
    int argc = 2;
    for (int i = 0; args[i] != NULL; ++i) {
        argv[argc++] = args[i];
    }
    FILE *e = fmemopen(err, size, "w");
    assert_non_null(e);
    hs_replay_opts_default(o);
    const int rc = hs_replay_parse_args(argc, (char **)(void *)argv, o, e);
    fclose(e);
    return rc;
}

static void test_options(void **state)
{
    (void)state;
    hs_replay_opts_t o;
    char err[512];
    const char *none[] = {NULL};
    assert_int_equal(parse(none, &o, err, sizeof err), 0);
    assert_int_equal(o.terms, HS_TERMS_AUTO);
    assert_true(isnan(o.temp_ref_C));
    const char *a1[] = {"--terms", "temp_bias,aux2", "--temp-ref", "22.5", "--temp-scale", "0.01", "--temp-offset",
                        "-40", "--aux-scale", "0.001,2", "--term-sigma", "30,1e-4,500", "--aux-hold", "5",
                        "--map", "temp=T_board,aux1=I_sa", NULL};
    assert_int_equal(parse(a1, &o, err, sizeof err), 0);
    assert_int_equal(o.terms, (int)(MAGCAL_TERM_TEMP_BIAS | MAGCAL_TERM_AUX2));
    assert_true(o.temp_ref_C == 22.5 && o.log.temp_scale == 0.01 && o.log.temp_offset == -40.0);
    assert_true(o.log.aux_scale[0] == 0.001 && o.log.aux_scale[1] == 2.0);
    assert_true(o.term_sigma[0] == 30.0 && o.term_sigma[1] == 1e-4 && o.term_sigma[2] == 500.0);
    assert_true(o.aux_hold_s == 5.0);
    assert_string_equal(o.log.names[HS_COL_TEMP], "T_board");
    assert_string_equal(o.log.names[HS_COL_AUX1], "I_sa");
    hs_replay_opts_free(&o);
    const char *a2[] = {"--terms", "none", "--aux-scale", "3", NULL};
    assert_int_equal(parse(a2, &o, err, sizeof err), 0);
    assert_int_equal(o.terms, 0);
    assert_true(o.log.aux_scale[0] == 3.0 && o.log.aux_scale[1] == 3.0);
    hs_replay_opts_free(&o);
    /* the errors: exit 2 with the option named */
    const char *const bad[][3] = {{"--terms", "temp", NULL},          {"--terms", "temp_bias,temp_bias", NULL},
                                  {"--terms", "temp_bias,", NULL},    {"--terms", "", NULL},
                                  {"--temp-ref", "warm", NULL},       {"--temp-scale", "0", NULL},
                                  {"--aux-scale", "1,0", NULL},       {"--aux-scale", "1,2,3", NULL},
                                  {"--term-sigma", "1,2", NULL},      {"--aux-hold", "-1", NULL},
                                  {"--map", "tmp=T_board", NULL}};
    for (size_t k = 0; k < sizeof bad / sizeof bad[0]; ++k) {
        assert_int_equal(parse(bad[k], &o, err, sizeof err), HS_EXIT_USAGE);
        assert_non_null(strstr(err, bad[k][0]));
        hs_replay_opts_free(&o);
    }
}

static void test_reader_columns(void **state)
{
    (void)state;
    const char *path = rt_path(g_dir, "cols.csv");
    assert_int_equal(rt_write_file(path, "t,bx,by,bz,href,T_board,aux1,aux2\n"
                                         "0,20000,0,0,20000,250,1.5,-2\n"
                                         "1,20000,0,0,20000,,nan,3\n"
                                         "2,20000,0,0,20000,hot,1,1\n"
                                         "3,20000,0,0,20000,260,2,4\n"),
                     0);
    hs_log_options_t opt;
    hs_log_options_default(&opt);
    opt.names[HS_COL_TEMP] = "T_board";
    opt.temp_scale = 0.1;
    opt.temp_offset = -5.0;
    opt.aux_scale[1] = 0.5;
    hs_log_t log;
    char diag[2048] = "";
    FILE *d = fmemopen(diag, sizeof diag, "w");
    assert_int_equal(hs_log_read(path, &opt, &log, d), HS_LOG_OK);
    fclose(d);
    assert_int_equal(log.n, 3); /* the line with text in the temperature is skipped */
    assert_int_equal(log.bad[HS_BAD_NUMBER], 1);
    assert_non_null(strstr(diag, "'T_board': 'hot' is not a number"));
    assert_true(log.have_temp && log.have_aux[0] && log.have_aux[1]);
    assert_true(fabs(log.rows[0].temp_C - 20.0) < 1e-12);
    assert_true(log.rows[0].aux[0] == 1.5 && log.rows[0].aux[1] == -1.0);
    assert_true(isnan(log.rows[1].temp_C) && isnan(log.rows[1].aux[0]) && log.rows[1].aux[1] == 1.5);
    assert_true(fabs(log.rows[2].temp_C - 21.0) < 1e-12);
    assert_int_equal(log.temp_missing, 1);
    assert_int_equal(log.aux_missing[0], 1);
    assert_int_equal(log.aux_missing[1], 0);
    hs_log_free(&log);
    /* a log without the columns: NaN inputs; a --map to a missing column: refused */
    hs_log_options_default(&opt);
    assert_int_equal(hs_log_read(path, &opt, &log, NULL), HS_LOG_OK);
    assert_false(log.have_temp);
    assert_true(isnan(log.rows[0].temp_C));
    hs_log_free(&log);
    opt.names[HS_COL_AUX2] = "I_batt";
    d = fmemopen(diag, sizeof diag, "w");
    assert_int_equal(hs_log_read(path, &opt, &log, d), HS_LOG_ERR_COLUMN);
    fclose(d);
    assert_non_null(strstr(diag, "'I_batt' (mapped from aux2)"));
    hs_log_free(&log);
}

/* The command's exit codes: a term without its column is 3, nothing written. */
static void test_exit_codes(void **state)
{
    (void)state;
    const char *path = rt_path(g_dir, "notemp.csv");
    FILE *f = fopen(path, "w");
    assert_non_null(f);
    fprintf(f, "t,bx,by,bz,href\n");
    for (int k = 0; k < 50; ++k) {
        fprintf(f, "%d,%d,%d,0,20000\n", k, 20000 - k, k);
    }
    fclose(f);
    char *text;
    const char *want_temp[] = {"--terms", "temp_bias", NULL};
    assert_int_equal(replay(path, "ex1", want_temp, NULL, &text), HS_EXIT_INPUT);
    assert_non_null(strstr(text, "column 'temp'"));
    assert_false(rt_file_exists(rt_path(rt_path(g_dir, "ex1"), "summary.json")));
    free(text);
    const char *map_missing[] = {"--map", "temp=T_board", NULL};
    assert_int_equal(replay(path, "ex2", map_missing, NULL, &text), HS_EXIT_INPUT);
    assert_non_null(strstr(text, "'T_board' (mapped from temp)"));
    free(text);
    const char *bad[] = {"--terms", "temperature", NULL};
    assert_int_equal(replay(path, "ex3", bad, NULL, &text), HS_EXIT_USAGE);
    assert_non_null(strstr(text, "--terms"));
    free(text);
}

/* ---- the scenarios ------------------------------------------------------- */

/* Final residual over the truth's floor. */
static double floor_ratio(const char *json)
{
    return rt_json_sub(json, "residual_rms_nT", "final") / rt_json_sub(json, "truth", "noise_floor_nT");
}

static const char *const coef_names[6] = {"cb_x", "cb_y", "cb_z", "cD11", "cD22", "cD33"};

static void test_temp_orbit(void **state)
{
    (void)state;
    const char *log = generate("temp_orbit", "temp_orbit", NULL);
    const char *opts[] = {"--truth", truth_of("temp_orbit"), NULL};
    char *json, *text;
    assert_int_equal(replay(log, "orbit_terms", opts, &json, &text), 0);
    const double ratio = floor_ratio(json);
    const double beyond = rt_json_sub(json, "truth", "beyond_3_sigma");
    printf("  temp_orbit with the terms: final / floor %.3f, %.0f of 24 beyond 3 sigma\n", ratio, beyond);
    double worst = 0.0;
    for (int i = 0; i < 6; ++i) {
        const double r = fabs(member(json, "\"error_over_crb\": {", coef_names[i]));
        printf("    %s: error / CRB %.2f, error %+.2f sigma\n", coef_names[i], r,
               member(json, "\"z\": {", coef_names[i]));
        worst = r > worst || isnan(r) ? r : worst;
    }
    assert_non_null(strstr(json, "\"enabled\": [\"temp_bias\", \"temp_scale\"]"));
    assert_non_null(strstr(json, "\"determined\": [\"temp_bias\", \"temp_scale\"]"));
    assert_non_null(strstr(json, "\"temp_ref_from_log\": true"));
    assert_non_null(strstr(text, "terms (auto, from the columns): temp_bias determined; temp_scale determined;"));
    assert_non_null(strstr(text, "cb_x "));
    assert_true(ratio <= AIM_FLOOR_RATIO);
    assert_true(beyond <= AIM_BEYOND);
    assert_true(worst <= AIM_CRB_RATIO);
    char *est = rt_read_file(rt_path(rt_path(g_dir, "orbit_terms"), "estimates.csv"));
    assert_non_null(est);
    assert_non_null(strstr(est, ",href_nT,cb_x,cb_y,cb_z,cD11,cD22,cD33,sigma_cb_x,"));
    free(est);
    free(json);
    free(text);
}

/* The same log without the terms (--terms none), and a log whose temp
 * column is left out (temp_column = 0): one constant calibration cannot
 * follow the swing. */
static void test_temp_orbit_without_terms(void **state)
{
    (void)state;
    const char *log = rt_path(g_dir, "temp_orbit.csv");
    if (!rt_file_exists(log)) {
        log = generate("temp_orbit", "temp_orbit", NULL);
    }
    const char *opts[] = {"--truth", truth_of("temp_orbit"), "--terms", "none", NULL};
    char *json, *text;
    assert_int_equal(replay(log, "orbit_none", opts, &json, &text), 0);
    const double ratio = floor_ratio(json);
    printf("  temp_orbit --terms none: final / floor %.3f, %.0f of 18 beyond 3 sigma\n", ratio,
           rt_json_sub(json, "truth", "beyond_3_sigma"));
    assert_non_null(strstr(json, "\"enabled\": []"));
    assert_non_null(strstr(text, "terms: none (--terms none)"));
    assert_true(ratio > 1.5 * AIM_FLOOR_RATIO);
    free(json);
    free(text);
    const char *drop[] = {"temp_column=0", NULL};
    const char *nolog = generate("temp_orbit", "temp_orbit_nocol", drop);
    char *csv = rt_read_file(nolog);
    assert_non_null(csv);
    assert_null(strstr(csv, ",temp"));
    free(csv);
    const char *opts2[] = {"--truth", truth_of("temp_orbit_nocol"), NULL};
    assert_int_equal(replay(nolog, "orbit_nocol", opts2, &json, &text), 0);
    const double ratio2 = floor_ratio(json);
    printf("  temp_orbit without its temp column: final / floor %.3f\n", ratio2);
    assert_non_null(strstr(json, "\"enabled\": []"));
    assert_true(fabs(ratio2 - ratio) < 1e-9); /* the same data as --terms none */
    free(json);
    free(text);
}

static void test_temp_const(void **state)
{
    (void)state;
    const char *log = generate("temp_const", "temp_const", NULL);
    const char *opts[] = {"--truth", truth_of("temp_const"), NULL};
    char *json, *text;
    assert_int_equal(replay(log, "const_terms", opts, &json, &text), 0);
    const double ratio = floor_ratio(json);
    printf("  temp_const with the terms: final / floor %.3f, %.0f beyond 3 sigma\n", ratio,
           rt_json_sub(json, "truth", "beyond_3_sigma"));
    assert_non_null(strstr(json, "\"not_determined\": [\"temp_bias\", \"temp_scale\"]"));
    assert_non_null(strstr(text, "temp_bias NOT DETERMINED; temp_scale NOT DETERMINED;"));
    assert_non_null(strstr(text, "the temperature hardly varied"));
    for (int i = 0; i < 6; ++i) {
        assert_true(rt_json_array_has(json, "not_determined", coef_names[i]));
    }
    assert_true(ratio <= AIM_FLOOR_RATIO);
    /* the warm start held them at the prior too (the batch's own screen) */
    const char *ws = strstr(json, "\"warm_start\"");
    assert_non_null(ws);
    assert_non_null(strstr(ws, "\"terms_idle\": [\"temp_bias\", \"temp_scale\"]"));
    /* the other parameters as good as without the terms */
    const char *none[] = {"--truth", truth_of("temp_const"), "--terms", "none", NULL};
    char *json0, *text0;
    assert_int_equal(replay(log, "const_none", none, &json0, &text0), 0);
    const double ratio0 = floor_ratio(json0);
    printf("  temp_const --terms none: final / floor %.3f\n", ratio0);
    assert_true(ratio <= ratio0 + 0.01);
    free(json0);
    free(text0);
    free(json);
    free(text);
}

int main(void)
{
    g_dir = rt_tmpdir();
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_options),
        cmocka_unit_test(test_reader_columns),
        cmocka_unit_test(test_exit_codes),
        cmocka_unit_test(test_temp_orbit),
        cmocka_unit_test(test_temp_orbit_without_terms),
        cmocka_unit_test(test_temp_const),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
