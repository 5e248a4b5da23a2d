/* plot_stick.c: `mocap plot stick`, the paper's Fig. 4: stick figures of the
 * body at a few instants, seen from the side. The segment orientations
 * q^{LB} and the root position come from a pose table (`mocap solve`'s
 * segments.tsv or the simulator's truth_segments.tsv); the joint centres
 * from forward kinematics with the body's joint offsets, so the figure is
 * connected even if the table's positions are not exactly. A segment is
 * drawn from its proximal joint centre to each distal one; a segment with no
 * distal joint (a foot) is drawn to its sensors, the only points on it the
 * body file knows.
 *
 * View: the sagittal plane of the walk. The horizontal axis is the walking
 * direction (the principal direction of the root's horizontal path, pointing
 * from its start to its end), the vertical axis is up (L's z), both in metres;
 * the snapshots are drawn where they are along the walk. Right-side segments
 * (names starting "r_") are red, left ones ("l_") blue, the others black. */
#define _GNU_SOURCE
#include <getopt.h>
#include <math.h>
#include <plplot/plplot.h>
#include <stdlib.h>
#include <string.h>

#include "app.h"
#include "plot.h"

#define CMD "plot stick"
/* Default number of snapshots when neither --times nor --every is given. */
#define STICK_DEFAULT_SNAPSHOTS 8
/* Below this horizontal extent (m) of the root's path the walking direction
 * is the root's initial heading instead. */
#define STICK_MIN_PATH_M 0.05

static const char *const POSE[7] = {"px", "py", "pz", "qw", "qx", "qy", "qz"};

static void help(void) {
  printf(
      "usage: mocap plot stick --body FILE --segments segments.tsv --out FILE [options]\n\n"
      "Stick figures of the body seen from the side (walking direction against\n"
      "height, m), at a few instants spread along the walk.\n\n"
      "  --body FILE       body file or bundled model name (joint offsets)\n"
      "  --segments FILE   pose table: time, <segment>.px py pz qw qx qy qz\n"
      "  --times T1,T2,..  instants to draw, s (nearest rows)\n"
      "  --every S         one snapshot every S seconds\n"
      "  --spacing M       draw the poses only: snapshot i at i*M m along the walk,\n"
      "                    lowest point on the ground (for drifting positions);\n"
      "                    snapshots then spread evenly in time\n"
      "                    (default: %d snapshots evenly spread along the walk)\n"
      "  --out FILE        .png, .svg or .pdf\n",
      STICK_DEFAULT_SNAPSHOTS);
}

static int side_colour(const char *name) {
  if (!strncmp(name, "r_", 2)) return PLOT_RED;
  if (!strncmp(name, "l_", 2)) return PLOT_BLUE;
  return PLOT_FG;
}

/* The root's position in row k along the horizontal direction dir. */
static double along(const mocap_table *t, size_t k, const int *root_cols, const double dir[2]) {
  const double *row = t->data + k * t->n_cols;
  return dir[0] * row[root_cols[0]] + dir[1] * row[root_cols[1]];
}

/* Nearest row to time t in a table whose time column is increasing. */
static size_t nearest_row(const mocap_table *t, int ti, double time) {
  size_t best = 0;
  double bd = INFINITY;
  for (size_t k = 0; k < t->n_rows; ++k) {
    double d = fabs(t->data[k * t->n_cols + (size_t)ti] - time);
    if (d < bd) bd = d, best = k;
  }
  return best;
}

int plot_stick_main(int argc, char **argv) {
  static const struct option longopts[] = {{"body", required_argument, 0, 'b'},
                                           {"segments", required_argument, 0, 's'},
                                           {"times", required_argument, 0, 't'},
                                           {"every", required_argument, 0, 'e'},
                                           {"spacing", required_argument, 0, 'S'},
                                           {"out", required_argument, 0, 'o'},
                                           APP_COMMON_LONGOPTS,
                                           {0, 0, 0, 0}};
  const char *body_arg = NULL, *seg_arg = NULL, *times_arg = NULL, *out = NULL;
  double every = 0.0, spacing = 0.0;
  int c;
  optind = 1;
  opterr = 0;
  while ((c = getopt_long(argc, argv, ":hqv", longopts, NULL)) != -1) {
    switch (c) {
      case 'b': body_arg = optarg; break;
      case 's': seg_arg = optarg; break;
      case 't': times_arg = optarg; break;
      case 'o': out = optarg; break;
      case 'S':
        if (app_parse_positive(CMD, "--spacing", "metres", optarg, &spacing)) return APP_EXIT_USAGE;
        break;
      case 'e':
        if (app_parse_positive(CMD, "--every", "seconds", optarg, &every)) return APP_EXIT_USAGE;
        break;
      APP_COMMON_CASES(CMD, help)
    }
  }
  if (optind < argc) return app_usage(CMD, "unexpected argument '%s'", argv[optind]);
  if (!body_arg) return app_usage(CMD, "--body is required");
  if (!seg_arg) return app_usage(CMD, "--segments is required");
  if (!out) return app_usage(CMD, "--out is required");
  if (times_arg && every > 0) return app_usage(CMD, "--times and --every exclude each other");
  if (!plot_device(out)) return app_usage(CMD, "--out: unknown figure type '%s' (use .png, .svg or .pdf)", out);

  mocap_error err;
  mocap_error_clear(&err);
  int rc = APP_EXIT_OK;
  mocap_table *t = NULL;
  char **tlist = NULL;
  int nt = 0;
  size_t *rows = NULL, nsnap = 0;
  int *cols = NULL;
  double *q = NULL, *p = NULL, *xs = NULL, *zs = NULL;
  mocap_body *body = app_load_body(body_arg);
  if (!body) return APP_EXIT_INPUT;
  size_t ns = body->n_segments;
  if (mocap_table_read(seg_arg, &t, &err) != MOCAP_OK) {
    rc = app_fail(&err);
    goto done;
  }
  int ti = mocap_table_find(t, "time");
  if (ti < 0) {
    rc = app_failf("%s: missing column 'time'", seg_arg);
    goto done;
  }
  if (t->n_rows < 1) {
    rc = app_failf("%s: no rows", seg_arg);
    goto done;
  }
  cols = malloc(ns * 7 * sizeof *cols);
  q = malloc(ns * 4 * sizeof *q);
  p = malloc(ns * 3 * sizeof *p);
  if (!cols || !q || !p) {
    rc = app_failf("out of memory");
    goto done;
  }
  for (size_t s = 0; s < ns; ++s)
    for (int k = 0; k < 7; ++k) {
      char name[512];
      snprintf(name, sizeof name, "%s.%s", body->segments[s].name, POSE[k]);
      cols[s * 7 + (size_t)k] = mocap_table_find(t, name);
      /* Only the root's position is used; every orientation is. */
      if (cols[s * 7 + (size_t)k] < 0 && (k >= 3 || (int)s == body->root)) {
        rc = app_failf("%s: missing column '%s' (segment of %s)", seg_arg, name, body->path ? body->path : body_arg);
        goto done;
      }
    }
  const double *T = t->data + ti;
  size_t stride = t->n_cols;
  double t0 = T[0], t1 = T[(t->n_rows - 1) * stride];

  /* Walking direction: principal axis of the root's horizontal path. */
  int ri = body->root;
  const int *rc0 = cols + (size_t)ri * 7;
  double mx = 0, my = 0;
  for (size_t k = 0; k < t->n_rows; ++k) mx += t->data[k * stride + (size_t)rc0[0]], my += t->data[k * stride + (size_t)rc0[1]];
  mx /= (double)t->n_rows;
  my /= (double)t->n_rows;
  double sxx = 0, sxy = 0, syy = 0;
  for (size_t k = 0; k < t->n_rows; ++k) {
    double dx = t->data[k * stride + (size_t)rc0[0]] - mx, dy = t->data[k * stride + (size_t)rc0[1]] - my;
    sxx += dx * dx, sxy += dx * dy, syy += dy * dy;
  }
  double ang = 0.5 * atan2(2.0 * sxy, sxx - syy), dir[2] = {cos(ang), sin(ang)};
  double ex = t->data[(t->n_rows - 1) * stride + (size_t)rc0[0]] - t->data[(size_t)rc0[0]];
  double ey = t->data[(t->n_rows - 1) * stride + (size_t)rc0[1]] - t->data[(size_t)rc0[1]];
  int walking = sqrt((sxx + syy) / (double)t->n_rows) >= STICK_MIN_PATH_M;
  if (!walking) {
    /* Standing still: the root's forward (x) axis at the start. */
    double qr[4] = {t->data[(size_t)rc0[3]], t->data[(size_t)rc0[4]], t->data[(size_t)rc0[5]], t->data[(size_t)rc0[6]]};
    double fx[3] = {1, 0, 0}, fw[3];
    mocap_quat_normalize(qr);
    mocap_quat_rotate(qr, fx, fw);
    double n = hypot(fw[0], fw[1]);
    if (n > 1e-9) dir[0] = fw[0] / n, dir[1] = fw[1] / n;
  } else if (dir[0] * ex + dir[1] * ey < 0) {
    dir[0] = -dir[0], dir[1] = -dir[1];
  }

  /* The instants. */
  if (times_arg) {
    nt = plot_split_list(times_arg, &tlist);
    if (nt < 0) {
      rc = app_usage(CMD, "--times: expected a comma-separated list of seconds, got '%s'", times_arg);
      goto done;
    }
    rows = malloc((size_t)nt * sizeof *rows);
    if (!rows) {
      rc = app_failf("out of memory");
      goto done;
    }
    for (int i = 0; i < nt; ++i) {
      double v;
      if (app_parse_double(tlist[i], &v)) {
        rc = app_usage(CMD, "--times: '%s' is not a number", tlist[i]);
        goto done;
      }
      if (v < t0 - 1e-9 || v > t1 + 1e-9) {
        rc = app_failf("%s: --times: %g s is outside the table (%g .. %g s)", seg_arg, v, t0, t1);
        goto done;
      }
      rows[nsnap++] = nearest_row(t, ti, v);
    }
  } else if (every <= 0 && walking && spacing <= 0) {
    /* By default the snapshots are spread evenly along the walk: at equal
     * steps of the root's position along the walking direction (a
     * standing phase then gives one snapshot, not several on top of each
     * other). */
    rows = malloc(STICK_DEFAULT_SNAPSHOTS * sizeof *rows);
    if (!rows) {
      rc = app_failf("out of memory");
      goto done;
    }
    double a0 = INFINITY, a1 = -INFINITY;
    for (size_t k = 0; k < t->n_rows; ++k) {
      double a = along(t, k, rc0, dir);
      if (a < a0) a0 = a;
      if (a > a1) a1 = a;
    }
    for (int i = 0; i < STICK_DEFAULT_SNAPSHOTS; ++i) {
      double target = a0 + (a1 - a0) * i / (STICK_DEFAULT_SNAPSHOTS - 1), bd = INFINITY;
      size_t best = 0;
      for (size_t k = 0; k < t->n_rows; ++k) {
        double d = fabs(along(t, k, rc0, dir) - target);
        if (d < bd) bd = d, best = k;
      }
      rows[nsnap++] = best;
    }
  } else {
    double step = every > 0 ? every : (t1 - t0) / (STICK_DEFAULT_SNAPSHOTS - 1);
    size_t n = step > 0 ? (size_t)floor((t1 - t0) / step + 1e-9) + 1 : 1;
    if (n > 1000) {
      rc = app_usage(CMD, "--every: %g s gives %zu snapshots (at most 1000)", every, n);
      goto done;
    }
    rows = malloc(n * sizeof *rows);
    if (!rows) {
      rc = app_failf("out of memory");
      goto done;
    }
    for (size_t i = 0; i < n; ++i) rows[nsnap++] = nearest_row(t, ti, t0 + (double)i * step);
  }

  /* Project every point to draw: per snapshot, per segment, a proximal point
   * and up to (joints + sensors) distal points. */
  size_t per = 1 + body->n_joints + body->n_sensors;
  xs = malloc(nsnap * ns * per * sizeof *xs);
  zs = malloc(nsnap * ns * per * sizeof *zs);
  int *ndist = calloc(ns, sizeof *ndist);
  if (!xs || !zs || !ndist) {
    free(ndist);
    rc = app_failf("out of memory");
    goto done;
  }
  double xlo = INFINITY, xhi = -INFINITY, zlo = INFINITY, zhi = -INFINITY;
  for (size_t i = 0; i < nsnap; ++i) {
    const double *row = t->data + rows[i] * stride;
    for (size_t s = 0; s < ns; ++s) {
      for (int k = 0; k < 4; ++k) q[4 * s + (size_t)k] = row[cols[s * 7 + 3 + (size_t)k]];
      mocap_quat_normalize(q + 4 * s);
    }
    double root[3] = {row[rc0[0]], row[rc0[1]], row[rc0[2]]};
    mocap_body_forward_kinematics(body, q, root, p);
    for (size_t s = 0; s < ns; ++s) {
      double pts[64][3];
      int np = 0;
      int pj = body->segments[s].parent_joint;
      double v[3];
      if (pj >= 0) {
        mocap_quat_rotate(q + 4 * s, body->joints[pj].child_offset, v);
      } else {
        v[0] = v[1] = v[2] = 0.0;
      }
      for (int k = 0; k < 3; ++k) pts[np][k] = p[3 * s + (size_t)k] + v[k];
      ++np;
      for (size_t j = 0; j < body->n_joints && np < 64; ++j)
        if (body->joints[j].parent == (int)s) {
          mocap_quat_rotate(q + 4 * s, body->joints[j].parent_offset, v);
          for (int k = 0; k < 3; ++k) pts[np][k] = p[3 * s + (size_t)k] + v[k];
          ++np;
        }
      if (np == 1)
        for (size_t m = 0; m < body->n_sensors && np < 64; ++m)
          if (body->sensors[m].segment == (int)s) {
            mocap_quat_rotate(q + 4 * s, body->sensors[m].offset, v);
            for (int k = 0; k < 3; ++k) pts[np][k] = p[3 * s + (size_t)k] + v[k];
            ++np;
          }
      ndist[s] = np - 1;
      for (int k = 0; k < np; ++k) {
        size_t idx = (i * ns + s) * per + (size_t)k;
        xs[idx] = dir[0] * pts[k][0] + dir[1] * pts[k][1];
        zs[idx] = pts[k][2];
      }
    }
    /* --spacing: the poses only, root i at i * spacing along the walk and
     * the snapshot's lowest point on z = 0, whatever the estimated
     * positions (which drift on real data: docs/plots.md). */
    double dx = 0.0, dz = 0.0;
    if (spacing > 0) {
      double zmin = INFINITY;
      for (size_t s = 0; s < ns; ++s)
        for (int k = 0; k <= ndist[s]; ++k) {
          double z = zs[(i * ns + s) * per + (size_t)k];
          if (z < zmin) zmin = z;
        }
      dx = (double)i * spacing - (dir[0] * root[0] + dir[1] * root[1]);
      dz = -zmin;
    }
    for (size_t s = 0; s < ns; ++s)
      for (int k = 0; k <= ndist[s]; ++k) {
        size_t idx = (i * ns + s) * per + (size_t)k;
        xs[idx] += dx;
        zs[idx] += dz;
        if (xs[idx] < xlo) xlo = xs[idx];
        if (xs[idx] > xhi) xhi = xs[idx];
        if (zs[idx] < zlo) zlo = zs[idx];
        if (zs[idx] > zhi) zhi = zs[idx];
      }
  }
  if (!isfinite(xlo) || !isfinite(zlo)) {
    free(ndist);
    rc = app_failf("%s: the poses are not finite", seg_arg);
    goto done;
  }
  /* Margins (m): room for the labels under the figures and the legend over them. */
  double mxg = 0.25, mtop = 0.3, xr = xhi - xlo + 2 * mxg, zr = zhi - zlo + mxg + 0.15 + mtop;
  int width = 1600, height = (int)(width * 0.9 * zr / xr) + 140;
  if (height < 360) height = 360;
  if (height > 1400) height = 1400;
  plot_out o;
  if (plot_begin(&o, out, width, height, 1, 1, &err) != MOCAP_OK) {
    free(ndist);
    rc = app_fail(&err);
    goto done;
  }
  pladv(0);
  /* Equal scales: a metre is as long across as up. */
  plvpas(0.07, 0.97, 0.14, 0.90, zr / xr);
  plwind(xlo - mxg, xhi + mxg, zlo - mxg - 0.15, zhi + mtop);
  plcol0(PLOT_GREY);
  plwidth(0.5);
  plbox("g", 0.0, 0, "g", 0.0, 0);
  plcol0(PLOT_FG);
  plwidth(1.0);
  plbox("bcnst", 0.0, 0, "bcnstv", 0.0, 0);
  char title[600];
  snprintf(title, sizeof title, "%s: %zu snapshots, seen from the side", body->name, nsnap);
  pllab("along the walking direction (m)", "up, z in L (m)", title);
  /* Left side first, so the right side is drawn over it. */
  static const int order[3] = {PLOT_BLUE, PLOT_FG, PLOT_RED};
  double last_cx = 0.0;
  int label_row = 0;
  for (size_t i = 0; i < nsnap; ++i) {
    for (int pass = 0; pass < 3; ++pass)
      for (size_t s = 0; s < ns; ++s) {
        int col = side_colour(body->segments[s].name);
        if (col != order[pass]) continue;
        plcol0(col);
        plwidth(2.5);
        for (int k = 1; k <= ndist[s]; ++k) {
          size_t a = (i * ns + s) * per, b = a + (size_t)k;
          PLFLT lx[2] = {xs[a], xs[b]}, lz[2] = {zs[a], zs[b]};
          plline(2, lx, lz);
          plpoin(1, lx, lz, 17);
        }
      }
    /* The instant under the figure. */
    double cx = 0;
    for (size_t s = 0; s < ns; ++s) cx += xs[(i * ns + s) * per];
    cx /= (double)ns;
    char lbl[64];
    snprintf(lbl, sizeof lbl, "%.2f s", t->data[rows[i] * stride + (size_t)ti]);
    plcol0(PLOT_FG);
    plschr(0.0, 0.8);
    /* Labels of snapshots closer than a label's width step down a line. */
    if (i > 0 && fabs(cx - last_cx) < 0.045 * xr) ++label_row;
    else label_row = 0;
    last_cx = cx;
    plptex(cx, zlo - 0.07 - 0.07 * (label_row % 2), 1.0, 0.0, 0.5, lbl);
    plschr(0.0, 1.0);
  }
  free(ndist);
  {
    const char *texts[2] = {"right", "left"};
    PLINT opts[2] = {PL_LEGEND_LINE, PL_LEGEND_LINE};
    PLINT tcol[2] = {PLOT_FG, PLOT_FG}, lcol[2] = {PLOT_RED, PLOT_BLUE}, lsty[2] = {PLOT_SOLID, PLOT_SOLID};
    PLFLT lwid[2] = {2.5, 2.5}, lw, lh;
    pllegend(&lw, &lh, PL_LEGEND_BACKGROUND, PL_POSITION_TOP | PL_POSITION_RIGHT | PL_POSITION_INSIDE,
             0.01, 0.01, 0.03, PLOT_BG, PLOT_FG, PLOT_SOLID, 1, 2, 2, opts, 0.6, 0.7, 1.5, 0.0, tcol, texts, NULL, NULL,
             NULL, NULL, lcol, lsty, lwid, NULL, NULL, NULL, NULL);
  }
  if (plot_end(&o, &err) != MOCAP_OK) {
    rc = app_fail(&err);
    goto done;
  }
  app_info("wrote %s (%zu snapshots)\n", out, nsnap);
done:
  plot_free_list(tlist, nt);
  free(rows);
  free(cols);
  free(q);
  free(p);
  free(xs);
  free(zs);
  mocap_table_destroy(&t);
  mocap_body_destroy(&body);
  return rc;
}
