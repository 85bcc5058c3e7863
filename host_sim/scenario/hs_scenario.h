/* SPDX-License-Identifier: Apache-2.0 */
/**
 * @file hs_scenario.h
 * @brief Synthetic magnetometer/torquer scenarios with known truth (host only).
 *
 * A scenario is an orbit (Keplerian elements with J2 secular drift, Earth
 * rotation by GMST, IGRF-14 at each position), a rigid-body attitude
 * (inertia matrix, RK4 at a fixed step, torque = torquer dipole x field)
 * driven by one of four modes (free tumbling, B-dot detumbling, slow
 * rotation near orbit rate, random PWM duties), and a sensor with known
 * errors. The raw reading at sample k is, in nT, sensor frame,
 *
 *     B_raw = (I3 + D(t, T))^-1 (M A H + b(t, T, a) + K u_eff + eps)
 *     b(t, T, a) = b0 + steps + drift (t) + c_b (T - T0) + sum_j G_j a_j
 *     D(t, T)    = D0 + D_drift t + D_wave sin(2 pi t / P) + diag(c_D) (T - T0)
 *
 * then outliers and spikes are added, and the result is quantised (LSB) and
 * saturated (range). M is the misalignment rotation (body -> sensor), A the
 * attitude (inertial -> body), H the IGRF field (inertial), T the sensor
 * temperature (orbit-periodic with eclipse, first-order lag), a_j the
 * auxiliary currents, K the torquer coupling (row = sensor axis, column =
 * coil, nT per unit duty), u_eff the duty of this sample (lag 0) or of the
 * previous one (lag 1), eps white Gaussian noise per axis. Every term beyond
 * b0, D0, K and the steps/drift is off by default.
 *
 * Optional outputs: the temperature and auxiliary telemetry, and the attitude
 * (quaternion body from the reference frame, with an error and star-tracker
 * outages) with the reference field vector.
 *
 * Everything is deterministic for a given seed (own xoshiro256** PRNG;
 * independent streams for noise, duties, faults, spikes, temperature,
 * auxiliary channels and attitude error: turning one term on does not change
 * the draws of another).
 *
 * Typical use, in memory:
 *
 *     hs_scenario_t sc;
 *     char err[256];
 *     hs_scenario_defaults(&sc);
 *     if (hs_scenario_load_file("bdot.scn", &sc, err, sizeof err) != 0) { puts(err); ... }
 *     hs_scenario_set(&sc, "noise", "0 0 0", err, sizeof err);
 *     hs_truth_t truth;
 *     hs_scenario_run(&sc, my_callback, my_ctx, &truth, err, sizeof err);
 *
 * or to files: hs_scenario_write(&sc, "log.csv", "truth.json", &truth, err, sizeof err).
 * The scenario keys, their units and defaults: hs_scenario_print_keys() and
 * docs/scenario.md. Every function returning int returns 0 on success and -1
 * on error, with a message (file:line for file errors) in err.
 */
#ifndef HS_SCENARIO_H
#define HS_SCENARIO_H

#include <stddef.h>
#include <stdint.h>
#include <stdio.h>

#ifdef __cplusplus
extern "C" {
#endif

/** Largest number of bias steps in one scenario. */
#define HS_MAX_BIAS_STEPS 256
/** Number of auxiliary channels (aux1, aux2). */
#define HS_MAX_AUX 2

/** Attitude/torquer mode. */
typedef enum hs_mode {
    HS_MODE_TUMBLE = 0, /**< free tumbling from rate0, torquers off (duties 0). */
    HS_MODE_BDOT = 1,   /**< B-dot from rate0: u = sat(-bdot_gain dB/dt) from the measured field. */
    HS_MODE_SLOW = 2,   /**< starts in the orbital frame (turned by q0), rotating at slow_factor x mean motion about slow_axis; torquers off. */
    HS_MODE_PWM = 3     /**< random duties, piecewise constant over pwm_interval, from rate0. */
} hs_mode_t;

/** Axis of the spikes. */
typedef enum hs_spike_axis {
    HS_SPIKE_X = 0, HS_SPIKE_Y = 1, HS_SPIKE_Z = 2, /**< on one sensor axis */
    HS_SPIKE_RANDOM_AXIS = 3, /**< on one of the three axes, drawn per spike */
    HS_SPIKE_PERP = 4         /**< in a random direction perpendicular to the true sensor-frame field */
} hs_spike_axis_t;

/** Temperature profile. */
typedef enum hs_temp_profile {
    HS_TEMP_NONE = 0, /**< no temperature (no column; temperature terms not allowed) */
    HS_TEMP_ORBIT = 1 /**< first-order response to hot in sunlight, cold in eclipse */
} hs_temp_profile_t;

/** Frame of the logged attitude and reference field vector. */
typedef enum hs_att_frame {
    HS_ATT_NONE = 0, /**< no attitude output */
    HS_ATT_ECI = 1,  /**< the generator's inertial frame: equator and equinox of date (ECEF rotated by GMST about the pole) */
    HS_ATT_ECEF = 2, /**< Earth-fixed */
    HS_ATT_J2000 = 3 /**< J2000, the frame of magcal_igrf_eci (IAU 1976 precession + GMST; a star tracker's) */
} hs_att_frame_t;

/** One auxiliary channel (a current, A): a_true = (sunlit ? sun_A * f : eclipse_A) + noise,
 *  f = max(0, cos(panel normal, Sun)) if panel is non-zero, else 1. */
typedef struct hs_aux {
    double sun_A;       /**< level in sunlight */
    double eclipse_A;   /**< level in eclipse */
    double panel[3];    /**< body-frame panel normal (0 0 0: no attitude dependence) */
    double noise_A;     /**< one sigma, white, part of the true current (it acts on the field) */
    double lsb_A;       /**< telemetry resolution, 0 = off */
    double G_nT_A[3];   /**< coupling into the bias, nT per A (sensor axes) */
} hs_aux_t;

/** Every parameter of a scenario (units in the names; see docs/scenario.md). */
typedef struct hs_scenario {
    char name[64];        /**< label written in the log and the truth. */
    char source[512];     /**< last file loaded ("" if none), for the log header. */
    uint64_t seed;
    hs_mode_t mode;
    double rate_hz;       /**< sampling rate */
    double duration_s;    /**< samples at t = 0, 1/rate_hz, ... while t < duration_s */
    char epoch[40];       /**< UTC of t = 0, ISO 8601 */
    double epoch_unix_s;  /**< the same, parsed */
    int igrf_degree;      /**< 1..13 */
    /* orbit */
    double alt_km;        /**< semi-major axis minus the equatorial radius (6378.137 km) */
    double ecc;
    double inc_deg, raan_deg, argp_deg, ma0_deg;
    int j2;               /**< 1: J2 secular drift of node, perigee, mean anomaly */
    /* attitude */
    double inertia[6];    /**< J11 J22 J33 J12 J13 J23, kg m^2 */
    double q0[4];         /**< initial quaternion body -> inertial, scalar first (slow mode: body -> orbital frame) */
    double rate0_deg_s[3]; /**< initial body rate (not in slow mode) */
    double att_step_s;    /**< largest RK4 step; each sample interval is cut in equal sub-steps */
    double mtq_max_Am2[3]; /**< dipole at duty 1 per coil (body axes) */
    double bdot_gain;     /**< duty per (nT/s) of measured field rate */
    double bdot_comp;     /**< fraction of the true K u the B-dot controller removes from its measurement */
    double pwm_interval_s;
    double pwm_amplitude; /**< duties uniform in [-a, a] */
    double slow_factor;   /**< slow mode rate / orbit mean motion */
    double slow_axis[3];  /**< slow mode rotation axis (body, normalised) */
    /* sensor */
    double bias_nT[3];    /**< bias at t = 0 */
    double D[6];          /**< D11 D22 D33 D12 D13 D23 */
    double K_nT[3][3];    /**< nT per unit duty, row = sensor axis, column = coil */
    double misalign_deg[3]; /**< M = Rz(z) Ry(y) Rx(x), body -> sensor */
    int lag;              /**< 0 or 1 */
    double noise_nT[3];   /**< one sigma per axis */
    double lsb_nT;        /**< quantisation step, 0 = off */
    double range_nT;      /**< saturation: |B_i| clipped at range (its largest whole LSB if lsb > 0); 0 = off */
    double outlier_rate;  /**< probability per sample */
    double outlier_nT;    /**< outlier magnitude (random direction, added to the reading) */
    double missing_rate;  /**< probability per sample */
    int n_bias_steps;
    double bias_step[HS_MAX_BIAS_STEPS][4]; /**< t_s, dbx, dby, dbz (nT), sorted by time at run */
    double drift_t0_s;    /**< bias drift starts at this time */
    double drift_nT_h[3]; /**< bias drift rate after drift_t0_s, nT per hour */
    /* adaptive-filter test terms (all off by default) */
    double noise_nominal_nT[3]; /**< noise a filter is told (truth only; 0 0 0 = not given) */
    double duty_mask[3];  /**< 0: that coil never moves (duty 0 in every mode); 1: normal */
    double D_drift_h[6];  /**< D changes linearly by this per hour from t = 0 */
    double D_wave[7];     /**< period (s), then 6 amplitudes: D += a sin(2 pi t / period) */
    double spike_rate;    /**< probability per sample */
    double spike_size_nT[2]; /**< spike size uniform in [min, max], random sign */
    hs_spike_axis_t spike_axis;
    /* temperature and auxiliary inputs (off by default) */
    hs_temp_profile_t temp_profile;
    double temp_mean_C;   /**< T_sun = mean + amplitude, T_eclipse = mean - amplitude (targets) */
    double temp_amplitude_C;
    double temp_tau_s;    /**< first-order thermal time constant */
    double temp_noise_C;  /**< telemetry noise, one sigma */
    double temp_lsb_C;    /**< telemetry resolution, 0 = off */
    double temp_ref_C;    /**< T0 of the coefficients */
    double bias_temp_nT_C[3]; /**< c_b: b += c_b (T - T0) */
    double D_temp_C[3];   /**< c_D: diagonal of D += c_D (T - T0) */
    int temp_column;      /**< 1: the log has the temp column (default); 0: left out (the sensor still sees T) */
    int n_aux;            /**< 0, 1 or 2 channels logged and applied */
    hs_aux_t aux[HS_MAX_AUX];
    /* attitude output (off by default) */
    hs_att_frame_t att_frame;
    double att_sigma_deg[3]; /**< true one-sigma attitude error per body axis */
    double att_sigma_max_deg; /**< > 0: isotropic sigma swings between att_sigma_deg[0] and this once per orbit */
    double att_sigma_factor; /**< the att_sigma_deg column is factor x the true sigma */
    double att_outage_s[3];  /**< period, duration, start of the first outage (period 0 = none) */
} hs_scenario_t;

/** One sample as streamed by hs_scenario_run: the logged fields and the truth extras. */
typedef struct hs_sample {
    uint64_t index;
    double t_s;
    double unix_s;
    char utc[32];          /**< ISO 8601, milliseconds, Z */
    double b_nT[3];        /**< raw reading (NaN when missing) */
    double duty[3];        /**< duty commanded at this sample */
    double u_eff[3];       /**< duty that acted on this reading (lag) */
    double href_nT;        /**< |H| */
    double lat_deg, lon_deg, alt_km; /**< geodetic WGS84 */
    /* truth extras */
    double h_ecef_nT[3];   /**< IGRF field, ECEF */
    double h_inertial_nT[3];
    double h_body_nT[3];   /**< A H */
    double h_sensor_nT[3]; /**< M A H: the true field in the sensor frame */
    double bias_nT[3];     /**< bias at this sample */
    double eps_nT[3];      /**< noise drawn */
    double floor_nT;       /**< |(I+D) B_raw - b - K u_eff| - |H| (what a perfect calibration leaves; NaN if missing) */
    double floor_eps_nT;   /**< |M A H + eps| - |H| */
    double q[4];           /**< attitude body -> inertial */
    double w_body_rad_s[3];
    double r_inertial_km[3];
    double r_ecef_km[3];
    int missing, outlier, saturated; /**< flags: no reading, outlier added, an axis clipped */
    /* extensions (zero/NaN when the term is off) */
    int spike;             /**< a spike was added (and the reading is not missing) */
    double spike_nT[3];    /**< the spike vector added to the reading */
    double D[6];           /**< D at this sample (D11 D22 D33 D12 D13 D23) */
    int sunlit;            /**< 1 in sunlight, 0 in the Earth's cylindrical shadow */
    double sun_inertial[3]; /**< unit vector to the Sun */
    double temp_C;         /**< true sensor temperature (NaN without a profile) */
    double temp_log_C;     /**< the logged telemetry (noise, quantisation) */
    double aux_A[HS_MAX_AUX];     /**< true auxiliary currents */
    double aux_log_A[HS_MAX_AUX]; /**< the logged values */
    double q_ref_body[4];  /**< true attitude, body from the reference frame (v_body = R(q) v_ref), w >= 0 */
    double q_log[4];       /**< logged attitude (error included; NaN during an outage) */
    double att_err_rad[3]; /**< error rotation drawn: R(q_log) = R(att_err) R(q_ref_body) */
    double att_sigma_deg[3]; /**< true sigma of this sample per body axis */
    int att_valid;         /**< attitude logged (not in an outage) */
    double h_ref_nT[3];    /**< reference field vector in the frame of att_frame */
} hs_sample_t;

/** Summary of a run. */
typedef struct hs_truth {
    uint64_t samples;
    uint64_t valid;        /**< neither missing, outlier nor saturated */
    uint64_t missing, outliers, saturated;
    double noise_floor_nT;     /**< RMS of floor_nT over the valid samples */
    double noise_floor_eps_nT; /**< RMS of floor_eps_nT over the valid samples */
    double bias_final_nT[3];   /**< bias at the last sample */
    double href_min_nT, href_max_nT;
    double rate_final_deg_s;   /**< |w| at the last sample */
    double orbit_period_s;     /**< two-body period 2 pi sqrt(a^3 / mu) */
    uint64_t spikes;           /**< samples with a spike (not missing) */
    uint64_t sunlit;           /**< samples in sunlight */
    uint64_t att_samples;      /**< samples with a logged attitude */
    double att_err_rms_deg;    /**< RMS of |att_err| over them */
    double temp_min_C, temp_max_C, temp_mean_C; /**< of the true temperature */
    double D_final[6];         /**< D at the last sample */
} hs_truth_t;

/** Callback for each sample; a non-zero return stops the run (hs_scenario_run then returns 1). */
typedef int (*hs_sample_cb)(const hs_sample_t *sample, void *ctx);

/** Defaults of every key (the values printed by hs_scenario_print_keys). */
void hs_scenario_defaults(hs_scenario_t *sc);

/** Read a scenario file (key = value, # comments) over the current values.
 *  Unknown keys, bad values and duplicate keys are errors naming file:line. */
int hs_scenario_load_file(const char *path, hs_scenario_t *sc, char *err, size_t errlen);

/** Set one key from its text value (same syntax as in a file; vectors are
 *  numbers separated by spaces or commas). "bias_step" appends a step;
 *  "bias_step = none" clears them. */
int hs_scenario_set(hs_scenario_t *sc, const char *key, const char *value, char *err, size_t errlen);

/** Set from "key=value" (the --set option). */
int hs_scenario_set_assign(hs_scenario_t *sc, const char *assignment, char *err, size_t errlen);

/** Check the whole scenario for consistency (ranges, positive inertia, ...). */
int hs_scenario_validate(const hs_scenario_t *sc, char *err, size_t errlen);

/** Run the scenario, calling cb (may be NULL) for each sample; truth_out may be NULL.
 *  Returns 0 when complete, 1 if the callback stopped it, -1 on error. */
int hs_scenario_run(const hs_scenario_t *sc, hs_sample_cb cb, void *ctx, hs_truth_t *truth_out,
                    char *err, size_t errlen);

/** Run and write the log CSV and the truth JSON (either path may be NULL). */
int hs_scenario_write(const hs_scenario_t *sc, const char *log_path, const char *truth_path,
                      hs_truth_t *truth_out, char *err, size_t errlen);

/** Write the truth JSON of a completed run; spike_index lists the n_spike
 *  sample indices with a spike (may be NULL when n_spike is 0;
 *  hs_scenario_write collects them). */
int hs_scenario_write_truth_json(const hs_scenario_t *sc, const hs_truth_t *truth,
                                 const uint64_t *spike_index, size_t n_spike, FILE *out);

/** Misalignment rotation M (body -> sensor) of the scenario. */
void hs_scenario_misalignment(const hs_scenario_t *sc, double m_out[3][3]);

/** Print every key with its units, default and meaning. */
void hs_scenario_print_keys(FILE *out);

/** The command `host_sim generate` (also declared in host_sim/commands.h):
 *  argv[0] is "generate"; returns the process exit status (0, 1 error, 2 usage). */
int hs_cmd_generate(int argc, char **argv);

/** Name of a mode ("tumble", "bdot", "slow", "pwm"). */
const char *hs_mode_name(hs_mode_t mode);
/** Names of the other enumerations, as in the scenario file. */
const char *hs_spike_axis_name(hs_spike_axis_t axis);
const char *hs_temp_profile_name(hs_temp_profile_t profile);
const char *hs_att_frame_name(hs_att_frame_t frame);

#ifdef __cplusplus
}
#endif

#endif
