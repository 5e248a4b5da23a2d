/* policy.h (internal): the Gauss-Newton solver's globalisation rules, what
 * the back end is asked to do (docs/solver.md, "The globalisation"). Every
 * number comes from mocap_gn_options or is a named constant below.
 *
 * - The Levenberg-Marquardt damping mu: it starts at opt.damping; after a
 *   full step it follows the step's gain ratio (the actual over the
 *   predicted decrease of the merit function, linesearch.c), down to
 *   opt.damping; a refused step or a singular factorisation raises it by a
 *   factor that starts at opt.damping_increase and doubles per raise, up to
 *   opt.max_damping (Nielsen 1999; Madsen, Nielsen & Tingleff 2004, 3.2).
 * - The merit function's penalty weight sigma: what the step needs.
 * - The constraint curvature: added once the multipliers have settled (the
 *   last step changed them by at most opt.curvature_settled of their size),
 *   and never for a term whose curvature is weak next to the cost's in its
 *   blocks (below opt.curvature_weak at its first evaluation: the curvature
 *   gate, mocap__curv_gate). */
#ifndef MOCAP__GN_POLICY_H
#define MOCAP__GN_POLICY_H

#include <stddef.h>

#include "mocap/gn.h"
#include "problem/problem_internal.h"

/* The share of the model's predicted decrease of the merit function that the
 * penalty weight guarantees to feasibility (Nocedal & Wright, eq. 18.36). */
#define MOCAP__PENALTY_RHO 0.1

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

/* ---- the policy of one solve ---- */
typedef struct mocap__policy {
  const mocap_gn_options *opt;
  double mu;             /* the Levenberg-Marquardt damping now */
  double grow;           /* the factor of its next raise (doubled per raise, reset by a good step) */
  double sigma;          /* the merit function's penalty weight for the step */
  double sigma_rule;     /* ... what the steps so far needed (non-decreasing) */
  int curv_on;           /* add the constraint curvature: the multipliers have settled */
  double fact_mu;        /* the last successful factorisation: its damping, */
  int fact_curv;         /* ... whether it had some constraint's curvature, */
  int fact_mult;         /* ... and whether it was given the multipliers (the curvature on) */
  mocap__curv_gate *gate;
} mocap__policy;

/* n_con_terms: the problem's constraint terms (the gate's size). */
int mocap__policy_init(mocap__policy *pol, const mocap_gn_options *opt, size_t n_con_terms);
void mocap__policy_free(mocap__policy *pol);

/* A factorisation at the current values with the damping mu, the
 * curvature of the multipliers nu when the curvature is on (else none) and
 * the residual override e (may be NULL): a singular one raises the damping
 * (mocap__policy_raise) and is repeated while it stays below
 * opt.max_damping. Records the damping and the curvature of a successful
 * one. */
int mocap__policy_factor(mocap__policy *pol, struct mocap__backend *be, const double *nu, const double *e,
                         double *cost, double *max_violation);
/* A refused step or a singular factorisation: mu <- mu x grow, grow <-
 * 2 grow (from 0: mu <- opt.damping_floor). */
void mocap__policy_raise(mocap__policy *pol);
/* A full step accepted with the gain ratio rho: mu <- mu max(d, 1 - (2 rho -
 * 1)^3) with d = opt.damping_decrease, not below opt.damping, and grow <-
 * opt.damping_increase. */
void mocap__policy_gain(mocap__policy *pol, double rho);
/* The penalty weight of the merit function f + sigma |c| for a step with
 * g^T dx = gdx and dx^T W dx = dwd from a point with |c| = cnorm, with
 * multipliers of norm nu_norm: at least what the steps so far needed for the
 * model's predicted decrease of the merit function to be at least
 * MOCAP__PENALTY_RHO sigma |c| (Nocedal & Wright, eq. 18.36, with the l2
 * norm; never lowered), and at least |nu_new| (the exact penalty's bound:
 * the constrained minimum is then a minimum of the merit function, and the
 * step a descent direction of it). */
void mocap__policy_penalty(mocap__policy *pol, double gdx, double dwd, double cnorm, double nu_norm);
/* After a step with multipliers nu_new from nu (n rows): the curvature is
 * on when they have settled (and opt.constraint_curvature). */
void mocap__policy_multipliers(mocap__policy *pol, const double *nu, const double *nu_new, size_t n);

#endif
