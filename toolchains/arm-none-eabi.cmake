# SPDX-License-Identifier: Apache-2.0
# Common part of the Cortex-M toolchain files (Debian's gcc-arm-none-eabi
# with newlib). A target file sets, then includes this file:
#   MAGCAL_CROSS_TARGET        short name (cortex-m4f, ...)
#   MAGCAL_CROSS_CPU_FLAGS     -mcpu/-mfpu/-mfloat-abi
#   MAGCAL_CROSS_FPU           none | sp | dp  (hardware floating point)
#   MAGCAL_CROSS_QEMU_MACHINE  QEMU machine that runs the test images
#   MAGCAL_CROSS_BOARD_LDSCRIPT board linker script in cross/arm/
set(CMAKE_SYSTEM_NAME Generic)
set(CMAKE_SYSTEM_PROCESSOR arm)
set(CMAKE_C_COMPILER arm-none-eabi-gcc)
set(CMAKE_ASM_COMPILER arm-none-eabi-gcc)
set(CMAKE_AR arm-none-eabi-ar CACHE FILEPATH "")
set(CMAKE_RANLIB arm-none-eabi-ranlib CACHE FILEPATH "")
set(CMAKE_SIZE arm-none-eabi-size CACHE FILEPATH "")
set(CMAKE_NM arm-none-eabi-nm CACHE FILEPATH "")
set(CMAKE_OBJDUMP arm-none-eabi-objdump CACHE FILEPATH "")
# Bare metal: the compiler cannot link a program without a start-up file
# and a linker script, so CMake's compiler checks only build a library.
set(CMAKE_TRY_COMPILE_TARGET_TYPE STATIC_LIBRARY)

set(MAGCAL_CROSS_ARCH arm)
get_filename_component(MAGCAL_CROSS_DIR "${CMAKE_CURRENT_LIST_DIR}/../cross" ABSOLUTE)
# newlib's sqrtf, fabsf ... live in libm, which a bare-metal link does not add by itself.
set(MAGCAL_LINK_LIBM ON)

set(CMAKE_C_FLAGS_INIT "${MAGCAL_CROSS_CPU_FLAGS} -ffunction-sections -fdata-sections")
set(CMAKE_ASM_FLAGS_INIT "${MAGCAL_CROSS_CPU_FLAGS}")
# Release on the targets is -O2, not CMake's -O3: -O3 unrolls the
# fixed-size loops of the small models and makes the 12-state filter 60 %
# larger (19.0 KB against 11.8 KB of code on Cortex-M4F) for 3 % fewer
# instructions per step (tools/footprint.py --opt=-O3 shows the figures).
# A cache entry, because CMake appends its -O3 to CMAKE_C_FLAGS_RELEASE_INIT;
# -DCMAKE_C_FLAGS_RELEASE=... still overrides it.
set(CMAKE_C_FLAGS_RELEASE "-O2 -DNDEBUG" CACHE STRING "Flags of the Release build type")
# Test and firmware images link the cross runtime (cmake/MagcalCross.cmake),
# which adds -T<board script> to these. MAGCAL_CROSS_LINK_FLAGS: newlib with
# its semihosting library (test images); MAGCAL_CROSS_MINIMAL_LINK_FLAGS: no
# C library start-up at all (firmware for the symbol checks and counts).
set(MAGCAL_CROSS_LINK_FLAGS
  --specs=rdimon.specs -nostartfiles -L${MAGCAL_CROSS_DIR}/arm
  -Wl,--gc-sections -Wl,--no-warn-rwx-segments)
set(MAGCAL_CROSS_MINIMAL_LINK_FLAGS
  -nostartfiles -L${MAGCAL_CROSS_DIR}/arm
  -Wl,--gc-sections -Wl,--no-warn-rwx-segments)

set(CMAKE_CROSSCOMPILING_EMULATOR
  qemu-system-arm -M ${MAGCAL_CROSS_QEMU_MACHINE} -nographic -monitor none -serial none
  -semihosting-config enable=on,target=native -kernel)

set(CMAKE_FIND_ROOT_PATH_MODE_PROGRAM NEVER)
set(CMAKE_FIND_ROOT_PATH_MODE_LIBRARY ONLY)
set(CMAKE_FIND_ROOT_PATH_MODE_INCLUDE ONLY)
set(CMAKE_FIND_ROOT_PATH_MODE_PACKAGE ONLY)
