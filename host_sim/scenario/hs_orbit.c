/* SPDX-License-Identifier: Apache-2.0 */
#include "hs_orbit.h"

#include <math.h>
#include <stdio.h>

#include "hs_vec.h"

#define HS_KEPLER_MAX_ITER 50
#define HS_KEPLER_TOL 1e-15
#define HS_GEODETIC_MAX_ITER 20
#define HS_GEODETIC_TOL 1e-14
#define HS_SECONDS_PER_DAY 86400.0
#define HS_JD_UNIX_EPOCH 2440587.5 /* Julian date of 1970-01-01T00:00:00 */
#define HS_JD_J2000 2451545.0
#define HS_DAYS_PER_CENTURY 36525.0

int hs_orbit_init(hs_orbit_t *o)
{
    if (!(o->a_km > HS_RE_KM) || !(o->e >= 0.0) || !(o->e < 1.0)
        || !(o->a_km * (1.0 - o->e) > HS_RE_KM)) {
        return -1;
    }
    o->n_rad_s = sqrt(HS_MU_KM3_S2 / (o->a_km * o->a_km * o->a_km));
    if (o->j2) {
        /* Secular J2 rates (Vallado, Fundamentals of Astrodynamics, 9-41):
         *   k = 3/2 n J2 (Re/p)^2, p = a (1 - e^2)
         *   dRAAN/dt = -k cos i
         *   dargp/dt = k/2 (5 cos^2 i - 1)
         *   dM/dt    = n + k/2 sqrt(1 - e^2) (3 cos^2 i - 1) */
        const double p = o->a_km * (1.0 - o->e * o->e);
        const double re_p = HS_RE_KM / p;
        const double k = 1.5 * o->n_rad_s * HS_J2 * re_p * re_p;
        const double ci = cos(o->i_rad);
        o->raan_dot = -k * ci;
        o->argp_dot = 0.5 * k * (5.0 * ci * ci - 1.0);
        o->m_dot = o->n_rad_s + 0.5 * k * sqrt(1.0 - o->e * o->e) * (3.0 * ci * ci - 1.0);
    } else {
        o->raan_dot = 0.0;
        o->argp_dot = 0.0;
        o->m_dot = o->n_rad_s;
    }
    return 0;
}

double hs_kepler_solve(double m_rad, double e)
{
    /* Newton on f(E) = E - e sin E - M, f' = 1 - e cos E; start at M
     * (or pi for high e, where M is a poor start). */
    const double m = m_rad - HS_TWO_PI * floor(m_rad / HS_TWO_PI); /* [0, 2 pi) */
    double ecc_anom = (e > 0.8) ? HS_PI : m;
    for (int it = 0; it < HS_KEPLER_MAX_ITER; ++it) {
        const double step = (ecc_anom - e * sin(ecc_anom) - m) / (1.0 - e * cos(ecc_anom));
        ecc_anom -= step;
        if (fabs(step) < HS_KEPLER_TOL) {
            break;
        }
    }
    return ecc_anom;
}

/* out = R3(-angle) v: rotation of v by +angle about z. */
static void rot_z(double angle, const double v[3], double out[3])
{
    const double c = cos(angle), s = sin(angle);
    const double x = c * v[0] - s * v[1];
    const double y = s * v[0] + c * v[1];
    out[0] = x;
    out[1] = y;
    out[2] = v[2];
}

/* out = R1(-angle) v: rotation of v by +angle about x. */
static void rot_x(double angle, const double v[3], double out[3])
{
    const double c = cos(angle), s = sin(angle);
    const double y = c * v[1] - s * v[2];
    const double z = s * v[1] + c * v[2];
    out[0] = v[0];
    out[1] = y;
    out[2] = z;
}

void hs_orbit_state(const hs_orbit_t *o, double t_s, double r_km[3], double v_kms[3])
{
    const double raan = o->raan_rad + o->raan_dot * t_s;
    const double argp = o->argp_rad + o->argp_dot * t_s;
    const double m = o->m0_rad + o->m_dot * t_s;
    const double e = o->e;
    const double ecc_anom = hs_kepler_solve(m, e);
    /* Perifocal position and velocity:
     *   r = a (1 - e cos E), nu = atan2(sqrt(1 - e^2) sin E, cos E - e)
     *   r_pf = r (cos nu, sin nu, 0), v_pf = sqrt(mu/p) (-sin nu, e + cos nu, 0) */
    const double sqrt_1me2 = sqrt(1.0 - e * e);
    const double nu = atan2(sqrt_1me2 * sin(ecc_anom), cos(ecc_anom) - e);
    const double r = o->a_km * (1.0 - e * cos(ecc_anom));
    const double p = o->a_km * (1.0 - e * e);
    const double vs = sqrt(HS_MU_KM3_S2 / p);
    double rp[3] = {r * cos(nu), r * sin(nu), 0.0};
    double vp[3] = {-vs * sin(nu), vs * (e + cos(nu)), 0.0};
    /* Inertial = R3(-RAAN) R1(-i) R3(-argp) perifocal */
    rot_z(argp, rp, rp);
    rot_x(o->i_rad, rp, rp);
    rot_z(raan, rp, r_km);
    rot_z(argp, vp, vp);
    rot_x(o->i_rad, vp, vp);
    rot_z(raan, vp, v_kms);
}

double hs_gmst_rad(double unix_s)
{
    /* IAU 1982 (Aoki et al.), UT1 = UTC:
     *   GMST[s] = 67310.54841 + (876600 h + 8640184.812866) T + 0.093104 T^2 - 6.2e-6 T^3,
     *   T = (JD - 2451545.0) / 36525. */
    const double jd = unix_s / HS_SECONDS_PER_DAY + HS_JD_UNIX_EPOCH;
    const double t = (jd - HS_JD_J2000) / HS_DAYS_PER_CENTURY;
    const double sec = 67310.54841 + (876600.0 * 3600.0 + 8640184.812866) * t
                       + 0.093104 * t * t - 6.2e-6 * t * t * t;
    double g = fmod(sec, HS_SECONDS_PER_DAY) / HS_SECONDS_PER_DAY * HS_TWO_PI;
    if (g < 0.0) {
        g += HS_TWO_PI;
    }
    return g;
}

void hs_inertial_to_ecef(double gmst_rad, const double in[3], double out[3])
{
    rot_z(-gmst_rad, in, out);
}

void hs_ecef_to_inertial(double gmst_rad, const double in[3], double out[3])
{
    rot_z(gmst_rad, in, out);
}

void hs_ecef_to_geodetic(const double r_km[3], double *lat_deg, double *lon_deg, double *alt_km)
{
    /* Fixed-point iteration on the geodetic latitude:
     *   N = a / sqrt(1 - e^2 sin^2 phi), phi = atan2(z + e^2 N sin phi, p),
     * then h = p cos phi + z sin phi - a sqrt(1 - e^2 sin^2 phi) (valid at the poles too). */
    const double a = HS_RE_KM;
    const double e2 = HS_WGS84_F * (2.0 - HS_WGS84_F);
    const double p = hypot(r_km[0], r_km[1]);
    const double z = r_km[2];
    double phi = atan2(z, p * (1.0 - e2));
    for (int it = 0; it < HS_GEODETIC_MAX_ITER; ++it) {
        const double s = sin(phi);
        const double n = a / sqrt(1.0 - e2 * s * s);
        const double next = atan2(z + e2 * n * s, p);
        const double change = fabs(next - phi);
        phi = next;
        if (change < HS_GEODETIC_TOL) {
            break;
        }
    }
    const double s = sin(phi);
    *lat_deg = phi / HS_DEG;
    *lon_deg = atan2(r_km[1], r_km[0]) / HS_DEG;
    *alt_km = p * cos(phi) + z * s - a * sqrt(1.0 - e2 * s * s);
}

/* Calendar date of a day count since 1970-01-01 (proleptic Gregorian; era
 * arithmetic, 400-year cycles of 146097 days, March-based year). */
static void civil_from_days(long long z, long long *y, long long *m, long long *d)
{
    z += 719468;
    const long long era = (z >= 0 ? z : z - 146096) / 146097;
    const long long doe = z - era * 146097;
    const long long yoe = (doe - doe / 1460 + doe / 36524 - doe / 146096) / 365;
    const long long doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    const long long mp = (5 * doy + 2) / 153;
    *d = doy - (153 * mp + 2) / 5 + 1;
    *m = mp < 10 ? mp + 3 : mp - 9;
    *y = yoe + era * 400 + ((*m <= 2) ? 1 : 0);
}

void hs_scn_format_utc(double unix_s, char *buf, unsigned long buflen)
{
    const long long ms_total = llround(unix_s * 1000.0);
    long long days = ms_total / 86400000LL;
    long long ms_day = ms_total % 86400000LL;
    if (ms_day < 0) {
        ms_day += 86400000LL;
        days -= 1;
    }
    long long y, m, d;
    civil_from_days(days, &y, &m, &d);
    snprintf(buf, buflen, "%04lld-%02lld-%02lldT%02lld:%02lld:%02lld.%03lldZ", y, m, d,
             ms_day / 3600000LL, (ms_day / 60000LL) % 60, (ms_day / 1000LL) % 60, ms_day % 1000);
}
