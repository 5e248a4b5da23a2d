/* linesearch.c: the merit-function line search, the second-order
 * correction and the manifold update (linesearch.h). */
#define _POSIX_C_SOURCE 200809L
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "core/util.h"
#include "mocap/quat.h"
#include "solvers/gn/linesearch.h"

static double now_s(void) {
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

int mocap__gn_ws_init(mocap__gn_ws *w, mocap_problem *p, const mocap__layout *L, int soc) {
  memset(w, 0, sizeof *w);
  w->p = p;
  w->L = L;
  w->n_scratch = mocap__layout_term_scratch(p);
  w->save_off = mocap__malloc((p->n_blocks + 1) * sizeof *w->save_off);
  for (size_t i = 0; w->save_off && i < p->n_blocks; ++i) {
    w->save_off[i] = w->n_amb;
    w->n_amb += (size_t)p->blocks[i].size;
  }
  w->save = mocap__malloc((w->n_amb + 1) * sizeof *w->save);
  w->grad = mocap__malloc((L->n_var + 1) * sizeof *w->grad);
  w->scratch = mocap__malloc((w->n_scratch + 1) * sizeof *w->scratch);
  if (!w->save_off || !w->save || !w->grad || !w->scratch) return MOCAP_E_NOMEM;
  /* The second-order correction needs plain least-squares terms: a robust
   * loss rescales by the residual, which the override replaces. */
  w->use_soc = soc;
  for (size_t n = 0; w->use_soc && n < p->n_res; ++n)
    if (p->res[n].loss.type != MOCAP_LOSS_NONE) w->use_soc = 0;
  if (w->use_soc) {
    w->soc_e = mocap__malloc((L->n_res_rows + L->n_con + 1) * sizeof *w->soc_e);
    w->soc_dx = mocap__malloc((L->n_var + 1) * sizeof *w->soc_dx);
    w->soc_nu = mocap__malloc((L->n_con + 1) * sizeof *w->soc_nu);
    w->ext = mocap__malloc((L->n_var + 1) * sizeof *w->ext);
    if (!w->soc_e || !w->soc_dx || !w->soc_nu || !w->ext) return MOCAP_E_NOMEM;
  }
  return MOCAP_OK;
}

void mocap__gn_ws_free(mocap__gn_ws *w) {
  void *bufs[] = {w->save_off, w->save, w->grad, w->scratch, w->ext, w->soc_e, w->soc_dx, w->soc_nu};
  for (size_t i = 0; i < sizeof bufs / sizeof *bufs; ++i) mocap__free(bufs[i]);
  memset(w, 0, sizeof *w);
}

size_t mocap__gn_ws_bytes(const mocap__gn_ws *w) {
  const mocap__layout *L = w->L;
  return (w->n_amb + L->n_var + w->n_scratch) * sizeof(double) +
         (w->use_soc ? (L->n_res_rows + 2 * L->n_con + 2 * L->n_var) * sizeof(double) : 0);
}

void mocap__gn_values(mocap__gn_ws *w, double *buf, int from) {
  const mocap_problem *p = w->p;
  for (size_t i = 0; i < p->n_blocks; ++i) {
    double *b = buf + w->save_off[i], *v = p->blocks[i].values;
    memcpy(from ? v : b, from ? b : v, (size_t)p->blocks[i].size * sizeof(double));
  }
}

void mocap__gn_save(mocap__gn_ws *w) { mocap__gn_values(w, w->save, 0); }


void mocap__gn_retract(mocap__gn_ws *w, const double *dx, double s) {
  const mocap_problem *p = w->p;
  for (size_t i = 0; i < p->n_blocks; ++i) {
    const mocap__block *b = &p->blocks[i];
    const double *x0 = w->save + w->save_off[i];
    if (b->constant) continue;
    const double *d = dx + w->L->var_off[i];
    if (b->type == MOCAP_BLOCK_QUATERNION) {
      double sd[3] = {s * d[0], s * d[1], s * d[2]};
      mocap_quat_plus(x0, sd, b->values);
      mocap_quat_normalize(b->values);
    } else {
      for (int k = 0; k < b->size; ++k) b->values[k] = x0[k] + s * d[k];
    }
  }
}

void mocap__gn_step_norms(const mocap_problem *p, const mocap__layout *L, const double *dx, double *step, double *rstep) {
  *step = 0.0;
  *rstep = INFINITY;
  int any_quat = 0;
  for (size_t i = 0; i < L->n_var; ++i)
    if (fabs(dx[i]) > *step) *step = fabs(dx[i]);
  for (size_t b = 0; b < p->n_blocks; ++b)
    if (L->var_off[b] >= 0 && p->blocks[b].type == MOCAP_BLOCK_QUATERNION) {
      const double *d = dx + L->var_off[b];
      double a = sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
      if (!any_quat || a > *rstep) *rstep = a;
      any_quat = 1;
    }
}

int mocap__gn_pd_norm(mocap__gn_ws *w, const double *nu, double *pd, double *cost, double *viol) {
  const double t0 = now_s();
  const int st = mocap__pd_norm_terms(w->p, w->L, nu, w->grad, w->scratch, pd, cost, viol);
  w->time_eval_s += now_s() - t0;
  return st;
}

/* The merit function's pieces at the current values from the residuals
 * alone (no Jacobians): the cost, |c|^2 and the largest |c|; with e, every
 * term's residuals are also stored there (the stacked vector of layout.h,
 * before any loss). */
typedef struct {
  double f, csq, viol;
} merit_pt;

static int merit_eval(mocap__gn_ws *w, double *e, merit_pt *out) {
  const mocap_problem *p = w->p;
  const double t0 = now_s();
  double r[MOCAP_PROBLEM_MAX_RESIDUALS], cost = 0.0, csq = 0.0, viol = 0.0;
  int st = MOCAP_OK;
  size_t row = 0;
  for (size_t n = 0; n < p->n_res + p->n_con && st == MOCAP_OK; ++n) {
    const mocap__term *t = mocap__term_at(p, n);
    if (!mocap__term_eval(p, t, r, NULL, NULL)) st = MOCAP_E_INVALID;
    if (e) memcpy(e + row, r, (size_t)t->n_res * sizeof *r);
    row += (size_t)t->n_res;
    if (n < p->n_res) {
      cost += 0.5 * mocap__loss_apply(&t->loss, r, t->n_res, NULL, NULL, 0);
      continue;
    }
    for (int a = 0; a < t->n_res; ++a) {
      csq += r[a] * r[a];
      if (!(fabs(r[a]) <= viol)) viol = fabs(r[a]);
    }
  }
  w->time_eval_s += now_s() - t0;
  out->f = cost, out->csq = csq, out->viol = viol;
  if (st == MOCAP_OK && !(isfinite(cost) && isfinite(csq))) st = MOCAP_NAN;
  return st;
}

/* ---- the second-order correction (docs/accuracy.md) -------------------------
 * When the full step x1 = x0 [+] dx is refused, the residuals' second-order
 * remainder along it, e = r(x1) - r(x0) - J dx (and likewise for the
 * constraints), is computed term by term, and the KKT system at x0 (same
 * matrix: the same damping and multipliers) is solved with e in place of r
 * (the back end's residual override): the correction a satisfies
 *   (J^T J + mu I) a + A^T nu_a = -J^T e,   A a = -e_c,
 * and the corrected step dx + a is tried (Nocedal & Wright, Numerical
 * Optimization, 2nd ed., section 18.3: the second-order correction against
 * the Maratos effect; for least squares, the geodesic acceleration of
 * Transtrum & Sethna 2012 with h = 1). */

/* Per term (residuals, then constraints), at the current values: e holds
 * r(x1) and becomes e - r - J dx. */
static int soc_remainder(mocap__gn_ws *w, const double *dx, double *e) {
  const mocap_problem *p = w->p;
  double r[MOCAP_PROBLEM_MAX_RESIDUALS], *J[MOCAP_PROBLEM_MAX_TERM_BLOCKS];
  int cols[MOCAP_PROBLEM_MAX_TERM_BLOCKS];
  size_t row = 0;
  for (size_t n = 0; n < p->n_res + p->n_con; ++n) {
    const mocap__term *t = mocap__term_at(p, n);
    const int *bl = mocap__term_blocks(p, t);
    if (!mocap__term_eval_free(p, t, r, J, cols, w->scratch, NULL, NULL)) return MOCAP_E_INVALID;
    double *en = e + row;
    for (int a = 0; a < t->n_res; ++a) {
      double v = en[a] - r[a];
      for (int i = 0; i < t->n_blocks; ++i) {
        if (!J[i]) continue;
        const double *d = dx + w->L->var_off[bl[i]];
        for (int b = 0; b < cols[i]; ++b) v -= J[i][a * cols[i] + b] * d[b];
      }
      if (!isfinite(v)) return MOCAP_NAN;
      en[a] = v;
    }
    row += (size_t)t->n_res;
  }
  return MOCAP_OK;
}

/* The merit function phi = f + sigma |c|_2 and the search's reference
 * values: phi0 at the start, pred the model's decrease for the full step,
 * dphi the directional derivative along the step. */
typedef struct {
  double phi0, pred, dphi, sigma;
} merit_ref;

static double merit_of(const merit_ref *mr, const merit_pt *q) { return q->f + mr->sigma * sqrt(q->csq); }

/* The gain ratio of a trial point. Decreases within the rounding of the
 * sums (the last steps of a converging solve) count as what the model
 * predicted. */
static double gain(const merit_ref *mr, const merit_pt *q) {
  const double phi = merit_of(mr, q), tiny = MOCAP__MERIT_ROUNDING * fabs(mr->phi0);
  if (mr->pred <= tiny) return phi <= mr->phi0 + tiny ? 1.0 : -INFINITY;
  return (mr->phi0 - phi) / mr->pred;
}

static void take(mocap__ls_result *out, const merit_pt *q, double s, double rho) {
  out->accepted = 1;
  out->full = s == 1.0;
  out->s = s, out->rho = rho;
  out->cost = q->f, out->con_sq = q->csq, out->max_violation = q->viol;
}

/* The refused full step (the blocks at x1 = x0 [+] dx, r(x1) in soc_e) with
 * its second-order correction: the corrected point is accepted when its
 * gain ratio (the full step's prediction) is at least armijo; soc_dx then
 * holds the correction. */
static void corrected_step(mocap__gn_ws *w, mocap__policy *pol, mocap__backend *be, const double *dx,
                           const double *nu, const double *nu_new, double *nu_try, const merit_ref *mr,
                           int *factorisations, mocap__ls_result *out) {
  const mocap__layout *L = w->L;
  mocap__gn_retract(w, dx, 0.0);
  int sc = soc_remainder(w, dx, w->soc_e); /* e = r(x1) - r(x0) - J dx */
  if (sc == MOCAP_OK) {
    /* The step's matrix again: its damping and multipliers. */
    double c_unused, v_unused;
    mocap__backend_set_multipliers(be, pol->fact_mult ? nu : NULL);
    sc = mocap__backend_factor(be, pol->fact_mu, w->soc_e, &c_unused, &v_unused);
    if (sc == MOCAP_OK) sc = mocap__backend_step(be, w->soc_dx, w->soc_nu);
    (*factorisations)++;
  }
  if (sc != MOCAP_OK) return;
  for (size_t i = 0; i < L->n_var; ++i) w->ext[i] = dx[i] + w->soc_dx[i];
  mocap__gn_retract(w, w->ext, 1.0);
  for (size_t i = 0; i < L->n_con; ++i) nu_try[i] = nu_new[i] + w->soc_nu[i];
  merit_pt q;
  if (merit_eval(w, NULL, &q) != MOCAP_OK) return;
  const double rho = gain(mr, &q);
  if (rho >= pol->opt->armijo) {
    take(out, &q, 1.0, rho);
    out->corrected = 1;
  }
}

/* The merit function's reference values for the step (docs/solver.md): from
 * (W + mu I) dx + A^T nu_new = -g and A dx = -c, dx^T W dx = -g^T dx +
 * nu_new^T c - mu |dx|^2, and the model's decrease of f is -g^T dx -
 * dx^T W dx / 2; that of |c| is |c|. */
static merit_ref merit_setup(mocap__policy *pol, const mocap__ls_model *m, const double *nu_new, size_t n_con) {
  double nn = 0.0;
  for (size_t i = 0; i < n_con; ++i) nn += nu_new[i] * nu_new[i];
  const double cnorm = sqrt(m->con_sq), dwd = -m->gdx + m->uc - m->mu * m->dx_sq;
  mocap__policy_penalty(pol, m->gdx, dwd, cnorm, sqrt(nn));
  merit_ref mr;
  mr.sigma = pol->sigma;
  mr.phi0 = m->cost + mr.sigma * cnorm;
  mr.pred = -m->gdx - 0.5 * dwd + mr.sigma * cnorm;
  mr.dphi = m->gdx - mr.sigma * cnorm;
  return mr;
}

void mocap__linesearch(mocap__gn_ws *w, mocap__policy *pol, mocap__backend *be, double *dx, double *step,
                       double *rstep, const double *nu, const double *nu_new, double *nu_try,
                       const mocap__ls_model *m, int *factorisations, int *corrections, mocap__ls_result *out) {
  const mocap_gn_options *o = pol->opt;
  const mocap__layout *L = w->L;
  memset(out, 0, sizeof *out);
  const merit_ref mr = merit_setup(pol, m, nu_new, L->n_con);
  out->pred = mr.pred;
  mocap__gn_save(w);
  merit_pt q;
  mocap__gn_retract(w, dx, 1.0);
  memcpy(nu_try, nu_new, L->n_con * sizeof *nu_try);
  const int st = merit_eval(w, w->use_soc ? w->soc_e : NULL, &q);
  const double rho = st == MOCAP_OK ? gain(&mr, &q) : -INFINITY;
  if (rho >= o->armijo && rho < o->correction_below && w->use_soc) {
    /* Accepted, but the model was poor: the second-order correction too,
     * taken when its ratio is better (docs/solver.md: along a curved,
     * nearly flat valley the straight step leaves joint gaps of the order of
     * its square, which only the correction closes). */
    corrected_step(w, pol, be, dx, nu, nu_new, nu_try, &mr, factorisations, out);
    if (out->accepted && out->rho > rho) {
      (*corrections)++;
    } else {
      memset(out, 0, sizeof *out);
      out->pred = mr.pred;
      mocap__gn_retract(w, dx, 1.0);
      memcpy(nu_try, nu_new, L->n_con * sizeof *nu_try);
      take(out, &q, 1.0, rho);
    }
  } else if (rho >= o->armijo) {
    take(out, &q, 1.0, rho);
  } else if (w->use_soc && st == MOCAP_OK) {
    corrected_step(w, pol, be, dx, nu, nu_new, nu_try, &mr, factorisations, out);
    if (out->accepted) (*corrections)++;
  }
  if (out->accepted) {
    if (out->corrected) {
      for (size_t i = 0; i < L->n_var; ++i) dx[i] += w->soc_dx[i];
      mocap__gn_step_norms(w->p, L, dx, step, rstep); /* the step taken, for the driver's tests */
    }
    return;
  }
  /* The safeguard: backtracking along (dx, nu_new - nu), a descent direction
   * of phi (the penalty weight makes it one). */
  double s = 1.0;
  for (int bt = 1; bt <= o->max_backtracks && mr.dphi < 0.0; ++bt) {
    s *= o->backtrack;
    mocap__gn_retract(w, dx, s);
    for (size_t i = 0; i < L->n_con; ++i) nu_try[i] = nu[i] + s * (nu_new[i] - nu[i]);
    if (merit_eval(w, NULL, &q) != MOCAP_OK) continue;
    if (merit_of(&mr, &q) <= mr.phi0 + o->armijo * s * mr.dphi) {
      take(out, &q, s, NAN);
      return;
    }
  }
  mocap__gn_retract(w, dx, 0.0); /* none accepted: back to the start of the step */
}
