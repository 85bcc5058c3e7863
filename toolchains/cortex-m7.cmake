# SPDX-License-Identifier: Apache-2.0
# Cortex-M7 with the double-precision FPU (FPv5-D16), hard-float ABI.
# Tests run on QEMU mps2-an500. MAGCAL_SCALAR=float or double.
set(MAGCAL_CROSS_TARGET cortex-m7)
set(MAGCAL_CROSS_CPU_FLAGS "-mcpu=cortex-m7 -mthumb -mfpu=fpv5-d16 -mfloat-abi=hard")
set(MAGCAL_CROSS_FPU dp)
set(MAGCAL_CROSS_QEMU_MACHINE mps2-an500)
set(MAGCAL_CROSS_BOARD_LDSCRIPT mps2.ld)
include(${CMAKE_CURRENT_LIST_DIR}/arm-none-eabi.cmake)
