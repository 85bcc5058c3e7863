/* SPDX-License-Identifier: Apache-2.0 */
/* hs_log_utc: the absolute times of the log reader (see hs_log.h): ISO 8601
 * UTC by the shared host_sim time helpers (host_sim/common/hs_time.h), GPS
 * seconds with the leap-second table, and UTC text for the outputs. */
#define _POSIX_C_SOURCE 200809L

#include "hs_log.h"

#include <math.h>
#include <time.h>

#include "hs_time.h"

/* GPS time 0 = 1980-01-06T00:00:00Z in Unix seconds. */
#define HS_GPS_EPOCH_YEAR 1980
#define HS_GPS_EPOCH_DAY 6
#define HS_MS_PER_S 1000.0

/* The UTC dates (year, month; day 1, 00:00:00) right after each leap second
 * inserted since the GPS epoch (IERS Bulletin C; none announced after 2017). */
static const int leap_dates[][2] = {{1981, 7}, {1982, 7}, {1983, 7}, {1985, 7}, {1988, 1}, {1990, 1},
                                    {1991, 1}, {1992, 7}, {1993, 7}, {1994, 7}, {1996, 1}, {1997, 7},
                                    {1999, 1}, {2006, 1}, {2009, 1}, {2012, 7}, {2015, 7}, {2017, 1}};
#define HS_N_LEAPS (sizeof leap_dates / sizeof leap_dates[0])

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

static double gps_epoch_unix(void)
{
    double u = 0.0;
    (void)hs_civil_to_unix(HS_GPS_EPOCH_YEAR, 1, HS_GPS_EPOCH_DAY, 0, 0, 0.0, &u);
    return u;
}

static double leap_unix(size_t k)
{
    double u = 0.0;
    (void)hs_civil_to_unix(leap_dates[k][0], leap_dates[k][1], 1, 0, 0, 0.0, &u);
    return u;
}

/* GPS - UTC = the leap seconds inserted between the GPS epoch and t:
 * at the UTC instant U_k right after leap second k (0-based), GPS time is
 * U_k - E + k + 1, so n(gps) = #{k : gps >= U_k - E + k + 1}. */
int hs_gps_to_unix(double gps_s, double *unix_s)
{
    if (!isfinite(gps_s)) {
        return -1;
    }
    const double e = gps_epoch_unix();
    size_t n = 0;
    for (size_t k = 0; k < HS_N_LEAPS; ++k) {
        n += (gps_s >= leap_unix(k) - e + (double)(k + 1));
    }
    *unix_s = gps_s + e - (double)n;
    return 0;
}

double hs_unix_to_gps(double unix_s)
{
    size_t n = 0;
    for (size_t k = 0; k < HS_N_LEAPS; ++k) {
        n += (unix_s >= leap_unix(k));
    }
    return unix_s - gps_epoch_unix() + (double)n;
}

void hs_format_utc(double unix_s, char *buf, size_t size)
{
    if (!isfinite(unix_s)) {
        snprintf(buf, size, "unknown");
        return;
    }
    double whole = floor(unix_s);
    long ms = lround((unix_s - whole) * HS_MS_PER_S);
    if (ms >= (long)HS_MS_PER_S) {
        whole += 1.0;
        ms = 0;
    }
    const time_t t = (time_t)whole;
    struct tm tm;
    if (gmtime_r(&t, &tm) == NULL) {
        snprintf(buf, size, "unknown");
        return;
    }
    snprintf(buf, size, "%04d-%02d-%02dT%02d:%02d:%02d.%03ldZ", tm.tm_year + 1900, tm.tm_mon + 1, tm.tm_mday,
             tm.tm_hour, tm.tm_min, tm.tm_sec, ms);
}
