# SPDX-License-Identifier: Apache-2.0
# Accuracy benchmark (a program, not a test): Monte Carlo over the scenario
# presets against the Cramer-Rao bound. Needs the scenario generator.
if(TARGET hostsim_scenario AND TARGET hostsim_batch)
  add_executable(bench_accuracy bench_accuracy.c)
  target_link_libraries(bench_accuracy PRIVATE hostsim_batch hostsim_scenario magcal_f64 magcal_host_flags)
  target_compile_definitions(bench_accuracy PRIVATE
    BENCH_SCENARIO_DIR="${PROJECT_SOURCE_DIR}/host_sim/scenarios")
  # The batch with the temperature and auxiliary terms over seeds (issue 14).
  if(MAGCAL_MAX_TERMS GREATER_EQUAL 12)
    add_executable(bench_batch_terms bench_batch_terms.c)
    target_link_libraries(bench_batch_terms PRIVATE hostsim_batch hostsim_scenario magcal_f64 magcal_host_flags)
    target_compile_definitions(bench_batch_terms PRIVATE
      BENCH_SCENARIO_DIR="${PROJECT_SOURCE_DIR}/host_sim/scenarios")
  endif()
endif()
# Float/double precision of the batch solver (one program per flavour).
foreach(fl ${MAGCAL_FLAVOURS})
  add_executable(bench_batch_precision_${fl} bench_batch_precision.c)
  target_link_libraries(bench_batch_precision_${fl} PRIVATE magcal_${fl} magcal_test_support magcal_host_flags)
endforeach()
