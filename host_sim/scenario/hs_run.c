/* SPDX-License-Identifier: Apache-2.0 */
/* Scenario run: orbit, field, attitude, torquers and sensor, sample by sample;
 * the log CSV and truth JSON writers. */
#include <math.h>
#include <stdarg.h>
#include <stdlib.h>
#include <string.h>

#include "hs_orbit.h"
#include "hs_time.h"
#include "hs_rigid.h"
#include "hs_rng.h"
#include "hs_scenario.h"
#include "hs_vec.h"
#include "magcal/magcal_igrf.h"

#define HS_NT_TO_T 1e-9
/* Duties are rounded to the resolution they are printed with, so the log
 * holds exactly the duty the simulation used. */
#define HS_DUTY_RESOLUTION 1e-6
/* Independent PRNG streams of one seed */
#define HS_STREAM_NOISE 1u
#define HS_STREAM_DUTY 2u
#define HS_STREAM_FAULT 3u
/* Tolerance on sample times when comparing with event times (s) */
#define HS_TIME_EPS 1e-9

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

static double round_duty(double u)
{
    if (u > 1.0) {
        u = 1.0;
    } else if (u < -1.0) {
        u = -1.0;
    }
    return round(u / HS_DUTY_RESOLUTION) * HS_DUTY_RESOLUTION;
}

/* Field at t: orbit position, GMST, IGRF in ECEF, rotated to inertial. */
typedef struct {
    double r_i[3], r_e[3], h_e[3], h_i[3];
    double lat, lon, alt;
} hs_point_t;

static int field_at(const hs_scenario_t *sc, const hs_orbit_t *orb, double t_s, hs_point_t *p,
                    char *err, size_t errlen)
{
    double v[3];
    const double unix_s = sc->epoch_unix_s + t_s;
    hs_orbit_state(orb, t_s, p->r_i, v);
    const double gmst = hs_gmst_rad(unix_s);
    hs_inertial_to_ecef(gmst, p->r_i, p->r_e);
    hs_ecef_to_geodetic(p->r_e, &p->lat, &p->lon, &p->alt);
    magcal_igrf_field_t f;
    double year = 0.0;
    if (hs_unix_to_decimal_year(unix_s, &year) != 0) {
        set_err(err, errlen, "time out of range at t = %.3f s", t_s);
        return -1;
    }
    const magcal_igrf_status_t st = magcal_igrf_ecef(year, p->r_e, sc->igrf_degree, &f);
    if (st != MAGCAL_IGRF_OK) {
        set_err(err, errlen, "IGRF failed at t = %.3f s (year %.4f): %s", t_s, year, magcal_igrf_status_str(st));
        return -1;
    }
    for (int i = 0; i < 3; ++i) {
        p->h_e[i] = f.ecef_nT[i];
    }
    hs_ecef_to_inertial(gmst, p->h_e, p->h_i);
    return 0;
}

static int cmp_step(const void *a, const void *b)
{
    const double ta = ((const double *)a)[0], tb = ((const double *)b)[0];
    return (ta > tb) - (ta < tb);
}

static void bias_at(const hs_scenario_t *sc, const double steps[][4], double t, double out[3])
{
    /* b(t) = b0 + sum of the steps with t_j <= t + r (t - t0) for t > t0 */
    for (int i = 0; i < 3; ++i) {
        out[i] = sc->bias_nT[i];
    }
    for (int j = 0; j < sc->n_bias_steps; ++j) {
        if (t + HS_TIME_EPS >= steps[j][0]) {
            for (int i = 0; i < 3; ++i) {
                out[i] += steps[j][1 + i];
            }
        }
    }
    if (t > sc->drift_t0_s) {
        for (int i = 0; i < 3; ++i) {
            out[i] += sc->drift_nT_h[i] * (t - sc->drift_t0_s) / 3600.0;
        }
    }
}

static double norm3(const double v[3])
{
    return sqrt(hs_dot3(v, v));
}

int hs_scenario_run(const hs_scenario_t *sc, hs_sample_cb cb, void *ctx, hs_truth_t *truth_out,
                    char *err, size_t errlen)
{
    if (hs_scenario_validate(sc, err, errlen) != 0) {
        return -1;
    }
    hs_orbit_t orb;
    memset(&orb, 0, sizeof orb);
    orb.a_km = HS_RE_KM + sc->alt_km;
    orb.e = sc->ecc;
    orb.i_rad = sc->inc_deg * HS_DEG;
    orb.raan_rad = sc->raan_deg * HS_DEG;
    orb.argp_rad = sc->argp_deg * HS_DEG;
    orb.m0_rad = sc->ma0_deg * HS_DEG;
    orb.j2 = sc->j2;
    if (hs_orbit_init(&orb) != 0) {
        set_err(err, errlen, "orbit elements out of range");
        return -1;
    }

    double w0[3];
    if (sc->mode == HS_MODE_SLOW) {
        /* orbit rate: that of the argument of latitude, dM/dt + dargp/dt
         * (with J2 it differs from the two-body mean motion by ~0.1 %) */
        const double n = norm3(sc->slow_axis);
        const double rate = sc->slow_factor * (orb.m_dot + orb.argp_dot);
        for (int i = 0; i < 3; ++i) {
            w0[i] = sc->slow_axis[i] / n * rate;
        }
    } else {
        for (int i = 0; i < 3; ++i) {
            w0[i] = sc->rate0_deg_s[i] * HS_DEG;
        }
    }
    /* slow mode starts in the local orbital frame (x_b ~ velocity, y_b =
     * -orbit normal, z_b = nadir) turned by q0; elsewhere q0 is the attitude */
    double q_init[4];
    memcpy(q_init, sc->q0, sizeof q_init);
    if (sc->mode == HS_MODE_SLOW) {
        double r[3], v[3], h[3], lvlh[3][3], q_lvlh[4], q0n[4];
        hs_orbit_state(&orb, 0.0, r, v);
        hs_cross3(r, v, h);
        const double rn = norm3(r), hn = norm3(h);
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
    hs_rigid_t rb;
    if (hs_rigid_init(&rb, sc->inertia, q_init, w0) != 0) {
        set_err(err, errlen, "inertia must be positive definite and q0 non-zero");
        return -1;
    }

    double mis[3][3], ipd[3][3], ipd_inv[3][3];
    hs_scenario_misalignment(sc, mis);
    hs_sym3_from6(sc->D, ipd);
    for (int i = 0; i < 3; ++i) {
        ipd[i][i] += 1.0;
    }
    if (hs_mat3_inv(ipd, ipd_inv) != 0) {
        set_err(err, errlen, "I + D is singular");
        return -1;
    }
    double steps[HS_MAX_BIAS_STEPS][4];
    memcpy(steps, sc->bias_step, sizeof steps);
    qsort(steps, (size_t)sc->n_bias_steps, sizeof steps[0], cmp_step);

    hs_rng_t rng_noise, rng_duty, rng_fault;
    hs_rng_seed(&rng_noise, sc->seed, HS_STREAM_NOISE);
    hs_rng_seed(&rng_duty, sc->seed, HS_STREAM_DUTY);
    hs_rng_seed(&rng_fault, sc->seed, HS_STREAM_FAULT);

    const double dt = 1.0 / sc->rate_hz;
    const uint64_t n_samples = (uint64_t)ceil(sc->duration_s * sc->rate_hz - HS_TIME_EPS);
    int substeps = (int)ceil(dt / sc->att_step_s - HS_TIME_EPS);
    if (substeps < 1) {
        substeps = 1;
    }
    const double h_sub = dt / (double)substeps;

    hs_truth_t tr;
    memset(&tr, 0, sizeof tr);
    tr.href_min_nT = INFINITY;
    tr.href_max_nT = 0.0;
    tr.orbit_period_s = HS_TWO_PI / orb.n_rad_s;
    double sum_floor2 = 0.0, sum_eps2 = 0.0;

    double duty[3] = {0, 0, 0}, prev_duty[3] = {0, 0, 0}, next_duty[3] = {0, 0, 0};
    double next_pwm_t = 0.0;
    double bdot_prev[3] = {0, 0, 0};
    int bdot_have_prev = 0;

    hs_point_t cur, nxt;
    if (field_at(sc, &orb, 0.0, &cur, err, errlen) != 0) {
        return -1;
    }
    hs_sample_t s;
    for (uint64_t k = 0; k < n_samples; ++k) {
        const double t = (double)k * dt;
        memset(&s, 0, sizeof s);
        s.index = k;
        s.t_s = t;
        s.unix_s = sc->epoch_unix_s + t;
        hs_scn_format_utc(s.unix_s, s.utc, sizeof s.utc);

        /* duty commanded at this sample */
        switch (sc->mode) {
        case HS_MODE_TUMBLE:
        case HS_MODE_SLOW:
            duty[0] = duty[1] = duty[2] = 0.0;
            break;
        case HS_MODE_PWM:
            if (t + HS_TIME_EPS >= next_pwm_t) {
                for (int i = 0; i < 3; ++i) {
                    duty[i] = round_duty(sc->pwm_amplitude * (2.0 * hs_rng_uniform(&rng_duty) - 1.0));
                }
                next_pwm_t += sc->pwm_interval_s;
            }
            break;
        case HS_MODE_BDOT:
            memcpy(duty, next_duty, sizeof duty);
            break;
        }
        const double *u_eff = (sc->lag == 1) ? prev_duty : duty;

        double a[3][3];
        hs_rigid_attitude(&rb, a);
        hs_mat3_mul_vec(a, cur.h_i, s.h_body_nT);
        hs_mat3_mul_vec(mis, s.h_body_nT, s.h_sensor_nT);
        bias_at(sc, (const double(*)[4])steps, t, s.bias_nT);
        const double href = norm3(cur.h_e);

        /* B_raw = (I + D)^-1 (M A H + b + K u_eff + eps) */
        double y[3], ku[3], he[3];
        hs_mat3_mul_vec(sc->K_nT, u_eff, ku);
        for (int i = 0; i < 3; ++i) {
            s.eps_nT[i] = sc->noise_nT[i] * hs_rng_normal(&rng_noise);
            y[i] = s.h_sensor_nT[i] + s.bias_nT[i] + ku[i] + s.eps_nT[i];
            he[i] = s.h_sensor_nT[i] + s.eps_nT[i];
        }
        hs_mat3_mul_vec(ipd_inv, y, s.b_nT);

        /* faults: one draw each per sample, whatever the rates, so the
         * stream stays aligned when a rate changes */
        const double u_out = hs_rng_uniform(&rng_fault);
        double dir[3];
        for (int i = 0; i < 3; ++i) {
            dir[i] = hs_rng_normal(&rng_fault);
        }
        const double u_miss = hs_rng_uniform(&rng_fault);
        if (u_out < sc->outlier_rate) {
            const double dn = norm3(dir);
            for (int i = 0; i < 3; ++i) {
                s.b_nT[i] += sc->outlier_nT * dir[i] / dn;
            }
            s.outlier = 1;
        }
        /* the clipping level is the largest whole LSB within the range */
        const double clip = (sc->lsb_nT > 0.0) ? floor(sc->range_nT / sc->lsb_nT) * sc->lsb_nT : sc->range_nT;
        for (int i = 0; i < 3; ++i) {
            if (sc->lsb_nT > 0.0) {
                s.b_nT[i] = round(s.b_nT[i] / sc->lsb_nT) * sc->lsb_nT;
            }
            if (sc->range_nT > 0.0 && fabs(s.b_nT[i]) > clip) {
                s.b_nT[i] = copysign(clip, s.b_nT[i]);
                s.saturated = 1;
            }
        }
        s.missing = u_miss < sc->missing_rate;

        /* floor residual: |(I + D) B - b - K u_eff| - |H| and |M A H + eps| - |H| */
        s.floor_eps_nT = norm3(he) - href;
        if (!s.missing) {
            double cal[3];
            hs_mat3_mul_vec(ipd, s.b_nT, cal);
            for (int i = 0; i < 3; ++i) {
                cal[i] -= s.bias_nT[i] + ku[i];
            }
            s.floor_nT = norm3(cal) - href;
        } else {
            s.floor_nT = NAN;
        }
        const double measured[3] = {s.b_nT[0], s.b_nT[1], s.b_nT[2]};
        if (s.missing) {
            s.b_nT[0] = s.b_nT[1] = s.b_nT[2] = NAN;
        }

        memcpy(s.duty, duty, sizeof s.duty);
        memcpy(s.u_eff, u_eff, sizeof s.u_eff);
        s.href_nT = href;
        s.lat_deg = cur.lat;
        s.lon_deg = cur.lon;
        s.alt_km = cur.alt;
        memcpy(s.h_ecef_nT, cur.h_e, sizeof s.h_ecef_nT);
        memcpy(s.h_inertial_nT, cur.h_i, sizeof s.h_inertial_nT);
        memcpy(s.q, rb.q, sizeof s.q);
        memcpy(s.w_body_rad_s, rb.w, sizeof s.w_body_rad_s);
        memcpy(s.r_inertial_km, cur.r_i, sizeof s.r_inertial_km);
        memcpy(s.r_ecef_km, cur.r_e, sizeof s.r_ecef_km);

        tr.samples++;
        tr.missing += (uint64_t)s.missing;
        tr.outliers += (uint64_t)s.outlier;
        tr.saturated += (uint64_t)s.saturated;
        if (!s.missing && !s.outlier && !s.saturated) {
            tr.valid++;
            sum_floor2 += s.floor_nT * s.floor_nT;
            sum_eps2 += s.floor_eps_nT * s.floor_eps_nT;
        }
        if (href < tr.href_min_nT) {
            tr.href_min_nT = href;
        }
        if (href > tr.href_max_nT) {
            tr.href_max_nT = href;
        }
        memcpy(tr.bias_final_nT, s.bias_nT, sizeof tr.bias_final_nT);
        tr.rate_final_deg_s = norm3(rb.w) / HS_DEG;

        if (cb != NULL && cb(&s, ctx) != 0) {
            if (truth_out != NULL) {
                *truth_out = tr;
            }
            return 1;
        }

        /* B-dot for the next sample, from the measured field rate with the
         * torquer term removed (fraction bdot_comp of the true K u_eff):
         *   u_{k+1} = sat(-gain (B_k - B_{k-1}) / dt) */
        if (sc->mode == HS_MODE_BDOT) {
            if (!s.missing && !s.saturated && !s.outlier) {
                double bm[3];
                for (int i = 0; i < 3; ++i) {
                    bm[i] = measured[i] - sc->bdot_comp * ku[i];
                }
                if (bdot_have_prev) {
                    for (int i = 0; i < 3; ++i) {
                        next_duty[i] = round_duty(-sc->bdot_gain * (bm[i] - bdot_prev[i]) / dt);
                    }
                }
                memcpy(bdot_prev, bm, sizeof bdot_prev);
                bdot_have_prev = 1;
            } else {
                bdot_have_prev = 0; /* hold the duty until two good readings */
            }
        }

        /* attitude over [t, t + dt): coil dipole m = mtq_max * duty, field
         * linear between this sample and the next */
        if (k + 1 < n_samples) {
            if (field_at(sc, &orb, t + dt, &nxt, err, errlen) != 0) {
                return -1;
            }
            double m[3], h0[3], h1[3];
            for (int i = 0; i < 3; ++i) {
                m[i] = sc->mtq_max_Am2[i] * duty[i];
            }
            for (int j = 0; j < substeps; ++j) {
                const double f0 = (double)j / (double)substeps;
                const double f1 = (double)(j + 1) / (double)substeps;
                for (int i = 0; i < 3; ++i) {
                    h0[i] = HS_NT_TO_T * (cur.h_i[i] + f0 * (nxt.h_i[i] - cur.h_i[i]));
                    h1[i] = HS_NT_TO_T * (cur.h_i[i] + f1 * (nxt.h_i[i] - cur.h_i[i]));
                }
                hs_rigid_step(&rb, h_sub, m, h0, h1);
            }
            cur = nxt;
        }
        memcpy(prev_duty, duty, sizeof prev_duty);
    }
    tr.noise_floor_nT = tr.valid > 0 ? sqrt(sum_floor2 / (double)tr.valid) : 0.0;
    tr.noise_floor_eps_nT = tr.valid > 0 ? sqrt(sum_eps2 / (double)tr.valid) : 0.0;
    if (truth_out != NULL) {
        *truth_out = tr;
    }
    return 0;
}

/* ---------------------------------------------------------------------- */
/* Writers                                                                  */

static int write_row(const hs_sample_t *s, void *ctx)
{
    FILE *f = (FILE *)ctx;
    fprintf(f, "%.6f,", s->t_s);
    if (s->missing) {
        fputs(",,,", f);
    } else {
        fprintf(f, "%.4f,%.4f,%.4f,", s->b_nT[0], s->b_nT[1], s->b_nT[2]);
    }
    fprintf(f, "%.6f,%.6f,%.6f,%.4f,%.8f,%.8f,%.6f,%s\n", s->duty[0], s->duty[1], s->duty[2],
            s->href_nT, s->lat_deg, s->lon_deg, s->alt_km, s->utc);
    return ferror(f) ? 1 : 0;
}

static void json_vec(FILE *f, const double *v, int n)
{
    fputc('[', f);
    for (int i = 0; i < n; ++i) {
        fprintf(f, "%s%.10g", i ? ", " : "", v[i]);
    }
    fputc(']', f);
}

static void json_str(FILE *f, const char *s)
{
    fputc('"', f);
    for (; *s != '\0'; ++s) {
        const unsigned char c = (unsigned char)*s;
        if (c == '"' || c == '\\') {
            fprintf(f, "\\%c", c);
        } else if (c < 0x20) {
            fprintf(f, "\\u%04x", c);
        } else {
            fputc(c, f);
        }
    }
    fputc('"', f);
}

int hs_scenario_write_truth_json(const hs_scenario_t *sc, const hs_truth_t *tr, FILE *f)
{
    double mis[3][3];
    hs_scenario_misalignment(sc, mis);
    double steps[HS_MAX_BIAS_STEPS][4];
    memcpy(steps, sc->bias_step, sizeof steps);
    qsort(steps, (size_t)sc->n_bias_steps, sizeof steps[0], cmp_step);

    fprintf(f, "{\n  \"format\": \"magcal-scenario-truth-1\",\n  \"scenario\": ");
    json_str(f, sc->name);
    fprintf(f, ",\n  \"file\": ");
    json_str(f, sc->source);
    fprintf(f, ",\n  \"seed\": %llu,\n  \"mode\": \"%s\",\n", (unsigned long long)sc->seed,
            hs_mode_name(sc->mode));
    fprintf(f, "  \"rate_hz\": %.10g,\n  \"duration_s\": %.10g,\n  \"epoch\": ", sc->rate_hz, sc->duration_s);
    json_str(f, sc->epoch);
    fprintf(f, ",\n  \"samples\": %llu,\n  \"valid_samples\": %llu,\n", (unsigned long long)tr->samples,
            (unsigned long long)tr->valid);
    fprintf(f, "  \"missing_samples\": %llu,\n  \"outlier_samples\": %llu,\n  \"saturated_samples\": %llu,\n",
            (unsigned long long)tr->missing, (unsigned long long)tr->outliers,
            (unsigned long long)tr->saturated);
    fprintf(f, "  \"bias_nT\": ");
    json_vec(f, sc->bias_nT, 3);
    fprintf(f, ",\n  \"D\": ");
    json_vec(f, sc->D, 6);
    fprintf(f, ",\n  \"K_nT\": [");
    for (int i = 0; i < 3; ++i) {
        fprintf(f, "%s", i ? ", " : "");
        json_vec(f, sc->K_nT[i], 3);
    }
    fprintf(f, "],\n  \"lag\": %d,\n  \"noise_nT\": ", sc->lag);
    json_vec(f, sc->noise_nT, 3);
    fprintf(f, ",\n  \"lsb_nT\": %.10g,\n  \"range_nT\": %.10g,\n", sc->lsb_nT, sc->range_nT);
    fprintf(f, "  \"misalignment_deg\": ");
    json_vec(f, sc->misalign_deg, 3);
    fprintf(f, ",\n  \"misalignment_matrix\": [");
    for (int i = 0; i < 3; ++i) {
        fprintf(f, "%s", i ? ", " : "");
        json_vec(f, mis[i], 3);
    }
    fprintf(f, "],\n  \"bias_steps\": [");
    for (int j = 0; j < sc->n_bias_steps; ++j) {
        fprintf(f, "%s{\"t_s\": %.10g, \"delta_nT\": ", j ? ", " : "", steps[j][0]);
        json_vec(f, &steps[j][1], 3);
        fputc('}', f);
    }
    fprintf(f, "],\n  \"bias_drift\": {\"t0_s\": %.10g, \"rate_nT_per_h\": ", sc->drift_t0_s);
    json_vec(f, sc->drift_nT_h, 3);
    fprintf(f, "},\n  \"bias_final_nT\": ");
    json_vec(f, tr->bias_final_nT, 3);
    fprintf(f, ",\n  \"outlier_rate\": %.10g,\n  \"outlier_size_nT\": %.10g,\n  \"missing_rate\": %.10g,\n",
            sc->outlier_rate, sc->outlier_nT, sc->missing_rate);
    fprintf(f, "  \"noise_floor_nT\": %.6f,\n  \"noise_floor_eps_nT\": %.6f,\n", tr->noise_floor_nT,
            tr->noise_floor_eps_nT);
    fprintf(f, "  \"href_min_nT\": %.4f,\n  \"href_max_nT\": %.4f,\n", tr->href_min_nT, tr->href_max_nT);
    fprintf(f, "  \"orbit\": {\"alt_km\": %.10g, \"ecc\": %.10g, \"inc_deg\": %.10g, \"raan_deg\": %.10g, "
               "\"argp_deg\": %.10g, \"ma0_deg\": %.10g, \"j2\": %d, \"period_s\": %.6f, \"igrf_degree\": %d},\n",
            sc->alt_km, sc->ecc, sc->inc_deg, sc->raan_deg, sc->argp_deg, sc->ma0_deg, sc->j2,
            tr->orbit_period_s, sc->igrf_degree);
    fprintf(f, "  \"attitude\": {\"inertia_kg_m2\": ");
    json_vec(f, sc->inertia, 6);
    fprintf(f, ", \"q0\": ");
    json_vec(f, sc->q0, 4);
    fprintf(f, ", \"rate0_deg_s\": ");
    json_vec(f, sc->rate0_deg_s, 3);
    fprintf(f, ", \"att_step_s\": %.10g, \"mtq_max_Am2\": ", sc->att_step_s);
    json_vec(f, sc->mtq_max_Am2, 3);
    fprintf(f, ", \"rate_final_deg_s\": %.6f}\n}\n", tr->rate_final_deg_s);
    return ferror(f) ? -1 : 0;
}

int hs_scenario_write(const hs_scenario_t *sc, const char *log_path, const char *truth_path,
                      hs_truth_t *truth_out, char *err, size_t errlen)
{
    FILE *log = NULL;
    if (log_path != NULL) {
        log = fopen(log_path, "w");
        if (log == NULL) {
            set_err(err, errlen, "%s: cannot open for writing", log_path);
            return -1;
        }
        fprintf(log, "# host_sim generate: scenario '%s', file '%s', seed %llu, mode %s\n", sc->name,
                sc->source, (unsigned long long)sc->seed, hs_mode_name(sc->mode));
        fprintf(log, "# b in nT (sensor frame, raw), u duty [-1,1], href |IGRF| nT, lat/lon geodetic deg, alt km (WGS84)\n");
        fprintf(log, "t,bx,by,bz,ux,uy,uz,href,lat,lon,alt,utc\n");
    }
    hs_truth_t tr;
    const int rc = hs_scenario_run(sc, log != NULL ? write_row : NULL, log, &tr, err, errlen);
    if (log != NULL) {
        const int bad = ferror(log);
        if (fclose(log) != 0 || bad || rc == 1) {
            set_err(err, errlen, "%s: write error", log_path);
            return -1;
        }
    }
    if (rc != 0) {
        return -1;
    }
    if (truth_path != NULL) {
        FILE *f = fopen(truth_path, "w");
        if (f == NULL) {
            set_err(err, errlen, "%s: cannot open for writing", truth_path);
            return -1;
        }
        const int wr = hs_scenario_write_truth_json(sc, &tr, f);
        if (fclose(f) != 0 || wr != 0) {
            set_err(err, errlen, "%s: write error", truth_path);
            return -1;
        }
    }
    if (truth_out != NULL) {
        *truth_out = tr;
    }
    return 0;
}
