/* pose.c: segment poses from the motion plan (docs/simulator.md, "Motion
 * model"). The plan gives the pelvis (horizontal position and orientation),
 * both feet and a knee flexion target per leg. The pelvis height is the
 * smooth minimum of the heights at which each standing leg would have its
 * target knee flexion and, while stepping, of a height design through knots
 * at the heel strikes and between them, so no leg is ever over-stretched and
 * the stance foot never slides; the legs then follow by analytic inverse
 * kinematics (the knee axis along the foot's lateral axis), the swing legs by
 * length and direction from the hip, and the spine, head, arms and toes by
 * forward kinematics of joint angles. */
#include "sim/pose.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "core/util.h"
#include "mocap/angles.h"
#include "mocap/quat.h"
#include "mocap/vec3.h"

#define PI 3.14159265358979323846
#define RAD2DEG (180.0 / PI)
/* Width of the smooth minimum of the two leg heights while unlocked, m; it
 * scales with the square of the unlock envelope so that the knees leave the
 * locked pose smoothly (choice). */
#define HEIGHT_SMOOTH 0.03
/* Pelvis height design of the stepping activities (choice): the knee
 * flexion of the lower leg at heel strike and of the stance leg half way to
 * the next heel strike, a margin below the legs' reach at heel strike, and
 * the height above the legs' own of the first and last knots. */
#define DESIGN_KNEE_HS (25.0 * PI / 180.0)
#define DESIGN_KNEE_TRAIL (15.0 * PI / 180.0)
#define DESIGN_KNEE_MS (15.0 * PI / 180.0)
#define DESIGN_ABOVE 0.02
/* Smoothing widths of the pelvis height while stepping, m: none between the
 * legs (a leg joins or leaves at every step, which must have no effect), and
 * this between the legs and the design (which lies further than this below
 * a leg joining or leaving, by DESIGN_KNEE_HS). */
#define STEP_SMOOTH 0.0
#define DESIGN_SMOOTH 0.005
/* The swing leg's length is capped where the knee is this straight. */
#define SWING_KNEE_MIN (3.0 * PI / 180.0)
/* Width of the smooth cap of the swing leg's length at full reach, m; the
 * pelvis height design keeps both ends of a swing further than this inside
 * the cap, so the cap is exact there. */
#define SWING_LEN_SMOOTH 0.01
#define SWING_LEN_WIDEN 0.5      /* m/s */
#define SWING_EXACT_S 0.005      /* the diagnostic wants the cap idle this close to an end */
/* The swing continues the stance leg's length over this fraction at both
 * ends (choice). */
#define SWING_END 0.35
/* Time step of the one-sided differences of the stance leg length, s. */
#define LEN_FD_STEP 2e-4
/* Leg geometry the inverse kinematics accepts. */
#define LEG_TOL 1e-9
/* Ball of the foot in the foot frame when the body has no toe joint: the
 * shipped full body's ballfoot joint centre. */
static const double DEFAULT_BALL[3] = {0.14098, 0.0, -0.05075};
/* The knee's axial rotation (mocap_sim_options.knee_axial_rotation) reaches
 * 1 - 1/e of its amplitude at this flexion (choice: most of the screw-home
 * rotation happens in the last 20 degrees of extension). */
#define KNEE_AXIAL_FLEX (15.0 * PI / 180.0)
/* Walking arm swing and elbow flexion (as the former kinematic walk). */
#define ARM_SWING 15.0
#define ARM_ABD 5.0
#define ELBOW_MEAN 20.0
#define ELBOW_AMP 8.0

/* Joint order from the root outwards. 0 if the joints do not form a tree. */
static int make_order(const mocap_body *b, int *order) {
  size_t nj = b->n_joints, n = 0;
  char *done = mocap__calloc(b->n_segments ? b->n_segments : 1, 1);
  char *used = mocap__calloc(nj ? nj : 1, 1);
  if (!done || !used) {
    mocap__free(done);
    mocap__free(used);
    return 0;
  }
  done[b->root] = 1;
  int progress = 1;
  while (n < nj && progress) {
    progress = 0;
    for (size_t j = 0; j < nj; ++j) {
      const mocap_joint *jt = &b->joints[j];
      if (used[j] || !done[jt->parent]) continue;
      used[j] = 1;
      done[jt->child] = 1;
      order[n++] = (int)j;
      progress = 1;
    }
  }
  mocap__free(done);
  mocap__free(used);
  return n == nj;
}

static int near_vec(const double a[3], double x, double y, double z) {
  return fabs(a[0] - x) <= LEG_TOL && fabs(a[1] - y) <= LEG_TOL && fabs(a[2] - z) <= LEG_TOL;
}

/* Finds the legs. Returns 1 with both legs found and checked, 0 if the body
 * has no leg joints at all, or an error status for legs the model cannot
 * move. */
static int find_legs(mocap__pose_model *m, mocap_error *err) {
  const mocap_body *b = m->body;
  static const int kinds[3] = {MOCAP__GJ_HIP, MOCAP__GJ_KNEE, MOCAP__GJ_ANKLE};
  int any = 0;
  for (int f = 0; f < 2; ++f) {
    m->toe[f] = -1;
    for (int i = 0; i < 3; ++i) m->leg[f][i] = -1;
  }
  for (size_t j = 0; j < m->nj; ++j) {
    int f = m->side[j] == MOCAP__SIDE_RIGHT ? 0 : m->side[j] == MOCAP__SIDE_LEFT ? 1 : -1;
    if (f < 0) continue;
    for (int i = 0; i < 3; ++i)
      if (m->kind[j] == kinds[i]) {
        m->leg[f][i] = (int)j;
        any = 1;
      }
    if (m->kind[j] == MOCAP__GJ_BALLFOOT) m->toe[f] = (int)j;
  }
  if (!any) return 0;
  const char *p = b->path ? b->path : b->name;
  for (int f = 0; f < 2; ++f) {
    const char *side = f ? "left" : "right";
    for (int i = 0; i < 3; ++i)
      if (m->leg[f][i] < 0)
        return mocap_error_set(err, MOCAP_E_MODEL, p, 0,
                               "joints: the %s leg needs a hip, a knee and an ankle joint for the "
                               "simulator's planted feet", side);
    const mocap_joint *hip = &b->joints[m->leg[f][0]], *knee = &b->joints[m->leg[f][1]],
                      *ank = &b->joints[m->leg[f][2]];
    int ok = hip->parent == b->root && hip->child == knee->parent && knee->child == ank->parent &&
             hip->type == MOCAP_JOINT_BALL && ank->type == MOCAP_JOINT_BALL &&
             knee->type == MOCAP_JOINT_HINGE && near_vec(knee->axis, 0.0, 1.0, 0.0) &&
             near_vec(hip->child_offset, 0, 0, 0) && near_vec(knee->child_offset, 0, 0, 0) &&
             near_vec(ank->child_offset, 0, 0, 0) && near_vec(knee->parent_offset, 0, 0, knee->parent_offset[2]) &&
             near_vec(ank->parent_offset, 0, 0, ank->parent_offset[2]) && knee->parent_offset[2] < 0.0 &&
             ank->parent_offset[2] < 0.0;
    if (m->toe[f] >= 0) {
      const mocap_joint *t = &b->joints[m->toe[f]];
      ok = ok && t->parent == ank->child && near_vec(t->child_offset, 0, 0, 0) && t->parent_offset[2] < 0.0;
    }
    if (!ok)
      return mocap_error_set(err, MOCAP_E_MODEL, p, 0,
                             "joints %s, %s, %s: the simulator's planted feet need a chain from the "
                             "root: hip (ball), knee (hinge about y), ankle (ball), the thigh and "
                             "shank along -z and zero child offsets",
                             hip->name, knee->name, ank->name);
    m->thigh[f] = -knee->parent_offset[2];
    m->shank[f] = -ank->parent_offset[2];
  }
  return 1;
}

static int design_heights(mocap__pose_model *m);
static double design_height(const mocap__plan *p, const mocap__act *a, double t);
static void swing_lengths(mocap__pose_model *m);

int mocap__pose_init(mocap__pose_model *m, const mocap_body *body, const mocap_sim_options *opt,
                     mocap_error *err) {
  memset(m, 0, sizeof *m);
  m->body = body;
  m->knee_axial = opt->knee_axial_rotation;
  m->nseg = body->n_segments;
  m->nj = body->n_joints;
  size_t nj1 = m->nj ? m->nj : 1;
  m->order = mocap__calloc(nj1, sizeof(int));
  m->kind = mocap__calloc(nj1, sizeof(int));
  m->side = mocap__calloc(nj1, sizeof(int));
  if (!m->order || !m->kind || !m->side)
    return mocap_error_set(err, MOCAP_E_NOMEM, NULL, 0, "simulator: out of memory");
  if (!make_order(body, m->order))
    return mocap_error_set(err, MOCAP_E_MODEL, body->path, 0,
                           "joints: do not form a tree from the root segment");
  for (size_t j = 0; j < m->nj; ++j)
    m->kind[j] = (int)mocap__gait_joint_kind(body->joints[j].name, &m->side[j]);
  int legs = find_legs(m, err);
  if (legs < 0) return legs;
  int newer = opt->motion == MOCAP_SIM_SIT_TO_STAND || opt->motion == MOCAP_SIM_MIXED;
  if (!legs && newer)
    return mocap_error_set(err, MOCAP_E_MODEL, body->path ? body->path : body->name, 0,
                           "joints: the %s motion needs a body with two legs (r_/l_ hip, knee, "
                           "ankle)", mocap_sim_motion_name(opt->motion));
  if (!legs || opt->motion == MOCAP_SIM_JOG) {
    m->legacy = 1;
    double off = opt->no_still_start ? opt->standing_s + MOCAP__GAIT_RAMP_S + 1.0 : 0.0;
    m->plan.t_offset = off;
    return mocap__legacy_init(m, opt, off + opt->duration_s + 1.0, err);
  }
  double hip[2][3], ball[3];
  for (int f = 0; f < 2; ++f) memcpy(hip[f], body->joints[m->leg[f][0]].parent_offset, sizeof hip[f]);
  memcpy(ball, m->toe[0] >= 0 ? body->joints[m->toe[0]].parent_offset : DEFAULT_BALL, sizeof ball);
  int st = mocap__plan_build(&m->plan, opt, (const double(*)[3])hip, ball, err);
  if (st == MOCAP_OK && design_heights(m))
    st = mocap_error_set(err, MOCAP_E_NOMEM, NULL, 0, "simulator: out of memory");
  if (st == MOCAP_OK) swing_lengths(m);
  return st;
}

void mocap__pose_free(mocap__pose_model *m) {
  if (!m) return;
  mocap__free(m->order);
  mocap__free(m->kind);
  mocap__free(m->side);
  mocap__legacy_free(&m->L);
  mocap__plan_free(&m->plan);
  memset(m, 0, sizeof *m);
}

/* ---- legs ------------------------------------------------------------------ */

/* Smooth minimum of z0, z1 with width k (0: the minimum): m = z0 - 2k I(x),
 * x = (z0 - z1 + k) / 2k, I the integral of the septic smoothstep, which is
 * C^4 and exact once the two differ by k. delta[i] = z[i] - m >= 0, computed
 * without cancellation. */
static double smooth_min(double z0, double z1, double k, double delta[2]) {
  if (!isfinite(z0) || !isfinite(z1)) { /* a leg that does not take part */
    double m = z0 < z1 ? z0 : z1;
    delta[0] = z0 - m;
    delta[1] = z1 - m;
    return m;
  }
  double d = z0 - z1, g;
  if (k <= 0.0) {
    g = d > 0.0 ? d : 0.0;
  } else {
    double x = (d + k) / (2.0 * k);
    if (x <= 0.0) g = 0.0;
    else if (x >= 1.0) g = d;
    else {
      double x5 = x * x * x * x * x;
      g = 2.0 * k * x5 * (7.0 + x * (-14.0 + x * (10.0 - 2.5 * x)));
    }
  }
  delta[0] = g;
  delta[1] = g - d;
  if (delta[1] < 0.0) delta[1] = 0.0;
  return z0 - g;
}

static void axis_quat(int axis, double angle, double q[4]) {
  q[0] = cos(0.5 * angle);
  q[1] = q[2] = q[3] = 0.0;
  q[1 + axis] = sin(0.5 * angle);
}

/* One leg: thigh and shank orientations for hip centre H, ankle centre A, the
 * foot's lateral axis yF, knee flexion theta (rad) and the shank's rotation
 * about its own long axis z after the flexion, axial (rad; it moves neither
 * the knee nor the ankle centre, which lie on that axis). */
static void leg_ik(double a, double b, const double H[3], const double A[3], const double yF[3],
                   double theta, double axial, double qT[4], double qS[4]) {
  double u[3], e[3], n[3], y[3], mvec[3], R[9];
  mocap_vec3_sub(A, H, u);
  mocap_vec3_scale(u, 1.0 / mocap_vec3_norm(u), e);
  mocap_vec3_scale(e, -1.0, n);
  /* The knee axis: the foot's lateral axis, perpendicular to the leg line. */
  mocap_vec3_axpy(yF, -mocap_vec3_dot(yF, e), e, y);
  mocap_vec3_scale(y, 1.0 / mocap_vec3_norm(y), y);
  mocap_vec3_cross(y, n, mvec);
  double phi = atan2(b * sin(theta), a + b * cos(theta)), c = cos(phi), s = sin(phi);
  for (int k = 0; k < 3; ++k) {
    R[3 * k + 0] = c * mvec[k] + s * n[k];
    R[3 * k + 1] = y[k];
    R[3 * k + 2] = c * n[k] - s * mvec[k];
  }
  mocap_quat_from_rotmat(R, qT);
  double qk[4], qf[4], qa[4];
  axis_quat(1, theta, qf);
  axis_quat(2, axial, qa);
  mocap_quat_mul(qf, qa, qk);
  mocap_quat_mul(qT, qk, qS);
}

static void pelvis_quat(const mocap__act_state *s, double q[4]) {
  double qz[4], qy[4], qx[4], t1[4];
  axis_quat(2, s->yaw + s->rot, qz);
  axis_quat(1, s->tilt, qy);
  axis_quat(0, s->obliq, qx);
  mocap_quat_mul(qz, qy, t1);
  mocap_quat_mul(t1, qx, q);
}

/* The pelvis height at which leg f, its hip at r (pelvis frame rotated into
 * L) above the pelvis origin, reaches the ankle at A with knee flexion
 * theta; v is the hip's height above the ankle then, and margin (if not
 * NULL) the horizontal reach left. */
static double leg_height(const mocap__pose_model *m, const mocap__act_state *s, int f,
                         const double r[3], const double A[3], double theta, double *v,
                         double *margin) {
  double a = m->thigh[f], bb = m->shank[f];
  double dstar2 = a * a + bb * bb + 2.0 * a * bb * cos(theta);
  double hx = s->pos[0] + r[0] - A[0], hy = s->pos[1] + r[1] - A[1];
  double v2 = dstar2 - hx * hx - hy * hy;
  if (margin) *margin = sqrt(dstar2) - hypot(hx, hy);
  *v = v2 > 0.0 ? sqrt(v2) : 0.0;
  return A[2] - r[2] + *v;
}

/* The lowest height over the legs in contact at plan time t with knee
 * flexion theta, theta_f for leg f (INFINITY if none is). */
static double contact_height(const mocap__pose_model *m, double t, double theta, int f_special,
                             double theta_f) {
  mocap__act_state s;
  mocap__plan_state(&m->plan, t, &s);
  double qP[4], z = INFINITY;
  pelvis_quat(&s, qP);
  for (int f = 0; f < 2; ++f) {
    mocap__foot_state fs;
    mocap__plan_foot(&m->plan, f, t, &fs);
    if (!fs.contact) continue;
    double r[3], v;
    mocap_quat_rotate(qP, m->body->joints[m->leg[f][0]].parent_offset, r);
    double h = leg_height(m, &s, f, r, fs.pos, f == f_special ? theta_f : theta, &v, NULL);
    if (h < z) z = h;
  }
  return z;
}

static int add_zknot(mocap__plan *p, size_t *cap, double t, double z) {
  if (p->n_zk == *cap) {
    size_t nc = *cap ? 2 * *cap : 256;
    mocap__zknot *n = mocap__realloc(p->zk, nc * sizeof *n);
    if (!n) return MOCAP_E_NOMEM;
    p->zk = n;
    *cap = nc;
  }
  p->zk[p->n_zk].t = t;
  p->zk[p->n_zk].z = z;
  p->n_zk++;
  return 0;
}

/* The pelvis height design of the stepping activities: knots at every heel
 * strike (the double-support low: both legs in reach with nearly straight
 * knees) and half way to the next one (the single-support high), joined by
 * smoothsteps, so the pelvis rises and falls once per step with zero
 * vertical speed at the extremes, as a walking body's centre does. The first
 * and last knots lie well above the legs' own height, where the design has no
 * effect, so it takes over smoothly. */
static int design_heights(mocap__pose_model *m) {
  mocap__plan *p = &m->plan;
  size_t cap = 0;
  for (size_t i = 0; i < p->n_act; ++i) {
    mocap__act *a = &p->act[i];
    if (a->kind != MOCAP__ACT_WALK && a->kind != MOCAP__ACT_TURN) continue;
    a->zk0 = p->n_zk;
    double ts = a->t0 + MOCAP__PLAN_UNLOCK_S, te = isfinite(a->t1) ? a->t1 - MOCAP__PLAN_UNLOCK_S : p->t_end;
    if (add_zknot(p, &cap, ts, contact_height(m, ts, DESIGN_KNEE_MS, -1, 0.0) + DESIGN_ABOVE)) return MOCAP_E_NOMEM;
    /* Heel strikes of both feet inside the activity, in time order. */
    size_t k[2] = {1, 1};
    for (;;) {
      double th[2];
      for (int f = 0; f < 2; ++f) {
        while (k[f] < p->n_st[f] && p->st[f][k[f]].t_hs <= ts) ++k[f];
        th[f] = k[f] < p->n_st[f] ? p->st[f][k[f]].t_hs : INFINITY;
      }
      int f = th[0] <= th[1] ? 0 : 1;
      double t = th[f];
      if (!(t < te)) break;
      ++k[f];
      if (add_zknot(p, &cap, t, contact_height(m, t, DESIGN_KNEE_TRAIL, f, DESIGN_KNEE_HS))) return MOCAP_E_NOMEM;
      double tn = fmin(th[1 - f], k[f] < p->n_st[f] ? p->st[f][k[f]].t_hs : INFINITY);
      if (tn < te) {
        double tm = 0.5 * (t + tn);
        if (add_zknot(p, &cap, tm, contact_height(m, tm, DESIGN_KNEE_MS, -1, 0.0))) return MOCAP_E_NOMEM;
      }
      ts = t;
    }
    if (isfinite(a->t1) &&
        add_zknot(p, &cap, te, contact_height(m, te, DESIGN_KNEE_MS, -1, 0.0) + DESIGN_ABOVE))
      return MOCAP_E_NOMEM;
    a->n_zk = p->n_zk - a->zk0;
    /* At toe off the leg leaving the ground must be bent by DESIGN_KNEE_HS
     * too: lower the two knots around a toe off where the design is higher. */
    for (int f = 0; f < 2; ++f)
      for (size_t j = 0; j < p->n_st[f]; ++j) {
        double tt = p->st[f][j].t_to;
        if (!(tt > a->t0 && tt < te) || !isfinite(tt)) continue;
        double zt = design_height(p, a, tt - 1e-9);
        if (!isfinite(zt)) continue;
        mocap__act_state st;
        mocap__plan_state(p, tt - 1e-9, &st);
        mocap__foot_state fs;
        mocap__plan_foot(p, f, tt - 1e-9, &fs);
        double qP[4], r[3], v;
        pelvis_quat(&st, qP);
        mocap_quat_rotate(qP, m->body->joints[m->leg[f][0]].parent_offset, r);
        double zr = leg_height(m, &st, f, r, fs.pos, DESIGN_KNEE_HS, &v, NULL);
        if (zt <= zr) continue;
        mocap__zknot *k = p->zk + a->zk0;
        size_t i = 0;
        while (i + 1 < a->n_zk && k[i + 1].t <= tt) ++i;
        if (i == 0) {
          /* Before the first heel strike: the start knot stays above the
           * legs; a knot at the toe off holds the pelvis low enough. */
          if (add_zknot(p, &cap, 0.0, 0.0)) return MOCAP_E_NOMEM;
          k = p->zk + a->zk0;
          memmove(k + 2, k + 1, (a->n_zk - 1) * sizeof *k);
          k[1].t = tt;
          k[1].z = zr;
          a->n_zk++;
          continue;
        }
        k[i].z -= zt - zr;
        if (i + 1 < a->n_zk - 1) k[i + 1].z -= zt - zr;
      }
  }
  return 0;
}

/* The designed pelvis height at t, or INFINITY outside the knots. */
static double design_height(const mocap__plan *p, const mocap__act *a, double t) {
  if (!a || a->n_zk < 2) return INFINITY;
  const mocap__zknot *k = p->zk + a->zk0;
  size_t n = a->n_zk;
  if (t <= k[0].t || t >= k[n - 1].t) return INFINITY;
  size_t lo = 0, hi = n - 1;
  while (hi - lo > 1) {
    size_t mid = (lo + hi) / 2;
    if (k[mid].t <= t) lo = mid;
    else hi = mid;
  }
  return k[lo].z + (k[lo + 1].z - k[lo].z) * mocap__plan_S((t - k[lo].t) / (k[lo + 1].t - k[lo].t));
}

/* Pelvis and legs at plan time t from the plan state s.
 *
 * Pelvis height: each leg in contact offers the height z*_f at which it
 * would have its target knee flexion; the pelvis takes the smooth minimum of
 * these and of the stepping design, so every stance knee is at least at its
 * target and the stance foot never has to slide.
 *
 * Swing foot: placed from the hip, by leg length and direction: blends of
 * those towards the rocker poses about the old ball (pa) and the new heel
 * (pb), each length capped at the full leg length by a smooth minimum whose
 * width vanishes at its own end of the swing (where the pose is exact), and
 * the leg shortened by the bend in mid swing. So the swing foot is always in
 * reach and its pose is C^3 at toe off and heel strike. */
/* The pelvis pose and what the legs need from it: the hip offsets r in L,
 * each contact leg's height above its ankle at its target (v), how far the
 * pelvis lies below that (delta) and sin^2 of half the target. */
typedef struct pelvis_out {
  mocap__foot_state fs[2];
  double r[2][3], v[2], delta[2], sin2[2];
} pelvis_out;

static void pelvis_pose(const mocap__pose_model *m, const mocap__act_state *s, double t,
                        double qP[4], double pP[3], pelvis_out *o, mocap__pose_diag *diag) {
  const mocap_body *b = m->body;
  pelvis_quat(s, qP);
  double zstar[2] = {INFINITY, INFINITY};
  for (int f = 0; f < 2; ++f) {
    mocap__plan_foot(&m->plan, f, t, &o->fs[f]);
    mocap_quat_rotate(qP, b->joints[m->leg[f][0]].parent_offset, o->r[f]);
    double sh = sin(0.5 * s->knee[f]);
    o->sin2[f] = sh * sh;
    o->v[f] = 0.0;
    if (!o->fs[f].contact) continue;
    double margin;
    zstar[f] = leg_height(m, s, f, o->r[f], o->fs[f].pos, s->knee[f], &o->v[f], &margin);
    if (diag) {
      if (margin < diag->min_margin) diag->min_margin = margin;
      if (margin <= 0.0) diag->n_clamped++;
    }
  }
  int stepping = s->kind == MOCAP__ACT_WALK || s->kind == MOCAP__ACT_TURN;
  double dd[2], a2 = s->a * s->a, k = (stepping ? STEP_SMOOTH : HEIGHT_SMOOTH) * a2;
  double z = smooth_min(zstar[0], zstar[1], k, o->delta);
  double zd = design_height(&m->plan, s->act, t);
  if (isfinite(zd)) {
    z = smooth_min(z, zd, DESIGN_SMOOTH * a2, dd);
    o->delta[0] += dd[0];
    o->delta[1] += dd[0];
  }
  pP[0] = s->pos[0];
  pP[1] = s->pos[1];
  pP[2] = z;
}

/* Hip-to-ankle length of leg f in contact at plan time t. */
static double stance_length(const mocap__pose_model *m, int f, double t) {
  mocap__act_state s;
  mocap__plan_state(&m->plan, t, &s);
  double qP[4], pP[3], d[3];
  pelvis_out o;
  pelvis_pose(m, &s, t, qP, pP, &o, NULL);
  for (int c = 0; c < 3; ++c) d[c] = o.fs[f].pos[c] - pP[c] - o.r[f][c];
  return mocap_vec3_norm(d);
}

/* The leg length and its first three derivatives at the ends of every swing,
 * from one-sided 5-point differences on the stance side. */
static void swing_lengths(mocap__pose_model *m) {
  const double h = LEN_FD_STEP;
  for (int f = 0; f < 2; ++f)
    for (size_t k = 0; k + 1 < m->plan.n_st[f]; ++k) {
      mocap__stance *s = &m->plan.st[f][k], *nx = &m->plan.st[f][k + 1];
      double a[5], b[5];
      for (int i = 0; i < 5; ++i) {
        a[i] = stance_length(m, f, s->t_to - i * h);
        b[i] = stance_length(m, f, nx->t_hs + i * h);
      }
      s->len_to[0] = a[0];
      s->len_to[1] = (25 * a[0] - 48 * a[1] + 36 * a[2] - 16 * a[3] + 3 * a[4]) / (12 * h);
      s->len_to[2] = (35 * a[0] - 104 * a[1] + 114 * a[2] - 56 * a[3] + 11 * a[4]) / (12 * h * h);
      s->len_to[3] = (5 * a[0] - 18 * a[1] + 24 * a[2] - 14 * a[3] + 3 * a[4]) / (2 * h * h * h);
      nx->len_hs[0] = b[0];
      nx->len_hs[1] = -(25 * b[0] - 48 * b[1] + 36 * b[2] - 16 * b[3] + 3 * b[4]) / (12 * h);
      nx->len_hs[2] = (35 * b[0] - 104 * b[1] + 114 * b[2] - 56 * b[3] + 11 * b[4]) / (12 * h * h);
      nx->len_hs[3] = -(5 * b[0] - 18 * b[1] + 24 * b[2] - 14 * b[3] + 3 * b[4]) / (2 * h * h * h);
    }
}

static double taylor3(const double c[4], double tau) {
  return c[0] + tau * (c[1] + tau * (0.5 * c[2] + tau * c[3] / 6.0));
}

/* Pelvis and legs at plan time t from the plan state s.
 *
 * Pelvis height: each leg in contact offers the height z*_f at which it
 * would have its target knee flexion; the pelvis takes the smooth minimum of
 * these and of the stepping design, so every stance knee is at least at its
 * target and the stance foot never has to slide.
 *
 * Swing foot: placed from the hip by a direction and a length. The direction
 * blends those towards the rocker poses about the old ball (pa) and the new
 * heel (pb). The length continues the stance leg's length (its cubic Taylor
 * polynomial) for the first part of the swing, shortens in mid swing (the
 * knee flexes) and joins the next stance's length (its Taylor polynomial
 * back from heel strike) at the end; it is capped below full reach. So the
 * swing foot is always in reach and its pose is C^3 at toe off and heel
 * strike. */
static void legs_pose(const mocap__pose_model *m, const mocap__act_state *s, double t,
                      double *seg_p, double *seg_q, mocap__pose_diag *diag) {
  const mocap_body *b = m->body;
  double *qP = seg_q + 4 * b->root, *pP = seg_p + 3 * b->root;
  pelvis_out o;
  pelvis_pose(m, s, t, qP, pP, &o, diag);
  for (int f = 0; f < 2; ++f) {
    const mocap__foot_state *fs = &o.fs[f];
    const mocap_joint *hip = &b->joints[m->leg[f][0]];
    double a = m->thigh[f], bb = m->shank[f], H[3], yF[3], A[3], theta;
    static const double ey[3] = {0.0, 1.0, 0.0};
    for (int c = 0; c < 3; ++c) H[c] = pP[c] + o.r[f][c];
    if (fs->contact) {
      /* L^2 - d^2 = 4 a b sin^2(target / 2) + delta (2 v - delta), without the
       * cancellation of L^2 - |A - H|^2 near the straight knee. */
      double w = 4.0 * a * bb * o.sin2[f] + o.delta[f] * (2.0 * o.v[f] - o.delta[f]);
      double sq = w > 0.0 ? sqrt(w / (4.0 * a * bb)) : 0.0;
      theta = 2.0 * asin(sq < 1.0 ? sq : 1.0);
      memcpy(A, fs->pos, sizeof A);
    } else {
      double L = a + bb, ea[3], eb[3], e[3], dl[2], w = fs->w, u = fs->u;
      double Lc = sqrt(a * a + bb * bb + 2.0 * a * bb * cos(SWING_KNEE_MIN));
      mocap_vec3_sub(fs->pa, H, ea);
      mocap_vec3_sub(fs->pb, H, eb);
      double na = mocap_vec3_norm(ea), nb = mocap_vec3_norm(eb);
      double wa = 1.0 - mocap__plan_S(u / SWING_END), wb = mocap__plan_S((u - 1.0 + SWING_END) / SWING_END);
      /* Each continuation is capped below full reach by a smooth minimum
       * that widens away from its end, so it bends gently. */
      double ta = smooth_min(taylor3(fs->len_to, fs->tau_to), Lc,
                             SWING_LEN_SMOOTH + SWING_LEN_WIDEN * fs->tau_to, dl);
      if (diag && fs->tau_to < SWING_EXACT_S && dl[0] > 0.0) diag->n_swing_capped++;
      double tb = smooth_min(taylor3(fs->len_hs, fs->tau_hs), Lc,
                             SWING_LEN_SMOOTH - SWING_LEN_WIDEN * fs->tau_hs, dl);
      if (diag && fs->tau_hs > -SWING_EXACT_S && dl[0] > 0.0) diag->n_swing_capped++;
      double len = wa * ta + wb * tb + (1.0 - wa - wb) * Lc - fs->bend;
      for (int c = 0; c < 3; ++c) e[c] = (1.0 - w) * ea[c] / na + w * eb[c] / nb;
      mocap_vec3_scale(e, len / mocap_vec3_norm(e), e);
      mocap_vec3_add(H, e, A);
      double w4 = (L * L - len * len) / (4.0 * a * bb);
      double sq = w4 > 0.0 ? sqrt(w4) : 0.0;
      theta = 2.0 * asin(sq < 1.0 ? sq : 1.0);
    }
    mocap_quat_rotate(fs->q, ey, yF);
    int thigh = hip->child, shank = b->joints[m->leg[f][1]].child, foot = b->joints[m->leg[f][2]].child;
    /* Internal rotation: the toes of the right leg (f = 0) turn towards +y
     * (medially), a rotation about +z; the left leg's about -z. */
    const double axial = (f == 0 ? 1.0 : -1.0) * m->knee_axial * (1.0 - exp(-theta / KNEE_AXIAL_FLEX));
    leg_ik(a, bb, H, A, yF, theta, axial, seg_q + 4 * thigh, seg_q + 4 * shank);
    memcpy(seg_q + 4 * foot, fs->q, 4 * sizeof(double));
    memcpy(seg_p + 3 * thigh, H, 3 * sizeof(double));
    double kn[3];
    mocap_quat_rotate(seg_q + 4 * thigh, b->joints[m->leg[f][1]].parent_offset, kn);
    for (int c = 0; c < 3; ++c) seg_p[3 * shank + c] = H[c] + kn[c];
    memcpy(seg_p + 3 * foot, A, 3 * sizeof(double));
  }
}

/* ---- upper body -------------------------------------------------------------- */

/* Joint angles (deg, angles.h convention) of the joints above the pelvis and
 * of the arms, right side; the caller mirrors the left. */
static void upper_angles(const mocap__act_state *s, int kind, int side, double deg[3]) {
  double f = 0.0, ab = 0.0, rt = 0.0;
  if (s->kind == MOCAP__ACT_WALK) {
    double ps = s->phase + (side == MOCAP__SIDE_LEFT ? 0.5 : 0.0), c = cos(2.0 * PI * (ps + 0.5));
    switch (kind) {
      case MOCAP__GJ_L5S1: case MOCAP__GJ_L4L3: case MOCAP__GJ_L1T12: case MOCAP__GJ_T9T8:
        rt = -0.25 * s->rot * RAD2DEG; /* the thorax turns back against the pelvis */
        break;
      case MOCAP__GJ_SHOULDER: f = -s->b * ARM_SWING * c; ab = -s->b * ARM_ABD; break;
      case MOCAP__GJ_ELBOW: f = -s->b * (ELBOW_MEAN + ELBOW_AMP * c); break;
      default: break;
    }
  } else {
    switch (kind) {
      case MOCAP__GJ_L5S1: case MOCAP__GJ_L4L3: case MOCAP__GJ_L1T12: case MOCAP__GJ_T9T8:
        f = 0.25 * s->lean * RAD2DEG;
        rt = 0.25 * s->twist * RAD2DEG;
        break;
      case MOCAP__GJ_T1C7: f = s->neck * RAD2DEG; break;
      case MOCAP__GJ_SHOULDER:
        f = -s->arm_fwd * RAD2DEG;
        
        break;
      case MOCAP__GJ_ELBOW: f = -s->elbow * RAD2DEG; break;
      default: break;
    }
  }
  deg[0] = f;
  deg[1] = side == MOCAP__SIDE_LEFT ? -ab : ab;
  deg[2] = side == MOCAP__SIDE_LEFT ? -rt : rt;
}

void mocap__pose_fk_joint(const mocap_joint *jt, const double qj[4], double *seg_p, double *seg_q) {
  /* q_child = q_parent q_joint; p_child = p_parent + R_parent r_parent - R_child r_child */
  const double *qp = seg_q + 4 * jt->parent;
  double *qc = seg_q + 4 * jt->child, a[3], d[3];
  mocap_quat_mul(qp, qj, qc);
  mocap_quat_rotate(qp, jt->parent_offset, a);
  mocap_quat_rotate(qc, jt->child_offset, d);
  for (int k = 0; k < 3; ++k) seg_p[3 * jt->child + k] = seg_p[3 * jt->parent + k] + a[k] - d[k];
}

static int is_leg_joint(const mocap__pose_model *m, int j) {
  for (int f = 0; f < 2; ++f)
    for (int i = 0; i < 3; ++i)
      if (m->leg[f][i] == j) return 1;
  return 0;
}

double mocap__pose_eval(const mocap__pose_model *m, double t, double *seg_p, double *seg_q,
                        mocap__pose_diag *diag) {
  if (m->legacy) return mocap__legacy_pose(m, t + m->plan.t_offset, seg_p, seg_q);
  const mocap_body *b = m->body;
  double tp = t + m->plan.t_offset;
  mocap__act_state s;
  mocap__plan_state(&m->plan, tp, &s);
  legs_pose(m, &s, tp, seg_p, seg_q, diag);
  for (size_t i = 0; i < m->nj; ++i) {
    int j = m->order[i];
    if (is_leg_joint(m, j)) continue;
    const mocap_joint *jt = &b->joints[j];
    double deg[3] = {0.0, 0.0, 0.0}, qj[4];
    /* The toes stay in line with the foot (the forefoot rocker turns the
     * whole foot about the toe tip). */
    if (m->kind[j] != MOCAP__GJ_BALLFOOT) upper_angles(&s, m->kind[j], m->side[j], deg);
    if (jt->type == MOCAP_JOINT_HINGE) {
      double sn = sin(0.5 * deg[0] / RAD2DEG);
      qj[0] = cos(0.5 * deg[0] / RAD2DEG);
      qj[1] = sn * jt->axis[0];
      qj[2] = sn * jt->axis[1];
      qj[3] = sn * jt->axis[2];
    } else {
      mocap_angles_to_quat(deg, qj);
    }
    mocap__pose_fk_joint(jt, qj, seg_p, seg_q);
  }
  return s.a;
}

int mocap__pose_contact(const mocap__pose_model *m, int f, double t, double c_local[3]) {
  if (m->legacy) return 0;
  mocap__foot_state fs;
  mocap__plan_foot(&m->plan, f, t + m->plan.t_offset, &fs);
  memcpy(c_local, fs.c_local, sizeof fs.c_local);
  return fs.contact;
}
