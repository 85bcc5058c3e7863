/* SPDX-License-Identifier: Apache-2.0 */
/* Every documented error status of the fixed-point filter's entry points
 * (include/magcal/magcal_q31.h) that the other tests do not produce, each
 * with what the call must leave alone: every limit of each configuration
 * field (magcal_q31_init refuses with the field's MAGCAL_ERR_CFG_* code,
 * and so does magcal_q31_recover_config, the filter unchanged), NULL
 * arguments, a filter never initialised, the saved-buffer paths with the
 * integrity check off, forged buffers with an implausible state. Branch
 * coverage of src/magcal_q31.c (tools/coverage.sh); synthetic data of
 * test/support/synth.h, fixed seed. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include <cmocka.h>

#include "magcal/magcal.h"
#include "magcal/magcal_q31.h"
#include "magcal_model.h" /* the documented limits (MAGCAL_LIM_*) */
#include "magcal_q31_math.h"
#include "synth.h"

#define N_STEPS 300
#define BUF_MAX 4096
#define Q8 256.0
#define Q16 65536
#define Q30 (1u << 30)
#define Q31_REL_MAX 214748365u /* 0.1 in Q31, rounded up: the largest valid is 0.1 */
#define SENTINEL 0x5A
#define SEED_BRANCHES 41u
#define BIAS_AS_READING_NT 2000 /* initial bias and the reading that equals it */
#define REF_REL_Q31 107374182u   /* 0.05 */
#define NOISY_CFG_NT 20u          /* configured noise; the data have 100 nT */
#define WIDE_GATE_Q16 (1000u << 16)
#define N_MISFIT 1500
#define PERSIST_HEADER 16u /* bytes before the state in a saved buffer */
#define CRC32_POLY 0xEDB88320u

static magcal_q31_filter_t filt, copy;
static uint8_t buf[BUF_MAX];

typedef void (*mutate_fn)(magcal_q31_config_t *c);

typedef struct {
    const char *what;
    mutate_fn mutate;
    magcal_status_t expect;
} cfg_case_t;

/* One function per refused configuration; the name says which limit. */
#define CASE(name, body)                                                                                               \
    static void name(magcal_q31_config_t *c)                                                                           \
    {                                                                                                                  \
        body;                                                                                                          \
    }
CASE(norm_low, c->field_norm_nT = (uint32_t)MAGCAL_LIM_FIELD_NORM_MIN_NT - 1u)
CASE(norm_high, c->field_norm_nT = (uint32_t)MAGCAL_LIM_FIELD_NORM_MAX_NT + 1u)
CASE(noise_zero, c->sensor_noise_nT[1] = 0u)
CASE(noise_high, c->sensor_noise_nT[2] = (uint32_t)MAGCAL_LIM_NOISE_MAX_NT + 1u)
CASE(ref_high, c->ref_sigma_nT = (uint32_t)MAGCAL_LIM_NOISE_MAX_NT + 1u)
CASE(ref_rel_high, c->ref_sigma_rel_q31 = Q31_REL_MAX + 1u)
CASE(gate_low, c->gate_nis_q16 = (uint32_t)Q16 - 1u)
CASE(gate_high, c->gate_nis_q16 = 10000u * (uint32_t)Q16 + 1u)
CASE(alpha_zero, c->ukf_alpha_q16 = 0)
CASE(alpha_high, c->ukf_alpha_q16 = (int32_t)MAGCAL_LIM_UKF_ALPHA_MAX * Q16 + 1)
CASE(beta_negative, c->ukf_beta_q16 = -1)
CASE(beta_high, c->ukf_beta_q16 = 16 * Q16 + 1)
CASE(kappa_high, c->ukf_kappa_q16 = 64 * Q16 + 1)
CASE(kappa_low, c->ukf_kappa_q16 = -(int32_t)c->model * Q16)
/* alpha 0.5, kappa 0: lambda = alpha^2 (n + kappa) - n < 0 */
CASE(lambda_negative, c->ukf_alpha_q16 = Q16 / 2)
/* alpha 2, beta 0: Wc0 = lambda / (n + lambda) + 1 - alpha^2 + beta < 0 */
CASE(wc0_negative, c->ukf_alpha_q16 = 2 * Q16; c->ukf_beta_q16 = 0)
CASE(bias_sigma_zero, c->init_bias_sigma_nT = 0u)
CASE(bias_sigma_norm, c->init_bias_sigma_nT = c->field_norm_nT)
CASE(d_sigma_zero, c->init_d_sigma_q30 = 0u)
CASE(d_sigma_one, c->init_d_sigma_q30 = Q30)
CASE(k_sigma_zero, c->init_k_sigma_nT = 0u)
CASE(k_sigma_norm, c->init_k_sigma_nT = c->field_norm_nT)
CASE(max_bias_zero, c->max_bias_nT = 0u)
CASE(max_bias_high, c->max_bias_nT = 4u * c->field_norm_nT + 1u)
CASE(max_k_zero, c->max_k_nT = 0u)
CASE(max_k_high, c->max_k_nT = 4u * c->field_norm_nT + 1u)
CASE(eig_min_zero, c->eig_min_q30 = 0u)
CASE(eig_min_one, c->eig_min_q30 = Q30)
CASE(eig_max_one, c->eig_max_q30 = Q30)
CASE(lsb_zero, c->lsb_nT_q16 = 0u)
CASE(lsb_high, c->lsb_nT_q16 = 1000u * (uint32_t)Q16 + 1u)
CASE(range_zero, c->sensor_range_counts = 0u)
CASE(range_wide, c->sensor_range_counts = 2u * c->field_norm_nT * ((uint32_t)Q16 / c->lsb_nT_q16) + 1u)
CASE(href_min_zero, c->href_min_nT = 0u)
CASE(href_min_max, c->href_min_nT = c->href_max_nT)
CASE(href_max_high, c->href_max_nT = 4u * c->field_norm_nT + 1u)
CASE(gap_zero, c->max_gap_s = 0u)
CASE(gap_high, c->max_gap_s = 1000000u + 1u)
CASE(conv_bias_zero, c->conv_bias_sigma_nT = 0u)
CASE(conv_d_zero, c->conv_d_sigma_q30 = 0u)
CASE(conv_k_zero, c->conv_k_sigma_nT = 0u)
CASE(rejects_zero, c->divergence_rejects = 0u)
CASE(inflation_zero, c->divergence_inflation = 0u)
CASE(inflation_high, c->divergence_inflation = 10000u + 1u)

static const cfg_case_t cfg_cases[] = {
    {"field_norm below", norm_low, MAGCAL_ERR_CFG_FIELD_NORM},
    {"field_norm above", norm_high, MAGCAL_ERR_CFG_FIELD_NORM},
    {"sensor_noise 0", noise_zero, MAGCAL_ERR_CFG_SENSOR_NOISE},
    {"sensor_noise above", noise_high, MAGCAL_ERR_CFG_SENSOR_NOISE},
    {"ref_sigma above", ref_high, MAGCAL_ERR_CFG_REF_SIGMA},
    {"ref_sigma_rel above", ref_rel_high, MAGCAL_ERR_CFG_REF_SIGMA},
    {"gate below 1", gate_low, MAGCAL_ERR_CFG_GATE},
    {"gate above", gate_high, MAGCAL_ERR_CFG_GATE},
    {"alpha 0", alpha_zero, MAGCAL_ERR_CFG_UKF},
    {"alpha above", alpha_high, MAGCAL_ERR_CFG_UKF},
    {"beta negative", beta_negative, MAGCAL_ERR_CFG_UKF},
    {"beta above", beta_high, MAGCAL_ERR_CFG_UKF},
    {"kappa above", kappa_high, MAGCAL_ERR_CFG_UKF},
    {"kappa = -n", kappa_low, MAGCAL_ERR_CFG_UKF},
    {"lambda negative", lambda_negative, MAGCAL_ERR_CFG_UKF},
    {"Wc0 negative", wc0_negative, MAGCAL_ERR_CFG_UKF},
    {"init_bias_sigma 0", bias_sigma_zero, MAGCAL_ERR_CFG_INITIAL_SIGMA},
    {"init_bias_sigma = norm", bias_sigma_norm, MAGCAL_ERR_CFG_INITIAL_SIGMA},
    {"init_d_sigma 0", d_sigma_zero, MAGCAL_ERR_CFG_INITIAL_SIGMA},
    {"init_d_sigma 1", d_sigma_one, MAGCAL_ERR_CFG_INITIAL_SIGMA},
    {"init_k_sigma 0", k_sigma_zero, MAGCAL_ERR_CFG_INITIAL_SIGMA},
    {"init_k_sigma = norm", k_sigma_norm, MAGCAL_ERR_CFG_INITIAL_SIGMA},
    {"max_bias 0", max_bias_zero, MAGCAL_ERR_CFG_BOUNDS},
    {"max_bias above", max_bias_high, MAGCAL_ERR_CFG_BOUNDS},
    {"max_k 0", max_k_zero, MAGCAL_ERR_CFG_BOUNDS},
    {"max_k above", max_k_high, MAGCAL_ERR_CFG_BOUNDS},
    {"eig_min 0", eig_min_zero, MAGCAL_ERR_CFG_BOUNDS},
    {"eig_min 1", eig_min_one, MAGCAL_ERR_CFG_BOUNDS},
    {"eig_max 1", eig_max_one, MAGCAL_ERR_CFG_BOUNDS},
    {"lsb 0", lsb_zero, MAGCAL_ERR_CFG_SENSOR_RANGE},
    {"lsb above", lsb_high, MAGCAL_ERR_CFG_SENSOR_RANGE},
    {"sensor_range 0", range_zero, MAGCAL_ERR_CFG_SENSOR_RANGE},
    {"range x lsb above 2 norm", range_wide, MAGCAL_ERR_CFG_SENSOR_RANGE},
    {"href_min 0", href_min_zero, MAGCAL_ERR_CFG_HREF_RANGE},
    {"href_min = href_max", href_min_max, MAGCAL_ERR_CFG_HREF_RANGE},
    {"href_max above", href_max_high, MAGCAL_ERR_CFG_HREF_RANGE},
    {"max_gap 0", gap_zero, MAGCAL_ERR_CFG_TIME},
    {"max_gap above", gap_high, MAGCAL_ERR_CFG_TIME},
    {"conv_bias_sigma 0", conv_bias_zero, MAGCAL_ERR_CFG_CONVERGENCE},
    {"conv_d_sigma 0", conv_d_zero, MAGCAL_ERR_CFG_CONVERGENCE},
    {"conv_k_sigma 0", conv_k_zero, MAGCAL_ERR_CFG_CONVERGENCE},
    {"divergence_rejects 0", rejects_zero, MAGCAL_ERR_CFG_DIVERGENCE},
    {"divergence_inflation 0", inflation_zero, MAGCAL_ERR_CFG_DIVERGENCE},
    {"divergence_inflation above", inflation_high, MAGCAL_ERR_CFG_DIVERGENCE},
};

static void to_q31(const synth_sample_t *in, magcal_q31_sample_t *out)
{
    out->t_us = in->t_us;
    for (int i = 0; i < 3; ++i) {
        out->b_counts[i] = (int32_t)lround(in->b_nT[i]);
        out->duty_q15[i] = (int32_t)lround(in->duty[i] * MAGCAL_Q31_DUTY_ONE);
    }
    out->href_nT_q8 = (uint32_t)lround(in->href_nT * Q8);
}

/* filt: model 12 after N_STEPS samples of the fixed-seed scenario. */
static void run_filter(uint8_t integrity)
{
    magcal_q31_config_t c;
    assert_int_equal(magcal_q31_config_default(&c, MAGCAL_MODEL_12), MAGCAL_OK);
    c.integrity_check = integrity;
    assert_int_equal(magcal_q31_init(&filt, &c), MAGCAL_OK);
    synth_config_t sc;
    synth_t gen;
    synth_default_config(&sc, SEED_BRANCHES, 1);
    for (int i = 0; i < 3; ++i) {
        for (int j = 0; j < 3; ++j) {
            if (i != j) {
                sc.truth.K_nT[i][j] = 0.0;
            }
        }
    }
    synth_init(&gen, &sc);
    for (int k = 0; k < N_STEPS; ++k) {
        synth_sample_t s;
        magcal_q31_sample_t m;
        synth_next(&gen, &s);
        to_q31(&s, &m);
        (void)magcal_q31_step(&filt, &m, NULL);
    }
}

static int all_bytes(const void *p, size_t n, unsigned char v)
{
    const unsigned char *b = (const unsigned char *)p;
    for (size_t i = 0; i < n; ++i) {
        if (b[i] != v) {
            return 0;
        }
    }
    return 1;
}

static void assert_same_estimate(const magcal_q31_filter_t *a, const magcal_q31_filter_t *b)
{
    magcal_q31_estimate_t ea, eb;
    assert_int_equal(magcal_q31_get_estimate(a, &ea), MAGCAL_OK);
    assert_int_equal(magcal_q31_get_estimate(b, &eb), MAGCAL_OK);
    assert_memory_equal(&ea, &eb, sizeof(ea));
}

/* Each limit refused by init with its code (and the object left
 * uninitialised), by recover_config with the same code and the filter
 * unchanged; the defaults of every model are accepted. */
static void test_config_limits(void **state)
{
    (void)state;
    run_filter(1u);
    memcpy(&copy, &filt, sizeof(copy));
    for (size_t k = 0; k < sizeof(cfg_cases) / sizeof(cfg_cases[0]); ++k) {
        for (int m = 0; m < 3; ++m) {
            const magcal_model_t model = (m == 0) ? MAGCAL_MODEL_9 : (m == 1) ? MAGCAL_MODEL_12 : MAGCAL_MODEL_18;
            magcal_q31_config_t c;
            magcal_q31_filter_t *f = &copy;
            assert_int_equal(magcal_q31_config_default(&c, model), MAGCAL_OK);
            cfg_cases[k].mutate(&c);
            magcal_q31_filter_t fresh;
            const magcal_status_t st = magcal_q31_init(&fresh, &c);
            if (st != cfg_cases[k].expect) {
                print_error("%s (model %d): %d, expected %d\n", cfg_cases[k].what, (int)model, (int)st,
                            (int)cfg_cases[k].expect);
            }
            assert_int_equal(st, cfg_cases[k].expect);
            magcal_q31_estimate_t e;
            assert_int_equal(magcal_q31_get_estimate(&fresh, &e), MAGCAL_ERR_NOT_INIT);
            if (model == MAGCAL_MODEL_12) {
                assert_int_equal(magcal_q31_recover_config(f, &c), cfg_cases[k].expect);
                assert_same_estimate(f, &filt);
                assert_memory_equal(&f->cfg, &filt.cfg, sizeof(filt.cfg));
            }
        }
    }
}

/* MAGCAL_ERR_NULL for each pointer argument, MAGCAL_ERR_NOT_INIT from a
 * zeroed object; nothing written. */
static void test_null_and_not_initialised(void **state)
{
    (void)state;
    run_filter(1u);
    const int32_t b[3] = {30000, 0, 0};
    int32_t out[3];
    magcal_q31_estimate_t est;
    magcal_counters_t cnt;
    magcal_q31_config_t c;
    assert_int_equal(magcal_q31_config_default(&c, MAGCAL_MODEL_12), MAGCAL_OK);
    assert_int_equal(magcal_q31_apply(NULL, b, NULL, out), MAGCAL_ERR_NULL);
    assert_int_equal(magcal_q31_apply(&filt, NULL, NULL, out), MAGCAL_ERR_NULL);
    assert_int_equal(magcal_q31_apply(&filt, b, NULL, NULL), MAGCAL_ERR_NULL);
    assert_int_equal(magcal_q31_get_estimate(NULL, &est), MAGCAL_ERR_NULL);
    assert_int_equal(magcal_q31_get_estimate(&filt, NULL), MAGCAL_ERR_NULL);
    assert_int_equal(magcal_q31_get_counters(NULL, &cnt), MAGCAL_ERR_NULL);
    assert_int_equal(magcal_q31_get_counters(&filt, NULL), MAGCAL_ERR_NULL);
    assert_int_equal(magcal_q31_recover_config(NULL, &c), MAGCAL_ERR_NULL);
    assert_int_equal(magcal_q31_recover_config(&filt, NULL), MAGCAL_ERR_NULL);
    uint32_t written = 1u;
    assert_int_equal(magcal_q31_save(&filt, NULL, BUF_MAX, &written), MAGCAL_ERR_NULL);
    assert_int_equal(written, 0u);
    assert_int_equal(magcal_q31_save(NULL, buf, BUF_MAX, NULL), MAGCAL_ERR_NULL);

    memset(&copy, 0, sizeof(copy));
    memset(out, SENTINEL, sizeof(out));
    memset(&cnt, SENTINEL, sizeof(cnt));
    assert_int_equal(magcal_q31_get_counters(&copy, &cnt), MAGCAL_ERR_NOT_INIT);
    assert_true(all_bytes(&cnt, sizeof(cnt), SENTINEL));
    assert_int_equal(magcal_q31_apply(&copy, b, NULL, out), MAGCAL_ERR_NOT_INIT);
    assert_true(all_bytes(out, sizeof(out), SENTINEL));
    assert_int_equal(magcal_q31_recover_config(&copy, &c), MAGCAL_ERR_NOT_INIT);
    assert_int_equal(magcal_q31_save_size(&copy), 0u);
}

/* save without the written pointer, then restore with the integrity
 * check off: the same estimate; with the check off a flipped state count
 * is still refused (MAGCAL_ERR_CORRUPT_STATE), the buffer not read. */
static void test_restore_integrity_off(void **state)
{
    (void)state;
    run_filter(0u);
    assert_int_equal(filt.cfg.integrity_check, 0u);
    memset(buf, 0, sizeof(buf));
    const uint32_t size = magcal_q31_save_size(&filt);
    assert_true(size > 0u && size <= BUF_MAX);
    assert_int_equal(magcal_q31_save(&filt, buf, BUF_MAX, NULL), MAGCAL_OK);
    memcpy(&copy, &filt, sizeof(copy));
    assert_int_equal(magcal_q31_reset(&copy), MAGCAL_OK);
    assert_int_equal(magcal_q31_restore(&copy, buf, size), MAGCAL_OK);
    magcal_q31_estimate_t a, b;
    assert_int_equal(magcal_q31_get_estimate(&filt, &a), MAGCAL_OK);
    assert_int_equal(magcal_q31_get_estimate(&copy, &b), MAGCAL_OK);
    assert_memory_equal(a.bias_nT_q8, b.bias_nT_q8, sizeof(a.bias_nT_q8));
    assert_memory_equal(a.D_q30, b.D_q30, sizeof(a.D_q30));
    assert_memory_equal(a.K_nT_q8, b.K_nT_q8, sizeof(a.K_nT_q8));

    memcpy(&copy, &filt, sizeof(copy));
    copy.k.n = 50u;
    magcal_q31_estimate_t e;
    memset(&e, SENTINEL, sizeof(e));
    assert_int_equal(magcal_q31_get_estimate(&copy, &e), MAGCAL_ERR_CORRUPT_STATE);
    assert_true(all_bytes(&e, sizeof(e), SENTINEL));
    assert_int_equal(magcal_q31_restore(&copy, buf, size), MAGCAL_ERR_CORRUPT_STATE);
    assert_int_equal(copy.k.n, 50u);
    assert_memory_equal(copy.x_q28, filt.x_q28, sizeof(filt.x_q28));
    /* and the step refuses it before any loop uses it (finding H5-1) */
    {
        magcal_q31_sample_t m;
        memset(&m, 0, sizeof(m));
        m.t_us = copy.track.t_prev_us + 1000000;
        m.b_counts[0] = 30000;
        m.b_counts[1] = 20000;
        m.b_counts[2] = -30000;
        m.href_nT_q8 = 47000u << 8;
        magcal_q31_result_t rr;
        assert_int_equal(magcal_q31_step(&copy, &m, &rr), MAGCAL_ERR_CORRUPT_STATE);
        assert_int_equal(rr.status, MAGCAL_ERR_CORRUPT_STATE);
        assert_memory_equal(copy.x_q28, filt.x_q28, sizeof(filt.x_q28));
    }

    /* recover_config with the check off keeps it off and the estimate */
    magcal_q31_config_t c;
    memcpy(&c, &filt.cfg, sizeof(c));
    memcpy(&copy, &filt, sizeof(copy));
    assert_int_equal(magcal_q31_recover_config(&copy, &c), MAGCAL_OK);
    assert_int_equal(copy.cfg.integrity_check, 0u);
    assert_memory_equal(copy.x_q28, filt.x_q28, sizeof(filt.x_q28));
}

/* The quotient t 2^k / r of magcal_q31_div and magcal_q31_div64 against
 * double over shifts k far beyond the Q formats the filter uses (the
 * result rounds to 0, or saturates with the sign of t), both signs. */
static void check_quotient(double ref, int32_t got, double rel_tol)
{
    /* beyond the int32 range by more than the rounding: saturated */
    if (ref > (double)INT32_MAX + 1.0) {
        assert_int_equal(got, INT32_MAX);
    } else if (ref < (double)INT32_MIN - 1.0) {
        assert_int_equal(got, INT32_MIN);
    } else {
        const double c = (ref > (double)INT32_MAX) ? (double)INT32_MAX : (ref < (double)INT32_MIN) ? (double)INT32_MIN : ref;
        assert_true(fabs((double)got - c) <= 1.0 + fabs(c) * rel_tol);
    }
}

static void test_div_extreme_shifts(void **state)
{
    (void)state;
    const uint32_t r[] = {1u, 3u, 1u << 30, 0xFFFFFFFFu};
    const int32_t t32[] = {0, 1, -1, 3, -3, INT32_MAX, INT32_MIN};
    const int64_t t64[] = {0, 5, -5, (int64_t)1 << 40, -((int64_t)1 << 40), (int64_t)1 << 61, -((int64_t)1 << 61)};
    for (size_t i = 0; i < sizeof(r) / sizeof(r[0]); ++i) {
        magcal_q31_recip_t rc;
        assert_int_equal(magcal_q31_recip(r[i], &rc), 0);
        for (int k = -70; k <= 100; ++k) {
            for (size_t j = 0; j < sizeof(t32) / sizeof(t32[0]); ++j) {
                check_quotient(ldexp((double)t32[j], k) / (double)r[i], magcal_q31_div(t32[j], &rc, k), 1e-9);
            }
            for (size_t j = 0; j < sizeof(t64) / sizeof(t64[0]); ++j) {
                check_quotient(ldexp((double)t64[j], k) / (double)r[i], magcal_q31_div64(t64[j], &rc, k), 1e-8);
            }
        }
    }
}

/* A reading equal to the estimated bias: the corrected field is zero
 * (MAGCAL_REJ_NUMERIC), the estimate kept; a relative reference sigma
 * adds to the innovation's variance: the same sample gives a smaller NIS. */
static void test_zero_field_and_relative_reference(void **state)
{
    (void)state;
    magcal_q31_config_t c;
    assert_int_equal(magcal_q31_config_default(&c, MAGCAL_MODEL_9), MAGCAL_OK);
    c.init_bias_nT[0] = BIAS_AS_READING_NT;
    assert_int_equal(magcal_q31_init(&filt, &c), MAGCAL_OK);
    magcal_q31_estimate_t before, after;
    assert_int_equal(magcal_q31_get_estimate(&filt, &before), MAGCAL_OK);
    magcal_q31_sample_t m;
    memset(&m, 0, sizeof(m));
    m.t_us = 1000000;
    m.b_counts[0] = BIAS_AS_READING_NT; /* 1 nT per count */
    m.href_nT_q8 = 47000u << 8;
    magcal_q31_result_t r;
    assert_int_equal(magcal_q31_step(&filt, &m, &r), MAGCAL_REJ_NUMERIC);
    assert_int_equal(magcal_q31_get_estimate(&filt, &after), MAGCAL_OK);
    assert_memory_equal(&before, &after, sizeof(before));

    uint32_t nis[2];
    for (int k = 0; k < 2; ++k) {
        assert_int_equal(magcal_q31_config_default(&c, MAGCAL_MODEL_9), MAGCAL_OK);
        c.ref_sigma_rel_q31 = (k == 0) ? 0u : REF_REL_Q31;
        assert_int_equal(magcal_q31_init(&filt, &c), MAGCAL_OK);
        m.b_counts[0] = 30000;
        m.b_counts[1] = 20000;
        m.b_counts[2] = -30000;
        assert_int_equal(magcal_q31_step(&filt, &m, &r), MAGCAL_OK);
        nis[k] = r.nis_q16;
    }
    assert_true(nis[1] < nis[0]);
}

/* The noise misfit test of the model-fit statistics: a sensor noisier than
 * configured (100 nT against NOISY_CFG_NT, no reference error, a wide
 * gate, the noise adaptation off) raises the mean NIS above
 * fit_nis (MAGCAL_Q31_MISFIT_NOISE); with fit_nis_q16 = 0 (off) the same
 * run never sets it. */
static void test_misfit_noise_off(void **state)
{
    (void)state;
    uint32_t mismatch[2];
    for (int k = 0; k < 2; ++k) {
        magcal_q31_config_t c;
        assert_int_equal(magcal_q31_config_default(&c, MAGCAL_MODEL_9), MAGCAL_OK);
        for (int i = 0; i < 3; ++i) {
            c.sensor_noise_nT[i] = NOISY_CFG_NT;
        }
        c.ref_sigma_nT = 0u;
        c.gate_nis_q16 = WIDE_GATE_Q16; /* the misfit, not the gate, must see the noise */
        c.noise_window = 0u;            /* nor the noise adaptation learn it */
        c.fit_nis_q16 = (k == 0) ? c.fit_nis_q16 : 0u;
        assert_int_equal(magcal_q31_init(&filt, &c), MAGCAL_OK);
        synth_config_t sc;
        synth_t gen;
        synth_default_config(&sc, SEED_BRANCHES, 0);
        sc.duty_hold_s = 0.0;
        synth_init(&gen, &sc);
        for (int j = 0; j < N_MISFIT; ++j) {
            synth_sample_t s;
            magcal_q31_sample_t m;
            synth_next(&gen, &s);
            to_q31(&s, &m);
            (void)magcal_q31_step(&filt, &m, NULL);
        }
        magcal_q31_adapt_info_t info;
        assert_int_equal(magcal_q31_get_adapt(&filt, &info), MAGCAL_OK);
        assert_true(info.fit_samples >= 300u);
        mismatch[k] = info.mismatch;
    }
    assert_true((mismatch[0] & MAGCAL_Q31_MISFIT_NOISE) != 0u);
    assert_true((mismatch[1] & MAGCAL_Q31_MISFIT_NOISE) == 0u);
}

static uint32_t crc32_ref(const uint8_t *p, uint32_t len)
{
    uint32_t crc = 0xFFFFFFFFu;
    for (uint32_t i = 0; i < len; ++i) {
        crc ^= p[i];
        for (int b = 0; b < 8; ++b) {
            crc = (crc & 1u) ? (crc >> 1) ^ CRC32_POLY : crc >> 1;
        }
    }
    return ~crc;
}

/* A saved buffer whose state value x[i] is replaced (the CRC recomputed). */
static uint32_t forge_state(int i, int32_t v)
{
    const uint32_t size = magcal_q31_save_size(&filt);
    assert_true(size > PERSIST_HEADER && size <= BUF_MAX);
    assert_int_equal(magcal_q31_save(&filt, buf, BUF_MAX, NULL), MAGCAL_OK);
    /* the state is stored as it is in the filter: find it (the payload's
     * layout before it, e.g. the adaptation block, is not this test's) */
    const size_t xbytes = (size_t)filt.k.n * sizeof(int32_t);
    size_t at = PERSIST_HEADER;
    while (at + xbytes <= size && memcmp(buf + at, filt.x_q28, xbytes) != 0) {
        at += sizeof(int32_t);
    }
    assert_true(at + xbytes <= size);
    memcpy(buf + at + (size_t)i * sizeof(int32_t), &v, sizeof(v));
    const uint32_t crc = crc32_ref(buf, size - 4u);
    memcpy(buf + size - 4u, &crc, sizeof(crc));
    return size;
}

/* A forged buffer (valid CRC) with K beyond +/- max_k_nT, or with an
 * eigenvalue of I + D above eig_max: MAGCAL_ERR_PERSIST_VALUE, the filter
 * unchanged. */
static void test_restore_implausible_state(void **state)
{
    (void)state;
    run_filter(1u);
    const int32_t one_q28 = (int32_t)1 << 28;
    /* model 12: x = b (3), D (6), K diagonal (3); K of one field norm, D11 of 1.5 */
    const int idx[3] = {9, 9, 3};
    const int32_t val[3] = {one_q28, -one_q28, one_q28 + one_q28 / 2};
    for (int k = 0; k < 3; ++k) {
        const uint32_t size = forge_state(idx[k], val[k]);
        memcpy(&copy, &filt, sizeof(copy));
        assert_int_equal(magcal_q31_restore(&copy, buf, size), MAGCAL_ERR_PERSIST_VALUE);
        assert_same_estimate(&copy, &filt);
    }
    /* the same buffer unforged is restored */
    const uint32_t size = forge_state(0, filt.x_q28[0]);
    memcpy(&copy, &filt, sizeof(copy));
    assert_int_equal(magcal_q31_restore(&copy, buf, size), MAGCAL_OK);
}

/* A step of the bias seen in the raw readings (the reading test of
 * magcal_q31_step, constant duties: torquers off): the reading where the
 * step happens is out of family and rejected (MAGCAL_REJ_SPIKE); the next
 * one has the same deviation again, so it is a step of the bias:
 * MAGCAL_FLAG_BIAS_JUMP on that sample, counted in get_adapt's jumps with
 * its time and about its size. The innovation jump test is off
 * (jump_window 0) so that only the reading test can raise the flag. */
#define STEP_SEED 43u
#define STEP_NOISE_NT 10.0
#define STEP_SIZE_NT 3000.0
#define STEP_AT_S 200.0
#define STEP_SAMPLES 260
#define STEP_SIZE_TOL 0.25 /* relative: the size is estimated from two readings */
static void test_reading_step_detected(void **state)
{
    (void)state;
    magcal_q31_config_t c;
    assert_int_equal(magcal_q31_config_default(&c, MAGCAL_MODEL_9), MAGCAL_OK);
    c.jump_window = 0u;
    for (int i = 0; i < 3; ++i) {
        c.sensor_noise_nT[i] = (uint32_t)STEP_NOISE_NT;
    }
    assert_int_equal(magcal_q31_init(&filt, &c), MAGCAL_OK);
    synth_config_t sc;
    synth_t gen;
    synth_default_config(&sc, STEP_SEED, 0);
    sc.duty_hold_s = 0.0;
    for (int i = 0; i < 3; ++i) {
        sc.noise_nT[i] = STEP_NOISE_NT;
    }
    sc.step_period_s = STEP_AT_S;
    sc.step_nT = STEP_SIZE_NT;
    synth_init(&gen, &sc);
    int64_t t_step = -1, t_flag = -1, t_spike = -1;
    unsigned flags = 0u;
    double size = 0.0;
    for (int k = 0; k < STEP_SAMPLES; ++k) {
        synth_sample_t s;
        magcal_q31_sample_t m;
        synth_next(&gen, &s);
        if (t_step < 0 && fabs(s.bias_nT[0] - sc.truth.bias_nT[0]) + fabs(s.bias_nT[1] - sc.truth.bias_nT[1]) +
                                  fabs(s.bias_nT[2] - sc.truth.bias_nT[2]) >
                              1.0) {
            t_step = s.t_us;
            size = sqrt(gen.step_offset_nT[0] * gen.step_offset_nT[0] + gen.step_offset_nT[1] * gen.step_offset_nT[1] +
                        gen.step_offset_nT[2] * gen.step_offset_nT[2]);
        }
        to_q31(&s, &m);
        magcal_q31_result_t r;
        const magcal_status_t st = magcal_q31_step(&filt, &m, &r);
        if ((r.flags & MAGCAL_FLAG_BIAS_JUMP) != 0u) {
            flags++;
            t_flag = (t_flag < 0) ? s.t_us : t_flag;
        }
        if (st == MAGCAL_REJ_SPIKE && t_spike < 0) {
            t_spike = s.t_us;
        }
    }
    assert_true(t_step > 0);
    /* rejected where it happens, a step on the next reading (1 s later) */
    assert_int_equal(t_spike, t_step);
    assert_int_equal(t_flag, t_step + (int64_t)(sc.dt_s * 1e6));
    assert_int_equal(flags, 1u);
    magcal_q31_adapt_info_t info;
    assert_int_equal(magcal_q31_get_adapt(&filt, &info), MAGCAL_OK);
    assert_int_equal(info.jumps, 1u);
    assert_int_equal(info.last_jump_t_us, t_flag);
    double est = 0.0;
    for (int i = 0; i < 3; ++i) {
        est += (info.last_jump_nT_q8[i] / Q8) * (info.last_jump_nT_q8[i] / Q8);
    }
    assert_true(fabs(sqrt(est) - size) <= STEP_SIZE_TOL * size);

    /* the same data with the reading test off: no step seen, no spike */
    c.spike_threshold_q16 = 0u;
    assert_int_equal(magcal_q31_init(&filt, &c), MAGCAL_OK);
    synth_init(&gen, &sc);
    flags = 0u;
    unsigned spikes = 0u;
    for (int k = 0; k < STEP_SAMPLES; ++k) {
        synth_sample_t s;
        magcal_q31_sample_t m;
        synth_next(&gen, &s);
        to_q31(&s, &m);
        magcal_q31_result_t r;
        spikes += (magcal_q31_step(&filt, &m, &r) == MAGCAL_REJ_SPIKE);
        flags += (r.flags & MAGCAL_FLAG_BIAS_JUMP) != 0u;
    }
    assert_int_equal(flags, 0u);
    assert_int_equal(spikes, 0u);
}

/* The duty-lag evidence (get_adapt lag_evidence_q16) when the duties
 * change in the third channel only: data made with lag 0, the filter
 * configured with lag 0, so the other lag (the previous duty) explains
 * the data worse and the evidence for it goes negative; with the duties
 * never changing the two lags are the same and the evidence stays 0. */
#define LAG_SEED 44u
#define LAG_SAMPLES 600
#define LAG_KZZ_NT 1500.0
static int32_t lag_evidence_z_only(double hold_s)
{
    magcal_q31_config_t c;
    assert_int_equal(magcal_q31_config_default(&c, MAGCAL_MODEL_12), MAGCAL_OK);
    c.duty_lag = 0u;
    assert_int_equal(magcal_q31_init(&filt, &c), MAGCAL_OK);
    synth_config_t sc;
    synth_t gen;
    synth_default_config(&sc, LAG_SEED, 1);
    memset(sc.truth.K_nT, 0, sizeof(sc.truth.K_nT));
    sc.truth.K_nT[2][2] = LAG_KZZ_NT; /* only the z coil acts, on z */
    sc.duty_hold_s = hold_s;
    synth_init(&gen, &sc);
    for (int k = 0; k < LAG_SAMPLES; ++k) {
        synth_sample_t s;
        magcal_q31_sample_t m;
        synth_next(&gen, &s);
        s.duty[0] = 0.0; /* the x and y duties never change (no field: K columns 0) */
        s.duty[1] = 0.0;
        to_q31(&s, &m);
        (void)magcal_q31_step(&filt, &m, NULL);
    }
    magcal_q31_adapt_info_t info;
    assert_int_equal(magcal_q31_get_adapt(&filt, &info), MAGCAL_OK);
    assert_true(info.fit_samples > 0u);
    return info.lag_evidence_q16;
}

static void test_lag_third_channel(void **state)
{
    (void)state;
    const int32_t moving = lag_evidence_z_only(1.0); /* a new z duty every second */
    const int32_t still = lag_evidence_z_only(0.0);  /* torquers off: duties 0 throughout */
    print_message("lag evidence, z duty changing %d, duties constant %d (Q16)\n", (int)moving, (int)still);
    assert_true(moving < 0);
    assert_int_equal(still, 0);
}

/* A reading that is out of family once is a spike, not a step, when the
 * next reading cannot be judged (its duty changed: no K known) or when it
 * deviates from the extrapolation but not by the same amount (here a
 * deviation differing from the first by more than half its size): no
 * jump, the reading after it used as usual. The deviation repeated
 * exactly is a step (the control). Samples 0.5 s apart (the process noise
 * of a step shorter than a second). */
#define NS_DT_S 0.5
#define NS_AT 300
#define NS_SAMPLES 320
#define NS_FIRST_NT 600 /* above the threshold (about 390 nT at 10 nT noise) */
#define NS_SECOND_NT 320 /* the second's extra deviation, on another axis */
static uint32_t not_a_step(int variant, magcal_status_t *first, uint32_t *flagged)
{
    magcal_q31_config_t c;
    assert_int_equal(magcal_q31_config_default(&c, MAGCAL_MODEL_12), MAGCAL_OK);
    c.jump_window = 0u;
    for (int i = 0; i < 3; ++i) {
        c.sensor_noise_nT[i] = (uint32_t)STEP_NOISE_NT;
    }
    assert_int_equal(magcal_q31_init(&filt, &c), MAGCAL_OK);
    synth_config_t sc;
    synth_t gen;
    synth_default_config(&sc, STEP_SEED, 0);
    sc.duty_hold_s = 0.0;
    sc.dt_s = NS_DT_S;
    for (int i = 0; i < 3; ++i) {
        sc.noise_nT[i] = STEP_NOISE_NT;
    }
    synth_init(&gen, &sc);
    *flagged = 0u;
    for (int k = 0; k < NS_SAMPLES; ++k) {
        synth_sample_t s;
        magcal_q31_sample_t m;
        synth_next(&gen, &s);
        to_q31(&s, &m);
        if (k == NS_AT || (k == NS_AT + 1 && variant != 1)) {
            m.b_counts[0] += NS_FIRST_NT; /* 1 nT per count */
        }
        if (k == NS_AT + 1 && variant == 1) {
            m.duty_q15[0] = MAGCAL_Q31_DUTY_ONE / 2;
        }
        if (k == NS_AT + 1 && variant == 2) {
            m.b_counts[1] += NS_SECOND_NT;
        }
        magcal_q31_result_t r;
        const magcal_status_t st = magcal_q31_step(&filt, &m, &r);
        if (k == NS_AT) {
            *first = st;
        }
        *flagged += (r.flags & MAGCAL_FLAG_BIAS_JUMP) != 0u;
    }
    magcal_q31_adapt_info_t info;
    assert_int_equal(magcal_q31_get_adapt(&filt, &info), MAGCAL_OK);
    return info.jumps;
}

static void test_reading_not_a_step(void **state)
{
    (void)state;
    magcal_status_t first = MAGCAL_OK;
    uint32_t flagged = 0u;
    assert_int_equal(not_a_step(0, &first, &flagged), 1u); /* the same deviation twice: a step */
    assert_int_equal(first, MAGCAL_REJ_SPIKE);
    assert_int_equal(flagged, 1u);
    for (int v = 1; v <= 2; ++v) {
        assert_int_equal(not_a_step(v, &first, &flagged), 0u);
        assert_int_equal(first, MAGCAL_REJ_SPIKE);
        assert_int_equal(flagged, 0u);
    }
}

/* The adaptation block of a saved buffer (noise scale, its last value,
 * count, lag, drift factor), forged under a valid CRC: a value no filter
 * writes is MAGCAL_ERR_PERSIST_VALUE with the filter unchanged; a lag
 * other than the configured one too (a MAGCAL_Q31_LAG_AUTO filter's
 * buffer holds the lag it chose). Restored into a filter that does not learn the noise or the
 * drift (windows 0), the scales stay 1; into one with narrower noise
 * limits, the scale is held within them. A lag-1 filter's own buffer
 * restores. */
#define ADAPT_WORDS 7
#define LEARN_STEPS 1500
#define OVERSTATED_NOISE_NT 5000u
static uint32_t adapt_at; /* offset of the block in buf */

static uint32_t save_and_find_adapt(void)
{
    const uint32_t size = magcal_q31_save_size(&filt);
    assert_true(size > PERSIST_HEADER && size <= BUF_MAX);
    assert_int_equal(magcal_q31_save(&filt, buf, BUF_MAX, NULL), MAGCAL_OK);
    const uint32_t w[ADAPT_WORDS] = {1u,
                                     (uint32_t)filt.ad.noise_scale_q24,
                                     (uint32_t)filt.ad.noise_scale_p_q24,
                                     filt.ad.noise_n,
                                     filt.ad.lag,
                                     (uint32_t)((uint64_t)filt.ad.bias_q_scale_q24 & 0xFFFFFFFFu),
                                     (uint32_t)((uint64_t)filt.ad.bias_q_scale_q24 >> 32)};
    uint8_t pat[4 * ADAPT_WORDS];
    for (int i = 0; i < ADAPT_WORDS; ++i) {
        for (int b = 0; b < 4; ++b) {
            pat[4 * i + b] = (uint8_t)(w[i] >> (8 * b));
        }
    }
    adapt_at = PERSIST_HEADER;
    while (adapt_at + sizeof(pat) <= size && memcmp(buf + adapt_at, pat, sizeof(pat)) != 0) {
        adapt_at++;
    }
    assert_true(adapt_at + sizeof(pat) <= size);
    return size;
}

static void forge_word(uint32_t size, int i, uint32_t v)
{
    for (int b = 0; b < 4; ++b) {
        buf[adapt_at + 4u * (uint32_t)i + (uint32_t)b] = (uint8_t)(v >> (8 * b));
    }
    const uint32_t crc = crc32_ref(buf, size - 4u);
    memcpy(buf + size - 4u, &crc, sizeof(crc));
}

static void learn(magcal_q31_config_t *c, uint8_t lag, uint32_t noise_nT)
{
    assert_int_equal(magcal_q31_config_default(c, MAGCAL_MODEL_12), MAGCAL_OK);
    c->duty_lag = lag;
    for (int i = 0; i < 3; ++i) {
        c->sensor_noise_nT[i] = noise_nT; /* the data have 100 nT */
    }
    c->gate_nis_q16 = WIDE_GATE_Q16;
    assert_int_equal(magcal_q31_init(&filt, c), MAGCAL_OK);
    synth_config_t sc;
    synth_t gen;
    synth_default_config(&sc, SEED_BRANCHES, 1);
    sc.lag = (lag == 1u) ? 1 : 0;
    synth_init(&gen, &sc);
    for (int k = 0; k < LEARN_STEPS; ++k) {
        synth_sample_t s;
        magcal_q31_sample_t m;
        synth_next(&gen, &s);
        to_q31(&s, &m);
        (void)magcal_q31_step(&filt, &m, NULL);
    }
}

static void test_restore_adapt_block(void **state)
{
    (void)state;
    magcal_q31_config_t c;
    learn(&c, 0u, NOISY_CFG_NT); /* f learnt near 5 */
    magcal_q31_adapt_info_t learnt;
    assert_int_equal(magcal_q31_get_adapt(&filt, &learnt), MAGCAL_OK);
    assert_true(learnt.noise_scale_q16 > 2u * (uint32_t)Q16);
    const struct {
        int word;
        uint32_t value;
    } bad[] = {
        {1, 0xFFFFFFFFu}, /* noise scale beyond any limit */
        {2, 0u},          /* its last value 0 */
        {2, 0xFFFFFFFFu}, /* or beyond any limit */
        {4, 1u},          /* lag 1 into a lag-0 filter */
        {5, 0u},          /* drift factor 0 (below 1) */
        {6, 0xFFFFFFFFu}, /* drift factor beyond drift_rw_max^2 */
    };
    for (size_t k = 0; k < sizeof(bad) / sizeof(bad[0]); ++k) {
        const uint32_t size = save_and_find_adapt();
        if (bad[k].word == 5) {
            forge_word(size, 6, 0u);
        }
        forge_word(size, bad[k].word, bad[k].value);
        memcpy(&copy, &filt, sizeof(copy));
        assert_int_equal(magcal_q31_restore(&copy, buf, size), MAGCAL_ERR_PERSIST_VALUE);
        assert_same_estimate(&copy, &filt);
    }

    /* into filters that do not learn: the scales stay 1 */
    uint32_t size = save_and_find_adapt();
    magcal_q31_config_t c2 = c;
    c2.noise_window = 0u;
    c2.drift_window = 0u;
    assert_int_equal(magcal_q31_init(&copy, &c2), MAGCAL_OK);
    assert_int_equal(magcal_q31_restore(&copy, buf, size), MAGCAL_OK);
    magcal_q31_adapt_info_t info;
    assert_int_equal(magcal_q31_get_adapt(&copy, &info), MAGCAL_OK);
    assert_int_equal(info.noise_scale_q16, (uint32_t)Q16);
    /* narrower noise-scale limits: held within them, either side (below:
     * a scale learnt at its lower limit 0.5 from a noise set far too
     * high, restored into a filter whose lower limit is 1) */
    for (int side = 0; side < 2; ++side) {
        if (side == 1) {
            learn(&c, 0u, OVERSTATED_NOISE_NT);
            size = save_and_find_adapt();
        }
        c2 = c;
        if (side == 0) {
            c2.noise_scale_max_q16 = 2u * (uint32_t)Q16;
        } else {
            c2.noise_scale_min_q16 = (uint32_t)Q16;
        }
        assert_int_equal(magcal_q31_init(&copy, &c2), MAGCAL_OK);
        assert_int_equal(magcal_q31_restore(&copy, buf, size), MAGCAL_OK);
        assert_int_equal(magcal_q31_get_adapt(&copy, &info), MAGCAL_OK);
        assert_int_equal(info.noise_scale_q16, side == 0 ? c2.noise_scale_max_q16 : c2.noise_scale_min_q16);
    }
    /* a MAGCAL_Q31_LAG_AUTO filter's own buffer: the lag it chose */
    learn(&c, MAGCAL_Q31_LAG_AUTO, NOISY_CFG_NT);
    assert_int_equal(magcal_q31_get_adapt(&filt, &learnt), MAGCAL_OK);
    size = save_and_find_adapt();
    assert_int_equal(magcal_q31_init(&copy, &c), MAGCAL_OK);
    assert_int_equal(magcal_q31_restore(&copy, buf, size), MAGCAL_OK);
    assert_int_equal(magcal_q31_get_adapt(&copy, &info), MAGCAL_OK);
    assert_int_equal(info.lag, learnt.lag);
    /* a lag-1 filter's own buffer */
    learn(&c, 1u, NOISY_CFG_NT);
    size = save_and_find_adapt();
    assert_int_equal(magcal_q31_init(&copy, &c), MAGCAL_OK);
    assert_int_equal(magcal_q31_restore(&copy, buf, size), MAGCAL_OK);
    assert_same_estimate(&copy, &filt);
    assert_int_equal(magcal_q31_get_adapt(&copy, &info), MAGCAL_OK);
    assert_int_equal(info.lag, 1u);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_config_limits),
        cmocka_unit_test(test_null_and_not_initialised),
        cmocka_unit_test(test_restore_integrity_off),
        cmocka_unit_test(test_div_extreme_shifts),
        cmocka_unit_test(test_zero_field_and_relative_reference),
        cmocka_unit_test(test_misfit_noise_off),
        cmocka_unit_test(test_restore_implausible_state),
        cmocka_unit_test(test_reading_step_detected),
        cmocka_unit_test(test_lag_third_channel),
        cmocka_unit_test(test_reading_not_a_step),
        cmocka_unit_test(test_restore_adapt_block),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
