/* SPDX-License-Identifier: Apache-2.0 */
/* IGRF component: status codes of invalid inputs, agreement between the
 * three entry points, published reference values, time interpolation
 * (linear between epochs, secular variation after 2025), poles, truncation
 * and decimal years. No file access, so it also runs on emulated targets
 * (the file-based checks are in test_igrf_reference.c). */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include <cmocka.h>

#include "magcal/magcal_igrf.h"

#define N_MAX MAGCAL_IGRF_MAX_DEGREE
#define DEG (3.14159265358979323846 / 180.0)
#define WGS84_A 6378.137
#define WGS84_F (1.0 / 298.257223563)

/* Relative agreement expected between two evaluations of the same field that
 * differ only by rounding (float: the 1.5e-6 F measured in the worst case). */
#if MAGCAL_REAL_IS_DOUBLE
#define REL_TOL 1e-9
#else
#define REL_TOL 3e-6
#endif

static double dist3(const magcal_real_t a[3], const magcal_real_t b[3])
{
    double s = 0.0;
    int i;
    for (i = 0; i < 3; ++i) {
        const double d = (double)a[i] - (double)b[i];
        s += d * d;
    }
    return sqrt(s);
}

static void fill(magcal_igrf_field_t *b)
{
    int i;
    for (i = 0; i < 3; ++i) {
        b->ned_nT[i] = (magcal_real_t)1;
        b->ecef_nT[i] = (magcal_real_t)1;
    }
    b->f_nT = (magcal_real_t)1;
}

static int is_zero(const magcal_igrf_field_t *b)
{
    return b->ned_nT[0] == 0 && b->ned_nT[1] == 0 && b->ned_nT[2] == 0 && b->ecef_nT[0] == 0 &&
           b->ecef_nT[1] == 0 && b->ecef_nT[2] == 0 && b->f_nT == 0;
}

#define R(x) ((magcal_real_t)(x))

/* Call, check the status and, for an error, that *out was zeroed. */
#define EXPECT_GD(st, yr, lat, lon, h, n)                                                                   \
    do {                                                                                                   \
        magcal_igrf_field_t b_;                                                                            \
        fill(&b_);                                                                                         \
        assert_int_equal(magcal_igrf_geodetic(R(yr), R(lat), R(lon), R(h), (n), &b_), (st));               \
        if ((st) != MAGCAL_IGRF_OK) {                                                                      \
            assert_true(is_zero(&b_));                                                                     \
        } else {                                                                                           \
            assert_true(b_.f_nT > R(1000));                                                                \
        }                                                                                                  \
    } while (0)
#define EXPECT_GC(st, yr, r, colat, lon, n)                                                                \
    do {                                                                                                   \
        magcal_igrf_field_t b_;                                                                            \
        fill(&b_);                                                                                         \
        assert_int_equal(magcal_igrf_geocentric(R(yr), R(r), R(colat), R(lon), (n), &b_), (st));           \
        if ((st) != MAGCAL_IGRF_OK) {                                                                      \
            assert_true(is_zero(&b_));                                                                     \
        } else {                                                                                           \
            assert_true(b_.f_nT > R(10));                                                                  \
        }                                                                                                  \
    } while (0)
#define EXPECT_EC(st, yr, x, y, z, n)                                                                      \
    do {                                                                                                   \
        magcal_igrf_field_t b_;                                                                            \
        const magcal_real_t p_[3] = {R(x), R(y), R(z)};                                                    \
        fill(&b_);                                                                                         \
        assert_int_equal(magcal_igrf_ecef(R(yr), p_, (n), &b_), (st));                                     \
        if ((st) != MAGCAL_IGRF_OK) {                                                                      \
            assert_true(is_zero(&b_));                                                                     \
        }                                                                                                  \
    } while (0)

static void test_invalid_inputs(void **state)
{
    const double nan = (double)NAN;
    const double inf = (double)INFINITY;
    magcal_igrf_field_t b;
    const magcal_real_t pos[3] = {R(7000), R(0), R(0)};
    (void)state;

    /* NULL pointers. */
    assert_int_equal(magcal_igrf_geodetic(R(2025), R(0), R(0), R(0), N_MAX, NULL), MAGCAL_IGRF_ERR_NULL);
    assert_int_equal(magcal_igrf_geocentric(R(2025), R(7000), R(90), R(0), N_MAX, NULL), MAGCAL_IGRF_ERR_NULL);
    assert_int_equal(magcal_igrf_ecef(R(2025), pos, N_MAX, NULL), MAGCAL_IGRF_ERR_NULL);
    fill(&b);
    assert_int_equal(magcal_igrf_ecef(R(2025), NULL, N_MAX, &b), MAGCAL_IGRF_ERR_NULL);
    assert_true(is_zero(&b));

    /* Not finite, in each argument. */
    EXPECT_GD(MAGCAL_IGRF_ERR_NONFINITE, nan, 0, 0, 0, N_MAX);
    EXPECT_GD(MAGCAL_IGRF_ERR_NONFINITE, 2025, nan, 0, 0, N_MAX);
    EXPECT_GD(MAGCAL_IGRF_ERR_NONFINITE, 2025, 0, inf, 0, N_MAX);
    EXPECT_GD(MAGCAL_IGRF_ERR_NONFINITE, 2025, 0, 0, -inf, N_MAX);
    EXPECT_GC(MAGCAL_IGRF_ERR_NONFINITE, inf, 7000, 90, 0, N_MAX);
    EXPECT_GC(MAGCAL_IGRF_ERR_NONFINITE, 2025, nan, 90, 0, N_MAX);
    EXPECT_GC(MAGCAL_IGRF_ERR_NONFINITE, 2025, 7000, nan, 0, N_MAX);
    EXPECT_GC(MAGCAL_IGRF_ERR_NONFINITE, 2025, 7000, 90, nan, N_MAX);
    EXPECT_EC(MAGCAL_IGRF_ERR_NONFINITE, nan, 7000, 0, 0, N_MAX);
    EXPECT_EC(MAGCAL_IGRF_ERR_NONFINITE, 2025, 7000, nan, 0, N_MAX);
    EXPECT_EC(MAGCAL_IGRF_ERR_NONFINITE, 2025, 7000, 0, inf, N_MAX);

    /* Degree. */
    EXPECT_GD(MAGCAL_IGRF_ERR_DEGREE, 2025, 0, 0, 0, 0);
    EXPECT_GD(MAGCAL_IGRF_ERR_DEGREE, 2025, 0, 0, 0, -1);
    EXPECT_GC(MAGCAL_IGRF_ERR_DEGREE, 2025, 7000, 90, 0, N_MAX + 1);
    EXPECT_EC(MAGCAL_IGRF_ERR_DEGREE, 2025, 7000, 0, 0, N_MAX + 1);
    EXPECT_GD(MAGCAL_IGRF_OK, 2025, 0, 0, 0, 1);
    EXPECT_GD(MAGCAL_IGRF_OK, 2025, 0, 0, 0, N_MAX);

    /* Time: the compiled range is inclusive, outside is an error. */
    EXPECT_GD(MAGCAL_IGRF_OK, MAGCAL_IGRF_YEAR_MIN, 10, 20, 400, N_MAX);
    EXPECT_GD(MAGCAL_IGRF_OK, MAGCAL_IGRF_YEAR_MAX, 10, 20, 400, N_MAX);
    EXPECT_GD(MAGCAL_IGRF_ERR_TIME, MAGCAL_IGRF_YEAR_MIN - 0.01, 10, 20, 400, N_MAX);
    EXPECT_GD(MAGCAL_IGRF_ERR_TIME, MAGCAL_IGRF_YEAR_MAX + 0.01, 10, 20, 400, N_MAX);
    EXPECT_GC(MAGCAL_IGRF_ERR_TIME, 1850, 7000, 90, 0, N_MAX);
    EXPECT_EC(MAGCAL_IGRF_ERR_TIME, 2031, 7000, 0, 0, N_MAX);

    /* Latitude / colatitude. */
    EXPECT_GD(MAGCAL_IGRF_OK, 2025, 90, 0, 0, N_MAX);
    EXPECT_GD(MAGCAL_IGRF_OK, 2025, -90, 0, 0, N_MAX);
    EXPECT_GD(MAGCAL_IGRF_ERR_LATITUDE, 2025, 90.001, 0, 0, N_MAX);
    EXPECT_GD(MAGCAL_IGRF_ERR_LATITUDE, 2025, -91, 0, 0, N_MAX);
    EXPECT_GC(MAGCAL_IGRF_ERR_LATITUDE, 2025, 7000, -0.001, 0, N_MAX);
    EXPECT_GC(MAGCAL_IGRF_ERR_LATITUDE, 2025, 7000, 180.001, 0, N_MAX);
    EXPECT_GC(MAGCAL_IGRF_OK, 2025, 7000, 0, 0, N_MAX);
    EXPECT_GC(MAGCAL_IGRF_OK, 2025, 7000, 180, 0, N_MAX);

    /* Radius / height. */
    EXPECT_GC(MAGCAL_IGRF_OK, 2025, MAGCAL_IGRF_MIN_RADIUS_KM, 90, 0, N_MAX);
    EXPECT_GC(MAGCAL_IGRF_ERR_RADIUS, 2025, MAGCAL_IGRF_MIN_RADIUS_KM - 1, 90, 0, N_MAX);
    EXPECT_GC(MAGCAL_IGRF_ERR_RADIUS, 2025, 0, 90, 0, N_MAX);
    EXPECT_GC(MAGCAL_IGRF_ERR_RADIUS, 2025, -7000, 90, 0, N_MAX);
    EXPECT_GC(MAGCAL_IGRF_ERR_RADIUS, 2025, MAGCAL_IGRF_MAX_RADIUS_KM + 100, 90, 0, N_MAX);
    EXPECT_GD(MAGCAL_IGRF_ERR_RADIUS, 2025, 0, 0, MAGCAL_IGRF_MIN_HEIGHT_KM - 1, N_MAX);
    EXPECT_GD(MAGCAL_IGRF_ERR_RADIUS, 2025, 0, 0, MAGCAL_IGRF_MAX_RADIUS_KM, N_MAX);
    EXPECT_GD(MAGCAL_IGRF_ERR_RADIUS, 2025, 90, 0, -60, N_MAX); /* 6297 km at the pole */
    EXPECT_GD(MAGCAL_IGRF_OK, 2025, 0, 0, -60, N_MAX);          /* 6318 km on the equator */
    EXPECT_EC(MAGCAL_IGRF_ERR_RADIUS, 2025, 0, 0, 0, N_MAX);
    EXPECT_EC(MAGCAL_IGRF_ERR_RADIUS, 2025, 3000, 3000, 3000, N_MAX);

    /* Checks run in the documented order: NaN before degree before time before position. */
    EXPECT_GD(MAGCAL_IGRF_ERR_NONFINITE, 1800, nan, 0, 0, 0);
    EXPECT_GD(MAGCAL_IGRF_ERR_DEGREE, 1800, 95, 0, -500, 0);
    EXPECT_GD(MAGCAL_IGRF_ERR_TIME, 1800, 95, 0, -500, N_MAX);
    EXPECT_GD(MAGCAL_IGRF_ERR_LATITUDE, 2025, 95, 0, -500, N_MAX);
}

static void test_status_str(void **state)
{
    const magcal_igrf_status_t all[] = {MAGCAL_IGRF_OK,         MAGCAL_IGRF_ERR_NULL,     MAGCAL_IGRF_ERR_NONFINITE,
                                        MAGCAL_IGRF_ERR_TIME,   MAGCAL_IGRF_ERR_LATITUDE, MAGCAL_IGRF_ERR_RADIUS,
                                        MAGCAL_IGRF_ERR_DEGREE};
    size_t i;
    size_t j;
    (void)state;
    assert_string_equal(magcal_igrf_status_str(MAGCAL_IGRF_ERR_TIME), "MAGCAL_IGRF_ERR_TIME");
    assert_string_equal(magcal_igrf_status_str((magcal_igrf_status_t)42), "MAGCAL_UNKNOWN");
    /* one vocabulary: OK and NULL are the core's codes, the others IGRF's */
    assert_string_equal(magcal_igrf_status_str(MAGCAL_IGRF_ERR_NULL), "MAGCAL_ERR_NULL");
    for (i = 0; i < sizeof all / sizeof all[0]; ++i) {
        assert_true(strncmp(magcal_igrf_status_str(all[i]), "MAGCAL_", 7) == 0);
        assert_string_not_equal(magcal_igrf_status_str(all[i]), "MAGCAL_UNKNOWN");
        for (j = 0; j < i; ++j) {
            assert_string_not_equal(magcal_igrf_status_str(all[i]), magcal_igrf_status_str(all[j]));
        }
    }
}

/* The same physical point through the three entry points: the ECEF vector
 * and F do not depend on the frame; the geocentric NED of geocentric and
 * ECEF input agree; the geodetic NED is the geocentric one rotated. */
static void test_entry_points_agree(void **state)
{
    static const double pts[][3] = {{51.5, -0.1, 400.0}, {-33.9, 151.2, 550.0}, {0.0, 0.0, 0.0},
                                    {89.9, 45.0, 700.0}, {-72.0, -100.0, 800.0}, {23.4, 200.0, 35786.0}};
    size_t i;
    (void)state;
    for (i = 0; i < sizeof pts / sizeof pts[0]; ++i) {
        /* Independent geodetic -> ECEF (double). */
        const double e2 = WGS84_F * (2.0 - WGS84_F);
        const double lat = pts[i][0] * DEG;
        const double lon = pts[i][1] * DEG;
        const double h = pts[i][2];
        const double nn = WGS84_A / sqrt(1.0 - e2 * sin(lat) * sin(lat));
        const double xyz[3] = {(nn + h) * cos(lat) * cos(lon), (nn + h) * cos(lat) * sin(lon),
                               (nn * (1.0 - e2) + h) * sin(lat)};
        const double r = sqrt(xyz[0] * xyz[0] + xyz[1] * xyz[1] + xyz[2] * xyz[2]);
        const double colat = acos(xyz[2] / r) / DEG;
        const magcal_real_t pos[3] = {R(xyz[0]), R(xyz[1]), R(xyz[2])};
        magcal_igrf_field_t gd;
        magcal_igrf_field_t gc;
        magcal_igrf_field_t ec;
        double psi;
        double xg;
        double zg;
        assert_int_equal(magcal_igrf_geodetic(R(2025.5), R(pts[i][0]), R(pts[i][1]), R(h), N_MAX, &gd),
                         MAGCAL_IGRF_OK);
        assert_int_equal(magcal_igrf_geocentric(R(2025.5), R(r), R(colat), R(pts[i][1]), N_MAX, &gc),
                         MAGCAL_IGRF_OK);
        assert_int_equal(magcal_igrf_ecef(R(2025.5), pos, N_MAX, &ec), MAGCAL_IGRF_OK);
        assert_true(dist3(gd.ecef_nT, gc.ecef_nT) <= REL_TOL * (double)gc.f_nT);
        assert_true(dist3(ec.ecef_nT, gc.ecef_nT) <= REL_TOL * (double)gc.f_nT);
        assert_true(dist3(ec.ned_nT, gc.ned_nT) <= REL_TOL * (double)gc.f_nT);
        assert_true(fabs((double)gd.f_nT - (double)gc.f_nT) <= REL_TOL * (double)gc.f_nT);
        /* Geodetic NED = geocentric NED rotated about east by psi = lat - (90 - colat). */
        psi = lat - (90.0 - colat) * DEG;
        xg = (double)gc.ned_nT[0] * cos(psi) + (double)gc.ned_nT[2] * sin(psi);
        zg = (double)gc.ned_nT[2] * cos(psi) - (double)gc.ned_nT[0] * sin(psi);
        assert_true(fabs((double)gd.ned_nT[0] - xg) <= REL_TOL * (double)gc.f_nT);
        assert_true(fabs((double)gd.ned_nT[1] - (double)gc.ned_nT[1]) <= REL_TOL * (double)gc.f_nT);
        assert_true(fabs((double)gd.ned_nT[2] - zg) <= REL_TOL * (double)gc.f_nT);
        /* ECEF from NED by hand: down is -r_hat. */
        {
            const double rhat_dot_b = ((double)gc.ecef_nT[0] * xyz[0] + (double)gc.ecef_nT[1] * xyz[1] +
                                       (double)gc.ecef_nT[2] * xyz[2]) / r;
            assert_true(fabs(rhat_dot_b + (double)gc.ned_nT[2]) <= REL_TOL * (double)gc.f_nT);
        }
    }
}

/* The 12 published IGRF-14 values of pyIGRF (tests/tests_igrf14.py, the same
 * numbers as data/igrf14/testvalues_geocentric.csv, which
 * test_igrf_reference.c reads): embedded so that the check also runs on a
 * target without a file system. year, colat, lon, radius; X, Y, Z (nT). */
static const double published[12][7] = {
    {1900, 175, -150, 6300, -5072.93, 10620.34, -67233.55}, {1915, 155, -120, 6350, 14692.62, 12387.97, -59640.81},
    {1930, 135, -90, 6400, 23925.47, 10358.94, -30640.98},  {1945, 115, -60, 6450, 23642.86, -200.29, -7607.92},
    {1960, 95, -30, 6500, 23647.00, -9302.27, -3610.73},    {1975, 75, 0, 6550, 30050.59, -3367.82, 6332.69},
    {1990, 55, 30, 6600, 25224.81, 1058.25, 30965.61},      {2005, 35, 60, 6650, 14718.37, 2842.99, 46050.88},
    {2010, 170, 0, 6371, 17529.48, -7143.78, -42722.46},    {2020, 15, 90, 6700, 3734.07, 1294.17, 50833.13},
    {2025, 56, -3, 6375, 28927.56, 261.98, 30910.08},       {2030, 45, -5, 6375, 22959.82, 224.80, 40764.14}};
/* Per component (nT): see test_igrf_reference.c for the measured figures. */
#if MAGCAL_REAL_IS_DOUBLE
#define PUBLISHED_TOL_NT 0.1
#else
#define PUBLISHED_TOL_NT 0.05
#endif

static void test_published_values(void **state)
{
    size_t i;
    double worst = 0.0;
    (void)state;
    if (N_MAX < 13) {
        skip();
    }
    for (i = 0; i < sizeof published / sizeof published[0]; ++i) {
        const double *v = published[i];
        magcal_igrf_field_t b;
        int k;
        if (v[0] < MAGCAL_IGRF_YEAR_MIN) {
            continue;
        }
        assert_int_equal(magcal_igrf_geocentric(R(v[0]), R(v[3]), R(v[1]), R(v[2]), N_MAX, &b), MAGCAL_IGRF_OK);
        for (k = 0; k < 3; ++k) {
            const double e = fabs((double)b.ned_nT[k] - v[4 + k]);
            worst = e > worst ? e : worst;
            assert_true(e <= PUBLISHED_TOL_NT);
        }
    }
    print_message("published values: max component error %.4f nT\n", worst);
}

/* The coefficients are linear in time on each 5-year interval, so the field
 * is too: B(mid) = (B(start) + B(end)) / 2, also on 2025-2030 (secular
 * variation); and B is continuous across an epoch. */
static void test_time_linear_and_continuous(void **state)
{
    static const double starts[] = {1900.0, 1945.0, 2015.0, 2020.0, 2025.0};
    size_t i;
    (void)state;
    for (i = 0; i < sizeof starts / sizeof starts[0]; ++i) {
        magcal_igrf_field_t b0;
        magcal_igrf_field_t b1;
        magcal_igrf_field_t bm;
        magcal_real_t avg[3];
        int k;
        if (starts[i] < MAGCAL_IGRF_YEAR_MIN) {
            continue;
        }
        assert_int_equal(magcal_igrf_geodetic(R(starts[i]), R(-20), R(-45), R(500), N_MAX, &b0), MAGCAL_IGRF_OK);
        assert_int_equal(magcal_igrf_geodetic(R(starts[i] + 5.0), R(-20), R(-45), R(500), N_MAX, &b1),
                         MAGCAL_IGRF_OK);
        assert_int_equal(magcal_igrf_geodetic(R(starts[i] + 2.5), R(-20), R(-45), R(500), N_MAX, &bm),
                         MAGCAL_IGRF_OK);
        for (k = 0; k < 3; ++k) {
            avg[k] = (b0.ned_nT[k] + b1.ned_nT[k]) / R(2);
        }
        assert_true(dist3(avg, bm.ned_nT) <= REL_TOL * (double)bm.f_nT);
        /* The field changes over 5 years (the test would not see a frozen clock). */
        assert_true(dist3(b0.ned_nT, b1.ned_nT) > 10.0);
    }
    {
        magcal_igrf_field_t lo;
        magcal_igrf_field_t hi;
        assert_int_equal(magcal_igrf_geodetic(R(2019.999), R(40), R(10), R(500), N_MAX, &lo), MAGCAL_IGRF_OK);
        assert_int_equal(magcal_igrf_geodetic(R(2020.001), R(40), R(10), R(500), N_MAX, &hi), MAGCAL_IGRF_OK);
        assert_true(dist3(lo.ned_nT, hi.ned_nT) < 1.0);
    }
}

/* Near the poles the field is continuous and finite (Y needs P/sin theta). */
static void test_poles(void **state)
{
    static const double colats[] = {0.0, 180.0};
    size_t i;
    (void)state;
    for (i = 0; i < 2; ++i) {
        magcal_igrf_field_t at;
        magcal_igrf_field_t near;
        const double c = colats[i];
        const double cn = c == 0.0 ? 1e-3 : 180.0 - 1e-3;
        assert_int_equal(magcal_igrf_geocentric(R(2025), R(6871.2), R(c), R(30), N_MAX, &at), MAGCAL_IGRF_OK);
        assert_int_equal(magcal_igrf_geocentric(R(2025), R(6871.2), R(cn), R(30), N_MAX, &near), MAGCAL_IGRF_OK);
        assert_true(isfinite(at.ned_nT[0]) && isfinite(at.ned_nT[1]) && isfinite(at.ned_nT[2]));
        /* 1e-3 deg is ~120 m: the field moves by well under 1 nT. */
        assert_true(dist3(at.ned_nT, near.ned_nT) < 1.0);
        /* the horizontal field at the pole is not zero */
        assert_true(hypot((double)at.ned_nT[0], (double)at.ned_nT[1]) > 100.0);
    }
    {
        /* At the geodetic pole, geodetic and geocentric NED coincide. */
        magcal_igrf_field_t gd;
        magcal_igrf_field_t gc;
        assert_int_equal(magcal_igrf_geodetic(R(2025), R(90), R(30), R(500), N_MAX, &gd), MAGCAL_IGRF_OK);
        assert_int_equal(magcal_igrf_geocentric(R(2025), R(6356.752314 + 500.0), R(0), R(30), N_MAX, &gc),
                         MAGCAL_IGRF_OK);
        assert_true(dist3(gd.ned_nT, gc.ned_nT) <= 1e-3 + REL_TOL * (double)gc.f_nT);
    }
}

/* Truncation: each extra degree changes the LEO field by less than the one
 * before it did on average, and degree 13 vs 12 is a few nT at 500 km. */
static void test_truncation(void **state)
{
    magcal_igrf_field_t full;
    magcal_igrf_field_t b12;
    magcal_igrf_field_t b1;
    (void)state;
    if (N_MAX < 13) {
        skip();
    }
    assert_int_equal(magcal_igrf_geodetic(R(2025.5), R(-30), R(-40), R(500), 13, &full), MAGCAL_IGRF_OK);
    assert_int_equal(magcal_igrf_geodetic(R(2025.5), R(-30), R(-40), R(500), 12, &b12), MAGCAL_IGRF_OK);
    assert_int_equal(magcal_igrf_geodetic(R(2025.5), R(-30), R(-40), R(500), 1, &b1), MAGCAL_IGRF_OK);
    assert_true(dist3(full.ned_nT, b12.ned_nT) > 0.01);
    assert_true(dist3(full.ned_nT, b12.ned_nT) < 20.0);
    assert_true(dist3(full.ned_nT, b1.ned_nT) > 1000.0); /* South Atlantic Anomaly: far from a dipole */
}

static void test_decimal_year(void **state)
{
    magcal_real_t y = R(0);
    (void)state;
    assert_int_equal(magcal_igrf_decimal_year(2025, 1, 1, 0, 0, R(0), &y), MAGCAL_IGRF_OK);
    assert_true(y == R(2025));
    assert_int_equal(magcal_igrf_decimal_year(2023, 7, 2, 12, 0, R(0), &y), MAGCAL_IGRF_OK);
    assert_true(fabs((double)y - (2023.0 + 182.5 / 365.0)) < 2e-4);
    assert_int_equal(magcal_igrf_decimal_year(2024, 12, 31, 18, 30, R(30), &y), MAGCAL_IGRF_OK);
    assert_true(fabs((double)y - (2024.0 + (365.0 + (18.0 + 30.5 / 60.0) / 24.0) / 366.0)) < 2e-4);
    assert_int_equal(magcal_igrf_decimal_year(2024, 2, 29, 0, 0, R(0), &y), MAGCAL_IGRF_OK);
    assert_true(fabs((double)y - (2024.0 + 59.0 / 366.0)) < 2e-4);
    assert_int_equal(magcal_igrf_decimal_year(2000, 2, 29, 0, 0, R(0), &y), MAGCAL_IGRF_OK);
    assert_int_equal(magcal_igrf_decimal_year(2016, 12, 31, 23, 59, R(60.5), &y), MAGCAL_IGRF_OK);
    assert_true(y >= R(2016.999) && y <= R(2017.0001));

    assert_int_equal(magcal_igrf_decimal_year(2025, 1, 1, 0, 0, R(0), NULL), MAGCAL_IGRF_ERR_NULL);
    assert_int_equal(magcal_igrf_decimal_year(2025, 1, 1, 0, 0, R(NAN), &y), MAGCAL_IGRF_ERR_NONFINITE);
    assert_int_equal(magcal_igrf_decimal_year(2023, 2, 29, 0, 0, R(0), &y), MAGCAL_IGRF_ERR_TIME);
    assert_int_equal(magcal_igrf_decimal_year(1900, 2, 29, 0, 0, R(0), &y), MAGCAL_IGRF_ERR_TIME);
    assert_int_equal(magcal_igrf_decimal_year(2025, 13, 1, 0, 0, R(0), &y), MAGCAL_IGRF_ERR_TIME);
    assert_int_equal(magcal_igrf_decimal_year(2025, 0, 1, 0, 0, R(0), &y), MAGCAL_IGRF_ERR_TIME);
    assert_int_equal(magcal_igrf_decimal_year(2025, 4, 31, 0, 0, R(0), &y), MAGCAL_IGRF_ERR_TIME);
    assert_int_equal(magcal_igrf_decimal_year(2025, 4, 0, 0, 0, R(0), &y), MAGCAL_IGRF_ERR_TIME);
    assert_int_equal(magcal_igrf_decimal_year(2025, 4, 1, 24, 0, R(0), &y), MAGCAL_IGRF_ERR_TIME);
    assert_int_equal(magcal_igrf_decimal_year(2025, 4, 1, 0, 60, R(0), &y), MAGCAL_IGRF_ERR_TIME);
    assert_int_equal(magcal_igrf_decimal_year(2025, 4, 1, 0, 0, R(61), &y), MAGCAL_IGRF_ERR_TIME);
    assert_int_equal(magcal_igrf_decimal_year(2025, 4, 1, 0, 0, R(-0.5), &y), MAGCAL_IGRF_ERR_TIME);
    assert_int_equal(magcal_igrf_decimal_year(0, 4, 1, 0, 0, R(0), &y), MAGCAL_IGRF_ERR_TIME);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_invalid_inputs),
        cmocka_unit_test(test_status_str),
        cmocka_unit_test(test_entry_points_agree),
        cmocka_unit_test(test_published_values),
        cmocka_unit_test(test_time_linear_and_continuous),
        cmocka_unit_test(test_poles),
        cmocka_unit_test(test_truncation),
        cmocka_unit_test(test_decimal_year),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
