/* test_kkt.c: the Gauss-Newton solver's general CHOLMOD KKT back end
 * (solvers/gn/kkt_cholmod.c, through the backend.h interface). Small
 * problems are built with the public problem API from test cost terms whose
 * tangent Jacobians the test knows (tprob.h); the back end's [dx; nu] is
 * compared with a dense LU solve of the same KKT system
 *   [H + reg I  A^T] [dx]     [g]      H = J^T J, g = J^T r (IRLS losses)
 *   [A          0  ] [nu] = - [c]
 * assembled here independently. The Riccati back end has its own suite
 * (test_riccati.c). */
#define _POSIX_C_SOURCE 200809L
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include <mocap/mocap.h>
#include <mocap/problem.h>

#include "problem/problem_internal.h"
#include "solvers/gn/backend.h"
#include "solvers/gn/layout.h"
#include "test_util.h"
#include "tprob.h"

/* Agreement of the sparse and the dense solution, relative to its norm. */
#define TOL_SOLVE 1e-8
/* Constraint satisfaction after one exact step of a linear problem. */
#define TOL_FEAS 1e-12
/* Finite-difference check of the test's own callbacks. */
#define TOL_FD 1e-6

/* ---- the dense reference ---- */

/* Solves M x = b (n x n, row-major, overwritten) by LU with partial pivoting;
 * returns 0 if a pivot vanishes. */
static int dense_lu_solve(double *M, double *b, int n) {
  for (int k = 0; k < n; ++k) {
    int piv = k;
    for (int i = k + 1; i < n; ++i)
      if (fabs(M[(size_t)i * n + k]) > fabs(M[(size_t)piv * n + k])) piv = i;
    if (M[(size_t)piv * n + k] == 0.0) return 0;
    if (piv != k) {
      for (int c = 0; c < n; ++c) {
        double tmp = M[(size_t)k * n + c];
        M[(size_t)k * n + c] = M[(size_t)piv * n + c];
        M[(size_t)piv * n + c] = tmp;
      }
      double tmp = b[k];
      b[k] = b[piv];
      b[piv] = tmp;
    }
    for (int i = k + 1; i < n; ++i) {
      double f = M[(size_t)i * n + k] / M[(size_t)k * n + k];
      if (f == 0.0) continue;
      for (int c = k; c < n; ++c) M[(size_t)i * n + c] -= f * M[(size_t)k * n + c];
      b[i] -= f * b[k];
    }
  }
  for (int i = n - 1; i >= 0; --i) {
    double acc = b[i];
    for (int c = i + 1; c < n; ++c) acc -= M[(size_t)i * n + c] * b[c];
    b[i] = acc / M[(size_t)i * n + i];
  }
  return 1;
}

typedef struct dense_ref {
  int n_var, n_con;
  double *z;          /* [dx; nu] */
  double cost, viol;
} dense_ref;

/* Assembles and solves the unregularised KKT system with the test's own
 * tangent Jacobians and numbering (free blocks in order, constraint rows in
 * order), as layout.h documents. */
static dense_ref dense_solve(const tprob *tp, double reg) {
  dense_ref d = {0};
  int *off = malloc((size_t)tp->nb * sizeof *off);
  for (int i = 0; i < tp->nb; ++i) {
    off[i] = tp->constant[i] ? -1 : d.n_var;
    if (!tp->constant[i]) d.n_var += tsize(tp, i);
  }
  for (int j = 0; j < tp->nt; ++j)
    if (tp->t[j].is_con) d.n_con += tp->t[j].m;
  int n = d.n_var + d.n_con, crow = d.n_var;
  double *M = calloc((size_t)n * n, sizeof *M);
  d.z = calloc((size_t)n, sizeof *d.z);
  double *rhs = d.z;
  for (int j = 0; j < tp->nt; ++j) {
    const tterm *t = &tp->t[j];
    double r[TM_MAX], Js[TB_MAX][TM_MAX * TS_MAX], *Jt[TB_MAX], *par[TB_MAX];
    for (int i = 0; i < t->nb; ++i) {
      Jt[i] = Js[i];
      par[i] = (double *)tp->val[t->blocks[i]];
    }
    tterm_eval(t, par, r, Jt);
    if (t->is_con) {
      for (int k = 0; k < t->m; ++k) {
        rhs[crow + k] = -r[k];
        if (fabs(r[k]) > d.viol) d.viol = fabs(r[k]);
        for (int i = 0; i < t->nb; ++i) {
          int o = off[t->blocks[i]], ts = tsize(tp, t->blocks[i]);
          if (o < 0) continue;
          for (int c = 0; c < ts; ++c) {
            M[(size_t)(crow + k) * n + o + c] += Jt[i][k * ts + c];
            M[(size_t)(o + c) * n + crow + k] += Jt[i][k * ts + c];
          }
        }
      }
      crow += t->m;
      continue;
    }
    double s = 0.0, rho[3] = {0, 1, 0};
    for (int k = 0; k < t->m; ++k) s += r[k] * r[k];
    rho[0] = s;
    if (t->loss.type != MOCAP_LOSS_NONE) mocap_loss_eval(&t->loss, s, rho);
    d.cost += 0.5 * rho[0];
    double w = sqrt(rho[1]);
    for (int a = 0; a < t->nb; ++a) {
      int oa = off[t->blocks[a]], ta = tsize(tp, t->blocks[a]);
      if (oa < 0) continue;
      for (int ca = 0; ca < ta; ++ca) {
        for (int k = 0; k < t->m; ++k) rhs[oa + ca] -= w * Jt[a][k * ta + ca] * w * r[k];
        for (int b = 0; b < t->nb; ++b) {
          int ob = off[t->blocks[b]], tb = tsize(tp, t->blocks[b]);
          if (ob < 0) continue;
          for (int cb = 0; cb < tb; ++cb) {
            double acc = 0.0;
            for (int k = 0; k < t->m; ++k) acc += Jt[a][k * ta + ca] * Jt[b][k * tb + cb];
            M[(size_t)(oa + ca) * n + ob + cb] += rho[1] * acc;
          }
        }
      }
    }
  }
  for (int i = 0; i < d.n_var; ++i) M[(size_t)i * n + i] += reg;
  ck_assert_int_eq(dense_lu_solve(M, rhs, n), 1);
  free(M);
  free(off);
  return d;
}

static double max_abs(const double *v, size_t n) {
  double m = 0.0;
  for (size_t i = 0; i < n; ++i) m = fmax(m, fabs(v[i]));
  return m;
}

/* Solves tp with the CHOLMOD back end and compares with the dense solve;
 * returns the sparse [dx; nu] (malloc'd). */
static double *check_against_dense(tprob *tp, double reg) {
  mocap_problem *p = tp_build(tp);
  mocap_check_result cr;
  int worst;
  ck_assert_int_eq(mocap_problem_check_jacobians(p, 0.0, &cr, &worst), MOCAP_OK);
  ck_assert_double_le(cr.max_rel_error, TOL_FD);

  mocap__layout L;
  ck_assert_int_eq(mocap__layout_init(&L, p), MOCAP_OK);
  dense_ref d = dense_solve(tp, reg);
  ck_assert_uint_eq(L.n_var, (size_t)d.n_var);
  ck_assert_uint_eq(L.n_con, (size_t)d.n_con);
  ck_assert_uint_eq(L.n_var, mocap_problem_num_variables(p));

  mocap__backend *k = NULL;
  ck_assert_int_eq(mocap__backend_create(MOCAP_GN_CHOLMOD, p, &L, NULL, &k, NULL), MOCAP_OK);
  size_t n = L.n_var + L.n_con;
  double *z = calloc(n + 1, sizeof *z), cost = -1, viol = -1;
  /* Twice: the second solve reuses the analysis and must give the same. */
  for (int rep = 0; rep < 2; ++rep) {
    ck_assert_int_eq(mocap__backend_solve(k, reg, z, z + L.n_var, &cost, &viol), MOCAP_OK);
    double err = 0.0;
    for (size_t i = 0; i < n; ++i) err = fmax(err, fabs(z[i] - d.z[i]));
    ck_assert_double_le(err, TOL_SOLVE * fmax(1.0, max_abs(d.z, n)));
    ck_assert_double_eq_tol(cost, d.cost, 1e-12 * fmax(1.0, d.cost));
    ck_assert_double_eq_tol(viol, d.viol, 1e-14);
  }
  double pc, pv;
  ck_assert_int_eq(mocap_problem_evaluate(p, &pc, &pv), MOCAP_OK);
  ck_assert_double_eq_tol(cost, pc, 1e-12 * fmax(1.0, pc));
  mocap__backend_destroy(&k);
  ck_assert_ptr_null(k);
  mocap__layout_free(&L);
  mocap_problem_destroy(&p);
  free(d.z);
  return z;
}

/* ---- tests ---- */

/* Linear least squares with linear constraints: one step is exact. */
START_TEST(test_linear_exact_step) {
  unsigned s = 11;
  tprob *tp = tp_new(8, 16);
  int x0 = tp_euc(tp, &s, 3), x1 = tp_euc(tp, &s, 2), xc = tp_euc(tp, &s, 4), x2 = tp_euc(tp, &s, 4);
  tp->constant[xc] = 1; /* excluded from the variables */
  int b01[2] = {x0, x1}, b12c[3] = {x1, x2, xc}, b0[1] = {x0}, b2c[2] = {x2, xc}, b20[2] = {x2, x0};
  tp_lin(tp, &s, 0, 4, 2, b01);
  tp_lin(tp, &s, 0, 5, 3, b12c);
  tp_lin(tp, &s, 0, 3, 1, b0);
  tp_lin(tp, &s, 0, 4, 2, b20);
  tp_lin(tp, &s, 1, 2, 2, b2c);
  tp_lin(tp, &s, 1, 1, 2, b01);
  double *z = check_against_dense(tp, 0.0);

  /* Apply the step: feasible to round-off, and optimal (a second solve
   * finds nothing more to do: dx = 0, and nu the true multipliers). */
  mocap_problem *p = tp_build(tp);
  mocap__layout L;
  ck_assert_int_eq(mocap__layout_init(&L, p), MOCAP_OK);
  for (int b = 0; b < tp->nb; ++b)
    if (L.var_off[b] >= 0)
      for (int c = 0; c < tp->size[b]; ++c) tp->val[b][c] += z[L.var_off[b] + c];
  double cost, viol;
  ck_assert_int_eq(mocap_problem_evaluate(p, &cost, &viol), MOCAP_OK);
  ck_assert_double_le(viol, TOL_FEAS);
  mocap__backend *k = NULL;
  ck_assert_int_eq(mocap__backend_create(MOCAP_GN_CHOLMOD, p, &L, NULL, &k, NULL), MOCAP_OK);
  double z2[32];
  ck_assert_int_eq(mocap__backend_solve(k, 0.0, z2, z2 + L.n_var, &cost, &viol), MOCAP_OK);
  ck_assert_double_le(max_abs(z2, L.n_var), 1e-10);
  ck_assert_double_le(viol, TOL_FEAS);
  for (size_t i = 0; i < L.n_con; ++i)
    ck_assert_double_eq_tol(z2[L.n_var + i], z[L.n_var + i], 1e-9 * fmax(1.0, fabs(z[L.n_var + i])));
  /* And it matches the dense solution at the new point (dx = 0 there). */
  dense_ref d = dense_solve(tp, 0.0);
  ck_assert_double_le(max_abs(d.z, (size_t)d.n_var), 1e-10);
  free(d.z);
  mocap__backend_destroy(&k);
  mocap__layout_free(&L);
  mocap_problem_destroy(&p);
  free(z);
  tp_free(tp);
}
END_TEST

/* Quaternion and Euclidean blocks, a Huber loss that is active, a
 * rotation constraint, a constant quaternion, Levenberg damping. */
START_TEST(test_quaternion_huber) {
  unsigned s = 5;
  tprob *tp = tp_new(12, 24);
  int q0 = tp_quat(tp, &s), q1 = tp_quat(tp, &s), qc = tp_quat(tp, &s);
  int x0 = tp_euc(tp, &s, 3), x1 = tp_euc(tp, &s, 3), y = tp_euc(tp, &s, 5);
  tp->constant[qc] = 1;
  tp_qlog(tp, &s, q0, 2.0);
  tterm *h = tp_qlog(tp, &s, q1, 3.0);
  h->loss.type = MOCAP_LOSS_HUBER;
  h->loss.scale = 0.1; /* |r| is O(1): the loss is in its linear part */
  tp_qlog(tp, &s, q1, 0.5);
  tp_rot(tp, &s, 0, q0, x0, 1.5);
  tterm *h2 = tp_rot(tp, &s, 0, qc, x1, 1.0);
  h2->loss.type = MOCAP_LOSS_HUBER;
  h2->loss.scale = 0.2;
  int bxy[3] = {x0, y, x1}, by[1] = {y}, bq[2] = {qc, y};
  tp_lin(tp, &s, 0, 6, 3, bxy);
  tp_lin(tp, &s, 0, 5, 1, by);
  tp_rot(tp, &s, 1, q1, x1, 1.0); /* R(q1) v = x1 */
  tp_lin(tp, &s, 1, 2, 2, bq);
  double *z = check_against_dense(tp, 1e-3);
  free(z);
  z = check_against_dense(tp, 0.0);
  free(z);
  tp_free(tp);
}
END_TEST

/* No constraints at all, Cauchy and soft-L1 losses. */
START_TEST(test_no_constraints_cauchy) {
  unsigned s = 23;
  tprob *tp = tp_new(12, 24);
  int q[3], x[3];
  for (int i = 0; i < 3; ++i) {
    q[i] = tp_quat(tp, &s);
    x[i] = tp_euc(tp, &s, 3);
  }
  for (int i = 0; i < 3; ++i) {
    tterm *t = tp_qlog(tp, &s, q[i], 1.0 + i);
    t->loss.type = MOCAP_LOSS_CAUCHY;
    t->loss.scale = 0.5;
    t = tp_rot(tp, &s, 0, q[i], x[(i + 1) % 3], 2.0);
    t->loss.type = i == 2 ? MOCAP_LOSS_SOFT_L1 : MOCAP_LOSS_CAUCHY;
    t->loss.scale = 0.3;
    int b[2] = {x[i], x[(i + 2) % 3]};
    tp_lin(tp, &s, 0, 3, 2, b);
  }
  double *z = check_against_dense(tp, 0.0);
  free(z);
  tp_free(tp);
}
END_TEST

/* H singular, KKT not: a block that appears only in constraints, and a block
 * whose residual has rank 1, completed by two constraint rows. */
START_TEST(test_singular_hessian) {
  unsigned s = 3;
  tprob *tp = tp_new(8, 8);
  int x = tp_euc(tp, &s, 3), u = tp_euc(tp, &s, 2), w = tp_euc(tp, &s, 2);
  int bx[1] = {x}, bu[1] = {u}, bxw[2] = {x, w};
  tterm *t = tp_lin(tp, &s, 0, 1, 1, bx); /* rank 1 */
  (void)t;
  tp_lin(tp, &s, 0, 2, 1, bu);
  tp_lin(tp, &s, 1, 2, 1, bx);  /* fixes x's null space */
  tp_lin(tp, &s, 1, 2, 2, bxw); /* w only here */
  double *z = check_against_dense(tp, 0.0);
  free(z);
  tp_free(tp);
}
END_TEST

/* Error paths: callback failure, NaN, a singular system, NULL safety. */
START_TEST(test_errors) {
  unsigned s = 9;
  tprob *tp = tp_new(4, 4);
  int x = tp_euc(tp, &s, 2), bx[1] = {x};
  tterm *r = tp_lin(tp, &s, 0, 2, 1, bx);
  tterm *c1 = tp_lin(tp, &s, 1, 1, 1, bx);
  tterm *c2 = tp_lin(tp, &s, 1, 1, 1, bx);
  mocap_problem *p = tp_build(tp);
  mocap__layout L;
  ck_assert_int_eq(mocap__layout_init(&L, p), MOCAP_OK);
  mocap__backend *k = NULL;
  ck_assert_int_eq(mocap__backend_create(MOCAP_GN_CHOLMOD, p, &L, NULL, &k, NULL), MOCAP_OK);
  double z[4], cost, viol;
  ck_assert_int_eq(mocap__backend_solve(k, 0.0, z, z + 2, &cost, &viol), MOCAP_OK);
  ck_assert_int_eq(mocap__backend_solve(k, -1.0, z, z + 2, &cost, &viol), MOCAP_E_INVALID);
  ck_assert_int_eq(mocap__backend_solve(k, NAN, z, z + 2, &cost, &viol), MOCAP_E_INVALID);
  r->fail = 1;
  ck_assert_int_eq(mocap__backend_solve(k, 0.0, z, z + 2, &cost, &viol), MOCAP_E_INVALID);
  r->fail = 0;
  c1->fail = 1;
  ck_assert_int_eq(mocap__backend_solve(k, 0.0, z, z + 2, &cost, &viol), MOCAP_E_INVALID);
  c1->fail = 0;
  r->nan = 1;
  ck_assert_int_eq(mocap__backend_solve(k, 0.0, z, z + 2, &cost, &viol), MOCAP_NAN);
  r->nan = 0;
  c2->nan = 1;
  ck_assert_int_eq(mocap__backend_solve(k, 0.0, z, z + 2, &cost, &viol), MOCAP_NAN);
  c2->nan = 0;
  /* Two parallel, inconsistent constraint rows: no solution exists, which
   * the regularisation would hide. */
  memcpy(c2->A[0], c1->A[0], 2 * sizeof(double));
  c2->b[0] = c1->b[0] + 1.0;
  ck_assert_int_eq(mocap__backend_solve(k, 0.0, z, z + 2, &cost, &viol), MOCAP_SINGULAR);
  /* Parallel and consistent: redundant but solvable. */
  c2->b[0] = c1->b[0];
  ck_assert_int_eq(mocap__backend_solve(k, 0.0, z, z + 2, &cost, &viol), MOCAP_OK);
  ck_assert_double_le(fabs(c1->A[0][0] * (tp->val[x][0] + z[0]) + c1->A[0][1] * (tp->val[x][1] + z[1]) -
                           c1->b[0]),
                      1e-9);
  mocap__backend_destroy(&k);
  mocap__backend_destroy(&k);
  mocap__backend_destroy(NULL);
  ck_assert_int_eq(mocap__backend_create(MOCAP_GN_CHOLMOD, p, NULL, NULL, &k, NULL), MOCAP_E_INVALID);
  mocap__layout_free(&L);
  mocap_problem_destroy(&p);
  tp_free(tp);
}
END_TEST

/* All blocks constant: nothing to solve, the cost is still evaluated. */
START_TEST(test_all_constant) {
  unsigned s = 4;
  tprob *tp = tp_new(2, 2);
  int x = tp_euc(tp, &s, 3), bx[1] = {x};
  tp->constant[x] = 1;
  tp_lin(tp, &s, 0, 2, 1, bx);
  mocap_problem *p = tp_build(tp);
  mocap__layout L;
  ck_assert_int_eq(mocap__layout_init(&L, p), MOCAP_OK);
  ck_assert_uint_eq(L.n_var, 0);
  mocap__backend *k = NULL;
  ck_assert_int_eq(mocap__backend_create(MOCAP_GN_CHOLMOD, p, &L, NULL, &k, NULL), MOCAP_OK);
  double cost = -1, viol = -1, pc;
  ck_assert_int_eq(mocap__backend_solve(k, 0.0, NULL, NULL, &cost, &viol), MOCAP_OK);
  ck_assert_int_eq(mocap_problem_evaluate(p, &pc, NULL), MOCAP_OK);
  ck_assert_double_eq_tol(cost, pc, 1e-15);
  ck_assert_double_gt(cost, 0.0);
  ck_assert_double_eq(viol, 0.0);
  mocap__backend_destroy(&k);
  mocap__layout_free(&L);
  mocap_problem_destroy(&p);
  tp_free(tp);
}
END_TEST

/* A banded chain like a motion-capture problem: per stage a quaternion and a
 * 6-vector, priors, couplings to the next stage, a rotation constraint per
 * stage; n_stages blocks pairs. */
static tprob *chain_problem(int n_stages, unsigned seed, int linear, int with_con) {
  unsigned s = seed;
  tprob *tp = tp_new(2 * n_stages + 1, 6 * n_stages);
  for (int t = 0; t < n_stages; ++t) {
    int q = linear ? tp_euc(tp, &s, 3) : tp_quat(tp, &s);
    int x = tp_euc(tp, &s, 6);
    int bq[1] = {q}, bx[1] = {x};
    if (linear)
      tp_lin(tp, &s, 0, 3, 1, bq);
    else
      tp_qlog(tp, &s, q, 1.0);
    tp_lin(tp, &s, 0, 4, 1, bx);
    if (t > 0) {
      int bb[4] = {q - 2, x - 2, q, x};
      tp_lin(tp, &s, 0, 6, 4, bb);
    }
    int bc[2] = {q, x};
    if (with_con) tp_lin(tp, &s, 1, 3, 2, bc);
  }
  return tp;
}

static double now(void) {
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

START_TEST(test_banded_against_dense) {
  tprob *tp = chain_problem(60, 77, 0, 1);
  /* A global block (a bias, say), added last, in a term with every stage's
   * orientation: its column is dense. */
  unsigned s = 8;
  int gb = tp_euc(tp, &s, 3);
  for (int t = 0; t < 60; ++t) {
    int b[2] = {2 * t, gb};
    tp_lin(tp, &s, 0, 3, 2, b);
  }
  double *z = check_against_dense(tp, 1e-6);
  free(z);
  tp_free(tp);
}
END_TEST

/* 2000 blocks (1000 stages): timing for information, and a real check that a
 * linear problem is solved in one step (feasible, then dx = 0). */
START_TEST(test_banded_large_timing) {
  tprob *tp = chain_problem(1000, 99, 1, 1);
  mocap_problem *p = tp_build(tp);
  mocap__layout L;
  ck_assert_int_eq(mocap__layout_init(&L, p), MOCAP_OK);
  size_t n = L.n_var + L.n_con;
  double t0 = now();
  mocap__backend *k = NULL;
  ck_assert_int_eq(mocap__backend_create(MOCAP_GN_CHOLMOD, p, &L, NULL, &k, NULL), MOCAP_OK);
  double t1 = now();
  double *z = malloc(n * sizeof *z), cost, viol;
  const int reps = 5;
  for (int i = 0; i < reps; ++i)
    ck_assert_int_eq(mocap__backend_solve(k, 0.0, z, z + L.n_var, &cost, &viol), MOCAP_OK);
  double t2 = now();
  printf("kkt_cholmod: %d blocks, n = %zu (%zu variables, %zu constraint rows): create %.2f ms, solve %.2f ms\n",
         tp->nb, n, L.n_var, L.n_con, 1e3 * (t1 - t0), 1e3 * (t2 - t1) / reps);
  for (int b = 0; b < tp->nb; ++b)
    for (int c = 0; c < tp->size[b]; ++c) tp->val[b][c] += z[L.var_off[b] + c];
  ck_assert_int_eq(mocap__backend_solve(k, 0.0, z, z + L.n_var, &cost, &viol), MOCAP_OK);
  ck_assert_double_le(viol, 1e-10);
  ck_assert_double_le(max_abs(z, L.n_var), 1e-8);
  free(z);
  mocap__backend_destroy(&k);
  mocap__layout_free(&L);
  mocap_problem_destroy(&p);
  tp_free(tp);
}
END_TEST


int main(void) {
  Suite *s = suite_create("kkt");
  TCase *tc = tcase_create("cholmod");
  tcase_set_timeout(tc, 60);
  tcase_add_test(tc, test_linear_exact_step);
  tcase_add_test(tc, test_quaternion_huber);
  tcase_add_test(tc, test_no_constraints_cauchy);
  tcase_add_test(tc, test_singular_hessian);
  tcase_add_test(tc, test_errors);
  tcase_add_test(tc, test_all_constant);
  tcase_add_test(tc, test_banded_against_dense);
  tcase_add_test(tc, test_banded_large_timing);
  suite_add_tcase(s, tc);
  return tu_run_suite(s);
}
