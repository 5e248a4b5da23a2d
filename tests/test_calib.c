/* test_calib.c: the calib module (calib.h) and `mocap calibrate`.
 *
 * On simulated walks with known truth (the simulated body is the truth, the
 * template given to the calibration has every sensor rotated by 10-30 deg
 * and moved by up to 5 cm per axis) it measures and asserts how well the
 * sensor orientations and offsets come back, and that `mocap solve` with the
 * calibrated body gives knee angles close to those with the true body. It
 * checks the fall-backs (magnetometer, too little motion), the segment
 * lengths (height, joint centres), the error cases, and runs on the real
 * trial when /work/shared is present. The recordings like ones we have not
 * seen (no still phase, sensors mounted any way) are test_calib_unseen.c. */
#include <check.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "mocap/mocap.h"
#include "calib_util.h"
#include "test_util.h"

/* Accuracy asserted on the 12 s simulated walk (MTw noise with soft-tissue
 * wobble; measured values in docs/calibration.md). */
#define OFFSET_TOL_M 0.075       /* every sensor's offset error (soft-tissue wobble limits it) */
#define OFFSET_MEAN_TOL_M 0.030  /* mean over the sensors */
#define NOISEFREE_ORI_TOL_DEG 2.0
#define NOISEFREE_OFFSET_TOL_M 0.050
/* Magnetometer headings: the simulator turns each sensor's field by 5 deg,
 * which at 67 deg inclination moves the horizontal part by up to
 * 5 / cos 67 = 13 deg; relative to the root's, up to twice that. */
#define MAG_ORI_TOL_DEG 27.0
/* Real trial: knee flexion of `mocap solve` with the calibrated body against
 * the Vicon segment frames, no frame alignment (measured 3.5 / 4.4 deg). */
#define REAL_KNEE_RMSE_TOL_DEG 6.0
#define PERTURB_MIN_DEG 10.0
#define PERTURB_MAX_DEG 30.0
#define PERTURB_OFFSET_M 0.05

/* A small deterministic generator for the perturbations. */
static double rnd(unsigned long long *s) {
  *s = *s * 6364136223846793005ULL + 1442695040888963407ULL;
  return (double)(*s >> 11) / 9007199254740992.0;
}


/* Rotates every sensor by a random 10-30 deg rotation and moves it by up to
 * 5 cm per axis. */
static mocap_body *perturbed(const mocap_body *truth, unsigned long long seed) {
  mocap_body *t = NULL;
  ck_assert_int_eq(mocap_body_copy(truth, &t), MOCAP_OK);
  for (size_t s = 0; s < t->n_sensors; s++) {
    double ax[3] = {rnd(&seed) - 0.5, rnd(&seed) - 0.5, rnd(&seed) - 0.5}, dq[4], q[4];
    mocap_vec3_scale(ax, 1.0 / mocap_vec3_norm(ax), ax);
    double ang = (PERTURB_MIN_DEG + (PERTURB_MAX_DEG - PERTURB_MIN_DEG) * rnd(&seed)) * MOCAP_DEG2RAD;
    mocap_quat_from_axis_angle(ax, ang, dq);
    mocap_quat_mul(t->sensors[s].q_bs, dq, q);
    memcpy(t->sensors[s].q_bs, q, sizeof q);
    for (int i = 0; i < 3; i++) t->sensors[s].offset[i] += PERTURB_OFFSET_M * (2 * rnd(&seed) - 1);
  }
  return t;
}

static mocap_sim_result *simulate(const mocap_body *b, mocap_sim_motion m, mocap_sim_noise noise, double dur) {
  mocap_sim_options o = mocap_sim_options_default();
  o.motion = m;
  o.duration_s = dur;
  o.imu_rate_hz = 120;
  o.noise = noise;
  o.standing_s = 3.0;
  o.seed = 7;
  mocap_sim_result *r = NULL;
  mocap_error err;
  ck_assert_msg(mocap_sim_run(b, &o, &r, &err) == MOCAP_OK, "%s", err.msg);
  return r;
}

START_TEST(test_recovery_walk) {
  mocap_body *truth = load_model("models/lower_body.json");
  mocap_body *tmpl = perturbed(truth, 11);
  mocap_sim_result *r = simulate(truth, MOCAP_SIM_WALK, MOCAP_SIM_NOISE_MTW, 12.0);
  mocap_calib_options o = mocap_calib_options_default();
  mocap_body *cal = NULL;
  mocap_calib_report *rep = NULL;
  calibrate_ok(tmpl, r->rec, NULL, &o, &cal, &rep);
  /* The still phase lies inside the simulated standing phase (3 s). */
  ck_assert(rep->still_detected);
  ck_assert(rep->still_t0 >= 0 && rep->still_t1 <= 3.0 + 0.3 && rep->still_t1 - rep->still_t0 >= 2.0);
  double t_ori, t_off, t_mean, ori, off, mean;
  errors(truth, tmpl, "template (perturbed)", &t_ori, &t_off, &t_mean);
  errors(truth, cal, "calibrated, 12 s walk, MTw noise and wobble", &ori, &off, &mean);
  for (size_t s = 0; s < cal->n_sensors; s++) {
    ck_assert_int_eq(rep->sensors[s].heading, MOCAP_CALIB_HEADING_FUNCTIONAL);
    ck_assert(rep->sensors[s].offset_functional);
  }
  ck_assert(t_ori >= PERTURB_MIN_DEG);
  ck_assert_msg(ori < ORI_TOL_DEG, "orientation error %.2f deg", ori);
  ck_assert_msg(off < OFFSET_TOL_M, "offset error %.1f mm", 1000 * off);
  ck_assert_msg(mean < OFFSET_MEAN_TOL_M && mean < t_mean, "mean offset error %.1f mm (template %.1f)",
                1000 * mean, 1000 * t_mean);
  mocap_calib_report_destroy(&rep);
  mocap_body_destroy(&cal);

  /* Magnetometer-free: the same walk without magnetometer channels, and a
   * template whose sensors are also turned by 120-160 deg about the
   * vertical, so the template cannot tell the axis signs: the walking
   * direction each sensor sees does. */
  mocap_recording *nomag = NULL;
  ck_assert_int_eq(mocap_recording_create(r->rec->n_sensors, r->rec->n_samples, r->rec->rate_hz,
                                          (const char *const *)r->rec->sensor_names, 0, &nomag),
                   MOCAP_OK);
  memcpy(nomag->acc, r->rec->acc, sizeof(double) * 3 * r->rec->n_sensors * r->rec->n_samples);
  memcpy(nomag->gyr, r->rec->gyr, sizeof(double) * 3 * r->rec->n_sensors * r->rec->n_samples);
  unsigned long long seed = 99;
  for (size_t s = 0; s < tmpl->n_sensors; s++) {
    double z[3] = {0, 0, 1}, qz[4], q[4];
    mocap_quat_from_axis_angle(z, (120.0 + 40.0 * rnd(&seed)) * MOCAP_DEG2RAD * (s % 2 ? 1 : -1), qz);
    mocap_quat_mul(qz, tmpl->sensors[s].q_bs, q);
    memcpy(tmpl->sensors[s].q_bs, q, sizeof q);
  }
  calibrate_ok(tmpl, nomag, NULL, &o, &cal, &rep);
  errors(truth, tmpl, "template turned 120-160 deg about the vertical", &t_ori, &t_off, &t_mean);
  errors(truth, cal, "calibrated from it, no magnetometer", &ori, &off, &mean);
  ck_assert(t_ori > 100.0);
  ck_assert_msg(ori < ORI_TOL_DEG, "orientation error %.2f deg", ori);
  for (size_t s = 0; s < cal->n_sensors; s++) ck_assert_int_eq(rep->sensors[s].heading, MOCAP_CALIB_HEADING_FUNCTIONAL);
  mocap_calib_report_destroy(&rep);
  mocap_body_destroy(&cal);
  mocap_recording_destroy(&nomag);
  mocap_sim_destroy(&r);
  mocap_body_destroy(&tmpl);
  mocap_body_destroy(&truth);
}
END_TEST


START_TEST(test_recovery_noise_free) {
  mocap_body *truth = load_model("models/lower_body.json");
  mocap_body *tmpl = perturbed(truth, 5);
  mocap_sim_result *r = simulate(truth, MOCAP_SIM_WALK, MOCAP_SIM_NOISE_NONE, 12.0);
  mocap_calib_options o = mocap_calib_options_default();
  mocap_body *cal = NULL;
  mocap_calib_report *rep = NULL;
  calibrate_ok(tmpl, r->rec, NULL, &o, &cal, &rep);
  double ori, off, mean;
  errors(truth, cal, "calibrated, 12 s walk, no noise", &ori, &off, &mean);
  ck_assert_msg(ori < NOISEFREE_ORI_TOL_DEG, "orientation error %.2f deg", ori);
  ck_assert_msg(off < NOISEFREE_OFFSET_TOL_M, "offset error %.1f mm", 1000 * off);
  {
    double t_ori, t_off, t_mean;
    errors(truth, tmpl, "its template (perturbed)", &t_ori, &t_off, &t_mean);
    ck_assert_msg(mean < 0.5 * t_mean, "mean offset error %.1f mm, template %.1f mm", 1000 * mean, 1000 * t_mean);
  }
  /* The knees are exact hinges in the simulator: the axis fit is exact. */
  int k = mocap_body_find_sensor(truth, "r_lower_leg_imu");
  ck_assert(rep->sensors[k].axis_rms >= 0 && rep->sensors[k].axis_rms < 1e-3);
  mocap_calib_report_destroy(&rep);
  mocap_body_destroy(&cal);
  mocap_sim_destroy(&r);
  mocap_body_destroy(&tmpl);
  mocap_body_destroy(&truth);
}
END_TEST

/* --no-functional and too little motion: headings from the magnetometer,
 * offsets from the template. */
START_TEST(test_magnetometer_fallback) {
  mocap_body *truth = load_model("models/lower_body.json");
  mocap_body *tmpl = perturbed(truth, 3);
  mocap_sim_result *walk = simulate(truth, MOCAP_SIM_WALK, MOCAP_SIM_NOISE_MTW, 8.0);
  mocap_sim_result *still = simulate(truth, MOCAP_SIM_STATIC, MOCAP_SIM_NOISE_MTW, 8.0);
  mocap_calib_options o = mocap_calib_options_default();
  for (int run = 0; run < 2; run++) {
    o.functional = run == 0 ? 0 : 1;
    const mocap_recording *rec = run == 0 ? walk->rec : still->rec;
    mocap_body *cal = NULL;
    mocap_calib_report *rep = NULL;
    calibrate_ok(tmpl, rec, NULL, &o, &cal, &rep);
    double ori, off, mean;
    errors(truth, cal, run == 0 ? "--no-functional (magnetometer)" : "static recording (not enough motion)", &ori,
           &off, &mean);
    /* The root keeps the template's heading (tilt corrected); the others
     * take theirs from the magnetometer relative to it, so they inherit the
     * root's template heading error as well as the 5 deg field error. */
    int root = mocap_body_find_sensor(truth, "pelvis_imu");
    for (size_t s = 0; s < cal->n_sensors; s++) {
      ck_assert_int_eq(rep->sensors[s].heading,
                       (int)s == root ? MOCAP_CALIB_HEADING_TEMPLATE : MOCAP_CALIB_HEADING_MAGNETOMETER);
      ck_assert(!rep->sensors[s].offset_functional);
      for (int i = 0; i < 3; i++) ck_assert(cal->sensors[s].offset[i] == tmpl->sensors[s].offset[i]);
      /* The vertical is always measured: the segment's z is up. */
      double up[3] = {0, 0, 1}, zs[3], zt[3];
      mocap_quat_rotate_inv(cal->sensors[s].q_bs, up, zs);
      mocap_quat_rotate_inv(truth->sensors[s].q_bs, up, zt);
      ck_assert(acos(fmin(1, mocap_vec3_dot(zs, zt))) * MOCAP_RAD2DEG < 1.0);
    }
    /* Relative to the root's heading error, every sensor is within the field error. */
    double qe[4], qc[4];
    mocap_quat_conj(truth->sensors[root].q_bs, qc);
    mocap_quat_mul(cal->sensors[root].q_bs, qc, qe);
    for (size_t s = 0; s < cal->n_sensors; s++) {
      double q[4];
      mocap_quat_mul(qe, truth->sensors[s].q_bs, q);
      double a = mocap_quat_angle_between(q, cal->sensors[s].q_bs) * MOCAP_RAD2DEG;
      ck_assert_msg(a < MAG_ORI_TOL_DEG, "%s: %.2f deg", truth->sensors[s].name, a);
    }
    mocap_calib_report_destroy(&rep);
    mocap_body_destroy(&cal);
  }
  mocap_sim_destroy(&walk);
  mocap_sim_destroy(&still);
  mocap_body_destroy(&tmpl);
  mocap_body_destroy(&truth);
}
END_TEST

/* Lengths: scaled from the height, or from joint centres. */
START_TEST(test_lengths) {
  mocap_body *truth = load_model("models/lower_body.json");
  mocap_sim_result *r = simulate(truth, MOCAP_SIM_STATIC, MOCAP_SIM_NOISE_NONE, 3.0);
  mocap_calib_options o = mocap_calib_options_default();
  o.height_m = 1.89;
  mocap_body *cal = NULL;
  mocap_calib_report *rep = NULL;
  mocap_error err;
  calibrate_ok(truth, r->rec, NULL, &o, &cal, &rep);
  int knee = mocap_body_find_joint(cal, "r_knee");
  ck_assert_double_eq_tol(cal->joints[knee].parent_offset[2], -0.42875 * 1.89 / 1.75, 1e-12);
  ck_assert_double_eq_tol(rep->length_scale, 1.89 / 1.75, 1e-12);
  mocap_calib_report_destroy(&rep);
  mocap_body_destroy(&cal);

  /* Joint centres: a Motion-BIDS POS recording, two rows. */
  char *dir = tu_mkdtemp();
  char *mt = tu_path(dir, "jc_motion.tsv"), *ct = tu_path(dir, "jc_channels.tsv"), *js = tu_path(dir, "jc_motion.json");
  const char *pts[] = {"r_hip", "r_knee", "r_ankle", "l_hip", "l_knee", "l_ankle"};
  char chan[4096] = "name\tcomponent\ttype\ttracked_point\tunits\n";
  for (int p = 0; p < 6; p++)
    for (int a = 0; a < 3; a++)
      snprintf(chan + strlen(chan), sizeof chan - strlen(chan), "%s_%c\t%c\tPOS\t%s\tm\n", pts[p], "xyz"[a],
               "xyz"[a], pts[p]);
  /* Hips 0.2 m apart, thighs 0.40, shanks 0.38 (second row: same lengths, moved). */
  const char *rows = "0\t-0.1\t1\t0\t-0.1\t0.6\t0\t-0.1\t0.22\t0\t0.1\t1\t0\t0.1\t0.6\t0\t0.1\t0.22\n"
                     "1\t-0.1\t1\t1\t-0.1\t0.6\t1\t-0.1\t0.22\t1\t0.1\t1\t1\t0.1\t0.6\t1\t0.1\t0.22\n";
  ck_assert_int_eq(tu_write_file(ct, chan), 0);
  ck_assert_int_eq(tu_write_file(mt, rows), 0);
  ck_assert_int_eq(tu_write_file(js, "{\"SamplingFrequency\": 100}\n"), 0);
  mocap_channels *jc = NULL;
  ck_assert_msg(mocap_channels_load(mt, &jc, &err) == MOCAP_OK, "%s", err.msg);
  o = mocap_calib_options_default();
  calibrate_ok(truth, r->rec, jc, &o, &cal, &rep);
  ck_assert_int_eq(rep->lengths_from_joint_centres, 6);
  ck_assert_double_eq_tol(cal->joints[knee].parent_offset[2], -0.40, 1e-12);
  ck_assert_double_eq_tol(cal->joints[mocap_body_find_joint(cal, "l_ankle")].parent_offset[2], -0.38, 1e-12);
  ck_assert_double_eq_tol(cal->joints[mocap_body_find_joint(cal, "r_hip")].parent_offset[1], -0.1, 1e-12);
  ck_assert_double_eq_tol(cal->joints[mocap_body_find_joint(cal, "l_hip")].parent_offset[1], 0.1, 1e-12);
  mocap_calib_report_destroy(&rep);
  mocap_body_destroy(&cal);
  mocap_channels_destroy(&jc);
  /* Centimetres are not metres: a 40 m thigh is refused. */
  const char *rows_cm = "0\t-10\t100\t0\t-10\t60\t0\t-10\t22\t0\t10\t100\t0\t10\t60\t0\t10\t22\n";
  ck_assert_int_eq(tu_write_file(mt, rows_cm), 0);
  ck_assert_int_eq(mocap_channels_load(mt, &jc, &err), MOCAP_OK);
  o.joint_centres_name = "jc_motion.tsv";
  ck_assert_int_ne(mocap_calib_run(truth, r->rec, jc, &o, &cal, &rep, &err), MOCAP_OK);
  ck_assert_ptr_null(cal);
  ck_assert_ptr_nonnull(strstr(err.msg, "jc_motion.tsv: POS"));
  mocap_channels_destroy(&jc);
  free(mt), free(ct), free(js), free(dir);
  mocap_sim_destroy(&r);
  mocap_body_destroy(&truth);
}
END_TEST


/* The app end to end: simulate, calibrate a perturbed template, solve with
 * the true and the calibrated body, compare knee flexion with the truth. */
START_TEST(test_app_solve_with_calibrated_body) {
  char *dir = tu_mkdtemp();
  mocap_body *truth = load_model("models/lower_body.json");
  mocap_body *tmpl = perturbed(truth, 11);
  char *tp = tu_path(dir, "template.json");
  mocap_error err;
  ck_assert_int_eq(mocap_body_save(tmpl, tp, &err), MOCAP_OK);
  char *e = NULL;
  ck_assert_int_eq(tu_run_app(&e, "simulate -q --body lower_body --duration 12 --standing 3 --imu-rate 120 --out %s/sim", dir), 0);
  free(e);
  const char *rec = "sim/sub-sim_task-walk_tracksys-imu_motion.tsv";
  ck_assert_int_eq(tu_run_app(&e, "calibrate -q --body %s --recording %s/%s --out %s/cal/body.json", tp, dir, rec, dir), 0);
  free(e);
  char *rp = tu_path(dir, "cal/calibration.json");
  char *json = tu_read_file(rp);
  ck_assert_ptr_nonnull(json);
  ck_assert_ptr_nonnull(strstr(json, "\"still_phase\""));
  ck_assert_ptr_nonnull(strstr(json, "\"r_lower_leg_imu\""));
  ck_assert_ptr_nonnull(strstr(json, "\"axis_rms\""));
  free(json);
  const char *bodies[3] = {"lower_body", tp, NULL};
  char calp[4200];
  snprintf(calp, sizeof calp, "%s/cal/body.json", dir);
  bodies[2] = calp;
  const char *names[3] = {"true body", "template", "calibrated"};
  double rmse[3][2];
  for (int b = 0; b < 3; b++) {
    int rc = tu_run_app(&e, "solve -q --body %s --recording %s/%s --out %s/solve%d", bodies[b], dir, rec, dir, b);
    free(e);
    ck_assert(rc == 0 || rc == 3);
    char ep[4200], tt[4200];
    snprintf(ep, sizeof ep, "%s/solve%d/joint_angles.tsv", dir, b);
    snprintf(tt, sizeof tt, "%s/sim/truth_joint_angles.tsv", dir);
    knee_rmse(ep, tt, rmse[b]);
    printf("knee flexion RMSE, %-10s: right %.2f deg, left %.2f deg\n", names[b], rmse[b][0], rmse[b][1]);
  }
  for (int k = 0; k < 2; k++) {
    ck_assert_msg(rmse[2][k] < rmse[0][k] + KNEE_RMSE_EXTRA_DEG, "calibrated %.2f vs true %.2f", rmse[2][k],
                  rmse[0][k]);
    ck_assert(rmse[2][k] < rmse[1][k]);
  }
  free(rp), free(tp);
  mocap_body_destroy(&tmpl);
  mocap_body_destroy(&truth);
  free(dir);
}
END_TEST


START_TEST(test_app_errors) {
  char *dir = tu_mkdtemp();
  char *e = NULL;
  ck_assert_int_eq(tu_run_app(&e, "simulate -q --body lower_body --duration 4 --standing 2 --imu-rate 100 --out %s/sim", dir), 0);
  free(e);
  char rec[4200];
  snprintf(rec, sizeof rec, "%s/sim/sub-sim_task-walk_tracksys-imu_motion.tsv", dir);
  /* Usage errors. */
  const char *bad[] = {"--still 5:3", "--still abc", "--still 3", "--height 0", "--pose tpose", "--bogus"};
  for (size_t i = 0; i < sizeof bad / sizeof *bad; i++) {
    ck_assert_int_eq(tu_run_app(&e, "calibrate --body lower_body --recording %s --out %s/o/b.json %s", rec, dir, bad[i]), 2);
    tu_assert_one_line_error(e, "calibrate");
    free(e);
  }
  ck_assert_int_eq(tu_run_app(&e, "calibrate --body lower_body --out %s/o/b.json", dir), 2);
  free(e);
  /* A still range past the end of the recording. */
  ck_assert_int_eq(tu_run_app(&e, "calibrate --body lower_body --recording %s --out %s/o/b.json --still 1:9", rec, dir), 1);
  tu_assert_one_line_error(e, "the recording ends at 4.00 s");
  free(e);
  /* Joint centres that cannot be read. */
  ck_assert_int_eq(tu_run_app(&e, "calibrate --body lower_body --recording %s --out %s/o/b.json --joint-centres %s/none_motion.tsv", rec, dir, dir), 1);
  tu_assert_one_line_error(e, "none");
  free(e);
  /* --height through the app: the thigh scales with it. */
  ck_assert_int_eq(tu_run_app(&e, "calibrate -q --body lower_body --recording %s --out %s/h/b.json --height 1.89", rec, dir), 0);
  free(e);
  {
    char *hp = tu_path(dir, "h/b.json");
    mocap_body *hb = NULL;
    mocap_error herr;
    ck_assert_int_eq(mocap_body_load(hp, &hb, &herr), MOCAP_OK);
    ck_assert_double_eq_tol(hb->joints[mocap_body_find_joint(hb, "l_knee")].parent_offset[2], -0.42875 * 1.89 / 1.75, 1e-9);
    mocap_body_destroy(&hb);
    free(hp);
  }
  /* A sensor missing: a recording of the body without the left foot. */
  mocap_body *b = load_model("models/lower_body.json");
  mocap_sim_options so = mocap_sim_options_default();
  so.duration_s = 3;
  so.imu_rate_hz = 100;
  mocap_sim_result *r = NULL;
  mocap_error err;
  ck_assert_int_eq(mocap_sim_run(b, &so, &r, &err), MOCAP_OK);
  const char *names[6];
  for (int s = 0; s < 6; s++) names[s] = b->sensors[s].name;
  mocap_recording *part = NULL;
  ck_assert_int_eq(mocap_recording_create(6, r->n_samples, 100, names, 0, &part), MOCAP_OK);
  memcpy(part->acc, r->rec->acc, sizeof(double) * 6 * 3 * r->n_samples);
  memcpy(part->gyr, r->rec->gyr, sizeof(double) * 6 * 3 * r->n_samples);
  char *pd = tu_path(dir, "sim");
  ck_assert_int_eq(mocap_recording_write(part, pd, "x", &err), MOCAP_OK);
  ck_assert_int_eq(tu_run_app(&e, "calibrate --body lower_body --recording %s/x_motion.tsv --out %s/o/b.json", pd, dir), 1);
  tu_assert_one_line_error(e, "l_foot_imu");
  free(e);

  /* Too short: half a second. */
  mocap_recording *shortr = NULL;
  const char *all[7];
  for (int s = 0; s < 7; s++) all[s] = b->sensors[s].name;
  ck_assert_int_eq(mocap_recording_create(7, 50, 100, all, 0, &shortr), MOCAP_OK);
  for (size_t s = 0; s < 7; s++)
    for (size_t k = 0; k < 50; k++) MOCAP_REC_ACC(shortr, s, k)[2] = 9.81;
  ck_assert_int_eq(mocap_recording_write(shortr, pd, "short", &err), MOCAP_OK);
  ck_assert_int_eq(tu_run_app(&e, "calibrate --body lower_body --recording %s/short_motion.tsv --out %s/o/b.json", pd, dir), 1);
  tu_assert_one_line_error(e, "too short");
  free(e);

  /* No still phase: every sensor turns all the time. */
  mocap_recording *moving = NULL;
  ck_assert_int_eq(mocap_recording_create(7, 500, 100, all, 0, &moving), MOCAP_OK);
  for (size_t s = 0; s < 7; s++)
    for (size_t k = 0; k < 500; k++) {
      MOCAP_REC_ACC(moving, s, k)[2] = 9.81 + sin(0.3 * (double)k);
      MOCAP_REC_GYR(moving, s, k)[0] = 1.0 + 0.5 * sin(0.1 * (double)k);
    }
  ck_assert_int_eq(mocap_recording_write(moving, pd, "moving", &err), MOCAP_OK);
  ck_assert_int_eq(tu_run_app(&e, "calibrate --require-still --body lower_body --recording %s/moving_motion.tsv --out %s/o/b.json", pd, dir), 1);
  tu_assert_one_line_error(e, "no still phase found");
  free(e);
  /* Without --require-still the quietest window stands in, with a warning
   * (test_no_still_phase below checks what it gives). */
  ck_assert_int_eq(tu_run_app(&e, "calibrate -q --body lower_body --recording %s/moving_motion.tsv --out %s/o/q.json", pd, dir), 0);
  ck_assert_msg(strstr(e, "warning: ") && strstr(e, "no still phase: the quietest 1.00 s"), "stderr: %s", e);
  free(e);
  /* A given still range where the mean force is not gravity is refused. */
  for (size_t s = 0; s < 7; s++)
    for (size_t k = 0; k < 500; k++) MOCAP_REC_ACC(moving, s, k)[2] = 0.5;
  ck_assert_int_eq(mocap_recording_write(moving, pd, "fall", &err), MOCAP_OK);
  ck_assert_int_eq(tu_run_app(&e, "calibrate --body lower_body --recording %s/fall_motion.tsv --out %s/o/b.json --still 0:2", pd, dir), 1);
  tu_assert_one_line_error(e, "is not gravity");
  free(e);
  /* Nothing was written by the failures. */
  char *o = tu_path(dir, "o/b.json");
  ck_assert(!tu_exists(o));
  free(o);
  free(pd);
  mocap_recording_destroy(&moving);
  mocap_recording_destroy(&shortr);
  mocap_recording_destroy(&part);
  mocap_sim_destroy(&r);
  mocap_body_destroy(&b);
  free(dir);
}
END_TEST

/* The real trial: a Motion-BIDS recording from the raw MT Manager files
 * (a minimal reader for this test only; `mocap import` is the real one). */
static int mtm_read(const char *path, double **data, size_t *n) {
  FILE *fp = fopen(path, "r");
  if (!fp) return -1;
  char line[1024];
  int cols[9] = {-1, -1, -1, -1, -1, -1, -1, -1, -1};
  const char *want[9] = {"Acc_X", "Acc_Y", "Acc_Z", "Gyr_X", "Gyr_Y", "Gyr_Z", "Mag_X", "Mag_Y", "Mag_Z"};
  size_t cap = 4096;
  *data = malloc(cap * 9 * sizeof(double));
  *n = 0;
  int header = 0;
  while (fgets(line, sizeof line, fp)) {
    if (!strncmp(line, "//", 2)) continue;
    char *tok, *save = NULL;
    int c = 0;
    if (!header) {
      for (tok = strtok_r(line, ",\r\n", &save); tok; tok = strtok_r(NULL, ",\r\n", &save), c++)
        for (int i = 0; i < 9; i++)
          if (!strcmp(tok, want[i])) cols[i] = c;
      header = 1;
      continue;
    }
    double v[32];
    int nf = 0;
    /* Empty fields (SampleTimeFine) are kept as columns. */
    char *p = line;
    while (nf < 32) {
      char *q = strpbrk(p, ",\r\n");
      v[nf++] = q == p ? NAN : strtod(p, NULL);
      if (!q || *q != ',') break;
      p = q + 1;
    }
    if (*n == cap) *data = realloc(*data, (cap *= 2) * 9 * sizeof(double));
    for (int i = 0; i < 9; i++) (*data)[*n * 9 + i] = cols[i] >= 0 && cols[i] < nf ? v[cols[i]] : NAN;
    (*n)++;
  }
  fclose(fp);
  return 0;
}

START_TEST(test_real_trial) {
  const char *shared = tu_shared_dir();
  if (!shared) {
    tu_skip("real trial: the shared data folder is absent");
    return;
  }
  char base[4096];
  snprintf(base, sizeof base, "%s/data/neura-sparse-s02-walk1", shared);
  const char *ids[7] = {"00B40B91", "00B40C3C", "00B40C35", "00B40C48", "00B40C45", "00B40BA5", "00B40C55"};
  mocap_body *b = load_model("models/lower_body.json");
  /* lower_body's sensor order: pelvis, r thigh, r shank, r foot, l thigh, l shank, l foot. */
  double *d[7];
  size_t n[7], nmin = (size_t)-1;
  for (int s = 0; s < 7; s++) {
    char p[4600];
    snprintf(p, sizeof p, "%s/rawimu/S02-Trial-Walk-1-000_%s.txt", base, ids[s]);
    ck_assert_msg(mtm_read(p, &d[s], &n[s]) == 0, "cannot read %s", p);
    if (n[s] < nmin) nmin = n[s];
  }
  const char *names[7];
  for (int s = 0; s < 7; s++) names[s] = b->sensors[s].name;
  mocap_recording *rec = NULL;
  ck_assert_int_eq(mocap_recording_create(7, nmin, 100, names, 1, &rec), MOCAP_OK);
  for (int s = 0; s < 7; s++)
    for (size_t k = 0; k < nmin; k++)
      for (int i = 0; i < 3; i++) {
        MOCAP_REC_ACC(rec, s, k)[i] = d[s][k * 9 + i];
        MOCAP_REC_GYR(rec, s, k)[i] = d[s][k * 9 + 3 + i];
        MOCAP_REC_MAG(rec, s, k)[i] = d[s][k * 9 + 6 + i];
      }
  char *dir = tu_mkdtemp();
  mocap_error err;
  ck_assert_int_eq(mocap_recording_write(rec, dir, "sub-S02_task-walk_run-1_tracksys-imu", &err), MOCAP_OK);
  char *e = NULL;
  int rc = tu_run_app(&e,
                      "calibrate --body lower_body --recording %s/sub-S02_task-walk_run-1_tracksys-imu_motion.tsv "
                      "--joint-centres %s/reference/sub-S02_task-walk_run-1_tracksys-omc_motion.tsv --out %s/cal/body.json",
                      dir, base, dir);
  ck_assert_msg(rc == 0, "%s", e ? e : "");
  free(e);
  char *cp = tu_path(dir, "cal/body.json");
  mocap_body *cal = NULL;
  ck_assert_int_eq(mocap_body_load(cp, &cal, &err), MOCAP_OK);
  /* The still phase is in the first 11.19 s; every segment's z is up. */
  char *rp = tu_path(dir, "cal/calibration.json");
  char *json = tu_read_file(rp);
  ck_assert_ptr_nonnull(json);
  const char *t1 = strstr(json, "\"t1_s\": ");
  ck_assert_ptr_nonnull(t1);
  ck_assert(atof(t1 + 8) <= 11.3);
  /* The thigh length is the subject's, not the template's. */
  int knee = mocap_body_find_joint(cal, "r_knee");
  printf("real trial: r_knee parent offset %.4f m (template -0.42875)\n", cal->joints[knee].parent_offset[2]);
  ck_assert(cal->joints[knee].parent_offset[2] < -0.25 && cal->joints[knee].parent_offset[2] > -0.6);
  for (size_t s = 0; s < 7; s++) {
    double a = 0, up[3] = {0, 0, 0};
    for (size_t k = 0; k < 300; k++) mocap_vec3_add(up, MOCAP_REC_ACC(rec, s, k), up);
    double z[3];
    mocap_quat_rotate(cal->sensors[s].q_bs, up, z);
    a = acos(z[2] / mocap_vec3_norm(z)) * MOCAP_RAD2DEG;
    ck_assert_msg(a < 5.0, "%s: segment z %.1f deg from the first 3 s mean force", names[s], a);
  }
  /* Solve with it and compare knee flexion with the Vicon reference, taken
   * from its thigh and shank frames with the same angle convention. */
  rc = tu_run_app(&e, "solve -q --body %s --recording %s/sub-S02_task-walk_run-1_tracksys-imu_motion.tsv --rate 25 --out %s/sol",
                  cp, dir, dir);
  ck_assert_msg(rc == 0 || rc == 3, "%s", e ? e : "");
  free(e);
  char *jp = tu_path(dir, "sol/joint_angles.tsv"), ref[4700];
  snprintf(ref, sizeof ref, "%s/reference/sub-S02_task-walk_run-1_tracksys-omc_motion.tsv", base);
  mocap_table *ja = NULL;
  mocap_channels *vc = NULL;
  ck_assert_int_eq(mocap_table_read(jp, &ja, &err), MOCAP_OK);
  ck_assert_msg(mocap_channels_load(ref, &vc, &err) == MOCAP_OK, "%s", err.msg);
  const char *side[2] = {"r", "l"};
  for (int sd = 0; sd < 2; sd++) {
    char th[32], sh[32], colname[32];
    snprintf(th, sizeof th, "%s_upper_leg", side[sd]);
    snprintf(sh, sizeof sh, "%s_lower_leg", side[sd]);
    snprintf(colname, sizeof colname, "%s_knee.flexion", side[sd]);
    int ct = mocap_table_find(ja, "time"), cf = mocap_table_find(ja, colname);
    int tcol = mocap_channels_find(vc, "n/a", "LATENCY", "n/a");
    ck_assert(ct >= 0 && cf >= 0 && tcol >= 0);
    int qt[4], qs[4];
    const char *comp[4] = {"quat_w", "quat_x", "quat_y", "quat_z"};
    for (int i = 0; i < 4; i++) {
      qt[i] = mocap_channels_find(vc, th, "ORNT", comp[i]);
      qs[i] = mocap_channels_find(vc, sh, "ORNT", comp[i]);
      ck_assert(qt[i] >= 0 && qs[i] >= 0);
    }
    double se = 0;
    size_t m = 0;
    for (size_t r = 0; r < ja->n_rows; r++) {
      double t = ja->data[r * ja->n_cols + ct];
      for (size_t k = 0; k < vc->n_samples; k++) {
        const double *row = vc->data + k * vc->n_channels;
        if (fabs(row[tcol] - t) > 1e-3) continue;
        double a[4], bq[4], deg[3];
        for (int i = 0; i < 4; i++) a[i] = row[qt[i]], bq[i] = row[qs[i]];
        mocap_angles_joint(a, bq, deg);
        double dd = ja->data[r * ja->n_cols + cf] - deg[0];
        if (isfinite(dd)) se += dd * dd, m++;
        break;
      }
    }
    ck_assert(m > 100);
    double rmse = sqrt(se / (double)m);
    printf("real trial: %s knee flexion RMSE against Vicon %.2f deg (%zu samples, no alignment)\n", side[sd], rmse, m);
    ck_assert_msg(rmse < REAL_KNEE_RMSE_TOL_DEG, "%s knee %.2f deg", side[sd], rmse);
  }
  mocap_table_destroy(&ja);
  mocap_channels_destroy(&vc);
  free(jp);
  free(json), free(rp), free(cp);
  mocap_body_destroy(&cal);
  for (int s = 0; s < 7; s++) free(d[s]);
  mocap_recording_destroy(&rec);
  mocap_body_destroy(&b);
  free(dir);
}
END_TEST

int main(void) {
  Suite *s = suite_create("calib");
  TCase *tc = tcase_create("calib");
  tcase_set_timeout(tc, 120);
  tcase_add_test(tc, test_recovery_walk);
  tcase_add_test(tc, test_recovery_noise_free);
  tcase_add_test(tc, test_magnetometer_fallback);
  tcase_add_test(tc, test_lengths);
  tcase_add_test(tc, test_app_solve_with_calibrated_body);
  tcase_add_test(tc, test_app_errors);
  suite_add_tcase(s, tc);
  TCase *tr = tcase_create("real");
  tcase_set_tags(tr, TU_SHARED_TAG);
  tcase_set_timeout(tr, 120);
  tcase_add_test(tr, test_real_trial);
  suite_add_tcase(s, tr);
  return tu_run_suite(s);
}
