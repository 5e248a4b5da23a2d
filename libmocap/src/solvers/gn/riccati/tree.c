/* tree.c: create's analysis of each stage's local blocks (riccati/
 * internal.h, docs/local_elimination.md): which stages are eliminated along
 * their kinematic tree, the postorder and the node arrays. */
#include <limits.h>
#include <stdlib.h>
#include <string.h>

#include "solvers/gn/riccati/internal.h"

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
 * the local variants work node by node on those ranges. A stage whose
 * pattern is not a forest keeps the problem's order and the dense
 * elimination. */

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
static int tree_ws_init(tree_ws *w, const ric_t *k) {
  const mocap_problem *p = k->p;
  const int S = k->n_stages;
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
    const ric_slot *s = &k->slot[i];
    w->rank[i] = -1;
    if (s->kind == RIC_L) w->lb_start[s->stage + 1]++;
    if (s->kind == RIC_X) w->xb_start[s->stage + 1]++;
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
      const ric_slot *s = &k->slot[i];
      if (s->kind == RIC_L) w->lb_list[w->lb_start[s->stage] + fl[s->stage]++] = (int)i;
      if (s->kind == RIC_X) w->xb_list[w->xb_start[s->stage] + fx[s->stage]++] = (int)i;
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

/* The pattern of stage t's local blocks into w->adj (with the blocks' sizes
 * and column weights), from the terms; returns the number of blocks. */
static int tree_pattern(const ric_t *k, tree_ws *w, int t) {
  const mocap_problem *p = k->p;
  const int l0 = w->lb_start[t], nbl = w->lb_start[t + 1] - l0;
  for (int i = 0; i < nbl; ++i) w->rank[w->lb_list[l0 + i]] = i;
  memset(w->adj, 0, (size_t)nbl * (size_t)nbl);
  for (int i = 0; i < nbl; ++i)
    w->adj[(size_t)i * (size_t)nbl + (size_t)i] = 1, w->w[i] = 0, w->sz[i] = k->slot[w->lb_list[l0 + i]].size;
  for (int pass = 0; pass < 2; ++pass) {
    const int n0 = pass ? k->con_start[t] : k->res_start[t], n1 = pass ? k->con_start[t + 1] : k->res_start[t + 1];
    for (int n = n0; n < n1; ++n) {
      const mocap__term *tm = pass ? &p->con[k->con_order[n]] : &p->res[k->res_order[n]];
      const int *bl = mocap__term_blocks(p, tm);
      int xw = 0;
      for (int i = 0; i < tm->n_blocks; ++i) {
        const ric_slot *si = &k->slot[bl[i]];
        if (si->kind == RIC_X && si->stage == t && si->lxoff >= 0) xw += si->size;
      }
      for (int i = 0; i < tm->n_blocks; ++i) {
        int a = k->slot[bl[i]].kind == RIC_L ? w->rank[bl[i]] : -1;
        if (a < 0) continue;
        w->w[a] += pass ? tm->n_res : xw;
        for (int j = 0; j < tm->n_blocks; ++j) {
          int b = k->slot[bl[j]].kind == RIC_L ? w->rank[bl[j]] : -1;
          if (b >= 0) w->adj[(size_t)a * (size_t)nbl + (size_t)b] = 1;
        }
      }
    }
  }
  return nbl;
}

/* The analysis of the pattern in w (tree_full), unless it is the cached one. */
static void tree_cached(tree_ws *w, int nbl) {
  int same = w->c_nbl == nbl && !memcmp(w->c_adj, w->adj, (size_t)nbl * (size_t)nbl) &&
             !memcmp(w->c_w, w->w, (size_t)nbl * sizeof(int)) && !memcmp(w->c_sz, w->sz, (size_t)nbl * sizeof(int));
  if (same) return;
  tree_full(w, nbl);
  w->c_nbl = nbl;
  memcpy(w->c_adj, w->adj, (size_t)nbl * (size_t)nbl);
  memcpy(w->c_w, w->w, (size_t)nbl * sizeof(int));
  memcpy(w->c_sz, w->sz, (size_t)nbl * sizeof(int));
}

/* A stage's node arrays: off[nn+1], par, wlo, whi, vlo, vhi, olo, ohi. */
typedef struct {
  int nn, *off, *par, *wlo, *whi, *vlo, *vhi, *olo, *ohi, *blo, *bhi;
} tree_nodes;

static tree_nodes nodes_at(int *arr, int nn) {
  tree_nodes n;
  n.nn = nn, n.off = arr, n.par = arr + nn + 1, n.wlo = n.par + nn, n.whi = n.wlo + nn, n.vlo = n.whi + nn;
  n.vhi = n.vlo + nn, n.olo = n.vhi + nn, n.ohi = n.olo + nn, n.blo = n.ohi + nn, n.bhi = n.blo + nn;
  return n;
}

/* The stage's local blocks in node order. */
static void layout_blocks(ric_t *k, const tree_ws *w, int t, const tree_nodes *nd) {
  const int l0 = w->lb_start[t], nbl = w->lb_start[t + 1] - l0, nn = nd->nn;
  int off = 0;
  for (int a = 0; a <= nn; ++a) nd->off[a] = -1;
  for (int i = 0; i < nbl; ++i) {
    int r = w->c_order[i], a = w->c_node[r];
    ric_slot *sl = &k->slot[w->lb_list[l0 + r]];
    if (nd->off[a] < 0) nd->off[a] = off;
    sl->off = off;
    off += sl->size;
  }
  nd->off[nn] = off;
}

/* The constraint rows by their lowest node, and each node's ranges of own
 * rows [olo, ohi) and of rows nonzero after L^-1 [vlo, vhi); 0 when a
 * constraint meets more than its lowest node and that node's parent. */
static int layout_rows(ric_t *k, tree_ws *w, int t, const tree_nodes *nd) {
  const mocap_problem *p = k->p;
  const int n0 = k->con_start[t], n1 = k->con_start[t + 1], nn = nd->nn;
  int ok = 1;
  for (int a = 0; a <= nn; ++a) w->cnt[a] = 0;
  for (int n = n0; n < n1 && ok; ++n) {
    int c = k->con_order[n];
    const mocap__term *tm = &p->con[c];
    const int *bl = mocap__term_blocks(p, tm);
    int lo = nn;
    for (int i = 0; i < tm->n_blocks; ++i)
      if (k->slot[bl[i]].kind == RIC_L && w->c_node[w->rank[bl[i]]] < lo) lo = w->c_node[w->rank[bl[i]]];
    for (int i = 0; i < tm->n_blocks; ++i)
      if (k->slot[bl[i]].kind == RIC_L) {
        int a = w->c_node[w->rank[bl[i]]];
        if (a != lo && a != nd->par[lo]) ok = 0;
      }
    k->con_row[c] = lo; /* for now: the node */
    w->cnt[lo + 1] += tm->n_res;
  }
  if (!ok) return 0;
  for (int a = 0; a < nn; ++a) w->cnt[a + 1] += w->cnt[a];
  for (int a = 0; a < nn; ++a) nd->olo[a] = w->cnt[a], nd->ohi[a] = w->cnt[a + 1];
  for (int n = n0; n < n1; ++n) {
    int c = k->con_order[n], a = k->con_row[c];
    k->con_row[c] = w->cnt[a];
    w->cnt[a] += p->con[c].n_res;
  }
  for (int a = 0; a < nn; ++a) {
    if (nd->olo[a] == nd->ohi[a]) continue;
    for (int b = a; b >= 0; b = nd->par[b]) {
      if (nd->olo[a] < nd->vlo[b]) nd->vlo[b] = nd->olo[a];
      if (nd->ohi[a] > nd->vhi[b]) nd->vhi[b] = nd->ohi[a];
    }
  }
  return 1;
}

/* The compressed H_lx columns by the lowest node they meet, then each node's
 * range of columns nonzero after L^-1 [wlo, whi). */
static void layout_columns(ric_t *k, tree_ws *w, int t, const tree_nodes *nd) {
  const mocap_problem *p = k->p;
  const int x0 = w->xb_start[t], x1 = w->xb_start[t + 1], nn = nd->nn;
  for (int i = x0; i < x1; ++i) w->key[w->xb_list[i]] = nn;
  for (int n = k->res_start[t]; n < k->res_start[t + 1]; ++n) {
    const mocap__term *tm = &p->res[k->res_order[n]];
    const int *bl = mocap__term_blocks(p, tm);
    int lo = nn;
    for (int i = 0; i < tm->n_blocks; ++i)
      if (k->slot[bl[i]].kind == RIC_L && k->slot[bl[i]].stage == t && w->c_node[w->rank[bl[i]]] < lo)
        lo = w->c_node[w->rank[bl[i]]];
    for (int i = 0; i < tm->n_blocks; ++i) {
      const ric_slot *si = &k->slot[bl[i]];
      if (si->kind == RIC_X && si->stage == t && si->lxoff >= 0 && lo < w->key[bl[i]]) w->key[bl[i]] = lo;
    }
  }
  for (int a = 0; a <= nn; ++a) w->cnt[a] = 0;
  for (int i = x0; i < x1; ++i)
    if (k->slot[w->xb_list[i]].lxoff >= 0) w->cnt[w->key[w->xb_list[i]] + 1] += k->slot[w->xb_list[i]].size;
  for (int a = 0; a < nn; ++a) w->cnt[a + 1] += w->cnt[a];
  for (int i = x0; i < x1; ++i) {
    ric_slot *sl = &k->slot[w->xb_list[i]];
    if (sl->lxoff < 0) continue;
    sl->lxoff = w->cnt[w->key[w->xb_list[i]]];
    w->cnt[w->key[w->xb_list[i]]] += sl->size;
  }
  for (int n = k->res_start[t]; n < k->res_start[t + 1]; ++n) {
    const mocap__term *tm = &p->res[k->res_order[n]];
    const int *bl = mocap__term_blocks(p, tm);
    for (int i = 0; i < tm->n_blocks; ++i) {
      const ric_slot *si = &k->slot[bl[i]];
      if (si->kind != RIC_X || si->stage != t || si->lxoff < 0) continue;
      for (int j = 0; j < tm->n_blocks; ++j) {
        const ric_slot *sj = &k->slot[bl[j]];
        if (sj->kind != RIC_L || sj->stage != t) continue;
        for (int b = w->c_node[w->rank[bl[j]]]; b >= 0; b = nd->par[b]) {
          if (si->lxoff < nd->wlo[b]) nd->wlo[b] = si->lxoff;
          if (si->lxoff + si->size > nd->whi[b]) nd->whi[b] = si->lxoff + si->size;
        }
      }
    }
  }
  /* The border columns of H_lb (in the border's order) each node's subtree
   * meets: a range, from the first to the last (the KKT tree carries them
   * as it carries the compressed columns, local_kkt.c). */
  for (int n = k->res_start[t]; n < k->res_start[t + 1]; ++n) {
    const mocap__term *tm = &p->res[k->res_order[n]];
    const int *bl = mocap__term_blocks(p, tm);
    for (int i = 0; i < tm->n_blocks; ++i) {
      const ric_slot *si = &k->slot[bl[i]];
      if (si->kind != RIC_B) continue;
      for (int j = 0; j < tm->n_blocks; ++j) {
        const ric_slot *sj = &k->slot[bl[j]];
        if (sj->kind != RIC_L || sj->stage != t) continue;
        for (int b = w->c_node[w->rank[bl[j]]]; b >= 0; b = nd->par[b]) {
          if (si->off < nd->blo[b]) nd->blo[b] = si->off;
          if (si->off + si->size > nd->bhi[b]) nd->bhi[b] = si->off + si->size;
        }
      }
    }
  }
  for (int a = 0; a < nn; ++a) {
    if (nd->wlo[a] >= nd->whi[a]) nd->wlo[a] = nd->whi[a] = 0;
    if (nd->vlo[a] >= nd->vhi[a]) nd->vlo[a] = nd->vhi[a] = 0;
    if (nd->blo[a] >= nd->bhi[a]) nd->blo[a] = nd->bhi[a] = 0;
  }
}

/* Whether the tree's local elimination needs fewer flops than the dense one
 * (their shared parts left out; docs/local_elimination.md). (choice) Flops
 * alone decide, no processor's rates: on the bodies the tree needs a few
 * tenths of the dense flops at most, far from the break-even, where both
 * would take about as long anyway. */
static int tree_pays(const ric_stage *s, const tree_nodes *nd) {
  const double nl = s->nl, nc = s->nc, nlx = s->nlx;
  const double fd =
      nl * nl * nl / 3 + nl * nl * nlx + nl * nlx * nlx + 2 * nl * nl * nc + nl * nc * nc + 2 * nl * nc * nlx;
  double ft = 0.0;
  for (int a = 0; a < nd->nn; ++a) {
    const double nj = nd->off[a + 1] - nd->off[a],
                 np = nd->par[a] >= 0 ? nd->off[nd->par[a] + 1] - nd->off[nd->par[a]] : 0;
    const double wr = nd->whi[a] - nd->wlo[a], vr = nd->vhi[a] - nd->vlo[a], rr = nd->ohi[a] - nd->olo[a];
    ft += nj * nj * nj / 3 + np * nj * nj + np * np * nj + rr * (nj + np) * (nj + np) +
          (wr + vr) * (nj * nj + 2 * np * nj) + nj * (wr + vr) * (wr + vr);
  }
  return ft < fd;
}

/* Analyses stage t and, when its pattern is a forest (and, in AUTO, the tree
 * pays), lays out its local blocks, constraint rows and compressed H_lx
 * columns along it and records the node arrays (s->variant, s->nn, s->tno).
 * Returns 0 when out of memory. */
static int tree_stage(ric_t *k, tree_ws *w, int t, mocap__riccati_local mode) {
  const mocap_problem *p = k->p;
  ric_stage *s = &k->stage[t];
  const int l0 = w->lb_start[t], nbl = w->lb_start[t + 1] - l0;
  s->variant = RIC_DENSE;
  if (nbl < 2 || (s->nc == 0 && s->nlx == 0)) return 1;
  tree_cached(w, tree_pattern(k, w, t));
  int ok = w->c_ok, reserved = 0;
  const int nn = w->c_nn;
  const size_t need = 10 * (size_t)nn + 1;
  tree_nodes nd;
  if (ok) {
    long o = tree_push(w, NULL, need); /* reserve; filled below */
    if (o < 0) return 0;
    s->tno = (size_t)o;
    reserved = 1;
    nd = nodes_at(w->tn + s->tno, nn);
    memcpy(nd.par, w->c_par, (size_t)nn * sizeof(int));
    for (int a = 0; a < nn; ++a)
      nd.wlo[a] = nd.vlo[a] = nd.olo[a] = nd.blo[a] = INT_MAX, nd.whi[a] = nd.vhi[a] = nd.ohi[a] = nd.bhi[a] = 0;
    layout_blocks(k, w, t, &nd);
    ok = layout_rows(k, w, t, &nd);
  }
  if (ok) {
    layout_columns(k, w, t, &nd);
    if (mode == MOCAP__RICCATI_LOCAL_AUTO && !tree_pays(s, &nd)) ok = 0;
  }
  if (ok) {
    /* Share the node arrays with the previous stage when equal. */
    const ric_stage *pv = t > 0 ? &k->stage[t - 1] : NULL;
    if (pv && pv->variant != RIC_DENSE && pv->nn == nn && !memcmp(w->tn + pv->tno, nd.off, need * sizeof(int))) {
      w->tlen -= need;
      s->tno = pv->tno;
    }
    s->variant = RIC_TREE_RS;
    s->nn = nn;
    if (mode != MOCAP__RICCATI_LOCAL_TREE_RS && s->nc > 0) {
      /* The KKT tree elimination (local_kkt.c) needs at most as many own
       * constraint rows per node as the node has coordinates. */
      int kkt = 1;
      for (int a = 0; a < nn && kkt; ++a) kkt = nd.ohi[a] - nd.olo[a] <= nd.off[a + 1] - nd.off[a];
      if (kkt) s->variant = RIC_TREE_KKT;
    }
  } else {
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

int mocap__ric_tree_analyse(ric_t *k, mocap__riccati_local mode) {
  tree_ws tw;
  int okw = tree_ws_init(&tw, k);
  for (int t = 0; t < k->n_stages && okw; ++t) okw = tree_stage(k, &tw, t, mode);
  if (okw) {
    k->node_pool = tw.tn, k->node_len = tw.tlen, tw.tn = NULL;
    for (int t = 0; t < k->n_stages; ++t)
      if (k->stage[t].variant != RIC_DENSE) k->stage[t].tn = k->node_pool + k->stage[t].tno, k->ntree++;
  }
  tree_ws_free(&tw);
  return okw ? MOCAP_OK : MOCAP_E_NOMEM;
}
