/* mount.c: random sensor mountings (docs/simulator.md, "Sensor mountings").
 * Each sensor is turned about its segment's long axis by a uniform angle and
 * tilted by up to +-tilt about the other two axes (segment frame, left
 * multiplication of the template q^{BS}); it then sits on the segment's skin:
 * at the body file's radius from the long axis, on the side its z axis (out
 * of the case, away from the skin) faces, at a uniform position along the
 * middle of the segment. Segments without a radius keep the template offset. */
#include "sim/mount.h"

#include <math.h>
#include <string.h>

#include "mocap/quat.h"

#define PI 3.14159265358979323846
/* Along a segment with a distal joint: this fraction of its length at both
 * ends is left free (joints, bony ends). Without one: the template position
 * +- this fraction of the radius. */
#define AXIAL_MARGIN 0.2
#define AXIAL_LEAF 0.5

int mocap__mount_long_axis(const char *segment_name) {
  if (strstr(segment_name, "foot") || strstr(segment_name, "toe")) return 0;
  if (strstr(segment_name, "shoulder")) return 1;
  return 2;
}

/* The signed length of a segment along axis: the distal joint whose offset
 * lies furthest along it, or 0 for a leaf. */
static double segment_length(const mocap_body *b, int seg, int axis) {
  double best = 0.0;
  for (size_t j = 0; j < b->n_joints; ++j) {
    if (b->joints[j].parent != seg) continue;
    double c = b->joints[j].parent_offset[axis];
    if (fabs(c) > fabs(best)) best = c;
  }
  return best;
}

static void axis_quat(int axis, double angle, double q[4]) {
  q[0] = cos(0.5 * angle);
  q[1] = q[2] = q[3] = 0.0;
  q[1 + axis] = sin(0.5 * angle);
}

void mocap__mount_random(mocap_body *b, mocap__rng *rng, double tilt) {
  for (size_t i = 0; i < b->n_sensors; ++i) {
    mocap_sensor *s = &b->sensors[i];
    const mocap_segment *seg = &b->segments[s->segment];
    int ax = mocap__mount_long_axis(seg->name), o1 = (ax + 1) % 3, o2 = (ax + 2) % 3;
    if (o1 > o2) {
      int t = o1;
      o1 = o2;
      o2 = t;
    }
    /* Fixed draw order per sensor: the angle about the long axis, the two
     * tilts, the axial position. */
    double alpha = 2.0 * PI * mocap__rng_uniform(rng) - PI;
    double b1 = tilt * (2.0 * mocap__rng_uniform(rng) - 1.0);
    double b2 = tilt * (2.0 * mocap__rng_uniform(rng) - 1.0);
    double ua = mocap__rng_uniform(rng);
    double qa[4], q1[4], q2[4], t1[4], rot[4], qbs[4];
    axis_quat(ax, alpha, qa);
    axis_quat(o1, b1, q1);
    axis_quat(o2, b2, q2);
    mocap_quat_mul(qa, q1, t1);
    mocap_quat_mul(t1, q2, rot);
    mocap_quat_mul(rot, s->q_bs, qbs);
    mocap_quat_normalize(qbs);
    memcpy(s->q_bs, qbs, sizeof qbs);
    if (!(seg->radius > 0.0)) continue;
    static const double ez[3] = {0.0, 0.0, 1.0};
    double n[3], radial[3];
    mocap_quat_rotate(qbs, ez, n);
    memcpy(radial, n, sizeof radial);
    radial[ax] = 0.0;
    double rn = sqrt(radial[0] * radial[0] + radial[1] * radial[1] + radial[2] * radial[2]);
    if (rn < 1e-6) { /* the case faces along the axis: keep its template side */
      memcpy(radial, s->offset, sizeof radial);
      radial[ax] = 0.0;
      rn = sqrt(radial[0] * radial[0] + radial[1] * radial[1] + radial[2] * radial[2]);
      if (rn < 1e-12) continue;
    }
    double len = segment_length(b, s->segment, ax), axial;
    if (len != 0.0) axial = len * (AXIAL_MARGIN + (1.0 - 2.0 * AXIAL_MARGIN) * ua);
    else axial = s->offset[ax] + AXIAL_LEAF * seg->radius * (2.0 * ua - 1.0);
    for (int k = 0; k < 3; ++k) s->offset[k] = seg->radius * radial[k] / rn;
    s->offset[ax] = axial;
  }
}
