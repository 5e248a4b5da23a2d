/* recursion.c: the Riccati recursion over the stages (riccati/internal.h)
 * and the back end's backend.h interface.
 *
 * Each stage's local variables are eliminated (local_*.c) onto the coupled
 * state x_t; the reduced block-tridiagonal system in x_0 ... x_{S-1} with
 * the border b is factorised by the block Cholesky recursion
 *   D_t = S_t - U_{t-1}^T U_{t-1},  L_t L_t^T = D_t,
 *   [U_t | E_t] = L_t^-1 [C_t | F_t - U_{t-1}^T E_{t-1}],
 * with the border's Schur complement H_bb - sum E_t^T E_t factorised last;
 * the local variables and multipliers are recovered stage by stage in the
 * backward sweep.
 *
 * Factorisation and solve are separate passes: the solver factorises at a
 * trial point of its line search, reads the primal-dual residual from that
 * assembly, and, when the point is accepted, solves with the factorisation
 * already made. The assembly of stage t and its factorisation run in one
 * sweep (the blocks are factorised while still in cache), and the forward
 * substitution runs inside it (the right-hand sides are assembled with the
 * matrices), so the step pass is the border solve and the backward sweep.
 *
 * Chunks (structure.c): when the store holds chunks of K stages, the
 * factorisation sweep keeps, at the start of each chunk, only what the
 * recursion carries into it ([E|U] and y of the stage before), and the step
 * pass, going backwards chunk by chunk, re-assembles and re-factorises every
 * chunk but the last from its checkpoint (the same operations on the same
 * inputs, so the same factors) before its backward substitution. That costs
 * up to one more assembly and factorisation per step and bounds the memory
 * by the budget, the per-stage solution vectors and S / K checkpoints.
 *
 * Direction (partition.c): the same recursion runs backwards in time over a
 * part of the stages, stage t after t+1, with C_{t-1}^T (rows x_t, its
 * pattern blo/bhi) in place of C_t; every operation below takes the part's
 * direction k->dir and its processing index i (the part's i-th stage,
 * mocap__ric_stage_at), and with one part (forward over all stages) does
 * exactly what it did before the parts. */
#define _POSIX_C_SOURCE 200809L
#include <math.h>
#include <string.h>
#include <time.h>

#include "solvers/gn/dense.h"
#include "solvers/gn/riccati/internal.h"

static double now_s(void) {
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

int mocap__ric_fail(ric_t *k, int stage, mocap__pivot_kind kind) {
  k->failure.stage = stage;
  k->failure.kind = kind;
  return MOCAP_SINGULAR;
}

/* Adds the damping to stage t's diagonals, eliminates its local block (its
 * variant, local_*.c) onto x_t and makes the Schur update from pv. */
int mocap__ric_factor_begin(ric_t *k, int t, const ric_stage *pv, double reg) {
  ric_stage *s = &k->stage[t];
  for (int i = 0; i < s->nx; ++i) s->Hxx[(size_t)i * (size_t)s->nx + (size_t)i] += reg;
  for (int i = 0; i < s->nl; ++i) s->Hll[(size_t)i * (size_t)s->nl + (size_t)i] += reg;
  const int st = mocap__ric_local(s->variant)->factor(k, s, t);
  if (st) return st;
  if (pv) mocap__ric_schur_update(k, s, pv, k->dir);
  return MOCAP_OK;
}

/* [E U]^T [E U] of the predecessor: the border -= E^T E, F_t -= U^T E and
 * D_t -= U^T U. U's column c is zero above row lo[c] (pv's pattern towards
 * s), non-decreasing in c, so row panels [r0, r1) between distinct lo meet
 * only a prefix of the columns: one symmetric rank-k update per panel, the
 * last (all columns) first, overwriting T. pv was factorised by a recursion
 * in direction pdir (+1: pv is stage t-1). */
void mocap__ric_schur_update(ric_t *k, ric_stage *s, const ric_stage *pv, int pdir) {
  const int nb = k->nb, nx = s->nx, n2 = nx + nb, kk = pv->nx;
  double *T = k->tmp_schur;
  if (n2 <= 0 || kk <= 0) return;
  mocap__syrk_panels(kk, nb, nx, mocap__ric_succ_lo(pdir, pv), pv->Hxb, T);
  for (int j = 0; j < nb && !k->recompute; ++j)
    for (int i = j; i < nb; ++i) k->Hbb[(size_t)j * (size_t)nb + (size_t)i] -= T[(size_t)j * (size_t)n2 + (size_t)i];
  for (int j = 0; j < nb; ++j)
    for (int i = 0; i < nx; ++i) s->Hxb[(size_t)j * (size_t)nx + (size_t)i] -= T[(size_t)j * (size_t)n2 + (size_t)(nb + i)];
  for (int j = 0; j < nx; ++j)
    for (int i = j; i < nx; ++i) s->Hxx[(size_t)j * (size_t)nx + (size_t)i] -= T[(size_t)(nb + j) * (size_t)n2 + (size_t)(nb + i)];
}

/* D_t's Cholesky, the coupled columns to the store, [E_t | U_t]. */
int mocap__ric_factor_end(ric_t *k, int t, int nsucc, int last) {
  const int nb = k->nb;
  ric_stage *s = &k->stage[t];
  const int nx = s->nx;
  /* D_t's Cholesky. A pivot that fails (a direction of x_t the costs barely
   * fix) fails the factorisation, and the solver raises its damping
   * (policy.c); a chunk's re-factorisation meets the same pivots. */
  if (mocap__chol(nx, s->Hxx)) return mocap__ric_fail(k, t, MOCAP__PIVOT_COUPLED);
  const int *lo = mocap__ric_succ_lo(k->dir, s), *hi = mocap__ric_succ_hi(k->dir, s);
  {
    /* The coupled block by its column ranges, for the backward sweep
     * (U_t x = L_t^-1 C x). */
    double *cc = mocap__ric_store_of(k, t).Cc;
    for (int j = 0; j < nsucc; ++j) {
      int r0 = lo[j], n = hi[j] - r0;
      memcpy(cc, s->C + (size_t)j * (size_t)nx + (size_t)r0, (size_t)n * sizeof *cc);
      cc += n;
    }
  }
  /* [E_t | U_t] = L_t^-1 [F_t | C], skipping the zero rows. */
  mocap__trsm_runs(nx, s->Hxx, nb, nsucc, lo, s->Hxb);
  if (last && !k->recompute) mocap__syrk_t(nb, nx, -1.0, s->Hxb, k->Hbb); /* the last E^T E */
  return MOCAP_OK;
}

/* The forward substitution of stage t (factorised, its predecessor done):
 * the right-hand sides (-g_x, -g_l, c) become y in place; the border's
 * updates go to gbf (not while re-factorising a chunk: they were made in
 * the sweep). In parts: the local part and the predecessor's, then the
 * triangular solve and the border. */
void mocap__ric_fwd_begin(ric_t *k, int t, const ric_stage *pv) {
  ric_stage *s = &k->stage[t];
  mocap__ric_local(s->variant)->fwd(k, s, k->recompute ? NULL : k->gbf);
  if (pv) mocap__ric_fwd_rhs(s, pv, k->dir);
}

/* r_t -= U^T y_pv (U's column c is zero above row lo[c]). */
void mocap__ric_fwd_rhs(ric_stage *s, const ric_stage *pv, int pv_dir) {
  const int *lo = mocap__ric_succ_lo(pv_dir, pv);
  for (int c = 0; c < s->nx; ++c) {
    const double *u = pv->C + (size_t)c * (size_t)pv->nx;
    double acc = 0.0;
    for (int i = lo[c]; i < pv->nx; ++i) acc += u[i] * pv->gx[i];
    s->gx[c] -= acc;
  }
}

void mocap__ric_fwd_end(ric_t *k, int t) {
  ric_stage *s = &k->stage[t];
  mocap__trsv(s->nx, s->Hxx, s->gx, 0);
  if (!k->recompute) mocap__gemv(s->nx, k->nb, -1.0, s->Hxb, s->gx, k->gbf, 1);
}

/* Copies what the backward sweep needs of stage t (factorised and
 * forward-substituted) to its store slot; C was taken by factor_end. */
void mocap__ric_store_stage(ric_t *k, int t) {
  const ric_stage *s = &k->stage[t];
  ric_store o = mocap__ric_store_of(k, t);
  const size_t nb = (size_t)k->nb, nx = (size_t)s->nx, nl = (size_t)s->nl, nc = (size_t)s->nc;
  mocap__pack_lower(s->nx, s->Hxx, o.Lx);
  memcpy(o.E, s->Hxb, nx * nb * sizeof *o.E);
  memcpy(o.y, s->gx, nx * sizeof *o.y);
  mocap__ric_local(s->variant)->store(k, s, &o);
  if (mocap__ric_keeps_wb(s)) memcpy(o.Wb, s->Hlb, nl * nb * sizeof *o.Wb);
  memcpy(o.yl, s->gl, nl * sizeof *o.yl);
  memcpy(o.c, s->c, nc * sizeof *o.c);
}

/* Whether stage t was factorised with its coupled columns towards the part's
 * successor (not the last stage of the order, not the join's stage). */
static int has_succ(const ric_t *k, int t) {
  return t != k->join && mocap__ric_nsucc(k, &k->stage[t]) > 0 && t + k->dir >= 0 && t + k->dir < k->n_stages;
}

/* The backward substitution of this part's processing indices i1-1 down to
 * i0 (the successor's x known), from the store:
 *   x_t = L_t^-T (y_t - L_t^-1 C x_succ - E_t db),
 * then their local variables and multipliers (the variant's bwd). The join's
 * stage was solved by the join (partition.c). */
void mocap__ric_bwd_chunk(ric_t *k, int i0, int i1) {
  const int nb = k->nb;
  for (int i = i1 - 1; i >= i0; --i) {
    const int t = mocap__ric_stage_at(k, i);
    if (t == k->join) continue;
    const ric_stage *s = &k->stage[t];
    ric_store o = mocap__ric_store_of(k, t);
    double *x = k->xsol + k->xoff[t];
    memcpy(x, o.y, (size_t)s->nx * sizeof *x);
    if (has_succ(k, t)) {
      const int *lo = mocap__ric_succ_lo(k->dir, s), *hi = mocap__ric_succ_hi(k->dir, s);
      const double *xn = k->xsol + k->xoff[t + k->dir], *cc = o.Cc;
      double *w = k->tmp_vec;
      memset(w, 0, (size_t)s->nx * sizeof *w);
      for (int j = 0; j < mocap__ric_nsucc(k, s); ++j) {
        const int r0 = lo[j], n = hi[j] - r0;
        const double a = xn[j];
        for (int r = 0; r < n; ++r) w[r0 + r] += cc[r] * a;
        cc += n;
      }
      mocap__tpsv(s->nx, o.Lx, w, 0);
      for (int r = 0; r < s->nx; ++r) x[r] -= w[r];
    }
    mocap__gemv(s->nx, nb, -1.0, o.E, k->db, x, 0);
    mocap__tpsv(s->nx, o.Lx, x, 1);
  }
  for (int i = i0; i < i1; ++i) {
    const int t = mocap__ric_stage_at(k, i);
    const ric_stage *s = &k->stage[t];
    const double *x = k->xsol + k->xoff[t];
    if (s->nl == 0) continue;
    ric_store o = mocap__ric_store_of(k, t);
    double *xl = k->tmp_vec;
    for (int r = 0; r < s->nlx; ++r) xl[r] = x[s->lxmap[r]];
    mocap__ric_local(s->variant)->bwd(k, s, &o, xl);
  }
}

/* The residuals of group g into the bound stages (the recursion backwards
 * at the join's stage takes only those that span into g+1: the others were
 * assembled by the forward part, and only their stage g needs them). In the
 * main sweep the cost too. */
static int assemble_group(ric_t *k, int g, int spanning_only, double *c_sum) {
  int st = MOCAP_OK;
  for (int n = k->res_start[g]; n < k->res_start[g + 1] && !st; ++n)
    if (!spanning_only || k->res_span[k->res_order[n]]) st = mocap__ric_acc_residual(k, (size_t)k->res_order[n], c_sum);
  return st;
}

/* Backwards, C_{t-1} (assembled in stage t-1's buffer) transposed into
 * stage t's C, over C_t's entries there (stage t+1 took them before). */
static void transpose_coupling(ric_t *k, int t) {
  ric_stage *s = &k->stage[t];
  const ric_stage *q = &k->stage[t - 1];
  for (int j = 0; j < s->nxn; ++j)
    memset(s->C + (size_t)j * (size_t)s->nx + (size_t)s->clo[j], 0, (size_t)(s->chi[j] - s->clo[j]) * sizeof *s->C);
  for (int c = 0; c < s->nx; ++c)
    for (int r = q->clo[c]; r < q->chi[c]; ++r)
      s->C[(size_t)r * (size_t)s->nx + (size_t)c] = q->C[(size_t)c * (size_t)q->nx + (size_t)r];
}

/* Assembles and factorises this part's processing indices [i0, i1) in one
 * sweep: stage t is factorised and forward-substituted while its blocks are
 * still in cache. Forward, the terms whose first stage is t are assembled
 * with stage t (they also reach into t+1); backward, those of t-1 (which
 * reach into t), those of t having come with t+1. The part's first stage
 * must be bound and zeroed (and backward its group assembled), and (i0 > 0)
 * its predecessor factorised. In the main sweep (not k->recompute) also the
 * cost, the violation, |g_x|^2 + |c|^2 and the assembled -g_l (for
 * pd_norm), and the checkpoints at chunk starts. The join's stage is only
 * begun (partition.c finishes it). */
int mocap__ric_sweep(ric_t *k, int i0, int i1, double *c_sum, double *v_max, double *t_fact) {
  const int S = k->n_stages, n = k->pt1 - k->pt0;
  int st = MOCAP_OK;
  for (int i = i0; i < i1; ++i) {
    const int t = mocap__ric_stage_at(k, i), tn = t + k->dir;
    if (tn >= 0 && tn < S) {
      mocap__ric_bind_stage(k, tn);
      mocap__ric_zero_stage(k, tn);
    }
    if (k->dir > 0) {
      st = assemble_group(k, t, 0, c_sum);
    } else if (t > 0) {
      /* At the join's stage the spanning terms of t-1 count for the cost
       * and the border in the forward part. */
      const int save = k->recompute;
      double dummy = 0.0;
      if (t == k->join) k->recompute = 1;
      st = assemble_group(k, t - 1, t == k->join, t == k->join ? &dummy : c_sum);
      k->recompute = save;
    }
    if (st) return st;
    for (int m = k->con_start[t]; m < k->con_start[t + 1]; ++m)
      if ((st = mocap__ric_acc_constraint(k, (size_t)k->con_order[m], v_max))) return st;
    if (k->dir < 0 && t > 0 && t != k->join) transpose_coupling(k, t);
    ric_stage *s = &k->stage[t];
    if (!k->recompute) {
      double sq = 0.0, csq = 0.0;
      for (int r = 0; r < s->nx; ++r) sq += s->gx[r] * s->gx[r];
      for (int r = 0; r < s->nc; ++r) csq += s->c[r] * s->c[r];
      k->pd_sq += sq + csq;
      k->con_sq += csq;
      memcpy(k->glo + s->goff, s->gl, (size_t)s->nl * sizeof *s->gl);
      memcpy(k->gxo + k->xoff[t], s->gx, (size_t)s->nx * sizeof *s->gx);
    }
    double tf = now_s();
    const ric_stage *pv = i > 0 ? &k->stage[t - k->dir] : NULL; /* a chunk's from its checkpoint */
    st = mocap__ric_factor_begin(k, t, pv, k->reg);
    if (st == MOCAP_OK && t != k->join)
      st = mocap__ric_factor_end(k, t, has_succ(k, t) ? mocap__ric_nsucc(k, s) : 0, k->n_parts == 1 && t == S - 1);
    if (st == MOCAP_OK) {
      mocap__ric_fwd_begin(k, t, pv);
      if (t != k->join) {
        mocap__ric_fwd_end(k, t);
        mocap__ric_store_stage(k, t);
      }
    }
    *t_fact += now_s() - tf;
    if (st) return st;
    if (k->chunked && !k->recompute && (i + 1) % k->chunk == 0 && i + 1 < n) {
      /* Checkpoint: what the recursion carries into the next stage. */
      double *ck = k->ckpt + (size_t)((i + 1) / k->chunk - 1) * k->ck_len;
      size_t nue = (size_t)s->nx * (size_t)(mocap__ric_nsucc(k, s) + k->nb);
      memcpy(ck, s->Hxb, nue * sizeof *ck); /* [E | U] */
      memcpy(ck + nue, s->gx, (size_t)s->nx * sizeof *ck);
    }
  }
  return st;
}

/* Binds, zeroes and (backward) assembles the part's first stage of a sweep
 * from processing index i0: forward, stage t0 (and its predecessor t0-1 as
 * a scratch that takes the terms of t0-1 reaching into t0); backward, stage
 * t0 with its own group (and the successor t0+1 as the scratch). */
static int begin_at(ric_t *k, int i0, double *c_sum) {
  const int t0 = mocap__ric_stage_at(k, i0), tp = t0 - k->dir;
  mocap__ric_bind_stage(k, t0);
  mocap__ric_zero_stage(k, t0);
  if (i0 > 0) {
    mocap__ric_bind_stage(k, tp);
    mocap__ric_zero_stage(k, tp);
    return assemble_group(k, t0 < tp ? t0 : tp, 0, c_sum);
  }
  return k->dir < 0 ? assemble_group(k, t0, 0, c_sum) : MOCAP_OK;
}

/* Re-assembles and re-factorises the chunk from processing index i0 to i1
 * from its checkpoint (the values are those of the last factorisation). */
static int refactor_chunk(ric_t *k, int i0, int i1) {
  double dummy_c = 0.0, dummy_v = 0.0, t_fact = 0.0;
  k->recompute = 1;
  int st = begin_at(k, i0, &dummy_c);
  if (!st && i0 > 0) {
    /* The checkpoint over the predecessor. */
    ric_stage *pv = &k->stage[mocap__ric_stage_at(k, i0) - k->dir];
    const double *ck = k->ckpt + (size_t)(i0 / k->chunk - 1) * k->ck_len;
    size_t nue = (size_t)pv->nx * (size_t)(mocap__ric_nsucc(k, pv) + k->nb);
    memcpy(pv->Hxb, ck, nue * sizeof *ck);
    memcpy(pv->gx, ck + nue, (size_t)pv->nx * sizeof *ck);
  }
  if (!st) st = mocap__ric_sweep(k, i0, i1, &dummy_c, &dummy_v, &t_fact);
  k->recompute = 0;
  return st;
}

int mocap__ric_part_step(ric_t *k) {
  const int n = k->pt1 - k->pt0;
  if (!k->chunked) {
    mocap__ric_bwd_chunk(k, 0, n);
    return MOCAP_OK;
  }
  const int nchunks = (n + k->chunk - 1) / k->chunk;
  for (int c = nchunks - 1; c >= 0; --c) {
    const int i0 = c * k->chunk, i1 = i0 + k->chunk < n ? i0 + k->chunk : n;
    if (c < nchunks - 1) { /* the last chunk is still in its buffers */
      int st = refactor_chunk(k, i0, i1);
      if (st) return st; /* not met: the sweep's operations again */
    }
    mocap__ric_bwd_chunk(k, i0, i1);
  }
  return MOCAP_OK;
}

/* The step pass: the border solve, then the backward sweep (chunk by chunk,
 * re-factorising each but the last when chunked); the solution scattered to
 * dx and nu. */
static int solve_rhs(ric_t *k, double *dx, double *nu) {
  const int nb = k->nb;
  if (nb > 0) {
    for (int i = 0; i < nb; ++i) k->db[i] = k->gb[i] + k->gbf[i];
    mocap__trsv(nb, k->Hbb, k->db, 0);
    mocap__trsv(nb, k->Hbb, k->db, 1);
  }
  int st = k->n_parts > 1 ? mocap__ric_partition_step(k) : mocap__ric_part_step(k);
  if (st) return st;
  const mocap_problem *p = k->p;
  for (size_t i = 0; i < p->n_blocks; ++i) {
    const ric_slot *sl = &k->slot[i];
    if (sl->kind == RIC_CONST) continue;
    const double *src = sl->kind == RIC_B ? k->db + sl->off
                        : sl->kind == RIC_X ? k->xsol + k->xoff[sl->stage] + sl->off
                                          : k->lsol + k->stage[sl->stage].goff + sl->off;
    memcpy(dx + k->L->var_off[i], src, (size_t)sl->size * sizeof *dx);
  }
  for (size_t c = 0; c < p->n_con; ++c)
    memcpy(nu + k->L->con_off[c], k->nusol + k->stage[k->con_stage[c]].coff + k->con_row[c],
           (size_t)p->con[c].n_res * sizeof *nu);
  for (size_t i = 0; i < k->L->n_var; ++i)
    if (!isfinite(dx[i])) return MOCAP_NAN;
  return MOCAP_OK;
}

/* The stage buffers may have been reused, so the constraint Jacobians are
 * evaluated again (at the same values; cheap next to an assembly). */
static int ric_pd_norm(void *impl, const double *nu, double *out) {
  const ric_t *k = impl;
  if (!k->factored) return MOCAP_E_INVALID;
  const mocap_problem *p = k->p;
  double sq = k->pd_sq;
  double *gl = k->tmp_vec, *r = k->scratch, *jmem = k->scratch + MOCAP_PROBLEM_MAX_RESIDUALS;
  double *J[MOCAP_PROBLEM_MAX_TERM_BLOCKS];
  int cols[MOCAP_PROBLEM_MAX_TERM_BLOCKS];
  for (int t = 0; t < k->n_stages; ++t) {
    const ric_stage *s = &k->stage[t];
    /* g_l + A^T nu (glo holds -g_l). */
    for (int i = 0; i < s->nl; ++i) gl[i] = -k->glo[s->goff + i];
    for (int n = k->con_start[t]; n < k->con_start[t + 1]; ++n) {
      int c = k->con_order[n];
      const mocap__term *tm = &p->con[c];
      const int *bl = mocap__term_blocks(p, tm);
      if (!mocap__term_eval_free(p, tm, r, J, cols, jmem, NULL, NULL)) return MOCAP_E_INVALID;
      const double *nuc = nu + k->L->con_off[c];
      for (int i = 0; i < tm->n_blocks; ++i) {
        const ric_slot *si = &k->slot[bl[i]];
        if (si->kind == RIC_CONST) continue;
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

/* One sweep of assembly, factorisation and forward substitution over the
 * stages (with two parts, both at once and their join), then the border.
 * The cost, violation and right-hand-side norms are kept for pd_norm. */
static int factor_sweep(ric_t *k, double reg, double *c_sum, double *v_max, double *t_fact) {
  const int S = k->n_stages;
  int st = MOCAP_OK;
  *c_sum = 0.0, *v_max = 0.0;
  k->factored = 0;
  k->kept = 0;
  k->recompute = 0;
  k->reg = reg;
  k->pd_sq = 0.0;
  k->con_sq = 0.0;
  k->failure = (mocap__pivot_failure){-1, MOCAP__PIVOT_NONE};
  mocap__curv_gate_begin(k->gate);
  memset(k->Hbb, 0, (size_t)k->nb * (size_t)k->nb * sizeof *k->Hbb);
  memset(k->gb, 0, (size_t)k->nb * sizeof *k->gb);
  memset(k->gbf, 0, (size_t)k->nb * sizeof *k->gbf);
  /* Global terms first: they touch only the border. */
  for (int n = k->res_start[S]; n < k->res_start[S + 1]; ++n)
    if ((st = mocap__ric_acc_residual(k, (size_t)k->res_order[n], c_sum))) return st;
  if (k->n_parts > 1) {
    st = mocap__ric_partition_factor(k, c_sum, v_max, t_fact);
  } else {
    if ((st = begin_at(k, 0, c_sum))) return st;
    st = mocap__ric_sweep(k, 0, S, c_sum, v_max, t_fact);
  }
  if (st) return st;
  if (!isfinite(*c_sum) || !isfinite(*v_max)) return MOCAP_NAN;
  double tf = now_s();
  for (int i = 0; i < k->nb; ++i) k->pd_sq += k->gb[i] * k->gb[i];
  for (int i = 0; i < k->nb; ++i) k->Hbb[(size_t)i * (size_t)k->nb + (size_t)i] += reg;
  if (k->nb > 0 && mocap__chol(k->nb, k->Hbb)) st = mocap__ric_fail(k, -1, MOCAP__PIVOT_BORDER);
  if (st == MOCAP_OK) k->factored = k->kept = 1;
  *t_fact += now_s() - tf;
  return st;
}

/* A KKT-tree stage met a node whose own constraint rows are rank-deficient
 * in its coordinates: that stage, and every stage with the same pattern,
 * switch to the range-space tree for good (their store slots were sized for
 * both layouts); after MOCAP__RICCATI_RANK_RESTARTS such restarts all of
 * them, so that at most a few sweeps are repeated. */
static void switch_rank_stages(ric_t *k, int stage) {
  const int *tn = k->stage[stage].tn, all = ++k->rank_switches > MOCAP__RICCATI_RANK_RESTARTS;
  for (int t = 0; t < k->n_stages; ++t) {
    ric_stage *s = &k->stage[t];
    if (s->variant == RIC_TREE_KKT && (all || s->tn == tn)) {
      s->variant = RIC_TREE_RS;
      mocap__ric_local(s->variant)->store_sizes(s);
    }
  }
}

static int ric_factor(void *impl, double reg, const double *e, double *cost, double *viol) {
  ric_t *k = impl;
  double t_fact = 0.0, t0 = now_s(), c_sum = 0.0, v_max = 0.0;
  k->override = e;
  int st;
  for (;;) {
    st = factor_sweep(k, reg, &c_sum, &v_max, &t_fact);
    if (st != MOCAP_SINGULAR || k->failure.kind != MOCAP__PIVOT_CONSTRAINT_RANK) break;
    switch_rank_stages(k, k->failure.stage);
  }
  *cost = c_sum;
  *viol = v_max;
  k->t_lin += t_fact;
  k->t_asm += now_s() - t0 - t_fact;
  return st;
}

static void ric_set_multipliers(void *impl, const double *nu) {
  ric_t *k = impl;
  k->curv = nu != NULL;
  if (nu) memcpy(k->nucur, nu, k->L->n_con * sizeof *nu);
}

static int ric_step(void *impl, double *dx, double *nu) {
  ric_t *k = impl;
  if (!k->factored) return MOCAP_E_INVALID;
  double t0 = now_s();
  k->factored = 0; /* the pass consumes the right-hand sides */
  int st = solve_rhs(k, dx, nu);
  k->t_lin += now_s() - t0;
  return st;
}

/* g^T dx and nu^T c from the assembled right-hand sides kept by the sweep
 * (gxo, glo and gb hold -g). */
static int ric_model(const void *impl, const double *dx, const double *nu, double *gdx, double *nuc) {
  const ric_t *k = impl;
  const mocap_problem *p = k->p;
  double a = 0.0, b = 0.0;
  for (size_t i = 0; i < p->n_blocks; ++i) {
    const ric_slot *sl = &k->slot[i];
    if (sl->kind == RIC_CONST) continue;
    const double *g = sl->kind == RIC_B ? k->gb + sl->off
                      : sl->kind == RIC_X ? k->gxo + k->xoff[sl->stage] + sl->off
                                        : k->glo + k->stage[sl->stage].goff + sl->off;
    const double *d = dx + k->L->var_off[i];
    for (int j = 0; j < sl->size; ++j) a -= g[j] * d[j];
  }
  for (size_t i = 0; i < k->L->n_con; ++i) b += nu[i] * k->cval[i];
  *gdx = a, *nuc = b;
  return isfinite(a) && isfinite(b) ? MOCAP_OK : MOCAP_NAN;
}

static void ric_stats(const void *impl, mocap__backend_stats *o) {
  const ric_t *k = impl;
  o->assemble_s = k->t_asm;
  o->linear_s = k->t_lin;
  o->bytes = k->bytes;
  o->curvature_terms = mocap__curv_gate_added(k->gate);
  o->threads = k->threads;
  o->failure = k->failure;
  o->con_sq = k->con_sq;
}

const mocap__backend_ops mocap__ric_ops = {"riccati", ric_set_multipliers, ric_factor, ric_pd_norm,
                                           ric_step,  ric_model,          ric_stats, mocap__ric_destroy};

mocap__kkt_riccati *mocap__riccati_of(const mocap__backend *be) {
  return be && be->ops == &mocap__ric_ops ? be->impl : NULL;
}

int mocap__kkt_riccati_chunk(const mocap__kkt_riccati *k) {
  return !k ? 0 : k->parts[0] ? k->parts[0]->chunk : k->chunk;
}

int mocap__riccati_blas_thread_safe(void) { return mocap__ric_blas_thread_safe(); }

int mocap__kkt_riccati_tree_stages(const mocap__kkt_riccati *k, int *kkt) {
  if (kkt) {
    *kkt = 0;
    for (int t = 0; k && t < k->n_stages; ++t) *kkt += k->stage[t].variant == RIC_TREE_KKT;
  }
  return k ? k->ntree : 0;
}
