# SPDX-License-Identifier: Apache-2.0
# Batch TWOSTEP initialiser (src/magcal_batch.c): known-truth solutions,
# exact recovery, degenerate data, idle torquer channels, warm start; and the Fisher information
# of host_sim/batch against a hand computation (host only).
magcal_add_test(NAME test_batch SOURCES test_batch.c LIBS magcal_test_support LABELS batch TIMEOUT 120)
# K columns of duty channels that never move: dropped and reported, not refused.
magcal_add_test(NAME test_batch_idle SOURCES test_batch_idle.c LIBS magcal_test_support LABELS batch TIMEOUT 120)
if(TARGET hostsim_batch)
  magcal_add_test(NAME test_batch_crb SOURCES test_batch_crb.c FLAVOURS f64 LIBS hostsim_batch magcal_test_support
                  HOST_ONLY LABELS batch TIMEOUT 60)
  # The bound of the attitude-aided (vector) model (issue 15): Jacobian
  # against differences, the bound against a Monte-Carlo of the ML estimate.
  magcal_add_test(NAME test_vcrb SOURCES test_vcrb.c FLAVOURS f64 LIBS hostsim_batch magcal_test_support
                  HOST_ONLY LABELS batch attitude TIMEOUT 120)
endif()
# The temperature and auxiliary terms on the generator's presets (issue 14).
if(TARGET hostsim_batch AND TARGET hostsim_scenario AND MAGCAL_MAX_TERMS GREATER_EQUAL 12)
  magcal_add_test(NAME test_batch_terms SOURCES test_batch_terms.c FLAVOURS f64 IGRF HOST_ONLY
                  LIBS hostsim_batch hostsim_scenario magcal_test_support LABELS batch TIMEOUT 120)
endif()
# Every documented error status of the entry points (branch coverage, tools/coverage.sh).
magcal_add_test(NAME test_batch_branches SOURCES test_batch_branches.c LIBS magcal_test_support LABELS batch TIMEOUT 60)
# The term-input screen: c_D idle by information, a channel dropped for moving with another (branch coverage).
magcal_add_test(NAME test_batch_screen SOURCES test_batch_screen.c LIBS magcal_test_support LABELS batch TIMEOUT 60)
