/* foot_stance.c: the foot-stance zero-velocity term of
 * docs/custom_terms.md (example_terms.h gives the equation and the layout). */
#include <math.h>
#include <string.h>

#include "example_terms.h"

int example_stance_cost(void *user, double **params, double *residuals, double **jacobians) {
  const example_stance_term *s = user;
  const double *v = params[0]; /* v^L_S (3, m/s) */
  if (!(s->sigma > 0)) return 0;
  for (int i = 0; i < 3; ++i) residuals[i] = v[i] / s->sigma;
  if (jacobians && jacobians[0]) { /* 3 x 3, row-major: I / sigma */
    memset(jacobians[0], 0, 9 * sizeof(double));
    for (int i = 0; i < 3; ++i) jacobians[0][4 * i] = 1.0 / s->sigma;
  }
  return isfinite(residuals[0] + residuals[1] + residuals[2]);
}

int example_foot_stance_add(mocap_estimator *e, example_stance_term *term, mocap_error *err) {
  const mocap_detection *d = mocap_estimator_detection(e);
  mocap_problem *p = mocap_estimator_problem(e);
  /* IMU samples per optimisation step: stance phases are in samples. */
  size_t k = (size_t)llround(d->rate_hz * mocap_estimator_step(e));
  int added = 0;
  for (size_t s = 0; s < d->n_sensors; ++s) {
    if (!d->ground_contact[s]) continue;
    for (size_t t = 0; t < mocap_estimator_num_steps(e); ++t) {
      if (!mocap_detect_in(&d->stance[s], t * k)) continue;
      int b = mocap_estimator_block(e, MOCAP_BLOCK_SENSOR_VEL, t, s);
      if (b < 0) return mocap_error_set(err, b, NULL, 0, "foot stance: no velocity block (step %zu, sensor %zu)", t, s);
      int r = mocap_problem_add_residual(p, example_stance_cost, term, 3, 1, &b, NULL);
      if (r < 0) return mocap_error_set(err, r, NULL, 0, "foot stance: adding the term failed");
      ++added;
    }
  }
  return added;
}
