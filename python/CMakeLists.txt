# SPDX-License-Identifier: Apache-2.0
# The extension module magcal._magcal, built by scikit-build-core from the
# project's own CMake targets: the flight library in float64 (magcal_f64,
# the host reference host_sim uses), the q31 filter, IGRF-14 and host_sim's
# replay engine (hostsim_replay), compiled exactly as for host_sim.
cmake_minimum_required(VERSION 3.20)
project(pymagcal LANGUAGES C)

# The whole repository, with host_sim's libraries and without tests; only the
# targets the module links are built (EXCLUDE_FROM_ALL).
set(MAGCAL_SCALAR "double" CACHE STRING "" FORCE)
set(MAGCAL_BUILD_TESTS OFF CACHE BOOL "" FORCE)
set(MAGCAL_BUILD_HOST_SIM ON CACHE BOOL "" FORCE)
# every temperature/auxiliary term, as in host_sim (a subproject defaults to 0)
set(MAGCAL_MAX_TERMS 12 CACHE STRING "" FORCE)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
add_subdirectory(${CMAKE_CURRENT_SOURCE_DIR}/.. magcal EXCLUDE_FROM_ALL)

find_package(Python 3.11 REQUIRED COMPONENTS Interpreter Development.Module)
python_add_library(_magcal MODULE src/_magcal.c WITH_SOABI)
target_link_libraries(_magcal PRIVATE hostsim_replay magcal_q31 magcal_igrf_f64 magcal_host_flags)
install(TARGETS _magcal DESTINATION magcal)
