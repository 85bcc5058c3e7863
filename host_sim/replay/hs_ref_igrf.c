/* SPDX-License-Identifier: Apache-2.0 */
/* hs_ref_igrf: reference field magnitude from IGRF-14 (magcal_igrf_f64). */
#include "hs_log.h"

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
