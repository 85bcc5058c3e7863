# SPDX-License-Identifier: Apache-2.0
# A firmware project as a satellite team would write it: its own toolchain
# file (toolchain-cortex-m4f.cmake / toolchain-cortex-m0plus.cmake), its own
# start-up and linker script, and magcal pulled in with FetchContent.
#   cmake -S . -B build -DCMAKE_TOOLCHAIN_FILE=toolchain-cortex-m4f.cmake \
#         -DFETCHCONTENT_SOURCE_DIR_MAGCAL=/path/to/magcal     # a local tree
# Without FETCHCONTENT_SOURCE_DIR_MAGCAL, MAGCAL_GIT_URL and MAGCAL_GIT_TAG
# name the repository to clone (a file:// URL works).
cmake_minimum_required(VERSION 3.20)
project(magcal_firmware LANGUAGES C)

set(MAGCAL_GIT_URL "" CACHE STRING "Git repository of magcal")
set(MAGCAL_GIT_TAG "main" CACHE STRING "Git tag or branch of magcal")
set(BOARD_LDSCRIPT "mps2.ld" CACHE STRING "Linker script of the board (mps2.ld, microbit.ld)")

include(FetchContent)
# A shallow clone needs a branch or a tag, not a commit hash.
if(MAGCAL_GIT_TAG MATCHES "^[0-9a-f]+$")
  set(_magcal_shallow FALSE)
else()
  set(_magcal_shallow TRUE)
endif()
FetchContent_Declare(magcal GIT_REPOSITORY "${MAGCAL_GIT_URL}" GIT_TAG "${MAGCAL_GIT_TAG}" GIT_SHALLOW ${_magcal_shallow})
FetchContent_MakeAvailable(magcal)

add_executable(firmware.elf main.c app.c board.c)
target_compile_options(firmware.elf PRIVATE -Wall -Wextra -Werror)
target_link_libraries(firmware.elf PRIVATE magcal::magcal)
target_link_options(firmware.elf PRIVATE -nostartfiles --specs=nano.specs --specs=nosys.specs
  -L${CMAKE_CURRENT_SOURCE_DIR} -T${BOARD_LDSCRIPT} -Wl,--gc-sections -Wl,-Map=firmware.map)
