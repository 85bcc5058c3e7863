# SPDX-License-Identifier: Apache-2.0
# Benchmark programs: they print measured figures; they are not tests.
foreach(fl ${MAGCAL_FLAVOURS})
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/bench_filter.c)
    add_executable(bench_filter_${fl} bench_filter.c)
    target_link_libraries(bench_filter_${fl} PRIVATE magcal_${fl} magcal_test_support magcal_host_flags)
    target_include_directories(bench_filter_${fl} PRIVATE ${PROJECT_SOURCE_DIR}/test/support)
  endif()
endforeach()
foreach(part igrf accuracy)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${part}/CMakeLists.txt)
    add_subdirectory(${part})
  endif()
endforeach()
