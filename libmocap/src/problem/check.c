/* check.c: analytic Jacobians against central finite differences, in the
 * tangent space of each block (problem.h). Public, so users check their own
 * terms the way the library checks its own. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "core/util.h"
#include "mocap/quat.h"
#include "problem/problem_internal.h"

/* One check at one relative step (> 0). */
static int check_cost_at(mocap_cost_fn fn, void *user, int n_res, int n_blocks, const int *sizes,
                         const mocap_block_type *types, double **params, double rel_step, mocap_check_result *res) {
  memset(res, 0, sizeof *res);
  res->worst_block = -1;
  size_t total = 0;
  for (int i = 0; i < n_blocks; ++i) {
    if (sizes[i] <= 0 || sizes[i] > MOCAP_PROBLEM_MAX_BLOCK_SIZE) return MOCAP_E_INVALID;
    total += (size_t)n_res * (size_t)sizes[i];
  }
  double *mem = mocap__malloc((total + 3 * (size_t)n_res + 2 * MOCAP_PROBLEM_MAX_BLOCK_SIZE) * sizeof *mem);
  if (!mem) return MOCAP_E_NOMEM;
  double *jac[MOCAP_PROBLEM_MAX_TERM_BLOCKS], *r0 = mem, *rp = r0 + n_res, *rm = rp + n_res;
  double *save = rm + n_res, *jt = save + MOCAP_PROBLEM_MAX_BLOCK_SIZE;
  double *at = mem + 3 * (size_t)n_res + 2 * MOCAP_PROBLEM_MAX_BLOCK_SIZE;
  for (int i = 0; i < n_blocks; ++i) {
    jac[i] = at;
    at += (size_t)n_res * (size_t)sizes[i];
  }
  int status = MOCAP_OK;
  if (!fn(user, params, r0, jac)) {
    status = MOCAP_E_INVALID;
    goto done;
  }
  for (int b = 0; b < n_blocks; ++b) {
    int quat = types[b] == MOCAP_BLOCK_QUATERNION, ts = quat ? 3 : sizes[b];
    double P[12];
    if (quat) mocap_quat_plus_jacobian(params[b], P);
    memcpy(save, params[b], (size_t)sizes[b] * sizeof *save);
    for (int c = 0; c < ts; ++c) {
      double h = quat ? rel_step : rel_step * fmax(1.0, fabs(save[c]));
      for (int sgn = 0; sgn < 2; ++sgn) {
        double *out = sgn ? rm : rp;
        if (quat) {
          double d[3] = {0, 0, 0};
          d[c] = sgn ? -h : h;
          mocap_quat_plus(save, d, params[b]);
        } else {
          params[b][c] = save[c] + (sgn ? -h : h);
        }
        int ok = fn(user, params, out, NULL);
        memcpy(params[b], save, (size_t)sizes[b] * sizeof *save);
        if (!ok) {
          status = MOCAP_E_INVALID;
          goto done;
        }
      }
      for (int row = 0; row < n_res; ++row) {
        double a;
        if (quat) {
          const double *Ja = &jac[b][4 * row];
          a = Ja[0] * P[c] + Ja[1] * P[3 + c] + Ja[2] * P[6 + c] + Ja[3] * P[9 + c];
        } else {
          a = jac[b][sizes[b] * row + c];
        }
        double n = (rp[row] - rm[row]) / (2.0 * h);
        double e = fabs(a - n) / fmax(1.0, fmax(fabs(a), fabs(n)));
        if (!(e <= res->max_rel_error)) { /* also catches NaN */
          res->max_rel_error = isnan(e) ? INFINITY : e;
          res->worst_block = b;
          res->worst_row = row;
          res->worst_col = c;
          res->analytic = a;
          res->numeric = n;
        }
      }
    }
  }
  (void)jt;
done:
  mocap__free(mem);
  return status;
}

int mocap_check_cost(mocap_cost_fn fn, void *user, int n_res, int n_blocks, const int *sizes,
                     const mocap_block_type *types, double **params, double rel_step, mocap_check_result *res) {
  if (!fn || !params || !sizes || !types || !res || n_res <= 0 || n_res > MOCAP_PROBLEM_MAX_RESIDUALS ||
      n_blocks <= 0 || n_blocks > MOCAP_PROBLEM_MAX_TERM_BLOCKS)
    return MOCAP_E_INVALID;
  if (rel_step > 0) return check_cost_at(fn, user, n_res, n_blocks, sizes, types, params, rel_step, res);
  /* The automatic step (problem.h): round-off in a central difference grows
   * like eps |r| / h, so in rows weighted by a large square-root information
   * (the dynamics, S ~ 1e4) a small entry next to large ones can miss the
   * tolerance at the default step although the Jacobian is right, while the
   * truncation error of a step ten times larger is still ~1e-10. A wrong
   * Jacobian misses it at both steps, so the smaller error counts. */
  int st = check_cost_at(fn, user, n_res, n_blocks, sizes, types, params, MOCAP_CHECK_REL_STEP, res);
  if (st != MOCAP_OK || res->max_rel_error <= MOCAP_CHECK_TOL) return st;
  mocap_check_result wide;
  st = check_cost_at(fn, user, n_res, n_blocks, sizes, types, params, MOCAP_CHECK_AUTO_FACTOR * MOCAP_CHECK_REL_STEP,
                     &wide);
  if (st == MOCAP_OK && wide.max_rel_error < res->max_rel_error) *res = wide;
  return st;
}

static int check_term(const mocap_problem *p, const mocap__term *t, double rel_step, mocap_check_result *r) {
  const int *bl = mocap__term_blocks(p, t);
  int sizes[MOCAP_PROBLEM_MAX_TERM_BLOCKS];
  mocap_block_type types[MOCAP_PROBLEM_MAX_TERM_BLOCKS];
  double *params[MOCAP_PROBLEM_MAX_TERM_BLOCKS];
  for (int i = 0; i < t->n_blocks; ++i) {
    sizes[i] = p->blocks[bl[i]].size;
    types[i] = p->blocks[bl[i]].type;
    params[i] = p->blocks[bl[i]].values;
  }
  return mocap_check_cost(t->fn, t->user, t->n_res, t->n_blocks, sizes, types, params, rel_step, r);
}

int mocap_problem_check_jacobians(const mocap_problem *p, double rel_step, mocap_check_result *result,
                                  int *worst_term) {
  if (!p || !result) return MOCAP_E_INVALID;
  memset(result, 0, sizeof *result);
  result->worst_block = -1;
  if (worst_term) *worst_term = -1;
  for (size_t i = 0; i < p->n_res + p->n_con; ++i) {
    const mocap__term *t = i < p->n_res ? &p->res[i] : &p->con[i - p->n_res];
    mocap_check_result r;
    int st = check_term(p, t, rel_step, &r);
    if (st != MOCAP_OK) {
      if (worst_term) *worst_term = (int)i;
      return st;
    }
    if (r.max_rel_error > result->max_rel_error || (i == 0)) {
      if (r.max_rel_error >= result->max_rel_error) {
        *result = r;
        if (worst_term) *worst_term = (int)i;
      }
    }
  }
  return MOCAP_OK;
}
