/* test_gn_policy.c: the Gauss-Newton solver's globalisation (policy.c,
 * linesearch.c): the damping, the merit function's penalty and model, the
 * progress of a solve, and the constraint curvature's gates, on a scripted
 * back end and small problems. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <mocap/mocap.h>

#include "gn_util.h"
#include "solvers/gn/backend.h"
#include "solvers/gn/layout.h"
#include "solvers/gn/linesearch.h"
#include "solvers/gn/policy.h"
#include "test_util.h"
#include "tprob.h"

/* ---- the globalisation (policy.c, linesearch.c), on a scripted back end and small problems ---- */

/* A back end whose factorisation is singular below a damping of `needs` and
 * records every damping it was asked for. */
typedef struct {
  double needs;
  double regs[16];
  int n;
  const double *nu;
} mock_backend;

static void mock_set_multipliers(void *impl, const double *nu) { ((mock_backend *)impl)->nu = nu; }
static int mock_factor(void *impl, double reg, const double *e, double *cost, double *viol) {
  mock_backend *m = impl;
  (void)e;
  if (m->n < 16) m->regs[m->n++] = reg;
  *cost = 1.0, *viol = 0.0;
  return reg >= m->needs ? MOCAP_OK : MOCAP_SINGULAR;
}
static int mock_pd_norm(void *impl, const double *nu, double *pd) {
  (void)impl, (void)nu;
  *pd = 1.0;
  return MOCAP_OK;
}
static int mock_step(void *impl, double *dx, double *nu) {
  (void)impl, (void)dx, (void)nu;
  return MOCAP_OK;
}
static int mock_model(const void *impl, const double *dx, const double *nu, double *gdx, double *nuc) {
  (void)impl, (void)dx, (void)nu;
  *gdx = -1.0, *nuc = 0.0;
  return MOCAP_OK;
}
static void mock_stats(const void *impl, mocap__backend_stats *o) {
  (void)impl;
  memset(o, 0, sizeof *o);
  o->curvature_terms = 2;
}
static void mock_destroy(void *impl) { (void)impl; }
static const mocap__backend_ops mock_ops = {"mock",    mock_set_multipliers, mock_factor, mock_pd_norm,
                                            mock_step, mock_model,           mock_stats,  mock_destroy};

/* A policy for the options o and n constraint terms. */
static mocap__policy policy_of(const mocap_gn_options *o, size_t n) {
  mocap__policy pol;
  ck_assert_int_eq(mocap__policy_init(&pol, o, n), MOCAP_OK);
  return pol;
}

/* The Levenberg-Marquardt damping: a singular factorisation raises it by
 * damping_increase, doubled per raise (x2, x4, x8, ...), and is repeated; a
 * good step lowers it by max(damping_decrease, 1 - (2 rho - 1)^3), not
 * below damping, and resets the raise; a raise past max_damping is the
 * last (the failure is returned); from 0 the first raise is damping_floor. */
START_TEST(test_policy_damping) {
  mocap_gn_options o = mocap_gn_options_default();
  mocap__policy pol = policy_of(&o, 0);
  mock_backend m = {1e-6, {0}, 0, NULL};
  mocap__backend be = {&mock_ops, &m, MOCAP_GN_CHOLMOD, NULL};
  double cost, viol;
  ck_assert_int_eq(mocap__policy_factor(&pol, &be, NULL, NULL, &cost, &viol), MOCAP_OK);
  const double raise[5] = {1e-9, 2e-9, 8e-9, 6.4e-8, 1.024e-6};
  ck_assert_int_eq(m.n, 5);
  for (int i = 0; i < 5; ++i) ck_assert_double_eq_tol(m.regs[i], raise[i], 1e-20);
  ck_assert_double_eq_tol(pol.fact_mu, 1.024e-6, 1e-20);
  ck_assert_int_eq(pol.fact_curv, 1);
  mocap__policy_gain(&pol, 1.0); /* a perfect model: / 3 */
  ck_assert_double_eq_tol(pol.mu, 1.024e-6 / 3.0, 1e-20);
  ck_assert_double_eq(pol.grow, o.damping_increase);
  mocap__policy_gain(&pol, 0.5); /* x 1 */
  ck_assert_double_eq_tol(pol.mu, 1.024e-6 / 3.0, 1e-20);
  mocap__policy_gain(&pol, 0.25); /* x (1 + 1/8) */
  ck_assert_double_eq_tol(pol.mu, 1.125 * 1.024e-6 / 3.0, 1e-20);
  for (int i = 0; i < 30; ++i) mocap__policy_gain(&pol, 1.0);
  ck_assert_double_eq(pol.mu, o.damping); /* not below the option */
  mocap__policy_raise(&pol); /* a refused step */
  ck_assert_double_eq_tol(pol.mu, 2.0 * o.damping, 1e-22);
  mocap__policy_raise(&pol);
  ck_assert_double_eq_tol(pol.mu, 8.0 * o.damping, 1e-22);
  mocap__policy_free(&pol);
  /* Never enough: the raise that passes max_damping is the last. */
  o.max_damping = 1e-6;
  pol = policy_of(&o, 0);
  m.needs = 1.0, m.n = 0;
  pol.fact_mu = -1.0;
  ck_assert_int_eq(mocap__policy_factor(&pol, &be, NULL, NULL, &cost, &viol), MOCAP_SINGULAR);
  ck_assert_int_eq(m.n, 5);
  ck_assert_double_eq_tol(m.regs[4], 1.024e-6, 1e-20);
  ck_assert_double_eq(pol.fact_mu, -1.0); /* a failure records nothing */
  mocap__policy_free(&pol);
  /* From a damping of 0 the first raise is the floor; other factors. */
  o = mocap_gn_options_default();
  o.damping = 0.0, o.damping_floor = 1e-10, o.damping_increase = 10.0;
  pol = policy_of(&o, 0);
  m.needs = 1e-9, m.n = 0;
  ck_assert_int_eq(mocap__policy_factor(&pol, &be, NULL, NULL, &cost, &viol), MOCAP_OK);
  ck_assert_int_eq(m.n, 3);
  ck_assert_double_eq(m.regs[0], 0.0);
  ck_assert_double_eq(m.regs[1], 1e-10);
  ck_assert_double_eq_tol(m.regs[2], 1e-9, 1e-24);
  mocap__policy_raise(&pol); /* the next raise: x 20 */
  ck_assert_double_eq_tol(pol.mu, 2e-8, 1e-23);
  mocap__policy_free(&pol);
}
END_TEST

/* The merit function's penalty weight: at least |nu_new| (which it follows
 * up and down), and at least what a step needs for its predicted decrease
 * to be 0.1 sigma |c| (Nocedal & Wright 18.36), which is never lowered. */
START_TEST(test_policy_penalty) {
  const mocap_gn_options o = mocap_gn_options_default();
  mocap__policy pol = policy_of(&o, 0);
  mocap__policy_penalty(&pol, -5.0, 2.0, 0.0, 7.0); /* feasible: the multipliers' bound */
  ck_assert_double_eq(pol.sigma, 7.0);
  mocap__policy_penalty(&pol, -5.0, 2.0, 1.0, 3.0); /* a descent of f: nothing needed */
  ck_assert_double_eq(pol.sigma, 3.0);
  mocap__policy_penalty(&pol, 8.0, 4.0, 0.5, 3.0); /* f rises by 10 in the model: (8 + 2) / (0.9 x 0.5) */
  ck_assert_double_eq_tol(pol.sigma, 10.0 / 0.45, 1e-12);
  mocap__policy_penalty(&pol, 8.0, -4.0, 0.5, 1.0); /* negative curvature counts as none */
  ck_assert_double_eq_tol(pol.sigma, 10.0 / 0.45, 1e-12);
  mocap__policy_penalty(&pol, -1.0, 1.0, 0.5, 40.0);
  ck_assert_double_eq(pol.sigma, 40.0);
  mocap__policy_penalty(&pol, -1.0, 1.0, 0.5, 1.0); /* what was needed stays */
  ck_assert_double_eq_tol(pol.sigma, 10.0 / 0.45, 1e-12);
  mocap__policy_free(&pol);
}
END_TEST

/* The model of the merit function (linesearch.c): on a problem whose
 * Gauss-Newton model is exact (linear residuals and constraints, an
 * infeasible start) the full step's gain ratio is 1, with either back end,
 * and the step is taken whole. */
START_TEST(test_merit_model) {
  unsigned rs = 11;
  tprob *tp = tp_new(3, 4);
  int x0 = tp_euc(tp, &rs, 3), x1 = tp_euc(tp, &rs, 3), x2 = tp_euc(tp, &rs, 2);
  int b01[2] = {x0, x1}, b12[2] = {x1, x2}, b2[1] = {x2};
  tp_lin(tp, &rs, 0, 5, 2, b01);
  tp_lin(tp, &rs, 0, 4, 2, b12);
  tp_lin(tp, &rs, 0, 2, 1, b2);
  tp_lin(tp, &rs, 1, 2, 2, b01); /* two constraint rows */
  double v0[3][TS_MAX];
  memcpy(v0, tp->val, sizeof v0);
  for (int kind = 0; kind < 2; ++kind) {
    memcpy(tp->val, v0, sizeof v0); /* the same start for both */
    mocap_problem *p = tp_build(tp);
    mocap__layout L;
    ck_assert_int_eq(mocap__layout_init(&L, p), MOCAP_OK);
    mocap_gn_options o = mocap_gn_options_default();
    mocap__policy pol = policy_of(&o, p->n_con);
    mocap__backend *be = NULL;
    mocap__backend_config cfg = mocap__backend_config_default();
    cfg.gate = pol.gate;
    ck_assert_int_eq(mocap__backend_create(MOCAP_GN_CHOLMOD, p, &L, &cfg, &be, NULL), MOCAP_OK);
    mocap__gn_ws w;
    ck_assert_int_eq(mocap__gn_ws_init(&w, p, &L, kind), MOCAP_OK);
    double *dx = calloc(L.n_var, sizeof *dx), nu[2] = {0, 0}, nu_new[2], nu_try[2], step, rstep;
    mocap__ls_model m;
    ck_assert_int_eq(mocap__policy_factor(&pol, be, nu, NULL, &m.cost, &step), MOCAP_OK);
    mocap__backend_stats bs;
    mocap__backend_stats_of(be, &bs);
    m.con_sq = bs.con_sq, m.mu = pol.fact_mu;
    ck_assert_double_gt(m.con_sq, 1e-6); /* the start is infeasible */
    ck_assert_int_eq(mocap__backend_step(be, dx, nu_new), MOCAP_OK);
    ck_assert_int_eq(mocap__backend_model(be, dx, nu_new, &m.gdx, &m.uc), MOCAP_OK);
    m.dx_sq = 0.0;
    for (size_t i = 0; i < L.n_var; ++i) m.dx_sq += dx[i] * dx[i];
    mocap__gn_step_norms(p, &L, dx, &step, &rstep);
    int nf = 0, ncorr = 0;
    mocap__ls_result ls;
    mocap__linesearch(&w, &pol, be, dx, &step, &rstep, nu, nu_new, nu_try, &m, &nf, &ncorr, &ls);
    printf("merit model (%s): pred %.6e, gain ratio %.12f, sigma %.3e\n", kind ? "with correction" : "plain", ls.pred,
           ls.rho, pol.sigma);
    ck_assert(ls.accepted && ls.full && !ls.corrected);
    ck_assert_int_eq(nf, 0);
    ck_assert_double_eq_tol(ls.rho, 1.0, 1e-8);
    ck_assert_double_le(ls.max_violation, 1e-10);
    free(dx);
    mocap__gn_ws_free(&w);
    mocap__backend_destroy(&be);
    mocap__policy_free(&pol);
    mocap__layout_free(&L);
    mocap_problem_destroy(&p);
  }
  tp_free(tp);
}
END_TEST

/* Every iteration that moves decreases the merit function: Rosenbrock from
 * (-1.2, 1) with neither the correction nor backtracking (pure Levenberg-
 * Marquardt) refuses some full steps (step size 0: the damping is raised and
 * the next iteration solves again) and still reaches (1, 1) with a cost that
 * never rises; with backtracking too. */
typedef struct {
  double cost[64];
  double s[64];
  int n;
} trace;
static int trace_cb(void *user, const mocap_gn_iteration *it) {
  trace *t = user;
  if (t->n < 64) t->cost[t->n] = it->cost, t->s[t->n] = it->step_size, t->n++;
  return 0;
}
START_TEST(test_globalisation_progress) {
  for (int bt = 0; bt < 2; ++bt) {
    mocap_problem *p = NULL;
    ck_assert_int_eq(mocap_problem_create(&p), MOCAP_OK);
    double xy[2] = {-1.2, 1.0};
    int b = mocap_problem_add_block(p, xy, 2, MOCAP_BLOCK_EUCLIDEAN, MOCAP_STAGE_NONE);
    ck_assert_int_ge(mocap_problem_add_residual(p, rosen_cost, NULL, 2, 1, &b, NULL), 0);
    mocap_gn_options o = mocap_gn_options_default();
    o.second_order_correction = 0;
    o.max_backtracks = bt ? MOCAP_GN_DEFAULT_MAX_BACKTRACKS : 0;
    trace t = {{0}, {0}, 0};
    o.callback = trace_cb, o.callback_user = &t;
    mocap_gn_summary s;
    mocap_error err;
    ck_assert_int_eq(mocap_gn_solve(p, &o, &s, &err), MOCAP_OK);
    int refused = 0, backtracked = 0;
    for (int i = 0; i < t.n; ++i) {
      refused += t.s[i] == 0.0;
      backtracked += t.s[i] > 0.0 && t.s[i] < 1.0;
      if (i > 0) ck_assert_double_le(t.cost[i], t.cost[i - 1]);
    }
    printf("rosenbrock, %s: %d iterations, %d refused, %d backtracked, final damping %.1e\n",
           bt ? "backtracking" : "pure Levenberg-Marquardt", s.iterations, refused, backtracked, s.final_damping);
    ck_assert_int_gt(bt ? backtracked : refused, 0);
    if (!bt) ck_assert_int_eq(backtracked, 0);
    ck_assert_double_eq_tol(xy[0], 1.0, 1e-6);
    ck_assert_double_eq_tol(xy[1], 1.0, 1e-6);
    mocap_problem_destroy(&p);
  }
}
END_TEST

/* The curvature gates: on once the multipliers have settled (a change of at
 * most curvature_settled of their size), never with constraint_curvature
 * off or zero multipliers; and the weak-term gate on a rotation constraint:
 * decided at the term's first evaluation against the cost's diagonal, a
 * weak term never added afterwards, a strong one repeated exactly for a
 * re-factorisation, what was added counted. */
START_TEST(test_policy_curvature_gates) {
  mocap_gn_options o = mocap_gn_options_default();
  mocap__policy pol = policy_of(&o, 2);
  const double nu[3] = {10.0, -4.0, 1.0}, settled[3] = {14.0, -4.0, 1.0}, moved[3] = {30.0, -4.0, 1.0};
  const double zero[3] = {0.0, 0.0, 0.0};
  mocap__policy_multipliers(&pol, nu, moved, 3); /* changed by 20 of 30 > 0.5 */
  ck_assert_int_eq(pol.curv_on, 0);
  mocap__policy_multipliers(&pol, nu, settled, 3); /* 4 of 14 */
  ck_assert_int_eq(pol.curv_on, 1);
  mocap__policy_multipliers(&pol, zero, zero, 3);
  ck_assert_int_eq(pol.curv_on, 0);
  mocap__policy_free(&pol);
  o.constraint_curvature = 0;
  pol = policy_of(&o, 2);
  mocap__policy_multipliers(&pol, nu, settled, 3);
  ck_assert_int_eq(pol.curv_on, 0);
  /* The weak-term gate (ratio curvature_weak = 0.1). */
  unsigned rs = 3;
  tprob *tp = tp_new(4, 2);
  int q0 = tp_quat(tp, &rs), x0 = tp_euc(tp, &rs, 3), q1 = tp_quat(tp, &rs), x1 = tp_euc(tp, &rs, 3);
  tp_rot(tp, &rs, 1, q0, x0, 2.0);
  tp_rot(tp, &rs, 1, q1, x1, 2.0);
  mocap_problem *p = tp_build(tp);
  const double mult[3] = {30.0, -50.0, 20.0};
  double K[36], K2[36], hd_small[6], hd_large[6];
  for (int i = 0; i < 6; ++i) hd_small[i] = 1e-3, hd_large[i] = 1e9;
  mocap__curv_gate *g = pol.gate;
  mocap__curv_gate_begin(g);
  ck_assert_int_eq(mocap__curv_gate_eval(g, p, 0, mult, K, hd_small), 6); /* strong: added */
  ck_assert_int_eq(mocap__curv_gate_eval(g, p, 1, mult, K2, hd_large), 0); /* weak: not even this once */
  ck_assert_uint_eq(mocap__curv_gate_added(g), 1);
  ck_assert_int_eq(mocap__curv_gate_open(g, 0), 1);
  ck_assert_int_eq(mocap__curv_gate_open(g, 1), 0);
  ck_assert_int_eq(mocap__curv_gate_repeat(g, p, 0, mult, K2), 6);
  ck_assert(!memcmp(K, K2, sizeof K));
  ck_assert_int_eq(mocap__curv_gate_repeat(g, p, 1, mult, K2), 0);
  mocap__curv_gate_begin(g);
  ck_assert_uint_eq(mocap__curv_gate_added(g), 0);
  ck_assert_int_eq(mocap__curv_gate_repeat(g, p, 0, mult, K2), 0); /* not added since begin */
  ck_assert_int_eq(mocap__curv_gate_eval(g, p, 1, mult, K2, hd_small), 0); /* weak for good */
  ck_assert_int_eq(mocap__curv_gate_eval(g, p, 0, mult, K2, NULL), 6); /* strong for good */
  ck_assert_uint_eq(mocap__curv_gate_added(g), 1);
  mocap__policy_free(&pol);
  mocap_problem_destroy(&p);
  tp_free(tp);
}
END_TEST

/* The weak-term gate measurably helps (docs/solver.md, "The globalisation,
 * measured"), so it stays as the option curvature_weak: on the lower body,
 * whose segments all have sensors, every joint's curvature is weak next to
 * the sensors' orientation terms, and the default adds none (no
 * differencing); with curvature_weak = 0 every joint's is added, to the
 * same point in no fewer iterations. */
typedef struct {
  int curv, n;
} curv_count;
static int curv_cb(void *user, const mocap_gn_iteration *it) {
  curv_count *c = user;
  c->curv += it->curvature, c->n++;
  return 0;
}
START_TEST(test_curvature_weak_gate) {
  mocap_estimator *e = make_estimator(6.0, 60.0, 10.0, 3);
  mocap_problem *p = mocap_estimator_problem(e);
  size_t n;
  double *x0 = snapshot(p, &n);
  mocap_gn_options o = mocap_gn_options_default();
  mocap_gn_summary s1, s2;
  mocap_error err;
  curv_count c1 = {0, 0}, c2 = {0, 0};
  o.callback = curv_cb, o.callback_user = &c1;
  ck_assert_int_eq(mocap_gn_solve(p, &o, &s1, &err), MOCAP_OK);
  double *x1 = snapshot(p, &n);
  restore(p, x0);
  o.curvature_weak = 0.0, o.callback_user = &c2;
  ck_assert_int_eq(mocap_gn_solve(p, &o, &s2, &err), MOCAP_OK);
  printf("lower body: with the weak-term gate %d iterations (%d with curvature), without %d (%d with curvature), "
         "max value difference %.2e\n",
         s1.iterations, c1.curv, s2.iterations, c2.curv, max_diff(p, x1));
  ck_assert_int_eq(c1.curv, 0);
  ck_assert_int_gt(c2.curv, 0);
  ck_assert_int_le(s1.iterations, s2.iterations);
  ck_assert_double_le(max_diff(p, x1), TOL_SOLUTIONS);
  free(x0), free(x1);
  mocap_estimator_destroy(&e);
}
END_TEST

int main(void) {
  Suite *s = suite_create("gn_policy");
  TCase *tp = tcase_create("policy");
  tcase_set_timeout(tp, 120);
  tcase_add_test(tp, test_policy_damping);
  tcase_add_test(tp, test_policy_penalty);
  tcase_add_test(tp, test_merit_model);
  tcase_add_test(tp, test_globalisation_progress);
  tcase_add_test(tp, test_policy_curvature_gates);
  tcase_add_test(tp, test_curvature_weak_gate);
  suite_add_tcase(s, tp);
  return tu_run_suite(s);
}
