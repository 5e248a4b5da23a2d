/* riccati.c: the structured KKT back end. Per stage t the variables split
 * into the coupled state x_t (blocks in terms that span stages t and t+1), the
 * local variables l_t (all other staged blocks) with their constraints, and
 * the global border b. Each stage's local KKT block is eliminated by a
 * range-space Schur complement (Cholesky of H_ll, then of A H_ll^-1 A^T), the
 * reduced block-tridiagonal system in x with border b is factorised by the
 * block Cholesky (Riccati) recursion, and the local variables and multipliers
 * are recovered stage by stage. All dense blocks are column-major and
 * allocated once at create. */
#include "solvers/gn/riccati.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "solvers/gn/dense.h"

enum { K_CONST = 0, K_X = 1, K_L = 2, K_B = 3 };

typedef struct {
  int kind, stage, off, size; /* size = tangent size */
} slot_t;

typedef struct {
  int nx, nl, nc, nxn;        /* nxn = nx of stage t+1 (0 for the last) */
  double *Hxx, *C, *Hll, *Hlx, *Hlb, *Hxb, *A, *V, *M, *gx, *gl, *c;
} stage_t;

struct mocap__kkt_riccati {
  const mocap_problem *p;
  const mocap__layout *L;
  int S, nb;
  stage_t *st;
  slot_t *slot;               /* per block */
  int *res_order, *res_start; /* residuals grouped by assembly stage; S+1 groups, last = global */
  int *con_order, *con_start; /* constraints grouped by stage */
  int *con_row;               /* per constraint: first row within its stage */
  double *Hbb, *gb, *db;      /* border */
  double *pool;               /* all stage arrays */
  size_t pool_len;
  double *scratch;            /* term evaluation */
  double *Z, *Zb, *tmp;       /* per-stage temporaries */
  double *xsol;               /* dx of the coupled states, all stages */
  size_t *xoff;               /* offset of stage t's x in xsol */
  size_t bytes;
};

size_t mocap__kkt_riccati_bytes(const mocap__kkt_riccati *k) { return k ? k->bytes : 0; }

void mocap__kkt_riccati_destroy(mocap__kkt_riccati **kp) {
  if (!kp || !*kp) return;
  mocap__kkt_riccati *k = *kp;
  free(k->st);
  free(k->slot);
  free(k->res_order);
  free(k->res_start);
  free(k->con_order);
  free(k->con_start);
  free(k->con_row);
  free(k->Hbb);
  free(k->gb);
  free(k->db);
  free(k->pool);
  free(k->scratch);
  free(k->Z);
  free(k->Zb);
  free(k->tmp);
  free(k->xsol);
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

int mocap__kkt_riccati_create(const mocap_problem *p, const mocap__layout *L, mocap__kkt_riccati **out) {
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
  k->st = calloc((size_t)S, sizeof *k->st);
  k->slot = calloc(p->n_blocks ? p->n_blocks : 1, sizeof *k->slot);
  k->res_start = calloc((size_t)S + 2, sizeof *k->res_start);
  k->res_order = malloc((p->n_res ? p->n_res : 1) * sizeof *k->res_order);
  k->con_start = calloc((size_t)S + 1, sizeof *k->con_start);
  k->con_order = malloc((p->n_con ? p->n_con : 1) * sizeof *k->con_order);
  k->con_row = malloc((p->n_con ? p->n_con : 1) * sizeof *k->con_row);
  int *res_stage = malloc((p->n_res ? p->n_res : 1) * sizeof *res_stage);
  int *con_stage = malloc((p->n_con ? p->n_con : 1) * sizeof *con_stage);
  int st = MOCAP_OK;
  if (!k->st || !k->slot || !k->res_start || !k->res_order || !k->con_start || !k->con_order || !k->con_row ||
      !res_stage || !con_stage) {
    st = MOCAP_E_NOMEM;
    goto fail;
  }
  /* 1. Which blocks are coupled: those in a residual spanning two stages. */
  for (size_t i = 0; i < p->n_blocks; ++i) {
    const mocap__block *b = &p->blocks[i];
    k->slot[i].size = b->tsize;
    k->slot[i].stage = b->stage;
    k->slot[i].kind = b->constant ? K_CONST : (b->stage == MOCAP_STAGE_NONE ? K_B : K_L);
  }
  for (size_t r = 0; r < p->n_res; ++r) {
    int lo = 0, hi = 0, g;
    if (!term_stages(p, &p->res[r], &lo, &hi, &g)) {
      res_stage[r] = S; /* global group */
      continue;
    }
    if (hi - lo > 1) {
      st = MOCAP_E_UNSUPPORTED;
      goto fail;
    }
    res_stage[r] = lo;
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
    con_stage[c] = lo;
  }
  /* 3. Offsets within stages and the border. */
  for (size_t i = 0; i < p->n_blocks; ++i) {
    slot_t *s = &k->slot[i];
    if (s->kind == K_X) {
      s->off = k->st[s->stage].nx;
      k->st[s->stage].nx += s->size;
    } else if (s->kind == K_L) {
      s->off = k->st[s->stage].nl;
      k->st[s->stage].nl += s->size;
    } else if (s->kind == K_B) {
      s->off = k->nb;
      k->nb += s->size;
    }
  }
  /* 4. Group residuals and constraints by stage (counting sort). */
  for (size_t r = 0; r < p->n_res; ++r) k->res_start[res_stage[r] + 1]++;
  for (int t = 0; t < S + 1; ++t) k->res_start[t + 1] += k->res_start[t];
  {
    int *fill = calloc((size_t)S + 1, sizeof *fill);
    if (!fill) {
      st = MOCAP_E_NOMEM;
      goto fail;
    }
    for (size_t r = 0; r < p->n_res; ++r)
      k->res_order[k->res_start[res_stage[r]] + fill[res_stage[r]]++] = (int)r;
    free(fill);
  }
  for (size_t c = 0; c < p->n_con; ++c) {
    stage_t *s = &k->st[con_stage[c]];
    k->con_row[c] = s->nc;
    s->nc += p->con[c].n_res;
    k->con_start[con_stage[c] + 1]++;
  }
  for (int t = 0; t < S; ++t) k->con_start[t + 1] += k->con_start[t];
  {
    int *fill = calloc((size_t)S, sizeof *fill);
    if (!fill) {
      st = MOCAP_E_NOMEM;
      goto fail;
    }
    for (size_t c = 0; c < p->n_con; ++c) k->con_order[k->con_start[con_stage[c]] + fill[con_stage[c]]++] = (int)c;
    free(fill);
  }
  /* 5. One pool for all stage arrays. */
  size_t total = 0, max_nc = 0, max_nx = 0, nxsum = 0;
  int nb = k->nb;
  for (int t = 0; t < S; ++t) {
    stage_t *s = &k->st[t];
    if (s->nc > 0 && s->nl == 0) {
      st = MOCAP_E_UNSUPPORTED;
      goto fail;
    }
    s->nxn = t + 1 < S ? k->st[t + 1].nx : 0;
    size_t nx = (size_t)s->nx, nl = (size_t)s->nl, nc = (size_t)s->nc;
    total += nx * nx + nx * (size_t)s->nxn + nl * nl + nl * nx + nl * (size_t)nb + nx * (size_t)nb + nc * nl +
             nl * nc + nc * nc + nx + nl + nc;
    if (nc > max_nc) max_nc = nc;
    if (nx > max_nx) max_nx = nx;
    nxsum += nx;
  }
  k->pool_len = total;
  k->pool = malloc((total ? total : 1) * sizeof *k->pool);
  k->xoff = malloc((size_t)(S + 1) * sizeof *k->xoff);
  k->xsol = malloc((nxsum + 1) * sizeof *k->xsol);
  size_t nbb = (size_t)nb;
  k->Hbb = malloc((nbb * nbb + 1) * sizeof *k->Hbb);
  k->gb = malloc((nbb + 1) * sizeof *k->gb);
  k->db = malloc((nbb + 1) * sizeof *k->db);
  k->Z = malloc((max_nc * max_nx + 1) * sizeof *k->Z);
  k->Zb = malloc((max_nc * nbb + 1) * sizeof *k->Zb);
  size_t max_l = 0;
  for (int t = 0; t < S; ++t)
    if ((size_t)k->st[t].nl > max_l) max_l = (size_t)k->st[t].nl;
  k->tmp = malloc((max_l + max_nx + max_nc + nbb + 1) * sizeof *k->tmp);
  size_t max_term = 0;
  for (size_t r = 0; r < p->n_res + p->n_con; ++r) {
    const mocap__term *t = r < p->n_res ? &p->res[r] : &p->con[r - p->n_res];
    size_t need = (size_t)t->n_res * (size_t)(t->n_blocks * 4 + MOCAP_PROBLEM_MAX_BLOCK_SIZE + 1);
    for (int i = 0; i < t->n_blocks; ++i) need += (size_t)t->n_res * (size_t)p->blocks[mocap__term_blocks(p, t)[i]].size;
    if (need > max_term) max_term = need;
  }
  k->scratch = malloc((max_term + MOCAP_PROBLEM_MAX_RESIDUALS) * sizeof *k->scratch);
  if (!k->pool || !k->xoff || !k->xsol || !k->Hbb || !k->gb || !k->db || !k->Z || !k->Zb || !k->tmp ||
      !k->scratch) {
    st = MOCAP_E_NOMEM;
    goto fail;
  }
  double *q = k->pool;
  size_t xo = 0;
  for (int t = 0; t < S; ++t) {
    stage_t *s = &k->st[t];
    size_t nx = (size_t)s->nx, nl = (size_t)s->nl, nc = (size_t)s->nc;
    k->xoff[t] = xo;
    xo += nx;
    s->Hxx = q, q += nx * nx;
    s->C = q, q += nx * (size_t)s->nxn;
    s->Hll = q, q += nl * nl;
    s->Hlx = q, q += nl * nx;
    s->Hlb = q, q += nl * nbb;
    s->Hxb = q, q += nx * nbb;
    s->A = q, q += nc * nl;
    s->V = q, q += nl * nc;
    s->M = q, q += nc * nc;
    s->gx = q, q += nx;
    s->gl = q, q += nl;
    s->c = q, q += nc;
  }
  k->xoff[S] = xo;
  k->bytes = (total + nxsum + nbb * nbb + 2 * nbb + max_nc * (max_nx + nbb) + max_l + max_nx + max_nc + nbb +
              max_term) * sizeof(double);
  free(res_stage);
  free(con_stage);
  *out = k;
  return MOCAP_OK;
fail:
  free(res_stage);
  free(con_stage);
  mocap__kkt_riccati_destroy(&k);
  return st;
}

/* dest (column-major, leading dimension ld) at (ro, co) += Ji^T Jj, Ji m x ni,
 * Jj m x nj row-major. */
static void add_jtj(double *dest, int ld, int ro, int co, const double *Ji, int ni, const double *Jj, int nj, int m) {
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
    g[off + a] += s;
  }
}

/* Assembles H, g, A, c at the current values. */
static int assemble(mocap__kkt_riccati *k, double reg, double *cost, double *viol) {
  const mocap_problem *p = k->p;
  memset(k->pool, 0, k->pool_len * sizeof *k->pool);
  memset(k->Hbb, 0, (size_t)k->nb * (size_t)k->nb * sizeof *k->Hbb);
  memset(k->gb, 0, (size_t)k->nb * sizeof *k->gb);
  double c_sum = 0.0, v_max = 0.0;
  double *r = k->scratch, *jmem = k->scratch + MOCAP_PROBLEM_MAX_RESIDUALS;
  double *J[MOCAP_PROBLEM_MAX_TERM_BLOCKS];
  int cols[MOCAP_PROBLEM_MAX_TERM_BLOCKS];
  for (size_t n = 0; n < p->n_res; ++n) {
    const mocap__term *t = &p->res[k->res_order[n]];
    const int *bl = mocap__term_blocks(p, t);
    double *jm = jmem;
    for (int i = 0; i < t->n_blocks; ++i) {
      cols[i] = p->blocks[bl[i]].tsize;
      J[i] = p->blocks[bl[i]].constant ? NULL : jm;
      if (J[i]) jm += (size_t)t->n_res * (size_t)cols[i];
    }
    if (!mocap__term_eval(p, t, r, J, jm)) return MOCAP_E_INVALID;
    c_sum += 0.5 * mocap__loss_apply(&t->loss, r, t->n_res, J, cols, t->n_blocks);
    for (int i = 0; i < t->n_blocks; ++i) {
      const slot_t *si = &k->slot[bl[i]];
      if (si->kind == K_CONST) continue;
      stage_t *s = si->kind == K_B ? NULL : &k->st[si->stage];
      if (si->kind == K_X) add_jtr(s->gx, si->off, J[i], si->size, r, t->n_res);
      else if (si->kind == K_L) add_jtr(s->gl, si->off, J[i], si->size, r, t->n_res);
      else add_jtr(k->gb, si->off, J[i], si->size, r, t->n_res);
      for (int j = 0; j < t->n_blocks; ++j) {
        const slot_t *sj = &k->slot[bl[j]];
        if (sj->kind == K_CONST) continue;
        const double *Ji = J[i], *Jj = J[j];
        int m = t->n_res;
        switch (si->kind * 4 + sj->kind) {
          case K_X * 4 + K_X:
            if (si->stage == sj->stage) add_jtj(s->Hxx, s->nx, si->off, sj->off, Ji, si->size, Jj, sj->size, m);
            else if (si->stage + 1 == sj->stage) add_jtj(s->C, s->nx, si->off, sj->off, Ji, si->size, Jj, sj->size, m);
            break;
          case K_L * 4 + K_L: add_jtj(s->Hll, s->nl, si->off, sj->off, Ji, si->size, Jj, sj->size, m); break;
          case K_L * 4 + K_X: add_jtj(s->Hlx, s->nl, si->off, sj->off, Ji, si->size, Jj, sj->size, m); break;
          case K_L * 4 + K_B: add_jtj(s->Hlb, s->nl, si->off, sj->off, Ji, si->size, Jj, sj->size, m); break;
          case K_X * 4 + K_B: add_jtj(s->Hxb, s->nx, si->off, sj->off, Ji, si->size, Jj, sj->size, m); break;
          case K_B * 4 + K_B: add_jtj(k->Hbb, k->nb, si->off, sj->off, Ji, si->size, Jj, sj->size, m); break;
          default: break; /* the transposed pairs are implied */
        }
      }
    }
  }
  for (size_t n = 0; n < p->n_con; ++n) {
    int ci = k->con_order[n];
    const mocap__term *t = &p->con[ci];
    const int *bl = mocap__term_blocks(p, t);
    double *jm = jmem;
    for (int i = 0; i < t->n_blocks; ++i) {
      cols[i] = p->blocks[bl[i]].tsize;
      J[i] = p->blocks[bl[i]].constant ? NULL : jm;
      if (J[i]) jm += (size_t)t->n_res * (size_t)cols[i];
    }
    if (!mocap__term_eval(p, t, r, J, jm)) return MOCAP_E_INVALID;
    int stage = k->slot[bl[0]].kind == K_CONST ? -1 : k->slot[bl[0]].stage;
    for (int i = 1; stage < 0 && i < t->n_blocks; ++i)
      if (k->slot[bl[i]].kind != K_CONST) stage = k->slot[bl[i]].stage;
    stage_t *s = &k->st[stage];
    int row0 = k->con_row[ci];
    for (int a = 0; a < t->n_res; ++a) {
      s->c[row0 + a] = r[a];
      if (!(fabs(r[a]) <= v_max)) v_max = fabs(r[a]);
    }
    for (int i = 0; i < t->n_blocks; ++i) {
      const slot_t *si = &k->slot[bl[i]];
      if (si->kind == K_CONST) continue;
      for (int a = 0; a < t->n_res; ++a)
        for (int b = 0; b < si->size; ++b)
          s->A[(size_t)(si->off + b) * (size_t)s->nc + (size_t)(row0 + a)] += J[i][a * si->size + b];
    }
  }
  for (int t = 0; t < k->S; ++t) {
    stage_t *s = &k->st[t];
    for (int i = 0; i < s->nx; ++i) s->Hxx[(size_t)i * (size_t)s->nx + (size_t)i] += reg;
    for (int i = 0; i < s->nl; ++i) s->Hll[(size_t)i * (size_t)s->nl + (size_t)i] += reg;
  }
  for (int i = 0; i < k->nb; ++i) k->Hbb[(size_t)i * (size_t)k->nb + (size_t)i] += reg;
  *cost = c_sum;
  *viol = v_max;
  return (isfinite(c_sum) && isfinite(v_max)) ? MOCAP_OK : MOCAP_NAN;
}

int mocap__kkt_riccati_solve(mocap__kkt_riccati *k, double reg, double *dx, double *nu, double *cost,
                             double *viol) {
  int status = assemble(k, reg, cost, viol);
  if (status != MOCAP_OK) return status;
  const int S = k->S, nb = k->nb;
  /* Right-hand sides: -g, -c. */
  for (int i = 0; i < nb; ++i) k->gb[i] = -k->gb[i];
  for (int t = 0; t < S; ++t) {
    stage_t *s = &k->st[t];
    for (int i = 0; i < s->nx; ++i) s->gx[i] = -s->gx[i];
    for (int i = 0; i < s->nl; ++i) s->gl[i] = -s->gl[i];
  }
  /* Forward pass. */
  for (int t = 0; t < S; ++t) {
    stage_t *s = &k->st[t];
    const int nx = s->nx, nl = s->nl, nc = s->nc;
    if (nl > 0) {
      if (mocap__chol(nl, s->Hll)) { if (getenv("MOCAP_DEBUG")) fprintf(stderr, "Hll stage %d\n", t); return MOCAP_SINGULAR; }
      mocap__trsm_lln(nl, nx, s->Hll, s->Hlx);   /* W  = L^-1 H_lx */
      mocap__trsm_lln(nl, nb, s->Hll, s->Hlb);   /* Wb = L^-1 H_lb */
      mocap__trsv(nl, s->Hll, s->gl, 0);         /* y_l = L^-1 (-g_l) */
      /* S_x -= W^T W, F -= W^T Wb, Hbb -= Wb^T Wb; rhs -= W^T y_l. */
      mocap__syrk_t(nx, nl, -1.0, s->Hlx, s->Hxx);
      mocap__gemm_tn(nx, nb, nl, -1.0, s->Hlx, s->Hlb, s->Hxb);
      mocap__syrk_t(nb, nl, -1.0, s->Hlb, k->Hbb);
      mocap__gemv(nl, nx, -1.0, s->Hlx, s->gl, s->gx, 1);
      mocap__gemv(nl, nb, -1.0, s->Hlb, s->gl, k->gb, 1);
      if (nc > 0) {
        /* V = L^-1 A^T, M = V^T V = L_M L_M^T. */
        for (int a = 0; a < nc; ++a)
          for (int b = 0; b < nl; ++b) s->V[(size_t)a * (size_t)nl + (size_t)b] = s->A[(size_t)b * (size_t)nc + (size_t)a];
        mocap__trsm_lln(nl, nc, s->Hll, s->V);
        memset(s->M, 0, (size_t)nc * (size_t)nc * sizeof *s->M);
        mocap__syrk_t(nc, nl, 1.0, s->V, s->M);
        if (mocap__chol(nc, s->M)) { if (getenv("MOCAP_DEBUG")) fprintf(stderr, "M stage %d\n", t); return MOCAP_SINGULAR; }
        /* Z = L_M^-1 V^T W, Zb = L_M^-1 V^T Wb, z = L_M^-1 (V^T y_l + c). */
        memset(k->Z, 0, (size_t)nc * (size_t)nx * sizeof *k->Z);
        mocap__gemm_tn(nc, nx, nl, 1.0, s->V, s->Hlx, k->Z);
        mocap__trsm_lln(nc, nx, s->M, k->Z);
        memset(k->Zb, 0, (size_t)nc * (size_t)nb * sizeof *k->Zb);
        mocap__gemm_tn(nc, nb, nl, 1.0, s->V, s->Hlb, k->Zb);
        mocap__trsm_lln(nc, nb, s->M, k->Zb);
        double *z = k->tmp;
        memcpy(z, s->c, (size_t)nc * sizeof *z);
        mocap__gemv(nl, nc, 1.0, s->V, s->gl, z, 1);
        mocap__trsv(nc, s->M, z, 0);
        /* S_x += Z^T Z, F += Z^T Zb, Hbb += Zb^T Zb; rhs += Z^T z. */
        mocap__syrk_t(nx, nc, 1.0, k->Z, s->Hxx);
        mocap__gemm_tn(nx, nb, nc, 1.0, k->Z, k->Zb, s->Hxb);
        mocap__syrk_t(nb, nc, 1.0, k->Zb, k->Hbb);
        mocap__gemv(nc, nx, 1.0, k->Z, z, s->gx, 1);
        mocap__gemv(nc, nb, 1.0, k->Zb, z, k->gb, 1);
      }
    }
    if (t > 0) {
      stage_t *pv = &k->st[t - 1];
      /* D_t -= U^T U, F_t -= U^T E, r_t -= U^T y (U = previous C, E = previous Hxb). */
      mocap__syrk_t(nx, pv->nx, -1.0, pv->C, s->Hxx);
      mocap__gemm_tn(nx, nb, pv->nx, -1.0, pv->C, pv->Hxb, s->Hxb);
      mocap__gemv(pv->nx, nx, -1.0, pv->C, pv->gx, s->gx, 1);
    }
    if (getenv("MOCAP_DUMP") && t == S - 1) { FILE *df = fopen(getenv("MOCAP_DUMP"), "w"); for (int a = 0; a < nx * nx; ++a) fprintf(df, "%.17g\n", s->Hxx[a]); fclose(df); }
    { int inf = mocap__chol(nx, s->Hxx); if (inf) { if (getenv("MOCAP_DEBUG")) fprintf(stderr, "D stage %d nx %d pivot %d\n", t, nx, inf); return MOCAP_SINGULAR; } }
    mocap__trsm_lln(nx, s->nxn, s->Hxx, s->C);  /* U_t = L_t^-1 C_t */
    mocap__trsm_lln(nx, nb, s->Hxx, s->Hxb);    /* E_t = L_t^-1 F_t */
    mocap__trsv(nx, s->Hxx, s->gx, 0);          /* y_t = L_t^-1 r_t */
    mocap__syrk_t(nb, nx, -1.0, s->Hxb, k->Hbb);
    mocap__gemv(nx, nb, -1.0, s->Hxb, s->gx, k->gb, 1);
  }
  /* Border. */
  if (nb > 0) {
    if (mocap__chol(nb, k->Hbb)) { if (getenv("MOCAP_DEBUG")) fprintf(stderr, "border\n"); return MOCAP_SINGULAR; }
    memcpy(k->db, k->gb, (size_t)nb * sizeof *k->db);
    mocap__trsv(nb, k->Hbb, k->db, 0);
    mocap__trsv(nb, k->Hbb, k->db, 1);
  }
  /* Backward pass: dx_t = L_t^-T (y_t - U_t dx_{t+1} - E_t db). */
  for (int t = S - 1; t >= 0; --t) {
    stage_t *s = &k->st[t];
    double *x = k->xsol + k->xoff[t];
    memcpy(x, s->gx, (size_t)s->nx * sizeof *x);
    if (t + 1 < S) mocap__gemv(s->nx, s->nxn, -1.0, s->C, k->xsol + k->xoff[t + 1], x, 0);
    mocap__gemv(s->nx, nb, -1.0, s->Hxb, k->db, x, 0);
    mocap__trsv(s->nx, s->Hxx, x, 1);
  }
  /* Local recovery: u = y_l - W dx - Wb db; nu = L_M^-T L_M^-1 (V^T u + c);
   * dl = L^-T (u - V nu). Then scatter everything to the global layout. */
  const mocap_problem *p = k->p;
  for (int t = 0; t < S; ++t) {
    stage_t *s = &k->st[t];
    const double *x = k->xsol + k->xoff[t];
    if (s->nl > 0) {
      double *u = s->gl;
      mocap__gemv(s->nl, s->nx, -1.0, s->Hlx, x, u, 0);
      mocap__gemv(s->nl, nb, -1.0, s->Hlb, k->db, u, 0);
      if (s->nc > 0) {
        double *z = s->c; /* reuse c as nu of this stage */
        mocap__gemv(s->nl, s->nc, 1.0, s->V, u, z, 1);
        mocap__trsv(s->nc, s->M, z, 0);
        mocap__trsv(s->nc, s->M, z, 1);
        mocap__gemv(s->nl, s->nc, -1.0, s->V, z, u, 0);
      }
      mocap__trsv(s->nl, s->Hll, u, 1);
    }
  }
  for (size_t i = 0; i < p->n_blocks; ++i) {
    const slot_t *sl = &k->slot[i];
    if (sl->kind == K_CONST) continue;
    const double *src = sl->kind == K_B ? k->db + sl->off
                        : sl->kind == K_X ? k->xsol + k->xoff[sl->stage] + sl->off
                                          : k->st[sl->stage].gl + sl->off;
    memcpy(dx + k->L->var_off[i], src, (size_t)sl->size * sizeof *dx);
  }
  for (size_t c = 0; c < p->n_con; ++c) {
    const int *bl = mocap__term_blocks(p, &p->con[c]);
    int stage = -1;
    for (int i = 0; i < p->con[c].n_blocks && stage < 0; ++i)
      if (k->slot[bl[i]].kind != K_CONST) stage = k->slot[bl[i]].stage;
    memcpy(nu + k->L->con_off[c], k->st[stage].c + k->con_row[c], (size_t)p->con[c].n_res * sizeof *nu);
  }
  for (size_t i = 0; i < k->L->n_var; ++i)
    if (!isfinite(dx[i])) return MOCAP_NAN;
  return MOCAP_OK;
}
