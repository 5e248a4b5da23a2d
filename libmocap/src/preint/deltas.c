/* deltas.c: pre-integration from the device's own strapdown increments
 * (Xsens SDI output: per-sample orientation increment dq and velocity
 * increment dv, coning and sculling compensated on the device), the way Kok
 * et al. (2014) used them. Contract in mocap/preint.h
 * (mocap_preint_compute_deltas), method and error order in
 * docs/preintegration.md ("Pre-integration from device increments").
 *
 * Input rows (recording.h): row j holds the increment over the sample period
 * [t_{j-1}, t_j]:
 *   dq_j = q^{S_{j-1} S_j}                  unit quaternion [w,x,y,z]
 *   dv_j = int R^{S_{j-1} S_tau} f_tau dtau  m/s, specific force, gravity included
 * Interval i = [t_{ik}, t_{(i+1)k}] uses rows ik+1 .. (i+1)k; row 0 is unused.
 *
 * Bias: the device integrated the raw rate, so the bias at linearisation b_lin
 * is removed per sample to first order: for a rate held over the sample,
 * Exp((w - b) h) = Exp(w h) (x) Exp(-Jr(w h) b h) + O(b^2), hence
 *   dq_j(b) = dq_j (x) Exp(-Jr(phi_j) b h),  phi_j = Log(dq_j), h = 1/f_imu,
 * the same first-order model the bias Jacobians below use. Within the sample
 * the frame error grows as -b s, which turns the specific force by [f]x b s;
 * integrated over the sample, to first order in b and h:
 *   dv_j(b) = dv_j + h/2 dv_j x b.
 *
 * Composition (all in S_t, the frame at the start of the interval), with
 * Dq_0 = 1, Dv_0 = Dp_0 = 0 and R_j = R(Dq before row j):
 *   Dv += R_j dv_j                exact given exact increments
 *   Dp += Dv_old h + R_j dv_j h/2 trapezoid on the velocity: O(h^3) per sample,
 *                                 O(T h^2) per interval (second order)
 *   Dq  = Dq (x) dq_j(b_lin)      exact
 * Units: s, m/s, m. Gravity never enters here; the dynamics add it. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "core/util.h"
#include "mocap/preint.h"
#include "mocap/quat.h"
#include "mocap/vec3.h"
#include "preint/preint_internal.h"

/* First bad row of the increments (non-finite, or dq not unit). */
static int check_deltas(const double *dq, const double *dv, size_t n, mocap_error *err) {
  for (size_t j = 0; j < n; ++j) {
    const double *q = dq + 4 * j, *v = dv + 3 * j;
    for (int a = 0; a < 4; ++a)
      if (!isfinite(q[a]))
        return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "sample %zu: dq[%d] is %s", j, a,
                               isnan(q[a]) ? "NaN" : "infinite");
    for (int a = 0; a < 3; ++a)
      if (!isfinite(v[a]))
        return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "sample %zu: dv[%d] is %s", j, a,
                               isnan(v[a]) ? "NaN" : "infinite");
    double nq = sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
    if (!(fabs(nq - 1.0) <= MOCAP_PREINT_DQ_UNIT_TOL))
      return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0,
                             "sample %zu: dq has norm %.6g, not a unit quaternion (tolerance %g)", j, nq,
                             MOCAP_PREINT_DQ_UNIT_TOL);
  }
  return MOCAP_OK;
}

/* Rows i0+1 .. i0+k into one interval. */
static void deltas_interval(const mocap_preint_options *opt, const double *dqs, const double *dvs, size_t i0,
                            size_t k, int with_cov, mocap_preint_interval *iv, double *cov) {
  const double h = 1.0 / opt->imu_rate_hz, *b = opt->gyro_bias;
  const double sg2 = opt->gyro_noise_density * opt->gyro_noise_density;
  const double sa2 = opt->acc_noise_density * opt->acc_noise_density;
  double Dq[4], Dv[3] = {0, 0, 0}, Dp[3] = {0, 0, 0};
  double Jq[9] = {0}, Jv[9] = {0}, Jp[9] = {0}, P[81] = {0};
  mocap_quat_identity(Dq);
  memset(iv, 0, sizeof *iv);

  for (size_t j = i0 + 1; j <= i0 + k; ++j) {
    /* The sample's increment at b_lin, its rotation vector and the
     * equivalent constant rate and specific force over the sample. */
    double dq[4], qn[4], phi[3], phih[3], f[3], Rdv[3], Jr0[9], cb[3], eb[4], qh[4], Eh[9];
    memcpy(qn, dqs + 4 * j, sizeof qn);
    mocap_quat_normalize(qn);
    mocap_quat_log(qn, phi);
    mocap_so3_right_jacobian(phi, Jr0);
    mocap_mat3_mulv(Jr0, b, cb);
    mocap_vec3_scale(cb, -h, cb);
    mocap_quat_exp(cb, eb);
    mocap_quat_mul(qn, eb, dq);
    mocap_quat_normalize(dq);
    mocap_quat_log(dq, phi);
    mocap_vec3_scale(phi, 0.5, phih);
    double dvb[3], cr[3];
    mocap_vec3_cross(dvs + 3 * j, b, cr);
    mocap_vec3_axpy(dvs + 3 * j, 0.5 * h, cr, dvb);

    /* Bias Jacobians and covariance: the same first-order (Simpson-type)
     * step as the RK4 path (preint_internal.h, Forster et al. 2017
     * appendix), with the sample's rotation Exp(phi s/h) and
     * f = Exp(phi/2)^T dv_j / h held over it. f: dv_j is in S_{j-1}; the
     * rate held over the sample turns it, so the body-frame force with
     * int R(s) f ds = dv_j is, to second order, dv_j / h in the mid-sample
     * frame. */
    mocap_quat_exp(phih, qh);
    mocap_quat_to_rotmat(qh, Eh);
    mocap_mat3_tmulv(Eh, dvb, f);
    mocap_vec3_scale(f, 1.0 / h, f);
    mocap__preint_step(Dq, dq, phi, f, f, f, h, sg2, sa2, with_cov, Jq, Jv, Jp, P);

    /* The increments themselves (file comment). */
    mocap_quat_rotate(Dq, dvb, Rdv);
    for (int a = 0; a < 3; ++a) {
      Dp[a] += h * Dv[a] + 0.5 * h * Rdv[a];
      Dv[a] += Rdv[a];
    }
    mocap_quat_mul(Dq, dq, Dq);
    mocap_quat_normalize(Dq);
  }

  mocap__preint_interval_finish(iv, cov, k, h, Dq, Dv, Dp, Jq, Jv, Jp, with_cov ? P : NULL);
}

int mocap_preint_compute_deltas(const mocap_preint_options *opt, const double *dq, const double *dv,
                                size_t n_samples, mocap_preint **out, mocap_error *err) {
  if (out) *out = NULL;
  if (!opt || !dq || !dv || !out)
    return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0,
                           "mocap_preint_compute_deltas: options, dq, dv and out must not be NULL");
  size_t k;
  int st = mocap__preint_setup(opt, n_samples, &k, err);
  if (st != MOCAP_OK) return st;
  if ((st = check_deltas(dq, dv, n_samples, err)) != MOCAP_OK) return st;
  mocap_preint *p;
  if ((st = mocap__preint_new(opt, k, n_samples, &p, err)) != MOCAP_OK) return st;
  int with_cov = mocap__preint_with_cov(opt);
  for (size_t i = 0; i < p->n_intervals; ++i)
    deltas_interval(opt, dq, dv, i * k, k, with_cov, &p->iv[i], p->cov + 81 * i);
  *out = p;
  return MOCAP_OK;
}
