/* tprob.h: small test problems built from test cost terms whose tangent
 * Jacobians the tests know (linear terms, a quaternion's log against a
 * reference, a rotated vector against a position), for the solver's back-end
 * and problem tests (test_kkt, test_riccati, test_problem, test_gn).
 * Quaternions are [w, x, y, z], Hamilton, with the right perturbation
 * q (x) Exp(delta) of problem.h. */
#ifndef MOCAP_TEST_TPROB_H
#define MOCAP_TEST_TPROB_H

#include <mocap/mocap.h>
#include <mocap/problem.h>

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

tprob *tp_new(int cap_b, int cap_t);
void tp_free(tprob *tp);
/* Uniform in [-1, 1) from the seed *s (advanced). */
double urand(unsigned *s);
void rand_quat(unsigned *s, double q[4]);
/* A Euclidean block of the given size / a quaternion block, random values;
 * returns its index. */
int tp_euc(tprob *tp, unsigned *s, int size);
int tp_quat(tprob *tp, unsigned *s);
/* Tangent size of block b. */
int tsize(const tprob *tp, int b);
/* A linear term with random coefficients (a constraint when is_con). */
tterm *tp_lin(tprob *tp, unsigned *s, int is_con, int m, int nb, const int *blocks);
tterm *tp_qlog(tprob *tp, unsigned *s, int q, double w);
tterm *tp_rot(tprob *tp, unsigned *s, int is_con, int q, int x, double w);
/* Residuals and TANGENT Jacobians (Jt[i] m x tsize_i, row-major, may be NULL). */
void tterm_eval(const tterm *t, double **params, double *r, double **Jt);
/* A chain of S >= 4 stages of one 3-vector x_t each (a prior, and a term
 * with the previous stage's), and a 2-vector y at stage 2 in one rank-1 term
 * with x_3 only: y's other direction has no curvature, so stage 2's coupled
 * block is singular without damping. x gets the S blocks, y the last. */
tprob *tp_singular_stage(unsigned seed, int S, int *x, int *y);
/* The problem of tp (blocks with their stages and constant flags, terms). */
mocap_problem *tp_build(tprob *tp);

#endif
