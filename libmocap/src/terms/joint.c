/* joint.c: the joint-connection equality constraint of Kok, Hol & Schoen
 * (2014), eq. (3), with its analytic Jacobian. Touches nothing but its
 * arguments. */
#include <math.h>
#include <string.h>

#include "mocap/quat.h"
#include "mocap/terms.h"
#include "mocap/vec3.h"

static int all_finite(const double *x, int n) {
  for (int i = 0; i < n; ++i)
    if (!isfinite(x[i])) return 0;
  return 1;
}

/* Joint connection, eq. (3): segments B_m (parent) and B_n (child) meet at
 * joint k. Used as a constraint c = 0 (mocap_problem_add_constraint), so it
 * is not weighted.
 *
 * Blocks: 0 p_m = p^L_{B_m} (3, m)  1 q_m = q^{L B_m} (4)
 *         2 p_n = p^L_{B_n} (3, m)  3 q_n = q^{L B_n} (4)
 * Rows (3, m, L frame):
 *   c = p_m + R^{L B_m} r_m - p_n - R^{L B_n} r_n,
 * r_m, r_n the joint centre in the frames of B_m and B_n (m).
 * Jacobians: p_m: I;  q_m: -R_m [r_m]x;  p_n: -I;  q_n: R_n [r_n]x
 * (R Exp(d) r ~ R r - R [r]x d). Returns 0 for non-finite values. */
int mocap_term_joint_eval(void *user, double **params, double *residuals, double **jacobians) {
  const mocap_term_joint *t = (const mocap_term_joint *)user;
  static const int sizes[4] = {3, 4, 3, 4};
  if (!t || !params || !residuals) return 0;
  for (int i = 0; i < 4; ++i)
    if (!params[i] || !all_finite(params[i], sizes[i])) return 0;
  if (!all_finite(t->r_m, 3) || !all_finite(t->r_n, 3)) return 0;
  const double *pm = params[0], *qm = params[1], *pn = params[2], *qn = params[3];
  double Rm[9], Rn[9], am[3], an[3];
  mocap_quat_to_rotmat(qm, Rm);
  mocap_quat_to_rotmat(qn, Rn);
  mocap_mat3_mulv(Rm, t->r_m, am);
  mocap_mat3_mulv(Rn, t->r_n, an);
  for (int i = 0; i < 3; ++i) residuals[i] = pm[i] + am[i] - pn[i] - an[i];
  if (!all_finite(residuals, 3)) return 0;
  if (!jacobians) return 1;
  for (int k = 0; k < 2; ++k) {
    double *J = jacobians[2 * k];
    if (!J) continue;
    memset(J, 0, 9 * sizeof(double));
    J[0] = J[4] = J[8] = k == 0 ? 1.0 : -1.0;
  }
  double K[9], M[9];
  if (jacobians[1]) {
    mocap_mat3_skew(t->r_m, K);
    mocap_mat3_mul(Rm, K, M);
    for (int i = 0; i < 9; ++i) M[i] = -M[i];
    mocap_quat_lift_jacobian(qm, M, 3, jacobians[1]);
  }
  if (jacobians[3]) {
    mocap_mat3_skew(t->r_n, K);
    mocap_mat3_mul(Rn, K, M);
    mocap_quat_lift_jacobian(qn, M, 3, jacobians[3]);
  }
  return 1;
}
