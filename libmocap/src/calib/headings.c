/* headings.c: the rotations behind calib.c's vertical and heading steps
 * (tilt correction, TRIAD on the magnetometer, the walking direction from
 * integrated inertial data) and the look-up of the sensor that gives a
 * segment its heading (calib_internal.h). */
#include <math.h>
#include <string.h>

#include "calib/calib_internal.h"
#include "mocap/quat.h"
#include "mocap/vec3.h"

static const double E_Z[3] = {0.0, 0.0, 1.0};

/* The smallest rotation q with R(q) a = b (a, b unit). */
static void quat_between(const double a[3], const double b[3], double q[4]) {
  double c[3];
  mocap_vec3_cross(a, b, c);
  double d = mocap_vec3_dot(a, b);
  if (d < -1 + 1e-12) {
    /* Opposite: half a turn about any axis orthogonal to a. */
    double e[3] = {1, 0, 0};
    if (fabs(a[0]) > 0.9) e[0] = 0, e[1] = 1;
    mocap_vec3_cross(a, e, c);
    mocap_vec3_scale(c, 1.0 / mocap_vec3_norm(c), c);
    q[0] = 0, q[1] = c[0], q[2] = c[1], q[3] = c[2];
    return;
  }
  q[0] = 1 + d, q[1] = c[0], q[2] = c[1], q[3] = c[2];
  mocap_quat_normalize(q);
}

/* Rotation by psi about e_z. */
void mocap__calib_quat_yaw(double psi, double q[4]) {
  q[0] = cos(0.5 * psi), q[1] = 0, q[2] = 0, q[3] = sin(0.5 * psi);
}

/* The template's q^{BS} tilted by the least rotation that maps the measured
 * up direction u^S to the segment's e_z. */
void mocap__calib_tilt_corrected(const double q_tmpl[4], const double u[3], double q[4]) {
  double ub[3], qc[4];
  mocap_quat_rotate(q_tmpl, u, ub);
  quat_between(ub, E_Z, qc);
  mocap_quat_mul(qc, q_tmpl, q);
  mocap_quat_normalize(q);
}

/* TRIAD at rest: q^{L'S} with L' z up (along u) and x along the horizontal
 * part of the field m. Returns -1 if m is (nearly) vertical. */
int mocap__calib_triad(const double u[3], const double m[3], double q[4]) {
  double x[3], y[3];
  mocap_vec3_axpy(m, -mocap_vec3_dot(m, u), u, x);
  double nx = mocap_vec3_norm(x);
  if (!(nx > 1e-3)) return -1;
  mocap_vec3_scale(x, 1.0 / nx, x);
  mocap_vec3_cross(u, x, y);
  /* Rows of R^{L'S} are the L' axes in S. */
  double R[9] = {x[0], x[1], x[2], y[0], y[1], y[2], u[0], u[1], u[2]};
  mocap_quat_from_rotmat(R, q);
  mocap_quat_normalize(q);
  return 0;
}

/* The walking direction seen by sensor s: integrated from rest at the end
 * of the still phase [k0, k1) (gyroscope bias = its still-phase mean,
 * gravity = the still-phase |f|), starting from the segment frame that q_bs
 * (tilt corrected) implies, its mean horizontal velocity over the next
 * window_s is the body's forward direction, the segment's x in the N-pose.
 * Returns the rotation about z that takes that velocity onto x, and its
 * speed (m/s) in *speed (0 if the recording ends first). */
double mocap__calib_walk_yaw(const mocap_recording *rec, int s, size_t k0, size_t k1, const double q_bs[4],
                             double gnorm, double window_s, double *speed) {
  double bias[3] = {0, 0, 0}, q[4], v[3] = {0, 0, 0}, vm[3] = {0, 0, 0}, dt = 1.0 / rec->rate_hz;
  *speed = 0;
  if (k1 + 2 >= rec->n_samples) return 0;
  for (size_t k = k0; k < k1; k++) mocap_vec3_add(bias, MOCAP_REC_GYR(rec, s, k), bias);
  mocap_vec3_scale(bias, 1.0 / (double)(k1 - k0), bias);
  memcpy(q, q_bs, sizeof q);
  size_t kend = k1 + (size_t)(window_s * rec->rate_hz);
  if (kend > rec->n_samples) kend = rec->n_samples;
  size_t m = 0;
  for (size_t k = k1 - 1; k + 1 < kend; k++) {
    double w[3], dq[4], qn[4], f[3], fa[3];
    /* Midpoint rule for the rotation and the specific force. */
    for (int i = 0; i < 3; i++) w[i] = 0.5 * (MOCAP_REC_GYR(rec, s, k)[i] + MOCAP_REC_GYR(rec, s, k + 1)[i]) - bias[i];
    mocap_vec3_scale(w, dt, w);
    mocap_quat_rotate(q, MOCAP_REC_ACC(rec, s, k), f);
    mocap_quat_exp(w, dq);
    mocap_quat_mul(q, dq, qn);
    mocap_quat_normalize(qn);
    memcpy(q, qn, sizeof q);
    mocap_quat_rotate(q, MOCAP_REC_ACC(rec, s, k + 1), fa);
    for (int i = 0; i < 3; i++) f[i] = 0.5 * (f[i] + fa[i]);
    f[2] -= gnorm;
    mocap_vec3_axpy(v, dt, f, v);
    mocap_vec3_add(vm, v, vm);
    m++;
  }
  if (m == 0) return 0;
  mocap_vec3_scale(vm, 1.0 / (double)m, vm);
  *speed = hypot(vm[0], vm[1]);
  return -atan2(vm[1], vm[0]);
}

/* The first sensor of b on segment seg, or -1. */
int mocap__calib_first_sensor_on(const mocap_body *b, int seg) {
  for (size_t s = 0; s < b->n_sensors; s++)
    if (b->sensors[s].segment == seg) return (int)s;
  return -1;
}

/* The first sensor on the nearest segment above seg that has one, or -1. */
int mocap__calib_sensor_above(const mocap_body *b, int seg) {
  for (int s = mocap__calib_first_sensor_on(b, seg); seg >= 0; s = mocap__calib_first_sensor_on(b, seg)) {
    if (s >= 0) return s;
    const int pj = b->segments[seg].parent_joint;
    seg = pj >= 0 ? b->joints[pj].parent : -1;
  }
  return -1;
}
