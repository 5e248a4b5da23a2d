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
 * the dense 66 x 102 products with M. The border's columns G_b = [H_lb; 0]
 * (self-calibration blocks in terms with a segment) are carried the same
 * way on their range [blo, bhi) of each node, giving H_xb -= sum_j
 * (Y1^T Y1b - Y2^T Y2b) and the border's H_bb -= sum_j (Y1b^T Y1b -
 * Y2b^T Y2b). Working storage: L1 and X1 in H_ll, B over A_jj, L2 in M's
 * diagonal block of the node's rows, X2 in V (rows of the parent, columns of
 * the node's rows), Y1 in H_lx (Y1b in H_lb), Y2 in tmp_c (rows of the
 * node's rows; Y2b after the nlx columns), H_xb's update in tmp_schur
 * (free until the Schur update of the stage before). The right-hand side's
 * rho A^T r_c is added here, before A is overwritten (fwd_stage runs right
 * after). */

/* Node a's pivot factors in the stage's working buffers. */
typedef struct {
  int nj, rj, np, q;
  double *L1, *B, *L2, *X1, *X2;
} kkt_piv;

static kkt_piv piv_of(ric_stage *s, int a) {
  const int *off = TN_OFF(s), *par = TN_PAR(s), *olo = TN_OLO(s), *ohi = TN_OHI(s);
  const size_t nl = (size_t)s->nl, nc = (size_t)s->nc;
  kkt_piv v;
  v.nj = off[a + 1] - off[a], v.rj = ohi[a] - olo[a], v.q = par[a];
  v.np = v.q >= 0 ? off[v.q + 1] - off[v.q] : 0;
  v.L1 = s->Hll + (size_t)off[a] * nl + (size_t)off[a];
  v.B = s->A + (size_t)off[a] * nc + (size_t)olo[a];
  v.L2 = s->M + (size_t)olo[a] * nc + (size_t)olo[a];
  v.X1 = v.q >= 0 ? s->Hll + (size_t)off[a] * nl + (size_t)off[v.q] : NULL;
  v.X2 = v.q >= 0 ? s->V + (size_t)olo[a] * nl + (size_t)off[v.q] : NULL;
  return v;
}

/* Columns [c0, c0 + w) of the coupled block G (ld nl) at node a:
 * Y1 = L1^-1 G_a in place, Y2 = -L2^-1 B Y1 into Y2 (ld nc, the node's
 * rows), and the parent's G_p -= X1 Y1 - X2 Y2. */
static void piv_cols(const ric_stage *s, const kkt_piv *v, int a, double *G, double *Y2, int c0, int w) {
  const int *off = TN_OFF(s), *olo = TN_OLO(s), nl = s->nl, nc = s->nc;
  const double one = 1.0, mone = -1.0, zero = 0.0;
  double *Y1 = G + (size_t)c0 * (size_t)nl + (size_t)off[a], *Y2j = Y2 + (size_t)c0 * (size_t)nc + (size_t)olo[a];
  dtrsm_("L", "L", "N", "N", &v->nj, &w, &one, v->L1, &nl, Y1, &nl);
  if (v->rj > 0) {
    dgemm_("N", "N", &v->rj, &w, &v->nj, &mone, v->B, &nc, Y1, &nl, &zero, Y2j, &nc);
    dtrsm_("L", "L", "N", "N", &v->rj, &w, &one, v->L2, &nc, Y2j, &nc);
  }
  if (v->q >= 0) {
    double *Gp = G + (size_t)c0 * (size_t)nl + (size_t)off[v->q];
    dgemm_("N", "N", &v->np, &w, &v->nj, &mone, v->X1, &nl, Y1, &nl, &one, Gp, &nl);
    if (v->rj > 0) dgemm_("N", "N", &v->np, &w, &v->rj, &one, v->X2, &nl, Y2j, &nc, &one, Gp, &nl);
  }
}

/* The pivot P_j and the parent's X and H_pp update (returns the failure). */
static int piv_factor(ric_t *k, ric_stage *s, int a, int t, const kkt_piv *v) {
  const int *off = TN_OFF(s), *olo = TN_OLO(s), nl = s->nl, nc = s->nc;
  const double one = 1.0, mone = -1.0, zero = 0.0;
  if (mocap__chol_small(v->nj, v->L1, nl)) return mocap__ric_fail(k, t, MOCAP__PIVOT_LOCAL);
  if (v->rj > 0) {
    dtrsm_("R", "L", "T", "N", &v->rj, &v->nj, &one, v->L1, &nl, v->B, &nc);
    dsyrk_("L", "N", &v->rj, &v->nj, &one, v->B, &nc, &zero, v->L2, &nc);
    if (mocap__chol_small(v->rj, v->L2, nc)) return mocap__ric_fail(k, t, MOCAP__PIVOT_CONSTRAINT_RANK);
  }
  if (v->q < 0) return MOCAP_OK;
  double *Hpp = s->Hll + (size_t)off[v->q] * (size_t)nl + (size_t)off[v->q];
  dtrsm_("R", "L", "T", "N", &v->np, &v->nj, &one, v->L1, &nl, v->X1, &nl);
  dsyrk_("L", "N", &v->np, &v->nj, &mone, v->X1, &nl, &one, Hpp, &nl);
  if (v->rj > 0) {
    const double *Ajp = s->A + (size_t)off[v->q] * (size_t)nc + (size_t)olo[a];
    for (int r = 0; r < v->rj; ++r)
      for (int i = 0; i < v->np; ++i) v->X2[(size_t)r * (size_t)nl + (size_t)i] = Ajp[(size_t)i * (size_t)nc + (size_t)r];
    dgemm_("N", "T", &v->np, &v->rj, &v->nj, &mone, v->X1, &nl, v->B, &nc, &one, v->X2, &nl);
    dtrsm_("R", "L", "T", "N", &v->np, &v->rj, &one, v->L2, &nc, v->X2, &nl);
    dsyrk_("L", "N", &v->np, &v->rj, &one, v->X2, &nl, &one, Hpp, &nl);
  }
  return MOCAP_OK;
}

/* T (ld ldt) at (r0, c0) += A^T B - C^T D: Y1^T Y1' - Y2^T Y2' of one node
 * (rows nj and rj, ld nl and nc); a symmetric update when sym. */
static void piv_schur(const kkt_piv *v, int sym, const double *Y1a, const double *Y2a, int wa, const double *Y1b,
                      const double *Y2b, int wb, int nl, int nc, double *T, int ldt, double alpha) {
  const double one = 1.0, ma = -alpha;
  if (sym) {
    dsyrk_("L", "T", &wa, &v->nj, &alpha, Y1a, &nl, &one, T, &ldt);
    if (v->rj > 0) dsyrk_("L", "T", &wa, &v->rj, &ma, Y2a, &nc, &one, T, &ldt);
    return;
  }
  dgemm_("T", "N", &wa, &wb, &v->nj, &alpha, Y1a, &nl, Y1b, &nl, &one, T, &ldt);
  if (v->rj > 0) dgemm_("T", "N", &wa, &wb, &v->rj, &ma, Y2a, &nc, Y2b, &nc, &one, T, &ldt);
}

static int kkt_factor(ric_t *k, ric_stage *s, int t) {
  mocap__ric_tree_al(k, s);
  const int nn = s->nn, nl = s->nl, nc = s->nc, nlx = s->nlx, nb = k->nb;
  const int *off = TN_OFF(s), *wlo = TN_WLO(s), *whi = TN_WHI(s), *olo = TN_OLO(s), *blo = TN_BLO(s), *bhi = TN_BHI(s);
  double *Y2 = k->tmp_c, *Y2b = k->tmp_c + (size_t)nc * (size_t)nlx, *T = k->tmp_lx, *Txb = k->tmp_schur;
  mocap__ric_tree_al_rhs(s);
  memset(T, 0, (size_t)nlx * (size_t)nlx * sizeof *T);
  if (s->has_lb) memset(Txb, 0, (size_t)nlx * (size_t)nb * sizeof *Txb);
  for (int a = 0; a < nn; ++a) {
    const kkt_piv v = piv_of(s, a);
    const int st = piv_factor(k, s, a, t, &v);
    if (st) return st;
    const int wr = whi[a] - wlo[a], wb = s->has_lb ? bhi[a] - blo[a] : 0;
    const double *Y1 = s->Hlx + (size_t)wlo[a] * (size_t)nl + (size_t)off[a];
    const double *Y2j = Y2 + (size_t)wlo[a] * (size_t)nc + (size_t)olo[a];
    if (wr > 0) {
      piv_cols(s, &v, a, s->Hlx, Y2, wlo[a], wr);
      piv_schur(&v, 1, Y1, Y2j, wr, NULL, NULL, 0, nl, nc, T + (size_t)wlo[a] * (size_t)nlx + (size_t)wlo[a], nlx, 1.0);
    }
    if (wb > 0) {
      const double *Y1b = s->Hlb + (size_t)blo[a] * (size_t)nl + (size_t)off[a];
      const double *Y2bj = Y2b + (size_t)blo[a] * (size_t)nc + (size_t)olo[a];
      piv_cols(s, &v, a, s->Hlb, Y2b, blo[a], wb);
      if (wr > 0)
        piv_schur(&v, 0, Y1, Y2j, wr, Y1b, Y2bj, wb, nl, nc, Txb + (size_t)blo[a] * (size_t)nlx + (size_t)wlo[a], nlx,
                  1.0);
      if (!k->recompute)
        piv_schur(&v, 1, Y1b, Y2bj, wb, NULL, NULL, 0, nl, nc, k->Hbb + (size_t)blo[a] * (size_t)nb + (size_t)blo[a],
                  nb, -1.0);
    }
  }
  mocap__ric_scatter_sym(s, T, -1.0);
  if (s->has_lb) mocap__ric_scatter_rows(s, Txb, nb, -1.0);
  return MOCAP_OK;
}

/* The forward substitution: v_j = L_P^-1 [g_j; -c_j] node by
 * node (v1 in g_l, v2 in c), g_p -= X1 v1 - X2 v2, r_x -= Y1^T v1 - Y2^T v2,
 * and the border's r_b -= Y1b^T v1 - Y2b^T v2 (into gbf; not when NULL). */
static void kkt_fwd(ric_t *k, ric_stage *s, double *gbf) {
  const int nn = s->nn, nl = s->nl, nc = s->nc, nlx = s->nlx, inc = 1;
  const int *off = TN_OFF(s), *par = TN_PAR(s), *wlo = TN_WLO(s), *whi = TN_WHI(s), *olo = TN_OLO(s), *ohi = TN_OHI(s);
  const int *blo = TN_BLO(s), *bhi = TN_BHI(s);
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
    const int wb = s->has_lb && gbf ? bhi[a] - blo[a] : 0;
    if (wb > 0) {
      dgemv_("T", &nj, &wb, &mone, s->Hlb + (size_t)blo[a] * (size_t)nl + (size_t)off[a], &nl, v1, &inc, &one,
             gbf + blo[a], &inc);
      if (rj > 0)
        dgemv_("T", &rj, &wb, &one, k->tmp_c + (size_t)(nlx + blo[a]) * (size_t)nc + (size_t)olo[a], &nc, v2, &inc, &one,
               gbf + blo[a], &inc);
    }
  }
  for (int i = 0; i < nlx; ++i) s->gx[s->lxmap[i]] -= u[i];
}

/* The store, node by node: L1 packed, B (r_j x n_j), L2
 * packed, X = [X1 X2] (n_p x (n_j + r_j)) in o.Ll; w_j = [Y1; Y2]
 * ((n_j + r_j) x range), then the border's [Y1b; Y2b] on its range, in o.W;
 * v1 in o.yl and v2 in o.c. */
static void kkt_store(const ric_t *k, const ric_stage *s, ric_store *o) {
  const int nn = s->nn, nl = s->nl, nc = s->nc, nlx = s->nlx;
  const int *off = TN_OFF(s), *par = TN_PAR(s), *wlo = TN_WLO(s), *whi = TN_WHI(s), *olo = TN_OLO(s), *ohi = TN_OHI(s);
  const int *blo = TN_BLO(s), *bhi = TN_BHI(s);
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
    for (int c = blo[a]; s->has_lb && c < bhi[a]; ++c) {
      for (int i = 0; i < nj; ++i) *qw++ = s->Hlb[(size_t)c * (size_t)nl + (size_t)(off[a] + i)];
      for (int r = 0; r < rj; ++r) *qw++ = k->tmp_c[(size_t)(nlx + c) * (size_t)nc + (size_t)(olo[a] + r)];
    }
  }
}

/* The local recovery, from the root down: t = v_j - w_j dx - w_bj db -
 * X^T dl_p, nu_j = L2^-T (-t2), dl_j = L1^-T (t1 - B^T nu_j). */
static void kkt_bwd(ric_t *k, const ric_stage *s, const ric_store *o, const double *xl) {
  const int nn = s->nn, inc = 1;
  const int *off = TN_OFF(s), *par = TN_PAR(s), *wlo = TN_WLO(s), *whi = TN_WHI(s), *olo = TN_OLO(s), *ohi = TN_OHI(s);
  const int *blo = TN_BLO(s), *bhi = TN_BHI(s);
  const double one = 1.0, mone = -1.0;
  double *dl = o->yl, *nu = o->c, *t = k->tmp_vec + s->nlx;
  const double *ql = o->Ll + s->sLl, *qw = o->W + s->sW;
  for (int a = nn - 1; a >= 0; --a) {
    const int nj = off[a + 1] - off[a], rj = ohi[a] - olo[a], q = par[a], np = q >= 0 ? off[q + 1] - off[q] : 0;
    int nt = nj + rj, wr = whi[a] - wlo[a], wb = s->has_lb ? bhi[a] - blo[a] : 0;
    const size_t sl1 = (size_t)nj * (size_t)(nj + 1) / 2, sb = (size_t)rj * (size_t)nj,
                 sl2 = (size_t)rj * (size_t)(rj + 1) / 2, sx = (size_t)np * (size_t)nt;
    ql -= sl1 + sb + sl2 + sx;
    qw -= (size_t)nt * (size_t)(wr + wb);
    const double *L1 = ql, *B = ql + sl1, *L2 = B + sb, *X = L2 + sl2;
    memcpy(t, dl + off[a], (size_t)nj * sizeof *t);
    memcpy(t + nj, nu + olo[a], (size_t)rj * sizeof *t);
    if (wr > 0) dgemv_("N", &nt, &wr, &mone, qw, &nt, xl + wlo[a], &inc, &one, t, &inc);
    if (wb > 0) dgemv_("N", &nt, &wb, &mone, qw + (size_t)nt * (size_t)wr, &nt, k->db + blo[a], &inc, &one, t, &inc);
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

/* The store's doubles of the node layout (kkt_store): no V, no L_M, no
 * dense Wb. */
static void kkt_store_sizes(ric_stage *s) {
  const int *off = TN_OFF(s), *par = TN_PAR(s), *wlo = TN_WLO(s), *whi = TN_WHI(s), *olo = TN_OLO(s), *ohi = TN_OHI(s);
  const int *blo = TN_BLO(s), *bhi = TN_BHI(s);
  s->sLl = s->sW = s->sV = s->sM = 0;
  for (int a = 0; a < s->nn; ++a) {
    size_t nj = (size_t)(off[a + 1] - off[a]), np = par[a] >= 0 ? (size_t)(off[par[a] + 1] - off[par[a]]) : 0;
    size_t rj = (size_t)(ohi[a] - olo[a]), wr = (size_t)(whi[a] - wlo[a]);
    size_t wb = s->has_lb ? (size_t)(bhi[a] - blo[a]) : 0;
    s->sLl += nj * (nj + 1) / 2 + rj * nj + rj * (rj + 1) / 2 + np * (nj + rj);
    s->sW += (nj + rj) * (wr + wb);
  }
}

const ric_local_ops mocap__ric_local_kkt = {kkt_store_sizes, kkt_factor, kkt_fwd, kkt_store, kkt_bwd};
