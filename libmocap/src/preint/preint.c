/* preint.c: strapdown pre-integration of one IMU's gyroscope and accelerometer
 * samples into per-interval increments dq, dv, dp with bias Jacobians and
 * covariance (contract in mocap/preint.h, method in docs/preintegration.md).
 *
 * Frames: everything is in S_t, the sensor frame at the start of the interval.
 * Quaternions are Hamilton [w,x,y,z]; dq = q^{S_t S_tau}. Units: rad/s, m/s^2,
 * s, m/s, m. Gravity never enters here; the dynamics add it. */
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "core/util.h"
#include "mocap/preint.h"
#include "mocap/quat.h"
#include "mocap/vec3.h"
#include "preint/preint_internal.h"

/* Defaults of mocap_preint_options: a common IMU rate and the paper's 10 Hz
 * optimisation rate; no bias, no covariance. */
#define MOCAP__PREINT_DEFAULT_IMU_RATE_HZ 100.0
#define MOCAP__PREINT_DEFAULT_OPT_RATE_HZ 10.0
/* Largest k accepted, far beyond any real IMU/optimisation ratio; it keeps the
 * conversion of the ratio to size_t safe. */
#define MOCAP__PREINT_MAX_RATIO 1e12

mocap_preint_options mocap_preint_options_default(void) {
  mocap_preint_options o;
  memset(&o, 0, sizeof o);
  o.imu_rate_hz = MOCAP__PREINT_DEFAULT_IMU_RATE_HZ;
  o.opt_rate_hz = MOCAP__PREINT_DEFAULT_OPT_RATE_HZ;
  return o;
}

int mocap_preint_options_validate(const mocap_preint_options *opt, mocap_error *err) {
  if (!opt) return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "preint options: NULL");
  if (!(isfinite(opt->imu_rate_hz) && opt->imu_rate_hz > 0.0))
    return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0,
                           "preint options: imu_rate_hz must be finite and > 0 (got %g)",
                           opt->imu_rate_hz);
  if (!(isfinite(opt->opt_rate_hz) && opt->opt_rate_hz > 0.0))
    return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0,
                           "preint options: opt_rate_hz must be finite and > 0 (got %g)",
                           opt->opt_rate_hz);
  for (int i = 0; i < 3; ++i)
    if (!isfinite(opt->gyro_bias[i]))
      return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0,
                             "preint options: gyro_bias[%d] must be finite (got %g)", i,
                             opt->gyro_bias[i]);
  if (!(isfinite(opt->gyro_noise_density) && opt->gyro_noise_density >= 0.0))
    return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0,
                           "preint options: gyro_noise_density must be finite and >= 0 (got %g)",
                           opt->gyro_noise_density);
  if (!(isfinite(opt->acc_noise_density) && opt->acc_noise_density >= 0.0))
    return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0,
                           "preint options: acc_noise_density must be finite and >= 0 (got %g)",
                           opt->acc_noise_density);
  return MOCAP_OK;
}

size_t mocap_preint_ratio(double imu_rate_hz, double opt_rate_hz, mocap_error *err) {
  if (!(isfinite(imu_rate_hz) && imu_rate_hz > 0.0) ||
      !(isfinite(opt_rate_hz) && opt_rate_hz > 0.0)) {
    mocap_error_set(err, MOCAP_E_INVALID, NULL, 0,
                    "IMU rate %g Hz and optimisation rate %g Hz must both be finite and > 0",
                    imu_rate_hz, opt_rate_hz);
    return 0;
  }
  double r = imu_rate_hz / opt_rate_hz, k = floor(r + 0.5);
  if (k < 1.0 || k > MOCAP__PREINT_MAX_RATIO || fabs(r - k) > MOCAP_PREINT_RATIO_TOL * r) {
    mocap_error_set(err, MOCAP_E_INVALID, NULL, 0,
                    "optimisation rate %g Hz does not divide the IMU rate %g Hz: "
                    "T = k/f_imu needs a whole k (got %g)",
                    opt_rate_hz, imu_rate_hz, r);
    return 0;
  }
  return (size_t)k;
}

static const char *axis_name(int a) { return a == 0 ? "x" : a == 1 ? "y" : "z"; }

/* First non-finite value of the data, reported with its sample and axis. */
static int check_finite(const double *gyr, const double *acc, size_t n, mocap_error *err) {
  for (size_t i = 0; i < n; ++i)
    for (int a = 0; a < 3; ++a) {
      double g = gyr[3 * i + a], f = acc[3 * i + a];
      if (!isfinite(g))
        return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "sample %zu: gyroscope %s is %s",
                               i, axis_name(a), isnan(g) ? "NaN" : "infinite");
      if (!isfinite(f))
        return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0,
                               "sample %zu: accelerometer %s is %s", i, axis_name(a),
                               isnan(f) ? "NaN" : "infinite");
    }
  return MOCAP_OK;
}

/* Value at t_j + h/2 of the polynomial through the (up to) 4 samples nearest
 * to that point: the centred cubic (-1, 9, 9, -1)/16 inside the recording,
 * shifted stencils at its ends (lower degree only if n < 4). x is [n][3]. */
static void midpoint_value(const double *x, size_t n, size_t j, double out[3]) {
  size_t m = n < 4 ? n : 4, s;
  if (j < 1)
    s = 0;
  else if (j + 2 >= n)
    s = n - m;
  else
    s = j - 1;
  double w[4], xe = (double)j + 0.5;
  for (size_t a = 0; a < m; ++a) {
    double num = 1.0, den = 1.0, xa = (double)(s + a);
    for (size_t b = 0; b < m; ++b) {
      if (b == a) continue;
      double xb = (double)(s + b);
      num *= xe - xb;
      den *= xa - xb;
    }
    w[a] = num / den;
  }
  for (int c = 0; c < 3; ++c) {
    double v = 0.0;
    for (size_t a = 0; a < m; ++a) v += w[a] * x[3 * (s + a) + c];
    out[c] = v;
  }
}

/* The strapdown state in S_t and its time derivative:
 *   dq' = 0.5 dq (x) [0, wb],  dv' = R(dq) f,  dp' = dv
 * with wb the bias-corrected rate. */
typedef struct {
  double q[4], v[3], p[3];
} strap_state;

static void strap_deriv(const strap_state *y, const double wb[3], const double f[3],
                        strap_state *d) {
  double om[4] = {0.0, wb[0], wb[1], wb[2]}, qn[4];
  mocap_quat_mul(y->q, om, d->q);
  for (int i = 0; i < 4; ++i) d->q[i] *= 0.5;
  /* RK4 stages leave the unit sphere by O(h^2); rotating by the normalised
   * quaternion keeps R a rotation, the exact solution is unaffected. */
  memcpy(qn, y->q, sizeof qn);
  mocap_quat_normalize(qn);
  mocap_quat_rotate(qn, f, d->v);
  memcpy(d->p, y->v, sizeof d->p);
}

static void strap_axpy(const strap_state *y, double s, const strap_state *d, strap_state *out) {
  for (int i = 0; i < 4; ++i) out->q[i] = y->q[i] + s * d->q[i];
  for (int i = 0; i < 3; ++i) {
    out->v[i] = y->v[i] + s * d->v[i];
    out->p[i] = y->p[i] + s * d->p[i];
  }
}

/* One classical RK4 step of length h; inputs at the start (0), midpoint (m)
 * and end (1) of the step. */
static void strap_rk4(strap_state *y, double h, const double w0[3], const double f0[3],
                      const double wm[3], const double fm[3], const double w1[3],
                      const double f1[3]) {
  strap_state k1, k2, k3, k4, t;
  strap_deriv(y, w0, f0, &k1);
  strap_axpy(y, 0.5 * h, &k1, &t);
  strap_deriv(&t, wm, fm, &k2);
  strap_axpy(y, 0.5 * h, &k2, &t);
  strap_deriv(&t, wm, fm, &k3);
  strap_axpy(y, h, &k3, &t);
  strap_deriv(&t, w1, f1, &k4);
  for (int i = 0; i < 4; ++i)
    y->q[i] += h / 6.0 * (k1.q[i] + 2.0 * k2.q[i] + 2.0 * k3.q[i] + k4.q[i]);
  for (int i = 0; i < 3; ++i) {
    y->v[i] += h / 6.0 * (k1.v[i] + 2.0 * k2.v[i] + 2.0 * k3.v[i] + k4.v[i]);
    y->p[i] += h / 6.0 * (k1.p[i] + 2.0 * k2.p[i] + 2.0 * k3.p[i] + k4.p[i]);
  }
  mocap_quat_normalize(y->q);
}

/* P <- A P A^T + Q for the 9x9 error-state covariance [dtheta, dv, dp]. */
static void cov_propagate(double P[81], const double A[81], const double Q[81]) {
  double AP[81];
  for (int i = 0; i < 9; ++i)
    for (int j = 0; j < 9; ++j) {
      double s = 0.0;
      for (int l = 0; l < 9; ++l) s += A[9 * i + l] * P[9 * l + j];
      AP[9 * i + j] = s;
    }
  for (int i = 0; i < 9; ++i)
    for (int j = 0; j < 9; ++j) {
      double s = Q[9 * i + j];
      for (int l = 0; l < 9; ++l) s += AP[9 * i + l] * A[9 * j + l];
      P[9 * i + j] = s;
    }
}

/* Writes the 3x3 block M at block position (bi, bj) of a 9x9 matrix. */
static void put_block(double A[81], int bi, int bj, const double M[9]) {
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) A[9 * (3 * bi + r) + 3 * bj + c] = M[3 * r + c];
}

void mocap__preint_step(const double q[4], const double qe[4], const double phi[3], const double f0[3],
                        const double fm[3], const double f1[3], double h, double sg2, double sa2, int with_cov,
                        double Jq[9], double Jv[9], double Jp[9], double P[81]) {
  /* Linearised error and bias propagation over the step (Forster et al.
   * 2017, appendix). J_q follows J_q' = -[w]x J_q - I, solved exactly for
   * the midpoint rate held over the step:
   *   J_q(s) = Exp(w s)^T J_q - Jr(w s) s,  s in {h/2, h}.
   * J_v' = -dR [a]x J_q and J_p' = J_v are then integrated with the
   * quadratic (Simpson-type) rule through s = 0, h/2, h:
   *   J_v += h/6 (G0 + 4 Gm + G1),  J_p += h J_v,old + h^2/6 (G0 + 2 Gm),
   *   G = -dR(s) [a(s)]x J_q(s).
   * Forster's step-start form (G0 alone, J_p += h J_v - h^2/2 ...) is the
   * rectangle rule: first order in h, several per cent off at 120 Hz; this
   * one is second order (errors in docs/preintegration.md). */
  double phih[3], qh[4], q1[4], qm[4], A[81], Q[81];
  double E[9], Eh[9], EtT[9], EhT[9], Jr[9], Jrh[9], R0[9], Rm[9], R1[9], ax[9];
  double M0[9], Mm[9], M1[9], Jqm[9], Jq1[9], G0[9], Gm[9], G1[9];
  mocap_vec3_scale(phi, 0.5, phih);
  mocap_quat_to_rotmat(qe, E);
  mocap_quat_exp(phih, qh);
  mocap_quat_to_rotmat(qh, Eh);
  mocap_quat_to_rotmat(q, R0);
  mocap_quat_mul(q, qh, qm);
  mocap_quat_to_rotmat(qm, Rm);
  mocap_quat_mul(q, qe, q1);
  mocap_quat_to_rotmat(q1, R1);
  mocap_mat3_transpose(E, EtT);
  mocap_mat3_transpose(Eh, EhT);
  mocap_so3_right_jacobian(phi, Jr);
  mocap_so3_right_jacobian(phih, Jrh);
  /* M = dR [a]x at s = 0, h/2, h */
  mocap_mat3_skew(f0, ax);
  mocap_mat3_mul(R0, ax, M0);
  mocap_mat3_skew(fm, ax);
  mocap_mat3_mul(Rm, ax, Mm);
  mocap_mat3_skew(f1, ax);
  mocap_mat3_mul(R1, ax, M1);

  mocap_mat3_mul(EhT, Jq, Jqm);
  mocap_mat3_mul(EtT, Jq, Jq1);
  for (int i = 0; i < 9; ++i) {
    Jqm[i] -= 0.5 * h * Jrh[i];
    Jq1[i] -= h * Jr[i];
  }
  mocap_mat3_mul(M0, Jq, G0);
  mocap_mat3_mul(Mm, Jqm, Gm);
  mocap_mat3_mul(M1, Jq1, G1);
  /* J_p uses the old J_v, so it is updated first. */
  for (int i = 0; i < 9; ++i) {
    Jp[i] += h * Jv[i] - h * h / 6.0 * (G0[i] + 2.0 * Gm[i]);
    Jv[i] -= h / 6.0 * (G0[i] + 4.0 * Gm[i] + G1[i]);
  }
  memcpy(Jq, Jq1, 9 * sizeof *Jq);

  if (with_cov) {
    /* The same linear map on the error state [dtheta, dv, dp]
     * (dtheta(s) = Exp(w s)^T dtheta):
     *   A = [E^T 0 0; Avt I 0; Apt hI I],
     *   Avt = -h/6 (M0 + 4 Mm Eh^T + M1 E^T),  Apt = -h^2/6 (M0 + 2 Mm Eh^T),
     * and noise Q = B_g B_g^T sigma_g^2/h + B_a B_a^T sigma_a^2/h from the
     * discrete densities; B_a = [0; dR h; dR h^2/2], whose product does
     * not depend on dR for isotropic noise. */
    double MEh[9], ME[9], B[9], I3[9];
    memset(A, 0, sizeof A);
    memset(Q, 0, sizeof Q);
    mocap_mat3_identity(I3);
    mocap_mat3_mul(Mm, EhT, MEh);
    mocap_mat3_mul(M1, EtT, ME);
    put_block(A, 0, 0, EtT);
    for (int i = 0; i < 9; ++i) B[i] = -h / 6.0 * (M0[i] + 4.0 * MEh[i] + ME[i]);
    put_block(A, 1, 0, B);
    for (int i = 0; i < 9; ++i) B[i] = -h * h / 6.0 * (M0[i] + 2.0 * MEh[i]);
    put_block(A, 2, 0, B);
    put_block(A, 1, 1, I3);
    for (int i = 0; i < 9; ++i) B[i] = h * I3[i];
    put_block(A, 2, 1, B);
    put_block(A, 2, 2, I3);
    /* Gyroscope noise eta (held over the step, variance sigma_g^2/h)
     * grows dtheta(s) ~ s eta within the step and so already moves dv and
     * dp in it: B_g = [Jr h; -Mm h^2/2; -Mm h^3/6]. Leaving those two
     * blocks out (noise entering only at the step end) underestimates the
     * dv and dp variances by 15-30% at k = 10. */
    double Bg[27];
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c) {
        Bg[3 * r + c] = h * Jr[3 * r + c];
        Bg[3 * (3 + r) + c] = -0.5 * h * h * Mm[3 * r + c];
        Bg[3 * (6 + r) + c] = -h * h * h / 6.0 * Mm[3 * r + c];
      }
    for (int r = 0; r < 9; ++r)
      for (int c = 0; c < 9; ++c) {
        double acc_g = 0.0;
        for (int l = 0; l < 3; ++l) acc_g += Bg[3 * r + l] * Bg[3 * c + l];
        Q[9 * r + c] = sg2 / h * acc_g;
      }
    for (int i = 0; i < 3; ++i) {
      Q[9 * (3 + i) + 3 + i] += sa2 * h;
      Q[9 * (3 + i) + 6 + i] += 0.5 * sa2 * h * h;
      Q[9 * (6 + i) + 3 + i] += 0.5 * sa2 * h * h;
      Q[9 * (6 + i) + 6 + i] += 0.25 * sa2 * h * h * h;
    }
    cov_propagate(P, A, Q);
  }
}

int mocap__preint_setup(const mocap_preint_options *opt, size_t n_samples, size_t *k, mocap_error *err) {
  *k = 0;
  int st = mocap_preint_options_validate(opt, err);
  if (st != MOCAP_OK) return st;
  size_t r = mocap_preint_ratio(opt->imu_rate_hz, opt->opt_rate_hz, err);
  if (r == 0) return MOCAP_E_INVALID;
  if (n_samples < r + 1)
    return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0,
                           "recording too short: %zu samples, one interval needs %zu", n_samples, r + 1);
  *k = r;
  return MOCAP_OK;
}

int mocap__preint_new(const mocap_preint_options *opt, size_t k, size_t n_samples, mocap_preint **out,
                      mocap_error *err) {
  size_t n_iv = (n_samples - 1) / k;
  mocap_preint *p = mocap__calloc(1, sizeof *p);
  if (!p) return mocap_error_set(err, MOCAP_E_NOMEM, NULL, 0, "pre-integration: out of memory");
  p->iv = mocap__calloc(n_iv, sizeof *p->iv);
  p->cov = mocap__calloc(81 * n_iv, sizeof *p->cov);
  if (!p->iv || !p->cov) {
    mocap__free(p->iv);
    mocap__free(p->cov);
    mocap__free(p);
    return mocap_error_set(err, MOCAP_E_NOMEM, NULL, 0, "pre-integration: out of memory for %zu intervals", n_iv);
  }
  p->k = k;
  p->n_intervals = n_iv;
  memcpy(p->bias_lin, opt->gyro_bias, sizeof p->bias_lin);
  *out = p;
  return MOCAP_OK;
}

int mocap__preint_with_cov(const mocap_preint_options *opt) {
  return opt->gyro_noise_density > 0.0 && opt->acc_noise_density > 0.0;
}

void mocap__preint_interval_finish(mocap_preint_interval *iv, double *cov, size_t k, double h, const double q[4],
                                   const double v[3], const double p[3], const double Jq[9], const double Jv[9],
                                   const double Jp[9], const double P[81]) {
  iv->dt = (double)k * h;
  memcpy(iv->dq, q, sizeof iv->dq);
  if (iv->dq[0] < 0.0)
    for (int i = 0; i < 4; ++i) iv->dq[i] = -iv->dq[i];
  memcpy(iv->dv, v, sizeof iv->dv);
  memcpy(iv->dp, p, sizeof iv->dp);
  memcpy(iv->J_q, Jq, sizeof iv->J_q);
  memcpy(iv->J_v, Jv, sizeof iv->J_v);
  memcpy(iv->J_p, Jp, sizeof iv->J_p);
  if (P)
    for (int i = 0; i < 9; ++i)
      for (int j = 0; j < 9; ++j) cov[9 * i + j] = 0.5 * (P[9 * i + j] + P[9 * j + i]);
}

/* Integrates samples [i0, i0+k] (global indices into gyr/acc of n samples)
 * into one interval. */
static void integrate_interval(const mocap_preint_options *opt, const double *gyr,
                               const double *acc, size_t n, size_t i0, size_t k, int with_cov,
                               mocap_preint_interval *iv, double *cov) {
  const double h = 1.0 / opt->imu_rate_hz, *b = opt->gyro_bias;
  const double sg2 = opt->gyro_noise_density * opt->gyro_noise_density;
  const double sa2 = opt->acc_noise_density * opt->acc_noise_density;
  strap_state y;
  double Jq[9] = {0}, Jv[9] = {0}, Jp[9] = {0}, P[81] = {0};

  memset(iv, 0, sizeof *iv);
  mocap_quat_identity(y.q);
  memset(y.v, 0, sizeof y.v);
  memset(y.p, 0, sizeof y.p);

  for (size_t j = i0; j < i0 + k; ++j) {
    double w0[3], w1[3], wm[3], fm[3];
    const double *f0 = acc + 3 * j, *f1 = acc + 3 * (j + 1);
    midpoint_value(gyr, n, j, wm);
    midpoint_value(acc, n, j, fm);
    for (int c = 0; c < 3; ++c) {
      w0[c] = gyr[3 * j + c] - b[c];
      w1[c] = gyr[3 * (j + 1) + c] - b[c];
      wm[c] -= b[c];
    }

    /* Bias Jacobians and covariance over the step (preint_internal.h), for
     * the midpoint rate held over it: phi = w_m h. */
    double phi[3], qe[4];
    mocap_vec3_scale(wm, h, phi);
    mocap_quat_exp(phi, qe);
    mocap__preint_step(y.q, qe, phi, f0, fm, f1, h, sg2, sa2, with_cov, Jq, Jv, Jp, P);

    strap_rk4(&y, h, w0, f0, wm, fm, w1, f1);
  }

  mocap__preint_interval_finish(iv, cov, k, h, y.q, y.v, y.p, Jq, Jv, Jp, with_cov ? P : NULL);
}

int mocap_preint_compute(const mocap_preint_options *opt, const double *gyr,
                         const double *acc, size_t n_samples, mocap_preint **out,
                         mocap_error *err) {
  if (out) *out = NULL;
  if (!opt || !gyr || !acc || !out)
    return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0,
                           "mocap_preint_compute: options, gyr, acc and out must not be NULL");
  size_t k;
  int st = mocap__preint_setup(opt, n_samples, &k, err);
  if (st != MOCAP_OK) return st;
  if ((st = check_finite(gyr, acc, n_samples, err)) != MOCAP_OK) return st;
  mocap_preint *p;
  if ((st = mocap__preint_new(opt, k, n_samples, &p, err)) != MOCAP_OK) return st;
  int with_cov = mocap__preint_with_cov(opt);
  for (size_t i = 0; i < p->n_intervals; ++i)
    integrate_interval(opt, gyr, acc, n_samples, i * k, k, with_cov, &p->iv[i], p->cov + 81 * i);
  *out = p;
  return MOCAP_OK;
}

void mocap_preint_correct(const mocap_preint_interval *iv, const double db[3], double dq[4],
                          double dv[3], double dp[3]) {
  double phi[3], e[4], t[3];
  mocap_mat3_mulv(iv->J_q, db, phi);
  mocap_quat_exp(phi, e);
  mocap_quat_mul(iv->dq, e, dq);
  mocap_quat_normalize(dq);
  mocap_mat3_mulv(iv->J_v, db, t);
  mocap_vec3_add(iv->dv, t, dv);
  mocap_mat3_mulv(iv->J_p, db, t);
  mocap_vec3_add(iv->dp, t, dp);
}

void mocap_preint_drop_covariances(mocap_preint *p) {
  if (!p) return;
  mocap__free(p->cov);
  p->cov = NULL;
}

void mocap_preint_destroy(mocap_preint **p) {
  if (!p || !*p) return;
  mocap__free((*p)->cov);
  mocap__free((*p)->iv);
  mocap__free(*p);
  *p = NULL;
}
