/* gn.c: the infeasible-start Gauss-Newton iteration (gn.h). The linear
 * algebra is a back end: riccati.c (structured) or kkt_cholmod.c (general);
 * this file owns the iteration, the line search on the primal-dual residual,
 * the manifold update and the stopping tests. All memory is allocated before
 * the first iteration. */
#define _POSIX_C_SOURCE 200809L
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "mocap/gn.h"
#include "mocap/quat.h"
#include "solvers/gn/layout.h"
#include "solvers/gn/riccati.h"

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
  o.linear_solver = MOCAP_GN_AUTO;
  return o;
}

int mocap_gn_options_validate(const mocap_gn_options *o, mocap_error *err) {
  if (!o) return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "gn options: NULL");
  if (o->max_iterations < 1) return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "gn options: max_iterations must be >= 1 (got %d)", o->max_iterations);
  if (!(o->constraint_tol > 0) || !isfinite(o->constraint_tol))
    return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "gn options: constraint_tol must be > 0 (got %g)", o->constraint_tol);
  if (!(o->step_tol > 0) || !isfinite(o->step_tol))
    return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "gn options: step_tol must be > 0 (got %g)", o->step_tol);
  if (!(o->rel_cost_tol >= 0)) return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "gn options: rel_cost_tol must be >= 0 (got %g)", o->rel_cost_tol);
  if (!(o->function_tol >= 0) || !isfinite(o->function_tol))
    return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "gn options: function_tol must be >= 0 (got %g)", o->function_tol);
  if (!(o->rotation_step_tol >= 0)) return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "gn options: rotation_step_tol must be >= 0 (got %g)", o->rotation_step_tol);
  if (!(o->damping >= 0) || !isfinite(o->damping))
    return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "gn options: damping must be >= 0 (got %g)", o->damping);
  if (!(o->armijo > 0 && o->armijo < 0.5)) return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "gn options: armijo must be in (0, 0.5) (got %g)", o->armijo);
  if (!(o->backtrack > 0 && o->backtrack < 1)) return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "gn options: backtrack must be in (0, 1) (got %g)", o->backtrack);
  if (o->max_backtracks < 0) return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "gn options: max_backtracks must be >= 0");
  if (o->linear_solver < MOCAP_GN_AUTO || o->linear_solver > MOCAP_GN_CHOLMOD)
    return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "gn options: unknown linear solver %d", (int)o->linear_solver);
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

typedef struct {
  const mocap_problem *p;
  const mocap__layout *L;
  double *grad;      /* n_var */
  double *scratch;   /* term evaluation */
  double *save;      /* ambient values of all blocks at the start of a step */
  size_t *save_off;  /* per block offset into save */
  double fact_mu;    /* damping of the last successful factorisation */
  int fact_curv;     /* ... whether it had the constraint curvature */
  int fact_stages;   /* ... and its stages with a damping of their own */
} ws_t;

/* |r_pd(x, nu)| = |(J^T r + A^T nu, c)| at the current values. */
static int pd_norm(ws_t *w, const double *nu, double *out, double *cost_out, double *viol_out) {
  const mocap_problem *p = w->p;
  memset(w->grad, 0, w->L->n_var * sizeof *w->grad);
  double r[MOCAP_PROBLEM_MAX_RESIDUALS], *J[MOCAP_PROBLEM_MAX_TERM_BLOCKS], csq = 0.0, cost = 0.0, viol = 0.0;
  int cols[MOCAP_PROBLEM_MAX_TERM_BLOCKS];
  for (size_t n = 0; n < p->n_res + p->n_con; ++n) {
    int is_con = n >= p->n_res;
    const mocap__term *t = is_con ? &p->con[n - p->n_res] : &p->res[n];
    const int *bl = mocap__term_blocks(p, t);
    if (!mocap__term_eval_free(p, t, r, J, cols, w->scratch, NULL, NULL)) return MOCAP_E_INVALID;
    const double *wt = r;
    if (is_con) {
      wt = nu + w->L->con_off[n - p->n_res];
      for (int a = 0; a < t->n_res; ++a) {
        csq += r[a] * r[a];
        if (!(fabs(r[a]) <= viol)) viol = fabs(r[a]);
      }
    } else {
      cost += 0.5 * mocap__loss_apply(&t->loss, r, t->n_res, J, cols, t->n_blocks);
    }
    for (int i = 0; i < t->n_blocks; ++i) {
      if (!J[i]) continue;
      double *g = w->grad + w->L->var_off[bl[i]];
      for (int b = 0; b < cols[i]; ++b) {
        double s = 0.0;
        for (int a = 0; a < t->n_res; ++a) s += J[i][a * cols[i] + b] * wt[a];
        g[b] += s;
      }
    }
  }
  double gsq = 0.0;
  for (size_t i = 0; i < w->L->n_var; ++i) gsq += w->grad[i] * w->grad[i];
  *out = sqrt(gsq + csq);
  if (cost_out) *cost_out = cost;
  if (viol_out) *viol_out = viol;
  return isfinite(*out) && isfinite(cost) ? MOCAP_OK : MOCAP_NAN;
}

static void save_values(ws_t *w) {
  const mocap_problem *p = w->p;
  for (size_t i = 0; i < p->n_blocks; ++i)
    memcpy(w->save + w->save_off[i], p->blocks[i].values, (size_t)p->blocks[i].size * sizeof(double));
}

/* x = x_saved [+] s dx on every free block. */
static void retract(ws_t *w, const double *dx, double s) {
  const mocap_problem *p = w->p;
  for (size_t i = 0; i < p->n_blocks; ++i) {
    const mocap__block *b = &p->blocks[i];
    const double *x0 = w->save + w->save_off[i];
    if (b->constant) continue;
    const double *d = dx + w->L->var_off[i];
    if (b->type == MOCAP_BLOCK_QUATERNION) {
      double sd[3] = {s * d[0], s * d[1], s * d[2]};
      mocap_quat_plus(x0, sd, b->values);
      mocap_quat_normalize(b->values);
    } else {
      for (int k = 0; k < b->size; ++k) b->values[k] = x0[k] + s * d[k];
    }
  }
}

/* The largest component of a step, and the largest rotation of a free
 * quaternion block (INFINITY without one: the rotation test never applies). */
static void step_norms_of(const mocap_problem *p, const mocap__layout *L, const double *dx, double *step, double *rstep) {
  *step = 0.0;
  *rstep = INFINITY;
  int any_quat = 0;
  for (size_t i = 0; i < L->n_var; ++i)
    if (fabs(dx[i]) > *step) *step = fabs(dx[i]);
  for (size_t b = 0; b < p->n_blocks; ++b)
    if (L->var_off[b] >= 0 && p->blocks[b].type == MOCAP_BLOCK_QUATERNION) {
      const double *d = dx + L->var_off[b];
      double a = sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
      if (!any_quat || a > *rstep) *rstep = a;
      any_quat = 1;
    }
}

/* ---- the second-order correction (docs/accuracy.md) -------------------------
 * When the full step x1 = x0 [+] dx is refused, the residuals' second-order
 * remainder along it, e = r(x1) - r(x0) - J dx (and likewise for the
 * constraints), is computed term by term, and the KKT system at x0 (same
 * matrix) is solved with e in place of r: the correction a satisfies
 *   (J^T J + mu I) a + A^T nu_a = -J^T e,   A a = -e_c,
 * and the corrected step dx + a is tried (Nocedal & Wright, Numerical
 * Optimization, 2nd ed., section 18.3: the second-order correction against
 * the Maratos effect; for least squares, the geodesic acceleration of
 * Transtrum & Sethna 2012 with h = 1). To reuse the back ends unchanged, every
 * term's callback is temporarily wrapped so that it returns its stored e
 * with its own Jacobian at x0. */
typedef struct {
  mocap_cost_fn fn;
  void *user;
  const double *e;
  int n;
} soc_wrap_t;

static int soc_cost(void *user, double **params, double *residuals, double **jacobians) {
  const soc_wrap_t *w = user;
  if (!w->fn(w->user, params, residuals, jacobians)) return 0;
  memcpy(residuals, w->e, (size_t)w->n * sizeof *residuals);
  return 1;
}

/* Per term (residuals, then constraints), at the current values: mode 0
 * stores r into e; mode 1 replaces e by e - r - J dx. */
static int soc_remainder(ws_t *w, const double *dx, double *e, int mode) {
  const mocap_problem *p = w->p;
  double r[MOCAP_PROBLEM_MAX_RESIDUALS], *J[MOCAP_PROBLEM_MAX_TERM_BLOCKS];
  int cols[MOCAP_PROBLEM_MAX_TERM_BLOCKS];
  size_t row = 0;
  for (size_t n = 0; n < p->n_res + p->n_con; ++n) {
    const mocap__term *t = n < p->n_res ? &p->res[n] : &p->con[n - p->n_res];
    const int *bl = mocap__term_blocks(p, t);
    if (!mocap__term_eval_free(p, t, r, J, cols, w->scratch, NULL, NULL)) return MOCAP_E_INVALID;
    double *en = e + row;
    if (mode == 0) {
      memcpy(en, r, (size_t)t->n_res * sizeof *en);
    } else {
      for (int a = 0; a < t->n_res; ++a) {
        double v = en[a] - r[a];
        for (int i = 0; i < t->n_blocks; ++i) {
          if (!J[i]) continue;
          const double *d = dx + w->L->var_off[bl[i]];
          for (int b = 0; b < cols[i]; ++b) v -= J[i][a * cols[i] + b] * d[b];
        }
        if (!isfinite(v)) return MOCAP_NAN;
        en[a] = v;
      }
    }
    row += (size_t)t->n_res;
  }
  return MOCAP_OK;
}

static void soc_swap(mocap_problem *p, soc_wrap_t *wr, const double *e, int on) {
  size_t row = 0;
  for (size_t n = 0; n < p->n_res + p->n_con; ++n) {
    mocap__term *t = n < p->n_res ? &p->res[n] : &p->con[n - p->n_res];
    if (on) {
      wr[n].fn = t->fn;
      wr[n].user = t->user;
      wr[n].e = e + row;
      wr[n].n = t->n_res;
      t->fn = soc_cost;
      t->user = &wr[n];
    } else {
      t->fn = wr[n].fn;
      t->user = wr[n].user;
    }
    row += (size_t)t->n_res;
  }
}

/* A Riccati factorisation at the current values (nu: the multipliers of the
 * constraint curvature, NULL: none) that, when a pivot fails even after the
 * back end damped the failing stage alone (the problem is numerically
 * singular in a weakly determined direction, such as the position drift of
 * a long inertial-only recording), raises the Levenberg damping of every
 * stage a hundredfold and tries again, up to MOCAP_GN_MAX_DAMPING. Records
 * the damping, curvature and stage damping of the factorisation in w. */
static int factor_damped(ws_t *w, mocap__kkt_riccati *ric, const double *nu, double *mu, double *cost, double *viol) {
  mocap__kkt_riccati_set_multipliers(ric, nu);
  int st = mocap__kkt_riccati_factor(ric, *mu, cost, viol);
  while (st == MOCAP_SINGULAR && *mu < MOCAP_GN_MAX_DAMPING) {
    *mu = fmin(MOCAP_GN_MAX_DAMPING, fmax(100.0 * *mu, 1e-12));
    st = mocap__kkt_riccati_factor(ric, *mu, cost, viol);
  }
  if (st == MOCAP_OK) {
    w->fact_mu = *mu;
    w->fact_curv = mocap__kkt_riccati_curvature_terms(ric) > 0;
    mocap__kkt_riccati_stage_damping(ric, &w->fact_stages, NULL);
  }
  return st;
}

int mocap_gn_solve(mocap_problem *p, const mocap_gn_options *opt_in, mocap_gn_summary *sum, mocap_error *err) {
  mocap_gn_options opt = opt_in ? *opt_in : mocap_gn_options_default();
  mocap_gn_summary local;
  if (!sum) sum = &local;
  memset(sum, 0, sizeof *sum);
  sum->status = MOCAP_E_INVALID;
  sum->estimated_remaining_decrease = INFINITY;
  sum->message = "invalid arguments";
  if (!p) return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "gn: no problem");
  int st = mocap_gn_options_validate(&opt, err);
  if (st) return sum->status = st;
  double t0 = now_s();
  mocap__layout L = {0};
  mocap__kkt_riccati *ric = NULL;
  mocap__kkt_cholmod *chol = NULL;
  ws_t w = {p, &L, NULL, NULL, NULL, NULL, 0.0, 0, 0};
  double *dx = NULL, *nu = NULL, *nu_new = NULL, *nu_try = NULL, *soc_e = NULL, *soc_dx = NULL, *soc_nu = NULL;
  soc_wrap_t *soc_w = NULL;
  if ((st = mocap__layout_init(&L, p))) goto out_nomem;
  sum->n_variables = L.n_var;
  sum->n_residuals = p->rows_res;
  sum->n_constraints = L.n_con;
  if (opt.linear_solver != MOCAP_GN_CHOLMOD) {
    st = mocap__kkt_riccati_create(p, &L, &ric);
    if (st == MOCAP_E_UNSUPPORTED && opt.linear_solver == MOCAP_GN_AUTO) {
      st = MOCAP_OK;
    } else if (st) {
      mocap_error_set(err, st, NULL, 0, "gn: %s",
                      st == MOCAP_E_UNSUPPORTED ? "the problem has no stage structure for the Riccati solver"
                                                : mocap_status_string(st));
      goto out;
    }
  }
  if (!ric) {
    if ((st = mocap__kkt_cholmod_create(p, &L, &chol))) {
      mocap_error_set(err, st, NULL, 0, "gn: cholmod: %s", mocap_status_string(st));
      goto out;
    }
  }
  sum->linear_solver = ric ? MOCAP_GN_RICCATI : MOCAP_GN_CHOLMOD;
  size_t max_term = 0, n_amb = 0;
  for (size_t n = 0; n < p->n_res + p->n_con; ++n) {
    const mocap__term *t = n < p->n_res ? &p->res[n] : &p->con[n - p->n_res];
    size_t need = (size_t)t->n_res * (size_t)(t->n_blocks * 4 + MOCAP_PROBLEM_MAX_BLOCK_SIZE + 1);
    for (int i = 0; i < t->n_blocks; ++i) need += (size_t)t->n_res * (size_t)p->blocks[mocap__term_blocks(p, t)[i]].size;
    if (need > max_term) max_term = need;
  }
  w.save_off = malloc((p->n_blocks + 1) * sizeof *w.save_off);
  for (size_t i = 0; w.save_off && i < p->n_blocks; ++i) {
    w.save_off[i] = n_amb;
    n_amb += (size_t)p->blocks[i].size;
  }
  w.save = malloc((n_amb + 1) * sizeof *w.save);
  w.grad = malloc((L.n_var + 1) * sizeof *w.grad);
  w.scratch = malloc((max_term + 1) * sizeof *w.scratch);
  dx = calloc(L.n_var + 1, sizeof *dx);
  nu = calloc(L.n_con + 1, sizeof *nu);
  nu_new = calloc(L.n_con + 1, sizeof *nu_new);
  nu_try = calloc(L.n_con + 1, sizeof *nu_try);
  if (!w.save_off || !w.save || !w.grad || !w.scratch || !dx || !nu || !nu_new || !nu_try) goto out_nomem;
  /* The second-order correction needs plain least-squares terms (a robust
   * loss rescales by the residual, which the wrapped callbacks replace). */
  int use_soc = opt.second_order_correction;
  for (size_t n = 0; use_soc && n < p->n_res; ++n)
    if (p->res[n].loss.type != MOCAP_LOSS_NONE) use_soc = 0;
  if (use_soc) {
    soc_e = malloc((p->rows_res + L.n_con + 1) * sizeof *soc_e);
    soc_dx = malloc((L.n_var + 1) * sizeof *soc_dx);
    soc_nu = malloc((L.n_con + 1) * sizeof *soc_nu);
    soc_w = malloc((p->n_res + p->n_con + 1) * sizeof *soc_w);
    if (!soc_e || !soc_dx || !soc_nu || !soc_w) goto out_nomem;
  }
  sum->workspace_bytes = (n_amb + 2 * L.n_var + max_term + 3 * L.n_con) * sizeof(double) +
                         (use_soc ? (p->rows_res + 2 * L.n_con + L.n_var) * sizeof(double) +
                                        (p->n_res + p->n_con) * sizeof(soc_wrap_t)
                                  : 0) +
                         (ric ? mocap__kkt_riccati_bytes(ric) : 0);

  double pd = 0.0, cost = 0.0, viol = 0.0, prev_cost = NAN, prev_step = 0.0, prev_dec = NAN, mu = opt.damping;
  double te = 0.0, tl = 0.0;
  /* With the Riccati back end the factorisation of the next iteration is made
   * at the line search's first trial point, whose primal-dual residual comes
   * from the same assembly: when the full step is accepted (nearly always),
   * no evaluation is spent on the line search. */
  int have_factor = 0;
  const int curv = opt.constraint_curvature;
  /* The constraint curvature is added once the multipliers have settled:
   * those of the first steps from the infeasible start are far from the
   * solution's (their largest change is as large as they are) and their
   * curvature misleads more than it helps (docs/solver.md). */
  int curv_on = 0;
  int soc_expected = 0; /* the last step was accepted with its second-order correction */
  if (ric) {
    st = factor_damped(&w, ric, NULL, &mu, &cost, &viol); /* nu = 0: no curvature yet */
    sum->factorisations++;
    if (st == MOCAP_OK) st = mocap__kkt_riccati_pd_norm(ric, nu, &pd);
    if (st == MOCAP_SINGULAR) {
      mocap_error_set(err, st, NULL, 0, "gn: the KKT system is singular at the initial point");
      goto out;
    }
    if (st) goto out_eval;
    have_factor = 1;
  } else if ((st = pd_norm(&w, nu, &pd, &cost, &viol))) {
    goto out_eval;
  }
  sum->initial_cost = cost;
  sum->time_setup_s = now_s() - t0;
  sum->status = MOCAP_NOT_CONVERGED;
  sum->message = "iteration limit reached";
  for (int it = 0; it < opt.max_iterations; ++it) {
    double ta = now_s();
    if (ric) {
      if (!have_factor) {
        st = factor_damped(&w, ric, curv_on ? nu : NULL, &mu, &cost, &viol);
        sum->factorisations++;
      }
      if (st == MOCAP_OK) st = mocap__kkt_riccati_step(ric, dx, nu_new);
      have_factor = 0;
    } else {
      mocap__kkt_cholmod_set_multipliers(chol, curv_on ? nu : NULL);
      st = mocap__kkt_cholmod_solve(chol, mu, dx, nu_new, &cost, &viol);
      sum->factorisations++;
      w.fact_mu = mu;
      w.fact_curv = mocap__kkt_cholmod_curvature_terms(chol) > 0;
    }
    tl += now_s() - ta;
    const double step_mu = w.fact_mu;
    const int step_curv = w.fact_curv, step_stages = w.fact_stages;
    if (st) {
      if (st == MOCAP_SINGULAR) mocap_error_set(err, st, NULL, 0, "gn: the KKT system is singular at iteration %d", it);
      else goto out_eval;
      goto out;
    }
    double step, rstep;
    step_norms_of(p, &L, dx, &step, &rstep);
    if (curv) {
      double dn = 0.0, nm = 0.0;
      for (size_t i = 0; i < L.n_con; ++i) {
        dn = fmax(dn, fabs(nu_new[i] - nu[i]));
        nm = fmax(nm, fabs(nu_new[i]));
      }
      curv_on = nm > 0.0 && dn <= MOCAP_GN_CURVATURE_SETTLED * nm;
    }
    sum->iterations = it;
    sum->final_step_norm = step;
    if (viol <= opt.constraint_tol &&
        (step <= opt.step_tol || fabs(prev_cost - cost) <= opt.rel_cost_tol * cost || rstep <= opt.rotation_step_tol)) {
      sum->converged = 1;
      sum->status = MOCAP_OK;
      sum->message = step <= opt.step_tol ? "step and constraint violation below tolerance"
                     : rstep <= opt.rotation_step_tol ? "rotation step and constraint violation below tolerance"
                                                      : "cost change and constraint violation below tolerance";
      break;
    }
    /* Backtracking on |r_pd| (Boyd & Vandenberghe, algorithm 10.2). The
     * first trial point is factorised for the next iteration, unless the
     * convergence looks about to end there (the step fell so fast that, at
     * the same rate, the next would be below step_tol): then a plain
     * evaluation of r_pd is cheaper than a factorisation nobody would use.
     * Likewise when the last step needed its second-order correction: along
     * a curved valley (the weakly determined heading of a long recording)
     * the full steps are refused one after another, and the correction
     * factorises at the start point and at the corrected point anyway, so
     * a factorisation of the full step's point would be thrown away. */
    double s = 1.0, pd_new = pd, cost_new = cost, viol_new = viol;
    int accepted = 0;
    int last_likely = prev_step > 0 && step * step <= opt.step_tol * prev_step;
    const int corrections_before = sum->second_order_corrections;
    prev_step = step;
    save_values(&w);
    for (int bt = 0; bt <= opt.max_backtracks; ++bt) {
      retract(&w, dx, s);
      for (size_t i = 0; i < L.n_con; ++i) nu_try[i] = nu[i] + s * (nu_new[i] - nu[i]);
      if (ric && bt == 0 && !last_likely && !(soc_expected && use_soc)) {
        /* A damping raised for one singular factorisation is lowered again
         * (x0.01 per iteration, down to opt.damping): left at its raised
         * value it outweighs the curvature of the weakly determined
         * position and velocity drift of a long recording (~1e-7 per unit
         * step over 5 minutes), and each step then covers only a fraction
         * of the way along it (docs/accuracy.md). factor_damped raises it
         * again if the factorisation is still singular. */
        mu = fmax(opt.damping, mu * MOCAP_GN_DAMPING_DECREASE);
        st = factor_damped(&w, ric, curv_on ? nu_try : NULL, &mu, &cost_new, &viol_new);
        sum->factorisations++;
        if (st == MOCAP_OK) st = mocap__kkt_riccati_pd_norm(ric, nu_try, &pd_new);
        have_factor = st == MOCAP_OK;
      } else {
        ta = now_s();
        st = pd_norm(&w, nu_try, &pd_new, &cost_new, &viol_new);
        te += now_s() - ta;
        have_factor = 0;
      }
      if (st == MOCAP_OK && pd_new <= (1.0 - opt.armijo * s) * pd) {
        accepted = 1;
        break;
      }
      have_factor = 0;
      if (bt == 0 && use_soc && st == MOCAP_OK) {
        /* The full step was refused: try it with its second-order correction. */
        int sc = soc_remainder(&w, dx, soc_e, 0); /* r(x1), c(x1) */
        retract(&w, dx, 0.0);
        if (sc == MOCAP_OK) sc = soc_remainder(&w, dx, soc_e, 1); /* e = r(x1) - r(x0) - J dx */
        if (sc == MOCAP_OK) {
          double c_unused, v_unused;
          soc_swap(p, soc_w, soc_e, 1);
          if (ric) {
            sc = factor_damped(&w, ric, curv_on ? nu : NULL, &mu, &c_unused, &v_unused);
            if (sc == MOCAP_OK) sc = mocap__kkt_riccati_step(ric, soc_dx, soc_nu);
          } else {
            mocap__kkt_cholmod_set_multipliers(chol, curv_on ? nu : NULL);
            sc = mocap__kkt_cholmod_solve(chol, mu, soc_dx, soc_nu, &c_unused, &v_unused);
          }
          soc_swap(p, soc_w, soc_e, 0);
          sum->factorisations++;
        }
        if (sc == MOCAP_OK) {
          for (size_t i = 0; i < L.n_var; ++i) soc_dx[i] += dx[i];
          retract(&w, soc_dx, 1.0);
          for (size_t i = 0; i < L.n_con; ++i) nu_try[i] = nu_new[i] + soc_nu[i];
          if (ric) {
            sc = factor_damped(&w, ric, curv_on ? nu_try : NULL, &mu, &cost_new, &viol_new);
            sum->factorisations++;
            if (sc == MOCAP_OK) sc = mocap__kkt_riccati_pd_norm(ric, nu_try, &pd_new);
          } else {
            ta = now_s();
            sc = pd_norm(&w, nu_try, &pd_new, &cost_new, &viol_new);
            te += now_s() - ta;
          }
          if (sc == MOCAP_OK && pd_new <= (1.0 - opt.armijo) * pd) {
            have_factor = ric != NULL;
            memcpy(dx, soc_dx, L.n_var * sizeof *dx); /* the step taken, for the tests below */
            step_norms_of(p, &L, dx, &step, &rstep);
            sum->second_order_corrections++;
            accepted = 1;
            break;
          }
        }
        have_factor = 0;
      }
      s *= opt.backtrack;
    }
    if (!accepted) {
      retract(&w, dx, 0.0); /* back to the start of the step */
      sum->message = "line search failed to reduce the primal-dual residual";
      if (viol <= opt.constraint_tol) {
        sum->converged = 1;
        sum->status = MOCAP_OK;
        sum->message = "feasible; no further decrease of the primal-dual residual";
      }
      break;
    }
    memcpy(nu, nu_try, L.n_con * sizeof *nu);
    soc_expected = sum->second_order_corrections > corrections_before;
    if (s < 1.0) curv_on = 0; /* a refused full step: plain Gauss-Newton until the multipliers settle again */
    pd = pd_new;
    prev_cost = cost;
    sum->iterations = it + 1;
    if (opt.callback) {
      mocap_gn_iteration log = {it, cost, viol, pd, step, s, now_s() - t0, step_mu, sum->factorisations, step_curv, step_stages};
      if (opt.callback(opt.callback_user, &log)) {
        sum->message = "stopped by the callback";
        break;
      }
    }
    /* Converged at the new point without another solve: feasible, and the
     * step just taken (or the cost change it made) was small. */
    sum->final_step_norm = s * step;
    if (viol_new <= opt.constraint_tol && (s * step <= opt.step_tol || fabs(cost - cost_new) <= opt.rel_cost_tol * cost_new ||
                                           s * rstep <= opt.rotation_step_tol)) {
      sum->converged = 1;
      sum->status = MOCAP_OK;
      sum->message = s * step <= opt.step_tol ? "step and constraint violation below tolerance"
                     : s * rstep <= opt.rotation_step_tol ? "rotation step and constraint violation below tolerance"
                                                          : "cost change and constraint violation below tolerance";
      break;
    }
    /* The function tolerance (docs/accuracy.md): a full step (s = 1, possibly
     * corrected) whose cost decrease, and the decrease still to come
     * estimated from the observed linear rate rho = dec_k / dec_{k-1} as
     * dec_k rho / (1 - rho), are both below function_tol relative to the
     * cost. A full Gauss-Newton step decreases the cost by what its model
     * predicts (the correction removes the second-order error), so this is
     * the Gauss-Newton decrement; with quadratic convergence rho -> 0. */
    double dec = cost - cost_new;
    if (s == 1.0 && dec >= 0 && opt.function_tol > 0) {
      double rho = prev_dec > 0 ? dec / prev_dec : INFINITY;
      double rest = rho < 1.0 ? dec * rho / (1.0 - rho) : INFINITY;
      sum->estimated_remaining_decrease = rest;
      if (viol_new <= opt.constraint_tol && dec <= opt.function_tol * cost_new && rest <= opt.function_tol * cost_new) {
        sum->converged = 1;
        sum->status = MOCAP_OK;
        sum->message = "cost decrease (made and still to come) and constraint violation below tolerance";
        break;
      }
      prev_dec = dec;
    } else {
      prev_dec = NAN;
    }
    cost = cost_new;
    viol = viol_new;
  }
  sum->final_damping = mu;
  mocap_problem_evaluate(p, &sum->final_cost, &sum->max_violation);
  if (ric) {
    mocap__kkt_riccati_times(ric, &sum->time_evaluate_s, &sum->time_linear_s);
  } else {
    sum->time_linear_s = tl;
  }
  sum->time_line_search_s = te;
  st = sum->status;
  goto out;
out_eval:
  sum->status = st;
  sum->message = st == MOCAP_NAN ? "a residual or Jacobian is not finite" : "a cost callback failed";
  mocap_error_set(err, st, NULL, 0, "gn: %s", sum->message);
  goto out;
out_nomem:
  st = MOCAP_E_NOMEM;
  mocap_error_set(err, st, NULL, 0, "gn: out of memory");
out:
  /* Failures too report the cost and violation of the point they leave. */
  if (st != MOCAP_OK && st != MOCAP_NOT_CONVERGED && st != MOCAP_E_NOMEM)
    mocap_problem_evaluate(p, &sum->final_cost, &sum->max_violation);
  sum->wall_time_s = now_s() - t0;
  if (st != MOCAP_OK && st != MOCAP_NOT_CONVERGED) sum->status = st;
  mocap__kkt_riccati_destroy(&ric);
  mocap__kkt_cholmod_destroy(&chol);
  mocap__layout_free(&L);
  free(w.save_off);
  free(w.save);
  free(w.grad);
  free(w.scratch);
  free(dx);
  free(nu);
  free(nu_new);
  free(nu_try);
  free(soc_e);
  free(soc_dx);
  free(soc_nu);
  free(soc_w);
  return sum->status;
}
