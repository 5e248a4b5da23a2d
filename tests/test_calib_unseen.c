/* test_calib_unseen.c: the calibration on recordings like ones we have not
 * seen (issue 11): sensors mounted any way round with no still start, on the
 * lower and the full body (the half-turn check, signs.c), and a recording
 * with no still phase at all (the quietest window, quiet.c), solved. */
#include <check.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "calib_util.h"
#include "mocap/mocap.h"
#include "test_util.h"

/* A recording like the ones we have not seen (issue 11): the `mixed` motion
 * with no still start, sensors mounted any way round, device-style output
 * (600 Hz inside) and MTw noise, seed 1. */
static mocap_sim_result *sim_unseen(const mocap_body *tmpl, double duration_s, double imu_rate_hz) {
  mocap_sim_options so = mocap_sim_options_default();
  so.motion = MOCAP_SIM_MIXED;
  so.duration_s = duration_s;
  so.imu_rate_hz = imu_rate_hz;
  so.device_rate_hz = 600.0;
  so.no_still_start = 1;
  so.mounting = MOCAP_SIM_MOUNT_RANDOM;
  so.noise = MOCAP_SIM_NOISE_MTW;
  so.seed = 1;
  mocap_sim_result *r = NULL;
  mocap_error err;
  ck_assert_msg(mocap_sim_run(tmpl, &so, &r, &err) == MOCAP_OK, "%s", err.msg);
  return r;
}

/* Sensors mounted any way round and a still phase with no forward walk after
 * it (`mixed`, no still start): the references that decide the axis signs
 * are missing, and the whole body came out facing backwards before the
 * half-turn check (signs.c). With it every rotation is back within a few
 * degrees; the report says which sensors were turned. The sensors' stated
 * standard deviations follow how each was found, and a poor or implausible
 * fit is flagged (plausibility.c). */
START_TEST(test_random_mountings_half_turn) {
  mocap_body *tmpl = load_model("models/lower_body.json");
  mocap_sim_result *r = sim_unseen(tmpl, 120.0, 40.0);
  mocap_calib_options o = mocap_calib_options_default();
  mocap_body *cal = NULL;
  mocap_calib_report *rep = NULL;
  calibrate_ok(tmpl, r->rec, NULL, &o, &cal, &rep);
  double ori, off, mean;
  errors(r->truth_body, cal, "random mountings, mixed, no still start", &ori, &off, &mean);
  ck_assert_msg(ori < ORI_TOL_DEG, "orientation error %.2f deg", ori);
  int turned = 0;
  for (size_t s = 0; s < cal->n_sensors; s++) {
    turned += rep->sensors[s].half_turned;
    ck_assert(cal->sensors[s].ori_sigma > 0 && cal->sensors[s].offset_sigma > 0);
    const double expect = rep->sensors[s].heading == MOCAP_CALIB_HEADING_FUNCTIONAL ? MOCAP_CALIB_SIGMA_ORI_FUNCTIONAL
                          : rep->sensors[s].heading == MOCAP_CALIB_HEADING_MAGNETOMETER
                              ? MOCAP_CALIB_SIGMA_ORI_MAGNETOMETER
                              : MOCAP_CALIB_SIGMA_ORI_TEMPLATE;
    ck_assert_double_eq_tol(cal->sensors[s].ori_sigma, expect * (rep->sensors[s].poor_fit ? 2 : 1), 1e-15);
    if (rep->sensors[s].offset_refused) {
      ck_assert(!rep->sensors[s].offset_functional);
      ck_assert_double_gt(rep->sensors[s].offset_axis_distance, rep->sensors[s].offset_limit);
    }
  }
  printf("half-turned sensors: %d, anatomical fraction %.2f\n", turned, rep->anatomical_fraction);
  ck_assert_int_gt(turned, 0);
  ck_assert_double_gt(rep->anatomical_fraction, 0.9);
  mocap_calib_report_destroy(&rep);
  mocap_body_destroy(&cal);
  mocap_sim_destroy(&r);
  mocap_body_destroy(&tmpl);
}
END_TEST

/* The same on the full body (a 60 s cut at 60 Hz): the spine, neck and toes
 * have no sensor and replay as zero angles, in range either way, so the
 * check once counted them and the body stayed facing backwards (every sensor
 * 178-180 deg off). Only joints with a sensor on both sides count now. Also
 * here: the head, with no sensor on the neck, takes its heading from the fit
 * across the neck (it was the magnetometer's, 37 deg off), and the hands and
 * shoulders, whose joints do not move in the simulation (an axis fit says
 * nothing there: a hand came out 127 deg off), take the forearm's and the
 * trunk's through the joint (rigid.c). */
START_TEST(test_full_body_half_turn) {
  mocap_body *tmpl = load_model("models/full_body.json");
  mocap_sim_result *r = sim_unseen(tmpl, 60.0, 60.0);
  mocap_calib_options o = mocap_calib_options_default();
  mocap_body *cal = NULL;
  mocap_calib_report *rep = NULL;
  calibrate_ok(tmpl, r->rec, NULL, &o, &cal, &rep);
  double ori, off, mean;
  errors(r->truth_body, cal, "full body, random mountings, mixed, no still start, 60 s", &ori, &off, &mean);
  int turned = 0;
  for (size_t s = 0; s < cal->n_sensors; s++) {
    const char *seg = cal->segments[cal->sensors[s].segment].name;
    turned += rep->sensors[s].half_turned;
    ck_assert_int_eq(rep->sensors[s].heading, MOCAP_CALIB_HEADING_FUNCTIONAL);
    if (!strcmp(seg, "r_hand") || !strcmp(seg, "r_shoulder")) ck_assert(strstr(rep->sensors[s].heading_joints, "(rigid)"));
    const double a = mocap_quat_angle_between(r->truth_body->sensors[s].q_bs, cal->sensors[s].q_bs) * MOCAP_RAD2DEG;
    ck_assert_msg(a < ORI_TOL_DEG, "%s: orientation error %.2f deg", cal->sensors[s].name, a);
  }
  printf("half-turned sensors: %d of %zu, anatomical fraction %.3f\n", turned, cal->n_sensors, rep->anatomical_fraction);
  ck_assert_int_ge(turned, (int)cal->n_sensors - 3);
  ck_assert_double_gt(rep->anatomical_fraction, 0.95);
  mocap_calib_report_destroy(&rep);
  mocap_body_destroy(&cal);
  mocap_sim_destroy(&r);
  mocap_body_destroy(&tmpl);
}
END_TEST

/* A recording with no still phase anywhere (a 30 s walk begun mid-stride,
 * device-style 40 Hz output): the quietest window stands in for the N-pose,
 * with a warning; the calibration states its orientations uncertain, so the
 * solve's AUTO self-calibration estimates them (all but the root's, held with
 * the heading gauge) and converges; the knees come out as with the true body. */
START_TEST(test_no_still_phase) {
  char *dir = tu_mkdtemp(), *e = NULL;
  ck_assert_int_eq(tu_run_app(&e, "simulate -q --body lower_body --motion walk --no-still-start --duration 30 "
                                  "--imu-rate 40 --device-rate 600 --out %s/sim", dir), 0);
  free(e);
  const char *rec = "sim/sub-sim_task-walk_tracksys-imu_motion.tsv";
  ck_assert_int_eq(tu_run_app(&e, "calibrate -q --body lower_body --recording %s/%s --out %s/cal/body.json", dir, rec, dir), 0);
  ck_assert_msg(e && strstr(e, "no still phase: the quietest"), "stderr: %s", e ? e : "");
  free(e);
  char *rp = tu_path(dir, "cal/calibration.json"), *json = tu_read_file(rp);
  ck_assert_ptr_nonnull(json);
  ck_assert_ptr_nonnull(strstr(json, "\"quiet_window\": true"));
  free(json), free(rp);
  char *calp = tu_path(dir, "cal/body.json");
  mocap_body *cal = NULL;
  mocap_error err;
  ck_assert_int_eq(mocap_body_load(calp, &cal, &err), MOCAP_OK);
  for (size_t s = 0; s < cal->n_sensors; s++) ck_assert(cal->sensors[s].ori_sigma >= MOCAP_CALIB_SIGMA_ORI_QUIET);
  mocap_body_destroy(&cal);
  const char *bodies[2] = {"lower_body", calp}, *names[2] = {"true body", "quiet-window calibration"};
  double rmse[2][2];
  for (int b = 0; b < 2; b++) {
    ck_assert_int_eq(tu_run_app(&e, "solve -q --body %s --recording %s/%s --rate 20 --out %s/solve%d", bodies[b], dir,
                                rec, dir, b),
                     0);
    free(e);
    char ep[4200], tt[4200];
    snprintf(ep, sizeof ep, "%s/solve%d/joint_angles.tsv", dir, b);
    snprintf(tt, sizeof tt, "%s/sim/truth_joint_angles.tsv", dir);
    knee_rmse(ep, tt, rmse[b]);
    printf("no still phase: knee flexion RMSE with the %s: right %.2f deg, left %.2f deg\n", names[b], rmse[b][0],
           rmse[b][1]);
  }
  char *sp = tu_path(dir, "solve1/summary.json");
  json = tu_read_file(sp);
  ck_assert_ptr_nonnull(json);
  ck_assert_ptr_nonnull(strstr(json, "\"self_calibration\": \"rotation+offset\""));
  ck_assert_ptr_nonnull(strstr(json, "\"self_calibrated_rotations\": 6"));
  free(json), free(sp), free(calp);
  for (int k = 0; k < 2; k++)
    ck_assert_msg(rmse[1][k] < rmse[0][k] + KNEE_RMSE_EXTRA_DEG, "quiet-window %.2f vs true %.2f", rmse[1][k],
                  rmse[0][k]);
  free(dir);
}
END_TEST

int main(void) {
  Suite *s = suite_create("calib_unseen");
  TCase *tc = tcase_create("unseen");
  tcase_set_timeout(tc, 120);
  tcase_add_test(tc, test_random_mountings_half_turn);
  tcase_add_test(tc, test_full_body_half_turn);
  tcase_add_test(tc, test_no_still_phase);
  suite_add_tcase(s, tc);
  return tu_run_suite(s);
}
