/* riccati.h (internal): the structured KKT back end (gn.h, docs/solver.md).
 * Same contract as the CHOLMOD back end in layout.h: assemble the
 * Gauss-Newton model at the current values and solve
 *   [H + reg I  A^T] [dx]     [g]
 *   [A          0  ] [nu] = - [c]
 * exactly (no regularisation of the constraint block). */
#ifndef MOCAP__RICCATI_H
#define MOCAP__RICCATI_H

#include "mocap/gn.h"
#include "solvers/gn/layout.h"

typedef struct mocap__kkt_riccati mocap__kkt_riccati;

/* Bytes of stage buffers kept before the back end switches to chunks with
 * checkpoints (riccati.c: every factor is kept when all stages fit; otherwise
 * each step re-factorises all but the last chunk once). */
#define MOCAP__RICCATI_DEFAULT_BUDGET MOCAP_GN_RICCATI_FACTOR_BUDGET

/* MOCAP_E_UNSUPPORTED when the problem lacks the stage structure. */
int mocap__kkt_riccati_create(const mocap_problem *p, const mocap__layout *L, mocap__kkt_riccati **out);
/* The same with a budget for the stage buffers (bytes). */
int mocap__kkt_riccati_create_budget(const mocap_problem *p, const mocap__layout *L, size_t budget,
                                     mocap__kkt_riccati **out);
/* How each stage's local block is eliminated (riccati.c, docs/local_elimination.md):
 * AUTO takes the tree elimination where the stage's local block pattern is a
 * forest and the estimated cost is lower, DENSE always the dense range-space
 * elimination in the problem's block order, TREE the tree elimination
 * wherever the pattern is a forest (tests compare the two). */
enum {
  MOCAP__RICCATI_LOCAL_AUTO = 0,
  MOCAP__RICCATI_LOCAL_DENSE = 1,
  MOCAP__RICCATI_LOCAL_TREE = 2,
  MOCAP__RICCATI_LOCAL_TREE_RS = 3 /* the tree, but constraints by the range-space Schur complement (dense M) */
};
/* The same with a budget and a local elimination mode. */
int mocap__kkt_riccati_create_opts(const mocap_problem *p, const mocap__layout *L, size_t budget, int local_mode,
                                   mocap__kkt_riccati **out);
/* Stages whose local block is eliminated along its tree; *kkt (if not NULL)
 * gets those of them that eliminate the constraints node by node too. */
int mocap__kkt_riccati_tree_stages(const mocap__kkt_riccati *k, int *kkt);
/* Stages per chunk: the number of stages when every factor is kept. */
int mocap__kkt_riccati_chunk(const mocap__kkt_riccati *k);
/* The multipliers (n_con, copied) whose constraint curvature
 * sum nu_a grad^2 c_a the next factorisations add to H (the Hessian of the
 * Lagrangian in the constrained blocks); NULL: none (plain Gauss-Newton). */
void mocap__kkt_riccati_set_multipliers(mocap__kkt_riccati *k, const double *nu);
/* The constraint terms whose curvature the last factorisation added. */
size_t mocap__kkt_riccati_curvature_terms(const mocap__kkt_riccati *k);
/* The stages of the last factorisation whose coupled block needed a damping
 * of its own (factor_stage), and the largest such damping. */
void mocap__kkt_riccati_stage_damping(const mocap__kkt_riccati *k, int *stages, double *max_delta);
/* Assembles H, g, A, c at the current values and factorises; also returns
 * the cost and the largest |c| there. */
int mocap__kkt_riccati_factor(mocap__kkt_riccati *k, double reg, double *cost, double *max_violation);
/* |(J^T r + A^T nu, c)| at the point of the last factorisation. */
int mocap__kkt_riccati_pd_norm(const mocap__kkt_riccati *k, const double *nu, double *pd);
/* Solves with the last factorisation (once per factorisation). */
int mocap__kkt_riccati_step(mocap__kkt_riccati *k, double *dx, double *nu);
/* factor + step. */
int mocap__kkt_riccati_solve(mocap__kkt_riccati *k, double reg, double *dx, double *nu, double *cost,
                             double *max_violation);
/* Seconds spent so far assembling (term evaluations and J^T J) and in the
 * dense factorisations and solves. */
void mocap__kkt_riccati_times(const mocap__kkt_riccati *k, double *assemble_s, double *linear_s);
size_t mocap__kkt_riccati_bytes(const mocap__kkt_riccati *k);
void mocap__kkt_riccati_destroy(mocap__kkt_riccati **k);

#endif
