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
  test_adapt         # self-checks and adaptation: jumps, spikes, noise, drift, lag
  test_terms         # issue 14 terms: input checks and hold, layout, load, persistence, upsets
  test_jump_at_bound # a bias jump whose move would cross max_bias_nT: flagged, opened, not moved
  test_restore_oldest # a buffer of the oldest format (no adaptation block, no misalignment) into a filter with it
  test_noise_scale_range # the noise adaptation's scaling of P refused where a variance would leave its range
  test_step_undo_at_bound # a tentative reading step whose move would cross max_bias_nT: refused, then undone (the opening removed)
)
# The status vocabulary (names, ranges, flags) of every component.
magcal_add_test(NAME test_status SOURCES test_status.c IGRF LABELS unit)
# Documented error statuses the other unit tests do not produce (branch coverage, tools/coverage.sh).
magcal_add_test(NAME test_branches_float SOURCES test_branches_float.c IGRF LABELS unit)
foreach(fl ${MAGCAL_FLAVOURS})
  if(TARGET test_branches_float_${fl})
    target_include_directories(test_branches_float_${fl} PRIVATE ${PROJECT_SOURCE_DIR}/src)
  endif()
endforeach()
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

# Every public header compiles alone (one translation unit each, included
# twice for the guard) as C99 and as C++11, warnings as errors. The
# integer-only headers (no magcal_real_t) are compiled without the generated
# configuration on the include path, which proves they do not need it.
# Host only (the compilers are the point, not the target).
if(CMAKE_CROSSCOMPILING)
  return()
endif()
set(_int_headers magcal_status.h magcal_q31.h magcal_version.h)
file(GLOB _pub_headers RELATIVE ${PROJECT_SOURCE_DIR}/include/magcal ${PROJECT_SOURCE_DIR}/include/magcal/*.h)
list(REMOVE_ITEM _pub_headers magcal_adapt.h) # issue 12, not wired in yet
include(CheckLanguage)
check_language(CXX)
if(CMAKE_CXX_COMPILER)
  enable_language(CXX)
  set(_hdr_langs c cpp)
else()
  set(_hdr_langs c)
endif()
foreach(lang ${_hdr_langs})
  set(_dir ${CMAKE_CURRENT_BINARY_DIR}/headers_${lang})
  set(_srcs)
  set(_calls)
  set(_decls)
  foreach(h ${_pub_headers})
    string(MAKE_C_IDENTIFIER ${h} id)
    set(src ${_dir}/${id}.${lang})
    file(WRITE ${src}.in "#include \"magcal/${h}\"\n#include \"magcal/${h}\"\nint probe_${id}(void);\nint probe_${id}(void) { return 1; }\n")
    configure_file(${src}.in ${src} COPYONLY)
    list(APPEND _srcs ${src})
    string(APPEND _decls "int probe_${id}(void);\n")
    string(APPEND _calls " + probe_${id}()")
    if(h IN_LIST _int_headers)
      set_source_files_properties(${src} PROPERTIES INCLUDE_DIRECTORIES ${PROJECT_SOURCE_DIR}/include)
    else()
      set_source_files_properties(${src} PROPERTIES INCLUDE_DIRECTORIES
        "${PROJECT_SOURCE_DIR}/include;${PROJECT_BINARY_DIR}/generated/${MAGCAL_SELECTED}")
    endif()
  endforeach()
  list(LENGTH _pub_headers _count)
  file(WRITE ${_dir}/main.${lang}.in "${_decls}int main(void) { return (0${_calls}) == ${_count} ? 0 : 1; }\n")
  configure_file(${_dir}/main.${lang}.in ${_dir}/main.${lang} COPYONLY)
  add_executable(test_headers_${lang} ${_dir}/main.${lang} ${_srcs})
  if(lang STREQUAL "c")
    set_target_properties(test_headers_${lang} PROPERTIES C_STANDARD 99 C_STANDARD_REQUIRED ON C_EXTENSIONS OFF)
  else()
    set_target_properties(test_headers_${lang} PROPERTIES CXX_STANDARD 11 CXX_STANDARD_REQUIRED ON CXX_EXTENSIONS OFF)
  endif()
  target_compile_options(test_headers_${lang} PRIVATE -Wall -Wextra -Wpedantic -pedantic-errors -Werror)
  add_test(NAME test_headers_${lang} COMMAND test_headers_${lang})
  set_tests_properties(test_headers_${lang} PROPERTIES LABELS "unit;headers")
endforeach()
