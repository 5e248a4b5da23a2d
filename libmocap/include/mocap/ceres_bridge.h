/* ceres_bridge.h: solves a mocap_problem (problem.h) with Ceres Solver, through
 * one C++ translation unit behind this C header (docs/ceres.md).
 *
 * Ceres's own C API cannot carry this problem (no manifolds, no options, no
 * summary), so the bridge keeps the c_api.h cost-callback shape of problem.h
 * and adds what is missing:
 *   - the quaternion blocks as a ceres::Manifold with libmocap's tangent
 *     convention, q [+] delta = q (x) Exp(delta) (right perturbation, [w,x,y,z]
 *     Hamilton), PlusJacobian = mocap_quat_plus_jacobian, Minus(y, x) =
 *     Log(x^* (x) y); the ambient Jacobians of the callbacks are used as they
 *     are (Ceres multiplies them by PlusJacobian, exactly as gn does);
 *   - robust losses (HUBER, CAUCHY, SOFT_L1: the same definitions and scale
 *     as problem.h) and constant blocks;
 *   - options (validated), a summary and a per-iteration callback.
 * Ceres has no equality constraints, so the problem's constraints c(x) = 0
 * become residuals:
 *   PENALTY  r_c = sqrt(w) c, one Ceres solve (w = penalty_weight);
 *   AL       the augmented Lagrangian: outer iterations k minimise
 *            f(x) + sum_j (lambda_j^T c_j + rho/2 |c_j|^2) by Ceres, written
 *            as residuals sqrt(rho) (c + lambda / rho) (the same minimiser),
 *            then lambda <- lambda + rho c; rho grows x al_penalty_growth when
 *            max |c| did not fall by al_violation_decrease; each solve starts
 *            where the last stopped; stop when max |c| <= constraint_tol (the
 *            gn's, MOCAP_GN_DEFAULT_CONSTRAINT_TOL) or after al_max_outer.
 *
 * No C++ exception or Ceres CHECK failure reaches the caller: options and the
 * problem (NULL values, sizes, overlapping block memory) are checked in C
 * first and everything else is caught and mapped to a status.
 *
 * Threads: with threads > 1 Ceres calls the cost callbacks from several
 * threads at once. The library's own terms (terms.h) only read their user
 * data and write to the output arrays, so they are thread-safe; a user's
 * callback must be too.
 *
 * Logging: glog is initialised once by the library (to stderr only, never to
 * files) unless the application already did; each solve sets the glog
 * thresholds from options.verbosity (0 silent, 1 warnings, 2 Ceres's
 * per-iteration log, 3 also its verbose log). glog's flags are process-wide,
 * so concurrent solves with different verbosities race on them. */
#ifndef MOCAP_CERES_BRIDGE_H
#define MOCAP_CERES_BRIDGE_H

#include <stddef.h>
#include "mocap/export.h"
#include "mocap/problem.h"
#include "mocap/status.h"

MOCAP_BEGIN_DECLS

/* Ceres's linear solvers (ceres::LinearSolverType). */
typedef enum mocap_ceres_linear_solver {
  MOCAP_CERES_SPARSE_NORMAL_CHOLESKY = 0,
  MOCAP_CERES_DENSE_QR,
  MOCAP_CERES_DENSE_NORMAL_CHOLESKY,
  MOCAP_CERES_SPARSE_SCHUR,
  MOCAP_CERES_ITERATIVE_SCHUR,
  MOCAP_CERES_CGNR
} mocap_ceres_linear_solver;

/* Ceres's sparse linear algebra libraries (ceres::SparseLinearAlgebraLibraryType). */
typedef enum mocap_ceres_sparse_library {
  MOCAP_CERES_SUITE_SPARSE = 0,
  MOCAP_CERES_CX_SPARSE,
  MOCAP_CERES_ACCELERATE_SPARSE,
  MOCAP_CERES_EIGEN_SPARSE
} mocap_ceres_sparse_library;

typedef enum mocap_ceres_trust_region {
  MOCAP_CERES_LEVENBERG_MARQUARDT = 0,
  MOCAP_CERES_DOGLEG
} mocap_ceres_trust_region;

/* How the problem's equality constraints are handled. */
typedef enum mocap_ceres_constraints {
  MOCAP_CERES_AL = 0,      /* augmented Lagrangian outer loop (default) */
  MOCAP_CERES_PENALTY      /* one solve with stiff quadratic penalties */
} mocap_ceres_constraints;

/* Defaults. The tolerances are tighter than Ceres's own (1e-6, 1e-10, 1e-8)
 * because the augmented-Lagrangian loop must reach the gn's constraint
 * tolerance (1e-9 m) and the estimate must match the gn's. */
#define MOCAP_CERES_DEFAULT_MAX_ITERATIONS 200     /* per Ceres solve */
#define MOCAP_CERES_DEFAULT_TIME_LIMIT_S 1e9       /* per Ceres solve, s */
#define MOCAP_CERES_DEFAULT_FUNCTION_TOL 1e-14     /* |delta cost| / cost */
#define MOCAP_CERES_DEFAULT_GRADIENT_TOL 1e-12     /* max |gradient| in the tangent space */
#define MOCAP_CERES_DEFAULT_PARAMETER_TOL 1e-12    /* |dx| / (|x| + tol) */
#define MOCAP_CERES_DEFAULT_THREADS 1
/* PENALTY: weight w of the squared constraint residual, in the constraints'
 * units^-2 (m^-2 for the joint constraints): 1/2 w |c|^2, i.e. a joint "spring"
 * of standard deviation 1e-4 m. */
#define MOCAP_CERES_DEFAULT_PENALTY_WEIGHT 1e8
/* AL schedule. */
#define MOCAP_CERES_DEFAULT_AL_INITIAL_PENALTY 1e6   /* rho_0, units^-2 */
#define MOCAP_CERES_DEFAULT_AL_PENALTY_GROWTH 10.0   /* rho <- 10 rho ... */
#define MOCAP_CERES_DEFAULT_AL_VIOLATION_DECREASE 4.0 /* ... unless max |c| fell by 4x */
#define MOCAP_CERES_DEFAULT_AL_MAX_PENALTY 1e14
#define MOCAP_CERES_DEFAULT_AL_MAX_OUTER 30

/* One Ceres iteration (ceres::IterationSummary). */
typedef struct mocap_ceres_iteration {
  int outer_iteration;        /* AL outer iteration (0 for PENALTY) */
  int iteration;              /* Ceres's iteration within this solve (0 = initial point) */
  double cost;                /* Ceres's cost: 1/2 sum rho(|r|^2) including the constraint residuals */
  double cost_change;
  double gradient_max_norm;
  double step_norm;
  double trust_region_radius;
  int step_is_successful;
  double time_s;              /* since this Ceres solve started */
  /* At the iterate (the accepted point; Ceres's update_state_every_iteration
   * is on while a callback is set): the problem's own cost f = 1/2 sum
   * rho(|r|^2) of its terms only, as mocap_ceres_summary.final_cost, and the
   * largest |c|. One extra evaluation of the residuals per iteration; NAN
   * when the point cannot be evaluated. */
  double objective;
  double max_violation;
} mocap_ceres_iteration;

/* Called after every Ceres iteration; return non-zero to stop the solve
 * (and the AL loop). */
typedef int (*mocap_ceres_callback)(void *user, const mocap_ceres_iteration *it);

typedef struct mocap_ceres_options {
  mocap_ceres_linear_solver linear_solver;
  mocap_ceres_sparse_library sparse_library;
  mocap_ceres_trust_region trust_region;
  int threads;                /* >= 1 */
  int max_iterations;         /* per Ceres solve, >= 1 */
  double time_limit_s;        /* per Ceres solve, > 0 */
  double function_tol, gradient_tol, parameter_tol;  /* >= 0 */
  int verbosity;              /* 0 silent .. 3 (see above) */
  mocap_ceres_constraints constraints;
  double penalty_weight;      /* PENALTY, > 0 */
  double constraint_tol;      /* AL stops when max |c| <= this (> 0) */
  double al_initial_penalty;  /* > 0 */
  double al_penalty_growth;   /* > 1 */
  double al_violation_decrease; /* >= 1 */
  double al_max_penalty;      /* >= al_initial_penalty */
  int al_max_outer;           /* >= 1 */
  mocap_ceres_callback callback;  /* may be NULL */
  void *callback_user;
} mocap_ceres_options;

MOCAP_API mocap_ceres_options mocap_ceres_options_default(void);
/* Checks every field, and asks Ceres (Solver::Options::IsValid and
 * IsSparseLinearAlgebraLibraryTypeAvailable) whether the linear solver is
 * available in this build. MOCAP_E_INVALID with a message naming the field. */
MOCAP_API int mocap_ceres_options_validate(const mocap_ceres_options *opt, mocap_error *err);

#define MOCAP_CERES_MESSAGE_MAX 256

typedef struct mocap_ceres_summary {
  int status;                 /* MOCAP_OK converged (and feasible), MOCAP_NOT_CONVERGED, MOCAP_NAN, ... */
  int converged;
  int iterations;             /* Ceres iterations, all solves together */
  int outer_iterations;       /* Ceres solves (AL outer iterations; 1 for PENALTY) */
  double initial_cost, final_cost;  /* f = 1/2 sum rho(|r|^2) of the problem's terms only */
  double max_violation;       /* max |c| at the end */
  double final_penalty;       /* rho (AL) or w (PENALTY) at the end; 0 without constraints */
  double wall_time_s;
  double time_linear_s;       /* Ceres's linear solver (Summary::linear_solver_time_in_seconds) */
  double time_residual_s;     /* Ceres evaluating residuals (our callbacks) */
  double time_jacobian_s;     /* Ceres evaluating residuals + Jacobians (our callbacks) */
  double time_preprocess_s;   /* Ceres's preprocessing (structure, ordering) */
  size_t n_variables, n_residuals, n_constraints;
  char message[MOCAP_CERES_MESSAGE_MAX]; /* why it stopped (Summary::message of the last solve) */
} mocap_ceres_summary;

/* Solves the problem in place (the blocks' memory is updated). Returns
 * summary->status; MOCAP_NOT_CONVERGED (iteration or outer limit, or the
 * callback stopped it) still leaves the last iterate in the blocks. */
MOCAP_API int mocap_ceres_solve(mocap_problem *p, const mocap_ceres_options *opt, mocap_ceres_summary *summary,
                                mocap_error *err);

/* The quaternion manifold itself (the ceres::Manifold object the bridge
 * uses), for checking: Plus (x [+] delta), PlusJacobian (4x3 row-major),
 * Minus (y [-] x, 3) and MinusJacobian (3x4 row-major). Return 1 on success. */
MOCAP_API int mocap_ceres_manifold_plus(const double x[4], const double delta[3], double out[4]);
MOCAP_API int mocap_ceres_manifold_plus_jacobian(const double x[4], double J[12]);
MOCAP_API int mocap_ceres_manifold_minus(const double y[4], const double x[4], double delta[3]);
MOCAP_API int mocap_ceres_manifold_minus_jacobian(const double x[4], double J[12]);

/* The names used on the command line and in summary.json. */
MOCAP_API const char *mocap_ceres_linear_solver_name(mocap_ceres_linear_solver s);
/* The Ceres version this library was built with ("2.1.0"). */
MOCAP_API const char *mocap_ceres_version(void);

MOCAP_END_DECLS

#endif
