/* plot_angles.c: `mocap plot angles`, the paper's Fig. 5: one panel per
 * joint with its flexion, abduction and rotation (degrees) against time (s),
 * and a reference (e.g. the simulator's truth or an optical system) drawn
 * over them dashed in black, and with --std each angle's +-2 sigma band
 * (mocap solve --uncertainty's joint_angles_std.tsv) shaded. Tables: `time` then <joint>.flexion /
 * .abduction / .rotation (docs/formats.md). */
#define _GNU_SOURCE
#include <getopt.h>
#include <math.h>
#include <plplot/plplot.h>
#include <stdlib.h>
#include <string.h>

#include "app.h"
#include "plot.h"

#define CMD "plot angles"

static const char *const ANGLE[3] = {"flexion", "abduction", "rotation"};
static const int ANGLE_COLOUR[3] = {PLOT_BLUE, PLOT_ORANGE, PLOT_GREEN};

static void help(void) {
  printf(
      "usage: mocap plot angles --angles joint_angles.tsv --out FILE [options]\n\n"
      "Joint angles against time, one panel per joint: flexion, abduction and\n"
      "rotation (deg), the reference dashed in black over them.\n\n"
      "  --angles FILE     joint-angle table (mocap solve's joint_angles.tsv)\n"
      "  --reference FILE  a second joint-angle table drawn over it (truth, optical)\n"
      "  --std FILE        standard deviations (mocap solve --uncertainty's joint_angles_std.tsv,\n"
      "                    the rows of --angles): each angle's +-2 sigma band shaded\n"
      "  --joints A,B,..   joints to draw, in this order (default: all in --angles)\n"
      "  --out FILE        .png, .svg or .pdf\n");
}

/* Column indices of the three angles of `joint`; fills err naming the file
 * and the missing column. */
static int find_joint(const mocap_table *t, const char *file, const char *joint, int col[3], mocap_error *err) {
  char name[512];
  int any = 0;
  for (int a = 0; a < 3; ++a) {
    snprintf(name, sizeof name, "%s.%s", joint, ANGLE[a]);
    col[a] = mocap_table_find(t, name);
    any |= col[a] >= 0;
  }
  if (!any) return mocap_error_set(err, MOCAP_E_INVALID, file, 0, "joint '%s' is not in the table (no column '%s.flexion')", joint, joint);
  for (int a = 0; a < 3; ++a)
    if (col[a] < 0) return mocap_error_set(err, MOCAP_E_PARSE, file, 0, "missing column '%s.%s'", joint, ANGLE[a]);
  return MOCAP_OK;
}

/* The joints of a table: every <joint>.flexion column, in order. */
static int table_joints(const mocap_table *t, char ***out) {
  int n = 0;
  char **v = calloc(t->n_cols + 1, sizeof *v);
  if (!v) return -1;
  for (size_t c = 0; c < t->n_cols; ++c) {
    const char *dot = strrchr(t->names[c], '.');
    if (dot && !strcmp(dot + 1, "flexion") && dot > t->names[c])
      v[n++] = strndup(t->names[c], (size_t)(dot - t->names[c]));
  }
  *out = v;
  return n;
}

int plot_angles_main(int argc, char **argv) {
  static const struct option longopts[] = {{"angles", required_argument, 0, 'a'},
                                           {"reference", required_argument, 0, 'r'},
                                           {"std", required_argument, 0, 's'},
                                           {"joints", required_argument, 0, 'j'},
                                           {"out", required_argument, 0, 'o'},
                                           APP_COMMON_LONGOPTS,
                                           {0, 0, 0, 0}};
  const char *angles = NULL, *reference = NULL, *joints_arg = NULL, *out = NULL, *std_path = NULL;
  int c;
  optind = 1;
  opterr = 0;
  while ((c = getopt_long(argc, argv, ":hqv", longopts, NULL)) != -1) {
    switch (c) {
      case 'a': angles = optarg; break;
      case 'r': reference = optarg; break;
      case 's': std_path = optarg; break;
      case 'j': joints_arg = optarg; break;
      case 'o': out = optarg; break;
      APP_COMMON_CASES(CMD, help)
    }
  }
  if (optind < argc) return app_usage(CMD, "unexpected argument '%s'", argv[optind]);
  if (!angles) return app_usage(CMD, "--angles is required");
  if (!out) return app_usage(CMD, "--out is required");
  if (!plot_device(out)) return app_usage(CMD, "--out: unknown figure type '%s' (use .png, .svg or .pdf)", out);

  mocap_error err;
  mocap_error_clear(&err);
  mocap_table *est = NULL, *ref = NULL, *sd = NULL;
  char **joints = NULL;
  int nj = 0, rc = APP_EXIT_OK;
  int *cols = NULL, *rcols = NULL, *scols = NULL;
  PLFLT *bx = NULL, *by = NULL;
  if (mocap_table_read(angles, &est, &err) != MOCAP_OK || (reference && mocap_table_read(reference, &ref, &err) != MOCAP_OK) ||
      (std_path && mocap_table_read(std_path, &sd, &err) != MOCAP_OK)) {
    rc = app_fail(&err);
    goto done;
  }
  if (mocap_table_find(est, "time") < 0 || (ref && mocap_table_find(ref, "time") < 0)) {
    rc = app_failf("%s: missing column 'time'", mocap_table_find(est, "time") < 0 ? angles : reference);
    goto done;
  }
  if (joints_arg) {
    nj = plot_split_list(joints_arg, &joints);
    if (nj < 0) {
      rc = app_usage(CMD, "--joints: expected a comma-separated list of joint names, got '%s'", joints_arg);
      goto done;
    }
  } else {
    nj = table_joints(est, &joints);
    if (nj <= 0) {
      rc = app_failf("%s: no joint-angle columns (<joint>.flexion)", angles);
      goto done;
    }
  }
  if (sd && sd->n_rows != est->n_rows) {
    rc = app_failf("%s: %zu rows, but %s has %zu (--std must be the same solve's)", std_path, sd->n_rows, angles,
                   est->n_rows);
    goto done;
  }
  cols = calloc((size_t)nj * 3, sizeof *cols);
  rcols = calloc((size_t)nj * 3, sizeof *rcols);
  scols = calloc((size_t)nj * 3, sizeof *scols);
  bx = calloc(2 * est->n_rows + 1, sizeof *bx);
  by = calloc(2 * est->n_rows + 1, sizeof *by);
  if (!cols || !rcols || !scols || !bx || !by) {
    rc = app_failf("out of memory");
    goto done;
  }
  for (int j = 0; j < nj; ++j) {
    if (find_joint(est, angles, joints[j], cols + 3 * j, &err) != MOCAP_OK ||
        (ref && find_joint(ref, reference, joints[j], rcols + 3 * j, &err) != MOCAP_OK) ||
        (sd && find_joint(sd, std_path, joints[j], scols + 3 * j, &err) != MOCAP_OK)) {
      rc = app_fail(&err);
      goto done;
    }
  }
  if (est->n_rows < 2) {
    rc = app_failf("%s: fewer than 2 rows, nothing to draw", angles);
    goto done;
  }

  int ncol = nj > 3 ? 2 : 1, nrow = (nj + ncol - 1) / ncol;
  plot_out o;
  if (plot_begin(&o, out, ncol == 2 ? 1600 : 1100, 60 + 300 * nrow, ncol, nrow, &err) != MOCAP_OK) {
    rc = app_fail(&err);
    goto done;
  }
  int ti = mocap_table_find(est, "time"), rti = ref ? mocap_table_find(ref, "time") : -1;
  for (int j = 0; j < nj; ++j) {
    double tlo = est->data[ti], thi = est->data[(est->n_rows - 1) * est->n_cols + (size_t)ti];
    double ylo = 0, yhi = 0, lo, hi;
    size_t cnt = 0;
    for (int pass = 0; pass < (ref ? 2 : 1); ++pass) {
      const mocap_table *t = pass ? ref : est;
      for (int a = 0; a < 3; ++a) {
        int col = (pass ? rcols : cols)[3 * j + a];
        size_t got = plot_range(t->data + col, t->n_rows, t->n_cols, 0, &lo, &hi);
        if (got && (!cnt || lo < ylo)) ylo = lo;
        if (got && (!cnt || hi > yhi)) yhi = hi;
        cnt += got;
      }
    }
    for (int a = 0; sd && a < 3; ++a) /* the bands inside the panel */
      for (size_t r = 0; r < est->n_rows; ++r) {
        const double v = est->data[r * est->n_cols + (size_t)cols[3 * j + a]], w = sd->data[r * sd->n_cols + (size_t)scols[3 * j + a]];
        if (!isfinite(v) || !isfinite(w) || !cnt) continue;
        if (v - 2.0 * w < ylo) ylo = v - 2.0 * w;
        if (v + 2.0 * w > yhi) yhi = v + 2.0 * w;
      }
    if (!cnt) ylo = -1, yhi = 1;
    double pad = 0.06 * (yhi - ylo);
    if (pad < 1.0) pad = 1.0;
    pladv(0);
    plschr(0.0, ncol == 2 ? 1.0 : 1.2);
    plvpor(ncol == 2 ? 0.11 : 0.08, 0.80, 0.20, 0.86);
    plwind(tlo, thi, ylo - pad, yhi + pad);
    plcol0(PLOT_GREY);
    plwidth(0.5);
    plbox("g", 0.0, 0, "g", 0.0, 0);
    plcol0(PLOT_FG);
    plwidth(1.0);
    plbox("bcnst", 0.0, 0, "bcnstv", 0.0, 0);
    pllab("time (s)", "angle (deg)", joints[j]);
    for (int a = 0; sd && a < 3; ++a) {
      /* angle +- 2 sigma, forward along the upper edge and back along the
       * lower, in the angle's colour at a quarter opacity */
      PLINT n = 0, cr, cg, cb;
      PLFLT alpha;
      for (size_t r = 0; r < est->n_rows; ++r) {
        const double v = est->data[r * est->n_cols + (size_t)cols[3 * j + a]], w = sd->data[r * sd->n_cols + (size_t)scols[3 * j + a]];
        if (isfinite(v) && isfinite(w)) bx[n] = est->data[r * est->n_cols + (size_t)ti], by[n++] = v + 2.0 * w;
      }
      for (size_t r = est->n_rows; r-- > 0;) {
        const double v = est->data[r * est->n_cols + (size_t)cols[3 * j + a]], w = sd->data[r * sd->n_cols + (size_t)scols[3 * j + a]];
        if (isfinite(v) && isfinite(w)) bx[n] = est->data[r * est->n_cols + (size_t)ti], by[n++] = v - 2.0 * w;
      }
      if (n < 4) continue;
      plgcol0a(ANGLE_COLOUR[a], &cr, &cg, &cb, &alpha);
      plscol0a(ANGLE_COLOUR[a], cr, cg, cb, 0.25);
      plcol0(ANGLE_COLOUR[a]);
      plfill(n, bx, by);
      plscol0a(ANGLE_COLOUR[a], cr, cg, cb, alpha);
    }
    plwidth(2.2);
    for (int a = 0; a < 3; ++a) {
      plcol0(ANGLE_COLOUR[a]);
      plot_line(est->data + ti, est->n_cols, est->data + cols[3 * j + a], est->n_cols, est->n_rows, 0, 0);
    }
    if (ref) {
      plwidth(1.2);
      plcol0(PLOT_FG);
      pllsty(PLOT_DASHED);
      for (int a = 0; a < 3; ++a)
        plot_line(ref->data + rti, ref->n_cols, ref->data + rcols[3 * j + a], ref->n_cols, ref->n_rows, 0, 0);
      pllsty(PLOT_SOLID);
    }
    const char *texts[4] = {ANGLE[0], ANGLE[1], ANGLE[2], "reference"};
    PLINT opts[4] = {PL_LEGEND_LINE, PL_LEGEND_LINE, PL_LEGEND_LINE, PL_LEGEND_LINE};
    PLINT tcol[4] = {PLOT_FG, PLOT_FG, PLOT_FG, PLOT_FG};
    PLINT lcol[4] = {ANGLE_COLOUR[0], ANGLE_COLOUR[1], ANGLE_COLOUR[2], PLOT_FG};
    PLINT lsty[4] = {PLOT_SOLID, PLOT_SOLID, PLOT_SOLID, PLOT_DASHED};
    PLFLT lwid[4] = {2.0, 2.0, 2.0, 1.5};
    PLFLT lw, lh;
    pllegend(&lw, &lh, 0, PL_POSITION_RIGHT | PL_POSITION_OUTSIDE, 0.01, 0.0, 0.035, PLOT_BG,
             PLOT_FG, PLOT_SOLID, 0, 0, ref ? 4 : 3, opts, 0.5, ncol == 2 ? 0.7 : 0.85, 1.6, 0.0, tcol, texts, NULL, NULL, NULL,
             NULL, lcol, lsty, lwid, NULL, NULL, NULL, NULL);
  }
  if (plot_end(&o, &err) != MOCAP_OK) {
    rc = app_fail(&err);
    goto done;
  }
  app_info("wrote %s (%d joint%s%s%s)\n", out, nj, nj == 1 ? "" : "s", ref ? ", with reference" : "",
           sd ? ", +-2 sigma bands" : "");
done:
  free(cols);
  free(rcols);
  free(scols);
  free(bx);
  free(by);
  mocap_table_destroy(&sd);
  plot_free_list(joints, nj);
  mocap_table_destroy(&est);
  mocap_table_destroy(&ref);
  return rc;
}
