# SPDX-License-Identifier: Apache-2.0
# Zephyr glue (zephyr/module.yml): magcal's flight sources as one Zephyr
# library, its configuration header generated from the Kconfig options with
# the same template as the CMake build (cmake/magcal_config.h.in), the
# version read from project(VERSION) in the top-level CMakeLists.txt.
if(CONFIG_MAGCAL)
  get_filename_component(MAGCAL_DIR ${CMAKE_CURRENT_LIST_DIR}/.. ABSOLUTE)

  file(STRINGS ${MAGCAL_DIR}/CMakeLists.txt _magcal_project REGEX "^project\\(magcal VERSION ")
  if(NOT _magcal_project MATCHES "VERSION ([0-9]+)\\.([0-9]+)\\.([0-9]+)")
    message(FATAL_ERROR "magcal: no project(magcal VERSION x.y.z) in ${MAGCAL_DIR}/CMakeLists.txt")
  endif()
  set(MAGCAL_VERSION_MAJOR ${CMAKE_MATCH_1})
  set(MAGCAL_VERSION_MINOR ${CMAKE_MATCH_2})
  set(MAGCAL_VERSION_PATCH ${CMAKE_MATCH_3})

  if(CONFIG_MAGCAL_DOUBLE)
    set(MAGCAL_REAL_IS_DOUBLE 1)
    set(MAGCAL_REAL_TYPE double)
  else()
    set(MAGCAL_REAL_IS_DOUBLE 0)
    set(MAGCAL_REAL_TYPE float)
  endif()
  if(NOT CONFIG_MAGCAL_MAX_STATES MATCHES "^(9|12|18)$")
    message(FATAL_ERROR "CONFIG_MAGCAL_MAX_STATES must be 9, 12 or 18, not '${CONFIG_MAGCAL_MAX_STATES}'")
  endif()
  set(MAGCAL_MAX_MODEL ${CONFIG_MAGCAL_MAX_STATES})
  set(MAGCAL_MAX_TERMS 0)
  set(MAGCAL_MAX_STATES ${CONFIG_MAGCAL_MAX_STATES})
  set(MAGCAL_IGRF_MAX_DEGREE ${CONFIG_MAGCAL_IGRF_MAX_DEGREE})
  set(MAGCAL_IGRF_FIRST_EPOCH ${CONFIG_MAGCAL_IGRF_FIRST_EPOCH})
  set(_magcal_gen ${CMAKE_CURRENT_BINARY_DIR}/generated)
  configure_file(${MAGCAL_DIR}/cmake/magcal_config.h.in ${_magcal_gen}/magcal/magcal_config.h @ONLY)

  file(GLOB _magcal_sources ${MAGCAL_DIR}/src/*.c)
  zephyr_include_directories(${MAGCAL_DIR}/include ${_magcal_gen})
  zephyr_library_named(magcal)
  zephyr_library_sources(${_magcal_sources})
  # As the CMake build: ISO C99 without contraction into fused multiply-adds
  # (docs/integration.md), sqrtf as one instruction on FPU targets.
  zephyr_library_compile_options(-std=c99 -ffp-contract=off -fno-math-errno)
endif()
