/* rotation_error.c: the orientation residual of rotation_error.h. */
#include <math.h>

#include "mocap/quat.h"
#include "mocap/vec3.h"
#include "terms/rotation_error.h"

int mocap__rotation_error(const double q_a[4], const double q_off[4], const double q_b[4], double sigma,
                          double residuals[3], double *jac_a, double *jac_b, double *jac_off,
                          int want_jacobians) {
  const double w = 1.0 / sigma;
  double qp[4], E[4], phi[3];
  mocap_quat_mul(q_a, q_off, qp);
  mocap_quat_conj(qp, qp);
  mocap_quat_mul(qp, q_b, E);
  mocap_quat_log(E, phi);
  for (int i = 0; i < 3; ++i) {
    residuals[i] = phi[i] * w;
    if (!isfinite(residuals[i])) return 0;
  }
  if (!want_jacobians) return 1;
  double Jri[9];
  mocap_so3_right_jacobian_inv(phi, Jri);
  for (int i = 0; i < 9; ++i) Jri[i] *= w;
  if (jac_b) mocap_quat_lift_jacobian(q_b, Jri, 3, jac_b);
  if (jac_a) {
    double Rb[9], Ra[9], A[9], M[9];
    mocap_quat_to_rotmat(q_b, Rb);
    mocap_quat_to_rotmat(q_a, Ra);
    mocap_mat3_tmul(Rb, Ra, A);
    mocap_mat3_mul(Jri, A, M);
    for (int i = 0; i < 9; ++i) M[i] = -M[i];
    mocap_quat_lift_jacobian(q_a, M, 3, jac_a);
  }
  if (jac_off) {
    double RE[9], M[9];
    mocap_quat_to_rotmat(E, RE);
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j) {
        double v = 0.0;
        for (int k = 0; k < 3; ++k) v += Jri[3 * i + k] * RE[3 * j + k]; /* Jri R(E)^T */
        M[3 * i + j] = -v;
      }
    mocap_quat_lift_jacobian(q_off, M, 3, jac_off);
  }
  return 1;
}
