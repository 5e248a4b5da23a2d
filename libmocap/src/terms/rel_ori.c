/* rel_ori.c: a prior on the relative orientation of two segments (our
 * addition to Kok, Hol & Schoen 2014), with its analytic Jacobian. It keeps
 * segments without a sensor determined. Touches nothing but its arguments. */
#include <math.h>

#include "mocap/quat.h"
#include "mocap/terms.h"
#include "mocap/vec3.h"

static int all_finite(const double *x, int n) {
  for (int i = 0; i < n; ++i)
    if (!isfinite(x[i])) return 0;
  return 1;
}

/* Relative orientation prior (no paper equation; the form of eq. (4b)).
 *
 * Blocks: 0 q_m = q^{L B_m} (4)   1 q_n = q^{L B_n} (4)
 * Residuals (3): e = Log( q_rel^c (x) q_m^c (x) q_n ) / sigma, the rotation
 * vector (rad, in frame B_n) from the expected q^{B_m B_n} = q_rel to the
 * actual one, over sigma (rad).
 * Jacobians, with E the quaternion inside Log and Jr^{-1} = Jr^{-1}(Log E):
 *   q_n: Jr^{-1} / sigma
 *   q_m: -Jr^{-1} R(q_n)^T R(q_m) / sigma
 * since q_m (x) Exp(d) turns E into E (x) Exp(-R_n^T R_m d). Returns 0 for
 * sigma <= 0 or non-finite values. */
int mocap_term_rel_ori_eval(void *user, double **params, double *residuals, double **jacobians) {
  const mocap_term_rel_ori *t = (const mocap_term_rel_ori *)user;
  if (!t || !params || !residuals || !params[0] || !params[1]) return 0;
  if (!(t->sigma > 0.0) || !isfinite(t->sigma) || !all_finite(t->q_rel, 4)) return 0;
  if (!all_finite(params[0], 4) || !all_finite(params[1], 4)) return 0;
  const double *qm = params[0], *qn = params[1];
  const double w = 1.0 / t->sigma;
  double a[4], b[4], E[4], phi[3];
  mocap_quat_conj(t->q_rel, a);
  mocap_quat_conj(qm, b);
  mocap_quat_mul(a, b, E);
  mocap_quat_mul(E, qn, E);
  mocap_quat_log(E, phi);
  for (int i = 0; i < 3; ++i) residuals[i] = phi[i] * w;
  if (!all_finite(residuals, 3)) return 0;
  if (!jacobians) return 1;
  double Jri[9];
  mocap_so3_right_jacobian_inv(phi, Jri);
  for (int i = 0; i < 9; ++i) Jri[i] *= w;
  if (jacobians[1]) mocap_quat_lift_jacobian(qn, Jri, 3, jacobians[1]);
  if (jacobians[0]) {
    double Rm[9], Rn[9], A[9], M[9];
    mocap_quat_to_rotmat(qm, Rm);
    mocap_quat_to_rotmat(qn, Rn);
    mocap_mat3_tmul(Rn, Rm, A);
    mocap_mat3_mul(Jri, A, M);
    for (int i = 0; i < 9; ++i) M[i] = -M[i];
    mocap_quat_lift_jacobian(qm, M, 3, jacobians[0]);
  }
  return 1;
}
