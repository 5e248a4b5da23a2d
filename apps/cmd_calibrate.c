/* cmd_calibrate.c: `mocap calibrate`, a calibrated body file (sensor
 * orientations and offsets, segment lengths) from a recording with a still
 * phase (libmocap calib module), and its report DIR/calibration.json. */
#define _GNU_SOURCE
#include <getopt.h>
#include <libgen.h>
#include <stdarg.h>
#include <stdlib.h>
#include <string.h>

#include "app.h"

static void help(void) {
  printf(
      "usage: mocap calibrate --body TEMPLATE --recording X_motion.tsv --out BODY.json [options]\n\n"
      "Calibrates the sensor-to-segment orientations and sensor offsets of a body file\n"
      "from a recording that stands still in the N-pose and then moves (docs/calibration.md).\n\n"
      "  --body FILE            template body file or bundled model name\n"
      "  --recording FILE       Motion-BIDS recording (_motion.tsv)\n"
      "  --out BODY.json        the calibrated body file; the report goes next to it\n"
      "                         (calibration.json in the same folder)\n"
      "  --still T0:T1          the still phase, s from the first sample (default: detected,\n"
      "                         the longest >= %g s where every gyroscope norm < %g rad/s and\n"
      "                         accelerometer variance < %g (m/s^2)^2 over %g s windows;\n"
      "                         without one the quietest %g s stands in, with a warning)\n"
      "  --require-still        no still phase is an error (exit 1) instead\n"
      "  --height M             body height: joint offsets scaled from the template's %g m\n"
      "  --joint-centres FILE   Motion-BIDS recording with POS channels of joint centres\n"
      "                         (r_hip, r_knee, r_ankle, ...): segment lengths from them\n"
      "  --pose P               the pose of the still phase: npose (default; the only one)\n"
      "  --no-functional        headings from the magnetometer, offsets from the template\n"
      "  -q, -v                 quiet, verbose\n",
      MOCAP_CALIB_DEFAULT_STILL_MIN_S, MOCAP_CALIB_DEFAULT_STILL_GYRO_MAX, MOCAP_CALIB_DEFAULT_STILL_ACC_VAR_MAX,
      MOCAP_CALIB_DEFAULT_STILL_WINDOW_S, MOCAP_CALIB_DEFAULT_STILL_MIN_S, MOCAP_CALIB_DEFAULT_TEMPLATE_HEIGHT_M);
}

/* -v: the library's progress lines on stderr. */
static void log_line(void *user, const char *fmt, ...) {
  (void)user;
  va_list ap;
  va_start(ap, fmt);
  fprintf(stderr, "  ");
  vfprintf(stderr, fmt, ap);
  fprintf(stderr, "\n");
  va_end(ap);
}

/* "T0:T1" -> two numbers. */
static int parse_range(const char *s, double *t0, double *t1) {
  const char *c = strchr(s, ':');
  if (!c || c == s || !c[1]) return -1;
  char a[64];
  size_t n = (size_t)(c - s);
  if (n >= sizeof a) return -1;
  memcpy(a, s, n);
  a[n] = 0;
  return app_parse_double(a, t0) || app_parse_double(c + 1, t1) ? -1 : 0;
}

int cmd_calibrate(int argc, char **argv) {
  static const struct option longopts[] = {
      {"body", required_argument, 0, 'b'},          {"recording", required_argument, 0, 'r'},
      {"out", required_argument, 0, 'o'},           {"still", required_argument, 0, 's'},
      {"height", required_argument, 0, 'H'},        {"joint-centres", required_argument, 0, 'j'},
      {"pose", required_argument, 0, 'p'},          {"no-functional", no_argument, 0, 'n'},
      {"require-still", no_argument, 0, 'R'},
      APP_COMMON_LONGOPTS,                          {0, 0, 0, 0}};
  const char *body_arg = NULL, *rec_arg = NULL, *out = NULL, *jc_arg = NULL;
  mocap_calib_options opt = mocap_calib_options_default();
  int c;
  optind = 1;
  opterr = 0;
  while ((c = getopt_long(argc, argv, ":hqv", longopts, NULL)) != -1) {
    switch (c) {
      case 'b': body_arg = optarg; break;
      case 'r': rec_arg = optarg; break;
      case 'o': out = optarg; break;
      case 'j': jc_arg = optarg; break;
      case 'n': opt.functional = 0; break;
      case 'R': opt.require_still = 1; break;
      case 's':
        if (parse_range(optarg, &opt.still_t0, &opt.still_t1) || opt.still_t0 < 0 || opt.still_t1 <= opt.still_t0)
          return app_usage("calibrate", "--still: expected T0:T1 in seconds with 0 <= T0 < T1, got '%s'", optarg);
        opt.still_given = 1;
        break;
      case 'H':
        if (app_parse_double(optarg, &opt.height_m) || opt.height_m < 0.5 || opt.height_m > 2.5)
          return app_usage("calibrate", "--height: expected a body height in metres (0.5-2.5), got '%s'", optarg);
        break;
      case 'p':
        if (strcmp(optarg, "npose"))
          return app_usage("calibrate", "--pose: unknown pose '%s' (npose)", optarg);
        opt.pose = MOCAP_CALIB_POSE_NPOSE;
        break;
      APP_COMMON_CASES("calibrate", help)
    }
  }
  if (optind < argc) return app_usage("calibrate", "unexpected argument '%s'", argv[optind]);
  if (!body_arg) return app_usage("calibrate", "--body is required");
  if (!rec_arg) return app_usage("calibrate", "--recording is required");
  if (!out) return app_usage("calibrate", "--out is required");
  opt.joint_centres_name = jc_arg;
  if (app_verbosity >= 2) opt.log = log_line;

  mocap_error err;
  mocap_error_clear(&err);
  if (mocap_calib_options_validate(&opt, &err) != MOCAP_OK) return app_usage("calibrate", "%s", err.msg);
  mocap_body *body = NULL;
  mocap_recording *rec = NULL;
  if (app_load_body_recording(body_arg, rec_arg, &body, &rec)) return APP_EXIT_INPUT;
  mocap_channels *jc = NULL;
  mocap_body *cal = NULL;
  mocap_calib_report *rep = NULL;
  int rc = APP_EXIT_OK;
  char dir[4096], report[4200];
  snprintf(dir, sizeof dir, "%s", out);
  snprintf(report, sizeof report, "%s/calibration.json", dirname(dir));

  /* Both files are written into <out>.tmp-<pid>/ (created now, so an
   * unwritable --out fails before the work) and renamed into place, the
   * report first and the body last. */
  app_output o;
  char tmp_body[8400], tmp_report[8400];
  const char *const finals[2] = {report, out};
  if (app_output_begin_files(&o, out, &err) != MOCAP_OK) {
    rc = app_fail(&err);
    goto done;
  }
  app_output_path(&o, out, tmp_body, sizeof tmp_body);
  app_output_path(&o, report, tmp_report, sizeof tmp_report);
  if ((jc_arg && mocap_channels_load(jc_arg, &jc, &err) != MOCAP_OK) ||
      mocap_calib_run(body, rec, jc, &opt, &cal, &rep, &err) != MOCAP_OK ||
      mocap_body_save(cal, tmp_body, &err) != MOCAP_OK || mocap_calib_report_write(rep, cal, tmp_report, &err) != MOCAP_OK ||
      app_output_commit(&o, finals, 2, &err) != MOCAP_OK) {
    app_output_abort(&o);
    rc = app_fail(&err);
    goto done;
  }
  for (size_t i = 0; i < rec->n_ignored; ++i)
    app_info("note: tracked point '%s' is not a sensor of the body; ignored\n", rec->ignored[i]);
  if (rep->still_quiet)
    fprintf(stderr,
            "mocap: warning: %s: no still phase: the quietest %.2f s (%.2f-%.2f s, mean gyroscope norm up to %.2f "
            "rad/s) stands in for the N-pose; the orientations are uncertain (%.0f deg), for the solve to estimate\n",
            rec_arg, rep->still_t1 - rep->still_t0 + 1.0 / rec->rate_hz, rep->still_t0, rep->still_t1,
            rep->still_quiet_gyro, MOCAP_CALIB_SIGMA_ORI_QUIET * MOCAP_RAD2DEG);
  app_info("still phase: %.2f-%.2f s (%s), %zu samples; motion used: %.1f s\n", rep->still_t0, rep->still_t1,
           rep->still_quiet ? "none: the quietest window" : rep->still_detected ? "detected" : "given",
           rep->still_samples, rep->motion_s);
  if (rep->length_scale != 1.0) app_info("joint offsets scaled by %.4f (height %.3f m)\n", rep->length_scale, opt.height_m);
  if (rep->lengths_from_joint_centres)
    app_info("%d joint lengths from the joint centres of %s\n", rep->lengths_from_joint_centres, jc_arg);
  app_info("%-18s %-12s %-22s %9s %9s %9s %9s %-8s %s\n", "sensor", "heading", "from", "still", "axis rms",
           "pos rms", "changed", "offset", "offset (m, segment frame)");
  app_info("%-18s %-12s %-22s %9s %9s %9s %9s %-8s\n", "", "", "", "m/s^2", "rad/s", "m/s^2", "deg", "from");
  for (size_t s = 0; s < rep->n_sensors; s++) {
    const mocap_calib_sensor_report *r = &rep->sensors[s];
    app_info("%-18s %-12s %-22s %9.4f %9.4f %9.4f %9.2f %-8s [%.4f, %.4f, %.4f]\n", cal->sensors[s].name,
             mocap_calib_heading_name(r->heading), r->heading_joints[0] ? r->heading_joints : "-",
             r->still_residual, r->axis_rms, r->position_rms, r->change_deg,
             r->offset_functional ? r->offset_joints : "template", r->offset[0], r->offset[1], r->offset[2]);
  }
  for (size_t s = 0; s < rep->n_sensors; s++) {
    const mocap_calib_sensor_report *r = &rep->sensors[s];
    if (r->offset_refused)
      fprintf(stderr, "mocap: warning: %s: sensor '%s': the joint-position fit put it %.3f m from its segment's axis, "
                      "beyond the segment's radius plus %.2f m (%.3f m): refused, the template's offset kept\n",
              rec_arg, cal->sensors[s].name, r->offset_axis_distance, MOCAP_CALIB_OFFSET_MARGIN, r->offset_limit);
    if (r->poor_fit)
      fprintf(stderr, "mocap: warning: %s: sensor '%s': joint-position fit residual %.2f m/s^2, far above noise (%.1f): "
                      "its calibration is uncertain (standard deviations doubled)\n",
              rec_arg, cal->sensors[s].name, r->position_rms, MOCAP_CALIB_POSITION_RMS_MAX);
  }
  app_info("body:   %s\nreport: %s\n", out, report);

done:
  mocap_calib_report_destroy(&rep);
  mocap_body_destroy(&cal);
  mocap_channels_destroy(&jc);
  mocap_recording_destroy(&rec);
  mocap_body_destroy(&body);
  return rc;
}
