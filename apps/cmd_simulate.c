/* cmd_simulate.c: `mocap simulate`, a Motion-BIDS recording and its ground
 * truth from the kinematic gait model (libmocap sim module). */
#define _GNU_SOURCE
#include <getopt.h>
#include <stdlib.h>
#include <string.h>

#include "app.h"

static void help(void) {
  printf(
      "usage: mocap simulate --body FILE --out DIR [options]\n\n"
      "Simulates IMU data of a body model performing a motion, and its ground truth.\n\n"
      "  --body FILE       body file, or a bundled model name (lower_body, full_body)\n"
      "  --motion M        walk | jog | squat | static (default walk)\n"
      "  --duration S      seconds, including the standing phase (default 10)\n"
      "  --imu-rate HZ     IMU sampling rate (default 100)\n"
      "  --seed N          random seed (default 1); same seed, same bits\n"
      "  --noise N         mtw | none (default mtw): MTw-class noise, biases, wobble\n"
      "  --standing S      standing still phase at the start, >= 2 (default %.1f)\n"
      "  --stem NAME       BIDS stem (default sub-sim_task-<motion>_tracksys-imu)\n"
      "  --out DIR         output folder (created)\n"
      "  -q, -v            quiet, verbose\n\n"
      "Writes DIR/<stem>_motion.tsv, _channels.tsv, _motion.json and\n"
      "DIR/truth_segments.tsv, truth_joint_angles.tsv, truth_sensors.tsv, truth_bias.tsv.\n",
      MOCAP_SIM_DEFAULT_STANDING_S);
}

int cmd_simulate(int argc, char **argv) {
  static const struct option longopts[] = {
      {"body", required_argument, 0, 'b'},     {"motion", required_argument, 0, 'm'},
      {"duration", required_argument, 0, 'd'}, {"imu-rate", required_argument, 0, 'r'},
      {"seed", required_argument, 0, 's'},     {"noise", required_argument, 0, 'n'},
      {"standing", required_argument, 0, 'S'}, {"stem", required_argument, 0, 't'},
      {"out", required_argument, 0, 'o'},      APP_COMMON_LONGOPTS,
      {0, 0, 0, 0}};
  const char *body_arg = NULL, *out = NULL, *stem = NULL;
  mocap_sim_options opt = mocap_sim_options_default();
  opt.duration_s = 10.0;
  opt.imu_rate_hz = 100.0;
  opt.noise = MOCAP_SIM_NOISE_MTW;
  opt.seed = 1;
  int c;
  optind = 1;
  opterr = 0;
  while ((c = getopt_long(argc, argv, ":hqv", longopts, NULL)) != -1) {
    unsigned long long u;
    switch (c) {
      case 'b': body_arg = optarg; break;
      case 'o': out = optarg; break;
      case 't': stem = optarg; break;
      case 'm': {
        int m = mocap_sim_motion_parse(optarg);
        if (m < 0) return app_usage("simulate", "--motion: unknown motion '%s' (walk, jog, squat, static)", optarg);
        opt.motion = (mocap_sim_motion)m;
        break;
      }
      case 'd':
        if (app_parse_positive("simulate", "--duration", "seconds", optarg, &opt.duration_s)) return APP_EXIT_USAGE;
        break;
      case 'r':
        if (app_parse_positive("simulate", "--imu-rate", "a rate in Hz", optarg, &opt.imu_rate_hz)) return APP_EXIT_USAGE;
        break;
      case 'S':
        if (app_parse_double(optarg, &opt.standing_s))
          return app_usage("simulate", "--standing: expected seconds, got '%s'", optarg);
        break;
      case 's':
        if (app_parse_u64(optarg, &u)) return app_usage("simulate", "--seed: expected a whole number >= 0, got '%s'", optarg);
        opt.seed = (uint64_t)u;
        break;
      case 'n':
        if (!strcmp(optarg, "mtw")) opt.noise = MOCAP_SIM_NOISE_MTW;
        else if (!strcmp(optarg, "none")) opt.noise = MOCAP_SIM_NOISE_NONE;
        else return app_usage("simulate", "--noise: unknown noise model '%s' (mtw, none)", optarg);
        break;
      APP_COMMON_CASES("simulate", help)
    }
  }
  if (optind < argc) return app_usage("simulate", "unexpected argument '%s'", argv[optind]);
  if (!body_arg) return app_usage("simulate", "--body is required");
  if (!out) return app_usage("simulate", "--out is required");

  mocap_error err;
  mocap_error_clear(&err);
  if (mocap_sim_options_validate(&opt, &err) != MOCAP_OK) return app_usage("simulate", "%s", err.msg);
  mocap_body *body = app_load_body(body_arg);
  if (!body) return APP_EXIT_INPUT;

  char stem_buf[256];
  if (!stem) {
    snprintf(stem_buf, sizeof stem_buf, "sub-sim_task-%s_tracksys-imu", mocap_sim_motion_name(opt.motion));
    stem = stem_buf;
  }
  mocap_sim_result *res = NULL;
  int rc = APP_EXIT_OK;
  if (mocap_sim_run(body, &opt, &res, &err) != MOCAP_OK || app_mkdir_p(out, &err) != MOCAP_OK ||
      mocap_sim_write(res, body, out, stem, &err) != MOCAP_OK) {
    rc = app_fail(&err);
  } else {
    app_info("simulated %s: %s, %.2f s at %g Hz, %zu sensors, noise %s, seed %llu\n",
             body->name, mocap_sim_motion_name(opt.motion), (double)(res->n_samples - 1) / opt.imu_rate_hz,
             opt.imu_rate_hz, res->n_sensors, opt.noise == MOCAP_SIM_NOISE_MTW ? "mtw" : "none",
             (unsigned long long)opt.seed);
    app_info("recording: %s/%s_motion.tsv\ntruth:     %s/truth_*.tsv\n", out, stem, out);
  }
  mocap_sim_destroy(&res);
  mocap_body_destroy(&body);
  return rc;
}
