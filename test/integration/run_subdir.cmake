# SPDX-License-Identifier: Apache-2.0
# ctest script: subdir/ configured, built and run; magcal's install rules
# must be absent from the sub-build.   -DSRC= -DWORK= -DGENERATOR= -DVERSION=
file(REMOVE_RECURSE ${WORK})
function(run)
  execute_process(COMMAND ${ARGN} RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE out)
  if(NOT rc EQUAL 0)
    message(FATAL_ERROR "failed (${rc}): ${ARGN}\n${out}")
  endif()
  set(last_out "${out}" PARENT_SCOPE)
endfunction()
run(${CMAKE_COMMAND} -S ${CMAKE_CURRENT_LIST_DIR}/subdir -B ${WORK} -G ${GENERATOR} -DCMAKE_BUILD_TYPE=Release
    -DMAGCAL_DIR=${SRC} -DMAGCAL_EXPECTED_VERSION=${VERSION})
run(${CMAKE_COMMAND} --build ${WORK} -j2)
run(${WORK}/consumer)
message(STATUS "${last_out}")
file(READ ${WORK}/magcal/cmake_install.cmake inst)
if(inst MATCHES "magcalTargets|libmagcal|include/magcal")
  message(FATAL_ERROR "magcal as a sub-project has install rules")
endif()
