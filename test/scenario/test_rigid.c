/* SPDX-License-Identifier: Apache-2.0 */
/* Rigid-body dynamics: torque-free conservation, and torque doing work. */
#include <stdarg.h>
#include <stddef.h>
#include <setjmp.h>
#include <stdint.h>
#include <cmocka.h>

#include <math.h>
#include <string.h>

#include "hs_rigid.h"
#include "hs_scenario.h"
#include "hs_vec.h"
#include "scn_test_util.h"

/* conservation tolerances over many orbits (RK4, 0.1 s step) */
#define L_REL_TOL 1e-7
#define L_DIR_TOL 1e-7 /* rad */
#define E_REL_TOL 1e-7

typedef struct {
    hs_rigid_t ref; /* for J */
    double l0[3], e0;
    double max_dl, max_dir, max_de;
    double w_min, w_max;
    uint64_t n;
} cons_ctx_t;

static int check_cons(const hs_sample_t *s, void *vctx)
{
    cons_ctx_t *c = vctx;
    hs_rigid_t rb = c->ref;
    memcpy(rb.q, s->q, sizeof rb.q);
    memcpy(rb.w, s->w_body_rad_s, sizeof rb.w);
    double l[3];
    hs_rigid_momentum_inertial(&rb, l);
    const double e = hs_rigid_energy(&rb);
    if (s->index == 0) {
        memcpy(c->l0, l, sizeof l);
        c->e0 = e;
        c->w_min = INFINITY;
    }
    const double n0 = sqrt(hs_dot3(c->l0, c->l0)), n1 = sqrt(hs_dot3(l, l));
    double x[3];
    hs_cross3(c->l0, l, x);
    const double dl = fabs(n1 - n0) / n0;
    const double dir = atan2(sqrt(hs_dot3(x, x)), hs_dot3(c->l0, l));
    const double de = fabs(e - c->e0) / c->e0;
    c->max_dl = fmax(c->max_dl, dl);
    c->max_dir = fmax(c->max_dir, dir);
    c->max_de = fmax(c->max_de, de);
    const double w = sqrt(hs_dot3(s->w_body_rad_s, s->w_body_rad_s));
    c->w_min = fmin(c->w_min, w);
    c->w_max = fmax(c->w_max, w);
    c->n++;
    return 0;
}

/* Free tumbling with the torquers off, 5 orbits at 1 Hz (RK4 at 0.1 s):
 * inertial angular momentum (magnitude and direction) and rotational energy
 * are conserved, while the body rate itself varies (the body is asymmetric
 * and has products of inertia, so it nutates). */
static void test_torque_free(void **state)
{
    (void)state;
    hs_scenario_t sc;
    assert_int_equal(scn_load_preset("tumble", &sc), 0);
    char err[256];
    assert_int_equal(hs_scenario_set(&sc, "duration", "28400", err, sizeof err), 0);
    assert_int_equal(hs_scenario_set(&sc, "rate0", "10 1.5 -1", err, sizeof err), 0);
    assert_int_equal(sc.mode, HS_MODE_TUMBLE);
    cons_ctx_t c;
    memset(&c, 0, sizeof c);
    const double w0[3] = {0, 0, 0};
    assert_int_equal(hs_rigid_init(&c.ref, sc.inertia, sc.q0, w0), 0);
    hs_truth_t tr;
    assert_int_equal(hs_scenario_run(&sc, check_cons, &c, &tr, err, sizeof err), 0);
    print_message("5 orbits torque-free: |L| %.2e, dir %.2e rad, E %.2e; |w| %.3f..%.3f deg/s\n",
                  c.max_dl, c.max_dir, c.max_de, c.w_min / HS_DEG, c.w_max / HS_DEG);
    assert_int_equal(c.n, 28400);
    assert_true(c.max_dl < L_REL_TOL);
    assert_true(c.max_dir < L_DIR_TOL);
    assert_true(c.max_de < E_REL_TOL);
    /* not a trivial spin: the body rate changes */
    assert_true(c.w_max - c.w_min > 0.05 * c.w_max);
}

/* Torque about a fixed axis in a constant field: dL/dt = m x B exactly
 * (the direct integrator interface, no orbit). */
static void test_torque_rate(void **state)
{
    (void)state;
    const double inertia[6] = {0.03, 0.032, 0.008, 0.0004, -0.0002, 0.0003};
    const double q0[4] = {1, 0, 0, 0};
    const double w0[3] = {0.02, -0.01, 0.03};
    hs_rigid_t rb;
    assert_int_equal(hs_rigid_init(&rb, inertia, q0, w0), 0);
    /* the body dipole is re-expressed each step so that it is fixed inertially:
     * dL_I/dt = m_I x B_I is then constant */
    const double m_i[3] = {0.1, 0.0, 0.05}; /* A m^2, inertial */
    const double b_i[3] = {2e-5, -1e-5, 3e-5}; /* T */
    double l0[3], l1[3], tq[3];
    hs_rigid_momentum_inertial(&rb, l0);
    const double dt = 0.01;
    const int steps = 10000;
    for (int k = 0; k < steps; ++k) {
        double a[3][3], m_b[3];
        hs_rigid_attitude(&rb, a);
        hs_mat3_mul_vec(a, m_i, m_b);
        hs_rigid_step(&rb, dt, m_b, b_i, b_i);
    }
    hs_rigid_momentum_inertial(&rb, l1);
    hs_cross3(m_i, b_i, tq);
    const double t = dt * steps;
    for (int i = 0; i < 3; ++i) {
        const double expect = l0[i] + tq[i] * t;
        /* the dipole is held over each step while the body turns: O(w dt) error */
        assert_true(fabs(l1[i] - expect) < 2e-3 * sqrt(hs_dot3(tq, tq)) * t + 1e-12);
    }
    /* and the torque did change L (the check above is not vacuous) */
    assert_true(sqrt((l1[0] - l0[0]) * (l1[0] - l0[0]) + (l1[2] - l0[2]) * (l1[2] - l0[2])) > 1e-6);
}

/* B-dot removes rotational energy: the bdot preset ends far slower than it started. */
static void test_bdot_detumbles(void **state)
{
    (void)state;
    hs_scenario_t sc;
    assert_int_equal(scn_load_preset("bdot", &sc), 0);
    cons_ctx_t c;
    memset(&c, 0, sizeof c);
    const double w0[3] = {0, 0, 0};
    assert_int_equal(hs_rigid_init(&c.ref, sc.inertia, sc.q0, w0), 0);
    hs_truth_t tr;
    char err[256];
    assert_int_equal(hs_scenario_run(&sc, check_cons, &c, &tr, err, sizeof err), 0);
    const double rate0 = sqrt(hs_dot3(sc.rate0_deg_s, sc.rate0_deg_s));
    print_message("bdot: %.2f -> %.3f deg/s\n", rate0, tr.rate_final_deg_s);
    assert_true(tr.rate_final_deg_s < 0.25 * rate0);
    /* the same preset with the torquers open keeps its energy */
    assert_int_equal(hs_scenario_set(&sc, "mtq_max", "0 0 0", err, sizeof err), 0);
    memset(&c, 0, sizeof c);
    assert_int_equal(hs_rigid_init(&c.ref, sc.inertia, sc.q0, w0), 0);
    assert_int_equal(hs_scenario_run(&sc, check_cons, &c, &tr, err, sizeof err), 0);
    assert_true(c.max_de < E_REL_TOL);
}

/* Slow mode with factor 1 about -y from the orbital frame is Earth pointing:
 * body z stays on the nadir and body y on the negative orbit normal. */
typedef struct {
    double max_nadir; /* rad */
} lvlh_ctx_t;

static int lvlh_cb(const hs_sample_t *s, void *vctx)
{
    lvlh_ctx_t *c = vctx;
    double r[3][3];
    hs_quat_to_mat(s->q, r);
    const double zb[3] = {r[0][2], r[1][2], r[2][2]};
    const double *p = s->r_inertial_km;
    const double pn = sqrt(hs_dot3(p, p));
    const double cosang = -hs_dot3(zb, p) / pn;
    c->max_nadir = fmax(c->max_nadir, acos(fmin(1.0, cosang)));
    return 0;
}

static void test_slow_earth_pointing(void **state)
{
    (void)state;
    hs_scenario_t sc;
    assert_int_equal(scn_load_preset("slow", &sc), 0);
    char err[256];
    assert_int_equal(hs_scenario_set(&sc, "q0", "1 0 0 0", err, sizeof err), 0);
    assert_int_equal(hs_scenario_set(&sc, "slow_axis", "0 -1 0", err, sizeof err), 0);
    assert_int_equal(hs_scenario_set(&sc, "slow_factor", "1", err, sizeof err), 0);
    assert_int_equal(hs_scenario_set(&sc, "inertia", "0.03 0.032 0.008 0 0 0", err, sizeof err), 0);
    lvlh_ctx_t c = {0.0};
    assert_int_equal(hs_scenario_run(&sc, lvlh_cb, &c, NULL, err, sizeof err), 0);
    print_message("Earth pointing: nadir error up to %.4f deg over %.0f s\n", c.max_nadir / HS_DEG, sc.duration_s);
    /* only the nodal regression (0.9856 deg/day: 0.16 deg in 14,200 s)
     * turns the orbital frame away from a fixed-axis rotation */
    assert_true(c.max_nadir < 0.25 * HS_DEG);
    /* the preset itself (1.02 x, off axis) drifts away from nadir */
    assert_int_equal(scn_load_preset("slow", &sc), 0);
    c.max_nadir = 0.0;
    assert_int_equal(hs_scenario_run(&sc, lvlh_cb, &c, NULL, err, sizeof err), 0);
    assert_true(c.max_nadir > 5.0 * HS_DEG);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_torque_free),
        cmocka_unit_test(test_torque_rate),
        cmocka_unit_test(test_bdot_detumbles),
        cmocka_unit_test(test_slow_earth_pointing),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
