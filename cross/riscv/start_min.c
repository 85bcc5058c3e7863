/* SPDX-License-Identifier: Apache-2.0 */
/* Start-up of the minimal RISC-V firmware (instead of picolibc's crt0,
 * whose minimal variant never returns from main): stack and global
 * pointers, FPU on when the build has one, .data copied, .bss cleared,
 * picolibc's thread pointer (errno is thread-local there), a trap handler
 * that reports and fails instead of hanging, then the exit status of main
 * through semihosting. Memory symbols come from picolibc.ld. */
#include <stdint.h>
#include <string.h>

#include "cross_semihost.h"

extern char __data_source[];
extern char __data_start[];
extern char __data_size[];
extern char __bss_start[];
extern char __bss_size[];
extern char __tls_base[];
extern void _set_tls(void *tls);
extern int main(void);

void _start(void);
void cross_rv_cstart(void);
void cross_rv_trap(void);

__attribute__((naked, section(".text.init.enter"))) void _start(void)
{
    __asm volatile(".option push\n\t"
                   ".option norelax\n\t"
                   "la gp, __global_pointer$\n\t"
                   ".option pop\n\t"
                   "la sp, __stack\n\t"
                   "j cross_rv_cstart");
}

/* binutils 2.40 wants the Zicsr extension named for CSR instructions; the
 * multilib -march (rv32imac, rv32imafc) cannot carry it. */
#define CROSS_CSR_BEGIN ".option push\n\t.option arch, +zicsr\n\t"
#define CROSS_CSR_END "\n\t.option pop"

/* mstatus.FS = Initial: the F registers become usable. */
#define CROSS_MSTATUS_FS_INITIAL 0x2000u

__attribute__((interrupt("machine"), aligned(4))) void cross_rv_trap(void)
{
    uint32_t cause, epc;
    __asm volatile(CROSS_CSR_BEGIN "csrr %0, mcause" CROSS_CSR_END : "=r"(cause));
    __asm volatile(CROSS_CSR_BEGIN "csrr %0, mepc" CROSS_CSR_END : "=r"(epc));
    cross_semihost_write0("\n*** cross runtime: trap, mcause = ");
    cross_semihost_write_hex(cause);
    cross_semihost_write0(", mepc = ");
    cross_semihost_write_hex(epc);
    cross_semihost_write0("\n");
    cross_semihost_fail_exit();
}

void cross_rv_cstart(void)
{
    __asm volatile(CROSS_CSR_BEGIN "csrw mtvec, %0" CROSS_CSR_END ::"r"((uintptr_t)cross_rv_trap));
#if defined(__riscv_flen)
    __asm volatile(CROSS_CSR_BEGIN "csrs mstatus, %0" CROSS_CSR_END ::"r"(CROSS_MSTATUS_FS_INITIAL));
    __asm volatile(CROSS_CSR_BEGIN "csrw fcsr, zero" CROSS_CSR_END);
#endif
    memcpy(__data_start, __data_source, (size_t)(uintptr_t)__data_size);
    memset(__bss_start, 0, (size_t)(uintptr_t)__bss_size);
    _set_tls(__tls_base);
    cross_semihost_exit(main());
}
