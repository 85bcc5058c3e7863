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

/* The stored "integrity checking on" flag: every bit set, so that a single
 * flip leaves it non-zero (on). */
#define MAGCAL_INTEGRITY_ON 0xFFu

/* Fletcher-style sums s1 = sum w_i, s2 = sum s1_i (mod 2^32) over 32-bit
 * words: start, add blocks (a trailing partial word is not summed),
 * compare. */
void magcal_sum_start(uint32_t sum[2]);
void magcal_sum_add(uint32_t sum[2], const void *data, size_t bytes);
int magcal_sum_equal(const uint32_t a[2], const uint32_t b[2]);
/* Start and add one block: the checksum of that block alone. */
void magcal_sum_block(uint32_t sum[2], const void *data, size_t bytes);

/* 1 if magic is expected with at most MAGCAL_MAGIC_MAX_FLIPS bits flipped. */
int magcal_magic_ok(uint32_t magic, uint32_t expected);
/* As magcal_magic_ok, and repair the word. */
int magcal_magic_repair(uint32_t *magic, uint32_t expected);

#endif /* MAGCAL_INTEGRITY_H */
