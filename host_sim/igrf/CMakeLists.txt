# SPDX-License-Identifier: Apache-2.0
# host_sim igrf: evaluate IGRF-14 at points (hs_cmd_igrf), and the shared
# time helpers hs_time.[ch] (library hostsim_time: UTC strings, Unix seconds,
# decimal years) for every host_sim command.
add_library(hostsim_time STATIC hs_time.c)
target_include_directories(hostsim_time PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(hostsim_time PUBLIC m PRIVATE magcal_host_flags)

add_library(hostsim_igrf STATIC hs_igrf.c)
target_include_directories(hostsim_igrf PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/..)
target_link_libraries(hostsim_igrf PUBLIC magcal_igrf_f64 hostsim_time PRIVATE magcal_host_flags)
