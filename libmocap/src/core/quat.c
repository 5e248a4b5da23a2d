/* quat.c: Hamilton unit quaternions [w,x,y,z] and SO(3) maps. */
#include <math.h>
#include <string.h>

#include "mocap/quat.h"
#include "mocap/vec3.h"

/* Below this angle (rad) the series forms of Exp, Log and Jr are used. */
#define MOCAP__SMALL_ANGLE 1e-6

void mocap_quat_identity(double q[4]) {
  q[0] = 1.0;
  q[1] = q[2] = q[3] = 0.0;
}

void mocap_quat_mul(const double a[4], const double b[4], double out[4]) {
  double r[4] = {
      a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3],
      a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2],
      a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1],
      a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0],
  };
  memcpy(out, r, sizeof r);
}

void mocap_quat_conj(const double q[4], double out[4]) {
  out[0] = q[0];
  out[1] = -q[1];
  out[2] = -q[2];
  out[3] = -q[3];
}

double mocap_quat_normalize(double q[4]) {
  double n = sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
  if (n > 0.0)
    for (int i = 0; i < 4; ++i) q[i] /= n;
  return n;
}

void mocap_quat_to_rotmat(const double q[4], double R[9]) {
  double w = q[0], x = q[1], y = q[2], z = q[3];
  R[0] = 1 - 2 * (y * y + z * z);
  R[1] = 2 * (x * y - w * z);
  R[2] = 2 * (x * z + w * y);
  R[3] = 2 * (x * y + w * z);
  R[4] = 1 - 2 * (x * x + z * z);
  R[5] = 2 * (y * z - w * x);
  R[6] = 2 * (x * z - w * y);
  R[7] = 2 * (y * z + w * x);
  R[8] = 1 - 2 * (x * x + y * y);
}

void mocap_quat_rotate(const double q[4], const double v[3], double out[3]) {
  double R[9];
  mocap_quat_to_rotmat(q, R);
  mocap_mat3_mulv(R, v, out);
}

void mocap_quat_rotate_inv(const double q[4], const double v[3], double out[3]) {
  double R[9];
  mocap_quat_to_rotmat(q, R);
  mocap_mat3_tmulv(R, v, out);
}

void mocap_quat_from_rotmat(const double R[9], double q[4]) {
  /* Shepperd: pick the largest of w, x, y, z to divide by. */
  double tr = R[0] + R[4] + R[8];
  if (tr > R[0] && tr > R[4] && tr > R[8]) {
    double s = 2.0 * sqrt(1.0 + tr);
    q[0] = 0.25 * s;
    q[1] = (R[7] - R[5]) / s;
    q[2] = (R[2] - R[6]) / s;
    q[3] = (R[3] - R[1]) / s;
  } else if (R[0] > R[4] && R[0] > R[8]) {
    double s = 2.0 * sqrt(1.0 + R[0] - R[4] - R[8]);
    q[0] = (R[7] - R[5]) / s;
    q[1] = 0.25 * s;
    q[2] = (R[1] + R[3]) / s;
    q[3] = (R[2] + R[6]) / s;
  } else if (R[4] > R[8]) {
    double s = 2.0 * sqrt(1.0 + R[4] - R[0] - R[8]);
    q[0] = (R[2] - R[6]) / s;
    q[1] = (R[1] + R[3]) / s;
    q[2] = 0.25 * s;
    q[3] = (R[5] + R[7]) / s;
  } else {
    double s = 2.0 * sqrt(1.0 + R[8] - R[0] - R[4]);
    q[0] = (R[3] - R[1]) / s;
    q[1] = (R[2] + R[6]) / s;
    q[2] = (R[5] + R[7]) / s;
    q[3] = 0.25 * s;
  }
  if (q[0] < 0)
    for (int i = 0; i < 4; ++i) q[i] = -q[i];
  mocap_quat_normalize(q);
}

void mocap_quat_exp(const double phi[3], double q[4]) {
  double th = mocap_vec3_norm(phi);
  double h = 0.5 * th, s;
  if (th < MOCAP__SMALL_ANGLE) {
    s = 0.5 - th * th / 48.0; /* sin(th/2)/th */
    q[0] = 1.0 - th * th / 8.0;
  } else {
    s = sin(h) / th;
    q[0] = cos(h);
  }
  q[1] = s * phi[0];
  q[2] = s * phi[1];
  q[3] = s * phi[2];
}

void mocap_quat_log(const double q[4], double phi[3]) {
  double w = q[0], v[3] = {q[1], q[2], q[3]};
  if (w < 0) { /* the same rotation; keep |phi| <= pi */
    w = -w;
    v[0] = -v[0];
    v[1] = -v[1];
    v[2] = -v[2];
  }
  double n = mocap_vec3_norm(v), f;
  if (n < MOCAP__SMALL_ANGLE * w)
    f = 2.0 / w * (1.0 - n * n / (3.0 * w * w));
  else
    f = 2.0 * atan2(n, w) / n;
  mocap_vec3_scale(v, f, phi);
}

void mocap_quat_from_axis_angle(const double axis[3], double angle, double q[4]) {
  double n = mocap_vec3_norm(axis);
  double phi[3] = {0, 0, 0};
  if (n > 0) mocap_vec3_scale(axis, angle / n, phi);
  mocap_quat_exp(phi, q);
}

double mocap_quat_angle_between(const double a[4], const double b[4]) {
  double ac[4], d[4], phi[3];
  mocap_quat_conj(a, ac);
  mocap_quat_mul(ac, b, d);
  mocap_quat_log(d, phi);
  return mocap_vec3_norm(phi);
}

void mocap_quat_plus(const double q[4], const double delta[3], double out[4]) {
  double e[4];
  mocap_quat_exp(delta, e);
  mocap_quat_mul(q, e, out);
}

void mocap_quat_plus_jacobian(const double q[4], double J[12]) {
  double w = 0.5 * q[0], x = 0.5 * q[1], y = 0.5 * q[2], z = 0.5 * q[3];
  double r[12] = {-x, -y, -z, w, -z, y, z, w, -x, -y, x, w};
  memcpy(J, r, sizeof r);
}

void mocap_so3_right_jacobian(const double phi[3], double J[9]) {
  double th2 = mocap_vec3_dot(phi, phi), th = sqrt(th2), a, b, K[9], K2[9];
  if (th < MOCAP__SMALL_ANGLE) {
    a = 0.5 - th2 / 24.0;
    b = 1.0 / 6.0 - th2 / 120.0;
  } else {
    a = (1.0 - cos(th)) / th2;
    b = (th - sin(th)) / (th2 * th);
  }
  mocap_mat3_skew(phi, K);
  mocap_mat3_mul(K, K, K2);
  for (int i = 0; i < 9; ++i) J[i] = (i % 4 == 0 ? 1.0 : 0.0) - a * K[i] + b * K2[i];
}

void mocap_so3_right_jacobian_inv(const double phi[3], double J[9]) {
  double th2 = mocap_vec3_dot(phi, phi), th = sqrt(th2), c, K[9], K2[9];
  if (th < MOCAP__SMALL_ANGLE)
    c = 1.0 / 12.0 + th2 / 720.0;
  else
    c = 1.0 / th2 - (1.0 + cos(th)) / (2.0 * th * sin(th));
  mocap_mat3_skew(phi, K);
  mocap_mat3_mul(K, K, K2);
  for (int i = 0; i < 9; ++i) J[i] = (i % 4 == 0 ? 1.0 : 0.0) + 0.5 * K[i] + c * K2[i];
}

void mocap_quat_lift_jacobian(const double q[4], const double *Jt, int m, double *Ja) {
  double P[12]; /* 3x4 = 4 plus_jacobian^T */
  const double w = q[0], x = q[1], y = q[2], z = q[3];
  const double r[12] = {-x, w, z, -y, -y, -z, w, x, -z, y, -x, w};
  for (int i = 0; i < 12; ++i) P[i] = 2.0 * r[i];
  for (int i = 0; i < m; ++i)
    for (int j = 0; j < 4; ++j)
      Ja[4 * i + j] = Jt[3 * i] * P[j] + Jt[3 * i + 1] * P[4 + j] + Jt[3 * i + 2] * P[8 + j];
}
