/* SPDX-License-Identifier: Apache-2.0 */
/* Self-checks and adaptation of the float filter on synthetic data of known
 * truth (test/support/synth.c, fixed seeds): bias jumps are detected and
 * followed, spikes rejected, a mis-set noise learnt, a fast drift followed,
 * a wrong lag reported (and found with MAGCAL_LAG_AUTO), and none of it
 * fires on clean data. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include <cmocka.h>

#include "magcal/magcal.h"
#include "synth_sample.h"

typedef struct {
    uint32_t flags_or; /* every result flag seen */
    uint32_t spikes;   /* MAGCAL_REJ_SPIKE */
    uint32_t outliers; /* MAGCAL_REJ_OUTLIER */
    uint32_t used;
    uint32_t moved_rejected; /* rejections with MAGCAL_FLAG_BIAS_MOVED */
    double t90_s;            /* first time after the jump at which 90 % of it is followed (-1: never) */
    double worst_bias_z;     /* worst |b - b_true| / sigma at the end */
    double worst_z;          /* worst over every parameter */
    magcal_adapt_info_t info;
    magcal_estimate_t est;
} outcome_t;

/* Run n samples of gen through a filter of cfg; the jump time (s) and
 * vector are used to time how fast it is followed (jump_s < 0: none). */
static void run(synth_t *gen, const magcal_config_t *cfg, int n, double jump_s, outcome_t *o)
{
    static magcal_filter_t f;
    assert_int_equal(magcal_init(&f, cfg), MAGCAL_OK);
    memset(o, 0, sizeof(*o));
    o->t90_s = -1.0;
    double b_before[3] = {0, 0, 0};
    double jump[3] = {0, 0, 0};
    synth_sample_t s;
    for (int k = 0; k < n; ++k) {
        synth_next(gen, &s);
        magcal_sample_t m;
        synth_to_sample(&s, &m);
        magcal_result_t r;
        magcal_estimate_t e0, e1;
        magcal_get_estimate(&f, &e0);
        const magcal_status_t st = magcal_step(&f, &m, &r);
        magcal_get_estimate(&f, &e1);
        if (st != MAGCAL_OK) {
            /* a rejection leaves the estimate as it was, but for a bias the
             * jump handling moved (and says so) */
            const int moved = (r.flags & MAGCAL_FLAG_BIAS_MOVED) != 0u;
            o->moved_rejected += (uint32_t)moved;
            if (moved) {
                memcpy(e0.bias_nT, e1.bias_nT, sizeof e0.bias_nT);
            }
            assert_memory_equal(e0.bias_nT, e1.bias_nT, sizeof e0.bias_nT);
            assert_memory_equal(e0.D, e1.D, sizeof e0.D);
            assert_memory_equal(e0.K_nT, e1.K_nT, sizeof e0.K_nT);
        }
        o->spikes += (st == MAGCAL_REJ_SPIKE);
        o->outliers += (st == MAGCAL_REJ_OUTLIER);
        o->used += (st == MAGCAL_OK);
        o->flags_or |= r.flags;
        const double t = (double)s.t_us * 1e-6;
        magcal_estimate_t e;
        if (jump_s >= 0.0 && t < jump_s) {
            magcal_get_estimate(&f, &e);
            for (int i = 0; i < 3; ++i) {
                b_before[i] = (double)e.bias_nT[i];
                jump[i] = s.bias_nT[i];
            }
        } else if (jump_s >= 0.0 && o->t90_s < 0.0) {
            magcal_get_estimate(&f, &e);
            double num = 0.0, den = 0.0;
            for (int i = 0; i < 3; ++i) {
                const double dj = s.bias_nT[i] - jump[i];
                num += ((double)e.bias_nT[i] - b_before[i]) * dj;
                den += dj * dj;
            }
            if (den > 0.0 && num >= 0.9 * den) {
                o->t90_s = t - jump_s;
            }
        }
    }
    magcal_get_estimate(&f, &o->est);
    assert_int_equal(magcal_get_adapt(&f, &o->info), MAGCAL_OK);
    for (int i = 0; i < 3; ++i) {
        const double z = fabs((double)o->est.bias_nT[i] - s.bias_nT[i]) / (double)o->est.bias_sigma_nT[i];
        o->worst_bias_z = fmax(o->worst_bias_z, z);
    }
    o->worst_z = o->worst_bias_z;
    for (int i = 0; i < 6; ++i) {
        const double z = fabs((double)o->est.D[i] - gen->cfg.truth.D[i]) / (double)o->est.D_sigma[i];
        if (z > 3.0) {
            print_message("  D[%d] %.2f sigma off\n", i, z);
        }
        o->worst_z = fmax(o->worst_z, z);
    }
    for (int i = 0; i < 3 && cfg->model == MAGCAL_MODEL_18; ++i) {
        for (int j = 0; j < 3; ++j) {
            const double z =
                fabs((double)o->est.K_nT[i][j] - gen->cfg.truth.K_nT[i][j]) / (double)o->est.K_sigma_nT[i][j];
            if (z > 3.0) {
                print_message("  K[%d][%d] %.2f sigma off\n", i, j, z);
            }
            o->worst_z = fmax(o->worst_z, z);
        }
    }
}

static void config(magcal_config_t *cfg, magcal_model_t model)
{
    magcal_config_default(cfg, model);
    cfg->ref_sigma_nT = (magcal_real_t)1.0; /* synth's |H| is exact */
}

/* Clean data: no jump, no spike, no misfit; the noise scale stays near 1. */
static void test_clean_log_raises_nothing(void **state)
{
    (void)state;
    synth_config_t sc;
    synth_t gen;
    synth_default_config(&sc, 11u, 1);
    synth_init(&gen, &sc);
    magcal_config_t cfg;
    config(&cfg, MAGCAL_MODEL_18);
    outcome_t o;
    run(&gen, &cfg, 8000, -1.0, &o);
    print_message("clean: jumps %u, spikes %u, mismatch 0x%x, noise scale %.3f, worst z %.2f\n", (unsigned)o.info.jumps,
                  (unsigned)o.spikes, (unsigned)o.info.mismatch, (double)o.info.noise_scale, o.worst_z);
    assert_int_equal(o.info.jumps, 0);
    assert_true(o.spikes <= 2u);
    assert_int_equal(o.info.mismatch, 0);
    assert_int_equal(o.flags_or & MAGCAL_FLAG_MODEL_MISMATCH, 0);
    assert_true(fabs((double)o.info.noise_scale - 1.0) < 0.1);
    assert_true(o.worst_z < 4.0);
}

/* A bias jump of 800 nT (inside the gate for most samples) after
 * convergence: detected, 90 % followed within 120 s, consistent at the end. */
static void test_bias_jump_is_followed(void **state)
{
    (void)state;
    synth_config_t sc;
    synth_t gen;
    synth_default_config(&sc, 12u, 1);
    sc.step_period_s = 4000.0; /* one step at 4000 s: the next one is after the run */
    sc.step_nT = 800.0;
    synth_init(&gen, &sc);
    magcal_config_t cfg;
    config(&cfg, MAGCAL_MODEL_18);
    outcome_t o;
    run(&gen, &cfg, 7000, 4000.0, &o);
    print_message("jump 800 nT: %u detected, 90 %% after %.0f s, bias z %.2f, worst z %.2f, %u rejections moved it\n",
                  (unsigned)o.info.jumps, o.t90_s, o.worst_bias_z, o.worst_z, (unsigned)o.moved_rejected);
    assert_true(o.info.jumps >= 1u);
    assert_true((o.flags_or & MAGCAL_FLAG_BIAS_MOVED) != 0u);
    assert_true((o.flags_or & MAGCAL_FLAG_BIAS_JUMP) != 0u);
    assert_true(o.info.last_jump_t_us >= (int64_t)4000000000LL);
    assert_true(o.t90_s >= 0.0 && o.t90_s <= 120.0);
    assert_true(o.worst_bias_z < 3.0);

    /* The same without the jump test: far slower (the behaviour it fixes). */
    synth_init(&gen, &sc);
    cfg.jump_window = 0u;
    outcome_t off;
    run(&gen, &cfg, 7000, 4000.0, &off);
    print_message("jump test off: 90 %% after %.0f s\n", off.t90_s);
    assert_true(off.t90_s < 0.0 || off.t90_s > 2.0 * o.t90_s);
}

/* Spikes of 10,000 nT in random directions on 1 % of the samples: the
 * reading test rejects them with their own status; the estimate is
 * consistent. */
static void test_spikes_rejected(void **state)
{
    (void)state;
    synth_config_t sc;
    synth_t gen;
    synth_default_config(&sc, 13u, 1);
    sc.outlier_prob = 0.01;
    sc.outlier_nT = 10000.0;
    synth_init(&gen, &sc);
    magcal_config_t cfg;
    config(&cfg, MAGCAL_MODEL_18);
    outcome_t o;
    run(&gen, &cfg, 8000, -1.0, &o);
    print_message("spikes: %u spike, %u outlier rejections, worst z %.2f, jumps %u\n", (unsigned)o.spikes,
                  (unsigned)o.outliers, o.worst_z, (unsigned)o.info.jumps);
    assert_true(o.spikes >= 40u);
    assert_true(o.worst_z < 4.0);
    assert_int_equal(o.info.jumps, 0);
}

/* True noise 2.5 x the configured one: the scale is learnt (2.5 +/- 10 %),
 * nothing good is rejected, the covariance is consistent. */
static void test_noise_scale_learnt(void **state)
{
    (void)state;
    synth_config_t sc;
    synth_t gen;
    synth_default_config(&sc, 14u, 1);
    for (int i = 0; i < 3; ++i) {
        sc.noise_nT[i] = 250.0;
    }
    synth_init(&gen, &sc);
    magcal_config_t cfg;
    config(&cfg, MAGCAL_MODEL_18); /* told 100 nT */
    outcome_t o;
    run(&gen, &cfg, 8000, -1.0, &o);
    print_message("noise x2.5: scale %.3f (noise %.0f nT), outliers %u, worst z %.2f\n", (double)o.info.noise_scale,
                  (double)o.info.noise_nT[0], (unsigned)o.outliers, o.worst_z);
    assert_true(fabs((double)o.info.noise_scale - 2.5) < 0.25);
    assert_true(o.outliers < 40u); /* < 0.5 % */
    /* Consistent to a factor of two in sigma (without the scale: 8.5; the
     * replay-level figures over ten seeds are in docs/adaptive.md). */
    assert_true(o.worst_z < 6.0);
}

/* Lag-1 data run with lag 0: the model-fit flag, cause MAGCAL_MISFIT_LAG,
 * and no convergence claim; MAGCAL_LAG_AUTO finds lag 1. */
static void test_wrong_lag_reported_and_found(void **state)
{
    (void)state;
    synth_config_t sc;
    synth_t gen;
    synth_default_config(&sc, 15u, 1);
    sc.lag = 1;
    synth_init(&gen, &sc);
    magcal_config_t cfg;
    config(&cfg, MAGCAL_MODEL_18);
    outcome_t o;
    run(&gen, &cfg, 6000, -1.0, &o);
    print_message("lag 1 run as lag 0: mismatch 0x%x, evidence %.0f\n", (unsigned)o.info.mismatch,
                  (double)o.info.lag_evidence);
    assert_true((o.info.mismatch & MAGCAL_MISFIT_LAG) != 0u);
    assert_true((o.flags_or & MAGCAL_FLAG_MODEL_MISMATCH) != 0u);
    assert_int_equal(o.est.converged, 0);

    synth_init(&gen, &sc);
    cfg.duty_lag = MAGCAL_LAG_AUTO;
    run(&gen, &cfg, 6000, -1.0, &o);
    print_message("lag auto: lag %u after %u switches, mismatch 0x%x, worst z %.2f\n", (unsigned)o.info.lag,
                  (unsigned)o.info.lag_switches, (unsigned)o.info.mismatch, o.worst_z);
    assert_int_equal(o.info.lag, 1);
    assert_int_equal(o.info.mismatch & MAGCAL_MISFIT_LAG, 0);
    assert_true(o.worst_z < 4.0);
}

/* A bias drift of 40 nT/h (400 x the default random walk over an hour):
 * the random walk is raised, the rate reported, the end consistent. */
static void test_drift_followed(void **state)
{
    (void)state;
    synth_config_t sc;
    synth_t gen;
    synth_default_config(&sc, 16u, 0);
    sc.duty_hold_s = 0.0;
    const double rate_nT_s = 40.0 / 3600.0;
    sc.bias_drift_nT_s[0] = rate_nT_s;
    sc.bias_drift_nT_s[2] = -rate_nT_s;
    synth_init(&gen, &sc);
    magcal_config_t cfg;
    config(&cfg, MAGCAL_MODEL_9);
    outcome_t o;
    run(&gen, &cfg, 20000, -1.0, &o);
    print_message("drift 40 nT/h: rw %.3f nT/sqrt(s), rate %.1f %.1f %.1f nT/h, bias z %.2f\n",
                  (double)o.info.bias_rw_nT_sqrt_s, (double)o.info.bias_drift_nT_h[0],
                  (double)o.info.bias_drift_nT_h[1], (double)o.info.bias_drift_nT_h[2], o.worst_bias_z);
    assert_true((double)o.info.bias_rw_nT_sqrt_s > 2.0 * (double)cfg.bias_rw_nT_sqrt_s);
    assert_true(fabs((double)o.info.bias_drift_nT_h[0] - 40.0) < 15.0);
    assert_true(fabs((double)o.info.bias_drift_nT_h[2] + 40.0) < 15.0);
    assert_true(o.worst_bias_z < 3.0);
}

/* A 5,000 nT bias jump (a random direction) after convergence: the
 * reading test sees the readings move and stay, and the bias moves by the
 * step at once (90 % followed within 5 s); without the reading test the
 * jump test alone moves the bias by its estimate of the jump once it
 * fires, later (within 60 s). */
static void test_large_jump_moves_the_bias(void **state)
{
    (void)state;
    synth_config_t sc;
    synth_t gen;
    synth_default_config(&sc, 17u, 1);
    sc.step_period_s = 4000.0;
    sc.step_nT = 5000.0;
    synth_init(&gen, &sc);
    magcal_config_t cfg;
    config(&cfg, MAGCAL_MODEL_18);
    outcome_t o;
    run(&gen, &cfg, 6000, 4000.0, &o);
    print_message("jump 5000 nT: %u detected, 90 %% after %.0f s, bias z %.2f, worst z %.2f, %u rejections moved it\n",
                  (unsigned)o.info.jumps, o.t90_s, o.worst_bias_z, o.worst_z, (unsigned)o.moved_rejected);
    assert_true(o.info.jumps >= 1u);
    assert_true(o.moved_rejected >= 1u); /* the reading step's second reading */
    assert_true(o.t90_s >= 0.0 && o.t90_s <= 5.0);
    assert_true(o.worst_bias_z < 3.0);

    /* spike_threshold 0: no reading test, so no move */
    synth_init(&gen, &sc);
    cfg.spike_threshold = (magcal_real_t)0.0;
    outcome_t off;
    run(&gen, &cfg, 6000, 4000.0, &off);
    print_message("reading test off: 90 %% after %.0f s\n", off.t90_s);
    assert_true(off.t90_s >= o.t90_s && off.t90_s <= 60.0);
}

/* A spike in the third sample, before the third difference has its three
 * readings (and with the filter cold): rejected by the second difference
 * from the first two readings. The same spike later in a clean stretch is
 * rejected as before. */
static void test_cold_start_spike_rejected(void **state)
{
    (void)state;
    synth_config_t sc;
    synth_t gen;
    synth_default_config(&sc, 18u, 1);
    sc.duty_hold_s = 100.0; /* the first duties hold over the first samples */
    synth_init(&gen, &sc);
    magcal_config_t cfg;
    config(&cfg, MAGCAL_MODEL_18);
    static magcal_filter_t f;
    assert_int_equal(magcal_init(&f, &cfg), MAGCAL_OK);
    const int spiked[2] = {2, 50};
    int rejected = 0;
    for (int k = 0; k < 60; ++k) {
        synth_sample_t s;
        synth_next(&gen, &s);
        magcal_sample_t m;
        synth_to_sample(&s, &m);
        const int spike = k == spiked[0] || k == spiked[1];
        if (spike) {
            m.b_nT[1] += (magcal_real_t)8000.0;
        }
        magcal_result_t r;
        const magcal_status_t st = magcal_step(&f, &m, &r);
        if (spike) {
            print_message("spike at sample %d: %s\n", k, magcal_status_str(st));
            rejected += st == MAGCAL_REJ_SPIKE;
        } else {
            assert_int_not_equal(st, MAGCAL_REJ_SPIKE);
        }
    }
    assert_int_equal(rejected, 2);
}

/* The reading test's step: the reading that moves is rejected (a spike),
 * the next with the same deviation is held back (a step pending) and the
 * third, continuing the two in family, confirms it (a jump counted,
 * MAGCAL_FLAG_BIAS_JUMP). If the third is out of family too (a spike on
 * top of the step) or cannot be judged (its duty changed, no K known),
 * nothing is confirmed: two spikes in a row, or nothing known. Constant
 * duties, no torquer field; the innovation jump test off (jump_window 0)
 * so that only the reading test counts jumps. */
#define PENDING_STEP_NT 3000.0
#define PENDING_STEP_AT_S 200.0
#define PENDING_SPIKE_NT 8000.0
#define PENDING_SAMPLES 240
#define PENDING_NOISE_NT 10.0
static uint32_t pending_jumps(int third, unsigned terms, uint32_t *flagged)
{
    synth_config_t sc;
    synth_t gen;
    synth_default_config(&sc, 19u, 0);
    sc.duty_hold_s = 0.0;
    sc.step_period_s = PENDING_STEP_AT_S;
    sc.step_nT = PENDING_STEP_NT;
    for (int i = 0; i < 3; ++i) {
        sc.noise_nT[i] = PENDING_NOISE_NT;
    }
    synth_init(&gen, &sc);
    magcal_config_t cfg;
    config(&cfg, MAGCAL_MODEL_12);
    cfg.jump_window = 0u;
    cfg.aux.terms = (uint8_t)terms;
    for (int i = 0; i < 3; ++i) {
        cfg.sensor_noise_nT[i] = (magcal_real_t)PENDING_NOISE_NT;
    }
    static magcal_filter_t f;
    assert_int_equal(magcal_init(&f, &cfg), MAGCAL_OK);
    int k0 = -1;
    *flagged = 0u;
    for (int k = 0; k < PENDING_SAMPLES; ++k) {
        synth_sample_t s;
        synth_next(&gen, &s);
        if (k0 < 0 && fabs(s.bias_nT[0] - sc.truth.bias_nT[0]) > 1.0) {
            k0 = k;
        }
        magcal_sample_t m = {s.t_us, {0, 0, 0}, {0, 0, 0}, (magcal_real_t)s.href_nT, 0, NAN, {NAN, NAN}};
        for (int i = 0; i < 3; ++i) {
            m.b_nT[i] = (magcal_real_t)s.b_nT[i];
        }
        m.temp_C = (magcal_real_t)(20.0 + 0.01 * (double)k); /* read only with a temperature term */
        if (k0 >= 0 && k == k0 + 2) {
            if (third == 1) {
                m.b_nT[1] += (magcal_real_t)PENDING_SPIKE_NT;
            } else if (third == 2) {
                m.duty[0] = (magcal_real_t)0.5;
            }
        }
        magcal_result_t r;
        const magcal_status_t st = magcal_step(&f, &m, &r);
        if (k0 >= 0 && (k == k0 || k == k0 + 1)) {
            assert_int_equal(st, MAGCAL_REJ_SPIKE); /* the move, then the step pending */
        }
        *flagged += (r.flags & MAGCAL_FLAG_BIAS_JUMP) != 0u;
    }
    assert_true(k0 > 0);
    magcal_adapt_info_t info;
    assert_int_equal(magcal_get_adapt(&f, &info), MAGCAL_OK);
    return info.jumps;
}

/* A spike in the first or the second reading of a cold start (nothing
 * before it to judge by): the filter uses it, the third difference at the
 * fourth reading flags that good reading instead, and the reading after
 * it shows which one was out of family (the ratio of the two third
 * differences): a late spike, counted with its time; every reading after
 * it is used. Clean readings raise none. */
static void late_spike_case(int spiked, uint32_t expect)
{
    synth_config_t sc;
    synth_t gen;
    synth_default_config(&sc, 18u, 3);
    sc.duty_hold_s = 100.0;
    synth_init(&gen, &sc);
    magcal_config_t cfg;
    config(&cfg, MAGCAL_MODEL_18);
    static magcal_filter_t f;
    assert_int_equal(magcal_init(&f, &cfg), MAGCAL_OK);
    int64_t t_spike = 0;
    int after_used = 0;
    for (int k = 0; k < 40; ++k) {
        synth_sample_t s;
        synth_next(&gen, &s);
        magcal_sample_t m;
        synth_to_sample(&s, &m);
        if (k == spiked) {
            m.b_nT[1] += (magcal_real_t)9000.0;
            t_spike = s.t_us;
        }
        magcal_result_t r;
        const magcal_status_t st = magcal_step(&f, &m, &r);
        after_used += (k > 4 && st == MAGCAL_OK);
    }
    magcal_adapt_info_t info;
    assert_int_equal(magcal_get_adapt(&f, &info), MAGCAL_OK);
    print_message("  spike at %d: late spikes %u at %lld us\n", spiked, (unsigned)info.late_spikes,
                  (long long)info.last_late_spike_t_us);
    assert_int_equal(info.late_spikes, expect);
    if (expect > 0u) {
        assert_true(info.last_late_spike_t_us == t_spike);
    }
    assert_int_equal(after_used, 35);
}

static void test_first_reading_spike_found_late(void **state)
{
    (void)state;
    late_spike_case(0, 1u);
    late_spike_case(1, 1u);
    late_spike_case(-1, 0u);
}

static void test_step_pending_confirmed_or_dropped(void **state)
{
    (void)state;
    uint32_t flagged = 0u;
    assert_int_equal(pending_jumps(0, 0u, &flagged), 1u);
    assert_int_equal(flagged, 1u);
    assert_int_equal(pending_jumps(1, 0u, &flagged), 0u); /* a spike on the third reading */
    assert_int_equal(flagged, 0u);
    assert_int_equal(pending_jumps(2, 0u, &flagged), 0u); /* the duty changed on the third */
    assert_int_equal(flagged, 0u);
    if (MAGCAL_MAX_STATES >= (int)MAGCAL_MODEL_12 + 3 && MAGCAL_MAX_TERM_STATES_COMPILED >= 3) {
        /* with a temperature term the step is confirmed as without, and
         * a spike on the third reading undoes its move as without */
        assert_int_equal(pending_jumps(0, MAGCAL_TERM_TEMP_BIAS, &flagged), 1u);
        assert_int_equal(flagged, 1u);
        assert_int_equal(pending_jumps(1, MAGCAL_TERM_TEMP_BIAS, &flagged), 0u);
        assert_int_equal(flagged, 0u);
    }
}

/* A reading step is moved by at the second reading that shows it (the
 * third only confirms): two equal 8,000 nT offsets on y then a third
 * (a step) leave the bias moved by about the step, and the second
 * reading's estimate already has it. Two equal offsets then a clean
 * reading (two spikes alike) undo the move: the bias and its sigma are
 * back where they were, no jump is counted. */
static void test_step_moves_at_second_reading_and_undoes(void **state)
{
    (void)state;
    for (int pass = 0; pass < 2; ++pass) {
        synth_config_t sc;
        synth_t gen;
        synth_default_config(&sc, 19u, 1);
        synth_init(&gen, &sc);
        magcal_config_t cfg;
        config(&cfg, MAGCAL_MODEL_18);
        static magcal_filter_t f;
        assert_int_equal(magcal_init(&f, &cfg), MAGCAL_OK);
        const int at = 3000;
        const int last = (pass == 0) ? at + 10 : at + 1; /* step: offset from `at` on; spikes: at, at + 1 */
        magcal_estimate_t before, mid, after;
        magcal_status_t st[3] = {MAGCAL_OK, MAGCAL_OK, MAGCAL_OK};
        uint32_t flags = 0u;
        int moved_flag[3] = {0, 0, 0};
        for (int k = 0; k < at + 10; ++k) {
            synth_sample_t s;
            synth_next(&gen, &s);
            magcal_sample_t m;
            synth_to_sample(&s, &m);
            if (k >= at && k <= last) {
                m.b_nT[1] += (magcal_real_t)8000.0;
            }
            if (k == at) {
                assert_int_equal(magcal_get_estimate(&f, &before), MAGCAL_OK);
            }
            magcal_result_t r;
            const magcal_status_t sk = magcal_step(&f, &m, &r);
            if (k >= at && k < at + 3) {
                st[k - at] = sk;
                flags |= r.flags;
                moved_flag[k - at] = (r.flags & MAGCAL_FLAG_BIAS_MOVED) != 0u;
            }
            if (k == at + 1) {
                assert_int_equal(magcal_get_estimate(&f, &mid), MAGCAL_OK);
            }
            if (k == at + 2) {
                assert_int_equal(magcal_get_estimate(&f, &after), MAGCAL_OK);
            }
        }
        const double moved_mid = (double)mid.bias_nT[1] - (double)before.bias_nT[1];
        const double moved = (double)after.bias_nT[1] - (double)before.bias_nT[1];
        print_message("%s: %s %s %s, bias y moved %.0f nT at the second reading, %.0f after the third\n",
                      pass == 0 ? "step" : "two spikes", magcal_status_str(st[0]), magcal_status_str(st[1]),
                      magcal_status_str(st[2]), moved_mid, moved);
        assert_int_equal(st[0], MAGCAL_REJ_SPIKE);
        assert_int_equal(st[1], MAGCAL_REJ_SPIKE);
        /* the move at the second reading, and its undo at the third, are
         * flagged; the first reading moves nothing */
        assert_int_equal(moved_flag[0], 0);
        assert_int_equal(moved_flag[1], 1);
        assert_int_equal(moved_flag[2], pass == 1);
        /* the step as two noisy deviations tell it: ~600 nT per axis */
        assert_true(fabs(moved_mid - 8000.0) < 1500.0);
        if (pass == 0) {
            assert_int_not_equal(st[2], MAGCAL_REJ_SPIKE);
            assert_true((flags & MAGCAL_FLAG_BIAS_JUMP) != 0u);
            assert_true(fabs(moved - 8000.0) < 1500.0);
        } else {
            assert_int_equal(st[2], MAGCAL_OK);
            assert_int_equal(flags & MAGCAL_FLAG_BIAS_JUMP, 0u);
            assert_true(fabs(moved) < 3.0 * (double)before.bias_sigma_nT[1]);
            assert_true((double)after.bias_sigma_nT[1] < 1.5 * (double)before.bias_sigma_nT[1]);
        }
    }
}

/* ------------------------------------------------------------------------
 * The bound projection of the update (src/magcal_filter.c hold_at_bounds)
 * ------------------------------------------------------------------------ */

#define PROJ_N 18
#define PROJ_HOLD 0.999 /* BOUND_HOLD_MARGIN */
#define EIG_MAX_TIGHT 1.03

/* The state of an estimate in the order of magcal_get_covariance
 * (b, D11 D22 D33 D12 D13 D23, K row-major), physical units. */
static void state_of(const magcal_estimate_t *e, double x[PROJ_N])
{
    for (int i = 0; i < 3; ++i) {
        x[i] = (double)e->bias_nT[i];
    }
    for (int i = 0; i < 6; ++i) {
        x[3 + i] = (double)e->D[i];
    }
    for (int i = 0; i < 3; ++i) {
        for (int j = 0; j < 3; ++j) {
            x[9 + 3 * i + j] = (double)e->K_nT[i][j];
        }
    }
}

/* In-place Cholesky of the m x m symmetric a (lower factor); 0 if not
 * positive definite. */
static int chol(double *a, int m)
{
    for (int j = 0; j < m; ++j) {
        for (int i = j; i < m; ++i) {
            double c = a[i * m + j];
            for (int k = 0; k < j; ++k) {
                c -= a[i * m + k] * a[j * m + k];
            }
            if (i == j) {
                if (!(c > 0.0)) {
                    return 0;
                }
                a[j * m + j] = sqrt(c);
            } else {
                a[i * m + j] = c / a[j * m + j];
            }
        }
    }
    return 1;
}

/* Solve L L^T x = r in place with the factor of chol. */
static void chol_solve(const double *l, int m, double *r)
{
    for (int i = 0; i < m; ++i) {
        for (int k = 0; k < i; ++k) {
            r[i] -= l[i * m + k] * r[k];
        }
        r[i] /= l[i * m + i];
    }
    for (int i = m - 1; i >= 0; --i) {
        for (int k = i + 1; k < m; ++k) {
            r[i] -= l[k * m + i] * r[k];
        }
        r[i] /= l[i * m + i];
    }
}

/* Worst |x_c - x1| / sigma of the projection recomputed from the filter's
 * outputs of one step: P1 - P0 = Pzz G G^T gives g = G sqrt(Pzz) up to its
 * sign, the full step is x+ = x0 +/- sqrt(nis) g, the active set S the
 * bias and K components x1 holds at their bound, and
 *   x_c = x+ - P1(:, S) P1(S, S)^-1 (x+_S - c_S)
 * (either sign of g; the better one). *held receives |S|. */
static double projection_error(const double x0[PROJ_N], const double *p0, const double x1[PROJ_N], const double *p1,
                               double nis, double max_b, double max_k, int *held)
{
    int kmax = 0;
    double best_ratio = 0.0;
    for (int k = 0; k < PROJ_N; ++k) {
        const double ratio = (p0[k * PROJ_N + k] - p1[k * PROJ_N + k]) / p0[k * PROJ_N + k];
        if (ratio > best_ratio) {
            best_ratio = ratio;
            kmax = k;
        }
    }
    const double dk = p0[kmax * PROJ_N + kmax] - p1[kmax * PROJ_N + kmax];
    double g[PROJ_N];
    for (int j = 0; j < PROJ_N; ++j) {
        g[j] = (p0[j * PROJ_N + kmax] - p1[j * PROJ_N + kmax]) / sqrt(dk);
    }
    int act[PROJ_N];
    int m = 0;
    for (int j = 0; j < PROJ_N; ++j) {
        const double c = PROJ_HOLD * ((j < 3) ? max_b : ((j >= 9) ? max_k : 0.0));
        if (c > 0.0 && fabs(fabs(x1[j]) - c) <= 1e-5 * c) {
            act[m++] = j;
        }
    }
    *held = m;
    double worst = INFINITY;
    for (int sign = -1; sign <= 1 && m > 0; sign += 2) {
        double xp[PROJ_N], mm[PROJ_N * PROJ_N], lam[PROJ_N];
        for (int j = 0; j < PROJ_N; ++j) {
            xp[j] = x0[j] + (double)sign * sqrt(nis) * g[j];
        }
        for (int a = 0; a < m; ++a) {
            for (int b = 0; b < m; ++b) {
                mm[a * m + b] = p1[act[a] * PROJ_N + act[b]];
            }
            lam[a] = xp[act[a]] - x1[act[a]];
        }
        assert_true(chol(mm, m));
        chol_solve(mm, m, lam);
        double err = 0.0;
        for (int j = 0; j < PROJ_N; ++j) {
            double xc = xp[j];
            for (int a = 0; a < m; ++a) {
                xc -= p1[j * PROJ_N + act[a]] * lam[a];
            }
            err = fmax(err, fabs(xc - x1[j]) / sqrt(p1[j * PROJ_N + j]));
        }
        worst = fmin(worst, err);
    }
    return worst;
}

/* Worst |x0 + s (x+ - x0) - x1| / sigma over the shortened steps s = 1/2,
 * ..., 1/16 of the halving (the Joseph form with the gain s G makes
 * P0 - P1 = (2 s - s^2) Pzz G G^T), the better sign and s. */
static double halving_error(const double x0[PROJ_N], const double *p0, const double x1[PROJ_N], const double *p1,
                            double nis)
{
    int kmax = 0;
    double best_ratio = 0.0;
    for (int k = 0; k < PROJ_N; ++k) {
        const double ratio = (p0[k * PROJ_N + k] - p1[k * PROJ_N + k]) / p0[k * PROJ_N + k];
        if (ratio > best_ratio) {
            best_ratio = ratio;
            kmax = k;
        }
    }
    const double dk = p0[kmax * PROJ_N + kmax] - p1[kmax * PROJ_N + kmax];
    double worst = INFINITY;
    for (double st = 0.5; st > 0.05; st *= 0.5) {
        const double a = st * sqrt(nis) / sqrt(2.0 * st - st * st);
        for (int sign = -1; sign <= 1; sign += 2) {
            double err = 0.0;
            for (int j = 0; j < PROJ_N; ++j) {
                const double g = (p0[j * PROJ_N + kmax] - p1[j * PROJ_N + kmax]) / sqrt(dk);
                err = fmax(err, fabs(x0[j] + (double)sign * a * g - x1[j]) / sqrt(p1[j * PROJ_N + j]));
            }
            worst = fmin(worst, err);
        }
    }
    return worst;
}

/* One run of gen through a filter of cfg (model 18) that checks every
 * update the projection made: the held components at their bound exactly,
 * every other component where the projection with the posterior
 * covariance puts it (recomputed from the step's outputs), P positive
 * definite. Returns the number of projected steps; *bounds the
 * MAGCAL_REJ_BOUNDS rejections. */
static int run_projected(synth_t *gen, const magcal_config_t *cfg, int n, uint32_t *bounds, int *halved, outcome_t *o)
{
    static magcal_filter_t f;
    static double p0[PROJ_N * PROJ_N], p1[PROJ_N * PROJ_N];
    magcal_real_t cov[PROJ_N * PROJ_N];
    assert_int_equal(magcal_init(&f, cfg), MAGCAL_OK);
    memset(o, 0, sizeof(*o));
    *bounds = 0u;
    *halved = 0;
    int projected = 0;
    double worst = 0.0, worst_halved = 0.0;
    synth_sample_t s;
    for (int k = 0; k < n; ++k) {
        synth_next(gen, &s);
        magcal_sample_t m;
        synth_to_sample(&s, &m);
        magcal_estimate_t e0, e1;
        double x0[PROJ_N], x1[PROJ_N];
        assert_int_equal(magcal_get_estimate(&f, &e0), MAGCAL_OK);
        assert_int_equal(magcal_get_covariance(&f, cov, PROJ_N * PROJ_N), MAGCAL_OK);
        for (int i = 0; i < PROJ_N * PROJ_N; ++i) {
            p0[i] = (double)cov[i];
        }
        magcal_result_t r;
        const magcal_status_t st = magcal_step(&f, &m, &r);
        *bounds += (st == MAGCAL_REJ_BOUNDS);
        o->used += (st == MAGCAL_OK);
        o->flags_or |= r.flags;
        assert_int_equal(magcal_get_estimate(&f, &e1), MAGCAL_OK);
        assert_int_equal(magcal_get_covariance(&f, cov, PROJ_N * PROJ_N), MAGCAL_OK);
        for (int i = 0; i < PROJ_N * PROJ_N; ++i) {
            p1[i] = (double)cov[i];
        }
        state_of(&e0, x0);
        state_of(&e1, x1);
        for (int i = 0; i < 3; ++i) {
            assert_true(fabs(x1[i]) <= (double)cfg->max_bias_nT);
        }
        if (st != MAGCAL_OK || (r.flags & MAGCAL_FLAG_STEP_SHORTENED) == 0u) {
            continue;
        }
        int held = 0;
        const double err =
            projection_error(x0, p0, x1, p1, (double)r.nis, (double)cfg->max_bias_nT, (double)cfg->max_k_nT, &held);
        if (held == 0) {
            /* shortened by the halving, as without the projection */
            ++*halved;
            worst_halved = fmax(worst_halved, halving_error(x0, p0, x1, p1, (double)r.nis));
        } else {
            ++projected;
            worst = fmax(worst, err);
        }
        assert_true(chol(p1, PROJ_N));
    }
    print_message("  %d steps projected, %d halved; worst departure from the recomputed step %.2g, %.2g sigma\n",
                  projected, *halved, worst, worst_halved);
    /* float32 P (and its difference over one step) limits the recomputation */
    const double tol = (sizeof(magcal_real_t) == sizeof(double)) ? 1e-4 : 2e-2;
    assert_true(worst < tol);
    assert_true(worst_halved < tol);
    magcal_get_estimate(&f, &o->est);
    return projected;
}

/* The projection tests' filter: 18 states, |b_i| <= 6,000 nT, and the
 * self-checks that change P or the bias off (noise scale, reading test,
 * jump and drift tests): P changes only by the update (and the tiny
 * random walk). */
static void projection_config(magcal_config_t *cfg)
{
    config(cfg, MAGCAL_MODEL_18);
    cfg->max_bias_nT = (magcal_real_t)6000.0;
    cfg->noise_window = 0u;
    cfg->spike_threshold = (magcal_real_t)0.0;
    cfg->jump_window = 0u;
    cfg->drift_window = 0u;
}

/* Truth beyond the bias bound (b_x 9,000 nT, max_bias 6,000): every full
 * step that leaves the bound is projected onto it with the posterior
 * covariance (b_x held at 0.999 max_bias exactly, the other parameters at
 * their conditional step, checked against a recomputation from the step's
 * own outputs), P stays positive definite; the filter keeps using the
 * samples instead of refusing them (MAGCAL_REJ_BOUNDS) and ends held at
 * the bound on the side of the truth. */
static void test_bound_projection_holds_the_bias(void **state)
{
    (void)state;
    if (MAGCAL_MAX_STATES < PROJ_N) {
        skip();
    }
    synth_config_t sc;
    synth_t gen;
    synth_default_config(&sc, 23u, 1);
    sc.truth.bias_nT[0] = 9000.0;
    synth_init(&gen, &sc);
    magcal_config_t cfg;
    projection_config(&cfg);
    outcome_t o;
    uint32_t bounds = 0u;
    const int n = 2000;
    int halved = 0;
    const int projected = run_projected(&gen, &cfg, n, &bounds, &halved, &o);
    print_message("bias beyond the bound: %d projected, %u of %d refused by the bounds, final b_x %.1f nT\n", projected,
                  (unsigned)bounds, n, (double)o.est.bias_nT[0]);
    assert_true(projected >= 10);
    assert_true(bounds < (uint32_t)(n / 20));
    assert_true((double)o.est.bias_nT[0] > 0.98 * 6000.0 && (double)o.est.bias_nT[0] <= 6000.0);
}

/* Truth inside the bound but close to it (b_x 5,900 nT, max_bias 6,000)
 * from a cold start at 0: the first steps overshoot beyond the bound and
 * are projected onto it; the estimate then leaves the bound and ends at
 * the truth, every parameter within 3 sigma. */
static void test_bound_projection_then_truth(void **state)
{
    (void)state;
    if (MAGCAL_MAX_STATES < PROJ_N) {
        skip();
    }
    synth_config_t sc;
    synth_t gen;
    synth_default_config(&sc, 29u, 1);
    sc.truth.bias_nT[0] = 5900.0;
    synth_init(&gen, &sc);
    magcal_config_t cfg;
    projection_config(&cfg);
    cfg.init_bias_sigma_nT = (magcal_real_t)15000.0;
    outcome_t o;
    uint32_t bounds = 0u;
    const int n = 3000;
    int halved = 0;
    const int projected = run_projected(&gen, &cfg, n, &bounds, &halved, &o);
    double worst = 0.0;
    for (int i = 0; i < 3; ++i) {
        worst = fmax(worst, fabs((double)o.est.bias_nT[i] - sc.truth.bias_nT[i]) / (double)o.est.bias_sigma_nT[i]);
    }
    for (int i = 0; i < 6; ++i) {
        worst = fmax(worst, fabs((double)o.est.D[i] - sc.truth.D[i]) / (double)o.est.D_sigma[i]);
    }
    for (int i = 0; i < 3; ++i) {
        for (int j = 0; j < 3; ++j) {
            worst = fmax(worst, fabs((double)o.est.K_nT[i][j] - sc.truth.K_nT[i][j]) / (double)o.est.K_sigma_nT[i][j]);
        }
    }
    print_message("bias near the bound: %d projected, %u refused by the bounds, final b_x %.1f nT, worst z %.2f\n",
                  projected, (unsigned)bounds, (double)o.est.bias_nT[0], worst);
    assert_true(projected >= 1);
    assert_true(worst < 3.0);
}

/* The bias truth beyond its bound on the negative side (b_x -9,000 nT)
 * and the eigenvalue bound of I + D just above the truth's largest
 * (1.03): projected steps whose D leaves the
 * eigenvalue bounds fall back to the halving of the whole step (checked
 * against the recomputed x0 + s G nu, s = 1/2 ... 1/16), or are refused
 * (MAGCAL_REJ_BOUNDS); P stays positive definite. */
static void test_bound_projection_falls_back_to_halving(void **state)
{
    (void)state;
    if (MAGCAL_MAX_STATES < PROJ_N) {
        skip();
    }
    synth_config_t sc;
    synth_t gen;
    synth_default_config(&sc, 23u, 1);
    sc.truth.bias_nT[0] = -9000.0;
    synth_init(&gen, &sc);
    magcal_config_t cfg;
    projection_config(&cfg);
    cfg.eig_max = (magcal_real_t)EIG_MAX_TIGHT;
    outcome_t o;
    uint32_t bounds = 0u;
    int halved = 0;
    const int projected = run_projected(&gen, &cfg, 2000, &bounds, &halved, &o);
    print_message("tight eigenvalue bound: %d projected, %d halved, %u refused by the bounds\n", projected, halved,
                  (unsigned)bounds);
    assert_true(projected >= 1);
    assert_true(halved >= 1);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_clean_log_raises_nothing),
        cmocka_unit_test(test_bias_jump_is_followed),
        cmocka_unit_test(test_spikes_rejected),
        cmocka_unit_test(test_noise_scale_learnt),
        cmocka_unit_test(test_wrong_lag_reported_and_found),
        cmocka_unit_test(test_drift_followed),
        cmocka_unit_test(test_large_jump_moves_the_bias),
        cmocka_unit_test(test_cold_start_spike_rejected),
        cmocka_unit_test(test_step_pending_confirmed_or_dropped),
        cmocka_unit_test(test_first_reading_spike_found_late),
        cmocka_unit_test(test_step_moves_at_second_reading_and_undoes),
        cmocka_unit_test(test_bound_projection_holds_the_bias),
        cmocka_unit_test(test_bound_projection_then_truth),
        cmocka_unit_test(test_bound_projection_falls_back_to_halving),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
