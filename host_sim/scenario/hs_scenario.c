/* SPDX-License-Identifier: Apache-2.0 */
/* Scenario parameters: defaults, the key table, file and key=value parsing. */
#include "hs_scenario.h"

#include <ctype.h>
#include <errno.h>
#include <math.h>
#include <stdarg.h>
#include <stdlib.h>
#include <string.h>

#include "hs_orbit.h"
#include "hs_time.h"
#include "hs_rigid.h"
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
    K_DRIFT  /* bias_drift: t0 rx ry rz */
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
    {"bias_step", K_STEP, 4, 0, 0, 0, "s, nT", "T DBX DBY DBZ: the bias jumps by DB at time T (repeatable, up to 8; 'none' clears)"},
    {"bias_drift", K_DRIFT, 4, 0, 0, 0, "s, nT/h", "T0 RX RY RZ: the bias drifts at R from time T0 on"},
};

#define N_KEYS (sizeof keys / sizeof keys[0])

static void set_err(char *err, size_t errlen, const char *fmt, ...)
{
    if (err == NULL || errlen == 0) {
        return;
    }
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(err, errlen, fmt, ap);
    va_end(ap);
}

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

int hs_scenario_set(hs_scenario_t *sc, const char *key, const char *value, char *err, size_t errlen)
{
    const hs_key_t *k = find_key(key);
    if (k == NULL) {
        set_err(err, errlen, "unknown key '%s' (host_sim generate --help lists them)", key);
        return -1;
    }
    double v[9];
    int got = 0;
    char *base = (char *)sc + k->offset;
    switch (k->kind) {
    case K_NUM:
        if (parse_numbers(value, v, k->n, &got) != 0) {
            if (got < 0) {
                set_err(err, errlen, "key '%s': bad number in '%s'", key, value);
            } else {
                set_err(err, errlen, "key '%s' takes %d number%s, got %d", key, k->n,
                        k->n > 1 ? "s" : "", got);
            }
            return -1;
        }
        for (int i = 0; i < k->n; ++i) {
            if (v[i] < k->min || v[i] > k->max) {
                set_err(err, errlen, "key '%s': %g is outside [%g, %g] %s", key, v[i], k->min,
                        k->max, k->units);
                return -1;
            }
        }
        memcpy(base, v, (size_t)k->n * sizeof(double));
        return 0;
    case K_INT:
        if (parse_numbers(value, v, 1, &got) != 0 || v[0] != floor(v[0])) {
            set_err(err, errlen, "key '%s' takes one integer, got '%s'", key, value);
            return -1;
        }
        if (v[0] < k->min || v[0] > k->max) {
            set_err(err, errlen, "key '%s': %g is outside [%g, %g]", key, v[0], k->min, k->max);
            return -1;
        }
        *(int *)(void *)base = (int)v[0];
        return 0;
    case K_SEED: {
        char *end = NULL;
        errno = 0;
        while (isspace((unsigned char)*value)) {
            ++value;
        }
        const unsigned long long s = strtoull(value, &end, 0);
        if (end == value || errno != 0 || *end != '\0' || *value == '-') {
            set_err(err, errlen, "key '%s' takes a non-negative integer, got '%s'", key, value);
            return -1;
        }
        sc->seed = (uint64_t)s;
        return 0;
    }
    case K_STR:
        if (strlen(value) >= (size_t)k->n) {
            set_err(err, errlen, "key '%s': value longer than %d characters", key, k->n - 1);
            return -1;
        }
        snprintf(base, (size_t)k->n, "%s", value);
        return 0;
    case K_MODE:
        for (int m = HS_MODE_TUMBLE; m <= HS_MODE_PWM; ++m) {
            if (strcmp(value, hs_mode_name((hs_mode_t)m)) == 0) {
                sc->mode = (hs_mode_t)m;
                return 0;
            }
        }
        set_err(err, errlen, "key 'mode': '%s' is not tumble, bdot, slow or pwm", value);
        return -1;
    case K_EPOCH: {
        double u = 0.0;
        if (strlen(value) >= sizeof sc->epoch || hs_parse_utc(value, &u) != 0) {
            set_err(err, errlen, "key 'epoch': '%s' is not a UTC time YYYY-MM-DDThh:mm:ssZ", value);
            return -1;
        }
        snprintf(sc->epoch, sizeof sc->epoch, "%s", value);
        sc->epoch_unix_s = u;
        return 0;
    }
    case K_STEP:
        if (strcmp(value, "none") == 0) {
            sc->n_bias_steps = 0;
            return 0;
        }
        if (parse_numbers(value, v, 4, &got) != 0 || v[0] < 0.0) {
            set_err(err, errlen, "key 'bias_step' takes T DBX DBY DBZ (T >= 0 s, nT), got '%s'", value);
            return -1;
        }
        if (sc->n_bias_steps >= HS_MAX_BIAS_STEPS) {
            set_err(err, errlen, "key 'bias_step': more than %d steps", HS_MAX_BIAS_STEPS);
            return -1;
        }
        memcpy(sc->bias_step[sc->n_bias_steps], v, 4 * sizeof(double));
        sc->n_bias_steps++;
        return 0;
    case K_DRIFT:
        if (parse_numbers(value, v, 4, &got) != 0 || v[0] < 0.0) {
            set_err(err, errlen, "key 'bias_drift' takes T0 RX RY RZ (T0 >= 0 s, nT/h), got '%s'", value);
            return -1;
        }
        sc->drift_t0_s = v[0];
        memcpy(sc->drift_nT_h, v + 1, 3 * sizeof(double));
        return 0;
    }
    set_err(err, errlen, "key '%s': internal error", key);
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
        set_err(err, errlen, "'%.40s...': too long", assignment);
        return -1;
    }
    snprintf(buf, sizeof buf, "%s", assignment);
    char *eq = strchr(buf, '=');
    if (eq == NULL) {
        set_err(err, errlen, "'%s' is not key=value", assignment);
        return -1;
    }
    *eq = '\0';
    return hs_scenario_set(sc, trim(buf), trim(eq + 1), err, errlen);
}

int hs_scenario_load_file(const char *path, hs_scenario_t *sc, char *err, size_t errlen)
{
    FILE *f = fopen(path, "r");
    if (f == NULL) {
        set_err(err, errlen, "%s: cannot open: %s", path, strerror(errno));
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
            set_err(err, errlen, "%s:%d: line longer than %d characters", path, lineno, HS_LINE_MAX - 2);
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
            set_err(err, errlen, "%s:%d: expected 'key = value', got '%s'", path, lineno, s);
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
                set_err(err, errlen, "%s:%d: key '%s' already set on line %d", path, lineno, key, seen[idx]);
                status = -1;
                break;
            }
            seen[idx] = lineno;
        }
        if (hs_scenario_set(sc, key, value, msg, sizeof msg) != 0) {
            set_err(err, errlen, "%s:%d: %s", path, lineno, msg);
            status = -1;
            break;
        }
    }
    if (status == 0 && ferror(f)) {
        set_err(err, errlen, "%s: read error", path);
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

int hs_scenario_validate(const hs_scenario_t *sc, char *err, size_t errlen)
{
    if (!(sc->rate_hz > 0.0) || !(sc->duration_s > 0.0) || sc->duration_s * sc->rate_hz > HS_MAX_SAMPLES) {
        set_err(err, errlen, "rate_hz and duration must be positive, at most %.0f samples", HS_MAX_SAMPLES);
        return -1;
    }
    if (sc->igrf_degree < 1 || sc->igrf_degree > 13) {
        set_err(err, errlen, "igrf_degree must be 1..13");
        return -1;
    }
    const double a = HS_RE_KM + sc->alt_km;
    if (!(sc->ecc >= 0.0 && sc->ecc < 1.0) || a * (1.0 - sc->ecc) < HS_RE_KM + HS_PERIGEE_MIN_KM) {
        set_err(err, errlen, "orbit: perigee (alt, ecc) below %.0f km", HS_PERIGEE_MIN_KM);
        return -1;
    }
    hs_rigid_t rb;
    const double w0[3] = {0, 0, 0};
    if (hs_rigid_init(&rb, sc->inertia, sc->q0, w0) != 0) {
        set_err(err, errlen, "inertia must be positive definite and q0 non-zero");
        return -1;
    }
    if (hs_dot3(sc->slow_axis, sc->slow_axis) <= 0.0) {
        set_err(err, errlen, "slow_axis must be non-zero");
        return -1;
    }
    /* I + D positive definite (Sylvester): the model is then invertible */
    double ipd[3][3];
    hs_sym3_from6(sc->D, ipd);
    for (int i = 0; i < 3; ++i) {
        ipd[i][i] += 1.0;
    }
    const double m2 = ipd[0][0] * ipd[1][1] - ipd[0][1] * ipd[1][0];
    const double m3 = ipd[0][0] * (ipd[1][1] * ipd[2][2] - ipd[1][2] * ipd[2][1])
                      - ipd[0][1] * (ipd[1][0] * ipd[2][2] - ipd[1][2] * ipd[2][0])
                      + ipd[0][2] * (ipd[1][0] * ipd[2][1] - ipd[1][1] * ipd[2][0]);
    if (!(ipd[0][0] > 0.0) || !(m2 > 0.0) || !(m3 > 0.0)) {
        set_err(err, errlen, "I + D must be positive definite");
        return -1;
    }
    if (sc->lag != 0 && sc->lag != 1) {
        set_err(err, errlen, "lag must be 0 or 1");
        return -1;
    }
    return 0;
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
    }
}

void hs_scenario_print_keys(FILE *out)
{
    hs_scenario_t d;
    hs_scenario_defaults(&d);
    fprintf(out, "scenario keys (key = value; vectors: numbers separated by spaces or commas):\n");
    for (size_t i = 0; i < N_KEYS; ++i) {
        fprintf(out, "  %-14s [%s] default: ", keys[i].name, keys[i].units);
        print_default(out, &keys[i], &d);
        fprintf(out, "\n      %s\n", keys[i].help);
    }
}
