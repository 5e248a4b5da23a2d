/* placement.c: the sensor-on-segment cost terms of Kok, Hol & Schoen (2014),
 * eq. (4a) (position) and (4b) (orientation), with analytic Jacobians.
 * Touches nothing but its arguments. */
#include <math.h>
#include <string.h>

#include "mocap/quat.h"
#include "mocap/terms.h"
#include "terms/rotation_error.h"
#include "mocap/vec3.h"

static int all_finite(const double *x, int n) {
  for (int i = 0; i < n; ++i)
    if (!isfinite(x[i])) return 0;
  return 1;
}

/* Sensor position on its segment, eq. (4a).
 *
 * Blocks: 0 p_S = p^L_S (3, m)   1 p_B = p^L_B (3, m)   2 q_B = q^{LB} (4)
 * Residuals (3, dimensionless): e = (p_S - p_B - R^{LB} r_S^B) / sigma, with
 * r_S^B = offset the sensor's position in the segment frame B (m) and sigma
 * the soft-tissue standard deviation (m).
 * Jacobians: p_S: I / sigma;  p_B: -I / sigma;  q_B: R^{LB} [r]x / sigma
 * (R (x) Exp(d) r ~ R r - R [r]x d). Returns 0 for sigma <= 0 or non-finite
 * values. */
int mocap_term_placement_pos_eval(void *user, double **params, double *residuals, double **jacobians) {
  const mocap_term_placement_pos *t = (const mocap_term_placement_pos *)user;
  if (!t || !params || !residuals || !params[0] || !params[1] || !params[2]) return 0;
  if (!(t->sigma > 0.0) || !isfinite(t->sigma)) return 0;
  if (!all_finite(params[0], 3) || !all_finite(params[1], 3) || !all_finite(params[2], 4)) return 0;
  const double *pS = params[0], *pB = params[1], *qB = params[2];
  const double w = 1.0 / t->sigma;
  double R[9], Rr[3];
  mocap_quat_to_rotmat(qB, R);
  mocap_mat3_mulv(R, t->offset, Rr);
  for (int i = 0; i < 3; ++i) residuals[i] = (pS[i] - pB[i] - Rr[i]) * w;
  if (!all_finite(residuals, 3)) return 0;
  if (!jacobians) return 1;
  for (int k = 0; k < 2; ++k) {
    if (!jacobians[k]) continue;
    memset(jacobians[k], 0, 9 * sizeof(double));
    for (int i = 0; i < 3; ++i) jacobians[k][4 * i] = k == 0 ? w : -w;
  }
  if (jacobians[2]) {
    double K[9], M[9];
    mocap_mat3_skew(t->offset, K);
    mocap_mat3_mul(R, K, M);
    for (int i = 0; i < 9; ++i) M[i] *= w;
    mocap_quat_lift_jacobian(qB, M, 3, jacobians[2]);
  }
  return 1;
}

/* Sensor orientation on its segment, eq. (4b).
 *
 * Blocks: 0 q_S = q^{LS} (4)   1 q_B = q^{LB} (4)
 * Residuals (3): e = Log( (q^{LB} (x) q^{BS})^c (x) q^{LS} ) / sigma, the
 * rotation vector (rad, in the sensor frame S) from the orientation the
 * calibration predicts to the sensor's, over sigma (rad).
 * Jacobians, with E the quaternion inside Log and Jr^{-1} = Jr^{-1}(Log E):
 *   q_S: Jr^{-1} / sigma
 *   q_B: -Jr^{-1} R(q_S)^T R(q_B) / sigma
 * since q_B (x) Exp(d) turns E into E (x) Exp(-R_S^T R_B d). Returns 0 for
 * sigma <= 0 or non-finite values. */
int mocap_term_placement_ori_eval(void *user, double **params, double *residuals, double **jacobians) {
  const mocap_term_placement_ori *t = (const mocap_term_placement_ori *)user;
  if (!t || !params || !residuals || !params[0] || !params[1]) return 0;
  if (!(t->sigma > 0.0) || !isfinite(t->sigma) || !all_finite(t->q_bs, 4)) return 0;
  if (!all_finite(params[0], 4) || !all_finite(params[1], 4)) return 0;
  /* blocks (q_S, q_B): e = Log((q_B (x) q_BS)^c (x) q_S) / sigma */
  return mocap__rotation_error(params[1], t->q_bs, params[0], t->sigma, residuals, jacobians ? jacobians[1] : NULL,
                               jacobians ? jacobians[0] : NULL, NULL, jacobians != NULL);
}

/* Sensor position on its segment with the offset as a parameter (eq. 4a,
 * self-calibration).
 *
 * Blocks: 0 p_S (3, m)   1 p_B (3, m)   2 q_B = q^{LB} (4)   3 r = r_S^B (3, m,
 * segment frame B)
 * Residuals (3): e = (p_S - p_B - R^{LB} r) / sigma; user data's offset is
 * not used (the block holds it).
 * Jacobians: as mocap_term_placement_pos_eval, and r: -R^{LB} / sigma. */
int mocap_term_placement_pos_cal_eval(void *user, double **params, double *residuals, double **jacobians) {
  const mocap_term_placement_pos *t = (const mocap_term_placement_pos *)user;
  if (!t || !params || !params[3] || !all_finite(params[3], 3)) return 0;
  mocap_term_placement_pos u = *t;
  memcpy(u.offset, params[3], sizeof u.offset);
  if (!mocap_term_placement_pos_eval(&u, params, residuals, jacobians)) return 0;
  if (jacobians && jacobians[3]) {
    double R[9];
    mocap_quat_to_rotmat(params[2], R);
    for (int i = 0; i < 9; ++i) jacobians[3][i] = -R[i] / t->sigma;
  }
  return 1;
}

/* Sensor orientation on its segment with q^{BS} as a parameter (eq. 4b,
 * self-calibration).
 *
 * Blocks: 0 q_S = q^{LS} (4)   1 q_B = q^{LB} (4)   2 q_BS = q^{BS} (4)
 * Residuals (3): e = Log( (q^{LB} (x) q^{BS})^c (x) q^{LS} ) / sigma; user
 * data's q_bs is not used (the block holds it).
 * Jacobians: q_S and q_B as mocap_term_placement_ori_eval; q_BS:
 * -Jr^{-1} R(E)^T / sigma (rotation_error.h). */
int mocap_term_placement_ori_cal_eval(void *user, double **params, double *residuals, double **jacobians) {
  const mocap_term_placement_ori *t = (const mocap_term_placement_ori *)user;
  if (!t || !params || !residuals || !params[0] || !params[1] || !params[2]) return 0;
  if (!(t->sigma > 0.0) || !isfinite(t->sigma)) return 0;
  if (!all_finite(params[0], 4) || !all_finite(params[1], 4) || !all_finite(params[2], 4)) return 0;
  return mocap__rotation_error(params[1], params[2], params[0], t->sigma, residuals, jacobians ? jacobians[1] : NULL,
                               jacobians ? jacobians[0] : NULL, jacobians ? jacobians[2] : NULL, jacobians != NULL);
}
