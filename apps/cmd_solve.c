/* cmd_solve.c: `mocap solve`, the MAP estimate of a recording: joint angles,
 * segment and sensor poses, and a summary. The options are parsed here; the
 * work is the job of solve_job.c, which `mocap batch` runs too. */
#define _GNU_SOURCE
#include <getopt.h>
#include <string.h>
#include <unistd.h>

#include "app.h"
#include "solve_job.h"
#include "solver_options.h"

static void help(void) {
  printf(
      "usage: mocap solve --body FILE --recording X_motion.tsv --out DIR [options]\n\n"
      "Estimates the motion of the body from the recording (Kok, Hol & Schon 2014).\n\n"
      "  --body FILE          body file or bundled model name\n"
      "  --recording FILE     Motion-BIDS recording (_motion.tsv)\n"
      "  --solver S           gn (default) | ceres-al | ceres-penalty (docs/ceres.md)\n"
      "  --noise FILE         noise parameters (JSON; docs/model.md), default MTw-class\n"
      "  --no-hinge           drop the hinge term (eq. 5)\n"
      "  --no-mean-acc        drop the mean-acceleration model (section 4.2)\n"
      "  --init I             kinematic (default) | zero (the paper's)\n"
      "  --imu-input W        auto (default: the device increments DELTAQ/DELTAV when the\n"
      "                       recording has them) | increments | raw (acc/gyr)\n"
      "  --no-still           no zero-velocity and zero-rate priors in the detected still phases\n"
      "  --no-stance          no zero-velocity priors on the feet in their detected stance phases\n"
      "  --magnetometer       the magnetometer term at every step, with a robust loss (needs MAGN)\n"
      "  --self-calibration M auto (default: on when the body states an uncertain calibration, as\n"
      "                       `mocap calibrate` writes it) | fixed | rotation | rotation+offset\n"
      "  --fix-calibration    the same as --self-calibration fixed\n"
      "  --out DIR            output folder (created)\n"
      "  --uncertainty        also DIR/joint_angles_std.tsv, each angle's posterior standard deviation\n"
      "                       (deg; gn only; docs/solver.md)\n"
      "  --frame F            frame of the poses: root (default), first-pose, reference-aligned\n"
      "  --reference FILE     pose table (z up) that --frame reference-aligned fits to (docs/outputs.md)\n"
      "  -q, -v               quiet, verbose\n\n"
      "Solver options:\n");
  app_solver_options_help();
  printf(
      "\n"
      "Writes DIR/joint_angles.tsv, segments.tsv, sensors.tsv (with velocities), biases.tsv and\n"
      "summary.json (with what was detected in the recording and which priors it supports),\n"
      "DIR/body.json with the estimated calibration when self-calibration is on, and\n"
      "DIR/joint_angles_std.tsv with --uncertainty.\n"
      "Exit status 3 when the solver does not converge (outputs are still written).\n");
}

int cmd_solve(int argc, char **argv) {
  static const struct option longopts[] = {{"body", required_argument, 0, 'b'},
                                           {"recording", required_argument, 0, 'r'},
                                           {"solver", required_argument, 0, 's'},
                                           {"noise", required_argument, 0, 'n'},
                                           {"no-hinge", no_argument, 0, 'H'},
                                           {"no-mean-acc", no_argument, 0, 'M'},
                                           {"init", required_argument, 0, 'i'},
                                           {"imu-input", required_argument, 0, 'W'},
                                           {"no-still", no_argument, 0, 'S'},
                                           {"no-stance", no_argument, 0, 'P'},
                                           {"magnetometer", no_argument, 0, 'G'},
                                           {"self-calibration", required_argument, 0, 'A'},
                                           {"fix-calibration", no_argument, 0, 'X'},
                                           {"out", required_argument, 0, 'o'},
                                           APP_SOLVER_LONGOPTS,
                                           APP_SOLVE_OUTPUTS_LONGOPTS,
                                           {"uncertainty", no_argument, 0, 'U'},
                                           APP_COMMON_LONGOPTS,
                                           {0, 0, 0, 0}};
  const char *body_arg = NULL, *rec_arg = NULL, *out = NULL, *noise_arg = NULL;
  int uncertainty = 0;
  app_solve_settings set = app_solve_settings_default();
  app_solver_flags flags = {0};
  int c;
  optind = 1;
  opterr = 0;
  /* The Gauss-Newton's threads are its own (--threads); OpenBLAS and
   * CHOLMOD run single-threaded under them (docs/solver.md, "Threads"). */
  app_single_threaded_libraries(argc, argv);
  app_solve_outputs outs = {APP_FRAME_ROOT, NULL};
  while ((c = getopt_long(argc, argv, ":hqv", longopts, NULL)) != -1) {
    int src = app_solver_option("solve", c, optarg, &set, &flags);
    if (src > 0) return src;
    if (src == 0) continue;
    int oc = app_solve_outputs_option(&outs, c, optarg);
    if (oc) {
      if (oc < 0) return APP_EXIT_USAGE;
      continue;
    }
    switch (c) {
      case 'b': body_arg = optarg; break;
      case 'r': rec_arg = optarg; break;
      case 'o': out = optarg; break;
      case 'U': uncertainty = 1; break;
      case 'n': noise_arg = optarg; break;
      case 's':
        if (app_solve_settings_set_solver(&set, optarg))
          return app_usage("solve", "--solver: unknown solver '%s' (gn, ceres-al, ceres-penalty)", optarg);
        break;
      case 'H': set.eo.use_hinge = 0; break;
      case 'M': set.eo.use_mean_acc = 0; break;
      case 'S': set.eo.use_still = 0; break;
      case 'P': set.eo.use_stance = 0; break;
      case 'G': set.eo.use_magnetometer = 1; break;
      case 'X': set.eo.self_calibration = MOCAP_SELFCAL_FIXED; break;
      case 'A':
        if (!strcmp(optarg, "auto")) set.eo.self_calibration = MOCAP_SELFCAL_AUTO;
        else if (!strcmp(optarg, "fixed")) set.eo.self_calibration = MOCAP_SELFCAL_FIXED;
        else if (!strcmp(optarg, "rotation")) set.eo.self_calibration = MOCAP_SELFCAL_ROTATION;
        else if (!strcmp(optarg, "rotation+offset")) set.eo.self_calibration = MOCAP_SELFCAL_ROTATION_OFFSET;
        else return app_usage("solve", "--self-calibration: unknown '%s' (auto, fixed, rotation, rotation+offset)", optarg);
        break;
      case 'i':
        if (!strcmp(optarg, "kinematic")) set.eo.init = MOCAP_INIT_KINEMATIC;
        else if (!strcmp(optarg, "zero")) set.eo.init = MOCAP_INIT_ZERO;
        else return app_usage("solve", "--init: unknown '%s' (kinematic, zero)", optarg);
        break;
      case 'W':
        if (strcmp(optarg, "auto") == 0) set.eo.imu_input = MOCAP_IMU_INPUT_AUTO;
        else if (strcmp(optarg, "increments") == 0) set.eo.imu_input = MOCAP_IMU_INPUT_INCREMENTS;
        else if (strcmp(optarg, "raw") == 0) set.eo.imu_input = MOCAP_IMU_INPUT_RAW;
        else return app_usage("solve", "--imu-input: unknown '%s' (auto, increments, raw)", optarg);
        break;
      APP_COMMON_CASES("solve", help)
    }
  }
  if (optind < argc) return app_usage("solve", "unexpected argument '%s'", argv[optind]);
  if (!body_arg) return app_usage("solve", "--body is required");
  if (!rec_arg) return app_usage("solve", "--recording is required");
  if (!out) return app_usage("solve", "--out is required");
  int frc = app_solver_flags_check("solve", &flags, app_solver_mask(set.solver));
  if (frc) return frc;
  if (app_solve_outputs_check(&outs)) return APP_EXIT_USAGE;

  mocap_error err;
  mocap_error_clear(&err);
  int orc = app_estimator_options(&set.eo, noise_arg, "solve");
  if (orc) return orc;
  const int use_ceres = strcmp(set.solver, "gn") != 0;
  if (uncertainty && use_ceres) return app_usage("solve", "--uncertainty: needs --solver gn (got %s)", set.solver);
  app_solve_settings_derive(&set);
  /* Ceres warnings with -v. */
  set.co.verbosity = app_verbosity > 1 ? 1 : 0;
  if (use_ceres && mocap_ceres_options_validate(&set.co, &err) != MOCAP_OK) return app_usage("solve", "%s", err.msg);
  /* All or nothing: the job writes into <out>.tmp-<pid>/, which replaces
   * --out once it is complete (created now, so an unwritable --out fails
   * before the solve). */
  app_output o;
  if (app_output_begin_dir(&o, out, &err)) return app_fail(&err);
  app_solve_job job;
  memset(&job, 0, sizeof job);
  job.body_path = app_model_path(body_arg);
  job.body_display = body_arg;
  job.recording = rec_arg;
  job.settings = &set;
  job.out = o.tmp;
  job.outputs = &outs;
  job.print_progress = (app_verbosity > 0 && isatty(STDERR_FILENO)) || app_verbosity > 1;
  job.print_info = 1;
  job.uncertainty = uncertainty;
  app_solve_result res;
  int rc = app_solve_job_run(&job, &res);
  if (rc == APP_EXIT_INPUT) {
    app_output_abort(&o);
    fprintf(stderr, "mocap: %s\n", res.message);
    return rc;
  }
  static const char *const owned[7] = {"joint_angles.tsv", "segments.tsv", "sensors.tsv", "summary.json", "body.json",
                                       "biases.tsv", "joint_angles_std.tsv"};
  if (app_output_commit(&o, owned, 7, &err)) return app_fail(&err);
  app_info("%s: %s after %d iterations (%s), cost %.6g, max joint gap %.2e m, %.3f s (+%.3f s setup)\n", set.solver,
           res.converged ? "converged" : "NOT converged", res.iterations, res.solver_message, res.final_cost,
           res.max_violation, res.wall_time_s, res.setup_s);
  app_info("outputs: %s/{joint_angles,segments,sensors,biases}.tsv, %s/summary.json\n", out, out);
  return rc;
}
