# SPDX-License-Identifier: Apache-2.0
# libFuzzer harnesses of magcal (docs/reliability.md). A project of its own,
# built with clang by tools/fuzz.sh; the test suite does not include it.
#   CC=clang cmake -S test/fuzz -B build/fuzz && cmake --build build/fuzz
# Every target, the libraries included, is built with ASan + UBSan and the
# libFuzzer coverage instrumentation; the harnesses link -fsanitize=fuzzer.
cmake_minimum_required(VERSION 3.20)
project(magcal_fuzz LANGUAGES C)

if(NOT CMAKE_C_COMPILER_ID MATCHES "Clang")
  message(FATAL_ERROR "the fuzz harnesses need clang (libFuzzer): CC=clang")
endif()
set(FZ_SANITIZE "-fsanitize=address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer -g -O1")
set(FZ_BASE_FLAGS "${CMAKE_C_FLAGS}")
# The filter is numerical code: comparison tracing (trace-cmp) in its inner
# loops costs 3/4 of the run time and finds nothing a numeric input needs,
# so the flight libraries and the step harness are built without it; the
# text parsing of host_sim keeps it.
set(FZ_NO_CMP -fno-sanitize-coverage=trace-cmp)
set(CMAKE_C_FLAGS "${FZ_BASE_FLAGS} -fsanitize=fuzzer-no-link ${FZ_NO_CMP} ${FZ_SANITIZE}")
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE RelWithDebInfo CACHE STRING "" FORCE)
endif()

# The flight libraries of the project, both flavours, with their own flags,
# and every term state compiled in (a project pulled in by add_subdirectory
# defaults to MAGCAL_MAX_TERMS 0, the firmware default, which would compile
# the term code out: fuzz_terms.h drives cfg.aux.terms and the term inputs).
set(MAGCAL_MAX_TERMS 12 CACHE STRING "" FORCE)
set(MAGCAL_BUILD_TESTS OFF CACHE BOOL "" FORCE)
set(MAGCAL_BUILD_HOST_SIM OFF CACHE BOOL "" FORCE)
get_filename_component(MAGCAL_ROOT ${CMAKE_CURRENT_SOURCE_DIR}/../.. ABSOLUTE)
add_subdirectory(${MAGCAL_ROOT} magcal)
set(CMAKE_C_FLAGS "${FZ_BASE_FLAGS} -fsanitize=fuzzer-no-link ${FZ_SANITIZE}")

function(fz_add_harness name)
  cmake_parse_arguments(H "" "" "SOURCES;LIBS" ${ARGN})
  add_executable(${name} ${H_SOURCES})
  target_compile_definitions(${name} PRIVATE FZ_LIBFUZZER)
  target_compile_options(${name} PRIVATE ${MAGCAL_WARNINGS})
  target_link_libraries(${name} PRIVATE ${H_LIBS})
  target_link_options(${name} PRIVATE -fsanitize=fuzzer)
endfunction()

fz_add_harness(fuzz_step_f64 SOURCES fuzz_step.c LIBS magcal_f64)
fz_add_harness(fuzz_step_f32 SOURCES fuzz_step.c LIBS magcal_f32)
target_compile_options(fuzz_step_f64 PRIVATE ${FZ_NO_CMP})
target_compile_options(fuzz_step_f32 PRIVATE ${FZ_NO_CMP})

# The log reader of host_sim replay (f64 host code): the project's own
# host_sim libraries, so their source lists are followed; only what the
# harness links is built.
set(HS_ROOT ${MAGCAL_ROOT}/host_sim)
foreach(part common batch scenario replay)
  add_subdirectory(${HS_ROOT}/${part} hostsim_${part} EXCLUDE_FROM_ALL)
endforeach()
# clang defines NAN as a float: `double x = NAN` is a -Wdouble-promotion
# warning with clang only (gcc builds of host_sim are clean).
foreach(t hostsim_common hostsim_batch hostsim_scenario hostsim_replay)
  target_compile_options(${t} PRIVATE -Wno-error=double-promotion)
endforeach()
fz_add_harness(fuzz_log SOURCES fuzz_log.c LIBS hostsim_replay magcal_f64)

if(TARGET magcal_igrf_f64 AND EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/fuzz_igrf.c)
  fz_add_harness(fuzz_igrf_f64 SOURCES fuzz_igrf.c LIBS magcal_igrf_f64)
  fz_add_harness(fuzz_igrf_f32 SOURCES fuzz_igrf.c LIBS magcal_igrf_f32)
  target_compile_options(fuzz_igrf_f64 PRIVATE ${FZ_NO_CMP})
  target_compile_options(fuzz_igrf_f32 PRIVATE ${FZ_NO_CMP})
endif()

# The fixed-point filter (integer only) and the batch initialiser (part of
# each float library).
if(TARGET magcal_q31)
  fz_add_harness(fuzz_q31 SOURCES fuzz_q31.c LIBS magcal_q31)
  target_compile_options(fuzz_q31 PRIVATE ${FZ_NO_CMP})
endif()
foreach(fl f64 f32)
  if(TARGET magcal_${fl})
    fz_add_harness(fuzz_batch_${fl} SOURCES fuzz_batch.c LIBS magcal_${fl})
    target_compile_options(fuzz_batch_${fl} PRIVATE ${FZ_NO_CMP})
  endif()
endforeach()
