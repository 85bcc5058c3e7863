# SPDX-License-Identifier: Apache-2.0
# Install this build into a scratch prefix, then build and run a separate
# CMake project that finds the library with find_package(magcal) (and is
# refused other minor versions), and the same program built with the flags
# pkg-config gives.
if(CMAKE_CROSSCOMPILING OR NOT MAGCAL_INSTALL)
  return()
endif()
add_test(NAME consumer_find_package
  COMMAND ${CMAKE_COMMAND}
    -DBUILD_DIR=${PROJECT_BINARY_DIR}
    -DWORK_DIR=${CMAKE_CURRENT_BINARY_DIR}/work
    -DPROJECT_DIR=${CMAKE_CURRENT_SOURCE_DIR}/project
    -DGENERATOR=${CMAKE_GENERATOR}
    -DLIBDIR=${CMAKE_INSTALL_LIBDIR}
    -DC_COMPILER=${CMAKE_C_COMPILER}
    -DCONSUMER_C_FLAGS=$<IF:$<BOOL:${MAGCAL_SANITIZE}>,-fsanitize=address$<COMMA>undefined,>
    -P ${CMAKE_CURRENT_SOURCE_DIR}/run_consumer.cmake)
set_tests_properties(consumer_find_package PROPERTIES LABELS "consumer" TIMEOUT 300)
