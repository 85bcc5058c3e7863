/* SPDX-License-Identifier: Apache-2.0 */
/* hs_ref_igrf: reference field magnitude from IGRF-14 (magcal_igrf_f64) at
 * a geodetic, an Earth-fixed or an inertial position; the field vector in
 * J2000 or ECEF for an attitude without its own hx,hy,hz (issue 15). */
#include <math.h>
#include <stdint.h>

#include "hs_log.h"

#include "hs_orbit.h"
#include "magcal/magcal_igrf.h"

#define HS_REF_US_PER_S 1.0e6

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

int hs_ref_igrf_vector(double year, double unix_s, int pos_source, const double pos[3], int frame, double h_nT[3],
                       double *f_nT)
{
    magcal_igrf_field_t field;
    magcal_igrf_status_t st;
    if (pos_source == HS_POS_GEODETIC) {
        st = magcal_igrf_geodetic(year, pos[0], pos[1], pos[2], MAGCAL_IGRF_MAX_DEGREE, &field);
    } else {
        double ecef[3];
        if (pos_source == HS_POS_ECI) {
            hs_inertial_to_ecef(hs_gmst_rad(unix_s), pos, ecef);
        } else {
            ecef[0] = pos[0];
            ecef[1] = pos[1];
            ecef[2] = pos[2];
        }
        const magcal_real_t p[3] = {ecef[0], ecef[1], ecef[2]};
        st = magcal_igrf_ecef(year, p, MAGCAL_IGRF_MAX_DEGREE, &field);
    }
    if (st != MAGCAL_IGRF_OK) {
        return (int)st;
    }
    *f_nT = field.f_nT;
    if (frame != HS_ATT_FRAME_J2000) {
        for (int i = 0; i < 3; ++i) {
            h_nT[i] = field.ecef_nT[i];
        }
        return 0;
    }
    /* H_J2000 = R^T H_ECEF, R = magcal_igrf_eci_to_ecef (r_ecef = R r_j2000) */
    magcal_real_t rot[3][3];
    st = magcal_igrf_eci_to_ecef((int64_t)llround(unix_s * HS_REF_US_PER_S), rot);
    if (st != MAGCAL_IGRF_OK) {
        return (int)st;
    }
    for (int i = 0; i < 3; ++i) {
        h_nT[i] = 0.0;
        for (int k = 0; k < 3; ++k) {
            h_nT[i] += rot[k][i] * field.ecef_nT[k];
        }
    }
    return 0;
}
