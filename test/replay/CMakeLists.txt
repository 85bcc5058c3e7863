# SPDX-License-Identifier: Apache-2.0
# Tests of host_sim replay (HOST_ONLY, float64: host_sim links magcal_f64).
if(NOT TARGET hostsim_replay)
  return()
endif()
set(_rt_inc ${PROJECT_SOURCE_DIR}/host_sim ${CMAKE_CURRENT_SOURCE_DIR})

# The log reader: format, mapping, scaling, every kind of bad input.
magcal_add_test(NAME replay_reader SOURCES test_reader.c rt_util.c
  FLAVOURS f64 HOST_ONLY LIBS hostsim_replay LABELS replay TIMEOUT 60)
# Telemetry as it comes (issue 19): quoting, separators, units, times,
# ECEF/ECI, the duty log merge, row filters, stdin and gzip.
magcal_add_test(NAME replay_telemetry SOURCES test_telemetry.c rt_util.c rt_generate.c
  FLAVOURS f64 HOST_ONLY LIBS hostsim_replay hostsim_scenario LABELS replay TIMEOUT 60)
# The command: exit codes, outputs, options files, bad lines end to end.
magcal_add_test(NAME replay_cli SOURCES test_cli.c rt_util.c
  FLAVOURS f64 HOST_ONLY LIBS hostsim_replay magcal_test_support LABELS replay TIMEOUT 60)
# The real skCube log of examples/skcube with its options file.
magcal_add_test(NAME replay_skcube SOURCES test_skcube.c rt_util.c
  FLAVOURS f64 HOST_ONLY LIBS hostsim_replay LABELS replay TIMEOUT 60)
# Hostile input (issue 13, items 11-16): verdicts, option ranges, UTF-8,
# messages, directories, no shell, duplicated columns, exit codes.
magcal_add_test(NAME replay_hostile SOURCES test_hostile.c rt_util.c
  FLAVOURS f64 HOST_ONLY LIBS hostsim_replay magcal_test_support LABELS replay TIMEOUT 60)
# Bounded memory: the record store on disk, and the command (rows on disk)
# against the in-memory run on the same log.
magcal_add_test(NAME replay_store SOURCES test_store.c rt_util.c
  FLAVOURS f64 HOST_ONLY LIBS hostsim_replay magcal_test_support LABELS replay TIMEOUT 60)
# The CSV number text (host_sim/common/hs_fmt.h) is printf's, character for
# character; estimates.csv and residuals.csv rows as fprintf wrote them; --every.
magcal_add_test(NAME replay_fmt SOURCES test_fmt.c rt_util.c
  FLAVOURS f64 HOST_ONLY LIBS hostsim_replay LABELS replay TIMEOUT 120)
# The executable: --version, usage, exit statuses.
magcal_add_test(NAME replay_exe SOURCES test_exe.c
  FLAVOURS f64 HOST_ONLY LIBS magcal_f64 LABELS replay host_sim TIMEOUT 60)
if(TARGET replay_exe_f64)
  target_compile_definitions(replay_exe_f64 PRIVATE HOSTSIM_EXE="$<TARGET_FILE:host_sim>")
  add_dependencies(replay_exe_f64 host_sim)
endif()
foreach(t replay_reader replay_telemetry replay_cli replay_skcube replay_hostile replay_store replay_fmt)
  if(TARGET ${t}_f64)
    target_include_directories(${t}_f64 PRIVATE ${_rt_inc})
  endif()
endforeach()

# End to end on every shipped scenario preset: generate, replay, compare
# with the truth. One executable per preset (same source).
if(TARGET hostsim_scenario)
  foreach(preset tumble bdot pwm_lag1 slow faults)
    set(_labels replay)
    magcal_add_test(NAME replay_e2e_${preset} SOURCES test_e2e.c rt_util.c rt_generate.c
      FLAVOURS f64 HOST_ONLY LIBS hostsim_replay hostsim_scenario LABELS ${_labels} TIMEOUT 60)
    if(TARGET replay_e2e_${preset}_f64)
      target_include_directories(replay_e2e_${preset}_f64 PRIVATE ${_rt_inc})
      target_compile_definitions(replay_e2e_${preset}_f64 PRIVATE RT_PRESET="${preset}")
    endif()
  endforeach()
  # What the adaptive filter learns, in the replay (issue 12): model fit, jumps, lag.
  magcal_add_test(NAME replay_adapt SOURCES test_adapt.c rt_util.c rt_generate.c
    FLAVOURS f64 HOST_ONLY LIBS hostsim_replay hostsim_scenario LABELS replay TIMEOUT 240)
  if(TARGET replay_adapt_f64)
    target_include_directories(replay_adapt_f64 PRIVATE ${_rt_inc})
  endif()
  # Foreign column names, raw counts and a permuted axis order give the same calibration.
  magcal_add_test(NAME replay_mapping SOURCES test_mapping.c rt_util.c rt_generate.c
    FLAVOURS f64 HOST_ONLY LIBS hostsim_replay hostsim_scenario LABELS replay TIMEOUT 60)
  if(TARGET replay_mapping_f64)
    target_include_directories(replay_mapping_f64 PRIVATE ${_rt_inc})
  endif()
  # Telemetry as it comes (issue 19): one log in five shapes (UTC+geodetic,
  # Unix+ECEF m, GPS+ECI km, separate duty file, quoted ';' gzip): same estimate.
  magcal_add_test(NAME replay_shapes SOURCES test_shapes.c rt_util.c rt_generate.c
    FLAVOURS f64 HOST_ONLY LIBS hostsim_replay hostsim_scenario LABELS replay TIMEOUT 120)
  if(TARGET replay_shapes_f64)
    target_include_directories(replay_shapes_f64 PRIVATE ${_rt_inc})
  endif()
  # The temperature and auxiliary terms (issue 14): options, columns, exit
  # codes; temp_orbit at the floor and within 1.5 x the Cramer-Rao bound,
  # temp_const not determined.
  magcal_add_test(NAME replay_terms SOURCES test_terms.c rt_util.c rt_generate.c
    FLAVOURS f64 HOST_ONLY LIBS hostsim_replay hostsim_scenario LABELS replay TIMEOUT 300)
  if(TARGET replay_terms_f64)
    target_include_directories(replay_terms_f64 PRIVATE ${_rt_inc})
  endif()
  # The attitude-aided mode (issue 15): --attitude, the attitude columns,
  # the generator's attitude presets.
  magcal_add_test(NAME replay_attitude SOURCES test_attitude.c rt_util.c rt_generate.c
    FLAVOURS f64 HOST_ONLY LIBS hostsim_replay hostsim_scenario LABELS replay attitude TIMEOUT 300)
  if(TARGET replay_attitude_f64)
    target_include_directories(replay_attitude_f64 PRIVATE ${_rt_inc})
  endif()
  # report.html: self-contained, the table, every figure embedded byte for byte.
  magcal_add_test(NAME replay_html SOURCES test_html.c rt_util.c rt_generate.c
    FLAVOURS f64 HOST_ONLY LIBS hostsim_replay hostsim_scenario LABELS replay TIMEOUT 120)
  if(TARGET replay_html_f64)
    target_include_directories(replay_html_f64 PRIVATE ${_rt_inc})
  endif()
endif()
# report.html in headless Chromium (tools/deps.sh browser): the page's count
# of decoded figures and a screenshot check; skipped (77) without chromium.
if(TARGET host_sim AND NOT CMAKE_CROSSCOMPILING)
  add_test(NAME replay_report_browser
    COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/test_report_browser.sh $<TARGET_FILE:host_sim> ${PROJECT_SOURCE_DIR}
            ${CMAKE_CURRENT_BINARY_DIR}/report_browser)
  set_tests_properties(replay_report_browser PROPERTIES LABELS "replay;browser" SKIP_RETURN_CODE 77 TIMEOUT 300)
endif()

# Ground to flight (issue 17): host_sim replay --uplink / --c-init on
# examples/bdot, run at build time; the test (both flavours) restores the
# buffer of its scalar type and includes the C initialiser.
if(TARGET host_sim AND NOT CMAKE_CROSSCOMPILING)
  set(_ul ${CMAKE_CURRENT_BINARY_DIR}/uplink)
  set(_ul_log ${PROJECT_SOURCE_DIR}/examples/bdot/bdot.csv)
  set(_ul_run $<TARGET_FILE:host_sim> replay ${_ul_log} --quiet --no-plots)
  add_custom_command(
    OUTPUT ${_ul}/bdot_f32.bin ${_ul}/bdot_f64.bin ${_ul}/bdot_f32_norm45k.bin ${_ul}/magcal_ground_cal.h
           ${_ul}/out/summary.json
    COMMAND ${_ul_run} --out ${_ul}/out --uplink ${_ul}/bdot_f32.bin --uplink-scalar float
            --c-init ${_ul}/magcal_ground_cal.h
    COMMAND ${_ul_run} --out ${_ul}/out64 --uplink ${_ul}/bdot_f64.bin --uplink-scalar double
    COMMAND ${_ul_run} --out ${_ul}/out45k --uplink ${_ul}/bdot_f32_norm45k.bin --uplink-norm 45000
    DEPENDS host_sim ${_ul_log}
    COMMENT "host_sim replay --uplink --c-init on examples/bdot")
  add_custom_target(replay_uplink_data DEPENDS ${_ul}/bdot_f32.bin ${_ul}/magcal_ground_cal.h)
  magcal_add_test(NAME replay_uplink SOURCES test_uplink.c FLAVOURS f32 f64 HOST_ONLY LABELS replay TIMEOUT 60)
  foreach(fl f32 f64)
    if(TARGET replay_uplink_${fl})
      add_dependencies(replay_uplink_${fl} replay_uplink_data)
      target_include_directories(replay_uplink_${fl} PRIVATE ${_ul})
      target_compile_definitions(replay_uplink_${fl} PRIVATE RT_UPLINK_DIR="${_ul}")
    endif()
  endforeach()
endif()
