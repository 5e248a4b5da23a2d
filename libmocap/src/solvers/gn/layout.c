/* layout.c: numbering of free tangent variables, constraint rows and stacked
 * residual rows; the primal-dual residual term by term. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "core/util.h"
#include "solvers/gn/layout.h"

int mocap__layout_init(mocap__layout *L, const mocap_problem *p) {
  L->var_off = mocap__malloc((p->n_blocks ? p->n_blocks : 1) * sizeof *L->var_off);
  L->con_off = mocap__malloc((p->n_con ? p->n_con : 1) * sizeof *L->con_off);
  L->res_off = mocap__malloc((p->n_res ? p->n_res : 1) * sizeof *L->res_off);
  if (!L->var_off || !L->con_off || !L->res_off) {
    mocap__layout_free(L);
    return MOCAP_E_NOMEM;
  }
  size_t off = 0;
  for (size_t i = 0; i < p->n_blocks; ++i) {
    if (p->blocks[i].constant) {
      L->var_off[i] = -1;
    } else {
      L->var_off[i] = (int)off;
      off += (size_t)p->blocks[i].tsize;
    }
  }
  L->n_var = off;
  off = 0;
  for (size_t i = 0; i < p->n_con; ++i) {
    L->con_off[i] = off;
    off += (size_t)p->con[i].n_res;
  }
  L->n_con = off;
  off = 0;
  for (size_t i = 0; i < p->n_res; ++i) {
    L->res_off[i] = off;
    off += (size_t)p->res[i].n_res;
  }
  L->n_res_rows = off;
  return MOCAP_OK;
}

void mocap__layout_free(mocap__layout *L) {
  mocap__free(L->var_off);
  mocap__free(L->con_off);
  mocap__free(L->res_off);
  L->var_off = NULL;
  L->con_off = NULL;
  L->res_off = NULL;
}

size_t mocap__layout_term_scratch(const mocap_problem *p) {
  size_t max_term = 0;
  for (size_t n = 0; n < p->n_res + p->n_con; ++n) {
    const mocap__term *t = mocap__term_at(p, n);
    size_t need = (size_t)t->n_res * (size_t)(t->n_blocks * 4 + MOCAP_PROBLEM_MAX_BLOCK_SIZE + 1);
    for (int i = 0; i < t->n_blocks; ++i) need += (size_t)t->n_res * (size_t)p->blocks[mocap__term_blocks(p, t)[i]].size;
    if (need > max_term) max_term = need;
  }
  return max_term;
}

int mocap__pd_norm_terms(const mocap_problem *p, const mocap__layout *L, const double *nu, double *grad,
                         double *scratch, double *pd, double *cost_out, double *viol_out) {
  memset(grad, 0, L->n_var * sizeof *grad);
  double r[MOCAP_PROBLEM_MAX_RESIDUALS], *J[MOCAP_PROBLEM_MAX_TERM_BLOCKS], csq = 0.0, cost = 0.0, viol = 0.0;
  int cols[MOCAP_PROBLEM_MAX_TERM_BLOCKS];
  for (size_t n = 0; n < p->n_res + p->n_con; ++n) {
    int is_con = n >= p->n_res;
    const mocap__term *t = mocap__term_at(p, n);
    const int *bl = mocap__term_blocks(p, t);
    if (!mocap__term_eval_free(p, t, r, J, cols, scratch, NULL, NULL)) return MOCAP_E_INVALID;
    const double *wt = r;
    if (is_con) {
      wt = nu + L->con_off[n - p->n_res];
      for (int a = 0; a < t->n_res; ++a) {
        csq += r[a] * r[a];
        if (!(fabs(r[a]) <= viol)) viol = fabs(r[a]);
      }
    } else {
      cost += 0.5 * mocap__loss_apply(&t->loss, r, t->n_res, J, cols, t->n_blocks);
    }
    for (int i = 0; i < t->n_blocks; ++i) {
      if (!J[i]) continue;
      double *g = grad + L->var_off[bl[i]];
      for (int b = 0; b < cols[i]; ++b) {
        double s = 0.0;
        for (int a = 0; a < t->n_res; ++a) s += J[i][a * cols[i] + b] * wt[a];
        g[b] += s;
      }
    }
  }
  double gsq = 0.0;
  for (size_t i = 0; i < L->n_var; ++i) gsq += grad[i] * grad[i];
  *pd = sqrt(gsq + csq);
  if (cost_out) *cost_out = cost;
  if (viol_out) *viol_out = viol;
  return isfinite(*pd) && isfinite(cost) ? MOCAP_OK : MOCAP_NAN;
}
