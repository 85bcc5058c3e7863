# SPDX-License-Identifier: Apache-2.0
# Regression replay of the fuzzers' seeds and crash inputs (test/fuzz,
# docs/reliability.md), with the harnesses' own invariant checks.
set(_fz ${PROJECT_SOURCE_DIR}/test/fuzz)

magcal_add_test(NAME reliability_step HOST_ONLY TIMEOUT 60
  SOURCES test_regressions.c ${_fz}/fuzz_step.c
  LABELS reliability)
foreach(fl ${MAGCAL_FLAVOURS})
  if(TARGET reliability_step_${fl})
    target_compile_definitions(reliability_step_${fl} PRIVATE FZ_WITH_STEP)
    target_include_directories(reliability_step_${fl} PRIVATE ${_fz})
  endif()
endforeach()

# The log reader is host_sim code (f64 only).
if(TARGET hostsim_replay)
  magcal_add_test(NAME reliability_log HOST_ONLY TIMEOUT 60 FLAVOURS f64
    SOURCES test_regressions.c ${_fz}/fuzz_log.c
    LIBS hostsim_replay
    LABELS reliability)
  if(TARGET reliability_log_f64)
    target_compile_definitions(reliability_log_f64 PRIVATE FZ_WITH_LOG)
    target_include_directories(reliability_log_f64 PRIVATE ${_fz})
  endif()
endif()

if(TARGET magcal_igrf_f64)
  magcal_add_test(NAME reliability_igrf HOST_ONLY IGRF TIMEOUT 60
    SOURCES test_regressions.c ${_fz}/fuzz_igrf.c
    LABELS reliability)
  foreach(fl ${MAGCAL_FLAVOURS})
    if(TARGET reliability_igrf_${fl})
      target_compile_definitions(reliability_igrf_${fl} PRIVATE FZ_WITH_IGRF)
      target_include_directories(reliability_igrf_${fl} PRIVATE ${_fz})
    endif()
  endforeach()
endif()

# The fixed-point filter (one build: it has no flavour) and the batch.
if(TARGET magcal_q31)
  magcal_add_test(NAME reliability_q31 HOST_ONLY TIMEOUT 60 FLAVOURS f64
    SOURCES test_regressions.c ${_fz}/fuzz_q31.c
    LIBS magcal_q31
    LABELS reliability q31)
  if(TARGET reliability_q31_f64)
    target_compile_definitions(reliability_q31_f64 PRIVATE FZ_WITH_Q31)
    target_include_directories(reliability_q31_f64 PRIVATE ${_fz})
  endif()
endif()
magcal_add_test(NAME reliability_batch HOST_ONLY TIMEOUT 60
  SOURCES test_regressions.c ${_fz}/fuzz_batch.c
  LABELS reliability batch)
foreach(fl ${MAGCAL_FLAVOURS})
  if(TARGET reliability_batch_${fl})
    target_compile_definitions(reliability_batch_${fl} PRIVATE FZ_WITH_BATCH)
    target_include_directories(reliability_batch_${fl} PRIVATE ${_fz})
  endif()
endforeach()

# Fault-injection campaign over every public function (issue 13): the CI run
# (default flip count) asserts 0 silent corruptions; the offline run is
# fault_campaign_<flavour> 100000 (docs/reliability.md).
magcal_add_test(NAME fault_campaign HOST_ONLY TIMEOUT 300
  SOURCES fault_campaign.c
  LIBS magcal_test_support
  LABELS reliability)

# The same campaign for the fixed-point filter (one build: it has no
# flavour, the _f64 suffix is the framework's): the CI run (default flip
# count, about 3 s) asserts 0 silent corruptions; the offline run is
# fault_campaign_q31_f64 100000 (docs/reliability.md).
if(TARGET magcal_q31)
  magcal_add_test(NAME fault_campaign_q31 HOST_ONLY TIMEOUT 120 FLAVOURS f64
    SOURCES fault_campaign_q31.c
    LIBS magcal_q31 magcal_test_support
    LABELS reliability q31)
endif()

# Issue 13 item 10: the configuration's padding bytes are not copied (so not
# summed by the configuration checksum).
magcal_add_test(NAME config_padding HOST_ONLY TIMEOUT 60
  SOURCES test_config_padding.c
  LABELS reliability unit)
