/* partition.c: the horizon factorised from both ends at once (riccati/
 * internal.h; docs/solver.md, "Threads").
 *
 * The reduced system is block tridiagonal in x_0 ... x_{S-1} with the border
 * b. With two parts, part 0 runs the forward recursion over [0, m) and part 1
 * the same recursion backwards in time over [m, S) (stage t after t+1, the
 * coupling C_{t-1}^T in place of C_t), each in its own thread, with its own
 * copy of the stage array, buffers, scratch, store and border accumulators.
 * Both leave their Schur complements on the middle stage x_m: part 1 begins
 * stage m (its local elimination and the update from stage m+1), and the
 * join finishes it with the update from stage m-1 of part 0 and factorises
 * it as the last stage of the order. That is an exact block Cholesky of the
 * same matrix in another order (a two-way, "meet in the middle" Riccati:
 * the partitioned Riccati of Nielsen & Axehill with two parts, whose
 * reduced system is the single stage m), with no more flops than the
 * sequential one: only stage m-1's terms that span into m are evaluated
 * twice. The step pass then solves x_m, and both parts substitute outwards
 * from it at once (part 0 down to 0, part 1 up to S-1), re-factorising their
 * chunks from their checkpoints when they are chunked.
 *
 * More than two parts would need middle parts carrying both of their
 * boundary states through their recursion (about 2.5 times the flops of a
 * stage); (choice) the back end uses at most two, whatever the threads. */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <sched.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>
#ifdef _OPENMP
#include <omp.h>
#endif

#include "core/util.h"
#include "solvers/gn/dense.h"
#include "solvers/gn/riccati/internal.h"

/* Each part has at least this many stages, or the back end keeps one. */
#define MOCAP__RICCATI_MIN_PART_STAGES 4

int mocap__ric_blas_thread_safe(void) {
  /* OpenBLAS reports how it was built: 0 sequential, 1 pthreads, 2 OpenMP.
   * Its sequential build (Debian's libopenblas0-serial) has no locks around
   * its buffers, and two threads calling it at once got wrong results
   * (docs/batch.md); the threaded builds lock. Other BLAS (reference,
   * ATLAS, BLIS) are reentrant. */
  int (*parallel)(void) = NULL;
  void *sym = dlsym(RTLD_DEFAULT, "openblas_get_parallel");
  memcpy(&parallel, &sym, sizeof parallel);
  return !parallel || parallel() != 0;
}

static int available_cores(void) {
  cpu_set_t set;
  if (sched_getaffinity(0, sizeof set, &set) == 0 && CPU_COUNT(&set) > 0) return CPU_COUNT(&set);
  const long n = sysconf(_SC_NPROCESSORS_ONLN);
  return n > 0 ? (int)n : 1;
}

/* Per residual: it holds coupled blocks of two stages. */
static int residual_spans(ric_t *k) {
  const mocap_problem *p = k->p;
  k->res_span = mocap__calloc(p->n_res + 1, 1);
  if (!k->res_span) return MOCAP_E_NOMEM;
  for (size_t r = 0; r < p->n_res; ++r) {
    const int *bl = mocap__term_blocks(p, &p->res[r]);
    int lo = -1, hi = -1;
    for (int i = 0; i < p->res[r].n_blocks; ++i) {
      const ric_slot *s = &k->slot[bl[i]];
      if (s->kind != RIC_X) continue;
      if (lo < 0 || s->stage < lo) lo = s->stage;
      if (s->stage > hi) hi = s->stage;
    }
    k->res_span[r] = hi > lo;
  }
  return MOCAP_OK;
}

static void free_part(ric_t *q) {
  if (!q) return;
  mocap__ric_free_part_buffers(q);
  mocap__free(q->stage), mocap__free(q->Hbb), mocap__free(q->gb), mocap__free(q->gbf);
  mocap__free(q);
}

void mocap__ric_partition_destroy(ric_t *k) {
  for (int p = 0; p < 2; ++p) {
    free_part(k->parts[p]);
    k->parts[p] = NULL;
  }
}

int mocap__ric_partition_create(ric_t *k, int threads, size_t budget) {
  const int S = k->n_stages;
  k->dir = 1, k->pt0 = 0, k->pt1 = S, k->join = -1, k->n_parts = 1, k->threads = 1;
  if (threads == 0) threads = available_cores();
  if (threads < 2 || S < 2 * MOCAP__RICCATI_MIN_PART_STAGES) {
    const size_t b = mocap__ric_part_buffers(k, budget);
    if (!b) return MOCAP_E_NOMEM;
    k->bytes += b;
    return MOCAP_OK;
  }
  int st = residual_spans(k);
  if (st) return st;
  /* The back end itself assembles the global terms and evaluates pd_norm. */
  k->tmp_vec = mocap__malloc(k->len_vec * sizeof *k->tmp_vec);
  k->scratch = mocap__malloc(k->len_scratch * sizeof *k->scratch);
  if (!k->tmp_vec || !k->scratch) return MOCAP_E_NOMEM;
  k->bytes += (k->len_vec + k->len_scratch) * sizeof(double);
  k->n_parts = 2;
  /* (choice) The parts run in two threads only where the BLAS allows it;
   * otherwise one after the other, which gives the same step. */
  k->threads = mocap__ric_blas_thread_safe() ? 2 : 1;
#ifndef _OPENMP
  k->threads = 1;
#endif
  const int m = S / 2;
  const size_t nb = (size_t)k->nb;
  for (int p = 0; p < 2; ++p) {
    ric_t *q = mocap__malloc(sizeof *q);
    if (!q) return MOCAP_E_NOMEM;
    *q = *k;
    q->parts[0] = q->parts[1] = NULL;
    q->work_mpool = q->work_rpool = q->scratch = q->tmp_vec = q->tmp_lx = q->tmp_c = q->tmp_schur = q->ckpt =
        q->store = NULL;
    q->stage = mocap__malloc((size_t)S * sizeof *q->stage);
    q->Hbb = mocap__malloc((nb * nb + 1) * sizeof *q->Hbb);
    q->gb = mocap__malloc((nb + 1) * sizeof *q->gb);
    q->gbf = mocap__malloc((nb + 1) * sizeof *q->gbf);
    k->parts[p] = q;
    if (!q->stage || !q->Hbb || !q->gb || !q->gbf) return MOCAP_E_NOMEM;
    memcpy(q->stage, k->stage, (size_t)S * sizeof *q->stage);
    q->dir = p == 0 ? 1 : -1;
    q->pt0 = p == 0 ? 0 : m;
    q->pt1 = p == 0 ? m : S;
    q->join = p == 0 ? -1 : m;
    /* The budget shared by the stages. */
    const size_t b = mocap__ric_part_buffers(q, (size_t)((double)budget * (q->pt1 - q->pt0) / S));
    if (!b) return MOCAP_E_NOMEM;
    k->bytes += b + (size_t)S * sizeof *q->stage + (nb * nb + 2 * nb) * sizeof(double);
  }
  return MOCAP_OK;
}

static double now_s(void) {
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* What a factorisation starts a part with: the back end's damping, override
 * and curvature, the variants (a rank switch may have changed them), and
 * zero accumulators. */
static void part_begin(const ric_t *k, ric_t *q) {
  q->reg = k->reg, q->override = k->override, q->curv = k->curv;
  q->recompute = 0, q->pd_sq = 0.0, q->con_sq = 0.0;
  q->failure = (mocap__pivot_failure){-1, MOCAP__PIVOT_NONE};
  for (int t = 0; t < k->n_stages; ++t) {
    ric_stage *d = &q->stage[t];
    const ric_stage *s = &k->stage[t];
    d->variant = s->variant, d->sLl = s->sLl, d->sW = s->sW, d->sV = s->sV, d->sM = s->sM;
  }
  const size_t nb = (size_t)k->nb;
  memset(q->Hbb, 0, nb * nb * sizeof *q->Hbb);
  memset(q->gb, 0, nb * sizeof *q->gb);
  memset(q->gbf, 0, nb * sizeof *q->gbf);
}

typedef struct {
  double c, v, tf;
  int st;
} part_result;

static void part_factor(ric_t *q, part_result *r) {
  r->c = r->v = r->tf = 0.0;
  const int t0 = mocap__ric_stage_at(q, 0);
  mocap__ric_bind_stage(q, t0);
  mocap__ric_zero_stage(q, t0);
  r->st = MOCAP_OK;
  if (q->dir < 0) /* backwards the first stage's own terms come first */
    for (int n = q->res_start[t0]; n < q->res_start[t0 + 1] && !r->st; ++n)
      r->st = mocap__ric_acc_residual(q, (size_t)q->res_order[n], &r->c);
  if (!r->st) r->st = mocap__ric_sweep(q, 0, q->pt1 - q->pt0, &r->c, &r->v, &r->tf);
}

/* Stage m of part 1 (begun: its local elimination, the update from m+1 and
 * the local forward substitution) with the update from stage m-1 of part 0:
 * factorised as the last stage of the order. */
static int join(ric_t *q0, ric_t *q1) {
  const int m = q1->join;
  ric_stage *s = &q1->stage[m];
  const ric_stage *pv = &q0->stage[m - 1];
  mocap__ric_schur_update(q1, s, pv, 1);
  int st = mocap__ric_factor_end(q1, m, 0, 1);
  if (st) return st;
  mocap__ric_fwd_rhs(s, pv, 1);
  mocap__ric_fwd_end(q1, m);
  mocap__ric_store_stage(q1, m);
  return MOCAP_OK;
}

int mocap__ric_partition_factor(ric_t *k, double *c_sum, double *v_max, double *t_fact) {
  ric_t *q0 = k->parts[0], *q1 = k->parts[1];
  part_result r[2];
  part_begin(k, q0);
  part_begin(k, q1);
#define FACTOR_PART(p) part_factor(k->parts[p], &r[p])
  MOCAP__RIC_RUN_PARTS(k, FACTOR_PART);
#undef FACTOR_PART
  for (int p = 0; p < 2; ++p)
    if (r[p].st) {
      k->failure = k->parts[p]->failure;
      return r[p].st;
    }
  const double tf = now_s();
  int st = join(q0, q1);
  /* The parts ran at once: the longer one's factorisation time counts. */
  *t_fact += (r[0].tf > r[1].tf ? r[0].tf : r[1].tf) + (now_s() - tf);
  if (st) {
    k->failure = q1->failure;
    return st;
  }
  /* The parts' sums, in a fixed order. */
  const int nb = k->nb;
  *c_sum += r[0].c + r[1].c;
  *v_max = r[0].v > *v_max ? r[0].v : *v_max;
  *v_max = r[1].v > *v_max ? r[1].v : *v_max;
  for (int p = 0; p < 2; ++p) {
    const ric_t *q = k->parts[p];
    k->pd_sq += q->pd_sq;
    k->con_sq += q->con_sq;
    for (int j = 0; j < nb; ++j) {
      k->gb[j] += q->gb[j];
      k->gbf[j] += q->gbf[j];
      for (int i = j; i < nb; ++i) k->Hbb[(size_t)j * (size_t)nb + (size_t)i] += q->Hbb[(size_t)j * (size_t)nb + (size_t)i];
    }
  }
  return MOCAP_OK;
}

int mocap__ric_partition_step(ric_t *k) {
  ric_t *q1 = k->parts[1];
  {
    /* x_m = L_m^-T (y_m - E_m db), before both parts substitute outwards. */
    const int m = q1->join;
    const ric_stage *s = &q1->stage[m];
    ric_store o = mocap__ric_store_of(q1, m);
    double *x = k->xsol + k->xoff[m];
    memcpy(x, o.y, (size_t)s->nx * sizeof *x);
    mocap__gemv(s->nx, k->nb, -1.0, o.E, k->db, x, 0);
    mocap__tpsv(s->nx, o.Lx, x, 1);
  }
  int st[2];
#define STEP_PART(p) st[p] = mocap__ric_part_step(k->parts[p])
  MOCAP__RIC_RUN_PARTS(k, STEP_PART);
#undef STEP_PART
  return st[0] ? st[0] : st[1];
}
