/* rigid.c: the heading of a sensor across a joint that does not move
 * (calib_internal.h, docs/calibration.md, step 5b). Seel's axis fit needs the
 * joint to turn: where the two segments turn together (the simulated wrists,
 * a head held still on the neck), every axis pair related by their fixed
 * relative rotation fits as well as any, and the fit returns an arbitrary one
 * (a hand came out 43-127 deg off). But such a joint gives the heading
 * directly: in the N-pose both segments share one frame, so their angular
 * rates, seen through the two q^{BS}, are the same vector. */
#include <math.h>

#include "calib/calib_internal.h"
#include "mocap/quat.h"
#include "mocap/vec3.h"

/* Rotations about the vertical alone do not fix the heading: their
 * horizontal parts must carry at least this fraction of the rates' energy. */
#define RIGID_MIN_HORIZONTAL 0.05

int mocap__calib_rigid_yaw(const mocap__calib_pair *p, const double q1[4], const double q2[4], double *yaw,
                           double *ratio) {
  double sx = 0, sy = 0, h = 0, g2 = 0;
  *yaw = 0;
  *ratio = INFINITY;
  if (p->n == 0) return 0;
  for (size_t k = 0; k < p->n; ++k) {
    double w1[3], w2[3];
    mocap_quat_rotate(q1, p->g1 + 3 * k, w1);
    mocap_quat_rotate(q2, p->g2 + 3 * k, w2);
    sx += w1[0] * w2[0] + w1[1] * w2[1];
    sy += w1[1] * w2[0] - w1[0] * w2[1];
    h += 0.5 * (w1[0] * w1[0] + w1[1] * w1[1] + w2[0] * w2[0] + w2[1] * w2[1]);
    g2 += 0.5 * (mocap_vec3_dot(w1, w1) + mocap_vec3_dot(w2, w2));
  }
  if (!(h > RIGID_MIN_HORIZONTAL * g2)) return 0;
  /* Rz(psi) w2 = w1 in the least-squares sense. */
  const double psi = atan2(sy, sx), c = cos(psi), s = sin(psi);
  double r2 = 0;
  for (size_t k = 0; k < p->n; ++k) {
    double w1[3], w2[3];
    mocap_quat_rotate(q1, p->g1 + 3 * k, w1);
    mocap_quat_rotate(q2, p->g2 + 3 * k, w2);
    const double d[3] = {w1[0] - (c * w2[0] - s * w2[1]), w1[1] - (s * w2[0] + c * w2[1]), w1[2] - w2[2]};
    r2 += mocap_vec3_dot(d, d);
  }
  *yaw = psi;
  *ratio = sqrt(r2 / g2);
  return isfinite(*ratio);
}
