/* gn.h: the hand-written infeasible-start Gauss-Newton solver (Boyd &
 * Vandenberghe, Convex Optimization, section 10.3; Kok et al. 2014, eq. 7).
 *
 * Each iteration linearises the residuals and constraints at the current
 * point and solves the KKT system of the Gauss-Newton model
 *   [J^T J + mu I   A^T] [dx ]     [J^T r]
 *   [A              0  ] [nu+] = - [c    ]
 * with a Levenberg-Marquardt damping mu. The step is accepted on the merit
 * function phi = f + sigma |c|_2 (f the cost, sigma at least |nu+|) when
 * the actual decrease of phi is at least armijo of what the model predicts
 * (the gain ratio, which also sets the next mu); a refused full step is
 * retried with its second-order correction, then backtracked, so that every
 * iteration that moves decreases phi. Quaternion blocks are updated on
 * their manifold. It stops converged when the largest constraint violation
 * is below constraint_tol and the largest step component below step_tol
 * (docs/solver.md, "The globalisation").
 *
 * Linear algebra: MOCAP_GN_RICCATI eliminates each stage's local variables
 * (blocks that never appear in a term spanning two stages, and the
 * constraints on them) and runs a block-tridiagonal (Riccati) recursion over
 * the stage-coupled blocks with the global blocks as a border; it needs every
 * term to touch at most two adjacent stages and every constraint to touch
 * only local blocks of one stage. MOCAP_GN_CHOLMOD factorises the whole sparse
 * KKT matrix (LDL^T) and takes any problem. AUTO picks RICCATI when the
 * problem has that structure. Symbolic analysis and all workspace are done
 * once, before the first iteration. */
#ifndef MOCAP_GN_H
#define MOCAP_GN_H

#include <stddef.h>
#include "mocap/export.h"
#include "mocap/problem.h"
#include "mocap/status.h"

MOCAP_BEGIN_DECLS

typedef enum mocap_gn_linear_solver {
  MOCAP_GN_AUTO = 0,
  MOCAP_GN_RICCATI,
  MOCAP_GN_CHOLMOD
} mocap_gn_linear_solver;

#define MOCAP_GN_DEFAULT_MAX_ITERATIONS 50
/* The default of factor_budget: the Riccati back end keeps every stage's
 * factors while they fit in this many bytes; beyond it, chunks with
 * checkpoints, re-factorised in the step pass (docs/solver.md, "Memory"). */
#define MOCAP_GN_RICCATI_FACTOR_BUDGET ((size_t)768 << 20)
#define MOCAP_GN_DEFAULT_CONSTRAINT_TOL 1e-9  /* in the constraints' units (m) */
#define MOCAP_GN_DEFAULT_STEP_TOL 1e-4        /* largest |dx| component (m, m/s, rad) of the last step */
#define MOCAP_GN_DEFAULT_REL_COST_TOL 1e-8    /* |cost change| / cost of the last step, with feasibility */
#define MOCAP_GN_DEFAULT_FUNCTION_TOL 1e-6    /* decrease of a full step, and the estimated rest, / cost (Ceres's default) */
/* The Levenberg-Marquardt damping mu (docs/solver.md, "The globalisation").
 * (Issue 11: the same names once set a damping escalation, x100 per singular
 * factorisation up to 1e-3 and x0.01 per iteration back; their defaults
 * changed with their meaning.) */
#define MOCAP_GN_DEFAULT_DAMPING 1e-9         /* mu's start and floor */
#define MOCAP_GN_MAX_DAMPING 1e10             /* default max_damping: past it no step is looked for (the solve stops) */
#define MOCAP_GN_DEFAULT_DAMPING_INCREASE 2.0 /* mu's first raise after a refused step or a singular factorisation; doubled per raise */
#define MOCAP_GN_DEFAULT_DAMPING_FLOOR 1e-12  /* ... from a damping of 0, the first raise goes to this */
#define MOCAP_GN_DAMPING_DECREASE (1.0 / 3.0) /* default damping_decrease: the most a good step lowers mu by (Nielsen's 1/3) */
#define MOCAP_GN_CURVATURE_SETTLED 0.5        /* default curvature_settled: curvature once max|nu_new - nu| <= this x max|nu_new| */
#define MOCAP_GN_DEFAULT_CURVATURE_WEAK 0.1   /* a constraint's curvature below this of the cost's is never added */
#define MOCAP_GN_DEFAULT_ROTATION_STEP_TOL 1e-6 /* rad: largest rotation step of quaternion blocks */
#define MOCAP_GN_DEFAULT_ARMIJO 0.01          /* the least gain ratio accepted, and alpha of the backtracking */
#define MOCAP_GN_DEFAULT_BACKTRACK 0.5        /* beta of the backtracking */
#define MOCAP_GN_DEFAULT_MAX_BACKTRACKS 30
#define MOCAP_GN_DEFAULT_THREADS 0            /* threads of the factorisation: 0 = the cores available */
#define MOCAP_GN_DEFAULT_CORRECTION_BELOW 0.5 /* the gain ratio below which an accepted full step is also corrected */

/* One line of the per-iteration log. */
typedef struct mocap_gn_iteration {
  int iteration;
  double cost;                /* 1/2 sum rho(|r|^2) before the step */
  double max_violation;       /* largest |c| before the step */
  double pd_norm;             /* |r_pd| before the step */
  double step_norm;           /* largest |dx| component of the full step */
  double step_size;           /* s accepted along the step (0: refused, the next iteration solves again with a
                               * larger damping) */
  double time_s;              /* wall time since the solve started */
  double damping;             /* Levenberg-Marquardt damping of the step's factorisation */
  int factorisations;         /* KKT factorisations so far (second-order corrections included) */
  int curvature;              /* the step's matrix had some constraint's curvature (constraint_curvature) */
  int stages_damped;          /* (removed with the per-stage damping, issue 11: always 0) */
} mocap_gn_iteration;

/* Called after every iteration; return non-zero to stop the solve. */
typedef int (*mocap_gn_callback)(void *user, const mocap_gn_iteration *it);

/* Posterior marginal covariances from a solve's own last factorisation
 * (mocap_gn_options.marginals; docs/solver.md, "Posterior uncertainty"):
 * the groups as for mocap_gn_marginals below, and cov, caller-owned, of
 * the sum of the groups' d^2 doubles. When the solve ends with the
 * Riccati back end holding its factors (converged or not, every factor
 * kept within factor_budget), the selected inversion runs on them before
 * the solver returns: no factorisation of its own, in the solve's threads.
 * The matrix is the one of that factorisation: at the last point the
 * solver factorised (the final iterate less its last step, which the
 * stopping tests found small), with the damping and the constraint
 * curvature it had. status (and error) say whether cov was filled; the
 * solve's own status is unaffected by it. */
typedef struct mocap_gn_marginals_request {
  size_t n_groups;
  const size_t *group_start;
  const int *blocks;
  double *cov;
  int status;        /* out: MOCAP_OK when cov holds the covariances */
  mocap_error error; /* out: why not, otherwise */
  double time_s;     /* out: wall seconds of the pass */
  double cpu_s;      /* out: the process's CPU seconds during it (every thread's) */
} mocap_gn_marginals_request;

typedef struct mocap_gn_options {
  int max_iterations;
  double constraint_tol;
  double step_tol;
  double rel_cost_tol;
  /* Also converged, with feasibility, when a full step decreased the cost by
   * at most function_tol * cost and the decrease still to come, estimated
   * from the rate of the last two full steps, is as small (0 disables). */
  double function_tol;
  /* Also converged, with feasibility, when no quaternion block rotates by
   * more than this in a step (0 disables): an inertial-only problem has
   * nearly flat directions in which the absolute positions drift over long
   * recordings, and no orientation (hence no joint angle) depends on them. */
  double rotation_step_tol;
  double damping;
  /* Accepted: a full step whose gain ratio is at least armijo; a backtracked
   * step s whose merit function fell by armijo s times its slope. */
  double armijo;
  double backtrack;
  int max_backtracks;
  /* Second-order correction (default 1, on; docs/accuracy.md): when the full
   * step is refused, retry it corrected for the residuals' second-order
   * remainder along it, at the price of one more factorisation, before
   * backtracking. Ignored when a term has a robust loss. */
  int second_order_correction;
  /* Adds the curvature of the constraints, sum nu_a grad^2 c_a at the
   * current multipliers (by differences of the constraint Jacobians), to the
   * Gauss-Newton matrix, so that the step is Newton's on the KKT conditions
   * in the constrained blocks (the joint constraints' segment orientations):
   * without it the convergence is linear once the cost is met, at a rate set
   * by how much the multipliers' curvature weighs against the cost's there
   * (docs/solver.md). Both back ends; default on. */
  int constraint_curvature;
  mocap_gn_linear_solver linear_solver;
  mocap_gn_callback callback;   /* may be NULL */
  void *callback_user;
  /* (Added after the fields above, so that code written for them still
   * compiles as it was.) */
  /* The Levenberg-Marquardt damping (docs/solver.md, "The globalisation";
   * the defaults above): a refused step or a singular factorisation raises
   * it by damping_increase, doubled per further raise (from damping_floor
   * when it is 0), up to max_damping, where the solve stops; a full step
   * with gain ratio rho lowers it by max(damping_decrease, 1 - (2 rho -
   * 1)^3), down to damping. */
  double damping_increase;
  double damping_floor;
  double max_damping;
  double damping_decrease;
  /* The constraint curvature's gates: it is added once the last step changed
   * the multipliers by at most curvature_settled of their size, and never
   * for a constraint term whose curvature is below curvature_weak of the
   * cost's in its blocks at its first evaluation (0 adds every term's). */
  double curvature_settled;
  double curvature_weak;
  /* Bytes of factors the Riccati back end keeps before it works in chunks
   * (MOCAP_GN_RICCATI_FACTOR_BUDGET). */
  size_t factor_budget;
  /* Threads of the Riccati back end's factorisation (docs/solver.md,
   * "Threads"): 2 or more factorise the two halves of the horizon at once
   * (the step is the same to round-off), 1 the one sequential recursion, 0
   * (MOCAP_GN_DEFAULT_THREADS) the cores available. The parts run one after
   * the other where the BLAS is not thread-safe (Debian's serial OpenBLAS). */
  int threads;
  /* A full step accepted with a gain ratio below this is also tried with
   * its second-order correction (one more factorisation), and the corrected
   * step is taken when its ratio is higher (0: only refused steps are
   * corrected). Needs second_order_correction. */
  double correction_below;
  /* NULL (default), or the posterior covariances to make from the solve's
   * last factorisation (mocap_gn_marginals_request above). Riccati only:
   * with CHOLMOD its status is MOCAP_E_UNSUPPORTED. */
  mocap_gn_marginals_request *marginals;
} mocap_gn_options;

MOCAP_API mocap_gn_options mocap_gn_options_default(void);
MOCAP_API int mocap_gn_options_validate(const mocap_gn_options *opt, mocap_error *err);

typedef struct mocap_gn_summary {
  int status;                   /* MOCAP_OK converged, MOCAP_NOT_CONVERGED, ... */
  int converged;
  int iterations;
  int second_order_corrections; /* steps accepted with their second-order correction */
  int factorisations;           /* KKT factorisations */
  double initial_cost, final_cost;
  double max_violation;         /* at the end */
  double final_step_norm;
  double estimated_remaining_decrease; /* of the function-tolerance test at the last full step (INFINITY if none) */
  double final_damping;         /* the Levenberg-Marquardt damping at the end */
  double wall_time_s;
  double time_evaluate_s;       /* residuals, Jacobians and assembly of the KKT system */
  double time_linear_s;         /* factorisation and solves */
  double time_line_search_s;    /* evaluations of the merit function at trial points (residuals only) */
  double time_setup_s;          /* structure analysis and workspace, before the first iteration */
  mocap_gn_linear_solver linear_solver;  /* the one used */
  size_t n_variables, n_residuals, n_constraints;
  size_t workspace_bytes;       /* allocated once by the solver */
  const char *message;          /* why it stopped, static text */
  int threads;                  /* threads the factorisations ran in (after the fields above) */
} mocap_gn_summary;

/* Solves the problem in place (the parameter blocks' memory is updated).
 * Returns summary->status. MOCAP_NOT_CONVERGED still leaves the last iterate
 * in the blocks. */
MOCAP_API int mocap_gn_solve(mocap_problem *p, const mocap_gn_options *opt, mocap_gn_summary *summary,
                             mocap_error *err);

/* Posterior uncertainty (docs/solver.md, "Posterior uncertainty"): the
 * marginal covariances, at the problem's current values (a solution of
 * mocap_gn_solve), of groups of blocks in their tangent coordinates. The
 * covariance is the primal block of the inverse of the KKT matrix
 * [J^T J + damping I, A^T; A, 0] (Gauss-Newton, no constraint curvature):
 * the inverse of the information matrix restricted to the constraints' null
 * space. It is computed by one factorisation of the Riccati back end (in
 * opt->threads, every factor kept: within opt->factor_budget) and a
 * selected inversion of its factors, O(stages), never the dense inverse;
 * the two halves of the horizon run in two threads as the factorisation's
 * do. (To reuse a solve's own factorisation instead, at no extra
 * factorisation: mocap_gn_options.marginals.) Group g is
 * blocks[group_start[g] .. group_start[g+1]), all local blocks of one stage
 * (e.g. one step's segment orientations), all coupled blocks of one stage,
 * or all global blocks; its d x d covariance (d the sum of the tangent sizes,
 * in the given order) goes to cov at the sum of the earlier groups' d^2.
 * MOCAP_E_UNSUPPORTED for a problem without the stage structure, the CHOLMOD
 * back end, a group that mixes stages or kinds, or factors over the budget.
 * Allocates its own workspace. */
MOCAP_API int mocap_gn_marginals(const mocap_problem *p, const mocap_gn_options *opt, size_t n_groups,
                                 const size_t *group_start, const int *blocks, double *cov, mocap_error *err);

/* "riccati", "cholmod", "auto" */
MOCAP_API const char *mocap_gn_linear_solver_name(mocap_gn_linear_solver s);

MOCAP_END_DECLS

#endif
