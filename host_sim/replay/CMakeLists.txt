# SPDX-License-Identifier: Apache-2.0
# host_sim/replay: the `host_sim replay` command (hs_cmd_replay): run the
# calibration filter over a telemetry log; its parts are listed in
# hs_replay.h. Depends on host_sim/batch and host_sim/common.
add_library(hostsim_replay STATIC
  hs_csv.c
  hs_filter.c
  hs_log.c
  hs_log_utc.c
  hs_ref_igrf.c
  hs_store.c
  hs_replay_opts.c
  hs_replay_run.c
  hs_replay_vbatch.c
  hs_replay_verdict.c
  hs_replay_out.c
  hs_replay_tlm.c
  hs_replay_report.c
  hs_replay_plot.c
  hs_replay_html.c
  hs_uplink.c
  hs_replay.c)
target_include_directories(hostsim_replay PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
# hs_uplink.c frames a float32 magcal_save buffer with the library's own
# persistence helpers (integer only, part of every flight library).
target_include_directories(hostsim_replay PRIVATE ${magcal_SOURCE_DIR}/src)
# hostsim_scenario: the generator's Earth rotation (hs_gmst_rad) for ECI positions
target_link_libraries(hostsim_replay PUBLIC magcal_f64 magcal_igrf_f64 hostsim_batch hostsim_common hostsim_scenario
  PRIVATE magcal_host_flags)
