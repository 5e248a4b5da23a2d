/* rel_ori.c: a prior on the relative orientation of two segments (our
 * addition to Kok, Hol & Schoen 2014), with its analytic Jacobian. It keeps
 * segments without a sensor determined. Touches nothing but its arguments. */
#include <math.h>

#include "mocap/quat.h"
#include "mocap/terms.h"
#include "terms/rotation_error.h"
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
  /* blocks (q_m, q_n): e = Log((q_m (x) q_rel)^c (x) q_n) / sigma */
  return mocap__rotation_error(params[0], t->q_rel, params[1], t->sigma, residuals, jacobians ? jacobians[0] : NULL,
                               jacobians ? jacobians[1] : NULL, NULL, jacobians != NULL);
}
