/* cmd_demo.c: `mocap demo`, the README's main job on the bundled default:
 * simulate a walk with the lower-body model, solve it with the Gauss-Newton
 * estimator, and print the joint-angle errors against the simulator's truth
 * (and, for contrast, those of integrating each gyroscope alone). */
#define _GNU_SOURCE
#include <getopt.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "app.h"

static void help(void) {
  printf(
      "usage: mocap demo [--out DIR] [--duration S] [--rate HZ] [--seed N] [--body FILE]\n\n"
      "Simulates a walk of the bundled lower-body model (MTw-class noise), writes the\n"
      "recording and its truth to DIR (default out/demo), solves it at the\n"
      "optimisation rate (default 30 Hz) and prints the joint-angle errors of the\n"
      "estimate, and of gyroscope-only integration, against the truth.\n");
}

static int write_table(mocap_table *t, const char *dir, const char *name, mocap_error *err) {
  char path[4096];
  snprintf(path, sizeof path, "%s/%s", dir, name);
  return mocap_table_write(t, path, 0, err);
}

int cmd_demo(int argc, char **argv) {
  static const struct option longopts[] = {{"out", required_argument, 0, 'o'},
                                           {"duration", required_argument, 0, 'd'},
                                           {"rate", required_argument, 0, 'r'},
                                           {"seed", required_argument, 0, 's'},
                                           {"body", required_argument, 0, 'b'},
                                           APP_COMMON_LONGOPTS,
                                           {0, 0, 0, 0}};
  const char *out = "out/demo", *body_arg = "lower_body";
  mocap_sim_options so = mocap_sim_options_default();
  mocap_estimator_options eo = mocap_estimator_options_default();
  so.motion = MOCAP_SIM_WALK;
  so.duration_s = 20.0;
  so.imu_rate_hz = 120.0;
  so.noise = MOCAP_SIM_NOISE_MTW;
  so.seed = 1;
  int c;
  optind = 1;
  opterr = 0;
  while ((c = getopt_long(argc, argv, ":hqv", longopts, NULL)) != -1) {
    unsigned long long u;
    switch (c) {
      case 'o': out = optarg; break;
      case 'b': body_arg = optarg; break;
      case 'd':
        if (app_parse_positive("demo", "--duration", "seconds", optarg, &so.duration_s)) return APP_EXIT_USAGE;
        break;
      case 'r':
        if (app_parse_positive("demo", "--rate", "a rate in Hz", optarg, &eo.rate_hz)) return APP_EXIT_USAGE;
        break;
      case 's':
        if (app_parse_u64(optarg, &u)) return app_usage("demo", "--seed: expected a whole number, got '%s'", optarg);
        so.seed = (uint64_t)u;
        break;
      APP_COMMON_CASES("demo", help)
    }
  }
  if (optind < argc) return app_usage("demo", "unexpected argument '%s'", argv[optind]);

  mocap_error err;
  mocap_error_clear(&err);
  if (mocap_sim_options_validate(&so, &err) != MOCAP_OK) return app_usage("demo", "%s", err.msg);
  if (mocap_preint_ratio(so.imu_rate_hz, eo.rate_hz, &err) == 0) return app_usage("demo", "--rate: %s", err.msg);
  mocap_body *body = app_load_body(body_arg);
  if (!body) return APP_EXIT_INPUT;
  mocap_sim_result *res = NULL;
  mocap_estimator *est = NULL;
  mocap_table *ja = NULL, *seg = NULL, *sen = NULL, *base = NULL, *truth = NULL;
  mocap_compare_result *cmp = NULL, *cmp_base = NULL;
  double *tq = NULL, *tt = NULL;
  int rc = APP_EXIT_OK;
  const char *stem = "sub-sim_task-walk_tracksys-imu";
  if (mocap_sim_run(body, &so, &res, &err) != MOCAP_OK || app_mkdir_p(out, &err) != MOCAP_OK ||
      mocap_sim_write(res, body, out, stem, &err) != MOCAP_OK ||
      mocap_estimator_create(body, res->rec, &eo, &est, &err) != MOCAP_OK) {
    rc = app_fail(&err);
    goto done;
  }
  app_info("libmocap demo: %s walking %.1f s, IMU %g Hz, MTw-class noise, seed %llu; solving at %g Hz\n",
           body->name, so.duration_s, so.imu_rate_hz, (unsigned long long)so.seed, eo.rate_hz);
  mocap_gn_summary sum;
  mocap_gn_options go = mocap_gn_options_default();
  int st = mocap_gn_solve(mocap_estimator_problem(est), &go, &sum, &err);
  if (st != MOCAP_OK && st != MOCAP_NOT_CONVERGED) {
    rc = app_fail(&err);
    goto done;
  }
  app_info("gn: %s in %d iterations, %.3f s; max joint gap %.1e m; %zu variables, %zu constraints\n",
           sum.converged ? "converged" : "NOT converged", sum.iterations, sum.wall_time_s, sum.max_violation,
           sum.n_variables, sum.n_constraints);
  /* The truth joint angles at the optimisation steps. */
  size_t N = mocap_estimator_num_steps(est), k = (size_t)llround(so.imu_rate_hz / eo.rate_hz);
  tq = malloc(N * body->n_segments * 4 * sizeof *tq);
  tt = malloc(N * sizeof *tt);
  if (!tq || !tt) {
    rc = app_failf("out of memory");
    goto done;
  }
  for (size_t t = 0; t < N; ++t) {
    tt[t] = res->time[t * k];
    memcpy(tq + t * body->n_segments * 4, res->seg_quat + t * k * body->n_segments * 4,
           body->n_segments * 4 * sizeof *tq);
  }
  if (mocap_angles_table(body, N, tt, tq, &truth) || mocap_estimator_joint_angles(est, &ja) ||
      mocap_estimator_segments(est, &seg) || mocap_estimator_sensors(est, &sen) ||
      mocap_estimator_gyro_baseline(est, &base)) {
    rc = app_failf("%s: cannot build the result tables", out);
    goto done;
  }
  if (write_table(ja, out, "joint_angles.tsv", &err) || write_table(seg, out, "segments.tsv", &err) ||
      write_table(sen, out, "sensors.tsv", &err) || write_table(base, out, "gyro_only_joint_angles.tsv", &err) ||
      mocap_compare_angles(ja, truth, -INFINITY, INFINITY, &cmp, &err) ||
      mocap_compare_angles(base, truth, -INFINITY, INFINITY, &cmp_base, &err)) {
    rc = app_fail(&err);
    goto done;
  }
  char path[4096];
  snprintf(path, sizeof path, "%s/errors.tsv", out);
  if (mocap_compare_write(cmp, path, &err)) {
    rc = app_fail(&err);
    goto done;
  }
  app_info("\njoint-angle error against the truth (deg):\n");
  app_info("  %-10s %-10s %9s %9s   %s\n", "joint", "angle", "RMSE", "max", "gyro-only RMSE");
  for (size_t i = 0; i < cmp->n_columns; ++i) {
    double b = NAN;
    for (size_t j = 0; j < cmp_base->n_columns; ++j)
      if (!strcmp(cmp_base->joint[j], cmp->joint[i]) && !strcmp(cmp_base->angle[j], cmp->angle[i]))
        b = cmp_base->rmse_deg[j];
    app_info("  %-10s %-10s %9.2f %9.2f   %9.2f\n", cmp->joint[i], cmp->angle[i], cmp->rmse_deg[i], cmp->max_deg[i], b);
  }
  app_info("\noutputs: %s/ (recording %s_motion.tsv, truth_*.tsv, joint_angles.tsv, segments.tsv,\n"
           "         sensors.tsv, gyro_only_joint_angles.tsv, errors.tsv)\n",
           out, stem);
  if (!sum.converged) rc = APP_EXIT_NOT_CONVERGED;
done:
  free(tq);
  free(tt);
  mocap_compare_result_destroy(&cmp);
  mocap_compare_result_destroy(&cmp_base);
  mocap_table_destroy(&ja);
  mocap_table_destroy(&seg);
  mocap_table_destroy(&sen);
  mocap_table_destroy(&base);
  mocap_table_destroy(&truth);
  mocap_estimator_destroy(&est);
  mocap_sim_destroy(&res);
  mocap_body_destroy(&body);
  return rc;
}
