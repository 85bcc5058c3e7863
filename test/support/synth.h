/* SPDX-License-Identifier: Apache-2.0 */
/* Small generator of synthetic magnetometer samples with known truth, for
 * the unit and convergence tests (the full scenario generator with orbit
 * and attitude dynamics lives in host_sim/scenario).
 *
 * Everything is double and independent of magcal_real_t, so one build of
 * the generator serves both flavours. Deterministic for a given seed.
 *
 * Model (nT): B = (I + D)^-1 (A H + b + K u_eff + eps), with A a smoothly
 * tumbling attitude, |H| swept between 20,000 and 50,000 nT, u piecewise
 * constant random duties changing independently of the field, u_eff the
 * duty of this sample (lag 0) or of the previous one (lag 1), eps white
 * Gaussian noise per axis. */
#ifndef MAGCAL_TEST_SYNTH_H
#define MAGCAL_TEST_SYNTH_H

#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

typedef struct {
    double bias_nT[3];
    double D[6];       /* D11 D22 D33 D12 D13 D23 */
    double K_nT[3][3]; /* row = sensor axis, column = coil */
} synth_truth_t;

typedef struct {
    uint64_t seed;
    double dt_s;             /* sample period, s */
    double noise_nT[3];      /* sensor noise one sigma per axis */
    double rate_deg_s;       /* tumbling rate */
    double duty_hold_s;      /* duties change every duty_hold_s seconds; 0: torquers off */
    int lag;                 /* 0 or 1 */
    synth_truth_t truth;
    /* Faults (all off when zero): linear bias drift, a bias step of
     * step_nT in a random direction every step_period_s, and outliers of
     * outlier_nT in a random direction with probability outlier_prob. */
    double bias_drift_nT_s[3];
    double step_period_s;
    double step_nT;
    double outlier_prob;
    double outlier_nT;
} synth_config_t;

typedef struct {
    int64_t t_us;
    double b_nT[3];     /* raw reading */
    double duty[3];     /* duty commanded at this sample */
    double href_nT;     /* |H| */
    double h_sensor[3]; /* true A H in the sensor frame (noise-free) */
    double floor_nT;    /* |A H + eps| - |H|: the residual a perfect calibration leaves */
    double bias_nT[3];  /* true bias at this sample (drift and steps included) */
    int outlier;        /* 1 if an outlier was added to this sample */
} synth_sample_t;

typedef struct {
    synth_config_t cfg;
    uint64_t rng;
    uint64_t k;
    double q[4];        /* attitude quaternion (scalar first) */
    double axis[3];     /* current rotation axis */
    double duty[3];
    double prev_duty[3];
    double next_duty_change_s;
    double step_offset_nT[3]; /* sum of the bias steps so far */
    double next_step_s;
} synth_t;

/* Typical truth: bias of a few thousand nT, 2-3 % scale, ~1 deg
 * non-orthogonality, and (with_k) a full K of +/-1,000-3,000 nT. */
void synth_default_truth(synth_truth_t *truth, int with_k);
/* Default configuration: 1 Hz, 100 nT per axis, 3 deg/s, duties every 7 s, lag 0. */
void synth_default_config(synth_config_t *cfg, uint64_t seed, int with_k);
void synth_init(synth_t *s, const synth_config_t *cfg);
void synth_next(synth_t *s, synth_sample_t *out);

/* Calibrated field with the truth: (I + D) B - b - K u_eff. */
void synth_apply_truth(const synth_truth_t *truth, const double b_raw[3], const double u_eff[3],
                       double out[3]);

/* Uniform in [0, 1) and standard normal draws (exposed for tests). */
double synth_uniform(uint64_t *state);
double synth_normal(uint64_t *state);

#ifdef __cplusplus
}
#endif

#endif
