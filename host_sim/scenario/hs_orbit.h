/* SPDX-License-Identifier: Apache-2.0 */
/* Orbit of the scenario generator: Keplerian elements with the secular
 * drift of J2 (node, perigee, mean anomaly), Earth rotation by GMST, and
 * the WGS84 geodetic conversion.
 *
 * Frames: "inertial" is the equator and equinox of date, approximated by a
 * rotation of ECEF about the pole by GMST (precession, nutation and polar
 * motion ignored: they change the field seen along the orbit by far less
 * than the sensor noise). UT1 = UTC. Units: km, km/s, rad, s. */
#ifndef HS_ORBIT_H
#define HS_ORBIT_H

#define HS_MU_KM3_S2 398600.4418      /* Earth GM, km^3/s^2 (WGS84/EGM96) */
#define HS_RE_KM 6378.137             /* WGS84 equatorial radius, km */
#define HS_J2 1.08262668e-3           /* Earth J2 (EGM96) */
#define HS_WGS84_F (1.0 / 298.257223563)

typedef struct {
    double a_km;    /* semi-major axis */
    double e;       /* eccentricity, [0, 1) */
    double i_rad;   /* inclination */
    double raan_rad; /* right ascension of the ascending node at epoch */
    double argp_rad; /* argument of perigee at epoch */
    double m0_rad;  /* mean anomaly at epoch */
    int j2;         /* 1: apply the J2 secular rates, 0: two-body */
    /* derived by hs_orbit_init */
    double n_rad_s;     /* two-body mean motion sqrt(mu / a^3) */
    double raan_dot;    /* rad/s */
    double argp_dot;    /* rad/s */
    double m_dot;       /* rad/s (n plus the J2 correction) */
} hs_orbit_t;

/* Compute the derived rates. Returns 0, or -1 for elements out of range
 * (a below the Earth's radius, e outside [0, 1), perigee below the surface). */
int hs_orbit_init(hs_orbit_t *o);

/* Position (km) and velocity (km/s) in the inertial frame t seconds after
 * the epoch. The velocity is that of the osculating two-body orbit of the
 * drifted elements (the small rates of node and perigee are not added). */
void hs_orbit_state(const hs_orbit_t *o, double t_s, double r_km[3], double v_kms[3]);

/* Solve Kepler's equation E - e sin E = M for E (rad). */
double hs_kepler_solve(double m_rad, double e);

/* Greenwich mean sidereal time (IAU 1982, rad in [0, 2 pi)) at a UNIX time. */
double hs_gmst_rad(double unix_s);

/* Rotate a vector between inertial and ECEF frames at a given GMST. */
void hs_inertial_to_ecef(double gmst_rad, const double in[3], double out[3]);
void hs_ecef_to_inertial(double gmst_rad, const double in[3], double out[3]);

/* WGS84 geodetic latitude, longitude (deg) and height (km) of an ECEF position (km). */
void hs_ecef_to_geodetic(const double r_km[3], double *lat_deg, double *lon_deg, double *alt_km);

/* UTC of a UNIX time as "YYYY-MM-DDThh:mm:ss.mmmZ" (rounded to the
 * millisecond; no leap seconds); buf of >= 32 chars. Parsing and decimal
 * years are in host_sim/igrf/hs_time.h. */
void hs_scn_format_utc(double unix_s, char *buf, unsigned long buflen);

#endif
