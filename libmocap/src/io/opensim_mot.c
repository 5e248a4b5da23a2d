/* opensim_mot.c: joint angles as an OpenSim motion file (.mot, Storage
 * version 1) with the coordinate names and signs of the Rajagopal (2015)
 * full-body model (opensim.h; docs/opensim.md gives the table with the
 * sources checked).
 *
 * Every coordinate comes from the relative rotation q^{PC} = q^{LP}^c (x)
 * q^{LC} of two segments of a pose table (P = ground for the pelvis), turned
 * into OpenSim axes, q_os = q^{GL} (x) q^{PC} (x) q^{LG}: the same physical
 * rotation with both frames' axes renamed (libmocap x, y, z = OpenSim X, -Z,
 * Y). OpenSim's joints rotate body-fixed about Z, then X, then Y (rotation1
 * flexion, rotation2 adduction, rotation3 rotation), so q_os is decomposed
 * as R = Rz(a1) Rx(a2) Ry(a3), and a coordinate is sign * a_k. Because
 * libmocap's own joint angles are R^{PC} = Ry(flexion) Rx(abduction)
 * Rz(rotation) (docs/conventions.md) and C Ry(f) C^T = Rz(-f), the
 * decomposition is exact: a1 = -flexion, a2 = abduction, a3 = rotation of
 * the same joint. */
#define _POSIX_C_SOURCE 200809L
#include "mocap/opensim.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#include "core/util.h"
#include "io/atomic.h"
#include "mocap/quat.h"

/* Which number of the pose a coordinate is: a Z-X-Y Cardan angle of its
 * joint, or a component (OpenSim axes) of the child's position. */
enum { A_Z = 0, A_X = 1, A_Y = 2, T_X = 3, T_Y = 4, T_Z = 5 };

typedef struct coordinate {
  const char *name;
  const char *parent; /* NULL: ground */
  const char *child;
  int what;           /* A_* or T_* */
  int sign;           /* Rajagopal's positive direction */
} coordinate;

/* Rajagopal (2015) coordinates, in that model's order. Left-side adduction
 * and rotation axes point the other way (-X, -Y), so that adduction and
 * internal rotation are positive on both sides; the knee rotates about -Z
 * (flexion positive, unlike gait2392's); the lumbar joint joins the pelvis
 * and the torso (libmocap's t8: the lumbar and lower thoracic joints
 * together); the shoulder joins the torso and the humerus (through the
 * shoulder girdle). */
static const coordinate COORDS[] = {
    {"pelvis_tilt", NULL, "pelvis", A_Z, 1},
    {"pelvis_list", NULL, "pelvis", A_X, 1},
    {"pelvis_rotation", NULL, "pelvis", A_Y, 1},
    {"pelvis_tx", NULL, "pelvis", T_X, 1},
    {"pelvis_ty", NULL, "pelvis", T_Y, 1},
    {"pelvis_tz", NULL, "pelvis", T_Z, 1},
    {"hip_flexion_r", "pelvis", "r_upper_leg", A_Z, 1},
    {"hip_adduction_r", "pelvis", "r_upper_leg", A_X, 1},
    {"hip_rotation_r", "pelvis", "r_upper_leg", A_Y, 1},
    {"knee_angle_r", "r_upper_leg", "r_lower_leg", A_Z, -1},
    {"ankle_angle_r", "r_lower_leg", "r_foot", A_Z, 1},
    {"mtp_angle_r", "r_foot", "r_toe", A_Z, 1},
    {"hip_flexion_l", "pelvis", "l_upper_leg", A_Z, 1},
    {"hip_adduction_l", "pelvis", "l_upper_leg", A_X, -1},
    {"hip_rotation_l", "pelvis", "l_upper_leg", A_Y, -1},
    {"knee_angle_l", "l_upper_leg", "l_lower_leg", A_Z, -1},
    {"ankle_angle_l", "l_lower_leg", "l_foot", A_Z, 1},
    {"mtp_angle_l", "l_foot", "l_toe", A_Z, 1},
    {"lumbar_extension", "pelvis", "t8", A_Z, 1},
    {"lumbar_bending", "pelvis", "t8", A_X, 1},
    {"lumbar_rotation", "pelvis", "t8", A_Y, 1},
    {"arm_flex_r", "t8", "r_upper_arm", A_Z, 1},
    {"arm_add_r", "t8", "r_upper_arm", A_X, 1},
    {"arm_rot_r", "t8", "r_upper_arm", A_Y, 1},
    {"elbow_flex_r", "r_upper_arm", "r_forearm", A_Z, 1},
    {"arm_flex_l", "t8", "l_upper_arm", A_Z, 1},
    {"arm_add_l", "t8", "l_upper_arm", A_X, -1},
    {"arm_rot_l", "t8", "l_upper_arm", A_Y, -1},
    {"elbow_flex_l", "l_upper_arm", "l_forearm", A_Z, 1},
};
#define N_COORDS (sizeof COORDS / sizeof COORDS[0])

/* The columns <seg>.<c0..> (n of them) or -1 for all if <seg>.<c0> is absent;
 * -2 when only some are present. */
static int find_cols(const mocap_table *t, const char *seg, const char *const *comp, int n, int *col) {
  int found = 0;
  for (int k = 0; k < n; ++k) {
    char nm[512];
    snprintf(nm, sizeof nm, "%s.%s", seg, comp[k]);
    col[k] = mocap_table_find(t, nm);
    found += col[k] >= 0;
  }
  return found == n ? 0 : found == 0 ? -1 : -2;
}

/* R = Rz(a[0]) Rx(a[1]) Ry(a[2]) of q, in degrees. */
static void zxy_angles(const double q[4], double a[3]) {
  double R[9];
  mocap_quat_to_rotmat(q, R);
  double s = R[7] > 1.0 ? 1.0 : R[7] < -1.0 ? -1.0 : R[7];
  a[0] = atan2(-R[1], R[4]) / MOCAP_DEG2RAD;
  a[1] = asin(s) / MOCAP_DEG2RAD;
  a[2] = atan2(-R[6], R[8]) / MOCAP_DEG2RAD;
}

int mocap_opensim_mot_write(const mocap_table *segments, const char *segments_name, const char *name,
                            const char *path, mocap_error *err) {
  const char *tn = segments_name ? segments_name : "segments";
  if (!segments || !path) return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "mot write: NULL argument");
  int tcol = mocap_table_find(segments, "time");
  if (tcol < 0) return mocap_error_set(err, MOCAP_E_PARSE, tn, 1, "no 'time' column");
  static const char *const qc[4] = {"qw", "qx", "qy", "qz"};
  static const char *const pc[3] = {"px", "py", "pz"};
  /* The coordinates this table determines and their source columns. */
  int use[N_COORDS], pq[N_COORDS][4], cq[N_COORDS][4], cp[N_COORDS][3];
  size_t n_use = 0;
  for (size_t i = 0; i < N_COORDS; ++i) {
    const coordinate *c = &COORDS[i];
    int okc = c->what >= T_X ? find_cols(segments, c->child, pc, 3, cp[i]) : find_cols(segments, c->child, qc, 4, cq[i]);
    int okp = c->parent && c->what < T_X ? find_cols(segments, c->parent, qc, 4, pq[i]) : 0;
    if (okc == -2 || okp == -2)
      return mocap_error_set(err, MOCAP_E_PARSE, tn, 1, "segment '%s': some of its %s columns are missing",
                             okp == -2 ? c->parent : c->child, c->what >= T_X ? ".px .py .pz" : ".qw .qx .qy .qz");
    use[i] = okc == 0 && okp == 0;
    n_use += (size_t)use[i];
  }
  if (!n_use)
    return mocap_error_set(err, MOCAP_E_PARSE, tn, 1,
                           "no OpenSim coordinate can be computed: the table has none of the segments pelvis, "
                           "r_upper_leg, ... (docs/opensim.md)");
  size_t nr = segments->n_rows, nc = segments->n_cols;
  double *prev = mocap__calloc(N_COORDS, sizeof *prev);
  if (!prev) return mocap_error_set(err, MOCAP_E_NOMEM, tn, 0, "out of memory");
  mocap__atomic_file af;
  int st = mocap__atomic_open(&af, path, err);
  if (st != MOCAP_OK) {
    mocap__free(prev);
    return st;
  }
  FILE *f = af.fp;
  fprintf(f, "%s\nversion=1\nnRows=%zu\nnColumns=%zu\ninDegrees=yes\nendheader\ntime", name ? name : "Coordinates", nr,
          n_use + 1);
  for (size_t i = 0; i < N_COORDS; ++i)
    if (use[i]) fprintf(f, "\t%s", COORDS[i].name);
  fputc('\n', f);
  static const double gl[4] = MOCAP_OPENSIM_Q_GL;
  double lg[4];
  mocap_quat_conj(gl, lg);
  for (size_t r = 0; r < nr; ++r) {
    const double *row = segments->data + r * nc;
    fprintf(f, "%.17g", row[tcol]);
    for (size_t i = 0; i < N_COORDS; ++i) {
      if (!use[i]) continue;
      const coordinate *c = &COORDS[i];
      double v;
      if (c->what >= T_X) {
        /* OpenSim X = x, Y = z, Z = -y (metres). */
        const double p[3] = {row[cp[i][0]], row[cp[i][1]], row[cp[i][2]]};
        v = c->what == T_X ? p[0] : c->what == T_Y ? p[2] : -p[1];
      } else {
        double qp[4] = {1, 0, 0, 0}, qch[4], rel[4], t[4], os[4], a[3];
        for (int k = 0; k < 4; ++k) {
          qch[k] = row[cq[i][k]];
          if (c->parent) qp[k] = row[pq[i][k]];
        }
        mocap_quat_normalize(qch);
        mocap_quat_normalize(qp);
        mocap_quat_conj(qp, t);
        mocap_quat_mul(t, qch, rel);
        mocap_quat_mul(gl, rel, t);
        mocap_quat_mul(t, lg, os);
        zxy_angles(os, a);
        v = c->sign * a[c->what];
        /* Unwrapped so that a turn past +-180 deg stays continuous. */
        if (r > 0) v += 360.0 * round((prev[i] - v) / 360.0);
      }
      prev[i] = v;
      fprintf(f, "\t%.17g", v + 0.0); /* + 0.0: no "-0" */
    }
    fputc('\n', f);
  }
  mocap__free(prev);
  return mocap__atomic_commit(&af, err);
}
