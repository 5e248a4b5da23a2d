/* constrained.c: mocap_ceres_solve, the penalty and augmented-Lagrangian
 * loops in C on top of the Ceres bridge (bridge.cc). Ceres has no equality
 * constraints, so each constraint c_j(x) = 0 becomes the residual
 * sqrt(w) (c_j + s_j), with w and the shift s set here between Ceres solves:
 *   PENALTY  w = penalty_weight, s = 0, one solve;
 *   AL       w = rho_k, s = lambda_k / rho_k, whose Ceres cost
 *            1/2 rho |c + lambda/rho|^2 = lambda^T c + rho/2 |c|^2 + const
 *            has the minimiser of the augmented Lagrangian; then
 *            lambda <- lambda + rho c, and rho <- growth * rho when max |c| did
 *            not fall by al_violation_decrease (Nocedal & Wright, Numerical
 *            Optimization, framework 17.3, with a simpler rho schedule).
 * Every solve starts from where the previous one stopped (the blocks are
 * updated in place), so later outer iterations are short. */
#define _POSIX_C_SOURCE 200809L /* clock_gettime */
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "core/util.h"
#include "mocap/ceres_bridge.h"
#include "mocap/problem.h"

/* The bridge's internal interface (defined in bridge.cc). */
typedef struct mocap__ceres_ctx mocap__ceres_ctx;
int mocap__ceres_create(mocap_problem *p, const mocap_ceres_options *opt, mocap__ceres_ctx **out,
                        mocap_error *err);
void mocap__ceres_destroy(mocap__ceres_ctx **ctx);
double *mocap__ceres_shift(mocap__ceres_ctx *ctx);
void mocap__ceres_set_weight(mocap__ceres_ctx *ctx, double weight);
int mocap__ceres_run(mocap__ceres_ctx *ctx, int outer, mocap_ceres_summary *acc, int *user_stopped,
                     mocap_error *err);

static double now_s(void) {
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* All constraint rows at the current values into c (constraint-term order);
 * returns max |c|, or -1 if a callback failed or a value is not finite. */
static double eval_constraints(const mocap_problem *p, double *c) {
  const int nc = mocap_problem_num_constraint_blocks(p);
  double viol = 0;
  size_t row = 0;
  for (int k = 0; k < nc; ++k) {
    mocap_term_info ti;
    double *params[MOCAP_PROBLEM_MAX_TERM_BLOCKS];
    if (mocap_problem_constraint_info(p, k, &ti) != MOCAP_OK) return -1;
    for (int i = 0; i < ti.n_blocks; ++i) {
      mocap_block_info bi;
      if (mocap_problem_block_info(p, ti.blocks[i], &bi) != MOCAP_OK) return -1;
      params[i] = bi.values;
    }
    if (!ti.fn(ti.user, params, c + row, NULL)) return -1;
    for (int r = 0; r < ti.n_residuals; ++r) {
      if (!isfinite(c[row + (size_t)r])) return -1;
      if (fabs(c[row + (size_t)r]) > viol) viol = fabs(c[row + (size_t)r]);
    }
    row += (size_t)ti.n_residuals;
  }
  return viol;
}

int mocap_ceres_solve(mocap_problem *p, const mocap_ceres_options *opt_in, mocap_ceres_summary *summary,
                      mocap_error *err) {
  mocap_ceres_summary local;
  mocap_ceres_summary *s = summary ? summary : &local;
  memset(s, 0, sizeof *s);
  const double t0 = now_s();
  if (!p) return s->status = mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "ceres: problem is NULL");
  mocap_ceres_options opt = opt_in ? *opt_in : mocap_ceres_options_default();
  int st = mocap_ceres_options_validate(&opt, err);
  if (st != MOCAP_OK) return s->status = st;
  s->n_variables = mocap_problem_num_variables(p);
  s->n_residuals = mocap_problem_num_residuals(p);
  s->n_constraints = mocap_problem_num_constraints(p);

  st = mocap_problem_evaluate(p, &s->initial_cost, &s->max_violation);
  if (st != MOCAP_OK)
    return s->status = mocap_error_set(err, st, NULL, 0, "ceres: the initial point %s",
                                       st == MOCAP_NAN ? "has a non-finite cost or constraint" : "cannot be evaluated");
  const size_t m = s->n_constraints;
  double *c = m ? mocap__calloc(m, sizeof *c) : NULL, *lambda = m ? mocap__calloc(m, sizeof *lambda) : NULL;
  mocap__ceres_ctx *ctx = NULL;
  if (m && (!c || !lambda)) {
    st = mocap_error_set(err, MOCAP_E_NOMEM, NULL, 0, "ceres: out of memory (%zu constraint rows)", m);
    goto done;
  }
  if ((st = mocap__ceres_create(p, &opt, &ctx, err)) != MOCAP_OK) goto done;

  int stopped = 0, inner = MOCAP_OK;
  if (m == 0 || opt.constraints == MOCAP_CERES_PENALTY) {
    double w = m ? opt.penalty_weight : 0.0;
    mocap__ceres_set_weight(ctx, w);
    inner = mocap__ceres_run(ctx, 0, s, &stopped, err);
    s->outer_iterations = 1;
    s->final_penalty = w;
    if (inner < 0) {
      st = inner;
      goto done;
    }
    double viol = m ? eval_constraints(p, c) : 0.0;
    if (viol < 0) {
      st = mocap_error_set(err, MOCAP_NAN, NULL, 0, "ceres: a constraint is not finite at the solution");
      goto done;
    }
    s->max_violation = viol;
    /* The penalty's answer is only approximately feasible by design: it
     * converged when Ceres did, and its violation is reported, not tested. */
    st = inner;
  } else {
    double rho = opt.al_initial_penalty, prev = s->max_violation;
    double *shift = mocap__ceres_shift(ctx);
    st = MOCAP_NOT_CONVERGED;
    for (int k = 0; k < opt.al_max_outer; ++k) {
      for (size_t j = 0; j < m; ++j) shift[j] = lambda[j] / rho;
      mocap__ceres_set_weight(ctx, rho);
      inner = mocap__ceres_run(ctx, k, s, &stopped, err);
      s->outer_iterations = k + 1;
      s->final_penalty = rho;
      if (inner < 0) {
        st = inner;
        goto done;
      }
      double viol = eval_constraints(p, c);
      if (viol < 0) {
        st = mocap_error_set(err, MOCAP_NAN, NULL, 0, "ceres: a constraint is not finite after outer iteration %d", k);
        goto done;
      }
      s->max_violation = viol;
      if (viol <= opt.constraint_tol) {
        st = inner; /* feasible; converged if the last Ceres solve was */
        break;
      }
      if (stopped) break;
      for (size_t j = 0; j < m; ++j) lambda[j] += rho * c[j];
      if (viol > prev / opt.al_violation_decrease) rho = fmin(rho * opt.al_penalty_growth, opt.al_max_penalty);
      prev = viol;
    }
  }
  {
    double f = 0;
    int est = mocap_problem_evaluate(p, &f, NULL);
    if (est != MOCAP_OK) {
      st = mocap_error_set(err, est, NULL, 0, "ceres: the final point cannot be evaluated");
      goto done;
    }
    s->final_cost = f;
  }
done:
  mocap__ceres_destroy(&ctx);
  mocap__free(c);
  mocap__free(lambda);
  s->wall_time_s = now_s() - t0;
  s->status = st;
  s->converged = st == MOCAP_OK;
  return st;
}
