/* pelvis_height.c: the pelvis-height prior of docs/custom_terms.md
 * (example_terms.h gives the equation and the layout). */
#include <math.h>

#include "example_terms.h"

int example_height_cost(void *user, double **params, double *residuals, double **jacobians) {
  const example_height_term *h = user;
  const double *p = params[0]; /* p^L_B (3, m) */
  if (!(h->sigma > 0)) return 0;
  residuals[0] = (p[2] - h->height) / h->sigma;
  if (jacobians && jacobians[0]) { /* 1 x 3, row-major */
    jacobians[0][0] = 0.0;
    jacobians[0][1] = 0.0;
    jacobians[0][2] = 1.0 / h->sigma;
  }
  return isfinite(residuals[0]);
}

int example_pelvis_height_add(mocap_estimator *e, const char *segment, example_height_term *term,
                              mocap_error *err) {
  /* The segment's index: the estimator's body has the same segments. */
  mocap_body *body = NULL;
  int st = mocap_estimator_body(e, &body);
  if (st != MOCAP_OK) return mocap_error_set(err, st, NULL, 0, "pelvis height: cannot read the body");
  int j = mocap_body_find_segment(body, segment);
  mocap_body_destroy(&body);
  if (j < 0) return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "pelvis height: no segment '%s'", segment);
  if (isnan(term->height)) term->height = mocap_estimator_segment_pos(e, 0, (size_t)j)[2];
  mocap_problem *p = mocap_estimator_problem(e);
  for (size_t t = 0; t < mocap_estimator_num_steps(e); ++t) {
    int b = mocap_estimator_block(e, MOCAP_BLOCK_SEGMENT_POS, t, (size_t)j);
    if (b < 0) return mocap_error_set(err, b, NULL, 0, "pelvis height: no position block at step %zu", t);
    int k = mocap_problem_add_residual(p, example_height_cost, term, 1, 1, &b, NULL);
    if (k < 0) return mocap_error_set(err, k, NULL, 0, "pelvis height: adding the term failed");
  }
  return MOCAP_OK;
}
