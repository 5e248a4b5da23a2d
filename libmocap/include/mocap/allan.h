/* allan.h: Allan deviation of inertial sensors and the noise terms read off it.
 *
 * For a signal x_k sampled uniformly at rate f (tau0 = 1/f), the overlapping
 * Allan variance at cluster time tau = m tau0 is (IEEE Std 952, eq. C.24)
 *
 *   sigma^2(tau) = 1 / (2 tau^2 (n - 2m + 1)) sum_k (theta_{k+2m} - 2 theta_{k+m} + theta_k)^2
 *
 * with theta_k = tau0 sum_{i<k} x_i the integrated signal (n + 1 values). The
 * cluster sizes m are log-spaced (points_per_decade per decade of tau).
 *
 * The curve is then read as is done for gyroscopes and accelerometers (IEEE Std
 * 952 annex C; Woodman 2007; El-Sheimy et al. 2008), per axis:
 *   white noise (angle random walk N for a gyroscope, rad/s/sqrt(Hz); velocity
 *     random walk for an accelerometer, m/s^2/sqrt(Hz)): sigma = N / sqrt(tau),
 *     the -1/2 slope line, read at tau = 1 s;
 *   bias instability B: the minimum of the curve divided by 0.664
 *     (sqrt(2 ln 2 / pi)), in the signal's unit;
 *   rate random walk K (unit/s/sqrt(Hz)): sigma = K sqrt(tau / 3), the +1/2
 *     slope line, read at tau = 3 s.
 * N and K come from one fit of the model sigma^2 = N^2/tau + C + K^2 tau/3 to
 * the curve (from fit_min_samples on), with non-negative coefficients, each
 * point weighted by the number of independent clusters behind it (the
 * relative uncertainty of an Allan variance estimate is about 1/sqrt(n/m)),
 * residuals relative to the previous pass's model (reweighted least squares,
 * which avoids the low bias of dividing by the measured values). The constant C stands in for
 * the flat bias-instability part of the curve so that it does not bend the two
 * lines. Units: N is the noise density of the signal, the value the estimator's
 * mocap_noise gyro_density / acc_density expect.
 *
 * Memory: the caller owns its inputs; results are allocated by the library and
 * freed with mocap_allan_destroy (NULL is a no-op). */
#ifndef MOCAP_ALLAN_H
#define MOCAP_ALLAN_H

#include <stddef.h>
#include "mocap/export.h"
#include "mocap/status.h"
#include "mocap/recording.h"

MOCAP_BEGIN_DECLS

/* Defaults of mocap_allan_options. */
#define MOCAP_ALLAN_POINTS_PER_DECADE 10
/* The longest cluster time is n tau0 / MOCAP_ALLAN_MIN_CLUSTERS: beyond it the
 * estimate rests on fewer than this many independent clusters. */
#define MOCAP_ALLAN_MIN_CLUSTERS 4.0
/* A recording shorter than this many seconds gives no usable curve: the white
 * noise line is read at 1 s and must be inside the curve. */
#define MOCAP_ALLAN_MIN_DURATION_S 10.0
/* B = min sigma / MOCAP_ALLAN_BIAS_FACTOR (sqrt(2 ln 2 / pi)). */
#define MOCAP_ALLAN_BIAS_FACTOR 0.664
/* Where the white noise and rate random walk lines are read, s. */
#define MOCAP_ALLAN_TAU_WHITE 1.0
#define MOCAP_ALLAN_TAU_RRW 3.0

/* The fit ignores cluster times shorter than this many samples. The shortest
 * cluster times carry most of the information on white noise (thousands of
 * independent clusters), but on a real sensor they can also show its internal
 * low-pass filter or quantisation; raise it (`mocap allan --fit-min-samples`)
 * when the curve bends there. On the simulator, 2 samples give per-axis
 * errors about half those of 10 (docs/allan.md). */
#define MOCAP_ALLAN_FIT_MIN_SAMPLES 2.0

typedef struct mocap_allan_options {
  int points_per_decade;   /* cluster times per decade of tau, >= 1 */
  double min_clusters;     /* >= 2: bounds the longest tau (see above) */
  double min_duration_s;   /* > 0: shorter signals are rejected */
  double fit_min_samples;  /* >= 1: shortest cluster time the fit uses, in samples */
} mocap_allan_options;

MOCAP_API mocap_allan_options mocap_allan_options_default(void);
MOCAP_API int mocap_allan_options_validate(const mocap_allan_options *opt, mocap_error *err);

/* Number of cluster times for n samples (an upper bound for the tau / adev
 * buffers of mocap_allan_deviation). */
MOCAP_API size_t mocap_allan_max_taus(size_t n, const mocap_allan_options *opt);

/* Overlapping Allan deviation of x[0], x[stride], ..., x[(n-1) stride]
 * sampled at rate_hz. Fills tau[] (s) and adev[] (the unit of x) with
 * *n_tau <= mocap_allan_max_taus(n, opt) points, increasing in tau. Allocates
 * one temporary array of n + 1 doubles. Fails if the signal is shorter than
 * opt->min_duration_s or not finite. */
MOCAP_API int mocap_allan_deviation(const double *x, size_t n, size_t stride, double rate_hz,
                                    const mocap_allan_options *opt, double *tau, double *adev,
                                    size_t *n_tau, mocap_error *err);

/* The noise terms of one curve. A term the fit found absent is 0. */
typedef struct mocap_allan_fit {
  double white;            /* N: sigma on the -1/2 line at tau = 1 s, unit/sqrt(Hz) */
  double bias_instability; /* B = min sigma / 0.664, unit */
  double tau_bias;         /* s, where the minimum is */
  double rate_rw;          /* K: sigma on the +1/2 line at tau = 3 s, unit/s/sqrt(Hz) */
} mocap_allan_fit;

/* Fits a curve of n_tau points; n_samples is the length of the signal it was
 * computed from (for the weights) and rate_hz its sampling rate. */
MOCAP_API int mocap_allan_fit_curve(const double *tau, const double *adev, size_t n_tau,
                                    size_t n_samples, double rate_hz,
                                    const mocap_allan_options *opt, mocap_allan_fit *fit,
                                    mocap_error *err);

/* The Allan deviation of every gyroscope and accelerometer axis of a
 * recording, and their fits. */
typedef struct mocap_allan_result {
  size_t n_sensors, n_tau, n_samples;
  double rate_hz;
  char **sensor_names;     /* copied from the recording */
  double *tau;             /* [n_tau], s */
  double *gyr_adev;        /* [sensor][axis][n_tau], rad/s */
  double *acc_adev;        /* [sensor][axis][n_tau], m/s^2 */
  mocap_allan_fit *gyr_fit;  /* [sensor][axis] */
  mocap_allan_fit *acc_fit;  /* [sensor][axis] */
  /* Means over sensors and axes of the white noise terms: the densities for
   * mocap_noise. */
  double gyro_density, acc_density;
} mocap_allan_result;

/* Analyses every sensor of rec, or only the one named `sensor` (non-NULL).
 * Errors: a recording shorter than opt->min_duration_s, an unknown sensor,
 * non-finite samples. The recording is not modified. */
MOCAP_API int mocap_allan_recording(const mocap_recording *rec, const char *sensor,
                                    const mocap_allan_options *opt, mocap_allan_result **out,
                                    mocap_error *err);

MOCAP_API void mocap_allan_destroy(mocap_allan_result **res);

/* Element pointers (sensor s, axis a) into the result arrays. */
#define MOCAP_ALLAN_GYR(res, s, a) (&(res)->gyr_adev[((size_t)(s) * 3 + (size_t)(a)) * (res)->n_tau])
#define MOCAP_ALLAN_ACC(res, s, a) (&(res)->acc_adev[((size_t)(s) * 3 + (size_t)(a)) * (res)->n_tau])

MOCAP_END_DECLS

#endif
