/* SPDX-License-Identifier: Apache-2.0 */
/* QEMU mps2: 4M of flash at 0x0, 4M of RAM at 0x20000000. */
MEMORY
{
    FLASH (rx) : ORIGIN = 0x00000000, LENGTH = 4M
    RAM (rwx)  : ORIGIN = 0x20000000, LENGTH = 4M
}
INCLUDE sections.ld
