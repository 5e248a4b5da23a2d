/* feet.c: the feet of the motion plan (docs/simulator.md, "Feet"). A stance
 * keeps the contact point fixed on the ground: the foot rotates about its heel
 * point from heel strike to foot flat (heel rocker), lies still while flat,
 * and rotates about the ball of the foot from heel off to toe off (forefoot
 * rocker). The pivot changes only while the foot is flat, where the pitch and
 * all its derivatives vanish, so the pose stays C^3. In the swing the foot
 * moves from the rocker pose about the old ball to the rocker pose about the
 * new heel, blended by a smoothstep, plus a lift and a forward bump that
 * vanish with three derivatives at both ends. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "mocap/quat.h"
#include "sim/plan.h"

/* Pitch timing within a swing of length T_sw after toe off: the toe-off pitch
 * keeps growing through toe off (the push-off lifts the ankle while the hip
 * moves away), peaks at 0.35 T_sw and is gone at 0.75 T_sw; the heel-strike
 * pitch starts at 0.35 T_sw and peaks at heel strike (choice). */
#define SW_TO_PEAK 0.35
#define SW_TO_END 0.75
#define SW_HS_START 0.35
/* The swing leg is shortest (the knee most flexed) at this fraction. */
#define SW_BEND_PEAK 0.25

static int grow(mocap__plan *p, int f) {
  if (p->n_st[f] < p->cap_st[f]) return 0;
  size_t cap = p->cap_st[f] ? 2 * p->cap_st[f] : 64;
  mocap__stance *n = realloc(p->st[f], cap * sizeof *n);
  if (!n) return MOCAP_E_NOMEM;
  p->st[f] = n;
  p->cap_st[f] = cap;
  return 0;
}

int mocap__plan_feet_init(mocap__plan *p) {
  for (int f = 0; f < 2; ++f) {
    if (grow(p, f)) return MOCAP_E_NOMEM;
    mocap__stance *s = &p->st[f][0];
    memset(s, 0, sizeof *s);
    s->t_hs = s->t_ff = -INFINITY;
    s->t_ho = s->t_to = INFINITY;
    double c = cos(p->h0), sn = sin(p->h0);
    s->pos[0] = p->x0[0] + c * p->hip[f][0] - sn * p->hip[f][1];
    s->pos[1] = p->x0[1] + sn * p->hip[f][0] + c * p->hip[f][1];
    s->pos[2] = -p->heel[2];
    s->yaw = p->h0;
    p->n_st[f] = 1;
  }
  return 0;
}

int mocap__plan_step(mocap__plan *p, int f, double t_ho, double t_to, double t_hs, double t_ff,
                     const double pos[3], double yaw, const mocap__stance *swing) {
  if (grow(p, f)) return MOCAP_E_NOMEM;
  mocap__stance *prev = &p->st[f][p->n_st[f] - 1];
  prev->t_ho = t_ho;
  prev->t_to = t_to;
  mocap__stance *s = &p->st[f][p->n_st[f]++];
  *s = *swing;
  s->t_hs = t_hs;
  s->t_ff = t_ff;
  s->t_ho = s->t_to = INFINITY;
  memcpy(s->pos, pos, sizeof s->pos);
  /* Unwrap so that the swing turns the short way. */
  double d = remainder(yaw - prev->yaw, 2.0 * 3.14159265358979323846);
  s->yaw = prev->yaw + d;
  return 0;
}

const mocap__stance *mocap__plan_last_stance(const mocap__plan *p, int f) {
  return &p->st[f][p->n_st[f] - 1];
}

/* Index of the last stance with t_hs <= t (stance 0 starts at -INF). */
static size_t find_stance(const mocap__plan *p, int f, double t) {
  const mocap__stance *s = p->st[f];
  size_t lo = 0, hi = p->n_st[f];
  while (hi - lo > 1) {
    size_t mid = (lo + hi) / 2;
    if (s[mid].t_hs <= t) lo = mid;
    else hi = mid;
  }
  return lo;
}

/* Rising and falling halves of a bump: S from x0 up to x1, S from x1 down to x2. */
static double rise(double t, double x0, double x1) { return mocap__plan_S((t - x0) / (x1 - x0)); }
static double fall(double t, double x1, double x2) { return mocap__plan_S((x2 - t) / (x2 - x1)); }

/* q = Rz(yaw) Ry(beta). */
static void foot_quat(double yaw, double beta, double q[4]) {
  double cz = cos(0.5 * yaw), sz = sin(0.5 * yaw), cy = cos(0.5 * beta), sy = sin(0.5 * beta);
  q[0] = cz * cy;
  q[1] = -sz * sy;
  q[2] = cz * sy;
  q[3] = sz * cy;
}

/* World point of a foot-frame point c when the flat foot is at pos/yaw. */
static void flat_point(const mocap__stance *s, const double c[3], double out[3]) {
  double cy = cos(s->yaw), sy = sin(s->yaw);
  out[0] = s->pos[0] + cy * c[0] - sy * c[1];
  out[1] = s->pos[1] + sy * c[0] + cy * c[1];
  out[2] = s->pos[2] + c[2];
}

/* Origin of a foot with orientation q whose point c (foot frame) is at w. */
static void pivot(const double q[4], const double w[3], const double c[3], double out[3]) {
  double r[3];
  mocap_quat_rotate(q, c, r);
  for (int k = 0; k < 3; ++k) out[k] = w[k] - r[k];
}

void mocap__plan_foot(const mocap__plan *p, int f, double t, mocap__foot_state *fs) {
  size_t k = find_stance(p, f, t);
  const mocap__stance *s = &p->st[f][k];
  const mocap__stance *nx = k + 1 < p->n_st[f] ? &p->st[f][k + 1] : NULL;
  memset(fs, 0, sizeof *fs);
  if (t <= s->t_to || !nx) {
    fs->contact = 1;
    fs->yaw = s->yaw;
    if (t < s->t_ff) { /* heel rocker, toes up */
      double beta = -s->beta_n * fall(t, s->t_hs, s->t_ff), w[3];
      foot_quat(s->yaw, beta, fs->q);
      flat_point(s, p->heel, w);
      pivot(fs->q, w, p->heel, fs->pos);
      memcpy(fs->c_local, p->heel, sizeof fs->c_local);
    } else if (t <= s->t_ho) { /* flat */
      foot_quat(s->yaw, 0.0, fs->q);
      memcpy(fs->pos, s->pos, sizeof fs->pos);
      memcpy(fs->c_local, p->heel, sizeof fs->c_local);
    } else { /* forefoot rocker, heel up */
      double tsw = nx->t_hs - s->t_to;
      double beta = nx->beta_p * rise(t, s->t_ho, s->t_to + SW_TO_PEAK * tsw), w[3];
      foot_quat(s->yaw, beta, fs->q);
      flat_point(s, p->ball, w);
      pivot(fs->q, w, p->ball, fs->pos);
      memcpy(fs->c_local, p->ball, sizeof fs->c_local);
    }
    return;
  }
  /* Swing from stance k to stance k + 1. */
  double tsw = nx->t_hs - s->t_to, u = (t - s->t_to) / tsw;
  double tpk = s->t_to + SW_TO_PEAK * tsw, tz1 = s->t_to + SW_TO_END * tsw;
  double tz0 = s->t_to + SW_HS_START * tsw;
  double b1 = t < tpk ? rise(t, s->t_ho, tpk) : (t < tz1 ? fall(t, tpk, tz1) : 0.0);
  double b2 = t > tz0 ? rise(t, tz0, nx->t_hs) : 0.0;
  double beta = nx->beta_p * b1 - nx->beta_n * b2;
  double w = mocap__plan_S(u);
  double yaw = s->yaw + w * (nx->yaw - s->yaw);
  fs->yaw = yaw;
  foot_quat(yaw, beta, fs->q);
  double m[3], h[3];
  flat_point(s, p->ball, m);
  flat_point(nx, p->heel, h);
  pivot(fs->q, m, p->ball, fs->pa);
  pivot(fs->q, h, p->heel, fs->pb);
  for (int c = 0; c < 3; ++c) fs->pos[c] = (1.0 - w) * fs->pa[c] + w * fs->pb[c];
  fs->w = w;
  fs->u = u;
  fs->tau_to = t - s->t_to;
  fs->tau_hs = t - nx->t_hs;
  fs->len_to = s->len_to;
  fs->len_hs = nx->len_hs;
  fs->bend = nx->bend * mocap__plan_bump(u, 0.0, SW_BEND_PEAK, 1.0);
}

