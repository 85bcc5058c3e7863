/* SPDX-License-Identifier: Apache-2.0 */
/* hs_log_utc: ISO 8601 UTC times of the log reader (see hs_log.h), by the
 * shared host_sim time helpers (host_sim/igrf/hs_time.h). */
#include "hs_log.h"

#include "hs_time.h"

int hs_log_parse_utc(const char *text, double *unix_s, double *decimal_year)
{
    double u = 0.0, y = 0.0;
    if (hs_parse_utc(text, &u) != 0 || hs_unix_to_decimal_year(u, &y) != 0) {
        return -1;
    }
    *unix_s = u;
    *decimal_year = y;
    return 0;
}
