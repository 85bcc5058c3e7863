/* SPDX-License-Identifier: Apache-2.0 */
/* The one status vocabulary (magcal/magcal_status.h): every code of the list
 * has its own value, in the range of its group, and its own name; every
 * flag is one bit with its own name; the batch and IGRF functions name
 * codes exactly as magcal_status_str. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include <cmocka.h>

#include "magcal/magcal_batch.h"
#include "magcal/magcal_igrf.h"
#include "magcal/magcal_status.h"

typedef struct {
    int value;
    const char *name;
} code_t;

#define CODE_ROW(name, value) {(value), #name},
static const code_t k_codes[] = {MAGCAL_STATUS_LIST(CODE_ROW)};
#undef CODE_ROW
#define N_CODES (sizeof(k_codes) / sizeof(k_codes[0]))

/* The documented ranges: the prefix of the name gives the range. */
typedef struct {
    const char *prefix;
    int lo, hi;
} range_t;

static const range_t k_ranges[] = {
    {"MAGCAL_OK", 0, 0},
    {"MAGCAL_ERR_CFG_", -39, -10},
    {"MAGCAL_ERR_LOAD_", -69, -60},
    {"MAGCAL_ERR_PERSIST_", -79, -70},
    {"MAGCAL_ERR_", -9, -1},
    {"MAGCAL_REJ_", -59, -40},
    {"MAGCAL_BATCH_ERR_", -89, -80},
    {"MAGCAL_IGRF_ERR_", -99, -90},
};

static void test_every_code_named_once(void **state)
{
    (void)state;
    assert_true(N_CODES > 50u);
    for (size_t i = 0; i < N_CODES; ++i) {
        const char *name = magcal_status_str((magcal_status_t)k_codes[i].value);
        assert_string_equal(name, k_codes[i].name);
        /* one byte on short-enum ABIs */
        assert_true(k_codes[i].value >= -128 && k_codes[i].value <= 127);
        for (size_t j = 0; j < i; ++j) {
            assert_int_not_equal(k_codes[i].value, k_codes[j].value);
            assert_string_not_equal(k_codes[i].name, k_codes[j].name);
        }
    }
}

static void test_codes_in_their_range(void **state)
{
    (void)state;
    for (size_t i = 0; i < N_CODES; ++i) {
        int found = 0;
        for (size_t r = 0; r < sizeof(k_ranges) / sizeof(k_ranges[0]) && !found; ++r) {
            if (strncmp(k_codes[i].name, k_ranges[r].prefix, strlen(k_ranges[r].prefix)) == 0) {
                found = 1;
                if (k_codes[i].value < k_ranges[r].lo || k_codes[i].value > k_ranges[r].hi) {
                    fail_msg("%s = %d outside [%d, %d]", k_codes[i].name, k_codes[i].value, k_ranges[r].lo,
                             k_ranges[r].hi);
                }
            }
        }
        if (!found) {
            fail_msg("%s has no documented range", k_codes[i].name);
        }
    }
}

static void test_unknown_and_aliases(void **state)
{
    (void)state;
    for (int v = -128; v <= 127; ++v) {
        int listed = 0;
        for (size_t i = 0; i < N_CODES; ++i) {
            listed |= (k_codes[i].value == v);
        }
        if (!listed) {
            assert_string_equal(magcal_status_str((magcal_status_t)v), "MAGCAL_UNKNOWN");
        }
    }
    assert_int_equal(MAGCAL_IGRF_OK, MAGCAL_OK);
    assert_int_equal(MAGCAL_IGRF_ERR_NULL, MAGCAL_ERR_NULL);
    for (size_t i = 0; i < N_CODES; ++i) {
        const magcal_status_t st = (magcal_status_t)k_codes[i].value;
        assert_string_equal(magcal_batch_status_str(st), k_codes[i].name);
        assert_string_equal(magcal_igrf_status_str(st), k_codes[i].name);
    }
}

static void test_reject_index(void **state)
{
    (void)state;
    int seen[MAGCAL_REJECT_COUNT] = {0};
    for (size_t i = 0; i < N_CODES; ++i) {
        const int idx = magcal_reject_index((magcal_status_t)k_codes[i].value);
        const int is_rej = strncmp(k_codes[i].name, "MAGCAL_REJ_", 11) == 0;
        if (is_rej) {
            assert_true(idx >= 0 && idx < MAGCAL_REJECT_COUNT);
            assert_int_equal(seen[idx], 0);
            seen[idx] = 1;
        } else {
            assert_int_equal(idx, -1);
        }
    }
}

typedef struct {
    uint32_t bit;
    const char *name;
} flag_t;

#define FLAG_ROW(name) {(name), #name},
static const flag_t k_flags[] = {MAGCAL_FLAG_LIST(FLAG_ROW)};
#undef FLAG_ROW
#define N_FLAGS (sizeof(k_flags) / sizeof(k_flags[0]))

static void test_every_flag_named_once(void **state)
{
    (void)state;
    uint32_t all = 0u;
    assert_int_equal(N_FLAGS, 11);
    for (size_t i = 0; i < N_FLAGS; ++i) {
        const uint32_t b = k_flags[i].bit;
        assert_true(b != 0u && (b & (b - 1u)) == 0u); /* one bit */
        assert_int_equal(all & b, 0u);                 /* distinct */
        all |= b;
        assert_string_equal(magcal_flag_str(b), k_flags[i].name);
        for (size_t j = 0; j < i; ++j) {
            assert_string_not_equal(k_flags[i].name, k_flags[j].name);
        }
    }
    for (int s = 0; s < 32; ++s) {
        const uint32_t b = 1u << s;
        if ((all & b) == 0u) {
            assert_string_equal(magcal_flag_str(b), "MAGCAL_FLAG_UNKNOWN");
        }
    }
    assert_string_equal(magcal_flag_str(0u), "MAGCAL_FLAG_UNKNOWN");
    assert_string_equal(magcal_flag_str(MAGCAL_FLAG_CONVERGED | MAGCAL_FLAG_CAL_VALID), "MAGCAL_FLAG_UNKNOWN");
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_every_code_named_once), cmocka_unit_test(test_codes_in_their_range),
        cmocka_unit_test(test_unknown_and_aliases),   cmocka_unit_test(test_reject_index),
        cmocka_unit_test(test_every_flag_named_once),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
