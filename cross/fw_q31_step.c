/* SPDX-License-Identifier: Apache-2.0 */
/* Step driver of the fixed-point filter for the instruction counts, the
 * counterpart of cross/fw_step.c: synthetic samples generated on the
 * target (test/support/synth.c, fixed seed, known truth; double, outside
 * the measured intervals) are converted to counts, Q15 duties and |H| in
 * Q8, the filter converges, then cross_mark_begin / cross_mark_end wrap
 * each of FW_N_MEASURED magcal_q31_step calls (counted by the QEMU plugin
 * cross/plugin/insn_between.c; the first interval is empty: the markers'
 * own overhead).
 *
 * Also a test: exit status 0 only if every measured step used or gated the
 * sample and the calibrated residual is at the noise floor. Model 18. */
#include <math.h>
#include <stdint.h>

#include "cross_semihost.h"
#include "fw_markers.h"
#include "magcal/magcal_q31.h"
#include "synth.h"

#define FW_SEED 20260501u
#define FW_N_WARMUP 2500
#define FW_N_MEASURED 300
#define FW_FLOOR_FACTOR 1.5
#define FW_MILLI 1000.0
#define FW_LSB_NT 0.5
#define FW_LSB_Q16 32768u
#define FW_Q8 256.0

#define FW_STACK_PATTERN 0xA5C3A5C3u
#define FW_STACK_GUARD_WORDS 32u
#define FW_STACK_MARGIN_WORDS 32u
#if defined(__arm__)
extern uint32_t __stack_limit__[];
#define FW_STACK_BOTTOM (__stack_limit__)
#else
extern uint32_t __heap_end[];
#define FW_STACK_BOTTOM (__heap_end)
#endif

static magcal_q31_filter_t g_filter;
static synth_t g_gen;
static uintptr_t g_sp_at_call;

static inline uintptr_t fw_sp(void)
{
    uintptr_t sp;
#if defined(__arm__)
    __asm volatile("mov %0, sp" : "=r"(sp));
#else
    __asm volatile("mv %0, sp" : "=r"(sp));
#endif
    return sp;
}

__attribute__((noinline)) static magcal_status_t fw_step_once(const synth_sample_t *in, magcal_q31_result_t *r,
                                                              int measured)
{
    magcal_q31_sample_t s;
    magcal_status_t st;
    int i;
    s.t_us = in->t_us;
    for (i = 0; i < 3; ++i) {
        s.b_counts[i] = (int32_t)lround(in->b_nT[i] / FW_LSB_NT);
        s.duty_q15[i] = (int32_t)lround(in->duty[i] * MAGCAL_Q31_DUTY_ONE);
    }
    s.href_nT_q8 = (uint32_t)lround(in->href_nT * FW_Q8);
    if (measured) {
        g_sp_at_call = fw_sp();
        cross_mark_begin();
        st = magcal_q31_step(&g_filter, &s, r);
        cross_mark_end();
    } else {
        st = magcal_q31_step(&g_filter, &s, r);
    }
    return st;
}

__attribute__((noinline)) static void fw_stack_paint(void)
{
    volatile uint32_t here = 0u;
    uint32_t *p = FW_STACK_BOTTOM + FW_STACK_GUARD_WORDS;
    const uintptr_t end = (uintptr_t)&here - FW_STACK_MARGIN_WORDS * sizeof(uint32_t);
    while ((uintptr_t)p < end) {
        *p++ = FW_STACK_PATTERN;
    }
    (void)here;
}

static uintptr_t fw_stack_low_water(void)
{
    const uint32_t *p = FW_STACK_BOTTOM + FW_STACK_GUARD_WORDS;
    while (*p == FW_STACK_PATTERN) {
        ++p;
    }
    return (uintptr_t)p;
}

static void fw_report(const char *name, int32_t value)
{
    cross_semihost_write0(name);
    cross_semihost_write_dec(value);
    cross_semihost_write0("\n");
}

int main(void)
{
    synth_config_t sc;
    synth_sample_t smp;
    magcal_q31_config_t cfg;
    magcal_q31_result_t r;
    magcal_q31_estimate_t est;
    const magcal_model_t model = MAGCAL_MODEL_18;
    double ss_res = 0.0, ss_floor = 0.0;
    uintptr_t low;
    int k, i, bad = 0, used = 0;

    synth_default_config(&sc, FW_SEED, 1);
    synth_init(&g_gen, &sc);
    if (magcal_q31_config_default(&cfg, model) != MAGCAL_OK) {
        return 1;
    }
    cfg.lsb_nT_q16 = FW_LSB_Q16;
    cfg.sensor_range_counts = 200000u;
    for (i = 0; i < 3; ++i) {
        cfg.sensor_noise_nT[i] = (uint32_t)lround(sc.noise_nT[i]);
    }
    cfg.ref_sigma_nT = 0u;
    if (magcal_q31_init(&g_filter, &cfg) != MAGCAL_OK) {
        return 2;
    }
    for (k = 0; k < FW_N_WARMUP; ++k) {
        synth_next(&g_gen, &smp);
        (void)fw_step_once(&smp, &r, 0);
    }
    fw_stack_paint();
    cross_mark_begin();
    cross_mark_end();
    for (k = 0; k < FW_N_MEASURED; ++k) {
        magcal_status_t st;
        synth_next(&g_gen, &smp);
        st = fw_step_once(&smp, &r, 1);
        if (st == MAGCAL_OK) {
            ++used;
        } else if (st != MAGCAL_REJ_OUTLIER && st != MAGCAL_REJ_BOUNDS) {
            ++bad;
        }
        if ((r.flags & MAGCAL_FLAG_CAL_VALID) != 0u) {
            const double res = (double)r.residual_nT_q8 / FW_Q8;
            ss_res += res * res;
        }
        ss_floor += smp.floor_nT * smp.floor_nT;
    }
    low = fw_stack_low_water();
    (void)magcal_q31_get_estimate(&g_filter, &est);

    fw_report("fw_q31_step: model ", (int32_t)model);
    fw_report("fw_q31_step: sizeof(magcal_q31_filter_t) ", (int32_t)sizeof(magcal_q31_filter_t));
    fw_report("fw_q31_step: stack used by magcal_q31_step (bytes) ", (int32_t)(g_sp_at_call - low));
    fw_report("fw_q31_step: measured steps ", FW_N_MEASURED);
    fw_report("fw_q31_step: used ", used);
    fw_report("fw_q31_step: invalid status ", bad);
    fw_report("fw_q31_step: converged ", (int32_t)est.converged);
    fw_report("fw_q31_step: residual rms (mnT) ", (int32_t)(sqrt(ss_res / FW_N_MEASURED) * FW_MILLI));
    fw_report("fw_q31_step: floor rms (mnT) ", (int32_t)(sqrt(ss_floor / FW_N_MEASURED) * FW_MILLI));
    fw_report("fw_q31_step: bias x error (mnT) ",
              (int32_t)(((double)est.bias_nT_q8[0] / FW_Q8 - sc.truth.bias_nT[0]) * FW_MILLI));
    if (bad != 0 || used < FW_N_MEASURED / 2) {
        return 3;
    }
    if (ss_res > FW_FLOOR_FACTOR * FW_FLOOR_FACTOR * ss_floor) {
        return 4;
    }
    return 0;
}
