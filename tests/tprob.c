/* tprob.c: the test problems of tprob.h. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include <check.h>

#include "tprob.h"

tprob *tp_new(int cap_b, int cap_t) {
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

void tp_free(tprob *tp) {
  void *bufs[] = {tp->val, tp->size, tp->type, tp->constant, tp->stage, tp->t, tp};
  for (size_t i = 0; i < sizeof bufs / sizeof *bufs; ++i) free(bufs[i]);
}

double urand(unsigned *s) {
  *s = *s * 1103515245u + 12345u;
  return ((*s >> 8) & 0xffffff) / (double)0x1000000 * 2.0 - 1.0;
}

void rand_quat(unsigned *s, double q[4]) {
  double phi[3] = {2 * urand(s), 2 * urand(s), 2 * urand(s)};
  mocap_quat_exp(phi, q);
}

int tp_euc(tprob *tp, unsigned *s, int size) {
  int i = tp->nb++;
  tp->size[i] = size;
  tp->type[i] = MOCAP_BLOCK_EUCLIDEAN;
  for (int k = 0; k < size; ++k) tp->val[i][k] = urand(s);
  return i;
}

int tp_quat(tprob *tp, unsigned *s) {
  int i = tp->nb++;
  tp->size[i] = 4;
  tp->type[i] = MOCAP_BLOCK_QUATERNION;
  rand_quat(s, tp->val[i]);
  return i;
}

int tsize(const tprob *tp, int b) { return tp->type[b] == MOCAP_BLOCK_QUATERNION ? 3 : tp->size[b]; }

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
tterm *tp_lin(tprob *tp, unsigned *s, int is_con, int m, int nb, const int *blocks) {
  tterm *t = tp_term(tp, T_LIN, is_con, m, nb, blocks);
  for (int i = 0; i < nb; ++i)
    for (int k = 0; k < m * tp->size[blocks[i]]; ++k) t->A[i][k] = urand(s);
  for (int k = 0; k < m; ++k) t->b[k] = urand(s);
  return t;
}

tterm *tp_qlog(tprob *tp, unsigned *s, int q, double w) {
  tterm *t = tp_term(tp, T_QLOG, 0, 3, 1, &q);
  rand_quat(s, t->q0);
  t->w = w;
  return t;
}

tterm *tp_rot(tprob *tp, unsigned *s, int is_con, int q, int x, double w) {
  int bl[2] = {q, x};
  tterm *t = tp_term(tp, T_ROT, is_con, 3, 2, bl);
  for (int k = 0; k < 3; ++k) t->v[k] = urand(s);
  t->w = w;
  return t;
}

void tterm_eval(const tterm *t, double **params, double *r, double **Jt) {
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

mocap_problem *tp_build(tprob *tp) {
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

tprob *tp_singular_stage(unsigned seed, int S, int *x, int *y) {
  unsigned rs = seed;
  tprob *tp = tp_new(S + 1, 3 * S + 2);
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
  *y = tp_euc(tp, &rs, 2);
  tp->stage[*y] = 2;
  int by[2] = {*y, x[3]};
  tp_lin(tp, &rs, 0, 1, 2, by); /* one row: y's other direction has no curvature */
  return tp;
}
