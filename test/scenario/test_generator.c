/* SPDX-License-Identifier: Apache-2.0 */
/* The generator: determinism, the log agrees with the truth model, faults,
 * quantisation, saturation, lag and the noise floor. */
#include <stdarg.h>
#include <stddef.h>
#include <setjmp.h>
#include <stdint.h>
#include <cmocka.h>

#include <math.h>
#include <string.h>

#include "hs_orbit.h"
#include "hs_time.h"
#include "hs_scenario.h"
#include "hs_vec.h"
#include "magcal/magcal_igrf.h"
#include "scn_test_util.h"

#define REL_TOL 1e-6

static int files_equal(const char *a, const char *b)
{
    long la = 0, lb = 0;
    char *x = scn_slurp(a, &la), *y = scn_slurp(b, &lb);
    assert_non_null(x);
    assert_non_null(y);
    const int eq = la == lb && memcmp(x, y, (size_t)la) == 0;
    free(x);
    free(y);
    return eq;
}

/* same seed -> identical bytes; another seed -> different log */
static void test_determinism(void **state)
{
    (void)state;
    hs_scenario_t sc;
    assert_int_equal(scn_load_preset("faults", &sc), 0);
    scn_set_ok(&sc, "duration", "3000");
    scn_write_ok(&sc, "scn_det_a.csv", "scn_det_a.json", NULL);
    scn_write_ok(&sc, "scn_det_b.csv", "scn_det_b.json", NULL);
    assert_true(files_equal("scn_det_a.csv", "scn_det_b.csv"));
    assert_true(files_equal("scn_det_a.json", "scn_det_b.json"));
    /* the command line gives the same bytes as the API */
    char path[1024];
    scn_preset_path("faults", path, sizeof path);
    char *argv[] = {"generate", path, "--log", "scn_det_c.csv", "--truth", "scn_det_c.json",
                    "--set", "duration=3000", NULL};
    assert_int_equal(hs_cmd_generate(8, argv), 0);
    assert_true(files_equal("scn_det_a.csv", "scn_det_c.csv"));
    char *argv2[] = {"generate", path, "--log", "scn_det_d.csv", "--truth", "scn_det_d.json",
                     "--set", "duration=3000", "--seed", "506", NULL};
    assert_int_equal(hs_cmd_generate(10, argv2), 0);
    assert_false(files_equal("scn_det_a.csv", "scn_det_d.csv"));
    assert_false(files_equal("scn_det_a.json", "scn_det_d.json"));
}

typedef struct {
    double bias[3], D[6], K[3][3];
    int lag;
} truth_model_t;

static void read_truth(const char *path, truth_model_t *m, double *floor_nT)
{
    char *json = scn_slurp(path, NULL);
    assert_non_null(json);
    assert_int_equal(scn_json_numbers(json, "bias_nT", m->bias, 3), 3);
    assert_int_equal(scn_json_numbers(json, "D", m->D, 6), 6);
    assert_int_equal(scn_json_numbers(json, "K_nT", &m->K[0][0], 9), 9);
    double lag = -1.0;
    assert_int_equal(scn_json_numbers(json, "lag", &lag, 1), 1);
    m->lag = (int)lag;
    if (floor_nT != NULL) {
        assert_int_equal(scn_json_numbers(json, "noise_floor_nT", floor_nT, 1), 1);
    }
    free(json);
}

/* (I + D) B - b - K u */
static double cal_norm(const truth_model_t *m, const double b_bias[3], const double braw[3], const double u[3])
{
    double ipd[3][3], c[3], ku[3];
    hs_sym3_from6(m->D, ipd);
    for (int i = 0; i < 3; ++i) {
        ipd[i][i] += 1.0;
    }
    hs_mat3_mul_vec(ipd, braw, c);
    hs_mat3_mul_vec((const double(*)[3])m->K, u, ku);
    for (int i = 0; i < 3; ++i) {
        c[i] -= b_bias[i] + ku[i];
    }
    return sqrt(hs_dot3(c, c));
}

/* Noise 0, quantisation and saturation off: re-read the log and the truth,
 * recompute (I + D) B - b - K u_eff; its magnitude is href. href itself is
 * recomputed from the logged position and time with IGRF. The lag matters:
 * with the wrong duty the residual is large. */
static void check_consistency(const char *preset)
{
    hs_scenario_t sc;
    assert_int_equal(scn_load_preset(preset, &sc), 0);
    scn_set_ok(&sc, "noise", "0 0 0");
    scn_set_ok(&sc, "lsb", "0");
    scn_set_ok(&sc, "range", "0");
    scn_set_ok(&sc, "outlier_rate", "0");
    scn_set_ok(&sc, "missing_rate", "0");
    hs_truth_t tr;
    scn_write_ok(&sc, "scn_cons.csv", "scn_cons.json", &tr);
    truth_model_t m;
    double floor_nT;
    read_truth("scn_cons.json", &m, &floor_nT);
    assert_int_equal(m.lag, sc.lag);
    assert_true(floor_nT < 1e-3);
    scn_row_t *rows = NULL;
    const long n = scn_read_log("scn_cons.csv", &rows);
    assert_int_equal(n, (long)tr.samples);
    double max_rel = 0.0, max_wrong = 0.0, max_href = 0.0;
    int checked = 0;
    for (long k = 1; k < n; k += 97) {
        const scn_row_t *r = &rows[k];
        const double *u_eff = m.lag ? rows[k - 1].u : r->u;
        const double *u_wrong = m.lag ? r->u : rows[k - 1].u;
        max_rel = fmax(max_rel, fabs(cal_norm(&m, m.bias, r->b, u_eff) - r->href) / r->href);
        max_wrong = fmax(max_wrong, fabs(cal_norm(&m, m.bias, r->b, u_wrong) - r->href) / r->href);
        /* reference from position and time */
        double unix_s;
        assert_int_equal(hs_parse_utc(r->utc, &unix_s), 0);
        assert_true(fabs(unix_s - (sc.epoch_unix_s + r->t)) < 1e-3);
        int yy, mo, dd, hh, mi;
        double ss, year;
        assert_int_equal(sscanf(r->utc, "%d-%d-%dT%d:%d:%lfZ", &yy, &mo, &dd, &hh, &mi, &ss), 6);
        assert_int_equal(magcal_igrf_decimal_year(yy, mo, dd, hh, mi, ss, &year), 0);
        magcal_igrf_field_t f;
        assert_int_equal(magcal_igrf_geodetic(year, r->lat, r->lon, r->alt, 13, &f), 0);
        max_href = fmax(max_href, fabs(f.f_nT - r->href));
        ++checked;
    }
    print_message("%s: %d samples checked: |cal| vs href %.2e rel (wrong lag %.2e); href recomputed to %.2e nT\n",
                  preset, checked, max_rel, max_wrong, max_href);
    assert_true(checked > 50);
    assert_true(max_rel < REL_TOL);
    assert_true(max_href < 0.01);
    int k_zero = 1;
    for (int i = 0; i < 9; ++i) {
        k_zero = k_zero && (&m.K[0][0])[i] == 0.0;
    }
    if (!k_zero && sc.mode != HS_MODE_TUMBLE) {
        assert_true(max_wrong > 100.0 * REL_TOL);
    }
    free(rows);
}

static void test_consistency_bdot(void **state)
{
    (void)state;
    check_consistency("bdot");
}

static void test_consistency_pwm_lag1(void **state)
{
    (void)state;
    check_consistency("pwm_lag1");
}

static void test_consistency_tumble(void **state)
{
    (void)state;
    check_consistency("tumble");
}

/* Faults preset: the bias step is in the truth and in the data; missing and
 * outlier counts follow their rates; outliers stand out of the floor (in RMS:
 * one perpendicular to the field hardly changes the magnitude). */
typedef struct {
    const hs_scenario_t *sc;
    double max_clean;
    double sum_outlier2;
    long n_outlier;
    double max_step_err;
    long missing_rows_with_nan;
} fault_ctx_t;

static int fault_cb(const hs_sample_t *s, void *vctx)
{
    fault_ctx_t *c = vctx;
    const double *b0 = c->sc->bias_nT;
    const double *st = c->sc->bias_step[0];
    for (int i = 0; i < 3; ++i) {
        const double expect = b0[i] + (s->t_s >= st[0] ? st[1 + i] : 0.0);
        c->max_step_err = fmax(c->max_step_err, fabs(s->bias_nT[i] - expect));
    }
    if (s->missing) {
        c->missing_rows_with_nan += isnan(s->b_nT[0]) && isnan(s->floor_nT);
    } else if (s->outlier) {
        c->sum_outlier2 += s->floor_nT * s->floor_nT;
        c->n_outlier++;
    } else {
        c->max_clean = fmax(c->max_clean, fabs(s->floor_nT));
    }
    return 0;
}

static void test_faults(void **state)
{
    (void)state;
    hs_scenario_t sc;
    assert_int_equal(scn_load_preset("faults", &sc), 0);
    assert_int_equal(sc.n_bias_steps, 1);
    scn_set_ok(&sc, "noise", "0 0 0");
    scn_set_ok(&sc, "lsb", "0");
    fault_ctx_t c = {&sc, 0.0, 0.0, 0, 0.0, 0};
    hs_truth_t tr;
    char err[256];
    assert_int_equal(hs_scenario_run(&sc, fault_cb, &c, &tr, err, sizeof err), 0);
    const double n = (double)tr.samples;
    /* binomial counts within 4 sigma of their means */
    assert_true(fabs((double)tr.missing - n * sc.missing_rate) < 4.0 * sqrt(n * sc.missing_rate));
    assert_true(fabs((double)tr.outliers - n * sc.outlier_rate) < 4.0 * sqrt(n * sc.outlier_rate));
    assert_true(tr.missing > 0 && tr.outliers > 0);
    assert_int_equal(c.missing_rows_with_nan, (long)tr.missing);
    assert_true(c.max_step_err < 1e-9);
    assert_true(c.max_clean < 1e-6);
    /* an outlier in a random direction moves |B| by outlier_size cos(angle)
     * to first order: RMS outlier_size / sqrt(3) */
    assert_true(sqrt(c.sum_outlier2 / (double)c.n_outlier) > 0.3 * sc.outlier_nT);
    for (int i = 0; i < 3; ++i) {
        assert_true(fabs(tr.bias_final_nT[i] - (sc.bias_nT[i] + sc.bias_step[0][1 + i])) < 1e-9);
    }
    /* the truth file lists the step and the final bias */
    scn_write_ok(&sc, NULL, "scn_faults.json", NULL);
    char *json = scn_slurp("scn_faults.json", NULL);
    assert_non_null(json);
    double v[4];
    assert_int_equal(scn_json_numbers(json, "bias_steps", v, 4), 4);
    for (int i = 0; i < 4; ++i) {
        assert_true(fabs(v[i] - sc.bias_step[0][i]) < 1e-6);
    }
    assert_int_equal(scn_json_numbers(json, "bias_final_nT", v, 3), 3);
    for (int i = 0; i < 3; ++i) {
        assert_true(fabs(v[i] - tr.bias_final_nT[i]) < 1e-6);
    }
    free(json);
    /* missing samples are empty fields in the log */
    scn_set_ok(&sc, "duration", "2000");
    scn_write_ok(&sc, "scn_faults.csv", NULL, &tr);
    scn_row_t *rows = NULL;
    const long nr = scn_read_log("scn_faults.csv", &rows);
    assert_int_equal(nr, 2000);
    long miss = 0;
    for (long k = 0; k < nr; ++k) {
        miss += rows[k].missing;
    }
    assert_int_equal(miss, (long)tr.missing);
    free(rows);
}

/* drift: the bias moves at the stated rate from t0 */
static int drift_cb(const hs_sample_t *s, void *vctx)
{
    double *maxerr = vctx;
    const double dt = s->t_s > 1000.0 ? s->t_s - 1000.0 : 0.0;
    const double expect[3] = {100.0 + 36.0 * dt / 3600.0, -7.2 * dt / 3600.0, 0.0};
    for (int i = 0; i < 3; ++i) {
        *maxerr = fmax(*maxerr, fabs(s->bias_nT[i] - expect[i]));
    }
    return 0;
}

static void test_drift(void **state)
{
    (void)state;
    hs_scenario_t sc;
    hs_scenario_defaults(&sc);
    scn_set_ok(&sc, "duration", "3000");
    scn_set_ok(&sc, "bias", "100 0 0");
    scn_set_ok(&sc, "bias_drift", "1000 36 -7.2 0");
    double maxerr = 0.0;
    char err[256];
    assert_int_equal(hs_scenario_run(&sc, drift_cb, &maxerr, NULL, err, sizeof err), 0);
    assert_true(maxerr < 1e-9);
}

/* quantisation: every reading is a multiple of the LSB; saturation clips */
typedef struct {
    double lsb, range, max_frac, max_abs;
    long sat;
} q_ctx_t;

static int q_cb(const hs_sample_t *s, void *vctx)
{
    q_ctx_t *c = vctx;
    for (int i = 0; i < 3; ++i) {
        const double r = s->b_nT[i] / c->lsb;
        c->max_frac = fmax(c->max_frac, fabs(r - round(r)));
        c->max_abs = fmax(c->max_abs, fabs(s->b_nT[i]));
    }
    c->sat += s->saturated;
    return 0;
}

static void test_quantise_saturate(void **state)
{
    (void)state;
    hs_scenario_t sc;
    assert_int_equal(scn_load_preset("tumble", &sc), 0);
    scn_set_ok(&sc, "duration", "3000");
    scn_set_ok(&sc, "lsb", "13");
    scn_set_ok(&sc, "range", "30000");
    q_ctx_t c = {13.0, 30000.0, 0.0, 0.0, 0};
    hs_truth_t tr;
    char err[256];
    assert_int_equal(hs_scenario_run(&sc, q_cb, &c, &tr, err, sizeof err), 0);
    assert_true(c.max_frac < 1e-9);
    assert_true(c.max_abs <= 30000.0);
    assert_true(c.sat > 0);
    assert_int_equal(c.sat, (long)tr.saturated);
    assert_int_equal(tr.valid, tr.samples - tr.saturated);
}

/* The floor is the RMS of |M A H + eps| - |H|: with isotropic noise sigma
 * (and no quantisation) it is sigma within its sampling error; the truth
 * extras are coherent (|M A H| = |H|). */
typedef struct {
    double max_mag_err;
} floor_ctx_t;

static int floor_cb(const hs_sample_t *s, void *vctx)
{
    floor_ctx_t *c = vctx;
    c->max_mag_err = fmax(c->max_mag_err, fabs(sqrt(hs_dot3(s->h_sensor_nT, s->h_sensor_nT)) - s->href_nT));
    c->max_mag_err = fmax(c->max_mag_err, fabs(sqrt(hs_dot3(s->h_inertial_nT, s->h_inertial_nT)) - s->href_nT));
    return 0;
}

static void test_noise_floor(void **state)
{
    (void)state;
    hs_scenario_t sc;
    assert_int_equal(scn_load_preset("pwm_lag1", &sc), 0);
    scn_set_ok(&sc, "noise", "150 150 150");
    scn_set_ok(&sc, "lsb", "0");
    floor_ctx_t c = {0.0};
    hs_truth_t tr;
    char err[256];
    assert_int_equal(hs_scenario_run(&sc, floor_cb, &c, &tr, err, sizeof err), 0);
    const double tol = 4.0 * 150.0 / sqrt(2.0 * (double)tr.valid);
    print_message("floor %.2f nT for sigma 150 (tolerance %.2f)\n", tr.noise_floor_nT, tol);
    assert_true(fabs(tr.noise_floor_nT - 150.0) < tol + 0.5);
    /* without quantisation the two floor definitions agree */
    assert_true(fabs(tr.noise_floor_nT - tr.noise_floor_eps_nT) < 1e-6);
    assert_true(c.max_mag_err < 1e-6);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_determinism),      cmocka_unit_test(test_consistency_bdot),
        cmocka_unit_test(test_consistency_pwm_lag1), cmocka_unit_test(test_consistency_tumble),
        cmocka_unit_test(test_faults),           cmocka_unit_test(test_drift),
        cmocka_unit_test(test_quantise_saturate), cmocka_unit_test(test_noise_floor),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
