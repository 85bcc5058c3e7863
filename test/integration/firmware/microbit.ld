/* SPDX-License-Identifier: Apache-2.0 */
/* QEMU microbit: 256K of flash at 0x0, 16K of RAM at 0x20000000. */
MEMORY
{
    FLASH (rx) : ORIGIN = 0x00000000, LENGTH = 256K
    RAM (rwx)  : ORIGIN = 0x20000000, LENGTH = 16K
}
INCLUDE sections.ld
