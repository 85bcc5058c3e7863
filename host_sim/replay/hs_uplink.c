/* SPDX-License-Identifier: Apache-2.0 */
/* hs_uplink: the replay's result as a magcal_save buffer for a target build
 * and as a C initialiser (see hs_uplink.h). */
#include "hs_uplink.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "magcal/magcal_version.h"
#include "magcal_persist.h"

#define HS_UPLINK_F32 4
#define HS_UPLINK_F64 8
/* A buffer of the largest model in float64, with room to spare. */
#define HS_UPLINK_CAP 2048u

/* The uplink options of the command (hs_uplink.h). */
static struct {
    const char *uplink_path;
    const char *c_init_path;
    int scalar;     /* bytes of the target's magcal_real_t */
    double norm_nT; /* the target's field_norm_nT, 0: the replay's */
} uo = {NULL, NULL, HS_UPLINK_F32, 0.0};

void hs_uplink_reset(void)
{
    uo.uplink_path = NULL;
    uo.c_init_path = NULL;
    uo.scalar = HS_UPLINK_F32;
    uo.norm_nT = 0.0;
}

int hs_uplink_option(const char *name, const char *v, FILE *err)
{
    if (strcmp(name, "--uplink") == 0) {
        uo.uplink_path = v;
    } else if (strcmp(name, "--c-init") == 0) {
        uo.c_init_path = v;
    } else if (strcmp(name, "--uplink-scalar") == 0) {
        if (strcmp(v, "float") == 0 || strcmp(v, "float32") == 0) {
            uo.scalar = HS_UPLINK_F32;
        } else if (strcmp(v, "double") == 0 || strcmp(v, "float64") == 0) {
            uo.scalar = HS_UPLINK_F64;
        } else {
            fprintf(err, "replay: --uplink-scalar '%s': must be float or double\n", v);
            return -1;
        }
    } else {
        char *end = NULL;
        const double x = strtod(v, &end);
        if (end == v || *end != '\0' || !isfinite(x) || x <= 0.0) {
            fprintf(err, "replay: --uplink-norm '%s': must be a positive number (nT)\n", v);
            return -1;
        }
        uo.norm_nT = x;
    }
    return 0;
}

void hs_uplink_help(FILE *out)
{
    fprintf(out, "\n"
                 "Ground to flight (docs/integration.md):\n"
                 "  --uplink FILE        write the final estimate and covariance as a magcal_save\n"
                 "                       buffer for the target build, to be given to magcal_restore\n"
                 "                       on board; the model and the duty lag are the replay's\n"
                 "  --uplink-scalar float|double\n"
                 "                       the target's magcal_real_t (default float)\n"
                 "  --uplink-norm N      the target's field_norm_nT (default: the replay's)\n"
                 "  --c-init FILE.h      write a C header with the calibration\n"
                 "                       (magcal_calibration_t) and its covariance\n");
}

/* The configuration hash of a float32 filter (src/magcal_save.c): model,
 * lag, scalar size and the float bits of field_norm_nT. */
static void meaning_f32(uint32_t model, uint32_t lag, float norm, magcal_persist_meaning_t *m)
{
    const uint32_t scalar = (uint32_t)sizeof(float);
    uint32_t h = MAGCAL_PERSIST_HASH_SEED;
    h = magcal_persist_hash(h, &model, (uint32_t)sizeof(model));
    h = magcal_persist_hash(h, &lag, (uint32_t)sizeof(lag));
    h = magcal_persist_hash(h, &scalar, (uint32_t)sizeof(scalar));
    h = magcal_persist_hash(h, &norm, (uint32_t)sizeof(norm));
    m->field_norm_mnT = (uint32_t)(norm * 1000.0f + 0.5f);
    m->duty_lag = lag;
    m->config_hash = h;
}

/* Bytes of the float filters' adaptation block with this scalar size
 * (src/magcal_persist.h). */
static uint32_t adapt_block_bytes(uint32_t scalar)
{
    return MAGCAL_PERSIST_ADAPT_WORDS * 4u + MAGCAL_PERSIST_ADAPT_REALS * scalar;
}

/* The float64 buffer b64 of n states as a float32 buffer into buf (the
 * adaptation block too: its words as they are, its scalars as float). */
static size_t reframe_f32(const uint8_t *b64, uint32_t n, uint32_t lag, double norm, uint8_t *buf, size_t cap)
{
    float x[MAGCAL_MAX_STATES];
    float m[MAGCAL_MAX_STATES * MAGCAL_MAX_STATES];
    float ad[MAGCAL_PERSIST_ADAPT_REALS];
    const uint8_t *blk = b64 + MAGCAL_PERSIST_HEADER_BYTES;
    for (uint32_t i = 0; i < MAGCAL_PERSIST_ADAPT_REALS; ++i) {
        double v;
        memcpy(&v, blk + MAGCAL_PERSIST_ADAPT_WORDS * 4u + i * sizeof v, sizeof v);
        ad[i] = (float)v;
    }
    const uint8_t *p = blk + adapt_block_bytes((uint32_t)sizeof(double));
    for (uint32_t i = 0; i < n; ++i) {
        double v;
        memcpy(&v, p, sizeof v);
        p += sizeof v;
        x[i] = (float)v;
    }
    for (uint32_t i = 0; i < n; ++i) {
        for (uint32_t j = 0; j <= i; ++j) {
            double v;
            memcpy(&v, p, sizeof v);
            p += sizeof v;
            m[i * n + j] = (float)v;
            m[j * n + i] = (float)v;
        }
    }
    const uint32_t used = magcal_persist_get_u32(p + MAGCAL_PERSIST_MEANING_BYTES);
    const uint32_t payload =
        adapt_block_bytes((uint32_t)sizeof(float)) + magcal_persist_estimate_bytes(n, (uint32_t)sizeof(float));
    uint8_t *q = NULL;
    if (magcal_persist_begin(buf, (uint32_t)cap, (uint8_t)n, HS_UPLINK_F32, payload, &q) != MAGCAL_OK) {
        return 0;
    }
    memcpy(q, blk, MAGCAL_PERSIST_ADAPT_WORDS * 4u);
    memcpy(q + MAGCAL_PERSIST_ADAPT_WORDS * 4u, ad, sizeof ad);
    q += adapt_block_bytes((uint32_t)sizeof(float));
    magcal_persist_meaning_t meaning;
    meaning_f32(n, lag, (float)norm, &meaning);
    q = magcal_persist_put_estimate(q, x, m, n, (uint32_t)sizeof(float), &meaning);
    magcal_persist_put_u32(q, used);
    magcal_persist_end(buf, payload);
    return magcal_persist_size(payload);
}

size_t hs_uplink_buffer(const hs_uplink_target_t *t, const magcal_config_t *base, const magcal_estimate_t *est,
                        const double *cov, uint8_t *buf, size_t cap, FILE *err)
{
    static magcal_filter_t f; /* large: off the stack */
    magcal_config_t cfg = *base;
    cfg.model = (magcal_model_t)t->model;
    cfg.duty_lag = (uint8_t)t->lag;
    cfg.field_norm_nT = t->field_norm_nT;
    magcal_status_t st = magcal_init(&f, &cfg);
    if (st != MAGCAL_OK) {
        fprintf(err, "replay: --uplink: the target configuration is refused: %s\n", magcal_status_str(st));
        return 0;
    }
    magcal_calibration_t cal;
    memcpy(cal.bias_nT, est->bias_nT, sizeof cal.bias_nT);
    memcpy(cal.D, est->D, sizeof cal.D);
    memcpy(cal.K_nT, est->K_nT, sizeof cal.K_nT);
    const uint32_t n = (uint32_t)t->model;
    st = magcal_load_covariance(&f, &cal, cov, n * n);
    if (st != MAGCAL_OK) {
        fprintf(err, "replay: --uplink: the target filter refuses the estimate: %s\n", magcal_status_str(st));
        return 0;
    }
    uint8_t b64[HS_UPLINK_CAP];
    uint32_t len = 0;
    st = magcal_save(&f, b64, (uint32_t)sizeof b64, &len);
    if (st != MAGCAL_OK) {
        fprintf(err, "replay: --uplink: magcal_save: %s\n", magcal_status_str(st));
        return 0;
    }
    if (t->scalar == HS_UPLINK_F32) {
        return reframe_f32(b64, n, t->lag, t->field_norm_nT, buf, cap);
    }
    if (len > cap) {
        return 0;
    }
    memcpy(buf, b64, len);
    return len;
}

/* Text safe inside a C comment. */
static void put_comment_text(FILE *f, const char *s)
{
    for (; *s != '\0'; ++s) {
        if (s[0] == '*' && s[1] == '/') {
            fputs("* ", f);
        } else if (*s == '\n' || *s == '\r') {
            fputc(' ', f);
        } else {
            fputc(*s, f);
        }
    }
}

static const char *det_name(hs_det_t d)
{
    return d == HS_DET_GOOD ? "determined" : (d == HS_DET_WEAK ? "weakly determined" : "not determined");
}

static void put_real(FILE *f, double v)
{
    fprintf(f, "(magcal_real_t)%.17g", v);
}

static int write_c_init(const char *path, const hs_replay_opts_t *o, const hs_replay_result_t *res)
{
    FILE *f = fopen(path, "w");
    if (f == NULL) {
        return -1;
    }
    const int n = res->model;
    fputs("/* SPDX-License-Identifier: Apache-2.0 */\n/* A magnetometer calibration from the ground, written by "
          "host_sim replay\n * (magcal ",
          f);
    fputs(magcal_version(), f);
    fputs(", host_sim " MAGCAL_VERSION_STRING ") from the log ", f);
    put_comment_text(f, o->log_path);
    fprintf(f, ",\n * samples from t = %.3f s to t = %.3f s (%.3f s): %zu given to the filter, %lu used.\n",
            res->t_first_s, res->t_last_s, res->t_last_s - res->t_first_s, res->samples,
            (unsigned long)res->counters.used);
    fprintf(f, " * %s, model %d, duty lag %d, field_norm_nT %.17g; converged: %s.\n",
            res->batch ? "batch TWOSTEP solution" : "filter estimate", n, res->lag, (double)res->cfg.field_norm_nT,
            res->converged ? "yes" : "no");
    fputs(" * Verdicts, per parameter (value, 1-sigma, determination):\n", f);
    for (int i = 0; i < n; ++i) {
        double sig = 0;
        const double v = hs_replay_state_value(&res->est, n, i, &sig);
        fprintf(f, " *   %-4s %.10g +/- %.4g: %s%s%s\n", hs_replay_state_name(n, i), v, sig, det_name(res->det[i]),
                res->inconsistent[i] ? ", forward and backward disagree" : "",
                res->implausible[i] ? ", outside the prior" : "");
    }
    fputs(" * Load it with magcal_load_covariance(&filt, &magcal_ground_cal, magcal_ground_cov,\n"
          " * MAGCAL_GROUND_N * MAGCAL_GROUND_N) into a filter of model MAGCAL_GROUND_MODEL. */\n",
          f);
    fputs("#ifndef MAGCAL_GROUND_CAL_H\n#define MAGCAL_GROUND_CAL_H\n\n#include \"magcal/magcal.h\"\n\n", f);
    fprintf(f, "#define MAGCAL_GROUND_MODEL MAGCAL_MODEL_%d\n#define MAGCAL_GROUND_N %du\n", n, n);
    fprintf(f, "#define MAGCAL_GROUND_DUTY_LAG %du\n", res->lag);
    fputs("\nstatic const magcal_calibration_t magcal_ground_cal = {\n    .bias_nT = {", f);
    for (int i = 0; i < 3; ++i) {
        fputs(i ? ", " : "", f);
        put_real(f, res->est.bias_nT[i]);
    }
    fputs("},\n    .D = {", f);
    for (int i = 0; i < 6; ++i) {
        fputs(i ? ", " : "", f);
        put_real(f, res->est.D[i]);
    }
    fputs("},\n    .K_nT = {", f);
    for (int r = 0; r < 3; ++r) {
        fputs(r ? ", {" : "{", f);
        for (int c = 0; c < 3; ++c) {
            fputs(c ? ", " : "", f);
            put_real(f, res->est.K_nT[r][c]);
        }
        fputs("}", f);
    }
    fputs("}};\n\n/* Covariance in physical units (nT, -, nT per duty), row-major, parameter order:\n *", f);
    for (int i = 0; i < n; ++i) {
        fprintf(f, " %s", hs_replay_state_name(n, i));
    }
    fputs(" */\nstatic const magcal_real_t magcal_ground_cov[", f);
    fprintf(f, "%d] = {\n", n * n);
    for (int i = 0; i < n; ++i) {
        fputs("    ", f);
        for (int j = 0; j < n; ++j) {
            put_real(f, res->cov[i * res->n_states + j]); /* the model block; terms are not uplinked */
            fputs(",", f);
            fputs(j + 1 < n ? " " : "\n", f);
        }
    }
    fputs("};\n\n#endif /* MAGCAL_GROUND_CAL_H */\n", f);
    return fclose(f) == 0 ? 0 : -1;
}

int hs_uplink_write(const hs_replay_opts_t *o, const hs_replay_result_t *res, FILE *err)
{
    if (uo.uplink_path != NULL) {
        const hs_uplink_target_t t = {uo.scalar, res->model, (uint32_t)res->lag,
                                      uo.norm_nT > 0.0 ? uo.norm_nT : (double)res->cfg.field_norm_nT};
        uint8_t buf[HS_UPLINK_CAP];
        /* the model's block of the covariance: the terms (issue 14) are not
         * in the uplink buffer yet (a warning says so) */
        static double cov[MAGCAL_MAX_STATES * MAGCAL_MAX_STATES];
        const int n = res->n_states, m = res->model;
        for (int i = 0; i < m; ++i) {
            for (int j = 0; j < m; ++j) {
                cov[i * m + j] = res->cov[i * n + j];
            }
        }
        magcal_config_t base = res->cfg;
        base.aux.terms = 0;
        if (n > m) {
            fprintf(err, "replay: warning: --uplink: the temperature/aux terms are left out of the buffer "
                         "(the model's %d states only)\n", m);
        }
        const size_t len = hs_uplink_buffer(&t, &base, &res->est, cov, buf, sizeof buf, err);
        if (len == 0) {
            return HS_EXIT_FILTER;
        }
        FILE *f = fopen(uo.uplink_path, "wb");
        const int ok = f != NULL && fwrite(buf, 1, len, f) == len;
        if (f == NULL || fclose(f) != 0 || !ok) {
            fprintf(err, "replay: cannot write %s\n", uo.uplink_path);
            return HS_EXIT_OUTPUT;
        }
        if (!o->quiet) {
            printf("  uplink buffer %s: %zu bytes, float%d, model %d, duty lag %d, field_norm_nT %g\n", uo.uplink_path,
                   len, t.scalar * 8, t.model, (int)t.lag, t.field_norm_nT * 1.0);
        }
    }
    if (uo.c_init_path != NULL) {
        if (write_c_init(uo.c_init_path, o, res) != 0) {
            fprintf(err, "replay: cannot write %s\n", uo.c_init_path);
            return HS_EXIT_OUTPUT;
        }
        if (!o->quiet) {
            printf("  C initialiser %s\n", uo.c_init_path);
        }
    }
    return HS_EXIT_OK;
}
