/* test_kkt.c: the Gauss-Newton solver's CHOLMOD KKT back end
 * (solvers/gn/kkt_cholmod.c), and the structured (Riccati) back end's
 * chunked mode (solvers/gn/riccati.c: checkpoints and re-factorisation when
 * the stages exceed its memory budget) against its all-in-memory mode and
 * against CHOLMOD. Small problems are built with the public
 * problem API from test cost terms whose tangent Jacobians the test knows;
 * the back end's [dx; nu] is compared with a dense LU solve of the same KKT
 * system
 *   [H + reg I  A^T] [dx]     [g]      H = J^T J, g = J^T r (IRLS losses)
 *   [A          0  ] [nu] = - [c]
 * assembled here independently. Quaternions are [w, x, y, z], Hamilton, with
 * the right perturbation q (x) Exp(delta) of problem.h. */
#define _POSIX_C_SOURCE 200809L
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include <mocap/mocap.h>
#include <mocap/problem.h>

#include "problem/problem_internal.h"
#include "solvers/gn/layout.h"
#include "solvers/gn/riccati.h"
#include "test_util.h"

/* Agreement of the sparse and the dense solution, relative to its norm. */
#define TOL_SOLVE 1e-8
/* Constraint satisfaction after one exact step of a linear problem. */
#define TOL_FEAS 1e-12
/* Finite-difference check of the test's own callbacks. */
#define TOL_FD 1e-6

/* ---- test cost terms ---- */

enum { T_LIN = 0, T_QLOG, T_ROT };
#define TB_MAX 4      /* blocks per test term */
#define TM_MAX 6      /* rows per test term */
#define TS_MAX 6      /* Euclidean block size */

typedef struct tterm {
  int kind;
  int is_con;
  int m, nb;
  int blocks[TB_MAX];
  /* LIN: r = sum_i A_i x_i - b, A_i row-major m x size_i. */
  double A[TB_MAX][TM_MAX * TS_MAX];
  double b[TM_MAX];
  /* QLOG: r = w Log(q0^c (x) q), one quaternion block.
   * ROT: r = w (R(q) v - x), blocks {q (quaternion), x (3)}. */
  double q0[4], v[3], w;
  mocap_loss loss;
  int fail;           /* the callback reports failure */
  int nan;            /* the callback returns a NaN residual */
  const struct tprob *tp;
} tterm;

typedef struct tprob {
  int nb, nt, cap_b, cap_t;
  double (*val)[TS_MAX];
  int *size, *type, *constant;
  int *stage;         /* per block, MOCAP_STAGE_NONE unless set */
  tterm *t;
} tprob;

static tprob *tp_new(int cap_b, int cap_t) {
  tprob *tp = calloc(1, sizeof *tp);
  tp->cap_b = cap_b;
  tp->cap_t = cap_t;
  tp->val = calloc((size_t)cap_b, sizeof *tp->val);
  tp->size = calloc((size_t)cap_b, sizeof(int));
  tp->type = calloc((size_t)cap_b, sizeof(int));
  tp->constant = calloc((size_t)cap_b, sizeof(int));
  tp->stage = malloc((size_t)cap_b * sizeof(int));
  for (int i = 0; i < cap_b; ++i) tp->stage[i] = MOCAP_STAGE_NONE;
  tp->t = calloc((size_t)cap_t, sizeof *tp->t);
  return tp;
}

static void tp_free(tprob *tp) {
  free(tp->val);
  free(tp->size);
  free(tp->type);
  free(tp->constant);
  free(tp->stage);
  free(tp->t);
  free(tp);
}

static double urand(unsigned *s) {
  *s = *s * 1103515245u + 12345u;
  return ((*s >> 8) & 0xffffff) / (double)0x1000000 * 2.0 - 1.0;
}

static void rand_quat(unsigned *s, double q[4]) {
  double phi[3] = {2 * urand(s), 2 * urand(s), 2 * urand(s)};
  mocap_quat_exp(phi, q);
}

static int tp_euc(tprob *tp, unsigned *s, int size) {
  int i = tp->nb++;
  tp->size[i] = size;
  tp->type[i] = MOCAP_BLOCK_EUCLIDEAN;
  for (int k = 0; k < size; ++k) tp->val[i][k] = urand(s);
  return i;
}

static int tp_quat(tprob *tp, unsigned *s) {
  int i = tp->nb++;
  tp->size[i] = 4;
  tp->type[i] = MOCAP_BLOCK_QUATERNION;
  rand_quat(s, tp->val[i]);
  return i;
}

static int tsize(const tprob *tp, int b) { return tp->type[b] == MOCAP_BLOCK_QUATERNION ? 3 : tp->size[b]; }

static tterm *tp_term(tprob *tp, int kind, int is_con, int m, int nb, const int *blocks) {
  tterm *t = &tp->t[tp->nt++];
  memset(t, 0, sizeof *t);
  t->kind = kind;
  t->is_con = is_con;
  t->m = m;
  t->nb = nb;
  t->w = 1.0;
  t->tp = tp;
  for (int i = 0; i < nb; ++i) t->blocks[i] = blocks[i];
  return t;
}

/* A linear term with random coefficients. */
static tterm *tp_lin(tprob *tp, unsigned *s, int is_con, int m, int nb, const int *blocks) {
  tterm *t = tp_term(tp, T_LIN, is_con, m, nb, blocks);
  for (int i = 0; i < nb; ++i)
    for (int k = 0; k < m * tp->size[blocks[i]]; ++k) t->A[i][k] = urand(s);
  for (int k = 0; k < m; ++k) t->b[k] = urand(s);
  return t;
}

static tterm *tp_qlog(tprob *tp, unsigned *s, int q, double w) {
  tterm *t = tp_term(tp, T_QLOG, 0, 3, 1, &q);
  rand_quat(s, t->q0);
  t->w = w;
  return t;
}

static tterm *tp_rot(tprob *tp, unsigned *s, int is_con, int q, int x, double w) {
  int bl[2] = {q, x};
  tterm *t = tp_term(tp, T_ROT, is_con, 3, 2, bl);
  for (int k = 0; k < 3; ++k) t->v[k] = urand(s);
  t->w = w;
  return t;
}

/* Residuals and TANGENT Jacobians (Jt[i] m x tsize_i, row-major, may be NULL). */
static void tterm_eval(const tterm *t, double **params, double *r, double **Jt) {
  const tprob *tp = t->tp;
  if (t->kind == T_LIN) {
    for (int k = 0; k < t->m; ++k) {
      double acc = -t->b[k];
      for (int i = 0; i < t->nb; ++i) {
        int n = tp->size[t->blocks[i]];
        for (int c = 0; c < n; ++c) acc += t->A[i][k * n + c] * params[i][c];
      }
      r[k] = acc;
    }
    for (int i = 0; i < t->nb; ++i) {
      if (!Jt || !Jt[i]) continue;
      if (tp->type[t->blocks[i]] == MOCAP_BLOCK_QUATERNION) {
        /* Linear in the ambient q: the tangent Jacobian is A_i plus_jacobian(q). */
        double P[12];
        mocap_quat_plus_jacobian(params[i], P);
        for (int k = 0; k < t->m; ++k)
          for (int c = 0; c < 3; ++c) {
            double acc = 0.0;
            for (int a = 0; a < 4; ++a) acc += t->A[i][k * 4 + a] * P[3 * a + c];
            Jt[i][k * 3 + c] = acc;
          }
      } else {
        memcpy(Jt[i], t->A[i], (size_t)(t->m * tp->size[t->blocks[i]]) * sizeof(double));
      }
    }
  } else if (t->kind == T_QLOG) {
    /* d Log(q0^c q Exp(d)) / d d = Jr^{-1}(phi). */
    double q0c[4], e[4], phi[3], Ji[9];
    mocap_quat_conj(t->q0, q0c);
    mocap_quat_mul(q0c, params[0], e);
    mocap_quat_log(e, phi);
    for (int k = 0; k < 3; ++k) r[k] = t->w * phi[k];
    if (Jt && Jt[0]) {
      mocap_so3_right_jacobian_inv(phi, Ji);
      for (int k = 0; k < 9; ++k) Jt[0][k] = t->w * Ji[k];
    }
  } else {
    /* d R(q Exp(d)) v / d d = -R(q) [v]x; d/dx = -I. */
    double Rv[3], R[9];
    mocap_quat_rotate(params[0], t->v, Rv);
    for (int k = 0; k < 3; ++k) r[k] = t->w * (Rv[k] - params[1][k]);
    if (Jt && Jt[0]) {
      mocap_quat_to_rotmat(params[0], R);
      const double *v = t->v;
      double S[9] = {0, -v[2], v[1], v[2], 0, -v[0], -v[1], v[0], 0};
      for (int a = 0; a < 3; ++a)
        for (int c = 0; c < 3; ++c) {
          double acc = 0.0;
          for (int k = 0; k < 3; ++k) acc += R[3 * a + k] * S[3 * k + c];
          Jt[0][3 * a + c] = -t->w * acc;
        }
    }
    if (Jt && Jt[1])
      for (int k = 0; k < 9; ++k) Jt[1][k] = (k % 4 == 0) ? -t->w : 0.0;
  }
}

/* The problem.h callback: ambient Jacobians (quaternions lifted). */
static int tterm_cb(void *user, double **params, double *r, double **jac) {
  const tterm *t = user;
  if (t->fail) return 0;
  double store[TB_MAX][TM_MAX * TS_MAX], *Jt[TB_MAX];
  for (int i = 0; i < t->nb; ++i) Jt[i] = (jac && jac[i]) ? store[i] : NULL;
  tterm_eval(t, params, r, jac ? Jt : NULL);
  if (t->nan) r[0] = NAN;
  if (!jac) return 1;
  for (int i = 0; i < t->nb; ++i) {
    if (!jac[i]) continue;
    if (t->tp->type[t->blocks[i]] == MOCAP_BLOCK_QUATERNION)
      mocap_quat_lift_jacobian(params[i], store[i], t->m, jac[i]);
    else
      memcpy(jac[i], store[i], (size_t)(t->m * t->tp->size[t->blocks[i]]) * sizeof(double));
  }
  return 1;
}

static mocap_problem *tp_build(tprob *tp) {
  mocap_problem *p = NULL;
  ck_assert_int_eq(mocap_problem_create(&p), MOCAP_OK);
  for (int i = 0; i < tp->nb; ++i) {
    ck_assert_int_eq(mocap_problem_add_block(p, tp->val[i], tp->size[i], tp->type[i], tp->stage[i]), i);
    if (tp->constant[i]) ck_assert_int_eq(mocap_problem_set_constant(p, i, 1), MOCAP_OK);
  }
  for (int j = 0; j < tp->nt; ++j) {
    tterm *t = &tp->t[j];
    int rc = t->is_con ? mocap_problem_add_constraint(p, tterm_cb, t, t->m, t->nb, t->blocks)
                       : mocap_problem_add_residual(p, tterm_cb, t, t->m, t->nb, t->blocks,
                                                    t->loss.type == MOCAP_LOSS_NONE ? NULL : &t->loss);
    ck_assert_int_ge(rc, 0);
  }
  return p;
}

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

  mocap__kkt_cholmod *k = NULL;
  ck_assert_int_eq(mocap__kkt_cholmod_create(p, &L, &k), MOCAP_OK);
  size_t n = L.n_var + L.n_con;
  double *z = calloc(n + 1, sizeof *z), cost = -1, viol = -1;
  /* Twice: the second solve reuses the analysis and must give the same. */
  for (int rep = 0; rep < 2; ++rep) {
    ck_assert_int_eq(mocap__kkt_cholmod_solve(k, reg, z, z + L.n_var, &cost, &viol), MOCAP_OK);
    double err = 0.0;
    for (size_t i = 0; i < n; ++i) err = fmax(err, fabs(z[i] - d.z[i]));
    ck_assert_double_le(err, TOL_SOLVE * fmax(1.0, max_abs(d.z, n)));
    ck_assert_double_eq_tol(cost, d.cost, 1e-12 * fmax(1.0, d.cost));
    ck_assert_double_eq_tol(viol, d.viol, 1e-14);
  }
  double pc, pv;
  ck_assert_int_eq(mocap_problem_evaluate(p, &pc, &pv), MOCAP_OK);
  ck_assert_double_eq_tol(cost, pc, 1e-12 * fmax(1.0, pc));
  mocap__kkt_cholmod_destroy(&k);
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
  mocap__kkt_cholmod *k = NULL;
  ck_assert_int_eq(mocap__kkt_cholmod_create(p, &L, &k), MOCAP_OK);
  double z2[32];
  ck_assert_int_eq(mocap__kkt_cholmod_solve(k, 0.0, z2, z2 + L.n_var, &cost, &viol), MOCAP_OK);
  ck_assert_double_le(max_abs(z2, L.n_var), 1e-10);
  ck_assert_double_le(viol, TOL_FEAS);
  for (size_t i = 0; i < L.n_con; ++i)
    ck_assert_double_eq_tol(z2[L.n_var + i], z[L.n_var + i], 1e-9 * fmax(1.0, fabs(z[L.n_var + i])));
  /* And it matches the dense solution at the new point (dx = 0 there). */
  dense_ref d = dense_solve(tp, 0.0);
  ck_assert_double_le(max_abs(d.z, (size_t)d.n_var), 1e-10);
  free(d.z);
  mocap__kkt_cholmod_destroy(&k);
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
  mocap__kkt_cholmod *k = NULL;
  ck_assert_int_eq(mocap__kkt_cholmod_create(p, &L, &k), MOCAP_OK);
  double z[4], cost, viol;
  ck_assert_int_eq(mocap__kkt_cholmod_solve(k, 0.0, z, z + 2, &cost, &viol), MOCAP_OK);
  ck_assert_int_eq(mocap__kkt_cholmod_solve(k, -1.0, z, z + 2, &cost, &viol), MOCAP_E_INVALID);
  ck_assert_int_eq(mocap__kkt_cholmod_solve(k, NAN, z, z + 2, &cost, &viol), MOCAP_E_INVALID);
  r->fail = 1;
  ck_assert_int_eq(mocap__kkt_cholmod_solve(k, 0.0, z, z + 2, &cost, &viol), MOCAP_E_INVALID);
  r->fail = 0;
  c1->fail = 1;
  ck_assert_int_eq(mocap__kkt_cholmod_solve(k, 0.0, z, z + 2, &cost, &viol), MOCAP_E_INVALID);
  c1->fail = 0;
  r->nan = 1;
  ck_assert_int_eq(mocap__kkt_cholmod_solve(k, 0.0, z, z + 2, &cost, &viol), MOCAP_NAN);
  r->nan = 0;
  c2->nan = 1;
  ck_assert_int_eq(mocap__kkt_cholmod_solve(k, 0.0, z, z + 2, &cost, &viol), MOCAP_NAN);
  c2->nan = 0;
  /* Two parallel, inconsistent constraint rows: no solution exists, which
   * the regularisation would hide. */
  memcpy(c2->A[0], c1->A[0], 2 * sizeof(double));
  c2->b[0] = c1->b[0] + 1.0;
  ck_assert_int_eq(mocap__kkt_cholmod_solve(k, 0.0, z, z + 2, &cost, &viol), MOCAP_SINGULAR);
  /* Parallel and consistent: redundant but solvable. */
  c2->b[0] = c1->b[0];
  ck_assert_int_eq(mocap__kkt_cholmod_solve(k, 0.0, z, z + 2, &cost, &viol), MOCAP_OK);
  ck_assert_double_le(fabs(c1->A[0][0] * (tp->val[x][0] + z[0]) + c1->A[0][1] * (tp->val[x][1] + z[1]) -
                           c1->b[0]),
                      1e-9);
  mocap__kkt_cholmod_destroy(&k);
  mocap__kkt_cholmod_destroy(&k);
  mocap__kkt_cholmod_destroy(NULL);
  ck_assert_int_eq(mocap__kkt_cholmod_create(p, NULL, &k), MOCAP_E_INVALID);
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
  mocap__kkt_cholmod *k = NULL;
  ck_assert_int_eq(mocap__kkt_cholmod_create(p, &L, &k), MOCAP_OK);
  double cost = -1, viol = -1, pc;
  ck_assert_int_eq(mocap__kkt_cholmod_solve(k, 0.0, NULL, NULL, &cost, &viol), MOCAP_OK);
  ck_assert_int_eq(mocap_problem_evaluate(p, &pc, NULL), MOCAP_OK);
  ck_assert_double_eq_tol(cost, pc, 1e-15);
  ck_assert_double_gt(cost, 0.0);
  ck_assert_double_eq(viol, 0.0);
  mocap__kkt_cholmod_destroy(&k);
  mocap__layout_free(&L);
  mocap_problem_destroy(&p);
  tp_free(tp);
}
END_TEST

/* nu^T c(x [+] d) for the constraint term t, d over its free blocks in order. */
static double curv_phi(mocap_problem *p, const mocap__term *t, const double *nu, const double *d) {
  const int *bl = mocap__term_blocks(p, t);
  double save[TB_MAX][TS_MAX], r[TM_MAX];
  int o = 0;
  for (int i = 0; i < t->n_blocks; ++i) {
    mocap__block *b = &p->blocks[bl[i]];
    memcpy(save[i], b->values, (size_t)b->size * sizeof(double));
    if (b->type == MOCAP_BLOCK_QUATERNION) {
      mocap_quat_plus(save[i], d + o, b->values);
      mocap_quat_normalize(b->values);
    } else {
      for (int k = 0; k < b->size; ++k) b->values[k] += d[o + k];
    }
    o += b->tsize;
  }
  ck_assert(mocap__term_eval(p, t, r, NULL, NULL));
  for (int i = 0; i < t->n_blocks; ++i)
    memcpy(p->blocks[bl[i]].values, save[i], (size_t)p->blocks[bl[i]].size * sizeof(double));
  double phi = 0.0;
  for (int a = 0; a < t->n_res; ++a) phi += nu[a] * r[a];
  return phi;
}

/* The constraint curvature (mocap__term_curvature) of a rotation constraint
 * w (R(q) v - x) against central second differences of nu^T c(x [+] d), the
 * Hessian on the manifold that Newton's method needs; the values are left
 * as they were, and zero multipliers give nothing to add. */
START_TEST(test_constraint_curvature) {
  for (unsigned seed = 1; seed <= 5; ++seed) {
    unsigned rs = seed * 7919u;
    tprob *tp = tp_new(2, 1);
    int q = tp_quat(tp, &rs), x = tp_euc(tp, &rs, 3);
    tp_rot(tp, &rs, 1, q, x, 2.0 + urand(&rs));
    mocap_problem *p = tp_build(tp);
    const mocap__term *t = &p->con[0];
    double nu[3] = {50.0 * urand(&rs), -80.0 * urand(&rs), 30.0 + 10.0 * urand(&rs)}, K[36], before[7];
    memcpy(before, tp->val[q], 4 * sizeof(double));
    memcpy(before + 4, tp->val[x], 3 * sizeof(double));
    unsigned lin = MOCAP__CURVATURE_PROBE;
    ck_assert_int_eq(mocap__term_curvature(p, t, nu, K, &lin), 6);
    ck_assert_uint_eq(lin, 2u); /* x (block 1) enters linearly, q does not */
    double K2[36];
    ck_assert_int_eq(mocap__term_curvature(p, t, nu, K2, &lin), 6); /* trusting the probe: the same K */
    ck_assert(!memcmp(K, K2, sizeof K));
    ck_assert(!memcmp(before, tp->val[q], 4 * sizeof(double)) && !memcmp(before + 4, tp->val[x], 3 * sizeof(double)));
    const double h = 1e-4;
    double worst = 0.0, scale = 0.0;
    for (int a = 0; a < 6; ++a)
      for (int b = 0; b < 6; ++b) {
        double d[6] = {0}, f[4];
        const double sa[4] = {1, 1, -1, -1}, sb[4] = {1, -1, 1, -1};
        for (int k = 0; k < 4; ++k) {
          memset(d, 0, sizeof d);
          d[a] += sa[k] * h;
          d[b] += sb[k] * h;
          f[k] = curv_phi(p, t, nu, d);
        }
        double ref = (f[0] - f[1] - f[2] + f[3]) / (4.0 * h * h);
        ck_assert_double_eq(K[a * 6 + b], K[b * 6 + a]);
        worst = fmax(worst, fabs(K[a * 6 + b] - ref));
        scale = fmax(scale, fabs(ref));
      }
    /* The rotation block is curved (|nu| |v| w ~ 100), the position block not. */
    ck_assert_double_gt(scale, 1.0);
    for (int a = 3; a < 6; ++a)
      for (int b = 0; b < 6; ++b) ck_assert_double_le(fabs(K[a * 6 + b]), 1e-6 * scale);
    ck_assert_double_le(worst, 1e-5 * scale);
    double zero[3] = {0, 0, 0};
    ck_assert_int_eq(mocap__term_curvature(p, t, zero, K, NULL), 0);
    mocap_problem_destroy(&p);
    tp_free(tp);
  }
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
  mocap__kkt_cholmod *k = NULL;
  ck_assert_int_eq(mocap__kkt_cholmod_create(p, &L, &k), MOCAP_OK);
  double t1 = now();
  double *z = malloc(n * sizeof *z), cost, viol;
  const int reps = 5;
  for (int i = 0; i < reps; ++i)
    ck_assert_int_eq(mocap__kkt_cholmod_solve(k, 0.0, z, z + L.n_var, &cost, &viol), MOCAP_OK);
  double t2 = now();
  printf("kkt_cholmod: %d blocks, n = %zu (%zu variables, %zu constraint rows): create %.2f ms, solve %.2f ms\n",
         tp->nb, n, L.n_var, L.n_con, 1e3 * (t1 - t0), 1e3 * (t2 - t1) / reps);
  for (int b = 0; b < tp->nb; ++b)
    for (int c = 0; c < tp->size[b]; ++c) tp->val[b][c] += z[L.var_off[b] + c];
  ck_assert_int_eq(mocap__kkt_cholmod_solve(k, 0.0, z, z + L.n_var, &cost, &viol), MOCAP_OK);
  ck_assert_double_le(viol, 1e-10);
  ck_assert_double_le(max_abs(z, L.n_var), 1e-8);
  free(z);
  mocap__kkt_cholmod_destroy(&k);
  mocap__layout_free(&L);
  mocap_problem_destroy(&p);
  tp_free(tp);
}
END_TEST

/* A stage whose coupled block is singular (a block y_2 seen by one rank-1
 * term only, and no damping): the Riccati back end damps that stage alone
 * (factor_stage) instead of failing, reports it, and gives the step of the
 * system damped there: on the x blocks the same, to round-off, as with the
 * damping on every stage (the other stages are well determined). */
START_TEST(test_riccati_stage_damping) {
  unsigned rs = 21;
  const int S = 6;
  tprob *tp = tp_new(S + 1, 3 * S + 2);
  int x[6];
  for (int t = 0; t < S; ++t) {
    x[t] = tp_euc(tp, &rs, 3);
    tp->stage[x[t]] = t;
    int b1[1] = {x[t]};
    tp_lin(tp, &rs, 0, 3, 1, b1);
    if (t > 0) {
      int b2[2] = {x[t - 1], x[t]};
      tp_lin(tp, &rs, 0, 3, 2, b2);
    }
  }
  int y = tp_euc(tp, &rs, 2);
  tp->stage[y] = 2;
  int by[2] = {y, x[3]};
  tp_lin(tp, &rs, 0, 1, 2, by); /* one row: y's other direction has no curvature */
  mocap_problem *p = tp_build(tp);
  mocap__layout L;
  ck_assert_int_eq(mocap__layout_init(&L, p), MOCAP_OK);
  mocap__kkt_riccati *k = NULL;
  ck_assert_int_eq(mocap__kkt_riccati_create(p, &L, &k), MOCAP_OK);
  double *dx0 = calloc(L.n_var + 1, sizeof *dx0), *dx1 = calloc(L.n_var + 1, sizeof *dx1), nu[1], c, v;
  int stages = -1;
  double delta = -1.0;
  ck_assert_int_eq(mocap__kkt_riccati_solve(k, 0.0, dx0, nu, &c, &v), MOCAP_OK);
  mocap__kkt_riccati_stage_damping(k, &stages, &delta);
  ck_assert_int_eq(stages, 1);
  ck_assert_double_eq(delta, 1e-12);
  ck_assert_int_eq(mocap__kkt_riccati_solve(k, 1e-12, dx1, nu, &c, &v), MOCAP_OK);
  mocap__kkt_riccati_stage_damping(k, &stages, &delta);
  ck_assert_int_eq(stages, 0);
  /* On the x blocks: y's undetermined direction gets whatever round-off of
   * its right-hand side the damping of 1e-12 divides. */
  double md = 0.0, mx = 0.0;
  for (size_t i = 0; i < L.n_var; ++i) ck_assert(isfinite(dx0[i]));
  for (int t = 0; t < S; ++t)
    for (int a = 0; a < 3; ++a) {
      const int i = L.var_off[x[t]] + a;
      md = fmax(md, fabs(dx0[i] - dx1[i]));
      mx = fmax(mx, fabs(dx1[i]));
    }
  printf("stage damping: |dx_x| %.3e, difference to the damping on every stage %.3e\n", mx, md);
  ck_assert_double_gt(mx, 1e-3);
  ck_assert_double_le(md, 1e-8 * mx);
  free(dx0), free(dx1);
  mocap__kkt_riccati_destroy(&k);
  mocap__layout_free(&L);
  mocap_problem_destroy(&p);
  tp_free(tp);
}
END_TEST

/* ---- the Riccati back end's chunked mode ---- */

static mocap_estimator *body_estimator(const char *model, double duration, double opt_rate, unsigned seed) {
  return tu_sim_estimator(model, duration, 60.0, opt_rate, seed);
}

static mocap_estimator *lower_body_estimator(double duration, double opt_rate, unsigned seed) {
  return body_estimator("models/lower_body.json", duration, opt_rate, seed);
}

/* Applies x <- x [+] dx on every free block (the solver's update). */
static void apply_step(mocap_problem *p, const mocap__layout *L, const double *dx) {
  for (int b = 0; b < mocap_problem_num_blocks(p); ++b) {
    if (L->var_off[b] < 0) continue;
    mocap_block_info bi;
    mocap_problem_block_info(p, b, &bi);
    const double *d = dx + L->var_off[b];
    if (bi.type == MOCAP_BLOCK_QUATERNION) {
      double q[4];
      mocap_quat_plus(bi.values, d, q);
      mocap_quat_normalize(q);
      memcpy(bi.values, q, sizeof q);
    } else {
      for (int i = 0; i < bi.size; ++i) bi.values[i] += d[i];
    }
  }
}

/* Budgets from "3 stage buffers" to "all but a few stages": the chunked
 * back end gives the all-in-memory back end's step, multipliers, cost and
 * primal-dual residual (the same operations on the same inputs: equal to
 * round-off), and CHOLMOD's step, over three Gauss-Newton steps. */
START_TEST(test_riccati_chunks_match) {
  mocap_estimator *e = lower_body_estimator(3.0, 10.0, 5);
  mocap_problem *p = mocap_estimator_problem(e);
  mocap__layout L;
  ck_assert_int_eq(mocap__layout_init(&L, p), MOCAP_OK);
  mocap__kkt_riccati *full = NULL;
  mocap__kkt_cholmod *chol = NULL;
  ck_assert_int_eq(mocap__kkt_riccati_create(p, &L, &full), MOCAP_OK);
  ck_assert_int_eq(mocap__kkt_cholmod_create(p, &L, &chol), MOCAP_OK);
  const int S = mocap__kkt_riccati_chunk(full);
  ck_assert_int_eq(S, (int)mocap_estimator_num_steps(e));
  const size_t budgets[] = {1, 400000, 800000};
  mocap__kkt_riccati *ch[3] = {NULL, NULL, NULL};
  for (int i = 0; i < 3; ++i) {
    ck_assert_int_eq(mocap__kkt_riccati_create_budget(p, &L, budgets[i], &ch[i]), MOCAP_OK);
    int K = mocap__kkt_riccati_chunk(ch[i]);
    printf("riccati chunks: budget %zu bytes: %d of %d stages per chunk, %zu bytes (all stages: %zu)\n", budgets[i], K,
           S, mocap__kkt_riccati_bytes(ch[i]), mocap__kkt_riccati_bytes(full));
    ck_assert_int_ge(K, 1);
    ck_assert_int_lt(K, S);
    ck_assert_uint_lt(mocap__kkt_riccati_bytes(ch[i]), mocap__kkt_riccati_bytes(full));
  }
  ck_assert_int_eq(mocap__kkt_riccati_chunk(ch[0]), 1);
  size_t nv = L.n_var, nc = L.n_con;
  double *dx0 = calloc(nv, sizeof *dx0), *nu0 = calloc(nc + 1, sizeof *nu0);
  double *dx1 = calloc(nv, sizeof *dx1), *nu1 = calloc(nc + 1, sizeof *nu1);
  double *dxc = calloc(nv, sizeof *dxc), *nuc = calloc(nc + 1, sizeof *nuc);
  double *nut = calloc(nc + 1, sizeof *nut);
  for (int it = 0; it < 3; ++it) {
    const double reg = 1e-9;
    double c0, v0, c1, v1, pd0, pd1;
    ck_assert_int_eq(mocap__kkt_riccati_factor(full, reg, &c0, &v0), MOCAP_OK);
    for (size_t i = 0; i < nc; ++i) nut[i] = 0.5 * nu0[i] + 1e-3 * (double)(i % 7);
    ck_assert_int_eq(mocap__kkt_riccati_pd_norm(full, nut, &pd0), MOCAP_OK);
    ck_assert_int_eq(mocap__kkt_riccati_step(full, dx0, nu0), MOCAP_OK);
    /* The step consumes the factorisation. */
    ck_assert_int_eq(mocap__kkt_riccati_step(full, dx0, nu0), MOCAP_E_INVALID);
    double mx = 0, mn = 0;
    for (size_t i = 0; i < nv; ++i) mx = fmax(mx, fabs(dx0[i]));
    for (size_t i = 0; i < nc; ++i) mn = fmax(mn, fabs(nu0[i]));
    ck_assert_double_gt(mx, 0.0);
    for (int b = 0; b < 3; ++b) {
      ck_assert_int_eq(mocap__kkt_riccati_factor(ch[b], reg, &c1, &v1), MOCAP_OK);
      ck_assert_int_eq(mocap__kkt_riccati_pd_norm(ch[b], nut, &pd1), MOCAP_OK);
      ck_assert_int_eq(mocap__kkt_riccati_step(ch[b], dx1, nu1), MOCAP_OK);
      double md = 0, mdn = 0;
      for (size_t i = 0; i < nv; ++i) md = fmax(md, fabs(dx1[i] - dx0[i]));
      for (size_t i = 0; i < nc; ++i) mdn = fmax(mdn, fabs(nu1[i] - nu0[i]));
      ck_assert_double_le(md, 1e-12 * fmax(1.0, mx));
      ck_assert_double_le(mdn, 1e-12 * fmax(1.0, mn));
      ck_assert_double_eq_tol(c1, c0, 1e-12 * fmax(1.0, c0));
      ck_assert_double_eq_tol(v1, v0, 1e-15);
      ck_assert_double_eq_tol(pd1, pd0, 1e-12 * fmax(1.0, pd0));
    }
    double cc, vc;
    ck_assert_int_eq(mocap__kkt_cholmod_solve(chol, reg, dxc, nuc, &cc, &vc), MOCAP_OK);
    double md = 0, mdn = 0;
    for (size_t i = 0; i < nv; ++i) md = fmax(md, fabs(dxc[i] - dx0[i]));
    for (size_t i = 0; i < nc; ++i) mdn = fmax(mdn, fabs(nuc[i] - nu0[i]));
    printf("riccati vs cholmod, step %d: |dx| %.3e diff %.3e, |nu| %.3e diff %.3e\n", it, mx, md, mn, mdn);
    ck_assert_double_le(md, 1e-6 * fmax(1.0, mx));
    ck_assert_double_le(mdn, 1e-6 * fmax(1.0, mn));
    ck_assert_double_eq_tol(cc, c0, 1e-9 * fmax(1.0, c0));
    apply_step(p, &L, dx0);
  }
  free(dx0), free(nu0), free(dx1), free(nu1), free(dxc), free(nuc), free(nut);
  for (int i = 0; i < 3; ++i) mocap__kkt_riccati_destroy(&ch[i]);
  mocap__kkt_riccati_destroy(&full);
  mocap__kkt_cholmod_destroy(&chol);
  mocap__layout_free(&L);
  mocap_estimator_destroy(&e);
}
END_TEST

/* With the constraint curvature (set_multipliers) the chunked back end still
 * repeats the all-in-memory one (to round-off) while the terms' curvature
 * decisions are made (the first factorisation probes every term, the later
 * ones add only those that matter); and the curvature does change the step.
 * Full body (unsensed segments: terms on and off). */
START_TEST(test_riccati_chunks_curvature) {
  mocap_estimator *e = body_estimator("models/full_body.json", 3.0, 20.0, 3);
  mocap_problem *p = mocap_estimator_problem(e);
  mocap__layout L;
  ck_assert_int_eq(mocap__layout_init(&L, p), MOCAP_OK);
  mocap__kkt_riccati *full = NULL, *ch = NULL, *plain = NULL;
  mocap__kkt_cholmod *chol = NULL;
  ck_assert_int_eq(mocap__kkt_cholmod_create(p, &L, &chol), MOCAP_OK);
  ck_assert_int_eq(mocap__kkt_riccati_create(p, &L, &full), MOCAP_OK);
  ck_assert_int_eq(mocap__kkt_riccati_create(p, &L, &plain), MOCAP_OK);
  ck_assert_int_eq(mocap__kkt_riccati_create_budget(p, &L, 1, &ch), MOCAP_OK);
  ck_assert_int_eq(mocap__kkt_riccati_chunk(ch), 1);
  size_t nv = L.n_var, nc = L.n_con;
  double *dx0 = calloc(nv, sizeof *dx0), *nu0 = calloc(nc + 1, sizeof *nu0);
  double *dx1 = calloc(nv, sizeof *dx1), *nu1 = calloc(nc + 1, sizeof *nu1);
  double *dxp = calloc(nv, sizeof *dxp), *nup = calloc(nc + 1, sizeof *nup);
  double *dxc = calloc(nv, sizeof *dxc), *nuc = calloc(nc + 1, sizeof *nuc);
  double c0, v0, c1, v1;
  const double reg = 1e-9;
  /* Two plain steps give multipliers near the solution's. */
  for (int it = 0; it < 2; ++it) {
    ck_assert_int_eq(mocap__kkt_riccati_solve(plain, reg, dx0, nu0, &c0, &v0), MOCAP_OK);
    apply_step(p, &L, dx0);
  }
  double worst_change = 0.0;
  for (int it = 0; it < 3; ++it) {
    mocap__kkt_riccati_set_multipliers(full, nu0);
    mocap__kkt_riccati_set_multipliers(ch, nu0);
    mocap__kkt_cholmod_set_multipliers(chol, nu0);
    ck_assert_int_eq(mocap__kkt_cholmod_solve(chol, reg, dxc, nuc, &c1, &v1), MOCAP_OK);
    ck_assert_int_eq(mocap__kkt_riccati_solve(plain, reg, dxp, nup, &c1, &v1), MOCAP_OK);
    ck_assert_int_eq(mocap__kkt_riccati_solve(ch, reg, dx1, nu1, &c1, &v1), MOCAP_OK);
    ck_assert_int_eq(mocap__kkt_riccati_solve(full, reg, dx0, nu0, &c0, &v0), MOCAP_OK);
    double mx = 0, mn = 0, md = 0, mdn = 0, mc = 0, mch = 0;
    for (size_t i = 0; i < nv; ++i) {
      mch = fmax(mch, fabs(dxc[i] - dx0[i]));
      mx = fmax(mx, fabs(dx0[i]));
      md = fmax(md, fabs(dx1[i] - dx0[i]));
      mc = fmax(mc, fabs(dxp[i] - dx0[i]));
    }
    for (size_t i = 0; i < nc; ++i) {
      mn = fmax(mn, fabs(nu0[i]));
      mdn = fmax(mdn, fabs(nu1[i] - nu0[i]));
    }
    printf("curvature, step %d: |dx| %.3e, chunked diff %.3e (nu %.3e), cholmod diff %.3e, plain Gauss-Newton's step "
           "differs by %.3e\n",
           it, mx, md, mdn, mch, mc);
    ck_assert_double_le(mch, 1e-6 * fmax(1e-3, mx)); /* CHOLMOD adds the same curvature */
    ck_assert_double_le(md, 1e-12 * fmax(1.0, mx));
    ck_assert_double_le(mdn, 1e-12 * fmax(1.0, mn));
    ck_assert_double_eq_tol(c1, c0, 1e-12 * fmax(1.0, c0));
    worst_change = fmax(worst_change, mc / fmax(mx, 1e-300));
    apply_step(p, &L, dx0);
  }
  ck_assert_double_gt(worst_change, 1e-6);
  free(dx0), free(nu0), free(dx1), free(nu1), free(dxp), free(nup), free(dxc), free(nuc);
  mocap__kkt_cholmod_destroy(&chol);
  mocap__kkt_riccati_destroy(&ch);
  mocap__kkt_riccati_destroy(&full);
  mocap__kkt_riccati_destroy(&plain);
  mocap__layout_free(&L);
  mocap_estimator_destroy(&e);
}
END_TEST

/* The largest |A dx + c| of the linearised constraints over all constraint
 * rows, and the largest |c|, at the problem's current values. */
static void lin_con_residual(const mocap_problem *p, const mocap__layout *L, const double *dx, double *res, double *cmax) {
  double r[MOCAP_PROBLEM_MAX_RESIDUALS], *J[MOCAP_PROBLEM_MAX_TERM_BLOCKS];
  int cols[MOCAP_PROBLEM_MAX_TERM_BLOCKS];
  double *jmem = malloc((size_t)MOCAP_PROBLEM_MAX_RESIDUALS * (MOCAP_PROBLEM_MAX_TERM_BLOCKS + 1) * MOCAP_PROBLEM_MAX_BLOCK_SIZE *
                        sizeof *jmem);
  ck_assert_ptr_nonnull(jmem);
  *res = 0.0;
  *cmax = 0.0;
  for (size_t n = 0; n < p->n_con; ++n) {
    const mocap__term *t = &p->con[n];
    const int *bl = mocap__term_blocks(p, t);
    ck_assert(mocap__term_eval_free(p, t, r, J, cols, jmem, NULL, NULL));
    for (int a = 0; a < t->n_res; ++a) {
      double v = r[a];
      for (int i = 0; i < t->n_blocks; ++i) {
        if (!J[i]) continue;
        const double *d = dx + L->var_off[bl[i]];
        for (int b = 0; b < cols[i]; ++b) v += J[i][a * cols[i] + b] * d[b];
      }
      *res = fmax(*res, fabs(v));
      *cmax = fmax(*cmax, fabs(r[a]));
    }
  }
  free(jmem);
}

/* The full body has 6 segments without a sensor: their positions appear in
 * no cost term, only in the joint constraints, so their block of H_ll is the
 * damping alone. The range-space elimination then needs the
 * augmented-Lagrangian term rho A^T A (riccati.c): without it the Riccati
 * steps violated the linearised joint constraints by ~1e-5 m and the
 * Gauss-Newton stalled at joint gaps of ~3e-5 m (docs/scale.md). Over four
 * Gauss-Newton steps the Riccati step satisfies A dx = -c to 1e-10 m and
 * agrees with CHOLMOD's (which refines against the unregularised system). */
START_TEST(test_riccati_unsensed_segments) {
  mocap_estimator *e = body_estimator("models/full_body.json", 3.0, 30.0, 2);
  mocap_problem *p = mocap_estimator_problem(e);
  mocap__layout L;
  ck_assert_int_eq(mocap__layout_init(&L, p), MOCAP_OK);
  mocap__kkt_riccati *ric = NULL;
  mocap__kkt_cholmod *chol = NULL;
  ck_assert_int_eq(mocap__kkt_riccati_create(p, &L, &ric), MOCAP_OK);
  ck_assert_int_eq(mocap__kkt_cholmod_create(p, &L, &chol), MOCAP_OK);
  size_t nv = L.n_var, nc = L.n_con;
  double *dx = calloc(nv, sizeof *dx), *nu = calloc(nc + 1, sizeof *nu);
  double *dxc = calloc(nv, sizeof *dxc), *nuc = calloc(nc + 1, sizeof *nuc);
  for (int it = 0; it < 4; ++it) {
    const double reg = 1e-9;
    double c0, v0, cc, vc, lres, cmax, lresc, cmaxc;
    ck_assert_int_eq(mocap__kkt_riccati_solve(ric, reg, dx, nu, &c0, &v0), MOCAP_OK);
    ck_assert_int_eq(mocap__kkt_cholmod_solve(chol, reg, dxc, nuc, &cc, &vc), MOCAP_OK);
    lin_con_residual(p, &L, dx, &lres, &cmax);
    lin_con_residual(p, &L, dxc, &lresc, &cmaxc);
    double mx = 0, md = 0, mn = 0, mdn = 0;
    for (size_t i = 0; i < nv; ++i) mx = fmax(mx, fabs(dxc[i])), md = fmax(md, fabs(dxc[i] - dx[i]));
    for (size_t i = 0; i < nc; ++i) mn = fmax(mn, fabs(nuc[i])), mdn = fmax(mdn, fabs(nuc[i] - nu[i]));
    printf("full body step %d: max|c| %.3e m, max|A dx + c| riccati %.3e cholmod %.3e m; |dx| %.3e diff %.3e, |nu| %.3e diff %.3e\n",
           it, cmax, lres, lresc, mx, md, mn, mdn);
    ck_assert_double_le(lres, 1e-10);
    ck_assert_double_le(md, 1e-6 * fmax(1.0, mx));
    ck_assert_double_le(mdn, 1e-6 * fmax(1.0, mn));
    ck_assert_double_eq_tol(cc, c0, 1e-9 * fmax(1.0, c0));
    apply_step(p, &L, dx);
  }
  free(dx), free(nu), free(dxc), free(nuc);
  mocap__kkt_riccati_destroy(&ric);
  mocap__kkt_cholmod_destroy(&chol);
  mocap__layout_free(&L);
  mocap_estimator_destroy(&e);
}
END_TEST

/* The tree elimination of the local blocks (riccati.c, tree_stage; docs/
 * local_elimination.md) against the dense one in the problem's block order:
 * on the full body (23 segments in a tree, 6 without a sensor) and the lower
 * body, over three Gauss-Newton steps, the same step and multipliers (to
 * 1e-10 relative), cost and primal-dual residual; also with chunks of 7
 * stages (re-factorised in the step pass, to 1e-12 of the unchunked tree
 * path). Every stage of these bodies is a tree. The factorisation times are
 * printed for information. */
#define TOL_TREE 1e-10
/* The KKT tree elimination (constraints eliminated node by node, not
 * through the dense M) rounds differently: measured 3e-10 relative on these
 * problems, where the dense path and CHOLMOD agree to 2e-10 - 2e-9. */
#define TOL_TREE_KKT 1e-9
static void tree_vs_dense(const char *model, double duration, double opt_rate, unsigned seed) {
  mocap_estimator *e = body_estimator(model, duration, opt_rate, seed);
  mocap_problem *p = mocap_estimator_problem(e);
  mocap__layout L;
  ck_assert_int_eq(mocap__layout_init(&L, p), MOCAP_OK);
  mocap__kkt_riccati *dn = NULL, *tr = NULL, *trc = NULL, *rs = NULL;
  ck_assert_int_eq(mocap__kkt_riccati_create_opts(p, &L, MOCAP__RICCATI_DEFAULT_BUDGET, MOCAP__RICCATI_LOCAL_DENSE, &dn),
                   MOCAP_OK);
  ck_assert_int_eq(mocap__kkt_riccati_create_opts(p, &L, MOCAP__RICCATI_DEFAULT_BUDGET, MOCAP__RICCATI_LOCAL_TREE_RS, &rs),
                   MOCAP_OK);
  ck_assert_int_eq(mocap__kkt_riccati_create_opts(p, &L, MOCAP__RICCATI_DEFAULT_BUDGET, MOCAP__RICCATI_LOCAL_TREE, &tr),
                   MOCAP_OK);
  const int S = mocap__kkt_riccati_chunk(tr);
  ck_assert_int_eq(S, (int)mocap_estimator_num_steps(e));
  ck_assert_int_eq(mocap__kkt_riccati_tree_stages(dn, NULL), 0);
  int nkkt = 0;
  ck_assert_int_eq(mocap__kkt_riccati_tree_stages(tr, &nkkt), S);
  ck_assert_int_eq(nkkt, S);
  ck_assert_int_eq(mocap__kkt_riccati_tree_stages(rs, &nkkt), S);
  ck_assert_int_eq(nkkt, 0);
  /* A budget of about 7 stages' store. */
  size_t per = mocap__kkt_riccati_bytes(tr) / (size_t)S;
  ck_assert_int_eq(mocap__kkt_riccati_create_opts(p, &L, 7 * per / 2, MOCAP__RICCATI_LOCAL_TREE, &trc), MOCAP_OK);
  ck_assert_int_lt(mocap__kkt_riccati_chunk(trc), S);
  ck_assert_int_eq(mocap__kkt_riccati_tree_stages(trc, NULL), S);
  size_t nv = L.n_var, nc = L.n_con;
  double *dx0 = calloc(nv, sizeof *dx0), *nu0 = calloc(nc + 1, sizeof *nu0);
  double *dx1 = calloc(nv, sizeof *dx1), *nu1 = calloc(nc + 1, sizeof *nu1);
  double *dx2 = calloc(nv, sizeof *dx2), *nu2 = calloc(nc + 1, sizeof *nu2);
  double *nut = calloc(nc + 1, sizeof *nut);
  double td = 0.0, tt = 0.0, trs = 0.0;
  double *dx3 = calloc(nv, sizeof *dx3), *nu3 = calloc(nc + 1, sizeof *nu3);
  for (int it = 0; it < 3; ++it) {
    const double reg = 1e-9;
    double c0, v0, c1, v1, c2, v2, pd0, pd1, pd2;
    double a = now();
    ck_assert_int_eq(mocap__kkt_riccati_factor(dn, reg, &c0, &v0), MOCAP_OK);
    double b = now();
    ck_assert_int_eq(mocap__kkt_riccati_factor(tr, reg, &c1, &v1), MOCAP_OK);
    double c = now();
    if (it > 0) td += b - a, tt += c - b; /* the first touches the stores' pages */
    ck_assert_int_eq(mocap__kkt_riccati_factor(trc, reg, &c2, &v2), MOCAP_OK);
    double c3, v3, d0 = now();
    ck_assert_int_eq(mocap__kkt_riccati_factor(rs, reg, &c3, &v3), MOCAP_OK);
    if (it > 0) trs += now() - d0;
    ck_assert_int_eq(mocap__kkt_riccati_step(rs, dx3, nu3), MOCAP_OK);
    for (size_t i = 0; i < nc; ++i) nut[i] = 0.5 * nu0[i] + 1e-3 * (double)(i % 5);
    ck_assert_int_eq(mocap__kkt_riccati_pd_norm(dn, nut, &pd0), MOCAP_OK);
    ck_assert_int_eq(mocap__kkt_riccati_pd_norm(tr, nut, &pd1), MOCAP_OK);
    ck_assert_int_eq(mocap__kkt_riccati_pd_norm(trc, nut, &pd2), MOCAP_OK);
    ck_assert_int_eq(mocap__kkt_riccati_step(dn, dx0, nu0), MOCAP_OK);
    ck_assert_int_eq(mocap__kkt_riccati_step(tr, dx1, nu1), MOCAP_OK);
    ck_assert_int_eq(mocap__kkt_riccati_step(trc, dx2, nu2), MOCAP_OK);
    double mx = 0, mn = 0, md = 0, mdn = 0, mdc = 0, mdnc = 0, mdr = 0, mdnr = 0;
    for (size_t i = 0; i < nv; ++i) {
      mx = fmax(mx, fabs(dx0[i]));
      md = fmax(md, fabs(dx1[i] - dx0[i]));
      mdc = fmax(mdc, fabs(dx2[i] - dx1[i]));
      mdr = fmax(mdr, fabs(dx3[i] - dx0[i]));
    }
    for (size_t i = 0; i < nc; ++i) {
      mn = fmax(mn, fabs(nu0[i]));
      mdn = fmax(mdn, fabs(nu1[i] - nu0[i]));
      mdnc = fmax(mdnc, fabs(nu2[i] - nu1[i]));
      mdnr = fmax(mdnr, fabs(nu3[i] - nu0[i]));
    }
    printf("%s vs dense, step %d: |dx| %.3e, |nu| %.3e; range-space tree diff %.3e, %.3e; KKT tree diff %.3e, %.3e; "
           "chunked KKT tree diff %.3e, %.3e\n",
           model, it, mx, mn, mdr, mdnr, md, mdn, mdc, mdnc);
    ck_assert_double_gt(mx, 0.0);
    ck_assert_double_le(mdr, TOL_TREE * fmax(1.0, mx));
    ck_assert_double_le(mdnr, TOL_TREE * fmax(1.0, mn));
    ck_assert_double_eq_tol(c3, c0, 1e-12 * fmax(1.0, c0));
    ck_assert_double_le(md, TOL_TREE_KKT * fmax(1.0, mx));
    ck_assert_double_le(mdn, TOL_TREE_KKT * fmax(1.0, mn));
    ck_assert_double_le(mdc, 1e-12 * fmax(1.0, mx));
    ck_assert_double_le(mdnc, 1e-12 * fmax(1.0, mn));
    ck_assert_double_eq_tol(c1, c0, 1e-12 * fmax(1.0, c0));
    ck_assert_double_eq_tol(c2, c1, 1e-12 * fmax(1.0, c1));
    ck_assert_double_eq_tol(v1, v0, 1e-15);
    ck_assert_double_eq_tol(pd1, pd0, TOL_TREE_KKT * fmax(1.0, pd0));
    ck_assert_double_eq_tol(pd2, pd1, 1e-12 * fmax(1.0, pd1));
    apply_step(p, &L, dx1);
  }
  printf("%s: %d stages, factorisation (assembly included) dense %.2f ms, tree %.2f ms (range-space %.2f ms); workspace per stage dense %.1f kB, "
         "tree %.1f kB\n",
         model, S, 1e3 * td / 2, 1e3 * tt / 2, 1e3 * trs / 2, 1e-3 * (double)mocap__kkt_riccati_bytes(dn) / S,
         1e-3 * (double)mocap__kkt_riccati_bytes(tr) / S);
  ck_assert_uint_lt(mocap__kkt_riccati_bytes(tr), mocap__kkt_riccati_bytes(dn));
  free(dx0), free(nu0), free(dx1), free(nu1), free(dx2), free(nu2), free(nut);
  mocap__kkt_riccati_destroy(&dn);
  mocap__kkt_riccati_destroy(&tr);
  mocap__kkt_riccati_destroy(&trc);
  mocap__kkt_riccati_destroy(&rs);
  free(dx3), free(nu3);
  mocap__layout_free(&L);
  mocap_estimator_destroy(&e);
}

START_TEST(test_riccati_tree_matches_dense) {
  tree_vs_dense("models/full_body.json", 3.0, 30.0, 3);
  tree_vs_dense("models/lower_body.json", 3.0, 20.0, 4);
}
END_TEST

/* r = w (sum_i c_i x_i - b) over Euclidean 3-blocks x_i (a test term). */
typedef struct {
  int n;
  double c[3], w, b[3];
} lin3_term;

static int lin3_cost(void *user, double **params, double *res, double **jac) {
  const lin3_term *lt = user;
  for (int a = 0; a < 3; ++a) {
    res[a] = -lt->b[a];
    for (int i = 0; i < lt->n; ++i) res[a] += lt->c[i] * params[i][a];
    res[a] *= lt->w;
  }
  if (!jac) return 1;
  for (int i = 0; i < lt->n; ++i)
    if (jac[i]) {
      memset(jac[i], 0, 9 * sizeof(double));
      for (int a = 0; a < 3; ++a) jac[i][4 * a] = lt->w * lt->c[i];
    }
  return 1;
}

/* The problem's block index of the values at v (-1 if none). */
static int block_of(const mocap_problem *p, const double *v) {
  for (int b = 0; b < mocap_problem_num_blocks(p); ++b) {
    mocap_block_info bi;
    mocap_problem_block_info(p, b, &bi);
    if (bi.values == v) return b;
  }
  return -1;
}

/* The tree elimination's fallback and its border: on the full body, a term
 * tying the two hands' positions at one stage closes a cycle in that
 * stage's pattern (the stage falls back to the dense elimination), and a
 * global block g (held by a prior) tied to the head's position at another
 * stage gives a tree stage a border block H_lb. The step agrees with the
 * dense path (1e-10) and with CHOLMOD (1e-6), over two Gauss-Newton steps. */
START_TEST(test_riccati_tree_fallback_and_border) {
  mocap_estimator *e = body_estimator("models/full_body.json", 3.0, 30.0, 6);
  mocap_problem *p = mocap_estimator_problem(e);
  /* Segments: 6 head, 10 r_hand, 14 l_hand (models/full_body.json). */
  const size_t t1 = 20, t2 = 40;
  int rh = block_of(p, mocap_estimator_segment_pos(e, t1, 10)), lh = block_of(p, mocap_estimator_segment_pos(e, t1, 14));
  int hd = block_of(p, mocap_estimator_segment_pos(e, t2, 6));
  ck_assert_int_ge(rh, 0);
  ck_assert_int_ge(lh, 0);
  ck_assert_int_ge(hd, 0);
  double g[3] = {0.1, -0.2, 1.5};
  int gb = mocap_problem_add_block(p, g, 3, MOCAP_BLOCK_EUCLIDEAN, MOCAP_STAGE_NONE);
  ck_assert_int_ge(gb, 0);
  lin3_term hands = {2, {1.0, -1.0, 0.0}, 10.0, {0.0, 0.4, 0.0}}, head = {2, {1.0, -1.0, 0.0}, 3.0, {0.0, 0.0, 0.0}},
            prior = {1, {1.0, 0.0, 0.0}, 1.0, {0.0, 0.0, 1.6}};
  int b1[2] = {rh, lh}, b2[2] = {hd, gb}, b3[1] = {gb};
  ck_assert_int_ge(mocap_problem_add_residual(p, lin3_cost, &hands, 3, 2, b1, NULL), 0);
  ck_assert_int_ge(mocap_problem_add_residual(p, lin3_cost, &head, 3, 2, b2, NULL), 0);
  ck_assert_int_ge(mocap_problem_add_residual(p, lin3_cost, &prior, 3, 1, b3, NULL), 0);
  /* A constraint p_neck = its current value on the head's and the neck's
   * positions at stage t3: its lowest node is the head, where its rows are
   * zero, so the KKT tree elimination meets a rank-deficient A_jj there and
   * that stage falls back to the range-space tree at the first factorisation. */
  const size_t t3 = 30;
  int hd3 = block_of(p, mocap_estimator_segment_pos(e, t3, 6)), nk3 = block_of(p, mocap_estimator_segment_pos(e, t3, 5));
  ck_assert_int_ge(hd3, 0);
  ck_assert_int_ge(nk3, 0);
  const double *pn = mocap_estimator_segment_pos(e, t3, 5);
  lin3_term fixn = {2, {0.0, 1.0, 0.0}, 1.0, {pn[0], pn[1], pn[2]}};
  int b4[2] = {hd3, nk3};
  ck_assert_int_ge(mocap_problem_add_constraint(p, lin3_cost, &fixn, 3, 2, b4), 0);
  mocap__layout L;
  ck_assert_int_eq(mocap__layout_init(&L, p), MOCAP_OK);
  mocap__kkt_riccati *dn = NULL, *tr = NULL;
  mocap__kkt_cholmod *chol = NULL;
  ck_assert_int_eq(mocap__kkt_riccati_create_opts(p, &L, MOCAP__RICCATI_DEFAULT_BUDGET, MOCAP__RICCATI_LOCAL_DENSE, &dn),
                   MOCAP_OK);
  ck_assert_int_eq(mocap__kkt_riccati_create_opts(p, &L, MOCAP__RICCATI_DEFAULT_BUDGET, MOCAP__RICCATI_LOCAL_TREE, &tr),
                   MOCAP_OK);
  ck_assert_int_eq(mocap__kkt_cholmod_create(p, &L, &chol), MOCAP_OK);
  const int S = mocap__kkt_riccati_chunk(tr);
  int nkkt = 0;
  ck_assert_int_eq(mocap__kkt_riccati_tree_stages(tr, &nkkt), S - 1);
  ck_assert_int_eq(nkkt, S - 2); /* t2 has a border block: the range-space tree */
  size_t nv = L.n_var, nc = L.n_con;
  double *dx0 = calloc(nv, sizeof *dx0), *nu0 = calloc(nc + 1, sizeof *nu0);
  double *dx1 = calloc(nv, sizeof *dx1), *nu1 = calloc(nc + 1, sizeof *nu1);
  double *dxc = calloc(nv, sizeof *dxc), *nuc = calloc(nc + 1, sizeof *nuc);
  for (int it = 0; it < 2; ++it) {
    const double reg = 1e-9;
    double c0, v0, c1, v1, cc, vc;
    ck_assert_int_eq(mocap__kkt_riccati_solve(dn, reg, dx0, nu0, &c0, &v0), MOCAP_OK);
    ck_assert_int_eq(mocap__kkt_riccati_solve(tr, reg, dx1, nu1, &c1, &v1), MOCAP_OK);
    ck_assert_int_eq(mocap__kkt_cholmod_solve(chol, reg, dxc, nuc, &cc, &vc), MOCAP_OK);
    double mx = 0, mn = 0, md = 0, mdn = 0, mdc = 0;
    for (size_t i = 0; i < nv; ++i) {
      mx = fmax(mx, fabs(dx0[i]));
      md = fmax(md, fabs(dx1[i] - dx0[i]));
      mdc = fmax(mdc, fabs(dxc[i] - dx1[i]));
    }
    for (size_t i = 0; i < nc; ++i) mn = fmax(mn, fabs(nu0[i])), mdn = fmax(mdn, fabs(nu1[i] - nu0[i]));
    printf("fallback and border, step %d: |dx| %.3e tree-dense %.3e cholmod-tree %.3e, |nu| %.3e tree-dense %.3e\n", it,
           mx, md, mdc, mn, mdn);
    ck_assert_int_eq(mocap__kkt_riccati_tree_stages(tr, &nkkt), S - 1);
    ck_assert_int_eq(nkkt, S - 3); /* and t3 switched to it */
    ck_assert_double_gt(fabs(dx1[L.var_off[gb]]), 0.0);
    ck_assert_double_le(md, TOL_TREE_KKT * fmax(1.0, mx));
    ck_assert_double_le(mdn, TOL_TREE_KKT * fmax(1.0, mn));
    ck_assert_double_le(mdc, 1e-6 * fmax(1.0, mx));
    ck_assert_double_eq_tol(c1, c0, 1e-12 * fmax(1.0, c0));
    apply_step(p, &L, dx1);
  }
  free(dx0), free(nu0), free(dx1), free(nu1), free(dxc), free(nuc);
  mocap__kkt_riccati_destroy(&dn);
  mocap__kkt_riccati_destroy(&tr);
  mocap__kkt_cholmod_destroy(&chol);
  mocap__layout_free(&L);
  mocap_estimator_destroy(&e);
}
END_TEST

int main(void) {
  Suite *s = suite_create("kkt");
  TCase *tc = tcase_create("cholmod");
  tcase_set_timeout(tc, 60);
  tcase_add_test(tc, test_linear_exact_step);
  tcase_add_test(tc, test_constraint_curvature);
  tcase_add_test(tc, test_quaternion_huber);
  tcase_add_test(tc, test_no_constraints_cauchy);
  tcase_add_test(tc, test_singular_hessian);
  tcase_add_test(tc, test_errors);
  tcase_add_test(tc, test_all_constant);
  tcase_add_test(tc, test_banded_against_dense);
  tcase_add_test(tc, test_banded_large_timing);
  suite_add_tcase(s, tc);
  TCase *tr = tcase_create("riccati");
  tcase_set_timeout(tr, 60);
  tcase_add_test(tr, test_riccati_chunks_match);
  tcase_add_test(tr, test_riccati_stage_damping);
  tcase_add_test(tr, test_riccati_chunks_curvature);
  tcase_add_test(tr, test_riccati_unsensed_segments);
  tcase_add_test(tr, test_riccati_tree_matches_dense);
  tcase_add_test(tr, test_riccati_tree_fallback_and_border);
  suite_add_tcase(s, tr);
  return tu_run_suite(s);
}
