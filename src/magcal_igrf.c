/* SPDX-License-Identifier: Apache-2.0 */
/* IGRF-14 field evaluation (see include/magcal/magcal_igrf.h).
 *
 * Same source for float and double (magcal_real_t). Precision notes for the
 * float build: coefficients are interpolated from exact integers (0.01 nT)
 * and their epoch difference is formed in integer arithmetic; angles near
 * the poles and the equator are taken from the better-conditioned of sin
 * and cos of an exactly reduced argument; the geodetic/geocentric rotation
 * uses a closed form instead of a difference of two latitudes; the radial
 * factor is (a/r)^(n+2) with a/r close to 1 in LEO. */
#include <math.h>
#include <stddef.h>

#include "magcal/magcal_igrf.h"
#include "magcal_igrf_coeffs.h"

#if MAGCAL_REAL_IS_DOUBLE
#define IGRF_SIN sin
#define IGRF_COS cos
#define IGRF_SQRT sqrt
#define IGRF_FABS fabs
#define IGRF_FLOOR floor
#define IGRF_FMOD fmod
#else
#define IGRF_SIN sinf
#define IGRF_COS cosf
#define IGRF_SQRT sqrtf
#define IGRF_FABS fabsf
#define IGRF_FLOOR floorf
#define IGRF_FMOD fmodf
#endif

#define IGRF_REAL(x) ((magcal_real_t)(x))

#define IGRF_PI 3.14159265358979323846
#define IGRF_DEG_TO_RAD (IGRF_PI / 180.0)
#define IGRF_QUARTER_TURN_DEG 90.0
#define IGRF_HALF_TURN_DEG 180.0
#define IGRF_FULL_TURN_DEG 360.0

/* WGS84 ellipsoid: semi-major axis (km) and flattening; e^2 = f (2 - f). */
#define IGRF_WGS84_A_KM 6378.137
#define IGRF_WGS84_F (1.0 / 298.257223563)
#define IGRF_WGS84_E2 (IGRF_WGS84_F * (2.0 - IGRF_WGS84_F))

/* Calendar. */
#define IGRF_MONTHS 12
#define IGRF_HOURS_PER_DAY 24
#define IGRF_MINUTES_PER_HOUR 60
#define IGRF_SECONDS_PER_MINUTE 60.0
#define IGRF_SECOND_LIMIT 61.0 /* exclusive; 60.x is a leap second */
#define IGRF_CAL_YEAR_MIN 1
#define IGRF_CAL_YEAR_MAX 9999
#define IGRF_DAYS_COMMON_YEAR 365
#define IGRF_DAYS_LEAP_YEAR 366
#define IGRF_FEBRUARY 2

/* Position on the sphere, every angle as its sine and cosine. */
typedef struct igrf_sphere {
    magcal_real_t r_km;
    magcal_real_t cos_th; /* colatitude theta */
    magcal_real_t sin_th; /* >= 0 */
    magcal_real_t cos_ph; /* east longitude phi */
    magcal_real_t sin_ph;
} igrf_sphere_t;

static void igrf_zero(magcal_igrf_field_t *out)
{
    int i;
    if (out == NULL) {
        return;
    }
    for (i = 0; i < 3; ++i) {
        out->ned_nT[i] = IGRF_REAL(0);
        out->ecef_nT[i] = IGRF_REAL(0);
    }
    out->f_nT = IGRF_REAL(0);
}

static magcal_igrf_status_t igrf_fail(magcal_igrf_field_t *out, magcal_igrf_status_t st)
{
    igrf_zero(out);
    return st;
}

/* Checks shared by every entry point, in the documented order after the
 * finiteness checks: degree, then time. */
static magcal_igrf_status_t igrf_check_degree_time(magcal_real_t year, int degree)
{
    if (degree < 1 || degree > MAGCAL_IGRF_MAX_DEGREE) {
        return MAGCAL_IGRF_ERR_DEGREE;
    }
    if (year < IGRF_REAL(MAGCAL_IGRF_YEAR_MIN) || year > IGRF_REAL(MAGCAL_IGRF_YEAR_MAX)) {
        return MAGCAL_IGRF_ERR_TIME;
    }
    return MAGCAL_IGRF_OK;
}

/* Angle in degrees to radians after an exact reduction to (-360, 360) by fmod. */
static magcal_real_t igrf_deg_to_rad(magcal_real_t deg)
{
    return IGRF_FMOD(deg, IGRF_REAL(IGRF_FULL_TURN_DEG)) * IGRF_REAL(IGRF_DEG_TO_RAD);
}

/* Geocentric NED field (nT) of the degree-N model at a time and position.
 *
 * Potential: V = a sum_{n=1}^{N} (a/r)^(n+1) sum_{m=0}^{n}
 *                  (g_nm cos m phi + h_nm sin m phi) P_n^m(cos theta),
 * B = -grad V, hence with f_n = (a/r)^(n+2):
 *   X = -B_theta =  sum f_n sum (g cos m phi + h sin m phi) dP_n^m/dtheta
 *   Y =  B_phi   =  sum f_n sum m (g sin m phi - h cos m phi) P_n^m / sin theta
 *   Z = -B_r     = -sum (n+1) f_n sum (g cos m phi + h sin m phi) P_n^m
 * P_n^m are Schmidt semi-normalised; they are generated one order m at a
 * time (the order-m column needs only its last two values), so the state is
 * O(1) per column and the loop is not recursive. For m >= 1 the column
 * carries V_n^m = P_n^m / sin theta, which is finite at the poles, so Y needs
 * no division. Coefficients: g(t) = g_i + (t - t_i)/5 (g_{i+1} - g_i). */
static void igrf_field_sphere(magcal_real_t year, const igrf_sphere_t *p, int degree, magcal_real_t ned[3])
{
    const magcal_real_t t = p->cos_th;
    const magcal_real_t s = p->sin_th;
    /* f_n = (a/r)^(n+2) * table unit, for n = 1..degree. */
    magcal_real_t fn[MAGCAL_IGRF_MAX_DEGREE + 1];
    magcal_real_t x = IGRF_REAL(0);
    magcal_real_t y = IGRF_REAL(0);
    magcal_real_t z = IGRF_REAL(0);
    /* Sectoral P_{m-1}^{m-1} and its theta derivative, carried across orders. */
    magcal_real_t p_sect = IGRF_REAL(1);
    magcal_real_t dp_sect = IGRF_REAL(0);
    /* cos m phi, sin m phi. */
    magcal_real_t cos_m = IGRF_REAL(1);
    magcal_real_t sin_m = IGRF_REAL(0);
    magcal_real_t u;
    magcal_real_t frac;
    int epoch;
    int n;
    int m;

    /* Time: u = (t - t_0) / step, epoch i = floor(u) (the last interval
     * includes its end, 2030.0), frac = u - i in [0, 1]. */
    u = (year - IGRF_REAL(MAGCAL_IGRF_FIRST_EPOCH)) / IGRF_REAL(MAGCAL_IGRF_EPOCH_STEP);
    epoch = (int)IGRF_FLOOR(u);
    if (epoch > MAGCAL_IGRF_NUM_EPOCHS - 2) {
        epoch = MAGCAL_IGRF_NUM_EPOCHS - 2;
    }
    if (epoch < 0) {
        epoch = 0;
    }
    frac = u - IGRF_REAL(epoch);

    /* f_1 = (a/r)^3 * unit, f_n = f_{n-1} (a/r). */
    {
        const magcal_real_t q = IGRF_REAL(MAGCAL_IGRF_REF_RADIUS_KM) / p->r_km;
        fn[0] = IGRF_REAL(MAGCAL_IGRF_COEFF_UNIT_NT) * q * q;
        for (n = 1; n <= degree; ++n) {
            fn[n] = fn[n - 1] * q;
        }
    }

    for (m = 0; m <= degree; ++m) {
        /* Column seed. m = 0: P_0^0 = 1. m >= 1 (Schmidt):
         *   P_m^m = k_m sin(theta) P_{m-1}^{m-1},
         *   dP_m^m = k_m (cos(theta) P_{m-1}^{m-1} + sin(theta) dP_{m-1}^{m-1}),
         *   k_1 = 1, k_m = sqrt((2m - 1) / (2m)).
         * The column value v is P / w with w = 1 (m = 0) or sin(theta). */
        magcal_real_t v_prev;                 /* v_{n-1} */
        magcal_real_t v_prev2 = IGRF_REAL(0); /* v_{n-2} */
        magcal_real_t dp_prev;                /* dP_{n-1} */
        magcal_real_t dp_prev2 = IGRF_REAL(0);
        magcal_real_t sq_prev = IGRF_REAL(0); /* sqrt((n-1)^2 - m^2) */
        magcal_real_t sw;                     /* sin(theta) * w */
        const magcal_real_t mr = IGRF_REAL(m);
        if (m == 0) {
            v_prev = IGRF_REAL(1);
            dp_prev = IGRF_REAL(0);
            sw = s;
        } else {
            const magcal_real_t k =
                (m == 1) ? IGRF_REAL(1) : IGRF_SQRT((IGRF_REAL(2) * mr - IGRF_REAL(1)) / (IGRF_REAL(2) * mr));
            const magcal_real_t dp_mm = k * (t * p_sect + s * dp_sect);
            v_prev = k * p_sect;
            p_sect = s * v_prev;
            dp_sect = dp_mm;
            dp_prev = dp_mm;
            sw = s * s;
            /* cos m phi = cos (m-1) phi cos phi - sin (m-1) phi sin phi, and sin likewise. */
            {
                const magcal_real_t c_next = cos_m * p->cos_ph - sin_m * p->sin_ph;
                sin_m = sin_m * p->cos_ph + cos_m * p->sin_ph;
                cos_m = c_next;
            }
        }
        for (n = m; n <= degree; ++n) {
            magcal_real_t v_n = v_prev;
            magcal_real_t dp_n = dp_prev;
            if (n > m) {
                /* Recursion in degree at fixed order (v and P alike):
                 *   P_n^m = ((2n-1) cos(theta) P_{n-1}^m - sqrt((n-1)^2-m^2) P_{n-2}^m) / sqrt(n^2-m^2)
                 * and its theta derivative:
                 *   dP_n^m = ((2n-1)(cos(theta) dP_{n-1}^m - sin(theta) P_{n-1}^m)
                 *             - sqrt((n-1)^2-m^2) dP_{n-2}^m) / sqrt(n^2-m^2). */
                const magcal_real_t nr = IGRF_REAL(n);
                const magcal_real_t sq = IGRF_SQRT(nr * nr - mr * mr);
                const magcal_real_t inv_sq = IGRF_REAL(1) / sq; /* one division for both */
                const magcal_real_t odd = IGRF_REAL(2) * nr - IGRF_REAL(1);
                v_n = (odd * t * v_prev - sq_prev * v_prev2) * inv_sq;
                dp_n = (odd * (t * dp_prev - sw * v_prev) - sq_prev * dp_prev2) * inv_sq;
                sq_prev = sq;
                v_prev2 = v_prev;
                dp_prev2 = dp_prev;
                v_prev = v_n;
                dp_prev = dp_n;
            }
            if (n >= 1) {
                const int k = MAGCAL_IGRF_INDEX_G(n, m);
                const int32_t *row_g = magcal_igrf_coeffs[k];
                /* Interpolated coefficient in table units; the epoch
                 * difference is exact in integers. */
                const magcal_real_t g = IGRF_REAL(row_g[epoch]) + frac * IGRF_REAL(row_g[epoch + 1] - row_g[epoch]);
                magcal_real_t a_nm = g * cos_m;
                magcal_real_t b_nm = g * sin_m;
                if (m > 0) {
                    const int32_t *row_h = magcal_igrf_coeffs[k + 1];
                    const magcal_real_t h = IGRF_REAL(row_h[epoch]) + frac * IGRF_REAL(row_h[epoch + 1] - row_h[epoch]);
                    a_nm += h * sin_m;
                    b_nm -= h * cos_m;
                }
                x += fn[n] * a_nm * dp_n;
                if (m == 0) {
                    z -= IGRF_REAL(n + 1) * fn[n] * a_nm * v_n;
                } else {
                    y += fn[n] * mr * b_nm * v_n;
                    z -= IGRF_REAL(n + 1) * fn[n] * a_nm * (s * v_n);
                }
            }
        }
    }
    ned[0] = x;
    ned[1] = y;
    ned[2] = z;
}

/* ECEF components of a geocentric NED vector:
 *   north = (-cos th cos ph, -cos th sin ph,  sin th)
 *   east  = (-sin ph,         cos ph,         0     )
 *   down  = (-sin th cos ph, -sin th sin ph, -cos th) */
static void igrf_ned_to_ecef(const igrf_sphere_t *p, const magcal_real_t ned[3], magcal_real_t ecef[3])
{
    const magcal_real_t hx = -p->cos_th * ned[0] - p->sin_th * ned[2]; /* horizontal-plane radial part */
    ecef[0] = hx * p->cos_ph - p->sin_ph * ned[1];
    ecef[1] = hx * p->sin_ph + p->cos_ph * ned[1];
    ecef[2] = p->sin_th * ned[0] - p->cos_th * ned[2];
}

/* F = |B|. */
static magcal_real_t igrf_norm3(const magcal_real_t v[3])
{
    return IGRF_SQRT(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
}

static magcal_igrf_status_t igrf_finish(magcal_real_t year, const igrf_sphere_t *p, int degree,
                                        magcal_igrf_field_t *out)
{
    if (p->r_km < IGRF_REAL(MAGCAL_IGRF_MIN_RADIUS_KM) || p->r_km > IGRF_REAL(MAGCAL_IGRF_MAX_RADIUS_KM)) {
        return igrf_fail(out, MAGCAL_IGRF_ERR_RADIUS);
    }
    igrf_field_sphere(year, p, degree, out->ned_nT);
    igrf_ned_to_ecef(p, out->ned_nT, out->ecef_nT);
    out->f_nT = igrf_norm3(out->ned_nT);
    return MAGCAL_IGRF_OK;
}

magcal_igrf_status_t magcal_igrf_geocentric(magcal_real_t year, magcal_real_t radius_km, magcal_real_t colat_deg,
                                            magcal_real_t lon_deg, int degree, magcal_igrf_field_t *out)
{
    igrf_sphere_t p;
    magcal_igrf_status_t st;
    magcal_real_t folded;
    magcal_real_t lon_rad;

    if (out == NULL) {
        return MAGCAL_IGRF_ERR_NULL;
    }
    if (!isfinite(year) || !isfinite(radius_km) || !isfinite(colat_deg) || !isfinite(lon_deg)) {
        return igrf_fail(out, MAGCAL_IGRF_ERR_NONFINITE);
    }
    st = igrf_check_degree_time(year, degree);
    if (st != MAGCAL_IGRF_OK) {
        return igrf_fail(out, st);
    }
    if (colat_deg < IGRF_REAL(0) || colat_deg > IGRF_REAL(IGRF_HALF_TURN_DEG)) {
        return igrf_fail(out, MAGCAL_IGRF_ERR_LATITUDE);
    }
    /* sin theta from the folded angle min(theta, 180 - theta) (exact 0 at
     * both poles, never negative); cos theta = sin(90 - theta) (exact 0 on
     * the equator). */
    folded = (colat_deg > IGRF_REAL(IGRF_QUARTER_TURN_DEG)) ? IGRF_REAL(IGRF_HALF_TURN_DEG) - colat_deg : colat_deg;
    p.sin_th = IGRF_SIN(igrf_deg_to_rad(folded));
    p.cos_th = IGRF_SIN(igrf_deg_to_rad(IGRF_REAL(IGRF_QUARTER_TURN_DEG) - colat_deg));
    lon_rad = igrf_deg_to_rad(lon_deg);
    p.sin_ph = IGRF_SIN(lon_rad);
    p.cos_ph = IGRF_COS(lon_rad);
    p.r_km = radius_km;
    return igrf_finish(year, &p, degree, out);
}

magcal_igrf_status_t magcal_igrf_ecef(magcal_real_t year, const magcal_real_t pos_km[3], int degree,
                                      magcal_igrf_field_t *out)
{
    igrf_sphere_t p;
    magcal_igrf_status_t st;
    magcal_real_t rho;

    if (out == NULL) {
        return MAGCAL_IGRF_ERR_NULL;
    }
    if (pos_km == NULL) {
        return igrf_fail(out, MAGCAL_IGRF_ERR_NULL);
    }
    if (!isfinite(year) || !isfinite(pos_km[0]) || !isfinite(pos_km[1]) || !isfinite(pos_km[2])) {
        return igrf_fail(out, MAGCAL_IGRF_ERR_NONFINITE);
    }
    st = igrf_check_degree_time(year, degree);
    if (st != MAGCAL_IGRF_OK) {
        return igrf_fail(out, st);
    }
    /* rho = sqrt(x^2 + y^2), r = sqrt(rho^2 + z^2); sin th = rho / r,
     * cos th = z / r; cos ph = x / rho, sin ph = y / rho (lon 0 on the axis).
     * x and y are scaled by m = max(|x|, |y|) first: near the polar axis
     * x^2 + y^2 would underflow and cos ph, sin ph would not be a unit pair. */
    {
        const magcal_real_t ax = IGRF_FABS(pos_km[0]), ay = IGRF_FABS(pos_km[1]);
        const magcal_real_t m = (ax > ay) ? ax : ay;
        if (m > IGRF_REAL(0)) {
            const magcal_real_t xs = pos_km[0] / m, ys = pos_km[1] / m;
            const magcal_real_t h = IGRF_SQRT(xs * xs + ys * ys);
            rho = m * h;
            p.cos_ph = xs / h;
            p.sin_ph = ys / h;
        } else {
            rho = IGRF_REAL(0);
            p.cos_ph = IGRF_REAL(1);
            p.sin_ph = IGRF_REAL(0);
        }
    }
    p.r_km = IGRF_SQRT(rho * rho + pos_km[2] * pos_km[2]);
    if (p.r_km < IGRF_REAL(MAGCAL_IGRF_MIN_RADIUS_KM) || p.r_km > IGRF_REAL(MAGCAL_IGRF_MAX_RADIUS_KM)) {
        return igrf_fail(out, MAGCAL_IGRF_ERR_RADIUS);
    }
    p.sin_th = rho / p.r_km;
    p.cos_th = pos_km[2] / p.r_km;
    return igrf_finish(year, &p, degree, out);
}

magcal_igrf_status_t magcal_igrf_geodetic(magcal_real_t year, magcal_real_t lat_deg, magcal_real_t lon_deg,
                                          magcal_real_t height_km, int degree, magcal_igrf_field_t *out)
{
    igrf_sphere_t p;
    magcal_igrf_status_t st;
    magcal_real_t sin_lat;
    magcal_real_t cos_lat;
    magcal_real_t lon_rad;
    magcal_real_t n_km;
    magcal_real_t rho;
    magcal_real_t zc;
    magcal_real_t sin_psi;
    magcal_real_t cos_psi;
    magcal_real_t ned_c[3];

    if (out == NULL) {
        return MAGCAL_IGRF_ERR_NULL;
    }
    if (!isfinite(year) || !isfinite(lat_deg) || !isfinite(lon_deg) || !isfinite(height_km)) {
        return igrf_fail(out, MAGCAL_IGRF_ERR_NONFINITE);
    }
    st = igrf_check_degree_time(year, degree);
    if (st != MAGCAL_IGRF_OK) {
        return igrf_fail(out, st);
    }
    if (lat_deg < -IGRF_REAL(IGRF_QUARTER_TURN_DEG) || lat_deg > IGRF_REAL(IGRF_QUARTER_TURN_DEG)) {
        return igrf_fail(out, MAGCAL_IGRF_ERR_LATITUDE);
    }
    if (height_km < IGRF_REAL(MAGCAL_IGRF_MIN_HEIGHT_KM)) {
        return igrf_fail(out, MAGCAL_IGRF_ERR_RADIUS);
    }
    /* sin lat directly (exact 0 on the equator), cos lat = sin(90 - |lat|)
     * (exact 0 at the poles, never negative). */
    sin_lat = IGRF_SIN(igrf_deg_to_rad(lat_deg));
    cos_lat = IGRF_SIN(igrf_deg_to_rad(IGRF_REAL(IGRF_QUARTER_TURN_DEG) - IGRF_FABS(lat_deg)));
    lon_rad = igrf_deg_to_rad(lon_deg);
    p.sin_ph = IGRF_SIN(lon_rad);
    p.cos_ph = IGRF_COS(lon_rad);

    /* WGS84 geodetic -> geocentric (meridian plane):
     *   N = a / sqrt(1 - e^2 sin^2 lat),
     *   rho = (N + h) cos lat,  z = (N (1 - e^2) + h) sin lat,  r = sqrt(rho^2 + z^2),
     *   sin th = rho / r,  cos th = z / r. */
    n_km = IGRF_REAL(IGRF_WGS84_A_KM) / IGRF_SQRT(IGRF_REAL(1) - IGRF_REAL(IGRF_WGS84_E2) * sin_lat * sin_lat);
    rho = (n_km + height_km) * cos_lat;
    zc = (n_km * IGRF_REAL(1.0 - IGRF_WGS84_E2) + height_km) * sin_lat;
    p.r_km = IGRF_SQRT(rho * rho + zc * zc);
    p.sin_th = rho / p.r_km;
    p.cos_th = zc / p.r_km;

    st = igrf_finish(year, &p, degree, out);
    if (st != MAGCAL_IGRF_OK) {
        return st;
    }
    /* Rotation about east by psi = lat - geocentric latitude, in closed form
     * (no difference of nearly equal angles):
     *   sin psi = e^2 N sin lat cos lat / r,  cos psi = (N + h - e^2 N sin^2 lat) / r,
     *   X = X_c cos psi + Z_c sin psi,  Z = Z_c cos psi - X_c sin psi. */
    sin_psi = IGRF_REAL(IGRF_WGS84_E2) * n_km * sin_lat * cos_lat / p.r_km;
    cos_psi = (n_km + height_km - IGRF_REAL(IGRF_WGS84_E2) * n_km * sin_lat * sin_lat) / p.r_km;
    ned_c[0] = out->ned_nT[0];
    ned_c[1] = out->ned_nT[1];
    ned_c[2] = out->ned_nT[2];
    out->ned_nT[0] = ned_c[0] * cos_psi + ned_c[2] * sin_psi;
    out->ned_nT[1] = ned_c[1];
    out->ned_nT[2] = ned_c[2] * cos_psi - ned_c[0] * sin_psi;
    return MAGCAL_IGRF_OK;
}

static int igrf_is_leap(int year)
{
    return (year % 4 == 0 && year % 100 != 0) || (year % 400 == 0);
}

magcal_igrf_status_t magcal_igrf_decimal_year(int year, int month, int day, int hour, int minute, magcal_real_t second,
                                              magcal_real_t *decimal_year)
{
    static const int days_in_month[IGRF_MONTHS] = {31, 28, 31, 30, 31, 30, 31, 31, 30, 31, 30, 31};
    int leap;
    int month_days;
    int doy = 0;
    int i;
    magcal_real_t day_frac;
    magcal_real_t year_days;

    if (decimal_year == NULL) {
        return MAGCAL_IGRF_ERR_NULL;
    }
    if (!isfinite(second)) {
        return MAGCAL_IGRF_ERR_NONFINITE;
    }
    if (year < IGRF_CAL_YEAR_MIN || year > IGRF_CAL_YEAR_MAX || month < 1 || month > IGRF_MONTHS) {
        return MAGCAL_IGRF_ERR_TIME;
    }
    leap = igrf_is_leap(year);
    month_days = days_in_month[month - 1] + ((month == IGRF_FEBRUARY && leap) ? 1 : 0);
    if (day < 1 || day > month_days || hour < 0 || hour >= IGRF_HOURS_PER_DAY || minute < 0 ||
        minute >= IGRF_MINUTES_PER_HOUR || second < IGRF_REAL(0) || second >= IGRF_REAL(IGRF_SECOND_LIMIT)) {
        return MAGCAL_IGRF_ERR_TIME;
    }
    for (i = 1; i < month; ++i) {
        doy += days_in_month[i - 1] + ((i == IGRF_FEBRUARY && leap) ? 1 : 0);
    }
    doy += day - 1;
    /* decimal year = year + (day of year - 1 + (h + (min + s/60)/60)/24) / days in year. */
    day_frac = (IGRF_REAL(hour) +
                (IGRF_REAL(minute) + second / IGRF_REAL(IGRF_SECONDS_PER_MINUTE)) / IGRF_REAL(IGRF_MINUTES_PER_HOUR)) /
               IGRF_REAL(IGRF_HOURS_PER_DAY);
    year_days = IGRF_REAL(leap ? IGRF_DAYS_LEAP_YEAR : IGRF_DAYS_COMMON_YEAR);
    *decimal_year = IGRF_REAL(year) + (IGRF_REAL(doy) + day_frac) / year_days;
    return MAGCAL_IGRF_OK;
}

const char *magcal_igrf_status_str(magcal_igrf_status_t status)
{
    return magcal_status_str(status);
}
