/* solve_uncertainty.c: the joint angles' posterior standard deviations of
 * a solve (solve_uncertainty.h). */
#include <stdio.h>
#include <stdlib.h>

#include "solve_uncertainty.h"

int app_joint_angle_std(mocap_estimator *e, const mocap_gn_options *go, mocap_table **out, mocap_error *err) {
  *out = NULL;
  mocap_body *body = NULL;
  if (mocap_estimator_body(e, &body)) return mocap_error_set(err, MOCAP_E_NOMEM, NULL, 0, "out of memory");
  const size_t N = mocap_estimator_num_steps(e), ns = body->n_segments, d = 3 * ns;
  mocap_body_destroy(&body);
  int *blocks = malloc((N * ns + 1) * sizeof *blocks);
  size_t *start = malloc((N + 1) * sizeof *start);
  double *cov = malloc((N * d * d + 1) * sizeof *cov);
  int st = MOCAP_E_NOMEM;
  if (!blocks || !start || !cov) {
    mocap_error_set(err, st, NULL, 0, "out of memory for the segments' covariances");
  } else if ((st = mocap_estimator_segment_quat_blocks(e, blocks))) {
    mocap_error_set(err, st, NULL, 0, "uncertainty: the segments' orientation blocks: %s", mocap_status_string(st));
  } else {
    for (size_t t = 0; t <= N; ++t) start[t] = t * ns;
    mocap_gn_options o = *go;
    o.callback = NULL;
    st = mocap_gn_marginals(mocap_estimator_problem(e), &o, N, start, blocks, cov, err);
    if (!st && (st = mocap_estimator_joint_angle_std(e, cov, out)))
      mocap_error_set(err, st, NULL, 0, "uncertainty: the joint angles' standard deviations: %s",
                      mocap_status_string(st));
  }
  free(blocks), free(start), free(cov);
  return st;
}

int app_write_joint_angle_std(mocap_estimator *e, const mocap_gn_options *go, const char *dir, mocap_error *err) {
  mocap_table *sd = NULL;
  int st = app_joint_angle_std(e, go, &sd, err);
  if (!st) {
    char path[4096];
    snprintf(path, sizeof path, "%s/%s", dir, APP_JOINT_ANGLES_STD);
    st = mocap_table_write(sd, path, 0, err);
  }
  mocap_table_destroy(&sd);
  return st;
}
