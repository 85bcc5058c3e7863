# SPDX-License-Identifier: Apache-2.0
# Cortex-M0+ (ARMv6-M, no FPU): software floating point.
# Use with MAGCAL_SCALAR=float.
#
# QEMU 7.2 has no M0+ model, and its only ARMv6-M machine is the microbit
# (Cortex-M0, 16 KB RAM), too small for the test images (CMocka, newlib and
# the convergence tests' sample buffers); the mps2 boards refuse other CPUs.
# So the ARMv6-M test images run on mps2-an385, a Cortex-M3: ARMv7-M
# executes the ARMv6-M instruction set unchanged. The step firmware
# (cross/fw_step.c) also runs on the real ARMv6-M core of the microbit
# (test cross_fw_step_microbit), which proves the library fits and runs in
# 16 KB there.
set(MAGCAL_CROSS_TARGET cortex-m0plus)
set(MAGCAL_CROSS_CPU_FLAGS "-mcpu=cortex-m0plus -mthumb -mfloat-abi=soft")
set(MAGCAL_CROSS_FPU none)
set(MAGCAL_CROSS_QEMU_MACHINE mps2-an385)
set(MAGCAL_CROSS_BOARD_LDSCRIPT mps2.ld)
set(MAGCAL_CROSS_V6M_MACHINE microbit)
set(MAGCAL_CROSS_V6M_LDSCRIPT microbit.ld)
include(${CMAKE_CURRENT_LIST_DIR}/arm-none-eabi.cmake)
