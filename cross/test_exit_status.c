/* SPDX-License-Identifier: Apache-2.0 */
/* Must FAIL under ctest (WILL_FAIL): proves that a failing image reaches
 * ctest as a non-zero QEMU exit status, i.e. that a passing test really
 * passed. Mode 1: a failed CMocka assertion; mode 2: a hardware fault
 * (caught by the runtime's fault handler instead of hanging). */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>

#include <cmocka.h>

#ifndef CROSS_EXIT_MODE
#define CROSS_EXIT_MODE 1
#endif

static volatile int g_two = 2;

static void test_must_fail(void **state)
{
    (void)state;
#if CROSS_EXIT_MODE == 2
    {
        /* An access far outside every memory of the boards: a bus fault
         * (ARM) or an access fault (RISC-V). */
        volatile uint32_t *bad = (volatile uint32_t *)(uintptr_t)0xFFFFFFF0u;
        *bad = (uint32_t)g_two;
    }
#endif
    assert_int_equal(g_two, 3);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_must_fail),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
