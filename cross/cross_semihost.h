/* SPDX-License-Identifier: Apache-2.0 */
/* Minimal semihosting interface of the cross runtime (test and firmware
 * images only). Implemented in cross/arm/semihost_arm.c and
 * cross/riscv/semihost_riscv.c. */
#ifndef CROSS_SEMIHOST_H
#define CROSS_SEMIHOST_H

#include <stdint.h>

/* Print a NUL-terminated string on the host console. */
void cross_semihost_write0(const char *text);
/* Print a signed decimal. */
void cross_semihost_write_dec(int32_t value);
/* Print a 32-bit value as 0x%08x. */
void cross_semihost_write_hex(uint32_t value);
/* End the emulation: status 0 is success, anything else failure. */
void cross_semihost_exit(int status) __attribute__((noreturn));
void cross_semihost_fail_exit(void) __attribute__((noreturn));

#endif
