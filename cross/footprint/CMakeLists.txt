# SPDX-License-Identifier: Apache-2.0
# Build wrapper of tools/footprint.py: the flight libraries of the main
# project (no tests, no host tools) plus the firmware images of cross/.
#   cmake -S cross/footprint -B <dir> -DCMAKE_TOOLCHAIN_FILE=toolchains/<t>.cmake
#         -DMAGCAL_SCALAR=float|double -DMAGCAL_MAX_MODEL=9|12|18
cmake_minimum_required(VERSION 3.20)
project(magcal_footprint C)
set(MAGCAL_BUILD_TESTS OFF CACHE BOOL "" FORCE)
set(MAGCAL_BUILD_HOST_SIM OFF CACHE BOOL "" FORCE)
get_filename_component(_root ${CMAKE_CURRENT_SOURCE_DIR}/../.. ABSOLUTE)
add_subdirectory(${_root} magcal)
if(MAGCAL_SCALAR STREQUAL "double")
  set(MAGCAL_SELECTED f64)
else()
  set(MAGCAL_SELECTED f32)
endif()
set(MAGCAL_ROOT ${_root})
if(CMAKE_CROSSCOMPILING)
  add_subdirectory(${_root}/cross cross)
endif()
