/* SPDX-License-Identifier: Apache-2.0 */
/* The smallest board support a bare-metal Cortex-M image needs: a vector
 * table, a reset handler that sets up .data and .bss, and ARM semihosting
 * (BKPT 0xAB) for text output and the exit status under QEMU. Written for
 * this test project only: it shares nothing with magcal's cross/ runtime. */
#include <stdint.h>

#include "board.h"

extern uint32_t _sidata, _sdata, _edata, _sbss, _ebss, _estack;
int main(void);

#define SYS_WRITE0 0x04u
#define SYS_EXIT_EXTENDED 0x20u
#define ADP_STOPPED_APPLICATION_EXIT 0x20026u

static uint32_t semihost(uint32_t op, const void *arg)
{
    register uint32_t r0 __asm("r0") = op;
    register const void *r1 __asm("r1") = arg;
    __asm volatile("bkpt 0xAB" : "+r"(r0) : "r"(r1) : "memory");
    return r0;
}

void board_puts(const char *s)
{
    (void)semihost(SYS_WRITE0, s);
}

void board_put_int(int32_t v)
{
    char buf[12];
    int i = 11;
    uint32_t m = v < 0 ? 0u - (uint32_t)v : (uint32_t)v;
    buf[i] = '\0';
    do {
        buf[--i] = (char)('0' + (int)(m % 10u));
        m /= 10u;
    } while (m != 0u && i > 1);
    if (v < 0) {
        buf[--i] = '-';
    }
    board_puts(&buf[i]);
}

void board_put_hex(uint32_t v)
{
    char buf[9];
    for (int i = 0; i < 8; ++i) {
        uint32_t n = (v >> (28 - 4 * i)) & 0xFu;
        buf[i] = (char)(n < 10u ? '0' + (int)n : 'a' + (int)n - 10);
    }
    buf[8] = '\0';
    board_puts(buf);
}

void board_exit(int status)
{
    uint32_t block[2] = {ADP_STOPPED_APPLICATION_EXIT, (uint32_t)status};
    (void)semihost(SYS_EXIT_EXTENDED, block);
    for (;;) {
    }
}

void Reset_Handler(void);
void Reset_Handler(void)
{
    uint32_t *src = &_sidata;
    for (uint32_t *dst = &_sdata; dst < &_edata; ++dst) {
        *dst = *src++;
    }
    for (uint32_t *dst = &_sbss; dst < &_ebss; ++dst) {
        *dst = 0u;
    }
#if defined(__ARM_FP)
    /* Enable the FPU (CP10, CP11 full access) before any float instruction. */
    *(volatile uint32_t *)0xE000ED88u |= 0xFu << 20;
    __asm volatile("dsb\n\tisb");
#endif
    board_exit(main());
}

static void Fault_Handler(void)
{
    board_puts("firmware: fault\n");
    board_exit(3);
}

__attribute__((section(".isr_vector"), used)) static void (*const vectors[16])(void) = {
    (void (*)(void))(&_estack), Reset_Handler, Fault_Handler, Fault_Handler, Fault_Handler, Fault_Handler,
    Fault_Handler, 0, 0, 0, 0, Fault_Handler, Fault_Handler, 0, Fault_Handler, Fault_Handler,
};
