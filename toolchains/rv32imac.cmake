# SPDX-License-Identifier: Apache-2.0
# 32-bit RISC-V without FPU (rv32imac, ilp32 soft-float ABI).
# Tests run on QEMU virt's generic rv32 CPU. (Switching its F extension off,
# -cpu rv32,f=false, would make a stray floating-point instruction trap,
# but makes QEMU 7.2 about 40 times slower; the ctest check
# cross_check_no_fpu_insns proves statically that there is none.)
# Use with MAGCAL_SCALAR=float.
set(MAGCAL_CROSS_TARGET rv32imac)
set(MAGCAL_CROSS_CPU_FLAGS "-march=rv32imac -mabi=ilp32 -mcmodel=medany")
set(MAGCAL_CROSS_FPU none)
set(MAGCAL_CROSS_QEMU_CPU "rv32")
include(${CMAKE_CURRENT_LIST_DIR}/riscv32-elf.cmake)
