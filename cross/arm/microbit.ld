/* SPDX-License-Identifier: Apache-2.0 */
/* QEMU microbit (nRF51822, Cortex-M0): 256 KB of flash at 0x0, 16 KB of
 * RAM at 0x20000000. */
MEMORY
{
    FLASH (rx) : ORIGIN = 0x00000000, LENGTH = 256K
    RAM (rwx)  : ORIGIN = 0x20000000, LENGTH = 16K
}
CROSS_STACK_SIZE = 2K;
INCLUDE cortex-m.ld
