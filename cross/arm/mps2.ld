/* SPDX-License-Identifier: Apache-2.0 */
/* QEMU mps2-an385 (M3), mps2-an386 (M4) and mps2-an500 (M7): 4 MB of
 * SSRAM at 0x0 for code, 4 MB of SSRAM at 0x20000000 for data. */
MEMORY
{
    FLASH (rx) : ORIGIN = 0x00000000, LENGTH = 4M
    RAM (rwx)  : ORIGIN = 0x20000000, LENGTH = 4M
}
CROSS_STACK_SIZE = 64K;
INCLUDE cortex-m.ld
