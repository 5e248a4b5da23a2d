/* policy.c: the Gauss-Newton solver's damping, penalty and curvature rules
 * (policy.h, docs/solver.md "The globalisation"). */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "core/util.h"
#include "solvers/gn/backend.h"
#include "solvers/gn/policy.h"

/* ---- the curvature gate ---- */

enum { GATE_NEW = 0, GATE_ADDED = 1, GATE_WEAK = 2 };

typedef struct {
  unsigned linear;     /* blocks that enter linearly (MOCAP__CURVATURE_PROBE: not yet probed) */
  unsigned char next;  /* GATE_NEW, GATE_ADDED (strong: added), GATE_WEAK (never added) */
  unsigned char used;  /* added by the factorisation since the last begin */
} gate_term;

struct mocap__curv_gate {
  size_t n;
  double weak;
  gate_term *t;
};

int mocap__curv_gate_create(size_t n_terms, double weak_ratio, mocap__curv_gate **out) {
  *out = NULL;
  mocap__curv_gate *g = mocap__calloc(1, sizeof *g);
  if (!g) return MOCAP_E_NOMEM;
  g->t = mocap__calloc(n_terms + 1, sizeof *g->t);
  if (!g->t) {
    mocap__free(g);
    return MOCAP_E_NOMEM;
  }
  g->n = n_terms;
  g->weak = weak_ratio;
  for (size_t c = 0; c < n_terms; ++c) g->t[c].linear = MOCAP__CURVATURE_PROBE;
  *out = g;
  return MOCAP_OK;
}

void mocap__curv_gate_destroy(mocap__curv_gate **g) {
  if (!g || !*g) return;
  mocap__free((*g)->t);
  mocap__free(*g);
  *g = NULL;
}

void mocap__curv_gate_begin(mocap__curv_gate *g) {
  for (size_t c = 0; c < g->n; ++c) g->t[c].used = 0;
}

int mocap__curv_gate_open(const mocap__curv_gate *g, size_t c) { return g->t[c].next != GATE_WEAK; }

int mocap__curv_gate_eval(mocap__curv_gate *g, const mocap_problem *p, size_t c, const double *nu, double *K,
                          const double *hdiag) {
  gate_term *s = &g->t[c];
  if (s->next == GATE_WEAK) return 0;
  const int n = mocap__term_curvature(p, &p->con[c], nu, K, &s->linear);
  if (n > 0 && s->next == GATE_NEW) {
    double ratio = 0.0;
    for (int i = 0; i < n; ++i) {
      const double kd = fabs(K[i * n + i]), hd = hdiag ? hdiag[i] : 0.0;
      if (kd > 0.0) ratio = fmax(ratio, hd > 0.0 ? kd / hd : INFINITY);
    }
    s->next = ratio >= g->weak ? GATE_ADDED : GATE_WEAK;
    if (s->next == GATE_WEAK) return 0; /* a weak term is never added, not even this once */
  }
  if (n > 0) s->used = 1; /* only this term's state: the back end's threads evaluate other terms */
  return n;
}

int mocap__curv_gate_repeat(const mocap__curv_gate *g, const mocap_problem *p, size_t c, const double *nu, double *K) {
  const gate_term *s = &g->t[c];
  if (!s->used) return 0;
  unsigned linear = s->linear;
  return mocap__term_curvature(p, &p->con[c], nu, K, &linear);
}

size_t mocap__curv_gate_added(const mocap__curv_gate *g) {
  size_t n = 0;
  for (size_t c = 0; c < g->n; ++c) n += g->t[c].used;
  return n;
}

/* ---- the policy ---- */

int mocap__policy_init(mocap__policy *pol, const mocap_gn_options *opt, size_t n_con_terms) {
  memset(pol, 0, sizeof *pol);
  pol->opt = opt;
  pol->mu = opt->damping;
  pol->grow = opt->damping_increase;
  return mocap__curv_gate_create(n_con_terms, opt->curvature_weak, &pol->gate);
}

void mocap__policy_free(mocap__policy *pol) { mocap__curv_gate_destroy(&pol->gate); }

void mocap__policy_raise(mocap__policy *pol) {
  if (!(pol->mu > 0.0)) {
    pol->mu = pol->opt->damping_floor;
    return;
  }
  pol->mu *= pol->grow;
  pol->grow *= 2.0;
}

void mocap__policy_gain(mocap__policy *pol, double rho) {
  const double t = 2.0 * rho - 1.0;
  pol->mu = fmax(pol->opt->damping, pol->mu * fmax(pol->opt->damping_decrease, 1.0 - t * t * t));
  pol->grow = pol->opt->damping_increase;
}

void mocap__policy_penalty(mocap__policy *pol, double gdx, double dwd, double cnorm, double nu_norm) {
  if (cnorm > 0.0) {
    const double need = (gdx + 0.5 * fmax(dwd, 0.0)) / ((1.0 - MOCAP__PENALTY_RHO) * cnorm);
    if (need > pol->sigma_rule) pol->sigma_rule = need;
  }
  pol->sigma = fmax(pol->sigma_rule, nu_norm);
}

int mocap__policy_factor(mocap__policy *pol, mocap__backend *be, const double *nu, const double *e, double *cost,
                         double *viol) {
  const int mult = pol->curv_on && nu;
  mocap__backend_set_multipliers(be, mult ? nu : NULL);
  int st = mocap__backend_factor(be, pol->mu, e, cost, viol);
  while (st == MOCAP_SINGULAR && pol->mu < pol->opt->max_damping) {
    mocap__policy_raise(pol);
    st = mocap__backend_factor(be, pol->mu, e, cost, viol);
  }
  if (st == MOCAP_OK) {
    mocap__backend_stats bs;
    mocap__backend_stats_of(be, &bs);
    pol->fact_mu = pol->mu;
    pol->fact_mult = mult;
    pol->fact_curv = bs.curvature_terms > 0;
  }
  return st;
}

void mocap__policy_multipliers(mocap__policy *pol, const double *nu, const double *nu_new, size_t n) {
  if (!pol->opt->constraint_curvature) return;
  double dn = 0.0, nm = 0.0;
  for (size_t i = 0; i < n; ++i) {
    dn = fmax(dn, fabs(nu_new[i] - nu[i]));
    nm = fmax(nm, fabs(nu_new[i]));
  }
  pol->curv_on = nm > 0.0 && dn <= pol->opt->curvature_settled * nm;
}
