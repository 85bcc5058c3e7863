/* SPDX-License-Identifier: Apache-2.0 */
/* Host benchmark of magcal_step: nanoseconds per step for each model over a
 * generated scenario, side by side in one run: the default step (the
 * measurement transform, integrity checks on), the same with the checks
 * off (cfg.integrity_check 0: the algorithm without our extras) and their
 * ratio, and the state transform (MAGCAL_UKF_STATE) with the checks on;
 * and the bytes of state. A benchmark, not a test: it prints measured
 * figures and checks nothing.
 *   bench_filter_f32 [steps [model [repeats [variant]]]]   (the same for _f64)
 * model 9, 12 or 18 runs that model alone (0: all); variant 0..3 runs that
 * column alone (the others print 0). For instruction counts under
 * callgrind, e.g.
 *   valgrind --tool=callgrind --toggle-collect=magcal_step bench_filter_f64 20000 9 1 0
 * and divide the Ir of magcal_step by its calls. */
#define _POSIX_C_SOURCE 199309L
#include <stdint.h>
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

/* One configuration of the step: transform and integrity check. */
typedef struct variant {
    const char *name;
    uint8_t transform;
    uint8_t integrity;
} variant_t;

static const variant_t variants[] = {
    {"default", MAGCAL_UKF_MEASUREMENT, 1u},
    {"checks off", MAGCAL_UKF_MEASUREMENT, 0u},
    {"state UT", MAGCAL_UKF_STATE, 1u},
    {"state UT off", MAGCAL_UKF_STATE, 0u},
};
#define N_VARIANTS (sizeof(variants) / sizeof(variants[0]))

/* Best time over repeats of steps samples (seconds) and the samples used. */
static double time_variant(const magcal_sample_t *in, long steps, magcal_model_t model, const variant_t *v, int repeats,
                           unsigned long *used)
{
    static magcal_filter_t f;
    magcal_config_t cfg;
    magcal_config_default(&cfg, model);
    cfg.ukf_transform = v->transform;
    cfg.integrity_check = v->integrity;
    double best = 1e30;
    for (int r = 0; r < repeats; ++r) {
        if (magcal_init(&f, &cfg) != MAGCAL_OK) {
            return -1.0;
        }
        *used = 0;
        const double t0 = now_s();
        for (long k = 0; k < steps; ++k) {
            *used += (magcal_step(&f, &in[k], NULL) == MAGCAL_OK) ? 1u : 0u;
        }
        const double t = now_s() - t0;
        best = (t < best) ? t : best;
    }
    return best;
}

int main(int argc, char **argv)
{
    const long steps = (argc > 1) ? atol(argv[1]) : DEFAULT_STEPS;
    const int only = (argc > 2) ? atoi(argv[2]) : 0;
    const int repeats = (argc > 3) ? atoi(argv[3]) : REPEATS;
    const int variant = (argc > 4) ? atoi(argv[4]) : -1;
    if (steps <= 0 || repeats <= 0) {
        fprintf(stderr, "usage: %s [steps > 0 [model 9|12|18|0 [repeats > 0]]]\n", argv[0]);
        return 2;
    }
    magcal_sample_t *in = malloc((size_t)steps * sizeof(*in));
    if (in == NULL) {
        return 1;
    }
    const char *scalar = MAGCAL_REAL_IS_DOUBLE ? "float64" : "float32";
    printf("magcal host benchmark: %ld steps per run, best of %d, scalar %s, MAGCAL_MAX_STATES %d\n", steps, repeats,
           scalar, MAGCAL_MAX_STATES);
    printf("sizeof(magcal_filter_t) = %u bytes (sized for %d states; any model uses the same object)\n",
           (unsigned)sizeof(magcal_filter_t), MAGCAL_MAX_STATES);
    printf("(the footprint report, tools/footprint.py, gives the exact size for each MAGCAL_MAX_MODEL build)\n");
    printf("ns per step: default = measurement transform, integrity checks on; checks off = cfg.integrity_check 0;\n"
           "state UT = MAGCAL_UKF_STATE (the n-dimensional transform); on/off = default / checks off\n");
    printf("%-6s %-8s", "model", "scalar");
    for (size_t v = 0; v < N_VARIANTS; ++v) {
        printf(" %13s", variants[v].name);
    }
    printf(" %7s %8s\n", "on/off", "used");
    static const magcal_model_t models[] = {MAGCAL_MODEL_9, MAGCAL_MODEL_12, MAGCAL_MODEL_18};
    for (size_t m = 0; m < sizeof(models) / sizeof(models[0]); ++m) {
        if ((int)models[m] > MAGCAL_MAX_STATES || (only != 0 && only != (int)models[m])) {
            continue;
        }
        generate(in, steps, models[m]);
        double ns[N_VARIANTS];
        unsigned long used = 0;
        for (size_t v = 0; v < N_VARIANTS; ++v) {
            unsigned long u = 0;
            ns[v] = 0.0;
            if (variant < 0 || (size_t)variant == v) {
                ns[v] = 1e9 * time_variant(in, steps, models[m], &variants[v], repeats, &u) / (double)steps;
            }
            used = (v == 0) ? u : used;
        }
        printf("%-6d %-8s", (int)models[m], scalar);
        for (size_t v = 0; v < N_VARIANTS; ++v) {
            printf(" %13.1f", ns[v]);
        }
        printf(" %7.3f %8lu\n", ns[0] / ns[1], used);
    }
    free(in);
    return 0;
}
