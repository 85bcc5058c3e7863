# SPDX-License-Identifier: Apache-2.0
# Stand-in for Zephyr's build system, enough to run magcal's module glue
# (zephyr/CMakeLists.txt) as Zephyr would: the zephyr_* functions it calls,
# CONFIG_* values from zephyr/Kconfig (passed in by check_manifests.py), and
# the firmware example linked against the library it makes. What it cannot
# show: Zephyr's own flags, libc and linker scripts (no Zephyr SDK here).
cmake_minimum_required(VERSION 3.20)
project(magcal_zephyr_shim LANGUAGES C)

add_library(zephyr_interface INTERFACE)
function(zephyr_include_directories)
  target_include_directories(zephyr_interface INTERFACE ${ARGN})
endfunction()
function(zephyr_library_named name)
  add_library(${name} STATIC)
  target_link_libraries(${name} PRIVATE zephyr_interface)
  target_compile_options(${name} PRIVATE -Wall -Wextra -Wdouble-promotion -Werror)
  set(ZEPHYR_CURRENT_LIBRARY ${name} PARENT_SCOPE)
endfunction()
function(zephyr_library_sources)
  target_sources(${ZEPHYR_CURRENT_LIBRARY} PRIVATE ${ARGN})
endfunction()
function(zephyr_library_compile_options)
  target_compile_options(${ZEPHYR_CURRENT_LIBRARY} PRIVATE ${ARGN})
endfunction()

add_subdirectory(${MAGCAL_DIR}/zephyr ${CMAKE_BINARY_DIR}/modules/magcal)
if(NOT TARGET magcal)
  message(FATAL_ERROR "the module glue made no library with CONFIG_MAGCAL=${CONFIG_MAGCAL}")
endif()
get_target_property(_srcs magcal SOURCES)
string(REPLACE ";" "\n" _srcs "${_srcs}")
file(WRITE ${CMAKE_BINARY_DIR}/module_sources.txt "${_srcs}\n")

set(fw ${MAGCAL_DIR}/test/integration/firmware)
add_executable(firmware.elf ${fw}/main.c ${fw}/app.c ${fw}/board.c)
target_link_libraries(firmware.elf PRIVATE magcal zephyr_interface m)
target_link_options(firmware.elf PRIVATE -nostartfiles --specs=nano.specs --specs=nosys.specs
  -L${fw} -T${BOARD_LDSCRIPT} -Wl,--gc-sections)
