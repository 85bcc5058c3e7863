/* SPDX-License-Identifier: Apache-2.0 */
/* Truncation error of IGRF-14 in LEO: for each degree N = 1..13, the
 * difference between the degree-N field and the full degree-13 field over a
 * shell of geodetic positions (latitude -89..89 every 2 deg, longitude every
 * 4 deg, heights 400..800 km every 100 km) at one epoch (default 2025.5).
 * Prints RMS (area-weighted, cos latitude) and maximum of |dB| (vector
 * difference) and of dF (total-intensity difference), the size of the
 * int32 coefficient table a flight build of that degree compiles
 * (all 27 epochs, and from 2020 only), and the evaluation time.
 *
 * usage: bench_igrf_truncation [YEAR] */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

#include "magcal/magcal_igrf.h"

#define LAT_STEP 2.0
#define LON_STEP 4.0
#define H_MIN_KM 400.0
#define H_MAX_KM 800.0
#define H_STEP_KM 100.0
#define N_FULL 13
#define EPOCHS_ALL 27
#define EPOCHS_FROM_2020 3
#define DEG (3.14159265358979323846 / 180.0)

int main(int argc, char **argv)
{
    const double year = argc > 1 ? atof(argv[1]) : 2025.5;
    int n;
    long points = 0;
    double lat;
    double lon;
    double h;
    if (N_FULL > MAGCAL_IGRF_MAX_DEGREE) {
        fprintf(stderr, "bench_igrf_truncation: needs MAGCAL_IGRF_MAX_DEGREE = 13\n");
        return 1;
    }
    for (h = H_MIN_KM; h <= H_MAX_KM; h += H_STEP_KM) {
        for (lat = -89.0; lat <= 89.0; lat += LAT_STEP) {
            for (lon = -180.0; lon < 180.0; lon += LON_STEP) {
                ++points;
            }
        }
    }
    printf("IGRF-14 truncation error vs degree 13, year %.2f, %ld points: geodetic lat -89..89 step %.0f deg,\n"
           "lon step %.0f deg, heights %.0f..%.0f km step %.0f km. RMS is area-weighted (cos lat).\n\n",
           year, points, LAT_STEP, LON_STEP, H_MIN_KM, H_MAX_KM, H_STEP_KM);
    printf("%6s %10s %10s %10s %10s %12s %12s %12s %12s %10s\n", "degree", "rms|dB|", "max|dB|", "rms dF", "max|dF|",
           "rms|dB|400", "rms|dB|800", "table B", "table B", "us/eval");
    printf("%6s %10s %10s %10s %10s %12s %12s %12s %12s %10s\n", "", "nT", "nT", "nT", "nT", "nT", "nT",
           "1900-2030", "2020-2030", "");
    for (n = 1; n <= N_FULL; ++n) {
        double s_db = 0.0;
        double s_df = 0.0;
        double s_w = 0.0;
        double m_db = 0.0;
        double m_df = 0.0;
        double s400 = 0.0;
        double w400 = 0.0;
        double s800 = 0.0;
        double w800 = 0.0;
        clock_t t0;
        double secs;
        for (h = H_MIN_KM; h <= H_MAX_KM; h += H_STEP_KM) {
            for (lat = -89.0; lat <= 89.0; lat += LAT_STEP) {
                const double w = cos(lat * DEG);
                for (lon = -180.0; lon < 180.0; lon += LON_STEP) {
                    magcal_igrf_field_t full;
                    magcal_igrf_field_t trunc;
                    double db2 = 0.0;
                    double df;
                    int i;
                    if (magcal_igrf_geodetic(year, lat, lon, h, N_FULL, &full) != MAGCAL_IGRF_OK ||
                        magcal_igrf_geodetic(year, lat, lon, h, n, &trunc) != MAGCAL_IGRF_OK) {
                        fprintf(stderr, "bench_igrf_truncation: evaluation failed (year %.2f)\n", year);
                        return 1;
                    }
                    for (i = 0; i < 3; ++i) {
                        const double d = trunc.ned_nT[i] - full.ned_nT[i];
                        db2 += d * d;
                    }
                    df = fabs(trunc.f_nT - full.f_nT);
                    s_db += w * db2;
                    s_df += w * df * df;
                    s_w += w;
                    m_db = sqrt(db2) > m_db ? sqrt(db2) : m_db;
                    m_df = df > m_df ? df : m_df;
                    if (h == H_MIN_KM) {
                        s400 += w * db2;
                        w400 += w;
                    }
                    if (h == H_MAX_KM) {
                        s800 += w * db2;
                        w800 += w;
                    }
                }
            }
        }
        /* Time of the degree-n evaluation alone. */
        t0 = clock();
        {
            volatile double sink = 0.0;
            for (h = H_MIN_KM; h <= H_MAX_KM; h += H_STEP_KM) {
                for (lat = -89.0; lat <= 89.0; lat += LAT_STEP) {
                    for (lon = -180.0; lon < 180.0; lon += LON_STEP) {
                        magcal_igrf_field_t b;
                        (void)magcal_igrf_geodetic(year, lat, lon, h, n, &b);
                        sink += b.f_nT;
                    }
                }
            }
            (void)sink;
        }
        secs = (double)(clock() - t0) / CLOCKS_PER_SEC;
        printf("%6d %10.2f %10.2f %10.2f %10.2f %12.2f %12.2f %12d %12d %10.2f\n", n, sqrt(s_db / s_w), m_db,
               sqrt(s_df / s_w), m_df, sqrt(s400 / w400), sqrt(s800 / w800), 4 * n * (n + 2) * EPOCHS_ALL,
               4 * n * (n + 2) * EPOCHS_FROM_2020, 1e6 * secs / (double)points);
    }
    return 0;
}
