# SPDX-License-Identifier: Apache-2.0
# Integration tests: magcal as a firmware team uses it (docs/integration.md).
#   integration_default_config       config/magcal/magcal_config.h == the generated header
#   integration_make_host[_double]   make/Makefile alone, a program on the archive
#   integration_make_cortex_m0plus   the same for Cortex-M0+, the firmware on QEMU microbit
#   integration_fetchcontent_<cpu>   firmware/ with its own toolchain file, FetchContent, QEMU
#   integration_fetchcontent_git_cortex_m4f   the same, cloning the repository by file:// URL
#   integration_subdirectory         add_subdirectory into a host project: only the libraries
#   integration_docs                 the docs' firmware example is app.c; the README example compiles
#   integration_manifests            zephyr/ and library.json: file lists and flags, built and run
# The Arm ones need arm-none-eabi-gcc and qemu-system-arm (tools/deps.sh cross).
if(CMAKE_CROSSCOMPILING)
  return()
endif()

add_test(NAME integration_default_config
  COMMAND ${CMAKE_COMMAND} -DCC=${CMAKE_C_COMPILER} -DSRC=${PROJECT_SOURCE_DIR}
    -DGEN=${PROJECT_BINARY_DIR}/generated -DWORK=${CMAKE_CURRENT_BINARY_DIR}/default_config -DTERMS=${MAGCAL_MAX_TERMS}
    -P ${CMAKE_CURRENT_SOURCE_DIR}/check_default_config.cmake)

# The flight sources of the CMake build, for the manifests to be compared with.
set(_integration_flight)
foreach(t magcal_${MAGCAL_SELECTED} magcal_igrf_${MAGCAL_SELECTED} magcal_q31 magcal_core magcal_version_obj)
  if(TARGET ${t})
    get_target_property(_srcs ${t} SOURCES)
    foreach(f ${_srcs})
      if(f MATCHES "\\.c$" AND NOT f MATCHES "^\\$<")
        get_filename_component(f ${f} ABSOLUTE BASE_DIR ${PROJECT_SOURCE_DIR})
        list(APPEND _integration_flight ${f})
      endif()
    endforeach()
  endif()
endforeach()
list(REMOVE_DUPLICATES _integration_flight)
list(JOIN _integration_flight "\n" _integration_flight)
file(WRITE ${CMAKE_CURRENT_BINARY_DIR}/cmake_flight_sources.txt "${_integration_flight}\n")

find_package(Python3 COMPONENTS Interpreter)
if(Python3_FOUND)
  add_test(NAME integration_docs
    COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/check_docs.py ${PROJECT_SOURCE_DIR}
      ${PROJECT_BINARY_DIR}/generated/${MAGCAL_SELECTED} ${CMAKE_C_COMPILER} ${CMAKE_CURRENT_BINARY_DIR}/docs)
endif()

add_test(NAME integration_subdirectory
  COMMAND ${CMAKE_COMMAND} -DSRC=${PROJECT_SOURCE_DIR} -DGENERATOR=${CMAKE_GENERATOR} -DVERSION=${PROJECT_VERSION}
    -DWORK=${CMAKE_CURRENT_BINARY_DIR}/subdirectory -P ${CMAKE_CURRENT_SOURCE_DIR}/run_subdir.cmake)

find_program(MAGCAL_MAKE_PROGRAM NAMES make gmake)
if(MAGCAL_MAKE_PROGRAM)
  foreach(mode host host-double)
    string(REPLACE "-" "_" name ${mode})
    add_test(NAME integration_make_${name}
      COMMAND ${CMAKE_COMMAND} -DCC=${CMAKE_C_COMPILER} -DSRC=${PROJECT_SOURCE_DIR} -DMODE=${mode}
        -DVERSION=${PROJECT_VERSION} -DWORK=${CMAKE_CURRENT_BINARY_DIR}/make_${name}
        -P ${CMAKE_CURRENT_SOURCE_DIR}/run_make.cmake)
  endforeach()
endif()

find_program(MAGCAL_ARM_GCC arm-none-eabi-gcc)
find_program(MAGCAL_QEMU_ARM qemu-system-arm)
get_property(_integration_tests DIRECTORY PROPERTY TESTS)
set_tests_properties(${_integration_tests} PROPERTIES LABELS "integration")
if(NOT MAGCAL_ARM_GCC OR NOT MAGCAL_QEMU_ARM)
  message(STATUS "integration tests for Cortex-M skipped: no arm-none-eabi-gcc or qemu-system-arm (tools/deps.sh cross)")
  return()
endif()
if(MAGCAL_MAKE_PROGRAM)
  add_test(NAME integration_make_cortex_m0plus
    COMMAND ${CMAKE_COMMAND} -DSRC=${PROJECT_SOURCE_DIR} -DMODE=cortex-m0plus
      -DWORK=${CMAKE_CURRENT_BINARY_DIR}/make_cortex_m0plus -P ${CMAKE_CURRENT_SOURCE_DIR}/run_make.cmake)
endif()
# The same from a clone of the repository by URL (needs git and a git
# checkout; tests the committed tree).
find_package(Git QUIET)
if(GIT_FOUND AND EXISTS ${PROJECT_SOURCE_DIR}/.git)
  add_test(NAME integration_fetchcontent_git_cortex_m4f
    COMMAND ${CMAKE_COMMAND} -DSRC=${PROJECT_SOURCE_DIR} -DCPU=cortex-m4f -DGENERATOR=${CMAKE_GENERATOR} -DFETCH=git
      -DWORK=${CMAKE_CURRENT_BINARY_DIR}/fetchcontent_git_cortex_m4f -P ${CMAKE_CURRENT_SOURCE_DIR}/run_firmware.cmake)
  set_tests_properties(integration_fetchcontent_git_cortex_m4f PROPERTIES TIMEOUT 600)
endif()
foreach(cpu cortex-m4f cortex-m0plus)
  string(REPLACE "-" "_" name ${cpu})
  add_test(NAME integration_fetchcontent_${name}
    COMMAND ${CMAKE_COMMAND} -DSRC=${PROJECT_SOURCE_DIR} -DCPU=${cpu} -DGENERATOR=${CMAKE_GENERATOR}
      -DWORK=${CMAKE_CURRENT_BINARY_DIR}/fetchcontent_${name} -P ${CMAKE_CURRENT_SOURCE_DIR}/run_firmware.cmake)
  set_tests_properties(integration_fetchcontent_${name} PROPERTIES TIMEOUT 600)
endforeach()
if(Python3_FOUND)
  add_test(NAME integration_manifests
    COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/check_manifests.py ${PROJECT_SOURCE_DIR}
      ${CMAKE_CURRENT_BINARY_DIR}/cmake_flight_sources.txt ${CMAKE_CURRENT_BINARY_DIR}/manifests ${PROJECT_VERSION})
  set_tests_properties(integration_manifests PROPERTIES TIMEOUT 600)
endif()
get_property(_integration_tests DIRECTORY PROPERTY TESTS)
set_tests_properties(${_integration_tests} PROPERTIES LABELS "integration")
