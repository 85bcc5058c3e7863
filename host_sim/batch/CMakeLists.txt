# SPDX-License-Identifier: Apache-2.0
# host_sim/batch: the Cramer-Rao bound (Fisher information at the truth) and
# the flight batch solver over any sequence of samples (hs_batch.h). It
# knows nothing of logs: host_sim/replay adapts its rows to samples. hs_vcrb.c:
# the bound of the attitude-aided (vector) model (issue 15).
add_library(hostsim_batch STATIC hs_batch.c hs_vcrb.c)
target_include_directories(hostsim_batch PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(hostsim_batch PUBLIC magcal_f64 m PRIVATE magcal_host_flags)
