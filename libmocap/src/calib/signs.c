/* signs.c: the half-turn a functional calibration cannot see (calib.h,
 * docs/calibration.md, step 7b). The joint-axis fits give each segment's
 * heading up to the sign of its axis, and the references that decide the
 * sign (the walking direction after the still phase, the magnetometer, the
 * template) can all be missing or wrong: a recording whose still phase is at
 * its end, sensors mounted any way round. A segment turned by 180 degrees
 * about its vertical (z in the N-pose) then shows in the joint angles the
 * motion produces, which no body makes:
 *   - relative to its parent, as a joint rotation of about 180 degrees;
 *   - for the whole body at once, as flexion and abduction of the opposite
 *     sign at every joint (a conjugation by the half-turn keeps the rotation):
 *     knees that bend forwards, hips that flex backwards.
 * So the motion is replayed from the N-pose of the still phase (each sensor's
 * gyroscope less its still-phase mean, integrated from q^{LB} = identity),
 * each segment whose joint with its parent has a median |rotation| above 90
 * degrees is turned (parents first), and then the whole body is turned if the
 * angles of the turned body leave the anatomical ranges (anatomy.h) clearly
 * less often than those of the body as it is. A segment without a sensor
 * follows its parent in the replay: its joints' angles are zero (or the sum
 * of several joints'), so they say nothing and only joints with a sensor on
 * both sides are counted. Reads the recording, changes only the sensors'
 * q^{BS} in b. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "calib/calib_internal.h"
#include "core/util.h"
#include "mocap/anatomy.h"
#include "mocap/angles.h"
#include "mocap/filter.h"
#include "mocap/quat.h"
#include "mocap/vec3.h"

/* At most this many samples of the replay are kept (evenly spread). */
#define SIGNS_MAX_SAMPLES 20000
/* A joint whose median |rotation| exceeds this has a segment turned round. */
#define SIGNS_TURNED_DEG 90.0
/* The whole body is turned when the turned body's fraction of angles outside
 * their ranges is below SIGNS_GLOBAL_RATIO times the body's own, and below it
 * by at least SIGNS_GLOBAL_MARGIN. A ratio, not a difference of the fractions
 * in range, because how often a wrong body leaves its ranges depends on the
 * motion (knees bent forwards only while they bend): 8 % of the angles on 2
 * minutes of the simulated full-body `mixed`, against 0 % turned round. */
#define SIGNS_GLOBAL_RATIO 0.5
#define SIGNS_GLOBAL_MARGIN 0.02

static int cmp_double(const void *a, const void *b) {
  const double x = *(const double *)a, y = *(const double *)b;
  return x < y ? -1 : x > y;
}

/* q := q (x) Exp(w dt): one gyroscope step. */
static void step(double q[4], const double w[3], double dt) {
  double v[3] = {w[0] * dt, w[1] * dt, w[2] * dt}, e[4], t[4];
  mocap_quat_exp(v, e);
  mocap_quat_mul(q, e, t);
  mocap_quat_normalize(t);
  memcpy(q, t, sizeof t);
}

/* The half-turn about z. */
static const double HALF_TURN[4] = {0.0, 0.0, 0.0, 1.0};

/* Segments without a sensor (first[j] < 0) follow their parent, parents
 * first; those with no sensor above them keep the identity. */
static void follow_parents(const mocap_body *b, const int *first, double *seg_q, size_t n_rows) {
  for (size_t i = 0; i < b->n_joints; ++i) {
    const mocap_joint *J = &b->joints[b->joint_order[i]];
    if (first[J->child] >= 0) continue;
    for (size_t r = 0; r < n_rows; ++r)
      memcpy(seg_q + (r * b->n_segments + (size_t)J->child) * 4, seg_q + (r * b->n_segments + (size_t)J->parent) * 4,
             4 * sizeof(double));
  }
}

/* Turns segment j of the replay and the q^{BS} of its sensors in b. */
static void turn_segment(mocap_body *b, double *seg_q, size_t n_rows, int j) {
  for (size_t r = 0; r < n_rows; ++r) {
    double *q = seg_q + (r * b->n_segments + (size_t)j) * 4, t[4];
    mocap_quat_mul(q, HALF_TURN, t); /* q^{LB'} = q^{LB} Rz(pi): the segment frame turned */
    memcpy(q, t, sizeof t);
  }
  for (size_t s = 0; s < b->n_sensors; ++s) {
    if (b->sensors[s].segment != j) continue;
    double t[4];
    mocap_quat_mul(HALF_TURN, b->sensors[s].q_bs, t); /* q^{B'S} = Rz(pi)^c q^{BS} (Rz(pi) is its own inverse up to sign) */
    mocap_quat_normalize(t);
    memcpy(b->sensors[s].q_bs, t, sizeof t);
  }
}

/* The replay of a recording without a still phase (rep->still_quiet): the
 * quiet window is no N-pose, so a gyroscope replay from it carries each
 * joint's angle there as an offset, and the half-turned body's angles are
 * then as plausible as the body's own (4.4 against 5.0 % outside their
 * ranges on a simulated walk). The offline orientation filter (filter.h)
 * gives each sensor's inclination at every sample from gravity instead;
 * each sensor's filter heading is turned so that its segment faces L's x at
 * the window's start (the segments face about one way then). Fills the rows
 * of seg_q (segments with a sensor). */
static int replay_filtered(const mocap_body *b, const mocap_recording *rec, size_t k0, const int *first,
                           size_t stride, double *seg_q) {
  const size_t n = rec->n_samples, nseg = b->n_segments;
  double *fq = mocap__malloc(4 * n * sizeof *fq);
  if (!fq) return MOCAP_E_NOMEM;
  mocap_filter_options fo = mocap_filter_options_default(rec->rate_hz);
  for (size_t j = 0; j < nseg; ++j) {
    if (first[j] < 0) continue;
    const mocap_sensor *S = &b->sensors[first[j]];
    mocap_error err;
    if (mocap_filter_smooth(&fo, n, MOCAP_REC_GYR(rec, first[j], 0), MOCAP_REC_ACC(rec, first[j], 0), fq, NULL, NULL,
                            &err) != MOCAP_OK) {
      mocap__free(fq);
      return MOCAP_E_INVALID; /* a zero or non-finite sample: no replay, the check is skipped */
    }
    double qsb[4], qeb[4], x[3], ex[3] = {1, 0, 0}, qz[4];
    mocap_quat_conj(S->q_bs, qsb);
    mocap_quat_mul(fq + 4 * k0, qsb, qeb);
    mocap_quat_rotate(qeb, ex, x);
    const double psi = -atan2(x[1], x[0]);
    mocap__calib_quat_yaw(psi, qz);
    for (size_t k = 0; k < n; k += stride) {
      double t[4];
      mocap_quat_mul(qz, fq + 4 * k, t);
      mocap_quat_mul(t, qsb, seg_q + ((k / stride) * nseg + j) * 4);
    }
  }
  mocap__free(fq);
  return MOCAP_OK;
}

/* Fraction of (flexion, abduction) values outside their anatomical ranges,
 * over every joint of a known kind with a sensor on both sides, as they are
 * (sign +1) or negated (-1); *n_joints is how many joints were counted. */
static double out_of_range(const mocap_body *b, const int *first, const double *seg_q, size_t n_rows, double sign,
                           int *n_joints) {
  size_t out = 0, all = 0;
  *n_joints = 0;
  for (size_t j = 0; j < b->n_joints; ++j) {
    const mocap_joint *J = &b->joints[j];
    double lo[2], hi[2];
    if (first[J->parent] < 0 || first[J->child] < 0) continue;
    if (!mocap_anatomy_range(J->name, 0, &lo[0], &hi[0]) || !mocap_anatomy_range(J->name, 1, &lo[1], &hi[1])) continue;
    ++*n_joints;
    for (size_t r = 0; r < n_rows; ++r) {
      double deg[3];
      mocap_angles_joint(seg_q + (r * b->n_segments + (size_t)J->parent) * 4,
                         seg_q + (r * b->n_segments + (size_t)J->child) * 4, deg);
      for (int d = 0; d < 2; ++d) out += sign * deg[d] < lo[d] || sign * deg[d] > hi[d];
      all += 2;
    }
  }
  return all ? (double)out / (double)all : 0.0;
}

int mocap__calib_anatomical_signs(mocap_body *b, const mocap_recording *rec, size_t k0, size_t k1,
                                  mocap_calib_report *rep, const mocap_calib_options *opt) {
  const size_t ns = b->n_sensors, nseg = b->n_segments, n = rec->n_samples;
  if (b->n_joints == 0 || n < 2 || k1 <= k0) return MOCAP_OK;
  const size_t stride = n / SIGNS_MAX_SAMPLES + 1, n_rows = (n + stride - 1) / stride;
  double *seg_q = mocap__malloc(n_rows * nseg * 4 * sizeof *seg_q), *q = mocap__malloc(4 * ns * sizeof *q);
  double *bias = mocap__calloc(3 * ns + 1, sizeof *bias), *v = mocap__malloc((n_rows + 1) * sizeof *v);
  int *first = mocap__malloc((nseg + 1) * sizeof *first);
  if (!seg_q || !q || !bias || !v || !first) {
    mocap__free(seg_q), mocap__free(q), mocap__free(bias), mocap__free(v), mocap__free(first);
    return MOCAP_E_NOMEM;
  }
  const double dt = 1.0 / rec->rate_hz;
  for (size_t j = 0; j < nseg; ++j) first[j] = -1;
  for (size_t s = ns; s-- > 0;) first[b->sensors[s].segment] = (int)s;
  for (size_t s = 0; s < ns && !rep->still_quiet; ++s) {
    for (size_t k = k0; k < k1; ++k) mocap_vec3_add(bias + 3 * s, MOCAP_REC_GYR(rec, s, k), bias + 3 * s);
    mocap_vec3_scale(bias + 3 * s, 1.0 / (double)(k1 - k0), bias + 3 * s);
  }
  /* The replay: forwards from the still phase's start, then backwards. Each
   * sensor starts at q^{LS} = q^{BS} (its segment upright and facing L's x).
   * Without a still phase, the filtered replay above. */
  int filtered = 0;
  if (rep->still_quiet) {
    for (size_t r = 0; r < n_rows; ++r)
      for (size_t j = 0; j < nseg; ++j) mocap_quat_identity(seg_q + (r * nseg + j) * 4);
    const int st = replay_filtered(b, rec, k0, first, stride, seg_q);
    if (st == MOCAP_E_NOMEM) {
      mocap__free(seg_q), mocap__free(q), mocap__free(bias), mocap__free(v), mocap__free(first);
      return MOCAP_E_NOMEM;
    }
    filtered = st == MOCAP_OK;
  }
  for (int dir = 1; dir >= -1 && !filtered; dir -= 2) {
    for (size_t s = 0; s < ns; ++s) memcpy(q + 4 * s, b->sensors[s].q_bs, 4 * sizeof(double));
    for (size_t k = k0;;) {
      if (k % stride == 0)
        for (size_t j = 0; j < nseg; ++j) {
          double *out = seg_q + ((k / stride) * nseg + j) * 4;
          if (first[j] < 0) {
            mocap_quat_identity(out);
            continue;
          }
          double qsb[4];
          mocap_quat_conj(b->sensors[first[j]].q_bs, qsb);
          mocap_quat_mul(q + 4 * (size_t)first[j], qsb, out);
        }
      if (dir > 0 ? k + 1 >= n : k == 0) break;
      for (size_t s = 0; s < ns; ++s) {
        /* forwards: the rate of sample k carries k to k+1; backwards the
         * rate of k-1 carries k-1 to k, undone */
        const size_t kk = dir > 0 ? k : k - 1;
        double w[3];
        mocap_vec3_sub(MOCAP_REC_GYR(rec, s, kk), bias + 3 * s, w);
        step(q + 4 * s, w, dir * dt);
      }
      k = dir > 0 ? k + 1 : k - 1;
    }
  }
  /* Relative half-turns, parents first. A segment whose parent has no
   * sensor is compared with the nearest segment above it that has one (the
   * parent follows it): the joints between add up, but a median rotation of
   * more than 90 degrees about the long axis is still no body's (the upper
   * arm against the trunk where the shoulders have no sensor). */
  follow_parents(b, first, seg_q, n_rows);
  for (size_t i = 0; i < b->n_joints; ++i) {
    const mocap_joint *J = &b->joints[b->joint_order[i]];
    int above = J->parent;
    while (above >= 0 && first[above] < 0) {
      const int pj = b->segments[above].parent_joint;
      above = pj >= 0 ? b->joints[pj].parent : -1;
    }
    if (first[J->child] < 0 || above < 0) continue;
    for (size_t r = 0; r < n_rows; ++r) {
      double deg[3];
      mocap_angles_joint(seg_q + (r * nseg + (size_t)J->parent) * 4, seg_q + (r * nseg + (size_t)J->child) * 4, deg);
      v[r] = fabs(deg[2]);
    }
    qsort(v, n_rows, sizeof *v, cmp_double);
    if (v[n_rows / 2] > SIGNS_TURNED_DEG) {
      if (opt->log)
        opt->log(opt->log_user, "%s: median |rotation| %.0f deg: segment '%s' is turned round; turned back", J->name,
                 v[n_rows / 2], b->segments[J->child].name);
      turn_segment(b, seg_q, n_rows, J->child);
      follow_parents(b, first, seg_q, n_rows);
      for (size_t s = 0; s < ns; ++s)
        if (b->sensors[s].segment == J->child) rep->sensors[s].half_turned ^= 1;
    }
  }
  /* The whole body. */
  int n_counted;
  const double keep = out_of_range(b, first, seg_q, n_rows, 1.0, &n_counted),
               flip = out_of_range(b, first, seg_q, n_rows, -1.0, &n_counted);
  const int turn = flip < SIGNS_GLOBAL_RATIO * keep && flip < keep - SIGNS_GLOBAL_MARGIN;
  if (opt->log)
    opt->log(opt->log_user,
             "half-turn check: %.1f %% of the flexion and abduction angles of %d joints outside their anatomical "
             "ranges, %.1f %% with the body turned round%s",
             100.0 * keep, n_counted, 100.0 * flip, turn ? ": the body faces backwards; every segment turned" : "");
  if (turn) {
    for (size_t j = 0; j < nseg; ++j) turn_segment(b, seg_q, n_rows, (int)j);
    for (size_t s = 0; s < ns; ++s) rep->sensors[s].half_turned ^= 1;
  }
  rep->anatomical_fraction = 1.0 - (turn ? flip : keep);
  mocap__free(seg_q), mocap__free(q), mocap__free(bias), mocap__free(v), mocap__free(first);
  return MOCAP_OK;
}
