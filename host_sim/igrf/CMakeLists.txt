# SPDX-License-Identifier: Apache-2.0
# host_sim/igrf: the `host_sim igrf` command (hs_cmd_igrf): IGRF-14 at
# points given on the command line or in a file.
add_library(hostsim_igrf STATIC hs_igrf.c)
target_include_directories(hostsim_igrf PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/..)
target_link_libraries(hostsim_igrf PUBLIC magcal_igrf_f64 hostsim_common PRIVATE magcal_host_flags)
