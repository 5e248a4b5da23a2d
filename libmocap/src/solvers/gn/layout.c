/* layout.c: numbering of free tangent variables and constraint rows. */
#include <stdlib.h>

#include "solvers/gn/layout.h"

int mocap__layout_init(mocap__layout *L, const mocap_problem *p) {
  L->var_off = malloc((p->n_blocks ? p->n_blocks : 1) * sizeof *L->var_off);
  L->con_off = malloc((p->n_con ? p->n_con : 1) * sizeof *L->con_off);
  if (!L->var_off || !L->con_off) {
    mocap__layout_free(L);
    return MOCAP_E_NOMEM;
  }
  size_t off = 0;
  for (size_t i = 0; i < p->n_blocks; ++i) {
    if (p->blocks[i].constant) {
      L->var_off[i] = -1;
    } else {
      L->var_off[i] = (int)off;
      off += (size_t)p->blocks[i].tsize;
    }
  }
  L->n_var = off;
  off = 0;
  for (size_t i = 0; i < p->n_con; ++i) {
    L->con_off[i] = off;
    off += (size_t)p->con[i].n_res;
  }
  L->n_con = off;
  return MOCAP_OK;
}

void mocap__layout_free(mocap__layout *L) {
  free(L->var_off);
  free(L->con_off);
  L->var_off = NULL;
  L->con_off = NULL;
}
