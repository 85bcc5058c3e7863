# SPDX-License-Identifier: Apache-2.0
# Cortex-M4F: single-precision FPU (FPv4-SP), hard-float ABI.
# Tests run on QEMU mps2-an386. Use with MAGCAL_SCALAR=float.
set(MAGCAL_CROSS_TARGET cortex-m4f)
set(MAGCAL_CROSS_CPU_FLAGS "-mcpu=cortex-m4 -mthumb -mfpu=fpv4-sp-d16 -mfloat-abi=hard")
set(MAGCAL_CROSS_FPU sp)
set(MAGCAL_CROSS_QEMU_MACHINE mps2-an386)
set(MAGCAL_CROSS_BOARD_LDSCRIPT mps2.ld)
include(${CMAKE_CURRENT_LIST_DIR}/arm-none-eabi.cmake)
