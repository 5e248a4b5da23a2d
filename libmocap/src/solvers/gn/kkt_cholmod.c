/* kkt_cholmod.c: the Gauss-Newton solver's general sparse KKT back end on
 * CHOLMOD (simplicial LDL^T). It assembles, at the problem's current values,
 *
 *   K = [H + reg I   A^T  ]     rhs = -[g]     H = J^T J,  g = J^T r
 *       [A          -eps I]            [c]     A = dc/dx
 *
 * (J, A in the tangent coordinates of layout.h; robust losses by the IRLS
 * rescaling of problem_internal.h) and solves K [dx; nu] = rhs. The pattern of
 * K, its symbolic analysis (fill-reducing ordering) and a map from every term's
 * block (pair) to its place in K's value array are computed once, at create;
 * factor only fills in numbers and factorises, step solves (backend.h: the
 * interface it implements, with its residual override and curvature gate).
 *
 * The matrix is stored as its upper triangle (stype = 1), column-compressed,
 * sorted: variables first (block by block in the layout's order), then one
 * column per constraint row. Column j of variable block b holds the rows of
 * every lower-numbered neighbouring block a (sharing a residual term with b),
 * in increasing order, followed by b's own rows up to j (the diagonal last);
 * column n_var + i of constraint row i holds the variable rows of its term's
 * free blocks, in increasing order, then its diagonal. So a block (a, b)
 * occupies the same position ("rowpos") in every column of b, and one integer
 * per block pair locates all of it. CHOLMOD factorises a copy permuted by the
 * fill-reducing ordering (kkt_analyze says why); K itself serves the
 * assembly and the residuals of the iterative refinement.
 *
 * The back end keeps pointers to the problem, the layout and the gate: they
 * must outlive it, and the problem's structure must not change after create
 * (its values may: factor evaluates at the current ones). pd_norm evaluates
 * the terms again at the factorisation's point, as the driver's line search
 * does at a point it does not factorise (layout.h), so both give the same
 * value there.
 *
 * (choice) The quasi-definite matrix is factorised as LDL^T without pivoting,
 * which is stable for any symmetric ordering only if the (1,1) block is
 * positive definite. H is often only semidefinite (directions fixed by the
 * constraints alone), so the factorised matrix also gets a tiny primal shift
 * KKT_EPS on H's diagonal; two steps of iterative refinement against
 * the unregularised K (eps = 0 and no shift, reg kept: it is a genuine
 * Levenberg damping) remove both shifts to working accuracy.
 *
 * Allocation: everything is allocated at create except what CHOLMOD allocates
 * inside the first cholmod_factorize (the numeric factor and the Common
 * workspace); later factorisations reuse those, and the triangular solves
 * are done here, on the factor, without workspace. */
#define _POSIX_C_SOURCE 200809L
#include <limits.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "solvers/gn/kkt_cholmod.h"

/* The dual regularisation -eps I of the factorised matrix (see above). */
#define KKT_EPS 1e-10
/* Steps of iterative refinement after the regularised solve. */
#define KKT_REFINE_STEPS 2
/* Refinement steps at most, when the backward error is slow to fall. */
#define KKT_REFINE_MAX 20
/* The shift of H's diagonal in the factorised matrix only (see above). */
#define KKT_PRIMAL_SHIFT KKT_EPS
/* Largest accepted backward error of the refined solution (per block row, see
 * solve): above it the system is singular in a way the regularisation only
 * hid (for example redundant, inconsistent constraints), and solve reports
 * MOCAP_SINGULAR. */
#define KKT_BACKWARD_TOL 1e-6
static double now_s(void) {
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static void kkt_destroy(void *impl) {
  mocap__kkt_cholmod *k = impl;
  if (!k) return;
  if (k->cc_started) {
    cholmod_free_sparse(&k->K, &k->cc);
    cholmod_free_sparse(&k->Kperm, &k->cc);
    cholmod_free_factor(&k->F, &k->cc);
    cholmod_finish(&k->cc);
  }
  void *bufs[] = {k->pinv, k->newpos, k->res_map, k->res_map_at, k->nucur, k->con_map, k->con_map_at, k->J,
                  k->JT,   k->scratch, k->r,     k->rhs,        k->sol,   k->y,       k->res,        k->grad,
                  k->pscratch};
  for (size_t i = 0; i < sizeof bufs / sizeof *bufs; ++i) free(bufs[i]);
  free(k);
}

static const mocap__backend_ops kkt_ops;

static int kkt_fail(mocap__kkt_cholmod *k, int status) {
  kkt_destroy(k);
  return status;
}

int mocap__cholmod_backend_create(const mocap_problem *p, const mocap__layout *L, const mocap__backend_config *cfg,
                                  mocap__curv_gate *gate, void **impl, const mocap__backend_ops **ops) {
  (void)cfg; /* nothing to choose: the ordering is CHOLMOD's */
  *impl = NULL;
  *ops = &kkt_ops;
  mocap__kkt_cholmod *k = calloc(1, sizeof *k);
  if (!k) return MOCAP_E_NOMEM;
  k->p = p;
  k->L = L;
  k->gate = gate;
  k->n_var = L->n_var;
  k->n_con = L->n_con;
  k->n = L->n_var + L->n_con;
  /* CHOLMOD's int interface indexes with int, and so does layout.var_off. */
  if (k->n >= (size_t)INT_MAX) return kkt_fail(k, MOCAP_E_NOMEM);
  const size_t n1 = k->n ? k->n : 1;
  k->nucur = malloc((k->n_con + 1) * sizeof *k->nucur);
  k->rhs = malloc(n1 * sizeof *k->rhs);
  k->sol = malloc(n1 * sizeof *k->sol);
  k->y = malloc(n1 * sizeof *k->y);
  k->res = malloc(n1 * sizeof *k->res);
  k->grad = malloc((k->n_var + 1) * sizeof *k->grad);
  k->pscratch = malloc((mocap__layout_term_scratch(p) + 1) * sizeof *k->pscratch);
  if (!k->nucur || !k->rhs || !k->sol || !k->y || !k->res || !k->grad || !k->pscratch)
    return kkt_fail(k, MOCAP_E_NOMEM);
  if (!cholmod_start(&k->cc)) return kkt_fail(k, MOCAP_E_NOMEM);
  k->cc_started = 1;
  k->cc.print = 0;              /* the library never prints */
  k->cc.final_ll = 0;           /* keep LDL^T: K is indefinite */
  k->cc.supernodal = CHOLMOD_SIMPLICIAL; /* supernodal is LL^T only */
  const int st = mocap__kkt_symbolic(k);
  if (st) return kkt_fail(k, st);
  *impl = k;
  return MOCAP_OK;
}

/* ---- numeric assembly, factorisation and solve ---- */

/* y = K0 x, K0 the unregularised KKT matrix: the stored upper triangle
 * (symmetric) minus the primal shift and the -eps of the factorised matrix. */
static void kkt_matvec(const mocap__kkt_cholmod *k, const double *x, double *y) {
  const int *Kp = k->Kp, *Ki = k->K->i;
  const double *Kx = k->Kx;
  size_t n = k->n;
  memset(y, 0, n * sizeof *y);
  for (size_t j = 0; j < n; ++j) {
    double xj = x[j], yj = 0.0;
    int end = Kp[j + 1] - 1; /* the diagonal, last in its column */
    for (int q = Kp[j]; q < end; ++q) {
      int i = Ki[q];
      y[i] += Kx[q] * xj;
      yj += Kx[q] * x[i];
    }
    y[j] += yj + Kx[end] * xj;
  }
  for (size_t j = 0; j < k->n_var; ++j) y[j] -= KKT_PRIMAL_SHIFT * x[j];
  for (size_t j = k->n_var; j < n; ++j) y[j] += k->eps_dual * x[j];
}

static inline double dot(const double *a, const double *b, int n) {
  double s = 0.0;
  for (int i = 0; i < n; ++i) s += a[i] * b[i];
  return s;
}

/* max without the libm call (fmax also orders NaN, not needed here: the
 * values are checked finite before). */
#define KKT_MAX(a, b) ((a) > (b) ? (a) : (b))

static int all_finite(const double *v, size_t n) {
  for (size_t i = 0; i < n; ++i)
    if (!isfinite(v[i])) return 0;
  return 1;
}

/* Solves L D L^T y = y in place with the simplicial factor, in its natural
 * ordering (cholmod_core.h: column j of L holds the diagonal, here D(j), first,
 * then the entries below it; nz[j] entries in all). This replaces
 * cholmod_solve2, whose simplicial path in CHOLMOD 3 reshapes its Y workspace
 * and so reallocates it on every call. */
static void ldl_solve(const cholmod_factor *F, double *y) {
  const int *Lp = F->p, *Li = F->i, *Lnz = F->nz;
  const double *Lx = F->x;
  int n = (int)F->n;
  for (int j = 0; j < n; ++j) {
    double yj = y[j];
    for (int q = Lp[j] + 1; q < Lp[j] + Lnz[j]; ++q) y[Li[q]] -= Lx[q] * yj;
  }
  for (int j = 0; j < n; ++j) y[j] /= Lx[Lp[j]];
  for (int j = n - 1; j >= 0; --j) {
    double yj = y[j];
    for (int q = Lp[j] + 1; q < Lp[j] + Lnz[j]; ++q) yj -= Lx[q] * y[Li[q]];
    y[j] = yj;
  }
}

static void kkt_set_multipliers(void *impl, const double *nu) {
  mocap__kkt_cholmod *k = impl;
  k->curv = nu != NULL && k->n_con > 0;
  if (k->curv) memcpy(k->nucur, nu, k->n_con * sizeof *nu);
}

/* Residual terms: H += J^T J on the upper triangle, g += J^T r (r from the
 * override e when given). Returns MOCAP_E_INVALID when a callback failed;
 * *finite is cleared on a value that is not finite. */
static int asm_residuals(mocap__kkt_cholmod *k, const double *e, double *total, int *finite) {
  const mocap_problem *p = k->p;
  const mocap__layout *L = k->L;
  double *g = k->rhs, *Jb[MOCAP_PROBLEM_MAX_TERM_BLOCKS];
  int cols[MOCAP_PROBLEM_MAX_TERM_BLOCKS];
  for (size_t t = 0; t < p->n_res; ++t) {
    const mocap__term *T = &p->res[t];
    const int *bl = mocap__term_blocks(p, T);
    int nb = T->n_blocks, m = T->n_res;
    size_t used;
    if (!mocap__term_eval_free(p, T, k->r, Jb, cols, k->J, k->scratch, &used)) return MOCAP_E_INVALID;
    if (e) memcpy(k->r, e + L->res_off[t], (size_t)m * sizeof *k->r);
    double s = mocap__loss_apply(&T->loss, k->r, m, Jb, cols, nb);
    *total += 0.5 * s;
    if (!isfinite(s) || !all_finite(k->J, used)) {
      *finite = 0;
      continue;
    }
    /* Column-major copies, so that every entry of J^T J and J^T r is one
     * contiguous dot product. */
    double *JT[MOCAP_PROBLEM_MAX_TERM_BLOCKS];
    for (int i = 0; i < nb; ++i) {
      JT[i] = NULL;
      if (!Jb[i]) continue;
      JT[i] = k->JT + (Jb[i] - k->J);
      int ti = cols[i];
      for (int row = 0; row < m; ++row)
        for (int c = 0; c < ti; ++c) JT[i][c * m + row] = Jb[i][row * ti + c];
    }
    const int *map = k->res_map + k->res_map_at[t];
    for (int j = 0; j < nb; ++j) {
      int oj = L->var_off[bl[j]];
      if (oj < 0) continue;
      int tj = cols[j];
      for (int c = 0; c < tj; ++c) g[oj + c] += dot(JT[j] + c * m, k->r, m);
      for (int i = 0; i < nb; ++i) {
        int rp = map[i * nb + j];
        if (rp < 0) continue;
        int ti = cols[i];
        int diag = (i == j);
        for (int c = 0; c < tj; ++c) {
          double *col = k->Kx + k->Kp[oj + c] + rp;
          const double *a = JT[j] + c * m;
          int rmax = diag ? c + 1 : ti;
          for (int r = 0; r < rmax; ++r) col[r] += dot(JT[i] + r * m, a, m);
        }
      }
    }
  }
  return MOCAP_OK;
}

/* Constraint terms: c (from the override when given) and A (stored as A^T in
 * the constraint columns); k->an gets max |A_ij|. */
static int asm_constraints(mocap__kkt_cholmod *k, const double *e, double *viol, int *finite) {
  const mocap_problem *p = k->p;
  const mocap__layout *L = k->L;
  double *cv = k->rhs + k->n_var, *Jb[MOCAP_PROBLEM_MAX_TERM_BLOCKS];
  int cols[MOCAP_PROBLEM_MAX_TERM_BLOCKS];
  for (size_t t = 0; t < p->n_con; ++t) {
    const mocap__term *T = &p->con[t];
    int nb = T->n_blocks, m = T->n_res;
    size_t used;
    if (!mocap__term_eval_free(p, T, k->r, Jb, cols, k->J, k->scratch, &used)) return MOCAP_E_INVALID;
    size_t row0 = L->con_off[t];
    if (e) memcpy(k->r, e + L->n_res_rows + row0, (size_t)m * sizeof *k->r);
    for (int row = 0; row < m; ++row) {
      double v = k->r[row];
      if (!isfinite(v)) *finite = 0;
      if (fabs(v) > *viol || v != v) *viol = fabs(v);
      cv[row0 + (size_t)row] = v;
    }
    if (!all_finite(k->J, used)) {
      *finite = 0;
      continue;
    }
    const int *map = k->con_map + k->con_map_at[t];
    for (int i = 0; i < nb; ++i) {
      if (map[i] < 0) continue;
      int ti = cols[i];
      for (int row = 0; row < m; ++row) {
        double *col = k->Kx + k->Kp[k->n_var + row0 + (size_t)row] + map[i];
        const double *a = Jb[i] + row * ti;
        for (int c = 0; c < ti; ++c) {
          col[c] = a[c];
          k->an = KKT_MAX(k->an, fabs(a[c]));
        }
      }
    }
  }
  return MOCAP_OK;
}

/* The constraint curvature sum_a nu_a grad^2 c_a of the terms the gate lets
 * through (policy.h), on H's upper triangle through the constraint terms'
 * block maps. */
static int asm_curvature(mocap__kkt_cholmod *k) {
  const mocap_problem *p = k->p;
  const mocap__layout *L = k->L;
  for (size_t t = 0; t < p->n_con; ++t) {
    const mocap__term *T = &p->con[t];
    const int *bl = mocap__term_blocks(p, T);
    const int nb = T->n_blocks;
    double K[MOCAP__CURVATURE_MAX * MOCAP__CURVATURE_MAX], hd[MOCAP__CURVATURE_MAX];
    int ko[MOCAP_PROBLEM_MAX_TERM_BLOCKS], nh = 0;
    for (int i = 0; i < nb; ++i) {
      const int oi = L->var_off[bl[i]];
      ko[i] = nh;
      for (int a = 0; oi >= 0 && a < p->blocks[bl[i]].tsize && nh < MOCAP__CURVATURE_MAX; ++a)
        hd[nh++] = k->Kx[k->Kp[oi + a + 1] - 1];
    }
    const int nk = mocap__curv_gate_eval(k->gate, p, t, k->nucur + L->con_off[t], K, hd);
    if (nk < 0) return MOCAP_E_INVALID;
    const int *map = k->res_map + k->res_map_at[p->n_res + t];
    for (int j = 0; nk > 0 && j < nb; ++j) {
      const int oj = L->var_off[bl[j]], tj = p->blocks[bl[j]].tsize;
      if (oj < 0) continue;
      for (int i = 0; i < nb; ++i) {
        const int rp = map[i * nb + j], ti = p->blocks[bl[i]].tsize;
        if (rp < 0) continue;
        for (int c = 0; c < tj; ++c) {
          double *col = k->Kx + k->Kp[oj + c] + rp;
          const int rmax = i == j ? c + 1 : ti;
          for (int r = 0; r < rmax; ++r) col[r] += K[(ko[i] + r) * nk + ko[j] + c];
        }
      }
    }
  }
  return MOCAP_OK;
}

static int kkt_factor(void *impl, double reg, const double *e, double *cost, double *max_violation) {
  mocap__kkt_cholmod *k = impl;
  if (!k || !(reg >= 0.0) || !isfinite(reg)) return MOCAP_E_INVALID;
  const double t0 = now_s();
  double total = 0.0, viol = 0.0;
  int finite = 1, st;
  k->factored = 0;
  k->failure = (mocap__pivot_failure){-1, MOCAP__PIVOT_NONE};
  k->an = 0.0;
  k->reg = reg;
  mocap__curv_gate_begin(k->gate);
  if (k->n) {
    memset(k->Kx, 0, (size_t)k->Kp[k->n] * sizeof *k->Kx);
    memset(k->rhs, 0, k->n * sizeof *k->rhs);
  }
  st = asm_residuals(k, e, &total, &finite);
  if (st == MOCAP_OK) st = asm_constraints(k, e, &viol, &finite);
  if (st == MOCAP_OK && k->curv && finite) st = asm_curvature(k);
  k->t_asm += now_s() - t0;
  if (st) return st;
  if (cost) *cost = total;
  if (max_violation) *max_violation = viol;
  if (!finite || !isfinite(total) || !all_finite(k->rhs, k->n)) return MOCAP_NAN;
  if (k->n == 0) {
    k->factored = 1;
    return MOCAP_OK;
  }
  const double t1 = now_s();
  /* Regularise the diagonal of the factorised matrix. */
  k->eps_dual = KKT_EPS;
  for (size_t j = 0; j < k->n_var; ++j) k->Kx[k->Kp[j + 1] - 1] += reg + KKT_PRIMAL_SHIFT;
  for (size_t j = k->n_var; j < k->n; ++j) k->Kx[k->Kp[j + 1] - 1] = -k->eps_dual;
  for (size_t j = 0; j < k->n; ++j) k->rhs[j] = -k->rhs[j];
  {
    const int *np = k->newpos;
    double *Px = k->Kperm->x;
    for (int q = 0; q < k->Kp[k->n]; ++q) Px[np[q]] = k->Kx[q];
  }
  st = MOCAP_OK;
  if (!cholmod_factorize(k->Kperm, k->F, &k->cc))
    st = k->cc.status == CHOLMOD_OUT_OF_MEMORY ? MOCAP_E_NOMEM : MOCAP_SINGULAR;
  else if (k->cc.status != CHOLMOD_OK || k->F->minor < k->F->n)
    st = MOCAP_SINGULAR;
  else if (k->F->is_super || k->F->is_ll || k->F->xtype != CHOLMOD_REAL)
    st = MOCAP_E_INVALID; /* the settings at create ask for exactly this factor type */
  if (st == MOCAP_SINGULAR) k->failure.kind = MOCAP__PIVOT_WHOLE;
  k->factored = st == MOCAP_OK;
  k->t_lin += now_s() - t1;
  return st;
}

/* The solution with the factorisation, refined against the unregularised
 * K0, z += F^{-1} (b - K0 z), until the backward error below meets
 * KKT_BACKWARD_TOL: each step shrinks the error of the shifted factorisation
 * by about eps / (eps + A H^-1 A^T), so heavily weighted problems need more
 * than the usual one or two. */
static int kkt_refine(mocap__kkt_cholmod *k) {
  double *y = k->y;
  const int *pinv = k->pinv;
  for (size_t j = 0; j < k->n; ++j) y[pinv[j]] = k->rhs[j];
  ldl_solve(k->F, y);
  for (size_t j = 0; j < k->n; ++j) k->sol[j] = y[pinv[j]];
  for (int it = 0;; ++it) {
    if (!all_finite(k->sol, k->n)) return MOCAP_NAN;
    /* Backward error of the refined solution, per block row of K0: the
     * constraint rows A dx = -c do not involve nu, so they are measured against
     * |c| + |A| |dx| only; a nu blown up by the regularisation of an
     * inconsistent system cannot hide their residual there. */
    kkt_matvec(k, k->sol, k->res);
    double rv = 0.0, rc = 0.0, gn = 0.0, cn = 0.0, dn = 0.0, zn = 0.0, kn = k->reg;
    for (size_t j = 0; j < k->n; ++j) {
      double e = fabs(k->rhs[j] - k->res[j]);
      if (j < k->n_var) {
        rv = KKT_MAX(rv, e);
        gn = KKT_MAX(gn, fabs(k->rhs[j]));
        dn = KKT_MAX(dn, fabs(k->sol[j]));
      } else {
        rc = KKT_MAX(rc, e);
        cn = KKT_MAX(cn, fabs(k->rhs[j]));
      }
      zn = KKT_MAX(zn, fabs(k->sol[j]));
    }
    /* H + reg I is positive semidefinite, so its largest entry is on its
     * diagonal (|h_ij| <= sqrt(h_ii h_jj)); A's was found during assembly. */
    for (size_t j = 0; j < k->n_var; ++j) kn = KKT_MAX(kn, k->Kx[k->Kp[j + 1] - 1] - KKT_PRIMAL_SHIFT);
    kn = KKT_MAX(kn, k->an);
    int ok = !(rv > KKT_BACKWARD_TOL * (gn + kn * zn) || rc > KKT_BACKWARD_TOL * (cn + k->an * dn));
    if ((ok && it >= KKT_REFINE_STEPS) || it >= KKT_REFINE_MAX) return ok ? MOCAP_OK : MOCAP_SINGULAR;
    for (size_t j = 0; j < k->n; ++j) y[pinv[j]] = k->rhs[j] - k->res[j]; /* res = K0 z from above */
    ldl_solve(k->F, y);
    for (size_t j = 0; j < k->n; ++j) k->sol[j] += y[pinv[j]];
  }
}

static int kkt_step(void *impl, double *dx, double *nu) {
  mocap__kkt_cholmod *k = impl;
  if (!k->factored || (k->n_var && !dx) || (k->n_con && !nu)) return MOCAP_E_INVALID;
  k->factored = 0; /* once per factorisation, as the interface says */
  if (k->n == 0) return MOCAP_OK;
  const double t0 = now_s();
  const int st = kkt_refine(k);
  k->t_lin += now_s() - t0;
  if (st) return st;
  if (k->n_var) memcpy(dx, k->sol, k->n_var * sizeof *dx);
  if (k->n_con) memcpy(nu, k->sol + k->n_var, k->n_con * sizeof *nu);
  return MOCAP_OK;
}

static int kkt_pd_norm(void *impl, const double *nu, double *pd) {
  mocap__kkt_cholmod *k = impl;
  return mocap__pd_norm_terms(k->p, k->L, nu, k->grad, k->pscratch, pd, NULL, NULL);
}

/* g^T dx and nu^T c from the right-hand side -[g; c] (kept for the
 * refinement). */
static int kkt_model(const void *impl, const double *dx, const double *nu, double *gdx, double *nuc) {
  const mocap__kkt_cholmod *k = impl;
  double a = 0.0, b = 0.0;
  for (size_t j = 0; j < k->n_var; ++j) a -= k->rhs[j] * dx[j];
  for (size_t j = 0; j < k->n_con; ++j) b -= k->rhs[k->n_var + j] * nu[j];
  *gdx = a, *nuc = b;
  return isfinite(a) && isfinite(b) ? MOCAP_OK : MOCAP_NAN;
}

static void kkt_stats(const void *impl, mocap__backend_stats *o) {
  const mocap__kkt_cholmod *k = impl;
  memset(o, 0, sizeof *o);
  for (size_t j = 0; j < k->n_con; ++j) o->con_sq += k->rhs[k->n_var + j] * k->rhs[k->n_var + j];
  o->assemble_s = k->t_asm;
  o->linear_s = k->t_lin;
  o->curvature_terms = mocap__curv_gate_added(k->gate);
  o->failure = k->failure;
}

static const mocap__backend_ops kkt_ops = {"cholmod", kkt_set_multipliers, kkt_factor, kkt_pd_norm, kkt_step,
                                           kkt_model, kkt_stats,           kkt_destroy};

