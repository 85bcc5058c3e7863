/* SPDX-License-Identifier: Apache-2.0 */
/* Step driver for the instruction counts: runs the filter on synthetic
 * samples generated on the target (test/support/synth.c, fixed seed, known
 * truth), lets it converge, then calls cross_mark_begin / cross_mark_end
 * around each of FW_N_MEASURED magcal_step calls, which the QEMU plugin
 * cross/plugin/insn_between.c counts. The first interval is empty (the
 * markers' own overhead, subtracted by tools/footprint.sh).
 *
 * Also a test: exit status 0 only if every measured step used or gated the
 * sample and the calibrated residual is at the noise floor. Model: the
 * largest compiled in (MAGCAL_MAX_STATES). Minimal runtime, no printf: the
 * report goes out through direct semihosting calls. */
#include <math.h>
#include <stdint.h>

#include "cross_semihost.h"
#include "fw_markers.h"
#include "magcal/magcal.h"
#include "synth.h"

#define FW_SEED 20260501u
#define FW_N_WARMUP 2500
#define FW_N_MEASURED 300
/* Accept the run if the residual RMS is within this factor of the floor. */
#define FW_FLOOR_FACTOR 1.5
#define FW_MILLI 1000.0
/* Term inputs: +/-15 C over a 600 s period, the channels over 600 and 780 s
 * (rates in radians per microsecond). */
#define FW_TEMP_SWING_C 15.0
#define FW_TEMP_RATE (6.283185307179586 / 600e6)
#define FW_AUX2_RATE (6.283185307179586 / 780e6)
/* Issue 15 (tools/footprint.py --vector): 0 the terms of the build; 1
 * MAGCAL_TERM_MISALIGN on (MAGCAL_MAX_TERMS 3) and every step a vector
 * update (identity attitude, the true field as the reference vector, the
 * truth has no misalignment); 2 MAGCAL_TERM_MISALIGN on, magnitude updates
 * (the enlarged state without attitude). */
#ifndef FW_VECTOR
#define FW_VECTOR 0
#endif
#define FW_ATT_SIGMA_RAD 1e-5

/* Measured stack depth: the free stack below main's frame is painted before
 * the measured steps and scanned afterwards for the lowest word written. */
#define FW_STACK_PATTERN 0xA5C3A5C3u
#define FW_STACK_GUARD_WORDS 32u  /* left alone: the runtime's own guard */
#define FW_STACK_MARGIN_WORDS 32u /* below the painting function's frame */
#if defined(__arm__)
extern uint32_t __stack_limit__[];
#define FW_STACK_BOTTOM (__stack_limit__)
#else
extern uint32_t __heap_end[]; /* picolibc.ld: the stack region starts here */
#define FW_STACK_BOTTOM (__heap_end)
#endif

static magcal_filter_t g_filter;
static synth_t g_gen;

/* Stack pointer at the call of magcal_step (constant after the prologue). */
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

__attribute__((noinline)) static magcal_status_t fw_step_once(const synth_sample_t *in, magcal_result_t *r,
                                                              int measured)
{
    magcal_sample_t s;
    magcal_attitude_t att;
    magcal_status_t st;
    int i;
    s.t_us = in->t_us;
    for (i = 0; i < 3; ++i) {
        s.b_nT[i] = (magcal_real_t)in->b_nT[i];
        s.duty[i] = (magcal_real_t)in->duty[i];
    }
    s.href_nT = (magcal_real_t)in->href_nT;
    s.href_sigma_nT = (magcal_real_t)0.0f;
    /* term inputs (read only when their term is on): a slow swing, true
     * coefficients zero */
    s.temp_C = (magcal_real_t)(20.0 + FW_TEMP_SWING_C * sin((double)in->t_us * FW_TEMP_RATE));
    s.aux[0] = (magcal_real_t)(1.0 + cos((double)in->t_us * FW_TEMP_RATE));
    s.aux[1] = (magcal_real_t)sin((double)in->t_us * FW_AUX2_RATE);
    att.q[0] = (magcal_real_t)1.0;
    for (i = 0; i < 3; ++i) {
        att.q[1 + i] = (magcal_real_t)0.0;
        att.att_sigma_rad[i] = (magcal_real_t)FW_ATT_SIGMA_RAD;
        att.href_vec_nT[i] = (magcal_real_t)in->h_sensor[i];
    }
    if (measured) {
        g_sp_at_call = fw_sp();
        cross_mark_begin();
        st = magcal_step_att(&g_filter, &s, (FW_VECTOR == 1) ? &att : 0, r);
        cross_mark_end();
    } else {
        st = magcal_step_att(&g_filter, &s, (FW_VECTOR == 1) ? &att : 0, r);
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

/* Lowest stack address written since fw_stack_paint. */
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
    magcal_config_t cfg;
    magcal_result_t r;
    magcal_estimate_t est;
    const magcal_model_t model = (magcal_model_t)MAGCAL_MAX_MODEL;
    double ss_res = 0.0, ss_floor = 0.0;
    uintptr_t low;
    int k, i, bad = 0, used = 0;

    synth_default_config(&sc, FW_SEED, model != MAGCAL_MODEL_9);
    if (model == MAGCAL_MODEL_9) {
        sc.duty_hold_s = 0.0;
    } else if (model == MAGCAL_MODEL_12) {
        for (i = 0; i < 9; ++i) {
            if (i / 3 != i % 3) {
                sc.truth.K_nT[i / 3][i % 3] = 0.0;
            }
        }
    }
    synth_init(&g_gen, &sc);
    if (magcal_config_default(&cfg, model) != MAGCAL_OK) {
        return 1;
    }
    for (i = 0; i < 3; ++i) {
        cfg.sensor_noise_nT[i] = (magcal_real_t)sc.noise_nT[i];
    }
    cfg.ref_sigma_nT = (magcal_real_t)0.0f;
    /* the term states compiled in, enabled in their order (issue 14) */
    cfg.aux.terms = (uint8_t)((FW_VECTOR != 0) ? MAGCAL_TERM_MISALIGN
                                                 : ((1u << (MAGCAL_MAX_TERM_STATES_COMPILED / 3)) - 1u));
    if (magcal_init(&g_filter, &cfg) != MAGCAL_OK) {
        return 2;
    }

    for (k = 0; k < FW_N_WARMUP; ++k) {
        synth_next(&g_gen, &smp);
        (void)fw_step_once(&smp, &r, 0);
    }
    fw_stack_paint();
    /* The empty interval: marker overhead only. */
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
            ss_res += (double)r.residual_nT * (double)r.residual_nT;
        }
        ss_floor += smp.floor_nT * smp.floor_nT;
    }
    low = fw_stack_low_water();
    (void)magcal_get_estimate(&g_filter, &est);

    fw_report("fw_step: model ", (int32_t)model);
    fw_report("fw_step: sizeof(magcal_filter_t) ", (int32_t)sizeof(magcal_filter_t));
    fw_report("fw_step: stack used by magcal_step (bytes) ", (int32_t)(g_sp_at_call - low));
    fw_report("fw_step: measured steps ", FW_N_MEASURED);
    fw_report("fw_step: used ", used);
    fw_report("fw_step: invalid status ", bad);
    fw_report("fw_step: converged ", (int32_t)est.converged);
    fw_report("fw_step: residual rms (mnT) ", (int32_t)(sqrt(ss_res / FW_N_MEASURED) * FW_MILLI));
    fw_report("fw_step: floor rms (mnT) ", (int32_t)(sqrt(ss_floor / FW_N_MEASURED) * FW_MILLI));
    fw_report("fw_step: bias x error (mnT) ", (int32_t)(((double)est.bias_nT[0] - sc.truth.bias_nT[0]) * FW_MILLI));

    if (bad != 0 || used < FW_N_MEASURED / 2) {
        return 3;
    }
    if (ss_res > FW_FLOOR_FACTOR * FW_FLOOR_FACTOR * ss_floor) {
        return 4;
    }
    return 0;
}
