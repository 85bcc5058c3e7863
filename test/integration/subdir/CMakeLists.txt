# SPDX-License-Identifier: Apache-2.0
# A host project that takes magcal in with add_subdirectory, as a firmware
# repository with magcal vendored would: magcal must bring its libraries
# only, and they must work (test/consumer/project/main.c converges).
cmake_minimum_required(VERSION 3.20)
project(magcal_subdir_user LANGUAGES C)
add_subdirectory(${MAGCAL_DIR} magcal)
foreach(opt MAGCAL_BUILD_TESTS MAGCAL_BUILD_HOST_SIM MAGCAL_INSTALL MAGCAL_WERROR)
  if(${opt})
    message(FATAL_ERROR "${opt} is ON in a sub-project")
  endif()
endforeach()
foreach(t host_sim bench_filter_f32 magcal_test_support)
  if(TARGET ${t})
    message(FATAL_ERROR "magcal made ${t} in a sub-project")
  endif()
endforeach()
add_executable(consumer ${MAGCAL_DIR}/test/consumer/project/main.c)
target_compile_definitions(consumer PRIVATE "CONSUMER_PACKAGE_VERSION=\"${MAGCAL_EXPECTED_VERSION}\"")
target_link_libraries(consumer PRIVATE magcal::magcal)
