/* SPDX-License-Identifier: Apache-2.0 */
/* The fixed-point filter's eigenvalue bound on I + D (eig_min) against a
 * truth beyond it, on synthetic data (test/support/synth.h, fixed seeds):
 * the bound is tested as the leading minors of I + D - eig_min I
 * (src/magcal_q31.c sym3_pd_q28). Two truths whose smallest eigenvalue of
 * I + D lies below eig_min while every diagonal entry stays above it, so
 * that a candidate crossing the bound fails a minor other than the first:
 *   - D12 = 0.25 alone: the 2x2 minor (1 - e)^2 - D12^2 fails first
 *     (at D12 = 1 - e = 0.15), the diagonal entries stay near 1;
 *   - D12 = D13 = D23 = -0.1: every 2x2 minor stays positive (0.15^2 - c^2)
 *     while the determinant (0.15 + 2 c)(0.15 - c)^2 fails (at c = -0.075).
 * The updates that would cross are shortened (MAGCAL_FLAG_STEP_SHORTENED)
 * or refused (MAGCAL_REJ_BOUNDS); the estimate stays physical (every
 * eigenvalue of I + D inside (eig_min, eig_max), checked by its leading
 * minors in double after every step) and ends at the bound, not beyond it. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include <cmocka.h>

#include "magcal/magcal_q31.h"
#include "synth.h"

#define LSB_NT 0.5 /* 1 count = 0.5 nT */
#define LSB_Q16 32768u
#define Q8 256.0
#define Q30 1073741824.0
#define SEED 4343u
#define SAMPLES 1500
#define EIG_MIN 0.85
#define D_SIGMA 0.2 /* initial one sigma of D: the truth is within reach */
/* Truths (D11 D22 D33 D12 D13 D23) and the off-diagonal value at which
 * the minor that fails first reaches 0 with the diagonal at 0. */
#define D12_TRUTH 0.25
#define D12_AT_BOUND (1.0 - EIG_MIN)
#define OFF_TRUTH (-0.1)
#define OFF_AT_BOUND (-(1.0 - EIG_MIN) / 2.0)
/* how close to the bound the estimate ends (share of the bound value,
 * or of the minor's value at D = 0) */
#define AT_BOUND_SHARE 0.15

static magcal_q31_filter_t g_filt; /* large: static, not on the (target) stack */

static void to_q31(const synth_sample_t *in, magcal_q31_sample_t *out)
{
    out->t_us = in->t_us;
    for (int i = 0; i < 3; ++i) {
        out->b_counts[i] = (int32_t)lround(in->b_nT[i] / LSB_NT);
        out->duty_q15[i] = (int32_t)lround(in->duty[i] * MAGCAL_Q31_DUTY_ONE);
    }
    out->href_nT_q8 = (uint32_t)lround(in->href_nT * Q8);
}

/* Leading minors of M = I + D - e I (d: D11 D22 D33 D12 D13 D23). */
static void minors(const double d[6], double e, double m[3])
{
    const double a = 1.0 + d[0] - e, b = 1.0 + d[1] - e, c = 1.0 + d[2] - e;
    const double p = d[3], q = d[4], r = d[5];
    m[0] = a;
    m[1] = a * b - p * p;
    m[2] = a * (b * c - r * r) - p * (p * c - r * q) + q * (p * r - b * q);
}

typedef struct {
    int shortened;
    int refused;
    double d[6]; /* final estimate of D */
} outcome_t;

static void run(const double truth_d[6], outcome_t *o)
{
    synth_config_t sc;
    synth_t gen;
    synth_default_config(&sc, SEED, 0);
    sc.duty_hold_s = 0.0;
    memcpy(sc.truth.D, truth_d, sizeof(sc.truth.D));
    synth_init(&gen, &sc);
    magcal_q31_config_t c;
    assert_int_equal(magcal_q31_config_default(&c, MAGCAL_MODEL_9), MAGCAL_OK);
    c.lsb_nT_q16 = LSB_Q16;
    c.sensor_range_counts = 200000u; /* 100,000 nT */
    c.ref_sigma_nT = 0u;
    c.init_d_sigma_q30 = (uint32_t)(D_SIGMA * Q30);
    c.eig_min_q30 = (uint32_t)(EIG_MIN * Q30);
    assert_int_equal(magcal_q31_init(&g_filt, &c), MAGCAL_OK);
    const double e_max = (double)c.eig_max_q30 / Q30;
    memset(o, 0, sizeof(*o));
    for (int k = 0; k < SAMPLES; ++k) {
        synth_sample_t in;
        magcal_q31_sample_t s;
        magcal_q31_result_t r;
        synth_next(&gen, &in);
        to_q31(&in, &s);
        const magcal_status_t st = magcal_q31_step(&g_filt, &s, &r);
        o->refused += st == MAGCAL_REJ_BOUNDS;
        o->shortened += st == MAGCAL_OK && (r.flags & MAGCAL_FLAG_STEP_SHORTENED) != 0u;
        magcal_q31_estimate_t e;
        assert_int_equal(magcal_q31_get_estimate(&g_filt, &e), MAGCAL_OK);
        double d[6], lo[3], hi[3], neg[6];
        for (int i = 0; i < 6; ++i) {
            d[i] = e.D_q30[i] / Q30;
            neg[i] = -d[i];
        }
        /* eig_min I < I + D < eig_max I: both leading-minor sets positive */
        minors(d, EIG_MIN, lo);
        minors(neg, 2.0 - e_max, hi); /* e_max I - I - D = I - D - (2 - e_max) I */
        for (int i = 0; i < 3; ++i) {
            assert_true(lo[i] > 0.0);
            assert_true(hi[i] > 0.0);
        }
        memcpy(o->d, d, sizeof(o->d));
    }
}

/* D12 = 0.25: the 2x2 minor is the bound; D12 ends just inside 0.15. */
static void test_second_minor_bound(void **state)
{
    (void)state;
    const double truth[6] = {0.0, 0.0, 0.0, D12_TRUTH, 0.0, 0.0};
    double m[3];
    minors(truth, EIG_MIN, m);
    assert_true(m[0] > 0.0 && m[1] < 0.0); /* the truth itself fails the second minor */
    outcome_t o;
    run(truth, &o);
    print_message("D12 %.2f, bound %.3f: %d updates shortened, %d refused; D12 estimate %.4f\n", D12_TRUTH,
                  D12_AT_BOUND, o.shortened, o.refused, o.d[3]);
    assert_true(o.shortened + o.refused > 0);
    assert_true(o.d[3] < D12_TRUTH);
    assert_true(fabs(o.d[3] - D12_AT_BOUND) < AT_BOUND_SHARE * D12_AT_BOUND);
}

/* D12 = D13 = D23 = -0.1: the determinant is the bound; the 2x2 minors
 * stay positive and the estimate ends on the determinant's bound. */
static void test_third_minor_bound(void **state)
{
    (void)state;
    const double truth[6] = {0.0, 0.0, 0.0, OFF_TRUTH, OFF_TRUTH, OFF_TRUTH};
    double m[3];
    minors(truth, EIG_MIN, m);
    assert_true(m[0] > 0.0 && m[1] > 0.0 && m[2] < 0.0);
    outcome_t o;
    run(truth, &o);
    print_message("D12 = D13 = D23 = %.2f, bound %.4f: %d updates shortened, %d refused; estimate %.4f %.4f %.4f\n",
                  OFF_TRUTH, OFF_AT_BOUND, o.shortened, o.refused, o.d[3], o.d[4], o.d[5]);
    assert_true(o.shortened + o.refused > 0);
    /* at the bound: the determinant near 0 (a small share of its value
     * at D = 0), the second minor well above it */
    const double zero[6] = {0.0, 0.0, 0.0, 0.0, 0.0, 0.0};
    double e[3], e0[3];
    minors(o.d, EIG_MIN, e);
    minors(zero, EIG_MIN, e0);
    print_message("minors at the end: %.3g %.3g %.3g (at D = 0: %.3g %.3g %.3g)\n", e[0], e[1], e[2], e0[0], e0[1],
                  e0[2]);
    assert_true(e[2] < AT_BOUND_SHARE * e0[2]);
    assert_true(e[1] > 0.5 * e0[1]);
    for (int i = 3; i < 6; ++i) {
        assert_true(o.d[i] < 0.0 && o.d[i] > OFF_TRUTH);
    }
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_second_minor_bound),
        cmocka_unit_test(test_third_minor_bound),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
