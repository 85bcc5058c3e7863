# SPDX-License-Identifier: Apache-2.0
# Unit and convergence tests of the filter core; each runs for every flavour
# and, when cross-compiling, on the emulated target.
set(_unit_tests
  test_linalg        # Cholesky and its failure path, 3x3 definiteness
  test_blocks        # unscented weights, sigma-point transform vs finite differences
  test_badinput      # every bad input, bad configuration and call error
  test_convergence   # known-truth convergence, noise floor, NEES over seeds
  test_persistence   # save/restore round trip and every refused buffer
  test_upsets        # bit flips across the filter object: detection and recovery
  test_divergence    # a bias step beyond the gate is tracked, not rejected forever
)
# The status vocabulary (names, ranges, flags) of every component.
magcal_add_test(NAME test_status SOURCES test_status.c IGRF LABELS unit)
foreach(t ${_unit_tests})
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${t}.c)
    magcal_add_test(NAME ${t} SOURCES ${t}.c LIBS magcal_test_support LABELS unit TIMEOUT 600)
    foreach(fl ${MAGCAL_FLAVOURS})
      if(TARGET ${t}_${fl})
        target_include_directories(${t}_${fl} PRIVATE ${PROJECT_SOURCE_DIR}/src)
      endif()
    endforeach()
  endif()
endforeach()
