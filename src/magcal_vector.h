/* SPDX-License-Identifier: Apache-2.0 */
/* The vector measurement update of the float filter (src/magcal_vector.c),
 * called from the step (src/magcal_filter.c) when a sample comes with an
 * attitude (magcal_step_att) and MAGCAL_TERM_MISALIGN is on. */
#ifndef MAGCAL_VECTOR_H
#define MAGCAL_VECTOR_H

#include "magcal_adapt_int.h"
#include "magcal_float.h"

/* 1 if an attitude att (may be NULL) makes this filter's step a vector
 * update: att given and MAGCAL_TERM_MISALIGN enabled. */
int magcal_vector_wanted(const magcal_filter_t *f, const magcal_attitude_t *att);

/* The attitude checks: MAGCAL_OK or MAGCAL_REJ_ATTITUDE (quaternion not
 * finite or its norm not within MAGCAL_VEC_Q_NORM_TOL of 1, a sigma
 * negative, not finite or above MAGCAL_VEC_MAX_ATT_SIGMA_RAD, the reference
 * vector not finite or its magnitude outside [href_min_nT, href_max_nT]). */
magcal_status_t magcal_vector_check(const magcal_config_t *c, const magcal_attitude_t *att);

/* The vector update, in place of the magnitude update and with its
 * contract (src/magcal_filter.c, update): b the normalised reading, u the
 * acting duty, tin the term inputs, y0 the corrected field at the estimate,
 * u_alt the other lag's duty or NULL; fills ai (the innovation along the
 * field, for the self-checks) and r (innovation, nis); on MAGCAL_OK p_block
 * is the checksum of the new lower triangle of P. Keeps the across-field
 * misfit statistic (f->ad.att_fit). */
magcal_status_t magcal_vector_update(magcal_filter_t *f, const magcal_sample_t *s, const magcal_attitude_t *att,
                                     const magcal_real_t b[3], const magcal_real_t u[3], const magcal_term_in_t *tin,
                                     const magcal_real_t y0[3], const magcal_real_t *u_alt, magcal_adapt_in_t *ai,
                                     magcal_result_t *r, uint32_t p_block[2]);

/* After a vector step whose calibrated field r->b_cal_nT is valid:
 * r->residual_vec_nT = b_cal - M A H with the estimate after the step, and
 * MAGCAL_FLAG_VECTOR. */
void magcal_vector_report(const magcal_filter_t *f, const magcal_attitude_t *att, magcal_result_t *r);

/* The vector step as the step reaches it: magcal_step_att passes this
 * table, magcal_step none, so firmware that calls only magcal_step links
 * none of src/magcal_vector.c (about 3.5 KB on the Cortex-M4F). */
typedef struct magcal_vector_ops {
    int (*wanted)(const magcal_filter_t *f, const magcal_attitude_t *att);
    magcal_status_t (*check)(const magcal_config_t *c, const magcal_attitude_t *att);
    magcal_status_t (*update)(magcal_filter_t *f, const magcal_sample_t *s, const magcal_attitude_t *att,
                              const magcal_real_t b[3], const magcal_real_t u[3], const magcal_term_in_t *tin,
                              const magcal_real_t y0[3], const magcal_real_t *u_alt, magcal_adapt_in_t *ai,
                              magcal_result_t *r, uint32_t p_block[2]);
    void (*report)(const magcal_filter_t *f, const magcal_attitude_t *att, magcal_result_t *r);
} magcal_vector_ops_t;

/* magcal_vector_wanted, _check, _update and _report. */
extern const magcal_vector_ops_t magcal_vector_ops;

#endif /* MAGCAL_VECTOR_H */
