/* smoother.c: the offline variant of the orientation filter (filter.h,
 * docs/filter.md "Offline"). Every output sample uses the whole recording:
 *  1. the online filter forward and backward in time; their bias estimates
 *     (b_f, P_f from the past, b_b, P_b from the future) are fused,
 *       b = b_f + P_f (P_f + P_b)^{-1} (b_b - b_f);
 *  2. the gyroscope less that bias is integrated once more (the trapezoid
 *     of the online filter) into the almost-inertial frame I, q^{IS};
 *  3. a^I = R^{IS} f^S is low-passed with zero phase (the Butterworth of the
 *     online filter forward, then backward; time constant offline_tau_acc),
 *     so the inclination no longer lags by the low-pass;
 *  4. q^{EI}_k = Rz(-psi) (x) C_k, C_k the smallest rotation taking that
 *     direction to e_z, psi the heading that makes E's x the horizontal part
 *     of the sensor's x at the first sample (the online convention).
 * Rest is where either pass detected it. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "filter/filter_internal.h"
#include "filter/lowpass.h"
#include "mocap/filter.h"
#include "mocap/quat.h"
#include "mocap/vec3.h"

/* The inverse of a symmetric positive definite 3x3; 0 if singular. */
static int inv3(const double A[9], double B[9]) {
  double c[9] = {A[4] * A[8] - A[5] * A[7], A[2] * A[7] - A[1] * A[8], A[1] * A[5] - A[2] * A[4],
                 A[5] * A[6] - A[3] * A[8], A[0] * A[8] - A[2] * A[6], A[2] * A[3] - A[0] * A[5],
                 A[3] * A[7] - A[4] * A[6], A[1] * A[6] - A[0] * A[7], A[0] * A[4] - A[1] * A[3]};
  double det = A[0] * c[0] + A[1] * c[3] + A[2] * c[6];
  if (!(fabs(det) > 0)) return 0;
  for (int i = 0; i < 9; ++i) B[i] = c[i] / det;
  return 1;
}

int mocap_filter_smooth(const mocap_filter_options *o, size_t n, const double *gyr, const double *acc, double *quat,
                        double *bias, unsigned char *rest, mocap_error *err) {
  if (!gyr || !acc || !quat || n == 0) return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "filter: no samples or NULL array");
  mocap_filter *f = NULL;
  int st = mocap_filter_create(o, &f, err);
  if (st) return st;
  double *bf = malloc(n * 3 * sizeof *bf), *bb = malloc(n * 3 * sizeof *bb);
  double *Pf = malloc(n * 9 * sizeof *Pf), *Pb = malloc(n * 9 * sizeof *Pb), *ai = malloc(n * 3 * sizeof *ai);
  unsigned char *rf = malloc(n), *rb = malloc(n);
  if (!bf || !bb || !Pf || !Pb || !ai || !rf || !rb) {
    st = mocap_error_set(err, MOCAP_E_NOMEM, NULL, 0, "out of memory");
    goto done;
  }
  if ((st = mocap__filter_pass(f, n, gyr, acc, 0, NULL, bf, Pf, rf, err)) ||
      (st = mocap__filter_pass(f, n, gyr, acc, 1, NULL, bb, Pb, rb, err)))
    goto done;
  /* 1. Fused bias, into bf. */
  for (size_t k = 0; k < n; ++k) {
    double S[9], Si[9], G[9], d[3], x[3];
    for (int i = 0; i < 9; ++i) S[i] = Pf[9 * k + (size_t)i] + Pb[9 * k + (size_t)i];
    if (!inv3(S, Si)) continue;
    mocap_mat3_mul(Pf + 9 * k, Si, G);
    mocap_vec3_sub(bb + 3 * k, bf + 3 * k, d);
    mocap_mat3_mulv(G, d, x);
    mocap_vec3_add(bf + 3 * k, x, bf + 3 * k);
  }
  /* 2. Strapdown with the fused bias; 3. a^I, zero-phase low-pass. */
  double q[4] = {1, 0, 0, 0};
  for (size_t k = 0; k < n; ++k) {
    if (k > 0) {
      double w[3], dq[4];
      for (int i = 0; i < 3; ++i)
        w[i] = 0.5 * (gyr[3 * (k - 1) + (size_t)i] + gyr[3 * k + (size_t)i] - bf[3 * (k - 1) + (size_t)i] - bf[3 * k + (size_t)i]) /
               o->rate_hz;
      mocap_quat_exp(w, dq);
      mocap_quat_mul(q, dq, q);
      mocap_quat_normalize(q);
    }
    memcpy(quat + 4 * k, q, sizeof q);
    mocap_quat_rotate(q, acc + 3 * k, ai + 3 * k);
  }
  mocap__lowpass_filtfilt(ai, n, 3, o->offline_tau_acc, 1.0 / o->rate_hz);
  /* 4. The inclination correction at every sample, with the heading gauge
   * of the first. */
  double rz[4] = {1, 0, 0, 0};
  for (size_t k = 0; k < n; ++k) {
    double u[3], c[4], qe[4];
    double na = mocap_vec3_norm(ai + 3 * k);
    if (!(na > 0)) {
      st = mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "filter: sample %zu: zero low-passed specific force", k);
      goto done;
    }
    mocap_vec3_scale(ai + 3 * k, 1.0 / na, u);
    mocap__filter_tilt_to_vertical(u, c);
    if (k == 0) {
      double ex[3] = {1, 0, 0}, x[3];
      mocap_quat_rotate(c, ex, x); /* the sensor's x in E' (q^{IS}_0 = 1) */
      if (hypot(x[0], x[1]) < MOCAP__FILTER_TRIAD_MIN) {
        double ey[3] = {0, 1, 0}, y[3];
        mocap_quat_rotate(c, ey, y);
        x[0] = y[0], x[1] = y[1]; /* the sensor's y then gives E's x, as online */
      }
      double psi = atan2(x[1], x[0]), axis[3] = {0, 0, 1};
      mocap_quat_from_axis_angle(axis, -psi, rz);
    }
    mocap_quat_mul(rz, c, qe);
    mocap_quat_mul(qe, quat + 4 * k, quat + 4 * k);
    mocap_quat_normalize(quat + 4 * k);
    if (bias) memcpy(bias + 3 * k, bf + 3 * k, 3 * sizeof *bias);
    if (rest) rest[k] = rf[k] || rb[k];
  }
done:
  mocap_filter_destroy(&f);
  free(bf), free(bb), free(Pf), free(Pb), free(ai), free(rf), free(rb);
  return st;
}
