/* cmd_allan.c: `mocap allan`, the Allan deviation of every gyroscope and
 * accelerometer axis of a static recording, the noise terms read off it
 * (libmocap allan module), a noise file for `mocap solve --noise`, and an
 * optional log-log figure (PLplot). */
#define _GNU_SOURCE
#include <getopt.h>
#include <math.h>
#include <plplot/plplot.h>
#include <stdlib.h>
#include <string.h>

#include "app.h"
#include "plot.h"

static void help(void) {
  printf(
      "usage: mocap allan --recording X_motion.tsv --body FILE --out DIR [options]\n\n"
      "Allan deviation of the gyroscopes and accelerometers of a recording made\n"
      "standing still, and the noise terms read off it per axis: white noise N\n"
      "(angle / velocity random walk, read at tau = 1 s), bias instability B\n"
      "(minimum / 0.664) and rate random walk K (read at tau = 3 s).\n\n"
      "  --recording FILE  Motion-BIDS recording (_motion.tsv), at least %g s long\n"
      "  --body FILE       body file or bundled model name (its sensors are analysed)\n"
      "  --out DIR         output folder (created)\n"
      "  --sensor NAME     analyse only this sensor\n"
      "  --plot FILE       log-log figure: .png, .svg or .pdf\n"
      "  --fit-min-samples K  shortest cluster time the fit uses, in samples (default %g)\n"
      "  -q, -v            quiet, verbose\n\n"
      "Writes DIR/allan.tsv (tau and the deviation of each <sensor>.gyr_x .. .acc_z),\n"
      "DIR/allan_fit.tsv (N, B, tau of B, K per sensor and axis) and DIR/noise.json\n"
      "(the mean white noise densities over sensors and axes, the other fields at\n"
      "their defaults; for `mocap solve --noise`). See docs/allan.md.\n",
      MOCAP_ALLAN_MIN_DURATION_S, MOCAP_ALLAN_FIT_MIN_SAMPLES);
}

static const char *const AXIS_COL[6] = {"gyr_x", "gyr_y", "gyr_z", "acc_x", "acc_y", "acc_z"};

static const double *curve(const mocap_allan_result *r, size_t s, int c) {
  return c < 3 ? MOCAP_ALLAN_GYR(r, s, c) : MOCAP_ALLAN_ACC(r, s, c - 3);
}
static const mocap_allan_fit *fit_of(const mocap_allan_result *r, size_t s, int c) {
  return c < 3 ? &r->gyr_fit[s * 3 + (size_t)c] : &r->acc_fit[s * 3 + (size_t)(c - 3)];
}

static int write_curves(const mocap_allan_result *r, const char *path, mocap_error *err) {
  size_t nc = 1 + r->n_sensors * 6;
  char **names = calloc(nc, sizeof *names);
  if (!names) return mocap_error_set(err, MOCAP_E_NOMEM, NULL, 0, "out of memory");
  int st = MOCAP_OK;
  names[0] = strdup("tau");
  for (size_t s = 0; s < r->n_sensors && names[0]; ++s)
    for (int c = 0; c < 6; ++c)
      if (asprintf(&names[1 + s * 6 + (size_t)c], "%s.%s", r->sensor_names[s], AXIS_COL[c]) < 0)
        names[1 + s * 6 + (size_t)c] = NULL;
  for (size_t i = 0; i < nc; ++i)
    if (!names[i]) st = mocap_error_set(err, MOCAP_E_NOMEM, NULL, 0, "out of memory");
  mocap_table *t = NULL;
  if (st == MOCAP_OK && mocap_table_create(r->n_tau, nc, (const char *const *)names, &t) != MOCAP_OK)
    st = mocap_error_set(err, MOCAP_E_NOMEM, NULL, 0, "out of memory");
  if (st == MOCAP_OK) {
    for (size_t k = 0; k < r->n_tau; ++k) {
      *mocap_table_at(t, k, 0) = r->tau[k];
      for (size_t s = 0; s < r->n_sensors; ++s)
        for (int c = 0; c < 6; ++c) *mocap_table_at(t, k, 1 + s * 6 + (size_t)c) = curve(r, s, c)[k];
    }
    st = mocap_table_write(t, path, 8, err);
  }
  mocap_table_destroy(&t);
  for (size_t i = 0; i < nc; ++i) free(names[i]);
  free(names);
  return st;
}

static int write_fits(const mocap_allan_result *r, const char *path, mocap_error *err) {
  app_file f;
  int st = app_file_open(&f, path, err);
  if (st) return st;
  fprintf(f.fp, "sensor\taxis\tunit\twhite_noise\tbias_instability\ttau_bias_s\trate_random_walk\n");
  for (size_t s = 0; s < r->n_sensors; ++s)
    for (int c = 0; c < 6; ++c) {
      const mocap_allan_fit *ft = fit_of(r, s, c);
      fprintf(f.fp, "%s\t%s\t%s\t%.6g\t%.6g\t%.6g\t%.6g\n", r->sensor_names[s], AXIS_COL[c],
              c < 3 ? "rad/s" : "m/s^2", ft->white, ft->bias_instability, ft->tau_bias, ft->rate_rw);
    }
  return app_file_commit(&f, err);
}

/* Two log-log panels (gyroscope, accelerometer): every axis of every sensor
 * as a thin line coloured by axis, and the -1/2 line of the mean white noise
 * density (dashed) with its value at tau = 1 s marked. */
static int draw(const mocap_allan_result *r, const char *path, mocap_error *err) {
  plot_out o;
  int st = plot_begin(&o, path, 1400, 650, 2, 1, err);
  if (st) return st;
  static const int axis_colour[3] = {PLOT_BLUE, PLOT_ORANGE, PLOT_GREEN};
  for (int panel = 0; panel < 2; ++panel) {
    double ylo = 0, yhi = 0, lo, hi;
    size_t cnt = 0;
    for (size_t s = 0; s < r->n_sensors; ++s)
      for (int a = 0; a < 3; ++a) {
        size_t got = plot_range(curve(r, s, panel * 3 + a), r->n_tau, 1, 1, &lo, &hi);
        if (got && (!cnt || lo < ylo)) ylo = lo;
        if (got && (!cnt || hi > yhi)) yhi = hi;
        cnt += got;
      }
    if (!cnt) {
      ylo = 1e-6;
      yhi = 1.0;
    }
    double density = panel == 0 ? r->gyro_density : r->acc_density;
    double x0 = log10(r->tau[0]), x1 = log10(r->tau[r->n_tau - 1]);
    /* A decade of room under the curves for the legend. */
    double y0 = floor(log10(ylo) - 0.1) - 1.0, y1 = ceil(log10(yhi) + 0.1);
    pladv(0);
    plschr(0.0, 0.8);
    plvpor(0.16, 0.96, 0.13, 0.90);
    plwind(x0, x1, y0, y1);
    plcol0(PLOT_GREY);
    plwidth(0.5);
    plbox("bcgnstl", 0.0, 0, "bcgnstvl", 0.0, 0);
    plcol0(PLOT_FG);
    plwidth(1.0);
    plbox("bcnstl", 0.0, 0, "bcnstvl", 0.0, 0);
    pllab("cluster time τ (s)", panel == 0 ? "Allan deviation (rad/s)" : "Allan deviation (m/s²)",
          panel == 0 ? "Gyroscopes" : "Accelerometers");
    plwidth(1.2);
    for (size_t s = 0; s < r->n_sensors; ++s)
      for (int a = 0; a < 3; ++a) {
        plcol0(axis_colour[a]);
        plot_line(r->tau, 1, curve(r, s, panel * 3 + a), 1, r->n_tau, 1, 1);
      }
    if (density > 0) {
      PLFLT lx[2] = {x0, x1}, ly[2] = {log10(density) - 0.5 * x0, log10(density) - 0.5 * x1};
      plcol0(PLOT_FG);
      plwidth(2.0);
      pllsty(PLOT_DASHED);
      plline(2, lx, ly);
      pllsty(PLOT_SOLID);
      if (x0 <= 0.0 && x1 >= 0.0) {
        PLFLT px[1] = {0.0}, py[1] = {log10(density)};
        plpoin(1, px, py, 4);
      }
    }
    char txt[160];
    snprintf(txt, sizeof txt, panel == 0 ? "N/√τ, N = %.3g rad/s/√Hz (%.3g °/s/√Hz)" : "N/√τ, N = %.3g m/s²/√Hz (%.3g µg/√Hz)",
             density, panel == 0 ? density * 180.0 / M_PI : density / MOCAP_G0 * 1e6);
    const char *texts[4] = {"x", "y", "z", txt};
    PLINT opts[4] = {PL_LEGEND_LINE, PL_LEGEND_LINE, PL_LEGEND_LINE, PL_LEGEND_LINE};
    PLINT tcol[4] = {PLOT_FG, PLOT_FG, PLOT_FG, PLOT_FG};
    PLINT lcol[4] = {PLOT_BLUE, PLOT_ORANGE, PLOT_GREEN, PLOT_FG};
    PLINT lsty[4] = {PLOT_SOLID, PLOT_SOLID, PLOT_SOLID, PLOT_DASHED};
    PLFLT lwid[4] = {1.5, 1.5, 1.5, 2.0};
    PLFLT lw, lh;
    pllegend(&lw, &lh, PL_LEGEND_BACKGROUND | PL_LEGEND_BOUNDING_BOX, PL_POSITION_BOTTOM | PL_POSITION_LEFT | PL_POSITION_INSIDE,
             0.02, 0.02, 0.05, PLOT_BG, PLOT_FG, PLOT_SOLID, 0, 0, 4, opts, 0.6, 0.7, 1.5, 0.0, tcol, texts, NULL,
             NULL, NULL, NULL, lcol, lsty, lwid, NULL, NULL, NULL, NULL);
  }
  return plot_end(&o, err);
}

int cmd_allan(int argc, char **argv) {
  static const struct option longopts[] = {{"recording", required_argument, 0, 'r'},
                                           {"body", required_argument, 0, 'b'},
                                           {"out", required_argument, 0, 'o'},
                                           {"sensor", required_argument, 0, 's'},
                                           {"plot", required_argument, 0, 'p'},
                                           {"fit-min-samples", required_argument, 0, 'f'},
                                           APP_COMMON_LONGOPTS,
                                           {0, 0, 0, 0}};
  const char *rec_arg = NULL, *body_arg = NULL, *out = NULL, *sensor = NULL, *plot = NULL;
  mocap_allan_options opt = mocap_allan_options_default();
  int c;
  optind = 1;
  opterr = 0;
  while ((c = getopt_long(argc, argv, ":hqv", longopts, NULL)) != -1) {
    switch (c) {
      case 'f':
        if (app_parse_double(optarg, &opt.fit_min_samples) || opt.fit_min_samples < 1)
          return app_usage("allan", "--fit-min-samples: expected a number of samples >= 1, got '%s'", optarg);
        break;
      case 'r': rec_arg = optarg; break;
      case 'b': body_arg = optarg; break;
      case 'o': out = optarg; break;
      case 's': sensor = optarg; break;
      case 'p': plot = optarg; break;
      APP_COMMON_CASES("allan", help)
    }
  }
  if (optind < argc) return app_usage("allan", "unexpected argument '%s'", argv[optind]);
  if (!rec_arg) return app_usage("allan", "--recording is required");
  if (!body_arg) return app_usage("allan", "--body is required");
  if (!out) return app_usage("allan", "--out is required");
  if (plot && !plot_device(plot))
    return app_usage("allan", "--plot: unknown figure type '%s' (use .png, .svg or .pdf)", plot);

  mocap_error err;
  mocap_error_clear(&err);
  mocap_body *body = app_load_body(body_arg);
  if (!body) return APP_EXIT_INPUT;
  mocap_recording *rec = NULL;
  mocap_allan_result *res = NULL;
  int rc = APP_EXIT_OK;
  if (sensor && mocap_body_find_sensor(body, sensor) < 0) {
    rc = app_failf("%s: --sensor: no sensor '%s' in the body", body->path ? body->path : body_arg, sensor);
    goto done;
  }
  if (mocap_recording_load(rec_arg, body, &rec, &err) != MOCAP_OK ||
      mocap_allan_recording(rec, sensor, &opt, &res, &err) != MOCAP_OK) {
    rc = app_fail(&err);
    goto done;
  }
  char path[4200];
  mocap_noise noise = mocap_noise_default();
  noise.gyro_density = res->gyro_density;
  noise.acc_density = res->acc_density;
  if (app_mkdir_p(out, &err) != MOCAP_OK || mocap_noise_validate(&noise, &err) != MOCAP_OK) {
    rc = app_fail(&err);
    goto done;
  }
  snprintf(path, sizeof path, "%s/allan.tsv", out);
  if (write_curves(res, path, &err) != MOCAP_OK) {
    rc = app_fail(&err);
    goto done;
  }
  snprintf(path, sizeof path, "%s/allan_fit.tsv", out);
  if (write_fits(res, path, &err) != MOCAP_OK) {
    rc = app_fail(&err);
    goto done;
  }
  snprintf(path, sizeof path, "%s/noise.json", out);
  if (mocap_noise_save(&noise, path, &err) != MOCAP_OK) {
    rc = app_fail(&err);
    goto done;
  }
  if (plot && draw(res, plot, &err) != MOCAP_OK) {
    rc = app_fail(&err);
    goto done;
  }
  app_info("allan: %zu sensor(s), %.1f s at %g Hz, tau %.3g .. %.3g s (%zu points)\n", res->n_sensors,
           (double)res->n_samples / res->rate_hz, res->rate_hz, res->tau[0], res->tau[res->n_tau - 1], res->n_tau);
  app_info("gyroscope white noise     %.4g rad/s/sqrt(Hz) (%.4g deg/s/sqrt(Hz)), mean over sensors and axes\n",
           res->gyro_density, res->gyro_density * 180.0 / M_PI);
  app_info("accelerometer white noise %.4g m/s^2/sqrt(Hz) (%.4g ug/sqrt(Hz))\n", res->acc_density,
           res->acc_density / MOCAP_G0 * 1e6);
  if (app_verbosity >= 2)
    for (size_t s = 0; s < res->n_sensors; ++s)
      for (int k = 0; k < 6; ++k) {
        const mocap_allan_fit *ft = fit_of(res, s, k);
        app_info("  %-20s %s  N %.4g  B %.4g (tau %.3g s)  K %.4g\n", res->sensor_names[s], AXIS_COL[k], ft->white,
                 ft->bias_instability, ft->tau_bias, ft->rate_rw);
      }
  app_info("wrote %s/allan.tsv, allan_fit.tsv, noise.json%s%s\n", out, plot ? ", " : "", plot ? plot : "");
done:
  mocap_allan_destroy(&res);
  mocap_recording_destroy(&rec);
  mocap_body_destroy(&body);
  return rc;
}
