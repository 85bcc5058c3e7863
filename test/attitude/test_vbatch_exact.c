/* SPDX-License-Identifier: Apache-2.0 */
/* Attitude-aided batch (magcal_vbatch.h) on exact geometries: noise-free
 * samples of a known calibration (bias, symmetric D, misalignment, K) over
 * attitudes and fields drawn from a fixed sequence are recovered to rounding;
 * every status of the API. No files: also runs on the emulated targets. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include <cmocka.h>

#include "magcal/magcal_vbatch.h"

#define R(x) ((magcal_real_t)(x))
#define N_SAMPLES 400

#if MAGCAL_REAL_IS_DOUBLE
#define REL_TOL 1e-8
#else
#define REL_TOL 2e-4
#endif

/* A small fixed pseudo-random sequence (LCG, uniform in [-1, 1)). */
static double uni(uint32_t *s)
{
    *s = *s * 1664525u + 1013904223u;
    return (double)(*s >> 8) / 8388608.0 - 1.0;
}

typedef struct {
    double bias[3], D[6], mis[3], K[3][3];
} truth_t;

static const truth_t TRUTH = {
    {1400.0, -600.0, -1900.0},
    {0.015, -0.013, 0.011, 0.008, -0.005, 0.006},
    {0.026, -0.017, 0.014},
    {{1600.0, -1300.0, 1000.0}, {1200.0, 1900.0, -1100.0}, {-900.0, 1200.0, 2000.0}},
};

static void rot_zyx(const double a[3], double m[3][3])
{
    const double cx = cos(a[0]), sx = sin(a[0]), cy = cos(a[1]), sy = sin(a[1]), cz = cos(a[2]), sz = sin(a[2]);
    /* Rz(z) Ry(y) Rx(x), active rotations */
    m[0][0] = cz * cy;
    m[0][1] = cz * sy * sx - sz * cx;
    m[0][2] = cz * sy * cx + sz * sx;
    m[1][0] = sz * cy;
    m[1][1] = sz * sy * sx + cz * cx;
    m[1][2] = sz * sy * cx - cz * sx;
    m[2][0] = -sy;
    m[2][1] = cy * sx;
    m[2][2] = cy * cx;
}

/* v_body = R(q) v_ref (Hamilton, scalar first). */
static void quat_rotate(const double q[4], const double h[3], double y[3])
{
    const double w = q[0], x = q[1], yy = q[2], z = q[3];
    const double m[3][3] = {
        {w * w + x * x - yy * yy - z * z, 2.0 * (x * yy - w * z), 2.0 * (x * z + w * yy)},
        {2.0 * (x * yy + w * z), w * w - x * x + yy * yy - z * z, 2.0 * (yy * z - w * x)},
        {2.0 * (x * z - w * yy), 2.0 * (yy * z + w * x), w * w - x * x - yy * yy + z * z},
    };
    for (int i = 0; i < 3; ++i) {
        y[i] = m[i][0] * h[0] + m[i][1] * h[1] + m[i][2] * h[2];
    }
}

/* One exact sample: B = (I + D)^-1 (M R(q) H + b + K u). */
static void make_sample(const truth_t *t, uint32_t *seed, int with_k, magcal_real_t b[3], magcal_real_t u[3],
                        magcal_real_t q[4], magcal_real_t h[3])
{
    double qd[4], n = 0.0;
    for (int i = 0; i < 4; ++i) {
        qd[i] = uni(seed);
        n += qd[i] * qd[i];
    }
    n = sqrt(n);
    double hd[3], hn = 0.0;
    for (int i = 0; i < 3; ++i) {
        hd[i] = uni(seed);
        hn += hd[i] * hd[i];
    }
    const double mag = 30000.0 + 15000.0 * uni(seed);
    for (int i = 0; i < 3; ++i) {
        hd[i] *= mag / sqrt(hn);
    }
    for (int i = 0; i < 4; ++i) {
        qd[i] /= n;
    }
    double ud[3];
    for (int i = 0; i < 3; ++i) {
        ud[i] = with_k ? uni(seed) : 0.0;
    }
    double hb[3], m[3][3], rhs[3];
    quat_rotate(qd, hd, hb);
    rot_zyx(t->mis, m);
    for (int i = 0; i < 3; ++i) {
        rhs[i] = m[i][0] * hb[0] + m[i][1] * hb[1] + m[i][2] * hb[2] + t->bias[i] + t->K[i][0] * ud[0] +
                 t->K[i][1] * ud[1] + t->K[i][2] * ud[2];
    }
    /* solve (I + D) B = rhs (Cramer's rule on the 3x3) */
    const double a[3][3] = {{1.0 + t->D[0], t->D[3], t->D[4]}, {t->D[3], 1.0 + t->D[1], t->D[5]},
                            {t->D[4], t->D[5], 1.0 + t->D[2]}};
    const double det = a[0][0] * (a[1][1] * a[2][2] - a[1][2] * a[2][1]) -
                       a[0][1] * (a[1][0] * a[2][2] - a[1][2] * a[2][0]) +
                       a[0][2] * (a[1][0] * a[2][1] - a[1][1] * a[2][0]);
    for (int c = 0; c < 3; ++c) {
        double ac[3][3];
        memcpy(ac, a, sizeof ac);
        for (int r = 0; r < 3; ++r) {
            ac[r][c] = rhs[r];
        }
        const double dc = ac[0][0] * (ac[1][1] * ac[2][2] - ac[1][2] * ac[2][1]) -
                          ac[0][1] * (ac[1][0] * ac[2][2] - ac[1][2] * ac[2][0]) +
                          ac[0][2] * (ac[1][0] * ac[2][1] - ac[1][1] * ac[2][0]);
        b[c] = (magcal_real_t)(dc / det);
    }
    for (int i = 0; i < 3; ++i) {
        u[i] = (magcal_real_t)ud[i];
        h[i] = (magcal_real_t)hd[i];
    }
    for (int i = 0; i < 4; ++i) {
        q[i] = (magcal_real_t)qd[i];
    }
}

static int near_rel(double got, double want, double scale)
{
    return fabs(got - want) <= REL_TOL * scale;
}

static void run_exact(int with_k)
{
    magcal_vbatch_config_t cfg;
    assert_int_equal(magcal_vbatch_config_default(&cfg), MAGCAL_OK);
    cfg.with_k = (uint8_t)with_k;
    truth_t t = TRUTH;
    if (!with_k) {
        memset(t.K, 0, sizeof t.K);
    }
    magcal_vbatch_t vb;
    assert_int_equal(magcal_vbatch_init(&vb, &cfg), MAGCAL_OK);
    uint32_t seed = 12345u;
    for (int k = 0; k < N_SAMPLES; ++k) {
        magcal_real_t b[3], u[3], q[4], h[3];
        make_sample(&t, &seed, with_k, b, u, q, h);
        assert_int_equal(magcal_vbatch_add(&vb, b, with_k ? u : NULL, q, R(0), h), MAGCAL_OK);
    }
    magcal_vbatch_result_t r;
    assert_int_equal(magcal_vbatch_solve(&vb, &r), MAGCAL_OK);
    assert_int_equal(r.used, N_SAMPLES);
    for (int i = 0; i < 3; ++i) {
        assert_true(near_rel((double)r.bias_nT[i], t.bias[i], 50000.0));
        assert_true(near_rel((double)r.misalign_rad[i], t.mis[i], 1.0));
        for (int j = 0; j < 3; ++j) {
            assert_true(near_rel((double)r.K_nT[i][j], t.K[i][j], 50000.0));
        }
    }
    for (int i = 0; i < 6; ++i) {
        assert_true(near_rel((double)r.D[i], t.D[i], 1.0));
    }
    /* the misalignment is a rotation */
    for (int i = 0; i < 3; ++i) {
        for (int j = 0; j < 3; ++j) {
            double d = 0.0;
            for (int k = 0; k < 3; ++k) {
                d += (double)r.M[i][k] * (double)r.M[j][k];
            }
            assert_true(fabs(d - (i == j ? 1.0 : 0.0)) < 10.0 * REL_TOL);
        }
    }
}

static void test_exact_with_k(void **state)
{
    (void)state;
    run_exact(1);
}

static void test_exact_without_k(void **state)
{
    (void)state;
    run_exact(0);
}

static void test_statuses(void **state)
{
    (void)state;
    magcal_vbatch_config_t cfg;
    magcal_vbatch_t vb;
    magcal_vbatch_result_t r;
    const magcal_real_t b[3] = {R(20000), R(-10000), R(30000)};
    const magcal_real_t u[3] = {R(0.5), R(-0.5), R(0.1)};
    const magcal_real_t q[4] = {R(1), R(0), R(0), R(0)};
    const magcal_real_t h[3] = {R(20000), R(-10000), R(30000)};
    assert_int_equal(magcal_vbatch_config_default(NULL), MAGCAL_ERR_NULL);
    assert_int_equal(magcal_vbatch_config_default(&cfg), MAGCAL_OK);
    assert_int_equal(magcal_vbatch_init(NULL, &cfg), MAGCAL_ERR_NULL);
    assert_int_equal(magcal_vbatch_init(&vb, NULL), MAGCAL_ERR_NULL);
    cfg.field_norm_nT = R(10);
    assert_int_equal(magcal_vbatch_init(&vb, &cfg), MAGCAL_ERR_CFG_FIELD_NORM);
    (void)magcal_vbatch_config_default(&cfg);
    cfg.sensor_noise_nT = R(0);
    assert_int_equal(magcal_vbatch_init(&vb, &cfg), MAGCAL_ERR_CFG_SENSOR_NOISE);
    (void)magcal_vbatch_config_default(&cfg);
    cfg.sensor_range_nT = (magcal_real_t)NAN;
    assert_int_equal(magcal_vbatch_init(&vb, &cfg), MAGCAL_ERR_CFG_SENSOR_RANGE);
    (void)magcal_vbatch_config_default(&cfg);
    cfg.with_k = 2u;
    assert_int_equal(magcal_vbatch_init(&vb, &cfg), MAGCAL_ERR_CFG_MODEL);
    (void)magcal_vbatch_config_default(&cfg);
    cfg.min_samples = 5u;
    assert_int_equal(magcal_vbatch_init(&vb, &cfg), MAGCAL_ERR_CFG_MODEL);
    /* a failed init leaves the accumulator unusable */
    assert_int_equal(magcal_vbatch_add(&vb, b, u, q, R(0), h), MAGCAL_ERR_NOT_INIT);
    assert_int_equal(magcal_vbatch_solve(&vb, &r), MAGCAL_ERR_NOT_INIT);

    (void)magcal_vbatch_config_default(&cfg);
    assert_int_equal(magcal_vbatch_init(&vb, &cfg), MAGCAL_OK);
    assert_int_equal(magcal_vbatch_add(NULL, b, u, q, R(0), h), MAGCAL_ERR_NULL);
    assert_int_equal(magcal_vbatch_add(&vb, NULL, u, q, R(0), h), MAGCAL_ERR_NULL);
    assert_int_equal(magcal_vbatch_add(&vb, b, u, NULL, R(0), h), MAGCAL_ERR_NULL);
    assert_int_equal(magcal_vbatch_add(&vb, b, u, q, R(0), NULL), MAGCAL_ERR_NULL);
    const magcal_real_t b_nan[3] = {R(1), (magcal_real_t)NAN, R(1)};
    const magcal_real_t b_big[3] = {R(1), R(200000), R(1)};
    const magcal_real_t u_nan[3] = {R(0), R(0), (magcal_real_t)INFINITY};
    const magcal_real_t u_big[3] = {R(0), R(1.5), R(0)};
    const magcal_real_t q_bad[4] = {R(1), R(0.1), R(0), R(0)};
    const magcal_real_t h_zero[3] = {R(0), R(0), R(0)};
    assert_int_equal(magcal_vbatch_add(&vb, b_nan, u, q, R(0), h), MAGCAL_REJ_B_NONFINITE);
    assert_int_equal(magcal_vbatch_add(&vb, b_big, u, q, R(0), h), MAGCAL_REJ_B_RANGE);
    assert_int_equal(magcal_vbatch_add(&vb, b, u_nan, q, R(0), h), MAGCAL_REJ_DUTY_NONFINITE);
    assert_int_equal(magcal_vbatch_add(&vb, b, u_big, q, R(0), h), MAGCAL_REJ_DUTY_RANGE);
    assert_int_equal(magcal_vbatch_add(&vb, b, u, q_bad, R(0), h), MAGCAL_ERR_ARG);
    assert_int_equal(magcal_vbatch_add(&vb, b, u, q, R(0), h_zero), MAGCAL_ERR_ARG);
    assert_int_equal(magcal_vbatch_add(&vb, b, u, q, R(-1), h), MAGCAL_ERR_ARG);
    assert_int_equal(vb.rejected, 7u);
    assert_int_equal(vb.used, 0u);
    assert_int_equal(magcal_vbatch_solve(&vb, NULL), MAGCAL_ERR_NULL);
    assert_int_equal(magcal_vbatch_solve(&vb, &r), MAGCAL_BATCH_ERR_TOO_FEW);

    /* one attitude and one field: no rotation */
    for (int k = 0; k < 200; ++k) {
        assert_int_equal(magcal_vbatch_add(&vb, b, u, q, R(0), h), MAGCAL_OK);
    }
    assert_int_equal(magcal_vbatch_solve(&vb, &r), MAGCAL_BATCH_ERR_ROTATION);
    assert_true(r.used == 0u && r.bias_nT[0] == R(0));

    /* rotating, but the duty never changes: K not determined */
    assert_int_equal(magcal_vbatch_init(&vb, &cfg), MAGCAL_OK);
    uint32_t seed = 7u;
    for (int k = 0; k < 300; ++k) {
        magcal_real_t bb[3], uu[3], qq[4], hh[3];
        make_sample(&TRUTH, &seed, 1, bb, uu, qq, hh);
        assert_int_equal(magcal_vbatch_add(&vb, bb, u, qq, R(0), hh), MAGCAL_OK);
    }
    assert_int_equal(magcal_vbatch_solve(&vb, &r), MAGCAL_BATCH_ERR_TORQUER);
}

/* The limits of each configuration field on both sides, every input
 * refusal of magcal_vbatch_add (the sums unchanged, counted in rejected),
 * the duty not read without with_k, the weight sum below the regressors
 * (large attitude sigmas) and each refusal of magcal_vbatch_solve with
 * the case that decides it: a calibration matrix far from a rotation
 * (gain 3 or 1/3: NONPHYSICAL), a singular one (one axis reading no
 * field), a duty channel that the field explains (TORQUER) and readings
 * that lie in a plane (ROTATION), both when the factorisation still
 * succeeds and, without K, when it fails. */
#define FAR_GAIN_HIGH 3.0
#define FAR_GAIN_LOW 0.3
#define COLLINEAR_NOISE 1e-3 /* duty or reading off the line, relative */
#define BIG_ATT_SIGMA_RAD 1.0
static void fill(magcal_vbatch_t *vb, int with_k, int n, int kind)
{
    magcal_vbatch_config_t cfg;
    assert_int_equal(magcal_vbatch_config_default(&cfg), MAGCAL_OK);
    cfg.with_k = (uint8_t)with_k;
    cfg.sensor_range_nT = R(1e6); /* the gain-3 readings */
    assert_int_equal(magcal_vbatch_init(vb, &cfg), MAGCAL_OK);
    uint32_t seed = 99u;
    for (int k = 0; k < n; ++k) {
        magcal_real_t b[3], u[3], q[4], h[3];
        make_sample(&TRUTH, &seed, with_k, b, u, q, h);
        magcal_real_t att = R(0);
        switch (kind) {
        case 1: /* gain 3 */
            for (int i = 0; i < 3; ++i) {
                b[i] = (magcal_real_t)((double)b[i] * FAR_GAIN_HIGH);
            }
            break;
        case 2: /* gain 0.3 */
            for (int i = 0; i < 3; ++i) {
                b[i] = (magcal_real_t)((double)b[i] * FAR_GAIN_LOW);
            }
            break;
        case 3: /* the z axis reads anything but the field, which lies in x-y */
            q[0] = R(1);
            q[1] = q[2] = q[3] = R(0);
            h[2] = R(0);
            b[0] = h[0];
            b[1] = h[1];
            b[2] = (magcal_real_t)(30000.0 * uni(&seed));
            break;
        case 4: /* duty x follows the reading x */
            u[0] = (magcal_real_t)(0.5 * (double)b[0] / 50000.0 + COLLINEAR_NOISE * uni(&seed));
            break;
        case 5: /* readings in a plane: z = x / 2 */
            b[2] = (magcal_real_t)(0.5 * (double)b[0] + COLLINEAR_NOISE * 50000.0 * uni(&seed));
            break;
        case 7: /* readings exactly in a plane through the origin: z = x / 2 */
            b[2] = (magcal_real_t)(0.5 * (double)b[0]);
            break;
        case 6: /* large attitude errors: every weight tiny */
            att = R(BIG_ATT_SIGMA_RAD);
            break;
        default:
            break;
        }
        assert_int_equal(magcal_vbatch_add(vb, b, with_k ? u : NULL, q, att, h), MAGCAL_OK);
    }
}

static void test_statuses_limits(void **state)
{
    (void)state;
    magcal_vbatch_config_t cfg;
    magcal_vbatch_t vb;
    magcal_vbatch_result_t r;
    const struct {
        magcal_real_t *field;
        double value;
        magcal_status_t expect;
    } bad[] = {
        {&cfg.field_norm_nT, NAN, MAGCAL_ERR_CFG_FIELD_NORM},
        {&cfg.field_norm_nT, 200001.0, MAGCAL_ERR_CFG_FIELD_NORM},
        {&cfg.sensor_noise_nT, INFINITY, MAGCAL_ERR_CFG_SENSOR_NOISE},
        {&cfg.sensor_noise_nT, 10001.0, MAGCAL_ERR_CFG_SENSOR_NOISE},
        {&cfg.sensor_range_nT, 0.0, MAGCAL_ERR_CFG_SENSOR_RANGE},
    };
    for (size_t k = 0; k < sizeof(bad) / sizeof(bad[0]); ++k) {
        assert_int_equal(magcal_vbatch_config_default(&cfg), MAGCAL_OK);
        *bad[k].field = (magcal_real_t)bad[k].value;
        assert_int_equal(magcal_vbatch_init(&vb, &cfg), bad[k].expect);
        assert_int_equal(magcal_vbatch_solve(&vb, &r), MAGCAL_ERR_NOT_INIT);
    }
    assert_int_equal(magcal_vbatch_solve(NULL, &r), MAGCAL_ERR_NULL);

    assert_int_equal(magcal_vbatch_config_default(&cfg), MAGCAL_OK);
    assert_int_equal(magcal_vbatch_init(&vb, &cfg), MAGCAL_OK);
    const magcal_real_t b[3] = {R(20000), R(-10000), R(30000)};
    const magcal_real_t u[3] = {R(0.5), R(-0.5), R(0.1)};
    const magcal_real_t q[4] = {R(1), R(0), R(0), R(0)};
    const magcal_real_t h[3] = {R(20000), R(-10000), R(30000)};
    const magcal_real_t u_low[3] = {R(-1.5), R(0), R(0)};
    const magcal_real_t q_nan[4] = {R(1), (magcal_real_t)NAN, R(0), R(0)};
    const magcal_real_t h_inf[3] = {R(0), (magcal_real_t)INFINITY, R(0)};
    assert_int_equal(magcal_vbatch_add(&vb, b, u_low, q, R(0), h), MAGCAL_REJ_DUTY_RANGE);
    assert_int_equal(magcal_vbatch_add(&vb, b, u, q_nan, R(0), h), MAGCAL_ERR_ARG);
    assert_int_equal(magcal_vbatch_add(&vb, b, u, q, R(0), h_inf), MAGCAL_ERR_ARG);
    assert_int_equal(magcal_vbatch_add(&vb, b, u, q, (magcal_real_t)NAN, h), MAGCAL_ERR_ARG);
    assert_int_equal(vb.rejected, 4u);
    assert_int_equal(vb.used, 0u);
    assert_true(vb.wsum == R(0));

    /* without K the duty is not read: a NaN duty gives the sums of none */
    cfg.with_k = 0u;
    magcal_vbatch_t vb2;
    assert_int_equal(magcal_vbatch_init(&vb, &cfg), MAGCAL_OK);
    assert_int_equal(magcal_vbatch_init(&vb2, &cfg), MAGCAL_OK);
    const magcal_real_t u_nan[3] = {(magcal_real_t)NAN, R(0), R(0)};
    assert_int_equal(magcal_vbatch_add(&vb, b, u_nan, q, R(0), h), MAGCAL_OK);
    assert_int_equal(magcal_vbatch_add(&vb2, b, NULL, q, R(0), h), MAGCAL_OK);
    assert_memory_equal(vb.mean, vb2.mean, sizeof(vb.mean));
    assert_memory_equal(vb.com, vb2.com, sizeof(vb.com));
    /* with K, no duty (NULL) is a zero duty */
    cfg.with_k = 1u;
    const magcal_real_t u_zero[3] = {R(0), R(0), R(0)};
    assert_int_equal(magcal_vbatch_init(&vb, &cfg), MAGCAL_OK);
    assert_int_equal(magcal_vbatch_init(&vb2, &cfg), MAGCAL_OK);
    assert_int_equal(magcal_vbatch_add(&vb, b, NULL, q, R(0), h), MAGCAL_OK);
    assert_int_equal(magcal_vbatch_add(&vb2, b, u_zero, q, R(0), h), MAGCAL_OK);
    assert_memory_equal(vb.mean, vb2.mean, sizeof(vb.mean));
    assert_memory_equal(vb.com, vb2.com, sizeof(vb.com));

    /* enough samples, too little weight */
    fill(&vb, 1, 200, 6);
    assert_true(vb.used == 200u);
    assert_int_equal(magcal_vbatch_solve(&vb, &r), MAGCAL_BATCH_ERR_TOO_FEW);
    /* far from a rotation, either way, and singular */
    for (int kind = 1; kind <= 3; ++kind) {
        fill(&vb, kind == 3 ? 0 : 1, N_SAMPLES, kind);
        assert_int_equal(magcal_vbatch_solve(&vb, &r), MAGCAL_BATCH_ERR_NONPHYSICAL);
        assert_true(r.used == 0u);
    }
    /* a duty explained by the field; readings in a plane (with and without K) */
    fill(&vb, 1, N_SAMPLES, 4);
    assert_int_equal(magcal_vbatch_solve(&vb, &r), MAGCAL_BATCH_ERR_TORQUER);
    fill(&vb, 1, N_SAMPLES, 5);
    assert_int_equal(magcal_vbatch_solve(&vb, &r), MAGCAL_BATCH_ERR_ROTATION);
    fill(&vb, 0, N_SAMPLES, 5);
    assert_int_equal(magcal_vbatch_solve(&vb, &r), MAGCAL_BATCH_ERR_ROTATION);
    fill(&vb, 0, N_SAMPLES, 7);
    assert_int_equal(magcal_vbatch_solve(&vb, &r), MAGCAL_BATCH_ERR_ROTATION);
    fill(&vb, 1, N_SAMPLES, 7);
    assert_int_equal(magcal_vbatch_solve(&vb, &r), MAGCAL_BATCH_ERR_ROTATION);
    /* one reading repeated, without K: the factorisation fails */
    assert_int_equal(magcal_vbatch_init(&vb, &cfg), MAGCAL_OK);
    for (int k = 0; k < 100; ++k) {
        assert_int_equal(magcal_vbatch_add(&vb, b, NULL, q, R(0), h), MAGCAL_OK);
    }
    assert_int_equal(magcal_vbatch_solve(&vb, &r), MAGCAL_BATCH_ERR_ROTATION);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_exact_with_k),
        cmocka_unit_test(test_exact_without_k),
        cmocka_unit_test(test_statuses),
        cmocka_unit_test(test_statuses_limits),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
