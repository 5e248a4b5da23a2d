/* sim.h: the ground-truth simulator.
 *
 * A motion plan (walk, jog, squat, static, sit-to-stand, mixed) moves a body
 * file's segments: with two legs the pelvis and the feet follow the plan, the
 * stance foot stays planted and the legs follow by inverse kinematics; the
 * spine, head, arms and toes follow joint-angle waveforms (joints are
 * recognised by name, see docs/simulator.md). The IMUs on the segments measure
 * what they would:
 *   gyroscope      omega^S = 2 vec(q^{SL} (x) dq^{LS}/dt)          rad/s
 *   accelerometer  f^S = R^{SL} (d^2 p^L/dt^2 - g^L), g^L = [0,0,-9.81]  m/s^2
 *   magnetometer   m^S = R^{SL} m^L, a unit field direction
 * plus, for the MTW noise model, white noise, a gyroscope and accelerometer
 * bias per sensor (the gyroscope's optionally a random walk), a per-sensor
 * magnetic direction error and soft-tissue wobble of the sensor on the bone.
 * Options add what real recordings have: no still phase at the start, sensors
 * mounted any way (random rotations about the segment's long axis, offsets on
 * its surface), device-style output (strapdown-integrated increments at the
 * output rate from a high internal rate), and faults (a sensor stuck or
 * saturated for a stretch). Every motion but the no-still-start ones starts
 * with a standing still phase of `standing_s` seconds (>= 2).
 *
 * The random streams are libmocap's own (xoshiro256**), so a seed gives the
 * same numbers on every machine. */
#ifndef MOCAP_SIM_H
#define MOCAP_SIM_H

#include <stddef.h>
#include <stdint.h>
#include "mocap/export.h"
#include "mocap/status.h"
#include "mocap/body.h"
#include "mocap/recording.h"

MOCAP_BEGIN_DECLS

typedef enum mocap_sim_motion {
  MOCAP_SIM_WALK = 0,
  MOCAP_SIM_JOG,
  MOCAP_SIM_SQUAT,
  MOCAP_SIM_STATIC,
  MOCAP_SIM_SIT_TO_STAND, /* blocks of 12 rapid repetitions, standing rests between */
  MOCAP_SIM_MIXED         /* walks with turns, turns on the spot, sit-to-stand, squats, still phases */
} mocap_sim_motion;
#define MOCAP_SIM_N_MOTIONS 6

/* Sensor mountings: the body file's (template), or per sensor a random
 * rotation about the segment's long axis, tilted up to mount_tilt about the
 * other two, on the segment's surface (docs/simulator.md). */
typedef enum mocap_sim_mounting { MOCAP_SIM_MOUNT_TEMPLATE = 0, MOCAP_SIM_MOUNT_RANDOM } mocap_sim_mounting;

/* A stretch [t0, t1] (s, recording time) in which a sensor's output is stuck
 * at the last value before t0 (CONSTANT: every channel, increments included)
 * or driven into its rails (SATURATE: every accelerometer axis reads
 * +-acc_range and every gyroscope axis +-gyro_range, with the sign of the true
 * value; the magnetometer is unaffected). */
typedef enum mocap_sim_fault_kind { MOCAP_SIM_FAULT_CONSTANT = 0, MOCAP_SIM_FAULT_SATURATE } mocap_sim_fault_kind;
#define MOCAP_SIM_MAX_FAULTS 16
#define MOCAP_SIM_NAME_MAX 64
typedef struct mocap_sim_fault {
  char sensor[MOCAP_SIM_NAME_MAX]; /* a sensor name of the body */
  double t0, t1;
  mocap_sim_fault_kind kind;
} mocap_sim_fault;

typedef enum mocap_sim_noise { MOCAP_SIM_NOISE_NONE = 0, MOCAP_SIM_NOISE_MTW } mocap_sim_noise;

/* MTw-class noise, the defaults of the MTW model (docs/simulator.md). */
#define MOCAP_SIM_MTW_GYRO_DENSITY (0.01 * 0.017453292519943295) /* rad/s/sqrt(Hz) */
#define MOCAP_SIM_MTW_ACC_DENSITY (200e-6 * 9.81)                /* m/s^2/sqrt(Hz) */
#define MOCAP_SIM_MTW_GYRO_BIAS (0.2 * 0.017453292519943295)     /* rad/s, per axis scale */
#define MOCAP_SIM_MTW_ACC_BIAS 0.02                              /* m/s^2, per axis scale */
#define MOCAP_SIM_MTW_MAG_ERROR (5.0 * 0.017453292519943295)     /* rad */
#define MOCAP_SIM_MTW_MAG_DENSITY 0.005                          /* 1/sqrt(Hz), on the unit field */
#define MOCAP_SIM_MTW_WOBBLE_ANGLE (1.0 * 0.017453292519943295)  /* rad */
#define MOCAP_SIM_MTW_WOBBLE_POS 0.003                           /* m */
#define MOCAP_SIM_DEFAULT_STANDING_S 2.5
/* Random mountings: the largest tilt about the axes other than the long one. */
#define MOCAP_SIM_DEFAULT_MOUNT_TILT (30.0 * 0.017453292519943295) /* rad */
/* The internal rate we suggest for device-style output (an integer multiple
 * of every MTw output rate: 40, 50, 60, 75, 100, 120, 150 Hz). */
#define MOCAP_SIM_DEVICE_RATE_HZ 600.0
/* Sensor ranges for SATURATE faults (MTw: +-16 g, +-2000 deg/s). */
#define MOCAP_SIM_ACC_RANGE (16.0 * 9.80665)                    /* m/s^2 */
#define MOCAP_SIM_GYRO_RANGE (2000.0 * 0.017453292519943295)    /* rad/s */

typedef struct mocap_sim_options {
  mocap_sim_motion motion;
  double duration_s;        /* total, including the standing phase */
  double imu_rate_hz;       /* output rate */
  uint64_t seed;
  mocap_sim_noise noise;
  double standing_s;        /* standing still phase at the start, >= 2 */
  /* Noise parameters; the defaults are the MTW constants above and are used
   * only when noise == MOCAP_SIM_NOISE_MTW. */
  double gyro_density, acc_density, gyro_bias, acc_bias, mag_error, mag_density;
  double wobble_angle, wobble_pos;
  double gyro_bias_rw;      /* gyroscope bias random walk, rad/s/sqrt(s) (default 0: constant bias) */
  /* 1: the recording starts in the middle of the first motion, no still
   * phase at the start (the still phases later on stay). Not for static. */
  int no_still_start;
  mocap_sim_mounting mounting;
  double mount_tilt;        /* rad, random mountings, in [0, pi/2) */
  /* 0: direct sampling at imu_rate_hz (as before). Otherwise the IMU is
   * simulated at this internal rate, an integer multiple >= 2 of
   * imu_rate_hz, strapdown-integrated over each output period into DELTAQ /
   * DELTAV, and ACC = dv / T, GYR = Log(dq) / T (docs/simulator.md). */
  double device_rate_hz;
  double acc_range, gyro_range; /* m/s^2, rad/s: the rails of SATURATE faults */
  size_t n_faults;
  mocap_sim_fault faults[MOCAP_SIM_MAX_FAULTS];
  /* (Added after the fields above.) The knee's secondary motion, a real
   * knee's departure from a hinge (docs/simulator.md, "The knee"): the
   * tibia's internal rotation about its long axis coupled to the knee
   * flexion theta, r = knee_axial_rotation (1 - exp(-theta / 15 deg)) (the
   * screw-home mechanism run backwards: the tibia rotates externally as the
   * knee extends), rad, in [0, 0.5]. 0 (the default): a pure hinge. The
   * planted-foot motions only (walk, squat, sit-to-stand, mixed). */
  double knee_axial_rotation;
} mocap_sim_options;

MOCAP_API mocap_sim_options mocap_sim_options_default(void);
MOCAP_API int mocap_sim_options_validate(const mocap_sim_options *opt, mocap_error *err);
/* "walk" -> MOCAP_SIM_WALK etc. ("sit-to-stand", "mixed"); -1 if unknown. */
MOCAP_API int mocap_sim_motion_parse(const char *name);
MOCAP_API const char *mocap_sim_motion_name(mocap_sim_motion m);
/* "template" / "random"; -1 if unknown. */
MOCAP_API int mocap_sim_mounting_parse(const char *name);
MOCAP_API const char *mocap_sim_mounting_name(mocap_sim_mounting m);
/* Parses "SENSOR:T0:T1:constant|saturate" (times in s). MOCAP_OK or
 * MOCAP_E_INVALID with a one-line message naming the text. */
MOCAP_API int mocap_sim_fault_parse(const char *text, mocap_sim_fault *out, mocap_error *err);
MOCAP_API const char *mocap_sim_fault_kind_name(mocap_sim_fault_kind k);

typedef struct mocap_sim_result {
  size_t n_samples;
  size_t n_segments, n_sensors;
  double *time;             /* [n_samples], s since the first sample */
  double *seg_pos;          /* [sample][segment][3], truth, L frame */
  double *seg_quat;         /* [sample][segment][4], q^{LB} */
  double *sensor_pos;       /* [sample][sensor][3], incl. wobble */
  double *sensor_vel;       /* [sample][sensor][3] */
  double *sensor_quat;      /* [sample][sensor][4], q^{LS} */
  double *gyro_bias;        /* [sensor][3], rad/s, truth at t = 0 */
  double *gyro_bias_t;      /* [sample][sensor][3], rad/s, truth over time (the random walk) */
  double *acc_bias;         /* [sensor][3], m/s^2, truth */
  double mag_field[3];      /* unit field direction in L */
  mocap_recording *rec;     /* the simulated measurements, sensors in body order;
                               rec->dq, rec->dv set with device_rate_hz */
  mocap_body *truth_body;   /* the body as simulated: the true sensor mountings */
  double device_rate_hz;    /* 0: direct sampling */
  /* Foot contacts (planted-foot model; n_feet = 0 otherwise): foot_segment[f]
   * is the right (0) and left (1) foot; contact[k * n_feet + f] is 1 while
   * the foot stands, and contact_point[(k * n_feet + f) * 3] its contact
   * point in the foot frame (the heel, or the ball of the foot once the heel
   * is up): a point that does not move in L while in contact. */
  size_t n_feet;
  int foot_segment[2];
  unsigned char *contact;
  double *contact_point;
  size_t n_faults;          /* the faults applied (opt->faults) */
  mocap_sim_fault faults[MOCAP_SIM_MAX_FAULTS];
  int fault_sensor[MOCAP_SIM_MAX_FAULTS]; /* their sensor indices */
} mocap_sim_result;

/* Runs the simulator. The body is not modified. */
MOCAP_API int mocap_sim_run(const mocap_body *body, const mocap_sim_options *opt,
                            mocap_sim_result **out, mocap_error *err);

/* Writes the Motion-BIDS recording <dir>/<stem>_motion.tsv (+ sidecars) and
 * the truth: <dir>/truth_segments.tsv, truth_joint_angles.tsv,
 * truth_sensors.tsv, truth_bias.tsv, truth_body.json (mocap_body_save of
 * truth_body), truth_contacts.tsv (with planted feet), truth_gyro_bias.tsv
 * (with a bias random walk) and truth_faults.tsv (with faults). body is the
 * body the result was simulated with (its names are used). */
MOCAP_API int mocap_sim_write(const mocap_sim_result *res, const mocap_body *body,
                              const char *dir, const char *stem, mocap_error *err);

MOCAP_API void mocap_sim_destroy(mocap_sim_result **res);

MOCAP_END_DECLS

#endif
