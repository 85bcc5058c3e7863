# SPDX-License-Identifier: Apache-2.0
# Tests of the fixed-point filter (library magcal_q31, include/magcal/magcal_q31.h).
#   test_q31_math     primitives against double references at their range edges
#   test_q31_filter   synthetic data (test/support/synth.h), no host files:
#                     runs on the emulated no-FPU targets too
#   test_q31_eig_bounds  the bound on the eigenvalues of I + D, second and
#                     third leading minors (synthetic data)
#   test_q31_inflation  the divergence inflation capped at the prior
#   test_q31_walk_limits  a D random walk saturated (ratio and step variance)
#   test_q31_presets  every host_sim/scenarios/*.scn, fixed point vs float32 (host only)
#   test_q31_adapt    the self-checks (spike, bias jump, model fit, near-zero and
#                     stuck readings) on scenarios of the generator (host only)

set(_q31_lib magcal_q31)

magcal_add_test(NAME test_q31_math SOURCES test_q31_math.c FLAVOURS ${MAGCAL_SELECTED}
  LIBS ${_q31_lib} LABELS q31 TIMEOUT 20)
target_include_directories(test_q31_math_${MAGCAL_SELECTED} PRIVATE ${PROJECT_SOURCE_DIR}/src)

magcal_add_test(NAME test_q31_filter SOURCES test_q31_filter.c FLAVOURS ${MAGCAL_SELECTED}
  LIBS ${_q31_lib} magcal_test_support LABELS q31 TIMEOUT 60)
# The eigenvalue bound of I + D against a truth beyond it: the second and
# third leading minors (branch coverage, tools/coverage.sh).
magcal_add_test(NAME test_q31_eig_bounds SOURCES test_q31_eig_bounds.c FLAVOURS ${MAGCAL_SELECTED}
  LIBS ${_q31_lib} magcal_test_support LABELS q31 TIMEOUT 60)
# The divergence inflation with variances near or at their prior (capped there).
magcal_add_test(NAME test_q31_inflation SOURCES test_q31_inflation.c FLAVOURS ${MAGCAL_SELECTED}
  LIBS ${_q31_lib} magcal_test_support LABELS q31 TIMEOUT 60)
# A D random walk far beyond its prior: the walk ratio and its variance over a step saturated.
magcal_add_test(NAME test_q31_walk_limits SOURCES test_q31_walk_limits.c FLAVOURS ${MAGCAL_SELECTED}
  LIBS ${_q31_lib} magcal_test_support LABELS q31 TIMEOUT 60)

if(TARGET hostsim_scenario)
  magcal_add_test(NAME test_q31_presets SOURCES test_q31_presets.c FLAVOURS f32 HOST_ONLY
    LIBS ${_q31_lib} hostsim_scenario LABELS q31 TIMEOUT 120)
  magcal_add_test(NAME test_q31_adapt SOURCES test_q31_adapt.c FLAVOURS f32 HOST_ONLY
    LIBS ${_q31_lib} hostsim_scenario magcal_test_support LABELS q31 TIMEOUT 120)
  # Measuring program, not a test: the self-checks over a long scenario
  # (the false-alarm rate of the jump test on the clean 10-day log).
  if(NOT CMAKE_CROSSCOMPILING)
    add_executable(q31_long_run q31_long_run.c)
    target_link_libraries(q31_long_run PRIVATE ${_q31_lib} hostsim_scenario m)
  endif()
endif()

# Protection: memory upsets (bit flips) and saved buffers, as test/unit's
# test_upsets and test_persistence for the float filter.
magcal_add_test(NAME test_q31_protect SOURCES test_q31_protect.c FLAVOURS ${MAGCAL_SELECTED}
  LIBS ${_q31_lib} magcal_test_support LABELS q31 TIMEOUT 300)

# Cross builds: the firmware images of the fixed-point filter are defined
# with the others in cross/CMakeLists.txt (which cmake/MagcalTesting.cmake
# adds first):
#   magcal_fw_q31_min   integers only; check: it links no floating-point routine
#   magcal_fw_q31_step  step driver for the instruction counts (QEMU plugin
#                       cross/plugin/insn_between.c), model 18; also a test
if(CMAKE_CROSSCOMPILING AND TARGET magcal_fw_q31_min)
  add_test(NAME q31_fw_q31_min COMMAND magcal_fw_q31_min)
  add_test(NAME q31_check_no_float
    COMMAND sh ${CMAKE_CURRENT_SOURCE_DIR}/check_no_float.sh ${CMAKE_NM}
      $<TARGET_FILE:magcal_fw_q31_min> $<TARGET_FILE:${_q31_lib}>)
  add_test(NAME q31_fw_q31_step COMMAND magcal_fw_q31_step)
  set_tests_properties(q31_fw_q31_min q31_check_no_float q31_fw_q31_step PROPERTIES
    LABELS "q31;cross;${MAGCAL_CROSS_TARGET}" TIMEOUT 300)
  if(TARGET magcal_fw_q31_step_v6m)
    # The real ARMv6-M core (QEMU microbit: Cortex-M0, 16 KB RAM).
    set(_emu ${CMAKE_CROSSCOMPILING_EMULATOR})
    list(TRANSFORM _emu REPLACE "^${MAGCAL_CROSS_QEMU_MACHINE}$" "${MAGCAL_CROSS_V6M_MACHINE}")
    add_test(NAME q31_fw_q31_step_v6m COMMAND ${_emu} $<TARGET_FILE:magcal_fw_q31_step_v6m>)
    set_tests_properties(q31_fw_q31_step_v6m PROPERTIES LABELS "q31;cross;${MAGCAL_CROSS_TARGET}" TIMEOUT 300)
  endif()
endif()

# Every documented error status of the entry points, each configuration
# limit (branch coverage, tools/coverage.sh).
magcal_add_test(NAME test_q31_branches SOURCES test_q31_branches.c FLAVOURS ${MAGCAL_SELECTED}
  LIBS ${_q31_lib} magcal_test_support LABELS q31 TIMEOUT 60)
target_include_directories(test_q31_branches_${MAGCAL_SELECTED} PRIVATE ${PROJECT_SOURCE_DIR}/src)
