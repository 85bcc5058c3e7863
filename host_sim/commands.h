/* SPDX-License-Identifier: Apache-2.0 */
/* host_sim commands: each returns the process exit status. */
#ifndef HOSTSIM_COMMANDS_H
#define HOSTSIM_COMMANDS_H

/* host_sim igrf ...: evaluate IGRF-14 at points (host_sim/igrf). */
int hs_cmd_igrf(int argc, char **argv);
/* host_sim generate ...: write a synthetic log and its truth (host_sim/scenario). */
int hs_cmd_generate(int argc, char **argv);
/* host_sim replay ...: run the filter on a log (host_sim/replay). */
int hs_cmd_replay(int argc, char **argv);

#endif
