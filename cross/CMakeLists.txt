# SPDX-License-Identifier: Apache-2.0
# Cross-target images and checks (added by cmake/MagcalTesting.cmake when
# cross-compiling with tests, or by cross/footprint/CMakeLists.txt):
#   cross_runtime_*      the on-target test runtime checks itself under QEMU
#   magcal_fw_empty      the minimal runtime alone (baseline of the linked sizes)
#   magcal_fw_min        minimal firmware of a flight loop (init, magcal_step, magcal_step_att,
#                        the accessors, apply, reset): symbol checks
#   magcal_fw_init_step  only magcal_config_default, magcal_init, magcal_step
#   magcal_fw_min_igrf   the same as magcal_fw_min plus one IGRF evaluation (size of filter + IGRF)
#   magcal_fw_step       step driver for instruction counts (cross/plugin)
if(NOT CMAKE_CROSSCOMPILING)
  return()
endif()

set(_cross_fl ${MAGCAL_SELECTED})
if(NOT DEFINED MAGCAL_ROOT)
  set(MAGCAL_ROOT ${PROJECT_SOURCE_DIR})
endif()

# --- the runtime's own tests -----------------------------------------------
if(MAGCAL_BUILD_TESTS AND TARGET magcal_cmocka)
  add_executable(cross_runtime test_runtime.c)
  target_link_libraries(cross_runtime PRIVATE magcal_cmocka magcal_host_flags magcal_cross_runtime m)
  add_test(NAME cross_runtime COMMAND cross_runtime)
  set_tests_properties(cross_runtime PROPERTIES LABELS "cross;${MAGCAL_CROSS_TARGET}" TIMEOUT 60)

  foreach(mode 1 2)
    add_executable(cross_exit_status_${mode} test_exit_status.c)
    target_compile_definitions(cross_exit_status_${mode} PRIVATE CROSS_EXIT_MODE=${mode})
    target_link_libraries(cross_exit_status_${mode} PRIVATE magcal_cmocka magcal_host_flags magcal_cross_runtime)
    add_test(NAME cross_exit_status_${mode} COMMAND cross_exit_status_${mode})
    set_tests_properties(cross_exit_status_${mode} PROPERTIES WILL_FAIL TRUE TIMEOUT 60
      LABELS "cross;${MAGCAL_CROSS_TARGET}")
  endforeach()
endif()

# --- firmware images --------------------------------------------------------
# cross_add_firmware(<name> LDSCRIPT <board script> SOURCES ... LIBS ...)
# A minimal-runtime image: vector table and start-up (cross/arm/startup_cm.c
# or cross/riscv/start_min.c), direct semihosting, no C library start-up.
function(cross_add_firmware name)
  cmake_parse_arguments(F "" "LDSCRIPT" "SOURCES;LIBS" ${ARGN})
  if(MAGCAL_CROSS_ARCH STREQUAL "arm")
    set(rt ${MAGCAL_CROSS_DIR}/arm/startup_cm.c ${MAGCAL_CROSS_DIR}/arm/semihost_arm.c)
    set(ld -T${F_LDSCRIPT})
  else()
    set(rt ${MAGCAL_CROSS_DIR}/riscv/semihost_riscv.c ${MAGCAL_CROSS_DIR}/riscv/start_min.c)
    set(ld)
  endif()
  add_executable(${name} ${F_SOURCES} ${rt})
  target_compile_definitions(${name} PRIVATE CROSS_RUNTIME_MINIMAL)
  target_include_directories(${name} PRIVATE ${MAGCAL_CROSS_DIR})
  target_link_libraries(${name} PRIVATE ${F_LIBS} magcal_host_flags m)
  target_link_options(${name} PRIVATE ${MAGCAL_CROSS_MINIMAL_LINK_FLAGS} ${ld}
    -Wl,-Map=$<TARGET_FILE:${name}>.map)
endfunction()

# Baseline for the linked sizes: the same start-up with an empty main.
cross_add_firmware(magcal_fw_empty LDSCRIPT ${MAGCAL_CROSS_BOARD_LDSCRIPT} SOURCES fw_empty.c)
cross_add_firmware(magcal_fw_min LDSCRIPT ${MAGCAL_CROSS_BOARD_LDSCRIPT}
  SOURCES fw_min.c LIBS magcal_${_cross_fl})
cross_add_firmware(magcal_fw_init_step LDSCRIPT ${MAGCAL_CROSS_BOARD_LDSCRIPT}
  SOURCES fw_min.c LIBS magcal_${_cross_fl})
target_compile_definitions(magcal_fw_init_step PRIVATE CROSS_FW_STEP_ONLY)
if(TARGET magcal_igrf_${_cross_fl})
  cross_add_firmware(magcal_fw_min_igrf LDSCRIPT ${MAGCAL_CROSS_BOARD_LDSCRIPT}
    SOURCES fw_min.c LIBS magcal_${_cross_fl} magcal_igrf_${_cross_fl})
  target_compile_definitions(magcal_fw_min_igrf PRIVATE CROSS_FW_IGRF)
endif()

# The step driver needs the synthetic generator of test/support.
set(_cross_synth ${MAGCAL_ROOT}/test/support/synth.c)
if(EXISTS ${_cross_synth})
  cross_add_firmware(magcal_fw_step LDSCRIPT ${MAGCAL_CROSS_BOARD_LDSCRIPT}
    SOURCES fw_step.c fw_markers.c ${_cross_synth} LIBS magcal_${_cross_fl})
  target_include_directories(magcal_fw_step PRIVATE ${MAGCAL_ROOT}/test/support)
  # tools/footprint.py --vector (issue 15): vector or magnitude steps with the misalignment states
  if(MAGCAL_FW_VECTOR)
    target_compile_definitions(magcal_fw_step PRIVATE FW_VECTOR=${MAGCAL_FW_VECTOR})
  endif()
  if(DEFINED MAGCAL_CROSS_V6M_MACHINE)
    cross_add_firmware(magcal_fw_step_v6m LDSCRIPT ${MAGCAL_CROSS_V6M_LDSCRIPT}
      SOURCES fw_step.c fw_markers.c ${_cross_synth} LIBS magcal_${_cross_fl})
    target_include_directories(magcal_fw_step_v6m PRIVATE ${MAGCAL_ROOT}/test/support)
  endif()
endif()

# The fixed-point filter (library magcal_q31, tests in test/q31/): an
# integer-only image for the no-float check and the step driver for the
# counts.
cross_add_firmware(magcal_fw_q31_min LDSCRIPT ${MAGCAL_CROSS_BOARD_LDSCRIPT}
  SOURCES fw_q31_min.c LIBS magcal_q31)
cross_add_firmware(magcal_fw_q31_step LDSCRIPT ${MAGCAL_CROSS_BOARD_LDSCRIPT}
  SOURCES fw_q31_step.c fw_markers.c ${_cross_synth} LIBS magcal_q31)
target_include_directories(magcal_fw_q31_step PRIVATE ${MAGCAL_ROOT}/test/support)
if(DEFINED MAGCAL_CROSS_V6M_MACHINE)
  cross_add_firmware(magcal_fw_q31_step_v6m LDSCRIPT ${MAGCAL_CROSS_V6M_LDSCRIPT}
    SOURCES fw_q31_step.c fw_markers.c ${_cross_synth} LIBS magcal_q31)
  target_include_directories(magcal_fw_q31_step_v6m PRIVATE ${MAGCAL_ROOT}/test/support)
endif()

# --- checks ------------------------------------------------------------------
if(MAGCAL_BUILD_TESTS)
  set(_chk ${MAGCAL_CROSS_DIR}/check-image.sh)
  set(_labels "cross;${MAGCAL_CROSS_TARGET};cross-check")
  add_test(NAME cross_fw_min COMMAND magcal_fw_min)
  add_test(NAME cross_check_no_heap_printf
    COMMAND sh ${_chk} no-heap-printf ${CMAKE_NM} $<TARGET_FILE:magcal_fw_min> $<TARGET_FILE:magcal_${_cross_fl}>)
  set(_cross_checks cross_fw_min cross_check_no_heap_printf)
  if(TARGET magcal_fw_min_igrf)
    add_test(NAME cross_fw_min_igrf COMMAND magcal_fw_min_igrf)
    add_test(NAME cross_check_no_heap_printf_igrf
      COMMAND sh ${_chk} no-heap-printf ${CMAKE_NM} $<TARGET_FILE:magcal_fw_min_igrf> $<TARGET_FILE:magcal_igrf_${_cross_fl}>)
    list(APPEND _cross_checks cross_fw_min_igrf cross_check_no_heap_printf_igrf)
  endif()
  if(MAGCAL_CROSS_FPU STREQUAL "none")
    set(_files $<TARGET_FILE:magcal_fw_min> $<TARGET_FILE:magcal_${_cross_fl}>)
    if(TARGET magcal_fw_min_igrf)
      list(APPEND _files $<TARGET_FILE:magcal_fw_min_igrf> $<TARGET_FILE:magcal_igrf_${_cross_fl}>)
    endif()
    add_test(NAME cross_check_no_fpu_insns COMMAND sh ${_chk} no-fpu ${CMAKE_OBJDUMP} ${MAGCAL_CROSS_ARCH} ${_files})
    list(APPEND _cross_checks cross_check_no_fpu_insns)
  endif()
  if(NOT MAGCAL_CROSS_FPU STREQUAL "none")
    set(_files $<TARGET_FILE:magcal_${_cross_fl}>)
    if(TARGET magcal_igrf_${_cross_fl})
      list(APPEND _files $<TARGET_FILE:magcal_igrf_${_cross_fl}>)
    endif()
    add_test(NAME cross_check_no_fma COMMAND sh ${_chk} no-fma ${CMAKE_OBJDUMP} ${MAGCAL_CROSS_ARCH} ${_files})
    list(APPEND _cross_checks cross_check_no_fma)
  endif()
  if(MAGCAL_CROSS_FPU STREQUAL "sp" AND _cross_fl STREQUAL "f32")
    set(_files $<TARGET_FILE:magcal_fw_min> $<TARGET_FILE:magcal_${_cross_fl}>)
    if(TARGET magcal_fw_min_igrf)
      list(APPEND _files $<TARGET_FILE:magcal_fw_min_igrf> $<TARGET_FILE:magcal_igrf_${_cross_fl}>)
    endif()
    add_test(NAME cross_check_no_double COMMAND sh ${_chk} no-double ${CMAKE_NM} ${_files})
    list(APPEND _cross_checks cross_check_no_double)
  endif()
  if(TARGET magcal_fw_step)
    add_test(NAME cross_fw_step COMMAND magcal_fw_step)
    list(APPEND _cross_checks cross_fw_step)
  endif()
  if(TARGET magcal_fw_step_v6m)
    # The real ARMv6-M core (QEMU microbit: Cortex-M0, 16 KB RAM).
    set(_emu ${CMAKE_CROSSCOMPILING_EMULATOR})
    list(TRANSFORM _emu REPLACE "^${MAGCAL_CROSS_QEMU_MACHINE}$" "${MAGCAL_CROSS_V6M_MACHINE}")
    add_test(NAME cross_fw_step_v6m COMMAND ${_emu} $<TARGET_FILE:magcal_fw_step_v6m>)
    list(APPEND _cross_checks cross_fw_step_v6m)
  endif()
  set_tests_properties(${_cross_checks} PROPERTIES LABELS "${_labels}" TIMEOUT 300)
endif()
