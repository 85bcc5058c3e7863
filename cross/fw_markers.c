/* SPDX-License-Identifier: Apache-2.0 */
/* Marker functions of the instruction-count firmware. The QEMU plugin
 * (cross/plugin/insn_between.c) counts the instructions executed between
 * the first instruction of cross_mark_begin and that of cross_mark_end.
 * Their own translation unit and noinline keep them real calls. */
#include "fw_markers.h"

__attribute__((noinline)) void cross_mark_begin(void)
{
    __asm volatile("" ::: "memory");
}

__attribute__((noinline)) void cross_mark_end(void)
{
    __asm volatile("" ::: "memory");
}
