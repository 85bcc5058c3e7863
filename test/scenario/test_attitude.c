/* SPDX-License-Identifier: Apache-2.0 */
/* The attitude output (issue 15) against its truth: the quaternion
 * convention, the attitude error and its logged sigma, star-tracker
 * outages, the ECEF frame, the J2000 frame of the presets (that of the
 * flight's magcal_igrf_eci), and the misalignment in the sensor model. */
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
#include "magcal/magcal_igrf.h"

/* The true attitude of each sample, kept while the log is written. */
typedef struct {
    long n;
    double (*q_true)[4];
    double (*h_body)[3];
    double (*h_sensor)[3];
    double max_conv, max_mis, max_model;
    double max_j2000; /* |magcal_igrf_eci at the J2000 position - hx,hy,hz| (att_frame = j2000) */
    const hs_scenario_t *sc;
    double mis[3][3];
} att_ctx_t;

static int att_cb(const hs_sample_t *s, void *vctx)
{
    att_ctx_t *c = vctx;
    const long k = (long)s->index;
    memcpy(c->q_true[k], s->q_ref_body, sizeof c->q_true[k]);
    memcpy(c->h_body[k], s->h_body_nT, sizeof c->h_body[k]);
    memcpy(c->h_sensor[k], s->h_sensor_nT, sizeof c->h_sensor[k]);
    /* convention: v_body = R(q) v_ref */
    double r[3][3], hb[3];
    hs_quat_to_mat(s->q_ref_body, r);
    hs_mat3_mul_vec(r, s->h_ref_nT, hb);
    for (int i = 0; i < 3; ++i) {
        c->max_conv = fmax(c->max_conv, fabs(hb[i] - s->h_body_nT[i]));
    }
    /* misalignment: h_sensor = M h_body, M from the truth angles */
    double hs[3];
    hs_mat3_mul_vec(c->mis, s->h_body_nT, hs);
    for (int i = 0; i < 3; ++i) {
        c->max_mis = fmax(c->max_mis, fabs(hs[i] - s->h_sensor_nT[i]));
    }
    /* the sensor model with the misalignment: (I + D) B - b - K u = M R(q) H */
    double ipd[3][3], cal[3], ku[3];
    hs_sym3_from6(c->sc->D, ipd);
    for (int i = 0; i < 3; ++i) {
        ipd[i][i] += 1.0;
    }
    hs_mat3_mul_vec(ipd, s->b_nT, cal);
    hs_mat3_mul_vec(c->sc->K_nT, s->u_eff, ku);
    for (int i = 0; i < 3; ++i) {
        c->max_model = fmax(c->max_model, fabs(cal[i] - s->bias_nT[i] - ku[i] - hs[i]));
    }
    /* J2000 (att_frame = j2000): hx,hy,hz is what the flight's
     * magcal_igrf_eci gives at the J2000 position of the sample */
    if (c->sc->att_frame == HS_ATT_J2000 && k % 97 == 0) {
        const int64_t us = (int64_t)llround((c->sc->epoch_unix_s + s->t_s) * 1e6);
        magcal_real_t rot[3][3], pos_j[3];
        assert_int_equal(magcal_igrf_eci_to_ecef(us, rot), MAGCAL_IGRF_OK);
        for (int i = 0; i < 3; ++i) {
            pos_j[i] = rot[0][i] * s->r_ecef_km[0] + rot[1][i] * s->r_ecef_km[1] + rot[2][i] * s->r_ecef_km[2];
        }
        magcal_igrf_eci_field_t f;
        assert_int_equal(magcal_igrf_eci(us, pos_j, c->sc->igrf_degree, &f), MAGCAL_IGRF_OK);
        for (int i = 0; i < 3; ++i) {
            c->max_j2000 = fmax(c->max_j2000, fabs((double)f.eci_nT[i] - s->h_ref_nT[i]));
        }
    }
    c->n++;
    return 0;
}

typedef struct {
    long with_att, n;
    double sum_z2[3], sum_z[3];
    double max_sigma_err;
    long outage_wrong;
} err_stats_t;

/* From the log: theta = 2 vec(q_log q_true^-1), normalised by the sigma
 * the log gives (divided by the factor), per body axis. */
static void error_stats(const scn_table_t *t, const att_ctx_t *c, const hs_scenario_t *sc, err_stats_t *st)
{
    memset(st, 0, sizeof *st);
    const int qw = scn_col(t, "qw"), sig = scn_col(t, "att_sigma_deg"), tc = scn_col(t, "t");
    assert_true(qw > 0 && sig == qw + 4);
    const double period = 2.0 * HS_PI / sqrt(398600.4418 / pow(6378.137 + sc->alt_km, 3.0));
    for (long k = 0; k < t->nrows; ++k) {
        const double tk = scn_at(t, k, tc);
        const int in_outage = sc->att_outage_s[0] > 0.0 && tk >= sc->att_outage_s[2]
                              && fmod(tk - sc->att_outage_s[2], sc->att_outage_s[0]) < sc->att_outage_s[1];
        const int empty = isnan(scn_at(t, k, qw));
        st->outage_wrong += in_outage != empty;
        st->n++;
        if (empty) {
            for (int i = 1; i < 5; ++i) {
                assert_true(isnan(scn_at(t, k, qw + i)));
            }
            continue;
        }
        st->with_att++;
        const double ql[4] = {scn_at(t, k, qw), scn_at(t, k, qw + 1), scn_at(t, k, qw + 2), scn_at(t, k, qw + 3)};
        const double *qt = c->q_true[k];
        const double qinv[4] = {qt[0], -qt[1], -qt[2], -qt[3]};
        double qe[4];
        hs_quat_mul(ql, qinv, qe);
        const double sgn = qe[0] < 0.0 ? -1.0 : 1.0;
        /* the sigma the generator used: constant or swinging once per orbit */
        double sigma = sc->att_sigma_deg[0];
        if (sc->att_sigma_max_deg > 0.0) {
            sigma += (sc->att_sigma_max_deg - sigma) * (0.5 - 0.5 * cos(2.0 * HS_PI * tk / period));
        }
        st->max_sigma_err = fmax(st->max_sigma_err, fabs(scn_at(t, k, sig) - sc->att_sigma_factor * sigma));
        for (int i = 0; i < 3; ++i) {
            const double z = 2.0 * sgn * qe[1 + i] / (scn_at(t, k, sig) / sc->att_sigma_factor * HS_DEG);
            st->sum_z[i] += z;
            st->sum_z2[i] += z * z;
        }
    }
}

static void run_attitude(const char *preset, const char *const *sets, int n_sets, att_ctx_t *c, scn_table_t *t,
                         hs_scenario_t *sc, hs_truth_t *tr)
{
    assert_int_equal(scn_load_preset(preset, sc), 0);
    for (int j = 0; j < n_sets; j += 2) {
        scn_set_ok(sc, sets[j], sets[j + 1]);
    }
    memset(c, 0, sizeof *c);
    c->sc = sc;
    hs_scenario_misalignment(sc, c->mis);
    const size_t n = (size_t)ceil(sc->duration_s * sc->rate_hz);
    c->q_true = malloc(n * sizeof *c->q_true);
    c->h_body = malloc(n * sizeof *c->h_body);
    c->h_sensor = malloc(n * sizeof *c->h_sensor);
    assert_true(c->q_true != NULL && c->h_body != NULL && c->h_sensor != NULL);
    char err[256];
    assert_int_equal(hs_scenario_run(sc, att_cb, c, tr, err, sizeof err), 0);
    scn_write_ok(sc, "scn_att.csv", "scn_att.json", NULL);
    assert_int_equal(scn_read_table("scn_att.csv", t), (long)tr->samples);
}

static void free_ctx(att_ctx_t *c)
{
    free(c->q_true);
    free(c->h_body);
    free(c->h_sensor);
}

/* attitude preset: convention, misalignment (2 deg), error 0.01-0.05 deg
 * with unit variance once divided by the logged sigma, columns in order */
static void test_attitude_preset(void **state)
{
    (void)state;
    hs_scenario_t sc;
    att_ctx_t c;
    scn_table_t t;
    hs_truth_t tr;
    run_attitude("attitude", NULL, 0, &c, &t, &sc, &tr);
    print_message("attitude: convention %.1e nT, misalignment %.1e nT, sensor model %.1e nT (noise included: "
                  "checked below without)\n", c.max_conv, c.max_mis, c.max_model);
    assert_true(c.max_conv < 1e-6);
    assert_true(c.max_mis < 1e-9);
    print_message("attitude: frame %s, hx,hy,hz against magcal_igrf_eci %.1e nT\n", hs_att_frame_name(sc.att_frame),
                  c.max_j2000);
    assert_int_equal(sc.att_frame, HS_ATT_J2000);
    assert_true(c.max_j2000 < 1e-6);
    assert_true(fabs(hs_norm3(sc.misalign_deg) - 2.0) < 0.05);
    static const char *const cols[] = {"t",  "bx", "by", "bz", "ux", "uy", "uz", "href", "lat", "lon", "alt", "utc",
                                       "qw", "qx", "qy", "qz", "att_sigma_deg", "hx", "hy", "hz"};
    assert_int_equal(t.ncols, 20);
    for (int i = 0; i < 20; ++i) {
        assert_string_equal(t.names[i], cols[i]);
    }
    err_stats_t st;
    error_stats(&t, &c, &sc, &st);
    const double tol = 4.0 * sqrt(2.0 / (double)st.with_att);
    print_message("attitude: %ld samples with attitude, z variance per axis %.3f %.3f %.3f (tolerance %.3f), "
                  "sigma column error %.1e deg\n", st.with_att, st.sum_z2[0] / (double)st.with_att,
                  st.sum_z2[1] / (double)st.with_att, st.sum_z2[2] / (double)st.with_att, tol, st.max_sigma_err);
    assert_int_equal(st.with_att, (long)tr.samples);
    assert_int_equal(st.outage_wrong, 0);
    assert_true(st.max_sigma_err < 1e-6);
    for (int i = 0; i < 3; ++i) {
        assert_true(fabs(st.sum_z2[i] / (double)st.with_att - 1.0) < tol);
        assert_true(fabs(st.sum_z[i] / (double)st.with_att) < 4.0 / sqrt((double)st.with_att));
    }
    /* hx,hy,hz is the inertial field of the truth: R(q_true) h = h_body */
    const int hx = scn_col(&t, "hx");
    double max_h = 0.0;
    for (long k = 0; k < t.nrows; k += 37) {
        double r[3][3], hb[3];
        const double h[3] = {scn_at(&t, k, hx), scn_at(&t, k, hx + 1), scn_at(&t, k, hx + 2)};
        hs_quat_to_mat(c.q_true[k], r);
        hs_mat3_mul_vec(r, h, hb);
        for (int i = 0; i < 3; ++i) {
            max_h = fmax(max_h, fabs(hb[i] - c.h_body[k][i]));
        }
        assert_true(fabs(hs_norm3(h) - scn_at(&t, k, 7)) < 1e-3);
    }
    assert_true(max_h < 0.01);
    /* truth: frame, sigma and the misalignment */
    char *json = scn_slurp("scn_att.json", NULL);
    assert_non_null(json);
    const char *a = strstr(json, "\"attitude_output\": {\"frame\": \"j2000\"");
    assert_non_null(a);
    double v[3] = {0.0, 0.0, 0.0};
    assert_int_equal(scn_json_numbers(a, "sigma_max_deg", v, 1), 1);
    assert_true(v[0] == 0.05);
    assert_int_equal(scn_json_numbers(json, "misalignment_deg", v, 3), 3);
    assert_true(v[0] == sc.misalign_deg[0] && v[1] == sc.misalign_deg[1] && v[2] == sc.misalign_deg[2]);
    free(json);
    scn_table_free(&t);
    free_ctx(&c);

    /* without noise the sensor model with M holds exactly */
    static const char *const exact[] = {"noise", "0 0 0", "lsb", "0", "range", "0", "duration", "2000"};
    run_attitude("attitude", exact, 8, &c, &t, &sc, &tr);
    assert_true(c.max_model < 1e-6);
    scn_table_free(&t);
    free_ctx(&c);
}

/* attitude_outage: empty attitude for 20 min every 40 min from 1,200 s;
 * understated sigma (factor 0.2) and per-axis sigma columns; ECEF frame. */
static void test_outages_and_variants(void **state)
{
    (void)state;
    hs_scenario_t sc;
    att_ctx_t c;
    scn_table_t t;
    hs_truth_t tr;
    run_attitude("attitude_outage", NULL, 0, &c, &t, &sc, &tr);
    err_stats_t st;
    error_stats(&t, &c, &sc, &st);
    print_message("attitude_outage: %ld of %ld samples with attitude\n", st.with_att, st.n);
    assert_int_equal(st.outage_wrong, 0);
    assert_true(fabs((double)st.with_att - 0.5 * (double)st.n) < 0.06 * (double)st.n);
    assert_int_equal(st.with_att, (long)tr.att_samples);
    /* the first 1,200 s have the attitude, the next 1,200 s not */
    assert_true(isfinite(scn_at(&t, 1199, scn_col(&t, "qw"))));
    assert_true(isnan(scn_at(&t, 1200, scn_col(&t, "qw"))));
    assert_true(isnan(scn_at(&t, 2399, scn_col(&t, "qw"))));
    assert_true(isfinite(scn_at(&t, 2400, scn_col(&t, "qw"))));
    assert_true(isfinite(scn_at(&t, 1500, scn_col(&t, "hx"))));
    scn_table_free(&t);
    free_ctx(&c);

    /* understated sigma: the column is 0.2 x the true sigma */
    static const char *const under[] = {"att_sigma_factor", "0.2", "duration", "3000"};
    run_attitude("attitude", under, 4, &c, &t, &sc, &tr);
    error_stats(&t, &c, &sc, &st);
    assert_true(st.max_sigma_err < 1e-6);
    for (int i = 0; i < 3; ++i) {
        assert_true(fabs(st.sum_z2[i] / (double)st.with_att - 1.0) < 4.0 * sqrt(2.0 / (double)st.with_att));
    }
    scn_table_free(&t);
    free_ctx(&c);

    /* per-axis sigma: three more columns; ECEF: R(q) h_ecef = h_body */
    static const char *const axes[] = {"att_error", "0.01 0.02 0.04", "att_error_max", "0", "att_frame", "ecef",
                                       "duration", "3000"};
    run_attitude("attitude", axes, 8, &c, &t, &sc, &tr);
    assert_int_equal(t.ncols, 23);
    const int sx = scn_col(&t, "att_sigma_x_deg");
    assert_true(sx == scn_col(&t, "att_sigma_deg") + 1);
    assert_string_equal(t.names[sx + 1], "att_sigma_y_deg");
    assert_string_equal(t.names[sx + 2], "att_sigma_z_deg");
    assert_true(scn_at(&t, 10, sx) == 0.01 && scn_at(&t, 10, sx + 2) == 0.04);
    assert_true(scn_at(&t, 10, scn_col(&t, "att_sigma_deg")) == 0.04);
    assert_true(c.max_conv < 1e-6);
    /* per-axis errors: normalised by their own sigma */
    const int qw = scn_col(&t, "qw");
    double z2[3] = {0, 0, 0};
    for (long k = 0; k < t.nrows; ++k) {
        const double ql[4] = {scn_at(&t, k, qw), scn_at(&t, k, qw + 1), scn_at(&t, k, qw + 2), scn_at(&t, k, qw + 3)};
        const double qinv[4] = {c.q_true[k][0], -c.q_true[k][1], -c.q_true[k][2], -c.q_true[k][3]};
        double qe[4];
        hs_quat_mul(ql, qinv, qe);
        for (int i = 0; i < 3; ++i) {
            const double z = 2.0 * qe[1 + i] / (scn_at(&t, k, sx + i) * HS_DEG);
            z2[i] += z * z;
        }
    }
    for (int i = 0; i < 3; ++i) {
        assert_true(fabs(z2[i] / (double)t.nrows - 1.0) < 4.0 * sqrt(2.0 / (double)t.nrows));
    }
    scn_table_free(&t);
    free_ctx(&c);
}

/* the attitude and the temperature terms leave the other outputs alone:
 * the same seed gives the same raw readings with and without them */
static void test_streams_independent(void **state)
{
    (void)state;
    hs_scenario_t sc;
    assert_int_equal(scn_load_preset("attitude", &sc), 0);
    scn_set_ok(&sc, "duration", "1000");
    scn_write_ok(&sc, "scn_ind_a.csv", NULL, NULL);
    scn_set_ok(&sc, "att_error", "0.5");
    scn_set_ok(&sc, "att_error_max", "0");
    scn_set_ok(&sc, "att_outage", "100 50");
    scn_write_ok(&sc, "scn_ind_b.csv", NULL, NULL);
    scn_table_t a, b;
    assert_int_equal(scn_read_table("scn_ind_a.csv", &a), 1000);
    assert_int_equal(scn_read_table("scn_ind_b.csv", &b), 1000);
    for (long k = 0; k < 1000; ++k) {
        for (int col = 0; col < 11; ++col) {
            assert_true(scn_at(&a, k, col) == scn_at(&b, k, col));
        }
    }
    scn_table_free(&a);
    scn_table_free(&b);
}

static void test_errors(void **state)
{
    (void)state;
    hs_scenario_t sc;
    char err[256];
    hs_scenario_defaults(&sc);
    scn_set_ok(&sc, "att_error", "0.1");
    assert_int_equal(hs_scenario_validate(&sc, err, sizeof err), -1);
    assert_non_null(strstr(err, "att_frame"));
    scn_set_ok(&sc, "att_frame", "eci");
    assert_int_equal(hs_scenario_validate(&sc, err, sizeof err), 0);
    scn_set_ok(&sc, "att_error", "0.1 0.2 0.3");
    scn_set_ok(&sc, "att_error_max", "0.5");
    assert_int_equal(hs_scenario_validate(&sc, err, sizeof err), -1);
    assert_non_null(strstr(err, "isotropic"));
    assert_int_equal(hs_scenario_set(&sc, "att_error", "0.1 0.2", err, sizeof err), -1);
    assert_int_equal(hs_scenario_set(&sc, "att_outage", "100 200", err, sizeof err), -1);
    assert_int_equal(hs_scenario_set(&sc, "att_outage", "100", err, sizeof err), -1);
    assert_int_equal(hs_scenario_set(&sc, "att_frame", "lvlh", err, sizeof err), -1);
    assert_non_null(strstr(err, "none, eci, ecef, j2000"));
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_attitude_preset),     cmocka_unit_test(test_outages_and_variants),
        cmocka_unit_test(test_streams_independent), cmocka_unit_test(test_errors),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
