/* cmd_demo.c: `mocap demo`, the README's main job on the bundled default:
 * simulate a walk with the lower-body model, pre-integrate every sensor at the
 * optimisation rate, and report how far each sensor alone drifts by dead
 * reckoning, the drift the estimator exists to remove. */
#define _GNU_SOURCE
#include <getopt.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "app.h"

static void help(void) {
  printf(
      "usage: mocap demo [--out DIR] [--duration S] [--rate HZ] [--seed N]\n\n"
      "Simulates a walk of the bundled lower-body model (MTw-class noise), writes the\n"
      "recording and its truth to DIR (default out/demo), pre-integrates every sensor\n"
      "at the optimisation rate (default 30 Hz) and prints, per sensor, how far dead\n"
      "reckoning from the true initial state drifts from the truth.\n");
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
  double rate = 30.0;
  mocap_sim_options so = mocap_sim_options_default();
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
        if (app_parse_double(optarg, &so.duration_s) || so.duration_s <= 0)
          return app_usage("demo", "--duration: expected seconds > 0, got '%s'", optarg);
        break;
      case 'r':
        if (app_parse_double(optarg, &rate) || rate <= 0)
          return app_usage("demo", "--rate: expected a rate in Hz > 0, got '%s'", optarg);
        break;
      case 's':
        if (app_parse_u64(optarg, &u)) return app_usage("demo", "--seed: expected a whole number, got '%s'", optarg);
        so.seed = (uint64_t)u;
        break;
      case 'h': help(); return APP_EXIT_OK;
      case 'q': app_verbosity = 0; break;
      case 'v': app_verbosity = 2; break;
      case ':': return app_usage("demo", "option '%s' needs a value", argv[optind - 1]);
      default: return app_usage("demo", "unknown option '%s'", argv[optind - 1]);
    }
  }
  if (optind < argc) return app_usage("demo", "unexpected argument '%s'", argv[optind]);

  mocap_error err;
  mocap_error_clear(&err);
  if (mocap_sim_options_validate(&so, &err) != MOCAP_OK) return app_usage("demo", "%s", err.msg);
  if (mocap_preint_ratio(so.imu_rate_hz, rate, &err) == 0) return app_usage("demo", "--rate: %s", err.msg);
  mocap_body *body = app_load_body(body_arg);
  if (!body) return APP_EXIT_INPUT;
  mocap_sim_result *res = NULL;
  int rc = APP_EXIT_OK;
  const char *stem = "sub-sim_task-walk_tracksys-imu";
  if (mocap_sim_run(body, &so, &res, &err) != MOCAP_OK || app_mkdir_p(out, &err) != MOCAP_OK ||
      mocap_sim_write(res, body, out, stem, &err) != MOCAP_OK) {
    rc = app_fail(&err);
    goto done;
  }
  mocap_preint_options po = mocap_preint_options_default();
  po.imu_rate_hz = so.imu_rate_hz;
  po.opt_rate_hz = rate;
  if (mocap_preint_options_validate(&po, &err) != MOCAP_OK) {
    rc = app_usage("demo", "%s", err.msg);
    goto done;
  }
  const mocap_recording *rec = res->rec;
  app_info("libmocap demo: %s walking %.1f s, IMU %g Hz, noise mtw, seed %llu\n", body->name, so.duration_s,
         so.imu_rate_hz, (unsigned long long)so.seed);
  app_info("pre-integrated at %g Hz; dead reckoning of each sensor alone from the true initial state:\n", rate);
  app_info("  %-18s %9s %14s %14s\n", "sensor", "intervals", "orient. err deg", "position err m");
  for (size_t s = 0; s < rec->n_sensors; ++s) {
    mocap_preint *pi = NULL;
    if (mocap_preint_compute(&po, MOCAP_REC_GYR(rec, s, 0), MOCAP_REC_ACC(rec, s, 0), rec->n_samples, &pi, &err) !=
        MOCAP_OK) {
      rc = app_fail(&err);
      goto done;
    }
    size_t n = pi->n_intervals + 1, ns = res->n_sensors;
    double *pos = malloc(n * 3 * sizeof *pos), *quat = malloc(n * 4 * sizeof *quat);
    mocap_preint_chain(pi, &res->sensor_pos[3 * s], &res->sensor_vel[3 * s], &res->sensor_quat[4 * s], pos, NULL,
                       quat);
    size_t last = pi->n_intervals, k = last * pi->k;
    double d[3];
    mocap_vec3_sub(&pos[3 * last], &res->sensor_pos[(k * ns + s) * 3], d);
    double ang = mocap_quat_angle_between(&quat[4 * last], &res->sensor_quat[(k * ns + s) * 4]);
    app_info("  %-18s %9zu %14.2f %14.2f\n", rec->sensor_names[s], pi->n_intervals, ang * 57.29577951308232,
           mocap_vec3_norm(d));
    free(pos);
    free(quat);
    mocap_preint_destroy(&pi);
  }
  app_info("outputs: %s/%s_motion.tsv (recording), %s/truth_*.tsv (ground truth)\n", out, stem, out);
done:
  mocap_sim_destroy(&res);
  mocap_body_destroy(&body);
  return rc;
}
