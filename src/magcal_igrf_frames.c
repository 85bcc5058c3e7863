/* SPDX-License-Identifier: Apache-2.0 */
/* Inertial and Earth-fixed frames for the IGRF component
 * (include/magcal/magcal_igrf.h): the Earth-rotation model, UTC time as
 * POSIX microseconds, and the field in the J2000 frame.
 *
 * Model: r_ecef = R3(GMST) P r_j2000, with P the IAU 1976 precession from
 * J2000 to the mean equator and equinox of date and GMST the IAU 2006
 * Greenwich mean sidereal time (the Earth rotation angle plus the
 * precession in right ascension). Neglected, with their largest size:
 * nutation (17.2" in longitude, 9.2" in obliquity), the equation of the
 * equinoxes (1.2 s of time), polar motion (0.5"), UT1 - UTC (0.9 s, 13.5")
 * and TT - UTC in the precession (69 s: 1e-4"); together below 0.01 deg.
 *
 * Float32 care: the time is split into whole days and the fraction of a
 * day in integers before any conversion, and the Earth rotation of the
 * whole days is reduced modulo one turn in integer arithmetic, so the angle
 * keeps 1e-7 of a turn (0.04") for any date in the IGRF range. */
#include <math.h>
#include <stddef.h>

#include "magcal/magcal_igrf.h"

#if MAGCAL_REAL_IS_DOUBLE
#define FR_SIN sin
#define FR_COS cos
#define FR_FLOOR floor
#else
#define FR_SIN sinf
#define FR_COS cosf
#define FR_FLOOR floorf
#endif

#define FR_REAL(x) ((magcal_real_t)(x))
#define FR_TWO_PI 6.28318530717958647692
#define FR_ARCSEC_TO_RAD (FR_TWO_PI / 1296000.0)

#define US_PER_MS 1000
#define MS_PER_DAY 86400000
#define US_PER_DAY ((int64_t)MS_PER_DAY * US_PER_MS)
#define SECONDS_PER_MINUTE 60
#define SECONDS_PER_HOUR 3600
#define US_PER_S 1000000
#define DAYS_PER_CENTURY 36525.0
/* POSIX time of J2000.0 as UT1 (2000-01-01 12:00:00): 10,957.5 days after 1970. */
#define UNIX_US_J2000 ((int64_t)946728000 * US_PER_S)
/* Beyond this the day count is meaningless for the IGRF (and the integer
 * arithmetic below stays far from overflow). */
#define UNIX_US_LIMIT INT64_C(1152921504606846976) /* 2^60 */

/* Earth rotation angle (IERS 2003): ERA = 2 pi (0.7790572732640 + 1.00273781191135448 Du),
 * Du = UT1 days from J2000. The excess rate 0.00273781191135448 turns per day
 * is split as 2737811911 / 10^12 (applied to whole days in integers) plus
 * 3.5448e-13 (the rest, applied in floating point). */
#define ERA_AT_J2000_TURNS 0.7790572732640
#define ERA_EXCESS_PER_DAY 0.00273781191135448
#define ERA_EXCESS_INT 2737811911
#define ERA_EXCESS_INT_SCALE 1000000000000
#define ERA_EXCESS_INT_DIV 1000 /* ERA_EXCESS_INT_SCALE / this fits an int32 */
#define ERA_EXCESS_INT_DIV_SCALE 1000000000.0
#define ERA_EXCESS_REST 3.5448e-13

/* GMST = ERA + (0.014506 + 4612.156534 t + 1.3915817 t^2 - 0.00000044 t^3
 *        - 0.000029956 t^4 - 0.0000000368 t^5)", t in Julian centuries (IAU 2006). */
#define GMST_C0 0.014506
#define GMST_C1 4612.156534
#define GMST_C2 1.3915817
#define GMST_C3 (-0.00000044)
#define GMST_C4 (-0.000029956)
#define GMST_C5 (-0.0000000368)

/* IAU 1976 precession angles from J2000 (arcsec, t in Julian centuries):
 *   zeta  = 2306.2181 t + 0.30188 t^2 + 0.017998 t^3
 *   z     = 2306.2181 t + 1.09468 t^2 + 0.018203 t^3
 *   theta = 2004.3109 t - 0.42665 t^2 - 0.041833 t^3 */
#define PREC_ZETA_1 2306.2181
#define PREC_ZETA_2 0.30188
#define PREC_ZETA_3 0.017998
#define PREC_Z_2 1.09468
#define PREC_Z_3 0.018203
#define PREC_THETA_1 2004.3109
#define PREC_THETA_2 (-0.42665)
#define PREC_THETA_3 (-0.041833)

/* Civil calendar (days from 1970-01-01 to a Gregorian date). */
#define CIV_EPOCH_SHIFT 719468 /* days from 0000-03-01 to 1970-01-01 */
#define CIV_DAYS_PER_ERA 146097
#define CIV_YEARS_PER_ERA 400
#define CIV_DAYS_4Y 1460
#define CIV_DAYS_100Y 36524
#define CIV_DAYS_YEAR 365
#define CIV_MONTH_DAYS_NUM 153
#define CIV_MARCH_BASED 10
#define CIV_MONTHS 12
#define CIV_MARCH 3
#define CIV_FEBRUARY 2

/* Whole days and microseconds of the day of t_us after the epoch (floor). */
static void split_days(int64_t t_us, int64_t *days, int64_t *rem_us)
{
    int64_t d = t_us / US_PER_DAY;
    int64_t r = t_us % US_PER_DAY;
    if (r < 0) {
        r += US_PER_DAY;
        d -= 1;
    }
    *days = d;
    *rem_us = r;
}

/* Fraction of a day of rem_us in [0, US_PER_DAY), through int32 only. */
static magcal_real_t day_fraction(int64_t rem_us)
{
    const int32_t ms = (int32_t)(rem_us / US_PER_MS);
    const int32_t us = (int32_t)(rem_us % US_PER_MS);
    return (FR_REAL(ms) + FR_REAL(us) / FR_REAL(US_PER_MS)) / FR_REAL(MS_PER_DAY);
}

static magcal_real_t frac_turn(magcal_real_t t)
{
    return t - FR_FLOOR(t);
}

/* Julian centuries since J2000.0 (UT1, also used for TT). */
static magcal_real_t centuries(int64_t days, magcal_real_t fday)
{
    const int32_t d32 = (int32_t)days;
    return (FR_REAL(d32) + fday) / FR_REAL(DAYS_PER_CENTURY);
}

/* Gregorian date of days after 1970-01-01 (Hinnant's civil calendar). */
static void civil_date(int64_t days, int *year, int *month, int *day)
{
    const int64_t z = days + CIV_EPOCH_SHIFT;
    const int64_t era = (z >= 0 ? z : z - (CIV_DAYS_PER_ERA - 1)) / CIV_DAYS_PER_ERA;
    const int64_t doe = z - era * CIV_DAYS_PER_ERA;
    const int64_t yoe = (doe - doe / CIV_DAYS_4Y + doe / CIV_DAYS_100Y - doe / (CIV_DAYS_PER_ERA - 1)) / CIV_DAYS_YEAR;
    const int64_t doy = doe - (CIV_DAYS_YEAR * yoe + yoe / 4 - yoe / 100);
    const int64_t mp = (5 * doy + 2) / CIV_MONTH_DAYS_NUM;
    const int64_t m = (mp < CIV_MARCH_BASED) ? mp + CIV_MARCH : mp - (CIV_MONTHS - CIV_MARCH);
    *day = (int)(doy - (CIV_MONTH_DAYS_NUM * mp + 2) / 5 + 1);
    *month = (int)m;
    *year = (int)(yoe + era * CIV_YEARS_PER_ERA + ((m <= CIV_FEBRUARY) ? 1 : 0));
}

magcal_igrf_status_t magcal_igrf_unix_year(int64_t unix_us, magcal_real_t *decimal_year)
{
    if (decimal_year == NULL) {
        return MAGCAL_IGRF_ERR_NULL;
    }
    if (unix_us > UNIX_US_LIMIT || unix_us < -UNIX_US_LIMIT) {
        *decimal_year = FR_REAL(0);
        return MAGCAL_IGRF_ERR_TIME;
    }
    int64_t days, rem;
    split_days(unix_us, &days, &rem);
    int y, mo, d;
    civil_date(days, &y, &mo, &d);
    const int32_t s = (int32_t)(rem / US_PER_S);
    const int32_t us = (int32_t)(rem % US_PER_S);
    const magcal_real_t sec = FR_REAL(s % SECONDS_PER_MINUTE) + FR_REAL(us) / FR_REAL(US_PER_S);
    return magcal_igrf_decimal_year(y, mo, d, (int)(s / SECONDS_PER_HOUR),
                                    (int)((s % SECONDS_PER_HOUR) / SECONDS_PER_MINUTE), sec, decimal_year);
}

/* The time checks every frame function makes: the IGRF range. */
static magcal_igrf_status_t check_time(int64_t unix_us)
{
    magcal_real_t year;
    const magcal_igrf_status_t st = magcal_igrf_unix_year(unix_us, &year);
    if (st != MAGCAL_IGRF_OK) {
        return st;
    }
    if (year < FR_REAL(MAGCAL_IGRF_YEAR_MIN) || year > FR_REAL(MAGCAL_IGRF_YEAR_MAX)) {
        return MAGCAL_IGRF_ERR_TIME;
    }
    return MAGCAL_IGRF_OK;
}

/* GMST (rad, in [0, 2 pi)) of days and fday after J2000.0 UT1. */
static magcal_real_t gmst_of(int64_t days, magcal_real_t fday)
{
    /* ERA: the whole days' excess rotation modulo one turn in integers
     * (days * 2737811911 mod 10^12), the rest in floating point. */
    int64_t whole = (days * ERA_EXCESS_INT) % ERA_EXCESS_INT_SCALE;
    if (whole < 0) {
        whole += ERA_EXCESS_INT_SCALE;
    }
    const magcal_real_t excess_days =
        FR_REAL((int32_t)(whole / ERA_EXCESS_INT_DIV)) / FR_REAL(ERA_EXCESS_INT_DIV_SCALE) +
        FR_REAL((int32_t)days) * FR_REAL(ERA_EXCESS_REST);
    const magcal_real_t turns = frac_turn(FR_REAL(ERA_AT_J2000_TURNS) + frac_turn(excess_days) +
                                          fday * (FR_REAL(1) + FR_REAL(ERA_EXCESS_PER_DAY)));
    const magcal_real_t t = centuries(days, fday);
    const magcal_real_t poly_arcsec =
        FR_REAL(GMST_C0) +
        t * (FR_REAL(GMST_C1) +
             t * (FR_REAL(GMST_C2) + t * (FR_REAL(GMST_C3) + t * (FR_REAL(GMST_C4) + t * FR_REAL(GMST_C5)))));
    const magcal_real_t g = turns + poly_arcsec * FR_REAL(FR_ARCSEC_TO_RAD / FR_TWO_PI);
    return frac_turn(g) * FR_REAL(FR_TWO_PI);
}

magcal_igrf_status_t magcal_igrf_gmst(int64_t unix_us, magcal_real_t *gmst_rad)
{
    if (gmst_rad == NULL) {
        return MAGCAL_IGRF_ERR_NULL;
    }
    *gmst_rad = FR_REAL(0);
    const magcal_igrf_status_t st = check_time(unix_us);
    if (st != MAGCAL_IGRF_OK) {
        return st;
    }
    int64_t days, rem;
    split_days(unix_us - UNIX_US_J2000, &days, &rem);
    *gmst_rad = gmst_of(days, day_fraction(rem));
    return MAGCAL_IGRF_OK;
}

/* Frame rotations (the frame turns by a, a vector's components change):
 *   R2(a) = [[c, 0, -s], [0, 1, 0], [s, 0, c]],  R3(a) = [[c, s, 0], [-s, c, 0], [0, 0, 1]]. */
static void mat_r3(magcal_real_t a, magcal_real_t m[3][3])
{
    const magcal_real_t c = FR_COS(a), s = FR_SIN(a);
    m[0][0] = c;
    m[0][1] = s;
    m[0][2] = FR_REAL(0);
    m[1][0] = -s;
    m[1][1] = c;
    m[1][2] = FR_REAL(0);
    m[2][0] = FR_REAL(0);
    m[2][1] = FR_REAL(0);
    m[2][2] = FR_REAL(1);
}

static void mat_r2(magcal_real_t a, magcal_real_t m[3][3])
{
    const magcal_real_t c = FR_COS(a), s = FR_SIN(a);
    m[0][0] = c;
    m[0][1] = FR_REAL(0);
    m[0][2] = -s;
    m[1][0] = FR_REAL(0);
    m[1][1] = FR_REAL(1);
    m[1][2] = FR_REAL(0);
    m[2][0] = s;
    m[2][1] = FR_REAL(0);
    m[2][2] = c;
}

/* out = a b (out may not alias a or b). */
static void mat_mul(const magcal_real_t a[3][3], const magcal_real_t b[3][3], magcal_real_t out[3][3])
{
    for (int i = 0; i < 3; ++i) {
        for (int j = 0; j < 3; ++j) {
            out[i][j] = a[i][0] * b[0][j] + a[i][1] * b[1][j] + a[i][2] * b[2][j];
        }
    }
}

/* P = R3(-z) R2(theta) R3(-zeta) (IAU 1976 angles above). */
static void precession_of(magcal_real_t t, magcal_real_t p[3][3])
{
    const magcal_real_t k = FR_REAL(FR_ARCSEC_TO_RAD);
    const magcal_real_t zeta = t * (FR_REAL(PREC_ZETA_1) + t * (FR_REAL(PREC_ZETA_2) + t * FR_REAL(PREC_ZETA_3))) * k;
    const magcal_real_t z = t * (FR_REAL(PREC_ZETA_1) + t * (FR_REAL(PREC_Z_2) + t * FR_REAL(PREC_Z_3))) * k;
    const magcal_real_t theta =
        t * (FR_REAL(PREC_THETA_1) + t * (FR_REAL(PREC_THETA_2) + t * FR_REAL(PREC_THETA_3))) * k;
    magcal_real_t a[3][3], b[3][3], ab[3][3];
    mat_r3(-z, a);
    mat_r2(theta, b);
    mat_mul(a, b, ab);
    mat_r3(-zeta, a);
    mat_mul(ab, a, p);
}

magcal_igrf_status_t magcal_igrf_precession(int64_t unix_us, magcal_real_t p[3][3])
{
    if (p == NULL) {
        return MAGCAL_IGRF_ERR_NULL;
    }
    const magcal_igrf_status_t st = check_time(unix_us);
    if (st != MAGCAL_IGRF_OK) {
        mat_r3(FR_REAL(0), p);
        return st;
    }
    int64_t days, rem;
    split_days(unix_us - UNIX_US_J2000, &days, &rem);
    precession_of(centuries(days, day_fraction(rem)), p);
    return MAGCAL_IGRF_OK;
}

magcal_igrf_status_t magcal_igrf_eci_to_ecef(int64_t unix_us, magcal_real_t rot[3][3])
{
    if (rot == NULL) {
        return MAGCAL_IGRF_ERR_NULL;
    }
    const magcal_igrf_status_t st = check_time(unix_us);
    if (st != MAGCAL_IGRF_OK) {
        mat_r3(FR_REAL(0), rot);
        return st;
    }
    int64_t days, rem;
    split_days(unix_us - UNIX_US_J2000, &days, &rem);
    const magcal_real_t fday = day_fraction(rem);
    magcal_real_t p[3][3], e[3][3];
    precession_of(centuries(days, fday), p);
    mat_r3(gmst_of(days, fday), e);
    mat_mul(e, p, rot);
    return MAGCAL_IGRF_OK;
}

static void eci_zero(magcal_igrf_eci_field_t *out)
{
    for (int i = 0; i < 3; ++i) {
        out->eci_nT[i] = FR_REAL(0);
        out->ecef_nT[i] = FR_REAL(0);
        out->pos_ecef_km[i] = FR_REAL(0);
    }
    out->f_nT = FR_REAL(0);
}

magcal_igrf_status_t magcal_igrf_eci(int64_t unix_us, const magcal_real_t pos_eci_km[3], int degree,
                                     magcal_igrf_eci_field_t *out)
{
    if (out == NULL) {
        return MAGCAL_IGRF_ERR_NULL;
    }
    eci_zero(out);
    if (pos_eci_km == NULL) {
        return MAGCAL_IGRF_ERR_NULL;
    }
    if (!isfinite(pos_eci_km[0]) || !isfinite(pos_eci_km[1]) || !isfinite(pos_eci_km[2])) {
        return MAGCAL_IGRF_ERR_NONFINITE;
    }
    magcal_real_t rot[3][3];
    magcal_igrf_status_t st = magcal_igrf_eci_to_ecef(unix_us, rot);
    if (st != MAGCAL_IGRF_OK) {
        return st;
    }
    magcal_real_t year;
    st = magcal_igrf_unix_year(unix_us, &year);
    if (st != MAGCAL_IGRF_OK) {
        return st;
    }
    magcal_real_t pos[3];
    for (int i = 0; i < 3; ++i) {
        pos[i] = rot[i][0] * pos_eci_km[0] + rot[i][1] * pos_eci_km[1] + rot[i][2] * pos_eci_km[2];
    }
    magcal_igrf_field_t f;
    st = magcal_igrf_ecef(year, pos, degree, &f);
    if (st != MAGCAL_IGRF_OK) {
        return st;
    }
    /* B_eci = R^T B_ecef (R is a rotation). */
    for (int i = 0; i < 3; ++i) {
        out->eci_nT[i] = rot[0][i] * f.ecef_nT[0] + rot[1][i] * f.ecef_nT[1] + rot[2][i] * f.ecef_nT[2];
        out->ecef_nT[i] = f.ecef_nT[i];
        out->pos_ecef_km[i] = pos[i];
    }
    out->f_nT = f.f_nT;
    return MAGCAL_IGRF_OK;
}
