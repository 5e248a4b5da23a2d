/* cmd_solve.c: `mocap solve`, the MAP estimate of a recording: joint angles,
 * segment and sensor poses, and a summary. */
#define _GNU_SOURCE
#include <getopt.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "app.h"

static void help(void) {
  printf(
      "usage: mocap solve --body FILE --recording X_motion.tsv --out DIR [options]\n\n"
      "Estimates the motion of the body from the recording (Kok, Hol & Schon 2014).\n\n"
      "  --body FILE          body file or bundled model name\n"
      "  --recording FILE     Motion-BIDS recording (_motion.tsv)\n"
      "  --rate HZ            optimisation rate, must divide the IMU rate (default %g)\n"
      "  --solver S           gn (default) | ceres-al | ceres-penalty (docs/ceres.md)\n"
      "  --threads N          Ceres threads (ceres-* only; default 1)\n"
      "  --linear-solver L    auto | riccati | cholmod (gn only; default auto)\n"
      "  --noise FILE         noise parameters (JSON; docs/model.md), default MTw-class\n"
      "  --no-hinge           drop the hinge term (eq. 5)\n"
      "  --no-mean-acc        drop the mean-acceleration model (section 4.2)\n"
      "  --init I             kinematic (default) | zero (the paper's)\n"
      "  --imu-input W        auto (default: the device increments DELTAQ/DELTAV when the\n"
      "                       recording has them) | increments | raw (acc/gyr)\n"
      "  --max-iterations N   (default %d; ceres-*: 4 N per Ceres solve)\n"
      "  --step-tol X         stop when the last step's largest component is below X (default %g)\n"
      "  --cost-tol X         ... or the cost changed by less than X relative (default %g)\n"
      "  --constraint-tol X   and the joint gaps are below X m (default %g)\n"
      "  --damping MU         Levenberg damping of the Gauss-Newton matrix (default %g)\n"
      "  --out DIR            output folder (created)\n"
      "  -q, -v               quiet, verbose\n\n"
      "Writes DIR/joint_angles.tsv, segments.tsv, sensors.tsv and summary.json.\n"
      "Exit status 3 when the solver does not converge (outputs are still written).\n",
      MOCAP_ESTIMATOR_DEFAULT_RATE_HZ, MOCAP_GN_DEFAULT_MAX_ITERATIONS, MOCAP_GN_DEFAULT_STEP_TOL,
      MOCAP_GN_DEFAULT_REL_COST_TOL, MOCAP_GN_DEFAULT_CONSTRAINT_TOL, MOCAP_GN_DEFAULT_DAMPING);
}

static int progress(void *user, const mocap_gn_iteration *it) {
  (void)user;
  fprintf(stderr, "  iter %3d  cost %.9e  max |c| %.3e m  step %.3e  s %.3g  %.3f s\n", it->iteration, it->cost,
          it->max_violation, it->step_norm, it->step_size, it->time_s);
  return 0;
}

static int ceres_progress(void *user, const mocap_ceres_iteration *it) {
  (void)user;
  fprintf(stderr, "  outer %2d  iter %3d  cost %.9e  |g| %.3e  step %.3e  %s  %.3f s\n", it->outer_iteration,
          it->iteration, it->cost, it->gradient_max_norm, it->step_norm, it->step_is_successful ? "ok " : "rej",
          it->time_s);
  return 0;
}

/* summary.json of the Ceres solvers: the gn's fields where they apply, plus
 * the outer (AL) iterations, the Ceres iterations in total and the final
 * penalty weight. */
static int write_ceres_summary(const char *path, const char *solver, const mocap_ceres_options *o,
                               const mocap_ceres_summary *s, const mocap_estimator *e, double duration, double rate,
                               double setup_s, const char *body, const char *rec, mocap_error *err) {
  app_file out;
  if (app_file_open(&out, path, err)) return err ? err->status : MOCAP_E_IO;
  FILE *f = out.fp;
  char msg[2 * MOCAP_CERES_MESSAGE_MAX], jb[8192], jr[8192];
  app_json_escape(s->message, msg, sizeof msg);
  fprintf(f,
          "{\n  \"solver\": \"%s\",\n  \"linear_solver\": \"%s\",\n  \"converged\": %s,\n  \"status\": \"%s\",\n"
          "  \"message\": \"%s\",\n  \"iterations\": %d,\n  \"outer_iterations\": %d,\n  \"ceres_iterations\": %d,\n"
          "  \"final_penalty\": %.17g,\n  \"initial_cost\": %.17g,\n  \"final_cost\": %.17g,\n"
          "  \"max_constraint_violation\": %.17g,\n  \"wall_time_s\": %.6f,\n  \"setup_time_s\": %.6f,\n"
          "  \"linear_time_s\": %.6f,\n  \"residual_time_s\": %.6f,\n  \"jacobian_time_s\": %.6f,\n"
          "  \"preprocess_time_s\": %.6f,\n  \"threads\": %d,\n  \"ceres_version\": \"%s\",\n  \"variables\": %zu,\n"
          "  \"residuals\": %zu,\n  \"constraints\": %zu,\n  \"steps\": %zu,\n  \"rate_hz\": %.17g,\n"
          "  \"duration_s\": %.17g,\n  \"body\": \"%s\",\n  \"recording\": \"%s\"\n}\n",
          solver, mocap_ceres_linear_solver_name(o->linear_solver), s->converged ? "true" : "false",
          mocap_status_string(s->status), msg, s->iterations, s->outer_iterations, s->iterations, s->final_penalty,
          s->initial_cost, s->final_cost, s->max_violation, s->wall_time_s, setup_s, s->time_linear_s,
          s->time_residual_s, s->time_jacobian_s, s->time_preprocess_s, o->threads, mocap_ceres_version(),
          s->n_variables, s->n_residuals, s->n_constraints, mocap_estimator_num_steps(e), rate, duration,
          app_json_escape(body, jb, sizeof jb), app_json_escape(rec, jr, sizeof jr));
  return app_file_commit(&out, err);
}

static int write_summary(const char *path, const char *solver, const mocap_gn_summary *s, const mocap_estimator *e,
                         double duration, double rate, double setup_s, const char *body, const char *rec,
                         mocap_error *err) {
  char jb[8192], jr[8192];
  app_file out;
  if (app_file_open(&out, path, err)) return err ? err->status : MOCAP_E_IO;
  FILE *f = out.fp;
  fprintf(f,
          "{\n  \"solver\": \"%s\",\n  \"linear_solver\": \"%s\",\n  \"converged\": %s,\n  \"status\": \"%s\",\n"
          "  \"message\": \"%s\",\n  \"iterations\": %d,\n  \"factorisations\": %d,\n  \"initial_cost\": %.17g,\n  \"final_cost\": %.17g,\n"
          "  \"max_constraint_violation\": %.17g,\n  \"wall_time_s\": %.6f,\n  \"setup_time_s\": %.6f,\n"
          "  \"assembly_time_s\": %.6f,\n  \"linear_time_s\": %.6f,\n  \"line_search_time_s\": %.6f,\n  \"variables\": %zu,\n  \"residuals\": %zu,\n"
          "  \"constraints\": %zu,\n  \"steps\": %zu,\n  \"rate_hz\": %.17g,\n  \"duration_s\": %.17g,\n"
          "  \"workspace_bytes\": %zu,\n  \"final_damping\": %.17g,\n  \"body\": \"%s\",\n  \"recording\": \"%s\"\n}\n",
          solver, mocap_gn_linear_solver_name(s->linear_solver), s->converged ? "true" : "false",
          mocap_status_string(s->status), s->message ? s->message : "", s->iterations, s->factorisations, s->initial_cost,
          s->final_cost,
          s->max_violation, s->wall_time_s, setup_s, s->time_evaluate_s, s->time_linear_s, s->time_line_search_s, s->n_variables,
          s->n_residuals, s->n_constraints, mocap_estimator_num_steps(e), rate, duration, s->workspace_bytes, s->final_damping,
          app_json_escape(body, jb, sizeof jb), app_json_escape(rec, jr, sizeof jr));
  return app_file_commit(&out, err);
}

int cmd_solve(int argc, char **argv) {
  static const struct option longopts[] = {{"body", required_argument, 0, 'b'},
                                           {"recording", required_argument, 0, 'r'},
                                           {"rate", required_argument, 0, 'R'},
                                           {"solver", required_argument, 0, 's'},
                                           {"linear-solver", required_argument, 0, 'l'},
                                           {"noise", required_argument, 0, 'n'},
                                           {"no-hinge", no_argument, 0, 'H'},
                                           {"no-mean-acc", no_argument, 0, 'M'},
                                           {"init", required_argument, 0, 'i'},
                                           {"imu-input", required_argument, 0, 'W'},
                                           {"max-iterations", required_argument, 0, 'I'},
                                           {"step-tol", required_argument, 0, 'T'},
                                           {"cost-tol", required_argument, 0, 'C'},
                                           {"constraint-tol", required_argument, 0, 'K'},
                                           {"damping", required_argument, 0, 'D'},
                                           {"out", required_argument, 0, 'o'},
                                           {"threads", required_argument, 0, 'j'},
                                           APP_COMMON_LONGOPTS,
                                           {0, 0, 0, 0}};
  const char *body_arg = NULL, *rec_arg = NULL, *out = NULL, *solver = "gn", *noise_arg = NULL;
  mocap_estimator_options eo = mocap_estimator_options_default();
  mocap_gn_options go = mocap_gn_options_default();
  mocap_ceres_options co = mocap_ceres_options_default();
  int c;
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
        if (app_parse_double(optarg, &eo.rate_hz) || eo.rate_hz <= 0)
          return app_usage("solve", "--rate: expected a rate in Hz > 0, got '%s'", optarg);
        break;
      case 's':
        if (!strcmp(optarg, "ceres-al")) co.constraints = MOCAP_CERES_AL;
        else if (!strcmp(optarg, "ceres-penalty")) co.constraints = MOCAP_CERES_PENALTY;
        else if (strcmp(optarg, "gn"))
          return app_usage("solve", "--solver: unknown solver '%s' (gn, ceres-al, ceres-penalty)", optarg);
        solver = optarg;
        break;
      case 'j':
        if (app_parse_u64(optarg, &u) || u < 1 || u > 1024)
          return app_usage("solve", "--threads: expected a whole number >= 1, got '%s'", optarg);
        co.threads = (int)u;
        break;
      case 'l':
        if (!strcmp(optarg, "auto")) go.linear_solver = MOCAP_GN_AUTO;
        else if (!strcmp(optarg, "riccati")) go.linear_solver = MOCAP_GN_RICCATI;
        else if (!strcmp(optarg, "cholmod")) go.linear_solver = MOCAP_GN_CHOLMOD;
        else return app_usage("solve", "--linear-solver: unknown '%s' (auto, riccati, cholmod)", optarg);
        break;
      case 'H': eo.use_hinge = 0; break;
      case 'M': eo.use_mean_acc = 0; break;
      case 'i':
        if (!strcmp(optarg, "kinematic")) eo.init = MOCAP_INIT_KINEMATIC;
        else if (!strcmp(optarg, "zero")) eo.init = MOCAP_INIT_ZERO;
        else return app_usage("solve", "--init: unknown '%s' (kinematic, zero)", optarg);
        break;
      case 'I':
        if (app_parse_u64(optarg, &u) || u < 1 || u > 100000)
          return app_usage("solve", "--max-iterations: expected a whole number >= 1, got '%s'", optarg);
        go.max_iterations = (int)u;
        break;
      case 'T':
        if (app_parse_double(optarg, &go.step_tol) || !(go.step_tol > 0))
          return app_usage("solve", "--step-tol: expected a number > 0, got '%s'", optarg);
        break;
      case 'C':
        if (app_parse_double(optarg, &go.rel_cost_tol) || go.rel_cost_tol < 0)
          return app_usage("solve", "--cost-tol: expected a number >= 0, got '%s'", optarg);
        break;
      case 'K':
        if (app_parse_double(optarg, &go.constraint_tol) || !(go.constraint_tol > 0))
          return app_usage("solve", "--constraint-tol: expected a number > 0, got '%s'", optarg);
        break;
      case 'W':
        if (strcmp(optarg, "auto") == 0) eo.imu_input = MOCAP_IMU_INPUT_AUTO;
        else if (strcmp(optarg, "increments") == 0) eo.imu_input = MOCAP_IMU_INPUT_INCREMENTS;
        else if (strcmp(optarg, "raw") == 0) eo.imu_input = MOCAP_IMU_INPUT_RAW;
        else return app_usage("solve", "--imu-input: unknown '%s' (auto, increments, raw)", optarg);
        break;
      case 'D':
        if (app_parse_double(optarg, &go.damping) || go.damping < 0)
          return app_usage("solve", "--damping: expected a number >= 0, got '%s'", optarg);
        break;
      APP_COMMON_CASES("solve", help)
    }
  }
  if (optind < argc) return app_usage("solve", "unexpected argument '%s'", argv[optind]);
  if (!body_arg) return app_usage("solve", "--body is required");
  if (!rec_arg) return app_usage("solve", "--recording is required");
  if (!out) return app_usage("solve", "--out is required");

  mocap_error err;
  mocap_error_clear(&err);
  int orc = app_estimator_options(&eo, noise_arg, "solve");
  if (orc) return orc;
  const int use_ceres = strcmp(solver, "gn") != 0;
  if ((app_verbosity > 0 && isatty(STDERR_FILENO)) || app_verbosity > 1) {
    go.callback = progress;
    co.callback = ceres_progress;
  }
  /* The Ceres counterparts of the gn's limits; Ceres warnings with -v. */
  co.max_iterations = go.max_iterations > 1 ? 4 * go.max_iterations : 1;
  co.constraint_tol = go.constraint_tol;
  co.verbosity = app_verbosity > 1 ? 1 : 0;
  if (use_ceres && mocap_ceres_options_validate(&co, &err) != MOCAP_OK) return app_usage("solve", "%s", err.msg);
  mocap_body *body = app_load_body(body_arg);
  if (!body) return APP_EXIT_INPUT;
  mocap_recording *rec = NULL;
  mocap_estimator *est = NULL;
  mocap_table *ja = NULL, *seg = NULL, *sen = NULL;
  int rc = APP_EXIT_OK;
  double t0 = app_now();
  if (mocap_recording_load(rec_arg, body, &rec, &err) != MOCAP_OK || mocap_estimator_create(body, rec, &eo, &est, &err) != MOCAP_OK) {
    rc = app_fail(&err);
    goto done;
  }
  for (size_t i = 0; i < rec->n_ignored; ++i)
    app_info("note: tracked point '%s' is not a sensor of the body; ignored\n", rec->ignored[i]);
  if (rec->dq && eo.imu_input != MOCAP_IMU_INPUT_RAW) app_info("IMU input: device increments (DELTAQ/DELTAV)\n");
  double setup = app_now() - t0;
  mocap_gn_summary sum;
  mocap_ceres_summary csum;
  memset(&sum, 0, sizeof sum);
  memset(&csum, 0, sizeof csum);
  int st = use_ceres ? mocap_ceres_solve(mocap_estimator_problem(est), &co, &csum, &err)
                     : mocap_gn_solve(mocap_estimator_problem(est), &go, &sum, &err);
  if (use_ceres) { /* the fields the report below shares with gn */
    sum.converged = csum.converged;
    sum.iterations = csum.iterations;
    sum.message = csum.message;
    sum.final_cost = csum.final_cost;
    sum.max_violation = csum.max_violation;
    sum.wall_time_s = csum.wall_time_s;
  }
  if (st != MOCAP_OK && st != MOCAP_NOT_CONVERGED) {
    rc = app_fail(&err);
    goto done;
  }
  double duration = (double)(rec->n_samples - 1) / rec->rate_hz;
  char path[4096];
  if (app_mkdir_p(out, &err) || mocap_estimator_joint_angles(est, &ja) || mocap_estimator_segments(est, &seg) ||
      mocap_estimator_sensors(est, &sen)) {
    rc = err.msg[0] ? app_fail(&err) : app_failf("%s: cannot build the output tables", out);
    goto done;
  }
  const struct { const char *name; mocap_table *t; } outs[3] = {
      {"joint_angles.tsv", ja}, {"segments.tsv", seg}, {"sensors.tsv", sen}};
  for (int i = 0; i < 3; ++i) {
    snprintf(path, sizeof path, "%s/%s", out, outs[i].name);
    if (mocap_table_write(outs[i].t, path, 0, &err)) {
      rc = app_fail(&err);
      goto done;
    }
  }
  snprintf(path, sizeof path, "%s/summary.json", out);
  if (use_ceres ? write_ceres_summary(path, solver, &co, &csum, est, duration, eo.rate_hz, setup,
                                      body->path ? body->path : body_arg, rec_arg, &err)
                : write_summary(path, solver, &sum, est, duration, eo.rate_hz, setup, body->path ? body->path : body_arg,
                                rec_arg, &err)) {
    rc = app_fail(&err);
    goto done;
  }
  app_info("%s: %s after %d iterations (%s), cost %.6g, max joint gap %.2e m, %.3f s (+%.3f s setup)\n", solver,
           sum.converged ? "converged" : "NOT converged", sum.iterations, sum.message, sum.final_cost,
           sum.max_violation, sum.wall_time_s, setup);
  app_info("outputs: %s/{joint_angles,segments,sensors}.tsv, %s/summary.json\n", out, out);
  if (!sum.converged) rc = APP_EXIT_NOT_CONVERGED;
done:
  mocap_table_destroy(&ja);
  mocap_table_destroy(&seg);
  mocap_table_destroy(&sen);
  mocap_estimator_destroy(&est);
  mocap_recording_destroy(&rec);
  mocap_body_destroy(&body);
  return rc;
}
