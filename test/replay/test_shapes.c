/* SPDX-License-Identifier: Apache-2.0 */
#define _POSIX_C_SOURCE 200809L
/* Telemetry as it comes (issue 19): one generated log written in five
 * shapes must give the same estimate to the printed digits:
 *   A  ISO UTC + geodetic position (lat, lon, alt), no href
 *   B  Unix time + ECEF position in metres ("ecef_x [m]")
 *   C  GPS time (leap seconds) + ECI position in km
 *   D  magnetometer at 2 Hz and torquer duties in a file of their own,
 *      written only when they change (and every 30 s), merged by time
 *   E  quoted fields and headers, ';' separators, comments, gzip
 * The converter (write_shapes) derives every shape from the generator's
 * log with the same conventions the reader documents (docs/replay.md). */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/wait.h>
#include <fcntl.h>
#include <unistd.h>

#include <cmocka.h>

#include "hs_log.h"
#include "hs_orbit.h"
#include "hs_time.h"
#include "rt_util.h"

#define N_SHAPES 5
#define DUTY_HEARTBEAT_S 30.0
/* WGS84 */
#define WGS84_A_KM 6378.137
#define WGS84_F (1.0 / 298.257223563)
#define DEG (3.14159265358979323846 / 180.0)
#define M_PER_KM 1000.0
/* summary.json prints 10 significant digits; the shapes differ by the
 * rounding of the written positions (1 mm) and times (1 ms) only */
#define SAME_REL 1e-6

typedef struct {
    char b[3][32], u[3][32], lat[32], lon[32], alt[32], utc[40];
    double t, unix_s, ecef_m[3], eci_km[3];
} base_row_t;

static void geodetic_to_ecef_km(double lat, double lon, double h, double r[3])
{
    /* r = ((N + h) cos phi cos lam, (N + h) cos phi sin lam, (N (1 - e^2) + h) sin phi),
     * N = a / sqrt(1 - e^2 sin^2 phi) */
    const double e2 = WGS84_F * (2.0 - WGS84_F);
    const double sp = sin(lat * DEG), cp = cos(lat * DEG);
    const double n = WGS84_A_KM / sqrt(1.0 - e2 * sp * sp);
    r[0] = (n + h) * cp * cos(lon * DEG);
    r[1] = (n + h) * cp * sin(lon * DEG);
    r[2] = (n * (1.0 - e2) + h) * sp;
}

/* Copy field k of a comma-separated line. */
static void field(const char *line, int k, char *out, size_t size)
{
    const char *p = line;
    for (int i = 0; i < k; ++i) {
        p = strchr(p, ',');
        assert_non_null(p);
        ++p;
    }
    size_t n = strcspn(p, ",\r\n");
    assert_true(n < size);
    memcpy(out, p, n);
    out[n] = '\0';
}

/* The generator's rows: t,bx,by,bz,ux,uy,uz,href,lat,lon,alt,utc. */
static base_row_t *read_base(const char *path, size_t *n_out)
{
    char *text = rt_read_file(path);
    assert_non_null(text);
    size_t cap = 1024, n = 0;
    base_row_t *rows = malloc(cap * sizeof(*rows));
    assert_non_null(rows);
    char *save = NULL;
    for (char *line = strtok_r(text, "\n", &save); line != NULL; line = strtok_r(NULL, "\n", &save)) {
        if (line[0] == '#' || line[0] == 't') {
            continue;
        }
        if (n == cap) {
            cap *= 2;
            rows = realloc(rows, cap * sizeof(*rows));
            assert_non_null(rows);
        }
        base_row_t *r = &rows[n++];
        char tmp[40];
        field(line, 0, tmp, sizeof tmp);
        r->t = strtod(tmp, NULL);
        for (int i = 0; i < 3; ++i) {
            field(line, 1 + i, r->b[i], sizeof r->b[i]);
            field(line, 4 + i, r->u[i], sizeof r->u[i]);
        }
        field(line, 8, r->lat, sizeof r->lat);
        field(line, 9, r->lon, sizeof r->lon);
        field(line, 10, r->alt, sizeof r->alt);
        field(line, 11, r->utc, sizeof r->utc);
        assert_int_equal(hs_parse_utc(r->utc, &r->unix_s), 0);
        double km[3];
        geodetic_to_ecef_km(strtod(r->lat, NULL), strtod(r->lon, NULL), strtod(r->alt, NULL), km);
        /* the generator's Earth rotation: r_eci = Rz(GMST) r_ecef */
        hs_ecef_to_inertial(hs_gmst_rad(r->unix_s), km, r->eci_km);
        for (int i = 0; i < 3; ++i) {
            r->ecef_m[i] = km[i] * M_PER_KM;
        }
    }
    free(text);
    *n_out = n;
    return rows;
}

static FILE *create(const char *path)
{
    FILE *f = fopen(path, "w");
    assert_non_null(f);
    return f;
}

/* gzip -c in > out, without a shell. */
static void gzip_file(const char *in, const char *out)
{
    const pid_t pid = fork();
    assert_true(pid >= 0);
    if (pid == 0) {
        const int fd = open(out, O_WRONLY | O_CREAT | O_TRUNC, 0644);
        if (fd < 0 || dup2(fd, STDOUT_FILENO) < 0) {
            _exit(127);
        }
        execlp("gzip", "gzip", "-c", "--", in, (char *)NULL);
        _exit(127);
    }
    int status = 0;
    assert_true(waitpid(pid, &status, 0) == pid);
    assert_true(WIFEXITED(status) && WEXITSTATUS(status) == 0);
}

/* The five shapes (paths[0..4], D also dpath). */
static void write_shapes(const base_row_t *rows, size_t n, const char *const *paths, const char *dpath,
                         const char *e_plain)
{
    FILE *a = create(paths[0]), *b = create(paths[1]), *c = create(paths[2]);
    FILE *d = create(paths[3]), *du = create(dpath), *e = create(e_plain);
    fprintf(a, "# shape A: ISO UTC + geodetic\nutc,bx,by,bz,ux,uy,uz,lat,lon,alt\n");
    fprintf(b, "# shape B: Unix time + ECEF in metres\nunix,bx [nT],by [nT],bz [nT],ux,uy,uz,"
               "ecef_x [m],ecef_y [m],ecef_z [m]\n");
    fprintf(c, "# shape C: GPS time + ECI in km\ngps,bx,by,bz,ux,uy,uz,eci_x,eci_y,eci_z\n");
    fprintf(d, "# shape D: the magnetometer (2 Hz); the duties are in another file\nutc,bx,by,bz,lat,lon,alt\n");
    fprintf(du, "# shape D: torquer duties when they change (and every 30 s)\nunix,ux,uy,uz\n");
    fprintf(e, "# shape E: quoted; semicolons; a comment with a \"quote\n"
               "\"utc\";\"bx [nT]\";\"by [nT]\";\"bz [nT]\";\"ux\";\"uy\";\"uz\";\"lat [deg]\";\"lon [deg]\";"
               "\"alt [km]\";\"note\"\n");
    double last_duty_t = -1e300;
    const base_row_t *prev = NULL;
    for (size_t k = 0; k < n; ++k) {
        const base_row_t *r = &rows[k];
        fprintf(a, "%s,%s,%s,%s,%s,%s,%s,%s,%s,%s\n", r->utc, r->b[0], r->b[1], r->b[2], r->u[0], r->u[1], r->u[2],
                r->lat, r->lon, r->alt);
        fprintf(b, "%.3f,%s,%s,%s,%s,%s,%s,%.3f,%.3f,%.3f\n", r->unix_s, r->b[0], r->b[1], r->b[2], r->u[0], r->u[1],
                r->u[2], r->ecef_m[0], r->ecef_m[1], r->ecef_m[2]);
        fprintf(c, "%.3f,%s,%s,%s,%s,%s,%s,%.6f,%.6f,%.6f\n", hs_unix_to_gps(r->unix_s), r->b[0], r->b[1], r->b[2],
                r->u[0], r->u[1], r->u[2], r->eci_km[0], r->eci_km[1], r->eci_km[2]);
        fprintf(d, "%s,%s,%s,%s,%s,%s,%s\n", r->utc, r->b[0], r->b[1], r->b[2], r->lat, r->lon, r->alt);
        const int changed = prev == NULL || strcmp(prev->u[0], r->u[0]) != 0 || strcmp(prev->u[1], r->u[1]) != 0 ||
                            strcmp(prev->u[2], r->u[2]) != 0;
        if (changed || r->unix_s - last_duty_t >= DUTY_HEARTBEAT_S) {
            fprintf(du, "%.3f,%s,%s,%s\n", r->unix_s, r->u[0], r->u[1], r->u[2]);
            last_duty_t = r->unix_s;
        }
        fprintf(e, "\"%s\";\"%s\";\"%s\";\"%s\";\"%s\";\"%s\";\"%s\";\"%s\";\"%s\";\"%s\";\"row %zu; \"\"ok\"\"\"\n",
                r->utc, r->b[0], r->b[1], r->b[2], r->u[0], r->u[1], r->u[2], r->lat, r->lon, r->alt, k);
        if (k % 1000 == 999) {
            fprintf(e, "# a comment line between the rows\n");
        }
        prev = r;
    }
    fclose(a);
    fclose(b);
    fclose(c);
    fclose(d);
    fclose(du);
    fclose(e);
    gzip_file(e_plain, paths[4]);
}

/* The parameter table of the human summary: its lines starting with a state name. */
static char *estimate_table(const char *stdout_path)
{
    char *text = rt_read_file(stdout_path);
    assert_non_null(text);
    char *start = strstr(text, "estimate (1 sigma)");
    assert_non_null(start);
    char *end = strstr(start, "field direction");
    assert_non_null(end);
    *end = '\0';
    char *table = strdup(start);
    free(text);
    return table;
}

static void test_five_shapes_same_estimate(void **state)
{
    (void)state;
    const char *dir = rt_tmpdir();
    char scn[1024];
    snprintf(scn, sizeof scn, "%s/host_sim/scenarios/coils_idle.scn", rt_source_dir());
    const char *log = rt_path(dir, "base.csv");
    const char *gen[] = {"generate", scn, "--log", log, "--set", "rate_hz=2", "--set", "duration=3000",
                         "--set", "duty_mask=1 1 1", NULL};
    assert_int_equal(rt_run_generate(gen), 0);
    size_t n = 0;
    base_row_t *rows = read_base(log, &n);
    assert_int_equal(n, 6000);

    char paths[N_SHAPES][512], outs[N_SHAPES][512], stdouts[N_SHAPES][512], dpath[512], eplain[512];
    static const char *const names[N_SHAPES] = {"a_utc_geodetic.csv", "b_unix_ecef_m.csv", "c_gps_eci_km.csv",
                                                "d_mag_2hz.csv", "e_quoted_semicolon.dat.gz"};
    const char *pp[N_SHAPES];
    for (int s = 0; s < N_SHAPES; ++s) {
        snprintf(paths[s], sizeof paths[s], "%s/%s", dir, names[s]);
        snprintf(outs[s], sizeof outs[s], "%s/out_%c", dir, 'a' + s);
        snprintf(stdouts[s], sizeof stdouts[s], "%s/stdout_%c.txt", dir, 'a' + s);
        pp[s] = paths[s];
    }
    snprintf(dpath, sizeof dpath, "%s/d_duty_events.csv", dir);
    snprintf(eplain, sizeof eplain, "%s/e_plain.csv", dir);
    write_shapes(rows, n, pp, dpath, eplain);
    free(rows);

    char *table[N_SHAPES], *js[N_SHAPES];
    for (int s = 0; s < N_SHAPES; ++s) {
        const char *argv_plain[] = {"replay", paths[s], "--out", outs[s], "--no-plots", NULL};
        const char *argv_duty[] = {"replay", paths[s], "--duty-log", dpath, "--out", outs[s], "--no-plots", NULL};
        assert_int_equal(rt_run_replay(stdouts[s], s == 3 ? argv_duty : argv_plain), 0);
        table[s] = estimate_table(stdouts[s]);
        js[s] = rt_read_file(rt_path(outs[s], "summary.json"));
        assert_non_null(js[s]);
    }
    /* every shape read as IGRF from its position, at the same times */
    double v;
    for (int s = 0; s < N_SHAPES; ++s) {
        assert_int_equal(rt_json_numbers(js[s], "samples", &v, 1), 1);
        assert_true(v == 6000);
        assert_int_equal(rt_json_numbers(js[s], "model", &v, 1), 1);
        assert_true(v == 18);
        assert_true(strstr(js[s], "\"reference\": \"igrf\"") != NULL);
    }
    assert_non_null(strstr(js[1], "\"position\": \"ecef\""));
    assert_non_null(strstr(js[2], "\"time_source\": \"gps\", \"position\": \"eci\""));
    assert_non_null(strstr(js[4], "\"gzip\": true"));
    assert_non_null(strstr(js[4], "\"sep\": \";\""));
    assert_true(rt_json_sub(js[3], "duty_log", "unknown_duty") == 0);
    assert_true(rt_json_sub(js[3], "duty_log", "rows") < 1500); /* event-driven: far fewer rows than 6000 */
    printf("  duty log of shape D: %.0f rows for 6000 magnetometer rows\n", rt_json_sub(js[3], "duty_log", "rows"));

    /* the printed estimates are identical, character for character */
    for (int s = 1; s < N_SHAPES; ++s) {
        if (strcmp(table[0], table[s]) != 0) {
            printf("shape A:\n%s\nshape %c:\n%s\n", table[0], 'A' + s, table[s]);
        }
        assert_string_equal(table[0], table[s]);
    }
    printf("%s", table[0]);
    /* and summary.json (10 digits) agrees to SAME_REL of each sigma */
    const char *keys[][2] = {{"bias_nT", "bias_sigma_nT"}, {"D", "D_sigma"}, {"K_nT", "K_sigma_nT"}};
    double worst = 0.0;
    for (int g = 0; g < 3; ++g) {
        double va[32], vb[32], sa[32];
        const int m = rt_json_numbers(js[0], keys[g][0], va, 32);
        assert_int_equal(rt_json_numbers(js[0], keys[g][1], sa, 32), m);
        for (int s = 1; s < N_SHAPES; ++s) {
            assert_int_equal(rt_json_numbers(js[s], keys[g][0], vb, 32), m);
            for (int i = 0; i < m; ++i) {
                const double z = fabs(vb[i] - va[i]) / sa[i];
                worst = z > worst ? z : worst;
                assert_true(z < SAME_REL);
            }
        }
    }
    printf("  largest difference between shapes in summary.json: %.3g sigma\n", worst);
    for (int s = 0; s < N_SHAPES; ++s) {
        free(table[s]);
        free(js[s]);
    }
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_five_shapes_same_estimate),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
