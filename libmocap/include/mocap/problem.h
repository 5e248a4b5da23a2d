/* problem.h: the solver-neutral problem description.
 *
 * A problem is a set of parameter blocks, residual blocks (cost terms) and
 * equality-constraint blocks. Both solvers (the hand-written Gauss-Newton,
 * gn.h, and Ceres through the bridge, ceres_bridge.h) take the same problem;
 * a researcher adds a cost term by writing one callback.
 *
 *   minimise  1/2 sum_i rho_i(|r_i(x)|^2)   subject to  c_j(x) = 0
 *
 * Parameter blocks are Euclidean vectors or unit quaternions [w,x,y,z] with a
 * 3-dimensional tangent, q [+] delta = q (x) Exp(delta) (right, local
 * perturbation; quat.h). Their values live in caller-owned memory that the
 * problem points to and the solvers update in place: the memory must outlive
 * the problem (the one documented exception to "no pointer kept past a
 * call", as in Ceres).
 *
 * Cost callbacks have the shape of Ceres's C API:
 *   int cost(void *user, double **params, double *residuals, double **jacobians)
 * params[i] points to block i of the term's blocks, in the order given when
 * the term was added. residuals has n_residuals entries; the term applies its
 * own weighting (square-root information) inside. jacobians may be NULL
 * (residuals only) and any jacobians[i] may be NULL (not needed); otherwise
 * jacobians[i] is row-major n_residuals x size(block i), the derivative with
 * respect to the stored (ambient) parameters: 4 columns for a quaternion. Only
 * its tangent part, J * plus_jacobian (quat.h), is used, so for quaternions
 * any ambient Jacobian with the right tangent part is correct (for example
 * J_tangent * 4 plus_jacobian^T; see mocap_quat_lift_jacobian). Return 1 on
 * success, 0 on failure (the solver then stops with MOCAP_E_INVALID or treats
 * the point as infeasible in a line search). Callbacks may be called from
 * several threads at once (Ceres with threads > 1): they must not write to
 * shared state.
 *
 * Stages (optional): a block may carry a stage index, typically the time step
 * it belongs to. The Gauss-Newton solver uses the stages to find the
 * block-tridiagonal structure of the problem (docs/solver.md) and falls back
 * to a general sparse factorisation when a problem has none. Blocks with
 * stage MOCAP_STAGE_NONE are "global" (static parameters such as biases). */
#ifndef MOCAP_PROBLEM_H
#define MOCAP_PROBLEM_H

#include <stddef.h>
#include "mocap/export.h"
#include "mocap/status.h"

MOCAP_BEGIN_DECLS

#define MOCAP_STAGE_NONE (-1)
/* The largest parameter block and residual block a term may have. */
#define MOCAP_PROBLEM_MAX_BLOCK_SIZE 64
#define MOCAP_PROBLEM_MAX_TERM_BLOCKS 16
#define MOCAP_PROBLEM_MAX_RESIDUALS 64

typedef int (*mocap_cost_fn)(void *user, double **params, double *residuals, double **jacobians);

typedef enum mocap_block_type { MOCAP_BLOCK_EUCLIDEAN = 0, MOCAP_BLOCK_QUATERNION = 1 } mocap_block_type;

/* Robust losses rho(s) of the squared norm s = |r|^2, with scale a:
 * NONE s; HUBER s <= a^2 ? s : 2 a sqrt(s) - a^2; CAUCHY a^2 log(1 + s/a^2);
 * SOFT_L1 2 a^2 (sqrt(1 + s/a^2) - 1). (Ceres's definitions.) */
typedef enum mocap_loss_type {
  MOCAP_LOSS_NONE = 0,
  MOCAP_LOSS_HUBER,
  MOCAP_LOSS_CAUCHY,
  MOCAP_LOSS_SOFT_L1
} mocap_loss_type;

typedef struct mocap_loss {
  mocap_loss_type type;
  double scale;
} mocap_loss;

/* rho(s), rho'(s), rho''(s) of a loss. */
MOCAP_API void mocap_loss_eval(const mocap_loss *loss, double s, double rho[3]);

typedef struct mocap_problem mocap_problem;

MOCAP_API int mocap_problem_create(mocap_problem **out);
/* Frees the problem (not the caller's parameter memory or user data). */
MOCAP_API void mocap_problem_destroy(mocap_problem **p);

/* Adds a parameter block of `size` doubles at `values` (a quaternion block has
 * size 4 and must hold a unit quaternion). Returns the block index (>= 0) or a
 * negative status. stage >= 0 or MOCAP_STAGE_NONE. */
MOCAP_API int mocap_problem_add_block(mocap_problem *p, double *values, int size, mocap_block_type type,
                                      int stage);
/* Holds a block constant (1) or frees it (0). */
MOCAP_API int mocap_problem_set_constant(mocap_problem *p, int block, int constant);

/* Adds a cost term over n_blocks blocks (indices into the problem). loss may
 * be NULL for plain least squares. user is passed to fn and is not owned.
 * Returns the term index or a negative status (bad index, duplicate block in
 * one term, sizes beyond the limits above). */
MOCAP_API int mocap_problem_add_residual(mocap_problem *p, mocap_cost_fn fn, void *user, int n_residuals,
                                         int n_blocks, const int *blocks, const mocap_loss *loss);
/* Adds an equality constraint c(x) = 0 of n_residuals rows, same callback. */
MOCAP_API int mocap_problem_add_constraint(mocap_problem *p, mocap_cost_fn fn, void *user, int n_residuals,
                                           int n_blocks, const int *blocks);

/* Sizes. */
MOCAP_API int mocap_problem_num_blocks(const mocap_problem *p);
MOCAP_API int mocap_problem_num_residual_blocks(const mocap_problem *p);
MOCAP_API int mocap_problem_num_constraint_blocks(const mocap_problem *p);
/* Scalar counts: tangent dimension of the free blocks, residual rows,
 * constraint rows. */
MOCAP_API size_t mocap_problem_num_variables(const mocap_problem *p);
MOCAP_API size_t mocap_problem_num_residuals(const mocap_problem *p);
MOCAP_API size_t mocap_problem_num_constraints(const mocap_problem *p);

/* Block introspection (for solvers and bridges). */
typedef struct mocap_block_info {
  double *values;
  int size;            /* ambient size */
  int tangent_size;    /* 3 for quaternions */
  mocap_block_type type;
  int stage;
  int constant;
} mocap_block_info;
MOCAP_API int mocap_problem_block_info(const mocap_problem *p, int block, mocap_block_info *info);

typedef struct mocap_term_info {
  mocap_cost_fn fn;
  void *user;
  int n_residuals;
  int n_blocks;
  const int *blocks;   /* valid until the problem changes */
  mocap_loss loss;     /* NONE for constraints */
} mocap_term_info;
MOCAP_API int mocap_problem_residual_info(const mocap_problem *p, int term, mocap_term_info *info);
MOCAP_API int mocap_problem_constraint_info(const mocap_problem *p, int term, mocap_term_info *info);

/* Evaluates at the current values: cost = 1/2 sum rho(|r|^2) and the largest
 * absolute constraint value (either may be NULL). Returns MOCAP_OK, MOCAP_NAN
 * if a value is not finite, or MOCAP_E_INVALID if a callback failed. */
MOCAP_API int mocap_problem_evaluate(const mocap_problem *p, double *cost, double *max_violation);

/* ---- Jacobian checking (for the library's terms and for users' own) ---- */

/* Default relative step and tolerance of the checker. */
#define MOCAP_CHECK_REL_STEP 1e-6
#define MOCAP_CHECK_TOL 1e-6
/* rel_step <= 0 (e.g. MOCAP_CHECK_STEP_AUTO) chooses the step per term: the
 * term is checked at MOCAP_CHECK_REL_STEP and, when it misses
 * MOCAP_CHECK_TOL there, again at MOCAP_CHECK_AUTO_FACTOR times that step;
 * the smaller error counts. Round-off in a central difference grows like
 * eps |r| / h, so a small entry next to large ones in a heavily weighted row
 * can miss the tolerance at the small step although the Jacobian is right; a
 * wrong Jacobian misses it at both. `mocap check-jacobians` uses the same
 * rule (docs/custom_terms.md). */
#define MOCAP_CHECK_STEP_AUTO 0.0
#define MOCAP_CHECK_AUTO_FACTOR 10.0

typedef struct mocap_check_result {
  double max_rel_error;    /* over all blocks and entries */
  int worst_block;         /* the term's block index of the worst entry */
  int worst_row, worst_col;
  double analytic, numeric;/* the worst entry */
} mocap_check_result;

/* Checks one cost callback at a point: the analytic Jacobian (mapped to the
 * tangent space for quaternion blocks) against central differences along the
 * tangent directions, step h = rel_step * max(1, |x_j|) (rel_step <= 0: the
 * automatic step above). The relative error of an entry is
 * |a - n| / max(1, |a|, |n|). sizes[i] and types[i] describe params[i].
 * Returns MOCAP_OK (compare result.max_rel_error with your tolerance), or
 * MOCAP_E_INVALID if the callback failed. */
MOCAP_API int mocap_check_cost(mocap_cost_fn fn, void *user, int n_residuals, int n_blocks, const int *sizes,
                               const mocap_block_type *types, double **params, double rel_step,
                               mocap_check_result *result);

/* Checks every residual and constraint block of a problem at its current
 * values, each with the step rule of mocap_check_cost; result holds the
 * worst one and *worst_term its index (residual terms first, then
 * constraints numbered after them). */
MOCAP_API int mocap_problem_check_jacobians(const mocap_problem *p, double rel_step, mocap_check_result *result,
                                            int *worst_term);

MOCAP_END_DECLS

#endif
