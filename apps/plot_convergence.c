/* plot_convergence.c: `mocap plot convergence`, the solver's cost and its
 * largest constraint violation against iteration, both on a log scale, from
 * the "history" array of `mocap solve`'s summary.json:
 *   "history": [{"iteration": 0, "cost": .., "max_constraint_violation": ..,
 *                "step_norm": .., "step_size": .., "time_s": ..}, ...]
 * iteration and cost are required in every entry; max_constraint_violation
 * may be null (a summary written before the Ceres histories had it), and
 * such entries are left out of the violation panel. The last entry of a
 * current summary is the returned point ("final": true), drawn as a ring. */
#define _GNU_SOURCE
#include <cjson/cJSON.h>
#include <getopt.h>
#include <math.h>
#include <plplot/plplot.h>
#include <stdlib.h>
#include <string.h>

#include "app.h"
#include "plot.h"

#define CMD "plot convergence"
/* Values at or below zero have no place on a log axis; they are drawn at
 * this fraction of the smallest positive value of the panel instead. */
#define CONV_ZERO_FLOOR 0.1

static void help(void) {
  printf(
      "usage: mocap plot convergence --summary summary.json --out FILE\n\n"
      "The cost and the max constraint violation against iteration (log scale),\n"
      "from the \"history\" array of mocap solve's summary.json.\n\n"
      "  --summary FILE    summary.json with a \"history\" array\n"
      "  --out FILE        .png, .svg or .pdf\n");
}

/* Draws the entries with a finite value only (a copy without the others). */
static void panel(const double *it_all, const double *v_all, size_t n_all, int last_final, const char *ylabel,
                  const char *title, int colour) {
  double *it = malloc((n_all ? n_all : 1) * sizeof *it), *v = malloc((n_all ? n_all : 1) * sizeof *v);
  size_t n = 0;
  int final_kept = 0;
  for (size_t k = 0; it && v && k < n_all; ++k)
    if (isfinite(v_all[k])) {
      it[n] = it_all[k], v[n++] = v_all[k];
      final_kept = last_final && k == n_all - 1;
    }
  if (!it || !v || n == 0) {
    free(it);
    free(v);
    pladv(0);
    plvpor(0.10, 0.96, 0.16, 0.88);
    plwind(0, 1, 0, 1);
    plcol0(PLOT_FG);
    plbox("bc", 0, 0, "bc", 0, 0);
    pllab("iteration", ylabel, title);
    plptex(0.5, 0.5, 1, 0, 0.5, "(not in this summary)");
    return;
  }
  double lo = 0, hi = 0;
  size_t pos = plot_range(v, n, 1, 1, &lo, &hi);
  if (!pos) lo = 1e-12, hi = 1.0;
  double floorv = lo * CONV_ZERO_FLOOR;
  double *y = malloc(n * sizeof *y);
  if (!y) return;
  for (size_t k = 0; k < n; ++k) y[k] = v[k] > 0 ? v[k] : floorv;
  if (pos < n) lo = floorv;
  double y0 = floor(log10(lo)), y1 = ceil(log10(hi));
  if (y1 - y0 < 1) y1 = y0 + 1;
  double x0 = it[0], x1 = it[n - 1];
  if (x1 <= x0) x1 = x0 + 1;
  pladv(0);
  plvpor(0.10, 0.96, 0.16, 0.88);
  plwind(x0 - 0.02 * (x1 - x0), x1 + 0.02 * (x1 - x0), y0, y1);
  /* At most ~8 labelled decades. */
  double ystep = y1 - y0 > 8 ? ceil((y1 - y0) / 8) : 0.0;
  plcol0(PLOT_GREY);
  plwidth(0.5);
  plbox("g", 0.0, 0, "g", ystep, 0);
  plcol0(PLOT_FG);
  plwidth(1.0);
  plbox("bcnst", 0.0, 0, "bcnstvl", ystep, 0);
  pllab("iteration", ylabel, title);
  plcol0(colour);
  plwidth(2.0);
  plot_line(it, 1, y, 1, n, 0, 1);
  for (size_t k = 0; k < n; ++k) {
    PLFLT px = it[k], py = log10(y[k]);
    plpoin(1, &px, &py, final_kept && k == n - 1 ? 4 : v[k] > 0 ? 17 : 4);
  }
  free(y);
  free(it);
  free(v);
}

int plot_convergence_main(int argc, char **argv) {
  static const struct option longopts[] = {
      {"summary", required_argument, 0, 's'}, {"out", required_argument, 0, 'o'}, APP_COMMON_LONGOPTS, {0, 0, 0, 0}};
  const char *summary = NULL, *out = NULL;
  int c;
  optind = 1;
  opterr = 0;
  while ((c = getopt_long(argc, argv, ":hqv", longopts, NULL)) != -1) {
    switch (c) {
      case 's': summary = optarg; break;
      case 'o': out = optarg; break;
      APP_COMMON_CASES(CMD, help)
    }
  }
  if (optind < argc) return app_usage(CMD, "unexpected argument '%s'", argv[optind]);
  if (!summary) return app_usage(CMD, "--summary is required");
  if (!out) return app_usage(CMD, "--out is required");
  if (!plot_device(out)) return app_usage(CMD, "--out: unknown figure type '%s' (use .png, .svg or .pdf)", out);

  char *text = app_read_all(summary, NULL);
  if (!text) return app_failf("%s: cannot read", summary);
  cJSON *root = cJSON_Parse(text);
  int rc = APP_EXIT_OK;
  double *it = NULL, *cost = NULL, *viol = NULL;
  if (!root) {
    const char *ep = cJSON_GetErrorPtr();
    long line = 1;
    for (const char *q = text; ep && q < ep && *q; ++q) line += *q == '\n';
    rc = app_failf("%s:%ld: JSON syntax error", summary, line);
    goto done;
  }
  const cJSON *hist = cJSON_GetObjectItemCaseSensitive(root, "history");
  if (!cJSON_IsArray(hist)) {
    rc = app_failf("%s: no \"history\" array of iterations", summary);
    goto done;
  }
  size_t n = (size_t)cJSON_GetArraySize(hist);
  if (n == 0) {
    rc = app_failf("%s: history: the array is empty", summary);
    goto done;
  }
  it = malloc(n * sizeof *it);
  cost = malloc(n * sizeof *cost);
  viol = malloc(n * sizeof *viol);
  if (!it || !cost || !viol) {
    rc = app_failf("out of memory");
    goto done;
  }
  size_t k = 0;
  int last_final = 0;
  const cJSON *e;
  cJSON_ArrayForEach(e, hist) {
    static const char *const field[3] = {"iteration", "cost", "max_constraint_violation"};
    double *dst[3] = {it + k, cost + k, viol + k};
    for (int f = 0; f < 3; ++f) {
      const cJSON *v = cJSON_IsObject(e) ? cJSON_GetObjectItemCaseSensitive(e, field[f]) : NULL;
      if (f == 2 && cJSON_IsNull(v)) {
        *dst[f] = NAN;
        continue;
      }
      if (!cJSON_IsNumber(v) || !isfinite(v->valuedouble)) {
        rc = app_failf("%s: history[%zu]: missing or non-numeric '%s'", summary, k, field[f]);
        goto done;
      }
      *dst[f] = v->valuedouble;
    }
    if (k > 0 && !(it[k] > it[k - 1])) {
      rc = app_failf("%s: history[%zu]: iteration %g does not follow %g", summary, k, it[k], it[k - 1]);
      goto done;
    }
    last_final = cJSON_IsTrue(cJSON_GetObjectItemCaseSensitive(e, "final"));
    ++k;
  }
  mocap_error err;
  mocap_error_clear(&err);
  plot_out o;
  if (plot_begin(&o, out, 1000, 800, 1, 2, &err) != MOCAP_OK) {
    rc = app_fail(&err);
    goto done;
  }
  const cJSON *solver = cJSON_GetObjectItemCaseSensitive(root, "solver");
  char title[300];
  const cJSON *iters = cJSON_GetObjectItemCaseSensitive(root, "iterations");
  size_t n_it = cJSON_IsNumber(iters) ? (size_t)iters->valuedouble : n - 1;
  snprintf(title, sizeof title, "cost%s%s (%zu iterations)", cJSON_IsString(solver) ? ", " : "",
           cJSON_IsString(solver) ? solver->valuestring : "", n_it);
  panel(it, cost, n, last_final, "cost", title, PLOT_BLUE);
  panel(it, viol, n, last_final, "max |constraint|", "max constraint violation", PLOT_RED);
  if (plot_end(&o, &err) != MOCAP_OK) {
    rc = app_fail(&err);
    goto done;
  }
  app_info("wrote %s (%zu history entries%s)\n", out, n, last_final ? ", the last the returned point" : "");
done:
  free(it);
  free(cost);
  free(viol);
  cJSON_Delete(root);
  free(text);
  return rc;
}
