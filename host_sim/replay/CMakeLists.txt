# SPDX-License-Identifier: Apache-2.0
# host_sim replay: run the calibration filter over a telemetry log.
set(_hs_replay_sources
  hs_log.c
  hs_log_utc.c
  hs_json.c
  hs_replay_opts.c
  hs_replay_run.c
  hs_replay_out.c
  hs_replay_plot.c
  hs_replay.c)
if(TARGET magcal_igrf_f64)
  list(APPEND _hs_replay_sources hs_ref_igrf.c)
else()
  list(APPEND _hs_replay_sources hs_ref_none.c)
endif()
add_library(hostsim_replay STATIC ${_hs_replay_sources})
target_include_directories(hostsim_replay PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
# UTC parsing: the shared host_sim time helpers (host_sim/igrf).
target_link_libraries(hostsim_replay PUBLIC magcal_f64 hostsim_time PRIVATE magcal_host_flags)
if(TARGET magcal_igrf_f64)
  target_link_libraries(hostsim_replay PUBLIC magcal_igrf_f64)
endif()
# --batch and the Cramer-Rao bound beside --truth (host_sim/batch)
if(TARGET hostsim_batch)
  target_link_libraries(hostsim_replay PUBLIC hostsim_batch)
  target_compile_definitions(hostsim_replay PRIVATE HS_REPLAY_HAVE_BATCH=1 HS_BATCH_WITH_LOG=1)
endif()
