/* SPDX-License-Identifier: Apache-2.0 */
/* Helpers shared by the files of the scenario generator (not installed). */
#ifndef HS_SCN_UTIL_H
#define HS_SCN_UTIL_H

/* ipd = I + D of the six components of D; returns 1 if it is positive
 * definite (Sylvester's criterion), else 0. */
int hs_scn_ipd(const double d6[6], double ipd[3][3]);

#endif
