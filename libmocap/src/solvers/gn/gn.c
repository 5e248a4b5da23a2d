/* gn.c: the infeasible-start Gauss-Newton iteration (gn.h), the driver: its
 * options, the set-up (layout, back end, policy, workspace), the iteration
 * and the stopping tests. The linear algebra is a back end behind one
 * interface (backend.h: Riccati or CHOLMOD), the line search and the
 * manifold update are linesearch.c, the damping and curvature rules
 * policy.c (docs/solver.md). All memory is allocated before the first
 * iteration. */
#define _POSIX_C_SOURCE 200809L
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "core/util.h"
#include "mocap/gn.h"
#include "solvers/gn/backend.h"
#include "solvers/gn/layout.h"
#include "solvers/gn/linesearch.h"
#include "solvers/gn/marginals.h"
#include "solvers/gn/policy.h"

/* The damping's largest share of the model's curvature along a step that
 * may still show convergence (gn_iteration). */
#define MOCAP__STOP_DAMPING 1e-3

mocap_gn_options mocap_gn_options_default(void) {
  mocap_gn_options o;
  memset(&o, 0, sizeof o);
  o.max_iterations = MOCAP_GN_DEFAULT_MAX_ITERATIONS;
  o.constraint_tol = MOCAP_GN_DEFAULT_CONSTRAINT_TOL;
  o.step_tol = MOCAP_GN_DEFAULT_STEP_TOL;
  o.rel_cost_tol = MOCAP_GN_DEFAULT_REL_COST_TOL;
  o.function_tol = MOCAP_GN_DEFAULT_FUNCTION_TOL;
  o.rotation_step_tol = MOCAP_GN_DEFAULT_ROTATION_STEP_TOL;
  o.damping = MOCAP_GN_DEFAULT_DAMPING;
  o.armijo = MOCAP_GN_DEFAULT_ARMIJO;
  o.backtrack = MOCAP_GN_DEFAULT_BACKTRACK;
  o.max_backtracks = MOCAP_GN_DEFAULT_MAX_BACKTRACKS;
  o.second_order_correction = 1;
  o.constraint_curvature = 1;
  o.damping_increase = MOCAP_GN_DEFAULT_DAMPING_INCREASE;
  o.damping_floor = MOCAP_GN_DEFAULT_DAMPING_FLOOR;
  o.max_damping = MOCAP_GN_MAX_DAMPING;
  o.damping_decrease = MOCAP_GN_DAMPING_DECREASE;
  o.curvature_settled = MOCAP_GN_CURVATURE_SETTLED;
  o.curvature_weak = MOCAP_GN_DEFAULT_CURVATURE_WEAK;
  o.factor_budget = MOCAP_GN_RICCATI_FACTOR_BUDGET;
  o.threads = MOCAP_GN_DEFAULT_THREADS;
  o.correction_below = MOCAP_GN_DEFAULT_CORRECTION_BELOW;
  o.linear_solver = MOCAP_GN_AUTO;
  return o;
}

#define GN_BAD(...) mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "gn options: " __VA_ARGS__)

int mocap_gn_options_validate(const mocap_gn_options *o, mocap_error *err) {
  if (!o) return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "gn options: NULL");
  if (o->max_iterations < 1) return GN_BAD("max_iterations must be >= 1 (got %d)", o->max_iterations);
  if (!(o->constraint_tol > 0) || !isfinite(o->constraint_tol))
    return GN_BAD("constraint_tol must be > 0 (got %g)", o->constraint_tol);
  if (!(o->step_tol > 0) || !isfinite(o->step_tol)) return GN_BAD("step_tol must be > 0 (got %g)", o->step_tol);
  if (!(o->rel_cost_tol >= 0)) return GN_BAD("rel_cost_tol must be >= 0 (got %g)", o->rel_cost_tol);
  if (!(o->function_tol >= 0) || !isfinite(o->function_tol))
    return GN_BAD("function_tol must be >= 0 (got %g)", o->function_tol);
  if (!(o->rotation_step_tol >= 0)) return GN_BAD("rotation_step_tol must be >= 0 (got %g)", o->rotation_step_tol);
  if (!(o->damping >= 0) || !isfinite(o->damping)) return GN_BAD("damping must be >= 0 (got %g)", o->damping);
  if (!(o->armijo > 0 && o->armijo < 0.5)) return GN_BAD("armijo must be in (0, 0.5) (got %g)", o->armijo);
  if (!(o->backtrack > 0 && o->backtrack < 1)) return GN_BAD("backtrack must be in (0, 1) (got %g)", o->backtrack);
  if (o->max_backtracks < 0) return GN_BAD("max_backtracks must be >= 0");
  if (!(o->damping_increase > 1) || !isfinite(o->damping_increase))
    return GN_BAD("damping_increase must be > 1 (got %g)", o->damping_increase);
  if (!(o->damping_floor > 0) || !isfinite(o->damping_floor))
    return GN_BAD("damping_floor must be > 0 (got %g)", o->damping_floor);
  if (!(o->max_damping >= o->damping) || !isfinite(o->max_damping))
    return GN_BAD("max_damping must be >= damping (got %g)", o->max_damping);
  if (!(o->damping_decrease > 0 && o->damping_decrease <= 1))
    return GN_BAD("damping_decrease must be in (0, 1] (got %g)", o->damping_decrease);
  if (!(o->curvature_settled >= 0) || !isfinite(o->curvature_settled))
    return GN_BAD("curvature_settled must be >= 0 (got %g)", o->curvature_settled);
  if (!(o->curvature_weak >= 0) || !isfinite(o->curvature_weak))
    return GN_BAD("curvature_weak must be >= 0 (got %g)", o->curvature_weak);
  if (!(o->correction_below >= 0 && o->correction_below <= 1))
    return GN_BAD("correction_below must be in [0, 1] (got %g)", o->correction_below);
  if (o->linear_solver < MOCAP_GN_AUTO || o->linear_solver > MOCAP_GN_CHOLMOD)
    return GN_BAD("unknown linear solver %d", (int)o->linear_solver);
  if (o->threads < 0) return GN_BAD("threads must be >= 0 (got %d)", o->threads);
  return MOCAP_OK;
}

const char *mocap_gn_linear_solver_name(mocap_gn_linear_solver s) {
  switch (s) {
    case MOCAP_GN_RICCATI: return "riccati";
    case MOCAP_GN_CHOLMOD: return "cholmod";
    default: return "auto";
  }
}

static double now_s(void) {
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static double cpu_s(void) {
  struct timespec ts;
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* One solve's state. */
typedef struct {
  mocap_problem *p;
  mocap_gn_options opt;
  mocap_gn_summary *sum;
  mocap__layout L;
  mocap__backend *be;
  mocap__policy pol;
  mocap__gn_ws w;
  double *dx, *nu, *nu_new, *nu_try;
  double cost, con_sq, viol, prev_cost, prev_dec, t0;
  int have_factor; /* the back end holds a factorisation at the current point */
  int moved;       /* a line search ran since the last factorisation (whose point w.save holds) */
  double *final_x; /* with opt.marginals: the final values while the pass runs at the factorised point */
  int st;          /* the solve's outcome (MOCAP_OK while it runs) */
} gn_t;

/* The stopping test at a point with violation viol after a step with
 * largest component step and rotation rstep that changed the cost by dcost
 * from cost: its message, or NULL when not converged. A step the damping
 * shortened (undamped 0) proves nothing. */
static const char *converged(const mocap_gn_options *o, int undamped, double viol, double step, double rstep,
                             double dcost, double cost) {
  if (!undamped || !(viol <= o->constraint_tol) ||
      !(step <= o->step_tol || dcost <= o->rel_cost_tol * cost || rstep <= o->rotation_step_tol))
    return NULL;
  return step <= o->step_tol ? "step and constraint violation below tolerance"
         : rstep <= o->rotation_step_tol ? "rotation step and constraint violation below tolerance"
                                         : "cost change and constraint violation below tolerance";
}

static void set_converged(gn_t *g, const char *message) {
  g->sum->converged = 1;
  g->sum->status = MOCAP_OK;
  g->sum->message = message;
}

/* Numbering, back end, policy and workspace: everything a solve allocates. */
static int gn_setup(gn_t *g, mocap_error *err) {
  mocap_problem *p = g->p;
  if (mocap__layout_init(&g->L, p)) return mocap_error_set(err, MOCAP_E_NOMEM, NULL, 0, "gn: out of memory");
  g->sum->n_variables = g->L.n_var;
  g->sum->n_residuals = p->rows_res;
  g->sum->n_constraints = g->L.n_con;
  int st = mocap__policy_init(&g->pol, &g->opt, p->n_con);
  if (st) return mocap_error_set(err, st, NULL, 0, "gn: out of memory");
  mocap__backend_config cfg = mocap__backend_config_default();
  cfg.factor_budget = g->opt.factor_budget;
  cfg.threads = g->opt.threads;
  cfg.gate = g->pol.gate;
  if ((st = mocap__backend_create(g->opt.linear_solver, p, &g->L, &cfg, &g->be, err))) return st;
  g->sum->linear_solver = g->be->kind;
  st = mocap__gn_ws_init(&g->w, p, &g->L, g->opt.second_order_correction);
  g->dx = mocap__calloc(g->L.n_var + 1, sizeof *g->dx);
  g->nu = mocap__calloc(g->L.n_con + 1, sizeof *g->nu);
  g->nu_new = mocap__calloc(g->L.n_con + 1, sizeof *g->nu_new);
  g->nu_try = mocap__calloc(g->L.n_con + 1, sizeof *g->nu_try);
  if (g->opt.marginals) g->final_x = mocap__malloc((g->w.n_amb + 1) * sizeof *g->final_x);
  if (st || !g->dx || !g->nu || !g->nu_new || !g->nu_try || (g->opt.marginals && !g->final_x))
    return mocap_error_set(err, MOCAP_E_NOMEM, NULL, 0, "gn: out of memory");
  mocap__backend_stats bs;
  mocap__backend_stats_of(g->be, &bs);
  g->sum->workspace_bytes = mocap__gn_ws_bytes(&g->w) + (g->L.n_var + 3 * g->L.n_con) * sizeof(double) + bs.bytes;
  g->sum->threads = bs.threads > 1 ? bs.threads : 1;
  return MOCAP_OK;
}

/* A failed evaluation: its status, message and error. */
static int eval_failed(gn_t *g, int st, mocap_error *err) {
  g->sum->status = st;
  g->sum->message = st == MOCAP_NAN ? "a residual or Jacobian is not finite" : "a cost callback failed";
  return mocap_error_set(err, st, NULL, 0, "gn: %s", g->sum->message);
}

/* The function tolerance (docs/accuracy.md): a full step (s = 1, possibly
 * corrected) whose cost decrease, and the decrease still to come estimated
 * from the observed linear rate rho = dec_k / dec_{k-1} as
 * dec_k rho / (1 - rho), are both below function_tol relative to the cost.
 * A full Gauss-Newton step decreases the cost by what its model predicts
 * (the correction removes the second-order error), so this is the
 * Gauss-Newton decrement; with quadratic convergence rho -> 0. */
static int function_tol_met(gn_t *g, int undamped, double s, double cost_new, double viol_new) {
  const double dec = g->cost - cost_new;
  if (!(undamped && s == 1.0 && dec >= 0 && g->opt.function_tol > 0)) {
    g->prev_dec = NAN;
    return 0;
  }
  double rho = g->prev_dec > 0 ? dec / g->prev_dec : INFINITY;
  double rest = rho < 1.0 ? dec * rho / (1.0 - rho) : INFINITY;
  g->sum->estimated_remaining_decrease = rest;
  if (viol_new <= g->opt.constraint_tol && dec <= g->opt.function_tol * cost_new &&
      rest <= g->opt.function_tol * cost_new) {
    set_converged(g, "cost decrease (made and still to come) and constraint violation below tolerance");
    return 1;
  }
  g->prev_dec = dec;
  return 0;
}

/* The factorisation at the current point (its cost, |c|^2 and largest |c|
 * there), the step, and the model's g^T dx and nu_new^T c. */
static int factor_and_step(gn_t *g, double *pd, mocap__ls_model *m) {
  int st = MOCAP_OK;
  if (!g->have_factor) {
    st = mocap__policy_factor(&g->pol, g->be, g->nu, NULL, &g->cost, &g->viol);
    g->sum->factorisations++;
  }
  g->have_factor = 0;
  g->moved = 0;
  mocap__backend_stats bs;
  mocap__backend_stats_of(g->be, &bs);
  g->con_sq = bs.con_sq;
  *pd = NAN;
  if (st == MOCAP_OK && g->opt.callback) st = mocap__backend_pd_norm(g->be, g->nu, pd); /* for the log */
  if (st == MOCAP_OK) st = mocap__backend_step(g->be, g->dx, g->nu_new);
  if (st == MOCAP_OK) st = mocap__backend_model(g->be, g->dx, g->nu_new, &m->gdx, &m->uc);
  m->cost = g->cost, m->con_sq = g->con_sq, m->mu = g->pol.fact_mu, m->dx_sq = 0.0;
  for (size_t i = 0; i < g->L.n_var; ++i) m->dx_sq += g->dx[i] * g->dx[i];
  return st;
}

/* One Gauss-Newton iteration: the step from the factorisation at the current
 * point, the stopping test, the step's acceptance on the merit function and
 * the damping's update, the tests at the new point. Returns 1 to go on, 0 to
 * stop (g->st set on failure). */
static int gn_iteration(gn_t *g, int it, mocap_error *err) {
  mocap_gn_summary *sum = g->sum;
  const mocap_gn_options *o = &g->opt;
  double pd;
  mocap__ls_model m;
  int st = factor_and_step(g, &pd, &m);
  const double step_mu = g->pol.fact_mu;
  const int step_curv = g->pol.fact_curv;
  if (st == MOCAP_SINGULAR) {
    g->st = mocap_error_set(err, st, NULL, 0, "gn: the KKT system is singular at iteration %d", it);
    return 0;
  }
  if (st) {
    g->st = eval_failed(g, st, err);
    return 0;
  }
  double step, rstep;
  mocap__gn_step_norms(g->p, &g->L, g->dx, &step, &rstep);
  mocap__policy_multipliers(&g->pol, g->nu, g->nu_new, g->L.n_con);
  sum->iterations = it;
  sum->final_step_norm = step;
  /* The steps and cost changes judge convergence only where the damping did
   * not shorten the step: it is the least one, or its share of the model's
   * curvature along the step, mu |dx|^2 / dx^T (W + mu I) dx, is at most
   * MOCAP__STOP_DAMPING. */
  const int undamped = step_mu <= fmax(o->damping, o->damping_floor) ||
                       step_mu * m.dx_sq <= MOCAP__STOP_DAMPING * (m.uc - m.gdx);
  const char *msg = converged(o, undamped, g->viol, step, rstep, fabs(g->prev_cost - g->cost), g->cost);
  if (msg) {
    set_converged(g, msg);
    return 0;
  }
  mocap__ls_result ls;
  mocap__linesearch(&g->w, &g->pol, g->be, g->dx, &step, &rstep, g->nu, g->nu_new, g->nu_try, &m,
                    &sum->factorisations, &sum->second_order_corrections, &ls);
  g->moved = 1;
  sum->iterations = it + 1;
  if (ls.full) {
    mocap__policy_gain(&g->pol, ls.rho);
  } else {
    mocap__policy_raise(&g->pol);
  }
  if (o->callback) {
    mocap_gn_iteration log = {it,        g->cost, g->viol,    pd,         step, ls.s, now_s() - g->t0, step_mu,
                              sum->factorisations, step_curv, 0};
    if (o->callback(o->callback_user, &log)) {
      sum->message = "stopped by the callback";
      return 0;
    }
  }
  if (!ls.accepted) {
    /* No point along the step decreased the merit function: the next
     * iteration solves again here, with the raised damping. */
    if (g->pol.mu <= o->max_damping) return 1;
    sum->message = "no step decreases the merit function";
    if (g->viol <= o->constraint_tol) set_converged(g, "feasible; no step decreases the merit function further");
    return 0;
  }
  memcpy(g->nu, g->nu_try, g->L.n_con * sizeof *g->nu);
  g->prev_cost = g->cost;
  /* Converged at the new point without another solve: feasible, and the
   * step just taken (or the cost change it made) was small. */
  sum->final_step_norm = ls.s * step;
  msg = converged(o, undamped, ls.max_violation, ls.s * step, ls.s * rstep, fabs(g->cost - ls.cost), ls.cost);
  if (msg) {
    set_converged(g, msg);
    return 0;
  }
  if (function_tol_met(g, undamped, ls.s, ls.cost, ls.max_violation)) return 0;
  g->cost = ls.cost;
  g->viol = ls.max_violation;
  return 1;
}

/* The factorisation at the initial point (no multipliers: no curvature). */
static int gn_start(gn_t *g, mocap_error *err) {
  int st = mocap__policy_factor(&g->pol, g->be, g->nu, NULL, &g->cost, &g->viol);
  g->sum->factorisations++;
  if (st == MOCAP_SINGULAR) return mocap_error_set(err, st, NULL, 0, "gn: the KKT system is singular at the initial point");
  if (st) return eval_failed(g, st, err);
  g->have_factor = 1;
  return MOCAP_OK;
}

/* The covariances a solve was asked for (mocap_gn_options.marginals), after
 * a solve that ended with st: from its last factorisation, at that
 * factorisation's point (the blocks are put back to it for the pass, and
 * to the final values after); when none is kept (its factors were chunked,
 * or a second-order correction's factorisation failed last), by a
 * factorisation of their own at the final point (mocap_gn_marginals). */
static void gn_marginals(gn_t *g, int st) {
  mocap_gn_marginals_request *rq = g->opt.marginals;
  const double t0 = now_s(), c0 = cpu_s();
  memset(&rq->error, 0, sizeof rq->error);
  mocap__kkt_riccati *k = mocap__riccati_of(g->be);
  if (st != MOCAP_OK && st != MOCAP_NOT_CONVERGED) {
    rq->status = mocap_error_set(&rq->error, st, NULL, 0, "gn: marginals: the solve failed (%s)",
                                 mocap_status_string(st));
  } else if (k && mocap__riccati_factors_kept(k)) {
    if (g->moved) {
      mocap__gn_values(&g->w, g->final_x, 0);
      mocap__gn_values(&g->w, g->w.save, 1);
    }
    rq->status = mocap__gn_marginals_of(g->be, g->p, rq->n_groups, rq->group_start, rq->blocks, rq->cov, &rq->error);
    if (g->moved) mocap__gn_values(&g->w, g->final_x, 1);
  } else if (k) {
    mocap_gn_options o = g->opt;
    o.marginals = NULL, o.callback = NULL;
    rq->status = mocap_gn_marginals(g->p, &o, rq->n_groups, rq->group_start, rq->blocks, rq->cov, &rq->error);
  } else {
    rq->status = mocap__gn_marginals_of(g->be, g->p, rq->n_groups, rq->group_start, rq->blocks, rq->cov, &rq->error);
  }
  rq->time_s = now_s() - t0;
  rq->cpu_s = cpu_s() - c0;
}

int mocap_gn_solve(mocap_problem *p, const mocap_gn_options *opt_in, mocap_gn_summary *sum, mocap_error *err) {
  mocap_gn_summary local;
  if (!sum) sum = &local;
  memset(sum, 0, sizeof *sum);
  sum->status = MOCAP_E_INVALID;
  sum->estimated_remaining_decrease = INFINITY;
  sum->message = "invalid arguments";
  if (opt_in && opt_in->marginals) {
    opt_in->marginals->status = MOCAP_E_INVALID;
    mocap_error_set(&opt_in->marginals->error, MOCAP_E_INVALID, NULL, 0, "gn: marginals: the solve did not run");
  }
  if (!p) return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "gn: no problem");
  gn_t g;
  memset(&g, 0, sizeof g);
  g.p = p;
  g.opt = opt_in ? *opt_in : mocap_gn_options_default();
  g.sum = sum;
  g.prev_cost = NAN;
  g.prev_dec = NAN;
  int st = mocap_gn_options_validate(&g.opt, err);
  if (st) return sum->status = st;
  g.t0 = now_s();
  st = gn_setup(&g, err);
  if (st == MOCAP_OK) st = gn_start(&g, err);
  if (st == MOCAP_OK) {
    sum->initial_cost = g.cost;
    sum->time_setup_s = now_s() - g.t0;
    sum->status = MOCAP_NOT_CONVERGED;
    sum->message = "iteration limit reached";
    for (int it = 0; it < g.opt.max_iterations && gn_iteration(&g, it, err); ++it) continue;
    st = g.st;
  }
  if (st == MOCAP_OK) {
    sum->final_damping = g.pol.mu;
    mocap_problem_evaluate(p, &sum->final_cost, &sum->max_violation);
    mocap__backend_stats bs;
    mocap__backend_stats_of(g.be, &bs);
    sum->time_evaluate_s = bs.assemble_s;
    sum->time_linear_s = bs.linear_s;
    sum->time_line_search_s = g.w.time_eval_s;
    st = sum->status;
  } else if (st != MOCAP_E_NOMEM) {
    /* Failures too report the cost and violation of the point they leave. */
    mocap_problem_evaluate(p, &sum->final_cost, &sum->max_violation);
  }
  sum->wall_time_s = now_s() - g.t0;
  if (st != MOCAP_OK && st != MOCAP_NOT_CONVERGED) sum->status = st;
  if (g.opt.marginals) gn_marginals(&g, st);
  mocap__backend_destroy(&g.be);
  mocap__policy_free(&g.pol);
  mocap__gn_ws_free(&g.w);
  mocap__layout_free(&g.L);
  mocap__free(g.dx);
  mocap__free(g.nu);
  mocap__free(g.nu_new);
  mocap__free(g.nu_try);
  mocap__free(g.final_x);
  return sum->status;
}
