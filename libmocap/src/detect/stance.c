/* stance.c: the stance detector of a sensor on a ground-contact segment
 * (detect.h), and which segments touch the ground. A sample is in stance
 * when every sample of some window of stance_window_s around it has a
 * gyroscope norm of at most stance_gyro_max and a specific-force norm within
 * stance_acc_dev of gravity: a flat, unaccelerated foot (the zero-velocity
 * detector of foot-mounted inertial navigation). */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "detect/detect_internal.h"
#include "mocap/quat.h"
#include "mocap/vec3.h"

void mocap__detect_stance_mask(const mocap_recording *rec, size_t s, const mocap_detect_options *o, double g,
                               unsigned char *mask) {
  const size_t n = rec->n_samples;
  const size_t w = mocap__detect_samples(o->stance_window_s, rec->rate_hz, 3);
  memset(mask, 0, n);
  /* ok samples; a run of at least w of them is a stance window. */
  unsigned char *ok = malloc(n + 1);
  if (!ok) return; /* nothing in stance: the stance priors are left out (the safe side) */
  for (size_t k = 0; k < n; ++k) {
    const double gn = mocap_vec3_norm(MOCAP_REC_GYR(rec, s, k)), fn = mocap_vec3_norm(MOCAP_REC_ACC(rec, s, k));
    ok[k] = gn <= o->stance_gyro_max && fabs(fn - g) <= o->stance_acc_dev;
  }
  for (size_t k = 0; k < n;) {
    if (!ok[k]) {
      ++k;
      continue;
    }
    size_t b = k;
    while (k < n && ok[k]) ++k;
    if (k - b >= w) memset(mask + b, 1, k - b);
  }
  free(ok);
}

int mocap__detect_ground_segments(const mocap_body *body, char *seg) {
  memset(seg, 0, body->n_segments);
  if (body->n_joints == 0 || body->n_segments == 0) return 0;
  double *q = malloc(body->n_segments * 4 * sizeof *q), *p = malloc(body->n_segments * 3 * sizeof *p);
  if (!q || !p) {
    free(q);
    free(p);
    return 0;
  }
  for (size_t j = 0; j < body->n_segments; ++j) mocap_quat_identity(q + 4 * j);
  double root[3] = {0, 0, 0};
  mocap_body_forward_kinematics(body, q, root, p);
  double zmin = INFINITY;
  for (size_t j = 0; j < body->n_segments; ++j) zmin = fmin(zmin, p[3 * j + 2]);
  int any = 0;
  if (p[3 * (size_t)body->root + 2] - zmin >= MOCAP_DETECT_GROUND_MIN_DROP)
    for (size_t j = 0; j < body->n_segments; ++j)
      if (p[3 * j + 2] <= zmin + MOCAP_DETECT_GROUND_BAND) seg[j] = 1, any = 1;
  free(q);
  free(p);
  return any;
}
