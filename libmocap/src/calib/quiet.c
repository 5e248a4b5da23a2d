/* quiet.c: the stand-in for a still phase when a recording has none
 * (calib.h, docs/calibration.md "Without a still phase"): the window of
 * still_min_s in which the sensors turn least. A real recording may start
 * mid-motion and never stand still (a clip cut from a longer trial, a lab
 * whose protocol has no quiet standing); `mocap calibrate` then calibrates
 * from the quietest window as if it were the N-pose, with the vertical of
 * each sensor its mean specific force there, and states the wider
 * orientation standard deviation MOCAP_CALIB_SIGMA_ORI_QUIET so that the
 * solve estimates the rotations (self-calibration, estimator.h). */
#include <math.h>

#include "calib/calib_internal.h"
#include "core/util.h"
#include "mocap/recording.h"
#include "mocap/vec3.h"

size_t mocap__calib_quietest_window(const mocap_recording *rec, size_t len, size_t *k0, size_t *k1, double *score,
                                    int *nomem) {
  const size_t n = rec->n_samples, ns = rec->n_sensors;
  *nomem = 0;
  *k0 = 0, *k1 = 0, *score = INFINITY;
  if (len < 1 || n < len || ns == 0) return 0;
  /* Prefix sums of each sensor's gyroscope norm, [ns][n + 1]. */
  double *pre = mocap__malloc(ns * (n + 1) * sizeof *pre);
  if (!pre) {
    *nomem = 1;
    return 0;
  }
  for (size_t s = 0; s < ns; ++s) {
    double *p = pre + s * (n + 1);
    p[0] = 0.0;
    for (size_t k = 0; k < n; ++k) p[k + 1] = p[k] + mocap_vec3_norm(MOCAP_REC_GYR(rec, s, k));
  }
  /* The window whose busiest sensor turns least on average. */
  for (size_t k = 0; k + len <= n; ++k) {
    double worst = 0.0;
    for (size_t s = 0; s < ns; ++s) {
      const double *p = pre + s * (n + 1);
      worst = fmax(worst, (p[k + len] - p[k]) / (double)len);
    }
    if (worst < *score) *score = worst, *k0 = k;
  }
  mocap__free(pre);
  *k1 = *k0 + len;
  return len;
}
