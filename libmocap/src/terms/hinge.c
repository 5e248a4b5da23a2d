/* hinge.c: the hinge-joint cost term of Kok, Hol & Schoen (2014), eq. (5),
 * with its analytic Jacobian and the choice of the basis around the axis.
 * Touches nothing but its arguments. */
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

/* n2 = axis / |axis|; n1 is the coordinate axis least aligned with n2 (the
 * lowest index on ties, so the choice is deterministic) with its n2 part
 * removed, normalised; n3 = n1 x n2, so (n1, n2, n3) is right-handed. A zero
 * or non-finite axis gives zero vectors and sigma = 0, which the evaluation
 * rejects (returns 0) instead of silently penalising nothing. */
void mocap_term_hinge_init(mocap_term_hinge *t, const double axis[3], double sigma) {
  if (!t) return;
  memset(t, 0, sizeof *t);
  if (!axis || !all_finite(axis, 3)) return;
  double n = mocap_vec3_norm(axis);
  if (!(n > 0.0) || !isfinite(n)) return;
  mocap_vec3_scale(axis, 1.0 / n, t->n2);
  int k = 0;
  for (int i = 1; i < 3; ++i)
    if (fabs(t->n2[i]) < fabs(t->n2[k])) k = i;
  double e[3] = {0.0, 0.0, 0.0};
  e[k] = 1.0;
  mocap_vec3_axpy(e, -t->n2[k], t->n2, t->n1);
  mocap_vec3_scale(t->n1, 1.0 / mocap_vec3_norm(t->n1), t->n1);
  mocap_vec3_cross(t->n1, t->n2, t->n3);
  t->sigma = sigma;
}

/* The child-frame basis: n3 the long axis without its n2 part, n1 = n2 x n3
 * (so n3 = n1 x n2 as in the isotropic basis). */
void mocap_term_hinge_init_axial(mocap_term_hinge *t, const double axis[3], const double long_axis[3],
                                 double sigma, double sigma_axial) {
  mocap_term_hinge_init(t, axis, sigma);
  if (!t || !(t->sigma > 0.0) || !long_axis || !all_finite(long_axis, 3)) return;
  double z[3];
  mocap_vec3_axpy(long_axis, -mocap_vec3_dot(long_axis, t->n2), t->n2, z);
  const double nz = mocap_vec3_norm(z), nl = mocap_vec3_norm(long_axis);
  if (!(nz > 1e-6 * nl)) return; /* parallel to the axis: the isotropic basis */
  mocap_vec3_scale(z, 1.0 / nz, t->n3);
  mocap_vec3_cross(t->n2, t->n3, t->n1);
  t->sigma_axial = sigma_axial;
}

/* Both forms of the hinge, seen from segment a (b the other one): with
 * B = R^{B_a L} R^{L B_b} and y = B n2 (b's axis seen by a),
 *   e = [w0 n1^T y; w1 n3^T y],
 *   q_b: -w N B [n2]x   (R_b Exp(d) n2 ~ R_b n2 - R_b [n2]x d)
 *   q_a:  w N [y]x      (Exp(-d) y ~ y + [y]x d),
 * row r times w_r. The isotropic eq. (5) is a = the parent (w0 = w1); the
 * anisotropic one (terms.h) a = the child, w0 its axial weight. Jb / Ja the
 * blocks' Jacobians (either may be NULL). */
static int hinge_core(const mocap_term_hinge *t, const double *qa, const double *qb, const double w[2],
                      double *residuals, int with_jac, double *Ja, double *Jb) {
  double Ra[9], Rb[9], B[9], y[3];
  mocap_quat_to_rotmat(qa, Ra);
  mocap_quat_to_rotmat(qb, Rb);
  mocap_mat3_tmul(Ra, Rb, B);
  mocap_mat3_mulv(B, t->n2, y);
  residuals[0] = mocap_vec3_dot(t->n1, y) * w[0];
  residuals[1] = mocap_vec3_dot(t->n3, y) * w[1];
  if (!all_finite(residuals, 2)) return 0;
  if (!with_jac) return 1;
  const double *N[2] = {t->n1, t->n3};
  if (Jb) {
    double K[9], M[9], J[6];
    mocap_mat3_skew(t->n2, K);
    mocap_mat3_mul(B, K, M);
    for (int r = 0; r < 2; ++r)
      for (int c = 0; c < 3; ++c)
        J[3 * r + c] = -w[r] * (N[r][0] * M[c] + N[r][1] * M[3 + c] + N[r][2] * M[6 + c]);
    mocap_quat_lift_jacobian(qb, J, 2, Jb);
  }
  if (Ja) {
    double K[9], J[6];
    mocap_mat3_skew(y, K);
    for (int r = 0; r < 2; ++r)
      for (int c = 0; c < 3; ++c) J[3 * r + c] = w[r] * (N[r][0] * K[c] + N[r][1] * K[3 + c] + N[r][2] * K[6 + c]);
    mocap_quat_lift_jacobian(qa, J, 2, Ja);
  }
  return 1;
}

/* Hinge joint, eq. (5), between parent B_m and child B_n.
 *
 * Blocks: 0 q_m = q^{L B_m} (4)   1 q_n = q^{L B_n} (4)
 * Residuals (2, dimensionless): with y = R^{B_m L} R^{L B_n} n2 the child's
 * hinge axis seen in the parent frame,
 *   e = [n1^T y; n3^T y] / sigma,
 * zero when the axis is where the hinge holds it (any rotation about n2 is
 * free). n1, n2, n3 are in the parent and child frames alike (the axis is
 * common to both); sigma is dimensionless (about the sine of the allowed
 * tilt).
 * Jacobians, N = [n1^T; n3^T]:
 *   q_n: -N R_m^T R_n [n2]x / sigma   (R_n Exp(d) n2 ~ R_n n2 - R_n [n2]x d)
 *   q_m:  N [y]x / sigma              (Exp(-d) y ~ y + [y]x d)
 * Returns 0 for sigma <= 0 (also an init with a zero axis) or non-finite
 * values. */
int mocap_term_hinge_eval(void *user, double **params, double *residuals, double **jacobians) {
  const mocap_term_hinge *t = (const mocap_term_hinge *)user;
  if (!t || !params || !residuals || !params[0] || !params[1]) return 0;
  if (!(t->sigma > 0.0) || !isfinite(t->sigma)) return 0;
  if (!all_finite(t->n1, 3) || !all_finite(t->n2, 3) || !all_finite(t->n3, 3)) return 0;
  if (!all_finite(params[0], 4) || !all_finite(params[1], 4)) return 0;
  const double *qm = params[0], *qn = params[1];
  double *J0 = jacobians ? jacobians[0] : NULL, *J1 = jacobians ? jacobians[1] : NULL;
  if (t->sigma_axial != 0.0) { /* the anisotropic hinge, from the child */
    if (!(t->sigma_axial > 0.0) || !isfinite(t->sigma_axial)) return 0;
    const double w[2] = {1.0 / t->sigma_axial, 1.0 / t->sigma};
    return hinge_core(t, qn, qm, w, residuals, jacobians != NULL, J1, J0);
  }
  const double w[2] = {1.0 / t->sigma, 1.0 / t->sigma};
  return hinge_core(t, qm, qn, w, residuals, jacobians != NULL, J0, J1);
}
