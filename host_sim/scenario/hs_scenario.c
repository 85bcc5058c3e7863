/* SPDX-License-Identifier: Apache-2.0 */
/* Scenario parameters: defaults, the key table, file and key=value parsing. */
#include "hs_scenario.h"

#include <ctype.h>
#include <errno.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "hs_orbit.h"
#include "hs_time.h"
#include "hs_rigid.h"
#include "hs_scn_util.h"
#include "hs_text.h"
#include "hs_vec.h"

#define HS_LINE_MAX 1024
#define HS_MAX_SAMPLES 100000000.0
#define HS_PERIGEE_MIN_KM 100.0

typedef enum {
    K_NUM,   /* n doubles */
    K_INT,   /* one int */
    K_SEED,  /* uint64 */
    K_STR,   /* text into a char array of size n */
    K_MODE,
    K_EPOCH,
    K_STEP,  /* bias_step: appends t dbx dby dbz */
    K_DRIFT, /* bias_drift: t0 rx ry rz */
    K_NUM13, /* 1 number (copied to all 3) or 3 numbers */
    K_OUTAGE, /* period duration [start] */
    K_SPIKE_AXIS,
    K_TEMP_PROFILE,
    K_ATT_FRAME
} hs_kind_t;

typedef struct {
    const char *name;
    hs_kind_t kind;
    int n;
    size_t offset;
    double min, max; /* per element, inclusive (K_NUM, K_INT) */
    const char *units;
    const char *help;
} hs_key_t;

#define OFF(f) offsetof(hs_scenario_t, f)
#define BIG 1e300

static const hs_key_t keys[] = {
    {"name", K_STR, 64, OFF(name), 0, 0, "-", "label of the scenario (log header, truth)"},
    {"seed", K_SEED, 1, OFF(seed), 0, 0, "-", "PRNG seed (the --seed option overrides it)"},
    {"mode", K_MODE, 1, OFF(mode), 0, 0, "-", "tumble | bdot | slow | pwm"},
    {"rate_hz", K_NUM, 1, OFF(rate_hz), 1e-6, 1e4, "Hz", "sampling rate"},
    {"duration", K_NUM, 1, OFF(duration_s), 1e-6, 1e9, "s", "samples at t = k / rate_hz while t < duration"},
    {"epoch", K_EPOCH, 1, OFF(epoch), 0, 0, "UTC", "time of t = 0, YYYY-MM-DDThh:mm:ss[.fff]Z"},
    {"igrf_degree", K_INT, 1, OFF(igrf_degree), 1, 13, "-", "IGRF degree evaluated"},
    {"alt", K_NUM, 1, OFF(alt_km), 100.0, 100000.0, "km", "semi-major axis minus 6378.137 km (the altitude of a circular orbit)"},
    {"ecc", K_NUM, 1, OFF(ecc), 0.0, 0.9, "-", "eccentricity"},
    {"inc", K_NUM, 1, OFF(inc_deg), 0.0, 180.0, "deg", "inclination"},
    {"raan", K_NUM, 1, OFF(raan_deg), -360.0, 360.0, "deg", "right ascension of the ascending node at epoch"},
    {"argp", K_NUM, 1, OFF(argp_deg), -360.0, 360.0, "deg", "argument of perigee at epoch"},
    {"ma0", K_NUM, 1, OFF(ma0_deg), -360.0, 360.0, "deg", "mean anomaly at epoch"},
    {"j2", K_INT, 1, OFF(j2), 0, 1, "0|1", "J2 secular drift of node, perigee and mean anomaly"},
    {"inertia", K_NUM, 6, OFF(inertia), -BIG, BIG, "kg m^2", "J11 J22 J33 J12 J13 J23 (matrix entries, positive definite)"},
    {"q0", K_NUM, 4, OFF(q0), -BIG, BIG, "-", "initial attitude quaternion body -> inertial, w x y z (normalised); slow mode: offset from the orbital frame"},
    {"rate0", K_NUM, 3, OFF(rate0_deg_s), -360.0, 360.0, "deg/s", "initial body rate (tumble, bdot, pwm)"},
    {"att_step", K_NUM, 1, OFF(att_step_s), 1e-6, 100.0, "s", "largest RK4 step (sub-steps between samples)"},
    {"mtq_max", K_NUM, 3, OFF(mtq_max_Am2), 0.0, 100.0, "A m^2", "torquer dipole at duty 1, per body axis"},
    {"bdot_gain", K_NUM, 1, OFF(bdot_gain), 0.0, BIG, "1/(nT/s)", "B-dot: duty = sat(-gain * dB/dt) of the measured field"},
    {"bdot_comp", K_NUM, 1, OFF(bdot_comp), 0.0, 1.0, "-", "B-dot: fraction of the true K u removed from the measured field before differencing"},
    {"pwm_interval", K_NUM, 1, OFF(pwm_interval_s), 1e-6, 1e9, "s", "pwm: duties change every interval"},
    {"pwm_amplitude", K_NUM, 1, OFF(pwm_amplitude), 0.0, 1.0, "-", "pwm: duties uniform in [-a, a]"},
    {"slow_factor", K_NUM, 1, OFF(slow_factor), 0.0, 1000.0, "-", "slow: body rate = factor * orbit rate (dM/dt + dargp/dt, J2 included)"},
    {"slow_axis", K_NUM, 3, OFF(slow_axis), -BIG, BIG, "-", "slow: rotation axis in the body frame (normalised); 0 -1 0 with factor 1 keeps the body in the orbital frame (x ~ velocity, y = -orbit normal, z = nadir)"},
    {"bias", K_NUM, 3, OFF(bias_nT), -1e6, 1e6, "nT", "sensor bias b at t = 0"},
    {"D", K_NUM, 6, OFF(D), -0.5, 0.5, "-", "D11 D22 D33 D12 D13 D23 (symmetric scale/non-orthogonality)"},
    {"K", K_NUM, 9, OFF(K_nT), -1e6, 1e6, "nT/duty", "torquer coupling row by row K11 K12 K13 K21 ... K33 (row = sensor axis, column = coil)"},
    {"misalign", K_NUM, 3, OFF(misalign_deg), -30.0, 30.0, "deg", "sensor misalignment M = Rz(z) Ry(y) Rx(x), body -> sensor"},
    {"lag", K_INT, 1, OFF(lag), 0, 1, "0|1", "reading sees the duty of this sample (0) or of the previous one (1)"},
    {"noise", K_NUM, 3, OFF(noise_nT), 0.0, 1e5, "nT", "white noise, one sigma per axis"},
    {"lsb", K_NUM, 1, OFF(lsb_nT), 0.0, 1e5, "nT", "quantisation step (0 = off)"},
    {"range", K_NUM, 1, OFF(range_nT), 0.0, 1e7, "nT", "saturation: each axis clipped at +/-range (at its largest whole LSB when lsb > 0; 0 = off)"},
    {"outlier_rate", K_NUM, 1, OFF(outlier_rate), 0.0, 1.0, "1/sample", "probability of an outlier"},
    {"outlier_size", K_NUM, 1, OFF(outlier_nT), 0.0, 1e7, "nT", "outlier magnitude (random direction, added to the reading)"},
    {"missing_rate", K_NUM, 1, OFF(missing_rate), 0.0, 1.0, "1/sample", "probability of a missing reading"},
    {"bias_step", K_STEP, 4, 0, 0, 0, "s, nT", "T DBX DBY DBZ: the bias jumps by DB at time T (repeatable, up to 256; 'none' clears)"},
    {"bias_drift", K_DRIFT, 4, 0, 0, 0, "s, nT/h", "T0 RX RY RZ: the bias drifts at R from time T0 on"},
    {"noise_nominal", K_NUM, 3, OFF(noise_nominal_nT), 0.0, 1e5, "nT", "noise a filter is told, written to the truth only (0 0 0: not given); the data use 'noise'"},
    {"duty_mask", K_NUM, 3, OFF(duty_mask), 0.0, 1.0, "0|1", "per coil: 0 = the coil never moves (duty 0 in every mode)"},
    {"D_drift", K_NUM, 6, OFF(D_drift_h), -1.0, 1.0, "1/h", "D11 D22 D33 D12 D13 D23 change linearly at this rate from t = 0"},
    {"D_wave", K_NUM, 7, OFF(D_wave), -1e9, 1e9, "s, -", "P A11 A22 A33 A12 A13 A23: D += A sin(2 pi t / P)"},
    {"spike_rate", K_NUM, 1, OFF(spike_rate), 0.0, 1.0, "1/sample", "probability of a spike"},
    {"spike_size", K_NUM, 2, OFF(spike_size_nT), 0.0, 1e7, "nT", "MIN MAX: spike size uniform in [MIN, MAX], random sign"},
    {"spike_axis", K_SPIKE_AXIS, 1, OFF(spike_axis), 0, 0, "-", "x | y | z (one sensor axis) | random (an axis drawn per spike) | perp (perpendicular to the true field)"},
    {"temp_profile", K_TEMP_PROFILE, 1, OFF(temp_profile), 0, 0, "-", "none | orbit (hot in sunlight, cold in eclipse, first-order lag); orbit writes the 'temp' column"},
    {"temp_mean", K_NUM, 1, OFF(temp_mean_C), -150.0, 150.0, "C", "orbit: targets mean +/- amplitude in sunlight/eclipse"},
    {"temp_amplitude", K_NUM, 1, OFF(temp_amplitude_C), 0.0, 150.0, "C", "orbit: half the difference of the sunlight and eclipse targets (0: constant temperature)"},
    {"temp_tau", K_NUM, 1, OFF(temp_tau_s), 1.0, 1e7, "s", "orbit: thermal time constant"},
    {"temp_noise", K_NUM, 1, OFF(temp_noise_C), 0.0, 100.0, "C", "telemetry noise, one sigma (the model uses the true temperature)"},
    {"temp_lsb", K_NUM, 1, OFF(temp_lsb_C), 0.0, 100.0, "C", "telemetry resolution (0 = off)"},
    {"temp_ref", K_NUM, 1, OFF(temp_ref_C), -150.0, 150.0, "C", "reference temperature T0 of the coefficients"},
    {"bias_temp", K_NUM, 3, OFF(bias_temp_nT_C), -1e5, 1e5, "nT/C", "c_b: b += c_b (T - T0)"},
    {"D_temp", K_NUM, 3, OFF(D_temp_C), -0.1, 0.1, "1/C", "c_D: D11 D22 D33 += c_D (T - T0)"},
    {"temp_column", K_INT, 1, OFF(temp_column), 0, 1, "0|1", "1: write the 'temp' column; 0: leave it out (the sensor still follows the temperature: a log without its temperature telemetry)"},
    {"aux_channels", K_INT, 1, OFF(n_aux), 0, HS_MAX_AUX, "-", "number of auxiliary channels (columns aux1, aux2)"},
    {"aux1_sun", K_NUM, 1, OFF(aux[0].sun_A), -1e3, 1e3, "A", "aux1 level in sunlight (times the panel factor)"},
    {"aux1_eclipse", K_NUM, 1, OFF(aux[0].eclipse_A), -1e3, 1e3, "A", "aux1 level in eclipse"},
    {"aux1_panel", K_NUM, 3, OFF(aux[0].panel), -1e3, 1e3, "-", "aux1 panel normal (body): sunlit level times max(0, cos(normal, Sun)); 0 0 0 = none"},
    {"aux1_noise", K_NUM, 1, OFF(aux[0].noise_A), 0.0, 1e3, "A", "aux1 white fluctuation, one sigma (acts on the field)"},
    {"aux1_lsb", K_NUM, 1, OFF(aux[0].lsb_A), 0.0, 1e3, "A", "aux1 telemetry resolution (0 = off)"},
    {"aux1_G", K_NUM, 3, OFF(aux[0].G_nT_A), -1e6, 1e6, "nT/A", "aux1 coupling: b += G a (sensor axes)"},
    {"aux2_sun", K_NUM, 1, OFF(aux[1].sun_A), -1e3, 1e3, "A", "aux2 level in sunlight (times the panel factor)"},
    {"aux2_eclipse", K_NUM, 1, OFF(aux[1].eclipse_A), -1e3, 1e3, "A", "aux2 level in eclipse"},
    {"aux2_panel", K_NUM, 3, OFF(aux[1].panel), -1e3, 1e3, "-", "aux2 panel normal (body); 0 0 0 = none"},
    {"aux2_noise", K_NUM, 1, OFF(aux[1].noise_A), 0.0, 1e3, "A", "aux2 white fluctuation, one sigma"},
    {"aux2_lsb", K_NUM, 1, OFF(aux[1].lsb_A), 0.0, 1e3, "A", "aux2 telemetry resolution (0 = off)"},
    {"aux2_G", K_NUM, 3, OFF(aux[1].G_nT_A), -1e6, 1e6, "nT/A", "aux2 coupling: b += G a"},
    {"att_frame", K_ATT_FRAME, 1, OFF(att_frame), 0, 0, "-", "none | j2000 | eci | ecef: write the attitude (qw,qx,qy,qz body from this frame, att_sigma_deg) and the field hx,hy,hz in it (j2000: magcal_igrf_eci's frame; eci: the equator of date)"},
    {"att_error", K_NUM13, 3, OFF(att_sigma_deg), 0.0, 30.0, "deg", "true one-sigma attitude error, isotropic (1 number) or per body axis (3)"},
    {"att_error_max", K_NUM, 1, OFF(att_sigma_max_deg), 0.0, 30.0, "deg", "> 0: the isotropic sigma swings between att_error and this once per orbit"},
    {"att_sigma_factor", K_NUM, 1, OFF(att_sigma_factor), 1e-6, 1e6, "-", "the logged att_sigma_deg is this times the true sigma (< 1: understated)"},
    {"att_outage", K_OUTAGE, 3, OFF(att_outage_s), 0, 0, "s", "PERIOD DURATION [START]: no attitude in [START + j PERIOD, + DURATION) (0 0: none)"},
};

#define N_KEYS (sizeof keys / sizeof keys[0])

const char *hs_mode_name(hs_mode_t mode)
{
    switch (mode) {
    case HS_MODE_TUMBLE: return "tumble";
    case HS_MODE_BDOT: return "bdot";
    case HS_MODE_SLOW: return "slow";
    case HS_MODE_PWM: return "pwm";
    }
    return "?";
}

static const char *const spike_axis_names[] = {"x", "y", "z", "random", "perp"};
static const char *const temp_profile_names[] = {"none", "orbit"};
static const char *const att_frame_names[] = {"none", "eci", "ecef", "j2000"};

#define N_NAMES(a) ((int)(sizeof(a) / sizeof((a)[0])))

const char *hs_spike_axis_name(hs_spike_axis_t axis)
{
    return ((int)axis >= 0 && (int)axis < N_NAMES(spike_axis_names)) ? spike_axis_names[axis] : "?";
}

const char *hs_temp_profile_name(hs_temp_profile_t profile)
{
    return ((int)profile >= 0 && (int)profile < N_NAMES(temp_profile_names)) ? temp_profile_names[profile] : "?";
}

const char *hs_att_frame_name(hs_att_frame_t frame)
{
    return ((int)frame >= 0 && (int)frame < N_NAMES(att_frame_names)) ? att_frame_names[frame] : "?";
}

/* Index of value in names, or -1; the error lists the choices. */
static int parse_choice(const char *key, const char *value, const char *const *names, int n,
                        char *err, size_t errlen)
{
    for (int i = 0; i < n; ++i) {
        if (strcmp(value, names[i]) == 0) {
            return i;
        }
    }
    char list[128] = "";
    for (int i = 0; i < n; ++i) {
        const size_t len = strlen(list);
        snprintf(list + len, sizeof list - len, "%s%s", i ? ", " : "", names[i]);
    }
    hs_set_err(err, errlen, "key '%s': '%s' is not one of %s", key, value, list);
    return -1;
}

void hs_scenario_defaults(hs_scenario_t *sc)
{
    memset(sc, 0, sizeof *sc);
    snprintf(sc->name, sizeof sc->name, "%s", "default");
    sc->seed = 1;
    sc->mode = HS_MODE_TUMBLE;
    sc->rate_hz = 1.0;
    sc->duration_s = 11400.0;
    snprintf(sc->epoch, sizeof sc->epoch, "%s", "2025-01-01T00:00:00Z");
    (void)hs_parse_utc(sc->epoch, &sc->epoch_unix_s);
    sc->igrf_degree = 13;
    sc->alt_km = 500.0;
    sc->ecc = 0.0;
    sc->inc_deg = 97.4;
    sc->j2 = 1;
    /* a 3U CubeSat */
    sc->inertia[0] = 0.030;
    sc->inertia[1] = 0.032;
    sc->inertia[2] = 0.008;
    sc->q0[0] = 1.0;
    sc->rate0_deg_s[0] = 2.0;
    sc->rate0_deg_s[1] = -3.0;
    sc->rate0_deg_s[2] = 1.5;
    sc->att_step_s = 0.1;
    for (int i = 0; i < 3; ++i) {
        sc->mtq_max_Am2[i] = 0.2;
        sc->noise_nT[i] = 100.0;
    }
    sc->bdot_gain = 1e-3;
    sc->bdot_comp = 1.0;
    sc->pwm_interval_s = 10.0;
    sc->pwm_amplitude = 1.0;
    sc->slow_factor = 1.0;
    sc->slow_axis[1] = -1.0; /* with slow_factor 1: Earth pointing */
    for (int i = 0; i < 3; ++i) {
        sc->duty_mask[i] = 1.0;
    }
    /* used only when temp_profile = orbit: a board swinging ~ +/-10 C */
    sc->temp_mean_C = 20.0;
    sc->temp_amplitude_C = 10.0;
    sc->temp_tau_s = 600.0;
    sc->temp_noise_C = 0.05;
    sc->temp_lsb_C = 0.1;
    sc->temp_ref_C = 20.0;
    sc->temp_column = 1;
    sc->att_sigma_factor = 1.0;
}

static const hs_key_t *find_key(const char *name)
{
    for (size_t i = 0; i < N_KEYS; ++i) {
        if (strcmp(keys[i].name, name) == 0) {
            return &keys[i];
        }
    }
    return NULL;
}

/* Parse exactly n finite numbers separated by blanks or commas. */
static int parse_numbers(const char *text, double *out, int n, int *got)
{
    const char *p = text;
    int count = 0;
    for (;;) {
        while (*p != '\0' && (isspace((unsigned char)*p) || *p == ',')) {
            ++p;
        }
        if (*p == '\0') {
            break;
        }
        char *end = NULL;
        errno = 0;
        const double v = strtod(p, &end);
        if (end == p || errno != 0 || !isfinite(v)
            || (*end != '\0' && !isspace((unsigned char)*end) && *end != ',')) {
            *got = -1;
            return -1;
        }
        if (count < n) {
            out[count] = v;
        }
        ++count;
        p = end;
    }
    *got = count;
    return count == n ? 0 : -1;
}

/* The setters of hs_scenario_set, one per kind of key. */

static int check_range(const hs_key_t *k, const double *v, int n, char *err, size_t errlen)
{
    for (int i = 0; i < n; ++i) {
        if (v[i] < k->min || v[i] > k->max) {
            hs_set_err(err, errlen, "key '%s': %g is outside [%g, %g] %s", k->name, v[i], k->min, k->max, k->units);
            return -1;
        }
    }
    return 0;
}

/* K_NUM: exactly n numbers; K_NUM13: 1 (copied to all 3) or 3 */
static int set_numbers(const hs_key_t *k, char *base, const char *value, char *err, size_t errlen)
{
    double v[9];
    int got = 0;
    if (parse_numbers(value, v, k->n, &got) != 0) {
        if (k->kind == K_NUM13 && got == 1) {
            v[1] = v[2] = v[0];
        } else if (k->kind == K_NUM13) {
            hs_set_err(err, errlen, "key '%s' takes 1 number (isotropic) or 3 (per axis), got '%s'", k->name, value);
            return -1;
        } else if (got < 0) {
            hs_set_err(err, errlen, "key '%s': bad number in '%s'", k->name, value);
            return -1;
        } else {
            hs_set_err(err, errlen, "key '%s' takes %d number%s, got %d", k->name, k->n, k->n > 1 ? "s" : "", got);
            return -1;
        }
    }
    if (check_range(k, v, k->n, err, errlen) != 0) {
        return -1;
    }
    memcpy(base, v, (size_t)k->n * sizeof(double));
    return 0;
}

static int set_int(const hs_key_t *k, char *base, const char *value, char *err, size_t errlen)
{
    double v[1];
    int got = 0;
    if (parse_numbers(value, v, 1, &got) != 0 || v[0] != floor(v[0])) {
        hs_set_err(err, errlen, "key '%s' takes one integer, got '%s'", k->name, value);
        return -1;
    }
    if (v[0] < k->min || v[0] > k->max) {
        hs_set_err(err, errlen, "key '%s': %g is outside [%g, %g]", k->name, v[0], k->min, k->max);
        return -1;
    }
    *(int *)(void *)base = (int)v[0];
    return 0;
}

static int set_seed(hs_scenario_t *sc, const char *value, char *err, size_t errlen)
{
    char *end = NULL;
    errno = 0;
    while (isspace((unsigned char)*value)) {
        ++value;
    }
    const unsigned long long s = strtoull(value, &end, 0);
    if (end == value || errno != 0 || *end != '\0' || *value == '-') {
        hs_set_err(err, errlen, "key 'seed' takes a non-negative integer, got '%s'", value);
        return -1;
    }
    sc->seed = (uint64_t)s;
    return 0;
}

static int set_mode(hs_scenario_t *sc, const char *value, char *err, size_t errlen)
{
    for (int m = HS_MODE_TUMBLE; m <= HS_MODE_PWM; ++m) {
        if (strcmp(value, hs_mode_name((hs_mode_t)m)) == 0) {
            sc->mode = (hs_mode_t)m;
            return 0;
        }
    }
    hs_set_err(err, errlen, "key 'mode': '%s' is not tumble, bdot, slow or pwm", value);
    return -1;
}

static int set_epoch(hs_scenario_t *sc, const char *value, char *err, size_t errlen)
{
    double u = 0.0;
    if (strlen(value) >= sizeof sc->epoch || hs_parse_utc(value, &u) != 0) {
        hs_set_err(err, errlen, "key 'epoch': '%s' is not a UTC time YYYY-MM-DDThh:mm:ssZ", value);
        return -1;
    }
    snprintf(sc->epoch, sizeof sc->epoch, "%s", value);
    sc->epoch_unix_s = u;
    return 0;
}

/* bias_step appends T DBX DBY DBZ ("none" clears); bias_drift is T0 RX RY RZ */
static int set_step_or_drift(hs_scenario_t *sc, hs_kind_t kind, const char *value, char *err, size_t errlen)
{
    double v[4];
    int got = 0;
    if (kind == K_STEP && strcmp(value, "none") == 0) {
        sc->n_bias_steps = 0;
        return 0;
    }
    if (parse_numbers(value, v, 4, &got) != 0 || v[0] < 0.0) {
        if (kind == K_STEP) {
            hs_set_err(err, errlen, "key 'bias_step' takes T DBX DBY DBZ (T >= 0 s, nT), got '%s'", value);
        } else {
            hs_set_err(err, errlen, "key 'bias_drift' takes T0 RX RY RZ (T0 >= 0 s, nT/h), got '%s'", value);
        }
        return -1;
    }
    if (kind == K_DRIFT) {
        sc->drift_t0_s = v[0];
        memcpy(sc->drift_nT_h, v + 1, 3 * sizeof(double));
        return 0;
    }
    if (sc->n_bias_steps >= HS_MAX_BIAS_STEPS) {
        hs_set_err(err, errlen, "key 'bias_step': more than %d steps", HS_MAX_BIAS_STEPS);
        return -1;
    }
    memcpy(sc->bias_step[sc->n_bias_steps], v, 4 * sizeof(double));
    sc->n_bias_steps++;
    return 0;
}

/* att_outage: PERIOD DURATION [START] */
static int set_outage(const hs_key_t *k, char *base, const char *value, char *err, size_t errlen)
{
    double v[3];
    int got = 0;
    if (parse_numbers(value, v, 3, &got) != 0) {
        if (got != 2) {
            hs_set_err(err, errlen, "key '%s' takes PERIOD DURATION [START] (s), got '%s'", k->name, value);
            return -1;
        }
        v[2] = 0.0;
    }
    if (v[0] < 0.0 || v[1] < 0.0 || v[2] < 0.0 || v[1] > v[0]) {
        hs_set_err(err, errlen, "key '%s': need 0 <= DURATION <= PERIOD and START >= 0, got '%s'", k->name, value);
        return -1;
    }
    memcpy(base, v, 3 * sizeof(double));
    return 0;
}

/* the enumerations named by words: spike_axis, temp_profile, att_frame */
static int set_choice(hs_scenario_t *sc, const hs_key_t *k, const char *value, char *err, size_t errlen)
{
    int c = -1;
    switch (k->kind) {
    case K_SPIKE_AXIS:
        c = parse_choice(k->name, value, spike_axis_names, N_NAMES(spike_axis_names), err, errlen);
        if (c >= 0) {
            sc->spike_axis = (hs_spike_axis_t)c;
        }
        break;
    case K_TEMP_PROFILE:
        c = parse_choice(k->name, value, temp_profile_names, N_NAMES(temp_profile_names), err, errlen);
        if (c >= 0) {
            sc->temp_profile = (hs_temp_profile_t)c;
        }
        break;
    default:
        c = parse_choice(k->name, value, att_frame_names, N_NAMES(att_frame_names), err, errlen);
        if (c >= 0) {
            sc->att_frame = (hs_att_frame_t)c;
        }
        break;
    }
    return c >= 0 ? 0 : -1;
}

int hs_scenario_set(hs_scenario_t *sc, const char *key, const char *value, char *err, size_t errlen)
{
    const hs_key_t *k = find_key(key);
    if (k == NULL) {
        hs_set_err(err, errlen, "unknown key '%s' (host_sim generate --help lists them)", key);
        return -1;
    }
    char *base = (char *)sc + k->offset;
    switch (k->kind) {
    case K_NUM:
    case K_NUM13:
        return set_numbers(k, base, value, err, errlen);
    case K_INT:
        return set_int(k, base, value, err, errlen);
    case K_SEED:
        return set_seed(sc, value, err, errlen);
    case K_STR:
        if (strlen(value) >= (size_t)k->n) {
            hs_set_err(err, errlen, "key '%s': value longer than %d characters", key, k->n - 1);
            return -1;
        }
        snprintf(base, (size_t)k->n, "%s", value);
        return 0;
    case K_MODE:
        return set_mode(sc, value, err, errlen);
    case K_EPOCH:
        return set_epoch(sc, value, err, errlen);
    case K_STEP:
    case K_DRIFT:
        return set_step_or_drift(sc, k->kind, value, err, errlen);
    case K_OUTAGE:
        return set_outage(k, base, value, err, errlen);
    case K_SPIKE_AXIS:
    case K_TEMP_PROFILE:
    case K_ATT_FRAME:
        return set_choice(sc, k, value, err, errlen);
    }
    hs_set_err(err, errlen, "key '%s': internal error", key);
    return -1;
}

static char *trim(char *s)
{
    while (isspace((unsigned char)*s)) {
        ++s;
    }
    size_t n = strlen(s);
    while (n > 0 && isspace((unsigned char)s[n - 1])) {
        s[--n] = '\0';
    }
    return s;
}

int hs_scenario_set_assign(hs_scenario_t *sc, const char *assignment, char *err, size_t errlen)
{
    char buf[HS_LINE_MAX];
    if (strlen(assignment) >= sizeof buf) {
        hs_set_err(err, errlen, "'%.40s...': too long", assignment);
        return -1;
    }
    snprintf(buf, sizeof buf, "%s", assignment);
    char *eq = strchr(buf, '=');
    if (eq == NULL) {
        hs_set_err(err, errlen, "'%s' is not key=value", assignment);
        return -1;
    }
    *eq = '\0';
    return hs_scenario_set(sc, trim(buf), trim(eq + 1), err, errlen);
}

int hs_scenario_load_file(const char *path, hs_scenario_t *sc, char *err, size_t errlen)
{
    FILE *f = fopen(path, "r");
    if (f == NULL) {
        hs_set_err(err, errlen, "%s: cannot open: %s", path, strerror(errno));
        return -1;
    }
    char line[HS_LINE_MAX];
    char msg[512];
    int seen[N_KEYS];
    memset(seen, 0, sizeof seen);
    int lineno = 0;
    int status = 0;
    while (fgets(line, sizeof line, f) != NULL) {
        ++lineno;
        if (strchr(line, '\n') == NULL && !feof(f)) {
            hs_set_err(err, errlen, "%s:%d: line longer than %d characters", path, lineno, HS_LINE_MAX - 2);
            status = -1;
            break;
        }
        char *hash = strchr(line, '#');
        if (hash != NULL) {
            *hash = '\0';
        }
        char *s = trim(line);
        if (*s == '\0') {
            continue;
        }
        char *eq = strchr(s, '=');
        if (eq == NULL) {
            hs_set_err(err, errlen, "%s:%d: expected 'key = value', got '%s'", path, lineno, s);
            status = -1;
            break;
        }
        *eq = '\0';
        char *key = trim(s);
        char *value = trim(eq + 1);
        const hs_key_t *k = find_key(key);
        if (k != NULL && k->kind != K_STEP) {
            const size_t idx = (size_t)(k - keys);
            if (seen[idx] != 0) {
                hs_set_err(err, errlen, "%s:%d: key '%s' already set on line %d", path, lineno, key, seen[idx]);
                status = -1;
                break;
            }
            seen[idx] = lineno;
        }
        if (hs_scenario_set(sc, key, value, msg, sizeof msg) != 0) {
            hs_set_err(err, errlen, "%s:%d: %s", path, lineno, msg);
            status = -1;
            break;
        }
    }
    if (status == 0 && ferror(f)) {
        hs_set_err(err, errlen, "%s: read error", path);
        status = -1;
    }
    fclose(f);
    if (status == 0) {
        snprintf(sc->source, sizeof sc->source, "%s", path);
    }
    return status;
}

void hs_scenario_misalignment(const hs_scenario_t *sc, double m_out[3][3])
{
    /* M = Rz(z) Ry(y) Rx(x), each an active rotation by the angle */
    const double ax = sc->misalign_deg[0] * HS_DEG, ay = sc->misalign_deg[1] * HS_DEG,
                 az = sc->misalign_deg[2] * HS_DEG;
    const double rx[3][3] = {{1, 0, 0}, {0, cos(ax), -sin(ax)}, {0, sin(ax), cos(ax)}};
    const double ry[3][3] = {{cos(ay), 0, sin(ay)}, {0, 1, 0}, {-sin(ay), 0, cos(ay)}};
    const double rz[3][3] = {{cos(az), -sin(az), 0}, {sin(az), cos(az), 0}, {0, 0, 1}};
    double t[3][3];
    hs_mat3_mul(ry, rx, t);
    hs_mat3_mul(rz, t, m_out);
}

int hs_scn_ipd(const double d6[6], double ipd[3][3])
{
    /* I + D positive definite (Sylvester): the model is then invertible */
    hs_sym3_from6(d6, ipd);
    for (int i = 0; i < 3; ++i) {
        ipd[i][i] += 1.0;
    }
    const double m2 = ipd[0][0] * ipd[1][1] - ipd[0][1] * ipd[1][0];
    const double m3 = ipd[0][0] * (ipd[1][1] * ipd[2][2] - ipd[1][2] * ipd[2][1])
                      - ipd[0][1] * (ipd[1][0] * ipd[2][2] - ipd[1][2] * ipd[2][0])
                      + ipd[0][2] * (ipd[1][0] * ipd[2][1] - ipd[1][1] * ipd[2][0]);
    return ipd[0][0] > 0.0 && m2 > 0.0 && m3 > 0.0;
}

int hs_scn_any_nonzero(const double *v, int n)
{
    for (int i = 0; i < n; ++i) {
        if (v[i] != 0.0) {
            return 1;
        }
    }
    return 0;
}

static int cmp_step(const void *a, const void *b)
{
    const double ta = ((const double *)a)[0], tb = ((const double *)b)[0];
    return (ta > tb) - (ta < tb);
}

void hs_scn_sorted_steps(const hs_scenario_t *sc, double steps[][4])
{
    memcpy(steps, sc->bias_step, sizeof sc->bias_step);
    qsort(steps, (size_t)sc->n_bias_steps, sizeof steps[0], cmp_step);
}

int hs_scn_D_time_varies(const hs_scenario_t *sc)
{
    return hs_scn_any_nonzero(sc->D_drift_h, 6) || hs_scn_any_nonzero(sc->D_wave + 1, 6);
}

int hs_scn_att_aniso(const hs_scenario_t *sc)
{
    return sc->att_sigma_deg[1] != sc->att_sigma_deg[0] || sc->att_sigma_deg[2] != sc->att_sigma_deg[0];
}

static int aux_used(const hs_aux_t *a)
{
    return a->sun_A != 0.0 || a->eclipse_A != 0.0 || a->noise_A != 0.0 || a->lsb_A != 0.0
           || hs_scn_any_nonzero(a->panel, 3) || hs_scn_any_nonzero(a->G_nT_A, 3);
}

/* The keys of the adaptive, temperature and attitude terms: each needs the
 * switch that makes it act, so that a forgotten switch is an error rather
 * than a silently ignored key. */
static int validate_extensions(const hs_scenario_t *sc, char *err, size_t errlen)
{
    for (int i = 0; i < 3; ++i) {
        if (sc->duty_mask[i] != 0.0 && sc->duty_mask[i] != 1.0) {
            hs_set_err(err, errlen, "duty_mask: each entry must be 0 or 1");
            return -1;
        }
    }
    if (hs_scn_any_nonzero(sc->D_wave + 1, 6) && !(sc->D_wave[0] > 0.0)) {
        hs_set_err(err, errlen, "D_wave: the period must be positive");
        return -1;
    }
    if (sc->spike_size_nT[0] > sc->spike_size_nT[1]) {
        hs_set_err(err, errlen, "spike_size: MIN must not exceed MAX");
        return -1;
    }
    if (sc->spike_rate > 0.0 && !(sc->spike_size_nT[1] > 0.0)) {
        hs_set_err(err, errlen, "spike_rate > 0 needs spike_size");
        return -1;
    }
    if (sc->temp_profile == HS_TEMP_NONE
        && (hs_scn_any_nonzero(sc->bias_temp_nT_C, 3) || hs_scn_any_nonzero(sc->D_temp_C, 3))) {
        hs_set_err(err, errlen, "bias_temp and D_temp need temp_profile = orbit");
        return -1;
    }
    for (int j = sc->n_aux; j < HS_MAX_AUX; ++j) {
        if (aux_used(&sc->aux[j])) {
            hs_set_err(err, errlen, "aux%d_* keys given but aux_channels = %d", j + 1, sc->n_aux);
            return -1;
        }
    }
    if (sc->att_frame == HS_ATT_NONE
        && (hs_scn_any_nonzero(sc->att_sigma_deg, 3) || sc->att_sigma_max_deg != 0.0 || sc->att_sigma_factor != 1.0
            || sc->att_outage_s[0] != 0.0)) {
        hs_set_err(err, errlen, "att_error, att_error_max, att_sigma_factor and att_outage need att_frame = j2000, eci or ecef");
        return -1;
    }
    if (sc->att_sigma_max_deg > 0.0 && hs_scn_att_aniso(sc)) {
        hs_set_err(err, errlen, "att_error_max needs an isotropic att_error (one number)");
        return -1;
    }
    if (sc->att_outage_s[0] > 0.0 && !(sc->att_outage_s[1] > 0.0)) {
        hs_set_err(err, errlen, "att_outage: the duration must be positive when the period is");
        return -1;
    }
    return 0;
}

int hs_scenario_validate(const hs_scenario_t *sc, char *err, size_t errlen)
{
    if (!(sc->rate_hz > 0.0) || !(sc->duration_s > 0.0) || sc->duration_s * sc->rate_hz > HS_MAX_SAMPLES) {
        hs_set_err(err, errlen, "rate_hz and duration must be positive, at most %.0f samples", HS_MAX_SAMPLES);
        return -1;
    }
    if (sc->igrf_degree < 1 || sc->igrf_degree > 13) {
        hs_set_err(err, errlen, "igrf_degree must be 1..13");
        return -1;
    }
    const double a = HS_RE_KM + sc->alt_km;
    if (!(sc->ecc >= 0.0 && sc->ecc < 1.0) || a * (1.0 - sc->ecc) < HS_RE_KM + HS_PERIGEE_MIN_KM) {
        hs_set_err(err, errlen, "orbit: perigee (alt, ecc) below %.0f km", HS_PERIGEE_MIN_KM);
        return -1;
    }
    hs_rigid_t rb;
    const double w0[3] = {0, 0, 0};
    if (hs_rigid_init(&rb, sc->inertia, sc->q0, w0) != 0) {
        hs_set_err(err, errlen, "inertia must be positive definite and q0 non-zero");
        return -1;
    }
    if (hs_dot3(sc->slow_axis, sc->slow_axis) <= 0.0) {
        hs_set_err(err, errlen, "slow_axis must be non-zero");
        return -1;
    }
    double ipd[3][3];
    if (!hs_scn_ipd(sc->D, ipd)) {
        hs_set_err(err, errlen, "I + D must be positive definite");
        return -1;
    }
    if (sc->lag != 0 && sc->lag != 1) {
        hs_set_err(err, errlen, "lag must be 0 or 1");
        return -1;
    }
    return validate_extensions(sc, err, errlen);
}

static void print_default(FILE *out, const hs_key_t *k, const hs_scenario_t *d)
{
    const char *base = (const char *)d + k->offset;
    switch (k->kind) {
    case K_NUM: {
        const double *v = (const double *)(const void *)base;
        for (int i = 0; i < k->n; ++i) {
            fprintf(out, "%s%g", i ? " " : "", v[i]);
        }
        break;
    }
    case K_INT: fprintf(out, "%d", *(const int *)(const void *)base); break;
    case K_SEED: fprintf(out, "%llu", (unsigned long long)d->seed); break;
    case K_STR: fprintf(out, "%s", base); break;
    case K_MODE: fprintf(out, "%s", hs_mode_name(d->mode)); break;
    case K_EPOCH: fprintf(out, "%s", d->epoch); break;
    case K_STEP: fprintf(out, "none"); break;
    case K_DRIFT: fprintf(out, "0 0 0 0"); break;
    case K_NUM13: {
        const double *v = (const double *)(const void *)base;
        fprintf(out, "%g", v[0]);
        break;
    }
    case K_OUTAGE: fprintf(out, "0 0"); break;
    case K_SPIKE_AXIS: fprintf(out, "%s", hs_spike_axis_name(d->spike_axis)); break;
    case K_TEMP_PROFILE: fprintf(out, "%s", hs_temp_profile_name(d->temp_profile)); break;
    case K_ATT_FRAME: fprintf(out, "%s", hs_att_frame_name(d->att_frame)); break;
    }
}

void hs_scenario_print_keys(FILE *out)
{
    hs_scenario_t d;
    hs_scenario_defaults(&d);
    fprintf(out, "scenario keys (key = value; vectors: numbers separated by spaces or commas):\n");
    for (size_t i = 0; i < N_KEYS; ++i) {
        fprintf(out, "  %-16s [%s] default: ", keys[i].name, keys[i].units);
        print_default(out, &keys[i], &d);
        fprintf(out, "\n      %s\n", keys[i].help);
    }
}
