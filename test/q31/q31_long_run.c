/* SPDX-License-Identifier: Apache-2.0 */
/* q31_long_run SCENARIO.scn [key=value ...]: runs the fixed-point filter
 * with its default self-checks and adaptation over a generator scenario
 * (the --set overrides of host_sim generate apply) and prints what the
 * checks raised: the bias jumps detected (with their times), the samples
 * flagged MAGCAL_FLAG_MODEL_MISMATCH, the spike rejections, the false-alarm
 * rate of the jump test when the scenario has no jump, and what the
 * adaptation learnt (noise scale, bias random walk, drift rate, lag). A
 * measuring
 * program, not a test (the clean 10-day log takes minutes):
 *   q31_long_run host_sim/scenarios/drift_10d.scn bias_drift=0,0,0,0
 * docs/adaptive.md gives the figures. */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "hs_scenario.h"
#include "magcal/magcal_q31.h"

#define LSB_NT 10.0
#define Q8 256.0
#define MAX_PRINTED 20u

typedef struct {
    magcal_q31_filter_t q;
    unsigned long samples, mismatch, spikes, jump_flags, printed;
    int last_converged;
} run_t;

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
    r->samples++;
    r->spikes += (st == MAGCAL_REJ_SPIKE);
    r->mismatch += ((qr.flags & MAGCAL_FLAG_MODEL_MISMATCH) != 0u);
    if ((qr.flags & MAGCAL_FLAG_BIAS_JUMP) != 0u) {
        r->jump_flags++;
        if (r->printed++ < MAX_PRINTED) {
            magcal_q31_adapt_info_t info;
            (void)magcal_q31_get_adapt(&r->q, &info);
            printf("  jump at %.0f s: (%.0f, %.0f, %.0f) nT\n", s->t_s, info.last_jump_nT_q8[0] / Q8,
                   info.last_jump_nT_q8[1] / Q8, info.last_jump_nT_q8[2] / Q8);
        }
    }
    r->last_converged = (qr.flags & MAGCAL_FLAG_CONVERGED) != 0u;
    return 0;
}

int main(int argc, char **argv)
{
    static run_t r;
    char err[256];
    hs_scenario_t sc;
    if (argc < 2) {
        fprintf(stderr, "usage: q31_long_run SCENARIO.scn [key=value ...]\n");
        return 2;
    }
    hs_scenario_defaults(&sc);
    if (hs_scenario_load_file(argv[1], &sc, err, sizeof(err)) != 0) {
        fprintf(stderr, "%s\n", err);
        return 2;
    }
    for (int i = 2; i < argc; ++i) {
        if (hs_scenario_set_assign(&sc, argv[i], err, sizeof(err)) != 0) {
            fprintf(stderr, "%s\n", err);
            return 2;
        }
    }
    if (fabs(sc.lsb_nT - LSB_NT) > 1e-9) {
        fprintf(stderr, "the scenario's lsb must be 10 nT\n");
        return 2;
    }
    magcal_q31_config_t qc;
    (void)magcal_q31_config_default(&qc, MAGCAL_MODEL_18);
    qc.duty_lag = (uint8_t)sc.lag;
    for (int i = 0; i < 3; ++i) {
        qc.sensor_noise_nT[i] = (uint32_t)lround(sc.noise_nT[i]);
    }
    qc.lsb_nT_q16 = (uint32_t)lround(LSB_NT * 65536.0);
    qc.sensor_range_counts = (uint32_t)lround(sc.range_nT / LSB_NT);
    if (magcal_q31_init(&r.q, &qc) != MAGCAL_OK) {
        fprintf(stderr, "init refused\n");
        return 2;
    }
    hs_truth_t truth;
    if (hs_scenario_run(&sc, on_sample, &r, &truth, err, sizeof(err)) != 0) {
        fprintf(stderr, "%s\n", err);
        return 2;
    }
    magcal_q31_adapt_info_t info;
    (void)magcal_q31_get_adapt(&r.q, &info);
    magcal_q31_estimate_t e;
    (void)magcal_q31_get_estimate(&r.q, &e);
    printf("final bias error (sigmas):");
    for (int i = 0; i < 3; ++i) {
        printf(" %.2f", (e.bias_nT_q8[i] / Q8 - truth.bias_final_nT[i]) / (e.bias_sigma_nT_q8[i] / Q8));
    }
    printf("\n");
    printf("%s (seed %llu): %lu samples, %u jumps detected (%.2g per sample), %lu samples flagged MODEL_MISMATCH,"
           " %lu spike rejections, converged at the end: %s, lag evidence %.1f, autocorr %.3f, mean NIS %.2f\n",
           sc.name, (unsigned long long)sc.seed, r.samples, (unsigned)info.jumps,
           (double)info.jumps / (double)(r.samples ? r.samples : 1u), r.mismatch, r.spikes,
           r.last_converged ? "yes" : "no", info.lag_evidence_q16 / 65536.0, info.autocorr_q16 / 65536.0,
           info.mean_nis_q16 / 65536.0);
    printf("adaptation: noise scale %.3f, bias random walk %.4f nT/sqrt(s) (configured %.4f), bias drift (%.2f, %.2f,"
           " %.2f) nT/h, lag %u after %u switch(es)\n",
           info.noise_scale_q16 / 65536.0, info.bias_rw_unT_sqrt_s * 1e-6, qc.bias_rw_unT_sqrt_s * 1e-6,
           info.bias_drift_nT_h_q8[0] / Q8, info.bias_drift_nT_h_q8[1] / Q8, info.bias_drift_nT_h_q8[2] / Q8,
           (unsigned)info.lag, (unsigned)info.lag_switches);
    return 0;
}
