/* priors.c: the prior cost terms of Kok, Hol & Schoen (2014), sections 4.1
 * and 4.2: an orientation prior (first orientation of each sensor) and a
 * Euclidean prior (first position, gyroscope bias, mean acceleration), with
 * analytic Jacobians. Touches nothing but its arguments. */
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

/* Orientation prior, section 4.1: q^{LS}_1 ~ q0 (x) Exp(N(0, Sigma_q1)).
 *
 * Blocks: 0 q = q^{LS} (4)
 * Residuals (3): e = S Log( q0^c (x) q ), the rotation vector (rad, in the
 * frame of q, right perturbation) from the prior mean q0 to q, weighted by
 * S = sqrt_info (3x3 row-major, 1/rad).
 * Jacobian: q: S Jr^{-1}(Log(q0^c q)), since q (x) Exp(d) gives
 * Log(q0^c q Exp(d)) ~ Log(q0^c q) + Jr^{-1} d. Returns 0 for non-finite
 * values. */
int mocap_term_ori_prior_eval(void *user, double **params, double *residuals, double **jacobians) {
  const mocap_term_ori_prior *t = (const mocap_term_ori_prior *)user;
  if (!t || !params || !residuals || !params[0]) return 0;
  if (!all_finite(t->q0, 4) || !all_finite(params[0], 4)) return 0;
  const double *q = params[0];
  double c[4], E[4], phi[3];
  mocap_quat_conj(t->q0, c);
  mocap_quat_mul(c, q, E);
  mocap_quat_log(E, phi);
  mocap_mat3_mulv(t->sqrt_info, phi, residuals);
  if (!all_finite(residuals, 3)) return 0;
  if (!jacobians || !jacobians[0]) return 1;
  double Jri[9], M[9];
  mocap_so3_right_jacobian_inv(phi, Jri);
  mocap_mat3_mul(t->sqrt_info, Jri, M);
  mocap_quat_lift_jacobian(q, M, 3, jacobians[0]);
  return 1;
}

/* Euclidean prior, sections 4.1-4.2: x ~ N(mean, diag(sigma^2)).
 *
 * Blocks: 0 x (n, 1 <= n <= 16; the units of x: m for a position, rad/s for
 * a gyroscope bias, m/s^2 for the mean-acceleration state)
 * Residuals (n, dimensionless): e_i = (x_i - mean_i) / sigma_i.
 * Jacobian: x: diag(1 / sigma_i). Returns 0 for n out of range, a sigma_i <= 0
 * or non-finite values. */
int mocap_term_vec_prior_eval(void *user, double **params, double *residuals, double **jacobians) {
  const mocap_term_vec_prior *t = (const mocap_term_vec_prior *)user;
  if (!t || !params || !residuals || !params[0]) return 0;
  const int n = t->n;
  if (n < 1 || n > 16) return 0;
  for (int i = 0; i < n; ++i)
    if (!(t->sigma[i] > 0.0) || !isfinite(t->sigma[i])) return 0;
  if (!all_finite(t->mean, n) || !all_finite(params[0], n)) return 0;
  for (int i = 0; i < n; ++i) residuals[i] = (params[0][i] - t->mean[i]) / t->sigma[i];
  if (!all_finite(residuals, n)) return 0;
  if (!jacobians || !jacobians[0]) return 1;
  memset(jacobians[0], 0, (size_t)n * (size_t)n * sizeof(double));
  for (int i = 0; i < n; ++i) jacobians[0][(n + 1) * i] = 1.0 / t->sigma[i];
  return 1;
}
