/* still.c: the still-phase detector of one sensor (detect.h). A window of
 * still_window_s is still when every gyroscope sample in it has a norm of at
 * most still_gyro_max (rad/s) and every specific-force sample lies within
 * still_acc_dev (m/s^2) of the window's mean; every sample of a still window
 * is still. The gyroscope test is on the norm, not on the deviation from a
 * mean, so a slow steady turn is not taken for rest; the accelerometer test
 * is on the deviation, so a scale error of the accelerometer does not matter. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "detect/detect_internal.h"
#include "mocap/vec3.h"

void mocap__detect_still_mask(const mocap_recording *rec, size_t s, const mocap_detect_options *o,
                              unsigned char *mask) {
  const size_t n = rec->n_samples;
  const size_t w = mocap__detect_samples(o->still_window_s, rec->rate_hz, 2);
  memset(mask, 0, n);
  if (n < w) return;
  /* bad[k]: samples before k whose gyroscope norm is above the limit (prefix
   * count), so a window's gyroscope test is one subtraction. */
  size_t *bad = malloc((n + 1) * sizeof *bad);
  double *sum = malloc((n + 1) * 3 * sizeof *sum);
  if (!bad || !sum) {
    /* Without memory nothing is detected still: the priors that need a
     * still phase are then left out, which is the safe side. */
    free(bad);
    free(sum);
    return;
  }
  bad[0] = 0;
  sum[0] = sum[1] = sum[2] = 0.0;
  for (size_t k = 0; k < n; ++k) {
    const double *g = MOCAP_REC_GYR(rec, s, k), *f = MOCAP_REC_ACC(rec, s, k);
    bad[k + 1] = bad[k] + (mocap_vec3_norm(g) > o->still_gyro_max || !isfinite(mocap_vec3_norm(f)));
    for (int a = 0; a < 3; ++a) sum[3 * (k + 1) + a] = sum[3 * k + a] + f[a];
  }
  const double dev2 = o->still_acc_dev * o->still_acc_dev;
  size_t marked = 0; /* samples before this are already marked */
  for (size_t i = 0; i + w <= n; ++i) {
    if (bad[i + w] != bad[i]) continue;
    double m[3];
    for (int a = 0; a < 3; ++a) m[a] = (sum[3 * (i + w) + a] - sum[3 * i + a]) / (double)w;
    int ok = 1;
    for (size_t k = i; ok && k < i + w; ++k) {
      double e[3];
      mocap_vec3_sub(MOCAP_REC_ACC(rec, s, k), m, e);
      ok = mocap_vec3_dot(e, e) <= dev2;
    }
    /* The rate must also stay within still_gyro_dev of its mean (the bias):
     * a fidget is not rest. */
    double g[3] = {0, 0, 0};
    for (size_t k = i; k < i + w; ++k) mocap_vec3_add(g, MOCAP_REC_GYR(rec, s, k), g);
    mocap_vec3_scale(g, 1.0 / (double)w, g);
    for (size_t k = i; ok && k < i + w; ++k) {
      double e[3];
      mocap_vec3_sub(MOCAP_REC_GYR(rec, s, k), g, e);
      ok = mocap_vec3_norm(e) <= o->still_gyro_dev;
    }
    if (!ok) continue;
    size_t from = i > marked ? i : marked;
    if (from < i + w) memset(mask + from, 1, i + w - from);
    marked = i + w;
  }
  free(bad);
  free(sum);
}
