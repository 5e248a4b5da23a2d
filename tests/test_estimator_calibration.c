/* test_estimator_calibration.c: the estimator's self-calibration (the
 * sensor-to-segment rotations and offsets as unknowns of the MAP, priors from
 * the body; self_calibration.c), a calibration prior that contradicts the
 * data reported, and the magnetometer term, on simulated walks. */
#define _POSIX_C_SOURCE 200809L
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <mocap/mocap.h>

#include "estimator_util.h"
#include "test_util.h"

/* ---- (f) self-calibration, the magnetometer term --------------------------- */

/* The body with every sensor's q^{BS} turned by about deg degrees (a fixed
 * axis per sensor) and its offset moved by off metres, stating the given
 * calibration standard deviations. */
static mocap_body *perturbed(const mocap_body *truth, double deg, double off, double sigma_ori, double sigma_off) {
  mocap_body *b = NULL;
  ck_assert_int_eq(mocap_body_copy(truth, &b), MOCAP_OK);
  for (size_t s = 0; s < b->n_sensors; ++s) {
    double axis[3] = {sin(1.0 + (double)s), cos(2.0 * (double)s), 0.5}, d[4], q[4];
    double n = sqrt(axis[0] * axis[0] + axis[1] * axis[1] + axis[2] * axis[2]);
    for (int a = 0; a < 3; ++a) axis[a] /= n;
    mocap_quat_from_axis_angle(axis, deg * MOCAP_DEG2RAD, d);
    mocap_quat_mul(d, b->sensors[s].q_bs, q);
    mocap_quat_normalize(q);
    memcpy(b->sensors[s].q_bs, q, sizeof q);
    for (int a = 0; a < 3; ++a) b->sensors[s].offset[a] += off * axis[a];
    b->sensors[s].ori_sigma = sigma_ori;
    b->sensors[s].offset_sigma = sigma_off;
  }
  return b;
}

/* Largest rotation (deg) between two bodies' q^{BS}, and offset distance (m),
 * over the sensors whose names contain `only` (all when NULL). */
static void calib_error_of(const mocap_body *a, const mocap_body *b, const char *only, double *deg, double *m) {
  *deg = *m = 0.0;
  for (size_t s = 0; s < a->n_sensors; ++s) {
    if (only && !strstr(a->sensors[s].name, only)) continue;
    double c[4], d[4], phi[3], e[3];
    mocap_quat_conj(a->sensors[s].q_bs, c);
    mocap_quat_mul(c, b->sensors[s].q_bs, d);
    mocap_quat_log(d, phi);
    *deg = fmax(*deg, mocap_vec3_norm(phi) / MOCAP_DEG2RAD);
    mocap_vec3_sub(a->sensors[s].offset, b->sensors[s].offset, e);
    *m = fmax(*m, mocap_vec3_norm(e));
    if (getenv("MOCAP_TEST_VERBOSE"))
      printf("  %s: %.2f deg, %.3f m\n", a->sensors[s].name, mocap_vec3_norm(phi) / MOCAP_DEG2RAD, mocap_vec3_norm(e));
  }
}
static void calib_error(const mocap_body *a, const mocap_body *b, double *deg, double *m) {
  calib_error_of(a, b, NULL, deg, m);
}

/* A 20 s walk, the body's calibration 6 deg and 3 cm off, stated uncertain:
 * AUTO estimates it (rotation+offset), both solvers bring it back towards the
 * truth and agree; the estimate is written back as a body. The thigh and
 * shank sensors come back (the knee hinge and the joint centres on their
 * long axes determine them); the offsets of every sensor do; the pelvis and
 * the feet keep most of their error: a foot hangs on a ball joint at its
 * origin, so its rotation about the direction to its sensor is seen by
 * nothing but the prior, and the pelvis turns little (docs/model.md). The
 * root sensor's rotation is held under AUTO (self_calibration.c: it trades
 * with the heading gauge), so 6 of the 7 rotations are estimated. */
START_TEST(test_self_calibration) {
  mocap_body *truth = load_lower_body();
  mocap_sim_result *res = simulate(truth, 20.0, 60.0, MOCAP_SIM_NOISE_MTW, 11);
  mocap_body *given = perturbed(truth, 6.0, 0.03, 8.0 * MOCAP_DEG2RAD, 0.05);
  double d0, m0;
  calib_error(truth, given, &d0, &m0);
  mocap_estimator_options eo = mocap_estimator_options_default();
  mocap_gn_summary sum;
  mocap_estimator *e = estimate(given, res->rec, &eo, &sum);
  mocap_estimator_usage u;
  mocap_estimator_usage_get(e, &u);
  ck_assert_int_eq(u.self_calibration, MOCAP_SELFCAL_ROTATION_OFFSET);
  ck_assert_uint_eq(u.selfcal_rotations, given->n_sensors - 1);
  ck_assert_uint_eq(u.selfcal_offsets, given->n_sensors);
  mocap_body *est = NULL;
  ck_assert_int_eq(mocap_estimator_body(e, &est), MOCAP_OK);
  double d1, m1, dt, ds, mt, ms;
  calib_error(truth, est, &d1, &m1);
  calib_error_of(truth, est, "upper_leg", &dt, &mt);
  calib_error_of(truth, est, "lower_leg", &ds, &ms);
  printf("self-calibration: rotations %.2f -> %.2f deg (thighs %.2f, shanks %.2f), offsets %.3f -> %.3f m (%d "
         "iterations)\n",
         d0, d1, dt, ds, m0, m1, sum.iterations);
  ck_assert_double_lt(dt, 1.0);
  ck_assert_double_lt(ds, 1.0);
  ck_assert_double_lt(d1, d0 + 0.5); /* the pelvis and feet stay near their priors */
  ck_assert_double_lt(m1, 0.5 * m0);
  ck_assert(est->sensors[0].ori_sigma == given->sensors[0].ori_sigma);
  mocap_calib_change c;
  for (int i = 0; i < 4; ++i) ck_assert(est->sensors[0].q_bs[i] == given->sensors[0].q_bs[i]); /* the root's, held */
  ck_assert_int_eq(mocap_estimator_calibration_change(e, 1, &c), MOCAP_OK);
  ck_assert_double_gt(c.ori_rad, 0.0);
  ck_assert_double_eq_tol(c.ori_sigmas, c.ori_rad / given->sensors[1].ori_sigma, 1e-12);
  /* Ceres on the same problem (the calibration blocks are plain global
   * blocks): the same calibration to a fraction of a degree. */
  mocap_estimator *ec = NULL;
  mocap_error err;
  ck_assert_int_eq(mocap_estimator_create(given, res->rec, &eo, &ec, &err), MOCAP_OK);
  mocap_ceres_options co = mocap_ceres_options_default();
  mocap_ceres_summary cs;
  int st = mocap_ceres_solve(mocap_estimator_problem(ec), &co, &cs, &err);
  ck_assert_msg(st == MOCAP_OK || st == MOCAP_NOT_CONVERGED, "%s", err.msg);
  mocap_body *estc = NULL;
  ck_assert_int_eq(mocap_estimator_body(ec, &estc), MOCAP_OK);
  double dc, mc;
  calib_error(est, estc, &dc, &mc);
  printf("self-calibration: gn vs ceres-al %.3f deg, %.4f m\n", dc, mc);
  ck_assert_double_lt(dc, 0.2);
  ck_assert_double_lt(mc, 0.005);
  /* FIXED keeps the body's calibration as it is. */
  eo.self_calibration = MOCAP_SELFCAL_FIXED;
  mocap_estimator *ef = estimate(given, res->rec, &eo, &sum);
  mocap_estimator_usage_get(ef, &u);
  ck_assert_int_eq(u.self_calibration, MOCAP_SELFCAL_FIXED);
  ck_assert_int_eq(mocap_estimator_calibration_change(ef, 0, &c), MOCAP_OK);
  ck_assert_double_gt(c.ori_rad, 0.0); /* the data's pull on a fixed calibration */
  ck_assert_double_lt(c.ori_rad, 6.0 * MOCAP_DEG2RAD);
  /* AUTO estimates every offset but only the uncertain rotations: a pelvis
   * rotation stated certain (2 deg) is held exactly as given. */
  mocap_body *mixed = NULL;
  ck_assert_int_eq(mocap_body_copy(given, &mixed), MOCAP_OK);
  mixed->sensors[0].ori_sigma = 2.0 * MOCAP_DEG2RAD;
  mixed->sensors[0].offset_sigma = 0.01;
  eo.self_calibration = MOCAP_SELFCAL_AUTO;
  mocap_estimator *em = estimate(mixed, res->rec, &eo, &sum);
  mocap_estimator_usage_get(em, &u);
  ck_assert_int_eq(u.self_calibration, MOCAP_SELFCAL_ROTATION_OFFSET);
  ck_assert_uint_eq(u.selfcal_rotations, mixed->n_sensors - 1);
  ck_assert_uint_eq(u.selfcal_offsets, mixed->n_sensors);
  mocap_body *estm = NULL;
  ck_assert_int_eq(mocap_estimator_body(em, &estm), MOCAP_OK);
  for (int a = 0; a < 4; ++a) ck_assert(estm->sensors[0].q_bs[a] == mixed->sensors[0].q_bs[a]);
  double dm, mm;
  calib_error_of(truth, estm, "upper_leg", &dm, &mm);
  ck_assert_double_lt(dm, 1.0);
  ck_assert_int_eq(mocap_estimator_calibration_change(em, 0, &c), MOCAP_OK);
  ck_assert_double_gt(c.ori_rad, 0.0); /* the held part reports the data's pull */
  mocap_body_destroy(&estm);
  mocap_estimator_destroy(&em);
  mocap_body_destroy(&mixed);
  /* A body that states no calibration uncertainty (the template) is taken as it is. */
  eo.self_calibration = MOCAP_SELFCAL_AUTO;
  mocap_estimator *et = NULL;
  ck_assert_int_eq(mocap_estimator_create(truth, res->rec, &eo, &et, &err), MOCAP_OK);
  mocap_estimator_usage_get(et, &u);
  ck_assert_int_eq(u.self_calibration, MOCAP_SELFCAL_FIXED);
  mocap_estimator_destroy(&et);
  mocap_estimator_destroy(&ef);
  mocap_body_destroy(&estc);
  mocap_estimator_destroy(&ec);
  mocap_body_destroy(&est);
  mocap_estimator_destroy(&e);
  mocap_body_destroy(&given);
  mocap_sim_destroy(&res);
  mocap_body_destroy(&truth);
}
END_TEST

/* A calibration that states a tight sigma but is 25 deg off contradicts the
 * data: self-calibrated, `mocap solve` warns, names the sensor, and says so in
 * summary.json; body.json holds the estimate. Taken as fixed, the data's
 * pull on it (the mean sensor-to-segment residual) is reported the same way. */
START_TEST(test_calibration_contradiction_reported) {
  mocap_body *truth = load_lower_body();
  mocap_sim_result *res = simulate(truth, 12.0, 60.0, MOCAP_SIM_NOISE_MTW, 12);
  mocap_body *given = perturbed(truth, 25.0, 0.0, 2.0 * MOCAP_DEG2RAD, 0.01);
  char *dir = tu_mkdtemp(), *bpath = tu_path(dir, "given.json");
  mocap_error err;
  ck_assert_int_eq(mocap_body_save(given, bpath, &err), MOCAP_OK);
  ck_assert_int_eq(mocap_recording_write(res->rec, dir, "sub-c_task-walk_tracksys-imu", &err), MOCAP_OK);
  char *e = NULL;
  int rc = tu_run_app(&e,
                      "solve --body %s --recording %s/sub-c_task-walk_tracksys-imu_motion.tsv --self-calibration "
                      "rotation+offset --out %s/o",
                      bpath, dir, dir);
  ck_assert_msg(rc == 0 || rc == 3, "exit %d: %s", rc, e ? e : "");
  ck_assert_msg(e && strstr(e, "warning") && strstr(e, "contradicts the data"), "stderr: %s", e ? e : "");
  char *p = tu_path(dir, "o/summary.json"), *js = tu_read_file(p);
  ck_assert(js && strstr(js, "\"self_calibration\": \"rotation+offset\"") && strstr(js, "\"contradicts\": true"));
  free(p);
  p = tu_path(dir, "o/body.json");
  mocap_body *out = NULL;
  ck_assert_msg(mocap_body_load(p, &out, &err) == MOCAP_OK, "%s", err.msg);
  ck_assert_uint_eq(out->n_sensors, truth->n_sensors);
  mocap_body_destroy(&out);
  free(p), free(js), free(e);
  /* Held fixed: the data's pull on it is reported too. */
  rc = tu_run_app(&e, "solve --body %s --recording %s/sub-c_task-walk_tracksys-imu_motion.tsv --fix-calibration --out %s/f",
                  bpath, dir, dir);
  ck_assert_msg(rc == 0 || rc == 3, "exit %d: %s", rc, e ? e : "");
  ck_assert_msg(e && strstr(e, "the data pull its calibration") && strstr(e, "contradicts the data"), "stderr: %s",
                e ? e : "");
  free(e);
  char cmd[4200];
  snprintf(cmd, sizeof cmd, "rm -rf -- '%s'", dir);
  ck_assert_int_eq(tu_run(cmd, NULL), 0);
  free(bpath), free(dir);
  mocap_body_destroy(&given);
  mocap_sim_destroy(&res);
  mocap_body_destroy(&truth);
}
END_TEST

/* The magnetometer term: with the simulator's field (5 deg of constant error
 * per sensor), one field per sensor keeps the joint angles as good as
 * without it; a recording without MAGN channels is refused with a message. */
START_TEST(test_magnetometer_term) {
  mocap_body *body = load_lower_body();
  mocap_sim_result *res = simulate(body, 20.0, 60.0, MOCAP_SIM_NOISE_MTW, 13);
  mocap_table *truth = truth_angles(body, res);
  double worst[2];
  for (int m = 0; m < 2; ++m) {
    mocap_estimator_options eo = mocap_estimator_options_default();
    eo.use_magnetometer = m;
    mocap_gn_summary sum;
    mocap_estimator *e = estimate(body, res->rec, &eo, &sum);
    mocap_estimator_usage u;
    mocap_estimator_usage_get(e, &u);
    ck_assert_uint_eq(u.mag_terms, m ? mocap_estimator_num_steps(e) * body->n_sensors : 0);
    mocap_table *est = NULL;
    ck_assert_int_eq(mocap_estimator_joint_angles(e, &est), MOCAP_OK);
    mocap_compare_result *cr = NULL;
    mocap_error err;
    ck_assert_int_eq(mocap_compare_angles(est, truth, -INFINITY, INFINITY, &cr, &err), MOCAP_OK);
    worst[m] = 0;
    for (size_t i = 0; i < cr->n_columns; ++i) worst[m] = fmax(worst[m], cr->rmse_deg[i]);
    mocap_compare_result_destroy(&cr);
    mocap_table_destroy(&est);
    mocap_estimator_destroy(&e);
  }
  printf("magnetometer term: worst joint-angle RMSE %.3f deg without, %.3f deg with\n", worst[0], worst[1]);
  ck_assert_double_le(worst[1], 1.1 * worst[0] + 0.05);
  /* No MAGN channels. */
  mocap_recording *r = NULL;
  ck_assert_int_eq(mocap_recording_create(res->rec->n_sensors, res->rec->n_samples, res->rec->rate_hz,
                                          (const char *const *)res->rec->sensor_names, 0, &r),
                   MOCAP_OK);
  for (size_t s = 0; s < r->n_sensors; ++s) {
    memcpy(MOCAP_REC_ACC(r, s, 0), MOCAP_REC_ACC(res->rec, s, 0), r->n_samples * 3 * sizeof(double));
    memcpy(MOCAP_REC_GYR(r, s, 0), MOCAP_REC_GYR(res->rec, s, 0), r->n_samples * 3 * sizeof(double));
  }
  mocap_estimator_options eo = mocap_estimator_options_default();
  eo.use_magnetometer = 1;
  mocap_error err = expect_create_fails(body, r, &eo);
  assert_msg_has(&err, "needs MAGN channels");
  mocap_recording_destroy(&r);
  mocap_table_destroy(&truth);
  mocap_sim_destroy(&res);
  mocap_body_destroy(&body);
}
END_TEST

int main(void) {
  Suite *s = suite_create("estimator_calibration");
  TCase *cal = tcase_create("calibration");
  tcase_set_timeout(cal, 240);
  tcase_add_test(cal, test_self_calibration);
  tcase_add_test(cal, test_calibration_contradiction_reported);
  tcase_add_test(cal, test_magnetometer_term);
  suite_add_tcase(s, cal);
  return tu_run_suite(s);
}
