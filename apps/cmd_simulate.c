/* cmd_simulate.c: `mocap simulate`, a Motion-BIDS recording and its ground
 * truth from the simulator's motion plan (libmocap sim module). */
#define _GNU_SOURCE
#include <ctype.h>
#include <getopt.h>
#include <stdlib.h>
#include <string.h>

#include "app.h"

static void help(void) {
  printf(
      "usage: mocap simulate --body FILE --out DIR [options]\n\n"
      "Simulates IMU data of a body model performing a motion, and its ground truth.\n\n"
      "  --body FILE         body file, or a bundled model name (lower_body, full_body)\n"
      "  --motion M          walk | jog | squat | static | sit-to-stand | mixed (default walk)\n"
      "  --duration S        seconds, including the standing phase (default 10)\n"
      "  --imu-rate HZ       output rate (default 100)\n"
      "  --device-rate HZ    simulate the IMU at HZ (an integer multiple of --imu-rate, e.g.\n"
      "                      %g) and output strapdown increments (DELTAQ/DELTAV) per output\n"
      "                      period with ACC = dv/T, GYR = Log(dq)/T; 0 = direct sampling\n"
      "                      (default 0)\n"
      "  --seed N            random seed (default 1); same seed, same bits\n"
      "  --noise N           mtw | none (default mtw): MTw-class noise, biases, wobble\n"
      "  --gyro-bias-rw X    gyroscope bias random walk, rad/s/sqrt(s) (default 0)\n"
      "  --standing S        standing still phase at the start, >= 2 (default %.1f)\n"
      "  --no-still-start    start in the middle of the first motion (no still phase at t = 0)\n"
      "  --mounting M        template | random (default template): random turns each sensor\n"
      "                      about its segment's long axis, tilts it up to 30 deg and puts it\n"
      "                      on the segment's surface; the true mountings go to truth_body.json\n"
      "  --fault S:T0:T1:K   sensor S stuck (K = constant) or saturated (K = saturate) from T0\n"
      "                      to T1 s; repeatable (up to %d)\n"
      "  --stem NAME         BIDS stem (default sub-sim_task-<motion>_tracksys-imu)\n"
      "  --out DIR           output folder (created)\n"
      "  -q, -v              quiet, verbose\n\n"
      "Writes DIR/<stem>_motion.tsv, _channels.tsv, _motion.json and the truth:\n"
      "DIR/truth_segments.tsv, truth_joint_angles.tsv, truth_sensors.tsv, truth_bias.tsv,\n"
      "truth_body.json, truth_contacts.tsv (planted feet), truth_gyro_bias.tsv (with a bias\n"
      "random walk), truth_faults.tsv (with faults). See docs/simulator.md.\n",
      MOCAP_SIM_DEVICE_RATE_HZ, MOCAP_SIM_DEFAULT_STANDING_S, MOCAP_SIM_MAX_FAULTS);
}

int cmd_simulate(int argc, char **argv) {
  static const struct option longopts[] = {
      {"body", required_argument, 0, 'b'},        {"motion", required_argument, 0, 'm'},
      {"duration", required_argument, 0, 'd'},    {"imu-rate", required_argument, 0, 'r'},
      {"seed", required_argument, 0, 's'},        {"noise", required_argument, 0, 'n'},
      {"standing", required_argument, 0, 'S'},    {"stem", required_argument, 0, 't'},
      {"out", required_argument, 0, 'o'},         {"device-rate", required_argument, 0, 'D'},
      {"no-still-start", no_argument, 0, 'N'},    {"mounting", required_argument, 0, 'M'},
      {"fault", required_argument, 0, 'F'},       {"gyro-bias-rw", required_argument, 0, 'W'},
      APP_COMMON_LONGOPTS,                        {0, 0, 0, 0}};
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
    mocap_error ferr;
    switch (c) {
      case 'b': body_arg = optarg; break;
      case 'o': out = optarg; break;
      case 't': stem = optarg; break;
      case 'm': {
        int m = mocap_sim_motion_parse(optarg);
        if (m < 0)
          return app_usage("simulate", "--motion: unknown motion '%s' (walk, jog, squat, static, sit-to-stand, mixed)", optarg);
        opt.motion = (mocap_sim_motion)m;
        break;
      }
      case 'M': {
        int m = mocap_sim_mounting_parse(optarg);
        if (m < 0) return app_usage("simulate", "--mounting: unknown mounting '%s' (template, random)", optarg);
        opt.mounting = (mocap_sim_mounting)m;
        break;
      }
      case 'd':
        if (app_parse_positive("simulate", "--duration", "seconds", optarg, &opt.duration_s)) return APP_EXIT_USAGE;
        break;
      case 'r':
        if (app_parse_positive("simulate", "--imu-rate", "a rate in Hz", optarg, &opt.imu_rate_hz)) return APP_EXIT_USAGE;
        break;
      case 'D':
        if (app_parse_double(optarg, &opt.device_rate_hz) || opt.device_rate_hz < 0.0)
          return app_usage("simulate", "--device-rate: expected a rate in Hz (0 = off), got '%s'", optarg);
        break;
      case 'W':
        if (app_parse_double(optarg, &opt.gyro_bias_rw) || opt.gyro_bias_rw < 0.0)
          return app_usage("simulate", "--gyro-bias-rw: expected rad/s/sqrt(s) >= 0, got '%s'", optarg);
        break;
      case 'N': opt.no_still_start = 1; break;
      case 'F':
        if (opt.n_faults >= MOCAP_SIM_MAX_FAULTS)
          return app_usage("simulate", "--fault: at most %d faults", MOCAP_SIM_MAX_FAULTS);
        if (mocap_sim_fault_parse(optarg, &opt.faults[opt.n_faults], &ferr) != MOCAP_OK)
          return app_usage("simulate", "--fault: %s", ferr.msg);
        opt.n_faults++;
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
  for (size_t i = 0; i < opt.n_faults; ++i)
    if (mocap_body_find_sensor(body, opt.faults[i].sensor) < 0) {
      int rc = app_usage("simulate", "--fault: body '%s' has no sensor '%s'", body->name, opt.faults[i].sensor);
      mocap_body_destroy(&body);
      return rc;
    }

  char stem_buf[256];
  if (!stem) {
    /* BIDS labels are alphanumeric: "sit-to-stand" becomes "sittostand". */
    char label[64];
    size_t n = 0;
    for (const char *p = mocap_sim_motion_name(opt.motion); *p && n + 1 < sizeof label; ++p)
      if (isalnum((unsigned char)*p)) label[n++] = *p;
    label[n] = '\0';
    snprintf(stem_buf, sizeof stem_buf, "sub-sim_task-%s_tracksys-imu", label);
    stem = stem_buf;
  }
  mocap_sim_result *res = NULL;
  int rc = APP_EXIT_OK;
  double t0 = app_now();
  if (mocap_sim_run(body, &opt, &res, &err) != MOCAP_OK || app_mkdir_p(out, &err) != MOCAP_OK ||
      mocap_sim_write(res, body, out, stem, &err) != MOCAP_OK) {
    rc = app_fail(&err);
  } else {
    app_info("simulated %s: %s, %.2f s at %g Hz%s, %zu sensors, noise %s, mounting %s, seed %llu (%.1f s)\n",
             body->name, mocap_sim_motion_name(opt.motion), (double)(res->n_samples - 1) / opt.imu_rate_hz,
             opt.imu_rate_hz, opt.device_rate_hz > 0.0 ? " (device increments)" : "", res->n_sensors,
             opt.noise == MOCAP_SIM_NOISE_MTW ? "mtw" : "none", mocap_sim_mounting_name(opt.mounting),
             (unsigned long long)opt.seed, app_now() - t0);
    if (opt.no_still_start) app_info("no still phase at the start\n");
    for (size_t i = 0; i < opt.n_faults; ++i)
      app_info("fault: %s %s from %g to %g s\n", opt.faults[i].sensor,
               mocap_sim_fault_kind_name(opt.faults[i].kind), opt.faults[i].t0, opt.faults[i].t1);
    app_info("recording: %s/%s_motion.tsv\ntruth:     %s/truth_*.tsv, %s/truth_body.json\n", out, stem, out, out);
  }
  mocap_sim_destroy(&res);
  mocap_body_destroy(&body);
  return rc;
}
