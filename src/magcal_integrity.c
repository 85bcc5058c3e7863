/* SPDX-License-Identifier: Apache-2.0 */
/* Checksums and the upset-tolerant magic word (src/magcal_integrity.h).
 * Integer only. */
#include "magcal_integrity.h"

#include <string.h>

#define SUM_SEED_1 0x6D63616Cu /* non-zero seeds: an all-zero block does not sum to zero */
#define SUM_SEED_2 0x17u

void magcal_sum_start(uint32_t sum[2])
{
    sum[0] = SUM_SEED_1;
    sum[1] = SUM_SEED_2;
}

/* Any single flipped bit changes s1, and a pair of flips that cancels in s1
 * changes s2 unless the words are 2^(32-b) apart. Words are read with
 * memcpy so the bytes of any type can be summed. */
void magcal_sum_add(uint32_t sum[2], const void *data, size_t bytes)
{
    const unsigned char *p = (const unsigned char *)data;
    uint32_t s1 = sum[0], s2 = sum[1];
    for (size_t i = 0; i + sizeof(uint32_t) <= bytes; i += sizeof(uint32_t)) {
        uint32_t w;
        memcpy(&w, p + i, sizeof(w));
        s1 += w;
        s2 += s1;
    }
    sum[0] = s1;
    sum[1] = s2;
}

int magcal_sum_equal(const uint32_t a[2], const uint32_t b[2])
{
    return a[0] == b[0] && a[1] == b[1];
}

void magcal_sum_block(uint32_t sum[2], const void *data, size_t bytes)
{
    magcal_sum_start(sum);
    magcal_sum_add(sum, data, bytes);
}

int magcal_magic_ok(uint32_t magic, uint32_t expected)
{
    uint32_t d = magic ^ expected;
    int flips = 0;
    while (d != 0u && flips <= MAGCAL_MAGIC_MAX_FLIPS) {
        d &= d - 1u;
        ++flips;
    }
    return flips <= MAGCAL_MAGIC_MAX_FLIPS;
}

int magcal_magic_repair(uint32_t *magic, uint32_t expected)
{
    if (!magcal_magic_ok(*magic, expected)) {
        return 0;
    }
    *magic = expected;
    return 1;
}
