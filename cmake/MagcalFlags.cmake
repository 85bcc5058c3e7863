# SPDX-License-Identifier: Apache-2.0
# Compiler flags shared by every target of the project.
#
# magcal_flight_flags: the project's warning set, -Werror, for flight code
# (src/) on host and cross targets. magcal_host_flags: the same for host
# programs and tests.
set(MAGCAL_WARNINGS -Wall -Wextra -Wconversion -Wdouble-promotion -Wshadow -Werror)

add_library(magcal_flight_flags INTERFACE)
# -fno-math-errno: the library never reads errno, and without it sqrtf is a
# single instruction on FPU targets instead of a call into libm.
target_compile_options(magcal_flight_flags INTERFACE ${MAGCAL_WARNINGS} -Wstrict-prototypes -Wvla -fstack-usage
                       -fno-math-errno)

add_library(magcal_host_flags INTERFACE)
target_compile_options(magcal_host_flags INTERFACE ${MAGCAL_WARNINGS})

if(MAGCAL_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address,undefined)
endif()
