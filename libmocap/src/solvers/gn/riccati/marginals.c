/* marginals.c: selected inversion of the Riccati factors (marginals.h,
 * docs/solver.md "Posterior uncertainty").
 *
 * The reduced system in z = (x_0 ... x_{S-1}, b) that the recursion
 * factorises is S = L L^T, L block lower bidiagonal with diagonal blocks
 * L_t, subdiagonal blocks U_t^T = (L_t^-1 C_t)^T and border rows E_t^T.
 * Its inverse Sigma = S^-1 is the covariance of z, and Sigma = L^-T L^-1
 * gives, backwards from the border (Takahashi's equations; the same
 * recursion as the Rauch-Tung-Striebel smoother's), with s = (x_{t+1}, b)
 * the stage's successors in the elimination order and G_t = [U_t | E_t]:
 *   Y_t = L_t^-T G_t,   Sigma_{t,s} = -Y_t Sigma_{s,s},
 *   Sigma_{t,t} = D_t^-1 - Sigma_{t,s} Y_t^T,
 * so each stage needs only the joint covariance of (x_{t+1}, b), which the
 * step before made: O(S) work, no dense inverse.
 *
 * A stage's local variables l_t (and multipliers) are eliminated from the
 * local KKT block K_t = [H_ll + reg I, A^T; A, 0] given z_t = (x_t's
 * compressed coordinates, b), l_t = K_t^-1 (r - B_t z_t) with B_t = [H_lx,
 * H_lb; 0, 0], so
 *   Cov(l_t) = [K_t^-1]_ll + X_t Sigma_{z_t} X_t^T,   X_t = [K_t^-1 B_t]_l
 * (the Schur-complement form of the inverse). K_t is rebuilt here by
 * assembling the stage again (the variants' stores are not meant for it; the
 * augmented-Lagrangian rho A^T A the factorisation adds changes neither
 * term). This pass allocates its own workspace once, outside any solver
 * iteration. */
#include <string.h>

#include "core/util.h"
#include "solvers/gn/dense.h"
#include "solvers/gn/marginals.h"
#include "solvers/gn/riccati/internal.h"

/* The local block's range-space inversion tries rho this many times, each
 * this factor larger than the last, before it calls M singular. */
#define MOCAP__MARG_RHO_TRIES 3
#define MOCAP__MARG_RHO_RAISE 1e3

void dpotri_(const char *uplo, const int *n, double *a, const int *lda, int *info);

/* C (m x n) = alpha op(A) op(B) + beta C, column-major, k the inner size. */
static void gemm(const char *ta, const char *tb, int m, int n, int k, double alpha, const double *A, int lda,
                 const double *B, int ldb, double beta, double *C, int ldc) {
  if (m <= 0 || n <= 0) return;
  if (k <= 0) {
    for (int j = 0; j < n; ++j)
      for (int i = 0; i < m; ++i) C[(size_t)j * (size_t)ldc + (size_t)i] *= beta;
    return;
  }
  dgemm_(ta, tb, &m, &n, &k, &alpha, A, &lda, B, &ldb, &beta, C, &ldc);
}

/* The lower triangle of a (n x n) into its upper one. */
static void mirror_lower(int n, double *a) {
  for (int j = 0; j < n; ++j)
    for (int i = j + 1; i < n; ++i) a[(size_t)i * (size_t)n + (size_t)j] = a[(size_t)j * (size_t)n + (size_t)i];
}

/* (a + a^T) / 2 in place. */
static void symmetrise(int n, double *a) {
  for (int j = 0; j < n; ++j)
    for (int i = j + 1; i < n; ++i) {
      double *u = a + (size_t)j * (size_t)n + (size_t)i, *v = a + (size_t)i * (size_t)n + (size_t)j;
      *u = *v = 0.5 * (*u + *v);
    }
}

/* The groups, shared by the parts' passes (read-only once made). */
typedef struct mg_groups {
  size_t n_groups;
  const size_t *start, *off;
  const int *blocks;
  double *cov;
  int *gkind, *gstage, *gdim; /* per group */
  int *sg_start, *sg;         /* groups by stage (stage S: the border's) */
  int nxmax, nb, nlmax, ncmax, nselmax, nlxmax;
} mg_groups;

/* One pass over the stages of one part (q), backwards in its processing
 * order, with its own buffers. */
typedef struct mg_t {
  const mg_groups *g;
  ric_t *q;   /* the part whose stages, store and stage buffers it reads */
  int nsucc;  /* x coordinates of the successor in Pn */
  int st;
  /* the recursion's buffers */
  double *Pn, *Pw, *Lf, *G, *Y, *X, *Stt, *Stb;
  /* the local ones */
  double *K, *R, *Gs, *T1, *Sz, *C, *V, *Sm, *U, *Q;
  int *sel;
} mg_t;

static void mg_free(mg_t *m) {
  void *bufs[] = {m->Pn, m->Pw, m->Lf, m->G, m->Y, m->X,  m->Stt, m->Stb, m->K,
                  m->R,  m->Gs, m->T1, m->Sz, m->C, m->V, m->Sm,  m->U,   m->Q, m->sel};
  for (size_t i = 0; i < sizeof bufs / sizeof *bufs; ++i) mocap__free(bufs[i]);
}

static void groups_free(mg_groups *g) {
  void *bufs[] = {g->gkind, g->gstage, g->gdim, g->sg_start, g->sg};
  for (size_t i = 0; i < sizeof bufs / sizeof *bufs; ++i) mocap__free(bufs[i]);
}

static double *dalloc(size_t n) { return mocap__malloc((n ? n : 1) * sizeof(double)); }

/* Each group's kind, stage and size, the groups by stage, and the largest
 * sizes the passes' buffers need. */
static int groups_setup(mg_groups *m, const ric_t *k) {
  const int S = k->n_stages, nb = k->nb;
  const size_t ng = m->n_groups;
  m->gkind = mocap__calloc(ng + 1, sizeof(int));
  m->gstage = mocap__calloc(ng + 1, sizeof(int));
  m->gdim = mocap__calloc(ng + 1, sizeof(int));
  m->sg_start = mocap__calloc((size_t)S + 3, sizeof(int));
  m->sg = mocap__calloc(ng + 1, sizeof(int));
  if (!m->gkind || !m->gstage || !m->gdim || !m->sg_start || !m->sg) return MOCAP_E_NOMEM;
  for (size_t g = 0; g < ng; ++g) {
    int kind = -1, stage = -1, d = 0;
    for (size_t i = m->start[g]; i < m->start[g + 1]; ++i) {
      if (m->blocks[i] < 0 || (size_t)m->blocks[i] >= k->p->n_blocks) return MOCAP_E_INVALID;
      const ric_slot *sl = &k->slot[m->blocks[i]];
      const int st = sl->kind == RIC_B ? S : sl->stage;
      if (sl->kind == RIC_CONST || (kind >= 0 && (sl->kind != kind || st != stage))) return MOCAP_E_UNSUPPORTED;
      kind = sl->kind, stage = st, d += sl->size;
    }
    if (kind < 0) kind = RIC_B, stage = S; /* an empty group */
    m->gkind[g] = kind, m->gstage[g] = stage, m->gdim[g] = d;
    m->sg_start[stage + 1]++;
  }
  for (int t = 0; t <= S; ++t) m->sg_start[t + 1] += m->sg_start[t];
  /* Counted into sg_start[stage + 1], filled advancing sg_start[stage], shifted back. */
  for (size_t g = 0; g < ng; ++g) m->sg[m->sg_start[m->gstage[g]]++] = (int)g;
  for (int t = S; t > 0; --t) m->sg_start[t] = m->sg_start[t - 1];
  m->sg_start[0] = 0;
  m->nb = nb;
  for (int t = 0; t < S; ++t) {
    const ric_stage *s = &k->stage[t];
    int nsel = 0;
    for (int i = m->sg_start[t]; i < m->sg_start[t + 1]; ++i)
      if (m->gkind[m->sg[i]] == RIC_L) nsel += m->gdim[m->sg[i]];
    if (s->nx > m->nxmax) m->nxmax = s->nx;
    if (nsel > m->nselmax) m->nselmax = nsel;
    if (nsel > 0 && s->nl > m->nlmax) m->nlmax = s->nl;
    if (nsel > 0 && s->nc > m->ncmax) m->ncmax = s->nc;
    if (nsel > 0 && s->nlx > m->nlxmax) m->nlxmax = s->nlx;
  }
  return MOCAP_OK;
}

/* A pass's buffers, for the largest stage. */
static int mg_setup(mg_t *m, const mg_groups *g, ric_t *q) {
  m->g = g, m->q = q, m->nsucc = 0, m->st = MOCAP_OK;
  const size_t nb = (size_t)g->nb;
  const size_t nx = (size_t)g->nxmax, n2 = nx + nb, nl = (size_t)g->nlmax, nc = (size_t)g->ncmax;
  const size_t ns = (size_t)g->nselmax, nz = (size_t)g->nlxmax + nb;
  m->Pn = dalloc(n2 * n2), m->Pw = dalloc(n2 * n2), m->Lf = dalloc(nx * nx);
  m->G = dalloc(nx * n2), m->Y = dalloc(nx * n2), m->X = dalloc(nx * n2);
  m->Stt = dalloc(nx * nx), m->Stb = dalloc(nx * nb);
  m->K = dalloc(nl * nl), m->R = dalloc(nl * ns), m->Gs = dalloc(ns * nz), m->T1 = dalloc(ns * nz);
  m->Sz = dalloc(nz * nz), m->C = dalloc(ns * ns), m->V = dalloc(nl * nc), m->Sm = dalloc(nc * nc);
  m->U = dalloc(nc * ns), m->Q = dalloc(nl * ns);
  m->sel = mocap__calloc(ns + 1, sizeof(int));
  if (!m->Pn || !m->Pw || !m->Lf || !m->G || !m->Y || !m->X || !m->Stt || !m->Stb || !m->K || !m->R || !m->Gs ||
      !m->T1 || !m->Sz || !m->C || !m->V || !m->Sm || !m->U || !m->Q || !m->sel)
    return MOCAP_E_NOMEM;
  return MOCAP_OK;
}

/* The d x d covariance of group g from the n x n matrix Sig: at the
 * offsets of its blocks' slots (base < 0), or at the rows base, base + 1,
 * ... in the group's order. */
static void put_group(const mg_groups *m, const ric_t *k, size_t g, const double *Sig, int n, int base) {
  double *out = m->cov + m->off[g];
  const int d = m->gdim[g];
  int ci = 0;
  for (size_t bj = m->start[g]; bj < m->start[g + 1]; ++bj) {
    const ric_slot *sj = &k->slot[m->blocks[bj]];
    for (int b = 0; b < sj->size; ++b, ++ci) {
      const int cj = base >= 0 ? base + ci : sj->off + b;
      int ri = 0;
      for (size_t bi = m->start[g]; bi < m->start[g + 1]; ++bi) {
        const ric_slot *si = &k->slot[m->blocks[bi]];
        for (int a = 0; a < si->size; ++a, ++ri) {
          const int rj = base >= 0 ? base + ri : si->off + a;
          out[(size_t)ci * (size_t)d + (size_t)ri] = Sig[(size_t)cj * (size_t)n + (size_t)rj];
        }
      }
    }
  }
}

/* Stage t's local KKT block assembled again at the problem's current values
 * (its residual group and constraints, without the border's accumulators;
 * k->recompute repeats the curvature gate's decisions of the factorisation,
 * none when it had no multipliers). */
static int assemble_local(ric_t *k, int t) {
  const int S = k->n_stages;
  double dummy = 0.0, viol = 0.0;
  mocap__ric_bind_stage(k, t);
  mocap__ric_zero_stage(k, t);
  if (t + 1 < S) {
    mocap__ric_bind_stage(k, t + 1);
    mocap__ric_zero_stage(k, t + 1);
  }
  const int save = k->recompute;
  k->recompute = 1;
  int st = MOCAP_OK;
  /* Only the residuals that reach a local block: the others (the dynamics,
   * the costly ones) add nothing to H_ll, H_lx or H_lb. */
  for (int n = k->res_start[t]; n < k->res_start[t + 1] && !st; ++n) {
    const mocap__term *term = &k->p->res[k->res_order[n]];
    const int *bl = mocap__term_blocks(k->p, term);
    int local = 0;
    for (int i = 0; i < term->n_blocks && !local; ++i) local = k->slot[bl[i]].kind == RIC_L;
    if (local) st = mocap__ric_acc_residual(k, (size_t)k->res_order[n], &dummy);
  }
  for (int n = k->con_start[t]; n < k->con_start[t + 1] && !st; ++n)
    st = mocap__ric_acc_constraint(k, (size_t)k->con_order[n], &viol);
  k->recompute = save;
  return st;
}

/* The local groups of stage t, from Sigma_tt (Stt) and Sigma_tb (Stb). */
static int local_groups(mg_t *m, int t) {
  const mg_groups *g = m->g;
  ric_t *k = m->q;
  const int nb = g->nb;
  int nsel = 0;
  for (int i = g->sg_start[t]; i < g->sg_start[t + 1]; ++i) {
    const int gi = g->sg[i];
    if (g->gkind[gi] != RIC_L) continue;
    for (size_t b = g->start[gi]; b < g->start[gi + 1]; ++b) {
      const ric_slot *sl = &k->slot[g->blocks[b]];
      for (int a = 0; a < sl->size; ++a) m->sel[nsel++] = sl->off + a;
    }
  }
  if (nsel == 0) return MOCAP_OK;
  int st = assemble_local(k, t);
  if (st) return st;
  const ric_stage *s = &k->stage[t];
  const int nl = s->nl, nc = s->nc, nlx = s->nlx, nbl = s->has_lb ? nb : 0, nz = nlx + nbl;
  const size_t ln = (size_t)nl;
  /* [K^-1]_l of K = [H + reg I, A^T; A, 0] by the range space of
   * M = H + reg I + rho A^T A (the same for any rho > 0: A u = 0 in K's
   * solutions; rho scales A^T A to H's largest diagonal entry), with
   * M = L L^T, V = L^-1 A^T, S = V^T V = L_S L_S^T and E the unit columns
   * sel: T = L^-1 E, u = L_S^-1 V^T T, and
   *   [K^-1]_{sel,sel} = T^T T - u^T u,
   *   [K^-1]_{l,sel} = Q = L^-T (T - V L_S^-T u). */
  double *M = m->K, *V = m->V, *Sm = m->Sm, *T = m->R, *u = m->U, *Q = m->Q;
  double hmax = 0.0, amax = 0.0;
  for (int j = 0; j < nl; ++j) {
    const double hjj = s->Hll[(size_t)j * ln + (size_t)j] + k->reg;
    if (hjj > hmax) hmax = hjj;
    double aa = 0.0;
    for (int r = 0; r < nc; ++r) {
      const double v = s->A[(size_t)j * (size_t)nc + (size_t)r];
      V[(size_t)r * ln + (size_t)j] = v; /* A^T */
      aa += v * v;
    }
    if (aa > amax) amax = aa;
  }
  /* rho: the factorisation's own where it formed M (so M is the matrix it
   * factorised), else scaled as it would be; raised where M is not positive
   * definite at it (the constraint curvature can make H_ll indefinite off
   * A's null space, which a larger rho covers). */
  double rho = s->rho > 0.0 ? s->rho : MOCAP__RICCATI_AL_SCALE * (hmax > 0.0 ? hmax : 1.0) / (amax > 0.0 ? amax : 1.0);
  int bad = 1;
  for (int attempt = 0; attempt < MOCAP__MARG_RHO_TRIES && bad; ++attempt, rho *= MOCAP__MARG_RHO_RAISE) {
    for (int j = 0; j < nl; ++j) {
      for (int i = j; i < nl; ++i) M[(size_t)j * ln + (size_t)i] = s->Hll[(size_t)j * ln + (size_t)i];
      M[(size_t)j * ln + (size_t)j] += k->reg;
    }
    if (nc > 0 && amax > 0.0) {
      const double one = 1.0;
      dsyrk_("L", "N", &nl, &nc, &rho, V, &nl, &one, M, &nl);
    }
    bad = mocap__chol(nl, M);
  }
  if (bad) return mocap__ric_fail(k, t, MOCAP__PIVOT_LOCAL);
  memset(T, 0, ln * (size_t)nsel * sizeof *T);
  for (int q = 0; q < nsel; ++q) T[(size_t)q * ln + (size_t)m->sel[q]] = 1.0;
  mocap__trsm_lln(nl, nsel, M, T);
  memset(m->C, 0, (size_t)nsel * (size_t)nsel * sizeof *m->C);
  mocap__syrk_t(nsel, nl, 1.0, T, m->C); /* T^T T */
  memcpy(Q, T, ln * (size_t)nsel * sizeof *Q);
  if (nc > 0) {
    mocap__trsm_lln(nl, nc, M, V);
    memset(Sm, 0, (size_t)nc * (size_t)nc * sizeof *Sm);
    mocap__syrk_t(nc, nl, 1.0, V, Sm);
    if (mocap__chol(nc, Sm)) return mocap__ric_fail(k, t, MOCAP__PIVOT_CONSTRAINTS);
    memset(u, 0, (size_t)nc * (size_t)nsel * sizeof *u);
    mocap__gemm_tn(nc, nsel, nl, 1.0, V, T, u);
    mocap__trsm_lln(nc, nsel, Sm, u);
    mocap__syrk_t(nsel, nc, -1.0, u, m->C);
    const double one = 1.0, mone = -1.0;
    dtrsm_("L", "L", "T", "N", &nc, &nsel, &one, Sm, &nc, u, &nc);
    dgemm_("N", "N", &nl, &nsel, &nc, &mone, V, &nl, u, &nc, &one, Q, &nl);
  }
  mirror_lower(nsel, m->C);
  {
    const double one = 1.0;
    if (nl > 0 && nsel > 0) dtrsm_("L", "L", "T", "N", &nl, &nsel, &one, M, &nl, Q, &nl);
  }
  /* Gs = Q^T [H_lx | H_lb] (adjacent in the stage buffer). */
  gemm("T", "N", nsel, nz, nl, 1.0, Q, nl, s->Hlx, nl, 0.0, m->Gs, nsel);
  /* Sigma of z_t = (x_t's compressed coordinates, b). */
  const size_t nx = (size_t)s->nx;
  for (int c = 0; c < nz; ++c)
    for (int a = 0; a < nz; ++a) {
      double v;
      if (a < nlx && c < nlx) v = m->Stt[(size_t)s->lxmap[c] * nx + (size_t)s->lxmap[a]];
      else if (a < nlx) v = m->Stb[(size_t)(c - nlx) * nx + (size_t)s->lxmap[a]];
      else if (c < nlx) v = m->Stb[(size_t)(a - nlx) * nx + (size_t)s->lxmap[c]];
      else v = m->Pw[(size_t)(c - nlx) * (size_t)nb + (size_t)(a - nlx)]; /* Sigma_bb */
      m->Sz[(size_t)c * (size_t)nz + (size_t)a] = v;
    }
  gemm("N", "N", nsel, nz, nz, 1.0, m->Gs, nsel, m->Sz, nz, 0.0, m->T1, nsel);
  gemm("N", "T", nsel, nsel, nz, 1.0, m->T1, nsel, m->Gs, nsel, 1.0, m->C, nsel);
  symmetrise(nsel, m->C);
  /* Each local group's block: its coordinates are consecutive in sel. */
  int base = 0;
  for (int i = g->sg_start[t]; i < g->sg_start[t + 1]; ++i) {
    const int gi = g->sg[i];
    if (g->gkind[gi] != RIC_L) continue;
    put_group(g, k, (size_t)gi, m->C, nsel, base);
    base += g->gdim[gi];
  }
  return MOCAP_OK;
}

/* Stage t of the pass's part (its successors in the elimination order are
 * the part's next stage, nsucc coordinates of it in Pn, and the border; a
 * stage factorised with no successor, the join, is given last = 1): its
 * Sigma_tt and Sigma_tb, its groups, and the successors' covariance of the
 * stage before it, (x_t, b). */
static int mg_stage(mg_t *m, int t, int last) {
  const mg_groups *g = m->g;
  ric_t *k = m->q;
  const int nb = g->nb;
  const ric_stage *s = &k->stage[t];
  const ric_store o = mocap__ric_store_of(k, t);
  const int c = last ? 0 : mocap__ric_nsucc(k, s);
  if (c == 0 && m->nsucc > 0) {
    /* No coupling to the successor: the successors are the border alone. */
    m->nsucc = 0;
    memcpy(m->Pn, m->Pw, (size_t)nb * (size_t)nb * sizeof *m->Pn);
  }
  if (c != m->nsucc) return MOCAP_E_INTERNAL;
  const int nx = s->nx, nsucc = m->nsucc, n2 = nsucc + nb;
  /* L_t unpacked. */
  {
    const double *lp = o.Lx;
    memset(m->Lf, 0, (size_t)nx * (size_t)nx * sizeof *m->Lf);
    for (int j = 0; j < nx; ++j) {
      memcpy(m->Lf + (size_t)j * (size_t)nx + j, lp, (size_t)(nx - j) * sizeof *lp);
      lp += nx - j;
    }
  }
  /* G = [U_t | E_t], U_t = L_t^-1 C_t from C_t's column ranges (C_{t-1}^T's
   * in a part that runs backwards in time). */
  memset(m->G, 0, (size_t)nx * (size_t)n2 * sizeof *m->G);
  {
    const int *lo = mocap__ric_succ_lo(k->dir, s), *hi = mocap__ric_succ_hi(k->dir, s);
    const double *cc = o.Cc;
    for (int j = 0; j < nsucc; ++j) {
      const int r0 = lo[j], n = hi[j] - r0;
      memcpy(m->G + (size_t)j * (size_t)nx + (size_t)r0, cc, (size_t)n * sizeof *cc);
      cc += n;
    }
    mocap__trsm_runs(nx, m->Lf, 0, nsucc, lo, m->G); /* C_t's zero rows stay zero */
    memcpy(m->G + (size_t)nsucc * (size_t)nx, o.E, (size_t)nx * (size_t)nb * sizeof *m->G);
  }
  /* Y = L^-T G, Sigma_{t,s} = -Y P, Sigma_tt = D^-1 - Sigma_{t,s} Y^T. */
  memcpy(m->Y, m->G, (size_t)nx * (size_t)n2 * sizeof *m->Y);
  if (nx > 0 && n2 > 0) {
    const double one = 1.0;
    dtrsm_("L", "L", "T", "N", &nx, &n2, &one, m->Lf, &nx, m->Y, &nx);
  }
  gemm("N", "N", nx, n2, n2, -1.0, m->Y, nx, m->Pn, n2, 0.0, m->X, nx);
  memcpy(m->Stt, m->Lf, (size_t)nx * (size_t)nx * sizeof *m->Stt);
  if (nx > 0) {
    int info = 0;
    dpotri_("L", &nx, m->Stt, &nx, &info);
    if (info) return mocap__ric_fail(k, t, MOCAP__PIVOT_COUPLED);
  }
  mirror_lower(nx, m->Stt);
  gemm("N", "T", nx, nx, n2, -1.0, m->X, nx, m->Y, nx, 1.0, m->Stt, nx);
  symmetrise(nx, m->Stt);
  memcpy(m->Stb, m->X + (size_t)nsucc * (size_t)nx, (size_t)nx * (size_t)nb * sizeof *m->Stb);
  for (int i = g->sg_start[t]; i < g->sg_start[t + 1]; ++i)
    if (g->gkind[g->sg[i]] == RIC_X) put_group(g, k, (size_t)g->sg[i], m->Stt, nx, -1);
  int st = local_groups(m, t);
  if (st) return st;
  /* The successors' covariance of the stage before: (x_t, b). */
  const int n3 = nx + nb;
  double *P = m->Pn; /* Sigma_bb is its trailing block and stays there */
  const double *bb = m->Pw;
  for (int j = 0; j < n3; ++j)
    for (int i = 0; i < n3; ++i) {
      double v;
      if (i < nx && j < nx) v = m->Stt[(size_t)j * (size_t)nx + (size_t)i];
      else if (i < nx) v = m->Stb[(size_t)(j - nx) * (size_t)nx + (size_t)i];
      else if (j < nx) v = m->Stb[(size_t)(i - nx) * (size_t)nx + (size_t)j];
      else v = bb[(size_t)(j - nx) * (size_t)nb + (size_t)(i - nx)];
      P[(size_t)j * (size_t)n3 + (size_t)i] = v;
    }
  m->nsucc = nx;
  return MOCAP_OK;
}

/* The pass over the part's processing indices i1 - 1 down to 0. */
static void mg_part(mg_t *m, int i1) {
  for (int i = i1 - 1; i >= 0 && !m->st; --i) m->st = mg_stage(m, mocap__ric_stage_at(m->q, i), 0);
}

int mocap__riccati_factors_kept(const mocap__kkt_riccati *k) {
  if (!k || !k->kept) return 0;
  for (int p = 0; p < k->n_parts && k->n_parts > 1; ++p)
    if (!k->parts[p] || k->parts[p]->chunked) return 0;
  return k->n_parts > 1 || !k->chunked;
}

int mocap__ric_marginals(mocap__kkt_riccati *k, size_t n_groups, const size_t *start, const int *blocks,
                         const size_t *off, double *cov) {
  if (!k || !mocap__riccati_factors_kept(k)) return MOCAP_E_UNSUPPORTED;
  mg_groups g = {.n_groups = n_groups, .start = start, .off = off, .blocks = blocks, .cov = cov};
  mg_t m[2];
  memset(m, 0, sizeof m);
  const int two = k->n_parts > 1;
  ric_t *q0 = two ? k->parts[0] : k, *q1 = two ? k->parts[1] : NULL;
  int st = groups_setup(&g, k);
  if (!st) st = mg_setup(&m[0], &g, q0);
  if (!st && two) st = mg_setup(&m[1], &g, q1);
  const int S = k->n_stages, nb = k->nb;
  /* Sigma_bb = (L_b L_b^T)^-1, kept in Pw for the local groups; the
   * successors' covariance of the last stage is Sigma_bb alone. */
  if (!st && nb > 0) {
    int info = 0;
    memcpy(m[0].Pw, k->Hbb, (size_t)nb * (size_t)nb * sizeof *m[0].Pw);
    dpotri_("L", &nb, m[0].Pw, &nb, &info);
    if (info) st = mocap__ric_fail(k, -1, MOCAP__PIVOT_BORDER);
    mirror_lower(nb, m[0].Pw);
    memcpy(m[0].Pn, m[0].Pw, (size_t)nb * (size_t)nb * sizeof *m[0].Pn);
    for (int i = g.sg_start[S]; !st && i < g.sg_start[S + 1]; ++i) put_group(&g, k, (size_t)g.sg[i], m[0].Pw, nb, -1);
  }
  if (!st && !two) {
    mg_part(&m[0], S);
    st = m[0].st;
  } else if (!st) {
    /* The join stage m, factorised last (in part 1's store): then both parts
     * outwards from it, part 0 down to stage 0 and part 1 up to S-1, each
     * from the covariance of (x_m, b), in their threads when allowed. */
    const int jm = q1->join;
    m[0].q = q1;
    st = mg_stage(&m[0], jm, 1);
    m[0].q = q0;
    if (!st) {
      const size_t n3 = (size_t)(m[0].nsucc + nb);
      memcpy(m[1].Pn, m[0].Pn, n3 * n3 * sizeof *m[1].Pn);
      memcpy(m[1].Pw, m[0].Pw, (size_t)nb * (size_t)nb * sizeof *m[1].Pw);
      m[1].nsucc = m[0].nsucc;
      const int i1[2] = {q0->pt1 - q0->pt0, q1->pt1 - q1->pt0 - 1}; /* part 1's last index is the join */
#define MG_PART(p) mg_part(&m[p], i1[p])
      MOCAP__RIC_RUN_PARTS(k, MG_PART);
#undef MG_PART
      st = m[0].st ? m[0].st : m[1].st;
    }
  }
  mg_free(&m[0]);
  mg_free(&m[1]);
  groups_free(&g);
  return st;
}
