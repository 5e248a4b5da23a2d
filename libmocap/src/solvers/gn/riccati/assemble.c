/* assemble.c: the Gauss-Newton model of a stage into its working buffers
 * (riccati/internal.h): H_xx, C_t (the coupling to x_{t+1}), H_xb, H_ll,
 * H_lx (compressed), H_lb, A, the right-hand sides -g_x, -g_l, c, the border's
 * H_bb and -g_b, and the constraint curvature into H_ll; the scatters of
 * Schur complements into H_xx and H_xb. */
#include <math.h>
#include <string.h>

#include "solvers/gn/riccati/internal.h"

/* dest (column-major, leading dimension ld) at (ro, co) += Ji^T Jj, Ji m x ni,
 * Jj m x nj row-major. 3 x 3 blocks (positions, velocities, rotations) are
 * the common case and get their own kernel. */
static void add_jtj(double *dest, int ld, int ro, int co, const double *Ji, int ni, const double *Jj, int nj, int m) {
  if (ni == 3 && nj == 3) {
    double s00 = 0, s01 = 0, s02 = 0, s10 = 0, s11 = 0, s12 = 0, s20 = 0, s21 = 0, s22 = 0;
    for (int r = 0; r < m; ++r) {
      const double a0 = Ji[3 * r], a1 = Ji[3 * r + 1], a2 = Ji[3 * r + 2];
      const double b0 = Jj[3 * r], b1 = Jj[3 * r + 1], b2 = Jj[3 * r + 2];
      s00 += a0 * b0, s01 += a0 * b1, s02 += a0 * b2;
      s10 += a1 * b0, s11 += a1 * b1, s12 += a1 * b2;
      s20 += a2 * b0, s21 += a2 * b1, s22 += a2 * b2;
    }
    double *c0 = dest + (size_t)co * (size_t)ld + ro, *c1 = c0 + ld, *c2 = c1 + ld;
    c0[0] += s00, c0[1] += s10, c0[2] += s20;
    c1[0] += s01, c1[1] += s11, c1[2] += s21;
    c2[0] += s02, c2[1] += s12, c2[2] += s22;
    return;
  }
  for (int b = 0; b < nj; ++b) {
    double *col = dest + (size_t)(co + b) * (size_t)ld + ro;
    for (int a = 0; a < ni; ++a) {
      double s = 0.0;
      for (int r = 0; r < m; ++r) s += Ji[r * ni + a] * Jj[r * nj + b];
      col[a] += s;
    }
  }
}

static void add_jtr(double *g, int off, const double *J, int n, const double *r, int m) {
  for (int a = 0; a < n; ++a) {
    double s = 0.0;
    for (int i = 0; i < m; ++i) s += J[i * n + a] * r[i];
    g[off + a] -= s; /* right-hand sides hold -g */
  }
}

/* Zeroes stage t's matrix blocks and right-hand sides (bound by
 * mocap__ric_bind_stage). */
void mocap__ric_zero_stage(ric_t *k, int t) {
  ric_stage *s = &k->stage[t];
  {
    /* Only what assembly accumulates into and the factorisation reads: the
     * lower triangles of the symmetric blocks and the rectangular blocks;
     * V and M are overwritten. */
    for (int j = 0; j < s->nx; ++j) memset(s->Hxx + (size_t)j * (size_t)s->nx + j, 0, (size_t)(s->nx - j) * sizeof(double));
    memset(s->Hxb, 0, (size_t)(s->Hll - s->Hxb) * sizeof(double)); /* Hxb, C */
    for (int j = 0; j < s->nl; ++j) memset(s->Hll + (size_t)j * (size_t)s->nl + j, 0, (size_t)(s->nl - j) * sizeof(double));
    memset(s->Hlx, 0, (size_t)(s->V - s->Hlx) * sizeof(double)); /* Hlx, Hlb, A */
  }
  memset(s->gx, 0, (size_t)(s->c + s->nc - s->gx) * sizeof *s->gx);
}

/* Adds Ji^T Jj (m rows; block i's and block j's columns) to the stage
 * matrices the pair (si, sj) belongs to; the transposed pairs are implied. */
static void acc_pair(ric_t *k, const ric_slot *si, const ric_slot *sj, const double *Ji, const double *Jj, int m) {
  ric_stage *s = si->kind == RIC_B ? NULL : &k->stage[si->stage];
  switch (si->kind * 4 + sj->kind) {
    case RIC_X * 4 + RIC_X:
      if (si->stage == sj->stage) {
        if (si->off >= sj->off) add_jtj(s->Hxx, s->nx, si->off, sj->off, Ji, si->size, Jj, sj->size, m);
      } else if (si->stage + 1 == sj->stage) {
        add_jtj(s->C, s->nx, si->off, sj->off, Ji, si->size, Jj, sj->size, m);
      }
      break;
    case RIC_L * 4 + RIC_L:
      if (si->off >= sj->off) add_jtj(s->Hll, s->nl, si->off, sj->off, Ji, si->size, Jj, sj->size, m);
      break;
    case RIC_L * 4 + RIC_X: add_jtj(s->Hlx, s->nl, si->off, sj->lxoff, Ji, si->size, Jj, sj->size, m); break;
    case RIC_L * 4 + RIC_B: add_jtj(s->Hlb, s->nl, si->off, sj->off, Ji, si->size, Jj, sj->size, m); break;
    case RIC_X * 4 + RIC_B: add_jtj(s->Hxb, s->nx, si->off, sj->off, Ji, si->size, Jj, sj->size, m); break;
    case RIC_B * 4 + RIC_B:
      if (!k->recompute && si->off >= sj->off) add_jtj(k->Hbb, k->nb, si->off, sj->off, Ji, si->size, Jj, sj->size, m);
      break;
    default: break; /* the transposed pairs are implied */
  }
}

/* Accumulates residual term n: -J^T r and J^T J (r from the residual
 * override when there is one). */
int mocap__ric_acc_residual(ric_t *k, size_t n, double *cost) {
  const mocap_problem *p = k->p;
  double *r = k->scratch, *jmem = k->scratch + MOCAP_PROBLEM_MAX_RESIDUALS;
  double *J[MOCAP_PROBLEM_MAX_TERM_BLOCKS];
  int cols[MOCAP_PROBLEM_MAX_TERM_BLOCKS];
  const mocap__term *t = &p->res[n];
  const int *bl = mocap__term_blocks(p, t);
  if (!mocap__term_eval_free(p, t, r, J, cols, jmem, NULL, NULL)) return MOCAP_E_INVALID;
  if (k->override) memcpy(r, k->override + k->L->res_off[n], (size_t)t->n_res * sizeof *r);
  *cost += 0.5 * mocap__loss_apply(&t->loss, r, t->n_res, J, cols, t->n_blocks);
  const int m = t->n_res;
  for (int i = 0; i < t->n_blocks; ++i) {
    const ric_slot *si = &k->slot[bl[i]];
    if (si->kind == RIC_CONST) continue;
    ric_stage *s = si->kind == RIC_B ? NULL : &k->stage[si->stage];
    if (si->kind == RIC_X) add_jtr(s->gx, si->off, J[i], si->size, r, m);
    else if (si->kind == RIC_L) add_jtr(s->gl, si->off, J[i], si->size, r, m);
    else if (!k->recompute) add_jtr(k->gb, si->off, J[i], si->size, r, m);
    for (int j = 0; j < t->n_blocks; ++j) {
      const ric_slot *sj = &k->slot[bl[j]];
      if (sj->kind != RIC_CONST) acc_pair(k, si, sj, J[i], J[j], m);
    }
  }
  return MOCAP_OK;
}

/* Accumulates constraint term n: c (or its override) and A, and the
 * curvature. */
int mocap__ric_acc_constraint(ric_t *k, size_t n, double *viol) {
  const mocap_problem *p = k->p;
  double *r = k->scratch, *jmem = k->scratch + MOCAP_PROBLEM_MAX_RESIDUALS;
  double *J[MOCAP_PROBLEM_MAX_TERM_BLOCKS];
  const mocap__term *t = &p->con[n];
  const int *bl = mocap__term_blocks(p, t);
  int cols[MOCAP_PROBLEM_MAX_TERM_BLOCKS];
  if (!mocap__term_eval_free(p, t, r, J, cols, jmem, NULL, NULL)) return MOCAP_E_INVALID;
  if (k->override) memcpy(r, k->override + k->L->n_res_rows + k->L->con_off[n], (size_t)t->n_res * sizeof *r);
  ric_stage *s = &k->stage[k->con_stage[n]];
  int row0 = k->con_row[n];
  for (int a = 0; a < t->n_res; ++a) {
    s->c[row0 + a] = r[a];
    if (!(fabs(r[a]) <= *viol)) *viol = fabs(r[a]);
  }
  if (!k->recompute) memcpy(k->cval + k->L->con_off[n], r, (size_t)t->n_res * sizeof *r);
  for (int i = 0; i < t->n_blocks; ++i) {
    const ric_slot *si = &k->slot[bl[i]];
    if (si->kind == RIC_CONST) continue;
    for (int a = 0; a < t->n_res; ++a)
      for (int b = 0; b < si->size; ++b)
        s->A[(size_t)(si->off + b) * (size_t)s->nc + (size_t)(row0 + a)] += J[i][a * si->size + b];
  }
  /* The constraint curvature sum_a nu_a grad^2 c_a joins the
   * Gauss-Newton matrix: H_ll is then the Hessian of the Lagrangian in the
   * constraints' blocks (the local blocks of one stage, create), and the step
   * Newton's on the KKT conditions. The gate (policy.h) decides which
   * terms; the re-factorisation of a chunk repeats the last factorisation's
   * choices. */
  if (k->recompute || (k->curv && mocap__curv_gate_open(k->gate, n))) {
    double K[MOCAP__CURVATURE_MAX * MOCAP__CURVATURE_MAX], hd[MOCAP__CURVATURE_MAX];
    int nh = 0;
    for (int i = 0; !k->recompute && i < t->n_blocks; ++i) {
      const ric_slot *si = &k->slot[bl[i]];
      for (int a = 0; si->kind != RIC_CONST && a < si->size && nh < MOCAP__CURVATURE_MAX; ++a)
        hd[nh++] = s->Hll[(size_t)(si->off + a) * (size_t)s->nl + si->off + a];
    }
    const double *nu = k->nucur + k->L->con_off[n];
    const int nk = k->recompute ? mocap__curv_gate_repeat(k->gate, p, n, nu, K)
                                : mocap__curv_gate_eval(k->gate, p, n, nu, K, hd);
    if (nk < 0) return MOCAP_E_INVALID;
    /* K's block (i, j) into H_ll's lower triangle, as acc_pair places a
     * residual's J_i^T J_j: where off_i >= off_j (the tree layout does not
     * keep block order). */
    for (int i = 0, oi = 0; nk > 0 && i < t->n_blocks; ++i) {
      const ric_slot *si = &k->slot[bl[i]];
      if (si->kind == RIC_CONST) continue;
      for (int j = 0, oj = 0; j < t->n_blocks; ++j) {
        const ric_slot *sj = &k->slot[bl[j]];
        if (sj->kind == RIC_CONST) continue;
        if (si->off >= sj->off)
          for (int b = 0; b < sj->size; ++b) {
            double *col = s->Hll + (size_t)(sj->off + b) * (size_t)s->nl + si->off;
            for (int a = 0; a < si->size; ++a) col[a] += K[(oi + a) * nk + oj + b];
          }
        oj += sj->size;
      }
      oi += si->size;
    }
  }
  return MOCAP_OK;
}

/* Hxx (lower) += alpha * T (nlx x nlx, lower) scattered through lxmap
 * (which the tree layout may leave unsorted: each entry goes to the lower
 * triangle). */
void mocap__ric_scatter_sym(ric_stage *s, const double *T, double alpha) {
  const int n = s->nlx, ld = s->nx;
  for (int j = 0; j < n; ++j) {
    const int xj = s->lxmap[j];
    double *col = s->Hxx + (size_t)xj * (size_t)ld;
    for (int i = j; i < n; ++i) {
      const int xi = s->lxmap[i];
      const double v = alpha * T[(size_t)j * (size_t)n + (size_t)i];
      if (xi >= xj) col[xi] += v;
      else s->Hxx[(size_t)xi * (size_t)ld + (size_t)xj] += v;
    }
  }
}

/* Hxb rows lxmap += alpha * T (nlx x nb). */
void mocap__ric_scatter_rows(ric_stage *s, const double *T, int nb, double alpha) {
  for (int j = 0; j < nb; ++j)
    for (int i = 0; i < s->nlx; ++i)
      s->Hxb[(size_t)j * (size_t)s->nx + (size_t)s->lxmap[i]] += alpha * T[(size_t)j * (size_t)s->nlx + (size_t)i];
}
