/* SPDX-License-Identifier: Apache-2.0 */
/* Fuzz harness of the IGRF component (include/magcal/magcal_igrf.h): the
 * three evaluation entry points and magcal_igrf_decimal_year with inputs
 * inside, at the edges of and outside their documented domains. Checked:
 * the documented status for each domain violation, in the documented order
 * of the checks; *out all zeros on error; on success a finite field whose
 * magnitude matches its NED and ECEF vectors. The inertial-frame functions
 * (magcal_igrf_eci, _eci_to_ecef, _unix_year): a documented status, zero
 * (identity) outputs on error, an orthonormal rotation, and a J2000 field of
 * the ECEF field's length at a position of the same radius. See
 * docs/reliability.md. */
#include "fuzz_igrf.h"

#include <float.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "magcal/magcal_igrf.h"
#include "fuzz_real.h"

/* Largest plausible intensity anywhere above the surface (nT): the field at
 * the poles is below 70,000 nT. */
#define FZ_IGRF_MAX_NT 100000.0
/* Agreement of f_nT with |ned| and |ecef| (relative; float flavour). */
#define FZ_IGRF_NORM_TOL 1e-4
/* Heights (km) that are certainly within the radius limit for geodetic input. */
#define FZ_IGRF_SAFE_HEIGHT_KM 90000.0
/* Heights (km) above which the 6300 km radius limit cannot refuse a point:
 * the polar radius is 6356.75 km. */
#define FZ_IGRF_POLAR_SAFE_KM (-56.0)

/* A value in [lo, hi] (mostly), at an edge of it, or anything. */
static magcal_real_t value(fz_reader_t *r, double lo, double hi)
{
    const uint8_t sel = fz_u8(r);
    if (sel < 150u) {
        return real_of(fz_unit(r, lo, hi));
    }
    if (sel < 220u) {
        const double edge = (sel & 1u) ? hi : lo;
        return real_of(edge + (double)(int8_t)fz_u8(r) * ldexp(1.0, -(int)(fz_u8(r) % 40u)));
    }
    switch (sel % 6u) {
    case 0: return real_of(NAN);
    case 1: return real_of(INFINITY);
    case 2: return real_of(-INFINITY);
    case 3: return real_of(fz_raw_double(r));
    case 4: return real_of(1e30);
    default: return real_of(-1e30);
    }
}

static int all_zero(const magcal_igrf_field_t *f)
{
    for (int i = 0; i < 3; ++i) {
        if (f->ned_nT[i] != 0 || f->ecef_nT[i] != 0) {
            return 0;
        }
    }
    return f->f_nT == 0;
}

static int is_fin(magcal_real_t v)
{
    return isfinite(d_of(v));
}

static int check_result(const char *what, magcal_igrf_status_t st, magcal_igrf_status_t expect, int any_ok,
                        const magcal_igrf_field_t *out, fz_fail_t *fail)
{
    if (strcmp(magcal_igrf_status_str(st), "MAGCAL_IGRF_UNKNOWN") == 0) {
        return fz_fail(fail, "%s returned the unnamed status %d", what, (int)st);
    }
    if (expect != MAGCAL_IGRF_OK && st != expect) {
        return fz_fail(fail, "%s returned %s, the documented check order gives %s", what,
                       magcal_igrf_status_str(st), magcal_igrf_status_str(expect));
    }
    if (expect == MAGCAL_IGRF_OK && !any_ok && st != MAGCAL_IGRF_OK) {
        return fz_fail(fail, "%s refused valid input: %s", what, magcal_igrf_status_str(st));
    }
    if (st != MAGCAL_IGRF_OK) {
        return all_zero(out) ? 0 : fz_fail(fail, "%s returned %s but *out is not all zeros", what,
                                             magcal_igrf_status_str(st));
    }
    double ned = 0.0, ecef = 0.0;
    for (int i = 0; i < 3; ++i) {
        if (!is_fin(out->ned_nT[i]) || !is_fin(out->ecef_nT[i])) {
            return fz_fail(fail, "%s: non-finite field component", what);
        }
        ned += d_of(out->ned_nT[i]) * d_of(out->ned_nT[i]);
        ecef += d_of(out->ecef_nT[i]) * d_of(out->ecef_nT[i]);
    }
    const double f = d_of(out->f_nT);
    if (!(f > 0.0) || !(f < FZ_IGRF_MAX_NT)) {
        return fz_fail(fail, "%s: intensity %g nT", what, f);
    }
    if (fabs(sqrt(ned) - f) > FZ_IGRF_NORM_TOL * f || fabs(sqrt(ecef) - f) > FZ_IGRF_NORM_TOL * f) {
        return fz_fail(fail, "%s: f %.9g, |ned| %.9g, |ecef| %.9g", what, f, sqrt(ned), sqrt(ecef));
    }
    return 0;
}

/* First failing documented check, in the documented order, given the
 * degree, year and whether the position checks fail (lat: latitude or
 * colatitude, rad: radius or height). */
static magcal_igrf_status_t expected(int nonfinite, int degree, magcal_real_t year, int lat_bad, int rad_bad)
{
    if (nonfinite) {
        return MAGCAL_IGRF_ERR_NONFINITE;
    }
    if (degree < 1 || degree > MAGCAL_IGRF_MAX_DEGREE) {
        return MAGCAL_IGRF_ERR_DEGREE;
    }
    if (d_of(year) < MAGCAL_IGRF_YEAR_MIN || d_of(year) > MAGCAL_IGRF_YEAR_MAX) {
        return MAGCAL_IGRF_ERR_TIME;
    }
    if (lat_bad) {
        return MAGCAL_IGRF_ERR_LATITUDE;
    }
    if (rad_bad) {
        return MAGCAL_IGRF_ERR_RADIUS;
    }
    return MAGCAL_IGRF_OK;
}

/* POSIX microseconds of the compiled IGRF range: 1900.0 (-2,208,988,800 s)
 * to 2030.0 (1,893,456,000 s). */
#define FZ_UNIX_S_1900 (-2208988800.0)
#define FZ_UNIX_S_2030 1893456000.0
/* Orthonormality of the rotation (float flavour rounding). */
#define FZ_ROT_TOL 1e-5
/* The inertial-frame case is chosen by a selector byte from this value up,
 * so the older cases keep their inputs. */
#define FZ_FRAMES_SEL 240u

static int64_t unix_time(fz_reader_t *r)
{
    const uint8_t sel = fz_u8(r);
    if (sel < 200u) {
        return (int64_t)(fz_unit(r, FZ_UNIX_S_1900, FZ_UNIX_S_2030) * 1e6) + (int64_t)(int32_t)fz_u16(r);
    }
    if (sel < 240u) {
        const double edge = (sel & 1u) ? FZ_UNIX_S_2030 : FZ_UNIX_S_1900;
        return (int64_t)(edge * 1e6) + (int64_t)(int16_t)fz_u16(r) * 1000000;
    }
    return (int64_t)fz_u64(r);
}

static int frames_call(fz_reader_t *r, int degree, fz_fail_t *fail)
{
    const int64_t t = unix_time(r);
    magcal_real_t pos[3];
    double r2 = 0.0;
    for (int i = 0; i < 3; ++i) {
        pos[i] = value(r, -60000.0, 60000.0);
        r2 += d_of(pos[i]) * d_of(pos[i]);
    }
    magcal_real_t rot[3][3];
    memset(rot, 0x5A, sizeof rot);
    const magcal_igrf_status_t rs = magcal_igrf_eci_to_ecef(t, rot);
    if (rs != MAGCAL_IGRF_OK && rs != MAGCAL_IGRF_ERR_TIME) {
        return fz_fail(fail, "eci_to_ecef returned %s", magcal_igrf_status_str(rs));
    }
    for (int i = 0; i < 3; ++i) {
        for (int j = 0; j < 3; ++j) {
            double dot = 0.0;
            for (int k = 0; k < 3; ++k) {
                dot += d_of(rot[i][k]) * d_of(rot[j][k]);
            }
            const double want = (i == j) ? 1.0 : 0.0;
            if (rs == MAGCAL_IGRF_OK ? !(fabs(dot - want) < FZ_ROT_TOL) : d_of(rot[i][j]) != want) {
                return fz_fail(fail, "eci_to_ecef(%lld) %s: row %d . row %d = %g", (long long)t,
                               magcal_igrf_status_str(rs), i, j, dot);
            }
        }
    }
    magcal_igrf_eci_field_t out;
    memset(&out, 0x5A, sizeof out);
    const magcal_igrf_status_t st = magcal_igrf_eci(t, pos, degree, &out);
    const int nf = !is_fin(pos[0]) || !is_fin(pos[1]) || !is_fin(pos[2]);
    if (strcmp(magcal_igrf_status_str(st), "MAGCAL_IGRF_UNKNOWN") == 0) {
        return fz_fail(fail, "eci returned the unnamed status %d", (int)st);
    }
    if (nf && st != MAGCAL_IGRF_ERR_NONFINITE) {
        return fz_fail(fail, "eci with a non-finite position returned %s", magcal_igrf_status_str(st));
    }
    if (!nf && rs == MAGCAL_IGRF_ERR_TIME && st != MAGCAL_IGRF_ERR_TIME) {
        return fz_fail(fail, "eci at a time eci_to_ecef refuses returned %s", magcal_igrf_status_str(st));
    }
    if (st != MAGCAL_IGRF_OK) {
        for (int i = 0; i < 3; ++i) {
            if (out.eci_nT[i] != 0 || out.ecef_nT[i] != 0 || out.pos_ecef_km[i] != 0) {
                return fz_fail(fail, "eci returned %s but out is not all zeros", magcal_igrf_status_str(st));
            }
        }
        return (out.f_nT == 0) ? 0 : fz_fail(fail, "eci returned %s with f %g", magcal_igrf_status_str(st),
                                             d_of(out.f_nT));
    }
    double e2 = 0.0, c2 = 0.0, p2 = 0.0;
    for (int i = 0; i < 3; ++i) {
        e2 += d_of(out.eci_nT[i]) * d_of(out.eci_nT[i]);
        c2 += d_of(out.ecef_nT[i]) * d_of(out.ecef_nT[i]);
        p2 += d_of(out.pos_ecef_km[i]) * d_of(out.pos_ecef_km[i]);
    }
    const double f = d_of(out.f_nT);
    if (!(f > 0.0) || !(f < FZ_IGRF_MAX_NT) || fabs(sqrt(e2) - f) > FZ_IGRF_NORM_TOL * f ||
        fabs(sqrt(c2) - f) > FZ_IGRF_NORM_TOL * f || fabs(sqrt(p2) - sqrt(r2)) > FZ_IGRF_NORM_TOL * sqrt(r2)) {
        return fz_fail(fail, "eci(%lld): f %.9g, |eci| %.9g, |ecef| %.9g, |pos| %.9g of %.9g", (long long)t, f,
                       sqrt(e2), sqrt(c2), sqrt(p2), sqrt(r2));
    }
    return 0;
}

static int one_call(fz_reader_t *r, fz_fail_t *fail)
{
    magcal_igrf_field_t out;
    memset(&out, 0x5A, sizeof out);
    const uint8_t which = fz_u8(r);
    const magcal_real_t year = value(r, MAGCAL_IGRF_YEAR_MIN, MAGCAL_IGRF_YEAR_MAX);
    const uint8_t dsel = fz_u8(r);
    const int degree = (dsel < 200u) ? 1 + dsel % MAGCAL_IGRF_MAX_DEGREE : (int)(int8_t)fz_u8(r);
    if (which >= FZ_FRAMES_SEL) {
        return frames_call(r, degree, fail);
    }
    switch (which % 4u) {
    case 0: {
        const magcal_real_t lat = value(r, -90.0, 90.0);
        const magcal_real_t lon = value(r, -180.0, 180.0);
        const magcal_real_t h = value(r, MAGCAL_IGRF_MIN_HEIGHT_KM, 2000.0);
        const int nf = !is_fin(year) || !is_fin(lat) || !is_fin(lon) || !is_fin(h);
        const int lat_bad = fabs(d_of(lat)) > 90.0;
        const int rad_bad = d_of(h) < MAGCAL_IGRF_MIN_HEIGHT_KM;
        /* Near the poles the 6300 km radius limit also refuses heights
         * between -100 and about -56 km (the header's MIN_HEIGHT alone does
         * not say so): no expectation there. */
        const int rad_unknown = d_of(h) > FZ_IGRF_SAFE_HEIGHT_KM || d_of(h) < FZ_IGRF_POLAR_SAFE_KM;
        const magcal_igrf_status_t exp = expected(nf, degree, year, lat_bad, rad_bad);
        const magcal_igrf_status_t st = magcal_igrf_geodetic(year, lat, lon, h, degree, &out);
        return check_result("geodetic", st, exp, exp == MAGCAL_IGRF_OK && rad_unknown, &out, fail);
    }
    case 1: {
        const magcal_real_t rad = value(r, MAGCAL_IGRF_MIN_RADIUS_KM, MAGCAL_IGRF_MAX_RADIUS_KM);
        const magcal_real_t colat = value(r, 0.0, 180.0);
        const magcal_real_t lon = value(r, -180.0, 540.0);
        const int nf = !is_fin(year) || !is_fin(rad) || !is_fin(colat) || !is_fin(lon);
        const int lat_bad = d_of(colat) < 0.0 || d_of(colat) > 180.0;
        const int rad_bad = d_of(rad) < MAGCAL_IGRF_MIN_RADIUS_KM || d_of(rad) > MAGCAL_IGRF_MAX_RADIUS_KM;
        const magcal_igrf_status_t exp = expected(nf, degree, year, lat_bad, rad_bad);
        const magcal_igrf_status_t st = magcal_igrf_geocentric(year, rad, colat, lon, degree, &out);
        return check_result("geocentric", st, exp, 0, &out, fail);
    }
    case 2: {
        magcal_real_t pos[3];
        double r2 = 0.0;
        for (int i = 0; i < 3; ++i) {
            pos[i] = value(r, -60000.0, 60000.0);
            r2 += d_of(pos[i]) * d_of(pos[i]);
        }
        const int nf = !is_fin(year) || !is_fin(pos[0]) || !is_fin(pos[1]) || !is_fin(pos[2]);
        const double radius = sqrt(r2);
        /* the radius is computed in magcal_real_t: no expectation within
         * rounding of the limits */
        const double tol = 1e-5;
        const int rad_bad = radius < MAGCAL_IGRF_MIN_RADIUS_KM * (1.0 - tol) ||
                            radius > MAGCAL_IGRF_MAX_RADIUS_KM * (1.0 + tol);
        const int near = !rad_bad && (radius < MAGCAL_IGRF_MIN_RADIUS_KM * (1.0 + tol) ||
                                      radius > MAGCAL_IGRF_MAX_RADIUS_KM * (1.0 - tol));
        const magcal_igrf_status_t exp = expected(nf, degree, year, 0, rad_bad);
        const magcal_igrf_status_t st = magcal_igrf_ecef(year, pos, degree, &out);
        if (getenv("FZ_VERBOSE") != NULL) {
            fprintf(stderr, "ecef(%.17g, {%.17g, %.17g, %.17g}, %d) = %s\n", d_of(year), d_of(pos[0]), d_of(pos[1]),
                    d_of(pos[2]), degree, magcal_igrf_status_str(st));
        }
        /* Known finding F6 (docs/reliability.md): within sqrt(REAL_MIN) km
         * of the polar axis x^2 + y^2 underflows and the longitude is
         * wrong. FZ_TOLERATE=F6 skips such points. */
#if MAGCAL_REAL_IS_DOUBLE
        const double axis_tiny = sqrt(DBL_MIN) * 1e3;
#else
        const double axis_tiny = sqrt((double)FLT_MIN) * 1e3;
#endif
        const double rho_exact = hypot(d_of(pos[0]), d_of(pos[1]));
        const char *t = getenv("FZ_TOLERATE");
        if (rho_exact < axis_tiny && rho_exact > 0.0 && t != NULL && strstr(t, "F6") != NULL) {
            return 0;
        }
        if (exp == MAGCAL_IGRF_OK && near) {
            return check_result("ecef", st, exp, st == MAGCAL_IGRF_OK || st == MAGCAL_IGRF_ERR_RADIUS, &out, fail);
        }
        return check_result("ecef", st, exp, 0, &out, fail);
    }
    default: {
        const int y = (int)(int16_t)fz_u16(r);
        const int mo = (int)(int8_t)fz_u8(r) % 14;
        const int d = (int)(int8_t)fz_u8(r) % 33;
        const int hh = (int)(int8_t)fz_u8(r) % 25;
        const int mi = (int)(int8_t)fz_u8(r) % 61;
        const magcal_real_t s = value(r, 0.0, 61.0);
        magcal_real_t dy = (magcal_real_t)-1;
        const magcal_igrf_status_t st = magcal_igrf_decimal_year(y, mo, d, hh, mi, s, &dy);
        if (strcmp(magcal_igrf_status_str(st), "MAGCAL_IGRF_UNKNOWN") == 0) {
            return fz_fail(fail, "decimal_year returned the unnamed status %d", (int)st);
        }
        static const int mdays[12] = {31, 28, 31, 30, 31, 30, 31, 31, 30, 31, 30, 31};
        const int leap = (y % 4 == 0 && y % 100 != 0) || y % 400 == 0;
        const int valid_date = y >= 1 && y <= 9999 && mo >= 1 && mo <= 12 && d >= 1 &&
                               d <= mdays[mo >= 1 && mo <= 12 ? mo - 1 : 0] + (mo == 2 && leap) && hh >= 0 &&
                               hh <= 23 && mi >= 0 && mi <= 59;
        if (!is_fin(s)) {
            if (st != MAGCAL_IGRF_ERR_NONFINITE && st != MAGCAL_IGRF_ERR_TIME) {
                return fz_fail(fail, "decimal_year with second %g returned %s", d_of(s), magcal_igrf_status_str(st));
            }
            return 0;
        }
        const int valid = valid_date && d_of(s) >= 0.0 && d_of(s) < 61.0;
        if (valid != (st == MAGCAL_IGRF_OK)) {
            return fz_fail(fail, "decimal_year(%d-%d-%d %d:%d:%.9g) returned %s", y, mo, d, hh, mi, d_of(s),
                           magcal_igrf_status_str(st));
        }
        /* within the year (a leap second at the very end may reach y + 1) */
        if (st == MAGCAL_IGRF_OK && !(d_of(dy) >= (double)y - 1e-3 && d_of(dy) <= (double)y + 1.0 + 1e-3)) {
            return fz_fail(fail, "decimal_year(%d-%d-%d %d:%d:%.9g) = %.9g", y, mo, d, hh, mi, d_of(s), d_of(dy));
        }
        return 0;
    }
    }
}

int fz_igrf_run(const uint8_t *data, size_t size, fz_fail_t *fail)
{
    fz_reader_t rd;
    fz_reader_init(&rd, data, size);
    fail->msg[0] = '\0';
    /* out NULL is the first check */
    if (magcal_igrf_geodetic((magcal_real_t)NAN, 0, 0, 0, 0, NULL) != MAGCAL_IGRF_ERR_NULL) {
        return fz_fail(fail, "geodetic with out NULL did not return MAGCAL_IGRF_ERR_NULL first");
    }
    for (int call = 0; call < 64 && fz_left(&rd) > 0; ++call) {
        if (one_call(&rd, fail)) {
            return 1;
        }
    }
    return 0;
}

#ifdef FZ_LIBFUZZER
int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    fz_fail_t fail;
    if (fz_igrf_run(data, size, &fail) != 0) {
        fprintf(stderr, "fuzz_igrf invariant failed: %s\n", fail.msg);
        abort();
    }
    return 0;
}
#endif
