/* SPDX-License-Identifier: Apache-2.0 */
/* hs_time: see hs_time.h. */
#include "hs_time.h"

#include <math.h>
#include <stddef.h>

#define HS_SECONDS_PER_DAY 86400.0
#define HS_SECONDS_PER_HOUR 3600.0
#define HS_SECONDS_PER_MINUTE 60.0
#define HS_SECOND_LIMIT 61.0
#define HS_YEAR_MIN 1
#define HS_YEAR_MAX 9999
#define HS_UNIX_EPOCH_YEAR 1970
#define HS_DAYS_PER_COMMON_YEAR 365
#define HS_MEAN_DAYS_PER_YEAR 365.2425
#define HS_MAX_OFFSET_MINUTES (18 * 60)

static int hs_is_leap(int y)
{
    return (y % 4 == 0 && y % 100 != 0) || (y % 400 == 0);
}

static int hs_days_in_month(int y, int m)
{
    static const int days[12] = {31, 28, 31, 30, 31, 30, 31, 31, 30, 31, 30, 31};
    return days[m - 1] + ((m == 2 && hs_is_leap(y)) ? 1 : 0);
}

/* Leap years in 1..y-1 (y >= 1). */
static long hs_leaps_before(int y)
{
    const long p = (long)y - 1;
    return p / 4 - p / 100 + p / 400;
}

/* Days from 1970-01-01 to y-01-01. */
static long hs_days_to_jan1(int y)
{
    return HS_DAYS_PER_COMMON_YEAR * ((long)y - HS_UNIX_EPOCH_YEAR) + hs_leaps_before(y) -
           hs_leaps_before(HS_UNIX_EPOCH_YEAR);
}

int hs_civil_to_unix(int year, int month, int day, int hour, int minute, double second, double *unix_seconds)
{
    long days;
    int m;
    if (unix_seconds == NULL || year < HS_YEAR_MIN || year > HS_YEAR_MAX || month < 1 || month > 12 || day < 1 ||
        day > hs_days_in_month(year, month) || hour < 0 || hour > 23 || minute < 0 || minute > 59 ||
        !isfinite(second) || second < 0.0 || second >= HS_SECOND_LIMIT) {
        return -1;
    }
    days = hs_days_to_jan1(year);
    for (m = 1; m < month; ++m) {
        days += hs_days_in_month(year, m);
    }
    days += day - 1;
    *unix_seconds = (double)days * HS_SECONDS_PER_DAY + (double)hour * HS_SECONDS_PER_HOUR +
                    (double)minute * HS_SECONDS_PER_MINUTE + second;
    return 0;
}

/* Read exactly n decimal digits. */
static int hs_digits(const char **p, int n, int *value)
{
    int v = 0;
    int i;
    for (i = 0; i < n; ++i) {
        const char c = (*p)[i];
        if (c < '0' || c > '9') {
            return -1;
        }
        v = v * 10 + (c - '0');
    }
    *p += n;
    *value = v;
    return 0;
}

static int hs_expect(const char **p, char c)
{
    if (**p != c) {
        return -1;
    }
    ++*p;
    return 0;
}

int hs_parse_utc(const char *s, double *unix_seconds)
{
    const char *p = s;
    int y;
    int mo;
    int d;
    int h = 0;
    int mi = 0;
    int sec_int = 0;
    double sec = 0.0;
    int offset_min = 0;
    double t;

    if (s == NULL || unix_seconds == NULL) {
        return -1;
    }
    if (hs_digits(&p, 4, &y) || hs_expect(&p, '-') || hs_digits(&p, 2, &mo) || hs_expect(&p, '-') ||
        hs_digits(&p, 2, &d)) {
        return -1;
    }
    if (*p == 'T' || *p == 't' || *p == ' ') {
        ++p;
        if (hs_digits(&p, 2, &h) || hs_expect(&p, ':') || hs_digits(&p, 2, &mi)) {
            return -1;
        }
        if (*p == ':') {
            ++p;
            if (hs_digits(&p, 2, &sec_int)) {
                return -1;
            }
            sec = (double)sec_int;
            if (*p == '.') {
                double scale = 0.1;
                ++p;
                if (*p < '0' || *p > '9') {
                    return -1;
                }
                while (*p >= '0' && *p <= '9') {
                    sec += scale * (double)(*p - '0');
                    scale *= 0.1;
                    ++p;
                }
            }
        }
        if (*p == 'Z' || *p == 'z') {
            ++p;
        } else if (*p == '+' || *p == '-') {
            const int sign = (*p == '-') ? -1 : 1;
            int oh;
            int om;
            ++p;
            if (hs_digits(&p, 2, &oh)) {
                return -1;
            }
            if (*p == ':') {
                ++p;
            }
            if (hs_digits(&p, 2, &om) || om > 59 || oh * 60 + om > HS_MAX_OFFSET_MINUTES) {
                return -1;
            }
            offset_min = sign * (oh * 60 + om);
        }
    }
    if (*p != '\0') {
        return -1;
    }
    if (hs_civil_to_unix(y, mo, d, h, mi, sec, &t) != 0) {
        return -1;
    }
    *unix_seconds = t - (double)offset_min * HS_SECONDS_PER_MINUTE;
    return 0;
}

int hs_unix_to_decimal_year(double unix_seconds, double *decimal_year)
{
    double est;
    int y;
    double start;
    double next;
    if (decimal_year == NULL || !isfinite(unix_seconds)) {
        return -1;
    }
    est = floor(unix_seconds / (HS_MEAN_DAYS_PER_YEAR * HS_SECONDS_PER_DAY)) + HS_UNIX_EPOCH_YEAR;
    if (est < HS_YEAR_MIN - 1 || est > HS_YEAR_MAX + 1) {
        return -1;
    }
    y = (int)est;
    /* The estimate is within one year; settle it. */
    while (y > HS_YEAR_MIN && (double)hs_days_to_jan1(y) * HS_SECONDS_PER_DAY > unix_seconds) {
        --y;
    }
    while (y < HS_YEAR_MAX + 1 && (double)hs_days_to_jan1(y + 1) * HS_SECONDS_PER_DAY <= unix_seconds) {
        ++y;
    }
    start = (double)hs_days_to_jan1(y) * HS_SECONDS_PER_DAY;
    next = (double)hs_days_to_jan1(y + 1) * HS_SECONDS_PER_DAY;
    if (y < HS_YEAR_MIN || y > HS_YEAR_MAX || unix_seconds < start) {
        return -1;
    }
    *decimal_year = (double)y + (unix_seconds - start) / (next - start);
    return 0;
}

int hs_decimal_year_to_unix(double decimal_year, double *unix_seconds)
{
    double yf;
    int y;
    double start;
    double next;
    if (unix_seconds == NULL || !isfinite(decimal_year) || decimal_year < HS_YEAR_MIN ||
        decimal_year >= HS_YEAR_MAX + 1) {
        return -1;
    }
    yf = floor(decimal_year);
    y = (int)yf;
    start = (double)hs_days_to_jan1(y) * HS_SECONDS_PER_DAY;
    next = (double)hs_days_to_jan1(y + 1) * HS_SECONDS_PER_DAY;
    *unix_seconds = start + (decimal_year - yf) * (next - start);
    return 0;
}
