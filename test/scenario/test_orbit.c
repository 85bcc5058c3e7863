/* SPDX-License-Identifier: Apache-2.0 */
/* Orbit propagator, Earth rotation, geodetic conversion and time helpers. */
#include <stdarg.h>
#include <stddef.h>
#include <setjmp.h>
#include <stdint.h>
#include <cmocka.h>

#include <math.h>
#include <string.h>

#include "hs_orbit.h"
#include "hs_time.h"
#include "hs_vec.h"

#define SECONDS_PER_DAY 86400.0

static hs_orbit_t make_orbit(double alt_km, double e, double inc_deg, int j2)
{
    hs_orbit_t o;
    memset(&o, 0, sizeof o);
    o.a_km = HS_RE_KM + alt_km;
    o.e = e;
    o.i_rad = inc_deg * HS_DEG;
    o.raan_rad = 40.0 * HS_DEG;
    o.argp_rad = 70.0 * HS_DEG;
    o.m0_rad = 10.0 * HS_DEG;
    o.j2 = j2;
    assert_int_equal(hs_orbit_init(&o), 0);
    return o;
}

static double dist3(const double a[3], const double b[3])
{
    const double d[3] = {a[0] - b[0], a[1] - b[1], a[2] - b[2]};
    return sqrt(hs_dot3(d, d));
}

/* Two-body: the state repeats after 2 pi sqrt(a^3 / mu), not after half of it. */
static void test_two_body_period(void **state)
{
    (void)state;
    const double ecc[3] = {0.0, 0.1, 0.6};
    for (int j = 0; j < 3; ++j) {
        const hs_orbit_t o = make_orbit(600.0 + 25000.0 * ecc[j], ecc[j], 51.6, 0);
        const double period = HS_TWO_PI * sqrt(o.a_km * o.a_km * o.a_km / HS_MU_KM3_S2);
        double r0[3], v0[3], r1[3], v1[3], rh[3], vh[3];
        hs_orbit_state(&o, 1234.0, r0, v0);
        hs_orbit_state(&o, 1234.0 + 3.0 * period, r1, v1);
        hs_orbit_state(&o, 1234.0 + 0.5 * period, rh, vh);
        assert_true(dist3(r0, r1) < 1e-5);     /* km, after 3 periods */
        assert_true(dist3(v0, v1) < 1e-8);     /* km/s */
        assert_true(dist3(r0, rh) > 1000.0);   /* half a period away: far */
    }
}

/* Specific energy v^2/2 - mu/r = -mu/(2a) and the angular momentum r x v
 * are constant along a two-body orbit (the propagator is analytic, so to
 * rounding); with J2 the secular model keeps a, hence the energy, too. */
static void test_energy_momentum(void **state)
{
    (void)state;
    for (int j2 = 0; j2 <= 1; ++j2) {
        const hs_orbit_t o = make_orbit(4000.0, 0.3, 63.0, j2);
        const double e_ref = -HS_MU_KM3_S2 / (2.0 * o.a_km);
        double h0[3] = {0, 0, 0};
        for (int k = 0; k <= 200; ++k) {
            double r[3], v[3], h[3];
            hs_orbit_state(&o, 97.3 * (double)k, r, v);
            const double energy = 0.5 * hs_dot3(v, v) - HS_MU_KM3_S2 / sqrt(hs_dot3(r, r));
            assert_true(fabs(energy - e_ref) < 1e-11 * fabs(e_ref));
            hs_cross3(r, v, h);
            if (k == 0) {
                memcpy(h0, h, sizeof h0);
            }
            if (!j2) {
                assert_true(dist3(h, h0) < 1e-10 * sqrt(hs_dot3(h0, h0)));
            } else {
                /* |h| = sqrt(mu p) still constant; its direction precesses */
                assert_true(fabs(sqrt(hs_dot3(h, h)) - sqrt(hs_dot3(h0, h0))) < 1e-10 * sqrt(hs_dot3(h0, h0)));
            }
        }
    }
}

static double node_of(const hs_orbit_t *o, double t)
{
    double r[3], v[3], h[3];
    hs_orbit_state(o, t, r, v);
    hs_cross3(r, v, h);
    /* ascending node direction z x h: RAAN = atan2(h_x, -h_y) */
    return atan2(h[0], -h[1]);
}

/* A 500 km circular sun-synchronous orbit (i = 97.40 deg, published value)
 * regresses its node by +0.9856 deg/day, measured from the state vectors. */
static void test_sso_nodal_regression(void **state)
{
    (void)state;
    const hs_orbit_t o = make_orbit(500.0, 0.0, 97.40, 1);
    double dnode = (node_of(&o, 10.0 * SECONDS_PER_DAY) - node_of(&o, 0.0)) / HS_DEG;
    while (dnode < -180.0) {
        dnode += 360.0;
    }
    while (dnode > 180.0) {
        dnode -= 360.0;
    }
    const double rate = dnode / 10.0;
    print_message("SSO nodal rate %.5f deg/day\n", rate);
    assert_true(fabs(rate - 0.9856) < 0.005);
    /* and a prograde 51.6 deg orbit regresses westwards, ~-5 deg/day at 400 km */
    const hs_orbit_t iss = make_orbit(420.0, 0.0, 51.6, 1);
    dnode = (node_of(&iss, SECONDS_PER_DAY) - node_of(&iss, 0.0)) / HS_DEG;
    assert_true(dnode < -4.5 && dnode > -5.5);
    /* without J2, no regression */
    const hs_orbit_t kep = make_orbit(500.0, 0.0, 97.40, 0);
    assert_true(fabs(node_of(&kep, SECONDS_PER_DAY) - node_of(&kep, 0.0)) < 1e-10);
}

/* At the critical inclination 63.435 deg the perigee does not move. */
static void test_critical_inclination(void **state)
{
    (void)state;
    const hs_orbit_t o = make_orbit(1500.0, 0.1, 63.4349488, 1);
    assert_true(fabs(o.argp_dot) < 1e-12);
    const hs_orbit_t p = make_orbit(1500.0, 0.1, 30.0, 1);
    assert_true(p.argp_dot > 1e-8);
}

static void test_kepler(void **state)
{
    (void)state;
    const double ecc[5] = {0.0, 0.01, 0.3, 0.7, 0.95};
    for (int j = 0; j < 5; ++j) {
        for (int k = 0; k < 64; ++k) {
            const double m = -7.0 + 0.37 * (double)k;
            const double e_anom = hs_kepler_solve(m, ecc[j]);
            const double res = remainder(e_anom - ecc[j] * sin(e_anom) - m, HS_TWO_PI);
            assert_true(fabs(res) < 1e-12);
        }
    }
}

/* GMST at J2000.0 (2000-01-01T12:00:00 UT1) is 280.46061837 deg, and the
 * Earth turns 360.98564736629 deg per mean solar day. */
static void test_gmst(void **state)
{
    (void)state;
    double t0;
    assert_int_equal(hs_parse_utc("2000-01-01T12:00:00Z", &t0), 0);
    assert_true(fabs(hs_gmst_rad(t0) / HS_DEG - 280.46061837) < 1e-7);
    const double adv = remainder(hs_gmst_rad(t0 + SECONDS_PER_DAY) - hs_gmst_rad(t0), HS_TWO_PI) / HS_DEG;
    assert_true(fabs(adv - 0.98564736629) < 1e-6);
    /* inertial <-> ECEF round trip and rotation sense: a point fixed in
     * inertial space drifts westwards in longitude */
    const double v[3] = {7000.0, 100.0, 300.0};
    double e[3], back[3];
    hs_inertial_to_ecef(1.0, v, e);
    hs_ecef_to_inertial(1.0, e, back);
    assert_true(dist3(v, back) < 1e-9);
    assert_true(fabs(atan2(e[1], e[0]) - (atan2(v[1], v[0]) - 1.0)) < 1e-12);
}

/* geodetic -> ECEF with the closed formula, back with hs_ecef_to_geodetic */
static void test_geodetic(void **state)
{
    (void)state;
    const double e2 = HS_WGS84_F * (2.0 - HS_WGS84_F);
    for (int i = -9; i <= 9; ++i) {
        for (int j = 0; j < 4; ++j) {
            const double lat = 9.99 * (double)i, lon = -170.0 + 97.0 * (double)j, h = 500.0 + 300.0 * (double)j;
            const double s = sin(lat * HS_DEG), c = cos(lat * HS_DEG);
            const double n = HS_RE_KM / sqrt(1.0 - e2 * s * s);
            const double r[3] = {(n + h) * c * cos(lon * HS_DEG), (n + h) * c * sin(lon * HS_DEG),
                                 (n * (1.0 - e2) + h) * s};
            double la, lo, al;
            hs_ecef_to_geodetic(r, &la, &lo, &al);
            assert_true(fabs(la - lat) < 1e-9);
            assert_true(fabs(remainder(lo - lon, 360.0)) < 1e-9);
            assert_true(fabs(al - h) < 1e-8);
        }
    }
}

/* UTC formatting (parsing is hs_time's): milliseconds, day and leap-day
 * rollover, and a round trip through hs_parse_utc. */
static void test_time(void **state)
{
    (void)state;
    double t;
    char buf[40];
    assert_int_equal(hs_parse_utc("2025-03-01T00:00:00.500Z", &t), 0);
    hs_scn_format_utc(t + 3600.0 * 25.0 + 61.25, buf, sizeof buf);
    assert_string_equal(buf, "2025-03-02T01:01:01.750Z");
    assert_int_equal(hs_parse_utc("2024-02-29T23:59:59.9996Z", &t), 0);
    hs_scn_format_utc(t, buf, sizeof buf);
    assert_string_equal(buf, "2024-03-01T00:00:00.000Z");
    hs_scn_format_utc(0.0, buf, sizeof buf);
    assert_string_equal(buf, "1970-01-01T00:00:00.000Z");
    hs_scn_format_utc(-0.001, buf, sizeof buf);
    assert_string_equal(buf, "1969-12-31T23:59:59.999Z");
    for (int k = 0; k < 1000; ++k) {
        const double u = 946684800.0 + 123456.789 * (double)k * (double)k; /* 2000 .. 2039 */
        double back;
        hs_scn_format_utc(u, buf, sizeof buf);
        assert_int_equal(hs_parse_utc(buf, &back), 0);
        assert_true(fabs(back - u) < 0.5e-3 + 1e-6);
    }
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_two_body_period), cmocka_unit_test(test_energy_momentum),
        cmocka_unit_test(test_sso_nodal_regression), cmocka_unit_test(test_critical_inclination),
        cmocka_unit_test(test_kepler), cmocka_unit_test(test_gmst),
        cmocka_unit_test(test_geodetic), cmocka_unit_test(test_time),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
