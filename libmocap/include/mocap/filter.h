/* filter.h: a gyroscope + accelerometer orientation filter without a
 * magnetometer, online (causal, one sample at a time) and offline
 * (smoothing over the whole recording). docs/filter.md has the method, its
 * equations and the measurements.
 *
 * Frames: S the sensor frame; E the filter's own local frame, z up (against
 * gravity), its heading fixed at the start: E's x axis is the horizontal
 * part of the sensor's x axis at the first sample (the TRIAD convention of
 * the estimator's first orientation). The output is q^{ES} (Hamilton
 * [w,x,y,z], sensor-frame vectors to E), i.e. q^{LS} up to a constant
 * heading. Without a magnetometer the heading drifts with the gyroscope's
 * vertical bias; the inclination (E's z seen in S) is held by gravity.
 *
 * Method (our own code, in the spirit of VQF, Laidig & Seel 2023): the
 * gyroscope, less the bias estimate, is integrated into an almost-inertial
 * frame I (q^{IS}); the accelerometer is rotated into I, where a linear
 * acceleration averages out while gravity stays put, and low-pass filtered
 * there (2nd-order Butterworth, time constant tau_acc); a slowly varying
 * inclination correction q^{EI} turns that filtered direction to E's z. The
 * correction's rate measures the horizontal gyroscope bias (a Kalman filter
 * on the bias), and detected rest measures the whole bias directly.
 * The offline variant runs that filter forward and backward in time, fuses
 * the two bias estimates, integrates the gyroscope once more with the fused
 * bias, and replaces the causal low-pass by a zero-phase one.
 *
 * Inputs: gyroscope rad/s, accelerometer m/s^2 (specific force), both in S,
 * instantaneous samples at a constant rate. Arrays are caller-owned,
 * [sample][3] (the layout of one sensor of mocap_recording). */
#ifndef MOCAP_FILTER_H
#define MOCAP_FILTER_H

#include <stddef.h>

#include "mocap/export.h"
#include "mocap/status.h"

MOCAP_BEGIN_DECLS

#define MOCAP_FILTER_DEG (3.14159265358979323846 / 180.0)
/* Defaults (docs/filter.md: where they come from). */
#define MOCAP_FILTER_DEFAULT_TAU_ACC 3.0                        /* s, accelerometer low-pass, online */
#define MOCAP_FILTER_DEFAULT_OFFLINE_TAU_ACC 3.0                /* s, zero-phase low-pass, offline */
#define MOCAP_FILTER_DEFAULT_BIAS_SIGMA_INIT (0.5 * MOCAP_FILTER_DEG)   /* rad/s, bias prior */
#define MOCAP_FILTER_DEFAULT_BIAS_FORGETTING_S 100.0            /* s, the prior's variance regrows in this time */
#define MOCAP_FILTER_DEFAULT_BIAS_CLIP (2.0 * MOCAP_FILTER_DEG)  /* rad/s, largest bias estimate per axis */
#define MOCAP_FILTER_DEFAULT_BIAS_SIGMA_MOTION (0.3 * MOCAP_FILTER_DEG) /* rad/s, per tau_acc of motion */
#define MOCAP_FILTER_DEFAULT_BIAS_SIGMA_REST (0.03 * MOCAP_FILTER_DEG)  /* rad/s, per rest_tau of rest */
#define MOCAP_FILTER_DEFAULT_REST_MIN_S 1.5                     /* s of stillness before rest is declared */
#define MOCAP_FILTER_DEFAULT_REST_TAU 0.5                       /* s, low-pass of the rest detector */
#define MOCAP_FILTER_DEFAULT_REST_GYR (2.0 * MOCAP_FILTER_DEG)   /* rad/s, gyroscope deviation at rest */
#define MOCAP_FILTER_DEFAULT_REST_ACC 0.5                       /* m/s^2, accelerometer deviation at rest */

typedef struct mocap_filter_options {
  double rate_hz;            /* sample rate, Hz (> 0; no default) */
  double tau_acc;            /* s, > 0: trust in the accelerometer (smaller: more) */
  double offline_tau_acc;    /* s, > 0: the same for the offline variant's zero-phase low-pass */
  int motion_bias;           /* 1: estimate the bias from the inclination correction in motion */
  int rest_bias;             /* 1: estimate the bias from the gyroscope at rest */
  double bias_sigma_init;    /* rad/s, > 0: prior standard deviation of each bias component */
  double bias_forgetting_s;  /* s, > 0 */
  double bias_clip;          /* rad/s, > 0 */
  double bias_sigma_motion;  /* rad/s, > 0: accuracy of the bias from tau_acc seconds of motion */
  double bias_sigma_rest;    /* rad/s, > 0: accuracy of the bias from rest_tau seconds of rest */
  double rest_min_s;         /* s, >= 0 */
  double rest_tau;           /* s, > 0 */
  double rest_gyr;           /* rad/s, > 0 */
  double rest_acc;           /* m/s^2, > 0 */
} mocap_filter_options;

/* The defaults above at rate_hz (which must still be valid). */
MOCAP_API mocap_filter_options mocap_filter_options_default(double rate_hz);
/* MOCAP_OK, or MOCAP_E_INVALID naming the field in err. */
MOCAP_API int mocap_filter_options_validate(const mocap_filter_options *o, mocap_error *err);

/* ---- Online: one sample at a time -------------------------------------------
 * No allocation after create; update costs a few hundred flops. */
typedef struct mocap_filter mocap_filter;

MOCAP_API int mocap_filter_create(const mocap_filter_options *o, mocap_filter **out, mocap_error *err);
MOCAP_API void mocap_filter_destroy(mocap_filter **f);
/* Back to the state of create (before the first sample). */
MOCAP_API void mocap_filter_reset(mocap_filter *f);
/* Feeds one sample (gyroscope rad/s, accelerometer m/s^2, sensor frame).
 * Returns MOCAP_OK, or MOCAP_E_INVALID for a non-finite sample or a zero
 * specific force (the sample is then skipped: the state does not change). */
MOCAP_API int mocap_filter_update(mocap_filter *f, const double gyr[3], const double acc[3]);
/* After the last update: q^{ES}, the bias estimate (rad/s, S), its
 * covariance (3x3 row-major, (rad/s)^2), and whether the sensor is at rest. */
MOCAP_API void mocap_filter_quat(const mocap_filter *f, double q[4]);
MOCAP_API void mocap_filter_bias(const mocap_filter *f, double bias[3], double cov[9]);
MOCAP_API int mocap_filter_rest(const mocap_filter *f);

/* ---- Whole recordings -------------------------------------------------------
 * n samples of gyr and acc ([n][3]); fills quat ([n][4], q^{ES} at each
 * sample) and, when not NULL, bias ([n][3], rad/s) and rest ([n], 1 at rest).
 * mocap_filter_run is the online filter sample by sample (causal); the
 * smoother is the offline variant (every output uses the whole recording).
 * Errors: invalid options, n == 0, a non-finite sample or a zero specific
 * force (naming the sample). */
MOCAP_API int mocap_filter_run(const mocap_filter_options *o, size_t n, const double *gyr, const double *acc,
                               double *quat, double *bias, unsigned char *rest, mocap_error *err);
MOCAP_API int mocap_filter_smooth(const mocap_filter_options *o, size_t n, const double *gyr, const double *acc,
                                  double *quat, double *bias, unsigned char *rest, mocap_error *err);

MOCAP_END_DECLS

#endif
