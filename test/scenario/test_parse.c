/* SPDX-License-Identifier: Apache-2.0 */
/* Scenario files: the presets parse and run; bad files give file:line errors. */
#include <stdarg.h>
#include <stddef.h>
#include <setjmp.h>
#include <stdint.h>
#include <cmocka.h>

#include <string.h>

#include "hs_scenario.h"
#include "scn_test_util.h"

static const char *const presets[] = {"tumble", "bdot", "pwm_lag1", "slow", "faults"};

typedef struct {
    uint64_t n;
    double last_t;
    int monotonic;
    double max_duty;
} count_ctx_t;

static int count_cb(const hs_sample_t *s, void *vctx)
{
    count_ctx_t *c = vctx;
    if (s->index > 0 && !(s->t_s > c->last_t)) {
        c->monotonic = 0;
    }
    c->last_t = s->t_s;
    for (int i = 0; i < 3; ++i) {
        c->max_duty = fmax(c->max_duty, fabs(s->duty[i]));
    }
    c->n++;
    return 0;
}

/* Each preset loads, runs in memory, lasts 1-3 orbits at 1 Hz, and its
 * torquers are active exactly when its mode says so. */
static void test_presets_run(void **state)
{
    (void)state;
    for (size_t p = 0; p < sizeof presets / sizeof presets[0]; ++p) {
        hs_scenario_t sc;
        assert_int_equal(scn_load_preset(presets[p], &sc), 0);
        assert_string_equal(sc.name, presets[p]);
        count_ctx_t c = {0, 0.0, 1, 0.0};
        hs_truth_t tr;
        char err[256];
        assert_int_equal(hs_scenario_run(&sc, count_cb, &c, &tr, err, sizeof err), 0);
        print_message("%-9s %5llu samples, %.2f orbits, floor %.1f nT, |H| %.0f..%.0f nT, max |u| %.2f\n",
                      presets[p], (unsigned long long)c.n, (double)c.n / tr.orbit_period_s,
                      tr.noise_floor_nT, tr.href_min_nT, tr.href_max_nT, c.max_duty);
        assert_int_equal(c.n, tr.samples);
        assert_true(c.monotonic);
        assert_true(sc.rate_hz == 1.0);
        assert_true((double)c.n >= 1.0 * tr.orbit_period_s && (double)c.n <= 3.0 * tr.orbit_period_s);
        assert_true(tr.valid > 0);
        if (sc.mode == HS_MODE_PWM || sc.mode == HS_MODE_BDOT) {
            assert_true(c.max_duty > 0.5);
        } else {
            assert_true(c.max_duty == 0.0);
        }
    }
}

static int stop_cb(const hs_sample_t *s, void *ctx)
{
    (void)ctx;
    return s->index == 9;
}

static void test_stop(void **state)
{
    (void)state;
    hs_scenario_t sc;
    hs_scenario_defaults(&sc);
    hs_truth_t tr;
    char err[256];
    assert_int_equal(hs_scenario_run(&sc, stop_cb, NULL, &tr, err, sizeof err), 1);
    assert_int_equal(tr.samples, 10);
}

/* Write a scenario file, load it over the defaults, return the status and the message. */
static int load_text(const char *text, char *err, size_t errlen)
{
    FILE *f = fopen("scn_bad.scn", "w");
    assert_non_null(f);
    fputs(text, f);
    fclose(f);
    hs_scenario_t sc;
    hs_scenario_defaults(&sc);
    err[0] = '\0';
    return hs_scenario_load_file("scn_bad.scn", &sc, err, errlen);
}

static void expect_error(const char *text, const char *where, const char *what)
{
    char err[512];
    assert_int_equal(load_text(text, err, sizeof err), -1);
    print_message("  %s\n", err);
    assert_non_null(strstr(err, where));
    assert_non_null(strstr(err, what));
}

static void test_bad_files(void **state)
{
    (void)state;
    expect_error("# comment\nmode = pwm\n\nbogus_key = 3\n", "scn_bad.scn:4:", "bogus_key");
    expect_error("rate_hz = 1\nnoise = 100 100\n", "scn_bad.scn:2:", "noise");
    expect_error("noise = 100 abc 100\n", "scn_bad.scn:1:", "bad number");
    expect_error("\n\nlag = 2\n", "scn_bad.scn:3:", "lag");
    expect_error("lag = 0.5\n", "scn_bad.scn:1:", "integer");
    expect_error("mode = spin\n", "scn_bad.scn:1:", "spin");
    expect_error("epoch = 2025-13-01T00:00:00Z\n", "scn_bad.scn:1:", "epoch");
    expect_error("inc = 97\ninc = 98\n", "scn_bad.scn:2:", "already set on line 1");
    expect_error("just words\n", "scn_bad.scn:1:", "key = value");
    expect_error("missing_rate = 1.5\n", "scn_bad.scn:1:", "outside");
    expect_error("rate_hz = 1e999\n", "scn_bad.scn:1:", "bad number");
    char err[256];
    hs_scenario_t sc;
    hs_scenario_defaults(&sc);
    assert_int_equal(hs_scenario_load_file("no/such/file.scn", &sc, err, sizeof err), -1);
    assert_non_null(strstr(err, "no/such/file.scn"));
    /* and a good file with comments, commas and repeated bias steps */
    assert_int_equal(load_text("mode = bdot # trailing comment\nK = 1,2,3, 4 5 6 7 8 9\n"
                               "bias_step = 10 1 2 3\nbias_step = 5 -1 -2 -3\n", err, sizeof err), 0);
    FILE *f = fopen("scn_bad.scn", "r");
    assert_non_null(f);
    fclose(f);
    hs_scenario_defaults(&sc);
    assert_int_equal(hs_scenario_load_file("scn_bad.scn", &sc, err, sizeof err), 0);
    assert_int_equal(sc.mode, HS_MODE_BDOT);
    assert_true(sc.K_nT[1][2] == 6.0 && sc.K_nT[2][0] == 7.0);
    assert_int_equal(sc.n_bias_steps, 2);
    assert_string_equal(sc.source, "scn_bad.scn");
}

/* Cross-field checks happen before a run. */
static void test_validate(void **state)
{
    (void)state;
    hs_scenario_t sc;
    char err[256];
    hs_scenario_defaults(&sc);
    assert_int_equal(hs_scenario_validate(&sc, err, sizeof err), 0);
    assert_int_equal(hs_scenario_set_assign(&sc, "inertia = 0.01 0.01 0.01 0.02 0 0", err, sizeof err), 0);
    assert_int_equal(hs_scenario_run(&sc, NULL, NULL, NULL, err, sizeof err), -1);
    assert_non_null(strstr(err, "inertia"));
    hs_scenario_defaults(&sc);
    assert_int_equal(hs_scenario_set_assign(&sc, "ecc=0.5", err, sizeof err), 0);
    assert_int_equal(hs_scenario_validate(&sc, err, sizeof err), -1);
    assert_non_null(strstr(err, "perigee"));
    hs_scenario_defaults(&sc);
    assert_int_equal(hs_scenario_set_assign(&sc, "no_equals_sign", err, sizeof err), -1);
    assert_int_equal(hs_scenario_set_assign(&sc, "seed=-4", err, sizeof err), -1);
    assert_int_equal(hs_scenario_set_assign(&sc, "seed = 0x10", err, sizeof err), 0);
    assert_true(sc.seed == 16u);
}

static void test_command_line(void **state)
{
    (void)state;
    char *help[] = {"generate", "--help", NULL};
    assert_int_equal(hs_cmd_generate(2, help), 0);
    char *none[] = {"generate", NULL};
    assert_int_equal(hs_cmd_generate(1, none), 2);
    char *noout[] = {"generate", "-", NULL};
    assert_int_equal(hs_cmd_generate(2, noout), 2);
    char *badopt[] = {"generate", "-", "--log", "x.csv", "--frobnicate", NULL};
    assert_int_equal(hs_cmd_generate(5, badopt), 2);
    char *badset[] = {"generate", "-", "--log", "scn_cl.csv", "--set", "nope=1", NULL};
    assert_int_equal(hs_cmd_generate(6, badset), 1);
    char *badfile[] = {"generate", "scn_does_not_exist.scn", "--log", "scn_cl.csv", NULL};
    assert_int_equal(hs_cmd_generate(4, badfile), 1);
    char *ok[] = {"generate", "-", "--log", "scn_cl.csv", "--set", "duration=10", "--seed", "7", NULL};
    assert_int_equal(hs_cmd_generate(8, ok), 0);
    scn_row_t *rows = NULL;
    assert_int_equal(scn_read_log("scn_cl.csv", &rows), 10);
    free(rows);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_presets_run), cmocka_unit_test(test_stop),
        cmocka_unit_test(test_bad_files),   cmocka_unit_test(test_validate),
        cmocka_unit_test(test_command_line),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
