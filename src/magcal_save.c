/* SPDX-License-Identifier: Apache-2.0 */
/* Persistence of the float filter: magcal_save_size, magcal_save,
 * magcal_restore. The buffer framing (header, CRC) is src/magcal_persist.c;
 * the payload here is {adaptation block, x[n], lower triangle of P row by
 * row, meaning block, u32 used}, in the filter's normalised units. */
#include <stddef.h>
#include <string.h>

#include "magcal_adapt_int.h"
#include "magcal_float.h"
#include "magcal_persist.h"

#define SCALAR_CODE ((uint8_t)sizeof(magcal_real_t))

/* The adaptation block at the start of the payload, as the fixed-point
 * filter has one: u32 version, u32 lag in use, u32 innovations the noise
 * scale has seen, u32 0, then SAVE_ADAPT_REALS scalars: the noise scale,
 * the scale the covariance was made for, the bias random-walk factor, the
 * drift rate of the bias (3, normalised per s). A buffer without it (the
 * payload before the block existed, told apart by its size) still
 * restores; the adaptation then starts again as configured. */
#define SAVE_ADAPT_VERSION 1u
#define SAVE_ADAPT_WORDS MAGCAL_PERSIST_ADAPT_WORDS
#define SAVE_ADAPT_REALS MAGCAL_PERSIST_ADAPT_REALS
#define SAVE_ADAPT_BYTES (SAVE_ADAPT_WORDS * 4u + SAVE_ADAPT_REALS * (uint32_t)sizeof(magcal_real_t))
/* The header's payload size (src/magcal_persist.h: the header's last u32). */
#define SAVE_PAYLOAD_SIZE_AT (MAGCAL_PERSIST_HEADER_BYTES - 4u)

/* What the saved numbers mean. The state and covariance are divided by
 * field_norm_nT; K is per unit of the duty that acted (lag); the term
 * states per unit of the normalised inputs; the hash covers those fields,
 * the model and the scalar type bit for bit. */
static void meaning_terms(const magcal_filter_t *f, unsigned terms_in, magcal_persist_meaning_t *m)
{
    const uint32_t model = (uint32_t)f->cfg.model;
    const uint32_t lag = f->cfg.duty_lag;
    const uint32_t scalar = (uint32_t)sizeof(magcal_real_t);
    uint32_t h = MAGCAL_PERSIST_HASH_SEED;
    h = magcal_persist_hash(h, &model, (uint32_t)sizeof(model));
    h = magcal_persist_hash(h, &lag, (uint32_t)sizeof(lag));
    h = magcal_persist_hash(h, &scalar, (uint32_t)sizeof(scalar));
    h = magcal_persist_hash(h, &f->cfg.field_norm_nT, (uint32_t)sizeof(f->cfg.field_norm_nT));
    if (MAGCAL_MAX_TERM_STATES_COMPILED > 0 && terms_in != 0u) {
        /* with terms the state also means per unit of tau and a'_j: the
         * hash covers the terms and their normalisation (with none, the
         * bytes are those of a filter without terms) */
        const uint32_t terms = terms_in;
        h = magcal_persist_hash(h, &terms, (uint32_t)sizeof(terms));
        h = magcal_persist_hash(h, &f->cfg.aux.temp_ref_C, (uint32_t)sizeof(f->cfg.aux.temp_ref_C));
        h = magcal_persist_hash(h, &f->cfg.aux.temp_scale_C, (uint32_t)sizeof(f->cfg.aux.temp_scale_C));
        h = magcal_persist_hash(h, f->cfg.aux.aux_scale, (uint32_t)sizeof(f->cfg.aux.aux_scale));
    }
    m->field_norm_mnT = (uint32_t)(f->cfg.field_norm_nT * MAGCAL_R(1000.0) + MAGCAL_R(0.5));
    m->duty_lag = lag;
    m->config_hash = h;
}

static void meaning_of(const magcal_filter_t *f, magcal_persist_meaning_t *m)
{
    meaning_terms(f, f->cfg.aux.terms, m);
}

/* The payload without the adaptation block, and with it. */
static uint32_t payload_bytes_plain(uint32_t n)
{
    return magcal_persist_estimate_bytes(n, (uint32_t)sizeof(magcal_real_t));
}

static uint32_t payload_bytes(uint32_t n)
{
    return SAVE_ADAPT_BYTES + payload_bytes_plain(n);
}

static void put_adapt(uint8_t *p, const magcal_adapt_state_t *a)
{
    magcal_adapt_saved_t s;
    magcal_adapt_export(a, &s);
    const uint32_t w[SAVE_ADAPT_WORDS] = {SAVE_ADAPT_VERSION, s.lag, s.noise_n, 0u};
    const magcal_real_t v[SAVE_ADAPT_REALS] = {s.noise_scale,   s.noise_scale_p, s.bias_q_scale,
                                               s.drift_rate[0], s.drift_rate[1], s.drift_rate[2]};
    for (uint32_t i = 0; i < SAVE_ADAPT_WORDS; ++i) {
        magcal_persist_put_u32(p + (size_t)4u * i, w[i]);
    }
    memcpy(p + (size_t)4u * SAVE_ADAPT_WORDS, v, sizeof(v));
}

/* 1 if buf holds a payload of n states without the adaptation block
 * (saved before the block existed). */
static int saved_plain(const uint8_t *buf, uint32_t len, uint32_t n)
{
    return len >= MAGCAL_PERSIST_HEADER_BYTES &&
           magcal_persist_get_u32(buf + SAVE_PAYLOAD_SIZE_AT) == payload_bytes_plain(n);
}

/* MAGCAL_OK, MAGCAL_ERR_PERSIST_VERSION (another block version) or
 * MAGCAL_ERR_PERSIST_VALUE (values no filter of this configuration writes). */
static magcal_status_t get_adapt(const magcal_filter_t *f, const uint8_t *p, magcal_adapt_saved_t *s)
{
    if (magcal_persist_get_u32(p) != SAVE_ADAPT_VERSION) {
        return MAGCAL_ERR_PERSIST_VERSION;
    }
    magcal_real_t v[SAVE_ADAPT_REALS];
    memcpy(v, p + (size_t)4u * SAVE_ADAPT_WORDS, sizeof(v));
    s->lag = magcal_persist_get_u32(p + 4);
    s->noise_n = magcal_persist_get_u32(p + 8);
    s->noise_scale = v[0];
    s->noise_scale_p = v[1];
    s->bias_q_scale = v[2];
    memcpy(s->drift_rate, &v[3], sizeof(s->drift_rate));
    if (magcal_persist_get_u32(p + 12) != 0u || !magcal_adapt_saved_valid(&f->cfg, s)) {
        return MAGCAL_ERR_PERSIST_VALUE;
    }
    return MAGCAL_OK;
}

uint32_t magcal_save_size(const magcal_filter_t *filt)
{
    if (filt == NULL || magcal_filter_verify(filt) != MAGCAL_OK) {
        return 0u;
    }
    return magcal_persist_size(payload_bytes(filt->k.n));
}

magcal_status_t magcal_save(const magcal_filter_t *filt, uint8_t *buf, uint32_t len, uint32_t *written)
{
    if (written != NULL) {
        *written = 0u;
    }
    if (filt == NULL || buf == NULL) {
        return MAGCAL_ERR_NULL;
    }
    const magcal_status_t vst = magcal_filter_verify(filt);
    if (vst != MAGCAL_OK) {
        return vst;
    }
    const uint32_t n = filt->k.n;
    const uint32_t payload = payload_bytes(n);
    uint8_t *p = NULL;
    const magcal_status_t st = magcal_persist_begin(buf, len, (uint8_t)n, SCALAR_CODE, payload, &p);
    if (st != MAGCAL_OK) {
        return st;
    }
    magcal_persist_meaning_t meaning;
    meaning_of(filt, &meaning);
    put_adapt(p, &filt->ad);
    p = magcal_persist_put_estimate(p + SAVE_ADAPT_BYTES, filt->e.x, filt->e.P, n, (uint32_t)sizeof(magcal_real_t),
                                    &meaning);
    magcal_persist_put_u32(p, filt->track.counters.used);
    magcal_persist_end(buf, payload);
    if (written != NULL) {
        *written = magcal_persist_size(payload);
    }
    return MAGCAL_OK;
}

magcal_status_t magcal_restore(magcal_filter_t *filt, const uint8_t *buf, uint32_t len)
{
    if (filt == NULL || buf == NULL) {
        return MAGCAL_ERR_NULL;
    }
    const magcal_status_t pst = magcal_filter_prepare(filt);
    if (pst != MAGCAL_OK) {
        return pst;
    }
    const uint32_t n = filt->k.n;
    const uint8_t *p = NULL;
    magcal_persist_meaning_t meaning;
    meaning_of(filt, &meaning);
    /* the payload with the adaptation block, or without it (an older save) */
    int plain = saved_plain(buf, len, n);
    magcal_status_t st = magcal_persist_open(buf, len, (uint8_t)n, SCALAR_CODE, &meaning,
                                             plain ? payload_bytes_plain(n) : payload_bytes(n), &p);
    /* A buffer saved before the misalignment was enabled (issue 15): its
     * states are the first n - 3 (the misalignment is last), which
     * restore; the misalignment starts from its configured prior. */
    uint32_t ns = n;
    const unsigned mis = MAGCAL_TERM_MISALIGN;
    if (st == MAGCAL_ERR_PERSIST_MODEL && magcal_has_terms(&filt->k.lay) && (filt->cfg.aux.terms & mis) != 0u) {
        ns = n - (uint32_t)MAGCAL_TERM_N;
        meaning_terms(filt, filt->cfg.aux.terms & ~mis, &meaning);
        plain = saved_plain(buf, len, ns);
        st = magcal_persist_open(buf, len, (uint8_t)ns, SCALAR_CODE, &meaning,
                                 plain ? payload_bytes_plain(ns) : payload_bytes(ns), &p);
    }
    if (st != MAGCAL_OK) {
        return st;
    }
    magcal_adapt_saved_t sa;
    memset(&sa, 0, sizeof(sa));
    if (!plain) {
        st = get_adapt(filt, p, &sa);
        if (st != MAGCAL_OK) {
            return st;
        }
        p += SAVE_ADAPT_BYTES;
    }
    magcal_real_t x[MAGCAL_MAX_STATES];
    memcpy(x, filt->e.x, sizeof(x));
    if (ns < n) {
        magcal_calibration_t cal;
        magcal_initial_calibration(&filt->cfg, &cal);
        magcal_state_from_calibration(x, &filt->k.lay, &filt->cfg.aux, filt->k.inv_norm, &cal);
    }
    memcpy(x, p, (size_t)ns * sizeof(magcal_real_t));
    p += ns * sizeof(magcal_real_t);
    if (!magcal_state_plausible(&filt->cfg, &filt->k.lay, filt->k.inv_norm, x)) {
        return MAGCAL_ERR_PERSIST_VALUE;
    }
    /* Covariance into the workspace (full symmetric), check it factorises. */
    const uint8_t *cov = p;
    for (int pass = 0; pass < 2; ++pass) {
        magcal_real_t *dst = (pass == 0) ? filt->S : filt->e.P;
        p = cov;
        for (uint32_t i = 0; i < n; ++i) {
            for (uint32_t j = 0; j <= i; ++j) {
                /* beyond the saved states: the prior, uncorrelated */
                magcal_real_t v = (i == j) ? filt->k.p0[i] : MAGCAL_R(0.0);
                if (i < ns) {
                    memcpy(&v, p, sizeof(v));
                    p += sizeof(v);
                }
                dst[i * n + j] = v;
                dst[j * n + i] = v;
            }
        }
        if (pass == 0 && !magcal_workspace_is_pd(filt)) {
            memset(filt->S, 0, sizeof(filt->S));
            return MAGCAL_ERR_PERSIST_VALUE;
        }
    }
    memcpy(filt->e.x, x, (size_t)n * sizeof(x[0]));
    filt->track.counters.used = magcal_persist_get_u32(p + MAGCAL_PERSIST_MEANING_BYTES);
    filt->track.have_time = 0u;
    filt->track.prev_duty_valid = 0u;
    magcal_forget_inputs(filt);
    magcal_commit_loaded(filt);
    magcal_adapt_resume(&filt->ad, &filt->cfg, plain ? NULL : &sa);
    magcal_seal_state(filt);
    return MAGCAL_OK;
}
