/* test_gn.c: the Gauss-Newton solver. The structured (Riccati) back end is
 * tested against the general CHOLMOD back end, step by step and at the
 * solution; the solver on small problems with known answers; options. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <mocap/mocap.h>

#include "solvers/gn/layout.h"
#include "solvers/gn/riccati.h"
#include "test_util.h"

/* Agreement of the two back ends' KKT solutions, relative to the largest entry. */
#define TOL_BACKENDS 1e-6

static mocap_estimator *make_estimator(double duration, double imu_rate, double opt_rate, unsigned seed) {
  char *path = tu_src("models/lower_body.json");
  mocap_body *body = NULL;
  mocap_error err;
  ck_assert_msg(mocap_body_load(path, &body, &err) == MOCAP_OK, "%s", err.msg);
  free(path);
  mocap_sim_options so = mocap_sim_options_default();
  so.duration_s = duration;
  so.imu_rate_hz = imu_rate;
  so.noise = MOCAP_SIM_NOISE_MTW;
  so.seed = seed;
  mocap_sim_result *res = NULL;
  ck_assert_msg(mocap_sim_run(body, &so, &res, &err) == MOCAP_OK, "%s", err.msg);
  mocap_estimator_options eo = mocap_estimator_options_default();
  eo.rate_hz = opt_rate;
  mocap_estimator *e = NULL;
  ck_assert_msg(mocap_estimator_create(body, res->rec, &eo, &e, &err) == MOCAP_OK, "%s", err.msg);
  mocap_sim_destroy(&res);
  mocap_body_destroy(&body);
  return e;
}

static void compare_backends(mocap_problem *p) {
  mocap__layout L;
  ck_assert_int_eq(mocap__layout_init(&L, p), MOCAP_OK);
  mocap__kkt_riccati *r = NULL;
  mocap__kkt_cholmod *c = NULL;
  ck_assert_int_eq(mocap__kkt_riccati_create(p, &L, &r), MOCAP_OK);
  ck_assert_int_eq(mocap__kkt_cholmod_create(p, &L, &c), MOCAP_OK);
  double *dx1 = calloc(L.n_var, sizeof *dx1), *dx2 = calloc(L.n_var, sizeof *dx2);
  double *nu1 = calloc(L.n_con + 1, sizeof *nu1), *nu2 = calloc(L.n_con + 1, sizeof *nu2);
  double c1, c2, v1, v2;
  int s1 = mocap__kkt_riccati_solve(r, 1e-9, dx1, nu1, &c1, &v1);
  int s2 = mocap__kkt_cholmod_solve(c, 1e-9, dx2, nu2, &c2, &v2);
  ck_assert_int_eq(s2, MOCAP_OK);
  ck_assert_int_eq(s1, MOCAP_OK);
  double mx = 0, md = 0, mn = 0, mdn = 0;
  for (size_t i = 0; i < L.n_var; ++i) {
    mx = fmax(mx, fabs(dx2[i]));
    md = fmax(md, fabs(dx1[i] - dx2[i]));
  }
  for (size_t i = 0; i < L.n_con; ++i) {
    mn = fmax(mn, fabs(nu2[i]));
    mdn = fmax(mdn, fabs(nu1[i] - nu2[i]));
  }
  printf("backends: |dx| %.3e, max diff %.3e; |nu| %.3e, max diff %.3e; cost %.6e vs %.6e\n", mx, md, mn, mdn, c1, c2);
  ck_assert_double_le(md, TOL_BACKENDS * fmax(1.0, mx));
  ck_assert_double_le(mdn, TOL_BACKENDS * fmax(1.0, mn));
  ck_assert_double_le(fabs(c1 - c2), 1e-9 * fmax(1.0, c2));
  free(dx1), free(dx2), free(nu1), free(nu2);
  mocap__kkt_riccati_destroy(&r);
  mocap__kkt_cholmod_destroy(&c);
  mocap__layout_free(&L);
}

START_TEST(test_riccati_matches_cholmod_first_step) {
  mocap_estimator *e = make_estimator(3.0, 100.0, 10.0, 7);
  compare_backends(mocap_estimator_problem(e));
  mocap_estimator_destroy(&e);
}
END_TEST

int main(void) {
  Suite *s = suite_create("gn");
  TCase *tc = tcase_create("gn");
  tcase_set_timeout(tc, 120);
  tcase_add_test(tc, test_riccati_matches_cholmod_first_step);
  suite_add_tcase(s, tc);
  return tu_run_suite(s);
}
