/* SPDX-License-Identifier: Apache-2.0 */
/* The saved-buffer format of every filter, at byte level: header, payload
 * bytes, CRC-32. Integer only; each filter writes its own payload between
 * magcal_persist_begin and magcal_persist_end and reads it back after
 * magcal_persist_open (src/magcal_save.c, src/magcal_q31.c).
 *
 * Layout (native byte order, version MAGCAL_PERSIST_VERSION): a 16-byte
 * header {"MCAL", u16 version, u8 model, u8 scalar code, u16 byte-order
 * mark 0x0102, u16 reserved, u32 payload bytes}, the payload {the
 * filter's adaptation block (src/magcal_save.c, src/magcal_q31.c; absent
 * in buffers saved before it, which still restore), x[n], lower
 * triangle of the n x n matrix row by row, the 12-byte meaning block
 * {u32 field normalisation in 1e-3 nT, u32 duty lag, u32 configuration
 * hash}, u32 used-sample count}, the CRC-32 (IEEE 802.3, reflected) of
 * header and payload. */
#ifndef MAGCAL_PERSIST_H
#define MAGCAL_PERSIST_H

#include <stdint.h>

#include "magcal/magcal_status.h"

#define MAGCAL_PERSIST_FORMAT_VERSION MAGCAL_PERSIST_VERSION
#define MAGCAL_PERSIST_MEANING_BYTES 12u
#define MAGCAL_PERSIST_HEADER_BYTES 16u
#define MAGCAL_PERSIST_CRC_BYTES 4u
/* The float filters' adaptation block (src/magcal_save.c): this many u32,
 * then this many scalars of the buffer's scalar type. */
#define MAGCAL_PERSIST_ADAPT_WORDS 4u
#define MAGCAL_PERSIST_ADAPT_REALS 6u
/* Scalar codes: the float filters write sizeof(magcal_real_t) (4, 8), as
 * format version 1 always did; the fixed-point filter its own code. */
#define MAGCAL_PERSIST_SCALAR_Q31 0x31u

/* What the saved numbers mean: the field normalisation (1e-3 nT), the duty
 * lag, and a 32-bit hash of every configuration field that changes the
 * meaning of the saved state (each filter names its own). A restore into a
 * filter whose meaning differs is refused (MAGCAL_ERR_PERSIST_CONFIG). */
typedef struct magcal_persist_meaning {
    uint32_t field_norm_mnT;
    uint32_t duty_lag;
    uint32_t config_hash;
} magcal_persist_meaning_t;

/* FNV-1a over bytes, continuing from h (start with MAGCAL_PERSIST_HASH_SEED). */
#define MAGCAL_PERSIST_HASH_SEED 2166136261u
uint32_t magcal_persist_hash(uint32_t h, const void *data, uint32_t bytes);

/* Bytes of a buffer with this payload. */
uint32_t magcal_persist_size(uint32_t payload);

/* Write the header into buf (len bytes available) and return the payload
 * position in *payload_out: MAGCAL_OK or MAGCAL_ERR_PERSIST_SPACE. */
magcal_status_t magcal_persist_begin(uint8_t *buf, uint32_t len, uint8_t model, uint8_t scalar, uint32_t payload,
                                     uint8_t **payload_out);

/* Append the CRC after the payload (as given to magcal_persist_begin). */
void magcal_persist_end(uint8_t *buf, uint32_t payload);

/* Check a buffer against the expected model, scalar code, payload size and
 * meaning, in this order: length of the header (TRUNCATED), magic (FORMAT),
 * version (VERSION), scalar and byte order (FORMAT), model (MODEL), payload
 * size (FORMAT), length (TRUNCATED), CRC (CRC), meaning (CONFIG).
 * MAGCAL_OK and *payload_out set, or that MAGCAL_ERR_PERSIST_* code. */
magcal_status_t magcal_persist_open(const uint8_t *buf, uint32_t len, uint8_t model, uint8_t scalar,
                                    const magcal_persist_meaning_t *meaning, uint32_t payload,
                                    const uint8_t **payload_out);

/* The estimate payload of both filters: x[n], then the lower triangle of
 * the n x n row-major matrix m row by row, elements of elem bytes, then the
 * meaning block, then the u32 used-sample count. Its size, and the writer
 * of all but the count (returns the position of the count). */
uint32_t magcal_persist_estimate_bytes(uint32_t n, uint32_t elem);
uint8_t *magcal_persist_put_estimate(uint8_t *p, const void *x, const void *m, uint32_t n, uint32_t elem,
                                     const magcal_persist_meaning_t *meaning);

/* Native-order u32 at p (any alignment). */
void magcal_persist_put_u32(uint8_t *p, uint32_t v);
uint32_t magcal_persist_get_u32(const uint8_t *p);

#endif /* MAGCAL_PERSIST_H */
