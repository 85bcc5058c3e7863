/* SPDX-License-Identifier: Apache-2.0 */
/* Attitude-aided batch (magcal_vbatch.h) on generated scenarios against
 * their truth: host_sim/scenarios/attitude.scn (tumbling, torquers on, 2 deg
 * of misalignment, attitude error 0.01..0.05 deg) with fixed seeds: every
 * parameter within 3 sigma, the misalignment to a few thousandths of a
 * degree, the residual at the noise; attitude_outage.scn: the samples
 * without attitude are left out and the rest still calibrates. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include <cmocka.h>

#include "../scenario/scn_test_util.h"
#include "magcal/magcal_vbatch.h"

#define DEG_TO_RAD (3.14159265358979323846 / 180.0)
#define SIGMA_LIMIT 3.0

typedef struct {
    magcal_vbatch_t vb;
    long skipped;
} ctx_t;

static int feed(const hs_sample_t *s, void *vctx)
{
    ctx_t *c = vctx;
    if (s->missing || !s->att_valid) {
        c->skipped++;
        return 0;
    }
    magcal_real_t b[3], u[3], q[4], h[3];
    double sig = 0.0;
    for (int i = 0; i < 3; ++i) {
        b[i] = (magcal_real_t)s->b_nT[i];
        u[i] = (magcal_real_t)s->u_eff[i];
        h[i] = (magcal_real_t)s->h_ref_nT[i];
        sig = fmax(sig, s->att_sigma_deg[i]);
    }
    for (int i = 0; i < 4; ++i) {
        q[i] = (magcal_real_t)s->q_log[i];
    }
    const magcal_status_t st = magcal_vbatch_add(&c->vb, b, u, q, (magcal_real_t)(sig * DEG_TO_RAD), h);
    assert_int_equal(st, MAGCAL_OK);
    return 0;
}

/* Error over sigma of one parameter, printed for the record. */
static double zscore(const char *name, double got, double sigma, double truth)
{
    const double z = (got - truth) / sigma;
    printf("  %-6s %+14.6g +/- %-10.3g truth %+14.6g  (%+.2f sigma)\n", name, got, sigma, truth, z);
    return fabs(z);
}

static void run_preset(const char *preset, uint64_t seed, magcal_vbatch_result_t *r, hs_scenario_t *sc, long *skipped)
{
    assert_int_equal(scn_load_preset(preset, sc), 0);
    char v[32];
    snprintf(v, sizeof v, "%llu", (unsigned long long)seed);
    scn_set_ok(sc, "seed", v);
    static ctx_t c;
    memset(&c, 0, sizeof c);
    magcal_vbatch_config_t cfg;
    assert_int_equal(magcal_vbatch_config_default(&cfg), MAGCAL_OK);
    cfg.sensor_noise_nT = (magcal_real_t)sc->noise_nT[0];
    assert_int_equal(magcal_vbatch_init(&c.vb, &cfg), MAGCAL_OK);
    hs_truth_t tr;
    char err[512];
    assert_int_equal(hs_scenario_run(sc, feed, &c, &tr, err, sizeof err), 0);
    assert_int_equal(magcal_vbatch_solve(&c.vb, r), MAGCAL_OK);
    *skipped = c.skipped;
}

/* Largest |error| / sigma over the 21 parameters. */
static double worst_z(const magcal_vbatch_result_t *r, const hs_scenario_t *sc)
{
    static const char *dn[6] = {"D11", "D22", "D33", "D12", "D13", "D23"};
    static const char *mn[3] = {"mis_x", "mis_y", "mis_z"};
    double worst = 0.0;
    char name[8];
    for (int i = 0; i < 3; ++i) {
        snprintf(name, sizeof name, "b_%c", 'x' + i);
        worst = fmax(worst, zscore(name, (double)r->bias_nT[i], (double)r->bias_sigma_nT[i], sc->bias_nT[i]));
    }
    for (int i = 0; i < 6; ++i) {
        worst = fmax(worst, zscore(dn[i], (double)r->D[i], (double)r->D_sigma[i], sc->D[i]));
    }
    for (int i = 0; i < 3; ++i) {
        for (int j = 0; j < 3; ++j) {
            snprintf(name, sizeof name, "K%d%d", i + 1, j + 1);
            worst = fmax(worst, zscore(name, (double)r->K_nT[i][j], (double)r->K_sigma_nT[i][j], sc->K_nT[i][j]));
        }
    }
    for (int i = 0; i < 3; ++i) {
        worst = fmax(worst, zscore(mn[i], (double)r->misalign_rad[i], (double)r->misalign_sigma_rad[i],
                                   sc->misalign_deg[i] * DEG_TO_RAD));
    }
    return worst;
}

static void test_attitude_preset(void **state)
{
    (void)state;
    static hs_scenario_t sc;
    for (uint64_t seed = 1u; seed <= 3u; ++seed) {
        magcal_vbatch_result_t r;
        long skipped = 0;
        run_preset("attitude", seed, &r, &sc, &skipped);
        printf("attitude seed %llu: %u samples, residual (%.1f %.1f %.1f) nT, noise ratio %.3f\n",
               (unsigned long long)seed, r.used, (double)r.residual_rms_nT[0], (double)r.residual_rms_nT[1],
               (double)r.residual_rms_nT[2], (double)r.noise_ratio);
        assert_true(worst_z(&r, &sc) < SIGMA_LIMIT);
        /* the misalignment to better than 0.01 deg on each axis, and its
         * sigma honest: not far below the error's own scale either */
        for (int i = 0; i < 3; ++i) {
            assert_true(fabs((double)r.misalign_rad[i] - sc.misalign_deg[i] * DEG_TO_RAD) < 0.01 * DEG_TO_RAD);
            assert_true((double)r.misalign_sigma_rad[i] < 0.005 * DEG_TO_RAD);
            /* the residual is the noise (100 nT) and the attitude error's share */
            assert_true((double)r.residual_rms_nT[i] > 90.0 && (double)r.residual_rms_nT[i] < 130.0);
        }
        assert_true((double)r.noise_ratio > 0.9 && (double)r.noise_ratio < 1.2);
    }
}

static void test_outage_preset(void **state)
{
    (void)state;
    static hs_scenario_t sc;
    magcal_vbatch_result_t r;
    long skipped = 0;
    run_preset("attitude_outage", 1u, &r, &sc, &skipped);
    printf("attitude_outage seed 1: %u samples used, %ld without attitude\n", r.used, skipped);
    assert_true(skipped > 4000);
    assert_true(worst_z(&r, &sc) < SIGMA_LIMIT);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_attitude_preset),
        cmocka_unit_test(test_outage_preset),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
