/* estimator.h: builds the MAP problem of Kok, Hol & Schoen (2014) from a body,
 * a recording and noise settings, and reads the estimate back.
 *
 * Variables (stage t = 0..N-1, the optimisation steps at rate 1/T):
 *   per sensor i: p^L_{S_i,t} (3), v^L_{S_i,t} (3), q^{L S_i}_t (4)   stage t
 *   the mean-acceleration state m_t (3) of one sensor (the root's)     stage t
 *   per segment j: p^L_{B_j,t} (3), q^{L B_j}_t (4)                    stage t
 *   per sensor i: gyroscope bias b_{omega,S_i} (3)                      global
 * Terms (terms.h): dynamics (6a-6c) per sensor and interval; placement (4a,
 * 4b) per sensor and step; hinge (5) per hinge joint and step (switchable);
 * the first-orientation prior of each sensor (accelerometer + magnetometer,
 * the only use of the magnetometer) and the first-position prior of one
 * sensor, and (our addition) the first velocity of that sensor, since a
 * constant velocity of the whole body is as unobservable from inertial data
 * as its position; the gyroscope-bias prior; the mean-acceleration model (switchable);
 * a weak relative-orientation prior for segments that carry no sensor; and
 * the joint constraints (3) as equality constraints. docs/model.md gives the
 * equations, the noise defaults and their sources, and the initial point.
 *
 * The estimator owns the variable memory the problem points to. */
#ifndef MOCAP_ESTIMATOR_H
#define MOCAP_ESTIMATOR_H

#include <stddef.h>
#include "mocap/body.h"
#include "mocap/export.h"
#include "mocap/problem.h"
#include "mocap/recording.h"
#include "mocap/status.h"
#include "mocap/table.h"

MOCAP_BEGIN_DECLS

/* Noise and tuning parameters: standard deviations. docs/model.md lists the
 * defaults with their sources. */
typedef struct mocap_noise {
  double gyro_density;      /* rad/s/sqrt(Hz), gyroscope white noise (pre-integration covariance) */
  double acc_density;       /* m/s^2/sqrt(Hz), accelerometer white noise */
  double dyn_q;             /* rad per interval, model noise added to the orientation dynamics */
  double dyn_v;             /* m/s per interval, model noise (accelerometer bias, vibration) */
  double dyn_p;             /* m per interval */
  double placement_pos;     /* m, sensor position on its segment (soft tissue), eq. 4a */
  double placement_ori;     /* rad, sensor orientation on its segment, eq. 4b */
  double hinge;             /* hinge residual (a sine), eq. 5 */
  double init_inclination;  /* rad, first-orientation prior about the horizontal axes */
  double init_heading;      /* rad, first-orientation prior about the vertical */
  double init_pos;          /* m, first position of the root sensor */
  double init_vel;          /* m/s, first velocity of the root sensor (fixes the velocity gauge) */
  double gyro_bias;         /* rad/s, bias prior N(0, sigma^2) */
  double gyro_bias_still;   /* rad/s, bias prior around the still-start estimate, when there is one */
  double mean_acc;          /* m/s^2, the mean acceleration is about zero */
  double mean_acc_dyn;      /* m/s^2, the low-pass defining the mean acceleration */
  double mean_acc_tau;      /* s, its time constant */
  double rel_ori;           /* rad, segments without a sensor stay near their parent's orientation */
} mocap_noise;

/* MTw-class defaults (Xsens MTw data sheet and the simulator's MTW model). */
MOCAP_API mocap_noise mocap_noise_default(void);
/* Reads a JSON object whose fields (the names above) override the defaults;
 * unknown fields are an error naming them. */
MOCAP_API int mocap_noise_load(const char *path, mocap_noise *out, mocap_error *err);
MOCAP_API int mocap_noise_validate(const mocap_noise *n, mocap_error *err);
MOCAP_API int mocap_noise_save(const mocap_noise *n, const char *path, mocap_error *err);

typedef enum mocap_init_kind {
  MOCAP_INIT_KINEMATIC = 0, /* ours: gyro-integrated orientations, forward kinematics (docs/model.md) */
  MOCAP_INIT_ZERO           /* the paper's: zero except the first orientations */
} mocap_init_kind;

#define MOCAP_ESTIMATOR_DEFAULT_RATE_HZ 30.0
#define MOCAP_ESTIMATOR_DEFAULT_STILL_S 1.0   /* still window at the start for the initial bias and orientation */
#define MOCAP_ESTIMATOR_STILL_GYRO_TOL 0.15   /* rad/s: max deviation from the mean rate to count as still */
#define MOCAP_ESTIMATOR_DR_S 10.0            /* s of dead reckoning of the root in the initial point */

/* The model of a free sensor (docs/model.md, "Single sensor"; our choice): a
 * sensor that no joint connects to other segments, in a body without joints.
 * Nothing but the accelerometer's gravity can then hold its inclination, as
 * in an orientation filter, so the model says what such a filter assumes:
 *  - the gyroscope is trusted over seconds, not minutes: an orientation
 *    random walk of density gyro_rw stands for its motion-induced errors
 *    (scale factor, misalignment, g-sensitivity, shocks), Sigma_q += gyro_rw^2 T I;
 *  - the acceleration averages to zero over mean_acc_tau: the
 *    mean-acceleration model (section 4.2) with that time constant, its
 *    prior of density mean_acc (per step mean_acc / sqrt(T)) and its
 *    process noise of density mean_acc_dyn (per step mean_acc_dyn sqrt(T)),
 *    so that it means the same at every rate.
 * AUTO: on for a body without joints. */
typedef enum mocap_free_sensor_mode {
  MOCAP_FREE_SENSOR_AUTO = 0,
  MOCAP_FREE_SENSOR_OFF = 1,
  MOCAP_FREE_SENSOR_ON = 2
} mocap_free_sensor_mode;

/* Its defaults, chosen by measurement on the real BROAD trials and simulated
 * single sensors (docs/model.md, "Single sensor": the rule and the grid). */
#define MOCAP_ESTIMATOR_FREE_GYRO_RW (0.4 * 0.017453292519943295) /* rad/sqrt(s) */
#define MOCAP_ESTIMATOR_FREE_MEAN_ACC_TAU 4.0                     /* s */
#define MOCAP_ESTIMATOR_FREE_MEAN_ACC 0.1                         /* m/s^2 sqrt(s) */
#define MOCAP_ESTIMATOR_FREE_MEAN_ACC_DYN 0.05                    /* m/s^2 / sqrt(s) */

typedef struct mocap_free_sensor_model {
  mocap_free_sensor_mode mode;
  double gyro_rw;       /* rad/sqrt(s), > 0 */
  double mean_acc_tau;  /* s, > 0 */
  double mean_acc;      /* m/s^2 sqrt(s), > 0 */
  double mean_acc_dyn;  /* m/s^2 / sqrt(s), > 0 */
} mocap_free_sensor_model;

/* What the pre-integration is built from (docs/preintegration.md): the
 * recording's device increments DELTAQ/DELTAV when it has them (auto), always
 * them (an error when absent), or always the accelerometer and gyroscope. */
typedef enum mocap_imu_input {
  MOCAP_IMU_INPUT_AUTO = 0,
  MOCAP_IMU_INPUT_INCREMENTS = 1,
  MOCAP_IMU_INPUT_RAW = 2
} mocap_imu_input;

typedef struct mocap_estimator_options {
  double rate_hz;           /* 1/T; must divide the IMU rate */
  int use_hinge;            /* eq. 5 on hinge joints */
  int use_mean_acc;         /* section 4.2 */
  mocap_init_kind init;
  double still_s;           /* seconds at the start used to initialise biases and orientations */
  /* Zero-velocity priors in the still start (default 1, docs/model.md): every
   * sensor whose start was detected still gets v ~ N(0, noise.init_vel^2) at
   * each step of the still window, not only the root at step 0. */
  int use_still_velocity;
  mocap_noise noise;
  mocap_imu_input imu_input; /* default MOCAP_IMU_INPUT_AUTO */
  mocap_free_sensor_model free_sensor; /* a body without joints (above) */
  /* The per-step acceleration prior of every sensor (terms.h; docs/model.md,
   * "Single sensor": measured, not used by default): its standard deviation
   * in m/s^2 (0: off, the default) and its loss (NULL type NONE). */
  double acc_prior_sigma;
  mocap_loss acc_prior_loss;
} mocap_estimator_options;

MOCAP_API mocap_estimator_options mocap_estimator_options_default(void);
MOCAP_API int mocap_estimator_options_validate(const mocap_estimator_options *o, mocap_error *err);

typedef struct mocap_estimator mocap_estimator;

/* Builds the problem. The body and recording are copied from as needed and
 * not kept. Errors name the recording (too short, a sensor whose data are
 * constant zero, ...). */
MOCAP_API int mocap_estimator_create(const mocap_body *body, const mocap_recording *rec,
                                     const mocap_estimator_options *opt, mocap_estimator **out, mocap_error *err);
MOCAP_API void mocap_estimator_destroy(mocap_estimator **e);

/* The problem (owned by the estimator); hand it to mocap_gn_solve or the Ceres bridge. */
MOCAP_API mocap_problem *mocap_estimator_problem(mocap_estimator *e);

/* Number of optimisation steps N and the step T (s). */
MOCAP_API size_t mocap_estimator_num_steps(const mocap_estimator *e);
MOCAP_API double mocap_estimator_step(const mocap_estimator *e);

/* The current estimate as tables (time = t T): segment poses, sensor poses
 * (segment-table layout) and joint angles (angles.h). */
MOCAP_API int mocap_estimator_segments(const mocap_estimator *e, mocap_table **out);
MOCAP_API int mocap_estimator_sensors(const mocap_estimator *e, mocap_table **out);
MOCAP_API int mocap_estimator_joint_angles(const mocap_estimator *e, mocap_table **out);
/* Segment orientations q^{LB} of step t ([n_segments][4]), sensor state,
 * and the estimated gyroscope biases ([n_sensors][3], rad/s). */
MOCAP_API const double *mocap_estimator_segment_quat(const mocap_estimator *e, size_t t, size_t segment);
MOCAP_API const double *mocap_estimator_segment_pos(const mocap_estimator *e, size_t t, size_t segment);
MOCAP_API const double *mocap_estimator_sensor_quat(const mocap_estimator *e, size_t t, size_t sensor);
MOCAP_API const double *mocap_estimator_sensor_pos(const mocap_estimator *e, size_t t, size_t sensor);
MOCAP_API const double *mocap_estimator_gyro_bias(const mocap_estimator *e, size_t sensor);

/* The baseline the paper contrasts with: each sensor's orientation by
 * integrating its gyroscope alone from the same first orientation and
 * initial bias (no constraints, no optimisation); segment orientations
 * follow through q^{BS}. Fills a joint-angle table. */
MOCAP_API int mocap_estimator_gyro_baseline(const mocap_estimator *e, mocap_table **out);

MOCAP_END_DECLS

#endif
