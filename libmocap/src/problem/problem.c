/* problem.c: the solver-neutral problem description (problem.h): blocks,
 * terms, constraints, evaluation. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "core/util.h"
#include "mocap/quat.h"
#include "problem/problem_internal.h"

#define GROW(ptr, n, cap, type)                                         \
  do {                                                                  \
    if ((n) == (cap)) {                                                 \
      size_t nc = (cap) ? 2 * (cap) : 64;                               \
      type *np = mocap__realloc((ptr), nc * sizeof(type));                     \
      if (!np) return MOCAP_E_NOMEM;                                    \
      (ptr) = np;                                                       \
      (cap) = nc;                                                       \
    }                                                                   \
  } while (0)

int mocap_problem_create(mocap_problem **out) {
  if (!out) return MOCAP_E_INVALID;
  *out = mocap__calloc(1, sizeof **out);
  return *out ? MOCAP_OK : MOCAP_E_NOMEM;
}

void mocap_problem_destroy(mocap_problem **p) {
  if (!p || !*p) return;
  mocap__free((*p)->blocks);
  mocap__free((*p)->res);
  mocap__free((*p)->con);
  mocap__free((*p)->term_blocks);
  mocap__free(*p);
  *p = NULL;
}

int mocap_problem_add_block(mocap_problem *p, double *values, int size, mocap_block_type type, int stage) {
  if (!p || !values || size <= 0 || size > MOCAP_PROBLEM_MAX_BLOCK_SIZE) return MOCAP_E_INVALID;
  if (type == MOCAP_BLOCK_QUATERNION && size != 4) return MOCAP_E_INVALID;
  if (type != MOCAP_BLOCK_EUCLIDEAN && type != MOCAP_BLOCK_QUATERNION) return MOCAP_E_INVALID;
  if (stage < MOCAP_STAGE_NONE) return MOCAP_E_INVALID;
  GROW(p->blocks, p->n_blocks, p->cap_blocks, mocap__block);
  mocap__block *b = &p->blocks[p->n_blocks];
  b->values = values;
  b->size = size;
  b->tsize = type == MOCAP_BLOCK_QUATERNION ? 3 : size;
  b->type = type;
  b->stage = stage;
  b->constant = 0;
  return (int)p->n_blocks++;
}

int mocap_problem_set_constant(mocap_problem *p, int block, int constant) {
  if (!p || block < 0 || (size_t)block >= p->n_blocks) return MOCAP_E_INVALID;
  p->blocks[block].constant = constant ? 1 : 0;
  return MOCAP_OK;
}

static int add_term(mocap_problem *p, int is_con, mocap_cost_fn fn, void *user, int n_res, int n_blocks,
                    const int *blocks, const mocap_loss *loss) {
  if (!p || !fn || n_res <= 0 || n_res > MOCAP_PROBLEM_MAX_RESIDUALS || n_blocks <= 0 ||
      n_blocks > MOCAP_PROBLEM_MAX_TERM_BLOCKS || !blocks)
    return MOCAP_E_INVALID;
  for (int i = 0; i < n_blocks; ++i) {
    if (blocks[i] < 0 || (size_t)blocks[i] >= p->n_blocks) return MOCAP_E_INVALID;
    for (int j = 0; j < i; ++j)
      if (blocks[j] == blocks[i]) return MOCAP_E_INVALID; /* a block twice in one term */
  }
  if (loss && (loss->type < MOCAP_LOSS_NONE || loss->type > MOCAP_LOSS_SOFT_L1 ||
               (loss->type != MOCAP_LOSS_NONE && !(loss->scale > 0))))
    return MOCAP_E_INVALID;
  while (p->n_term_blocks + (size_t)n_blocks > p->cap_term_blocks) {
    size_t nc = p->cap_term_blocks ? 2 * p->cap_term_blocks : 256;
    int *np = mocap__realloc(p->term_blocks, nc * sizeof *np);
    if (!np) return MOCAP_E_NOMEM;
    p->term_blocks = np;
    p->cap_term_blocks = nc;
  }
  mocap__term t = {fn, user, n_res, n_blocks, p->n_term_blocks, {MOCAP_LOSS_NONE, 0.0}};
  if (loss && !is_con) t.loss = *loss;
  memcpy(p->term_blocks + p->n_term_blocks, blocks, (size_t)n_blocks * sizeof *blocks);
  p->n_term_blocks += (size_t)n_blocks;
  if (is_con) {
    GROW(p->con, p->n_con, p->cap_con, mocap__term);
    p->con[p->n_con] = t;
    p->rows_con += (size_t)n_res;
    return (int)p->n_con++;
  }
  GROW(p->res, p->n_res, p->cap_res, mocap__term);
  p->res[p->n_res] = t;
  p->rows_res += (size_t)n_res;
  return (int)p->n_res++;
}

int mocap_problem_add_residual(mocap_problem *p, mocap_cost_fn fn, void *user, int n_residuals, int n_blocks,
                               const int *blocks, const mocap_loss *loss) {
  return add_term(p, 0, fn, user, n_residuals, n_blocks, blocks, loss);
}

int mocap_problem_add_constraint(mocap_problem *p, mocap_cost_fn fn, void *user, int n_residuals, int n_blocks,
                                 const int *blocks) {
  return add_term(p, 1, fn, user, n_residuals, n_blocks, blocks, NULL);
}

int mocap_problem_num_blocks(const mocap_problem *p) { return p ? (int)p->n_blocks : 0; }
int mocap_problem_num_residual_blocks(const mocap_problem *p) { return p ? (int)p->n_res : 0; }
int mocap_problem_num_constraint_blocks(const mocap_problem *p) { return p ? (int)p->n_con : 0; }
size_t mocap_problem_num_residuals(const mocap_problem *p) { return p ? p->rows_res : 0; }
size_t mocap_problem_num_constraints(const mocap_problem *p) { return p ? p->rows_con : 0; }
size_t mocap_problem_num_variables(const mocap_problem *p) {
  size_t n = 0;
  if (!p) return 0;
  for (size_t i = 0; i < p->n_blocks; ++i)
    if (!p->blocks[i].constant) n += (size_t)p->blocks[i].tsize;
  return n;
}

int mocap_problem_block_info(const mocap_problem *p, int block, mocap_block_info *info) {
  if (!p || !info || block < 0 || (size_t)block >= p->n_blocks) return MOCAP_E_INVALID;
  const mocap__block *b = &p->blocks[block];
  info->values = b->values;
  info->size = b->size;
  info->tangent_size = b->tsize;
  info->type = b->type;
  info->stage = b->stage;
  info->constant = b->constant;
  return MOCAP_OK;
}

static int term_info(const mocap_problem *p, const mocap__term *t, mocap_term_info *info) {
  info->fn = t->fn;
  info->user = t->user;
  info->n_residuals = t->n_res;
  info->n_blocks = t->n_blocks;
  info->blocks = mocap__term_blocks(p, t);
  info->loss = t->loss;
  return MOCAP_OK;
}

int mocap_problem_residual_info(const mocap_problem *p, int term, mocap_term_info *info) {
  if (!p || !info || term < 0 || (size_t)term >= p->n_res) return MOCAP_E_INVALID;
  return term_info(p, &p->res[term], info);
}

int mocap_problem_constraint_info(const mocap_problem *p, int term, mocap_term_info *info) {
  if (!p || !info || term < 0 || (size_t)term >= p->n_con) return MOCAP_E_INVALID;
  return term_info(p, &p->con[term], info);
}

void mocap_loss_eval(const mocap_loss *loss, double s, double rho[3]) {
  double a = loss ? loss->scale : 0.0, a2 = a * a;
  switch (loss ? loss->type : MOCAP_LOSS_NONE) {
    case MOCAP_LOSS_HUBER:
      if (s <= a2) {
        rho[0] = s, rho[1] = 1.0, rho[2] = 0.0;
      } else {
        double r = sqrt(s);
        rho[0] = 2.0 * a * r - a2, rho[1] = a / r, rho[2] = -rho[1] / (2.0 * s);
      }
      return;
    case MOCAP_LOSS_CAUCHY: {
      double sum = 1.0 + s / a2, inv = 1.0 / sum;
      rho[0] = a2 * log(sum), rho[1] = inv, rho[2] = -inv * inv / a2;
      return;
    }
    case MOCAP_LOSS_SOFT_L1: {
      double sum = 1.0 + s / a2, t = sqrt(sum);
      rho[0] = 2.0 * a2 * (t - 1.0), rho[1] = 1.0 / t, rho[2] = -0.5 / (a2 * sum * t);
      return;
    }
    default:
      rho[0] = s, rho[1] = 1.0, rho[2] = 0.0;
  }
}

int mocap__term_eval(const mocap_problem *p, const mocap__term *t, double *r, double **J_tan, double *scratch) {
  const int *bl = mocap__term_blocks(p, t);
  double *params[MOCAP_PROBLEM_MAX_TERM_BLOCKS], *jac[MOCAP_PROBLEM_MAX_TERM_BLOCKS];
  int any = 0;
  double *s = scratch;
  for (int i = 0; i < t->n_blocks; ++i) {
    const mocap__block *b = &p->blocks[bl[i]];
    params[i] = b->values;
    jac[i] = NULL;
    if (J_tan && !b->constant) {
      /* Euclidean blocks write straight into the output; quaternion blocks go
       * through scratch and are mapped to the tangent below. */
      if (b->type == MOCAP_BLOCK_QUATERNION) {
        jac[i] = s;
        s += (size_t)t->n_res * 4;
      } else {
        jac[i] = J_tan[i];
      }
      any = 1;
    }
  }
  if (!t->fn(t->user, params, r, any ? jac : NULL)) return 0;
  if (!any) return 1;
  for (int i = 0; i < t->n_blocks; ++i) {
    const mocap__block *b = &p->blocks[bl[i]];
    if (b->constant || b->type != MOCAP_BLOCK_QUATERNION) continue;
    double P[12];
    mocap_quat_plus_jacobian(b->values, P);
    const double *Ja = jac[i];
    double *Jt = J_tan[i];
    for (int row = 0; row < t->n_res; ++row)
      for (int c = 0; c < 3; ++c)
        Jt[3 * row + c] = Ja[4 * row] * P[c] + Ja[4 * row + 1] * P[3 + c] + Ja[4 * row + 2] * P[6 + c] +
                          Ja[4 * row + 3] * P[9 + c];
  }
  return 1;
}

int mocap__term_eval_free(const mocap_problem *p, const mocap__term *t, double *r, double **J, int *cols,
                          double *jmem, double *scratch, size_t *used) {
  const int *bl = mocap__term_blocks(p, t);
  double *jm = jmem;
  for (int i = 0; i < t->n_blocks; ++i) {
    const mocap__block *b = &p->blocks[bl[i]];
    cols[i] = b->tsize;
    J[i] = b->constant ? NULL : jm;
    if (J[i]) jm += (size_t)t->n_res * (size_t)b->tsize;
  }
  if (used) *used = (size_t)(jm - jmem);
  return mocap__term_eval(p, t, r, J, scratch ? scratch : jm);
}

/* J^T nu over the free blocks of t (g: n values) at the current values. */
static int term_jtnu(const mocap_problem *p, const mocap__term *t, const double *nu, double *g, double *jmem) {
  double r[MOCAP_PROBLEM_MAX_RESIDUALS];
  double *J[MOCAP_PROBLEM_MAX_TERM_BLOCKS];
  int cols[MOCAP_PROBLEM_MAX_TERM_BLOCKS];
  if (!mocap__term_eval_free(p, t, r, J, cols, jmem, NULL, NULL)) return 0;
  int o = 0;
  for (int i = 0; i < t->n_blocks; ++i) {
    if (!J[i]) continue;
    for (int b = 0; b < cols[i]; ++b) {
      double s = 0.0;
      for (int a = 0; a < t->n_res; ++a) s += J[i][a * cols[i] + b] * nu[a];
      g[o + b] = s;
    }
    o += cols[i];
  }
  return 1;
}

int mocap__term_curvature(const mocap_problem *p, const mocap__term *t, const double *nu, double *K, unsigned *linear) {
  const int *bl = mocap__term_blocks(p, t);
  int n = 0, any = 0;
  for (int i = 0; i < t->n_blocks; ++i)
    if (!p->blocks[bl[i]].constant) n += p->blocks[bl[i]].tsize;
  for (int a = 0; a < t->n_res; ++a) any |= nu[a] != 0.0;
  if (n == 0 || n > MOCAP__CURVATURE_MAX || !any || t->n_res > MOCAP_PROBLEM_MAX_RESIDUALS) return 0;
  /* Jacobians, then the MOCAP_PROBLEM_MAX_BLOCK_SIZE scratch rows after them. */
  double jmem[MOCAP_PROBLEM_MAX_RESIDUALS * (MOCAP__CURVATURE_MAX + MOCAP_PROBLEM_MAX_BLOCK_SIZE)];
  double g0[MOCAP__CURVATURE_MAX], g1[MOCAP__CURVATURE_MAX], save[MOCAP_PROBLEM_MAX_BLOCK_SIZE];
  const double h = MOCAP__CURVATURE_STEP;
  if (!term_jtnu(p, t, nu, g0, jmem)) return -1;
  const int probe = linear && *linear == MOCAP__CURVATURE_PROBE;
  const unsigned skip = linear && !probe ? *linear : 0u;
  unsigned found = 0u;
  int col = 0;
  for (int i = 0; i < t->n_blocks; ++i) {
    mocap__block *b = &p->blocks[bl[i]];
    if (b->constant) continue;
    if (i < 32 && (skip >> i & 1u)) {
      for (int a = 0; a < b->tsize; ++a, ++col)
        for (int r = 0; r < n; ++r) K[r * n + col] = 0.0;
      continue;
    }
    int zero = b->type == MOCAP_BLOCK_EUCLIDEAN && i < 32;
    memcpy(save, b->values, (size_t)b->size * sizeof *save);
    for (int a = 0; a < b->tsize; ++a, ++col) {
      if (b->type == MOCAP_BLOCK_QUATERNION) {
        double d[3] = {0.0, 0.0, 0.0};
        d[a] = h;
        mocap_quat_plus(save, d, b->values);
        mocap_quat_normalize(b->values);
      } else {
        b->values[a] = save[a] + h;
      }
      int ok = term_jtnu(p, t, nu, g1, jmem);
      memcpy(b->values, save, (size_t)b->size * sizeof *save);
      if (!ok) return -1;
      for (int r = 0; r < n; ++r) {
        K[r * n + col] = (g1[r] - g0[r]) / h;
        zero &= K[r * n + col] == 0.0;
      }
    }
    if (zero) found |= 1u << i;
  }
  if (probe) *linear = found;
  for (int r = 0; r < n; ++r)
    for (int c = r + 1; c < n; ++c) {
      double m = 0.5 * (K[r * n + c] + K[c * n + r]);
      K[r * n + c] = K[c * n + r] = m;
    }
  return n;
}

double mocap__loss_apply(const mocap_loss *loss, double *r, int n, double **J, const int *cols, int n_blocks) {
  double s = 0.0;
  for (int i = 0; i < n; ++i) s += r[i] * r[i];
  if (!loss || loss->type == MOCAP_LOSS_NONE) return s;
  double rho[3];
  mocap_loss_eval(loss, s, rho);
  double w = sqrt(rho[1]);
  for (int i = 0; i < n; ++i) r[i] *= w;
  if (J)
    for (int b = 0; b < n_blocks; ++b)
      if (J[b])
        for (int k = 0; k < n * cols[b]; ++k) J[b][k] *= w;
  return rho[0];
}

int mocap_problem_evaluate(const mocap_problem *p, double *cost, double *max_violation) {
  if (!p) return MOCAP_E_INVALID;
  double r[MOCAP_PROBLEM_MAX_RESIDUALS], c = 0.0, v = 0.0;
  for (size_t i = 0; i < p->n_res; ++i) {
    if (!mocap__term_eval(p, &p->res[i], r, NULL, NULL)) return MOCAP_E_INVALID;
    double s = mocap__loss_apply(&p->res[i].loss, r, p->res[i].n_res, NULL, NULL, 0);
    c += 0.5 * s;
  }
  for (size_t i = 0; i < p->n_con; ++i) {
    if (!mocap__term_eval(p, &p->con[i], r, NULL, NULL)) return MOCAP_E_INVALID;
    for (int k = 0; k < p->con[i].n_res; ++k)
      if (fabs(r[k]) > v || r[k] != r[k]) v = fabs(r[k]);
  }
  if (cost) *cost = c;
  if (max_violation) *max_violation = v;
  return (isfinite(c) && isfinite(v)) ? MOCAP_OK : MOCAP_NAN;
}
