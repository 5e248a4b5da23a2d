/* vec3.c: 3-vectors and row-major 3x3 matrices. Outputs may alias inputs. */
#include <math.h>
#include <string.h>

#include "mocap/vec3.h"

double mocap_vec3_dot(const double a[3], const double b[3]) {
  return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
}
double mocap_vec3_norm(const double a[3]) { return sqrt(mocap_vec3_dot(a, a)); }
void mocap_vec3_cross(const double a[3], const double b[3], double out[3]) {
  double r[3] = {a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]};
  memcpy(out, r, sizeof r);
}
void mocap_vec3_add(const double a[3], const double b[3], double out[3]) {
  for (int i = 0; i < 3; ++i) out[i] = a[i] + b[i];
}
void mocap_vec3_sub(const double a[3], const double b[3], double out[3]) {
  for (int i = 0; i < 3; ++i) out[i] = a[i] - b[i];
}
void mocap_vec3_scale(const double a[3], double s, double out[3]) {
  for (int i = 0; i < 3; ++i) out[i] = s * a[i];
}
void mocap_vec3_axpy(const double a[3], double s, const double b[3], double out[3]) {
  for (int i = 0; i < 3; ++i) out[i] = a[i] + s * b[i];
}
void mocap_mat3_skew(const double a[3], double out[9]) {
  double r[9] = {0, -a[2], a[1], a[2], 0, -a[0], -a[1], a[0], 0};
  memcpy(out, r, sizeof r);
}
void mocap_mat3_identity(double out[9]) {
  static const double I[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1};
  memcpy(out, I, sizeof I);
}
void mocap_mat3_mul(const double a[9], const double b[9], double out[9]) {
  double r[9];
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j)
      r[3 * i + j] = a[3 * i] * b[j] + a[3 * i + 1] * b[3 + j] + a[3 * i + 2] * b[6 + j];
  memcpy(out, r, sizeof r);
}
void mocap_mat3_tmul(const double a[9], const double b[9], double out[9]) {
  double r[9];
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j)
      r[3 * i + j] = a[i] * b[j] + a[3 + i] * b[3 + j] + a[6 + i] * b[6 + j];
  memcpy(out, r, sizeof r);
}
void mocap_mat3_transpose(const double a[9], double out[9]) {
  double r[9] = {a[0], a[3], a[6], a[1], a[4], a[7], a[2], a[5], a[8]};
  memcpy(out, r, sizeof r);
}
void mocap_mat3_mulv(const double a[9], const double v[3], double out[3]) {
  double r[3];
  for (int i = 0; i < 3; ++i) r[i] = a[3 * i] * v[0] + a[3 * i + 1] * v[1] + a[3 * i + 2] * v[2];
  memcpy(out, r, sizeof r);
}
void mocap_mat3_tmulv(const double a[9], const double v[3], double out[3]) {
  double r[3];
  for (int i = 0; i < 3; ++i) r[i] = a[i] * v[0] + a[3 + i] * v[1] + a[6 + i] * v[2];
  memcpy(out, r, sizeof r);
}
