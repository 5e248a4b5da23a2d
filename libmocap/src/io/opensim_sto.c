/* opensim_sto.c: OpenSense orientation files (.sto, DataType=Quaternion),
 * written from a pose table and read back into one (opensim.h has the
 * layout, docs/opensim.md the sources it was checked against). The reader
 * reads line by line through io/reader.h and rejects anything OpenSim's own
 * reader would misread, naming the file, the line and the column. */
#define _POSIX_C_SOURCE 200809L
#include "mocap/opensim.h"

#include <ctype.h>
#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "core/names.h"
#include "core/util.h"
#include "io/atomic.h"
#include "io/reader.h"
#include "mocap/quat.h"

/* libmocap segment names and the Rajagopal (2015) bodies they stand for. */
static const char *const BODY_MAP[][2] = {
    {"pelvis", "pelvis"},          {"t8", "torso"},
    {"r_upper_leg", "femur_r"},    {"l_upper_leg", "femur_l"},
    {"r_lower_leg", "tibia_r"},    {"l_lower_leg", "tibia_l"},
    {"r_foot", "calcn_r"},         {"l_foot", "calcn_l"},
    {"r_toe", "toes_r"},           {"l_toe", "toes_l"},
    {"r_upper_arm", "humerus_r"},  {"l_upper_arm", "humerus_l"},
    {"r_forearm", "radius_r"},     {"l_forearm", "radius_l"},
    {"r_hand", "hand_r"},          {"l_hand", "hand_l"},
};
#define N_BODY_MAP (sizeof BODY_MAP / sizeof BODY_MAP[0])

int mocap_opensim_axes_parse(const char *s) {
  if (!s) return -1;
  if (!strcmp(s, "z-up")) return MOCAP_OPENSIM_Z_UP;
  if (!strcmp(s, "y-up")) return MOCAP_OPENSIM_Y_UP;
  return -1;
}

const char *mocap_opensim_body_name(const char *segment) {
  for (size_t i = 0; segment && i < N_BODY_MAP; ++i)
    if (!strcmp(BODY_MAP[i][0], segment)) return BODY_MAP[i][1];
  return NULL;
}

const char *mocap_opensim_segment_name(const char *body) {
  for (size_t i = 0; body && i < N_BODY_MAP; ++i)
    if (!strcmp(BODY_MAP[i][1], body)) return BODY_MAP[i][0];
  return NULL;
}

/* The length of name without a trailing "_imu". */
static size_t stem_len(const char *name) {
  size_t n = strlen(name), k = strlen(MOCAP_OPENSIM_IMU_SUFFIX);
  return n > k && !strcmp(name + n - k, MOCAP_OPENSIM_IMU_SUFFIX) ? n - k : n;
}

/* The file label of an item: <body or stem>_imu. */
static void item_label(const char *item, char *out, size_t cap) {
  char stem[512];
  snprintf(stem, sizeof stem, "%.*s", (int)stem_len(item), item);
  const char *b = mocap_opensim_body_name(stem);
  snprintf(out, cap, "%s%s", b ? b : stem, MOCAP_OPENSIM_IMU_SUFFIX);
}

/* The item name of a file label: the segment of its stem, else the stem. */
static void label_item(const char *label, char *out, size_t cap) {
  char stem[512];
  snprintf(stem, sizeof stem, "%.*s", (int)stem_len(label), label);
  const char *s = mocap_opensim_segment_name(stem);
  snprintf(out, cap, "%s", s ? s : stem);
}

/* q_out = q^{GL} (x) q (Y_UP) or q^{LG} (x) q (back), else a copy. */
static void to_file_frame(mocap_opensim_axes axes, int inverse, const double q[4], double out[4]) {
  static const double gl[4] = MOCAP_OPENSIM_Q_GL;
  if (axes != MOCAP_OPENSIM_Y_UP) {
    memcpy(out, q, 4 * sizeof *q);
    return;
  }
  double c[4];
  if (inverse)
    mocap_quat_conj(gl, c);
  else
    memcpy(c, gl, sizeof c);
  mocap_quat_mul(c, q, out);
}

/* The columns of every item (<item>.qw .qx .qy .qz) of a pose table. */
static int find_items(const mocap_table *t, const char *tn, int **qcol, size_t *n_items, mocap_error *err) {
  static const char *const qc[4] = {"qw", "qx", "qy", "qz"};
  size_t n = 0;
  *qcol = mocap__calloc(4 * (t->n_cols + 1), sizeof **qcol);
  if (!*qcol) return mocap_error_set(err, MOCAP_E_NOMEM, tn, 0, "out of memory");
  for (size_t c = 0; c < t->n_cols; ++c) {
    const char *nm = t->names[c];
    size_t len = strlen(nm);
    if (len < 4 || strcmp(nm + len - 3, ".qw")) continue;
    for (int k = 0; k < 4; ++k) {
      char want[1024];
      snprintf(want, sizeof want, "%.*s.%s", (int)(len - 3), nm, qc[k]);
      int j = mocap_table_find(t, want);
      if (j < 0) return mocap_error_set(err, MOCAP_E_PARSE, tn, 1, "column '%s' has no '%s'", nm, want);
      (*qcol)[4 * n + (size_t)k] = j;
    }
    ++n;
  }
  if (!n) return mocap_error_set(err, MOCAP_E_PARSE, tn, 1, "no orientation columns (<name>.qw .qx .qy .qz)");
  *n_items = n;
  return MOCAP_OK;
}

/* Two items must not get one label (r_upper_leg and femur_r, or a and
 * a_imu): OpenSim and our reader would refuse the file. */
static int check_labels(const mocap_table *t, const char *tn, const int *qcol, size_t ni, mocap_error *err) {
  mocap__names m;
  char **lab = mocap__calloc(ni + 1, sizeof *lab);
  int st = lab && mocap__names_init(&m, ni, 0) == 0 ? MOCAP_OK : MOCAP_E_NOMEM;
  for (size_t i = 0; i < ni && st == MOCAP_OK; ++i) {
    const char *nm = t->names[qcol[4 * i]];
    char item[1024], label[1100];
    snprintf(item, sizeof item, "%.*s", (int)(strlen(nm) - 3), nm);
    item_label(item, label, sizeof label);
    long d = (lab[i] = mocap__strdup(label)) ? mocap__names_add(&m, lab[i], i) : -2;
    if (d == -2) st = MOCAP_E_NOMEM;
    if (d >= 0) {
      const char *other = t->names[qcol[4 * (size_t)d]];
      st = mocap_error_set(err, MOCAP_E_PARSE, tn, 1, "items '%.*s' and '%s' would both be written as '%s'",
                           (int)(strlen(other) - 3), other, item, label);
    }
  }
  if (st == MOCAP_E_NOMEM) mocap_error_set(err, st, tn, 0, "out of memory");
  if (lab) {
    mocap__names_free(&m);
    mocap__free_strings(lab, ni);
  }
  return st;
}

int mocap_opensim_sto_write(const mocap_table *poses, const char *poses_name, mocap_opensim_axes axes,
                            const char *path, mocap_error *err) {
  const char *tn = poses_name ? poses_name : "poses";
  if (!poses || !path) return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "sto write: NULL argument");
  if (axes != MOCAP_OPENSIM_Z_UP && axes != MOCAP_OPENSIM_Y_UP)
    return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "sto write: unknown axes %d", (int)axes);
  int tcol = mocap_table_find(poses, "time");
  if (tcol < 0) return mocap_error_set(err, MOCAP_E_PARSE, tn, 1, "no 'time' column");
  size_t nr = poses->n_rows, nc = poses->n_cols;
  if (nr < 1) return mocap_error_set(err, MOCAP_E_PARSE, tn, 0, "no rows");
  const double *D = poses->data;
  /* DataRate is one number: every step must match the mean. */
  double dt = 0.0;
  if (nr > 1) {
    dt = (D[(nr - 1) * nc + (size_t)tcol] - D[(size_t)tcol]) / (double)(nr - 1);
    if (!(dt > 0)) return mocap_error_set(err, MOCAP_E_PARSE, tn, 0, "time: not increasing");
    for (size_t r = 1; r < nr; ++r) {
      double d = D[r * nc + (size_t)tcol] - D[(r - 1) * nc + (size_t)tcol];
      if (!(fabs(d - dt) <= MOCAP_OPENSIM_RATE_RTOL * dt))
        return mocap_error_set(err, MOCAP_E_PARSE, tn, (long)r + 2,
                               "time: %.9g s after the row before, the mean step is %.9g s (DataRate is one number)", d,
                               dt);
    }
  }
  int *qcol = NULL;
  size_t ni = 0;
  int st = find_items(poses, tn, &qcol, &ni, err);
  if (st == MOCAP_OK) st = check_labels(poses, tn, qcol, ni, err);
  mocap__atomic_file af;
  if (st == MOCAP_OK) st = mocap__atomic_open(&af, path, err);
  if (st != MOCAP_OK) {
    mocap__free(qcol);
    return st;
  }
  FILE *f = af.fp;
  /* A single row has no step: its rate is written as 0 (our choice). 12
   * digits, so that the mean step's rounding (29.999999999999996 for 30 Hz)
   * does not show: the rate is metadata, the times carry 17 digits. */
  fprintf(f, "DataRate=%.12g\nDataType=Quaternion\nversion=3\nOpenSimVersion=%s\nendheader\ntime",
          dt > 0 ? 1.0 / dt : 0.0, MOCAP_OPENSIM_VERSION);
  for (size_t i = 0; i < ni; ++i) {
    const char *nm = poses->names[qcol[4 * i]];
    char item[1024], label[1100];
    snprintf(item, sizeof item, "%.*s", (int)(strlen(nm) - 3), nm);
    item_label(item, label, sizeof label);
    fprintf(f, "\t%s", label);
  }
  fputc('\n', f);
  for (size_t r = 0; r < nr; ++r) {
    const double *row = D + r * nc;
    fprintf(f, "%.17g", row[tcol]);
    for (size_t i = 0; i < ni; ++i) {
      double q[4], o[4];
      for (int k = 0; k < 4; ++k) q[k] = row[qcol[4 * i + (size_t)k]];
      to_file_frame(axes, 0, q, o);
      fprintf(f, "\t%.17g,%.17g,%.17g,%.17g", o[0], o[1], o[2], o[3]);
    }
    fputc('\n', f);
  }
  mocap__free(qcol);
  return mocap__atomic_commit(&af, err);
}

/* ------------------------------------------------------------------ reader */

static char *trim(char *s) {
  while (*s == ' ' || *s == '\t') ++s;
  size_t n = strlen(s);
  while (n && (s[n - 1] == ' ' || s[n - 1] == '\t' || s[n - 1] == '\r')) s[--n] = '\0';
  return s;
}

/* A finite number filling [s, end) exactly. */
static int parse_number(const char *s, const char *end, double *v) {
  char buf[64];
  size_t n = (size_t)(end - s);
  if (n == 0 || n >= sizeof buf) return -1;
  memcpy(buf, s, n);
  buf[n] = '\0';
  char *e;
  errno = 0;
  *v = strtod(buf, &e);
  return *e == '\0' && e != buf && isfinite(*v) && errno != ERANGE ? 0 : -1;
}

/* A data line before endheader: starts like a number. */
static int looks_numeric(const char *s) {
  return isdigit((unsigned char)s[0]) || ((s[0] == '-' || s[0] == '+' || s[0] == '.') && s[1] &&
                                          (isdigit((unsigned char)s[1]) || s[1] == '.'));
}

typedef struct sto_rows {
  double *v; /* rows x (1 + 4 n_labels) */
  size_t n, cap, width;
} sto_rows;

static int rows_push(sto_rows *r) {
  if (r->n == r->cap) {
    size_t cap = r->cap ? 2 * r->cap : 256;
    double *v = mocap__realloc_array(r->v, cap, r->width * sizeof *v);
    if (!v) return -1;
    r->v = v;
    r->cap = cap;
  }
  ++r->n;
  return 0;
}

/* Splits a line at tabs into at most cap fields (in place); returns the
 * count (cap + 1 when there are more). */
static size_t split_tabs(char *s, char **field, size_t cap) {
  size_t n = 0;
  for (;;) {
    char *t = strchr(s, '\t');
    if (n < cap) field[n] = s;
    ++n;
    if (!t) break;
    *t = '\0';
    s = t + 1;
    if (n > cap) break;
  }
  return n;
}

/* One cell "w,x,y,z" to a unit quaternion. */
static int parse_quat(const char *cell, double q[4]) {
  const char *s = cell;
  for (int k = 0; k < 4; ++k) {
    const char *e = strchr(s, ',');
    if (k < 3 && !e) return -1;
    if (k == 3) {
      if (e) return -1;
      e = s + strlen(s);
    }
    while (s < e && (*s == ' ')) ++s;
    const char *ee = e;
    while (ee > s && ee[-1] == ' ') --ee;
    if (parse_number(s, ee, &q[k])) return -1;
    s = e + 1;
  }
  return 0;
}

int mocap_opensim_sto_read(const char *path, mocap_opensim_axes axes, mocap_table **out, mocap_error *err) {
  if (!path || !out) return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "sto read: NULL argument");
  *out = NULL;
  if (axes != MOCAP_OPENSIM_Z_UP && axes != MOCAP_OPENSIM_Y_UP)
    return mocap_error_set(err, MOCAP_E_INVALID, path, 0, "sto read: unknown axes %d", (int)axes);
  mocap__reader rd;
  int st = mocap__reader_open(&rd, path, NULL, err);
  if (st != MOCAP_OK) return st;
  char *line;
  size_t len;
  int eol, got, have_type = 0;
  /* Header: key=value lines and free text up to "endheader". */
  for (;;) {
    got = mocap__reader_line(&rd, &line, &len, &eol, err);
    if (got < 0) {
      st = got;
      goto done;
    }
    if (got == 0) {
      st = mocap_error_set(err, MOCAP_E_PARSE, path, rd.lineno, "no 'endheader' line (an OpenSim header ends with one)");
      goto done;
    }
    char *s = trim(line);
    if (!strcmp(s, "endheader")) break;
    if (looks_numeric(s) && strchr(s, '\t')) {
      st = mocap_error_set(err, MOCAP_E_PARSE, path, rd.lineno, "a data row before 'endheader'");
      goto done;
    }
    char *eq = strchr(s, '=');
    if (!eq) continue;
    *eq = '\0';
    char *key = trim(s), *val = trim(eq + 1);
    if (!strcmp(key, "DataType")) {
      if (strcmp(val, "Quaternion")) {
        st = mocap_error_set(err, MOCAP_E_PARSE, path, rd.lineno, "DataType=%s: expected Quaternion (an orientations file)",
                             val);
        goto done;
      }
      have_type = 1;
    } else if (!strcmp(key, "DataRate")) {
      double v;
      if (parse_number(val, val + strlen(val), &v) || v < 0) {
        st = mocap_error_set(err, MOCAP_E_PARSE, path, rd.lineno, "DataRate: not a rate in Hz: '%s'", val);
        goto done;
      }
    }
  }
  if (!have_type) {
    st = mocap_error_set(err, MOCAP_E_PARSE, path, rd.lineno, "no DataType=Quaternion in the header");
    goto done;
  }
  /* Column labels: the first line that is not blank (as OpenSim reads). */
  while ((got = mocap__reader_line(&rd, &line, &len, &eol, err)) > 0 && !*trim(line)) {
  }
  if (got <= 0) {
    st = got < 0 ? got : mocap_error_set(err, MOCAP_E_PARSE, path, rd.lineno + 1, "no column labels after 'endheader'");
    goto done;
  }
  char *lab = trim(line);
  size_t nl = 1;
  for (const char *p = lab; *p; ++p) nl += *p == '\t';
  if (nl > MOCAP_TABLE_MAX_COLUMNS / 4) {
    st = mocap_error_set(err, MOCAP_E_PARSE, path, rd.lineno, "%zu columns, more than %d", nl,
                         MOCAP_TABLE_MAX_COLUMNS / 4);
    goto done;
  }
  char **field = mocap__calloc(nl + 1, sizeof *field);
  char **names = mocap__calloc(4 * nl + 1, sizeof *names);
  char **labels = mocap__calloc(nl + 1, sizeof *labels);
  sto_rows rows = {NULL, 0, 0, 1 + 4 * (nl - 1)};
  long label_line = rd.lineno;
  mocap__names seen, items;
  int idx_ok = mocap__names_init(&seen, nl, 0) == 0;
  idx_ok &= mocap__names_init(&items, nl, 0) == 0;
  if (!field || !names || !labels || !idx_ok) {
    st = mocap_error_set(err, MOCAP_E_NOMEM, path, 0, "out of memory");
    goto done2;
  }
  split_tabs(lab, field, nl);
  if (strcmp(trim(field[0]), "time")) {
    st = mocap_error_set(err, MOCAP_E_PARSE, path, label_line, "first column '%s': expected 'time'", field[0]);
    goto done2;
  }
  if (nl < 2) {
    st = mocap_error_set(err, MOCAP_E_PARSE, path, label_line, "no IMU columns after 'time'");
    goto done2;
  }
  names[0] = mocap__strdup("time");
  if (!names[0]) st = MOCAP_E_NOMEM;
  for (size_t c = 1; c < nl && st == MOCAP_OK; ++c) {
    char *l = trim(field[c]);
    if (!*l) {
      st = mocap_error_set(err, MOCAP_E_PARSE, path, label_line, "column %zu: empty label", c + 1);
      break;
    }
    if (!(labels[c] = mocap__strdup(l))) {
      st = MOCAP_E_NOMEM;
      break;
    }
    long prev = mocap__names_add(&seen, labels[c], c);
    if (prev == -2) {
      st = MOCAP_E_NOMEM;
      break;
    }
    if (prev >= 0) {
      st = mocap_error_set(err, MOCAP_E_PARSE, path, label_line, "column '%s' appears twice", l);
      break;
    }
    char item[1024];
    label_item(l, item, sizeof item);
    static const char *const qc[4] = {"qw", "qx", "qy", "qz"};
    for (int k = 0; k < 4 && st == MOCAP_OK; ++k) {
      char nm[1100];
      snprintf(nm, sizeof nm, "%s.%s", item, qc[k]);
      if (!(names[1 + 4 * (c - 1) + (size_t)k] = mocap__strdup(nm))) st = MOCAP_E_NOMEM;
    }
  }
  /* Two labels may map to one item name (femur_r_imu and r_upper_leg_imu). */
  for (size_t c = 1; c < nl && st == MOCAP_OK; ++c) {
    long d = mocap__names_add(&items, names[1 + 4 * (c - 1)], c);
    if (d == -2) st = MOCAP_E_NOMEM;
    if (d >= 0)
      st = mocap_error_set(err, MOCAP_E_PARSE, path, label_line, "columns '%s' and '%s' both stand for '%.*s'",
                           labels[d], labels[c], (int)(strlen(names[1 + 4 * (c - 1)]) - 3), names[1 + 4 * (c - 1)]);
  }
  if (st == MOCAP_E_NOMEM) mocap_error_set(err, MOCAP_E_NOMEM, path, 0, "out of memory");
  if (st != MOCAP_OK) goto done2;
  /* Rows. */
  while (st == MOCAP_OK && (got = mocap__reader_line(&rd, &line, &len, &eol, err)) > 0) {
    char *s = trim(line);
    if (!*s) continue; /* blank lines (a trailing one) */
    size_t nf = split_tabs(s, field, nl);
    if (nf != nl) {
      st = mocap_error_set(err, MOCAP_E_PARSE, path, rd.lineno, "%s%zu fields, the header has %zu columns",
                           nf > nl ? "more than " : "", nf > nl ? nl : nf, nl);
      break;
    }
    if (rows_push(&rows)) {
      st = mocap_error_set(err, MOCAP_E_NOMEM, path, rd.lineno, "out of memory");
      break;
    }
    double *v = rows.v + (rows.n - 1) * rows.width;
    char *ts = trim(field[0]);
    if (parse_number(ts, ts + strlen(ts), &v[0])) {
      st = mocap_error_set(err, MOCAP_E_PARSE, path, rd.lineno, "column 'time': not a number: '%s'", ts);
      break;
    }
    if (rows.n > 1 && !(v[0] > v[-(long)rows.width])) {
      st = mocap_error_set(err, MOCAP_E_PARSE, path, rd.lineno, "column 'time': %.17g is not after %.17g", v[0],
                           v[-(long)rows.width]);
      break;
    }
    for (size_t c = 1; c < nl; ++c) {
      double q[4];
      char *cell = trim(field[c]);
      if (parse_quat(cell, q)) {
        st = mocap_error_set(err, MOCAP_E_PARSE, path, rd.lineno,
                             "column '%s': expected a quaternion w,x,y,z (four finite numbers), got '%.60s'",
                             labels[c], cell);
        break;
      }
      double nrm = sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
      if (!(fabs(nrm - 1.0) <= MOCAP_OPENSIM_QUAT_NORM_TOL)) {
        st = mocap_error_set(err, MOCAP_E_PARSE, path, rd.lineno, "column '%s': quaternion norm %.6g, not a unit quaternion",
                             labels[c], nrm);
        break;
      }
      for (int k = 0; k < 4; ++k) q[k] /= nrm;
      to_file_frame(axes, 1, q, v + 1 + 4 * (c - 1));
    }
  }
  if (st == MOCAP_OK && got < 0) st = got;
  if (st == MOCAP_OK && rows.n == 0)
    st = mocap_error_set(err, MOCAP_E_PARSE, path, rd.lineno, "no data rows after the column labels");
  if (st == MOCAP_OK) {
    st = mocap_table_create(rows.n, rows.width, (const char *const *)names, out);
    if (st == MOCAP_OK)
      memcpy((*out)->data, rows.v, rows.n * rows.width * sizeof *rows.v);
    else
      mocap_error_set(err, st, path, 0, "out of memory");
  }
done2:
  mocap__names_free(&seen);
  mocap__names_free(&items);
  mocap__free(rows.v);
  if (names) mocap__free_strings(names, 4 * nl + 1);
  if (labels) mocap__free_strings(labels, nl + 1);
  mocap__free(field);
done:
  mocap__reader_close(&rd);
  return st;
}
