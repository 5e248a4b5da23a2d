/* solve_uncertainty.c: the joint angles' posterior standard deviations of
 * a solve (solve_uncertainty.h). */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "solve_uncertainty.h"

int app_uncertainty_request(mocap_estimator *e, app_uncertainty *u, mocap_gn_options *go, mocap_error *err) {
  memset(u, 0, sizeof *u);
  mocap_body *body = NULL;
  if (mocap_estimator_body(e, &body)) return mocap_error_set(err, MOCAP_E_NOMEM, NULL, 0, "out of memory");
  const size_t N = mocap_estimator_num_steps(e), ns = body->n_segments, d = 3 * ns;
  mocap_body_destroy(&body);
  u->blocks = malloc((N * ns + 1) * sizeof *u->blocks);
  u->start = malloc((N + 1) * sizeof *u->start);
  u->cov = malloc((N * d * d + 1) * sizeof *u->cov);
  if (!u->blocks || !u->start || !u->cov) {
    app_uncertainty_free(u);
    return mocap_error_set(err, MOCAP_E_NOMEM, NULL, 0, "out of memory for the segments' covariances");
  }
  int st = mocap_estimator_segment_quat_blocks(e, u->blocks);
  if (st) {
    app_uncertainty_free(u);
    return mocap_error_set(err, st, NULL, 0, "uncertainty: the segments' orientation blocks: %s",
                           mocap_status_string(st));
  }
  for (size_t t = 0; t <= N; ++t) u->start[t] = t * ns;
  u->rq.n_groups = N;
  u->rq.group_start = u->start;
  u->rq.blocks = u->blocks;
  u->rq.cov = u->cov;
  u->rq.status = MOCAP_E_INVALID; /* until the solve says otherwise */
  snprintf(u->rq.error.msg, sizeof u->rq.error.msg, "the solve made no covariances");
  go->marginals = &u->rq;
  return MOCAP_OK;
}

int app_uncertainty_angles(mocap_estimator *e, const app_uncertainty *u, mocap_table **out, mocap_error *err) {
  *out = NULL;
  if (u->rq.status) return mocap_error_set(err, u->rq.status, NULL, 0, "uncertainty: %s", u->rq.error.msg);
  const int st = mocap_estimator_joint_angle_std(e, u->cov, out);
  if (st)
    mocap_error_set(err, st, NULL, 0, "uncertainty: the joint angles' standard deviations: %s", mocap_status_string(st));
  return st;
}

int app_uncertainty_write(mocap_estimator *e, const app_uncertainty *u, const char *dir, mocap_error *err) {
  mocap_table *sd = NULL;
  int st = app_uncertainty_angles(e, u, &sd, err);
  if (!st) {
    char path[4096];
    snprintf(path, sizeof path, "%s/%s", dir, APP_JOINT_ANGLES_STD);
    st = mocap_table_write(sd, path, 0, err);
  }
  mocap_table_destroy(&sd);
  return st;
}

void app_uncertainty_free(app_uncertainty *u) {
  free(u->blocks), free(u->start), free(u->cov);
  u->blocks = NULL, u->start = NULL, u->cov = NULL;
}
