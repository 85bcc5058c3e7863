# SPDX-License-Identifier: Apache-2.0
# Compiler flags shared by every target of the project.
#
# magcal_flight_flags: the project's warning set, -Werror, for flight code
# (src/) on host and cross targets. magcal_host_flags: the same for host
# programs and tests.
#
# -Werror only when MAGCAL_WERROR is ON (the default when magcal is the
# top-level project): a firmware that pulls magcal in with add_subdirectory
# or FetchContent must not fail to build because its newer compiler warns
# about something ours does not. The flags are gcc/clang flags; with another
# compiler (IAR, armcc) the library is built with that compiler's defaults.
option(MAGCAL_WERROR "Treat warnings as errors in magcal's own targets" ${MAGCAL_IS_TOP_LEVEL})
if(CMAKE_C_COMPILER_ID MATCHES "GNU|Clang")
  set(MAGCAL_WARNINGS -Wall -Wextra -Wconversion -Wdouble-promotion -Wshadow)
  if(MAGCAL_WERROR)
    list(APPEND MAGCAL_WARNINGS -Werror)
  endif()
  set(_magcal_flight_extra -Wstrict-prototypes -Wvla -fstack-usage -fno-math-errno)
else()
  set(MAGCAL_WARNINGS)
  set(_magcal_flight_extra)
endif()

add_library(magcal_flight_flags INTERFACE)
# -fno-math-errno: the library never reads errno, and without it sqrtf is a
# single instruction on FPU targets instead of a call into libm.
target_compile_options(magcal_flight_flags INTERFACE ${MAGCAL_WARNINGS} ${_magcal_flight_extra})

add_library(magcal_host_flags INTERFACE)
target_compile_options(magcal_host_flags INTERFACE ${MAGCAL_WARNINGS})

if(MAGCAL_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address,undefined)
endif()
