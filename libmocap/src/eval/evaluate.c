/* evaluate.c: joint-angle evaluation against a reference with the field's
 * alignment (evaluate.h, docs/evaluate.md).
 *
 * Alignment of one joint, R_ref(t) ~ A R_est(t) B: the cost
 *   f(A, B) = sum_t |R_ref - A R_est B|_F^2 = 6 n - 2 sum_t tr(R_ref^T A R_est B)
 * is minimised alternately over A and over B; each step maximises a trace
 * tr(X M) over rotations X (orthogonal Procrustes), solved exactly by Horn's
 * quaternion method: the eigenvector of the largest eigenvalue of a 4x4
 * symmetric matrix built from M. With B fixed, M_A = sum_t R_est B R_ref^T;
 * with A fixed, M_B = sum_t R_ref^T A R_est. Both are linear in the other
 * factor through the 9x9 moment C[(i,j),(l,k)] = sum_t R_est[i][j] R_ref[l][k],
 * which is formed once per joint and lag, so an iteration costs O(1) in n.
 * Touches core, io (tables) and the angles of eval only. */
#include "mocap/evaluate.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "core/util.h"
#include "io/atomic.h"
#include "mocap/angles.h"
#include "mocap/quat.h"

/* Jacobi sweeps for the 4x4 eigenproblem; it converges in 5-6. */
#define EVAL_JACOBI_SWEEPS 50
/* Jacobi stops when the off-diagonal energy is this small relative to the
 * diagonal's (about machine precision squared), or absolutely tiny. */
#define EVAL_JACOBI_REL 1e-34
#define EVAL_JACOBI_ABS 1e-300
/* Slerp falls back to normalised linear interpolation when the two
 * quaternions' dot product is within this of 1 (sin(theta) ~ 0). */
#define EVAL_SLERP_LINEAR 1e-12
/* Slack in counting how many reference steps fit in max_lag_s, so 0.05 s at
 * 100 Hz gives 5 steps despite rounding. */
#define EVAL_LAG_STEP_SLACK 1e-9

static const char *const ANGLE_NAMES[3] = {"flexion", "abduction", "rotation"};

mocap_eval_options mocap_eval_options_default(void) {
  mocap_eval_options o;
  o.align = MOCAP_EVAL_ALIGN_JOINT;
  o.max_lag_s = MOCAP_EVAL_DEFAULT_MAX_LAG_S;
  o.t_from = -INFINITY;
  o.t_to = INFINITY;
  o.align_iterations = MOCAP_EVAL_DEFAULT_ALIGN_ITERATIONS;
  o.align_tol = MOCAP_EVAL_DEFAULT_ALIGN_TOL;
  return o;
}

int mocap_eval_options_validate(const mocap_eval_options *o, mocap_error *err) {
  if (!o) return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "evaluate options: NULL");
  if (o->align != MOCAP_EVAL_ALIGN_JOINT && o->align != MOCAP_EVAL_ALIGN_NONE && o->align != MOCAP_EVAL_ALIGN_OFFSET)
    return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "evaluate options: align: unknown value %d", (int)o->align);
  if (!(o->max_lag_s >= 0) || !isfinite(o->max_lag_s))
    return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "evaluate options: max_lag_s: must be finite and >= 0");
  if (isnan(o->t_from) || isnan(o->t_to) || o->t_to < o->t_from)
    return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "evaluate options: t_to (%g) is before t_from (%g)", o->t_to,
                           o->t_from);
  if (o->align_iterations < 1)
    return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "evaluate options: align_iterations: must be >= 1");
  if (!(o->align_tol > 0))
    return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "evaluate options: align_tol: must be > 0");
  return MOCAP_OK;
}

/* ------------------------------------------------------------- series */

void mocap_eval_series_destroy(mocap_eval_series **s) {
  if (!s || !*s) return;
  mocap_eval_series *x = *s;
  mocap__free(x->time);
  mocap__free(x->rot);
  mocap__free(x->angles);
  mocap__free(x->present);
  if (x->missing) mocap__free_strings(x->missing, x->n_joints);
  mocap__free(x->source);
  mocap__free(x);
  *s = NULL;
}

static int series_alloc(const mocap_body *body, size_t n_rows, const char *name, mocap_eval_series **out,
                        mocap_error *err) {
  *out = NULL;
  mocap_eval_series *s = mocap__calloc(1, sizeof *s);
  if (!s) return mocap_error_set(err, MOCAP_E_NOMEM, name, 0, "out of memory");
  s->n_rows = n_rows;
  s->n_joints = body->n_joints;
  size_t nj = body->n_joints ? body->n_joints : 1;
  s->time = mocap__calloc(n_rows ? n_rows : 1, sizeof *s->time);
  s->rot = mocap__calloc((n_rows ? n_rows : 1) * nj * 4, sizeof *s->rot);
  s->angles = mocap__calloc((n_rows ? n_rows : 1) * nj * 3, sizeof *s->angles);
  s->present = mocap__calloc(nj, 1);
  s->missing = mocap__calloc(nj, sizeof *s->missing);
  s->source = mocap__strdup(name ? name : "(memory)");
  if (!s->time || !s->rot || !s->angles || !s->present || !s->missing || !s->source) {
    mocap_eval_series_destroy(&s);
    return mocap_error_set(err, MOCAP_E_NOMEM, name, 0, "out of memory");
  }
  *out = s;
  return MOCAP_OK;
}

/* The end of every series builder: hands s to *out when st is MOCAP_OK,
 * else destroys it; returns st. */
static int series_finish(mocap_eval_series *s, int st, mocap_eval_series **out) {
  if (st) {
    mocap_eval_series_destroy(&s);
    return st;
  }
  *out = s;
  return MOCAP_OK;
}

/* The start of a series read from a table (segments or angles): checks the
 * arguments, finds the 'time' column, allocates the series, fills its times. */
static int series_begin_table(const mocap_body *body, const mocap_table *t, const char *name,
                              mocap_eval_series **out, mocap_error *err) {
  if (!body || !t) return mocap_error_set(err, MOCAP_E_INVALID, name, 0, "NULL body or table");
  int tcol = mocap_table_find(t, "time");
  if (tcol < 0) return mocap_error_set(err, MOCAP_E_PARSE, name, 1, "no 'time' column");
  int st = series_alloc(body, t->n_rows, name, out, err);
  if (st) return st;
  for (size_t r = 0; r < t->n_rows; ++r) (*out)->time[r] = t->data[r * t->n_cols + (size_t)tcol];
  return MOCAP_OK;
}

static int set_missing(mocap_eval_series *s, size_t j, const char *fmt, const char *a, const char *b) {
  char msg[400];
  snprintf(msg, sizeof msg, fmt, a, b);
  s->missing[j] = mocap__strdup(msg);
  return s->missing[j] ? MOCAP_OK : MOCAP_E_NOMEM;
}

static int check_times(const mocap_eval_series *s, const char *name, mocap_error *err) {
  for (size_t r = 0; r < s->n_rows; ++r) {
    if (!isfinite(s->time[r]))
      return mocap_error_set(err, MOCAP_E_PARSE, name, 0, "time: not finite in row %zu", r + 1);
    if (r > 0 && !(s->time[r] > s->time[r - 1]))
      return mocap_error_set(err, MOCAP_E_PARSE, name, 0, "time: not increasing at row %zu (%.9g after %.9g)", r + 1,
                             s->time[r], s->time[r - 1]);
  }
  return MOCAP_OK;
}

/* Copies segment g's orientation from the four columns col (w, x, y, z) of
 * the row-major data [row][n_cols] into q [row][segment][4], marks it known. */
static void copy_segment_quat(double *q, size_t ns, size_t g, size_t nr, const double *data, size_t n_cols,
                              const int col[4], unsigned char *known) {
  known[g] = 1;
  for (size_t r = 0; r < nr; ++r)
    for (int c = 0; c < 4; ++c) q[(r * ns + g) * 4 + (size_t)c] = data[r * n_cols + (size_t)col[c]];
}

/* Marks one joint sample unknown: rotation and angles all NaN. */
static void set_unknown(double rot[4], double ang[3]) {
  for (int c = 0; c < 4; ++c) rot[c] = NAN;
  for (int c = 0; c < 3; ++c) ang[c] = NAN;
}

/* Fills rot and angles of every joint whose segments are both known from the
 * segment orientations q [row][segment][4] (known[segment]). */
static int series_from_segment_quats(const mocap_body *body, mocap_eval_series *s, const double *q,
                                     const unsigned char *known, const char *what) {
  size_t ns = body->n_segments, nj = body->n_joints;
  for (size_t j = 0; j < nj; ++j) {
    const mocap_joint *J = &body->joints[j];
    if (!known[J->parent] || !known[J->child]) {
      int seg = !known[J->parent] ? J->parent : J->child;
      if (set_missing(s, j, what, body->segments[seg].name, J->name)) return MOCAP_E_NOMEM;
      continue;
    }
    s->present[j] = 1;
    for (size_t r = 0; r < s->n_rows; ++r) {
      const double *qp = q + (r * ns + (size_t)J->parent) * 4, *qc = q + (r * ns + (size_t)J->child) * 4;
      double *rot = s->rot + (r * nj + j) * 4, *ang = s->angles + (r * nj + j) * 3;
      int ok = 1;
      for (int c = 0; c < 4; ++c) ok &= isfinite(qp[c]) && isfinite(qc[c]);
      if (!ok) {
        set_unknown(rot, ang);
        continue;
      }
      double a[4], b[4], pc[4];
      memcpy(a, qp, sizeof a);
      memcpy(b, qc, sizeof b);
      mocap_quat_normalize(a);
      mocap_quat_normalize(b);
      mocap_quat_conj(a, pc);
      mocap_quat_mul(pc, b, rot);
      mocap_quat_normalize(rot);
      double R[9];
      mocap_quat_to_rotmat(rot, R);
      mocap_angles_from_rotmat(R, ang);
    }
  }
  return MOCAP_OK;
}

int mocap_eval_series_from_segments(const mocap_body *body, const mocap_table *t, const char *name,
                                    mocap_eval_series **out, mocap_error *err) {
  static const char *const qc[4] = {"qw", "qx", "qy", "qz"};
  if (!out) return MOCAP_E_INVALID;
  *out = NULL;
  mocap_eval_series *s = NULL;
  int st = series_begin_table(body, t, name, &s, err);
  if (st) return st;
  size_t ns = body->n_segments, nr = t->n_rows;
  double *q = mocap__calloc((nr ? nr : 1) * ns * 4, sizeof *q);
  unsigned char *known = mocap__calloc(ns ? ns : 1, 1);
  if (!q || !known) st = mocap_error_set(err, MOCAP_E_NOMEM, name, 0, "out of memory");
  for (size_t g = 0; g < ns && !st; ++g) {
    int col[4], n_found = 0;
    for (int c = 0; c < 4; ++c) {
      char nm[300];
      snprintf(nm, sizeof nm, "%s.%s", body->segments[g].name, qc[c]);
      col[c] = mocap_table_find(t, nm);
      n_found += col[c] >= 0;
    }
    if (n_found == 0) continue;
    if (n_found != 4) {
      st = mocap_error_set(err, MOCAP_E_PARSE, name, 1, "segment '%s': needs all of .qw .qx .qy .qz",
                           body->segments[g].name);
      break;
    }
    copy_segment_quat(q, ns, g, nr, t->data, t->n_cols, col, known);
  }
  if (!st) st = check_times(s, name, err);
  if (!st && series_from_segment_quats(body, s, q, known, "no orientation of segment '%s' (joint %s)"))
    st = mocap_error_set(err, MOCAP_E_NOMEM, name, 0, "out of memory");
  mocap__free(q);
  mocap__free(known);
  return series_finish(s, st, out);
}

int mocap_eval_series_from_angles(const mocap_body *body, const mocap_table *t, const char *name,
                                  mocap_eval_series **out, mocap_error *err) {
  if (!out) return MOCAP_E_INVALID;
  *out = NULL;
  mocap_eval_series *s = NULL;
  int st = series_begin_table(body, t, name, &s, err);
  if (st) return st;
  s->from_angles = 1;
  size_t nj = body->n_joints, nr = t->n_rows;
  for (size_t j = 0; j < nj && !st; ++j) {
    int col[3], n_found = 0;
    for (int a = 0; a < 3; ++a) {
      char nm[300];
      snprintf(nm, sizeof nm, "%s.%s", body->joints[j].name, ANGLE_NAMES[a]);
      col[a] = mocap_table_find(t, nm);
      n_found += col[a] >= 0;
    }
    if (n_found == 0) {
      if (set_missing(s, j, "no angles of joint '%s'%s", body->joints[j].name, ""))
        st = mocap_error_set(err, MOCAP_E_NOMEM, name, 0, "out of memory");
      continue;
    }
    if (n_found != 3) {
      st = mocap_error_set(err, MOCAP_E_PARSE, name, 1, "joint '%s': needs all of .flexion .abduction .rotation",
                           body->joints[j].name);
      break;
    }
    s->present[j] = 1;
    for (size_t r = 0; r < nr; ++r) {
      double *ang = s->angles + (r * nj + j) * 3, *rot = s->rot + (r * nj + j) * 4;
      int ok = 1;
      for (int a = 0; a < 3; ++a) {
        ang[a] = t->data[r * t->n_cols + (size_t)col[a]];
        ok &= isfinite(ang[a]);
      }
      if (ok)
        mocap_angles_to_quat(ang, rot);
      else
        for (int c = 0; c < 4; ++c) rot[c] = NAN;
    }
  }
  if (!st) st = check_times(s, name, err);
  return series_finish(s, st, out);
}

static const char *const MVN_BVH[7] = {"Hips",    "RightHip", "RightKnee", "RightAnkle",
                                       "LeftHip", "LeftKnee", "LeftAnkle"};
static const char *const MVN_SEG[7] = {"pelvis",      "r_upper_leg", "r_lower_leg", "r_foot",
                                       "l_upper_leg", "l_lower_leg", "l_foot"};

size_t mocap_eval_mvn_map(const char *const **bvh_names, const char *const **segment_names) {
  if (bvh_names) *bvh_names = MVN_BVH;
  if (segment_names) *segment_names = MVN_SEG;
  return 7;
}

int mocap_eval_series_from_bvh(const mocap_body *body, const mocap_bvh *bvh, const char *const *map_bvh,
                               const char *const *map_segment, size_t n_map, mocap_eval_series **out,
                               mocap_error *err) {
  if (!out) return MOCAP_E_INVALID;
  *out = NULL;
  const char *name = bvh && bvh->path ? bvh->path : "bvh";
  if (!body || !bvh) return mocap_error_set(err, MOCAP_E_INVALID, name, 0, "NULL body or BVH");
  size_t ns = body->n_segments, nf = bvh->n_frames;
  int *which = mocap__malloc((ns ? ns : 1) * sizeof *which);
  if (!which) return mocap_error_set(err, MOCAP_E_NOMEM, name, 0, "out of memory");
  int st = MOCAP_OK;
  for (size_t i = 0; i < n_map; ++i) {
    if (mocap_body_find_segment(body, map_segment[i]) < 0) {
      st = mocap_error_set(err, MOCAP_E_PARSE, name, 0, "map: segment '%s' is not in body '%s'", map_segment[i],
                           body->name ? body->name : "");
      break;
    }
    if (mocap_bvh_find_joint(bvh, map_bvh[i]) < 0) {
      st = mocap_error_set(err, MOCAP_E_PARSE, name, 0, "map: no BVH joint '%s' (for segment '%s')", map_bvh[i],
                           map_segment[i]);
      break;
    }
  }
  unsigned char *known = mocap__calloc(ns ? ns : 1, 1);
  for (size_t g = 0; g < ns && !st && known; ++g) {
    const char *seg = body->segments[g].name;
    which[g] = -1;
    for (size_t i = 0; i < n_map && which[g] < 0; ++i)
      if (strcmp(map_segment[i], seg) == 0) which[g] = mocap_bvh_find_joint(bvh, map_bvh[i]);
    if (which[g] < 0) which[g] = mocap_bvh_find_joint(bvh, seg);
    for (size_t i = 0; i < 7 && which[g] < 0; ++i)
      if (strcmp(MVN_SEG[i], seg) == 0) which[g] = mocap_bvh_find_joint(bvh, MVN_BVH[i]);
    known[g] = which[g] >= 0;
  }
  mocap_eval_series *s = NULL;
  if (!known && !st) st = mocap_error_set(err, MOCAP_E_NOMEM, name, 0, "out of memory");
  if (!st) st = series_alloc(body, nf, name, &s, err);
  double *q = NULL, *g = NULL;
  if (!st) {
    q = mocap__calloc((nf ? nf : 1) * ns * 4, sizeof *q);
    g = mocap__calloc(bvh->n_joints ? bvh->n_joints * 4 : 4, sizeof *g);
    if (!q || !g) st = mocap_error_set(err, MOCAP_E_NOMEM, name, 0, "out of memory");
  }
  for (size_t k = 0; k < nf && !st; ++k) {
    s->time[k] = (double)k * bvh->frame_time;
    mocap_bvh_frame_pose(bvh, k, g, NULL);
    for (size_t sg = 0; sg < ns; ++sg)
      if (known[sg]) mocap_bvh_to_local(g + 4 * (size_t)which[sg], q + (k * ns + sg) * 4);
  }
  if (!st && series_from_segment_quats(body, s, q, known, "no BVH joint for segment '%s' (joint %s; give --map)"))
    st = mocap_error_set(err, MOCAP_E_NOMEM, name, 0, "out of memory");
  mocap__free(q);
  mocap__free(g);
  mocap__free(which);
  mocap__free(known);
  return series_finish(s, st, out);
}

int mocap_eval_series_from_channels(const mocap_body *body, const mocap_channels *ch, const char *name,
                                    mocap_eval_series **out, mocap_error *err) {
  static const char *const comp1[4] = {"quat_w", "quat_x", "quat_y", "quat_z"};
  static const char *const comp2[4] = {"w", "x", "y", "z"};
  if (!out) return MOCAP_E_INVALID;
  *out = NULL;
  if (!body || !ch) return mocap_error_set(err, MOCAP_E_INVALID, name, 0, "NULL body or channels");
  size_t ns = body->n_segments, nr = ch->n_samples, nc = ch->n_channels;
  mocap_eval_series *s = NULL;
  int st = series_alloc(body, nr, name, &s, err);
  if (st) return st;
  int tcol = -1;
  for (size_t c = 0; c < nc; ++c)
    if (strcmp(ch->name[c], "time") == 0 && strcmp(ch->type[c], "LATENCY") == 0) tcol = (int)c;
  if (tcol < 0 && !(ch->rate_hz > 0))
    st = mocap_error_set(err, MOCAP_E_PARSE, name, 0, "no 'time' LATENCY channel and no SamplingFrequency");
  for (size_t r = 0; r < nr && !st; ++r)
    s->time[r] = tcol >= 0 ? ch->data[r * nc + (size_t)tcol] : (double)r / ch->rate_hz;
  double *q = mocap__calloc((nr ? nr : 1) * ns * 4, sizeof *q);
  unsigned char *known = mocap__calloc(ns ? ns : 1, 1);
  if (!st && (!q || !known)) st = mocap_error_set(err, MOCAP_E_NOMEM, name, 0, "out of memory");
  for (size_t g = 0; g < ns && !st; ++g) {
    int col[4], n_found = 0;
    for (int c = 0; c < 4; ++c) {
      col[c] = mocap_channels_find(ch, body->segments[g].name, "ORNT", comp1[c]);
      if (col[c] < 0) col[c] = mocap_channels_find(ch, body->segments[g].name, "ORNT", comp2[c]);
      n_found += col[c] >= 0;
    }
    if (n_found == 0) continue;
    if (n_found != 4) {
      st = mocap_error_set(err, MOCAP_E_PARSE, name, 0, "tracked point '%s': ORNT needs components quat_w .. quat_z",
                           body->segments[g].name);
      break;
    }
    copy_segment_quat(q, ns, g, nr, ch->data, nc, col, known);
  }
  if (!st) st = check_times(s, name, err);
  if (!st && series_from_segment_quats(body, s, q, known, "no ORNT channels of segment '%s' (joint %s)"))
    st = mocap_error_set(err, MOCAP_E_NOMEM, name, 0, "out of memory");
  mocap__free(q);
  mocap__free(known);
  return series_finish(s, st, out);
}

/* ------------------------------------------------------------- alignment */

/* Eigenvector of the largest eigenvalue of a symmetric 4x4 (cyclic Jacobi). */
static void sym4_max_eigvec(double N[16], double v[4]) {
  double V[16] = {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1};
  for (int sweep = 0; sweep < EVAL_JACOBI_SWEEPS; ++sweep) {
    double off = 0, diag = 0;
    for (int p = 0; p < 4; ++p) {
      diag += N[p * 4 + p] * N[p * 4 + p];
      for (int q = p + 1; q < 4; ++q) off += N[p * 4 + q] * N[p * 4 + q];
    }
    if (off <= EVAL_JACOBI_ABS || off <= EVAL_JACOBI_REL * diag) break;
    for (int p = 0; p < 3; ++p)
      for (int q = p + 1; q < 4; ++q) {
        double apq = N[p * 4 + q];
        if (apq == 0.0) continue;
        double theta = (N[q * 4 + q] - N[p * 4 + p]) / (2.0 * apq);
        double t = (theta >= 0 ? 1.0 : -1.0) / (fabs(theta) + sqrt(theta * theta + 1.0));
        double c = 1.0 / sqrt(t * t + 1.0), s = t * c;
        for (int k = 0; k < 4; ++k) { /* columns p, q */
          double akp = N[k * 4 + p], akq = N[k * 4 + q];
          N[k * 4 + p] = c * akp - s * akq;
          N[k * 4 + q] = s * akp + c * akq;
        }
        for (int k = 0; k < 4; ++k) { /* rows p, q */
          double apk = N[p * 4 + k], aqk = N[q * 4 + k];
          N[p * 4 + k] = c * apk - s * aqk;
          N[q * 4 + k] = s * apk + c * aqk;
        }
        for (int k = 0; k < 4; ++k) {
          double vkp = V[k * 4 + p], vkq = V[k * 4 + q];
          V[k * 4 + p] = c * vkp - s * vkq;
          V[k * 4 + q] = s * vkp + c * vkq;
        }
      }
  }
  int best = 0;
  for (int p = 1; p < 4; ++p)
    if (N[p * 4 + p] > N[best * 4 + best]) best = p;
  for (int k = 0; k < 4; ++k) v[k] = V[k * 4 + best];
  mocap_quat_normalize(v);
  if (v[0] < 0)
    for (int k = 0; k < 4; ++k) v[k] = -v[k];
}

/* The rotation X maximising tr(X M) (Horn 1987: with S = M, the quaternion
 * of the largest eigenvalue of N(S) maximises sum b.(X a) = tr(X sum a b^T)). */
static void procrustes(const double M[9], double q[4]) {
  double Sxx = M[0], Sxy = M[1], Sxz = M[2], Syx = M[3], Syy = M[4], Syz = M[5], Szx = M[6], Szy = M[7], Szz = M[8];
  /* clang-format off */
  double N[16] = {Sxx + Syy + Szz, Syz - Szy,        Szx - Sxz,        Sxy - Syx,
                  Syz - Szy,       Sxx - Syy - Szz,  Sxy + Syx,        Szx + Sxz,
                  Szx - Sxz,       Sxy + Syx,        -Sxx + Syy - Szz, Syz + Szy,
                  Sxy - Syx,       Szx + Sxz,        Syz + Szy,        -Sxx - Syy + Szz};
  /* clang-format on */
  sym4_max_eigvec(N, q);
}

/* C[(i*3+j)*9 + (l*3+k)] = sum_t Rest[i][j] Rref[l][k] over finite rows. */
static size_t moments(size_t n, const double *q_est, size_t est_stride, const double *q_ref, size_t ref_stride,
                      double C[81]) {
  memset(C, 0, 81 * sizeof *C);
  size_t used = 0;
  for (size_t t = 0; t < n; ++t) {
    const double *a = q_est + t * est_stride, *b = q_ref + t * ref_stride;
    if (!isfinite(a[0] + a[1] + a[2] + a[3] + b[0] + b[1] + b[2] + b[3])) continue;
    double Re[9], Rr[9];
    mocap_quat_to_rotmat(a, Re);
    mocap_quat_to_rotmat(b, Rr);
    for (int x = 0; x < 9; ++x)
      for (int y = 0; y < 9; ++y) C[x * 9 + y] += Re[x] * Rr[y];
    ++used;
  }
  return used;
}

static int fit_from_moments(const double C[81], int max_it, double tol, double A[4], double B[4]) {
  double qa[4] = {1, 0, 0, 0}, qb[4] = {1, 0, 0, 0};
  int it = 0;
  while (it < max_it) {
    ++it;
    double Ra[9], Rb[9], M[9], na[4], nb[4];
    /* A step: M_A[i][l] = sum_{j,k} C[(i,j),(l,k)] B[j][k]. */
    mocap_quat_to_rotmat(qb, Rb);
    for (int i = 0; i < 3; ++i)
      for (int l = 0; l < 3; ++l) {
        double s = 0;
        for (int j = 0; j < 3; ++j)
          for (int k = 0; k < 3; ++k) s += C[(i * 3 + j) * 9 + l * 3 + k] * Rb[j * 3 + k];
        M[i * 3 + l] = s;
      }
    procrustes(M, na);
    /* B step: M_B[i][l] = sum_t (R_ref^T A R_est)[i][l]
     *        = sum_{j,k} A[j][k] C[(k,l),(j,i)]. */
    mocap_quat_to_rotmat(na, Ra);
    for (int i = 0; i < 3; ++i)
      for (int l = 0; l < 3; ++l) {
        double s = 0;
        for (int j = 0; j < 3; ++j)
          for (int k = 0; k < 3; ++k) s += Ra[j * 3 + k] * C[(k * 3 + l) * 9 + j * 3 + i];
        M[i * 3 + l] = s;
      }
    procrustes(M, nb);
    double da = mocap_quat_angle_between(qa, na), db = mocap_quat_angle_between(qb, nb);
    memcpy(qa, na, sizeof qa);
    memcpy(qb, nb, sizeof qb);
    if (da <= tol && db <= tol) break;
  }
  memcpy(A, qa, sizeof qa);
  memcpy(B, qb, sizeof qb);
  return it;
}

int mocap_eval_fit_alignment(size_t n, const double *q_est, const double *q_ref, int max_iterations, double tol,
                             double A[4], double B[4]) {
  if (!q_est || !q_ref || !A || !B || max_iterations < 1 || !(tol > 0)) return MOCAP_E_INVALID;
  double C[81];
  if (moments(n, q_est, 4, q_ref, 4, C) == 0) return MOCAP_E_INVALID;
  return fit_from_moments(C, max_iterations, tol, A, B);
}

/* ------------------------------------------------------------- evaluation */

static double wrap180(double d) {
  d = fmod(d + 180.0, 360.0);
  if (d < 0) d += 360.0;
  return d - 180.0;
}

/* Index i with time[i] <= t < time[i+1] (time[n-2] for t at the end), or -1. */
static long bracket(const double *time, size_t n, double t) {
  if (n < 2 || t < time[0] - MOCAP_EVAL_TIME_TOL || t > time[n - 1] + MOCAP_EVAL_TIME_TOL) return -1;
  size_t lo = 0, hi = n - 1;
  while (hi - lo > 1) {
    size_t mid = lo + (hi - lo) / 2;
    if (time[mid] <= t)
      lo = mid;
    else
      hi = mid;
  }
  return (long)lo;
}

static void slerp(const double a[4], const double b[4], double u, double out[4]) {
  double bb[4] = {b[0], b[1], b[2], b[3]};
  double d = a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3];
  if (d < 0) {
    d = -d;
    for (int c = 0; c < 4; ++c) bb[c] = -bb[c];
  }
  if (d > 1.0 - EVAL_SLERP_LINEAR) {
    for (int c = 0; c < 4; ++c) out[c] = a[c] + u * (bb[c] - a[c]);
  } else {
    double th = acos(d), s = sin(th);
    double wa = sin((1 - u) * th) / s, wb = sin(u * th) / s;
    for (int c = 0; c < 4; ++c) out[c] = wa * a[c] + wb * bb[c];
  }
  mocap_quat_normalize(out);
}

/* The estimate of joint j at time t: rotation and angles (NaN if unknown). */
static void est_at(const mocap_eval_series *e, size_t j, double t, double rot[4], double ang[3]) {
  long i = bracket(e->time, e->n_rows, t);
  if (i < 0) {
    set_unknown(rot, ang);
    return;
  }
  size_t nj = e->n_joints, k = (size_t)i;
  double t0 = e->time[k], t1 = e->time[k + 1];
  double u = (t - t0) / (t1 - t0);
  if (u < 0) u = 0;
  if (u > 1) u = 1;
  const double *ra = e->rot + (k * nj + j) * 4, *rb = e->rot + ((k + 1) * nj + j) * 4;
  if (!isfinite(ra[0] + ra[1] + ra[2] + ra[3] + rb[0] + rb[1] + rb[2] + rb[3])) {
    set_unknown(rot, ang);
    return;
  }
  slerp(ra, rb, u, rot);
  if (e->from_angles) {
    const double *aa = e->angles + (k * nj + j) * 3, *ab = e->angles + ((k + 1) * nj + j) * 3;
    for (int c = 0; c < 3; ++c) ang[c] = aa[c] + u * wrap180(ab[c] - aa[c]);
  } else {
    double R[9];
    mocap_quat_to_rotmat(rot, R);
    mocap_angles_from_rotmat(R, ang);
  }
}

void mocap_eval_result_destroy(mocap_eval_result **res) {
  if (!res || !*res) return;
  mocap_eval_result *r = *res;
  mocap__free(r->joint);
  if (r->joint_name) mocap__free_strings(r->joint_name, r->n_joints);
  mocap__free(r->rmse_deg);
  mocap__free(r->max_abs_deg);
  mocap__free(r->correlation);
  mocap__free(r->mean_deg);
  mocap__free(r->offset_deg);
  mocap__free(r->n);
  mocap__free(r->A);
  mocap__free(r->B);
  mocap__free(r->lags);
  mocap__free(r->lag_rmse_deg);
  mocap_table_destroy(&r->estimate_angles);
  mocap_table_destroy(&r->reference_angles);
  mocap__free(r);
  *res = NULL;
}

/* Scratch of one evaluation: per used row and joint, the estimate at t+lag. */
typedef struct {
  size_t n_rows, n_sel;
  size_t *row;         /* [n_rows] reference row index */
  double *erot, *eang; /* [row][sel][4], [row][sel][3] */
  double *rrot, *rang; /* the reference, same layout */
} scratch;

static void sample_estimate(const mocap_eval_series *est, const int *sel, scratch *w, const double *ref_time,
                            double lag) {
  for (size_t r = 0; r < w->n_rows; ++r)
    for (size_t j = 0; j < w->n_sel; ++j)
      est_at(est, (size_t)sel[j], ref_time[w->row[r]] + lag, w->erot + (r * w->n_sel + j) * 4,
             w->eang + (r * w->n_sel + j) * 3);
}

/* Errors of joint j (selection index) in the three angles, for all rows:
 * fills err3 [row][3] and, for JOINT, A and B. Returns the sum of squares. */
static double joint_errors(const scratch *w, size_t j, mocap_eval_align align, const mocap_eval_options *opt,
                           double A[4], double B[4], double off[3], double *est_out, double *err_out) {
  size_t ns = w->n_sel, n = w->n_rows;
  A[0] = B[0] = 1;
  A[1] = A[2] = A[3] = B[1] = B[2] = B[3] = 0;
  off[0] = off[1] = off[2] = 0;
  if (align == MOCAP_EVAL_ALIGN_JOINT) {
    double C[81];
    moments(n, w->erot + j * 4, ns * 4, w->rrot + j * 4, ns * 4, C);
    fit_from_moments(C, opt->align_iterations, opt->align_tol, A, B);
  }
  for (size_t r = 0; r < n; ++r) {
    double *e = est_out + r * 3;
    if (align == MOCAP_EVAL_ALIGN_JOINT) {
      double t[4], q[4], R[9];
      mocap_quat_mul(A, w->erot + (r * ns + j) * 4, t);
      mocap_quat_mul(t, B, q);
      mocap_quat_to_rotmat(q, R);
      mocap_angles_from_rotmat(R, e);
    } else {
      memcpy(e, w->eang + (r * ns + j) * 3, 3 * sizeof *e);
    }
    for (int a = 0; a < 3; ++a) err_out[r * 3 + (size_t)a] = wrap180(e[a] - w->rang[(r * ns + j) * 3 + (size_t)a]);
  }
  if (align == MOCAP_EVAL_ALIGN_OFFSET) {
    for (int a = 0; a < 3; ++a) {
      double m = 0;
      for (size_t r = 0; r < n; ++r) m += err_out[r * 3 + (size_t)a];
      off[a] = m / (double)n;
      for (size_t r = 0; r < n; ++r) {
        err_out[r * 3 + (size_t)a] -= off[a];
        est_out[r * 3 + (size_t)a] -= off[a];
      }
    }
  }
  double ss = 0;
  for (size_t i = 0; i < 3 * n; ++i) ss += err_out[i] * err_out[i];
  return ss;
}

static int make_angle_table(const mocap_body *body, const int *sel, size_t n_sel, size_t n_rows, mocap_table **out) {
  size_t nc = 1 + 3 * n_sel;
  char **names = mocap__calloc(nc, sizeof *names);
  if (!names) return MOCAP_E_NOMEM;
  int st = MOCAP_OK;
  names[0] = mocap__strdup("time");
  if (!names[0]) st = MOCAP_E_NOMEM;
  for (size_t j = 0; j < n_sel && !st; ++j)
    for (int a = 0; a < 3; ++a) {
      char nm[300];
      snprintf(nm, sizeof nm, "%s.%s", body->joints[sel[j]].name, ANGLE_NAMES[a]);
      if (!(names[1 + 3 * j + (size_t)a] = mocap__strdup(nm))) st = MOCAP_E_NOMEM;
    }
  if (!st) st = mocap_table_create(n_rows, nc, (const char *const *)names, out);
  mocap__free_strings(names, nc);
  return st;
}

int mocap_eval_run(const mocap_body *body, const mocap_eval_series *est, const mocap_eval_series *ref,
                   const int *joints, size_t n_joints, const mocap_eval_options *opt, mocap_eval_result **out,
                   mocap_error *err) {
  if (!out) return MOCAP_E_INVALID;
  *out = NULL;
  if (!body || !est || !ref) return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "evaluate: NULL argument");
  mocap_eval_options o = opt ? *opt : mocap_eval_options_default();
  int st = mocap_eval_options_validate(&o, err);
  if (st) return st;
  if (est->n_joints != body->n_joints || ref->n_joints != body->n_joints)
    return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "evaluate: series built for another body");
  size_t n_sel = joints ? n_joints : body->n_joints;
  if (n_sel == 0) return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "evaluate: no joints to evaluate");
  int *sel = mocap__malloc(n_sel * sizeof *sel);
  if (!sel) return mocap_error_set(err, MOCAP_E_NOMEM, NULL, 0, "out of memory");
  for (size_t j = 0; j < n_sel; ++j) sel[j] = joints ? joints[j] : (int)j;
  for (size_t j = 0; j < n_sel && !st; ++j) {
    if (sel[j] < 0 || (size_t)sel[j] >= body->n_joints) {
      st = mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "evaluate: joint index %d out of range", sel[j]);
      break;
    }
    const mocap_eval_series *s = !ref->present[sel[j]] ? ref : !est->present[sel[j]] ? est : NULL;
    if (s)
      st = mocap_error_set(err, MOCAP_E_PARSE, s->source, 0, "%s",
                           s->missing[sel[j]] ? s->missing[sel[j]] : "joint missing");
  }
  if (st) {
    mocap__free(sel);
    return st;
  }
  mocap_eval_align align = o.align;
  if (align == MOCAP_EVAL_ALIGN_JOINT && est->from_angles && ref->from_angles) align = MOCAP_EVAL_ALIGN_OFFSET;

  /* The lag grid on the reference's mean sample spacing. */
  double dt = ref->n_rows > 1 ? (ref->time[ref->n_rows - 1] - ref->time[0]) / (double)(ref->n_rows - 1) : 0.0;
  long K = dt > 0 ? (long)floor(o.max_lag_s / dt + EVAL_LAG_STEP_SLACK) : 0;
  double lmax = (double)K * dt;
  /* Reference rows in the window where the estimate exists at every lag. */
  scratch w = {0};
  w.n_sel = n_sel;
  w.row = mocap__malloc((ref->n_rows ? ref->n_rows : 1) * sizeof *w.row);
  if (!w.row) st = mocap_error_set(err, MOCAP_E_NOMEM, NULL, 0, "out of memory");
  double e0 = est->n_rows ? est->time[0] : NAN, e1 = est->n_rows ? est->time[est->n_rows - 1] : NAN;
  double r0 = ref->n_rows ? ref->time[0] : NAN, r1 = ref->n_rows ? ref->time[ref->n_rows - 1] : NAN;
  if (!st && (est->n_rows < 2 || ref->n_rows < 1 || !(e0 <= r1 && r0 <= e1)))
    st = mocap_error_set(err, MOCAP_E_PARSE, ref->source, 0,
                         "time ranges do not overlap: estimate %s covers %.6g..%.6g s, reference %.6g..%.6g s",
                         est->source, e0, e1, r0, r1);
  for (size_t r = 0; r < ref->n_rows && !st; ++r) {
    double t = ref->time[r];
    if (t < o.t_from - MOCAP_EVAL_TIME_TOL || t > o.t_to + MOCAP_EVAL_TIME_TOL) continue;
    if (t - lmax < e0 - MOCAP_EVAL_TIME_TOL || t + lmax > e1 + MOCAP_EVAL_TIME_TOL) continue;
    int ok = 1;
    for (size_t j = 0; j < n_sel && ok; ++j) {
      const double *q = ref->rot + (r * ref->n_joints + (size_t)sel[j]) * 4;
      const double *a = ref->angles + (r * ref->n_joints + (size_t)sel[j]) * 3;
      ok = isfinite(q[0] + q[1] + q[2] + q[3] + a[0] + a[1] + a[2]);
    }
    if (ok) w.row[w.n_rows++] = r;
  }
  size_t n = w.n_rows, nlag = (size_t)(2 * K + 1);
  if (!st) {
    w.erot = mocap__calloc((n ? n : 1) * n_sel * 4, sizeof *w.erot);
    w.eang = mocap__calloc((n ? n : 1) * n_sel * 3, sizeof *w.eang);
    w.rrot = mocap__calloc((n ? n : 1) * n_sel * 4, sizeof *w.rrot);
    w.rang = mocap__calloc((n ? n : 1) * n_sel * 3, sizeof *w.rang);
    if (!w.erot || !w.eang || !w.rrot || !w.rang) st = mocap_error_set(err, MOCAP_E_NOMEM, NULL, 0, "out of memory");
  }
  /* Drop rows where the estimate is unknown at some lag. */
  for (long k = -K; k <= K && !st; ++k) {
    sample_estimate(est, sel, &w, ref->time, (double)k * dt);
    size_t keep = 0;
    for (size_t r = 0; r < w.n_rows; ++r) {
      int ok = 1;
      for (size_t j = 0; j < n_sel * 4 && ok; ++j) ok = isfinite(w.erot[r * n_sel * 4 + j]);
      for (size_t j = 0; j < n_sel * 3 && ok; ++j) ok = isfinite(w.eang[r * n_sel * 3 + j]);
      if (ok) w.row[keep++] = w.row[r];
    }
    if (keep != w.n_rows) {
      w.n_rows = keep;
      k = -K - 1; /* rescan every lag with the smaller set, so all are valid */
    }
  }
  n = w.n_rows;
  if (!st && n < MOCAP_EVAL_MIN_ROWS)
    st = mocap_error_set(err, MOCAP_E_PARSE, ref->source, 0,
                         "time ranges do not overlap enough: %zu common rows (need %d) between estimate %s "
                         "(%.6g..%.6g s) and reference (%.6g..%.6g s, window %g..%g, lag search +-%g s)",
                         n, MOCAP_EVAL_MIN_ROWS, est->source, e0, e1, r0, r1, o.t_from, o.t_to, lmax);
  for (size_t r = 0; r < n && !st; ++r)
    for (size_t j = 0; j < n_sel; ++j) {
      memcpy(w.rrot + (r * n_sel + j) * 4, ref->rot + (w.row[r] * ref->n_joints + (size_t)sel[j]) * 4,
             4 * sizeof(double));
      memcpy(w.rang + (r * n_sel + j) * 3, ref->angles + (w.row[r] * ref->n_joints + (size_t)sel[j]) * 3,
             3 * sizeof(double));
    }
  mocap_eval_result *res = NULL;
  double *est_out = NULL, *err_out = NULL;
  if (!st) {
    res = mocap__calloc(1, sizeof *res);
    est_out = mocap__calloc(n * n_sel * 3, sizeof *est_out);
    err_out = mocap__calloc(n * 3, sizeof *err_out);
    if (res) {
      res->n_joints = n_sel;
      res->joint = sel;
      sel = NULL;
      res->joint_name = mocap__calloc(n_sel, sizeof *res->joint_name);
      res->rmse_deg = mocap__calloc(3 * n_sel, sizeof(double));
      res->max_abs_deg = mocap__calloc(3 * n_sel, sizeof(double));
      res->correlation = mocap__calloc(3 * n_sel, sizeof(double));
      res->mean_deg = mocap__calloc(3 * n_sel, sizeof(double));
      res->offset_deg = mocap__calloc(3 * n_sel, sizeof(double));
      res->n = mocap__calloc(3 * n_sel, sizeof(size_t));
      res->A = mocap__calloc(4 * n_sel, sizeof(double));
      res->B = mocap__calloc(4 * n_sel, sizeof(double));
      res->lags = mocap__calloc(nlag, sizeof(double));
      res->lag_rmse_deg = mocap__calloc(nlag, sizeof(double));
    }
    if (!res || !est_out || !err_out || !res->joint_name || !res->rmse_deg || !res->max_abs_deg || !res->correlation ||
        !res->mean_deg || !res->offset_deg || !res->n || !res->A || !res->B || !res->lags || !res->lag_rmse_deg)
      st = mocap_error_set(err, MOCAP_E_NOMEM, NULL, 0, "out of memory");
    for (size_t j = 0; j < n_sel && !st; ++j)
      if (!(res->joint_name[j] = mocap__strdup(body->joints[res->joint[j]].name)))
        st = mocap_error_set(err, MOCAP_E_NOMEM, NULL, 0, "out of memory");
  }
  /* The lag search: every lag scored on the same rows. */
  long best = 0;
  double best_ss = INFINITY;
  for (long k = -K; k <= K && !st; ++k) {
    double lag = (double)k * dt, ss = 0, A[4], B[4], off[3];
    sample_estimate(est, res->joint, &w, ref->time, lag);
    for (size_t j = 0; j < n_sel; ++j) ss += joint_errors(&w, j, align, &o, A, B, off, est_out, err_out);
    res->lags[k + K] = lag;
    res->lag_rmse_deg[k + K] = sqrt(ss / (double)(3 * n * n_sel));
    if (ss < best_ss) {
      best_ss = ss;
      best = k;
    }
  }
  if (!st) {
    res->align = align;
    res->n_lags = nlag;
    res->lag_s = (double)best * dt;
    res->n_rows = n;
    res->total_rmse_deg = sqrt(best_ss / (double)(3 * n * n_sel));
    st = make_angle_table(body, res->joint, n_sel, n, &res->estimate_angles);
    if (!st) st = make_angle_table(body, res->joint, n_sel, n, &res->reference_angles);
    if (st) st = mocap_error_set(err, st, NULL, 0, "out of memory");
  }
  if (!st) {
    sample_estimate(est, res->joint, &w, ref->time, res->lag_s);
    size_t nc = 1 + 3 * n_sel;
    for (size_t r = 0; r < n; ++r) {
      res->estimate_angles->data[r * nc] = ref->time[w.row[r]];
      res->reference_angles->data[r * nc] = ref->time[w.row[r]];
    }
    for (size_t j = 0; j < n_sel; ++j) {
      joint_errors(&w, j, align, &o, res->A + 4 * j, res->B + 4 * j, res->offset_deg + 3 * j, est_out, err_out);
      for (int a = 0; a < 3; ++a) {
        size_t ia = 3 * j + (size_t)a;
        double ss = 0, mx = 0, me = 0, sx = 0, sy = 0;
        for (size_t r = 0; r < n; ++r) {
          double e = err_out[r * 3 + (size_t)a];
          ss += e * e;
          me += e;
          if (fabs(e) > mx) mx = fabs(e);
          double x = est_out[r * 3 + (size_t)a], y = w.rang[(r * n_sel + j) * 3 + (size_t)a];
          sx += x;
          sy += y;
          res->estimate_angles->data[r * nc + 1 + ia] = x;
          res->reference_angles->data[r * nc + 1 + ia] = y;
        }
        /* Pearson correlation of the aligned estimate and the reference. */
        double mxv = sx / (double)n, myv = sy / (double)n, sxx = 0, syy = 0, sxy = 0;
        for (size_t r = 0; r < n; ++r) {
          double x = est_out[r * 3 + (size_t)a] - mxv, y = w.rang[(r * n_sel + j) * 3 + (size_t)a] - myv;
          sxx += x * x;
          syy += y * y;
          sxy += x * y;
        }
        res->rmse_deg[ia] = sqrt(ss / (double)n);
        res->max_abs_deg[ia] = mx;
        res->mean_deg[ia] = me / (double)n;
        res->correlation[ia] = (sxx > 0 && syy > 0) ? sxy / sqrt(sxx * syy) : NAN;
        res->n[ia] = n;
      }
    }
  }
  mocap__free(sel);
  mocap__free(w.row);
  mocap__free(w.erot);
  mocap__free(w.eang);
  mocap__free(w.rrot);
  mocap__free(w.rang);
  mocap__free(est_out);
  mocap__free(err_out);
  if (st) {
    mocap_eval_result_destroy(&res);
    return st;
  }
  *out = res;
  return MOCAP_OK;
}

static void fmt_num(char *buf, size_t cap, double v, int prec) {
  if (isfinite(v))
    snprintf(buf, cap, "%.*g", prec, v);
  else
    snprintf(buf, cap, "n/a");
}

int mocap_eval_write(const mocap_eval_result *res, const char *path, mocap_error *err) {
  if (!res || !path) return mocap_error_set(err, MOCAP_E_INVALID, path, 0, "NULL argument");
  mocap__atomic_file f;
  int st = mocap__atomic_open(&f, path, err);
  if (st) return st;
  fprintf(f.fp, "joint\tangle\trmse_deg\tmax_abs_deg\tcorrelation\tlag_s\tn\tmean_deg\toffset_deg\n");
  for (size_t j = 0; j < res->n_joints; ++j)
    for (int a = 0; a < 3; ++a) {
      size_t i = 3 * j + (size_t)a;
      char c[32];
      fmt_num(c, sizeof c, res->correlation[i], 9);
      fprintf(f.fp, "%s\t%s\t%.9g\t%.9g\t%s\t%.9g\t%zu\t%.9g\t%.9g\n", res->joint_name[j], ANGLE_NAMES[a],
              res->rmse_deg[i], res->max_abs_deg[i], c, res->lag_s, res->n[i], res->mean_deg[i], res->offset_deg[i]);
    }
  return mocap__atomic_commit(&f, err);
}

int mocap_eval_write_alignment(const mocap_eval_result *res, const char *path, mocap_error *err) {
  if (!res || !path) return mocap_error_set(err, MOCAP_E_INVALID, path, 0, "NULL argument");
  mocap__atomic_file f;
  int st = mocap__atomic_open(&f, path, err);
  if (st) return st;
  fprintf(f.fp, "joint\tA.qw\tA.qx\tA.qy\tA.qz\tB.qw\tB.qx\tB.qy\tB.qz\n");
  for (size_t j = 0; j < res->n_joints; ++j) {
    fprintf(f.fp, "%s", res->joint_name[j]);
    for (int c = 0; c < 4; ++c) fprintf(f.fp, "\t%.17g", res->A[4 * j + (size_t)c]);
    for (int c = 0; c < 4; ++c) fprintf(f.fp, "\t%.17g", res->B[4 * j + (size_t)c]);
    fputc('\n', f.fp);
  }
  return mocap__atomic_commit(&f, err);
}
