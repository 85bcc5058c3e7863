/* SPDX-License-Identifier: Apache-2.0 */
/* Rigid-body attitude dynamics of the scenario generator.
 *
 * State: quaternion q (scalar first) rotating body vectors into the
 * inertial frame (v_I = R(q) v_B; the attitude matrix inertial -> body is
 * A = R(q)^T) and the body angular rate w (rad/s, body frame).
 *
 *   dq/dt = 1/2 q * (0, w)
 *   J dw/dt = tau - w x (J w),   tau = m x B_body,   B_body = A H_I
 *
 * integrated with classical RK4 at a fixed step; m is the torquer dipole
 * (A m^2, body axes) and H_I the field in the inertial frame (T), taken as
 * linear in time over the step. The quaternion is renormalised after each
 * step. */
#ifndef HS_RIGID_H
#define HS_RIGID_H

typedef struct {
    double J[3][3];    /* inertia matrix, kg m^2 */
    double Jinv[3][3];
    double q[4];
    double w[3];
} hs_rigid_t;

/* inertia6 = J11 J22 J33 J12 J13 J23 (matrix entries, kg m^2); q0 is
 * normalised here. Returns 0, or -1 if J is not positive definite or q0 is zero. */
int hs_rigid_init(hs_rigid_t *rb, const double inertia6[6], const double q0[4], const double w0[3]);

/* One RK4 step of dt seconds with dipole m_body (held) and inertial field
 * h0_T at the start of the step, h1_T at its end. */
void hs_rigid_step(hs_rigid_t *rb, double dt, const double m_body_Am2[3], const double h0_T[3],
                   const double h1_T[3]);

/* Angular momentum in the inertial frame, R(q) J w (kg m^2/s). */
void hs_rigid_momentum_inertial(const hs_rigid_t *rb, double l_out[3]);
/* Rotational kinetic energy 1/2 w^T J w (J). */
double hs_rigid_energy(const hs_rigid_t *rb);
/* Attitude matrix inertial -> body (A = R(q)^T). */
void hs_rigid_attitude(const hs_rigid_t *rb, double a_out[3][3]);

#endif
