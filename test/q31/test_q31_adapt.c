/* SPDX-License-Identifier: Apache-2.0 */
/* Self-checks of the fixed-point filter (docs/adaptive.md, "Fixed point"):
 * on generator scenarios with their fixed seeds (host_sim/scenarios), run
 * in memory, each asserted against the scenario's truth:
 *   bias_jump  every jump detected and 90 % of it followed within 120 s,
 *              the final bias within 3 sigma;
 *   spikes     the spikes rejected as MAGCAL_REJ_SPIKE, counted, and at
 *              most one parameter beyond 3 sigma at the end;
 *   pwm_lag1   run with the wrong lag (0): MAGCAL_FLAG_MODEL_MISMATCH and
 *              no convergence claimed; with the right lag (and on bdot):
 *              no mismatch and no jump detected, ever;
 *   drift_10d  shortened, 20 nT/h: the bias random walk raised, the bias
 *              within 3 sigma, the drift rate reported; with the adaptation
 *              off (drift_rw_max 1) the drift misfit, no convergence claimed;
 *   noise_x2.5 the filter told 100 nT, the data 250 nT: the noise scale
 *              learnt to 10 %, at most one parameter beyond 3 sigma, fewer
 *              than 0.5 % of the good samples rejected;
 *   pwm_lag1   with MAGCAL_Q31_LAG_AUTO: lag 1 chosen, converged, no
 *              mismatch (and on the lag-0 logs lag 0 kept);
 * and on the synthetic generator (test/support/synth.h): readings of
 * near-zero magnitude and runs of identical readings rejected with their
 * own status, the estimate unmoved; the new settings validated.
 * Every figure is printed. The q31 filter sees what a magnetometer gives:
 * counts of 10 nT (the scenarios' LSB), Q15 duties, |H| in nT Q8. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>

#include "hs_scenario.h"
#include "magcal/magcal_q31.h"
#include "synth.h"

#define LSB_NT 10.0
#define Q8 256.0
#define Q16 65536.0
#define Q30 1073741824.0
#define NMAX 18
#define FOLLOW_FRACTION 0.1  /* "followed": the bias error below 10 % of the jump */
#define FOLLOW_LIMIT_S 120.0 /* issue 12: 90 % of each jump within 120 s */
#define SIGMA_LIMIT 3.0
#define SPIKE_SHARE_MIN 0.9 /* of the spikes that reach the test (the first three readings cannot) */
#define MAX_JUMPS 8

typedef struct {
    magcal_q31_filter_t q;
    /* jumps of the scenario */
    int n_steps;
    double step_t[MAX_JUMPS];
    double step_size[MAX_JUMPS];
    double follow_s[MAX_JUMPS]; /* first time after the jump with the error below 10 %, -1: never */
    /* spikes */
    unsigned spikes, spikes_rejected, spike_status, other_spike_status;
    /* flags seen */
    uint32_t flags_or;
    unsigned jump_flags;
    unsigned good, good_rejected; /* samples without a spike, and those refused */
    double last_t;
    double bias_true[3];
} run_t;

static void load(const char *name, hs_scenario_t *sc)
{
    char path[1024], err[256];
    const char *root = getenv("MAGCAL_SOURCE_DIR");
    assert_non_null(root);
    snprintf(path, sizeof(path), "%s/host_sim/scenarios/%s.scn", root, name);
    hs_scenario_defaults(sc);
    assert_int_equal(hs_scenario_load_file(path, sc, err, sizeof(err)), 0);
    assert_true(fabs(sc->lsb_nT - LSB_NT) < 1e-9);
}

/* Defaults (what an untuned user gets), the scenario's sensor. */
static void config(const hs_scenario_t *sc, magcal_q31_config_t *qc, uint8_t lag)
{
    assert_int_equal(magcal_q31_config_default(qc, MAGCAL_MODEL_18), MAGCAL_OK);
    qc->duty_lag = lag;
    for (int i = 0; i < 3; ++i) {
        qc->sensor_noise_nT[i] = (uint32_t)lround(sc->noise_nT[i]);
    }
    qc->lsb_nT_q16 = (uint32_t)lround(LSB_NT * Q16);
    qc->sensor_range_counts = (uint32_t)lround(sc->range_nT / LSB_NT);
}

static int on_sample(const hs_sample_t *s, void *ctx)
{
    run_t *r = (run_t *)ctx;
    if (s->missing) {
        return 0;
    }
    magcal_q31_sample_t qs;
    memset(&qs, 0, sizeof(qs));
    qs.t_us = (int64_t)llround(s->t_s * 1e6);
    for (int i = 0; i < 3; ++i) {
        qs.b_counts[i] = (int32_t)lround(s->b_nT[i] / LSB_NT);
        qs.duty_q15[i] = (int32_t)lround(s->duty[i] * MAGCAL_Q31_DUTY_ONE);
    }
    qs.href_nT_q8 = (uint32_t)lround(s->href_nT * Q8);
    magcal_q31_result_t qr;
    const magcal_status_t st = magcal_q31_step(&r->q, &qs, &qr);
    r->flags_or |= qr.flags;
    if ((qr.flags & MAGCAL_FLAG_BIAS_JUMP) != 0u) {
        r->jump_flags++;
    }
    if (s->spike) {
        r->spikes++;
        r->spikes_rejected += (st != MAGCAL_OK);
        r->spike_status += (st == MAGCAL_REJ_SPIKE);
    } else {
        r->good++;
        r->good_rejected += (st != MAGCAL_OK);
        r->other_spike_status += (st == MAGCAL_REJ_SPIKE);
    }
    magcal_q31_estimate_t e;
    assert_int_equal(magcal_q31_get_estimate(&r->q, &e), MAGCAL_OK);
    for (int j = 0; j < r->n_steps; ++j) {
        if (s->t_s < r->step_t[j] || r->follow_s[j] >= 0.0 || (j + 1 < r->n_steps && s->t_s >= r->step_t[j + 1])) {
            continue;
        }
        double err2 = 0.0;
        for (int i = 0; i < 3; ++i) {
            const double d = e.bias_nT_q8[i] / Q8 - s->bias_nT[i];
            err2 += d * d;
        }
        if (sqrt(err2) <= FOLLOW_FRACTION * r->step_size[j]) {
            r->follow_s[j] = s->t_s - r->step_t[j];
        }
    }
    memcpy(r->bias_true, s->bias_nT, sizeof(r->bias_true));
    r->last_t = s->t_s;
    return 0;
}

static run_t *run_scenario(const hs_scenario_t *sc, const magcal_q31_config_t *qc, hs_truth_t *truth)
{
    char err[256];
    run_t *r = calloc(1, sizeof(*r));
    assert_non_null(r);
    assert_int_equal(magcal_q31_init(&r->q, qc), MAGCAL_OK);
    r->n_steps = sc->n_bias_steps < MAX_JUMPS ? sc->n_bias_steps : MAX_JUMPS;
    for (int j = 0; j < r->n_steps; ++j) {
        r->step_t[j] = sc->bias_step[j][0];
        r->step_size[j] = sqrt(sc->bias_step[j][1] * sc->bias_step[j][1] + sc->bias_step[j][2] * sc->bias_step[j][2] +
                               sc->bias_step[j][3] * sc->bias_step[j][3]);
        r->follow_s[j] = -1.0;
    }
    assert_int_equal(hs_scenario_run(sc, on_sample, r, truth, err, sizeof(err)), 0);
    return r;
}

/* Parameters beyond 3 sigma of the truth at the end (bias, D, K); the
 * worst z in *worst. */
static int beyond_3_sigma(const run_t *r, const hs_scenario_t *sc, double *worst)
{
    magcal_q31_estimate_t e;
    assert_int_equal(magcal_q31_get_estimate(&r->q, &e), MAGCAL_OK);
    double v[NMAX], sg[NMAX], tr[NMAX];
    int n = 0;
    for (int i = 0; i < 3; ++i, ++n) {
        v[n] = e.bias_nT_q8[i] / Q8;
        sg[n] = e.bias_sigma_nT_q8[i] / Q8;
        tr[n] = r->bias_true[i];
    }
    for (int i = 0; i < 6; ++i, ++n) {
        v[n] = e.D_q30[i] / Q30;
        sg[n] = e.D_sigma_q30[i] / Q30;
        tr[n] = sc->D[i];
    }
    for (int i = 0; i < 9; ++i, ++n) {
        v[n] = e.K_nT_q8[i / 3][i % 3] / Q8;
        sg[n] = e.K_sigma_nT_q8[i / 3][i % 3] / Q8;
        tr[n] = sc->K_nT[i / 3][i % 3];
    }
    int out = 0;
    *worst = 0.0;
    for (int i = 0; i < n; ++i) {
        const double z = fabs(v[i] - tr[i]) / sg[i];
        out += z > SIGMA_LIMIT;
        *worst = (z > *worst) ? z : *worst;
    }
    return out;
}

static void test_bias_jumps_followed(void **state)
{
    (void)state;
    hs_scenario_t sc;
    load("bias_jump", &sc);
    magcal_q31_config_t qc;
    config(&sc, &qc, (uint8_t)sc.lag);
    hs_truth_t truth;
    run_t *r = run_scenario(&sc, &qc, &truth);
    magcal_q31_adapt_info_t info;
    assert_int_equal(magcal_q31_get_adapt(&r->q, &info), MAGCAL_OK);
    magcal_q31_estimate_t e;
    assert_int_equal(magcal_q31_get_estimate(&r->q, &e), MAGCAL_OK);
    double worst = 0.0;
    const int out = beyond_3_sigma(r, &sc, &worst);
    double bias_z = 0.0;
    for (int i = 0; i < 3; ++i) {
        const double z = fabs(e.bias_nT_q8[i] / Q8 - r->bias_true[i]) / (e.bias_sigma_nT_q8[i] / Q8);
        bias_z = (z > bias_z) ? z : bias_z;
    }
    print_message("bias_jump (seed %llu): %u jumps detected (last at %.0f s, (%.0f, %.0f, %.0f) nT), %u flagged;"
                  " 90 %% followed after",
                  (unsigned long long)sc.seed, (unsigned)info.jumps, (double)info.last_jump_t_us * 1e-6,
                  info.last_jump_nT_q8[0] / Q8, info.last_jump_nT_q8[1] / Q8, info.last_jump_nT_q8[2] / Q8,
                  r->jump_flags);
    for (int j = 0; j < r->n_steps; ++j) {
        print_message(" %.0f", r->follow_s[j]);
    }
    print_message(" s; final bias z %.2f, %d of 18 beyond 3 sigma (worst %.2f), converged %u\n", bias_z, out, worst,
                  (unsigned)e.converged);
    assert_true(r->n_steps >= 4);
    assert_true(info.jumps >= (uint32_t)r->n_steps);
    assert_true((r->flags_or & MAGCAL_FLAG_BIAS_JUMP) != 0u);
    assert_true(info.last_jump_t_us >= (int64_t)llround(r->step_t[r->n_steps - 1] * 1e6));
    for (int j = 0; j < r->n_steps; ++j) {
        assert_true(r->follow_s[j] >= 0.0 && r->follow_s[j] <= FOLLOW_LIMIT_S);
    }
    assert_true(bias_z < SIGMA_LIMIT);
    assert_true(out <= 1);
    /* the jumps are followed, not taken for a misfit (the drift test
     * starts its window again after each) */
    assert_int_equal(r->flags_or & MAGCAL_FLAG_MODEL_MISMATCH, 0u);
    free(r);

    /* The same log without the jump test: the jumps are not followed in time
     * (what the test fixes). */
    qc.jump_window = 0u;
    r = run_scenario(&sc, &qc, &truth);
    print_message("bias_jump without the jump test: 90 %% followed after");
    int slow = 0;
    for (int j = 0; j < r->n_steps; ++j) {
        print_message(" %.0f", r->follow_s[j]);
        slow += (r->follow_s[j] < 0.0 || r->follow_s[j] > FOLLOW_LIMIT_S);
    }
    print_message(" s\n");
    assert_true(slow >= 1);
    free(r);
}

static void test_spikes_rejected(void **state)
{
    (void)state;
    hs_scenario_t sc;
    load("spikes", &sc);
    magcal_q31_config_t qc;
    config(&sc, &qc, (uint8_t)sc.lag);
    hs_truth_t truth;
    run_t *r = run_scenario(&sc, &qc, &truth);
    magcal_counters_t cnt;
    assert_int_equal(magcal_q31_get_counters(&r->q, &cnt), MAGCAL_OK);
    magcal_q31_adapt_info_t info;
    assert_int_equal(magcal_q31_get_adapt(&r->q, &info), MAGCAL_OK);
    double worst = 0.0;
    const int out = beyond_3_sigma(r, &sc, &worst);
    const unsigned counted = cnt.rejected[MAGCAL_REJ_B_NONFINITE - MAGCAL_REJ_SPIKE];
    print_message("spikes (seed %llu): %u spikes, %u rejected (%u as MAGCAL_REJ_SPIKE), %u good samples called spikes,"
                  " counter %u; %d of 18 beyond 3 sigma (worst %.2f); %u jumps\n",
                  (unsigned long long)sc.seed, r->spikes, r->spikes_rejected, r->spike_status, r->other_spike_status,
                  counted, out, worst, (unsigned)info.jumps);
    assert_true(r->spikes > 50u);
    assert_true((double)r->spike_status >= SPIKE_SHARE_MIN * (double)r->spikes);
    assert_int_equal(counted, r->spike_status + r->other_spike_status);
    assert_true(r->other_spike_status <= r->spikes / 10u);
    assert_true(out <= 1);
    free(r);
}

static void test_wrong_lag_is_a_misfit(void **state)
{
    (void)state;
    hs_scenario_t sc;
    load("pwm_lag1", &sc);
    assert_int_equal(sc.lag, 1);
    magcal_q31_config_t qc;
    config(&sc, &qc, 0u); /* the wrong lag */
    hs_truth_t truth;
    run_t *r = run_scenario(&sc, &qc, &truth);
    magcal_q31_adapt_info_t info;
    assert_int_equal(magcal_q31_get_adapt(&r->q, &info), MAGCAL_OK);
    magcal_q31_estimate_t e;
    assert_int_equal(magcal_q31_get_estimate(&r->q, &e), MAGCAL_OK);
    print_message("pwm_lag1 with lag 0: mismatch 0x%x, lag evidence %.1f, autocorr %.3f, mean NIS %.2f over %u,"
                  " converged %u\n",
                  (unsigned)info.mismatch, info.lag_evidence_q16 / Q16, info.autocorr_q16 / Q16,
                  info.mean_nis_q16 / Q16, (unsigned)info.fit_samples, (unsigned)e.converged);
    assert_true((r->flags_or & MAGCAL_FLAG_MODEL_MISMATCH) != 0u);
    assert_true((info.mismatch & MAGCAL_Q31_MISFIT_LAG) != 0u);
    assert_int_equal(e.converged, 0);
    free(r);
}

/* Largest |bias error| / sigma at the end. */
static double bias_z_of(const run_t *r)
{
    magcal_q31_estimate_t e;
    assert_int_equal(magcal_q31_get_estimate(&r->q, &e), MAGCAL_OK);
    double z = 0.0;
    for (int i = 0; i < 3; ++i) {
        const double zi = fabs(e.bias_nT_q8[i] / Q8 - r->bias_true[i]) / (e.bias_sigma_nT_q8[i] / Q8);
        z = (zi > z) ? zi : z;
    }
    return z;
}

#define DRIFT_NT_H 20.0
/* The float filter's test: 40 nT/h reported within 15. The rate of seed
 * 909 is within 8.1 nT/h; over seeds 1-6 the reported rates spread by up
 * to 13 nT/h around the truth (mean error of the x rate 0.0, of z +1.3 nT/h
 * with the innovation about |y(x)|; +3.3 and -0.4 about the sigma-point
 * mean before), so a tighter bound tests the seed, not the filter. */
#define DRIFT_RATE_TOL_NT_H 10.0

/* A bias drift far beyond the default random walk (20 nT/h on each axis):
 * the drift adaptation raises the random walk and the bias stays within 3
 * sigma, the drift rate is reported; with the adaptation off (drift_rw_max
 * 1) the drift test says so and convergence is not claimed. */
static void test_fast_drift_adapted(void **state)
{
    (void)state;
    char err[256];
    hs_scenario_t sc;
    load("drift_10d", &sc);
    assert_int_equal(hs_scenario_set_assign(&sc, "duration=20000", err, sizeof(err)), 0);
    assert_int_equal(hs_scenario_set_assign(&sc, "bias_drift=0,20,-20,20", err, sizeof(err)), 0);
    magcal_q31_config_t qc;
    config(&sc, &qc, (uint8_t)sc.lag);
    hs_truth_t truth;
    run_t *r = run_scenario(&sc, &qc, &truth);
    magcal_q31_adapt_info_t info;
    assert_int_equal(magcal_q31_get_adapt(&r->q, &info), MAGCAL_OK);
    magcal_q31_estimate_t e;
    assert_int_equal(magcal_q31_get_estimate(&r->q, &e), MAGCAL_OK);
    double z = bias_z_of(r);
    print_message(
        "drift 20 nT/h, 20,000 s: bias random walk %u (configured %u) 1e-6 nT/sqrt(s), drift rate (%.1f, %.1f,"
        " %.1f) nT/h, final bias z %.2f, mismatch 0x%x, %u jumps, converged %u\n",
        (unsigned)info.bias_rw_unT_sqrt_s, (unsigned)qc.bias_rw_unT_sqrt_s, info.bias_drift_nT_h_q8[0] / Q8,
        info.bias_drift_nT_h_q8[1] / Q8, info.bias_drift_nT_h_q8[2] / Q8, z, (unsigned)info.mismatch,
        (unsigned)info.jumps, (unsigned)e.converged);
    assert_true(info.bias_rw_unT_sqrt_s > 2u * qc.bias_rw_unT_sqrt_s);
    assert_true(z < SIGMA_LIMIT);
    const double sign[3] = {1.0, -1.0, 1.0};
    for (int i = 0; i < 3; ++i) {
        assert_true(fabs(info.bias_drift_nT_h_q8[i] / Q8 - sign[i] * DRIFT_NT_H) < DRIFT_RATE_TOL_NT_H);
    }
    assert_int_equal(info.mismatch & MAGCAL_Q31_MISFIT_DRIFT, 0u);
    assert_int_equal(e.converged, 1);
    free(r);

    /* the adaptation off: reported, not followed */
    qc.drift_rw_max = 1u;
    r = run_scenario(&sc, &qc, &truth);
    assert_int_equal(magcal_q31_get_adapt(&r->q, &info), MAGCAL_OK);
    assert_int_equal(magcal_q31_get_estimate(&r->q, &e), MAGCAL_OK);
    z = bias_z_of(r);
    print_message("the same with drift_rw_max 1: bias random walk %u, final bias z %.1f, mismatch 0x%x, converged %u\n",
                  (unsigned)info.bias_rw_unT_sqrt_s, z, (unsigned)info.mismatch, (unsigned)e.converged);
    assert_int_equal(info.bias_rw_unT_sqrt_s, qc.bias_rw_unT_sqrt_s);
    assert_true((info.mismatch & MAGCAL_Q31_MISFIT_DRIFT) != 0u);
    assert_int_equal(e.converged, 0);
    free(r);
}

#define NOISE_SCALE_TOL 0.10 /* learnt to 10 % (the float filter's test) */
#define GOOD_REJECTED_MAX 0.005

/* The true noise 2.5 times the configured one (noise_x2.5, told 100 nT):
 * the scale is learnt, the covariance follows, good samples pass. */
static void test_noise_learnt(void **state)
{
    (void)state;
    hs_scenario_t sc;
    load("noise_x2.5", &sc);
    assert_true(sc.noise_nominal_nT[0] > 0.0);
    const double truth_scale = sc.noise_nT[0] / sc.noise_nominal_nT[0];
    magcal_q31_config_t qc;
    config(&sc, &qc, (uint8_t)sc.lag);
    for (int i = 0; i < 3; ++i) {
        qc.sensor_noise_nT[i] = (uint32_t)lround(sc.noise_nominal_nT[i]);
    }
    qc.ref_sigma_nT = 0u; /* the generator's |H| is exact: the scale of R is that of the sensor noise */
    hs_truth_t truth;
    run_t *r = run_scenario(&sc, &qc, &truth);
    magcal_q31_adapt_info_t info;
    assert_int_equal(magcal_q31_get_adapt(&r->q, &info), MAGCAL_OK);
    magcal_q31_estimate_t e;
    assert_int_equal(magcal_q31_get_estimate(&r->q, &e), MAGCAL_OK);
    double worst = 0.0;
    const int out = beyond_3_sigma(r, &sc, &worst);
    const double scale = info.noise_scale_q16 / Q16;
    print_message(
        "noise_x2.5 (seed %llu, told %.0f nT, truth x%.2f): noise scale learnt %.3f (noise %.1f %.1f %.1f nT),"
        " %d of 18 beyond 3 sigma (worst %.2f), %u of %u good samples rejected, mean NIS %.2f, mismatch 0x%x,"
        " converged %u\n",
        (unsigned long long)sc.seed, sc.noise_nominal_nT[0], truth_scale, scale, info.noise_nT_q8[0] / Q8,
        info.noise_nT_q8[1] / Q8, info.noise_nT_q8[2] / Q8, out, worst, r->good_rejected, r->good,
        info.mean_nis_q16 / Q16, (unsigned)info.mismatch, (unsigned)e.converged);
    assert_true(fabs(scale / truth_scale - 1.0) < NOISE_SCALE_TOL);
    assert_true(out <= 1);
    assert_true((double)r->good_rejected < GOOD_REJECTED_MAX * (double)r->good);
    assert_int_equal(info.mismatch, 0u);
    assert_int_equal(e.converged, 1);
    free(r);

    /* without the learning the filter is overconfident and says so */
    qc.noise_window = 0u;
    r = run_scenario(&sc, &qc, &truth);
    assert_int_equal(magcal_q31_get_adapt(&r->q, &info), MAGCAL_OK);
    print_message("the same with noise_window 0: scale %.3f, mean NIS %.2f, mismatch 0x%x, %u good samples rejected\n",
                  info.noise_scale_q16 / Q16, info.mean_nis_q16 / Q16, (unsigned)info.mismatch, r->good_rejected);
    assert_int_equal(info.noise_scale_q16, 65536u);
    assert_true((info.mismatch & MAGCAL_Q31_MISFIT_NOISE) != 0u);
    free(r);
}

/* pwm_lag1 (lag 1) with MAGCAL_Q31_LAG_AUTO: the lag found, the flag
 * raised once, and then the estimate as with the right lag. */
static void test_lag_auto(void **state)
{
    (void)state;
    hs_scenario_t sc;
    load("pwm_lag1", &sc);
    assert_int_equal(sc.lag, 1);
    magcal_q31_config_t qc;
    config(&sc, &qc, (uint8_t)MAGCAL_Q31_LAG_AUTO);
    hs_truth_t truth;
    run_t *r = run_scenario(&sc, &qc, &truth);
    magcal_q31_adapt_info_t info;
    assert_int_equal(magcal_q31_get_adapt(&r->q, &info), MAGCAL_OK);
    magcal_q31_estimate_t e;
    assert_int_equal(magcal_q31_get_estimate(&r->q, &e), MAGCAL_OK);
    double worst = 0.0;
    const int out = beyond_3_sigma(r, &sc, &worst);
    print_message("pwm_lag1 with MAGCAL_Q31_LAG_AUTO: lag %u chosen after %u switch(es), evidence %.1f, mismatch 0x%x,"
                  " %d of 18 beyond 3 sigma (worst %.2f), converged %u\n",
                  (unsigned)info.lag, (unsigned)info.lag_switches, info.lag_evidence_q16 / Q16, (unsigned)info.mismatch,
                  out, worst, (unsigned)e.converged);
    assert_int_equal(info.lag, 1u);
    assert_int_equal(info.lag_switches, 1u);
    assert_true((r->flags_or & MAGCAL_FLAG_LAG_SWITCHED) != 0u);
    assert_int_equal(info.mismatch, 0u);
    assert_int_equal(e.converged, 1);
    assert_true(out <= 1);
    free(r);
}

/* Clean logs: no mismatch and no jump, ever. */
static void clean(const char *name)
{
    hs_scenario_t sc;
    load(name, &sc);
    magcal_q31_config_t qc;
    config(&sc, &qc, (uint8_t)sc.lag);
    hs_truth_t truth;
    run_t *r = run_scenario(&sc, &qc, &truth);
    magcal_q31_adapt_info_t info;
    assert_int_equal(magcal_q31_get_adapt(&r->q, &info), MAGCAL_OK);
    magcal_q31_estimate_t e;
    assert_int_equal(magcal_q31_get_estimate(&r->q, &e), MAGCAL_OK);
    magcal_counters_t cnt;
    assert_int_equal(magcal_q31_get_counters(&r->q, &cnt), MAGCAL_OK);
    double worst = 0.0;
    const int out = beyond_3_sigma(r, &sc, &worst);
    print_message("%s (clean): %u jumps, mismatch flag %s, lag evidence %.1f, autocorr %.3f, mean NIS %.2f over %u,"
                  " %u spike rejections of %u samples, converged %u, %d of 18 beyond 3 sigma (worst %.2f)\n",
                  name, (unsigned)info.jumps, (r->flags_or & MAGCAL_FLAG_MODEL_MISMATCH) ? "raised" : "never",
                  info.lag_evidence_q16 / Q16, info.autocorr_q16 / Q16, info.mean_nis_q16 / Q16,
                  (unsigned)info.fit_samples, (unsigned)cnt.rejected[MAGCAL_REJ_B_NONFINITE - MAGCAL_REJ_SPIKE],
                  (unsigned)cnt.samples, (unsigned)e.converged, out, worst);
    assert_int_equal(info.jumps, 0);
    assert_int_equal(r->flags_or & (MAGCAL_FLAG_MODEL_MISMATCH | MAGCAL_FLAG_BIAS_JUMP), 0);
    assert_int_equal(e.converged, 1);
    assert_true(info.fit_samples > 300u);
    assert_true(out <= 1);
    assert_int_equal(info.lag, (uint8_t)sc.lag);
    assert_int_equal(info.lag_switches, 0u);
    free(r);

    /* MAGCAL_Q31_LAG_AUTO keeps (or finds) the log's lag, without a misfit at the end */
    config(&sc, &qc, (uint8_t)MAGCAL_Q31_LAG_AUTO);
    r = run_scenario(&sc, &qc, &truth);
    assert_int_equal(magcal_q31_get_adapt(&r->q, &info), MAGCAL_OK);
    assert_int_equal(magcal_q31_get_estimate(&r->q, &e), MAGCAL_OK);
    print_message("%s with MAGCAL_Q31_LAG_AUTO: lag %u after %u switch(es), mismatch 0x%x, converged %u\n", name,
                  (unsigned)info.lag, (unsigned)info.lag_switches, (unsigned)info.mismatch, (unsigned)e.converged);
    assert_int_equal(info.lag, (uint8_t)sc.lag);
    assert_int_equal(info.mismatch, 0u);
    assert_int_equal(e.converged, 1);
    free(r);
}

static void test_clean_logs_raise_nothing(void **state)
{
    (void)state;
    clean("pwm_lag1");
    clean("bdot");
}

/* ------------------------------------------------------------------------
 * Input checks on the synthetic generator (1 nT counts)
 * ------------------------------------------------------------------------ */

static magcal_q31_filter_t g_filt;

static void to_q31(const synth_sample_t *in, magcal_q31_sample_t *out)
{
    out->t_us = in->t_us;
    for (int i = 0; i < 3; ++i) {
        out->b_counts[i] = (int32_t)lround(in->b_nT[i]);
        out->duty_q15[i] = (int32_t)lround(in->duty[i] * MAGCAL_Q31_DUTY_ONE);
    }
    out->href_nT_q8 = (uint32_t)lround(in->href_nT * Q8);
}

/* A converged model-18 filter on the generator; gen continues from there. */
static void converge(synth_t *gen, uint64_t seed)
{
    synth_config_t sc;
    synth_default_config(&sc, seed, 1);
    synth_init(gen, &sc);
    magcal_q31_config_t c;
    assert_int_equal(magcal_q31_config_default(&c, MAGCAL_MODEL_18), MAGCAL_OK);
    c.ref_sigma_nT = 1u; /* synth's |H| is exact */
    assert_int_equal(magcal_q31_init(&g_filt, &c), MAGCAL_OK);
    synth_sample_t in;
    magcal_q31_sample_t s;
    magcal_q31_result_t r;
    for (int k = 0; k < 4000; ++k) {
        synth_next(gen, &in);
        to_q31(&in, &s);
        (void)magcal_q31_step(&g_filt, &s, &r);
    }
    magcal_q31_estimate_t e;
    assert_int_equal(magcal_q31_get_estimate(&g_filt, &e), MAGCAL_OK);
    assert_int_equal(e.converged, 1);
}

static void test_near_zero_rejected(void **state)
{
    (void)state;
    synth_t gen;
    converge(&gen, 91u);
    magcal_q31_estimate_t e0, e1;
    assert_int_equal(magcal_q31_get_estimate(&g_filt, &e0), MAGCAL_OK);
    synth_sample_t in;
    magcal_q31_sample_t s;
    magcal_q31_result_t r;
    /* exactly zero (stuck at zero), then just below 1e-3 href_min (10 nT) on
     * one or more axes, with the real |H| and duties going on */
    const int32_t zeros[4][3] = {{0, 0, 0}, {9, 0, 0}, {0, -5, 7}, {-5, 5, -5}};
    for (int k = 0; k < 100; ++k) {
        synth_next(&gen, &in);
        to_q31(&in, &s);
        memcpy(s.b_counts, zeros[k % 4], sizeof(s.b_counts));
        assert_int_equal(magcal_q31_step(&g_filt, &s, &r), MAGCAL_REJ_B_NEAR_ZERO);
        assert_int_equal(r.flags & MAGCAL_FLAG_CAL_VALID, 0u);
    }
    assert_int_equal(magcal_q31_get_estimate(&g_filt, &e1), MAGCAL_OK);
    assert_memory_equal(e0.bias_nT_q8, e1.bias_nT_q8, sizeof(e1.bias_nT_q8));
    assert_memory_equal(e0.D_q30, e1.D_q30, sizeof(e1.D_q30));
    assert_memory_equal(e0.K_nT_q8, e1.K_nT_q8, sizeof(e1.K_nT_q8));
    magcal_counters_t cnt;
    assert_int_equal(magcal_q31_get_counters(&g_filt, &cnt), MAGCAL_OK);
    assert_int_equal(cnt.rejected[MAGCAL_REJ_B_NONFINITE - MAGCAL_REJ_B_NEAR_ZERO], 100u);
    /* 10 nT exactly is a field (the rule is "below") and the filter goes on */
    synth_next(&gen, &in);
    to_q31(&in, &s);
    assert_int_equal(magcal_q31_step(&g_filt, &s, &r), MAGCAL_OK);
}

static void test_stuck_rejected(void **state)
{
    (void)state;
    synth_t gen;
    converge(&gen, 92u);
    synth_sample_t in;
    magcal_q31_sample_t s;
    magcal_q31_result_t r;
    synth_next(&gen, &in);
    to_q31(&in, &s);
    const int32_t frozen[3] = {s.b_counts[0], s.b_counts[1], s.b_counts[2]};
    magcal_q31_config_t c = g_filt.cfg;
    unsigned stuck = 0u;
    magcal_q31_estimate_t e_start, e0, e1;
    assert_int_equal(magcal_q31_get_estimate(&g_filt, &e_start), MAGCAL_OK);
    for (int k = 0; k < 200; ++k) {
        if (k > 0) {
            synth_next(&gen, &in);
            to_q31(&in, &s);
        }
        memcpy(s.b_counts, frozen, sizeof(s.b_counts));
        const magcal_status_t st = magcal_q31_step(&g_filt, &s, &r);
        if (k + 1 < (int)c.stuck_run) {
            assert_true(st != MAGCAL_REJ_STUCK);
        } else {
            assert_int_equal(st, MAGCAL_REJ_STUCK);
            stuck++;
        }
        if (k + 1 == (int)c.stuck_run) {
            assert_int_equal(magcal_q31_get_estimate(&g_filt, &e0), MAGCAL_OK);
        }
    }
    assert_int_equal(magcal_q31_get_estimate(&g_filt, &e1), MAGCAL_OK);
    assert_memory_equal(e0.bias_nT_q8, e1.bias_nT_q8, sizeof(e1.bias_nT_q8));
    assert_memory_equal(e0.K_nT_q8, e1.K_nT_q8, sizeof(e1.K_nT_q8));
    magcal_counters_t cnt;
    assert_int_equal(magcal_q31_get_counters(&g_filt, &cnt), MAGCAL_OK);
    assert_int_equal(cnt.rejected[MAGCAL_REJ_B_NONFINITE - MAGCAL_REJ_STUCK], stuck);
    /* the first stuck_run - 1 readings were used or gated, and moved the
     * bias by less than a sigma */
    double moved = 0.0;
    for (int i = 0; i < 3; ++i) {
        const double z = fabs((double)(e1.bias_nT_q8[i] - e_start.bias_nT_q8[i])) / (double)e1.bias_sigma_nT_q8[i];
        moved = (z > moved) ? z : moved;
    }
    print_message("stuck: %u of 200 frozen readings rejected as MAGCAL_REJ_STUCK; bias moved %.2f sigma\n", stuck,
                  moved);
    assert_true(moved < 1.0);
    /* a new reading ends the run */
    synth_next(&gen, &in);
    to_q31(&in, &s);
    assert_int_equal(magcal_q31_step(&g_filt, &s, &r), MAGCAL_OK);

    /* 0 turns the check off */
    c.stuck_run = 0u;
    assert_int_equal(magcal_q31_init(&g_filt, &c), MAGCAL_OK);
    for (int k = 0; k < 50; ++k) {
        synth_next(&gen, &in);
        to_q31(&in, &s);
        memcpy(s.b_counts, frozen, sizeof(s.b_counts));
        assert_true(magcal_q31_step(&g_filt, &s, &r) != MAGCAL_REJ_STUCK);
    }
}

static void test_settings_validated(void **state)
{
    (void)state;
    magcal_q31_config_t c;
    assert_int_equal(magcal_q31_config_default(&c, MAGCAL_MODEL_18), MAGCAL_OK);
    assert_int_equal(c.spike_threshold_q16, 5u << 16);
    assert_int_equal(c.stuck_run, 10u);
    assert_int_equal(c.jump_window, 30u);
    assert_int_equal(c.jump_threshold_q16, 40u << 16);
    assert_int_equal(c.fit_window, 500u);
    assert_int_equal(c.fit_autocorr_q16, 32768u);
    assert_int_equal(c.fit_nis_q16, 3u << 16);
    assert_int_equal(c.fit_lag_llr_q16, 25u << 16);
    assert_int_equal(c.noise_window, 300u);
    assert_int_equal(c.noise_scale_min_q16, 32768u);
    assert_int_equal(c.noise_scale_max_q16, 10u << 16);
    assert_int_equal(c.drift_window, 1800u);
    assert_int_equal(c.drift_rw_max, 100u);
    struct {
        uint32_t *field;
        uint32_t value;
        magcal_status_t want;
    } cases[] = {
        {&c.spike_threshold_q16, (2u << 16) - 1u, MAGCAL_ERR_CFG_ADAPT_SPIKE},
        {&c.spike_threshold_q16, (16u << 16) + 1u, MAGCAL_ERR_CFG_ADAPT_SPIKE},
        {&c.spike_threshold_q16, 0u, MAGCAL_OK},
        {&c.stuck_run, 1u, MAGCAL_ERR_CFG_ADAPT_SPIKE},
        {&c.stuck_run, 100001u, MAGCAL_ERR_CFG_ADAPT_SPIKE},
        {&c.stuck_run, 2u, MAGCAL_OK},
        {&c.jump_window, 3u, MAGCAL_ERR_CFG_ADAPT_JUMP},
        {&c.jump_window, 257u, MAGCAL_ERR_CFG_ADAPT_JUMP},
        {&c.jump_window, 256u, MAGCAL_OK},
        {&c.jump_threshold_q16, 65535u, MAGCAL_ERR_CFG_ADAPT_JUMP},
        {&c.jump_threshold_q16, (10000u << 16) + 1u, MAGCAL_ERR_CFG_ADAPT_JUMP},
        {&c.fit_window, 0u, MAGCAL_ERR_CFG_ADAPT_FIT},
        {&c.fit_window, 100001u, MAGCAL_ERR_CFG_ADAPT_FIT},
        {&c.fit_autocorr_q16, 0u, MAGCAL_ERR_CFG_ADAPT_FIT},
        {&c.fit_autocorr_q16, 65537u, MAGCAL_ERR_CFG_ADAPT_FIT},
        {&c.fit_nis_q16, 65536u, MAGCAL_ERR_CFG_ADAPT_FIT},
        {&c.fit_nis_q16, 9u << 16, MAGCAL_ERR_CFG_ADAPT_FIT},
        {&c.fit_nis_q16, 0u, MAGCAL_OK},
        {&c.fit_lag_llr_q16, 65535u, MAGCAL_ERR_CFG_ADAPT_FIT},
        {&c.fit_lag_llr_q16, (10000u << 16) + 1u, MAGCAL_ERR_CFG_ADAPT_FIT},
        {&c.noise_window, 100001u, MAGCAL_ERR_CFG_ADAPT_NOISE},
        {&c.noise_window, 0u, MAGCAL_OK},
        {&c.noise_scale_min_q16, 0u, MAGCAL_ERR_CFG_ADAPT_NOISE},
        {&c.noise_scale_min_q16, 65537u, MAGCAL_ERR_CFG_ADAPT_NOISE},
        {&c.noise_scale_min_q16, 65536u, MAGCAL_OK},
        {&c.noise_scale_max_q16, 65535u, MAGCAL_ERR_CFG_ADAPT_NOISE},
        {&c.noise_scale_max_q16, (100u << 16) + 1u, MAGCAL_ERR_CFG_ADAPT_NOISE},
        {&c.noise_scale_max_q16, 65536u, MAGCAL_OK},
        {&c.drift_window, 15u, MAGCAL_ERR_CFG_ADAPT_DRIFT},
        {&c.drift_window, 65537u, MAGCAL_ERR_CFG_ADAPT_DRIFT},
        {&c.drift_window, 0u, MAGCAL_OK},
        {&c.drift_rw_max, 0u, MAGCAL_ERR_CFG_ADAPT_DRIFT},
        {&c.drift_rw_max, 10001u, MAGCAL_ERR_CFG_ADAPT_DRIFT},
        {&c.drift_rw_max, 1u, MAGCAL_OK},
    };
    for (size_t i = 0; i < sizeof(cases) / sizeof(cases[0]); ++i) {
        const uint32_t keep = *cases[i].field;
        *cases[i].field = cases[i].value;
        assert_int_equal(magcal_q31_init(&g_filt, &c), cases[i].want);
        *cases[i].field = keep;
    }
    magcal_q31_adapt_info_t info;
    assert_int_equal(magcal_q31_get_adapt(NULL, &info), MAGCAL_ERR_NULL);
    assert_int_equal(magcal_q31_init(&g_filt, &c), MAGCAL_OK);
    assert_int_equal(magcal_q31_get_adapt(&g_filt, NULL), MAGCAL_ERR_NULL);
    assert_int_equal(magcal_q31_get_adapt(&g_filt, &info), MAGCAL_OK);
    assert_int_equal(info.jumps, 0u);
    assert_int_equal(info.mismatch, 0u);
    assert_int_equal(info.noise_scale_q16, 65536u);
    assert_int_equal(info.bias_rw_unT_sqrt_s, c.bias_rw_unT_sqrt_s);
    assert_int_equal(info.lag, 0u);
    /* the lag: 0, 1 or MAGCAL_Q31_LAG_AUTO */
    c.duty_lag = (uint8_t)MAGCAL_Q31_LAG_AUTO;
    assert_int_equal(magcal_q31_init(&g_filt, &c), MAGCAL_OK);
    c.duty_lag = 3u;
    assert_int_equal(magcal_q31_init(&g_filt, &c), MAGCAL_ERR_CFG_LAG);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_settings_validated), cmocka_unit_test(test_near_zero_rejected),
        cmocka_unit_test(test_stuck_rejected),     cmocka_unit_test(test_bias_jumps_followed),
        cmocka_unit_test(test_spikes_rejected),    cmocka_unit_test(test_wrong_lag_is_a_misfit),
        cmocka_unit_test(test_fast_drift_adapted), cmocka_unit_test(test_clean_logs_raise_nothing),
        cmocka_unit_test(test_noise_learnt),       cmocka_unit_test(test_lag_auto),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
