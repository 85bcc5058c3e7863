/* SPDX-License-Identifier: Apache-2.0 */
/* The saved-buffer format of every filter, at byte level: header, payload
 * bytes, CRC-32. Integer only; each filter writes its own payload between
 * magcal_persist_begin and magcal_persist_end and reads it back after
 * magcal_persist_open (src/magcal_save.c, src/magcal_q31.c).
 *
 * Layout (native byte order): a 16-byte header {"MCAL", u16 version,
 * u8 model, u8 scalar code, u16 byte-order mark 0x0102, u16 reserved,
 * u32 payload bytes}, the payload, the CRC-32 (IEEE 802.3, reflected) of
 * header and payload. */
#ifndef MAGCAL_PERSIST_H
#define MAGCAL_PERSIST_H

#include <stdint.h>

#include "magcal/magcal_status.h"

#define MAGCAL_PERSIST_FORMAT_VERSION 1u
#define MAGCAL_PERSIST_HEADER_BYTES 16u
#define MAGCAL_PERSIST_CRC_BYTES 4u
/* Scalar codes: the float filters write sizeof(magcal_real_t) (4, 8), as
 * format version 1 always did; the fixed-point filter its own code. */
#define MAGCAL_PERSIST_SCALAR_Q31 0x31u

/* Bytes of a buffer with this payload. */
uint32_t magcal_persist_size(uint32_t payload);

/* Write the header into buf (len bytes available) and return the payload
 * position in *payload_out: MAGCAL_OK or MAGCAL_ERR_PERSIST_SPACE. */
magcal_status_t magcal_persist_begin(uint8_t *buf, uint32_t len, uint8_t model, uint8_t scalar, uint32_t payload,
                                     uint8_t **payload_out);

/* Append the CRC after the payload (as given to magcal_persist_begin). */
void magcal_persist_end(uint8_t *buf, uint32_t payload);

/* Check a buffer against the expected model, scalar code and payload size,
 * in this order: length of the header (TRUNCATED), magic (FORMAT), version
 * (VERSION), scalar and byte order (FORMAT), model (MODEL), payload size
 * (FORMAT), length (TRUNCATED), CRC (CRC). MAGCAL_OK and *payload_out
 * set, or that MAGCAL_ERR_PERSIST_* code. */
magcal_status_t magcal_persist_open(const uint8_t *buf, uint32_t len, uint8_t model, uint8_t scalar,
                                    uint32_t payload, const uint8_t **payload_out);

/* Native-order u32 at p (any alignment). */
void magcal_persist_put_u32(uint8_t *p, uint32_t v);
uint32_t magcal_persist_get_u32(const uint8_t *p);

#endif /* MAGCAL_PERSIST_H */
