/* structure.c: the structured back end's create (riccati/internal.h), as
 * numbered steps: what each block is to the recursion, where it goes in its
 * stage, which terms each stage assembles, the zero patterns the kernels
 * skip, and every buffer, allocated once; the layout of the working stage
 * buffers and of the compact store; destroy.
 *
 * Memory: the assembly and factorisation work in three full stage buffers
 * (stages t-1, t, t+1, in cache); what the backward sweep needs of each stage
 * goes to a compact store: the Cholesky factors packed, C_t by its column
 * ranges (U_t x = L_t^-1 C_t x is recomputed, two triangular solves), E_t, W,
 * V and the forward-substituted right-hand sides. When the store of all S
 * stages exceeds the memory budget, it holds chunks of K stages (stage t in
 * slot t mod K) and checkpoints at the chunk starts (recursion.c). */
#include <stdlib.h>
#include <string.h>

#include "core/util.h"
#include "solvers/gn/riccati/internal.h"

/* Stage range of a term's free staged blocks; returns 0 if it has none. */
static int term_stages(const mocap_problem *p, const mocap__term *t, int *lo, int *hi, int *has_global) {
  const int *bl = mocap__term_blocks(p, t);
  int any = 0;
  *has_global = 0;
  for (int i = 0; i < t->n_blocks; ++i) {
    const mocap__block *b = &p->blocks[bl[i]];
    if (b->constant) continue;
    if (b->stage == MOCAP_STAGE_NONE) {
      *has_global = 1;
      continue;
    }
    if (!any || b->stage < *lo) *lo = b->stage;
    if (!any || b->stage > *hi) *hi = b->stage;
    any = 1;
  }
  return any;
}

ric_store mocap__ric_store_of(const ric_t *k, int t) {
  const ric_stage *s = &k->stage[t];
  const size_t nb = (size_t)k->nb, nx = (size_t)s->nx, nl = (size_t)s->nl;
  /* The slot of the stage's processing index in its part, modulo the chunk. */
  const int i = k->dir > 0 ? t - k->pt0 : k->pt1 - 1 - t;
  double *q = k->store + (size_t)(i % k->chunk) * k->store_len;
  ric_store o;
  o.Lx = q, q += nx * (nx + 1) / 2;
  o.Cc = q, q += s->ccnt;
  o.E = q, q += nx * nb;
  o.y = q, q += nx;
  o.Ll = q, q += s->sLl;
  o.W = q, q += s->sW;
  o.Wb = q, q += mocap__ric_keeps_wb(s) ? nl * nb : 0;
  o.V = q, q += s->sV;
  o.M = q, q += s->sM;
  o.yl = q, q += nl;
  o.c = q;
  return o;
}

size_t mocap__ric_store_size(const ric_stage *s, size_t nb) {
  const size_t nx = (size_t)s->nx, nl = (size_t)s->nl, nc = (size_t)s->nc;
  return nx * (nx + 1) / 2 + s->ccnt + nx * nb + nx + s->sLl + s->sW + (mocap__ric_keeps_wb(s) ? nl * nb : 0) +
         s->sV + s->sM + nl + nc;
}

/* Points stage t's blocks into its working buffer (t mod n_work), in the
 * order that mocap__ric_zero_stage relies on: Hxx, Hxb, C, Hll, Hlx, Hlb, A,
 * V, M; gx, gl, c. */
void mocap__ric_bind_stage(ric_t *k, int t) {
  ric_stage *s = &k->stage[t];
  const size_t b = (size_t)(t % k->n_work), nb = (size_t)k->nb;
  const size_t nx = (size_t)s->nx, nl = (size_t)s->nl, nc = (size_t)s->nc, nlx = (size_t)s->nlx;
  double *q = k->work_mpool + b * k->work_mat, *g = k->work_rpool + b * k->work_rhs;
  s->Hxx = q, q += nx * nx;
  s->Hxb = q, q += nx * nb; /* [F_t | C_t] side by side (C_{t-1}^T backward) */
  s->C = q, q += nx * (size_t)(s->nxn > s->nxp ? s->nxn : s->nxp);
  s->Hll = q, q += nl * nl;
  s->Hlx = q, q += nl * nlx;
  s->Hlb = q, q += s->has_lb ? nl * nb : 0;
  s->A = q, q += nc * nl;
  s->V = q, q += nl * nc;
  s->M = q;
  s->gx = g, g += nx;
  s->gl = g, g += nl;
  s->c = g;
}

/* The buffers a part owns (mocap__ric_part_buffers). */
void mocap__ric_free_part_buffers(ric_t *k) {
  void *bufs[] = {k->work_mpool, k->work_rpool, k->scratch, k->tmp_vec, k->tmp_lx, k->tmp_c,
                  k->tmp_schur,  k->ckpt,       k->store};
  for (size_t i = 0; i < sizeof bufs / sizeof *bufs; ++i) mocap__free(bufs[i]);
}

void mocap__ric_destroy(void *impl) {
  ric_t *k = impl;
  if (!k) return;
  mocap__ric_partition_destroy(k);
  mocap__ric_free_part_buffers(k);
  void *bufs[] = {k->stage,     k->slot,      k->con_order,  k->con_start, k->nucur, k->res_order,
                  k->res_start, k->con_stage, k->con_row,    k->lxmap_pool, k->Hbb,  k->gb,
                  k->db,        k->xsol,      k->lsol,       k->nusol,     k->glo,   k->gbf,
                  k->cpat_pool, k->wpat_pool, k->bpat_pool,  k->node_pool, k->xoff,  k->res_span,
                  k->gxo,       k->cval};
  for (size_t i = 0; i < sizeof bufs / sizeof *bufs; ++i) mocap__free(bufs[i]);
  mocap__free(k);
}

/* Step 1. What every block is: constant, global (the border), and of the
 * staged ones, coupled (in a residual spanning two stages) or local. A
 * residual may span two adjacent stages at the most. */
static int classify_blocks(ric_t *k) {
  const mocap_problem *p = k->p;
  for (size_t i = 0; i < p->n_blocks; ++i) {
    const mocap__block *b = &p->blocks[i];
    k->slot[i].size = b->tsize;
    k->slot[i].stage = b->stage;
    k->slot[i].kind = b->constant ? RIC_CONST : (b->stage == MOCAP_STAGE_NONE ? RIC_B : RIC_L);
    k->slot[i].lxoff = -1;
  }
  for (size_t r = 0; r < p->n_res; ++r) {
    int lo = 0, hi = 0, g;
    if (!term_stages(p, &p->res[r], &lo, &hi, &g)) continue;
    if (hi - lo > 1) return MOCAP_E_UNSUPPORTED;
    if (hi > lo) {
      const int *bl = mocap__term_blocks(p, &p->res[r]);
      for (int i = 0; i < p->res[r].n_blocks; ++i)
        if (k->slot[bl[i]].kind == RIC_L) k->slot[bl[i]].kind = RIC_X;
    }
  }
  return MOCAP_OK;
}

/* Step 2. Constraints may touch only local blocks of one stage. */
static int constraint_stages(ric_t *k) {
  const mocap_problem *p = k->p;
  for (size_t c = 0; c < p->n_con; ++c) {
    int lo = 0, hi = 0, g;
    if (!term_stages(p, &p->con[c], &lo, &hi, &g) || g || hi != lo) return MOCAP_E_UNSUPPORTED;
    const int *bl = mocap__term_blocks(p, &p->con[c]);
    for (int i = 0; i < p->con[c].n_blocks; ++i)
      if (k->slot[bl[i]].kind == RIC_X) return MOCAP_E_UNSUPPORTED;
    k->con_stage[c] = lo;
  }
  return MOCAP_OK;
}

/* Step 3. Offsets within stages and the border. The coupled blocks of a
 * stage are grouped: blocks that share a term reaching into the next or the
 * previous stage are placed together (for the estimator: each sensor's p, v,
 * q, with the mean-acceleration state next to the sensor it couples with),
 * groups in the order of their first block. Then C_t is block diagonal by
 * groups and its columns' first nonzero rows ascend, which the factorisation
 * exploits (mocap__trsm_runs). Local blocks and constraint rows follow the
 * problem's order (tree.c may reorder them). */
static int stage_offsets(ric_t *k) {
  const mocap_problem *p = k->p;
  const size_t nblk = p->n_blocks ? p->n_blocks : 1;
  int *par = mocap__malloc(nblk * sizeof *par), *head = mocap__malloc(nblk * sizeof *head), *nxt = mocap__malloc(nblk * sizeof *nxt);
  if (!par || !head || !nxt) {
    mocap__free(par), mocap__free(head), mocap__free(nxt);
    return MOCAP_E_NOMEM;
  }
  for (size_t i = 0; i < p->n_blocks; ++i) par[i] = (int)i, head[i] = -1;
  for (size_t r = 0; r < p->n_res; ++r) {
    int lo = 0, hi = 0, g;
    if (!term_stages(p, &p->res[r], &lo, &hi, &g) || hi == lo) continue;
    const int *bl = mocap__term_blocks(p, &p->res[r]);
    for (int side = lo; side <= hi; ++side) {
      int first = -1;
      for (int i = 0; i < p->res[r].n_blocks; ++i) {
        const ric_slot *si = &k->slot[bl[i]];
        if (si->kind != RIC_X || si->stage != side) continue;
        int a = bl[i];
        while (par[a] != a) a = par[a] = par[par[a]];
        if (first < 0) {
          first = a;
        } else if (a != first) {
          if (a < first) par[first] = a, first = a;
          else par[a] = first;
        }
      }
    }
  }
  for (size_t i = p->n_blocks; i-- > 0;) {
    if (k->slot[i].kind != RIC_X) continue;
    int a = (int)i;
    while (par[a] != a) a = par[a] = par[par[a]];
    nxt[i] = head[a];
    head[a] = (int)i;
  }
  for (size_t i = 0; i < p->n_blocks; ++i) { /* roots are their group's first block */
    if (k->slot[i].kind != RIC_X || par[i] != (int)i) continue;
    for (int j = head[i]; j >= 0; j = nxt[j]) {
      ric_slot *s = &k->slot[j];
      s->off = k->stage[s->stage].nx;
      k->stage[s->stage].nx += s->size;
    }
  }
  mocap__free(par), mocap__free(head), mocap__free(nxt);
  for (size_t i = 0; i < p->n_blocks; ++i) {
    ric_slot *s = &k->slot[i];
    if (s->kind == RIC_L) {
      s->off = k->stage[s->stage].nl;
      k->stage[s->stage].nl += s->size;
    } else if (s->kind == RIC_B) {
      s->off = k->nb;
      k->nb += s->size;
    }
  }
  for (size_t c = 0; c < p->n_con; ++c) {
    ric_stage *s = &k->stage[k->con_stage[c]];
    k->con_row[c] = s->nc;
    s->nc += p->con[c].n_res;
  }
  return MOCAP_OK;
}

/* Step 4. Residuals grouped by their first stage and constraints by stage
 * (counting sorts), so a stage can be assembled and factorised in one
 * sweep; the residuals without a stage last (group S). */
static void order_terms(ric_t *k) {
  const mocap_problem *p = k->p;
  const int S = k->n_stages;
  for (size_t r = 0; r < p->n_res; ++r) {
    int lo = 0, hi = 0, g;
    int grp = term_stages(p, &p->res[r], &lo, &hi, &g) ? lo : S;
    k->res_start[grp + 1]++;
  }
  for (int t = 0; t <= S; ++t) k->res_start[t + 1] += k->res_start[t];
  for (size_t r = 0; r < p->n_res; ++r) {
    int lo = 0, hi = 0, g;
    int grp = term_stages(p, &p->res[r], &lo, &hi, &g) ? lo : S;
    k->res_order[k->res_start[grp]++] = (int)r;
  }
  for (int t = S; t > 0; --t) k->res_start[t] = k->res_start[t - 1];
  k->res_start[0] = 0;
  for (size_t c = 0; c < p->n_con; ++c) k->con_start[k->con_stage[c] + 1]++;
  for (int t = 0; t < S; ++t) k->con_start[t + 1] += k->con_start[t];
  for (size_t c = 0; c < p->n_con; ++c) k->con_order[k->con_start[k->con_stage[c]]++] = (int)c;
  for (int t = S; t > 0; --t) k->con_start[t] = k->con_start[t - 1];
  k->con_start[0] = 0;
}

/* Step 5. Which x blocks meet local blocks (the compressed H_lx: the local
 * variables touch only some coordinates of x_t, the sensors' positions and
 * orientations, not their velocities) and which stages' local blocks meet
 * the border (H_lb). */
static int compress_lx(ric_t *k) {
  const mocap_problem *p = k->p;
  char *meets_l = mocap__calloc(p->n_blocks ? p->n_blocks : 1, 1);
  if (!meets_l) return MOCAP_E_NOMEM;
  for (size_t r = 0; r < p->n_res; ++r) {
    const mocap__term *t = &p->res[r];
    const int *bl = mocap__term_blocks(p, t);
    int has_l = 0, has_b = 0, lstage = -1;
    for (int i = 0; i < t->n_blocks; ++i) {
      if (k->slot[bl[i]].kind == RIC_L) has_l = 1, lstage = k->slot[bl[i]].stage;
      if (k->slot[bl[i]].kind == RIC_B) has_b = 1;
    }
    if (has_l && has_b) k->stage[lstage].has_lb = 1;
    for (int i = 0; i < t->n_blocks; ++i)
      if (k->slot[bl[i]].kind == RIC_X && has_l) meets_l[bl[i]] = 1;
  }
  for (size_t i = 0; i < p->n_blocks; ++i) {
    ric_slot *s = &k->slot[i];
    if (s->kind == RIC_X && meets_l[i]) {
      s->lxoff = k->stage[s->stage].nlx;
      k->stage[s->stage].nlx += s->size;
    }
  }
  mocap__free(meets_l);
  return MOCAP_OK;
}

/* The largest stage's sizes and the sums over the stages. */
typedef struct {
  size_t n_lx, max_nx, max_nc, max_nl, max_nlx, nxsum;
} ric_dims;

/* Step 7. The stages' sizes (a stage with constraints needs local blocks)
 * and the x coordinate of each compressed H_lx column. */
static int stage_dims(ric_t *k, ric_dims *d) {
  const int S = k->n_stages;
  memset(d, 0, sizeof *d);
  for (int t = 0; t < S; ++t) {
    ric_stage *s = &k->stage[t];
    if (s->nc > 0 && s->nl == 0) return MOCAP_E_UNSUPPORTED;
    s->nxn = t + 1 < S ? k->stage[t + 1].nx : 0;
    s->nxp = t > 0 ? k->stage[t - 1].nx : 0;
    d->n_lx += (size_t)s->nlx;
    if ((size_t)s->nx > d->max_nx) d->max_nx = (size_t)s->nx;
    if ((size_t)s->nc > d->max_nc) d->max_nc = (size_t)s->nc;
    if ((size_t)s->nl > d->max_nl) d->max_nl = (size_t)s->nl;
    if ((size_t)s->nlx > d->max_nlx) d->max_nlx = (size_t)s->nlx;
    d->nxsum += (size_t)s->nx;
  }
  k->lxmap_pool = mocap__malloc((d->n_lx + 1) * sizeof *k->lxmap_pool);
  if (!k->lxmap_pool) return MOCAP_E_NOMEM;
  int *ip = k->lxmap_pool;
  for (int t = 0; t < S; ++t) {
    k->stage[t].lxmap = ip;
    ip += k->stage[t].nlx;
  }
  for (size_t i = 0; i < k->p->n_blocks; ++i) {
    const ric_slot *s = &k->slot[i];
    if (s->kind == RIC_X && s->lxoff >= 0)
      for (int a = 0; a < s->size; ++a) k->stage[s->stage].lxmap[s->lxoff + a] = s->off + a;
  }
  return MOCAP_OK;
}

/* The n-entry pattern arrays a (and b, may be NULL) of a stage: the previous
 * stage's (pa, pb) when equal, else copies in the pool at *ip. */
static void share_pattern(int **dst_a, int **dst_b, const int *a, const int *b, const int *pa, const int *pb, int n,
                          int same_dims, int **ip) {
  const size_t z = (size_t)n * sizeof *a;
  if (same_dims && pa && !memcmp(pa, a, z) && (!b || !memcmp(pb, b, z))) {
    *dst_a = (int *)pa;
    if (dst_b) *dst_b = (int *)pb;
    return;
  }
  *dst_a = *ip, *ip += n;
  memcpy(*dst_a, a, z);
  if (!dst_b) return;
  *dst_b = *ip, *ip += n;
  memcpy(*dst_b, b, z);
}

/* The rows of stage t's blocks of kind ki that each column of the coupled
 * blocks of stage tj meets through the residuals of stage t: for every pair
 * of such blocks si, sj in a term, lo[c] = min(lo[c], si->off) and (hi not
 * NULL) hi[c] = max(hi[c], si->off + si->size) over sj's columns c (its
 * compressed H_lx columns when lx, else its x coordinates). */
static void pair_rows(const ric_t *k, int t, int ki, int tj, int lx, int *lo, int *hi) {
  const mocap_problem *p = k->p;
  for (int n = k->res_start[t]; n < k->res_start[t + 1]; ++n) {
    const mocap__term *tm = &p->res[k->res_order[n]];
    const int *bl = mocap__term_blocks(p, tm);
    for (int i = 0; i < tm->n_blocks; ++i) {
      const ric_slot *si = &k->slot[bl[i]];
      if (si->kind != ki || si->stage != t) continue;
      for (int j = 0; j < tm->n_blocks; ++j) {
        const ric_slot *sj = &k->slot[bl[j]];
        if (sj->kind != RIC_X || sj->stage != tj || (lx && sj->lxoff < 0)) continue;
        const int c0 = lx ? sj->lxoff : sj->off;
        for (int c = c0; c < c0 + sj->size; ++c) {
          if (si->off < lo[c]) lo[c] = si->off;
          if (hi && si->off + si->size > hi[c]) hi[c] = si->off + si->size;
        }
      }
    }
  }
}

/* The pattern of each H_lx: for each compressed column the first row of l_t
 * it can meet, made non-decreasing (W = L^-1 H_lx is then zero above it).
 * Stages with the same pattern share it. */
static int w_patterns(ric_t *k, const ric_dims *d) {
  k->wpat_pool = mocap__malloc((d->n_lx + 2 * d->max_nlx + 1) * sizeof *k->wpat_pool);
  if (!k->wpat_pool) return MOCAP_E_NOMEM;
  int *lo = k->wpat_pool + d->n_lx, *ip = k->wpat_pool;
  for (int t = 0; t < k->n_stages; ++t) {
    ric_stage *s = &k->stage[t];
    const int nn = s->nlx;
    for (int j = 0; j < nn; ++j) lo[j] = s->nl;
    pair_rows(k, t, RIC_L, t, 1, lo, NULL);
    for (int j = nn - 2; j >= 0; --j)
      if (lo[j + 1] < lo[j]) lo[j] = lo[j + 1];
    const ric_stage *pv = t > 0 ? &k->stage[t - 1] : NULL;
    share_pattern(&s->wlo, NULL, lo, NULL, pv ? pv->wlo : NULL, NULL, nn, pv && pv->nlx == nn && pv->nl == s->nl, &ip);
  }
  return MOCAP_OK;
}

/* The pattern of each C_{t-1}^T (what a recursion backwards in time
 * couples stage t to, partition.c), from C_{t-1}'s: for each column (x_{t-1}
 * coordinate r) the rows [blo, bhi) of x_t whose columns of C_{t-1} meet
 * row r, blo made non-decreasing. Stages whose C_{t-1} shares its pattern
 * with C_{t-2}'s share it too. The store's ccnt becomes the larger count. */
static int b_patterns(ric_t *k) {
  size_t nbl = 0;
  int maxn = 0;
  for (int t = 1; t < k->n_stages; ++t) {
    nbl += 2 * (size_t)k->stage[t].nxp;
    if (k->stage[t].nxp > maxn) maxn = k->stage[t].nxp;
  }
  k->bpat_pool = mocap__malloc((nbl + 2 * (size_t)maxn + 1) * sizeof *k->bpat_pool);
  if (!k->bpat_pool) return MOCAP_E_NOMEM;
  int *lo = k->bpat_pool + nbl, *hi = lo + maxn, *ip = k->bpat_pool;
  for (int t = 1; t < k->n_stages; ++t) {
    ric_stage *s = &k->stage[t];
    const ric_stage *c = &k->stage[t - 1], *cp = t > 1 ? &k->stage[t - 2] : NULL;
    const int nr = s->nxp;
    if (cp && cp->clo == c->clo && cp->chi == c->chi && k->stage[t - 1].nxp == nr && k->stage[t - 1].nx == s->nx) {
      s->blo = k->stage[t - 1].blo, s->bhi = k->stage[t - 1].bhi;
    } else {
      for (int r = 0; r < nr; ++r) lo[r] = s->nx, hi[r] = 0;
      for (int col = 0; col < s->nx; ++col)
        for (int r = c->clo[col]; r < c->chi[col]; ++r) {
          if (col < lo[r]) lo[r] = col;
          if (col + 1 > hi[r]) hi[r] = col + 1;
        }
      for (int r = nr - 1; r >= 0; --r) {
        if (r + 1 < nr && lo[r + 1] < lo[r]) lo[r] = lo[r + 1];
        if (hi[r] < lo[r]) hi[r] = lo[r];
      }
      s->blo = ip, ip += nr;
      s->bhi = ip, ip += nr;
      memcpy(s->blo, lo, (size_t)nr * sizeof *lo);
      memcpy(s->bhi, hi, (size_t)nr * sizeof *hi);
    }
    size_t cnt = 0;
    for (int r = 0; r < nr; ++r) cnt += (size_t)(s->bhi[r] - s->blo[r]);
    if (cnt > s->ccnt) s->ccnt = cnt;
  }
  return MOCAP_OK;
}

/* The pattern of each C_t: for each column (x_{t+1} coordinate) the rows
 * [clo, chi) of x_t it can meet (block pairs of the terms that span t and
 * t+1), clo made non-decreasing (the smallest first row of this and all
 * later columns), so that row panels of L_t^-1 C_t meet a prefix of the
 * columns. Stages with the same pattern share the arrays. */
static int c_patterns(ric_t *k) {
  size_t ncl = 0;
  int maxn = 0;
  for (int t = 0; t < k->n_stages; ++t) {
    ncl += 2 * (size_t)k->stage[t].nxn;
    if (k->stage[t].nxn > maxn) maxn = k->stage[t].nxn;
  }
  /* Untouched pages of the pool are never resident. */
  k->cpat_pool = mocap__malloc((ncl + 2 * (size_t)maxn + 1) * sizeof *k->cpat_pool);
  if (!k->cpat_pool) return MOCAP_E_NOMEM;
  int *lo = k->cpat_pool + ncl, *hi = lo + maxn, *ip = k->cpat_pool;
  for (int t = 0; t < k->n_stages; ++t) {
    ric_stage *s = &k->stage[t];
    const int nn = s->nxn;
    for (int j = 0; j < nn; ++j) lo[j] = s->nx, hi[j] = 0;
    pair_rows(k, t, RIC_X, t + 1, 0, lo, hi);
    for (int j = nn - 1; j >= 0; --j) {
      if (j + 1 < nn && lo[j + 1] < lo[j]) lo[j] = lo[j + 1];
      if (hi[j] < lo[j]) hi[j] = lo[j];
    }
    s->ccnt = 0;
    for (int j = 0; j < nn; ++j) s->ccnt += (size_t)(hi[j] - lo[j]);
    const ric_stage *pv = t > 0 ? &k->stage[t - 1] : NULL;
    share_pattern(&s->clo, &s->chi, lo, hi, pv ? pv->clo : NULL, pv ? pv->chi : NULL, nn,
                  pv && pv->nxn == nn && pv->nx == s->nx, &ip);
  }
  return b_patterns(k);
}

/* The store slot: the largest stage's, and for a KKT-tree stage room for
 * the range-space tree's layout too (it may switch, recursion.c). */
static size_t store_slot_len(ric_t *k) {
  const size_t nb = (size_t)k->nb;
  size_t len = 0;
  for (int t = 0; t < k->n_stages; ++t) {
    ric_stage *s = &k->stage[t];
    size_t z = 0;
    if (s->variant == RIC_TREE_KKT) {
      s->variant = RIC_TREE_RS;
      mocap__ric_local(RIC_TREE_RS)->store_sizes(s);
      z = mocap__ric_store_size(s, nb);
      s->variant = RIC_TREE_KKT;
    }
    mocap__ric_local(s->variant)->store_sizes(s);
    if (mocap__ric_store_size(s, nb) > z) z = mocap__ric_store_size(s, nb);
    if (z > len) len = z;
  }
  return len;
}

/* Step 8. The sizes of the stage buffers (each sized for the largest
 * stage), the store slot and the scratch; the per-stage solution vectors
 * and the border, allocated here; a part's own buffers are allocated by
 * mocap__ric_part_buffers (the back end itself with one part). */
static int buffers(ric_t *k, const ric_dims *d) {
  const int S = k->n_stages;
  const size_t nb = (size_t)k->nb, max_nx = d->max_nx, max_nc = d->max_nc, max_nl = d->max_nl, max_nlx = d->max_nlx;
  size_t mbuf = 0, rbuf = 0, nlsum = 0, ncsum = 0;
  for (int t = 0; t < S; ++t) {
    ric_stage *s = &k->stage[t];
    size_t nx = (size_t)s->nx, nl = (size_t)s->nl, nc = (size_t)s->nc, nlx = (size_t)s->nlx;
    size_t ncp = (size_t)(s->nxn > s->nxp ? s->nxn : s->nxp);
    size_t m = nx * nx + nx * ncp + nl * nl + nl * nlx + (s->has_lb ? nl * nb : 0) + nx * nb + nc * nl + nl * nc + nc * nc;
    if (m > mbuf) mbuf = m;
    if (nx + nl + nc > rbuf) rbuf = nx + nl + nc;
    s->goff = nlsum, s->coff = ncsum;
    nlsum += nl, ncsum += nc;
  }
  k->n_work = 3;
  k->work_mat = mbuf, k->work_rhs = rbuf, k->store_len = store_slot_len(k);
  k->ck_len = max_nx * (max_nx + nb) + max_nx;
  size_t tsz = max_nlx * max_nlx;
  if (max_nc * (max_nlx + nb) > tsz) tsz = max_nc * (max_nlx + nb);
  if (max_nlx * nb > tsz) tsz = max_nlx * nb;
  if (nb * nb > tsz) tsz = nb * nb;
  k->len_lx = tsz;
  k->len_c = max_nc * (max_nlx + nb);
  k->len_schur = (max_nx + nb) * (max_nx + nb);
  k->len_vec = max_nl + max_nx + 2 * max_nc + nb + 1;
  if (max_nl + max_nlx > k->len_vec) k->len_vec = max_nl + max_nlx;
  k->len_scratch = mocap__layout_term_scratch(k->p) + MOCAP_PROBLEM_MAX_RESIDUALS;
  k->xoff = mocap__malloc((size_t)(S + 1) * sizeof *k->xoff);
  k->xsol = mocap__alloc_large((d->nxsum + 1) * sizeof *k->xsol);
  k->lsol = mocap__alloc_large((nlsum + 1) * sizeof *k->lsol);
  k->glo = mocap__alloc_large((nlsum + 1) * sizeof *k->glo);
  k->gxo = mocap__alloc_large((d->nxsum + 1) * sizeof *k->gxo);
  k->cval = mocap__malloc((k->L->n_con + 1) * sizeof *k->cval);
  k->nusol = mocap__alloc_large((ncsum + 1) * sizeof *k->nusol);
  k->Hbb = mocap__malloc((nb * nb + 1) * sizeof *k->Hbb);
  k->gb = mocap__malloc((nb + 1) * sizeof *k->gb);
  k->gbf = mocap__malloc((nb + 1) * sizeof *k->gbf);
  k->db = mocap__malloc((nb + 1) * sizeof *k->db);
  k->nucur = mocap__malloc((k->L->n_con + 1) * sizeof *k->nucur);
  if (!k->xoff || !k->xsol || !k->lsol || !k->glo || !k->gxo || !k->cval || !k->nusol || !k->Hbb || !k->gb ||
      !k->gbf || !k->db || !k->nucur)
    return MOCAP_E_NOMEM;
  size_t xo = 0;
  for (int t = 0; t < S; ++t) {
    k->xoff[t] = xo;
    xo += (size_t)k->stage[t].nx;
  }
  k->xoff[S] = xo;
  k->bytes = (2 * d->nxsum + 2 * nlsum + ncsum + k->L->n_con + nb * nb + 3 * nb) * sizeof(double) +
             (d->n_lx + 2 * d->nxsum + k->node_len) * sizeof(int);
  return MOCAP_OK;
}

size_t mocap__ric_part_buffers(ric_t *k, size_t budget) {
  const int n = k->pt1 - k->pt0;
  const size_t per = k->store_len * sizeof(double);
  k->chunk = n, k->chunked = 0;
  if ((size_t)n * per > budget) {
    size_t K = budget / (per ? per : 1);
    if (K < 1) K = 1;
    if (K < (size_t)n) k->chunk = (int)K, k->chunked = 1;
  }
  const size_t nck = k->chunked ? (size_t)((n - 1) / k->chunk) : 0;
  k->store = mocap__alloc_large(((size_t)k->chunk * k->store_len + 1) * sizeof *k->store);
  k->mlen = k->work_mat * (size_t)k->n_work;
  k->rlen = k->work_rhs * (size_t)k->n_work;
  k->work_mpool = mocap__alloc_large((k->mlen + 1) * sizeof *k->work_mpool);
  k->work_rpool = mocap__alloc_large((k->rlen + 1) * sizeof *k->work_rpool);
  k->ckpt = mocap__alloc_large((nck * k->ck_len + 1) * sizeof *k->ckpt);
  k->tmp_lx = mocap__malloc((k->len_lx + 1) * sizeof *k->tmp_lx);
  k->tmp_c = mocap__malloc((k->len_c + 1) * sizeof *k->tmp_c);
  k->tmp_schur = mocap__malloc((k->len_schur + 1) * sizeof *k->tmp_schur);
  k->tmp_vec = mocap__malloc(k->len_vec * sizeof *k->tmp_vec);
  k->scratch = mocap__malloc(k->len_scratch * sizeof *k->scratch);
  if (!k->store || !k->work_mpool || !k->work_rpool || !k->ckpt || !k->tmp_lx || !k->tmp_c || !k->tmp_schur ||
      !k->tmp_vec || !k->scratch)
    return 0;
  return (k->mlen + k->rlen + (size_t)k->chunk * k->store_len + nck * k->ck_len + k->len_lx + k->len_c +
          k->len_schur + k->len_vec + k->len_scratch) *
         sizeof(double);
}

/* The stages' and terms' arrays (step 0). */
static int stage_arrays(ric_t *k) {
  const mocap_problem *p = k->p;
  const size_t nblk = p->n_blocks ? p->n_blocks : 1, ncon = p->n_con ? p->n_con : 1, S = (size_t)k->n_stages;
  k->stage = mocap__calloc(S, sizeof *k->stage);
  k->slot = mocap__calloc(nblk, sizeof *k->slot);
  k->con_stage = mocap__malloc(ncon * sizeof *k->con_stage);
  k->con_row = mocap__malloc(ncon * sizeof *k->con_row);
  k->res_order = mocap__malloc((p->n_res ? p->n_res : 1) * sizeof *k->res_order);
  k->res_start = mocap__calloc(S + 2, sizeof *k->res_start);
  k->con_order = mocap__malloc(ncon * sizeof *k->con_order);
  k->con_start = mocap__calloc(S + 1, sizeof *k->con_start);
  return k->stage && k->slot && k->con_stage && k->con_row && k->res_order && k->res_start && k->con_order &&
                 k->con_start
             ? MOCAP_OK
             : MOCAP_E_NOMEM;
}

int mocap__riccati_backend_create(const mocap_problem *p, const mocap__layout *L, const mocap__backend_config *cfg,
                                  mocap__curv_gate *gate, void **impl, const mocap__backend_ops **ops) {
  *impl = NULL;
  *ops = &mocap__ric_ops;
  int S = 0;
  for (size_t i = 0; i < p->n_blocks; ++i)
    if (!p->blocks[i].constant && p->blocks[i].stage + 1 > S) S = p->blocks[i].stage + 1;
  if (S == 0) return MOCAP_E_UNSUPPORTED;
  ric_t *k = mocap__calloc(1, sizeof *k);
  if (!k) return MOCAP_E_NOMEM;
  k->p = p;
  k->L = L;
  k->cfg = *cfg;
  k->gate = gate;
  k->n_stages = S;
  ric_dims d;
  int st = stage_arrays(k);
  if (!st) st = classify_blocks(k);                         /* 1 */
  if (!st) st = constraint_stages(k);                       /* 2 */
  if (!st) st = stage_offsets(k);                           /* 3 */
  if (!st) order_terms(k);                                  /* 4 */
  if (!st) st = compress_lx(k);                             /* 5 */
  if (!st && cfg->local != MOCAP__RICCATI_LOCAL_DENSE)      /* 6: the local blocks' tree (tree.c) */
    st = mocap__ric_tree_analyse(k, cfg->local);
  if (!st) st = stage_dims(k, &d);                          /* 7 */
  if (!st) st = w_patterns(k, &d);
  if (!st) st = c_patterns(k);
  if (!st) st = buffers(k, &d);                             /* 8 */
  if (!st) st = mocap__ric_partition_create(k, cfg->threads, cfg->factor_budget);
  if (st) {
    mocap__ric_destroy(k);
    return st;
  }
  *impl = k;
  return MOCAP_OK;
}
