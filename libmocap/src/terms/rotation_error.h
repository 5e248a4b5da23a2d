/* rotation_error.h (internal): the orientation residual shared by the
 * sensor-placement term (eq. 4b) and the relative-orientation prior:
 *   e = Log( (q_a (x) q_off)^c (x) q_b ) / sigma
 * the rotation vector (rad, frame of q_b) from the predicted q_a (x) q_off
 * to q_b. Jacobians (ambient, lifted; any may be NULL), with E the
 * quaternion inside Log and Jr^{-1} = Jr^{-1}(Log E):  q_b: Jr^{-1} / sigma;
 * q_a: -Jr^{-1} R(q_b)^T R(q_a) / sigma; q_off (when it is a parameter, as
 * in self-calibration): -Jr^{-1} R(E)^T / sigma, since q_off (x) Exp(d) turns
 * E into Exp(-d) (x) E = E (x) Exp(-R(E)^T d). Returns 0 for non-finite
 * values. */
#ifndef MOCAP__ROTATION_ERROR_H
#define MOCAP__ROTATION_ERROR_H

int mocap__rotation_error(const double q_a[4], const double q_off[4], const double q_b[4], double sigma,
                          double residuals[3], double *jac_a, double *jac_b, double *jac_off, int want_jacobians);

#endif
