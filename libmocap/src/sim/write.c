/* write.c: mocap_sim_write, the recording and its truth files
 * (docs/simulator.md, "Outputs"). Every file is written atomically. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "core/util.h"
#include "io/atomic.h"
#include "mocap/angles.h"
#include "mocap/quat.h"
#include "mocap/sim.h"
#include "mocap/table.h"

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

/* truth_gyro_bias.tsv: the gyroscope bias over time, when it changes. */
static int write_gyro_bias(const mocap_sim_result *res, const char *const *sen_names,
                           const char *dir, mocap_error *err) {
  size_t n = res->n_samples, nsen = res->n_sensors;
  if (memcmp(res->gyro_bias_t + (n - 1) * nsen * 3, res->gyro_bias, nsen * 3 * sizeof(double)) == 0)
    return MOCAP_OK;
  static const char *const suf[3] = {".gyro_bias_x", ".gyro_bias_y", ".gyro_bias_z"};
  mocap_table *t = NULL;
  int st = named_table(n, 1, nsen, sen_names, 3, suf, &t);
  if (st != MOCAP_OK) return mocap_error_set(err, st, NULL, 0, "truth_gyro_bias.tsv: cannot build");
  for (size_t k = 0; k < n; ++k) {
    double *row = t->data + k * t->n_cols;
    row[0] = res->time[k];
    memcpy(row + 1, res->gyro_bias_t + k * nsen * 3, nsen * 3 * sizeof(double));
  }
  return write_table(&t, dir, "truth_gyro_bias.tsv", err);
}

/* truth_contacts.tsv: per foot whether it stands, and its contact point in L
 * and in the foot frame. */
static int write_contacts(const mocap_sim_result *res, const char *const *seg_names,
                          const char *dir, mocap_error *err) {
  if (res->n_feet == 0) return MOCAP_OK;
  static const char *const suf[7] = {".contact", ".px", ".py", ".pz", ".cx", ".cy", ".cz"};
  const char *feet[2];
  size_t nf = res->n_feet, n = res->n_samples, nseg = res->n_segments;
  for (size_t f = 0; f < nf; ++f) feet[f] = seg_names[res->foot_segment[f]];
  mocap_table *t = NULL;
  int st = named_table(n, 1, nf, feet, 7, suf, &t);
  if (st != MOCAP_OK) return mocap_error_set(err, st, NULL, 0, "truth_contacts.tsv: cannot build");
  for (size_t k = 0; k < n; ++k) {
    double *row = t->data + k * t->n_cols;
    row[0] = res->time[k];
    for (size_t f = 0; f < nf; ++f) {
      const double *c = res->contact_point + (k * nf + f) * 3;
      const double *p = res->seg_pos + (k * nseg + (size_t)res->foot_segment[f]) * 3;
      const double *q = res->seg_quat + (k * nseg + (size_t)res->foot_segment[f]) * 4;
      double w[3];
      mocap_quat_rotate(q, c, w);
      double *o = row + 1 + 7 * f;
      o[0] = res->contact[k * nf + f];
      for (int m = 0; m < 3; ++m) {
        o[1 + m] = p[m] + w[m];
        o[4 + m] = c[m];
      }
    }
  }
  return write_table(&t, dir, "truth_contacts.tsv", err);
}

/* The shortest of %.15g, %.16g, %.17g that reads back to v. */
static void shortest(double v, char *buf, size_t cap) {
  for (int prec = 15; prec <= 17; ++prec) {
    snprintf(buf, cap, "%.*g", prec, v);
    if (strtod(buf, NULL) == v) return;
  }
}

/* truth_faults.tsv: one row per fault, text (sensor names). */
static int write_faults(const mocap_sim_result *res, const char *const *sen_names, const char *dir,
                        mocap_error *err) {
  if (res->n_faults == 0) return MOCAP_OK;
  char *p = join_path(dir, "truth_faults.tsv");
  if (!p) return mocap_error_set(err, MOCAP_E_NOMEM, NULL, 0, "simulator: out of memory");
  mocap__atomic_file f;
  int st = mocap__atomic_open(&f, p, err);
  free(p);
  if (st != MOCAP_OK) return st;
  fprintf(f.fp, "sensor\tt0\tt1\tkind\n");
  for (size_t i = 0; i < res->n_faults; ++i) {
    char a[32], b[32];
    shortest(res->faults[i].t0, a, sizeof a);
    shortest(res->faults[i].t1, b, sizeof b);
    fprintf(f.fp, "%s\t%s\t%s\t%s\n", sen_names[res->fault_sensor[i]], a, b,
            mocap_sim_fault_kind_name(res->faults[i].kind));
  }
  return mocap__atomic_commit(&f, err);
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
  if (st == MOCAP_OK) st = write_gyro_bias(res, sen_names, dir, err);
  if (st == MOCAP_OK) st = write_contacts(res, seg_names, dir, err);
  if (st == MOCAP_OK) st = write_faults(res, sen_names, dir, err);
  if (st == MOCAP_OK && res->truth_body) {
    char *p = join_path(dir, "truth_body.json");
    st = p ? mocap_body_save(res->truth_body, p, err)
           : mocap_error_set(err, MOCAP_E_NOMEM, NULL, 0, "simulator: out of memory");
    free(p);
  }
  free(seg_names);
  free(sen_names);
  return st;
}
