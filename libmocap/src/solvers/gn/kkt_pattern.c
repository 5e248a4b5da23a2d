/* kkt_pattern.c: the CHOLMOD back end's symbolic part (kkt_cholmod.h): the
 * pattern of K, the map from every term's block (pair) to its place in K's
 * value array, the fill-reducing ordering and the symbolic analysis, all
 * once, at create. The layout of K is described in kkt_cholmod.c. */
#include <limits.h>
#include <stdlib.h>
#include <string.h>

#include "core/util.h"
#include "solvers/gn/kkt_cholmod.h"

/* ---- pattern construction ---- */

static int cmp_int(const void *a, const void *b) {
  int x = *(const int *)a, y = *(const int *)b;
  return (x > y) - (x < y);
}

/* Neighbour lists of the free blocks: for block b, the distinct free blocks a
 * with var_off(a) < var_off(b) that share a residual term with it, sorted by
 * index (which sorts them by offset, as the layout numbers blocks in order). */
typedef struct nbr_lists {
  size_t *at;   /* n_blocks + 1 */
  int *idx;
  int *pre;     /* per entry: tangent rows of the entries before it */
  int *len;     /* unique count per block */
  int *tot;     /* per block: tangent rows of all its entries */
} nbr_lists;

static void nbr_free(nbr_lists *N) {
  void *bufs[] = {N->at, N->idx, N->pre, N->len, N->tot};
  for (size_t i = 0; i < sizeof bufs / sizeof *bufs; ++i) mocap__free(bufs[i]);
}

/* Every pair (b, a) of free blocks in a term (residuals, and the constraint
 * terms too: their curvature joins H) with var_off(a) < var_off(b): counted
 * into N->at[b + 1] (fill NULL), or a appended to b's list at fill[b]. */
static void nbr_pairs(const mocap_problem *p, const mocap__layout *L, nbr_lists *N, size_t *fill) {
  for (size_t t = 0; t < p->n_res + p->n_con; ++t) {
    const mocap__term *T = mocap__term_at(p, t);
    const int *bl = mocap__term_blocks(p, T);
    for (int i = 0; i < T->n_blocks; ++i) {
      if (L->var_off[bl[i]] < 0) continue;
      for (int j = 0; j < T->n_blocks; ++j) {
        if (L->var_off[bl[j]] < 0 || L->var_off[bl[j]] >= L->var_off[bl[i]]) continue;
        if (fill) N->idx[fill[bl[i]]++] = bl[j];
        else N->at[bl[i] + 1]++;
      }
    }
  }
}

static int nbr_build(const mocap_problem *p, const mocap__layout *L, nbr_lists *N) {
  size_t nb = p->n_blocks;
  N->at = mocap__calloc(nb + 1, sizeof *N->at);
  N->len = mocap__calloc(nb ? nb : 1, sizeof *N->len);
  N->tot = mocap__calloc(nb ? nb : 1, sizeof *N->tot);
  N->idx = N->pre = NULL;
  if (!N->at || !N->len || !N->tot) return MOCAP_E_NOMEM;
  nbr_pairs(p, L, N, NULL);
  for (size_t b = 0; b < nb; ++b) N->at[b + 1] += N->at[b];
  N->idx = mocap__malloc((N->at[nb] ? N->at[nb] : 1) * sizeof *N->idx);
  N->pre = mocap__malloc((N->at[nb] ? N->at[nb] : 1) * sizeof *N->pre);
  size_t *fill = mocap__malloc((nb ? nb : 1) * sizeof *fill);
  if (!N->idx || !N->pre || !fill) {
    mocap__free(fill);
    return MOCAP_E_NOMEM;
  }
  memcpy(fill, N->at, nb * sizeof *fill);
  nbr_pairs(p, L, N, fill);
  mocap__free(fill);
  for (size_t b = 0; b < nb; ++b) {
    int *v = N->idx + N->at[b];
    size_t m = N->at[b + 1] - N->at[b], u = 0;
    if (m > 1) qsort(v, m, sizeof *v, cmp_int);
    for (size_t k = 0; k < m; ++k)
      if (u == 0 || v[u - 1] != v[k]) v[u++] = v[k];
    N->len[b] = (int)u;
    int *pre = N->pre + N->at[b], rows = 0;
    for (size_t k = 0; k < u; ++k) {
      pre[k] = rows;
      rows += p->blocks[v[k]].tsize;
    }
    N->tot[b] = rows;
  }
  return MOCAP_OK;
}

/* Position of block a in the columns of block b (a in b's list, or a == b:
 * b's own rows come after all its neighbours'). Binary search, as a global
 * block (a bias, say) can neighbour every stage. */
static int nbr_rowpos(const nbr_lists *N, int a, int b) {
  if (a == b) return N->tot[b];
  const int *v = N->idx + N->at[b];
  int lo = 0, hi = N->len[b] - 1;
  while (lo < hi) {
    int mid = (lo + hi) / 2;
    if (v[mid] < a)
      lo = mid + 1;
    else
      hi = mid;
  }
  return N->pre[N->at[b] + (size_t)lo];
}

/* The fill-reducing ordering P (CHOLMOD's default choice: AMD, or METIS when
 * AMD fills in badly; postordered) is applied once here, to the pattern:
 * Kperm = P K P^T is built explicitly with a map from K's entries to its own,
 * and analysed again in the natural ordering. cholmod_factorize of an upper
 * triangular matrix in a non-natural ordering otherwise transposes (and
 * allocates) it twice on every call, a sizeable part of a solve
 * (docs/solver.md); in the natural ordering it factorises Kperm in place. */
static int kkt_analyze(mocap__kkt_cholmod *k) {
  cholmod_common *cc = &k->cc;
  size_t n = k->n, nnz = (size_t)k->Kp[n];
  cholmod_factor *F0 = cholmod_analyze(k->K, cc);
  if (!F0) return cc->status == CHOLMOD_OUT_OF_MEMORY ? MOCAP_E_NOMEM : MOCAP_E_INVALID;
  k->pinv = mocap__malloc(n * sizeof *k->pinv);
  k->newpos = mocap__malloc((nnz ? nnz : 1) * sizeof *k->newpos);
  int *cnt = mocap__calloc(n + 1, sizeof *cnt);
  int *R = mocap__malloc((nnz ? nnz : 1) * sizeof *R), *C = mocap__malloc((nnz ? nnz : 1) * sizeof *C);
  int *byrow = mocap__malloc((nnz ? nnz : 1) * sizeof *byrow);
  k->Kperm = cholmod_allocate_sparse(n, n, nnz, 1, 1, 1, CHOLMOD_REAL, cc);
  int ok = k->pinv && k->newpos && cnt && R && C && byrow && k->Kperm;
  if (ok) {
    const int *perm = F0->Perm;
    for (size_t i = 0; i < n; ++i) k->pinv[perm[i]] = (int)i;
    const int *Kp = k->Kp, *Ki = k->K->i, *pinv = k->pinv;
    /* Entry q = (i, j) of K goes to (R, C) = (min, max)(pinv i, pinv j). A
     * counting sort by R, then a stable one by C, leaves every column of
     * Kperm with sorted rows. */
    for (size_t j = 0; j < n; ++j)
      for (int q = Kp[j]; q < Kp[j + 1]; ++q) {
        int u = pinv[Ki[q]], v = pinv[j];
        R[q] = u < v ? u : v;
        C[q] = u < v ? v : u;
        cnt[R[q] + 1]++;
      }
    for (size_t i = 0; i < n; ++i) cnt[i + 1] += cnt[i];
    for (size_t q = 0; q < nnz; ++q) byrow[cnt[R[q]]++] = (int)q;
    int *Pp = k->Kperm->p, *Pi = k->Kperm->i;
    memset(Pp, 0, (n + 1) * sizeof *Pp);
    for (size_t q = 0; q < nnz; ++q) Pp[C[q] + 1]++;
    for (size_t i = 0; i < n; ++i) Pp[i + 1] += Pp[i];
    memcpy(cnt, Pp, n * sizeof *cnt); /* next free slot per column */
    for (size_t e = 0; e < nnz; ++e) {
      int q = byrow[e], at = cnt[C[q]]++;
      Pi[at] = R[q];
      k->newpos[q] = at;
    }
  }
  cholmod_free_factor(&F0, cc);
  mocap__free(cnt);
  mocap__free(R);
  mocap__free(C);
  mocap__free(byrow);
  if (!ok) return MOCAP_E_NOMEM;

  /* Analyse Kperm in its own (natural) order. */
  int nm = cc->nmethods, ord = cc->method[0].ordering, post = cc->postorder;
  cc->nmethods = 1;
  cc->method[0].ordering = CHOLMOD_NATURAL;
  cc->postorder = 0;
  k->F = cholmod_analyze(k->Kperm, cc);
  cc->nmethods = nm;
  cc->method[0].ordering = ord;
  cc->postorder = post;
  if (!k->F) return cc->status == CHOLMOD_OUT_OF_MEMORY ? MOCAP_E_NOMEM : MOCAP_E_INVALID;
  if (k->F->ordering != CHOLMOD_NATURAL) return MOCAP_E_INVALID;
  return MOCAP_OK;
}

/* The entries of K (the upper triangle's pattern, columns of the variables'
 * neighbour lists and of the constraint rows), in size_t so that an overflow
 * of CHOLMOD's int can be detected; and the per-term map sizes. */
static size_t kkt_counts(const mocap__kkt_cholmod *k, const nbr_lists *N, size_t *max_res, size_t *max_J,
                         size_t *res_map_n, size_t *con_map_n) {
  const mocap_problem *p = k->p;
  const mocap__layout *L = k->L;
  size_t nnz = 0;
  for (size_t b = 0; b < p->n_blocks; ++b) {
    if (L->var_off[b] < 0) continue;
    size_t s = (size_t)N->tot[b], ts = (size_t)p->blocks[b].tsize;
    nnz += ts * s + ts * (ts + 1) / 2;
  }
  for (size_t t = 0; t < p->n_con; ++t) {
    const mocap__term *T = &p->con[t];
    const int *bl = mocap__term_blocks(p, T);
    size_t s = 0;
    for (int i = 0; i < T->n_blocks; ++i)
      if (L->var_off[bl[i]] >= 0) s += (size_t)p->blocks[bl[i]].tsize;
    nnz += (size_t)T->n_res * (s + 1);
  }
  *max_res = *max_J = 1;
  *res_map_n = *con_map_n = 0;
  for (size_t t = 0; t < p->n_res + p->n_con; ++t) {
    const mocap__term *T = mocap__term_at(p, t);
    const int *bl = mocap__term_blocks(p, T);
    size_t ts = 0;
    for (int i = 0; i < T->n_blocks; ++i) ts += (size_t)p->blocks[bl[i]].tsize;
    if ((size_t)T->n_res > *max_res) *max_res = (size_t)T->n_res;
    if ((size_t)T->n_res * ts > *max_J) *max_J = (size_t)T->n_res * ts;
    *res_map_n += (size_t)T->n_blocks * (size_t)T->n_blocks;
    if (t >= p->n_res) *con_map_n += (size_t)T->n_blocks;
  }
  return nnz;
}

/* The residual terms' block-pair maps, then the constraint terms' (their
 * curvature joins H through them). */
static void kkt_res_maps(mocap__kkt_cholmod *k, const nbr_lists *N) {
  const mocap_problem *p = k->p;
  size_t rm = 0;
  for (size_t t = 0; t < p->n_res + p->n_con; ++t) {
    const mocap__term *T = mocap__term_at(p, t);
    const int *bl = mocap__term_blocks(p, T);
    int nb = T->n_blocks;
    k->res_map_at[t] = rm;
    for (int i = 0; i < nb; ++i)
      for (int j = 0; j < nb; ++j) {
        int oi = k->L->var_off[bl[i]], oj = k->L->var_off[bl[j]];
        k->res_map[rm + (size_t)i * (size_t)nb + (size_t)j] =
            (oi >= 0 && oj >= 0 && oi <= oj) ? nbr_rowpos(N, bl[i], bl[j]) : -1;
      }
    rm += (size_t)nb * (size_t)nb;
  }
}

/* Fills K's pattern: variable columns, then constraint columns; and the
 * constraint terms' maps. */
static void kkt_fill_pattern(mocap__kkt_cholmod *k, const nbr_lists *N) {
  const mocap_problem *p = k->p;
  const mocap__layout *L = k->L;
  int *Kp = k->K->p, *Ki = k->K->i;
  size_t pos = 0;
  for (size_t b = 0; b < p->n_blocks; ++b) {
    if (L->var_off[b] < 0) continue;
    int off = L->var_off[b], ts = p->blocks[b].tsize;
    for (int c = 0; c < ts; ++c) {
      Kp[off + c] = (int)pos;
      for (int q = 0; q < N->len[b]; ++q) {
        int a = N->idx[N->at[b] + (size_t)q];
        for (int r = 0; r < p->blocks[a].tsize; ++r) Ki[pos++] = L->var_off[a] + r;
      }
      for (int r = 0; r <= c; ++r) Ki[pos++] = off + r;
    }
  }
  /* Sorted free blocks of a constraint term, for its columns' rows. */
  int sorted[MOCAP_PROBLEM_MAX_TERM_BLOCKS];
  size_t cm = 0;
  for (size_t t = 0; t < p->n_con; ++t) {
    const mocap__term *T = &p->con[t];
    const int *bl = mocap__term_blocks(p, T);
    int m = 0;
    for (int i = 0; i < T->n_blocks; ++i)
      if (L->var_off[bl[i]] >= 0) sorted[m++] = bl[i];
    qsort(sorted, (size_t)m, sizeof *sorted, cmp_int);
    k->con_map_at[t] = cm;
    for (int i = 0; i < T->n_blocks; ++i) {
      int rp = -1;
      if (L->var_off[bl[i]] >= 0) {
        rp = 0;
        for (int q = 0; q < m && sorted[q] < bl[i]; ++q) rp += p->blocks[sorted[q]].tsize;
      }
      k->con_map[cm++] = rp;
    }
    for (int row = 0; row < T->n_res; ++row) {
      size_t col = k->n_var + L->con_off[t] + (size_t)row;
      Kp[col] = (int)pos;
      for (int q = 0; q < m; ++q)
        for (int r = 0; r < p->blocks[sorted[q]].tsize; ++r) Ki[pos++] = L->var_off[sorted[q]] + r;
      Ki[pos++] = (int)col;
    }
  }
  Kp[k->n] = (int)pos;
}

int mocap__kkt_symbolic(mocap__kkt_cholmod *k) {
  const mocap_problem *p = k->p;
  nbr_lists N = {0};
  int st = nbr_build(p, k->L, &N);
  size_t max_res, max_J, res_map_n, con_map_n;
  const size_t nnz = st ? 0 : kkt_counts(k, &N, &max_res, &max_J, &res_map_n, &con_map_n);
  if (st == MOCAP_OK && nnz >= (size_t)INT_MAX) st = MOCAP_E_NOMEM;
  if (st) {
    nbr_free(&N);
    return st;
  }
  k->res_map = mocap__malloc((res_map_n ? res_map_n : 1) * sizeof *k->res_map);
  k->res_map_at = mocap__malloc((p->n_res + p->n_con + 1) * sizeof *k->res_map_at);
  k->con_map = mocap__malloc((con_map_n ? con_map_n : 1) * sizeof *k->con_map);
  k->con_map_at = mocap__malloc((p->n_con ? p->n_con : 1) * sizeof *k->con_map_at);
  k->J = mocap__malloc(max_J * sizeof *k->J);
  k->JT = mocap__malloc(max_J * sizeof *k->JT);
  k->scratch = mocap__malloc(max_res * MOCAP_PROBLEM_MAX_BLOCK_SIZE * sizeof *k->scratch);
  k->r = mocap__malloc(max_res * sizeof *k->r);
  if (!k->res_map || !k->res_map_at || !k->con_map || !k->con_map_at || !k->J || !k->JT || !k->scratch || !k->r)
    st = MOCAP_E_NOMEM;
  if (st == MOCAP_OK) kkt_res_maps(k, &N);
  if (st == MOCAP_OK && k->n > 0) { /* else nothing to factorise: factor only evaluates the cost */
    k->K = cholmod_allocate_sparse(k->n, k->n, nnz, 1, 1, 1, CHOLMOD_REAL, &k->cc);
    if (!k->K) st = MOCAP_E_NOMEM;
    if (st == MOCAP_OK) {
      k->Kp = k->K->p;
      k->Kx = k->K->x;
      kkt_fill_pattern(k, &N);
      /* Symbolic analysis once; the numeric values are filled in by factor. */
      st = kkt_analyze(k);
    }
  }
  nbr_free(&N);
  return st;
}
