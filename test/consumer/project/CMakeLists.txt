# SPDX-License-Identifier: Apache-2.0
# A firmware-like project using the installed library.
cmake_minimum_required(VERSION 3.20)
project(magcal_consumer LANGUAGES C)
find_package(magcal 0.1 REQUIRED)
add_executable(consumer main.c)
target_link_libraries(consumer PRIVATE magcal::magcal)
