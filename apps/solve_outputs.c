/* solve_outputs.c: the frame of the solve's pose tables, the sensors'
 * velocities and the gyroscope biases (solve_outputs.h; docs/outputs.md
 * defines each frame).
 *
 * Every frame here is the solve's L moved by a rotation about the vertical
 * and a translation: those are exactly the freedoms the measurements leave
 * open (the gauge: inertial data fix the vertical, not the heading or the
 * origin), so a change of frame changes no joint angle and no relative
 * pose, only where the body is and which way it faces. */
#define _POSIX_C_SOURCE 200809L
#include "solve_outputs.h"
#include "solve_job.h"
#include "solver_options.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

/* Fewest position pairs a reference alignment accepts. */
#define FRAME_MIN_PAIRS 3
/* Horizontal spread (m^2, summed) below which no heading can be fitted. */
#define FRAME_MIN_SPREAD 1e-8

int app_solve_outputs_option(app_solve_outputs *o, int c, const char *arg) {
  if (c == APP_OPT_FRAME) {
    if (!strcmp(arg, "root")) o->frame = APP_FRAME_ROOT;
    else if (!strcmp(arg, "first-pose")) o->frame = APP_FRAME_FIRST_POSE;
    else if (!strcmp(arg, "reference-aligned")) o->frame = APP_FRAME_REFERENCE;
    else return app_usage("solve", "--frame: expected root, first-pose or reference-aligned, got '%s'", arg), -1;
    return 1;
  }
  if (c == APP_OPT_REFERENCE) {
    o->reference = arg;
    return 1;
  }
  return 0;
}

int app_solve_outputs_check(const app_solve_outputs *o) {
  if (o->frame == APP_FRAME_REFERENCE && !o->reference)
    return app_usage("solve", "--frame reference-aligned needs --reference (a pose table with positions, z up)");
  if (o->frame != APP_FRAME_REFERENCE && o->reference)
    return app_usage("solve", "--reference applies to --frame reference-aligned only");
  return 0;
}

/* Rotation of psi about z. */
static void yaw_quat(double psi, double q[4]) {
  q[0] = cos(psi / 2), q[1] = 0, q[2] = 0, q[3] = sin(psi / 2);
}

/* first-pose: the root segment at step 0 at the origin, facing +x. */
static void first_pose(const mocap_estimator *e, const mocap_body *body, double q[4], double t[3]) {
  const double *p0 = mocap_estimator_segment_pos(e, 0, body->root), *q0 = mocap_estimator_segment_quat(e, 0, body->root);
  double R[9];
  mocap_quat_to_rotmat(q0, R);
  /* The heading of the segment's anterior axis (x); its y axis if x is vertical. */
  double hx = R[0], hy = R[3];
  if (hypot(hx, hy) < 1e-6) hx = R[4], hy = -R[1];
  yaw_quat(-atan2(hy, hx), q);
  double r[3];
  mocap_quat_rotate(q, p0, r);
  for (int k = 0; k < 3; ++k) t[k] = -r[k];
}

/* reference-aligned: least squares over every segment position the
 * estimate and the reference share, at the estimate's times (the reference
 * interpolated linearly), of |R_z(psi) a + t - b|^2: with centred points,
 * psi = atan2(sum a'x b'y - a'y b'x, sum a'x b'x + a'y b'y), t = b_mean -
 * R_z(psi) a_mean. */
static int reference_aligned(const char *path, const mocap_body *body, const mocap_table *seg, double q[4], double t[3],
                             mocap_error *err) {
  mocap_table *ref = NULL;
  if (mocap_table_read(path, &ref, err) != MOCAP_OK) return err->status;
  int rt = mocap_table_find(ref, "time"), et = mocap_table_find(seg, "time");
  int st = MOCAP_OK;
  if (rt < 0) st = mocap_error_set(err, MOCAP_E_PARSE, path, 1, "no 'time' column");
  double sa[3] = {0}, sb[3] = {0};
  size_t n = 0, n_seg = 0;
  /* Two passes: the means, then the cross terms about them. */
  double sxx = 0, sxy = 0, spread = 0, spread_b = 0;
  for (int pass = 0; pass < 2 && st == MOCAP_OK; ++pass) {
    double ma[3], mb[3];
    for (int k = 0; k < 3; ++k) ma[k] = n ? sa[k] / (double)n : 0, mb[k] = n ? sb[k] / (double)n : 0;
    for (size_t j = 0; j < body->n_segments; ++j) {
      int ec[3], rc[3], ok = 1;
      static const char *const pc[3] = {"px", "py", "pz"};
      for (int k = 0; k < 3; ++k) {
        char nm[300];
        snprintf(nm, sizeof nm, "%s.%s", body->segments[j].name, pc[k]);
        ec[k] = mocap_table_find(seg, nm);
        rc[k] = mocap_table_find(ref, nm);
        ok &= ec[k] >= 0 && rc[k] >= 0;
      }
      if (!ok) continue;
      n_seg += pass == 0;
      size_t i = 0;
      for (size_t r = 0; r < seg->n_rows; ++r) {
        double te = seg->data[r * seg->n_cols + (size_t)et];
        while (i + 1 < ref->n_rows && ref->data[(i + 1) * ref->n_cols + (size_t)rt] < te) ++i;
        if (i + 1 >= ref->n_rows) break;
        double t0 = ref->data[i * ref->n_cols + (size_t)rt], t1 = ref->data[(i + 1) * ref->n_cols + (size_t)rt];
        if (te < t0 || !(t1 > t0)) continue;
        double w = (te - t0) / (t1 - t0), a[3], b[3];
        for (int k = 0; k < 3; ++k) {
          a[k] = seg->data[r * seg->n_cols + (size_t)ec[k]];
          b[k] = (1 - w) * ref->data[i * ref->n_cols + (size_t)rc[k]] + w * ref->data[(i + 1) * ref->n_cols + (size_t)rc[k]];
        }
        if (pass == 0) {
          for (int k = 0; k < 3; ++k) sa[k] += a[k], sb[k] += b[k];
          ++n;
        } else {
          double ax = a[0] - ma[0], ay = a[1] - ma[1], bx = b[0] - mb[0], by = b[1] - mb[1];
          sxx += ax * bx + ay * by;
          sxy += ax * by - ay * bx;
          spread += ax * ax + ay * ay;
          spread_b += bx * bx + by * by;
        }
      }
    }
    if (pass == 0 && !n_seg)
      st = mocap_error_set(err, MOCAP_E_PARSE, path, 1,
                           "no segment positions in common with the estimate (<segment>.px .py .pz)");
    else if (pass == 0 && n < FRAME_MIN_PAIRS)
      st = mocap_error_set(err, MOCAP_E_PARSE, path, 0, "%zu position%s at the estimate's times (time ranges do not overlap)",
                           n, n == 1 ? "" : "s");
  }
  if (st == MOCAP_OK && (spread < FRAME_MIN_SPREAD || spread_b < FRAME_MIN_SPREAD))
    st = mocap_error_set(err, MOCAP_E_PARSE, path, 0, "the positions do not move horizontally: no heading to align");
  if (st == MOCAP_OK) {
    yaw_quat(atan2(sxy, sxx), q);
    double ma[3], r[3];
    for (int k = 0; k < 3; ++k) ma[k] = sa[k] / (double)n;
    mocap_quat_rotate(q, ma, r);
    for (int k = 0; k < 3; ++k) t[k] = sb[k] / (double)n - r[k];
  }
  mocap_table_destroy(&ref);
  return st;
}

/* p' = R p + t, v' = R v, q' = q_f (x) q for every item of a pose table. */
static void transform_table(mocap_table *tb, const double qf[4], const double t[3]) {
  static const char *const sfx[3][4] = {{".px", ".py", ".pz", NULL}, {".vx", ".vy", ".vz", NULL}, {".qw", ".qx", ".qy", ".qz"}};
  for (size_t c = 0; c < tb->n_cols; ++c) {
    const char *nm = tb->names[c];
    size_t len = strlen(nm);
    for (int kind = 0; kind < 3; ++kind) {
      if (len < 3 || strcmp(nm + len - 3, sfx[kind][0])) continue;
      int col[4] = {-1, -1, -1, -1}, ok = 1;
      for (int k = 0; k < (kind == 2 ? 4 : 3); ++k) {
        char want[1024];
        snprintf(want, sizeof want, "%.*s%s", (int)(len - 3), nm, sfx[kind][k]);
        ok &= (col[k] = mocap_table_find(tb, want)) >= 0;
      }
      if (!ok) continue;
      for (size_t r = 0; r < tb->n_rows; ++r) {
        double *row = tb->data + r * tb->n_cols, x[4], y[4];
        for (int k = 0; k < 4; ++k) x[k] = col[k] >= 0 ? row[col[k]] : 0;
        if (kind == 2) {
          mocap_quat_mul(qf, x, y);
          for (int k = 0; k < 4; ++k) row[col[k]] = y[k];
        } else {
          mocap_quat_rotate(qf, x, y);
          for (int k = 0; k < 3; ++k) row[col[k]] = y[k] + (kind == 0 ? t[k] : 0.0);
        }
      }
    }
  }
}

/* The sensors of a pose table (time, then px py pz qw qx qy qz per item)
 * and the name of item s (without ".px"). */
static size_t n_items(const mocap_table *sen) { return (sen->n_cols - 1) / 7; }
static void item_name(const mocap_table *sen, size_t s, char *out, size_t cap) {
  const char *nm = sen->names[1 + 7 * s];
  snprintf(out, cap, "%.*s", (int)(strlen(nm) > 3 ? strlen(nm) - 3 : 0), nm);
}

/* sen with each sensor's .vx .vy .vz after its .qz (in L; the layout of the
 * simulator's truth_sensors.tsv), as a new table. */
static int with_velocities(const mocap_estimator *e, const mocap_table *sen, mocap_table **out) {
  size_t ns = n_items(sen), nc = 1 + 10 * ns;
  char **names = calloc(nc, sizeof *names);
  int st = names && (names[0] = strdup("time")) ? MOCAP_OK : MOCAP_E_NOMEM;
  for (size_t s = 0; s < ns && st == MOCAP_OK; ++s)
    for (int k = 0; k < 10 && st == MOCAP_OK; ++k) {
      char nm[1024], it[1000];
      item_name(sen, s, it, sizeof it);
      if (k < 7)
        snprintf(nm, sizeof nm, "%s", sen->names[1 + 7 * s + (size_t)k]);
      else
        snprintf(nm, sizeof nm, "%s.v%c", it, "xyz"[k - 7]);
      if (!(names[1 + 10 * s + (size_t)k] = strdup(nm))) st = MOCAP_E_NOMEM;
    }
  if (st == MOCAP_OK) st = mocap_table_create(sen->n_rows, nc, (const char *const *)names, out);
  if (st == MOCAP_OK)
    for (size_t r = 0; r < sen->n_rows; ++r) {
      double *row = (*out)->data + r * nc;
      const double *in = sen->data + r * sen->n_cols;
      row[0] = in[0];
      for (size_t s = 0; s < ns; ++s) {
        memcpy(row + 1 + 10 * s, in + 1 + 7 * s, 7 * sizeof *row);
        memcpy(row + 8 + 10 * s, mocap_estimator_sensor_vel(e, r, s), 3 * sizeof *row);
      }
    }
  for (size_t c = 0; names && c < nc; ++c) free(names[c]);
  free(names);
  return st;
}

int app_solve_outputs_frame(const app_solve_outputs *o, const mocap_estimator *e, const mocap_body *body,
                            mocap_table *seg, mocap_table **sen, double q[4], double t[3], mocap_error *err) {
  double qf[4] = {1, 0, 0, 0}, tf[3] = {0, 0, 0};
  int st = MOCAP_OK;
  app_frame f = o ? o->frame : APP_FRAME_ROOT;
  if (f == APP_FRAME_FIRST_POSE) first_pose(e, body, qf, tf);
  if (f == APP_FRAME_REFERENCE) st = reference_aligned(o->reference, body, seg, qf, tf, err);
  if (st != MOCAP_OK) return st;
  mocap_table *sv = NULL;
  if ((st = with_velocities(e, *sen, &sv)) != MOCAP_OK)
    return mocap_error_set(err, st, NULL, 0, "out of memory for the sensor velocities");
  mocap_table_destroy(sen);
  *sen = sv;
  if (f != APP_FRAME_ROOT) {
    transform_table(seg, qf, tf);
    transform_table(*sen, qf, tf);
  }
  if (q) memcpy(q, qf, sizeof qf);
  if (t) memcpy(t, tf, sizeof tf);
  return MOCAP_OK;
}

int app_solve_outputs_biases(const mocap_estimator *e, const mocap_table *sen, const char *dir, mocap_error *err) {
  size_t ns = n_items(sen), nc = 1 + 3 * ns;
  char **names = calloc(nc, sizeof *names);
  int st = names && (names[0] = strdup("time")) ? MOCAP_OK : MOCAP_E_NOMEM;
  for (size_t s = 0; s < ns && st == MOCAP_OK; ++s)
    for (int k = 0; k < 3 && st == MOCAP_OK; ++k) {
      char nm[1024], it[1000];
      item_name(sen, s, it, sizeof it);
      snprintf(nm, sizeof nm, "%s.gyro_bias_%c", it, "xyz"[k]);
      if (!(names[1 + 3 * s + (size_t)k] = strdup(nm))) st = MOCAP_E_NOMEM;
    }
  mocap_table *t = NULL;
  if (st == MOCAP_OK) st = mocap_table_create(1, nc, (const char *const *)names, &t);
  for (size_t c = 0; names && c < nc; ++c) free(names[c]);
  free(names);
  if (st != MOCAP_OK) return mocap_error_set(err, st, dir, 0, "out of memory for biases.tsv");
  for (size_t s = 0; s < ns; ++s) memcpy(t->data + 1 + 3 * s, mocap_estimator_gyro_bias(e, s), 3 * sizeof *t->data);
  char path[4200];
  snprintf(path, sizeof path, "%s/biases.tsv", dir);
  st = mocap_table_write(t, path, 0, err);
  mocap_table_destroy(&t);
  return st;
}
