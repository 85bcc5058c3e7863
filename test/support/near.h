/* SPDX-License-Identifier: Apache-2.0 */
/* Tolerance assertion in double (cmocka 1.1.5's assert_float_equal is float-only). */
#ifndef MAGCAL_TEST_NEAR_H
#define MAGCAL_TEST_NEAR_H
#include <math.h>
#include <stdio.h>
#define ASSERT_NEAR(a, b, tol)                                                                       \
    do {                                                                                             \
        const double near_a_ = (double)(a), near_b_ = (double)(b), near_t_ = (double)(tol);          \
        if (!(fabs(near_a_ - near_b_) <= near_t_)) {                                                 \
            fail_msg("%s = %.9g, %s = %.9g, difference %.3g > %.3g", #a, near_a_, #b, near_b_,      \
                     fabs(near_a_ - near_b_), near_t_);                                              \
        }                                                                                            \
    } while (0)
#endif
