/* filter_start.c: the initial orientations of a sensor that is never still
 * (docs/model.md, "The initial point"). Without a still phase there is no
 * moment at which the accelerometer measures gravity alone, so neither a
 * TRIAD nor a bias measurement; integrating the gyroscope from the first
 * sample would carry that sample's tilt error (the motion's acceleration
 * seen as gravity) and an unknown bias through the whole recording. The
 * offline orientation filter (mocap/filter.h; gyroscope and accelerometer,
 * no magnetometer) gives instead an inclination that is right to a degree or
 * two at every sample and a bias estimate; its heading is its own, which the
 * initial point turns onto the root's as it does every sensor's. The filter
 * only starts the solver: no prior is placed on what it says. */
#include <stdlib.h>
#include <string.h>

#include "core/util.h"
#include "estimator/estimator_internal.h"
#include "mocap/filter.h"
#include "mocap/quat.h"

int mocap__est_filter_start(mocap_estimator *e, const mocap_recording *rec, size_t s) {
  const size_t n = rec->n_samples;
  double *quat = mocap__malloc(n * 4 * sizeof *quat), *bias = mocap__malloc(n * 3 * sizeof *bias);
  if (!quat || !bias) {
    mocap__free(quat), mocap__free(bias);
    return MOCAP_E_NOMEM;
  }
  mocap_filter_options fo = mocap_filter_options_default(rec->rate_hz);
  mocap_error ferr;
  /* A recording the filter refuses (a zero specific force somewhere) keeps
   * the first-sample start: the filter is a convenience, not a requirement. */
  if (mocap_filter_smooth(&fo, n, MOCAP_REC_GYR(rec, s, 0), MOCAP_REC_ACC(rec, s, 0), quat, bias, NULL, &ferr)) {
    mocap__free(quat), mocap__free(bias);
    return MOCAP_OK;
  }
  double b[3] = {0, 0, 0};
  for (size_t k = 0; k < n; ++k)
    for (int a = 0; a < 3; ++a) b[a] += bias[3 * k + a] / (double)n;
  memcpy(e->bias0 + 3 * s, b, sizeof b);
  for (size_t k = 0; k < n; ++k) mocap_quat_normalize(quat + 4 * k);
  mocap__free(bias);
  e->filter_q[s] = quat; /* at the recording's rate: the steps are not numbered yet */
  e->usage.filter_init_sensors++;
  return MOCAP_OK;
}

void mocap__est_filter_orientations(mocap_estimator *e, size_t s, double *traj) {
  const double *fq = e->filter_q[s];
  double c[4], qz[4];
  /* q0 is the filter's first orientation turned about L's z onto the
   * root's heading (initial_point.c); the same turn applies at every step. */
  mocap_quat_conj(fq, c);
  mocap_quat_mul(e->q0 + 4 * s, c, qz);
  for (size_t t = 0; t < e->N; ++t) {
    mocap_quat_mul(qz, fq + 4 * mocap__est_sample(e, t), traj + 4 * t);
    mocap_quat_normalize(traj + 4 * t);
  }
}
