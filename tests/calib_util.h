/* calib_util.h: what the calibration tests share (test_calib.c,
 * test_calib_unseen.c): a bundled model, a calibration that must succeed,
 * the sensors' errors against the truth, and the knees' RMSE of a solve. */
#ifndef MOCAP_TEST_CALIB_UTIL_H
#define MOCAP_TEST_CALIB_UTIL_H

#include <check.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "mocap/mocap.h"
#include "test_util.h"

/* Tolerances both files assert (measured values in docs/calibration.md):
 * every sensor's orientation error on the simulated walks, and a solve with
 * the calibrated body against one with the true body (knee flexion RMSE). */
#define ORI_TOL_DEG 3.0
#define KNEE_RMSE_EXTRA_DEG 2.0

static inline mocap_body *load_model(const char *name) {
  char *p = tu_src(name);
  mocap_body *b = NULL;
  mocap_error err;
  ck_assert_int_eq(mocap_body_load(p, &b, &err), MOCAP_OK);
  free(p);
  return b;
}

/* Largest and mean orientation (deg) and offset (m) errors of cal against truth. */
/* mocap_calib_run, which must succeed (the error message otherwise). */
static inline void calibrate_ok(const mocap_body *tmpl, const mocap_recording *rec, const mocap_channels *jc,
                         const mocap_calib_options *o, mocap_body **cal, mocap_calib_report **rep) {
  mocap_error err;
  ck_assert_msg(mocap_calib_run(tmpl, rec, jc, o, cal, rep, &err) == MOCAP_OK, "%s", err.msg);
}

static inline void errors(const mocap_body *truth, const mocap_body *cal, const char *label, double *ori_max,
                   double *off_max, double *off_mean) {
  *ori_max = *off_max = *off_mean = 0;
  printf("%s\n  %-16s %9s %9s\n", label, "sensor", "ori deg", "offset mm");
  for (size_t s = 0; s < truth->n_sensors; s++) {
    double a = mocap_quat_angle_between(truth->sensors[s].q_bs, cal->sensors[s].q_bs) * MOCAP_RAD2DEG, d[3];
    mocap_vec3_sub(truth->sensors[s].offset, cal->sensors[s].offset, d);
    double e = mocap_vec3_norm(d);
    printf("  %-16s %9.2f %9.1f\n", truth->sensors[s].name, a, 1000 * e);
    ck_assert(isfinite(a) && isfinite(e));
    if (a > *ori_max) *ori_max = a;
    if (e > *off_max) *off_max = e;
    *off_mean += e / (double)truth->n_sensors;
  }
  printf("  max %.2f deg, max %.1f mm, mean %.1f mm\n", *ori_max, 1000 * *off_max, 1000 * *off_mean);
  fflush(stdout);
}

/* RMSE of r_knee.flexion and l_knee.flexion of a solve against the truth. */
static inline void knee_rmse(const char *est_path, const char *truth_path, double rmse[2]) {
  mocap_table *est = NULL, *ref = NULL;
  mocap_error err;
  ck_assert_msg(mocap_table_read(est_path, &est, &err) == MOCAP_OK, "%s", err.msg);
  ck_assert_msg(mocap_table_read(truth_path, &ref, &err) == MOCAP_OK, "%s", err.msg);
  mocap_compare_result *c = NULL;
  ck_assert_msg(mocap_compare_angles(est, ref, -INFINITY, INFINITY, &c, &err) == MOCAP_OK, "%s", err.msg);
  rmse[0] = rmse[1] = NAN;
  for (size_t i = 0; i < c->n_columns; i++) {
    if (strcmp(c->angle[i], "flexion")) continue;
    if (!strcmp(c->joint[i], "r_knee")) rmse[0] = c->rmse_deg[i];
    if (!strcmp(c->joint[i], "l_knee")) rmse[1] = c->rmse_deg[i];
  }
  ck_assert(isfinite(rmse[0]) && isfinite(rmse[1]));
  mocap_compare_result_destroy(&c);
  mocap_table_destroy(&est);
  mocap_table_destroy(&ref);
}

#endif
