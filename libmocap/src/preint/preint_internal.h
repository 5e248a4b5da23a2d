/* preint_internal.h (internal): the parts of the pre-integration shared by
 * the RK4 path on gyroscope/accelerometer samples (preint.c) and the path on
 * device increments dq/dv (deltas.c). Contract of both in mocap/preint.h,
 * method in docs/preintegration.md. */
#ifndef MOCAP__PREINT_INTERNAL_H
#define MOCAP__PREINT_INTERNAL_H

/* One step of length h (s) of the bias Jacobians J_q, J_v, J_p (3x3, in S_t;
 * s, m/s per rad/s, m per rad/s) and, if with_cov, of the 9x9
 * error-state covariance P of [dtheta, dv, dp], for a constant rate over the
 * step (Forster et al. 2017 appendix, second-order Simpson-type rule; the
 * equations stand above the definition in preint.c).
 *   q    the increment Dq at the start of the step, [w,x,y,z]
 *   qe   the rotation over the step, = Exp(phi)
 *   phi  the rotation vector over the step (rad; the bias-corrected rate times h)
 *   f0, fm, f1  specific force in the body frame at s = 0, h/2, h (m/s^2)
 *   sg2, sa2    squared gyroscope/accelerometer noise densities
 * Jq, Jv, Jp and P are updated in place. */
void mocap__preint_step(const double q[4], const double qe[4], const double phi[3], const double f0[3],
                        const double fm[3], const double f1[3], double h, double sg2, double sa2, int with_cov,
                        double Jq[9], double Jv[9], double Jp[9], double P[81]);

#endif
