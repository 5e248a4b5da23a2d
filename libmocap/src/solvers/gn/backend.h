/* backend.h (internal): the one interface of the Gauss-Newton solver's
 * linear algebra. A back end assembles, at the problem's current values, the
 * Gauss-Newton model (H = J^T J with robust losses by the IRLS rescaling of
 * problem_internal.h, g = J^T r, the constraint Jacobian A and values c,
 * plus the constraint curvature sum nu_a grad^2 c_a when multipliers are
 * set) and solves the KKT system
 *   [H + reg I  A^T] [dx]     [g]
 *   [A          0  ] [nu] = - [c]
 * Two implement it: the structured Riccati recursion over the stages
 * (riccati/, riccati.h) and the general sparse LDL^T of CHOLMOD
 * (kkt_cholmod.c). The driver (gn.c), the line search (linesearch.c) and
 * the policy (policy.c) see only this interface.
 *
 * The calls, in the order a solve makes them:
 *   create           structure analysis and all workspace, once
 *   set_multipliers  the multipliers whose curvature the next factorisations
 *                    add (NULL: none, plain Gauss-Newton)
 *   factor(reg, e)   assembly at the current values and factorisation, with
 *                    the Levenberg damping reg; the cost and the largest |c|
 *                    there. e (may be NULL) is a residual override: the
 *                    stacked residual vector (layout.h) that replaces every
 *                    term's residuals r and c, with each term's Jacobian
 *                    still evaluated at the current values (the second-order
 *                    correction); it must stay valid until the step
 *   pd_norm(nu)      |(J^T r + A^T nu, c)| at the point of the last factor
 *   step(dx, nu)     the solution with the last factorisation, once per
 *                    factorisation
 *   model(dx, nu)    g^T dx and nu^T c with the gradient g = J^T r of the
 *                    cost and the constraint values c at the point of the
 *                    last factorisation made without an override (what the
 *                    merit function's model needs, gn.c); valid until the
 *                    next factor, also after step
 *   stats            times, bytes, what the last factorisation did
 *   destroy          frees; accepts NULL
 *
 * A factorisation that meets a pivot it cannot take returns MOCAP_SINGULAR
 * and records where (stats.failure): the back end decides nothing about the
 * damping; the policy (policy.c) raises it (docs/solver.md).
 *
 * The back end keeps pointers to the problem, the layout and the curvature
 * gate: they must outlive it, and the problem's structure must not change
 * after create (its values may). */
#ifndef MOCAP__GN_BACKEND_H
#define MOCAP__GN_BACKEND_H

#include <stddef.h>

#include "mocap/gn.h"
#include "solvers/gn/layout.h"
#include "solvers/gn/policy.h"

/* Where a factorisation failed. */
typedef enum mocap__pivot_kind {
  MOCAP__PIVOT_NONE = 0,
  MOCAP__PIVOT_LOCAL,           /* a stage's local block H_ll (+ rho A^T A) */
  MOCAP__PIVOT_CONSTRAINTS,     /* a stage's constraint block A H_ll^-1 A^T */
  MOCAP__PIVOT_CONSTRAINT_RANK, /* a tree node's own constraint rows are rank-deficient (the KKT tree) */
  MOCAP__PIVOT_COUPLED,         /* a stage's coupled block D_t */
  MOCAP__PIVOT_BORDER,          /* the global blocks' Schur complement */
  MOCAP__PIVOT_WHOLE            /* the whole KKT matrix (CHOLMOD) */
} mocap__pivot_kind;

typedef struct mocap__pivot_failure {
  int stage; /* -1: no stage (the border, the whole matrix) */
  mocap__pivot_kind kind;
} mocap__pivot_failure;

/* How each Riccati stage's local block is eliminated (riccati/, docs/
 * local_elimination.md): AUTO takes the tree elimination where the stage's
 * local block pattern is a forest and it needs fewer flops, DENSE always the
 * dense range-space elimination in the problem's block order, TREE the tree
 * elimination wherever the pattern is a forest (the constraints node by node
 * where they allow it), TREE_RS the tree with the constraints by the dense
 * range-space Schur complement (tests compare them). */
typedef enum mocap__riccati_local {
  MOCAP__RICCATI_LOCAL_AUTO = 0,
  MOCAP__RICCATI_LOCAL_DENSE = 1,
  MOCAP__RICCATI_LOCAL_TREE = 2,
  MOCAP__RICCATI_LOCAL_TREE_RS = 3
} mocap__riccati_local;

typedef struct mocap__backend_config {
  size_t factor_budget;              /* Riccati: bytes of kept factors before chunks (mocap_gn_options) */
  mocap__riccati_local local;        /* Riccati: the local elimination */
  /* The curvature gate (policy.h) the back end asks for each constraint
   * term's curvature; NULL: the back end keeps one with the default ratio. */
  mocap__curv_gate *gate;
  /* Riccati: the parts of the horizon factorised at once, in as many
   * threads (partition.c): 1 the one forward recursion, 2 or more its two
   * halves from both ends at once, 0 the cores available. */
  int threads;
} mocap__backend_config;

/* The defaults: MOCAP_GN_RICCATI_FACTOR_BUDGET, AUTO, no gate, 1 thread. */
mocap__backend_config mocap__backend_config_default(void);

typedef struct mocap__backend_stats {
  double assemble_s, linear_s; /* seconds so far: term evaluations and assembly; factorisations and solves */
  size_t bytes;                /* workspace allocated at create (0 for CHOLMOD, which allocates its own) */
  size_t curvature_terms;      /* constraint terms whose curvature the last factorisation added */
  int threads;                 /* threads the factorisation runs in (Riccati; 1 otherwise) */
  mocap__pivot_failure failure; /* of the last factorisation, when it returned MOCAP_SINGULAR */
  double con_sq;               /* |c|^2 at the last factorisation's point (of the override when it had one) */
} mocap__backend_stats;

typedef struct mocap__backend_ops {
  const char *name;
  void (*set_multipliers)(void *impl, const double *nu);
  int (*factor)(void *impl, double reg, const double *r_override, double *cost, double *max_violation);
  int (*pd_norm)(void *impl, const double *nu, double *pd);
  int (*step)(void *impl, double *dx, double *nu);
  int (*model)(const void *impl, const double *dx, const double *nu, double *gdx, double *nuc);
  void (*stats)(const void *impl, mocap__backend_stats *out);
  void (*destroy)(void *impl);
} mocap__backend_ops;

typedef struct mocap__backend {
  const mocap__backend_ops *ops;
  void *impl;
  mocap_gn_linear_solver kind; /* RICCATI or CHOLMOD */
  mocap__curv_gate *own_gate;  /* the gate the back end keeps when the config gave none */
} mocap__backend;

/* kind AUTO takes Riccati when the problem has its stage structure and
 * CHOLMOD otherwise. cfg NULL: the defaults. Fills err ("gn: ...") on
 * failure: MOCAP_E_UNSUPPORTED when RICCATI was asked for a problem without
 * the structure, MOCAP_E_NOMEM, MOCAP_E_INVALID. */
int mocap__backend_create(mocap_gn_linear_solver kind, const mocap_problem *p, const mocap__layout *L,
                          const mocap__backend_config *cfg, mocap__backend **out, mocap_error *err);
void mocap__backend_destroy(mocap__backend **be);

static inline void mocap__backend_set_multipliers(mocap__backend *be, const double *nu) {
  be->ops->set_multipliers(be->impl, nu);
}
static inline int mocap__backend_factor(mocap__backend *be, double reg, const double *r_override, double *cost,
                                        double *max_violation) {
  return be->ops->factor(be->impl, reg, r_override, cost, max_violation);
}
static inline int mocap__backend_pd_norm(mocap__backend *be, const double *nu, double *pd) {
  return be->ops->pd_norm(be->impl, nu, pd);
}
static inline int mocap__backend_step(mocap__backend *be, double *dx, double *nu) {
  return be->ops->step(be->impl, dx, nu);
}
static inline int mocap__backend_model(const mocap__backend *be, const double *dx, const double *nu, double *gdx,
                                       double *nuc) {
  return be->ops->model(be->impl, dx, nu, gdx, nuc);
}
static inline void mocap__backend_stats_of(const mocap__backend *be, mocap__backend_stats *out) {
  be->ops->stats(be->impl, out);
}
/* factor (no override) + step: for tests and one-off solves. */
int mocap__backend_solve(mocap__backend *be, double reg, double *dx, double *nu, double *cost, double *max_violation);

/* The two implementations' constructors (backend.c dispatches to them):
 * MOCAP_E_UNSUPPORTED when the problem lacks the Riccati structure. */
int mocap__riccati_backend_create(const mocap_problem *p, const mocap__layout *L, const mocap__backend_config *cfg,
                                  mocap__curv_gate *gate, void **impl, const mocap__backend_ops **ops);
int mocap__cholmod_backend_create(const mocap_problem *p, const mocap__layout *L, const mocap__backend_config *cfg,
                                  mocap__curv_gate *gate, void **impl, const mocap__backend_ops **ops);

#endif
