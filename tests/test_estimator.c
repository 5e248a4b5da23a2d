/* test_estimator.c: the estimator end to end on simulated walks (accuracy
 * against the simulator's truth, noiseless and with MTw-class noise), its
 * errors on bad input, noise files, the ablation switches, the gyroscope
 * baseline, the joint-angle comparison (compare.h), and `mocap solve` run as
 * a user runs it. Self-calibration and the magnetometer term:
 * test_estimator_calibration.c. */
#define _POSIX_C_SOURCE 200809L
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <mocap/mocap.h>

#include "estimator_util.h"
#include "test_util.h"

/* Named tolerances. */
#define TOL_NOISELESS_DEG 0.5  /* max joint-angle error, noiseless walk */
#define TOL_JOINT_GAP_M 1e-6   /* joints connected (constraint 3) */
#define TOL_KNEE_RMSE_DEG 2.0  /* knee flexion RMSE with MTw noise */
#define TOL_COMPARE 1e-9       /* the comparison's own arithmetic (deg) */
#define TOL_START_HEADING_DEG 30.0  /* a segment's start heading relative to the root, no still phase */
#define TOL_NO_STILL_KNEE_DEG 1.5   /* knee flexion RMSE, no still phase */
#define TOL_NO_STILL_ANGLE_DEG 3.0  /* every other joint angle, no still phase */
#define MAX_NO_STILL_ITERATIONS 20

/* ---- helpers -------------------------------------------------------------- */

/* ---- (a) noiseless walk: the truth is reproduced ------------------------------ */

START_TEST(test_noiseless_walk) {
  mocap_body *body = load_lower_body();
  mocap_sim_result *res = simulate(body, 6.0, 120.0, MOCAP_SIM_NOISE_NONE, 1);
  mocap_estimator_options eo = mocap_estimator_options_default();
  eo.rate_hz = 30.0;
  mocap_gn_summary sum;
  mocap_estimator *e = estimate(body, res->rec, &eo, &sum);
  ck_assert_uint_eq(mocap_estimator_num_steps(e), 6 * 30 + 1);
  ck_assert_double_eq_tol(mocap_estimator_step(e), 1.0 / 30.0, 1e-15);

  mocap_table *est = NULL, *ref = truth_angles(body, res);
  ck_assert_int_eq(mocap_estimator_joint_angles(e, &est), MOCAP_OK);
  mocap_compare_result *cmp = NULL;
  mocap_error err;
  ck_assert_msg(mocap_compare_angles(est, ref, -INFINITY, INFINITY, &cmp, &err) == MOCAP_OK, "%s", err.msg);
  ck_assert_uint_eq(cmp->n_columns, 3 * body->n_joints);
  ck_assert_uint_eq(cmp->n_rows, est->n_rows);
  ck_assert_uint_eq(cmp->n_exact, est->n_rows); /* 30 Hz divides 120 Hz: every row matches exactly */
  ck_assert_msg(cmp->worst_max_deg < TOL_NOISELESS_DEG, "%s.%s off by %.3f deg", cmp->joint[cmp->worst_max_column],
                cmp->angle[cmp->worst_max_column], cmp->worst_max_deg);
  /* The walk moves the knees: a comparison against a still reference would not pass. */
  int kf = column_of(cmp, "r_knee", "flexion");
  ck_assert_int_ge(kf, 0);

  /* Joint gaps from the segment poses themselves, not only the solver's word. */
  ck_assert_double_le(sum.max_violation, TOL_JOINT_GAP_M);
  double gap = 0.0;
  for (size_t t = 0; t < mocap_estimator_num_steps(e); ++t)
    for (size_t j = 0; j < body->n_joints; ++j) {
      const mocap_joint *J = &body->joints[j];
      double a[3], b[3];
      mocap_quat_rotate(mocap_estimator_segment_quat(e, t, (size_t)J->parent), J->parent_offset, a);
      mocap_quat_rotate(mocap_estimator_segment_quat(e, t, (size_t)J->child), J->child_offset, b);
      const double *pm = mocap_estimator_segment_pos(e, t, (size_t)J->parent);
      const double *pn = mocap_estimator_segment_pos(e, t, (size_t)J->child);
      for (int i = 0; i < 3; ++i) gap = fmax(gap, fabs(pm[i] + a[i] - pn[i] - b[i]));
    }
  ck_assert_msg(gap < TOL_JOINT_GAP_M, "joint gap %g m", gap);

  /* (f) The gyroscope baseline has the estimate's layout. */
  mocap_table *base = NULL;
  ck_assert_int_eq(mocap_estimator_gyro_baseline(e, &base), MOCAP_OK);
  ck_assert_uint_eq(base->n_rows, est->n_rows);
  ck_assert_uint_eq(base->n_cols, est->n_cols);
  for (size_t c = 0; c < est->n_cols; ++c) ck_assert_str_eq(base->names[c], est->names[c]);
  for (size_t r = 0; r < est->n_rows; ++r)
    ck_assert_double_eq_tol(base->data[r * base->n_cols], est->data[r * est->n_cols], 1e-12);

  mocap_table_destroy(&base);
  mocap_compare_result_destroy(&cmp);
  ck_assert_ptr_null(cmp);
  mocap_table_destroy(&est);
  mocap_table_destroy(&ref);
  mocap_estimator_destroy(&e);
  ck_assert_ptr_null(e);
  mocap_sim_destroy(&res);
  mocap_body_destroy(&body);
}
END_TEST

/* ---- (b) MTw-class noise: knee flexion within 2 deg RMSE -------------------- */

START_TEST(test_mtw_walk) {
  mocap_body *body = load_lower_body();
  mocap_sim_result *res = simulate(body, 10.0, 120.0, MOCAP_SIM_NOISE_MTW, 7);
  mocap_estimator_options eo = mocap_estimator_options_default();
  eo.rate_hz = 30.0;
  mocap_gn_summary sum;
  mocap_estimator *e = estimate(body, res->rec, &eo, &sum);
  mocap_table *est = NULL, *ref = truth_angles(body, res), *base = NULL;
  ck_assert_int_eq(mocap_estimator_joint_angles(e, &est), MOCAP_OK);
  ck_assert_int_eq(mocap_estimator_gyro_baseline(e, &base), MOCAP_OK);
  mocap_compare_result *cmp = NULL, *cb = NULL;
  mocap_error err;
  ck_assert_msg(mocap_compare_angles(est, ref, -INFINITY, INFINITY, &cmp, &err) == MOCAP_OK, "%s", err.msg);
  ck_assert_msg(mocap_compare_angles(base, ref, -INFINITY, INFINITY, &cb, &err) == MOCAP_OK, "%s", err.msg);
  const char *knees[2] = {"r_knee", "l_knee"};
  for (int k = 0; k < 2; ++k) {
    int c = column_of(cmp, knees[k], "flexion");
    ck_assert_int_ge(c, 0);
    ck_assert_msg(cmp->rmse_deg[c] < TOL_KNEE_RMSE_DEG, "%s flexion RMSE %.3f deg", knees[k], cmp->rmse_deg[c]);
    ck_assert_uint_eq(cmp->n[c], est->n_rows);
  }
  /* The constraints hold with noise too. */
  ck_assert_double_le(sum.max_violation, TOL_JOINT_GAP_M);
  mocap_compare_result_destroy(&cmp);
  mocap_compare_result_destroy(&cb);
  mocap_table_destroy(&est);
  mocap_table_destroy(&ref);
  mocap_table_destroy(&base);
  mocap_estimator_destroy(&e);
  mocap_sim_destroy(&res);
  mocap_body_destroy(&body);
}
END_TEST

/* ---- (e) the ablation switches build and solve ------------------------------ */

START_TEST(test_ablations) {
  mocap_body *body = load_lower_body();
  mocap_sim_result *res = simulate(body, 4.0, 60.0, MOCAP_SIM_NOISE_MTW, 3);
  mocap_estimator_options full = mocap_estimator_options_default();
  mocap_estimator *ef = NULL;
  mocap_error err;
  ck_assert_msg(mocap_estimator_create(body, res->rec, &full, &ef, &err) == MOCAP_OK, "%s", err.msg);
  size_t res_full = mocap_problem_num_residuals(mocap_estimator_problem(ef));
  size_t var_full = mocap_problem_num_variables(mocap_estimator_problem(ef));
  mocap_estimator_usage uf;
  mocap_estimator_usage_get(ef, &uf);
  mocap_estimator_destroy(&ef);
  /* The simulator stands 2.5 s: every sensor starts still. */
  ck_assert_uint_eq(uf.start_still_sensors, body->n_sensors);
  ck_assert_uint_gt(uf.still_velocity_terms, body->n_sensors * 30);
  ck_assert_uint_gt(uf.still_rate_terms, body->n_sensors * 29);
  for (int v = 0; v < 4; ++v) {
    mocap_estimator_options eo = mocap_estimator_options_default();
    eo.use_hinge = v != 0;
    eo.use_mean_acc = v != 1;
    if (v == 2) eo.init = MOCAP_INIT_ZERO;
    eo.use_still = v != 3;
    eo.use_stance = v != 3;
    mocap_gn_summary sum;
    mocap_estimator *e = estimate(body, res->rec, &eo, &sum);
    size_t nr = mocap_problem_num_residuals(mocap_estimator_problem(e));
    size_t nv = mocap_problem_num_variables(mocap_estimator_problem(e));
    size_t N = mocap_estimator_num_steps(e);
    if (v == 0) { /* two knees, two hinge rows each per step */
      ck_assert_uint_eq(nr, res_full - 2 * 2 * N);
      ck_assert_uint_eq(nv, var_full);
    } else if (v == 1) { /* the mean-acceleration states are held, their terms gone */
      ck_assert_uint_eq(nv, var_full - 3 * N);
      ck_assert_uint_eq(nr, res_full - 3 * N - 3 * (N - 1));
    } else if (v == 3) {
      /* Without the still-phase priors: no zero velocity and no zero rate,
       * and the root keeps a step-0 velocity prior as the gauge. */
      ck_assert_uint_eq(nr, res_full - 3 * (uf.still_velocity_terms - 1) - 3 * uf.still_rate_terms - 3 * uf.stance_terms);
    } else {
      ck_assert_uint_eq(nr, res_full);
    }
    ck_assert_double_le(sum.max_violation, TOL_JOINT_GAP_M);
    mocap_table *ja = NULL;
    ck_assert_int_eq(mocap_estimator_joint_angles(e, &ja), MOCAP_OK);
    for (size_t i = 0; i < ja->n_rows * ja->n_cols; ++i) ck_assert(isfinite(ja->data[i]));
    mocap_table_destroy(&ja);
    mocap_estimator_destroy(&e);
  }
  mocap_sim_destroy(&res);
  mocap_body_destroy(&body);
}
END_TEST


/* ---- (g) no still phase anywhere: the filter start ------------------------ */

/* The rotation about L's z that best turns frame a onto frame b (both q^{LX}),
 * over the horizontal parts of their axes. */
static double heading_between(const double qa[4], const double qb[4]) {
  double Ra[9], Rb[9], sn = 0.0, cs = 0.0;
  mocap_quat_to_rotmat(qa, Ra);
  mocap_quat_to_rotmat(qb, Rb);
  for (int i = 0; i < 3; ++i) {
    sn += Ra[i] * Rb[3 + i] - Ra[3 + i] * Rb[i];
    cs += Ra[i] * Rb[i] + Ra[3 + i] * Rb[3 + i];
  }
  return atan2(sn, cs);
}

/* A walk cut mid-stride, never still: every sensor starts from the
 * orientation filter. With MAGN channels its heading comes from the
 * magnetometer (before, the filter's own heading was kept, 45-180 deg off,
 * and the 10 deg heading prior was centred on it: a 60 s walk ended with the
 * hips turned, 92 deg RMSE); without them each segment is turned to face the
 * root. Either way the segments start facing the way the truth's do, and the
 * solve converges to the right joint angles. */
START_TEST(test_no_still_walk) {
  mocap_body *body = load_lower_body();
  mocap_sim_options so = mocap_sim_options_default();
  so.motion = MOCAP_SIM_WALK;
  so.duration_s = 12.0;
  so.imu_rate_hz = 60.0;
  so.noise = MOCAP_SIM_NOISE_MTW;
  so.seed = 3;
  so.no_still_start = 1;
  mocap_sim_result *res = NULL;
  mocap_error err;
  ck_assert_msg(mocap_sim_run(body, &so, &res, &err) == MOCAP_OK, "%s", err.msg);
  ck_assert_ptr_nonnull(res->rec->mag);
  mocap_table *truth = truth_angles(body, res);
  mocap_recording *nomag = NULL;
  ck_assert_int_eq(mocap_recording_create(res->rec->n_sensors, res->rec->n_samples, res->rec->rate_hz,
                                          (const char *const *)res->rec->sensor_names, 0, &nomag),
                   MOCAP_OK);
  for (size_t s = 0; s < nomag->n_sensors; ++s) {
    memcpy(MOCAP_REC_ACC(nomag, s, 0), MOCAP_REC_ACC(res->rec, s, 0), nomag->n_samples * 3 * sizeof(double));
    memcpy(MOCAP_REC_GYR(nomag, s, 0), MOCAP_REC_GYR(res->rec, s, 0), nomag->n_samples * 3 * sizeof(double));
  }
  const mocap_recording *recs[2] = {res->rec, nomag};
  for (int m = 0; m < 2; ++m) {
    mocap_estimator_options eo = mocap_estimator_options_default();
    eo.rate_hz = 30.0;
    mocap_estimator *e = NULL;
    ck_assert_msg(mocap_estimator_create(body, recs[m], &eo, &e, &err) == MOCAP_OK, "%s", err.msg);
    mocap_estimator_usage u;
    mocap_estimator_usage_get(e, &u);
    ck_assert_uint_eq(u.start_still_sensors, 0);
    ck_assert_uint_eq(u.filter_init_sensors, body->n_sensors);
    /* The start: each segment's heading relative to the root's at step 0,
     * against the truth's (the magnetometer's 5 deg per-sensor error and
     * the hips' own rotation allowed for). */
    const size_t r = (size_t)body->root;
    for (size_t j = 0; j < body->n_segments; ++j) {
      const double est = heading_between(mocap_estimator_segment_quat(e, 0, j), mocap_estimator_segment_quat(e, 0, r));
      const double tru = heading_between(res->seg_quat + 4 * j, res->seg_quat + 4 * r);
      double d = remainder(est - tru, 360.0 * MOCAP_DEG2RAD);
      ck_assert_msg(fabs(d) < TOL_START_HEADING_DEG * MOCAP_DEG2RAD, "%s: segment %s starts %.1f deg off",
                    m ? "no MAGN" : "MAGN", body->segments[j].name, d / MOCAP_DEG2RAD);
    }
    mocap_gn_options go = mocap_gn_options_default();
    mocap_gn_summary sum;
    int st = mocap_gn_solve(mocap_estimator_problem(e), &go, &sum, &err);
    ck_assert_msg(st == MOCAP_OK && sum.converged, "%s: gn %s after %d iterations", m ? "no MAGN" : "MAGN",
                  mocap_status_string(st), sum.iterations);
    ck_assert_int_le(sum.iterations, MAX_NO_STILL_ITERATIONS);
    mocap_table *est = NULL;
    ck_assert_int_eq(mocap_estimator_joint_angles(e, &est), MOCAP_OK);
    mocap_compare_result *cr = NULL;
    ck_assert_int_eq(mocap_compare_angles(est, truth, -INFINITY, INFINITY, &cr, &err), MOCAP_OK);
    printf("no still phase (%s): %d iterations, worst joint-angle RMSE %.3f deg (%s.%s)\n", m ? "no MAGN" : "MAGN",
           sum.iterations, cr->worst_rmse_deg, cr->joint[cr->worst_rmse_column], cr->angle[cr->worst_rmse_column]);
    for (size_t i = 0; i < cr->n_columns; ++i) {
      const double tol = strstr(cr->joint[i], "knee") && !strcmp(cr->angle[i], "flexion") ? TOL_NO_STILL_KNEE_DEG
                                                                                             : TOL_NO_STILL_ANGLE_DEG;
      ck_assert_msg(cr->rmse_deg[i] < tol, "%s: %s.%s RMSE %.3f deg", m ? "no MAGN" : "MAGN", cr->joint[i], cr->angle[i],
                    cr->rmse_deg[i]);
    }
    mocap_compare_result_destroy(&cr);
    mocap_table_destroy(&est);
    mocap_estimator_destroy(&e);
  }
  mocap_recording_destroy(&nomag);
  mocap_table_destroy(&truth);
  mocap_sim_destroy(&res);
  mocap_body_destroy(&body);
}
END_TEST

/* ---- (c) bad inputs: a clear error, no crash -------------------------------- */

START_TEST(test_bad_inputs) {
  mocap_body *body = load_lower_body();
  mocap_sim_result *res = simulate(body, 3.0, 60.0, MOCAP_SIM_NOISE_NONE, 2);
  mocap_estimator_options eo = mocap_estimator_options_default();
  mocap_error err;

  /* Too short for one interval: 60 Hz / 30 Hz needs 3 samples. */
  {
    mocap_recording *rec = NULL;
    ck_assert_int_eq(mocap_recording_create(body->n_sensors, 2, 60.0, (const char *const *)res->rec->sensor_names, 0,
                                            &rec),
                     MOCAP_OK);
    for (size_t s = 0; s < rec->n_sensors; ++s)
      for (size_t k = 0; k < 2; ++k) {
        MOCAP_REC_ACC(rec, s, k)[2] = 9.81;
        MOCAP_REC_GYR(rec, s, k)[0] = 0.01;
      }
    err = expect_create_fails(body, rec, &eo);
    assert_msg_has(&err, "too short");
    mocap_recording_destroy(&rec);
  }
  /* A dead sensor: its accelerometer constant zero. */
  {
    mocap_recording *rec = res->rec;
    size_t s = 2;
    double *save = malloc(rec->n_samples * 3 * sizeof *save);
    memcpy(save, MOCAP_REC_ACC(rec, s, 0), rec->n_samples * 3 * sizeof *save);
    memset(MOCAP_REC_ACC(rec, s, 0), 0, rec->n_samples * 3 * sizeof(double));
    err = expect_create_fails(body, rec, &eo);
    assert_msg_has(&err, body->sensors[s].name);
    assert_msg_has(&err, "constant zero");
    memcpy(MOCAP_REC_ACC(rec, s, 0), save, rec->n_samples * 3 * sizeof *save);
    free(save);
  }
  /* The rate does not divide the IMU rate. */
  {
    mocap_estimator_options bad = eo;
    bad.rate_hz = 7.0;
    err = expect_create_fails(body, res->rec, &bad);
    assert_msg_has(&err, "divide");
    bad.rate_hz = -1.0;
    err = expect_create_fails(body, res->rec, &bad);
    assert_msg_has(&err, "rate");
  }
  /* The recording's sensors are not the body's: one missing, one renamed. */
  {
    mocap_recording *rec = NULL;
    ck_assert_int_eq(mocap_recording_create(body->n_sensors - 1, res->rec->n_samples, 60.0,
                                            (const char *const *)res->rec->sensor_names, 0, &rec),
                     MOCAP_OK);
    err = expect_create_fails(body, rec, &eo);
    assert_msg_has(&err, "sensors");
    mocap_recording_destroy(&rec);
    char *names[16];
    for (size_t s = 0; s < body->n_sensors; ++s) names[s] = res->rec->sensor_names[s];
    names[3] = "left_wrist_imu";
    ck_assert_int_eq(mocap_recording_create(body->n_sensors, res->rec->n_samples, 60.0, (const char *const *)names, 0,
                                            &rec),
                     MOCAP_OK);
    memcpy(rec->acc, res->rec->acc, rec->n_samples * rec->n_sensors * 3 * sizeof(double));
    memcpy(rec->gyr, res->rec->gyr, rec->n_samples * rec->n_sensors * 3 * sizeof(double));
    err = expect_create_fails(body, rec, &eo);
    assert_msg_has(&err, "left_wrist_imu");
    mocap_recording_destroy(&rec);
  }
  /* NaN in a channel: the loader rejects it naming the file and the line. */
  {
    char *dir = tu_mkdtemp();
    ck_assert_msg(mocap_recording_write(res->rec, dir, "sub-x_task-walk_tracksys-imu", &err) == MOCAP_OK, "%s", err.msg);
    char *path = tu_path(dir, "sub-x_task-walk_tracksys-imu_motion.tsv");
    mocap_recording *rec = NULL;
    ck_assert_msg(mocap_recording_load(path, body, &rec, &err) == MOCAP_OK, "%s", err.msg);
    mocap_recording_destroy(&rec);
    char *text = tu_read_file(path);
    ck_assert_ptr_nonnull(text);
    /* Replace the first field of line 5 with "nan". */
    char *line = text;
    for (int l = 1; l < 5; ++l) line = strchr(line, '\n') + 1;
    size_t head = (size_t)(line - text), flen = strcspn(line, "\t\n");
    size_t n = strlen(text) + 8;
    char *bad = malloc(n);
    snprintf(bad, n, "%.*snan%s", (int)head, text, line + flen);
    ck_assert_int_eq(tu_write_file(path, bad), 0);
    mocap_error_clear(&err);
    ck_assert_int_lt(mocap_recording_load(path, body, &rec, &err), 0);
    ck_assert_ptr_null(rec);
    char where[4200];
    snprintf(where, sizeof where, "%s:5", path);
    assert_msg_has(&err, where);
    free(bad);
    free(text);
    free(path);
    free(dir);
  }
  /* A body whose joints do not connect every segment. */
  {
    const char *json =
        "{\"name\": \"broken\", \"segments\": [{\"name\": \"a\"}, {\"name\": \"b\"}, {\"name\": \"c\"}],\n"
        " \"joints\": [{\"name\": \"j1\", \"parent\": \"a\", \"child\": \"b\", \"parent_offset\": [0,0,0],\n"
        "              \"child_offset\": [0,0,0], \"type\": \"ball\"}],\n"
        " \"sensors\": [{\"name\": \"s\", \"segment\": \"a\", \"offset\": [0,0,0], \"orientation\": [1,0,0,0]}]}";
    mocap_body *b = (mocap_body *)1;
    mocap_error_clear(&err);
    ck_assert_int_lt(mocap_body_parse(json, "broken.json", &b, &err), 0);
    ck_assert_ptr_null(b);
    assert_msg_has(&err, "broken.json");
    ck_assert_msg(strstr(err.msg, "'c'") || strstr(err.msg, "\"c\"") || strstr(err.msg, " c") ||
                      strstr(err.msg, "connect"),
                  "error '%s' names neither the segment nor the connection", err.msg);
  }
  /* NULL arguments. */
  {
    mocap_estimator *e = NULL;
    ck_assert_int_lt(mocap_estimator_create(NULL, res->rec, &eo, &e, &err), 0);
    ck_assert_int_lt(mocap_estimator_create(body, NULL, &eo, &e, &err), 0);
    ck_assert_ptr_null(e);
    mocap_estimator_destroy(NULL);
    mocap_estimator_destroy(&e);
  }
  mocap_sim_destroy(&res);
  mocap_body_destroy(&body);
}
END_TEST

/* ---- (d) noise files ------------------------------------------------------- */

static char *write_tmp(const char *dir, const char *name, const char *text) {
  char *p = tu_path(dir, name);
  ck_assert_int_eq(tu_write_file(p, text), 0);
  return p;
}

START_TEST(test_noise_files) {
  char *dir = tu_mkdtemp();
  mocap_error err;
  mocap_noise def = mocap_noise_default(), n;
  ck_assert_int_eq(mocap_noise_validate(&def, &err), MOCAP_OK);

  char *p = write_tmp(dir, "ok.json", "{\n  \"hinge\": 0.05,\n  \"dyn_v\": 0.004,\n  \"comment\": \"tuned\"\n}\n");
  ck_assert_msg(mocap_noise_load(p, &n, &err) == MOCAP_OK, "%s", err.msg);
  ck_assert_double_eq(n.hinge, 0.05);
  ck_assert_double_eq(n.dyn_v, 0.004);
  ck_assert_double_eq(n.placement_pos, def.placement_pos); /* the rest stays default */
  ck_assert_double_eq(n.gyro_density, def.gyro_density);
  ck_assert_double_eq(n.hinge_axial, 0.0); /* the default: as hinge */
  free(p);
  /* hinge_axial alone may be 0 ("as hinge"), or any positive value. */
  p = write_tmp(dir, "axial_ok.json", "{\"hinge_axial\": 0.3, \"hinge\": 0.02}");
  ck_assert_msg(mocap_noise_load(p, &n, &err) == MOCAP_OK, "%s", err.msg);
  ck_assert_double_eq(n.hinge_axial, 0.3);
  free(p);

  static const struct {
    const char *name, *text, *needle;
  } bad[] = {
      {"unknown.json", "{\"hinge\": 0.05, \"hinj\": 1}", "hinj"},
      {"string.json", "{\"hinge\": \"0.05\"}", "hinge"},
      {"negative.json", "{\"placement_pos\": -0.01}", "placement_pos"},
      {"zero.json", "{\"mean_acc_tau\": 0}", "mean_acc_tau"},
      {"axial.json", "{\"hinge_axial\": -0.1}", "hinge_axial"},
      {"array.json", "[1, 2]", "object"},
  };
  for (size_t i = 0; i < sizeof bad / sizeof bad[0]; ++i) {
    p = write_tmp(dir, bad[i].name, bad[i].text);
    mocap_noise keep = def;
    mocap_error_clear(&err);
    ck_assert_msg(mocap_noise_load(p, &keep, &err) < 0, "%s accepted", bad[i].name);
    assert_msg_has(&err, p);
    assert_msg_has(&err, bad[i].needle);
    ck_assert_double_eq(keep.hinge, def.hinge); /* untouched on failure */
    free(p);
  }
  /* A syntax error names the line. */
  p = write_tmp(dir, "syntax.json", "{\n  \"hinge\": 0.05,\n  \"dyn_v\" 0.004\n}\n");
  mocap_error_clear(&err);
  ck_assert_int_lt(mocap_noise_load(p, &n, &err), 0);
  char where[4200];
  snprintf(where, sizeof where, "%s:3", p);
  assert_msg_has(&err, where);
  free(p);
  p = tu_path(dir, "missing.json");
  ck_assert_int_lt(mocap_noise_load(p, &n, &err), 0);
  assert_msg_has(&err, p);
  free(p);

  /* Save and load give the same numbers, bit for bit. */
  mocap_noise m = def;
  m.hinge = 0.0123456789012345;
  m.acc_density = 1.0 / 3.0;
  m.mean_acc_tau = 2.5;
  m.hinge_axial = 0.2;
  p = tu_path(dir, "saved.json");
  ck_assert_msg(mocap_noise_save(&m, p, &err) == MOCAP_OK, "%s", err.msg);
  ck_assert_msg(mocap_noise_load(p, &n, &err) == MOCAP_OK, "%s", err.msg);
  const double *a = (const double *)&m, *b = (const double *)&n;
  ck_assert_uint_eq(sizeof m % sizeof(double), 0);
  for (size_t i = 0; i < sizeof m / sizeof(double); ++i) ck_assert_double_eq(a[i], b[i]);
  free(p);
  free(dir);
}
END_TEST

/* ---- compare.h ------------------------------------------------------------- */

static mocap_table *angle_table(size_t rows, const char *const *names, size_t cols) {
  mocap_table *t = NULL;
  ck_assert_int_eq(mocap_table_create(rows, cols, names, &t), MOCAP_OK);
  return t;
}

START_TEST(test_compare) {
  /* Reference at 100 Hz, estimate at 30 Hz (so most rows interpolate),
   * known errors: a constant 1 deg on flexion, a sine on abduction, and a
   * reference crossing +-180 on rotation. */
  const char *rn[] = {"time", "k.flexion", "k.abduction", "k.rotation", "other.flexion"};
  const char *en[] = {"time", "k.rotation", "k.flexion", "k.abduction", "est_only.flexion"};
  size_t nr = 301, ne = 91;
  mocap_table *ref = angle_table(nr, rn, 5), *est = angle_table(ne, en, 5);
  for (size_t k = 0; k < nr; ++k) {
    double t = (double)k / 100.0, *r = ref->data + k * 5;
    r[0] = t;
    r[1] = 30.0 * t;                             /* linear: interpolation is exact */
    r[2] = 5.0 * t;
    r[3] = 179.0 + 2.0 * t;                      /* 179 .. 185: wraps */
    if (r[3] >= 180.0) r[3] -= 360.0;
    r[4] = 0.0;
  }
  double sum2 = 0, sum = 0, mx = 0;
  for (size_t k = 0; k < ne; ++k) {
    double t = (double)k / 30.0, *e = est->data + k * 5;
    double d = 0.5 * sin(3.0 * t);
    e[0] = t;
    e[2] = 30.0 * t + 1.0;
    e[3] = 5.0 * t + d;
    e[1] = 179.0 + 2.0 * t - 0.25;               /* stays unwrapped in the estimate */
    e[4] = 42.0;
    sum += d;
    sum2 += d * d;
    mx = fmax(mx, fabs(d));
  }
  mocap_compare_result *r = NULL;
  mocap_error err;
  ck_assert_msg(mocap_compare_angles(est, ref, -INFINITY, INFINITY, &r, &err) == MOCAP_OK, "%s", err.msg);
  ck_assert_uint_eq(r->n_columns, 3); /* only the columns in both, estimate order */
  ck_assert_str_eq(r->joint[0], "k");
  ck_assert_str_eq(r->angle[0], "rotation");
  ck_assert_str_eq(r->angle[1], "flexion");
  ck_assert_uint_eq(r->n_rows, ne);
  ck_assert_uint_eq(r->n_exact, 31); /* t = 0, 0.1, ..., 3.0 */
  ck_assert_double_eq_tol(r->rmse_deg[1], 1.0, TOL_COMPARE);
  ck_assert_double_eq_tol(r->mean_deg[1], 1.0, TOL_COMPARE);
  ck_assert_double_eq_tol(r->max_deg[1], 1.0, TOL_COMPARE);
  ck_assert_double_eq_tol(r->rmse_deg[2], sqrt(sum2 / (double)ne), TOL_COMPARE);
  ck_assert_double_eq_tol(r->mean_deg[2], sum / (double)ne, TOL_COMPARE);
  ck_assert_double_eq_tol(r->max_deg[2], mx, TOL_COMPARE);
  ck_assert_double_eq_tol(r->mean_deg[0], -0.25, TOL_COMPARE); /* wrapped: not ~ 360 */
  ck_assert_double_eq_tol(r->max_deg[0], 0.25, TOL_COMPARE);
  ck_assert_int_eq(r->worst_rmse_column, 1);
  ck_assert_double_eq_tol(r->worst_rmse_deg, 1.0, TOL_COMPARE);
  ck_assert_int_eq(r->worst_max_column, 1);
  /* The report. */
  char *dir = tu_mkdtemp(), *path = tu_path(dir, "errors.tsv");
  ck_assert_msg(mocap_compare_write(r, path, &err) == MOCAP_OK, "%s", err.msg);
  char *text = tu_read_file(path);
  ck_assert_ptr_nonnull(text);
  ck_assert_msg(strncmp(text, "joint\tangle\trmse_deg\tmax_deg\tmean_deg\tn\n", 39) == 0, "header: %s", text);
  ck_assert_ptr_nonnull(strstr(text, "k\tflexion\t1\t1\t1\t91\n"));
  free(text);
  mocap_compare_result_destroy(&r);
  ck_assert_ptr_null(r);
  mocap_compare_result_destroy(NULL);

  /* A window: t in [1, 2] s. */
  ck_assert_int_eq(mocap_compare_angles(est, ref, 1.0, 2.0, &r, &err), MOCAP_OK);
  ck_assert_uint_eq(r->n_rows, 31);
  mocap_compare_result_destroy(&r);
  /* Errors. */
  ck_assert_int_lt(mocap_compare_angles(est, ref, 2.0, 1.0, &r, &err), 0);
  ck_assert_ptr_null(r);
  ck_assert_int_lt(mocap_compare_angles(est, ref, 10.0, 20.0, &r, &err), 0);
  assert_msg_has(&err, "no estimate row");
  const char *bn[] = {"time", "x.y"};
  mocap_table *other = angle_table(3, bn, 2);
  for (size_t k = 0; k < 3; ++k) other->data[k * 2] = (double)k;
  ck_assert_int_lt(mocap_compare_angles(est, other, -INFINITY, INFINITY, &r, &err), 0);
  assert_msg_has(&err, "no '<joint>.<angle>' column");
  other->data[2] = 0.0; /* time not increasing */
  ck_assert_int_lt(mocap_compare_angles(other, other, -INFINITY, INFINITY, &r, &err), 0);
  assert_msg_has(&err, "not after");
  est->data[5 * 5 + 2] = NAN;
  ck_assert_int_lt(mocap_compare_angles(est, ref, -INFINITY, INFINITY, &r, &err), 0);
  assert_msg_has(&err, "k.flexion");
  ck_assert_ptr_null(r);
  mocap_table_destroy(&other);
  mocap_table_destroy(&ref);
  mocap_table_destroy(&est);
  free(path);
  free(dir);
}
END_TEST

/* ---- `mocap solve` as a user runs it ----------------------------------------- */


START_TEST(test_solve_app) {
  ck_assert_msg(tu_exists(MOCAP_APP), "the mocap executable %s is not built", MOCAP_APP);
  char *dir = tu_mkdtemp(), *err = NULL;
  ck_assert_int_eq(tu_run_app(&err, "simulate -q --body lower_body --duration 4 --imu-rate 60 --seed 5 --out %s/sim", dir), 0);
  free(err);
  char rec[4200];
  snprintf(rec, sizeof rec, "%s/sim/sub-sim_task-walk_tracksys-imu_motion.tsv", dir);
  ck_assert_int_eq(tu_run_app(&err, "solve -q --body lower_body --recording %s --rate 30 --out %s/out", rec, dir), 0);
  free(err);
  const char *outs[] = {"joint_angles.tsv", "segments.tsv", "sensors.tsv", "summary.json"};
  char path[4400];
  for (int i = 0; i < 4; ++i) {
    snprintf(path, sizeof path, "%s/out/%s", dir, outs[i]);
    ck_assert_msg(tu_exists(path), "missing %s", path);
  }
  snprintf(path, sizeof path, "%s/out/summary.json", dir);
  char *js = tu_read_file(path);
  ck_assert_ptr_nonnull(js);
  const char *keys[] = {"solver", "converged", "iterations", "final_cost", "max_constraint_violation", "wall_time_s",
                        "variables", "residuals", "constraints", "rate_hz", "duration_s"};
  for (size_t i = 0; i < sizeof keys / sizeof keys[0]; ++i) {
    char k[64];
    snprintf(k, sizeof k, "\"%s\":", keys[i]);
    ck_assert_msg(strstr(js, k), "summary.json lacks %s", k);
  }
  ck_assert_ptr_nonnull(strstr(js, "\"converged\": true"));
  ck_assert_ptr_nonnull(strstr(js, "\"rate_hz\": 30"));
  free(js);
  /* The joint-angle table reads back with the angles layout. */
  snprintf(path, sizeof path, "%s/out/joint_angles.tsv", dir);
  mocap_table *ja = NULL;
  mocap_error e;
  ck_assert_msg(mocap_table_read(path, &ja, &e) == MOCAP_OK, "%s", e.msg);
  ck_assert_int_eq(mocap_table_find(ja, "time"), 0);
  ck_assert_int_ge(mocap_table_find(ja, "r_knee.flexion"), 0);
  ck_assert_uint_eq(ja->n_rows, 4 * 30 + 1);
  mocap_table_destroy(&ja);

  /* Bad usage: exit 2, one line. */
  ck_assert_int_eq(tu_run_app(&err, "solve --recording %s --out %s/x", rec, dir), 2);
  tu_assert_one_line_error(err, "--body is required");
  free(err);
  ck_assert_int_eq(tu_run_app(&err, "solve --body lower_body --recording %s --out %s/x --rate abc", rec, dir), 2);
  tu_assert_one_line_error(err, "--rate");
  free(err);
  ck_assert_int_eq(tu_run_app(&err, "solve --body lower_body --recording %s --out %s/x --linear-solver qr", rec, dir), 2);
  tu_assert_one_line_error(err, "qr");
  free(err);
  /* Bad input: exit 1, one line naming the file; no output folder made. */
  ck_assert_int_eq(tu_run_app(&err, "solve --body lower_body --recording %s/none_motion.tsv --out %s/y", dir, dir), 1);
  tu_assert_one_line_error(err, "none_motion.tsv");
  free(err);
  snprintf(path, sizeof path, "%s/y/joint_angles.tsv", dir);
  ck_assert(!tu_exists(path));
  /* check-jacobians on the same recording passes. */
  ck_assert_int_eq(tu_run_app(&err, "check-jacobians -q --recording %s --points 1", rec), 0);
  free(err);
  ck_assert_int_eq(tu_run_app(&err, "check-jacobians --points -3"), 2);
  tu_assert_one_line_error(err, "--points");
  free(err);
  free(dir);
}
END_TEST

int main(void) {
  Suite *s = suite_create("estimator");
  TCase *acc = tcase_create("accuracy");
  tcase_set_timeout(acc, 120);
  tcase_add_test(acc, test_noiseless_walk);
  tcase_add_test(acc, test_mtw_walk);
  tcase_add_test(acc, test_ablations);
  tcase_add_test(acc, test_no_still_walk);
  suite_add_tcase(s, acc);
  TCase *in = tcase_create("inputs");
  tcase_set_timeout(in, 60);
  tcase_add_test(in, test_bad_inputs);
  tcase_add_test(in, test_noise_files);
  tcase_add_test(in, test_compare);
  suite_add_tcase(s, in);
  TCase *app = tcase_create("app");
  tcase_set_timeout(app, 120);
  tcase_add_test(app, test_solve_app);
  suite_add_tcase(s, app);
  return tu_run_suite(s);
}
