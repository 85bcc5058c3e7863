/* SPDX-License-Identifier: Apache-2.0 */
/**
 * @file magcal_igrf.h
 * @brief IGRF-14 geomagnetic reference field, static memory, flight-usable.
 *
 * Evaluates the International Geomagnetic Reference Field (14th generation,
 * Schmidt semi-normalised spherical harmonics, reference radius 6371.2 km)
 * at a time and a position. Coefficients are linear in time between the
 * 5-year epochs; 2025.0-2030.0 uses the secular variation (the 2030 column
 * of IGRF14.shc is the 2025 model plus 5 years of it). A time outside the
 * compiled epochs is an error (MAGCAL_IGRF_ERR_TIME), never an extrapolation.
 *
 * Build options (magcal/magcal_config.h):
 *  - MAGCAL_IGRF_MAX_DEGREE (1..13): largest degree in the compiled table
 *    (N(N+2) coefficients per epoch); a call may ask any degree 1..it.
 *  - MAGCAL_IGRF_FIRST_EPOCH (1900, 1905, ..., 2025; default 1900): first
 *    compiled epoch. Valid times are then MAGCAL_IGRF_FIRST_EPOCH..2030.0.
 *    The table is int32 in 0.01 nT (exact): 4 * N(N+2) * (number of epochs)
 *    bytes, e.g. 21,060 B for degree 13 from 1900, 2,340 B from 2020.
 *
 * No heap, no recursion, no globals other than the constant coefficient
 * table. The Legendre functions are computed one order m at a time with
 * O(1) state per order, so stack use is small and independent of the degree
 * (see docs/igrf.md for the measured figures).
 *
 * Frames: "NED" is north/east/down; for the geodetic entry point it is the
 * geodetic (WGS84 ellipsoid normal) frame, for the geocentric ones the
 * geocentric (local sphere) frame. ECEF is the Earth-centred Earth-fixed
 * frame (x to lon 0 on the equator, z to the north pole). All fields in nT.
 *
 * Checks, in this order, each with its status: out NULL (ERR_NULL), an input
 * not finite (ERR_NONFINITE), degree (ERR_DEGREE), time (ERR_TIME), latitude
 * or colatitude (ERR_LATITUDE), radius or height (ERR_RADIUS). On any error
 * *out (if not NULL) is set to all zeros. Longitude may be any finite value.
 *
 * Example:
 * @code
 *     magcal_igrf_field_t b;
 *     if (magcal_igrf_geodetic(2025.5f, 51.0f, -1.0f, 500.0f, MAGCAL_IGRF_MAX_DEGREE, &b)
 *         == MAGCAL_IGRF_OK) { use(b.ned_nT, b.f_nT); }
 * @endcode
 */
#ifndef MAGCAL_MAGCAL_IGRF_H
#define MAGCAL_MAGCAL_IGRF_H

#include <stdint.h>

#include "magcal/magcal_config.h"
#include "magcal/magcal_status.h"

#ifdef __cplusplus
extern "C" {
#endif

/* The limits below are double constants; in a float build cast them to
 * magcal_real_t before comparing (-Wdouble-promotion). */

/** Earliest valid decimal year (inclusive). */
#define MAGCAL_IGRF_YEAR_MIN ((double)MAGCAL_IGRF_FIRST_EPOCH)
/** Latest valid decimal year (inclusive): end of the IGRF-14 secular variation. */
#define MAGCAL_IGRF_YEAR_MAX 2030.0
/** IGRF reference radius a (km). */
#define MAGCAL_IGRF_REF_RADIUS_KM 6371.2
/** Smallest accepted geocentric radius (km), about 56 km below the polar surface. */
#define MAGCAL_IGRF_MIN_RADIUS_KM 6300.0
/** Largest accepted geocentric radius (km). */
#define MAGCAL_IGRF_MAX_RADIUS_KM 100000.0
/** Smallest accepted height above the WGS84 ellipsoid (km) for geodetic input. */
#define MAGCAL_IGRF_MIN_HEIGHT_KM (-100.0)

/** The IGRF functions return the codes of magcal/magcal_status.h:
 *  MAGCAL_IGRF_OK (= MAGCAL_OK), MAGCAL_IGRF_ERR_NULL (= MAGCAL_ERR_NULL) and
 *  MAGCAL_IGRF_ERR_* (range -90 .. -99), documented there. */
typedef magcal_status_t magcal_igrf_status_t;

/** Result of an evaluation. */
typedef struct magcal_igrf_field {
    magcal_real_t ned_nT[3];  /**< X north, Y east, Z down (geodetic or geocentric frame, see the function). */
    magcal_real_t ecef_nT[3]; /**< the same vector in ECEF. */
    magcal_real_t f_nT;       /**< total intensity |B|. */
} magcal_igrf_field_t;

/** Field at a geodetic position: WGS84 latitude [-90, 90] and east longitude (deg),
 *  height above the ellipsoid (km). ned_nT is geodetic NED (the geocentric vector
 *  rotated about east by the geodetic-geocentric latitude difference).
 *  Returns MAGCAL_IGRF_OK or one of the errors listed above (file comment). */
magcal_igrf_status_t magcal_igrf_geodetic(magcal_real_t year, magcal_real_t lat_deg, magcal_real_t lon_deg,
                                          magcal_real_t height_km, int degree, magcal_igrf_field_t *out);

/** Field at a geocentric position: radius (km), colatitude [0, 180] and east longitude (deg).
 *  ned_nT is geocentric NED. Returns MAGCAL_IGRF_OK or an error (file comment). */
magcal_igrf_status_t magcal_igrf_geocentric(magcal_real_t year, magcal_real_t radius_km, magcal_real_t colat_deg,
                                            magcal_real_t lon_deg, int degree, magcal_igrf_field_t *out);

/** Field at an ECEF position (km). ned_nT is geocentric NED. At the poles (x = y = 0) the
 *  NED axes are those of longitude 0. Returns MAGCAL_IGRF_OK, MAGCAL_IGRF_ERR_NULL (pos_km
 *  or out NULL) or another error (file comment). */
magcal_igrf_status_t magcal_igrf_ecef(magcal_real_t year, const magcal_real_t pos_km[3], int degree,
                                      magcal_igrf_field_t *out);

/** Decimal year of a UTC calendar date and time (proleptic Gregorian; leap seconds ignored):
 *  year + (elapsed seconds since 1 January 00:00) / (seconds in that year).
 *  Fields: year 1..9999, month 1..12, day 1..days in month, hour 0..23, minute 0..59,
 *  second in [0, 61) (60.x, a leap second, counts as the next minute's first second).
 *  Returns MAGCAL_IGRF_OK, MAGCAL_IGRF_ERR_NULL (decimal_year NULL),
 *  MAGCAL_IGRF_ERR_NONFINITE (second NaN or infinite) or MAGCAL_IGRF_ERR_TIME (a field out
 *  of range). In float builds the result resolves about 0.0001 year (~1 h), which changes
 *  the field by well under 0.1 nT. */
magcal_igrf_status_t magcal_igrf_decimal_year(int year, int month, int day, int hour, int minute, magcal_real_t second,
                                              magcal_real_t *decimal_year);

/* ------------------------------------------------------------------------
 * Inertial frame (src/magcal_igrf_frames.c), for an attitude given against
 * an inertial frame (a star tracker's quaternion, body from J2000).
 *
 * Time is UTC as POSIX microseconds (since 1970-01-01 00:00:00, leap seconds
 * not counted), an integer so that the Earth rotation (0.004 deg per s)
 * keeps its precision in float32 builds. "J2000" is the mean equator and
 * equinox of J2000.0 (within 0.02 arcsec of the GCRF used by star trackers).
 *
 * Earth-rotation model: r_ecef = R3(GMST) P r_j2000, P the IAU 1976
 * precession, GMST the IAU 2006 mean sidereal time (from the Earth rotation
 * angle). Neglected: nutation, the equation of the equinoxes, polar motion,
 * UT1 - UTC; together below 0.01 deg (docs/igrf.md gives each term). Float32
 * builds resolve the rotation to about 1e-6 rad.
 *
 * Each returns MAGCAL_IGRF_OK, MAGCAL_IGRF_ERR_NULL, or MAGCAL_IGRF_ERR_TIME
 * when the time is outside the compiled IGRF epochs (the outputs are then
 * zero, or the identity for a matrix); magcal_igrf_eci also the errors of
 * magcal_igrf_ecef.
 * ------------------------------------------------------------------------ */

/** Decimal year of a POSIX time (UTC microseconds), as magcal_igrf_decimal_year. */
magcal_igrf_status_t magcal_igrf_unix_year(int64_t unix_us, magcal_real_t *decimal_year);

/** Greenwich mean sidereal time (rad, in [0, 2 pi)) at a POSIX time. */
magcal_igrf_status_t magcal_igrf_gmst(int64_t unix_us, magcal_real_t *gmst_rad);

/** Precession matrix P from J2000 to the mean equator and equinox of date:
 *  r_mod = P r_j2000 (row-major). */
magcal_igrf_status_t magcal_igrf_precession(int64_t unix_us, magcal_real_t p[3][3]);

/** Rotation from J2000 to ECEF at a POSIX time: r_ecef = rot r_j2000 (row-major). */
magcal_igrf_status_t magcal_igrf_eci_to_ecef(int64_t unix_us, magcal_real_t rot[3][3]);

/** Result of magcal_igrf_eci. */
typedef struct magcal_igrf_eci_field {
    magcal_real_t eci_nT[3];      /**< the field in J2000 (nT). */
    magcal_real_t ecef_nT[3];     /**< the same vector in ECEF (nT). */
    magcal_real_t pos_ecef_km[3]; /**< the position in ECEF (km). */
    magcal_real_t f_nT;           /**< total intensity |B|. */
} magcal_igrf_eci_field_t;

/** Field at a J2000 position (km) at a POSIX time: the reference vector H
 *  of an attitude-aided calibration whose attitude is body from J2000. */
magcal_igrf_status_t magcal_igrf_eci(int64_t unix_us, const magcal_real_t pos_eci_km[3], int degree,
                                     magcal_igrf_eci_field_t *out);

/** Same as magcal_status_str() ("MAGCAL_IGRF_ERR_TIME"; "MAGCAL_UNKNOWN" for a
 *  value that is no code); kept for existing callers. Never NULL. */
const char *magcal_igrf_status_str(magcal_igrf_status_t status);

#ifdef __cplusplus
}
#endif

#endif /* MAGCAL_MAGCAL_IGRF_H */
