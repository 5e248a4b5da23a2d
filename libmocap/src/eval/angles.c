/* angles.c: joint angles as a Cardan Y-X-Z decomposition of the relative
 * rotation R = (R^{LP})^T R^{LC} = Ry(flexion) Rx(abduction) Rz(rotation),
 * degrees (docs/conventions.md). Quaternions are Hamilton [w,x,y,z]. */
#include "mocap/angles.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "core/util.h"
#include "mocap/quat.h"

#define MOCAP__DEG (180.0 / 3.14159265358979323846)

void mocap_angles_from_rotmat(const double R[9], double deg[3]) {
  /* With R = Ry(f) Rx(a) Rz(r): R[1][2] = -sin a, column 2 = [sf ca, -sa, cf ca],
   * row 1 = [ca sr, ca cr, -sa]. The clamp keeps asin defined when rounding
   * pushes |R[5]| just above 1. */
  double s = -R[5];
  if (s > 1.0) s = 1.0;
  if (s < -1.0) s = -1.0;
  deg[0] = atan2(R[2], R[8]) * MOCAP__DEG;
  deg[1] = asin(s) * MOCAP__DEG;
  deg[2] = atan2(R[3], R[4]) * MOCAP__DEG;
}

void mocap_angles_joint(const double q_parent[4], const double q_child[4], double deg[3]) {
  double qpc[4], qrel[4], R[9];
  mocap_quat_conj(q_parent, qpc);
  mocap_quat_mul(qpc, q_child, qrel); /* q^{PC} = q^{PL} (x) q^{LC} */
  mocap_quat_to_rotmat(qrel, R);
  mocap_angles_from_rotmat(R, deg);
}

void mocap_angles_to_quat(const double deg[3], double q[4]) {
  double hf = 0.5 * deg[0] / MOCAP__DEG, ha = 0.5 * deg[1] / MOCAP__DEG,
         hr = 0.5 * deg[2] / MOCAP__DEG;
  double qy[4] = {cos(hf), 0.0, sin(hf), 0.0};
  double qx[4] = {cos(ha), sin(ha), 0.0, 0.0};
  double qz[4] = {cos(hr), 0.0, 0.0, sin(hr)};
  double t[4];
  mocap_quat_mul(qy, qx, t);
  mocap_quat_mul(t, qz, q);
}

int mocap_angles_table(const mocap_body *body, size_t n_rows, const double *times,
                       const double *seg_quat, mocap_table **out) {
  static const char *const comp[3] = {"flexion", "abduction", "rotation"};
  if (!out) return MOCAP_E_INVALID;
  *out = NULL;
  if (!body || (n_rows > 0 && (!times || !seg_quat))) return MOCAP_E_INVALID;
  size_t nc = 1 + 3 * body->n_joints;
  char **names = mocap__calloc(nc, sizeof *names);
  if (!names) return MOCAP_E_NOMEM;
  int st = MOCAP_OK;
  names[0] = mocap__malloc(5);
  if (names[0]) memcpy(names[0], "time", 5);
  else st = MOCAP_E_NOMEM;
  for (size_t j = 0; j < body->n_joints && st == MOCAP_OK; ++j) {
    for (int c = 0; c < 3; ++c) {
      size_t len = strlen(body->joints[j].name) + strlen(comp[c]) + 2;
      char *s = mocap__malloc(len);
      if (!s) {
        st = MOCAP_E_NOMEM;
        break;
      }
      snprintf(s, len, "%s.%s", body->joints[j].name, comp[c]);
      names[1 + 3 * j + (size_t)c] = s;
    }
  }
  mocap_table *t = NULL;
  if (st == MOCAP_OK) st = mocap_table_create(n_rows, nc, (const char *const *)names, &t);
  for (size_t i = 0; i < nc; ++i) mocap__free(names[i]);
  mocap__free(names);
  if (st != MOCAP_OK) return st;
  size_t ns = body->n_segments;
  for (size_t r = 0; r < n_rows; ++r) {
    double *row = t->data + r * nc;
    row[0] = times[r];
    for (size_t j = 0; j < body->n_joints; ++j) {
      const mocap_joint *jt = &body->joints[j];
      const double *qp = seg_quat + (r * ns + (size_t)jt->parent) * 4;
      const double *qc = seg_quat + (r * ns + (size_t)jt->child) * 4;
      mocap_angles_joint(qp, qc, row + 1 + 3 * j);
    }
  }
  *out = t;
  return MOCAP_OK;
}
