/* SPDX-License-Identifier: Apache-2.0 */
/* Fault-injection campaign over every public function of the float filter
 * (issue 13): one random single-bit flip in a converged filter object (or
 * in a saved buffer), then each accessor on its own copy of the flipped
 * object, beside the same call on an untouched copy. Each outcome is
 *   detected  - the call (or a recovery flag) reported the upset,
 *   harmless  - status OK and every answer within the noise floor,
 *   silent    - status OK and an answer beyond the noise floor
 * where "answer" is what the call returns plus the estimate the object
 * holds afterwards (magcal_get_estimate, with its converged flag), and the
 * noise floor is the configured sensor noise (100 nT one sigma). The
 * program prints the counts per accessor and exits 1 on any silent one.
 *
 *   fault_campaign_<flavour> [flips [seed]]   (default: the CI-sized run)
 *
 * Counters (magcal_get_counters) are bookkeeping, not protected by a
 * checksum: their changes are printed apart and not counted as silent. */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "magcal/magcal.h"
#include "synth.h"

#define CI_FLIPS 12000L
#define WARMUP 3000
/* The noise floor is the configured sensor noise (one sigma, 100 nT by
 * default); differences above STRICT_NT are counted too and printed. */
#define STRICT_NT 1.0
#define SAVE_MAX 4096u

enum {
    A_STEP,
    A_APPLY,
    A_GET_ESTIMATE,
    A_GET_COVARIANCE,
    A_GET_COUNTERS,
    A_SAVE,
    A_RESTORE,
    A_LOAD,
    A_LOAD_COVARIANCE,
    A_CHECK,
    A_RESET,
    A_RECOVER_CONFIG,
    A_RESTORE_FLIPPED_BUFFER,
    A_COUNT
};
static const char *const names[A_COUNT] = {"step",  "apply", "get_estimate", "get_covariance", "get_counters",
                                           "save",  "restore", "load",       "load_covariance", "check",
                                           "reset", "recover_config", "restore(flipped buffer)"};

static magcal_config_t cfg;
static magcal_filter_t base, clean, faulty, spare;
static magcal_sample_t next_sample;
static magcal_calibration_t load_cal;
static magcal_real_t load_cov[MAGCAL_MAX_STATES * MAGCAL_MAX_STATES];
static uint8_t good_buf[SAVE_MAX];
static uint32_t good_len;
static const magcal_real_t probe_b[3] = {(magcal_real_t)21000.0, (magcal_real_t)-17000.0, (magcal_real_t)30000.0};
static const magcal_real_t probe_u[3] = {(magcal_real_t)0.5, (magcal_real_t)-0.25, (magcal_real_t)0.75};

static long counts[A_COUNT][3]; /* detected, harmless, silent */
static long counter_changes, lost_samples, strict[A_COUNT];
static double noise_floor_nT;
static double worst_silent[A_COUNT];

static double vec_diff(const magcal_real_t *a, const magcal_real_t *b, int n)
{
    double w = 0.0;
    for (int i = 0; i < n; ++i) {
        const double d = fabs((double)a[i] - (double)b[i]);
        w = (d > w || d != d) ? d : w;
    }
    return w;
}

/* Largest difference of two estimates in nT (D scaled by the field norm),
 * infinite if the converged flags differ. */
static double estimate_diff(const magcal_estimate_t *a, const magcal_estimate_t *b)
{
    if (a->converged != b->converged) {
        return HUGE_VAL;
    }
    const double norm = (double)cfg.field_norm_nT;
    double w = vec_diff(a->bias_nT, b->bias_nT, 3);
    w = fmax(w, vec_diff(a->K_nT[0], b->K_nT[0], 9));
    w = fmax(w, norm * vec_diff(a->D, b->D, 6));
    w = fmax(w, vec_diff(a->bias_sigma_nT, b->bias_sigma_nT, 3));
    return w;
}

/* The estimate the object holds: 0 nT if the clean one refuses too. */
static double held_diff(int *detected)
{
    magcal_estimate_t ec, ef;
    const magcal_status_t sc = magcal_get_estimate(&clean, &ec);
    const magcal_status_t sf = magcal_get_estimate(&faulty, &ef);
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
        magcal_result_t rc, rf;
        const magcal_status_t sc = magcal_step(&clean, &next_sample, &rc);
        const magcal_status_t sf = magcal_step(&faulty, &next_sample, &rf);
        if ((rf.flags & MAGCAL_FLAG_SEU_RECOVERED) != 0u || sf == MAGCAL_ERR_CORRUPT_CONFIG) {
            *detected = 1;
        } else if (sc != sf) {
            /* Another verdict on the same sample: silent only if the upset
             * filter claims an update the clean one refused (a refusal
             * gives no answer; the estimate is compared below). */
            d = (sf == MAGCAL_OK) ? HUGE_VAL : 0.0;
            lost_samples += (sf != MAGCAL_OK);
        } else if ((rc.flags & MAGCAL_FLAG_CAL_VALID) != 0u) {
            d = vec_diff(rc.b_cal_nT, rf.b_cal_nT, 3);
        }
        break;
    }
    case A_APPLY: {
        magcal_real_t yc[3], yf[3];
        (void)magcal_apply(&clean, probe_b, probe_u, yc);
        if (magcal_apply(&faulty, probe_b, probe_u, yf) != MAGCAL_OK) {
            *detected = 1;
        } else {
            d = vec_diff(yc, yf, 3);
        }
        break;
    }
    case A_GET_ESTIMATE:
        break; /* held_diff below is this call */
    case A_GET_COVARIANCE: {
        static magcal_real_t cc[MAGCAL_MAX_STATES * MAGCAL_MAX_STATES], cf[MAGCAL_MAX_STATES * MAGCAL_MAX_STATES];
        const int n = (int)cfg.model;
        (void)magcal_get_covariance(&clean, cc, (uint32_t)(n * n));
        if (magcal_get_covariance(&faulty, cf, (uint32_t)(n * n)) != MAGCAL_OK) {
            *detected = 1;
        } else {
            /* sigma difference in nT: |sqrt|c| - sqrt|f||, entry by entry */
            for (int i = 0; i < n * n; ++i) {
                const double x = fabs(sqrt(fabs((double)cc[i])) - sqrt(fabs((double)cf[i])));
                d = (x > d || x != x) ? x : d;
            }
        }
        break;
    }
    case A_GET_COUNTERS: {
        magcal_counters_t kc, kf;
        (void)magcal_get_counters(&clean, &kc);
        if (magcal_get_counters(&faulty, &kf) != MAGCAL_OK) {
            *detected = 1;
        } else if (memcmp(&kc, &kf, sizeof(kc)) != 0) {
            ++counter_changes;
        }
        break;
    }
    case A_SAVE: {
        /* The answer of a save is what a restore after the reboot gives. */
        static uint8_t bc[SAVE_MAX], bf[SAVE_MAX];
        uint32_t wc = 0u, wf = 0u;
        (void)magcal_save(&clean, bc, SAVE_MAX, &wc);
        if (magcal_save(&faulty, bf, SAVE_MAX, &wf) != MAGCAL_OK) {
            *detected = 1;
            break;
        }
        if (magcal_init(&spare, &cfg) != MAGCAL_OK || magcal_restore(&spare, bf, wf) != MAGCAL_OK) {
            *detected = 1;
            break;
        }
        magcal_estimate_t ec, ef;
        (void)magcal_get_estimate(&clean, &ec);
        (void)magcal_get_estimate(&spare, &ef);
        ef.converged = ec.converged; /* a restored filter recounts its samples */
        d = estimate_diff(&ec, &ef);
        break;
    }
    case A_RESTORE: {
        const magcal_status_t sc = magcal_restore(&clean, good_buf, good_len);
        const magcal_status_t sf = magcal_restore(&faulty, good_buf, good_len);
        if (sf != MAGCAL_OK) {
            *detected = 1;
        } else if (sc != MAGCAL_OK) {
            d = HUGE_VAL;
        }
        break;
    }
    case A_LOAD: {
        const magcal_real_t bs = (magcal_real_t)50.0, ds = (magcal_real_t)1e-3, ks = (magcal_real_t)20.0;
        (void)magcal_load(&clean, &load_cal, bs, ds, ks);
        if (magcal_load(&faulty, &load_cal, bs, ds, ks) != MAGCAL_OK) {
            *detected = 1;
        }
        break;
    }
    case A_LOAD_COVARIANCE: {
        const uint32_t len = (uint32_t)cfg.model * (uint32_t)cfg.model;
        (void)magcal_load_covariance(&clean, &load_cal, load_cov, len);
        if (magcal_load_covariance(&faulty, &load_cal, load_cov, len) != MAGCAL_OK) {
            *detected = 1;
        }
        break;
    }
    case A_CHECK: {
        uint8_t rec = 0u;
        (void)magcal_check(&clean, NULL);
        if (magcal_check(&faulty, &rec) != MAGCAL_OK || rec != 0u) {
            *detected = 1;
        }
        break;
    }
    case A_RESET:
        (void)magcal_reset(&clean);
        if (magcal_reset(&faulty) != MAGCAL_OK) {
            *detected = 1;
        }
        break;
    case A_RECOVER_CONFIG:
        (void)magcal_recover_config(&clean, &cfg);
        if (magcal_recover_config(&faulty, &cfg) != MAGCAL_OK) {
            *detected = 1;
        }
        break;
    default:
        break;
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

int main(int argc, char **argv)
{
    const long flips = (argc > 1) ? strtol(argv[1], NULL, 10) : CI_FLIPS;
    uint64_t rng = (argc > 2) ? strtoull(argv[2], NULL, 10) : 0x5eedu;
    const magcal_model_t model = (MAGCAL_MAX_STATES >= 18) ? MAGCAL_MODEL_18 : MAGCAL_MODEL_12;
    synth_config_t sc;
    synth_t gen;
    synth_default_config(&sc, 31u, 1);
    if (model == MAGCAL_MODEL_12) {
        for (int i = 0; i < 3; ++i) {
            for (int j = 0; j < 3; ++j) {
                sc.truth.K_nT[i][j] = (i == j) ? sc.truth.K_nT[i][j] : 0.0;
            }
        }
    }
    synth_init(&gen, &sc);
    magcal_config_default(&cfg, model);
    cfg.ref_sigma_nT = 0;
    noise_floor_nT = (double)cfg.sensor_noise_nT[0];
    if (magcal_init(&base, &cfg) != MAGCAL_OK) {
        return 2;
    }
    for (int k = 0; k <= WARMUP; ++k) {
        synth_sample_t s;
        synth_next(&gen, &s);
        magcal_sample_t m;
        m.t_us = s.t_us;
        for (int i = 0; i < 3; ++i) {
            m.b_nT[i] = (magcal_real_t)s.b_nT[i];
            m.duty[i] = (magcal_real_t)s.duty[i];
        }
        m.href_nT = (magcal_real_t)s.href_nT;
        m.href_sigma_nT = 0;
        if (k < WARMUP) {
            (void)magcal_step(&base, &m, NULL);
        } else {
            next_sample = m;
        }
    }
    magcal_estimate_t e;
    if (magcal_get_estimate(&base, &e) != MAGCAL_OK || !e.converged) {
        fprintf(stderr, "the base filter did not converge\n");
        return 2;
    }
    memset(&load_cal, 0, sizeof(load_cal));
    memcpy(load_cal.bias_nT, e.bias_nT, sizeof(load_cal.bias_nT));
    memcpy(load_cal.D, e.D, sizeof(load_cal.D));
    memcpy(load_cal.K_nT, e.K_nT, sizeof(load_cal.K_nT));
    if (magcal_get_covariance(&base, load_cov, (uint32_t)(model * model)) != MAGCAL_OK ||
        magcal_save(&base, good_buf, SAVE_MAX, &good_len) != MAGCAL_OK) {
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
            if (a == A_RESTORE_FLIPPED_BUFFER) {
                static uint8_t b[SAVE_MAX];
                memcpy(b, good_buf, good_len);
                const size_t bb = (size_t)((r >> 3) % good_len);
                b[bb] ^= (uint8_t)(1u << bit);
                (void)magcal_restore(&clean, good_buf, good_len);
                if (magcal_restore(&faulty, b, good_len) != MAGCAL_OK) {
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
                    printf("silent: %s after a flip of byte %zu bit %u: %.4g nT\n", names[a], byte, bit, d);
                }
            } else {
                counts[a][1]++;
                strict[a] += (d > STRICT_NT);
            }
        }
    }
    long silent = 0, calls = 0;
    printf("fault campaign (%s, model %d, %zu-byte object, %u-byte buffer): %ld flips, noise floor %.1f nT\n",
           sizeof(magcal_real_t) == 4u ? "float32" : "float64", (int)model, sizeof(base), (unsigned)good_len, flips,
           noise_floor_nT);
    printf("%-24s %10s %10s %10s %12s %14s\n", "accessor", "detected", "harmless", "silent", "worst (nT)",
           "harmless >1nT");
    for (int a = 0; a < A_COUNT; ++a) {
        printf("%-24s %10ld %10ld %10ld %12.4g %14ld\n", names[a], counts[a][0], counts[a][1], counts[a][2],
               worst_silent[a], strict[a]);
        silent += counts[a][2];
        calls += counts[a][0] + counts[a][1] + counts[a][2];
    }
    printf("total: %ld calls after a flip, %ld silent corruptions; counters changed (not protected): %ld; "
           "steps refusing a sample the clean filter used: %ld\n",
           calls, silent, counter_changes, lost_samples);
    return (silent == 0) ? 0 : 1;
}
