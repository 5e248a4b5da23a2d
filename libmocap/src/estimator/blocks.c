/* blocks.c: what a custom term needs of the estimator (estimator.h,
 * docs/custom_terms.md): the block index of a variable by its kind, step and
 * sensor or segment, and the reset to the initial point. */
#include <string.h>

#include "core/util.h"
#include "estimator/estimator_internal.h"

int mocap_estimator_block(const mocap_estimator *e, mocap_block_kind kind, size_t t, size_t item) {
  if (!e || !e->problem) return MOCAP_E_INVALID;
  const mocap__est_blocks *b = &e->blocks;
  const int per_step = kind <= MOCAP_BLOCK_SEGMENT_ORI;
  if (per_step && t >= e->N) return MOCAP_E_INVALID;
  size_t n_items = kind == MOCAP_BLOCK_MEAN_ACC ? 1
                   : kind == MOCAP_BLOCK_SEGMENT_POS || kind == MOCAP_BLOCK_SEGMENT_ORI ? e->nseg
                                                                                          : e->ns;
  if (kind == MOCAP_BLOCK_MEAN_ACC) item = 0;
  if (item >= n_items) return MOCAP_E_INVALID;
  int k;
  switch (kind) {
    case MOCAP_BLOCK_SENSOR_POS: k = b->bp[t * e->ns + item]; break;
    case MOCAP_BLOCK_SENSOR_VEL: k = b->bv[t * e->ns + item]; break;
    case MOCAP_BLOCK_SENSOR_ORI: k = b->bq[t * e->ns + item]; break;
    case MOCAP_BLOCK_MEAN_ACC: k = b->bm[t]; break;
    case MOCAP_BLOCK_SEGMENT_POS: k = b->gp[t * e->nseg + item]; break;
    case MOCAP_BLOCK_SEGMENT_ORI: k = b->gq[t * e->nseg + item]; break;
    case MOCAP_BLOCK_GYRO_BIAS: k = b->bb[item]; break;
    case MOCAP_BLOCK_CALIB_ORI: k = b->cq[item]; break;
    case MOCAP_BLOCK_CALIB_OFFSET: k = b->cr[item]; break;
    case MOCAP_BLOCK_MAG_FIELD: k = b->mf ? b->mf[item] : -1; break;
    default: return MOCAP_E_INVALID;
  }
  /* The calibration blocks are -1 when held fixed, the field when off. */
  return k >= 0 ? k : MOCAP_E_UNSUPPORTED;
}

int mocap__est_keep_initial_point(mocap_estimator *e) {
  size_t n = mocap__est_x_len(e);
  e->x0 = mocap__malloc((n + 1) * sizeof *e->x0);
  if (!e->x0) return MOCAP_E_NOMEM;
  memcpy(e->x0, e->x, n * sizeof *e->x0);
  return MOCAP_OK;
}

int mocap_estimator_reset(mocap_estimator *e) {
  if (!e) return MOCAP_E_INVALID;
  if (!e->x0) return MOCAP_E_UNSUPPORTED; /* keep_initial_point 0 */
  memcpy(e->x, e->x0, mocap__est_x_len(e) * sizeof *e->x);
  return MOCAP_OK;
}
