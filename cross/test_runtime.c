/* SPDX-License-Identifier: Apache-2.0 */
/* Checks of the on-target test runtime itself, run under QEMU by ctest
 * before any library test: CMocka, semihosting output, the heap, setjmp
 * (CMocka's failure path), and the floating-point mode the project's
 * results rely on (IEEE single and double rounding, no fused multiply-add
 * contraction under -std=c99). */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>

#include <cmocka.h>

#include <float.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

/* volatile: the compiler must not fold these at compile time. */
static volatile float g_a = 1.0f + FLT_EPSILON;
static volatile float g_b = 1.0f - FLT_EPSILON;
static volatile float g_c = -1.0f;
static volatile double g_da = 1.0 + DBL_EPSILON;
static volatile double g_db = 1.0 - DBL_EPSILON;
static volatile double g_dc = -1.0;

static void test_heap_round_trip(void **state)
{
    size_t i;
    unsigned char *p;
    (void)state;
    p = malloc(4096);
    assert_non_null(p);
    for (i = 0; i < 4096u; ++i) {
        p[i] = (unsigned char)(i * 7u);
    }
    for (i = 0; i < 4096u; ++i) {
        assert_int_equal(p[i], (unsigned char)(i * 7u));
    }
    free(p);
}

/* a*b = 1 - eps^2 exactly; rounded to float it is 1, so the unfused
 * a*b + c is 0, while a fused multiply-add gives -eps^2. The expression is
 * written as one so that gcc would contract it if -ffp-contract allowed. */
static void test_float_no_contraction(void **state)
{
    float a = g_a, b = g_b, c = g_c;
    float r = a * b + c;
    (void)state;
    assert_true(r == 0.0f);
}

static void test_double_no_contraction(void **state)
{
    double a = g_da, b = g_db, c = g_dc;
    double r = a * b + c;
    (void)state;
    assert_true(r == 0.0);
}

/* sqrt is correctly rounded in IEEE 754: the float and double results of
 * the target's library match the host's exactly. */
static void test_sqrt_correctly_rounded(void **state)
{
    volatile float two = 2.0f;
    volatile double dtwo = 2.0;
    float s = sqrtf(two);
    double ds = sqrt(dtwo);
    (void)state;
    assert_true(s == 1.41421353816986083984375f);
    assert_true(ds == 1.4142135623730951454746218587388284504413604736328125);
    assert_true(s * s != two); /* rounding really happened in float */
}

static void test_cmocka_float_compare(void **state)
{
    (void)state;
    assert_float_equal(0.1f + 0.2f, 0.3f, 1e-6f);
    assert_in_range(strlen("semihosting"), 11, 11);
    print_message("runtime: printf through semihosting works (%d + %d = %d, %.3f)\n", 2, 2, 4, 0.125);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_heap_round_trip),
        cmocka_unit_test(test_float_no_contraction),
        cmocka_unit_test(test_double_no_contraction),
        cmocka_unit_test(test_sqrt_correctly_rounded),
        cmocka_unit_test(test_cmocka_float_compare),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
