/* example_terms.h: the two custom terms of docs/custom_terms.md, added to an
 * estimator's problem through the public API only. */
#ifndef EXAMPLE_TERMS_H
#define EXAMPLE_TERMS_H

#include <mocap/mocap.h>

/* Pelvis-height prior, one per step t:
 *   r_t = (e_z^T p^L_{pelvis,t} - h) / sigma          (1 residual, weighted)
 * on the pelvis segment's position block (3, m, frame L, z up). h is the
 * height the pelvis keeps (m, in L: the root sensor's first position is the
 * origin), sigma its standard deviation (m). Jacobian [0 0 1/sigma]. */
typedef struct example_height_term {
  double height;  /* m */
  double sigma;   /* m, > 0 */
} example_height_term;

int example_height_cost(void *user, double **params, double *residuals, double **jacobians);
/* Adds the prior at every step on the segment named `segment` (usually
 * "pelvis"); h is taken from the initial point at step 0 when
 * term->height is NaN. term must outlive the estimator. */
int example_pelvis_height_add(mocap_estimator *e, const char *segment, example_height_term *term,
                              mocap_error *err);

/* Foot-stance zero velocity, at every step at which a foot sensor's
 * detected stance phase (mocap_estimator_detection) holds:
 *   r_t = v^L_{S,t} / sigma                             (3 residuals)
 * on the sensor's velocity block (3, m/s, frame L). Jacobian I / sigma.
 * It is what the estimator's own use_stance prior does; the example turns
 * that off and adds its own. */
typedef struct example_stance_term {
  double sigma;   /* m/s, > 0 */
} example_stance_term;

int example_stance_cost(void *user, double **params, double *residuals, double **jacobians);
/* Returns the number of terms added (>= 0) or a negative status. */
int example_foot_stance_add(mocap_estimator *e, example_stance_term *term, mocap_error *err);

#endif
