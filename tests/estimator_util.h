/* estimator_util.h: what the estimator's tests share (test_estimator.c,
 * test_estimator_calibration.c): the lower body, a simulated walk, a solve
 * that must converge, the truth's joint angles, and error-message checks. */
#ifndef MOCAP_TEST_ESTIMATOR_UTIL_H
#define MOCAP_TEST_ESTIMATOR_UTIL_H

#include <check.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <mocap/mocap.h>

#include "test_util.h"

static inline mocap_body *load_lower_body(void) {
  char *path = tu_src("models/lower_body.json");
  mocap_body *body = NULL;
  mocap_error err;
  ck_assert_msg(mocap_body_load(path, &body, &err) == MOCAP_OK, "%s", err.msg);
  free(path);
  return body;
}

static inline mocap_sim_result *simulate(const mocap_body *body, double duration, double imu_rate, mocap_sim_noise noise,
                                         uint64_t seed) {
  return tu_sim_run(body, MOCAP_SIM_WALK, duration, imu_rate, noise, seed);
}

static inline mocap_estimator *estimate(const mocap_body *body, const mocap_recording *rec,
                                 const mocap_estimator_options *eo, mocap_gn_summary *sum) {
  mocap_estimator *e = NULL;
  mocap_error err;
  mocap_error_clear(&err);
  ck_assert_msg(mocap_estimator_create(body, rec, eo, &e, &err) == MOCAP_OK, "%s", err.msg);
  mocap_gn_options go = mocap_gn_options_default();
  int st = mocap_gn_solve(mocap_estimator_problem(e), &go, sum, &err);
  ck_assert_msg(st == MOCAP_OK && sum->converged, "gn: %s (%s) after %d iterations", mocap_status_string(st), err.msg,
                sum->iterations);
  return e;
}

static inline mocap_table *truth_angles(const mocap_body *body, const mocap_sim_result *res) {
  mocap_table *t = NULL;
  ck_assert_int_eq(mocap_angles_table(body, res->n_samples, res->time, res->seg_quat, &t), MOCAP_OK);
  return t;
}

static inline int column_of(const mocap_compare_result *r, const char *joint, const char *angle) {
  for (size_t i = 0; i < r->n_columns; ++i)
    if (!strcmp(r->joint[i], joint) && !strcmp(r->angle[i], angle)) return (int)i;
  return -1;
}

static inline void assert_msg_has(const mocap_error *err, const char *needle) {
  ck_assert_msg(strstr(err->msg, needle) != NULL, "error '%s' lacks '%s'", err->msg, needle);
}

/* Creates the estimator, expecting failure; returns the error. */
static inline mocap_error expect_create_fails(const mocap_body *body, const mocap_recording *rec,
                                       const mocap_estimator_options *eo) {
  mocap_estimator *e = (mocap_estimator *)1; /* must be reset to NULL */
  mocap_error err;
  mocap_error_clear(&err);
  int st = mocap_estimator_create(body, rec, eo, &e, &err);
  ck_assert_int_lt(st, 0);
  ck_assert_int_eq(err.status, st);
  ck_assert_ptr_null(e);
  ck_assert_msg(err.msg[0] != '\0', "empty error message");
  return err;
}

#endif
