# SPDX-License-Identifier: Apache-2.0
# pkg-config files of the installed libraries (cmake/magcal.pc.in):
#   magcal       the filter of the installed flavour (MAGCAL_SCALAR)
#   magcal-igrf  the IGRF model of that flavour
#   magcal-q31   the fixed-point filter
# -lm is listed when the flight libraries link libm (MAGCAL_LINK_LIBM, or
# always on the host), as their CMake targets do.
set(_magcal_pc_dir ${CMAKE_INSTALL_LIBDIR}/pkgconfig)
file(RELATIVE_PATH MAGCAL_PC_TO_PREFIX /prefix/${_magcal_pc_dir} /prefix)
if(NOT CMAKE_CROSSCOMPILING OR MAGCAL_LINK_LIBM)
  set(_magcal_pc_libm " -lm")
else()
  set(_magcal_pc_libm "")
endif()

function(magcal_pkg_config name lib target description libm)
  if(NOT TARGET ${target})
    return()
  endif()
  set(MAGCAL_PC_NAME ${name})
  set(MAGCAL_PC_LIB ${lib})
  set(MAGCAL_PC_DESCRIPTION "${description}")
  set(MAGCAL_PC_LIBM "${libm}")
  configure_file(${PROJECT_SOURCE_DIR}/cmake/magcal.pc.in ${PROJECT_BINARY_DIR}/pkgconfig/${name}.pc @ONLY)
  install(FILES ${PROJECT_BINARY_DIR}/pkgconfig/${name}.pc DESTINATION ${_magcal_pc_dir})
endfunction()

magcal_pkg_config(magcal magcal magcal_${MAGCAL_SELECTED}
  "${PROJECT_DESCRIPTION}, ${MAGCAL_SCALAR} flavour" "${_magcal_pc_libm}")
magcal_pkg_config(magcal-igrf magcal_igrf magcal_igrf_${MAGCAL_SELECTED}
  "IGRF-14 geomagnetic reference field of magcal, ${MAGCAL_SCALAR} flavour" "${_magcal_pc_libm}")
magcal_pkg_config(magcal-q31 magcal_q31 magcal_q31
  "Fixed-point (q31) filter of magcal, integer only" "")
