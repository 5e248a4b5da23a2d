/* riccati/internal.h (internal to riccati/): the structured KKT back end's
 * dimensions, workspace and per-stage state, shared by its files:
 *
 *   structure.c    create: the stage structure of the problem, as numbered
 *                  steps; the layout of the stage buffers and the store
 *   tree.c         create: the local blocks' tree, stage by stage
 *   assemble.c     the Gauss-Newton model of a stage into its buffers
 *   local_dense.c  \
 *   local_tree.c    > the local elimination of a stage, one variant each:
 *   local_kkt.c    /  {store_sizes, factor, fwd, store, bwd} (ric_local_ops)
 *   recursion.c    the Riccati recursion over the stages: factor_stage (the
 *                  Schur complement onto x_t, D_t), the sweep, the
 *                  checkpoints and chunks, the step pass; the backend.h ops
 *   partition.c    the horizon in two parts eliminated from both ends at
 *                  once (each in a thread), their join at the middle stage
 *
 * Per stage t the variables split into the coupled state x_t (blocks in
 * terms that span stages t and t+1), the local variables l_t (all other
 * staged blocks) with their constraints, and the global border b
 * (docs/solver.md, docs/local_elimination.md). All dense blocks are
 * column-major. */
#ifndef MOCAP__RICCATI_INTERNAL_H
#define MOCAP__RICCATI_INTERNAL_H

#include <stddef.h>

#include "solvers/gn/backend.h"
#include "solvers/gn/riccati.h"

/* rho = MOCAP__RICCATI_AL_SCALE * max diag(H_ll) / max diag(A^T A) per stage:
 * the augmented-Lagrangian weight of the local elimination (local_dense.c,
 * local_tree.c). Any rho > 0 gives the same solution; this one scales A^T A
 * to H_ll's largest diagonal entry, which keeps H_ll + rho A^T A well
 * conditioned where some local variables have no cost of their own. */
#define MOCAP__RICCATI_AL_SCALE 1.0

/* After this many restarts of a factorisation for a rank-deficient node
 * (MOCAP__PIVOT_CONSTRAINT_RANK), every KKT-tree stage switches to the
 * range-space tree, so that at most this many sweeps are repeated. */
#define MOCAP__RICCATI_RANK_RESTARTS 2

/* What a block is to the recursion. */
enum { RIC_CONST = 0, RIC_X = 1, RIC_L = 2, RIC_B = 3 };

/* How a stage's local block is eliminated (docs/local_elimination.md). */
typedef enum ric_variant {
  RIC_DENSE = 0,   /* range-space Schur complement, dense, in the problem's block order */
  RIC_TREE_RS = 1, /* the same node by node along the kinematic tree, M dense */
  RIC_TREE_KKT = 2 /* the whole local KKT block node by node (no dense M) */
} ric_variant;

typedef struct ric_slot {
  int kind, stage, off, size; /* size = tangent size */
  int lxoff;                  /* X blocks: offset in the stage's compressed H_lx columns, -1 if none */
} ric_slot;

typedef struct ric_stage {
  int nx, nl, nc, nxn, nlx, has_lb; /* sizes of x_t, l_t, the constraints, x_{t+1}, the compressed H_lx; H_lb != 0 */
  int nxp;                    /* size of x_{t-1} (0 for the first stage) */
  size_t goff, coff;          /* offsets of the stage's g_l (glo, lsol) and multipliers (nusol) */
  int *lxmap;                 /* nlx: compressed column -> x coordinate */
  /* C_t's column c (x_{t+1} coordinate c) is nonzero only in rows
   * [clo[c], chi[c]) of x_t; clo is non-decreasing (create). */
  int *clo, *chi;
  /* The same for C_{t-1}^T (rows x_t, columns x_{t-1}: what the recursion
   * running backwards in time couples stage t to), blo non-decreasing. */
  int *blo, *bhi;
  int *wlo;                   /* nlx: first row of l_t each compressed H_lx column can meet, non-decreasing */
  size_t ccnt;                /* entries of C_t (or of C_{t-1}^T, the larger) in those ranges */
  double rho;                 /* augmented-Lagrangian weight of the last factorisation */
  /* The local elimination and, for the tree variants (tree.c), nn nodes:
   * tn holds off[nn+1] (first local coordinate of each node, in postorder),
   * par[nn] (parent or -1), the ranges [wlo, whi) of compressed H_lx columns
   * and [vlo, vhi) of constraint rows nonzero at each node after L^-1, and
   * [olo, ohi) the constraint rows whose lowest node it is (TN_* below). */
  ric_variant variant;
  int nn;
  size_t tno;
  const int *tn;
  size_t sLl, sW, sV, sM;     /* doubles of L_ll, W, V and L_M in the store (compact for a tree stage) */
  /* working buffer; Hxb (nx x nb) and C (nx x max(nxn, nxp)) are adjacent:
   * [F | C], C holding C_t (forward) or C_{t-1}^T (backward) */
  double *Hxx, *C, *Hxb, *Hll, *Hlx, *Hlb, *A, *V, *M;
  /* right-hand-side pool */
  double *gx, *gl, *c;
} ric_stage;

#define TN_OFF(s) ((s)->tn)
#define TN_PAR(s) ((s)->tn + (s)->nn + 1)
#define TN_WLO(s) ((s)->tn + 2 * (s)->nn + 1)
#define TN_WHI(s) ((s)->tn + 3 * (s)->nn + 1)
#define TN_VLO(s) ((s)->tn + 4 * (s)->nn + 1)
#define TN_VHI(s) ((s)->tn + 5 * (s)->nn + 1)
#define TN_OLO(s) ((s)->tn + 6 * (s)->nn + 1)
#define TN_OHI(s) ((s)->tn + 7 * (s)->nn + 1)
#define TN_BLO(s) ((s)->tn + 8 * (s)->nn + 1)
#define TN_BHI(s) ((s)->tn + 9 * (s)->nn + 1)

/* Stage t's slot of the compact store: the factors packed (lower triangles
 * by columns), C_t by its column ranges, the rest dense; for a tree stage
 * L_ll, W and V node by node (the variant's store). */
/* Whether stage s's store keeps H_lb's eliminated columns dense (Wb): the
 * dense and range-space variants do; the KKT tree keeps them node by node
 * with its W. */
static inline int mocap__ric_keeps_wb(const ric_stage *s) { return s->has_lb && s->variant != RIC_TREE_KKT; }

typedef struct ric_store {
  double *Lx, *Cc, *E, *y, *Ll, *W, *Wb, *V, *M, *yl, *c;
} ric_store;

struct mocap__kkt_riccati {
  const mocap_problem *p;
  const mocap__layout *L;
  mocap__backend_config cfg;   /* the budget, the local elimination */
  mocap__curv_gate *gate;      /* which constraint terms' curvature is added (policy.h) */
  int n_stages, nb;            /* stages; coordinates of the border (the global blocks) */
  ric_stage *stage;
  ric_slot *slot;              /* per block */
  int *res_order, *res_start;  /* residuals grouped by first stage; group n_stages = no stage (global) */
  int *con_order, *con_start;  /* constraints grouped by stage */
  int *con_stage, *con_row;
  int *lxmap_pool;             /* the stages' lxmap */
  double *Hbb, *gb, *db;       /* the border's Schur complement, right-hand side, solution */
  /* Working stage buffers: n_work (3: stages t-1, t, t+1) of work_mat
   * doubles of matrices (work_mpool) and work_rhs of right-hand sides
   * (work_rpool), each sized for the largest stage (bind_stage). */
  int n_work;
  double *work_mpool, *work_rpool;
  size_t work_mat, work_rhs, mlen, rlen;
  /* Scratch: tmp_lx nlx x nlx (W^T W, and nlx x nb, nb x nb products),
   * tmp_c nc x (nlx + nb) (Z, Zb; the KKT tree's Y2), tmp_schur
   * (nx + nb)^2 ([E U]^T [E U], then D_t's copy), tmp_vec vectors, scratch
   * one term's evaluation. */
  double *scratch, *tmp_vec, *tmp_lx, *tmp_c, *tmp_schur;
  double *xsol, *lsol, *nusol; /* per stage: x, local and multiplier solutions */
  double *glo;                 /* per stage: the assembled -g_l (for pd_norm and model) */
  double *gxo;                 /* per stage: the assembled -g_x (model), at xoff */
  double *cval;                /* n_con: the constraint values in layout order (model) */
  double con_sq;               /* |c|^2 at the last factorisation's point */
  double *gbf;                 /* border right-hand side: the forward sweep's updates */
  size_t *xoff;                /* per stage: offset of x_t in xsol */
  /* The compact store of what the backward sweep needs: chunk slots of
   * store_len doubles (chunk = n_stages, or chunks of that many stages with
   * checkpoints ckpt of ck_len doubles at their starts). */
  int chunk, chunked, recompute; /* recompute: re-factorising a chunk in the step pass */
  size_t store_len, ck_len;
  size_t len_lx, len_c, len_schur, len_vec, len_scratch; /* doubles of the scratch buffers */
  double *ckpt, *store;
  int *cpat_pool, *wpat_pool;  /* the C_t and H_lx patterns (clo, chi, wlo) */
  int *bpat_pool;              /* the C_{t-1}^T patterns (blo, bhi) */
  /* The recursion this struct runs (partition.c): over the stages
   * [pt0, pt1), forward in time (dir +1, stage t after t-1) or backward
   * (dir -1, stage t after t+1). With one part it is the whole horizon,
   * forward. With two, the back end holds two such structs (parts, each a
   * copy of this one with its own stage array, buffers, scratch, store and
   * border accumulators) and joins them at the stage join (partition.c). */
  int dir, pt0, pt1, join;     /* join: this part's stage that the join finishes (-1: none) */
  int n_parts;                 /* of the back end: 1 or 2 */
  int threads;                 /* of the back end: threads the parts run in (1 or 2) */
  struct mocap__kkt_riccati *parts[2];
  unsigned char *res_span;     /* per residual: it spans two stages (the join re-assembles those) */
  int *node_pool, ntree;       /* the stages' node arrays; stages eliminated along their tree */
  size_t node_len;
  int rank_switches;           /* factorisations restarted for a rank-deficient node */
  double reg, pd_sq;           /* damping of the last factorisation; |g_x|^2 + |c|^2 + |g_b|^2 there */
  const double *override;      /* the residual override of the last factorisation (backend.h) */
  mocap__pivot_failure failure; /* where the last factorisation failed */
  double *nucur;               /* n_con: the multipliers of the constraint curvature (set_multipliers) */
  int curv;                    /* add the constraint curvature to H_ll */
  size_t bytes;
  int factored;
  int kept;                    /* the store holds the last successful factorisation's factors (step keeps them) */
  double t_asm, t_lin;
};
typedef struct mocap__kkt_riccati ric_t;

/* A stage's local elimination (local_*.c). */
typedef struct ric_local_ops {
  /* the store's doubles of L_ll, W, V and L_M (s->sLl, sW, sV, sM) */
  void (*store_sizes)(ric_stage *s);
  /* H_ll + rho A^T A and the Schur complement onto x_t (into Hxx, Hxb and
   * the border); MOCAP_SINGULAR with the failure recorded (ric_fail) */
  int (*factor)(ric_t *k, ric_stage *s, int t);
  /* the local part of the forward substitution (gbf: the border's updates, NULL when re-factorising) */
  void (*fwd)(ric_t *k, ric_stage *s, double *gbf);
  /* what the backward sweep needs of the local factors, into the store slot */
  void (*store)(const ric_t *k, const ric_stage *s, ric_store *o);
  /* the local variables and multipliers from x_t's part xl (and k->db) */
  void (*bwd)(ric_t *k, const ric_stage *s, const ric_store *o, const double *xl);
} ric_local_ops;

extern const ric_local_ops mocap__ric_local_dense, mocap__ric_local_tree, mocap__ric_local_kkt;
const ric_local_ops *mocap__ric_local(ric_variant v);

/* structure.c */
void mocap__ric_destroy(void *impl);
ric_store mocap__ric_store_of(const ric_t *k, int t);
size_t mocap__ric_store_size(const ric_stage *s, size_t nb);
/* A part's buffers: the working stage buffers, its store (all its stages
 * within budget bytes, else chunks) and checkpoints, the scratch; their
 * bytes, 0 when out of memory. */
size_t mocap__ric_part_buffers(ric_t *k, size_t budget);
void mocap__ric_free_part_buffers(ric_t *k);
void mocap__ric_bind_stage(ric_t *k, int t);
/* tree.c: the local blocks' tree of every stage (may reorder the stages'
 * local blocks, constraint rows and compressed columns); MOCAP_E_NOMEM */
int mocap__ric_tree_analyse(ric_t *k, mocap__riccati_local mode);

/* assemble.c */
void mocap__ric_zero_stage(ric_t *k, int t);
int mocap__ric_acc_residual(ric_t *k, size_t n, double *cost);
int mocap__ric_acc_constraint(ric_t *k, size_t n, double *viol);
/* Hxx (lower) += alpha * T (nlx x nlx, lower) scattered through lxmap. */
void mocap__ric_scatter_sym(ric_stage *s, const double *T, double alpha);
/* Hxb rows lxmap += alpha * T (nlx x nb). */
void mocap__ric_scatter_rows(ric_stage *s, const double *T, int nb, double alpha);

/* local_dense.c, shared with local_tree.c: the range-space Schur updates of
 * H_xx, H_xb and the border from W, Wb (tmp_lx = W^T W made) and from
 * Z = V^T W (in tmp_c, L_M made). */
void mocap__ric_rs_w_update(ric_t *k, ric_stage *s);
void mocap__ric_rs_z_update(ric_t *k, ric_stage *s);
/* local_tree.c, shared with local_kkt.c: rho from the node blocks of A and
 * H_ll += rho A^T A on them; g_l += rho A^T (-c) on them. */
void mocap__ric_tree_al(ric_t *k, ric_stage *s);
void mocap__ric_tree_al_rhs(ric_stage *s);

/* recursion.c: the stage operations in this part's direction (k->dir),
 * for partition.c. The predecessor pv of stage t is the stage factorised
 * before it (t - dir), NULL for the part's first. */
/* Adds reg, eliminates the local block, and the Schur update from pv. */
int mocap__ric_factor_begin(ric_t *k, int t, const ric_stage *pv, double reg);
/* D_t's Cholesky (a failed pivot fails the factorisation), [E_t | U_t] on
 * the nsucc coupled columns (0: no successor); the last stage of the whole
 * order subtracts its E^T E from the border. */
int mocap__ric_factor_end(ric_t *k, int t, int nsucc, int last);
/* The Schur update of stage s from the factorised stage pv (pv's [E | U]
 * meets s) into s's D_t, F_t and the border. */
void mocap__ric_schur_update(ric_t *k, ric_stage *s, const ric_stage *pv, int pdir);
/* The forward substitution's parts: the local one and r_t -= U_pv^T y_pv;
 * then y_t = L_t^-1 r_t and the border's update. */
void mocap__ric_fwd_begin(ric_t *k, int t, const ric_stage *pv);
void mocap__ric_fwd_rhs(ric_stage *s, const ric_stage *pv, int pv_dir);
void mocap__ric_fwd_end(ric_t *k, int t);
void mocap__ric_store_stage(ric_t *k, int t);
/* The sweep over this part's processing indices [i0, i1) (i = 0 is the
 * part's first stage), and the step pass's backward substitution over them. */
int mocap__ric_sweep(ric_t *k, int i0, int i1, double *c_sum, double *v_max, double *t_fact);
void mocap__ric_bwd_chunk(ric_t *k, int i0, int i1);
/* The step pass over one part: its chunks from the last factorised back,
 * re-factorising each but the last from its checkpoint. */
int mocap__ric_part_step(ric_t *k);
/* The stage of this part at processing index i. */
static inline int mocap__ric_stage_at(const ric_t *k, int i) { return k->dir > 0 ? k->pt0 + i : k->pt1 - 1 - i; }
/* The coupled columns of stage s towards the part's successor of it, and their row ranges. */
static inline int mocap__ric_nsucc(const ric_t *k, const ric_stage *s) { return k->dir > 0 ? s->nxn : s->nxp; }
static inline const int *mocap__ric_succ_lo(int dir, const ric_stage *s) { return dir > 0 ? s->clo : s->blo; }
static inline const int *mocap__ric_succ_hi(int dir, const ric_stage *s) { return dir > 0 ? s->chi : s->bhi; }

/* partition.c */
/* The parts (threads = the configuration's; 1 keeps the back end one
 * forward recursion); MOCAP_E_NOMEM. Called at the end of create. */
int mocap__ric_partition_create(ric_t *k, int threads, size_t budget);
void mocap__ric_partition_destroy(ric_t *k);
/* The factorisation sweep of both parts (in their threads) and their join;
 * the cost, violation and times summed. */
int mocap__ric_partition_factor(ric_t *k, double *c_sum, double *v_max, double *t_fact);
/* The step pass of both parts, after the border's solution. */
int mocap__ric_partition_step(ric_t *k);
/* Runs body(0) and body(1), one per part, in two threads when the back end
 * has them (k->threads > 1), else one after the other. */
#ifdef _OPENMP
#define MOCAP__RIC_RUN_PARTS(k, body)                                \
  do {                                                               \
    if ((k)->threads > 1) {                                          \
      _Pragma("omp parallel for num_threads(2) schedule(static, 1)") \
      for (int p_ = 0; p_ < 2; ++p_) body(p_);                       \
    } else {                                                         \
      for (int p_ = 0; p_ < 2; ++p_) body(p_);                       \
    }                                                                \
  } while (0)
#else
#define MOCAP__RIC_RUN_PARTS(k, body) \
  for (int p_ = 0; p_ < 2; ++p_) body(p_)
#endif
/* Whether the BLAS in the process may be called from several threads at
 * once (partition.c; Debian's serial OpenBLAS may not). */
int mocap__ric_blas_thread_safe(void);

/* recursion.c: the backend.h interface */
extern const mocap__backend_ops mocap__ric_ops;
/* recursion.c: records where a factorisation failed; returns MOCAP_SINGULAR. */
int mocap__ric_fail(ric_t *k, int stage, mocap__pivot_kind kind);

#endif
