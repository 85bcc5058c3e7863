/* SPDX-License-Identifier: Apache-2.0 */
/* hs_ref_igrf: reference field magnitude from IGRF-14 (magcal_igrf_f64) at
 * a geodetic, an Earth-fixed or an inertial position. */
#include "hs_log.h"

#include "hs_orbit.h"
#include "magcal/magcal_igrf.h"

int hs_ref_igrf(double year, double lat_deg, double lon_deg, double alt_km, double *href_nT)
{
    magcal_igrf_field_t field;
    magcal_igrf_status_t st =
        magcal_igrf_geodetic(year, lat_deg, lon_deg, alt_km, MAGCAL_IGRF_MAX_DEGREE, &field);
    if (st != MAGCAL_IGRF_OK) {
        return (int)st;
    }
    *href_nT = field.f_nT;
    return 0;
}

int hs_ref_igrf_ecef(double year, const double pos_km[3], double *href_nT)
{
    magcal_igrf_field_t field;
    const magcal_real_t p[3] = {pos_km[0], pos_km[1], pos_km[2]};
    magcal_igrf_status_t st = magcal_igrf_ecef(year, p, MAGCAL_IGRF_MAX_DEGREE, &field);
    if (st != MAGCAL_IGRF_OK) {
        return (int)st;
    }
    *href_nT = field.f_nT;
    return 0;
}

int hs_ref_igrf_eci(double year, double unix_s, const double pos_km[3], double *href_nT)
{
    /* the generator's Earth rotation (host_sim/scenario/hs_orbit.c):
     * r_ecef = Rz(-GMST(UTC)) r_eci, GMST of IAU 1982 with UT1 = UTC */
    double ecef[3];
    hs_inertial_to_ecef(hs_gmst_rad(unix_s), pos_km, ecef);
    return hs_ref_igrf_ecef(year, ecef, href_nT);
}
