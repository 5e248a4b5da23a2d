/* kkt_cholmod.h (internal): the CHOLMOD back end's state, shared by its
 * symbolic part (kkt_pattern.c: K's pattern, the term maps, the ordering and
 * the analysis, at create) and its numeric part (kkt_cholmod.c: assembly,
 * factorisation, solve; the backend.h interface). */
#ifndef MOCAP__GN_KKT_CHOLMOD_H
#define MOCAP__GN_KKT_CHOLMOD_H

#include <suitesparse/cholmod.h>

#include "solvers/gn/backend.h"

typedef struct mocap__kkt_cholmod mocap__kkt_cholmod;
struct mocap__kkt_cholmod {
  double eps_dual; /* the dual shift of the last factorisation */
  const mocap_problem *p;
  const mocap__layout *L;
  size_t n_var, n_con, n;
  cholmod_common cc;
  int cc_started;
  cholmod_sparse *K;        /* K in the layout's order; values refilled */
  cholmod_sparse *Kperm;    /* P K P^T, what CHOLMOD factorises */
  cholmod_factor *F;        /* of Kperm, in the natural ordering */
  double *y;                /* length n: right-hand side / solution of F */
  int *Kp;                  /* K->p */
  double *Kx;               /* K->x */
  int *pinv;                /* layout index -> permuted index */
  int *newpos;              /* K->x position -> Kperm->x position */
  /* Per residual term: nb * nb rowpos entries at res_map_at[t]; entry
   * [i * nb + j] is the position of block i inside the columns of block j when
   * var_off(i) <= var_off(j), else -1. Per constraint term: nb entries at
   * con_map_at[t], the position of block i in its rows' columns (-1 if
   * constant). */
  int *res_map;
  size_t *res_map_at;        /* residual terms, then constraint terms (n_res + t) */
  double *nucur;             /* n_con: the multipliers of the constraint curvature (set_multipliers) */
  int curv;                  /* add the constraint curvature to H */
  mocap__curv_gate *gate;    /* which terms' curvature (policy.h) */
  int *con_map;
  size_t *con_map_at;
  double *J;                /* tangent Jacobians of one term, block after block */
  double *JT;               /* the same, each block column-major */
  double *scratch;          /* for mocap__term_eval */
  double *r;                /* residuals of one term */
  double *rhs, *sol, *res;  /* length n */
  double *grad, *pscratch;  /* pd_norm's workspace (layout.h) */
  double reg;               /* the damping of the last factorisation */
  double an;                /* max |A_ij| of the last assembly */
  int factored;             /* a factorisation waits for its step */
  mocap__pivot_failure failure;
  double t_asm, t_lin;
};

/* Everything create derives from the problem's structure: K's pattern, the
 * block maps, the fill-reducing ordering and the symbolic analysis, and the
 * per-term buffers sized from it (k->p, k->L and the sizes set; CHOLMOD
 * started). */
int mocap__kkt_symbolic(mocap__kkt_cholmod *k);

#endif
