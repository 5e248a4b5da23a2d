/* linesearch.h (internal): the Gauss-Newton solver's step acceptance on
 * the merit function (the gain ratio of the Levenberg-Marquardt damping),
 * the second-order correction, the backtracking safeguard, and the manifold
 * update x [+] s dx (docs/solver.md, "The globalisation"). */
#ifndef MOCAP__GN_LINESEARCH_H
#define MOCAP__GN_LINESEARCH_H

#include <stddef.h>

#include "mocap/gn.h"
#include "solvers/gn/backend.h"
#include "solvers/gn/layout.h"
#include "solvers/gn/policy.h"

/* A trial point whose merit function changed by at most this share of it,
 * where the model predicted no more either, counts as the model predicted:
 * the sums of many terms are not exact to fewer digits. */
#define MOCAP__MERIT_ROUNDING 1e-12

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
  double *soc_e, *soc_dx, *soc_nu, *ext; /* ext: the corrected step */
  double time_eval_s; /* evaluations of r_pd outside an assembly */
} mocap__gn_ws;

/* soc: try the second-order correction (off when a term has a robust loss:
 * the remainder is that of the plain residuals). */
int mocap__gn_ws_init(mocap__gn_ws *w, mocap_problem *p, const mocap__layout *L, int soc);
void mocap__gn_ws_free(mocap__gn_ws *w);
size_t mocap__gn_ws_bytes(const mocap__gn_ws *w);

/* Saves every block's values (the start of a step). */
void mocap__gn_save(mocap__gn_ws *w);
/* Every block's values into buf (n_amb doubles, the layout of save), or from
 * it (from = 1), exactly. */
void mocap__gn_values(mocap__gn_ws *w, double *buf, int from);
/* x = x_saved [+] s dx on every free block. */
void mocap__gn_retract(mocap__gn_ws *w, const double *dx, double s);
/* The largest component of a step, and the largest rotation of a free
 * quaternion block (INFINITY without one: the rotation test never applies). */
void mocap__gn_step_norms(const mocap_problem *p, const mocap__layout *L, const double *dx, double *step, double *rstep);
/* |r_pd(x, nu)| with the cost and largest |c| at the current values, term
 * by term (no factorisation). */
int mocap__gn_pd_norm(mocap__gn_ws *w, const double *nu, double *pd, double *cost, double *viol);

/* The model of the merit function phi = f + sigma |c| at the current
 * point for the step (dx, nu_new) of a factorisation with damping mu
 * (docs/solver.md, "The globalisation"). */
typedef struct mocap__ls_model {
  double cost, con_sq; /* f and |c|^2 at the current point */
  double gdx, uc;      /* g^T dx and nu_new^T c there (the back end's model) */
  double dx_sq;        /* |dx|^2 */
  double mu;           /* the damping of the step's factorisation */
} mocap__ls_model;

/* What the search found. */
typedef struct mocap__ls_result {
  int accepted;      /* a point that decreased the merit function enough */
  int full;          /* ... the full step (corrected or not) */
  int corrected;     /* ... with its second-order correction */
  double s;          /* its step size (0: none accepted) */
  double rho;        /* the gain ratio of the accepted full step */
  double pred;       /* the model's decrease of the merit function for the full step */
  double cost, con_sq, max_violation; /* at the accepted point */
} mocap__ls_result;

/* From the current point x (saved here) with multipliers nu along
 * (dx, nu_new - nu): the merit function phi = f + sigma |c|_2 (sigma from
 * the policy, raised here when the step needs it) at the full step
 * x [+] dx, accepted when its gain ratio (actual over predicted decrease)
 * is at least opt.armijo; a refused full step is retried with its
 * second-order correction (then dx becomes the corrected step and step,
 * rstep its norms), as is an accepted one whose ratio is below
 * opt.correction_below (the corrected step kept when its ratio is higher);
 * a refused step is then backtracked, s = beta, beta^2, ..., until
 * phi(x [+] s dx) <= phi(x) + armijo s D phi (the directional derivative).
 * Trial points are evaluated, never factorised (only the correction
 * factorises, at x). Leaves the accepted point in the blocks and its
 * multipliers in nu_try, or the start point when none was accepted.
 * *factorisations and *corrections count what it did. */
void mocap__linesearch(mocap__gn_ws *w, mocap__policy *pol, mocap__backend *be, double *dx, double *step,
                       double *rstep, const double *nu, const double *nu_new, double *nu_try,
                       const mocap__ls_model *m, int *factorisations, int *corrections, mocap__ls_result *out);

#endif
