/* layout.h (internal): the Gauss-Newton solver's variable and multiplier
 * numbering, shared by the driver and its linear-algebra back ends. Free
 * blocks get tangent offsets in the order they were added; constraint terms
 * get row offsets in the order they were added. The stacked residual vector
 * of a residual override (backend.h) holds every residual term's rows, in
 * term order (res_off), then every constraint term's (n_res_rows + con_off). */
#ifndef MOCAP__GN_LAYOUT_H
#define MOCAP__GN_LAYOUT_H

#include <stddef.h>
#include "problem/problem_internal.h"

typedef struct mocap__layout {
  int *var_off;      /* per block: offset into dx, or -1 for a constant block */
  size_t n_var;      /* total tangent dimension of the free blocks */
  size_t *con_off;   /* per constraint term: first row in nu / c */
  size_t n_con;      /* total constraint rows */
  size_t *res_off;   /* per residual term: first row in the stacked residuals */
  size_t n_res_rows; /* total residual rows */
} mocap__layout;

int mocap__layout_init(mocap__layout *L, const mocap_problem *p);
void mocap__layout_free(mocap__layout *L);

/* The rows of term n (residual terms first, then constraint terms, as in
 * mocap__term_at) in a stacked residual vector e. */
static inline const double *mocap__layout_rows(const mocap__layout *L, const mocap_problem *p, const double *e,
                                               size_t n) {
  return n < p->n_res ? e + L->res_off[n] : e + L->n_res_rows + L->con_off[n - p->n_res];
}

/* Term n of the problem: residual terms first, then constraint terms. */
static inline const mocap__term *mocap__term_at(const mocap_problem *p, size_t n) {
  return n < p->n_res ? &p->res[n] : &p->con[n - p->n_res];
}

/* Doubles of scratch one term's evaluation needs at the most
 * (mocap__term_eval_free with its Jacobians and scratch in one array). */
size_t mocap__layout_term_scratch(const mocap_problem *p);

/* |r_pd(x, nu)| = |(J^T r + A^T nu, c)| at the problem's current values,
 * term by term, with the cost 1/2 sum rho(|r|^2) and the largest |c|
 * (cost, viol may be NULL). grad: n_var doubles, scratch:
 * mocap__layout_term_scratch doubles. MOCAP_NAN when not finite. */
int mocap__pd_norm_terms(const mocap_problem *p, const mocap__layout *L, const double *nu, double *grad,
                         double *scratch, double *pd, double *cost, double *viol);

#endif
