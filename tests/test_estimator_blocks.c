/* test_estimator_blocks.c: what a custom term needs of the estimator
 * (estimator.h, docs/custom_terms.md): the block accessor against the
 * variable layout, its errors, mocap_estimator_reset (a second solve from
 * the reset point gives the first solve's result), the checker's automatic
 * step on the library's own terms (and a wrong Jacobian still caught), and
 * `mocap check-jacobians --plugin` with the examples' plugin and bad ones. */
#define _POSIX_C_SOURCE 200809L
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <mocap/mocap.h>

#include "estimator/estimator_internal.h"
#include "test_util.h"

#define TOL_RESET 1e-12 /* the second solve from the reset point (any variable, its units) */
#define PERTURB_ROT 0.05 /* rad per axis, as mocap check-jacobians */
#define PERTURB_VEC 0.01

static mocap_estimator *make(mocap_selfcal selfcal, double duration) {
  mocap_estimator_options eo = mocap_estimator_options_default();
  eo.self_calibration = selfcal;
  return tu_sim_estimator_with("models/lower_body.json", duration, 60.0, &eo, 3);
}

/* The block's values must be the variable's memory, of the size and type
 * of its kind. */
static void expect_block(const mocap_estimator *e, mocap_block_kind kind, size_t t, size_t item, const double *values,
                         int size, mocap_block_type type, char *seen) {
  int b = mocap_estimator_block(e, kind, t, item);
  ck_assert_msg(b >= 0, "kind %d t %zu item %zu: %d", (int)kind, t, item, b);
  mocap_block_info bi;
  ck_assert_int_eq(mocap_problem_block_info(mocap_estimator_problem((mocap_estimator *)e), b, &bi), MOCAP_OK);
  ck_assert_ptr_eq(bi.values, values);
  ck_assert_int_eq(bi.size, size);
  ck_assert_int_eq(bi.type, type);
  ck_assert_msg(!seen[b], "block %d returned twice", b);
  seen[b] = 1;
}

START_TEST(test_block_accessor) {
  mocap_estimator *e = make(MOCAP_SELFCAL_ROTATION_OFFSET, 3.0);
  mocap_problem *p = mocap_estimator_problem(e);
  int nb = mocap_problem_num_blocks(p);
  char *seen = calloc((size_t)nb, 1);
  const size_t N = mocap_estimator_num_steps(e);
  const mocap_block_type E = MOCAP_BLOCK_EUCLIDEAN, Q = MOCAP_BLOCK_QUATERNION;
  for (size_t t = 0; t < N; ++t) {
    for (size_t s = 0; s < e->ns; ++s) {
      expect_block(e, MOCAP_BLOCK_SENSOR_POS, t, s, mocap_estimator_sensor_pos(e, t, s), 3, E, seen);
      expect_block(e, MOCAP_BLOCK_SENSOR_VEL, t, s, mocap__est_sensor_v(e, t, s), 3, E, seen);
      expect_block(e, MOCAP_BLOCK_SENSOR_ORI, t, s, mocap_estimator_sensor_quat(e, t, s), 4, Q, seen);
    }
    expect_block(e, MOCAP_BLOCK_MEAN_ACC, t, 0, mocap__est_mean_acc(e, t), 3, E, seen);
    for (size_t j = 0; j < e->nseg; ++j) {
      expect_block(e, MOCAP_BLOCK_SEGMENT_POS, t, j, mocap_estimator_segment_pos(e, t, j), 3, E, seen);
      expect_block(e, MOCAP_BLOCK_SEGMENT_ORI, t, j, mocap_estimator_segment_quat(e, t, j), 4, Q, seen);
    }
  }
  for (size_t s = 0; s < e->ns; ++s) {
    expect_block(e, MOCAP_BLOCK_GYRO_BIAS, 0, s, mocap_estimator_gyro_bias(e, s), 3, E, seen);
    expect_block(e, MOCAP_BLOCK_CALIB_OFFSET, 0, s, mocap__est_cal_r(e, s), 3, E, seen);
    /* A global kind ignores t. */
    ck_assert_int_eq(mocap_estimator_block(e, MOCAP_BLOCK_GYRO_BIAS, 7, s), mocap_estimator_block(e, MOCAP_BLOCK_GYRO_BIAS, 0, s));
    int cq = mocap_estimator_block(e, MOCAP_BLOCK_CALIB_ORI, 0, s);
    if (cq >= 0)
      expect_block(e, MOCAP_BLOCK_CALIB_ORI, 0, s, mocap__est_cal_q(e, s), 4, Q, seen);
    else /* a rotation AUTO holds as certain */
      ck_assert_int_eq(cq, MOCAP_E_UNSUPPORTED);
    ck_assert_int_eq(mocap_estimator_block(e, MOCAP_BLOCK_MAG_FIELD, 0, s), MOCAP_E_UNSUPPORTED);
  }
  /* Every block of the estimator's problem has a kind. */
  int n_seen = 0;
  for (int b = 0; b < nb; ++b) n_seen += seen[b];
  ck_assert_int_eq(n_seen, nb);
  /* Out of range, unknown, NULL. */
  ck_assert_int_eq(mocap_estimator_block(e, MOCAP_BLOCK_SENSOR_VEL, N, 0), MOCAP_E_INVALID);
  ck_assert_int_eq(mocap_estimator_block(e, MOCAP_BLOCK_SENSOR_VEL, 0, e->ns), MOCAP_E_INVALID);
  ck_assert_int_eq(mocap_estimator_block(e, MOCAP_BLOCK_SEGMENT_ORI, 0, e->nseg), MOCAP_E_INVALID);
  ck_assert_int_eq(mocap_estimator_block(e, MOCAP_BLOCK_KIND_COUNT, 0, 0), MOCAP_E_INVALID);
  ck_assert_int_eq(mocap_estimator_block(e, (mocap_block_kind)-1, 0, 0), MOCAP_E_INVALID);
  ck_assert_int_eq(mocap_estimator_block(NULL, MOCAP_BLOCK_SENSOR_POS, 0, 0), MOCAP_E_INVALID);
  free(seen);
  mocap_estimator_destroy(&e);
  /* The calibration held fixed: no calibration blocks. */
  e = make(MOCAP_SELFCAL_FIXED, 3.0);
  ck_assert_int_eq(mocap_estimator_block(e, MOCAP_BLOCK_CALIB_ORI, 0, 0), MOCAP_E_UNSUPPORTED);
  ck_assert_int_eq(mocap_estimator_block(e, MOCAP_BLOCK_CALIB_OFFSET, 0, 0), MOCAP_E_UNSUPPORTED);
  mocap_estimator_destroy(&e);
}
END_TEST

static double *snapshot(const mocap_estimator *e) {
  size_t n = mocap__est_x_len(e);
  double *x = malloc(n * sizeof *x);
  memcpy(x, e->x, n * sizeof *x);
  return x;
}

START_TEST(test_reset) {
  mocap_estimator *e = make(MOCAP_SELFCAL_AUTO, 4.0);
  mocap_problem *p = mocap_estimator_problem(e);
  size_t n = mocap__est_x_len(e);
  double *x0 = snapshot(e);
  mocap_gn_options go = mocap_gn_options_default();
  go.threads = 1; /* bit for bit: the threaded factorisation may round differently */
  mocap_gn_summary s1, s2;
  mocap_error err;
  ck_assert_int_eq(mocap_gn_solve(p, &go, &s1, &err), MOCAP_OK);
  double *x1 = snapshot(e);
  ck_assert_msg(memcmp(x0, x1, n * sizeof *x0) != 0, "the solve did not move");
  ck_assert_int_eq(mocap_estimator_reset(e), MOCAP_OK);
  ck_assert_msg(memcmp(x0, e->x, n * sizeof *x0) == 0, "reset is not the initial point");
  ck_assert_int_eq(mocap_gn_solve(p, &go, &s2, &err), MOCAP_OK);
  ck_assert_int_eq(s2.iterations, s1.iterations);
  ck_assert_double_eq_tol(s2.initial_cost, s1.initial_cost, 1e-9 * s1.initial_cost);
  /* Every variable, not only the angles: the same solve from the same point. */
  double worst = 0.0;
  for (size_t i = 0; i < n; ++i) worst = fmax(worst, fabs(e->x[i] - x1[i]));
  ck_assert_msg(worst <= TOL_RESET, "second solve differs by %g", worst);
  ck_assert_int_eq(mocap_estimator_reset(NULL), MOCAP_E_INVALID);
  free(x0), free(x1);
  mocap_estimator_destroy(&e);
}
END_TEST

/* keep_initial_point 0: no copy, and reset says so; anything but 0 or 1 is
 * refused. */
START_TEST(test_reset_not_kept) {
  mocap_estimator_options eo = mocap_estimator_options_default();
  mocap_error err;
  ck_assert_int_eq(eo.keep_initial_point, 1);
  eo.keep_initial_point = 2;
  ck_assert_int_eq(mocap_estimator_options_validate(&eo, &err), MOCAP_E_INVALID);
  ck_assert_ptr_nonnull(strstr(err.msg, "keep_initial_point"));
  eo.keep_initial_point = 0;
  mocap_estimator *e = tu_sim_estimator_with("models/lower_body.json", 3.0, 60.0, &eo, 3);
  ck_assert_ptr_nonnull(e);
  ck_assert_ptr_null(e->x0);
  ck_assert_int_eq(mocap_estimator_reset(e), MOCAP_E_UNSUPPORTED);
  mocap_estimator_destroy(&e);
}
END_TEST

/* A term with a Jacobian wrong by 0.1 %: r = 3 x, J = 3.003. */
static int wrong_cost(void *user, double **params, double *res, double **jac) {
  (void)user;
  res[0] = 3.0 * params[0][0];
  if (jac && jac[0]) jac[0][0] = 3.003;
  return 1;
}

START_TEST(test_auto_step) {
  mocap_estimator *e = make(MOCAP_SELFCAL_AUTO, 3.0);
  mocap_problem *p = mocap_estimator_problem(e);
  mocap_check_result r;
  int worst = -1;
  uint64_t z = 12345;
  for (int point = 0; point < 2; ++point) {
    if (point > 0) { /* the perturbation mocap check-jacobians uses, from a fixed stream */
      for (int b = 0; b < mocap_problem_num_blocks(p); ++b) {
        mocap_block_info bi;
        mocap_problem_block_info(p, b, &bi);
        if (bi.constant) continue;
        double d[3];
        for (int i = 0; i < 3; ++i) {
          z = z * 6364136223846793005ULL + 1442695040888963407ULL;
          d[i] = ((double)(z >> 11) / 9007199254740992.0 - 0.5) * 2.0;
        }
        if (bi.type == MOCAP_BLOCK_QUATERNION) {
          for (int i = 0; i < 3; ++i) d[i] *= PERTURB_ROT;
          mocap_quat_plus(bi.values, d, bi.values);
          mocap_quat_normalize(bi.values);
        } else {
          for (int i = 0; i < bi.size; ++i) bi.values[i] += PERTURB_VEC * d[i % 3];
        }
      }
    }
    ck_assert_int_eq(mocap_problem_check_jacobians(p, MOCAP_CHECK_STEP_AUTO, &r, &worst), MOCAP_OK);
    ck_assert_msg(r.max_rel_error <= MOCAP_CHECK_TOL, "point %d: term %d: %.3e", point, worst, r.max_rel_error);
  }
  mocap_estimator_destroy(&e);
  /* A wrong Jacobian misses the tolerance at both steps. */
  double x = 0.7, *params[1] = {&x};
  int size = 1;
  mocap_block_type type = MOCAP_BLOCK_EUCLIDEAN;
  ck_assert_int_eq(mocap_check_cost(wrong_cost, NULL, 1, 1, &size, &type, params, MOCAP_CHECK_STEP_AUTO, &r), MOCAP_OK);
  ck_assert_msg(r.max_rel_error > MOCAP_CHECK_TOL, "%.3e", r.max_rel_error);
}
END_TEST

START_TEST(test_plugin_cli) {
  char *dir = tu_mkdtemp(), *out = tu_path(dir, "out.txt"), cmd[8192], *err = NULL;
  snprintf(cmd, sizeof cmd, "'%s' check-jacobians --points 1 --plugin '%s' > '%s'", MOCAP_APP, PLUGIN_TERMS, out);
  int st = tu_run(cmd, &err);
  char *text = tu_read_file(out);
  ck_assert_msg(st == 0, "exit %d: %s", st, err ? err : "");
  ck_assert_ptr_nonnull(text);
  ck_assert_msg(strstr(text, "plugin") != NULL, "no plugin terms in:\n%s", text);
  free(text), free(err), err = NULL;
  /* No registration function, a failing one, no such file: one line each, exit 1. */
  ck_assert_int_eq(tu_run_app(&err, "check-jacobians -q --points 0 --plugin %s", PLUGIN_NOSYM), 1);
  tu_assert_one_line_error(err, MOCAP_TERM_PLUGIN_SYMBOL);
  free(err), err = NULL;
  ck_assert_int_eq(tu_run_app(&err, "check-jacobians -q --points 0 --plugin %s", PLUGIN_FAILS), 1);
  tu_assert_one_line_error(err, "planted failure");
  free(err), err = NULL;
  ck_assert_int_eq(tu_run_app(&err, "check-jacobians -q --points 0 --plugin %s/none.so", dir), 1);
  tu_assert_one_line_error(err, "cannot load the plugin");
  free(err);
  free(out), free(dir);
}
END_TEST

int main(void) {
  Suite *s = suite_create("estimator_blocks");
  TCase *tc = tcase_create("core");
  tcase_set_timeout(tc, 240);
  tcase_add_test(tc, test_block_accessor);
  tcase_add_test(tc, test_reset);
  tcase_add_test(tc, test_reset_not_kept);
  tcase_add_test(tc, test_auto_step);
  tcase_add_test(tc, test_plugin_cli);
  suite_add_tcase(s, tc);
  return tu_run_suite(s);
}
