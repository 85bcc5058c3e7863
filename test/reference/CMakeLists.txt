# SPDX-License-Identifier: Apache-2.0
# Reference test: the C library (float64) against an independent C++17/Eigen
# implementation of the same filter. Host only; Eigen never reaches flight code.
enable_language(CXX)
find_package(Eigen3 3.4 REQUIRED NO_MODULE)

magcal_add_test(NAME test_reference
  SOURCES test_reference.cpp magcal_ref.cpp
  FLAVOURS f64 HOST_ONLY
  LIBS Eigen3::Eigen magcal_test_support
  LABELS reference
  TIMEOUT 120)

if(TARGET test_reference_f64)
  set_target_properties(test_reference_f64 PROPERTIES
    CXX_STANDARD 17 CXX_STANDARD_REQUIRED ON CXX_EXTENSIONS OFF)
endif()
