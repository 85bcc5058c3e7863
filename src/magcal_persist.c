/* SPDX-License-Identifier: Apache-2.0 */
/* Framing of saved buffers: header, CRC-32, byte packing
 * (src/magcal_persist.h). Integer only. */
#include "magcal_persist.h"

#include <string.h>

static const uint8_t persist_magic[4] = {(uint8_t)'M', (uint8_t)'C', (uint8_t)'A', (uint8_t)'L'};
#define PERSIST_BOM 0x0102u
#define CRC32_POLY_REFLECTED 0xEDB88320u

/* CRC-32 (IEEE 802.3, reflected, initial and final xor 0xFFFFFFFF), bitwise:
 * saving is rare, so no 1 KB table. */
static uint32_t crc32(const uint8_t *p, uint32_t len)
{
    uint32_t crc = 0xFFFFFFFFu;
    for (uint32_t i = 0; i < len; ++i) {
        crc ^= p[i];
        for (int b = 0; b < 8; ++b) {
            crc = (crc >> 1) ^ (CRC32_POLY_REFLECTED & (0u - (crc & 1u)));
        }
    }
    return ~crc;
}

static void put_u16(uint8_t *p, uint16_t v)
{
    memcpy(p, &v, sizeof(v));
}

static uint16_t get_u16(const uint8_t *p)
{
    uint16_t v;
    memcpy(&v, p, sizeof(v));
    return v;
}

void magcal_persist_put_u32(uint8_t *p, uint32_t v)
{
    memcpy(p, &v, sizeof(v));
}

uint32_t magcal_persist_get_u32(const uint8_t *p)
{
    uint32_t v;
    memcpy(&v, p, sizeof(v));
    return v;
}

uint32_t magcal_persist_hash(uint32_t h, const void *data, uint32_t bytes)
{
    const uint8_t *p = (const uint8_t *)data;
    uint32_t v = h;
    for (uint32_t i = 0; i < bytes; ++i) {
        v ^= p[i];
        v *= 16777619u; /* the FNV-1a 32-bit prime */
    }
    return v;
}

uint32_t magcal_persist_estimate_bytes(uint32_t n, uint32_t elem)
{
    return (n + n * (n + 1u) / 2u) * elem + MAGCAL_PERSIST_MEANING_BYTES + (uint32_t)sizeof(uint32_t);
}

uint8_t *magcal_persist_put_estimate(uint8_t *p, const void *x, const void *m, uint32_t n, uint32_t elem,
                                     const magcal_persist_meaning_t *meaning)
{
    const uint8_t *rows = (const uint8_t *)m;
    uint8_t *q = p;
    memcpy(q, x, (size_t)n * elem);
    q += (size_t)n * elem;
    for (uint32_t i = 0; i < n; ++i) {
        memcpy(q, rows + (size_t)i * n * elem, (size_t)(i + 1u) * elem);
        q += (size_t)(i + 1u) * elem;
    }
    magcal_persist_put_u32(q, meaning->field_norm_mnT);
    magcal_persist_put_u32(q + 4, meaning->duty_lag);
    magcal_persist_put_u32(q + 8, meaning->config_hash);
    return q + MAGCAL_PERSIST_MEANING_BYTES;
}

uint32_t magcal_persist_size(uint32_t payload)
{
    return MAGCAL_PERSIST_HEADER_BYTES + payload + MAGCAL_PERSIST_CRC_BYTES;
}

magcal_status_t magcal_persist_begin(uint8_t *buf, uint32_t len, uint8_t model, uint8_t scalar, uint32_t payload,
                                     uint8_t **payload_out)
{
    if (len < magcal_persist_size(payload)) {
        return MAGCAL_ERR_PERSIST_SPACE;
    }
    /* header: magic, version, model, scalar, byte-order mark, reserved, payload bytes */
    memcpy(buf, persist_magic, sizeof(persist_magic));
    put_u16(buf + 4, (uint16_t)MAGCAL_PERSIST_FORMAT_VERSION);
    buf[6] = model;
    buf[7] = scalar;
    put_u16(buf + 8, (uint16_t)PERSIST_BOM);
    put_u16(buf + 10, 0u);
    magcal_persist_put_u32(buf + 12, payload);
    *payload_out = buf + MAGCAL_PERSIST_HEADER_BYTES;
    return MAGCAL_OK;
}

void magcal_persist_end(uint8_t *buf, uint32_t payload)
{
    const uint32_t body = MAGCAL_PERSIST_HEADER_BYTES + payload;
    magcal_persist_put_u32(buf + body, crc32(buf, body));
}

magcal_status_t magcal_persist_open(const uint8_t *buf, uint32_t len, uint8_t model, uint8_t scalar,
                                    const magcal_persist_meaning_t *meaning, uint32_t payload,
                                    const uint8_t **payload_out)
{
    if (len < MAGCAL_PERSIST_HEADER_BYTES) {
        return MAGCAL_ERR_PERSIST_TRUNCATED;
    }
    if (memcmp(buf, persist_magic, sizeof(persist_magic)) != 0) {
        return MAGCAL_ERR_PERSIST_FORMAT;
    }
    if (get_u16(buf + 4) != MAGCAL_PERSIST_FORMAT_VERSION) {
        return MAGCAL_ERR_PERSIST_VERSION;
    }
    if (buf[7] != scalar || get_u16(buf + 8) != PERSIST_BOM) {
        return MAGCAL_ERR_PERSIST_FORMAT;
    }
    if (buf[6] != model) {
        return MAGCAL_ERR_PERSIST_MODEL;
    }
    if (magcal_persist_get_u32(buf + 12) != payload) {
        return MAGCAL_ERR_PERSIST_FORMAT;
    }
    const uint32_t body = MAGCAL_PERSIST_HEADER_BYTES + payload;
    if (len < body + MAGCAL_PERSIST_CRC_BYTES) {
        return MAGCAL_ERR_PERSIST_TRUNCATED;
    }
    if (crc32(buf, body) != magcal_persist_get_u32(buf + body)) {
        return MAGCAL_ERR_PERSIST_CRC;
    }
    /* the meaning block sits before the used-sample count, at the end */
    const uint8_t *m = buf + body - sizeof(uint32_t) - MAGCAL_PERSIST_MEANING_BYTES;
    if (magcal_persist_get_u32(m) != meaning->field_norm_mnT || magcal_persist_get_u32(m + 4) != meaning->duty_lag ||
        magcal_persist_get_u32(m + 8) != meaning->config_hash) {
        return MAGCAL_ERR_PERSIST_CONFIG;
    }
    *payload_out = buf + MAGCAL_PERSIST_HEADER_BYTES;
    return MAGCAL_OK;
}
