/* SPDX-License-Identifier: Apache-2.0 */
/* Fault-injection campaign over every public function of the fixed-point
 * filter (magcal_q31.h; issue 13), as fault_campaign.c does for the float
 * filter: one random single-bit flip in a converged filter object (or in
 * a saved buffer), then each accessor on its own copy of the flipped
 * object, beside the same call on an untouched copy. Each outcome is
 *   detected  - the call (or a recovery flag) reported the upset,
 *   harmless  - status OK and every answer within the noise floor,
 *   silent    - status OK and an answer beyond the noise floor
 * where "answer" is what the call returns plus the estimate the object
 * holds afterwards (magcal_q31_get_estimate, with its converged flag), and
 * the noise floor is the configured sensor noise (100 nT one sigma). The
 * program prints the counts per accessor and exits 1 on any silent one.
 *
 *   fault_campaign_q31 [flips [seed]]   (default: the CI-sized run)
 *
 * Counters (magcal_q31_get_counters) and the self-check report
 * (magcal_q31_get_adapt) are bookkeeping: their changes are printed apart
 * and not counted as silent. */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "magcal/magcal_q31.h"
#include "synth.h"

#define CI_FLIPS 12000L
#define WARMUP 3000
#define STRICT_NT 1.0
#define SAVE_MAX 4096u
#define Q8 256.0
#define Q30 1073741824.0
#define LSB_NT 1.0 /* the default lsb_nT_q16: 1 nT per count */

enum {
    A_STEP,
    A_APPLY,
    A_GET_ESTIMATE,
    A_GET_COUNTERS,
    A_GET_ADAPT,
    A_SAVE,
    A_RESTORE,
    A_CHECK,
    A_RESET,
    A_RECOVER_CONFIG,
    A_RESTORE_FLIPPED_BUFFER,
    A_COUNT
};
static const char *const names[A_COUNT] = {
    "step",  "apply", "get_estimate",   "get_counters",           "get_adapt", "save", "restore",
    "check", "reset", "recover_config", "restore(flipped buffer)"};

static magcal_q31_config_t cfg;
static magcal_q31_filter_t base, clean, faulty, spare;
static magcal_q31_sample_t next_sample;
static uint8_t good_buf[SAVE_MAX];
static uint32_t good_len;
static const int32_t probe_b[3] = {21000, -17000, 30000};
static const int32_t probe_u[3] = {16384, -8192, 24576};

static long counts[A_COUNT][3]; /* detected, harmless, silent */
static long counter_changes, adapt_changes, lost_samples, strict[A_COUNT];
static double noise_floor_nT;
static double worst_silent[A_COUNT];

static double ivec_diff(const int32_t *a, const int32_t *b, int n, double scale)
{
    double w = 0.0;
    for (int i = 0; i < n; ++i) {
        w = fmax(w, fabs((double)a[i] - (double)b[i]) * scale);
    }
    return w;
}

/* Largest difference of two estimates in nT (D times the field norm),
 * infinite if the converged flags differ. */
static double estimate_diff(const magcal_q31_estimate_t *a, const magcal_q31_estimate_t *b)
{
    if (a->converged != b->converged) {
        return HUGE_VAL;
    }
    double w = ivec_diff(a->bias_nT_q8, b->bias_nT_q8, 3, 1.0 / Q8);
    w = fmax(w, ivec_diff(a->K_nT_q8[0], b->K_nT_q8[0], 9, 1.0 / Q8));
    w = fmax(w, ivec_diff(a->D_q30, b->D_q30, 6, (double)cfg.field_norm_nT / Q30));
    w = fmax(w, ivec_diff(a->bias_sigma_nT_q8, b->bias_sigma_nT_q8, 3, 1.0 / Q8));
    return w;
}

/* The estimate the object holds: 0 nT if the clean one refuses too. */
static double held_diff(int *detected)
{
    magcal_q31_estimate_t ec, ef;
    const magcal_status_t sc = magcal_q31_get_estimate(&clean, &ec);
    const magcal_status_t sf = magcal_q31_get_estimate(&faulty, &ef);
    if (sf != MAGCAL_OK) {
        *detected = 1;
        return 0.0;
    }
    return (sc == MAGCAL_OK) ? estimate_diff(&ec, &ef) : 0.0;
}

/* Run accessor a on clean and faulty; return the largest answer difference
 * (nT) with *detected set if the faulty call reported the upset. */
static double run(int a, int *detected)
{
    double d = 0.0;
    *detected = 0;
    switch (a) {
    case A_STEP: {
        magcal_q31_result_t rc, rf;
        const magcal_status_t sc = magcal_q31_step(&clean, &next_sample, &rc);
        const magcal_status_t sf = magcal_q31_step(&faulty, &next_sample, &rf);
        if ((rf.flags & MAGCAL_FLAG_SEU_RECOVERED) != 0u || sf == MAGCAL_ERR_CORRUPT_CONFIG) {
            *detected = 1;
        } else if (sc != sf) {
            /* silent only if the upset filter claims an update the clean one refused */
            d = (sf == MAGCAL_OK) ? HUGE_VAL : 0.0;
            lost_samples += (sf != MAGCAL_OK);
        } else if ((rc.flags & MAGCAL_FLAG_CAL_VALID) != 0u) {
            d = ivec_diff(rc.b_cal_nT_q8, rf.b_cal_nT_q8, 3, 1.0 / Q8);
        }
        break;
    }
    case A_APPLY: {
        int32_t yc[3], yf[3];
        (void)magcal_q31_apply(&clean, probe_b, probe_u, yc);
        if (magcal_q31_apply(&faulty, probe_b, probe_u, yf) != MAGCAL_OK) {
            *detected = 1;
        } else {
            d = ivec_diff(yc, yf, 3, 1.0 / Q8);
        }
        break;
    }
    case A_GET_ESTIMATE: break; /* held_diff below is this call */
    case A_GET_COUNTERS: {
        magcal_counters_t kc, kf;
        (void)magcal_q31_get_counters(&clean, &kc);
        if (magcal_q31_get_counters(&faulty, &kf) != MAGCAL_OK) {
            *detected = 1;
        } else if (memcmp(&kc, &kf, sizeof(kc)) != 0) {
            ++counter_changes;
        }
        break;
    }
    case A_GET_ADAPT: {
        magcal_q31_adapt_info_t ic, inf;
        memset(&ic, 0, sizeof(ic));
        memset(&inf, 0, sizeof(inf));
        (void)magcal_q31_get_adapt(&clean, &ic);
        if (magcal_q31_get_adapt(&faulty, &inf) != MAGCAL_OK) {
            *detected = 1;
        } else if (memcmp(&ic, &inf, sizeof(ic)) != 0) {
            ++adapt_changes;
        }
        break;
    }
    case A_SAVE: {
        /* The answer of a save is what a restore after the reboot gives. */
        static uint8_t bc[SAVE_MAX], bf[SAVE_MAX];
        uint32_t wc = 0u, wf = 0u;
        (void)magcal_q31_save(&clean, bc, SAVE_MAX, &wc);
        if (magcal_q31_save(&faulty, bf, SAVE_MAX, &wf) != MAGCAL_OK) {
            *detected = 1;
            break;
        }
        if (magcal_q31_init(&spare, &cfg) != MAGCAL_OK || magcal_q31_restore(&spare, bf, wf) != MAGCAL_OK) {
            *detected = 1;
            break;
        }
        magcal_q31_estimate_t ec, ef;
        (void)magcal_q31_get_estimate(&clean, &ec);
        (void)magcal_q31_get_estimate(&spare, &ef);
        ef.converged = ec.converged; /* a restored filter recounts its samples */
        d = estimate_diff(&ec, &ef);
        break;
    }
    case A_RESTORE: {
        const magcal_status_t sc = magcal_q31_restore(&clean, good_buf, good_len);
        const magcal_status_t sf = magcal_q31_restore(&faulty, good_buf, good_len);
        if (sf != MAGCAL_OK) {
            *detected = 1;
        } else if (sc != MAGCAL_OK) {
            d = HUGE_VAL;
        }
        break;
    }
    case A_CHECK: {
        uint8_t rec = 0u;
        (void)magcal_q31_check(&clean, NULL);
        if (magcal_q31_check(&faulty, &rec) != MAGCAL_OK || rec != 0u) {
            *detected = 1;
        }
        break;
    }
    case A_RESET:
        (void)magcal_q31_reset(&clean);
        if (magcal_q31_reset(&faulty) != MAGCAL_OK) {
            *detected = 1;
        }
        break;
    case A_RECOVER_CONFIG:
        (void)magcal_q31_recover_config(&clean, &cfg);
        if (magcal_q31_recover_config(&faulty, &cfg) != MAGCAL_OK) {
            *detected = 1;
        }
        break;
    default: break;
    }
    if (*detected) {
        return 0.0;
    }
    int held_detected = 0;
    const double h = held_diff(&held_detected);
    if (held_detected) {
        *detected = 1;
        return 0.0;
    }
    return fmax(d, h);
}

static uint64_t rng_next(uint64_t *s)
{
    *s ^= *s << 13;
    *s ^= *s >> 7;
    *s ^= *s << 17;
    return *s;
}

static int32_t to_i32(double v)
{
    return (int32_t)lround(v);
}

static void to_q31_sample(const synth_sample_t *s, magcal_q31_sample_t *m)
{
    memset(m, 0, sizeof(*m));
    m->t_us = s->t_us;
    for (int i = 0; i < 3; ++i) {
        m->b_counts[i] = to_i32(s->b_nT[i] / LSB_NT);
        m->duty_q15[i] = to_i32(s->duty[i] * (double)MAGCAL_Q31_DUTY_ONE);
    }
    m->href_nT_q8 = (uint32_t)lround(s->href_nT * Q8);
}

int main(int argc, char **argv)
{
    const long flips = (argc > 1) ? strtol(argv[1], NULL, 10) : CI_FLIPS;
    uint64_t rng = (argc > 2) ? strtoull(argv[2], NULL, 10) : 0x5eedu;
    const magcal_model_t model = MAGCAL_MODEL_18;
    synth_config_t sc;
    synth_t gen;
    synth_default_config(&sc, 31u, 1);
    synth_init(&gen, &sc);
    if (magcal_q31_config_default(&cfg, model) != MAGCAL_OK) {
        return 2;
    }
    cfg.ref_sigma_nT = 0u;
    noise_floor_nT = (double)cfg.sensor_noise_nT[0];
    if (magcal_q31_init(&base, &cfg) != MAGCAL_OK) {
        return 2;
    }
    for (int k = 0; k <= WARMUP; ++k) {
        synth_sample_t s;
        synth_next(&gen, &s);
        magcal_q31_sample_t m;
        to_q31_sample(&s, &m);
        if (k < WARMUP) {
            (void)magcal_q31_step(&base, &m, NULL);
        } else {
            next_sample = m;
        }
    }
    magcal_q31_estimate_t e;
    if (magcal_q31_get_estimate(&base, &e) != MAGCAL_OK || !e.converged) {
        fprintf(stderr, "the base filter did not converge\n");
        return 2;
    }
    if (magcal_q31_save(&base, good_buf, SAVE_MAX, &good_len) != MAGCAL_OK) {
        return 2;
    }

    for (long t = 0; t < flips; ++t) {
        const uint64_t r = rng_next(&rng);
        const size_t byte = (size_t)((r >> 3) % sizeof(base));
        const unsigned bit = (unsigned)(r & 7u);
        for (int a = 0; a < A_COUNT; ++a) {
            memcpy(&clean, &base, sizeof(base));
            memcpy(&faulty, &base, sizeof(base));
            int det = 0;
            double d;
            size_t where = byte;
            if (a == A_RESTORE_FLIPPED_BUFFER) {
                static uint8_t b[SAVE_MAX];
                memcpy(b, good_buf, good_len);
                where = (size_t)((r >> 3) % good_len);
                b[where] ^= (uint8_t)(1u << bit);
                (void)magcal_q31_restore(&clean, good_buf, good_len);
                if (magcal_q31_restore(&faulty, b, good_len) != MAGCAL_OK) {
                    det = 1;
                    d = 0.0;
                } else {
                    d = held_diff(&det);
                }
            } else {
                ((unsigned char *)&faulty)[byte] ^= (unsigned char)(1u << bit);
                d = run(a, &det);
            }
            if (det) {
                counts[a][0]++;
            } else if (!(d <= noise_floor_nT)) {
                counts[a][2]++;
                worst_silent[a] = fmax(worst_silent[a], d);
                if (counts[a][2] <= 3) {
                    printf("silent: %s after a flip of byte %zu bit %u (flip %ld, seed run): %.4g nT\n", names[a],
                           where, bit, t, d);
                }
            } else {
                counts[a][1]++;
                strict[a] += (d > STRICT_NT);
            }
        }
    }
    long silent = 0, calls = 0;
    printf("fault campaign (q31, model %d, %zu-byte object, %u-byte buffer): %ld flips, noise floor %.1f nT\n",
           (int)model, sizeof(base), (unsigned)good_len, flips, noise_floor_nT);
    printf("%-24s %10s %10s %10s %12s %14s\n", "accessor", "detected", "harmless", "silent", "worst (nT)",
           "harmless >1nT");
    for (int a = 0; a < A_COUNT; ++a) {
        printf("%-24s %10ld %10ld %10ld %12.4g %14ld\n", names[a], counts[a][0], counts[a][1], counts[a][2],
               worst_silent[a], strict[a]);
        silent += counts[a][2];
        calls += counts[a][0] + counts[a][1] + counts[a][2];
    }
    printf("total: %ld calls after a flip, %ld silent corruptions; counters changed (not protected): %ld; "
           "self-check report changed (not protected): %ld; steps refusing a sample the clean filter used: %ld\n",
           calls, silent, counter_changes, adapt_changes, lost_samples);
    return (silent == 0) ? 0 : 1;
}
