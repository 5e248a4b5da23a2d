/* kkt_cholmod.c: the Gauss-Newton solver's general sparse KKT back end on
 * CHOLMOD (simplicial LDL^T). It assembles, at the problem's current values,
 *
 *   K = [H + reg I   A^T  ]     rhs = -[g]     H = J^T J,  g = J^T r
 *       [A          -eps I]            [c]     A = dc/dx
 *
 * (J, A in the tangent coordinates of layout.h; robust losses by the IRLS
 * rescaling of problem_internal.h) and solves K [dx; nu] = rhs. The pattern of
 * K, its symbolic analysis (fill-reducing ordering) and a map from every term's
 * block (pair) to its place in K's value array are computed once, at create;
 * solve only fills in numbers, factorises and solves.
 *
 * The matrix is stored as its upper triangle (stype = 1), column-compressed,
 * sorted: variables first (block by block in the layout's order), then one
 * column per constraint row. Column j of variable block b holds the rows of
 * every lower-numbered neighbouring block a (sharing a residual term with b),
 * in increasing order, followed by b's own rows up to j (the diagonal last);
 * column n_var + i of constraint row i holds the variable rows of its term's
 * free blocks, in increasing order, then its diagonal. So a block (a, b)
 * occupies the same position ("rowpos") in every column of b, and one integer
 * per block pair locates all of it. CHOLMOD factorises a copy permuted by the
 * fill-reducing ordering (kkt_analyze says why); K itself serves the
 * assembly and the residuals of the iterative refinement.
 *
 * The back end keeps pointers to the problem and the layout: both must
 * outlive it, and the problem's structure must not change after create (its
 * values may: solve evaluates at the current ones).
 *
 * (choice) The quasi-definite matrix is factorised as LDL^T without pivoting,
 * which is stable for any symmetric ordering only if the (1,1) block is
 * positive definite. H is often only semidefinite (directions fixed by the
 * constraints alone), so the factorised matrix also gets a tiny primal shift
 * MOCAP__KKT_EPS on H's diagonal; two steps of iterative refinement against
 * the unregularised K (eps = 0 and no shift, reg kept: it is a genuine
 * Levenberg damping) remove both shifts to working accuracy.
 *
 * Allocation: everything is allocated at create except what CHOLMOD allocates
 * inside the first cholmod_factorize (the numeric factor and the Common
 * workspace); later factorisations reuse those, and the triangular solves
 * are done here, on the factor, without workspace. */
#include <limits.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include <suitesparse/cholmod.h>

#include "solvers/gn/layout.h"

/* Steps of iterative refinement after the regularised solve. */
#define KKT_REFINE_STEPS 2
/* Refinement steps at most, when the backward error is slow to fall. */
#define KKT_REFINE_MAX 20
/* The shift of H's diagonal in the factorised matrix only (see above). */
#define KKT_PRIMAL_SHIFT MOCAP__KKT_EPS
/* Largest accepted backward error of the refined solution (per block row, see
 * solve): above it the system is singular in a way the regularisation only
 * hid (for example redundant, inconsistent constraints), and solve reports
 * MOCAP_SINGULAR. */
#define KKT_BACKWARD_TOL 1e-6

struct mocap__kkt_cholmod {
  double eps_dual; /* the dual shift of the last factorisation */
  const mocap_problem *p;
  const mocap__layout *L;
  size_t n_var, n_con, n;
  cholmod_common cc;
  int cc_started;
  cholmod_sparse *K;        /* K in the layout's order; values refilled */
  cholmod_sparse *Kperm;    /* P K P^T, what CHOLMOD factorises */
  cholmod_factor *F;        /* of Kperm, in the natural ordering */
  double *y;                /* length n: right-hand side / solution of F */
  int *Kp;                  /* K->p */
  double *Kx;               /* K->x */
  int *pinv;                /* layout index -> permuted index */
  int *newpos;              /* K->x position -> Kperm->x position */
  /* Per residual term: nb * nb rowpos entries at res_map_at[t]; entry
   * [i * nb + j] is the position of block i inside the columns of block j when
   * var_off(i) <= var_off(j), else -1. Per constraint term: nb entries at
   * con_map_at[t], the position of block i in its rows' columns (-1 if
   * constant). */
  int *res_map;
  size_t *res_map_at;        /* residual terms, then constraint terms (n_res + t) */
  double *nucur;             /* n_con: the multipliers of the constraint curvature (set_multipliers) */
  int curv;                  /* add the constraint curvature to H */
  size_t curv_terms;         /* constraint terms whose curvature the last solve added */
  mocap__curvature_state *cstate; /* per constraint term */
  int *con_map;
  size_t *con_map_at;
  double *J;                /* tangent Jacobians of one term, block after block */
  double *JT;               /* the same, each block column-major */
  double *scratch;          /* for mocap__term_eval */
  double *r;                /* residuals of one term */
  double *rhs, *sol, *res;  /* length n */
};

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
  free(N->at);
  free(N->idx);
  free(N->pre);
  free(N->len);
  free(N->tot);
}

static int nbr_build(const mocap_problem *p, const mocap__layout *L, nbr_lists *N) {
  size_t nb = p->n_blocks;
  N->at = calloc(nb + 1, sizeof *N->at);
  N->len = calloc(nb ? nb : 1, sizeof *N->len);
  N->tot = calloc(nb ? nb : 1, sizeof *N->tot);
  N->idx = N->pre = NULL;
  if (!N->at || !N->len || !N->tot) return MOCAP_E_NOMEM;
  /* The constraint terms too: their curvature (solve) joins H. */
  for (size_t t = 0; t < p->n_res + p->n_con; ++t) {
    const mocap__term *T = t < p->n_res ? &p->res[t] : &p->con[t - p->n_res];
    const int *bl = mocap__term_blocks(p, T);
    for (int i = 0; i < T->n_blocks; ++i) {
      if (L->var_off[bl[i]] < 0) continue;
      for (int j = 0; j < T->n_blocks; ++j)
        if (L->var_off[bl[j]] >= 0 && L->var_off[bl[j]] < L->var_off[bl[i]]) N->at[bl[i] + 1]++;
    }
  }
  for (size_t b = 0; b < nb; ++b) N->at[b + 1] += N->at[b];
  N->idx = malloc((N->at[nb] ? N->at[nb] : 1) * sizeof *N->idx);
  N->pre = malloc((N->at[nb] ? N->at[nb] : 1) * sizeof *N->pre);
  size_t *fill = malloc((nb ? nb : 1) * sizeof *fill);
  if (!N->idx || !N->pre || !fill) {
    free(fill);
    return MOCAP_E_NOMEM;
  }
  memcpy(fill, N->at, nb * sizeof *fill);
  for (size_t t = 0; t < p->n_res + p->n_con; ++t) {
    const mocap__term *T = t < p->n_res ? &p->res[t] : &p->con[t - p->n_res];
    const int *bl = mocap__term_blocks(p, T);
    for (int i = 0; i < T->n_blocks; ++i) {
      if (L->var_off[bl[i]] < 0) continue;
      for (int j = 0; j < T->n_blocks; ++j)
        if (L->var_off[bl[j]] >= 0 && L->var_off[bl[j]] < L->var_off[bl[i]]) N->idx[fill[bl[i]]++] = bl[j];
    }
  }
  free(fill);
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
 * allocates) it twice on every call, measured at about a sixth of the time
 * of a solve; in the natural ordering it factorises Kperm in place. */
static int kkt_analyze(mocap__kkt_cholmod *k) {
  cholmod_common *cc = &k->cc;
  size_t n = k->n, nnz = (size_t)k->Kp[n];
  cholmod_factor *F0 = cholmod_analyze(k->K, cc);
  if (!F0) return cc->status == CHOLMOD_OUT_OF_MEMORY ? MOCAP_E_NOMEM : MOCAP_E_INVALID;
  k->pinv = malloc(n * sizeof *k->pinv);
  k->newpos = malloc((nnz ? nnz : 1) * sizeof *k->newpos);
  int *cnt = calloc(n + 1, sizeof *cnt);
  int *R = malloc((nnz ? nnz : 1) * sizeof *R), *C = malloc((nnz ? nnz : 1) * sizeof *C);
  int *byrow = malloc((nnz ? nnz : 1) * sizeof *byrow);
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
  free(cnt);
  free(R);
  free(C);
  free(byrow);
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

static int kkt_fail(mocap__kkt_cholmod *k, nbr_lists *N, int status) {
  if (N) nbr_free(N);
  mocap__kkt_cholmod_destroy(&k);
  return status;
}

int mocap__kkt_cholmod_create(const mocap_problem *p, const mocap__layout *L, mocap__kkt_cholmod **out) {
  if (!out) return MOCAP_E_INVALID;
  *out = NULL;
  if (!p || !L || !L->var_off || (p->n_con && !L->con_off)) return MOCAP_E_INVALID;
  mocap__kkt_cholmod *k = calloc(1, sizeof *k);
  if (!k) return MOCAP_E_NOMEM;
  k->p = p;
  k->L = L;
  k->n_var = L->n_var;
  k->n_con = L->n_con;
  k->n = L->n_var + L->n_con;
  /* CHOLMOD's int interface indexes with int, and so does layout.var_off. */
  if (k->n >= (size_t)INT_MAX) return kkt_fail(k, NULL, MOCAP_E_NOMEM);

  nbr_lists N = {0};
  int st = nbr_build(p, L, &N);
  if (st != MOCAP_OK) return kkt_fail(k, &N, st);

  /* Column counts, in size_t so that an overflow of int can be detected. */
  size_t nnz = 0, max_res = 1, max_J = 1;
  for (size_t b = 0; b < p->n_blocks; ++b) {
    if (L->var_off[b] < 0) continue;
    size_t s = (size_t)N.tot[b];
    size_t ts = (size_t)p->blocks[b].tsize;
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
  if (nnz >= (size_t)INT_MAX) return kkt_fail(k, &N, MOCAP_E_NOMEM);

  /* Sizes of the per-term scratch. */
  size_t res_map_n = 0, con_map_n = 0;
  for (size_t t = 0; t < p->n_res + p->n_con; ++t) {
    const mocap__term *T = t < p->n_res ? &p->res[t] : &p->con[t - p->n_res];
    const int *bl = mocap__term_blocks(p, T);
    size_t ts = 0;
    for (int i = 0; i < T->n_blocks; ++i) ts += (size_t)p->blocks[bl[i]].tsize;
    if ((size_t)T->n_res > max_res) max_res = (size_t)T->n_res;
    if ((size_t)T->n_res * ts > max_J) max_J = (size_t)T->n_res * ts;
    res_map_n += (size_t)T->n_blocks * (size_t)T->n_blocks;
    if (t >= p->n_res) con_map_n += (size_t)T->n_blocks;
  }
  k->res_map = malloc((res_map_n ? res_map_n : 1) * sizeof *k->res_map);
  k->res_map_at = malloc((p->n_res + p->n_con + 1) * sizeof *k->res_map_at);
  k->nucur = malloc((k->n_con + 1) * sizeof *k->nucur);
  k->cstate = malloc((p->n_con + 1) * sizeof *k->cstate);
  for (size_t c = 0; k->cstate && c < p->n_con; ++c) k->cstate[c] = MOCAP__CURVATURE_STATE_INIT;
  k->con_map = malloc((con_map_n ? con_map_n : 1) * sizeof *k->con_map);
  k->con_map_at = malloc((p->n_con ? p->n_con : 1) * sizeof *k->con_map_at);
  k->J = malloc(max_J * sizeof *k->J);
  k->JT = malloc(max_J * sizeof *k->JT);
  k->scratch = malloc(max_res * MOCAP_PROBLEM_MAX_BLOCK_SIZE * sizeof *k->scratch);
  k->r = malloc(max_res * sizeof *k->r);
  k->rhs = malloc((k->n ? k->n : 1) * sizeof *k->rhs);
  k->sol = malloc((k->n ? k->n : 1) * sizeof *k->sol);
  k->y = malloc((k->n ? k->n : 1) * sizeof *k->y);
  k->res = malloc((k->n ? k->n : 1) * sizeof *k->res);
  if (!k->res_map || !k->res_map_at || !k->nucur || !k->cstate || !k->con_map || !k->con_map_at || !k->J || !k->JT || !k->scratch || !k->r ||
      !k->rhs || !k->sol || !k->y || !k->res)
    return kkt_fail(k, &N, MOCAP_E_NOMEM);

  if (!cholmod_start(&k->cc)) return kkt_fail(k, &N, MOCAP_E_NOMEM);
  k->cc_started = 1;
  k->cc.print = 0;              /* the library never prints */
  k->cc.final_ll = 0;           /* keep LDL^T: K is indefinite */
  k->cc.supernodal = CHOLMOD_SIMPLICIAL; /* supernodal is LL^T only */

  /* The residual terms' maps, then the constraint terms' (their curvature). */
  size_t rm = 0;
  for (size_t t = 0; t < p->n_res + p->n_con; ++t) {
    const mocap__term *T = t < p->n_res ? &p->res[t] : &p->con[t - p->n_res];
    const int *bl = mocap__term_blocks(p, T);
    int nb = T->n_blocks;
    k->res_map_at[t] = rm;
    for (int i = 0; i < nb; ++i)
      for (int j = 0; j < nb; ++j) {
        int oi = L->var_off[bl[i]], oj = L->var_off[bl[j]];
        k->res_map[rm + (size_t)i * (size_t)nb + (size_t)j] =
            (oi >= 0 && oj >= 0 && oi <= oj) ? nbr_rowpos(&N, bl[i], bl[j]) : -1;
      }
    rm += (size_t)nb * (size_t)nb;
  }
  if (k->n == 0) {
    /* Nothing to factorise; solve only evaluates the cost. */
    nbr_free(&N);
    *out = k;
    return MOCAP_OK;
  }

  k->K = cholmod_allocate_sparse(k->n, k->n, nnz, 1, 1, 1, CHOLMOD_REAL, &k->cc);
  if (!k->K) return kkt_fail(k, &N, MOCAP_E_NOMEM);
  int *Kp = k->K->p, *Ki = k->K->i;
  k->Kp = Kp;
  k->Kx = k->K->x;

  /* Fill the pattern: variable columns, then constraint columns. */
  size_t pos = 0;
  for (size_t b = 0; b < p->n_blocks; ++b) {
    if (L->var_off[b] < 0) continue;
    int off = L->var_off[b], ts = p->blocks[b].tsize;
    for (int c = 0; c < ts; ++c) {
      Kp[off + c] = (int)pos;
      for (int q = 0; q < N.len[b]; ++q) {
        int a = N.idx[N.at[b] + (size_t)q];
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

  nbr_free(&N);

  /* Symbolic analysis once; the numeric values are filled in by solve. */
  st = kkt_analyze(k);
  if (st != MOCAP_OK) return kkt_fail(k, NULL, st);
  *out = k;
  return MOCAP_OK;
}

void mocap__kkt_cholmod_destroy(mocap__kkt_cholmod **kp) {
  if (!kp || !*kp) return;
  mocap__kkt_cholmod *k = *kp;
  if (k->cc_started) {
    cholmod_free_sparse(&k->K, &k->cc);
    cholmod_free_sparse(&k->Kperm, &k->cc);
    cholmod_free_factor(&k->F, &k->cc);
    cholmod_finish(&k->cc);
  }
  free(k->pinv);
  free(k->newpos);
  free(k->res_map);
  free(k->res_map_at);
  free(k->nucur);
  free(k->cstate);
  free(k->con_map);
  free(k->con_map_at);
  free(k->J);
  free(k->JT);
  free(k->scratch);
  free(k->r);
  free(k->rhs);
  free(k->sol);
  free(k->y);
  free(k->res);
  free(k);
  *kp = NULL;
}

/* ---- numeric assembly and solve ---- */

/* y = K0 x, K0 the unregularised KKT matrix: the stored upper triangle
 * (symmetric) minus the primal shift and the -eps of the factorised matrix. */
static void kkt_matvec(const mocap__kkt_cholmod *k, const double *x, double *y) {
  const int *Kp = k->Kp, *Ki = k->K->i;
  const double *Kx = k->Kx;
  size_t n = k->n;
  memset(y, 0, n * sizeof *y);
  for (size_t j = 0; j < n; ++j) {
    double xj = x[j], yj = 0.0;
    int end = Kp[j + 1] - 1; /* the diagonal, last in its column */
    for (int q = Kp[j]; q < end; ++q) {
      int i = Ki[q];
      y[i] += Kx[q] * xj;
      yj += Kx[q] * x[i];
    }
    y[j] += yj + Kx[end] * xj;
  }
  for (size_t j = 0; j < k->n_var; ++j) y[j] -= KKT_PRIMAL_SHIFT * x[j];
  for (size_t j = k->n_var; j < n; ++j) y[j] += k->eps_dual * x[j];
}

static inline double dot(const double *a, const double *b, int n) {
  double s = 0.0;
  for (int i = 0; i < n; ++i) s += a[i] * b[i];
  return s;
}

/* max without the libm call (fmax also orders NaN, not needed here: the
 * values are checked finite before). */
#define KKT_MAX(a, b) ((a) > (b) ? (a) : (b))

static int all_finite(const double *v, size_t n) {
  for (size_t i = 0; i < n; ++i)
    if (!isfinite(v[i])) return 0;
  return 1;
}

/* Solves L D L^T y = y in place with the simplicial factor, in its natural
 * ordering (cholmod_core.h: column j of L holds the diagonal, here D(j), first,
 * then the entries below it; nz[j] entries in all). This replaces
 * cholmod_solve2, whose simplicial path in CHOLMOD 3 reshapes its Y workspace
 * and so reallocates it on every call. */
static void ldl_solve(const cholmod_factor *F, double *y) {
  const int *Lp = F->p, *Li = F->i, *Lnz = F->nz;
  const double *Lx = F->x;
  int n = (int)F->n;
  for (int j = 0; j < n; ++j) {
    double yj = y[j];
    for (int q = Lp[j] + 1; q < Lp[j] + Lnz[j]; ++q) y[Li[q]] -= Lx[q] * yj;
  }
  for (int j = 0; j < n; ++j) y[j] /= Lx[Lp[j]];
  for (int j = n - 1; j >= 0; --j) {
    double yj = y[j];
    for (int q = Lp[j] + 1; q < Lp[j] + Lnz[j]; ++q) yj -= Lx[q] * y[Li[q]];
    y[j] = yj;
  }
}

static const double *nu_curv(const mocap__kkt_cholmod *k, size_t t) { return k->nucur + k->L->con_off[t]; }

size_t mocap__kkt_cholmod_curvature_terms(const mocap__kkt_cholmod *k) { return k ? k->curv_terms : 0; }

void mocap__kkt_cholmod_set_multipliers(mocap__kkt_cholmod *k, const double *nu) {
  k->curv = nu != NULL && k->n_con > 0;
  if (k->curv) memcpy(k->nucur, nu, k->n_con * sizeof *nu);
}

int mocap__kkt_cholmod_solve(mocap__kkt_cholmod *k, double reg, double *dx, double *nu, double *cost,
                             double *max_violation) {
  if (!k || (k->n_var && !dx) || (k->n_con && !nu) || !(reg >= 0.0) || !isfinite(reg)) return MOCAP_E_INVALID;
  const mocap_problem *p = k->p;
  const mocap__layout *L = k->L;
  double *g = k->rhs, *cv = k->rhs + k->n_var; /* g then c; negated at the end */
  double *Jb[MOCAP_PROBLEM_MAX_TERM_BLOCKS];
  int cols[MOCAP_PROBLEM_MAX_TERM_BLOCKS];
  double total = 0.0, viol = 0.0, an = 0.0; /* an: max |A_ij| */
  int finite = 1;

  if (k->n) {
    memset(k->Kx, 0, (size_t)k->Kp[k->n] * sizeof *k->Kx);
    k->curv_terms = 0;
    memset(k->rhs, 0, k->n * sizeof *k->rhs);
  }

  /* Residual terms: H += J^T J on the upper triangle, g += J^T r. */
  for (size_t t = 0; t < p->n_res; ++t) {
    const mocap__term *T = &p->res[t];
    const int *bl = mocap__term_blocks(p, T);
    int nb = T->n_blocks, m = T->n_res;
    size_t used;
    if (!mocap__term_eval_free(p, T, k->r, Jb, cols, k->J, k->scratch, &used)) return MOCAP_E_INVALID;
    double s = mocap__loss_apply(&T->loss, k->r, m, Jb, cols, nb);
    total += 0.5 * s;
    if (!isfinite(s) || !all_finite(k->J, used)) {
      finite = 0;
      continue;
    }
    /* Column-major copies, so that every entry of J^T J and J^T r is one
     * contiguous dot product. */
    double *JT[MOCAP_PROBLEM_MAX_TERM_BLOCKS];
    for (int i = 0; i < nb; ++i) {
      JT[i] = NULL;
      if (!Jb[i]) continue;
      JT[i] = k->JT + (Jb[i] - k->J);
      int ti = cols[i];
      for (int row = 0; row < m; ++row)
        for (int c = 0; c < ti; ++c) JT[i][c * m + row] = Jb[i][row * ti + c];
    }
    const int *map = k->res_map + k->res_map_at[t];
    for (int j = 0; j < nb; ++j) {
      int oj = L->var_off[bl[j]];
      if (oj < 0) continue;
      int tj = cols[j];
      for (int c = 0; c < tj; ++c) g[oj + c] += dot(JT[j] + c * m, k->r, m);
      for (int i = 0; i < nb; ++i) {
        int rp = map[i * nb + j];
        if (rp < 0) continue;
        int ti = cols[i];
        int diag = (i == j);
        for (int c = 0; c < tj; ++c) {
          double *col = k->Kx + k->Kp[oj + c] + rp;
          const double *a = JT[j] + c * m;
          int rmax = diag ? c + 1 : ti;
          for (int r = 0; r < rmax; ++r) col[r] += dot(JT[i] + r * m, a, m);
        }
      }
    }
  }

  /* Constraint terms: c and A (stored as A^T in the constraint columns). */
  for (size_t t = 0; t < p->n_con; ++t) {
    const mocap__term *T = &p->con[t];
    int nb = T->n_blocks, m = T->n_res;
    size_t used;
    if (!mocap__term_eval_free(p, T, k->r, Jb, cols, k->J, k->scratch, &used)) return MOCAP_E_INVALID;
    size_t row0 = L->con_off[t];
    for (int row = 0; row < m; ++row) {
      double v = k->r[row];
      if (!isfinite(v)) finite = 0;
      if (fabs(v) > viol || v != v) viol = fabs(v);
      cv[row0 + (size_t)row] = v;
    }
    if (!all_finite(k->J, used)) {
      finite = 0;
      continue;
    }
    const int *map = k->con_map + k->con_map_at[t];
    for (int i = 0; i < nb; ++i) {
      if (map[i] < 0) continue;
      int ti = cols[i];
      for (int row = 0; row < m; ++row) {
        double *col = k->Kx + k->Kp[k->n_var + row0 + (size_t)row] + map[i];
        const double *a = Jb[i] + row * ti;
        for (int c = 0; c < ti; ++c) {
          col[c] = a[c];
          an = KKT_MAX(an, fabs(a[c]));
        }
      }
    }
  }
  /* The constraint curvature sum_a nu_a grad^2 c_a (problem_internal.h:
   * weak terms, found at their first evaluation, are never added), on H's upper
   * triangle through the constraint terms' block maps. */
  for (size_t t = 0; k->curv && finite && t < p->n_con; ++t) {
    const mocap__term *T = &p->con[t];
    const int *bl = mocap__term_blocks(p, T);
    const int nb = T->n_blocks;
    double K[MOCAP__CURVATURE_MAX * MOCAP__CURVATURE_MAX], hd[MOCAP__CURVATURE_MAX];
    int ko[MOCAP_PROBLEM_MAX_TERM_BLOCKS], nh = 0;
    for (int i = 0; i < nb; ++i) {
      const int oi = L->var_off[bl[i]];
      ko[i] = nh;
      for (int a = 0; oi >= 0 && a < p->blocks[bl[i]].tsize && nh < MOCAP__CURVATURE_MAX; ++a)
        hd[nh++] = k->Kx[k->Kp[oi + a + 1] - 1];
    }
    const int nk = mocap__term_curvature_gated(p, T, nu_curv(k, t), K, &k->cstate[t], hd);
    if (nk < 0) return MOCAP_E_INVALID;
    k->curv_terms += nk > 0;
    const int *map = k->res_map + k->res_map_at[p->n_res + t];
    for (int j = 0; nk > 0 && j < nb; ++j) {
      const int oj = L->var_off[bl[j]], tj = p->blocks[bl[j]].tsize;
      if (oj < 0) continue;
      for (int i = 0; i < nb; ++i) {
        const int rp = map[i * nb + j], ti = p->blocks[bl[i]].tsize;
        if (rp < 0) continue;
        for (int c = 0; c < tj; ++c) {
          double *col = k->Kx + k->Kp[oj + c] + rp;
          const int rmax = i == j ? c + 1 : ti;
          for (int r = 0; r < rmax; ++r) col[r] += K[(ko[i] + r) * nk + ko[j] + c];
        }
      }
    }
  }
  if (cost) *cost = total;
  if (max_violation) *max_violation = viol;
  if (!finite || !isfinite(total) || !all_finite(k->rhs, k->n)) return MOCAP_NAN;
  if (k->n == 0) return MOCAP_OK;

  /* Regularise the diagonal of the factorised matrix. */
  k->eps_dual = MOCAP__KKT_EPS;
  for (size_t j = 0; j < k->n_var; ++j) k->Kx[k->Kp[j + 1] - 1] += reg + KKT_PRIMAL_SHIFT;
  for (size_t j = k->n_var; j < k->n; ++j) k->Kx[k->Kp[j + 1] - 1] = -k->eps_dual;
  for (size_t j = 0; j < k->n; ++j) k->rhs[j] = -k->rhs[j];

  {
    const int *np = k->newpos;
    double *Px = k->Kperm->x;
    for (int q = 0; q < k->Kp[k->n]; ++q) Px[np[q]] = k->Kx[q];
  }
  if (!cholmod_factorize(k->Kperm, k->F, &k->cc))
    return k->cc.status == CHOLMOD_OUT_OF_MEMORY ? MOCAP_E_NOMEM : MOCAP_SINGULAR;
  if (k->cc.status != CHOLMOD_OK || k->F->minor < k->F->n) return MOCAP_SINGULAR;
  /* The settings at create ask for exactly this factor type. */
  if (k->F->is_super || k->F->is_ll || k->F->xtype != CHOLMOD_REAL) return MOCAP_E_INVALID;

  double *y = k->y;
  const int *pinv = k->pinv;
  for (size_t j = 0; j < k->n; ++j) y[pinv[j]] = k->rhs[j];
  ldl_solve(k->F, y);
  for (size_t j = 0; j < k->n; ++j) k->sol[j] = y[pinv[j]];
  /* Iterative refinement against the unregularised K0, z += F^{-1} (b - K0 z),
   * until the backward error below meets KKT_BACKWARD_TOL: each step shrinks
   * the error of the shifted factorisation by about eps / (eps + A H^-1 A^T),
   * so heavily weighted problems need more than the usual one or two. */
  for (int it = 0;; ++it) {
    if (!all_finite(k->sol, k->n)) return MOCAP_NAN;
    /* Backward error of the refined solution, per block row of K0: the
     * constraint rows A dx = -c do not involve nu, so they are measured against
     * |c| + |A| |dx| only; a nu blown up by the regularisation of an
     * inconsistent system cannot hide their residual there. */
    kkt_matvec(k, k->sol, k->res);
    double rv = 0.0, rc = 0.0, gn = 0.0, cn = 0.0, dn = 0.0, zn = 0.0, kn = reg;
    for (size_t j = 0; j < k->n; ++j) {
      double e = fabs(k->rhs[j] - k->res[j]);
      if (j < k->n_var) {
        rv = KKT_MAX(rv, e);
        gn = KKT_MAX(gn, fabs(k->rhs[j]));
        dn = KKT_MAX(dn, fabs(k->sol[j]));
      } else {
        rc = KKT_MAX(rc, e);
        cn = KKT_MAX(cn, fabs(k->rhs[j]));
      }
      zn = KKT_MAX(zn, fabs(k->sol[j]));
    }
    /* H + reg I is positive semidefinite, so its largest entry is on its
     * diagonal (|h_ij| <= sqrt(h_ii h_jj)); A's was found during assembly. */
    for (size_t j = 0; j < k->n_var; ++j) kn = KKT_MAX(kn, k->Kx[k->Kp[j + 1] - 1] - KKT_PRIMAL_SHIFT);
    kn = KKT_MAX(kn, an);
    int ok = !(rv > KKT_BACKWARD_TOL * (gn + kn * zn) || rc > KKT_BACKWARD_TOL * (cn + an * dn));
    if ((ok && it >= KKT_REFINE_STEPS) || it >= KKT_REFINE_MAX) {
      if (!ok) return MOCAP_SINGULAR;
      break;
    }
    for (size_t j = 0; j < k->n; ++j) y[pinv[j]] = k->rhs[j] - k->res[j]; /* res = K0 z from above */
    ldl_solve(k->F, y);
    for (size_t j = 0; j < k->n; ++j) k->sol[j] += y[pinv[j]];
  }

  if (k->n_var) memcpy(dx, k->sol, k->n_var * sizeof *dx);
  if (k->n_con) memcpy(nu, k->sol + k->n_var, k->n_con * sizeof *nu);
  return MOCAP_OK;
}
