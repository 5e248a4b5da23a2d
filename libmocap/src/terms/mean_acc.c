/* mean_acc.c: the mean-acceleration cost term against gravity leakage,
 * Kok, Hol & Schoen (2014) section 4.2, in our formulation (a first-order
 * low-pass of the sensor's acceleration), with its analytic Jacobian.
 * Touches nothing but its arguments. */
#include <math.h>
#include <string.h>

#include "mocap/terms.h"

static int all_finite(const double *x, int n) {
  for (int i = 0; i < n; ++i)
    if (!isfinite(x[i])) return 0;
  return 1;
}

/* Fills a 3x3 row-major block with s I. */
static void diag3(double *J, double s) {
  memset(J, 0, 9 * sizeof(double));
  J[0] = J[4] = J[8] = s;
}

/* Mean acceleration, section 4.2 (our choice; the paper's form is not
 * readable). The state m_t (m/s^2, L frame) low-passes the acceleration
 * a_t = (v_{t+T} - v_t) / T of one sensor with alpha = T / tau:
 *   m_{t+T} = (1 - alpha) m_t + alpha a_t + w,  w ~ N(0, sigma^2 I).
 *
 * Blocks: 0 v_t (3, m/s, L)  1 v_{t+T} (3)  2 m_t (3, m/s^2, L)  3 m_{t+T} (3)
 * Residuals (3, dimensionless):
 *   e = (m_{t+T} - (1 - alpha) m_t - alpha (v_{t+T} - v_t) / T) / sigma.
 * Jacobians (all multiples of I): v_t: alpha / (T sigma);
 * v_{t+T}: -alpha / (T sigma); m_t: -(1 - alpha) / sigma; m_{t+T}: 1 / sigma.
 * Returns 0 for T <= 0, sigma <= 0 or non-finite values. */
int mocap_term_mean_acc_eval(void *user, double **params, double *residuals, double **jacobians) {
  const mocap_term_mean_acc *t = (const mocap_term_mean_acc *)user;
  if (!t || !params || !residuals) return 0;
  if (!(t->T > 0.0) || !isfinite(t->T) || !(t->sigma > 0.0) || !isfinite(t->sigma) || !isfinite(t->alpha))
    return 0;
  for (int i = 0; i < 4; ++i)
    if (!params[i] || !all_finite(params[i], 3)) return 0;
  const double *v0 = params[0], *v1 = params[1], *m0 = params[2], *m1 = params[3];
  const double w = 1.0 / t->sigma, k = t->alpha / t->T;
  for (int i = 0; i < 3; ++i) residuals[i] = (m1[i] - (1.0 - t->alpha) * m0[i] - k * (v1[i] - v0[i])) * w;
  if (!all_finite(residuals, 3)) return 0;
  if (!jacobians) return 1;
  const double s[4] = {k * w, -k * w, -(1.0 - t->alpha) * w, w};
  for (int b = 0; b < 4; ++b)
    if (jacobians[b]) diag3(jacobians[b], s[b]);
  return 1;
}
