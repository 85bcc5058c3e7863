/* SPDX-License-Identifier: Apache-2.0 */
/* Ground to flight (issue 17): host_sim replay on examples/bdot/bdot.csv
 * with --uplink (float and double) and --c-init, run at build time
 * (test/replay/CMakeLists.txt). Built for both flavours: the buffer of this
 * flavour's scalar type is restored by magcal_restore into a filter
 * configured as the target and gives the replay's estimate and sigmas
 * (summary.json); a filter configured otherwise refuses it; the C
 * initialiser, included here with the project's warning flags, holds the
 * same values and loads into the filter. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>

#include "magcal/magcal.h"
#include "magcal_ground_cal.h"

#define BUF_MAX 4096
#define JSON_MAX 65536
#define OTHER_NORM_NT 45000.0
/* Relative agreement: summary.json has 10 significant digits; a float32
 * buffer holds the normalised state and covariance rounded to float. */
#define REL_TOL (sizeof(magcal_real_t) == sizeof(float) ? 4e-6 : 1e-8)

static magcal_filter_t filt;
static uint8_t buf[BUF_MAX];
static char json[JSON_MAX];

static uint32_t read_bin(const char *name)
{
    char path[512];
    snprintf(path, sizeof path, "%s/%s", RT_UPLINK_DIR, name);
    FILE *f = fopen(path, "rb");
    assert_non_null(f);
    const size_t n = fread(buf, 1, sizeof buf, f);
    fclose(f);
    assert_true(n > 0 && n < sizeof buf);
    return (uint32_t)n;
}

static const char *own_buffer(void)
{
    return sizeof(magcal_real_t) == sizeof(float) ? "bdot_f32.bin" : "bdot_f64.bin";
}

static const char *other_buffer(void)
{
    return sizeof(magcal_real_t) == sizeof(float) ? "bdot_f64.bin" : "bdot_f32.bin";
}

static void read_summary(void)
{
    FILE *f = fopen(RT_UPLINK_DIR "/out/summary.json", "rb");
    assert_non_null(f);
    const size_t n = fread(json, 1, sizeof json - 1, f);
    fclose(f);
    json[n] = '\0';
}

/* The numbers of the first "key": (an array, nested arrays flattened). */
static int json_numbers(const char *key, double *out, int max)
{
    char pat[64];
    snprintf(pat, sizeof pat, "\"%s\":", key);
    const char *p = strstr(json, pat);
    assert_non_null(p);
    p += strlen(pat);
    int n = 0;
    int depth = 0;
    do {
        while (*p == ' ' || *p == ',') {
            ++p;
        }
        if (*p == '[') {
            ++depth;
            ++p;
        } else if (*p == ']') {
            --depth;
            ++p;
        } else {
            char *end = NULL;
            const double v = strtod(p, &end);
            assert_true(end != p && n < max);
            out[n++] = v;
            p = end;
        }
    } while (depth > 0);
    return n;
}

static void assert_close(double got, double want, const char *what, int i)
{
    const double tol = REL_TOL * fabs(want) + 1e-12;
    if (!(fabs(got - want) <= tol)) {
        fail_msg("%s[%d]: %.10g, expected %.10g", what, i, got, want);
    }
}

static void init_target(int model, uint8_t lag, double norm)
{
    magcal_config_t cfg;
    assert_int_equal(magcal_config_default(&cfg, (magcal_model_t)model), MAGCAL_OK);
    cfg.duty_lag = lag;
    cfg.field_norm_nT = (magcal_real_t)norm;
    assert_int_equal(magcal_init(&filt, &cfg), MAGCAL_OK);
}

/* Estimate and sigmas of filt against summary.json. */
static void assert_summary_estimate(void)
{
    read_summary();
    magcal_estimate_t e;
    assert_int_equal(magcal_get_estimate(&filt, &e), MAGCAL_OK);
    double v[9];
    assert_int_equal(json_numbers("bias_nT", v, 9), 3);
    for (int i = 0; i < 3; ++i) {
        assert_close((double)e.bias_nT[i], v[i], "bias_nT", i);
    }
    assert_int_equal(json_numbers("bias_sigma_nT", v, 9), 3);
    for (int i = 0; i < 3; ++i) {
        assert_close((double)e.bias_sigma_nT[i], v[i], "bias_sigma_nT", i);
    }
    assert_int_equal(json_numbers("D", v, 9), 6);
    for (int i = 0; i < 6; ++i) {
        assert_close((double)e.D[i], v[i], "D", i);
    }
    assert_int_equal(json_numbers("D_sigma", v, 9), 6);
    for (int i = 0; i < 6; ++i) {
        assert_close((double)e.D_sigma[i], v[i], "D_sigma", i);
    }
    assert_int_equal(json_numbers("K_nT", v, 9), 9);
    for (int i = 0; i < 9; ++i) {
        assert_close((double)e.K_nT[i / 3][i % 3], v[i], "K_nT", i);
    }
    assert_int_equal(json_numbers("K_sigma_nT", v, 9), 9);
    for (int i = 0; i < 9; ++i) {
        assert_close((double)e.K_sigma_nT[i / 3][i % 3], v[i], "K_sigma_nT", i);
    }
}

static void test_summary_is_model_18(void **state)
{
    (void)state;
    read_summary();
    double v[2];
    assert_int_equal(json_numbers("model", v, 2), 1);
    assert_int_equal((int)v[0], (int)MAGCAL_GROUND_N);
    assert_int_equal(json_numbers("lag", v, 2), 1);
    assert_int_equal((int)v[0], (int)MAGCAL_GROUND_DUTY_LAG);
}

static void test_restore_gives_the_replay_estimate(void **state)
{
    (void)state;
    const uint32_t len = read_bin(own_buffer());
    init_target((int)MAGCAL_GROUND_N, (uint8_t)MAGCAL_GROUND_DUTY_LAG, 50000.0);
    assert_int_equal(magcal_save_size(&filt), len);
    assert_int_equal(magcal_restore(&filt, buf, len), MAGCAL_OK);
    assert_summary_estimate();
    /* and the covariance is the C initialiser's */
    static magcal_real_t cov[MAGCAL_GROUND_N * MAGCAL_GROUND_N];
    assert_int_equal(magcal_get_covariance(&filt, cov, MAGCAL_GROUND_N * MAGCAL_GROUND_N), MAGCAL_OK);
    for (uint32_t i = 0; i < MAGCAL_GROUND_N; ++i) {
        const double s = sqrt((double)magcal_ground_cov[i * MAGCAL_GROUND_N + i]);
        for (uint32_t j = 0; j < MAGCAL_GROUND_N; ++j) {
            const double sj = sqrt((double)magcal_ground_cov[j * MAGCAL_GROUND_N + j]);
            const double tol = 10.0 * REL_TOL * s * sj;
            const double d = (double)cov[i * MAGCAL_GROUND_N + j] - (double)magcal_ground_cov[i * MAGCAL_GROUND_N + j];
            if (!(fabs(d) <= tol)) {
                fail_msg("cov[%u][%u]", (unsigned)i, (unsigned)j);
            }
        }
    }
}

static void test_other_target_refuses(void **state)
{
    (void)state;
    const uint32_t len = read_bin(own_buffer());
    init_target((int)MAGCAL_GROUND_N, (uint8_t)MAGCAL_GROUND_DUTY_LAG, OTHER_NORM_NT);
    assert_int_equal(magcal_restore(&filt, buf, len), MAGCAL_ERR_PERSIST_CONFIG);
    init_target((int)MAGCAL_GROUND_N, (uint8_t)(1u - MAGCAL_GROUND_DUTY_LAG), 50000.0);
    assert_int_equal(magcal_restore(&filt, buf, len), MAGCAL_ERR_PERSIST_CONFIG);
    init_target(12, (uint8_t)MAGCAL_GROUND_DUTY_LAG, 50000.0);
    assert_int_equal(magcal_restore(&filt, buf, len), MAGCAL_ERR_PERSIST_MODEL);
    /* the buffer of the other scalar type */
    const uint32_t len2 = read_bin(other_buffer());
    init_target((int)MAGCAL_GROUND_N, (uint8_t)MAGCAL_GROUND_DUTY_LAG, 50000.0);
    assert_int_equal(magcal_restore(&filt, buf, len2), MAGCAL_ERR_PERSIST_FORMAT);
    /* a damaged buffer */
    const uint32_t len3 = read_bin(own_buffer());
    buf[MAGCAL_GROUND_N] ^= 0x10u;
    assert_int_equal(magcal_restore(&filt, buf, len3), MAGCAL_ERR_PERSIST_CRC);
}

/* --uplink-norm: the buffer for a target with another field_norm_nT holds
 * the same physical estimate (float32 only: written with the default scalar). */
static void test_other_norm_target(void **state)
{
    (void)state;
    const uint32_t len = read_bin("bdot_f32_norm45k.bin");
    init_target((int)MAGCAL_GROUND_N, (uint8_t)MAGCAL_GROUND_DUTY_LAG, OTHER_NORM_NT);
    if (sizeof(magcal_real_t) != sizeof(float)) {
        assert_int_equal(magcal_restore(&filt, buf, len), MAGCAL_ERR_PERSIST_FORMAT);
        return;
    }
    assert_int_equal(magcal_restore(&filt, buf, len), MAGCAL_OK);
    assert_summary_estimate();
    init_target((int)MAGCAL_GROUND_N, (uint8_t)MAGCAL_GROUND_DUTY_LAG, 50000.0);
    assert_int_equal(magcal_restore(&filt, buf, len), MAGCAL_ERR_PERSIST_CONFIG);
}

/* The C initialiser: summary.json's values, and it loads. */
static void test_c_initialiser(void **state)
{
    (void)state;
    read_summary();
    double v[9];
    assert_int_equal(json_numbers("bias_nT", v, 9), 3);
    for (int i = 0; i < 3; ++i) {
        assert_close((double)magcal_ground_cal.bias_nT[i], v[i], "c-init bias_nT", i);
    }
    assert_int_equal(json_numbers("D", v, 9), 6);
    for (int i = 0; i < 6; ++i) {
        assert_close((double)magcal_ground_cal.D[i], v[i], "c-init D", i);
    }
    assert_int_equal(json_numbers("K_nT", v, 9), 9);
    for (int i = 0; i < 9; ++i) {
        assert_close((double)magcal_ground_cal.K_nT[i / 3][i % 3], v[i], "c-init K_nT", i);
    }
    double s[9];
    assert_int_equal(json_numbers("bias_sigma_nT", s, 9), 3);
    assert_int_equal(json_numbers("D_sigma", s + 3, 6), 6);
    for (int i = 0; i < 9; ++i) {
        assert_close(sqrt((double)magcal_ground_cov[(uint32_t)i * (MAGCAL_GROUND_N + 1u)]), s[i], "c-init sigma", i);
    }
    init_target((int)MAGCAL_GROUND_MODEL, (uint8_t)MAGCAL_GROUND_DUTY_LAG, 50000.0);
    assert_int_equal(
        magcal_load_covariance(&filt, &magcal_ground_cal, magcal_ground_cov, MAGCAL_GROUND_N * MAGCAL_GROUND_N),
        MAGCAL_OK);
    assert_summary_estimate();
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_summary_is_model_18),  cmocka_unit_test(test_restore_gives_the_replay_estimate),
        cmocka_unit_test(test_other_target_refuses), cmocka_unit_test(test_other_norm_target),
        cmocka_unit_test(test_c_initialiser),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
