/* test_problem.c: the solver-neutral problem module (problem/, problem.h)
 * on its own: validation of blocks and terms, counts and introspection, the
 * robust losses and their IRLS rescaling, a term's evaluation with its
 * quaternion Jacobians mapped to the tangent, the problem's cost and
 * violation, the constraint curvature by differences, and the Jacobian
 * checker. Test terms from tprob.h where they fit. */
#define _POSIX_C_SOURCE 200809L
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <mocap/mocap.h>
#include <mocap/problem.h>

#include "problem/problem_internal.h"
#include "test_util.h"
#include "tprob.h"

static int lin2_cost(void *user, double **x, double *r, double **J) {
  const double *b = user;
  r[0] = x[0][0] - b[0];
  r[1] = 2.0 * x[0][1] - b[1];
  if (J && J[0]) J[0][0] = 1, J[0][1] = 0, J[0][2] = 0, J[0][3] = 2;
  return 1;
}

/* Bad blocks and terms are refused with MOCAP_E_INVALID and leave the
 * problem as it was; good ones get consecutive indices; NULL is safe. */
START_TEST(test_validation) {
  mocap_problem *p = NULL;
  ck_assert_int_eq(mocap_problem_create(NULL), MOCAP_E_INVALID);
  ck_assert_int_eq(mocap_problem_create(&p), MOCAP_OK);
  double x[4] = {1, 0, 0, 0}, y[2] = {0.5, -1}, big[MOCAP_PROBLEM_MAX_BLOCK_SIZE + 1];
  memset(big, 0, sizeof big);
  ck_assert_int_eq(mocap_problem_add_block(p, NULL, 2, MOCAP_BLOCK_EUCLIDEAN, 0), MOCAP_E_INVALID);
  ck_assert_int_eq(mocap_problem_add_block(p, y, 0, MOCAP_BLOCK_EUCLIDEAN, 0), MOCAP_E_INVALID);
  ck_assert_int_eq(mocap_problem_add_block(p, big, MOCAP_PROBLEM_MAX_BLOCK_SIZE + 1, MOCAP_BLOCK_EUCLIDEAN, 0),
                   MOCAP_E_INVALID);
  ck_assert_int_eq(mocap_problem_add_block(p, x, 3, MOCAP_BLOCK_QUATERNION, 0), MOCAP_E_INVALID);
  ck_assert_int_eq(mocap_problem_add_block(p, x, 4, (mocap_block_type)7, 0), MOCAP_E_INVALID);
  ck_assert_int_eq(mocap_problem_add_block(p, x, 4, MOCAP_BLOCK_QUATERNION, MOCAP_STAGE_NONE - 1), MOCAP_E_INVALID);
  ck_assert_int_eq(mocap_problem_num_blocks(p), 0);
  ck_assert_int_eq(mocap_problem_add_block(p, x, 4, MOCAP_BLOCK_QUATERNION, 3), 0);
  ck_assert_int_eq(mocap_problem_add_block(p, y, 2, MOCAP_BLOCK_EUCLIDEAN, MOCAP_STAGE_NONE), 1);
  ck_assert_int_eq(mocap_problem_set_constant(p, 2, 1), MOCAP_E_INVALID);
  ck_assert_int_eq(mocap_problem_set_constant(p, -1, 1), MOCAP_E_INVALID);
  double b[2] = {1, 2};
  int one[1] = {1}, twice[2] = {1, 1}, out[1] = {2};
  mocap_loss bad_type = {(mocap_loss_type)9, 1.0}, bad_scale = {MOCAP_LOSS_HUBER, 0.0};
  ck_assert_int_eq(mocap_problem_add_residual(p, NULL, b, 2, 1, one, NULL), MOCAP_E_INVALID);
  ck_assert_int_eq(mocap_problem_add_residual(p, lin2_cost, b, 0, 1, one, NULL), MOCAP_E_INVALID);
  ck_assert_int_eq(mocap_problem_add_residual(p, lin2_cost, b, MOCAP_PROBLEM_MAX_RESIDUALS + 1, 1, one, NULL),
                   MOCAP_E_INVALID);
  ck_assert_int_eq(mocap_problem_add_residual(p, lin2_cost, b, 2, 0, one, NULL), MOCAP_E_INVALID);
  ck_assert_int_eq(mocap_problem_add_residual(p, lin2_cost, b, 2, MOCAP_PROBLEM_MAX_TERM_BLOCKS + 1, one, NULL),
                   MOCAP_E_INVALID);
  ck_assert_int_eq(mocap_problem_add_residual(p, lin2_cost, b, 2, 1, NULL, NULL), MOCAP_E_INVALID);
  ck_assert_int_eq(mocap_problem_add_residual(p, lin2_cost, b, 2, 1, out, NULL), MOCAP_E_INVALID);
  ck_assert_int_eq(mocap_problem_add_residual(p, lin2_cost, b, 2, 2, twice, NULL), MOCAP_E_INVALID);
  ck_assert_int_eq(mocap_problem_add_residual(p, lin2_cost, b, 2, 1, one, &bad_type), MOCAP_E_INVALID);
  ck_assert_int_eq(mocap_problem_add_residual(p, lin2_cost, b, 2, 1, one, &bad_scale), MOCAP_E_INVALID);
  ck_assert_int_eq(mocap_problem_num_residual_blocks(p), 0);
  mocap_loss huber = {MOCAP_LOSS_HUBER, 0.5};
  ck_assert_int_eq(mocap_problem_add_residual(p, lin2_cost, b, 2, 1, one, &huber), 0);
  ck_assert_int_eq(mocap_problem_add_constraint(p, lin2_cost, b, 2, 1, one), 0);
  ck_assert_int_eq(mocap_problem_add_constraint(p, lin2_cost, b, 2, 1, out), MOCAP_E_INVALID);
  ck_assert_int_eq(mocap_problem_num_constraint_blocks(p), 1);
  mocap_problem_destroy(&p);
  ck_assert_ptr_null(p);
  mocap_problem_destroy(&p);
  mocap_problem_destroy(NULL);
  ck_assert_int_eq(mocap_problem_num_blocks(NULL), 0);
  ck_assert_uint_eq(mocap_problem_num_variables(NULL), 0);
}
END_TEST

/* Counts (tangent sizes, constant blocks left out) and what the info calls
 * return: the caller's memory, the term's blocks and loss (none for a
 * constraint). */
START_TEST(test_counts_and_info) {
  mocap_problem *p = NULL;
  ck_assert_int_eq(mocap_problem_create(&p), MOCAP_OK);
  double q[4] = {1, 0, 0, 0}, y[2] = {0.5, -1}, z[3] = {0, 0, 0}, b[2] = {1, 2};
  int iq = mocap_problem_add_block(p, q, 4, MOCAP_BLOCK_QUATERNION, 2);
  int iy = mocap_problem_add_block(p, y, 2, MOCAP_BLOCK_EUCLIDEAN, MOCAP_STAGE_NONE);
  int iz = mocap_problem_add_block(p, z, 3, MOCAP_BLOCK_EUCLIDEAN, 0);
  ck_assert_int_eq(mocap_problem_set_constant(p, iz, 1), MOCAP_OK);
  ck_assert_uint_eq(mocap_problem_num_variables(p), 3 + 2);
  mocap_loss cauchy = {MOCAP_LOSS_CAUCHY, 2.0};
  int by[1] = {iy};
  ck_assert_int_eq(mocap_problem_add_residual(p, lin2_cost, b, 2, 1, by, &cauchy), 0);
  ck_assert_int_eq(mocap_problem_add_residual(p, lin2_cost, b, 2, 1, by, NULL), 1);
  ck_assert_int_eq(mocap_problem_add_constraint(p, lin2_cost, b, 2, 1, by), 0);
  ck_assert_uint_eq(mocap_problem_num_residuals(p), 4);
  ck_assert_uint_eq(mocap_problem_num_constraints(p), 2);
  mocap_block_info bi;
  ck_assert_int_eq(mocap_problem_block_info(p, iq, &bi), MOCAP_OK);
  ck_assert_ptr_eq(bi.values, q);
  ck_assert_int_eq(bi.size, 4);
  ck_assert_int_eq(bi.tangent_size, 3);
  ck_assert_int_eq(bi.stage, 2);
  ck_assert_int_eq(bi.constant, 0);
  ck_assert_int_eq(mocap_problem_block_info(p, iz, &bi), MOCAP_OK);
  ck_assert_int_eq(bi.constant, 1);
  ck_assert_int_eq(mocap_problem_block_info(p, 3, &bi), MOCAP_E_INVALID);
  mocap_term_info ti;
  ck_assert_int_eq(mocap_problem_residual_info(p, 0, &ti), MOCAP_OK);
  ck_assert_ptr_eq(ti.user, b);
  ck_assert_int_eq(ti.n_residuals, 2);
  ck_assert_int_eq(ti.blocks[0], iy);
  ck_assert_int_eq(ti.loss.type, MOCAP_LOSS_CAUCHY);
  ck_assert_double_eq(ti.loss.scale, 2.0);
  ck_assert_int_eq(mocap_problem_constraint_info(p, 0, &ti), MOCAP_OK);
  ck_assert_int_eq(ti.loss.type, MOCAP_LOSS_NONE);
  ck_assert_int_eq(mocap_problem_residual_info(p, 2, &ti), MOCAP_E_INVALID);
  ck_assert_int_eq(mocap_problem_constraint_info(p, 1, &ti), MOCAP_E_INVALID);
  mocap_problem_destroy(&p);
}
END_TEST

/* Each loss's rho' and rho'' against central differences of rho and rho',
 * rho(0) = 0 and rho'(0) = 1 (the losses are s near zero), and the IRLS
 * rescaling: r and J scaled by sqrt(rho'), rho returned. */
START_TEST(test_losses) {
  const mocap_loss_type types[4] = {MOCAP_LOSS_NONE, MOCAP_LOSS_HUBER, MOCAP_LOSS_CAUCHY, MOCAP_LOSS_SOFT_L1};
  for (int k = 0; k < 4; ++k) {
    mocap_loss l = {types[k], 0.7};
    double r0[3];
    mocap_loss_eval(&l, 0.0, r0);
    ck_assert_double_eq_tol(r0[0], 0.0, 1e-15);
    ck_assert_double_eq_tol(r0[1], 1.0, 1e-15);
    for (double s = 0.05; s < 5.0; s *= 1.7) {
      if (types[k] == MOCAP_LOSS_HUBER && fabs(s - 0.49) < 0.02) continue; /* the kink at a^2 */
      const double h = 1e-6 * s;
      double rp[3], rm[3], r[3];
      mocap_loss_eval(&l, s, r);
      mocap_loss_eval(&l, s + h, rp);
      mocap_loss_eval(&l, s - h, rm);
      ck_assert_double_eq_tol(r[1], (rp[0] - rm[0]) / (2 * h), 1e-6 * fmax(1.0, fabs(r[1])));
      ck_assert_double_eq_tol(r[2], (rp[1] - rm[1]) / (2 * h), 1e-5 * fmax(1.0, fabs(r[2])));
      ck_assert_double_le(r[0], s + 1e-15); /* robust: never above the square */
    }
    double res[2] = {0.9, -1.2}, Jv[4] = {1, 2, 3, 4}, *J[1] = {Jv}, rho[3];
    const int cols[1] = {2};
    const double s = res[0] * res[0] + res[1] * res[1];
    mocap_loss_eval(&l, s, rho);
    ck_assert_double_eq_tol(mocap__loss_apply(&l, res, 2, J, cols, 1), rho[0], 1e-15);
    const double w = sqrt(rho[1]);
    ck_assert_double_eq_tol(res[0], 0.9 * w, 1e-15);
    ck_assert_double_eq_tol(Jv[3], 4 * w, 1e-15);
  }
}
END_TEST

/* A term over a quaternion, a Euclidean and a constant block: its tangent
 * Jacobians (the ambient one times the plus-Jacobian) against differences of
 * r(q [+] d); the constant block gets no Jacobian; the layout of
 * mocap__term_eval_free. */
START_TEST(test_term_eval) {
  unsigned rs = 17;
  tprob *tp = tp_new(3, 2);
  int q = tp_quat(tp, &rs), x = tp_euc(tp, &rs, 3), c = tp_euc(tp, &rs, 3);
  tp->constant[c] = 1;
  tp_rot(tp, &rs, 0, q, x, 1.5);
  int bl[3] = {q, x, c};
  tp_lin(tp, &rs, 0, 4, 3, bl);
  mocap_problem *p = tp_build(tp);
  const mocap__term *t = &p->res[0];
  double r[3], jmem[512], *J[MOCAP_PROBLEM_MAX_TERM_BLOCKS];
  int cols[MOCAP_PROBLEM_MAX_TERM_BLOCKS];
  size_t used = 0;
  ck_assert(mocap__term_eval_free(p, t, r, J, cols, jmem, NULL, &used));
  ck_assert_int_eq(cols[0], 3);
  ck_assert_int_eq(cols[1], 3);
  ck_assert_uint_eq(used, 3 * 3 + 3 * 3);
  const double h = 1e-6;
  for (int a = 0; a < 3; ++a) {
    double q0[4], d[3] = {0, 0, 0}, rp[3], rm[3];
    memcpy(q0, tp->val[q], sizeof q0);
    d[a] = h;
    mocap_quat_plus(q0, d, tp->val[q]);
    ck_assert(mocap__term_eval(p, t, rp, NULL, NULL));
    d[a] = -h;
    mocap_quat_plus(q0, d, tp->val[q]);
    ck_assert(mocap__term_eval(p, t, rm, NULL, NULL));
    memcpy(tp->val[q], q0, sizeof q0);
    for (int i = 0; i < 3; ++i) ck_assert_double_eq_tol(J[0][i * 3 + a], (rp[i] - rm[i]) / (2 * h), 1e-7);
  }
  double r4[4], *J4[3];
  ck_assert(mocap__term_eval_free(p, &p->res[1], r4, J4, cols, jmem, NULL, &used));
  ck_assert_ptr_null(J4[2]);
  ck_assert_int_eq(cols[2], 3);
  ck_assert_uint_eq(used, 4 * 3 + 4 * 3);
  mocap_problem_destroy(&p);
  tp_free(tp);
}
END_TEST

/* mocap_problem_evaluate: 1/2 sum rho(|r|^2) over the residual terms and the
 * largest |c|; NaN and a failing callback are reported. */
START_TEST(test_evaluate) {
  unsigned rs = 5;
  tprob *tp = tp_new(2, 3);
  int x = tp_euc(tp, &rs, 3), y = tp_euc(tp, &rs, 2), bx[1] = {x}, bxy[2] = {x, y};
  tterm *t0 = tp_lin(tp, &rs, 0, 3, 1, bx);
  tterm *t1 = tp_lin(tp, &rs, 0, 2, 2, bxy);
  t1->loss.type = MOCAP_LOSS_SOFT_L1;
  t1->loss.scale = 0.3;
  tterm *c0 = tp_lin(tp, &rs, 1, 2, 2, bxy);
  mocap_problem *p = tp_build(tp);
  double want = 0.0, vmax = 0.0;
  for (int k = 0; k < 3; ++k) {
    tterm *t = &tp->t[k];
    double r[6], *par[2] = {tp->val[t->blocks[0]], t->nb > 1 ? tp->val[t->blocks[1]] : NULL};
    tterm_eval(t, par, r, NULL);
    double s = 0.0;
    for (int a = 0; a < t->m; ++a) s += r[a] * r[a], vmax = t->is_con ? fmax(vmax, fabs(r[a])) : vmax;
    if (t->is_con) continue;
    double rho[3] = {s, 1, 0};
    if (t->loss.type != MOCAP_LOSS_NONE) mocap_loss_eval(&t->loss, s, rho);
    want += 0.5 * rho[0];
  }
  double cost, viol;
  ck_assert_int_eq(mocap_problem_evaluate(p, &cost, &viol), MOCAP_OK);
  ck_assert_double_eq_tol(cost, want, 1e-13 * want);
  ck_assert_double_eq(viol, vmax);
  ck_assert_int_eq(mocap_problem_evaluate(p, NULL, NULL), MOCAP_OK);
  t0->nan = 1;
  ck_assert_int_eq(mocap_problem_evaluate(p, &cost, &viol), MOCAP_NAN);
  t0->nan = 0;
  c0->fail = 1;
  ck_assert_int_eq(mocap_problem_evaluate(p, &cost, &viol), MOCAP_E_INVALID);
  ck_assert_int_eq(mocap_problem_evaluate(NULL, &cost, &viol), MOCAP_E_INVALID);
  mocap_problem_destroy(&p);
  tp_free(tp);
}
END_TEST

/* The Jacobian checker passes the test terms and finds a wrong entry. */
static int wrong_cost(void *user, double **x, double *r, double **J) {
  int ok = lin2_cost(user, x, r, J);
  if (J && J[0]) J[0][3] = 2.5; /* should be 2 */
  return ok;
}

START_TEST(test_check_jacobians) {
  unsigned rs = 9;
  tprob *tp = tp_new(2, 2);
  int q = tp_quat(tp, &rs), x = tp_euc(tp, &rs, 3);
  tp_rot(tp, &rs, 0, q, x, 2.0);
  tp_rot(tp, &rs, 1, q, x, 1.0);
  mocap_problem *p = tp_build(tp);
  mocap_check_result cr;
  int worst = -1;
  ck_assert_int_eq(mocap_problem_check_jacobians(p, 0.0, &cr, &worst), MOCAP_OK);
  ck_assert_double_le(cr.max_rel_error, MOCAP_CHECK_TOL);
  double y[2] = {0.3, 0.4}, b[2] = {1, 2};
  int iy = mocap_problem_add_block(p, y, 2, MOCAP_BLOCK_EUCLIDEAN, MOCAP_STAGE_NONE), by[1] = {iy};
  ck_assert_int_eq(mocap_problem_add_residual(p, wrong_cost, b, 2, 1, by, NULL), 1);
  ck_assert_int_eq(mocap_problem_check_jacobians(p, 0.0, &cr, &worst), MOCAP_OK);
  ck_assert_int_eq(worst, 1);
  ck_assert_int_eq(cr.worst_row, 1);
  ck_assert_int_eq(cr.worst_col, 1);
  ck_assert_double_eq_tol(cr.analytic, 2.5, 1e-12);
  ck_assert_double_eq_tol(cr.numeric, 2.0, 1e-6);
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


int main(void) {
  Suite *s = suite_create("problem");
  TCase *tc = tcase_create("problem");
  tcase_add_test(tc, test_validation);
  tcase_add_test(tc, test_counts_and_info);
  tcase_add_test(tc, test_losses);
  tcase_add_test(tc, test_term_eval);
  tcase_add_test(tc, test_evaluate);
  tcase_add_test(tc, test_check_jacobians);
  tcase_add_test(tc, test_constraint_curvature);
  suite_add_tcase(s, tc);
  return tu_run_suite(s);
}
