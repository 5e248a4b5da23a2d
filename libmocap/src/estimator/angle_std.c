/* angle_std.c: the joint angles' posterior standard deviations from the
 * segments' orientation covariances (mocap/estimator.h; docs/solver.md,
 * "Posterior uncertainty").
 *
 * Delta method: each angle a(q_P, q_C) of mocap_angles_joint is linearised
 * in the tangent coordinates of its two segments' orientations (the right
 * perturbation q (x) Exp(delta) of problem.h), by central differences of
 * the angles (step ANGLE_STD_STEP rad, differences wrapped to +-180 deg), and
 * var(a) = J Sigma J^T with Sigma the joint 6 x 6 covariance of the parent's
 * and the child's tangents, cross-covariance included (the joint constraint
 * correlates them strongly). */
#include <math.h>
#include <string.h>

#include "core/util.h"
#include "estimator/estimator_internal.h"
#include "mocap/angles.h"
#include "mocap/quat.h"

/* The difference step, rad: the angles are smooth at this scale and the
 * central difference's truncation error (~step^2) is far below the
 * standard deviations (~0.1 deg). */
#define ANGLE_STD_STEP 1e-6

int mocap_estimator_segment_quat_blocks(const mocap_estimator *e, int *blocks) {
  if (!e || !blocks) return MOCAP_E_INVALID;
  for (size_t t = 0; t < e->N; ++t)
    for (size_t j = 0; j < e->nseg; ++j) {
      const int b = mocap_estimator_block(e, MOCAP_BLOCK_SEGMENT_ORI, t, j);
      if (b < 0) return MOCAP_E_INTERNAL;
      blocks[t * e->nseg + j] = b;
    }
  return MOCAP_OK;
}

/* d(angles)/d(delta) of the joint (q_p, q_c): J 3 x 6 row-major, the
 * parent's 3 tangent coordinates then the child's. */
static void angle_jacobian(const double qp[4], const double qc[4], double J[18]) {
  const double h = ANGLE_STD_STEP;
  for (int k = 0; k < 6; ++k) {
    double d[3] = {0, 0, 0}, qa[4], qb[4], ap[3], am[3];
    d[k % 3] = h;
    const double *q = k < 3 ? qp : qc;
    mocap_quat_plus(q, d, qa);
    d[k % 3] = -h;
    mocap_quat_plus(q, d, qb);
    if (k < 3) {
      mocap_angles_joint(qa, qc, ap);
      mocap_angles_joint(qb, qc, am);
    } else {
      mocap_angles_joint(qp, qa, ap);
      mocap_angles_joint(qp, qb, am);
    }
    for (int c = 0; c < 3; ++c) {
      double diff = ap[c] - am[c];
      diff -= 360.0 * floor((diff + 180.0) / 360.0);
      J[c * 6 + k] = diff / (2.0 * h);
    }
  }
}

int mocap_estimator_joint_angle_std(const mocap_estimator *e, const double *seg_cov, mocap_table **out) {
  if (!out) return MOCAP_E_INVALID;
  *out = NULL;
  if (!e || !seg_cov) return MOCAP_E_INVALID;
  const size_t N = e->N, ns = e->nseg, d = 3 * ns;
  const mocap_body *body = e->body;
  double *quat = mocap__malloc((N * ns + 1) * 4 * sizeof *quat), *times = mocap__malloc((N + 1) * sizeof *times);
  int st = quat && times ? MOCAP_OK : MOCAP_E_NOMEM;
  if (st == MOCAP_OK) {
    for (size_t t = 0; t < N; ++t) {
      times[t] = (double)t * e->T;
      for (size_t j = 0; j < ns; ++j) memcpy(quat + (t * ns + j) * 4, mocap__est_seg_q(e, t, j), 4 * sizeof *quat);
    }
    st = mocap_angles_table(body, N, times, quat, out); /* the names and times; the values are replaced */
  }
  for (size_t t = 0; st == MOCAP_OK && t < N; ++t) {
    double *row = (*out)->data + t * (*out)->n_cols;
    const double *S = seg_cov + t * d * d;
    for (size_t jn = 0; jn < body->n_joints; ++jn) {
      const mocap_joint *jt = &body->joints[jn];
      double J[18];
      angle_jacobian(quat + (t * ns + (size_t)jt->parent) * 4, quat + (t * ns + (size_t)jt->child) * 4, J);
      const size_t o[2] = {3 * (size_t)jt->parent, 3 * (size_t)jt->child};
      for (int c = 0; c < 3; ++c) {
        double var = 0.0;
        for (int a = 0; a < 6; ++a)
          for (int b = 0; b < 6; ++b)
            var += J[c * 6 + a] * J[c * 6 + b] * S[(o[b / 3] + (size_t)(b % 3)) * d + o[a / 3] + (size_t)(a % 3)];
        row[1 + 3 * jn + (size_t)c] = var > 0.0 ? sqrt(var) : 0.0;
      }
    }
  }
  if (st) mocap_table_destroy(out);
  mocap__free(quat), mocap__free(times);
  return st;
}
