/* magnetometer.c: the optional magnetometer term (our addition to Kok, Hol &
 * Schoen 2014, who use one magnetometer sample for the first orientation
 * only), with its analytic Jacobian. Touches nothing but its arguments. */
#include <math.h>
#include <string.h>

#include "mocap/quat.h"
#include "mocap/terms.h"
#include "mocap/vec3.h"

/* Magnetometer direction.
 *
 * Blocks: 0 q = q^{LS} (4)   1 m = m^L (3, the field direction in L, about unit)
 * Residuals (3, dimensionless): e = (R^{SL} m - m_meas) / sigma, m_meas the
 * measured unit field direction in the sensor frame S.
 * Jacobians: q: [u]x / sigma with u = R^{SL} m (q (x) Exp(d) gives
 * Exp(-d) applied to u, i.e. u + [u]x d); m: R^{SL} / sigma. Returns 0 for
 * sigma <= 0 or non-finite values. */
int mocap_term_magnetometer_eval(void *user, double **params, double *residuals, double **jacobians) {
  const mocap_term_magnetometer *t = (const mocap_term_magnetometer *)user;
  if (!t || !params || !residuals || !params[0] || !params[1]) return 0;
  if (!(t->sigma > 0.0) || !isfinite(t->sigma)) return 0;
  for (int i = 0; i < 4; ++i)
    if (!isfinite(params[0][i])) return 0;
  for (int i = 0; i < 3; ++i)
    if (!isfinite(params[1][i]) || !isfinite(t->m_meas[i])) return 0;
  const double w = 1.0 / t->sigma;
  double R[9], u[3];
  mocap_quat_to_rotmat(params[0], R);
  mocap_mat3_tmulv(R, params[1], u);
  for (int i = 0; i < 3; ++i) residuals[i] = (u[i] - t->m_meas[i]) * w;
  if (!jacobians) return 1;
  if (jacobians[0]) {
    double K[9];
    mocap_mat3_skew(u, K);
    for (int i = 0; i < 9; ++i) K[i] *= w;
    mocap_quat_lift_jacobian(params[0], K, 3, jacobians[0]);
  }
  if (jacobians[1])
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j) jacobians[1][3 * i + j] = R[3 * j + i] * w;
  return 1;
}
