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
 * memcpy so the bytes of any type can be summed. Four words per pass (the
 * same sums in the same order: s1 += w_i; s2 += s1): the step verifies and
 * seals its estimate every time, and the loop overhead was half of it. */
static void sum_words(uint32_t *s1, uint32_t *s2, const unsigned char *p, size_t bytes)
{
    const size_t word = sizeof(uint32_t);
    uint32_t a = *s1, b = *s2;
    size_t i = 0u;
    for (; i + 4u * word <= bytes; i += 4u * word) {
        uint32_t w0, w1, w2, w3;
        memcpy(&w0, p + i, word);
        memcpy(&w1, p + i + word, word);
        memcpy(&w2, p + i + 2u * word, word);
        memcpy(&w3, p + i + 3u * word, word);
        a += w0;
        b += a;
        a += w1;
        b += a;
        a += w2;
        b += a;
        a += w3;
        b += a;
    }
    for (; i + word <= bytes; i += word) {
        uint32_t w;
        memcpy(&w, p + i, word);
        a += w;
        b += a;
    }
    *s1 = a;
    *s2 = b;
}

void magcal_sum_add(uint32_t sum[2], const void *data, size_t bytes)
{
    sum_words(&sum[0], &sum[1], (const unsigned char *)data, bytes);
}

/* Rows are short (1 to n entries): two words per pass, without a call per
 * row. */
void magcal_sum_add_lower(uint32_t sum[2], const void *m, size_t n, size_t elem)
{
    const unsigned char *p = (const unsigned char *)m;
    const size_t word = sizeof(uint32_t);
    uint32_t a = sum[0], b = sum[1];
    for (size_t i = 0u; i < n; ++i) {
        const unsigned char *q = p + i * n * elem;
        const unsigned char *const end = q + ((i + 1u) * elem / word) * word;
        for (; q + 2u * word <= end; q += 2u * word) {
            uint32_t w0, w1;
            memcpy(&w0, q, word);
            memcpy(&w1, q + word, word);
            a += w0;
            b += a;
            a += w1;
            b += a;
        }
        if (q < end) {
            uint32_t w;
            memcpy(&w, q, word);
            a += w;
            b += a;
        }
    }
    sum[0] = a;
    sum[1] = b;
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

void magcal_sum_join(uint32_t sum[2], const uint32_t block[2], size_t words)
{
    sum[1] += (uint32_t)words * sum[0] + block[1];
    sum[0] += block[0];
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
