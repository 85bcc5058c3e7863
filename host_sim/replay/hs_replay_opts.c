/* SPDX-License-Identifier: Apache-2.0 */
/* hs_replay_opts: command line and options files of host_sim replay. */
#define _POSIX_C_SOURCE 200809L

#include <ctype.h>
#include <errno.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <stddef.h>
#include <stdint.h>
#include <strings.h>
#include <sys/stat.h>

#include "hs_replay.h"
#include "hs_uplink.h"
#include "hs_text.h"

void hs_replay_opts_default(hs_replay_opts_t *o)
{
    memset(o, 0, sizeof(*o));
    hs_log_options_default(&o->log);
    hs_uplink_reset();
    o->out_dir = HS_REPLAY_DEFAULT_OUT;
    o->model = 0;
    o->lag = HS_LAG_AUTO;
    for (int i = 0; i < 3; ++i) {
        o->noise_nT[i] = NAN;
    }
    o->ref_sigma_nT = NAN;
    o->ref_sigma_rel = NAN;
    o->bias_rw = NAN;
    o->d_rw = NAN;
    o->k_rw = NAN;
    o->gate_nis = NAN;
    o->init_bias_sigma_nT = NAN;
    o->init_d_sigma = NAN;
    o->init_k_sigma_nT = NAN;
    o->sensor_range_nT = NAN;
    o->max_bias_nT = NAN;
    o->max_k_nT = NAN;
    o->eig_min = NAN;
    o->eig_max = NAN;
    o->max_gap_s = NAN;
    o->plots = 1;
    o->warm_start = HS_WARM_START_AUTO;
    o->progress = -1;
    o->terms = HS_TERMS_AUTO;
    o->temp_ref_C = NAN;
    for (int i = 0; i < 3; ++i) {
        o->term_sigma[i] = NAN;
    }
    o->aux_hold_s = NAN;
    o->ukf_transform = -1;
}

void hs_replay_opts_free(hs_replay_opts_t *o)
{
    for (size_t i = 0; i < o->n_owned; ++i) {
        free(o->owned[i]);
    }
    free(o->owned);
    o->owned = NULL;
    o->n_owned = 0;
}

static magcal_real_t pick(double opt, magcal_real_t dflt)
{
    return isnan(opt) ? dflt : (magcal_real_t)opt;
}

magcal_status_t hs_replay_config(const hs_replay_opts_t *o, int model, magcal_config_t *cfg)
{
    magcal_status_t st = magcal_config_default(cfg, (magcal_model_t)model);
    if (st != MAGCAL_OK) {
        return st;
    }
    cfg->duty_lag = (uint8_t)o->lag;
    for (int i = 0; i < 3; ++i) {
        cfg->sensor_noise_nT[i] = pick(o->noise_nT[i], cfg->sensor_noise_nT[i]);
    }
    cfg->ref_sigma_nT = pick(o->ref_sigma_nT, cfg->ref_sigma_nT);
    cfg->ref_sigma_rel = pick(o->ref_sigma_rel, cfg->ref_sigma_rel);
    cfg->bias_rw_nT_sqrt_s = pick(o->bias_rw, cfg->bias_rw_nT_sqrt_s);
    cfg->d_rw_sqrt_s = pick(o->d_rw, cfg->d_rw_sqrt_s);
    cfg->k_rw_nT_sqrt_s = pick(o->k_rw, cfg->k_rw_nT_sqrt_s);
    cfg->gate_nis = pick(o->gate_nis, cfg->gate_nis);
    cfg->init_bias_sigma_nT = pick(o->init_bias_sigma_nT, cfg->init_bias_sigma_nT);
    cfg->max_bias_nT = pick(o->max_bias_nT, cfg->max_bias_nT);
    cfg->max_k_nT = pick(o->max_k_nT, cfg->max_k_nT);
    cfg->eig_min = pick(o->eig_min, cfg->eig_min);
    cfg->eig_max = pick(o->eig_max, cfg->eig_max);
    cfg->init_d_sigma = pick(o->init_d_sigma, cfg->init_d_sigma);
    cfg->init_k_sigma_nT = pick(o->init_k_sigma_nT, cfg->init_k_sigma_nT);
    cfg->sensor_range_nT = pick(o->sensor_range_nT, cfg->sensor_range_nT);
    cfg->max_gap_s = pick(o->max_gap_s, cfg->max_gap_s);
    /* the terms themselves (bits, T0) are resolved against the log by the run */
    cfg->aux.init_temp_bias_sigma_nT_C = pick(o->term_sigma[0], cfg->aux.init_temp_bias_sigma_nT_C);
    cfg->aux.init_temp_D_sigma_C = pick(o->term_sigma[1], cfg->aux.init_temp_D_sigma_C);
    cfg->aux.init_aux_G_sigma_nT = pick(o->term_sigma[2], cfg->aux.init_aux_G_sigma_nT);
    cfg->aux.hold_s = pick(o->aux_hold_s, cfg->aux.hold_s);
    if (o->ukf_transform >= 0) {
        cfg->ukf_transform = (uint8_t)o->ukf_transform;
    }
    return MAGCAL_OK;
}

const char *hs_replay_config_option(magcal_status_t st)
{
    switch (st) {
    case MAGCAL_ERR_CFG_MODEL: return "--model: 9, 12 or 18";
    case MAGCAL_ERR_CFG_LAG: return "--lag: 0 or 1";
    case MAGCAL_ERR_CFG_SENSOR_NOISE: return "--noise: each value in (0, 10000] nT";
    case MAGCAL_ERR_CFG_REF_SIGMA: return "--ref-sigma in [0, 10000] nT and --ref-sigma-rel in [0, 0.1]";
    case MAGCAL_ERR_CFG_PROCESS_NOISE:
        return "--process-noise (--bias-rw, --d-rw, --k-rw): B and K in [0, 1e4] nT/sqrt(s), D in [0, 1] 1/sqrt(s)";
    case MAGCAL_ERR_CFG_GATE: return "--gate: a finite number >= 1";
    case MAGCAL_ERR_CFG_INITIAL_SIGMA: return "--init-sigma: B and K in [1e-3, 1e7] nT, D in [1e-9, 10]";
    case MAGCAL_ERR_CFG_CONVERGENCE:
        return "--init-sigma: the filter's convergence thresholds must lie in the initial-sigma ranges";
    case MAGCAL_ERR_CFG_BOUNDS: return "--max-bias, --max-k: positive (nT); --eig-range MIN,MAX: MIN in (0, 1), MAX > 1";
    case MAGCAL_ERR_CFG_SENSOR_RANGE: return "--sensor-range: a finite positive number (nT)";
    case MAGCAL_ERR_CFG_TIME: return "--max-gap: positive, at most 1e9 s";
    case MAGCAL_ERR_CFG_UKF:
        return "--ukf-transform: measurement or state (with the filter's sigma-point weights, which must stay "
               "non-negative in 3 or n dimensions)";
    case MAGCAL_ERR_CFG_TERMS:
        return "--terms, --temp-ref, --term-sigma, --aux-hold: the terms must fit the compiled states "
               "(MAGCAL_MAX_TERMS) and the values the ranges of magcal_terms_config_t (magcal.h)";
    default: return "a setting without an option (a default of the filter)";
    }
}

void hs_replay_print_help(FILE *out)
{
    magcal_config_t c;
    magcal_config_default(&c, MAGCAL_MODEL_18);
    fprintf(out,
            "usage: host_sim replay LOG.csv [options]\n"
            "\n"
            "Run the magnetometer calibration filter over a telemetry log and write\n"
            "summary.json, estimates.csv, residuals.csv and PNG plots to the output folder.\n"
            "Options are read in order; a later one overrides an earlier one.\n"
            "\n"
            "Log format (see docs/replay.md): CSV with a header, '#' comments allowed,\n"
            "columns by name in any order: t (s) or utc (ISO 8601); bx,by,bz (nT, sensor\n"
            "frame; empty or nan = missing sample); optional ux,uy,uz (torquer duty in\n"
            "[-1, 1]); href (|H|, nT) or lat,lon,alt (deg, deg, km) with utc for IGRF-14;\n"
            "optional href_sigma_nT (1-sigma of href per sample, nT).\n"
            "\n"
            "Output:\n"
            "  --out DIR            output folder, created if needed (default %s)\n"
            "  --options FILE       read further options from FILE (whitespace-separated,\n"
            "                       '#' starts a comment); options after it override it\n"
            "  --no-plots           do not run gnuplot\n"
            "  --every N            write one row in N (and the last) to estimates.csv and\n"
            "                       residuals.csv, N from 1 to %ld (default 1: every row);\n"
            "                       summary.json, the statistics and the plots still use\n"
            "                       every sample\n"
            "  --truth FILE         a truth JSON of host_sim generate: show the true values,\n"
            "                       the error in sigmas, the Cramer-Rao bound, and the truth\n"
            "                       in the plots\n"
            "  --batch              report the batch TWOSTEP solution (magcal_batch.h, then\n"
            "                       re-solved without the samples beyond the gate) and its\n"
            "                       covariance instead of the filter's final estimate; the\n"
            "                       per-sample outputs still come from the filter pass;\n"
            "                       with an attitude (and no input term) the vector batch\n"
            "                       (magcal_vbatch.h) over the rows that carry one\n"
            "  --quiet              no human summary on stdout, no progress, only errors\n"
            "  --progress, --no-progress\n"
            "                       progress on stderr (default: when stderr is a terminal\n"
            "                       and the log has more than 20,000 rows)\n"
            "\n"
            "Filter:\n"
            "  --model 9|12|18      states: 9 = bias + symmetric D; 12 = + diagonal torquer\n"
            "                       coupling K; 18 = + full 3x3 K (default: 18 if the log has\n"
            "                       duty columns that vary, else 9)\n"
            "  --lag 0|1            0: the duty of a row acted on that row's reading; 1: the\n"
            "                       previous row's duty did (default: both are run and the\n"
            "                       more likely one is kept, see summary.json lag_choice)\n"
            "  --noise S | SX,SY,SZ sensor white noise, 1 sigma per axis, nT (default %g)\n"
            "  --ref-sigma S        reference-field error, 1 sigma, nT, for rows without a\n"
            "                       href_sigma_nT value (default %g)\n"
            "  --ref-sigma-rel F    reference error proportional to |H|, fraction (default %g)\n"
            "  --process-noise B,D,K\n"
            "                       random walk of the bias (nT/sqrt(s)), of each D element\n"
            "                       (1/sqrt(s)) and of each K element (nT/sqrt(s))\n"
            "                       (default %g,%g,%g); also --bias-rw, --d-rw, --k-rw\n"
            "  --gate G             reject a sample when its normalised innovation squared\n"
            "                       exceeds G (chi-square 1 dof; default %g = %g sigma)\n"
            "  --init-sigma B,D,K   initial 1-sigma of bias (nT), D (-) and K (nT per duty)\n"
            "                       (default %g,%g,%g); these are also the 'plausible range'\n"
            "                       against which parameters are called not determined\n"
            "  --max-bias B         plausibility bound |b_i| <= B nT (default %g, or, when\n"
            "                       twice the raw RMS of |B| - |H| exceeds it, 3 x the prior)\n"
            "  --max-k K            plausibility bound |K_ij| <= K nT (default %g)\n"
            "  --eig-range MIN,MAX  eigenvalues of I + D inside (MIN, MAX) (default %g,%g)\n"
            "                       In that case, without --init-sigma, the bias prior is\n"
            "                       twice that raw RMS (capped at %g nT); both are printed\n"
            "  --sensor-range R     |component| beyond R nT is saturated (default %g)\n"
            "  --max-gap S          a gap longer than S seconds restarts the time base\n"
            "                       (default %g)\n"
            "  --ukf-transform measurement|state\n"
            "                       the unscented transform of the magnitude update: 7 sigma\n"
            "                       points in the 3 dimensions of the corrected field, or\n"
            "                       2n+1 in the n of the state (costlier; on a poorly\n"
            "                       observed cold start it determines more; default %s)\n"
            "  --warm-start N       collect N samples, solve the batch TWOSTEP problem on them\n"
            "                       and start the filter from that estimate and covariance\n"
            "                       (magcal_batch_step; retried every N samples while the\n"
            "                       data are degenerate); 0 = cold start from the prior.\n"
            "                       A log shorter than N samples is a cold start. (default:\n"
            "                       min(%d, max(%d, rows / 2)))\n"
            "\n"
            "Reading foreign logs:\n"
            "  --map NAME=COL[,NAME=COL...]\n"
            "                       take logical column NAME (t utc bx by bz ux uy uz href\n"
            "                       href_sigma_nT lat lon alt temp aux1 aux2 qw qx qy qz\n"
            "                       att_sigma_deg att_sigma_x_deg att_sigma_y_deg\n"
            "                       att_sigma_z_deg hx hy hz) from the file's column COL\n"
            "  --scale S            nT per count of bx,by,bz (default 1)\n"
            "  --duty-scale S       duty per count of ux,uy,uz, e.g. 1/full-scale PWM\n"
            "                       (default 1)\n"
            "  --axes A,B,C         sensor frame from file axes, e.g. -y,x,z means sensor\n"
            "                       x = -file y, sensor y = file x (default x,y,z)\n"
            "  --duty-axes A,B,C    the same for the coils (default x,y,z)\n"
            "  --ref auto|href|igrf reference |H|: the href column, or IGRF-14 at lat/lon/alt/\n"
            "                       utc (default auto: href if present)\n"
            "\n"
            "Exit status: 0 done; 2 bad option (the message names it); 3 the log cannot be\n"
            "used (missing column, empty, not CSV, a directory); 4 outputs not writable;\n"
            "5 the filter refused the configuration (the message names the option);\n"
            "6 no sample was used (every one rejected): the outputs are written, nothing\n"
            "is determined.\n"
            "Bad lines are reported as FILE:LINE, skipped and counted; the rest is used.\n",
            HS_REPLAY_DEFAULT_OUT, (long)HS_EVERY_MAX, (double)c.sensor_noise_nT[0], (double)c.ref_sigma_nT,
            (double)c.ref_sigma_rel, (double)c.bias_rw_nT_sqrt_s, (double)c.d_rw_sqrt_s,
            (double)c.k_rw_nT_sqrt_s, (double)c.gate_nis, sqrt((double)c.gate_nis),
            (double)c.init_bias_sigma_nT, (double)c.init_d_sigma, (double)c.init_k_sigma_nT,
            (double)c.max_bias_nT, (double)c.max_k_nT, (double)c.eig_min, (double)c.eig_max,
            HS_BIAS_PRIOR_CAP_NT, (double)c.sensor_range_nT, (double)c.max_gap_s,
            c.ukf_transform == MAGCAL_UKF_STATE ? "state" : "measurement", HS_DEFAULT_WARM_START,
            HS_WARM_START_MIN);
    fprintf(out,
            "\n"
            "Temperature and auxiliary inputs (issue 14; see docs/replay.md):\n"
            "  columns temp (C), aux1, aux2 (e.g. solar-array or battery current, A), found\n"
            "  by name or by --map temp=COL,aux1=COL,aux2=COL; an empty or nan cell is a\n"
            "  missing value (the filter holds the last valid one up to --aux-hold)\n"
            "  --terms auto|none|LIST\n"
            "                       the model terms: LIST of temp_bias (c_b, b += c_b (T - T0)),\n"
            "                       temp_scale (c_D, diag D += c_D (T - T0)), aux1, aux2\n"
            "                       (G_j, b += G_j a_j); 3 states each (default auto:\n"
            "                       temp_bias,temp_scale with a temp column, aux1/aux2 with\n"
            "                       those columns; none: the model without them)\n"
            "  --temp-ref C         T0 of the coefficients (default: the median of the log's\n"
            "                       temperature rounded to 1 C)\n"
            "  --temp-scale S       C per count of temp (default 1)\n"
            "  --temp-offset C      C added after --temp-scale (default 0)\n"
            "  --aux-scale S|S1,S2  unit per count of aux1, aux2 (default 1)\n"
            "  --term-sigma CB,CD,G initial 1-sigma of c_b (nT/C), c_D (1/C) and G (nT per\n"
            "                       unit) (default %g,%g,%g); also the prior of the verdicts\n"
            "  --aux-hold S         a missing input holds the last valid one up to S seconds,\n"
            "                       else the sample is rejected (default %g)\n",
            (double)c.aux.init_temp_bias_sigma_nT_C, (double)c.aux.init_temp_D_sigma_C,
            (double)c.aux.init_aux_G_sigma_nT, (double)c.aux.hold_s);
    fprintf(out, "\n"
                 "Attitude-aided calibration (issue 15; see docs/replay.md):\n"
                 "  columns qw,qx,qy,qz (attitude, body from the frame of H, scalar first),\n"
                 "  att_sigma_deg (one sigma, deg; or att_sigma_x_deg,att_sigma_y_deg,\n"
                 "  att_sigma_z_deg per body axis) and hx,hy,hz (reference field vector in\n"
                 "  that frame, nT; optional with a position and a time: --attitude-frame),\n"
                 "  found by name or by --map; a row with any of them empty or nan has no\n"
                 "  attitude (a magnitude sample)\n"
                 "  --attitude auto|off  auto: the columns are read when the log has them;\n"
                 "                       off: they are ignored (the magnitude-only run)\n"
                 "                       (default auto)\n"
                 "  --attitude-frame j2000|ecef\n"
                 "                       a log without hx,hy,hz: H is IGRF-14 at the row's position\n"
                 "                       and time in this frame, the one the attitude is body from\n"
                 "                       (j2000: a star tracker's, magcal_igrf_eci; default j2000)\n");
    hs_replay_tlm_help(out);
    hs_uplink_help(out);
}

/* ---- parsing helpers ---------------------------------------------------- */

static int parse_double(const char *s, double *v)
{
    char *end = NULL;
    errno = 0;
    double x = strtod(s, &end);
    if (end == s || *end != '\0' || errno == ERANGE || !isfinite(x)) {
        return -1;
    }
    *v = x;
    return 0;
}

/* Parse a list of n comma-separated numbers (or exactly one if one_ok). */
static int parse_list(const char *s, double *v, int n, int one_ok)
{
    char buf[256];
    if (strlen(s) >= sizeof buf) {
        return -1;
    }
    strcpy(buf, s);
    int k = 0;
    char *save = NULL;
    for (char *tok = strtok_r(buf, ",", &save); tok != NULL; tok = strtok_r(NULL, ",", &save)) {
        if (k >= n || parse_double(tok, &v[k]) != 0) {
            return -1;
        }
        ++k;
    }
    if (k == 1 && one_ok) {
        for (int i = 1; i < n; ++i) {
            v[i] = v[0];
        }
        return 0;
    }
    return (k == n) ? 0 : -1;
}

static char *keep(hs_replay_opts_t *o, const char *s, size_t len)
{
    char **grown = realloc(o->owned, (o->n_owned + 1) * sizeof(*grown));
    if (grown == NULL) {
        return NULL;
    }
    o->owned = grown;
    char *copy = malloc(len + 1);
    if (copy == NULL) {
        return NULL;
    }
    memcpy(copy, s, len);
    copy[len] = '\0';
    o->owned[o->n_owned++] = copy;
    return copy;
}

static int parse_map(hs_replay_opts_t *o, const char *arg, FILE *err)
{
    const char *p = arg;
    while (*p != '\0') {
        const char *comma = strchr(p, ',');
        size_t len = comma ? (size_t)(comma - p) : strlen(p);
        char *item = keep(o, p, len);
        if (item == NULL) {
            return -1;
        }
        char *eq = strchr(item, '=');
        if (eq == NULL || eq == item || eq[1] == '\0') {
            fprintf(err, "replay: --map: '%s' is not NAME=COLUMN\n", item);
            return -1;
        }
        *eq = '\0';
        int c = hs_log_column_by_name(item);
        if (c < 0) {
            fprintf(err,
                    "replay: --map: unknown column '%s' (one of t utc bx by bz ux uy uz href "
                    "href_sigma_nT lat lon alt temp aux1 aux2)\n",
                    item);
            return -1;
        }
        o->log.names[c] = eq + 1;
        p += len;
        if (*p == ',') {
            ++p;
        }
    }
    return 0;
}

static int parse_tokens(int argc, char **argv, hs_replay_opts_t *o, FILE *err, int depth);

/* ---- the options, one handler each ---------------------------------------
 * A handler gets the option's name and value (NULL for a flag) and returns
 * 0, or -1 after a message on err. */

typedef int (*opt_fn)(hs_replay_opts_t *o, const char *name, const char *v, FILE *err);

static int bad_value(FILE *err, const char *name, const char *v, const char *what)
{
    char echo[HS_ECHO_SIZE];
    fprintf(err, "replay: %s %s: %s\n", name, hs_echo(v, echo, sizeof echo), what);
    return -1;
}

static int opt_warm_start(hs_replay_opts_t *o, const char *name, const char *v, FILE *err)
{
    /* exactly what magcal_batch_options_t.n_collect (uint32_t) holds */
    char *end = NULL;
    errno = 0;
    const unsigned long long n = strtoull(v, &end, 10);
    if (end == v || *end != '\0' || v[0] == '-' || v[0] == '+' || errno == ERANGE || n > UINT32_MAX) {
        char echo[HS_ECHO_SIZE];
        fprintf(err, "replay: %s needs a whole number of samples from 0 to %lu, not '%s'\n", name,
                (unsigned long)UINT32_MAX, hs_echo(v, echo, sizeof echo));
        return -1;
    }
    o->warm_start = (long)n;
    return 0;
}

static int opt_every(hs_replay_opts_t *o, const char *name, const char *v, FILE *err)
{
    /* digits only (no sign, no blank), 1 to HS_EVERY_MAX = LONG_MAX (beyond it: ERANGE) */
    char *end = NULL;
    errno = 0;
    const long n = isdigit((unsigned char)v[0]) ? strtol(v, &end, 10) : 0;
    if (end == NULL || end == v || *end != '\0' || errno == ERANGE || n < 1) {
        char echo[HS_ECHO_SIZE];
        fprintf(err, "replay: %s needs a whole number of rows from 1 to %ld, not '%s'\n", name, (long)HS_EVERY_MAX,
                hs_echo(v, echo, sizeof echo));
        return -1;
    }
    o->every = n;
    return 0;
}

static int opt_eig_range(hs_replay_opts_t *o, const char *name, const char *v, FILE *err)
{
    double l2[2];
    if (parse_list(v, l2, 2, 0) != 0 || !(l2[0] > 0 && l2[0] < 1 && l2[1] > 1)) {
        return bad_value(err, name, v, "must be MIN,MAX with 0 < MIN < 1 < MAX");
    }
    o->eig_min = l2[0];
    o->eig_max = l2[1];
    return 0;
}

static int opt_model(hs_replay_opts_t *o, const char *name, const char *v, FILE *err)
{
    if (strcmp(v, "9") == 0 || strcmp(v, "12") == 0 || strcmp(v, "18") == 0) {
        o->model = atoi(v);
    } else if (strcmp(v, "auto") == 0) {
        o->model = 0;
    } else {
        return bad_value(err, name, v, "must be 9, 12 or 18");
    }
    return 0;
}

static int opt_lag(hs_replay_opts_t *o, const char *name, const char *v, FILE *err)
{
    if (strcmp(v, "0") != 0 && strcmp(v, "1") != 0) {
        return bad_value(err, name, v, "must be 0 or 1");
    }
    o->lag = atoi(v);
    return 0;
}

static int opt_noise(hs_replay_opts_t *o, const char *name, const char *v, FILE *err)
{
    double l3[3];
    if (parse_list(v, l3, 3, 1) != 0 || !(l3[0] > 0 && l3[1] > 0 && l3[2] > 0)) {
        return bad_value(err, name, v, "must be one or three positive numbers (nT)");
    }
    memcpy(o->noise_nT, l3, sizeof l3);
    return 0;
}

static int opt_process_noise(hs_replay_opts_t *o, const char *name, const char *v, FILE *err)
{
    double l3[3];
    if (parse_list(v, l3, 3, 0) != 0 || l3[0] < 0 || l3[1] < 0 || l3[2] < 0) {
        return bad_value(err, name, v, "must be three non-negative numbers B,D,K");
    }
    o->bias_rw = l3[0];
    o->d_rw = l3[1];
    o->k_rw = l3[2];
    return 0;
}

static int opt_init_sigma(hs_replay_opts_t *o, const char *name, const char *v, FILE *err)
{
    double l3[3];
    if (parse_list(v, l3, 3, 0) != 0 || !(l3[0] > 0 && l3[1] > 0 && l3[2] > 0)) {
        return bad_value(err, name, v, "must be three positive numbers B,D,K");
    }
    o->init_bias_sigma_nT = l3[0];
    o->init_d_sigma = l3[1];
    o->init_k_sigma_nT = l3[2];
    return 0;
}

static int opt_map(hs_replay_opts_t *o, const char *name, const char *v, FILE *err)
{
    (void)name;
    return parse_map(o, v, err);
}

static int opt_axes(hs_replay_opts_t *o, const char *name, const char *v, FILE *err)
{
    const int duty = strcmp(name, "--duty-axes") == 0;
    if (hs_log_parse_axes(v, duty ? o->log.u_axis : o->log.b_axis, duty ? o->log.u_sign : o->log.b_sign) != 0) {
        return bad_value(err, name, v, "must be a permutation of x,y,z with optional signs, e.g. -y,x,z");
    }
    return 0;
}

/* The term names of --terms, in the order of their bits. */
static const struct {
    const char *name;
    unsigned bit;
} term_names[] = {{"temp_bias", MAGCAL_TERM_TEMP_BIAS},
                  {"temp_scale", MAGCAL_TERM_TEMP_SCALE},
                  {"aux1", MAGCAL_TERM_AUX1},
                  {"aux2", MAGCAL_TERM_AUX2}};

static int opt_terms(hs_replay_opts_t *o, const char *name, const char *v, FILE *err)
{
    if (strcmp(v, "auto") == 0) {
        o->terms = HS_TERMS_AUTO;
        return 0;
    }
    if (strcmp(v, "none") == 0) {
        o->terms = 0;
        return 0;
    }
    unsigned bits = 0;
    const char *p = v;
    while (*p != '\0') {
        const char *comma = strchr(p, ',');
        const size_t len = comma ? (size_t)(comma - p) : strlen(p);
        unsigned bit = 0;
        for (size_t k = 0; k < sizeof term_names / sizeof term_names[0]; ++k) {
            if (strlen(term_names[k].name) == len && strncmp(p, term_names[k].name, len) == 0) {
                bit = term_names[k].bit;
            }
        }
        if (bit == 0 || (bits & bit) != 0) {
            return bad_value(err, name, v,
                             "must be auto, none or a comma-separated list of temp_bias, temp_scale, aux1, aux2 "
                             "(each once)");
        }
        bits |= bit;
        p += len;
        if (*p == ',') {
            if (p[1] == '\0') {
                return bad_value(err, name, v, "ends with a comma");
            }
            ++p;
        }
    }
    if (bits == 0) {
        return bad_value(err, name, v, "must be auto, none or a list of terms");
    }
    o->terms = (int)bits;
    return 0;
}

const char *hs_replay_term_name(unsigned bit)
{
    for (size_t k = 0; k < sizeof term_names / sizeof term_names[0]; ++k) {
        if (term_names[k].bit == bit) {
            return term_names[k].name;
        }
    }
    return "?";
}

static int opt_aux_scale(hs_replay_opts_t *o, const char *name, const char *v, FILE *err)
{
    double l2[2];
    if (parse_list(v, l2, 2, 1) != 0 || l2[0] == 0.0 || l2[1] == 0.0) {
        return bad_value(err, name, v, "must be one or two non-zero numbers S or S1,S2 (unit per count)");
    }
    o->log.aux_scale[0] = l2[0];
    o->log.aux_scale[1] = l2[1];
    return 0;
}

static int opt_term_sigma(hs_replay_opts_t *o, const char *name, const char *v, FILE *err)
{
    double l3[3];
    if (parse_list(v, l3, 3, 0) != 0 || !(l3[0] > 0 && l3[1] > 0 && l3[2] > 0)) {
        return bad_value(err, name, v, "must be three positive numbers CB,CD,G (nT/C, 1/C, nT per unit)");
    }
    memcpy(o->term_sigma, l3, sizeof l3);
    return 0;
}

/* The telemetry options: hs_replay_tlm.c. */
static int opt_telemetry(hs_replay_opts_t *o, const char *name, const char *v, FILE *err)
{
    return hs_replay_tlm_option(o, name, v, err);
}

/* Ground to flight: hs_uplink.c. */
static int opt_uplink(hs_replay_opts_t *o, const char *name, const char *v, FILE *err)
{
    (void)o;
    return hs_uplink_option(name, v, err);
}

/* --attitude auto|off (issue 15): auto uses the attitude columns when the
 * log has them; off reads none of them (the magnitude-only run). */
static int opt_attitude(hs_replay_opts_t *o, const char *name, const char *v, FILE *err)
{
    if (strcmp(v, "auto") == 0) {
        o->log.attitude = 1;
    } else if (strcmp(v, "off") == 0) {
        o->log.attitude = 0;
    } else {
        return bad_value(err, name, v, "must be auto or off");
    }
    return 0;
}

/* --ukf-transform measurement|state: the unscented transform of the
 * magnitude update (magcal_config_t.ukf_transform). */
static int opt_ukf_transform(hs_replay_opts_t *o, const char *name, const char *v, FILE *err)
{
    if (strcmp(v, "measurement") == 0) {
        o->ukf_transform = (int)MAGCAL_UKF_MEASUREMENT;
    } else if (strcmp(v, "state") == 0) {
        o->ukf_transform = (int)MAGCAL_UKF_STATE;
    } else {
        return bad_value(err, name, v, "must be measurement or state");
    }
    return 0;
}

/* --attitude-frame j2000|ecef (issue 15): the frame the attitude is body
 * from, in which the reader computes H from the position (a log without
 * hx,hy,hz). */
static int opt_attitude_frame(hs_replay_opts_t *o, const char *name, const char *v, FILE *err)
{
    if (strcmp(v, "j2000") == 0) {
        o->log.att_frame = HS_ATT_FRAME_J2000;
    } else if (strcmp(v, "ecef") == 0) {
        o->log.att_frame = HS_ATT_FRAME_ECEF;
    } else {
        return bad_value(err, name, v, "must be j2000 or ecef");
    }
    return 0;
}

static int opt_ref(hs_replay_opts_t *o, const char *name, const char *v, FILE *err)
{
    if (strcmp(v, "auto") == 0) {
        o->log.ref = HS_REF_AUTO;
    } else if (strcmp(v, "href") == 0) {
        o->log.ref = HS_REF_HREF;
    } else if (strcmp(v, "igrf") == 0) {
        o->log.ref = HS_REF_IGRF;
    } else {
        return bad_value(err, name, v, "must be auto, href or igrf");
    }
    return 0;
}

/* What an option does: a handler, or setting a flag, a path or a number field. */
typedef enum { OPT_HELP, OPT_OPTIONS, OPT_FLAG, OPT_PATH, OPT_NUMBER, OPT_FN } opt_kind_t;

/* The range a number option accepts (OPT_NUMBER). */
typedef enum { NUM_NON_NEGATIVE, NUM_POSITIVE, NUM_AT_LEAST_ONE, NUM_NON_ZERO, NUM_FINITE } num_rule_t;

typedef struct {
    const char *name;
    const char *alias;  /* or NULL */
    opt_kind_t kind;
    size_t field;       /* OPT_FLAG: an int of hs_replay_opts_t; OPT_PATH: a const char *; OPT_NUMBER: a double */
    int value;          /* OPT_FLAG: the value it gets; OPT_NUMBER: its num_rule_t */
    opt_fn fn;          /* OPT_FN */
    const char *what;   /* OPT_NUMBER: the message when out of range */
} opt_t;

#define FLAG(name, alias, member, value) {name, alias, OPT_FLAG, offsetof(hs_replay_opts_t, member), value, NULL, NULL}
#define PATH(name, alias, member) {name, alias, OPT_PATH, offsetof(hs_replay_opts_t, member), 0, NULL, NULL}
#define NUMBER(name, member, rule, what) {name, NULL, OPT_NUMBER, offsetof(hs_replay_opts_t, member), rule, NULL, what}
#define HANDLER(name, fn) {name, NULL, OPT_FN, 0, 0, fn, NULL}

static const opt_t options[] = {
    {"--help", "-h", OPT_HELP, 0, 0, NULL, NULL},
    {"--options", NULL, OPT_OPTIONS, 0, 0, NULL, NULL},
    FLAG("--quiet", "-q", quiet, 1),
    FLAG("--no-plots", NULL, plots, 0),
    FLAG("--plots", NULL, plots, 1),
    FLAG("--progress", NULL, progress, 1),
    FLAG("--no-progress", NULL, progress, 0),
    FLAG("--batch", NULL, batch, 1),
    PATH("--out", "-o", out_dir),
    PATH("--truth", NULL, truth_path),
    HANDLER("--every", opt_every),
    HANDLER("--warm-start", opt_warm_start),
    HANDLER("--model", opt_model),
    HANDLER("--lag", opt_lag),
    HANDLER("--noise", opt_noise),
    NUMBER("--ref-sigma", ref_sigma_nT, NUM_NON_NEGATIVE, "must be a non-negative number (nT)"),
    NUMBER("--ref-sigma-rel", ref_sigma_rel, NUM_NON_NEGATIVE, "must be a non-negative fraction"),
    HANDLER("--process-noise", opt_process_noise),
    NUMBER("--bias-rw", bias_rw, NUM_NON_NEGATIVE, "must be a non-negative number"),
    NUMBER("--d-rw", d_rw, NUM_NON_NEGATIVE, "must be a non-negative number"),
    NUMBER("--k-rw", k_rw, NUM_NON_NEGATIVE, "must be a non-negative number"),
    NUMBER("--gate", gate_nis, NUM_AT_LEAST_ONE, "must be a number >= 1 (normalised innovation squared)"),
    HANDLER("--init-sigma", opt_init_sigma),
    NUMBER("--max-bias", max_bias_nT, NUM_POSITIVE, "must be a positive number (nT)"),
    NUMBER("--max-k", max_k_nT, NUM_POSITIVE, "must be a positive number (nT)"),
    HANDLER("--eig-range", opt_eig_range),
    HANDLER("--ukf-transform", opt_ukf_transform),
    NUMBER("--sensor-range", sensor_range_nT, NUM_POSITIVE, "must be a positive number (nT)"),
    NUMBER("--max-gap", max_gap_s, NUM_POSITIVE, "must be a positive number (s)"),
    HANDLER("--map", opt_map),
    NUMBER("--scale", log.b_scale, NUM_NON_ZERO, "must be a non-zero number (nT per count)"),
    NUMBER("--duty-scale", log.duty_scale, NUM_NON_ZERO, "must be a non-zero number (duty per count)"),
    HANDLER("--axes", opt_axes),
    HANDLER("--duty-axes", opt_axes),
    HANDLER("--ref", opt_ref),
    HANDLER("--terms", opt_terms),
    NUMBER("--temp-ref", temp_ref_C, NUM_FINITE, "must be a number (C)"),
    NUMBER("--temp-scale", log.temp_scale, NUM_NON_ZERO, "must be a non-zero number (C per count)"),
    NUMBER("--temp-offset", log.temp_offset, NUM_FINITE, "must be a number (C)"),
    HANDLER("--aux-scale", opt_aux_scale),
    HANDLER("--term-sigma", opt_term_sigma),
    NUMBER("--aux-hold", aux_hold_s, NUM_NON_NEGATIVE, "must be a non-negative number (s)"),
    HANDLER("--attitude", opt_attitude),
    HANDLER("--attitude-frame", opt_attitude_frame),
    HANDLER("--duty-log", opt_telemetry),
    HANDLER("--duty-max-age", opt_telemetry),
    HANDLER("--epoch", opt_telemetry),
    HANDLER("--pos-unit", opt_telemetry),
    HANDLER("--sep", opt_telemetry),
    HANDLER("--from", opt_telemetry),
    HANDLER("--to", opt_telemetry),
    HANDLER("--where", opt_telemetry),
    HANDLER("--decimate", opt_telemetry),
    HANDLER("--uplink", opt_uplink),
    HANDLER("--uplink-scalar", opt_uplink),
    HANDLER("--uplink-norm", opt_uplink),
    HANDLER("--c-init", opt_uplink),
};

/* Parse v into the double at field if it obeys the option's rule. */
static int set_number(unsigned char *field, const opt_t *opt, const char *v, FILE *err)
{
    double x = 0;
    int ok = parse_double(v, &x) == 0;
    switch ((num_rule_t)opt->value) {
    case NUM_NON_NEGATIVE: ok = ok && x >= 0; break;
    case NUM_POSITIVE: ok = ok && x > 0; break;
    case NUM_AT_LEAST_ONE: ok = ok && x >= 1; break;
    case NUM_FINITE: break;
    default: ok = ok && x != 0.0; break;
    }
    if (!ok) {
        return bad_value(err, opt->name, v, opt->what);
    }
    memcpy(field, &x, sizeof x);
    return 0;
}

static const opt_t *find_option(const char *a)
{
    for (size_t k = 0; k < sizeof options / sizeof options[0]; ++k) {
        if (strcmp(a, options[k].name) == 0 || (options[k].alias != NULL && strcmp(a, options[k].alias) == 0)) {
            return &options[k];
        }
    }
    return NULL;
}

/* A word that is not an option: the log (on the command line only). */
static int positional(hs_replay_opts_t *o, const char *a, FILE *err, int depth)
{
    char echo[HS_ECHO_SIZE], echo2[HS_ECHO_SIZE];
    if (depth > 0) {
        fprintf(err, "replay: options file: unexpected '%s' (a log is named on the command line)\n",
                hs_echo(a, echo, sizeof echo));
        return -1;
    }
    if (o->log_path != NULL) {
        fprintf(err, "replay: more than one log given ('%s' and '%s')\n", hs_echo(o->log_path, echo, sizeof echo),
                hs_echo(a, echo2, sizeof echo2));
        return -1;
    }
    o->log_path = a;
    return 0;
}

/* Read an options file into tokens and parse them. */
static int read_options_file(const char *path, hs_replay_opts_t *o, FILE *err, int depth)
{
    if (depth > 0) {
        fprintf(err, "replay: %s: --options cannot be nested\n", path);
        return -1;
    }
    FILE *f = fopen(path, "r");
    if (f == NULL) {
        fprintf(err, "replay: --options %s: %s\n", path, strerror(errno));
        return -1;
    }
    struct stat st;
    if (fstat(fileno(f), &st) == 0 && S_ISDIR(st.st_mode)) {
        fprintf(err, "replay: --options %s: is a directory, not an options file\n", path);
        fclose(f);
        return -1;
    }
    if (o->n_option_files < HS_REPLAY_MAX_OPTION_FILES) {
        o->option_files[o->n_option_files++] = path;
    }
    char **toks = NULL;
    int ntok = 0;
    char *line = NULL;
    size_t cap = 0;
    int rc = 0;
    while (getline(&line, &cap, f) >= 0) {
        char *hash = strchr(line, '#');
        if (hash != NULL) {
            *hash = '\0';
        }
        char *p = line;
        for (;;) {
            while (*p != '\0' && isspace((unsigned char)*p)) {
                ++p;
            }
            if (*p == '\0') {
                break;
            }
            char *start = p;
            while (*p != '\0' && !isspace((unsigned char)*p)) {
                ++p;
            }
            char *tok = keep(o, start, (size_t)(p - start));
            char **grown = (tok != NULL) ? realloc(toks, (size_t)(ntok + 1) * sizeof(*toks)) : NULL;
            if (grown == NULL) {
                fprintf(err, "replay: --options %s: out of memory\n", path);
                rc = -1;
                break;
            }
            toks = grown;
            toks[ntok++] = tok;
        }
        if (rc != 0) {
            break;
        }
    }
    if (rc == 0 && ferror(f)) {
        fprintf(err, "replay: --options %s: read error: %s\n", path, strerror(errno));
        rc = -1;
    }
    free(line);
    fclose(f);
    if (rc == 0) {
        rc = parse_tokens(ntok, toks, o, err, depth + 1);
    }
    free(toks);
    return rc;
}

/* Parse option tokens (no command name). Returns 0, 1 for help, -1 on error. */
static int parse_tokens(int argc, char **argv, hs_replay_opts_t *o, FILE *err, int depth)
{
    for (int i = 0; i < argc; ++i) {
        const char *a = argv[i];
        const opt_t *opt = find_option(a);
        if (opt == NULL && a[0] == '-' && a[1] != '\0') {
            char echo[HS_ECHO_SIZE];
            fprintf(err, "replay: unknown option '%s' (host_sim replay --help)\n", hs_echo(a, echo, sizeof echo));
            return -1;
        }
        if (opt == NULL) {
            if (positional(o, a, err, depth) != 0) {
                return -1;
            }
            continue;
        }
        const char *v = NULL;
        if (opt->kind != OPT_HELP && opt->kind != OPT_FLAG) {
            if (i + 1 >= argc) {
                fprintf(err, "replay: %s needs a value\n", a);
                return -1;
            }
            v = argv[++i];
        }
        unsigned char *field = (unsigned char *)o + opt->field;
        switch (opt->kind) {
        case OPT_HELP:
            return 1;
        case OPT_OPTIONS:
            if (read_options_file(v, o, err, depth) != 0) {
                return -1;
            }
            break;
        case OPT_FLAG:
            memcpy(field, &opt->value, sizeof opt->value);
            break;
        case OPT_PATH:
            memcpy(field, &v, sizeof v);
            break;
        case OPT_NUMBER:
            if (set_number(field, opt, v, err) != 0) {
                return -1;
            }
            break;
        default:
            if (opt->fn(o, a, v, err) != 0) {
                return -1;
            }
            break;
        }
    }
    return 0;
}

int hs_replay_parse_args(int argc, char **argv, hs_replay_opts_t *o, FILE *err)
{
    int rc = parse_tokens(argc - 1, argv + 1, o, err, 0);
    if (rc == 1) {
        return 1;
    }
    if (rc != 0) {
        return HS_EXIT_USAGE;
    }
    if (o->log_path == NULL) {
        fprintf(err, "replay: no log given (usage: host_sim replay LOG.csv [options]; --help)\n");
        return HS_EXIT_USAGE;
    }
    return 0;
}
