/* plausibility.c: the checks `mocap calibrate` makes of its own result
 * (calib.h, docs/calibration.md): a functional sensor offset that is not on
 * its segment's skin is refused, a joint-position fit far above noise is
 * flagged, and every sensor gets the standard deviations of its calibration
 * (orientation_sigma, offset_sigma) that the solver's self-calibration uses
 * as its priors. */
#include <math.h>
#include <string.h>

#include "calib/calib_internal.h"
#include "mocap/vec3.h"

/* Distance of the offset o (segment frame) from segment seg's long axis, the
 * line from its origin to its one distal joint, and the largest distance the
 * skin allows; for a segment with no or several distal joints, from its
 * origin, allowing twice the radius. -1 when the segment has no radius. */
static double axis_distance(const mocap_body *b, int seg, const double o[3], double *limit) {
  const double rad = b->segments[seg].radius;
  *limit = -1;
  if (!(rad > 0)) return -1;
  int n_child = 0;
  const double *c = NULL;
  for (size_t j = 0; j < b->n_joints; j++)
    if (b->joints[j].parent == seg) {
      n_child++;
      c = b->joints[j].parent_offset;
    }
  if (n_child != 1) {
    *limit = 2.0 * rad + MOCAP_CALIB_OFFSET_MARGIN;
    return mocap_vec3_norm(o);
  }
  const double L = mocap_vec3_norm(c);
  double u[3] = {0, 0, 0}, p[3], d[3];
  if (L > 0) mocap_vec3_scale(c, 1.0 / L, u);
  double t = mocap_vec3_dot(o, u);
  t = t < 0 ? 0 : t > L ? L : t;
  mocap_vec3_scale(u, t, p);
  mocap_vec3_sub(o, p, d);
  *limit = rad + MOCAP_CALIB_OFFSET_MARGIN;
  return mocap_vec3_norm(d);
}

void mocap__calib_plausibility(const mocap_body *tmpl, mocap_body *b, mocap_calib_report *rep,
                         const mocap_calib_options *opt) {
  for (size_t s = 0; s < rep->n_sensors; s++) {
    mocap_calib_sensor_report *sr = &rep->sensors[s];
    mocap_sensor *S = &b->sensors[s];
    sr->offset_axis_distance = axis_distance(b, S->segment, S->offset, &sr->offset_limit);
    if (sr->offset_functional && sr->offset_limit > 0 && sr->offset_axis_distance > sr->offset_limit) {
      if (opt->log)
        opt->log(opt->log_user, "%s: offset [%.3f, %.3f, %.3f] m is %.3f m from the segment's axis, beyond its radius "
                                "%.3f m plus %.2f m: refused, the template's kept",
                 S->name, S->offset[0], S->offset[1], S->offset[2], sr->offset_axis_distance,
                 b->segments[S->segment].radius, MOCAP_CALIB_OFFSET_MARGIN);
      memcpy(S->offset, tmpl->sensors[s].offset, sizeof S->offset);
      sr->offset_functional = 0;
      sr->offset_refused = 1;
      memcpy(sr->offset, S->offset, sizeof sr->offset);
      sr->offset_change = 0;
    }
    sr->poor_fit = sr->position_rms > MOCAP_CALIB_POSITION_RMS_MAX;
    const double so = sr->heading == MOCAP_CALIB_HEADING_FUNCTIONAL    ? MOCAP_CALIB_SIGMA_ORI_FUNCTIONAL
                      : sr->heading == MOCAP_CALIB_HEADING_MAGNETOMETER ? MOCAP_CALIB_SIGMA_ORI_MAGNETOMETER
                                                                        : MOCAP_CALIB_SIGMA_ORI_TEMPLATE;
    const double sp = sr->offset_functional ? MOCAP_CALIB_SIGMA_OFFSET_FUNCTIONAL : MOCAP_CALIB_SIGMA_OFFSET_TEMPLATE;
    S->ori_sigma = so * (sr->poor_fit ? 2.0 : 1.0);
    S->offset_sigma = sp * (sr->poor_fit ? 2.0 : 1.0);
  }
}

