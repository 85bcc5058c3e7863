/* SPDX-License-Identifier: Apache-2.0 */
/* Helpers shared by the files of the scenario generator (not installed;
 * defined in hs_scenario.c). */
#ifndef HS_SCN_UTIL_H
#define HS_SCN_UTIL_H

#include "hs_scenario.h"

/* ipd = I + D of the six components of D; returns 1 if it is positive
 * definite (Sylvester's criterion), else 0. */
int hs_scn_ipd(const double d6[6], double ipd[3][3]);

/* 1 if any of v[0..n) is non-zero. */
int hs_scn_any_nonzero(const double *v, int n);

/* The bias steps of sc, sorted by time, into steps[HS_MAX_BIAS_STEPS]. */
void hs_scn_sorted_steps(const hs_scenario_t *sc, double steps[][4]);

/* D varies with time (D_drift or D_wave). */
int hs_scn_D_time_varies(const hs_scenario_t *sc);

/* The attitude sigma differs between axes (per-axis sigma columns). */
int hs_scn_att_aniso(const hs_scenario_t *sc);

#endif
