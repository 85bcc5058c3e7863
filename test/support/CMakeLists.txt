# SPDX-License-Identifier: Apache-2.0
# Test support: the small synthetic generator (double, flavour-independent).
add_library(magcal_test_support STATIC synth.c)
target_include_directories(magcal_test_support PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(magcal_test_support PRIVATE magcal_host_flags PUBLIC m)
