# SPDX-License-Identifier: Apache-2.0
# host_sim batch helpers: the Cramer-Rao bound (Fisher information at the
# truth) and the flight batch solver over samples or replay log rows.
set(_hs_batch_sources hs_batch.c)
if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/../replay/hs_log.h)
  list(APPEND _hs_batch_sources hs_batch_log.c)
endif()
add_library(hostsim_batch STATIC ${_hs_batch_sources})
target_include_directories(hostsim_batch PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/../replay/hs_log.h)
  # only the row type of the log reader is used (no link dependency)
  target_include_directories(hostsim_batch PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/../replay)
endif()
target_link_libraries(hostsim_batch PUBLIC magcal_f64 m PRIVATE magcal_host_flags)
