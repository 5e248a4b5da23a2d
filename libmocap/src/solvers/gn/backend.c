/* backend.c: the choice of the linear-algebra back end and the calls every
 * back end shares (backend.h). */
#include <stdlib.h>

#include "core/util.h"
#include "solvers/gn/backend.h"

mocap__backend_config mocap__backend_config_default(void) {
  return (mocap__backend_config){MOCAP_GN_RICCATI_FACTOR_BUDGET, MOCAP__RICCATI_LOCAL_AUTO, NULL, 1};
}

int mocap__backend_create(mocap_gn_linear_solver kind, const mocap_problem *p, const mocap__layout *L,
                          const mocap__backend_config *cfg_in, mocap__backend **out, mocap_error *err) {
  if (!out) return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "gn: no back end to create");
  *out = NULL;
  if (!p || !L || !L->var_off || (p->n_con && !L->con_off))
    return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "gn: no problem or layout for the back end");
  const mocap__backend_config cfg = cfg_in ? *cfg_in : mocap__backend_config_default();
  mocap__backend *be = mocap__calloc(1, sizeof *be);
  if (!be) return mocap_error_set(err, MOCAP_E_NOMEM, NULL, 0, "gn: out of memory");
  mocap__curv_gate *gate = cfg.gate;
  int st = MOCAP_OK;
  if (!gate) {
    st = mocap__curv_gate_create(p->n_con, MOCAP_GN_DEFAULT_CURVATURE_WEAK, &be->own_gate);
    if (st) mocap_error_set(err, st, NULL, 0, "gn: out of memory");
    gate = be->own_gate;
  }
  if (st == MOCAP_OK && kind != MOCAP_GN_CHOLMOD) {
    st = mocap__riccati_backend_create(p, L, &cfg, gate, &be->impl, &be->ops);
    be->kind = MOCAP_GN_RICCATI;
    if (st == MOCAP_E_UNSUPPORTED && kind == MOCAP_GN_AUTO) {
      st = MOCAP_OK;
    } else if (st) {
      mocap_error_set(err, st, NULL, 0, "gn: %s",
                      st == MOCAP_E_UNSUPPORTED ? "the problem has no stage structure for the Riccati solver"
                                                : mocap_status_string(st));
    }
  }
  if (st == MOCAP_OK && !be->impl) {
    be->kind = MOCAP_GN_CHOLMOD;
    st = mocap__cholmod_backend_create(p, L, &cfg, gate, &be->impl, &be->ops);
    if (st) mocap_error_set(err, st, NULL, 0, "gn: cholmod: %s", mocap_status_string(st));
  }
  if (st) {
    mocap__backend_destroy(&be);
    return st;
  }
  *out = be;
  return MOCAP_OK;
}

void mocap__backend_destroy(mocap__backend **bp) {
  if (!bp || !*bp) return;
  mocap__backend *be = *bp;
  if (be->impl) be->ops->destroy(be->impl);
  mocap__curv_gate_destroy(&be->own_gate);
  mocap__free(be);
  *bp = NULL;
}

int mocap__backend_solve(mocap__backend *be, double reg, double *dx, double *nu, double *cost, double *viol) {
  int st = mocap__backend_factor(be, reg, NULL, cost, viol);
  return st ? st : mocap__backend_step(be, dx, nu);
}
