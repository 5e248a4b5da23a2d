/* estimator.h: builds the MAP problem of Kok, Hol & Schoen (2014) from a body,
 * a recording and noise settings, and reads the estimate back.
 *
 * Variables (stage t = 0..N-1, the optimisation steps at rate 1/T):
 *   per sensor i: p^L_{S_i,t} (3), v^L_{S_i,t} (3), q^{L S_i}_t (4)   stage t
 *   the mean-acceleration state m_t (3) of one sensor (the root's)     stage t
 *   per segment j: p^L_{B_j,t} (3), q^{L B_j}_t (4)                    stage t
 *   per sensor i: gyroscope bias b_{omega,S_i} (3)                      global
 *   self-calibration (when on): per sensor q^{B S_i} (4), and with
 *   offsets r^B_{S_i} (3)                                               global
 * Terms (terms.h): dynamics (6a-6c) per sensor and interval; placement (4a,
 * 4b) per sensor and step (with the calibration as blocks when
 * self-calibration is on); hinge (5) per hinge joint and step (switchable);
 * the gauge priors (first position, heading and a velocity gauge of the root
 * sensor); the priors the data support, from what the detect module found
 * (detect.h): zero velocity and zero angular rate in each sensor's still
 * phases, zero velocity of the foot sensors in stance, the inclination of
 * the first orientation only when the recording starts still; the gyroscope
 * bias prior; the calibration priors; the mean-acceleration model
 * (switchable); a weak relative-orientation prior for segments without a
 * sensor; an optional magnetometer term; and the joint constraints (3) as
 * equality constraints. docs/model.md gives the equations, when each prior is
 * used, the noise defaults and their sources, and the initial point.
 *
 * The estimator owns the variable memory the problem points to. */
#ifndef MOCAP_ESTIMATOR_H
#define MOCAP_ESTIMATOR_H

#include <stddef.h>
#include "mocap/body.h"
#include "mocap/detect.h"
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
  double init_vel_moving;   /* m/s, the root's first velocity when the recording does not start still (a gauge) */
  double still_rate;        /* rad/s, angular rate of a sensor in a still phase (zero-rate prior) */
  double stance_vel;        /* m/s, velocity of a foot sensor in stance (zero-velocity prior) */
  double calib_ori;         /* rad, prior on q^{BS} when the body gives no orientation_sigma */
  double calib_offset;      /* m, prior on the sensor offsets when the body gives no offset_sigma */
  double mag;               /* magnetometer direction residual (unit vector), with a Cauchy loss */
  double mean_acc;          /* m/s^2, the mean acceleration is about zero */
  double mean_acc_dyn;      /* m/s^2, the low-pass defining the mean acceleration */
  double mean_acc_tau;      /* s, its time constant */
  double rel_ori;           /* rad, segments without a sensor stay near their parent's orientation */
  /* (after the fields above) the hinge's axial component (a sine): the
   * child's rotation about its long axis, the knee's internal / external
   * rotation; the hinge field above then weighs the ab- / adduction alone
   * (mocap_term_hinge_init_axial). 0 (the default): as the rest, the
   * isotropic eq. 5 (docs/model.md, "The hinge prior"). */
  double hinge_axial;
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
/* The rate at which mocap_noise's per-step and per-interval values are
 * stated; other rates scale them so that the information per second stays
 * the same (docs/model.md, "Noise defaults"). */
#define MOCAP_ESTIMATOR_NOISE_REF_RATE_HZ 30.0
#define MOCAP_ESTIMATOR_DR_S 10.0            /* s of dead reckoning of the root in the initial point */
/* A never-still sensor's first heading from the magnetometer: its field
 * direction averaged over this long a start (s), in the orientation filter's
 * frame (docs/model.md, "The initial point"). */
#define MOCAP_ESTIMATOR_MAG_START_S 0.5
/* The heading of the root sensor at step 0 defines L's x axis: a gauge held
 * by a prior this tight (rad). */
#define MOCAP_ESTIMATOR_GAUGE_HEADING 1e-3
/* Model noise of a dynamics interval that overlaps a stuck or saturated
 * stretch of its sensor (detect.h): the increments there are not
 * measurements, but uncertain by what a human motion can add over the
 * faulty time d: sigma_v = FAULT_ACC d (+ g FAULT_RATE d for a gyroscope),
 * sigma_q = FAULT_RATE d, sigma_p = sigma_v T. */
#define MOCAP_ESTIMATOR_FAULT_ACC (2.0 * MOCAP_G0) /* m/s^2 */
#define MOCAP_ESTIMATOR_FAULT_RATE 10.0            /* rad/s */
/* The Cauchy loss scale of the magnetometer term (in units of noise.mag). */
#define MOCAP_ESTIMATOR_MAG_LOSS_SCALE 1.0

/* Self-calibration (docs/model.md): the sensor-to-segment rotations, and
 * optionally the sensor offsets, as unknown constant blocks with priors from
 * the body file (orientation_sigma, offset_sigma) or noise.calib_*. AUTO is
 * ROTATION_OFFSET when some sensor of the body states a calibration standard
 * deviation above MOCAP_ESTIMATOR_CALIB_CERTAIN_ORI or ..._OFFSET (as
 * `mocap calibrate` writes them), and then estimates every offset but only
 * the uncertain rotations (those within the limit are held as given);
 * FIXED when the body states none (a template or hand-measured mountings:
 * the paper's assumption) or only smaller ones. */
typedef enum mocap_selfcal {
  MOCAP_SELFCAL_AUTO = 0,
  MOCAP_SELFCAL_FIXED = 1,          /* the body's calibration is taken as exact (the paper) */
  MOCAP_SELFCAL_ROTATION = 2,       /* q^{BS} estimated */
  MOCAP_SELFCAL_ROTATION_OFFSET = 3 /* q^{BS} and the offsets estimated */
} mocap_selfcal;
#define MOCAP_ESTIMATOR_CALIB_CERTAIN_ORI (6.0 * 0.017453292519943295) /* rad: a functional calibration is certain */
#define MOCAP_ESTIMATOR_CALIB_CERTAIN_OFFSET 0.04                      /* m: ... and so is a functional offset */
MOCAP_API const char *mocap_selfcal_name(mocap_selfcal s);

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
/* A free sensor's bias prior around its first still phase's mean rate. */
#define MOCAP_ESTIMATOR_FREE_BIAS_STILL (0.05 * 0.017453292519943295) /* rad/s */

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
  /* Priors from the detected still phases (default 1, docs/model.md): every
   * step of a sensor's still phase gets zero velocity, v ~ N(0,
   * noise.init_vel^2), and every interval inside it zero rotation (rate
   * noise.still_rate). */
  int use_still;
  /* Zero velocity of the foot sensors in their detected stance phases,
   * v ~ N(0, noise.stance_vel^2) (default 1). */
  int use_stance;
  /* The magnetometer term at every step (default 0: magnetometer-free but
   * for the paper's first-sample heading; needs MAGN channels). */
  int use_magnetometer;
  mocap_selfcal self_calibration;   /* default MOCAP_SELFCAL_AUTO */
  mocap_detect_options detect;
  mocap_noise noise;
  mocap_imu_input imu_input; /* default MOCAP_IMU_INPUT_AUTO */
  mocap_free_sensor_model free_sensor; /* a body without joints (above) */
  /* The per-step acceleration prior of every sensor (terms.h; docs/model.md,
   * "Single sensor": measured, not used by default): its standard deviation
   * in m/s^2 (0: off, the default) and its loss (NULL type NONE). */
  double acc_prior_sigma;
  mocap_loss acc_prior_loss;
  /* 1 (default): keep a copy of the initial point for mocap_estimator_reset
   * (8 bytes per variable: 85 MB for 10 minutes of the full body at 60 Hz);
   * 0: keep none, and reset returns MOCAP_E_UNSUPPORTED (what `mocap solve`
   * uses: it never resets). */
  int keep_initial_point;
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
/* Posterior uncertainty (docs/solver.md, "Posterior uncertainty"; the
 * covariances from mocap_gn_marginals, which the estimator does not call).
 * The problem's blocks of the segments' orientations, blocks[t n_segments +
 * j] (N n_segments of them): one group per step t, the step's n_segments
 * blocks, is what joint_angle_std reads. */
MOCAP_API int mocap_estimator_segment_quat_blocks(const mocap_estimator *e, int *blocks);
/* The standard deviation (degrees) of every joint angle at every step, by
 * the delta method, from seg_cov: per step the (3 n_segments)^2 covariance
 * of the step's segment-orientation tangents in segment order (the groups
 * above). The layout of mocap_estimator_joint_angles. */
MOCAP_API int mocap_estimator_joint_angle_std(const mocap_estimator *e, const double *seg_cov, mocap_table **out);
/* Segment orientations q^{LB} of step t ([n_segments][4]), sensor state,
 * and the estimated gyroscope biases ([n_sensors][3], rad/s). */
MOCAP_API const double *mocap_estimator_segment_quat(const mocap_estimator *e, size_t t, size_t segment);
MOCAP_API const double *mocap_estimator_segment_pos(const mocap_estimator *e, size_t t, size_t segment);
MOCAP_API const double *mocap_estimator_sensor_quat(const mocap_estimator *e, size_t t, size_t sensor);
MOCAP_API const double *mocap_estimator_sensor_pos(const mocap_estimator *e, size_t t, size_t sensor);
/* Sensor velocity v^L_{S_i,t} (m/s, [3]). */
MOCAP_API const double *mocap_estimator_sensor_vel(const mocap_estimator *e, size_t t, size_t sensor);
MOCAP_API const double *mocap_estimator_gyro_bias(const mocap_estimator *e, size_t sensor);

/* ---- For custom terms (docs/custom_terms.md) ---- */

/* The kinds of variable blocks of the estimator's problem (the layout at the
 * top of this header). Per-step kinds take a step t in 0..N-1; global kinds
 * ignore t (pass 0). `item` is the sensor index (body order) for sensor
 * kinds, biases and calibration, the segment index for segment kinds, and is
 * ignored (pass 0) for the mean-acceleration state. */
typedef enum mocap_block_kind {
  MOCAP_BLOCK_SENSOR_POS = 0, /* p^L_{S,t} (3, m), stage t */
  MOCAP_BLOCK_SENSOR_VEL,     /* v^L_{S,t} (3, m/s), stage t */
  MOCAP_BLOCK_SENSOR_ORI,     /* q^{LS}_t (4, quaternion), stage t */
  MOCAP_BLOCK_MEAN_ACC,       /* m_t (3, m/s^2), stage t; constant when use_mean_acc is 0 */
  MOCAP_BLOCK_SEGMENT_POS,    /* p^L_{B,t} (3, m), stage t */
  MOCAP_BLOCK_SEGMENT_ORI,    /* q^{LB}_t (4, quaternion), stage t */
  MOCAP_BLOCK_GYRO_BIAS,      /* b_{omega,S} (3, rad/s), global */
  MOCAP_BLOCK_CALIB_ORI,      /* q^{BS} (4, quaternion), global; only with self-calibration */
  MOCAP_BLOCK_CALIB_OFFSET,   /* r^B_S (3, m), global; only when offsets are estimated */
  MOCAP_BLOCK_MAG_FIELD,      /* the field sensor S sees (3, unit), global; only with use_magnetometer */
  MOCAP_BLOCK_KIND_COUNT
} mocap_block_kind;

/* The problem's block index of one variable, in O(1): for
 * mocap_problem_add_residual and mocap_problem_block_info. Returns a
 * negative status: MOCAP_E_INVALID for a NULL estimator, an unknown kind, or
 * t or item out of range; MOCAP_E_UNSUPPORTED for a block this estimator does not
 * have (a calibration block with the calibration held fixed, the field
 * without the magnetometer term). */
MOCAP_API int mocap_estimator_block(const mocap_estimator *e, mocap_block_kind kind, size_t t, size_t item);

/* Puts every variable back to the initial point that mocap_estimator_create
 * made, so that a new solve starts where the first one did (terms a caller
 * added stay in the problem). Returns MOCAP_OK, MOCAP_E_INVALID for NULL, or
 * MOCAP_E_UNSUPPORTED when the options kept no initial point
 * (keep_initial_point 0). */
MOCAP_API int mocap_estimator_reset(mocap_estimator *e);

/* A plugin of custom terms (`mocap check-jacobians --plugin lib.so`): a
 * shared object that defines one function of this type under the name
 * MOCAP_TERM_PLUGIN_SYMBOL. It is called once with the estimator after
 * mocap_estimator_create, adds its terms to mocap_estimator_problem(e)
 * (finding blocks with mocap_estimator_block), keeps their user data alive
 * until the estimator is destroyed, and returns MOCAP_OK or an error status
 * with err filled. */
typedef int (*mocap_term_plugin_fn)(mocap_estimator *e, mocap_error *err);
#define MOCAP_TERM_PLUGIN_SYMBOL "mocap_term_plugin_register"

/* What the estimator found in the recording (owned by the estimator) and
 * which priors and blocks it used because of it (docs/model.md). */
typedef struct mocap_estimator_usage {
  size_t start_still_sensors;      /* sensors still at step 0: their first-orientation inclination prior is used */
  size_t filter_init_sensors;      /* sensors whose initial orientations came from the orientation filter */
  size_t still_velocity_terms;     /* zero-velocity priors in still phases (steps x sensors) */
  size_t still_rate_terms;         /* zero-rate priors in still phases (intervals x sensors) */
  size_t stance_terms;             /* zero-velocity priors of foot sensors in stance */
  size_t fault_intervals;          /* dynamics intervals with inflated model noise (faults) */
  mocap_selfcal self_calibration;  /* in effect (never AUTO) */
  size_t mag_terms;                /* magnetometer terms (0 unless use_magnetometer) */
  int root_moving_start;           /* the root sensor does not start still: its velocity gauge is wide */
  size_t still_bias_priors;        /* free sensors whose bias prior is centred on a still phase's mean rate */
  size_t selfcal_rotations;        /* sensors whose rotation q^{BS} is estimated (AUTO holds the certain ones) */
  size_t selfcal_offsets;          /* sensors whose offset r^B_S is estimated */
} mocap_estimator_usage;
MOCAP_API void mocap_estimator_usage_get(const mocap_estimator *e, mocap_estimator_usage *u);
MOCAP_API const mocap_detection *mocap_estimator_detection(const mocap_estimator *e);

/* The body with the current calibration estimate (q^{BS} and offsets; the
 * sigma fields those of the priors used): a new body the caller destroys. */
MOCAP_API int mocap_estimator_body(const mocap_estimator *e, mocap_body **out);
/* How far sensor s's calibration estimate lies from its prior: the rotation
 * angle (rad) and the offset distance (m), and both in units of the prior's
 * standard deviation (0 for a part held fixed). With the calibration fixed
 * (MOCAP_SELFCAL_FIXED), how far the data pull it instead: the mean over the
 * steps of the rotation and offset by which the segment sits off its sensor
 * (soft tissue averages out, a wrong calibration does not), in units of the
 * body's stated standard deviations or noise.calib_*. */
typedef struct mocap_calib_change {
  double ori_rad, ori_sigmas;
  double offset_m, offset_sigmas;
} mocap_calib_change;
MOCAP_API int mocap_estimator_calibration_change(const mocap_estimator *e, size_t sensor, mocap_calib_change *out);
/* A calibration that moved by more than this many prior standard deviations
 * contradicts the data (reported by `mocap solve`). */
#define MOCAP_ESTIMATOR_CALIB_CONTRADICTS 3.0

/* The baseline the paper contrasts with: each sensor's orientation by
 * integrating its gyroscope alone from the same first orientation and
 * initial bias (no constraints, no optimisation); segment orientations
 * follow through q^{BS}. Fills a joint-angle table. */
MOCAP_API int mocap_estimator_gyro_baseline(const mocap_estimator *e, mocap_table **out);

MOCAP_END_DECLS

#endif
