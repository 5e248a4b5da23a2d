/* riccati.c: the structured KKT back end. Per stage t the variables split
 * into the coupled state x_t (blocks in terms that span stages t and t+1), the
 * local variables l_t (all other staged blocks) with their constraints, and
 * the global border b. Each stage's local KKT block is eliminated by a
 * range-space Schur complement (Cholesky of H_ll + rho A^T A, the
 * augmented-Lagrangian form that has the same solution and stays well
 * conditioned for local variables held only by the constraints, then of
 * A (H_ll + rho A^T A)^-1 A^T), the
 * reduced block-tridiagonal system in x with border b is factorised by the
 * block Cholesky (Riccati) recursion, and the local variables and multipliers
 * are recovered stage by stage.
 *
 * Structure used beyond the stages (found at create, from which blocks share
 * terms): the local variables touch only some coordinates of x_t (the
 * sensors' positions and orientations, not their velocities), so H_lx is
 * stored compressed to those columns; local blocks that share no term with
 * the border skip the border updates. The coupled blocks are grouped (each
 * sensor's p, v, q together), so the coupling C_t of x_t to x_{t+1} is block
 * diagonal and the first nonzero row of its columns ascends. The border
 * block F_t and C_t are stored side by side, [F_t | C_t]; the triangular
 * solve [E_t | U_t] = L_t^-1 [F_t | C_t] runs once per group of columns with
 * the same first nonzero row r, on the trailing L_t[r:, r:] (the rows above
 * stay zero), and the Schur updates of D_{t+1}, F_{t+1} and the border,
 * [E U]^T [E U], are one symmetric rank-k update per row panel, each on the
 * prefix of the columns that are nonzero there (docs/solver.md).
 *
 * The local block itself has the sparsity of the kinematic tree: found at
 * create from the block pattern (tree_stage), a stage whose pattern is a
 * forest gets its local blocks laid out in postorder and is eliminated node
 * by node (no fill; L^-1 of a column fills only its node's ancestors), with
 * L_ll, W and V stored node by node; other stages keep the dense elimination
 * (docs/local_elimination.md).
 *
 * Factorisation and solve are separate passes: the solver factorises at a
 * trial point of its line search, reads the primal-dual residual from that
 * assembly, and, when the point is accepted, solves with the factorisation
 * already made. The forward substitution runs inside the factorisation sweep
 * (the right-hand sides are assembled with the matrices), so the step pass is
 * the border solve and the backward sweep. All dense blocks are column-major
 * and allocated once.
 *
 * Memory: the assembly and factorisation work in three full stage buffers
 * (stages t-1, t, t+1, in cache); what the backward sweep needs of each stage
 * goes to a compact store: the Cholesky factors packed, C_t by its column
 * ranges (U_t x = L_t^-1 C_t x is recomputed, two triangular solves), E_t, W,
 * V and the forward-substituted right-hand sides (for the lower body 65 kB
 * per stage instead of 124 kB; the full body 456 kB instead of 870 kB). When the store of all
 * S stages exceeds the memory budget, it holds chunks of K stages (stage t
 * in slot t mod K): the factorisation sweep keeps, at the start of each
 * chunk, only what the recursion carries into it ([E|U] and y of the stage
 * before), and the step pass, going backwards chunk by chunk, re-assembles
 * and re-factorises every chunk but the last from its checkpoint (the same
 * operations on the same inputs, so the same factors) before its backward
 * substitution. That costs up to one more assembly and factorisation per
 * step and bounds the memory by the budget, the per-stage solution vectors
 * and S / K checkpoints. */
#define _POSIX_C_SOURCE 200809L
#include "solvers/gn/riccati.h"

#include <limits.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "core/util.h"
#include "solvers/gn/dense.h"

/* rho = MOCAP__RICCATI_AL_SCALE * max diag(H_ll) / max diag(A^T A) per stage
 * (factor_stage); 0 turns the augmented-Lagrangian regularisation off. */
#ifndef MOCAP__RICCATI_AL_SCALE
#define MOCAP__RICCATI_AL_SCALE 1.0
#endif

enum { K_CONST = 0, K_X = 1, K_L = 2, K_B = 3 };

/* factor_stage's internal outcome: the KKT tree elimination of stage
 * k->rank_stage met a node whose own constraint rows are rank-deficient in
 * its coordinates; mocap__kkt_riccati_factor switches the stage to the
 * range-space tree elimination and starts over. Never returned. */
#define RICCATI_RANK 1000

typedef struct {
  int kind, stage, off, size; /* size = tangent size */
  int lxoff;                  /* X blocks: offset in the stage's compressed H_lx columns, -1 if none */
} slot_t;

typedef struct {
  int nx, nl, nc, nxn, nlx, has_lb;
  size_t goff, coff;          /* offsets of the stage's g_l (glo, lsol) and multipliers (nusol) */
  int *lxmap;                 /* nlx: compressed column -> x coordinate */
  /* C_t's column c (x_{t+1} coordinate c) is nonzero only in rows
   * [clo[c], chi[c]) of x_t; clo is non-decreasing (create). */
  int *clo, *chi;
  int *wlo;                   /* nlx: first row of l_t each compressed H_lx column can meet, non-decreasing */
  size_t ccnt;                /* entries of C_t in those ranges */
  double rho;                 /* augmented-Lagrangian weight of the last factorisation (factor_stage) */
  /* The tree elimination (tree_stage): nn nodes; tn holds off[nn+1] (first
   * local coordinate of each node, in postorder), par[nn] (parent or -1),
   * the ranges [wlo, whi) of compressed H_lx columns and [vlo, vhi) of
   * constraint rows nonzero at each node after L^-1, and [olo, ohi) the
   * constraint rows whose lowest node it is. */
  int tree, nn;
  size_t tno;
  const int *tn;
  size_t sLl, sW, sV, sM;     /* doubles of L_ll, W, V and L_M in the store (compact for a tree stage) */
  /* working buffer; Hxb (nx x nb) and C (nx x nxn) are adjacent: [F | C] */
  double *Hxx, *C, *Hxb, *Hll, *Hlx, *Hlb, *A, *V, *M;
  /* right-hand-side pool */
  double *gx, *gl, *c;
} stage_t;

struct mocap__kkt_riccati {
  const mocap_problem *p;
  const mocap__layout *L;
  int S, nb;
  stage_t *st;
  slot_t *slot;
  int *res_order, *res_start; /* residuals grouped by first stage; group S = no stage (global) */
  int *con_order, *con_start; /* constraints grouped by stage */
  int *con_stage, *con_row;
  int *ibuf;                  /* lxmap */
  double *Hbb, *gb, *db;
  double *mpool, *rpool;      /* matrix and right-hand-side pools */
  size_t mlen, rlen;
  double *scratch, *tmp, *T1, *T2, *T3; /* T3: (nx+nb)^2 for [E U]^T [E U] */
  double *xsol, *lsol, *nusol; /* per stage: x, local and multiplier solutions */
  double *glo;                 /* per stage: the assembled -g_l (for pd_norm) */
  double *gbf;                 /* border right-hand side: the forward sweep's updates */
  size_t *xoff;
  /* working stage buffers: R (3) of them, mbuf + rbuf doubles each; the
   * compact store of what the backward sweep needs: K slots of sbuf doubles
   * (K = S, or chunks of K stages with checkpoints ck of ckbuf doubles) */
  int R, K, chunked, recompute;
  size_t mbuf, rbuf, sbuf, ckbuf;
  double *ck, *store;
  int *cbuf, *wbuf;            /* the C_t and H_lx patterns */
  int *tnbuf, ntree;           /* the stages' node arrays; stages eliminated along their tree */
  int rank_stage, nrank;       /* the stage whose KKT tree elimination met a rank-deficient A_jj; restarts */
  size_t tnlen;
  double reg, pd_sq;           /* damping of the last factorisation; |g_x|^2 + |c|^2 + |g_b|^2 there */
  int stage_damped;            /* stages of the last factorisation that needed a damping of their own */
  size_t curv_terms;           /* constraint terms whose curvature the last factorisation added */
  double stage_damping_max;    /* ... and the largest one */
  double *nucur;               /* n_con: the multipliers of the constraint curvature (set_multipliers) */
  /* per constraint term: its curvature state (problem_internal.h), and
   * whether its curvature was in the last factorisation (what a chunk's
   * re-factorisation repeats) */
  mocap__curvature_state *cstate;
  unsigned char *cused;
  int curv;                    /* add the constraint curvature to H_ll */
  size_t bytes;
  int factored;
  double t_asm, t_lin;
};

static double now_s(void) {
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

size_t mocap__kkt_riccati_bytes(const mocap__kkt_riccati *k) { return k ? k->bytes : 0; }
int mocap__kkt_riccati_chunk(const mocap__kkt_riccati *k) { return k ? k->K : 0; }
int mocap__kkt_riccati_tree_stages(const mocap__kkt_riccati *k, int *kkt) {
  if (kkt) {
    *kkt = 0;
    for (int t = 0; k && t < k->S; ++t) *kkt += k->st[t].tree == 2;
  }
  return k ? k->ntree : 0;
}
void mocap__kkt_riccati_times(const mocap__kkt_riccati *k, double *a, double *l) {
  if (a) *a = k ? k->t_asm : 0.0;
  if (l) *l = k ? k->t_lin : 0.0;
}

void mocap__kkt_riccati_destroy(mocap__kkt_riccati **kp) {
  if (!kp || !*kp) return;
  mocap__kkt_riccati *k = *kp;
  free(k->st);
  free(k->slot);
  free(k->con_order);
  free(k->con_start);
  free(k->nucur);
  free(k->cstate);
  free(k->cused);
  free(k->res_order);
  free(k->res_start);
  free(k->con_stage);
  free(k->con_row);
  free(k->ibuf);
  free(k->Hbb);
  free(k->gb);
  free(k->db);
  free(k->mpool);
  free(k->rpool);
  free(k->scratch);
  free(k->tmp);
  free(k->T1);
  free(k->T2);
  free(k->T3);
  free(k->xsol);
  free(k->lsol);
  free(k->nusol);
  free(k->glo);
  free(k->gbf);
  free(k->ck);
  free(k->store);
  free(k->cbuf);
  free(k->wbuf);
  free(k->tnbuf);
  free(k->xoff);
  free(k);
  *kp = NULL;
}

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

/* Stage t's slot of the compact store: the factors packed (lower triangles
 * by columns), C_t by its column ranges, the rest dense; for a tree stage
 * L_ll, W and V node by node (store_stage). */
typedef struct {
  double *Lx, *Cc, *E, *y, *Ll, *W, *Wb, *V, *M, *yl, *c;
} store_t;

static store_t store_of(const mocap__kkt_riccati *k, int t) {
  const stage_t *s = &k->st[t];
  const size_t nb = (size_t)k->nb, nx = (size_t)s->nx, nl = (size_t)s->nl;
  double *q = k->store + (size_t)(t % k->K) * k->sbuf;
  store_t o;
  o.Lx = q, q += nx * (nx + 1) / 2;
  o.Cc = q, q += s->ccnt;
  o.E = q, q += nx * nb;
  o.y = q, q += nx;
  o.Ll = q, q += s->sLl;
  o.W = q, q += s->sW;
  o.Wb = q, q += s->has_lb ? nl * nb : 0;
  o.V = q, q += s->sV;
  o.M = q, q += s->sM;
  o.yl = q, q += nl;
  o.c = q;
  return o;
}

static size_t store_size(const stage_t *s, size_t nb) {
  const size_t nx = (size_t)s->nx, nl = (size_t)s->nl, nc = (size_t)s->nc;
  return nx * (nx + 1) / 2 + s->ccnt + nx * nb + nx + s->sLl + s->sW + (s->has_lb ? nl * nb : 0) + s->sV +
         s->sM + nl + nc;
}

/* The store's sizes of L_ll, W, V and L_M for stage s (store_of). */
static void set_store_sizes(stage_t *s) {
  const size_t nl = (size_t)s->nl;
  s->sLl = nl * (nl + 1) / 2, s->sW = nl * (size_t)s->nlx, s->sV = nl * (size_t)s->nc;
  s->sM = (size_t)s->nc * (size_t)(s->nc + 1) / 2;
  if (!s->tree) return;
  const int *off = s->tn, *par = off + s->nn + 1, *wlo = par + s->nn, *whi = wlo + s->nn, *vlo = whi + s->nn,
            *vhi = vlo + s->nn, *olo = vhi + s->nn, *ohi = olo + s->nn;
  s->sLl = s->sW = s->sV = 0;
  if (s->tree == 2) s->sM = 0;
  for (int a = 0; a < s->nn; ++a) {
    size_t nj = (size_t)(off[a + 1] - off[a]), np = par[a] >= 0 ? (size_t)(off[par[a] + 1] - off[par[a]]) : 0;
    size_t rj = (size_t)(ohi[a] - olo[a]), wr = (size_t)(whi[a] - wlo[a]);
    if (s->tree == 2) {
      s->sLl += nj * (nj + 1) / 2 + rj * nj + rj * (rj + 1) / 2 + np * (nj + rj);
      s->sW += (nj + rj) * wr;
    } else {
      s->sLl += nj * (nj + 1) / 2 + np * nj;
      s->sW += nj * wr;
      s->sV += nj * (size_t)(vhi[a] - vlo[a]);
    }
  }
}

/* Lower triangle of the n x n column-major a, packed by columns. */
static void pack_lower(int n, const double *a, double *ap) {
  for (int j = 0; j < n; ++j) {
    memcpy(ap, a + (size_t)j * (size_t)n + j, (size_t)(n - j) * sizeof *ap);
    ap += n - j;
  }
}

/* x <- L^{-1} x or L^{-T} x, L packed lower. */
void dtpsv_(const char *uplo, const char *trans, const char *diag, const int *n, const double *ap, double *x,
            const int *incx);
static void tpsv(int n, const double *Lp, double *x, int transpose) {
  const int inc = 1;
  if (n > 0) dtpsv_("L", transpose ? "T" : "N", "N", &n, Lp, x, &inc);
}

/* Points stage t's blocks into its working buffer (t mod R), in the order that
 * zero_stage relies on: Hxx, Hxb, C, Hll, Hlx, Hlb, A, V, M; gx, gl, c. */
static void bind_stage(mocap__kkt_riccati *k, int t) {
  stage_t *s = &k->st[t];
  const size_t b = (size_t)(t % k->R), nb = (size_t)k->nb;
  const size_t nx = (size_t)s->nx, nl = (size_t)s->nl, nc = (size_t)s->nc, nlx = (size_t)s->nlx;
  double *q = k->mpool + b * k->mbuf, *g = k->rpool + b * k->rbuf;
  s->Hxx = q, q += nx * nx;
  s->Hxb = q, q += nx * nb; /* [F_t | C_t] side by side */
  s->C = q, q += nx * (size_t)s->nxn;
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

/* ---- The local blocks' tree (create; docs/local_elimination.md) ----
 *
 * Per stage, the pattern of H_ll + rho A^T A is read off the terms: two
 * local blocks are adjacent when a residual or a constraint holds both (a
 * constraint through A^T A, and through the constraint curvature that other
 * changes may add to H_ll: the same blocks). Blocks with the same closed
 * neighbourhood are merged into one node (a segment's position and
 * orientation); when the node graph is a forest, a postorder of it (children
 * before parents, the root of each tree chosen to make the subtrees that
 * carry many columns small) is an elimination order without fill: the
 * Cholesky factor has blocks only on the diagonal and at (parent, child),
 * and L^-1 applied to a column that meets node j fills only j's ancestors.
 * The stage's local blocks are then laid out in that order, its constraint
 * rows by the lowest node they meet and the compressed H_lx columns by the
 * lowest node they meet, so the columns nonzero at a node are one range;
 * factor_stage works node by node on those ranges. A stage whose pattern is
 * not a forest keeps the problem's order and the dense elimination. */

typedef struct {
  int max_nbl, *lb_start, *lb_list, *xb_start, *xb_list;
  int *rank, *key;            /* per block: rank in its stage's local list (-1); x blocks: lowest node met */
  unsigned char *adj, *nadj;  /* max_nbl^2 */
  int *w, *sz, *nid, *nw, *comp, *stk, *par, *sub, *ord, *pos, *cur, *cnt, *tmp;
  /* the signature (block sizes, adjacency, weights) and result of the last full analysis */
  int c_nbl, c_ok, c_nn;
  unsigned char *c_adj;
  int *c_w, *c_sz, *c_node, *c_par, *c_order;
  int *tn;                    /* the node arrays of all stages (s->tno indexes), grown as needed */
  size_t tlen, tcap;
} tree_ws;

static void tree_ws_free(tree_ws *w) {
  free(w->lb_start), free(w->lb_list), free(w->xb_start), free(w->xb_list), free(w->rank), free(w->key);
  free(w->adj), free(w->nadj), free(w->w), free(w->sz), free(w->nid), free(w->nw), free(w->comp), free(w->stk);
  free(w->par), free(w->sub), free(w->ord), free(w->pos), free(w->cur), free(w->cnt), free(w->tmp);
  free(w->c_adj), free(w->c_w), free(w->c_sz), free(w->c_node), free(w->c_par), free(w->c_order);
  free(w->tn);
}

/* Buckets the local and coupled blocks by stage. */
static int tree_ws_init(tree_ws *w, const mocap__kkt_riccati *k) {
  const mocap_problem *p = k->p;
  const int S = k->S;
  const size_t nblk = p->n_blocks ? p->n_blocks : 1;
  memset(w, 0, sizeof *w);
  w->lb_start = calloc((size_t)S + 1, sizeof(int));
  w->xb_start = calloc((size_t)S + 1, sizeof(int));
  w->lb_list = malloc(nblk * sizeof(int));
  w->xb_list = malloc(nblk * sizeof(int));
  w->rank = malloc(nblk * sizeof(int));
  w->key = malloc(nblk * sizeof(int));
  if (!w->lb_start || !w->xb_start || !w->lb_list || !w->xb_list || !w->rank || !w->key) return 0;
  for (size_t i = 0; i < p->n_blocks; ++i) {
    const slot_t *s = &k->slot[i];
    w->rank[i] = -1;
    if (s->kind == K_L) w->lb_start[s->stage + 1]++;
    if (s->kind == K_X) w->xb_start[s->stage + 1]++;
  }
  for (int t = 0; t < S; ++t) {
    if (w->lb_start[t + 1] > w->max_nbl) w->max_nbl = w->lb_start[t + 1];
    w->lb_start[t + 1] += w->lb_start[t];
    w->xb_start[t + 1] += w->xb_start[t];
  }
  {
    int *fl = calloc((size_t)S, sizeof(int)), *fx = calloc((size_t)S, sizeof(int));
    if (!fl || !fx) {
      free(fl), free(fx);
      return 0;
    }
    for (size_t i = 0; i < p->n_blocks; ++i) {
      const slot_t *s = &k->slot[i];
      if (s->kind == K_L) w->lb_list[w->lb_start[s->stage] + fl[s->stage]++] = (int)i;
      if (s->kind == K_X) w->xb_list[w->xb_start[s->stage] + fx[s->stage]++] = (int)i;
    }
    free(fl), free(fx);
  }
  const size_t m = (size_t)w->max_nbl + 1, m2 = m * m;
  w->adj = malloc(m2), w->nadj = malloc(m2), w->c_adj = malloc(m2);
  int **iv[] = {&w->w, &w->sz, &w->nid, &w->nw, &w->comp, &w->stk, &w->par, &w->sub, &w->ord, &w->pos,
                &w->cur, &w->cnt, &w->tmp, &w->c_w, &w->c_sz, &w->c_node, &w->c_par, &w->c_order};
  for (size_t i = 0; i < sizeof iv / sizeof *iv; ++i)
    if (!(*iv[i] = malloc((m + 1) * sizeof(int)))) return 0;
  if (!w->adj || !w->nadj || !w->c_adj) return 0;
  w->c_nbl = -1;
  return 1;
}

/* Cost of rooting a tree at r: sum over nodes of (weight of the subtree)^2,
 * roughly the work of the per-node range updates. */
static double tree_root_cost(tree_ws *w, int nn, int r) {
  int qh = 0, qt = 0;
  w->stk[qt++] = r;
  w->par[r] = -1;
  while (qh < qt) {
    int a = w->stk[qh++];
    for (int b = 0; b < nn; ++b)
      if (w->nadj[(size_t)a * (size_t)nn + (size_t)b] && b != w->par[a]) w->par[b] = a, w->stk[qt++] = b;
  }
  double cost = 0.0;
  for (int i = 0; i < qt; ++i) w->sub[w->stk[i]] = w->nw[w->stk[i]];
  for (int i = qt - 1; i >= 0; --i) {
    int a = w->stk[i];
    cost += (double)w->sub[a] * (double)w->sub[a];
    if (w->par[a] >= 0) w->sub[w->par[a]] += w->sub[a];
  }
  return cost;
}

/* The full analysis of the pattern in w->adj (nbl blocks): nodes, the forest
 * test, the roots and the postorder; the result goes to the cache. */
static void tree_full(tree_ws *w, int nbl) {
  int nn = 0;
  for (int i = 0; i < nbl; ++i) w->nid[i] = -1;
  for (int i = 0; i < nbl; ++i) {
    if (w->nid[i] >= 0) continue;
    w->nid[i] = nn;
    for (int j = i + 1; j < nbl; ++j)
      if (w->nid[j] < 0 && !memcmp(w->adj + (size_t)i * (size_t)nbl, w->adj + (size_t)j * (size_t)nbl, (size_t)nbl))
        w->nid[j] = nn;
    ++nn;
  }
  memset(w->nadj, 0, (size_t)nn * (size_t)nn);
  int edges = 0;
  for (int a = 0; a < nn; ++a) w->nw[a] = 0;
  for (int i = 0; i < nbl; ++i) {
    w->nw[w->nid[i]] += w->w[i];
    for (int j = i + 1; j < nbl; ++j) {
      int a = w->nid[i], b = w->nid[j];
      if (!w->adj[(size_t)i * (size_t)nbl + (size_t)j] || a == b || w->nadj[(size_t)a * (size_t)nn + (size_t)b]) continue;
      w->nadj[(size_t)a * (size_t)nn + (size_t)b] = w->nadj[(size_t)b * (size_t)nn + (size_t)a] = 1;
      ++edges;
    }
  }
  int ncomp = 0;
  for (int a = 0; a < nn; ++a) w->comp[a] = -1;
  for (int a0 = 0; a0 < nn; ++a0) {
    if (w->comp[a0] >= 0) continue;
    int sp = 0;
    w->stk[sp++] = a0;
    w->comp[a0] = ncomp;
    while (sp) {
      int a = w->stk[--sp];
      for (int b = 0; b < nn; ++b)
        if (w->nadj[(size_t)a * (size_t)nn + (size_t)b] && w->comp[b] < 0) w->comp[b] = ncomp, w->stk[sp++] = b;
    }
    ++ncomp;
  }
  w->c_ok = nn > 1 && edges == nn - ncomp;
  w->c_nn = nn;
  if (!w->c_ok) return;
  /* The root of each tree: the cheapest (ties: the first node). */
  int np = 0;
  for (int c = 0; c < ncomp; ++c) {
    int root = -1;
    double best = 0.0;
    for (int r = 0; r < nn; ++r) {
      if (w->comp[r] != c) continue;
      double cost = tree_root_cost(w, nn, r);
      if (root < 0 || cost < best) root = r, best = cost;
    }
    /* Postorder from the root, children in ascending order. */
    w->par[root] = -1;
    w->cur[root] = 0;
    int sp = 0;
    w->stk[sp++] = root;
    while (sp) {
      int a = w->stk[sp - 1], b = w->cur[a];
      while (b < nn && !(w->nadj[(size_t)a * (size_t)nn + (size_t)b] && b != w->par[a])) ++b;
      if (b < nn) {
        w->cur[a] = b + 1;
        w->par[b] = a, w->cur[b] = 0;
        w->stk[sp++] = b;
      } else {
        w->pos[a] = np++;
        --sp;
      }
    }
  }
  for (int a = 0; a < nn; ++a) w->c_par[w->pos[a]] = w->par[a] >= 0 ? w->pos[w->par[a]] : -1;
  for (int i = 0; i < nbl; ++i) w->c_node[i] = w->pos[w->nid[i]];
  /* Ranks in elimination order: by node position, then rank. */
  for (int a = 0; a <= nn; ++a) w->cnt[a] = 0;
  for (int i = 0; i < nbl; ++i) w->cnt[w->c_node[i] + 1]++;
  for (int a = 0; a < nn; ++a) w->cnt[a + 1] += w->cnt[a];
  for (int i = 0; i < nbl; ++i) w->c_order[w->cnt[w->c_node[i]]++] = i;
}

/* Appends n ints (v, or zeros when v is NULL) to the node pool; returns the
 * offset or -1. */
static long tree_push(tree_ws *w, const int *v, size_t n) {
  if (w->tlen + n > w->tcap) {
    size_t cap = w->tcap ? 2 * w->tcap : 4096;
    while (cap < w->tlen + n) cap *= 2;
    int *q = realloc(w->tn, cap * sizeof *q);
    if (!q) return -1;
    w->tn = q, w->tcap = cap;
  }
  if (v) memcpy(w->tn + w->tlen, v, n * sizeof *v);
  else memset(w->tn + w->tlen, 0, n * sizeof *w->tn);
  w->tlen += n;
  return (long)(w->tlen - n);
}

/* Estimated seconds of the local elimination of a stage, dense or along its
 * tree (the parts both share left out): flops at the rate the BLAS reaches on
 * the dense blocks and on the small node blocks, and a cost per call
 * (measured on this machine, docs/local_elimination.md). */
#define MOCAP__TREE_RATE_DENSE 15e9
#define MOCAP__TREE_RATE_SMALL 8e9
#define MOCAP__TREE_CALL_S 0.1e-6

/* Analyses stage t and, when its pattern is a forest, lays out its local
 * blocks, constraint rows and compressed H_lx columns along it and records
 * the node arrays (s->tree, s->nn, s->tno). Returns 0 when out of memory. */
static int tree_stage(mocap__kkt_riccati *k, tree_ws *w, int t, int mode) {
  const mocap_problem *p = k->p;
  stage_t *s = &k->st[t];
  const int l0 = w->lb_start[t], nbl = w->lb_start[t + 1] - l0;
  s->tree = 0;
  if (nbl < 2 || (s->nc == 0 && s->nlx == 0)) return 1;
  for (int i = 0; i < nbl; ++i) w->rank[w->lb_list[l0 + i]] = i;
  memset(w->adj, 0, (size_t)nbl * (size_t)nbl);
  for (int i = 0; i < nbl; ++i) w->adj[(size_t)i * (size_t)nbl + (size_t)i] = 1, w->w[i] = 0, w->sz[i] = k->slot[w->lb_list[l0 + i]].size;
  for (int pass = 0; pass < 2; ++pass) {
    const int n0 = pass ? k->con_start[t] : k->res_start[t], n1 = pass ? k->con_start[t + 1] : k->res_start[t + 1];
    for (int n = n0; n < n1; ++n) {
      const mocap__term *tm = pass ? &p->con[k->con_order[n]] : &p->res[k->res_order[n]];
      const int *bl = mocap__term_blocks(p, tm);
      int xw = 0;
      for (int i = 0; i < tm->n_blocks; ++i) {
        const slot_t *si = &k->slot[bl[i]];
        if (si->kind == K_X && si->stage == t && si->lxoff >= 0) xw += si->size;
      }
      for (int i = 0; i < tm->n_blocks; ++i) {
        int a = k->slot[bl[i]].kind == K_L ? w->rank[bl[i]] : -1;
        if (a < 0) continue;
        w->w[a] += pass ? tm->n_res : xw;
        for (int j = 0; j < tm->n_blocks; ++j) {
          int b = k->slot[bl[j]].kind == K_L ? w->rank[bl[j]] : -1;
          if (b >= 0) w->adj[(size_t)a * (size_t)nbl + (size_t)b] = 1;
        }
      }
    }
  }
  int same = w->c_nbl == nbl && !memcmp(w->c_adj, w->adj, (size_t)nbl * (size_t)nbl) &&
             !memcmp(w->c_w, w->w, (size_t)nbl * sizeof(int)) && !memcmp(w->c_sz, w->sz, (size_t)nbl * sizeof(int));
  if (!same) {
    tree_full(w, nbl);
    w->c_nbl = nbl;
    memcpy(w->c_adj, w->adj, (size_t)nbl * (size_t)nbl);
    memcpy(w->c_w, w->w, (size_t)nbl * sizeof(int));
    memcpy(w->c_sz, w->sz, (size_t)nbl * sizeof(int));
  }
  int ok = w->c_ok, reserved = 0;
  const int nn = w->c_nn;
  const size_t need = 8 * (size_t)nn + 1;
  if (!ok) goto done;
  /* Node arrays: off[nn+1], par, wlo, whi, vlo, vhi, olo, ohi. */
  {
    long o = tree_push(w, NULL, need); /* reserve; filled below */
    if (o < 0) return 0;
    s->tno = (size_t)o;
    reserved = 1;
  }
  int *arr = w->tn + s->tno;
  int *noff = arr, *npar = arr + nn + 1, *wlo = npar + nn, *whi = wlo + nn, *vlo = whi + nn, *vhi = vlo + nn,
      *olo = vhi + nn, *ohi = olo + nn;
  memcpy(npar, w->c_par, (size_t)nn * sizeof(int));
  for (int a = 0; a < nn; ++a) wlo[a] = vlo[a] = olo[a] = INT_MAX, whi[a] = vhi[a] = ohi[a] = 0;
  /* Local blocks in node order. */
  {
    int off = 0;
    for (int a = 0; a <= nn; ++a) noff[a] = -1;
    for (int i = 0; i < nbl; ++i) {
      int r = w->c_order[i], a = w->c_node[r];
      slot_t *sl = &k->slot[w->lb_list[l0 + r]];
      if (noff[a] < 0) noff[a] = off;
      sl->off = off;
      off += sl->size;
    }
    noff[nn] = off;
  }
  /* Constraint rows by their lowest node; each must meet only that node and its parent. */
  {
    const int n0 = k->con_start[t], n1 = k->con_start[t + 1];
    for (int a = 0; a <= nn; ++a) w->cnt[a] = 0;
    for (int n = n0; n < n1 && ok; ++n) {
      int c = k->con_order[n];
      const mocap__term *tm = &p->con[c];
      const int *bl = mocap__term_blocks(p, tm);
      int lo = nn;
      for (int i = 0; i < tm->n_blocks; ++i)
        if (k->slot[bl[i]].kind == K_L && w->c_node[w->rank[bl[i]]] < lo) lo = w->c_node[w->rank[bl[i]]];
      for (int i = 0; i < tm->n_blocks; ++i)
        if (k->slot[bl[i]].kind == K_L) {
          int a = w->c_node[w->rank[bl[i]]];
          if (a != lo && a != npar[lo]) ok = 0;
        }
      k->con_row[c] = lo; /* for now: the node */
      w->cnt[lo + 1] += tm->n_res;
    }
    if (!ok) goto done;
    for (int a = 0; a < nn; ++a) w->cnt[a + 1] += w->cnt[a];
    for (int a = 0; a < nn; ++a) olo[a] = w->cnt[a], ohi[a] = w->cnt[a + 1];
    for (int n = n0; n < n1; ++n) {
      int c = k->con_order[n], a = k->con_row[c];
      k->con_row[c] = w->cnt[a];
      w->cnt[a] += p->con[c].n_res;
    }
    for (int a = 0; a < nn; ++a) {
      if (olo[a] == ohi[a]) continue;
      for (int b = a; b >= 0; b = npar[b]) {
        if (olo[a] < vlo[b]) vlo[b] = olo[a];
        if (ohi[a] > vhi[b]) vhi[b] = ohi[a];
      }
    }
  }
  /* Compressed H_lx columns by the lowest node they meet, then each node's range. */
  {
    const int x0 = w->xb_start[t], x1 = w->xb_start[t + 1];
    for (int i = x0; i < x1; ++i) w->key[w->xb_list[i]] = nn;
    for (int n = k->res_start[t]; n < k->res_start[t + 1]; ++n) {
      const mocap__term *tm = &p->res[k->res_order[n]];
      const int *bl = mocap__term_blocks(p, tm);
      int lo = nn;
      for (int i = 0; i < tm->n_blocks; ++i)
        if (k->slot[bl[i]].kind == K_L && k->slot[bl[i]].stage == t && w->c_node[w->rank[bl[i]]] < lo)
          lo = w->c_node[w->rank[bl[i]]];
      for (int i = 0; i < tm->n_blocks; ++i) {
        const slot_t *si = &k->slot[bl[i]];
        if (si->kind == K_X && si->stage == t && si->lxoff >= 0 && lo < w->key[bl[i]]) w->key[bl[i]] = lo;
      }
    }
    for (int a = 0; a <= nn; ++a) w->cnt[a] = 0;
    for (int i = x0; i < x1; ++i)
      if (k->slot[w->xb_list[i]].lxoff >= 0) w->cnt[w->key[w->xb_list[i]] + 1] += k->slot[w->xb_list[i]].size;
    for (int a = 0; a < nn; ++a) w->cnt[a + 1] += w->cnt[a];
    for (int i = x0; i < x1; ++i) {
      slot_t *sl = &k->slot[w->xb_list[i]];
      if (sl->lxoff < 0) continue;
      sl->lxoff = w->cnt[w->key[w->xb_list[i]]];
      w->cnt[w->key[w->xb_list[i]]] += sl->size;
    }
    for (int n = k->res_start[t]; n < k->res_start[t + 1]; ++n) {
      const mocap__term *tm = &p->res[k->res_order[n]];
      const int *bl = mocap__term_blocks(p, tm);
      for (int i = 0; i < tm->n_blocks; ++i) {
        const slot_t *si = &k->slot[bl[i]];
        if (si->kind != K_X || si->stage != t || si->lxoff < 0) continue;
        for (int j = 0; j < tm->n_blocks; ++j) {
          const slot_t *sj = &k->slot[bl[j]];
          if (sj->kind != K_L || sj->stage != t) continue;
          for (int b = w->c_node[w->rank[bl[j]]]; b >= 0; b = npar[b]) {
            if (si->lxoff < wlo[b]) wlo[b] = si->lxoff;
            if (si->lxoff + si->size > whi[b]) whi[b] = si->lxoff + si->size;
          }
        }
      }
    }
  }
  for (int a = 0; a < nn; ++a) {
    if (wlo[a] >= whi[a]) wlo[a] = whi[a] = 0;
    if (vlo[a] >= vhi[a]) vlo[a] = vhi[a] = 0;
  }
  /* Worth it? The local elimination's flops both ways (docs/local_elimination.md). */
  {
    const double nl = s->nl, nc = s->nc, nlx = s->nlx;
    double fd = nl * nl * nl / 3 + nl * nl * nlx + nl * nlx * nlx + 2 * nl * nl * nc + nl * nc * nc + 2 * nl * nc * nlx;
    double ft = 0.0;
    int calls = 0;
    for (int a = 0; a < nn; ++a) {
      const double nj = noff[a + 1] - noff[a], np = npar[a] >= 0 ? noff[npar[a] + 1] - noff[npar[a]] : 0;
      const double wr = whi[a] - wlo[a], vr = vhi[a] - vlo[a], rr = ohi[a] - olo[a];
      ft += nj * nj * nj / 3 + np * nj * nj + np * np * nj + rr * (nj + np) * (nj + np) +
            (wr + vr) * (nj * nj + 2 * np * nj) + nj * (wr + vr) * (wr + vr);
      calls += 10;
    }
    double td = fd / MOCAP__TREE_RATE_DENSE, tt = ft / MOCAP__TREE_RATE_SMALL + calls * MOCAP__TREE_CALL_S;
    if (mode == MOCAP__RICCATI_LOCAL_AUTO && tt >= td) ok = 0;
  }
  if (!ok) goto done;
  /* Share the node arrays with the previous stage when equal. */
  {
    const stage_t *pv = t > 0 ? &k->st[t - 1] : NULL;
    if (pv && pv->tree && pv->nn == nn && !memcmp(w->tn + pv->tno, arr, need * sizeof(int))) {
      w->tlen -= need;
      s->tno = pv->tno;
    }
  }
  s->tree = 1;
  s->nn = nn;
  if (mode != MOCAP__RICCATI_LOCAL_TREE_RS && !s->has_lb && s->nc > 0) {
    /* The KKT tree elimination (factor_local_kkt) needs at most as many own
     * constraint rows per node as the node has coordinates. */
    int kkt = 1;
    for (int a = 0; a < nn && kkt; ++a) kkt = ohi[a] - olo[a] <= noff[a + 1] - noff[a];
    if (kkt) s->tree = 2;
  }
done:
  if (!ok) {
    /* The dense elimination takes any order of the local blocks and the
     * compressed columns, but the constraint rows go back to theirs. */
    if (reserved) w->tlen -= need;
    int row = 0;
    for (int n = k->con_start[t]; n < k->con_start[t + 1]; ++n) {
      k->con_row[k->con_order[n]] = row;
      row += p->con[k->con_order[n]].n_res;
    }
  }
  for (int i = 0; i < nbl; ++i) w->rank[w->lb_list[l0 + i]] = -1;
  return 1;
}

int mocap__kkt_riccati_create(const mocap_problem *p, const mocap__layout *L, mocap__kkt_riccati **out) {
  return mocap__kkt_riccati_create_budget(p, L, MOCAP__RICCATI_DEFAULT_BUDGET, out);
}

int mocap__kkt_riccati_create_budget(const mocap_problem *p, const mocap__layout *L, size_t budget,
                                     mocap__kkt_riccati **out) {
  return mocap__kkt_riccati_create_opts(p, L, budget, MOCAP__RICCATI_LOCAL_AUTO, out);
}

int mocap__kkt_riccati_create_opts(const mocap_problem *p, const mocap__layout *L, size_t budget, int local_mode,
                                   mocap__kkt_riccati **out) {
  *out = NULL;
  int S = 0;
  for (size_t i = 0; i < p->n_blocks; ++i)
    if (!p->blocks[i].constant && p->blocks[i].stage + 1 > S) S = p->blocks[i].stage + 1;
  if (S == 0) return MOCAP_E_UNSUPPORTED;
  mocap__kkt_riccati *k = calloc(1, sizeof *k);
  if (!k) return MOCAP_E_NOMEM;
  k->p = p;
  k->L = L;
  k->S = S;
  size_t nblk = p->n_blocks ? p->n_blocks : 1, ncon = p->n_con ? p->n_con : 1;
  k->st = calloc((size_t)S, sizeof *k->st);
  k->slot = calloc(nblk, sizeof *k->slot);
  k->con_stage = malloc(ncon * sizeof *k->con_stage);
  k->con_row = malloc(ncon * sizeof *k->con_row);
  k->res_order = malloc((p->n_res ? p->n_res : 1) * sizeof *k->res_order);
  k->res_start = calloc((size_t)S + 2, sizeof *k->res_start);
  k->con_order = malloc(ncon * sizeof *k->con_order);
  k->con_start = calloc((size_t)S + 1, sizeof *k->con_start);
  int st = MOCAP_OK;
  if (!k->st || !k->slot || !k->con_stage || !k->con_row || !k->res_order || !k->res_start || !k->con_order ||
      !k->con_start)
    goto nomem;
  for (size_t i = 0; i < p->n_blocks; ++i) {
    const mocap__block *b = &p->blocks[i];
    k->slot[i].size = b->tsize;
    k->slot[i].stage = b->stage;
    k->slot[i].kind = b->constant ? K_CONST : (b->stage == MOCAP_STAGE_NONE ? K_B : K_L);
    k->slot[i].lxoff = -1;
  }
  /* 1. Coupled blocks: those in a residual spanning two stages. */
  for (size_t r = 0; r < p->n_res; ++r) {
    int lo = 0, hi = 0, g;
    if (!term_stages(p, &p->res[r], &lo, &hi, &g)) continue;
    if (hi - lo > 1) {
      st = MOCAP_E_UNSUPPORTED;
      goto fail;
    }
    if (hi > lo) {
      const int *bl = mocap__term_blocks(p, &p->res[r]);
      for (int i = 0; i < p->res[r].n_blocks; ++i)
        if (k->slot[bl[i]].kind == K_L) k->slot[bl[i]].kind = K_X;
    }
  }
  /* 2. Constraints may touch only local blocks of one stage. */
  for (size_t c = 0; c < p->n_con; ++c) {
    int lo = 0, hi = 0, g;
    if (!term_stages(p, &p->con[c], &lo, &hi, &g) || g || hi != lo) {
      st = MOCAP_E_UNSUPPORTED;
      goto fail;
    }
    const int *bl = mocap__term_blocks(p, &p->con[c]);
    for (int i = 0; i < p->con[c].n_blocks; ++i)
      if (k->slot[bl[i]].kind == K_X) {
        st = MOCAP_E_UNSUPPORTED;
        goto fail;
      }
    k->con_stage[c] = lo;
  }
  /* 3. Offsets within stages and the border. The coupled blocks of a stage
   * are grouped: blocks that share a term reaching into the next or the
   * previous stage are placed together (for the estimator: each sensor's p,
   * v, q, with the mean-acceleration state next to the sensor it couples
   * with), groups in the order of their first block. Then C_t is block
   * diagonal by groups and its columns' first nonzero rows ascend, which the
   * factorisation exploits (factor_stage). */
  {
    int *par = malloc(nblk * sizeof *par), *head = malloc(nblk * sizeof *head), *nxt = malloc(nblk * sizeof *nxt);
    if (!par || !head || !nxt) {
      free(par), free(head), free(nxt);
      goto nomem;
    }
    for (size_t i = 0; i < p->n_blocks; ++i) par[i] = (int)i, head[i] = -1;
    for (size_t r = 0; r < p->n_res; ++r) {
      int lo = 0, hi = 0, g;
      if (!term_stages(p, &p->res[r], &lo, &hi, &g) || hi == lo) continue;
      const int *bl = mocap__term_blocks(p, &p->res[r]);
      for (int side = lo; side <= hi; ++side) {
        int first = -1;
        for (int i = 0; i < p->res[r].n_blocks; ++i) {
          const slot_t *si = &k->slot[bl[i]];
          if (si->kind != K_X || si->stage != side) continue;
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
      if (k->slot[i].kind != K_X) continue;
      int a = (int)i;
      while (par[a] != a) a = par[a] = par[par[a]];
      nxt[i] = head[a];
      head[a] = (int)i;
    }
    for (size_t i = 0; i < p->n_blocks; ++i) { /* roots are their group's first block */
      if (k->slot[i].kind != K_X || par[i] != (int)i) continue;
      for (int j = head[i]; j >= 0; j = nxt[j]) {
        slot_t *s = &k->slot[j];
        s->off = k->st[s->stage].nx;
        k->st[s->stage].nx += s->size;
      }
    }
    free(par), free(head), free(nxt);
  }
  for (size_t i = 0; i < p->n_blocks; ++i) {
    slot_t *s = &k->slot[i];
    if (s->kind == K_X) {
      continue;
    } else if (s->kind == K_L) {
      s->off = k->st[s->stage].nl;
      k->st[s->stage].nl += s->size;
    } else if (s->kind == K_B) {
      s->off = k->nb;
      k->nb += s->size;
    }
  }
  for (size_t c = 0; c < p->n_con; ++c) {
    stage_t *s = &k->st[k->con_stage[c]];
    k->con_row[c] = s->nc;
    s->nc += p->con[c].n_res;
  }
  /* Group residuals by their first stage and constraints by stage (counting
   * sorts), so a stage can be assembled and factorised in one sweep. */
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
  /* 4. Which x blocks meet local blocks (compressed H_lx) and which stages'
   * local blocks meet the border. */
  char *meets_l = calloc(nblk, 1);
  if (!meets_l) goto nomem;
  for (size_t r = 0; r < p->n_res; ++r) {
    const mocap__term *t = &p->res[r];
    const int *bl = mocap__term_blocks(p, t);
    int has_l = 0, has_b = 0, lstage = -1;
    for (int i = 0; i < t->n_blocks; ++i) {
      if (k->slot[bl[i]].kind == K_L) has_l = 1, lstage = k->slot[bl[i]].stage;
      if (k->slot[bl[i]].kind == K_B) has_b = 1;
    }
    if (has_l && has_b) k->st[lstage].has_lb = 1;
    for (int i = 0; i < t->n_blocks; ++i) {
      const slot_t *si = &k->slot[bl[i]];
      if (si->kind != K_X) continue;
      if (has_l) meets_l[bl[i]] = 1;
    }
  }
  for (size_t i = 0; i < p->n_blocks; ++i) {
    slot_t *s = &k->slot[i];
    if (s->kind == K_X && meets_l[i]) {
      s->lxoff = k->st[s->stage].nlx;
      k->st[s->stage].nlx += s->size;
    }
  }
  free(meets_l);
  /* 4b. The local blocks' tree, stage by stage (tree_stage): it may reorder
   * the stage's local blocks, constraint rows and compressed columns. */
  if (local_mode != MOCAP__RICCATI_LOCAL_DENSE) {
    tree_ws tw;
    int okw = tree_ws_init(&tw, k);
    for (int t = 0; t < S && okw; ++t) okw = tree_stage(k, &tw, t, local_mode);
    if (okw) {
      k->tnbuf = tw.tn, k->tnlen = tw.tlen, tw.tn = NULL;
      for (int t = 0; t < S; ++t)
        if (k->st[t].tree) k->st[t].tn = k->tnbuf + k->st[t].tno, k->ntree++;
    }
    tree_ws_free(&tw);
    if (!okw) goto nomem;
  }
  size_t n_lx = 0, max_nx = 0, max_nc = 0, max_nl = 0, max_nlx = 0, nxsum = 0;
  for (int t = 0; t < S; ++t) {
    stage_t *s = &k->st[t];
    if (s->nc > 0 && s->nl == 0) {
      st = MOCAP_E_UNSUPPORTED;
      goto fail;
    }
    s->nxn = t + 1 < S ? k->st[t + 1].nx : 0;
    n_lx += (size_t)s->nlx;
    if ((size_t)s->nx > max_nx) max_nx = (size_t)s->nx;
    if ((size_t)s->nc > max_nc) max_nc = (size_t)s->nc;
    if ((size_t)s->nl > max_nl) max_nl = (size_t)s->nl;
    if ((size_t)s->nlx > max_nlx) max_nlx = (size_t)s->nlx;
    nxsum += (size_t)s->nx;
  }
  /* The x coordinate of each compressed H_lx column. */
  k->ibuf = malloc((n_lx + 1) * sizeof *k->ibuf);
  if (!k->ibuf) goto nomem;
  {
    int *ip = k->ibuf;
    for (int t = 0; t < S; ++t) {
      k->st[t].lxmap = ip;
      ip += k->st[t].nlx;
    }
    for (size_t i = 0; i < p->n_blocks; ++i) {
      const slot_t *s = &k->slot[i];
      if (s->kind == K_X && s->lxoff >= 0)
        for (int a = 0; a < s->size; ++a) k->st[s->stage].lxmap[s->lxoff + a] = s->off + a;
    }
  }
  /* The pattern of each H_lx: for each compressed column the first row of
   * l_t it can meet, made non-decreasing (W = L^-1 H_lx is then zero above
   * it; factor_stage). Stages with the same pattern share it. */
  {
    k->wbuf = malloc((n_lx + 2 * max_nlx + 1) * sizeof *k->wbuf);
    if (!k->wbuf) goto nomem;
    int *lo = k->wbuf + n_lx, *ip = k->wbuf;
    for (int t = 0; t < S; ++t) {
      stage_t *s = &k->st[t];
      const int nn = s->nlx;
      for (int j = 0; j < nn; ++j) lo[j] = s->nl;
      for (int n = k->res_start[t]; n < k->res_start[t + 1]; ++n) {
        const mocap__term *tm = &p->res[k->res_order[n]];
        const int *bl = mocap__term_blocks(p, tm);
        for (int i = 0; i < tm->n_blocks; ++i) {
          const slot_t *si = &k->slot[bl[i]];
          if (si->kind != K_L || si->stage != t) continue;
          for (int j = 0; j < tm->n_blocks; ++j) {
            const slot_t *sj = &k->slot[bl[j]];
            if (sj->kind != K_X || sj->stage != t || sj->lxoff < 0) continue;
            for (int c = sj->lxoff; c < sj->lxoff + sj->size; ++c)
              if (si->off < lo[c]) lo[c] = si->off;
          }
        }
      }
      for (int j = nn - 2; j >= 0; --j)
        if (lo[j + 1] < lo[j]) lo[j] = lo[j + 1];
      const stage_t *pv = t > 0 ? &k->st[t - 1] : NULL;
      int same = pv && pv->nlx == nn && pv->nl == s->nl;
      for (int j = 0; same && j < nn; ++j) same = pv->wlo[j] == lo[j];
      if (same) {
        s->wlo = pv->wlo;
      } else {
        s->wlo = ip, ip += nn;
        memcpy(s->wlo, lo, (size_t)nn * sizeof *lo);
      }
    }
  }
  /* The pattern of each C_t: for each column (x_{t+1} coordinate) the rows
   * [clo, chi) of x_t it can meet (block pairs of the terms that span t and
   * t+1), clo made non-decreasing (the smallest first row of this and all
   * later columns), so that row panels of L_t^-1 C_t meet a prefix of the
   * columns. Stages with the same pattern share the arrays. */
  {
    size_t ncl = 0;
    int maxn = 0;
    for (int t = 0; t < S; ++t) {
      ncl += 2 * (size_t)k->st[t].nxn;
      if (k->st[t].nxn > maxn) maxn = k->st[t].nxn;
    }
    /* Untouched pages of cbuf are never resident. */
    k->cbuf = malloc((ncl + 2 * (size_t)maxn + 1) * sizeof *k->cbuf);
    if (!k->cbuf) goto nomem;
    int *lo = k->cbuf + ncl, *hi = lo + maxn, *ip = k->cbuf;
    for (int t = 0; t < S; ++t) {
      stage_t *s = &k->st[t];
      const int nn = s->nxn;
      for (int j = 0; j < nn; ++j) lo[j] = s->nx, hi[j] = 0;
      for (int n = k->res_start[t]; n < k->res_start[t + 1]; ++n) {
        const mocap__term *tm = &p->res[k->res_order[n]];
        const int *bl = mocap__term_blocks(p, tm);
        for (int i = 0; i < tm->n_blocks; ++i) {
          const slot_t *si = &k->slot[bl[i]];
          if (si->kind != K_X || si->stage != t) continue;
          for (int j = 0; j < tm->n_blocks; ++j) {
            const slot_t *sj = &k->slot[bl[j]];
            if (sj->kind != K_X || sj->stage != t + 1) continue;
            for (int c = sj->off; c < sj->off + sj->size; ++c) {
              if (si->off < lo[c]) lo[c] = si->off;
              if (si->off + si->size > hi[c]) hi[c] = si->off + si->size;
            }
          }
        }
      }
      for (int j = nn - 1; j >= 0; --j) {
        if (j + 1 < nn && lo[j + 1] < lo[j]) lo[j] = lo[j + 1];
        if (hi[j] < lo[j]) hi[j] = lo[j];
      }
      s->ccnt = 0;
      for (int j = 0; j < nn; ++j) s->ccnt += (size_t)(hi[j] - lo[j]);
      const stage_t *pv = t > 0 ? &k->st[t - 1] : NULL;
      int same = pv && pv->nxn == nn && pv->nx == s->nx;
      for (int j = 0; same && j < nn; ++j) same = pv->clo[j] == lo[j] && pv->chi[j] == hi[j];
      if (same) {
        s->clo = pv->clo, s->chi = pv->chi;
      } else {
        s->clo = ip, ip += nn;
        s->chi = ip, ip += nn;
        memcpy(s->clo, lo, (size_t)nn * sizeof *lo);
        memcpy(s->chi, hi, (size_t)nn * sizeof *hi);
      }
    }
  }
  /* 5. Stage buffers (each sized for the largest stage), the per-stage
   * solution vectors and the checkpoints. */
  size_t nb = (size_t)k->nb, mbuf = 0, rbuf = 0, nlsum = 0, ncsum = 0;
  for (int t = 0; t < S; ++t) {
    stage_t *s = &k->st[t];
    size_t nx = (size_t)s->nx, nl = (size_t)s->nl, nc = (size_t)s->nc, nlx = (size_t)s->nlx;
    size_t m = nx * nx + nx * (size_t)s->nxn + nl * nl + nl * nlx + (s->has_lb ? nl * nb : 0) + nx * nb + nc * nl +
               nl * nc + nc * nc;
    if (m > mbuf) mbuf = m;
    if (nx + nl + nc > rbuf) rbuf = nx + nl + nc;
    s->goff = nlsum, s->coff = ncsum;
    nlsum += nl, ncsum += nc;
  }
  /* Keep every stage's compact factors when they fit in the budget;
   * otherwise chunks of K stages. */
  size_t sbuf = 0;
  for (int t = 0; t < S; ++t) {
    stage_t *s = &k->st[t];
    size_t z = 0;
    if (s->tree == 2) { /* room for the range-space layout too (RICCATI_RANK) */
      s->tree = 1;
      set_store_sizes(s);
      z = store_size(s, nb);
      s->tree = 2;
    }
    set_store_sizes(s);
    if (store_size(s, nb) > z) z = store_size(s, nb);
    if (z > sbuf) sbuf = z;
  }
  size_t per = sbuf * sizeof(double);
  k->R = 3, k->K = S, k->chunked = 0;
  if ((size_t)S * per > budget) {
    size_t K = budget / (per ? per : 1);
    if (K < 1) K = 1;
    if (K < (size_t)S) k->K = (int)K, k->chunked = 1;
  }
  k->mbuf = mbuf, k->rbuf = rbuf, k->sbuf = sbuf;
  k->ckbuf = max_nx * (max_nx + nb) + max_nx;
  size_t nck = k->chunked ? (size_t)((S - 1) / k->K) : 0;
  k->store = mocap__alloc_large(((size_t)k->K * sbuf + 1) * sizeof *k->store);
  if (!k->store) goto nomem;
  k->mlen = mbuf * (size_t)k->R;
  k->rlen = rbuf * (size_t)k->R;
  k->mpool = mocap__alloc_large((k->mlen + 1) * sizeof *k->mpool);
  k->rpool = mocap__alloc_large((k->rlen + 1) * sizeof *k->rpool);
  k->ck = mocap__alloc_large((nck * k->ckbuf + 1) * sizeof *k->ck);
  k->xoff = malloc((size_t)(S + 1) * sizeof *k->xoff);
  k->xsol = mocap__alloc_large((nxsum + 1) * sizeof *k->xsol);
  k->lsol = mocap__alloc_large((nlsum + 1) * sizeof *k->lsol);
  k->glo = mocap__alloc_large((nlsum + 1) * sizeof *k->glo);
  k->nusol = mocap__alloc_large((ncsum + 1) * sizeof *k->nusol);
  k->Hbb = malloc((nb * nb + 1) * sizeof *k->Hbb);
  k->gb = malloc((nb + 1) * sizeof *k->gb);
  k->gbf = malloc((nb + 1) * sizeof *k->gbf);
  k->db = malloc((nb + 1) * sizeof *k->db);
  size_t tsz = max_nlx * max_nlx;
  if (max_nc * (max_nlx + nb) > tsz) tsz = max_nc * (max_nlx + nb);
  if (max_nlx * nb > tsz) tsz = max_nlx * nb;
  if (nb * nb > tsz) tsz = nb * nb;
  k->T1 = malloc((tsz + 1) * sizeof *k->T1);
  k->T2 = malloc((max_nc * (max_nlx + nb) + 1) * sizeof *k->T2);
  k->T3 = malloc(((max_nx + nb) * (max_nx + nb) + 1) * sizeof *k->T3);
  size_t ntmp = max_nl + max_nx + 2 * max_nc + nb + 1;
  if (max_nl + max_nlx > ntmp) ntmp = max_nl + max_nlx;
  k->tmp = malloc(ntmp * sizeof *k->tmp);
  size_t max_term = 0;
  for (size_t r = 0; r < p->n_res + p->n_con; ++r) {
    const mocap__term *t = r < p->n_res ? &p->res[r] : &p->con[r - p->n_res];
    size_t need = (size_t)t->n_res * (size_t)(t->n_blocks * 4 + MOCAP_PROBLEM_MAX_BLOCK_SIZE + 1);
    for (int i = 0; i < t->n_blocks; ++i) need += (size_t)t->n_res * (size_t)p->blocks[mocap__term_blocks(p, t)[i]].size;
    if (need > max_term) max_term = need;
  }
  k->scratch = malloc((max_term + MOCAP_PROBLEM_MAX_RESIDUALS) * sizeof *k->scratch);
  k->nucur = malloc((L->n_con + 1) * sizeof *k->nucur);
  k->cstate = malloc((p->n_con + 1) * sizeof *k->cstate);
  k->cused = calloc(p->n_con + 1, 1);
  for (size_t c = 0; k->cstate && c < p->n_con; ++c) k->cstate[c] = MOCAP__CURVATURE_STATE_INIT;
  if (!k->mpool || !k->rpool || !k->ck || !k->xoff || !k->xsol || !k->lsol || !k->glo || !k->nusol || !k->Hbb ||
      !k->gb || !k->gbf || !k->db || !k->T1 || !k->T2 || !k->T3 || !k->tmp || !k->scratch ||
      !k->nucur || !k->cstate || !k->cused)
    goto nomem;
  size_t xo = 0;
  for (int t = 0; t < S; ++t) {
    k->xoff[t] = xo;
    xo += (size_t)k->st[t].nx;
  }
  k->xoff[S] = xo;
  k->bytes = (k->mlen + k->rlen + (size_t)k->K * sbuf + nck * k->ckbuf + nxsum + 2 * nlsum + ncsum + nb * nb + 3 * nb + tsz +
              max_nc * (max_nlx + nb) + ntmp + max_term) * sizeof(double) +
             (n_lx + 2 * nxsum + k->tnlen) * sizeof(int) + (max_nx + nb) * (max_nx + nb) * sizeof(double);
  *out = k;
  return MOCAP_OK;
nomem:
  st = MOCAP_E_NOMEM;
fail:
  mocap__kkt_riccati_destroy(&k);
  return st;
}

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

/* Zeroes stage t's matrix blocks and right-hand sides. */
static void zero_stage(mocap__kkt_riccati *k, int t) {
  stage_t *s = &k->st[t];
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
static void acc_pair(mocap__kkt_riccati *k, const slot_t *si, const slot_t *sj, const double *Ji, const double *Jj, int m) {
  stage_t *s = si->kind == K_B ? NULL : &k->st[si->stage];
  switch (si->kind * 4 + sj->kind) {
    case K_X * 4 + K_X:
      if (si->stage == sj->stage) {
        if (si->off >= sj->off) add_jtj(s->Hxx, s->nx, si->off, sj->off, Ji, si->size, Jj, sj->size, m);
      } else if (si->stage + 1 == sj->stage) {
        add_jtj(s->C, s->nx, si->off, sj->off, Ji, si->size, Jj, sj->size, m);
      }
      break;
    case K_L * 4 + K_L:
      if (si->off >= sj->off) add_jtj(s->Hll, s->nl, si->off, sj->off, Ji, si->size, Jj, sj->size, m);
      break;
    case K_L * 4 + K_X: add_jtj(s->Hlx, s->nl, si->off, sj->lxoff, Ji, si->size, Jj, sj->size, m); break;
    case K_L * 4 + K_B: add_jtj(s->Hlb, s->nl, si->off, sj->off, Ji, si->size, Jj, sj->size, m); break;
    case K_X * 4 + K_B: add_jtj(s->Hxb, s->nx, si->off, sj->off, Ji, si->size, Jj, sj->size, m); break;
    case K_B * 4 + K_B:
      if (!k->recompute && si->off >= sj->off) add_jtj(k->Hbb, k->nb, si->off, sj->off, Ji, si->size, Jj, sj->size, m);
      break;
    default: break; /* the transposed pairs are implied */
  }
}

/* Accumulates residual term n: -J^T r and J^T J. */
static int acc_residual(mocap__kkt_riccati *k, size_t n, double *cost) {
  const mocap_problem *p = k->p;
  double *r = k->scratch, *jmem = k->scratch + MOCAP_PROBLEM_MAX_RESIDUALS;
  double *J[MOCAP_PROBLEM_MAX_TERM_BLOCKS];
  int cols[MOCAP_PROBLEM_MAX_TERM_BLOCKS];
  const mocap__term *t = &p->res[n];
  const int *bl = mocap__term_blocks(p, t);
  if (!mocap__term_eval_free(p, t, r, J, cols, jmem, NULL, NULL)) return MOCAP_E_INVALID;
  *cost += 0.5 * mocap__loss_apply(&t->loss, r, t->n_res, J, cols, t->n_blocks);
  const int m = t->n_res;
  for (int i = 0; i < t->n_blocks; ++i) {
    const slot_t *si = &k->slot[bl[i]];
    if (si->kind == K_CONST) continue;
    stage_t *s = si->kind == K_B ? NULL : &k->st[si->stage];
    if (si->kind == K_X) add_jtr(s->gx, si->off, J[i], si->size, r, m);
    else if (si->kind == K_L) add_jtr(s->gl, si->off, J[i], si->size, r, m);
    else if (!k->recompute) add_jtr(k->gb, si->off, J[i], si->size, r, m);
    for (int j = 0; j < t->n_blocks; ++j) {
      const slot_t *sj = &k->slot[bl[j]];
      if (sj->kind != K_CONST) acc_pair(k, si, sj, J[i], J[j], m);
    }
  }
  return MOCAP_OK;
}

/* Accumulates constraint term n: c and A. */
static int acc_constraint(mocap__kkt_riccati *k, size_t n, double *viol) {
  const mocap_problem *p = k->p;
  double *r = k->scratch, *jmem = k->scratch + MOCAP_PROBLEM_MAX_RESIDUALS;
  double *J[MOCAP_PROBLEM_MAX_TERM_BLOCKS];
  const mocap__term *t = &p->con[n];
  const int *bl = mocap__term_blocks(p, t);
  int cols[MOCAP_PROBLEM_MAX_TERM_BLOCKS];
  if (!mocap__term_eval_free(p, t, r, J, cols, jmem, NULL, NULL)) return MOCAP_E_INVALID;
  stage_t *s = &k->st[k->con_stage[n]];
  int row0 = k->con_row[n];
  for (int a = 0; a < t->n_res; ++a) {
    s->c[row0 + a] = r[a];
    if (!(fabs(r[a]) <= *viol)) *viol = fabs(r[a]);
  }
  for (int i = 0; i < t->n_blocks; ++i) {
    const slot_t *si = &k->slot[bl[i]];
    if (si->kind == K_CONST) continue;
    for (int a = 0; a < t->n_res; ++a)
      for (int b = 0; b < si->size; ++b)
        s->A[(size_t)(si->off + b) * (size_t)s->nc + (size_t)(row0 + a)] += J[i][a * si->size + b];
  }
  /* The constraint curvature sum_a nu_a grad^2 c_a (problem_internal.h:
   * weak terms, found at their first evaluation, are never added) joins the
   * Gauss-Newton matrix: H_ll is then the Hessian of the Lagrangian in the
   * constraints' blocks (the local blocks of one stage, create), and the step
   * Newton's on the KKT conditions. The re-factorisation of a chunk repeats
   * the last factorisation's choices. */
  const int use = k->recompute ? k->cused[n] : (k->curv && k->cstate[n].next != 2);
  if (use) {
    double K[MOCAP__CURVATURE_MAX * MOCAP__CURVATURE_MAX], hd[MOCAP__CURVATURE_MAX];
    int nh = 0;
    for (int i = 0; !k->recompute && i < t->n_blocks; ++i) {
      const slot_t *si = &k->slot[bl[i]];
      for (int a = 0; si->kind != K_CONST && a < si->size && nh < MOCAP__CURVATURE_MAX; ++a)
        hd[nh++] = s->Hll[(size_t)(si->off + a) * (size_t)s->nl + si->off + a];
    }
    mocap__curvature_state cs = k->cstate[n];
    if (k->recompute) cs.next = 1; /* repeat what the last factorisation added */
    const int nk = mocap__term_curvature_gated(p, t, k->nucur + k->L->con_off[n], K, &cs, k->recompute ? NULL : hd);
    if (nk < 0) return MOCAP_E_INVALID;
    if (!k->recompute) {
      k->cstate[n] = cs;
      k->cused[n] = nk > 0;
      k->curv_terms += nk > 0;
    }
    /* K's block (i, j) into H_ll's lower triangle, as acc_pair places a
     * residual's J_i^T J_j: where off_i >= off_j (the tree layout does not
     * keep block order). */
    for (int i = 0, oi = 0; nk > 0 && i < t->n_blocks; ++i) {
      const slot_t *si = &k->slot[bl[i]];
      if (si->kind == K_CONST) continue;
      for (int j = 0, oj = 0; j < t->n_blocks; ++j) {
        const slot_t *sj = &k->slot[bl[j]];
        if (sj->kind == K_CONST) continue;
        if (si->off >= sj->off)
          for (int b = 0; b < sj->size; ++b) {
            double *col = s->Hll + (size_t)(sj->off + b) * (size_t)s->nl + si->off;
            for (int a = 0; a < si->size; ++a) col[a] += K[(oi + a) * nk + oj + b];
          }
        oj += sj->size;
      }
      oi += si->size;
    }
  } else if (!k->recompute) {
    k->cused[n] = 0;
  }
  return MOCAP_OK;
}

/* Hxx (lower) += alpha * T (nlx x nlx, lower) scattered through lxmap
 * (which the tree layout may leave unsorted: each entry goes to the lower
 * triangle). */
static void scatter_sym(stage_t *s, const double *T, double alpha) {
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
static void scatter_rows(stage_t *s, const double *T, int nb, double alpha) {
  for (int j = 0; j < nb; ++j)
    for (int i = 0; i < s->nlx; ++i)
      s->Hxb[(size_t)j * (size_t)s->nx + (size_t)s->lxmap[i]] += alpha * T[(size_t)j * (size_t)s->nlx + (size_t)i];
}

/* Runs (below) and panels start at least this many rows apart: smaller
 * BLAS calls cost more than the zero rows they skip (measured on the 37 s
 * walk: 16 beat 8 and 32 by 5 %). */
#define MOCAP__RUN_MIN_ROWS 16

/* B <- L^-1 B, L lower n x n, B n x (n0 + m) (leading dimension n) whose
 * columns c < n0 may be nonzero from row 0 and columns n0 + j only from row
 * lo[j] (non-decreasing): one triangular solve per run of columns whose
 * first rows are within MOCAP__RUN_MIN_ROWS of the run's first row r, on the
 * trailing L[r:, r:] (the rows above stay zero). */
static void trsm_runs(int n, const double *L, int n0, int m, const int *lo, double *B) {
  const double one = 1.0;
  int c0 = 0;
  while (c0 < n0 + m) {
    const int r = c0 < n0 ? 0 : lo[c0 - n0];
    int c1 = c0 + 1;
    while (c1 < n0 + m && (c1 < n0 ? 0 : lo[c1 - n0]) - r < MOCAP__RUN_MIN_ROWS) ++c1;
    const int rows = n - r, cols = c1 - c0;
    if (rows > 0)
      dtrsm_("L", "L", "N", "N", &rows, &cols, &one, L + (size_t)r * (size_t)n + (size_t)r, &n,
             B + (size_t)c0 * (size_t)n + (size_t)r, &n);
    c0 = c1;
  }
}

/* T (lower, n0 + m square, overwritten) = B^T B for B of k rows with the
 * column structure of trsm_runs: the row panels [r0, r1) between distinct
 * first rows (at least MOCAP__RUN_MIN_ROWS high) meet only a prefix of the
 * columns, so one symmetric rank-k update per panel, the last (all
 * columns) first. */
static void syrk_panels(int k, int n0, int m, const int *lo, const double *B, double *T) {
  const double one = 1.0, zero = 0.0;
  const int n2 = n0 + m;
  int c = m, r1 = k, first = 1;
  if (n2 <= 0) return;
  if (k <= 0) {
    memset(T, 0, (size_t)n2 * (size_t)n2 * sizeof *T);
    return;
  }
  while (r1 > 0) {
    while (c > 0 && lo[c - 1] >= r1) --c;
    int r0 = c > 0 ? lo[c - 1] : 0;
    if (r1 - r0 < MOCAP__RUN_MIN_ROWS) r0 = r1 > MOCAP__RUN_MIN_ROWS ? r1 - MOCAP__RUN_MIN_ROWS : 0;
    const int kr = r1 - r0;
    int ncol = first ? n2 : n0 + c; /* columns n0 .. n0+c-1 start at or above r0 */
    if (ncol > 0) dsyrk_("L", "T", &ncol, &kr, &one, B + r0, &k, first ? &zero : &one, T, &n2);
    first = 0;
    r1 = r0;
  }
}

/* ---- The tree elimination of a stage's local block (s->tree; tree_stage) ----
 * The local coordinates are in postorder of the nodes, so the Cholesky factor
 * of H_ll + rho A^T A has nonzero blocks only at (j, j) and (par j, j), and
 * L^-1 B for a block of columns B touches, at node j, only the columns
 * nonzero in j's subtree (a range, by the layout). All blocks stay in their
 * dense arrays (the entries outside the tree are zero), so the store, the
 * forward substitution and the backward sweep are those of the dense path. */

/* Lower Cholesky of the small n x n block at a (leading dimension ld);
 * nonzero when not positive definite. */
static int chol_small(int n, double *a, int ld) {
  for (int j = 0; j < n; ++j) {
    double *cj = a + (size_t)j * (size_t)ld;
    double d = cj[j];
    for (int q = 0; q < j; ++q) d -= a[(size_t)q * (size_t)ld + (size_t)j] * a[(size_t)q * (size_t)ld + (size_t)j];
    if (!(d > 0.0)) return 1;
    d = sqrt(d);
    cj[j] = d;
    for (int i = j + 1; i < n; ++i) {
      double v = cj[i];
      for (int q = 0; q < j; ++q) v -= a[(size_t)q * (size_t)ld + (size_t)i] * a[(size_t)q * (size_t)ld + (size_t)j];
      cj[i] = v / d;
    }
  }
  return 0;
}

#define TN_OFF(s) ((s)->tn)
#define TN_PAR(s) ((s)->tn + (s)->nn + 1)
#define TN_WLO(s) ((s)->tn + 2 * (s)->nn + 1)
#define TN_WHI(s) ((s)->tn + 3 * (s)->nn + 1)
#define TN_VLO(s) ((s)->tn + 4 * (s)->nn + 1)
#define TN_VHI(s) ((s)->tn + 5 * (s)->nn + 1)
#define TN_OLO(s) ((s)->tn + 6 * (s)->nn + 1)
#define TN_OHI(s) ((s)->tn + 7 * (s)->nn + 1)

/* H_ll += rho A^T A: the rows whose lowest node is j meet only j and its
 * parent. */
static void tree_al(const stage_t *s, double rho) {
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

/* Cholesky of H_ll node by node: L_jj, L_pj = H_pj L_jj^-T, H_pp -= L_pj L_pj^T. */
static int tree_chol(const stage_t *s) {
  const int nn = s->nn, nl = s->nl;
  const int *off = TN_OFF(s), *par = TN_PAR(s);
  const double one = 1.0, mone = -1.0;
  for (int a = 0; a < nn; ++a) {
    int nj = off[a + 1] - off[a];
    double *Ljj = s->Hll + (size_t)off[a] * (size_t)nl + (size_t)off[a];
    if (chol_small(nj, Ljj, nl)) return 1;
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
static void tree_solve(const stage_t *s, double *B, int m, const int *lo, const int *hi) {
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
static void tree_syrk(const stage_t *s, const double *B, int m, const int *lo, const int *hi, double *T) {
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
static void tree_gemm(const stage_t *s, const double *V, const double *W, double *Z) {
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

/* ---- The tree elimination of the whole local KKT block (s->tree == 2) ----
 * Instead of the range-space Schur complement (H_ll^-1, then the dense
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
 * the parent, columns of the node's rows), Y1 in H_lx, Y2 in T2 (rows of the
 * node's rows). The right-hand side's rho A^T r_c is added here, before A is
 * overwritten (fwd_stage runs right after). */
static int factor_local_kkt(mocap__kkt_riccati *k, stage_t *s) {
  const int nn = s->nn, nl = s->nl, nc = s->nc, nlx = s->nlx, inc = 1;
  const int *off = TN_OFF(s), *par = TN_PAR(s), *wlo = TN_WLO(s), *whi = TN_WHI(s), *olo = TN_OLO(s), *ohi = TN_OHI(s);
  const double one = 1.0, mone = -1.0, zero = 0.0, mrho = -s->rho;
  double *H = s->Hll, *A = s->A, *Y2 = k->T2, *T = k->T1;
  if (s->rho > 0.0)
    for (int a = 0; a < nn; ++a) {
      int rr = ohi[a] - olo[a], nj = off[a + 1] - off[a];
      if (rr <= 0) continue;
      dgemv_("T", &rr, &nj, &mrho, A + (size_t)off[a] * (size_t)nc + (size_t)olo[a], &nc, s->c + olo[a], &inc, &one,
             s->gl + off[a], &inc);
      if (par[a] < 0) continue;
      int np = off[par[a] + 1] - off[par[a]];
      dgemv_("T", &rr, &np, &mrho, A + (size_t)off[par[a]] * (size_t)nc + (size_t)olo[a], &nc, s->c + olo[a], &inc,
             &one, s->gl + off[par[a]], &inc);
    }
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
    if (chol_small(nj, L1, nl)) return 1;
    if (rj > 0) {
      dtrsm_("R", "L", "T", "N", &rj, &nj, &one, L1, &nl, B, &nc);
      dsyrk_("L", "N", &rj, &nj, &one, B, &nc, &zero, L2, &nc);
      if (chol_small(rj, L2, nc)) return 2; /* A_jj not of full row rank */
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
  scatter_sym(s, T, -1.0);
  return 0;
}

/* fwd_stage's local part for s->tree == 2: v_j = L_P^-1 [g_j; -c_j] node by
 * node (v1 in g_l, v2 in c), g_p -= X1 v1 - X2 v2, r_x -= Y1^T v1 - Y2^T v2. */
static void fwd_local_kkt(mocap__kkt_riccati *k, stage_t *s) {
  const int nn = s->nn, nl = s->nl, nc = s->nc, nlx = s->nlx, inc = 1;
  const int *off = TN_OFF(s), *par = TN_PAR(s), *wlo = TN_WLO(s), *whi = TN_WHI(s), *olo = TN_OLO(s), *ohi = TN_OHI(s);
  const double one = 1.0, mone = -1.0;
  double *gl = s->gl, *c = s->c, *u = k->tmp;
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
        dgemv_("T", &rj, &wr, &mone, k->T2 + (size_t)wlo[a] * (size_t)nc + (size_t)olo[a], &nc, v2, &inc, &one, u + wlo[a],
               &inc);
    }
  }
  for (int i = 0; i < nlx; ++i) s->gx[s->lxmap[i]] -= u[i];
}

/* store_stage for s->tree == 2, node by node: L1 packed, B (r_j x n_j), L2
 * packed, X = [X1 X2] (n_p x (n_j + r_j)) in o.Ll; w_j = [Y1; Y2]
 * ((n_j + r_j) x range) in o.W; v1 in o.yl and v2 in o.c. */
static void store_local_kkt(const mocap__kkt_riccati *k, const stage_t *s, store_t *o) {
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
      for (int r = 0; r < rj; ++r) *qw++ = k->T2[(size_t)c * (size_t)nc + (size_t)(olo[a] + r)];
    }
  }
}

/* x <- L^-T x for L packed lower by columns (n x n). */
static void packed_ltsolve(int n, const double *Lp, double *x) {
  for (int c = n - 1; c >= 0; --c) {
    const double *lc = Lp + (size_t)c * (size_t)n - (size_t)c * (size_t)(c - 1) / 2;
    double v = x[c];
    for (int i = c + 1; i < n; ++i) v -= lc[i - c] * x[i];
    x[c] = v / lc[0];
  }
}

/* bwd_chunk's local recovery for s->tree == 2, from the root down:
 * t = v_j - w_j dx - X^T dl_p, nu_j = L2^-T (-t2), dl_j = L1^-T (t1 - B^T nu_j). */
static void bwd_local_kkt(mocap__kkt_riccati *k, const stage_t *s, const store_t *o, const double *xl) {
  const int nn = s->nn, inc = 1;
  const int *off = TN_OFF(s), *par = TN_PAR(s), *wlo = TN_WLO(s), *whi = TN_WHI(s), *olo = TN_OLO(s), *ohi = TN_OHI(s);
  const double one = 1.0, mone = -1.0;
  double *dl = o->yl, *nu = o->c, *t = k->tmp + s->nlx;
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
      packed_ltsolve(rj, L2, t2);
      /* t1 -= B^T nu_j */
      dgemv_("T", &rj, &nj, &mone, B, &rj, t2, &inc, &one, t1, &inc);
      memcpy(nu + olo[a], t2, (size_t)rj * sizeof *t2);
    }
    packed_ltsolve(nj, L1, t1);
    memcpy(dl + off[a], t1, (size_t)nj * sizeof *t1);
  }
  if (s->nc > 0) memcpy(k->nusol + s->coff, nu, (size_t)s->nc * sizeof *nu);
  memcpy(k->lsol + s->goff, dl, (size_t)s->nl * sizeof *dl);
}

/* Factorises stage t (its blocks assembled, stage t-1 factorised). */
static int factor_stage(mocap__kkt_riccati *k, int t, double reg) {
  const int nb = k->nb;
  {
    stage_t *s = &k->st[t];
    for (int i = 0; i < s->nx; ++i) s->Hxx[(size_t)i * (size_t)s->nx + (size_t)i] += reg;
    for (int i = 0; i < s->nl; ++i) s->Hll[(size_t)i * (size_t)s->nl + (size_t)i] += reg;
    const int nx = s->nx, nl = s->nl, nc = s->nc, nlx = s->nlx;
    s->rho = 0.0;
    if (nl > 0 && nc > 0) {
      /* Augmented-Lagrangian regularisation of the local block: the stage's
       * equations H_ll dl + H_lx dx + A^T nu = r_l, A dl = r_c are replaced
       * by (H_ll + rho A^T A) dl + H_lx dx + A^T nu = r_l + rho A^T r_c,
       * A dl = r_c: the same solution for any rho (the added rows are rho
       * A^T times the constraint rows). It makes H_ll well conditioned when
       * some local variables have (almost) no cost of their own: the
       * position of a segment without a sensor appears only in the joint
       * constraints, so its H_ll block is the damping mu alone (1e-9), and
       * the range-space Schur complement M = A H_ll^-1 A^T then mixes
       * entries of 1/mu with O(1) ones; its solutions stopped satisfying the
       * linearised joint constraints (gaps stuck at ~3e-5 m, docs/scale.md).
       * rho scales A^T A to the largest diagonal entry of H_ll (units: those
       * of H_ll over those of A^T A; the joint rows are in metres). */
      double hmax = 0.0, amax = 0.0;
      if (s->tree) {
        /* The same, reading only A's blocks: node j's own rows meet j and its parent. */
        const int *off = TN_OFF(s), *par = TN_PAR(s), *olo = TN_OLO(s), *ohi = TN_OHI(s);
        double *c2 = k->tmp;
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
      } else {
        for (int i = 0; i < nl; ++i) {
          hmax = fmax(hmax, s->Hll[(size_t)i * (size_t)nl + (size_t)i]);
          double a2 = 0.0;
          for (int a = 0; a < nc; ++a) a2 += s->A[(size_t)i * (size_t)nc + (size_t)a] * s->A[(size_t)i * (size_t)nc + (size_t)a];
          amax = fmax(amax, a2);
        }
      }
      if (amax > 0.0 && hmax > 0.0 && isfinite(hmax)) {
        s->rho = MOCAP__RICCATI_AL_SCALE * hmax / amax;
        if (s->tree) tree_al(s, s->rho);
        else mocap__syrk_t(nl, nc, s->rho, s->A, s->Hll);
      }
    }
    if (s->tree == 2) {
      int f = factor_local_kkt(k, s);
      if (f == 2) {
        k->rank_stage = t;
        return RICCATI_RANK;
      }
      if (f) return MOCAP_SINGULAR;
    } else if (nl > 0) {
      if (s->tree ? tree_chol(s) : mocap__chol(nl, s->Hll)) return MOCAP_SINGULAR;
      /* W = L^-1 H_lx, Wb = L^-1 H_lb, T1 = W^T W */
      if (s->tree) {
        tree_solve(s, s->Hlx, nlx, TN_WLO(s), TN_WHI(s));
        if (s->has_lb) tree_solve(s, s->Hlb, nb, NULL, NULL);
        tree_syrk(s, s->Hlx, nlx, TN_WLO(s), TN_WHI(s), k->T1);
      } else {
        trsm_runs(nl, s->Hll, 0, nlx, s->wlo, s->Hlx);
        if (s->has_lb) mocap__trsm_lln(nl, nb, s->Hll, s->Hlb);
        syrk_panels(nl, 0, nlx, s->wlo, s->Hlx, k->T1);
      }
      scatter_sym(s, k->T1, -1.0);
      if (s->has_lb) {
        memset(k->T1, 0, (size_t)nlx * (size_t)nb * sizeof *k->T1);
        mocap__gemm_tn(nlx, nb, nl, 1.0, s->Hlx, s->Hlb, k->T1);
        scatter_rows(s, k->T1, nb, -1.0);
        if (!k->recompute) mocap__syrk_t(nb, nl, -1.0, s->Hlb, k->Hbb);
      }
      if (nc > 0) {
        if (s->tree) {
          /* V = A^T from A's blocks (node j's own rows meet j and its parent). */
          const int *off = TN_OFF(s), *par = TN_PAR(s), *olo = TN_OLO(s), *ohi = TN_OHI(s);
          memset(s->V, 0, (size_t)nl * (size_t)nc * sizeof *s->V);
          for (int a = 0; a < s->nn; ++a)
            for (int side = 0; side < 2; ++side) {
              const int q = side ? par[a] : a;
              if (q < 0) continue;
              for (int r = olo[a]; r < ohi[a]; ++r)
                for (int i = off[q]; i < off[q + 1]; ++i)
                  s->V[(size_t)r * (size_t)nl + (size_t)i] = s->A[(size_t)i * (size_t)nc + (size_t)r];
            }
        } else {
          for (int a = 0; a < nc; ++a)
            for (int b = 0; b < nl; ++b) s->V[(size_t)a * (size_t)nl + (size_t)b] = s->A[(size_t)b * (size_t)nc + (size_t)a];
        }
        /* Z = L_M^-1 V^T W (nc x nlx), Zb = L_M^-1 V^T Wb. */
        double *Z = k->T2, *Zb = k->T2 + (size_t)nc * (size_t)nlx;
        if (s->tree) {
          tree_solve(s, s->V, nc, TN_VLO(s), TN_VHI(s));
          tree_syrk(s, s->V, nc, TN_VLO(s), TN_VHI(s), s->M);
          if (mocap__chol(nc, s->M)) return MOCAP_SINGULAR;
          tree_gemm(s, s->V, s->Hlx, Z);
        } else {
          mocap__trsm_lln(nl, nc, s->Hll, s->V);
          memset(s->M, 0, (size_t)nc * (size_t)nc * sizeof *s->M);
          mocap__syrk_t(nc, nl, 1.0, s->V, s->M);
          if (mocap__chol(nc, s->M)) return MOCAP_SINGULAR;
          memset(Z, 0, (size_t)nc * (size_t)nlx * sizeof *Z);
          mocap__gemm_tn(nc, nlx, nl, 1.0, s->V, s->Hlx, Z);
        }
        mocap__trsm_lln(nc, nlx, s->M, Z);
        memset(k->T1, 0, (size_t)nlx * (size_t)nlx * sizeof *k->T1);
        mocap__syrk_t(nlx, nc, 1.0, Z, k->T1);
        scatter_sym(s, k->T1, 1.0);
        if (s->has_lb) {
          memset(Zb, 0, (size_t)nc * (size_t)nb * sizeof *Zb);
          mocap__gemm_tn(nc, nb, nl, 1.0, s->V, s->Hlb, Zb);
          mocap__trsm_lln(nc, nb, s->M, Zb);
          memset(k->T1, 0, (size_t)nlx * (size_t)nb * sizeof *k->T1);
          mocap__gemm_tn(nlx, nb, nc, 1.0, Z, Zb, k->T1);
          scatter_rows(s, k->T1, nb, 1.0);
          if (!k->recompute) mocap__syrk_t(nb, nc, 1.0, Zb, k->Hbb);
        }
      }
    }
    if (t > 0) {
      /* [E U]^T [E U] of the previous stage: the border -= E^T E,
       * F_t -= U^T E and D_t -= U^T U. U's column c is zero above row
       * clo[c], non-decreasing in c, so row panels [r0, r1) between distinct
       * clo meet only a prefix of the columns: one symmetric rank-k update
       * per panel, the last (all columns) first, overwriting T. */
      const stage_t *pv = &k->st[t - 1];
      const int n2 = nx + nb, kk = pv->nx;
      double *T = k->T3;
      if (n2 > 0 && kk > 0) {
        syrk_panels(kk, nb, nx, pv->clo, pv->Hxb, T);
        for (int j = 0; j < nb && !k->recompute; ++j)
          for (int i = j; i < nb; ++i) k->Hbb[(size_t)j * (size_t)nb + (size_t)i] -= T[(size_t)j * (size_t)n2 + (size_t)i];
        for (int j = 0; j < nb; ++j)
          for (int i = 0; i < nx; ++i) s->Hxb[(size_t)j * (size_t)nx + (size_t)i] -= T[(size_t)j * (size_t)n2 + (size_t)(nb + i)];
        for (int j = 0; j < nx; ++j)
          for (int i = j; i < nx; ++i)
            s->Hxx[(size_t)j * (size_t)nx + (size_t)i] -= T[(size_t)(nb + j) * (size_t)n2 + (size_t)(nb + i)];
      }
    }
    {
      /* D_t's Cholesky. A pivot that fails (a direction of x_t the costs
       * barely fix: the drift of a long recording's positions and
       * velocities) is met by damping this stage alone: D_t + delta I with
       * delta raised a hundredfold from 100 reg (at least 1e-12) until the
       * factorisation succeeds, up to MOCAP_GN_MAX_DAMPING; only then does
       * the factorisation fail and the solver raise the damping of every
       * stage. A per-stage damping is still a Levenberg step, with a
       * diagonal scaling that differs by stage; it spares the
       * re-factorisation of the whole recording that a global raise costs
       * (a chunked one with it) and leaves the other stages' curvature alone.
       * D_t's lower triangle is kept in T3 (free after the Schur update) for
       * the retry; a chunk's re-factorisation meets the same pivots and
       * repeats the same retries. */
      double *Dk = k->T3;
      for (int j = 0; j < nx; ++j)
        memcpy(Dk + (size_t)j * (size_t)nx + j, s->Hxx + (size_t)j * (size_t)nx + j, (size_t)(nx - j) * sizeof *Dk);
      double delta = 0.0;
      while (mocap__chol(nx, s->Hxx)) {
        delta = delta > 0.0 ? 100.0 * delta : fmax(100.0 * reg, 1e-12);
        if (delta > MOCAP_GN_MAX_DAMPING) return MOCAP_SINGULAR;
        for (int j = 0; j < nx; ++j) {
          memcpy(s->Hxx + (size_t)j * (size_t)nx + j, Dk + (size_t)j * (size_t)nx + j, (size_t)(nx - j) * sizeof *Dk);
          s->Hxx[(size_t)j * (size_t)nx + j] += delta;
        }
      }
      if (delta > 0.0 && !k->recompute) {
        k->stage_damped++;
        k->stage_damping_max = fmax(k->stage_damping_max, delta);
      }
    }
    {
      /* C_t by its column ranges, for the backward sweep (U_t x = L_t^-1 C_t x). */
      double *cc = store_of(k, t).Cc;
      for (int j = 0; j < s->nxn; ++j) {
        int lo = s->clo[j], n = s->chi[j] - lo;
        memcpy(cc, s->C + (size_t)j * (size_t)nx + (size_t)lo, (size_t)n * sizeof *cc);
        cc += n;
      }
    }
    /* [E_t | U_t] = L_t^-1 [F_t | C_t], skipping the zero rows. */
    trsm_runs(nx, s->Hxx, nb, s->nxn, s->clo, s->Hxb);
    if (t == k->S - 1 && !k->recompute) mocap__syrk_t(nb, nx, -1.0, s->Hxb, k->Hbb); /* the last E^T E */
  }
  return MOCAP_OK;
}

/* The products with a matrix M (leading dimension nl) whose node a's rows
 * [off[a], off[a+1]) meet only the columns [lo[a], hi[a]): trans != 0:
 * y[cols] += M^T x (x over the rows), else y[rows] += M x (x over the
 * columns), one gemv per node on its range. */
static void node_gemv(int trans, int nn, const int *off, const int *lo, const int *hi, const double *M, int nl,
                      const double *x, double *y) {
  const double one = 1.0;
  const int inc = 1;
  for (int a = 0; a < nn; ++a) {
    int nj = off[a + 1] - off[a], r = hi[a] - lo[a];
    if (r <= 0) continue;
    const double *Ma = M + (size_t)lo[a] * (size_t)nl + (size_t)off[a];
    if (trans) dgemv_("T", &nj, &r, &one, Ma, &nl, x + off[a], &inc, &one, y + lo[a], &inc);
    else dgemv_("N", &nj, &r, &one, Ma, &nl, x + lo[a], &inc, &one, y + off[a], &inc);
  }
}

/* fwd_stage's local part for a tree stage: the same operations node by node
 * on the ranges (tree_solve's structure): r_l + rho A^T r_c, y_l = L^-1 r_l,
 * r_x[lx] -= W^T y_l, z = L_M^-1 (V^T y_l + c), r_x[lx] += W^T V L_M^-T z. */
static void fwd_local_tree(mocap__kkt_riccati *k, stage_t *s, double *gbf) {
  const int nb = k->nb, nn = s->nn, nl = s->nl, nc = s->nc, nlx = s->nlx, inc = 1;
  const int *off = TN_OFF(s), *par = TN_PAR(s), *wlo = TN_WLO(s), *whi = TN_WHI(s), *vlo = TN_VLO(s), *vhi = TN_VHI(s),
            *olo = TN_OLO(s), *ohi = TN_OHI(s);
  const double one = 1.0, mone = -1.0, mrho = -s->rho;
  double *gl = s->gl;
  if (nc > 0 && s->rho > 0.0)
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
  for (int a = 0; a < nn; ++a) {
    int nj = off[a + 1] - off[a];
    dtrsv_("L", "N", "N", &nj, s->Hll + (size_t)off[a] * (size_t)nl + (size_t)off[a], &nl, gl + off[a], &inc);
    if (par[a] < 0) continue;
    int np = off[par[a] + 1] - off[par[a]];
    dgemv_("N", &np, &nj, &mone, s->Hll + (size_t)off[a] * (size_t)nl + (size_t)off[par[a]], &nl, gl + off[a], &inc, &one,
           gl + off[par[a]], &inc);
  }
  double *u = k->tmp; /* nlx (or nb) values */
  memset(u, 0, (size_t)(nlx > nb ? nlx : nb) * sizeof *u);
  node_gemv(1, nn, off, wlo, whi, s->Hlx, nl, gl, u);
  for (int i = 0; i < nlx; ++i) s->gx[s->lxmap[i]] -= u[i];
  if (s->has_lb && gbf) mocap__gemv(nl, nb, -1.0, s->Hlb, gl, gbf, 1);
  if (nc == 0) return;
  double *w1 = k->tmp + (nlx > nb ? nlx : nb), *w2 = w1 + nc;
  memcpy(w1, s->c, (size_t)nc * sizeof *w1);
  node_gemv(1, nn, off, vlo, vhi, s->V, nl, gl, w1);
  mocap__trsv(nc, s->M, w1, 0);
  mocap__trsv(nc, s->M, w1, 1);
  memset(w2, 0, (size_t)nl * sizeof *w2);
  node_gemv(0, nn, off, vlo, vhi, s->V, nl, w1, w2);
  memset(u, 0, (size_t)nlx * sizeof *u);
  node_gemv(1, nn, off, wlo, whi, s->Hlx, nl, w2, u);
  for (int i = 0; i < nlx; ++i) s->gx[s->lxmap[i]] += u[i];
  if (s->has_lb && gbf) mocap__gemv(nl, nb, 1.0, s->Hlb, w2, gbf, 1);
}

/* The forward substitution of stage t (factorised, stage t-1 done): the
 * right-hand sides (-g_x, -g_l, c) become y in place; the border's updates go
 * to gbf (not while re-factorising a chunk: they were made in the sweep). */
static void fwd_stage(mocap__kkt_riccati *k, int t) {
  const int nb = k->nb;
  stage_t *s = &k->st[t];
  const int nx = s->nx, nl = s->nl, nc = s->nc, nlx = s->nlx;
  double *gbf = k->recompute ? NULL : k->gbf;
  if (s->tree == 2) {
    fwd_local_kkt(k, s);
  } else if (s->tree) {
    fwd_local_tree(k, s, gbf);
  } else if (nl > 0) {
    /* r_l + rho A^T r_c (factor_stage; s->c holds -r_c) */
    if (nc > 0 && s->rho > 0.0) mocap__gemv(nc, nl, -s->rho, s->A, s->c, s->gl, 1);
    mocap__trsv(nl, s->Hll, s->gl, 0); /* y_l */
    /* r_x[lx] -= W^T y_l; r_b -= Wb^T y_l. */
    double *u = k->tmp; /* nlx (or nb) values */
    memset(u, 0, (size_t)(nlx > nb ? nlx : nb) * sizeof *u);
    mocap__gemv(nl, nlx, 1.0, s->Hlx, s->gl, u, 1);
    for (int i = 0; i < nlx; ++i) s->gx[s->lxmap[i]] -= u[i];
    if (s->has_lb && gbf) mocap__gemv(nl, nb, -1.0, s->Hlb, s->gl, gbf, 1);
    if (nc > 0) {
      /* z = L_M^-1 (V^T y_l + c); Z^T z = W^T V L_M^-T z. */
      double *w1 = k->tmp + (nlx > nb ? nlx : nb), *w2 = w1 + nc;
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
  }
  if (t > 0) {
    const stage_t *pv = &k->st[t - 1];
    /* r_t -= U^T y_{t-1} (U's column c is zero above row clo[c]) */
    for (int c = 0; c < nx; ++c) {
      const int lo = pv->clo[c];
      const double *u = pv->C + (size_t)c * (size_t)pv->nx;
      double acc = 0.0;
      for (int i = lo; i < pv->nx; ++i) acc += u[i] * pv->gx[i];
      s->gx[c] -= acc;
    }
  }
  mocap__trsv(nx, s->Hxx, s->gx, 0);
  if (gbf) mocap__gemv(nx, nb, -1.0, s->Hxb, s->gx, gbf, 1);
}

/* Copies what the backward sweep needs of stage t (factorised and
 * forward-substituted) to its store slot; C_t was taken by factor_stage. */
static void store_stage(mocap__kkt_riccati *k, int t) {
  const stage_t *s = &k->st[t];
  store_t o = store_of(k, t);
  const size_t nb = (size_t)k->nb, nx = (size_t)s->nx, nl = (size_t)s->nl, nc = (size_t)s->nc;
  pack_lower(s->nx, s->Hxx, o.Lx);
  memcpy(o.E, s->Hxb, nx * nb * sizeof *o.E);
  memcpy(o.y, s->gx, nx * sizeof *o.y);
  if (s->tree == 2) {
    store_local_kkt(k, s, &o);
  } else if (s->tree) {
    /* Node by node: L_jj packed, L_pj, and the rows of W and V on the
     * node's ranges (the rest of them is zero). */
    const int nn = s->nn, *off = TN_OFF(s), *par = TN_PAR(s), *wlo = TN_WLO(s), *whi = TN_WHI(s), *vlo = TN_VLO(s),
              *vhi = TN_VHI(s);
    double *ql = o.Ll, *qw = o.W, *qv = o.V;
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
  } else {
    pack_lower(s->nl, s->Hll, o.Ll);
    memcpy(o.W, s->Hlx, nl * (size_t)s->nlx * sizeof *o.W);
    memcpy(o.V, s->V, nl * nc * sizeof *o.V);
  }
  if (s->has_lb) memcpy(o.Wb, s->Hlb, nl * nb * sizeof *o.Wb);
  if (s->tree != 2) pack_lower(s->nc, s->M, o.M);
  memcpy(o.yl, s->gl, nl * sizeof *o.yl);
  memcpy(o.c, s->c, nc * sizeof *o.c);
}

/* bwd_chunk's local recovery for a tree stage (store_stage's node layout):
 * u = y_l - W x[lx] - Wb db, nu = M^-1 (V^T u + c), dl = L^-T (u - V nu),
 * the products node by node on the ranges and L^-T from the root down. */
static void bwd_local_tree(mocap__kkt_riccati *k, const stage_t *s, const store_t *o, const double *xl) {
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
    tpsv(s->nc, o->M, z, 0);
    tpsv(s->nc, o->M, z, 1);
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
    /* L_jj^T packed lower by columns: column c holds L[c..nj-1][c]. */
    for (int c = nj - 1; c >= 0; --c) {
      const double *lc = ql + (size_t)c * (size_t)nj - (size_t)c * (size_t)(c - 1) / 2;
      double v = uj[c];
      for (int i = c + 1; i < nj; ++i) v -= lc[i - c] * uj[i];
      uj[c] = v / lc[0];
    }
  }
  memcpy(k->lsol + s->goff, u, (size_t)s->nl * sizeof *u);
}

/* The backward substitution of stages t1-1 down to t0 (x_{t1} known), from
 * the store:
 *   x_t = L_t^-T (y_t - L_t^-1 C_t x_{t+1} - E_t db),
 * then their local variables and multipliers: u = y_l - W dx[lx] - Wb db;
 * nu = M^-1 (V^T u + c); dl = L^-T (u - V nu). */
static void bwd_chunk(mocap__kkt_riccati *k, int t0, int t1) {
  const int S = k->S, nb = k->nb;
  for (int t = t1 - 1; t >= t0; --t) {
    const stage_t *s = &k->st[t];
    store_t o = store_of(k, t);
    double *x = k->xsol + k->xoff[t];
    memcpy(x, o.y, (size_t)s->nx * sizeof *x);
    if (t + 1 < S && s->nxn > 0) {
      const double *xn = k->xsol + k->xoff[t + 1], *cc = o.Cc;
      double *w = k->tmp;
      memset(w, 0, (size_t)s->nx * sizeof *w);
      for (int j = 0; j < s->nxn; ++j) {
        const int lo = s->clo[j], n = s->chi[j] - lo;
        const double a = xn[j];
        for (int i = 0; i < n; ++i) w[lo + i] += cc[i] * a;
        cc += n;
      }
      tpsv(s->nx, o.Lx, w, 0);
      for (int i = 0; i < s->nx; ++i) x[i] -= w[i];
    }
    mocap__gemv(s->nx, nb, -1.0, o.E, k->db, x, 0);
    tpsv(s->nx, o.Lx, x, 1);
  }
  for (int t = t0; t < t1; ++t) {
    const stage_t *s = &k->st[t];
    const double *x = k->xsol + k->xoff[t];
    if (s->nl == 0) continue;
    store_t o = store_of(k, t);
    double *u = o.yl, *xl = k->tmp;
    for (int i = 0; i < s->nlx; ++i) xl[i] = x[s->lxmap[i]];
    if (s->tree == 2) {
      bwd_local_kkt(k, s, &o, xl);
      continue;
    }
    if (s->tree) {
      bwd_local_tree(k, s, &o, xl);
      continue;
    }
    mocap__gemv(s->nl, s->nlx, -1.0, o.W, xl, u, 0);
    if (s->has_lb) mocap__gemv(s->nl, nb, -1.0, o.Wb, k->db, u, 0);
    if (s->nc > 0) {
      double *z = o.c; /* c becomes this stage's multipliers */
      mocap__gemv(s->nl, s->nc, 1.0, o.V, u, z, 1);
      tpsv(s->nc, o.M, z, 0);
      tpsv(s->nc, o.M, z, 1);
      mocap__gemv(s->nl, s->nc, -1.0, o.V, z, u, 0);
      memcpy(k->nusol + s->coff, z, (size_t)s->nc * sizeof *z);
    }
    tpsv(s->nl, o.Ll, u, 1);
    memcpy(k->lsol + s->goff, u, (size_t)s->nl * sizeof *u);
  }
}

/* Assembles and factorises stages t0 .. t1-1 in one sweep: stage t (the
 * terms whose first stage is t also reach into stage t+1) is factorised and
 * forward-substituted while its blocks are still in cache. Stage t0 must be
 * bound and zeroed, and (t0 > 0) stage t0-1 factorised. In the main sweep
 * (not k->recompute) also the cost, the violation, |g_x|^2 + |c|^2 and the
 * assembled -g_l (for pd_norm), and the checkpoints at chunk starts. */
static int sweep(mocap__kkt_riccati *k, int t0, int t1, double *c_sum, double *v_max, double *t_fact) {
  const int S = k->S;
  int st = MOCAP_OK;
  for (int t = t0; t < t1; ++t) {
    if (t + 1 < S) {
      bind_stage(k, t + 1);
      zero_stage(k, t + 1);
    }
    for (int n = k->res_start[t]; n < k->res_start[t + 1]; ++n)
      if ((st = acc_residual(k, (size_t)k->res_order[n], c_sum))) return st;
    for (int n = k->con_start[t]; n < k->con_start[t + 1]; ++n)
      if ((st = acc_constraint(k, (size_t)k->con_order[n], v_max))) return st;
    stage_t *s = &k->st[t];
    if (!k->recompute) {
      double sq = 0.0;
      for (int i = 0; i < s->nx; ++i) sq += s->gx[i] * s->gx[i];
      for (int i = 0; i < s->nc; ++i) sq += s->c[i] * s->c[i];
      k->pd_sq += sq;
      memcpy(k->glo + s->goff, s->gl, (size_t)s->nl * sizeof *s->gl);
    }
    double tf = now_s();
    st = factor_stage(k, t, k->reg);
    if (st == MOCAP_OK) {
      fwd_stage(k, t);
      store_stage(k, t);
    }
    *t_fact += now_s() - tf;
    if (st) return st;
    if (k->chunked && !k->recompute && (t + 1) % k->K == 0 && t + 1 < S) {
      /* Checkpoint: what the recursion carries into stage t+1. */
      double *ck = k->ck + (size_t)((t + 1) / k->K - 1) * k->ckbuf;
      size_t nue = (size_t)s->nx * (size_t)(s->nxn + k->nb);
      memcpy(ck, s->Hxb, nue * sizeof *ck); /* [E | U] */
      memcpy(ck + nue, s->gx, (size_t)s->nx * sizeof *ck);
    }
  }
  return st;
}

/* Re-assembles and re-factorises chunk [t0, t1) from its checkpoint (the
 * values are those of the last factorisation). */
static int refactor_chunk(mocap__kkt_riccati *k, int t0, int t1) {
  double dummy_c = 0.0, dummy_v = 0.0, t_fact = 0.0;
  int st = MOCAP_OK;
  k->recompute = 1;
  bind_stage(k, t0);
  zero_stage(k, t0);
  if (t0 > 0) {
    /* The terms of stage t0-1 that reach into t0 (into a scratch t0-1), then
     * the checkpoint over it. */
    stage_t *pv = &k->st[t0 - 1];
    bind_stage(k, t0 - 1);
    zero_stage(k, t0 - 1);
    for (int n = k->res_start[t0 - 1]; n < k->res_start[t0] && !st; ++n)
      st = acc_residual(k, (size_t)k->res_order[n], &dummy_c);
    const double *ck = k->ck + (size_t)(t0 / k->K - 1) * k->ckbuf;
    size_t nue = (size_t)pv->nx * (size_t)(pv->nxn + k->nb);
    memcpy(pv->Hxb, ck, nue * sizeof *ck);
    memcpy(pv->gx, ck + nue, (size_t)pv->nx * sizeof *ck);
  }
  if (!st) st = sweep(k, t0, t1, &dummy_c, &dummy_v, &t_fact);
  k->recompute = 0;
  return st;
}

/* The step pass: the border solve, then the backward sweep (chunk by chunk,
 * re-factorising each but the last when chunked); the solution scattered to
 * dx and nu. */
static int solve_rhs(mocap__kkt_riccati *k, double *dx, double *nu) {
  const int S = k->S, nb = k->nb;
  if (nb > 0) {
    for (int i = 0; i < nb; ++i) k->db[i] = k->gb[i] + k->gbf[i];
    mocap__trsv(nb, k->Hbb, k->db, 0);
    mocap__trsv(nb, k->Hbb, k->db, 1);
  }
  if (!k->chunked) {
    bwd_chunk(k, 0, S);
  } else {
    int nchunks = (S + k->K - 1) / k->K;
    for (int c = nchunks - 1; c >= 0; --c) {
      int t0 = c * k->K, t1 = t0 + k->K < S ? t0 + k->K : S;
      if (c < nchunks - 1) { /* the last chunk is still in its buffers */
        int st = refactor_chunk(k, t0, t1);
        if (st) return st == RICCATI_RANK ? MOCAP_SINGULAR : st; /* not met: the sweep's operations again */
      }
      bwd_chunk(k, t0, t1);
    }
  }
  const mocap_problem *p = k->p;
  for (size_t i = 0; i < p->n_blocks; ++i) {
    const slot_t *sl = &k->slot[i];
    if (sl->kind == K_CONST) continue;
    const double *src = sl->kind == K_B ? k->db + sl->off
                        : sl->kind == K_X ? k->xsol + k->xoff[sl->stage] + sl->off
                                          : k->lsol + k->st[sl->stage].goff + sl->off;
    memcpy(dx + k->L->var_off[i], src, (size_t)sl->size * sizeof *dx);
  }
  for (size_t c = 0; c < p->n_con; ++c)
    memcpy(nu + k->L->con_off[c], k->nusol + k->st[k->con_stage[c]].coff + k->con_row[c],
           (size_t)p->con[c].n_res * sizeof *nu);
  for (size_t i = 0; i < k->L->n_var; ++i)
    if (!isfinite(dx[i])) return MOCAP_NAN;
  return MOCAP_OK;
}

/* Assembly, factorisation and forward substitution in one sweep over the
 * stages, then the border. The cost, violation and right-hand-side norms are
 * kept for mocap__kkt_riccati_pd_norm. */
int mocap__kkt_riccati_factor(mocap__kkt_riccati *k, double reg, double *cost, double *viol) {
  const int S = k->S;
  double t_fact = 0.0, t0 = now_s();
  int st = MOCAP_OK;
  double c_sum = 0.0, v_max = 0.0;
again:
  c_sum = 0.0, v_max = 0.0;
  k->factored = 0;
  k->recompute = 0;
  k->reg = reg;
  k->pd_sq = 0.0;
  k->stage_damped = 0;
  k->curv_terms = 0;
  k->stage_damping_max = 0.0;
  memset(k->Hbb, 0, (size_t)k->nb * (size_t)k->nb * sizeof *k->Hbb);
  memset(k->gb, 0, (size_t)k->nb * sizeof *k->gb);
  memset(k->gbf, 0, (size_t)k->nb * sizeof *k->gbf);
  /* Global terms first: they touch only the border. */
  for (int n = k->res_start[S]; n < k->res_start[S + 1]; ++n)
    if ((st = acc_residual(k, (size_t)k->res_order[n], &c_sum))) goto done;
  bind_stage(k, 0);
  zero_stage(k, 0);
  st = sweep(k, 0, S, &c_sum, &v_max, &t_fact);
  if (st == RICCATI_RANK) {
    /* The stage, and every stage with the same pattern, switch for good
     * (their store slots were sized for both layouts); after a few such
     * restarts all of them, so that at most a few sweeps are repeated. */
    const int *tn = k->st[k->rank_stage].tn, all = ++k->nrank > 2;
    for (int t = 0; t < S; ++t) {
      stage_t *s = &k->st[t];
      if (s->tree == 2 && (all || s->tn == tn)) {
        s->tree = 1;
        set_store_sizes(s);
      }
    }
    goto again;
  }
  if (st) goto done;
  if (!isfinite(c_sum) || !isfinite(v_max)) {
    st = MOCAP_NAN;
    goto done;
  }
  {
    double tf = now_s();
    for (int i = 0; i < k->nb; ++i) k->pd_sq += k->gb[i] * k->gb[i];
    for (int i = 0; i < k->nb; ++i) k->Hbb[(size_t)i * (size_t)k->nb + (size_t)i] += reg;
    if (k->nb > 0 && mocap__chol(k->nb, k->Hbb)) st = MOCAP_SINGULAR;
    if (st == MOCAP_OK) k->factored = 1;
    t_fact += now_s() - tf;
  }
done:
  *cost = c_sum;
  *viol = v_max;
  k->t_lin += t_fact;
  k->t_asm += now_s() - t0 - t_fact;
  return st;
}

/* The stage buffers may have been reused, so the constraint Jacobians are
 * evaluated again (at the same values; cheap next to an assembly). */
int mocap__kkt_riccati_pd_norm(const mocap__kkt_riccati *k, const double *nu, double *out) {
  if (!k->factored) return MOCAP_E_INVALID;
  const mocap_problem *p = k->p;
  double sq = k->pd_sq;
  double *gl = k->tmp, *r = k->scratch, *jmem = k->scratch + MOCAP_PROBLEM_MAX_RESIDUALS;
  double *J[MOCAP_PROBLEM_MAX_TERM_BLOCKS];
  int cols[MOCAP_PROBLEM_MAX_TERM_BLOCKS];
  for (int t = 0; t < k->S; ++t) {
    const stage_t *s = &k->st[t];
    /* g_l + A^T nu (glo holds -g_l). */
    for (int i = 0; i < s->nl; ++i) gl[i] = -k->glo[s->goff + i];
    for (int n = k->con_start[t]; n < k->con_start[t + 1]; ++n) {
      int c = k->con_order[n];
      const mocap__term *tm = &p->con[c];
      const int *bl = mocap__term_blocks(p, tm);
      if (!mocap__term_eval_free(p, tm, r, J, cols, jmem, NULL, NULL)) return MOCAP_E_INVALID;
      const double *nuc = nu + k->L->con_off[c];
      for (int i = 0; i < tm->n_blocks; ++i) {
        const slot_t *si = &k->slot[bl[i]];
        if (si->kind == K_CONST) continue;
        for (int b = 0; b < si->size; ++b) {
          double acc = 0.0;
          for (int a = 0; a < tm->n_res; ++a) acc += J[i][a * si->size + b] * nuc[a];
          gl[si->off + b] += acc;
        }
      }
    }
    for (int i = 0; i < s->nl; ++i) sq += gl[i] * gl[i];
  }
  *out = sqrt(sq);
  return isfinite(*out) ? MOCAP_OK : MOCAP_NAN;
}

void mocap__kkt_riccati_stage_damping(const mocap__kkt_riccati *k, int *stages, double *max_delta) {
  if (stages) *stages = k ? k->stage_damped : 0;
  if (max_delta) *max_delta = k ? k->stage_damping_max : 0.0;
}

size_t mocap__kkt_riccati_curvature_terms(const mocap__kkt_riccati *k) { return k ? k->curv_terms : 0; }

void mocap__kkt_riccati_set_multipliers(mocap__kkt_riccati *k, const double *nu) {
  k->curv = nu != NULL;
  if (nu) memcpy(k->nucur, nu, k->L->n_con * sizeof *nu);
}

int mocap__kkt_riccati_step(mocap__kkt_riccati *k, double *dx, double *nu) {
  if (!k->factored) return MOCAP_E_INVALID;
  double t0 = now_s();
  k->factored = 0; /* the pass consumes the right-hand sides */
  int st = solve_rhs(k, dx, nu);
  k->t_lin += now_s() - t0;
  return st;
}

int mocap__kkt_riccati_solve(mocap__kkt_riccati *k, double reg, double *dx, double *nu, double *cost, double *viol) {
  int st = mocap__kkt_riccati_factor(k, reg, cost, viol);
  return st ? st : mocap__kkt_riccati_step(k, dx, nu);
}

