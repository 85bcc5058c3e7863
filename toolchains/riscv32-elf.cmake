# SPDX-License-Identifier: Apache-2.0
# Common part of the 32-bit RISC-V toolchain files (Debian's
# gcc-riscv64-unknown-elf, rv32 multilibs, picolibc). A target file sets
# MAGCAL_CROSS_TARGET, MAGCAL_CROSS_CPU_FLAGS, MAGCAL_CROSS_FPU,
# MAGCAL_CROSS_QEMU_CPU, then includes this file.
set(CMAKE_SYSTEM_NAME Generic)
set(CMAKE_SYSTEM_PROCESSOR riscv32)
set(CMAKE_C_COMPILER riscv64-unknown-elf-gcc)
set(CMAKE_ASM_COMPILER riscv64-unknown-elf-gcc)
set(CMAKE_AR riscv64-unknown-elf-ar CACHE FILEPATH "")
set(CMAKE_RANLIB riscv64-unknown-elf-ranlib CACHE FILEPATH "")
set(CMAKE_SIZE riscv64-unknown-elf-size CACHE FILEPATH "")
set(CMAKE_NM riscv64-unknown-elf-nm CACHE FILEPATH "")
set(CMAKE_OBJDUMP riscv64-unknown-elf-objdump CACHE FILEPATH "")
set(CMAKE_TRY_COMPILE_TARGET_TYPE STATIC_LIBRARY)

set(MAGCAL_CROSS_ARCH riscv)
get_filename_component(MAGCAL_CROSS_DIR "${CMAKE_CURRENT_LIST_DIR}/../cross" ABSOLUTE)
set(MAGCAL_LINK_LIBM ON)

set(CMAKE_C_FLAGS_INIT "${MAGCAL_CROSS_CPU_FLAGS} --specs=picolibc.specs -ffunction-sections -fdata-sections")
set(CMAKE_ASM_FLAGS_INIT "${MAGCAL_CROSS_CPU_FLAGS}")
# Release on the targets is -O2, not CMake's -O3: -O3 unrolls the
# fixed-size loops of the small models and makes the 12-state filter 60 %
# larger (19.0 KB against 11.8 KB of code on Cortex-M4F) for 3 % fewer
# instructions per step (tools/footprint.py --opt=-O3 shows the figures).
# A cache entry, because CMake appends its -O3 to CMAKE_C_FLAGS_RELEASE_INIT;
# -DCMAKE_C_FLAGS_RELEASE=... still overrides it.
set(CMAKE_C_FLAGS_RELEASE "-O2 -DNDEBUG" CACHE STRING "Flags of the Release build type")
# QEMU virt: RAM from 0x80000000, where -bios none starts the image. Code
# in the first 4 MB, data, heap and a 64 KB stack in the next 4 MB.
set(_magcal_rv_memory
  -Wl,--defsym=__flash=0x80000000,--defsym=__flash_size=0x400000
  -Wl,--defsym=__ram=0x80400000,--defsym=__ram_size=0x400000
  -Wl,--defsym=__stack_size=0x10000
  -Wl,--gc-sections -Wl,--no-warn-rwx-segments)
# Test images: picolibc with its semihosting library and start-up.
set(MAGCAL_CROSS_LINK_FLAGS --oslib=semihost --crt0=semihost ${_magcal_rv_memory})
# Firmware for the symbol checks and counts: own start-up
# (cross/riscv/start_min.c), picolibc's libc and libm only, no OS library.
set(MAGCAL_CROSS_MINIMAL_LINK_FLAGS -nostartfiles ${_magcal_rv_memory})

set(CMAKE_CROSSCOMPILING_EMULATOR
  qemu-system-riscv32 -M virt -cpu ${MAGCAL_CROSS_QEMU_CPU} -bios none -nographic -monitor none -serial none
  -semihosting-config enable=on,target=native -kernel)

set(CMAKE_FIND_ROOT_PATH_MODE_PROGRAM NEVER)
set(CMAKE_FIND_ROOT_PATH_MODE_LIBRARY ONLY)
set(CMAKE_FIND_ROOT_PATH_MODE_INCLUDE ONLY)
set(CMAKE_FIND_ROOT_PATH_MODE_PACKAGE ONLY)
