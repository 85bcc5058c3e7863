/* SPDX-License-Identifier: Apache-2.0 */
/* hs_replay_vbatch: --batch with an attitude (issue 15): the vector batch
 * (magcal_vbatch.h, float64 build) over the rows of the log that carry an
 * attitude, then re-solved without the samples beyond the filter's gate,
 * as the magnitude batch of host_sim/batch does (HS_BATCH_GATE_PASSES). */
#include <math.h>
#include <string.h>

#include "hs_batch.h"
#include "hs_replay.h"
#include "hs_vec.h"

/* The gate of a re-solve: a sample whose residual e = (I + D) B - b - K u
 * - M R(q) H has a component with e_i^2 / v_i above the filter's gate_nis
 * is left out, v_i = s_i^2 + (2/3) sigma_att^2 |H|^2: the sensor noise and
 * the attitude error across the field averaged over the axes (the weight
 * of magcal_vbatch.h). */
#define HS_VB_ATT_SHARE (2.0 / 3.0)

/* R(q) v, q = (w, x, y, z) scalar first, v_body = R(q) v_ref, divided by |q|^2
 * (attitude.md: R = (w^2 - |u|^2) I + 2 u u^T + 2 w [u x]). */
static void quat_rotate(const double q[4], const double v[3], double out[3])
{
    const double w = q[0], u[3] = {q[1], q[2], q[3]};
    const double n2 = w * w + u[0] * u[0] + u[1] * u[1] + u[2] * u[2];
    const double uu = u[0] * u[0] + u[1] * u[1] + u[2] * u[2];
    const double uv = u[0] * v[0] + u[1] * v[1] + u[2] * v[2];
    const double c[3] = {u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0]};
    for (int i = 0; i < 3; ++i) {
        out[i] = ((w * w - uu) * v[i] + 2.0 * uv * u[i] - 2.0 * w * c[i]) / n2;
    }
}

/* Whether the sample of row k (with u the duty that acted) is beyond the
 * gate with the solution v. */
static int beyond_gate(const magcal_config_t *cfg, const magcal_vbatch_result_t *v, const hs_log_row_t *row,
                       const double u[3])
{
    double ah[3], mah[3], ipd[3][3], d6[6];
    for (int i = 0; i < 6; ++i) {
        d6[i] = (double)v->D[i];
    }
    hs_sym3_from6(d6, ipd);
    quat_rotate(row->q_att, row->h_vec_nT, ah);
    const double s_att2 = (row->att_sigma_rad[0] * row->att_sigma_rad[0] + row->att_sigma_rad[1] * row->att_sigma_rad[1] +
                           row->att_sigma_rad[2] * row->att_sigma_rad[2]) / 3.0;
    const double h2 = ah[0] * ah[0] + ah[1] * ah[1] + ah[2] * ah[2];
    for (int i = 0; i < 3; ++i) {
        mah[i] = (double)v->M[i][0] * ah[0] + (double)v->M[i][1] * ah[1] + (double)v->M[i][2] * ah[2];
    }
    for (int i = 0; i < 3; ++i) {
        double e = row->b_nT[i] - (double)v->bias_nT[i] - mah[i];
        for (int j = 0; j < 3; ++j) {
            e += ipd[i][j] * row->b_nT[j] - (double)v->K_nT[i][j] * u[j];
        }
        const double s = (double)cfg->sensor_noise_nT[i];
        if (e * e > (double)cfg->gate_nis * (s * s + HS_VB_ATT_SHARE * s_att2 * h2)) {
            return 1;
        }
    }
    return 0;
}

/* One pass: every row with an attitude into vb (prev: the solution whose
 * gate leaves samples out, or NULL). The count left out in *gated. */
static int accumulate(const magcal_config_t *cfg, hs_store_t *rows, magcal_vbatch_t *vb,
                      const magcal_vbatch_result_t *prev, size_t *gated)
{
    magcal_vbatch_config_t vc;
    (void)magcal_vbatch_config_default(&vc);
    vc.with_k = cfg->model != MAGCAL_MODEL_9;
    vc.field_norm_nT = cfg->field_norm_nT;
    /* the isotropic sensor sigma of the batch: the RMS of the three */
    const magcal_real_t *sn = cfg->sensor_noise_nT;
    vc.sensor_noise_nT = (magcal_real_t)sqrt((double)(sn[0] * sn[0] + sn[1] * sn[1] + sn[2] * sn[2]) / 3.0);
    vc.sensor_range_nT = cfg->sensor_range_nT;
    if (magcal_vbatch_init(vb, &vc) != MAGCAL_OK) {
        return -1;
    }
    *gated = 0;
    double prev_duty[3] = {NAN, NAN, NAN};
    for (size_t k = 0; k < rows->n; ++k) {
        const hs_log_row_t *row = hs_store_get(rows, k);
        if (row == NULL) {
            return -1;
        }
        double u[3];
        memcpy(u, cfg->duty_lag == 1 ? prev_duty : row->duty, sizeof u);
        memcpy(prev_duty, row->duty, sizeof prev_duty);
        if (isnan(row->q_att[0])) {
            continue;
        }
        if (!vc.with_k) {
            u[0] = u[1] = u[2] = 0.0;
        }
        if (prev != NULL && beyond_gate(cfg, prev, row, u)) {
            ++*gated;
            continue;
        }
        magcal_real_t b[3], du[3], q[4], h[3];
        for (int i = 0; i < 3; ++i) {
            b[i] = (magcal_real_t)row->b_nT[i];
            du[i] = (magcal_real_t)u[i];
            h[i] = (magcal_real_t)row->h_vec_nT[i];
        }
        for (int i = 0; i < 4; ++i) {
            q[i] = (magcal_real_t)row->q_att[i];
        }
        const double *sa = row->att_sigma_rad;
        const magcal_real_t s_iso = (magcal_real_t)sqrt((sa[0] * sa[0] + sa[1] * sa[1] + sa[2] * sa[2]) / 3.0);
        (void)magcal_vbatch_add(vb, b, du, q, s_iso, h); /* a refused sample (saturated, NaN) counts for nothing */
    }
    return 0;
}

int hs_replay_vbatch(const magcal_config_t *cfg, hs_store_t *rows, magcal_vbatch_result_t *out, size_t *gated,
                     magcal_status_t *status)
{
    static magcal_vbatch_t vb; /* a few kB: off the stack */
    static magcal_vbatch_result_t prev;
    *gated = 0;
    if (accumulate(cfg, rows, &vb, NULL, gated) != 0) {
        *status = MAGCAL_ERR_NOT_INIT;
        return -1;
    }
    *status = magcal_vbatch_solve(&vb, out);
    for (int pass = 0; *status == MAGCAL_OK && pass < HS_BATCH_GATE_PASSES; ++pass) {
        prev = *out;
        size_t n_gated = 0;
        if (accumulate(cfg, rows, &vb, &prev, &n_gated) != 0) {
            *status = MAGCAL_ERR_NOT_INIT;
            return -1;
        }
        const magcal_status_t st = magcal_vbatch_solve(&vb, out);
        if (st != MAGCAL_OK) {
            *out = prev; /* the gate left too little: keep the solution before it */
            break;
        }
        *gated = n_gated;
        if (n_gated == 0) {
            break;
        }
    }
    return *status == MAGCAL_OK ? 0 : -1;
}
