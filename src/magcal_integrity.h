/* SPDX-License-Identifier: Apache-2.0 */
/* Memory-upset protection at byte level, for every filter: the Fletcher
 * checksums over protected blocks, the magic word that tolerates a few
 * flipped bits, and the recovery policy constants. Integer only; the
 * filters decide what each checksum covers (src/magcal_guard.c for the
 * float filter, src/magcal_q31.c for the fixed-point one). */
#ifndef MAGCAL_INTEGRITY_H
#define MAGCAL_INTEGRITY_H

#include <stddef.h>
#include <stdint.h>

/* A magic word with up to this many flipped bits is an upset, not an
 * uninitialised object (a zeroed object differs in every set bit). */
#define MAGCAL_MAGIC_MAX_FLIPS 3
/* Variance inflation of a recovered checkpoint: its age is unknown. */
#define MAGCAL_RECOVERY_INFLATION 4

/* The float filter verifies the checksums of its configuration copy and
 * derived constants (which never change) at the start of every step whose
 * sample counter is a multiple of this, before every checkpoint, and in
 * every accessor; the estimate at every step. A power of two, so the schedule
 * holds across the counter's wrap-around and after an upset of the counter
 * (docs/reliability.md, "Checks on a schedule"). */
#define MAGCAL_CONFIG_CHECK_INTERVAL 16u

/* The stored "integrity checking on" flag: every bit set, so that a single
 * flip leaves it non-zero (on). */
#define MAGCAL_INTEGRITY_ON 0xFFu

/* Fletcher-style sums s1 = sum w_i, s2 = sum s1_i (mod 2^32) over 32-bit
 * words: start, add blocks (a trailing partial word is not summed),
 * compare. */
void magcal_sum_start(uint32_t sum[2]);
void magcal_sum_add(uint32_t sum[2], const void *data, size_t bytes);
/* Add the lower triangle of the row-major n x n matrix m of elem-byte
 * entries, row by row (the same as one magcal_sum_add per row). */
void magcal_sum_add_lower(uint32_t sum[2], const void *m, size_t n, size_t elem);
int magcal_sum_equal(const uint32_t a[2], const uint32_t b[2]);
/* Start and add one block: the checksum of that block alone. */
void magcal_sum_block(uint32_t sum[2], const void *data, size_t bytes);

/* Join to a running sum a block of `words` words summed on its own from
 * {0, 0} (e.g. while it was written): the same result as adding the block
 * to the running sum, since s1' = s1 + S1 and s2' = s2 + words s1 + S2
 * (mod 2^32). */
void magcal_sum_join(uint32_t sum[2], const uint32_t block[2], size_t words);

/* 1 if magic is expected with at most MAGCAL_MAGIC_MAX_FLIPS bits flipped. */
int magcal_magic_ok(uint32_t magic, uint32_t expected);
/* As magcal_magic_ok, and repair the word. */
int magcal_magic_repair(uint32_t *magic, uint32_t expected);

#endif /* MAGCAL_INTEGRITY_H */
