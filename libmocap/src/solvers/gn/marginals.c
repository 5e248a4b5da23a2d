/* marginals.c: the posterior marginal covariances (mocap/gn.h; docs/
 * solver.md, "Posterior uncertainty"): the selected inversion of a Riccati
 * back end's factors (riccati/marginals.c), either of a factorisation made
 * for it at the problem's current values (mocap_gn_marginals) or of the
 * last one a solve made (mocap__gn_marginals_of, for gn.c's
 * mocap_gn_options.marginals). Everything is allocated here, once, outside
 * any solver iteration. */
#include <stdlib.h>

#include "core/util.h"
#include "solvers/gn/backend.h"
#include "solvers/gn/layout.h"
#include "solvers/gn/marginals.h"

int mocap__gn_marginals_of(mocap__backend *be, const mocap_problem *p, size_t n_groups, const size_t *group_start,
                           const int *blocks, double *cov, mocap_error *err) {
  if (n_groups && (!group_start || !blocks || !cov))
    return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "gn: marginals: no groups or covariances");
  mocap__kkt_riccati *k = mocap__riccati_of(be);
  if (!k)
    return mocap_error_set(err, MOCAP_E_UNSUPPORTED, NULL, 0,
                           "gn: marginals: only the Riccati back end computes them (linear solver cholmod)");
  size_t *off = mocap__calloc(n_groups + 1, sizeof *off);
  if (!off) return mocap_error_set(err, MOCAP_E_NOMEM, NULL, 0, "gn: out of memory");
  for (size_t g = 0; g < n_groups; ++g) {
    size_t d = 0;
    for (size_t i = group_start[g]; i < group_start[g + 1]; ++i) {
      mocap_block_info bi;
      if (mocap_problem_block_info(p, blocks[i], &bi)) {
        mocap__free(off);
        return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "gn: marginals: group %zu: no block %d", g, blocks[i]);
      }
      d += (size_t)bi.tangent_size;
    }
    off[g + 1] = off[g] + d * d;
  }
  const int st = mocap__ric_marginals(k, n_groups, group_start, blocks, off, cov);
  mocap__free(off);
  if (st)
    return mocap_error_set(err, st, NULL, 0, "gn: marginals: %s",
                           st == MOCAP_E_UNSUPPORTED
                               ? "a group mixes stages or kinds of blocks or holds a constant block, or the factors "
                                 "exceed factor_budget (chunks are not supported), or none were kept"
                               : mocap_status_string(st));
  return MOCAP_OK;
}

int mocap_gn_marginals(const mocap_problem *p, const mocap_gn_options *opt, size_t n_groups,
                       const size_t *group_start, const int *blocks, double *cov, mocap_error *err) {
  if (!p || !opt || (n_groups && (!group_start || !blocks || !cov)))
    return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "gn: marginals: no problem, options or groups");
  int st = mocap_gn_options_validate(opt, err);
  if (st) return st;
  if (opt->linear_solver == MOCAP_GN_CHOLMOD)
    return mocap_error_set(err, MOCAP_E_UNSUPPORTED, NULL, 0,
                           "gn: marginals: only the Riccati back end computes them (linear solver cholmod)");
  mocap__layout L = {0};
  mocap__backend *be = NULL;
  if (mocap__layout_init(&L, p)) return mocap_error_set(err, MOCAP_E_NOMEM, NULL, 0, "gn: out of memory");
  mocap__backend_config cfg = mocap__backend_config_default();
  cfg.factor_budget = opt->factor_budget;
  cfg.threads = opt->threads; /* the selected inversion runs over the parts the factorisation made */
  st = mocap__backend_create(MOCAP_GN_RICCATI, p, &L, &cfg, &be, err);
  if (!st) {
    double cost = 0.0, viol = 0.0;
    st = mocap__backend_factor(be, opt->damping, NULL, &cost, &viol);
    if (st)
      mocap_error_set(err, st, NULL, 0, "gn: marginals: the factorisation at the solution failed (%s)",
                      mocap_status_string(st));
    else
      st = mocap__gn_marginals_of(be, p, n_groups, group_start, blocks, cov, err);
  }
  mocap__backend_destroy(&be);
  mocap__layout_free(&L);
  return st;
}
