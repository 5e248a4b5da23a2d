/* legacy.c: the former kinematic motion model, kept for the jog and for bodies
 * without two legs the planted-foot model can move (docs/simulator.md,
 * "Jog"). Every joint follows gait.c's waveforms, the pelvis follows a smooth
 * path, and the feet are not pinned: they slide. Positions are absolute; the
 * horizontal path is a table of knots integrated by Gauss-Legendre
 * quadrature between them. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "mocap/angles.h"
#include "mocap/quat.h"
#include "sim/pose.h"

#define PI 3.14159265358979323846
/* Height of the ankle joint centre above the sole in the standing pose, m. */
#define ANKLE_HEIGHT 0.08
#define KNOT_DT 0.05

static void quat_axis_angle(const double axis[3], double angle, double q[4]) {
  double s = sin(0.5 * angle);
  q[0] = cos(0.5 * angle);
  q[1] = s * axis[0];
  q[2] = s * axis[1];
  q[3] = s * axis[2];
}

/* Segment poses of gait g at t with the root at root_pos. */
static void body_pose(const mocap__pose_model *m, const mocap__gait *g, double t,
                      const double root_pos[3], double *seg_p, double *seg_q) {
  const mocap_body *b = m->body;
  double off[3];
  mocap__gait_pelvis(g, t, seg_q + 4 * b->root, off);
  memcpy(seg_p + 3 * b->root, root_pos, 3 * sizeof(double));
  for (size_t i = 0; i < m->nj; ++i) {
    int j = m->order[i];
    const mocap_joint *jt = &b->joints[j];
    double deg[3], qj[4];
    mocap__gait_joint_angles(g, (mocap__gait_joint)m->kind[j], m->side[j], t, deg);
    if (jt->type == MOCAP_JOINT_HINGE) quat_axis_angle(jt->axis, deg[0] * PI / 180.0, qj);
    else mocap_angles_to_quat(deg, qj);
    mocap__pose_fk_joint(jt, qj, seg_p, seg_q);
  }
}

static void ankle_mean(const mocap__pose_model *m, const double *seg_p, const double *seg_q,
                       double out[3]) {
  const mocap__legacy *L = &m->L;
  out[0] = out[1] = out[2] = 0.0;
  for (size_t i = 0; i < L->n_ankles; ++i) {
    const mocap_joint *jt = &m->body->joints[L->ankles[i]];
    double a[3];
    mocap_quat_rotate(seg_q + 4 * jt->parent, jt->parent_offset, a);
    for (int k = 0; k < 3; ++k) out[k] += (seg_p[3 * jt->parent + k] + a[k]) / (double)L->n_ankles;
  }
}

static void gait_velocity_cb(const void *ctx, double t, double v[2]) {
  mocap__gait_velocity(ctx, t, v);
}

static void gl_velocity(const mocap__gait *g, double a, double b, double out[2]) {
  mocap__plan_gl5(gait_velocity_cb, g, a, b, out);
}

static void base_at(const mocap__legacy *L, double t, double out[2]) {
  const mocap__knot *k = L->base;
  if (t <= k[0].t) {
    out[0] = out[1] = 0.0;
    return;
  }
  size_t lo = 0, hi = L->n_base - 1;
  if (t >= k[hi].t) lo = hi;
  while (hi - lo > 1) {
    size_t mid = (lo + hi) / 2;
    if (k[mid].t <= t) lo = mid;
    else hi = mid;
  }
  double d[2];
  gl_velocity(&L->g, k[lo].t, t, d);
  out[0] = k[lo].x + d[0];
  out[1] = k[lo].y + d[1];
}

int mocap__legacy_init(mocap__pose_model *m, const mocap_sim_options *opt, double t_end,
                       mocap_error *err) {
  mocap__legacy *L = &m->L;
  memset(L, 0, sizeof *L);
  mocap__gait_init(&L->g, opt->motion, opt->standing_s);
  L->ankles = calloc(m->nj ? m->nj : 1, sizeof(int));
  size_t nb = (size_t)ceil(t_end / KNOT_DT) + 4;
  L->base = calloc(nb, sizeof *L->base);
  double *sp = calloc(m->nseg * 3, sizeof(double)), *sq = calloc(m->nseg * 4, sizeof(double));
  if (!L->ankles || !L->base || !sp || !sq) {
    free(sp);
    free(sq);
    return mocap_error_set(err, MOCAP_E_NOMEM, NULL, 0, "simulator: out of memory");
  }
  for (size_t j = 0; j < m->nj; ++j)
    if (m->kind[j] == MOCAP__GJ_ANKLE) L->ankles[L->n_ankles++] = (int)j;
  /* Base knots every KNOT_DT and at the ends of the activity ramp, where the
   * velocity is only C^3. */
  double r0 = opt->standing_s, r1 = opt->standing_s + L->g.ramp_s, t = 0.0;
  L->base[0].t = 0.0;
  L->n_base = 1;
  while (t < t_end && L->n_base < nb) {
    double next = t + KNOT_DT;
    if (t < r0 && next > r0) next = r0;
    else if (t < r1 && next > r1) next = r1;
    double d[2] = {0.0, 0.0};
    if (L->g.speed != 0.0) gl_velocity(&L->g, t, next, d);
    mocap__knot *k = &L->base[L->n_base++];
    k->t = next;
    k->x = k[-1].x + d[0];
    k->y = k[-1].y + d[1];
    t = next;
  }
  /* Standing height: the neutral pose with the root at 0, lifted so that the
   * soles (ankle centres less the ankle height) touch z = 0. Without ankles
   * the lowest joint centre stands in for them. */
  double zero[3] = {0, 0, 0};
  mocap__gait neutral = L->g;
  neutral.motion = MOCAP_SIM_STATIC;
  body_pose(m, &neutral, 0.0, zero, sp, sq);
  double low = 0.0;
  int have = 0;
  for (size_t j = 0; j < m->nj; ++j) {
    if (L->n_ankles && m->kind[j] != MOCAP__GJ_ANKLE) continue;
    const mocap_joint *jt = &m->body->joints[j];
    double a[3];
    mocap_quat_rotate(sq + 4 * jt->parent, jt->parent_offset, a);
    double z = sp[3 * jt->parent + 2] + a[2];
    if (!have || z < low) low = z;
    have = 1;
  }
  L->z0 = ANKLE_HEIGHT - low;
  double root0[3] = {0.0, 0.0, L->z0};
  body_pose(m, &neutral, 0.0, root0, sp, sq);
  ankle_mean(m, sp, sq, L->anchor);
  free(sp);
  free(sq);
  return MOCAP_OK;
}

void mocap__legacy_free(mocap__legacy *L) {
  free(L->ankles);
  free(L->base);
  memset(L, 0, sizeof *L);
}

double mocap__legacy_pose(const mocap__pose_model *m, double t, double *seg_p, double *seg_q) {
  const mocap__legacy *L = &m->L;
  double root[3] = {0.0, 0.0, 0.0};
  if (L->g.motion == MOCAP_SIM_SQUAT) {
    double a[3];
    body_pose(m, &L->g, t, root, seg_p, seg_q);
    ankle_mean(m, seg_p, seg_q, a);
    for (size_t s = 0; s < m->nseg; ++s)
      for (int k = 0; k < 3; ++k) seg_p[3 * s + k] += L->anchor[k] - a[k];
  } else {
    double q[4], off[3], b[2];
    mocap__gait_pelvis(&L->g, t, q, off);
    base_at(L, t, b);
    root[0] = b[0] + off[0];
    root[1] = b[1] + off[1];
    root[2] = L->z0 + off[2];
    body_pose(m, &L->g, t, root, seg_p, seg_q);
  }
  return mocap__gait_activity(&L->g, t);
}
