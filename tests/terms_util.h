/* terms_util.h: what the cost terms' tests share (test_terms.c,
 * test_hinge.c): a small reproducible random stream, random vectors,
 * rotations and SPD matrices, and a quaternion block's tangent Jacobian. */
#ifndef MOCAP_TEST_TERMS_UTIL_H
#define MOCAP_TEST_TERMS_UTIL_H

#include <math.h>
#include <stdint.h>

#include "mocap/quat.h"
#include "mocap/vec3.h"

/* Residuals at a consistent point: round-off of a few rotations and sums of
 * O(10) numbers, times a weight of up to ~100. */
#define TOL_ZERO 1e-9
/* Residual values against a closed form (same round-off budget). */
#define TOL_VALUE 1e-9

/* ---- a small reproducible random stream (xorshift64*) -------------------- */

typedef struct rng {
  uint64_t s;
} rng;

static inline double urand(rng *r) {
  r->s ^= r->s >> 12;
  r->s ^= r->s << 25;
  r->s ^= r->s >> 27;
  return (double)((r->s * 2685821657736338717ULL) >> 11) * (1.0 / 9007199254740992.0);
}

static inline double urange(rng *r, double a, double b) { return a + (b - a) * urand(r); }

static inline double nrand(rng *r) {
  double u = urand(r), v = urand(r);
  if (u < 1e-300) u = 1e-300;
  return sqrt(-2.0 * log(u)) * cos(2.0 * MOCAP_PI * v);
}

static inline void nvec(rng *r, double s, double *x, int n) {
  for (int i = 0; i < n; ++i) x[i] = s * nrand(r);
}

static inline void unit_vec(rng *r, double u[3]) {
  double n;
  do {
    nvec(r, 1.0, u, 3);
    n = mocap_vec3_norm(u);
  } while (n < 1e-3);
  mocap_vec3_scale(u, 1.0 / n, u);
}

/* A rotation vector of random direction and angle in [0, max] (exactly zero
 * for kind 0, to exercise Log at the identity). */
static inline void rand_rotvec(rng *r, int kind, double max, double phi[3]) {
  unit_vec(r, phi);
  double a = kind == 0 ? 0.0 : urange(r, 0.0, max);
  mocap_vec3_scale(phi, a, phi);
}

/* Unit quaternion; kind selects near identity, near pi, or uniform; some
 * come with w < 0 (the same rotation). */
static inline void rand_quat(rng *r, int kind, double q[4]) {
  double u[3];
  switch (kind % 5) {
    case 0:
      unit_vec(r, u);
      mocap_quat_from_axis_angle(u, urange(r, 0.0, 1e-3), q);
      break;
    case 1:
      unit_vec(r, u);
      mocap_quat_from_axis_angle(u, MOCAP_PI - urange(r, 0.0, 1e-3), q);
      break;
    default:
      nvec(r, 1.0, q, 4);
      if (mocap_quat_normalize(q) == 0.0) mocap_quat_identity(q);
      break;
  }
  if (kind % 7 == 3)
    for (int i = 0; i < 4; ++i) q[i] = -q[i];
}

/* q (x) Exp(phi) */
static inline void quat_perturb(const double q[4], const double phi[3], double out[4]) { mocap_quat_plus(q, phi, out); }

/* A random SPD n x n matrix (row-major), eigenvalues roughly in [scale, 3 scale]. */
static inline void rand_spd(rng *r, int n, double scale, double *S) {
  double B[81];
  nvec(r, 1.0, B, n * n);
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j) {
      double s = 0.0;
      for (int k = 0; k < n; ++k) s += B[n * i + k] * B[n * j + k];
      S[n * i + j] = scale * (s / (2.0 * n) + (i == j ? 1.0 : 0.0));
    }
}

static inline double max_abs(const double *x, int n) {
  double m = 0.0;
  for (int i = 0; i < n; ++i) m = fmax(m, fabs(x[i]));
  return m;
}

/* The tangent Jacobian (m x 3) of one quaternion block at a point, from the
 * ambient one the term returns. */
static inline void tangent_jacobian(const double *Ja, const double q[4], int m, double *Jt) {
  double P[12];
  mocap_quat_plus_jacobian(q, P);
  for (int i = 0; i < m; ++i)
    for (int j = 0; j < 3; ++j) {
      double s = 0.0;
      for (int k = 0; k < 4; ++k) s += Ja[4 * i + k] * P[3 * k + j];
      Jt[3 * i + j] = s;
    }
}

#endif
