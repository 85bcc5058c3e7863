/* SPDX-License-Identifier: Apache-2.0 */
/* rt_run_generate: host_sim generate in-process (needs hostsim_scenario). */
#include "commands.h"
#include "rt_util.h"

int rt_run_generate(const char *const *argv)
{
    return rt_run_command(hs_cmd_generate, NULL, argv);
}
