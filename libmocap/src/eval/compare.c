/* compare.c: joint-angle errors of an estimate against a reference table
 * (compare.h): time matching, wrapped differences, RMSE / max / bias per
 * column, and the TSV report. Reads tables only; writes only the report. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "core/util.h"
#include "io/atomic.h"
#include "mocap/compare.h"

/* d wrapped to [-180, 180) degrees. */
static double wrap_deg(double d) { return d - 360.0 * floor((d + 180.0) / 360.0); }

void mocap_compare_result_destroy(mocap_compare_result **rp) {
  if (!rp || !*rp) return;
  mocap_compare_result *r = *rp;
  mocap__free_strings(r->joint, r->n_columns);
  mocap__free_strings(r->angle, r->n_columns);
  mocap__free(r->rmse_deg);
  mocap__free(r->max_deg);
  mocap__free(r->mean_deg);
  mocap__free(r->n);
  mocap__free(r);
  *rp = NULL;
}

/* An angle column is `<joint>.<angle>` with both parts non-empty; the last
 * dot splits them, so joint names may themselves contain dots. */
static const char *angle_dot(const char *name) {
  const char *dot = strrchr(name, '.');
  if (!dot || dot == name || dot[1] == '\0') return NULL;
  return dot;
}

/* First reference row with time >= t - tol (n_rows if none). */
static size_t lower_row(const mocap_table *ref, int tc, double t) {
  size_t lo = 0, hi = ref->n_rows;
  while (lo < hi) {
    size_t mid = lo + (hi - lo) / 2;
    if (ref->data[mid * ref->n_cols + (size_t)tc] < t - MOCAP_COMPARE_TIME_TOL) lo = mid + 1;
    else hi = mid;
  }
  return lo;
}

int mocap_compare_angles(const mocap_table *est, const mocap_table *ref, double t_from, double t_to,
                         mocap_compare_result **out, mocap_error *err) {
  if (!out) return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "compare: NULL result pointer");
  *out = NULL;
  if (!est || !ref) return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "compare: NULL table");
  if (isnan(t_from) || isnan(t_to) || t_to < t_from)
    return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "compare: window [%g, %g] s is empty", t_from, t_to);
  int etc = mocap_table_find(est, "time"), rtc = mocap_table_find(ref, "time");
  if (etc < 0) return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "compare: the estimate has no 'time' column");
  if (rtc < 0) return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "compare: the reference has no 'time' column");
  if (ref->n_rows == 0) return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "compare: the reference has no rows");
  for (size_t k = 0; k < ref->n_rows; ++k) {
    double t = ref->data[k * ref->n_cols + (size_t)rtc];
    if (!isfinite(t))
      return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "compare: reference row %zu: time is not finite", k + 1);
    if (k > 0 && !(t > ref->data[(k - 1) * ref->n_cols + (size_t)rtc]))
      return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0,
                             "compare: reference row %zu: time %.9g s is not after the previous row", k + 1, t);
  }

  /* Columns in both tables, in estimate order: ecol[i] and rcol[i]. */
  int *ecol = mocap__malloc((est->n_cols + 1) * sizeof *ecol), *rcol = mocap__malloc((est->n_cols + 1) * sizeof *rcol);
  mocap_compare_result *r = mocap__calloc(1, sizeof *r);
  int st = MOCAP_OK;
  if (!ecol || !rcol || !r) goto nomem;
  size_t nc = 0;
  for (size_t c = 0; c < est->n_cols; ++c) {
    if ((int)c == etc || !angle_dot(est->names[c])) continue;
    int rc = mocap_table_find(ref, est->names[c]);
    if (rc < 0 || rc == rtc) continue;
    ecol[nc] = (int)c;
    rcol[nc] = rc;
    ++nc;
  }
  if (nc == 0) {
    st = mocap_error_set(err, MOCAP_E_INVALID, NULL, 0,
                         "compare: no '<joint>.<angle>' column is in both the estimate and the reference");
    goto fail;
  }
  r->n_columns = nc;
  r->joint = mocap__calloc(nc, sizeof *r->joint);
  r->angle = mocap__calloc(nc, sizeof *r->angle);
  r->rmse_deg = mocap__calloc(nc, sizeof *r->rmse_deg);
  r->max_deg = mocap__calloc(nc, sizeof *r->max_deg);
  r->mean_deg = mocap__calloc(nc, sizeof *r->mean_deg);
  r->n = mocap__calloc(nc, sizeof *r->n);
  if (!r->joint || !r->angle || !r->rmse_deg || !r->max_deg || !r->mean_deg || !r->n) goto nomem;
  for (size_t i = 0; i < nc; ++i) {
    const char *name = est->names[ecol[i]], *dot = angle_dot(name);
    size_t len = (size_t)(dot - name);
    r->joint[i] = mocap__malloc(len + 1);
    r->angle[i] = mocap__strdup(dot + 1);
    if (!r->joint[i] || !r->angle[i]) goto nomem;
    memcpy(r->joint[i], name, len);
    r->joint[i][len] = '\0';
  }
  r->t_from = t_from;
  r->t_to = t_to;

  /* Sums of error and squared error; the maxima directly in r. */
  double t_first = ref->data[(size_t)rtc], t_last = ref->data[(ref->n_rows - 1) * ref->n_cols + (size_t)rtc];
  for (size_t k = 0; k < est->n_rows; ++k) {
    const double *erow = est->data + k * est->n_cols;
    double t = erow[etc];
    if (!isfinite(t)) {
      st = mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "compare: estimate row %zu: time is not finite", k + 1);
      goto fail;
    }
    if (t < t_from || t > t_to) continue;
    if (t < t_first - MOCAP_COMPARE_TIME_TOL || t > t_last + MOCAP_COMPARE_TIME_TOL) continue;
    size_t j = lower_row(ref, rtc, t);
    /* Exact: reference row j is within the tolerance; else interpolate
     * between rows j-1 and j (both exist, t is inside the span). */
    const double *r1 = ref->data + j * ref->n_cols, *r0 = NULL;
    double w = 0.0;
    int exact = j < ref->n_rows && fabs(r1[rtc] - t) <= MOCAP_COMPARE_TIME_TOL;
    if (!exact) {
      if (j == 0 || j >= ref->n_rows) continue; /* cannot happen inside the span; be safe */
      r0 = ref->data + (j - 1) * ref->n_cols;
      w = (t - r0[rtc]) / (r1[rtc] - r0[rtc]);
    }
    for (size_t i = 0; i < nc; ++i) {
      double e = erow[ecol[i]], v1 = r1[rcol[i]], v;
      if (!isfinite(e)) {
        st = mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "compare: estimate column '%s' at time %.9g s: not a finite number",
                             est->names[ecol[i]], t);
        goto fail;
      }
      if (exact) {
        v = v1;
      } else {
        double v0 = r0[rcol[i]];
        v = v0 + w * wrap_deg(v1 - v0);
      }
      if (!isfinite(v)) {
        st = mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "compare: reference column '%s' near time %.9g s: not a finite number",
                             est->names[ecol[i]], t);
        goto fail;
      }
      double d = wrap_deg(e - v);
      r->mean_deg[i] += d;
      r->rmse_deg[i] += d * d;
      if (fabs(d) > r->max_deg[i]) r->max_deg[i] = fabs(d);
      r->n[i] += 1;
    }
    r->n_rows += 1;
    r->n_exact += (size_t)exact;
  }
  if (r->n_rows == 0) {
    st = mocap_error_set(err, MOCAP_E_INVALID, NULL, 0,
                         "compare: no estimate row lies in the window [%g, %g] s and the reference's times [%g, %g] s",
                         t_from, t_to, t_first, t_last);
    goto fail;
  }
  r->worst_rmse_column = r->worst_max_column = 0;
  for (size_t i = 0; i < nc; ++i) {
    double n = (double)r->n[i];
    r->mean_deg[i] /= n;
    r->rmse_deg[i] = sqrt(r->rmse_deg[i] / n);
    if (r->rmse_deg[i] > r->rmse_deg[r->worst_rmse_column]) r->worst_rmse_column = (int)i;
    if (r->max_deg[i] > r->max_deg[r->worst_max_column]) r->worst_max_column = (int)i;
  }
  r->worst_rmse_deg = r->rmse_deg[r->worst_rmse_column];
  r->worst_max_deg = r->max_deg[r->worst_max_column];
  mocap__free(ecol);
  mocap__free(rcol);
  *out = r;
  return MOCAP_OK;
nomem:
  st = mocap_error_set(err, MOCAP_E_NOMEM, NULL, 0, "compare: out of memory");
fail:
  mocap__free(ecol);
  mocap__free(rcol);
  mocap_compare_result_destroy(&r);
  return st;
}

int mocap_compare_write(const mocap_compare_result *res, const char *path, mocap_error *err) {
  if (!res || !path) return mocap_error_set(err, MOCAP_E_INVALID, path, 0, "compare: NULL argument");
  mocap__atomic_file f;
  int st = mocap__atomic_open(&f, path, err);
  if (st) return st;
  fprintf(f.fp, "joint\tangle\trmse_deg\tmax_deg\tmean_deg\tn\n");
  for (size_t i = 0; i < res->n_columns; ++i)
    fprintf(f.fp, "%s\t%s\t%.9g\t%.9g\t%.9g\t%zu\n", res->joint[i], res->angle[i], res->rmse_deg[i], res->max_deg[i],
            res->mean_deg[i], res->n[i]);
  return mocap__atomic_commit(&f, err);
}
