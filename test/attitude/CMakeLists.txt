# SPDX-License-Identifier: Apache-2.0
# Attitude-aided calibration (issue 15): the vector batch on exact
# geometries (both flavours, also on the emulated targets) and on generated
# scenarios against their truth (host only, with the scenario generator).
magcal_add_test(NAME test_vbatch_exact SOURCES test_vbatch_exact.c LABELS attitude)
if(TARGET hostsim_scenario)
  magcal_add_test(NAME test_vbatch_scenario SOURCES test_vbatch_scenario.c HOST_ONLY
                  LIBS hostsim_scenario LABELS attitude scenario TIMEOUT 120)
endif()
# The filter's vector measurement path (magcal_step_att) on the same scenarios.
if(TARGET hostsim_scenario AND MAGCAL_MAX_TERMS GREATER_EQUAL 3)
  magcal_add_test(NAME test_filter_attitude SOURCES test_filter_attitude.c HOST_ONLY
                  LIBS hostsim_scenario LABELS attitude scenario TIMEOUT 300)
endif()
