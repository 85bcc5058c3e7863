# SPDX-License-Identifier: Apache-2.0
# ctest script: the shipped config/magcal/magcal_config.h agrees with the
# CMake-generated header of a default build, every value and the version
# included, and with MAGCAL_CONFIG_HEADER=double_config.h it agrees with the
# generated float64 header. Also: the two define the same public MAGCAL_*
# macros, so a macro added to cmake/magcal_config.h.in must be added to the
# shipped header too.
# The build's MAGCAL_MAX_TERMS (12 on the host by default, 0 in the shipped
# header) is given to the shipped header as MAGCAL_MAX_TERM_STATES_COMPILED.
#   -DCC= -DSRC= (source root) -DGEN= (generated/ of a default build) -DWORK= -DTERMS=
file(REMOVE_RECURSE ${WORK})
file(MAKE_DIRECTORY ${WORK})
set(here ${CMAKE_CURRENT_LIST_DIR})

function(probe name)
  execute_process(COMMAND ${CC} -std=c99 -Wall -Werror ${ARGN} ${here}/probe_config.c -o ${WORK}/${name}
    RESULT_VARIABLE rc ERROR_VARIABLE err)
  if(NOT rc EQUAL 0)
    message(FATAL_ERROR "probe ${name}: compile failed:\n${err}")
  endif()
  execute_process(COMMAND ${WORK}/${name} OUTPUT_VARIABLE out RESULT_VARIABLE rc)
  if(NOT rc EQUAL 0)
    message(FATAL_ERROR "probe ${name}: run failed")
  endif()
  # the public macro names
  execute_process(COMMAND ${CC} -std=c99 -dM -E ${ARGN} ${here}/probe_config.c OUTPUT_VARIABLE defs)
  string(REGEX MATCHALL "#define MAGCAL_[A-Z0-9_]+" names "${defs}")
  list(FILTER names EXCLUDE REGEX "MAGCAL_CONFIG_STR|MAGCAL_DEFAULT_CONFIG_H|MAGCAL_MAGCAL_CONFIG_H|MAGCAL_CONFIG_HEADER")
  list(SORT names)
  set(${name}_out "${out}" PARENT_SCOPE)
  set(${name}_names "${names}" PARENT_SCOPE)
endfunction()

function(agree a b)
  if(NOT "${${a}_out}" STREQUAL "${${b}_out}")
    message(FATAL_ERROR "${a} and ${b} disagree:\n--- ${a}\n${${a}_out}--- ${b}\n${${b}_out}")
  endif()
  if(NOT "${${a}_names}" STREQUAL "${${b}_names}")
    message(FATAL_ERROR "${a} and ${b} define different macros:\n${${a}_names}\n${${b}_names}")
  endif()
  message(STATUS "${a} == ${b}:\n${${a}_out}")
endfunction()

if(NOT DEFINED TERMS)
  set(TERMS 0)
endif()
probe(shipped -I${SRC}/config -DMAGCAL_MAX_TERM_STATES_COMPILED=${TERMS})
probe(generated_f32 -I${GEN}/f32)
agree(shipped generated_f32)
probe(shipped_double -I${SRC}/config -DMAGCAL_MAX_TERM_STATES_COMPILED=${TERMS} -I${here}/override -DMAGCAL_CONFIG_HEADER=double_config.h)
probe(generated_f64 -I${GEN}/f64)
agree(shipped_double generated_f64)
# An invalid override must stop the build, not pass silently.
file(WRITE ${WORK}/bad_config.h "#define MAGCAL_MAX_STATES 10\n")
execute_process(COMMAND ${CC} -std=c99 -I${SRC}/config -I${WORK} -DMAGCAL_CONFIG_HEADER=bad_config.h
    -c ${here}/probe_config.c -o ${WORK}/bad.o RESULT_VARIABLE rc ERROR_VARIABLE err)
if(rc EQUAL 0 OR NOT err MATCHES "MAGCAL_MAX_STATES must be")
  message(FATAL_ERROR "MAGCAL_MAX_STATES 10 was accepted:\n${err}")
endif()
