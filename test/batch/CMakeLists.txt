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
endif()
