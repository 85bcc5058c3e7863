/* SPDX-License-Identifier: Apache-2.0 */
/* The reading test's tentative step when its move would carry the bias
 * beyond max_bias_nT (src/magcal_filter.c checked_update, shift_bias,
 * undo_step): two readings moved alike (8,000 nT on y, both rejected as
 * spikes) make a step pending; the move of the bias is refused (the
 * estimate would be implausible), the bias variance is opened all the
 * same; the third reading, clean (two spikes alike), undoes the step:
 * there is no move to take back, the opening is removed. The same data
 * with the default bound is the reference in which the move is made at
 * the second reading. Synthetic data of known truth (test/support/synth.h,
 * fixed seed), as test_adapt's test_step_moves_at_second_reading_and_undoes. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include <cmocka.h>

#include "magcal/magcal.h"
#include "synth_sample.h"

#define SEED 19u
#define AT 3000 /* the first of the two offset readings */
#define SAMPLES (AT + 10)
#define OFFSET_NT 8000.0 /* added to b_y at AT and AT + 1 */
/* the bound: the truth (|b| at most 2,500 nT, synth_default_truth) inside,
 * the step's move of b_y (from -800 nT by about 8,000) beyond */
#define BOUND_NT 3000.0
/* the reference's move: the step as two noisy deviations tell it */
#define MOVE_TOL_NT 1500.0
/* the opening at the tentative step: the b_y sigma grows by at least this
 * factor; after the undo it is back near where it was */
#define OPEN_FACTOR 10.0
#define CLOSED_FACTOR 1.5
/* the clean reading's update moves the bias by less than this many sigma */
#define UPDATE_SIGMA 3.0

typedef struct {
    magcal_status_t st[3];    /* statuses of AT, AT + 1, AT + 2 */
    uint32_t flags;           /* result flags of those three */
    magcal_estimate_t before; /* before AT */
    magcal_estimate_t mid;    /* after AT + 1 (the tentative step) */
    magcal_estimate_t after;  /* after AT + 2 (the undo and the update) */
    uint32_t jumps_before;    /* jumps counted before AT */
    uint32_t jumps_after;     /* and after AT + 2 */
} outcome_t;

static magcal_filter_t g_f;

static void run(magcal_real_t max_bias_nT, outcome_t *o)
{
    synth_config_t sc;
    synth_t gen;
    synth_default_config(&sc, SEED, 1);
    synth_init(&gen, &sc);
    magcal_config_t cfg;
    assert_int_equal(magcal_config_default(&cfg, MAGCAL_MODEL_18), MAGCAL_OK);
    cfg.ref_sigma_nT = (magcal_real_t)1.0; /* synth's |H| is exact */
    cfg.max_bias_nT = max_bias_nT;
    assert_int_equal(magcal_init(&g_f, &cfg), MAGCAL_OK);
    memset(o, 0, sizeof(*o));
    magcal_adapt_info_t info;
    for (int k = 0; k < SAMPLES; ++k) {
        synth_sample_t s;
        synth_next(&gen, &s);
        magcal_sample_t m;
        synth_to_sample(&s, &m);
        if (k == AT || k == AT + 1) {
            m.b_nT[1] += (magcal_real_t)OFFSET_NT;
        }
        if (k == AT) {
            assert_int_equal(magcal_get_estimate(&g_f, &o->before), MAGCAL_OK);
            assert_int_equal(magcal_get_adapt(&g_f, &info), MAGCAL_OK);
            o->jumps_before = info.jumps;
        }
        magcal_result_t r;
        const magcal_status_t st = magcal_step(&g_f, &m, &r);
        if (k >= AT && k < AT + 3) {
            o->st[k - AT] = st;
            o->flags |= r.flags;
        }
        if (k == AT + 1) {
            assert_int_equal(magcal_get_estimate(&g_f, &o->mid), MAGCAL_OK);
        }
        if (k == AT + 2) {
            assert_int_equal(magcal_get_estimate(&g_f, &o->after), MAGCAL_OK);
            assert_int_equal(magcal_get_adapt(&g_f, &info), MAGCAL_OK);
            o->jumps_after = info.jumps;
        }
    }
}

static void test_step_move_refused_then_undone(void **state)
{
    (void)state;
    if (MAGCAL_MAX_MODEL < (int)MAGCAL_MODEL_18) {
        skip(); /* this build was configured with a smaller MAGCAL_MAX_MODEL */
    }
    outcome_t ref, bnd;
    magcal_config_t def;
    assert_int_equal(magcal_config_default(&def, MAGCAL_MODEL_18), MAGCAL_OK);
    run(def.max_bias_nT, &ref);
    run((magcal_real_t)BOUND_NT, &bnd);
    const double ref_moved = (double)ref.mid.bias_nT[1] - (double)ref.before.bias_nT[1];
    print_message("default bound: %s %s %s, b_y moved %.0f nT at the second reading\n", magcal_status_str(ref.st[0]),
                  magcal_status_str(ref.st[1]), magcal_status_str(ref.st[2]), ref_moved);
    print_message("bound %.0f nT: %s %s %s, b_y %.1f -> %.1f -> %.1f nT, sigma %.2f -> %.1f -> %.2f nT\n", BOUND_NT,
                  magcal_status_str(bnd.st[0]), magcal_status_str(bnd.st[1]), magcal_status_str(bnd.st[2]),
                  (double)bnd.before.bias_nT[1], (double)bnd.mid.bias_nT[1], (double)bnd.after.bias_nT[1],
                  (double)bnd.before.bias_sigma_nT[1], (double)bnd.mid.bias_sigma_nT[1],
                  (double)bnd.after.bias_sigma_nT[1]);
    /* the reference: the step pending, its move made (beyond the bound) */
    assert_int_equal(ref.st[0], MAGCAL_REJ_SPIKE);
    assert_int_equal(ref.st[1], MAGCAL_REJ_SPIKE);
    assert_true(fabs(ref_moved - OFFSET_NT) < MOVE_TOL_NT);
    assert_true(fabs((double)ref.mid.bias_nT[1]) > BOUND_NT);
    /* at the bound: the same two rejections, the estimate before them
     * inside the bound, and the move refused: the bias exactly as it was */
    assert_int_equal(bnd.st[0], MAGCAL_REJ_SPIKE);
    assert_int_equal(bnd.st[1], MAGCAL_REJ_SPIKE);
    for (int i = 0; i < 3; ++i) {
        assert_true(fabs((double)bnd.before.bias_nT[i]) < BOUND_NT);
        assert_true(bnd.mid.bias_nT[i] == bnd.before.bias_nT[i]);
    }
    /* the opening made all the same */
    assert_true((double)bnd.mid.bias_sigma_nT[1] > OPEN_FACTOR * (double)bnd.before.bias_sigma_nT[1]);
    /* the clean third reading: used, no jump; the undo had no move to take
     * back (the bias moved only by this update) and removed the opening */
    assert_int_equal(bnd.st[2], MAGCAL_OK);
    assert_int_equal(bnd.flags & MAGCAL_FLAG_BIAS_JUMP, 0u);
    assert_int_equal(bnd.jumps_after, bnd.jumps_before);
    for (int i = 0; i < 3; ++i) {
        const double moved = (double)bnd.after.bias_nT[i] - (double)bnd.before.bias_nT[i];
        assert_true(fabs(moved) < UPDATE_SIGMA * (double)bnd.before.bias_sigma_nT[i]);
        assert_true((double)bnd.after.bias_sigma_nT[i] < CLOSED_FACTOR * (double)bnd.before.bias_sigma_nT[i]);
    }
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_step_move_refused_then_undone),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
