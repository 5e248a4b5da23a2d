/* preint_internal.h (internal): the parts of the pre-integration shared by
 * the RK4 path on gyroscope/accelerometer samples (preint.c) and the path on
 * device increments dq/dv (deltas.c). Contract of both in mocap/preint.h,
 * method in docs/preintegration.md. */
#ifndef MOCAP__PREINT_INTERNAL_H
#define MOCAP__PREINT_INTERNAL_H

/* P <- A P A^T + Q for the 9x9 error-state covariance [dtheta, dv, dp]
 * (row-major). */
void mocap__preint_cov_propagate(double P[81], const double A[81], const double Q[81]);

/* Writes the 3x3 block M at block position (bi, bj) of a 9x9 matrix. */
void mocap__preint_put_block(double A[81], int bi, int bj, const double M[9]);

#endif
