/* SPDX-License-Identifier: Apache-2.0 */
/* Host benchmark of magcal_step: steps per second for each model over a
 * generated scenario, and the bytes of state. A benchmark, not a test: it
 * prints measured figures and checks nothing.
 *   bench_filter_f32 [steps]   bench_filter_f64 [steps] */
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

#include "magcal/magcal.h"
#include "synth.h"

#define DEFAULT_STEPS 200000
#define REPEATS 5 /* best of, to reduce scheduler noise */

/* Samples whose truth matches the model: no torquer coupling for 9 states,
 * diagonal for 12, full for 18, so every model does its full update work. */
static void generate(magcal_sample_t *in, long steps, magcal_model_t model)
{
    synth_config_t sc;
    synth_t gen;
    synth_default_config(&sc, 7u, model != MAGCAL_MODEL_9);
    if (model == MAGCAL_MODEL_9) {
        sc.duty_hold_s = 0.0;
    }
    for (int i = 0; i < 3; ++i) {
        for (int j = 0; j < 3; ++j) {
            if (model == MAGCAL_MODEL_12 && i != j) {
                sc.truth.K_nT[i][j] = 0.0;
            }
        }
    }
    synth_init(&gen, &sc);
    for (long k = 0; k < steps; ++k) {
        synth_sample_t s;
        synth_next(&gen, &s);
        in[k].t_us = s.t_us;
        for (int i = 0; i < 3; ++i) {
            in[k].b_nT[i] = (magcal_real_t)s.b_nT[i];
            in[k].duty[i] = (magcal_real_t)s.duty[i];
        }
        in[k].href_nT = (magcal_real_t)s.href_nT;
        in[k].href_sigma_nT = 0;
    }
}

static double now_s(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

int main(int argc, char **argv)
{
    const long steps = (argc > 1) ? atol(argv[1]) : DEFAULT_STEPS;
    if (steps <= 0) {
        fprintf(stderr, "usage: %s [steps > 0]\n", argv[0]);
        return 2;
    }
    magcal_sample_t *in = malloc((size_t)steps * sizeof(*in));
    if (in == NULL) {
        return 1;
    }
    const char *scalar = MAGCAL_REAL_IS_DOUBLE ? "float64" : "float32";
    printf("magcal host benchmark: %ld steps per run, best of %d, scalar %s, MAGCAL_MAX_STATES %d\n", steps, REPEATS,
           scalar, MAGCAL_MAX_STATES);
    printf("sizeof(magcal_filter_t) = %u bytes (sized for %d states; any model uses the same object)\n",
           (unsigned)sizeof(magcal_filter_t), MAGCAL_MAX_STATES);
    printf("(the footprint report, tools/footprint.sh, gives the exact size for each MAGCAL_MAX_MODEL build)\n");
    printf("%-7s %-8s %12s %14s %10s\n", "model", "scalar", "ns/step", "steps/s", "used");
    static const magcal_model_t models[] = {MAGCAL_MODEL_9, MAGCAL_MODEL_12, MAGCAL_MODEL_18};
    for (size_t m = 0; m < sizeof(models) / sizeof(models[0]); ++m) {
        if ((int)models[m] > MAGCAL_MAX_STATES) {
            continue;
        }
        static magcal_filter_t f;
        magcal_config_t cfg;
        generate(in, steps, models[m]);
        magcal_config_default(&cfg, models[m]);
        double best = 1e30;
        unsigned long used = 0;
        for (int r = 0; r < REPEATS; ++r) {
            magcal_init(&f, &cfg);
            used = 0;
            const double t0 = now_s();
            for (long k = 0; k < steps; ++k) {
                used += (magcal_step(&f, &in[k], NULL) == MAGCAL_OK) ? 1u : 0u;
            }
            const double t = now_s() - t0;
            best = (t < best) ? t : best;
        }
        printf("%-7d %-8s %12.1f %14.0f %10lu\n", (int)models[m], scalar, 1e9 * best / (double)steps,
               (double)steps / best, used);
    }
    free(in);
    return 0;
}
