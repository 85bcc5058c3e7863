# SPDX-License-Identifier: Apache-2.0
# Test helpers. Every test of the project is declared with magcal_add_test so
# that the same declaration builds for the host (both scalar flavours) and,
# when cross-compiling, for the emulated target.
#
#   magcal_add_test(NAME <name> SOURCES <files...>
#                   [FLAVOURS f32 f64]      # default: every flavour built
#                   [LIBS <targets...>]     # extra libraries; the flavour's
#                                           # magcal library is always linked
#                   [IGRF]                  # also link the flavour's IGRF library
#                   [HOST_ONLY]             # needs host-only parts (files, Eigen, host_sim)
#                   [LABELS <labels...>] [TIMEOUT <s>])
#
# Creates one executable and one ctest test per flavour, named <name>_<flavour>.
# The sources may use cmocka (linked for every test).
find_package(PkgConfig REQUIRED)
if(NOT CMAKE_CROSSCOMPILING)
  pkg_check_modules(CMOCKA REQUIRED IMPORTED_TARGET cmocka)
  set(MAGCAL_CMOCKA_TARGET PkgConfig::CMOCKA)
else()
  # Target CMocka, start-up code and semihosting (cmake/MagcalCross.cmake);
  # ctest runs each test image under CMAKE_CROSSCOMPILING_EMULATOR (QEMU).
  include(${CMAKE_CURRENT_LIST_DIR}/MagcalCross.cmake)
  # The firmware images and symbol checks of cross/ (footprint, counts).
  if(EXISTS ${PROJECT_SOURCE_DIR}/cross/CMakeLists.txt AND NOT TARGET magcal_fw_step)
    add_subdirectory(${PROJECT_SOURCE_DIR}/cross ${PROJECT_BINARY_DIR}/cross)
  endif()
endif()

function(magcal_add_test)
  cmake_parse_arguments(T "HOST_ONLY;IGRF" "NAME;TIMEOUT" "SOURCES;FLAVOURS;LIBS;LABELS" ${ARGN})
  if(T_HOST_ONLY AND CMAKE_CROSSCOMPILING)
    return()
  endif()
  if(NOT T_FLAVOURS)
    set(T_FLAVOURS ${MAGCAL_FLAVOURS})
  endif()
  foreach(fl ${T_FLAVOURS})
    if(NOT fl IN_LIST MAGCAL_FLAVOURS)
      continue()
    endif()
    set(exe ${T_NAME}_${fl})
    add_executable(${exe} ${T_SOURCES})
    target_link_libraries(${exe} PRIVATE magcal_${fl} ${T_LIBS} ${MAGCAL_CMOCKA_TARGET} magcal_host_flags)
    if(T_IGRF)
      target_link_libraries(${exe} PRIVATE magcal_igrf_${fl})
    endif()
    target_include_directories(${exe} PRIVATE ${PROJECT_SOURCE_DIR}/test/support)
    add_test(NAME ${exe} COMMAND ${exe})
    set(labels ${T_LABELS} ${fl})
    set(timeout ${T_TIMEOUT})
    if(CMAKE_CROSSCOMPILING)
      target_link_libraries(${exe} PRIVATE magcal_cross_runtime)
      # Lets a test shorten itself on the emulator (fewer seeds or samples).
      target_compile_definitions(${exe} PRIVATE MAGCAL_TEST_ON_TARGET=1)
      list(APPEND labels cross ${MAGCAL_CROSS_TARGET})
      # Emulated targets are slower than the host: scale the declared
      # timeout (MAGCAL_CROSS_TIMEOUT_FACTOR, cmake/MagcalCross.cmake).
      if(timeout)
        math(EXPR timeout "${timeout} * ${MAGCAL_CROSS_TIMEOUT_FACTOR}")
      else()
        set(timeout 0)
      endif()
      if(timeout LESS MAGCAL_CROSS_TIMEOUT_MIN)
        set(timeout ${MAGCAL_CROSS_TIMEOUT_MIN})
      endif()
    endif()
    set_tests_properties(${exe} PROPERTIES LABELS "${labels}")
    if(timeout)
      set_tests_properties(${exe} PROPERTIES TIMEOUT ${timeout})
    endif()
    set_tests_properties(${exe} PROPERTIES ENVIRONMENT "MAGCAL_SOURCE_DIR=${PROJECT_SOURCE_DIR}")
  endforeach()
endfunction()
