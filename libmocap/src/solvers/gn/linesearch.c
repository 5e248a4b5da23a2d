/* linesearch.c: the merit-function line search, the second-order
 * correction and the manifold update (linesearch.h). */
#define _POSIX_C_SOURCE 200809L
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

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
  w->save_off = malloc((p->n_blocks + 1) * sizeof *w->save_off);
  for (size_t i = 0; w->save_off && i < p->n_blocks; ++i) {
    w->save_off[i] = w->n_amb;
    w->n_amb += (size_t)p->blocks[i].size;
  }
  w->save = malloc((w->n_amb + 1) * sizeof *w->save);
  w->grad = malloc((L->n_var + 1) * sizeof *w->grad);
  w->scratch = malloc((w->n_scratch + 1) * sizeof *w->scratch);
  if (!w->save_off || !w->save || !w->grad || !w->scratch) return MOCAP_E_NOMEM;
  /* The second-order correction needs plain least-squares terms: a robust
   * loss rescales by the residual, which the override replaces. */
  w->use_soc = soc;
  for (size_t n = 0; w->use_soc && n < p->n_res; ++n)
    if (p->res[n].loss.type != MOCAP_LOSS_NONE) w->use_soc = 0;
  if (w->use_soc) {
    w->soc_e = malloc((L->n_res_rows + L->n_con + 1) * sizeof *w->soc_e);
    w->soc_dx = malloc((L->n_var + 1) * sizeof *w->soc_dx);
    w->soc_nu = malloc((L->n_con + 1) * sizeof *w->soc_nu);
    if (!w->soc_e || !w->soc_dx || !w->soc_nu) return MOCAP_E_NOMEM;
  }
  return MOCAP_OK;
}

void mocap__gn_ws_free(mocap__gn_ws *w) {
  void *bufs[] = {w->save_off, w->save, w->grad, w->scratch, w->soc_e, w->soc_dx, w->soc_nu};
  for (size_t i = 0; i < sizeof bufs / sizeof *bufs; ++i) free(bufs[i]);
  memset(w, 0, sizeof *w);
}

size_t mocap__gn_ws_bytes(const mocap__gn_ws *w) {
  const mocap__layout *L = w->L;
  return (w->n_amb + L->n_var + w->n_scratch) * sizeof(double) +
         (w->use_soc ? (L->n_res_rows + 2 * L->n_con + L->n_var) * sizeof(double) : 0);
}

void mocap__gn_save(mocap__gn_ws *w) {
  const mocap_problem *p = w->p;
  for (size_t i = 0; i < p->n_blocks; ++i)
    memcpy(w->save + w->save_off[i], p->blocks[i].values, (size_t)p->blocks[i].size * sizeof(double));
}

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

/* ---- the second-order correction (docs/accuracy.md) -------------------------
 * When the full step x1 = x0 [+] dx is refused, the residuals' second-order
 * remainder along it, e = r(x1) - r(x0) - J dx (and likewise for the
 * constraints), is computed term by term, and the KKT system at x0 (same
 * matrix) is solved with e in place of r (the back end's residual override):
 * the correction a satisfies
 *   (J^T J + mu I) a + A^T nu_a = -J^T e,   A a = -e_c,
 * and the corrected step dx + a is tried (Nocedal & Wright, Numerical
 * Optimization, 2nd ed., section 18.3: the second-order correction against
 * the Maratos effect; for least squares, the geodesic acceleration of
 * Transtrum & Sethna 2012 with h = 1). */

/* Per term (residuals, then constraints), at the current values: mode 0
 * stores r into e; mode 1 replaces e by e - r - J dx. */
static int soc_remainder(mocap__gn_ws *w, const double *dx, double *e, int mode) {
  const mocap_problem *p = w->p;
  double r[MOCAP_PROBLEM_MAX_RESIDUALS], *J[MOCAP_PROBLEM_MAX_TERM_BLOCKS];
  int cols[MOCAP_PROBLEM_MAX_TERM_BLOCKS];
  size_t row = 0;
  for (size_t n = 0; n < p->n_res + p->n_con; ++n) {
    const mocap__term *t = mocap__term_at(p, n);
    const int *bl = mocap__term_blocks(p, t);
    if (!mocap__term_eval_free(p, t, r, J, cols, w->scratch, NULL, NULL)) return MOCAP_E_INVALID;
    double *en = e + row;
    if (mode == 0) {
      memcpy(en, r, (size_t)t->n_res * sizeof *en);
    } else {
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
    }
    row += (size_t)t->n_res;
  }
  return MOCAP_OK;
}

/* The refused full step (the blocks at x1 = x0 [+] dx) with its second-order
 * correction: the corrected point, factorised, is accepted when it
 * decreases |r_pd| by the Armijo factor. */
static void corrected_step(mocap__gn_ws *w, mocap__policy *pol, mocap__backend *be, double *dx, double *step,
                           double *rstep, const double *nu, const double *nu_new, double *nu_try, double pd,
                           int *factorisations, mocap__ls_result *out) {
  const mocap__layout *L = w->L;
  int sc = soc_remainder(w, dx, w->soc_e, 0); /* r(x1), c(x1) */
  mocap__gn_retract(w, dx, 0.0);
  if (sc == MOCAP_OK) sc = soc_remainder(w, dx, w->soc_e, 1); /* e = r(x1) - r(x0) - J dx */
  if (sc == MOCAP_OK) {
    double c_unused, v_unused;
    sc = mocap__policy_factor(pol, be, nu, w->soc_e, &c_unused, &v_unused);
    if (sc == MOCAP_OK) sc = mocap__backend_step(be, w->soc_dx, w->soc_nu);
    (*factorisations)++;
  }
  if (sc != MOCAP_OK) return;
  for (size_t i = 0; i < L->n_var; ++i) w->soc_dx[i] += dx[i];
  mocap__gn_retract(w, w->soc_dx, 1.0);
  for (size_t i = 0; i < L->n_con; ++i) nu_try[i] = nu_new[i] + w->soc_nu[i];
  double pd_new = out->pd, cost_new = out->cost, viol_new = out->max_violation;
  sc = mocap__policy_factor(pol, be, nu_try, NULL, &cost_new, &viol_new);
  (*factorisations)++;
  if (sc == MOCAP_OK) sc = mocap__backend_pd_norm(be, nu_try, &pd_new);
  out->pd = pd_new, out->cost = cost_new, out->max_violation = viol_new;
  if (sc == MOCAP_OK && pd_new <= (1.0 - pol->opt->armijo) * pd) {
    memcpy(dx, w->soc_dx, L->n_var * sizeof *dx); /* the step taken, for the driver's tests */
    mocap__gn_step_norms(w->p, L, dx, step, rstep);
    out->accepted = out->corrected = out->have_factor = 1;
  }
}

void mocap__linesearch(mocap__gn_ws *w, mocap__policy *pol, mocap__backend *be, double *dx, double *step,
                       double *rstep, const double *nu, const double *nu_new, double *nu_try, double pd,
                       int *factorisations, int *corrections, mocap__ls_result *out) {
  const mocap_gn_options *o = pol->opt;
  const mocap__layout *L = w->L;
  const int factor_first = mocap__policy_factor_trial(pol, *step);
  double s = 1.0;
  out->accepted = out->corrected = out->have_factor = 0;
  mocap__gn_save(w);
  for (int bt = 0; bt <= o->max_backtracks; ++bt) {
    mocap__gn_retract(w, dx, s);
    for (size_t i = 0; i < L->n_con; ++i) nu_try[i] = nu[i] + s * (nu_new[i] - nu[i]);
    int st;
    if (bt == 0 && factor_first) {
      /* The next iteration's factorisation, at the first trial point: when
       * it is accepted (nearly always) its |r_pd| comes from the same
       * assembly and no evaluation is spent on the line search. */
      mocap__policy_decay(pol);
      st = mocap__policy_factor(pol, be, nu_try, NULL, &out->cost, &out->max_violation);
      (*factorisations)++;
      if (st == MOCAP_OK) st = mocap__backend_pd_norm(be, nu_try, &out->pd);
      out->have_factor = st == MOCAP_OK;
    } else {
      st = mocap__gn_pd_norm(w, nu_try, &out->pd, &out->cost, &out->max_violation);
      out->have_factor = 0;
    }
    out->s = s;
    if (st == MOCAP_OK && out->pd <= (1.0 - o->armijo * s) * pd) {
      out->accepted = 1;
      return;
    }
    out->have_factor = 0;
    if (bt == 0 && w->use_soc && st == MOCAP_OK) {
      corrected_step(w, pol, be, dx, step, rstep, nu, nu_new, nu_try, pd, factorisations, out);
      if (out->accepted) {
        (*corrections)++;
        return;
      }
    }
    s *= o->backtrack;
  }
  mocap__gn_retract(w, dx, 0.0); /* none accepted: back to the start of the step */
}
