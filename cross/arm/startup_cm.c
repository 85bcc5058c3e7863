/* SPDX-License-Identifier: Apache-2.0 */
/* Start-up code, vector table and fault handling for the emulated Cortex-M
 * boards (QEMU mps2-an385/an386/an500, microbit). Test and firmware images
 * only: the flight library never depends on this file.
 *
 * Reset: copy .data from its load address, clear .bss, enable the FPU when
 * the build has one, open newlib's semihosting file handles, run the
 * constructors, then exit(main()). exit() reaches the host through
 * semihosting (librdimon), so QEMU's exit status is main's return value.
 *
 * Compiled with CROSS_RUNTIME_MINIMAL (the symbol-check firmware), reset
 * skips the C library entirely and ends with a direct semihosting exit, so
 * the image holds only what the flight library itself pulls in.
 *
 * Every fault or unexpected interrupt reports itself on the host console and
 * ends the emulation with a failure status instead of hanging until the ctest
 * timeout. */
#include <stdint.h>
#include <stdlib.h>

#include "cross_semihost.h"

/* Symbols of the linker script (cross/arm/cortex-m.ld). */
extern uint32_t __data_load__[];
extern uint32_t __data_start__[];
extern uint32_t __data_end__[];
extern uint32_t __bss_start__[];
extern uint32_t __bss_end__[];
extern uint32_t __stack_top__[];

extern int main(void);
#if !defined(CROSS_RUNTIME_MINIMAL)
extern void initialise_monitor_handles(void);
extern void __libc_init_array(void);
#endif

void cross_reset_handler(void);
void cross_fault_handler(void);

#if !defined(CROSS_RUNTIME_MINIMAL)
/* newlib's __libc_init_array calls _init and _fini (from crti.o, which
 * -nostartfiles leaves out): there is nothing for them to do here. */
void _init(void);
void _fini(void);
void _init(void) {}
void _fini(void) {}
#endif

/* Coprocessor Access Control Register; CP10 and CP11 full access = FPU on. */
#define CROSS_SCB_CPACR (*(volatile uint32_t *)0xE000ED88u)
#define CROSS_CPACR_FPU_FULL_ACCESS (0xFu << 20)

/* Stack/heap collision check: the lowest CROSS_STACK_GUARD_WORDS of the
 * stack region are painted at reset and must be intact at exit (the heap
 * grows up towards the stack pointer, the stack down towards the heap). */
#define CROSS_STACK_GUARD_WORDS 16u
#define CROSS_STACK_GUARD_PATTERN 0xC5AC5AC5u
extern uint32_t __stack_limit__[];

static void cross_stack_paint(void)
{
    uint32_t i;
    for (i = 0u; i < CROSS_STACK_GUARD_WORDS; ++i) {
        __stack_limit__[i] = CROSS_STACK_GUARD_PATTERN;
    }
}

#if !defined(CROSS_RUNTIME_MINIMAL)
static void cross_stack_check(void)
{
    uint32_t i;
    for (i = 0u; i < CROSS_STACK_GUARD_WORDS; ++i) {
        if (__stack_limit__[i] != CROSS_STACK_GUARD_PATTERN) {
            cross_semihost_write0("\n*** cross runtime: stack and heap collided (guard words overwritten)\n");
            cross_semihost_fail_exit();
        }
    }
}
#endif

void cross_reset_handler(void)
{
    uint32_t *src = __data_load__;
    uint32_t *dst = __data_start__;
    while (dst < __data_end__) {
        *dst++ = *src++;
    }
    for (dst = __bss_start__; dst < __bss_end__; ++dst) {
        *dst = 0u;
    }
#if defined(__ARM_FP)
    CROSS_SCB_CPACR |= CROSS_CPACR_FPU_FULL_ACCESS;
    __asm volatile("dsb\n\tisb" ::: "memory");
#endif
    cross_stack_paint();
#if defined(CROSS_RUNTIME_MINIMAL)
    cross_semihost_exit(main());
#else
    initialise_monitor_handles();
    __libc_init_array();
    (void)atexit(cross_stack_check);
    exit(main());
#endif
}

void cross_fault_handler(void)
{
    uint32_t ipsr;
    __asm volatile("mrs %0, ipsr" : "=r"(ipsr));
    cross_semihost_write0("\n*** cross runtime: fault or unexpected exception, IPSR = ");
    cross_semihost_write_hex(ipsr);
    cross_semihost_write0(" (3 HardFault, 4 MemManage, 5 BusFault, 6 UsageFault)\n");
    cross_semihost_fail_exit();
}

/* Exception numbers 0..15 of the ARMv6-M/v7-M architecture, then a few
 * external interrupts; none is enabled, so they only catch stray events. */
#define CROSS_VECTOR_COUNT 32

typedef void (*cross_vector_t)(void);

__attribute__((section(".vectors"), used)) const cross_vector_t cross_vectors[CROSS_VECTOR_COUNT] = {
    (cross_vector_t)(uintptr_t)__stack_top__, /* initial main stack pointer */
    cross_reset_handler,
    cross_fault_handler, /* NMI */
    cross_fault_handler, /* HardFault */
    cross_fault_handler, /* MemManage */
    cross_fault_handler, /* BusFault */
    cross_fault_handler, /* UsageFault */
    0, 0, 0, 0,          /* reserved */
    cross_fault_handler, /* SVCall */
    cross_fault_handler, /* DebugMonitor */
    0,                   /* reserved */
    cross_fault_handler, /* PendSV */
    cross_fault_handler, /* SysTick */
    cross_fault_handler, cross_fault_handler, cross_fault_handler, cross_fault_handler,
    cross_fault_handler, cross_fault_handler, cross_fault_handler, cross_fault_handler,
    cross_fault_handler, cross_fault_handler, cross_fault_handler, cross_fault_handler,
    cross_fault_handler, cross_fault_handler, cross_fault_handler, cross_fault_handler,
};
