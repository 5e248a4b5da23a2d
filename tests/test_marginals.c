/* test_marginals.c: the posterior marginal covariances of mocap_gn_marginals
 * (the selected inversion of the Riccati factors, solvers/gn/riccati/
 * marginals.c) against the dense inverse of the KKT matrix
 * [J^T J + damping I, A^T; A, 0] on a small estimator problem, and the
 * joint-angle standard deviations built on them (estimator/angle_std.c). */
#define _POSIX_C_SOURCE 200809L
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <mocap/mocap.h>

#include "problem/problem_internal.h"
#include "solvers/gn/layout.h"
#include "test_util.h"
#include "tprob.h"

void dgetrf_(const int *m, const int *n, double *a, const int *lda, int *ipiv, int *info);
void dgetrs_(const char *tr, const int *n, const int *nrhs, const double *a, const int *lda, const int *ipiv,
             double *b, const int *ldb, int *info);

/* The dense KKT matrix (n_var + n_con)^2, column-major, at the problem's
 * values: J^T J + reg I (robust losses by their IRLS rescaling, as the back
 * ends assemble it) and A. */
static double *dense_kkt(const mocap_problem *p, const mocap__layout *L, double reg, int *dim) {
  const size_t n = L->n_var, m = L->n_con, N = n + m;
  double *K = calloc(N * N, sizeof *K);
  double *r = calloc(MOCAP_PROBLEM_MAX_RESIDUALS, sizeof *r), *jmem = calloc(mocap__layout_term_scratch(p), sizeof *jmem);
  ck_assert(K && r && jmem);
  double *J[MOCAP_PROBLEM_MAX_TERM_BLOCKS];
  int cols[MOCAP_PROBLEM_MAX_TERM_BLOCKS];
  for (size_t i = 0; i < n; ++i) K[i * N + i] = reg;
  for (size_t ti = 0; ti < p->n_res + p->n_con; ++ti) {
    const int is_con = ti >= p->n_res;
    const mocap__term *t = mocap__term_at(p, ti);
    const int *bl = mocap__term_blocks(p, t);
    ck_assert(mocap__term_eval_free(p, t, r, J, cols, jmem, NULL, NULL));
    if (!is_con) mocap__loss_apply(&t->loss, r, t->n_res, J, cols, t->n_blocks);
    for (int a = 0; a < t->n_blocks; ++a) {
      if (L->var_off[bl[a]] < 0) continue;
      const size_t oa = (size_t)L->var_off[bl[a]];
      if (is_con) {
        const size_t row = n + L->con_off[ti - p->n_res];
        for (int q = 0; q < t->n_res; ++q)
          for (int c = 0; c < cols[a]; ++c) {
            K[(oa + (size_t)c) * N + row + (size_t)q] += J[a][q * cols[a] + c];
            K[(row + (size_t)q) * N + oa + (size_t)c] += J[a][q * cols[a] + c];
          }
        continue;
      }
      for (int b = 0; b < t->n_blocks; ++b) {
        if (L->var_off[bl[b]] < 0) continue;
        const size_t ob = (size_t)L->var_off[bl[b]];
        for (int i = 0; i < cols[a]; ++i)
          for (int j = 0; j < cols[b]; ++j) {
            double s = 0.0;
            for (int q = 0; q < t->n_res; ++q) s += J[a][q * cols[a] + i] * J[b][q * cols[b] + j];
            K[(ob + (size_t)j) * N + oa + (size_t)i] += s;
          }
      }
    }
  }
  free(r), free(jmem);
  *dim = (int)N;
  return K;
}

/* Max |a - b| and max |b| over a group's d x d block; the largest
 * relative difference of its variances (the diagonal). */
static void group_diff(const double *a, const double *b, int d, double *dmax, double *bmax, double *vrel) {
  for (int i = 0; i < d * d; ++i) {
    if (fabs(a[i] - b[i]) > *dmax) *dmax = fabs(a[i] - b[i]);
    if (fabs(b[i]) > *bmax) *bmax = fabs(b[i]);
  }
  for (int i = 0; i < d; ++i) {
    const double v = b[(size_t)i * (size_t)d + (size_t)i], r = fabs(a[(size_t)i * (size_t)d + (size_t)i] - v) / v;
    if (!(r <= *vrel)) *vrel = r;
  }
}

/* The groups' offsets in cov (the sum of the earlier groups' d^2). */
static size_t *group_offsets(const mocap_problem *p, size_t ng, const size_t *start, const int *blocks) {
  size_t *off = calloc(ng + 1, sizeof *off);
  for (size_t g = 0; g < ng; ++g) {
    int d = 0;
    for (size_t i = start[g]; i < start[g + 1]; ++i) {
      mocap_block_info bi;
      mocap_problem_block_info(p, blocks[i], &bi);
      d += bi.tangent_size;
    }
    off[g + 1] = off[g] + (size_t)d * (size_t)d;
  }
  return off;
}

/* mocap_gn_marginals against the dense inverse of the KKT matrix (its
 * columns of the groups' coordinates, one step of iterative refinement) for
 * the groups [kinds[c], kinds[c+1]) of each of the nk kinds: every entry to
 * tol of the kind's largest. cov gets the marginals (the caller frees). */
static double *compare_dense(const mocap_problem *p, const mocap_gn_options *o, size_t ng, const size_t *start,
                             const int *blocks, int nk, const size_t *kinds, const char *const *what, double tol) {
  size_t *off = group_offsets(p, ng, start, blocks);
  double *cov = calloc(off[ng] + 1, sizeof *cov), *ref = calloc(off[ng] + 1, sizeof *ref);
  mocap_error err = {0};
  ck_assert_msg(mocap_gn_marginals(p, o, ng, start, blocks, cov, &err) == MOCAP_OK, "%s", err.msg);
  mocap__layout L = {0};
  ck_assert_int_eq(mocap__layout_init(&L, p), 0);
  int dim = 0, info = 0;
  double *K = dense_kkt(p, &L, o->damping, &dim);
  double *K0 = malloc((size_t)dim * (size_t)dim * sizeof *K0), *res = malloc((size_t)dim * sizeof *res);
  memcpy(K0, K, (size_t)dim * (size_t)dim * sizeof *K0);
  int *ipiv = calloc((size_t)dim, sizeof *ipiv);
  dgetrf_(&dim, &dim, K, &dim, ipiv, &info);
  ck_assert_int_eq(info, 0);
  double *col = calloc((size_t)dim, sizeof *col);
  const int one = 1;
  for (size_t g = 0; g < ng; ++g) {
    const int d = (int)lround(sqrt((double)(off[g + 1] - off[g])));
    int cj = 0;
    for (size_t bj = start[g]; bj < start[g + 1]; ++bj) {
      mocap_block_info bj_i;
      mocap_problem_block_info(p, blocks[bj], &bj_i);
      for (int b = 0; b < bj_i.tangent_size; ++b, ++cj) {
        const int e = L.var_off[blocks[bj]] + b;
        memset(col, 0, (size_t)dim * sizeof *col);
        col[e] = 1.0;
        dgetrs_("N", &dim, &one, K, &dim, ipiv, col, &dim, &info);
        /* One step of iterative refinement: the reference's own rounding
         * below the comparison's. */
        for (int i = 0; i < dim; ++i) res[i] = i == e ? 1.0 : 0.0;
        for (int jj = 0; jj < dim; ++jj)
          for (int i = 0; i < dim; ++i) res[i] -= K0[(size_t)jj * (size_t)dim + (size_t)i] * col[jj];
        dgetrs_("N", &dim, &one, K, &dim, ipiv, res, &dim, &info);
        for (int i = 0; i < dim; ++i) col[i] += res[i];
        int ri = 0;
        for (size_t bi = start[g]; bi < start[g + 1]; ++bi) {
          mocap_block_info bi_i;
          mocap_problem_block_info(p, blocks[bi], &bi_i);
          for (int a = 0; a < bi_i.tangent_size; ++a, ++ri)
            ref[off[g] + (size_t)cj * (size_t)d + (size_t)ri] = col[L.var_off[blocks[bi]] + a];
        }
      }
    }
  }
  for (int kind = 0; kind < nk; ++kind) {
    double dmax = 0.0, bmax = 0.0, vrel = 0.0;
    for (size_t g = kinds[kind]; g < kinds[kind + 1]; ++g) {
      const int d = (int)lround(sqrt((double)(off[g + 1] - off[g])));
      group_diff(cov + off[g], ref + off[g], d, &dmax, &bmax, &vrel);
    }
    printf("marginals vs dense KKT inverse (%d x %d), %s: max |diff| %.3e of max |entry| %.3e (relative %.3e); "
           "variances: largest relative difference %.3e\n",
           dim, dim, what[kind], dmax, bmax, dmax / bmax, vrel);
    fflush(stdout);
    ck_assert_double_gt(bmax, 0.0);
    ck_assert_double_le(dmax, tol * bmax);
  }
  free(col), free(ipiv), free(K), free(K0), free(res), free(ref), free(off);
  mocap__layout_free(&L);
  return cov;
}

/* A small staged problem of test terms, well conditioned: per stage a
 * coupled x_t (3; a prior, a term with x_{t+1}), local blocks l_t (3) and
 * q_t (a quaternion) with a term each with x_t, a rotation term between
 * them and two constraint rows on them (stages 4 and 5 without a term
 * between them), and a global border b (2) in terms
 * with every x_t and with l_t at every other stage (H_lb). The selected
 * inversion equals the dense inverse of its KKT matrix to 1e-12. */
START_TEST(test_marginals_exact_small) {
  const int S = 9;
  unsigned seed = 11;
  tprob *tp = tp_new(3 * S + 1, 8 * S + 2);
  int b = tp_euc(tp, &seed, 2);
  int *x = calloc((size_t)S, sizeof *x), *l = calloc((size_t)S, sizeof *l), *q = calloc((size_t)S, sizeof *q);
  for (int t = 0; t < S; ++t) {
    x[t] = tp_euc(tp, &seed, 3), tp->stage[x[t]] = t;
    l[t] = tp_euc(tp, &seed, 3), tp->stage[l[t]] = t;
    q[t] = tp_quat(tp, &seed), tp->stage[q[t]] = t;
  }
  tp_lin(tp, &seed, 0, 2, 1, &b);
  for (int t = 0; t < S; ++t) {
    int xb[2] = {x[t], b}, lx[2] = {l[t], x[t]}, lb[2] = {l[t], b}, lq[2] = {l[t], q[t]};
    tp_lin(tp, &seed, 0, 3, 1, &x[t]);
    if (t + 1 < S && t != 4) { /* stages 4 and 5 not coupled: C_4 = 0 */
      int xx[2] = {x[t], x[t + 1]};
      tp_lin(tp, &seed, 0, 3, 2, xx);
    }
    tp_lin(tp, &seed, 0, 2, 2, xb);
    tp_lin(tp, &seed, 0, 4, 2, lx);
    if (t % 2 == 0) tp_lin(tp, &seed, 0, 2, 2, lb);
    tp_qlog(tp, &seed, q[t], 2.0);
    tp_rot(tp, &seed, 0, q[t], l[t], 1.0);
    tp_lin(tp, &seed, 1, 2, 2, lq);
  }
  mocap_problem *p = tp_build(tp);
  ck_assert_ptr_nonnull(p);
  const size_t ng = 2 * (size_t)S + 1;
  size_t *start = calloc(ng + 1, sizeof *start);
  int *blocks = calloc(3 * (size_t)S + 1, sizeof *blocks);
  size_t nbk = 0, g = 0;
  for (int t = 0; t < S; ++t, ++g) start[g] = nbk, blocks[nbk++] = q[t], blocks[nbk++] = l[t];
  for (int t = 0; t < S; ++t, ++g) start[g] = nbk, blocks[nbk++] = x[t];
  start[g++] = nbk, blocks[nbk++] = b;
  start[g] = nbk;
  const size_t kinds[4] = {0, (size_t)S, 2 * (size_t)S, ng};
  const char *const what[3] = {"test problem, local (q_t, l_t)", "test problem, coupled x_t", "test problem, border b"};
  /* One part, then the two halves of the horizon (stages 4 and 5, the
   * uncoupled pair, fall in part 0; the join is stage 4). */
  for (int threads = 1; threads <= 2; ++threads) {
    mocap_gn_options o = mocap_gn_options_default();
    o.threads = threads;
    printf("threads %d:\n", threads);
    free(compare_dense(p, &o, ng, start, blocks, 3, kinds, what, 1e-12));
    o.damping = 1e-3;
    free(compare_dense(p, &o, ng, start, blocks, 3, kinds, what, 1e-12));
  }
  free(start), free(blocks), free(x), free(l), free(q);
  mocap_problem_destroy(&p);
  tp_free(tp);
}
END_TEST

/* Every step's segment orientations (local), one sensor orientation per
 * step (coupled) and the biases (the border) of a short simulated walk,
 * solved: the same as the dense inverse to 1e-8 of the largest entry of
 * each kind. Measured 2.1e-9 (local) and 1.2e-9 (coupled), whatever the
 * damping (1e-9 to 1e-4): the Riccati factors' own round-off, the band in
 * which its steps and CHOLMOD's agree (docs/solver.md); the exactness of
 * the selected inversion itself is test_marginals_exact_small's. */
START_TEST(test_marginals_match_dense) {
  mocap_estimator *e = tu_sim_estimator("models/lower_body.json", 3.0, 60.0, 6.0, 3);
  ck_assert_ptr_nonnull(e);
  mocap_problem *p = mocap_estimator_problem(e);
  mocap_gn_options o = mocap_gn_options_default();
  o.threads = 1;
  mocap_gn_summary sum;
  mocap_gn_solve(p, &o, &sum, NULL);
  const size_t N = mocap_estimator_num_steps(e);
  mocap_body *body = NULL;
  ck_assert_int_eq(mocap_estimator_body(e, &body), MOCAP_OK);
  const size_t nseg = body->n_segments, ns = body->n_sensors;
  /* The groups: N segment groups, N sensor-orientation groups, one of the biases. */
  int *seg = calloc(N * nseg, sizeof *seg);
  ck_assert_int_eq(mocap_estimator_segment_quat_blocks(e, seg), MOCAP_OK);
  const size_t ng = 2 * N + 1;
  size_t *start = calloc(ng + 1, sizeof *start);
  int *blocks = calloc(N * nseg + N + ns, sizeof *blocks);
  size_t nbk = 0, g = 0;
  for (size_t t = 0; t < N; ++t, ++g) {
    start[g] = nbk;
    for (size_t j = 0; j < nseg; ++j) blocks[nbk++] = seg[t * nseg + j];
  }
  const int nblocks = mocap_problem_num_blocks(p);
  for (size_t t = 0; t < N; ++t, ++g) {
    start[g] = nbk;
    const double *qs = mocap_estimator_sensor_quat(e, t, 1);
    for (int bk = 0; bk < nblocks; ++bk) {
      mocap_block_info bi;
      mocap_problem_block_info(p, bk, &bi);
      if (bi.values == qs) blocks[nbk++] = bk;
    }
    ck_assert_uint_eq(nbk, start[g] + 1);
  }
  start[g] = nbk;
  for (size_t s = 0; s < ns; ++s) {
    const double *bb = mocap_estimator_gyro_bias(e, s);
    for (int bk = 0; bk < nblocks; ++bk) {
      mocap_block_info bi;
      mocap_problem_block_info(p, bk, &bi);
      if (bi.values == bb && !bi.constant) blocks[nbk++] = bk;
    }
  }
  start[ng] = nbk;
  ck_assert_uint_gt(nbk, start[ng - 1]);
  const size_t kinds[4] = {0, N, 2 * N, ng};
  const char *const what[3] = {"segment orientations (local)", "sensor 1 orientation (coupled)",
                               "gyroscope biases (border)"};
  double *cov = compare_dense(p, &o, ng, start, blocks, 3, kinds, what, 1e-8);
  /* The joint-angle standard deviations: the layout of the joint angles,
   * finite and positive. */
  mocap_table *sd = NULL, *ang = NULL;
  ck_assert_int_eq(mocap_estimator_joint_angle_std(e, cov, &sd), MOCAP_OK); /* the first N groups */
  ck_assert_int_eq(mocap_estimator_joint_angles(e, &ang), MOCAP_OK);
  ck_assert_uint_eq(sd->n_rows, ang->n_rows);
  ck_assert_uint_eq(sd->n_cols, ang->n_cols);
  for (size_t c = 0; c < sd->n_cols; ++c) ck_assert_str_eq(sd->names[c], ang->names[c]);
  for (size_t r = 0; r < sd->n_rows; ++r)
    for (size_t c = 1; c < sd->n_cols; ++c) {
      const double v = sd->data[r * sd->n_cols + c];
      ck_assert(isfinite(v) && v > 0.0 && v < 90.0);
    }
  mocap_table_destroy(&sd), mocap_table_destroy(&ang);
  free(cov), free(start), free(blocks), free(seg);
  mocap_body_destroy(&body);
  mocap_estimator_destroy(&e);
}
END_TEST

/* A solved-or-not 3 s lower-body walk at 6 Hz (seed), its steps, segments
 * and each step's segment orientation blocks (*seg, the caller frees). */
static mocap_estimator *walk_segments(unsigned seed, size_t *N, size_t *nseg, int **seg) {
  mocap_estimator *e = tu_sim_estimator("models/lower_body.json", 3.0, 60.0, 6.0, seed);
  ck_assert_ptr_nonnull(e);
  *N = mocap_estimator_num_steps(e);
  mocap_body *body = NULL;
  ck_assert_int_eq(mocap_estimator_body(e, &body), MOCAP_OK);
  *nseg = body->n_segments;
  mocap_body_destroy(&body);
  *seg = calloc(*N * *nseg, sizeof **seg);
  ck_assert_int_eq(mocap_estimator_segment_quat_blocks(e, *seg), MOCAP_OK);
  return e;
}

/* The covariances of a solve's own last factorisation
 * (mocap_gn_options.marginals): filled, with threads 1 and 2 alike to
 * 1e-8 of the largest entry (the factors' round-off band of
 * test_marginals_match_dense; measured 1.4e-9), and within 1e-4 of
 * mocap_gn_marginals' at the final point (a factorisation that may be one
 * small step earlier, with its damping and constraint curvature; here the
 * solve stopped at a factorised point, and they are equal). The
 * CHOLMOD back end refuses it without failing the solve. */
START_TEST(test_marginals_from_solve) {
  double *cov[3] = {NULL, NULL, NULL};
  size_t total = 0;
  for (int run = 0; run < 3; ++run) {
    size_t N = 0, nseg = 0;
    int *seg = NULL;
    mocap_estimator *e = walk_segments(3, &N, &nseg, &seg);
    mocap_problem *p = mocap_estimator_problem(e);
    const size_t d = 3 * nseg;
    size_t *start = calloc(N + 1, sizeof *start);
    for (size_t t = 0; t <= N; ++t) start[t] = t * nseg;
    total = N * d * d;
    cov[run] = calloc(total, sizeof *cov[run]);
    mocap_gn_marginals_request rq = {N, start, seg, cov[run], -1, {0}, 0.0, 0.0};
    mocap_gn_options o = mocap_gn_options_default();
    o.threads = run == 0 ? 1 : 2;
    o.marginals = &rq;
    mocap_gn_summary sum;
    mocap_error err = {0};
    ck_assert_int_eq(mocap_gn_solve(p, &o, &sum, &err), MOCAP_OK);
    ck_assert_msg(rq.status == MOCAP_OK, "%s", rq.error.msg);
    ck_assert_int_eq(sum.threads, o.threads);
    if (run == 2) {
      /* At the final point, by a factorisation of its own. */
      double *ref = calloc(total, sizeof *ref);
      o.marginals = NULL;
      ck_assert_msg(mocap_gn_marginals(p, &o, N, start, seg, ref, &err) == MOCAP_OK, "%s", err.msg);
      double dmax = 0.0, bmax = 0.0, vrel = 0.0;
      for (size_t g = 0; g < N; ++g) group_diff(cov[run] + g * d * d, ref + g * d * d, (int)d, &dmax, &bmax, &vrel);
      printf("marginals of the solve's last factorisation vs a factorisation at the final point: max |diff| %.3e of "
             "%.3e (relative %.3e); variances %.3e\n", dmax, bmax, dmax / bmax, vrel);
      fflush(stdout);
      ck_assert_double_le(dmax, 1e-4 * bmax);
      free(ref);
      /* CHOLMOD: refused, the solve unaffected. */
      o.linear_solver = MOCAP_GN_CHOLMOD;
      o.marginals = &rq;
      ck_assert_int_eq(mocap_gn_solve(p, &o, &sum, &err), MOCAP_OK);
      ck_assert_int_eq(rq.status, MOCAP_E_UNSUPPORTED);
      ck_assert_ptr_nonnull(strstr(rq.error.msg, "Riccati"));
      /* Factors over the budget (chunks): none kept, so the request falls
       * back to a factorisation of its own, which chunks the same way and
       * refuses, naming the budget; the solve itself is unaffected. */
      o.linear_solver = MOCAP_GN_RICCATI;
      o.factor_budget = 1 << 16;
      rq.status = MOCAP_OK;
      ck_assert_int_eq(mocap_gn_solve(p, &o, &sum, &err), MOCAP_OK);
      ck_assert_int_eq(rq.status, MOCAP_E_UNSUPPORTED);
      ck_assert_ptr_nonnull(strstr(rq.error.msg, "factor_budget"));
      o.factor_budget = mocap_gn_options_default().factor_budget;
      /* A solve that does not run says so in the request too. */
      rq.status = MOCAP_OK;
      o.max_iterations = 0;
      ck_assert_int_eq(mocap_gn_solve(p, &o, &sum, &err), MOCAP_E_INVALID);
      ck_assert_int_eq(rq.status, MOCAP_E_INVALID);
      ck_assert_ptr_nonnull(strstr(rq.error.msg, "did not run"));
    }
    free(seg), free(start);
    mocap_estimator_destroy(&e);
  }
  double dmax = 0.0, bmax = 0.0;
  for (size_t i = 0; i < total; ++i) {
    if (fabs(cov[0][i] - cov[1][i]) > dmax) dmax = fabs(cov[0][i] - cov[1][i]);
    if (fabs(cov[0][i]) > bmax) bmax = fabs(cov[0][i]);
  }
  printf("marginals of the solve, threads 1 vs 2: max |diff| %.3e of %.3e\n", dmax, bmax);
  fflush(stdout);
  ck_assert_double_gt(bmax, 0.0);
  ck_assert_double_le(dmax, 1e-8 * bmax);
  for (int run = 0; run < 3; ++run) free(cov[run]);
}
END_TEST

/* A solve stopped right after a step (max_iterations 1: the factors are of
 * the initial point, the blocks one step further): the request's
 * covariances are those of the factorised point, equal to
 * mocap_gn_marginals' there to 1e-12, and the solve still leaves the
 * blocks at its final iterate, bit for bit as without the request. */
START_TEST(test_marginals_after_a_step) {
  size_t N = 0, nseg = 0;
  int *seg = NULL, *seg2 = NULL, *seg3 = NULL;
  mocap_estimator *e = walk_segments(5, &N, &nseg, &seg), *e0 = walk_segments(5, &N, &nseg, &seg2),
                  *e1 = walk_segments(5, &N, &nseg, &seg3);
  const size_t d = 3 * nseg, total = N * d * d;
  size_t *start = calloc(N + 1, sizeof *start);
  for (size_t t = 0; t <= N; ++t) start[t] = t * nseg;
  double *cov = calloc(total, sizeof *cov), *ref = calloc(total, sizeof *ref);
  mocap_gn_marginals_request rq = {N, start, seg, cov, -1, {0}, 0.0, 0.0};
  mocap_gn_options o = mocap_gn_options_default();
  o.threads = 1;
  o.max_iterations = 1;
  o.marginals = &rq;
  mocap_gn_summary sum;
  mocap_error err = {0};
  ck_assert_int_eq(mocap_gn_solve(mocap_estimator_problem(e), &o, &sum, &err), MOCAP_NOT_CONVERGED);
  ck_assert_msg(rq.status == MOCAP_OK, "%s", rq.error.msg);
  o.marginals = NULL;
  ck_assert_msg(mocap_gn_marginals(mocap_estimator_problem(e0), &o, N, start, seg2, ref, &err) == MOCAP_OK, "%s",
                err.msg);
  double dmax = 0.0, bmax = 0.0, vrel = 0.0;
  for (size_t g = 0; g < N; ++g) group_diff(cov + g * d * d, ref + g * d * d, (int)d, &dmax, &bmax, &vrel);
  printf("marginals after one step vs at the factorised (initial) point: max |diff| %.3e of %.3e\n", dmax, bmax);
  fflush(stdout);
  ck_assert_double_le(dmax, 1e-12 * bmax);
  /* The final iterate, as a solve without the request leaves it. */
  ck_assert_int_eq(mocap_gn_solve(mocap_estimator_problem(e1), &o, &sum, &err), MOCAP_NOT_CONVERGED);
  mocap_problem *p = mocap_estimator_problem(e), *p1 = mocap_estimator_problem(e1);
  for (int b = 0; b < mocap_problem_num_blocks(p); ++b) {
    mocap_block_info bi, b1;
    mocap_problem_block_info(p, b, &bi);
    mocap_problem_block_info(p1, b, &b1);
    ck_assert_mem_eq(bi.values, b1.values, (size_t)bi.size * sizeof(double));
  }
  free(cov), free(ref), free(start), free(seg), free(seg2), free(seg3);
  mocap_estimator_destroy(&e), mocap_estimator_destroy(&e0), mocap_estimator_destroy(&e1);
}
END_TEST

/* What it refuses, with a message: CHOLMOD, a group across two stages. */
START_TEST(test_marginals_refused) {
  size_t N = 0, nseg = 0;
  int *seg = NULL;
  mocap_estimator *e = walk_segments(4, &N, &nseg, &seg);
  mocap_problem *p = mocap_estimator_problem(e);
  int two[2] = {seg[0], seg[nseg]};
  size_t start[2] = {0, 2};
  double cov[36];
  mocap_gn_options o = mocap_gn_options_default();
  mocap_error err = {0};
  ck_assert_int_eq(mocap_gn_marginals(p, &o, 1, start, two, cov, &err), MOCAP_E_UNSUPPORTED);
  ck_assert_ptr_nonnull(strstr(err.msg, "mixes stages"));
  o.linear_solver = MOCAP_GN_CHOLMOD;
  size_t s1[2] = {0, 1};
  ck_assert_int_eq(mocap_gn_marginals(p, &o, 1, s1, two, cov, &err), MOCAP_E_UNSUPPORTED);
  ck_assert_ptr_nonnull(strstr(err.msg, "Riccati"));
  free(seg);
  mocap_estimator_destroy(&e);
}
END_TEST

/* mocap solve --uncertainty writes joint_angles_std.tsv with the joint
 * angles' columns and rows (without the flag it does not), is refused for
 * Ceres, and mocap plot angles --std draws it, refusing a table of other
 * rows. */
START_TEST(test_marginals_cli) {
  char *dir = tu_mkdtemp(), *err = NULL;
  ck_assert_int_eq(tu_run_app(&err, "simulate -q --body lower_body --duration 4 --imu-rate 60 --seed 2 --out %s/sim", dir), 0);
  free(err);
  ck_assert_int_eq(tu_run_app(&err, "solve -q --body lower_body --recording %s/sim/sub-sim_task-walk_tracksys-imu_motion.tsv "
                                    "--rate 30 --out %s/a", dir, dir), 0);
  free(err);
  char *p = tu_path(dir, "a/joint_angles_std.tsv");
  ck_assert(!tu_exists(p));
  free(p);
  ck_assert_int_eq(tu_run_app(&err, "solve -q --body lower_body --recording %s/sim/sub-sim_task-walk_tracksys-imu_motion.tsv "
                                    "--rate 30 --uncertainty --out %s/b", dir, dir), 0);
  free(err);
  char *ps = tu_path(dir, "b/joint_angles_std.tsv"), *pa = tu_path(dir, "b/joint_angles.tsv");
  mocap_table *sd = NULL, *ang = NULL;
  mocap_error e;
  ck_assert_int_eq(mocap_table_read(ps, &sd, &e), MOCAP_OK);
  ck_assert_int_eq(mocap_table_read(pa, &ang, &e), MOCAP_OK);
  ck_assert_uint_eq(sd->n_rows, ang->n_rows);
  ck_assert_uint_eq(sd->n_cols, ang->n_cols);
  for (size_t c = 0; c < sd->n_cols; ++c) ck_assert_str_eq(sd->names[c], ang->names[c]);
  for (size_t r = 0; r < sd->n_rows; ++r) {
    ck_assert_double_eq(sd->data[r * sd->n_cols], ang->data[r * ang->n_cols]);
    for (size_t c = 1; c < sd->n_cols; ++c) ck_assert(sd->data[r * sd->n_cols + c] > 0.0);
  }
  mocap_table_destroy(&sd), mocap_table_destroy(&ang);
  ck_assert_int_eq(tu_run_app(&err, "solve --body lower_body --recording %s/sim/sub-sim_task-walk_tracksys-imu_motion.tsv "
                                    "--solver ceres-al --uncertainty --out %s/c", dir, dir), 2);
  tu_assert_one_line_error(err, "--uncertainty: needs --solver gn");
  free(err);
  ck_assert_int_eq(tu_run_app(&err, "plot angles -q --angles %s --std %s --out %s/band.png", pa, ps, dir), 0);
  free(err);
  char *fig = tu_path(dir, "band.png");
  ck_assert(tu_exists(fig));
  free(fig);
  /* --std of another solve (other rows): refused, one line. */
  ck_assert_int_eq(tu_run_app(&err, "plot angles -q --angles %s/sim/truth_joint_angles.tsv --std %s --out %s/bad.png", dir, ps,
                              dir), 1);
  tu_assert_one_line_error(err, "--std must be the same solve's");
  free(err);
  free(ps), free(pa), free(dir);
}
END_TEST

int main(void) {
  Suite *s = suite_create("marginals");
  TCase *tc = tcase_create("marginals");
  tcase_set_timeout(tc, 240);
  tcase_add_test(tc, test_marginals_exact_small);
  tcase_add_test(tc, test_marginals_match_dense);
  tcase_add_test(tc, test_marginals_from_solve);
  tcase_add_test(tc, test_marginals_after_a_step);
  tcase_add_test(tc, test_marginals_refused);
  tcase_add_test(tc, test_marginals_cli);
  suite_add_tcase(s, tc);
  return tu_run_suite(s);
}
