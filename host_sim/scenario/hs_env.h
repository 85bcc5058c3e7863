/* SPDX-License-Identifier: Apache-2.0 */
/* Environment of the scenario generator beyond the field: the Sun, the
 * Earth's shadow, the sensor temperature and the auxiliary currents.
 *
 * Sun: the low-precision solar coordinates of the Astronomical Almanac
 * (about 0.01 deg from 1950 to 2050), mean equator and equinox of date,
 * taken as the generator's inertial frame. Shadow: a cylinder of the
 * Earth's equatorial radius behind the Earth (no penumbra). */
#ifndef HS_ENV_H
#define HS_ENV_H

#include "hs_orbit.h"
#include "hs_scenario.h"

/* Unit vector from the Earth to the Sun (inertial) at a UNIX time. */
void hs_sun_dir(double unix_s, double s_out[3]);

/* 1 if the position r (km, inertial) sees the Sun s (unit), 0 in the shadow. */
int hs_sunlit(const double r_km[3], const double s[3]);

/* Sunlight of the orbit at t seconds after the epoch. */
int hs_orbit_sunlit(const hs_orbit_t *orb, double epoch_unix_s, double t_s);

/* Thermal target of the temperature profile: mean +/- amplitude. */
double hs_temp_target(const hs_scenario_t *sc, int sunlit);

/* First-order thermal response over dt with the target held:
 *   T(t + dt) = target + (T(t) - target) exp(-dt / tau). */
double hs_temp_step(double temp_C, double target_C, double dt_s, double tau_s);

/* Temperature at t = 0 of a profile that has run for a while: start at the
 * sunlight-weighted mean of the targets over one orbit, then run the
 * response over the orbits before the epoch. */
double hs_temp_initial(const hs_scenario_t *sc, const hs_orbit_t *orb);

/* True current of an auxiliary channel: its sunlit level (times the panel
 * factor max(0, n.s_body / |n|)) or its eclipse level, plus noise_draw
 * times its sigma. */
double hs_aux_current(const hs_aux_t *aux, int sunlit, const double sun_body[3], double noise_draw);

#endif
