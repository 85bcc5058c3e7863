/* SPDX-License-Identifier: Apache-2.0 */
/* Small synthetic generator for the tests: see synth.h. */
#include "synth.h"

#include <math.h>
#include <string.h>

#define SYNTH_PI 3.14159265358979323846
#define SYNTH_ORBIT_S 5600.0   /* period of the |H| sweep and of the field direction */
#define SYNTH_H_MEAN 35000.0   /* |H| sweeps 20,000-50,000 nT */
#define SYNTH_H_AMPL 15000.0
#define SYNTH_AXIS_DRIFT 0.05  /* rad/s^(1/2) random wander of the rotation axis */

static uint64_t splitmix64(uint64_t *state)
{
    uint64_t z = (*state += 0x9E3779B97F4A7C15ull);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return z ^ (z >> 31);
}

double synth_uniform(uint64_t *state)
{
    return (double)(splitmix64(state) >> 11) * (1.0 / 9007199254740992.0);
}

double synth_normal(uint64_t *state)
{
    /* Box-Muller; u1 in (0, 1] so the log is finite. */
    double u1 = 1.0 - synth_uniform(state);
    double u2 = synth_uniform(state);
    return sqrt(-2.0 * log(u1)) * cos(2.0 * SYNTH_PI * u2);
}

void synth_default_truth(synth_truth_t *truth, int with_k)
{
    static const double bias[3] = {1200.0, -800.0, 2500.0};
    static const double d[6] = {0.025, -0.018, 0.031, 0.012, -0.008, 0.015};
    static const double k[3][3] = {{1800.0, -1200.0, 600.0}, {900.0, 2200.0, -1500.0}, {-700.0, 1100.0, 2600.0}};
    memset(truth, 0, sizeof(*truth));
    memcpy(truth->bias_nT, bias, sizeof(bias));
    memcpy(truth->D, d, sizeof(d));
    if (with_k) {
        memcpy(truth->K_nT, k, sizeof(k));
    }
}

void synth_default_config(synth_config_t *cfg, uint64_t seed, int with_k)
{
    memset(cfg, 0, sizeof(*cfg));
    cfg->seed = seed;
    cfg->dt_s = 1.0;
    cfg->noise_nT[0] = cfg->noise_nT[1] = cfg->noise_nT[2] = 100.0;
    cfg->rate_deg_s = 3.0;
    cfg->duty_hold_s = 7.0;
    cfg->lag = 0;
    synth_default_truth(&cfg->truth, with_k);
}

static void normalise3(double v[3])
{
    double n = sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
    v[0] /= n;
    v[1] /= n;
    v[2] /= n;
}

static void random_duties(synth_t *s)
{
    for (int i = 0; i < 3; ++i) {
        s->duty[i] = 2.0 * synth_uniform(&s->rng) - 1.0;
    }
}

void synth_init(synth_t *s, const synth_config_t *cfg)
{
    memset(s, 0, sizeof(*s));
    s->cfg = *cfg;
    s->rng = cfg->seed * 0x2545F4914F6CDD1Dull + 1u;
    s->q[0] = 1.0;
    for (int i = 0; i < 3; ++i) {
        s->axis[i] = synth_normal(&s->rng);
    }
    normalise3(s->axis);
    if (cfg->duty_hold_s > 0.0) {
        random_duties(s);
    }
    s->next_duty_change_s = cfg->duty_hold_s;
    s->next_step_s = cfg->step_period_s;
}

/* Rotate v by the unit quaternion q (scalar first): v' = q v q*. */
static void quat_rotate(const double q[4], const double v[3], double out[3])
{
    double w = q[0], x = q[1], y = q[2], z = q[3];
    double r[3][3] = {{1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)},
                      {2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)},
                      {2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)}};
    for (int i = 0; i < 3; ++i) {
        out[i] = r[i][0] * v[0] + r[i][1] * v[1] + r[i][2] * v[2];
    }
}

static void quat_advance(double q[4], const double axis[3], double angle)
{
    double h = 0.5 * angle;
    double dq[4] = {cos(h), axis[0] * sin(h), axis[1] * sin(h), axis[2] * sin(h)};
    double r[4] = {dq[0] * q[0] - dq[1] * q[1] - dq[2] * q[2] - dq[3] * q[3],
                   dq[0] * q[1] + dq[1] * q[0] + dq[2] * q[3] - dq[3] * q[2],
                   dq[0] * q[2] - dq[1] * q[3] + dq[2] * q[0] + dq[3] * q[1],
                   dq[0] * q[3] + dq[1] * q[2] - dq[2] * q[1] + dq[3] * q[0]};
    double n = sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2] + r[3] * r[3]);
    for (int i = 0; i < 4; ++i) {
        q[i] = r[i] / n;
    }
}

static void sym_from6(const double d[6], double m[3][3])
{
    m[0][0] = 1.0 + d[0];
    m[1][1] = 1.0 + d[1];
    m[2][2] = 1.0 + d[2];
    m[0][1] = m[1][0] = d[3];
    m[0][2] = m[2][0] = d[4];
    m[1][2] = m[2][1] = d[5];
}

/* Solve m x = v for a 3x3 m by Cramer's rule (m is near identity here). */
static void solve3(const double m[3][3], const double v[3], double x[3])
{
    double det = m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1]) -
                 m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0]) +
                 m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0]);
    for (int c = 0; c < 3; ++c) {
        double a[3][3];
        memcpy(a, m, sizeof(a));
        for (int r = 0; r < 3; ++r) {
            a[r][c] = v[r];
        }
        x[c] = (a[0][0] * (a[1][1] * a[2][2] - a[1][2] * a[2][1]) -
                a[0][1] * (a[1][0] * a[2][2] - a[1][2] * a[2][0]) +
                a[0][2] * (a[1][0] * a[2][1] - a[1][1] * a[2][0])) /
               det;
    }
}

void synth_apply_truth(const synth_truth_t *truth, const double b_raw[3], const double u_eff[3],
                       double out[3])
{
    double m[3][3];
    sym_from6(truth->D, m);
    for (int i = 0; i < 3; ++i) {
        out[i] = m[i][0] * b_raw[0] + m[i][1] * b_raw[1] + m[i][2] * b_raw[2] - truth->bias_nT[i] -
                 (truth->K_nT[i][0] * u_eff[0] + truth->K_nT[i][1] * u_eff[1] + truth->K_nT[i][2] * u_eff[2]);
    }
}

void synth_next(synth_t *s, synth_sample_t *out)
{
    const synth_config_t *c = &s->cfg;
    double t = (double)s->k * c->dt_s;

    /* Field in the inertial frame: direction turning once per "orbit" about
     * an inclined axis, magnitude H(t) = H_mean + H_ampl sin(4 pi t / T). */
    double phase = 2.0 * SYNTH_PI * t / SYNTH_ORBIT_S;
    double dir[3] = {cos(phase), 0.6 * sin(phase), 0.8 * sin(phase) + 0.3 * cos(2.0 * phase)};
    normalise3(dir);
    double hmag = SYNTH_H_MEAN + SYNTH_H_AMPL * sin(2.0 * phase);
    double h_in[3] = {hmag * dir[0], hmag * dir[1], hmag * dir[2]};

    double h_sensor[3];
    quat_rotate(s->q, h_in, h_sensor);

    double u_eff[3];
    for (int i = 0; i < 3; ++i) {
        u_eff[i] = c->lag ? s->prev_duty[i] : s->duty[i];
    }

    /* Bias of this sample: constant + drift + steps so far. */
    if (c->step_period_s > 0.0 && t >= s->next_step_s) {
        double d[3] = {synth_normal(&s->rng), synth_normal(&s->rng), synth_normal(&s->rng)};
        normalise3(d);
        for (int i = 0; i < 3; ++i) {
            s->step_offset_nT[i] += c->step_nT * d[i];
        }
        s->next_step_s += c->step_period_s;
    }
    double bias[3];
    for (int i = 0; i < 3; ++i) {
        bias[i] = c->truth.bias_nT[i] + c->bias_drift_nT_s[i] * t + s->step_offset_nT[i];
    }

    /* B = (I + D)^-1 (A H + b + K u_eff + eps) */
    double v[3], eps[3];
    for (int i = 0; i < 3; ++i) {
        eps[i] = c->noise_nT[i] * synth_normal(&s->rng);
        v[i] = h_sensor[i] + bias[i] + eps[i] +
               c->truth.K_nT[i][0] * u_eff[0] + c->truth.K_nT[i][1] * u_eff[1] + c->truth.K_nT[i][2] * u_eff[2];
    }
    out->outlier = 0;
    if (c->outlier_prob > 0.0 && synth_uniform(&s->rng) < c->outlier_prob) {
        double d[3] = {synth_normal(&s->rng), synth_normal(&s->rng), synth_normal(&s->rng)};
        normalise3(d);
        for (int i = 0; i < 3; ++i) {
            v[i] += c->outlier_nT * d[i];
        }
        out->outlier = 1;
    }
    double m[3][3];
    sym_from6(c->truth.D, m);
    solve3(m, v, out->b_nT);
    memcpy(out->bias_nT, bias, sizeof(bias));

    out->t_us = (int64_t)llround(t * 1e6);
    memcpy(out->duty, s->duty, sizeof(out->duty));
    memcpy(out->h_sensor, h_sensor, sizeof(h_sensor));
    out->href_nT = hmag;
    double he[3] = {h_sensor[0] + eps[0], h_sensor[1] + eps[1], h_sensor[2] + eps[2]};
    out->floor_nT = sqrt(he[0] * he[0] + he[1] * he[1] + he[2] * he[2]) - hmag;

    /* Advance: attitude about a wandering axis, duties on their schedule. */
    memcpy(s->prev_duty, s->duty, sizeof(s->duty));
    for (int i = 0; i < 3; ++i) {
        s->axis[i] += SYNTH_AXIS_DRIFT * sqrt(c->dt_s) * synth_normal(&s->rng);
    }
    normalise3(s->axis);
    quat_advance(s->q, s->axis, c->rate_deg_s * SYNTH_PI / 180.0 * c->dt_s);
    s->k++;
    if (c->duty_hold_s > 0.0 && (double)s->k * c->dt_s >= s->next_duty_change_s) {
        random_duties(s);
        s->next_duty_change_s += c->duty_hold_s;
    }
}
