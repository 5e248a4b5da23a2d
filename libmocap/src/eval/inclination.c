/* inclination.c: the heading-free orientation error of one sensor
 * (evaluate.h, docs/evaluate.md "Inclination"), as the BROAD benchmark
 * defines it: at each reference sample the angle between the reference's and
 * the estimate's "up" direction in the sensor frame,
 *   u = R^{SL} e_z  (the third row of R^{LS}),   e = acos(u_ref . u_est),
 * and its RMSE over the rows of the reference's mask (the movement phase).
 * Tracks are read from pose tables or Motion-BIDS ORNT channels. Touches
 * core, io (tables, channels, atomic files) only. */
#include "mocap/evaluate.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "core/util.h"
#include "io/atomic.h"
#include "mocap/quat.h"
#include "mocap/vec3.h"

#define RAD2DEG (180.0 / 3.14159265358979323846)
/* Slack in counting how many reference steps fit in max_lag_s (as evaluate.c). */
#define MOCAP_EVAL_INCLINATION_LAG_SLACK 1e-9

void mocap_eval_track_destroy(mocap_eval_track **t) {
  if (!t || !*t) return;
  free((*t)->time);
  free((*t)->quat);
  free((*t)->mask);
  free((*t)->name);
  free((*t)->source);
  free(*t);
  *t = NULL;
}

int mocap_eval_track_create(size_t n, int with_mask, const char *name, const char *source, mocap_eval_track **out) {
  if (!out) return MOCAP_E_INVALID;
  *out = NULL;
  mocap_eval_track *t = calloc(1, sizeof *t);
  if (!t) return MOCAP_E_NOMEM;
  t->n = n;
  t->time = mocap__calloc(n ? n : 1, sizeof *t->time);
  t->quat = mocap__calloc(n ? 4 * n : 4, sizeof *t->quat);
  t->mask = with_mask ? mocap__calloc(n ? n : 1, 1) : NULL;
  t->name = name ? mocap__strdup(name) : NULL;
  t->source = source ? mocap__strdup(source) : NULL;
  if (!t->time || !t->quat || (with_mask && !t->mask) || (name && !t->name) || (source && !t->source)) {
    mocap_eval_track_destroy(&t);
    return MOCAP_E_NOMEM;
  }
  for (size_t i = 0; i < 4 * n; ++i) t->quat[i] = NAN;
  if (t->mask) memset(t->mask, 1, n);
  *out = t;
  return MOCAP_OK;
}

/* Strips a ".qw" suffix: fills stem (cap bytes) and returns 1 if s has it. */
static int qw_stem(const char *s, char *stem, size_t cap) {
  size_t n = strlen(s);
  if (n < 4 || strcmp(s + n - 3, ".qw") != 0 || n - 3 >= cap) return 0;
  memcpy(stem, s, n - 3);
  stem[n - 3] = '\0';
  return 1;
}

int mocap_eval_track_from_table(const mocap_table *t, const char *name, const char *source, mocap_eval_track **out,
                                mocap_error *err) {
  static const char *const comp[4] = {"qw", "qx", "qy", "qz"};
  const char *src = source ? source : "table";
  if (!out) return MOCAP_E_INVALID;
  *out = NULL;
  if (!t) return mocap_error_set(err, MOCAP_E_INVALID, src, 0, "NULL table");
  int tcol = mocap_table_find(t, "time");
  if (tcol < 0) return mocap_error_set(err, MOCAP_E_PARSE, src, 1, "no 'time' column");
  char stem[256] = "";
  if (!name) {
    int found = 0;
    char cand[256];
    for (size_t c = 0; c < t->n_cols; ++c)
      if (qw_stem(t->names[c], cand, sizeof cand)) {
        if (found++) return mocap_error_set(err, MOCAP_E_PARSE, src, 1, "more than one orientation ('%s', '%s'): name the sensor", stem, cand);
        snprintf(stem, sizeof stem, "%s", cand);
      }
    if (!found) return mocap_error_set(err, MOCAP_E_PARSE, src, 1, "no orientation columns (<name>.qw .qx .qy .qz)");
    name = stem;
  }
  int col[4];
  for (int c = 0; c < 4; ++c) {
    char nm[300];
    snprintf(nm, sizeof nm, "%s.%s", name, comp[c]);
    col[c] = mocap_table_find(t, nm);
    if (col[c] < 0) return mocap_error_set(err, MOCAP_E_PARSE, src, 1, "no column '%s'", nm);
  }
  mocap_eval_track *k = NULL;
  if (mocap_eval_track_create(t->n_rows, 0, name, src, &k)) return mocap_error_set(err, MOCAP_E_NOMEM, src, 0, "out of memory");
  for (size_t r = 0; r < t->n_rows; ++r) {
    const double *row = t->data + r * t->n_cols;
    k->time[r] = row[tcol];
    for (int c = 0; c < 4; ++c) k->quat[4 * r + (size_t)c] = row[col[c]];
  }
  *out = k;
  return MOCAP_OK;
}

int mocap_eval_track_from_channels(const mocap_channels *ch, const char *name, const char *mask_channel,
                                   const char *source, mocap_eval_track **out, mocap_error *err) {
  static const char *const comp1[4] = {"quat_w", "quat_x", "quat_y", "quat_z"};
  static const char *const comp2[4] = {"w", "x", "y", "z"};
  const char *src = source ? source : "recording";
  if (!out) return MOCAP_E_INVALID;
  *out = NULL;
  if (!ch) return mocap_error_set(err, MOCAP_E_INVALID, src, 0, "NULL channels");
  size_t nc = ch->n_channels, nr = ch->n_samples;
  if (!name) {
    for (size_t c = 0; c < nc; ++c) {
      if (strcmp(ch->type[c], "ORNT") != 0) continue;
      if (name && strcmp(name, ch->tracked_point[c]) != 0)
        return mocap_error_set(err, MOCAP_E_PARSE, src, 0, "ORNT channels of more than one tracked point ('%s', '%s'): name one",
                               name, ch->tracked_point[c]);
      name = ch->tracked_point[c];
    }
    if (!name) return mocap_error_set(err, MOCAP_E_PARSE, src, 0, "no ORNT channels");
  }
  int col[4];
  for (int c = 0; c < 4; ++c) {
    col[c] = mocap_channels_find(ch, name, "ORNT", comp1[c]);
    if (col[c] < 0) col[c] = mocap_channels_find(ch, name, "ORNT", comp2[c]);
    if (col[c] < 0)
      return mocap_error_set(err, MOCAP_E_PARSE, src, 0, "tracked point '%s': no ORNT channel of component %s", name, comp1[c]);
  }
  int tcol = -1, mcol = -1;
  for (size_t c = 0; c < nc; ++c) {
    if (strcmp(ch->name[c], "time") == 0 && strcmp(ch->type[c], "LATENCY") == 0) tcol = (int)c;
    if (mask_channel && strcmp(ch->name[c], mask_channel) == 0) mcol = (int)c;
  }
  if (mask_channel && mcol < 0) return mocap_error_set(err, MOCAP_E_PARSE, src, 0, "no channel '%s' (the mask)", mask_channel);
  if (tcol < 0 && !(ch->rate_hz > 0))
    return mocap_error_set(err, MOCAP_E_PARSE, src, 0, "no 'time' LATENCY channel and no SamplingFrequency");
  mocap_eval_track *k = NULL;
  if (mocap_eval_track_create(nr, mcol >= 0, name, src, &k)) return mocap_error_set(err, MOCAP_E_NOMEM, src, 0, "out of memory");
  for (size_t r = 0; r < nr; ++r) {
    const double *row = ch->data + r * nc;
    k->time[r] = tcol >= 0 ? row[tcol] : (double)r / ch->rate_hz;
    for (int c = 0; c < 4; ++c) k->quat[4 * r + (size_t)c] = row[col[c]];
    if (mcol >= 0) k->mask[r] = row[mcol] == 1.0;
  }
  *out = k;
  return MOCAP_OK;
}

/* u = R^{SL} e_z of q = q^{LS}: the third row of R^{LS}. */
static void up_in_sensor(const double q[4], double u[3]) {
  const double ez[3] = {0.0, 0.0, 1.0};
  mocap_quat_rotate_inv(q, ez, u);
}

double mocap_eval_inclination_angle(const double q_ref[4], const double q_est[4]) {
  double a[4], b[4], ua[3], ub[3], c[3];
  memcpy(a, q_ref, sizeof a);
  memcpy(b, q_est, sizeof b);
  if (!(mocap_quat_normalize(a) > 0) || !(mocap_quat_normalize(b) > 0)) return NAN;
  up_in_sensor(a, ua);
  up_in_sensor(b, ub);
  /* atan2 of |cross| and dot keeps full precision near 0 and pi. */
  mocap_vec3_cross(ua, ub, c);
  return atan2(mocap_vec3_norm(c), mocap_vec3_dot(ua, ub));
}

static int finite4(const double *q) { return isfinite(q[0]) && isfinite(q[1]) && isfinite(q[2]) && isfinite(q[3]); }

static int check_track_times(const mocap_eval_track *t, mocap_error *err) {
  const char *src = t->source ? t->source : "track";
  for (size_t r = 0; r < t->n; ++r) {
    if (!isfinite(t->time[r])) return mocap_error_set(err, MOCAP_E_PARSE, src, 0, "time: not finite in row %zu", r + 1);
    if (r > 0 && !(t->time[r] > t->time[r - 1]))
      return mocap_error_set(err, MOCAP_E_PARSE, src, 0, "time: not increasing at row %zu (%.9g after %.9g)", r + 1,
                             t->time[r], t->time[r - 1]);
  }
  return MOCAP_OK;
}

/* The estimate at time x, from rows k, k+1 bracketing it: q_k (x) Exp(u Log(q_k^c q_{k+1})),
 * the slerp written with the SO(3) maps. 0 if either row is unknown. */
static int interpolate(const mocap_eval_track *e, size_t k, double x, double q[4]) {
  const double *a = e->quat + 4 * k;
  if (k + 1 >= e->n || x <= e->time[k]) {
    memcpy(q, a, 4 * sizeof *q);
    return finite4(q);
  }
  const double *b = e->quat + 4 * (k + 1);
  if (!finite4(a) || !finite4(b)) return 0;
  double u = (x - e->time[k]) / (e->time[k + 1] - e->time[k]), ac[4], d[4], phi[3], ex[4], an[4], bn[4];
  memcpy(an, a, sizeof an);
  memcpy(bn, b, sizeof bn);
  mocap_quat_normalize(an);
  mocap_quat_normalize(bn);
  mocap_quat_conj(an, ac);
  mocap_quat_mul(ac, bn, d);
  mocap_quat_log(d, phi); /* the shorter way: Log takes the sign of w into account */
  mocap_vec3_scale(phi, u, phi);
  mocap_quat_exp(phi, ex);
  mocap_quat_mul(an, ex, q);
  return 1;
}

void mocap_eval_inclination_destroy(mocap_eval_inclination **r) {
  if (!r || !*r) return;
  free((*r)->time);
  free((*r)->error_deg);
  free((*r)->used);
  free(*r);
  *r = NULL;
}

mocap_eval_inclination_options mocap_eval_inclination_options_default(void) {
  mocap_eval_inclination_options o;
  o.max_lag_s = 0.0;
  return o;
}

int mocap_eval_inclination_options_validate(const mocap_eval_inclination_options *o, mocap_error *err) {
  if (!o) return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "inclination options: NULL");
  if (!(o->max_lag_s >= 0) || !isfinite(o->max_lag_s))
    return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "inclination options: max_lag_s: must be finite and >= 0");
  return MOCAP_OK;
}

/* The inclination error (deg) of every reference row i with ok[i] set, the
 * estimate taken at t_i + lag; rows where the estimate is unknown clear ok[i]
 * when clear_unknown, else count as NaN. Returns the sum of squares over the
 * rows left with ok set. */
static double score_lag(const mocap_eval_track *est, const mocap_eval_track *ref, double lag, unsigned char *ok,
                        int clear_unknown, double *err_deg) {
  double ss = 0;
  size_t k = 0; /* est->time[k] <= x < est->time[k+1]; reference times increase, so k only moves forward */
  for (size_t i = 0; i < ref->n; ++i) {
    if (!ok[i]) continue;
    double x = ref->time[i] + lag, q[4], e = NAN;
    while (k + 1 < est->n && est->time[k + 1] <= x) ++k;
    if (x >= est->time[0] - MOCAP_EVAL_TIME_TOL && x <= est->time[est->n - 1] + MOCAP_EVAL_TIME_TOL &&
        interpolate(est, k, x, q))
      e = mocap_eval_inclination_angle(ref->quat + 4 * i, q) * RAD2DEG;
    if (err_deg) err_deg[i] = e;
    if (isfinite(e))
      ss += e * e;
    else if (clear_unknown)
      ok[i] = 0;
  }
  return ss;
}

int mocap_eval_inclination_run(const mocap_eval_track *est, const mocap_eval_track *ref,
                               const mocap_eval_inclination_options *opt, mocap_eval_inclination **out,
                               mocap_error *err) {
  if (!out) return MOCAP_E_INVALID;
  *out = NULL;
  if (!est || !ref) return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "inclination: NULL track");
  mocap_eval_inclination_options o = opt ? *opt : mocap_eval_inclination_options_default();
  int st;
  if ((st = mocap_eval_inclination_options_validate(&o, err)) || (st = check_track_times(est, err)) ||
      (st = check_track_times(ref, err)))
    return st;
  const char *src = ref->source ? ref->source : "reference";
  mocap_eval_inclination *r = calloc(1, sizeof *r);
  if (!r) return mocap_error_set(err, MOCAP_E_NOMEM, src, 0, "out of memory");
  size_t n = ref->n;
  r->n_rows = n;
  r->time = mocap__calloc(n ? n : 1, sizeof *r->time);
  r->error_deg = mocap__calloc(n ? n : 1, sizeof *r->error_deg);
  r->used = mocap__calloc(n ? n : 1, 1);
  if (!r->time || !r->error_deg || !r->used) {
    mocap_eval_inclination_destroy(&r);
    return mocap_error_set(err, MOCAP_E_NOMEM, src, 0, "out of memory");
  }
  /* The rows in the mask with a reference. */
  for (size_t i = 0; i < n; ++i) {
    r->time[i] = ref->time[i];
    r->error_deg[i] = NAN;
    if (ref->mask && !ref->mask[i])
      ++r->n_masked;
    else if (!finite4(ref->quat + 4 * i))
      ++r->n_no_reference;
    else
      r->used[i] = 1;
  }
  /* The lag grid: the reference's mean spacing. */
  double dt = n > 1 ? (ref->time[n - 1] - ref->time[0]) / (double)(n - 1) : 0.0;
  long m = dt > 0 ? (long)floor(o.max_lag_s / dt + MOCAP_EVAL_INCLINATION_LAG_SLACK) : 0;
  size_t candidates = 0;
  for (size_t i = 0; i < n; ++i) candidates += r->used[i];
  if (est->n > 0)
    for (long j = -m; j <= m; ++j) score_lag(est, ref, (double)j * dt, r->used, 1, NULL);
  for (size_t i = 0; i < n; ++i) r->n_used += r->used[i];
  r->n_no_estimate = candidates - r->n_used;
  if (r->n_used < MOCAP_EVAL_MIN_ROWS) {
    size_t nu = r->n_used;
    mocap_eval_inclination_destroy(&r);
    return mocap_error_set(err, MOCAP_E_INVALID, src, 0,
                           "inclination: %zu rows scored (the estimate and the reference's masked rows with a reference do not overlap)", nu);
  }
  /* The grid, then a parabola through the best grid lag and its neighbours. */
  double best = INFINITY, lag = 0.0;
  long jb = 0;
  double ss_m = NAN, ss_p = NAN;
  for (long j = -m; j <= m; ++j) {
    double ss = score_lag(est, ref, (double)j * dt, r->used, 0, NULL);
    if (ss < best) best = ss, jb = j;
  }
  lag = (double)jb * dt;
  if (jb > -m && jb < m) {
    ss_m = score_lag(est, ref, (double)(jb - 1) * dt, r->used, 0, NULL);
    ss_p = score_lag(est, ref, (double)(jb + 1) * dt, r->used, 0, NULL);
    double curv = ss_m - 2.0 * best + ss_p;
    if (curv > 0) {
      double x = 0.5 * (ss_m - ss_p) / curv; /* in (-1/2, 1/2] grid steps, as jb is the grid minimum */
      double ss = score_lag(est, ref, lag + x * dt, r->used, 0, NULL);
      if (ss < best) best = ss, lag += x * dt;
    }
  }
  r->lag_s = lag;
  r->rmse_lag0_deg = sqrt(score_lag(est, ref, 0.0, r->used, 0, NULL) / (double)r->n_used);
  /* The series at that lag on every row with a reference, in the mask or not. */
  unsigned char *all = malloc(n ? n : 1);
  if (!all) {
    mocap_eval_inclination_destroy(&r);
    return mocap_error_set(err, MOCAP_E_NOMEM, src, 0, "out of memory");
  }
  for (size_t i = 0; i < n; ++i) all[i] = r->used[i] || finite4(ref->quat + 4 * i);
  score_lag(est, ref, lag, all, 0, r->error_deg);
  free(all);
  double sum = 0, sum2 = 0, mx = 0;
  for (size_t i = 0; i < n; ++i) {
    if (!r->used[i]) continue;
    double e = r->error_deg[i];
    sum += e;
    sum2 += e * e;
    if (e > mx) mx = e;
  }
  r->rmse_deg = sqrt(sum2 / (double)r->n_used);
  r->mean_deg = sum / (double)r->n_used;
  r->max_deg = mx;
  *out = r;
  return MOCAP_OK;
}

int mocap_eval_inclination_write(const mocap_eval_inclination *r, const char *path, mocap_error *err) {
  if (!r || !path) return mocap_error_set(err, MOCAP_E_INVALID, path, 0, "inclination: NULL argument");
  mocap__atomic_file f;
  int st = mocap__atomic_open(&f, path, err);
  if (st) return st;
  fprintf(f.fp, "time\tused\terror_deg\n");
  for (size_t i = 0; i < r->n_rows; ++i) {
    fprintf(f.fp, "%.17g\t%d\t", r->time[i], r->used[i] ? 1 : 0);
    if (isfinite(r->error_deg[i]))
      fprintf(f.fp, "%.9g\n", r->error_deg[i]);
    else
      fprintf(f.fp, "n/a\n");
  }
  return mocap__atomic_commit(&f, err);
}
