# SPDX-License-Identifier: Apache-2.0
# Attitude-aided calibration (issue 15): the vector batch on exact
# geometries (both flavours, also on the emulated targets) and on generated
# scenarios against their truth (host only, with the scenario generator).
magcal_add_test(NAME test_vbatch_exact SOURCES test_vbatch_exact.c LABELS attitude)
if(TARGET hostsim_scenario)
  magcal_add_test(NAME test_vbatch_scenario SOURCES test_vbatch_scenario.c HOST_ONLY
                  LIBS hostsim_scenario LABELS attitude scenario TIMEOUT 120)
endif()
