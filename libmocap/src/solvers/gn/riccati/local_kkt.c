/* local_kkt.c: the local KKT block eliminated node by node along the
 * kinematic tree (riccati/internal.h, RIC_TREE_KKT; docs/local_elimination.md):
 * a block LDL^T of the whole local KKT matrix in postorder, each node with
 * its own constraint rows, so no dense M = A H_ll^-1 A^T is formed. Needs
 * each node's own rows of full row rank; where a factorisation finds them
 * rank-deficient it fails with MOCAP__PIVOT_CONSTRAINT_RANK and the stage
 * switches to the range-space tree (recursion.c). */
#include <string.h>

#include "solvers/gn/dense.h"
#include "solvers/gn/riccati/internal.h"

/* Instead of the range-space Schur complement (H_ll^-1, then the dense
 * M = A H_ll^-1 A^T), each node j is eliminated together with its own
 * constraint rows nu_j (those whose lowest node it is; they meet only j and
 * its parent): a block LDL^T of the local KKT matrix in postorder, with the
 * 2 x 2 pivot P_j = [H_jj A_jj^T; A_jj 0] = L_P D L_P^T, L_P = [L1 0; B L2],
 * D = diag(I, -I), L1 L1^T = H_jj (updated by the children), B = A_jj L1^-T,
 * L2 L2^T = B B^T (needs A_jj of full row rank: a joint's rows have the
 * child's position block +-I). The parent's row of L is X D with
 * X = [X1 X2] = [H_pj A_jp^T] L_P^-T: X1 = H_pj L1^-T,
 * X2 = (A_jp^T - X1 B^T) L2^-T, and H_pp -= X1 X1^T - X2 X2^T. The coupled
 * columns G = [H_lx; 0] give w_j = L_P^-1 G_j = [Y1; Y2], Y1 = L1^-1 G_j,
 * Y2 = -L2^-1 B Y1, G_p -= X1 Y1 - X2 Y2, and the Schur complement onto x is
 * H_xx -= sum_j (Y1^T Y1 - Y2^T Y2): per node ranks n_j and r_j instead of
 * the dense 66 x 102 products with M. Working storage: L1 and X1 in H_ll, B
 * over A_jj, L2 in M's diagonal block of the node's rows, X2 in V (rows of
 * the parent, columns of the node's rows), Y1 in H_lx, Y2 in tmp_c (rows of the
 * node's rows). The right-hand side's rho A^T r_c is added here, before A is
 * overwritten (fwd_stage runs right after). */
static int kkt_factor(ric_t *k, ric_stage *s, int t) {
  mocap__ric_tree_al(k, s);
  const int nn = s->nn, nl = s->nl, nc = s->nc, nlx = s->nlx;
  const int *off = TN_OFF(s), *par = TN_PAR(s), *wlo = TN_WLO(s), *whi = TN_WHI(s), *olo = TN_OLO(s), *ohi = TN_OHI(s);
  const double one = 1.0, mone = -1.0, zero = 0.0;
  double *H = s->Hll, *A = s->A, *Y2 = k->tmp_c, *T = k->tmp_lx;
  mocap__ric_tree_al_rhs(s);
  memset(T, 0, (size_t)nlx * (size_t)nlx * sizeof *T);
  for (int a = 0; a < nn; ++a) {
    int nj = off[a + 1] - off[a], rj = ohi[a] - olo[a], wr = whi[a] - wlo[a];
    const int q = par[a];
    int np = q >= 0 ? off[q + 1] - off[q] : 0;
    double *L1 = H + (size_t)off[a] * (size_t)nl + (size_t)off[a];
    double *B = A + (size_t)off[a] * (size_t)nc + (size_t)olo[a];
    double *L2 = s->M + (size_t)olo[a] * (size_t)nc + (size_t)olo[a];
    double *X1 = q >= 0 ? H + (size_t)off[a] * (size_t)nl + (size_t)off[q] : NULL;
    double *X2 = q >= 0 ? s->V + (size_t)olo[a] * (size_t)nl + (size_t)off[q] : NULL;
    double *Hpp = q >= 0 ? H + (size_t)off[q] * (size_t)nl + (size_t)off[q] : NULL;
    if (mocap__chol_small(nj, L1, nl)) return mocap__ric_fail(k, t, MOCAP__PIVOT_LOCAL);
    if (rj > 0) {
      dtrsm_("R", "L", "T", "N", &rj, &nj, &one, L1, &nl, B, &nc);
      dsyrk_("L", "N", &rj, &nj, &one, B, &nc, &zero, L2, &nc);
      if (mocap__chol_small(rj, L2, nc)) return mocap__ric_fail(k, t, MOCAP__PIVOT_CONSTRAINT_RANK);
    }
    if (q >= 0) {
      dtrsm_("R", "L", "T", "N", &np, &nj, &one, L1, &nl, X1, &nl);
      dsyrk_("L", "N", &np, &nj, &mone, X1, &nl, &one, Hpp, &nl);
      if (rj > 0) {
        const double *Ajp = A + (size_t)off[q] * (size_t)nc + (size_t)olo[a];
        for (int r = 0; r < rj; ++r)
          for (int i = 0; i < np; ++i) X2[(size_t)r * (size_t)nl + (size_t)i] = Ajp[(size_t)i * (size_t)nc + (size_t)r];
        dgemm_("N", "T", &np, &rj, &nj, &mone, X1, &nl, B, &nc, &one, X2, &nl);
        dtrsm_("R", "L", "T", "N", &np, &rj, &one, L2, &nc, X2, &nl);
        dsyrk_("L", "N", &np, &rj, &one, X2, &nl, &one, Hpp, &nl);
      }
    }
    if (wr > 0) {
      double *Y1 = s->Hlx + (size_t)wlo[a] * (size_t)nl + (size_t)off[a];
      double *Y2j = Y2 + (size_t)wlo[a] * (size_t)nc + (size_t)olo[a];
      double *Tr = T + (size_t)wlo[a] * (size_t)nlx + (size_t)wlo[a];
      dtrsm_("L", "L", "N", "N", &nj, &wr, &one, L1, &nl, Y1, &nl);
      dsyrk_("L", "T", &wr, &nj, &one, Y1, &nl, &one, Tr, &nlx);
      if (rj > 0) {
        dgemm_("N", "N", &rj, &wr, &nj, &mone, B, &nc, Y1, &nl, &zero, Y2j, &nc);
        dtrsm_("L", "L", "N", "N", &rj, &wr, &one, L2, &nc, Y2j, &nc);
        dsyrk_("L", "T", &wr, &rj, &mone, Y2j, &nc, &one, Tr, &nlx);
      }
      if (q >= 0) {
        double *Gp = s->Hlx + (size_t)wlo[a] * (size_t)nl + (size_t)off[q];
        dgemm_("N", "N", &np, &wr, &nj, &mone, X1, &nl, Y1, &nl, &one, Gp, &nl);
        if (rj > 0) dgemm_("N", "N", &np, &wr, &rj, &one, X2, &nl, Y2j, &nc, &one, Gp, &nl);
      }
    }
  }
  mocap__ric_scatter_sym(s, T, -1.0);
  return MOCAP_OK;
}

/* The forward substitution: v_j = L_P^-1 [g_j; -c_j] node by
 * node (v1 in g_l, v2 in c), g_p -= X1 v1 - X2 v2, r_x -= Y1^T v1 - Y2^T v2. */
static void kkt_fwd(ric_t *k, ric_stage *s, double *gbf) {
  (void)gbf; /* a KKT-tree stage has no border block (tree.c) */
  const int nn = s->nn, nl = s->nl, nc = s->nc, nlx = s->nlx, inc = 1;
  const int *off = TN_OFF(s), *par = TN_PAR(s), *wlo = TN_WLO(s), *whi = TN_WHI(s), *olo = TN_OLO(s), *ohi = TN_OHI(s);
  const double one = 1.0, mone = -1.0;
  double *gl = s->gl, *c = s->c, *u = k->tmp_vec;
  memset(u, 0, (size_t)nlx * sizeof *u);
  for (int a = 0; a < nn; ++a) {
    int nj = off[a + 1] - off[a], rj = ohi[a] - olo[a], wr = whi[a] - wlo[a];
    const int q = par[a];
    int np = q >= 0 ? off[q + 1] - off[q] : 0;
    double *v1 = gl + off[a], *v2 = c + olo[a];
    dtrsv_("L", "N", "N", &nj, s->Hll + (size_t)off[a] * (size_t)nl + (size_t)off[a], &nl, v1, &inc);
    if (rj > 0) {
      for (int r = 0; r < rj; ++r) v2[r] = -v2[r];
      dgemv_("N", &rj, &nj, &mone, s->A + (size_t)off[a] * (size_t)nc + (size_t)olo[a], &nc, v1, &inc, &one, v2, &inc);
      dtrsv_("L", "N", "N", &rj, s->M + (size_t)olo[a] * (size_t)nc + (size_t)olo[a], &nc, v2, &inc);
    }
    if (q >= 0) {
      dgemv_("N", &np, &nj, &mone, s->Hll + (size_t)off[a] * (size_t)nl + (size_t)off[q], &nl, v1, &inc, &one,
             gl + off[q], &inc);
      if (rj > 0)
        dgemv_("N", &np, &rj, &one, s->V + (size_t)olo[a] * (size_t)nl + (size_t)off[q], &nl, v2, &inc, &one, gl + off[q],
               &inc);
    }
    if (wr > 0) {
      dgemv_("T", &nj, &wr, &one, s->Hlx + (size_t)wlo[a] * (size_t)nl + (size_t)off[a], &nl, v1, &inc, &one, u + wlo[a],
             &inc);
      if (rj > 0)
        dgemv_("T", &rj, &wr, &mone, k->tmp_c + (size_t)wlo[a] * (size_t)nc + (size_t)olo[a], &nc, v2, &inc, &one, u + wlo[a],
               &inc);
    }
  }
  for (int i = 0; i < nlx; ++i) s->gx[s->lxmap[i]] -= u[i];
}

/* The store, node by node: L1 packed, B (r_j x n_j), L2
 * packed, X = [X1 X2] (n_p x (n_j + r_j)) in o.Ll; w_j = [Y1; Y2]
 * ((n_j + r_j) x range) in o.W; v1 in o.yl and v2 in o.c. */
static void kkt_store(const ric_t *k, const ric_stage *s, ric_store *o) {
  const int nn = s->nn, nl = s->nl, nc = s->nc;
  const int *off = TN_OFF(s), *par = TN_PAR(s), *wlo = TN_WLO(s), *whi = TN_WHI(s), *olo = TN_OLO(s), *ohi = TN_OHI(s);
  double *ql = o->Ll, *qw = o->W;
  for (int a = 0; a < nn; ++a) {
    const int nj = off[a + 1] - off[a], rj = ohi[a] - olo[a], q = par[a], np = q >= 0 ? off[q + 1] - off[q] : 0;
    const double *col = s->Hll + (size_t)off[a] * (size_t)nl;
    for (int c = 0; c < nj; ++c, col += nl)
      for (int i = c; i < nj; ++i) *ql++ = col[off[a] + i];
    for (int c = 0; c < nj; ++c)
      for (int r = 0; r < rj; ++r) *ql++ = s->A[(size_t)(off[a] + c) * (size_t)nc + (size_t)(olo[a] + r)];
    for (int c = 0; c < rj; ++c)
      for (int r = c; r < rj; ++r) *ql++ = s->M[(size_t)(olo[a] + c) * (size_t)nc + (size_t)(olo[a] + r)];
    for (int c = 0; c < nj && np; ++c)
      for (int i = 0; i < np; ++i) *ql++ = s->Hll[(size_t)(off[a] + c) * (size_t)nl + (size_t)(off[q] + i)];
    for (int c = 0; c < rj && np; ++c)
      for (int i = 0; i < np; ++i) *ql++ = s->V[(size_t)(olo[a] + c) * (size_t)nl + (size_t)(off[q] + i)];
    for (int c = wlo[a]; c < whi[a]; ++c) {
      for (int i = 0; i < nj; ++i) *qw++ = s->Hlx[(size_t)c * (size_t)nl + (size_t)(off[a] + i)];
      for (int r = 0; r < rj; ++r) *qw++ = k->tmp_c[(size_t)c * (size_t)nc + (size_t)(olo[a] + r)];
    }
  }
}

/* The local recovery, from the root down:
 * t = v_j - w_j dx - X^T dl_p, nu_j = L2^-T (-t2), dl_j = L1^-T (t1 - B^T nu_j). */
static void kkt_bwd(ric_t *k, const ric_stage *s, const ric_store *o, const double *xl) {
  const int nn = s->nn, inc = 1;
  const int *off = TN_OFF(s), *par = TN_PAR(s), *wlo = TN_WLO(s), *whi = TN_WHI(s), *olo = TN_OLO(s), *ohi = TN_OHI(s);
  const double one = 1.0, mone = -1.0;
  double *dl = o->yl, *nu = o->c, *t = k->tmp_vec + s->nlx;
  const double *ql = o->Ll + s->sLl, *qw = o->W + s->sW;
  for (int a = nn - 1; a >= 0; --a) {
    const int nj = off[a + 1] - off[a], rj = ohi[a] - olo[a], q = par[a], np = q >= 0 ? off[q + 1] - off[q] : 0;
    int nt = nj + rj, wr = whi[a] - wlo[a];
    const size_t sl1 = (size_t)nj * (size_t)(nj + 1) / 2, sb = (size_t)rj * (size_t)nj,
                 sl2 = (size_t)rj * (size_t)(rj + 1) / 2, sx = (size_t)np * (size_t)nt;
    ql -= sl1 + sb + sl2 + sx;
    qw -= (size_t)nt * (size_t)wr;
    const double *L1 = ql, *B = ql + sl1, *L2 = B + sb, *X = L2 + sl2;
    memcpy(t, dl + off[a], (size_t)nj * sizeof *t);
    memcpy(t + nj, nu + olo[a], (size_t)rj * sizeof *t);
    if (wr > 0) dgemv_("N", &nt, &wr, &mone, qw, &nt, xl + wlo[a], &inc, &one, t, &inc);
    if (np > 0) dgemv_("T", &np, &nt, &mone, X, &np, dl + off[q], &inc, &one, t, &inc);
    double *t1 = t, *t2 = t + nj;
    if (rj > 0) {
      for (int r = 0; r < rj; ++r) t2[r] = -t2[r];
      mocap__packed_ltsolve(rj, L2, t2);
      /* t1 -= B^T nu_j */
      dgemv_("T", &rj, &nj, &mone, B, &rj, t2, &inc, &one, t1, &inc);
      memcpy(nu + olo[a], t2, (size_t)rj * sizeof *t2);
    }
    mocap__packed_ltsolve(nj, L1, t1);
    memcpy(dl + off[a], t1, (size_t)nj * sizeof *t1);
  }
  if (s->nc > 0) memcpy(k->nusol + s->coff, nu, (size_t)s->nc * sizeof *nu);
  memcpy(k->lsol + s->goff, dl, (size_t)s->nl * sizeof *dl);
}

/* The store's doubles of the node layout (kkt_store): no V, no L_M. */
static void kkt_store_sizes(ric_stage *s) {
  const int *off = TN_OFF(s), *par = TN_PAR(s), *wlo = TN_WLO(s), *whi = TN_WHI(s), *olo = TN_OLO(s), *ohi = TN_OHI(s);
  s->sLl = s->sW = s->sV = s->sM = 0;
  for (int a = 0; a < s->nn; ++a) {
    size_t nj = (size_t)(off[a + 1] - off[a]), np = par[a] >= 0 ? (size_t)(off[par[a] + 1] - off[par[a]]) : 0;
    size_t rj = (size_t)(ohi[a] - olo[a]), wr = (size_t)(whi[a] - wlo[a]);
    s->sLl += nj * (nj + 1) / 2 + rj * nj + rj * (rj + 1) / 2 + np * (nj + rj);
    s->sW += (nj + rj) * wr;
  }
}

const ric_local_ops mocap__ric_local_kkt = {kkt_store_sizes, kkt_factor, kkt_fwd, kkt_store, kkt_bwd};
