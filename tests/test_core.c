/* test_core.c: status strings, error records, quaternion and SO(3) maths,
 * atomic file writing. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include <mocap/mocap.h>

#include "io/atomic.h"
#include "test_util.h"

/* Round-off tolerance for identities of a few flops. */
#define TOL_EXACT 1e-12
/* Tolerance of finite-difference checks of Jacobians (relative step 1e-6). */
#define TOL_FD 1e-6

static double urand(unsigned *s) {
  *s = *s * 1103515245u + 12345u;
  return ((*s >> 8) & 0xffffff) / (double)0x1000000 * 2.0 - 1.0;
}

static void rand_quat(unsigned *s, double q[4]) {
  double phi[3] = {3 * urand(s), 3 * urand(s), 3 * urand(s)};
  mocap_quat_exp(phi, q);
}

START_TEST(test_status_strings) {
  ck_assert_str_eq(mocap_status_string(MOCAP_OK), "ok");
  ck_assert_str_eq(mocap_status_string(MOCAP_E_PARSE), "malformed input");
  ck_assert_str_eq(mocap_status_string(MOCAP_NOT_CONVERGED), "not converged");
  ck_assert_str_eq(mocap_status_string(12345), "unknown status");
  ck_assert_int_lt(MOCAP_E_INVALID, 0);
  ck_assert_int_gt(MOCAP_NAN, 0);
}
END_TEST

START_TEST(test_error_format) {
  mocap_error e;
  ck_assert_int_eq(mocap_error_set(&e, MOCAP_E_PARSE, "a.tsv", 12, "column %d: bad\nthing", 3), MOCAP_E_PARSE);
  ck_assert_str_eq(e.msg, "a.tsv:12: column 3: bad thing");
  mocap_error_set(&e, MOCAP_E_IO, "b.json", 0, "missing");
  ck_assert_str_eq(e.msg, "b.json: missing");
  mocap_error_set(&e, MOCAP_E_IO, NULL, 0, "plain");
  ck_assert_str_eq(e.msg, "plain");
  ck_assert_int_eq(mocap_error_set(NULL, MOCAP_E_IO, "x", 1, "y"), MOCAP_E_IO);
  mocap_error_clear(&e);
  ck_assert_str_eq(e.msg, "");
}
END_TEST

START_TEST(test_quat_rotmat_roundtrip) {
  unsigned s = 1;
  for (int i = 0; i < 200; ++i) {
    double q[4], R[9], q2[4], v[3] = {urand(&s), urand(&s), urand(&s)}, a[3], b[3];
    rand_quat(&s, q);
    mocap_quat_to_rotmat(q, R);
    mocap_quat_from_rotmat(R, q2);
    ck_assert_double_le(mocap_quat_angle_between(q, q2), 1e-9);
    mocap_quat_rotate(q, v, a);
    mocap_mat3_mulv(R, v, b);
    for (int k = 0; k < 3; ++k) ck_assert_double_le(fabs(a[k] - b[k]), TOL_EXACT);
    mocap_quat_rotate_inv(q, a, b);
    for (int k = 0; k < 3; ++k) ck_assert_double_le(fabs(v[k] - b[k]), TOL_EXACT);
    /* R^T R = I */
    double RtR[9];
    mocap_mat3_tmul(R, R, RtR);
    for (int k = 0; k < 9; ++k) ck_assert_double_le(fabs(RtR[k] - (k % 4 == 0)), TOL_EXACT);
  }
}
END_TEST

START_TEST(test_quat_composition) {
  /* q^{AC} = q^{AB} (x) q^{BC}: rotating by the product equals rotating twice. */
  unsigned s = 2;
  for (int i = 0; i < 100; ++i) {
    double a[4], b[4], ab[4], v[3] = {urand(&s), urand(&s), urand(&s)}, x[3], y[3];
    rand_quat(&s, a);
    rand_quat(&s, b);
    mocap_quat_mul(a, b, ab);
    mocap_quat_rotate(b, v, x);
    mocap_quat_rotate(a, x, x);
    mocap_quat_rotate(ab, v, y);
    for (int k = 0; k < 3; ++k) ck_assert_double_le(fabs(x[k] - y[k]), TOL_EXACT);
  }
  /* Hamilton convention: i j = k. */
  double i4[4] = {0, 1, 0, 0}, j4[4] = {0, 0, 1, 0}, k4[4];
  mocap_quat_mul(i4, j4, k4);
  ck_assert_double_eq_tol(k4[3], 1.0, TOL_EXACT);
  /* A rotation of +90 deg about z maps x to y. */
  double z[3] = {0, 0, 1}, q[4], ex[3] = {1, 0, 0}, r[3];
  mocap_quat_from_axis_angle(z, MOCAP_PI / 2, q);
  mocap_quat_rotate(q, ex, r);
  ck_assert_double_eq_tol(r[1], 1.0, TOL_EXACT);
}
END_TEST

START_TEST(test_exp_log) {
  unsigned s = 3;
  for (int i = 0; i < 200; ++i) {
    double scale = (i % 4 == 0) ? 1e-9 : 1.8; /* |phi| < pi */
    double phi[3] = {scale * urand(&s), scale * urand(&s), scale * urand(&s)}, q[4], phi2[3];
    mocap_quat_exp(phi, q);
    ck_assert_double_le(fabs(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3] - 1), TOL_EXACT);
    mocap_quat_log(q, phi2);
    for (int k = 0; k < 3; ++k) ck_assert_double_le(fabs(phi[k] - phi2[k]), 1e-11);
    /* -q is the same rotation: the same log. */
    double nq[4] = {-q[0], -q[1], -q[2], -q[3]};
    mocap_quat_log(nq, phi2);
    for (int k = 0; k < 3; ++k) ck_assert_double_le(fabs(phi[k] - phi2[k]), 1e-11);
  }
}
END_TEST

START_TEST(test_plus_jacobian_fd) {
  unsigned s = 4;
  for (int i = 0; i < 50; ++i) {
    double q[4], J[12], h = TOL_FD;
    rand_quat(&s, q);
    mocap_quat_plus_jacobian(q, J);
    for (int c = 0; c < 3; ++c) {
      double d[3] = {0, 0, 0}, qp[4], qm[4];
      d[c] = h;
      mocap_quat_plus(q, d, qp);
      d[c] = -h;
      mocap_quat_plus(q, d, qm);
      for (int r = 0; r < 4; ++r) ck_assert_double_le(fabs((qp[r] - qm[r]) / (2 * h) - J[3 * r + c]), 1e-8);
    }
  }
}
END_TEST

START_TEST(test_right_jacobian) {
  /* Exp(phi + d) ~= Exp(phi) Exp(Jr d), and Jr Jr^-1 = I. */
  unsigned s = 5;
  for (int i = 0; i < 50; ++i) {
    double scale = (i % 5 == 0) ? 1e-8 : 2.5;
    double phi[3] = {scale * urand(&s), scale * urand(&s), scale * urand(&s)}, J[9], Ji[9], P[9];
    mocap_so3_right_jacobian(phi, J);
    mocap_so3_right_jacobian_inv(phi, Ji);
    mocap_mat3_mul(J, Ji, P);
    for (int k = 0; k < 9; ++k) ck_assert_double_le(fabs(P[k] - (k % 4 == 0)), 1e-10);
    double d[3] = {1e-6 * urand(&s), 1e-6 * urand(&s), 1e-6 * urand(&s)}, pd[3], Jd[3], a[4], b[4], e[4];
    mocap_vec3_add(phi, d, pd);
    mocap_quat_exp(pd, a);
    mocap_mat3_mulv(J, d, Jd);
    mocap_quat_exp(phi, b);
    mocap_quat_exp(Jd, e);
    mocap_quat_mul(b, e, b);
    ck_assert_double_le(mocap_quat_angle_between(a, b), 1e-11);
  }
}
END_TEST

START_TEST(test_vec3) {
  double a[3] = {1, 2, 3}, b[3] = {-2, 0.5, 4}, c[3], S[9], Sb[3];
  mocap_vec3_cross(a, b, c);
  mocap_mat3_skew(a, S);
  mocap_mat3_mulv(S, b, Sb);
  for (int k = 0; k < 3; ++k) ck_assert_double_eq_tol(c[k], Sb[k], TOL_EXACT);
  ck_assert_double_eq_tol(mocap_vec3_dot(c, a), 0.0, TOL_EXACT);
  ck_assert_double_eq_tol(mocap_vec3_norm(a), sqrt(14.0), TOL_EXACT);
}
END_TEST

START_TEST(test_atomic_write) {
  char *dir = tu_mkdtemp();
  char *p = tu_path(dir, "out.txt");
  mocap__atomic_file f;
  mocap_error e;
  ck_assert_int_eq(mocap__atomic_open(&f, p, &e), MOCAP_OK);
  fputs("hello\n", f.fp);
  ck_assert(!tu_exists(p)); /* nothing visible before commit */
  ck_assert_int_eq(mocap__atomic_commit(&f, &e), MOCAP_OK);
  char *t = tu_read_file(p);
  ck_assert_str_eq(t, "hello\n");
  free(t);
  /* An aborted write leaves the old file and no temporary behind. */
  ck_assert_int_eq(mocap__atomic_open(&f, p, &e), MOCAP_OK);
  fputs("half", f.fp);
  mocap__atomic_abort(&f);
  t = tu_read_file(p);
  ck_assert_str_eq(t, "hello\n");
  free(t);
  ck_assert(!tu_exists(f.tmp));
  /* An unwritable place fails with a message naming the path. */
  ck_assert_int_eq(mocap__atomic_open(&f, "/nonexistent-dir/x.tsv", &e), MOCAP_E_IO);
  ck_assert_ptr_nonnull(strstr(e.msg, "/nonexistent-dir/x.tsv"));
  free(p);
  free(dir);
}
END_TEST

int main(void) {
  Suite *s = suite_create("core");
  TCase *tc = tcase_create("core");
  tcase_add_test(tc, test_status_strings);
  tcase_add_test(tc, test_error_format);
  tcase_add_test(tc, test_quat_rotmat_roundtrip);
  tcase_add_test(tc, test_quat_composition);
  tcase_add_test(tc, test_exp_log);
  tcase_add_test(tc, test_plus_jacobian_fd);
  tcase_add_test(tc, test_right_jacobian);
  tcase_add_test(tc, test_vec3);
  tcase_add_test(tc, test_atomic_write);
  suite_add_tcase(s, tc);
  return tu_run_suite(s);
}
