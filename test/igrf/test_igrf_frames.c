/* SPDX-License-Identifier: Apache-2.0 */
/* IGRF component, inertial frames: the sidereal time and the precession
 * against the IAU SOFA test values (t_sofa_c.c: iauGmst06 and iauPmat76),
 * POSIX time to decimal year, the J2000-to-ECEF rotation (orthonormal, a
 * sidereal day brings it back, the pole stays put), the field in J2000
 * against magcal_igrf_ecef, and the error statuses. No file access: also
 * runs on emulated targets. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include <cmocka.h>

#include "magcal/magcal_igrf.h"

#define R(x) ((magcal_real_t)(x))
#define US_PER_S INT64_C(1000000)
#define SEC_PER_DAY 86400.0
/* Modified Julian date of the POSIX epoch 1970-01-01. */
#define MJD_UNIX_EPOCH 40587.0

/* Angles and matrix entries: double agrees with SOFA to its formula
 * differences (1e-9 rad: the split of the Earth-rotation rate); float32 to
 * its resolution of the day fraction and the trigonometry. */
#if MAGCAL_REAL_IS_DOUBLE
#define ANGLE_TOL 1e-9
#define MAT_TOL 1e-12
#define UNIT_TOL 1e-14
#define FIELD_TOL_NT 1e-6
#else
#define ANGLE_TOL 2e-6
#define MAT_TOL 2e-7
#define UNIT_TOL 5e-7
#define FIELD_TOL_NT 0.2
#endif

static int64_t unix_of_mjd(double mjd)
{
    return (int64_t)llround((mjd - MJD_UNIX_EPOCH) * SEC_PER_DAY * 1e6);
}

static double wrap_pi(double a)
{
    const double two_pi = 6.28318530717958647692;
    while (a > two_pi / 2.0) {
        a -= two_pi;
    }
    while (a < -two_pi / 2.0) {
        a += two_pi;
    }
    return a;
}

/* iauGmst06(2400000.5, 53736.0, 2400000.5, 53736.0) = 1.754174971870091203 rad
 * (UT1 = TT = 2006-01-01 00:00). */
static void test_gmst_sofa(void **state)
{
    (void)state;
    magcal_real_t g = R(-1);
    assert_int_equal(magcal_igrf_gmst(unix_of_mjd(53736.0), &g), MAGCAL_IGRF_OK);
    assert_true(fabs(wrap_pi((double)g - 1.754174971870091203)) < ANGLE_TOL);
}

/* At J2000.0 (2000-01-01 12:00 UT1) GMST = 280.46061837504 deg (IAU 1982
 * and IAU 2006 agree there to 0.015 arcsec). */
static void test_gmst_j2000(void **state)
{
    (void)state;
    magcal_real_t g = R(-1);
    assert_int_equal(magcal_igrf_gmst(INT64_C(946728000) * US_PER_S, &g), MAGCAL_IGRF_OK);
    const double expect = 280.46061837504 * 3.14159265358979323846 / 180.0;
    assert_true(fabs(wrap_pi((double)g - expect)) < 1e-7 + ANGLE_TOL);
}

/* A mean sidereal day (86164.0905 s) turns the Earth by one turn: the
 * rotation comes back to within the rate's precession term. */
static void test_sidereal_day(void **state)
{
    (void)state;
    const int64_t t0 = unix_of_mjd(60755.25); /* 2025-03-20 06:00 */
    const int64_t t1 = t0 + (int64_t)llround(86164.0905 * 1e6);
    magcal_real_t g0, g1;
    assert_int_equal(magcal_igrf_gmst(t0, &g0), MAGCAL_IGRF_OK);
    assert_int_equal(magcal_igrf_gmst(t1, &g1), MAGCAL_IGRF_OK);
    assert_true(fabs(wrap_pi((double)g1 - (double)g0)) < 1e-6 + ANGLE_TOL);
    /* and a quarter of a day turns it by a quarter turn of the Earth
     * rotation angle (1.00273781191135448 turns per day) and the precession
     * in right ascension (4612.157" per century) */
    const int64_t tq = t0 + INT64_C(21600) * US_PER_S;
    magcal_real_t gq;
    assert_int_equal(magcal_igrf_gmst(tq, &gq), MAGCAL_IGRF_OK);
    const double expect =
        0.25 * 1.00273781191135448 * 6.28318530717958647692 + 0.25 / 36525.0 * 4612.156534 / 206264.80624709636;
    assert_true(fabs(wrap_pi((double)gq - (double)g0 - expect)) < 1e-7 + ANGLE_TOL);
}

/* iauPmat76(2400000.5, 50123.9999). */
static void test_precession_sofa(void **state)
{
    (void)state;
    static const double expect[3][3] = {
        {0.9999995504328350733, 0.8696632209480960785e-3, 0.3779153474959888345e-3},
        {-0.8696632209485112192e-3, 0.9999996218428560614, -0.1643284776111886407e-6},
        {-0.3779153474950335077e-3, -0.1643306746147366896e-6, 0.9999999285899790119},
    };
    magcal_real_t p[3][3];
    assert_int_equal(magcal_igrf_precession(unix_of_mjd(50123.9999), p), MAGCAL_IGRF_OK);
    for (int i = 0; i < 3; ++i) {
        for (int j = 0; j < 3; ++j) {
            assert_true(fabs((double)p[i][j] - expect[i][j]) < MAT_TOL);
        }
    }
}

static void test_unix_year(void **state)
{
    (void)state;
    magcal_real_t y = R(0);
    /* 2025-03-20 00:00 UTC: day 78 of 365 */
    assert_int_equal(magcal_igrf_unix_year(INT64_C(1742428800) * US_PER_S, &y), MAGCAL_IGRF_OK);
    assert_true(fabs((double)y - (2025.0 + 78.0 / 365.0)) < 1e-4);
    /* 2024-12-31 12:00 UTC, a leap year: 365.5 of 366 days */
    assert_int_equal(magcal_igrf_unix_year(INT64_C(1735646400) * US_PER_S, &y), MAGCAL_IGRF_OK);
    assert_true(fabs((double)y - (2024.0 + 365.5 / 366.0)) < 1e-4);
    /* before 1970: 1969-07-20 20:17:40 UTC */
    assert_int_equal(magcal_igrf_unix_year(INT64_C(-14182940) * US_PER_S, &y), MAGCAL_IGRF_OK);
    const double doy = 200.0 + (20.0 + 17.0 / 60.0 + 40.0 / 3600.0) / 24.0;
    assert_true(fabs((double)y - (1969.0 + doy / 365.0)) < 1e-4);
    assert_int_equal(magcal_igrf_unix_year(INT64_MAX, &y), MAGCAL_IGRF_ERR_TIME);
    assert_int_equal(magcal_igrf_unix_year(INT64_MIN, &y), MAGCAL_IGRF_ERR_TIME);
    assert_int_equal(magcal_igrf_unix_year(0, NULL), MAGCAL_IGRF_ERR_NULL);
}

/* The rotation is orthonormal with determinant 1, keeps the pole within the
 * precession of date (z axis tilted by theta), and its transpose undoes it. */
static void test_rotation_properties(void **state)
{
    (void)state;
    magcal_real_t r[3][3];
    assert_int_equal(magcal_igrf_eci_to_ecef(unix_of_mjd(60755.0), r), MAGCAL_IGRF_OK);
    for (int i = 0; i < 3; ++i) {
        for (int j = 0; j < 3; ++j) {
            double d = 0.0;
            for (int k = 0; k < 3; ++k) {
                d += (double)r[i][k] * (double)r[j][k];
            }
            assert_true(fabs(d - (i == j ? 1.0 : 0.0)) < UNIT_TOL * 4.0);
        }
    }
    double m[3][3];
    for (int i = 0; i < 3; ++i) {
        for (int j = 0; j < 3; ++j) {
            m[i][j] = (double)r[i][j];
        }
    }
    const double det = m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1]) -
                       m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0]) +
                       m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0]);
    assert_true(fabs(det - 1.0) < UNIT_TOL * 8.0);
    /* ECEF z in J2000 is the third row: the pole of date, 25 years of
     * precession (2004" per century in theta) from J2000's. */
    const double tilt = hypot((double)r[2][0], (double)r[2][1]);
    const double theta = sin(2004.3109 * 0.2522 / 206264.806);
    assert_true(fabs(tilt - theta) < 1e-6);
}

/* The J2000 field is the ECEF field of the rotated position, rotated back. */
static void test_field_eci(void **state)
{
    (void)state;
    const int64_t t = unix_of_mjd(60755.5);
    const magcal_real_t pos[3] = {R(4000), R(-3500), R(4100)};
    magcal_igrf_eci_field_t e;
    assert_int_equal(magcal_igrf_eci(t, pos, MAGCAL_IGRF_MAX_DEGREE, &e), MAGCAL_IGRF_OK);
    magcal_real_t r[3][3], year;
    assert_int_equal(magcal_igrf_eci_to_ecef(t, r), MAGCAL_IGRF_OK);
    assert_int_equal(magcal_igrf_unix_year(t, &year), MAGCAL_IGRF_OK);
    magcal_real_t pe[3];
    for (int i = 0; i < 3; ++i) {
        pe[i] = r[i][0] * pos[0] + r[i][1] * pos[1] + r[i][2] * pos[2];
        assert_true(fabs((double)pe[i] - (double)e.pos_ecef_km[i]) < 1e-3);
    }
    magcal_igrf_field_t f;
    assert_int_equal(magcal_igrf_ecef(year, pe, MAGCAL_IGRF_MAX_DEGREE, &f), MAGCAL_IGRF_OK);
    double n2 = 0.0;
    for (int i = 0; i < 3; ++i) {
        const double back = (double)r[0][i] * (double)f.ecef_nT[0] + (double)r[1][i] * (double)f.ecef_nT[1] +
                            (double)r[2][i] * (double)f.ecef_nT[2];
        assert_true(fabs(back - (double)e.eci_nT[i]) < FIELD_TOL_NT);
        assert_true(fabs((double)f.ecef_nT[i] - (double)e.ecef_nT[i]) < FIELD_TOL_NT);
        n2 += (double)e.eci_nT[i] * (double)e.eci_nT[i];
    }
    assert_true(fabs(sqrt(n2) - (double)e.f_nT) < 1e-5 * (double)e.f_nT);
    assert_true(e.f_nT > R(20000) && e.f_nT < R(65000));
}

static void test_errors(void **state)
{
    (void)state;
    magcal_real_t r[3][3], g;
    magcal_igrf_eci_field_t e;
    const magcal_real_t pos[3] = {R(7000), R(0), R(0)};
    const int64_t ok = unix_of_mjd(60755.0);
    const int64_t late = unix_of_mjd(62502.0 + 366.0); /* 2031 */
    assert_int_equal(magcal_igrf_eci_to_ecef(late, r), MAGCAL_IGRF_ERR_TIME);
    assert_true(r[0][0] == R(1) && r[0][1] == R(0) && r[2][2] == R(1));
    assert_int_equal(magcal_igrf_gmst(late, &g), MAGCAL_IGRF_ERR_TIME);
    assert_true(g == R(0));
    assert_int_equal(magcal_igrf_precession(late, r), MAGCAL_IGRF_ERR_TIME);
    assert_int_equal(magcal_igrf_eci_to_ecef(ok, NULL), MAGCAL_IGRF_ERR_NULL);
    assert_int_equal(magcal_igrf_gmst(ok, NULL), MAGCAL_IGRF_ERR_NULL);
    assert_int_equal(magcal_igrf_precession(ok, NULL), MAGCAL_IGRF_ERR_NULL);
    assert_int_equal(magcal_igrf_eci(ok, pos, MAGCAL_IGRF_MAX_DEGREE, NULL), MAGCAL_IGRF_ERR_NULL);
    assert_int_equal(magcal_igrf_eci(ok, NULL, MAGCAL_IGRF_MAX_DEGREE, &e), MAGCAL_IGRF_ERR_NULL);
    assert_true(e.f_nT == R(0));
    const magcal_real_t bad[3] = {R(7000), (magcal_real_t)NAN, R(0)};
    assert_int_equal(magcal_igrf_eci(ok, bad, MAGCAL_IGRF_MAX_DEGREE, &e), MAGCAL_IGRF_ERR_NONFINITE);
    assert_int_equal(magcal_igrf_eci(late, pos, MAGCAL_IGRF_MAX_DEGREE, &e), MAGCAL_IGRF_ERR_TIME);
    assert_int_equal(magcal_igrf_eci(ok, pos, 0, &e), MAGCAL_IGRF_ERR_DEGREE);
    const magcal_real_t inside[3] = {R(100), R(0), R(0)};
    assert_int_equal(magcal_igrf_eci(ok, inside, MAGCAL_IGRF_MAX_DEGREE, &e), MAGCAL_IGRF_ERR_RADIUS);
    assert_true(e.f_nT == R(0) && e.eci_nT[0] == R(0));
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_gmst_sofa),       cmocka_unit_test(test_gmst_j2000),
        cmocka_unit_test(test_sidereal_day),    cmocka_unit_test(test_precession_sofa),
        cmocka_unit_test(test_unix_year),       cmocka_unit_test(test_rotation_properties),
        cmocka_unit_test(test_field_eci),       cmocka_unit_test(test_errors),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
