# SPDX-License-Identifier: Apache-2.0
# host_sim scenario generator: orbit + IGRF + attitude + sensor model with
# known truth. hostsim_scenario provides hs_cmd_generate and the C API of
# hs_scenario.h (used by the replay tests and the benchmarks).
add_library(hostsim_scenario STATIC
  hs_scenario.c
  hs_run.c
  hs_env.c
  hs_write.c
  hs_orbit.c
  hs_rigid.c
  hs_rng.c
  hs_generate.c)
target_include_directories(hostsim_scenario PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
# hostsim_common (host_sim/common): time, vectors, JSON, messages
target_link_libraries(hostsim_scenario PUBLIC magcal_igrf_f64 hostsim_common m PRIVATE magcal_host_flags)
