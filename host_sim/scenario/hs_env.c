/* SPDX-License-Identifier: Apache-2.0 */
/* Sun, shadow, temperature profile and auxiliary currents (see hs_env.h). */
#include "hs_env.h"

#include <math.h>

#include "hs_vec.h"

#define HS_UNIX_JD0 2440587.5   /* Julian date of 1970-01-01T00:00Z */
#define HS_J2000_JD 2451545.0
#define HS_DAY_S 86400.0
/* Step of the thermal warm-up before the epoch, and its length in orbits
 * (long enough for any time constant up to a few orbits to settle). */
#define HS_TEMP_WARMUP_STEP_S 10.0
#define HS_TEMP_WARMUP_ORBITS 5

void hs_sun_dir(double unix_s, double s_out[3])
{
    /* Astronomical Almanac, low precision (n days from J2000):
     *   L = 280.460 + 0.9856474 n, g = 357.528 + 0.9856003 n (deg)
     *   lambda = L + 1.915 sin g + 0.020 sin 2g, eps = 23.439 - 4e-7 n
     *   s = (cos lambda, cos eps sin lambda, sin eps sin lambda) */
    const double n = unix_s / HS_DAY_S + HS_UNIX_JD0 - HS_J2000_JD;
    const double l = (280.460 + 0.9856474 * n) * HS_DEG;
    const double g = (357.528 + 0.9856003 * n) * HS_DEG;
    const double lambda = l + (1.915 * sin(g) + 0.020 * sin(2.0 * g)) * HS_DEG;
    const double eps = (23.439 - 4.0e-7 * n) * HS_DEG;
    s_out[0] = cos(lambda);
    s_out[1] = cos(eps) * sin(lambda);
    s_out[2] = sin(eps) * sin(lambda);
}

int hs_sunlit(const double r_km[3], const double s[3])
{
    /* in the shadow cylinder: r.s < 0 and |r - (r.s) s| < R_E */
    const double rs = hs_dot3(r_km, s);
    if (rs >= 0.0) {
        return 1;
    }
    double perp2 = 0.0;
    for (int i = 0; i < 3; ++i) {
        const double p = r_km[i] - rs * s[i];
        perp2 += p * p;
    }
    return perp2 >= HS_RE_KM * HS_RE_KM;
}

int hs_orbit_sunlit(const hs_orbit_t *orb, double epoch_unix_s, double t_s)
{
    double r[3], v[3], s[3];
    hs_orbit_state(orb, t_s, r, v);
    hs_sun_dir(epoch_unix_s + t_s, s);
    return hs_sunlit(r, s);
}

double hs_temp_target(const hs_scenario_t *sc, int sunlit)
{
    return sunlit ? sc->temp_mean_C + sc->temp_amplitude_C : sc->temp_mean_C - sc->temp_amplitude_C;
}

double hs_temp_step(double temp_C, double target_C, double dt_s, double tau_s)
{
    return target_C + (temp_C - target_C) * exp(-dt_s / tau_s);
}

double hs_temp_initial(const hs_scenario_t *sc, const hs_orbit_t *orb)
{
    const double period = HS_TWO_PI / orb->n_rad_s;
    const int per_orbit = (int)ceil(period / HS_TEMP_WARMUP_STEP_S);
    const int steps = HS_TEMP_WARMUP_ORBITS * per_orbit;
    const double t_start = -(double)steps * HS_TEMP_WARMUP_STEP_S;
    int lit = 0;
    for (int j = 0; j < per_orbit; ++j) {
        lit += hs_orbit_sunlit(orb, sc->epoch_unix_s, t_start + (double)j * HS_TEMP_WARMUP_STEP_S);
    }
    const double f_sun = (double)lit / (double)per_orbit;
    double temp = sc->temp_mean_C + sc->temp_amplitude_C * (2.0 * f_sun - 1.0);
    for (int j = 0; j < steps; ++j) {
        const double t = t_start + (double)j * HS_TEMP_WARMUP_STEP_S;
        const int sunlit = hs_orbit_sunlit(orb, sc->epoch_unix_s, t);
        temp = hs_temp_step(temp, hs_temp_target(sc, sunlit), HS_TEMP_WARMUP_STEP_S, sc->temp_tau_s);
    }
    return temp;
}

double hs_aux_current(const hs_aux_t *aux, int sunlit, const double sun_body[3], double noise_draw)
{
    double level = aux->eclipse_A;
    if (sunlit) {
        double f = 1.0;
        const double n2 = hs_dot3(aux->panel, aux->panel);
        if (n2 > 0.0) {
            f = fmax(0.0, hs_dot3(aux->panel, sun_body) / sqrt(n2));
        }
        level = aux->sun_A * f;
    }
    return level + aux->noise_A * noise_draw;
}
