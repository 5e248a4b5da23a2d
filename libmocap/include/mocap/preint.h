/* preint.h: strapdown pre-integration of IMU data (Kok et al. 2014, section 4;
 * on-manifold form of Forster et al. 2017).
 *
 * For each optimisation interval [t, t+T], T = k / f_imu with k a whole
 * number, and all quantities in the sensor frame S_t at the start of the
 * interval:
 *   dq = q^{S_t S_{t+T}}                 orientation change (gyroscope - bias)
 *   dv = int_t^{t+T} R^{S_t S_tau} f_tau dtau            velocity change
 *   dp = int_t^{t+T} int_t^{sigma} R^{S_t S_tau} f_tau dtau dsigma   position change
 * where f is the specific force measured by the accelerometer. Gravity is not
 * in dv and dp; the dynamics add it (docs/preintegration.md):
 *   p_{t+T} = p_t + T v_t + R^{LS}_t dp + T^2/2 g^L
 *   v_{t+T} = v_t + R^{LS}_t dv + T g^L
 *   q_{t+T} = q_t (x) dq
 *
 * Samples are instantaneous rates at the sample times; between samples the
 * signals are interpolated by a cubic through the neighbouring four samples
 * and the ODE is integrated with classical Runge-Kutta (4th order), which
 * handles coning and sculling to 4th order in the IMU sampling interval.
 *
 * Bias Jacobians: to first order in the gyroscope bias change db = b - b_lin,
 *   dq(b) ~= dq(b_lin) (x) Exp(J_q db)
 *   dv(b) ~= dv(b_lin) + J_v db
 *   dp(b) ~= dp(b_lin) + J_p db
 * J_* are row-major 3x3. */
#ifndef MOCAP_PREINT_H
#define MOCAP_PREINT_H

#include <stddef.h>
#include "mocap/export.h"
#include "mocap/status.h"

MOCAP_BEGIN_DECLS

/* |g^L| used by the dynamics, m/s^2 (the contract: g^L = [0, 0, -9.81]). */
#define MOCAP_PREINT_GRAVITY 9.81

/* How far from a whole number f_imu / f_opt may be. */
#define MOCAP_PREINT_RATIO_TOL 1e-9

typedef struct mocap_preint_options {
  double imu_rate_hz;       /* f_imu, > 0 */
  double opt_rate_hz;       /* 1/T; f_imu / opt_rate_hz must be a whole number */
  double gyro_bias[3];      /* b_lin, rad/s, subtracted from the gyroscope (default 0) */
  double gyro_noise_density;/* rad/s/sqrt(Hz), for the covariance; 0 = do not compute */
  double acc_noise_density; /* m/s^2/sqrt(Hz) */
} mocap_preint_options;

MOCAP_API mocap_preint_options mocap_preint_options_default(void);
/* MOCAP_OK or MOCAP_E_INVALID with the reason in err. */
MOCAP_API int mocap_preint_options_validate(const mocap_preint_options *opt, mocap_error *err);

typedef struct mocap_preint_interval {
  double dt;          /* T, s */
  double dq[4];       /* q^{S_t S_{t+T}}, [w,x,y,z] */
  double dv[3];       /* m/s */
  double dp[3];       /* m */
  double J_q[9];      /* d(rotation vector of dq) / d(bias) */
  double J_v[9];      /* d dv / d bias */
  double J_p[9];      /* d dp / d bias */
} mocap_preint_interval;

/* The covariances are kept apart from the intervals (the dynamics terms
 * need only the intervals once their square-root information is built:
 * mocap_preint_drop_covariances frees them; 648 bytes per interval). */
typedef struct mocap_preint {
  size_t k;                  /* IMU samples per interval */
  size_t n_intervals;        /* (n_samples - 1) / k; steps are n_intervals + 1 */
  double bias_lin[3];        /* the bias the increments were computed at */
  mocap_preint_interval *iv; /* n_intervals */
  /* [n_intervals][81]: interval i's covariance of [dtheta, dv, dp] (9x9,
   * row-major) from the noise densities, at cov + 81 i; zeros when they are
   * 0; NULL after mocap_preint_drop_covariances. */
  double *cov;
} mocap_preint;

/* Pre-integrates one sensor: gyr and acc are [n_samples][3] (rad/s, m/s^2).
 * Interval i covers samples [i k, (i+1) k]; trailing samples that do not fill an
 * interval are dropped. Errors: T not dividing 1/f_imu, fewer than k+1 samples,
 * non-finite data. */
MOCAP_API int mocap_preint_compute(const mocap_preint_options *opt, const double *gyr,
                                   const double *acc, size_t n_samples, mocap_preint **out,
                                   mocap_error *err);

/* How far from 1 the norm of a device orientation increment may be. */
#define MOCAP_PREINT_DQ_UNIT_TOL 1e-3

/* Pre-integrates one sensor from the device's own strapdown increments
 * (Xsens SDI "dq"/"dv", recording.h DELTAQ/DELTAV): dq is [n_samples][4]
 * (q^{S_{j-1} S_j}, [w,x,y,z]), dv is [n_samples][3] (m/s, specific-force
 * velocity increment in S_{j-1}), row j covering [t_{j-1}, t_j]; interval i
 * uses rows i k + 1 .. (i+1) k (row 0 is not used). Same intervals, bias
 * model (dq_j (x) Exp(-Jr(Log dq_j) b_lin h) per sample), Jacobians and covariance layout
 * as mocap_preint_compute; dq and dv are exact given exact increments, dp is
 * second order in h = 1/f_imu (docs/preintegration.md). Errors: as
 * mocap_preint_compute, plus a non-finite value or a dq whose norm is off 1
 * by more than MOCAP_PREINT_DQ_UNIT_TOL (naming the sample). */
MOCAP_API int mocap_preint_compute_deltas(const mocap_preint_options *opt, const double *dq,
                                          const double *dv, size_t n_samples, mocap_preint **out,
                                          mocap_error *err);

/* k from the two rates, or 0 with err set when T = k/f_imu has no whole k. */
MOCAP_API size_t mocap_preint_ratio(double imu_rate_hz, double opt_rate_hz, mocap_error *err);

/* First-order bias correction of one interval: dq, dv, dp at bias
 * b_lin + db. */
MOCAP_API void mocap_preint_correct(const mocap_preint_interval *iv, const double db[3],
                                    double dq[4], double dv[3], double dp[3]);

MOCAP_API void mocap_preint_destroy(mocap_preint **p);
/* Frees the covariances (p->cov = NULL); the intervals stay. */
MOCAP_API void mocap_preint_drop_covariances(mocap_preint *p);

/* Dead reckoning: chains the increments from an initial state (p0, v0, q0 in
 * L, q0 = q^{LS}) with the dynamics above, g^L = [0, 0, -MOCAP_PREINT_GRAVITY].
 * Fills pos [n_intervals+1][3], vel [n_intervals+1][3] and quat
 * [n_intervals+1][4] (any may be NULL). This is the sensor-alone baseline that
 * drifts; the estimator removes the drift. */
MOCAP_API void mocap_preint_chain(const mocap_preint *p, const double p0[3], const double v0[3],
                                  const double q0[4], double *pos, double *vel, double *quat);

MOCAP_END_DECLS

#endif
