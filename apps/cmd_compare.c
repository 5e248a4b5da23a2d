/* cmd_compare.c: `mocap compare`, the same MAP problem solved by several
 * solvers (gn, ceres-al, ceres-penalty; each from a fresh estimator, hence
 * the same initial point), in one table: final cost, constraint violation,
 * iterations, wall time, the largest joint-angle difference of each solver
 * from the first, and with --truth the joint-angle RMSE against a
 * simulation's truth. Each solve is the job `mocap solve` runs
 * (solve_job.h), so with --out every solver leaves the outputs of a solve
 * in DIR/<solver>/. */
#define _GNU_SOURCE
#include <getopt.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "app.h"
#include "solve_job.h"
#include "solver_options.h"

#define COMPARE_MAX_SOLVERS 3

static void help(void) {
  printf(
      "usage: mocap compare --body FILE --recording X_motion.tsv [--solvers LIST] [--truth DIR] [--out DIR]\n"
      "                     [options]\n\n"
      "Solves the recording's problem with each solver and prints one table.\n\n"
      "  --body FILE          body file or bundled model name\n"
      "  --recording FILE     Motion-BIDS recording (_motion.tsv)\n"
      "  --solvers LIST       comma-separated, from gn, ceres-al, ceres-penalty (default all three,\n"
      "                       in that order); the differences are taken from the first\n"
      "  --truth DIR          a `mocap simulate` folder (or its truth_joint_angles.tsv): adds each\n"
      "                       solver's joint-angle RMSE against the truth\n"
      "  --noise FILE         noise parameters (JSON), default MTw-class ('mtw')\n"
      "  --out DIR            DIR/compare.tsv, and each solver's `mocap solve` outputs in\n"
      "                       DIR/<solver>/ (with --truth also DIR/<solver>/angle_errors.tsv)\n"
      "  -q, -v               quiet, verbose\n"
      "Solver options (each applies to the listed solvers it names; one that applies to none\n"
      "of them is refused):\n");
  app_solver_options_help();
  printf(
      "\nColumns: solver, converged, final_cost, rel_cost_diff (vs the first), max_violation_m,\n"
      "iterations (Ceres: all solves), outer_iterations, wall_time_s, max_angle_diff_deg (vs the\n"
      "first), angle_rmse_deg (vs --truth: all angles and samples together; nan without it).\n");
}

typedef struct {
  const char *name;
  app_solve_result res;
  mocap_table *angles;
  double max_diff_deg, rel_cost, rmse_deg;
} row;

static int write_tsv(const char *path, const row *rows, int n, mocap_error *err) {
  app_file out;
  if (app_file_open(&out, path, err)) return err ? err->status : MOCAP_E_IO;
  FILE *f = out.fp;
  fprintf(f, "solver\tconverged\tfinal_cost\trel_cost_diff\tmax_violation_m\titerations\touter_iterations\t"
             "wall_time_s\tmax_angle_diff_deg\tangle_rmse_deg\n");
  for (int i = 0; i < n; ++i)
    fprintf(f, "%s\t%d\t%.17g\t%.6e\t%.6e\t%d\t%d\t%.6f\t%.6e\t%.6e\n", rows[i].name, rows[i].res.converged,
            rows[i].res.final_cost, rows[i].rel_cost, rows[i].res.max_violation, rows[i].res.iterations,
            rows[i].res.outer_iterations, rows[i].res.wall_time_s, rows[i].max_diff_deg, rows[i].rmse_deg);
  return app_file_commit(&out, err);
}

/* The joint-angle RMSE over every angle and sample of a comparison. */
static double overall_rmse(const mocap_compare_result *cr) {
  double ss = 0;
  size_t n = 0;
  for (size_t k = 0; k < cr->n_columns; ++k) {
    ss += cr->rmse_deg[k] * cr->rmse_deg[k] * (double)cr->n[k];
    n += cr->n[k];
  }
  return n ? sqrt(ss / (double)n) : NAN;
}

/* Splits "gn,ceres-al" into names (pointers into buf); returns the count,
 * or prints the usage error and returns -1. */
static int parse_solvers(char *buf, const char **names) {
  int n = 0;
  for (char *save = NULL, *t = strtok_r(buf, ",", &save); t; t = strtok_r(NULL, ",", &save)) {
    if (!app_solver_mask(t)) {
      app_usage("compare", "--solvers: unknown solver '%s' (gn, ceres-al, ceres-penalty)", t);
      return -1;
    }
    for (int k = 0; k < n; ++k)
      if (!strcmp(names[k], t)) {
        app_usage("compare", "--solvers: '%s' is listed twice", t);
        return -1;
      }
    names[n++] = t;
  }
  if (n == 0) app_usage("compare", "--solvers: expected a list such as gn,ceres-al");
  return n ? n : -1;
}

/* The truth's joint angles: DIR/truth_joint_angles.tsv or the file itself. */
static int load_truth(const char *arg, mocap_table **out, mocap_error *err) {
  char path[4200];
  struct stat st;
  if (stat(arg, &st) == 0 && S_ISDIR(st.st_mode)) snprintf(path, sizeof path, "%s/truth_joint_angles.tsv", arg);
  else snprintf(path, sizeof path, "%s", arg);
  return mocap_table_read(path, out, err);
}

int cmd_compare(int argc, char **argv) {
  static const struct option longopts[] = {{"body", required_argument, 0, 'b'},
                                           {"recording", required_argument, 0, 'r'},
                                           {"solvers", required_argument, 0, 's'},
                                           {"truth", required_argument, 0, 't'},
                                           {"noise", required_argument, 0, 'n'},
                                           {"out", required_argument, 0, 'o'},
                                           APP_SOLVER_LONGOPTS,
                                           APP_COMMON_LONGOPTS,
                                           {0, 0, 0, 0}};
  const char *body_arg = NULL, *rec_arg = NULL, *out = NULL, *noise_arg = NULL, *truth_arg = NULL;
  char solvers_buf[256] = "gn,ceres-al,ceres-penalty";
  app_solve_settings set = app_solve_settings_default();
  app_solver_flags flags = {0};
  int c;
  optind = 1;
  opterr = 0;
  app_single_threaded_libraries(argc, argv);
  while ((c = getopt_long(argc, argv, ":hqv", longopts, NULL)) != -1) {
    int src = app_solver_option("compare", c, optarg, &set, &flags);
    if (src > 0) return src;
    if (src == 0) continue;
    switch (c) {
      case 'b': body_arg = optarg; break;
      case 'r': rec_arg = optarg; break;
      case 'o': out = optarg; break;
      case 'n': noise_arg = optarg; break;
      case 't': truth_arg = optarg; break;
      case 's':
        if (strlen(optarg) >= sizeof solvers_buf) return app_usage("compare", "--solvers: list too long");
        snprintf(solvers_buf, sizeof solvers_buf, "%s", optarg);
        break;
      APP_COMMON_CASES("compare", help)
    }
  }
  if (optind < argc) return app_usage("compare", "unexpected argument '%s'", argv[optind]);
  if (!body_arg) return app_usage("compare", "--body is required");
  if (!rec_arg) return app_usage("compare", "--recording is required");
  const char *names[COMPARE_MAX_SOLVERS];
  int n = parse_solvers(solvers_buf, names);
  if (n < 0) return APP_EXIT_USAGE;
  int mask = 0;
  for (int i = 0; i < n; ++i) mask |= app_solver_mask(names[i]);
  int frc = app_solver_flags_check("compare", &flags, mask);
  if (frc) return frc;
  mocap_error err;
  mocap_error_clear(&err);
  int orc = app_estimator_options(&set.eo, noise_arg, "compare");
  if (orc) return orc;
  mocap_table *truth = NULL;
  if (truth_arg && load_truth(truth_arg, &truth, &err) != MOCAP_OK) return app_fail(&err);

  row rows[COMPARE_MAX_SOLVERS];
  memset(rows, 0, sizeof rows);
  int rc = APP_EXIT_OK;
  /* Without --out the solves write into a scratch folder, removed at the end. */
  char scratch[4200] = "";
  if (!out) {
    const char *tmpdir = getenv("TMPDIR");
    snprintf(scratch, sizeof scratch, "%s/mocap-compare-XXXXXX", tmpdir && *tmpdir ? tmpdir : "/tmp");
    if (!mkdtemp(scratch)) {
      mocap_table_destroy(&truth);
      return app_failf("%s: cannot create a scratch folder", scratch);
    }
  } else if (app_mkdir_p(out, &err)) {
    mocap_table_destroy(&truth);
    return app_fail(&err);
  }
  const char *base = out ? out : scratch;
  static const char *const owned[5] = {"joint_angles.tsv", "segments.tsv", "sensors.tsv", "summary.json",
                                       "body.json"};
  for (int i = 0; i < n; ++i) {
    rows[i].name = names[i];
    rows[i].rmse_deg = NAN;
    app_solve_settings s = set;
    app_solve_settings_set_solver(&s, names[i]);
    app_solve_settings_derive(&s);
    s.co.verbosity = app_verbosity > 1 ? 1 : 0;
    if (strcmp(names[i], "gn") && mocap_ceres_options_validate(&s.co, &err) != MOCAP_OK) {
      rc = app_usage("compare", "%s", err.msg);
      goto done;
    }
    char dir[4300], path[4400];
    snprintf(dir, sizeof dir, "%s/%s", base, names[i]);
    app_output o;
    if (app_output_begin_dir(&o, dir, &err)) {
      rc = app_fail(&err);
      goto done;
    }
    if (app_verbosity > 1) fprintf(stderr, "compare: solving with %s\n", names[i]);
    app_solve_job job;
    memset(&job, 0, sizeof job);
    job.body_path = app_model_path(body_arg);
    job.body_display = body_arg;
    job.recording = rec_arg;
    job.noise_path = noise_arg ? noise_arg : "mtw";
    job.settings = &s;
    job.out = o.tmp;
    job.print_progress = app_verbosity > 1;
    int jrc = app_solve_job_run(&job, &rows[i].res);
    if (jrc == APP_EXIT_INPUT) {
      app_output_abort(&o);
      rc = app_failf("%s", rows[i].res.message);
      goto done;
    }
    if (i == 0 && set.rate_auto)
      app_info("rate: auto, %g Hz (the divisor of the IMU rate closest to %g Hz)\n", rows[i].res.rate_hz,
               APP_RATE_AUTO_TARGET_HZ);
    snprintf(path, sizeof path, "%s/joint_angles.tsv", o.tmp);
    if (mocap_table_read(path, &rows[i].angles, &err) != MOCAP_OK) {
      app_output_abort(&o);
      rc = app_fail(&err);
      goto done;
    }
    int have_err = 0;
    if (truth) {
      mocap_compare_result *cr = NULL;
      if (mocap_compare_angles(rows[i].angles, truth, -INFINITY, INFINITY, &cr, &err) != MOCAP_OK) {
        app_output_abort(&o);
        rc = app_fail(&err);
        goto done;
      }
      rows[i].rmse_deg = overall_rmse(cr);
      snprintf(path, sizeof path, "%s/angle_errors.tsv", o.tmp);
      have_err = mocap_compare_write(cr, path, &err) == MOCAP_OK;
      mocap_compare_result_destroy(&cr);
      if (!have_err) {
        app_output_abort(&o);
        rc = app_fail(&err);
        goto done;
      }
    }
    const char *finals[6] = {owned[0], owned[1], owned[2], owned[3], owned[4], "angle_errors.tsv"};
    if (app_output_commit(&o, finals, 6, &err)) {
      rc = app_fail(&err);
      goto done;
    }
  }
  for (int i = 0; i < n; ++i) {
    rows[i].rel_cost = fabs(rows[i].res.final_cost - rows[0].res.final_cost) / fmax(fabs(rows[0].res.final_cost), 1e-300);
    mocap_compare_result *cr = NULL;
    if (mocap_compare_angles(rows[i].angles, rows[0].angles, -INFINITY, INFINITY, &cr, &err) != MOCAP_OK) {
      rc = app_fail(&err);
      goto done;
    }
    rows[i].max_diff_deg = cr->worst_max_deg;
    mocap_compare_result_destroy(&cr);
  }
  app_info("%-14s %-9s %-22s %-13s %-15s %-10s %-6s %-11s %-18s %s\n", "solver", "converged", "final_cost",
           "rel_cost_diff", "max_violation_m", "iterations", "outer", "wall_time_s", "max_angle_diff_deg",
           "angle_rmse_deg");
  for (int i = 0; i < n; ++i)
    app_info("%-14s %-9s %-22.15g %-13.3e %-15.3e %-10d %-6d %-11.3f %-18.3e %.4g\n", rows[i].name,
             rows[i].res.converged ? "yes" : "no", rows[i].res.final_cost, rows[i].rel_cost,
             rows[i].res.max_violation, rows[i].res.iterations, rows[i].res.outer_iterations,
             rows[i].res.wall_time_s, rows[i].max_diff_deg, rows[i].rmse_deg);
  if (out) {
    char path[4200];
    snprintf(path, sizeof path, "%s/compare.tsv", out);
    if (write_tsv(path, rows, n, &err)) {
      rc = app_fail(&err);
      goto done;
    }
    app_info("wrote %s and each solver's outputs in %s/<solver>/\n", path, out);
  }
  for (int i = 0; i < n; ++i)
    if (!rows[i].res.converged) rc = APP_EXIT_NOT_CONVERGED;
done:
  for (int i = 0; i < n; ++i) mocap_table_destroy(&rows[i].angles);
  mocap_table_destroy(&truth);
  if (scratch[0]) app_remove_tree(scratch);
  return rc;
}
