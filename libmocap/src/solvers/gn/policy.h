/* policy.h (internal): the Gauss-Newton solver's rules for what the back end
 * is asked to do (docs/solver.md, "The policy"). Every number comes from
 * mocap_gn_options.
 *
 * - The damping: the Levenberg damping mu starts at opt.damping; a
 *   factorisation that fails is repeated with mu raised by
 *   opt.damping_increase (from at least opt.damping_floor) up to
 *   opt.max_damping; before each factorisation at a trial point mu is
 *   lowered by opt.damping_decrease, back to opt.damping. A Riccati stage
 *   whose coupled pivot fails is damped on its own first (the stage_pivot
 *   hook of backend.h, mocap__policy_stage_pivot), with the same increase,
 *   floor and cap.
 * - The curvature gates: the constraint curvature is added once the
 *   multipliers have settled (the last step changed them by at most
 *   opt.curvature_settled of their size), not after a refused full step
 *   until they settle again, and never for a term whose curvature is weak
 *   next to the cost's in its blocks (below opt.curvature_weak at its first
 *   evaluation: the curvature gate, mocap__curv_gate).
 * - Where to factorise: the next iteration's factorisation is made at the
 *   line search's first trial point, except when the convergence looks
 *   about to end there, and except after a step accepted with its
 *   second-order correction (the next full step along a curved valley would
 *   be refused again, and its factorisation thrown away).
 *
 * A globalisation that replaces these (a trust region, Levenberg-Marquardt
 * on the merit function) replaces this module; the back ends only take a
 * damping and report failures. */
#ifndef MOCAP__GN_POLICY_H
#define MOCAP__GN_POLICY_H

#include <stddef.h>

#include "mocap/gn.h"
#include "problem/problem_internal.h"

struct mocap__backend;

/* ---- the curvature gate: which constraint terms' curvature is added ----
 * Per constraint term: the blocks found to enter linearly (differenced no
 * more, problem_internal.h), whether its curvature is added at all (decided
 * at its first evaluation), and whether the last factorisation added it
 * (what a chunk's re-factorisation repeats). */
typedef struct mocap__curv_gate mocap__curv_gate;

int mocap__curv_gate_create(size_t n_terms, double weak_ratio, mocap__curv_gate **out);
void mocap__curv_gate_destroy(mocap__curv_gate **g);
/* A new factorisation begins: no term's curvature added yet. */
void mocap__curv_gate_begin(mocap__curv_gate *g);
/* 0 when term c's curvature is never added (found weak), so a back end
 * need not gather anything for it. */
int mocap__curv_gate_open(const mocap__curv_gate *g, size_t c);
/* The curvature of constraint term c (index into p->con) at multipliers nu
 * (its rows) as the gate allows it: n > 0 with K (n x n, row-major, over the
 * term's free tangent coordinates in term order) to add, 0 when nothing is
 * added, -1 if an evaluation failed. At the term's first evaluation it is
 * found weak, and then never added (not even this once), when no diagonal
 * entry of K is at least weak_ratio of hdiag's (the cost's Gauss-Newton
 * diagonal at the same coordinates; read then only, may be NULL later): a
 * plain Gauss-Newton step errs there by about that ratio anyway, and the
 * differences would cost an assembly's worth of callbacks for nothing. */
int mocap__curv_gate_eval(mocap__curv_gate *g, const mocap_problem *p, size_t c, const double *nu, double *K,
                          const double *hdiag);
/* Term c's curvature again if the last factorisation added it (the same
 * operations on the same values: the same K), else 0. */
int mocap__curv_gate_repeat(const mocap__curv_gate *g, const mocap_problem *p, size_t c, const double *nu, double *K);
/* The terms whose curvature was added since mocap__curv_gate_begin. */
size_t mocap__curv_gate_added(const mocap__curv_gate *g);

/* ---- the damping of one stage (the back end's stage_pivot hook) ----
 * user: the const mocap_gn_options * (NULL: the defaults). The next damping
 * of a stage whose coupled pivot failed: increase x *delta, or from 0
 * max(increase x reg, floor); 0 (fail) once it would pass max_damping. */
int mocap__policy_stage_pivot(void *user, int stage, double reg, double *delta);

/* ---- the policy of one solve ---- */
typedef struct mocap__policy {
  const mocap_gn_options *opt;
  double mu;             /* the Levenberg damping now */
  int curv_on;           /* add the constraint curvature: the multipliers have settled */
  int soc_expected;      /* the last step was accepted with its second-order correction */
  double prev_step;      /* the largest component of the last full step (0: none yet) */
  double fact_mu;        /* the last successful factorisation: its damping, */
  int fact_curv;         /* ... whether it had some constraint's curvature, */
  int fact_stages;       /* ... and its stages with a damping of their own */
  mocap__curv_gate *gate;
} mocap__policy;

/* n_con_terms: the problem's constraint terms (the gate's size). */
int mocap__policy_init(mocap__policy *pol, const mocap_gn_options *opt, size_t n_con_terms);
void mocap__policy_free(mocap__policy *pol);

/* A factorisation at the current values, with the curvature of the
 * multipliers nu when the curvature is on (else none) and the residual
 * override e (may be NULL): when it fails, the damping of every stage is
 * raised (opt.damping_increase, at least opt.damping_floor) and it is
 * repeated, up to opt.max_damping. Records the damping, curvature and stage
 * damping of a successful one. */
int mocap__policy_factor(mocap__policy *pol, struct mocap__backend *be, const double *nu, const double *e,
                         double *cost, double *max_violation);
/* The damping raised for a singular factorisation is lowered again
 * (x opt.damping_decrease per trial point, down to opt.damping). */
void mocap__policy_decay(mocap__policy *pol);
/* After a step with multipliers nu_new from nu (n rows): the curvature is
 * on when they have settled (and opt.constraint_curvature). */
void mocap__policy_multipliers(mocap__policy *pol, const double *nu, const double *nu_new, size_t n);
/* Before the line search of a full step whose largest component is step:
 * whether its first trial point is factorised (else only evaluated). */
int mocap__policy_factor_trial(mocap__policy *pol, double step);
/* A step was accepted with step size s, corrected or not. */
void mocap__policy_accepted(mocap__policy *pol, double s, int corrected);

#endif
