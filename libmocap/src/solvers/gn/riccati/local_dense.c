/* local_dense.c: the dense local elimination of a stage (riccati/internal.h,
 * RIC_DENSE): the range-space Schur complement of the stage's local KKT
 * block in the problem's block order. Cholesky of H_ll + rho A^T A = L L^T,
 * W = L^-1 H_lx (zero above each compressed column's first row: wlo),
 * Wb = L^-1 H_lb, V = L^-1 A^T, M = V^T V = L_M L_M^T, Z = L_M^-1 V^T W, and
 * onto x_t: H_xx -= W^T W - Z^T Z (H_xb, the border likewise with Wb, Zb).
 * The two range-space steps that follow the local factor (W's and Z's
 * updates of the Schur complement) are shared with the range-space tree
 * (local_tree.c), whose kernels work node by node on the same arrays. */
#include <math.h>
#include <string.h>

#include "solvers/gn/dense.h"
#include "solvers/gn/riccati/internal.h"

static void dense_store_sizes(ric_stage *s) {
  const size_t nl = (size_t)s->nl;
  s->sLl = nl * (nl + 1) / 2, s->sW = nl * (size_t)s->nlx, s->sV = nl * (size_t)s->nc;
  s->sM = (size_t)s->nc * (size_t)(s->nc + 1) / 2;
}

/* Augmented-Lagrangian regularisation of the local block: the stage's
 * equations H_ll dl + H_lx dx + A^T nu = r_l, A dl = r_c are replaced by
 * (H_ll + rho A^T A) dl + H_lx dx + A^T nu = r_l + rho A^T r_c, A dl = r_c:
 * the same solution for any rho (the added rows are rho A^T times the
 * constraint rows). It makes H_ll well conditioned when some local variables
 * have (almost) no cost of their own: the position of a segment without a
 * sensor appears only in the joint constraints, so its H_ll block is the
 * damping mu alone, and the range-space Schur complement M = A H_ll^-1 A^T
 * then mixes entries of 1/mu with O(1) ones; its solutions stopped
 * satisfying the linearised joint constraints (docs/scale.md). rho scales
 * A^T A to the largest diagonal entry of H_ll (units: those of H_ll over
 * those of A^T A; the joint rows are in metres). */
static void dense_al(ric_stage *s) {
  const int nl = s->nl, nc = s->nc;
  s->rho = 0.0;
  if (nl <= 0 || nc <= 0) return;
  double hmax = 0.0, amax = 0.0;
  for (int i = 0; i < nl; ++i) {
    hmax = fmax(hmax, s->Hll[(size_t)i * (size_t)nl + (size_t)i]);
    double a2 = 0.0;
    for (int a = 0; a < nc; ++a) a2 += s->A[(size_t)i * (size_t)nc + (size_t)a] * s->A[(size_t)i * (size_t)nc + (size_t)a];
    amax = fmax(amax, a2);
  }
  if (amax > 0.0 && hmax > 0.0 && isfinite(hmax)) {
    s->rho = MOCAP__RICCATI_AL_SCALE * hmax / amax;
    mocap__syrk_t(nl, nc, s->rho, s->A, s->Hll);
  }
}

/* With W = L^-1 H_lx and Wb = L^-1 H_lb made and tmp_lx = W^T W: H_xx -= W^T W,
 * H_xb -= W^T Wb and the border -= Wb^T Wb. */
void mocap__ric_rs_w_update(ric_t *k, ric_stage *s) {
  const int nb = k->nb, nl = s->nl, nlx = s->nlx;
  mocap__ric_scatter_sym(s, k->tmp_lx, -1.0);
  if (!s->has_lb) return;
  memset(k->tmp_lx, 0, (size_t)nlx * (size_t)nb * sizeof *k->tmp_lx);
  mocap__gemm_tn(nlx, nb, nl, 1.0, s->Hlx, s->Hlb, k->tmp_lx);
  mocap__ric_scatter_rows(s, k->tmp_lx, nb, -1.0);
  if (!k->recompute) mocap__syrk_t(nb, nl, -1.0, s->Hlb, k->Hbb);
}

/* With V = L^-1 A^T, L_M and Z = V^T W made (Z in tmp_c): Z = L_M^-1 Z, and
 * H_xx += Z^T Z, H_xb += Z^T Zb, the border += Zb^T Zb (Zb = L_M^-1 V^T Wb). */
void mocap__ric_rs_z_update(ric_t *k, ric_stage *s) {
  const int nb = k->nb, nl = s->nl, nc = s->nc, nlx = s->nlx;
  double *Z = k->tmp_c, *Zb = k->tmp_c + (size_t)nc * (size_t)nlx;
  mocap__trsm_lln(nc, nlx, s->M, Z);
  memset(k->tmp_lx, 0, (size_t)nlx * (size_t)nlx * sizeof *k->tmp_lx);
  mocap__syrk_t(nlx, nc, 1.0, Z, k->tmp_lx);
  mocap__ric_scatter_sym(s, k->tmp_lx, 1.0);
  if (!s->has_lb) return;
  memset(Zb, 0, (size_t)nc * (size_t)nb * sizeof *Zb);
  mocap__gemm_tn(nc, nb, nl, 1.0, s->V, s->Hlb, Zb);
  mocap__trsm_lln(nc, nb, s->M, Zb);
  memset(k->tmp_lx, 0, (size_t)nlx * (size_t)nb * sizeof *k->tmp_lx);
  mocap__gemm_tn(nlx, nb, nc, 1.0, Z, Zb, k->tmp_lx);
  mocap__ric_scatter_rows(s, k->tmp_lx, nb, 1.0);
  if (!k->recompute) mocap__syrk_t(nb, nc, 1.0, Zb, k->Hbb);
}

static int dense_factor(ric_t *k, ric_stage *s, int t) {
  const int nb = k->nb, nl = s->nl, nc = s->nc, nlx = s->nlx;
  dense_al(s);
  if (nl <= 0) return MOCAP_OK;
  if (mocap__chol(nl, s->Hll)) return mocap__ric_fail(k, t, MOCAP__PIVOT_LOCAL);
  /* W = L^-1 H_lx, Wb = L^-1 H_lb, tmp_lx = W^T W */
  mocap__trsm_runs(nl, s->Hll, 0, nlx, s->wlo, s->Hlx);
  if (s->has_lb) mocap__trsm_lln(nl, nb, s->Hll, s->Hlb);
  mocap__syrk_panels(nl, 0, nlx, s->wlo, s->Hlx, k->tmp_lx);
  mocap__ric_rs_w_update(k, s);
  if (nc <= 0) return MOCAP_OK;
  for (int a = 0; a < nc; ++a)
    for (int b = 0; b < nl; ++b) s->V[(size_t)a * (size_t)nl + (size_t)b] = s->A[(size_t)b * (size_t)nc + (size_t)a];
  /* V = L^-1 A^T, M = V^T V, Z = V^T W */
  mocap__trsm_lln(nl, nc, s->Hll, s->V);
  memset(s->M, 0, (size_t)nc * (size_t)nc * sizeof *s->M);
  mocap__syrk_t(nc, nl, 1.0, s->V, s->M);
  if (mocap__chol(nc, s->M)) return mocap__ric_fail(k, t, MOCAP__PIVOT_CONSTRAINTS);
  double *Z = k->tmp_c;
  memset(Z, 0, (size_t)nc * (size_t)nlx * sizeof *Z);
  mocap__gemm_tn(nc, nlx, nl, 1.0, s->V, s->Hlx, Z);
  mocap__ric_rs_z_update(k, s);
  return MOCAP_OK;
}

/* r_l + rho A^T r_c (s->c holds -r_c), y_l = L^-1 r_l, r_x[lx] -= W^T y_l,
 * r_b -= Wb^T y_l, z = L_M^-1 (V^T y_l + c), r_x[lx] += Z^T z. */
static void dense_fwd(ric_t *k, ric_stage *s, double *gbf) {
  const int nb = k->nb, nl = s->nl, nc = s->nc, nlx = s->nlx;
  if (nl <= 0) return;
  if (nc > 0 && s->rho > 0.0) mocap__gemv(nc, nl, -s->rho, s->A, s->c, s->gl, 1);
  mocap__trsv(nl, s->Hll, s->gl, 0); /* y_l */
  double *u = k->tmp_vec; /* nlx (or nb) values */
  memset(u, 0, (size_t)(nlx > nb ? nlx : nb) * sizeof *u);
  mocap__gemv(nl, nlx, 1.0, s->Hlx, s->gl, u, 1);
  for (int i = 0; i < nlx; ++i) s->gx[s->lxmap[i]] -= u[i];
  if (s->has_lb && gbf) mocap__gemv(nl, nb, -1.0, s->Hlb, s->gl, gbf, 1);
  if (nc <= 0) return;
  /* z = L_M^-1 (V^T y_l + c); Z^T z = W^T V L_M^-T z. */
  double *w1 = k->tmp_vec + (nlx > nb ? nlx : nb), *w2 = w1 + nc;
  memcpy(w1, s->c, (size_t)nc * sizeof *w1);
  mocap__gemv(nl, nc, 1.0, s->V, s->gl, w1, 1);
  mocap__trsv(nc, s->M, w1, 0);
  mocap__trsv(nc, s->M, w1, 1);
  memset(w2, 0, (size_t)nl * sizeof *w2);
  mocap__gemv(nl, nc, 1.0, s->V, w1, w2, 0);
  memset(u, 0, (size_t)nlx * sizeof *u);
  mocap__gemv(nl, nlx, 1.0, s->Hlx, w2, u, 1);
  for (int i = 0; i < nlx; ++i) s->gx[s->lxmap[i]] += u[i];
  if (s->has_lb && gbf) mocap__gemv(nl, nb, 1.0, s->Hlb, w2, gbf, 1);
}

static void dense_store(const ric_t *k, const ric_stage *s, ric_store *o) {
  const size_t nl = (size_t)s->nl, nc = (size_t)s->nc;
  (void)k;
  mocap__pack_lower(s->nl, s->Hll, o->Ll);
  memcpy(o->W, s->Hlx, nl * (size_t)s->nlx * sizeof *o->W);
  memcpy(o->V, s->V, nl * nc * sizeof *o->V);
  mocap__pack_lower(s->nc, s->M, o->M);
}

/* u = y_l - W dx[lx] - Wb db; nu = M^-1 (V^T u + c); dl = L^-T (u - V nu). */
static void dense_bwd(ric_t *k, const ric_stage *s, const ric_store *o, const double *xl) {
  double *u = o->yl;
  mocap__gemv(s->nl, s->nlx, -1.0, o->W, xl, u, 0);
  if (s->has_lb) mocap__gemv(s->nl, k->nb, -1.0, o->Wb, k->db, u, 0);
  if (s->nc > 0) {
    double *z = o->c; /* c becomes this stage's multipliers */
    mocap__gemv(s->nl, s->nc, 1.0, o->V, u, z, 1);
    mocap__tpsv(s->nc, o->M, z, 0);
    mocap__tpsv(s->nc, o->M, z, 1);
    mocap__gemv(s->nl, s->nc, -1.0, o->V, z, u, 0);
    memcpy(k->nusol + s->coff, z, (size_t)s->nc * sizeof *z);
  }
  mocap__tpsv(s->nl, o->Ll, u, 1);
  memcpy(k->lsol + s->goff, u, (size_t)s->nl * sizeof *u);
}

const ric_local_ops mocap__ric_local_dense = {dense_store_sizes, dense_factor, dense_fwd, dense_store, dense_bwd};

const ric_local_ops *mocap__ric_local(ric_variant v) {
  return v == RIC_TREE_KKT ? &mocap__ric_local_kkt : v == RIC_TREE_RS ? &mocap__ric_local_tree : &mocap__ric_local_dense;
}
