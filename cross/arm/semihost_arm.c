/* SPDX-License-Identifier: Apache-2.0 */
/* Direct ARM semihosting calls (BKPT 0xAB on M-profile) for the fault
 * handler and the instruction-count firmware, which must not depend on the
 * C library's state. */
#include <stdint.h>

#include "cross_semihost.h"

#define CROSS_SYS_WRITE0 0x04u
#define CROSS_SYS_EXIT 0x18u
#define CROSS_SYS_EXIT_EXTENDED 0x20u
#define CROSS_ADP_STOPPED_APPLICATION_EXIT 0x20026u
#define CROSS_ADP_STOPPED_RUNTIME_ERROR 0x20023u

static uint32_t cross_semihost_call(uint32_t op, const void *arg)
{
    register uint32_t r0 __asm("r0") = op;
    register const void *r1 __asm("r1") = arg;
    __asm volatile("bkpt 0xAB" : "+r"(r0) : "r"(r1) : "memory");
    return r0;
}

void cross_semihost_write0(const char *text)
{
    (void)cross_semihost_call(CROSS_SYS_WRITE0, text);
}

void cross_semihost_write_dec(int32_t value)
{
    char buf[12];
    int i = 11;
    uint32_t mag = value < 0 ? 0u - (uint32_t)value : (uint32_t)value;
    buf[i] = '\0';
    do {
        buf[--i] = (char)('0' + (int)(mag % 10u));
        mag /= 10u;
    } while (mag != 0u && i > 1);
    if (value < 0) {
        buf[--i] = '-';
    }
    cross_semihost_write0(&buf[i]);
}

void cross_semihost_write_hex(uint32_t value)
{
    char buf[11];
    int i;
    buf[0] = '0';
    buf[1] = 'x';
    for (i = 0; i < 8; ++i) {
        uint32_t nib = (value >> (28 - 4 * i)) & 0xFu;
        buf[2 + i] = (char)(nib < 10u ? '0' + (int)nib : 'a' + (int)nib - 10);
    }
    buf[10] = '\0';
    cross_semihost_write0(buf);
}

void cross_semihost_exit(int status)
{
    /* SYS_EXIT_EXTENDED carries the exit status (QEMU makes it its own);
     * plain 32-bit SYS_EXIT, the fallback, only success or failure. */
    uint32_t block[2];
    block[0] = CROSS_ADP_STOPPED_APPLICATION_EXIT;
    block[1] = (uint32_t)status;
    (void)cross_semihost_call(CROSS_SYS_EXIT_EXTENDED, block);
    (void)cross_semihost_call(CROSS_SYS_EXIT, (const void *)(uintptr_t)(status == 0 ? CROSS_ADP_STOPPED_APPLICATION_EXIT
                                                                                     : CROSS_ADP_STOPPED_RUNTIME_ERROR));
    for (;;) {
    }
}

void cross_semihost_fail_exit(void)
{
    cross_semihost_exit(1);
}
