# SPDX-License-Identifier: Apache-2.0
# ctest script: install, configure the consumer against the install, build, run.
file(REMOVE_RECURSE ${WORK_DIR})
function(run)
  execute_process(COMMAND ${ARGN} RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
  if(NOT rc EQUAL 0)
    message(FATAL_ERROR "failed (${rc}): ${ARGN}\n${out}\n${err}")
  endif()
  message(STATUS "${out}")
endfunction()
run(${CMAKE_COMMAND} --install ${BUILD_DIR} --prefix ${WORK_DIR}/prefix)
run(${CMAKE_COMMAND} -S ${PROJECT_DIR} -B ${WORK_DIR}/build -G ${GENERATOR}
    -DCMAKE_PREFIX_PATH=${WORK_DIR}/prefix -DCMAKE_BUILD_TYPE=Release
    "-DCMAKE_C_FLAGS=${CONSUMER_C_FLAGS}" "-DCMAKE_EXE_LINKER_FLAGS=${CONSUMER_C_FLAGS}")
run(${CMAKE_COMMAND} --build ${WORK_DIR}/build)
run(${WORK_DIR}/build/consumer)
# pkg-config: the same program built by hand with the flags of magcal.pc
# (relocatable: the prefix given to --install is not the configured one).
set(ENV{PKG_CONFIG_PATH} ${WORK_DIR}/prefix/${LIBDIR}/pkgconfig)
execute_process(COMMAND pkg-config --modversion magcal OUTPUT_VARIABLE pcver OUTPUT_STRIP_TRAILING_WHITESPACE
  RESULT_VARIABLE rc)
execute_process(COMMAND pkg-config --cflags --libs magcal OUTPUT_VARIABLE pcflags OUTPUT_STRIP_TRAILING_WHITESPACE)
if(NOT rc EQUAL 0 OR NOT pcflags MATCHES "-lmagcal")
  message(FATAL_ERROR "pkg-config magcal: rc ${rc}, flags '${pcflags}'")
endif()
separate_arguments(pcflags UNIX_COMMAND "${pcflags}")
separate_arguments(cflags UNIX_COMMAND "${CONSUMER_C_FLAGS}")
run(${C_COMPILER} -std=c99 ${cflags} "-DCONSUMER_PACKAGE_VERSION=\"${pcver}\"" ${PROJECT_DIR}/main.c
    -o ${WORK_DIR}/consumer_pc ${pcflags})
run(${WORK_DIR}/consumer_pc)
message(STATUS "pkg-config build: ${pcflags}")
# The version check: before 1.0 a minor release may break the API
# (SameMinorVersion), so 0.1 and 0.3 must be refused, as must 1.0.
file(READ ${WORK_DIR}/prefix/${LIBDIR}/cmake/magcal/magcalConfigVersion.cmake cfgver)
string(REGEX MATCH "PACKAGE_VERSION \"([0-9]+)\\.([0-9]+)\\.([0-9]+)\"" _ "${cfgver}")
set(major ${CMAKE_MATCH_1})
set(minor ${CMAKE_MATCH_2})
math(EXPR below "${minor} - 1")
math(EXPR above "${minor} + 1")
math(EXPR next_major "${major} + 1")
set(refused ${major}.${above} ${next_major}.0)
if(below GREATER_EQUAL 0)
  list(APPEND refused ${major}.${below})
endif()
foreach(v ${refused})
  execute_process(COMMAND ${CMAKE_COMMAND} -S ${PROJECT_DIR} -B ${WORK_DIR}/refused-${v} -G ${GENERATOR}
      -DCMAKE_PREFIX_PATH=${WORK_DIR}/prefix -DMAGCAL_WANT=${v}
    RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
  if(rc EQUAL 0 OR NOT err MATCHES "magcal")
    message(FATAL_ERROR "find_package(magcal ${v}) accepted version ${major}.${minor}:\n${out}\n${err}")
  endif()
  message(STATUS "find_package(magcal ${v}) refused, as it must be")
endforeach()
