/* gn_util.h: what the Gauss-Newton solver's tests share (test_gn.c,
 * test_gn_policy.c): a simulated lower-body estimator, snapshots of a
 * problem's values, and the Rosenbrock valley as least squares. */
#ifndef MOCAP_TEST_GN_UTIL_H
#define MOCAP_TEST_GN_UTIL_H

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include <mocap/mocap.h>

#include "test_util.h"

/* Agreement of two converged solutions (m, m/s, quaternion components). */
#define TOL_SOLUTIONS 1e-5

static inline mocap_estimator *make_estimator(double duration, double imu_rate, double opt_rate, unsigned seed) {
  return tu_sim_estimator("models/lower_body.json", duration, imu_rate, opt_rate, seed);
}

/* Copies every block's values, to restore a problem to its initial point. */
static inline double *snapshot(mocap_problem *p, size_t *n_out) {
  size_t n = 0;
  for (int b = 0; b < mocap_problem_num_blocks(p); ++b) {
    mocap_block_info bi;
    mocap_problem_block_info(p, b, &bi);
    n += (size_t)bi.size;
  }
  double *v = malloc(n * sizeof *v), *q = v;
  for (int b = 0; b < mocap_problem_num_blocks(p); ++b) {
    mocap_block_info bi;
    mocap_problem_block_info(p, b, &bi);
    memcpy(q, bi.values, (size_t)bi.size * sizeof *q);
    q += bi.size;
  }
  *n_out = n;
  return v;
}

static inline void restore(mocap_problem *p, const double *v) {
  for (int b = 0; b < mocap_problem_num_blocks(p); ++b) {
    mocap_block_info bi;
    mocap_problem_block_info(p, b, &bi);
    memcpy(bi.values, v, (size_t)bi.size * sizeof *v);
    v += bi.size;
  }
}

/* Largest difference between the problem's values and a snapshot. */
static inline double max_diff(mocap_problem *p, const double *v) {
  double m = 0.0;
  for (int b = 0; b < mocap_problem_num_blocks(p); ++b) {
    mocap_block_info bi;
    mocap_problem_block_info(p, b, &bi);
    double sgn = 1.0;
    if (bi.type == MOCAP_BLOCK_QUATERNION) { /* q and -q are the same rotation */
      double d = 0;
      for (int i = 0; i < 4; ++i) d += bi.values[i] * v[i];
      sgn = d < 0 ? -1.0 : 1.0;
    }
    for (int i = 0; i < bi.size; ++i) m = fmax(m, fabs(bi.values[i] - sgn * v[i]));
    v += bi.size;
  }
  return m;
}

/* Rosenbrock as least squares, r = [10 (y - x^2), 1 - x]: a curved valley
 * where full Gauss-Newton steps overshoot. */
static inline int rosen_cost(void *user, double **v, double *r, double **J) {
  (void)user;
  double x = v[0][0], y = v[0][1];
  r[0] = 10.0 * (y - x * x);
  r[1] = 1.0 - x;
  if (J && J[0]) J[0][0] = -20.0 * x, J[0][1] = 10.0, J[0][2] = -1.0, J[0][3] = 0.0;
  return 1;
}

#endif
