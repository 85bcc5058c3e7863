# SPDX-License-Identifier: Apache-2.0
cmake_minimum_required(VERSION 3.20)
project(magcal VERSION 0.2.0 DESCRIPTION "In-flight magnetometer calibration (attitude-independent UKF)" LANGUAGES C)

# ---------------------------------------------------------------------------
# Build options (all of them; nothing is configured by macros in user code)
# ---------------------------------------------------------------------------
set(MAGCAL_SCALAR "float" CACHE STRING "Scalar type of the installed library: float (float32, FPU targets) or double (float64, host reference)")
set_property(CACHE MAGCAL_SCALAR PROPERTY STRINGS float double)
set(MAGCAL_MAX_MODEL 18 CACHE STRING "Largest model compiled in (9, 12 or 18 states); sizes the filter struct")
set_property(CACHE MAGCAL_MAX_MODEL PROPERTY STRINGS 9 12 18)
# Term states compiled in (issue 14: temperature and auxiliary-input terms,
# 3 states per term, docs/temperature.md). Default 12 (every term) for the
# top-level host build, which the tests, host_sim, the benchmarks and Python
# use; 0 when cross-compiling or pulled into another project, so firmware
# keeps its footprint unless it asks.
if(CMAKE_CROSSCOMPILING OR NOT CMAKE_SOURCE_DIR STREQUAL PROJECT_SOURCE_DIR)
  set(_magcal_terms_default 0)
else()
  set(_magcal_terms_default 12)
endif()
set(MAGCAL_MAX_TERMS ${_magcal_terms_default} CACHE STRING "Term states compiled in (0, 3, 6, 9 or 12: temperature and auxiliary-input terms, 3 per term); sizes the filter struct with MAGCAL_MAX_MODEL")
set_property(CACHE MAGCAL_MAX_TERMS PROPERTY STRINGS 0 3 6 9 12)
set(MAGCAL_IGRF_MAX_DEGREE 13 CACHE STRING "Largest IGRF degree compiled into the coefficient table (1..13)")
# Drop-in use: pulled into a firmware build with add_subdirectory or
# FetchContent, magcal builds its flight libraries only; host_sim, the
# benchmarks, the tests and the install rules are on by default only when
# magcal is the top-level project. (PROJECT_IS_TOP_LEVEL needs CMake 3.21.)
if(CMAKE_SOURCE_DIR STREQUAL PROJECT_SOURCE_DIR)
  set(MAGCAL_IS_TOP_LEVEL ON)
else()
  set(MAGCAL_IS_TOP_LEVEL OFF)
endif()
if(CMAKE_CROSSCOMPILING OR NOT MAGCAL_IS_TOP_LEVEL)
  set(_magcal_host_default OFF)
else()
  set(_magcal_host_default ON)
endif()
option(MAGCAL_BUILD_TESTS "Build the test suite" ${MAGCAL_IS_TOP_LEVEL})
option(MAGCAL_BUILD_HOST_SIM "Build host_sim and the benchmarks (host only)" ${_magcal_host_default})
option(MAGCAL_INSTALL "Generate the install rules (libraries, headers, CMake package, pkg-config)" ${MAGCAL_IS_TOP_LEVEL})
option(MAGCAL_SANITIZE "Build everything with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)

if(NOT MAGCAL_SCALAR STREQUAL "float" AND NOT MAGCAL_SCALAR STREQUAL "double")
  message(FATAL_ERROR "MAGCAL_SCALAR must be float or double, not '${MAGCAL_SCALAR}'")
endif()
if(NOT MAGCAL_MAX_MODEL MATCHES "^(9|12|18)$")
  message(FATAL_ERROR "MAGCAL_MAX_MODEL must be 9, 12 or 18, not '${MAGCAL_MAX_MODEL}'")
endif()
if(NOT MAGCAL_MAX_TERMS MATCHES "^(0|3|6|9|12)$")
  message(FATAL_ERROR "MAGCAL_MAX_TERMS must be 0, 3, 6, 9 or 12, not '${MAGCAL_MAX_TERMS}'")
endif()
math(EXPR MAGCAL_MAX_STATES "${MAGCAL_MAX_MODEL} + ${MAGCAL_MAX_TERMS}")
if(NOT MAGCAL_IGRF_MAX_DEGREE MATCHES "^([1-9]|1[0-3])$")
  message(FATAL_ERROR "MAGCAL_IGRF_MAX_DEGREE must be 1..13, not '${MAGCAL_IGRF_MAX_DEGREE}'")
endif()
set(MAGCAL_IGRF_FIRST_EPOCH 1900 CACHE STRING "First IGRF epoch compiled into the coefficient table (1900, 1905, ..., 2025); valid times are then FIRST_EPOCH..2030.0")
if(NOT MAGCAL_IGRF_FIRST_EPOCH MATCHES "^(19[0-9][05]|20[0-2][05])$")
  message(FATAL_ERROR "MAGCAL_IGRF_FIRST_EPOCH must be 1900, 1905, ..., 2025, not '${MAGCAL_IGRF_FIRST_EPOCH}'")
endif()

set(CMAKE_C_STANDARD 99)
set(CMAKE_C_STANDARD_REQUIRED ON)
# ISO C mode (-std=c99): gcc then does not contract a*b+c into fused
# multiply-adds, so host and target results agree to rounding.
set(CMAKE_C_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

include(cmake/MagcalFlags.cmake)
include(cmake/MagcalLibm.cmake)
# The version's one source is project(VERSION) above; the generated
# magcal/magcal_config.h (cmake/magcal_config.h.in) carries it.
set(MAGCAL_VERSION_MAJOR ${PROJECT_VERSION_MAJOR})
set(MAGCAL_VERSION_MINOR ${PROJECT_VERSION_MINOR})
set(MAGCAL_VERSION_PATCH ${PROJECT_VERSION_PATCH})

# ---------------------------------------------------------------------------
# Flight libraries. Each flavour (f32, f64) is the same source compiled with
# its own generated magcal/magcal_config.h. On the host both flavours are
# built so the tests cover both; magcal::magcal is the one MAGCAL_SCALAR names.
# ---------------------------------------------------------------------------
# The integer-only core (status names, model, integrity, persistence bytes),
# compiled once without any generated header on the include path, so it
# cannot depend on magcal_real_t, and built into every flight library.
set(MAGCAL_CORE_SOURCES src/magcal_status.c src/magcal_model.c src/magcal_integrity.c src/magcal_persist.c)
add_library(magcal_core OBJECT ${MAGCAL_CORE_SOURCES})
target_include_directories(magcal_core PRIVATE ${PROJECT_SOURCE_DIR}/include)
target_link_libraries(magcal_core PRIVATE magcal_flight_flags)
# The float filter, one file per concern (README, Layout), and the batch.
set(MAGCAL_FILTER_SOURCES src/magcal_state.c src/magcal_config.c src/magcal_sample.c src/magcal_guard.c
  src/magcal_filter.c src/magcal_adapt.c src/magcal_estimate.c src/magcal_save.c src/magcal_linalg.c src/magcal_batch.c src/magcal_vbatch.c src/magcal_vector.c
  $<TARGET_OBJECTS:magcal_core>)
set(MAGCAL_IGRF_SOURCES src/magcal_igrf.c src/magcal_igrf_frames.c src/magcal_igrf_coeffs.c $<TARGET_OBJECTS:magcal_core>)

function(magcal_add_flavour suffix real)
  set(gen "${PROJECT_BINARY_DIR}/generated/${suffix}")
  if(real STREQUAL "double")
    set(MAGCAL_REAL_IS_DOUBLE 1)
  else()
    set(MAGCAL_REAL_IS_DOUBLE 0)
  endif()
  set(MAGCAL_REAL_TYPE ${real})
  configure_file(${PROJECT_SOURCE_DIR}/cmake/magcal_config.h.in ${gen}/magcal/magcal_config.h @ONLY)

  add_library(magcal_${suffix} STATIC ${MAGCAL_FILTER_SOURCES})
  target_include_directories(magcal_${suffix} PUBLIC
    $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}/include>
    $<BUILD_INTERFACE:${gen}>
    $<INSTALL_INTERFACE:include>)
  target_link_libraries(magcal_${suffix} PRIVATE $<BUILD_INTERFACE:magcal_flight_flags>)
  if(NOT CMAKE_CROSSCOMPILING OR MAGCAL_LINK_LIBM)
    target_link_libraries(magcal_${suffix} PUBLIC m)
  endif()

  add_library(magcal_igrf_${suffix} STATIC ${MAGCAL_IGRF_SOURCES})
  target_include_directories(magcal_igrf_${suffix} PUBLIC
    $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}/include>
    $<BUILD_INTERFACE:${gen}>
    $<INSTALL_INTERFACE:include>)
  target_link_libraries(magcal_igrf_${suffix} PRIVATE $<BUILD_INTERFACE:magcal_flight_flags>)
  if(NOT CMAKE_CROSSCOMPILING OR MAGCAL_LINK_LIBM)
    target_link_libraries(magcal_igrf_${suffix} PUBLIC m)
  endif()
endfunction()

if(MAGCAL_SCALAR STREQUAL "double")
  set(MAGCAL_SELECTED f64)
else()
  set(MAGCAL_SELECTED f32)
endif()

if(CMAKE_CROSSCOMPILING)
  set(MAGCAL_FLAVOURS ${MAGCAL_SELECTED})
else()
  set(MAGCAL_FLAVOURS f32 f64)
endif()
foreach(fl ${MAGCAL_FLAVOURS})
  if(fl STREQUAL "f64")
    magcal_add_flavour(f64 double)
  else()
    magcal_add_flavour(f32 float)
  endif()
endforeach()

# Fixed-point filter (integer only, every target; no magcal_real_t):
# include/magcal/magcal_q31.h, which includes magcal_status.h only, so no
# generated header is on its include path.
add_library(magcal_q31 STATIC src/magcal_q31.c src/magcal_q31_math.c
  $<TARGET_OBJECTS:magcal_core>)
target_include_directories(magcal_q31 PUBLIC
  $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}/include>
  $<INSTALL_INTERFACE:include>)
target_link_libraries(magcal_q31 PRIVATE $<BUILD_INTERFACE:magcal_flight_flags>)
add_library(magcal::q31 ALIAS magcal_q31)

add_library(magcal::magcal ALIAS magcal_${MAGCAL_SELECTED})
set_target_properties(magcal_${MAGCAL_SELECTED} PROPERTIES OUTPUT_NAME magcal EXPORT_NAME magcal)
if(TARGET magcal_igrf_${MAGCAL_SELECTED})
  add_library(magcal::igrf ALIAS magcal_igrf_${MAGCAL_SELECTED})
  set_target_properties(magcal_igrf_${MAGCAL_SELECTED} PROPERTIES OUTPUT_NAME magcal_igrf EXPORT_NAME igrf)
endif()

# ---------------------------------------------------------------------------
# magcal_version() (src/magcal_version.c): compiled once with the selected
# flavour's generated header, which carries the version (the same in every
# flavour), and linked into every flight library; its header,
# magcal/magcal_version.h, needs no generated header, so the integer-only
# q31 library has it too.
# ---------------------------------------------------------------------------
add_library(magcal_version_obj OBJECT src/magcal_version.c)
target_include_directories(magcal_version_obj PRIVATE ${PROJECT_SOURCE_DIR}/include
  ${PROJECT_BINARY_DIR}/generated/${MAGCAL_SELECTED})
target_link_libraries(magcal_version_obj PRIVATE magcal_flight_flags)
foreach(_magcal_lib magcal_f32 magcal_f64 magcal_igrf_f32 magcal_igrf_f64 magcal_q31)
  if(TARGET ${_magcal_lib})
    target_sources(${_magcal_lib} PRIVATE $<TARGET_OBJECTS:magcal_version_obj>)
  endif()
endforeach()

# ---------------------------------------------------------------------------
# Install and export: find_package(magcal) gives magcal::magcal (and
# magcal::igrf, magcal::q31); pkg-config: magcal, magcal-igrf, magcal-q31.
# Only with MAGCAL_INSTALL (default: when magcal is the top-level project).
# ---------------------------------------------------------------------------
include(GNUInstallDirs)
if(MAGCAL_INSTALL)
include(CMakePackageConfigHelpers)
set(_magcal_install_targets magcal_${MAGCAL_SELECTED})
if(TARGET magcal_igrf_${MAGCAL_SELECTED})
  list(APPEND _magcal_install_targets magcal_igrf_${MAGCAL_SELECTED})
endif()
if(TARGET magcal_q31)
  list(APPEND _magcal_install_targets magcal_q31)
endif()
install(TARGETS ${_magcal_install_targets} EXPORT magcalTargets
  ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
  INCLUDES DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
install(DIRECTORY include/magcal DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
install(FILES ${PROJECT_BINARY_DIR}/generated/${MAGCAL_SELECTED}/magcal/magcal_config.h
  DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/magcal)
install(EXPORT magcalTargets NAMESPACE magcal:: DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/magcal)
configure_package_config_file(cmake/magcalConfig.cmake.in
  ${PROJECT_BINARY_DIR}/magcalConfig.cmake
  INSTALL_DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/magcal)
write_basic_package_version_file(${PROJECT_BINARY_DIR}/magcalConfigVersion.cmake
  COMPATIBILITY SameMinorVersion)
install(FILES ${PROJECT_BINARY_DIR}/magcalConfig.cmake ${PROJECT_BINARY_DIR}/magcalConfigVersion.cmake
  DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/magcal)
include(cmake/MagcalPkgConfig.cmake)
endif()

# ---------------------------------------------------------------------------
# Host tools, tests
# ---------------------------------------------------------------------------
if(MAGCAL_BUILD_HOST_SIM OR MAGCAL_BUILD_TESTS)
  add_subdirectory(test/support)
endif()
if(MAGCAL_BUILD_HOST_SIM)
  add_subdirectory(host_sim)
  add_subdirectory(bench)
endif()
if(MAGCAL_BUILD_TESTS)
  enable_testing()
  include(cmake/MagcalTesting.cmake)
  add_subdirectory(test)
endif()
