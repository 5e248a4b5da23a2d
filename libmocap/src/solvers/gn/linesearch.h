/* linesearch.h (internal): the Gauss-Newton solver's merit-function line
 * search on the primal-dual residual, its second-order correction, and the
 * manifold update x [+] s dx (docs/solver.md, steps 3-4). */
#ifndef MOCAP__GN_LINESEARCH_H
#define MOCAP__GN_LINESEARCH_H

#include <stddef.h>

#include "mocap/gn.h"
#include "solvers/gn/backend.h"
#include "solvers/gn/layout.h"
#include "solvers/gn/policy.h"

/* The driver's workspace, allocated once per solve. */
typedef struct mocap__gn_ws {
  mocap_problem *p;
  const mocap__layout *L;
  double *grad;      /* n_var */
  double *scratch;   /* one term's evaluation (mocap__layout_term_scratch) */
  double *save;      /* ambient values of all blocks at the start of a step */
  size_t *save_off;  /* per block offset into save */
  size_t n_amb, n_scratch;
  /* The second-order correction (NULL when off): the stacked residual
   * remainder e (layout.h), the correction and its multipliers. */
  int use_soc;
  double *soc_e, *soc_dx, *soc_nu;
  double time_eval_s; /* evaluations of r_pd outside an assembly */
} mocap__gn_ws;

/* soc: try the second-order correction (off when a term has a robust loss:
 * the remainder is that of the plain residuals). */
int mocap__gn_ws_init(mocap__gn_ws *w, mocap_problem *p, const mocap__layout *L, int soc);
void mocap__gn_ws_free(mocap__gn_ws *w);
size_t mocap__gn_ws_bytes(const mocap__gn_ws *w);

/* Saves every block's values (the start of a step). */
void mocap__gn_save(mocap__gn_ws *w);
/* x = x_saved [+] s dx on every free block. */
void mocap__gn_retract(mocap__gn_ws *w, const double *dx, double s);
/* The largest component of a step, and the largest rotation of a free
 * quaternion block (INFINITY without one: the rotation test never applies). */
void mocap__gn_step_norms(const mocap_problem *p, const mocap__layout *L, const double *dx, double *step, double *rstep);
/* |r_pd(x, nu)| with the cost and largest |c| at the current values, term
 * by term (no factorisation). */
int mocap__gn_pd_norm(mocap__gn_ws *w, const double *nu, double *pd, double *cost, double *viol);

/* What the line search found. */
typedef struct mocap__ls_result {
  int accepted;      /* a point that decreased |r_pd| by the Armijo factor */
  int corrected;     /* ... the full step with its second-order correction */
  int have_factor;   /* the back end holds a factorisation at the accepted point */
  double s;          /* its step size */
  double pd, cost, max_violation; /* there */
} mocap__ls_result;

/* Backtracking on |r_pd| (Boyd & Vandenberghe, algorithm 10.2) from the
 * current point x (saved here) with multipliers nu along (dx, nu_new - nu):
 * x [+] s dx, nu + s (nu_new - nu) for s = 1, beta, beta^2, ... until
 * |r_pd| <= (1 - alpha s) pd; a refused full step is retried with its
 * second-order correction first (then dx becomes the corrected step and
 * step, rstep its norms). The first trial point is factorised for the next
 * iteration when the policy says so. Leaves the accepted point in the
 * blocks and its multipliers in nu_try, or the start point when none was
 * accepted. *factorisations and *corrections count what it did. */
void mocap__linesearch(mocap__gn_ws *w, mocap__policy *pol, mocap__backend *be, double *dx, double *step,
                       double *rstep, const double *nu, const double *nu_new, double *nu_try, double pd,
                       int *factorisations, int *corrections, mocap__ls_result *out);

#endif
