/* SPDX-License-Identifier: Apache-2.0 */
/* hs_ref_none: reference field when host_sim is built without IGRF. */
#include "hs_log.h"

int hs_ref_available(void)
{
    return 0;
}

int hs_ref_igrf(double year, double lat_deg, double lon_deg, double alt_km, double *href_nT)
{
    (void)year;
    (void)lat_deg;
    (void)lon_deg;
    (void)alt_km;
    (void)href_nT;
    return -1;
}
