/* SPDX-License-Identifier: Apache-2.0 */
/* The temperature and auxiliary-input terms (cfg.aux, docs/temperature.md)
 * in the harnesses of the float libraries (fuzz_step.c, fuzz_batch.c,
 * fuzz_log.c): the term bits and the term fields of the configuration,
 * a truth for the terms, and the term inputs of each sample, all from the
 * fuzz bytes.
 *
 * The terms take one selector byte, read at the end of the configuration.
 * Below FZ_TERMS_SEL nothing more is read and no term is enabled, so an
 * input written before the terms were fuzzed keeps its meaning once a 0
 * byte is inserted there (test/fuzz/make_seeds.py and the files of
 * test/fuzz/crashes were converted so). Every other read of this header
 * happens only when the selector enabled the terms. */
#ifndef FZ_TERMS_H
#define FZ_TERMS_H

#include <math.h>
#include <string.h>

#include "magcal/magcal.h"
#include "fuzz_real.h"
#include "fuzz_util.h"

#define FZ_TERMS_SEL 128u
/* selector values from here give term bits beyond MAGCAL_TERMS_ALL (invalid) */
#define FZ_TERMS_BAD_BITS 248u
/* an input byte of this value is "not available" (NaN) */
#define FZ_TERMS_NAN_BYTE 0x80u
#define FZ_TERMS_TEMP_STEP_C 0.25 /* temperature per input step around 20 C */
#define FZ_TERMS_AUX_STEP 0.0625  /* auxiliary channel per input step (units) */
#define FZ_TERMS_CB_STEP 0.5      /* truth c_b per byte step, nT/C */
#define FZ_TERMS_G_STEP 4.0       /* truth G per byte step, nT per unit */
#define FZ_TERMS_KINDS 4

typedef double (*fz_mutate_fn)(fz_reader_t *r, double v);

typedef struct {
    int on;          /* the selector enabled the term bytes */
    unsigned terms;  /* cfg.aux.terms as configured */
    double cb[3];    /* truth: bias temperature coefficients, nT/C */
    double g[2][3];  /* truth: field per unit of each channel, nT */
    double temp_ref; /* T0 of the configuration */
} fz_terms_t;

static const unsigned fz_term_bit[FZ_TERMS_KINDS] = {MAGCAL_TERM_TEMP_BIAS, MAGCAL_TERM_TEMP_SCALE,
                                                     MAGCAL_TERM_AUX1, MAGCAL_TERM_AUX2};

/* States of the enabled terms (3 each). */
static inline int fz_terms_states(unsigned terms)
{
    int n = 0;
    for (int k = 0; k < FZ_TERMS_KINDS; ++k) {
        n += ((terms & fz_term_bit[k]) != 0u) ? 3 : 0;
    }
    return n;
}

/* Kind (index into fz_term_bit) of state i >= model, or -1. */
static inline int fz_terms_kind_of(unsigned terms, int model, int i)
{
    int first = model;
    for (int k = 0; k < FZ_TERMS_KINDS; ++k) {
        if ((terms & fz_term_bit[k]) != 0u) {
            if (i >= first && i < first + 3) {
                return k;
            }
            first += 3;
        }
    }
    return -1;
}

/* The selector, then (when on) the term bits, the term fields (kept, or
 * all offered to mutation when a byte says so) and the truth. Returns the
 * number of fields changed from the defaults that matter for validity. */
static inline int fz_terms_config(fz_reader_t *r, magcal_config_t *c, fz_terms_t *t, fz_mutate_fn mutate)
{
    memset(t, 0, sizeof *t);
    t->temp_ref = d_of(c->aux.temp_ref_C);
    const uint8_t sel = fz_u8(r);
    if (sel < FZ_TERMS_SEL) {
        return 0;
    }
    t->on = 1;
    int mutated = 0;
    if (sel < FZ_TERMS_BAD_BITS) {
        c->aux.terms = (uint8_t)(sel & MAGCAL_TERMS_ALL);
    } else {
        /* bits no selector has (0x10 is MAGCAL_TERM_MISALIGN, which the
         * harnesses' state counts do not follow: it is fuzzed by fuzz_log) */
        c->aux.terms = (uint8_t)((0x20u << (sel % 3u)) | (sel & MAGCAL_TERMS_ALL));
        mutated++;
    }
    /* a build without term states refuses every term */
    mutated += (c->aux.terms != 0u && MAGCAL_MAX_TERM_STATES_COMPILED == 0);
    magcal_terms_config_t *a = &c->aux;
    magcal_real_t *fields[] = {&a->temp_ref_C,
                               &a->temp_scale_C,
                               &a->temp_min_C,
                               &a->temp_max_C,
                               &a->aux_scale[0],
                               &a->aux_scale[1],
                               &a->aux_max[0],
                               &a->aux_max[1],
                               &a->hold_s,
                               &a->temp_deadband_C,
                               &a->init_temp_bias_nT_C[0],
                               &a->init_temp_bias_nT_C[1],
                               &a->init_temp_bias_nT_C[2],
                               &a->init_temp_D_C[0],
                               &a->init_temp_D_C[1],
                               &a->init_temp_D_C[2],
                               &a->init_aux_G_nT[0][0],
                               &a->init_aux_G_nT[0][1],
                               &a->init_aux_G_nT[0][2],
                               &a->init_aux_G_nT[1][0],
                               &a->init_aux_G_nT[1][1],
                               &a->init_aux_G_nT[1][2],
                               &a->init_temp_bias_sigma_nT_C,
                               &a->init_temp_D_sigma_C,
                               &a->init_aux_G_sigma_nT,
                               &a->temp_bias_rw,
                               &a->temp_D_rw,
                               &a->aux_G_rw,
                               &a->max_temp_bias_nT_C,
                               &a->max_temp_D_C,
                               &a->max_aux_G_nT};
    const uint8_t how = fz_u8(r);
    if (how >= 128u) {
        /* each field mutated one time in eight */
        for (size_t i = 0; i < sizeof fields / sizeof fields[0]; ++i) {
            if (fz_u8(r) >= 224u) {
                *fields[i] = real_of(mutate(r, d_of(*fields[i])));
                mutated++;
            }
        }
    } else if (how >= 64u) {
        /* a plausible non-default setting: an initial estimate and a hold */
        for (int i = 0; i < 3; ++i) {
            a->init_temp_bias_nT_C[i] = real_of((double)(int8_t)fz_u8(r) * FZ_TERMS_CB_STEP);
        }
        a->hold_s = real_of((double)(fz_u8(r) % 64u));
    }
    t->terms = c->aux.terms;
    t->temp_ref = d_of(c->aux.temp_ref_C);
    for (int i = 0; i < 3; ++i) {
        t->cb[i] = ((t->terms & MAGCAL_TERM_TEMP_BIAS) != 0u) ? (double)(int8_t)fz_u8(r) * FZ_TERMS_CB_STEP : 0.0;
        for (int j = 0; j < 2; ++j) {
            t->g[j][i] = ((t->terms & (j == 0 ? MAGCAL_TERM_AUX1 : MAGCAL_TERM_AUX2)) != 0u)
                             ? (double)(int8_t)fz_u8(r) * FZ_TERMS_G_STEP
                             : 0.0;
        }
    }
    return mutated;
}

static inline double fz_terms_input_of(uint8_t b, double centre, double step)
{
    return (b == FZ_TERMS_NAN_BYTE) ? (double)NAN : centre + (double)(int8_t)b * step;
}

/* The term inputs of a plausible sample (3 bytes when on; NaN, "not
 * available", when off, without a read) and the field they add (nT). */
static inline void fz_terms_inputs(fz_reader_t *r, const fz_terms_t *t, magcal_sample_t *s, double field[3])
{
    field[0] = field[1] = field[2] = 0.0;
    if (!t->on) {
        s->temp_C = (magcal_real_t)NAN;
        s->aux[0] = s->aux[1] = (magcal_real_t)NAN;
        return;
    }
    const double temp = fz_terms_input_of(fz_u8(r), 20.0, FZ_TERMS_TEMP_STEP_C);
    const double a0 = fz_terms_input_of(fz_u8(r), 0.0, FZ_TERMS_AUX_STEP);
    const double a1 = fz_terms_input_of(fz_u8(r), 0.0, FZ_TERMS_AUX_STEP);
    s->temp_C = real_of(temp);
    s->aux[0] = real_of(a0);
    s->aux[1] = real_of(a1);
    for (int i = 0; i < 3; ++i) {
        field[i] = (isfinite(temp) ? t->cb[i] * (temp - t->temp_ref) : 0.0) + (isfinite(a0) ? t->g[0][i] * a0 : 0.0) +
                   (isfinite(a1) ? t->g[1][i] * a1 : 0.0);
    }
}

#endif /* FZ_TERMS_H */
