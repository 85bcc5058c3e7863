# SPDX-License-Identifier: Apache-2.0
# Tests of the fixed-point filter (library magcal_q31, include/magcal/magcal_q31.h).
#   test_q31_math     primitives against double references at their range edges
#   test_q31_filter   synthetic data (test/support/synth.h), no host files:
#                     runs on the emulated no-FPU targets too
#   test_q31_presets  every host_sim/scenarios/*.scn, fixed point vs float32 (host only)

set(_q31_lib magcal_q31)

magcal_add_test(NAME test_q31_math SOURCES test_q31_math.c FLAVOURS ${MAGCAL_SELECTED}
  LIBS ${_q31_lib} LABELS fixed TIMEOUT 20)
target_include_directories(test_q31_math_${MAGCAL_SELECTED} PRIVATE ${PROJECT_SOURCE_DIR}/src)

magcal_add_test(NAME test_q31_filter SOURCES test_q31_filter.c FLAVOURS ${MAGCAL_SELECTED}
  LIBS ${_q31_lib} magcal_test_support LABELS fixed TIMEOUT 60)

if(TARGET hostsim_scenario)
  magcal_add_test(NAME test_q31_presets SOURCES test_q31_presets.c FLAVOURS f32 HOST_ONLY
    LIBS ${_q31_lib} hostsim_scenario LABELS fixed TIMEOUT 120)
endif()

# Cross builds: firmware images of the fixed-point filter (cross_add_firmware
# of cross/CMakeLists.txt, which cmake/MagcalTesting.cmake adds first).
#   magcal_fw_q31_min   integers only; check: it links no floating-point routine
#   magcal_fw_q31_step  step driver for the instruction counts (QEMU plugin
#                       cross/plugin/insn_between.c), model 18; also a test
# cross/CMakeLists.txt may define the same images (for tools/footprint.py,
# whose build has no tests); they are then not defined again here.
if(CMAKE_CROSSCOMPILING AND COMMAND cross_add_firmware)
  if(NOT TARGET magcal_fw_q31_min)
    cross_add_firmware(magcal_fw_q31_min LDSCRIPT ${MAGCAL_CROSS_BOARD_LDSCRIPT}
      SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/fw_q31_min.c LIBS ${_q31_lib})
  endif()
  if(NOT TARGET magcal_fw_q31_step)
    cross_add_firmware(magcal_fw_q31_step LDSCRIPT ${MAGCAL_CROSS_BOARD_LDSCRIPT}
      SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/fw_q31_step.c ${MAGCAL_CROSS_DIR}/fw_markers.c
        ${PROJECT_SOURCE_DIR}/test/support/synth.c
      LIBS ${_q31_lib})
    target_include_directories(magcal_fw_q31_step PRIVATE ${PROJECT_SOURCE_DIR}/test/support)
  endif()
  add_test(NAME fixed_fw_q31_min COMMAND magcal_fw_q31_min)
  add_test(NAME fixed_check_no_float
    COMMAND sh ${CMAKE_CURRENT_SOURCE_DIR}/check_no_float.sh ${CMAKE_NM}
      $<TARGET_FILE:magcal_fw_q31_min> $<TARGET_FILE:${_q31_lib}>)
  add_test(NAME fixed_fw_q31_step COMMAND magcal_fw_q31_step)
  set_tests_properties(fixed_fw_q31_min fixed_check_no_float fixed_fw_q31_step PROPERTIES
    LABELS "fixed;cross;${MAGCAL_CROSS_TARGET}" TIMEOUT 300)
  if(DEFINED MAGCAL_CROSS_V6M_MACHINE)
    # The real ARMv6-M core (QEMU microbit: Cortex-M0, 16 KB RAM).
    if(NOT TARGET magcal_fw_q31_step_v6m)
      cross_add_firmware(magcal_fw_q31_step_v6m LDSCRIPT ${MAGCAL_CROSS_V6M_LDSCRIPT}
        SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/fw_q31_step.c ${MAGCAL_CROSS_DIR}/fw_markers.c
          ${PROJECT_SOURCE_DIR}/test/support/synth.c
        LIBS ${_q31_lib})
      target_include_directories(magcal_fw_q31_step_v6m PRIVATE ${PROJECT_SOURCE_DIR}/test/support)
    endif()
    set(_emu ${CMAKE_CROSSCOMPILING_EMULATOR})
    list(TRANSFORM _emu REPLACE "^${MAGCAL_CROSS_QEMU_MACHINE}$" "${MAGCAL_CROSS_V6M_MACHINE}")
    add_test(NAME fixed_fw_q31_step_v6m COMMAND ${_emu} $<TARGET_FILE:magcal_fw_q31_step_v6m>)
    set_tests_properties(fixed_fw_q31_step_v6m PROPERTIES LABELS "fixed;cross;${MAGCAL_CROSS_TARGET}" TIMEOUT 300)
  endif()
endif()
