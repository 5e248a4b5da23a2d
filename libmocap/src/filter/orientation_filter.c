/* orientation_filter.c: the online gyroscope + accelerometer orientation
 * filter of filter.h (docs/filter.md), one sample at a time.
 *
 * Per sample k (interval ts):
 *  1. rest detection: the gyroscope and accelerometer stay within rest_gyr /
 *     rest_acc of their low-pass (rest_tau), and the low-passed rate within
 *     bias_clip, for rest_min_s;
 *  2. strapdown into the almost-inertial frame I:
 *       q^{IS}_k = q^{IS}_{k-1} (x) Exp( ((w_{k-1} + w_k) / 2 - b) ts )
 *     (the trapezoid of instantaneous rates: no half-sample lag);
 *  3. a^I = R^{IS} f^S, low-passed in I (tau_acc): gravity is constant in I
 *     up to the slow drift of I, a linear acceleration averages out;
 *  4. the inclination correction q^{EI} <- C (x) q^{EI}, C the smallest
 *     rotation taking u = R^{EI} a^I_lp / |.| to e_z (about a horizontal axis,
 *     so E's heading never changes by it);
 *  5. the bias (S frame, covariance P) by a Kalman filter: the correction
 *     rate y = Log(C) / ts (horizontal part, rad/s in E) measures the bias
 *     error through y = H (b_true - b), H = -[e_x e_y]^T R^{EI} LP(R^{IS})
 *     (a bias error db turns I at R^{IS} db, which the correction undoes);
 *     at rest the gyroscope measures b directly (H = I). Between samples P
 *     grows by bias_sigma_init^2 ts / bias_forgetting_s and is capped at
 *     bias_sigma_init^2 per axis; b is clipped to bias_clip.
 * Output q^{ES} = q^{EI} (x) q^{IS}. */
#include "mocap/filter.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "filter/filter_internal.h"
#include "filter/lowpass.h"
#include "mocap/quat.h"
#include "mocap/vec3.h"

struct mocap_filter {
  mocap_filter_options opt;
  double ts;
  size_t k;                 /* samples seen */
  double q_is[4];           /* q^{IS} */
  double q_ei[4];           /* q^{EI} */
  double bias[3], P[9];
  double prev_gyr[3];
  mocap__lowpass lp_acc;    /* a^I */
  mocap__lowpass lp_rot;    /* R^{IS}, 9 channels */
  mocap__lowpass lp_rest_gyr, lp_rest_acc;
  double a_lp[3], R_lp[9];
  double rest_time;
  int rest;
};

mocap_filter_options mocap_filter_options_default(double rate_hz) {
  mocap_filter_options o;
  memset(&o, 0, sizeof o);
  o.rate_hz = rate_hz;
  o.tau_acc = MOCAP_FILTER_DEFAULT_TAU_ACC;
  o.offline_tau_acc = MOCAP_FILTER_DEFAULT_OFFLINE_TAU_ACC;
  o.motion_bias = 1;
  o.rest_bias = 1;
  o.bias_sigma_init = MOCAP_FILTER_DEFAULT_BIAS_SIGMA_INIT;
  o.bias_forgetting_s = MOCAP_FILTER_DEFAULT_BIAS_FORGETTING_S;
  o.bias_clip = MOCAP_FILTER_DEFAULT_BIAS_CLIP;
  o.bias_sigma_motion = MOCAP_FILTER_DEFAULT_BIAS_SIGMA_MOTION;
  o.bias_sigma_rest = MOCAP_FILTER_DEFAULT_BIAS_SIGMA_REST;
  o.rest_min_s = MOCAP_FILTER_DEFAULT_REST_MIN_S;
  o.rest_tau = MOCAP_FILTER_DEFAULT_REST_TAU;
  o.rest_gyr = MOCAP_FILTER_DEFAULT_REST_GYR;
  o.rest_acc = MOCAP_FILTER_DEFAULT_REST_ACC;
  return o;
}

int mocap_filter_options_validate(const mocap_filter_options *o, mocap_error *err) {
  if (!o) return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "filter options: NULL");
  const struct {
    const char *name;
    double v;
    int zero_ok;
  } f[] = {{"rate_hz", o->rate_hz, 0},
           {"tau_acc", o->tau_acc, 0},
           {"offline_tau_acc", o->offline_tau_acc, 0},
           {"bias_sigma_init", o->bias_sigma_init, 0},
           {"bias_forgetting_s", o->bias_forgetting_s, 0},
           {"bias_clip", o->bias_clip, 0},
           {"bias_sigma_motion", o->bias_sigma_motion, 0},
           {"bias_sigma_rest", o->bias_sigma_rest, 0},
           {"rest_min_s", o->rest_min_s, 1},
           {"rest_tau", o->rest_tau, 0},
           {"rest_gyr", o->rest_gyr, 0},
           {"rest_acc", o->rest_acc, 0}};
  for (size_t i = 0; i < sizeof f / sizeof f[0]; ++i)
    if (!isfinite(f[i].v) || !(f[i].zero_ok ? f[i].v >= 0 : f[i].v > 0))
      return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "filter options: %s: must be a finite number %s 0 (got %g)",
                             f[i].name, f[i].zero_ok ? ">=" : ">", f[i].v);
  return MOCAP_OK;
}

int mocap_filter_create(const mocap_filter_options *o, mocap_filter **out, mocap_error *err) {
  if (!out) return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "filter: NULL output");
  *out = NULL;
  int st = mocap_filter_options_validate(o, err);
  if (st) return st;
  mocap_filter *f = calloc(1, sizeof *f);
  if (!f) return mocap_error_set(err, MOCAP_E_NOMEM, NULL, 0, "out of memory");
  f->opt = *o;
  f->ts = 1.0 / o->rate_hz;
  mocap_filter_reset(f);
  *out = f;
  return MOCAP_OK;
}

void mocap_filter_destroy(mocap_filter **f) {
  if (!f || !*f) return;
  free(*f);
  *f = NULL;
}

void mocap_filter_reset(mocap_filter *f) {
  if (!f) return;
  const mocap_filter_options *o = &f->opt;
  f->k = 0;
  mocap_quat_identity(f->q_is);
  mocap_quat_identity(f->q_ei);
  memset(f->bias, 0, sizeof f->bias);
  memset(f->P, 0, sizeof f->P);
  for (int i = 0; i < 3; ++i) f->P[4 * i] = o->bias_sigma_init * o->bias_sigma_init;
  memset(f->prev_gyr, 0, sizeof f->prev_gyr);
  mocap__lowpass_init(&f->lp_acc, 3, o->tau_acc, f->ts);
  mocap__lowpass_init(&f->lp_rot, 9, o->tau_acc, f->ts);
  mocap__lowpass_init(&f->lp_rest_gyr, 3, o->rest_tau, f->ts);
  mocap__lowpass_init(&f->lp_rest_acc, 3, o->rest_tau, f->ts);
  memset(f->a_lp, 0, sizeof f->a_lp);
  mocap_mat3_identity(f->R_lp);
  f->rest_time = 0.0;
  f->rest = 0;
}

void mocap__filter_initial_heading(const double acc[3], double q_ei[4]) {
  /* TRIAD with E's z along the specific force (up) and E's x the horizontal
   * part of the sensor's x axis (or y, when x is vertical). Here I = S. */
  double z[3], x[3] = {1, 0, 0}, y[3];
  mocap_vec3_scale(acc, 1.0 / mocap_vec3_norm(acc), z);
  mocap_vec3_axpy(x, -mocap_vec3_dot(x, z), z, x);
  if (mocap_vec3_norm(x) < MOCAP__FILTER_TRIAD_MIN) {
    double e_y[3] = {0, 1, 0};
    mocap_vec3_axpy(e_y, -mocap_vec3_dot(e_y, z), z, x);
  }
  mocap_vec3_scale(x, 1.0 / mocap_vec3_norm(x), x);
  mocap_vec3_cross(z, x, y);
  double R[9] = {x[0], x[1], x[2], y[0], y[1], y[2], z[0], z[1], z[2]};
  mocap_quat_from_rotmat(R, q_ei);
}

void mocap__filter_tilt_to_vertical(const double u[3], double c[4]) {
  /* The rotation about the horizontal axis u x e_z by the angle between u
   * and e_z; u unit. Near u = -e_z (upside down) the axis is x. */
  double w2 = 0.5 * (1.0 + u[2]);
  if (w2 < MOCAP__FILTER_FLIP_MIN) {
    c[0] = 0.0, c[1] = 1.0, c[2] = 0.0, c[3] = 0.0;
    return;
  }
  double w = sqrt(w2);
  c[0] = w;
  c[1] = u[1] / (2.0 * w);
  c[2] = -u[0] / (2.0 * w);
  c[3] = 0.0;
  mocap_quat_normalize(c);
}

void mocap__filter_cap_covariance(double P[9], double var_max) {
  /* D P D with D_ii = min(1, sqrt(var_max / P_ii)) keeps P symmetric
   * positive semi-definite and every variance at most var_max. */
  double d[3];
  for (int i = 0; i < 3; ++i) d[i] = P[4 * i] > var_max ? sqrt(var_max / P[4 * i]) : 1.0;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) P[3 * i + j] *= d[i] * d[j];
}

/* Kalman update of b with y = H db + noise(var r per row), m rows (m = 2 or
 * 3), H m x 3 row-major. */
static void bias_update(mocap_filter *f, const double *H, const double *y, int m, double r) {
  double PHt[9], S[9], Si[9], K[9];
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < m; ++j) {
      double s = 0;
      for (int l = 0; l < 3; ++l) s += f->P[3 * i + l] * H[3 * j + l];
      PHt[3 * i + j] = s;
    }
  memset(S, 0, sizeof S);
  for (int i = 0; i < m; ++i)
    for (int j = 0; j < m; ++j) {
      double s = i == j ? r : 0.0;
      for (int l = 0; l < 3; ++l) s += H[3 * i + l] * PHt[3 * l + j];
      S[3 * i + j] = s;
    }
  if (m == 2) {
    double det = S[0] * S[4] - S[1] * S[3];
    if (!(det > 0)) return;
    Si[0] = S[4] / det, Si[1] = -S[1] / det, Si[3] = -S[3] / det, Si[4] = S[0] / det;
  } else {
    double det = S[0] * (S[4] * S[8] - S[5] * S[7]) - S[1] * (S[3] * S[8] - S[5] * S[6]) + S[2] * (S[3] * S[7] - S[4] * S[6]);
    if (!(det > 0)) return;
    Si[0] = (S[4] * S[8] - S[5] * S[7]) / det, Si[1] = (S[2] * S[7] - S[1] * S[8]) / det, Si[2] = (S[1] * S[5] - S[2] * S[4]) / det;
    Si[3] = (S[5] * S[6] - S[3] * S[8]) / det, Si[4] = (S[0] * S[8] - S[2] * S[6]) / det, Si[5] = (S[2] * S[3] - S[0] * S[5]) / det;
    Si[6] = (S[3] * S[7] - S[4] * S[6]) / det, Si[7] = (S[1] * S[6] - S[0] * S[7]) / det, Si[8] = (S[0] * S[4] - S[1] * S[3]) / det;
  }
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < m; ++j) {
      double s = 0;
      for (int l = 0; l < m; ++l) s += PHt[3 * i + l] * Si[3 * l + j];
      K[3 * i + j] = s;
    }
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < m; ++j) f->bias[i] += K[3 * i + j] * y[j];
  /* P <- P - K H P = P - K (P H^T)^T, symmetrised. */
  double Pn[9];
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) {
      double s = 0;
      for (int l = 0; l < m; ++l) s += K[3 * i + l] * PHt[3 * j + l];
      Pn[3 * i + j] = f->P[3 * i + j] - s;
    }
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) f->P[3 * i + j] = 0.5 * (Pn[3 * i + j] + Pn[3 * j + i]);
}

static void rest_detect(mocap_filter *f, const double gyr[3], const double acc[3]) {
  const mocap_filter_options *o = &f->opt;
  double g_lp[3], a_lp[3];
  mocap__lowpass_step(&f->lp_rest_gyr, gyr, g_lp);
  mocap__lowpass_step(&f->lp_rest_acc, acc, a_lp);
  double dg[3], da[3];
  mocap_vec3_sub(gyr, g_lp, dg);
  mocap_vec3_sub(acc, a_lp, da);
  int still = mocap_vec3_norm(dg) < o->rest_gyr && mocap_vec3_norm(da) < o->rest_acc &&
              fabs(g_lp[0]) < o->bias_clip && fabs(g_lp[1]) < o->bias_clip && fabs(g_lp[2]) < o->bias_clip;
  f->rest_time = still ? f->rest_time + f->ts : 0.0;
  f->rest = still && f->rest_time >= o->rest_min_s;
}

int mocap_filter_update(mocap_filter *f, const double gyr[3], const double acc[3]) {
  if (!f || !gyr || !acc) return MOCAP_E_INVALID;
  for (int i = 0; i < 3; ++i)
    if (!isfinite(gyr[i]) || !isfinite(acc[i])) return MOCAP_E_INVALID;
  if (!(mocap_vec3_norm(acc) > 0)) return MOCAP_E_INVALID;
  const mocap_filter_options *o = &f->opt;
  const double ts = f->ts;
  rest_detect(f, gyr, acc);
  if (f->k == 0) {
    mocap__filter_initial_heading(acc, f->q_ei);
  } else {
    double w[3], dq[4];
    for (int i = 0; i < 3; ++i) w[i] = (0.5 * (f->prev_gyr[i] + gyr[i]) - f->bias[i]) * ts;
    mocap_quat_exp(w, dq);
    mocap_quat_mul(f->q_is, dq, f->q_is);
    mocap_quat_normalize(f->q_is);
  }
  memcpy(f->prev_gyr, gyr, sizeof f->prev_gyr);
  ++f->k;

  /* Accelerometer in I, low-passed; the rotation R^{IS} with the same filter. */
  double R_is[9], a_i[3];
  mocap_quat_to_rotmat(f->q_is, R_is);
  mocap_mat3_mulv(R_is, acc, a_i);
  mocap__lowpass_step(&f->lp_acc, a_i, f->a_lp);
  mocap__lowpass_step(&f->lp_rot, R_is, f->R_lp);

  /* Inclination correction. */
  double a_e[3], u[3], c[4], delta[3];
  mocap_quat_rotate(f->q_ei, f->a_lp, a_e);
  double na = mocap_vec3_norm(a_e);
  if (!(na > 0)) return MOCAP_OK;
  mocap_vec3_scale(a_e, 1.0 / na, u);
  mocap__filter_tilt_to_vertical(u, c);
  mocap_quat_mul(c, f->q_ei, f->q_ei);
  mocap_quat_normalize(f->q_ei);
  mocap_quat_log(c, delta);

  /* Bias: process noise, then the rest or the motion measurement. */
  const double var0 = o->bias_sigma_init * o->bias_sigma_init;
  for (int i = 0; i < 3; ++i) f->P[4 * i] += var0 * ts / o->bias_forgetting_s;
  mocap__filter_cap_covariance(f->P, var0);
  if (f->rest) {
    if (o->rest_bias) {
      double H[9], y[3];
      mocap_mat3_identity(H);
      mocap_vec3_sub(gyr, f->bias, y);
      bias_update(f, H, y, 3, o->bias_sigma_rest * o->bias_sigma_rest * o->rest_tau / ts);
    }
  } else if (o->motion_bias && f->lp_acc.n >= f->lp_acc.n_warm) {
    double R_ei[9], M[9], H[9], y[3];
    mocap_quat_to_rotmat(f->q_ei, R_ei);
    mocap_mat3_mul(R_ei, f->R_lp, M);
    for (int j = 0; j < 3; ++j) {
      H[j] = -M[j];
      H[3 + j] = -M[3 + j];
    }
    y[0] = delta[0] / ts;
    y[1] = delta[1] / ts;
    bias_update(f, H, y, 2, o->bias_sigma_motion * o->bias_sigma_motion * o->tau_acc / ts);
  }
  for (int i = 0; i < 3; ++i) {
    if (f->bias[i] > o->bias_clip) f->bias[i] = o->bias_clip;
    if (f->bias[i] < -o->bias_clip) f->bias[i] = -o->bias_clip;
  }
  return MOCAP_OK;
}

void mocap_filter_quat(const mocap_filter *f, double q[4]) {
  mocap_quat_mul(f->q_ei, f->q_is, q);
  mocap_quat_normalize(q);
}

void mocap_filter_bias(const mocap_filter *f, double bias[3], double cov[9]) {
  if (bias) memcpy(bias, f->bias, sizeof f->bias);
  if (cov) memcpy(cov, f->P, sizeof f->P);
}

int mocap_filter_rest(const mocap_filter *f) { return f->rest; }

int mocap__filter_check_sample(const double *gyr, const double *acc, size_t k, mocap_error *err) {
  for (int i = 0; i < 3; ++i)
    if (!isfinite(gyr[i]) || !isfinite(acc[i]))
      return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "filter: sample %zu: not a finite number", k);
  if (!(mocap_vec3_norm(acc) > 0))
    return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "filter: sample %zu: zero specific force", k);
  return MOCAP_OK;
}

int mocap__filter_pass(mocap_filter *f, size_t n, const double *gyr, const double *acc, int reverse, double *quat,
                       double *bias, double *cov, unsigned char *rest, mocap_error *err) {
  mocap_filter_reset(f);
  for (size_t i = 0; i < n; ++i) {
    size_t k = reverse ? n - 1 - i : i;
    double g[3];
    /* Backward in time the sensor turns the other way: the rates change sign
     * (and so does the bias the pass estimates). */
    for (int a = 0; a < 3; ++a) g[a] = reverse ? -gyr[3 * k + (size_t)a] : gyr[3 * k + (size_t)a];
    int st = mocap__filter_check_sample(g, acc + 3 * k, k, err);
    if (st) return st;
    mocap_filter_update(f, g, acc + 3 * k);
    if (quat) mocap_filter_quat(f, quat + 4 * k);
    if (bias || cov) mocap_filter_bias(f, bias ? bias + 3 * k : NULL, cov ? cov + 9 * k : NULL);
    if (bias && reverse)
      for (int a = 0; a < 3; ++a) bias[3 * k + (size_t)a] = -bias[3 * k + (size_t)a];
    if (rest) rest[k] = (unsigned char)f->rest;
  }
  return MOCAP_OK;
}

int mocap_filter_run(const mocap_filter_options *o, size_t n, const double *gyr, const double *acc, double *quat,
                     double *bias, unsigned char *rest, mocap_error *err) {
  if (!gyr || !acc || !quat || n == 0) return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "filter: no samples or NULL array");
  mocap_filter *f = NULL;
  int st = mocap_filter_create(o, &f, err);
  if (!st) st = mocap__filter_pass(f, n, gyr, acc, 0, quat, bias, NULL, rest, err);
  mocap_filter_destroy(&f);
  return st;
}
