/* SPDX-License-Identifier: Apache-2.0 */
#define _POSIX_C_SOURCE 200809L
/* The replay's attitude columns (issue 15), on hand-written logs and on the
 * generator's attitude presets (fixed seeds):
 *   - the option --attitude auto|off and its errors (exit 2);
 *   - the reader: qw,qx,qy,qz, att_sigma_deg or att_sigma_x/y/z_deg (deg ->
 *     rad), hx,hy,hz found by name or --map; a row with an empty or nan cell
 *     has no attitude; text is a bad line, a negative sigma or a component
 *     beyond its limit absurd; an incomplete set of columns (three of q, no
 *     sigma, no hx,hy,hz) or a --map to a missing column is exit 3, unless
 *     --attitude off, which reads none of them;
 *   - attitude.scn: every row carries the generator's attitude (unit q, the
 *     sigma of the log in rad, |h| = href); attitude_outage.scn: the rows
 *     of the outages carry none;
 *   - a magnitude log's summary.json names no attitude column;
 *   - a log without hx,hy,hz: H is IGRF-14 at the row's position and time
 *     in the --attitude-frame (j2000, ecef); the generator's log with its
 *     hx,hy,hz deleted replays to the result of the log with them. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>

#include "magcal/magcal_igrf.h"
#include "replay/hs_replay.h"
#include "rt_util.h"

#define RAD_PER_DEG (3.14159265358979323846 / 180.0)

static const char *g_dir;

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

/* Read path with the options; the diagnostics into diag. */
static hs_log_status_t read_log(const char *path, const hs_log_options_t *opt, hs_log_t *log, char *diag, size_t size)
{
    diag[0] = '\0';
    FILE *d = fmemopen(diag, size, "w");
    assert_non_null(d);
    const hs_log_status_t st = hs_log_read(path, opt, log, d);
    fclose(d);
    return st;
}

static int row_has_attitude(const hs_log_row_t *r)
{
    return !isnan(r->q_att[0]);
}

static void test_option(void **state)
{
    (void)state;
    hs_replay_opts_t o;
    char err[512];
    const char *none[] = {NULL};
    assert_int_equal(parse(none, &o, err, sizeof err), 0);
    assert_int_equal(o.log.attitude, 1);
    hs_replay_opts_free(&o);
    const char *off[] = {"--attitude", "off", "--map", "qw=Q0,att_sigma_deg=S,hx=H1", NULL};
    assert_int_equal(parse(off, &o, err, sizeof err), 0);
    assert_int_equal(o.log.attitude, 0);
    assert_string_equal(o.log.names[HS_COL_QW], "Q0");
    assert_string_equal(o.log.names[HS_COL_ATT_SIGMA], "S");
    assert_string_equal(o.log.names[HS_COL_HX], "H1");
    hs_replay_opts_free(&o);
    const char *on[] = {"--attitude", "off", "--attitude", "auto", NULL};
    assert_int_equal(parse(on, &o, err, sizeof err), 0);
    assert_int_equal(o.log.attitude, 1);
    hs_replay_opts_free(&o);
    const char *const bad[][3] = {{"--attitude", "on", NULL}, {"--attitude", "", NULL}, {"--attitude", NULL, NULL}};
    for (size_t k = 0; k < sizeof bad / sizeof bad[0]; ++k) {
        assert_int_equal(parse(bad[k], &o, err, sizeof err), HS_EXIT_USAGE);
        assert_non_null(strstr(err, "--attitude"));
        hs_replay_opts_free(&o);
    }
    /* --help names the option (the Python package finds its options there) */
    char help[32768];
    FILE *h = fmemopen(help, sizeof help, "w");
    assert_non_null(h);
    hs_replay_print_help(h);
    fclose(h);
    assert_non_null(strstr(help, "--attitude auto|off"));
}

static void test_reader_columns(void **state)
{
    (void)state;
    const char *path = rt_path(g_dir, "att.csv");
    /* per-axis sigma preferred over att_sigma_deg; q as logged (not normalised) */
    assert_int_equal(rt_write_file(path, "t,bx,by,bz,href,Q0,qx,qy,qz,att_sigma_deg,att_sigma_x_deg,"
                                         "att_sigma_y_deg,att_sigma_z_deg,hx,hy,hz\n"
                                         "0,20000,0,0,20000,1,0,0,0,0.5,0.01,0.02,0.03,20000,0,0\n"
                                         "1,20000,0,0,20000,,,,,,,,,20000,0,0\n"
                                         "2,20000,0,0,20000,0.6,0.8,0,0,0.5,0.01,0.02,nan,0,20000,0\n"
                                         "3,20000,0,0,20000,0.6,0.8,0,0,0.5,0.01,-0.02,0.03,0,20000,0\n"
                                         "4,20000,0,0,20000,0.6,0.8,0,0,0.5,0.01,0.02,0.03,0,north,0\n"
                                         "5,20000,0,0,20000,20,0,0,0,0.5,0.01,0.02,0.03,0,20000,0\n"
                                         "6,20000,0,0,20000,0.6,0,0.8,0,0.5,0.04,0.05,0.06,0,0,-20000\n"),
                     0);
    hs_log_options_t opt;
    hs_log_options_default(&opt);
    opt.names[HS_COL_QW] = "Q0";
    hs_log_t log;
    char diag[4096];
    assert_int_equal(read_log(path, &opt, &log, diag, sizeof diag), HS_LOG_OK);
    assert_int_equal(log.n, 4); /* text in hy, a negative sigma, |qw| = 20: skipped */
    assert_int_equal(log.bad[HS_BAD_NUMBER], 1);
    assert_int_equal(log.bad[HS_BAD_ABSURD], 2);
    assert_non_null(strstr(diag, "'hy': 'north' is not a number"));
    assert_non_null(strstr(diag, "'att_sigma_y_deg': absurd value -0.02"));
    assert_true(log.have_att && log.att_columns && log.att_per_axis);
    assert_int_equal(log.att_rows, 2);
    const hs_log_row_t *r = &log.rows[0];
    assert_true(row_has_attitude(r) && r->q_att[0] == 1.0 && r->q_att[1] == 0.0);
    assert_true(fabs(r->att_sigma_rad[0] - 0.01 * RAD_PER_DEG) < 1e-15);
    assert_true(fabs(r->att_sigma_rad[2] - 0.03 * RAD_PER_DEG) < 1e-15);
    assert_true(r->h_vec_nT[0] == 20000.0);
    assert_false(row_has_attitude(&log.rows[1])); /* empty cells: a magnitude sample */
    assert_true(isnan(log.rows[1].h_vec_nT[0]) && isnan(log.rows[1].att_sigma_rad[0]));
    assert_false(row_has_attitude(&log.rows[2])); /* one nan sigma */
    r = &log.rows[3];
    assert_true(row_has_attitude(r) && r->q_att[2] == 0.8 && r->h_vec_nT[2] == -20000.0);
    assert_true(fabs(r->att_sigma_rad[1] - 0.05 * RAD_PER_DEG) < 1e-15);
    hs_log_free(&log);
    /* --attitude off: nothing read, no row has an attitude */
    opt.attitude = 0;
    assert_int_equal(read_log(path, &opt, &log, diag, sizeof diag), HS_LOG_OK);
    assert_int_equal(log.n, 7);
    assert_true(!log.have_att && log.att_columns);
    assert_int_equal(log.att_rows, 0);
    for (size_t k = 0; k < log.n; ++k) {
        assert_false(row_has_attitude(&log.rows[k]));
    }
    hs_log_free(&log);
    /* without the per-axis columns the isotropic one serves all three axes */
    const char *iso = rt_path(g_dir, "att_iso.csv");
    assert_int_equal(rt_write_file(iso, "t,bx,by,bz,href,qw,qx,qy,qz,att_sigma_deg,hx,hy,hz\n"
                                        "0,20000,0,0,20000,1,0,0,0,0.02,20000,0,0\n"),
                     0);
    hs_log_options_default(&opt);
    assert_int_equal(read_log(iso, &opt, &log, diag, sizeof diag), HS_LOG_OK);
    assert_true(log.have_att && !log.att_per_axis);
    for (int i = 0; i < 3; ++i) {
        assert_true(fabs(log.rows[0].att_sigma_rad[i] - 0.02 * RAD_PER_DEG) < 1e-15);
    }
    hs_log_free(&log);
}

/* An incomplete set of attitude columns is exit 3 before any work, unless --attitude off. */
static void test_column_errors(void **state)
{
    (void)state;
    static const struct {
        const char *header;
        const char *message;
    } cases[] = {
        {"t,bx,by,bz,href,qw,qx,qy,att_sigma_deg,hx,hy,hz", "'qz' not in the header (the attitude quaternion"},
        {"t,bx,by,bz,href,qw,qx,qy,qz,hx,hy,hz", "'att_sigma_deg' not in the header (an attitude needs its one sigma"},
        {"t,bx,by,bz,href,qw,qx,qy,qz,att_sigma_x_deg,att_sigma_y_deg,hx,hy,hz", "'att_sigma_deg' not in the header"},
        {"t,bx,by,bz,href,qw,qx,qy,qz,att_sigma_deg,hx,hy", "'hz' not in the header (an attitude needs the reference"},
        /* no hx,hy,hz and no position (or no time) to compute H from */
        {"t,bx,by,bz,href,qw,qx,qy,qz,att_sigma_deg",
         "'hx' not in the header (an attitude needs the reference field vector hx,hy,hz in its frame, or a position "
         "with a time"},
        {"t,bx,by,bz,href,lat,lon,alt,qw,qx,qy,qz,att_sigma_deg", "or a position with a time to compute it from"},
    };
    hs_log_options_t opt;
    hs_log_t log;
    char diag[4096], text[1024];
    for (size_t k = 0; k < sizeof cases / sizeof cases[0]; ++k) {
        const char *path = rt_path(g_dir, "bad_att.csv");
        snprintf(text, sizeof text, "%s\n", cases[k].header);
        assert_int_equal(rt_write_file(path, text), 0);
        hs_log_options_default(&opt);
        assert_int_equal(read_log(path, &opt, &log, diag, sizeof diag), HS_LOG_ERR_COLUMN);
        assert_non_null(strstr(diag, cases[k].message));
        hs_log_free(&log);
        opt.attitude = 0; /* the columns are not looked at */
        assert_int_equal(read_log(path, &opt, &log, diag, sizeof diag), HS_LOG_OK);
        assert_false(log.have_att);
        hs_log_free(&log);
    }
    /* a --map to a missing attitude column */
    const char *path = rt_path(g_dir, "plain.csv");
    assert_int_equal(rt_write_file(path, "t,bx,by,bz,href\n0,20000,0,0,20000\n"), 0);
    hs_log_options_default(&opt);
    opt.names[HS_COL_HY] = "H_north";
    assert_int_equal(read_log(path, &opt, &log, diag, sizeof diag), HS_LOG_ERR_COLUMN);
    assert_non_null(strstr(diag, "'H_north' (mapped from hy)"));
    hs_log_free(&log);
    /* the command: exit 3, nothing written; --attitude off runs */
    const char *bad = rt_path(g_dir, "bad_att_run.csv");
    FILE *f = fopen(bad, "w");
    assert_non_null(f);
    fprintf(f, "t,bx,by,bz,href,qw,qx,qy,qz,hx,hy,hz\n");
    for (int k = 0; k < 50; ++k) {
        fprintf(f, "%d,%d,%d,0,20000,1,0,0,0,20000,0,0\n", k, 20000 - k, k);
    }
    fclose(f);
    const char *dir = rt_path(g_dir, "bad_att_out");
    const char *argv[] = {"replay", bad, "--out", dir, "--no-plots", "--quiet", NULL};
    assert_int_equal(rt_run_replay_io(NULL, rt_path(g_dir, "bad_att_out.err"), argv), HS_EXIT_INPUT);
    assert_false(rt_file_exists(rt_path(dir, "summary.json")));
    const char *argv_off[] = {"replay", bad, "--out", dir, "--no-plots", "--quiet", "--attitude", "off", NULL};
    assert_int_equal(rt_run_replay_io(NULL, NULL, argv_off), HS_EXIT_OK);
    assert_true(rt_file_exists(rt_path(dir, "summary.json")));
}

/* A log without hx,hy,hz: H is IGRF-14 at the row's position and time, in
 * ECEF or J2000 (--attitude-frame); a row without a position has no
 * attitude (counted) when the reference is href, is a bad line when the
 * reference is IGRF-14 too. */
static void test_reader_igrf_vector(void **state)
{
    (void)state;
    const char *path = rt_path(g_dir, "att_noh.csv");
    assert_int_equal(rt_write_file(path, "utc,bx,by,bz,href,lat,lon,alt,qw,qx,qy,qz,att_sigma_deg\n"
                                         "2025-06-21T00:00:00Z,20000,0,0,40000,51.5,-1.25,500,1,0,0,0,0.02\n"
                                         "2025-06-21T00:00:01Z,20000,0,0,40000,,-1.3,500,1,0,0,0,0.02\n"
                                         "2025-06-21T00:00:02Z,20000,0,0,40000,-30,170,600,,,,,\n"
                                         "2025-06-21T06:00:03Z,20000,0,0,40000,-30,170,600,0.6,0.8,0,0,0.02\n"),
                     0);
    hs_log_options_t opt;
    hs_log_t log;
    char diag[4096];
    double h_ecef[2][3];
    static const struct {
        long row;
        double lat, lon, alt;
        const char *utc;
    } pos[] = {{0, 51.5, -1.25, 500.0, "2025-06-21T00:00:00Z"}, {3, -30.0, 170.0, 600.0, "2025-06-21T06:00:03Z"}};
    for (int frame = 0; frame < 2; ++frame) {
        hs_log_options_default(&opt);
        opt.att_frame = frame == 0 ? HS_ATT_FRAME_ECEF : HS_ATT_FRAME_J2000;
        assert_int_equal(read_log(path, &opt, &log, diag, sizeof diag), HS_LOG_OK);
        assert_true(log.have_att && log.att_h_from_igrf && log.att_h_frame == opt.att_frame);
        assert_int_equal(log.n, 4);
        assert_int_equal(log.att_rows, 2);
        assert_int_equal(log.att_no_ref, 1); /* row 1: no latitude; row 2 has no attitude anyway */
        assert_false(row_has_attitude(&log.rows[1]) || row_has_attitude(&log.rows[2]));
        for (int k = 0; k < 2; ++k) {
            const hs_log_row_t *r = &log.rows[pos[k].row];
            assert_true(row_has_attitude(r));
            double unix_s, year;
            assert_int_equal(hs_log_parse_utc(pos[k].utc, &unix_s, &year), 0);
            magcal_igrf_field_t f;
            assert_int_equal(magcal_igrf_geodetic(year, pos[k].lat, pos[k].lon, pos[k].alt, MAGCAL_IGRF_MAX_DEGREE, &f),
                             MAGCAL_IGRF_OK);
            double h[3];
            if (frame == 0) {
                memcpy(h, r->h_vec_nT, sizeof h); /* ECEF as it is */
                memcpy(h_ecef[k], h, sizeof h);
            } else {
                /* J2000: rotated back to ECEF by the flight's model, the same vector */
                magcal_real_t rot[3][3];
                assert_int_equal(magcal_igrf_eci_to_ecef((int64_t)llround(unix_s * 1e6), rot), MAGCAL_IGRF_OK);
                for (int i = 0; i < 3; ++i) {
                    h[i] = rot[i][0] * r->h_vec_nT[0] + rot[i][1] * r->h_vec_nT[1] + rot[i][2] * r->h_vec_nT[2];
                }
                /* a rotation of ECEF: not the ECEF vector itself */
                assert_true(fabs(r->h_vec_nT[0] - h_ecef[k][0]) > 100.0 || fabs(r->h_vec_nT[1] - h_ecef[k][1]) > 100.0);
            }
            for (int i = 0; i < 3; ++i) {
                assert_true(fabs(h[i] - f.ecef_nT[i]) < 1e-6);
            }
        }
        hs_log_free(&log);
    }
    /* with the reference from IGRF-14 too (no href): the row without a
     * latitude is a bad line, the others keep their H */
    const char *igrf = rt_path(g_dir, "att_noh_igrf.csv");
    assert_int_equal(rt_write_file(igrf, "utc,bx,by,bz,lat,lon,alt,qw,qx,qy,qz,att_sigma_deg\n"
                                         "2025-06-21T00:00:00Z,20000,0,0,51.5,-1.25,500,1,0,0,0,0.02\n"
                                         "2025-06-21T00:00:01Z,20000,0,0,,-1.3,500,1,0,0,0,0.02\n"
                                         "2025-06-21T06:00:03Z,20000,0,0,-30,170,600,0.6,0.8,0,0,0.02\n"),
                     0);
    hs_log_options_default(&opt);
    opt.att_frame = HS_ATT_FRAME_ECEF;
    assert_int_equal(read_log(igrf, &opt, &log, diag, sizeof diag), HS_LOG_OK);
    assert_int_equal(log.n, 2);
    assert_int_equal(log.bad[HS_BAD_NAN], 1);
    assert_int_equal(log.att_rows, 2);
    for (int k = 0; k < 2; ++k) {
        const hs_log_row_t *r = &log.rows[k];
        const double hn =
            sqrt(r->h_vec_nT[0] * r->h_vec_nT[0] + r->h_vec_nT[1] * r->h_vec_nT[1] + r->h_vec_nT[2] * r->h_vec_nT[2]);
        assert_true(fabs(hn - r->href_nT) < 1e-6);
        for (int i = 0; i < 3; ++i) {
            assert_true(fabs(r->h_vec_nT[i] - h_ecef[k][i]) < 1e-9);
        }
    }
    hs_log_free(&log);
    /* the option */
    hs_replay_opts_t o;
    char err[512];
    const char *ecef[] = {"--attitude-frame", "ecef", NULL};
    assert_int_equal(parse(ecef, &o, err, sizeof err), 0);
    assert_int_equal(o.log.att_frame, HS_ATT_FRAME_ECEF);
    hs_replay_opts_free(&o);
    const char *none[] = {NULL};
    assert_int_equal(parse(none, &o, err, sizeof err), 0);
    assert_int_equal(o.log.att_frame, HS_ATT_FRAME_J2000);
    hs_replay_opts_free(&o);
    const char *bad[] = {"--attitude-frame", "eci", NULL};
    assert_int_equal(parse(bad, &o, err, sizeof err), HS_EXIT_USAGE);
    assert_non_null(strstr(err, "--attitude-frame"));
    assert_non_null(strstr(err, "j2000 or ecef"));
    hs_replay_opts_free(&o);
}

/* The generator's attitude presets, as the reader sees them. */
static void test_presets(void **state)
{
    (void)state;
    const char *short_log[] = {"duration=3600", NULL};
    const char *log_path = generate("attitude", "att_short", short_log);
    hs_log_options_t opt;
    hs_log_options_default(&opt);
    hs_log_t log;
    char diag[4096];
    assert_int_equal(read_log(log_path, &opt, &log, diag, sizeof diag), HS_LOG_OK);
    assert_true(log.have_att && !log.att_per_axis);
    assert_int_equal(log.att_rows, log.n);
    assert_int_equal(log.n, 3600);
    double smin = 1.0, smax = 0.0;
    for (size_t k = 0; k < log.n; ++k) {
        const hs_log_row_t *r = &log.rows[k];
        const double qq = r->q_att[0] * r->q_att[0] + r->q_att[1] * r->q_att[1] + r->q_att[2] * r->q_att[2] +
                          r->q_att[3] * r->q_att[3];
        assert_true(fabs(qq - 1.0) < 1e-8);
        const double hn =
            sqrt(r->h_vec_nT[0] * r->h_vec_nT[0] + r->h_vec_nT[1] * r->h_vec_nT[1] + r->h_vec_nT[2] * r->h_vec_nT[2]);
        assert_true(fabs(hn - r->href_nT) < 0.01);
        smin = fmin(smin, r->att_sigma_rad[0]);
        smax = fmax(smax, r->att_sigma_rad[0]);
    }
    /* the preset's sigma swings between 0.01 and 0.05 deg once per orbit */
    assert_true(smin >= 0.0099 * RAD_PER_DEG && smax <= 0.0501 * RAD_PER_DEG && smax > 2.0 * smin);
    hs_log_free(&log);
    /* outages: 20 min without attitude every 40 min from 1,200 s */
    log_path = generate("attitude_outage", "att_outage_short", short_log);
    assert_int_equal(read_log(log_path, &opt, &log, diag, sizeof diag), HS_LOG_OK);
    assert_true(log.have_att);
    assert_int_equal(log.n, 3600);
    assert_int_equal(log.att_rows, 2400);
    for (size_t k = 0; k < log.n; ++k) {
        const double t = log.rows[k].t_s;
        const int outage = t >= 1200.0 && t < 2400.0;
        assert_int_equal(row_has_attitude(&log.rows[k]), !outage);
    }
    hs_log_free(&log);
}

/* A magnitude log's summary.json names none of the attitude columns (its
 * bytes are those of a replay without issue 15). */
static void test_magnitude_summary(void **state)
{
    (void)state;
    const char *short_log[] = {"duration=600", NULL};
    const char *log_path = generate("tumble", "tumble_short", short_log);
    const char *dir = rt_path(g_dir, "tumble_out");
    const char *argv[] = {"replay", log_path, "--out", dir, "--no-plots", "--quiet", NULL};
    assert_int_equal(rt_run_replay_io(NULL, NULL, argv), HS_EXIT_OK);
    char *json = rt_read_file(rt_path(dir, "summary.json"));
    assert_non_null(json);
    assert_null(strstr(json, "\"qw\""));
    assert_null(strstr(json, "att_sigma"));
    assert_null(strstr(json, "misalignment"));
    free(json);
}

/* ---- the attitude-aided replay (issue 15) --------------------------------- */

/* The aims (issue 15): the vector residual at the floor, the misalignment
 * within 3 of its sigmas and of its bound, the filter's sigma near the
 * bound of the data as generated (the truth's noise, an exact reference). */
#define AIM_VEC_FLOOR 1.05
#define AIM_Z 3.0
#define AIM_SIGMA_CRB_LO 0.7
#define AIM_SIGMA_CRB_HI 1.2

/* Replay log with --truth, --lag 0 and the extra options (NULL-terminated);
 * summary.json (to free) and the printed summary into *text (to free). */
static char *replay_truth(const char *log, const char *truth, const char *out, const char *const *extra, char **text)
{
    const char *argv[24] = {"replay", log, "--out", rt_path(g_dir, out), "--no-plots", "--lag", "0", "--truth", truth};
    int argc = 9;
    for (int i = 0; extra != NULL && extra[i] != NULL; ++i) {
        argv[argc++] = extra[i];
    }
    argv[argc] = NULL;
    char so[1024];
    snprintf(so, sizeof so, "%s.txt", rt_path(g_dir, out));
    assert_int_equal(rt_run_replay_io(so, NULL, argv), HS_EXIT_OK);
    if (text != NULL) {
        *text = rt_read_file(so);
    }
    char *json = rt_read_file(rt_path(rt_path(g_dir, out), "summary.json"));
    assert_non_null(json);
    return json;
}

/* Three numbers of key inside the "misalignment" object (sub-object sub
 * when not NULL). */
static void mis3(const char *json, const char *sub, const char *key, double out[3])
{
    const char *p = strstr(json, "\"misalignment\": {");
    assert_non_null(p);
    if (sub != NULL) {
        char at[64];
        snprintf(at, sizeof at, "\"%s\": {", sub);
        p = strstr(p, at);
        assert_non_null(p);
    }
    assert_int_equal(rt_json_numbers(strchr(p, '{'), key, out, 3), 3);
}

static const char *truth_path(const char *name)
{
    static char path[1024];
    char t[128];
    snprintf(t, sizeof t, "%s_truth.json", name);
    snprintf(path, sizeof path, "%s", rt_path(g_dir, t));
    return path;
}

/* The checks of one attitude-aided run against its truth. */
static void check_vector_run(const char *json, const char *label)
{
    double z[3], ang[3], sig[3], crbt[3], eot[3], vf[3];
    mis3(json, NULL, "error_sigmas", z);
    mis3(json, NULL, "angles_deg", ang);
    mis3(json, NULL, "sigma_deg", sig);
    mis3(json, NULL, "crb_truth_noise_sigma_deg", crbt);
    mis3(json, NULL, "error_over_crb_truth_noise", eot);
    mis3(json, "vector_residual", "final_over_floor", vf);
    printf("%s: misalignment (%.4f, %.4f, %.4f) deg, error/sigma (%+.2f, %+.2f, %+.2f), error/CRB (%+.2f, %+.2f, "
           "%+.2f), sigma/CRB (%.2f, %.2f, %.2f), vector residual / floor (%.3f, %.3f, %.3f)\n",
           label, ang[0], ang[1], ang[2], z[0], z[1], z[2], eot[0], eot[1], eot[2], sig[0] / crbt[0], sig[1] / crbt[1],
           sig[2] / crbt[2], vf[0], vf[1], vf[2]);
    for (int i = 0; i < 3; ++i) {
        assert_true(fabs(z[i]) < AIM_Z);
        assert_true(fabs(eot[i]) < AIM_Z);
        assert_true(sig[i] / crbt[i] > AIM_SIGMA_CRB_LO && sig[i] / crbt[i] < AIM_SIGMA_CRB_HI);
        assert_true(vf[i] < AIM_VEC_FLOOR && vf[i] > 1.0 / AIM_VEC_FLOOR);
    }
    assert_non_null(strstr(json, "\"determined\": true, \"filter_determined\": true"));
    /* every parameter within 3 sigma, the magnitude residual at its floor too */
    assert_true(rt_json_sub(json, "truth", "beyond_3_sigma") == 0.0);
    const double floor = rt_json_sub(json, "truth", "noise_floor_nT");
    assert_true(rt_json_sub(json, "residual_rms_nT", "final") < AIM_VEC_FLOOR * floor);
}

/* attitude.scn with three seeds (the preset's and two more). */
static void test_attitude_preset(void **state)
{
    (void)state;
    static const char *const seeds[] = {NULL, "1", "2"};
    for (size_t k = 0; k < sizeof seeds / sizeof seeds[0]; ++k) {
        char name[64], seed_set[32];
        snprintf(name, sizeof name, "att_seed%zu", k);
        const char *set[] = {NULL, NULL};
        const char *argv_seed = seeds[k];
        if (argv_seed != NULL) {
            snprintf(seed_set, sizeof seed_set, "seed=%s", argv_seed);
            set[0] = seed_set;
        }
        const char *log_path = generate("attitude", name, set);
        char *text = NULL;
        char *json = replay_truth(log_path, truth_path(name), name, NULL, &text);
        check_vector_run(json, name);
        double rows = rt_json_sub(json, "misalignment", "attitude_rows");
        assert_true(rows == 11400.0 && rt_json_sub(json, "misalignment", "vector_updates") == rows);
        assert_non_null(strstr(json, "\"warm_start_vector\": true"));
        /* the printed summary names the verdict; estimates.csv has the angles */
        assert_non_null(strstr(text, "misalignment: ("));
        assert_non_null(strstr(text, "deg in all: determined"));
        char *est = rt_read_file(rt_path(rt_path(g_dir, name), "estimates.csv"));
        assert_non_null(est);
        assert_non_null(strstr(est, ",m_x,m_y,m_z,sigma_m_x,sigma_m_y,sigma_m_z\n"));
        free(est);
        free(text);
        free(json);
    }
}

/* Print the numbers of key (a top-level array) of two summaries: equal. */
static void same_numbers(const char *a, const char *b, const char *key, int n)
{
    double x[32], y[32];
    assert_int_equal(rt_json_numbers(a, key, x, n), n);
    assert_int_equal(rt_json_numbers(b, key, y, n), n);
    for (int i = 0; i < n; ++i) {
        assert_true(x[i] == y[i]);
    }
}

/* --attitude off: the magnitude-only run, the same numbers as the log
 * without its attitude columns; its misalignment is not estimated. */
static void test_attitude_off(void **state)
{
    (void)state;
    const char *log_path = generate("attitude", "att_off", NULL);
    const char *off[] = {"--attitude", "off", NULL};
    char *text = NULL;
    char *json = replay_truth(log_path, truth_path("att_off"), "att_off_out", off, &text);
    assert_non_null(strstr(json, "\"misalignment\": {\"enabled\": false"));
    assert_non_null(strstr(text, "misalignment: not estimated (--attitude off"));
    /* the log without the attitude columns (the first 12 of the generator's) */
    char *csv = rt_read_file(log_path);
    assert_non_null(csv);
    const char *stripped = rt_path(g_dir, "att_stripped.csv");
    FILE *f = fopen(stripped, "w");
    assert_non_null(f);
    for (char *line = strtok(csv, "\n"); line != NULL; line = strtok(NULL, "\n")) {
        if (line[0] == '#') {
            continue;
        }
        int commas = 0;
        char *p = line;
        while (*p != '\0' && !(*p == ',' && ++commas == 12)) {
            ++p;
        }
        *p = '\0';
        fprintf(f, "%s\n", line);
    }
    fclose(f);
    free(csv);
    char *plain = replay_truth(stripped, truth_path("att_off"), "att_stripped_out", NULL, NULL);
    assert_null(strstr(plain, "\"misalignment\""));
    same_numbers(json, plain, "bias_nT", 3);
    same_numbers(json, plain, "D", 6);
    same_numbers(json, plain, "K_nT", 9);
    same_numbers(json, plain, "K_sigma_nT", 9);
    assert_true(rt_json_sub(json, "residual_rms_nT", "final") == rt_json_sub(plain, "residual_rms_nT", "final"));
    assert_true(rt_json_sub(json, "residual_rms_nT", "online") == rt_json_sub(plain, "residual_rms_nT", "online"));
    free(plain);
    free(json);
    free(text);
}

/* attitude_outage.scn: 20-min outages every 40 min, half the log without
 * attitude: magnitude and vector updates alternate. */
static void test_outage(void **state)
{
    (void)state;
    const char *log_path = generate("attitude_outage", "att_outage", NULL);
    char *json = replay_truth(log_path, truth_path("att_outage"), "att_outage_out", NULL, NULL);
    check_vector_run(json, "attitude_outage");
    assert_true(rt_json_sub(json, "misalignment", "attitude_rows") == 6000.0);
    const double nv = rt_json_sub(json, "misalignment", "vector_updates");
    assert_true(nv > 5900.0 && nv <= 6000.0);
    free(json);
}

/* An attitude error understated 5 x (0.3 deg logged as 0.06 deg): the
 * model-fit check names the attitude, and the estimate stays physical. */
static void test_understated(void **state)
{
    (void)state;
    const char *set[] = {"att_error=0.3", "att_error_max=0", "att_sigma_factor=0.2", NULL};
    const char *log_path = generate("attitude", "att_under", set);
    char *text = NULL;
    char *json = replay_truth(log_path, truth_path("att_under"), "att_under_out", NULL, &text);
    assert_non_null(strstr(json, "\"model_fit\": {\"fits\": false, \"causes\": [\"attitude\"]"));
    assert_true(rt_json_sub(json, "misalignment", "attitude_fit") > 1.5);
    assert_non_null(strstr(text, "converged: NO -- the model does not fit"));
    assert_non_null(strstr(text, "the attitude error looks understated"));
    double ang[3];
    mis3(json, NULL, "angles_deg", ang);
    assert_true(fabs(ang[0] - 1.5) < 0.05 && fabs(ang[1] + 1.0) < 0.05 && fabs(ang[2] - 0.8) < 0.05);
    free(text);
    free(json);
}

/* --batch with an attitude: the vector batch (magcal_vbatch) over the rows
 * with an attitude solves b, D, K and the misalignment (not the filter's
 * angles), within the aims against the truth; with an input term (the
 * vector batch has none) the magnitude batch, the angles the filter's. */
static void test_batch_option(void **state)
{
    (void)state;
    const char *log_path = generate("attitude", "att_batch", NULL);
    const char *batch[] = {"--batch", NULL};
    char *json = replay_truth(log_path, truth_path("att_batch"), "att_batch_out", batch, NULL);
    char *filter = replay_truth(log_path, truth_path("att_batch"), "att_batch_filter", NULL, NULL);
    check_vector_run(json, "attitude --batch");
    assert_non_null(strstr(json, "\"batch\": {\"status\": \"MAGCAL_OK\""));
    assert_non_null(strstr(json, "\"vector\": true}"));
    assert_true(rt_json_sub(json, "batch", "accepted") == 11400.0);
    double ab[3], af[3], sb[3];
    mis3(json, NULL, "angles_deg", ab);
    mis3(filter, NULL, "angles_deg", af);
    mis3(json, NULL, "sigma_deg", sb);
    double apart = 0.0;
    for (int i = 0; i < 3; ++i) {
        apart = fmax(apart, fabs(ab[i] - af[i]) / sb[i]);
    }
    printf("attitude --batch: the vector batch's angles %.2f of its sigmas from the filter's\n", apart);
    assert_true(apart > 0.01 && apart < AIM_Z);
    free(filter);
    free(json);
    /* an input term (a constant aux1 column): the magnitude batch, no "vector" */
    char *csv = rt_read_file(log_path);
    assert_non_null(csv);
    const char *aux = rt_path(g_dir, "att_batch_aux.csv");
    FILE *f = fopen(aux, "w");
    assert_non_null(f);
    int header = 1, rows = 0;
    for (char *line = strtok(csv, "\n"); line != NULL && rows < 2000; line = strtok(NULL, "\n")) {
        if (line[0] == '#') {
            continue;
        }
        fprintf(f, "%s,%s\n", line, header ? "aux1" : (rows % 2 ? "0.5" : "0.4"));
        rows += header ? 0 : 1;
        header = 0;
    }
    fclose(f);
    free(csv);
    const char *argv[] = {"replay", aux, "--out", rt_path(g_dir, "att_batch_aux"), "--no-plots", "--quiet",
                          "--lag", "0", "--batch", NULL};
    assert_int_equal(rt_run_replay_io(NULL, NULL, argv), HS_EXIT_OK);
    char *mag = rt_read_file(rt_path(rt_path(g_dir, "att_batch_aux"), "summary.json"));
    assert_non_null(mag);
    assert_non_null(strstr(mag, "\"batch\": {"));
    assert_null(strstr(mag, "\"vector\": true"));
    assert_non_null(strstr(mag, "\"enabled\": true")); /* the misalignment still estimated, by the filter */
    free(mag);
}

/* A copy of the generator's log at path with its columns from n on dropped
 * (the first 17 of an attitude log end with att_sigma_deg: no hx,hy,hz). */
static const char *strip_columns(const char *path, const char *name, int n)
{
    char *csv = rt_read_file(path);
    assert_non_null(csv);
    const char *out = rt_path(g_dir, name);
    static char kept[1024];
    snprintf(kept, sizeof kept, "%s", out);
    FILE *f = fopen(kept, "w");
    assert_non_null(f);
    for (char *line = strtok(csv, "\n"); line != NULL; line = strtok(NULL, "\n")) {
        if (line[0] == '#') {
            continue;
        }
        int commas = 0;
        char *p = line;
        while (*p != '\0' && !(*p == ',' && ++commas == n)) {
            ++p;
        }
        *p = '\0';
        fprintf(f, "%s\n", line);
    }
    fclose(f);
    free(csv);
    return kept;
}

/* The agreement of a replay with the log's hx,hy,hz and one with H from
 * IGRF-14 at the log's position (rounding of the logged H and position
 * only): misalignment, its sigma, the vector and magnitude residuals. */
#define IGRF_H_ANGLE_TOL_DEG 1e-6
#define IGRF_H_SIGMA_REL_TOL 1e-6
#define IGRF_H_RESIDUAL_TOL_NT 1e-3

static void same_run(const char *with_h, const char *igrf, const char *label)
{
    double a1[3], a2[3], s1[3], s2[3], v1[3], v2[3];
    mis3(with_h, NULL, "angles_deg", a1);
    mis3(igrf, NULL, "angles_deg", a2);
    mis3(with_h, NULL, "sigma_deg", s1);
    mis3(igrf, NULL, "sigma_deg", s2);
    mis3(with_h, "vector_residual", "final_rms_nT", v1);
    mis3(igrf, "vector_residual", "final_rms_nT", v2);
    double da = 0.0, ds = 0.0, dv = 0.0;
    for (int i = 0; i < 3; ++i) {
        da = fmax(da, fabs(a1[i] - a2[i]));
        ds = fmax(ds, fabs(s1[i] / s2[i] - 1.0));
        dv = fmax(dv, fabs(v1[i] - v2[i]));
    }
    const double r1 = rt_json_sub(with_h, "residual_rms_nT", "final");
    const double r2 = rt_json_sub(igrf, "residual_rms_nT", "final");
    printf("%s: H from IGRF-14 against the log's: misalignment %.2e deg, sigma %.2e relative, vector residual %.2e nT, "
           "magnitude residual %.2e nT apart\n",
           label, da, ds, dv, fabs(r1 - r2));
    assert_true(da < IGRF_H_ANGLE_TOL_DEG);
    assert_true(ds < IGRF_H_SIGMA_REL_TOL);
    assert_true(dv < IGRF_H_RESIDUAL_TOL_NT);
    assert_true(fabs(r1 - r2) < IGRF_H_RESIDUAL_TOL_NT);
    assert_true(rt_json_sub(with_h, "misalignment", "vector_updates") == rt_json_sub(igrf, "misalignment", "vector_updates"));
}

/* attitude.scn (J2000, seed 1414) and its ECEF variant with hx,hy,hz
 * deleted: H from IGRF-14 at lat,lon,alt,utc replays to the same result;
 * the wrong frame is caught by the model-fit check. */
static void test_igrf_reference(void **state)
{
    (void)state;
    static const struct {
        const char *name, *set, *frame;
    } runs[] = {{"att_j2000", NULL, "j2000"}, {"att_ecef", "att_frame=ecef", "ecef"}};
    for (size_t k = 0; k < sizeof runs / sizeof runs[0]; ++k) {
        const char *set[] = {runs[k].set, NULL};
        const char *log_path = generate("attitude", runs[k].name, set);
        char *with_h = replay_truth(log_path, truth_path(runs[k].name), runs[k].name, NULL, NULL);
        char stripped_name[128], out[128];
        snprintf(stripped_name, sizeof stripped_name, "%s_noh.csv", runs[k].name);
        snprintf(out, sizeof out, "%s_noh", runs[k].name);
        const char *stripped = strip_columns(log_path, stripped_name, 17);
        const char *frame[] = {"--attitude-frame", runs[k].frame, NULL};
        char *text = NULL;
        char *igrf = replay_truth(stripped, truth_path(runs[k].name), out, frame, &text);
        check_vector_run(igrf, out);
        same_run(with_h, igrf, out);
        char want[64];
        snprintf(want, sizeof want, "\"reference_vector\": \"igrf_%s\"", runs[k].frame);
        assert_non_null(strstr(igrf, want));
        assert_non_null(strstr(with_h, "\"reference_vector\": \"log\""));
        assert_true(rt_json_sub(igrf, "misalignment", "rows_without_reference") == 0.0);
        assert_non_null(strstr(text, "reference vector: IGRF-14 at the log's position in"));
        free(text);
        free(igrf);
        free(with_h);
    }
    /* the J2000 log replayed as if its attitude were body from ECEF: the
     * model does not fit, and the attitude is among the causes */
    const char *wrong_log = rt_path(g_dir, "att_j2000_noh.csv");
    const char *ecef[] = {"--attitude-frame", "ecef", NULL};
    char *wrong = replay_truth(wrong_log, truth_path("att_j2000"), "att_wrong_frame", ecef, NULL);
    assert_non_null(strstr(wrong, "\"model_fit\": {\"fits\": false"));
    assert_true(rt_json_array_has(strstr(wrong, "\"model_fit\""), "causes", "attitude"));
    free(wrong);
}

int main(void)
{
    g_dir = rt_tmpdir();
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_option),
        cmocka_unit_test(test_reader_columns),
        cmocka_unit_test(test_column_errors),
        cmocka_unit_test(test_reader_igrf_vector),
        cmocka_unit_test(test_presets),
        cmocka_unit_test(test_magnitude_summary),
        cmocka_unit_test(test_attitude_preset),
        cmocka_unit_test(test_attitude_off),
        cmocka_unit_test(test_outage),
        cmocka_unit_test(test_understated),
        cmocka_unit_test(test_batch_option),
        cmocka_unit_test(test_igrf_reference),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
