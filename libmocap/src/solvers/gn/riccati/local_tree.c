/* local_tree.c: the range-space local elimination along the kinematic tree
 * (riccati/internal.h, RIC_TREE_RS; docs/local_elimination.md). The local
 * coordinates are in postorder of the nodes (tree.c), so the Cholesky factor
 * of H_ll + rho A^T A has nonzero blocks only at (j, j) and (par j, j), and
 * L^-1 B for a block of columns B touches, at node j, only the columns
 * nonzero in j's subtree (a range, by the layout). All blocks stay in their
 * dense arrays (the entries outside the tree are zero); the constraints' M
 * stays dense (every joint's column meets the root). The augmented-
 * Lagrangian step on the node blocks is shared with the KKT tree
 * (local_kkt.c). */
#include <math.h>
#include <string.h>

#include "solvers/gn/dense.h"
#include "solvers/gn/riccati/internal.h"

/* H_ll += rho A^T A: the rows whose lowest node is j meet only j and its
 * parent. */
static void tree_al_apply(const ric_stage *s, double rho) {
  const int nn = s->nn, nl = s->nl, nc = s->nc;
  const int *off = TN_OFF(s), *par = TN_PAR(s), *olo = TN_OLO(s), *ohi = TN_OHI(s);
  const double one = 1.0;
  for (int a = 0; a < nn; ++a) {
    int rr = ohi[a] - olo[a], nj = off[a + 1] - off[a];
    if (rr <= 0) continue;
    const double *Aj = s->A + (size_t)off[a] * (size_t)nc + (size_t)olo[a];
    double *Hjj = s->Hll + (size_t)off[a] * (size_t)nl + (size_t)off[a];
    dsyrk_("L", "T", &nj, &rr, &rho, Aj, &nc, &one, Hjj, &nl);
    if (par[a] < 0) continue;
    const int q = par[a], np = off[q + 1] - off[q];
    const double *Ap = s->A + (size_t)off[q] * (size_t)nc + (size_t)olo[a];
    dgemm_("T", "N", &np, &nj, &rr, &rho, Ap, &nc, Aj, &nc, &one, s->Hll + (size_t)off[a] * (size_t)nl + (size_t)off[q],
           &nl);
    dsyrk_("L", "T", &np, &rr, &rho, Ap, &nc, &one, s->Hll + (size_t)off[q] * (size_t)nl + (size_t)off[q], &nl);
  }
}

/* The augmented-Lagrangian regularisation (local_dense.c says why) from A's
 * node blocks: node j's own rows meet j and its parent only. */
void mocap__ric_tree_al(ric_t *k, ric_stage *s) {
  const int nl = s->nl, nc = s->nc;
  s->rho = 0.0;
  if (nl <= 0 || nc <= 0) return;
  const int *off = TN_OFF(s), *par = TN_PAR(s), *olo = TN_OLO(s), *ohi = TN_OHI(s);
  double hmax = 0.0, amax = 0.0, *c2 = k->tmp_vec;
  memset(c2, 0, (size_t)nl * sizeof *c2);
  for (int a = 0; a < s->nn; ++a)
    for (int side = 0; side < 2; ++side) {
      const int q = side ? par[a] : a;
      if (q < 0) continue;
      for (int i = off[q]; i < off[q + 1]; ++i) {
        const double *col = s->A + (size_t)i * (size_t)nc;
        for (int r = olo[a]; r < ohi[a]; ++r) c2[i] += col[r] * col[r];
      }
    }
  for (int i = 0; i < nl; ++i) {
    hmax = fmax(hmax, s->Hll[(size_t)i * (size_t)nl + (size_t)i]);
    amax = fmax(amax, c2[i]);
  }
  if (amax > 0.0 && hmax > 0.0 && isfinite(hmax)) {
    s->rho = MOCAP__RICCATI_AL_SCALE * hmax / amax;
    tree_al_apply(s, s->rho);
  }
}

/* g_l += rho A^T (-c): the right-hand side of the augmented-Lagrangian
 * rows, from A's node blocks (s->c holds -r_c; a no-op when rho = 0). */
void mocap__ric_tree_al_rhs(ric_stage *s) {
  const int nn = s->nn, nc = s->nc, inc = 1;
  const int *off = TN_OFF(s), *par = TN_PAR(s), *olo = TN_OLO(s), *ohi = TN_OHI(s);
  const double one = 1.0, mrho = -s->rho;
  double *gl = s->gl;
  if (s->rho > 0.0)
    for (int a = 0; a < nn; ++a) {
      int rr = ohi[a] - olo[a], nj = off[a + 1] - off[a];
      if (rr <= 0) continue;
      dgemv_("T", &rr, &nj, &mrho, s->A + (size_t)off[a] * (size_t)nc + (size_t)olo[a], &nc, s->c + olo[a], &inc, &one,
             gl + off[a], &inc);
      if (par[a] < 0) continue;
      int np = off[par[a] + 1] - off[par[a]];
      dgemv_("T", &rr, &np, &mrho, s->A + (size_t)off[par[a]] * (size_t)nc + (size_t)olo[a], &nc, s->c + olo[a], &inc,
             &one, gl + off[par[a]], &inc);
    }
}

/* Cholesky of H_ll node by node: L_jj, L_pj = H_pj L_jj^-T, H_pp -= L_pj L_pj^T. */
static int tree_chol(const ric_stage *s) {
  const int nn = s->nn, nl = s->nl;
  const int *off = TN_OFF(s), *par = TN_PAR(s);
  const double one = 1.0, mone = -1.0;
  for (int a = 0; a < nn; ++a) {
    int nj = off[a + 1] - off[a];
    double *Ljj = s->Hll + (size_t)off[a] * (size_t)nl + (size_t)off[a];
    if (mocap__chol_small(nj, Ljj, nl)) return 1;
    if (par[a] < 0) continue;
    const int q = par[a];
    int np = off[q + 1] - off[q];
    double *Lpj = s->Hll + (size_t)off[a] * (size_t)nl + (size_t)off[q];
    dtrsm_("R", "L", "T", "N", &np, &nj, &one, Ljj, &nl, Lpj, &nl);
    dsyrk_("L", "N", &np, &nj, &mone, Lpj, &nl, &one, s->Hll + (size_t)off[q] * (size_t)nl + (size_t)off[q], &nl);
  }
  return 0;
}

/* B <- L^-1 B (B nl x m, leading dimension nl); at node j only the columns
 * [lo[j], hi[j]) (all m when lo is NULL) can be nonzero. */
static void tree_solve(const ric_stage *s, double *B, int m, const int *lo, const int *hi) {
  const int nn = s->nn, nl = s->nl;
  const int *off = TN_OFF(s), *par = TN_PAR(s);
  const double one = 1.0, mone = -1.0;
  for (int a = 0; a < nn; ++a) {
    int c0 = lo ? lo[a] : 0, nc = (lo ? hi[a] : m) - c0, nj = off[a + 1] - off[a];
    if (nc <= 0) continue;
    const double *Ljj = s->Hll + (size_t)off[a] * (size_t)nl + (size_t)off[a];
    double *Bj = B + (size_t)c0 * (size_t)nl + (size_t)off[a];
    dtrsm_("L", "L", "N", "N", &nj, &nc, &one, Ljj, &nl, Bj, &nl);
    if (par[a] < 0) continue;
    const int q = par[a];
    int np = off[q + 1] - off[q];
    dgemm_("N", "N", &np, &nc, &nj, &mone, s->Hll + (size_t)off[a] * (size_t)nl + (size_t)off[q], &nl, Bj, &nl, &one,
           B + (size_t)c0 * (size_t)nl + (size_t)off[q], &nl);
  }
}

/* T (m x m, lower) = B^T B for B as left by tree_solve: one rank-n_j update
 * per node on its range. */
static void tree_syrk(const ric_stage *s, const double *B, int m, const int *lo, const int *hi, double *T) {
  const int nn = s->nn, nl = s->nl;
  const int *off = TN_OFF(s);
  const double one = 1.0;
  memset(T, 0, (size_t)m * (size_t)m * sizeof *T);
  for (int a = 0; a < nn; ++a) {
    int c0 = lo[a], nc = hi[a] - c0, nj = off[a + 1] - off[a];
    if (nc <= 0) continue;
    dsyrk_("L", "T", &nc, &nj, &one, B + (size_t)c0 * (size_t)nl + (size_t)off[a], &nl, &one,
           T + (size_t)c0 * (size_t)m + (size_t)c0, &m);
  }
}

/* Z (nc x nlx, zeroed here) = V^T W, node by node on the ranges. */
static void tree_gemm(const ric_stage *s, const double *V, const double *W, double *Z) {
  const int nn = s->nn, nl = s->nl, nc = s->nc;
  const int *off = TN_OFF(s), *wlo = TN_WLO(s), *whi = TN_WHI(s), *vlo = TN_VLO(s), *vhi = TN_VHI(s);
  const double one = 1.0;
  memset(Z, 0, (size_t)nc * (size_t)s->nlx * sizeof *Z);
  for (int a = 0; a < nn; ++a) {
    int mv = vhi[a] - vlo[a], mw = whi[a] - wlo[a], nj = off[a + 1] - off[a];
    if (mv <= 0 || mw <= 0) continue;
    dgemm_("T", "N", &mv, &mw, &nj, &one, V + (size_t)vlo[a] * (size_t)nl + (size_t)off[a], &nl,
           W + (size_t)wlo[a] * (size_t)nl + (size_t)off[a], &nl, &one, Z + (size_t)wlo[a] * (size_t)nc + (size_t)vlo[a], &nc);
  }
}

/* The dense path's range-space elimination node by node: the local factor
 * (tree_chol), W, Wb, V = L^-1 [H_lx H_lb A^T] (tree_solve) and their
 * products on the nodes' ranges; M, Z and the Schur updates as there. */
static int tree_factor(ric_t *k, ric_stage *s, int t) {
  const int nb = k->nb, nl = s->nl, nc = s->nc, nlx = s->nlx;
  mocap__ric_tree_al(k, s);
  if (tree_chol(s)) return mocap__ric_fail(k, t, MOCAP__PIVOT_LOCAL);
  /* W = L^-1 H_lx, Wb = L^-1 H_lb, tmp_lx = W^T W */
  tree_solve(s, s->Hlx, nlx, TN_WLO(s), TN_WHI(s));
  if (s->has_lb) tree_solve(s, s->Hlb, nb, NULL, NULL);
  tree_syrk(s, s->Hlx, nlx, TN_WLO(s), TN_WHI(s), k->tmp_lx);
  mocap__ric_rs_w_update(k, s);
  if (nc <= 0) return MOCAP_OK;
  /* V = A^T from A's blocks (node j's own rows meet j and its parent). */
  const int *off = TN_OFF(s), *par = TN_PAR(s), *olo = TN_OLO(s), *ohi = TN_OHI(s);
  memset(s->V, 0, (size_t)nl * (size_t)nc * sizeof *s->V);
  for (int a = 0; a < s->nn; ++a)
    for (int side = 0; side < 2; ++side) {
      const int q = side ? par[a] : a;
      if (q < 0) continue;
      for (int r = olo[a]; r < ohi[a]; ++r)
        for (int i = off[q]; i < off[q + 1]; ++i) s->V[(size_t)r * (size_t)nl + (size_t)i] = s->A[(size_t)i * (size_t)nc + (size_t)r];
    }
  /* V = L^-1 A^T, M = V^T V, Z = V^T W */
  tree_solve(s, s->V, nc, TN_VLO(s), TN_VHI(s));
  tree_syrk(s, s->V, nc, TN_VLO(s), TN_VHI(s), s->M);
  if (mocap__chol(nc, s->M)) return mocap__ric_fail(k, t, MOCAP__PIVOT_CONSTRAINTS);
  tree_gemm(s, s->V, s->Hlx, k->tmp_c);
  mocap__ric_rs_z_update(k, s);
  return MOCAP_OK;
}

/* The dense path's forward substitution node by node on the ranges
 * (tree_solve's structure): r_l + rho A^T r_c, y_l = L^-1 r_l,
 * r_x[lx] -= W^T y_l, z = L_M^-1 (V^T y_l + c), r_x[lx] += W^T V L_M^-T z. */
static void tree_fwd(ric_t *k, ric_stage *s, double *gbf) {
  const int nb = k->nb, nn = s->nn, nl = s->nl, nc = s->nc, nlx = s->nlx, inc = 1;
  const int *off = TN_OFF(s), *par = TN_PAR(s), *wlo = TN_WLO(s), *whi = TN_WHI(s), *vlo = TN_VLO(s), *vhi = TN_VHI(s);
  const double one = 1.0, mone = -1.0;
  double *gl = s->gl;
  if (nc > 0) mocap__ric_tree_al_rhs(s);
  for (int a = 0; a < nn; ++a) {
    int nj = off[a + 1] - off[a];
    dtrsv_("L", "N", "N", &nj, s->Hll + (size_t)off[a] * (size_t)nl + (size_t)off[a], &nl, gl + off[a], &inc);
    if (par[a] < 0) continue;
    int np = off[par[a] + 1] - off[par[a]];
    dgemv_("N", &np, &nj, &mone, s->Hll + (size_t)off[a] * (size_t)nl + (size_t)off[par[a]], &nl, gl + off[a], &inc, &one,
           gl + off[par[a]], &inc);
  }
  double *u = k->tmp_vec; /* nlx (or nb) values */
  memset(u, 0, (size_t)(nlx > nb ? nlx : nb) * sizeof *u);
  mocap__node_gemv(1, nn, off, wlo, whi, s->Hlx, nl, gl, u);
  for (int i = 0; i < nlx; ++i) s->gx[s->lxmap[i]] -= u[i];
  if (s->has_lb && gbf) mocap__gemv(nl, nb, -1.0, s->Hlb, gl, gbf, 1);
  if (nc == 0) return;
  double *w1 = k->tmp_vec + (nlx > nb ? nlx : nb), *w2 = w1 + nc;
  memcpy(w1, s->c, (size_t)nc * sizeof *w1);
  mocap__node_gemv(1, nn, off, vlo, vhi, s->V, nl, gl, w1);
  mocap__trsv(nc, s->M, w1, 0);
  mocap__trsv(nc, s->M, w1, 1);
  memset(w2, 0, (size_t)nl * sizeof *w2);
  mocap__node_gemv(0, nn, off, vlo, vhi, s->V, nl, w1, w2);
  memset(u, 0, (size_t)nlx * sizeof *u);
  mocap__node_gemv(1, nn, off, wlo, whi, s->Hlx, nl, w2, u);
  for (int i = 0; i < nlx; ++i) s->gx[s->lxmap[i]] += u[i];
  if (s->has_lb && gbf) mocap__gemv(nl, nb, 1.0, s->Hlb, w2, gbf, 1);
}

/* Node by node: L_jj packed, L_pj, and the rows of W and V on the node's
 * ranges (the rest of them is zero); L_M packed. */
static void tree_store(const ric_t *k, const ric_stage *s, ric_store *o) {
  const size_t nl = (size_t)s->nl;
  const int nn = s->nn, *off = TN_OFF(s), *par = TN_PAR(s), *wlo = TN_WLO(s), *whi = TN_WHI(s), *vlo = TN_VLO(s),
            *vhi = TN_VHI(s);
  (void)k;
  double *ql = o->Ll, *qw = o->W, *qv = o->V;
  for (int a = 0; a < nn; ++a) {
    const int nj = off[a + 1] - off[a], np = par[a] >= 0 ? off[par[a] + 1] - off[par[a]] : 0;
    const double *col = s->Hll + (size_t)off[a] * nl;
    for (int c = 0; c < nj; ++c, col += nl)
      for (int i = c; i < nj; ++i) *ql++ = col[off[a] + i];
    col = s->Hll + (size_t)off[a] * nl;
    for (int c = 0; c < nj && np; ++c, col += nl)
      for (int i = 0; i < np; ++i) *ql++ = col[off[par[a]] + i];
    for (int c = wlo[a]; c < whi[a]; ++c)
      for (int i = 0; i < nj; ++i) *qw++ = s->Hlx[(size_t)c * nl + (size_t)(off[a] + i)];
    for (int c = vlo[a]; c < vhi[a]; ++c)
      for (int i = 0; i < nj; ++i) *qv++ = s->V[(size_t)c * nl + (size_t)(off[a] + i)];
  }
  mocap__pack_lower(s->nc, s->M, o->M);
}

/* The local recovery from the store's node layout (tree_store):
 * u = y_l - W x[lx] - Wb db, nu = M^-1 (V^T u + c), dl = L^-T (u - V nu),
 * the products node by node on the ranges and L^-T from the root down. */
static void tree_bwd(ric_t *k, const ric_stage *s, const ric_store *o, const double *xl) {
  const int nb = k->nb, nn = s->nn, *off = TN_OFF(s), *par = TN_PAR(s), *wlo = TN_WLO(s), *whi = TN_WHI(s),
            *vlo = TN_VLO(s), *vhi = TN_VHI(s);
  double *u = o->yl;
  const double *qw = o->W;
  for (int a = 0; a < nn; ++a) {
    const int nj = off[a + 1] - off[a], wr = whi[a] - wlo[a];
    if (wr > 0) mocap__gemv(nj, wr, -1.0, qw, xl + wlo[a], u + off[a], 0);
    qw += (size_t)nj * (size_t)wr;
  }
  if (s->has_lb) mocap__gemv(s->nl, nb, -1.0, o->Wb, k->db, u, 0);
  if (s->nc > 0) {
    double *z = o->c; /* c becomes this stage's multipliers */
    const double *qv = o->V;
    for (int a = 0; a < nn; ++a) {
      const int nj = off[a + 1] - off[a], vr = vhi[a] - vlo[a];
      if (vr > 0) mocap__gemv(nj, vr, 1.0, qv, u + off[a], z + vlo[a], 1);
      qv += (size_t)nj * (size_t)vr;
    }
    mocap__tpsv(s->nc, o->M, z, 0);
    mocap__tpsv(s->nc, o->M, z, 1);
    qv = o->V;
    for (int a = 0; a < nn; ++a) {
      const int nj = off[a + 1] - off[a], vr = vhi[a] - vlo[a];
      if (vr > 0) mocap__gemv(nj, vr, -1.0, qv, z + vlo[a], u + off[a], 0);
      qv += (size_t)nj * (size_t)vr;
    }
    memcpy(k->nusol + s->coff, z, (size_t)s->nc * sizeof *z);
  }
  /* dl = L^-T u: from the root down, u_j -= L_pj^T u_p, u_j = L_jj^-T u_j. */
  const double *ql = o->Ll + s->sLl;
  for (int a = nn - 1; a >= 0; --a) {
    const int nj = off[a + 1] - off[a], np = par[a] >= 0 ? off[par[a] + 1] - off[par[a]] : 0;
    ql -= (size_t)nj * (size_t)(nj + 1) / 2 + (size_t)np * (size_t)nj;
    double *uj = u + off[a];
    if (np) {
      const double *Lpj = ql + (size_t)nj * (size_t)(nj + 1) / 2, *up = u + off[par[a]];
      for (int c = 0; c < nj; ++c) {
        double acc = 0.0;
        for (int i = 0; i < np; ++i) acc += Lpj[(size_t)c * (size_t)np + (size_t)i] * up[i];
        uj[c] -= acc;
      }
    }
    mocap__packed_ltsolve(nj, ql, uj); /* L_jj packed lower by columns */
  }
  memcpy(k->lsol + s->goff, u, (size_t)s->nl * sizeof *u);
}

/* The store's doubles of the node layout (tree_store); L_M dense packed. */
static void tree_store_sizes(ric_stage *s) {
  const int *off = TN_OFF(s), *par = TN_PAR(s), *wlo = TN_WLO(s), *whi = TN_WHI(s), *vlo = TN_VLO(s), *vhi = TN_VHI(s);
  s->sLl = s->sW = s->sV = 0;
  s->sM = (size_t)s->nc * (size_t)(s->nc + 1) / 2;
  for (int a = 0; a < s->nn; ++a) {
    size_t nj = (size_t)(off[a + 1] - off[a]), np = par[a] >= 0 ? (size_t)(off[par[a] + 1] - off[par[a]]) : 0;
    s->sLl += nj * (nj + 1) / 2 + np * nj;
    s->sW += nj * (size_t)(whi[a] - wlo[a]);
    s->sV += nj * (size_t)(vhi[a] - vlo[a]);
  }
}

const ric_local_ops mocap__ric_local_tree = {tree_store_sizes, tree_factor, tree_fwd, tree_store, tree_bwd};
