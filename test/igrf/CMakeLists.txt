# SPDX-License-Identifier: Apache-2.0
# IGRF-14 component tests.
#
# Library tests, both flavours (magcal_add_test ... IGRF).
# test_igrf_reference reads data/igrf14/ under $MAGCAL_SOURCE_DIR (host
# only); test_igrf_api needs no files and also runs on emulated targets.
magcal_add_test(NAME test_igrf_reference SOURCES test_igrf_reference.c IGRF HOST_ONLY LABELS igrf)
magcal_add_test(NAME test_igrf_api SOURCES test_igrf_api.c IGRF LABELS igrf)
magcal_add_test(NAME test_igrf_frames SOURCES test_igrf_frames.c IGRF LABELS igrf)

if(CMAKE_CROSSCOMPILING)
  return()
endif()

# host_sim igrf run as a program on small CSV files (float64 only: host_sim
# links magcal_igrf_f64).
if(TARGET host_sim)
  magcal_add_test(NAME test_hostsim_igrf SOURCES test_hostsim_igrf.c FLAVOURS f64 IGRF HOST_ONLY
                  LIBS hostsim_common LABELS igrf host_sim)
  target_compile_definitions(test_hostsim_igrf_f64 PRIVATE
    HOSTSIM_EXE="$<TARGET_FILE:host_sim>" TEST_WORK_DIR="${CMAKE_CURRENT_BINARY_DIR}")
  add_dependencies(test_hostsim_igrf_f64 host_sim)
endif()

# Reduced-footprint builds: the same sources with other MAGCAL_IGRF_MAX_DEGREE
# and MAGCAL_IGRF_FIRST_EPOCH values (float64).
function(igrf_footprint_variant name degree first_epoch)
  set(gen ${CMAKE_CURRENT_BINARY_DIR}/${name}_config)
  set(MAGCAL_REAL_IS_DOUBLE 1)
  set(MAGCAL_REAL_TYPE double)
  set(MAGCAL_MAX_MODEL 18)
  set(MAGCAL_MAX_TERMS 0)
  set(MAGCAL_MAX_STATES 18)
  set(MAGCAL_IGRF_MAX_DEGREE ${degree})
  set(MAGCAL_IGRF_FIRST_EPOCH ${first_epoch})
  configure_file(${PROJECT_SOURCE_DIR}/cmake/magcal_config.h.in ${gen}/magcal/magcal_config.h @ONLY)
  add_library(${name}_lib STATIC ${PROJECT_SOURCE_DIR}/src/magcal_igrf.c ${PROJECT_SOURCE_DIR}/src/magcal_igrf_coeffs.c
    $<TARGET_OBJECTS:magcal_core>)
  target_include_directories(${name}_lib PUBLIC ${gen} ${PROJECT_SOURCE_DIR}/include)
  target_link_libraries(${name}_lib PRIVATE magcal_flight_flags PUBLIC m)
  add_executable(${name} test_igrf_footprint.c)
  target_link_libraries(${name} PRIVATE ${name}_lib ${MAGCAL_CMOCKA_TARGET} magcal_host_flags)
  add_test(NAME ${name} COMMAND ${name})
  set_tests_properties(${name} PROPERTIES LABELS "igrf;f64" ENVIRONMENT "MAGCAL_SOURCE_DIR=${PROJECT_SOURCE_DIR}")
endfunction()
igrf_footprint_variant(test_igrf_footprint_d13_2020 13 2020)
igrf_footprint_variant(test_igrf_footprint_d8_1900 8 1900)

# The committed coefficient table is what the generator makes of the
# committed .shc: regenerate into the build tree and compare byte for byte.
find_package(Python3 COMPONENTS Interpreter)
if(Python3_Interpreter_FOUND)
  add_test(NAME igrf_coeffs_generate
    COMMAND ${Python3_EXECUTABLE} ${PROJECT_SOURCE_DIR}/tools/gen_igrf_coeffs.py
            --shc ${PROJECT_SOURCE_DIR}/data/igrf14/IGRF14.shc
            --out ${CMAKE_CURRENT_BINARY_DIR}/magcal_igrf_coeffs.c)
  set_tests_properties(igrf_coeffs_generate PROPERTIES FIXTURES_SETUP igrf_coeffs LABELS igrf)
  add_test(NAME igrf_coeffs_up_to_date
    COMMAND ${CMAKE_COMMAND} -E compare_files
            ${CMAKE_CURRENT_BINARY_DIR}/magcal_igrf_coeffs.c ${PROJECT_SOURCE_DIR}/src/magcal_igrf_coeffs.c)
  set_tests_properties(igrf_coeffs_up_to_date PROPERTIES FIXTURES_REQUIRED igrf_coeffs LABELS igrf)
else()
  message(WARNING "python3 not found: the test igrf_coeffs_up_to_date is not defined")
endif()
