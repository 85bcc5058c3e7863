/* SPDX-License-Identifier: Apache-2.0 */
/* Temperature profile, temperature coefficients and auxiliary currents
 * (issue 14), each against its truth. */
#include <stdarg.h>
#include <stddef.h>
#include <setjmp.h>
#include <stdint.h>
#include <cmocka.h>

#include <math.h>
#include <string.h>

#include "hs_env.h"
#include "hs_scenario.h"
#include "hs_time.h"
#include "hs_vec.h"
#include "scn_test_util.h"

/* ---- the temperature profile --------------------------------------------- */

typedef struct {
    const hs_scenario_t *sc;
    double prev_T, prev_target;
    int have_prev, prev_lit;
    long transitions, n;
    double max_step_err, sum_tel2, max_frac;
    double min_T, max_T;
} temp_ctx_t;

static int temp_cb(const hs_sample_t *s, void *vctx)
{
    temp_ctx_t *c = vctx;
    const hs_scenario_t *sc = c->sc;
    /* T_{k+1} = target_k + (T_k - target_k) exp(-dt / tau), target = mean +/- amplitude */
    if (c->have_prev) {
        const double expect = c->prev_target + (c->prev_T - c->prev_target) * exp(-1.0 / (sc->rate_hz * sc->temp_tau_s));
        c->max_step_err = fmax(c->max_step_err, fabs(s->temp_C - expect));
        c->transitions += s->sunlit != c->prev_lit;
    }
    c->prev_T = s->temp_C;
    c->prev_target = sc->temp_mean_C + (s->sunlit ? 1.0 : -1.0) * sc->temp_amplitude_C;
    c->prev_lit = s->sunlit;
    c->have_prev = 1;
    /* the telemetry: a multiple of the LSB near the true temperature */
    const double r = s->temp_log_C / sc->temp_lsb_C;
    c->max_frac = fmax(c->max_frac, fabs(r - round(r)));
    c->sum_tel2 += (s->temp_log_C - s->temp_C) * (s->temp_log_C - s->temp_C);
    c->min_T = fmin(c->min_T, s->temp_C);
    c->max_T = fmax(c->max_T, s->temp_C);
    c->n++;
    return 0;
}

/* temp_orbit: the first-order response to sunlight and eclipse, about
 * +/-15 C, two shadow crossings per orbit, telemetry at 0.1 C with its
 * noise, and the truth block with the realised range. */
static void test_temperature_profile(void **state)
{
    (void)state;
    hs_scenario_t sc;
    assert_int_equal(scn_load_preset("temp_orbit", &sc), 0);
    temp_ctx_t c;
    memset(&c, 0, sizeof c);
    c.sc = &sc;
    c.min_T = INFINITY;
    c.max_T = -INFINITY;
    hs_truth_t tr;
    char err[256];
    assert_int_equal(hs_scenario_run(&sc, temp_cb, &c, &tr, err, sizeof err), 0);
    const double orbits = (double)tr.samples / tr.orbit_period_s;
    const double tel_rms = sqrt(c.sum_tel2 / (double)c.n);
    const double tel_expect = sqrt(sc.temp_noise_C * sc.temp_noise_C + sc.temp_lsb_C * sc.temp_lsb_C / 12.0);
    print_message("temp_orbit: %.2f..%.2f C over %.1f orbits, %ld shadow crossings, step error %.1e C, "
                  "telemetry error %.4f C (expected %.4f), sunlit %.3f\n",
                  c.min_T, c.max_T, orbits, c.transitions, c.max_step_err, tel_rms, tel_expect,
                  (double)tr.sunlit / (double)tr.samples);
    assert_true(c.max_step_err < 1e-9);
    /* +/-15 C around 20 C, inside the targets */
    assert_true(c.max_T - c.min_T > 28.0 && c.max_T - c.min_T < 32.0);
    assert_true(fabs(0.5 * (c.max_T + c.min_T) - 20.0) < 1.5);
    assert_true(c.min_T > sc.temp_mean_C - sc.temp_amplitude_C && c.max_T < sc.temp_mean_C + sc.temp_amplitude_C);
    /* in and out of the shadow once per orbit */
    assert_true(fabs((double)c.transitions - 2.0 * orbits) <= 2.0);
    const double lit = (double)tr.sunlit / (double)tr.samples;
    assert_true(lit > 0.55 && lit < 0.70);
    assert_true(c.max_frac < 1e-6);
    assert_true(fabs(tel_rms - tel_expect) < 0.1 * tel_expect);
    assert_true(tr.temp_min_C == c.min_T && tr.temp_max_C == c.max_T);

    scn_write_ok(&sc, NULL, "scn_temp.json", NULL);
    char *json = scn_slurp("scn_temp.json", NULL);
    assert_non_null(json);
    const char *t = strstr(json, "\"temperature\":");
    assert_non_null(t);
    double v[3] = {0.0, 0.0, 0.0};
    assert_int_equal(scn_json_numbers(t, "true_min_C", v, 1), 1);
    assert_true(fabs(v[0] - c.min_T) < 1e-5);
    assert_int_equal(scn_json_numbers(t, "bias_coef_nT_per_C", v, 3), 3);
    assert_true(v[0] == 20.0 && v[1] == -15.0 && v[2] == 25.0);
    assert_int_equal(scn_json_numbers(t, "D_coef_per_C", v, 3), 3);
    assert_true(v[0] == 2e-4 && v[1] == -1.5e-4 && v[2] == 2.5e-4);
    assert_int_equal(scn_json_numbers(t, "ref_C", v, 1), 1);
    assert_true(v[0] == 20.0);
    free(json);

    /* temp_const: the board stays at its mean, the telemetry has its noise */
    assert_int_equal(scn_load_preset("temp_const", &sc), 0);
    memset(&c, 0, sizeof c);
    c.sc = &sc;
    c.min_T = INFINITY;
    c.max_T = -INFINITY;
    assert_int_equal(hs_scenario_run(&sc, temp_cb, &c, &tr, err, sizeof err), 0);
    assert_true(c.min_T == sc.temp_mean_C && c.max_T == sc.temp_mean_C);
    assert_true(c.sum_tel2 > 0.0);
}

/* ---- bias and scale in temperature, auxiliary currents ------------------ */

typedef struct {
    const hs_scenario_t *sc;
    double max_model, max_without, max_bias;
    double max_aux_err;
    long eclipse_nonzero;
} model_ctx_t;

/* |(I + D(T)) B - b(T, a) - K u_eff| = |H| with the logged T and a */
static double model_residual(const hs_scenario_t *sc, const hs_sample_t *s, int with_terms, double bias_out[3])
{
    double d6[6], b[3];
    memcpy(d6, sc->D, sizeof d6);
    memcpy(b, sc->bias_nT, sizeof b);
    const double dT = s->temp_log_C - sc->temp_ref_C;
    if (with_terms) {
        for (int i = 0; i < 3; ++i) {
            d6[i] += sc->D_temp_C[i] * dT;
            b[i] += sc->bias_temp_nT_C[i] * dT;
            for (int j = 0; j < sc->n_aux; ++j) {
                b[i] += sc->aux[j].G_nT_A[i] * s->aux_log_A[j];
            }
        }
    }
    double ipd[3][3], cal[3], ku[3];
    hs_sym3_from6(d6, ipd);
    for (int i = 0; i < 3; ++i) {
        ipd[i][i] += 1.0;
    }
    hs_mat3_mul_vec(ipd, s->b_nT, cal);
    hs_mat3_mul_vec(sc->K_nT, s->u_eff, ku);
    for (int i = 0; i < 3; ++i) {
        cal[i] -= b[i] + ku[i];
    }
    if (bias_out != NULL) {
        memcpy(bias_out, b, sizeof b);
    }
    return hs_norm3(cal) - s->href_nT;
}

static int model_cb(const hs_sample_t *s, void *vctx)
{
    model_ctx_t *c = vctx;
    const hs_scenario_t *sc = c->sc;
    double b[3];
    c->max_model = fmax(c->max_model, fabs(model_residual(sc, s, 1, b)));
    c->max_without = fmax(c->max_without, fabs(model_residual(sc, s, 0, NULL)));
    for (int i = 0; i < 3; ++i) {
        c->max_bias = fmax(c->max_bias, fabs(s->bias_nT[i] - b[i]));
    }
    /* aux1: 1.8 A times the cosine of the Sun on the +z panel, 0 in eclipse;
     * aux2: -0.6 A in sunlight, 0.9 A in eclipse */
    double sun_body[3], a[3][3], rq[3][3];
    hs_quat_to_mat(s->q, rq);
    for (int i = 0; i < 3; ++i) {
        for (int j = 0; j < 3; ++j) {
            a[i][j] = rq[j][i];
        }
    }
    hs_mat3_mul_vec(a, s->sun_inertial, sun_body);
    const double a1 = s->sunlit ? 1.8 * fmax(0.0, sun_body[2]) : 0.0;
    const double a2 = s->sunlit ? -0.6 : 0.9;
    c->max_aux_err = fmax(c->max_aux_err, fmax(fabs(s->aux_A[0] - a1), fabs(s->aux_A[1] - a2)));
    c->eclipse_nonzero += !s->sunlit && s->aux_log_A[0] != 0.0;
    return 0;
}

/* aux_currents with every noise off: the reading follows the model with the
 * temperature and current terms at the logged values, and not without them;
 * the currents follow their definition. */
static void test_model_terms(void **state)
{
    (void)state;
    hs_scenario_t sc;
    assert_int_equal(scn_load_preset("aux_currents", &sc), 0);
    scn_set_ok(&sc, "noise", "0 0 0");
    scn_set_ok(&sc, "lsb", "0");
    scn_set_ok(&sc, "range", "0");
    scn_set_ok(&sc, "temp_noise", "0");
    scn_set_ok(&sc, "temp_lsb", "0");
    scn_set_ok(&sc, "aux1_noise", "0");
    scn_set_ok(&sc, "aux2_noise", "0");
    scn_set_ok(&sc, "aux1_lsb", "0");
    scn_set_ok(&sc, "aux2_lsb", "0");
    scn_set_ok(&sc, "duration", "12000");
    model_ctx_t c;
    memset(&c, 0, sizeof c);
    c.sc = &sc;
    hs_truth_t tr;
    char err[256];
    assert_int_equal(hs_scenario_run(&sc, model_cb, &c, &tr, err, sizeof err), 0);
    print_message("aux_currents: model residual %.2e nT, without the terms %.0f nT, currents %.1e A\n", c.max_model,
                  c.max_without, c.max_aux_err);
    assert_true(c.max_model < 1e-6);
    assert_true(c.max_without > 300.0);
    assert_true(c.max_bias < 1e-9);
    assert_true(c.max_aux_err < 1e-12);
    assert_int_equal(c.eclipse_nonzero, 0);
    assert_true(tr.noise_floor_nT < 1e-6);
}

/* With noise on, the floor is that of the sensor noise: the temperature
 * and current telemetry are good enough for a perfect calibration. */
static void test_floor_with_terms(void **state)
{
    (void)state;
    hs_scenario_t sc;
    assert_int_equal(scn_load_preset("aux_currents", &sc), 0);
    scn_set_ok(&sc, "lsb", "0");
    hs_truth_t tr;
    scn_write_ok(&sc, "scn_aux.csv", "scn_aux.json", &tr);
    print_message("aux_currents floor %.2f nT, eps floor %.2f nT\n", tr.noise_floor_nT, tr.noise_floor_eps_nT);
    assert_true(fabs(tr.noise_floor_nT - tr.noise_floor_eps_nT) < 0.02 * tr.noise_floor_eps_nT);
    assert_true(fabs(tr.noise_floor_eps_nT - 100.0) < 4.0 * 100.0 / sqrt(2.0 * (double)tr.valid));
    /* the columns, in order, and the truth of each channel */
    scn_table_t t;
    assert_int_equal(scn_read_table("scn_aux.csv", &t), (long)tr.samples);
    assert_int_equal(t.ncols, 15);
    assert_string_equal(t.names[11], "utc");
    assert_string_equal(t.names[12], "temp");
    assert_string_equal(t.names[13], "aux1");
    assert_string_equal(t.names[14], "aux2");
    for (long k = 0; k < t.nrows; k += 101) {
        const double a1 = scn_at(&t, k, 13) / 0.001;
        assert_true(fabs(a1 - round(a1)) < 1e-6);
    }
    scn_table_free(&t);
    char *json = scn_slurp("scn_aux.json", NULL);
    assert_non_null(json);
    const char *a = strstr(json, "\"aux\":");
    assert_non_null(a);
    double g[3] = {0.0, 0.0, 0.0};
    assert_int_equal(scn_json_numbers(a, "G_nT_per_A", g, 3), 3);
    assert_true(g[0] == 250.0 && g[1] == -180.0 && g[2] == 120.0);
    const char *a2 = strstr(a, "\"aux2\"");
    assert_non_null(a2);
    assert_int_equal(scn_json_numbers(a2, "G_nT_per_A", g, 3), 3);
    assert_true(g[0] == -150.0 && g[1] == 90.0 && g[2] == 200.0);
    free(json);
}

/* temp_column = 0: the same readings without the temp column (the judged
 * "same log without the temperature column" of issue 14), the truth says so. */
static void test_temp_column_dropped(void **state)
{
    (void)state;
    hs_scenario_t sc;
    assert_int_equal(scn_load_preset("temp_orbit", &sc), 0);
    scn_set_ok(&sc, "duration", "3000");
    hs_truth_t tr, tr0;
    scn_write_ok(&sc, "scn_tcol.csv", "scn_tcol.json", &tr);
    scn_set_ok(&sc, "temp_column", "0");
    scn_write_ok(&sc, "scn_tcol0.csv", "scn_tcol0.json", &tr0);
    scn_table_t t, t0;
    assert_int_equal(scn_read_table("scn_tcol.csv", &t), (long)tr.samples);
    assert_int_equal(scn_read_table("scn_tcol0.csv", &t0), (long)tr0.samples);
    assert_int_equal(t.ncols, 13);
    assert_string_equal(t.names[12], "temp");
    assert_int_equal(t0.ncols, 12);
    for (long k = 0; k < t.nrows; ++k) {
        for (int c = 0; c < 12; ++c) {
            const double a = scn_at(&t, k, c), b = scn_at(&t0, k, c);
            assert_true((isnan(a) && isnan(b)) || a == b);
        }
    }
    assert_true(tr.noise_floor_nT == tr0.noise_floor_nT);
    scn_table_free(&t);
    scn_table_free(&t0);
    char *json = scn_slurp("scn_tcol0.json", NULL);
    assert_non_null(json);
    assert_non_null(strstr(json, "\"column\": false}"));
    free(json);
    json = scn_slurp("scn_tcol.json", NULL);
    assert_non_null(json);
    assert_null(strstr(json, "\"column\": false"));
    free(json);
}

/* Sun and shadow: the Sun at the equinox is near the vernal point; the
 * shadow is the cylinder behind the Earth. */
static void test_sun_shadow(void **state)
{
    (void)state;
    double s[3];
    double u = 0.0;
    assert_int_equal(hs_parse_utc("2025-03-20T09:01:00Z", &u), 0); /* March equinox 2025 */
    hs_sun_dir(u, s);
    assert_true(fabs(hs_norm3(s) - 1.0) < 1e-12);
    assert_true(s[0] > 0.9999 && fabs(s[2]) < 0.005);
    assert_int_equal(hs_parse_utc("2025-06-21T02:42:00Z", &u), 0); /* June solstice */
    hs_sun_dir(u, s);
    assert_true(fabs(asin(s[2]) / HS_DEG - 23.44) < 0.05);
    const double sun[3] = {1.0, 0.0, 0.0};
    const double day[3] = {7000.0, 0.0, 0.0}, behind[3] = {-7000.0, 0.0, 1000.0}, beside[3] = {-7000.0, 0.0, 6500.0};
    assert_int_equal(hs_sunlit(day, sun), 1);
    assert_int_equal(hs_sunlit(behind, sun), 0);
    assert_int_equal(hs_sunlit(beside, sun), 1);
}

/* keys that need their switch */
static void test_errors(void **state)
{
    (void)state;
    hs_scenario_t sc;
    char err[256];
    hs_scenario_defaults(&sc);
    scn_set_ok(&sc, "bias_temp", "20 0 0");
    assert_int_equal(hs_scenario_validate(&sc, err, sizeof err), -1);
    assert_non_null(strstr(err, "temp_profile"));
    hs_scenario_defaults(&sc);
    scn_set_ok(&sc, "aux2_G", "1 2 3");
    scn_set_ok(&sc, "aux_channels", "1");
    assert_int_equal(hs_scenario_validate(&sc, err, sizeof err), -1);
    assert_non_null(strstr(err, "aux2"));
    assert_int_equal(hs_scenario_set(&sc, "temp_profile", "sine", err, sizeof err), -1);
    assert_non_null(strstr(err, "none, orbit"));
    assert_int_equal(hs_scenario_set(&sc, "aux_channels", "3", err, sizeof err), -1);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_temperature_profile), cmocka_unit_test(test_model_terms),
        cmocka_unit_test(test_floor_with_terms),    cmocka_unit_test(test_sun_shadow),
        cmocka_unit_test(test_errors),              cmocka_unit_test(test_temp_column_dropped),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
