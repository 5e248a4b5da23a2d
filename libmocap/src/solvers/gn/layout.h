/* layout.h (internal): the Gauss-Newton solver's variable and multiplier
 * numbering, shared by its linear-algebra back ends. Free blocks get tangent
 * offsets in the order they were added; constraint terms get row offsets in
 * the order they were added. */
#ifndef MOCAP__GN_LAYOUT_H
#define MOCAP__GN_LAYOUT_H

#include <stddef.h>
#include "problem/problem_internal.h"

typedef struct mocap__layout {
  int *var_off;      /* per block: offset into dx, or -1 for a constant block */
  size_t n_var;      /* total tangent dimension of the free blocks */
  size_t *con_off;   /* per constraint term: first row in nu / c */
  size_t n_con;      /* total constraint rows */
} mocap__layout;

int mocap__layout_init(mocap__layout *L, const mocap_problem *p);
void mocap__layout_free(mocap__layout *L);

/* The general sparse back end (CHOLMOD). Assembles at the problem's current
 * values the Gauss-Newton model H = J^T J (robust losses by the IRLS rescaling
 * of problem_internal.h), g = J^T r, the constraint Jacobian A and values c,
 * and solves the regularised KKT system
 *   [H + reg I   A^T   ] [dx]     [g]
 *   [A          -eps I ] [nu] = - [c]
 * by a sparse LDL^T factorisation, followed by iterative refinement against
 * the unregularised system (eps = MOCAP__KKT_EPS). The sparsity pattern is
 * analysed once, at create; solve reuses it. Also returns the cost
 * 1/2 sum rho(|r|^2) and the largest |c| at the current values. */
#define MOCAP__KKT_EPS 1e-10
typedef struct mocap__kkt_cholmod mocap__kkt_cholmod;
int mocap__kkt_cholmod_create(const mocap_problem *p, const mocap__layout *L, mocap__kkt_cholmod **out);
int mocap__kkt_cholmod_solve(mocap__kkt_cholmod *k, double reg, double *dx, double *nu, double *cost,
                             double *max_violation);
/* The multipliers (n_con, copied) whose constraint curvature sum nu_a
 * grad^2 c_a the next solves add to H, as the Riccati back end does
 * (riccati.h); NULL: none (plain Gauss-Newton). */
void mocap__kkt_cholmod_set_multipliers(mocap__kkt_cholmod *k, const double *nu);
/* The constraint terms whose curvature the last solve added. */
size_t mocap__kkt_cholmod_curvature_terms(const mocap__kkt_cholmod *k);
void mocap__kkt_cholmod_destroy(mocap__kkt_cholmod **k);

#endif
