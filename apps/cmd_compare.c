/* cmd_compare.c: `mocap compare`, the same MAP problem solved by gn,
 * ceres-al and ceres-penalty (a fresh estimator, hence the same initial point,
 * for each), in one table: final cost, constraint violation, iterations, wall
 * time and the largest joint-angle difference of each solver from gn. */
#define _GNU_SOURCE
#include <getopt.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "app.h"

static void help(void) {
  printf(
      "usage: mocap compare --body FILE --recording X_motion.tsv [--rate HZ] [--out DIR] [options]\n\n"
      "Solves the recording's problem with gn, ceres-al and ceres-penalty and prints one table.\n\n"
      "  --body FILE          body file or bundled model name\n"
      "  --recording FILE     Motion-BIDS recording (_motion.tsv)\n"
      "  --rate HZ            optimisation rate (default %g)\n"
      "  --noise FILE         noise parameters (JSON), default MTw-class ('mtw')\n"
      "  --threads N          Ceres threads (default 1)\n"
      "  --out DIR            also write DIR/compare.tsv\n"
      "  -q, -v               quiet, verbose\n\n"
      "Columns: solver, converged, final_cost, rel_cost_diff (vs gn), max_violation_m,\n"
      "iterations (Ceres: all solves), outer_iterations, wall_time_s, max_angle_diff_deg (vs gn).\n",
      MOCAP_ESTIMATOR_DEFAULT_RATE_HZ);
}

typedef struct {
  const char *name;
  int converged, iterations, outer;
  double cost, violation, wall;
  mocap_table *angles;
  double max_diff_deg, rel_cost;
} row;

static int solve_one(const mocap_body *body, const mocap_recording *rec, const mocap_estimator_options *eo, int which,
                     int threads, row *r, mocap_error *err) {
  mocap_estimator *e = NULL;
  int st = mocap_estimator_create(body, rec, eo, &e, err);
  if (st != MOCAP_OK) return st;
  double t0 = app_now();
  if (which == 0) {
    mocap_gn_options go = mocap_gn_options_default();
    mocap_gn_summary s;
    st = mocap_gn_solve(mocap_estimator_problem(e), &go, &s, err);
    r->converged = s.converged;
    r->iterations = s.iterations;
    r->outer = 1;
    r->cost = s.final_cost;
    r->violation = s.max_violation;
  } else {
    mocap_ceres_options co = mocap_ceres_options_default();
    co.constraints = which == 1 ? MOCAP_CERES_AL : MOCAP_CERES_PENALTY;
    co.threads = threads;
    co.verbosity = app_verbosity > 1 ? 1 : 0;
    mocap_ceres_summary s;
    st = mocap_ceres_solve(mocap_estimator_problem(e), &co, &s, err);
    r->converged = s.converged;
    r->iterations = s.iterations;
    r->outer = s.outer_iterations;
    r->cost = s.final_cost;
    r->violation = s.max_violation;
  }
  r->wall = app_now() - t0;
  if (st < 0) {
    mocap_estimator_destroy(&e);
    return st;
  }
  st = mocap_estimator_joint_angles(e, &r->angles);
  mocap_estimator_destroy(&e);
  if (st != MOCAP_OK) return mocap_error_set(err, st, NULL, 0, "cannot build the joint-angle table");
  return MOCAP_OK;
}

static int write_tsv(const char *path, const row *rows, int n, mocap_error *err) {
  app_file out;
  if (app_file_open(&out, path, err)) return err ? err->status : MOCAP_E_IO;
  FILE *f = out.fp;
  fprintf(f, "solver\tconverged\tfinal_cost\trel_cost_diff\tmax_violation_m\titerations\touter_iterations\t"
             "wall_time_s\tmax_angle_diff_deg\n");
  for (int i = 0; i < n; ++i)
    fprintf(f, "%s\t%d\t%.17g\t%.6e\t%.6e\t%d\t%d\t%.6f\t%.6e\n", rows[i].name, rows[i].converged, rows[i].cost,
            rows[i].rel_cost, rows[i].violation, rows[i].iterations, rows[i].outer, rows[i].wall,
            rows[i].max_diff_deg);
  return app_file_commit(&out, err);
}

int cmd_compare(int argc, char **argv) {
  static const struct option longopts[] = {{"body", required_argument, 0, 'b'},
                                           {"recording", required_argument, 0, 'r'},
                                           {"rate", required_argument, 0, 'R'},
                                           {"noise", required_argument, 0, 'n'},
                                           {"threads", required_argument, 0, 'j'},
                                           {"out", required_argument, 0, 'o'},
                                           APP_COMMON_LONGOPTS,
                                           {0, 0, 0, 0}};
  const char *body_arg = NULL, *rec_arg = NULL, *out = NULL, *noise_arg = NULL;
  mocap_estimator_options eo = mocap_estimator_options_default();
  int threads = 1, c;
  optind = 1;
  opterr = 0;
  while ((c = getopt_long(argc, argv, ":hqv", longopts, NULL)) != -1) {
    unsigned long long u;
    switch (c) {
      case 'b': body_arg = optarg; break;
      case 'r': rec_arg = optarg; break;
      case 'o': out = optarg; break;
      case 'n': noise_arg = optarg; break;
      case 'R':
        if (app_parse_positive("compare", "--rate", "a rate in Hz", optarg, &eo.rate_hz)) return APP_EXIT_USAGE;
        break;
      case 'j':
        if (app_parse_u64(optarg, &u) || u < 1 || u > 1024)
          return app_usage("compare", "--threads: expected a whole number >= 1, got '%s'", optarg);
        threads = (int)u;
        break;
      APP_COMMON_CASES("compare", help)
    }
  }
  if (optind < argc) return app_usage("compare", "unexpected argument '%s'", argv[optind]);
  if (!body_arg) return app_usage("compare", "--body is required");
  if (!rec_arg) return app_usage("compare", "--recording is required");
  mocap_error err;
  mocap_error_clear(&err);
  int orc = app_estimator_options(&eo, noise_arg, "compare");
  if (orc) return orc;
  mocap_body *body = NULL;
  mocap_recording *rec = NULL;
  if (app_load_body_recording(body_arg, rec_arg, &body, &rec)) return APP_EXIT_INPUT;
  row rows[3] = {{.name = "gn"}, {.name = "ceres-al"}, {.name = "ceres-penalty"}};
  int rc = APP_EXIT_OK;
  for (int i = 0; i < 3; ++i) {
    if (app_verbosity > 1) fprintf(stderr, "compare: solving with %s\n", rows[i].name);
    if (solve_one(body, rec, &eo, i, threads, &rows[i], &err) != MOCAP_OK) {
      rc = app_fail(&err);
      goto done;
    }
  }
  for (int i = 0; i < 3; ++i) {
    rows[i].rel_cost = fabs(rows[i].cost - rows[0].cost) / fmax(fabs(rows[0].cost), 1e-300);
    mocap_compare_result *cr = NULL;
    if (mocap_compare_angles(rows[i].angles, rows[0].angles, -INFINITY, INFINITY, &cr, &err) != MOCAP_OK) {
      rc = app_fail(&err);
      goto done;
    }
    rows[i].max_diff_deg = cr->worst_max_deg;
    mocap_compare_result_destroy(&cr);
  }
  app_info("%-14s %-9s %-22s %-13s %-15s %-10s %-6s %-11s %s\n", "solver", "converged", "final_cost",
           "rel_cost_diff", "max_violation_m", "iterations", "outer", "wall_time_s", "max_angle_diff_deg");
  for (int i = 0; i < 3; ++i)
    app_info("%-14s %-9s %-22.15g %-13.3e %-15.3e %-10d %-6d %-11.3f %.3e\n", rows[i].name,
             rows[i].converged ? "yes" : "no", rows[i].cost, rows[i].rel_cost, rows[i].violation, rows[i].iterations,
             rows[i].outer, rows[i].wall, rows[i].max_diff_deg);
  if (out) {
    char path[4096];
    snprintf(path, sizeof path, "%s/compare.tsv", out);
    if (app_mkdir_p(out, &err) || write_tsv(path, rows, 3, &err)) {
      rc = app_fail(&err);
      goto done;
    }
    app_info("wrote %s\n", path);
  }
  for (int i = 0; i < 3; ++i)
    if (!rows[i].converged) rc = APP_EXIT_NOT_CONVERGED;
done:
  for (int i = 0; i < 3; ++i) mocap_table_destroy(&rows[i].angles);
  mocap_recording_destroy(&rec);
  mocap_body_destroy(&body);
  return rc;
}
