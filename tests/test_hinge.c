/* test_hinge.c: the hinge term (mocap/terms.h, terms/hinge.c) beyond the
 * finite-difference check of test_terms.c: its residuals against closed
 * forms (zero about the axis, the sines of rotations about n1 and n3), its
 * invariance about the axis, its basis, and the anisotropic hinge's
 * components in the joint coordinate system. */
#include <check.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "mocap/quat.h"
#include "mocap/terms.h"
#include "mocap/vec3.h"
#include "terms_util.h"
#include "test_util.h"

/* Step of the hinge invariance check along n2 (rad). */
#define HINGE_SPIN 0.7

START_TEST(test_hinge_values) {
  rng r = {808};
  for (int i = 0; i < 50; ++i) {
    mocap_term_hinge t;
    double axis[3], qm[4], qn[4], e[4], res[2], res2[2];
    nvec(&r, 1.0, axis, 3);
    mocap_term_hinge_init(&t, axis, 0.1);
    rand_quat(&r, i, qm);
    double *pp[2] = {qm, qn};
    /* Pure rotation about the axis: e = 0. */
    mocap_quat_from_axis_angle(axis, urange(&r, -MOCAP_PI, MOCAP_PI), e);
    mocap_quat_mul(qm, e, qn);
    ck_assert_int_eq(mocap_term_hinge_eval(&t, pp, res, NULL), 1);
    ck_assert_double_le(max_abs(res, 2), TOL_ZERO);
    /* Rotation by th about n1: y = cos th n2 + sin th n3, e = [0, sin th] / sigma. */
    double th = urange(&r, 0.05, 1.5);
    mocap_quat_from_axis_angle(t.n1, th, e);
    mocap_quat_mul(qm, e, qn);
    ck_assert_int_eq(mocap_term_hinge_eval(&t, pp, res, NULL), 1);
    ck_assert_double_le(fabs(res[0]), TOL_VALUE);
    ck_assert_double_eq_tol(res[1], sin(th) / t.sigma, TOL_VALUE);
    ck_assert_double_gt(fabs(res[1]), 0.1);
    /* About n3: y = cos th n2 - sin th n1, e = [-sin th, 0] / sigma. */
    mocap_quat_from_axis_angle(t.n3, th, e);
    mocap_quat_mul(qm, e, qn);
    ck_assert_int_eq(mocap_term_hinge_eval(&t, pp, res, NULL), 1);
    ck_assert_double_eq_tol(res[0], -sin(th) / t.sigma, TOL_VALUE);
    ck_assert_double_le(fabs(res[1]), TOL_VALUE);
    /* Insensitive to rotation about n2, at any relative pose: the value
     * does not change and the Jacobian of q_n has no n2 component. */
    rand_quat(&r, i + 1, qn);
    double Ja[8], Jt[6];
    double *jac[2] = {NULL, Ja};
    ck_assert_int_eq(mocap_term_hinge_eval(&t, pp, res, jac), 1);
    tangent_jacobian(Ja, qn, 2, Jt);
    for (int row = 0; row < 2; ++row)
      ck_assert_double_le(fabs(mocap_vec3_dot(&Jt[3 * row], t.n2)), TOL_VALUE);
    mocap_quat_from_axis_angle(t.n2, HINGE_SPIN, e);
    mocap_quat_mul(qn, e, qn);
    ck_assert_int_eq(mocap_term_hinge_eval(&t, pp, res2, NULL), 1);
    ck_assert_double_eq_tol(res2[0], res[0], TOL_VALUE);
    ck_assert_double_eq_tol(res2[1], res[1], TOL_VALUE);
  }
}
END_TEST

/* The anisotropic hinge (mocap_term_hinge_init_axial): its basis in the
 * child frame (n3 the long axis without its n2 part, n1 = n2 x n3), and its
 * residuals for a child turned from the parent by the joint coordinate
 * system's rotations, flexion th about n2, ab- / adduction ph about the
 * floating axis, axial rotation ps about the child's long axis (R = Exp(th
 * n2) Exp(ph n1) Exp(ps n3)): e = [cos ph sin ps / sigma_axial, -sin ph /
 * sigma] at any flexion. */
START_TEST(test_hinge_axial_values) {
  rng r = {909};
  for (int i = 0; i < 50; ++i) {
    mocap_term_hinge t;
    double axis[3], la[3], qm[4], qn[4], e1[4], e2[4], e3[4], t1[4], t2[4], res[2];
    nvec(&r, 1.0, axis, 3);
    nvec(&r, 1.0, la, 3);
    const double sg = urange(&r, 0.02, 0.2), sa = urange(&r, 0.05, 1.0);
    mocap_term_hinge_init_axial(&t, axis, la, sg, sa);
    ck_assert_double_eq(t.sigma_axial, sa);
    double z[3], c[3];
    mocap_vec3_axpy(la, -mocap_vec3_dot(la, t.n2), t.n2, z);
    mocap_vec3_scale(z, 1.0 / mocap_vec3_norm(z), z);
    for (int k = 0; k < 3; ++k) ck_assert_double_eq_tol(t.n3[k], z[k], 1e-14);
    mocap_vec3_cross(t.n1, t.n2, c); /* right-handed as the isotropic basis */
    for (int k = 0; k < 3; ++k) ck_assert_double_eq_tol(c[k], t.n3[k], 1e-14);
    const double th = urange(&r, -2.0, 2.0), ph = urange(&r, -0.3, 0.3), ps = urange(&r, -0.5, 0.5);
    rand_quat(&r, i, qm);
    mocap_quat_from_axis_angle(t.n2, th, e1);
    mocap_quat_from_axis_angle(t.n1, ph, e2);
    mocap_quat_from_axis_angle(t.n3, ps, e3);
    mocap_quat_mul(qm, e1, t1);
    mocap_quat_mul(t1, e2, t2);
    mocap_quat_mul(t2, e3, qn);
    double *pp[2] = {qm, qn};
    ck_assert_int_eq(mocap_term_hinge_eval(&t, pp, res, NULL), 1);
    ck_assert_double_eq_tol(res[0], cos(ph) * sin(ps) / sa, TOL_VALUE);
    ck_assert_double_eq_tol(res[1], -sin(ph) / sg, TOL_VALUE);
  }
  /* A long axis along the hinge axis keeps the isotropic term. */
  mocap_term_hinge t;
  const double y[3] = {0, 1, 0};
  mocap_term_hinge_init_axial(&t, y, y, 0.1, 0.5);
  ck_assert_double_eq(t.sigma_axial, 0.0);
}
END_TEST

START_TEST(test_hinge_init) {
  rng r = {31337};
  for (int i = 0; i < 50; ++i) {
    double axis[3], c[3];
    nvec(&r, 2.0, axis, 3);
    if (i < 3) { /* coordinate axes, the tie-breaking cases */
      axis[0] = axis[1] = axis[2] = 0.0;
      axis[i] = 3.0;
    }
    mocap_term_hinge t, t2;
    mocap_term_hinge_init(&t, axis, 0.2);
    mocap_term_hinge_init(&t2, axis, 0.2);
    ck_assert_mem_eq(&t, &t2, sizeof t); /* deterministic */
    ck_assert_double_eq(t.sigma, 0.2);
    double n = mocap_vec3_norm(axis);
    for (int k = 0; k < 3; ++k) ck_assert_double_eq_tol(t.n2[k], axis[k] / n, 1e-15);
    ck_assert_double_eq_tol(mocap_vec3_norm(t.n1), 1.0, 1e-15);
    ck_assert_double_eq_tol(mocap_vec3_norm(t.n3), 1.0, 1e-15);
    ck_assert_double_le(fabs(mocap_vec3_dot(t.n1, t.n2)), 1e-15);
    ck_assert_double_le(fabs(mocap_vec3_dot(t.n1, t.n3)), 1e-15);
    ck_assert_double_le(fabs(mocap_vec3_dot(t.n2, t.n3)), 1e-15);
    mocap_vec3_cross(t.n1, t.n2, c); /* right-handed */
    for (int k = 0; k < 3; ++k) ck_assert_double_eq_tol(c[k], t.n3[k], 1e-15);
  }
  /* A zero axis cannot define a hinge: the term refuses to evaluate. */
  mocap_term_hinge t;
  double zero[3] = {0, 0, 0}, q[4] = {1, 0, 0, 0}, res[2];
  double *pp[2] = {q, q};
  mocap_term_hinge_init(&t, zero, 0.1);
  ck_assert_int_eq(mocap_term_hinge_eval(&t, pp, res, NULL), 0);
}
END_TEST

int main(void) {
  Suite *s = suite_create("hinge");
  TCase *tc = tcase_create("hinge");
  tcase_add_test(tc, test_hinge_values);
  tcase_add_test(tc, test_hinge_init);
  tcase_add_test(tc, test_hinge_axial_values);
  suite_add_tcase(s, tc);
  return tu_run_suite(s);
}
