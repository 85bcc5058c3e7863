/* SPDX-License-Identifier: Apache-2.0 */
/* The float filter's bias-jump test when the jump's move would carry the
 * bias beyond max_bias_nT (src/magcal_filter.c apply_adapt): the jump is
 * detected and flagged, the bias variance opened, but the move itself is
 * not made (the estimate would be implausible); the opening stays, so the
 * next updates follow the jump up to the bound. Synthetic data of known
 * truth (test/support/synth.h, fixed seed), the reading test off so that
 * the innovation jump test alone sees the jump (as test_adapt's
 * test_large_jump_moves_the_bias); the same data with the default bound
 * is the reference in which the move is made. The opening capped at the
 * top of the variance range (src/magcal_filter.c open_bias). */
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
#define SAMPLES 5200
#define JUMP_S 4000.0
/* the jump added to every raw reading from JUMP_S on (nT, sensor z) */
#define JUMP_Z_NT 3000.0
/* the bound: the truth before the jump (b_z 2500 nT) inside, and the
 * jump's move from it (the reference moves b_z by about 370 nT) beyond;
 * the truth after the jump (b_z about 5,600 nT) far beyond */
#define BOUND_NT 2700.0
#define BOUND_TOL_NT 1.0
#define TRUTH_BZ_NT 2500.0 /* synth_default_truth b_z before the jump */
/* the move not made: b_z changes by less than this in the jump's step */
#define NO_MOVE_NT 10.0
/* the opening at the jump: the bias sigma grows by at least this factor,
 * and as much as in the reference (to this share) */
#define OPEN_FACTOR 10.0
#define OPEN_SAME_SHARE 0.05
/* the updates after the jump carry the estimate up to the bound */
#define END_TOL_NT 50.0
/* steps beyond the top of the variance range (1e7 nT), with a sensor
 * range for them, at these samples */
#define HUGE_JUMP_NT 3e7
#define HUGE_RANGE_NT 1e9
#define SIGMA_TOP_NT 1e7
#define SIGMA_REL_TOL 1e-6
#define CAP_SAMPLES 240
#define CAP_STEP1 200
#define CAP_STEP2 220
#define EIG_MIN_NARROW 0.95
#define EIG_MAX_NARROW 1.05

typedef struct {
    int jump_k;          /* sample at which the first jump after JUMP_S was flagged (-1: none) */
    double move_nT;      /* change of b_z in that step */
    double sigma_before; /* b_z sigma before that step */
    double sigma_after;  /* and after it */
    double worst_abs_nT; /* largest |b_i| estimate over the run */
    double end_bz_nT;    /* b_z estimate at the end */
    uint32_t jumps;      /* jumps counted (magcal_get_adapt) */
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
    cfg.ref_sigma_nT = (magcal_real_t)1.0;    /* synth's |H| is exact */
    cfg.spike_threshold = (magcal_real_t)0.0; /* no reading test: the innovation jump test alone */
    cfg.max_bias_nT = max_bias_nT;
    assert_int_equal(magcal_init(&g_f, &cfg), MAGCAL_OK);
    memset(o, 0, sizeof(*o));
    o->jump_k = -1;
    for (int k = 0; k < SAMPLES; ++k) {
        synth_sample_t s;
        synth_next(&gen, &s);
        const int after = (double)s.t_us * 1e-6 >= JUMP_S;
        magcal_sample_t m;
        synth_to_sample(&s, &m);
        if (after) {
            m.b_nT[2] += (magcal_real_t)JUMP_Z_NT;
        }
        magcal_estimate_t e0, e1;
        assert_int_equal(magcal_get_estimate(&g_f, &e0), MAGCAL_OK);
        magcal_result_t r;
        (void)magcal_step(&g_f, &m, &r);
        assert_int_equal(magcal_get_estimate(&g_f, &e1), MAGCAL_OK);
        if (after && o->jump_k < 0 && (r.flags & MAGCAL_FLAG_BIAS_JUMP) != 0u) {
            o->jump_k = k;
            o->move_nT = (double)(e1.bias_nT[2] - e0.bias_nT[2]);
            o->sigma_before = (double)e0.bias_sigma_nT[2];
            o->sigma_after = (double)e1.bias_sigma_nT[2];
        }
        for (int i = 0; i < 3; ++i) {
            assert_true(isfinite((double)e1.bias_nT[i]));
            o->worst_abs_nT = fmax(o->worst_abs_nT, fabs((double)e1.bias_nT[i]));
        }
        o->end_bz_nT = (double)e1.bias_nT[2];
    }
    magcal_adapt_info_t info;
    assert_int_equal(magcal_get_adapt(&g_f, &info), MAGCAL_OK);
    o->jumps = info.jumps;
}

static void test_jump_move_refused_at_bound(void **state)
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
    print_message("default bound: jump at sample %d, b_z moved %.0f nT, sigma %.1f -> %.1f nT; end b_z %.0f\n",
                  ref.jump_k, ref.move_nT, ref.sigma_before, ref.sigma_after, ref.end_bz_nT);
    print_message("bound %.0f nT: jump at sample %d, b_z moved %.0f nT, sigma %.1f -> %.1f nT; end b_z %.0f, "
                  "largest |b| %.1f\n",
                  BOUND_NT, bnd.jump_k, bnd.move_nT, bnd.sigma_before, bnd.sigma_after, bnd.end_bz_nT,
                  bnd.worst_abs_nT);
    /* the reference: the jump test moves the bias by more than the room
     * the bound leaves */
    assert_true(ref.jump_k >= 0);
    assert_true(ref.move_nT > BOUND_NT - TRUTH_BZ_NT);
    /* at the bound: the same jump detected and flagged at the same sample,
     * the move not made */
    assert_int_equal(bnd.jump_k, ref.jump_k);
    assert_true(bnd.jumps >= 1u);
    assert_true(fabs(bnd.move_nT) < NO_MOVE_NT);
    /* the opening stays, as large as the reference's */
    assert_true(bnd.sigma_after > OPEN_FACTOR * bnd.sigma_before);
    assert_true(fabs(bnd.sigma_after - ref.sigma_after) < OPEN_SAME_SHARE * ref.sigma_after);
    /* the estimate never leaves the bound; the updates carry it up to it */
    assert_true(bnd.worst_abs_nT <= BOUND_NT + BOUND_TOL_NT);
    assert_true(bnd.end_bz_nT > BOUND_NT - END_TOL_NT);
}

/* The opening capped at the top of the variance range, (1e7 nT)^2
 * (magcal_float.h MAGCAL_SIGMA_NT_MAX; src/magcal_filter.c open_bias): the
 * reading test opens the bias variance up to its prior when it sees a
 * step, and a prior at the top (init_bias_sigma_nT 1e7, valid) puts that
 * at the cap; a second step while the variance is still there (the
 * updates refused at the bias bound) finds it at the cap already. Steps of
 * 3e7 nT, with a sensor range of 1e9 nT (valid: no upper limit). The
 * variance never leaves its range. */
static void test_opening_capped_at_the_top(void **state)
{
    (void)state;
    if (MAGCAL_MAX_MODEL < (int)MAGCAL_MODEL_18) {
        skip(); /* this build was configured with a smaller MAGCAL_MAX_MODEL */
    }
    synth_config_t sc;
    synth_t gen;
    synth_default_config(&sc, SEED, 1);
    synth_init(&gen, &sc);
    magcal_config_t cfg;
    assert_int_equal(magcal_config_default(&cfg, MAGCAL_MODEL_18), MAGCAL_OK);
    cfg.ref_sigma_nT = (magcal_real_t)1.0;
    cfg.init_bias_sigma_nT = (magcal_real_t)SIGMA_TOP_NT;
    cfg.sensor_range_nT = (magcal_real_t)HUGE_RANGE_NT;
    /* the updates after a step refused at the bounds: the projection of
     * the bias onto max_bias_nT leaves I + D outside this narrow range, and
     * every shortened step the bias bound */
    cfg.eig_min = (magcal_real_t)EIG_MIN_NARROW;
    cfg.eig_max = (magcal_real_t)EIG_MAX_NARROW;
    assert_int_equal(magcal_init(&g_f, &cfg), MAGCAL_OK);
    int at_top = 0;
    double before_first = 0.0;
    for (int k = 0; k < CAP_SAMPLES; ++k) {
        synth_sample_t s;
        synth_next(&gen, &s);
        magcal_sample_t m;
        synth_to_sample(&s, &m);
        m.b_nT[2] += (magcal_real_t)(HUGE_JUMP_NT * ((k >= CAP_STEP1) + (k >= CAP_STEP2)));
        magcal_estimate_t e;
        (void)magcal_step(&g_f, &m, NULL);
        assert_int_equal(magcal_get_estimate(&g_f, &e), MAGCAL_OK);
        if (k == CAP_STEP1 - 1) {
            before_first = (double)e.bias_sigma_nT[2];
        }
        for (int i = 0; i < 3; ++i) {
            assert_true((double)e.bias_sigma_nT[i] <= SIGMA_TOP_NT * (1.0 + SIGMA_REL_TOL));
        }
        at_top += k >= CAP_STEP1 && fabs((double)e.bias_sigma_nT[2] - SIGMA_TOP_NT) <= SIGMA_REL_TOL * SIGMA_TOP_NT;
    }
    print_message("prior %.0e nT: b_z sigma %.7g nT before the first step, at the top on %d of %d samples\n",
                  SIGMA_TOP_NT, before_first, at_top, CAP_SAMPLES - CAP_STEP1);
    assert_true(before_first < SIGMA_TOP_NT * (1.0 - SIGMA_REL_TOL));
    assert_true(at_top > CAP_STEP2 - CAP_STEP1);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_jump_move_refused_at_bound),
        cmocka_unit_test(test_opening_capped_at_the_top),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
