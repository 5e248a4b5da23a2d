/* preint_internal.h (internal): the parts of the pre-integration shared by
 * the RK4 path on gyroscope/accelerometer samples (preint.c) and the path on
 * device increments dq/dv (deltas.c). Contract of both in mocap/preint.h,
 * method in docs/preintegration.md. */
#ifndef MOCAP__PREINT_INTERNAL_H
#define MOCAP__PREINT_INTERNAL_H

#include <stddef.h>

#include "mocap/preint.h"

/* The checks both entry points make before reading the data: the options
 * (mocap_preint_options_validate), the whole ratio k = f_imu / f_opt
 * (mocap_preint_ratio) and at least k + 1 samples. Sets *k (0 on error). */
int mocap__preint_setup(const mocap_preint_options *opt, size_t n_samples, size_t *k, mocap_error *err);

/* A result of (n_samples - 1) / k zeroed intervals with k and the bias at
 * linearisation (opt->gyro_bias) set; MOCAP_E_NOMEM leaves *out untouched. */
int mocap__preint_new(const mocap_preint_options *opt, size_t k, size_t n_samples, mocap_preint **out,
                      mocap_error *err);

/* 1 if both noise densities are > 0: then the covariance is propagated. */
int mocap__preint_with_cov(const mocap_preint_options *opt);

/* Stores one interval of k steps of length h: the increments q (sign chosen
 * so that w >= 0), v, p, the bias Jacobians, and the covariance P
 * symmetrised into cov (81, the interval's slot of mocap_preint.cov), or
 * none (cov left as it is) when P is NULL. */
void mocap__preint_interval_finish(mocap_preint_interval *iv, double *cov, size_t k, double h, const double q[4],
                                   const double v[3], const double p[3], const double Jq[9], const double Jv[9],
                                   const double Jp[9], const double P[81]);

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
