# SPDX-License-Identifier: Apache-2.0
# host_sim: the ground tool. It links the float64 flavour of the flight
# libraries (the host reference) and adds one static library per command
# (igrf, scenario, replay) over two shared ones (common, batch):
#   common <- batch <- replay;  common <- igrf, scenario.
add_subdirectory(common)
add_subdirectory(batch)
add_subdirectory(igrf)
add_subdirectory(scenario)
add_subdirectory(replay)
add_executable(host_sim main.c)
target_link_libraries(host_sim PRIVATE hostsim_igrf hostsim_scenario hostsim_replay magcal_host_flags)
