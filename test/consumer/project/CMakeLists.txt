# SPDX-License-Identifier: Apache-2.0
# A firmware-like project using the installed library.
cmake_minimum_required(VERSION 3.20)
project(magcal_consumer LANGUAGES C)
# MAGCAL_WANT: the version asked for (run_consumer.cmake also asks for
# versions that must be refused).
set(MAGCAL_WANT "0.2" CACHE STRING "Version passed to find_package(magcal)")
find_package(magcal ${MAGCAL_WANT} REQUIRED)
add_executable(consumer main.c)
target_link_libraries(consumer PRIVATE magcal::magcal)
# The package's version, for main.c to compare with the headers and the library.
target_compile_definitions(consumer PRIVATE "CONSUMER_PACKAGE_VERSION=\"${magcal_VERSION}\"")
