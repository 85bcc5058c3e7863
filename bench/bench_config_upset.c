/* SPDX-License-Identifier: Apache-2.0 */
/* What an upset of the configuration copy or of the derived constants does
 * before the step finds it. The step verifies those two blocks only every
 * MAGCAL_CONFIG_CHECK_INTERVAL samples (docs/reliability.md, "Checks on a
 * schedule"), so for each bit of both blocks in turn this flips it in a
 * filter converged on the synthetic data (model 18 if compiled in, seed 31,
 * as the fault campaign), steps it beside an untouched copy, and measures:
 *   - the steps until the step refuses (MAGCAL_ERR_CORRUPT_CONFIG, the
 *     firmware then calls magcal_recover_config) or reports a recovery;
 *   - the largest difference of the calibrated field b_cal between the two
 *     copies over the steps that answered MAGCAL_OK before that (nT);
 *   - the largest difference of the estimates AFTER_STEPS steps after the
 *     recovery (bias, K, D times the field norm, bias sigma; nT).
 * A measuring program: it prints figures and checks nothing.
 *   bench_config_upset_<flavour> */
#include <math.h>
#include <stddef.h>
#include <stdio.h>
#include <string.h>

#include "magcal/magcal.h"
#include "synth.h"

#define WARMUP 3000
#define MAX_STEPS 64   /* more than the check interval: an undetected flip shows as such */
#define AFTER_STEPS 40 /* steps after the recovery before the estimates are compared */
#define BLOCKS 2
#define PHASES 16 /* flips start at 16 consecutive steps in turn: every phase of the schedule */

static magcal_filter_t base[PHASES], clean, faulty;
static synth_sample_t samples[WARMUP + PHASES + MAX_STEPS + AFTER_STEPS];

static void to_sample(const synth_sample_t *s, magcal_sample_t *m)
{
    m->t_us = s->t_us;
    for (int i = 0; i < 3; ++i) {
        m->b_nT[i] = (magcal_real_t)s->b_nT[i];
        m->duty[i] = (magcal_real_t)s->duty[i];
    }
    m->href_nT = (magcal_real_t)s->href_nT;
    m->href_sigma_nT = 0;
}

static double vec_diff(const magcal_real_t *a, const magcal_real_t *b, int n)
{
    double w = 0.0;
    for (int i = 0; i < n; ++i) {
        const double d = fabs((double)a[i] - (double)b[i]);
        w = (d > w || d != d) ? d : w;
    }
    return w;
}

static double estimate_diff(double norm)
{
    magcal_estimate_t a, b;
    if (magcal_get_estimate(&clean, &a) != MAGCAL_OK || magcal_get_estimate(&faulty, &b) != MAGCAL_OK) {
        return HUGE_VAL;
    }
    double w = vec_diff(a.bias_nT, b.bias_nT, 3);
    w = fmax(w, vec_diff(a.K_nT[0], b.K_nT[0], 9));
    w = fmax(w, norm * vec_diff(a.D, b.D, 6));
    return fmax(w, vec_diff(a.bias_sigma_nT, b.bias_sigma_nT, 3));
}

int main(void)
{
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
    for (int k = 0; k < WARMUP + PHASES + MAX_STEPS + AFTER_STEPS; ++k) {
        synth_next(&gen, &samples[k]);
    }
    magcal_config_t cfg;
    magcal_config_default(&cfg, model);
    cfg.ref_sigma_nT = 0;
    if (magcal_init(&base[0], &cfg) != MAGCAL_OK) {
        return 2;
    }
    for (int k = 0; k < WARMUP + PHASES - 1; ++k) {
        magcal_sample_t m;
        to_sample(&samples[k], &m);
        if (k >= WARMUP) {
            memcpy(&base[k - WARMUP + 1], &base[k - WARMUP], sizeof(base[0]));
        }
        (void)magcal_step(&base[k < WARMUP ? 0 : k - WARMUP + 1], &m, NULL);
    }
    const double norm = (double)cfg.field_norm_nT;
    static const char *const name[BLOCKS] = {"configuration copy", "derived constants"};
    const size_t offset[BLOCKS] = {offsetof(magcal_filter_t, cfg), offsetof(magcal_filter_t, k)};
    const size_t size[BLOCKS] = {sizeof(base[0].cfg), sizeof(base[0].k)};
    printf("model %d, %s, flips of every bit, then up to %d steps beside an untouched copy\n", (int)model,
           sizeof(magcal_real_t) == 4u ? "float32" : "float64", MAX_STEPS);
    printf("%-20s %6s %9s %10s %10s %14s %14s %14s\n", "block", "flips", "detected", "undetected", "max steps",
           "b_cal >100 nT", "worst b_cal", "worst after");
    for (int blk = 0; blk < BLOCKS; ++blk) {
        long flips = 0, detected = 0, undetected = 0, wrong_answers = 0;
        int max_steps = 0;
        double worst_answer = 0.0, worst_after = 0.0;
        for (size_t byte = 0; byte < size[blk]; ++byte) {
            for (unsigned bit = 0; bit < 8u; ++bit) {
                const int ph = (int)(flips % PHASES);
                const int first = WARMUP + ph; /* the sample after base[ph] */
                memcpy(&clean, &base[ph], sizeof(clean));
                memcpy(&faulty, &base[ph], sizeof(faulty));
                ((unsigned char *)&faulty)[offset[blk] + byte] ^= (unsigned char)(1u << bit);
                ++flips;
                int k = 0, seen = 0;
                double answer = 0.0;
                for (; k < MAX_STEPS && !seen; ++k) {
                    magcal_sample_t m;
                    magcal_result_t rc, rf;
                    to_sample(&samples[first + k], &m);
                    (void)magcal_step(&clean, &m, &rc);
                    const magcal_status_t st = magcal_step(&faulty, &m, &rf);
                    if (st == MAGCAL_ERR_CORRUPT_CONFIG) {
                        (void)magcal_recover_config(&faulty, &cfg);
                        (void)magcal_step(&faulty, &m, &rf);
                        seen = 1;
                    } else if ((rf.flags & MAGCAL_FLAG_SEU_RECOVERED) != 0u) {
                        seen = 1;
                    } else if (st == MAGCAL_OK && (rc.flags & MAGCAL_FLAG_CAL_VALID) != 0u) {
                        const double d = vec_diff(rc.b_cal_nT, rf.b_cal_nT, 3);
                        answer = (d > answer || d != d) ? d : answer;
                    } else {
                        /* a refused sample: no answer to compare */
                    }
                }
                for (int a = 0; a < AFTER_STEPS; ++a) {
                    magcal_sample_t m;
                    to_sample(&samples[first + k + a], &m);
                    (void)magcal_step(&clean, &m, NULL);
                    if (magcal_step(&faulty, &m, NULL) == MAGCAL_ERR_CORRUPT_CONFIG) {
                        (void)magcal_recover_config(&faulty, &cfg);
                        (void)magcal_step(&faulty, &m, NULL);
                    }
                }
                if (seen) {
                    ++detected;
                    max_steps = (k > max_steps) ? k : max_steps;
                    const double after = estimate_diff(norm);
                    worst_after = fmax(worst_after, after);
                } else {
                    ++undetected;
                }
                wrong_answers += !(answer <= (double)cfg.sensor_noise_nT[0]);
                worst_answer = (answer > worst_answer || answer != answer) ? answer : worst_answer;
            }
        }
        printf("%-20s %6ld %9ld %10ld %10d %14ld %14.4g %14.4g\n", name[blk], flips, detected, undetected, max_steps,
               wrong_answers, worst_answer, worst_after);
    }
    printf("(undetected: not found within %d steps; b_cal: steps answering MAGCAL_OK before the detection, those\n"
           " beyond the 100 nT noise floor counted; after: the estimates %d steps after the recovery)\n",
           MAX_STEPS, AFTER_STEPS);
    return 0;
}
