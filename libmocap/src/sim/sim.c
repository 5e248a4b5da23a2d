/* sim.c: the ground-truth simulator (docs/simulator.md). Poses come from the
 * kinematic model in gait.c and forward kinematics of the body; the IMU
 * signals are derivatives of the sensor poses by 6th-order central
 * differences:
 *   omega^S = 2 vec(q^{SL} (x) dq^{LS}/dt)     rad/s
 *   f^S     = R^{SL} (d^2 p^L/dt^2 - g^L)      m/s^2, g^L = [0, 0, -9.81]
 * Positions inside a difference stencil are relative to the pelvis base point
 * at the sample time, so long walks lose no digits to round-off.
 * Quaternions are Hamilton [w,x,y,z], q^{AB} maps B vectors to A. */
#include "mocap/sim.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "core/util.h"
#include "mocap/angles.h"
#include "mocap/quat.h"
#include "mocap/table.h"
#include "mocap/vec3.h"
#include "sim/gait.h"
#include "sim/rng.h"

#define MOCAP__PI 3.14159265358979323846

/* Finite-difference step for the IMU derivatives, s. With 6th-order stencils
 * the truncation error is ~h^6 f^(7) (< 1e-9 here) and the round-off
 * ~1e-16 |p| / h^2 (< 1e-9 m/s^2); tests compare with h/4. */
#define MOCAP__SIM_FD_STEP 1e-3
/* Height of the ankle joint centre above the sole in the standing pose, m,
 * used to put the feet on the ground (z = 0). */
#define MOCAP__SIM_ANKLE_HEIGHT 0.08
/* Gravity in L. */
#define MOCAP__SIM_GRAVITY 9.81
/* Magnetic field: unit direction, north along +x of L, 67 deg below the
 * horizontal (central Europe). */
#define MOCAP__SIM_MAG_INCLINATION_DEG 67.0
/* Wobble: each of the 6 components (rotation vector, rad; translation, m) is
 * a sum of this many sinusoids of amplitude wobble / MOCAP__SIM_WOBBLE_N with
 * random frequencies in [FMIN, FMAX] Hz and random phases. */
#define MOCAP__SIM_WOBBLE_N 3
#define MOCAP__SIM_WOBBLE_FMIN 0.5
#define MOCAP__SIM_WOBBLE_FMAX 3.0
/* Default length and rate of a simulation. */
#define MOCAP__SIM_DEFAULT_DURATION_S 10.0
#define MOCAP__SIM_DEFAULT_RATE_HZ 120.0
#define MOCAP__SIM_DEFAULT_SEED 1
/* Minimum standing phase, s. */
#define MOCAP__SIM_MIN_STANDING_S 2.0
/* Offset between the parameter and the white-noise random streams. */
#define MOCAP__SIM_NOISE_STREAM 0xA0761D6478BD642FULL

/* Half-width of the difference stencils (offsets -3..3 steps). */
#define FD_HALF 3
static const double FD1[2 * FD_HALF + 1] = {-1.0 / 60, 3.0 / 20, -3.0 / 4, 0.0,
                                            3.0 / 4,   -3.0 / 20, 1.0 / 60};
static const double FD2[2 * FD_HALF + 1] = {1.0 / 90, -3.0 / 20, 3.0 / 2, -49.0 / 18,
                                            3.0 / 2,  -3.0 / 20, 1.0 / 90};

mocap_sim_options mocap_sim_options_default(void) {
  mocap_sim_options o;
  memset(&o, 0, sizeof o);
  o.motion = MOCAP_SIM_WALK;
  o.duration_s = MOCAP__SIM_DEFAULT_DURATION_S;
  o.imu_rate_hz = MOCAP__SIM_DEFAULT_RATE_HZ;
  o.seed = MOCAP__SIM_DEFAULT_SEED;
  o.noise = MOCAP_SIM_NOISE_MTW;
  o.standing_s = MOCAP_SIM_DEFAULT_STANDING_S;
  o.gyro_density = MOCAP_SIM_MTW_GYRO_DENSITY;
  o.acc_density = MOCAP_SIM_MTW_ACC_DENSITY;
  o.gyro_bias = MOCAP_SIM_MTW_GYRO_BIAS;
  o.acc_bias = MOCAP_SIM_MTW_ACC_BIAS;
  o.mag_error = MOCAP_SIM_MTW_MAG_ERROR;
  o.mag_density = MOCAP_SIM_MTW_MAG_DENSITY;
  o.wobble_angle = MOCAP_SIM_MTW_WOBBLE_ANGLE;
  o.wobble_pos = MOCAP_SIM_MTW_WOBBLE_POS;
  return o;
}

int mocap_sim_options_validate(const mocap_sim_options *opt, mocap_error *err) {
  if (!opt) return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "sim options: NULL");
  if ((int)opt->motion < (int)MOCAP_SIM_WALK || (int)opt->motion > (int)MOCAP_SIM_STATIC)
    return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "sim option motion: unknown value %d",
                           (int)opt->motion);
  if (opt->noise != MOCAP_SIM_NOISE_NONE && opt->noise != MOCAP_SIM_NOISE_MTW)
    return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "sim option noise: unknown value %d",
                           (int)opt->noise);
  if (!isfinite(opt->standing_s) || opt->standing_s < MOCAP__SIM_MIN_STANDING_S)
    return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0,
                           "sim option standing_s: must be >= %g s (got %g)",
                           MOCAP__SIM_MIN_STANDING_S, opt->standing_s);
  if (!isfinite(opt->duration_s) || opt->duration_s < opt->standing_s)
    return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0,
                           "sim option duration_s: must be finite and >= standing_s = %g s "
                           "(got %g)",
                           opt->standing_s, opt->duration_s);
  if (!isfinite(opt->imu_rate_hz) || opt->imu_rate_hz <= 0.0)
    return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0,
                           "sim option imu_rate_hz: must be > 0 and finite (got %g)",
                           opt->imu_rate_hz);
  if (opt->duration_s * opt->imu_rate_hz > 1e9)
    return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0,
                           "sim option duration_s: %g s at %g Hz is too many samples",
                           opt->duration_s, opt->imu_rate_hz);
  const struct {
    const char *name;
    double v;
  } nz[] = {{"gyro_density", opt->gyro_density}, {"acc_density", opt->acc_density},
            {"gyro_bias", opt->gyro_bias},       {"acc_bias", opt->acc_bias},
            {"mag_error", opt->mag_error},       {"mag_density", opt->mag_density},
            {"wobble_angle", opt->wobble_angle}, {"wobble_pos", opt->wobble_pos}};
  for (size_t i = 0; i < sizeof nz / sizeof nz[0]; ++i)
    if (!isfinite(nz[i].v) || nz[i].v < 0.0)
      return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0,
                             "sim option %s: must be >= 0 and finite (got %g)", nz[i].name,
                             nz[i].v);
  return MOCAP_OK;
}

static const char *const motion_names[] = {"walk", "jog", "squat", "static"};

int mocap_sim_motion_parse(const char *name) {
  if (!name) return -1;
  for (int i = 0; i < 4; ++i)
    if (strcmp(name, motion_names[i]) == 0) return i;
  return -1;
}

const char *mocap_sim_motion_name(mocap_sim_motion m) {
  if ((int)m < 0 || (int)m > 3) return "unknown";
  return motion_names[m];
}

/* ---- the pose function ------------------------------------------------- */

typedef struct sim_ctx {
  const mocap_body *body;
  mocap__gait g;
  size_t nseg, nj, nsen;
  int *order;        /* joints, parents before children */
  int *kind, *side;  /* per joint */
  int *ankles;       /* ankle joint indices */
  size_t n_ankles;
  double z0;         /* standing root height, m */
  double anchor[3];  /* squat: mean ankle centre, held fixed */
  double wob_scale[6];
  double *wob_f, *wob_ph; /* [sensor][6][N] */
  double *mag_q;     /* [sensor][4], the fixed magnetic direction error, in L */
} sim_ctx;

static void ctx_free(sim_ctx *c) {
  free(c->order);
  free(c->kind);
  free(c->side);
  free(c->ankles);
  free(c->wob_f);
  free(c->wob_ph);
  free(c->mag_q);
}

/* Joint order from the root outwards (own, so only the tree fields of the
 * body are relied on). Returns 0 if the joints do not form a tree. */
static int make_order(const mocap_body *b, int *order) {
  size_t nj = b->n_joints, n = 0;
  char *done = calloc(b->n_segments ? b->n_segments : 1, 1);
  char *used = calloc(nj ? nj : 1, 1);
  if (!done || !used) {
    free(done);
    free(used);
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
  free(done);
  free(used);
  return n == nj;
}

static void quat_axis_angle(const double axis[3], double angle, double q[4]) {
  double s = sin(0.5 * angle);
  q[0] = cos(0.5 * angle);
  q[1] = s * axis[0];
  q[2] = s * axis[1];
  q[3] = s * axis[2];
}

/* Segment orientations and positions at t with the root at root_pos. */
static void body_pose(sim_ctx *c, double t, const double root_pos[3], double *seg_p,
                      double *seg_q) {
  const mocap_body *b = c->body;
  double off[3];
  mocap__gait_pelvis(&c->g, t, seg_q + 4 * b->root, off);
  memcpy(seg_p + 3 * b->root, root_pos, 3 * sizeof(double));
  for (size_t i = 0; i < c->nj; ++i) {
    int j = c->order[i];
    const mocap_joint *jt = &b->joints[j];
    double deg[3], qj[4], a[3], d[3];
    mocap__gait_joint_angles(&c->g, (mocap__gait_joint)c->kind[j], c->side[j], t, deg);
    if (jt->type == MOCAP_JOINT_HINGE)
      quat_axis_angle(jt->axis, deg[0] * MOCAP__PI / 180.0, qj); /* no other axis moves */
    else
      mocap_angles_to_quat(deg, qj);
    const double *qp = seg_q + 4 * jt->parent;
    double *qc = seg_q + 4 * jt->child;
    mocap_quat_mul(qp, qj, qc);
    /* p_child = p_parent + R_parent r_parent - R_child r_child */
    mocap_quat_rotate(qp, jt->parent_offset, a);
    mocap_quat_rotate(qc, jt->child_offset, d);
    for (int k = 0; k < 3; ++k)
      seg_p[3 * jt->child + k] = seg_p[3 * jt->parent + k] + a[k] - d[k];
  }
}

/* Mean ankle joint centre (the parent side of each ankle joint). */
static void ankle_mean(const sim_ctx *c, const double *seg_p, const double *seg_q, double m[3]) {
  m[0] = m[1] = m[2] = 0.0;
  for (size_t i = 0; i < c->n_ankles; ++i) {
    const mocap_joint *jt = &c->body->joints[c->ankles[i]];
    double a[3];
    mocap_quat_rotate(seg_q + 4 * jt->parent, jt->parent_offset, a);
    for (int k = 0; k < 3; ++k) m[k] += (seg_p[3 * jt->parent + k] + a[k]) / (double)c->n_ankles;
  }
}

/* 5-point Gauss-Legendre on [a, b] of the horizontal base velocity. */
static void gl_velocity(const mocap__gait *g, double a, double b, double out[2]) {
  static const double x[5] = {0.0, -0.5384693101056831, 0.5384693101056831,
                              -0.9061798459386640, 0.9061798459386640};
  static const double w[5] = {0.5688888888888889, 0.4786286704993665, 0.4786286704993665,
                              0.2369268850561891, 0.2369268850561891};
  double m = 0.5 * (a + b), h = 0.5 * (b - a);
  out[0] = out[1] = 0.0;
  for (int i = 0; i < 5; ++i) {
    double v[2];
    mocap__gait_velocity(g, m + h * x[i], v);
    out[0] += w[i] * h * v[0];
    out[1] += w[i] * h * v[1];
  }
}

/* Horizontal base displacement from t1 to t2, split where the activity ramp
 * starts and ends (the velocity is only C^3 there). */
static void base_displacement(const mocap__gait *g, double t1, double t2, double d[2]) {
  d[0] = d[1] = 0.0;
  if (g->speed == 0.0 || t1 == t2) return;
  double lo = t1 < t2 ? t1 : t2, hi = t1 < t2 ? t2 : t1;
  double br[4] = {lo, g->standing_s, g->standing_s + g->ramp_s, hi};
  double a = lo;
  for (int i = 1; i < 4; ++i) {
    double b = br[i];
    if (i < 3 && (b <= a || b >= hi)) continue;
    double p[2];
    gl_velocity(g, a, b, p);
    d[0] += p[0];
    d[1] += p[1];
    a = b;
  }
  if (t2 < t1) {
    d[0] = -d[0];
    d[1] = -d[1];
  }
}

/* All poses at t, positions relative to the base point at tref (only the
 * horizontal base travel differs between the two). sen_p/sen_q may be NULL. */
static void pose_at(sim_ctx *c, double t, double tref, double *seg_p, double *seg_q,
                    double *sen_p, double *sen_q) {
  const mocap_body *b = c->body;
  double root[3] = {0.0, 0.0, 0.0};
  if (c->g.motion == MOCAP_SIM_SQUAT) {
    double m[3];
    body_pose(c, t, root, seg_p, seg_q);
    ankle_mean(c, seg_p, seg_q, m);
    for (size_t s = 0; s < c->nseg; ++s)
      for (int k = 0; k < 3; ++k) seg_p[3 * s + k] += c->anchor[k] - m[k];
  } else {
    double q[4], off[3], d[2];
    mocap__gait_pelvis(&c->g, t, q, off);
    base_displacement(&c->g, tref, t, d);
    root[0] = d[0] + off[0];
    root[1] = d[1] + off[1];
    root[2] = c->z0 + off[2];
    body_pose(c, t, root, seg_p, seg_q);
  }
  if (!sen_p) return;
  double sa = mocap__gait_activity(&c->g, t);
  for (size_t i = 0; i < c->nsen; ++i) {
    const mocap_sensor *sn = &b->sensors[i];
    const double *qb = seg_q + 4 * sn->segment, *pb = seg_p + 3 * sn->segment;
    double w[6] = {0, 0, 0, 0, 0, 0};
    if (c->wob_f && sa > 0.0)
      for (int k = 0; k < 6; ++k) {
        double acc = 0.0;
        for (int n = 0; n < MOCAP__SIM_WOBBLE_N; ++n) {
          size_t idx = (i * 6 + (size_t)k) * MOCAP__SIM_WOBBLE_N + (size_t)n;
          acc += sin(2.0 * MOCAP__PI * c->wob_f[idx] * t + c->wob_ph[idx]);
        }
        w[k] = sa * c->wob_scale[k] * acc;
      }
    /* Sensor = segment (x) (offset, q^{BS}) (x) wobble; the wobble is in the
     * sensor's nominal frame. */
    double qbs[4], qw[4], r[3], tw[3];
    mocap_quat_mul(qb, sn->q_bs, qbs);
    mocap_quat_exp(w, qw);
    mocap_quat_mul(qbs, qw, sen_q + 4 * i);
    mocap_quat_rotate(sn->q_bs, w + 3, tw);
    for (int k = 0; k < 3; ++k) tw[k] += sn->offset[k];
    mocap_quat_rotate(qb, tw, r);
    for (int k = 0; k < 3; ++k) sen_p[3 * i + k] = pb[k] + r[k];
  }
}

static int ctx_init(sim_ctx *c, const mocap_body *body, const mocap_sim_options *opt,
                    mocap__rng *rng, mocap_sim_result *res, mocap_error *err) {
  memset(c, 0, sizeof *c);
  c->body = body;
  c->nseg = body->n_segments;
  c->nj = body->n_joints;
  c->nsen = body->n_sensors;
  mocap__gait_init(&c->g, opt->motion, opt->standing_s);
  size_t nj1 = c->nj ? c->nj : 1;
  c->order = calloc(nj1, sizeof(int));
  c->kind = calloc(nj1, sizeof(int));
  c->side = calloc(nj1, sizeof(int));
  c->ankles = calloc(nj1, sizeof(int));
  c->mag_q = calloc((c->nsen ? c->nsen : 1) * 4, sizeof(double));
  if (!c->order || !c->kind || !c->side || !c->ankles || !c->mag_q)
    return mocap_error_set(err, MOCAP_E_NOMEM, NULL, 0, "simulator: out of memory");
  if (!make_order(body, c->order))
    return mocap_error_set(err, MOCAP_E_MODEL, body->path, 0,
                           "joints: do not form a tree from the root segment");
  for (size_t i = 0; i < c->nsen; ++i) mocap_quat_identity(c->mag_q + 4 * i);
  for (size_t j = 0; j < c->nj; ++j) {
    c->kind[j] = (int)mocap__gait_joint_kind(body->joints[j].name, &c->side[j]);
    if (c->kind[j] == MOCAP__GJ_ANKLE) c->ankles[c->n_ankles++] = (int)j;
  }

  /* Standing height: neutral pose with the root at 0, then lift it so the
   * soles (ankle centres minus the ankle height) touch z = 0. Without ankles
   * the lowest joint centre stands in for them. */
  double *sp = calloc(c->nseg * 3, sizeof(double)), *sq = calloc(c->nseg * 4, sizeof(double));
  if (!sp || !sq) {
    free(sp);
    free(sq);
    return mocap_error_set(err, MOCAP_E_NOMEM, NULL, 0, "simulator: out of memory");
  }
  double zero[3] = {0, 0, 0};
  mocap__gait neutral = c->g;
  neutral.motion = MOCAP_SIM_STATIC;
  mocap__gait saved = c->g;
  c->g = neutral;
  body_pose(c, 0.0, zero, sp, sq);
  double low = 0.0;
  int have = 0;
  for (size_t j = 0; j < c->nj; ++j) {
    if (c->n_ankles && c->kind[j] != MOCAP__GJ_ANKLE) continue;
    const mocap_joint *jt = &body->joints[j];
    double a[3];
    mocap_quat_rotate(sq + 4 * jt->parent, jt->parent_offset, a);
    double z = sp[3 * jt->parent + 2] + a[2];
    if (!have || z < low) low = z;
    have = 1;
  }
  c->z0 = MOCAP__SIM_ANKLE_HEIGHT - low;
  double root0[3] = {0.0, 0.0, c->z0};
  body_pose(c, 0.0, root0, sp, sq);
  ankle_mean(c, sp, sq, c->anchor);
  c->g = saved;
  free(sp);
  free(sq);

  /* Random per-sensor parameters, in body order: gyro bias xyz, accelerometer
   * bias xyz, magnetic error axis (3 normals), then the wobble frequencies and
   * phases (6 components x N sinusoids, frequency then phase). */
  if (opt->noise != MOCAP_SIM_NOISE_MTW) return MOCAP_OK;
  c->wob_f = calloc(c->nsen * 6 * MOCAP__SIM_WOBBLE_N + 1, sizeof(double));
  c->wob_ph = calloc(c->nsen * 6 * MOCAP__SIM_WOBBLE_N + 1, sizeof(double));
  if (!c->wob_f || !c->wob_ph)
    return mocap_error_set(err, MOCAP_E_NOMEM, NULL, 0, "simulator: out of memory");
  for (int k = 0; k < 6; ++k)
    c->wob_scale[k] = (k < 3 ? opt->wobble_angle : opt->wobble_pos) / MOCAP__SIM_WOBBLE_N;
  for (size_t i = 0; i < c->nsen; ++i) {
    for (int k = 0; k < 3; ++k) res->gyro_bias[3 * i + k] = opt->gyro_bias * mocap__rng_normal(rng);
    for (int k = 0; k < 3; ++k) res->acc_bias[3 * i + k] = opt->acc_bias * mocap__rng_normal(rng);
    double ax[3];
    for (int k = 0; k < 3; ++k) ax[k] = mocap__rng_normal(rng);
    double n = mocap_vec3_norm(ax);
    for (int k = 0; k < 3; ++k) ax[k] = n > 0.0 ? ax[k] * opt->mag_error / n : 0.0;
    mocap_quat_exp(ax, c->mag_q + 4 * i);
    for (size_t m = 0; m < 6 * MOCAP__SIM_WOBBLE_N; ++m) {
      size_t idx = i * 6 * MOCAP__SIM_WOBBLE_N + m;
      c->wob_f[idx] = MOCAP__SIM_WOBBLE_FMIN +
                      (MOCAP__SIM_WOBBLE_FMAX - MOCAP__SIM_WOBBLE_FMIN) * mocap__rng_uniform(rng);
      c->wob_ph[idx] = 2.0 * MOCAP__PI * mocap__rng_uniform(rng);
    }
  }
  return MOCAP_OK;
}

/* ---- running ------------------------------------------------------------ */

void mocap_sim_destroy(mocap_sim_result **res) {
  if (!res || !*res) return;
  mocap_sim_result *r = *res;
  free(r->time);
  free(r->seg_pos);
  free(r->seg_quat);
  free(r->sensor_pos);
  free(r->sensor_vel);
  free(r->sensor_quat);
  free(r->gyro_bias);
  free(r->acc_bias);
  mocap_recording_destroy(&r->rec);
  free(r);
  *res = NULL;
}

static int check_body(const mocap_body *b, mocap_error *err) {
  const char *p = b->path ? b->path : "body";
  if (b->n_segments == 0 || !b->segments)
    return mocap_error_set(err, MOCAP_E_MODEL, p, 0, "segments: none");
  if (b->root < 0 || (size_t)b->root >= b->n_segments)
    return mocap_error_set(err, MOCAP_E_MODEL, p, 0, "root: not a segment");
  for (size_t j = 0; j < b->n_joints; ++j)
    if (b->joints[j].parent < 0 || (size_t)b->joints[j].parent >= b->n_segments ||
        b->joints[j].child < 0 || (size_t)b->joints[j].child >= b->n_segments)
      return mocap_error_set(err, MOCAP_E_MODEL, p, 0, "joints[%zu]: bad segment index", j);
  for (size_t i = 0; i < b->n_sensors; ++i)
    if (b->sensors[i].segment < 0 || (size_t)b->sensors[i].segment >= b->n_segments)
      return mocap_error_set(err, MOCAP_E_MODEL, p, 0, "sensors[%zu]: bad segment index", i);
  return MOCAP_OK;
}

int mocap__sim_run_fd(const mocap_body *body, const mocap_sim_options *opt, double fd_step,
                      mocap_sim_result **out, mocap_error *err) {
  if (!out) return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "simulator: NULL output");
  *out = NULL;
  if (!body) return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "simulator: NULL body");
  int st = mocap_sim_options_validate(opt, err);
  if (st != MOCAP_OK) return st;
  if (!(fd_step > 0.0) || !isfinite(fd_step))
    return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "simulator: bad difference step %g",
                           fd_step);
  if ((st = check_body(body, err)) != MOCAP_OK) return st;

  size_t n = (size_t)floor(opt->duration_s * opt->imu_rate_hz + 1e-9) + 1;
  size_t nseg = body->n_segments, nsen = body->n_sensors;
  mocap_sim_result *r = calloc(1, sizeof *r);
  if (!r) return mocap_error_set(err, MOCAP_E_NOMEM, NULL, 0, "simulator: out of memory");
  r->n_samples = n;
  r->n_segments = nseg;
  r->n_sensors = nsen;
  r->time = mocap__calloc(n, sizeof(double));
  r->seg_pos = mocap__calloc(n * nseg * 3, sizeof(double));
  r->seg_quat = mocap__calloc(n * nseg * 4, sizeof(double));
  r->sensor_pos = mocap__calloc(n * nsen * 3 + 1, sizeof(double));
  r->sensor_vel = mocap__calloc(n * nsen * 3 + 1, sizeof(double));
  r->sensor_quat = mocap__calloc(n * nsen * 4 + 1, sizeof(double));
  r->gyro_bias = mocap__calloc(nsen * 3 + 1, sizeof(double));
  r->acc_bias = mocap__calloc(nsen * 3 + 1, sizeof(double));
  const char **names = calloc(nsen + 1, sizeof *names);
  if (!r->time || !r->seg_pos || !r->seg_quat || !r->sensor_pos || !r->sensor_vel ||
      !r->sensor_quat || !r->gyro_bias || !r->acc_bias || !names) {
    free(names);
    mocap_sim_destroy(&r);
    return mocap_error_set(err, MOCAP_E_NOMEM, NULL, 0, "simulator: out of memory");
  }
  for (size_t i = 0; i < nsen; ++i) names[i] = body->sensors[i].name;
  st = mocap_recording_create(nsen, n, opt->imu_rate_hz, names, 1, &r->rec);
  free(names);
  if (st != MOCAP_OK) {
    mocap_sim_destroy(&r);
    return mocap_error_set(err, st, NULL, 0, "simulator: cannot create the recording");
  }

  mocap__rng prng, nrng;
  mocap__rng_seed(&prng, opt->seed);
  mocap__rng_seed(&nrng, opt->seed ^ MOCAP__SIM_NOISE_STREAM);
  sim_ctx c;
  st = ctx_init(&c, body, opt, &prng, r, err);
  const int np = 2 * FD_HALF + 1;
  double *sp = calloc(nseg * 3, sizeof(double)), *sq = calloc(nseg * 4, sizeof(double));
  double *pp = calloc((size_t)np * nsen * 3 + 1, sizeof(double));
  double *pq = calloc((size_t)np * nsen * 4 + 1, sizeof(double));
  if (st == MOCAP_OK && (!sp || !sq || !pp || !pq))
    st = mocap_error_set(err, MOCAP_E_NOMEM, NULL, 0, "simulator: out of memory");
  if (st != MOCAP_OK) {
    free(sp);
    free(sq);
    free(pp);
    free(pq);
    ctx_free(&c);
    mocap_sim_destroy(&r);
    return st;
  }

  double inc = MOCAP__SIM_MAG_INCLINATION_DEG * MOCAP__PI / 180.0;
  r->mag_field[0] = cos(inc);
  r->mag_field[1] = 0.0;
  r->mag_field[2] = -sin(inc);
  const double gL[3] = {0.0, 0.0, -MOCAP__SIM_GRAVITY};
  int mtw = opt->noise == MOCAP_SIM_NOISE_MTW;
  double sg = mtw ? opt->gyro_density * sqrt(opt->imu_rate_hz) : 0.0;
  double sa = mtw ? opt->acc_density * sqrt(opt->imu_rate_hz) : 0.0;
  double sm = mtw ? opt->mag_density * sqrt(opt->imu_rate_hz) : 0.0;
  double base[2] = {0.0, 0.0};
  double h = fd_step;

  for (size_t k = 0; k < n; ++k) {
    double t = (double)k / opt->imu_rate_hz;
    r->time[k] = t;
    if (k > 0) {
      double d[2];
      base_displacement(&c.g, r->time[k - 1], t, d);
      base[0] += d[0];
      base[1] += d[1];
    }
    for (int j = -FD_HALF; j <= FD_HALF; ++j) {
      size_t o = (size_t)(j + FD_HALF);
      pose_at(&c, t + j * h, t, sp, sq, pp + o * nsen * 3, pq + o * nsen * 4);
      if (j == 0) {
        for (size_t s = 0; s < nseg; ++s) {
          double *P = r->seg_pos + (k * nseg + s) * 3;
          P[0] = sp[3 * s] + base[0];
          P[1] = sp[3 * s + 1] + base[1];
          P[2] = sp[3 * s + 2];
        }
        memcpy(r->seg_quat + k * nseg * 4, sq, nseg * 4 * sizeof(double));
      }
    }
    for (size_t i = 0; i < nsen; ++i) {
      const double *q0 = pq + ((size_t)FD_HALF * nsen + i) * 4;
      const double *p0 = pp + ((size_t)FD_HALF * nsen + i) * 3;
      double v[3] = {0, 0, 0}, a[3] = {0, 0, 0}, qd[4] = {0, 0, 0, 0};
      for (int o = 0; o < np; ++o) {
        const double *po = pp + ((size_t)o * nsen + i) * 3;
        const double *qo = pq + ((size_t)o * nsen + i) * 4;
        /* q and -q are the same rotation; difference the one near q0. */
        double sgn = (qo[0] * q0[0] + qo[1] * q0[1] + qo[2] * q0[2] + qo[3] * q0[3]) < 0 ? -1 : 1;
        for (int m = 0; m < 3; ++m) {
          /* Relative to p0 so the differences stay small numbers. */
          v[m] += FD1[o] * (po[m] - p0[m]);
          a[m] += FD2[o] * (po[m] - p0[m]);
        }
        for (int m = 0; m < 4; ++m) qd[m] += FD1[o] * sgn * qo[m];
      }
      for (int m = 0; m < 3; ++m) {
        v[m] /= h;
        a[m] /= h * h;
      }
      for (int m = 0; m < 4; ++m) qd[m] /= h;
      double qc[4], wq[4];
      mocap_quat_conj(q0, qc);
      mocap_quat_mul(qc, qd, wq);
      double omega[3] = {2.0 * wq[1], 2.0 * wq[2], 2.0 * wq[3]};
      double fl[3] = {a[0] - gL[0], a[1] - gL[1], a[2] - gL[2]}, f[3];
      mocap_quat_rotate_inv(q0, fl, f);
      double mL[3], m[3];
      mocap_quat_rotate(c.mag_q + 4 * i, r->mag_field, mL);
      mocap_quat_rotate_inv(q0, mL, m);

      double *P = r->sensor_pos + (k * nsen + i) * 3;
      P[0] = p0[0] + base[0];
      P[1] = p0[1] + base[1];
      P[2] = p0[2];
      memcpy(r->sensor_vel + (k * nsen + i) * 3, v, sizeof v);
      memcpy(r->sensor_quat + (k * nsen + i) * 4, q0, 4 * sizeof(double));

      double *G = MOCAP_REC_GYR(r->rec, i, k), *A = MOCAP_REC_ACC(r->rec, i, k),
             *M = MOCAP_REC_MAG(r->rec, i, k);
      for (int m2 = 0; m2 < 3; ++m2) {
        G[m2] = omega[m2] + r->gyro_bias[3 * i + m2];
        A[m2] = f[m2] + r->acc_bias[3 * i + m2];
        M[m2] = m[m2];
      }
      if (mtw) {
        /* Fixed draw order per sample and sensor: gyro xyz, acc xyz, mag xyz. */
        for (int m2 = 0; m2 < 3; ++m2) G[m2] += sg * mocap__rng_normal(&nrng);
        for (int m2 = 0; m2 < 3; ++m2) A[m2] += sa * mocap__rng_normal(&nrng);
        for (int m2 = 0; m2 < 3; ++m2) M[m2] += sm * mocap__rng_normal(&nrng);
        double nm = mocap_vec3_norm(M);
        if (nm > 0.0)
          for (int m2 = 0; m2 < 3; ++m2) M[m2] /= nm;
      }
    }
  }
  free(sp);
  free(sq);
  free(pp);
  free(pq);
  ctx_free(&c);
  *out = r;
  return MOCAP_OK;
}

int mocap_sim_run(const mocap_body *body, const mocap_sim_options *opt, mocap_sim_result **out,
                  mocap_error *err) {
  return mocap__sim_run_fd(body, opt, MOCAP__SIM_FD_STEP, out, err);
}

/* ---- writing ------------------------------------------------------------ */

static char *join_path(const char *dir, const char *name) {
  size_t len = strlen(dir) + strlen(name) + 2;
  char *p = malloc(len);
  if (p) snprintf(p, len, "%s/%s", dir, name);
  return p;
}

static char *cat2(const char *a, const char *b) {
  size_t len = strlen(a) + strlen(b) + 1;
  char *p = malloc(len);
  if (p) snprintf(p, len, "%s%s", a, b);
  return p;
}

/* A table whose columns are "<item>.<suffix>" for every item and suffix,
 * after an optional leading "time" column. */
static int named_table(size_t n_rows, int with_time, size_t n_items, const char *const *items,
                       size_t n_suf, const char *const *suf, mocap_table **out) {
  size_t nc = (with_time ? 1 : 0) + n_items * n_suf;
  char **names = calloc(nc + 1, sizeof *names);
  if (!names) return MOCAP_E_NOMEM;
  int st = MOCAP_OK;
  size_t c = 0;
  if (with_time) {
    names[c] = mocap__strdup("time");
    if (!names[c++]) st = MOCAP_E_NOMEM;
  }
  for (size_t i = 0; i < n_items && st == MOCAP_OK; ++i)
    for (size_t s = 0; s < n_suf && st == MOCAP_OK; ++s) {
      names[c] = cat2(items[i], suf[s]);
      if (!names[c++]) st = MOCAP_E_NOMEM;
    }
  if (st == MOCAP_OK) st = mocap_table_create(n_rows, nc, (const char *const *)names, out);
  for (size_t i = 0; i < nc; ++i) free(names[i]);
  free(names);
  return st;
}

static int write_table(mocap_table **t, const char *dir, const char *name, mocap_error *err) {
  char *p = join_path(dir, name);
  if (!p) {
    mocap_table_destroy(t);
    return mocap_error_set(err, MOCAP_E_NOMEM, NULL, 0, "simulator: out of memory");
  }
  int st = mocap_table_write(*t, p, 0, err);
  free(p);
  mocap_table_destroy(t);
  return st;
}

int mocap_sim_write(const mocap_sim_result *res, const mocap_body *body, const char *dir,
                    const char *stem, mocap_error *err) {
  if (!res || !body || !dir || !stem)
    return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "sim write: NULL argument");
  if (res->n_segments != body->n_segments || res->n_sensors != body->n_sensors)
    return mocap_error_set(err, MOCAP_E_INVALID, body->path, 0,
                           "sim write: the result was not simulated with this body");
  int st = mocap_recording_write(res->rec, dir, stem, err);
  if (st != MOCAP_OK) return st;
  size_t n = res->n_samples, nseg = res->n_segments, nsen = res->n_sensors;
  const char **seg_names = calloc(nseg + 1, sizeof *seg_names);
  const char **sen_names = calloc(nsen + 1, sizeof *sen_names);
  if (!seg_names || !sen_names) {
    free(seg_names);
    free(sen_names);
    return mocap_error_set(err, MOCAP_E_NOMEM, NULL, 0, "simulator: out of memory");
  }
  for (size_t s = 0; s < nseg; ++s) seg_names[s] = body->segments[s].name;
  for (size_t i = 0; i < nsen; ++i) sen_names[i] = body->sensors[i].name;
  mocap_table *t = NULL;

  st = mocap_table_from_poses(n, nseg, seg_names, res->time, res->seg_pos, res->seg_quat, &t);
  if (st != MOCAP_OK) st = mocap_error_set(err, st, NULL, 0, "truth_segments.tsv: cannot build");
  else st = write_table(&t, dir, "truth_segments.tsv", err);

  if (st == MOCAP_OK) {
    st = mocap_angles_table(body, n, res->time, res->seg_quat, &t);
    if (st != MOCAP_OK)
      st = mocap_error_set(err, st, NULL, 0, "truth_joint_angles.tsv: cannot build");
    else st = write_table(&t, dir, "truth_joint_angles.tsv", err);
  }

  if (st == MOCAP_OK) {
    static const char *const suf[10] = {".px", ".py", ".pz", ".qw", ".qx",
                                        ".qy", ".qz", ".vx", ".vy", ".vz"};
    st = named_table(n, 1, nsen, sen_names, 10, suf, &t);
    if (st != MOCAP_OK) {
      st = mocap_error_set(err, st, NULL, 0, "truth_sensors.tsv: cannot build");
    } else {
      for (size_t k = 0; k < n; ++k) {
        double *row = t->data + k * t->n_cols;
        row[0] = res->time[k];
        for (size_t i = 0; i < nsen; ++i) {
          double *c = row + 1 + 10 * i;
          memcpy(c, res->sensor_pos + (k * nsen + i) * 3, 3 * sizeof(double));
          memcpy(c + 3, res->sensor_quat + (k * nsen + i) * 4, 4 * sizeof(double));
          memcpy(c + 7, res->sensor_vel + (k * nsen + i) * 3, 3 * sizeof(double));
        }
      }
      st = write_table(&t, dir, "truth_sensors.tsv", err);
    }
  }

  if (st == MOCAP_OK) {
    /* One row; a numeric table cannot hold sensor names, so they are in the
     * column names. The field direction in L closes the row. */
    static const char *const suf[6] = {".gyro_bias_x", ".gyro_bias_y", ".gyro_bias_z",
                                       ".acc_bias_x",  ".acc_bias_y",  ".acc_bias_z"};
    static const char *const mag_item[1] = {"mag_field"};
    static const char *const mag_suf[3] = {".x", ".y", ".z"};
    mocap_table *tb = NULL, *tm = NULL;
    st = named_table(1, 0, nsen, sen_names, 6, suf, &tb);
    if (st == MOCAP_OK) st = named_table(1, 0, 1, mag_item, 3, mag_suf, &tm);
    if (st == MOCAP_OK) {
      size_t nc = tb->n_cols + tm->n_cols;
      const char **all = calloc(nc, sizeof *all);
      if (!all) {
        st = MOCAP_E_NOMEM;
      } else {
        for (size_t c = 0; c < tb->n_cols; ++c) all[c] = tb->names[c];
        for (size_t c = 0; c < tm->n_cols; ++c) all[tb->n_cols + c] = tm->names[c];
        st = mocap_table_create(1, nc, all, &t);
        free(all);
      }
    }
    mocap_table_destroy(&tb);
    mocap_table_destroy(&tm);
    if (st != MOCAP_OK) {
      st = mocap_error_set(err, st, NULL, 0, "truth_bias.tsv: cannot build");
    } else {
      for (size_t i = 0; i < nsen; ++i)
        for (int m = 0; m < 3; ++m) {
          t->data[6 * i + (size_t)m] = res->gyro_bias[3 * i + (size_t)m];
          t->data[6 * i + 3 + (size_t)m] = res->acc_bias[3 * i + (size_t)m];
        }
      for (int m = 0; m < 3; ++m) t->data[6 * nsen + (size_t)m] = res->mag_field[m];
      st = write_table(&t, dir, "truth_bias.tsv", err);
    }
  }
  free(seg_names);
  free(sen_names);
  return st;
}
