/* calib.h: sensor-to-segment calibration from a recording.
 *
 * From a template body file and a recording that starts (or contains) a
 * standing still phase in a known pose, mocap_calib_run produces a calibrated
 * copy of the body:
 *
 *  1. the still phase: given, or the longest window of at least
 *     still_min_s where every sensor's gyroscope norm and accelerometer
 *     variance (over still_window_s) are below still_gyro_max and
 *     still_acc_var_max;
 *  2. the vertical: in the N-pose every segment frame has z up, so the mean
 *     still-phase specific force of a sensor, u^S = mean(f^S) / |mean(f^S)|,
 *     satisfies R(q^{BS}) u^S = e_z (two of the three degrees of freedom);
 *  3. the heading (the rotation about e_z), magnetometer-free, from the motion:
 *     the joint axis estimation of Seel, Raisch & Schauer 2014 (Sensors
 *     14:6891, eq. 1) on each joint with a sensor on both sides,
 *     e_k = |g1_k x j1| - |g2_k x j2| = 0, gives the joint axis j in each
 *     sensor frame; hinges use their body-file axis, ball joints their
 *     dominant flexion axis, taken as the segment's y (medio-lateral) axis;
 *     R(q^{BS}) maps j to that axis; the sign of j (which the fit cannot
 *     see) is the one nearer the walking direction the sensor sees after
 *     the still phase, else the magnetometer's heading, else the template's. The root's heading is the walking direction
 *     after the still phase instead. Without usable motion (or with
 *     functional = 0) the heading comes from the magnetometer at the still
 *     phase (TRIAD), every segment facing the way the root segment does, or,
 *     without a magnetometer, from the template;
 *  4. the sensor offsets: Seel's joint position estimation (eq. 3),
 *     e_k = |a1_k + G1_k(o1)| - |a2_k + G2_k(o2)|, G(o) = g x (g x o) + dg/dt x o,
 *     gives the joint centre in each sensor frame; the direction it cannot
 *     see (along a hinge axis) is held by a weak prior on the template values;
 *  5. segment lengths: joint offsets scaled by height_m / template_height_m,
 *     and/or set from measured joint centres (mean distances of POS channels
 *     named after the joints);
 *  6. the half-turn check: the motion replayed from the still phase's N-pose
 *     must give joint angles a body makes; a segment turned round relative to
 *     its parent (a joint rotation near 180 deg), or the whole body facing
 *     backwards (flexion and abduction of the wrong sign), is turned back;
 *  7. plausibility: an offset off the segment is refused, a poor fit flagged
 *     (the report says which), and each sensor's orientation_sigma and
 *     offset_sigma are set from how its calibration was found, so that
 *     `mocap solve` estimates the calibration further (self-calibration).
 *
 * Frames: q^{BS} maps sensor-frame vectors to the segment frame, Hamilton
 * [w,x,y,z]; offsets are metres in the segment frame (docs/models.md).
 * Ownership: the caller owns the template, the recording and the joint
 * centres; the results are new objects the caller frees. See
 * docs/calibration.md for the equations and the accuracy measured on
 * simulated data. */
#ifndef MOCAP_CALIB_H
#define MOCAP_CALIB_H

#include <stddef.h>
#include "mocap/export.h"
#include "mocap/status.h"
#include "mocap/body.h"
#include "mocap/recording.h"

MOCAP_BEGIN_DECLS

/* Still-phase detection defaults. */
#define MOCAP_CALIB_DEFAULT_STILL_WINDOW_S 0.5    /* s, window of the statistics */
#define MOCAP_CALIB_DEFAULT_STILL_MIN_S 1.0       /* s, shortest still phase */
#define MOCAP_CALIB_DEFAULT_STILL_GYRO_MAX 0.15   /* rad/s, largest gyroscope norm */
#define MOCAP_CALIB_DEFAULT_STILL_ACC_VAR_MAX 0.05 /* (m/s^2)^2, trace of the acc covariance */
/* Body height of the shipped models (docs/models.md). */
#define MOCAP_CALIB_DEFAULT_TEMPLATE_HEIGHT_M 1.75
/* Functional calibration: which samples count as motion, how much is needed. */
#define MOCAP_CALIB_DEFAULT_MOTION_GYRO_MIN 0.5   /* rad/s, either sensor of the pair */
#define MOCAP_CALIB_DEFAULT_MOTION_MIN_S 2.0      /* s of such samples */
/* Largest accepted axis-fit RMS, as a fraction of the RMS angular rate of
 * the samples fitted (sim: ~0.05 for knees; real trial: ~0.3). */
#define MOCAP_CALIB_DEFAULT_AXIS_MAX_RMS 0.45
#define MOCAP_CALIB_DEFAULT_MAX_SAMPLES 4000      /* fit on at most this many samples (evenly spread) */
#define MOCAP_CALIB_DEFAULT_MAX_ITERATIONS 100
/* Weight of the template prior of the joint position fit, in (m/s^2) per m
 * per sqrt(sample): 0.3 holds the unobservable direction along a hinge axis
 * and barely moves the observable ones. */
#define MOCAP_CALIB_DEFAULT_OFFSET_PRIOR 3.0

/* Plausibility (docs/calibration.md): a functional offset farther than the
 * segment's radius (body file) plus this margin from the segment's long axis
 * (origin to distal joint), or from its origin for a segment with no or
 * several distal joints (twice the radius), cannot be on the skin: it is
 * refused and the template's kept, with a warning. A position fit whose RMS
 * residual exceeds MOCAP_CALIB_POSITION_RMS_MAX is far above what noise and
 * soft tissue give (1-2 m/s^2 on real gait): a warning, and the sensor's
 * calibration standard deviations are doubled. */
#define MOCAP_CALIB_OFFSET_MARGIN 0.05        /* m */
#define MOCAP_CALIB_POSITION_RMS_MAX 3.0      /* m/s^2 */
/* The calibration's standard deviations written to the body file (the
 * self-calibration's priors, estimator.h), by how each part was found. */
#define MOCAP_CALIB_SIGMA_ORI_FUNCTIONAL (5.0 * 0.017453292519943295)
#define MOCAP_CALIB_SIGMA_ORI_MAGNETOMETER (10.0 * 0.017453292519943295)
#define MOCAP_CALIB_SIGMA_ORI_TEMPLATE (20.0 * 0.017453292519943295)
/* Without a still phase (calib.c: the quietest window stands in for it) the
 * verticals are the mean specific force of a sensor that moves, off by its
 * mean tilt there (simulated walks: 10-14 deg for the thighs, 19-24 for the
 * shanks and feet): at least this, the template's. */
#define MOCAP_CALIB_SIGMA_ORI_QUIET (20.0 * 0.017453292519943295)
#define MOCAP_CALIB_SIGMA_OFFSET_FUNCTIONAL 0.03 /* m */
#define MOCAP_CALIB_SIGMA_OFFSET_TEMPLATE 0.05   /* m */

/* The root's heading: the walking direction over this window after the
 * still phase, if its mean horizontal speed reaches walk_min_speed. */
#define MOCAP_CALIB_DEFAULT_WALK_WINDOW_S 3.0
#define MOCAP_CALIB_DEFAULT_WALK_MIN_SPEED 0.3    /* m/s */

typedef enum mocap_calib_pose { MOCAP_CALIB_POSE_NPOSE = 0 } mocap_calib_pose;

typedef struct mocap_calib_options {
  mocap_calib_pose pose;
  int still_given;          /* 1: use [still_t0, still_t1] (s from the first sample) */
  int require_still;        /* 1: no still phase is an error; 0 (default): the quietest window stands in */
  double still_t0, still_t1;
  double still_window_s, still_min_s, still_gyro_max, still_acc_var_max;
  double height_m;          /* > 0: scale the joint offsets to this height; 0: keep */
  double template_height_m; /* the template's height */
  int functional;           /* 1: headings and offsets from the motion; 0: magnetometer / template */
  double motion_gyro_min, motion_min_s, axis_max_rms;
  size_t max_samples;
  int max_iterations;
  double offset_prior;
  double walk_window_s, walk_min_speed;
  /* Optional progress messages (one line each, no newline); NULL: silent. */
  void (*log)(void *user, const char *fmt, ...);
  void *log_user;
  const char *joint_centres_name; /* the joint centres' file, for messages (may be NULL) */
} mocap_calib_options;

MOCAP_API mocap_calib_options mocap_calib_options_default(void);
/* MOCAP_OK, or MOCAP_E_INVALID with the offending field named in err. */
MOCAP_API int mocap_calib_options_validate(const mocap_calib_options *opt, mocap_error *err);

/* How a sensor's heading was found. */
typedef enum mocap_calib_heading {
  MOCAP_CALIB_HEADING_FUNCTIONAL = 0, /* joint axis fit */
  MOCAP_CALIB_HEADING_MAGNETOMETER,   /* TRIAD at the still phase, root's heading */
  MOCAP_CALIB_HEADING_TEMPLATE        /* the template's, tilt corrected */
} mocap_calib_heading;
MOCAP_API const char *mocap_calib_heading_name(mocap_calib_heading h);

typedef struct mocap_calib_sensor_report {
  mocap_calib_heading heading;
  char heading_joints[128];   /* joints whose axes set the heading ("" if none) */
  double still_acc_norm;      /* |mean f^S| over the still phase, m/s^2 */
  double still_residual;      /* RMS of |f^S_k - mean f^S| over the still phase, m/s^2 */
  double axis[3];             /* the (mean) joint axis in the sensor frame, unit; 0 if none */
  double axis_rms;            /* RMS residual of the axis fit(s), rad/s; -1 if none */
  int offset_functional;      /* 1 if the offset comes from the joint position fit */
  char offset_joints[128];    /* joints whose centres set the offset */
  double position_rms;        /* RMS residual of the position fit(s), m/s^2; -1 if none */
  double offset[3];           /* calibrated offset, segment frame, m */
  double q_bs[4];             /* calibrated q^{BS} */
  double change_deg;          /* angle between the template's and the calibrated q^{BS} */
  double offset_change;       /* |calibrated - template offset|, m */
  int offset_refused;         /* 1: the functional offset was off the segment (the template's kept) */
  double offset_axis_distance; /* m, of the functional offset from the segment's axis (or origin); -1 unchecked */
  double offset_limit;        /* m, the largest plausible such distance; -1 unchecked */
  int poor_fit;               /* 1: the position fit's residual exceeds MOCAP_CALIB_POSITION_RMS_MAX */
  int half_turned;            /* 1: the anatomical check turned its heading by 180 deg (signs.c) */
} mocap_calib_sensor_report;

typedef struct mocap_calib_report {
  int still_detected;         /* 1 detected, 0 given */
  int still_quiet;            /* 1: no still phase; [still_t0, still_t1] is the quietest window instead */
  double still_quiet_gyro;    /* rad/s: then the mean gyroscope norm of its busiest sensor */
  double still_t0, still_t1;  /* s from the first sample */
  size_t still_samples;
  double motion_s;            /* s of samples used by the functional fits */
  double walk_speed;          /* root's mean horizontal speed after the still phase, m/s */
  double length_scale;        /* factor applied to the joint offsets (1 if none) */
  int lengths_from_joint_centres;
  double anatomical_fraction; /* of the replayed flexion and abduction angles within their ranges (anatomy.h), as calibrated; joints with a sensor on both sides */
  size_t n_sensors;           /* = body sensors, body order */
  mocap_calib_sensor_report *sensors;
} mocap_calib_report;

/* Calibrates: *out_body is a new body (a copy of tmpl with new sensor
 * offsets, orientations and, if asked, joint offsets), *out_report a new
 * report. rec must hold the body's sensors in body order (as
 * mocap_recording_load with the body returns them). joint_centres may be NULL;
 * otherwise a Motion-BIDS recording whose POS channels (components x, y, z)
 * are tracked points named after the joints (r_hip, r_knee, r_ankle, and
 * r_toe for r_ballfoot or for the foot's length). Errors name the recording:
 * too short, no still phase (with require_still), a bad still range. */
MOCAP_API int mocap_calib_run(const mocap_body *tmpl, const mocap_recording *rec,
                              const mocap_channels *joint_centres, const mocap_calib_options *opt,
                              mocap_body **out_body, mocap_calib_report **out_report, mocap_error *err);

MOCAP_API void mocap_calib_report_destroy(mocap_calib_report **rep);

/* Writes the report as JSON (atomically). */
MOCAP_API int mocap_calib_report_write(const mocap_calib_report *rep, const mocap_body *body,
                                       const char *path, mocap_error *err);

MOCAP_END_DECLS

#endif
