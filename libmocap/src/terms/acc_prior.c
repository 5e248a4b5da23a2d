/* acc_prior.c: a per-step prior on a sensor's acceleration (our addition to
 * Kok, Hol & Schoen 2014, for a body whose inclination no joint holds), with
 * its analytic Jacobian. Touches nothing but its arguments. */
#include <math.h>
#include <string.h>

#include "mocap/terms.h"

/* Acceleration prior: the mean acceleration of the sensor over one step,
 *   a_t = (v_{t+T} - v_t) / T ~ N(0, sigma^2 I)   (m/s^2, L frame).
 * With the dynamics (6b), e_v = R_t^T (v_{t+T} - v_t - T g^L) - dv, it says
 * that the specific force is mostly gravity: a tilt error delta of q_t shows
 * as an acceleration of about |g| delta, which this term penalises. That is
 * what holds the inclination of a sensor that no joint connects to others,
 * as the accelerometer correction of an orientation filter does; a robust
 * loss on it (the estimator's choice) lets real accelerations (impacts,
 * taps) through.
 *
 * Blocks: 0 v_t (3, m/s, L)   1 v_{t+T} (3, m/s, L)
 * Residuals (3, dimensionless): e = (v_{t+T} - v_t) / (T sigma).
 * Jacobians: v_t: -I / (T sigma);  v_{t+T}: I / (T sigma).
 * Returns 0 for T <= 0, sigma <= 0 or non-finite values. */
int mocap_term_acc_prior_eval(void *user, double **params, double *residuals, double **jacobians) {
  const mocap_term_acc_prior *t = (const mocap_term_acc_prior *)user;
  if (!t || !params || !residuals || !params[0] || !params[1]) return 0;
  if (!(t->T > 0.0) || !isfinite(t->T) || !(t->sigma > 0.0) || !isfinite(t->sigma)) return 0;
  const double w = 1.0 / (t->T * t->sigma);
  for (int i = 0; i < 3; ++i) {
    residuals[i] = (params[1][i] - params[0][i]) * w;
    if (!isfinite(residuals[i])) return 0;
  }
  if (!jacobians) return 1;
  for (int b = 0; b < 2; ++b) {
    if (!jacobians[b]) continue;
    memset(jacobians[b], 0, 9 * sizeof(double));
    jacobians[b][0] = jacobians[b][4] = jacobians[b][8] = b ? w : -w;
  }
  return 1;
}
