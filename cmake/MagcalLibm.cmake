# SPDX-License-Identifier: Apache-2.0
# MAGCAL_LINK_LIBM: link the flight libraries (PUBLIC, so every program that
# links them) with the C library's maths library, libm. The library calls
# sqrtf/sqrt, fabsf ...; on targets with an FPU and -fno-math-errno these
# are single instructions, but on a soft-float target such as Cortex-M0+
# they are calls into libm, which a bare-metal link does not add by itself
# ("undefined reference to sqrtf").
#
# A toolchain file or the cache may set it. Otherwise it is detected: ON when
# the compiler, with the target's flags, finds a libm in its library search
# path (gcc and clang: -print-file-name, which also sees the multilib the
# -mcpu/-mfloat-abi flags select), else when a program using sqrtf links
# with -lm. A C library without a separate libm (one that has the maths in
# libc) then gives OFF, which is what it needs.
if(DEFINED MAGCAL_LINK_LIBM)
  return()
endif()

set(_magcal_libm OFF)
if(CMAKE_C_COMPILER_ID MATCHES "GNU|Clang")
  separate_arguments(_magcal_libm_flags NATIVE_COMMAND "${CMAKE_C_FLAGS}")
  if(CMAKE_C_COMPILER_TARGET)
    list(APPEND _magcal_libm_flags "--target=${CMAKE_C_COMPILER_TARGET}")
  endif()
  if(CMAKE_SYSROOT)
    list(APPEND _magcal_libm_flags "--sysroot=${CMAKE_SYSROOT}")
  endif()
  foreach(_magcal_libm_file libm.a libm.so)
    execute_process(
      COMMAND ${CMAKE_C_COMPILER} ${_magcal_libm_flags} -print-file-name=${_magcal_libm_file}
      OUTPUT_VARIABLE _magcal_libm_path
      RESULT_VARIABLE _magcal_libm_rc
      ERROR_QUIET OUTPUT_STRIP_TRAILING_WHITESPACE)
    if(_magcal_libm_rc EQUAL 0 AND IS_ABSOLUTE "${_magcal_libm_path}" AND EXISTS "${_magcal_libm_path}")
      set(_magcal_libm ON)
      break()
    endif()
  endforeach()
endif()
if(NOT _magcal_libm AND NOT CMAKE_TRY_COMPILE_TARGET_TYPE STREQUAL "STATIC_LIBRARY")
  # Only meaningful when try-compile links programs (not on bare metal,
  # where toolchain files make it build a static library instead).
  include(CheckLibraryExists)
  check_library_exists(m sqrtf "" MAGCAL_HAVE_LIBM)
  if(MAGCAL_HAVE_LIBM)
    set(_magcal_libm ON)
  endif()
endif()
set(MAGCAL_LINK_LIBM ${_magcal_libm} CACHE BOOL "Link the flight libraries with libm (detected: ${_magcal_libm})")
message(STATUS "magcal: link libm: ${MAGCAL_LINK_LIBM}")
