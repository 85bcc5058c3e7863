# SPDX-License-Identifier: Apache-2.0
# Tests of the scenario generator (host_sim/scenario). Host only, float64.
if(NOT TARGET hostsim_scenario)
  return()
endif()
foreach(t orbit rigid generator parse observability adaptive inputs attitude terms)
  magcal_add_test(NAME scenario_${t} SOURCES test_${t}.c
    FLAVOURS f64 IGRF HOST_ONLY LIBS hostsim_scenario LABELS scenario TIMEOUT 60)
endforeach()
