/* SPDX-License-Identifier: Apache-2.0 */
/* hs_batch over the rows of a replay log (hs_log.h of host_sim/replay). */
#define HS_BATCH_WITH_LOG 1
#include "hs_batch.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

int hs_batch_run_log(const magcal_config_t *cfg, const magcal_batch_options_t *opts, const hs_log_t *log,
                     hs_batch_result_t *res)
{
    magcal_sample_t *s = calloc(log->n > 0 ? log->n : 1, sizeof(*s));
    if (s == NULL) {
        memset(res, 0, sizeof(*res));
        res->status = MAGCAL_ERR_NULL;
        return -1;
    }
    for (size_t k = 0; k < log->n; ++k) {
        const hs_log_row_t *row = &log->rows[k];
        s[k].t_us = row->t_us;
        for (int i = 0; i < 3; ++i) {
            s[k].b_nT[i] = (magcal_real_t)row->b_nT[i];
            s[k].duty[i] = (magcal_real_t)row->duty[i];
        }
        s[k].href_nT = (magcal_real_t)row->href_nT;
        s[k].href_sigma_nT = (magcal_real_t)row->href_sigma_nT;
    }
    const int rc = hs_batch_run(cfg, opts, s, log->n, res);
    free(s);
    return rc;
}

int hs_crb_log(const hs_crb_model_t *m, int lag, const double *x, const hs_log_t *log, double *sigma_out,
               double *fisher_out)
{
    const int n = m->model;
    hs_crb_sample_t *s = calloc(log->n > 0 ? log->n : 1, sizeof(*s));
    double j[HS_CRB_MAX_N * HS_CRB_MAX_N];
    if (s == NULL || n < 9 || n > HS_CRB_MAX_N) {
        free(s);
        return -1;
    }
    size_t cnt = 0;
    for (size_t k = 0; k < log->n; ++k) {
        const hs_log_row_t *row = &log->rows[k];
        hs_crb_sample_t *c = &s[cnt];
        memcpy(c->b_nT, row->b_nT, sizeof c->b_nT);
        if (n == 9) {
            memset(c->u_eff, 0, sizeof c->u_eff);
        } else if (lag == 1) {
            if (k == 0) {
                continue;
            }
            memcpy(c->u_eff, log->rows[k - 1].duty, sizeof c->u_eff);
        } else {
            memcpy(c->u_eff, row->duty, sizeof c->u_eff);
        }
        c->href_nT = row->href_nT;
        c->href_sigma_nT = row->href_sigma_nT;
        cnt++;
    }
    int rc = hs_crb_fisher(m, x, s, cnt, j, NULL);
    if (rc == 0) {
        rc = hs_crb_bound_observable(j, n, sigma_out, NULL);
    }
    if (rc == 0 && fisher_out != NULL) {
        memcpy(fisher_out, j, (size_t)(n * n) * sizeof(double));
    }
    free(s);
    return rc;
}
