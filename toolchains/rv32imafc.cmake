# SPDX-License-Identifier: Apache-2.0
# 32-bit RISC-V with the single-precision FPU (rv32imafc, ilp32f ABI).
# Tests run on QEMU virt (rv32 CPU). Use with MAGCAL_SCALAR=float.
set(MAGCAL_CROSS_TARGET rv32imafc)
set(MAGCAL_CROSS_CPU_FLAGS "-march=rv32imafc -mabi=ilp32f -mcmodel=medany")
set(MAGCAL_CROSS_FPU sp)
set(MAGCAL_CROSS_QEMU_CPU "rv32,d=false")
include(${CMAKE_CURRENT_LIST_DIR}/riscv32-elf.cmake)
