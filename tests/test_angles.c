/* test_angles.c: Check suite of the joint-angle convention (mocap/angles.h):
 * R = Ry(flexion) Rx(abduction) Rz(rotation), degrees. Round trips on random
 * rotations, known single-axis cases, the sign of knee and hip flexion in the
 * body's frames (x anterior, y left, z up), and the table layout. */
#include <check.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "mocap/anatomy.h"
#include "mocap/angles.h"
#include "mocap/sim.h"
#include "mocap/body.h"
#include "mocap/quat.h"
#include "sim/rng.h"
#include "test_util.h"

#define PI 3.14159265358979323846
#define DEG (PI / 180.0)
/* Round trip angles -> quaternion -> angles, degrees. */
#define TOL_ROUNDTRIP_DEG 1e-10
/* Quaternion comparisons (up to sign). */
#define TOL_QUAT 1e-12
#define N_RANDOM 2000

/* |q1 - q2| up to the sign of q. */
static double quat_dist(const double a[4], const double b[4]) {
  double dp = 0, dm = 0;
  for (int i = 0; i < 4; ++i) {
    dp += (a[i] - b[i]) * (a[i] - b[i]);
    dm += (a[i] + b[i]) * (a[i] + b[i]);
  }
  return sqrt(dp < dm ? dp : dm);
}

START_TEST(test_roundtrip_random) {
  mocap__rng r;
  mocap__rng_seed(&r, 42);
  double worst = 0.0;
  for (int n = 0; n < N_RANDOM; ++n) {
    /* Angles within the principal ranges, away from gimbal lock (|abd| = 90). */
    double deg[3] = {-180.0 + 360.0 * mocap__rng_uniform(&r), -85.0 + 170.0 * mocap__rng_uniform(&r),
                     -180.0 + 360.0 * mocap__rng_uniform(&r)};
    double q[4], back[3];
    mocap_angles_to_quat(deg, q);
    ck_assert_double_eq_tol(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3], 1.0, 1e-14);
    double R[9];
    mocap_quat_to_rotmat(q, R);
    mocap_angles_from_rotmat(R, back);
    for (int i = 0; i < 3; ++i) {
      double d = fabs(back[i] - deg[i]);
      if (d > 180.0) d = 360.0 - d; /* +-180 are the same angle */
      if (d > worst) worst = d;
    }
    /* And from random segment orientations: q_child = q_parent (x) q_rel. */
    double phi[3] = {mocap__rng_normal(&r), mocap__rng_normal(&r), mocap__rng_normal(&r)};
    double qp[4], qc[4], viaj[3], q2[4];
    mocap_quat_exp(phi, qp);
    mocap_quat_mul(qp, q, qc);
    mocap_angles_joint(qp, qc, viaj);
    mocap_angles_to_quat(viaj, q2);
    ck_assert_double_le(quat_dist(q, q2), 1e-12);
  }
  ck_assert_double_le(worst, TOL_ROUNDTRIP_DEG);
}
END_TEST

START_TEST(test_known_cases) {
  double deg[3], q[4];
  /* Pure Ry(30) is flexion 30. */
  double y[3] = {0, 1, 0}, x[3] = {1, 0, 0}, z[3] = {0, 0, 1};
  mocap_quat_from_axis_angle(y, 30.0 * DEG, q);
  double id[4] = {1, 0, 0, 0};
  mocap_angles_joint(id, q, deg);
  ck_assert_double_eq_tol(deg[0], 30.0, 1e-12);
  ck_assert_double_eq_tol(deg[1], 0.0, 1e-12);
  ck_assert_double_eq_tol(deg[2], 0.0, 1e-12);
  mocap_quat_from_axis_angle(x, -20.0 * DEG, q);
  mocap_angles_joint(id, q, deg);
  ck_assert_double_eq_tol(deg[1], -20.0, 1e-12);
  ck_assert_double_eq_tol(deg[0], 0.0, 1e-12);
  mocap_quat_from_axis_angle(z, 45.0 * DEG, q);
  mocap_angles_joint(id, q, deg);
  ck_assert_double_eq_tol(deg[2], 45.0, 1e-12);
  /* Order matters: Ry(f) Rx(a) Rz(r), built by hand. */
  double qy[4], qx[4], qz[4], t[4], qq[4], in[3] = {40.0, 25.0, -60.0};
  mocap_quat_from_axis_angle(y, in[0] * DEG, qy);
  mocap_quat_from_axis_angle(x, in[1] * DEG, qx);
  mocap_quat_from_axis_angle(z, in[2] * DEG, qz);
  mocap_quat_mul(qy, qx, t);
  mocap_quat_mul(t, qz, qq);
  mocap_angles_to_quat(in, q);
  ck_assert_double_le(quat_dist(q, qq), TOL_QUAT);
  /* The relative rotation is parent-relative: rotating both segments by the
   * same world rotation changes nothing. */
  double w[3] = {0.3, -1.2, 2.0}, qw[4], qp[4], qc[4], d2[3];
  mocap_quat_exp(w, qw);
  mocap_quat_mul(qw, id, qp);
  mocap_quat_mul(qw, qq, qc);
  mocap_angles_joint(qp, qc, d2);
  for (int i = 0; i < 3; ++i) ck_assert_double_eq_tol(d2[i], in[i], 1e-9);
}
END_TEST

/* Knee flexion positive, hip flexion negative, from where the distal end of
 * the child segment goes (frames x anterior, y left, z up). */
START_TEST(test_flexion_signs) {
  double id[4] = {1, 0, 0, 0}, q[4], deg[3], down[3] = {0, 0, -0.4}, tip[3];
  /* Knee flexed: the lower leg's distal end (-z) moves backwards (-x). */
  double knee[3] = {60.0, 0.0, 0.0};
  mocap_angles_to_quat(knee, q);
  mocap_quat_rotate(q, down, tip);
  ck_assert_double_lt(tip[0], -0.3);
  mocap_angles_joint(id, q, deg);
  ck_assert_double_gt(deg[0], 0.0);
  /* Thigh forward (hip flexion in anatomy): the knee (-z) moves to +x, which
   * is a negative rotation about +y. */
  double y[3] = {0, 1, 0};
  mocap_quat_from_axis_angle(y, -30.0 * DEG, q);
  mocap_quat_rotate(q, down, tip);
  ck_assert_double_gt(tip[0], 0.1);
  mocap_angles_joint(id, q, deg);
  ck_assert_double_eq_tol(deg[0], -30.0, 1e-12);
  /* Right hip abduction (leg out to -y) is a negative x rotation. */
  double abd[3] = {0.0, -10.0, 0.0};
  mocap_angles_to_quat(abd, q);
  mocap_quat_rotate(q, down, tip);
  ck_assert_double_lt(tip[1], -0.05);
}
END_TEST

START_TEST(test_gimbal_clamp) {
  /* |R[5]| slightly above 1 through rounding must not give NaN. */
  double R[9] = {0, 0, 1, 0, 0, -1.0000000000000002, -1, 0, 0};
  double deg[3];
  mocap_angles_from_rotmat(R, deg);
  ck_assert(isfinite(deg[0]) && isfinite(deg[1]) && isfinite(deg[2]));
  ck_assert_double_eq_tol(deg[1], 90.0, 1e-9);
}
END_TEST

START_TEST(test_table_layout) {
  char *path = tu_src("models/lower_body.json");
  mocap_body *b = NULL;
  mocap_error err;
  int st = mocap_body_load(path, &b, &err);
  ck_assert_msg(st == MOCAP_OK, "%s", err.msg);
  free(path);
  size_t nr = 3, ns = b->n_segments;
  double *times = malloc(nr * sizeof(double));
  double *q = malloc(nr * ns * 4 * sizeof(double));
  int knee = mocap_body_find_joint(b, "r_knee");
  ck_assert_int_ge(knee, 0);
  for (size_t r = 0; r < nr; ++r) {
    times[r] = 0.1 * (double)r;
    for (size_t s = 0; s < ns; ++s) mocap_quat_identity(q + (r * ns + s) * 4);
    /* Flex the right lower leg by 10 r degrees relative to an identity thigh. */
    double a[3] = {10.0 * (double)r, 0, 0};
    mocap_angles_to_quat(a, q + (r * ns + (size_t)b->joints[knee].child) * 4);
  }
  mocap_table *t = NULL;
  ck_assert_int_eq(mocap_angles_table(b, nr, times, q, &t), MOCAP_OK);
  ck_assert_uint_eq(t->n_rows, nr);
  ck_assert_uint_eq(t->n_cols, 1 + 3 * b->n_joints);
  ck_assert_str_eq(t->names[0], "time");
  for (size_t j = 0; j < b->n_joints; ++j) {
    char name[128];
    snprintf(name, sizeof name, "%s.flexion", b->joints[j].name);
    ck_assert_str_eq(t->names[1 + 3 * j], name);
    snprintf(name, sizeof name, "%s.abduction", b->joints[j].name);
    ck_assert_str_eq(t->names[2 + 3 * j], name);
    snprintf(name, sizeof name, "%s.rotation", b->joints[j].name);
    ck_assert_str_eq(t->names[3 + 3 * j], name);
  }
  int col = mocap_table_find(t, "r_knee.flexion");
  ck_assert_int_eq(col, 1 + 3 * knee);
  for (size_t r = 0; r < nr; ++r) {
    ck_assert_double_eq(*mocap_table_at(t, r, 0), times[r]);
    ck_assert_double_eq_tol(*mocap_table_at(t, r, (size_t)col), 10.0 * (double)r, 1e-10);
    /* The ankle's parent moved with the knee: the ankle sees the opposite. */
    int ank = mocap_table_find(t, "r_ankle.flexion");
    ck_assert_double_eq_tol(*mocap_table_at(t, r, (size_t)ank), -10.0 * (double)r, 1e-10);
  }
  mocap_table_destroy(&t);
  ck_assert_ptr_null(t);
  free(times);
  free(q);
  mocap_body_destroy(&b);
}
END_TEST

/* The anatomical ranges: mirrored for the left side, unknown joints
 * unchecked, a simulated full-body walk inside every range, and an angle
 * pushed outside reported with its rows and times. */
START_TEST(test_anatomy) {
  double lo, hi, lo2, hi2;
  ck_assert(mocap_anatomy_range("r_knee", 0, &lo, &hi) && lo < 0 && hi >= 140);
  ck_assert(mocap_anatomy_range("r_hip", 1, &lo, &hi) && mocap_anatomy_range("l_hip", 1, &lo2, &hi2));
  ck_assert(lo2 == -hi && hi2 == -lo);
  ck_assert(mocap_anatomy_range("l_hip", 0, &lo2, &hi2) && mocap_anatomy_range("r_hip", 0, &lo, &hi));
  ck_assert(lo2 == lo && hi2 == hi); /* flexion is not mirrored */
  ck_assert(mocap_anatomy_range("l5s1", 0, &lo, &hi) && mocap_anatomy_range("t1c7", 2, &lo, &hi));
  ck_assert(!mocap_anatomy_range("tail", 0, &lo, &hi));
  ck_assert(!mocap_anatomy_range("r_knee", 3, &lo, &hi));
  char *path = tu_src("models/full_body.json");
  mocap_body *body = NULL;
  mocap_error err;
  ck_assert_msg(mocap_body_load(path, &body, &err) == MOCAP_OK, "%s", err.msg);
  free(path);
  mocap_sim_options so = mocap_sim_options_default();
  so.duration_s = 6.0;
  so.imu_rate_hz = 60.0;
  mocap_sim_result *res = NULL;
  ck_assert_msg(mocap_sim_run(body, &so, &res, &err) == MOCAP_OK, "%s", err.msg);
  mocap_table *t = NULL;
  ck_assert_int_eq(mocap_angles_table(body, res->n_samples, res->time, res->seg_quat, &t), MOCAP_OK);
  mocap_anatomy_angle *a = NULL;
  size_t n_out = 99;
  ck_assert_int_eq(mocap_anatomy_check(body, t, &a, &n_out, &err), MOCAP_OK);
  ck_assert_uint_eq(n_out, 0);
  free(a);
  /* Bend the right knee backwards beyond its range in rows 10-19. */
  int c = mocap_table_find(t, "r_knee.flexion"), j = mocap_body_find_joint(body, "r_knee");
  ck_assert(c > 0 && j >= 0);
  for (size_t r = 10; r < 20; ++r) *mocap_table_at(t, r, (size_t)c) = -40.0;
  ck_assert_int_eq(mocap_anatomy_check(body, t, &a, &n_out, &err), MOCAP_OK);
  ck_assert_uint_eq(n_out, 1);
  const mocap_anatomy_angle *x = &a[3 * (size_t)j];
  ck_assert_int_eq(x->dof, 0);
  ck_assert_uint_eq(x->outside, 10);
  ck_assert_double_eq_tol(x->first_s, res->time[10], 1e-12);
  ck_assert_double_eq_tol(x->last_s, res->time[19], 1e-12);
  ck_assert_double_eq(x->min, -40.0);
  free(a);
  /* A table without the body's columns is refused by name. */
  mocap_table *bad = NULL;
  const char *names[2] = {"time", "x"};
  ck_assert_int_eq(mocap_table_create(3, 2, names, &bad), MOCAP_OK);
  ck_assert_int_eq(mocap_anatomy_check(body, bad, &a, &n_out, &err), MOCAP_E_INVALID);
  ck_assert(strstr(err.msg, "l5s1.flexion") != NULL);
  mocap_table_destroy(&bad);
  mocap_table_destroy(&t);
  mocap_sim_destroy(&res);
  mocap_body_destroy(&body);
}
END_TEST

int main(void) {
  Suite *s = suite_create("angles");
  TCase *tc = tcase_create("angles");
  tcase_add_test(tc, test_roundtrip_random);
  tcase_add_test(tc, test_known_cases);
  tcase_add_test(tc, test_flexion_signs);
  tcase_add_test(tc, test_gimbal_clamp);
  tcase_add_test(tc, test_table_layout);
  tcase_add_test(tc, test_anatomy);
  suite_add_tcase(s, tc);
  return tu_run_suite(s);
}
