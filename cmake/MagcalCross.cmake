# SPDX-License-Identifier: Apache-2.0
# Cross-compiling support: the on-target test runtime and CMocka built for
# the target. Included by MagcalTesting.cmake when CMAKE_CROSSCOMPILING; the
# toolchain files in toolchains/ set MAGCAL_CROSS_* (see
# toolchains/arm-none-eabi.cmake).
#
#   magcal_cross_runtime  OBJECT library: start-up code, vector table,
#                         semihosting helpers, and (INTERFACE) the link
#                         options of the board. Every target executable
#                         links it directly (an object library's objects
#                         reach only its direct consumers).
#   magcal_cmocka         CMocka 1.1.5 compiled with the target C library.
#
# MAGCAL_CMOCKA_SOURCE_DIR: Debian's cmocka source tree (from
# cross/fetch-cmocka.sh). Empty: fetched at configure time into
# <build>/_deps (needs Debian's source archive reachable).
if(NOT DEFINED MAGCAL_CROSS_ARCH)
  message(FATAL_ERROR "Cross-compiling without a magcal toolchain file: use one of toolchains/*.cmake")
endif()

set(MAGCAL_CMOCKA_SOURCE_DIR "" CACHE PATH "Source of cmocka 1.1.5 for the target (cross/fetch-cmocka.sh DEST prints it)")
if(NOT MAGCAL_CMOCKA_SOURCE_DIR)
  execute_process(
    COMMAND sh ${MAGCAL_CROSS_DIR}/fetch-cmocka.sh ${PROJECT_BINARY_DIR}/_deps
    OUTPUT_VARIABLE _magcal_cmocka_dir
    ERROR_VARIABLE _magcal_cmocka_log
    RESULT_VARIABLE _magcal_cmocka_rc
    OUTPUT_STRIP_TRAILING_WHITESPACE)
  if(NOT _magcal_cmocka_rc EQUAL 0)
    message(FATAL_ERROR "cross/fetch-cmocka.sh failed (${_magcal_cmocka_rc}):\n${_magcal_cmocka_log}\n"
      "Fetch it elsewhere and pass -DMAGCAL_CMOCKA_SOURCE_DIR=...")
  endif()
  set(MAGCAL_CMOCKA_SOURCE_DIR "${_magcal_cmocka_dir}" CACHE PATH "" FORCE)
endif()
if(NOT EXISTS ${MAGCAL_CMOCKA_SOURCE_DIR}/src/cmocka.c)
  message(FATAL_ERROR "MAGCAL_CMOCKA_SOURCE_DIR=${MAGCAL_CMOCKA_SOURCE_DIR} holds no src/cmocka.c")
endif()
message(STATUS "magcal cross target ${MAGCAL_CROSS_TARGET}: cmocka from ${MAGCAL_CMOCKA_SOURCE_DIR}")

# --- the on-target runtime --------------------------------------------------
if(MAGCAL_CROSS_ARCH STREQUAL "arm")
  set(_magcal_rt_sources ${MAGCAL_CROSS_DIR}/arm/startup_cm.c ${MAGCAL_CROSS_DIR}/arm/semihost_arm.c)
  # Full newlib, not newlib-nano: CMocka prints integers with %llx and
  # counts with %zu, which nano's printf does not format.
  set(_magcal_rt_link ${MAGCAL_CROSS_LINK_FLAGS} -T${MAGCAL_CROSS_BOARD_LDSCRIPT})
else()
  set(_magcal_rt_sources ${MAGCAL_CROSS_DIR}/riscv/semihost_riscv.c)
  set(_magcal_rt_link ${MAGCAL_CROSS_LINK_FLAGS})
endif()
if(NOT TARGET magcal_cross_runtime)
  add_library(magcal_cross_runtime OBJECT ${_magcal_rt_sources})
  target_include_directories(magcal_cross_runtime PUBLIC ${MAGCAL_CROSS_DIR})
  target_link_libraries(magcal_cross_runtime PRIVATE magcal_host_flags)
  target_link_options(magcal_cross_runtime INTERFACE ${_magcal_rt_link})
  target_link_libraries(magcal_cross_runtime INTERFACE m)

  # --- CMocka for the target ------------------------------------------------
  # Third-party code: built with its own defaults, not the project's -Werror set.
  add_library(magcal_cmocka STATIC ${MAGCAL_CMOCKA_SOURCE_DIR}/src/cmocka.c)
  target_include_directories(magcal_cmocka SYSTEM PUBLIC ${MAGCAL_CMOCKA_SOURCE_DIR}/include)
  target_include_directories(magcal_cmocka PRIVATE ${MAGCAL_CROSS_DIR}/cmocka)
  target_compile_definitions(magcal_cmocka PRIVATE HAVE_CONFIG_H)
  target_compile_options(magcal_cmocka PRIVATE -w)
  set_target_properties(magcal_cmocka PROPERTIES C_EXTENSIONS ON)
endif()
set(MAGCAL_CMOCKA_TARGET magcal_cmocka)

# Wall-time allowance of a test on the emulator: the declared TIMEOUT (or
# ctest's 1500 s default if none) times this factor, at least the minimum.
# Soft-float targets emulate every floating-point operation in software.
if(MAGCAL_CROSS_FPU STREQUAL "none")
  set(MAGCAL_CROSS_TIMEOUT_FACTOR 8 CACHE STRING "Emulator timeout factor")
else()
  set(MAGCAL_CROSS_TIMEOUT_FACTOR 4 CACHE STRING "Emulator timeout factor")
endif()
set(MAGCAL_CROSS_TIMEOUT_MIN 120 CACHE STRING "Smallest emulator timeout (s)")
