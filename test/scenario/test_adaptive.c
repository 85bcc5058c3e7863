/* SPDX-License-Identifier: Apache-2.0 */
/* Generator keys for the adaptive filter (issue 12), each against its
 * truth: bias jumps, drift, time-varying scale, spikes, a noise other than
 * the nominal one, idle coils; the existing presets stay byte-identical. */
#include <stdarg.h>
#include <stddef.h>
#include <setjmp.h>
#include <stdint.h>
#include <cmocka.h>

#include <math.h>
#include <string.h>

#include "hs_scenario.h"
#include "hs_vec.h"
#include "scn_test_util.h"

/* noise, quantisation and saturation off: the reading is the model exactly */
static void exact(hs_scenario_t *sc)
{
    scn_set_ok(sc, "noise", "0 0 0");
    scn_set_ok(sc, "lsb", "0");
    scn_set_ok(sc, "range", "0");
}

/* (I + D) B - K u_eff - M A H: the bias the reading carries (plus any spike) */
static void carried_bias(const hs_scenario_t *sc, const double d6[6], const hs_sample_t *s, double out[3])
{
    double ipd[3][3], ku[3];
    hs_sym3_from6(d6, ipd);
    for (int i = 0; i < 3; ++i) {
        ipd[i][i] += 1.0;
    }
    hs_mat3_mul_vec(ipd, s->b_nT, out);
    hs_mat3_mul_vec(sc->K_nT, s->u_eff, ku);
    for (int i = 0; i < 3; ++i) {
        out[i] -= ku[i] + s->h_sensor_nT[i];
    }
}

/* ---- the existing presets are unchanged --------------------------------- */

static uint64_t fnv1a(const char *buf, long len)
{
    uint64_t h = 0xcbf29ce484222325ULL;
    for (long i = 0; i < len; ++i) {
        h ^= (unsigned char)buf[i];
        h *= 0x100000001b3ULL;
    }
    return h;
}

/* FNV-1a of the log and truth that the generator of commit 4f33452 (before
 * the new keys) wrote for each preset, run from the source root as
 * `host_sim generate host_sim/scenarios/NAME.scn --log .. --truth ..`. */
static const struct {
    const char *name;
    uint64_t csv, json;
    long csv_len, json_len;
} golden[] = {
    {"tumble", 0x1f5b61aa8cbfe6b0ULL, 0x2280d2728de4740cULL, 1648253, 1424},
    {"bdot", 0xecfde0f28f3affa0ULL, 0x798f52f2953cc627ULL, 1666471, 1464},
    {"pwm_lag1", 0xf910723485e6269cULL, 0xac382fbad4015869ULL, 1667552, 1472},
    {"slow", 0xfc132583a3b73147ULL, 0xe6518bf9304805ebULL, 2045676, 1437},
    {"faults", 0x353ac3194029dbbeULL, 0x7db8340f8d002f6cULL, 1664580, 1524},
};

static void test_presets_unchanged(void **state)
{
    (void)state;
    for (size_t p = 0; p < sizeof golden / sizeof golden[0]; ++p) {
        hs_scenario_t sc;
        assert_int_equal(scn_load_preset(golden[p].name, &sc), 0);
        /* the truth names the file as given on the command line */
        snprintf(sc.source, sizeof sc.source, "host_sim/scenarios/%s.scn", golden[p].name);
        scn_write_ok(&sc, "scn_gold.csv", "scn_gold.json", NULL);
        long lc = 0, lj = 0;
        char *c = scn_slurp("scn_gold.csv", &lc), *j = scn_slurp("scn_gold.json", &lj);
        assert_non_null(c);
        assert_non_null(j);
        print_message("%s: csv %ld bytes %016llx, json %ld bytes %016llx\n", golden[p].name, lc,
                      (unsigned long long)fnv1a(c, lc), lj, (unsigned long long)fnv1a(j, lj));
        assert_int_equal(lc, golden[p].csv_len);
        assert_int_equal(lj, golden[p].json_len);
        assert_true(fnv1a(c, lc) == golden[p].csv);
        assert_true(fnv1a(j, lj) == golden[p].json);
        free(c);
        free(j);
    }
}

/* ---- bias jumps --------------------------------------------------------- */

typedef struct {
    const hs_scenario_t *sc;
    double prev[3];
    double max_err;      /* carried bias vs b0 + jumps so far */
    long jump_at[8];     /* sample index where each jump showed */
    double jump_size[8][3];
    int n_seen;
} jump_ctx_t;

static int jump_cb(const hs_sample_t *s, void *vctx)
{
    jump_ctx_t *c = vctx;
    double b[3];
    carried_bias(c->sc, c->sc->D, s, b);
    double expect[3];
    memcpy(expect, c->sc->bias_nT, sizeof expect);
    for (int j = 0; j < c->sc->n_bias_steps; ++j) {
        if (s->t_s >= c->sc->bias_step[j][0]) {
            for (int i = 0; i < 3; ++i) {
                expect[i] += c->sc->bias_step[j][1 + i];
            }
        }
    }
    for (int i = 0; i < 3; ++i) {
        c->max_err = fmax(c->max_err, fabs(b[i] - expect[i]));
    }
    if (s->index > 0) {
        const double d[3] = {b[0] - c->prev[0], b[1] - c->prev[1], b[2] - c->prev[2]};
        if (hs_norm3(d) > 1.0 && c->n_seen < 8) {
            c->jump_at[c->n_seen] = (long)s->index;
            memcpy(c->jump_size[c->n_seen], d, sizeof d);
            c->n_seen++;
        }
    }
    memcpy(c->prev, b, sizeof c->prev);
    return 0;
}

/* The reading minus the model without the jumps shows each jump at the
 * first sample at or after its time, with its size, and nothing else. */
static void test_bias_jumps(void **state)
{
    (void)state;
    hs_scenario_t sc;
    assert_int_equal(scn_load_preset("bias_jump", &sc), 0);
    assert_int_equal(sc.n_bias_steps, 4);
    exact(&sc);
    jump_ctx_t c;
    memset(&c, 0, sizeof c);
    c.sc = &sc;
    hs_truth_t tr;
    char err[256];
    assert_int_equal(hs_scenario_run(&sc, jump_cb, &c, &tr, err, sizeof err), 0);
    print_message("bias_jump: %d jumps seen, carried bias within %.2e nT of b0 + steps\n", c.n_seen, c.max_err);
    assert_true(c.max_err < 1e-6);
    assert_int_equal(c.n_seen, 4);
    for (int j = 0; j < 4; ++j) {
        assert_int_equal(c.jump_at[j], (long)ceil(sc.bias_step[j][0] * sc.rate_hz));
        for (int i = 0; i < 3; ++i) {
            assert_true(fabs(c.jump_size[j][i] - sc.bias_step[j][1 + i]) < 1e-6);
        }
        const double mag = hs_norm3(&sc.bias_step[j][1]);
        assert_true(mag >= 800.0 && mag <= 5400.0);
    }
    /* the final bias in the truth is b0 plus every step */
    for (int i = 0; i < 3; ++i) {
        double sum = sc.bias_nT[i];
        for (int j = 0; j < 4; ++j) {
            sum += sc.bias_step[j][1 + i];
        }
        assert_true(fabs(tr.bias_final_nT[i] - sum) < 1e-9);
    }
}

/* Any number of steps (more than the old limit of 8), out of order in the
 * file: the truth lists them sorted; one too many is an error. */
static void test_many_steps(void **state)
{
    (void)state;
    hs_scenario_t sc;
    hs_scenario_defaults(&sc);
    scn_set_ok(&sc, "duration", "400");
    char v[64];
    for (int j = 0; j < 20; ++j) {
        snprintf(v, sizeof v, "%d %d 0 %d", 390 - 10 * j, 100 + j, -j);
        scn_set_ok(&sc, "bias_step", v);
    }
    scn_write_ok(&sc, NULL, "scn_steps.json", NULL);
    char *json = scn_slurp("scn_steps.json", NULL);
    assert_non_null(json);
    double got[80];
    assert_int_equal(scn_json_numbers(json, "bias_steps", got, 80), 80);
    for (int j = 0; j < 20; ++j) {
        assert_true(got[4 * j] == 200.0 + 10.0 * j);
        assert_true(got[4 * j + 1] == 100.0 + (19 - j));
    }
    free(json);
    char err[256];
    for (int j = 20; j < HS_MAX_BIAS_STEPS; ++j) {
        scn_set_ok(&sc, "bias_step", "1 1 1 1");
    }
    assert_int_equal(hs_scenario_set(&sc, "bias_step", "1 1 1 1", err, sizeof err), -1);
    assert_non_null(strstr(err, "more than"));
}

/* ---- drift ---------------------------------------------------------------- */

typedef struct {
    const hs_scenario_t *sc;
    double max_err;
} drift_ctx_t;

static int drift10_cb(const hs_sample_t *s, void *vctx)
{
    drift_ctx_t *c = vctx;
    double b[3];
    carried_bias(c->sc, c->sc->D, s, b);
    for (int i = 0; i < 3; ++i) {
        const double expect = c->sc->bias_nT[i] + c->sc->drift_nT_h[i] * s->t_s / 3600.0;
        c->max_err = fmax(c->max_err, fabs(b[i] - expect));
    }
    return 0;
}

/* drift_10d: 5 nT/h per axis from t = 0, seen in the reading (first 6 h) */
static void test_drift_10d(void **state)
{
    (void)state;
    hs_scenario_t sc;
    assert_int_equal(scn_load_preset("drift_10d", &sc), 0);
    assert_true(sc.duration_s == 864000.0 && sc.rate_hz == 1.0);
    for (int i = 0; i < 3; ++i) {
        assert_true(fabs(sc.drift_nT_h[i]) == 5.0);
    }
    exact(&sc);
    scn_set_ok(&sc, "duration", "21600");
    drift_ctx_t c = {&sc, 0.0};
    hs_truth_t tr;
    char err[256];
    assert_int_equal(hs_scenario_run(&sc, drift10_cb, &c, &tr, err, sizeof err), 0);
    assert_true(c.max_err < 1e-6);
    for (int i = 0; i < 3; ++i) {
        assert_true(fabs(tr.bias_final_nT[i] - (sc.bias_nT[i] + sc.drift_nT_h[i] * 21599.0 / 3600.0)) < 1e-9);
    }
}

/* ---- time-varying scale --------------------------------------------------- */

typedef struct {
    const hs_scenario_t *sc;
    double max_formula, max_model, max_const;
} scale_ctx_t;

static int scale_cb(const hs_sample_t *s, void *vctx)
{
    scale_ctx_t *c = vctx;
    const hs_scenario_t *sc = c->sc;
    const double t = s->t_s;
    for (int i = 0; i < 6; ++i) {
        const double d = sc->D[i] + sc->D_drift_h[i] * t / 3600.0 + sc->D_wave[1 + i] * sin(2.0 * HS_PI * t / sc->D_wave[0]);
        c->max_formula = fmax(c->max_formula, fabs(s->D[i] - d));
    }
    double b[3], b0[3];
    carried_bias(sc, s->D, s, b);
    carried_bias(sc, sc->D, s, b0);
    for (int i = 0; i < 3; ++i) {
        c->max_model = fmax(c->max_model, fabs(b[i] - sc->bias_nT[i]));
        c->max_const = fmax(c->max_const, fabs(b0[i] - sc->bias_nT[i]));
    }
    return 0;
}

/* D drifts linearly and swings periodically: s->D follows the formula, the
 * reading follows D(t) (and not D0), the truth has D_final and the terms. */
static void test_scale_variation(void **state)
{
    (void)state;
    hs_scenario_t sc;
    assert_int_equal(scn_load_preset("pwm_lag1", &sc), 0);
    exact(&sc);
    scn_set_ok(&sc, "duration", "6000");
    scn_set_ok(&sc, "D_drift", "0.001 -0.0005 0 0.0002 0 0");
    scn_set_ok(&sc, "D_wave", "2000 0 0.002 0 0 -0.001 0");
    scale_ctx_t c = {&sc, 0.0, 0.0, 0.0};
    hs_truth_t tr;
    scn_write_ok(&sc, NULL, "scn_scale.json", &tr);
    char err[256];
    assert_int_equal(hs_scenario_run(&sc, scale_cb, &c, NULL, err, sizeof err), 0);
    print_message("D(t): formula %.1e, reading vs D(t) %.2e nT, vs D0 %.1f nT\n", c.max_formula, c.max_model, c.max_const);
    assert_true(c.max_formula < 1e-15);
    assert_true(c.max_model < 1e-6);
    assert_true(c.max_const > 50.0);
    char *json = scn_slurp("scn_scale.json", NULL);
    assert_non_null(json);
    double v[6];
    assert_int_equal(scn_json_numbers(json, "D_final", v, 6), 6);
    for (int i = 0; i < 6; ++i) {
        assert_true(fabs(v[i] - tr.D_final[i]) < 1e-9);
    }
    assert_true(fabs(tr.D_final[0] - (sc.D[0] + 0.001 * 5999.0 / 3600.0)) < 1e-12);
    assert_non_null(strstr(json, "\"D_variation\": {\"drift_per_h\": [0.001, -0.0005, 0, 0.0002, 0, 0], "
                                 "\"wave_period_s\": 2000, \"wave_amplitude\": [0, 0.002, 0, 0, -0.001, 0]}"));
    free(json);
}

/* ---- spikes --------------------------------------------------------------- */

typedef struct {
    const hs_scenario_t *sc;
    long idx[2000];
    long n;
    double max_clean, max_spike_err, min_size, max_size, max_off_axis, max_perp_dot;
} spike_ctx_t;

static int spike_cb(const hs_sample_t *s, void *vctx)
{
    spike_ctx_t *c = vctx;
    double b[3];
    carried_bias(c->sc, c->sc->D, s, b);
    double ipd[3][3];
    hs_sym3_from6(c->sc->D, ipd);
    for (int i = 0; i < 3; ++i) {
        ipd[i][i] += 1.0;
    }
    if (!s->spike) {
        for (int i = 0; i < 3; ++i) {
            c->max_clean = fmax(c->max_clean, fabs(b[i] - c->sc->bias_nT[i]));
        }
        return 0;
    }
    if (c->n < 2000) {
        c->idx[c->n] = (long)s->index;
    }
    c->n++;
    /* the spike is added to the reading: (I + D) B carries (I + D) spike */
    for (int i = 0; i < 3; ++i) {
        double ipd_spike = 0.0;
        for (int j = 0; j < 3; ++j) {
            ipd_spike += ipd[i][j] * s->spike_nT[j];
        }
        c->max_spike_err = fmax(c->max_spike_err, fabs(b[i] - c->sc->bias_nT[i] - ipd_spike));
    }
    const double size = hs_norm3(s->spike_nT);
    c->min_size = fmin(c->min_size, size);
    c->max_size = fmax(c->max_size, size);
    c->max_off_axis = fmax(c->max_off_axis, fabs(s->spike_nT[0]) + fabs(s->spike_nT[2]));
    c->max_perp_dot = fmax(c->max_perp_dot, fabs(hs_dot3(s->spike_nT, s->h_sensor_nT)) / (size * hs_norm3(s->h_sensor_nT)));
    return 0;
}

static void run_spikes(hs_scenario_t *sc, spike_ctx_t *c, hs_truth_t *tr)
{
    memset(c, 0, sizeof *c);
    c->sc = sc;
    c->min_size = INFINITY;
    char err[256];
    assert_int_equal(hs_scenario_run(sc, spike_cb, c, tr, err, sizeof err), 0);
}

/* spikes preset: 1 % of the samples, 5-30 uT, on y only; the truth lists
 * exactly the spiked indices; the reading is the model plus the spike. */
static void test_spikes(void **state)
{
    (void)state;
    hs_scenario_t sc;
    assert_int_equal(scn_load_preset("spikes", &sc), 0);
    exact(&sc);
    spike_ctx_t *c = malloc(sizeof *c);
    assert_non_null(c);
    hs_truth_t tr;
    run_spikes(&sc, c, &tr);
    const double n = (double)tr.samples;
    print_message("spikes: %ld of %.0f samples, size %.0f..%.0f nT, model error %.2e nT\n", c->n, n, c->min_size,
                  c->max_size, c->max_spike_err);
    assert_int_equal((uint64_t)c->n, tr.spikes);
    assert_true(fabs((double)c->n - 0.01 * n) < 4.0 * sqrt(0.01 * n));
    assert_true(c->min_size >= 5000.0 && c->max_size <= 30000.0);
    assert_true(c->max_size - c->min_size > 20000.0);
    assert_true(c->max_off_axis == 0.0);
    assert_true(c->max_spike_err < 1e-6);
    assert_true(c->max_clean < 1e-6);
    assert_int_equal(tr.valid, tr.samples - tr.spikes);
    /* the truth lists the indices */
    scn_write_ok(&sc, "scn_spikes.csv", "scn_spikes.json", NULL);
    char *json = scn_slurp("scn_spikes.json", NULL);
    assert_non_null(json);
    const char *sp = strstr(json, "\"spikes\":");
    assert_non_null(sp);
    double count = 0.0;
    assert_int_equal(scn_json_numbers(sp, "samples", &count, 1), 1);
    assert_true(count == (double)c->n);
    double *idx = malloc((size_t)c->n * sizeof *idx);
    assert_non_null(idx);
    assert_int_equal(scn_json_numbers(sp, "indices", idx, (int)c->n), (int)c->n);
    for (long k = 0; k < c->n; ++k) {
        assert_true(idx[k] == (double)c->idx[k]);
    }
    free(idx);
    free(json);
    /* perpendicular spikes: orthogonal to the true field */
    scn_set_ok(&sc, "spike_axis", "perp");
    run_spikes(&sc, c, &tr);
    assert_true(c->n > 50);
    assert_true(c->max_perp_dot < 1e-12);
    assert_true(c->max_spike_err < 1e-6);
    /* random axis: each spike on one axis, all three used */
    scn_set_ok(&sc, "spike_axis", "random");
    run_spikes(&sc, c, &tr);
    assert_true(c->max_off_axis > 0.0);
    free(c);
}

/* ---- noise, coils, lag ------------------------------------------------------ */

/* noise_x2.5: the data have 250 nT, the truth keeps it and the nominal 100 */
static void test_noise_nominal(void **state)
{
    (void)state;
    hs_scenario_t sc;
    assert_int_equal(scn_load_preset("noise_x2.5", &sc), 0);
    scn_set_ok(&sc, "lsb", "0");
    hs_truth_t tr;
    scn_write_ok(&sc, NULL, "scn_noise.json", &tr);
    const double tol = 4.0 * 250.0 / sqrt(2.0 * (double)tr.valid);
    print_message("noise_x2.5: floor %.2f nT (true sigma 250, nominal 100)\n", tr.noise_floor_nT);
    assert_true(fabs(tr.noise_floor_nT - 250.0) < tol);
    char *json = scn_slurp("scn_noise.json", NULL);
    assert_non_null(json);
    double v[3] = {0.0, 0.0, 0.0};
    assert_int_equal(scn_json_numbers(json, "noise_nT", v, 3), 3);
    assert_true(v[0] == 250.0 && v[1] == 250.0 && v[2] == 250.0);
    assert_int_equal(scn_json_numbers(json, "noise_nominal_nT", v, 3), 3);
    assert_true(v[0] == 100.0 && v[1] == 100.0 && v[2] == 100.0);
    free(json);
}

/* coils_idle: coil z never moves in the log, x and y do */
static void test_coils_idle(void **state)
{
    (void)state;
    hs_scenario_t sc;
    assert_int_equal(scn_load_preset("coils_idle", &sc), 0);
    scn_set_ok(&sc, "duration", "3000");
    scn_write_ok(&sc, "scn_idle.csv", "scn_idle.json", NULL);
    scn_row_t *rows = NULL;
    const long n = scn_read_log("scn_idle.csv", &rows);
    assert_int_equal(n, 3000);
    double max_abs[3] = {0, 0, 0};
    for (long k = 0; k < n; ++k) {
        for (int i = 0; i < 3; ++i) {
            max_abs[i] = fmax(max_abs[i], fabs(rows[k].u[i]));
        }
    }
    free(rows);
    assert_true(max_abs[0] > 0.5 && max_abs[1] > 0.5);
    assert_true(max_abs[2] == 0.0);
    char *json = scn_slurp("scn_idle.json", NULL);
    assert_non_null(json);
    double m[3] = {0.0, 0.0, 0.0};
    assert_int_equal(scn_json_numbers(json, "duty_mask", m, 3), 3);
    assert_true(m[0] == 1.0 && m[1] == 1.0 && m[2] == 0.0);
    free(json);
    /* the mask holds in B-dot too */
    assert_int_equal(scn_load_preset("bdot", &sc), 0);
    scn_set_ok(&sc, "duration", "500");
    scn_set_ok(&sc, "duty_mask", "0 1 0");
    scn_write_ok(&sc, "scn_idle.csv", NULL, NULL);
    assert_int_equal(scn_read_log("scn_idle.csv", &rows), 500);
    double mx[3] = {0, 0, 0};
    for (long k = 0; k < 500; ++k) {
        for (int i = 0; i < 3; ++i) {
            mx[i] = fmax(mx[i], fabs(rows[k].u[i]));
        }
    }
    free(rows);
    assert_true(mx[0] == 0.0 && mx[2] == 0.0 && mx[1] > 0.0);
}

/* big_bias: 30,000 nT on x, 1,500 samples, and the reading carries it */
static void test_big_bias(void **state)
{
    (void)state;
    hs_scenario_t sc;
    assert_int_equal(scn_load_preset("big_bias", &sc), 0);
    assert_true(sc.bias_nT[0] == 30000.0);
    exact(&sc);
    drift_ctx_t c = {&sc, 0.0};
    hs_truth_t tr;
    char err[256];
    assert_int_equal(hs_scenario_run(&sc, drift10_cb, &c, &tr, err, sizeof err), 0);
    assert_int_equal(tr.samples, 1500);
    assert_int_equal(tr.saturated, 0);
    assert_true(c.max_err < 1e-6);
}

/* keys that need a switch, and bad choices, are errors that say so */
static void test_errors(void **state)
{
    (void)state;
    hs_scenario_t sc;
    char err[256];
    hs_scenario_defaults(&sc);
    assert_int_equal(hs_scenario_set(&sc, "spike_axis", "w", err, sizeof err), -1);
    assert_non_null(strstr(err, "x, y, z, random, perp"));
    scn_set_ok(&sc, "spike_rate", "0.01");
    assert_int_equal(hs_scenario_validate(&sc, err, sizeof err), -1);
    assert_non_null(strstr(err, "spike_size"));
    scn_set_ok(&sc, "spike_size", "100 50");
    assert_int_equal(hs_scenario_validate(&sc, err, sizeof err), -1);
    assert_non_null(strstr(err, "MIN"));
    hs_scenario_defaults(&sc);
    scn_set_ok(&sc, "duty_mask", "1 0.5 1");
    assert_int_equal(hs_scenario_validate(&sc, err, sizeof err), -1);
    assert_non_null(strstr(err, "duty_mask"));
    hs_scenario_defaults(&sc);
    scn_set_ok(&sc, "D_wave", "0 0.001 0 0 0 0 0");
    assert_int_equal(hs_scenario_validate(&sc, err, sizeof err), -1);
    assert_non_null(strstr(err, "period"));
    /* a D that leaves I + D(t) singular during the run */
    hs_scenario_defaults(&sc);
    scn_set_ok(&sc, "D_drift", "-1 0 0 0 0 0");
    scn_set_ok(&sc, "duration", "4000");
    assert_int_equal(hs_scenario_run(&sc, NULL, NULL, NULL, err, sizeof err), -1);
    assert_non_null(strstr(err, "positive definite at t ="));
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_presets_unchanged), cmocka_unit_test(test_bias_jumps),
        cmocka_unit_test(test_many_steps),        cmocka_unit_test(test_drift_10d),
        cmocka_unit_test(test_scale_variation),   cmocka_unit_test(test_spikes),
        cmocka_unit_test(test_noise_nominal),     cmocka_unit_test(test_coils_idle),
        cmocka_unit_test(test_big_bias),          cmocka_unit_test(test_errors),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
