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
 *     B_raw = (I3 + D)^-1 (M A H + b(t) + K u_eff + eps)
 *
 * then outliers are added, and the result is quantised (LSB) and saturated
 * (range). M is the misalignment rotation (body -> sensor), A the attitude
 * (inertial -> body), H the IGRF field (inertial), b(t) the bias with its
 * steps and drift, K the torquer coupling (row = sensor axis, column = coil,
 * nT per unit duty), u_eff the duty of this sample (lag 0) or of the
 * previous one (lag 1), eps white Gaussian noise per axis.
 *
 * Everything is deterministic for a given seed (own xoshiro256** PRNG;
 * independent streams for noise, duties and faults).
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
#define HS_MAX_BIAS_STEPS 8

/** Attitude/torquer mode. */
typedef enum hs_mode {
    HS_MODE_TUMBLE = 0, /**< free tumbling from rate0, torquers off (duties 0). */
    HS_MODE_BDOT = 1,   /**< B-dot from rate0: u = sat(-bdot_gain dB/dt) from the measured field. */
    HS_MODE_SLOW = 2,   /**< starts in the orbital frame (turned by q0), rotating at slow_factor x mean motion about slow_axis; torquers off. */
    HS_MODE_PWM = 3     /**< random duties, piecewise constant over pwm_interval, from rate0. */
} hs_mode_t;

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

/** Write the truth JSON of a completed run. */
int hs_scenario_write_truth_json(const hs_scenario_t *sc, const hs_truth_t *truth, FILE *out);

/** Misalignment rotation M (body -> sensor) of the scenario. */
void hs_scenario_misalignment(const hs_scenario_t *sc, double m_out[3][3]);

/** Print every key with its units, default and meaning. */
void hs_scenario_print_keys(FILE *out);

/** The command `host_sim generate` (also declared in host_sim/commands.h):
 *  argv[0] is "generate"; returns the process exit status (0, 1 error, 2 usage). */
int hs_cmd_generate(int argc, char **argv);

/** Name of a mode ("tumble", "bdot", "slow", "pwm"). */
const char *hs_mode_name(hs_mode_t mode);

#ifdef __cplusplus
}
#endif

#endif
