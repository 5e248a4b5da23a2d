/* test_gn.c: the Gauss-Newton solver. The structured (Riccati) back end is
 * tested against the general CHOLMOD back end, step by step and at the
 * solution; the solver on small problems with known answers; options. The
 * globalisation (policy.c, linesearch.c): test_gn_policy.c. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <mocap/mocap.h>

#include "solvers/gn/backend.h"
#include "solvers/gn/layout.h"
#include "solvers/gn/linesearch.h"
#include "solvers/gn/policy.h"
#include "gn_util.h"
#include "test_util.h"
#include "tprob.h"

/* Agreement of the two back ends' KKT solutions, relative to the largest entry. */
#define TOL_BACKENDS 1e-6


static void compare_backends(mocap_problem *p) {
  mocap__layout L;
  ck_assert_int_eq(mocap__layout_init(&L, p), MOCAP_OK);
  mocap__backend *r = NULL, *c = NULL;
  ck_assert_int_eq(mocap__backend_create(MOCAP_GN_RICCATI, p, &L, NULL, &r, NULL), MOCAP_OK);
  ck_assert_int_eq(mocap__backend_create(MOCAP_GN_CHOLMOD, p, &L, NULL, &c, NULL), MOCAP_OK);
  double *dx1 = calloc(L.n_var, sizeof *dx1), *dx2 = calloc(L.n_var, sizeof *dx2);
  double *nu1 = calloc(L.n_con + 1, sizeof *nu1), *nu2 = calloc(L.n_con + 1, sizeof *nu2);
  double c1, c2, v1, v2;
  int s1 = mocap__backend_solve(r, 1e-9, dx1, nu1, &c1, &v1);
  int s2 = mocap__backend_solve(c, 1e-9, dx2, nu2, &c2, &v2);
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
  mocap__backend_destroy(&r);
  mocap__backend_destroy(&c);
  mocap__layout_free(&L);
}

START_TEST(test_riccati_matches_cholmod_first_step) {
  mocap_estimator *e = make_estimator(3.0, 100.0, 10.0, 7);
  compare_backends(mocap_estimator_problem(e));
  mocap_estimator_destroy(&e);
}
END_TEST

/* With and without the constraint curvature the solves stop at points that
 * agree to the function tolerance only: ~2e-5 on the simulator's
 * planted-foot walk. */
#define TOL_SOLUTIONS_CURVATURE 5e-5

START_TEST(test_riccati_and_cholmod_same_solution) {
  mocap_estimator *e = make_estimator(4.0, 60.0, 10.0, 3);
  mocap_problem *p = mocap_estimator_problem(e);
  size_t n;
  double *x0 = snapshot(p, &n);
  mocap_gn_options o = mocap_gn_options_default();
  mocap_gn_summary s1, s2;
  mocap_error err;
  o.linear_solver = MOCAP_GN_CHOLMOD;
  ck_assert_int_eq(mocap_gn_solve(p, &o, &s2, &err), MOCAP_OK);
  ck_assert_int_eq(s2.linear_solver, MOCAP_GN_CHOLMOD);
  double *xc = snapshot(p, &n);
  restore(p, x0);
  o.linear_solver = MOCAP_GN_AUTO;
  ck_assert_int_eq(mocap_gn_solve(p, &o, &s1, &err), MOCAP_OK);
  ck_assert_int_eq(s1.linear_solver, MOCAP_GN_RICCATI);
  double d = max_diff(p, xc);
  printf("riccati %d iterations cost %.9g, cholmod %d iterations cost %.9g, max value difference %.2e\n",
         s1.iterations, s1.final_cost, s2.iterations, s2.final_cost, d);
  ck_assert(s1.converged && s2.converged);
  ck_assert_double_le(d, TOL_SOLUTIONS);
  ck_assert_double_le(fabs(s1.final_cost - s2.final_cost), 1e-7 * s2.final_cost);
  ck_assert_double_le(s1.max_violation, MOCAP_GN_DEFAULT_CONSTRAINT_TOL);
  ck_assert_uint_eq(s1.n_variables, mocap_problem_num_variables(p));
  ck_assert_uint_eq(s1.n_constraints, mocap_problem_num_constraints(p));
  free(x0), free(xc);
  mocap_estimator_destroy(&e);
}
END_TEST

/* The full body (6 segments without a sensor, held by the relative-
 * orientation prior and the joints): the Riccati back end converges like
 * CHOLMOD, to joint gaps below the tolerance, the same cost and the same
 * point. Before the augmented-Lagrangian term of riccati.c its steps did not
 * satisfy the linearised joint constraints and the solve ended with gaps of
 * ~1e-5 m, "line search failed" (docs/scale.md). */
START_TEST(test_full_body_riccati_converges) {
  mocap_estimator *e = tu_sim_estimator("models/full_body.json", 4.0, 60.0, 30.0, 4);
  mocap_problem *p = mocap_estimator_problem(e);
  size_t n;
  double *x0 = snapshot(p, &n);
  mocap_gn_options o = mocap_gn_options_default();
  mocap_gn_summary s1, s2;
  mocap_error err;
  o.linear_solver = MOCAP_GN_CHOLMOD;
  ck_assert_int_eq(mocap_gn_solve(p, &o, &s2, &err), MOCAP_OK);
  double *xc = snapshot(p, &n);
  restore(p, x0);
  o.linear_solver = MOCAP_GN_RICCATI;
  int st = mocap_gn_solve(p, &o, &s1, &err);
  double d = max_diff(p, xc);
  printf("full body: riccati %d iterations cost %.9g gap %.2e (%s), cholmod %d iterations cost %.9g gap %.2e, "
         "max value difference %.2e\n",
         s1.iterations, s1.final_cost, s1.max_violation, s1.message, s2.iterations, s2.final_cost, s2.max_violation, d);
  ck_assert_int_eq(st, MOCAP_OK);
  ck_assert(s1.converged && s2.converged);
  ck_assert_double_le(s1.max_violation, MOCAP_GN_DEFAULT_CONSTRAINT_TOL);
  ck_assert_int_le(abs(s1.iterations - s2.iterations), 1);
  ck_assert_double_le(fabs(s1.final_cost - s2.final_cost), 1e-7 * s2.final_cost);
  ck_assert_double_le(d, TOL_SOLUTIONS);
  /* The constraint curvature (on by default) must not cost iterations, and
   * reaches the same point as plain Gauss-Newton with the same back end. It
   * saved some here while the segments without a sensor had only the prior
   * to their parent; with the prior on both sides of them (model_terms.c,
   * issue 11) both take 4 iterations on this 4 s case. */
  double *xr = snapshot(p, &n);
  mocap_gn_summary s3;
  restore(p, x0);
  o.constraint_curvature = 0;
  ck_assert_int_eq(mocap_gn_solve(p, &o, &s3, &err), MOCAP_OK);
  printf("full body: riccati without the constraint curvature %d iterations cost %.9g, max value difference %.2e\n",
         s3.iterations, s3.final_cost, max_diff(p, xr));
  ck_assert_int_le(s1.iterations, s3.iterations);
  ck_assert_double_le(fabs(s1.final_cost - s3.final_cost), 1e-7 * s3.final_cost);
  ck_assert_double_le(max_diff(p, xr), TOL_SOLUTIONS_CURVATURE);
  free(x0), free(xc), free(xr);
  mocap_estimator_destroy(&e);
}
END_TEST

/* The parts of the Riccati factorisation (threads >= 2: the horizon from
 * both ends at once, docs/solver.md "Threads") change the order of the
 * floating-point operations, not the step: the same iterations and
 * factorisations as one thread, the final cost to 1e-12 relative and every
 * value to TOL_THREADS; and each thread count is deterministic (a second run
 * gives the same bits). Full body 4 s at 30 Hz and the lower body. */
#define TOL_THREADS 1e-9

static void threads_case(mocap_estimator *e) {
  mocap_problem *p = mocap_estimator_problem(e);
  size_t n;
  double *x0 = snapshot(p, &n);
  mocap_gn_options o = mocap_gn_options_default();
  mocap_gn_summary s[3];
  mocap_error err;
  double *x[3];
  const int threads[3] = {1, 2, 2};
  for (int i = 0; i < 3; ++i) {
    restore(p, x0);
    o.threads = threads[i];
    ck_assert_int_eq(mocap_gn_solve(p, &o, &s[i], &err), MOCAP_OK);
    x[i] = snapshot(p, &n);
  }
  restore(p, x[1]);
  const double d12 = max_diff(p, x[2]);
  restore(p, x[0]);
  const double d01 = max_diff(p, x[1]);
  printf("threads: 1 -> %d iterations, %d factorisations, cost %.17g; 2 (ran in %d) -> %d, %d, cost %.17g; "
         "max value difference %.2e, 2 vs 2 %.2e\n",
         s[0].iterations, s[0].factorisations, s[0].final_cost, s[1].threads, s[1].iterations, s[1].factorisations,
         s[1].final_cost, d01, d12);
  ck_assert_int_eq(s[0].threads, 1);
  ck_assert_int_ge(s[1].threads, 1);
  ck_assert_int_eq(s[1].iterations, s[0].iterations);
  ck_assert_int_eq(s[1].factorisations, s[0].factorisations);
  ck_assert_double_le(fabs(s[1].final_cost - s[0].final_cost), 1e-12 * s[0].final_cost);
  ck_assert_double_le(d01, TOL_THREADS);
  ck_assert_double_eq(d12, 0.0);
  ck_assert(s[2].final_cost == s[1].final_cost);
  for (int i = 0; i < 3; ++i) free(x[i]);
  free(x0);
}

START_TEST(test_threads_same_solution) {
  mocap_estimator *e = tu_sim_estimator("models/full_body.json", 4.0, 60.0, 30.0, 4);
  threads_case(e);
  mocap_estimator_destroy(&e);
  e = make_estimator(10.0, 60.0, 10.0, 3);
  threads_case(e);
  mocap_estimator_destroy(&e);
}
END_TEST

START_TEST(test_constant_blocks_and_limits) {
  mocap_estimator *e = make_estimator(3.0, 60.0, 10.0, 5);
  mocap_problem *p = mocap_estimator_problem(e);
  /* Hold every Euclidean global block (the biases) constant: no border. */
  for (int b = 0; b < mocap_problem_num_blocks(p); ++b) {
    mocap_block_info bi;
    mocap_problem_block_info(p, b, &bi);
    if (bi.stage == MOCAP_STAGE_NONE) mocap_problem_set_constant(p, b, 1);
  }
  size_t n;
  double *x0 = snapshot(p, &n);
  mocap_gn_options o = mocap_gn_options_default();
  mocap_gn_summary s;
  mocap_error err;
  ck_assert_int_eq(mocap_gn_solve(p, &o, &s, &err), MOCAP_OK);
  ck_assert(s.converged);
  /* The constant blocks did not move. */
  const double *v = x0;
  for (int b = 0; b < mocap_problem_num_blocks(p); ++b) {
    mocap_block_info bi;
    mocap_problem_block_info(p, b, &bi);
    if (bi.constant)
      for (int i = 0; i < bi.size; ++i) ck_assert_double_eq(bi.values[i], v[i]);
    v += bi.size;
  }
  /* One iteration only: not converged, but the point moved and is reported. */
  restore(p, x0);
  o.max_iterations = 1;
  ck_assert_int_eq(mocap_gn_solve(p, &o, &s, &err), MOCAP_NOT_CONVERGED);
  ck_assert(!s.converged);
  ck_assert_int_eq(s.iterations, 1);
  ck_assert_double_gt(max_diff(p, x0), 0.0);
  ck_assert_double_lt(s.final_cost, s.initial_cost);
  free(x0);
  mocap_estimator_destroy(&e);
}
END_TEST

static int lin_cost(void *user, double **x, double *r, double **J) {
  (void)user;
  r[0] = x[0][0] - 1.0;
  r[1] = x[0][1] + 2.0;
  if (J && J[0]) {
    J[0][0] = 1, J[0][1] = 0, J[0][2] = 0, J[0][3] = 1;
  }
  return 1;
}

START_TEST(test_options_and_unsupported) {
  mocap_error err;
  mocap_gn_options o = mocap_gn_options_default();
  ck_assert_int_eq(mocap_gn_options_validate(&o, &err), MOCAP_OK);
  mocap_gn_options bad[14];
  for (int i = 0; i < 14; ++i) bad[i] = o;
  bad[0].max_iterations = 0;
  bad[1].constraint_tol = -1;
  bad[2].step_tol = 0;
  bad[3].damping = -1;
  bad[4].armijo = 0.7;
  bad[5].backtrack = 1.0;
  bad[6].damping_increase = 1.0;
  bad[7].damping_floor = 0.0;
  bad[8].max_damping = 0.5 * o.damping;
  bad[9].damping_decrease = 0.0;
  bad[10].curvature_settled = -0.1;
  bad[11].curvature_weak = NAN;
  bad[12].threads = -1;
  bad[13].correction_below = 1.5;
  const char *field[14] = {"max_iterations",   "constraint_tol",   "step_tol",          "damping",
                           "armijo",           "backtrack",        "damping_increase",  "damping_floor",
                           "max_damping",      "damping_decrease", "curvature_settled", "curvature_weak",
                           "threads",          "correction_below"};
  for (int i = 0; i < 14; ++i) {
    ck_assert_int_eq(mocap_gn_options_validate(&bad[i], &err), MOCAP_E_INVALID);
    ck_assert_msg(strstr(err.msg, field[i]), "'%s' lacks '%s'", err.msg, field[i]);
  }
  /* A problem without stages: RICCATI refuses with a message, AUTO falls back. */
  mocap_problem *p = NULL;
  ck_assert_int_eq(mocap_problem_create(&p), MOCAP_OK);
  double x[2] = {0, 0};
  int b = mocap_problem_add_block(p, x, 2, MOCAP_BLOCK_EUCLIDEAN, MOCAP_STAGE_NONE);
  ck_assert_int_ge(mocap_problem_add_residual(p, lin_cost, NULL, 2, 1, &b, NULL), 0);
  o.linear_solver = MOCAP_GN_RICCATI;
  mocap_gn_summary s;
  ck_assert_int_eq(mocap_gn_solve(p, &o, &s, &err), MOCAP_E_UNSUPPORTED);
  ck_assert_ptr_nonnull(strstr(err.msg, "stage"));
  o.linear_solver = MOCAP_GN_AUTO;
  ck_assert_int_eq(mocap_gn_solve(p, &o, &s, &err), MOCAP_OK);
  ck_assert_int_eq(s.linear_solver, MOCAP_GN_CHOLMOD);
  /* Within the step tolerance: the damping mu = 1e-9 leaves 1e-9 of the first step. */
  ck_assert_double_eq_tol(x[0], 1.0, 1e-8);
  ck_assert_double_eq_tol(x[1], -2.0, 1e-8);
  mocap_problem_destroy(&p);
  ck_assert_ptr_null(p);
  mocap_problem_destroy(&p); /* NULL is a no-op */
}
END_TEST

/* A slowly converging problem for the function tolerance: r = [eps (x - 1),
 * 100]. The damping mu (opt.damping) makes every step cover only
 * eps^2 / (eps^2 + mu) of the way, so the cost excess over the optimum
 * (1/2 100^2 = 5000) falls linearly, by rho_cost = (mu / (eps^2 + mu))^2 per
 * step, while the cost stays ~5000. */
#define FT_EPS2 1e-7
static int slow_cost(void *user, double **x, double *r, double **J) {
  (void)user;
  r[0] = sqrt(FT_EPS2) * (x[0][0] - 1.0);
  r[1] = 100.0;
  if (J && J[0]) J[0][0] = sqrt(FT_EPS2), J[0][1] = 0.0;
  return 1;
}

static int ft_solve(double damping, double function_tol, double x0, mocap_gn_summary *s, double *x_out) {
  mocap_problem *p = NULL;
  ck_assert_int_eq(mocap_problem_create(&p), MOCAP_OK);
  double x[1] = {x0};
  int b = mocap_problem_add_block(p, x, 1, MOCAP_BLOCK_EUCLIDEAN, MOCAP_STAGE_NONE);
  ck_assert_int_ge(mocap_problem_add_residual(p, slow_cost, NULL, 2, 1, &b, NULL), 0);
  mocap_gn_options o = mocap_gn_options_default();
  o.damping = damping;
  o.function_tol = function_tol;
  o.max_iterations = 500;
  mocap_error err;
  int st = mocap_gn_solve(p, &o, s, &err);
  *x_out = x[0];
  mocap_problem_destroy(&p);
  return st;
}

START_TEST(test_function_tolerance) {
  mocap_gn_summary s;
  double x;
  /* Must trigger: mu = 1e-7 (rho_cost = 1/4), excess 0.05 at the start. The
   * step test (1e-4) would need |x - 1| <= 2e-4; the function tolerance
   * stops once the decrease made and to come are below 1e-6 * 5000. */
  ck_assert_int_eq(ft_solve(1e-7, 1e-6, 1001.0, &s, &x), MOCAP_OK);
  ck_assert(s.converged);
  ck_assert_ptr_nonnull(strstr(s.message, "cost decrease"));
  double excess = s.final_cost - 5000.0;
  printf("function tol, fast rate: %d iterations, excess %.3e, rest %.3e, x %.6f\n", s.iterations, excess,
         s.estimated_remaining_decrease, x);
  ck_assert_double_le(excess, 1e-6 * 5000.0);
  ck_assert_double_gt(fabs(x - 1.0), 2e-4); /* it did stop before the step test */
  mocap_gn_summary s0;
  double x0;
  ck_assert_int_eq(ft_solve(1e-7, 0.0, 1001.0, &s0, &x0), MOCAP_OK);
  ck_assert_ptr_null(strstr(s0.message, "cost decrease"));
  ck_assert_int_gt(s0.iterations, s.iterations);
  /* Must not trigger early: mu = 1e-6 (rho_cost ~ 0.83). A test on the last
   * decrease alone would stop while 4.7 times that decrease is still to
   * come; the rate estimate keeps going until the rest is small too. */
  ck_assert_int_eq(ft_solve(1e-6, 1e-6, 1001.0, &s, &x), MOCAP_OK);
  excess = s.final_cost - 5000.0;
  printf("function tol, slow rate: %d iterations, excess %.3e, rest %.3e, x %.6f\n", s.iterations, excess,
         s.estimated_remaining_decrease, x);
  ck_assert_ptr_nonnull(strstr(s.message, "cost decrease"));
  ck_assert_double_le(excess, 1e-6 * 5000.0);
  ck_assert_double_le(s.estimated_remaining_decrease, 1e-6 * 5000.0);
  mocap_gn_options bad = mocap_gn_options_default();
  mocap_error err;
  bad.function_tol = -1;
  ck_assert_int_eq(mocap_gn_options_validate(&bad, &err), MOCAP_E_INVALID);
  ck_assert_ptr_nonnull(strstr(err.msg, "function_tol"));
}
END_TEST


static void rosen_solve_from(int soc, double below, mocap_loss_type loss, mocap_gn_summary *s, double xy[2]) {
  mocap_problem *p = NULL;
  ck_assert_int_eq(mocap_problem_create(&p), MOCAP_OK);
  int b = mocap_problem_add_block(p, xy, 2, MOCAP_BLOCK_EUCLIDEAN, MOCAP_STAGE_NONE);
  mocap_loss l = {loss, 1e6};
  ck_assert_int_ge(mocap_problem_add_residual(p, rosen_cost, NULL, 2, 1, &b, loss == MOCAP_LOSS_NONE ? NULL : &l), 0);
  mocap_gn_options o = mocap_gn_options_default();
  o.second_order_correction = soc;
  o.correction_below = below;
  mocap_error err;
  ck_assert_int_eq(mocap_gn_solve(p, &o, s, &err), MOCAP_OK);
  mocap_problem_destroy(&p);
}
static void rosen_solve(int soc, mocap_loss_type loss, mocap_gn_summary *s, double xy[2]) {
  xy[0] = -1.2, xy[1] = 1.0;
  rosen_solve_from(soc, MOCAP_GN_DEFAULT_CORRECTION_BELOW, loss, s, xy);
}

START_TEST(test_second_order_correction) {
  mocap_gn_summary s_on, s_off, s_loss;
  double a[2], b[2], c[2];
  rosen_solve(1, MOCAP_LOSS_NONE, &s_on, a);
  rosen_solve(0, MOCAP_LOSS_NONE, &s_off, b);
  rosen_solve(1, MOCAP_LOSS_HUBER, &s_loss, c);
  printf("rosenbrock: with correction %d iterations (%d corrected), without %d, with a loss %d\n", s_on.iterations,
         s_on.second_order_corrections, s_off.iterations, s_loss.iterations);
  for (int i = 0; i < 2; ++i) {
    ck_assert_double_eq_tol(a[i], 1.0, 1e-6);
    ck_assert_double_eq_tol(b[i], 1.0, 1e-6);
    ck_assert_double_eq_tol(c[i], 1.0, 1e-6);
  }
  ck_assert_int_gt(s_on.second_order_corrections, 0);   /* it triggers in the valley */
  ck_assert_int_eq(s_off.second_order_corrections, 0);  /* off when asked */
  ck_assert_int_eq(s_loss.second_order_corrections, 0); /* off with a robust loss */
  ck_assert_int_le(s_on.iterations, s_off.iterations);
  /* correction_below: from (0.92, 0.92^2) on the valley floor the full
   * Gauss-Newton step is accepted with a gain ratio of 1 - 100 (1 - x)^2 =
   * 0.36 (it lands 10 (1 - x)^2 off the floor); corrected, it is exact. With
   * correction_below 0 only refused steps are corrected: two iterations. */
  mocap_gn_summary s_refused, s_poor;
  double d[2] = {0.92, 0.92 * 0.92}, e[2] = {0.92, 0.92 * 0.92};
  rosen_solve_from(1, 0.0, MOCAP_LOSS_NONE, &s_refused, d);
  rosen_solve_from(1, MOCAP_GN_DEFAULT_CORRECTION_BELOW, MOCAP_LOSS_NONE, &s_poor, e);
  printf("rosenbrock from the valley floor: correction_below 0: %d iterations (%d corrected); %g: %d (%d)\n",
         s_refused.iterations, s_refused.second_order_corrections, MOCAP_GN_DEFAULT_CORRECTION_BELOW, s_poor.iterations,
         s_poor.second_order_corrections);
  for (int i = 0; i < 2; ++i) {
    ck_assert_double_eq_tol(d[i], 1.0, 1e-6);
    ck_assert_double_eq_tol(e[i], 1.0, 1e-6);
  }
  ck_assert_int_eq(s_refused.second_order_corrections, 0);
  ck_assert_int_eq(s_poor.second_order_corrections, 1);
  ck_assert_int_lt(s_poor.iterations, s_refused.iterations);
}
END_TEST

START_TEST(test_solve_exit_status_not_converged) {
  char *dir = tu_mkdtemp(), cmd[8192], *err = NULL;
  snprintf(cmd, sizeof cmd, "%s simulate -q --body lower_body --duration 4 --imu-rate 60 --out %s/s", MOCAP_APP, dir);
  ck_assert_int_eq(tu_run(cmd, NULL), 0);
  snprintf(cmd, sizeof cmd,
           "%s solve -q --body lower_body --recording %s/s/sub-sim_task-walk_tracksys-imu_motion.tsv --rate 10 "
           "--max-iterations 1 --out %s/o",
           MOCAP_APP, dir, dir);
  ck_assert_int_eq(tu_run(cmd, &err), 3);
  free(err);
  char *p = tu_path(dir, "o/summary.json"), *txt = tu_read_file(p);
  ck_assert_ptr_nonnull(txt);
  ck_assert_ptr_nonnull(strstr(txt, "\"converged\": false"));
  free(txt);
  free(p);
  p = tu_path(dir, "o/joint_angles.tsv");
  ck_assert(tu_exists(p));
  free(p);
  free(dir);
}
END_TEST

int main(void) {
  Suite *s = suite_create("gn");
  TCase *tc = tcase_create("gn");
  tcase_set_timeout(tc, 120);
  tcase_add_test(tc, test_riccati_matches_cholmod_first_step);
  tcase_add_test(tc, test_riccati_and_cholmod_same_solution);
  tcase_add_test(tc, test_threads_same_solution);
  tcase_add_test(tc, test_full_body_riccati_converges);
  tcase_add_test(tc, test_constant_blocks_and_limits);
  tcase_add_test(tc, test_options_and_unsupported);
  tcase_add_test(tc, test_solve_exit_status_not_converged);
  tcase_add_test(tc, test_function_tolerance);
  tcase_add_test(tc, test_second_order_correction);
  suite_add_tcase(s, tc);
  return tu_run_suite(s);
}
