/* problem_internal.h: the problem's storage, shared by the solvers (gn, ceres
 * bridge) and the checker. Only solvers and problem/ include this. */
#ifndef MOCAP__PROBLEM_INTERNAL_H
#define MOCAP__PROBLEM_INTERNAL_H

#include "mocap/problem.h"

typedef struct mocap__block {
  double *values;
  int size, tsize;           /* ambient and tangent size */
  mocap_block_type type;
  int stage;
  int constant;
} mocap__block;

typedef struct mocap__term {
  mocap_cost_fn fn;
  void *user;
  int n_res;
  int n_blocks;
  size_t blocks_at;          /* offset into problem->term_blocks */
  mocap_loss loss;
} mocap__term;

struct mocap_problem {
  mocap__block *blocks;
  size_t n_blocks, cap_blocks;
  mocap__term *res, *con;
  size_t n_res, cap_res, n_con, cap_con;
  int *term_blocks;          /* block indices of all terms, pooled */
  size_t n_term_blocks, cap_term_blocks;
  size_t rows_res, rows_con; /* scalar counts */
};

static inline const int *mocap__term_blocks(const mocap_problem *p, const mocap__term *t) {
  return p->term_blocks + t->blocks_at;
}

/* Evaluates one term: residuals r (n_res) and, if J_tan != NULL, the tangent
 * Jacobian of each non-constant block into J_tan[i] (n_res x tsize,
 * row-major; entries of constant blocks are left untouched and may be NULL).
 * scratch must hold n_res * MOCAP_PROBLEM_MAX_BLOCK_SIZE doubles. Returns 1 on
 * success. Robust losses are NOT applied here. */
int mocap__term_eval(const mocap_problem *p, const mocap__term *t, double *r, double **J_tan, double *scratch);

/* Evaluates term t with the tangent Jacobians of its free blocks laid out one
 * after another in jmem: J[i] points there (NULL for a constant block) and
 * cols[i] is block i's tangent size. scratch is as for mocap__term_eval, or
 * NULL to use the space in jmem after the Jacobians; *used (if non-NULL)
 * gets the doubles of jmem the Jacobians took. The one place the solvers'
 * back ends set up a term's Jacobian storage. Returns 1 on success. */
int mocap__term_eval_free(const mocap_problem *p, const mocap__term *t, double *r, double **J, int *cols,
                          double *jmem, double *scratch, size_t *used);

/* The curvature of a constraint term: K = the tangent Hessian of nu^T c(x)
 * at the current values, over the term's free blocks in term order (n = the
 * sum of their tangent sizes, at most MOCAP__CURVATURE_MAX; K is n x n,
 * row-major, symmetric), by forward differences of the Jacobian's transpose
 * times nu: column a of K is (J(x [+] h e_a)^T nu - J(x)^T nu) / h, h =
 * MOCAP__CURVATURE_STEP, then K = (K + K^T) / 2. On the quaternion manifold
 * (right perturbation) the differenced product also holds -1/2 [J^T nu]x,
 * an antisymmetric part that the symmetrisation removes, so K is the
 * Riemannian Hessian's approximation that Newton's method on the KKT
 * conditions needs (Nocedal & Wright sec. 18.1). Each block's values are
 * perturbed in place and restored bit for bit.
 * linear (may be NULL): bit i set = the term's block i enters linearly (its
 * Jacobian does not depend on it), so its columns are zero and are not
 * differenced. When *linear is MOCAP__CURVATURE_PROBE, every block is
 * differenced and *linear is set to the Euclidean blocks whose columns came
 * out exactly zero (the joint constraints' positions): a probe at the first
 * evaluation that later ones trust, which halves their cost for the joints.
 * (Which terms' curvature a solver adds is the solver's business: the gn
 * solver's policy, solvers/gn/policy.h.)
 * Returns n (0: nothing to add: a term too large or nu zero), or -1 if an
 * evaluation failed. */
#define MOCAP__CURVATURE_MAX 48
#define MOCAP__CURVATURE_STEP 1e-6
#define MOCAP__CURVATURE_PROBE 0x80000000u
int mocap__term_curvature(const mocap_problem *p, const mocap__term *t, const double *nu, double *K, unsigned *linear);

/* Applies a robust loss to a residual and its Jacobian rows in place, by the
 * square-root-of-rho' rescaling (IRLS form, rho'' ignored), and returns
 * rho(|r|^2). */
double mocap__loss_apply(const mocap_loss *loss, double *r, int n, double **J, const int *cols, int n_blocks);

#endif
