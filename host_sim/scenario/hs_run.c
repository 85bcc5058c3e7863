/* SPDX-License-Identifier: Apache-2.0 */
/* Scenario run, sample by sample: orbit and field, torquer duties,
 * environment (Sun, temperature, auxiliary currents), sensor model, faults,
 * the floor of a perfect calibration, the attitude output, then the
 * attitude dynamics to the next sample. One function per phase; the run
 * state is one struct. The writers are in hs_write.c. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "hs_env.h"
#include "hs_orbit.h"
#include "hs_rigid.h"
#include "hs_rng.h"
#include "hs_scenario.h"
#include "hs_scn_util.h"
#include "hs_text.h"
#include "hs_time.h"
#include "hs_vec.h"
#include "magcal/magcal_igrf.h"

#define HS_NT_TO_T 1e-9
#define HS_S_PER_H 3600.0
#define HS_US_PER_S 1.0e6
/* Duties are rounded to the resolution they are printed with, so the log
 * holds exactly the duty the simulation used. */
#define HS_DUTY_RESOLUTION 1e-6
/* Independent PRNG streams of one seed: each term draws from its own, so
 * turning one on leaves the draws of the others unchanged. */
#define HS_STREAM_NOISE 1u
#define HS_STREAM_DUTY 2u
#define HS_STREAM_FAULT 3u
#define HS_STREAM_SPIKE 4u
#define HS_STREAM_TEMP 5u
#define HS_STREAM_AUX 6u
#define HS_STREAM_ATT 7u
/* Tolerance on sample times when comparing with event times (s) */
#define HS_TIME_EPS 1e-9

/* Field at t: orbit position, GMST, IGRF in ECEF, rotated to inertial. */
typedef struct {
    double r_i[3], r_e[3], h_e[3], h_i[3];
    double lat, lon, alt, gmst;
    double unix_s;
} hs_point_t;

/* Everything that persists from one sample to the next. */
typedef struct {
    const hs_scenario_t *sc;
    hs_orbit_t orb;
    hs_rigid_t rb;
    double mis[3][3];
    double ipd0[3][3], ipd0_inv[3][3]; /* I + D0 and its inverse */
    double steps[HS_MAX_BIAS_STEPS][4]; /* sorted by time */
    int scale_varies; /* D depends on time or temperature */
    int spikes_on, temp_on, att_on;
    hs_rng_t rng_noise, rng_duty, rng_fault, rng_spike, rng_temp, rng_aux, rng_att;
    double dt, h_sub, clip;
    uint64_t n_samples;
    int substeps;
    /* torquers */
    double duty[3], prev_duty[3], next_duty[3], next_pwm_t, bdot_prev[3];
    int bdot_have_prev;
    double temp_C; /* true temperature at the current sample */
    hs_point_t cur;
    /* truth accumulators */
    hs_truth_t tr;
    double sum_floor2, sum_eps2, sum_att2, sum_temp;
} hs_run_t;

/* Per-sample values the phases pass on. */
typedef struct {
    double a[3][3];   /* attitude, inertial -> body */
    double ku[3];     /* K u_eff */
    double measured[3]; /* the reading before a missing sample is blanked */
} hs_step_t;

static double round_duty(double u)
{
    if (u > 1.0) {
        u = 1.0;
    } else if (u < -1.0) {
        u = -1.0;
    }
    return round(u / HS_DUTY_RESOLUTION) * HS_DUTY_RESOLUTION;
}

static double quantise(double v, double lsb)
{
    return lsb > 0.0 ? round(v / lsb) * lsb : v;
}

static int field_at(const hs_scenario_t *sc, const hs_orbit_t *orb, double t_s, hs_point_t *p,
                    char *err, size_t errlen)
{
    double v[3];
    const double unix_s = sc->epoch_unix_s + t_s;
    hs_orbit_state(orb, t_s, p->r_i, v);
    p->unix_s = unix_s;
    p->gmst = hs_gmst_rad(unix_s);
    hs_inertial_to_ecef(p->gmst, p->r_i, p->r_e);
    hs_ecef_to_geodetic(p->r_e, &p->lat, &p->lon, &p->alt);
    magcal_igrf_field_t f;
    double year = 0.0;
    if (hs_unix_to_decimal_year(unix_s, &year) != 0) {
        hs_set_err(err, errlen, "time out of range at t = %.3f s", t_s);
        return -1;
    }
    const magcal_igrf_status_t st = magcal_igrf_ecef(year, p->r_e, sc->igrf_degree, &f);
    if (st != MAGCAL_IGRF_OK) {
        hs_set_err(err, errlen, "IGRF failed at t = %.3f s (year %.4f): %s", t_s, year, magcal_igrf_status_str(st));
        return -1;
    }
    for (int i = 0; i < 3; ++i) {
        p->h_e[i] = f.ecef_nT[i];
    }
    hs_ecef_to_inertial(p->gmst, p->h_e, p->h_i);
    return 0;
}

/* ---- the sensor model ------------------------------------------------- */

/* b(t, T, a) = b0 + sum of the steps with t_j <= t + r (t - t0) for t > t0
 *            + c_b (T - T0) + sum_j G_j a_j
 * (the temperature and auxiliary terms only when they are on, so that the
 * arithmetic of a scenario without them is that of the plain model) */
static void bias_at(const hs_run_t *run, double t, double temp_C, const double aux_A[HS_MAX_AUX], double out[3])
{
    const hs_scenario_t *sc = run->sc;
    for (int i = 0; i < 3; ++i) {
        out[i] = sc->bias_nT[i];
    }
    for (int j = 0; j < sc->n_bias_steps; ++j) {
        if (t + HS_TIME_EPS >= run->steps[j][0]) {
            for (int i = 0; i < 3; ++i) {
                out[i] += run->steps[j][1 + i];
            }
        }
    }
    if (t > sc->drift_t0_s) {
        for (int i = 0; i < 3; ++i) {
            out[i] += sc->drift_nT_h[i] * (t - sc->drift_t0_s) / HS_S_PER_H;
        }
    }
    if (run->temp_on) {
        for (int i = 0; i < 3; ++i) {
            out[i] += sc->bias_temp_nT_C[i] * (temp_C - sc->temp_ref_C);
        }
    }
    for (int j = 0; j < sc->n_aux; ++j) {
        for (int i = 0; i < 3; ++i) {
            out[i] += sc->aux[j].G_nT_A[i] * aux_A[j];
        }
    }
}

/* D(t, T) = D0 + D_drift t + A sin(2 pi t / P) + diag(c_D) (T - T0) */
static void scale_at(const hs_run_t *run, double t, double temp_C, double d6[6])
{
    const hs_scenario_t *sc = run->sc;
    const double wave = sc->D_wave[0] > 0.0 ? sin(HS_TWO_PI * t / sc->D_wave[0]) : 0.0;
    for (int i = 0; i < 6; ++i) {
        d6[i] = sc->D[i] + sc->D_drift_h[i] * t / HS_S_PER_H + sc->D_wave[1 + i] * wave;
    }
    if (run->temp_on) {
        for (int i = 0; i < 3; ++i) {
            d6[i] += sc->D_temp_C[i] * (temp_C - sc->temp_ref_C);
        }
    }
}

/* I + D at (t, T) into ipd (and its inverse if ipd_inv is not NULL). */
static int ipd_at(const hs_run_t *run, double t, double temp_C, double d6[6], double ipd[3][3],
                  double ipd_inv[3][3], char *err, size_t errlen)
{
    if (!run->scale_varies) {
        memcpy(d6, run->sc->D, 6 * sizeof(double));
        memcpy(ipd, run->ipd0, sizeof run->ipd0);
        if (ipd_inv != NULL) {
            memcpy(ipd_inv, run->ipd0_inv, sizeof run->ipd0_inv);
        }
        return 0;
    }
    scale_at(run, t, temp_C, d6);
    if (!hs_scn_ipd(d6, ipd) || (ipd_inv != NULL && hs_mat3_inv(ipd, ipd_inv) != 0)) {
        hs_set_err(err, errlen, "I + D(t, T) is not positive definite at t = %.3f s", t);
        return -1;
    }
    return 0;
}

/* ---- set-up ------------------------------------------------------------ */

/* Slow mode starts in the local orbital frame (x_b ~ velocity, y_b =
 * -orbit normal, z_b = nadir) turned by q0 (elsewhere q0 is the attitude). */
static void slow_initial_attitude(const hs_scenario_t *sc, const hs_orbit_t *orb, double q_init[4])
{
    double r[3], v[3], h[3], lvlh[3][3], q_lvlh[4], q0n[4];
    hs_orbit_state(orb, 0.0, r, v);
    hs_cross3(r, v, h);
    const double rn = hs_norm3(r), hn = hs_norm3(h);
    double xb[3];
    const double yb[3] = {-h[0] / hn, -h[1] / hn, -h[2] / hn};
    const double zb[3] = {-r[0] / rn, -r[1] / rn, -r[2] / rn};
    hs_cross3(yb, zb, xb);
    for (int i = 0; i < 3; ++i) {
        lvlh[i][0] = xb[i];
        lvlh[i][1] = yb[i];
        lvlh[i][2] = zb[i];
    }
    hs_mat_to_quat(lvlh, q_lvlh);
    memcpy(q0n, sc->q0, sizeof q0n);
    hs_quat_normalize(q0n);
    hs_quat_mul(q_lvlh, q0n, q_init);
}

static int setup_orbit_attitude(hs_run_t *run, char *err, size_t errlen)
{
    const hs_scenario_t *sc = run->sc;
    hs_orbit_t *orb = &run->orb;
    memset(orb, 0, sizeof *orb);
    orb->a_km = HS_RE_KM + sc->alt_km;
    orb->e = sc->ecc;
    orb->i_rad = sc->inc_deg * HS_DEG;
    orb->raan_rad = sc->raan_deg * HS_DEG;
    orb->argp_rad = sc->argp_deg * HS_DEG;
    orb->m0_rad = sc->ma0_deg * HS_DEG;
    orb->j2 = sc->j2;
    if (hs_orbit_init(orb) != 0) {
        hs_set_err(err, errlen, "orbit elements out of range");
        return -1;
    }

    double w0[3];
    if (sc->mode == HS_MODE_SLOW) {
        /* orbit rate: that of the argument of latitude, dM/dt + dargp/dt
         * (with J2 it differs from the two-body mean motion by ~0.1 %) */
        const double n = hs_norm3(sc->slow_axis);
        const double rate = sc->slow_factor * (orb->m_dot + orb->argp_dot);
        for (int i = 0; i < 3; ++i) {
            w0[i] = sc->slow_axis[i] / n * rate;
        }
    } else {
        for (int i = 0; i < 3; ++i) {
            w0[i] = sc->rate0_deg_s[i] * HS_DEG;
        }
    }
    double q_init[4];
    memcpy(q_init, sc->q0, sizeof q_init);
    if (sc->mode == HS_MODE_SLOW) {
        slow_initial_attitude(sc, orb, q_init);
    }
    if (hs_rigid_init(&run->rb, sc->inertia, q_init, w0) != 0) {
        hs_set_err(err, errlen, "inertia must be positive definite and q0 non-zero");
        return -1;
    }
    return 0;
}

static int setup_sensor(hs_run_t *run, char *err, size_t errlen)
{
    const hs_scenario_t *sc = run->sc;
    hs_scenario_misalignment(sc, run->mis);
    if (!hs_scn_ipd(sc->D, run->ipd0) || hs_mat3_inv(run->ipd0, run->ipd0_inv) != 0) {
        hs_set_err(err, errlen, "I + D is singular");
        return -1;
    }
    hs_scn_sorted_steps(sc, run->steps);
    run->temp_on = sc->temp_profile != HS_TEMP_NONE;
    run->scale_varies = hs_scn_D_time_varies(sc) || (run->temp_on && hs_scn_any_nonzero(sc->D_temp_C, 3));
    run->spikes_on = sc->spike_rate > 0.0;
    run->att_on = sc->att_frame != HS_ATT_NONE;
    /* the clipping level is the largest whole LSB within the range */
    run->clip = (sc->lsb_nT > 0.0) ? floor(sc->range_nT / sc->lsb_nT) * sc->lsb_nT : sc->range_nT;
    return 0;
}

static int setup(hs_run_t *run, const hs_scenario_t *sc, char *err, size_t errlen)
{
    memset(run, 0, sizeof *run);
    run->sc = sc;
    if (setup_orbit_attitude(run, err, errlen) != 0 || setup_sensor(run, err, errlen) != 0) {
        return -1;
    }
    hs_rng_seed(&run->rng_noise, sc->seed, HS_STREAM_NOISE);
    hs_rng_seed(&run->rng_duty, sc->seed, HS_STREAM_DUTY);
    hs_rng_seed(&run->rng_fault, sc->seed, HS_STREAM_FAULT);
    hs_rng_seed(&run->rng_spike, sc->seed, HS_STREAM_SPIKE);
    hs_rng_seed(&run->rng_temp, sc->seed, HS_STREAM_TEMP);
    hs_rng_seed(&run->rng_aux, sc->seed, HS_STREAM_AUX);
    hs_rng_seed(&run->rng_att, sc->seed, HS_STREAM_ATT);

    run->dt = 1.0 / sc->rate_hz;
    run->n_samples = (uint64_t)ceil(sc->duration_s * sc->rate_hz - HS_TIME_EPS);
    run->substeps = (int)ceil(run->dt / sc->att_step_s - HS_TIME_EPS);
    if (run->substeps < 1) {
        run->substeps = 1;
    }
    run->h_sub = run->dt / (double)run->substeps;

    run->tr.href_min_nT = INFINITY;
    run->tr.href_max_nT = 0.0;
    run->tr.orbit_period_s = HS_TWO_PI / run->orb.n_rad_s;
    run->tr.temp_min_C = run->temp_on ? INFINITY : NAN;
    run->tr.temp_max_C = run->temp_on ? -INFINITY : NAN;
    run->tr.temp_mean_C = NAN;
    run->tr.att_err_rms_deg = NAN;
    if (run->temp_on) {
        run->temp_C = hs_temp_initial(sc, &run->orb);
    }
    return field_at(sc, &run->orb, 0.0, &run->cur, err, errlen);
}

/* ---- the phases of one sample ---------------------------------------- */

/* duty commanded at this sample (a masked coil never moves) */
static void phase_duty(hs_run_t *run, double t)
{
    const hs_scenario_t *sc = run->sc;
    switch (sc->mode) {
    case HS_MODE_TUMBLE:
    case HS_MODE_SLOW:
        run->duty[0] = run->duty[1] = run->duty[2] = 0.0;
        break;
    case HS_MODE_PWM:
        if (t + HS_TIME_EPS >= run->next_pwm_t) {
            for (int i = 0; i < 3; ++i) {
                run->duty[i] = round_duty(sc->pwm_amplitude * (2.0 * hs_rng_uniform(&run->rng_duty) - 1.0));
            }
            run->next_pwm_t += sc->pwm_interval_s;
        }
        break;
    case HS_MODE_BDOT:
        memcpy(run->duty, run->next_duty, sizeof run->duty);
        break;
    }
    for (int i = 0; i < 3; ++i) {
        if (sc->duty_mask[i] == 0.0) {
            run->duty[i] = 0.0;
        }
    }
}

/* Sun, shadow, temperature and auxiliary currents (true and logged). The
 * temperature and auxiliary streams draw a fixed count per sample. */
static void phase_environment(hs_run_t *run, hs_sample_t *s, const double a[3][3])
{
    const hs_scenario_t *sc = run->sc;
    hs_sun_dir(s->unix_s, s->sun_inertial);
    s->sunlit = hs_sunlit(run->cur.r_i, s->sun_inertial);
    s->temp_C = s->temp_log_C = NAN;
    if (run->temp_on) {
        s->temp_C = run->temp_C;
        /* telemetry: T + noise, quantised */
        s->temp_log_C = quantise(run->temp_C + sc->temp_noise_C * hs_rng_normal(&run->rng_temp), sc->temp_lsb_C);
    }
    double sun_body[3];
    hs_mat3_mul_vec(a, s->sun_inertial, sun_body);
    for (int j = 0; j < HS_MAX_AUX; ++j) {
        const double draw = hs_rng_normal(&run->rng_aux);
        s->aux_A[j] = s->aux_log_A[j] = NAN;
        if (j < sc->n_aux) {
            s->aux_A[j] = hs_aux_current(&sc->aux[j], s->sunlit, sun_body, draw);
            s->aux_log_A[j] = quantise(s->aux_A[j], sc->aux[j].lsb_A);
        }
    }
}

/* B_raw = (I + D)^-1 (M A H + b + K u_eff + eps) */
static int phase_sensor(hs_run_t *run, hs_sample_t *s, hs_step_t *st, char *err, size_t errlen)
{
    const hs_scenario_t *sc = run->sc;
    const double *u_eff = (sc->lag == 1) ? run->prev_duty : run->duty;
    hs_mat3_mul_vec(st->a, run->cur.h_i, s->h_body_nT);
    hs_mat3_mul_vec(run->mis, s->h_body_nT, s->h_sensor_nT);
    bias_at(run, s->t_s, s->temp_C, s->aux_A, s->bias_nT);
    double ipd[3][3], ipd_inv[3][3];
    if (ipd_at(run, s->t_s, s->temp_C, s->D, ipd, ipd_inv, err, errlen) != 0) {
        return -1;
    }
    double y[3];
    hs_mat3_mul_vec(sc->K_nT, u_eff, st->ku);
    for (int i = 0; i < 3; ++i) {
        s->eps_nT[i] = sc->noise_nT[i] * hs_rng_normal(&run->rng_noise);
        y[i] = s->h_sensor_nT[i] + s->bias_nT[i] + st->ku[i] + s->eps_nT[i];
    }
    hs_mat3_mul_vec(ipd_inv, y, s->b_nT);
    memcpy(s->duty, run->duty, sizeof s->duty);
    memcpy(s->u_eff, u_eff, sizeof s->u_eff);
    return 0;
}

/* A spike: its size uniform in [min, max] with a random sign, on one axis
 * or perpendicular to the true field. Seven draws per sample. */
static void draw_spike(hs_run_t *run, const hs_sample_t *s, double spike[3], int *hit)
{
    const hs_scenario_t *sc = run->sc;
    hs_rng_t *r = &run->rng_spike;
    const double u = hs_rng_uniform(r);
    const double size = sc->spike_size_nT[0] + (sc->spike_size_nT[1] - sc->spike_size_nT[0]) * hs_rng_uniform(r);
    const double sign = hs_rng_uniform(r) < 0.5 ? -1.0 : 1.0;
    const int random_axis = (int)(3.0 * hs_rng_uniform(r)) % 3;
    double dir[3];
    for (int i = 0; i < 3; ++i) {
        dir[i] = hs_rng_normal(r);
        spike[i] = 0.0;
    }
    *hit = u < sc->spike_rate;
    if (!*hit) {
        return;
    }
    switch (sc->spike_axis) {
    case HS_SPIKE_X:
    case HS_SPIKE_Y:
    case HS_SPIKE_Z:
        spike[sc->spike_axis] = sign * size;
        break;
    case HS_SPIKE_RANDOM_AXIS:
        spike[random_axis] = sign * size;
        break;
    case HS_SPIKE_PERP: {
        /* dir minus its component along the field, normalised */
        const double hn = hs_norm3(s->h_sensor_nT);
        const double along = hs_dot3(dir, s->h_sensor_nT) / (hn * hn);
        for (int i = 0; i < 3; ++i) {
            dir[i] -= along * s->h_sensor_nT[i];
        }
        const double dn = hs_norm3(dir);
        for (int i = 0; i < 3; ++i) {
            spike[i] = size * dir[i] / dn;
        }
        break;
    }
    }
}

/* Faults on the reading, in order: outlier, spike, quantisation,
 * saturation; then a missing sample. The fault stream draws the same count
 * per sample whatever the rates, so it stays aligned when a rate changes. */
static void phase_faults(hs_run_t *run, hs_sample_t *s, hs_step_t *st)
{
    const hs_scenario_t *sc = run->sc;
    const double u_out = hs_rng_uniform(&run->rng_fault);
    double dir[3];
    for (int i = 0; i < 3; ++i) {
        dir[i] = hs_rng_normal(&run->rng_fault);
    }
    const double u_miss = hs_rng_uniform(&run->rng_fault);
    if (u_out < sc->outlier_rate) {
        const double dn = hs_norm3(dir);
        for (int i = 0; i < 3; ++i) {
            s->b_nT[i] += sc->outlier_nT * dir[i] / dn;
        }
        s->outlier = 1;
    }
    if (run->spikes_on) {
        int hit = 0;
        draw_spike(run, s, s->spike_nT, &hit);
        if (hit) {
            for (int i = 0; i < 3; ++i) {
                s->b_nT[i] += s->spike_nT[i];
            }
            s->spike = 1;
        }
    }
    for (int i = 0; i < 3; ++i) {
        s->b_nT[i] = quantise(s->b_nT[i], sc->lsb_nT);
        if (sc->range_nT > 0.0 && fabs(s->b_nT[i]) > run->clip) {
            s->b_nT[i] = copysign(run->clip, s->b_nT[i]);
            s->saturated = 1;
        }
    }
    s->missing = u_miss < sc->missing_rate;
    s->spike = s->spike && !s->missing;
    memcpy(st->measured, s->b_nT, sizeof st->measured);
}

/* What a perfect calibration leaves, with the model evaluated at the
 * logged temperature and auxiliary values (the inputs a filter has):
 *   floor = |(I + D) B - b - K u_eff| - |H|,  floor_eps = |M A H + eps| - |H| */
static int phase_floor(hs_run_t *run, hs_sample_t *s, const hs_step_t *st, char *err, size_t errlen)
{
    double he[3];
    for (int i = 0; i < 3; ++i) {
        he[i] = s->h_sensor_nT[i] + s->eps_nT[i];
    }
    s->href_nT = hs_norm3(run->cur.h_e);
    s->floor_eps_nT = hs_norm3(he) - s->href_nT;
    if (s->missing) {
        s->floor_nT = NAN;
        s->b_nT[0] = s->b_nT[1] = s->b_nT[2] = NAN;
        return 0;
    }
    double bias[3], ipd[3][3], d6[6], cal[3];
    memcpy(bias, s->bias_nT, sizeof bias);
    memcpy(ipd, run->ipd0, sizeof ipd);
    if (run->temp_on || run->sc->n_aux > 0) {
        bias_at(run, s->t_s, s->temp_log_C, s->aux_log_A, bias);
    }
    if (run->scale_varies && ipd_at(run, s->t_s, s->temp_log_C, d6, ipd, NULL, err, errlen) != 0) {
        return -1;
    }
    hs_mat3_mul_vec(ipd, s->b_nT, cal);
    for (int i = 0; i < 3; ++i) {
        cal[i] -= bias[i] + st->ku[i];
    }
    s->floor_nT = hs_norm3(cal) - s->href_nT;
    return 0;
}

/* Unit quaternion of a rotation vector th (angle |th| about th / |th|). */
static void rotvec_quat(const double th[3], double q[4])
{
    const double ang = hs_norm3(th);
    q[0] = cos(0.5 * ang);
    for (int i = 0; i < 3; ++i) {
        q[1 + i] = ang > 0.0 ? sin(0.5 * ang) * th[i] / ang : 0.0;
    }
}

/* True attitude body from the output frame, and the field in it. */
static void attitude_ref(const hs_run_t *run, const hs_step_t *st, double q_ref_body[4], double h_ref[3])
{
    double a_ref[3][3];
    if (run->sc->att_frame == HS_ATT_ECEF || run->sc->att_frame == HS_ATT_J2000) {
        /* v_body = A v_I = A R_ix v_X, X the output frame: the columns of
         * R_ix are its axes in the inertial frame. ECEF: v_I = Rz(GMST) v_E;
         * J2000: v_E = R_ej v_J (magcal_igrf_eci_to_ecef, the flight model),
         * so R_ij = Rz(GMST) R_ej and H_J = R_ej^T H_E. */
        const int j2000 = run->sc->att_frame == HS_ATT_J2000;
        magcal_real_t r_ej[3][3] = {{1.0, 0.0, 0.0}, {0.0, 1.0, 0.0}, {0.0, 0.0, 1.0}};
        if (j2000) {
            (void)magcal_igrf_eci_to_ecef((int64_t)llround(run->cur.unix_s * HS_US_PER_S), r_ej);
        }
        double r_ix[3][3];
        for (int j = 0; j < 3; ++j) {
            double e[3], c[3];
            for (int i = 0; i < 3; ++i) {
                e[i] = (double)r_ej[i][j];
            }
            hs_ecef_to_inertial(run->cur.gmst, e, c);
            for (int i = 0; i < 3; ++i) {
                r_ix[i][j] = c[i];
            }
        }
        hs_mat3_mul(st->a, r_ix, a_ref);
        for (int i = 0; i < 3; ++i) {
            h_ref[i] = 0.0;
            for (int k = 0; k < 3; ++k) {
                h_ref[i] += (double)r_ej[k][i] * run->cur.h_e[k];
            }
        }
    } else {
        memcpy(a_ref, st->a, sizeof a_ref);
        memcpy(h_ref, run->cur.h_i, 3 * sizeof(double));
    }
    hs_mat_to_quat(a_ref, q_ref_body);
}

/* The attitude output: true attitude body from the reference frame,
 *   q_log = q(theta) * q_ref_body,  theta ~ N(0, diag sigma^2) (body axes),
 * so that R(q_log) = R(theta) R(q_ref_body); none during an outage. Three
 * draws per sample. */
static void phase_attitude(hs_run_t *run, hs_sample_t *s, const hs_step_t *st)
{
    const hs_scenario_t *sc = run->sc;
    double draw[3];
    for (int i = 0; i < 3; ++i) {
        draw[i] = hs_rng_normal(&run->rng_att);
        s->q_ref_body[i] = s->q_log[i] = s->h_ref_nT[i] = NAN;
    }
    s->q_ref_body[3] = s->q_log[3] = NAN;
    if (!run->att_on) {
        return;
    }
    attitude_ref(run, st, s->q_ref_body, s->h_ref_nT);
    /* sigma of this sample: constant, or swinging once per orbit */
    for (int i = 0; i < 3; ++i) {
        s->att_sigma_deg[i] = sc->att_sigma_deg[i];
        if (sc->att_sigma_max_deg > 0.0) {
            const double phase = 0.5 - 0.5 * cos(HS_TWO_PI * s->t_s / run->tr.orbit_period_s);
            s->att_sigma_deg[i] = sc->att_sigma_deg[0] + (sc->att_sigma_max_deg - sc->att_sigma_deg[0]) * phase;
        }
        s->att_err_rad[i] = s->att_sigma_deg[i] * HS_DEG * draw[i];
    }
    const double *out = sc->att_outage_s;
    s->att_valid = !(out[0] > 0.0 && s->t_s + HS_TIME_EPS >= out[2]
                     && fmod(s->t_s - out[2] + HS_TIME_EPS, out[0]) < out[1]);
    if (s->att_valid) {
        double qe[4];
        rotvec_quat(s->att_err_rad, qe);
        hs_quat_mul(qe, s->q_ref_body, s->q_log);
        hs_quat_normalize(s->q_log);
        if (s->q_log[0] < 0.0) {
            for (int i = 0; i < 4; ++i) {
                s->q_log[i] = -s->q_log[i];
            }
        }
    }
}

static void copy_point(const hs_run_t *run, hs_sample_t *s)
{
    s->lat_deg = run->cur.lat;
    s->lon_deg = run->cur.lon;
    s->alt_km = run->cur.alt;
    memcpy(s->h_ecef_nT, run->cur.h_e, sizeof s->h_ecef_nT);
    memcpy(s->h_inertial_nT, run->cur.h_i, sizeof s->h_inertial_nT);
    memcpy(s->q, run->rb.q, sizeof s->q);
    memcpy(s->w_body_rad_s, run->rb.w, sizeof s->w_body_rad_s);
    memcpy(s->r_inertial_km, run->cur.r_i, sizeof s->r_inertial_km);
    memcpy(s->r_ecef_km, run->cur.r_e, sizeof s->r_ecef_km);
}

static void truth_add(hs_run_t *run, const hs_sample_t *s)
{
    hs_truth_t *tr = &run->tr;
    tr->samples++;
    tr->missing += (uint64_t)s->missing;
    tr->outliers += (uint64_t)s->outlier;
    tr->saturated += (uint64_t)s->saturated;
    tr->spikes += (uint64_t)s->spike;
    tr->sunlit += (uint64_t)s->sunlit;
    if (!s->missing && !s->outlier && !s->saturated && !s->spike) {
        tr->valid++;
        run->sum_floor2 += s->floor_nT * s->floor_nT;
        run->sum_eps2 += s->floor_eps_nT * s->floor_eps_nT;
    }
    tr->href_min_nT = fmin(tr->href_min_nT, s->href_nT);
    tr->href_max_nT = fmax(tr->href_max_nT, s->href_nT);
    memcpy(tr->bias_final_nT, s->bias_nT, sizeof tr->bias_final_nT);
    memcpy(tr->D_final, s->D, sizeof tr->D_final);
    tr->rate_final_deg_s = hs_norm3(run->rb.w) / HS_DEG;
    if (run->temp_on) {
        tr->temp_min_C = fmin(tr->temp_min_C, s->temp_C);
        tr->temp_max_C = fmax(tr->temp_max_C, s->temp_C);
        run->sum_temp += s->temp_C;
    }
    if (s->att_valid) {
        tr->att_samples++;
        run->sum_att2 += hs_dot3(s->att_err_rad, s->att_err_rad);
    }
}

static void truth_finish(hs_run_t *run)
{
    hs_truth_t *tr = &run->tr;
    tr->noise_floor_nT = tr->valid > 0 ? sqrt(run->sum_floor2 / (double)tr->valid) : 0.0;
    tr->noise_floor_eps_nT = tr->valid > 0 ? sqrt(run->sum_eps2 / (double)tr->valid) : 0.0;
    if (run->temp_on && tr->samples > 0) {
        tr->temp_mean_C = run->sum_temp / (double)tr->samples;
    }
    if (tr->att_samples > 0) {
        tr->att_err_rms_deg = sqrt(run->sum_att2 / (double)tr->att_samples) / HS_DEG;
    }
}

/* B-dot for the next sample, from the measured field rate with the torquer
 * term removed (fraction bdot_comp of the true K u_eff):
 *   u_{k+1} = sat(-gain (B_k - B_{k-1}) / dt) */
static void bdot_next(hs_run_t *run, const hs_sample_t *s, const hs_step_t *st)
{
    const hs_scenario_t *sc = run->sc;
    if (s->missing || s->saturated || s->outlier || s->spike) {
        run->bdot_have_prev = 0; /* hold the duty until two good readings */
        return;
    }
    double bm[3];
    for (int i = 0; i < 3; ++i) {
        bm[i] = st->measured[i] - sc->bdot_comp * st->ku[i];
    }
    if (run->bdot_have_prev) {
        for (int i = 0; i < 3; ++i) {
            run->next_duty[i] = round_duty(-sc->bdot_gain * (bm[i] - run->bdot_prev[i]) / run->dt);
        }
    }
    memcpy(run->bdot_prev, bm, sizeof run->bdot_prev);
    run->bdot_have_prev = 1;
}

/* Attitude over [t, t + dt): coil dipole m = mtq_max * duty, field linear
 * between this sample and the next; the temperature follows its target. */
static int propagate(hs_run_t *run, const hs_sample_t *s, char *err, size_t errlen)
{
    const hs_scenario_t *sc = run->sc;
    hs_point_t nxt;
    if (field_at(sc, &run->orb, s->t_s + run->dt, &nxt, err, errlen) != 0) {
        return -1;
    }
    double m[3], h0[3], h1[3];
    for (int i = 0; i < 3; ++i) {
        m[i] = sc->mtq_max_Am2[i] * run->duty[i];
    }
    for (int j = 0; j < run->substeps; ++j) {
        const double f0 = (double)j / (double)run->substeps;
        const double f1 = (double)(j + 1) / (double)run->substeps;
        for (int i = 0; i < 3; ++i) {
            h0[i] = HS_NT_TO_T * (run->cur.h_i[i] + f0 * (nxt.h_i[i] - run->cur.h_i[i]));
            h1[i] = HS_NT_TO_T * (run->cur.h_i[i] + f1 * (nxt.h_i[i] - run->cur.h_i[i]));
        }
        hs_rigid_step(&run->rb, run->h_sub, m, h0, h1);
    }
    run->cur = nxt;
    if (run->temp_on) {
        run->temp_C = hs_temp_step(run->temp_C, hs_temp_target(sc, s->sunlit), run->dt, sc->temp_tau_s);
    }
    return 0;
}

/* One sample: returns 0, 1 if the callback stopped the run, -1 on error. */
static int run_sample(hs_run_t *run, uint64_t k, hs_sample_t *s, hs_sample_cb cb, void *ctx, char *err,
                      size_t errlen)
{
    const double t = (double)k * run->dt;
    memset(s, 0, sizeof *s);
    s->index = k;
    s->t_s = t;
    s->unix_s = run->sc->epoch_unix_s + t;
    hs_scn_format_utc(s->unix_s, s->utc, sizeof s->utc);

    hs_step_t st;
    hs_rigid_attitude(&run->rb, st.a);
    phase_duty(run, t);
    phase_environment(run, s, st.a);
    if (phase_sensor(run, s, &st, err, errlen) != 0) {
        return -1;
    }
    phase_faults(run, s, &st);
    if (phase_floor(run, s, &st, err, errlen) != 0) {
        return -1;
    }
    phase_attitude(run, s, &st);
    copy_point(run, s);
    truth_add(run, s);
    if (cb != NULL && cb(s, ctx) != 0) {
        return 1;
    }
    if (run->sc->mode == HS_MODE_BDOT) {
        bdot_next(run, s, &st);
    }
    if (k + 1 < run->n_samples && propagate(run, s, err, errlen) != 0) {
        return -1;
    }
    memcpy(run->prev_duty, run->duty, sizeof run->prev_duty);
    return 0;
}

int hs_scenario_run(const hs_scenario_t *sc, hs_sample_cb cb, void *ctx, hs_truth_t *truth_out,
                    char *err, size_t errlen)
{
    if (hs_scenario_validate(sc, err, errlen) != 0) {
        return -1;
    }
    hs_run_t *run = malloc(sizeof *run);
    hs_sample_t *s = malloc(sizeof *s);
    int rc = -1;
    if (run == NULL || s == NULL) {
        hs_set_err(err, errlen, "out of memory");
    } else if (setup(run, sc, err, errlen) == 0) {
        rc = 0;
        for (uint64_t k = 0; k < run->n_samples && rc == 0; ++k) {
            rc = run_sample(run, k, s, cb, ctx, err, errlen);
        }
        if (rc >= 0) {
            truth_finish(run);
            if (truth_out != NULL) {
                *truth_out = run->tr;
            }
        }
    }
    free(run);
    free(s);
    return rc;
}
