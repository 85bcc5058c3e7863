/* SPDX-License-Identifier: Apache-2.0 */
/* hs_time: UTC strings, Unix seconds and decimal years for host_sim (host
 * code, double precision). Library `hostsim_common` (host_sim/common), used
 * by every host_sim command.
 *
 * Conventions: proleptic Gregorian calendar, years 1..9999; Unix seconds
 * count from 1970-01-01T00:00:00Z without leap seconds (POSIX time); a
 * decimal year is Y + (seconds since Y-01-01T00:00:00Z) / (seconds in Y),
 * the same definition as magcal_igrf_decimal_year(). */
#ifndef HS_TIME_H
#define HS_TIME_H

/* Parse an ISO 8601 UTC time into Unix seconds. Accepted:
 *   YYYY-MM-DD
 *   YYYY-MM-DDTHH:MM[:SS[.fff...]][Z | z | +HH:MM | -HH:MM | +HHMM | -HHMM]
 * ('T' may also be a single space). Without a zone the time is UTC; an
 * offset is subtracted (12:00+02:00 is 10:00Z). Seconds 60.x (a leap second)
 * are accepted and counted as the first second of the next minute.
 * Returns 0, or -1 (and leaves *unix_seconds alone) for anything else,
 * including trailing characters and out-of-range fields (e.g. 2023-02-29). */
int hs_parse_utc(const char *s, double *unix_seconds);

/* Unix seconds of a calendar UTC time; fields as in hs_parse_utc (second in
 * [0, 61)). Returns 0, or -1 for an invalid field. */
int hs_civil_to_unix(int year, int month, int day, int hour, int minute, double second,
                     double *unix_seconds);

/* Decimal year of a Unix time (years 1..9999). Returns 0, or -1 if out of range or not finite. */
int hs_unix_to_decimal_year(double unix_seconds, double *decimal_year);

/* Unix seconds of a decimal year (inverse of hs_unix_to_decimal_year). Returns 0 or -1. */
int hs_decimal_year_to_unix(double decimal_year, double *unix_seconds);

#endif /* HS_TIME_H */
